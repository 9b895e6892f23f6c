"""Rasterise a mesh's UV layout into a texel G-buffer (vectorised numpy, no per-texel loops).

Map orientation (baker.bundle): row 0 is the TOP of the texture (v = 1); texel (r, c) has
its centre at u = (c + ½)/R, v = 1 − (r + ½)/R.  In texel coordinates X = u·R − ½ (column),
Y = (1 − v)·R − ½ (row) the texel centres are the integer points.

Each texel takes the surface values of one triangle:
  * a texel whose centre lies inside a triangle (barycentrics ≥ 0) takes that triangle, at
    the centre's own barycentrics (ties on shared edges: the lowest face index);
  * CONSERVATIVE coverage: every other texel whose square [c−1, c+1] × [r−1, r+1] meets a
    triangle (Chebyshev distance ≤ 1 texel from its centre to the triangle; these are all
    the texels that bilinear sampling anywhere on the surface reads) takes the closest point
    (Euclidean, in UV space) of its closest triangle: clamped barycentrics, so the position
    is a real point of that triangle, on its boundary.
`coverage` is the fraction of the texel's square inside triangles, from 4×4 subsamples
(exact 1 for squares wholly inside one triangle), clipped to 1.  The edge functions and the
(triangle, texel) candidate pairs come from baker.triangles (shared with baker.atlas).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import Mesh, face_normals
from .triangles import TriangleEdges, candidate_pairs, pair_chunks

_PAIR_CHUNK = 1 << 19          # (triangle, texel) candidate pairs processed at once
_SUB = 4                       # coverage subsamples per axis
_SUB_OFFSETS = (np.arange(_SUB) + 0.5) / _SUB - 0.5


@dataclass
class GBuffer:
    position: np.ndarray          # (R, R, 3) float64 object-space surface point
    normal: np.ndarray            # (R, R, 3) float64 unit shading normal
    geometric_normal: np.ndarray  # (R, R, 3) float64 unit face normal
    chart: np.ndarray             # (R, R) int32 chart id, -1 where empty
    face: np.ndarray              # (R, R) int64 face index, -1 where empty
    coverage: np.ndarray          # (R, R) float32 fraction of the texel inside triangles
    valid: np.ndarray             # (R, R) bool texels that hold surface values

    @property
    def resolution(self) -> int:
        return int(self.valid.shape[0])

    # The covered texels alone, what the per-texel stages of the bake work on (issue 12):
    @property
    def texels(self) -> np.ndarray:
        """(k,) int64 row-major flat indices of the valid texels, ascending."""
        return np.flatnonzero(self.valid.reshape(-1))

    @property
    def texel_position(self) -> np.ndarray:
        """(k, 3) surface point of each valid texel (order of `texels`)."""
        return self.position.reshape(-1, 3)[self.texels]

    @property
    def texel_normal(self) -> np.ndarray:
        """(k, 3) unit shading normal of each valid texel."""
        return self.normal.reshape(-1, 3)[self.texels]

    @property
    def texel_geometric_normal(self) -> np.ndarray:
        """(k, 3) unit face normal of each valid texel."""
        return self.geometric_normal.reshape(-1, 3)[self.texels]


def texel_coordinates(uvs: np.ndarray, resolution: int) -> np.ndarray:
    """(n, 2) UVs (OpenGL, v up) -> texel coordinates (X column, Y row), centres at integers."""
    uvs = np.asarray(uvs, dtype=np.float64)
    return np.stack([uvs[:, 0] * resolution - 0.5, (1.0 - uvs[:, 1]) * resolution - 0.5], axis=1)


def texel_centres_uv(resolution: int) -> np.ndarray:
    """(R, R, 2) UV of each texel centre (row 0 at the top)."""
    c = (np.arange(resolution) + 0.5) / resolution
    u, v = np.meshgrid(c, 1.0 - c)
    return np.stack([u, v], axis=-1)


def rasterize(mesh: Mesh, resolution: int) -> GBuffer:
    """The texel G-buffer of `mesh` (which must have UVs) at `resolution` × `resolution`."""
    if mesh.uvs is None:
        raise ValueError("rasterize needs a mesh with UVs (run baker.atlas.ensure_uvs first)")
    R = int(resolution)
    if R < 1:
        raise ValueError("resolution must be positive")
    faces = np.asarray(mesh.faces, dtype=np.int64)
    P = texel_coordinates(mesh.uvs, R)[faces]                     # (m, 3, 2)
    edges = TriangleEdges.of(P)                                  # baker.triangles
    flat = np.abs(edges.area2) <= 1e-12
    any_flat = bool(flat.any())
    A, D = edges.A, edges.D                                      # (m, 3, 2) edge starts, vectors
    coef = edges.coefficients()                                  # (m, 3, 4) edge functions
    len2 = np.maximum((D ** 2).sum(axis=2), 1e-300)

    npix = R * R
    inside_face = np.full(npix, -1, dtype=np.int64)   # lowest face whose inside holds the centre
    out_d2 = np.full(npix, np.inf)                    # closest triangle otherwise
    out_face = np.full(npix, -1, dtype=np.int64)
    out_edge = np.zeros(npix, dtype=np.int64)
    out_t = np.zeros(npix)
    coverage = np.zeros(npix)

    lo, w, n = candidate_pairs(P, R, 1.0)
    for tri, col, row in pair_chunks(lo, w, n, _PAIR_CHUNK):    # ascending face order
        px = col.astype(np.float64)[:, None]
        py = row.astype(np.float64)[:, None]
        C = coef[tri]                                          # (pairs, 3, 4)
        E = C[..., 0] * px + C[..., 1] * py + C[..., 2]         # (pairs, 3)
        touches = (E + C[..., 3]).min(axis=1) >= -1e-9
        inside = E.min(axis=1) >= 0
        if any_flat:
            ft = flat[tri]
            inside &= ~ft
            touches |= ft
        sel = np.flatnonzero(touches)
        tri, col, row, E, C, inside = tri[sel], col[sel], row[sel], E[sel], C[sel], inside[sel]
        pix = row * R + col

        # coverage: 1 for squares (half-size ½) wholly inside, 4×4 subsamples where cut
        full = (E - 0.5 * C[..., 3]).min(axis=1) >= 0
        part = np.flatnonzero(~full & ((E + 0.5 * C[..., 3]).min(axis=1) >= 0))
        if any_flat:
            ft = flat[tri]
            full &= ~ft
            part = part[~ft[part]]
        cov = full.astype(np.float64)
        if len(part):
            cov[part] = _subsample_coverage(E[part], C[part])
        coverage += np.bincount(pix, weights=cov, minlength=npix)

        # centres inside: the lowest face (pairs come in ascending face order)
        ins = np.flatnonzero(inside)
        if len(ins):
            ip = pix[ins]
            order = np.argsort(ip, kind="stable")
            ipo = ip[order]
            first = ins[order[np.r_[True, ipo[1:] != ipo[:-1]]]]
            fp = pix[first]
            unset = inside_face[fp] < 0
            inside_face[fp[unset]] = tri[first[unset]]

        # centres outside: the closest point of the closest triangle (boundary of it)
        out = np.flatnonzero(~inside)
        out = out[inside_face[pix[out]] < 0]
        if not len(out):
            continue
        ot = tri[out]
        rx = col[out, None] - A[ot, :, 0]
        ry = row[out, None] - A[ot, :, 1]
        dx = D[ot, :, 0]
        dy = D[ot, :, 1]
        t = np.clip((rx * dx + ry * dy) / len2[ot], 0.0, 1.0)
        ex = rx - t * dx
        ey = ry - t * dy
        d2e = ex * ex + ey * ey
        kmin = np.argmin(d2e, axis=1)
        r_ = np.arange(len(out))
        d2 = d2e[r_, kmin]
        tk = t[r_, kmin]
        if any_flat:   # a zero-area UV triangle: within one texel of it (Euclidean)
            okf = ~flat[ot] | (d2 <= 1.0 + 1e-9)
            out, ot, d2, tk, kmin = out[okf], ot[okf], d2[okf], tk[okf], kmin[okf]
            if not len(out):
                continue
        op = pix[out]
        order = np.lexsort((d2, op))                           # stable: ties keep face order
        opo = op[order]
        first = order[np.r_[True, opo[1:] != opo[:-1]]]
        fp = op[first]
        better = d2[first] < out_d2[fp]          # later chunks have higher faces: strict
        first, fp = first[better], fp[better]
        out_d2[fp] = d2[first]
        out_face[fp] = ot[first]
        out_edge[fp] = kmin[first]
        out_t[fp] = tk[first]

    has_inside = inside_face >= 0
    face_of = np.where(has_inside, inside_face, out_face)
    valid = face_of >= 0
    position = np.zeros((npix, 3))
    normal = np.zeros((npix, 3))
    geo = np.zeros((npix, 3))
    chart = np.full(npix, -1, dtype=np.int32)
    fn = face_normals(mesh.vertices, faces)
    charts = chart_ids(mesh)
    valid_idx = np.flatnonzero(valid)
    for c0 in range(0, len(valid_idx), _PAIR_CHUNK):      # bounded memory at any resolution
        idx = valid_idx[c0:c0 + _PAIR_CHUNK]
        f = face_of[idx]
        b = np.zeros((len(idx), 3))
        # inside: barycentrics of the centre itself
        ii = np.flatnonzero(has_inside[idx])
        if len(ii):
            p = idx[ii]
            c = coef[f[ii]]
            lam = (c[..., 0] * (p % R)[:, None] + c[..., 1] * (p // R)[:, None] + c[..., 2])
            lam = np.maximum(lam, 0.0)
            b[ii] = lam / lam.sum(axis=1, keepdims=True)
        # outside: the closest boundary point, on edge k at parameter t
        oo = np.flatnonzero(~has_inside[idx])
        if len(oo):
            p = idx[oo]
            kk = out_edge[p]
            b[oo, (kk + 1) % 3] = 1.0 - out_t[p]
            b[oo, (kk + 2) % 3] = out_t[p]
        corners = faces[f]                                        # (k, 3)
        position[idx] = np.einsum("kj,kjd->kd", b, mesh.vertices[corners])
        ns = np.einsum("kj,kjd->kd", b, mesh.normals[corners])
        length = np.linalg.norm(ns, axis=1, keepdims=True)
        ns = np.where(length > 1e-12, ns / np.maximum(length, 1e-300), fn[f])
        normal[idx] = ns
        geo[idx] = fn[f]
        chart[idx] = charts[f]
    face_of = np.where(valid, face_of, -1)
    return GBuffer(position=position.reshape(R, R, 3), normal=normal.reshape(R, R, 3),
                   geometric_normal=geo.reshape(R, R, 3), chart=chart.reshape(R, R),
                   face=face_of.reshape(R, R),
                   coverage=np.clip(coverage, 0.0, 1.0).astype(np.float32).reshape(R, R),
                   valid=valid.reshape(R, R))


def _subsample_coverage(E: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Fraction of the 4×4 subsamples of each texel inside the triangle.

    E: (p, 3) oriented edge functions at the texel centre; C: (p, 3, 4) their coefficients,
    so that E at centre + (ox, oy) is E + α·ox + β·oy.
    """
    ox, oy = np.meshgrid(_SUB_OFFSETS, _SUB_OFFSETS)
    ox = ox.reshape(-1).astype(np.float32)
    oy = oy.reshape(-1).astype(np.float32)
    e = E.astype(np.float32)
    a = C[..., 0].astype(np.float32)
    b = C[..., 1].astype(np.float32)
    inside = (e[:, 0, None] + a[:, 0, None] * ox + b[:, 0, None] * oy) >= 0
    for k in (1, 2):   # the other two edges
        inside &= (e[:, k, None] + a[:, k, None] * ox + b[:, k, None] * oy) >= 0
    return inside.mean(axis=1)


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
    from scipy.sparse import coo_matrix           # scipy on use: a fast start (issue 12)
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(m, m))
    _, labels = connected_components(graph, directed=False)
    # renumber by first face, so ids are stable and ordered
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[inverse.reshape(-1)].astype(np.int32)


def _row_ids(rows: np.ndarray) -> np.ndarray:
    """(n,) int64 id per row, equal exactly for equal rows (-0.0 == 0.0)."""
    rows = np.ascontiguousarray(np.asarray(rows, dtype=np.float64) + 0.0)
    void = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).reshape(-1)
    _, inverse = np.unique(void, return_inverse=True)
    return inverse.reshape(-1).astype(np.int64)
