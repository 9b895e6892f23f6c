"""V and B per point against exact answers on analytic scenes (docs/testing.md, "How we know it works").

Tolerances come from the ray count: a binomial standard error √(V(1−V)/n) per point (the
Halton estimate does better, so 5 of them is generous), √k smaller for a mean over k points.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from baker.rays import raytrace
from baker.rays import visibility
from baker.rays.raytrace import Occluder
from baker.rays.visibility import RaySettings, visibility_at_points

UP = np.array([0.0, 1.0, 0.0])


def quad(corners) -> trimesh.Trimesh:
    return trimesh.Trimesh(np.asarray(corners, float), [[0, 1, 2], [0, 2, 3]], process=False)


def floor(size=20.0, y=0.0) -> trimesh.Trimesh:
    s = size / 2
    return quad([[-s, y, -s], [-s, y, s], [s, y, s], [s, y, -s]])  # faces +Y


def points_on_floor(k, rng, extent=1.0):
    p = np.zeros((k, 3))
    p[:, [0, 2]] = rng.uniform(-extent, extent, size=(k, 2))
    return p


def run(mesh, position, normal, geo_normal=None, **kw):
    occ = Occluder(mesh.vertices, mesh.faces, threads=kw.pop("threads", None))
    normal = np.broadcast_to(normal, position.shape).copy()
    geo = normal if geo_normal is None else np.broadcast_to(geo_normal, position.shape).copy()
    settings = RaySettings(**kw)
    ids = np.arange(len(position))
    return occ, visibility_at_points(occ, position, normal, geo, ids, settings, len(position))


def sd(v, n, k=1):
    return np.sqrt(v * (1 - v) / (n * k))


def test_open_plane_is_fully_visible(rng):
    p = points_on_floor(300, rng, 9.0)
    _, res = run(floor(), p, UP, rays=100)
    np.testing.assert_array_equal(res.visibility, 1.0)
    # one MC standard error of B's angle at n = 100 is 6.6°; Halton points do far better
    angle = np.degrees(np.arccos(np.clip(res.bent @ UP, -1, 1)))
    assert angle.mean() < 2.6 and angle.max() < 6.6


def test_origin_offset_is_what_prevents_self_hits(rng, monkeypatch):
    """Without the offset a plane's own triangle occludes its rays; with it, far from the origin too."""
    p = points_on_floor(200, rng, 9.0)
    monkeypatch.setattr(raytrace, "ORIGIN_OFFSET", 0.0)
    _, res = run(floor(), p, UP, rays=64)
    assert res.visibility.mean() < 0.9
    monkeypatch.undo()
    far = floor().apply_translation([1000.0, 250.0, -700.0])
    _, res = run(far, p + [1000.0, 250.0, -700.0], UP, rays=64)
    np.testing.assert_array_equal(res.visibility, 1.0)


def test_foot_of_wall_uniform_half_and_45_degrees(rng):
    """Floor y = 0 meets a large wall x = 0: V = ½ and B at 45° between +Y and +X (uniform)."""
    wall = quad([[0, 0, -50], [0, 50, -50], [0, 50, 50], [0, 0, 50]])  # faces +X
    base = quad([[0, 0, -50], [0, 0, 50], [50, 0, 50], [50, 0, -50]])
    mesh = trimesh.util.concatenate([wall, base])
    k, n = 400, 128
    p = np.column_stack([rng.uniform(0.01, 0.05, k), np.zeros(k), rng.uniform(-1, 1, k)])
    _, res = run(mesh, p, UP, rays=n, weighting="uniform")
    # the finite wall lets through directions over its top/sides: < 0.001 of the hemisphere here
    tol_mean = 5 * sd(0.5, n, k) + 1e-3
    assert abs(res.visibility.mean() - 0.5) < tol_mean
    assert np.abs(res.visibility - 0.5).max() < 5 * sd(0.5, n) + 1e-3
    angle_to_up = np.degrees(np.arccos(res.bent @ UP))
    assert abs(angle_to_up.mean() - 45.0) < 1.0
    assert np.abs(res.bent[:, 2]).mean() < 0.02


def sphere_scene(radius=0.5, height=1.0):
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=radius).apply_translation([0, height, 0])
    return trimesh.util.concatenate([floor(20.0), sphere])


def sphere_expected(origins, radius, center, weighting):
    """Exact blocked-fraction complement for a sphere cap fully above the horizon."""
    to_c = center - origins
    dist = np.linalg.norm(to_c, axis=1)
    sin_a = radius / dist
    cos_b = to_c[:, 1] / dist
    assert np.all(np.arcsin(sin_a) < np.arccos(cos_b) * 0 + np.pi / 2 - np.arccos(cos_b) + 1e-12)
    if weighting == "uniform":
        return np.sqrt(1 - sin_a ** 2)          # 1 − (1 − cos α)
    return 1 - sin_a ** 2 * cos_b               # 1 − sin²α cos β


@pytest.mark.parametrize("weighting", ["uniform", "cosine"])
def test_sphere_over_plane(weighting, rng):
    """Under the sphere: uniform V = cos α, cosine V = 1 − sin²α cos β (= cos²α right below); B = N
    directly below (and tilted away from the sphere elsewhere)."""
    radius, height, k, n = 0.5, 1.0, 300, 256
    mesh = sphere_scene(radius, height)
    p = points_on_floor(k, rng, 0.25)
    occ, res = run(mesh, p, UP, rays=n, weighting=weighting)
    origins = occ.offset_origins(p, np.broadcast_to(UP, p.shape))
    expected = sphere_expected(origins, radius, np.array([0, height, 0]), weighting)
    # the icosphere (subdivision 5) lies inside the true sphere by < 1e-3 of its radius
    geometric = 2e-3
    err = res.visibility - expected
    assert abs(err.mean()) < 5 * sd(expected.mean(), n, k) + geometric
    assert np.abs(err).max() < 5 * sd(expected.min(), n) + geometric
    # B leans away from the sphere: its horizontal part points away from the centre
    centre_dir = -p[:, [0, 2]]
    lean = np.sum(res.bent[:, [0, 2]] * centre_dir, axis=1)
    far = np.linalg.norm(p[:, [0, 2]], axis=1) > 0.1
    assert np.all(lean[far] < 0)


def test_sphere_directly_below_exact_values():
    radius, height, n = 0.5, 1.0, 1024
    mesh = sphere_scene(radius, height)
    p = np.zeros((64, 3))
    for weighting, exact in (("uniform", np.cos(np.arcsin(0.5))), ("cosine", np.cos(np.arcsin(0.5)) ** 2)):
        occ, res = run(mesh, p, UP, rays=n, weighting=weighting)
        delta = raytrace.ORIGIN_OFFSET * occ.diagonal
        sin_a = radius / (height - delta)
        exact = np.sqrt(1 - sin_a ** 2) if weighting == "uniform" else 1 - sin_a ** 2
        assert abs(res.visibility.mean() - exact) < 5 * sd(exact, n, 64) + 2e-3
        assert np.degrees(np.arccos(res.bent @ UP)).max() < 1.0


def test_directions_below_geometric_surface_count_as_occluded(rng):
    """Shading normal tilted γ from the face normal on an open plane: uniform V = 1 − γ/π (a lune)."""
    gamma = np.radians(30)
    n_tilt = np.array([np.sin(gamma), np.cos(gamma), 0.0])
    k, n = 200, 256
    p = points_on_floor(k, rng, 5.0)
    _, res = run(floor(), p, n_tilt, geo_normal=UP, rays=n, weighting="uniform")
    expected = 1 - gamma / np.pi
    assert abs(res.visibility.mean() - expected) < 5 * sd(expected, n, k)


def test_max_distance_ignores_far_occluders(rng):
    mesh = sphere_scene(0.5, 1.0)
    p = points_on_floor(50, rng, 0.1)
    _, near = run(mesh, p, UP, rays=64, max_distance=0.4)
    _, far = run(mesh, p, UP, rays=64, max_distance=5.0)
    np.testing.assert_array_equal(near.visibility, 1.0)
    assert far.visibility.max() < 0.95


def test_result_independent_of_threads_and_blocks(rng, monkeypatch):
    mesh = sphere_scene()
    p = points_on_floor(500, rng, 2.0)
    _, one = run(mesh, p, UP, rays=50, threads=1)
    monkeypatch.setattr(visibility, "BLOCK_RAYS", 777)
    _, two = run(mesh, p, UP, rays=50, threads=2)
    np.testing.assert_array_equal(one.visibility, two.visibility)
    np.testing.assert_array_equal(one.bent, two.bent)


def test_tiles_of_points_give_the_same_values_as_all_at_once(rng):
    """Texel i's rays depend on i alone: any split (the bake's tiles), order or dtype of the
    inputs gives the same bytes, with texel indices far into a large map."""
    mesh = sphere_scene()
    occ = Occluder(mesh.vertices, mesh.faces, threads=2)
    p = points_on_floor(600, rng, 2.0)
    n = np.tile(UP, (len(p), 1))
    ids = np.sort(rng.choice(4096 ** 2, len(p), replace=False))
    settings = RaySettings(rays=40)
    whole = visibility_at_points(occ, p, n, n, ids, settings, 4096 ** 2)
    order = rng.permutation(len(p))
    parts = [order[:250], order[250:]]
    for part in parts:
        got = visibility_at_points(occ, p[part], n[part].astype(np.float32), n[part], ids[part],
                                   settings, 4096 ** 2)
        np.testing.assert_array_equal(got.visibility, whole.visibility[part])
        np.testing.assert_array_equal(got.bent, whole.bent[part])


def test_ao_only_gives_the_same_visibility_and_no_direction(rng):
    mesh = sphere_scene()
    p = points_on_floor(200, rng, 1.0)
    _, full = run(mesh, p, UP, rays=64)
    _, ao = run(mesh, p, UP, rays=64, ao_only=True)
    np.testing.assert_array_equal(ao.visibility, full.visibility)
    np.testing.assert_array_equal(ao.bent, np.broadcast_to(UP, ao.bent.shape).astype(np.float32))
    assert not np.array_equal(full.bent, ao.bent)


def test_adaptive_stops_calm_texels_and_never_exceeds_the_cap(rng):
    mesh = sphere_scene()
    p = np.vstack([points_on_floor(100, rng, 0.3), points_on_floor(100, rng, 9.0) + [0, 0, 0]])
    far = np.linalg.norm(p[:, [0, 2]], axis=1) > 3.0
    _, res = run(mesh, p, UP, rays=400, adaptive=True, batch=16, patience=2, tolerance=0.01)
    assert res.rays.max() <= 400 and np.all(res.rays % 16 == 0)
    assert res.rays.mean() < 400
    # AO only: an unoccluded texel's V never changes, so it stops after the first batch plus
    # `patience` calm ones; texels under the sphere need more
    _, ao = run(mesh, p, UP, rays=400, adaptive=True, batch=16, patience=2, tolerance=0.01,
                ao_only=True)
    clear = ao.visibility == 1.0
    assert clear[far].sum() > 50
    np.testing.assert_array_equal(ao.rays[clear], 16 * 3)
    assert ao.rays[~far].mean() > 16 * 3
    # the texels that stopped early still agree with the fixed-ray answer
    _, fixed = run(mesh, p, UP, rays=400)
    assert np.abs(res.visibility - fixed.visibility).mean() < 0.02


def test_adaptive_continues_the_sequence(rng):
    """An adaptive texel that never settles casts exactly the fixed bake's rays, so equals it."""
    mesh = sphere_scene()
    p = points_on_floor(60, rng, 0.3)
    _, fixed = run(mesh, p, UP, rays=64)
    _, adaptive = run(mesh, p, UP, rays=64, adaptive=True, batch=16, patience=100)
    np.testing.assert_array_equal(adaptive.rays, 64)
    np.testing.assert_array_equal(adaptive.visibility, fixed.visibility)
    np.testing.assert_allclose(adaptive.bent, fixed.bent, atol=1e-6)


def test_error_rule_independent_of_threads_and_blocks(rng, monkeypatch):
    mesh = sphere_scene()
    p = points_on_floor(500, rng, 2.0)
    kw = dict(rays=256, adaptive=True, rule="error", batch=16, v_error=0.04, b_error=8.0)
    _, one = run(mesh, p, UP, threads=1, **kw)
    monkeypatch.setattr(visibility, "BLOCK_RAYS", 777)
    _, two = run(mesh, p, UP, threads=2, **kw)
    assert 0 < one.rays.min() < one.rays.max()   # the texels stopped at different counts
    np.testing.assert_array_equal(one.rays, two.rays)
    np.testing.assert_array_equal(one.visibility, two.visibility)
    np.testing.assert_array_equal(one.bent, two.bent)
