"""How much of a light's disc a surface point sees: soft shadows by ray tracing (Embree).

vis is the fraction of `rays` directions, uniform over the cone of half-angle r about the
light's direction (baker.rays.sampling.uniform_cone), that escape: the first Halton points with a
per-point Cranley–Patterson offset from a seeded RNG (so a map is reproducible and does not
depend on threads), traced from the offset origin; a direction below the point's horizon (the
geometric surface, as in the bake) counts as occluded.  baker.shading.shade's `vm-lights` model
uses it.

The shadow terminator (`terminator_origins`): on a smooth low-poly mesh the shading normal still
faces a light where the flat triangles already turn away from it, and rays from the flat triangle
hit its neighbours: a stair-stepped shadow edge along the polygons.  Hanika's fix ("Hacking the
Shadow Terminator", Ray Tracing Gems II, 2021; Cycles' shadow terminator offset) starts the
shadow rays from the triangle point p (barycentrics b, corners P_i, unit vertex normals N_i)
moved onto the curved surface the vertex normals describe:

    p' = p − Σ_i b_i · min(0, (p − P_i)·N_i) · N_i

p projected onto each corner's tangent plane where it lies below it, the projections
interpolated.  It is used only on faces whose vertex normals differ from their face normal
(`smooth_faces`; elsewhere the shift is zero, and p is kept bit for bit) and only where p' does
not lie on the inner side, (p' − p)·N_g ≥ 0 (N_g on the vertex normals' side; a corner, where
the shift is zero, is on the curved surface already).  From such a point the horizon is the
shading normal's plane, not the flat triangle's: the smooth surface's own rule.
On a convex body p' lies on or outside the circumscribed smooth shape, so no point whose
shading normal faces the light is shadowed by the body itself.  The viewer's shadow lookup
(shaders/terminator.glsl) moves each fragment the same way.
"""

from __future__ import annotations

import numpy as np

from . import sampling
from .raytrace import Occluder

DEFAULT_LIGHT_RAYS = 64        # per texel and light: a smooth penumbra at 128²–400²
# A face is smooth (its shadow rays start from the curved surface) when a unit vertex normal is
# further than this from its unit face normal: float32 normals of a flat face differ by ~1e-7,
# and a 1e-4 rad bend moves a point by ~1e-5 of the edge, below the origin offset.
SMOOTH_FACE_TOLERANCE = 1e-4


def light_visibility(occluder: Occluder, position: np.ndarray, geometric_normal: np.ndarray,
                     direction: np.ndarray, angular_radius: float, rays: int = DEFAULT_LIGHT_RAYS,
                     seed=0, horizon: np.ndarray | None = None) -> np.ndarray:
    """Visible fraction (m,) float64 of a light's cone from m surface points (m, 3).

    direction: (3,) unit world direction of the light; geometric_normal: (m, 3) unit, along
    which the origins are offset; horizon: (m, 3) unit normals of the planes the directions must
    be above (default the geometric normal; `terminator_origins` says where it is the shading
    normal); seed: an int or a sequence of ints (numpy's SeedSequence entropy).
    """
    m = len(position)
    points = sampling.halton_2d(rays).astype(np.float64)                 # (rays, 2)
    offsets = np.random.default_rng(seed).random((m, 2))
    cos_max = np.cos(max(float(angular_radius), 1e-6))
    local = sampling.uniform_cone(np.mod(points[None, :, :] + offsets[:, None, :], 1.0), cos_max)
    t, b = sampling.tangent_frames(np.asarray(direction, dtype=np.float64)[None, :])
    frame = np.stack([t[0], b[0], np.asarray(direction, dtype=np.float64)])   # rows: t, b, l
    dirs = local @ frame                                                   # (m, rays, 3)
    above = np.einsum("mkd,md->mk", dirs, geometric_normal if horizon is None else horizon) > 0.0
    visible = np.zeros((m, rays), dtype=bool)
    idx = np.flatnonzero(above)
    if len(idx):
        origins = occluder.offset_origins(position, geometric_normal)
        blocked = occluder.occluded(origins[idx // rays], dirs.reshape(-1, 3)[idx])
        visible.reshape(-1)[idx[~blocked]] = True
    return visible.mean(axis=1)


def _unit(v: np.ndarray) -> np.ndarray:
    """Rows (..., 3) made unit; zero rows stay zero."""
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(length, 1e-300)


def outer_face_normals(corners: np.ndarray, corner_normals: np.ndarray) -> np.ndarray:
    """(m, 3) unit face normals of triangles (m, 3, 3), turned to the side of the sum of their
    unit vertex normals (m, 3, 3): the side the shift must go to."""
    g = _unit(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]))
    side = np.einsum("md,md->m", g, _unit(corner_normals).sum(axis=1))
    return np.where(side[:, None] < 0.0, -g, g)


def smooth_faces(corners: np.ndarray, corner_normals: np.ndarray) -> np.ndarray:
    """(m,) bool: triangles (m, 3, 3) one of whose unit vertex normals (m, 3, 3) is more than
    SMOOTH_FACE_TOLERANCE from the face normal (on their side)."""
    g = outer_face_normals(corners, corner_normals)
    gap = np.linalg.norm(_unit(corner_normals) - g[:, None, :], axis=-1).max(axis=1)
    return gap > SMOOTH_FACE_TOLERANCE


def terminator_origins(position: np.ndarray, barycentric: np.ndarray, corners: np.ndarray,
                       corner_normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p', moved): the shadow rays' start points (m, 3) and where they were moved (m,) bool;
    see the module notes.  position (m, 3) on the triangles corners (m, 3, 3) with barycentrics
    (m, 3) and vertex normals corner_normals (m, 3, 3, any length).  Where not moved, p' is p."""
    position = np.asarray(position, dtype=np.float64)
    corners = np.asarray(corners, dtype=np.float64)
    normals = _unit(np.asarray(corner_normals, dtype=np.float64))
    below = np.minimum(np.einsum("mkd,mkd->mk", position[:, None, :] - corners, normals), 0.0)
    moved = position - np.einsum("mk,mkd->md", np.asarray(barycentric, dtype=np.float64) * below,
                                 normals)
    outer = np.einsum("md,md->m", moved - position, outer_face_normals(corners, normals)) >= 0.0
    shift = smooth_faces(corners, normals) & outer
    return np.where(shift[:, None], moved, position), shift
