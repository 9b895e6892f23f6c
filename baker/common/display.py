"""From linear radiance to what is shown: luminance, exposure for a key, tone maps, sRGB.

The one home of these rules for every picture the project writes: the PNG previews beside
EXRs (baker.common.images.srgb_preview), the viewer's numpy reference of its GLSL
(viewer.numpy_shading; shaders/tonemap.glsl is the GLSL twin of `tonemap` and
`linear_to_srgb`, and gets the tone maps' numbers as #defines from viewer.numpy_shading),
the headless viewer's auto exposure and the figures.  `srgb_to_linear` is the way back, for
sRGB-encoded inputs (8-bit environments, glTF base-colour textures).

Exposure is in EV: radiance × 2^EV.  A *key* rule picks the exposure that maps a luminance
statistic (a median, a percentile) of a picture to a target value, the key; each caller says
which statistic and which key (`luminance_statistic`, then `exposure_for_key` or
`scale_for_key`).
"""

from __future__ import annotations

import numpy as np

from .names import TONEMAPS  # noqa: F401  (display.TONEMAPS: the tone maps by number)

# Rec. 709 / sRGB luminance of linear RGB.
LUMINANCE_WEIGHTS = (0.2126, 0.7152, 0.0722)


def luminance(rgb: np.ndarray) -> np.ndarray:
    """Rec. 709 / sRGB luminance of linear RGB (..., 3), in the input's float type."""
    rgb = np.asarray(rgb)
    wr, wg, wb = LUMINANCE_WEIGHTS
    return wr * rgb[..., 0] + wg * rgb[..., 1] + wb * rgb[..., 2]


def luminance_statistic(values: np.ndarray, statistic: str | float = "median",
                        mask: np.ndarray | None = None, positive_only: bool = False) -> float:
    """The median (statistic "median") or the `statistic`-th percentile of luminance `values`
    over `mask` (all of them when None), of the positive ones only if `positive_only`; 0 when
    none is selected (a black picture)."""
    values = np.asarray(values)
    sel = values[mask] if mask is not None else values.reshape(-1)
    if positive_only:
        sel = sel[sel > 0]
    if not sel.size:
        return 0.0
    return float(np.median(sel) if statistic == "median" else np.percentile(sel, statistic))


def scale_for_key(value: float, key: float) -> float:
    """The factor that maps a luminance statistic `value` to `key`: key / value (1 when value
    is 0: nothing is lit)."""
    return key / value if value > 0 else 1.0


def exposure_for_key(value: float, key: float) -> float:
    """The exposure (EV) that maps a luminance statistic `value` to `key`: log2(key / value)
    (0 when value is 0: nothing is lit)."""
    return float(np.log2(scale_for_key(value, key)))


def tonemap(x: np.ndarray, name: str) -> np.ndarray:
    """Tone map linear values (after exposure) into [0, 1]: 'aces' (Narkowicz's 2015 fit of the
    ACES RRT+ODT), 'reinhard' (x / (1 + x)), 'none' (a clip); negative values are 0."""
    x = np.maximum(np.asarray(x, dtype=np.float64), 0.0)
    if name == "aces":
        return np.clip(x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0)
    if name == "reinhard":
        return x / (1.0 + x)
    if name == "none":
        return np.clip(x, 0.0, 1.0)
    raise ValueError(f"unknown tone map {name!r}")


def srgb_to_linear(encoded: np.ndarray) -> np.ndarray:
    """The sRGB transfer function's inverse, for values in [0, 1] (float32)."""
    c = np.clip(np.asarray(encoded, dtype=np.float32), 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """sRGB transfer function (IEC 61966-2-1) of linear values clipped to [0, 1]."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def display(radiance: np.ndarray, exposure: float = 0.0, tonemap_name: str = "aces") -> np.ndarray:
    """Display values in [0, 1] (sRGB-encoded) of linear RGB (..., 3+): ×2^EV, tone map, sRGB."""
    x = np.asarray(radiance, dtype=np.float64)[..., :3] * 2.0 ** exposure
    return linear_to_srgb(tonemap(x, tonemap_name))


def to_uint8(encoded: np.ndarray) -> np.ndarray:
    """8-bit values of encoded values, clipped to [0, 1] and rounded."""
    return np.round(np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0) * 255.0).astype(np.uint8)
