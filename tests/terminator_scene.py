"""The shadow terminator's test scene, shared by the texture-space and the viewer tests: a smooth
low-poly icosphere (its vertex normals those of the sphere, (p − c)/r) under one small low sun,
and optionally a flat plate between the sun and part of its lit side (a real occluder).

The exact answer of the smooth shape: the sphere is convex, so it shadows none of its own points
whose normal N faces the light (vis = 1 where N·l > sin r, the disc's radius); only the plate
shadows it, where the line from the smooth surface point c + r·N toward the light meets the
plate (`plate_hit`).  Each triangle is its own UV chart (`_charts`), so the rasteriser sees every
face, and faces keep their own three vertices (smooth normals, like a welded mesh's).
"""

from __future__ import annotations

import numpy as np

RADIUS = 0.5
CENTRE = np.array([0.0, 1.0, 0.0])
SUN = np.array([0.8, 0.25, 0.45]) / np.linalg.norm([0.8, 0.25, 0.45])   # low: 14° above the horizon
SUN_RADIUS_DEG = 0.5
SUN_POWER = (3.0, 2.8, 2.5)
_SIDE = np.cross(SUN, [0.0, 1.0, 0.0]) / np.linalg.norm(np.cross(SUN, [0.0, 1.0, 0.0]))
VIEW = (_SIDE + 0.35 * np.cross(_SIDE, SUN)) / np.linalg.norm(_SIDE + 0.35 * np.cross(_SIDE, SUN))
#                                     the viewer tests look from VIEW, perpendicular to the sun:
#                                     the terminator crosses the middle of the sphere's disc
PLATE_HALF = 0.12                   # the plate: a square of side 0.24, facing the sphere, ...
PLATE_AIM = np.cos(np.radians(30)) * SUN + np.sin(np.radians(30)) * VIEW
#                                     ... shadowing the sphere about this normal, in view (its
#                                     shadow is a blob with N·l ≥ 0.5, clear of the terminator) ...
PLATE_GAP = 0.8                     # ... from this far toward the sun


def _charts(count: int, gap: float = 0.12) -> np.ndarray:
    """(count, 3, 2) UVs: triangle k in its own half cell of a square grid, counter-clockwise."""
    cells = (count + 1) // 2
    cols = int(np.ceil(np.sqrt(cells)))
    size = 1.0 / cols
    k = np.arange(count)
    cell, half = k // 2, k % 2
    cx, cy = (cell % cols) * size, (cell // cols) * size
    lo, hi = gap, 1.0 - gap
    ll = np.array([[lo, lo], [hi - gap, lo], [lo, hi - gap]])
    ur = np.array([[hi, lo + gap], [hi, hi], [lo + gap, hi]])
    local = np.where(half[:, None, None] == 0, ll[None], ur[None])
    return np.stack([cx[:, None] + local[..., 0] * size, cy[:, None] + local[..., 1] * size], -1)


def plate_frame():
    """(centre, e1, e2, normal) of the plate: a square of half side PLATE_HALF facing the sphere."""
    centre = CENTRE + RADIUS * PLATE_AIM + PLATE_GAP * SUN
    normal = SUN
    e1 = np.cross([0.0, 1.0, 0.0], normal)
    e1 /= np.linalg.norm(e1)
    return centre, e1, np.cross(normal, e1), normal


def smooth_sphere(subdivisions: int = 2, plate: bool = False):
    """A trimesh icosphere (subdivisions 1: 80 faces, 2: 320) of RADIUS at CENTRE with the
    sphere's smooth normals, one UV chart per face; with `plate`, the plate too (two flat faces,
    wound to face the sphere).  metadata["sphere_faces"]: how many faces (the first) are the
    sphere's."""
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    unit = np.asarray(ico.vertices)[np.asarray(ico.faces)]            # (F, 3, 3), outward CCW
    positions, normals = CENTRE + RADIUS * unit, unit
    if plate:
        c, e1, e2, n = plate_frame()
        h = PLATE_HALF
        quad = np.array([c - h * e1 - h * e2, c + h * e1 - h * e2, c + h * e1 + h * e2, c - h * e1 + h * e2])
        tris = quad[[[0, 2, 1], [0, 3, 2]]]                           # seen from the sphere: CCW
        fn = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        assert (fn @ -n < 0).all() or (fn @ -n > 0).all()
        if (fn @ -n < 0).any():
            tris = tris[:, ::-1]
        positions = np.concatenate([positions, tris])
        normals = np.concatenate([normals, np.broadcast_to(-n, (2, 3, 3))])
    count = len(positions)
    mesh = trimesh.Trimesh(vertices=positions.reshape(-1, 3), faces=np.arange(3 * count).reshape(count, 3),
                           vertex_normals=normals.reshape(-1, 3), process=False,
                           visual=trimesh.visual.TextureVisuals(uv=_charts(count).reshape(-1, 2)))
    mesh.metadata["sphere_faces"] = len(unit)
    return mesh


def plate_hit(normal: np.ndarray, light: np.ndarray = SUN) -> tuple[np.ndarray, np.ndarray]:
    """(hit, clearance): does the ray from the smooth sphere's point CENTRE + RADIUS·N toward
    `light` meet the plate, and how far (plate units) its crossing lies from the plate's edge
    (negative outside)."""
    c, e1, e2, n = plate_frame()
    start = CENTRE + RADIUS * np.asarray(normal, dtype=np.float64)
    t = ((c - start) @ n) / (light @ n)
    cross = start + t[..., None] * light - c
    inside = PLATE_HALF - np.maximum(np.abs(cross @ e1), np.abs(cross @ e2))
    return (t > 0) & (inside > 0), np.where(t > 0, inside, -np.inf)


def sun_light(direction=SUN):
    """The sun as a baker.environments.lights.Light (direction in the unrotated map's frame)."""
    from baker.environments.lights import Light

    return Light(direction=tuple(float(x) for x in direction), power=SUN_POWER,
                 angular_radius=float(np.radians(SUN_RADIUS_DEG)), fraction=0.9)


def bundle_of(mesh, folder, resolution: int = 160):
    """`mesh` as a bundle (folder/s.vm) at resolution² with V = 1 and B = N: only the lights'
    term of vm-lights is then left to test."""
    from baker.bundle.read import read_bundle
    from baker.bundle.write import write_bundle
    from baker.meshes.mesh import Mesh
    from baker.texels.rasterizer import rasterize

    R = int(resolution)
    g = rasterize(Mesh(np.asarray(mesh.vertices, float), np.asarray(mesh.faces), np.asarray(mesh.vertex_normals, float),
                       np.asarray(mesh.visual.uv, float), "t", "x", 0), R)
    meta = dict(resolution=R, rays=100, weighting="uniform", adaptive=False, seed=0, texels=0, rays_cast=0,
                seconds=0.0, rays_per_second=0.0, total_seconds=0.0, mesh_sha256="terminator", uv_source="file")
    B = np.where(g.valid[..., None], g.normal, [0.0, 1.0, 0.0]).astype(np.float32)
    return read_bundle(write_bundle(folder / "s.vm", mesh, np.ones((R, R), np.float32), B, g.valid, meta))
