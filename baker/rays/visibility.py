"""Visibility per surface point (seed §1, §3, §4, §5): V = visible fraction, B = mean visible direction.

`visibility_at_points` is the kernel: for k surface points with shading and geometric normals it
casts the seed's Halton rays (through baker.rays.sampling) against an Occluder, in bounded blocks of
texels spread over threads, and returns V, B and the rays spent per point.  Each block is
generated (its texels' offsets drawn for it alone: baker.rays.sampling.texel_offsets_at, never the
map's whole table), traced and reduced inside one worker, so memory is O(block) beyond the
(k,) results and the numpy work runs in parallel with Embree (both release the GIL).

A direction below the geometric surface (d · N_g ≤ 0, possible when the shading normal differs
from the face normal) counts as occluded without being traced.

With `transfer` the same rays also give the shadowed SH transfer (Sloan, Kautz & Snyder 2002)
T_k = ∫ V(ω) max(0, N·ω) Y_k(ω) dω on baker.common.sh's basis (bands 0–4, world frame).  The
open hemisphere's part is known exactly, Â_l Y_k(N) (Funk–Hecke), so only what is blocked is
estimated, a control variate: T_k = Â_l Y_k(N) − (1/n) Σ_blocked Y_k(ω) (N·ω) / pdf(ω), the
weight being π for cosine weighting (pdf = N·ω / π) and 2π (N·ω) for uniform (pdf = 1 / 2π).
Its expectation is that of the plain estimate (1/n) Σ_visible (the rays' own sum of every
Y_k (N·ω)/pdf has expectation Â_l Y_k(N)), but its error grows with the blocked share, not
with the whole hemisphere's: an open texel's T is exact, and under a one-sided sky a mostly
open texel's shade is not a 100-ray Monte Carlo of that sky (measured in docs/quality.md).
Under a constant environment L the shade Σ_k T_k L_k is π V L for a cosine-weighted bake:
T_0 L_0 = (π Y_0 − π Y_0 (1 − V))(4π Y_0 L) with Y_0² = 1/4π.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from . import sampling
from ..common.sh import (TRANSFER_BANDS, TRANSFER_COEFFICIENTS, clamped_cosine_coefficients,
                         weighted_basis_sums)
from ..common.checks import check_finite_array
from ..common.parallel import one_blas_thread
from .raytrace import Occluder
from .settings import RAY, RAY_OPTIONS, check_option

# Rays per worker block: bounds memory (≈ 40 bytes per ray in flight) whatever texels × rays.
BLOCK_RAYS = 1 << 17

Z = 1.96  # the Agresti–Coull interval's z (95 %)


@dataclass(frozen=True)
class RaySettings:
    """How rays are cast per texel (defaults, ranges and flags: baker.rays.settings.RAY_OPTIONS).

    weighting: "cosine" (the default, measured better) or "uniform" (the seed's).
    rays: the count per texel (fixed), or the cap (adaptive).  Adaptive: batches of `batch`
    rays continue the Halton sequence, and `rule` says when a texel stops:

    - "seed" (seed §4): after `patience` consecutive batches that change V by at most
      `tolerance` and B by at most `angle_tolerance` degrees.
    - "error": once the estimate's own uncertainty is small, with at least `min_rays` rays: the
      Agresti–Coull standard error of V, √(p̃(1−p̃)/ñ) with ñ = n + z², p̃ = (k + z²/2)/ñ,
      z = 1.96, is at most `v_error`, and (unless ao_only) the angular standard error of the
      mean visible direction, √((1 − R̄²)/(k R̄²)) from the resultant length R̄ of the k visible
      unit directions, is at most `b_error` degrees, or k·B's error weighs little: that angle
      times V is at most `b_error` too (a texel that sees almost nothing).
    """

    rays: int = RAY["rays"].default
    weighting: str = RAY["weighting"].default
    seed: int = RAY["seed"].default
    adaptive: bool = RAY["adaptive"].default
    batch: int = RAY["batch"].default
    patience: int = RAY["patience"].default
    tolerance: float = RAY["tolerance"].default
    angle_tolerance: float = RAY["angle_tolerance"].default
    rule: str = RAY["rule"].default
    v_error: float = RAY["v_error"].default
    b_error: float = RAY["b_error"].default
    min_rays: int = RAY["min_rays"].default
    ao_only: bool = RAY["ao_only"].default
    max_distance: float | None = RAY["max_distance"].default
    threads: int | None = RAY["threads"].default
    ignore_backfaces: bool = RAY["ignore_backfaces"].default   # read by baker.rays.passes
    transfer: bool = RAY["transfer"].default

    def validate(self) -> None:
        """UserError (naming the `vismap bake` flag) for a value out of range or not finite:
        the ranges and choices of baker.rays.settings.RAY_OPTIONS."""
        for option in RAY_OPTIONS:
            check_option(option, getattr(self, option.field))


@dataclass
class PointVisibility:
    """Per point: visibility (k,) float32, bent (k, 3) float32 unit (N where ao_only or no ray
    escapes), rays (k,) int32 rays cast; transfer (k, 25) float32 (module doc) or None."""

    visibility: np.ndarray
    bent: np.ndarray
    rays: np.ndarray
    transfer: np.ndarray | None = None

    @classmethod
    def empty(cls, k: int, transfer: bool = False) -> "PointVisibility":
        """k points' zeros, to be filled with `put` (a tile's or a job's results)."""
        return cls(np.zeros(k, np.float32), np.zeros((k, 3), np.float32), np.zeros(k, np.int32),
                   np.zeros((k, TRANSFER_COEFFICIENTS), np.float32) if transfer else None)

    def put(self, rows, other: "PointVisibility") -> None:
        """Every field of `other` into these points' `rows` (a slice or indices)."""
        self.visibility[rows], self.bent[rows], self.rays[rows] = other.visibility, other.bent, other.rays
        if self.transfer is not None:
            self.transfer[rows] = other.transfer


def block_rays(occluder: Occluder, settings: RaySettings, points: np.ndarray, offsets: np.ndarray,
               position: np.ndarray, normal: np.ndarray, geo_normal: np.ndarray):
    """The rays of a block of k points for Halton points (s, 2).

    Returns (world (k, s, 3) float32 directions, above (k, s) bool: above the geometric
    surface, origins (k, 3) float32 offset along N_g, in the occluder's local frame).
    """
    world, above = sampling.world_directions(points, offsets, settings.weighting, normal, geo_normal)
    return world, above, occluder.to_local(occluder.offset_origins(position, geo_normal))


def _trace_block(occluder: Occluder, settings: RaySettings, points: np.ndarray, texels: np.ndarray,
                 position: np.ndarray, normal: np.ndarray,
                 geo_normal: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Cast the given Halton points' rays for a block of points (their texel indices `texels`,
    whose offsets are drawn here: baker.rays.sampling.texel_offsets_at).

    Returns (visible count (k,), sum of visible world directions (k, 3) or None when ao_only,
    the transfer's sum (`_transfer_sum`, (k, 25) float64) or None without the transfer).
    Rays below the geometric surface are traced with the rest (cheaper than compacting them
    out) and then counted as occluded.
    """
    offsets = sampling.texel_offsets_at(texels, settings.seed)
    position = np.asarray(position, dtype=np.float64)
    normal = np.asarray(normal, dtype=np.float64)
    geo_normal = np.asarray(geo_normal, dtype=np.float64)
    world, above, origins = block_rays(occluder, settings, points, offsets, position, normal,
                                       geo_normal)
    k, s = above.shape
    hit = occluder.occluded_local(np.repeat(origins, s, axis=0), world.reshape(-1, 3),
                                  settings.max_distance, threads=1)
    visible = above & ~hit.reshape(k, s)
    counts = np.count_nonzero(visible, axis=1)
    tsum = _transfer_sum(visible, world, normal, settings.weighting) if settings.transfer else None
    if settings.ao_only:
        return counts, None, tsum
    return (counts, np.matmul(visible.astype(np.float32)[:, None, :], world)[:, 0, :].astype(np.float64),
            tsum)


def _transfer_sum(visible: np.ndarray, world: np.ndarray, normal: np.ndarray,
                  weighting: str) -> np.ndarray:
    """The block's transfer sum (k, 25) float64: s·Â_l Y_k(N) − Σ over the s rays that do not
    escape of Y_k(ω) (N·ω) / pdf(ω) (module doc), by baker.common.sh.weighted_basis_sums
    (float32 per ray, about 70 ns a ray on one core)."""
    s = visible.shape[1]
    hidden = ~visible
    if weighting == "cosine":                       # (N·ω) / pdf = π
        blocked = np.pi * weighted_basis_sums(hidden.astype(np.float32), world, TRANSFER_BANDS)
    else:
        cos = np.einsum("ksj,kj->ks", world, normal.astype(np.float32))
        weight = np.where(hidden, np.maximum(cos, 0), np.float32(0))   # (N·ω) / pdf = 2π N·ω
        blocked = 2.0 * np.pi * weighted_basis_sums(weight, world, TRANSFER_BANDS)
    return s * clamped_cosine_coefficients(normal, TRANSFER_BANDS) - blocked


def _normalised(world: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Bent normals from summed visible directions; N where nothing escaped."""
    length = np.linalg.norm(world, axis=1, keepdims=True)
    return np.where(length > 1e-12, world / np.maximum(length, 1e-300), normal)


@one_blas_thread
def visibility_at_points(occluder: Occluder, position: np.ndarray, normal: np.ndarray,
                         geo_normal: np.ndarray, point_ids: np.ndarray, settings: RaySettings,
                         offset_count: int, progress=None) -> PointVisibility:
    """V and B at k points (object space; normals unit (k, 3), any float dtype).

    point_ids (k,) int: each point's texel index into the per-texel offset table of
    `offset_count` rows, so results do not depend on which points are baked together.

    Memory beyond the inputs and the (k,) results: one block of rays per thread, and for a
    fixed ray count nothing else (each block's V and B are final); adaptive bakes keep running
    sums, 36 bytes per point.
    """
    settings.validate()
    k = len(position)
    point_ids = np.asarray(point_ids, dtype=np.int64)
    if k and (point_ids.min() < 0 or point_ids.max() >= offset_count):
        raise ValueError("point_ids must index the offset table of offset_count rows")
    total = settings.rays
    points = sampling.halton_2d(total)
    threads = settings.threads or occluder.threads
    vis = np.zeros(k, dtype=np.float32)
    bent = np.zeros((k, 3), dtype=np.float32)
    transfer = np.zeros((k, TRANSFER_COEFFICIENTS), dtype=np.float32) if settings.transfer else None
    if not settings.adaptive:
        per_block = max(1, BLOCK_RAYS // total)
        blocks = [slice(i, min(i + per_block, k)) for i in range(0, k, per_block)]

        def work(ids):
            counts, dsum, tsum = _trace_block(occluder, settings, points, point_ids[ids],
                                              position[ids], normal[ids], geo_normal[ids])
            vis[ids] = (counts / total).astype(np.float32)
            if tsum is not None:
                transfer[ids] = (tsum / total).astype(np.float32)
            n = np.asarray(normal[ids], dtype=np.float64)
            bent[ids] = n if dsum is None else _normalised(dsum, n)
            return ids.stop - ids.start

        with ThreadPoolExecutor(max(threads, 1)) as pool:
            for done in pool.map(work, blocks):
                if progress is not None:
                    progress.advance(done * total)
        rays = np.full(k, total, dtype=np.int32)
    else:
        vis, bent, rays, transfer = _adaptive(occluder, position, normal, geo_normal, point_ids,
                                              settings, points, threads, progress)
    check_finite_array(vis, "the baked visibility V")
    check_finite_array(bent, "the baked bent normals B")
    if transfer is not None:
        check_finite_array(transfer, "the baked transfer T")
    return PointVisibility(vis, bent, rays, transfer)


def _adaptive(occluder, position, normal, geo_normal, point_ids, settings, points, threads,
              progress):
    """Batches of rays continuing the Halton sequence until each point's rule stops it."""
    k = len(position)
    total = settings.rays
    vis_count = np.zeros(k, dtype=np.int64)
    direction_sum = np.zeros((k, 3), dtype=np.float64)
    transfer_sum = np.zeros((k, TRANSFER_COEFFICIENTS)) if settings.transfer else None
    rays = np.zeros(k, dtype=np.int32)
    step = settings.batch
    active = np.arange(k)
    stable = np.zeros(k, dtype=np.int32)
    prev_v = np.zeros(k)
    prev_b = np.zeros((k, 3))
    start = 0
    with ThreadPoolExecutor(max(threads, 1)) as pool:
        while active.size and start < total:
            count = min(step, total - start)
            per_block = max(1, BLOCK_RAYS // count)
            blocks = [active[i:i + per_block] for i in range(0, active.size, per_block)]

            def work(ids, start=start, count=count):
                return _trace_block(occluder, settings, points[start:start + count], point_ids[ids],
                                    position[ids], normal[ids], geo_normal[ids])

            for ids, (counts, dsum, tsum) in zip(blocks, pool.map(work, blocks)):
                vis_count[ids] += counts
                if dsum is not None:
                    direction_sum[ids] += dsum
                if tsum is not None:
                    transfer_sum[ids] += tsum
                if progress is not None:
                    progress.advance(ids.size * count)
            rays[active] += count
            start += count
            if settings.rule == "error":
                active = _uncertain(active, vis_count, direction_sum, rays, settings)
            else:
                active = _still_active(active, vis_count, direction_sum, rays, stable, prev_v, prev_b,
                                       settings, first=(start == count))
    vis = (vis_count / np.maximum(rays, 1)).astype(np.float32)
    normal = np.asarray(normal, dtype=np.float64)
    bent = normal if settings.ao_only else _normalised(direction_sum, normal)
    transfer = (None if transfer_sum is None else
                (transfer_sum / np.maximum(rays, 1)[:, None]).astype(np.float32))
    return vis, bent.astype(np.float32), rays, transfer


def _still_active(active, vis_count, direction_sum, rays, stable, prev_v, prev_b, settings, first):
    """Seed §4: count consecutive batches that changed neither V nor B significantly."""
    v = vis_count[active] / rays[active]
    s = direction_sum[active]
    length = np.linalg.norm(s, axis=1, keepdims=True)
    b = np.where(length > 0, s / np.maximum(length, 1e-300), 0.0)
    if first:
        calm = np.zeros(active.size, dtype=bool)
    else:
        calm = np.abs(v - prev_v[active]) <= settings.tolerance
        if not settings.ao_only:
            cos_change = np.sum(b * prev_b[active], axis=1)
            both_empty = (length[:, 0] == 0) & (np.linalg.norm(prev_b[active], axis=1) == 0)
            calm &= (cos_change >= np.cos(np.radians(settings.angle_tolerance))) | both_empty
    stable[active] = np.where(calm, stable[active] + 1, 0)
    prev_v[active] = v
    prev_b[active] = b
    return active[stable[active] < settings.patience]


def _uncertain(active, vis_count, direction_sum, rays, settings):
    """The "error" rule: the texels whose V or B is still uncertain (see RaySettings)."""
    n = rays[active].astype(np.float64)
    k = vis_count[active].astype(np.float64)
    n_t = n + Z * Z
    p_t = (k + Z * Z / 2) / n_t
    done = (n >= settings.min_rays) & (np.sqrt(p_t * (1 - p_t) / n_t) <= settings.v_error)
    if not settings.ao_only:
        length = np.linalg.norm(direction_sum[active], axis=1)
        r_bar = np.minimum(length / np.maximum(k, 1), 1.0)
        spread = np.sqrt(np.maximum(1 - r_bar * r_bar, 0) / np.maximum(k * r_bar * r_bar, 1e-300))
        angle = np.degrees(np.where(k > 0, spread, np.pi))
        done &= np.minimum(angle, angle * k / n) <= settings.b_error
    return active[~done]


def two_sided_visibility(occluder: Occluder, position: np.ndarray, normal: np.ndarray,
                         geo_normal: np.ndarray, point_ids: np.ndarray, settings: RaySettings,
                         offset_count: int, two_sided: np.ndarray | None, progress=None,
                         trace=None) -> tuple[PointVisibility, np.ndarray]:
    """`visibility_at_points`, and for the points of double-sided surfaces (two_sided (k,) bool)
    also the hemisphere of their back side (about −N, origins offset along −N_g, the same Halton
    offsets): the more open side is kept (V greater; a tie keeps the front), because engines
    read one occlusion texture for both sides of a double-sided material and a shell whose
    faces point inward is seen from its back.  Rays counts both sides.  Returns the result and
    (k,) bool: where the back side was kept.  trace: the tracer (visibility_at_points)."""
    trace = trace or visibility_at_points
    front = trace(occluder, position, normal, geo_normal, point_ids, settings, offset_count,
                  progress)
    back_kept = np.zeros(len(position), dtype=bool)
    if two_sided is None or not np.any(two_sided):
        return front, back_kept
    sel = np.flatnonzero(two_sided)
    back = trace(occluder, position[sel], -np.asarray(normal[sel]), -np.asarray(geo_normal[sel]),
                 np.asarray(point_ids)[sel], settings, offset_count, progress)
    better = back.visibility > front.visibility[sel]
    keep = sel[better]
    front.visibility[keep] = back.visibility[better]
    front.bent[keep] = back.bent[better]
    if front.transfer is not None:
        front.transfer[keep] = back.transfer[better]
    front.rays[sel] += back.rays
    back_kept[keep] = True
    return front, back_kept
