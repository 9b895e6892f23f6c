"""What the tests of interrupted, resumed and distributed bakes share: small checkpointed
tiles, a Ctrl-C after the n-th kept tile, and a local Dask cluster of worker processes."""

from __future__ import annotations

import contextlib
import os

import pytest

from baker.rays import checkpoint, tiles


@pytest.fixture
def small_tiles(monkeypatch):
    """Tiles of 1024 texels, each kept however short the bake."""
    monkeypatch.setattr(tiles, "tile_texels", lambda rays: 1024)
    monkeypatch.setattr(tiles, "CHECKPOINT_RAYS", 0)


def interrupt_after(monkeypatch, n):
    """Ctrl-C once, when n tiles have been kept; returns the list of the tiles kept (all runs)."""
    save = checkpoint.Checkpoint.save
    traced, armed = [], [True]

    def saving(self, i, result):
        save(self, i, result)
        traced.append(i)
        if armed[0] and len(traced) == n:
            armed[0] = False
            raise KeyboardInterrupt

    monkeypatch.setattr(checkpoint.Checkpoint, "save", saving)
    return traced


@contextlib.contextmanager
def local_cluster(workers: int = 2):
    """(client, scheduler address) of a LocalCluster of single-thread worker processes; the
    test skips where distributed is missing or cannot start one (no sockets, no processes).
    The process's environment is put back afterwards: the cluster's nanny sets variables such as
    MALLOC_TRIM_THRESHOLD_ in it, which every later child would inherit (lowering the peak
    memory that tests/baker/pipeline/test_estimate_peaks.py measures by a quarter)."""
    distributed = pytest.importorskip("distributed")
    saved = dict(os.environ)
    try:
        try:
            lc = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                          dashboard_address=None)
            client = distributed.Client(lc)
            client.wait_for_workers(workers, timeout=60)
        except Exception as exc:
            pytest.skip(f"distributed cannot start a local cluster here: {exc}")
        try:
            yield client, lc.scheduler_address
        finally:
            client.close()
            lc.close()
    finally:
        os.environ.clear()
        os.environ.update(saved)
