"""Benchmark of big bakes against their goals (docs/benchmarks.md), each step in a fresh process so that its peak
memory is its own: VmHWM of /proc/self/status, the high-water mark of the child's own address
space.  Not ru_maxrss: Linux carries the parent's high-water mark into a spawned child (exec
keeps it in the process's signal struct), so a child of a 1 GB parent "peaks" at 1 GB.

  map      an R² × rays bake (4096² × 64; --quick 1024² × 16) of the sphere over a plane, which
           has its own UVs: peak RSS and the time outside the ray stage (goals ≤ 1.2 GB, ≤ 12 s)
  1M       a 1 M-triangle height grid with its own UVs at 400² × 100: time outside the ray
           stage over the ray stage (goal ≤ 1)
  load     load_mesh of a 10 M-triangle binary PLY, OBJ (positions only, and with UVs) and
           binary STL (--quick 1 M): seconds and peak RSS (goals ≤ 20 s, ≤ 3 GB)
  re-bake  Lucy (../shared/data) at 400² × 100, the atlas cached: whole command over its ray
           stage (goal ≤ 2); skipped without the shared data

Times outside the rays are the whole `bake_file` (load, atlas, rasterise, fill, write) minus
bake.json's "seconds" (the ray stage), measured in the same process, so both see the same
machine load.  `run(quick=False) -> list[dict]` prints the table and returns its rows.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

GOALS = {"map_bytes": 1.2e9, "map_non_ray_s": 12.0, "mesh_ratio": 1.0, "load_s": 20.0,
         "load_bytes": 3e9, "rebake_ratio": 2.0}

_PEAK = r"""
def peak():
    try:                      # the child's own high-water mark (ru_maxrss inherits the parent's)
        with open("/proc/self/status") as fh:
            return next(int(l.split()[1]) * 1024 for l in fh if l.startswith("VmHWM:"))
    except (OSError, StopIteration):
        import resource
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
"""

_BAKE = _PEAK + r"""
import json, sys, time
from baker.pipeline.bake import bake_file
mesh, out, res, rays = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
tangent_space = len(sys.argv) < 6 or sys.argv[5] != "object-only"
start = time.perf_counter()
bake_file(mesh, out, resolution=res, rays=rays, weighting="uniform", force=True,
          tangent_space=tangent_space)
wall = time.perf_counter() - start
meta = json.load(open(out + "/bake.json"))
print(json.dumps({"wall": wall, "rays_s": meta["seconds"], "texels": meta["texels"],
                  "triangles": meta["triangles"],
                  "peak": peak()}))
"""

_LOAD = _PEAK + r"""
import json, sys, time
from baker.meshes.load import load_mesh
start = time.perf_counter()
mesh = load_mesh(sys.argv[1])
print(json.dumps({"wall": time.perf_counter() - start, "triangles": len(mesh.faces),
                  "peak": peak()}))
"""


def _child(script: str, *args, env=None) -> dict:
    done = subprocess.run([sys.executable, "-c", script, *map(str, args)], capture_output=True,
                          text=True, env=dict(os.environ, **(env or {})))
    if done.returncode != 0:
        raise RuntimeError(f"bench child failed: {done.stderr.strip()[-400:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _command(argv: list[str], bundle: Path, env: dict) -> tuple[float, float]:
    """(wall seconds of the whole `vismap ARGV` process, its bake.json ray stage seconds)."""
    import time

    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", "import sys; from viewer.cli import main; "
                           "sys.exit(main(sys.argv[1:]))", *argv], capture_output=True, text=True,
                          env=dict(os.environ, **env))
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"bench command failed: {done.stderr.strip()[-400:]}")
    return wall, json.loads((bundle / "bake.json").read_text())["seconds"]


def _sphere_over_plane(folder: Path) -> Path:
    from scenes.analytic import sphere_over_plane

    path = folder / "sphere-over-plane.glb"
    sphere_over_plane().export(path)
    return path


def run(quick: bool = False) -> list[dict]:
    from scenes.grid import write_height_grid_obj, write_height_grid_ply, write_height_grid_stl
    from scenes.library import shared_data_dir

    rows = []
    with tempfile.TemporaryDirectory(prefix="vismap-bench-big-") as tmp:
        tmp = Path(tmp)
        res, rays = (1024, 16) if quick else (4096, 64)
        scene = _sphere_over_plane(tmp)
        for space in ("object-only", "tangent"):
            r = _child(_BAKE, scene, tmp / "map.vm", res, rays, space)
            rows.append({"case": f"map {res}² × {rays}, " + (
                "object space only (--no-tangent-space)" if space == "object-only"
                else "with the tangent-space maps"), "texels": r["texels"], "ray_s": r["rays_s"],
                         "non_ray_s": r["wall"] - r["rays_s"], "peak_bytes": r["peak"]})

        grid = write_height_grid_ply(tmp / "grid1m.ply", 100_000 if quick else 1_000_000)
        for space in ("object-only", "tangent"):
            r = _child(_BAKE, grid, tmp / "grid.vm", 400, 100, space)
            rows.append({"case": f"{r['triangles']:,} triangles, own UVs, 400² × 100, " + (
                "object space only" if space == "object-only" else "with the tangent-space maps"),
                         "texels": r["texels"], "ray_s": r["rays_s"],
                         "non_ray_s": r["wall"] - r["rays_s"], "peak_bytes": r["peak"]})

        count = 1_000_000 if quick else 10_000_000
        for label, name, write in (
                ("binary PLY", "big.ply", lambda p: write_height_grid_ply(p, count, uvs=False)),
                ("OBJ, v and f lines", "big.obj", lambda p: write_height_grid_obj(p, count, uvs=False)),
                ("OBJ with UVs, f a/a b/b c/c", "big.obj", lambda p: write_height_grid_obj(p, count)),
                ("binary STL", "big.stl", lambda p: write_height_grid_stl(p, count))):
            big = write(tmp / name)
            r = _child(_LOAD, big)
            big.unlink()                        # one 10 M file on disk at a time
            rows.append({"case": f"load {r['triangles']:,} triangles ({label})",
                         "load_s": r["wall"], "peak_bytes": r["peak"]})

        lucy = shared_data_dir() / "lucy_100k.ply"
        if lucy.is_file() and not quick:
            cache = {"VISMAP_CACHE": str(tmp / "cache")}
            _child(_BAKE, lucy, tmp / "lucy.vm", 400, 100, env=cache)      # fills the atlas cache
            r = _child(_BAKE, lucy, tmp / "lucy.vm", 400, 100, env=cache)
            rows.append({"case": "Lucy re-bake, atlas cached, 400² × 100", "texels": r["texels"],
                         "ray_s": r["rays_s"], "non_ray_s": r["wall"] - r["rays_s"],
                         "peak_bytes": r["peak"]})
            # the whole `vismap bake` command, interpreter and imports included
            for flags, label in (((), ""), (("--no-tangent-space",), ", object space only")):
                wall, rays_s = _command(["bake", str(lucy), "-o", str(tmp / "lucy.vm"),
                                         "--resolution", "400", "--rays", "100", "--force",
                                         "--quiet", *flags], tmp / "lucy.vm", cache)
                rows.append({"case": f"`vismap bake` of Lucy, atlas cached{label} (whole command)",
                             "ray_s": rays_s, "non_ray_s": wall - rays_s})
    _print(rows)
    return rows


def _print(rows: list[dict]) -> None:
    print("| case | ray stage s | outside the rays s | ratio | load s | peak MB |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        ray, non = r.get("ray_s"), r.get("non_ray_s")
        cells = [r["case"], f"{ray:.2f}" if ray is not None else "",
                 f"{non:.2f}" if non is not None else "",
                 f"{non / ray:.2f}" if ray else "", f"{r['load_s']:.2f}" if "load_s" in r else "",
                 f"{r['peak_bytes'] / 1e6:,.0f}" if "peak_bytes" in r else ""]
        print("| " + " | ".join(cells) + " |")
    print("goals: map peak ≤ 1,200 MB and ≤ 12 s outside the rays; 1 M triangles: "
          "ratio ≤ 1; 10 M load ≤ 20 s and ≤ 3,000 MB; Lucy re-bake: whole ≤ 2× the ray stage "
          "(ratio ≤ 1)")
