"""The vm-transfer model (baker.shading.shade): the residual through the bundle's shadowed SH
transfer, the lights as vm-lights'.

Exact: with the open plane's exact transfer (the clamped cosine's coefficients) an environment
band-limited to bands 0–4 gives E(N) to float precision, at any rotation; with the baked
transfer, to the ray count's tolerance; under a constant sky the model is vm's ρ·V·L (a cosine
bake: Σ T_k L_k = π V L); a rotated environment equals rotated coefficients; the lights' term
is vm-lights'. A bundle without transfer.exr is one line, exit 2.
"""

from __future__ import annotations

import numpy as np
import pytest

from baker.bundle.read import read_bundle
from baker.common.errors import UserError
from baker.common.images import write_exr
from baker.common.sh import clamped_cosine_coefficients, sh_basis
from baker.environments import equirect
from baker.environments.irradiance import irradiance_map
from baker.environments.shn import sh_project
from baker.pipeline.bake import bake_file
from baker.shading import shade as shading
from baker.shading.surface import surface_texels
from scenes.library import scene_path
from viewer.cli import main

R = 32


@pytest.fixture(scope="module")
def bundles(tmp_path_factory):
    folder = tmp_path_factory.mktemp("transfer")
    out = {}
    for name in ("open-plane", "floor-wall"):
        out[name] = read_bundle(bake_file(scene_path(name), folder / f"{name}.vm", resolution=R,
                                          rays=256, transfer=True, quiet=True))
    out["plain"] = read_bundle(bake_file(scene_path("open-plane"), folder / "plain.vm",
                                         resolution=R, rays=16, quiet=True))
    return out


def _band_limited(height=32, seed=0):
    """An environment exactly in bands 0–4 (positive): its coefficients and its map."""
    rng = np.random.default_rng(seed)
    c = 0.15 * rng.normal(size=(25, 3))
    c[0] = 4.0 * np.sqrt(np.pi) * np.array([1.0, 0.8, 0.6])        # L = 2, 1.6, 1.2 on average
    image = (sh_basis(equirect.pixel_directions(height)) @ c).astype(np.float32)
    assert image.min() > 0
    return c, image


def test_band_limited_environment_on_an_open_plane_is_exact(bundles):
    """The exact transfer (Â_l Y_k(N)) against coefficients projected from the map: E(N) of the
    band-limited function, to float precision, at rotations too."""
    bundle = bundles["open-plane"]
    c, image = _band_limited()
    coeffs = sh_project(image)
    np.testing.assert_allclose(coeffs, c, atol=1e-5)                 # float32 map, float64 fit
    normal = np.where(bundle.coverage[..., None], [0.0, 1.0, 0.0], bundle.bent)
    exact_t = clamped_cosine_coefficients(normal).astype(np.float32)
    saved, bundle.transfer = bundle.transfer, exact_t
    try:
        for alpha in (0.0, 0.9):
            got = shading.shade_vm_transfer(bundle, coeffs, [], alpha, albedo=0.8)
            e = clamped_cosine_coefficients(equirect.environment_lookup_direction(normal, alpha)) @ c
            np.testing.assert_allclose(got, (0.8 / np.pi) * e, rtol=2e-6)
    finally:
        bundle.transfer = saved


def test_baked_transfer_on_an_open_plane_matches_the_exact_irradiance(bundles):
    """Baked T (256 cosine rays) on the plane: Σ T_k L_k is the estimate π/n Σ L(ω_i) of E(N),
    so it lies within 5 of that estimator's standard errors π·sd(L)/√n (sd(L) under the cosine
    density, by Gauss–Legendre quadrature of the hemisphere), plus the half floats' 2⁻¹¹."""
    bundle = bundles["open-plane"]
    c, image = _band_limited(seed=1)
    got = shading.shade_vm_transfer(bundle, sh_project(image), [], 0.0, albedo=1.0)[bundle.coverage]
    e = (clamped_cosine_coefficients(np.array([0.0, 1.0, 0.0])) @ c) / np.pi
    z, wz = np.polynomial.legendre.leggauss(64)
    z, wz = (z + 1) / 2, wz / 2
    phi = 2 * np.pi * (np.arange(128) + 0.5) / 128
    zz, pp = np.meshgrid(z, phi, indexing="ij")
    d = equirect.direction_from_angles(zz, np.sqrt(1 - zz * zz), pp).reshape(-1, 3)
    pdf_w = (np.repeat(wz * z / np.pi, 128) * 2 * np.pi / 128)[:, None]     # cos/π dω
    L = sh_basis(d) @ c
    sd = np.sqrt((L * L * pdf_w).sum(0) - ((L * pdf_w).sum(0)) ** 2)
    bound = 5 * sd / np.sqrt(256) + e * 2.0 ** -10
    err = np.abs(got - e)
    assert np.all(err <= bound) and err.max() > 0


def test_constant_sky_is_the_vm(bundles):
    """Σ T_k L_k = π V L: vm-transfer equals vm's (ρ/π)·V·πL to the half floats' 2⁻¹¹."""
    bundle = bundles["floor-wall"]
    sky = np.full((32, 64, 3), 1.5, dtype=np.float32)
    got = shading.shade_vm_transfer(bundle, sh_project(sky), [], 0.3, albedo=0.8)
    vm = shading.shade_vm(bundle, irradiance_map(sky), 0.0, albedo=0.8)
    np.testing.assert_allclose(got, vm, rtol=2.0 ** -10)
    assert bundle.visibility.min() < 0.8                            # the wall occludes the floor


def test_rotated_environment_equals_rotated_coefficients(bundles):
    bundle = bundles["floor-wall"]
    rng = np.random.default_rng(2)
    image = (rng.random((32, 64, 3)) ** 3).astype(np.float32)
    alpha = 2 * np.pi * 11 / 64
    a = shading.shade_vm_transfer(bundle, sh_project(image), [], alpha)
    b = shading.shade_vm_transfer(bundle, sh_project(equirect.rotate_environment(image, alpha)), [], 0.0)
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7)


def test_the_lights_are_vm_lights_lights(bundles):
    """Under a sky with a sun, vm-transfer − its SH part = vm-lights − its VM part."""
    from baker.environments.lights import split_environment
    from scenes.environments import clear_sky

    bundle = bundles["floor-wall"]
    sky = clear_sky(64)
    split = split_environment(sky)
    assert split.lights
    lights = shading.lights_radiance(bundle, split.lights, 0.5)
    t = shading.shade_vm_transfer(bundle, sh_project(split.residual), split.lights, 0.5)
    no_lights = shading.shade_vm_transfer(bundle, sh_project(split.residual), [], 0.5)
    np.testing.assert_allclose(t - no_lights, lights, atol=1e-5)
    assert float(lights[surface_texels(bundle).mask].max()) > 0


def test_a_bundle_without_transfer_is_one_line(bundles, tmp_path, capsys):
    with pytest.raises(UserError, match="--transfer"):
        shading.shade(bundles["plain"], np.ones((16, 32, 3), np.float32), "vm-transfer")
    env = tmp_path / "sky.exr"
    write_exr(env, np.ones((16, 32, 3), np.float32), ("R", "G", "B"))
    assert main(["shade", str(bundles["plain"].path), str(env), "--model", "vm-transfer",
                 "--no-store"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "transfer" in err[0] and "Traceback" not in err[0]


def test_the_shade_verb_stores_a_vm_transfer_map(bundles, tmp_path):
    env = tmp_path / "sky.exr"
    write_exr(env, _band_limited()[1], ("R", "G", "B"))
    bundle = bundles["floor-wall"]
    assert main(["shade", str(bundle.path), str(env), "--model", "vm-transfer", "--quiet"]) == 0
    stored = sorted(p.name for p in (bundle.path / "shaded").glob("vm-transfer-*.exr"))
    assert len(stored) == 1
    assert main(["shade", str(bundle.path), str(env), "--compare", "--samples", "64", "--quiet",
                 "--no-store"]) == 0
