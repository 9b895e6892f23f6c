"""Cone-aware irradiance: the environment prefiltered for a few visible-cone apertures.

The seed reads E(B), the irradiance over the whole hemisphere about the bent normal, and scales
it by V.  A texel in a crease sees only a narrow cone about B, and E(B) averages the light
over far more sky than that cone holds.  The "bent cone" reads instead, for the cone of
half-angle θ about B whose cosine-weighted share of the hemisphere is V (sin²θ = V for a
cosine-weighted V),

    Ē_θ(n) = π · ∫_{ω·n ≥ cos θ} L(ω) (ω·n) dω / ∫_{ω·n ≥ cos θ} (ω·n) dω,

the irradiance the surface would get if the cone's mean (cosine-weighted) radiance filled the
hemisphere; the model is then (ρ/π)·V·Ē_θ(B).  Ē_90° = E exactly, so V = 1 gives the seed's
value; a constant environment gives π for every θ.

`cone_stack` holds Ē for the apertures sin²θ_k = (k + 1)/K, k = 0 … K−1 (equal steps, so a
3-D texture with linear filtering between layers interpolates it in one fetch, as the viewer
does); `cone_lookup` interpolates linearly in sin²θ = V between the two nearest layers
(V below 1/K reads the narrowest).  Measured (docs/design-notes.md, "Bent cone"): it lowers
the cosine VM's error on every environment tried and does nothing useful for the uniform VM,
so only cosine-weighted bundles use it.
"""

from __future__ import annotations

import numpy as np

from . import equirect

APERTURES = 8                  # layers; sin²θ_k = (k + 1) / APERTURES
STACK_HEIGHT = 32              # each layer is (32, 64): the cones are wide and smooth
SOURCE_HEIGHT = 64             # the environment area-averaged to this many rows first


def aperture_sin2(count: int = APERTURES) -> np.ndarray:
    """sin²θ of the stack's layers, (count,) float64, the widest (1, a hemisphere) last."""
    return (np.arange(count) + 1.0) / count


def cone_stack(radiance: np.ndarray, count: int = APERTURES, height: int = STACK_HEIGHT,
               source_height: int = SOURCE_HEIGHT) -> np.ndarray:
    """Ē for each aperture: (count, height, 2·height, 3) float32 equirect maps.

    Exact quadrature over the environment area-averaged to `source_height` rows, or to the next
    whole multiple of `height` rows when it is smaller or not such a multiple (clamped
    cosine inside the cone, exact pixel solid angles), normalised per output so that a constant
    environment gives π.  As in baker.environments.irradiance's exact map, the kernel depends on azimuth only
    through φ_n − φ_p, so each (output row, source row) pair is a circular convolution in φ:
    one FFT per pair and aperture instead of an outputs × pixels matrix.
    """
    # the source's rows: a whole multiple of the output's, so that every output azimuth is one of
    # the source's columns (the FFT's circular shift); at most source_height unless finer is
    # needed, refined (by exact area overlap) rather than coarsened where the map is smaller
    sh = min(int(source_height), radiance.shape[0])
    sh = height * max(1, -(-sh // height))
    src = equirect.area_resample(np.asarray(radiance, dtype=np.float64), sh) \
        if radiance.shape[:2] != (sh, 2 * sh) else np.asarray(radiance, dtype=np.float64)
    sw, channels = src.shape[1], src.shape[2]
    width = 2 * height
    f = sw // width
    omega = equirect.row_solid_angles(sh, sw)
    cos_dphi = equirect.azimuth_cosines(sw, f, 1)          # the source's grid: p = f, q = 1
    spectrum = np.fft.rfft(src * omega[:, None, None], axis=1)            # (sh, nf, c)
    a, b = equirect.dot_terms(equirect.row_angles(height), equirect.row_angles(sh))
    cosine = a[..., None] + b[..., None] * cos_dphi[None, None, :]        # (h, sh, sw) n·ω
    cos_min = np.sqrt(np.maximum(0.0, 1.0 - aperture_sin2(count)))
    stack = np.empty((count, height, width, channels))
    for k in range(count):
        kernel = np.where(cosine >= cos_min[k], np.maximum(cosine, 0.0), 0.0)
        gspec = np.fft.rfft(kernel, axis=2)                                 # (h, sh, nf)
        conv = np.einsum("rsk,skc->rkc", gspec, spectrum, optimize=True)
        full = np.fft.irfft(conv, n=sw, axis=1)                             # (h, sw, c)
        norm = gspec[:, :, 0].real @ omega                                  # Σ kernel·Ω, per row
        stack[k] = full[:, ::f, :] * (np.pi / np.maximum(norm, 1e-300))[:, None, None]
    return np.maximum(stack, 0.0).astype(np.float32)


def cone_lookup(stack: np.ndarray, visibility: np.ndarray, bent: np.ndarray,
                rotation: float = 0.0) -> np.ndarray:
    """Ē at the bent normals B (..., 3) for the apertures sin²θ = V (...), (..., 3) float64.

    Bilinear in each layer (baker.environments.equirect.sample_bilinear, the rotated lookup R_y(−α) B),
    linear between the two layers that bracket V.
    """
    count = len(stack)
    sin2 = aperture_sin2(count)
    v = np.clip(np.asarray(visibility, dtype=np.float64), sin2[0], 1.0)
    lower = np.clip(np.searchsorted(sin2, v) - 1, 0, count - 2) if count > 1 else np.zeros(v.shape, int)
    t = (v - sin2[lower]) / (sin2[lower + 1] - sin2[lower]) if count > 1 else np.zeros(v.shape)
    look = equirect.environment_lookup_direction(bent, rotation) if rotation else np.asarray(bent)
    out = np.zeros(v.shape + (stack.shape[-1],))
    for k in range(count):
        weight = np.where(lower == k, 1.0 - t, 0.0) + np.where(lower + 1 == k, t, 0.0)
        if weight.any():
            out += weight[..., None] * equirect.sample_bilinear(stack[k].astype(np.float64), look)
    return out
