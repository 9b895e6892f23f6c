"""Cosine filtering: exact and SH9 irradiance against answers computed independently."""

from __future__ import annotations

import numpy as np
import pytest

from baker.environments import equirect, irradiance as ir, sh9
from baker.common.display import luminance
from baker.common.errors import UserError


def unit(rng, k):
    d = rng.normal(size=(k, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def profiles(height=128):
    envs = pytest.importorskip("scenes.environments")
    return {name: fn(height) for name, fn in envs.PROFILES.items()}


# --- constant environment (white furnace) -------------------------------------------------------

def test_constant_environment_sh9_coefficients_exact():
    coeffs = sh9.sh9_project(np.ones((64, 128, 3)))
    expected = np.zeros((9, 3))
    expected[0] = 2.0 * np.sqrt(np.pi)          # ∫ Y00 dω = 4π / √(4π)
    np.testing.assert_allclose(coeffs, expected, rtol=0, atol=1e-13)


@pytest.mark.parametrize("size,source", [((64, 32), 64), ((128, 64), 32), ((48, 24), 64), ((16, 8), 128)])
def test_constant_environment_gives_pi_exact(size, source):
    E = ir.irradiance_map(np.ones((128, 256, 3), np.float32), size, source_height=source)
    np.testing.assert_allclose(E, np.pi, rtol=1e-6)


def test_constant_environment_gives_pi_sh9(rng):
    E = ir.irradiance_map(np.ones((64, 128, 3)), (64, 32), method="sh9")   # float32 map
    np.testing.assert_allclose(E, np.pi, rtol=1e-7)
    coeffs = sh9.sh9_project(np.ones((32, 64, 3)))
    np.testing.assert_allclose(sh9.sh9_irradiance(coeffs, unit(rng, 100)), np.pi, rtol=1e-12)


# --- one small bright patch ---------------------------------------------------------------------

def _patch_vector_integral(h, w, row, col):
    """∫ ω dω over equirect pixel (row, col), in closed form (independent of baker code)."""
    t0, t1 = np.pi * row / h, np.pi * (row + 1) / h
    p0, p1 = 2 * np.pi * col / w, 2 * np.pi * (col + 1) / w
    sin2 = (t1 - t0) / 2 - (np.sin(2 * t1) - np.sin(2 * t0)) / 4     # ∫ sin²θ dθ
    sc = (np.sin(t1) ** 2 - np.sin(t0) ** 2) / 2                       # ∫ cosθ sinθ dθ
    return np.array([sin2 * (np.cos(p0) - np.cos(p1)), sc * (p1 - p0),
                     -sin2 * (np.sin(p1) - np.sin(p0))])


def test_small_patch_matches_clamped_cosine(rng):
    h, w, row, col, value = 128, 256, 40, 77, 1000.0
    L = np.zeros((h, w, 3))
    L[row, col] = value
    vec = _patch_vector_integral(h, w, row, col)       # E(n) = L n·∫ω dω while the patch is lit whole
    s = vec / np.linalg.norm(vec)
    normals = unit(rng, 400)
    cos = normals @ s
    lit = cos > 0.05                                    # patch wholly in front (it spans < 2°)
    dark = cos < -0.05
    E = ir.exact_irradiance(L, (256, 128), source_height=None)
    got = equirect.sample_bilinear(E, normals)[:, 0]
    # the map is evaluated at its pixel centres and looked up bilinearly: compare at the centres
    centres = equirect.pixel_directions(128, 256).reshape(-1, 3)
    cc = centres @ s
    exact_centres = E.reshape(-1, 3)[:, 0]
    sel = cc > 0.05
    np.testing.assert_allclose(exact_centres[sel], value * centres[sel] @ vec, rtol=1e-3)
    # zero behind the patch (FFT round-off only)
    assert np.abs(exact_centres[cc < -0.05]).max() < 1e-12 * exact_centres.max()
    assert np.abs(got[dark]).max() < 1e-12 * exact_centres.max() and np.all(got[lit] > 0)
    # SH9 of a point light (addition theorem): LΩ [1/4 + (n·s)/2 + (5/16)(3(n·s)² − 1)/2]
    coeffs = sh9.sh9_project(L)
    omega = equirect.exact_pixel_solid_angles(h, w)[row, col]
    expected = value * omega * (0.25 + cos / 2 + (5 / 32) * (3 * cos ** 2 - 1))
    np.testing.assert_allclose(sh9.sh9_irradiance(coeffs, normals)[:, 0], expected, rtol=2e-4,
                               atol=1e-4 * value * omega)


# --- against brute-force quadrature at full resolution ------------------------------------------

def _relative(a, b):
    return np.abs(luminance(a) - luminance(b)) / luminance(b)


def _check_against_brute_force(L, rng, k, exact_mean, exact_max, sh9_mean):
    h, w = 32, 64
    E = ir.irradiance_map(L, (w, h))
    idx = rng.choice(h * w, k, replace=False)
    dirs = equirect.pixel_directions(h, w).reshape(-1, 3)[idx]
    bf = ir.brute_force_irradiance(L, dirs)
    # exact from the full-resolution source equals brute force but for its normalisation
    full = ir.exact_irradiance(L, (w, h), source_height=None).reshape(-1, 3)[idx]
    assert _relative(full, bf).max() < 1e-4
    rel = _relative(E.reshape(-1, 3)[idx], bf)
    assert rel.mean() < exact_mean and rel.max() < exact_max
    sh = _relative(sh9.sh9_irradiance(sh9.sh9_project(L), dirs), bf)
    assert sh.mean() < sh9_mean
    return rel, sh


def test_procedural_profiles_against_brute_force(rng):
    for name, L in profiles(128).items():
        # source_height 128 = the full map here: only the normalisation differs
        _check_against_brute_force(L, rng, 128, 1e-4, 1e-4, {"overcast": 0.01}.get(name, 0.5))


def test_downsampled_source_against_brute_force(rng):
    for name, L in profiles(256).items():
        rel, _ = _check_against_brute_force(L, rng, 96, 5e-3, 0.05, 0.5)


@pytest.mark.parametrize("name", ["potsdamer_platz_1k", "rooitou_park_1k", "studio_small_03_1k",
                                  "st_fagans_interior_1k", "grace_latlong_256x128"])
def test_real_hdris_against_brute_force(shared_data, rng, name):
    from baker.environments.envmap import load_environment

    path = shared_data / f"{name}.hdr"
    if not path.is_file():
        pytest.skip(f"{path} absent")
    L = load_environment(path).radiance      # full resolution (1024×512), no downsampling
    # exact 64×32 from 256×128: measured mean ≤ 0.12 %, max ≤ 1.9 % (rooitou's sun)
    _check_against_brute_force(L, rng, 48, 5e-3, 0.05, 0.4)


def test_band_limited_environment_sh9_is_exact(rng):
    """For L in bands 0–2, SH9 irradiance is exact: compare with brute-force quadrature."""
    d = equirect.pixel_directions(256, 512)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    L = (1.5 + 0.6 * y + 0.3 * x - 0.2 * z + 0.4 * x * z + 0.3 * (x * x - y * y))[..., None] * [1, 1, 1]
    normals = unit(rng, 50)
    bf = ir.brute_force_irradiance(L, normals)
    np.testing.assert_allclose(sh9.sh9_irradiance(sh9.sh9_project(L), normals), bf, rtol=2e-4)


def test_fft_equals_matrix_product(rng):
    L = rng.random((64, 128, 3)) ** 4
    for rotation in (0.0, 0.3, -2.0):
        fft = ir.exact_irradiance(L, (32, 16), 64, rotation)
        dirs = equirect.environment_lookup_direction(equirect.pixel_directions(16, 32), rotation)
        direct = ir._exact_direct(L, dirs.reshape(-1, 3)).reshape(16, 32, 3)
        np.testing.assert_allclose(fft, direct, rtol=1e-10, atol=1e-12)


def test_area_downsample_preserves_power(rng):
    L = rng.random((96, 192, 3))
    for height in (48, 20, 7):
        small = equirect.area_downsample(L, height)
        assert small.shape == (height, 2 * height, 3)
        power = lambda m: (m * equirect.exact_pixel_solid_angles(*m.shape[:2])[..., None]).sum((0, 1))
        np.testing.assert_allclose(power(small), power(L), rtol=1e-12)
    np.testing.assert_allclose(equirect.area_downsample(np.full((96, 192, 1), 2.0), 10), 2.0, rtol=1e-12)


# --- rotation -----------------------------------------------------------------------------------

def test_filtering_rotated_environment_equals_rotating_filtered(rng):
    L = profiles(64)["interior"]
    h, w = L.shape[:2]
    alpha = 2 * np.pi * 37 / w               # a whole number of pixels: the resampling is exact
    rotated = equirect.rotate_environment(L, alpha)
    np.testing.assert_allclose(ir.irradiance_map(rotated, (64, 32), 64),
                               ir.irradiance_map(L, (64, 32), 64, rotation=alpha), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(sh9.sh9_project(rotated), sh9.sh9_rotate_y(sh9.sh9_project(L), alpha),
                               rtol=1e-9, atol=1e-9)
    # any angle: E_α(n) = E(R_y(−α) n), against brute force on the unrotated map
    alpha = 1.234
    E = ir.irradiance_map(L, (64, 32), 64, rotation=alpha).reshape(-1, 3)
    idx = rng.choice(len(E), 64, replace=False)
    n = equirect.pixel_directions(32, 64).reshape(-1, 3)[idx]
    expected = ir.brute_force_irradiance(L, equirect.environment_lookup_direction(n, alpha))
    np.testing.assert_allclose(E[idx], expected, rtol=1e-3)
    # and the convention itself: the rotated map shows L(R_y(−α) d)
    d = unit(rng, 20)
    shifted = equirect.rotate_environment(L, 2 * np.pi * 5 / w)
    np.testing.assert_allclose(
        equirect.sample_bilinear(shifted, d),
        equirect.sample_bilinear(L, equirect.environment_lookup_direction(d, 2 * np.pi * 5 / w)), rtol=1e-5)


def test_filter_environment_sh9_rotation(rng):
    L = profiles(64)["clear-sky"]
    alpha = np.radians(70.0)
    E_sh, sh = ir.filter_environment(L, (32, 16), "sh9", alpha)
    dirs = equirect.pixel_directions(16, 32)
    direct = sh9.sh9_irradiance(sh9.sh9_project(L), equirect.environment_lookup_direction(dirs, alpha))
    np.testing.assert_allclose(E_sh, direct, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(sh9.sh9_irradiance(sh, dirs), direct, rtol=1e-9, atol=1e-9)


# --- files --------------------------------------------------------------------------------------

def test_irradiance_file_round_trip(tmp_path):
    L = profiles(64)["overcast"]
    E, sh = ir.filter_environment(L, (32, 16))
    path = tmp_path / "e.exr"
    ir.write_irradiance(path, E, sh, {"method": "exact"})
    E2, sh2 = ir.read_irradiance(path)
    np.testing.assert_array_equal(E2, E)
    np.testing.assert_array_equal(sh2, sh)          # JSON of repr floats: exact
    # a foreign 2:1 map without our header: SH9 derived from E
    from baker.common.images import write_exr

    write_exr(tmp_path / "plain.exr", E)
    _, sh3 = ir.read_irradiance(tmp_path / "plain.exr")
    np.testing.assert_allclose(sh3[0], sh[0], rtol=1e-3)


def test_bad_inputs():
    with pytest.raises(UserError):
        ir.irradiance_map(np.ones((8, 16, 3)), (30, 10))
    with pytest.raises(UserError):
        ir.irradiance_map(np.ones((8, 16, 3)), method="nope")
