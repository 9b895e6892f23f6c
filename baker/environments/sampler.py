"""Importance sampling of an equirect environment, piecewise constant per pixel.

Pixels are chosen ∝ luminance × exact solid angle (baker.environments.equirect), and a direction uniformly
in solid angle inside the pixel (uniform in φ and in cos θ); `pdf_omega` is the solid-angle
pdf of every direction of a pixel.  baker.shading.reference uses it for the MIS reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import equirect
from ..common.display import luminance


@dataclass
class EnvironmentSampler:
    """Piecewise-constant importance sampling of an equirect map by luminance × solid angle.

    pdf in solid angle of a direction in pixel p: P_p / Ω_p, P_p = w_p / Σ w, w_p = Y_p Ω_p.
    """

    radiance: np.ndarray     # (H, W, 3) float32
    lit: np.ndarray          # (H·W,) bool, pixels with any radiance
    cdf: np.ndarray          # (H·W,) float64, last = 1
    pdf_omega: np.ndarray    # (H·W,) float64 solid-angle pdf of each pixel's directions
    cos_edges: np.ndarray    # (H + 1,) cos θ at the row edges

    @classmethod
    def build(cls, radiance: np.ndarray) -> "EnvironmentSampler":
        radiance = np.ascontiguousarray(radiance, dtype=np.float32)
        h, w = radiance.shape[:2]
        omega = equirect.exact_pixel_solid_angles(h, w).reshape(-1)
        weight = np.maximum(luminance(radiance.astype(np.float64)).reshape(-1), 0.0) * omega
        # A pixel with colour but zero luminance cannot exist for non-negative RGB; a map that is
        # black everywhere falls back to uniform sampling.
        if not weight.sum() > 0:
            weight = omega.copy()
        total = weight.sum()
        cdf = np.cumsum(weight) / total
        cdf[-1] = 1.0
        lit = radiance.reshape(-1, 3).max(axis=1) > 0.0
        return cls(radiance, lit, cdf, weight / total / omega, equirect.row_edge_cosines(h))

    @property
    def shape(self) -> tuple[int, int]:
        return self.radiance.shape[:2]

    def sample(self, u_pixel: np.ndarray, u_phi: np.ndarray, u_cos: np.ndarray):
        """(directions (..., 3) in the map's frame, pixel index (...,)) from three uniforms."""
        h, w = self.shape
        # Binary search of sorted keys is several times faster (cache); the result is the same.
        flat = np.ravel(u_pixel)
        order = np.argsort(flat)
        pix = np.empty(flat.shape, dtype=np.int64)
        pix[order] = np.searchsorted(self.cdf, flat[order], side="right")
        pix = np.minimum(pix, h * w - 1).reshape(np.shape(u_pixel))
        row, col = np.divmod(pix, w)
        phi = 2.0 * np.pi * (col + u_phi) / w
        c0, c1 = self.cos_edges[row], self.cos_edges[row + 1]
        cos_t = c0 + u_cos * (c1 - c0)
        sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t * cos_t))
        d = equirect.direction_from_angles(cos_t, sin_t, phi)
        return d, pix

    def pixel_of(self, d: np.ndarray) -> np.ndarray:
        """Index of the pixel containing each unit direction (..., 3) (same cells as `sample`)."""
        h, w = self.shape
        u, v = equirect.uv_from_direction(d)
        col = np.minimum((u * w).astype(np.int64), w - 1)
        row = np.minimum((v * h).astype(np.int64), h - 1)
        return row * w + col
