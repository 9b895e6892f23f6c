"""Real spherical harmonics about +Y to any band, their exact rotation about +Y, and the
clamped cosine's zonal coefficients: the basis of the bake's shadowed transfer
(baker.rays.visibility) and of the environments' SH projection (baker.environments.shn), so it
lives below both stages.

The pole is world +Y (docs/conventions.md: +Y up) and the azimuth is the equirect φ, so with
d(θ, φ) = (sin θ sin φ, cos θ, −sin θ cos φ) the polar frame is (X, Y, Z) = (−d_z, d_x, d_y):
X = sin θ cos φ, Y = sin θ sin φ, Z = cos θ.  For band l and −l ≤ m ≤ l, index k = l² + l + m,

    Y_l0 = K_l0 Q_l^0(Z),  Y_lm = √2 K_lm Q_l^m(Z) Re (X + iY)^m,  Y_l,−m = √2 K_lm Q_l^m(Z) Im (X + iY)^m

with K_lm = √((2l + 1)/4π · (l − m)!/(l + m)!) and Q_l^m = dᵐP_l/dzᵐ (no Condon–Shortley
phase), so that sinᵐθ Q_l^m(cos θ) is the associated Legendre function and (X + iY)^m =
sinᵐθ e^{imφ}.  Q obeys Q_m^m = (2m − 1)!!, Q_{m+1}^m = (2m + 1) Z Q_m^m and
(l − m) Q_l^m = (2l − 1) Z Q_{l−1}^m − (l + m − 1) Q_{l−2}^m: polynomials only, no trigonometry,
so the bake evaluates them per ray in float32.

Rotation about +Y: R_y(−α) d(θ, φ) = d(θ, φ + α), so f_α(d) = f(R_y(−α) d) (the viewer's
environment rotation) has, per band and m > 0,
    c'_m = c_m cos mα + c_−m sin mα,   c'_−m = c_−m cos mα − c_m sin mα,   c'_l0 = c_l0:
exact, no fit.  Funk–Hecke: ∫ max(0, N·ω) Y_lm(ω) dω = Â_l Y_lm(N), with Â_0 = π, Â_1 = 2π/3,
Â_l = 0 for odd l > 1 and Â_l = 2π (−1)^{l/2 − 1} / ((l + 2)(l − 1)) · l! / (2^l ((l/2)!)²) for
even l ≥ 2 (Ramamoorthi & Hanrahan 2001, eq. 8).
"""

from __future__ import annotations

from math import factorial, pi, sqrt

import numpy as np

# The bake's band limit: bands 0–4, 25 coefficients (docs/quality.md, "The residual's
# directions": 5 % of the reference or better on every environment of the tables).
TRANSFER_BANDS = 5
TRANSFER_COEFFICIENTS = TRANSFER_BANDS ** 2


def coefficient_count(bands: int) -> int:
    """Coefficients of bands 0 … bands − 1: bands²."""
    return int(bands) ** 2


def band_of(count: int) -> np.ndarray:
    """The band l of each of `count` = bands² coefficients, (count,) int."""
    bands = int(round(sqrt(count)))
    return np.repeat(np.arange(bands), 2 * np.arange(bands) + 1)


def order_of(count: int) -> np.ndarray:
    """The order m of each of `count` = bands² coefficients, (count,) int."""
    bands = int(round(sqrt(count)))
    return np.concatenate([np.arange(-l, l + 1) for l in range(bands)])


def _k(l: int, m: int) -> float:
    return sqrt((2 * l + 1) / (4.0 * pi) * factorial(l - m) / factorial(l + m))


def sh_basis(dirs: np.ndarray, bands: int = TRANSFER_BANDS, dtype=np.float64) -> np.ndarray:
    """Y_k at unit world directions (..., 3): (..., bands²) in `dtype` (order: module doc)."""
    d = np.asarray(dirs, dtype=dtype)
    x, y, z = -d[..., 2], d[..., 0], d[..., 1]           # the polar frame about +Y
    out = np.empty(d.shape[:-1] + (bands * bands,), dtype=dtype)
    re, im = np.ones_like(x), np.zeros_like(x)             # (X + iY)^m, m = 0
    for m in range(bands):
        # Q_l^m(z) for l = m, m + 1, …, by the three-term recurrence
        q_prev, q = None, np.full_like(z, float(np.prod(np.arange(1, 2 * m, 2))))
        for l in range(m, bands):
            if l == m + 1:
                q_prev, q = q, (2 * m + 1) * z * q
            elif l > m + 1:
                q_prev, q = q, ((2 * l - 1) * z * q - (l + m - 1) * q_prev) / (l - m)
            k = l * l + l
            if m == 0:
                out[..., k] = _k(l, 0) * q
            else:
                c = sqrt(2.0) * _k(l, m) * q
                out[..., k + m] = c * re
                out[..., k - m] = c * im
        re, im = re * x - im * y, re * y + im * x
    return out


def sh_rotate_y(coeffs: np.ndarray, alpha: float) -> np.ndarray:
    """Coefficients (bands², ...) of f_α(d) = f(R_y(−α) d), exact (module doc), float64."""
    c = np.asarray(coeffs, dtype=np.float64)
    out = c.copy()
    bands = int(round(sqrt(c.shape[0])))
    for l in range(1, bands):
        k = l * l + l
        for m in range(1, l + 1):
            cm, sm = np.cos(m * alpha), np.sin(m * alpha)
            out[k + m] = c[k + m] * cm + c[k - m] * sm
            out[k - m] = c[k - m] * cm - c[k + m] * sm
    return out


def clamped_cosine_zonal(bands: int = TRANSFER_BANDS) -> np.ndarray:
    """Â_l (bands,): ∫ max(0, N·ω) Y_lm(ω) dω = Â_l Y_lm(N) (module doc, closed form)."""
    out = np.zeros(bands)
    for l in range(bands):
        if l == 0:
            out[l] = pi
        elif l == 1:
            out[l] = 2.0 * pi / 3.0
        elif l % 2 == 0:
            out[l] = (2.0 * pi * (-1.0) ** (l // 2 - 1) / ((l + 2) * (l - 1))
                      * factorial(l) / (2 ** l * factorial(l // 2) ** 2))
    return out


def clamped_cosine_coefficients(normal: np.ndarray, bands: int = TRANSFER_BANDS) -> np.ndarray:
    """SH coefficients (..., bands²) of ω ↦ max(0, N·ω) for unit normals (..., 3): Â_l Y_lm(N)."""
    return sh_basis(normal, bands) * clamped_cosine_zonal(bands)[band_of(bands * bands)]
