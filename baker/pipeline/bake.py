"""The whole bake: mesh file → bundle (README.md, "How it works").

load (baker.meshes.load) → UVs (baker.uvs.atlas) → texel G-buffer (baker.texels.gbuffer) → V and B per covered
texel, in tiles traced here or on a Dask cluster and kept as they finish (baker.rays.tiles,
baker.rays.cluster) → chart-aware blur and gutter fill (baker.texels.filtering) → bundle (baker.bundle).

Memory: after rasterising, the bake holds per covered texel its inputs (the G-buffer's texel
views) and float32 results (V, B; int32 rays); the only full-map arrays are the masks, the
float32 (R, R, 4) map the fill needs, and the (R, R) V, (R, R, 3) B and rays maps returned.

Length: about 400 lines, because the bake is one sequence of stages over the same arrays;
a --from bake's own steps are baker.pipeline.projection's.
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import __version__
from ..rays import tiles
from . import projection
from ..uvs.atlas import ensure_uvs
from ..bundle.write import check_output_folder, write_bundle
from ..rays.checkpoint import Checkpoint, checkpoint_folder
from .costs import (ATLAS_SECONDS_PER_TRIANGLE, FILTER_SECONDS_PER_TEXEL, LOAD_SECONDS_PER_TRIANGLE,
                    RASTER_SECONDS_PER_TEXEL, WRITE_SECONDS_PER_TEXEL, estimate_bake, guess_triangles)
from ..common.errors import UserError
from ..texels.filtering import chart_blur, pull_push_fill
from ..texels.rasterizer import rasterize
from ..texels.normal_map import load_normal_map, mapped_geometry
from ..gltf.sides import double_sided_faces
from ..gltf.materials import cutouts
from ..meshes.mesh import Mesh, to_trimesh
from ..meshes.load import load_mesh
from ..common.progress import enabled, info, Stage
from ..rays.tiles import LocalRunner, run_tiles, TileJob
from ..rays.passes import ray_passes
from ..rays.settings import check_option
from ..rays.visibility import RaySettings
from .settings import BAKE, BAKE_OPTIONS

KEEP_GBUFFER = 64 << 20             # bytes of G-buffer a finished bake keeps for the writer
RAYS_RANGE = (1, 65536)             # rays per texel a bake casts (RaySettings.rays)


@dataclass(frozen=True)
class BakeSettings:
    """Everything a bake depends on (the CLI fills it; tests build it directly).  The defaults,
    ranges and choices are baker.pipeline.settings.BAKE_OPTIONS' (the rays': RaySettings')."""

    resolution: int = BAKE["resolution"].default
    rays: RaySettings = field(default_factory=RaySettings)
    blur: float = BAKE["blur"].default
    uv: str = BAKE["uv"].default
    crease_angle: float = BAKE["crease_angle"].default
    padding: int = BAKE["padding"].default
    uv_set: int = BAKE["uv_set"].default          # the source's UV set (TEXCOORD_n) a kept-UV bake uses
    normal_convention: str = BAKE["normal_convention"].default   # green of bent_normals_tangent.*
    tangent_space: bool = BAKE["tangent_space"].default   # bent_normals_tangent.*, mesh.glb's TANGENT
    ignore_normal_map: bool = BAKE["ignore_normal_map"].default   # the asset's normalTexture unused
    ray_distance: str = BAKE["ray_distance"].default      # --from bakes (pipeline.projection)
    ray_distance_unit: str = BAKE["ray_distance_unit"].default
    match_by_name: bool = BAKE["match_by_name"].default
    low_occludes: bool = BAKE["low_occludes"].default

    def validate(self) -> None:
        """UserError (naming the `vismap bake` flag) for any value out of range or not finite."""
        check_option(BAKE["resolution"], self.resolution)
        lo, hi = RAYS_RANGE
        if not lo <= self.rays.rays <= hi:
            raise UserError(f"ray count {self.rays.rays} out of range [{lo}, {hi}]")
        self.rays.validate()
        r = self.rays
        if r.adaptive and not r.batch <= r.rays:
            raise UserError(f"batch {r.batch} must be between 1 and the ray count {r.rays}")
        for option in BAKE_OPTIONS:
            if option.field != "resolution":      # checked first, above
                check_option(option, getattr(self, option.field))
        projection.parse_ray_distance(self.ray_distance)


@dataclass
class BakeResult:
    """A finished bake before writing: maps (R, R[, 3]) row 0 at the top, and statistics."""

    visibility: np.ndarray
    bent: np.ndarray
    coverage: np.ndarray
    rays_per_texel: np.ndarray  # (R, R) int32, 0 outside the surface
    meta: dict
    baked: tuple[Mesh, str]     # (baker.meshes.mesh.Mesh as baked, uv_source): `prepared` for re-bakes
    gbuffer: object = None      # the bake's G-buffer, kept for the writer when small (KEEP_GBUFFER)
    projection: np.ndarray | None = None   # --from: (R, R) float32, 1 projected, 0 LOW's own
    normal: np.ndarray | None = None       # --from: (R, R, 3) float32 HIGH's normal, object space
    _trimesh: object = field(default=None, repr=False)

    @property
    def mesh(self):
        """The baked mesh as a trimesh.Trimesh with its UVs (built on first use: trimesh's
        import is a second the bake itself does not need)."""
        if self._trimesh is None:
            self._trimesh = to_trimesh(self.baked[0])
        return self._trimesh


def prepare_mesh(mesh_path: str | Path, settings: BakeSettings, quiet: bool = True) -> tuple[Mesh, str]:
    """The mesh as it will be baked, and where its UVs came from ("mesh" or "xatlas")."""
    guess = guess_triangles(mesh_path)
    with Stage("loading", guess * LOAD_SECONDS_PER_TRIANGLE, enabled(quiet)):
        mesh = load_mesh(mesh_path, crease_angle=settings.crease_angle, uv_set=settings.uv_set)
    estimate_bake(len(mesh.faces), settings).check(str(mesh_path))
    with Stage("atlas", len(mesh.faces) * ATLAS_SECONDS_PER_TRIANGLE
               if settings.uv == "atlas" or (settings.uv == "auto" and mesh.uvs is None) else None,
               enabled(quiet)):
        mesh, uv_source = ensure_uvs(mesh, settings.uv, settings.resolution, settings.padding,
                                     report=lambda line: info(line, quiet))
    # mesh.glb stores float32: bake exactly what the bundle will hold, so that re-rasterising
    # the bundle's mesh (baker.shading.shade, the viewer's tests) finds the very same texels
    mesh = replace(mesh, vertices=_f32(mesh.vertices), normals=_f32(mesh.normals), uvs=_f32(mesh.uvs))
    return mesh, uv_source


def bake_mesh(mesh_path: str | Path, settings: BakeSettings, quiet: bool = True,
              prepared: tuple[Mesh, str] | None = None, runner=None,
              checkpoint: Checkpoint | None = None, tile_texels: int | None = None,
              on_tile=None, high: str | Path | None = None, cage: str | Path | None = None) -> BakeResult:
    """Run the bake of one mesh file in memory (no files written).

    `prepared`: the (mesh, uv_source) of an earlier `prepare_mesh` or BakeResult with the
    same resolution and UV settings, to skip loading and the atlas (benchmarks re-bake).
    The ray stage runs in tiles (baker.rays.tiles): `runner` traces them (default: a LocalRunner on
    `settings.rays.threads`; baker.rays.cluster.DaskRunner for a cluster), `checkpoint` keeps the
    finished ones and gives back those of an interrupted bake, `tile_texels` overrides the
    tile size (the maps do not depend on it), on_tile(i) is called as tile i finishes.
    high: bake onto the mesh from this HIGH mesh file (cage: its cage), baker.pipeline.projection.
    """
    settings.validate()
    t_start = time.perf_counter()
    if prepared is None:
        # before any work, a guess (triangles from the file's size, texels from the resolution)
        # refuses what cannot fit; it is shown only then: the estimate shown is the exact one,
        # made once the mesh is loaded and rasterised
        first = estimate_bake(guess_triangles(mesh_path), settings, triangles_exact=False,
                              high_triangles=guess_triangles(high) if high else 0)
        try:
            first.check(str(mesh_path))
        except UserError:
            info(first.line(), quiet)
            raise
    mesh, uv_source = prepared if prepared is not None else prepare_mesh(mesh_path, settings, quiet)
    info(f"{mesh.name}: {len(mesh.faces)} triangles, UVs from {uv_source}"
         + (f", {mesh.skipped_degenerate} degenerate faces skipped" if mesh.skipped_degenerate else ""),
         quiet)
    res = settings.resolution
    with Stage("rasterising", res * res * RASTER_SECONDS_PER_TEXEL, enabled(quiet)):
        gbuf = rasterize(mesh, res)
    texels = gbuf.texels
    if texels.size == 0:
        raise UserError(f"{mesh_path}: the mesh covers no texel at resolution {res}")
    high_mesh, cage_mesh = (None, None) if high is None else projection.load_inputs(
        high, cage, mesh, settings.crease_angle, quiet, guess_triangles(high) * LOAD_SECONDS_PER_TRIANGLE)
    exact = estimate_bake(len(mesh.faces), settings, texels=texels.size,
                          high_triangles=len(high_mesh.faces) if high else 0)
    info(exact.line(), quiet)
    exact.check(str(mesh_path))
    # from here on only the covered texels' values (and the full-map masks the filters need);
    # their surface is interpolated a tile at a time (GBuffer.geometry)
    from ..rays.raytrace import origin_offset    # Embree: imported once the work starts

    # ray origins kept an origin offset inside their triangles (GBuffer.geometry's inset)
    normal_map = None if settings.ignore_normal_map else load_normal_map(mesh)
    geometry = mapped_geometry(gbuf, normal_map, origin_offset(mesh.vertices))   # + normal map
    two_sided_faces = double_sided_faces(mesh)      # traced on both sides, the more open kept
    passes = ray_passes(cutouts(mesh), two_sided_faces, settings.rays.ignore_backfaces,
                        len(mesh.faces), report=lambda line: info(line, quiet))  # cut-outs, backs
    job = TileJob(mesh.vertices, mesh.faces, texels, geometry, settings.rays, res * res,
                  tile_texels or tiles.tile_texels(settings.rays.rays),
                  key_arrays=(("normals", mesh.normals), ("uvs", mesh.uvs),
                              *(normal_map.key_arrays() if normal_map else ())),
                  two_sided=None if two_sided_faces is None else two_sided_faces[gbuf.texel_face],
                  passes=passes)
    valid = gbuf.valid
    chart = gbuf.chart if settings.blur > 0 else None
    # the writer's tangent frames need the same triangles and points: a small G-buffer is kept
    # whole; a big one, when tangent maps are asked for, as GBuffer.for_frames (24 bytes a
    # texel, made once the ray stage no longer needs the float64 barycentrics)
    kept = gbuf if gbuf.nbytes <= KEEP_GBUFFER else None
    for_frames = gbuf if kept is None and settings.tangent_space else None
    projected = None if high is None else projection.project_bake(
        gbuf, (high_mesh, high), (cage_mesh, cage), settings.ray_distance, settings.ray_distance_unit,
        settings.rays.threads, quiet, settings.match_by_name, settings.low_occludes)
    del gbuf                                  # held on through job.geometry, until the fill
    runner = runner if runner is not None else LocalRunner(settings.rays.threads)
    if projected is None:
        outcome, tile_count = run_tiles(job, runner, checkpoint, enabled(quiet), on_tile), job.tiles
    else:
        outcome, tile_count = projected.run_tiles(
            job, runner, checkpoint, enabled(quiet), on_tile, two_sided_high=double_sided_faces(high_mesh),
            low_normal_map=normal_map, high_cutouts=cutouts(high_mesh),
            ignore_backfaces=settings.rays.ignore_backfaces)
    point = outcome.point
    sides = _two_sided_record(job, point) if projected is None else None
    if sides:
        info(f"{sides['texels']} texels of double-sided surfaces traced on both sides, the more "
             f"open side kept: the back on {sides['back_kept']} "
             f"({100 * sides['back_kept'] / sides['texels']:.1f} %)", quiet)
    if settings.blur <= 0:
        # without blur the fill keeps every covered texel's unit B, so no shading normal is
        # needed again: the G-buffer goes before the full-map stage
        job.geometry = None
        if for_frames is not None:
            kept, for_frames = for_frames.for_frames(), None
    visibility, bent = _filled_maps(point, job, valid, chart, settings.blur, quiet)
    if for_frames is not None:
        kept, for_frames = for_frames.for_frames(), None
    rays = np.zeros(res * res, dtype=np.int32)
    rays[texels] = point.rays
    rays_cast = int(point.rays.sum(dtype=np.int64))
    seconds = outcome.seconds
    where = runner.describe()
    meta = {
        "vismap_version": __version__,
        "mesh": str(Path(mesh_path).name),
        "mesh_sha256": mesh.source_sha256,
        "triangles": int(len(mesh.faces)),
        "degenerate_faces_skipped": int(mesh.skipped_degenerate),
        "uv_source": uv_source,
        "resolution": res,
        "rays": settings.rays.rays,
        "weighting": settings.rays.weighting,
        "adaptive": settings.rays.adaptive,
        "adaptive_rule": settings.rays.rule if settings.rays.adaptive else None,
        "ao_only": settings.rays.ao_only,
        "seed": settings.rays.seed,
        "blur": settings.blur,
        "max_distance": settings.rays.max_distance,
        "threads": where["threads"],
        "runner": where,
        "tiles": {"count": tile_count, "texels_per_tile": job.tile_size,
                  "traced": outcome.traced, "resumed": outcome.resumed},
        "settings": _settings_record(settings, projected is not None),
        "texels": int(texels.size),
        "rays_cast": rays_cast,
        "seconds": round(seconds, 4),
        # the rate of this run's own rays (a resumed bake traced only some of them)
        "rays_per_second": round(outcome.rays_traced / max(seconds, 1e-9), 1),
        "rays_per_texel": _distribution(point.rays),
    }
    if sides:
        meta["double_sided"] = sides
    meta["normal_map"] = normal_map is not None          # the asset's normalTexture baked with
    if passes is not None and passes.cutoff is not None:
        meta["cutout_faces"] = int(np.count_nonzero(passes.cutoff > 0))
    maps = {} if projected is None else projected.maps()     # and bake.json's "projection"
    if projected is not None:
        meta["projection"] = projected.record
    meta["total_seconds"] = round(time.perf_counter() - t_start, 4)
    return BakeResult(visibility, bent, valid, rays.reshape(res, res), meta, (mesh, uv_source),
                      kept, **maps)


def _two_sided_record(job: TileJob, point) -> dict | None:
    """{"texels", "back_kept"} of the bake's double-sided texels (None without any): the back
    side was kept where B points below the front's shading normal (the front's B never does),
    found a tile at a time."""
    if job.two_sided is None:
        return None
    back = 0
    for i in range(job.tiles):
        s = job.span(i)
        mask = job.two_sided[s]
        if mask.any():
            normal = job.geometry(s.start, s.stop, positions=False)[1][mask]
            back += int((np.einsum("ij,ij->i", point.bent[s][mask], normal) < 0).sum())
    return {"texels": int(job.two_sided.sum()), "back_kept": back}


def _filled_maps(point, job: TileJob, valid: np.ndarray, chart: np.ndarray | None, blur: float,
                 quiet: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The (R, R) V and (R, R, 3) unit B maps, float32: the covered texels' values, blurred
    within charts (blur > 0), the gutters filled (pull-push), B renormalised.  A zero mean
    (opposite directions cancelled by blur or fill) falls back to the texel's shading normal
    on the surface, +Y in the gutters."""
    res, texels = valid.shape[0], job.texels
    values = np.zeros((res * res, 4), dtype=np.float32)   # the fill works on the full map
    values[texels, 0] = point.visibility
    values[texels, 1:] = point.bent
    point.visibility = point.bent = None      # in `values` now: not held twice through the fill
    values = values.reshape(res, res, 4)
    with Stage("filtering", res * res * FILTER_SECONDS_PER_TEXEL, enabled(quiet)):
        if blur > 0:
            values = chart_blur(values, chart, blur)
        values = pull_push_fill(values, valid, out=values)
    visibility = np.ascontiguousarray(values[..., 0], dtype=np.float32)
    bent = np.ascontiguousarray(values[..., 1:], dtype=np.float32).reshape(-1, 3)
    del values
    length = np.sqrt(np.einsum("ij,ij->i", bent, bent))
    zero = length <= 1e-9
    bent /= np.where(zero, np.float32(1), length)[:, None]
    bent[zero] = (0.0, 1.0, 0.0)
    on_surface = np.flatnonzero(zero[texels])        # rare: the shading normal, tile by tile
    if on_surface.size and job.geometry is None:     # cannot happen without blur (see bake_mesh)
        raise AssertionError("a covered texel lost its bent normal in the gutter fill")
    for i in np.unique(on_surface // job.tile_size):
        s = job.span(int(i))
        local = on_surface[(on_surface >= s.start) & (on_surface < s.stop)]
        bent[texels[local]] = job.geometry(s.start, s.stop)[1][local - s.start]
    return visibility, bent.reshape(res, res, 3)


def _f32(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def _settings_record(settings: BakeSettings, projected: bool = False) -> dict:
    record = asdict(settings)
    record["rays"].pop("threads", None)  # does not change the result
    if not projected:                    # the projection's own settings: --from bakes only
        for key in ("ray_distance", "ray_distance_unit", "match_by_name", "low_occludes"):
            record.pop(key)
    return record


def _distribution(rays: np.ndarray) -> dict:
    """Summary of rays spent per texel: min, percentiles, mean, max and a histogram."""
    q = np.percentile(rays, [10, 50, 90])
    values, counts = np.unique(rays, return_counts=True)
    return {"min": int(rays.min()), "p10": float(q[0]), "median": float(q[1]), "p90": float(q[2]),
            "mean": round(float(rays.mean()), 3), "max": int(rays.max()),
            "histogram": {str(int(v)): int(c) for v, c in zip(values, counts)}}


def write_result(out: Path, result: BakeResult, settings: BakeSettings, force: bool = False,
                 quiet: bool = True) -> Path:
    """Write a finished bake as the bundle `out` (the source asset kept, tangent-space maps in
    the settings' normal convention); what the glTF writer says is shown unless quiet."""
    with Stage("writing", settings.resolution ** 2 * WRITE_SECONDS_PER_TEXEL, enabled(quiet)):
        return write_bundle(out, None, result.visibility, result.bent, result.coverage,
                            result.meta, force=force, asset=result.baked[0],
                            normal_convention=settings.normal_convention if settings.tangent_space
                            else None,
                            report=lambda line: info(line, quiet), gbuffer=result.gbuffer,
                            projection=result.projection, normal=result.normal)


def default_output(mesh_path: str | Path) -> Path:
    """`<mesh stem>.vm/` beside the mesh."""
    mesh_path = Path(mesh_path)
    return mesh_path.with_name(mesh_path.stem + ".vm")


def bake_file(mesh_path: str | Path, out: str | Path | None = None, settings: BakeSettings | None = None,
              force: bool = False, quiet: bool = True, runner=None, resume: bool = True,
              tile_texels: int | None = None, high: str | Path | None = None,
              cage: str | Path | None = None, **ray_options) -> Path:
    """Bake `mesh_path` into a bundle at `out` (default `<stem>.vm/` beside it); returns its path.

    Convenience for callers: `bake_file(path, out, resolution=400, rays=100)` — keywords that
    are BakeSettings fields (resolution, blur, uv, ...) go to it, the rest (rays, weighting,
    seed, ...) to RaySettings; their defaults are `vismap bake`'s, so both make the same bundle.
    runner: where the tiles are traced (bake_mesh).  The finished tiles are kept in
    `.NAME.partial/` beside `out` (baker.rays.tiles) while the bake runs; an interrupted bake of the
    same output with the same settings goes on from them (resume=False: they are discarded
    first); a finished bake removes them.  high, cage: a --from bake (bake_mesh).
    """
    if settings is None:
        top = {k: ray_options.pop(k) for k in list(ray_options) if k in BAKE}
        settings = BakeSettings(rays=RaySettings(**ray_options), **top)
    out = Path(out) if out is not None else default_output(mesh_path)
    check_output_folder(out, force)
    checkpoint = Checkpoint(checkpoint_folder(out), report=lambda line: info(line, quiet))
    if not resume:
        checkpoint.remove()
    try:
        result = bake_mesh(mesh_path, settings, quiet=quiet, runner=runner, checkpoint=checkpoint,
                           tile_texels=tile_texels, high=high, cage=cage)
        result.rays_per_texel = None          # not written: not held through the write
        write_result(out, result, settings, force=force, quiet=quiet)
        checkpoint.remove()
    except KeyboardInterrupt:
        if checkpoint.active and checkpoint.kept:
            print(f"kept {checkpoint.kept} finished tiles in {checkpoint.folder}; the same command "
                  "goes on from them", file=sys.stderr, flush=True)
        raise
    finally:
        checkpoint.close()
    return out
