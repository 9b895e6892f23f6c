"""Texture-space shading: vm, no-occlusion and the ray-traced reference, storage, the shade verb.

Bundles are written with baker.bundle.write.write_bundle from the analytic scenes, with V and B set
to their exact values (scenes.analytic), so these tests do not depend on the bake.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from baker.environments import equirect
from baker.shading import reference, shade as shading
from baker.bundle import shaded as shaded_store
from baker.bundle.read import read_bundle
from baker.bundle.write import write_bundle
from baker.common.errors import UserError
from baker.common.images import write_exr
from baker.environments.irradiance import brute_force_irradiance, irradiance_map
from baker.shading.surface import texel_geometry
from viewer.cli import main

analytic = pytest.importorskip("scenes.analytic")
R = 48
RADIUS = 0.5


def _meta(weighting):
    return dict(resolution=R, rays=100, weighting=weighting, adaptive=False, seed=0, texels=0,
                rays_cast=0, seconds=0.0, rays_per_second=0.0, total_seconds=0.0,
                mesh_sha256="test-mesh", uv_source="file")


def _geometry(tm):
    from baker.texels.rasterizer import rasterize
    from baker.meshes.mesh import Mesh

    mesh = Mesh(np.asarray(tm.vertices, float), np.asarray(tm.faces), np.asarray(tm.vertex_normals, float),
                np.asarray(tm.visual.uv, float), "t", "x", 0)
    return rasterize(mesh, R)


@pytest.fixture(scope="module")
def sphere_bundles(tmp_path_factory):
    """(uniform bundle, cosine bundle, plane mask where the analytic answer holds, V_cos)."""
    tm = analytic.sphere_over_plane(radius=RADIUS)
    g = _geometry(tm)
    plane = g.valid & (np.abs(g.position[..., 1]) < 1e-9)
    out = []
    folder = tmp_path_factory.mktemp("bundles")
    vcos = None
    for weighting in ("uniform", "cosine"):
        v, b, ok = analytic.sphere_over_plane_expected(g.position[plane], RADIUS, tm.metadata["center"], weighting)
        V = np.ones((R, R), np.float32)
        B = np.where(g.valid[..., None], g.normal, [0.0, 1.0, 0.0]).astype(np.float32)
        V[plane], B[plane] = v, b
        out.append(write_bundle(folder / f"{weighting}.vm", tm, V, B, g.valid, _meta(weighting)))
        if weighting == "cosine":
            good = plane.copy()
            good[plane] = ok
            vcos = V
    return out[0], out[1], good, vcos


@pytest.fixture(scope="module")
def plane_bundle(tmp_path_factory):
    tm = analytic.open_plane()
    g = _geometry(tm)
    V = np.ones((R, R), np.float32)
    B = np.tile(np.array([0, 1, 0], np.float32), (R, R, 1))
    return write_bundle(tmp_path_factory.mktemp("plane") / "plane.vm", tm, V, B, g.valid, _meta("uniform"))


@pytest.fixture(scope="module")
def wall_bundle(tmp_path_factory):
    """The open plane turned to face +X (a normal that rotation about +Y moves), B = N."""
    import trimesh

    tm = analytic.open_plane()
    turn = trimesh.transformations.rotation_matrix(-np.pi / 2, [0, 0, 1])  # +Y → +X
    tm = trimesh.Trimesh(tm.vertices @ turn[:3, :3].T, tm.faces, vertex_normals=tm.vertex_normals @ turn[:3, :3].T,
                         visual=tm.visual, process=False)
    g = _geometry(tm)
    assert np.allclose(g.normal[g.valid], [1, 0, 0])
    V = np.ones((R, R), np.float32)
    B = np.tile(np.array([1, 0, 0], np.float32), (R, R, 1))
    return write_bundle(tmp_path_factory.mktemp("wall") / "wall.vm", tm, V, B, g.valid, _meta("uniform"))


def clear_sky(height=64):
    envs = pytest.importorskip("scenes.environments")
    return envs.PROFILES["clear-sky"](height)


# --- vm --------------------------------------------------------------------------------------------

def _bilinear_texel(E, d):
    """Independent scalar transcription of GL_LINEAR (REPEAT in u, CLAMP in v) at direction d."""
    h, w = E.shape[:2]
    d = d / np.linalg.norm(d)
    u = (np.arctan2(d[0], -d[2]) / (2 * np.pi)) % 1.0
    v = np.arccos(np.clip(d[1], -1, 1)) / np.pi
    x, y = u * w - 0.5, min(max(v * h - 0.5, 0.0), h - 1.0)
    x0, y0 = int(np.floor(x)), min(int(np.floor(y)), h - 1)
    fx, fy = x - x0, y - y0
    y1 = min(y0 + 1, h - 1)
    at = lambda r, c: E[r, c % w].astype(np.float64)
    return ((at(y0, x0) * (1 - fx) + at(y0, x0 + 1) * fx) * (1 - fy)
            + (at(y1, x0) * (1 - fx) + at(y1, x0 + 1) * fx) * fy)


def test_vm_map_equals_per_texel_formula(sphere_bundles, rng):
    bundle = read_bundle(sphere_bundles[0])
    E = irradiance_map(clear_sky(64), (64, 32), 64)
    alpha_deg = 37.5
    rgb = shading.shade_vm(bundle, E, np.radians(alpha_deg), albedo=0.6)
    assert rgb.shape == (R, R, 3) and rgb.dtype == np.float32
    rows, cols = rng.integers(0, R, 200), rng.integers(0, R, 200)
    a = np.radians(alpha_deg)
    rot = np.array([[np.cos(-a), 0, np.sin(-a)], [0, 1, 0], [-np.sin(-a), 0, np.cos(-a)]])
    for r, c in zip(rows, cols):
        expected = 0.6 / np.pi * bundle.visibility[r, c] * _bilinear_texel(E, rot @ bundle.bent[r, c])
        np.testing.assert_allclose(rgb[r, c], expected, rtol=2e-6, atol=1e-7)


def test_vm_map_at_400_under_constant_irradiance():
    """A full 400² map, rotated: a constant E gives (ρ/π)·V·E per channel whatever B.

    (Its speed is `vismap bench`'s business: viewer/bench/env.py times shade_vm at 400².)
    """
    V = np.random.default_rng(0).random((400, 400)).astype(np.float32)
    B = np.random.default_rng(1).normal(size=(400, 400, 3))
    B = (B / np.linalg.norm(B, axis=-1, keepdims=True)).astype(np.float32)
    E = np.broadcast_to(np.array([1.0, 2.0, 3.0], np.float32), (64, 128, 3))
    rgb = shading.shade_vm_texels(V, B, E, 0.4, albedo=0.5)
    assert rgb.shape == (400, 400, 3) and rgb.dtype == np.float32
    np.testing.assert_allclose(rgb, 0.5 / np.pi * V[..., None] * np.array([1.0, 2.0, 3.0]), rtol=1e-6)


def test_no_occlusion_on_open_plane(plane_bundle):
    bundle = read_bundle(plane_bundle)
    L = clear_sky(64)
    E = irradiance_map(L, (64, 32), 64)
    rgb = shading.shade_no_occlusion(bundle, E, np.radians(20.0), albedo=1.0)
    expected = equirect.sample_bilinear(E, equirect.environment_lookup_direction(np.array([0, 1.0, 0]),
                                                                              np.radians(20.0))) / np.pi
    np.testing.assert_allclose(rgb[bundle.coverage], np.broadcast_to(expected, (bundle.coverage.sum(), 3)),
                               rtol=1e-5)


def test_no_occlusion_and_vm_rotate_a_sideways_normal(wall_bundle):
    """Normal +X under the clear sky turned by α: E(R_y(−α) X)/π, and clearly not E(R_y(+α) X)/π."""
    bundle = read_bundle(wall_bundle)
    L = clear_sky(64)
    E = irradiance_map(L, (64, 32), 64)
    alpha = np.radians(70.0)
    x = np.array([[1.0, 0, 0]])
    right = brute_force_irradiance(L, equirect.environment_lookup_direction(x, alpha))[0] / np.pi
    wrong = brute_force_irradiance(L, equirect.environment_lookup_direction(x, -alpha))[0] / np.pi
    assert np.abs(right - wrong).max() > 0.2 * np.abs(right).max()   # the control can tell them apart
    for rgb in (shading.shade_no_occlusion(bundle, E, alpha, albedo=1.0),
                shading.shade_vm(bundle, E, alpha, albedo=1.0)):
        got = rgb[bundle.coverage].mean(axis=0)
        np.testing.assert_allclose(got, right, rtol=0.02)


def test_reference_rotates_a_sideways_normal(wall_bundle):
    """Reference on the +X plane (nothing occludes it) converges to E(R_y(−α) X)/π."""
    bundle = read_bundle(wall_bundle)
    L = clear_sky(64)
    alpha = np.radians(70.0)
    res = reference.shade_reference(bundle, L, alpha, albedo=1.0, samples=64, seed=2)
    x = np.array([[1.0, 0, 0]])
    right = brute_force_irradiance(L, equirect.environment_lookup_direction(x, alpha))[0] / np.pi
    np.testing.assert_allclose(res.rgb[res.mask].mean(axis=0), right, rtol=5e-3)


# --- reference ------------------------------------------------------------------------------------

def test_reference_equals_cosine_visibility_under_constant_environment(sphere_bundles):
    """Sphere over plane, L = 1: reference = (ρ/π)·π·V_cos = the cosine VM's shading."""
    _, cos_path, good, vcos = sphere_bundles
    bundle = read_bundle(cos_path)
    L = np.ones((32, 64, 3), np.float32)
    res = reference.shade_reference(bundle, L, albedo=1.0, samples=256, seed=3)
    err = res.rgb[good, 0] - vcos[good]
    sigma = np.sqrt(np.mean((res.halves[0][:, 0] - res.halves[1][:, 0]) ** 2)) / 2   # per-texel noise
    assert abs(err.mean()) < 5 * sigma / np.sqrt(good.sum())     # unbiased
    assert 0.7 < np.sqrt(np.mean(err ** 2)) / sigma < 1.4         # and its noise estimate is honest
    vm = shading.shade_vm(bundle, irradiance_map(L, (64, 32), 32), albedo=1.0)
    np.testing.assert_allclose(vm[good, 0], vcos[good], rtol=1e-6)


def test_reference_without_occlusion_matches_irradiance_on_a_sunny_sky(plane_bundle):
    """Open plane under the clear sky (sun ≥ 10⁴ × sky), rotated: MIS converges to (ρ/π) E_α(N)."""
    bundle = read_bundle(plane_bundle)
    L = clear_sky(64)
    alpha = np.radians(100.0)
    res = reference.shade_reference(bundle, L, alpha, albedo=1.0, samples=64, seed=1)
    n = equirect.environment_lookup_direction(np.array([[0, 1.0, 0]]), alpha)
    expected = brute_force_irradiance(L, n)[0] / np.pi
    mask = res.mask
    np.testing.assert_allclose(res.rgb[mask].mean(axis=0), expected, rtol=2e-3)
    assert res.noise < 0.035    # the sun is importance-sampled (and stratified): ~2.4 % at 64 samples


def test_reference_is_deterministic_and_thread_independent(sphere_bundles):
    bundle = read_bundle(sphere_bundles[0])
    L = clear_sky(32)
    a = reference.shade_reference(bundle, L, 0.3, samples=16, seed=7, threads=1)
    b = reference.shade_reference(bundle, L, 0.3, samples=16, seed=7, threads=2)
    c = reference.shade_reference(bundle, L, 0.3, samples=16, seed=8, threads=2)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    assert not np.array_equal(a.rgb, c.rgb)


# --- storage --------------------------------------------------------------------------------------

def test_store_find_list(tmp_path, plane_bundle):
    import shutil

    path = tmp_path / "b.vm"
    shutil.copytree(plane_bundle, path)
    rgb = np.random.default_rng(0).random((R, R, 3)).astype(np.float32)
    sha = "ab" * 32
    assert shaded_store.find_shaded(path, sha, 0.0, "vm") is None
    shaded_store.store_shaded(path, sha, 360.0004, "vm", rgb, {"albedo": 0.5})
    shaded_store.store_shaded(path, sha, 90.0, "reference", 2 * rgb, {"albedo": 0.5})
    np.testing.assert_array_equal(shaded_store.find_shaded(path, sha, 0.0, "vm"), rgb)
    np.testing.assert_array_equal(shaded_store.find_shaded(path, sha, -270.0, "reference"), 2 * rgb)
    np.testing.assert_allclose(shaded_store.find_shaded(path, sha, 0.0, "vm", albedo=1.0), 2 * rgb, rtol=1e-6)
    assert shaded_store.find_shaded(path, sha, 1.0, "vm") is None
    assert shaded_store.find_shaded(path, "cd" * 32, 0.0, "vm") is None
    shaded_store.store_shaded(path, sha, 0.0, "vm", 3 * rgb)          # same key: replaced
    entries = shaded_store.list_shaded(path)
    assert sorted((e["model"], e["rotation_deg"]) for e in entries) == [("reference", 90.0), ("vm", 0.0)]
    index = json.loads((path / "shaded" / "index.json").read_text())
    assert index["version"] == 1 and len(index["entries"]) == 2
    assert "stored:" in shaded_store.describe_shaded(path)
    # a re-baked mesh makes old entries stale
    meta = json.loads((path / "bake.json").read_text())
    meta["bundle_mesh_sha256"] = "0" * 64
    (path / "bake.json").write_text(json.dumps(meta))
    assert shaded_store.list_shaded(path) == [] and shaded_store.find_shaded(path, sha, 0.0, "vm") is None


# --- the shade verb -------------------------------------------------------------------------------

@pytest.fixture
def env_file(tmp_path):
    path = tmp_path / "sky.exr"
    write_exr(path, clear_sky(32))
    return path


def test_shade_cli_vm_and_reference(sphere_bundles, env_file, tmp_path, capsys):
    import shutil

    bundle = tmp_path / "u.vm"
    shutil.copytree(sphere_bundles[0], bundle)
    out = tmp_path / "vm.exr"
    assert main(["shade", str(bundle), str(env_file), "--rotation", "30", "-o", str(out)]) == 0
    assert out.is_file() and out.with_suffix(".png").is_file()
    assert "stored in" in capsys.readouterr().out
    from baker.environments.envmap import load_environment

    sha = load_environment(env_file).sha256
    assert shaded_store.find_shaded(bundle, sha, 30.0, "vm") is not None
    assert main(["shade", str(bundle), str(env_file), "--model", "reference", "--samples", "8",
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["models"]["reference"]["samples"] == 8 and result["models"]["reference"]["noise"] > 0
    assert shaded_store.find_shaded(bundle, sha, 0.0, "reference") is not None


def test_shade_cli_compare(sphere_bundles, tmp_path, capsys):
    import shutil

    uni, cos = tmp_path / "u.vm", tmp_path / "c.vm"
    shutil.copytree(sphere_bundles[0], uni)
    shutil.copytree(sphere_bundles[1], cos)
    env = tmp_path / "white.exr"
    write_exr(env, np.ones((16, 32, 3)))
    assert main(["shade", str(uni), str(env), "--compare", "--compare-bundle", str(cos),
                 "--samples", "64", "--json"]) == 0
    rows = {r["model"]: r for r in json.loads(capsys.readouterr().out)["comparison"]["rows"]}
    assert set(rows) == {"vm (uniform)", "no-occlusion", "vm-lights (uniform)", "vm (cosine)"}
    # a white furnace has no compact light: vm-lights is the seed's VM
    assert rows["vm-lights (uniform)"]["rel_rmse"] == rows["vm (uniform)"]["rel_rmse"]
    # white furnace: no occlusion over-shades, the uniform VM too (cos α > 1 − sin²α cos β)
    assert rows["no-occlusion"]["bias"] > rows["vm (uniform)"]["bias"] > 0
    assert main(["shade", str(uni), str(env), "--compare", "--samples", "16"]) == 0
    assert "rel. RMSE" in capsys.readouterr().out


def test_shade_cli_bad_input(sphere_bundles, env_file, tmp_path, capsys):
    import shutil

    def fails(argv, needle):
        assert main(["shade", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err

    good = str(sphere_bundles[0])
    fails([str(tmp_path / "nope.vm"), str(env_file)], "no such bundle")
    fails([good, str(tmp_path / "nope.hdr")], "no such file")
    fails([good, str(env_file), "--albedo", "1.5"], "albedo")
    fails([good, str(env_file), "--samples", "2", "--model", "reference"], "--samples")
    old = tmp_path / "old.vm"
    shutil.copytree(good, old)
    meta = json.loads((old / "bake.json").read_text())
    meta["version"] = 99
    (old / "bake.json").write_text(json.dumps(meta))
    fails([str(old), str(env_file)], "version")
    other = tmp_path / "other.vm"
    shutil.copytree(good, other)
    data = bytearray((other / "mesh.glb").read_bytes())
    data[-5] ^= 0xFF
    (other / "mesh.glb").write_bytes(bytes(data))
    fails([str(other), str(env_file)], "does not match")


def test_texel_geometry_rejects_foreign_mesh(tmp_path):
    """A map whose coverage is not the mesh's own (its UVs fill only a corner) is refused."""
    import trimesh

    quad = trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [1, 0, -1], [0, 0, -1]],
                           faces=[[0, 1, 2], [0, 2, 3]], process=False)
    quad.visual = trimesh.visual.TextureVisuals(uv=np.array([[0, 0], [0.5, 0], [0.5, 0.5], [0, 0.5]]))
    full = np.ones((R, R), bool)
    path = write_bundle(tmp_path / "mixed.vm", quad, np.ones((R, R), np.float32),
                        np.tile(np.float32([0, 1, 0]), (R, R, 1)), full, _meta("uniform"))
    with pytest.raises(UserError, match="does not match"):
        texel_geometry(read_bundle(path))


def test_surface_texels_gather_the_mask_and_put_results_back(tmp_path):
    """surface_texels: texel_geometry's mask in row-major order, gathered; to_map puts (k, 3)
    values back with the gutters filled; bundle_occluder is the bundle mesh's Embree scene."""
    import trimesh

    from baker.shading.surface import bundle_occluder, surface_texels

    quad = trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [1, 0, -1], [0, 0, -1]],
                           faces=[[0, 1, 2], [0, 2, 3]], process=False)
    quad.visual = trimesh.visual.TextureVisuals(uv=np.array([[0, 0], [0.5, 0], [0.5, 0.5], [0, 0.5]]))
    mask = _geometry(quad).valid                              # a corner of the map
    bundle = read_bundle(write_bundle(tmp_path / "corner.vm", quad, np.ones((R, R), np.float32),
                                      np.tile(np.float32([0, 1, 0]), (R, R, 1)), mask, _meta("uniform")))
    geo, surface = texel_geometry(bundle), surface_texels(bundle)
    assert (~geo.mask).any() and np.array_equal(surface.mask, geo.mask)
    assert np.array_equal(surface.index, np.flatnonzero(geo.mask))
    for name in ("position", "normal", "geometric_normal"):
        assert np.array_equal(getattr(surface, name), getattr(geo, name)[geo.mask]), name
    values = np.arange(3 * len(surface.index), dtype=np.float32).reshape(-1, 3)
    rgb = surface.to_map(values)
    assert rgb.dtype == np.float32 and np.array_equal(rgb[geo.mask], values)
    assert np.isfinite(rgb).all() and (rgb[~geo.mask] > 0).all()       # gutters filled
    occluder = bundle_occluder(bundle, threads=1)
    above = surface.position[:2] + [0.0, 1.0, 0.0]
    down = np.tile([0.0, -1.0, 0.0], (2, 1))
    assert occluder.occluded(above, down).all() and not occluder.occluded(above, -down).any()


@pytest.mark.slow
def test_bench_env_quick(capsys):
    from viewer.bench import env as bench_env

    rows = bench_env.run(quick=True)
    assert len(rows) == 8 and all(r["seconds"] > 0 for r in rows)
    assert 0 < rows[-1]["noise"] < 0.2
    assert "diffuse shaded map" in capsys.readouterr().out
