"""The UV-space rasteriser: exact coverage, exact positions, the conservative band."""

import numpy as np
import pytest

from baker.texels.charts import chart_ids
from baker.texels.rasterizer import rasterize
from baker.uvs.grid import texel_centres_uv
from baker.meshes.mesh import Mesh

R = 64
# an affine map from UV to object space: p = M @ (u, v) + o
M = np.array([[2.0, 0.5], [0.3, -1.5], [1.0, 0.7]])
O = np.array([0.25, -1.0, 3.0])


def make_mesh(uvs, faces, normals=None):
    uvs = np.asarray(uvs, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    verts = uvs @ M.T + O
    if normals is None:
        n = np.cross(M[:, 0], M[:, 1])
        normals = np.tile(n / np.linalg.norm(n), (len(uvs), 1))
    return Mesh(vertices=verts, faces=faces, normals=np.asarray(normals, dtype=np.float64),
                uvs=uvs, name="t", source_sha256="", skipped_degenerate=0)


def inside_uv(uv_pts, tri):
    """Independent point-in-triangle test in UV space (either winding); (n,) bool."""
    a, b, c = tri
    def cross(p, q, r):
        return (q[0] - p[0]) * (r[..., 1] - p[1]) - (q[1] - p[1]) * (r[..., 0] - p[0])
    s = np.stack([cross(a, b, uv_pts), cross(b, c, uv_pts), cross(c, a, uv_pts)])
    return (s >= 0).all(axis=0) | (s <= 0).all(axis=0)


def solve_uv(points):
    """Inverse of the affine map (least squares; exact for points on the plane)."""
    uv, *_ = np.linalg.lstsq(M, (points - O).T, rcond=None)
    return uv.T


TRI = np.array([[0.1, 0.1], [0.9, 0.22], [0.33, 0.8]])


@pytest.mark.parametrize("winding", [[0, 1, 2], [0, 2, 1]])
def test_single_triangle_inside_texels_and_affine_positions(winding):
    mesh = make_mesh(TRI, [winding])
    g = rasterize(mesh, R)
    centres = texel_centres_uv(R)
    expected_inside = inside_uv(centres, TRI)
    e1, e2 = TRI[1] - TRI[0], TRI[2] - TRI[0]
    area = 0.5 * abs(e1[0] * e2[1] - e1[1] * e2[0])
    perimeter = sum(np.linalg.norm(TRI[i] - TRI[i - 1]) for i in range(3))
    n_inside = int(expected_inside.sum())
    assert abs(n_inside - area * R * R) < perimeter * R       # within the boundary band
    # every texel centre inside the triangle is valid and takes the affine map exactly
    assert g.valid[expected_inside].all()
    assert (g.face[expected_inside] == 0).all()
    want = centres[expected_inside] @ M.T + O
    np.testing.assert_allclose(g.position[expected_inside], want, atol=1e-9, rtol=0)
    # coverage: the sum is the triangle's area in texels (4×4 subsamples: error ~ perimeter/16)
    assert abs(g.coverage.sum() - area * R * R) < perimeter * R / 8
    assert (g.coverage[expected_inside & (g.coverage < 1)].size
            < perimeter * R * 2)                             # fully covered inside the band
    assert g.coverage.max() <= 1 and g.coverage.min() >= 0
    assert (g.coverage[~g.valid] == 0).all()
    # normals: geometric normal follows the winding, shading normal is the vertex normal
    n = np.cross(M[:, 0], M[:, 1])
    n /= np.linalg.norm(n)
    sign = 1 if winding == [0, 1, 2] else -1
    np.testing.assert_allclose(g.geometric_normal[g.valid], np.tile(sign * n, (g.valid.sum(), 1)),
                               atol=1e-12)
    np.testing.assert_allclose(g.normal[g.valid], np.tile(n, (g.valid.sum(), 1)), atol=1e-12)
    assert (g.chart[g.valid] == 0).all() and (g.chart[~g.valid] == -1).all()
    assert (g.face[~g.valid] == -1).all()


def test_conservative_band_covers_every_bilinear_read_and_stays_on_the_triangle():
    mesh = make_mesh(TRI, [[0, 1, 2]])
    g = rasterize(mesh, R)
    # dense points of the triangle; bilinear sampling at each reads 4 texels
    rng = np.random.default_rng(1)
    ab = rng.random((50_000, 2))
    ab = np.where(ab.sum(axis=1, keepdims=True) > 1, 1 - ab, ab)
    pts = TRI[0] + ab[:, :1] * (TRI[1] - TRI[0]) + ab[:, 1:] * (TRI[2] - TRI[0])
    t = np.linspace(0, 1, 4_001)[:, None]
    edges = [TRI[i] + t * (TRI[(i + 1) % 3] - TRI[i]) for i in range(3)]
    pts = np.concatenate([pts, *edges])
    x = pts[:, 0] * R - 0.5
    y = (1 - pts[:, 1]) * R - 0.5
    read = np.zeros((R, R), dtype=bool)
    for dx in (0, 1):
        for dy in (0, 1):
            c = np.clip(np.floor(x).astype(int) + dx, 0, R - 1)
            r = np.clip(np.floor(y).astype(int) + dy, 0, R - 1)
            read[r, c] = True
    assert g.valid[read].all()
    # and no texel further than one texel (Chebyshev) from the triangle is valid
    # (outside the triangle the nearest point is on its boundary, sampled every 0.01 texel)
    boundary = np.concatenate(edges)
    rr, cc = np.nonzero(g.valid & ~inside_uv(texel_centres_uv(R), TRI))
    cheb = np.full(len(rr), np.inf)
    for lo in range(0, len(boundary), 2_000):
        p = boundary[lo:lo + 2_000]
        dxy = np.maximum(np.abs(cc[:, None] - (p[None, :, 0] * R - 0.5)),
                         np.abs(rr[:, None] - ((1 - p[None, :, 1]) * R - 0.5)))
        cheb = np.minimum(cheb, dxy.min(axis=1))
    assert cheb.max() <= 1.0 + 0.02
    # every valid position is a point of the triangle (barycentrics in [0, 1])
    uv = solve_uv(g.position[g.valid])
    np.testing.assert_allclose(uv @ M.T + O, g.position[g.valid], atol=1e-9)
    T_ = np.stack([TRI[1] - TRI[0], TRI[2] - TRI[0]], axis=1)
    ab = np.linalg.solve(T_, (uv - TRI[0]).T).T
    assert (ab >= -1e-9).all() and (ab.sum(axis=1) <= 1 + 1e-9).all()
    # outside texels take the closest point: no sample point of the triangle is closer
    centres = texel_centres_uv(R)[g.valid]
    d_stored = np.linalg.norm(centres - uv, axis=1)
    outside = ~inside_uv(centres, TRI)
    assert outside.sum() > 0
    for i in np.flatnonzero(outside)[::5]:
        d_best = np.linalg.norm(boundary - centres[i], axis=1).min()
        assert d_stored[i] <= d_best + 1e-12


def test_axis_aligned_quad_exact_counts_and_band():
    uvs = [[0.25, 0.25], [0.75, 0.25], [0.75, 0.75], [0.25, 0.75]]
    mesh = make_mesh(uvs, [[0, 1, 2], [0, 2, 3]])
    g = rasterize(mesh, R)
    # centres (c + ½)/64 inside [0.25, 0.75]: c = 16..47 -> 32 × 32
    cov = g.coverage
    inside = np.zeros((R, R), dtype=bool)
    inside[16:48, 16:48] = True
    assert (cov[inside] == 1).all()
    assert (cov[~inside] == 0).all()
    # conservative band: one texel around the square, exactly
    band = np.zeros((R, R), dtype=bool)
    band[15:49, 15:49] = True
    assert (g.valid == band).all()
    np.testing.assert_allclose(g.position[inside], texel_centres_uv(R)[inside] @ M.T + O,
                               atol=1e-9, rtol=0)
    # band texels are clamped onto the quad's boundary
    uv = solve_uv(g.position[band & ~inside])
    assert (uv >= 0.25 - 1e-9).all() and (uv <= 0.75 + 1e-9).all()
    on_edge = (np.isclose(uv, 0.25, atol=1e-9) | np.isclose(uv, 0.75, atol=1e-9)).any(axis=1)
    assert on_edge.all()
    # the corner texel (15, 15) takes the quad's corner (u, v) = (0.25, 0.75)
    np.testing.assert_allclose(solve_uv(g.position[15:16, 15])[0], [0.25, 0.75], atol=1e-9)
    # faces: both triangles used; the diagonal's ties are deterministic
    assert set(np.unique(g.face[g.valid])) == {0, 1}
    g2 = rasterize(mesh, R)
    assert (g2.face == g.face).all()


def test_interpolated_shading_normal_is_renormalised():
    uvs = [[0.1, 0.1], [0.9, 0.1], [0.1, 0.9]]
    normals = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    mesh = make_mesh(uvs, [[0, 1, 2]], normals=normals)
    g = rasterize(mesh, 32)
    centres = texel_centres_uv(32)
    inside = inside_uv(centres, np.array(uvs))
    uv = centres[inside]
    l1 = (uv[:, 0] - 0.1) / 0.8
    l2 = (uv[:, 1] - 0.1) / 0.8
    n = np.stack([1 - l1 - l2, l1, l2], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(g.normal[inside], n, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(g.normal[g.valid], axis=-1), 1.0, atol=1e-12)


def test_chart_ids_for_disconnected_islands():
    # two quads, disjoint in UV; the second shares 3-D positions with the first along an
    # edge (a UV seam), which must not join them
    uvs = [[0.1, 0.1], [0.4, 0.1], [0.4, 0.4], [0.1, 0.4],
           [0.6, 0.6], [0.9, 0.6], [0.9, 0.9], [0.6, 0.9]]
    faces = [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]]
    mesh = make_mesh(uvs, faces)
    ids = chart_ids(mesh)
    assert ids.dtype == np.int32
    assert list(ids) == [0, 0, 1, 1]
    g = rasterize(mesh, 32)
    assert set(np.unique(g.chart)) == {-1, 0, 1}
    assert (g.chart[g.face == 2] == 1).all() and (g.chart[g.face == 0] == 0).all()
    # same UVs for the seam vertices but different positions: separate charts too
    mesh.vertices[4:] += 10.0
    mesh.uvs[4:] = mesh.uvs[:4] + [0.5, 0]
    assert len(set(chart_ids(mesh))) == 2


def test_empty_and_offmap_triangles():
    # a triangle wholly outside the map gives nothing, and does not break the rest
    uvs = [[0.2, 0.2], [0.5, 0.2], [0.2, 0.5], [1.5, 1.5], [1.8, 1.5], [1.5, 1.8]]
    mesh = make_mesh(uvs, [[0, 1, 2], [3, 4, 5]])
    g = rasterize(mesh, 16)
    assert g.valid.any() and not (g.face == 1).any()


def test_large_resolution_runs():
    n = 60
    u, v = np.meshgrid(np.linspace(0.01, 0.99, n), np.linspace(0.01, 0.99, n))
    uvs = np.stack([u.ravel(), v.ravel()], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    mesh = make_mesh(uvs, faces)
    g = rasterize(mesh, 512)
    inside = inside_uv(texel_centres_uv(512), np.array([[0.01, 0.01], [0.99, 0.01], [0.99, 0.99]])) | \
        inside_uv(texel_centres_uv(512), np.array([[0.01, 0.01], [0.99, 0.99], [0.01, 0.99]]))
    assert g.valid[inside].all()
    np.testing.assert_allclose(g.position[inside], texel_centres_uv(512)[inside] @ M.T + O,
                               atol=1e-9, rtol=0)
    # 4×4 subsamples: at most ¼ texel of error per boundary texel; none inside (shared edges)
    assert abs(g.coverage.sum() - 0.98 ** 2 * 512 ** 2) < 4 * 0.98 * 512 / 4
    interior = np.zeros((512, 512), dtype=bool)
    interior[8:-8, 8:-8] = True
    assert (g.coverage[interior] == 1).all()


def test_zero_area_uv_triangle_is_harmless():
    # a real 3-D triangle whose UVs collapse onto a segment: no centre is inside it, texels
    # within one texel of the segment may take its (clamped) points; nothing breaks
    uvs = [[0.2, 0.2], [0.6, 0.2], [0.2, 0.6], [0.7, 0.7], [0.9, 0.9], [0.8, 0.8]]
    mesh = make_mesh(uvs, [[0, 1, 2], [3, 4, 5]])
    mesh.vertices[5] += [0, 0, 1.0]
    g = rasterize(mesh, 32)
    assert (g.face == 0).sum() > 0
    sel = g.face == 1
    assert sel.sum() > 0
    assert np.isfinite(g.position[g.valid]).all()
    assert (g.coverage[sel] == 0).all()
    np.testing.assert_allclose(np.linalg.norm(g.normal[g.valid], axis=1), 1, atol=1e-12)


def test_result_does_not_depend_on_the_chunk_size(monkeypatch):
    import baker.common.parallel as parallel
    import baker.texels.gbuffer as gbuffer
    import baker.texels.rasterizer as gb
    rng = np.random.default_rng(5)
    # a fan of overlapping, touching and tiny triangles: many ties and many chunks
    uvs = rng.random((60, 2)) * 0.8 + 0.1
    faces = rng.integers(0, 60, (40, 3))
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    mesh = make_mesh(uvs, faces)
    a = rasterize(mesh, 48)
    monkeypatch.setattr(gb, "_PAIR_CHUNK", 97)
    monkeypatch.setattr(gb, "SPAN_CHUNK", 97)
    monkeypatch.setattr(gb, "_SETUP_BLOCK", 7)
    monkeypatch.setattr(gbuffer, "GEOMETRY_CHUNK", 97)
    for workers in (1, 2, 3):                    # chunks on threads, applied in chunk order
        monkeypatch.setattr(parallel, "WORKERS", workers)
        b = rasterize(mesh, 48)
        for name in ("position", "normal", "geometric_normal", "chart", "face", "coverage", "valid"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    # centres inside several triangles take the lowest face among them
    centres = texel_centres_uv(48)
    lowest = np.full((48, 48), -1)
    for f in range(len(faces) - 1, -1, -1):
        lowest[inside_uv(centres, uvs[faces[f]])] = f
    has = lowest >= 0
    assert (a.face[has] == lowest[has]).all()


def brute_force(mesh, R):
    """Every (triangle, texel) pair tested one by one (the per-texel definition in the module
    notes, as the seed rasteriser did it): (face (R, R), coverage (R, R), barycentrics (R, R, 3))."""
    from baker.uvs.grid import texel_coordinates
    from baker.uvs.triangles import TriangleEdges

    P = texel_coordinates(mesh.uvs, R)[mesh.faces]
    edges = TriangleEdges.of(P)
    coef = edges.coefficients()
    flat = np.abs(edges.area2) <= 1e-12
    m = len(P)
    row, col = np.divmod(np.arange(R * R), R)
    face = np.full(R * R, -1)
    best = np.full(R * R, np.inf)
    cov = np.zeros(R * R)
    bary = np.zeros((R * R, 3))
    ox, oy = (g.reshape(-1).astype(np.float32) for g in np.meshgrid((np.arange(4) + 0.5) / 4 - 0.5,
                                                                     (np.arange(4) + 0.5) / 4 - 0.5))
    lo = np.floor(P.min(axis=1)) - 2
    hi = np.ceil(P.max(axis=1)) + 2
    for f in range(m):                                 # ascending faces: the lowest wins ties
        c = coef[f]
        E = c[:, 0] * col.astype(np.float64)[:, None] + c[:, 1] * row.astype(np.float64)[:, None] + c[:, 2]
        box = (col >= lo[f, 0]) & (col <= hi[f, 0]) & (row >= lo[f, 1]) & (row <= hi[f, 1])
        box &= (col >= np.ceil(P[f, :, 0].min() - 1)) & (col <= np.floor(P[f, :, 0].max() + 1))
        box &= (row >= np.ceil(P[f, :, 1].min() - 1)) & (row <= np.floor(P[f, :, 1].max() + 1))
        inside = box & (E.min(axis=1) >= 0) & ~flat[f]
        full = box & ((E - 0.5 * c[:, 3]).min(axis=1) >= 0) & ~flat[f]
        part = box & ~full & ((E + 0.5 * c[:, 3]).min(axis=1) >= 0) & ~flat[f]
        e = E.astype(np.float32)
        sub = np.ones((R * R, 16), dtype=bool)
        for k in range(3):
            sub &= (e[:, k, None] + c[k, 0].astype(np.float32) * ox + c[k, 1].astype(np.float32) * oy) >= 0
        cov += full + part * sub.mean(axis=1)
        new = inside & (best != -1)                    # not yet inside a lower face
        lam = np.maximum(E[new], 0)
        bary[new] = lam / lam.sum(axis=1, keepdims=True)
        face[new], best[new] = f, -1.0                 # -1: taken by an inside centre
        touch = box & (((E + c[:, 3]).min(axis=1) >= -1e-9) | flat[f]) & ~inside
        A, D = edges.A[f], edges.D[f]
        rx, ry = col[:, None] - A[:, 0], row[:, None] - A[:, 1]
        t = np.clip((rx * D[:, 0] + ry * D[:, 1]) / np.maximum((D ** 2).sum(axis=1), 1e-300), 0, 1)
        d2e = (rx - t * D[:, 0]) ** 2 + (ry - t * D[:, 1]) ** 2
        k = np.argmin(d2e, axis=1)
        d2 = d2e[np.arange(R * R), k]
        closer = touch & (d2 < best) & (best >= 0) & (~flat[f] | (d2 <= 1 + 1e-9))
        for j in np.flatnonzero(closer):
            b = np.zeros(3)
            b[(k[j] + 1) % 3], b[(k[j] + 2) % 3] = 1 - t[j, k[j]], t[j, k[j]]
            bary[j], face[j], best[j] = b, f, d2[j]
    return face.reshape(R, R), np.minimum(cov, 1).reshape(R, R), bary.reshape(R, R, 3)


@pytest.mark.parametrize("case", range(8))
def test_span_rasteriser_equals_every_pair_tested(case):
    """Bit for bit the per-pair definition: ties (vertices on texel centres and edges), slivers,
    nearly level edges (whose half-line ends need the texel-by-texel fallback), zero-area UVs,
    triangles off the map."""
    rng = np.random.default_rng(case)
    n = 40
    uvs = rng.random((n, 2)) * 1.2 - 0.1
    if case % 2 == 0:
        uvs = np.round(uvs * 16) / 16                         # on texel centres and edges
    if case % 4 == 1:
        uvs[n // 2:, 1] = uvs[: n // 2, 1] + rng.normal(0, 1e-7, n // 2)   # nearly level edges
        uvs[n // 2::2, 1] = np.nextafter(uvs[: n // 2:2, 1], 2.0)           # level within an ulp
    faces = rng.integers(0, n, (30, 3))
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    if case % 4 == 1:
        pairs = rng.integers(0, n // 2, (10, 2))
        faces = np.concatenate([faces, np.stack([pairs[:, 0], pairs[:, 0] + n // 2, pairs[:, 1]], 1)])
    mesh = make_mesh(uvs, faces)
    R = (16, 31, 48, 24)[case % 4]
    g = rasterize(mesh, R)
    face, cov, bary = brute_force(mesh, R)
    np.testing.assert_array_equal(g.face, face)
    np.testing.assert_array_equal(g.valid, face >= 0)
    np.testing.assert_array_equal(g.coverage, cov.astype(np.float32))
    corners = mesh.vertices[mesh.faces[np.maximum(face, 0)]]
    want = np.einsum("rcj,rcjd->rcd", bary, corners)
    np.testing.assert_allclose(g.position[face >= 0], want[face >= 0], rtol=0, atol=1e-12)


def test_texel_by_texel_fallback_gives_the_same_intervals():
    """The fallback for spans whose estimated ends miss (rare, so forced here on every span)."""
    import baker.texels.rasterizer as gb
    from baker.uvs.grid import texel_coordinates
    from baker.uvs.triangles import candidate_pairs, runs, TriangleEdges

    rng = np.random.default_rng(9)
    R = 40
    P = texel_coordinates(rng.random((60, 2)), R)[rng.integers(0, 60, (40, 3))]
    coef_t = np.ascontiguousarray(TriangleEdges.of(P).coefficients().transpose(2, 1, 0))
    lo, w, n = candidate_pairs(P, R, 1.0)
    tri, row = next(runs(lo[:, 1], np.where(w > 0, n // np.maximum(w, 1), 0), 1 << 20))
    xa = lo[tri, 0]
    xb = xa + w[tri] - 1
    names = tuple(gb._TESTS)
    fast = gb._intervals(coef_t, tri, row, xa, xb, names)
    slow = {name: [np.zeros_like(xa), np.zeros_like(xa)] for name in names}
    gb._brute_force_spans(coef_t, tri, row, xa, xb, np.arange(len(tri)), slow)
    for name in names:
        empty = fast[name][0] > fast[name][1]
        assert (empty == (slow[name][0] > slow[name][1])).all(), name
        np.testing.assert_array_equal(fast[name][0][~empty], slow[name][0][~empty], err_msg=name)
        np.testing.assert_array_equal(fast[name][1][~empty], slow[name][1][~empty], err_msg=name)
