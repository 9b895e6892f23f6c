"""Draco-compressed glTF (KHR_draco_mesh_compression) made plain for baker.gltf.source, which
reads only uncompressed accessors: each compressed primitive is decoded with DracoPy and its
accessors get ordinary buffer views; everything else in the file (nodes, materials, images) is
kept, and the extension leaves extensionsUsed/Required (mesh.glb is written uncompressed).
`read_gltf`/`parse_gltf` split a GLB into its JSON and binary chunk; `buffer_data` loads buffers.

`decompressed_glb(path)` returns None for a file that does not use the extension (the ordinary
path loads it), else the GLB bytes of the same asset without Draco.  Without DracoPy, or for
data it cannot decode, a one-line UserError names the extension and how to convert the file.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

from ..common.errors import UserError
from .uris import read_uri

DRACO = "KHR_draco_mesh_compression"
CONVERT_HINT = ("convert it to plain glTF first: `gltf-transform cp in.glb out.glb`, or "
                "export from Blender without Draco compression")
COMPONENT_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16,
                    5125: np.uint32, 5126: np.float32}
COMPONENT_COUNTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def read_gltf(path: Path) -> tuple[dict, bytes | None]:
    """(glTF JSON, GLB binary chunk or None) of a .gltf or .glb file; UserError when the JSON
    is not readable (a GLB's chunks are parsed here: header, JSON chunk, optional BIN chunk)."""
    return parse_gltf(path.read_bytes(), path)


def parse_gltf(data: bytes, path: Path) -> tuple[dict, bytes | None]:
    """read_gltf of the file's bytes `data` (`path` names it in errors)."""
    binary = None
    if data[:4] == b"glTF":
        if len(data) < 20:
            raise UserError(f"{path}: corrupt GLB (shorter than its header)")
        json_length, json_kind = struct.unpack("<I4s", data[12:20])
        if json_kind != b"JSON":
            raise UserError(f"{path}: corrupt GLB (first chunk is not JSON)")
        text = data[20:20 + json_length]
        rest = 20 + json_length
        if rest + 8 <= len(data):
            bin_length, bin_kind = struct.unpack("<I4s", data[rest:rest + 8])
            if bin_kind == b"BIN\x00":
                binary = data[rest + 8:rest + 8 + bin_length]
    else:
        text = data
    try:
        gltf = json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise UserError(f"{path}: cannot read it as glTF (its JSON is not readable)") from None
    if not isinstance(gltf, dict):
        raise UserError(f"{path}: cannot read it as glTF (its JSON is not an object)")
    return gltf, binary


def uses_draco(gltf: dict) -> bool:
    """Whether the glTF declares (extensionsRequired/extensionsUsed) or uses Draco compression.
    Malformed JSON (a list where an object belongs, ...) is not judged here: trimesh says."""
    def items(value) -> list:
        return value if isinstance(value, list) else []

    for key in ("extensionsRequired", "extensionsUsed"):
        if DRACO in items(gltf.get(key)):
            return True
    for mesh in items(gltf.get("meshes")):
        for prim in items(mesh.get("primitives") if isinstance(mesh, dict) else None):
            extensions = prim.get("extensions") if isinstance(prim, dict) else None
            if isinstance(extensions, dict) and DRACO in extensions:
                return True
    return False


def decompressed_glb(path: str | Path, trusted: bool = False) -> bytes | None:
    """None when `path` does not use Draco; else the asset as a GLB without Draco."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
    except OSError:
        return None                        # the loader says what is wrong with the file
    if head != b"glTF" and path.suffix.lower() != ".gltf":
        return None
    try:
        gltf, binary = read_gltf(path)
    except UserError:
        return None                        # not readable glTF JSON: trimesh says so
    if not uses_draco(gltf):
        return None
    try:
        import DracoPy
    except ImportError:
        raise UserError(f"{path}: compressed with {DRACO} and DracoPy (the Draco decoder) is not "
                        f"installed; `pip install DracoPy`, or {CONVERT_HINT}") from None
    try:
        return _decompress(path, gltf, binary, DracoPy, trusted)
    except UserError:
        raise
    except Exception as exc:              # corrupt Draco data, indices past the buffers, ...
        reason = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else type(exc).__name__
        raise UserError(f"{path}: cannot decode its {DRACO} data ({reason}); {CONVERT_HINT}") from None


def buffer_data(path: Path, gltf: dict, binary: bytes | None, trusted: bool = False) -> list[bytes]:
    """The bytes of every buffer: the GLB binary chunk, a data: URI or a file beside `path`
    (in its folder unless `trusted`: baker.gltf.uris)."""
    out = []
    buffers = gltf.get("buffers") or []
    if not isinstance(buffers, list):
        raise UserError(f"{path}: cannot read it as glTF ('buffers' is not a list)")
    for i, buf in enumerate(buffers):
        uri = buf.get("uri") if isinstance(buf, dict) else None
        if uri is not None and not isinstance(uri, str):
            raise UserError(f"{path}: buffer {i} has a uri that is not text")
        if uri is None:
            if binary is None:
                raise UserError(f"{path}: buffer {i} has no data (no uri and no GLB binary chunk)")
            out.append(binary)
        elif uri.startswith("data:"):
            try:
                out.append(base64.b64decode(uri.split(",", 1)[1]))
            except (ValueError, IndexError):
                raise UserError(f"{path}: buffer {i} has a data: URI that is not base64") from None
        else:                              # a file in the asset's folder (baker.gltf.uris)
            length = buf.get("byteLength")
            if not isinstance(length, int) or isinstance(length, bool) or length < 0:
                raise UserError(f"{path}: buffer {i} declares no byteLength")
            out.append(read_uri(path, uri, f"buffer {i}", length, trusted, exact=True))
    return out


def _decompress(path: Path, gltf: dict, binary: bytes | None, DracoPy, trusted: bool) -> bytes:
    buffers = buffer_data(path, gltf, binary, trusted)
    views = gltf.get("bufferViews") or []
    accessors = gltf.get("accessors") or []

    # one new binary: every old buffer (4-byte aligned), then the decoded accessors
    blob = bytearray()
    starts = []
    for data in buffers:
        starts.append(len(blob))
        blob += data
        blob += b"\0" * (-len(blob) % 4)
    for view in views:
        view["byteOffset"] = starts[view.get("buffer", 0)] + view.get("byteOffset", 0)
        view["buffer"] = 0

    def append_accessor(index: int, values: np.ndarray) -> None:
        accessor = accessors[index]
        dtype = COMPONENT_DTYPES[accessor["componentType"]]
        width = COMPONENT_COUNTS[accessor.get("type", "SCALAR")]
        values = np.asarray(values)
        if accessor.get("normalized") and values.dtype.kind == "f" and np.dtype(dtype).kind != "f":
            values = np.round(values * np.iinfo(dtype).max)
        data = np.ascontiguousarray(values.reshape(-1, width).astype(dtype)).tobytes()
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        blob.extend(data)
        blob.extend(b"\0" * (-len(blob) % 4))
        accessor["bufferView"] = len(views) - 1
        accessor["byteOffset"] = 0
        accessor["count"] = len(values.reshape(-1, width))

    decoded = {}
    for mesh in gltf.get("meshes") or []:
        for prim in mesh.get("primitives") or []:
            ext = (prim.get("extensions") or {}).pop(DRACO, None)
            if ext is None:
                continue
            if not prim.get("extensions"):
                prim.pop("extensions", None)
            key = ext["bufferView"]
            if key not in decoded:
                view = views[key]
                start = view["byteOffset"]
                decoded[key] = DracoPy.decode(bytes(blob[start:start + view["byteLength"]]))
            draco = decoded[key]
            if "indices" in prim:
                append_accessor(prim["indices"], np.asarray(draco.faces).reshape(-1))
            for name, unique_id in (ext.get("attributes") or {}).items():
                if name not in (prim.get("attributes") or {}):
                    continue
                attribute = draco.get_attribute_by_unique_id(unique_id)
                if attribute is None or attribute.get("data") is None:
                    raise UserError(f"{path}: its {DRACO} data has no attribute {unique_id} ({name})")
                append_accessor(prim["attributes"][name], attribute["data"])

    for key in ("extensionsRequired", "extensionsUsed"):
        if key in gltf:
            gltf[key] = [e for e in gltf[key] if e != DRACO]
            if not gltf[key]:
                del gltf[key]
    gltf["buffers"] = [{"byteLength": len(blob)}]
    gltf["bufferViews"] = views
    text = json.dumps(gltf, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 4)
    total = 12 + 8 + len(text) + 8 + len(blob)
    return b"".join([struct.pack("<4sII", b"glTF", 2, total),
                     struct.pack("<I4s", len(text), b"JSON"), text,
                     struct.pack("<I4s", len(blob), b"BIN\x00"), bytes(blob)])
