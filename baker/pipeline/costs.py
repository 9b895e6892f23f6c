"""What a bake will cost, said before the work: rays, time and peak memory
from measured rates of this code, and the refusal of what cannot fit in memory or exceeds the
ray budget (one line, exit 2 in the CLI).  baker.pipeline.bake calls `estimate_bake(...).check()` before
loading (triangles guessed from the file's size), after loading (exact triangles) and after
rasterising (exact texels, so exact rays).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from ..common.errors import UserError
from ..common.progress import duration

# --- what a bake costs: measured constants (estimate_bake's docstring says how) ---------------
BYTES_PER_TRIANGLE = 1100
# a --from bake's HIGH mesh: loaded and traced only (no UVs, atlas, tangents or glTF write):
# `vismap bench --only from` and the height grids in estimate_bake's docstring: 114 / 253 /
# 626 MB above LOW alone for 0.3 / 1 / 3 M HIGH triangles, so a part of its own and ~200 B each
HIGH_FIXED_BYTES = 70 << 20
HIGH_BYTES_PER_TRIANGLE = 200
BYTES_PER_TEXEL = 84
# --transfer: the tiles' (k, 25) float32 results (100 B a covered texel), the (R, R, 25)
# float32 map the fill works on (100 B a texel of R²) and its half-float copy written (50 B):
# from the arrays' sizes, not measured
TRANSFER_BYTES_PER_TEXEL = 250
# the UV overlap test of a mesh's own UVs (baker.uvs.plan._overlap_count): each worker holds one
# block's triangle-texel pairs, at most OVERLAP_CHUNK_PAIRS of them worked on at once (its
# float64 (n, 3) edge-distance temporaries and int64 pair indices: 80-100 B a pair measured,
# more where the threads overlap: 120)
OVERLAP_BYTES_PER_PAIR = 120
OVERLAP_CHUNK_PAIRS = 1 << 20
FIXED_BYTES = 200 << 20
LOAD_SECONDS_PER_TRIANGLE = 3e-6
RASTER_SECONDS_PER_TEXEL = 0.3e-6
FILTER_SECONDS_PER_TEXEL = 0.1e-6
RAYS_PER_SECOND_PER_THREAD = 17e6
ATLAS_SECONDS_PER_TRIANGLE = 40e-6
WRITE_SECONDS_PER_TEXEL = 1.2e-6
COVERAGE_GUESS = 0.6          # share of the map's texels a typical atlas covers (before rasterising)
# bytes of file per triangle by format, for the triangle count before loading: binary STL is
# exact (50); the others vary with what the file holds (measured: GLB 22 B for positions, UVs and
# indices, 101 B unindexed with normals; OBJ 73 B for a grid with UVs), so the middle is taken
# and the estimate says "about"; the exact count follows the load
FILE_BYTES_PER_TRIANGLE = {".stl": 50, ".obj": 90, ".ply": 30, ".off": 45, ".glb": 60, ".gltf": 80}
MEMORY_ENV = "VISMAP_MEMORY_LIMIT"   # bytes (suffix K, M, G allowed): overrides the free memory
MAX_RAYS_ENV = "VISMAP_MAX_RAYS"     # most rays one bake may cast (default MAX_RAYS)
MAX_RAYS = 10 ** 11                  # ≥ 49 min at the fastest measured rate on 2 cores, ~3 h on the face mask


def _parse_bytes(text: str, name: str) -> int:
    t = text.strip().upper().rstrip("B")
    scale = 1
    if t and t[-1] in "KMGT":
        scale = 1 << (10 * ("KMGT".index(t[-1]) + 1))
        t = t[:-1]
    try:
        value = float(t) * scale
    except ValueError:
        raise UserError(f"{name}={text!r} is not a number of bytes (e.g. 2G)") from None
    if not math.isfinite(value) or value <= 0:
        raise UserError(f"{name}={text!r} must be a positive number of bytes")
    return int(value)


def available_memory() -> int:
    """Bytes a bake may use: $VISMAP_MEMORY_LIMIT if set, else the memory available now
    (psutil when installed, else /proc/meminfo's MemAvailable, else SC_AVPHYS_PAGES)."""
    text = os.environ.get(MEMORY_ENV)
    if text:
        return _parse_bytes(text, MEMORY_ENV)
    try:
        import psutil
        return int(psutil.virtual_memory().available)
    except ImportError:
        pass
    found = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    found = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    if found is None:
        try:
            found = int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            found = 1 << 62     # unknown: do not refuse
    return min(found, _cgroup_room())


def _cgroup_room() -> int:
    """Bytes left under this process's cgroup (v2) memory limit; unlimited when none."""
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
        return max(int(limit) - used, 0) if limit != "max" else 1 << 62
    except (OSError, ValueError):
        return 1 << 62


def max_rays() -> int:
    text = os.environ.get(MAX_RAYS_ENV)
    if not text:
        return MAX_RAYS
    try:
        value = float(text)
    except ValueError:
        raise UserError(f"{MAX_RAYS_ENV}={text!r} is not a number") from None
    if not math.isfinite(value) or value < 1:
        raise UserError(f"{MAX_RAYS_ENV}={text!r} must be at least 1")
    return int(value)


def _gb(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.0f} MB"


@dataclass(frozen=True)
class BakeEstimate:
    """What a bake will cost: from the constants above (see their measurement)."""

    triangles: int
    triangles_exact: bool
    texels: int
    texels_exact: bool
    rays: int                 # texels × rays per texel (the cap when adaptive)
    resolution: int
    peak_bytes: int
    available_bytes: int
    threads: int
    adaptive: bool = False
    high_triangles: int = 0   # of `triangles`, a --from bake's HIGH mesh's

    @property
    def trace_seconds(self) -> float:
        return self.rays / (RAYS_PER_SECOND_PER_THREAD * max(self.threads, 1))

    @property
    def load_seconds(self) -> float:
        return self.triangles * LOAD_SECONDS_PER_TRIANGLE

    @property
    def seconds(self) -> float:
        """Load, rasterise, trace, filter and write (not the atlas: xatlas runs only for a mesh
        without usable UVs, and its time depends on the surface)."""
        per_texel = RASTER_SECONDS_PER_TEXEL + FILTER_SECONDS_PER_TEXEL + WRITE_SECONDS_PER_TEXEL
        return self.load_seconds + self.resolution ** 2 * per_texel + self.trace_seconds

    def line(self) -> str:
        tri = f"{self.triangles:,}" if self.triangles_exact else f"about {self.triangles:,}"
        tex = f"{self.texels:,}" if self.texels_exact else f"about {self.texels:,}"
        return (f"estimate: {tri} triangles, {tex} texels, {self.rays:,} rays "
                f"(at least {duration(self.trace_seconds)} at {RAYS_PER_SECOND_PER_THREAD * self.threads / 1e6:.0f} M rays/s; "
                f"the bake at least {duration(self.seconds)}), "
                f"peak memory about {_gb(self.peak_bytes)} of {_gb(self.available_bytes)} available")

    def check(self, where: str) -> None:
        """UserError (one line, with the numbers) when the bake cannot fit in memory or
        exceeds the ray budget (both said when both)."""
        problems = []
        if self.peak_bytes > self.available_bytes:
            overlap = overlap_bytes(self.triangles - self.high_triangles, self.resolution)
            texel_bytes = BYTES_PER_TEXEL * self.resolution ** 2
            problems.append(
                f"this bake needs about {_gb(self.peak_bytes)} of memory "
                f"({'' if self.triangles_exact else 'about '}{self.triangles - self.high_triangles:,} "
                f"triangles × {BYTES_PER_TRIANGLE} B + "
                + (f"{self.high_triangles:,} HIGH triangles × {HIGH_BYTES_PER_TRIANGLE} B + "
                   f"{_gb(HIGH_FIXED_BYTES)} + " if self.high_triangles else "")
                + f"{self.resolution}² texels × {BYTES_PER_TEXEL} B"
                + (f" (the UV overlap test's {_gb(overlap)} instead)" if overlap > texel_bytes else "")
                + ") but "
                f"{_gb(self.available_bytes)} is available (${MEMORY_ENV} overrides it)")
        limit = max_rays()
        if self.rays > limit:
            problems.append(
                f"{'' if self.texels_exact else 'about '}{self.texels:,} texels × "
                f"{self.rays // max(self.texels, 1):,} rays = {self.rays:.2g} rays, at least "
                f"{duration(self.trace_seconds)} at {RAYS_PER_SECOND_PER_THREAD * self.threads / 1e6:.0f} "
                f"M rays/s, beyond the limit of {limit:.2g} (${MAX_RAYS_ENV} raises it)")
        if problems:
            advice = "lower --resolution" + (" or simplify the mesh" if self.peak_bytes > self.available_bytes
                                             else " or --rays" + ("" if self.adaptive else ", or use --adaptive"))
            raise UserError(f"{where}: " + "; and ".join(problems) + f"; {advice}")


def guess_triangles(mesh_path: str | Path) -> int:
    """Triangles in a mesh file before loading it: for glTF, the count its JSON declares for the
    default scene (`declared_triangles`: instancing counted), else its size over
    FILE_BYTES_PER_TRIANGLE."""
    path = Path(mesh_path)
    try:
        size = path.stat().st_size
    except OSError:
        return 0
    if path.suffix.lower() in (".glb", ".gltf"):
        declared = declared_triangles(path)
        if declared is not None:
            return max(1, declared)
    return max(1, int(size / FILE_BYTES_PER_TRIANGLE.get(path.suffix.lower(), 30)))


def _glb_json(path: Path):
    """The JSON document of a .gltf or a GLB (its first chunk only: no buffer is read), or None."""
    import json

    with open(path, "rb") as fh:
        head = fh.read(20)
        if head[:4] == b"glTF":
            length = int.from_bytes(head[12:16], "little")
            if head[16:20] != b"JSON" or length > path.stat().st_size:
                return None
            text = fh.read(length)
        else:
            text = head + fh.read()
    return json.loads(text)


def declared_triangles(path: Path) -> int | None:
    """Triangles the glTF's default scene expands to, from its JSON alone (nothing expanded):
    Σ over the scene's nodes (as baker.gltf.source walks them: `scene`, else scene 0, else the
    root nodes) of their mesh's triangles, a primitive's being its indices' (else POSITION's)
    accessor count / 3, or count − 2 for strips and fans.  So 10 k nodes instancing one mesh
    count 10 k times its triangles.  None: a document this cannot read (the loader says why)."""
    try:
        doc = _glb_json(path)
        nodes, meshes = doc.get("nodes", []), doc.get("meshes", [])
        accessors = doc.get("accessors", [])
        per_mesh = []
        for mesh in meshes:
            total = 0
            for prim in mesh.get("primitives", []):
                key = prim.get("indices", prim.get("attributes", {}).get("POSITION"))
                count = max(int(accessors[key]["count"]), 0) if isinstance(key, int) else 0
                mode = prim.get("mode", 4)
                total += count // 3 if mode == 4 else max(count - 2, 0) if mode in (5, 6) else 0
            per_mesh.append(total)
        scenes = doc.get("scenes", [])
        if scenes:
            roots = list(scenes[int(doc.get("scene", 0))].get("nodes", []))
        else:
            children = {c for n in nodes for c in n.get("children", [])}
            roots = [i for i in range(len(nodes)) if i not in children]
        total, seen, stack = 0, set(), roots
        while stack:
            i = int(stack.pop())
            if i in seen:
                continue                     # a cycle or a shared child: the loader refuses it
            seen.add(i)
            if "mesh" in nodes[i]:
                total += per_mesh[int(nodes[i]["mesh"])]
            stack.extend(nodes[i].get("children", []))
        return total
    except (OSError, ValueError, TypeError, KeyError, IndexError, AttributeError, RecursionError):
        return None


def overlap_bytes(triangles: int, resolution: int) -> int:
    """Peak bytes of the UV overlap test over its workers: each block of a worker holds the
    pairs of its triangles and the overlap grid's texel centres, at most the grid's cells × the
    block's share of the triangles (every cell covered: an upper bound), worked on in chunks of
    OVERLAP_CHUNK_PAIRS."""
    from ..common.parallel import WORKERS
    from ..uvs.plan import _OVERLAP_BLOCK, overlap_resolution

    if triangles <= 0:
        return 0
    cells = overlap_resolution(triangles, resolution) ** 2
    pairs = min(cells * min(1.0, _OVERLAP_BLOCK / triangles), OVERLAP_CHUNK_PAIRS)
    workers = min(WORKERS, -(-triangles // _OVERLAP_BLOCK))
    return int(OVERLAP_BYTES_PER_PAIR * pairs * workers)


def estimate_bake(triangles: int, settings, texels: int | None = None,
                  triangles_exact: bool = True, high_triangles: int = 0) -> BakeEstimate:
    """Cost of a bake of `triangles` at `settings` (baker.pipeline.bake.BakeSettings); texels: the covered
    count once rasterised
    (None: resolution² × COVERAGE_GUESS).  high_triangles: a --from bake's HIGH mesh, counted
    in the triangles said and at HIGH_BYTES_PER_TRIANGLE in the memory.

    Peak memory = FIXED_BYTES + BYTES_PER_TRIANGLE · triangles + max(BYTES_PER_TEXEL ·
    resolution², overlap_bytes) [+ HIGH_FIXED_BYTES + HIGH_BYTES_PER_TRIANGLE · high_triangles];
    trace time ≥ rays / (RAYS_PER_SECOND_PER_THREAD · threads).  The constants:

    Memory measured last (VmHWM of a fresh process per bake_file, height grids with their own
    UVs, 2 threads; `vismap bench --only from` and docs/benchmarks.md#high-to-low): a 10 k-triangle
    LOW at 256² / 512² / 1024² / 2048² / 4096² peaked at 152 / 167 / 267 / 491 / 1,494 MB (the
    same at 4 and 64 rays), 71–80 B per texel of R² above 1024² over ~190 MB, hence 84 and
    200 MB; 100 k triangles at 1024² peaked at 447–491 MB in the UV overlap test (overlap_bytes),
    300 k at 512² at 509–544 MB and 1 M at 400² at 1,243 MB (~1.1 KB a triangle); 0.3 / 1 / 3 M
    HIGH triangles onto the 10 k LOW at 1024² at 381 / 520 / 893 MB.  The estimate is 6–28 % above
    each (58 % at 256²); the older terms below were 14 % under at 4096² and 50 % over at 1024².

    Earlier, by `vismap bench --only big` (the VmHWM of a fresh process per
    bake): a 4096² × 64 bake of the sphere over a plane (14.6 M covered texels) peaks at 931 MB
    object space only and 1,133 MB with the tangent-space maps (the default): ~50–60 B per
    texel of R² over FIXED_BYTES, hence 56 (8192² × 4: 3.2 GB and 4.3 GB); a 1 M-triangle grid
    with its own UVs at 400² peaks at 1,289 MB with the tangent maps (MikkTSpace's per-corner
    arrays), 973 MB without: ~1 KB per triangle.  The new readers load a PLY at ~1.2 µs and an OBJ with UVs at ~2.7 µs per
    triangle (3 µs taken); the span rasteriser takes ~0.25 µs and the float32 fill ~0.08 µs per
    texel of R² (C's measurements); the write, tangent maps included, ~1.2 µs per texel at
    4096² (0.5 µs object space only).  The figures below are older measurements of the loader
    and the maps (docs/design-notes.md has both), kept for how they were made.

    Measured on this code (Python 3.11, numpy 2, trimesh 4, embreex; 2 cores, x86-64, 23 GB) with
    resource.getrusage(RUSAGE_SELF).ru_maxrss: a fresh process imports vismap, notes its RSS, runs
    one bake_mesh (--uv keep: the xatlas child, a process of its own, is not counted) and reports
    its peak minus that RSS.
    * Triangles: UV'd grid planes as OBJ and GLB, resolution 16, 1 ray.  80 k / 320 k / 1.28 M
      triangles peaked at 401 / 628 / 1502 MB (OBJ) and 387 / 617 / 1516 MB (GLB): a slope of
      910–940 B per triangle (the loader dominates: trimesh's parse, weld, crease normals, the
      float32 copies; ~1 KB at 10 M) and an intercept of ~300 MB (lazy imports,
      embree's scene).  Loading took 1.5 / 5.5 / 18.7 s (OBJ), 1.4 / 3.9 / 13.4 s (GLB).
    * Texels: a 5 k-triangle plane covering the whole map, 1 ray, resolutions 256 / 512 / 1024 /
      2048: peaks 87 / 192 / 464 / 1328 MB, slopes 544 (256→512), 355 (512→1024) and 281
      (1024→2048) B per texel of R² (the G-buffer's float64 maps, the rasteriser's per-texel
      arrays, the filter's and the result's copies); 2048² took 16.7 s, 5.0 s of it tracing.
      Timed alone at 2048² on an xatlas'd icosphere of 20 k triangles: rasterize 5.2 s
      (~1.2 µs per texel; it covered 57.5 % of the map, hence COVERAGE_GUESS 0.6),
      pull_push_fill 1.5 s (~0.36 µs per texel), chart_blur σ = 2 another 0.5 s.
    * Rays add no memory (512², 64 rays: 174 MB; the trace works in blocks of
      visibility.BLOCK_RAYS).  On an idle machine, 2 threads, 512², 64 rays: 34.7 and 34.0 M
      rays/s over the plane (rays escape at once: the cheapest scene), 22.5 M over
      sphere-over-plane (1024²), 10.0 M over the face mask.  RAYS_PER_SECOND_PER_THREAD is
      the fastest (17 M per thread), so the time said is a lower bound ("at least").
    * Atlas: load + xatlas of trimesh icospheres of 5 k and 20 k triangles (PLY, --uv atlas)
      took 0.27 and 1.14 s, ~40 µs per triangle beyond the load (a flat grid is far quicker:
      one chart).  Write: write_bundle of the 5 k-triangle plane at 1024² and 2048² took 0.38
      and 1.67 s, ~0.4 µs per texel.
    """
    res = settings.resolution
    exact = texels is not None
    texels = int(texels) if exact else int(res * res * COVERAGE_GUESS)
    # the texel stages and the overlap test of the mesh's UVs come one after the other: the larger
    peak = (FIXED_BYTES + BYTES_PER_TRIANGLE * int(triangles)
            + max(BYTES_PER_TEXEL * res * res, overlap_bytes(int(triangles), res)))
    if high_triangles:
        peak += HIGH_FIXED_BYTES + HIGH_BYTES_PER_TRIANGLE * int(high_triangles)
    if getattr(settings.rays, "transfer", False):
        peak += TRANSFER_BYTES_PER_TEXEL * res * res
    threads = settings.rays.threads or os.cpu_count() or 1
    return BakeEstimate(int(triangles) + int(high_triangles), triangles_exact, texels, exact,
                        texels * settings.rays.rays, res, int(peak), available_memory(), int(threads),
                        settings.rays.adaptive, int(high_triangles))
