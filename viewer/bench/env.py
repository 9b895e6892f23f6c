"""Benchmark of the environment side: SH9 projection, exact irradiance, the diffuse
shaded map and the ray-traced reference, each with the seed's figure where it has one.

`run(quick=False) -> list[dict]` prints a table and returns its rows; `vismap bench` calls it.
Real data from ../shared/data is used when present (rooitou_park_1k.hdr: a sunny HDRI;
leeperrysmith_head.glb: a head scan with UVs), else the procedural clear sky and the analytic
sphere-over-plane scene.  The reference's bundle holds the mesh's real texel layout; its V and
B are not needed for the reference (nor for timing the vm map).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from scenes.library import shared_data_dir

SHARED_DATA = shared_data_dir()


def _best_of(fn, repeats: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def _environment(quick: bool):
    from baker.environments.envmap import load_environment

    path = SHARED_DATA / "rooitou_park_1k.hdr"
    if path.is_file():
        return load_environment(path).radiance, path.name
    from scenes.environments import PROFILES

    height = 256 if quick else 512
    return PROFILES["clear-sky"](height), f"procedural clear-sky {2 * height}x{height}"


def _bundle(folder: Path, resolution: int):
    """A bundle with a real mesh's texel layout (V = 1, B = N: enough for timing)."""
    from baker.bundle.read import read_bundle
    from baker.bundle.write import write_bundle
    from baker.texels.rasterizer import rasterize
    from baker.meshes.mesh import Mesh, to_trimesh
    from baker.meshes.load import load_mesh

    path = SHARED_DATA / "leeperrysmith_head.glb"
    if path.is_file():
        mesh, name = load_mesh(path), path.name
    else:
        from scenes.analytic import sphere_over_plane

        tm = sphere_over_plane()
        mesh = Mesh(np.asarray(tm.vertices, float), np.asarray(tm.faces), np.asarray(tm.vertex_normals, float),
                    np.asarray(tm.visual.uv, float), "sphere_over_plane", "analytic", 0)
        name = "sphere over plane"
    g = rasterize(mesh, resolution)
    bent = np.where(g.valid[..., None], g.normal, [0.0, 1.0, 0.0]).astype(np.float32)
    meta = dict(resolution=resolution, rays=0, weighting="uniform", adaptive=False, seed=0,
                texels=int(g.valid.sum()), rays_cast=0, seconds=0.0, rays_per_second=0.0,
                total_seconds=0.0, mesh_sha256=mesh.source_sha256, uv_source="file")
    out = write_bundle(folder / "bench.vm", to_trimesh(mesh), np.ones(g.valid.shape, np.float32),
                       bent, g.valid, meta)
    return read_bundle(out), name


def run(quick: bool = False) -> list[dict]:
    from baker.shading import reference, shade as shading
    from baker.environments.cone_irradiance import cone_stack
    from baker.rays.light_visibility import DEFAULT_LIGHT_RAYS
    from baker.environments.lights import split_environment
    from baker.common.shading_models import DEFAULT_SAMPLES
    from baker.shading.surface import texel_geometry
    from baker.environments.irradiance import irradiance_map
    from baker.environments.sh9 import sh9_project

    repeats = 1 if quick else 3
    L, env_name = _environment(quick)
    h, w = L.shape[:2]
    rows: list[dict] = []

    t, _ = _best_of(lambda: sh9_project(L), repeats)
    rows.append({"task": f"SH9 projection, {w}x{h} ({env_name})", "seconds": t, "seed_seconds": None,
                 "notes": "exact per-pixel basis integrals"})
    t, E = _best_of(lambda: irradiance_map(L, (128, 64), 128), repeats)
    rows.append({"task": "exact irradiance 128x64 (from 256x128)", "seconds": t, "seed_seconds": None,
                 "notes": "FFT circular convolution, = matrix product"})
    t, split = _best_of(lambda: split_environment(L), repeats)
    rows.append({"task": f"split the lights off ({len(split.lights)} found)", "seconds": t,
                 "seed_seconds": None,
                 "notes": f"{100 * sum(x.fraction for x in split.lights):.0f} % of the power in lights"})
    t, cone = _best_of(lambda: cone_stack(split.residual), repeats)
    rows.append({"task": f"bent-cone stack {cone.shape[0]}x{cone.shape[2]}x{cone.shape[1]} of the residual",
                 "seconds": t, "seed_seconds": None, "notes": "exact quadrature per aperture"})
    E_res = irradiance_map(split.residual, (128, 64), 128)

    resolution = 100 if quick else 400
    with tempfile.TemporaryDirectory(prefix="vismap-bench-") as tmp:
        bundle, mesh_name = _bundle(Path(tmp), resolution)
        texels = int(bundle.coverage.sum())
        t, _ = _best_of(lambda: shading.shade_vm(bundle, E, 0.5), max(repeats, 5))
        rows.append({"task": f"diffuse shaded map (vm) {resolution}x{resolution}", "seconds": t,
                     "seed_seconds": 1.0, "notes": "seed: about 1 s per map (Pentium III)"})
        texel_geometry(bundle)   # rasterise once, outside the timings
        t, _ = _best_of(lambda: shading.shade_no_occlusion(bundle, E, 0.5), repeats)
        rows.append({"task": f"no-occlusion map {resolution}x{resolution}", "seconds": t,
                     "seed_seconds": None, "notes": ""})
        t, _ = _best_of(lambda: shading.shade_vm_lights(bundle, E_res, split.lights, 0.5), repeats)
        rays = DEFAULT_LIGHT_RAYS * len(split.lights)
        rows.append({"task": f"vm-lights map {resolution}x{resolution} ({len(split.lights)} lights)",
                     "seconds": t, "seed_seconds": None,
                     "notes": f"{rays} shadow rays per texel, ray traced"})
        samples = 64 if quick else DEFAULT_SAMPLES
        start = time.perf_counter()
        ref = reference.shade_reference(bundle, L, 0.5, samples=samples)
        t = time.perf_counter() - start
        rows.append({"task": f"reference {resolution}x{resolution}, {samples} samples ({mesh_name})",
                     "seconds": t, "seed_seconds": None,
                     "notes": f"noise {100 * ref.noise:.2f} % rel. RMS, {texels} texels, "
                              f"{ref.rays / max(t, 1e-9) / 1e6:.1f} M rays/s",
                     "noise": ref.noise, "rays": ref.rays})

    print(f"{'environment benchmark':<58} {'seconds':>9} {'seed':>6}  notes")
    for row in rows:
        seed = f"{row['seed_seconds']:.0f} s" if row["seed_seconds"] else "—"
        print(f"{row['task']:<58} {row['seconds']:9.4f} {seed:>6}  {row['notes']}")
    return rows


if __name__ == "__main__":  # pragma: no cover
    import sys

    run(quick="--quick" in sys.argv)
