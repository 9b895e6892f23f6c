"""The ray stage in tiles: fixed-size runs of covered texels, traced here or on a cluster, and
kept on disk as they finish so that an interrupted bake goes on from them.

* Tiles: the covered texels in texel order, cut every `tile_texels(rays)` texels (about
  TILE_RAYS rays each).  A texel's rays depend only on its texel index, the sample index and
  the seed (visibility_at_points takes the texel ids), so the maps do not depend on the tile
  size, on the order tiles finish in or on who traced them: tests check the bytes.
* Runners: `LocalRunner` traces the tiles one after another in this process, each over all
  threads (nothing to start); baker.rays.cluster.DaskRunner sends them to a Dask cluster.  A runner
  yields (tile index, PointVisibility) as tiles finish, in any order.
* `run_tiles` keeps each finished tile in a baker.rays.checkpoint.Checkpoint, under `TileJob.key`
  (everything a tile's result depends on), and starts from the tiles already kept there —
  for a bake of more than one tile and at least CHECKPOINT_RAYS rays (a bake of seconds
  leaves nothing beside its bundle).  A bake with the transfer (RaySettings.transfer) carries
  each tile's (count, 25) transfer through the runner and the checkpoint the same way.
"""

from __future__ import annotations

import hashlib
import json
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from .. import __version__
from ..common.progress import Progress
from .raytrace import Occluder, default_threads
from .visibility import PointVisibility, RaySettings, two_sided_visibility, visibility_at_points

TILE_RAYS = 1 << 22                  # rays per tile: ~0.25 s of one thread at the measured rates
TILE_TEXELS_MIN, TILE_TEXELS_MAX = 1 << 10, 1 << 16   # texels per tile, whatever the ray count
# a bake of fewer rays (seconds) keeps no checkpoint: resuming it would save nothing
CHECKPOINT_RAYS = 10 ** 8
FORMAT_VERSION = 1
# the code a tile's result depends on (relative to the baker package): its source is part of
# the checkpoint key
_BAKER = Path(__file__).resolve().parents[1]
_CODE = ("uvs/grid.py", "texels/gbuffer.py", "texels/rasterizer.py", "texels/coverage.py",
         "texels/charts.py", "rays/visibility.py", "rays/sampling.py", "rays/raytrace.py",
         "rays/tiles.py", "rays/passes.py", "common/sh.py")


def tile_texels(rays: int) -> int:
    """Texels per tile for `rays` per texel (the cap when adaptive): about TILE_RAYS rays, a
    multiple of TILE_TEXELS_MIN within [TILE_TEXELS_MIN, TILE_TEXELS_MAX].  A tile's inputs
    and results are ≈ 100 B per texel: ≤ 7 MB, under the 10 MB that Dask warns about for data
    sent with a task (baker.rays.cluster)."""
    n = TILE_RAYS // max(int(rays), 1)
    n = (n // TILE_TEXELS_MIN) * TILE_TEXELS_MIN
    return int(min(max(n, TILE_TEXELS_MIN), TILE_TEXELS_MAX))


@dataclass
class TileJob:
    """The ray stage of one bake: the occluding mesh, the covered texels (their indices in the
    R×R map, ascending) and `geometry(start, stop)`, which gives the (position, shading normal,
    geometric normal) of texels[start:stop] — built a tile at a time, so that the bake never
    holds every texel's surface at once (baker.texels.gbuffer.GBuffer.geometry).

    two_sided: (count,) bool, the texels of double-sided surfaces, traced on both sides
    (visibility.two_sided_visibility); None: none.  key_arrays: the other inputs that decide
    the geometry (the mesh's normals and UVs), for `key` alone.  passes: the hits that do not
    occlude (baker.rays.passes.RayPasses: cut-outs, back faces), None: every hit occludes."""

    vertices: np.ndarray
    faces: np.ndarray
    texels: np.ndarray
    geometry: Callable[[int, int], tuple]
    settings: RaySettings
    offset_count: int            # R²: rows of the per-texel offset table
    tile_size: int
    key_arrays: tuple = ()
    two_sided: np.ndarray | None = None
    passes: object = None

    def __post_init__(self):
        self._mesh_key = self._key = None

    @property
    def count(self) -> int:
        return len(self.texels)

    @property
    def tiles(self) -> int:
        return -(-self.count // self.tile_size)

    def span(self, i: int) -> slice:
        return slice(i * self.tile_size, min((i + 1) * self.tile_size, self.count))

    def tile_len(self, i: int) -> int:
        s = self.span(i)
        return s.stop - s.start

    def inputs(self, i: int) -> tuple:
        """What tile i reads: (texels, position, normal, geometric normal, two-sided or None)
        of its texels."""
        s = self.span(i)
        two_sided = None if self.two_sided is None else self.two_sided[s]
        return (self.texels[s], *self.geometry(s.start, s.stop), two_sided)

    @property
    def mesh_key(self) -> str:
        """SHA-256 of the occluder's input (vertices, faces, passes): workers keep one Occluder
        per key."""
        if self._mesh_key is None:
            passes = () if self.passes is None else self.passes.key_arrays()
            self._mesh_key = _digest(("vertices", self.vertices), ("faces", self.faces), *passes)
        return self._mesh_key

    @property
    def key(self) -> str:
        """SHA-256 of everything a tile's result depends on: the mesh (and `key_arrays`), the
        covered texels, the ray settings (not threads), the tile layout and the source of the
        code that rasterises and traces."""
        if self._key is None:
            code = hashlib.sha256()
            for name in _CODE:
                code.update((_BAKER / name).read_bytes())
            record = dict(asdict(self.settings), threads=None)
            head = json.dumps({"format": FORMAT_VERSION, "vismap": __version__, "code": code.hexdigest(),
                               "settings": record, "offset_count": self.offset_count,
                               "tile_size": self.tile_size, "count": self.count,
                               "mesh": self.mesh_key}, sort_keys=True)
            self._key = _digest(("head", np.frombuffer(head.encode(), np.uint8)),
                                ("texels", self.texels), *self.key_arrays,
                                *((("two_sided", self.two_sided),) if self.two_sided is not None else ()))
        return self._key


def _digest(*named: tuple[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name, a in named:
        a = np.ascontiguousarray(a)
        h.update(f"{name}{a.shape}{a.dtype.str}\n".encode())
        h.update(memoryview(a).cast("B"))
    return h.hexdigest()


def trace_tile(occluder: Occluder, inputs: tuple, settings: RaySettings, offset_count: int,
               progress=None) -> PointVisibility:
    """V, B and rays of one tile's texels (`TileJob.inputs`)."""
    texels, position, normal, geo, two_sided = inputs
    return two_sided_visibility(occluder, position, normal, geo, texels, settings, offset_count,
                                two_sided, progress, trace=visibility_at_points)[0]


class LocalRunner:
    """Tiles one after another in this process, each over `threads` threads (default: all);
    the next tile's inputs are interpolated on a thread of their own while one is traced."""

    def __init__(self, threads: int | None = None):
        self.threads = threads or default_threads()

    def describe(self) -> dict:
        return {"runner": "local", "threads": self.threads}

    def run(self, job: TileJob, todo: list[int], progress=None) -> Iterator[tuple[int, PointVisibility]]:
        if not todo:
            return
        settings = replace(job.settings, threads=self.threads)
        with ThreadPoolExecutor(1) as prepare:
            ahead = prepare.submit(job.inputs, todo[0])       # beside the Embree scene's build
            occluder = Occluder(job.vertices, job.faces, threads=self.threads, passes=job.passes)
            for n, i in enumerate(todo):
                inputs = ahead.result()
                if n + 1 < len(todo):
                    ahead = prepare.submit(job.inputs, todo[n + 1])
                yield i, trace_tile(occluder, inputs, settings, job.offset_count, progress)


@dataclass
class TileOutcome:
    """The ray stage's result over all covered texels, and what it took."""

    point: PointVisibility
    seconds: float          # tracing time of this run
    traced: int             # tiles traced in this run
    resumed: int            # tiles read back from the checkpoint
    rays_traced: int        # rays cast in this run


def run_tiles(job: TileJob, runner, checkpoint=None,
              progress_enabled: bool | None = False,
              on_tile: Callable[[int], None] | None = None) -> TileOutcome:
    """Trace every tile of `job` not already in `checkpoint`, keeping each as it finishes.

    A "tracing" Progress counts the tiles left (texels × rays): a local runner advances it per
    block of rays, a cluster per finished tile.  on_tile(i): called once tile i is kept.
    """
    point = PointVisibility.empty(job.count, job.settings.transfer)
    worth_keeping = job.tiles > 1 and job.count * job.settings.rays >= CHECKPOINT_RAYS
    if checkpoint is not None and worth_keeping and checkpoint.open():
        done = checkpoint.load(job, point.visibility, point.bent, point.rays, transfer=point.transfer)
    else:
        checkpoint, done = None, set()
    todo = [i for i in range(job.tiles) if i not in done]
    progress = Progress("tracing", sum(job.tile_len(i) for i in todo) * job.settings.rays,
                        enabled=progress_enabled)
    per_tile = getattr(runner, "advances_per_tile", False)
    start = time.perf_counter()
    traced_rays = 0
    try:
        for i, result in runner.run(job, todo, None if per_tile else progress):
            point.put(job.span(i), result)
            traced_rays += int(result.rays.sum(dtype=np.int64))
            if checkpoint is not None:
                checkpoint.save(i, result)
            if per_tile:
                progress.advance(job.tile_len(i) * job.settings.rays)
            if on_tile is not None:
                on_tile(i)
    finally:
        progress.close()
    seconds = time.perf_counter() - start
    return TileOutcome(point, seconds, len(todo), len(done),
                       traced_rays)
