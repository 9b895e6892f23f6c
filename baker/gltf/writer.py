"""The bundle's mesh.glb: the source asset plus the occlusion texture (`write_glb`); gltf.readback
reads it back as the flattened mesh the maps belong to and the look the viewer shows.

For a glTF source (a Mesh with `source`, baker.gltf.source) the file is the source document
with its nodes, hierarchy, names, transforms, cameras, skins, animations, materials, textures,
samplers, extras and extensions as they were (external and data: images embedded), and:
  * every baked primitive instance re-indexed: one output vertex per distinct (source vertex,
    baked vertex) pair (and TANGENT, where written), in the source's vertex order where no
    source vertex is split (glb.in_source_order), else in the order of their first corner;
    every source attribute copied verbatim (same component type), morph targets too; NORMAL =
    the normals baked with (back in the node's space) where the source had none; a mesh used by
    several nodes is copied so that each node's instance has its own UVs (de-instanced); strips
    and fans become triangles; degenerate faces the bake dropped are gone;
  * UVs: a generated atlas is a new set TEXCOORD_k, k per material the first set index none of
    its primitives uses (glTF numbers a primitive's sets from 0 without gaps, so a primitive
    with fewer sets gets the atlas under the missing numbers too: a box without UVs beside a
    floor with TEXCOORD_0 and 1 gets TEXCOORD_0 = the atlas, the floor TEXCOORD_2);
    kept source UVs are not touched (k = the set baked; charts the bake moved by whole tiles
    carry their integer offset in the attribute `_VISMAP_UV_OFFSET`, only when one is not 0);
  * the occlusion texture (ao.png's 16-bit grey image) with `texCoord: k` on every material a
    baked primitive uses (one new material, the glTF default one, for primitives without; a
    material also used by a primitive that was not baked is copied; an occlusionTexture that was
    there is replaced, and said so through `report`);
  * `extras.vismap`: the record (`texCoord`, `baked_primitives` [node, mesh, primitive,
    texCoord] in load order, the bundle's files, materials added, occlusion textures replaced).
  * a --from bake's normal map (normal.png, 16-bit RGB, LOW's tangent space) as the
    `normalTexture` of the same materials, with the same texCoord (a material's own is replaced,
    and said so through `report`);
  * TANGENT from `corner_tangents` ((m, 3, 4) world space, w = ±1) where the source has none
    (local space, unit xyz; vertices split where corners disagree); a primitive with its own
    TANGENT keeps it (gltf.readback.source_tangents gives those per corner).
Other sources get one node and one mesh named after the file, with the baked mesh's positions,
normals and UVs (TEXCOORD_0), in its vertex order where the tangents split no vertex, and one
material (white, metallic 0, rough 1, the AO).
Accessors referenced only by what was rewritten are dropped; references to accessors are followed
from primitives, skins, animations and EXT_mesh_gpu_instancing, not from other extensions.  A
source whose document breaks the writer (a broken reference the bake did not need) gets the
single-node file instead, said through `report`.

The binary side (buffers, accessors, the GLB container, corners made vertices) is gltf.glb.

Length: about 390 lines, because rewriting a document is one pass over its parts (primitives,
materials, images, the accessors and views they keep).
"""

from __future__ import annotations

import copy
import struct
from pathlib import Path

import numpy as np

from .glb import (FLOAT, Binary, glb_bytes, in_source_order, index_accessor, local_tangents,
                  tangent_columns, unique_corners)
from .readback import UV_OFFSET, VM_KEY
from .uris import image_data

AO_NAME = "vismap_ao"
NORMAL_NAME = "vismap_normal"
BUNDLE_FILES = {"visibility": "visibility.exr", "ao": "ao.png", "bent_normals": "bent_normals.png",
                "record": "bake.json"}


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_COLOUR_CHUNKS = (b"gAMA", b"cHRM", b"sRGB", b"iCCP")


def _ao_png_bytes(ao_png: Path, header: bytes = b"\x10\x00", kind_name: str = "grey") -> bytes:
    """ao.png's bytes without its colour chunks (glTF reads occlusion from R, which a grey PNG
    gives, and as linear whatever the PNG says): the chunks are dropped, nothing is re-encoded
    (a 4096² AO is 100 MB of pixels; Pillow took 2 s to compress it again).  header: the IHDR's
    bit depth and colour type expected (16-bit grey; b"\x10\x02" for normal.png's 16-bit RGB)."""
    data = Path(ao_png).read_bytes()
    if not data.startswith(_PNG_SIGNATURE):
        raise ValueError(f"{ao_png}: not a PNG")
    out, at = [_PNG_SIGNATURE], len(_PNG_SIGNATURE)
    while at + 12 <= len(data):
        (length,) = struct.unpack(">I", data[at:at + 4])
        kind, end = data[at + 4:at + 8], at + 12 + length
        if end > len(data):
            raise ValueError(f"{ao_png}: truncated PNG chunk {kind!r}")
        if kind == b"IHDR" and data[at + 16:at + 18] != header:     # bit depth, colour type
            raise ValueError(f"{ao_png}: expected a 16-bit {kind_name} PNG")
        if kind not in _COLOUR_CHUNKS:
            out.append(data[at:end])
        at = end
        if kind == b"IEND":
            break
    return b"".join(out)


def write_glb(path: Path, mesh, ao_png: Path, asset=None, corner_tangents=None, report=None,
              normal_png: Path | None = None) -> None:
    """Write mesh.glb (see the module doc).  mesh: trimesh.Trimesh with the baked UVs (used when
    `asset` is None); asset: the baker.meshes.mesh.Mesh as baked; corner_tangents: (m, 3, 4) world-space
    tangents of `asset`'s faces, or None; report(line): told what was replaced; normal_png: a
    --from bake's normal map, the materials' normalTexture."""
    ao = _ao_png_bytes(ao_png)
    normal = None if normal_png is None else _ao_png_bytes(normal_png, b"\x10\x02", "RGB")
    doc = None
    if asset is not None and getattr(asset, "source", None) is not None:
        try:
            doc, binary = _source_asset(asset, ao, corner_tangents, report, normal)
        except (KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
            # a reference the bake did not need is broken (a skin's, an animation's accessor):
            # the bundle still gets the baked mesh, and says why the asset is not kept
            reason = f"{type(exc).__name__}: {str(exc)[:100]}"
            if report:
                report(f"{asset.source.path}: the source asset cannot be written back ({reason}); "
                       "mesh.glb holds the baked mesh alone")
    if doc is None:
        doc, binary = _single_node(mesh, asset, ao, corner_tangents, normal)
    elif report:
        report(_uv_line(doc["extras"][VM_KEY]))
    Path(path).write_bytes(glb_bytes(doc, binary))


def _uv_line(record: dict) -> str:
    """Where mesh.glb's occlusion texture reads its UVs: a generated atlas's new set(s), or the
    source set baked into."""
    sets = sorted({b[3] for b in record["baked_primitives"]})
    names = " and ".join(f"TEXCOORD_{k}" for k in sets)
    if record["uv_set_generated"]:
        return (f"mesh.glb: the atlas is a new UV set, {names} (the occlusion texture's "
                "texCoord); the asset's own UV sets and textures are kept as they were")
    return f"mesh.glb: the occlusion texture uses the asset's {names}"


def _record(texcoords: list[int], generated: bool, baked: list, **more) -> dict:
    """extras.vismap: `baked_primitives` [node, mesh, primitive, texCoord of the baked UVs]."""
    return {"version": 1, "texCoord": texcoords[0] if len(texcoords) == 1 else texcoords,
            "uv_set_generated": generated,
            "baked_primitives": baked, "bundle": BUNDLE_FILES,
            "conventions": "occlusion = ao.png (V, linear); baked vertices = the baked primitives' "
                           "vertices in this order", **more}


def _single_node(tm, asset, ao: bytes, corner_tangents, normal: bytes | None = None):
    """One node, one mesh, one material: positions, normals, baked UVs as TEXCOORD_0, the AO."""
    if asset is not None:
        vertices, faces, normals, uvs, name = (asset.vertices, asset.faces, asset.normals,
                                               asset.uvs, asset.name)
    else:
        vertices, faces = tm.vertices, tm.faces
        normals, uvs, name = tm.vertex_normals, tm.visual.uv, "mesh"
    faces = np.asarray(faces, np.int64)
    if corner_tangents is None:      # the baked vertices as they are
        source, inverse = np.arange(len(vertices)), faces
    else:                            # split where corners' tangents disagree
        corner_tangents = np.asarray(corner_tangents, np.float64).reshape(-1, 4)
        first, inverse = in_source_order(*unique_corners([faces.reshape(-1)],
                                                         tangent_columns(corner_tangents)),
                                         faces.reshape(-1))
        source = faces.reshape(-1)[first]
    binary = Binary()
    n = np.asarray(normals, np.float64)[source]
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    uv = np.asarray(uvs, np.float64)[source]
    attributes = {"POSITION": binary.accessor(np.asarray(vertices)[source], FLOAT, "VEC3", bounds=True),
                  "NORMAL": binary.accessor(n, FLOAT, "VEC3"),
                  "TEXCOORD_0": binary.accessor(np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]), FLOAT, "VEC2")}
    if corner_tangents is not None:
        attributes["TANGENT"] = binary.accessor(local_tangents(corner_tangents[first], np.eye(4)),
                                                FLOAT, "VEC4")
    ao_view = binary.view(ao)
    doc = {
        "asset": {"version": "2.0", "generator": "vismap"},
        "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"name": name, "mesh": 0}],
        "meshes": [{"name": name, "primitives": [{
            "attributes": attributes, "indices": index_accessor(binary, inverse, len(source)),
            "material": 0, "mode": 4}]}],
        "materials": [{"name": AO_NAME, "pbrMetallicRoughness": {
            "baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0},
            "occlusionTexture": {"index": 0, "texCoord": 0}}],
        "textures": [{"name": AO_NAME, "source": 0}],
        "images": [{"name": AO_NAME, "bufferView": ao_view, "mimeType": "image/png"}],
        "extras": {VM_KEY: _record([0], False, [[0, 0, 0, 0]], added_materials=[0])},
    }
    if normal is not None:
        doc["images"].append({"name": NORMAL_NAME, "bufferView": binary.view(normal),
                              "mimeType": "image/png"})
        doc["textures"].append({"name": NORMAL_NAME, "source": 1})
        doc["materials"][0]["normalTexture"] = {"index": 1, "texCoord": 0}
    doc.update(accessors=binary.accessors, bufferViews=binary.views,
               buffers=[{"byteLength": len(binary.data)}])
    return doc, binary.data


def _source_asset(asset, ao: bytes, corner_tangents, report, normal: bytes | None = None):
    """The source document with re-indexed baked primitives and the occlusion texture."""
    src = asset.source
    doc = copy.deepcopy(src.doc)
    binary = Binary()
    kept_views: dict[int, int] = {}
    kept_accessors: dict[int, int] = {}

    def keep_view(i: int) -> int:
        if i not in kept_views:
            view = src.doc["bufferViews"][i]
            data = src.buffers[view.get("buffer", 0)]
            start = view.get("byteOffset", 0)
            kept_views[i] = binary.view(data[start:start + view["byteLength"]], view.get("target"),
                                        view.get("byteStride"), base=view)
        return kept_views[i]

    def keep_accessor(i: int) -> int:
        if i not in kept_accessors:
            acc = copy.deepcopy(src.doc["accessors"][i])
            if "bufferView" in acc:
                acc["bufferView"] = keep_view(acc["bufferView"])
            for part in ("indices", "values"):
                if "sparse" in acc and "bufferView" in acc["sparse"].get(part, {}):
                    acc["sparse"][part]["bufferView"] = keep_view(acc["sparse"][part]["bufferView"])
            binary.accessors.append(acc)
            kept_accessors[i] = len(binary.accessors) - 1
        return kept_accessors[i]

    meshes = doc.get("meshes", [])
    generated = asset.uv_set is None
    owner: dict[int, int] = {}
    entries = []                                 # (source primitive, its faces, output primitive)
    order = np.argsort(asset.face_primitive, kind="stable")
    bounds = np.searchsorted(asset.face_primitive[order], np.arange(len(src.primitives) + 1))
    for i, sp in enumerate(src.primitives):
        faces = order[bounds[i]:bounds[i + 1]]
        if not len(faces):
            continue            # every face degenerate: the primitive stays as it was
        mi = sp.mesh
        if owner.setdefault(mi, sp.node) != sp.node:     # another node's instance: its own copy
            if doc["nodes"][sp.node]["mesh"] == mi:
                meshes.append(copy.deepcopy(src.doc["meshes"][mi]))
                doc["nodes"][sp.node]["mesh"] = len(meshes) - 1
            mi = doc["nodes"][sp.node]["mesh"]
        entries.append((sp, faces, mi, meshes[mi]["primitives"][sp.primitive]))
    rewritten = {(mi, sp.primitive) for sp, _, mi, _ in entries}
    added = _assign_materials(doc, [e[3] for e in entries], rewritten)
    # the atlas' set: per material, the first set index none of its primitives uses (glTF wants
    # a primitive's sets numbered from 0 without gaps: one with fewer sets gets the atlas under
    # the missing numbers too)
    first_free = [min(set(range(len(sp.uv_sets()) + 1)) - set(sp.uv_sets())) for sp, *_ in entries]
    texcoords: dict[int, int] = {}
    for (sp, _, _, prim), k in zip(entries, first_free):
        m = prim["material"]
        texcoords[m] = max(texcoords.get(m, 0), k) if generated else asset.uv_set
    baked = []
    for (sp, faces, mi, prim), k in zip(entries, first_free):
        tangents = None if corner_tangents is None or "TANGENT" in sp.attributes else \
            np.asarray(corner_tangents, np.float64)[faces]
        texcoord = texcoords[prim["material"]]
        _rewrite(binary, prim, sp, asset, faces, tangents,
                 range(k, texcoord + 1) if generated else [texcoord], generated)
        baked.append([sp.node, mi, sp.primitive, texcoord])
    baked_prims = [e[3] for e in entries]

    for mi, mesh in enumerate(meshes):          # everything else keeps its accessors
        for pi, prim in enumerate(mesh.get("primitives", [])):
            if (mi, pi) in rewritten:
                continue
            prim["attributes"] = {k: keep_accessor(a) for k, a in prim.get("attributes", {}).items()}
            if "indices" in prim:
                prim["indices"] = keep_accessor(prim["indices"])
            if "targets" in prim:
                prim["targets"] = [{k: keep_accessor(a) for k, a in t.items()} for t in prim["targets"]]
    for skin in doc.get("skins", []):
        if "inverseBindMatrices" in skin:
            skin["inverseBindMatrices"] = keep_accessor(skin["inverseBindMatrices"])
    for animation in doc.get("animations", []):
        for sampler in animation.get("samplers", []):
            sampler["input"], sampler["output"] = (keep_accessor(sampler["input"]),
                                                   keep_accessor(sampler["output"]))
    for node in doc.get("nodes", []):
        instancing = (node.get("extensions") or {}).get("EXT_mesh_gpu_instancing")
        if instancing:
            instancing["attributes"] = {k: keep_accessor(a) for k, a in instancing["attributes"].items()}
    for image in doc.get("images", []):
        if "bufferView" in image:
            image["bufferView"] = keep_view(image["bufferView"])
        elif "uri" in image:
            data, mime = image_data(src.path, image["uri"], src.trust_uris)
            del image["uri"]
            image["bufferView"] = binary.view(data)
            image.setdefault("mimeType", mime)

    images = doc.setdefault("images", [])
    images.append({"name": AO_NAME, "bufferView": binary.view(ao), "mimeType": "image/png"})
    textures = doc.setdefault("textures", [])
    textures.append({"name": AO_NAME, "source": len(images) - 1})
    replaced = _occlusion(doc, texcoords, len(textures) - 1)
    for name in replaced:
        if report:
            report(f"material {name}: its occlusionTexture is replaced by the baked AO (ao.png)")
    if normal is not None:
        images.append({"name": NORMAL_NAME, "bufferView": binary.view(normal), "mimeType": "image/png"})
        textures.append({"name": NORMAL_NAME, "source": len(images) - 1})
        for name in _occlusion(doc, texcoords, len(textures) - 1, "normalTexture"):
            if report:
                report(f"material {name}: its normalTexture is replaced by the baked normal map "
                       "(normal.png)")

    offsets = any(UV_OFFSET in p["attributes"] for p in baked_prims)
    record = _record(sorted(set(texcoords.values())), generated, baked, added_materials=added, replaced_occlusion=replaced,
                     **({"uv_offset_attribute": UV_OFFSET} if offsets else {}))
    extras = doc.get("extras", {})
    doc["extras"] = dict(extras, **{VM_KEY: record}) if isinstance(extras, dict) else \
        {VM_KEY: record, "source_extras": extras}
    for key in ("extensionsUsed", "extensionsRequired"):
        if key in doc:
            doc[key] = [e for e in doc[key] if e != "KHR_draco_mesh_compression"]
    doc.update(accessors=binary.accessors, bufferViews=binary.views,
               buffers=[{"byteLength": len(binary.data)}])
    for key in [k for k, v in doc.items() if isinstance(v, list) and not v]:
        del doc[key]             # glTF's arrays hold at least one item
    return doc, binary.data


def _rewrite(binary: Binary, prim: dict, sp, asset, faces: np.ndarray, tangents, sets,
             generated: bool) -> None:
    """Primitive `prim` (instance `sp`) as its baked faces: one vertex per (source, baked) pair,
    in the source's order where no source vertex is split (glb.in_source_order); the baked UVs
    as TEXCOORD_<each of sets> when generated, else in sets[0] as they are."""
    s = asset.corner_vertex[faces]
    b = asset.faces[faces]
    if sp.mirrored:                              # back to the source's winding
        s, b = s[:, ::-1], b[:, ::-1]
        tangents = None if tangents is None else tangents[:, ::-1]
    extra = []
    if tangents is not None:
        tangents = local_tangents(tangents.reshape(-1, 4), sp.matrix)
        extra = tangent_columns(tangents)
    first, inverse = in_source_order(*unique_corners([s.reshape(-1), b.reshape(-1)], extra),
                                     s.reshape(-1))
    out_s, out_b = s.reshape(-1)[first], b.reshape(-1)[first]
    attributes = {}
    for name, raw in sp.attributes.items():
        attributes[name] = binary.accessor(raw.values[out_s], raw.component_type, raw.type,
                                           raw.normalized, bounds=name == "POSITION")
    if "NORMAL" not in sp.attributes:
        n = np.asarray(asset.normals, np.float64)[out_b] @ sp.matrix[:3, :3]   # Mᵀ n, as rows
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        attributes["NORMAL"] = binary.accessor(n, FLOAT, "VEC3")
    uv = np.asarray(asset.uvs, np.float64)[out_b]
    if generated:
        index = binary.accessor(np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]), FLOAT, "VEC2")
        attributes.update({f"TEXCOORD_{k}": index for k in sets})
    else:
        offset = np.round(uv - sp.uvs(sets[0])[out_s])
        if (offset != 0).any():                  # charts moved by whole tiles for the bake
            attributes[UV_OFFSET] = binary.accessor(offset * [1, -1], FLOAT, "VEC2")
    if tangents is not None:
        attributes["TANGENT"] = binary.accessor(tangents[first], FLOAT, "VEC4")
    prim["attributes"] = attributes
    prim["indices"] = index_accessor(binary, inverse, len(first))
    if "mode" in prim:
        prim["mode"] = 4
    if sp.targets:
        prim["targets"] = [{name: binary.accessor(raw.values[out_s], raw.component_type, raw.type,
                                                  raw.normalized, bounds=name == "POSITION")
                            for name, raw in target.items()} for target in sp.targets]


def _assign_materials(doc: dict, baked_prims: list[dict], rewritten) -> list[int]:
    """Give every baked primitive a material of its own kind: the glTF default material (one, new)
    for those without, a copy for a material also used by a primitive that was not baked (which
    lacks the baked UVs).  Returns the materials added."""
    materials = doc.setdefault("materials", [])
    elsewhere = {p["material"] for mi, m in enumerate(doc.get("meshes", []))
                 for pi, p in enumerate(m.get("primitives", []))
                 if (mi, pi) not in rewritten and "material" in p}
    added, copies = [], {}
    for prim in baked_prims:
        m = prim.get("material")
        if m is None or m in elsewhere:
            if m not in copies:
                materials.append({"name": "vismap_default"} if m is None else copy.deepcopy(materials[m]))
                copies[m] = len(materials) - 1
                if m is None:
                    added.append(copies[m])
            m = copies[m]
        prim["material"] = m
    return added


def _occlusion(doc: dict, texcoords: dict[int, int], texture: int,
               slot: str = "occlusionTexture") -> list[str]:
    """The occlusion texture (or another `slot`) on each material of `texcoords` (material ->
    set); the names of those whose own texture in that slot it replaced."""
    materials, replaced = doc["materials"], []
    for m, k in sorted(texcoords.items()):
        if slot in materials[m]:
            replaced.append(str(materials[m].get("name", m)))
        materials[m][slot] = {"index": texture, "texCoord": k}
    return replaced
