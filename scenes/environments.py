"""Procedural HDR equirect environments, one for each lighting profile the seed compares.

All follow baker/equirect.py exactly: float32 (H, W, 3), W = 2H, row 0 at +Y, pixel centre
directions from `pixel_directions` (the image centre looks along +Z). Linear radiance.
Small bright features (the sun disc, the interior's lights) are anti-aliased by
supersampling each pixel's coverage, so area-averaged downsampling keeps their power.
Everything is deterministic (no random numbers).

* `overcast`: low frequency, low range. A CIE overcast sky L(θ) ∝ (1 + 2 cos θ)/3 over a
  darker ground, joined smoothly at the horizon. max/min ≈ 7.4 (luminance).
* `clear_sky`: high dynamic range. A blue sky (darker at the zenith, whiter at the horizon),
  a brown ground, and a sun disc of radius SUN_RADIUS_DEG at elevation SUN_ELEVATION_DEG whose
  radiance is SUN_RADIANCE (≈ 1.14·10⁴ × the brightest sky pixel, 1.8·10⁴ × the mean sky);
  the sun carries ≈ 78 % of the map's total power ∫ L dω.
* `interior`: high frequency. A box room seen from inside (floor tiles, walls, ceiling, all
  dim) with several small bright rectangular lights: four ceiling panels, a two-pane window
  and a small wall lamp — seven separate bright components.
* `carport`: one-sided wide, low light. Under a carport roof: a dark roof, walls and floor all
  round, and on one side only an opening CARPORT_WIDTH_DEG wide from CARPORT_LOW_DEG below the
  horizon (sunlit ground outside) to CARPORT_HIGH_DEG above it (a bright hazy sky), with a low
  sun in it.  The opening holds ≈ 70 % of the power and a third of it comes from below the
  horizon; the sun ≈ 15 %, the only compact light (the opening is far wider than a light).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from baker.environments.equirect import direction_from_uv
from baker.common.images import write_exr

SUN_ELEVATION_DEG = 35.0
SUN_AZIMUTH_DEG = 144.0       #: φ of the sun in the equirect convention (180° = +Z)
SUN_RADIUS_DEG = 1.4          #: ≈ 2 pixels at height 256 (a pixel is 180/256 = 0.70°)
SUN_RADIANCE = 10_000.0       #: linear radiance of the disc (sky is ≤ 1)

_SUPERSAMPLE = 8              #: sub-pixel grid per axis for anti-aliased features


def _supersampled_directions(height: int, rows: np.ndarray, cols: np.ndarray, k: int) -> np.ndarray:
    """Directions (len, k*k, 3) of a k×k stratified grid inside each pixel (rows[i], cols[i])."""
    width = 2 * height
    off = (np.arange(k) + 0.5) / k
    ou, ov = np.meshgrid(off, off, indexing="xy")
    u = (cols[:, None] + ou.ravel()[None, :]) / width
    v = (rows[:, None] + ov.ravel()[None, :]) / height
    return direction_from_uv(u, v)


def _all_pixel_indices(height: int) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = np.meshgrid(np.arange(height), np.arange(2 * height), indexing="ij")
    return rows.ravel(), cols.ravel()


def _mix(a, b, t):
    t = np.asarray(t)[..., None]
    return np.asarray(a) * (1.0 - t) + np.asarray(b) * t


def overcast(height: int = 256) -> np.ndarray:
    """Overcast sky: CIE overcast luminance over a darker ground. float32 (H, 2H, 3)."""
    rows, cols = _all_pixel_indices(height)
    d = _supersampled_directions(height, rows, cols, 2)          # mild AA of the horizon
    y = d[..., 1]
    sky = (1.0 + 2.0 * np.clip(y, 0.0, 1.0)) / 3.0                # 1/3 at the horizon, 1 at zenith
    sky_rgb = sky[..., None] * np.array([0.95, 0.97, 1.0])
    ground = 0.16 + 0.04 * np.clip(-y, 0.0, 1.0)                  # darker ground, lighter below
    ground_rgb = ground[..., None] * np.array([0.85, 0.80, 0.72])
    t = np.clip(0.5 + y / 0.06, 0.0, 1.0)                        # smooth horizon over ±1.7°
    t = t * t * (3 - 2 * t)
    rgb = _mix(ground_rgb, sky_rgb, t).mean(axis=1)
    return rgb.reshape(height, 2 * height, 3).astype(np.float32)


def sun_direction() -> np.ndarray:
    """Unit direction towards the clear sky's sun centre (float64, (3,))."""
    theta = np.radians(90.0 - SUN_ELEVATION_DEG)
    phi = np.radians(SUN_AZIMUTH_DEG)
    return direction_from_uv(phi / (2 * np.pi), theta / np.pi)


def _clear_sky_background(d: np.ndarray) -> np.ndarray:
    y = d[..., 1]
    up = np.clip(y, 0.0, 1.0)
    zenith = np.array([0.26, 0.42, 0.85])
    horizon = np.array([0.75, 0.85, 1.0])
    sky = _mix(horizon, zenith, up ** 0.5)
    # brighter towards the sun (a broad, low-contrast glow, ≤ 1.25× the plain sky)
    cos_sun = np.clip(d @ sun_direction(), -1.0, 1.0)
    sky = sky * (1.0 + 0.25 * np.exp((cos_sun - 1.0) / 0.15))[..., None]
    ground = np.array([0.22, 0.18, 0.13]) * 1.2
    t = np.clip(0.5 + y / 0.02, 0.0, 1.0)
    return _mix(ground, sky, t * t * (3 - 2 * t))


def clear_sky(height: int = 256) -> np.ndarray:
    """Clear sky with a small, very bright sun disc (anti-aliased). float32 (H, 2H, 3)."""
    rows, cols = _all_pixel_indices(height)
    d = _supersampled_directions(height, rows, cols, 2)
    img = _clear_sky_background(d).mean(axis=1).reshape(height, 2 * height, 3)
    # sun disc: supersample the pixels whose centre lies within radius + 2 pixels of the sun
    s = sun_direction()
    cos_r = np.cos(np.radians(SUN_RADIUS_DEG))
    from baker.environments.equirect import pixel_directions
    centres = pixel_directions(height)
    margin = np.radians(SUN_RADIUS_DEG) + 3.0 * np.pi / height
    near = np.argwhere(centres @ s > np.cos(margin))
    if len(near):
        sub = _supersampled_directions(height, near[:, 0], near[:, 1], _SUPERSAMPLE * 2)
        inside = (sub @ s) >= cos_r
        cover = inside.mean(axis=1)
        sun_rgb = SUN_RADIANCE * np.array([1.0, 0.96, 0.90])
        bg = img[near[:, 0], near[:, 1]]
        img[near[:, 0], near[:, 1]] = bg * (1 - cover[:, None]) + sun_rgb * cover[:, None]
    return img.astype(np.float32)


# ----------------------------------------------------------------------------- interior
# A box room, the camera at the origin. x ∈ [−3, 3], y ∈ [−1.2, 1.8], z ∈ [−4, 4].
_ROOM_MIN = np.array([-3.0, -1.2, -4.0])
_ROOM_MAX = np.array([3.0, 1.8, 4.0])

# Lights: (axis of the face, side 0=min/1=max, (a0, a1), (b0, b1) extents in the two other
# axes in increasing axis order, radiance RGB).
_LIGHTS = (
    # four ceiling panels (y = max), extents in (x, z)
    (1, 1, (-1.9, -1.1), (-2.4, -1.6), (40.0, 38.0, 34.0)),
    (1, 1, (1.1, 1.9), (-2.4, -1.6), (40.0, 38.0, 34.0)),
    (1, 1, (-1.9, -1.1), (1.6, 2.4), (40.0, 38.0, 34.0)),
    (1, 1, (1.1, 1.9), (1.6, 2.4), (40.0, 38.0, 34.0)),
    # a two-pane window on the +X wall, extents in (y, z) (a mullion between the panes)
    (0, 1, (0.0, 1.3), (-1.2, -0.08), (30.0, 36.0, 48.0)),
    (0, 1, (0.0, 1.3), (0.08, 1.2), (30.0, 36.0, 48.0)),
    # a small warm lamp on the −Z wall, extents in (x, y)
    (2, 0, (-2.0, -1.6), (0.3, 0.7), (60.0, 42.0, 20.0)),
)


def _room_radiance(d: np.ndarray) -> np.ndarray:
    """Radiance (..., 3) seen from the origin along directions d (..., 3) inside the box room."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_max = np.where(d > 0, _ROOM_MAX / d, np.where(d < 0, _ROOM_MIN / d, np.inf))
    axis = np.argmin(t_max, axis=-1)
    t = np.take_along_axis(t_max, axis[..., None], axis=-1)[..., 0]
    p = d * t[..., None]
    side = (np.take_along_axis(d, axis[..., None], axis=-1)[..., 0] > 0).astype(int)
    out = np.empty(d.shape[:-1] + (3,))
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    # walls: warm grey, a little brighter towards the ceiling, with a dark skirting board
    wall = (0.10 + 0.05 * (y - _ROOM_MIN[1]) / 3.0)[..., None] * np.array([1.0, 0.92, 0.80])
    wall = np.where((y < -1.05)[..., None], np.array([0.03, 0.025, 0.02]), wall)
    out[:] = wall
    # floor: checker tiles (0.5 m), two dim tones
    floor = (axis == 1) & (side == 0)
    checker = (np.floor(x / 0.5) + np.floor(z / 0.5)) % 2
    tile = np.where(checker[..., None] > 0, np.array([0.06, 0.045, 0.03]), np.array([0.03, 0.022, 0.015]))
    out[floor] = tile[floor]
    ceiling = (axis == 1) & (side == 1)
    out[ceiling] = np.array([0.12, 0.12, 0.12])
    for ax, sd, (a0, a1), (b0, b1), rgb in _LIGHTS:
        others = [k for k in range(3) if k != ax]
        pa, pb = p[..., others[0]], p[..., others[1]]
        hit = (axis == ax) & (side == sd) & (pa >= a0) & (pa <= a1) & (pb >= b0) & (pb <= b1)
        out[hit] = np.array(rgb)
    return out


def interior(height: int = 256) -> np.ndarray:
    """Interior: a dim room with seven small bright rectangular lights. float32 (H, 2H, 3)."""
    width = 2 * height
    img = np.empty((height, width, 3))
    k = 4
    for r0 in range(0, height, 32):                    # in bands to bound memory
        rows, cols = np.meshgrid(np.arange(r0, min(r0 + 32, height)), np.arange(width), indexing="ij")
        d = _supersampled_directions(height, rows.ravel(), cols.ravel(), k)
        img[r0:r0 + rows.shape[0]] = _room_radiance(d).mean(axis=1).reshape(rows.shape + (3,))
    return img.astype(np.float32)


# ----------------------------------------------------------------------------- carport
CARPORT_AZIMUTH_DEG = 200.0   #: φ of the opening's centre (180° = +Z)
CARPORT_WIDTH_DEG = 110.0     #: the opening's width in azimuth
CARPORT_LOW_DEG = -12.0       #: its lower edge: sunlit ground seen below the horizon
CARPORT_HIGH_DEG = 18.0       #: its upper edge: the roof's eave
CARPORT_SUN = (10.0, 230.0, 1.4, 400.0)   #: sun elevation, azimuth, radius (degrees), radiance


def _carport_radiance(d: np.ndarray) -> np.ndarray:
    """Radiance (..., 3) under the carport along unit directions d (..., 3)."""
    y = d[..., 1]
    elevation = np.degrees(np.arcsin(np.clip(y, -1.0, 1.0)))
    azimuth = np.degrees(np.arctan2(d[..., 0], -d[..., 2])) % 360.0
    off = np.abs((azimuth - CARPORT_AZIMUTH_DEG + 180.0) % 360.0 - 180.0)

    def edge(x, width=2.0):          # smooth 0 → 1 across x = 0 over ±width degrees
        t = np.clip(0.5 + x / (2 * width), 0.0, 1.0)
        return t * t * (3 - 2 * t)

    inside = (edge(CARPORT_WIDTH_DEG / 2 - off) * edge(elevation - CARPORT_LOW_DEG)
              * edge(CARPORT_HIGH_DEG - elevation))
    sky = (4.0 - 1.5 * np.clip(elevation, 0, None) / CARPORT_HIGH_DEG)[..., None] * np.array([0.9, 0.95, 1.0])
    ground = np.full(y.shape, 2.4)[..., None] * np.array([1.0, 0.9, 0.75])
    outside = _mix(ground, sky, edge(elevation, 1.0))
    dark = np.where((y > 0.3)[..., None], np.array([0.05, 0.05, 0.05]),       # the roof
                    np.where((y < -0.2)[..., None], np.array([0.06, 0.055, 0.05]),   # the floor
                             np.array([0.035, 0.032, 0.03])))                  # the walls
    return _mix(dark, outside, inside)


def carport(height: int = 256) -> np.ndarray:
    """Carport: a wide, low, one-sided opening under a dark roof, a low sun in it. float32 (H, 2H, 3)."""
    rows, cols = _all_pixel_indices(height)
    d = _supersampled_directions(height, rows, cols, 2)
    img = _carport_radiance(d).mean(axis=1).reshape(height, 2 * height, 3)
    elevation, azimuth, radius, radiance = CARPORT_SUN
    s = direction_from_uv(np.radians(azimuth) / (2 * np.pi), np.radians(90.0 - elevation) / np.pi)
    from baker.environments.equirect import pixel_directions
    near = np.argwhere(pixel_directions(height) @ s > np.cos(np.radians(radius) + 3.0 * np.pi / height))
    sub = _supersampled_directions(height, near[:, 0], near[:, 1], _SUPERSAMPLE * 2)
    cover = ((sub @ s) >= np.cos(np.radians(radius))).mean(axis=1)
    bg = img[near[:, 0], near[:, 1]]
    img[near[:, 0], near[:, 1]] = bg * (1 - cover[:, None]) + radiance * np.array([1.0, 0.93, 0.82]) * cover[:, None]
    return img.astype(np.float32)


PROFILES = {"overcast": overcast, "clear-sky": clear_sky, "interior": interior, "carport": carport}


def write_environment(name: str, path: str | os.PathLike, height: int = 256) -> Path:
    """Write the named profile as a linear float EXR (channels R, G, B), atomically."""
    if name not in PROFILES:
        raise KeyError(f"unknown environment {name!r}; known: {', '.join(PROFILES)}")
    img = PROFILES[name](height)
    attrs = {"vismap:generator": f"scenes.environments.{PROFILES[name].__name__}",
             "vismap:mapping": "equirect"}
    write_exr(path, img, channels=("R", "G", "B"), attributes=attrs)
    return Path(path)
