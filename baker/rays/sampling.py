"""Ray directions for the visibility map (seed §3): Halton points, rotated per texel, warped.

The 2-D Halton sequence (bases 2 and 3) is generated exactly as the seed's incremental C++
class does it, in float32 — including its drift from the exact radical inverse (about 1e-3
within 10,000 points): that drift *is* the seed's sequence.  Each texel adds its own pair of
random offsets modulo 1 (Cranley–Patterson rotation), drawn once per bake from a seeded RNG,
so a direction is a pure function of (texel, sample index, seed): a bake is identical whatever
the batch size or thread count.

The hemisphere warps map ξ = (ξ₁, ξ₂) ∈ [0, 1)² to directions about +Z (seed §3, from Dutré's
compendium), φ = 2πξ₁ and (x, y, z) = (cos φ · √(1 − z²), sin φ · √(1 − z²), z):
    uniform:  z = ξ₂      pdf(ω) = 1 / 2π         (solid angle)
    cosine:   z = √ξ₂     pdf(ω) = cos θ / π
    cone:     z = 1 − ξ₂(1 − cos θ_max)   pdf(ω) = 1 / 2π(1 − cos θ_max) inside the cone
Each is a triple (`WARPS`): sample (ξ → ω), pdf (ω → density in solid angle, 0 below the
horizon) and inverse (ω → ξ), exported as functions and tested together (χ², round trip).
The bake's hot path (`world_directions`) inlines the same warps, fused with the frame.
"""

from __future__ import annotations

import copy
from functools import lru_cache
from typing import Callable, NamedTuple

import numpy as np

from .settings import WEIGHTINGS  # noqa: F401  (the weightings' one home: the bake's options table)

_F32 = np.float32


def _halton_step(base_rec: np.float32, prev: np.float32) -> np.float32:
    """One step of the seed's `Halton::halton` (§3.1), in float32 as C++ evaluates it.

    `1 - prev - 1e-10` is float minus a double literal: evaluated in double, stored to float.
    """
    r = _F32(np.float64(_F32(1) - prev) - 1e-10)
    if base_rec < r:
        return _F32(prev + base_rec)
    h = base_rec
    while True:
        hh = h
        h = _F32(h * base_rec)
        if not h >= r:
            break
    return _F32(_F32(_F32(prev + hh) + h) - _F32(1))


@lru_cache(maxsize=8)
def _halton_cached(n: int) -> np.ndarray:
    out = np.empty((n, 2), dtype=np.float32)
    inv = (_F32(1.0 / 2), _F32(1.0 / 3))
    prev = [_F32(0), _F32(0)]
    for i in range(n):  # the class is sequential by construction; runs once per bake
        for dim in (0, 1):
            prev[dim] = _halton_step(inv[dim], prev[dim])
        out[i] = prev
    out.setflags(write=False)
    return out


def halton_2d(n: int) -> np.ndarray:
    """The seed Halton class's first n outputs, in order: (n, 2) float32 in [0, 1)."""
    if n < 0:
        raise ValueError("n must be non-negative")
    # Grow through powers of two so adaptive bakes reuse one cached prefix.
    size = 1 << max(int(n - 1).bit_length(), 4)
    return _halton_cached(size)[:n].copy()


def texel_offsets(count: int, seed: int) -> np.ndarray:
    """Per-texel Cranley–Patterson offsets, (count, 2) float64 in [0, 1), from `seed`.

    Texel t (its index in the R×R map, row-major) always gets row t, whatever the batching.
    """
    return np.random.default_rng(seed).random((count, 2))


def texel_offsets_at(texels: np.ndarray, seed: int) -> np.ndarray:
    """Rows `texels` of texel_offsets(count, seed), (k, 2) float64, without the whole table.

    The generator (PCG64) draws one 64-bit number per float64 in row-major order, so row t
    starts at draw 2t: each run of nearby texels advances a fresh generator there and draws
    its span only.  Memory and time follow the texels asked for, not the map.
    """
    texels = np.asarray(texels, dtype=np.int64).reshape(-1)
    out = np.empty((len(texels), 2))
    if not len(texels):
        return out
    order = np.argsort(texels, kind="stable")
    t = texels[order]
    cut = np.flatnonzero(np.diff(t) > _OFFSET_GAP) + 1
    starts, stops = np.r_[0, cut], np.r_[cut, len(t)]
    base = np.random.PCG64(seed)
    for a, b in zip(starts, stops):
        first, last = int(t[a]), int(t[b - 1])
        bits = copy.deepcopy(base) if len(starts) > 1 else base
        bits.advance(2 * first)
        rows = np.random.Generator(bits).random((last - first + 1, 2))
        out[order[a:b]] = rows[t[a:b] - first]
    return out


_OFFSET_GAP = 4096   # texels between two runs that texel_offsets_at draws separately


# --- hemisphere warps ---------------------------------------------------------------------------

def _lift(cos_phi: np.ndarray, sin_phi: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(cos φ · √(1 − z²), sin φ · √(1 − z²), z), (..., 3), in the dtype of z."""
    r = np.sqrt(np.maximum(1 - z * z, 0))
    return np.stack([cos_phi * r, sin_phi * r, z], axis=-1)


def _azimuth(d: np.ndarray) -> np.ndarray:
    """ξ₁ = φ / 2π ∈ [0, 1) of directions (..., 3)."""
    return np.mod(np.arctan2(d[..., 1], d[..., 0]) / (2 * np.pi), 1.0)


def uniform_hemisphere(xi: np.ndarray) -> np.ndarray:
    """Uniform in solid angle over the hemisphere z ≥ 0: z = ξ₂, φ = 2πξ₁; (..., 2) → (..., 3)."""
    xi = np.asarray(xi)
    phi = 2 * np.pi * xi[..., 0]
    return _lift(np.cos(phi), np.sin(phi), xi[..., 1])


def uniform_hemisphere_pdf(d: np.ndarray) -> np.ndarray:
    """Solid-angle pdf of `uniform_hemisphere` at directions (..., 3): 1/2π for z ≥ 0, else 0."""
    return np.where(np.asarray(d)[..., 2] >= 0, 1.0 / (2 * np.pi), 0.0)


def uniform_hemisphere_inverse(d: np.ndarray) -> np.ndarray:
    """ξ (..., 2) with uniform_hemisphere(ξ) = d for unit directions d (..., 3), z ≥ 0."""
    d = np.asarray(d, dtype=np.float64)
    return np.stack([_azimuth(d), d[..., 2]], axis=-1)


def cosine_hemisphere(xi: np.ndarray) -> np.ndarray:
    """Cosine-distributed over the hemisphere z ≥ 0: z = √ξ₂, φ = 2πξ₁; (..., 2) → (..., 3)."""
    xi = np.asarray(xi)
    phi = 2 * np.pi * xi[..., 0]
    return _lift(np.cos(phi), np.sin(phi), np.sqrt(xi[..., 1]))


def cosine_hemisphere_pdf(d: np.ndarray) -> np.ndarray:
    """Solid-angle pdf of `cosine_hemisphere` at unit directions (..., 3): cos θ / π = z/π for
    z ≥ 0, else 0."""
    z = np.asarray(d, dtype=np.float64)[..., 2]
    return np.where(z >= 0, z / np.pi, 0.0)


def cosine_hemisphere_inverse(d: np.ndarray) -> np.ndarray:
    """ξ (..., 2) with cosine_hemisphere(ξ) = d for unit directions d (..., 3), z ≥ 0: ξ₂ = z²."""
    d = np.asarray(d, dtype=np.float64)
    return np.stack([_azimuth(d), d[..., 2] ** 2], axis=-1)


def uniform_cone(xi: np.ndarray, cos_max) -> np.ndarray:
    """Uniform in solid angle over the cone θ ≤ θ_max about +Z: z = 1 − ξ₂(1 − cos θ_max),
    φ = 2πξ₁; (..., 2) → (..., 3).  A light's disc of angular radius θ_max (baker.environments.lights)."""
    xi = np.asarray(xi, dtype=np.float64)
    phi = 2 * np.pi * xi[..., 0]
    return _lift(np.cos(phi), np.sin(phi), 1.0 - xi[..., 1] * (1.0 - np.asarray(cos_max)))


def uniform_cone_pdf(d: np.ndarray, cos_max) -> np.ndarray:
    """Solid-angle pdf of `uniform_cone`: 1 / 2π(1 − cos θ_max) inside the cone, else 0."""
    z = np.asarray(d, dtype=np.float64)[..., 2]
    cos_max = np.asarray(cos_max, dtype=np.float64)
    return np.where(z >= cos_max, 1.0 / (2 * np.pi * (1.0 - cos_max)), 0.0)


def uniform_cone_inverse(d: np.ndarray, cos_max) -> np.ndarray:
    """ξ (..., 2) with uniform_cone(ξ, cos θ_max) = d for unit directions inside the cone."""
    d = np.asarray(d, dtype=np.float64)
    return np.stack([_azimuth(d), (1.0 - d[..., 2]) / (1.0 - np.asarray(cos_max))], axis=-1)


class Warp(NamedTuple):
    """A warp of [0, 1)² onto the hemisphere: sample ξ → ω, its pdf(ω), its inverse ω → ξ."""

    sample: Callable[[np.ndarray], np.ndarray]
    pdf: Callable[[np.ndarray], np.ndarray]
    inverse: Callable[[np.ndarray], np.ndarray]


WARPS = {"uniform": Warp(uniform_hemisphere, uniform_hemisphere_pdf, uniform_hemisphere_inverse),
         "cosine": Warp(cosine_hemisphere, cosine_hemisphere_pdf, cosine_hemisphere_inverse)}


def canonical_directions(points: np.ndarray, offsets: np.ndarray, weighting: str = "uniform") -> np.ndarray:
    """The warp `weighting` of Halton points rotated by per-texel offsets, about +Z.

    points (s, 2) in [0, 1)², offsets (t, 2); returns (t, s, 3) float32 unit vectors with z ≥ 0,
    WARPS[weighting].sample(ξ) for ξ = (h + o) mod 1 to float32 rounding.  cos 2π(h₁ + o₁) is
    expanded by the angle-addition rule (the mod 1 does not change it), so the per-ray work is
    a few multiplies rather than two transcendental calls.
    """
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {WEIGHTINGS}")
    h = np.asarray(points, dtype=np.float64)
    o = np.asarray(offsets, dtype=np.float64)
    ch, sh = np.cos(2 * np.pi * h[:, 0]), np.sin(2 * np.pi * h[:, 0])
    co, so = np.cos(2 * np.pi * o[:, 0]), np.sin(2 * np.pi * o[:, 0])
    cos_phi = (co[:, None] * ch[None, :] - so[:, None] * sh[None, :]).astype(np.float32)
    sin_phi = (so[:, None] * ch[None, :] + co[:, None] * sh[None, :]).astype(np.float32)
    xi2 = h[None, :, 1] + o[:, None, 1]
    xi2 = (xi2 - np.floor(xi2)).astype(np.float32)
    return _lift(cos_phi, sin_phi, np.sqrt(xi2) if weighting == "cosine" else xi2)


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangents (t, b) with t × b = n for unit normals (..., 3).

    Branchless construction of Duff et al., "Building an Orthonormal Basis, Revisited" (2017).
    """
    n = np.asarray(normals, dtype=np.float64)
    sign = np.where(n[..., 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[..., 2])
    b = n[..., 0] * n[..., 1] * a
    t = np.stack([1.0 + sign * n[..., 0] ** 2 * a, sign * b, -sign * n[..., 0]], axis=-1)
    bt = np.stack([b, sign + n[..., 1] ** 2 * a, -n[..., 1]], axis=-1)
    return t, bt


def to_world(local: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Rotate (k, s, 3) canonical directions into the frames about normals (k, 3): (k, s, 3) float32."""
    t, b = tangent_frames(normals)
    t, b, n = (x.astype(np.float32)[:, None, :] for x in (t, b, np.asarray(normals)))
    return local[..., 0:1] * t + local[..., 1:2] * b + local[..., 2:3] * n


def world_directions(points: np.ndarray, offsets: np.ndarray, weighting: str, normals: np.ndarray,
                     geo_normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bake's hot path: `to_world(canonical_directions(...))` fused, in float32.

    points (s, 2), offsets (k, 2), unit normals and geometric normals (k, 3).  Returns world
    directions (k, s, 3) float32 and `above` (k, s) bool: d · N_g > 0.  Equal to the two-step
    form to float32 rounding (tested).

    The texel's offset o₁ turns its tangent frame instead of every ray: with t' = cos 2πo₁ t +
    sin 2πo₁ b and b' = cos 2πo₁ b − sin 2πo₁ t,
        d = √(1 − z²) (cos 2πh₁ t' + sin 2πh₁ b') + z n,
    so per ray there remain z = (h₂ + o₂) mod 1 (√ for cosine), √(1 − z²) and one small
    matrix product with the texel's frame (t', b', n).
    """
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {WEIGHTINGS}")
    h = np.asarray(points, dtype=np.float64)
    o = np.asarray(offsets, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    t, b = tangent_frames(n)
    co, so = np.cos(2 * np.pi * o[:, 0])[:, None], np.sin(2 * np.pi * o[:, 0])[:, None]
    frame = np.stack([co * t + so * b, co * b - so * t, n], axis=1)          # (k, 3, 3) rows t', b', n
    z = h[:, 1].astype(_F32)[None, :] + o[:, 1].astype(_F32)[:, None]
    z -= z >= 1                          # (h₂ + o₂) mod 1: both in [0, 1)
    if weighting == "cosine":
        np.sqrt(z, out=z)
    r = z * z                            # < 1 for z < 1, also in float32: no clamp needed
    np.subtract(_F32(1), r, out=r)
    np.sqrt(r, out=r)
    local = np.empty(z.shape + (3,), dtype=_F32)                             # (r cos, r sin, z)
    np.multiply(r, np.cos(2 * np.pi * h[:, 0]).astype(_F32), out=local[..., 0])
    np.multiply(r, np.sin(2 * np.pi * h[:, 0]).astype(_F32), out=local[..., 1])
    local[..., 2] = z
    world = np.matmul(local, frame.astype(_F32))
    g = np.asarray(geo_normals, dtype=np.float64)
    height = np.matmul(local, (frame @ g[:, :, None]).astype(_F32))[..., 0]   # d · N_g
    return world, height > 0
