"""baker.environments.cone_irradiance: the bent-cone stack against quadrature, its limits, and its lookup."""

from __future__ import annotations

import numpy as np

from baker.environments import equirect
from baker.environments.cone_irradiance import aperture_sin2, cone_lookup, cone_stack
from baker.environments.irradiance import brute_force_irradiance


def test_constant_environment_gives_pi_for_every_aperture():
    stack = cone_stack(np.full((32, 64, 3), 2.0, np.float32), height=8)
    np.testing.assert_allclose(stack, 2.0 * np.pi, rtol=1e-5)


def test_the_widest_layer_is_the_irradiance(rng):
    env = rng.gamma(1.0, 1.0, (64, 128, 3)).astype(np.float32)
    stack = cone_stack(env, height=8, source_height=64)
    dirs = equirect.pixel_directions(8)
    # brute force over the same 64-row source, normalised like the stack: π / ∫cos·Ω
    E = brute_force_irradiance(env, dirs)
    norm = brute_force_irradiance(np.ones_like(env), dirs)
    np.testing.assert_allclose(stack[-1], E * (np.pi / norm), rtol=1e-4)


def test_a_narrow_cone_sees_only_the_light_in_front_of_it():
    """A bright disc straight above: narrow cones about +Y see it at full strength per unit of
    cosine-weighted solid angle; cones about a horizontal direction see none of it."""
    d = equirect.pixel_directions(64)
    env = np.where((d[..., 1] > np.cos(np.radians(8.0)))[..., None], 10.0, 0.1).astype(np.float32)
    env = np.repeat(env[..., :1], 3, axis=2)
    stack = cone_stack(env, height=16)
    up = cone_lookup(stack, np.array([aperture_sin2()[0]]), np.array([[0.0, 1.0, 0.0]]))[0]
    side = cone_lookup(stack, np.array([aperture_sin2()[0]]), np.array([[1.0, 0.0, 0.0]]))[0]
    wide = cone_lookup(stack, np.array([1.0]), np.array([[0.0, 1.0, 0.0]]))[0]
    # the narrowest cone (sin²θ = 1/8, θ ≈ 20.7°) is mostly the 8° disc: far brighter than the
    # hemisphere's average, which is brighter than a sideways cone that misses the disc
    assert up[0] > 2.0 * wide[0] > 4.0 * side[0]
    np.testing.assert_allclose(side, 0.1 * np.pi, rtol=0.05)


def test_lookup_interpolates_between_layers_and_rotates(rng):
    stack = rng.random((8, 8, 16, 3)).astype(np.float32) + 1.0
    b = np.array([[0.3, 0.8, -0.5]]) / np.linalg.norm([0.3, 0.8, -0.5])
    sin2 = aperture_sin2()
    at = lambda k: equirect.sample_bilinear(stack[k].astype(np.float64), b)[0]   # noqa: E731
    np.testing.assert_allclose(cone_lookup(stack, np.array([sin2[2]]), b)[0], at(2), rtol=1e-12)
    mid = 0.5 * (sin2[2] + sin2[3])
    np.testing.assert_allclose(cone_lookup(stack, np.array([mid]), b)[0], 0.5 * (at(2) + at(3)), rtol=1e-12)
    np.testing.assert_allclose(cone_lookup(stack, np.array([0.0]), b)[0], at(0), rtol=1e-12)   # clamped
    alpha = 0.7
    turned = cone_lookup(stack, np.array([mid]), b, alpha)[0]
    want = cone_lookup(stack, np.array([mid]), equirect.environment_lookup_direction(b, alpha))[0]
    np.testing.assert_allclose(turned, want, rtol=1e-12)


def test_every_layer_equals_direct_quadrature_over_the_cone(rng):
    """The FFT stack against a plain sum over the source pixels inside each cone."""
    env = rng.gamma(0.7, 1.0, (32, 64, 3)).astype(np.float32)
    stack = cone_stack(env, height=8, source_height=32)
    src_d = equirect.pixel_directions(32).reshape(-1, 3)
    omega = equirect.exact_pixel_solid_angles(32).reshape(-1)
    out_d = equirect.pixel_directions(8).reshape(-1, 3)
    c = out_d @ src_d.T
    for k, s2 in enumerate(aperture_sin2()):
        kernel = np.where(c >= np.sqrt(1.0 - s2), np.maximum(c, 0.0), 0.0)
        want = (kernel @ (env.reshape(-1, 3) * omega[:, None])) * (np.pi / (kernel @ omega))[:, None]
        np.testing.assert_allclose(stack[k].reshape(-1, 3), want, rtol=2e-5, atol=1e-6)
