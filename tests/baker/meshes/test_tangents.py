"""MikkTSpace corner tangents (baker.meshes.tangents) against exact answers and the reference C.

REFERENCE holds what Morten Mikkelsen's mikktspace.c (genTangSpaceDefault, as shipped in
pymikktspace 0.3.0, built here with Cython < 3 as a one-off oracle, not a dependency) gives
for `small_mesh`, rounded to 7 decimals: a UV fold (both handednesses), a zero-UV-area
triangle and a triangle with two equal positions are in it.
"""

import numpy as np
import pytest

from surfaces import grid_chart
from baker.meshes.tangents import corner_tangents


def small_mesh():
    """A 3×3-cell wavy patch: jittered UVs, a UV fold (mirrored columns), a zero-area UV
    triangle and a triangle with two equal corner positions."""
    n = 4
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x = i / (n - 1) + 0.04 * np.sin(7.0 * i + 3.0 * j)
    y = j / (n - 1) + 0.04 * np.cos(5.0 * i - 2.0 * j)
    z = 0.3 * np.sin(3.0 * x) * np.cos(2.0 * y)
    P = np.stack([x, y, z], -1).reshape(-1, 3)
    gx = -0.9 * np.cos(3.0 * x) * np.cos(2.0 * y); gy = 0.6 * np.sin(3.0 * x) * np.sin(2.0 * y)
    N = np.stack([-gx, -gy, np.ones_like(gx)], -1).reshape(-1, 3)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    u = np.abs(x - 0.55) + 0.03 * np.cos(4.0 * j)          # folds at x = 0.55: w = -1 beyond
    v = y + 0.02 * np.sin(6.0 * i)
    UV = np.stack([u, v], -1).reshape(-1, 2)
    a = (i[:-1, :-1] * n + j[:-1, :-1]).reshape(-1)
    F = np.concatenate([np.stack([a, a + n, a + n + 1], 1), np.stack([a, a + n + 1, a + 1], 1)])
    cuv = UV[F].copy()
    cuv[5, 2] = cuv[5, 1]                                    # zero UV area (group with anything)
    F = np.r_[F, [[6, 6, 7]]]                                # two equal positions (degenerate)
    cuv = np.r_[cuv, UV[[6, 6, 7]][None]]
    return P, N, F, cuv


REFERENCE = np.array([
    [-0.7430126, -0.0601122,  0.6665725, -1.0000000],
    [-0.9200107, -0.0313717,  0.3906354, -1.0000000],
    [-0.9065353, -0.2574333,  0.3345471, -1.0000000],
    [-0.8086970, -0.0477688,  0.5862826, -1.0000000],
    [-0.9065353, -0.2574333,  0.3345471, -1.0000000],
    [-0.9946423, -0.0967141,  0.0365103, -1.0000000],
    [-0.9684218, -0.0106468,  0.2490903, -1.0000000],
    [-0.9946423, -0.0967141,  0.0365103, -1.0000000],
    [-0.9778820,  0.0973039, -0.1851453, -1.0000000],
    [-0.9200107, -0.0313717,  0.3906354, -1.0000000],
    [-0.9056973, -0.0332093, -0.4226221, -1.0000000],
    [-0.9782657,  0.0297170, -0.2052147, -1.0000000],
    [-0.9065353, -0.2574333,  0.3345471, -1.0000000],
    [-0.9782657,  0.0297170, -0.2052147, -1.0000000],
    [-0.9970145, -0.0064888, -0.0769414, -1.0000000],
    [-0.9946423, -0.0967141,  0.0365103, -1.0000000],
    [-0.9970145, -0.0064888, -0.0769414, -1.0000000],
    [ 1.0000000,  0.0000000,  0.0000000, -1.0000000],
    [ 0.9043598,  0.0719252,  0.4206664,  1.0000000],
    [ 0.7429659,  0.0583482,  0.6667811,  1.0000000],
    [ 0.8396393, -0.1254176,  0.5284660,  1.0000000],
    [ 0.9707218, -0.1890795,  0.1481493,  1.0000000],
    [ 0.8396393, -0.1254176,  0.5284660,  1.0000000],
    [ 0.9783480,  0.0067246,  0.2068575,  1.0000000],
    [ 0.9978373, -0.0316050,  0.0576362,  1.0000000],
    [ 0.9783480,  0.0067246,  0.2068575,  1.0000000],
    [ 0.9576277,  0.0576209, -0.2821859,  1.0000000],
    [-0.7430126, -0.0601122,  0.6665725, -1.0000000],
    [-0.9065353, -0.2574333,  0.3345471, -1.0000000],
    [-0.8086970, -0.0477688,  0.5862826, -1.0000000],
    [-0.8086970, -0.0477688,  0.5862826, -1.0000000],
    [-0.9946423, -0.0967141,  0.0365103, -1.0000000],
    [-0.9684218, -0.0106468,  0.2490903, -1.0000000],
    [-0.9684218, -0.0106468,  0.2490903, -1.0000000],
    [-0.9778820,  0.0973039, -0.1851453, -1.0000000],
    [-0.9167480, -0.0015730, -0.3994628, -1.0000000],
    [-0.9200107, -0.0313717,  0.3906354, -1.0000000],
    [-0.9782657,  0.0297170, -0.2052147, -1.0000000],
    [-0.9065353, -0.2574333,  0.3345471, -1.0000000],
    [-0.9065353, -0.2574333,  0.3345471, -1.0000000],
    [-0.9970145, -0.0064888, -0.0769414, -1.0000000],
    [-0.9946423, -0.0967141,  0.0365103, -1.0000000],
    [-0.9946423, -0.0967141,  0.0365103, -1.0000000],
    [-0.9955066, -0.0326103,  0.0888997, -1.0000000],
    [-0.9778820,  0.0973039, -0.1851453, -1.0000000],
    [ 0.9043598,  0.0719252,  0.4206664,  1.0000000],
    [ 0.8396393, -0.1254176,  0.5284660,  1.0000000],
    [ 0.9707218, -0.1890795,  0.1481493,  1.0000000],
    [ 0.9707218, -0.1890795,  0.1481493,  1.0000000],
    [ 0.9783480,  0.0067246,  0.2068575,  1.0000000],
    [ 0.9978373, -0.0316050,  0.0576362,  1.0000000],
    [ 0.9978373, -0.0316050,  0.0576362,  1.0000000],
    [ 0.9576277,  0.0576209, -0.2821859,  1.0000000],
    [ 0.9890971,  0.1443411, -0.0291997,  1.0000000],
    [-0.9946423, -0.0967141,  0.0365103, -1.0000000],
    [-0.9946423, -0.0967141,  0.0365103, -1.0000000],
    [-0.9778820,  0.0973039, -0.1851453, -1.0000000],
]).reshape(19, 3, 4)
# corner (5, 2): a zero-area UV corner no group reaches; mikktspace.c leaves (1, 0, 0) there
UNREACHED = (5, 2)


def grid(nu, nv, surface, uv, normal):
    """(P, N, F, corner UVs) of tests/surfaces.grid_chart."""
    P, N, UV, F = grid_chart(nu, nv, surface, normal, uv)
    return P, N, F, UV[F]


def test_matches_reference_mikktspace():
    P, N, F, cuv = small_mesh()
    got = corner_tangents(P, N, F, cuv)
    reached = np.ones((19, 3), dtype=bool)
    reached[UNREACHED] = False
    np.testing.assert_allclose(got[reached], REFERENCE[reached], atol=2e-6, rtol=0)
    assert set(np.unique(REFERENCE[..., 3])) == {-1.0, 1.0}     # both handednesses tested
    # where the reference has no tangent: unit, orthogonal to the normal, its w
    t = got[UNREACHED][:3]
    assert abs(np.linalg.norm(t) - 1) < 1e-12
    n32 = N[F[UNREACHED]].astype(np.float32).astype(np.float64)   # what a glTF holds
    assert abs(t @ n32 / np.linalg.norm(n32)) < 1e-12
    assert got[UNREACHED][3] == REFERENCE[UNREACHED][3]


def _plane(facing):
    """The unit square in y = 0, u = x, v = z, wound counter-clockwise seen from `facing`·y."""
    return grid(3, 2, lambda s, t: np.stack([s, 0 * s, t], -1), lambda s, t: np.stack([s, t], -1),
                lambda s, t: np.stack([0 * s, facing + 0 * s, 0 * s], -1))


@pytest.mark.parametrize("facing, w", [(-1.0, 1.0), (1.0, -1.0)])
def test_plane_tangent_is_x_and_bitangent_is_dp_dv(facing, w):
    P, N, F, cuv = _plane(facing)
    t = corner_tangents(P, N, F, cuv)
    assert (t[..., :3] == [1.0, 0.0, 0.0]).all()                # exactly +x = dP/du
    assert (t[..., 3] == w).all()
    bitangent = t[..., 3:] * np.cross(N[F], t[..., :3])
    np.testing.assert_array_equal(bitangent, np.broadcast_to([0.0, 0.0, 1.0], bitangent.shape))


def test_mirrored_uvs_flip_handedness():
    P, N, F, cuv = _plane(-1.0)
    mirrored = cuv.copy()
    mirrored[..., 0] = 1.0 - mirrored[..., 0]                    # u = 1 - x
    t = corner_tangents(P, N, F, mirrored)
    assert (t[..., :3] == [-1.0, 0.0, 0.0]).all()               # dP/du = -x
    assert (t[..., 3] == -1.0).all()
    bitangent = t[..., 3:] * np.cross(N[F], t[..., :3])
    np.testing.assert_array_equal(bitangent, np.broadcast_to([0.0, 0.0, 1.0], bitangent.shape))


def _cylinder(nu=24, nv=3):
    """Radius 1, height 2, u around (a seam at u = 0 = 1), v up; outward normals."""
    around = lambda s: 2 * np.pi * s                             # noqa: E731
    return grid(nu, nv,
                lambda s, t: np.stack([np.cos(around(s)), 2 * t, -np.sin(around(s))], -1),
                lambda s, t: np.stack([s, t], -1),
                lambda s, t: np.stack([np.cos(around(s)), 0 * s, -np.sin(around(s))], -1))


def test_cylinder_tangents_follow_the_circumference():
    P, N, F, cuv = _cylinder()
    t = corner_tangents(P, N, F, cuv)
    theta = 2 * np.pi * cuv[..., 0]
    along = np.stack([-np.sin(theta), 0 * theta, -np.cos(theta)], -1)   # d/du of the position
    np.testing.assert_allclose(t[..., :3], along, atol=1e-6, rtol=0)   # float32 inputs
    assert (t[..., 3] == 1.0).all()                                     # v up, normals out


def _sphere(nu=16, nv=8):
    """A UV sphere, u around (a seam), v from the south pole to the north; outward normals
    (the poles are degenerate rows of the grid: triangles with two equal positions)."""
    def surface(s, t):
        th, ph = 2 * np.pi * s, np.pi * t
        return np.stack([np.sin(ph) * np.cos(th), -np.cos(ph), -np.sin(ph) * np.sin(th)], -1)
    return grid(nu, nv, surface, lambda s, t: np.stack([s, t], -1), surface)


def test_sphere_tangents_are_unit_orthogonal_and_eastward():
    P, N, F, cuv = _sphere()
    t = corner_tangents(P, N, F, cuv)
    n = N[F]
    np.testing.assert_allclose(np.linalg.norm(t[..., :3], axis=-1), 1.0, atol=1e-12)
    assert np.abs((t[..., :3] * n).sum(-1)).max() < 1e-6
    theta = 2 * np.pi * cuv[..., 0]
    east = np.stack([-np.sin(theta), 0 * theta, -np.cos(theta)], -1)
    lat = np.abs(P[F][..., 1]) < 0.999                          # away from the poles
    assert (t[..., 3][lat] == 1.0).all()
    cos = (t[..., :3] * east).sum(-1)[lat]
    seam = np.isin(cuv[..., 0][lat], (0.0, 1.0))
    assert cos[~seam].min() > np.cos(np.radians(0.5))           # interior: symmetric fans
    assert cos[seam].min() > np.cos(np.pi / 16 + 1e-9)          # seam: one-sided, ≤ half a cell
    # the seam's two sides mirror each other through its plane (z = 0): the mirror turns
    # east into west, so the reflected tangent is reversed
    left = t[..., :3][cuv[..., 0] == 0.0]
    right = t[..., :3][cuv[..., 0] == 1.0]
    key_l = np.round(P[F][cuv[..., 0] == 0.0][:, 1], 9)
    key_r = np.round(P[F][cuv[..., 0] == 1.0][:, 1], 9)
    for y in np.unique(key_l):
        a = left[key_l == y].mean(axis=0)
        b = right[key_r == y].mean(axis=0)
        if abs(y) < 0.999:
            np.testing.assert_allclose(a * [-1, -1, 1], b, atol=1e-6)


def test_invariant_to_face_order_and_corner_rotation():
    P, N, F, cuv = small_mesh()
    ref = corner_tangents(P, N, F, cuv)
    rng = np.random.default_rng(7)
    perm = rng.permutation(len(F))
    rot = (np.arange(3)[None] + rng.integers(0, 3, len(F))[:, None]) % 3
    F2 = np.take_along_axis(F[perm], rot, 1)
    cuv2 = np.take_along_axis(cuv[perm], rot[..., None], 1)
    got = corner_tangents(P, N, F2, cuv2)
    want = np.take_along_axis(ref[perm], rot[..., None], 1)
    reached = np.ones((19, 3), dtype=bool)
    reached[UNREACHED] = False
    np.testing.assert_allclose(got[np.take_along_axis(reached[perm], rot, 1)],
                               want[np.take_along_axis(reached[perm], rot, 1)], atol=1e-12)


def test_welds_by_value_not_by_index():
    """Corners equal in position, normal and UV are one vertex whatever their indices:
    a triangle soup gives the indexed mesh's tangents."""
    P, N, F, cuv = _cylinder()
    soup = corner_tangents(P[F].reshape(-1, 3), N[F].reshape(-1, 3),
                           np.arange(3 * len(F)).reshape(-1, 3), cuv)
    np.testing.assert_array_equal(soup, corner_tangents(P, N, F, cuv))


def test_zero_uv_area_triangle_joins_its_fan():
    """A flap on the plane's edge whose UVs are collinear: it contributes nothing, its corners
    on the edge join their vertices' fans (tangent +x, w = +1, as MikkTSpace's "group with
    anything" does), and its lone third corner, which no fan reaches, gets a unit tangent
    orthogonal to the normal (x here)."""
    P, N, F, cuv = _plane(-1.0)
    a = int(np.flatnonzero((P == [0.0, 0.0, 0.0]).all(1))[0])
    b = int(np.flatnonzero(np.isclose(P, [1 / 3, 0.0, 0.0]).all(1))[0])
    p = len(P)
    P = np.r_[P, [[1 / 6, 0.0, -0.5]]]
    N = np.r_[N, [[0.0, -1.0, 0.0]]]
    flap = [a, b, p] if np.cross(P[b] - P[a], P[p] - P[a])[1] < 0 else [b, a, p]
    flap_uv = np.r_[P[flap[:2]][:, [0, 2]], [[1 / 6, 0.0]]]
    F2 = np.r_[F, [flap]]
    cuv2 = np.r_[cuv, flap_uv[None]]
    t = corner_tangents(P, N, F2, cuv2)
    np.testing.assert_array_equal(t[:-1], corner_tangents(P, N, F, cuv))   # contributes nothing
    np.testing.assert_array_equal(t[-1, :2], [[1.0, 0.0, 0.0, 1.0]] * 2)   # joined the fans
    np.testing.assert_array_equal(t[-1, 2, :3], [1.0, 0.0, 0.0])          # unreached: x
    # a triangle with two equal positions (a and a copy of a) copies its vertices' corners
    P3 = np.r_[P, [P[a]]]
    N3 = np.r_[N, [N[a]]]
    twin = [a, len(P), b]
    t3 = corner_tangents(P3, N3, np.r_[F2, [twin]],
                         np.r_[cuv2, P3[twin][:, [0, 2]][None]])
    np.testing.assert_array_equal(t3[-1], [[1.0, 0.0, 0.0, 1.0]] * 3)


def test_empty_and_non_finite():
    assert corner_tangents(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3), int),
                           np.zeros((0, 3, 2))).shape == (0, 3, 4)
    P, N, F, cuv = _plane(1.0)
    cuv[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        corner_tangents(P, N, F, cuv)


def test_meshes_without_any_tangent_information():
    """All UVs equal (every triangle "group with anything") or every triangle degenerate:
    still a unit tangent orthogonal to each normal, never a crash."""
    P, N, F, cuv = _sphere(8, 4)
    for faces, uvs in ((F, np.zeros_like(cuv)), (F[:, [0, 0, 1]], cuv)):
        t = corner_tangents(P, N, faces, uvs)
        np.testing.assert_allclose(np.linalg.norm(t[..., :3], axis=-1), 1.0, atol=1e-12)
        n32 = N[faces].astype(np.float32).astype(np.float64)
        n32 /= np.linalg.norm(n32, axis=-1, keepdims=True)
        assert np.abs((t[..., :3] * n32).sum(-1)).max() < 1e-12
        assert set(np.unique(t[..., 3])) <= {-1.0, 1.0}


def test_blocks_and_threads_change_no_bit(monkeypatch):
    """The per-corner arithmetic runs by blocks of faces on threads (baker.common.parallel): any block
    size and thread count gives the same bits as one block on one thread."""
    import baker.common.parallel as parallel
    import baker.meshes.tangents as tangents

    P, N, F, cuv = _sphere()
    monkeypatch.setattr(parallel, "WORKERS", 1)
    monkeypatch.setattr(tangents, "_BLOCK", 1 << 30)
    want = corner_tangents(P, N, F, cuv)
    for block, workers in ((1, 2), (5, 3), (64, 2)):
        monkeypatch.setattr(tangents, "_BLOCK", block)
        monkeypatch.setattr(parallel, "WORKERS", workers)
        np.testing.assert_array_equal(corner_tangents(P, N, F, cuv), want)
