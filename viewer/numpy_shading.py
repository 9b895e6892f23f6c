"""The viewer's shading and display maths in numpy: the reference its GLSL is tested against.

Everything follows DESIGN.md ("Shading models", "Colour") and baker/equirect.py; the GLSL
twins live in shaders/mesh.frag.glsl, shaders/tonemap.glsl and shaders/post.frag.glsl.
"""

from __future__ import annotations

import numpy as np

from baker import equirect

MODES = ("vm", "ao", "no-occlusion", "reference", "shaded", "visibility", "bent")
MODE_INDEX = {name: i for i, name in enumerate(MODES)} | {"flat": 7}
COLOUR_MODES = ("visibility", "bent")       # shown as values, not as radiance
TONEMAPS = {"none": 0, "aces": 1, "reinhard": 2}


def shade(mode: str, visibility: np.ndarray, bent: np.ndarray, normal: np.ndarray,
          irradiance: np.ndarray | None, alpha: float, albedo: float,
          shaded: np.ndarray | None = None) -> np.ndarray:
    """Radiance (..., 3) of one mode at points with V (...,), B (..., 3) as filtered (not yet
    re-normalised), interpolated normals N (..., 3); irradiance: (h, w, 3) equirect E; alpha:
    environment rotation in radians; shaded: (..., 3) texture-space radiance for the map modes.
    """
    n = normal / np.linalg.norm(normal, axis=-1, keepdims=True)
    length = np.linalg.norm(bent, axis=-1, keepdims=True)
    b = np.where(length > 1e-6, bent / np.maximum(length, 1e-30), n)
    v = np.asarray(visibility, dtype=np.float64)[..., None]
    if mode == "vm":
        e = equirect.sample_bilinear(irradiance, equirect.environment_lookup_direction(b, alpha))
        return albedo / np.pi * v * e
    if mode == "ao":
        return np.repeat(albedo * v, 3, axis=-1)
    if mode == "no-occlusion":
        e = equirect.sample_bilinear(irradiance, equirect.environment_lookup_direction(n, alpha))
        return albedo / np.pi * e
    if mode in ("reference", "shaded"):
        return np.asarray(shaded, dtype=np.float64)
    if mode == "visibility":
        return np.repeat(v, 3, axis=-1)
    if mode == "bent":
        return 0.5 * b + 0.5
    raise ValueError(f"unknown mode {mode!r}")


def tonemap(x: np.ndarray, name: str) -> np.ndarray:
    """Tone map linear values (after exposure) into [0, 1]: 'aces' (Narkowicz fit), 'reinhard', 'none'."""
    x = np.maximum(np.asarray(x, dtype=np.float64), 0.0)
    if name == "aces":
        return np.clip(x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0)
    if name == "reinhard":
        return x / (1.0 + x)
    if name == "none":
        return np.clip(x, 0.0, 1.0)
    raise ValueError(f"unknown tone map {name!r}")


def display(radiance: np.ndarray, exposure: float, tonemap_name: str) -> np.ndarray:
    """Display values in [0, 1] (sRGB-encoded) of linear radiance: ×2^EV, tone map, sRGB."""
    from baker.images import linear_to_srgb

    return linear_to_srgb(tonemap(np.asarray(radiance) * 2.0 ** exposure, tonemap_name))


def bilinear_texture(image_top_first: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """GL_LINEAR + CLAMP_TO_EDGE lookup of a map stored row 0 = top (v = 1) at GL uv (..., 2).

    The viewer uploads such maps flipped, so GL's t = v addresses row (1 − v)·R from the top.
    """
    img = np.asarray(image_top_first, dtype=np.float64)[::-1]
    h, w = img.shape[:2]
    x = np.clip(uv[..., 0] * w - 0.5, 0.0, w - 1.0)
    y = np.clip(uv[..., 1] * h - 0.5, 0.0, h - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.int64), w - 1)
    y0 = np.minimum(np.floor(y).astype(np.int64), h - 1)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = x - x0, y - y0
    if img.ndim == 3:
        fx, fy = fx[..., None], fy[..., None]
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bottom = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return top * (1 - fy) + bottom * fy
