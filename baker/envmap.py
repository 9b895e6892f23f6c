"""HDR environments: load equirect maps (and angular probes) as linear float RGB.

DRAFT by the lead; the environment issue's owner extends this module (angular probes,
validation, downsampling). The API below is what the viewer relies on: keep it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bundle import sha256_file
from .errors import UserError
from .images import read_image


@dataclass
class Environment:
    """An equirect environment: radiance (H, W, 3) float32 linear RGB, W = 2H, row 0 at +Y."""

    radiance: np.ndarray
    sha256: str
    path: Path | None = None
    clamped: int = 0  # pixels that were NaN, inf or negative and were clamped


def load_environment(path: str | os.PathLike, mapping: str = "equirect") -> Environment:
    """Read an .hdr/.exr environment as equirect linear RGB; raises UserError on bad input."""
    path = Path(path)
    pixels, _ = read_image(path)
    if pixels.shape[2] < 3:
        pixels = np.repeat(pixels[:, :, :1], 3, axis=2)
    pixels = pixels[:, :, :3]
    h, w = pixels.shape[:2]
    if w != 2 * h:
        raise UserError(f"{path}: {w}×{h} is not a 2:1 equirect map")
    bad = ~np.isfinite(pixels) | (pixels < 0)
    clamped = int(bad.any(axis=2).sum())
    pixels = np.where(bad, 0.0, pixels).astype(np.float32)
    return Environment(radiance=pixels, sha256=sha256_file(path), path=path, clamped=clamped)
