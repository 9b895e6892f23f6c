"""Spherical harmonics of an equirect environment to any band, and of its residual.

The basis, its order and its exact rotation about +Y are baker.common.sh's (the bake's transfer
is projected on the same functions).  The projection weighs each pixel centre by its row's
exact solid angle Ω_j (baker.environments.equirect.row_solid_angles):

    b_k = Σ_p Ω_p L_p Y_k(d_p),   G_kj = Σ_p Ω_p Y_k(d_p) Y_j(d_p),   L = G⁻¹ b.

G is the discrete Gram matrix of the basis on the map's grid.  It is the identity up to
O((l/H)²) (the midpoint rule in θ), so L is the projection ∫ L Y_k dω to that order; with
the correction a map sampled from a band-limited function gives back its coefficients to
float precision, and because the column sums of cos mφ · cos m'φ and the like are exact on
the W columns, G couples only equal m, with the same blocks for m and −m: G commutes with the
rotation about +Y, so rotating the coefficients equals projecting a map rotated by whole
columns.  The map is read in bands of rows, so a large float32 map is never copied whole.
"""

from __future__ import annotations

import numpy as np

from . import equirect
from ..common.sh import TRANSFER_BANDS, sh_basis, sh_rotate_y  # noqa: F401  (sh_rotate_y: re-exported)

_ROWS = 64     # rows per band of the projection: bounded memory whatever the map's size


def sh_project(radiance: np.ndarray, bands: int = TRANSFER_BANDS) -> np.ndarray:
    """Coefficients (bands², C) float64 of an (H, W, C) equirect map (module doc)."""
    radiance = np.asarray(radiance)
    h, w = radiance.shape[:2]
    n = bands * bands
    omega = equirect.row_solid_angles(h, w)
    b = np.zeros((n, radiance.shape[2]))
    gram = np.zeros((n, n))
    for i0 in range(0, h, _ROWS):
        rows = slice(i0, min(i0 + _ROWS, h))
        v = (np.arange(rows.start, rows.stop) + 0.5) / h
        u = (np.arange(w) + 0.5) / w
        y = sh_basis(equirect.direction_from_uv(u[None, :], v[:, None]), bands)   # (r, W, n)
        wy = y * omega[rows, None, None]
        band = np.asarray(radiance[rows], dtype=np.float64)
        b += np.einsum("rwk,rwc->kc", wy, band, optimize=True)
        gram += np.einsum("rwk,rwj->kj", wy, y, optimize=True)
    return np.linalg.solve(gram, b)


def residual_coefficients(radiance: np.ndarray, max_lights: int, bands: int = TRANSFER_BANDS):
    """(lights, coefficients (bands², 3) of the residual): what the lights of
    baker.environments.lights.split_environment leave, projected (the lights are removed
    pixel by pixel there, so residual + lights = environment)."""
    from .lights import split_environment

    split = split_environment(radiance, max_lights)
    return split.lights, sh_project(split.residual, bands)


def sh_shade(coeffs: np.ndarray, transfer: np.ndarray) -> np.ndarray:
    """Σ_k T_k L_k: the irradiance (..., C) a texel of transfer T (..., bands²) receives from an
    environment of coefficients L (bands², C); for an open surface it is E(N) of the band-limited
    environment."""
    return np.asarray(transfer, dtype=np.float64) @ np.asarray(coeffs, dtype=np.float64)
