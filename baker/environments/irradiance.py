"""Cosine-filtered environments: E(n) = ∫ L(ω) max(0, n·ω) dω (docs/conventions.md, "Irradiance").

Two methods:

* exact — quadrature over the environment area-averaged (by solid angle) to `source_height`
  rows, with the exact per-pixel solid angles (2π/W)(cos θ_top − cos θ_bottom) at the pixel
  centres:  E(n) = π Σ_p L_p max(0, n·d_p) Ω_p / Σ_p max(0, n·d_p) Ω_p  (the weights are
  normalised to the clamped cosine's exact integral π, so L = 1 gives E = π to rounding).
  Because the kernel depends on azimuth only through φ_n − φ_p, each (output row, source row)
  pair is a circular convolution in φ, done with FFTs (same sums as the output × input matrix
  product, to rounding, at a fraction of the cost); `_exact_direct` is the plain matrix
  product (bounded: DIRECT_LIMIT kernel values), kept for arbitrary directions and tests.
  Any widths: on the common grid lcm(W_src, W_out), resampling the source's columns only
  where that grid would be too fine (fft_source_width).
* sh9 — Ramamoorthi & Hanrahan (2001), nine coefficients (baker.environments.sh9, which documents the
  basis and its order, as the EXR header vismap:sh9_* stores it).

This module assembles the maps, the error report and the irradiance EXR files; the SH9
projection lives in baker.environments.sh9 and the equirect resampling (area_downsample) in baker.environments.equirect.

Rotation (docs/conventions.md): the environment rotated by α gives E_α(n) = E(R_y(−α) n); every function
here that takes `rotation` rotates the lookup directions, never resamples the map.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from . import equirect
from ..common.checks import check_finite_array
from .envmap import MAX_RADIANCE
from .defaults import DEFAULT_SIZE, DEFAULT_SOURCE_HEIGHT, METHODS
from ..common.errors import UserError
from ..common.images import read_image, write_exr
from .sh9 import (SH9_BAND_FACTORS, SH9_BASIS_DOC, sh9_irradiance, sh9_irradiance_coefficients,
                  sh9_project, sh9_rotate_y)

REPORT_MAX_SOURCE_HEIGHT = 1024
REPORT_MAX_REFERENCE_HEIGHT = 512   # the report's reference grid: twice the output, at most this
LCM_FACTOR = 4            # the FFT grid lcm(W_src, W_out) may be this many times the wider one
DIRECT_LIMIT = 1 << 34    # kernel values (outputs × source pixels) the direct product may take


# --- exact convolution ------------------------------------------------------------------------

def _output_directions(height: int, width: int, rotation: float) -> np.ndarray:
    dirs = equirect.pixel_directions(height, width)
    return equirect.environment_lookup_direction(dirs, rotation) if rotation else dirs


def _exact_direct(src: np.ndarray, dirs: np.ndarray, chunk: int = 512,
                  normalise: bool = True) -> np.ndarray:
    """E at directions (k, 3) by the plain matrix product over an equirect source (float64).

    normalise: scale each output's weights so that Σ_p max(0, n·d_p) Ω_p = π exactly (the
    integral of the clamped cosine), which removes the quadrature's normalisation error: a
    constant environment then gives E = π to rounding.
    """
    sh, sw = src.shape[:2]
    if len(dirs) * sh * sw > DIRECT_LIMIT:
        raise UserError(f"direct quadrature of {len(dirs)} directions over a {sw}x{sh} source "
                        f"({len(dirs) * sh * sw:.2g} kernel values) exceeds {DIRECT_LIMIT:.2g}; "
                        "use exact_irradiance (FFT) or fewer directions")
    omega = equirect.exact_pixel_solid_angles(sh, sw).reshape(-1)
    src_dirs = equirect.pixel_directions(sh, sw).reshape(-1, 3)
    weighted = src.reshape(-1, src.shape[2]) * omega[:, None]
    out = np.empty((len(dirs), src.shape[2]))
    for s in range(0, len(dirs), chunk):
        kernel = np.maximum(dirs[s:s + chunk] @ src_dirs.T, 0.0)
        out[s:s + chunk] = kernel @ weighted
        if normalise:
            out[s:s + chunk] *= (np.pi / (kernel @ omega))[:, None]
    return out


def _column_resample(src: np.ndarray, width: int) -> np.ndarray:
    """Area average of the columns of src (H, W, C) to `width` columns (exact footprints in φ,
    so every row's ∫ L dφ is kept; a whole-multiple upsampling replicates pixels)."""
    w = src.shape[1]
    if w == width:
        return src
    return np.einsum("bj,ijc->ibc", equirect.column_weights(width, w), src, optimize=True)


def fft_source_width(source_width: int, width: int) -> int:
    """The source width the FFT path works with for an output `width` wide: the source's own
    when lcm(source, output) is at most LCM_FACTOR × the wider of the two, else the nearest
    width that divides the output or is a multiple of it (no narrower than the source)."""
    lcm = math.lcm(source_width, width)
    if lcm <= LCM_FACTOR * max(source_width, width):
        return source_width
    if source_width >= width:
        return width * max(1, round(source_width / width))
    return min(d for d in range(source_width, width + 1) if width % d == 0)


def _exact_fft(src: np.ndarray, height: int, width: int, rotation: float,
               max_elements: int = 1 << 23, progress=None) -> np.ndarray:
    """Exact E at the pixel centres of an (height, width) map, rotated lookup; any widths.

    E(j, i) = Σ_s Ω_s Σ_I L(s, I) max(0, a + b cos(φ_i + α − φ_I)),  a = cos θ_j cos θ_s,
    b = sin θ_j sin θ_s.  On the common grid of M = lcm(W_s, W) azimuths, p = M/W, q = M/W_s:
    φ_i − φ_I = 2π(p·i − q·I + (p − q)/2)/M, so the inner sum is the circular convolution of
    L(s, ·) placed at every q-th sample (its M-point spectrum is its W_s-point spectrum
    repeated) with g(t) = k(2π(t + (p − q)/2)/M + α), read at t = p·i.  The same sums as the
    matrix product `_exact_direct`, to rounding.  Output rows j and H−1−j see the same kernels
    with the source rows reversed (θ → π − θ flips both cosines), so each kernel spectrum
    serves two rows.  Cost ∝ H·H_s·M·log M; exact_irradiance keeps M ≤ LCM_FACTOR·max(W_s, W).
    """
    sh, sw, c = src.shape
    M = math.lcm(sw, width)
    p, q = M // width, M // sw
    theta_o, theta_s = equirect.row_angles(height), equirect.row_angles(sh)
    omega = equirect.row_solid_angles(sh, sw)
    cos_dphi = equirect.azimuth_cosines(M, p, q, rotation)                 # (M,)
    # the source weighted by Ω with a channel of ones (the normalisation Σ k Ω, which depends on
    # i mod q when q > 1), its W_s-point spectrum repeated to the M-point rfft's frequencies
    weighted = np.concatenate([src, np.ones((sh, sw, 1))], axis=2) * omega[:, None, None]
    spectrum = np.fft.fft(weighted, axis=1)[:, np.arange(M // 2 + 1) % sw, :]  # (sh, nf, c+1)
    out = np.empty((height, width, c))
    half = (height + 1) // 2
    psi = 2.0 * np.pi * 0.5 * (p - q) / M + rotation
    rows = max(1, max_elements // (sh * M))
    for j0 in range(0, half, rows):
        jj = np.arange(j0, min(j0 + rows, half))
        a, b = equirect.dot_terms(theta_o[jj], theta_s)
        # the clamp acts only where a − b < 0 < a + b; elsewhere g is 0 (a + b ≤ 0) or
        # a + b cos(·), whose rfft is a·M at k = 0 and (b·M/2)·e^{iψ} at k = 1, exactly
        clamped = np.flatnonzero(((a - b < 0) & (a + b > 0)).any(axis=0))
        lo, hi = (clamped[0], clamped[-1] + 1) if clamped.size else (0, 0)
        outside = np.ones(sh, bool)
        outside[lo:hi] = False
        unclamped = (a - b >= 0) & outside[None, :]
        a_out, b_out = np.where(unclamped, a, 0.0), np.where(unclamped, b, 0.0)
        gspec = None
        if hi > lo:
            g = np.multiply(b[:, lo:hi, None], cos_dphi[None, None, :])
            g += a[:, lo:hi, None]
            gspec = np.fft.rfft(np.maximum(g, 0.0, out=g), axis=2)         # (r, s, nf)
        mirror = height - 1 - jj
        for rows_out, spec, keep in ((jj, spectrum, slice(None)), (mirror, spectrum[::-1], mirror >= half)):
            if not rows_out[keep].size:
                continue
            if gspec is not None:
                conv = np.einsum("rsk,skc->rkc", gspec[keep], spec[lo:hi], optimize=True)
            else:
                conv = np.zeros((rows_out[keep].size, M // 2 + 1, c + 1), complex)
            conv[:, 0, :] += M * (a_out[keep] @ spec[:, 0, :])
            if M > 2:
                conv[:, 1, :] += (0.5 * M * np.exp(1j * psi)) * (b_out[keep] @ spec[:, 1, :])
            else:
                conv[:, M // 2, :] += M * np.cos(psi) * (b_out[keep] @ spec[:, M // 2, :])
            full = np.fft.irfft(conv, n=M, axis=1)[:, ::p, :]              # (r, W, c+1)
            out[rows_out[keep]] = full[..., :c] * (np.pi / full[..., c:])
        if progress is not None:
            progress.advance(len(jj) + int((mirror >= half).sum()))
    # FFT round-off leaves ±1e-16·max where E is 0 (the dark side of a small light): E ≥ 0.
    return np.maximum(out, 0.0)


def exact_irradiance(radiance: np.ndarray, size: tuple[int, int] = DEFAULT_SIZE,
                     source_height: int | None = DEFAULT_SOURCE_HEIGHT,
                     rotation: float = 0.0, progress=None) -> np.ndarray:
    """Exact E (float64) at the pixel centres of a (size[1], size[0]) map; source_height None = full.

    Always the FFT path: the source is area-averaged to `source_height` rows, and its columns
    area-resampled (fft_source_width) only where its width and the output's have too large a
    common multiple.  progress: a baker.common.progress.Progress counting output rows (height).
    """
    width, height = size
    sh = radiance.shape[0] if source_height is None else min(int(source_height), radiance.shape[0])
    src = equirect.area_downsample(radiance, sh)
    src = _column_resample(src, fft_source_width(src.shape[1], width))
    return _exact_fft(src, height, width, rotation, progress=progress)


def brute_force_irradiance(radiance: np.ndarray, dirs: np.ndarray, chunk: int = 256) -> np.ndarray:
    """E at arbitrary directions (..., 3) by quadrature over every pixel of the full map (float64).

    Midpoint rule with exact pixel solid angles, not normalised (independent of the exact
    method's normalisation); slow (k × H·W), for tests and error reports.
    """
    dirs = np.asarray(dirs, dtype=np.float64)
    shape = dirs.shape[:-1]
    radiance = np.asarray(radiance, dtype=np.float64)
    out = _exact_direct(radiance, dirs.reshape(-1, 3), chunk=chunk, normalise=False)
    return out.reshape(*shape, radiance.shape[2])


# --- the map ----------------------------------------------------------------------------------

def irradiance_map(radiance: np.ndarray, size: tuple[int, int] = DEFAULT_SIZE,
                   source_height: int = DEFAULT_SOURCE_HEIGHT, method: str = "exact",
                   rotation: float = 0.0, progress=None) -> np.ndarray:
    """Cosine-filtered equirect map E, (size[1], size[0], 3) float32, size = (width, height).

    method "exact": quadrature over the environment area-averaged to `source_height` rows
    (FFT circular convolution; equal to the output × input matrix product to rounding);
    "sh9": R&H's nine-coefficient approximation from the full-resolution map.  rotation α
    (radians): the map of the environment rotated by α, E_α(n) = E(R_y(−α) n).
    """
    width, height = (int(size[0]), int(size[1]))
    if width != 2 * height or height < 1:
        raise UserError(f"irradiance map size {width}x{height} is not 2:1")
    if method == "exact":
        out = exact_irradiance(radiance, (width, height), source_height, rotation, progress)
    elif method == "sh9":
        out = sh9_irradiance(sh9_project(radiance), _output_directions(height, width, rotation))
    else:
        raise UserError(f"unknown filtering method {method!r} (choose {' or '.join(METHODS)})")
    return check_finite_array(out, "the irradiance map").astype(np.float32)


def filter_environment(radiance: np.ndarray, size: tuple[int, int] = DEFAULT_SIZE,
                       method: str = "exact", rotation: float = 0.0,
                       source_height: int = DEFAULT_SOURCE_HEIGHT,
                       progress=None) -> tuple[np.ndarray, np.ndarray]:
    """(E map (h, w, 3) float32, SH9 of the rotated environment's L (9, 3)) for filter-env.

    progress: a baker.common.progress.Progress over the output rows (size[1]), exact method only."""
    sh9 = sh9_rotate_y(sh9_project(radiance), rotation)
    if method == "sh9":
        out_dirs = equirect.pixel_directions(int(size[1]), int(size[0]))
        E = check_finite_array(sh9_irradiance(sh9, out_dirs), "the irradiance map")
        return E.astype(np.float32), sh9
    return irradiance_map(radiance, size, source_height, method, rotation, progress), sh9


# --- error report -----------------------------------------------------------------------------

def filtering_errors(radiance: np.ndarray, size: tuple[int, int] = DEFAULT_SIZE,
                     source_height: int = DEFAULT_SOURCE_HEIGHT, emap: np.ndarray | None = None,
                     progress=None) -> dict:
    """Relative errors of SH9 and of the exact map against full-resolution quadrature.

    The reference is the exact convolution over the full map (area-averaged to 1024 rows when
    taller) at the pixel centres of a grid
    twice as fine as the output, at most REPORT_MAX_REFERENCE_HEIGHT rows (so the exact map is
    judged through its bilinear lookup, as a shader sees it, not only at its own pixel
    centres; the cap bounds the report's cost for large maps).  emap: the exact map of
    (radiance, size, source_height) when already computed (filter-env passes its own);
    progress: a Progress over the reference grid's rows.  Relative error of luminance; "mean":
    solid-angle weighted mean over the sphere; "dark_max": the maximum over the dark side, the
    hemisphere of normals facing away from the direction of maximum irradiance.
    """
    from ..common.display import luminance

    width, height = size
    h = min(radiance.shape[0], REPORT_MAX_SOURCE_HEIGHT)
    if radiance.shape[0] > h:      # the reference is area-averaged to at most 1024 rows
        radiance = equirect.area_downsample(radiance, h)
    radiance = np.asarray(radiance, dtype=np.float64)
    fine_h = min(2 * height, REPORT_MAX_REFERENCE_HEIGHT)
    fine_w = 2 * fine_h
    ref = exact_irradiance(radiance, (fine_w, fine_h), source_height=h, progress=progress)
    dirs = equirect.pixel_directions(fine_h, fine_w)
    if emap is None:
        emap = irradiance_map(radiance, (width, height), source_height, "exact")
    approx = {
        "sh9": sh9_irradiance(sh9_project(radiance), dirs),
        "exact": equirect.sample_bilinear(emap.astype(np.float64), dirs),
    }
    lref = luminance(ref)
    weights = equirect.exact_pixel_solid_angles(fine_h, fine_w)
    peak = dirs.reshape(-1, 3)[np.argmax(lref)]
    dark = (dirs @ peak) < 0.0
    valid = lref > 1e-9 * max(float(lref.max()), 1e-30)
    report = {"reference_size": f"{fine_w}x{fine_h}", "source": f"{radiance.shape[1]}x{h}"}
    for name, e in approx.items():
        rel = np.abs(luminance(e) - lref) / np.where(valid, lref, 1.0)
        rel = np.where(valid, rel, 0.0)
        report[name] = {
            "mean": float((rel * weights).sum() / (weights * valid).sum()) if valid.any() else 0.0,
            "max": float(rel.max()),
            "dark_max": float(rel[dark & valid].max()) if (dark & valid).any() else 0.0,
        }
    return report


# --- files ------------------------------------------------------------------------------------

def write_irradiance(path: str | os.PathLike, E: np.ndarray, sh9: np.ndarray,
                     attributes: dict | None = None) -> None:
    """Write E (h, w, 3) as a linear float EXR (channels R, G, B), atomically.

    Header: "vismap:sh9_radiance" (L's coefficients, JSON 9×3 list), "vismap:sh9_irradiance"
    (A_l·L_lm), "vismap:sh9_basis" (the basis, as text), "vismap:conventions"; plus
    `attributes` (e.g. method, rotation_deg, environment_sha256) prefixed "vismap:".
    """
    E = np.asarray(E, dtype=np.float32)
    if E.ndim != 3 or E.shape[2] != 3 or E.shape[1] != 2 * E.shape[0]:
        raise ValueError("E must be (h, 2h, 3)")
    sh9 = np.asarray(sh9, dtype=np.float64).reshape(9, 3)
    attrs = {
        "vismap:kind": "irradiance",
        "vismap:sh9_radiance": json.dumps(sh9.tolist()),
        "vismap:sh9_irradiance": json.dumps(sh9_irradiance_coefficients(sh9).tolist()),
        "vismap:sh9_basis": SH9_BASIS_DOC,
        "vismap:conventions": "equirect, row 0 = +Y, centre looks along +Z; "
                              "E(n) = integral L max(0, n.w) dw (L = 1 gives pi)",
    }
    for key, value in (attributes or {}).items():
        attrs[key if key.startswith("vismap:") else f"vismap:{key}"] = value
    write_exr(path, E, ("R", "G", "B"), attrs)


def irradiance_attributes(path: str | os.PathLike) -> dict:
    """The "vismap:*" header attributes of an irradiance EXR (e.g. environment_sha256,
    rotation_deg, method), without the "vismap:" prefix; {} for a foreign file."""
    _, attrs = read_image(path)
    return {k[len("vismap:"):]: v for k, v in attrs.items() if k.startswith("vismap:")}


def read_irradiance(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(E (h, w, 3) float32, L's SH9 coefficients (9, 3) float64) from an irradiance EXR.

    A file without our header (any 2:1 equirect irradiance map) is accepted: its SH9 are then
    derived from E itself, L_lm = E_lm / A_l (bands 0–2 of E are exactly A_l L_lm).
    """
    pixels, attrs = read_image(path)
    if pixels.shape[2] < 3:
        pixels = np.repeat(pixels[:, :, :1], 3, axis=2)
    E = np.ascontiguousarray(pixels[:, :, :3], dtype=np.float32)
    if E.shape[1] != 2 * E.shape[0]:
        raise UserError(f"{path}: {E.shape[1]}×{E.shape[0]} is not a 2:1 irradiance map")
    if not np.isfinite(E).all() or (E < 0).any():
        raise UserError(f"{path}: irradiance values are NaN, infinite or negative")
    if E.max() > np.pi * MAX_RADIANCE:
        raise UserError(f"{path}: irradiance up to {E.max():.3g}, beyond {np.pi * MAX_RADIANCE:.3g} "
                        "where shading and exposure overflow float32")
    text = attrs.get("vismap:sh9_radiance")
    if text is None:
        return E, sh9_project(E) / SH9_BAND_FACTORS[:, None]
    try:
        sh9 = np.asarray(json.loads(text), dtype=np.float64).reshape(9, 3)
    except (ValueError, TypeError, RecursionError):
        raise UserError(f"{path}: unreadable vismap:sh9_radiance header") from None
    if not np.isfinite(sh9).all():
        raise UserError(f"{path}: vismap:sh9_radiance holds NaN or infinite values")
    return E, sh9
