"""Parametric test surfaces shared by the tangent tests: a grid of cells on s, t in [0, 1]."""

from __future__ import annotations

import numpy as np


def grid_chart(nu, nv, surface, normal, uv, offset=0):
    """(P, N, UV, F) of a (nu × nv)-cell grid: surface(s, t), normal(s, t), uv(s, t) on s, t in
    [0, 1], two triangles per cell wound counter-clockwise seen from `normal`; face indices
    start at `offset`."""
    s, t = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="ij")
    P, N, UV = surface(s, t).reshape(-1, 3), normal(s, t).reshape(-1, 3), uv(s, t).reshape(-1, 2)
    a = (np.arange(nu)[:, None] * (nv + 1) + np.arange(nv)[None]).reshape(-1)
    b = a + nv + 1
    F = np.concatenate([np.stack([a, b, b + 1], 1), np.stack([a, b + 1, a + 1], 1)])
    fn = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    flip = (fn * N[F].sum(axis=1)).sum(axis=1) < 0
    F[flip] = F[flip][:, ::-1]
    return P, N, UV, F + offset


def shell_glb(path, inward: bool, double_sided: bool):
    """An icosphere of radius 1 with smooth normals (inverted with its faces when inward) and
    one material, as a GLB."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=2)
    if inward:
        sphere.invert()
    material = trimesh.visual.material.PBRMaterial(name="shell", baseColorFactor=[200, 40, 40, 255],
                                                   doubleSided=double_sided)
    sphere.visual = trimesh.visual.TextureVisuals(material=material)
    path.write_bytes(sphere.export(file_type="glb"))
    return path


def write_obj(path, P, UV, F, N=None):
    """An OBJ of positions, UVs, faces (0-based) and, when given, vertex normals."""
    lines = [f"v {p[0]:.9f} {p[1]:.9f} {p[2]:.9f}" for p in P]
    lines += [f"vt {t[0]:.9f} {t[1]:.9f}" for t in UV]
    if N is not None:
        lines += [f"vn {n[0]:.9f} {n[1]:.9f} {n[2]:.9f}" for n in N]
    corner = "{0}/{0}/{0}" if N is not None else "{0}/{0}"
    lines += ["f " + " ".join(corner.format(i) for i in f) for f in np.asarray(F) + 1]
    path.write_text("\n".join(lines) + "\n")
    return path


def bump_height(x, z):
    """The HIGH plane's bump of bump_pair: 0.25 high at (0.5, 0.5)."""
    return 0.25 * np.exp(-((x - 0.5) ** 2 + (z - 0.5) ** 2) / 0.03)


def _up(s, t):
    return np.broadcast_to([0.0, 1.0, 0.0], s.shape + (3,))


def flat_plane(path, height: float, cells: int = 4):
    """The unit square at y = height, normal +Y, uv = (x, 1 − z), as an OBJ."""
    P, N, UV, F = grid_chart(cells, cells, lambda s, t: np.stack([s, np.full_like(s, height), t], -1),
                             _up, lambda s, t: np.stack([s, 1 - t], -1))
    return write_obj(path, P, UV, F, N)


def bump_plane(path, cells: int = 36):
    """A plane over [−0.1, 1.1]² at y = bump_height(x, z), smooth normals left to the loader."""
    def surface(s, t):
        x, z = -0.1 + 1.2 * s, -0.1 + 1.2 * t
        return np.stack([x, bump_height(x, z), z], -1)

    P, _, UV, F = grid_chart(cells, cells, surface, _up, lambda s, t: np.stack([s, t], -1))
    return write_obj(path, P, UV, F)
