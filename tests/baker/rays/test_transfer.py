"""The shadowed SH transfer of the bake (baker.rays.visibility, `transfer`) against exact answers:
an open plane's T_k is the clamped cosine's projection Â_l Y_k(N); under a sphere straight
above, the hemisphere less a cap; under a constant environment Σ T_k L_k = π V (cosine);
the fast sums equal the basis; the transfer follows the tiles, the checkpoint and the two
sides, and the bundle keeps it (half floats) in a version-3 bundle while one without it stays
version 2.

Tolerances come from the ray count: the estimator's own standard deviation per coefficient
(by quadrature over the hemisphere), 5 of them per point, √k smaller for a mean over k points.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from baker.common.sh import (clamped_cosine_coefficients, clamped_cosine_zonal, sh_basis,
                             weighted_basis_sums, _k)
from baker.rays.raytrace import Occluder
from baker.rays.visibility import RaySettings, two_sided_visibility, visibility_at_points
from bake_runs import interrupt_after, small_tiles  # noqa: F401 (small_tiles: a fixture)

UP = np.array([0.0, 1.0, 0.0])


def quad(corners) -> trimesh.Trimesh:
    return trimesh.Trimesh(np.asarray(corners, float), [[0, 1, 2], [0, 2, 3]], process=False)


def run(mesh, position, normal, **kw):
    occ = Occluder(mesh.vertices, mesh.faces)
    normal = np.broadcast_to(normal, position.shape).copy()
    return occ, visibility_at_points(occ, position, normal, normal, np.arange(len(position)),
                                     RaySettings(transfer=True, **kw), len(position))


def _hemisphere(n_normal, nz=200, nphi=400):
    """Gauss–Legendre × uniform quadrature of the hemisphere about unit n: (dirs, weights)."""
    z, w = np.polynomial.legendre.leggauss(nz)
    z, w = (z + 1) / 2, w / 2
    phi = 2 * np.pi * (np.arange(nphi) + 0.5) / nphi
    t = np.cross(n_normal, [0.0, 0.0, 1.0] if abs(n_normal[2]) < 0.9 else [1.0, 0.0, 0.0])
    t /= np.linalg.norm(t)
    b = np.cross(n_normal, t)
    r = np.sqrt(1 - z * z)
    d = (r[:, None, None] * (np.cos(phi)[None, :, None] * t + np.sin(phi)[None, :, None] * b)
         + z[:, None, None] * n_normal)
    return d.reshape(-1, 3), (w[:, None] * np.full(nphi, 2 * np.pi / nphi)).reshape(-1), np.repeat(z, nphi)


def _estimator_sd(normal, weighting, rays):
    """Per coefficient, the standard deviation of one point's estimate of T_k on an open plane."""
    d, w, cos = _hemisphere(normal)
    y = sh_basis(d)
    f = (np.pi * y) if weighting == "cosine" else (2 * np.pi * cos[:, None] * y)
    pdf = cos / np.pi if weighting == "cosine" else np.full_like(cos, 1 / (2 * np.pi))
    mean = (f * (w * pdf)[:, None]).sum(0)
    var = (f * f * (w * pdf)[:, None]).sum(0) - mean ** 2
    return np.sqrt(np.maximum(var, 0) / rays)


@pytest.mark.parametrize("weighting", ["cosine", "uniform"])
@pytest.mark.parametrize("normal", [UP, np.array([1.0, 0.0, 0.0])])
def test_open_plane_is_the_clamped_cosine(weighting, normal, rng):
    """A floor (+Y) and a wall (+X): every band and order, m ≠ 0 included.  Nothing is blocked,
    so the control variate leaves the exact Â_l Y_k(N) (float32 rounding)."""
    k, n = 200, 256
    p = rng.uniform(-5, 5, size=(k, 3))
    if normal[1]:
        p[:, 1], mesh = 0.0, quad([[-20, 0, -20], [-20, 0, 20], [20, 0, 20], [20, 0, -20]])
    else:
        p[:, 0], mesh = 0.0, quad([[0, -20, -20], [0, 20, -20], [0, 20, 20], [0, -20, 20]])
    _, res = run(mesh, p, normal, rays=n, weighting=weighting)
    assert res.transfer.shape == (k, 25) and res.transfer.dtype == np.float32
    exact = clamped_cosine_coefficients(normal)
    sd = _estimator_sd(normal, weighting, n)
    err = res.transfer - exact
    assert np.abs(err).max() < 1e-6 < 1e-3 * sd.max()     # a plain estimate errs by ~sd


def test_under_a_sphere_straight_above_the_cap_is_missing():
    """Right below a sphere of radius r at height h, the visible set is the hemisphere less the
    cap cos θ > cos α = √(1 − (r/h)²) about +Y: T_l0 = 2π K_l0 ∫_0^{cos α} P_l(z) z dz, the rest 0."""
    radius, height = 0.5, 1.0
    sphere = trimesh.creation.icosphere(subdivisions=6, radius=radius).apply_translation([0, height, 0])
    floor = quad([[-20, 0, -20], [-20, 0, 20], [20, 0, 20], [20, 0, -20]])
    mesh = trimesh.util.concatenate([floor, sphere])
    p = np.zeros((4, 3))
    occ, res = run(mesh, p, UP, rays=4096, weighting="cosine", seed=7)
    origin = occ.offset_origins(p, np.broadcast_to(UP, p.shape))[0]
    cos_a = np.sqrt(1 - (radius / (height - origin[1])) ** 2)
    z, w = np.polynomial.legendre.leggauss(30)
    z, w = (z + 1) / 2 * cos_a, w / 2 * cos_a
    exact = np.zeros(25)
    for l in range(5):
        p_l = np.polynomial.legendre.Legendre.basis(l)(z)
        exact[l * l + l] = 2 * np.pi * _k(l, 0) * np.sum(w * p_l * z)
    sd = _estimator_sd(UP, "cosine", 4096)
    # the icosphere lies inside the true sphere by < 2.5e-4 of its radius: the cap by ~5e-4
    assert np.all(np.abs(res.transfer - exact) <= 5 * sd + 2e-3)
    assert exact[0] < 0.9 * clamped_cosine_coefficients(UP)[0]      # the cap matters


@pytest.mark.parametrize("weighting", ["cosine", "uniform"])
def test_the_control_variate_is_the_plain_estimate_in_the_mean(weighting, rng, monkeypatch):
    """Around a sphere, the blocked-rays form T = Â Y(N) − Σ_blocked and the plain visible-rays
    form Σ_visible (the same rays) agree in the mean over 300 points on a ring (equal in
    distribution up to their azimuth: bands 0 and the zonal terms are compared), and the
    blocked form spreads less."""
    from baker.rays import visibility as vis_module

    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.5).apply_translation([0, 1.0, 0])
    floor = quad([[-20, 0, -20], [-20, 0, 20], [20, 0, 20], [20, 0, -20]])
    mesh = trimesh.util.concatenate([floor, sphere])
    ring = rng.uniform(0, 2 * np.pi, 300)
    p = np.column_stack([0.6 * np.cos(ring), np.zeros(300), 0.6 * np.sin(ring)])
    _, ours = run(mesh, p, UP, rays=64, weighting=weighting)
    monkeypatch.setattr(vis_module, "_transfer_sum", lambda visible, world, normal, w:
                        _sum_over(visible, world, normal, w))
    _, plain = run(mesh, p, UP, rays=64, weighting=weighting)
    zonal = [0, 2, 6, 12, 20]                                   # m = 0: the same at every azimuth
    a, b = ours.transfer[:, zonal], plain.transfer[:, zonal]
    assert np.all(np.abs(a.mean(0) - b.mean(0)) <= 5 * b.std(0) / np.sqrt(300) + 1e-4)
    assert np.all(a.std(0) <= b.std(0))
    assert ours.visibility.min() < 0.95                         # the sphere blocks some rays


def _sum_over(mask, world, normal, weighting):
    """Σ over the rays in `mask` of Y_k(ω)(N·ω)/pdf(ω), by the basis itself (float64)."""
    y = sh_basis(world)
    if weighting == "cosine":
        w = np.pi * mask
    else:
        w = 2 * np.pi * mask * np.maximum(np.einsum("ksj,kj->ks", world, normal), 0)
    return np.einsum("ks,ksj->kj", w, y)


def test_constant_environment_gives_pi_v_for_a_cosine_bake(rng):
    """Σ_k T_k L_k with L = const: only k = 0, T_0 L_0 = (π Y_0 V)(4π Y_0 L) = π V L."""
    radius, height = 0.5, 1.0
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=radius).apply_translation([0, height, 0])
    floor = quad([[-20, 0, -20], [-20, 0, 20], [20, 0, 20], [20, 0, -20]])
    p = np.zeros((300, 3))
    p[:, [0, 2]] = rng.uniform(-1.5, 1.5, size=(300, 2))
    _, res = run(trimesh.util.concatenate([floor, sphere]), p, UP, rays=100, weighting="cosine")
    L0 = 4 * np.pi * sh_basis(UP)[0] * 1.0                      # a constant L = 1, projected
    np.testing.assert_allclose(res.transfer[:, 0] * L0, np.pi * res.visibility, rtol=2e-6)
    assert res.visibility.min() < 0.9                           # some of it is occluded


def test_fast_sums_equal_the_basis(rng):
    d = rng.normal(size=(37, 300, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    w = rng.random((37, 300))
    exact = np.einsum("ks,ksj->kj", w, sh_basis(d))
    got = weighted_basis_sums(w, d)
    assert np.abs(got - exact).max() < 3e-6 * np.abs(exact).max()


def test_adaptive_and_fixed_agree_on_a_plane(rng):
    """Adaptive texels stop at different counts; each one's T is still its own mean."""
    p = rng.uniform(-5, 5, size=(100, 3))
    p[:, 1] = 0
    floor = quad([[-20, 0, -20], [-20, 0, 20], [20, 0, 20], [20, 0, -20]])
    _, res = run(floor, p, UP, rays=256, adaptive=True, batch=16)
    assert res.rays.min() < 256
    exact = clamped_cosine_coefficients(UP)
    sd = _estimator_sd(UP, "cosine", int(res.rays.min()))
    assert np.all(np.abs(res.transfer - exact).max(axis=0) <= 5 * sd + 1e-5)


def test_two_sided_keeps_the_open_side_transfer(rng):
    """A floor with a lid just below it: the front (+Y) is open, the back (−Y) is shut."""
    floor = quad([[-20, 0, -20], [-20, 0, 20], [20, 0, 20], [20, 0, -20]])
    lid = quad([[-20, -0.1, -20], [20, -0.1, -20], [20, -0.1, 20], [-20, -0.1, 20]])
    mesh = trimesh.util.concatenate([floor, lid])
    occ = Occluder(mesh.vertices, mesh.faces)
    p = np.zeros((8, 3))
    p[:, [0, 2]] = rng.uniform(-2, 2, size=(8, 2))
    down = np.tile(-UP, (8, 1))
    res, back = two_sided_visibility(occ, p, down, down, np.arange(8), RaySettings(rays=64, transfer=True),
                                     8, np.ones(8, dtype=bool))
    assert back.all()
    assert res.transfer[:, 0] == pytest.approx(clamped_cosine_coefficients(UP)[0], rel=1e-5)
    assert res.transfer[:, 2] == pytest.approx(clamped_cosine_coefficients(UP)[2], rel=1e-5)


def test_no_transfer_unless_asked(rng):
    p = np.zeros((4, 3))
    floor = quad([[-20, 0, -20], [-20, 0, 20], [20, 0, 20], [20, 0, -20]])
    occ = Occluder(floor.vertices, floor.faces)
    n = np.tile(UP, (4, 1))
    res = visibility_at_points(occ, p, n, n, np.arange(4), RaySettings(rays=16), 4)
    assert res.transfer is None
    assert clamped_cosine_zonal()[0] == pytest.approx(np.pi)


# ------------------------------------------------------------- through the bake and the bundle

RES, RAYS = 64, 16


def _bake_cli(out, *extra):
    from scenes.library import scene_path
    from viewer.cli import main

    return main(["bake", str(scene_path("sphere-over-plane")), "-o", str(out), "--quiet",
                 "--resolution", str(RES), "--rays", str(RAYS), *extra])


def test_the_maps_do_not_depend_on_the_tile_size():
    from baker.pipeline.bake import BakeSettings, bake_mesh
    from scenes.library import scene_path

    settings = BakeSettings(resolution=RES, rays=RaySettings(rays=RAYS, transfer=True), blur=1.0)
    one = bake_mesh(scene_path("sphere-over-plane"), settings)
    other = bake_mesh(scene_path("sphere-over-plane"), settings, prepared=one.baked, tile_texels=1024)
    assert other.meta["tiles"]["count"] > 1 and one.transfer.shape == (RES, RES, 25)
    assert np.array_equal(one.transfer, other.transfer)
    assert np.isfinite(one.transfer).all() and one.meta["transfer"]["coefficients"] == 25
    assert "transfer" in one.meta["settings"]["rays"]


def test_the_bundle_keeps_it_in_half_floats_as_version_3(tmp_path):
    from baker.bundle.read import read_bundle
    from baker.pipeline.bake import BakeSettings, bake_mesh
    from scenes.library import scene_path

    assert _bake_cli(tmp_path / "t.vm", "--transfer") == 0
    assert _bake_cli(tmp_path / "plain.vm") == 0
    with_t, plain = read_bundle(tmp_path / "t.vm"), read_bundle(tmp_path / "plain.vm")
    assert with_t.meta["version"] == 3 and plain.meta["version"] == 2
    assert plain.transfer is None and not (tmp_path / "plain.vm" / "transfer.exr").exists()
    assert "transfer" not in plain.meta["settings"]["rays"] and "transfer" not in plain.meta
    np.testing.assert_array_equal(with_t.visibility, plain.visibility)
    mem = bake_mesh(scene_path("sphere-over-plane"),
                    BakeSettings(resolution=RES, rays=RaySettings(rays=RAYS, transfer=True)))
    # half floats: 11 significant bits, so at most 2⁻¹¹ of each value (and of the subnormals' step)
    err = np.abs(with_t.transfer - mem.transfer)
    assert np.all(err <= np.abs(mem.transfer) * 2.0 ** -11 + 2.0 ** -24)
    assert err.max() > 0                                         # it is half, not float


def test_a_kept_version_2_bundle_still_reads():
    from pathlib import Path

    from baker.bundle.read import read_bundle

    kept = read_bundle(Path(__file__).resolve().parents[2] / "golden" / "scene.vm")
    assert kept.meta["version"] == 2 and kept.transfer is None


def test_an_interrupted_transfer_bake_resumes_to_the_same_bytes(tmp_path, monkeypatch, small_tiles):
    from baker.common.folders import sha256_file

    assert _bake_cli(tmp_path / "whole.vm", "--transfer") == 0
    count = interrupt_after(monkeypatch, 2)
    out = tmp_path / "b.vm"
    assert _bake_cli(out, "--transfer") == 130
    assert _bake_cli(out, "--transfer") == 0
    assert len(count) == 4                                       # 2, then the 2 left
    for f in ("transfer.exr", "visibility.exr"):
        assert sha256_file(out / f) == sha256_file(tmp_path / "whole.vm" / f), f


def test_a_corrupt_transfer_file_is_one_line(tmp_path):
    from baker.bundle.read import read_bundle
    from baker.common.errors import UserError
    from baker.common.images import write_exr

    assert _bake_cli(tmp_path / "t.vm", "--transfer") == 0
    bad = np.full((RES, RES, 25), np.nan, dtype=np.float32)
    write_exr(tmp_path / "t.vm" / "transfer.exr", bad, tuple(f"T{k:02d}" for k in range(25)),
              {"vismap:version": 3})
    with pytest.raises(UserError, match="transfer.exr: holds NaN"):
        read_bundle(tmp_path / "t.vm")


def test_the_estimate_counts_the_transfer_maps():
    from baker.pipeline.bake import BakeSettings
    from baker.pipeline.costs import TRANSFER_BYTES_PER_TEXEL, estimate_bake

    plain = estimate_bake(1000, BakeSettings(resolution=1024))
    with_t = estimate_bake(1000, BakeSettings(resolution=1024, rays=RaySettings(transfer=True)))
    assert with_t.peak_bytes - plain.peak_bytes == TRANSFER_BYTES_PER_TEXEL * 1024 ** 2
