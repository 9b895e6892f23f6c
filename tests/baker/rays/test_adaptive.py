"""Adaptive stopping rules by name: `--adaptive seed` is the seed's rule exactly,
`--adaptive error` stops on the estimate's own standard errors, and bake.json says which."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from baker.bundle.read import read_bundle
from baker.common.folders import sha256_file
from baker.common.errors import UserError
from baker.rays.raytrace import Occluder
from baker.rays.visibility import RaySettings, visibility_at_points, Z
from scenes.library import scene_path
from viewer.cli import main

UP = np.array([0.0, 1.0, 0.0])
MAPS = ("visibility.exr", "ao.png", "bent_normals.png", "mesh.glb")


def bake(tmp_path, *extra, name="out.vm"):
    out = tmp_path / name
    assert main(["bake", str(scene_path("sphere-over-plane")), "-o", str(out), "--quiet",
                 "--resolution", "40", "--rays", "128", *extra]) == 0
    return read_bundle(out)


def scene():
    floor = trimesh.Trimesh([[-10, 0, -10], [-10, 0, 10], [10, 0, 10], [10, 0, -10]],
                            [[0, 1, 2], [0, 2, 3]], process=False)
    ball = trimesh.creation.icosphere(3, radius=1.0)
    ball.apply_translation([0, 1.2, 0])
    return trimesh.util.concatenate([floor, ball])


def run(points, **kw):
    mesh = scene()
    occ = Occluder(mesh.vertices, mesh.faces)
    n = np.broadcast_to(UP, points.shape).copy()
    return visibility_at_points(occ, points, n, n, np.arange(len(points)), RaySettings(**kw),
                                len(points))


def points(rng, k=300):
    p = np.zeros((k, 3))
    p[:, [0, 2]] = rng.uniform(-9, 9, size=(k, 2))
    p[:k // 3, [0, 2]] /= 9   # a third under the sphere
    return p


def test_adaptive_alone_is_the_seed_rule_byte_for_byte(tmp_path):
    alone = bake(tmp_path, "--adaptive", "--batch", "16", name="a.vm")
    seed = bake(tmp_path, "--adaptive", "seed", "--batch", "16", name="s.vm")
    for f in MAPS:
        assert sha256_file(alone.path / f) == sha256_file(seed.path / f), f
    assert alone.meta["adaptive_rule"] == seed.meta["adaptive_rule"] == "seed"
    fixed = bake(tmp_path, name="f.vm")
    assert fixed.meta["adaptive"] is False and fixed.meta["adaptive_rule"] is None


def test_error_rule_is_recorded_and_differs_from_the_seed_rule(tmp_path):
    err = bake(tmp_path, "--adaptive", "error", "--batch", "16", name="e.vm")
    seed = bake(tmp_path, "--adaptive", "seed", "--batch", "16", name="s.vm")
    assert err.meta["adaptive"] is True and err.meta["adaptive_rule"] == "error"
    r = err.meta["settings"]["rays"]
    assert (r["rule"], r["v_error"], r["b_error"], r["min_rays"]) == ("error", 0.02, 6.0, 32)
    assert err.meta["rays_cast"] != seed.meta["rays_cast"]
    assert err.meta["rays_per_texel"]["max"] <= 128


def test_unknown_rule_is_refused(tmp_path, capsys):
    assert main(["bake", str(scene_path("sphere-over-plane")), "-o", str(tmp_path / "x.vm"),
                 "--adaptive", "fast"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown rule" in err[0]
    with pytest.raises(UserError, match="--adaptive"):
        RaySettings(adaptive=True, rule="fast").validate()
    with pytest.raises(UserError, match="--v-error"):
        RaySettings(v_error=float("nan")).validate()


def test_error_rule_stops_where_the_standard_errors_are_small(rng):
    p = points(rng)
    res = run(p, rays=512, adaptive=True, rule="error", batch=16, v_error=0.04, b_error=20.0,
              min_rays=32, weighting="uniform")
    assert res.rays.max() <= 512 and res.rays.min() >= 32 and np.all(res.rays % 16 == 0)
    # unoccluded texels stop at 32 rays: V's Agresti–Coull s.e. is 0.038 there, and B's angular
    # one √((1 − R̄²)/(n R̄²)) with R̄ ≈ 1/2 (uniform over the hemisphere) about 17.5°
    clear = res.visibility == 1.0
    assert clear.sum() > 50
    np.testing.assert_array_equal(res.rays[clear], 32)
    # every texel that stopped before the cap meets the V criterion at its count
    early = res.rays < 512
    n = res.rays[early].astype(float)
    k = np.round(res.visibility[early].astype(float) * n)
    nt = n + Z * Z
    pt = (k + Z * Z / 2) / nt
    assert np.all(np.sqrt(pt * (1 - pt) / nt) <= 0.04 + 1e-9)
    # partly occluded texels near the sphere need more rays than clear ones
    near = np.linalg.norm(p[:, [0, 2]], axis=1) < 1.0
    assert res.rays[near].mean() > 64


def test_error_rule_continues_the_sequence(rng):
    """A texel stopped at n rays equals a fixed n-ray bake of it."""
    p = points(rng, 120)
    res = run(p, rays=256, adaptive=True, rule="error", batch=16, v_error=0.03, b_error=8.0)
    for n in np.unique(res.rays)[:4]:
        sel = res.rays == n
        # the texel offsets are indexed by point id: rebake the same ids
        mesh = scene()
        occ = Occluder(mesh.vertices, mesh.faces)
        nn = np.broadcast_to(UP, p[sel].shape).copy()
        fixed = visibility_at_points(occ, p[sel], nn, nn, np.flatnonzero(sel), RaySettings(rays=int(n)),
                                     len(p))
        np.testing.assert_array_equal(fixed.visibility, res.visibility[sel])
        np.testing.assert_allclose(fixed.bent, res.bent[sel], atol=1e-6)


def test_adaptive_before_the_mesh_still_finds_the_mesh(tmp_path, capsys):
    """`--adaptive` takes an optional rule: `vismap bake --adaptive MESH` must not read the mesh
    as a rule; an unknown rule with a mesh, and no mesh at all, are one line each."""
    from scenes.library import scene_path
    from viewer.cli import main

    mesh = str(scene_path("open-plane"))
    out = tmp_path / "a.vm"
    assert main(["bake", "--adaptive", mesh, "-o", str(out), "--resolution", "16", "--rays", "32",
                 "--quiet"]) == 0
    assert json.loads((out / "bake.json").read_text())["adaptive_rule"] == "seed"
    capsys.readouterr()
    assert main(["bake", mesh, "--adaptive", "sometimes", "-o", str(tmp_path / "b.vm")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--adaptive 'sometimes'" in err[0]
    assert main(["bake", "--resolution", "16"]) == 2
    assert "mesh file is required" in capsys.readouterr().err
