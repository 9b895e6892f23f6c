"""Rasterise a mesh's UV layout into a texel G-buffer (vectorised numpy, no per-texel loops).

Each texel takes the surface values of one triangle (texel grid: uvs.grid):
  * a texel whose centre lies inside a triangle (barycentrics ≥ 0) takes that triangle, at
    the centre's own barycentrics (ties on shared edges: the lowest face index);
  * CONSERVATIVE coverage: every other texel whose square [c−1, c+1] × [r−1, r+1] meets a
    triangle (Chebyshev distance ≤ 1 texel from its centre to the triangle; these are all
    the texels that bilinear sampling anywhere on the surface reads) takes the closest point
    (Euclidean, in UV space) of its closest triangle: clamped barycentrics, so the position
    is a real point of that triangle, on its boundary (texels.coverage).
`coverage` is the fraction of the texel's square inside triangles, from 4×4 subsamples
(exact 1 for squares wholly inside one triangle), clipped to 1.  The edge functions and the
(triangle, texel) candidate boxes come from uvs.triangles (shared with the UV overlap test).

How: along one row of a triangle's box each test (centre inside, square inside, square cut,
square touching) is a half-line in the column x for each edge, because the rounded edge
function fl(fl(fl(α·x) + fl(β·y)) + γ) is monotone in x.  So the rasteriser works on
(triangle, row) spans: it estimates each half-line's end, confirms it with the very expression
a per-texel test evaluates (so the answers are bit-for-bit those of testing every (triangle,
texel) pair), and only expands into texels what needs per-texel work: the centres inside
(lowest face by np.minimum.at), the squares an edge cuts (4×4 subsamples) and, once every
inside centre is known, the band texels outside all triangles (closest point).  Squares wholly
inside count 1 through a difference array.  Each test runs only on the rows and columns of the
triangle's box where it can pass (`_windows`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..common.parallel import ordered_map
from ..meshes.faces import face_normals
from ..meshes.mesh import Mesh
from ..uvs.grid import texel_coordinates
from ..uvs.triangles import TriangleEdges, candidate_pairs, corner_extent, runs
from .coverage import closest_points, subsample_coverage
from .gbuffer import GBuffer


_PAIR_CHUNK = 1 << 15          # spans, or texels of spans, processed at once (bounded memory)


_NONE = np.iinfo(np.int32).max
# the per-(triangle, texel) tests: added to the edge function (a multiple of |dx| + |dy|, the
# square's reach) and the threshold: touching (Chebyshev ≤ 1), cut (half-size ½), centre, whole
_TESTS = {"touch": (1.0, -1e-9), "part": (0.5, 0.0), "inside": (0.0, 0.0), "full": (-0.5, 0.0)}


def _edge_values(coef_t: np.ndarray, tri: np.ndarray, col: np.ndarray, row: np.ndarray) -> np.ndarray:
    """(3, p) edge functions of triangles `tri` at texel centres (col, row), evaluated exactly as
    ((α·x) + (β·y)) + γ: every test of the rasteriser rests on this one expression."""
    x = col.astype(np.float64)
    y = row.astype(np.float64)
    e = coef_t[0][:, tri] * x
    e += coef_t[1][:, tri] * y
    e += coef_t[2][:, tri]
    return e


def _intervals(coef_t, tri, row, xa, xb, names):
    """Per (triangle, row) span: {test: (lo, hi)} int64 column intervals (empty when lo > hi)
    within [xa, xb] of the texels passing the tests `names` (module notes), exactly as
    per-texel tests.

    coef_t: the edge coefficients as (4, 3, m) (α, β, γ, reach by edge).  Per edge the
    estimated end x0 of the half-line is tested with its two neighbours, the very expression
    of a per-texel test: the end is x0 or a neighbour, or the half-line misses the row, or
    (an estimate off by more, e.g. a nearly level edge) the span is tested texel by texel.
    Arrays are (3 edges, spans), so that combining the edges is elementwise.
    """
    al, be, ga, reach = (coef_t[i][:, tri] for i in range(4))
    bpy = be * row.astype(np.float64)                        # the same product a per-texel test forms
    lo_box, hi_box = xa.astype(np.float64), xb.astype(np.float64)
    rising, falling = al > 0, al < 0
    const = ~rising & ~falling                              # α = 0: the whole row or none of it
    d = np.where(rising, 1.0, -1.0)
    big = float(1 << 40)
    back_end = np.where(rising, lo_box, hi_box)             # the row's end on the failing side
    out, bad = {}, np.zeros(len(tri), dtype=bool)
    for name in names:
        k, thr = _TESTS[name]
        shift = reach * k if k else None

        def ok(x):
            e = al * x
            e += bpy
            e += ga
            if shift is not None:
                e += shift
            return e >= thr

        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            root = (thr - (0.0 if shift is None else shift) - ga - bpy) / al
        root = np.clip(np.nan_to_num(root, nan=0.0), lo_box - 1.0, hi_box + 1.0)
        x0 = np.where(rising, np.ceil(root), np.floor(root))
        a, b, c = ok(x0), ok(x0 - d), ok(x0 + d)
        x = x0 + np.where(a, np.where(b, -d, 0.0), np.where(c, d, 2 * d))
        # a & b: the end lies further back, fine only at the row's end; ~a & ~c: further on
        back_ok = (x0 - d - back_end) * d <= 0
        fore_ok = (x0 + d - (lo_box + hi_box - back_end)) * d >= 0
        wrong = ~const & ((a & b & ~back_ok) | (~a & ~c & ~fore_ok))
        bad |= wrong[0] | wrong[1] | wrong[2]
        none = const & ~ok(np.broadcast_to(lo_box, al.shape))
        lo_e = np.where(rising, x, np.where(none, big, -big))
        hi_e = np.where(falling, x, big)
        lo = np.maximum(np.maximum(lo_e[0], lo_e[1]), np.maximum(lo_e[2], lo_box))
        hi = np.minimum(np.minimum(hi_e[0], hi_e[1]), np.minimum(hi_e[2], hi_box))
        out[name] = [lo.astype(np.int64), hi.astype(np.int64)]
    if bad.any():
        _brute_force_spans(coef_t, tri, row, xa, xb, np.flatnonzero(bad), out)
    return out


def _spans(coef_t, flat, windows, tri, row, xa, xb):
    """All four tests' intervals (see _intervals) of spans in [xa, xb].

    windows: per test but "touch", (4, m) per triangle the columns and rows x0, x1, y0, y1 of
    the texels where the test can pass (`_windows`), so that it runs on those spans and
    columns only.  A zero-area UV triangle: no centre, no area, touching its whole box.
    """
    out = _intervals(coef_t, tri, row, xa, xb, ("touch",))
    out["touch"] = [np.where(flat[tri], xa, out["touch"][0]), np.where(flat[tri], xb, out["touch"][1])]
    for name, win in windows.items():
        c = np.flatnonzero(~flat[tri] & (row >= win[2][tri]) & (row <= win[3][tri]))
        ct = tri[c]
        lo, hi = _intervals(coef_t, ct, row[c], np.maximum(xa[c], win[0][ct]),
                            np.minimum(xb[c], win[1][ct]), (name,))[name]
        full_lo, full_hi = xb + 1, xb.copy()
        full_lo[c], full_hi[c] = lo, hi
        out[name] = [full_lo, full_hi]
    return out


def _windows(extent: tuple[np.ndarray, np.ndarray], R: int) -> dict:
    """Per test, (4, m) int64 per triangle: the columns and rows x0, x1, y0, y1 outside which the
    test cannot pass, from the corners' bounding box `extent` (corner_extent).  A square
    (half-size ½) is cut only if it meets the box (one outside passes the edge-only test near a
    sharp corner, but none of its subsamples is inside: it adds nothing), a centre is inside
    only within the box and a square wholly inside only within the box shrunk by ½; the 1e-3
    texel margins keep every texel that rounding could pass (the edge functions err by ~1e-12
    texel)."""
    bmin, bmax = (np.nan_to_num(b, posinf=4 * R, neginf=-4 * R) for b in extent)
    out = {}
    for name, grow in (("part", 0.5), ("inside", 1e-3), ("full", -0.5 + 1e-3)):
        out[name] = np.stack([np.ceil(bmin[:, 0] - grow), np.floor(bmax[:, 0] + grow),
                              np.ceil(bmin[:, 1] - grow), np.floor(bmax[:, 1] + grow)]).astype(np.int64)
    return out


def _brute_force_spans(coef_t, tri, row, xa, xb, which, out):
    """The intervals of spans `which` by testing each texel of their rows (rare: see _spans)."""
    width = xb[which] - xa[which] + 1
    starts = np.cumsum(width) - width
    rep = np.repeat(np.arange(len(which)), width)
    col = xa[which][rep] + np.arange(len(rep)) - starts[rep]
    t = tri[which][rep]
    e = _edge_values(coef_t, t, col, row[which][rep])
    reach = coef_t[3][:, t]
    for name in out:
        k, thr = _TESTS[name]
        passing = ((e if not k else e + reach * k) >= thr).all(axis=0)
        lo = np.minimum.reduceat(np.where(passing, col, np.int64(1) << 40), starts)
        hi = np.maximum.reduceat(np.where(passing, col, -(np.int64(1) << 40)), starts)
        out[name][0][which] = np.maximum(lo, xa[which])
        out[name][1][which] = np.where(lo <= hi, hi, xa[which] - 1)


def _minus(a, b):
    """Interval a = (lo, hi) less the interval b ⊆ a: (lo, hi) of the parts left and right of
    b, interleaved per span (left, right, left, ...), so expanding them keeps span order."""
    lo, hi = a
    b_lo, b_hi = b
    has = b_lo <= b_hi
    left_hi = np.where(has, np.minimum(hi, b_lo - 1), hi)
    right_lo = np.where(has, np.maximum(lo, b_hi + 1), hi + 1)
    return np.stack([lo, right_lo], axis=1).reshape(-1), np.stack([left_hi, hi], axis=1).reshape(-1)


def _texels_of(lo, hi, row):
    """Yield (interval index, col, row) of every texel in the intervals [lo, hi] on `row`,
    in order, a bounded chunk at a time."""
    for i, col in runs(lo, np.maximum(hi - lo + 1, 0), _PAIR_CHUNK):
        yield i, col, row[i]


def rasterize(mesh: Mesh, resolution: int) -> GBuffer:
    """The texel G-buffer of `mesh` (which must have UVs) at `resolution` × `resolution`."""
    if mesh.uvs is None:
        raise ValueError("rasterize needs a mesh with UVs (run baker.uvs.atlas.ensure_uvs first)")
    R = int(resolution)
    if R < 1:
        raise ValueError("resolution must be positive")
    faces = np.asarray(mesh.faces, dtype=np.int64)
    setup = _TriangleSetup.of(mesh, faces, R)
    A, D, flat, coef_t, len2 = setup.A, setup.D, setup.flat, setup.coef_t, setup.len2
    lo, w, rows, windows = setup.lo, setup.w, setup.rows, setup.windows

    npix = R * R
    inside_face = np.full(npix, _NONE, dtype=np.int32)   # lowest face whose inside holds the centre
    whole = np.zeros(npix + 1, dtype=np.int32)           # difference array: squares wholly inside
    partial = np.zeros(npix, dtype=np.float32)           # subsampled squares (sums of 1/16: exact)
    band_spans = []                                      # (tri, row, lo, hi): touching, not inside

    def span_work(chunk):
        """A chunk of spans' intervals and partly covered texels: pure, so chunks run on
        every core; what they add to the shared maps is applied below, in chunk order."""
        tri, row = chunk
        xa = lo[tri, 0]
        iv = _spans(coef_t, flat, windows, tri, row, xa, xa + w[tri] - 1)
        p_lo, p_hi = _minus(iv["part"], iv["full"])
        two = np.repeat(np.arange(len(tri)), 2)
        part = []
        for s, col, r in _texels_of(p_lo, p_hi, row[two]):
            t = tri[two[s]]
            e = _edge_values(coef_t, t, col, r)
            part.append((r * R + col, subsample_coverage(e, coef_t[0][:, t], coef_t[1][:, t])))
        b_lo, b_hi = _minus(iv["touch"], iv["inside"])
        keep = b_lo <= b_hi
        band = tuple(a[keep].astype(np.int32) for a in (tri[two], row[two], b_lo, b_hi))
        return tri, row, iv["inside"], iv["full"], part, band

    spans = runs(lo[:, 1], rows, SPAN_CHUNK)                   # spans, ascending faces
    for tri, row, (i_lo, i_hi), (f_lo, f_hi), part, band in ordered_map(span_work, spans):
        tri32 = tri.astype(np.int32)
        for s, col, r in _texels_of(i_lo, i_hi, row):
            np.minimum.at(inside_face, r * R + col, tri32[s])
        has = f_lo <= f_hi
        np.add.at(whole, (row * R + f_lo)[has], 1)
        np.add.at(whole, (row * R + f_hi + 1)[has], -1)
        for pix, cov in part:            # sums of sixteenths: exact in any order
            np.add.at(partial, pix, cov)
        band_spans.append(band)

    # the band: texels touching a triangle whose centre is inside none take the closest point
    found = []
    for tri_b, row_b, b_lo, b_hi in band_spans:
        for s, col, r in _texels_of(b_lo, b_hi, row_b):
            pix = r * R + col
            out = np.flatnonzero(inside_face[pix] == _NONE)
            if len(out):
                found.append(closest_points(out, tri_b[s[out]], col[out], r[out], pix[out], A, D, len2, flat))
    del band_spans
    valid = inside_face != _NONE
    if found:
        op, d2, face_b, edge_b, t_b = (np.concatenate(x) for x in zip(*found))
        order = np.lexsort((d2, op))                  # stable: ties keep the lowest face
        opo = op[order]
        first = order[np.r_[True, opo[1:] != opo[:-1]]]
        op, face_b, edge_b, t_b = op[first], face_b[first], edge_b[first], t_b[first]
        valid[op] = True
    else:
        op = np.zeros(0, dtype=np.int64)
    texels = np.flatnonzero(valid)
    del valid
    np.cumsum(whole[:-1], dtype=np.int32, out=whole[:-1])     # squares wholly inside, per texel
    cov = partial[texels]
    cov += whole[texels]
    np.minimum(cov, np.float32(1.0), out=cov)
    del whole, partial
    face = inside_face[texels]
    del inside_face
    in_texel = face != _NONE
    bary = np.empty((len(texels), 2))
    ii = np.flatnonzero(in_texel)

    def centre_barycentrics(s: int) -> None:    # inside: barycentrics of the centre itself
        idx = ii[s:s + _PAIR_CHUNK]
        p = texels[idx]
        lam = np.maximum(_edge_values(coef_t, face[idx], p % R, p // R), 0.0)
        total = lam[0] + lam[1] + lam[2]
        bary[idx, 0] = lam[1] / total
        bary[idx, 1] = lam[2] / total

    for _ in ordered_map(centre_barycentrics, range(0, len(ii), _PAIR_CHUNK)):
        pass                                     # disjoint rows of bary: any order
    if len(op):                                   # outside: the closest point, on edge k at t
        j = np.searchsorted(texels, op)
        face[j] = face_b
        b = np.zeros((len(op), 3))
        b[np.arange(len(op)), (edge_b + 1) % 3] = 1.0 - t_b
        b[np.arange(len(op)), (edge_b + 2) % 3] = t_b
        bary[j] = b[:, 1:]
    return GBuffer(resolution=R, texels=texels, texel_face=face, texel_barycentric=bary,
                   texel_coverage=cov, mesh=mesh, face_normal=setup.face_normal)


@dataclass
class _TriangleSetup:
    """What the rasteriser needs per triangle (edges, edge functions, candidate boxes, test
    windows, face normals), computed by blocks of triangles on every core into whole-mesh
    arrays: each value is a function of its own triangle, so the blocks change no bit, and
    a block's temporaries stay in cache (at 1 M triangles: 4x less time than whole arrays)."""

    A: np.ndarray            # (m, 3, 2) edge starts
    D: np.ndarray            # (m, 3, 2) edge vectors
    flat: np.ndarray         # (m,) zero UV area
    coef_t: np.ndarray       # (4, 3, m) edge functions (TriangleEdges.by_edge)
    len2: np.ndarray         # (m, 3) squared edge lengths (≥ 1e-300)
    lo: np.ndarray           # (m, 2) candidate box origin (triangles.candidate_pairs, pad 1)
    w: np.ndarray            # (m,) its columns
    rows: np.ndarray         # (m,) its rows
    windows: dict            # per test, (4, m) (_windows)
    face_normal: np.ndarray  # (m, 3) unit geometric normals (baker.meshes.faces.face_normals)

    @classmethod
    def of(cls, mesh: Mesh, faces: np.ndarray, R: int) -> "_TriangleSetup":
        m = len(faces)
        corners = texel_coordinates(mesh.uvs, R)               # per vertex: (n, 2)
        out = cls(A=np.empty((m, 3, 2)), D=np.empty((m, 3, 2)), flat=np.empty(m, dtype=bool),
                  coef_t=np.empty((4, 3, m)), len2=np.empty((m, 3)),
                  lo=np.empty((m, 2), dtype=np.int64), w=np.empty(m, dtype=np.int64),
                  rows=np.empty(m, dtype=np.int64),
                  windows={k: np.empty((4, m), dtype=np.int64) for k in ("part", "inside", "full")},
                  face_normal=np.empty((m, 3)))

        def block(s: int) -> None:                            # disjoint slices: thread-safe
            e = min(s + _SETUP_BLOCK, m)
            P = corners[faces[s:e]]                            # (b, 3, 2)
            edges = TriangleEdges.of(P)                        # baker.uvs.triangles
            out.A[s:e], out.D[s:e] = edges.A, edges.D
            out.flat[s:e] = np.abs(edges.area2) <= 1e-12
            out.coef_t[:, :, s:e] = edges.by_edge()
            out.len2[s:e] = np.maximum(edges.D[..., 0] ** 2 + edges.D[..., 1] ** 2, 1e-300)
            extent = corner_extent(P)
            lo, w, n = candidate_pairs(P, R, 1.0, extent)
            out.lo[s:e], out.w[s:e] = lo, w
            out.rows[s:e] = np.where(w > 0, n // np.maximum(w, 1), 0)
            for k, win in _windows(extent, R).items():
                out.windows[k][:, s:e] = win
            out.face_normal[s:e] = face_normals(mesh.vertices, faces[s:e])

        for _ in ordered_map(block, range(0, m, _SETUP_BLOCK)):
            pass
        return out


_SETUP_BLOCK = 1 << 16       # triangles per block of the per-triangle setup


SPAN_CHUNK = _PAIR_CHUNK                    # spans a chunk of span_work takes (2¹⁷: fewer
