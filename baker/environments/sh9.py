"""Nine-coefficient spherical harmonics (bands 0–2) of an equirect environment, and SH9 irradiance.

Ramamoorthi & Hanrahan (2001): project L on the real spherical harmonics of bands 0–2, scale
band l by the clamped-cosine factor A_l (A_0 = π, A_1 = 2π/3, A_2 = π/4) and evaluate.  The
projection integrates each basis function exactly over each pixel (L taken as constant over a
pixel), so a constant map gives L_00 = 2√π and all else 0 to rounding.

Basis (order k = 0..8, in world coordinates x, y, z of the unit direction, +Y up; the same
Cartesian formulas as R&H's, applied to our axes without any swap):
    Y0 = √(1/4π)                 Y1 = √(3/4π) y        Y2 = √(3/4π) z      Y3 = √(3/4π) x
    Y4 = √(15/4π) x y            Y5 = √(15/4π) y z     Y6 = √(5/16π) (3 z² − 1)
    Y7 = √(15/4π) x z            Y8 = √(15/16π) (x² − y²)
E(n) = Σ_k A_l(k) L_k Y_k(n).  Readers of the EXR header (vismap:sh9_*) must use this order.
"""

from __future__ import annotations

import numpy as np

from . import equirect

SH9_CONSTANTS = (
    np.sqrt(1.0 / (4.0 * np.pi)),   # c0
    np.sqrt(3.0 / (4.0 * np.pi)),   # c1
    np.sqrt(15.0 / (4.0 * np.pi)),  # c2
    np.sqrt(5.0 / (16.0 * np.pi)),  # c20
    np.sqrt(15.0 / (16.0 * np.pi)),  # c22
)
# Clamped-cosine convolution factors per coefficient (band 0, 1, 1, 1, 2 × 5).
SH9_BAND_FACTORS = np.array([np.pi] + [2.0 * np.pi / 3.0] * 3 + [np.pi / 4.0] * 5)
SH9_BASIS_DOC = ("real SH bands 0-2, order [1, y, z, x, xy, yz, 3z^2-1, xz, x^2-y^2] with constants "
                 "sqrt(1/4pi), sqrt(3/4pi) x3, sqrt(15/4pi), sqrt(15/4pi), sqrt(5/16pi), sqrt(15/4pi), "
                 "sqrt(15/16pi); world axes, +Y up; E = sum A_l L_lm Y_lm, A = pi, 2pi/3, pi/4")

def sh9_basis(dirs: np.ndarray) -> np.ndarray:
    """The nine real SH basis values (..., 9) at unit directions (..., 3) (order: module doc)."""
    d = np.asarray(dirs, dtype=np.float64)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    c0, c1, c2, c20, c22 = SH9_CONSTANTS
    return np.stack([np.full_like(x, c0), c1 * y, c1 * z, c1 * x, c2 * x * y, c2 * y * z,
                     c20 * (3.0 * z * z - 1.0), c2 * x * z, c22 * (x * x - y * y)], axis=-1)


def _sh9_pixel_integrals(height: int, width: int):
    """Per-row and per-column integrals giving ∫_pixel Y_k dω exactly, as separable terms.

    Returns (rows, cols, terms): rows[name] (H,), cols[name] (W,), and for each k a list of
    (coefficient, row name, column name) with ∫_pixel(j,i) Y_k dω = Σ coef·rows[r][j]·cols[c][i].
    With d = (sin θ sin φ, cos θ, −sin θ cos φ) and dω = sin θ dθ dφ.
    """
    te = equirect.row_edges(height)
    pe = 2.0 * np.pi * np.arange(width + 1) / width
    s, c = np.sin(te), equirect.row_edge_cosines(height)
    d = np.diff
    rows = {
        "1": -d(c),                                  # ∫ sin θ
        "c": d(s * s) / 2.0,                         # ∫ cos θ sin θ
        "s": d(te / 2.0 - np.sin(2.0 * te) / 4.0),   # ∫ sin² θ
        "sc": d(s ** 3) / 3.0,                       # ∫ sin² θ cos θ
        "ss": d(-c + c ** 3 / 3.0),                  # ∫ sin³ θ
        "cc": d(-(c ** 3) / 3.0),                    # ∫ cos² θ sin θ
    }
    cols = {
        "1": d(pe),
        "s": d(-np.cos(pe)),
        "c": d(np.sin(pe)),
        "ss": d(pe / 2.0 - np.sin(2.0 * pe) / 4.0),
        "cc": d(pe / 2.0 + np.sin(2.0 * pe) / 4.0),
        "sc": d(np.sin(pe) ** 2 / 2.0),
    }
    c0, c1, c2, c20, c22 = SH9_CONSTANTS
    terms = [
        [(c0, "1", "1")],
        [(c1, "c", "1")],                       # y = cos θ
        [(-c1, "s", "c")],                      # z = −sin θ cos φ
        [(c1, "s", "s")],                       # x = sin θ sin φ
        [(c2, "sc", "s")],                      # xy
        [(-c2, "sc", "c")],                     # yz
        [(3.0 * c20, "ss", "cc"), (-c20, "1", "1")],  # 3z² − 1
        [(-c2, "ss", "sc")],                    # xz
        [(c22, "ss", "ss"), (-c22, "cc", "1")],  # x² − y²
    ]
    return rows, cols, terms


def sh9_project(radiance: np.ndarray) -> np.ndarray:
    """SH9 coefficients (9, C) float64 of an equirect map, each basis integrated exactly per pixel.

    L_k = Σ_pixels L_p ∫_pixel Y_k dω: the exact projection of the piecewise-constant image.
    """
    h, w = radiance.shape[:2]
    rows, cols, terms = _sh9_pixel_integrals(h, w)
    col_matrix = np.stack(list(cols.values()), axis=1)                  # (W, 6)
    by_col_all = np.empty((h, col_matrix.shape[1], radiance.shape[2]))
    for i0 in range(0, h, 256):                                         # bands: bounded memory
        band = np.asarray(radiance[i0:i0 + 256], dtype=np.float64)
        by_col_all[i0:i0 + 256] = np.einsum("hwc,wk->hkc", band, col_matrix, optimize=True)
    by_col = {name: by_col_all[:, k] for k, name in enumerate(cols)}
    out = np.zeros((9, radiance.shape[2]))
    for k, parts in enumerate(terms):
        for coef, r, cname in parts:
            out[k] += coef * (rows[r] @ by_col[cname])
    return out


def sh9_irradiance_coefficients(coeffs: np.ndarray) -> np.ndarray:
    """E's SH9 coefficients (9, C): A_l · L_lm (Ramamoorthi & Hanrahan 2001, eq. 7)."""
    return np.asarray(coeffs, dtype=np.float64) * SH9_BAND_FACTORS[:, None]


def sh9_irradiance(coeffs: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """E(n) (..., C) from L's SH9 coefficients (9, C) at unit directions (..., 3)."""
    return sh9_basis(dirs) @ sh9_irradiance_coefficients(coeffs)


def sh9_rotate_y(coeffs: np.ndarray, alpha: float) -> np.ndarray:
    """Coefficients (9, C) of the rotated function f_α(d) = f(R_y(−α) d), exact to rounding.

    Bands 0–2 are closed under rotation, so Y(R_y(−α) d) = M Y(d) for a 9×9 M; M is solved
    from the basis at 32 fixed generic directions (an exact linear fit).
    """
    rng = np.random.default_rng(12345)
    d = rng.normal(size=(32, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    y = sh9_basis(d)
    y_rot = sh9_basis(equirect.environment_lookup_direction(d, alpha))
    # f_α(d) = Σ_k c_k Y_k(R⁻¹ d) = Σ_j c'_j Y_j(d): solve Y c' = Y_rot c.
    m, *_ = np.linalg.lstsq(y, y_rot, rcond=None)  # (9, 9): Y @ m = Y_rot
    return m @ np.asarray(coeffs, dtype=np.float64)
