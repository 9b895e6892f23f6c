"""The equirect rows' one home (baker.environments.equirect): row angles, edges and their cosines,
the exact solid angles, and n·ω between pixel centres by rows and column offsets (the FFT
convolutions' kernel), against the conventions written out here independently."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baker.environments import equirect


@pytest.mark.parametrize("h", [1, 3, 16, 37])
def test_rows_angles_edges_and_solid_angles(h):
    w = 2 * h
    edges = equirect.row_edges(h)
    assert edges[0] == 0.0 and edges[-1] == np.pi and len(edges) == h + 1
    cos_edges = equirect.row_edge_cosines(h)
    assert cos_edges[0] == 1.0 and cos_edges[-1] == -1.0 and (np.diff(cos_edges) < 0).all()
    np.testing.assert_allclose(equirect.row_angles(h), 0.5 * (edges[:-1] + edges[1:]), rtol=0, atol=1e-15)
    omega = equirect.row_solid_angles(h)
    assert np.array_equal(equirect.exact_pixel_solid_angles(h), np.repeat(omega[:, None], w, axis=1))
    assert math.isclose(omega.sum() * w, 4 * np.pi, rel_tol=1e-13)
    # the midpoint weight (2π/W)(π/H) sin θ is the band area to second order
    midpoint = (2 * np.pi / w) * (np.pi / h) * np.sin(equirect.row_angles(h))
    assert np.abs(omega - midpoint).max() <= (np.pi / h) ** 2 * (2 * np.pi / w)


def test_row_angles_and_pixel_directions_are_the_same_angle_rounded_apart():
    """pixel_directions goes through v = (j + ½)/H; row_angles rounds π(j + ½)/H once less.
    Both are kept (their callers' bits): they agree to an ulp, and do differ somewhere."""
    h = 200
    theta_uv = np.pi * ((np.arange(h) + 0.5) / h)
    theta = equirect.row_angles(h)
    assert np.abs(theta - theta_uv).max() <= 4.5e-16 and (theta != theta_uv).any()
    np.testing.assert_array_equal(equirect.pixel_directions(h)[:, 0, 1], np.cos(theta_uv))


@pytest.mark.parametrize("w_out,w_src,rotation", [(16, 16, 0.0), (16, 48, 0.3), (24, 16, -1.1)])
def test_dot_terms_and_azimuth_cosines_are_n_dot_omega_of_pixel_centres(w_out, w_src, rotation):
    h_out, h_src = w_out // 2, w_src // 2
    grid = math.lcm(w_out, w_src)
    p, q = grid // w_out, grid // w_src
    a, b = equirect.dot_terms(equirect.row_angles(h_out), equirect.row_angles(h_src))
    cos_dphi = equirect.azimuth_cosines(grid, p, q, rotation)
    n = equirect.environment_lookup_direction(equirect.pixel_directions(h_out, w_out), rotation)
    d = equirect.pixel_directions(h_src, w_src)
    i, big_i = np.arange(w_out), np.arange(w_src)
    t = (p * i[:, None] - q * big_i[None, :]) % grid                     # (w_out, w_src)
    kernel = a[:, None, :, None] + b[:, None, :, None] * cos_dphi[t][None, :, None, :]
    np.testing.assert_allclose(kernel, np.einsum("jic,sIc->jisI", n, d), rtol=0, atol=1e-14)


def test_column_weights_average_columns_over_their_exact_footprints():
    weights = equirect.column_weights(4, 6)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(weights[0], [2 / 3, 1 / 3, 0, 0, 0, 0], rtol=0, atol=1e-15)
    assert np.array_equal(equirect.column_weights(6, 3), np.repeat(np.eye(3), 2, axis=0))
    rng = np.random.default_rng(3)
    image = rng.random((8, 16, 3))
    expected = equirect.area_downsample(image, 4)
    rows = equirect.area_downsample(np.einsum("bj,ijc->ibc", equirect.column_weights(8, 16), image), 4)
    np.testing.assert_allclose(rows, expected, rtol=0, atol=1e-14)
