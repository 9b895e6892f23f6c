"""Reading a bundle's mesh.glb back (written by baker.gltf.writer), and what a baked Mesh's
glTF source says about each face corner.

`load_bundle_mesh(path)`: the flattened world-space mesh the maps belong to.  Its vertices are
those of the baked primitives (`extras.vismap.baked_primitives`; a glTF without that record:
every triangle primitive with the UV set) in the order the bake met them: the default scene depth
first, children in order, each node's primitives in order; within a primitive its vertices as
stored.  Positions are the node's world transform applied in float64 and rounded to float32 as
the bake did (baker.pipeline.bake.prepare_mesh), so they re-rasterise to the very texels baked.
`visual.uv`: each primitive's baked set (its texCoord in `baked_primitives`; TEXCOORD_0 without
the record) plus `_VISMAP_UV_OFFSET` where present.

`read_look(path, mesh)`: per-face material, base colour (factor, texture decoded from sRGB to
linear), the base-colour UVs (KHR_texture_transform applied), COLOR_0, doubleSided and the
cut-out rule (alphaMode, the bake's cutoff: baker.gltf.look.alpha_mode), for those faces and
vertices.  A primitive without a material shows glTF's default material (base colour
1) times its COLOR_0; without COLOR_0 either, the seed's grey (plain_look when every primitive is
so).  A required extension (extensionsRequired) the viewer does not show is named in one line,
and so are BLEND materials (drawn as MASK at 0.5, as baked: the viewer does not blend).

`frame_uvs(mesh)`, `source_tangents(mesh)`: per face corner of a baked baker.meshes.mesh.Mesh, the UVs
that define its tangent frame by glTF's rule and the source's own TANGENT, for baker.meshes.tangents.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..common.errors import UserError
from ..common.progress import warn
from .texture_image import decode_texture
from .look import (CLAMP, LINEAR, MIRROR, NEAREST, REPEAT, Look, MaterialLook, Sampler, plain_look,
                   texture_transform, unshown_extensions, alpha_mode)
from ..common.shading_models import DEFAULT_ALBEDO

VM_KEY = "vismap"
UV_OFFSET = "_VISMAP_UV_OFFSET"


def _bundle_primitives(path: Path):
    """(GltfSource, baked UV set, the primitives that were baked, in load order)."""
    from .source import load_source

    try:
        source = load_source(path)
    except UserError as exc:
        raise UserError(f"{path}: unreadable mesh ({str(exc).removeprefix(f'{path}: ')})") from None
    extras = source.doc.get("extras")
    record = extras.get(VM_KEY) if isinstance(extras, dict) else None
    record = record if isinstance(record, dict) else {}
    baked = record.get("baked_primitives")
    if isinstance(baked, list):         # [node, mesh, primitive, texCoord]
        chosen = {tuple(b[:3]): b[3] for b in baked if isinstance(b, list) and len(b) == 4}
    else:                               # another tool's glTF: every primitive with TEXCOORD_0
        chosen = {(p.node, p.mesh, p.primitive): 0 for p in source.primitives}
    prims = [(p, chosen[p.node, p.mesh, p.primitive]) for p in source.primitives
             if (p.node, p.mesh, p.primitive) in chosen and len(p.triangles)
             and f"TEXCOORD_{chosen[p.node, p.mesh, p.primitive]}" in p.attributes]
    if not prims:
        raise UserError(f"{path}: no triangle primitive with the baked UVs (not a vismap "
                        "bundle mesh; bake it again)")
    return source, prims


def _baked_uvs(p, texcoord: int) -> np.ndarray:
    uv = p.uvs(texcoord)
    offset = p.attributes.get(UV_OFFSET)
    if offset is not None:
        uv = uv + offset.floats()[:, :2] * [1, -1]
    return uv


@dataclass
class BundleArrays:
    """mesh.glb's flattened baked primitives as numpy arrays (what load_bundle_mesh wraps)."""

    vertices: np.ndarray              # (n, 3) float64, world space, float32-exact
    faces: np.ndarray                 # (m, 3) int64, counter-clockwise
    normals: np.ndarray | None        # (n, 3) unit world normals, None when a primitive has none
    uv: np.ndarray                    # (n, 2) the baked UVs (v up)


def load_bundle_arrays(path: Path) -> BundleArrays:
    """mesh.glb as flattened arrays (see the module doc), without trimesh."""
    path = Path(path)
    _, prims = _bundle_primitives(path)
    vertices, faces, normals, uvs, offset = [], [], [], [], 0
    for p, texcoord in prims:
        vertices.append(p.world_positions())
        faces.append(p.world_faces() + offset)
        normals.append(p.world_normals())
        uvs.append(_baked_uvs(p, texcoord))
        offset += p.count
    vertices = np.concatenate(vertices).astype(np.float32)
    if not np.isfinite(vertices).all():
        raise UserError(f"{path}: vertices are NaN or infinite (a corrupt mesh; bake it again)")
    normals = np.concatenate(normals) if all(n is not None for n in normals) else None
    return BundleArrays(vertices.astype(np.float64), np.concatenate(faces).astype(np.int64),
                        normals, np.concatenate(uvs))


def load_bundle_mesh(path: Path):
    """mesh.glb as one flattened trimesh.Trimesh with the baked UVs (see the module doc)."""
    import trimesh

    a = load_bundle_arrays(path)
    return trimesh.Trimesh(vertices=a.vertices, faces=a.faces, vertex_normals=a.normals,
                           process=False, visual=trimesh.visual.TextureVisuals(uv=a.uv))


def load_bundle_tangents(path: Path) -> np.ndarray | None:
    """(n, 4) world-space TANGENT of mesh.glb per vertex of `load_bundle_mesh(path)` (unit xyz,
    w = ±1 with a mirroring node's flip), or None when a baked primitive has none: the frames
    that bent_normals_tangent.* is expressed in."""
    _, prims = _bundle_primitives(Path(path))
    out = []
    for p, _ in prims:
        raw = p.attributes.get("TANGENT")
        if raw is None:
            return None
        t = raw.floats()
        xyz = t[:, :3] @ p.matrix[:3, :3].T
        length = np.linalg.norm(xyz, axis=1, keepdims=True)
        xyz = np.divide(xyz, length, out=np.zeros_like(xyz), where=length > 0)
        out.append(np.column_stack([xyz, t[:, 3] * (-1.0 if p.mirrored else 1.0)]))
    return np.concatenate(out)


def _texture(source, index, cache: dict, srgb: bool = True,
             reduce: bool = False) -> np.ndarray | None:
    """(H, W, 4) float32 linear RGBA of texture `index` (row 0 = top), None when undecodable;
    bounded by its declared size (baker.gltf.texture_image).  srgb=False: RGB as stored (a
    normal map's data).  reduce: at most what the viewer draws."""
    textures, images = source.doc.get("textures", []), source.doc.get("images", [])
    try:
        image_index = textures[index]["source"]
        image = images[image_index]
    except (IndexError, KeyError, TypeError):
        return None
    key = (image_index, srgb, reduce)     # one image may be read as colour and as data
    if key in cache:
        return cache[key]
    data = None
    if "bufferView" in image:
        view = source.doc["bufferViews"][image["bufferView"]]
        buf = source.buffers[view.get("buffer", 0)]
        start = view.get("byteOffset", 0)
        data = bytes(buf[start:start + view["byteLength"]])
    elif "uri" in image:
        from .uris import image_data

        data = image_data(source.path, image["uri"], getattr(source, "trust_uris", False))[0]
    rgba = None if data is None else decode_texture(data, f"{source.path}: image {image_index}",
                                                    srgb=srgb, reduce=reduce)
    cache[key] = rgba
    return rgba


def _sampler(doc: dict, texture_index) -> Sampler:
    """The glTF sampler of texture `texture_index` (glTF's defaults where it says nothing)."""
    try:
        sampler = doc["samplers"][doc["textures"][texture_index]["sampler"]]
        sampler.get
    except (KeyError, IndexError, TypeError, AttributeError):
        return Sampler()

    def pick(key, allowed, default):
        value = sampler.get(key)
        return value if value in allowed else default

    wraps = (REPEAT, CLAMP, MIRROR)
    return Sampler(pick("magFilter", (NEAREST, LINEAR), LINEAR), pick("wrapS", wraps, REPEAT),
                   pick("wrapT", wraps, REPEAT))


def _material_look(path: Path, source, k: int, cache: dict, reduce: bool = False) -> MaterialLook:
    """MaterialLook of glTF material `k`; UserError for a malformed one.  reduce: the base
    colour at most what the viewer draws (else its full size: the bake's cut-outs)."""
    try:
        mat = source.doc["materials"][k]
        pbr = mat.get("pbrMetallicRoughness", {})
        factor = tuple(float(x) for x in pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0]))
        tex = pbr.get("baseColorTexture")
        if len(factor) != 4 or not np.isfinite(factor).all() or (tex is not None and not isinstance(tex, dict)):
            raise ValueError("baseColorFactor or baseColorTexture malformed")
        texture = None if tex is None else _texture(source, tex.get("index"), cache, reduce=reduce)
        mode, cutoff = alpha_mode(mat)
        return MaterialLook(str(mat.get("name", f"material {k}")), factor, texture,
                            bool(mat.get("doubleSided", False)),
                            None if texture is None else _sampler(source.doc, tex.get("index")), mode, cutoff)
    except (AttributeError, KeyError, IndexError, TypeError, ValueError) as exc:
        raise UserError(f"{path}: material {k} is malformed ({str(exc)[:80]})") from None


def _colour_uvs(path: Path, p, material: dict, k: int) -> np.ndarray | None:
    """(count, 2) base-colour UVs (v up) of primitive `p` under material `k`: its baseColorTexture's
    set with KHR_texture_transform applied (in glTF's v-down UVs, then flipped); None without
    that set.  An affine map of UVs commutes with the interpolation across a face, so mapping
    the vertices' UVs is exact."""
    info = material.get("pbrMetallicRoughness", {}).get("baseColorTexture")
    try:
        uv_set, matrix = texture_transform(info)
    except (AttributeError, TypeError, ValueError) as exc:
        raise UserError(f"{path}: material {k} is malformed ({str(exc)[:80]})") from None
    return transformed_uvs(p, uv_set, matrix)


def transformed_uvs(p, uv_set: int, matrix) -> np.ndarray | None:
    """(count, 2) UVs (v up) of primitive p's set `uv_set` under a glTF texture transform
    (a 2×3 matrix in glTF's v-down UVs, or None); None without that set."""
    raw = p.attributes.get(f"TEXCOORD_{uv_set}")
    if raw is None:
        return None
    uv = raw.floats()[:, :2]
    if matrix is not None:
        uv = uv @ matrix[:, :2].T + matrix[:, 2]
    return np.column_stack([uv[:, 0], 1.0 - uv[:, 1]])


def _say_unshown(path: Path, doc: dict, report) -> None:
    names = unshown_extensions(doc)
    if not names:
        return
    line = (f"{path}: warning: the asset requires {', '.join(names)}, which the viewer does not "
            f"show; it is drawn without {'it' if len(names) == 1 else 'them'}")
    warn(line, report)


def read_look(path: Path, mesh, report=None) -> Look:
    """The asset's materials for the faces and vertices of `mesh` (= load_bundle_mesh(path)).
    report(line), when given, is told of required extensions the viewer does not show (else
    they are said on stderr)."""
    path = Path(path)
    source, prims = _bundle_primitives(path)
    prims = [p for p, _ in prims]
    n = sum(p.count for p in prims)
    m = sum(len(p.triangles) for p in prims)
    if n != len(mesh.vertices) or m != len(mesh.faces):
        raise UserError(f"{path}: {n} vertices and {m} faces, the mesh given has "
                        f"{len(mesh.vertices)} and {len(mesh.faces)}")
    _say_unshown(path, source.doc, report)
    extras = source.doc.get("extras")
    record = extras.get(VM_KEY, {}) if isinstance(extras, dict) else {}
    added = set(record.get("added_materials", [])) if isinstance(record, dict) else set()
    materials = source.doc.get("materials", [])
    if all((p.material is None or p.material in added) and "COLOR_0" not in p.attributes for p in prims):
        return plain_look(n, m)
    looks: list[MaterialLook] = []
    index: dict = {}
    cache: dict = {}
    face_material = np.zeros(m, np.int32)
    colour_uv = np.zeros((n, 2), np.float32)
    vertex_colour = np.ones((n, 4), np.float32)
    v0 = f0 = 0
    for p in prims:
        colour = p.attributes.get("COLOR_0")
        k = p.material if p.material is not None and p.material not in added else None
        key = k if k is not None else ("vertex colours" if colour is not None else None)
        if key not in index:
            if k is not None:
                looks.append(_material_look(path, source, k, cache, reduce=True))
            elif colour is not None:         # COLOR_0 × glTF's default material (base colour 1)
                looks.append(MaterialLook("default, vertex colours", (1.0, 1.0, 1.0, 1.0)))
            else:                            # neither material nor COLOR_0: the seed's grey
                looks.append(MaterialLook("default", (DEFAULT_ALBEDO, DEFAULT_ALBEDO, DEFAULT_ALBEDO, 1.0)))
            index[key] = len(looks) - 1
        face_material[f0:f0 + len(p.triangles)] = index[key]
        if k is not None and looks[index[key]].texture is not None:
            uv = _colour_uvs(path, p, materials[k], k)
            if uv is not None:
                colour_uv[v0:v0 + p.count] = uv
        if colour is not None:
            c = colour.floats()
            vertex_colour[v0:v0 + p.count, :c.shape[1]] = c
        v0 += p.count
        f0 += len(p.triangles)
    blend = [m.name for m in looks if m.alpha_mode == "BLEND"]
    if blend:   # what the viewer does not show: BLEND is drawn as the bake's rays see it
        warn(f"{path}: note: BLEND material {', '.join(blend)[:80]} drawn as MASK at alpha 0.5, "
             "as baked (not blended)", report)
    return Look(material=face_material, colour_uv=colour_uv, vertex_colour=vertex_colour,
                materials=looks)


def frame_uvs(mesh) -> np.ndarray:
    """(m, 3, 2) per face corner of a baked baker.meshes.mesh.Mesh: the UVs (v up) that define its
    tangent frame by glTF's rule: the set of its material's normalTexture (texCoord), else
    TEXCOORD_0, else the baked UVs."""
    out = np.asarray(mesh.uvs, np.float64)[mesh.faces]
    source = getattr(mesh, "source", None)
    if source is None:
        return out
    materials = source.doc.get("materials", [])
    for i, p in enumerate(source.primitives):
        sel = mesh.face_primitive == i
        if not sel.any():
            continue
        normal_texture = materials[p.material].get("normalTexture") if p.material is not None else None
        uv = p.uvs(normal_texture.get("texCoord", 0) if normal_texture else 0)
        if uv is not None:
            out[sel] = uv[mesh.corner_vertex[sel]]
    return out


def source_tangents(mesh) -> np.ndarray | None:
    """(m, 3, 4) world-space TANGENT of the source per face corner (unit xyz, w = ±1 flipped by
    a mirroring node), NaN for faces whose primitive has none; None when no primitive has one.
    write_glb keeps these primitives' TANGENT, so tangent-space maps should use these frames."""
    source = getattr(mesh, "source", None)
    if source is None or not any("TANGENT" in p.attributes for p in source.primitives):
        return None
    out = np.full((len(mesh.faces), 3, 4), np.nan)
    for i, p in enumerate(source.primitives):
        sel = mesh.face_primitive == i
        if "TANGENT" not in p.attributes or not sel.any():
            continue
        t = p.attributes["TANGENT"].floats()
        linear = p.matrix[:3, :3]
        xyz = t[:, :3] @ linear.T
        xyz /= np.maximum(np.linalg.norm(xyz, axis=1, keepdims=True), 1e-30)
        w = np.where(t[:, 3] < 0, -1.0, 1.0) * np.sign(np.linalg.det(linear) or 1.0)
        out[sel] = np.column_stack([xyz, w])[mesh.corner_vertex[sel]]
    return out
