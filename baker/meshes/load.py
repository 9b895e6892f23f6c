"""Load and validate a triangle mesh: one `Mesh` with positions, faces, unit shading normals
and (when the file has them) UVs, from OBJ, PLY, STL, OFF (via trimesh) or glTF/GLB (read
whole by baker.gltf.source, so that the bundle can write the asset back: baker.gltf.writer).

What happens to the input, in order:
  1. meshes.readers reads PLY/OBJ/STL of the usual shapes (numpy: the arrays trimesh would
     give), trimesh the rest of OBJ/PLY/STL/OFF with ``process=False`` (nothing merged,
     nothing reordered); baker.gltf.source reads glTF. A scene (glTF, multi-object OBJ) is
     flattened: every mesh instance of the scene graph with its node transform applied
     (normals by the inverse transpose; winding flipped for a mirroring transform).  UVs
     (glTF: the set `uv_set`) are kept only when every part has them. For glTF every face
     keeps its provenance (`Mesh.face_primitive`, `Mesh.corner_vertex`): the steps below keep
     the order of the faces they keep.
  2. Validation: missing file, unreadable file, unsupported extension, no faces, a point
     cloud, vertices NaN/inf in float32 (what the bundle stores), beyond ±1e18 or a mesh
     under 1e-18 across -> one-line `UserError` naming the file.
  3. Welding (meshes.weld): vertices that are exactly equal in every attribute the mesh
     carries (position, UV when present, file normal when present) are merged, so STL
     triangle soups become connected surfaces.  Vertices that differ in UV are never merged.
  4. Degenerate faces (meshes.faces: a repeated vertex index after welding, or zero area)
     are dropped and counted; a mesh with nothing left is a `UserError`.
  5. Normals: the file's vertex normals when it has them (trimesh caches them on load only
     when the file holds them: OBJ ``vn``, PLY ``nx ny nz``, glTF ``NORMAL``); otherwise
     angle-weighted smooth normals with a crease angle (meshes.normals).
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..common.checks import MAX_COORDINATE
from ..common.errors import UserError
from ..common.folders import sha256_file
from .faces import degenerate_faces
from .mesh import Mesh
from .normals import crease_normals
from .readers import read_mesh
from .weld import drop_unused, weld

if TYPE_CHECKING:   # trimesh (with scipy, ~0.4 s) is imported by the functions that load
    import trimesh  # meshes: the bake's first line comes before it


SUPPORTED_EXTENSIONS = (".obj", ".ply", ".stl", ".off", ".gltf", ".glb")
# formats vismap does not read, with how to convert them (one line each)
FOREIGN_FORMATS = {
    ".fbx": "FBX, which vismap does not read; convert it to glTF: in Blender, File > Import > FBX, "
            "then File > Export > glTF 2.0 (.glb)",
    ".usd": "USD, which vismap does not read; convert it to glTF: `usd2gltf -i in.usd -o out.glb`, "
            "or in Blender, File > Import > Universal Scene Description, then File > Export > glTF 2.0",
}
FOREIGN_FORMATS.update({e: FOREIGN_FORMATS[".usd"].replace("in.usd", f"in{e}") for e in (".usda", ".usdc", ".usdz")})
MIN_EXTENT = 1e-18      # a mesh smaller than this: float32 squared distances underflow


def _file_vertex_normals(tm: trimesh.Trimesh) -> np.ndarray | None:
    """Vertex normals only when they came from the file (trimesh caches them at load time
    then; asking `tm.vertex_normals` otherwise computes and caches its own)."""
    if "vertex_normals" not in tm._cache:
        return None
    n = np.asarray(tm._cache["vertex_normals"], dtype=np.float64)
    if n.shape != tm.vertices.shape:
        return None
    return n


def _uvs_of(tm: trimesh.Trimesh) -> np.ndarray | None:
    uv = getattr(tm.visual, "uv", None)
    if uv is None:
        return None
    uv = np.asarray(uv, dtype=np.float64)
    if uv.shape != (len(tm.vertices), 2):
        return None
    return uv


def _parts(loaded, where: str) -> list[tuple[np.ndarray, np.ndarray, np.ndarray | None,
                                           np.ndarray | None]]:
    """(vertices, faces, file normals or None, uvs or None) for each mesh part, transformed."""
    import trimesh

    if isinstance(loaded, trimesh.Trimesh):
        return [(np.asarray(loaded.vertices, dtype=np.float64),
                 np.asarray(loaded.faces, dtype=np.int64),
                 _file_vertex_normals(loaded), _uvs_of(loaded))]
    if isinstance(loaded, trimesh.PointCloud):
        raise UserError(f"{where}: is a point cloud ({len(loaded.vertices)} points, no faces); "
                        "vismap needs a triangle mesh")
    if isinstance(loaded, trimesh.Scene):
        parts = []
        points = 0
        for node in loaded.graph.nodes_geometry:
            transform, geom_name = loaded.graph[node]
            geom = loaded.geometry.get(geom_name)
            if isinstance(geom, trimesh.PointCloud):
                points += len(geom.vertices)
                continue
            if not isinstance(geom, trimesh.Trimesh):
                continue   # paths and other non-mesh geometry carry no surface
            v = np.asarray(geom.vertices, dtype=np.float64)
            f = np.asarray(geom.faces, dtype=np.int64)
            n = _file_vertex_normals(geom)
            uv = _uvs_of(geom)
            T = np.asarray(transform, dtype=np.float64)
            if not np.allclose(T, np.eye(4)):
                v = v @ T[:3, :3].T + T[:3, 3]
                if n is not None:
                    n = n @ np.linalg.inv(T[:3, :3])     # (M^-T n) as row vectors
                if np.linalg.det(T[:3, :3]) < 0:
                    f = f[:, ::-1].copy()                # a mirror keeps faces facing out
            parts.append((v, f, n, uv))
        if not parts and points:
            raise UserError(f"{where}: is a point cloud ({points} points, no faces); "
                            "vismap needs a triangle mesh")
        return parts
    raise UserError(f"{where}: holds no triangle mesh (trimesh read a {type(loaded).__name__})")


def _trimesh_load(path: Path, ext: str):
    """trimesh.load without processing; a PLY header in Latin-1 (a comment, usually) is
    re-encoded as UTF-8, which trimesh's PLY reader insists on."""
    import trimesh

    try:
        return trimesh.load(str(path), file_type=ext[1:], process=False)
    except UnicodeDecodeError:
        data = path.read_bytes()
        end = data.find(b"end_header")
        if ext != ".ply" or end < 0:
            raise
        header = data[:end].decode("latin-1").encode("utf-8")
        return trimesh.load(io.BytesIO(header + data[end:]), file_type="ply", process=False)


def gltf1_error(where: str, version: str = "1.0") -> UserError:
    """The line for a glTF 1.0 asset (a GLB of version 1, or a .gltf with asset.version 1.x):
    Cesium's gltf-pipeline upgrades 1.0 to 2.0; Blender and gltf-transform read 2.0 only."""
    return UserError(f"{where}: is glTF {version}, which vismap does not read (it reads glTF 2.0); "
                     f"upgrade it with Cesium's gltf-pipeline: `npx gltf-pipeline -i {Path(where).name} "
                     f"-o {Path(where).stem}-gltf2.glb` (Blender and gltf-transform import glTF 2.0 only)")


def _check_gltf_version(path: Path, doc=None) -> None:
    """gltf1_error when the document (read from `path` when None; unreadable: left to say itself)
    is glTF 1.0 or older: asset.version 0.x or 1.x, or no asset and collections as objects keyed
    by id (1.0's layout; 2.0 requires asset and holds arrays)."""
    if doc is None:
        from ..gltf.draco import read_gltf

        try:
            doc, _ = read_gltf(path)
        except (UserError, OSError):
            return
    asset = doc.get("asset") if isinstance(doc, dict) else "no document"
    version = str(asset.get("version", "")).strip() if isinstance(asset, dict) else ""
    if version.split(".")[0] in ("0", "1") or (asset is None and any(
            isinstance(doc.get(key), dict) for key in ("meshes", "nodes", "accessors"))):
        raise gltf1_error(str(path), version or "1.0")


def _check_glb_chunks(path: Path) -> None:
    """UserError unless every chunk of a GLB fits in the file: trimesh reads a chunk by the
    length its header claims, so a corrupt length makes it allocate up to 4 GB at once.  A GLB
    of version 1 (glTF 1.0's KHR_binary_glTF, laid out otherwise) is said to be (gltf1_error)."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(12)
        if len(head) < 12 or head[:4] != b"glTF":
            return                      # not a GLB header: trimesh says what it is
        if int.from_bytes(head[4:8], "little") == 1:
            raise gltf1_error(str(path))
        offset = 12
        while offset < size:
            chunk = fh.read(8)
            if len(chunk) < 8:
                return                  # trailing bytes: trimesh decides
            length = int.from_bytes(chunk[:4], "little")
            if offset + 8 + length > size:
                raise UserError(f"{path}: corrupt GLB (a chunk claims {length:,} bytes, the file "
                                f"has {size - offset - 8:,} left)")
            fh.seek(length, os.SEEK_CUR)
            offset += 8 + length


def load_mesh(path, crease_angle: float = 60.0, uv_set: int = 0, trust_uris: bool = False) -> Mesh:
    """Load, validate, weld and give normals to the mesh in `path` (see the module doc).

    uv_set: which UV set (glTF TEXCOORD_n) becomes `Mesh.uvs`; trust_uris: baker.gltf.uris'."""
    path = Path(path)
    where = str(path)
    if not (np.isfinite(crease_angle) and 0.0 <= float(crease_angle) <= 180.0):
        raise UserError(f"crease angle must be between 0 and 180 degrees, not {crease_angle}")
    if not path.exists():
        raise UserError(f"{where}: no such file")
    if path.is_dir():
        raise UserError(f"{where}: is a folder, not a mesh file")
    ext = path.suffix.lower()
    if ext in FOREIGN_FORMATS:
        raise UserError(f"{where}: {FOREIGN_FORMATS[ext]}")
    if ext not in SUPPORTED_EXTENSIONS:
        raise UserError(f"{where}: unsupported mesh format {ext or '(no extension)'!r}; "
                        f"use one of {', '.join(SUPPORTED_EXTENSIONS)}")
    if not os.access(path, os.R_OK):
        raise UserError(f"{where}: cannot be read (permission denied)")
    if path.stat().st_size == 0:
        raise UserError(f"{where}: is empty (0 bytes)")
    if ext == ".glb":
        _check_glb_chunks(path)
    source = provenance = None
    if ext in (".gltf", ".glb"):   # read whole (baker.gltf.source), Draco decoded there
        from ..gltf.source import load_source, mesh_parts

        try:
            source = load_source(path, trust_uris)
        except UserError:
            _check_gltf_version(path)   # a glTF 1.0 .gltf fails as 2.0: say what it is instead
            raise
        _check_gltf_version(path, source.doc)
        provenance = mesh_parts(source, uv_set)
        parts = provenance.parts
        if not parts:
            raise UserError(f"{where}: holds no triangles" + (
                f" (only {source.skipped_primitives} point or line primitives)"
                if source.skipped_primitives else " (empty or not a triangle mesh)"))
    else:
        try:
            fast = read_mesh(path)         # PLY, OBJ, STL of the usual shapes; None: trimesh
            loaded = None if fast is not None else _trimesh_load(path, ext)
        except Exception as exc:   # trimesh raises many types for corrupt files
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise UserError(f"{where}: cannot read it as {ext[1:].upper()} ({reason[:120]})") from None
        parts = [fast] if fast is not None else _parts(loaded, where)
        parts = [p for p in parts if len(p[1])]
        if not parts:
            raise UserError(f"{where}: holds no faces (empty or not a triangle mesh)")
        if uv_set:
            fmt = ext[1:].upper()
            raise UserError(f"{where}: --uv-set {uv_set}, but {'an' if fmt[0] in 'AEFHILMNORSX' else 'a'} "
                            f"{fmt} file has "
                            + ("one UV set (0)" if all(p[3] is not None for p in parts) else "no UVs"))

    verts, faces, norms, uvs = [], [], [], []
    offset = 0
    for v, f, n, uv in parts:
        verts.append(v)
        faces.append(f + offset if offset else f)
        norms.append(n)
        uvs.append(uv)
        offset += len(v)

    def joined(arrays):   # one part of a file read here (the usual case): itself, no copy
        return arrays[0] if len(arrays) == 1 and source is None else np.concatenate(arrays)

    vertices = joined(verts)
    faces_all = joined(faces).astype(np.int64, copy=False)
    file_normals = joined(norms) if all(n is not None for n in norms) else None
    uv_all = joined(uvs) if all(u is not None for u in uvs) else None
    uv_note = None if provenance is None else provenance.uv_note
    if uv_all is None and uv_note is None and any(u is not None for u in uvs):
        uv_note = f"{sum(u is None for u in uvs)} of {len(uvs)} parts have no UVs"
    # drop the reader's arrays, so that the weld frees them (an STL soup: 1 GB at 10M)
    parts = verts = faces = norms = uvs = fast = loaded = v = f = n = uv = None

    if faces_all.ndim != 2 or faces_all.shape[1] != 3:
        raise UserError(f"{where}: faces are not triangles")
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise UserError(f"{where}: vertices are not 3D points (a line with too few coordinates?)")
    if file_normals is not None and file_normals.shape != vertices.shape:
        file_normals = None   # normals that do not match the vertices: compute our own
    if uv_all is not None and uv_all.shape != (len(vertices), 2):
        uv_all = None         # UVs that do not match the vertices: the atlas stage rebuilds them
        uv_note = "the mesh's UVs do not match its vertices"
    if faces_all.min() < 0 or faces_all.max() >= len(vertices):
        raise UserError(f"{where}: a face refers to a vertex that does not exist")
    check_coordinates(vertices, where)
    if uv_all is not None and not _finite32(uv_all).all():
        uv_all = None   # unusable UVs: the atlas stage rebuilds them
        uv_note = "the mesh's UVs are NaN, infinite or beyond float32's range"
    if file_normals is not None:
        length = np.linalg.norm(file_normals, axis=1)
        if not np.isfinite(file_normals).all() or (length < 1e-12).any():
            file_normals = None   # broken normals in the file: compute our own
        else:
            file_normals = file_normals / length[:, None]

    vertices, faces_all, file_normals, uv_all = weld(vertices, faces_all, file_normals, uv_all)

    # degenerate in the float32 the bundle stores (a far-off mesh collapses there)
    keep = ~degenerate_faces(vertices.astype(np.float32).astype(np.float64), faces_all)
    skipped = int((~keep).sum())
    if not keep.any():
        raise UserError(f"{where}: all {len(faces_all)} faces are degenerate "
                        "(zero area in float32, or a repeated vertex)")
    faces_all = faces_all[keep]
    face_primitive = corner_vertex = None
    if provenance is not None:     # faces keep their order from here on: provenance by face
        face_primitive = provenance.face_primitive[keep]
        corner_vertex = provenance.corner_vertex[keep]
    vertices, faces_all, file_normals, uv_all = drop_unused(vertices, faces_all,
                                                              file_normals, uv_all)

    if file_normals is not None:
        normals = file_normals
    else:
        vertices, faces_all, normals, uv_all = crease_normals(vertices, faces_all, uv_all,
                                                               crease_angle)
    return Mesh(vertices=np.ascontiguousarray(vertices, dtype=np.float64),
                faces=np.ascontiguousarray(faces_all, dtype=np.int64),
                normals=np.ascontiguousarray(normals, dtype=np.float64),
                uvs=None if uv_all is None else np.ascontiguousarray(uv_all, dtype=np.float64),
                name=path.stem, source_sha256=sha256_file(path), skipped_degenerate=skipped,
                uv_set=None if uv_all is None else uv_set,
                uv_note=uv_note,
                source=source, face_primitive=face_primitive, corner_vertex=corner_vertex)


def _finite32(a: np.ndarray) -> np.ndarray:
    """Elementwise: finite in float64 and still finite once stored as float32."""
    with np.errstate(over="ignore", invalid="ignore"):
        return np.isfinite(np.asarray(a, dtype=np.float64).astype(np.float32))


def check_coordinates(vertices: np.ndarray, where: str) -> None:
    """UserError unless every position is finite, within ±MAX_COORDINATE (float32 squares of
    distances overflow near 1.8e19) and the mesh is at least MIN_EXTENT across.  The usual
    case is decided from each column's min and max (no copy of the array); a failing mesh
    takes the elementwise path that counts its bad vertices."""
    if len(vertices) == 0:
        return
    # per column (a strided 1-D reduction is ~4x numpy's axis-0 one); NaN anywhere: NaN here
    lo = np.array([vertices[:, k].min() for k in range(vertices.shape[1])])
    hi = np.array([vertices[:, k].max() for k in range(vertices.shape[1])])
    largest = float(np.abs(np.concatenate([lo, hi])).max())
    if not np.isfinite(largest) or largest > MAX_COORDINATE:
        bad = ~_finite32(vertices).all(axis=1)
        if bad.any():
            first = int(np.flatnonzero(bad)[0])
            raise UserError(f"{where}: {int(bad.sum())} vertices are NaN, infinite or beyond "
                            f"float32's range (the first is vertex {first + 1})")
        raise UserError(f"{where}: a coordinate is {largest:.3g}, beyond ±{MAX_COORDINATE:g} where "
                        "float32 geometry is meaningless; scale the mesh down")
    extent = float((hi - lo).max())
    if 0 < extent < MIN_EXTENT:
        raise UserError(f"{where}: the mesh is {extent:.3g} across, below {MIN_EXTENT:g} where "
                        "float32 geometry is meaningless; scale the mesh up")
