"""Cosine-filtered environments: E(n) = ∫ L(ω) max(0, n·ω) dω (DESIGN.md, "Irradiance").

DRAFT by the lead; the environment issue's owner extends this module (SH9, exact method
details, EXR output). `irradiance_map` is what the viewer relies on: keep its signature.
"""

from __future__ import annotations

import numpy as np

from . import equirect


def area_downsample(radiance: np.ndarray, height: int) -> np.ndarray:
    """Area-average an (H, W, C) equirect map to (height, 2·height, C); H must be a multiple."""
    h, w, c = radiance.shape
    if h <= height:
        return radiance.astype(np.float64)
    f = h // height
    if h % height or w % (2 * height):
        raise ValueError("environment height must be a multiple of the target height")
    # Weight by solid angle so the average is over the sphere, not over the image.
    omega = equirect.exact_pixel_solid_angles(h, w)[:, :, None]
    weighted = (radiance * omega).reshape(height, f, 2 * height, w // (2 * height), c).sum(axis=(1, 3))
    area = omega.reshape(height, f, 2 * height, w // (2 * height), 1).sum(axis=(1, 3))
    return weighted / area


def irradiance_map(radiance: np.ndarray, size: tuple[int, int] = (128, 64),
                   source_height: int = 128) -> np.ndarray:
    """Exact cosine convolution: (size[1], size[0], 3) float32 equirect map of E(n).

    One matrix product: output directions × input pixels (clamped cosine × solid angle),
    over the environment area-averaged to `source_height` rows.
    """
    width, height = size
    src = area_downsample(np.asarray(radiance, dtype=np.float64), min(source_height, radiance.shape[0]))
    sh, sw = src.shape[:2]
    omega = equirect.exact_pixel_solid_angles(sh, sw).reshape(-1)
    src_dirs = equirect.pixel_directions(sh, sw).reshape(-1, 3)
    out_dirs = equirect.pixel_directions(height, width).reshape(-1, 3)
    kernel = np.maximum(out_dirs @ src_dirs.T, 0.0) * omega[None, :]
    return (kernel @ src.reshape(-1, 3)).reshape(height, width, 3).astype(np.float32)
