"""What a baked Mesh's glTF materials say to the bake, per face corner: cut-outs (alphaMode MASK
and BLEND) for the rays (baker.rays.passes) and normal maps for the texels' shading normals
(baker.texels.normal_map).

`cutouts(mesh)` reads, for the faces whose primitive's material is MASK or BLEND, the cutoff
(baker.gltf.look.alpha_mode), the base-colour alpha at each corner (baseColorFactor alpha ×
COLOR_0 alpha), the base-colour UVs at each corner (its texCoord, KHR_texture_transform
applied: baker.gltf.readback's own reading, as the viewer shows the asset) and the texture's
alpha with its sampler.  `normal_textures(mesh)` reads each face's normalTexture: its UVs at the
corners (its texCoord, KHR_texture_transform applied), its `scale` and the texture's RGB as
stored (linear data, no sRGB decoding) with its sampler.  `read_normal_look(path, look)`: the same
maps for the viewer, per vertex of a bundle's mesh.glb (baker.gltf.look.NormalLook).
"""

from __future__ import annotations

import numpy as np

from ..common.errors import UserError
from .look import alpha_mode, texture_transform
from .look import NormalLook
from .readback import (_bundle_primitives, _colour_uvs, _material_look, _sampler, _texture,
                       load_bundle_tangents, transformed_uvs)


def cutouts(mesh) -> dict | None:
    """The RayPasses fields (baker.rays.passes) of the cut-out faces of a baked Mesh from a glTF
    source, plus "blend" and "mask": how many materials are BLEND and MASK.  None when no face's
    material is MASK or BLEND (or the mesh is not from a glTF file).  UserError for a malformed
    material."""
    source, face_primitive = getattr(mesh, "source", None), getattr(mesh, "face_primitive", None)
    if source is None or face_primitive is None or not len(source.primitives):
        return None
    materials = source.doc.get("materials") or []
    modes = {}
    for k in {p.material for p in source.primitives if p.material is not None}:
        try:
            modes[k] = alpha_mode(materials[k])
        except (AttributeError, IndexError, TypeError, ValueError) as exc:
            raise UserError(f"{source.path}: material {k} is malformed ({str(exc)[:80]})") from None
    if all(mode == "OPAQUE" for mode, _ in modes.values()):
        return None
    m = len(mesh.faces)
    cutoff = np.zeros(m, np.float32)
    corner_alpha = np.ones((m, 3), np.float32)
    corner_uv = np.zeros((m, 3, 2), np.float32)
    texture = np.full(m, -1, np.int32)
    textures, slots, cache = [], {}, {}
    face_primitive = np.asarray(face_primitive, np.int64)
    for i, p in enumerate(source.primitives):
        k = p.material
        sel = np.flatnonzero(face_primitive == i)
        if k is None or modes[k][0] == "OPAQUE" or not len(sel):
            continue
        look = _material_look(source.path, source, k, cache)
        corners = mesh.corner_vertex[sel]
        cutoff[sel] = modes[k][1]
        alpha = np.full(p.count, look.base_colour[3])
        colour = p.attributes.get("COLOR_0")
        if colour is not None and colour.values.shape[1] == 4:
            alpha = alpha * colour.floats()[:, 3]
        corner_alpha[sel] = alpha[corners]
        uv = _colour_uvs(source.path, p, materials[k], k) if look.texture is not None else None
        if uv is None:
            continue
        if k not in slots:
            slots[k] = len(textures)
            sampler = look.sampler
            textures.append((np.ascontiguousarray(look.texture[..., 3]), sampler.mag_filter,
                             sampler.wrap_s, sampler.wrap_t))
        texture[sel] = slots[k]
        corner_uv[sel] = uv[corners]
    if not (cutoff > 0).any():
        return None
    kinds = [mode for mode, _ in modes.values()]
    return {"cutoff": cutoff, "corner_alpha": corner_alpha, "corner_uv": corner_uv,
            "texture": texture, "textures": textures, "blend": kinds.count("BLEND"),
            "mask": kinds.count("MASK")}


def normal_textures(mesh) -> dict | None:
    """The normal maps of a baked Mesh from a glTF source: {"texture" (m,) int32 index into
    "textures" (−1: none), "corner_uv" (m, 3, 2) float32 (v up), "textures": [(rgb (H, W, 3)
    float32 as stored, scale, mag_filter, wrap_s, wrap_t)]}.  None when no face has one (or the
    mesh is not from a glTF file).  UserError for a malformed normalTexture; an undecodable
    image or a missing UV set leaves its faces unmapped."""
    source, face_primitive = getattr(mesh, "source", None), getattr(mesh, "face_primitive", None)
    if source is None or face_primitive is None or not len(source.primitives):
        return None
    m = len(mesh.faces)
    texture = np.full(m, -1, np.int32)
    corner_uv = np.zeros((m, 3, 2), np.float32)
    textures, slots, cache = [], {}, {}
    face_primitive = np.asarray(face_primitive, np.int64)
    for i, p in enumerate(source.primitives):
        k = p.material
        found = _normal_info(source, k)
        sel = np.flatnonzero(face_primitive == i)
        if found is None or not len(sel):
            continue
        uv_set, matrix, scale, index = found
        uv = transformed_uvs(p, uv_set, matrix)
        if k not in slots:
            rgba = _texture(source, index, cache, srgb=False)
            sampler = _sampler(source.doc, index)
            slots[k] = -1 if rgba is None else len(textures)
            if rgba is not None:
                textures.append((np.ascontiguousarray(rgba[..., :3]), scale, sampler.mag_filter,
                                 sampler.wrap_s, sampler.wrap_t))
        if uv is None or slots[k] < 0:
            continue
        texture[sel] = slots[k]
        corner_uv[sel] = uv[mesh.corner_vertex[sel]]
    if not (texture >= 0).any():
        return None
    return {"texture": texture, "corner_uv": corner_uv, "textures": textures}


def _normal_info(source, k):
    """(UV set, transform or None, scale, texture index) of material k's normalTexture, or None."""
    materials = source.doc.get("materials") or []
    info = materials[k].get("normalTexture") if k is not None and 0 <= k < len(materials) \
        and isinstance(materials[k], dict) else None
    if info is None:
        return None
    try:
        uv_set, matrix = texture_transform(info)
        scale = float(info.get("scale", 1.0))
        if not np.isfinite(scale):
            raise ValueError(f"scale {scale} is not finite")
        return uv_set, matrix, scale, info["index"]
    except (AttributeError, KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{source.path}: material {k}'s normalTexture is malformed "
                        f"({str(exc)[:80]})") from None


def has_normal_texture(mesh) -> bool:
    """Whether some face of a baked Mesh from a glTF source has a material with a
    normalTexture (its mesh.glb then needs TANGENT: glTF leaves a map without them to the
    client's own frames)."""
    source, face_primitive = getattr(mesh, "source", None), getattr(mesh, "face_primitive", None)
    if source is None or face_primitive is None:
        return False
    used = np.unique(np.asarray(face_primitive, np.int64))
    return any(_normal_info(source, source.primitives[i].material) is not None
               for i in used if 0 <= i < len(source.primitives))


def read_normal_look(path, look) -> NormalLook | None:
    """The normal maps of a bundle's mesh.glb for the viewer, per vertex and per material of
    `look` (= read_look(path, ...)); None when no baked primitive's material has one.  The
    frames are mesh.glb's TANGENT; `tangent` is None where a baked primitive has none (a
    `--no-tangent-space` bundle: the viewer makes them, viewer.scene)."""
    source, prims = _bundle_primitives(path)
    n = sum(p.count for p, _ in prims)
    uv = np.zeros((n, 2), np.float32)
    maps = [None] * len(look.materials)
    cache: dict = {}
    v0 = f0 = 0
    for p, _ in prims:
        found = _normal_info(source, p.material)
        slot = int(look.material[f0]) if len(p.triangles) else None
        if found is not None and slot is not None:
            uv_set, matrix, scale, index = found
            at = transformed_uvs(p, uv_set, matrix)
            if maps[slot] is None:
                rgba = _texture(source, index, cache, srgb=False)
                if rgba is not None:
                    maps[slot] = (np.ascontiguousarray(rgba[..., :3]), scale, _sampler(source.doc, index))
            if at is not None:
                uv[v0:v0 + p.count] = at
        v0 += p.count
        f0 += len(p.triangles)
    if all(m is None for m in maps):
        return None
    tangent = load_bundle_tangents(path)
    return NormalLook(uv=uv, tangent=None if tangent is None else np.asarray(tangent, np.float32),
                      maps=maps)
