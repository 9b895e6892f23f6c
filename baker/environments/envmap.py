"""HDR environments: load equirect maps and angular light probes as linear float RGB.

Every environment in vismap is an equirect map (docs/conventions.md): (H, W, 3) float32
linear RGB, W = 2H, row 0 at +Y, the image centre looking along +Z.  Angular light probes
(Debevec's "angular map", `mapping="angular"`) are converted to that on load.

Angular probe convention (Debevec, "Light probe image gallery"): a square N×N image whose
centre shows the direction (0, 0, −1) and whose rim circle shows (0, 0, +1).  For a unit
direction d,
    r = (1/π) · acos(−d.z) / √(d.x² + d.y²),   (u, v) = (d.x · r, d.y · r) ∈ [−1, 1]²,
with u to the right and v up (pixel row 0 is v = +1).  The inverse: ρ = √(u² + v²) ≤ 1,
d = (u/ρ · sin πρ, v/ρ · sin πρ, −cos πρ).  Pixels outside the unit disc are ignored.

Bad pixels (NaN, ±inf, negative: lossy EXR compression leaves small negatives) are clamped to
zero and counted in `Environment.clamped`; they are not an error, unless every pixel is NaN or
infinite (nothing is left to light with).  Radiance above
`MAX_RADIANCE` is an error: filtered, shaded or exposed, it would overflow float32.

An environment declaring more than MAX_PIXELS (8,192 × 4,096) is refused from its header,
before any pixel is decoded, with the memory it would need (docs/environment-files.md).

An integer image (8- or 16-bit PNG, JPG) is display-referred sRGB: it is decoded to linear,
and a warning on stderr says that it has no dynamic range (the sun clips at 1).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import equirect
from ..common.bilinear import bilinear
from ..common.display import srgb_to_linear
from ..common.folders import sha256_file
from ..common.errors import UserError
from ..common.images import image_size, read_image
from .defaults import MAPPINGS

MAX_RADIANCE = 1e20   # the sun is about 1e9; beyond this E = pi L and exposure overflow float32
MAX_PIXELS = 8192 * 4096   # an environment's declared pixels (an 8K equirect map), read at all
BYTES_PER_PIXEL = 115      # filter-env's peak per pixel, said on refusal (measured: 2048 x 1024
                           # peaks at 564 MB, 4096 x 2048 at 1.28 GB: 113 B a pixel over ~330 MB)
FLOAT_FORMATS = ("half", "float", "double")


@dataclass
class Environment:
    """An equirect environment: radiance (H, W, 3) float32 linear RGB, W = 2H, row 0 at +Y.

    sha256: hex digest of the file's bytes (the key of shaded results); clamped: number of
    pixels that were NaN, inf or negative and were set to zero.
    """

    radiance: np.ndarray
    sha256: str
    path: Path | None = None
    clamped: int = 0  # pixels that were NaN, inf or negative and were clamped
    mapping: str = "equirect"  # the file's mapping before conversion

    @property
    def height(self) -> int:
        return int(self.radiance.shape[0])


def load_environment(path: str | os.PathLike, mapping: str = "equirect") -> Environment:
    """Read an .hdr/.exr environment as equirect linear RGB; raises UserError on bad input.

    mapping "equirect" (2:1 lat-long) or "angular" (square Debevec probe, converted to an
    equirect map whose height is half the probe's side).  Greyscale images are repeated to
    RGB; extra channels (alpha) are dropped.
    """
    if mapping not in MAPPINGS:
        raise UserError(f"unknown environment mapping {mapping!r} (choose {' or '.join(MAPPINGS)})")
    path = Path(path)
    w, h, channels = image_size(path)
    if w * h > MAX_PIXELS:
        raise UserError(f"{path}: {w:,}×{h:,} pixels would need about {_gb(w * h * BYTES_PER_PIXEL)} "
                        f"of memory, more than the bound of {MAX_PIXELS:,} pixels (8,192×4,096) for "
                        "an environment; downsample it (an 8K map lights as well as a 16K one)")
    pixels, attrs = read_image(path, max_values=MAX_PIXELS * max(channels, 1))
    bits = _integer_bits(path)
    if bits:
        print(f"{path}: warning: {bits}-bit image without dynamic range (values 0..1, the sun "
              "clipped); decoded from sRGB to linear; use an HDR or EXR for real lighting",
              file=sys.stderr)
        if "lin" not in str(attrs.get("oiio:ColorSpace", "srgb")).lower():
            pixels = srgb_to_linear(pixels)
    if pixels.ndim != 3 or pixels.shape[0] == 0 or pixels.shape[1] == 0:
        raise UserError(f"{path}: empty image")
    if pixels.shape[2] < 3:
        pixels = np.repeat(pixels[:, :, :1], 3, axis=2)
    pixels = pixels[:, :, :3]
    h, w = pixels.shape[:2]
    if mapping == "equirect" and w != 2 * h:
        hint = " (a square image may be an angular probe: --mapping angular)" if w == h else ""
        raise UserError(f"{path}: {w}×{h} is not a 2:1 equirect map{hint}")
    if mapping == "angular" and w != h:
        raise UserError(f"{path}: {w}×{h} is not a square angular light probe")
    raw = pixels
    pixels, clamped = clamp_bad_pixels(raw)
    if clamped == h * w and not np.isfinite(np.asarray(raw, np.float32)).all(axis=-1).any():
        raise UserError(f"{path}: every pixel is NaN or infinite ({w}×{h}), so there is no "
                        "radiance to light with; export the environment again")
    raw = None
    brightest = float(pixels.max())
    if brightest > MAX_RADIANCE:
        raise UserError(f"{path}: radiance up to {brightest:.3g}, beyond {MAX_RADIANCE:g} where "
                        "filtering and exposure overflow float32; scale the environment down")
    if mapping == "angular":
        pixels = angular_to_equirect(pixels)
    return Environment(radiance=pixels, sha256=sha256_file(path), path=path, clamped=clamped,
                       mapping=mapping)


def _gb(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.0f} MB"


def _integer_bits(path: Path) -> int:
    """Bits per channel of an integer-valued image file (PNG, JPG, TIFF); 0 for float formats."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        return 0
    try:
        fmt = inp.spec().format
    finally:
        inp.close()
    return 0 if str(fmt) in FLOAT_FORMATS else 8 * fmt.size()


def clamp_bad_pixels(pixels: np.ndarray) -> tuple[np.ndarray, int]:
    """(pixels with NaN/inf/negative values set to 0 as float32, number of pixels affected)."""
    pixels = np.asarray(pixels, dtype=np.float32)
    bad = ~np.isfinite(pixels) | (pixels < 0)
    clamped = int(bad.any(axis=-1).sum())
    if clamped:
        pixels = np.where(bad, np.float32(0.0), pixels)
    return np.ascontiguousarray(pixels, dtype=np.float32), clamped


# --- angular light probes -------------------------------------------------------------------

def angular_uv_from_direction(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Debevec probe coordinates (u, v) ∈ [−1, 1]² for directions (..., 3) (need not be unit)."""
    d = np.asarray(d, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    planar = np.hypot(d[..., 0], d[..., 1])
    angle = np.arccos(np.clip(-d[..., 2], -1.0, 1.0)) / np.pi  # = ρ, 0 at the centre
    # r = ρ / planar; at the centre (planar → 0) the limit of d.x·r is 0.
    safe = np.where(planar > 1e-12, planar, 1.0)
    r = np.where(planar > 1e-12, angle / safe, 0.0)
    return d[..., 0] * r, d[..., 1] * r


def angular_direction_from_uv(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unit directions (..., 3) for probe coordinates with u² + v² ≤ 1 (inverse of the above)."""
    u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    rho = np.hypot(u, v)
    s = np.sin(np.pi * np.minimum(rho, 1.0))
    safe = np.where(rho > 1e-12, rho, 1.0)
    return np.stack([np.where(rho > 1e-12, u / safe * s, 0.0),
                     np.where(rho > 1e-12, v / safe * s, 0.0),
                     -np.cos(np.pi * np.minimum(rho, 1.0))], axis=-1)


def angular_to_equirect(probe: np.ndarray, height: int | None = None,
                        supersample: int = 2) -> np.ndarray:
    """Resample a square (N, N, C) angular probe to an (H, 2H, C) equirect map (H = N/2).

    Each equirect pixel averages supersample² bilinear probe lookups (a small box filter that
    avoids aliasing near the probe's rim, where the probe is most compressed).
    """
    n = probe.shape[0]
    height = max(1, n // 2) if height is None else int(height)
    width = 2 * height
    s = max(1, int(supersample))
    offsets = (np.arange(s) + 0.5) / s
    v = (np.arange(height)[:, None] + offsets[None, :]).reshape(-1) / height
    u = (np.arange(width)[:, None] + offsets[None, :]).reshape(-1) / width
    d = equirect.direction_from_uv(u[None, :], v[:, None])  # (H·s, W·s, 3)
    pu, pv = angular_uv_from_direction(d)
    x = (pu + 1.0) * 0.5 * n - 0.5      # texel coordinates (centres at the integers)
    y = (1.0 - pv) * 0.5 * n - 0.5
    samples = bilinear(np.asarray(probe, dtype=np.float64), x, y)
    c = samples.shape[-1]
    out = samples.reshape(height, s, width, s, c).mean(axis=(1, 3))
    return out.astype(np.float32)


def equirect_to_angular(radiance: np.ndarray, size: int) -> np.ndarray:
    """Render an equirect map as a (size, size, C) angular probe (zero outside the disc)."""
    coords = (np.arange(size) + 0.5) / size
    u = 2.0 * coords[None, :] - 1.0
    v = 1.0 - 2.0 * coords[:, None]
    u, v = np.broadcast_arrays(u, v)
    inside = np.hypot(u, v) <= 1.0
    d = angular_direction_from_uv(u, v)
    out = equirect.sample_bilinear(np.asarray(radiance, dtype=np.float64), d)
    out[~inside] = 0.0
    return out.astype(np.float32)
