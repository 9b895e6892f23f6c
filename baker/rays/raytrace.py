"""A thin wrapper of our own around Embree (embreex) for occlusion and nearest-hit queries.

It owns the float32 conversion (the mesh is recentred and rescaled to the unit box first, as
trimesh's ray_pyembree does, to protect float32 precision), the origin offset along the
geometric normal, t_max, batching and threads.  embreex's OCCLUDED query returns 0 for an
occluded ray and −1 for a free one; back faces occlude too.  Its calls release the GIL, so
threads scale on the cores.

Hits that let a ray pass (cut-outs, ignored back faces: baker.rays.passes.RayPasses): embreex
has no filter callback, so the faces a hit may pass go in a scene of their own.  A ray is first
asked OCCLUDED of the other faces (as without passes); a free one then goes in vectorised rounds
of INTERSECT queries against the passable faces: a hit that does not pass occludes, one that
passes re-launches the ray from just past it (ORIGIN_OFFSET along the ray, the rest of t_max
left), until no ray is left or `max_rounds` rounds have run; a ray still going then counts as
occluded (`unfinished` counts them).  Without passes nothing of this runs: the OCCLUDED query of
the whole mesh, as before.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from embreex import rtcore_scene as rtcs
from embreex.mesh_construction import TriangleMesh

# Ray origins move this fraction of the bounding-box diagonal along the geometric normal.
# 1e-7 already cures self-hits on a clean mesh; 1e-5 leaves a 100× margin for float32 and for
# meshes far from the origin, while far below any feature a bake resolves (tested).
ORIGIN_OFFSET = 1e-5

# Rays per Embree call: large enough to amortise the call, small enough to bound memory.
CHUNK_RAYS = 1 << 16


def default_threads() -> int:
    """All the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


class Occluder:
    """Occlusion queries against a triangle mesh.

    vertices (n, 3) and faces (m, 3) in object space.  `occluded` answers for rays given in the
    same space; `offset_origins` applies the documented self-intersection offset.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, threads: int | None = None,
                 passes=None):
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        self.center = 0.5 * (lo + hi)
        self.diagonal = bounding_diagonal(vertices)
        self.scale = 1.0 / self.diagonal
        local = ((vertices - self.center) * self.scale).astype(np.float32)
        self.threads = threads or default_threads()
        self.passes = passes if passes is not None and passes.active else None
        self.unfinished = 0                     # rays stopped by max_rounds (module docstring)
        self._count_lock = threading.Lock()
        if self.passes is None:
            self._scene = _scene(local, faces)
            return
        maybe = self.passes.maybe
        self._scene = _scene(local, faces[~maybe]) if not maybe.all() else None
        self._maybe_ids = np.flatnonzero(maybe)
        self._maybe_scene = _scene(local, faces[maybe])
        e1 = vertices[faces[maybe, 1]] - vertices[faces[maybe, 0]]
        e2 = vertices[faces[maybe, 2]] - vertices[faces[maybe, 0]]
        self._maybe_normals = np.cross(e1, e2).astype(np.float32)   # only its sign is used

    def offset_origins(self, points: np.ndarray, geometric_normals: np.ndarray) -> np.ndarray:
        """Points moved ORIGIN_OFFSET × diagonal along their (unit) geometric normals."""
        return points + (ORIGIN_OFFSET * self.diagonal) * geometric_normals

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """Object-space points in the scene's float32 local frame (recentred, unit diagonal)."""
        return ((np.asarray(points, dtype=np.float64) - self.center) * self.scale).astype(np.float32)

    def occluded(self, origins: np.ndarray, directions: np.ndarray,
                 max_distance: float | None = None, threads: int | None = None) -> np.ndarray:
        """Bool (k,): True where the ray hits any triangle within max_distance (object units).

        origins, directions (k, 3), any float dtype; directions need not be unit length only
        when max_distance is None.  Split into CHUNK_RAYS calls spread over `threads` threads
        (default: the occluder's own count; 1 from inside a worker that is already parallel).
        """
        return self.occluded_local(self.to_local(origins), directions, max_distance, threads)

    def occluded_local(self, origins: np.ndarray, directions: np.ndarray,
                       max_distance: float | None = None, threads: int | None = None) -> np.ndarray:
        """`occluded` for origins already in the local frame (`to_local`), float32 (k, 3)."""
        directions = np.asarray(directions, dtype=np.float32)
        k = len(origins)
        dist = None
        if max_distance is not None and np.isfinite(max_distance):
            dist = np.full(k, max_distance * self.scale, dtype=np.float32)
        result = np.empty(k, dtype=bool)
        bounds = [(s, min(s + CHUNK_RAYS, k)) for s in range(0, k, CHUNK_RAYS)]

        def work(span):
            s, e = span
            o = np.ascontiguousarray(origins[s:e])
            d = np.ascontiguousarray(directions[s:e])
            # the rounds' own t_max: Embree writes into the distances it is given
            rest = None if dist is None or self.passes is None else dist[s:e].copy()
            if self._scene is None:
                result[s:e] = False
            elif dist is None:
                result[s:e] = np.asarray(self._scene.run(o, d, query="OCCLUDED")) == 0
            else:
                result[s:e] = np.asarray(self._scene.run(o, d, dists=np.ascontiguousarray(dist[s:e]),
                                                         query="OCCLUDED")) == 0
            if self.passes is not None:
                self._rounds(o, d, rest, result[s:e])

        _each_span(work, bounds, self.threads if threads is None else threads)
        return result

    def _rounds(self, origins: np.ndarray, directions: np.ndarray, dist: np.ndarray | None,
                result: np.ndarray) -> None:
        """Trace the rays not yet occluded (result False) through the passable faces, in rounds
        (module docstring); sets result True for those a hit stops."""
        live = np.flatnonzero(~result)
        o, d = origins[live], directions[live]
        t_max = np.full(len(live), np.inf, np.float32) if dist is None else dist[live]
        # ORIGIN_OFFSET in the local frame (unit diagonal), in each ray's own t units
        step = (ORIGIN_OFFSET / np.maximum(np.linalg.norm(d, axis=1), 1e-30)).astype(np.float32)
        for _ in range(self.passes.max_rounds):
            if not len(live):
                return
            # a copy: Embree writes each hit's distance into the array it is given
            hit = self._maybe_scene.run(np.ascontiguousarray(o), np.ascontiguousarray(d),
                                        dists=np.array(t_max), query="INTERSECT", output=1)
            got = np.flatnonzero(hit["primID"] >= 0)
            prim = hit["primID"][got]
            through = self.passes.passes(self._maybe_ids[prim], hit["u"][got], hit["v"][got],
                                         d[got], self._maybe_normals[prim])
            result[live[got[~through]]] = True
            go = got[through]
            t = hit["tfar"][go] + step[go]
            o = o[go] + t[:, None] * d[go]
            t_max, step, d, live = t_max[go] - t, step[go], d[go], live[go]
            keep = t_max > 0
            o, d, t_max, step, live = o[keep], d[keep], t_max[keep], step[keep], live[keep]
        result[live] = True
        with self._count_lock:
            self.unfinished += len(live)

    def intersect(self, origins: np.ndarray, directions: np.ndarray, max_distance: np.ndarray | float,
                  threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The nearest hit of each ray within max_distance (object units; (k,) or one value),
        origins not offset: (face (k,) int64, −1 for a miss; t (k,) float64 object units, inf
        for a miss).  directions: unit (k, 3).  Embree's INTERSECT query in float32, in
        CHUNK_RAYS calls over `threads` threads; back faces are hit too.  For an occluder without
        passes (every face is in its one scene)."""
        if self.passes is not None:
            raise ValueError("intersect: for an Occluder without passes")
        origins = self.to_local(origins)
        directions = np.asarray(directions, dtype=np.float32)
        k = len(origins)
        dist = np.broadcast_to(np.asarray(max_distance, dtype=np.float64) * self.scale, (k,))
        dist = np.ascontiguousarray(dist, dtype=np.float32)
        face = np.full(k, -1, dtype=np.int64)
        t = np.full(k, np.inf)
        bounds = [(s, min(s + CHUNK_RAYS, k)) for s in range(0, k, CHUNK_RAYS)]

        def work(span):
            s, e = span
            hit = self._scene.run(np.ascontiguousarray(origins[s:e]),
                                  np.ascontiguousarray(directions[s:e]), dists=dist[s:e],
                                  query="INTERSECT", output=1)
            prim = np.asarray(hit["primID"], dtype=np.int64)
            face[s:e] = prim
            t[s:e] = np.where(prim >= 0, np.asarray(hit["tfar"], dtype=np.float64) / self.scale, np.inf)

        _each_span(work, bounds, self.threads if threads is None else threads)
        return face, t

def _each_span(work, bounds: list, threads: int) -> None:
    """work(span) for every span, on `threads` threads (Embree releases the GIL)."""
    if threads <= 1 or len(bounds) <= 1:
        for span in bounds:
            work(span)
    else:
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(work, bounds))


def _scene(local: np.ndarray, faces: np.ndarray):
    """An Embree scene of the float32 local vertices and these faces."""
    scene = rtcs.EmbreeScene()
    # indexed (shared vertices): half the build time and memory of a triangle soup
    TriangleMesh(scene, np.ascontiguousarray(local), np.ascontiguousarray(faces, dtype=np.int32))
    return scene


def bounding_diagonal(vertices: np.ndarray) -> float:
    """The length of the bounding box's diagonal (1 for a mesh of one point): the scale of the
    self-intersection offsets."""
    vertices = np.asarray(vertices, dtype=np.float64)
    return float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0))) or 1.0


def origin_offset(vertices: np.ndarray) -> float:
    """How far `Occluder.offset_origins` moves a point: ORIGIN_OFFSET × the diagonal."""
    return ORIGIN_OFFSET * bounding_diagonal(vertices)
