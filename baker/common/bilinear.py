"""The one bilinear lookup (GL_LINEAR on texel centres) used by every CPU resampler.

Coordinates are continuous texel coordinates with the texel centres at the integers: x is the
column, y the row of an (H, W) or (H, W, C) image, so texel (r, c) is exactly at x = c, y = r
(for a normalised u, x = u·W − ½).  In y the lookup clamps to the edge rows (CLAMP_TO_EDGE);
in x it clamps, or wraps around (REPEAT) with `wrap_x`, as an equirect map's u does.  The
weights are the GL ones, applied as top·(1 − fy) + bottom·fy with
top = left·(1 − fx) + right·fx, in float64 whenever the coordinates are.
"""

from __future__ import annotations

import numpy as np


def bilinear(image: np.ndarray, x: np.ndarray, y: np.ndarray, wrap_x: bool = False) -> np.ndarray:
    """Bilinear lookup of `image` at texel coordinates (x, y) of any shape: (...) or (..., C)."""
    h, w = image.shape[:2]
    if wrap_x:
        x0 = np.floor(x).astype(np.int64)
        fx = x - x0
        x0, x1 = np.mod(x0, w), np.mod(x0 + 1, w)
    else:
        x = np.clip(x, 0.0, w - 1.0)
        x0 = np.minimum(np.floor(x).astype(np.int64), w - 1)
        fx = x - x0
        x1 = np.minimum(x0 + 1, w - 1)
    y = np.clip(y, 0.0, h - 1.0)
    y0 = np.minimum(np.floor(y).astype(np.int64), h - 1)
    fy = y - y0
    y1 = np.minimum(y0 + 1, h - 1)
    if image.ndim == 3:   # one weight for all channels
        fx, fy = fx[..., None], fy[..., None]
    top = image[y0, x0] * (1 - fx) + image[y0, x1] * fx
    bottom = image[y1, x0] * (1 - fx) + image[y1, x1] * fx
    return top * (1 - fy) + bottom * fy
