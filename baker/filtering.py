"""Texture-space filtering of the visibility map (seed §4): chart-aware blur and gutter fill.

The blur is a normalised convolution that only mixes texels of the same chart (never empty
texels or a neighbouring chart across a seam).  The gutter fill (pull-push) then gives every
empty texel a value extrapolated from the nearest charts, so that bilinear taps and every mip
level of the map read surface values, never background.
"""

from __future__ import annotations

import numpy as np

from .checks import check_number

BLUR_MAX = 64.0   # texels


def gaussian_kernel(sigma: float) -> np.ndarray:
    """Normalised 1-D Gaussian weights over ±⌈3σ⌉ texels."""
    radius = max(1, int(np.ceil(3.0 * sigma)))
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    w = np.exp(-x * x / (2.0 * sigma * sigma))
    return w / w.sum()


def chart_blur(values: np.ndarray, chart: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of (R, R, C) values in texels, mixing only texels of the same chart.

    chart (R, R) int, −1 for empty texels (left unchanged).  Per chart c, the normalised
    convolution Out = G * (v · 1_c) / G * 1_c over the ±⌈3σ⌉ square window (G separable), on
    the chart's bounding box only: O(texels · σ) in all, whatever the number of charts.
    """
    values = np.asarray(values, dtype=np.float64)
    check_number(sigma, "blur sigma", 0, BLUR_MAX)
    if sigma <= 0:
        return values.copy()
    kernel = gaussian_kernel(sigma)
    radius = len(kernel) // 2
    out = values.copy()
    from scipy import ndimage    # on use: a fast start (issue 12)

    labels = chart + 1  # scipy's labels: 0 is background
    for index, box in enumerate(ndimage.find_objects(labels)):
        if box is None:
            continue
        rows = slice(max(box[0].start - radius, 0), min(box[0].stop + radius, chart.shape[0]))
        cols = slice(max(box[1].start - radius, 0), min(box[1].stop + radius, chart.shape[1]))
        inside = labels[rows, cols] == index + 1
        weight = inside.astype(np.float64)
        acc = values[rows, cols] * weight[..., None]
        for axis in (0, 1):
            weight = ndimage.correlate1d(weight, kernel, axis=axis, mode="constant")
            acc = ndimage.correlate1d(acc, kernel, axis=axis, mode="constant")
        region = out[rows, cols]
        region[inside] = acc[inside] / weight[inside][:, None]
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
