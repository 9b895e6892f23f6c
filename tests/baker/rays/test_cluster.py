"""Bakes on a Dask cluster (baker.rays.cluster): a LocalCluster of two worker processes gives the
local bake's bytes, also when one worker is killed while tiles run, and resumes from a
checkpoint; `bake-many --scheduler` bakes whole assets as tasks, a bad file failing alone."""

from __future__ import annotations

import json
import os
import signal
import time

import numpy as np
import pytest

from baker.rays import checkpoint, tiles
from baker.pipeline.bake import BakeSettings, bake_mesh
from baker.common.folders import sha256_file
from baker.common.images import read_image
from baker.rays.visibility import RaySettings
from scenes.library import scene_path
from viewer.cli import main
from bake_runs import local_cluster

RES, RAYS = 64, 32
PNG_AND_GLB = ("ao.png", "bent_normals.png", "mesh.glb")


@pytest.fixture(scope="module")
def cluster():
    """(client, scheduler address) of a LocalCluster of two single-thread worker processes."""
    with local_cluster(2) as running:
        yield running


def same_bundle(a, b) -> None:
    """Byte-identical PNGs and glTF; the EXR's pixels and attributes equal (its header may hold
    a time)."""
    for f in PNG_AND_GLB:
        assert sha256_file(a / f) == sha256_file(b / f), f
    pa, aa = read_image(a / "visibility.exr")
    pb, ab = read_image(b / "visibility.exr")
    assert np.array_equal(pa, pb)
    keys = {k for k in aa if k.startswith("vismap:")} | {"channelnames"}
    assert {k: aa.get(k) for k in keys} == {k: ab.get(k) for k in keys} and len(keys) > 2


def _bake(out, *extra):
    return main(["bake", str(scene_path("sphere-over-plane")), "-o", str(out), "--quiet",
                 "--resolution", str(RES), "--rays", str(RAYS), "--seed", "2", *extra])


@pytest.mark.slow
def test_a_cluster_bake_gives_the_local_bytes(cluster, tmp_path, monkeypatch):
    client, address = cluster
    monkeypatch.setattr(tiles, "tile_texels", lambda rays: 512)      # 8 tiles
    assert _bake(tmp_path / "local.vm") == 0
    assert _bake(tmp_path / "dask.vm", "--scheduler", address) == 0
    same_bundle(tmp_path / "local.vm", tmp_path / "dask.vm")
    meta = json.loads((tmp_path / "dask.vm" / "bake.json").read_text())
    assert meta["runner"]["runner"] == "dask" and meta["runner"]["workers"] == 2
    assert meta["tiles"]["count"] == 8 and meta["tiles"]["traced"] == 8


@pytest.mark.slow
def test_a_killed_worker_changes_nothing(cluster, monkeypatch):
    """SIGKILL, when the first tile comes back, a worker process that is tracing tiles or holds
    finished ones: they run again elsewhere (Dask's retry) and the maps equal the local bake's."""
    from baker.rays.cluster import DaskRunner

    client, _ = cluster
    settings = BakeSettings(resolution=RES, rays=RaySettings(rays=RAYS, seed=2))
    local = bake_mesh(scene_path("sphere-over-plane"), settings)
    pids = client.run(os.getpid)
    killed = []

    def tiles_by_worker():
        """Tiles each worker holds finished or is tracing (both lists: a dict merge of the two
        would keep only one of them per worker)."""
        held, running = client.has_what(), client.processing()
        return {w: [k for k in (*held.get(w, ()), *running.get(w, ()))
                    if str(k).startswith("vismap-tile")] for w in pids}

    def kill_one(i):
        if killed:
            return
        deadline = time.time() + 5            # between two of the scheduler's updates a
        busy = tiles_by_worker()              # worker can show none for a moment
        while not any(busy.values()) and time.time() < deadline:
            time.sleep(0.02)
            busy = tiles_by_worker()
        victim = max(busy, key=lambda w: len(busy[w]))
        killed.append((victim, busy[victim]))
        os.kill(pids[victim], signal.SIGKILL)

    remote = bake_mesh(scene_path("sphere-over-plane"), settings, prepared=local.baked,
                       runner=DaskRunner(client, window=8), tile_texels=128, on_tile=kill_one)
    assert killed and killed[0][1], "the killed worker held no tile"
    assert remote.meta["tiles"]["traced"] == 32
    assert np.array_equal(local.visibility, remote.visibility)
    assert np.array_equal(local.bent, remote.bent)
    assert np.array_equal(local.rays_per_texel, remote.rays_per_texel)
    client.wait_for_workers(2, timeout=60)            # the nanny starts another
    deadline = time.time() + 30
    while pids[killed[0][0]] in client.run(os.getpid).values() and time.time() < deadline:
        time.sleep(0.2)
    assert pids[killed[0][0]] not in client.run(os.getpid).values()


@pytest.mark.slow
def test_a_cluster_bake_resumes_from_a_local_checkpoint(cluster, tmp_path, monkeypatch):
    client, address = cluster
    monkeypatch.setattr(tiles, "tile_texels", lambda rays: 512)
    monkeypatch.setattr(tiles, "CHECKPOINT_RAYS", 0)
    save = checkpoint.Checkpoint.save
    kept, armed = [], [True]

    def saving(self, i, result):
        save(self, i, result)
        kept.append(i)
        if armed[0] and len(kept) == 3:
            armed[0] = False
            raise KeyboardInterrupt

    monkeypatch.setattr(checkpoint.Checkpoint, "save", saving)
    out = tmp_path / "b.vm"
    assert _bake(out) == 130                                  # locally, 3 of 8 tiles kept
    kept.clear()
    assert _bake(out, "--scheduler", address) == 0           # the cluster traces the other 5
    assert len(kept) == 5 and sorted(kept) == sorted(set(range(8)) - {0, 1, 2})
    monkeypatch.setattr(checkpoint.Checkpoint, "save", save)
    assert _bake(tmp_path / "ref.vm") == 0
    same_bundle(out, tmp_path / "ref.vm")


@pytest.mark.slow
def test_bake_many_on_the_cluster_with_a_bad_file(cluster, tmp_path, capsys):
    client, address = cluster
    good = [scene_path("sphere-over-plane"), scene_path("open-plane")]
    bad = tmp_path / "broken.obj"
    bad.write_text("v 0 0 0\nthis is not a mesh\n")
    flags = ["--resolution", "32", "--rays", "8", "--quiet"]
    assert main(["bake-many", str(good[0]), str(bad), str(good[1]), "-o", str(tmp_path / "d"),
                 "--scheduler", address, *flags]) == 1
    err = capsys.readouterr().err.splitlines()
    assert [line for line in err if "broken.obj" in line and "failed" in line] and len(err) == 2
    assert main(["bake-many", *map(str, good), "-o", str(tmp_path / "l"), *flags]) == 0
    for path in good:
        name = path.stem + ".vm"
        same_bundle(tmp_path / "l" / name, tmp_path / "d" / name)
    assert not (tmp_path / "d" / "broken.vm").exists()


@pytest.mark.slow
def test_bake_many_spreads_big_assets_in_tiles(cluster, tmp_path, monkeypatch):
    """Above TILED_RAYS an asset's tiles go over the workers (the rule of baker.pipeline.batch)."""
    from baker.pipeline import batch

    client, address = cluster
    settings = BakeSettings(resolution=32, rays=RaySettings(rays=8))
    assert not batch.tiled(settings)
    monkeypatch.setattr(batch, "TILED_RAYS", 1)
    assert batch.tiled(settings)
    good = [scene_path("sphere-over-plane"), scene_path("open-plane")]
    flags = ["--resolution", "32", "--rays", "8", "--quiet"]
    assert main(["bake-many", *map(str, good), "-o", str(tmp_path / "d"), "--scheduler", address, *flags]) == 0
    assert main(["bake-many", *map(str, good), "-o", str(tmp_path / "l"), *flags]) == 0
    for path in good:
        name = path.stem + ".vm"
        same_bundle(tmp_path / "l" / name, tmp_path / "d" / name)
        meta = json.loads((tmp_path / "d" / name / "bake.json").read_text())
        assert meta["runner"]["runner"] == "dask"


def test_the_cluster_bench_section_is_registered():
    from viewer.bench import cli

    assert cli.SECTIONS["cluster"] == "viewer.bench.cluster"


def test_a_scheduler_that_does_not_answer_is_one_line(tmp_path, monkeypatch, capsys):
    from baker.rays import cluster as cluster_module

    monkeypatch.setattr(cluster_module, "CONNECT_TIMEOUT_S", 1.0)
    pytest.importorskip("distributed")
    for address in ("tcp://127.0.0.1:9", "127.0.0.1:9"):
        assert _bake(tmp_path / "b.vm", "--scheduler", address) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "no Dask scheduler answers" in err[0] and "127.0.0.1:9" in err[0]
    assert list(tmp_path.iterdir()) == []
