"""The physically accurate reference: (ρ/π) ∫ L_α(ω) Vis(ω) max(0, N·ω) dω per texel.

Monte Carlo over the full-resolution environment (taken as constant over each pixel) with
multiple importance sampling of the environment (baker.environments.sampler) and of the cosine
lobe about N, balance heuristic.  Rays start at the surface point offset along the geometric
normal (Occluder.offset_origins); a direction below the geometric surface counts as occluded.
Two independent halves of the samples give the estimate's own noise.  Texels without surface
are filled by pull-push, like the VM.
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..environments import equirect
from ..rays import sampling
from ..bundle.spec import Bundle
from ..environments.sampler import EnvironmentSampler
from ..rays.raytrace import default_threads
from ..common.shading_models import DEFAULT_ALBEDO, DEFAULT_SAMPLES
from .surface import bundle_occluder, surface_texels

_BLOCK_TEXELS = 1024           # texels per batch (fixed: results do not depend on threads)


@dataclass
class ReferenceResult:
    """rgb: (R, R, 3) float32 radiance (gutters filled); halves: the two independent estimates
    on the surface texels (k, 3); noise: relative RMS noise of rgb, rms(A − B)/2 / rms(rgb),
    over surface texels and channels; rays: rays traced; samples: per texel."""

    rgb: np.ndarray
    halves: tuple[np.ndarray, np.ndarray]
    mask: np.ndarray
    noise: float
    samples: int
    rays: int
    seconds: float


def _reference_block(occluder, sampler: EnvironmentSampler, position, normal, geo_normal,
                     rotation: float, n_env: int, n_cos: int, rng: np.random.Generator):
    """One MIS estimate of ∫ L Vis max(0, N·ω) dω for m texels; returns ((m, 3), rays traced)."""
    m = len(position)
    rot_world = equirect.rotation_y(rotation)       # map frame -> world: ω = R_y(α) d
    # Strategy 1: the environment.  The pixel choice is stratified over the texel's n_env samples
    # (sample k draws its CDF value in [k, k+1)/n_env): a sun holding 75 % of the power then gets
    # 75 % of them, ±1, instead of a binomial count.  Each sample stays uniform: unbiased.
    strata = np.arange(n_env)[None, :]
    u_pix = (strata + rng.random((m, n_env))) / n_env
    d_env, pix_env = sampler.sample(u_pix, rng.random((m, n_env)), rng.random((m, n_env)))
    w_env = d_env @ rot_world.T
    # Strategy 2: cosine about N (sampling.cosine_hemisphere, pdf cos/π), Latin-hypercube
    # stratified in (ξ1, ξ2).  The warp is fed 1 − ξ2 (z = √(1 − ξ2), sin θ = √ξ2), which keeps
    # the strata where this estimator has always put them.
    strata = np.arange(n_cos)[None, :]
    xi2 = (strata + rng.random((m, n_cos))) / n_cos
    xi1 = (rng.permuted(np.broadcast_to(strata, (m, n_cos)), axis=1) + rng.random((m, n_cos))) / n_cos
    local = sampling.cosine_hemisphere(np.stack([xi1, 1.0 - xi2], axis=-1))   # (m, n_cos, 3)
    t, b = sampling.tangent_frames(normal)
    w_cos = (local[..., 0:1] * t[:, None, :] + local[..., 1:2] * b[:, None, :]
             + local[..., 2:3] * normal[:, None, :])
    pix_cos = sampler.pixel_of(w_cos @ rot_world)     # d = R_y(−α) ω = ω @ R_y(α)
    omega = np.concatenate([w_env, w_cos], axis=1)    # (m, n, 3) world directions
    pix = np.concatenate([pix_env, pix_cos], axis=1)
    cos_n = np.einsum("mkd,md->mk", omega, normal)
    cos_g = np.einsum("mkd,md->mk", omega, geo_normal)
    # Balance heuristic: f / (n_env p_env + n_cos p_cos), summed over all samples of both.
    denom = n_env * sampler.pdf_omega[pix] + n_cos * np.maximum(cos_n, 0.0) / np.pi
    radiance = sampler.radiance.reshape(-1, 3)[pix]                   # (m, n, 3)
    live = (cos_n > 0.0) & (cos_g > 0.0) & (denom > 0.0) & sampler.lit[pix]
    weight = np.where(live, cos_n / np.where(denom > 0.0, denom, 1.0), 0.0)
    idx = np.flatnonzero(live)
    if len(idx):
        origins = occluder.offset_origins(position, geo_normal)
        mi = idx // omega.shape[1]
        blocked = occluder.occluded(origins[mi], omega.reshape(-1, 3)[idx])
        weight.reshape(-1)[idx[blocked]] = 0.0
    return np.einsum("mk,mkc->mc", weight, radiance), len(idx)


def shade_reference(bundle: Bundle, radiance: np.ndarray, rotation: float = 0.0,
                    albedo: float = DEFAULT_ALBEDO, samples: int = DEFAULT_SAMPLES, seed: int = 0,
                    threads: int | None = None, progress=None) -> ReferenceResult:
    """The physically accurate direct lighting (ρ/π) ∫ L_α Vis max(0, N·ω) dω per texel.

    samples per texel (rounded up to a multiple of 4): half from each strategy, in two
    independent halves (RNG streams (seed, block, half)), so the result depends only on the
    inputs and the seed, not on threads.  radiance: the full-resolution environment.
    """
    samples = max(4, int(-(-int(samples) // 4) * 4))
    per = samples // 4
    surface = surface_texels(bundle)
    occluder = bundle_occluder(bundle, threads=1)
    sampler = EnvironmentSampler.build(radiance)
    count = len(surface.index)
    pos, nrm, gnm = surface.position, surface.normal, surface.geometric_normal
    halves = [np.zeros((count, 3)), np.zeros((count, 3))]
    blocks = list(range(0, count, _BLOCK_TEXELS))
    rays = [0] * len(blocks)
    lock = threading.Lock()
    start = time.perf_counter()

    def work(bi: int) -> None:
        s = blocks[bi]
        e = min(s + _BLOCK_TEXELS, count)
        for half in (0, 1):
            rng = np.random.default_rng([int(seed), bi, half])
            est, n = _reference_block(occluder, sampler, pos[s:e], nrm[s:e], gnm[s:e], rotation,
                                      per, per, rng)
            halves[half][s:e] = est
            rays[bi] += n
        if progress is not None:
            with lock:
                progress.advance(e - s)

    n_threads = threads or default_threads()
    if n_threads <= 1:
        for bi in range(len(blocks)):
            work(bi)
    else:
        with ThreadPoolExecutor(n_threads) as pool:
            list(pool.map(work, range(len(blocks))))
    scale = albedo / np.pi
    a, b = halves[0] * scale, halves[1] * scale
    mean = 0.5 * (a + b)
    rms = float(np.sqrt(np.mean(mean ** 2))) if count else 0.0
    noise = float(np.sqrt(np.mean((a - b) ** 2)) / 2.0 / rms) if rms > 0 else 0.0
    return ReferenceResult(rgb=surface.to_map(mean), halves=(a, b), mask=surface.mask,
                           noise=noise, samples=samples, rays=int(sum(rays)),
                           seconds=time.perf_counter() - start)
