"""Real SH to any band (baker.common.sh) and the projection of equirect maps (baker.environments.shn):
orthonormality, scipy's complex harmonics, band-limited maps reproduced, exact rotation, the
clamped cosine's closed form, and SH9's irradiance on the same map."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import sph_harm_y

from baker.environments import equirect
from baker.environments.sh9 import sh9_irradiance, sh9_project
from baker.environments.shn import sh_project, sh_shade
from baker.common.sh import (band_of, clamped_cosine_coefficients, clamped_cosine_zonal, order_of,
                           sh_basis, sh_rotate_y)


def _quadrature(n_z: int = 40, n_phi: int = 64):
    """Directions and weights exact for polynomials of degree < 2·n_z in cos θ times
    trigonometric polynomials of degree < n_phi in φ (Gauss–Legendre × uniform)."""
    z, wz = np.polynomial.legendre.leggauss(n_z)
    phi = 2 * np.pi * (np.arange(n_phi) + 0.5) / n_phi
    s = np.sqrt(1 - z * z)
    zz, ss, pp = np.broadcast_arrays(z[:, None], s[:, None], phi[None, :])
    d = equirect.direction_from_angles(zz, ss, pp).reshape(-1, 3)
    w = (wz[:, None] * np.full(n_phi, 2 * np.pi / n_phi)[None, :]).reshape(-1)
    return d, w


def test_orthonormal_by_quadrature():
    d, w = _quadrature()
    y = sh_basis(d, 8)
    gram = (y * w[:, None]).T @ y
    assert np.abs(gram - np.eye(64)).max() < 1e-12


def test_matches_scipy_complex_harmonics():
    """Y_l±m = √2 (−1)^m Re/Im Y_l^m (scipy's, with the Condon–Shortley phase) in the polar
    frame about +Y, φ the equirect azimuth."""
    rng = np.random.default_rng(1)
    d = rng.normal(size=(200, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    theta = np.arccos(d[:, 1])
    phi = np.arctan2(d[:, 0], -d[:, 2])
    ours = sh_basis(d, 6)
    for k, (l, m) in enumerate(zip(band_of(36), order_of(36))):
        c = sph_harm_y(l, abs(m), theta, phi)
        expected = (c.real if m == 0 else np.sqrt(2) * (-1.0) ** abs(m) * (c.real if m > 0 else c.imag))
        np.testing.assert_allclose(ours[:, k], expected, atol=1e-12)


def test_float32_basis_matches_float64():
    rng = np.random.default_rng(2)
    d = rng.normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    assert sh_basis(d, 5, np.float32).dtype == np.float32
    assert np.abs(sh_basis(d, 5, np.float32) - sh_basis(d, 5)).max() < 2e-6


@pytest.mark.parametrize("bands", [3, 5, 6])
def test_band_limited_map_is_reproduced(bands):
    rng = np.random.default_rng(bands)
    c = rng.normal(size=(bands * bands, 3))
    image = sh_basis(equirect.pixel_directions(32), bands) @ c
    np.testing.assert_allclose(sh_project(image, bands), c, atol=1e-11)


def test_constant_map():
    c = sh_project(np.full((16, 32, 3), 2.0))
    np.testing.assert_allclose(c[0], 2.0 * 2.0 * np.sqrt(np.pi), rtol=1e-13)
    assert np.abs(c[1:]).max() < 1e-13


def test_rotation_equals_evaluation_of_the_rotated_function():
    rng = np.random.default_rng(3)
    c = rng.normal(size=(36, 2))
    d = rng.normal(size=(100, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    alpha = 0.7
    rotated = sh_basis(equirect.environment_lookup_direction(d, alpha), 6) @ c
    np.testing.assert_allclose(sh_basis(d, 6) @ sh_rotate_y(c, alpha), rotated, atol=1e-12)


def test_rotating_coefficients_equals_projecting_the_rotated_map():
    """Whole-column shifts are exact rotations of the map: equal to rounding; a fractional
    shift is linear interpolation in u, equal to the map's discretisation."""
    rng = np.random.default_rng(4)
    image = rng.random((24, 48, 3)) ** 4                          # rough, not band-limited
    base = sh_project(image)
    alpha = 2 * np.pi * 7 / 48
    np.testing.assert_allclose(sh_project(equirect.rotate_environment(image, alpha)),
                               sh_rotate_y(base, alpha), atol=1e-12)
    smooth = np.exp(3 * equirect.pixel_directions(64, 128) @ np.array([0.6, 0.3, -0.74]))
    smooth = np.repeat(smooth[..., None], 3, axis=2)
    alpha = 1.234
    got = sh_project(equirect.rotate_environment(smooth, alpha))
    want = sh_rotate_y(sh_project(smooth), alpha)
    assert np.abs(got - want).max() < 2e-3 * np.abs(want).max()


def test_clamped_cosine_closed_form():
    a = clamped_cosine_zonal(9)
    np.testing.assert_allclose(a[:5], [np.pi, 2 * np.pi / 3, np.pi / 4, 0, -np.pi / 24], atol=1e-15)
    # Â_l = 2π ∫_0^1 P_l(z) z dz, by Gauss–Legendre (exact for these polynomials)
    z, w = np.polynomial.legendre.leggauss(20)
    z, w = (z + 1) / 2, w / 2
    for l in range(9):
        p = np.polynomial.legendre.Legendre.basis(l)(z)
        assert a[l] == pytest.approx(2 * np.pi * np.sum(w * p * z), abs=1e-14)


def test_clamped_cosine_coefficients_for_an_open_plane():
    """Funk–Hecke: ∫ max(0, N·ω) Y_k dω = Â_l Y_k(N), by brute-force quadrature."""
    d, w = _quadrature(400, 800)
    n = np.array([0.3, 0.8, -0.52])
    n /= np.linalg.norm(n)
    brute = (np.maximum(d @ n, 0) * w) @ sh_basis(d, 5)
    np.testing.assert_allclose(clamped_cosine_coefficients(n), brute, atol=2e-5)


def test_irradiance_agrees_with_sh9():
    """Bands 0–2 of both projections give the same irradiance (different bases, one space)."""
    dirs = equirect.pixel_directions(32)
    image = np.exp(2 * dirs @ np.array([0.0, 0.8, 0.6]))[..., None] * [1.0, 0.5, 0.25]
    rng = np.random.default_rng(5)
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    ours = sh_shade(sh_project(image, 3), clamped_cosine_coefficients(n, 3))
    theirs = sh9_irradiance(sh9_project(image), n)
    np.testing.assert_allclose(ours, theirs, rtol=2e-3)
