"""How much of a light's disc a surface point sees: soft shadows by ray tracing (Embree).

vis is the fraction of `rays` directions, uniform over the cone of half-angle r about the
light's direction (baker.rays.sampling.uniform_cone), that escape: the first Halton points with a
per-point Cranley–Patterson offset from a seeded RNG (so a map is reproducible and does not
depend on threads), traced from the offset origin; a direction below the geometric surface
counts as occluded, as in the bake.  baker.shading.shade's `vm-lights` model uses it.
"""

from __future__ import annotations

import numpy as np

from . import sampling
from .raytrace import Occluder

DEFAULT_LIGHT_RAYS = 64        # per texel and light: a smooth penumbra at 128²–400²


def light_visibility(occluder: Occluder, position: np.ndarray, geometric_normal: np.ndarray,
                     direction: np.ndarray, angular_radius: float, rays: int = DEFAULT_LIGHT_RAYS,
                     seed=0) -> np.ndarray:
    """Visible fraction (m,) float64 of a light's cone from m surface points (m, 3).

    direction: (3,) unit world direction of the light; geometric_normal: (m, 3) unit;
    seed: an int or a sequence of ints (numpy's SeedSequence entropy).
    """
    m = len(position)
    points = sampling.halton_2d(rays).astype(np.float64)                 # (rays, 2)
    offsets = np.random.default_rng(seed).random((m, 2))
    cos_max = np.cos(max(float(angular_radius), 1e-6))
    local = sampling.uniform_cone(np.mod(points[None, :, :] + offsets[:, None, :], 1.0), cos_max)
    t, b = sampling.tangent_frames(np.asarray(direction, dtype=np.float64)[None, :])
    frame = np.stack([t[0], b[0], np.asarray(direction, dtype=np.float64)])   # rows: t, b, l
    dirs = local @ frame                                                   # (m, rays, 3)
    above = np.einsum("mkd,md->mk", dirs, geometric_normal) > 0.0
    visible = np.zeros((m, rays), dtype=bool)
    idx = np.flatnonzero(above)
    if len(idx):
        origins = occluder.offset_origins(position, geometric_normal)
        blocked = occluder.occluded(origins[idx // rays], dirs.reshape(-1, 3)[idx])
        visible.reshape(-1)[idx[~blocked]] = True
    return visible.mean(axis=1)
