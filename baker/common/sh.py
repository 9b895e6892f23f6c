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


def _monomial_matrix(bands: int) -> np.ndarray:
    """(2·bands − 1, bands, bands²) M with Y_k = Σ_{j,c} M[j, c, k] P_j Z^c, where P_j runs over
    Re (X + iY)^m (j = m) and Im (X + iY)^m (j = bands − 1 + m) for m ≥ 1: the module doc's
    formulas with each Q_l^m written as a polynomial in Z."""
    from numpy.polynomial import legendre, polynomial

    out = np.zeros((2 * bands - 1, bands, bands * bands))
    for l in range(bands):
        for m in range(l + 1):
            q = legendre.leg2poly(legendre.legder([0] * l + [1], m))      # Q_l^m, powers of Z
            q = polynomial.polytrim(q) if len(q) else q
            k = l * l + l
            scale = _k(l, m) * (1.0 if m == 0 else sqrt(2.0))
            out[m, :len(q), k + m] += scale * q
            if m:
                out[bands - 1 + m, :len(q), k - m] += scale * q
    return out


_MONOMIALS = {}
_CHUNK_RAYS = 1 << 14       # rays per pass of `weighted_basis_sums`: its arrays stay in cache


def weighted_basis_sums(weight: np.ndarray, dirs: np.ndarray, bands: int = TRANSFER_BANDS) -> np.ndarray:
    """Σ_s weight[..., s] Y_k(dirs[..., s, :]), (..., bands²) float64: the bake's transfer sums.

    Equal to `weight @ sh_basis(dirs)` but about eight times cheaper per ray, which is what the
    bake pays: per ray only w·(X + iY)^m (by the recurrence w(X + iY)^m = w(X + iY)^{m−1}·(X + iY))
    and the powers of Z are formed, in float32, a cache-sized chunk of texels at a time; the sums
    Σ_s w Re/Im (X + iY)^m Z^c are one batched product, and Y_k's polynomial coefficients
    (`_monomial_matrix`) are applied to those sums, per texel, in float64.
    """
    if bands not in _MONOMIALS:
        _MONOMIALS[bands] = _monomial_matrix(bands).reshape(-1, bands * bands)
    w = np.asarray(weight, dtype=np.float32)
    lead, s = w.shape[:-1], w.shape[-1]
    d = np.asarray(dirs, dtype=np.float32).reshape(-1, s, 3)
    w = w.reshape(-1, s)
    n = len(w)
    sums = np.empty((n, 2 * bands - 1, bands), dtype=np.float32)
    step = max(1, _CHUNK_RAYS // max(s, 1))
    p = np.empty((min(step, n), 2 * bands - 1, s), dtype=np.float32)
    zc = np.empty((min(step, n), bands, s), dtype=np.float32)
    zc[:, 0] = 1.0                                                   # Z⁰, never overwritten
    tmp = np.empty((min(step, n), s), dtype=np.float32)
    im0 = bands - 1
    for a in range(0, n, step):
        b = min(a + step, n)
        c = b - a
        pc, zcc, t = p[:c], zc[:c], tmp[:c]
        polar = np.ascontiguousarray(d[a:b].transpose(2, 0, 1))     # (3, c, s): d_x, d_y, d_z
        np.negative(polar[2], out=polar[2])
        x, y, z = polar[2], polar[0], polar[1]                       # the polar frame about +Y
        pc[:, 0] = w[a:b]
        np.multiply(pc[:, 0], x, out=pc[:, 1])                       # w X
        np.multiply(pc[:, 0], y, out=pc[:, im0 + 1])                 # w Y
        for m in range(2, bands):
            re, im = pc[:, m - 1], pc[:, im0 + m - 1]
            # (re + i im)(X + iY) = (re X − im Y) + i (re Y + im X)
            np.multiply(re, x, out=pc[:, m])
            np.multiply(im, y, out=t)
            np.subtract(pc[:, m], t, out=pc[:, m])
            np.multiply(re, y, out=pc[:, im0 + m])
            np.multiply(im, x, out=t)
            np.add(pc[:, im0 + m], t, out=pc[:, im0 + m])
        zcc[:, 1] = z
        for k in range(2, bands):
            np.multiply(zcc[:, k - 1], z, out=zcc[:, k])
        np.matmul(pc, zcc.transpose(0, 2, 1), out=sums[a:b])
    return (sums.astype(np.float64).reshape(n, -1) @ _MONOMIALS[bands]).reshape(lead + (bands * bands,))
