"""A glTF texture read as its sampler says, on the CPU: GL_NEAREST or GL_LINEAR on texel centres,
REPEAT, CLAMP_TO_EDGE or MIRRORED_REPEAT per axis, at UVs in the project's convention (v up).

Texel (r, c) of an (H, W[, C]) image whose row 0 is the image's top (glTF v = 0) has its centre
at u = (c + ½)/W, glTF v = 1 − v_up = (r + ½)/H.  No mipmaps: the bake's lookups are points.
Used by the bake's cut-outs (baker.rays.passes) and normal maps (baker.texels.normal_map).
"""

from __future__ import annotations

import numpy as np

REPEAT, CLAMP, MIRROR = 10497, 33071, 33648            # glTF wrap modes (GL enums)
NEAREST, LINEAR = 9728, 9729                            # glTF magFilter values (GL enums)


def wrap(i: np.ndarray, n: int, mode: int) -> np.ndarray:
    """Texel indices wrapped as a GL wrap mode does."""
    if mode == CLAMP:
        return np.clip(i, 0, n - 1)
    if mode == MIRROR:            # period 2n: 0 … n−1, then n−1 … 0
        i = np.mod(i, 2 * n)
        return np.where(i < n, i, 2 * n - 1 - i)
    return np.mod(i, n)


def sample_texture(image: np.ndarray, uv: np.ndarray, mag_filter: int = LINEAR,
                   wrap_s: int = REPEAT, wrap_t: int = REPEAT) -> np.ndarray:
    """The image at UVs (k, 2) (v up): (k,) or (k, C), in the image's dtype's float kind."""
    h, w = image.shape[:2]
    x = uv[:, 0].astype(np.float64) * w
    y = (1.0 - uv[:, 1].astype(np.float64)) * h
    if mag_filter == NEAREST:
        c = wrap(np.floor(x).astype(np.int64), w, wrap_s)
        r = wrap(np.floor(y).astype(np.int64), h, wrap_t)
        return image[r, c]
    x, y = x - 0.5, y - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0).astype(np.float32), (y - y0).astype(np.float32)
    if image.ndim == 3:           # one weight for all channels
        fx, fy = fx[:, None], fy[:, None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    c0, c1 = wrap(x0, w, wrap_s), wrap(x0 + 1, w, wrap_s)
    r0, r1 = wrap(y0, h, wrap_t), wrap(y0 + 1, h, wrap_t)
    top = image[r0, c0] * (1 - fx) + image[r0, c1] * fx
    bottom = image[r1, c0] * (1 - fx) + image[r1, c1] * fx
    return top * (1 - fy) + bottom * fy
