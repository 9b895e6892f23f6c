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
(triangle, texel) candidate boxes come from baker.triangles (shared with baker.atlas).

How (issue 12): along one row of a triangle's box each test (centre inside, square inside,
square cut, square touching) is a half-line in the column x for each edge, because the
rounded edge function fl(fl(fl(α·x) + fl(β·y)) + γ) is monotone in x.  So the rasteriser
works on (triangle, row) spans: it estimates each half-line's end, confirms it with the very
expression a per-texel test evaluates (so the answers are bit-for-bit those of testing every
(triangle, texel) pair), and only expands into texels what needs per-texel work: the centres
inside (lowest face by np.minimum.at), the squares an edge cuts (4×4 subsamples) and, once
every inside centre is known, the band texels outside all triangles (closest point).  Squares
wholly inside count 1 through a difference array.  Each test runs only on the rows and columns
of the triangle's box where it can pass (`_windows`); chart ids are computed on first use.

Storage: only the covered texels — flat index (int64), face (int32), barycentrics 1 and 2
(float64: positions on map-sized triangles are exact to 1e-9, which float32 barycentrics
would round at 1e-7 of the triangle) and coverage (float32, exact: sums of sixteenths) —
32 bytes per covered texel.  Positions and normals are interpolated on demand in float64, a
tile at a time (`GBuffer.geometry`); the full (R, R) maps of older callers (`position`,
`normal`, `geometric_normal`, `chart`, `face`, `coverage`, `valid`) are built on each access.
Length: the span rasteriser (its half-line ends confirmed exactly, the rare fallback) and the
lazily expanded G-buffer belong together; split, neither reads on its own.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .mesh import Mesh, face_normals
from .parallel import ordered_map
from .triangles import TriangleEdges, candidate_pairs, corner_extent, runs

_PAIR_CHUNK = 1 << 15          # spans, or texels of spans, processed at once (bounded memory)
_SUB = 4                       # coverage subsamples per axis
_SUB_OFFSETS = (np.arange(_SUB) + 0.5) / _SUB - 0.5
_NONE = np.iinfo(np.int32).max
# the per-(triangle, texel) tests: added to the edge function (a multiple of |dx| + |dy|, the
# square's reach) and the threshold: touching (Chebyshev ≤ 1), cut (half-size ½), centre, whole
_TESTS = {"touch": (1.0, -1e-9), "part": (0.5, 0.0), "inside": (0.0, 0.0), "full": (-0.5, 0.0)}


@dataclass(eq=False)
class GBuffer:
    """The covered texels of an R × R map and the surface behind each (see the module notes)."""

    resolution: int
    texels: np.ndarray             # (k,) int64 row-major flat indices of the valid texels, ascending
    texel_face: np.ndarray         # (k,) int32 face of each
    texel_barycentric: np.ndarray  # (k, 2) float64 barycentrics 1 and 2 (0 is 1 − both)
    texel_coverage: np.ndarray     # (k,) float32 fraction of the texel inside triangles
    mesh: Mesh = field(repr=False)
    face_normal: np.ndarray = field(repr=False)   # (m, 3) float64 unit geometric normals
    _face_chart: np.ndarray | None = field(default=None, repr=False)

    @property
    def nbytes(self) -> int:
        """Bytes the G-buffer holds per covered texel, summed (its per-face arrays aside)."""
        return sum(a.nbytes for a in (self.texels, self.texel_face, self.texel_barycentric,
                                      self.texel_coverage))

    # --- the covered texels (order of `texels`), what the bake's per-texel stages work on ---
    def geometry(self, start: int = 0, stop: int | None = None, positions: bool = True):
        """(position, shading normal, geometric normal), each (n, 3) float64, of the covered
        texels texels[start:stop], interpolated now (bounded temporaries): a tile's worth.
        positions=False: the position is None (the tangent frames need only the normals)."""
        f = self.texel_face[start:stop]
        b12 = self.texel_barycentric[start:stop]
        n = len(f)
        position = np.empty((n, 3)) if positions else None
        normal = np.empty((n, 3))
        faces, fn = np.asarray(self.mesh.faces), self.face_normal
        for s in range(0, n, _PAIR_CHUNK):
            e = min(s + _PAIR_CHUNK, n)
            b = np.empty((e - s, 3))
            b[:, 1:] = b12[s:e]
            b[:, 0] = 1.0 - b12[s:e, 0] - b12[s:e, 1]
            corners = faces[f[s:e]]
            if positions:
                position[s:e] = np.einsum("kj,kjd->kd", b, self.mesh.vertices[corners])
            ns = np.einsum("kj,kjd->kd", b, self.mesh.normals[corners])
            normal[s:e] = unit_shading_normals(ns, fn[f[s:e]])
        return position, normal, fn[f]

    def for_frames(self) -> "GBuffer":
        """This G-buffer as the writer's tangent frames need it: barycentrics as float32 (24
        bytes per texel, not 32), the same arrays otherwise (so it costs 8 new bytes per texel
        while the bake still holds the texels, faces and coverage).  Float32 barycentrics move
        a frame by ~1e-7, far below the 16-bit maps' step."""
        return GBuffer(resolution=self.resolution, texels=self.texels, texel_face=self.texel_face,
                       texel_barycentric=self.texel_barycentric.astype(np.float32),
                       texel_coverage=self.texel_coverage, mesh=self.mesh,
                       face_normal=self.face_normal, _face_chart=self._face_chart)

    @property
    def texel_position(self) -> np.ndarray:
        """(k, 3) float64 surface point of each valid texel (built on each access)."""
        return self.geometry()[0]

    @property
    def texel_normal(self) -> np.ndarray:
        """(k, 3) float64 unit shading normal of each valid texel (built on each access)."""
        return self.geometry()[1]

    @property
    def texel_geometric_normal(self) -> np.ndarray:
        """(k, 3) float64 unit face normal of each valid texel."""
        return self.face_normal[self.texel_face]

    @property
    def face_chart(self) -> np.ndarray:
        """(m,) int32 chart of each face (chart_ids), computed on first use."""
        if self._face_chart is None:
            self._face_chart = chart_ids(self.mesh)
        return self._face_chart

    @property
    def texel_chart(self) -> np.ndarray:
        """(k,) int32 chart of each valid texel."""
        return self.face_chart[self.texel_face]

    # --- full (R, R) maps, built on each access ---------------------------------------------
    def full(self, values: np.ndarray, fill=0, dtype=None) -> np.ndarray:
        """Per-covered-texel values (k, ...) spread onto the (R, R, ...) map, `fill` elsewhere."""
        values = np.asarray(values)
        R = self.resolution
        out = np.full((R * R,) + values.shape[1:], fill, dtype=dtype or values.dtype)
        out[self.texels] = values
        return out.reshape((R, R) + values.shape[1:])

    @property
    def valid(self) -> np.ndarray:
        """(R, R) bool texels that hold surface values."""
        return self.full(np.ones(len(self.texels), dtype=bool), False)

    @property
    def position(self) -> np.ndarray:
        """(R, R, 3) float64 object-space surface point, 0 where empty."""
        return self.full(self.texel_position, 0.0)

    @property
    def normal(self) -> np.ndarray:
        """(R, R, 3) float64 unit shading normal, 0 where empty."""
        return self.full(self.texel_normal, 0.0)

    @property
    def geometric_normal(self) -> np.ndarray:
        """(R, R, 3) float64 unit face normal, 0 where empty."""
        return self.full(self.texel_geometric_normal, 0.0)

    @property
    def chart(self) -> np.ndarray:
        """(R, R) int32 chart id, −1 where empty."""
        return self.full(self.texel_chart, -1)

    @property
    def face(self) -> np.ndarray:
        """(R, R) int64 face index, −1 where empty."""
        return self.full(self.texel_face, -1, np.int64)

    @property
    def coverage(self) -> np.ndarray:
        """(R, R) float32 fraction of each texel inside triangles, 0 where empty."""
        return self.full(self.texel_coverage, 0.0)


def unit_shading_normals(interpolated: np.ndarray, face_normal: np.ndarray) -> np.ndarray:
    """Interpolated vertex normals (k, 3) made unit; the face normal where they cancel (length
    ≤ 1e-12).  The bake's rule, shared by the tangent frames so both see the same N."""
    length = np.linalg.norm(interpolated, axis=1, keepdims=True)
    return np.where(length > 1e-12, interpolated / np.maximum(length, 1e-300), face_normal)


def texel_coordinates(uvs: np.ndarray, resolution: int) -> np.ndarray:
    """(n, 2) UVs (OpenGL, v up) -> texel coordinates (X column, Y row), centres at integers."""
    uvs = np.asarray(uvs, dtype=np.float64)
    return np.stack([uvs[:, 0] * resolution - 0.5, (1.0 - uvs[:, 1]) * resolution - 0.5], axis=1)


def texel_centres_uv(resolution: int) -> np.ndarray:
    """(R, R, 2) UV of each texel centre (row 0 at the top)."""
    c = (np.arange(resolution) + 0.5) / resolution
    u, v = np.meshgrid(c, 1.0 - c)
    return np.stack([u, v], axis=-1)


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
        raise ValueError("rasterize needs a mesh with UVs (run baker.atlas.ensure_uvs first)")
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
            part.append((r * R + col, _subsample_coverage(e, coef_t[0][:, t], coef_t[1][:, t])))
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
                found.append(_closest(out, tri_b[s[out]], col[out], r[out], pix[out], A, D, len2, flat))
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
    face_normal: np.ndarray  # (m, 3) unit geometric normals (baker.mesh.face_normals)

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
            edges = TriangleEdges.of(P)                        # baker.triangles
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
                                            # calls, but 2 threads scale worse; measured)


def _closest(out, ot, col, row, pix, A, D, len2, flat):
    """For band pairs (triangle ot, texel centre (col, row)): the closest point of the triangle.

    Returns, one per texel of this chunk (its closest triangle, ties: the lowest face; the pairs
    come in ascending face order), (pix, d2, face, edge, t): the squared distance in texels and
    the point at parameter t along edge `edge`.  A zero-area UV triangle only within 1 texel.
    """
    rx = col[:, None] - A[ot, :, 0]
    ry = row[:, None] - A[ot, :, 1]
    dx = D[ot, :, 0]
    dy = D[ot, :, 1]
    t = np.clip((rx * dx + ry * dy) / len2[ot], 0.0, 1.0)
    ex = rx - t * dx
    ey = ry - t * dy
    d2e = ex * ex + ey * ey
    kmin = np.argmin(d2e, axis=1)
    r_ = np.arange(len(ot))
    d2 = d2e[r_, kmin]
    tk = t[r_, kmin]
    okf = ~flat[ot] | (d2 <= 1.0 + 1e-9)
    pix, ot, d2, tk, kmin = pix[okf], ot[okf], d2[okf], tk[okf], kmin[okf]
    order = np.lexsort((d2, pix))                           # stable: ties keep face order
    opo = pix[order]
    first = order[np.r_[True, opo[1:] != opo[:-1]]]
    return pix[first], d2[first], ot[first].astype(np.int32), kmin[first], tk[first]



def _subsample_coverage(E: np.ndarray, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Fraction of the 4×4 subsamples of each texel inside the triangle, float32.

    E: (3, p) oriented edge functions at the texel centre, alpha and beta (3, p) their x and
    y coefficients, so that E at centre + (ox, oy) is E + α·ox + β·oy (in float32).
    """
    ox, oy = np.meshgrid(_SUB_OFFSETS, _SUB_OFFSETS)
    ox = ox.reshape(-1).astype(np.float32)
    oy = oy.reshape(-1).astype(np.float32)
    e = E.astype(np.float32)
    a = alpha.astype(np.float32)
    b = beta.astype(np.float32)
    inside = (e[0, :, None] + a[0, :, None] * ox + b[0, :, None] * oy) >= 0
    for k in (1, 2):   # the other two edges
        inside &= (e[k, :, None] + a[k, :, None] * ox + b[k, :, None] * oy) >= 0
    count = np.bitwise_count(inside.view(np.uint64))        # 16 bools: two words of 0/1 bytes
    return (count[:, 0] + count[:, 1]).astype(np.float32) / np.float32(_SUB * _SUB)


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
    from .graph import connected_components      # numbered by first face: stable, ordered

    return connected_components(m, a, b)[1].astype(np.int32)


def _row_ids(rows: np.ndarray) -> np.ndarray:
    """(n,) int64 id per row, equal exactly for equal rows (-0.0 == 0.0)."""
    rows = np.ascontiguousarray(np.asarray(rows, dtype=np.float64) + 0.0)
    void = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).reshape(-1)
    _, inverse = np.unique(void, return_inverse=True)
    return inverse.reshape(-1).astype(np.int64)
