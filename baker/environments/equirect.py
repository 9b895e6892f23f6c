"""Equirect (lat-long) conventions shared by baker, viewer and tests (docs/conventions.md, "Equirect maps").

H×W maps with W = 2H, row 0 at the top (+Y). For row j, column i:
    θ = π (j + ½) / H  (polar angle from +Y),   φ = 2π (i + ½) / W,
    d(θ, φ) = (sin θ sin φ, cos θ, −sin θ cos φ)
so the image centre (φ = π) looks along +Z.  Inverse: u = atan2(d.x, −d.z) / 2π mod 1,
v = acos(d.y) / π.  Pixel solid angle: DESIGN's midpoint weight is (2π/W)(π/H) sin θ;
we use the exact band area (2π/W)(cos θ_top − cos θ_bottom), which sums to 4π exactly and
makes a constant environment give E = π to rounding at any resolution.

Environment rotation by α about +Y: radiance arriving from world direction d is
L_env(R_y(−α) d), with R_y(α) = [[cos α, 0, sin α], [0, 1, 0], [−sin α, 0, cos α]].

Rows: `row_angles` (θ of the centres), `row_edges` and `row_edge_cosines` (θ and cos θ of the
H + 1 edges), `row_solid_angles` (Ω_j); `dot_terms` and `azimuth_cosines` are n·ω between
pixel centres by rows and column offsets, what the FFT convolutions (baker.environments.irradiance,
cone_irradiance) are built on.

Resampling of whole maps lives here too: `area_downsample` (solid-angle-exact box filter to a
smaller map, its columns by `column_weights`) and `rotate_environment` (rotation about +Y as a
column shift); single lookups go through `sample_bilinear` (baker.common.bilinear, REPEAT in
u, CLAMP in v).
"""

from __future__ import annotations

import numpy as np

from ..common.bilinear import bilinear


def direction_from_uv(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unit directions (..., 3) float64 for equirect coordinates u, v in [0, 1] (v = 0 at +Y)."""
    u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    theta, phi = np.pi * v, 2.0 * np.pi * u
    return direction_from_angles(np.cos(theta), np.sin(theta), phi)


def direction_from_angles(cos_theta: np.ndarray, sin_theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """d(θ, φ) = (sin θ sin φ, cos θ, −sin θ cos φ), (..., 3), from cos θ, sin θ and φ.

    The one place the convention's formula is written; callers that know cos θ directly
    (uniform-in-solid-angle sampling) pass it rather than θ.
    """
    return np.stack([sin_theta * np.sin(phi), cos_theta, -sin_theta * np.cos(phi)], axis=-1)


def uv_from_direction(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Equirect (u, v) in [0, 1) × [0, 1] for directions (..., 3); need not be normalised."""
    d = np.asarray(d, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    u = np.mod(np.arctan2(d[..., 0], -d[..., 2]) / (2.0 * np.pi), 1.0)
    v = np.arccos(np.clip(d[..., 1], -1.0, 1.0)) / np.pi
    return u, v


def pixel_directions(height: int, width: int | None = None) -> np.ndarray:
    """Directions of the pixel centres of an H×W equirect map, (H, W, 3) float64."""
    width = 2 * height if width is None else width
    v = (np.arange(height) + 0.5) / height
    u = (np.arange(width) + 0.5) / width
    return direction_from_uv(u[None, :], v[:, None])


# --- rows: their angles, edges and solid angles, and n·ω by rows ------------------------------

def row_angles(height: int) -> np.ndarray:
    """θ_j = π (j + ½) / H of the pixel-centre rows, (H,) float64 (the FFT paths' row angles).

    `pixel_directions` reaches θ through v = (j + ½) / H, θ = π·v instead: the same angle with
    another rounding in about a third of the rows.  Each keeps its own, for the same bits.
    """
    return np.pi * (np.arange(height) + 0.5) / height


def row_edges(height: int) -> np.ndarray:
    """θ = π j / H at the H + 1 row edges, (H + 1,) float64: 0 (+Y) first, π last."""
    return np.pi * np.arange(height + 1) / height


def row_edge_cosines(height: int) -> np.ndarray:
    """cos θ at the H + 1 row edges, (H + 1,) float64: the rows run down in cos θ, 1 to −1."""
    return np.cos(row_edges(height))


def row_solid_angles(height: int, width: int | None = None) -> np.ndarray:
    """Ω_j = (2π/W)(cos θ_top − cos θ_bottom), each row's exact pixel solid angle, (H,) float64."""
    width = 2 * height if width is None else width
    cos_edges = row_edge_cosines(height)
    return (2.0 * np.pi / width) * (cos_edges[:-1] - cos_edges[1:])


def exact_pixel_solid_angles(height: int, width: int | None = None) -> np.ndarray:
    """Exact solid angle of each equirect pixel, (H, W) float64; sums to 4π to rounding."""
    width = 2 * height if width is None else width
    return np.repeat(row_solid_angles(height, width)[:, None], width, axis=1)


def dot_terms(theta_n: np.ndarray, theta_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a, b), each (len θ_n, len θ_w), with n·ω = a + b cos(φ_n − φ_ω) for directions at polar
    angles θ_n and θ_ω: a = cos θ_n cos θ_ω, b = sin θ_n sin θ_ω (from d(θ, φ))."""
    a = np.cos(theta_n)[:, None] * np.cos(theta_w)[None, :]
    b = np.sin(theta_n)[:, None] * np.sin(theta_w)[None, :]
    return a, b


def azimuth_cosines(grid: int, p: int, q: int, rotation: float = 0.0) -> np.ndarray:
    """cos(φ_i + α − φ_I) at t = p·i − q·I = 0 … grid − 1, (grid,) float64.

    On a common grid of `grid` azimuths where output column i is sample p·i and source column I
    sample q·I (grid = p·W_out = q·W_src), the pixel centres differ by φ_i − φ_I =
    2π (t + (p − q)/2) / grid; α rotates the lookup.
    """
    t = np.arange(grid)
    return np.cos(2.0 * np.pi * (t + 0.5 * (p - q)) / grid + rotation)


def rotation_y(alpha: float) -> np.ndarray:
    """R_y(α) (3, 3) float64, α in radians: [[cos, 0, sin], [0, 1, 0], [−sin, 0, cos]]."""
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def environment_lookup_direction(world_dir: np.ndarray, alpha: float) -> np.ndarray:
    """Direction to look up in the unrotated map for world direction d: R_y(−α) d, (..., 3)."""
    return np.asarray(world_dir, dtype=np.float64) @ rotation_y(-alpha).T


def sample_bilinear(image: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Bilinear lookup of an (H, W, C) equirect map at directions (..., 3), wrapping in u.

    Matches GL_LINEAR with REPEAT in u and CLAMP_TO_EDGE in v on texel centres.
    """
    h, w = image.shape[:2]
    u, v = uv_from_direction(d)
    return bilinear(image, u * w - 0.5, v * h - 0.5, wrap_x=True)


# --- resampling whole maps ----------------------------------------------------------------------

def _overlap(edges_out: np.ndarray, edges_in: np.ndarray, antiderivative) -> np.ndarray:
    """Matrix (n_out, n_in) of ∫ over the intersection of the intervals, by the antiderivative."""
    lo = np.maximum(edges_out[:-1, None], edges_in[None, :-1])
    hi = np.minimum(edges_out[1:, None], edges_in[None, 1:])
    hi = np.maximum(hi, lo)
    return antiderivative(hi) - antiderivative(lo)


def column_weights(width: int, source_width: int) -> np.ndarray:
    """(width, source_width) weights of the exact overlaps in u, each row summing to 1: the area
    average of a map's columns to `width` (a whole-multiple upsampling replicates pixels)."""
    cols = _overlap(np.arange(width + 1) / width, np.arange(source_width + 1) / source_width,
                    lambda t: t)
    return cols / cols.sum(axis=1, keepdims=True)


def area_downsample(radiance: np.ndarray, height: int, chunk_rows: int = 256) -> np.ndarray:
    """Solid-angle-weighted area average of an (H, W, C) equirect map to (height, 2·height, C).

    Each output pixel is the mean of L over its exact footprint on the sphere (source pixels
    cut where the grids do not align), so ∫ L dω is preserved exactly.  Any sizes; a source no
    taller than `height` is returned unchanged (as float64).  Works through the source in
    bands of `chunk_rows` rows, so a large float32 map is never copied whole to float64.
    """
    if radiance.shape[0] <= height:
        return np.asarray(radiance, dtype=np.float64)
    return area_resample(radiance, height, chunk_rows)


def area_resample(radiance: np.ndarray, height: int, chunk_rows: int = 256) -> np.ndarray:
    """area_downsample to (height, 2·height, C) from any size, finer or coarser: each output
    pixel is the mean of the piecewise-constant source over its footprint, so ∫ L dω is kept
    (a whole-multiple refinement replicates pixels, exactly)."""
    h, w = radiance.shape[:2]
    width = 2 * height
    # Rows: measure sin θ dθ (antiderivative −cos θ); columns: measure dφ.
    rows = _overlap(row_edges(height), row_edges(h), lambda t: -np.cos(t))
    rows /= rows.sum(axis=1, keepdims=True)
    cols = column_weights(width, w)
    out = np.zeros((height, width, radiance.shape[2]))
    for i0 in range(0, h, chunk_rows):
        band = np.asarray(radiance[i0:i0 + chunk_rows], dtype=np.float64)
        band = np.einsum("bj,ijc->ibc", cols, band, optimize=True)     # columns first
        out += np.einsum("ai,ibc->abc", rows[:, i0:i0 + chunk_rows], band, optimize=True)
    return out


def rotate_environment(radiance: np.ndarray, alpha: float) -> np.ndarray:
    """The environment rotated by α radians about +Y, resampled on the same grid.

    rotated(d) = L(R_y(−α) d).  Since R_y(−α) d(θ, φ) = d(θ, φ + α), this is a shift of
    α·W/2π columns: exact for whole-pixel shifts, linear interpolation in u otherwise (which
    blurs by up to half a pixel; consumers that can should rotate their lookup instead).
    """
    radiance = np.asarray(radiance)
    w = radiance.shape[1]
    shift = (alpha / (2.0 * np.pi)) * w
    k = int(np.floor(shift))
    frac = shift - k
    base = np.roll(radiance, -k, axis=1)
    if abs(frac) < 1e-9:
        return base.copy()
    if abs(frac - 1.0) < 1e-9:
        return np.roll(base, -1, axis=1)
    nxt = np.roll(base, -1, axis=1)
    return ((1.0 - frac) * base + frac * nxt).astype(radiance.dtype)
