"""Bake benchmarks: rays per second against raw Embree on the same rays, the seed's
5-minute figure, peak memory, AO-only vs full VM, adaptive vs fixed rays at equal error.

Ratios are measured within one run, so a shared, noisy machine still gives fair comparisons.
"""

from __future__ import annotations

import platform
import resource
import time
import tracemalloc
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from baker.rays import sampling
from baker.pipeline.bake import BakeSettings, bake_mesh, prepare_mesh
from baker.texels.rasterizer import rasterize
from baker.rays.raytrace import CHUNK_RAYS, Occluder
from baker.rays.visibility import block_rays, RaySettings, visibility_at_points
from scenes.library import shared_data_dir

SEED_SECONDS = 300.0  # seed §1: 400×400, 100 rays, "about 5 minutes" on a 1 GHz Pentium III
SHARED = shared_data_dir()


def machine() -> str:
    """One line naming the machine the figures come from."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def _prepare(path: Path, resolution: int, prepared=None):
    """(mesh, (position, normal, geometric normal) of the covered texels, texel indices)."""
    mesh, _ = prepared or prepare_mesh(path, BakeSettings(resolution=resolution))
    gbuf = rasterize(mesh, resolution)
    return mesh, gbuf.geometry(), gbuf.texels


def raw_embree_rate(mesh, geometry, texels, resolution, settings: RaySettings) -> float:
    """Embree's own rate (rays/s) on exactly the bake's rays, same threads, doing what the
    bake's ray stage does in Embree: build the scene (a fresh Occluder of the same mesh: its
    float32 copy, embreex's TriangleMesh and the BVH, which the first query commits) and trace.

    The rays are generated first (not timed), already in the occluder's float32 local frame, and
    handed to embreex in the same chunks on the same number of threads as the bake.
    """
    position, normal, geo = geometry
    occluder = Occluder(mesh.vertices, mesh.faces)          # for the rays' frame only
    offsets = sampling.texel_offsets_at(texels, settings.seed)
    points = sampling.halton_2d(settings.rays)
    origins, dirs = [], []
    for s in range(0, len(texels), 4096):
        sl = slice(s, s + 4096)
        world, _, org = block_rays(occluder, settings, points, offsets[sl], position[sl],
                                   normal[sl], geo[sl])
        origins.append(np.repeat(org, settings.rays, axis=0))
        dirs.append(world.reshape(-1, 3))
    origins, dirs = np.concatenate(origins), np.concatenate(dirs)
    chunks = [(np.ascontiguousarray(origins[s:s + CHUNK_RAYS]), np.ascontiguousarray(dirs[s:s + CHUNK_RAYS]))
              for s in range(0, len(origins), CHUNK_RAYS)]
    start = time.perf_counter()
    scene = Occluder(mesh.vertices, mesh.faces, threads=occluder.threads)._scene
    with ThreadPoolExecutor(occluder.threads) as pool:
        list(pool.map(lambda c: scene.run(c[0], c[1], query="OCCLUDED"), chunks))
    return len(origins) / (time.perf_counter() - start)


def bench_mesh(path: Path, resolution: int, rays: int) -> dict:
    """Full bake, raw Embree on the same rays, AO-only, peak memory, for one mesh."""
    settings = BakeSettings(resolution=resolution, rays=RaySettings(rays=rays, weighting="uniform"))
    full = bake_mesh(path, settings)
    # the re-bakes reuse the baked mesh: loading and the atlas are timed once, in `full`
    ao = bake_mesh(path, BakeSettings(resolution=resolution, rays=RaySettings(rays=rays, weighting="uniform", ao_only=True)),
                   prepared=full.baked)
    # memory in a run of its own: tracing every allocation slows numpy down by a third
    tracemalloc.start()
    bake_mesh(path, settings, prepared=full.baked)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    mesh, geometry, texels = _prepare(path, resolution, full.baked)
    raw = raw_embree_rate(mesh, geometry, texels, resolution, settings.rays)
    m = full.meta
    return {
        "mesh": path.name, "triangles": m["triangles"], "texels": m["texels"],
        "rays_cast": m["rays_cast"], "seconds": m["seconds"], "total_seconds": m["total_seconds"],
        "rays_per_second": m["rays_per_second"], "embree_rays_per_second": round(raw, 1),
        "ratio_to_embree": round(m["rays_per_second"] / raw, 3),
        "speedup_vs_seed": round(SEED_SECONDS / m["total_seconds"], 1),
        "peak_traced_mib": round(peak / 2 ** 20, 1),
        "max_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "ao_only_seconds": ao.meta["seconds"],
        "full_over_ao_only": round(m["seconds"] / ao.meta["seconds"], 3),
    }


def adaptive_vs_fixed(path: Path, resolution: int = 400, sample: int = 3000,
                      reference_rays: int = 4096, seed: int = 1) -> dict:
    """Rays per texel that fixed and adaptive sampling need for the same error in V.

    On `sample` random texels: a `reference_rays` reference; fixed counts and adaptive settings
    (full VM criterion: V and B) give (mean rays, RMSE of V, RMS angle of B) points; the fixed
    count that matches each adaptive V error is interpolated in log-log.
    """
    mesh, (position, normal, geo), texels = _prepare(path, resolution)
    pick = np.sort(np.random.default_rng(seed).choice(len(texels), min(sample, len(texels)), replace=False))
    occ = Occluder(mesh.vertices, mesh.faces)
    args = (position[pick], normal[pick], geo[pick], texels[pick])

    def run(**kw):
        return visibility_at_points(occ, *args, RaySettings(**{"weighting": "uniform", **kw}), resolution * resolution)

    ref = run(rays=reference_rays)

    def errors(res):
        v = float(np.sqrt(np.mean((res.visibility.astype(np.float64) - ref.visibility) ** 2)))
        cos = np.clip(np.sum(res.bent.astype(np.float64) * ref.bent, axis=1), -1, 1)
        return v, float(np.degrees(np.sqrt(np.mean(np.arccos(cos) ** 2))))

    fixed = []
    for n in (16, 32, 64, 100, 160, 256, 512):
        fixed.append((n, *errors(run(rays=n))))
    f_rays = np.log([f[0] for f in fixed])
    f_err = np.log([f[1] for f in fixed])
    order = np.argsort(f_err)
    adaptive = []
    for batch, patience, tol, ao_only in ((16, 2, 0.02, False), (16, 2, 0.01, False),
                                          (16, 3, 0.01, False), (16, 2, 0.005, False),
                                          (32, 2, 0.005, False), (16, 2, 0.01, True)):
        res = run(rays=1024, adaptive=True, batch=batch, patience=patience, tolerance=tol,
                  ao_only=ao_only)
        v_err, b_err = errors(res)
        equal = float(np.exp(np.interp(np.log(v_err), f_err[order], f_rays[order])))
        mean_rays = float(res.rays.mean())
        adaptive.append({"batch": batch, "patience": patience, "tolerance": tol, "ao_only": ao_only,
                         "mean_rays": round(mean_rays, 1), "rmse": round(v_err, 5),
                         "bent_rms_deg": round(b_err, 3),
                         "fixed_rays_at_equal_error": round(equal, 1),
                         "rays_saved": round(1 - mean_rays / equal, 3)})
    return {"mesh": path.name, "texels": int(len(pick)), "reference_rays": reference_rays,
            "fixed": [{"rays": int(r), "rmse": round(e, 5), "bent_rms_deg": round(b, 3)}
                      for r, e, b in fixed],
            "adaptive": adaptive}


# The "error" rule's settings measured against fixed bakes: (batch, V target, B target in degrees).
ERROR_RULE_ROWS = ((32, 0.02, 6.0), (32, 0.04, 10.0), (32, 0.06, 15.0), (16, 0.08, 20.0))


def bunny_on_plane(out_dir: Path) -> Path:
    """The Stanford bunny standing on a square plane 3× its width (a deep concavity where they
    meet), written as a PLY under out_dir."""
    import trimesh

    bunny = trimesh.load(SHARED / "stanford_bunny.obj", force="mesh", process=False)
    lo, hi = bunny.bounds
    size = 1.5 * float(max(hi[0] - lo[0], hi[2] - lo[2]))
    cx, cz = (lo[0] + hi[0]) / 2, (lo[2] + hi[2]) / 2
    v = np.array([[cx - size, lo[1], cz - size], [cx + size, lo[1], cz - size],
                  [cx + size, lo[1], cz + size], [cx - size, lo[1], cz + size]])
    plane = trimesh.Trimesh(v, [[0, 2, 1], [0, 3, 2]], process=False)
    plane = plane.subdivide().subdivide().subdivide()
    scene = trimesh.util.concatenate([bunny, plane])
    path = out_dir / "bunny_on_plane.ply"
    scene.export(path)
    return path


def error_rule_vs_fixed(path: Path, resolution: int = 128, sample: int = 3000,
                        reference_rays: int = 4096, seed: int = 1, cap: int = 1024,
                        rows=ERROR_RULE_ROWS, repeats: int = 2) -> dict:
    """The "error" rule against fixed bakes at equal V RMSE, rays and time, in one run.

    On `sample` random texels: a `reference_rays` reference (another seed); fixed bakes give
    the V RMSE per ray count; each adaptive setting's V RMSE gives the fixed count of equal error
    (log-log interpolation), and a fixed bake at that count (rounded up) is timed against the
    adaptive one (best of `repeats`, same threads, same texels).
    """
    mesh, (position, normal, geo), texels = _prepare(path, resolution)
    pick = np.sort(np.random.default_rng(seed).choice(len(texels), min(sample, len(texels)), replace=False))
    occ = Occluder(mesh.vertices, mesh.faces)
    args = (position[pick], normal[pick], geo[pick], texels[pick])

    def run(**kw):
        best, res = float("inf"), None
        for _ in range(repeats):
            t = time.perf_counter()
            res = visibility_at_points(occ, *args, RaySettings(**{"weighting": "uniform", **kw}), resolution * resolution)
            best = min(best, time.perf_counter() - t)
        return res, best

    ref = visibility_at_points(occ, *args, RaySettings(rays=reference_rays, seed=seed + 1, weighting="uniform"),
                               resolution * resolution)

    def errors(res):
        v = float(np.sqrt(np.mean((res.visibility.astype(np.float64) - ref.visibility) ** 2)))
        cos = np.clip(np.sum(res.bent.astype(np.float64) * ref.bent, axis=1), -1, 1)
        return v, float(np.degrees(np.sqrt(np.mean(np.arccos(cos) ** 2))))

    fixed = []
    for n in (16, 32, 64, 100, 160, 256, 512, 1024):
        res, sec = run(rays=n)
        fixed.append((n, *errors(res), sec))
    f_rays = np.log([f[0] for f in fixed])
    f_err = np.log([f[1] for f in fixed])
    order = np.argsort(f_err)
    out = []
    for batch, v_error, b_error in rows:
        res, sec = run(rays=cap, adaptive=True, rule="error", batch=batch, v_error=v_error,
                       b_error=b_error)
        v_err, b_err = errors(res)
        equal = float(np.exp(np.interp(np.log(v_err), f_err[order], f_rays[order])))
        fixed_res, fixed_sec = run(rays=int(np.ceil(equal)))
        mean_rays = float(res.rays.mean())
        out.append({"batch": batch, "v_error": v_error, "b_error": b_error,
                    "mean_rays": round(mean_rays, 1), "rmse": round(v_err, 5),
                    "bent_rms_deg": round(b_err, 3), "fixed_rays_at_equal_error": round(equal, 1),
                    "fixed_rmse": round(errors(fixed_res)[0], 5),
                    "fixed_bent_rms_deg": round(errors(fixed_res)[1], 3),
                    "rays_saved": round(1 - mean_rays / equal, 3),
                    "seconds": round(sec, 4), "fixed_seconds": round(fixed_sec, 4),
                    "time_ratio": round(sec / fixed_sec, 3)})
    return {"mesh": path.name, "resolution": resolution, "texels": int(len(pick)),
            "mean_v": round(float(ref.visibility.mean()), 3), "reference_rays": reference_rays,
            "fixed": [{"rays": int(r), "rmse": round(e, 5), "bent_rms_deg": round(b, 3),
                       "seconds": round(t, 4)} for r, e, b, t in fixed],
            "error_rule": out}


def meshes(quick: bool) -> list[Path]:
    from scenes.library import scene_path

    found = [scene_path("face-mask")]
    if not quick:
        found += [SHARED / n for n in ("leeperrysmith_head.glb", "lucy_100k.ply") if (SHARED / n).is_file()]
    return found


def run(quick: bool = False) -> list[dict]:
    """Print the bake benchmark tables and return their rows."""
    resolution, rays = (128, 32) if quick else (400, 100)
    print(f"## Bake ({resolution}×{resolution}, {rays} rays, uniform) — {machine()}\n")
    print("| mesh | triangles | texels | bake s | total s | M rays/s | Embree M rays/s | ratio | "
          "vs seed (300 s) | peak MiB | AO-only s | full/AO |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for path in meshes(quick):
        r = bench_mesh(path, resolution, rays)
        rows.append(r)
        print(f"| {r['mesh']} | {r['triangles']:,} | {r['texels']:,} | {r['seconds']:.2f} | "
              f"{r['total_seconds']:.2f} | {r['rays_per_second'] / 1e6:.2f} | "
              f"{r['embree_rays_per_second'] / 1e6:.2f} | {r['ratio_to_embree']:.2f} | "
              f"{r['speedup_vs_seed']:.0f}× | {r['peak_traced_mib']:.0f} | {r['ao_only_seconds']:.2f} | "
              f"{r['full_over_ao_only']:.2f} |", flush=True)
    a = adaptive_vs_fixed(meshes(True)[0], resolution, 500 if quick else 3000, 1024 if quick else 4096)
    print(f"\n## Adaptive vs fixed rays at equal error (V RMSE against {a['reference_rays']} rays, "
          f"{a['texels']} texels of {a['mesh']})\n")
    _print_fixed(a["fixed"], "B RMS angle", lambda f: f"{f['bent_rms_deg']:.2f}°")
    print("| adaptive (batch, patience, tolerance) | mean rays | V RMSE | B RMS angle | "
          "fixed rays at equal V RMSE | rays saved |")
    print("|---|---|---|---|---|---|")
    for r in a["adaptive"]:
        label = f"{r['batch']}, {r['patience']}, {r['tolerance']}" + (" (AO only: V test)" if r["ao_only"] else "")
        bent = "—" if r["ao_only"] else f"{r['bent_rms_deg']:.2f}°"
        print(f"| {label} | {r['mean_rays']:.1f} | {r['rmse']:.4f} | {bent} | "
              f"{r['fixed_rays_at_equal_error']:.1f} | {100 * r['rays_saved']:.0f} % |")
    rows.append(a)
    rows += error_rule_tables(quick)
    return rows


def _print_fixed(fixed: list[dict], label: str, cell) -> None:
    """The fixed-ray rows of an adaptive table: rays, V RMSE and one more row (`label`, `cell`)."""
    print("| fixed rays | " + " | ".join(str(f["rays"]) for f in fixed) + " |")
    print("|---" * (len(fixed) + 1) + "|")
    print("| V RMSE | " + " | ".join(f"{f['rmse']:.4f}" for f in fixed) + " |")
    print(f"| {label} | " + " | ".join(cell(f) for f in fixed) + " |\n")


def error_rule_tables(quick: bool) -> list[dict]:
    """Print the "error" rule's tables (rays saved and time at equal V RMSE)."""
    import tempfile

    cases = [(meshes(True)[0], 128 if quick else 400)]
    with tempfile.TemporaryDirectory() as tmp:
        if not quick and (SHARED / "lucy_100k.ply").is_file():
            cases.append((SHARED / "lucy_100k.ply", 128))
        if not quick and (SHARED / "stanford_bunny.obj").is_file():
            cases.append((bunny_on_plane(Path(tmp)), 128))
        tables = []
        for path, res in cases:
            t = error_rule_vs_fixed(path, res, 500 if quick else 3000, 1024 if quick else 4096)
            tables.append(t)
            print(f"\n## Adaptive \"error\" rule vs fixed rays at equal V RMSE ({t['mesh']}, "
                  f"{res}×{res}, mean V {t['mean_v']:.2f}; V RMSE against {t['reference_rays']} "
                  f"rays of another seed, {t['texels']} texels; cap 1024; times best of 2, same run)\n")
            _print_fixed(t["fixed"], "seconds", lambda f: f"{f['seconds']:.3f}")
            print("| error rule (batch, V s.e., B s.e.) | mean rays | V RMSE | B RMS angle | "
                  "fixed rays at equal V RMSE | its V RMSE | rays saved at equal V RMSE | "
                  "time ratio vs the fixed bake at equal V RMSE |")
            print("|---|---|---|---|---|---|---|---|")
            for r in t["error_rule"]:
                print(f"| {r['batch']}, {r['v_error']}, {r['b_error']}° | {r['mean_rays']:.1f} | "
                      f"{r['rmse']:.4f} | {r['bent_rms_deg']:.2f}° | {r['fixed_rays_at_equal_error']:.1f} | "
                      f"{r['fixed_rmse']:.4f} | {100 * r['rays_saved']:.0f} % | {r['time_ratio']:.2f}× |",
                      flush=True)
    return tables
