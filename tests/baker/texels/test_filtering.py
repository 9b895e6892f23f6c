"""Chart-aware blur and pull-push gutter fill against their definitions."""

from __future__ import annotations

import numpy as np

from baker.texels.filtering import box_mip_chain, chart_blur, pull_push_fill


def two_charts(res=40):
    yy, xx = np.mgrid[:res, :res]
    a = (xx - 12) ** 2 + (yy - 14) ** 2 < 60
    b = (xx >= 22) & (xx < 34) & (yy >= 8) & (yy < 30)
    chart = np.full((res, res), -1)
    chart[a], chart[b] = 0, 1
    return chart


def test_blur_never_mixes_charts_or_empty_texels(rng):
    chart = two_charts()
    values = np.zeros(chart.shape + (1,))
    values[chart == 0] = 1.0
    values[chart == 1] = 5.0
    values[chart < 0] = 1000.0  # background must not leak in
    out = chart_blur(values, chart, sigma=2.0)
    np.testing.assert_allclose(out[chart == 0], 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out[chart == 1], 5.0, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(out[chart < 0], 1000.0)


def test_blur_is_a_normalised_gaussian_inside_a_chart(rng):
    chart = np.zeros((33, 33), dtype=int)
    values = rng.random((33, 33, 1))
    out = chart_blur(values, chart, sigma=1.5)
    # the centre texel: an explicit normalised Gaussian sum over the 3σ window
    r = 5  # ⌈3σ⌉
    dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
    w = np.exp(-(dx ** 2 + dy ** 2) / (2 * 1.5 ** 2))
    expected = np.sum(w * values[16 - r:16 + r + 1, 16 - r:16 + r + 1, 0]) / w.sum()
    assert abs(out[16, 16, 0] - expected) < 1e-12
    assert out.std() < values.std()


def test_blur_near_a_chart_edge_uses_only_that_charts_texels(rng):
    """At a texel beside another chart: the explicit normalised sum over same-chart texels."""
    chart = two_charts()
    values = rng.random(chart.shape + (1,))
    out = chart_blur(values, chart, sigma=1.0)
    r = 3
    for y, x in ((14, 19), (8, 22), (29, 33)):
        c = chart[y, x]
        assert c >= 0
        dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
        yy, xx = y + dy, x + dx
        ok = (yy >= 0) & (yy < 40) & (xx >= 0) & (xx < 40)
        yy, xx = np.clip(yy, 0, 39), np.clip(xx, 0, 39)
        w = np.exp(-(dx ** 2 + dy ** 2) / 2.0) * ok * (chart[yy, xx] == c)
        assert abs(out[y, x, 0] - np.sum(w * values[yy, xx, 0]) / w.sum()) < 1e-12


def test_pull_push_keeps_valid_texels_and_fills_the_rest(rng):
    chart = two_charts()
    valid = chart >= 0
    values = rng.random(chart.shape + (3,))
    filled = pull_push_fill(values, valid)
    np.testing.assert_array_equal(filled[valid], values[valid])
    assert np.isfinite(filled).all()
    # every filled value is a convex combination of valid ones
    lo, hi = values[valid].min(axis=0), values[valid].max(axis=0)
    assert np.all(filled >= lo - 1e-12) and np.all(filled <= hi + 1e-12)
    # a constant surface stays constant through every mip level
    const = pull_push_fill(np.where(valid[..., None], 0.25, 0.0), valid)
    for level in box_mip_chain(const):
        np.testing.assert_allclose(level, 0.25, atol=1e-12)


def test_pull_push_extrapolates_from_the_nearest_chart():
    chart = two_charts()
    valid = chart >= 0
    values = np.where(chart[..., None] == 0, 0.0, 1.0)
    filled = pull_push_fill(values, valid)
    assert filled[14, 2, 0] < 0.2    # left of chart 0
    assert filled[20, 38, 0] > 0.8   # right of chart 1


def test_box_mip_chain_levels():
    chain = box_mip_chain(np.arange(64.0).reshape(8, 8, 1))
    assert [c.shape[:2] for c in chain] == [(8, 8), (4, 4), (2, 2), (1, 1)]
    assert chain[-1][0, 0, 0] == np.arange(64.0).mean()
