"""Read a glTF/GLB source whole: its JSON document, its buffers, and every triangle primitive
instance of its default scene with the node's world transform and the raw accessor values.

vismap reads glTF itself (numpy accessor decoding) rather than through trimesh's flattening, so
that the bundle's mesh.glb can be the source asset again (baker.gltf.writer) and the bake knows,
per face, which primitive instance (node, mesh, primitive) and which source vertices it came from.

What is read:
  * the document as its JSON dict (every key kept for the writer; pygltflib's object model is
    not used because it rejects valid files, e.g. `extras` holding a list, and rewrites
    `asset.generator`);
  * buffers: the GLB binary chunk, data: URIs and files in the source's folder (baker.gltf.uris:
    none outside it unless trusted); Draco-compressed primitives (KHR_draco_mesh_compression)
    decoded by baker.gltf.draco first; glTF 2.x only, and only the required extensions listed;
  * accessors: componentType, normalized, byteStride, sparse, no bufferView (zeros);
  * the default scene (`scene`, else scene 0, else every root node), depth first, children in
    order; node world matrices from `matrix` or TRS;
  * primitives of mode 4 (triangles), 5 (strip) and 6 (fan, both converted to triangles);
    points and lines (modes 0-3) carry no surface: they are counted and kept as they are.

Length: about 410 lines, because decoding accessors, walking the scene graph and handing the
primitives to load_mesh with their provenance are one reader of one format; apart, each part
would only pass the same document and buffers on.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..common.errors import UserError
from .draco import buffer_data, COMPONENT_COUNTS, DRACO, decompressed_glb, parse_gltf, read_gltf
from .uris import check_image_uri

DTYPES = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
TRIANGLES, STRIP, FAN = 4, 5, 6
UNREADABLE_EXTENSIONS = {"EXT_meshopt_compression": "meshopt-compressed buffers"}
# What a required extension (extensionsRequired) may be: one this reader decodes (Draco, quantized
# accessors), or one of appearance only, kept as it is in mesh.glb, that the maps do not depend on
# (the viewer names those it does not show: baker.gltf.readback).  Any other is refused, as glTF
# 2.0 §3.12 asks of a loader: it may change the geometry in ways vismap would bake wrong.
READ_EXTENSIONS = (DRACO, "KHR_mesh_quantization")
APPEARANCE_EXTENSIONS = ("KHR_texture_transform", "KHR_texture_basisu", "EXT_texture_webp",
                         "EXT_texture_avif", "KHR_lights_punctual")
APPEARANCE_PREFIX = "KHR_materials_"
_ZERO_ACCESSOR_LIMIT = 1 << 24     # elements of an accessor without a bufferView (sparse only)
_ATTRIBUTE_TYPES = {"POSITION": ("VEC3",), "NORMAL": ("VEC3",), "TANGENT": ("VEC4",),
                    "TEXCOORD_n": ("VEC2",), "COLOR_n": ("VEC4", "VEC3")}
TEXCOORD = re.compile(r"TEXCOORD_(\d+)$")


@dataclass
class Raw:
    """One accessor's values as stored: (count, width) in the component type, with its metadata."""

    values: np.ndarray
    component_type: int
    type: str
    normalized: bool = False

    def floats(self) -> np.ndarray:
        """(count, width) float64, normalized integers decoded as glTF defines them."""
        v = self.values.astype(np.float64)
        if self.normalized and self.values.dtype.kind in "iu":
            info = np.iinfo(self.values.dtype)
            v = v / info.max if info.min == 0 else np.maximum(v / info.max, -1.0)
        return v


@dataclass
class SourcePrimitive:
    """One triangle primitive instance of the default scene."""

    node: int
    mesh: int
    primitive: int
    matrix: np.ndarray                   # (4, 4) node world transform
    triangles: np.ndarray                # (t, 3) int64 source vertex indices, source winding
    attributes: dict[str, Raw]
    targets: list[dict[str, Raw]] = field(default_factory=list)
    material: int | None = None

    @property
    def count(self) -> int:
        return len(self.attributes["POSITION"].values)

    @property
    def mirrored(self) -> bool:
        with np.errstate(invalid="ignore", over="ignore"):   # a NaN node: check_coordinates says
            return bool(np.linalg.det(self.matrix[:3, :3]) < 0)

    def uv_sets(self) -> list[int]:
        return sorted(int(m.group(1)) for m in map(TEXCOORD.match, self.attributes) if m)

    def uvs(self, uv_set: int) -> np.ndarray | None:
        """(count, 2) float64 UVs of TEXCOORD_<uv_set>, OpenGL convention (v up), or None."""
        raw = self.attributes.get(f"TEXCOORD_{uv_set}")
        if raw is None:
            return None
        uv = raw.floats()[:, :2]
        return np.column_stack([uv[:, 0], 1.0 - uv[:, 1]])

    def world_positions(self) -> np.ndarray:
        p = self.attributes["POSITION"].floats()
        M = self.matrix
        with np.errstate(invalid="ignore", over="ignore"):   # non-finite: check_coordinates says
            # einsum, not p @ M.T: numpy's (n, 3) @ (3, 3) is ~5x slower at a million rows
            return np.einsum("ij,kj->ik", p, M[:3, :3]) + M[:3, 3]

    def world_normals(self) -> np.ndarray | None:
        """Unit world normals (inverse transpose), or None without NORMAL (or a singular node)."""
        raw = self.attributes.get("NORMAL")
        if raw is None:
            return None
        try:
            with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
                n = np.einsum("ij,jk->ik", raw.floats(),                 # (M^-T n) as rows
                              np.linalg.inv(self.matrix[:3, :3]))
        except np.linalg.LinAlgError:
            return None
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return np.divide(n, length, out=np.zeros_like(n), where=length > 0)

    def world_faces(self) -> np.ndarray:
        """Triangles as the bake sees them: a mirroring node flips the winding back."""
        return self.triangles[:, ::-1].copy() if self.mirrored else self.triangles


@dataclass
class GltfSource:
    """A glTF file read whole: path, JSON document, buffers, the default scene's primitives."""

    path: Path
    doc: dict
    buffers: list[bytes]
    primitives: list[SourcePrimitive]
    skipped_primitives: int = 0          # points and lines, kept as they are
    draco: bool = False
    trust_uris: bool = False             # its uris may leave its folder (baker.gltf.uris)


# ----------------------------------------------------------------------------------------
# accessors

def _list(doc: dict, key: str) -> list:
    value = doc.get(key, [])
    if not isinstance(value, list):
        raise ValueError(f"'{key}' is not a list")
    return value


def _index(value, length: int, what: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < length:
        raise ValueError(f"{what} {value!r} does not exist")
    return value


def _view_bytes(doc: dict, buffers: list[bytes], view_index) -> tuple[memoryview, int | None]:
    views = _list(doc, "bufferViews")
    view = views[_index(view_index, len(views), "bufferView")]
    buf = buffers[_index(view.get("buffer", 0), len(buffers), "buffer")]
    start, length = int(view.get("byteOffset", 0)), int(view["byteLength"])
    if start < 0 or length < 0 or start + length > len(buf):
        raise ValueError(f"bufferView {view_index} runs past its buffer ({start}+{length} > {len(buf)})")
    stride = view.get("byteStride")
    return memoryview(buf)[start:start + length], (int(stride) if stride else None)


def _strided(data: memoryview, dtype: np.dtype, count: int, width: int, offset: int,
             stride: int | None) -> np.ndarray:
    elem = dtype.itemsize * width
    stride = stride or elem
    if count and (offset < 0 or stride < elem or offset + stride * (count - 1) + elem > len(data)):
        raise ValueError(f"an accessor runs past its bufferView ({count} × {stride} bytes)")
    if not count:
        return np.zeros((0, width), dtype)
    return np.ndarray((count, width), dtype, buffer=data, offset=offset,
                      strides=(stride, dtype.itemsize)).copy()


def accessor(doc: dict, buffers: list[bytes], index) -> Raw:
    """Decode accessor `index` (dense, byteStride, sparse, or zeros without a bufferView)."""
    accessors = _list(doc, "accessors")
    acc = accessors[_index(index, len(accessors), "accessor")]
    ctype = acc["componentType"]
    if ctype not in DTYPES:
        raise ValueError(f"accessor {index}: componentType {ctype!r} is not a glTF type")
    kind = acc.get("type", "SCALAR")
    if kind not in COMPONENT_COUNTS or kind.startswith("MAT"):
        raise ValueError(f"accessor {index}: type {kind!r} is not a vertex attribute type")
    width, dtype = COMPONENT_COUNTS[kind], np.dtype(DTYPES[ctype])
    count = acc["count"]
    if not isinstance(count, int) or count < 0:
        raise ValueError(f"accessor {index}: count {count!r}")
    if "bufferView" in acc:
        data, stride = _view_bytes(doc, buffers, acc["bufferView"])
        values = _strided(data, dtype, count, width, int(acc.get("byteOffset", 0)), stride)
    else:
        if count * width > _ZERO_ACCESSOR_LIMIT:
            raise ValueError(f"accessor {index}: {count} elements without a bufferView")
        values = np.zeros((count, width), dtype)
    sparse = acc.get("sparse")
    if sparse:
        n = int(sparse["count"])
        ind, val = sparse["indices"], sparse["values"]
        if ind.get("componentType") not in (5121, 5123, 5125):
            raise ValueError(f"accessor {index}: sparse indices of componentType {ind.get('componentType')!r}")
        data, _ = _view_bytes(doc, buffers, ind["bufferView"])
        where = _strided(data, np.dtype(DTYPES[ind["componentType"]]), n, 1,
                         int(ind.get("byteOffset", 0)), None)[:, 0].astype(np.int64)
        data, _ = _view_bytes(doc, buffers, val["bufferView"])
        new = _strided(data, dtype, n, width, int(val.get("byteOffset", 0)), None)
        if n and (where.min() < 0 or where.max() >= count):
            raise ValueError(f"accessor {index}: a sparse index is past its count")
        values[where] = new
    return Raw(values, ctype, kind, bool(acc.get("normalized", False)))


# ----------------------------------------------------------------------------------------
# scene graph

def node_matrix(node: dict) -> np.ndarray:
    """(4, 4) local transform of a node: `matrix` (column-major) or T · R · S."""
    if "matrix" in node:
        m = np.asarray(node["matrix"], dtype=np.float64)
        if m.shape != (16,):
            raise ValueError("a node matrix is not 16 numbers")
        return m.reshape(4, 4).T
    t = np.asarray(node.get("translation", [0, 0, 0]), dtype=np.float64).reshape(3)
    x, y, z, w = np.asarray(node.get("rotation", [0, 0, 0, 1]), dtype=np.float64).reshape(4)
    s = np.asarray(node.get("scale", [1, 1, 1]), dtype=np.float64).reshape(3)
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = r * s[None, :]
    m[:3, 3] = t
    return m


def scene_nodes(doc: dict) -> list[tuple[int, np.ndarray]]:
    """(node index, world matrix) of every node of the default scene, depth first."""
    nodes = _list(doc, "nodes")
    scenes = _list(doc, "scenes")
    if scenes:
        scene = scenes[_index(doc.get("scene", 0), len(scenes), "scene")]
        roots = scene.get("nodes", [])
    else:
        children = {c for n in nodes for c in n.get("children", [])}
        roots = [i for i in range(len(nodes)) if i not in children]
    out, seen = [], set()
    stack = [(r, np.eye(4)) for r in reversed(list(roots))]
    while stack:
        i, parent = stack.pop()
        i = _index(i, len(nodes), "node")
        if i in seen:
            raise ValueError(f"node {i} is reached twice (a cycle or a shared child)")
        seen.add(i)
        world = parent @ node_matrix(nodes[i])
        out.append((i, world))
        stack += [(c, world) for c in reversed(list(nodes[i].get("children", [])))]
    return out


def triangles_of(mode: int, indices: np.ndarray) -> np.ndarray:
    """(t, 3) triangles of a primitive's index list in mode 4, 5 (strip) or 6 (fan)."""
    if mode == TRIANGLES:
        return indices[: len(indices) // 3 * 3].reshape(-1, 3)
    k = np.arange(max(len(indices) - 2, 0))
    if mode == STRIP:   # glTF: {v_i, v_{i+(1+i%2)}, v_{i+(2-i%2)}} keeps every triangle's winding
        return np.stack([indices[k], indices[k + 1 + k % 2], indices[k + 2 - k % 2]], axis=1)
    return np.stack([indices[k + 1], indices[k + 2], np.full_like(k, indices[0] if len(indices) else 0)], axis=1)


def read_document(path: Path, trust_uris: bool = False) -> tuple[dict, list[bytes], bool]:
    """(JSON document, buffers, whether it was Draco-compressed) of a .gltf/.glb file, its
    version and required extensions checked before any buffer is read."""
    plain = decompressed_glb(path, trust_uris)
    if plain is not None:
        doc, binary = parse_gltf(plain, path)
    else:
        doc, binary = read_gltf(path)
    check_requirements(path, doc)
    return doc, buffer_data(path, doc, binary, trust_uris), plain is not None


def check_requirements(path: Path, doc: dict) -> None:
    """UserError unless the document is glTF 2.x (asset.version, asset.minVersion: glTF 2.0
    §3.2 asks a loader to refuse a major version it does not know) and requires (extensionsRequired)
    only extensions vismap reads or that change nothing it bakes."""
    asset = doc.get("asset")
    if isinstance(asset, dict):
        for key in ("version", "minVersion"):
            version = asset.get(key)
            if version is not None and (not isinstance(version, str)
                                        or not re.fullmatch(r"2\.\d+", version.strip())
                                        or key == "minVersion" and version.strip() != "2.0"):
                raise UserError(f"{path}: asset.{key} {str(version)[:20]!r}: vismap reads glTF 2.0")
    required = doc.get("extensionsRequired", [])
    if not isinstance(required, list):
        raise UserError(f"{path}: cannot read it as glTF ('extensionsRequired' is not a list)")
    for name in required:
        if name in UNREADABLE_EXTENSIONS:
            raise UserError(f"{path}: requires {name} ({UNREADABLE_EXTENSIONS[name]}), which "
                            "vismap does not read; convert it first: `gltf-transform cp in.glb out.glb`")
        if not (name in READ_EXTENSIONS or name in APPEARANCE_EXTENSIONS
                or isinstance(name, str) and name.startswith(APPEARANCE_PREFIX)):
            raise UserError(f"{path}: requires the extension {str(name)[:60]!r}, which vismap does "
                            f"not read (it reads {', '.join(READ_EXTENSIONS)}, and keeps "
                            f"{', '.join(APPEARANCE_EXTENSIONS)} and {APPEARANCE_PREFIX}*)")


def load_source(path: str | Path, trust_uris: bool = False) -> GltfSource:
    """The glTF file at `path` read whole (see the module doc); UserError when it cannot be.
    Its uris stay in its folder unless `trust_uris` (baker.gltf.uris)."""
    path = Path(path)
    doc, buffers, draco = read_document(path, trust_uris)
    try:
        primitives, skipped = _primitives(doc, buffers)
        for i, image in enumerate(_list(doc, "images")):   # mesh.glb embeds them: unreadable is said now
            if isinstance(image.get("uri"), str) and not image["uri"].startswith("data:"):
                check_image_uri(path, image["uri"], trust_uris, f"image {i}")
    except UserError:
        raise
    except (ValueError, TypeError, KeyError, IndexError, AttributeError, OverflowError) as exc:
        reason = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else type(exc).__name__
        raise UserError(f"{path}: cannot read it as glTF ({reason})") from None
    return GltfSource(path, doc, buffers, primitives, skipped, draco, trust_uris)


def _primitives(doc: dict, buffers: list[bytes]) -> tuple[list[SourcePrimitive], int]:
    meshes = _list(doc, "meshes")
    nodes = _list(doc, "nodes")
    out, skipped = [], 0
    for node, world in scene_nodes(doc):
        if "mesh" not in nodes[node]:
            continue
        mi = _index(nodes[node]["mesh"], len(meshes), "mesh")
        for pi, prim in enumerate(meshes[mi].get("primitives", [])):
            mode = prim.get("mode", TRIANGLES)
            if mode not in (TRIANGLES, STRIP, FAN):
                skipped += 1
                continue
            attributes = {name: accessor(doc, buffers, a) for name, a in prim["attributes"].items()}
            if "POSITION" not in attributes:
                skipped += 1
                continue
            for name, raw in attributes.items():
                kinds = _ATTRIBUTE_TYPES.get(re.sub(r"_\d+$", "_n", name))
                if kinds and raw.type not in kinds:
                    raise ValueError(f"mesh {mi} primitive {pi}: {name} is {raw.type}, not {kinds[0]}")
            count = len(attributes["POSITION"].values)
            if any(len(r.values) != count for r in attributes.values()):
                raise ValueError(f"mesh {mi} primitive {pi}: attributes of different counts")
            if "indices" in prim:
                raw = accessor(doc, buffers, prim["indices"])
                if raw.values.dtype.kind != "u" or raw.type != "SCALAR":
                    raise ValueError(f"mesh {mi} primitive {pi}: indices are not unsigned integers")
                indices = raw.values[:, 0].astype(np.int64)
            else:
                indices = np.arange(count, dtype=np.int64)
            if len(indices) and indices.max() >= count:
                raise UserError(f"mesh {mi} primitive {pi}: a face refers to a vertex that does not exist")
            targets = [{name: accessor(doc, buffers, a) for name, a in t.items()}
                       for t in prim.get("targets", [])]
            out.append(SourcePrimitive(node, mi, pi, world, triangles_of(mode, indices), attributes,
                                       targets, prim.get("material")))
    return out, skipped


# ----------------------------------------------------------------------------------------
# the bake's view

@dataclass
class Parts:
    """The primitives as load_mesh's parts, with the provenance of every face."""

    parts: list          # (world vertices, faces, world normals or None, uvs or None) per primitive
    face_primitive: np.ndarray     # (m,) int32 index into GltfSource.primitives
    corner_vertex: np.ndarray      # (m, 3) int64 source vertex of each corner (world winding)
    uv_note: str | None            # why there are no UVs though some primitives have them


def mesh_parts(source: GltfSource, uv_set: int) -> Parts:
    """load_mesh's parts of a glTF source: world positions and normals, UVs of `uv_set`."""
    prims = [p for p in source.primitives if len(p.triangles)]
    having = [p for p in prims if f"TEXCOORD_{uv_set}" in p.attributes]
    if prims and uv_set and not having:
        sets = sorted(set.intersection(*(set(p.uv_sets()) for p in prims)))
        some = sorted(set.union(*(set(p.uv_sets()) for p in prims)) - set(sets))
        every = (f"UV sets {', '.join(map(str, sets))} in every primitive" if sets
                 else "no UV set that every primitive has")
        every += f"; {', '.join(map(str, some))} only in some" if some else ""
        raise UserError(f"{source.path.stem}: --uv-set {uv_set}, but no primitive has "
                        f"TEXCOORD_{uv_set} (the mesh has {every})")
    note = None
    if having and len(having) < len(prims):
        note = f"{len(prims) - len(having)} of {len(prims)} primitives have no TEXCOORD_{uv_set}"
    parts, face_prim, corners = [], [], []
    for i, p in enumerate(source.primitives):
        if not len(p.triangles):
            continue
        faces = p.world_faces()
        parts.append((p.world_positions(), faces, p.world_normals(), p.uvs(uv_set)))
        face_prim.append(np.full(len(faces), i, np.int32))
        corners.append(faces)
    empty = np.zeros((0, 3), np.int64)
    return Parts(parts, np.concatenate(face_prim) if face_prim else np.zeros(0, np.int32),
                 np.concatenate(corners).astype(np.int64) if corners else empty, note)
