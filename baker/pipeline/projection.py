"""High-poly onto low-poly (`vismap bake LOW --from HIGH`, docs/high-to-low.md): each covered
texel of LOW is projected onto HIGH's surface, and its V and B are baked there, about HIGH's
interpolated shading normal, with HIGH as the occluder.

* Projection (`project`): from LOW's point p with its interpolated unit normal n, a ray along
  +n up to FRONT and one along −n up to BACK (Embree's nearest hit, baker.rays.raytrace); the
  nearer hit wins.  With a cage (a mesh of LOW's faces, in LOW's order), one ray from the
  cage's point c (the same face and barycentrics) toward p, up to |p − c| + BACK: the first hit
  wins.  The hit is then found again in float64 on its triangle (the plane of the face met by
  the same ray, barycentrics clipped into it), so the projected point does not carry Embree's
  float32 rounding.
* The projected texels become a G-buffer of HIGH (baker.texels.gbuffer.GBuffer: LOW's texel
  indices, HIGH's faces and barycentrics): the ray stage bakes it as it bakes a mesh's own
  texels (baker.rays.tiles), with the same per-texel Halton offsets, so a projected texel's V and
  B are those of a bake of HIGH at that point.  Texels whose rays find no HIGH surface keep
  LOW's own result: a bake of LOW onto itself at those texels (traced without a checkpoint:
  they are the few a cage or distance misses).
* The normal map: HIGH's shading normal at the projected point (LOW's own normal where the ray
  missed), in object space; the writer turns it into LOW's tangent space (normal.png).
* By name (--match-by-name): LOW's glTF parts `X_low` are projected onto, and traced against,
  HIGH's `X_high` faces alone (a part of their own: its vertices and an occluder), so close
  parts bake as if exploded apart; LOW's other parts see all of HIGH.

Length: about 420 lines, because the projection, its parts by name, the tile jobs they become
and their records are one feature whose steps share the same arrays.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..common.errors import UserError
from ..meshes.mesh import Mesh
from ..texels.gbuffer import GBuffer
from ..rays.raytrace import Occluder, bounding_diagonal, origin_offset
from ..rays.tiles import TileJob, TileOutcome, run_tiles
from ..rays.passes import ray_passes
from ..rays.visibility import PointVisibility
from ..texels.normal_map import mapped_geometry
from .parts import low_parts, name_groups, submesh

PROJECT_CHUNK = 1 << 16                   # texels projected at once (bounded temporaries)
_PER_FACE = ("cutoff", "corner_alpha", "corner_uv", "texture")   # cutouts' per-face arrays


def parse_ray_distance(text) -> tuple[float, float]:
    """`--ray-distance FRONT[,BACK]` as (front, back), BACK = FRONT when not given; UserError
    (one line) for anything but one or two finite numbers ≥ 0, not both 0."""
    parts = str(text).split(",")
    try:
        if len(parts) > 2:
            raise ValueError
        values = [float(p) for p in parts]
    except ValueError:
        raise UserError(f"--ray-distance {text!r}: FRONT or FRONT,BACK, numbers ≥ 0") from None
    if not all(math.isfinite(v) and v >= 0 for v in values) or max(values) <= 0:
        raise UserError(f"--ray-distance {text!r}: FRONT or FRONT,BACK, finite numbers ≥ 0, "
                        "not both 0")
    return values[0], values[-1]


def distances(text, unit: str, low_vertices: np.ndarray) -> tuple[float, float]:
    """(front, back) in object units: `--ray-distance` times LOW's bounding-box diagonal
    (unit "diagonal"), or as given (unit "mesh")."""
    front, back = parse_ray_distance(text)
    scale = bounding_diagonal(low_vertices) if unit == "diagonal" else 1.0
    return front * scale, back * scale


def check_cage(cage: Mesh, low: Mesh, where: str) -> None:
    """UserError (one line) unless `cage` has LOW's topology: as many faces, and each cage
    vertex at corners where LOW has one point (LOW's vertices may be split where the cage's
    are not, by seams or the atlas, never the other way round)."""
    if len(cage.faces) != len(low.faces):
        raise UserError(f"{where}: the cage has {len(cage.faces):,} triangles, LOW has "
                        f"{len(low.faces):,}; a cage must have LOW's faces, in LOW's order")
    ids = np.asarray(cage.faces).reshape(-1)
    points = np.asarray(low.vertices)[np.asarray(low.faces)].reshape(-1, 3)
    _, first, inverse = np.unique(ids, return_index=True, return_inverse=True)
    spread = np.abs(points - points[first][inverse.reshape(-1)]).max() if len(ids) else 0.0
    if spread > 1e-6 * bounding_diagonal(low.vertices):
        raise UserError(f"{where}: the cage's faces are not LOW's (one cage vertex stands for "
                        "different LOW points); a cage must have LOW's faces, in LOW's order")


@dataclass(eq=False)
class Part:
    """The LOW texels projected onto one HIGH mesh (all of HIGH, or by name one part of it):
    `rows`, their positions in LOW's texel order (ascending), and `surface`, the G-buffer of
    `mesh` at them (LOW's texel indices, the mesh's faces and barycentrics); `faces`: the
    mesh's faces' indices in HIGH (None: all of HIGH); `low_faces`: LOW's faces that occlude
    with it (--low-occludes: LOW's other parts; None: none)."""

    mesh: Mesh
    rows: np.ndarray
    surface: GBuffer
    faces: np.ndarray | None = None
    low_faces: np.ndarray | None = None


@dataclass(eq=False)
class Projected:
    """LOW's covered texels projected onto HIGH: `hit` (k,) bool in LOW's texel order, and the
    `parts` they were projected onto (one, or one per name with --match-by-name)."""

    low: GBuffer
    high: Mesh
    hit: np.ndarray
    parts: list
    front: float
    back: float
    record: dict = field(default_factory=dict)

    @property
    def misses(self) -> int:
        return int(len(self.hit) - np.count_nonzero(self.hit))

    def line(self) -> str:
        """The one line a bake says about its projection."""
        k = len(self.hit)
        named = f" ({len(self.parts)} parts by name)" if self.record.get("match_by_name") else ""
        return (f"projection onto {self.high.name}{named}: {k - self.misses:,} of {k:,} texels "
                f"found HIGH's surface; {self.misses:,} ({100 * self.misses / max(k, 1):.1f} %) "
                "found none within the ray distance and keep LOW's own result")

    def jobs(self, low_job: TileJob, two_sided_high: np.ndarray | None = None, low_normal_map=None,
             high_cutouts: dict | None = None, ignore_backfaces: bool = False):
        """(job, rows), made one at a time: one job per part over its texels (the largest
        first), and LOW's own over the missed ones (with LOW's normal map and ray passes, as
        LOW's own bake), all with LOW's ray settings, offset table and tile size.  A part's
        occluder is its HIGH faces, with HIGH's cut-outs (baker.gltf.materials.cutouts) and
        --ignore-backfaces, and with --low-occludes LOW's faces `low_faces` after them (LOW's
        vertices appended: the job's vertices; then every hit occludes)."""
        head = json.dumps(self.record, sort_keys=True).encode() + Path(__file__).read_bytes()
        for part in sorted(self.parts, key=lambda p: -len(p.rows)):
            s, mesh = part.surface, part.mesh
            two_sided = (two_sided_high if two_sided_high is None or part.faces is None
                         else two_sided_high[part.faces])
            vertices, faces, passes = mesh.vertices, mesh.faces, None
            if part.low_faces is None:
                cut = high_cutouts
                if cut is not None and part.faces is not None:      # the part's own faces
                    cut = {**cut, **{k: np.asarray(cut[k])[part.faces] for k in _PER_FACE
                                     if cut.get(k) is not None}}
                passes = ray_passes(cut, two_sided, ignore_backfaces, len(faces))
            else:
                low = self.low.mesh
                vertices = np.concatenate([vertices, low.vertices])
                faces = np.concatenate([faces, np.asarray(low.faces)[part.low_faces] + len(mesh.vertices)])
                if two_sided is not None:
                    two_sided = np.concatenate([two_sided, np.zeros(len(part.low_faces), bool)])
            yield (TileJob(
                vertices, faces, s.texels,
                functools.partial(s.geometry, inset=origin_offset(mesh.vertices)),
                low_job.settings, low_job.offset_count, low_job.tile_size,
                key_arrays=(*low_job.key_arrays, ("projection", np.frombuffer(head, np.uint8)),
                            ("low_vertices", self.low.mesh.vertices), ("high_normals", mesh.normals),
                            ("high_face", s.texel_face), ("high_barycentric", s.texel_barycentric)),
                two_sided=None if two_sided is None else two_sided[s.texel_face], passes=passes),
                part.rows)
        miss = np.flatnonzero(~self.hit)
        if miss.size:
            g = _subset(self.low, miss)
            yield (TileJob(
                low_job.vertices, low_job.faces, g.texels,
                mapped_geometry(g, low_normal_map, origin_offset(low_job.vertices)),
                low_job.settings, low_job.offset_count, low_job.tile_size,
                key_arrays=low_job.key_arrays,
                two_sided=None if low_job.two_sided is None else low_job.two_sided[miss],
                passes=low_job.passes), miss)

    def run_tiles(self, low_job: TileJob, runner, checkpoint=None, progress_enabled=False,
                  on_tile=None, **high_rays) -> tuple[TileOutcome, int]:
        """The ray stage of a projected bake: each part's tiles (the largest part's kept in
        `checkpoint`: a checkpoint holds one job), then LOW's own at the missed texels; the
        outcome in LOW's texel order, and the tiles of all jobs.  high_rays: `jobs`' keywords."""
        k = len(self.hit)
        point = PointVisibility.empty(k, low_job.settings.transfer)
        seconds = traced = resumed = rays = tiles = 0
        for n, (job, rows) in enumerate(self.jobs(low_job, **high_rays)):
            out = run_tiles(job, runner, checkpoint if n == 0 and self.parts else None,
                            progress_enabled, on_tile)
            point.put(rows, out.point)
            seconds += out.seconds
            traced += out.traced
            resumed += out.resumed
            rays += out.rays_traced
            tiles += job.tiles
        return TileOutcome(point, seconds, traced, resumed, rays), tiles

    def maps(self) -> dict:
        """{"projection": (R, R) float32 1 where projected, 0 where LOW's own was kept; "normal":
        (R, R, 3) float32 `normals`, 0 outside the covered texels}, BakeResult's fields."""
        res, texels = self.low.resolution, self.low.texels
        projection = np.zeros(res * res, np.float32)
        projection[texels] = self.hit
        normal = np.zeros((res * res, 3), np.float32)
        normal[texels] = self.normals()
        return {"projection": projection.reshape(res, res), "normal": normal.reshape(res, res, 3)}

    def normals(self) -> np.ndarray:
        """(k, 3) float64 object-space unit normals, LOW's texel order: HIGH's shading normal at
        the projected point, LOW's own where the ray missed (the normal map's content)."""
        out = np.empty((len(self.hit), 3))
        for part in self.parts:
            for start in range(0, len(part.rows), PROJECT_CHUNK):
                stop = min(start + PROJECT_CHUNK, len(part.rows))
                out[part.rows[start:stop]] = part.surface.geometry(start, stop, positions=False)[1]
        miss = np.flatnonzero(~self.hit)
        if miss.size:
            out[miss] = _subset(self.low, miss).geometry(positions=False)[1]
        return out


def project(low: GBuffer, high: Mesh, front: float, back: float, cage: Mesh | None = None,
            threads: int | None = None, record: dict | None = None,
            by_name: bool = False, low_occludes: bool = False) -> Projected:
    """Project LOW's covered texels (its G-buffer) onto HIGH (module notes); front, back in
    object units.  by_name: each LOW part `X_low` onto HIGH's `X_high` only (`name_groups`).
    low_occludes: each texel's rays meet LOW's other parts (`low_parts`; by name, those of
    its group) beside HIGH."""
    cage_g = None
    if cage is not None:
        cage_g = GBuffer(low.resolution, low.texels, low.texel_face, low.texel_barycentric,
                         low.texel_coverage, cage, cage.face_normals)
    hit = np.zeros(len(low.texels), dtype=bool)
    parts = []
    groups = name_groups(low.mesh, high) if by_name else [(None, None)]
    label = low_parts(low.mesh) if low_occludes else None
    for low_faces, high_faces in groups:
        rows = (np.arange(len(low.texels)) if low_faces is None
                else np.flatnonzero(low_faces[low.texel_face]))
        mesh = high if high_faces is None else submesh(high, high_faces)
        if not rows.size or not len(mesh.faces):
            continue
        face, b12 = _project_rows(_subset(low, rows), None if cage_g is None else _subset(cage_g, rows),
                                  mesh, front, back, threads)
        found = face >= 0
        rows = rows[found]
        hit[rows] = True
        part = Part(mesh, rows, GBuffer(low.resolution, low.texels[rows], face[found].astype(np.int32),
                                        b12[found], low.texel_coverage[rows], mesh, mesh.face_normals),
                    high_faces)
        if label is None:
            parts.append(part)
            continue
        own = label[low.texel_face[rows]]
        for p in np.unique(own):      # one part per LOW part: occluded by the group's others
            sel = np.flatnonzero(own == p)
            others = np.flatnonzero((label != p) & (True if low_faces is None else low_faces))
            parts.append(Part(mesh, rows[sel], _subset(part.surface, sel), high_faces, others))
    return Projected(low, high, hit, [p for p in parts if p.rows.size], front, back, dict(record or {}))


def _project_rows(low: GBuffer, cage_g: GBuffer | None, high: Mesh, front: float, back: float,
                  threads: int | None) -> tuple[np.ndarray, np.ndarray]:
    """(HIGH face (k,) int64, −1 for a miss; barycentrics 1 and 2 (k, 2)) of LOW's texels."""
    occluder = Occluder(high.vertices, high.faces, threads=threads)
    k = len(low.texels)
    face = np.full(k, -1, dtype=np.int64)
    b12 = np.zeros((k, 2))
    hv, hf = np.asarray(high.vertices, np.float64), np.asarray(high.faces, np.int64)
    for start in range(0, k, PROJECT_CHUNK):
        stop = min(start + PROJECT_CHUNK, k)
        p, n, _ = low.geometry(start, stop)
        if cage_g is None:
            up_face, up_t = occluder.intersect(p, n, front)
            down_face, down_t = occluder.intersect(p, -n, back)
            up = up_t <= down_t                   # the nearer hit (a miss is at inf)
            f = np.where(up, up_face, down_face)
            origin, direction = p, np.where(up[:, None], n, -n)
        else:
            c = cage_g.geometry(start, stop)[0]
            d = p - c
            length = np.linalg.norm(d, axis=1)
            coincide = length <= 1e-12 * occluder.diagonal
            direction = np.where(coincide[:, None], -n, d / np.where(coincide, 1.0, length)[:, None])
            f, _ = occluder.intersect(c, direction, np.where(coincide, 0.0, length) + back)
            origin = c
        found = f >= 0
        face[start:stop] = f
        b12[start:stop][found] = _barycentrics(hv[hf[f[found]]], origin[found], direction[found])
    return face, b12


def _barycentrics(tri: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(k, 2) barycentrics 1 and 2 where the rays meet the planes of their triangles (k, 3, 3),
    in float64, clipped into the triangle (Embree found the hit inside it in float32)."""
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    normal = np.cross(e1, e2)
    denom = np.einsum("ij,ij->i", direction, normal)
    # t = ((v0 − o) · N) / (d · N): Embree hit the face, so d · N ≠ 0 but for a grazing ray
    t = np.einsum("ij,ij->i", v0 - origin, normal) / np.where(np.abs(denom) > 1e-300, denom, 1e-300)
    w = origin + t[:, None] * direction - v0
    # w = b1 e1 + b2 e2 solved in the plane (normal equations of the 2 × 2 Gram matrix)
    d00, d01, d11 = (np.einsum("ij,ij->i", a, b) for a, b in ((e1, e1), (e1, e2), (e2, e2)))
    d20, d21 = np.einsum("ij,ij->i", w, e1), np.einsum("ij,ij->i", w, e2)
    det = d00 * d11 - d01 * d01
    det = np.where(np.abs(det) > 1e-300, det, 1e-300)
    b = np.empty((len(tri), 3))
    b[:, 1] = (d11 * d20 - d01 * d21) / det
    b[:, 2] = (d00 * d21 - d01 * d20) / det
    b[:, 0] = 1.0 - b[:, 1] - b[:, 2]
    b = np.clip(b, 0.0, 1.0)
    b /= b.sum(axis=1, keepdims=True)
    return b[:, 1:]


def _subset(g: GBuffer, rows: np.ndarray) -> GBuffer:
    """The G-buffer of some of g's covered texels (rows: positions in g's texel order)."""
    return GBuffer(g.resolution, g.texels[rows], g.texel_face[rows], g.texel_barycentric[rows],
                   g.texel_coverage[rows], g.mesh, g.face_normal, g._face_chart)


def file_record(path, sha256: str) -> dict:
    """What bake.json keeps of an input mesh: its file name and sha256."""
    return {"path": Path(path).name, "sha256": sha256}


def load_inputs(high_path, cage_path, low: Mesh, crease_angle: float, quiet: bool = True,
                estimate_s: float | None = None) -> tuple[Mesh, Mesh | None]:
    """HIGH (and the cage, checked against LOW) loaded as the baker loads a mesh."""
    from ..common.progress import Stage, enabled
    from ..meshes.load import load_mesh

    with Stage("loading HIGH", estimate_s, enabled(quiet)):
        high = load_mesh(high_path, crease_angle=crease_angle)
    cage = None
    if cage_path is not None:
        cage = load_mesh(cage_path, crease_angle=crease_angle)
        check_cage(cage, low, str(cage_path))
    return high, cage


def record(high: Mesh, high_path, cage: Mesh | None, cage_path, ray_distance, unit: str,
           front: float, back: float) -> dict:
    """bake.json's "projection": the HIGH mesh and cage (file name, sha256) and the settings."""
    return {"high": file_record(high_path, high.source_sha256), "high_triangles": int(len(high.faces)),
            "cage": None if cage is None else file_record(cage_path, cage.source_sha256),
            "ray_distance": str(ray_distance), "ray_distance_unit": unit,
            "front": float(front), "back": float(back)}


def project_bake(low: GBuffer, high: tuple, cage: tuple, ray_distance, unit: str,
                 threads: int | None = None, quiet: bool = True, by_name: bool = False,
                 low_occludes: bool = False) -> Projected:
    """`project` as a bake runs it: high, cage = (Mesh or None, its file); the distances from
    the settings, bake.json's record, a "projecting" stage and the one line of misses."""
    from ..common.progress import Stage, enabled, info

    front, back = distances(ray_distance, unit, low.mesh.vertices)
    with Stage("projecting", None, enabled(quiet)):
        projected = project(low, high[0], front, back, cage[0], threads,
                            dict(record(high[0], high[1], cage[0], cage[1], ray_distance, unit,
                                        front, back), match_by_name=by_name,
                                 low_occludes=low_occludes), by_name, low_occludes)
    projected.record.update(projected=len(projected.hit) - projected.misses, kept_low=projected.misses)
    info(projected.line(), quiet)
    return projected

