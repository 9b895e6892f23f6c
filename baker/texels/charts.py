"""UV charts: the connected components of a mesh's faces in UV space (the filters stay inside
them, texels.filtering)."""

from __future__ import annotations

import numpy as np

from ..meshes.mesh import Mesh


def chart_ids(mesh: Mesh) -> np.ndarray:
    """(m,) int32 connected components of faces in UV space, numbered 0.. in face order.

    Two faces are in one chart when they share an edge whose two ends coincide both in UV
    and in position (so a UV seam separates charts even where the vertices are one).
    """
    faces = np.asarray(mesh.faces, dtype=np.int64)
    m = len(faces)
    if m == 0:
        return np.zeros(0, dtype=np.int32)
    cols = [np.asarray(mesh.vertices, dtype=np.float64)]
    if mesh.uvs is not None:
        cols.append(np.asarray(mesh.uvs, dtype=np.float64))
    ident = _row_ids(np.concatenate(cols, axis=1))[faces]     # (m, 3) corner identities
    nid = int(ident.max()) + 1
    lo_ = np.minimum(ident, np.roll(ident, -1, axis=1))       # edges (0,1), (1,2), (2,0)
    hi_ = np.maximum(ident, np.roll(ident, -1, axis=1))
    edge_key = (lo_ * nid + hi_).reshape(-1)                  # (3m,), face = index // 3
    edge_face = np.repeat(np.arange(m), 3)
    _, edge_id = np.unique(edge_key, return_inverse=True)
    edge_id = edge_id.reshape(-1)
    # faces joined through each shared edge: link every face of an edge to its first face
    order = np.argsort(edge_id, kind="stable")
    eid = edge_id[order]
    first_of_group = np.r_[True, eid[1:] != eid[:-1]]
    group_start = np.maximum.accumulate(np.where(first_of_group, np.arange(len(eid)), 0))
    a = edge_face[order]
    b = edge_face[order[group_start]]
    from ..common.graph import connected_components      # numbered by first face: stable, ordered

    return connected_components(m, a, b)[1].astype(np.int32)


def _row_ids(rows: np.ndarray) -> np.ndarray:
    """(n,) int64 id per row, equal exactly for equal rows (-0.0 == 0.0)."""
    rows = np.ascontiguousarray(np.asarray(rows, dtype=np.float64) + 0.0)
    void = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).reshape(-1)
    _, inverse = np.unique(void, return_inverse=True)
    return inverse.reshape(-1).astype(np.int64)
