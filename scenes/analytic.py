"""Meshes with exact answers, for the baker's analytic tests (docs/testing.md, "How we know it works").

Every mesh is a single `trimesh.Trimesh` (built with process=False, so nothing is merged or
reordered) carrying UVs in [0, 1]² as `TextureVisuals(uv=...)` (OpenGL convention, v up), with
non-overlapping, non-flipped UV triangles (the UV winding agrees with the 3-D winding seen from
the front), and smooth vertex normals. Each mesh's `metadata["uv_regions"]` names the UV
rectangles (u0, v0, u1, v1) of its parts, so tests can pick the texels they check.

Notation: V is the visible fraction of the hemisphere about N, under uniform or cosine weighting
of directions; B is the normalised mean unoccluded direction (docs/conventions.md, "VM texel").

* `open_plane`: V = 1 and B = N = +Y everywhere, for both weightings.
* `floor_and_wall`: at the foot of an infinitely large wall, uniform V = ½ and B at 45° between
  +Y and +X; cosine V = ½ and B at atan(2/π) = 32.48° from +Y towards +X. For the finite wall
  here, `floor_and_wall_expected` gives the exact values at any floor point (the solid angle and
  the vector integral of the wall rectangle), so no "large enough" approximation is needed.
* `sphere_over_plane`: at a plane point p that sees the sphere (centre c, radius r) at angular
  radius α (sin α = r/|c − p|) and with its centre at angle β from +Y: uniform V = cos α, cosine
  V = 1 − sin²α cos β (cos²α directly below the centre), valid while the whole cap is above the
  horizon (α + β ≤ 90°: everywhere on the plane when the sphere does not dip below it). B = N
  only directly below the centre; elsewhere B tilts away from the sphere (given exactly). `sphere_over_plane_expected` gives V and B exactly.
"""

from __future__ import annotations

import numpy as np
import trimesh

UP = np.array([0.0, 1.0, 0.0])


# ----------------------------------------------------------------------------- building blocks
def _patch(origin, e_u, e_v, n_u, n_v, rect):
    """A planar grid patch: origin + s·e_u + t·e_v, UVs mapped onto rect = (u0, v0, u1, v1).

    Faces are CCW in UV and their 3-D normal is along e_u × e_v.
    """
    origin, e_u, e_v = (np.asarray(a, dtype=np.float64) for a in (origin, e_u, e_v))
    s = np.linspace(0.0, 1.0, n_u + 1)
    t = np.linspace(0.0, 1.0, n_v + 1)
    S, T = np.meshgrid(s, t, indexing="xy")                    # [row j (t), col i (s)]
    verts = origin + S[..., None] * e_u + T[..., None] * e_v
    u0, v0, u1, v1 = rect
    uv = np.stack([u0 + S * (u1 - u0), v0 + T * (v1 - v0)], axis=-1)
    idx = np.arange((n_u + 1) * (n_v + 1)).reshape(n_v + 1, n_u + 1)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    normal = np.cross(e_u, e_v)
    normals = np.repeat((normal / np.linalg.norm(normal))[None], len(verts.reshape(-1, 3)), axis=0)
    return verts.reshape(-1, 3), faces, uv.reshape(-1, 2), normals


def _assemble(parts, regions) -> trimesh.Trimesh:
    verts, faces, uvs, normals, offset = [], [], [], [], 0
    for v, f, uv, n in parts:
        verts.append(v)
        faces.append(f + offset)
        uvs.append(uv)
        normals.append(n)
        offset += len(v)
    mesh = trimesh.Trimesh(vertices=np.concatenate(verts), faces=np.concatenate(faces),
                           vertex_normals=np.concatenate(normals), process=False)
    mesh.visual = trimesh.visual.TextureVisuals(uv=np.concatenate(uvs))
    mesh.metadata["uv_regions"] = dict(regions)
    return mesh


# ----------------------------------------------------------------------------- open plane
OPEN_PLANE_UV = (0.0, 0.0, 1.0, 1.0)


def open_plane(size: float = 2.0, n: int = 8) -> trimesh.Trimesh:
    """A square of side `size` in y = 0, centred on the origin, facing +Y; n×n quads.

    Exact answer: V = 1, B = N = +Y at every texel, for both weightings (nothing occludes).
    UVs: the whole square [0, 1]², u along +X, v along −Z.
    """
    h = size / 2.0
    part = _patch((-h, 0.0, h), (size, 0, 0), (0, 0, -size), n, n, OPEN_PLANE_UV)
    return _assemble([part], {"plane": OPEN_PLANE_UV})


# ----------------------------------------------------------------------------- floor and wall
FLOOR_UV = (0.02, 0.27, 0.48, 0.73)      #: the floor's UV rectangle (left half)
WALL_UV = (0.52, 0.385, 0.98, 0.615)     #: the wall's UV rectangle (right half)


def floor_and_wall(floor: float = 1.0, wall_height: float = 10.0, wall_width: float = 20.0,
                   n_floor: int = 8, n_wall: int = 8) -> trimesh.Trimesh:
    """A floor y = 0 (x ∈ [0, floor], z ∈ [−floor/2, floor/2], facing +Y) meeting a wall x = 0
    (y ∈ [0, wall_height], z ∈ [−wall_width/2, wall_width/2], facing +X).

    Exact answer at the foot of the wall (floor points with x → 0, z ≈ 0), in the limit of an
    infinite wall: uniform V = ½, B = (1, 1, 0)/√2 (45° between +Y and +X); cosine V = ½,
    B at atan(2/π) ≈ 32.48° from +Y towards +X. With the default wall (10 × 20 against a 1 × 1
    floor) a floor point at distance x from the wall loses about x/(π·wall_height) of the
    blocked fraction (uniform V = ½ + 0.0032 at x = 0.1). `floor_and_wall_expected` is exact for
    the finite wall at every floor point. Floor UVs: `FLOOR_UV` (u along +X, v along −Z);
    wall UVs: `WALL_UV` (u along −Z, v along +Y); listed in `mesh.metadata["uv_regions"]`.
    """
    f, hw = floor, wall_width / 2.0
    floor_part = _patch((0.0, 0.0, f / 2), (f, 0, 0), (0, 0, -f), n_floor, n_floor, FLOOR_UV)
    wall_part = _patch((0.0, 0.0, hw), (0, 0, -wall_width), (0, wall_height, 0),
                       2 * n_wall, n_wall, WALL_UV)
    mesh = _assemble([floor_part, wall_part], {"floor": FLOOR_UV, "wall": WALL_UV})
    mesh.metadata.update(floor=f, wall_height=wall_height, wall_width=wall_width)
    return mesh


def _polygon_integrals(p: np.ndarray, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For points p (n, 3) and a planar convex polygon (k, 3), or one per point (n, k, 3): its
    solid angle (n,) and the vector integral ∫ ω dω over it (n, 3) (Lambert: ½ Σ Θ_i n̂_i),
    oriented towards the polygon."""
    corners = np.broadcast_to(corners, (len(p),) + corners.shape[-2:])
    r = corners - p[:, None, :]
    r = r / np.linalg.norm(r, axis=-1, keepdims=True)
    r_next = np.roll(r, -1, axis=1)
    cross = np.cross(r, r_next)
    theta = np.arctan2(np.linalg.norm(cross, axis=-1), np.einsum("nki,nki->nk", r, r_next))
    nhat = cross / np.linalg.norm(cross, axis=-1, keepdims=True)
    vec = 0.5 * np.einsum("nk,nki->ni", theta, nhat)
    centre = corners.mean(axis=1) - p
    sign = np.sign(np.einsum("ni,ni->n", vec, centre))[:, None]
    vec = vec * sign
    # solid angle: fan of triangles, Van Oosterom–Strackee
    omega = np.zeros(len(p))
    for k in range(1, corners.shape[1] - 1):
        a, b, c = r[:, 0], r[:, k], r[:, k + 1]
        num = np.einsum("ni,ni->n", a, np.cross(b, c))
        den = 1 + np.einsum("ni,ni->n", a, b) + np.einsum("ni,ni->n", b, c) + np.einsum("ni,ni->n", c, a)
        omega += 2 * np.arctan2(np.abs(num), den)
    return omega, vec


def floor_and_wall_expected(points, wall_height: float = 10.0, wall_width: float = 20.0,
                            weighting: str = "uniform") -> tuple[np.ndarray, np.ndarray | None]:
    """Exact (V, B) at points (n, 3) on or just above the floor (x > 0, 0 ≤ y < wall_height) of
    `floor_and_wall`, over each point's upper hemisphere (about +Y).

    uniform: V = 1 − Ω/2π, B ∝ π·Y − ∫_wall ω dω.  cosine: V = 1 − (Y·∫_wall ω dω)/π, and B is
    returned as None (it needs the wall's second moment; at the foot of an infinite wall it is
    atan(2/π) from +Y towards +X).  The wall counts from the point's height up (the part below is
    under its horizon), so ray origins raised by an offset, even right at the crease, are exact
    too; nothing else occludes.
    """
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    hw = wall_width / 2.0
    y0 = np.clip(p[:, 1], 0.0, wall_height)
    corners = np.zeros((len(p), 4, 3))
    corners[:, :, 2] = [hw, -hw, -hw, hw]
    corners[:, :2, 1] = y0[:, None]
    corners[:, 2:, 1] = wall_height
    omega, vec = _polygon_integrals(p, corners)
    if weighting == "uniform":
        v = 1.0 - omega / (2 * np.pi)
        b = np.pi * UP[None] - vec
        return v, b / np.linalg.norm(b, axis=1, keepdims=True)
    if weighting == "cosine":
        return 1.0 - vec[:, 1] / np.pi, None
    raise ValueError(f"weighting must be 'uniform' or 'cosine', not {weighting!r}")


# ----------------------------------------------------------------------------- sphere over plane
PLANE_UV = (0.0, 0.0, 0.74, 1.0)         #: the plane's UV rectangle (left ~3/4)
SPHERE_UV = (0.76, 0.0, 1.0, 1.0)        #: the sphere's per-triangle charts (right ~1/4)


def sphere_over_plane(radius: float = 0.5, height: float = 1.0, plane_size: float = 6.0,
                      subdivisions: int = 4, n_plane: int = 16) -> trimesh.Trimesh:
    """A square plane y = 0 (side plane_size, centred, facing +Y) and an icosphere of `radius`
    centred at (0, height, 0) (sin α = r/h directly below; default α = 30°).

    Exact answer at plane point p (see `sphere_over_plane_expected`): uniform V = cos α, cosine
    V = 1 − sin²α cos β, valid where α + β ≤ 90° (the cap is wholly above the horizon), which
    holds at every plane point when height ≥ radius.

    The sphere is polygonal: its vertices lie on the sphere, its faces inside it. For
    subdivisions = 4 (5,120 faces) the faces lie at ≥ 0.99886 r from the centre (0.99972 r for
    5): the silhouette's sin α is smaller by at most δ = 0.11 %, so V is high by at most about
    sin α tan α · δ ≈ 3e-4 (uniform) or 2 sin²α cos β · δ ≈ 6e-4 (cosine) at α = 30°, well
    below the noise of 10⁴ rays (σ ≈ 0.004). Checked against 10⁶ Monte Carlo rays with embreex.

    UVs: the plane fills `PLANE_UV` (u along +X, v along −Z); each sphere triangle is its own
    small chart (its own three vertices) in `SPHERE_UV`, with analytic smooth normals (p − c)/r.
    """
    h = plane_size / 2.0
    plane = _patch((-h, 0.0, h), (plane_size, 0, 0), (0, 0, -plane_size), n_plane, n_plane, PLANE_UV)

    ico = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    tri = ico.vertices[ico.faces]                                 # (F, 3, 3) unit-sphere corners
    nf = len(tri)
    cells = (nf + 1) // 2
    cols = int(np.ceil(np.sqrt(cells * (SPHERE_UV[2] - SPHERE_UV[0]) / (SPHERE_UV[3] - SPHERE_UV[1]))))
    rows = int(np.ceil(cells / cols))
    cw = (SPHERE_UV[2] - SPHERE_UV[0]) / cols
    ch = (SPHERE_UV[3] - SPHERE_UV[1]) / rows
    k = np.arange(nf)
    cell, half = k // 2, k % 2
    cx = SPHERE_UV[0] + (cell % cols) * cw
    cy = SPHERE_UV[1] + (cell // cols) * ch
    g = 0.12                                                      # gap, as a fraction of a cell
    lo, hi = g, 1.0 - g
    # lower-left triangle (lo,lo)-(hi−g,lo)-(lo,hi−g); upper-right (hi,lo+g)-(hi,hi)-(lo+g,hi): CCW
    ll = np.array([[lo, lo], [hi - g, lo], [lo, hi - g]])
    ur = np.array([[hi, lo + g], [hi, hi], [lo + g, hi]])
    local = np.where(half[:, None, None] == 0, ll[None], ur[None])
    uv = np.stack([cx[:, None] + local[..., 0] * cw, cy[:, None] + local[..., 1] * ch], axis=-1)
    # make each 3-D triangle's winding agree with its chart's (CCW): faces are outward CCW already
    centre = np.array([0.0, height, 0.0])
    sphere = (centre + radius * tri.reshape(-1, 3),
              np.arange(3 * nf).reshape(nf, 3),
              uv.reshape(-1, 2),
              tri.reshape(-1, 3))
    mesh = _assemble([plane, sphere], {"plane": PLANE_UV, "sphere": SPHERE_UV})
    mesh.metadata.update(radius=radius, center=centre.tolist(), plane_size=plane_size)
    return mesh


def sphere_over_plane_expected(points, radius: float, center, weighting: str = "uniform"):
    """Exact (V, B, valid) at plane points (n, 3) (y = 0, normal +Y) under a sphere.

    D = |c − p|, sin α = r/D, ĉ = (c − p)/D, cos β = ĉ·Y.
    uniform:  V = cos α;            B ∝ π·Y − π sin²α ĉ.
    cosine:   V = 1 − sin²α cos β;  B ∝ (2π/3)·Y − M Y, M = ∫_cap ωωᵀ dω
              = A ĉĉᵀ + C (I − ĉĉᵀ), A = 2π(1 − cos³α)/3, C = π[(1 − cos α) − (1 − cos³α)/3].
    `valid` is True where α + β ≤ 90° (the whole cap above the plane's horizon); elsewhere the
    formulas do not hold (part of the cap is below the horizon and does not count). For a
    sphere wholly above the plane (centre height ≥ r, as in `sphere_over_plane`) every plane
    point is valid; far out the cap just shrinks (α → 0, V → 1).
    """
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    c = np.asarray(center, dtype=np.float64)[None]
    diff = c - p
    dist = np.linalg.norm(diff, axis=1)
    chat = diff / dist[:, None]
    sin_a = np.clip(radius / dist, 0.0, 1.0)
    cos_a = np.sqrt(1.0 - sin_a ** 2)
    cos_b = chat[:, 1]
    valid = (np.arcsin(sin_a) + np.arccos(np.clip(cos_b, -1, 1))) <= np.pi / 2 + 1e-12
    if weighting == "uniform":
        v = cos_a
        b = np.pi * UP[None] - np.pi * sin_a[:, None] ** 2 * chat
    elif weighting == "cosine":
        v = 1.0 - sin_a ** 2 * cos_b
        a_m = 2 * np.pi * (1 - cos_a ** 3) / 3
        c_m = np.pi * ((1 - cos_a) - (1 - cos_a ** 3) / 3)
        my = a_m[:, None] * cos_b[:, None] * chat + c_m[:, None] * (UP[None] - cos_b[:, None] * chat)
        b = (2 * np.pi / 3) * UP[None] - my
    else:
        raise ValueError(f"weighting must be 'uniform' or 'cosine', not {weighting!r}")
    return v, b / np.linalg.norm(b, axis=1, keepdims=True), valid
