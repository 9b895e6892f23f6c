"""Tiles on a Dask cluster (distributed): `vismap bake --scheduler tcp://host:port`.

* `connect(address)`: a distributed.Client of a running scheduler (one line when none answers).
* `DaskRunner(client)`: a tile runner for baker.rays.tiles.run_tiles.  The mesh (vertices, faces) is
  scattered once to every worker; each tile is one pure task whose arguments carry its texels'
  inputs (≤ TILE_TEXELS_MAX texels, a few MB: the scheduler holds them, so a tile whose worker
  dies is simply run again elsewhere — Dask's own retry).  At most `window` tiles are in the
  cluster at a time, so the scheduler's memory stays bounded whatever the map's size.
* On a worker, `_tile_task` keeps one Occluder per mesh (keyed by the mesh's SHA-256) for the
  life of the worker process and traces with one thread: the worker's threads are the
  parallelism.  The result per texel is the local bake's, bit for bit (baker.rays.tiles).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import replace
from typing import Iterator

from ..common.errors import UserError
from .raytrace import Occluder
from .tiles import TileJob, trace_tile
from .visibility import PointVisibility

CONNECT_TIMEOUT_S = 20.0  # how long a scheduler that does not answer is waited for
OCCLUDERS_KEPT = 2        # Occluders a worker keeps (bake-many: the mesh before stays a while)
_occluders: OrderedDict[str, Occluder] = OrderedDict()
_lock = threading.Lock()


def connect(address: str, timeout: float | None = None):
    """A distributed.Client of the scheduler at `address` (tcp://host:port, or host:port);
    UserError when distributed is missing or no scheduler answers within `timeout` seconds
    (default CONNECT_TIMEOUT_S)."""
    try:
        from distributed import Client
    except ImportError:
        raise UserError("--scheduler needs Dask's distributed package (pip install distributed)") from None
    if "://" not in address:            # host:port, as `dask worker` takes it
        address = "tcp://" + address
    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise UserError(f"--scheduler {address}: no Dask scheduler answers ({exc})") from None
    return client


def workers_threads(client) -> tuple[int, int]:
    """(workers, threads in all) of the cluster now; waits briefly for a first worker."""
    info = client.scheduler_info()
    if not info.get("workers"):
        try:
            client.wait_for_workers(1, timeout=30)
        except (TimeoutError, OSError):
            raise UserError(f"the Dask scheduler at {client.scheduler.address} has no workers "
                            "(start some: dask worker ADDRESS)") from None
        info = client.scheduler_info()
    workers = info.get("workers", {})
    return len(workers), sum(int(w.get("nthreads", 1)) for w in workers.values())


def _occluder(key: str, vertices, faces, passes=None) -> Occluder:
    """This worker's Occluder of the mesh `key`, built once."""
    with _lock:
        occ = _occluders.get(key)
        if occ is None:
            occ = Occluder(vertices, faces, threads=1, passes=passes)
            _occluders[key] = occ
            while len(_occluders) > OCCLUDERS_KEPT:
                _occluders.popitem(last=False)
        else:
            _occluders.move_to_end(key)
        return occ


def _tile_task(mesh_key: str, vertices, faces, inputs: tuple, settings, offset_count: int,
               passes=None):
    """One tile on a worker: (visibility, bent, rays) arrays."""
    occ = _occluder(mesh_key, vertices, faces, passes)
    r = trace_tile(occ, inputs, replace(settings, threads=1), offset_count)
    return r.visibility, r.bent, r.rays


class DaskRunner:
    """Tiles as tasks on the cluster behind `client` (see the module docstring)."""

    advances_per_tile = True

    def __init__(self, client, window: int | None = None):
        self.client = client
        self.workers, self.threads = workers_threads(client)
        self.window = window or max(4, 2 * self.threads)

    def describe(self) -> dict:
        return {"runner": "dask", "scheduler": self.client.scheduler.address,
                "workers": self.workers, "threads": self.threads}

    def run(self, job: TileJob, todo: list[int], progress=None) -> Iterator[tuple[int, PointVisibility]]:
        from distributed import as_completed

        if not todo:
            return
        client = self.client
        vertices, faces = client.scatter([job.vertices, job.faces], broadcast=True, hash=True)
        passes = None if job.passes is None else client.scatter(job.passes, broadcast=True, hash=True)
        settings = replace(job.settings, threads=1)
        prefix = f"vismap-tile-{job.key[:20]}"
        pending = iter(todo)
        index = {}

        def submit(i):
            fut = client.submit(_tile_task, job.mesh_key, vertices, faces, job.inputs(i), settings,
                                job.offset_count, passes, key=f"{prefix}-{i}", pure=True)
            index[fut.key] = i
            return fut

        first = [submit(i) for _, i in zip(range(self.window), pending)]
        queue = as_completed(first, loop=client.loop)
        try:
            for fut in queue:
                i = index.pop(fut.key)
                try:
                    v, b, r = fut.result()
                except Exception as exc:      # a task that failed (KilledWorker after retries, ...)
                    raise UserError(f"the cluster could not trace tile {i}: {type(exc).__name__}: {exc}") from None
                fut.release()
                nxt = next(pending, None)
                if nxt is not None:
                    queue.add(submit(nxt))
                yield i, PointVisibility(v, b, r)
        finally:
            left = list(queue.futures)
            queue.clear()
            if left:
                client.cancel(left)
            vertices.release()
            faces.release()
            if passes is not None:
                passes.release()
