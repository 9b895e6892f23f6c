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
