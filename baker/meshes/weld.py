"""Welding: vertices exactly equal in every attribute merged, and vertices no face uses dropped
(the file's vertex order kept; equal bit for bit to np.unique over the rows' bytes, with groups
numbered by first appearance: tests/baker/meshes/test_mesh_ops.py keeps that reference)."""

from __future__ import annotations

import numpy as np

from ..common.rows import unique_rows


def weld(vertices, faces, normals=None, uvs=None):
    """Merge vertices exactly equal in position and in every attribute present (the file's
    vertex order kept: each group sits where its first vertex was).  = baker.meshes.load.weld."""
    arrays = [vertices] + [a for a in (normals, uvs) if a is not None]
    first, inverse = unique_rows(*arrays)
    if len(first) == len(vertices):
        return vertices, faces, normals, uvs
    return (vertices[first], inverse[faces],
            None if normals is None else normals[first],
            None if uvs is None else uvs[first])


def drop_unused(vertices, faces, *attributes):
    """(vertices, faces, *attributes) without the vertices no face uses: faces renumbered, the
    order kept, each per-vertex attribute (normals, UVs; None stays None) cut alike.  Everything
    is returned as given when every vertex is used.  The one home of this rule: baker.meshes.load
    and the PLY and OBJ readers call it."""
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.reshape(-1)] = True
    if used.all():
        return (vertices, faces, *attributes)
    remap = np.cumsum(used, dtype=np.int64) - 1
    return (vertices[used], remap[faces], *(None if a is None else a[used] for a in attributes))
