"""Equirect (lat-long) conventions shared by baker, viewer and tests (DESIGN.md, "Conventions").

H×W maps with W = 2H, row 0 at the top (+Y). For row j, column i:
    θ = π (j + ½) / H  (polar angle from +Y),   φ = 2π (i + ½) / W,
    d(θ, φ) = (sin θ sin φ, cos θ, −sin θ cos φ)
so the image centre (φ = π) looks along +Z.  Inverse: u = atan2(d.x, −d.z) / 2π mod 1,
v = acos(d.y) / π.  Pixel solid angle: DESIGN's midpoint weight is (2π/W)(π/H) sin θ;
we use the exact band area (2π/W)(cos θ_top − cos θ_bottom), which sums to 4π exactly and
makes a constant environment give E = π to rounding at any resolution.

Environment rotation by α about +Y: radiance arriving from world direction d is
L_env(R_y(−α) d), with R_y(α) = [[cos α, 0, sin α], [0, 1, 0], [−sin α, 0, cos α]].
"""

from __future__ import annotations

import numpy as np


def direction_from_uv(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unit directions (..., 3) float64 for equirect coordinates u, v in [0, 1] (v = 0 at +Y)."""
    u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    theta, phi = np.pi * v, 2.0 * np.pi * u
    s = np.sin(theta)
    return np.stack([s * np.sin(phi), np.cos(theta), -s * np.cos(phi)], axis=-1)


def uv_from_direction(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Equirect (u, v) in [0, 1) × [0, 1] for directions (..., 3); need not be normalised."""
    d = np.asarray(d, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    u = np.mod(np.arctan2(d[..., 0], -d[..., 2]) / (2.0 * np.pi), 1.0)
    v = np.arccos(np.clip(d[..., 1], -1.0, 1.0)) / np.pi
    return u, v


def pixel_directions(height: int, width: int | None = None) -> np.ndarray:
    """Directions of the pixel centres of an H×W equirect map, (H, W, 3) float64."""
    width = 2 * height if width is None else width
    v = (np.arange(height) + 0.5) / height
    u = (np.arange(width) + 0.5) / width
    return direction_from_uv(u[None, :], v[:, None])


def exact_pixel_solid_angles(height: int, width: int | None = None) -> np.ndarray:
    """Exact solid angle of each equirect pixel, (H, W) float64; sums to 4π to rounding."""
    width = 2 * height if width is None else width
    edges = np.pi * np.arange(height + 1) / height
    row = (2.0 * np.pi / width) * (np.cos(edges[:-1]) - np.cos(edges[1:]))
    return np.repeat(row[:, None], width, axis=1)


def rotation_y(alpha: float) -> np.ndarray:
    """R_y(α) (3, 3) float64, α in radians: [[cos, 0, sin], [0, 1, 0], [−sin, 0, cos]]."""
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def environment_lookup_direction(world_dir: np.ndarray, alpha: float) -> np.ndarray:
    """Direction to look up in the unrotated map for world direction d: R_y(−α) d, (..., 3)."""
    return np.asarray(world_dir, dtype=np.float64) @ rotation_y(-alpha).T


def sample_bilinear(image: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Bilinear lookup of an (H, W, C) equirect map at directions (..., 3), wrapping in u.

    Matches GL_LINEAR with REPEAT in u and CLAMP_TO_EDGE in v on texel centres.
    """
    h, w = image.shape[:2]
    u, v = uv_from_direction(d)
    x = u * w - 0.5
    y = np.clip(v * h - 0.5, 0.0, h - 1.0)
    x0 = np.floor(x).astype(np.int64)
    y0 = np.minimum(np.floor(y).astype(np.int64), h - 1)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    x0w, x1w = np.mod(x0, w), np.mod(x0 + 1, w)
    y1 = np.minimum(y0 + 1, h - 1)
    top = image[y0, x0w] * (1 - fx) + image[y0, x1w] * fx
    bottom = image[y1, x0w] * (1 - fx) + image[y1, x1w] * fx
    return top * (1 - fy) + bottom * fy
