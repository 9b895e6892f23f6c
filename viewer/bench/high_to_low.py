"""Benchmark of `vismap bake LOW --from HIGH` (docs/high-to-low.md): a 1 M-triangle HIGH height
grid onto a 10 k-triangle LOW of the same surface with its own UVs, 1024² × 64 (--quick:
100 k onto 1 k, 256² × 16), each bake in a fresh process (its own peak: big.py's VmHWM).

Rows: the --from bake and LOW baked alone, each with its ray stage (bake.json's "seconds"),
the time outside it (the whole bake_file minus that; goal ≤ the ray stage) and the peak
memory against the estimate's (goal within 20 %).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from .big import _PEAK, _child

GOALS = {"non_ray_over_ray": 1.0, "peak_over_estimate": 0.2}

_FROM = _PEAK + r"""
import json, sys, time
from baker.pipeline.bake import BakeSettings, bake_file
from baker.pipeline.costs import estimate_bake
from baker.rays.visibility import RaySettings
low, high, out, res, rays = sys.argv[1], sys.argv[2] or None, sys.argv[3], int(sys.argv[4]), int(sys.argv[5])
settings = BakeSettings(resolution=res, rays=RaySettings(rays=rays))
start = time.perf_counter()
bake_file(low, out, settings, force=True, high=high)
wall = time.perf_counter() - start
meta = json.load(open(out + "/bake.json"))
high_triangles = (meta.get("projection") or {}).get("high_triangles", 0)
triangles = meta["triangles"] + high_triangles
print(json.dumps({"wall": wall, "rays_s": meta["seconds"], "texels": meta["texels"],
                  "triangles": triangles, "peak": peak(),
                  "estimate": estimate_bake(meta["triangles"], settings, texels=meta["texels"],
                                            high_triangles=high_triangles).peak_bytes}))
"""


def run(quick: bool = False) -> list[dict]:
    from scenes.grid import write_height_grid_ply

    high_n, low_n, res, rays = (100_000, 1_000, 256, 16) if quick else (1_000_000, 10_000, 1024, 64)
    rows = []
    with tempfile.TemporaryDirectory(prefix="vismap-bench-from-") as tmp:
        tmp = Path(tmp)
        high = write_height_grid_ply(tmp / "high.ply", high_n, uvs=False)
        low = write_height_grid_ply(tmp / "low.ply", low_n)
        for label, source in (("--from HIGH", high), ("LOW alone", "")):
            r = _child(_FROM, low, source, tmp / "out.vm", res, rays)
            rows.append({"case": f"{label}: {r['triangles']:,} triangles, {res}² × {rays}",
                         "texels": r["texels"], "ray_s": r["rays_s"], "non_ray_s": r["wall"] - r["rays_s"],
                         "peak_bytes": r["peak"], "estimate_bytes": r["estimate"]})
    print("| case | texels | ray stage s | outside the rays s | ratio | peak MB | estimate MB |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r['texels']:,} | {r['ray_s']:.2f} | {r['non_ray_s']:.2f} | "
              f"{r['non_ray_s'] / r['ray_s']:.2f} | {r['peak_bytes'] / 1e6:,.0f} | "
              f"{r['estimate_bytes'] / 1e6:,.0f} |", flush=True)
    return rows
