"""Small synthetic scenes for the viewer's tests and benchmarks: exact, smooth, cheap.

`wavy_sheet` is a height field facing +Z with UVs from its (x, y) parameters; `smooth_vm`
a visibility map with slowly varying V and B; `sky` a low-frequency coloured environment that
changes with azimuth (so rotation shows); `sun_sky` a dim constant sky with small bright
discs and their lights, already split (baker.environments.lights.Light, residual = the sky).
`write_synthetic_bundle` writes them as a bundle.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from baker.environments import equirect
from baker.uvs.grid import texel_centres_uv


def wavy_sheet(n: int = 48, amplitude: float = 0.25):
    """A trimesh height field z = a·sin(2x)·cos(1.5y) over [−1, 1]², UVs ((x+1)/2, (y+1)/2)."""
    import trimesh

    t = np.linspace(-1.0, 1.0, n + 1)
    x, y = np.meshgrid(t, t)
    z = amplitude * np.sin(2.0 * x) * np.cos(1.5 * y)
    vertices = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    uv = np.stack([(x + 1) / 2, (y + 1) / 2], axis=-1).reshape(-1, 2)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    faces = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False,
                           visual=trimesh.visual.TextureVisuals(uv=uv))
    mesh.vertex_normals  # computed now, stored with the mesh
    return mesh


def smooth_vm(resolution: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """(V (R, R), B (R, R, 3)) float32, row 0 at the top; V ∈ [0.2, 0.9], B unit, mostly +Z;
    neither is symmetric in u or v, so a flipped upload shows."""
    uv = texel_centres_uv(resolution)  # row 0 at the top: v = 1 − (r + ½)/R
    u, v = uv[..., 0], uv[..., 1]
    vis = 0.55 + 0.35 * np.sin(2 * np.pi * 1.5 * u) * np.cos(1.5 * np.pi * v + 0.4)
    bent = np.stack([0.5 * np.sin(2 * np.pi * u), 0.3 + 0.4 * np.cos(1.5 * np.pi * v + 0.4), np.ones_like(u)], -1)
    bent /= np.linalg.norm(bent, axis=-1, keepdims=True)
    return vis.astype(np.float32), bent.astype(np.float32)


def sky(height: int = 32) -> np.ndarray:
    """(H, 2H, 3) float32 radiance: blue-white sky, brown ground, a warm soft blob at φ ≈ 100°."""
    d = equirect.pixel_directions(height)
    up = np.clip(d[..., 1:2], 0.0, 1.0)
    down = np.clip(-d[..., 1:2], 0.0, 1.0)
    sky_col = np.array([0.5, 0.7, 1.2]) * (0.4 + 0.6 * up) + 0.2
    ground = np.array([0.35, 0.25, 0.15]) * (0.6 + 0.4 * down)
    base = np.where(d[..., 1:2] >= 0, sky_col, ground)
    blob_dir = equirect.direction_from_uv(100.0 / 360.0, 0.35)
    blob = np.exp(8.0 * ((d @ blob_dir)[..., None] - 1.0)) * np.array([4.0, 2.5, 1.2])
    hue = 0.15 * (1 + np.sin(np.arctan2(d[..., 0], -d[..., 2])))[..., None] * np.array([1.0, 0.2, -0.3])
    return np.maximum(base + blob + hue, 0.0).astype(np.float32)


def sun_sky(directions, powers, radius_deg: float = 0.5, sky: float = 0.2, height: int = 64):
    """(environment, residual, lights): a constant sky L = `sky` plus, for each unit direction
    (frame of the unrotated map) and RGB power, a disc of the pixels within max(radius, 1.5
    pixels) of it holding that power exactly; residual = the sky; each Light has the given
    direction, power and angular radius (radians of `radius_deg`)."""
    from baker.environments.lights import Light

    d = equirect.pixel_directions(height)
    omega = equirect.exact_pixel_solid_angles(height)
    env = np.full(d.shape, sky, np.float64)
    total = 4.0 * np.pi * sky + sum(float(np.mean(p)) for p in powers)
    pixel = np.pi / height
    lights = []
    for direction, power in zip(directions, powers):
        u = np.asarray(direction, dtype=np.float64)
        u = u / np.linalg.norm(u)
        disc = (d @ u) >= np.cos(max(np.radians(radius_deg), 1.5 * pixel))
        env[disc] += np.asarray(power, dtype=np.float64) / omega[disc].sum()
        lights.append(Light(direction=tuple(u), power=tuple(float(v) for v in power),
                            angular_radius=float(np.radians(radius_deg)),
                            fraction=float(np.mean(power)) / total, solid_angle=float(omega[disc].sum())))
    residual = np.full(d.shape, sky, np.float32)
    return env.astype(np.float32), residual, lights


def synthetic_meta(resolution: int) -> dict:
    return {"resolution": resolution, "rays": 0, "weighting": "uniform", "adaptive": False, "seed": 0,
            "texels": resolution * resolution, "rays_cast": 0, "seconds": 0.0, "rays_per_second": 0.0,
            "total_seconds": 0.0, "mesh_sha256": "synthetic", "uv_source": "synthetic"}


def write_synthetic_bundle(out: str | Path, mesh=None, visibility=None, bent=None, resolution: int = 64) -> Path:
    """A bundle of `mesh` (default: wavy_sheet) with V and B (default: smooth_vm)."""
    from baker.bundle.write import write_bundle

    mesh = wavy_sheet() if mesh is None else mesh
    if visibility is None:
        visibility, bent = smooth_vm(resolution)
    res = visibility.shape[0]
    coverage = np.ones((res, res), bool)
    return write_bundle(out, mesh, visibility, bent, coverage, synthetic_meta(res), force=True)
