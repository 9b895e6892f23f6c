"""Cluster benchmark: the same bake's ray stage on a Dask LocalCluster of 1 and of 2
single-thread worker processes, and locally on 1 and 2 threads, as ratios within one run.

Both clusters are started and warmed (their workers import the baker and build their Occluder
on a first bake), then every runner bakes in turn, `repeats` rounds, the best time kept; the
tiles are small (TILE_TEXELS) so that two workers have work to share.  The maps are checked
equal to the local bake's on every run.
"""

from __future__ import annotations

import numpy as np

from baker.pipeline.bake import BakeSettings, bake_mesh
from baker.rays.tiles import LocalRunner
from baker.rays.visibility import RaySettings
from viewer.bench.bake import machine, meshes

TILE_TEXELS = 4096


def run(quick: bool = False) -> list[dict]:
    """Print the scaling table and return its rows."""
    from distributed import Client, LocalCluster

    from baker.rays.cluster import DaskRunner

    resolution, rays, repeats = (128, 32, 2) if quick else (400, 100, 3)
    path = meshes(True)[0]
    settings = BakeSettings(resolution=resolution, rays=RaySettings(rays=rays, weighting="uniform"))
    reference = bake_mesh(path, settings)
    prepared = reference.baked
    runners = [("local threads", 1, 1, LocalRunner(1)), ("local threads", 1, 2, LocalRunner(2))]
    clusters = []
    try:
        for workers in (1, 2):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
            clusters.append((cluster, client))
            client.wait_for_workers(workers, timeout=60)
            runner = DaskRunner(client)
            bake_mesh(path, settings, prepared=prepared, runner=runner, tile_texels=TILE_TEXELS)  # warm
            runners.append(("dask LocalCluster", workers, 1, runner))
        # the runners take turns, `repeats` rounds: a drift of the machine's load hits them alike
        best = [float("inf")] * len(runners)
        same = [True] * len(runners)
        for _ in range(repeats):
            for n, (_, _, _, runner) in enumerate(runners):
                res = bake_mesh(path, settings, prepared=prepared, runner=runner, tile_texels=TILE_TEXELS)
                best[n] = min(best[n], res.meta["seconds"])
                same[n] &= _same(reference, res)
    finally:
        for cluster, client in clusters:
            client.close()
            cluster.close()
    rows = [{"runner": name, "workers": w, "threads": t, "seconds": round(sec, 4), "same_maps": ok}
            for (name, w, t, _), sec, ok in zip(runners, best, same)]
    base = {r["runner"]: r["seconds"] for r in rows if r["workers"] == 1 and r["threads"] == 1}
    for r in rows:
        r["speedup_vs_one"] = round(base[r["runner"]] / r["seconds"], 3)
    m = reference.meta
    print(f"## Cluster scaling ({path.name}, {resolution}×{resolution}, {rays} rays, "
          f"{m['texels']:,} texels in tiles of {TILE_TEXELS}; ray stage, best of {repeats} taking "
          f"turns) — {machine()}\n")
    print("| runner | worker processes | threads each | ray stage s | speed-up over one | "
          "maps equal the local bake's |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['runner']} | {r['workers']} | {r['threads']} | {r['seconds']:.3f} | "
              f"{r['speedup_vs_one']:.2f}× | {'yes' if r['same_maps'] else 'NO'} |", flush=True)
    return rows


def _same(a, b) -> bool:
    return bool(np.array_equal(a.visibility, b.visibility) and np.array_equal(a.bent, b.bent))
