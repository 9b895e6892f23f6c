"""Texture-space filtering of the visibility map (seed §4): chart-aware blur and gutter fill.

The blur is a normalised convolution that only mixes texels of the same chart (never empty
texels or a neighbouring chart across a seam).  The gutter fill (pull-push) then gives every
empty texel a value extrapolated from the nearest charts, so that bilinear taps and every mip
level of the map read surface values, never background.
"""

from __future__ import annotations

import numpy as np


def _shifted(a: np.ndarray, dy: int, dx: int, fill) -> np.ndarray:
    """a shifted so that out[y, x] = a[y + dy, x + dx], `fill` outside the image."""
    out = np.full_like(a, fill)
    h, w = a.shape[:2]
    ys, yd = (slice(dy, h), slice(0, h - dy)) if dy >= 0 else (slice(0, h + dy), slice(-dy, h))
    xs, xd = (slice(dx, w), slice(0, w - dx)) if dx >= 0 else (slice(0, w + dx), slice(-dx, w))
    out[yd, xd] = a[ys, xs]
    return out


def chart_blur(values: np.ndarray, chart: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of (R, R, C) values in texels, mixing only texels of the same chart.

    chart (R, R) int, −1 for empty texels (left unchanged).  Out[t] = Σ w_o v[t+o] / Σ w_o over
    offsets o within 3σ whose texel lies in t's chart (normalised convolution).
    """
    if sigma <= 0:
        return values.copy()
    values = np.asarray(values, dtype=np.float64)
    radius = max(1, int(np.ceil(3.0 * sigma)))
    acc = np.zeros_like(values)
    weight = np.zeros(chart.shape, dtype=np.float64)
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            g = np.exp(-(dx * dx + dy * dy) / (2.0 * sigma * sigma))
            if g < 1e-4:
                continue
            same = (_shifted(chart, dy, dx, -1) == chart) & (chart >= 0)
            w = g * same
            acc += w[..., None] * _shifted(values, dy, dx, 0.0)
            weight += w
    out = values.copy()
    inside = chart >= 0
    out[inside] = acc[inside] / weight[inside][:, None]
    return out


def pull_push_fill(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Fill every invalid texel of (R, R, C) values from its surroundings (pull-push).

    Pull: build a pyramid of averages of valid texels (2×2, weights = coverage, clamped to 1).
    Push: from the coarsest level down, invalid texels take the coarser level's value, and
    partially covered ones blend with it.  Valid texels keep their values exactly.
    """
    means = [np.asarray(values, dtype=np.float64)]
    weights = [np.asarray(valid, dtype=np.float64)]
    while max(weights[-1].shape) > 1:
        v, w = means[-1], weights[-1]
        h, wd = w.shape
        ph, pw = (h + 1) // 2, (wd + 1) // 2
        vw = np.zeros((2 * ph, 2 * pw, v.shape[2]))
        wp = np.zeros((2 * ph, 2 * pw))
        vw[:h, :wd] = v * w[..., None]
        wp[:h, :wd] = w
        wsum = wp.reshape(ph, 2, pw, 2).sum(axis=(1, 3))
        vsum = vw.reshape(ph, 2, pw, 2, -1).sum(axis=(1, 3))
        means.append(vsum / np.maximum(wsum, 1e-300)[..., None])
        weights.append(np.minimum(wsum, 1.0))
    filled = means[-1]
    for v, w in zip(reversed(means[:-1]), reversed(weights[:-1])):
        h, wd = w.shape
        up = np.repeat(np.repeat(filled, 2, axis=0), 2, axis=1)[:h, :wd]
        filled = v * w[..., None] + up * (1.0 - w[..., None])
    return filled


def box_mip_chain(values: np.ndarray) -> list[np.ndarray]:
    """The mip levels a GPU would build from (R, R, C) values by 2×2 box filtering (R = 2^k·m)."""
    chain = [np.asarray(values, dtype=np.float64)]
    while min(chain[-1].shape[:2]) > 1:
        v = chain[-1]
        h, w = (v.shape[0] // 2) * 2, (v.shape[1] // 2) * 2
        chain.append(v[:h, :w].reshape(h // 2, 2, w // 2, 2, -1).mean(axis=(1, 3)))
    return chain
