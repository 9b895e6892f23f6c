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


def test_heights_below_64_that_are_not_multiples_of_the_output_are_quadrature(rng):
    """100×50, 66×33 and 2×1 (which crashed: the source's columns did not hold the output's
    azimuths): the stack equals the plain cone sum over the source it declares, the map
    refined by exact area overlap to the next whole multiple of the output's rows; a 2×1 map
    refines by replication, so there the sum is over the map's own two pixels, exactly."""
    out_d = equirect.pixel_directions(32).reshape(-1, 3)
    for h, rows in ((50, 64), (33, 64), (1, 32)):
        env = rng.gamma(0.7, 1.0, (h, 2 * h, 3)).astype(np.float32)
        stack = cone_stack(env)
        assert stack.shape == (8, 32, 64, 3) and np.isfinite(stack).all()
        src = equirect.area_resample(env.astype(np.float64), rows)
        if h == 1:      # two hemispheres of constant radiance: the refined map is the same map
            assert np.array_equal(src[:, :32], np.broadcast_to(env[:, :1], src[:, :32].shape))
        src_d = equirect.pixel_directions(rows).reshape(-1, 3)
        omega = equirect.exact_pixel_solid_angles(rows).reshape(-1)
        c = out_d @ src_d.T
        for k, s2 in enumerate(aperture_sin2()):
            kernel = np.where(c >= np.sqrt(1.0 - s2), np.maximum(c, 0.0), 0.0)
            want = (kernel @ (src.reshape(-1, 3) * omega[:, None])) * (np.pi / (kernel @ omega))[:, None]
            # a 32-row source under 32 output rows puts whole rings of pixel centres exactly on
            # the edge of the cone of sin²θ = 1/2 (rows 8 apart), which rounding puts on either
            # side, differently in the FFT's cosines and in these dot products
            tie = h == 1 and k == 3
            np.testing.assert_allclose(stack[k].reshape(-1, 3), want, rtol=1e-2 if tie else 2e-5,
                                       atol=1e-6)
        np.testing.assert_allclose(cone_stack(np.full((h, 2 * h, 3), 3.0, np.float32)), 3.0 * np.pi,
                                   rtol=1e-5)


def test_area_resample_keeps_the_integral_both_ways(rng):
    env = rng.gamma(0.7, 1.0, (33, 66, 3))
    total = (env * equirect.exact_pixel_solid_angles(33)[..., None]).sum(axis=(0, 1))
    for rows in (64, 16):
        out = equirect.area_resample(env, rows)
        got = (out * equirect.exact_pixel_solid_angles(rows)[..., None]).sum(axis=(0, 1))
        np.testing.assert_allclose(got, total, rtol=1e-12)
    assert np.array_equal(equirect.area_resample(env, 16), equirect.area_downsample(env, 16))
