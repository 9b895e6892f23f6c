"""Texture-space filtering of the visibility map (seed §4): chart-aware blur and gutter fill.

The blur is a normalised convolution that only mixes texels of the same chart (never empty
texels or a neighbouring chart across a seam).  The gutter fill (pull-push) then gives every
empty texel a value extrapolated from the nearest charts, so that bilinear taps and every mip
level of the map read surface values, never background.  Both compute in float32 for the
bake's float32 maps (float64 for float64 input), with temporaries of a chart's box or a
quarter level at a time.
"""

from __future__ import annotations

import numpy as np

from ..common.checks import check_number
from ..common.names import BLUR_MAX



def gaussian_kernel(sigma: float) -> np.ndarray:
    """Normalised 1-D Gaussian weights over ±⌈3σ⌉ texels."""
    radius = max(1, int(np.ceil(3.0 * sigma)))
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    w = np.exp(-x * x / (2.0 * sigma * sigma))
    return w / w.sum()


def _work_dtype(values: np.ndarray):
    """float32 for float32 maps (the bake's), float64 otherwise: the filters compute in it."""
    return np.float32 if np.asarray(values).dtype == np.float32 else np.float64


def chart_blur(values: np.ndarray, chart: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of (R, R, C) values in texels, mixing only texels of the same chart.

    chart (R, R) int, −1 for empty texels (left unchanged).  Per chart c, the normalised
    convolution Out = G * (v · 1_c) / G * 1_c over the ±⌈3σ⌉ square window (G separable), on
    the chart's bounding box only: O(texels · σ) in all, whatever the number of charts.
    Computes in float32 for float32 values (the bake's), else float64; temporaries are one
    chart's box at a time.
    """
    dtype = _work_dtype(values)
    values = np.asarray(values, dtype=dtype)
    check_number(sigma, "blur sigma", 0, BLUR_MAX)
    if sigma <= 0:
        return values.copy()
    kernel = gaussian_kernel(sigma).astype(dtype)
    radius = len(kernel) // 2
    out = values.copy()
    from scipy import ndimage    # on use: a fast start

    labels = chart + 1  # scipy's labels: 0 is background
    for index, box in enumerate(ndimage.find_objects(labels)):
        if box is None:
            continue
        rows = slice(max(box[0].start - radius, 0), min(box[0].stop + radius, chart.shape[0]))
        cols = slice(max(box[1].start - radius, 0), min(box[1].stop + radius, chart.shape[1]))
        inside = labels[rows, cols] == index + 1
        weight = inside.astype(dtype)
        for axis in (0, 1):
            weight = ndimage.correlate1d(weight, kernel, axis=axis, mode="constant")
        region = out[rows, cols]
        for ch in range(values.shape[2]):      # one channel at a time: box-sized temporaries
            acc = np.where(inside, values[rows, cols, ch], 0).astype(dtype)
            for axis in (0, 1):
                acc = ndimage.correlate1d(acc, kernel, axis=axis, mode="constant")
            region[..., ch][inside] = acc[inside] / weight[inside]
    return out


_QUADRANTS = ((0, 0), (0, 1), (1, 0), (1, 1))


def pull_push_fill(values: np.ndarray, valid: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Fill every invalid texel of (R, R, C) values from its surroundings (pull-push).

    Pull: build a pyramid of averages of valid texels (2×2, weights = coverage, clamped to 1).
    Push: from the coarsest level down, invalid texels take the coarser level's value, and
    partially covered ones blend with it.  Valid texels keep their values exactly.

    Computes in float32 for float32 values (the bake's), else float64.  Memory: the result, the
    pyramid (a third of it) and quarter-size temporaries; `out` (may be `values` itself) takes
    the result in place of a new array.
    """
    dtype = _work_dtype(values)
    values = np.asarray(values, dtype=dtype)
    valid = np.asarray(valid, dtype=bool)
    means, weights = [values], [valid]
    while max(weights[-1].shape) > 1:
        v, w = means[-1], weights[-1]
        h, wd = w.shape
        ph, pw = (h + 1) // 2, (wd + 1) // 2
        vsum = np.zeros((ph, pw, v.shape[2]), dtype=dtype)
        wsum = np.zeros((ph, pw), dtype=dtype)
        for dy, dx in _QUADRANTS:    # each 2×2 corner in turn: quarter-size temporaries
            wq = w[dy::2, dx::2]
            hq, wdq = wq.shape
            wsum[:hq, :wdq] += wq
            vq = v[dy::2, dx::2]
            vsum[:hq, :wdq] += vq * wq[..., None] if wq.dtype != bool else np.where(wq[..., None], vq, 0)
        mean = np.divide(vsum, wsum[..., None], out=vsum, where=wsum[..., None] > 0)
        means.append(mean)
        weights.append(np.minimum(wsum, 1, out=wsum))
    filled = means[-1]
    for level in range(len(means) - 2, -1, -1):
        v, w = means[level], weights[level]
        result = out if level == 0 and out is not None else (v if level > 0 else np.empty_like(v))
        if level == 0 and result is not v:
            np.copyto(result, v)
        for dy, dx in _QUADRANTS:    # blend each 2×2 corner with the coarser level's value
            rq, vq, wq = result[dy::2, dx::2], v[dy::2, dx::2], w[dy::2, dx::2]
            up = filled[:wq.shape[0], :wq.shape[1]]
            if wq.dtype == bool:     # the finest level: valid texels keep their values
                np.copyto(rq, up, where=~wq[..., None])
            else:
                rq[...] = vq * wq[..., None] + up * (1 - wq[..., None])
        filled = result
    return filled


def box_mip_chain(values: np.ndarray) -> list[np.ndarray]:
    """The mip levels a GPU would build from (R, R, C) values by 2×2 box filtering (R = 2^k·m)."""
    chain = [np.asarray(values, dtype=np.float64)]
    while min(chain[-1].shape[:2]) > 1:
        v = chain[-1]
        h, w = (v.shape[0] // 2) * 2, (v.shape[1] // 2) * 2
        chain.append(v[:h, :w].reshape(h // 2, 2, w // 2, 2, -1).mean(axis=(1, 3)))
    return chain
