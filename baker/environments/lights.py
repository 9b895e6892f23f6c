"""Compact dominant lights of an HDR environment, split off so that they can cast shadows.

The seed's model (ρ/π)·V·E(B) knows one visible fraction and one direction per texel, so it
cannot know whether the sun's own direction is blocked.  Real-time engines answer this the
same way everywhere: the compact bright part of the sky becomes a few shadowed lights and the
soft rest stays image-based.  `split_environment` finds those lights:

* bright pixels: luminance above `threshold` × the environment's mean luminance (per solid
  angle), grouped into connected regions (8-neighbours, wrapping in u);
* each region's light is what it holds above its surroundings: L_light = max(L − L_ring, 0),
  L_ring the mean radiance of a ring of pixels around the region; the residual keeps the rest,
  so residual + lights = environment, pixel for pixel;
* ranked by power, at most `max_lights`, and only those holding at least `min_fraction` of the
  environment's power: an overcast sky yields none.

A light: direction d (unit, in the frame of the unrotated map: under an environment rotation α
its world direction is R_y(α)·d, as for the environment itself), RGB power
P = ∫ L_light dΩ (its irradiance on a surface facing it), angular radius r (radians: the disc of
the same second moment about d, so a one-pixel light gets the pixel's equal-area disc), and
its fraction of the environment's power (luminance).  Under an unoccluded light a Lambertian
surface of normal n receives P·max(0, n·d).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .defaults import DEFAULT_MAX_LIGHTS


@dataclass(frozen=True)
class Light:
    """One compact light: see the module docstring for the conventions."""

    direction: tuple          # (3,) unit vector, frame of the unrotated map
    power: tuple              # (3,) RGB ∫ L_light dΩ
    angular_radius: float     # radians
    fraction: float           # share of the environment's power (luminance), 0..1
    solid_angle: float = 0.0  # steradians covered by the light's pixels

    def world_direction(self, alpha: float) -> np.ndarray:
        """Direction (3,) float64 of the light under an environment rotated by α radians."""
        from .equirect import rotation_y

        return rotation_y(alpha) @ np.asarray(self.direction, dtype=np.float64)

    def as_dict(self) -> dict:
        return {"direction": [float(v) for v in self.direction],
                "power": [float(v) for v in self.power],
                "angular_radius": float(self.angular_radius),
                "angular_radius_deg": float(np.degrees(self.angular_radius)),
                "fraction": float(self.fraction), "solid_angle": float(self.solid_angle)}

    @classmethod
    def from_dict(cls, data: dict) -> "Light":
        return cls(direction=tuple(float(v) for v in data["direction"]),
                   power=tuple(float(v) for v in data["power"]),
                   angular_radius=float(data["angular_radius"]), fraction=float(data["fraction"]),
                   solid_angle=float(data.get("solid_angle", 0.0)))


DEFAULT_THRESHOLD = 20.0      # × the mean luminance: the sun, lamps and windows, not a bright sky
DEFAULT_MIN_FRACTION = 0.02   # a light holds at least this share of the environment's power
DEFAULT_MAX_RADIUS = np.radians(25.0)   # wider regions are soft light: they stay image-based
RING_PIXELS = 2               # the surroundings whose mean radiance stays in the residual


@dataclass
class Split:
    """An environment split into a residual equirect map and compact lights.

    residual: (H, W, 3) float32; lights: brightest first; total_power: RGB ∫ L dΩ of the whole
    environment (residual + lights), for the report.
    """

    residual: np.ndarray
    lights: list
    total_power: tuple

    def report(self) -> list[str]:
        """One line per light: share of the power, direction, size."""
        lines = []
        for k, light in enumerate(self.lights, 1):
            d = np.asarray(light.direction)
            elevation = np.degrees(np.arcsin(np.clip(d[1], -1.0, 1.0)))
            azimuth = np.degrees(np.arctan2(d[0], -d[2])) % 360.0
            lines.append(f"light {k}: {100 * light.fraction:.1f} % of the power, "
                         f"elevation {elevation:.1f}°, azimuth {azimuth:.1f}°, "
                         f"radius {np.degrees(light.angular_radius):.2f}°")
        return lines or ["no compact light (the environment stays image-based)"]


def _wrap_components(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """Connected regions (8-neighbours) of an equirect mask, joined across the u = 0/1 seam."""
    from scipy import ndimage
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    labels, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return labels, 0
    left, right = labels[:, 0], labels[:, -1]
    pairs = [(left[1:], right[:-1]), (left, right), (left[:-1], right[1:])]
    a = np.concatenate([p[0] for p in pairs])
    b = np.concatenate([p[1] for p in pairs])
    keep = (a > 0) & (b > 0)
    graph = coo_matrix((np.ones(int(keep.sum())), (a[keep] - 1, b[keep] - 1)), shape=(n, n))
    count, merged = connected_components(graph, directed=False)
    out = np.zeros_like(labels)
    out[labels > 0] = merged[labels[labels > 0] - 1] + 1
    return out, int(count)


def _dilate_wrapped(mask: np.ndarray, pixels: int) -> np.ndarray:
    """Binary dilation by `pixels` (8-neighbours), wrapping in u and clamped in v."""
    from scipy import ndimage

    padded = np.concatenate([mask[:, -pixels:], mask, mask[:, :pixels]], axis=1)
    grown = ndimage.binary_dilation(padded, structure=np.ones((3, 3), dtype=bool), iterations=pixels)
    return grown[:, pixels:-pixels]


def split_environment(radiance: np.ndarray, max_lights: int = DEFAULT_MAX_LIGHTS,
                      threshold: float = DEFAULT_THRESHOLD,
                      min_fraction: float = DEFAULT_MIN_FRACTION,
                      max_radius: float = DEFAULT_MAX_RADIUS) -> Split:
    """Split an (H, W, 3) equirect environment into a residual and at most `max_lights` lights.

    residual + lights = environment: each light's pixels hold L_light = max(L − L_ring, 0), the
    residual holds L − L_light there and L elsewhere, so power is conserved exactly (up to float32
    rounding of the residual).  An environment with nothing compact and bright (overcast, a white
    furnace, all black) gives no light and the residual is the environment.
    """
    from . import equirect
    from ..common.display import luminance

    radiance = np.ascontiguousarray(radiance, dtype=np.float32)
    h, w = radiance.shape[:2]
    omega = equirect.exact_pixel_solid_angles(h, w)
    rgb = radiance.astype(np.float64)
    lum = luminance(rgb)
    total_rgb = np.einsum("hwc,hw->c", rgb, omega)
    total = float((lum * omega).sum())
    residual = radiance.copy()
    if max_lights <= 0 or not total > 0:
        return Split(residual, [], tuple(float(v) for v in total_rgb))
    bright = lum > threshold * total / (4.0 * np.pi)
    labels, count = _wrap_components(bright)
    dirs = equirect.pixel_directions(h, w)
    # only the brightest regions can become lights: rank them by raw power first
    raw = np.bincount(labels.ravel(), weights=(lum * omega).ravel(), minlength=count + 1)[1:]
    order = np.argsort(-raw)[: 4 * max_lights]
    candidates = []
    for k in order + 1:
        region = labels == k
        ring = _dilate_wrapped(region, RING_PIXELS) & ~bright
        ring_rgb = (np.einsum("nc,n->c", rgb[ring], omega[ring]) / omega[ring].sum()
                    if ring.any() else np.zeros(3))
        light_rgb = np.maximum(rgb[region] - ring_rgb, 0.0)               # (n, 3)
        weight = luminance(light_rgb) * omega[region]
        if not weight.sum() > 0:
            continue
        centre = (weight[:, None] * dirs[region]).sum(axis=0)
        centre /= np.linalg.norm(centre)
        theta = np.arccos(np.clip(dirs[region] @ centre, -1.0, 1.0))
        # the disc with the region's second moment about its centre; a pixel counts as its own
        # equal-area disc (second moment Ω / 2π)
        moment = (weight * (theta ** 2 + omega[region] / (2.0 * np.pi))).sum() / weight.sum()
        radius = float(np.sqrt(2.0 * moment))
        fraction = float(weight.sum() / total)
        if radius > max_radius or fraction < min_fraction:
            continue
        power = np.einsum("nc,n->c", light_rgb, omega[region])
        candidates.append((fraction, region, light_rgb, Light(
            direction=tuple(float(v) for v in centre), power=tuple(float(v) for v in power),
            angular_radius=radius, fraction=fraction, solid_angle=float(omega[region].sum()))))
    candidates.sort(key=lambda c: -c[0])
    lights = []
    for _, region, light_rgb, light in candidates[:max_lights]:
        residual[region] = (rgb[region] - light_rgb).astype(np.float32)
        lights.append(light)
    return Split(residual, lights, tuple(float(v) for v in total_rgb))


LIGHTS_VERSION = 1


def lights_document(split: Split, environment_sha256: str | None = None, max_lights: int | None = None) -> dict:
    """The JSON document written beside an irradiance map (`vismap filter-env --lights K`)."""
    total = np.asarray(split.total_power)
    held = sum((np.asarray(light.power) for light in split.lights), np.zeros(3))
    return {"version": LIGHTS_VERSION, "kind": "vismap lights",
            "conventions": "direction: unit, in the frame of the map it describes (+Y up, image "
                           "centre +Z; rotation_deg, when present, already applied); "
                           "power: RGB integral of the light's radiance over its solid angle "
                           "(irradiance facing it); angular_radius: radians",
            "environment_sha256": environment_sha256, "max_lights": max_lights,
            "total_power": [float(v) for v in total], "lights_power": [float(v) for v in held],
            "lights": [light.as_dict() for light in split.lights]}


def write_lights(path, document: dict) -> None:
    """Write a lights document atomically."""
    import json

    from ..common.images import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(document, indent=2, allow_nan=False) + "\n")


LIGHTS_FILE_MAX_BYTES = 1 << 20   # 16 lights take ~5 KB


def read_lights(path, environment_sha256: str | None = None) -> list[Light]:
    """The lights of a document written by `write_lights` (the reference reader of the side
    output `filter-env` writes for engines); UserError if it is not one, or, given
    `environment_sha256`, when it describes another environment.  A regular file only, read
    at most LIGHTS_FILE_MAX_BYTES (a named pipe is one line, never a read that blocks)."""
    import json

    from ..common.errors import UserError
    from ..common.safe_files import read_bytes

    raw = read_bytes(path, LIGHTS_FILE_MAX_BYTES, follow=True)
    try:
        data = json.loads(raw.decode("utf-8"))
        if data.get("version") != LIGHTS_VERSION or data.get("kind") != "vismap lights":
            raise ValueError("not a vismap lights file of this version")
        if environment_sha256 is not None and data.get("environment_sha256") != environment_sha256:
            raise UserError(f"{path}: the lights of another environment (its environment_sha256 "
                            f"is {str(data.get('environment_sha256'))[:12]}…, not {environment_sha256[:12]}…)")
        lights = [Light.from_dict(d) for d in data["lights"]]
    except UserError:
        raise
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError) as exc:
        raise UserError(f"{path}: unreadable lights file ({exc})") from None
    for light in lights:
        values = (*light.direction, *light.power, light.angular_radius, light.fraction)
        if not np.all(np.isfinite(values)) or min(light.power) < 0 or not 0 <= light.angular_radius < np.pi:
            raise UserError(f"{path}: a light with invalid values")
    return lights
