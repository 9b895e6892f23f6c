"""The project's own scenes: the face mask, the analytic meshes, the procedural environments."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from baker.environments.equirect import exact_pixel_solid_angles, pixel_directions
from baker.common.images import read_image
from scenes import analytic, environments, facemask, library

LUMA = np.array([0.2126, 0.7152, 0.0722])


@pytest.fixture(scope="module")
def mask() -> trimesh.Trimesh:
    return facemask.make_face_mask()


def _boundary_edges(mesh: trimesh.Trimesh) -> np.ndarray:
    """Directed boundary edges (as they appear in their one face), (k, 2)."""
    edges = mesh.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    once = trimesh.grouping.group_rows(np.sort(edges, axis=1), require_count=1)
    return edges[once]


def _uv_signed_areas(mesh: trimesh.Trimesh) -> np.ndarray:
    t = mesh.visual.uv[mesh.faces]
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def _segments_cross(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Proper crossings between segments p (n, 2, 2) and q (m, 2, 2): (n, m) bool."""
    def orient(a, b, c):
        return np.sign((b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1])
                       - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0]))
    a, b = p[:, None, 0], p[:, None, 1]
    c, d = q[None, :, 0], q[None, :, 1]
    return (orient(a, b, c) * orient(a, b, d) < 0) & (orient(c, d, a) * orient(c, d, b) < 0)


def _uv_coverage_counts(mesh: trimesh.Trimesh, samples: int = 4000) -> np.ndarray:
    """How many UV triangles contain each of a grid of sample points (brute force)."""
    side = int(np.sqrt(samples))
    g = (np.arange(side) + 0.5) / side
    pts = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    t = mesh.visual.uv[mesh.faces]
    counts = np.zeros(len(pts), dtype=int)
    for k in range(0, len(t), 512):
        tri = t[k:k + 512]
        a, b, c = tri[:, 0][None], tri[:, 1][None], tri[:, 2][None]
        p = pts[:, None]
        def cross(o, u, v):
            return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (v[..., 0] - o[..., 0])
        inside = (cross(a, b, p) > 0) & (cross(b, c, p) > 0) & (cross(c, a, p) > 0)
        counts += inside.sum(axis=1)
    return counts


# ----------------------------------------------------------------------------- face mask
def test_mask_triangle_count(mask):
    assert abs(len(mask.faces) - facemask.SEED_TRIANGLES) <= 0.02 * facemask.SEED_TRIANGLES


def test_mask_is_open_and_clean(mask):
    assert not mask.is_watertight
    assert len(_boundary_edges(mask)) > 100
    scale = mask.scale
    assert mask.area_faces.min() > 1e-9 * scale ** 2
    # no edge of length ~0 and no repeated vertex in a face
    assert (np.diff(np.sort(mask.faces, axis=1), axis=1) > 0).all()
    # every edge is used by one or two faces (manifold), consistently wound
    assert mask.is_winding_consistent
    assert np.isfinite(mask.vertices).all()
    extent = mask.bounds[1] - mask.bounds[0]
    assert extent[1] == pytest.approx(1.0, abs=1e-3)


def test_mask_faces_plus_z(mask):
    assert (mask.face_normals[:, 2] > 0).all()        # a height field wound CCW seen from +Z
    assert mask.vertex_normals[:, 2].mean() > 0.7
    n = np.linalg.norm(mask.vertex_normals, axis=1)
    assert np.allclose(n, 1.0, atol=1e-6)


def test_mask_uvs_injective(mask):
    uv = mask.visual.uv
    assert uv.shape == (len(mask.vertices), 2)
    assert uv.min() >= 0.0 and uv.max() <= 1.0
    assert (_uv_signed_areas(mask) > 0).all()          # no flipped or degenerate UV triangle
    # the boundary is one simple loop in UV: with no flips, the UV map is then injective
    edges = _boundary_edges(mask)
    assert len(np.unique(edges[:, 0])) == len(edges)   # each boundary vertex starts one edge
    seg = uv[edges]
    crosses = _segments_cross(seg, seg)
    assert not crosses.any()
    # the directed boundary encloses exactly the sum of the triangle areas, once
    enclosed = 0.5 * np.sum(seg[:, 0, 0] * seg[:, 1, 1] - seg[:, 1, 0] * seg[:, 0, 1])
    assert enclosed == pytest.approx(_uv_signed_areas(mask).sum(), rel=1e-9)


def test_mask_has_concavities(mask):
    v = mask.vertices
    for sx in (-1.0, 1.0):
        centre = np.array([sx * 0.145, 0.065])
        d = np.linalg.norm(v[:, :2] - centre, axis=1)
        socket = v[d < 0.02, 2].mean()
        ring = v[(d > 0.08) & (d < 0.10), 2].mean()
        assert ring - socket > 0.03                     # the socket is deep
    # Laplacian: plenty of vertices clearly below their neighbourhood's average height
    nbr = mask.vertex_neighbors
    avg = np.array([v[n, 2].mean() if len(n) else z for n, z in zip(nbr, v[:, 2])])
    assert (avg - v[:, 2] > 2e-4).sum() > 500


def test_mask_deterministic():
    a = library.mesh_bytes("face-mask")
    b = library.mesh_bytes("face-mask")
    assert a == b
    m1, m2 = facemask.make_face_mask(), facemask.make_face_mask()
    assert np.array_equal(m1.vertices, m2.vertices) and np.array_equal(m1.faces, m2.faces)


# ----------------------------------------------------------------------------- analytic meshes
def _check_uvs(mesh):
    uv = mesh.visual.uv
    assert uv.min() >= 0.0 and uv.max() <= 1.0
    assert (_uv_signed_areas(mesh) > 0).all()
    assert _uv_coverage_counts(mesh).max() <= 1         # no point covered twice


def test_open_plane():
    m = analytic.open_plane(size=2.0, n=8)
    assert len(m.faces) == 2 * 64
    assert np.allclose(m.vertices[:, 1], 0.0)
    assert np.allclose(m.face_normals, [0, 1, 0])
    assert np.allclose(m.vertex_normals, [0, 1, 0])
    _check_uvs(m)


def test_floor_and_wall():
    m = analytic.floor_and_wall()
    c = m.triangles_center
    uvc = m.visual.uv[m.faces].mean(axis=1)
    floor = np.isclose(m.face_normals[:, 1], 1.0)
    wall = np.isclose(m.face_normals[:, 0], 1.0)
    assert (floor | wall).all()
    assert np.allclose(c[floor, 1], 0.0) and (c[floor, 0] > 0).all()
    assert np.allclose(c[wall, 0], 0.0)
    u0, v0, u1, v1 = analytic.FLOOR_UV
    assert ((uvc[floor, 0] > u0) & (uvc[floor, 0] < u1) & (uvc[floor, 1] > v0) & (uvc[floor, 1] < v1)).all()
    u0, v0, u1, v1 = analytic.WALL_UV
    assert ((uvc[wall, 0] > u0) & (uvc[wall, 0] < u1)).all()
    _check_uvs(m)
    # exact answers: → ½ and 45° at the foot of the wall; the finite wall's deficit is small
    v, b = analytic.floor_and_wall_expected([[1e-6, 0, 0], [0.1, 0, 0.3]])
    assert v[0] == pytest.approx(0.5, abs=1e-6)
    assert np.degrees(np.arctan2(b[0, 0], b[0, 1])) == pytest.approx(45.0, abs=1e-4)
    assert 0.5 < v[1] < 0.51
    vc, _ = analytic.floor_and_wall_expected([[1e-6, 0, 0]], weighting="cosine")
    assert vc[0] == pytest.approx(0.5, abs=1e-6)


def test_sphere_over_plane():
    r, h = 0.5, 1.0
    m = analytic.sphere_over_plane(radius=r, height=h, subdivisions=4)
    centre = np.array([0.0, h, 0.0])
    on_plane = np.isclose(m.vertices[:, 1], 0.0)
    dist = np.linalg.norm(m.vertices[~on_plane] - centre, axis=1)
    assert np.allclose(dist, r)
    assert np.allclose(m.vertex_normals[~on_plane], (m.vertices[~on_plane] - centre) / r)
    plane_faces = on_plane[m.faces].all(axis=1)
    assert np.allclose(m.face_normals[plane_faces], [0, 1, 0])
    # sphere faces wound outwards
    fc = m.triangles_center[~plane_faces] - centre
    assert (np.einsum("ij,ij->i", fc, m.face_normals[~plane_faces]) > 0).all()
    _check_uvs(m)
    # exact values directly below the centre (α = 30°): uniform cos α, cosine cos²α, B = N
    v, b, ok = analytic.sphere_over_plane_expected([[0, 0, 0]], r, centre, "uniform")
    assert ok[0] and v[0] == pytest.approx(np.cos(np.pi / 6)) and np.allclose(b, [[0, 1, 0]])
    v, b, ok = analytic.sphere_over_plane_expected([[0, 0, 0]], r, centre, "cosine")
    assert v[0] == pytest.approx(np.cos(np.pi / 6) ** 2) and np.allclose(b, [[0, 1, 0]])
    # validity: always, for a sphere above the plane; not for one that dips below it
    _, _, ok = analytic.sphere_over_plane_expected([[3.0, 0, 0], [30.0, 0, 0]], r, centre)
    assert ok.all()
    _, _, ok = analytic.sphere_over_plane_expected([[3.0, 0, 0]], r, [0.0, 0.3, 0.0])
    assert not ok[0]


def test_sphere_expected_matches_quadrature():
    """V and B by brute-force quadrature over the hemisphere, against the closed forms."""
    r, centre = 0.5, np.array([0.0, 1.0, 0.0])
    p = np.array([[0.6, 0.0, 0.2]])
    n = 1000
    theta = (np.arange(n) + 0.5) / n * (np.pi / 2)
    phi = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * np.pi
    T, P = np.meshgrid(theta, phi, indexing="ij")
    d = np.stack([np.sin(T) * np.cos(P), np.cos(T), np.sin(T) * np.sin(P)], -1)
    dw = np.sin(T) * (np.pi / 2 / n) * (2 * np.pi / (2 * n))
    c = centre - p[0]
    D = np.linalg.norm(c)
    blocked = (d @ (c / D)) >= np.sqrt(1 - (r / D) ** 2)
    for weighting, w in (("uniform", dw), ("cosine", dw * d[..., 1])):
        vis = ~blocked
        v_q = (w * vis).sum() / w.sum()
        b_q = (d * (w * vis)[..., None]).sum(axis=(0, 1))
        b_q /= np.linalg.norm(b_q)
        v, b, ok = analytic.sphere_over_plane_expected(p, r, centre, weighting)
        assert ok[0]
        assert v[0] == pytest.approx(v_q, abs=2e-4)
        assert np.degrees(np.arccos(np.clip(b[0] @ b_q, -1, 1))) < 0.05


# ----------------------------------------------------------------------------- environments
@pytest.fixture(scope="module")
def envs():
    return {name: f(256) for name, f in environments.PROFILES.items()}


def test_environments_shape_and_values(envs):
    for name, img in envs.items():
        assert img.shape == (256, 512, 3) and img.dtype == np.float32, name
        assert np.isfinite(img).all() and (img >= 0).all(), name


def test_overcast_low_range(envs):
    lum = envs["overcast"] @ LUMA
    assert lum.max() / lum.min() < 10
    assert lum[0].mean() > lum[100].mean() > lum[200].mean()     # zenith > near horizon > ground


def test_clear_sky_sun(envs):
    img = envs["clear-sky"]
    lum = img @ LUMA
    d = pixel_directions(256)
    s = environments.sun_direction()
    assert np.degrees(np.arcsin(s[1])) == pytest.approx(environments.SUN_ELEVATION_DEG)
    sun = (d @ s) > np.cos(np.radians(environments.SUN_RADIUS_DEG) + 3 * np.pi / 256)
    # the brightest pixel is where the sun direction says (checks the equirect convention)
    j, i = np.unravel_index(np.argmax(lum), lum.shape)
    assert np.degrees(np.arccos(np.clip(d[j, i] @ s, -1, 1))) < environments.SUN_RADIUS_DEG
    sky = lum[~sun & (d[..., 1] > 0)]
    assert lum.max() / sky.max() >= 1e4
    # the disc is at least a couple of pixels across
    assert (lum > 0.5 * lum.max()).sum() >= 9
    w = exact_pixel_solid_angles(256)
    frac = (lum * w)[sun].sum() / (lum * w).sum()
    assert 0.5 <= frac <= 0.8
    # anti-aliased: the sun's power matches radiance × disc solid angle at two resolutions
    omega = 2 * np.pi * (1 - np.cos(np.radians(environments.SUN_RADIUS_DEG)))
    for height, image in ((256, img), (128, environments.clear_sky(128))):
        dd = pixel_directions(height)
        near = (dd @ s) > np.cos(np.radians(environments.SUN_RADIUS_DEG) + 3 * np.pi / height)
        bg = environments._clear_sky_background(dd[near]) @ LUMA
        power = ((image[near] @ LUMA - bg) * exact_pixel_solid_angles(height)[near]).sum()
        expected = environments.SUN_RADIANCE * (np.array([1.0, 0.96, 0.90]) @ LUMA) * omega
        assert power == pytest.approx(expected, rel=0.03)


def test_interior_has_several_lights(envs):
    lum = envs["interior"] @ LUMA
    labels, count = ndimage.label(lum > 5.0)
    assert count >= 5
    assert np.median(lum) < 0.2                     # dim room, bright lights
    assert lum.max() > 100 * np.median(lum)


def test_write_environment(tmp_path):
    path = environments.write_environment("overcast", tmp_path / "o.exr", height=32)
    pixels, attrs = read_image(path)
    assert pixels.shape == (32, 64, 3)
    assert attrs["channelnames"] == ("R", "G", "B")
    assert np.allclose(pixels, environments.overcast(32))
    with pytest.raises(KeyError):
        environments.write_environment("nope", tmp_path / "x.exr")


# ----------------------------------------------------------------------------- library
def test_scene_path_caches_and_round_trips(tmp_path, monkeypatch):
    monkeypatch.setenv("VISMAP_CACHE", str(tmp_path / "cache"))
    assert set(library.SCENE_NAMES) == set(library.MESH_NAMES) | set(library.ENVIRONMENT_NAMES)
    assert library.DEFAULT_MESH in library.MESH_NAMES
    assert library.DEFAULT_ENVIRONMENT in library.ENVIRONMENT_NAMES
    for name in ("floor-wall", "sphere-over-plane", "face-mask"):
        path = library.scene_path(name)
        assert path.parent == tmp_path / "cache" and path.suffix == ".glb"
        assert f"-v{library.VERSIONS[name]}" in path.name
        mtime = path.stat().st_mtime_ns
        assert library.scene_path(name) == path and path.stat().st_mtime_ns == mtime   # cached
        loaded = trimesh.load(path, process=False)
        geoms = list(loaded.geometry.values()) if isinstance(loaded, trimesh.Scene) else [loaded]
        assert len(geoms) == 1
        got, want = geoms[0], library.make_mesh(name)
        assert np.array_equal(got.faces, want.faces)
        assert np.allclose(got.vertices, want.vertices, atol=1e-6)
        assert np.allclose(got.visual.uv, want.visual.uv, atol=1e-6)        # v flipped back
        assert np.allclose(got.vertex_normals, want.vertex_normals, atol=1e-5)
    path = library.scene_path("interior")
    assert path.suffix == ".exr"
    pixels, _ = read_image(path)
    assert np.allclose(pixels, environments.interior(library.ENVIRONMENT_HEIGHT))
    assert not list((tmp_path / "cache").glob(".*"))     # no temporary files left behind
    with pytest.raises(KeyError):
        library.scene_path("no-such-scene")
