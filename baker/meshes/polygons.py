"""Polygons to triangles in trimesh's order, so that the fast readers give trimesh's faces.

A polygon has at most MAX_CORNERS corners (docs/command-line.md, "Meshes"): a fan of millions of
triangles around one vertex is no surface a bake can use, and would cost gigabytes and the
crease normals' time before the atlas failed on it.
"""

from __future__ import annotations

import numpy as np

from ..common.errors import UserError

MAX_CORNERS = 65_536                        # corners of one polygon (a face line of an OBJ)


def check_corners(largest: int) -> None:
    """UserError when a polygon has more than MAX_CORNERS corners (meshes.load puts the file's
    name before the line)."""
    if largest > MAX_CORNERS:
        raise UserError(f"a polygon has {largest:,} corners, more than vismap takes "
                        f"({MAX_CORNERS:,}); split it into smaller faces")


def triangulate(counts: np.ndarray, flat: np.ndarray,
                fan_per_face: bool = False) -> np.ndarray | None:
    """(m, 3) triangles of polygons given by their corner counts and concatenated indices, in
    trimesh's order: triangles, then every quad's (0, 1, 2), then every quad's (2, 3, 0), then
    fans (0, i+1, i+2) of larger polygons; fan_per_face: each face's triangles in face order,
    a quad as (0, 1, 2), (2, 3, 0) (trimesh's OBJ reader for mixed sizes).  None: a polygon of
    fewer than 3 corners.  UserError: one of more than MAX_CORNERS."""
    counts = np.asarray(counts, dtype=np.int64)
    if len(counts) == 0 or counts.min() < 3:
        return None
    check_corners(int(counts.max()))
    if counts.min() == counts.max() and counts[0] == 3:
        return flat.reshape(-1, 3)
    offsets = np.cumsum(counts) - counts
    tris_per = counts - 2
    face_of = np.repeat(np.arange(len(counts)), tris_per)           # face of each triangle
    k = np.arange(len(face_of)) - np.repeat(np.cumsum(tris_per) - tris_per, tris_per)
    base = offsets[face_of]
    quad = counts[face_of] == 4
    a = base.copy()
    b = base + k + 1
    c = base + k + 2
    second = quad & (k == 1)                    # a quad's second triangle: (2, 3, 0)
    a[second], b[second], c[second] = base[second] + 2, base[second] + 3, base[second]
    tri = np.stack([flat[a], flat[b], flat[c]], axis=1)
    if fan_per_face:
        return tri
    kind = np.where(counts[face_of] == 3, 0, np.where(quad, 1 + k, 3))   # trimesh's grouping
    return tri[np.argsort(kind, kind="stable")]
