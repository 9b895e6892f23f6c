"""The vm-lights model in texture space: exact sun shadows on an analytic scene, and the lights'
visibility against ray–sphere geometry."""

from __future__ import annotations

import numpy as np
import pytest

from baker.environments import equirect
from baker.shading import shade as shading
from baker.bundle.read import read_bundle
from baker.bundle.write import write_bundle
from baker.rays.light_visibility import light_visibility
from baker.environments.lights import Light, split_environment
from baker.rays.raytrace import Occluder
from baker.shading.surface import bundle_mesh, texel_geometry

analytic = pytest.importorskip("scenes.analytic")
R = 64
RADIUS, HEIGHT = 0.5, 1.0


def _meta():
    return dict(resolution=R, rays=100, weighting="uniform", adaptive=False, seed=0, texels=0,
                rays_cast=0, seconds=0.0, rays_per_second=0.0, total_seconds=0.0,
                mesh_sha256="test-mesh", uv_source="file")


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A sphere over a plane as a bundle with V = 1, B = N (the lights' term is what is tested)."""
    from baker.texels.rasterizer import rasterize
    from baker.meshes.mesh import Mesh

    tm = analytic.sphere_over_plane(radius=RADIUS, height=HEIGHT, subdivisions=5)
    mesh = Mesh(np.asarray(tm.vertices, float), np.asarray(tm.faces), np.asarray(tm.vertex_normals, float),
                np.asarray(tm.visual.uv, float), "t", "x", 0)
    g = rasterize(mesh, R)
    V = np.ones((R, R), np.float32)
    B = np.where(g.valid[..., None], g.normal, [0.0, 1.0, 0.0]).astype(np.float32)
    path = write_bundle(tmp_path_factory.mktemp("lights") / "s.vm", tm, V, B, g.valid, _meta())
    return read_bundle(path), np.asarray(tm.metadata["center"], float)


def ray_hits_sphere(points, direction, center, radius):
    """Exact: does the ray p + t·l, t > 0, meet the sphere?  (points (n, 3), unit l)."""
    oc = center - points
    t = oc @ direction
    miss2 = (oc ** 2).sum(axis=1) - t ** 2
    return (t > 0) & (miss2 < radius ** 2), np.sqrt(np.maximum(miss2, 0.0))


@pytest.mark.parametrize("elevation_deg", [90.0, 50.0])
def test_sun_visibility_is_the_exact_shadow_of_the_sphere(scene, elevation_deg):
    bundle, center = scene
    geo = texel_geometry(bundle)
    plane = geo.mask & (np.abs(geo.position[..., 1]) < 1e-9)
    p, n = geo.position[plane], geo.geometric_normal[plane]
    e = np.radians(elevation_deg)
    l = np.array([np.cos(e), np.sin(e), 0.0])
    mesh = bundle_mesh(bundle)
    vis = light_visibility(Occluder(mesh.vertices, mesh.faces), p, n, l, np.radians(0.25), rays=16)
    hit, miss = ray_hits_sphere(p, l, center, RADIUS)
    clear = np.abs(miss - RADIUS) > 0.03          # outside the penumbra and the polygon's facets
    assert hit[clear].sum() > 20 and (~hit[clear]).sum() > 200
    np.testing.assert_array_equal(vis[clear], np.where(hit[clear], 0.0, 1.0))


def test_a_wide_light_gives_a_penumbra_between_zero_and_one(scene):
    bundle, center = scene
    geo = texel_geometry(bundle)
    plane = geo.mask & (np.abs(geo.position[..., 1]) < 1e-9)
    p, n = geo.position[plane], geo.geometric_normal[plane]
    mesh = bundle_mesh(bundle)
    occ = Occluder(mesh.vertices, mesh.faces)
    vis = light_visibility(occ, p, n, np.array([0.0, 1.0, 0.0]), np.radians(10.0), rays=64)
    r = np.hypot(p[:, 0] - center[0], p[:, 2] - center[2])
    # seen from r, the sphere covers the sun's centre for r < 0.5 and none of a 10° disc beyond
    # r = h·tan(10°) + r_s/cos(10°) ≈ 0.68; between, a partial shadow
    assert vis[r < 0.25].max() == 0.0
    assert vis[r > 0.8].min() == 1.0
    mid = vis[(r > 0.45) & (r < 0.6)]
    assert ((mid > 0.05) & (mid < 0.95)).mean() > 0.5
    again = light_visibility(occ, p, n, np.array([0.0, 1.0, 0.0]), np.radians(10.0), rays=64)
    np.testing.assert_array_equal(vis, again)                           # seeded: reproducible


def test_vm_lights_adds_the_shadowed_sun_to_the_residual_vm(scene):
    """(ρ/π)·[V·E_res(B) + P·max(0, N·l)·vis], checked on plane texels with an exact shadow."""
    bundle, center = scene
    sky = np.full((32, 64, 3), 0.5, np.float32)
    E_res = np.full_like(sky, np.float32(0.5 * np.pi))
    sun = Light(direction=(0.0, 1.0, 0.0), power=(3.0, 2.0, 1.0), angular_radius=np.radians(0.25),
                fraction=0.8)
    albedo = 0.7
    rgb = shading.shade_vm_lights(bundle, E_res, [sun], 0.0, albedo, rays=16)
    geo = texel_geometry(bundle)
    plane = geo.mask & (np.abs(geo.position[..., 1]) < 1e-9)
    r = np.hypot(geo.position[..., 0] - center[0], geo.position[..., 2] - center[2])
    base = albedo / np.pi * 0.5 * np.pi                                   # V = 1, E_res = π/2
    lit = plane & (r > RADIUS + 0.05)
    dark = plane & (r < RADIUS - 0.05)
    np.testing.assert_allclose(rgb[lit], np.broadcast_to(base + albedo / np.pi * np.array([3.0, 2.0, 1.0]),
                                                         (int(lit.sum()), 3)), rtol=1e-5)
    np.testing.assert_allclose(rgb[dark], np.full((int(dark.sum()), 3), base), rtol=1e-5)
    # rotating the environment by 90° about +Y leaves an overhead sun where it is
    np.testing.assert_allclose(shading.shade_vm_lights(bundle, E_res, [sun], np.pi / 2, albedo, rays=16)[plane],
                               rgb[plane], rtol=1e-5)
    # without lights it is the seed's VM on the residual
    np.testing.assert_array_equal(shading.shade_vm_lights(bundle, E_res, [], 0.0, albedo),
                                  shading.shade_vm(bundle, E_res, 0.0, albedo))


def test_shade_vm_lights_beats_vm_against_the_reference_under_a_sun(tmp_path):
    """A real bake of the sphere over the plane under a low sun: vm-lights is far closer to the
    ray-traced reference than the seed's VM, whose E(B) cannot know the sun is blocked."""
    from baker.shading import metrics, reference
    from baker.pipeline.bake import bake_file
    from scenes.library import scene_path

    path = bake_file(scene_path("sphere-over-plane"), tmp_path / "s.vm", resolution=48, rays=64,
                     force=True, quiet=True)
    bundle = read_bundle(path)
    d = equirect.pixel_directions(64)
    env = np.repeat((0.2 + 0.3 * np.maximum(d[..., 1:2], 0.0)).astype(np.float32), 3, axis=2)
    sun = np.array([0.6, 0.5, 0.2]) / np.linalg.norm([0.6, 0.5, 0.2])
    env[d @ sun > np.cos(np.radians(3.0))] += np.float32(300.0)
    assert len(split_environment(env).lights) == 1
    ref = reference.shade_reference(bundle, env, 0.0, samples=512, seed=1)
    mask = ref.mask
    vm = shading.shade(bundle, env, "vm").rgb
    vm_lights = shading.shade(bundle, env, "vm-lights").rgb
    err_vm = metrics.compare_maps(vm, ref.rgb, mask)["rel_rmse"]
    err_lights = metrics.compare_maps(vm_lights, ref.rgb, mask)["rel_rmse"]
    print(f"rel RMSE: vm {err_vm:.3f}, vm-lights {err_lights:.3f}, reference noise {ref.noise:.3f}")
    assert err_lights < 0.5 * err_vm, (err_lights, err_vm)


# --- command line ----------------------------------------------------------------------------------

def _sun_env_file(path, sun=True):
    from baker.common.images import write_exr

    d = equirect.pixel_directions(64)
    env = np.repeat((0.2 + 0.3 * np.maximum(d[..., 1:2], 0.0)).astype(np.float32), 3, axis=2)
    if sun:
        s = np.array([0.6, 0.5, 0.2]) / np.linalg.norm([0.6, 0.5, 0.2])
        env[d @ s > np.cos(np.radians(3.0))] += np.float32(300.0)
    write_exr(path, env, ("R", "G", "B"))
    return path


def test_filter_env_writes_the_lights_and_the_residual(tmp_path, capsys):
    from baker.environments.irradiance import read_irradiance
    from baker.environments.lights import read_lights
    from viewer.cli import main

    env = _sun_env_file(tmp_path / "sun.exr")
    out = tmp_path / "sun-irr.exr"
    assert main(["filter-env", str(env), "-o", str(out), "--no-report", "--rotation", "90"]) == 0
    text = capsys.readouterr().out
    assert "light 1:" in text and "of the power" in text
    lights = read_lights(tmp_path / "sun-irr.lights.json")
    assert len(lights) == 1 and lights[0].fraction > 0.3
    # the file describes the map as written: the sun turned by the rotation, R_y(90°)
    s = np.array([0.6, 0.5, 0.2]) / np.linalg.norm([0.6, 0.5, 0.2])
    assert np.dot(lights[0].direction, equirect.rotation_y(np.pi / 2) @ s) > np.cos(np.radians(1.0))
    E, _ = read_irradiance(out)
    E_res, _ = read_irradiance(tmp_path / "sun-irr.residual.exr")
    assert (E_res <= E + 1e-4).all() and E_res.max() < 0.5 * E.max()       # the sun is gone
    assert main(["filter-env", str(env), "-o", str(tmp_path / "no.exr"), "--no-report", "--lights", "0"]) == 0
    assert not (tmp_path / "no.lights.json").exists()
    overcast = _sun_env_file(tmp_path / "soft.exr", sun=False)
    assert main(["filter-env", str(overcast), "-o", str(tmp_path / "soft-irr.exr"), "--no-report"]) == 0
    assert "no compact light" in capsys.readouterr().out
    assert read_lights(tmp_path / "soft-irr.lights.json") == []


@pytest.mark.parametrize("flag", ["99", "-1", "nan"])
def test_lights_out_of_range_is_one_line(tmp_path, capsys, flag):
    from viewer.cli import main

    env = _sun_env_file(tmp_path / "sun.exr")
    try:
        code = main(["filter-env", str(env), "-o", str(tmp_path / "x.exr"), "--lights", flag])
    except SystemExit as exc:          # argparse's own refusal of a non-integer
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--lights" in err[0]
    assert not (tmp_path / "x.exr").exists()


def test_shade_vm_lights_is_stored_for_the_viewer(scene, tmp_path, capsys):
    import shutil

    from baker.bundle import shaded as shaded_store
    from baker.common.folders import sha256_file
    from viewer.cli import main

    bundle, _ = scene
    copy = tmp_path / "b.vm"
    shutil.copytree(bundle.path, copy)
    env = _sun_env_file(tmp_path / "sun.exr")
    assert main(["shade", str(copy), str(env), "--model", "vm-lights", "--json"]) == 0
    info = __import__("json").loads(capsys.readouterr().out)["models"]["vm-lights"]
    assert len(info["lights"]) == 1
    stored = shaded_store.find_shaded(copy, sha256_file(env), 0.0, "vm-lights")
    assert stored is not None and stored.shape == (R, R, 3) and np.isfinite(stored).all()
