"""What the viewer needs to show an asset as the artist made it: per-face materials, their
base colour (factor and texture, in linear), the UVs those textures use and vertex colours.

Filled from the bundle's mesh.glb by baker.gltf.readback.read_look; a mesh without materials or
vertex colours gets `plain_look`: one grey material of DEFAULT_ALBEDO, as the seed's viewer
showed every mesh.  All arrays are indexed like the flattened bundle mesh (`Bundle.mesh()`: its
faces and vertices).  `texture_transform`: a textureInfo's UV set and KHR_texture_transform;
`unshown_extensions`: the required glTF extensions the viewer does not show; `alpha_mode`: a
material's cut-out rule for the bake's rays (baker.gltf.materials), which the viewer follows
too (MaterialLook.alpha_cutoff: fragments below it are discarded).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..common.shading_models import DEFAULT_ALBEDO


@dataclass
class MaterialLook:
    """One material's base colour, in linear RGB(A)."""

    name: str
    base_colour: tuple[float, float, float, float]     # baseColorFactor (linear RGBA)
    texture: np.ndarray | None = None                  # (H, W, 4) float32 linear RGBA, row 0 = top
    double_sided: bool = False
    sampler: "Sampler" = None                          # the texture's glTF sampler (None: default)
    alpha_mode: str = "OPAQUE"                         # glTF alphaMode (`alpha_mode`)
    alpha_cutoff: float = 0.0                          # fragments whose alpha is below it are cut out (0: none)


REPEAT, CLAMP, MIRROR = 10497, 33071, 33648            # glTF wrap modes (GL enums)
NEAREST, LINEAR = 9728, 9729                            # glTF magFilter values (GL enums)
TEXTURE_TRANSFORM = "KHR_texture_transform"
#: required extensions whose meaning the viewer shows: the base colour's UV transform (read_look),
#: quantized attributes (decoded by baker.gltf.source) and Draco (decoded, and gone from mesh.glb)
SHOWN_EXTENSIONS = (TEXTURE_TRANSFORM, "KHR_mesh_quantization", "KHR_draco_mesh_compression")


@dataclass(frozen=True)
class Sampler:
    """A glTF sampler: magnification filter and wrap modes (GL enum values, as glTF stores them).
    minFilter is not kept: the viewer minifies every base-colour texture trilinearly."""

    mag_filter: int = LINEAR
    wrap_s: int = REPEAT
    wrap_t: int = REPEAT


@dataclass
class NormalLook:
    """The asset's normal maps as the viewer applies them (baker.gltf.materials.read_normal_look):
    per vertex the normalTexture's UVs and the TANGENT frame, per material of the Look its map
    (None: none) as (RGB (H, W, 3) float32 as stored, row 0 = top, scale, Sampler)."""

    uv: np.ndarray                  # (n, 2) float32: the normalTexture's UVs (v up), transform applied
    tangent: np.ndarray | None      # (n, 4) float32: TANGENT, xyz unit, w = ±1 (None: mesh.glb has none)
    maps: list = field(default_factory=list)


@dataclass
class Look:
    """Per-face material index, the base-colour UVs and vertex colours of the bundle mesh, and
    its normal maps (None: none)."""

    material: np.ndarray            # (m,) int32: index into `materials`, per face
    colour_uv: np.ndarray           # (n, 2) float32: UVs of each vertex's base-colour texture (v up)
    vertex_colour: np.ndarray       # (n, 4) float32 linear RGBA (COLOR_0), ones when none
    materials: list[MaterialLook] = field(default_factory=list)
    normal: NormalLook | None = None

    @property
    def textured(self) -> bool:
        return any(m.texture is not None for m in self.materials)

    @property
    def cutouts(self) -> bool:
        """Whether some material is cut out (MASK or BLEND, drawn as the bake's rays see it)."""
        return any(m.alpha_cutoff > 0 for m in self.materials)


def plain_look(vertex_count: int, face_count: int, albedo: float = DEFAULT_ALBEDO) -> Look:
    """One untextured grey material of `albedo` for every face, no vertex colours."""
    return Look(material=np.zeros(face_count, np.int32),
                colour_uv=np.zeros((vertex_count, 2), np.float32),
                vertex_colour=np.ones((vertex_count, 4), np.float32),
                materials=[MaterialLook("default", (albedo, albedo, albedo, 1.0))])


def texture_transform(info: dict) -> tuple[int, np.ndarray | None]:
    """(UV set, (2, 3) affine map of glTF UVs (v down) or None) of a textureInfo: its texCoord
    and KHR_texture_transform (offset, rotation, scale; its texCoord overrides the textureInfo's).
    The map is T(offset) · R · S(scale), R the rotation that glTF's implementations and sample
    models use, u' = cos·u + sin·v, v' = −sin·u + cos·v: counter-clockwise in glTF's v-down UV
    space (the GLSL listing in the extension's README shows the transpose:
    KhronosGroup/glTF#1563).  ValueError for a malformed extension."""
    texcoord = info.get("texCoord", 0)
    ext = (info.get("extensions") or {}).get(TEXTURE_TRANSFORM)
    if ext is None:
        return _set_index(texcoord), None
    if not isinstance(ext, dict):
        raise ValueError(f"{TEXTURE_TRANSFORM} is not an object")
    offset = [float(x) for x in ext.get("offset", [0.0, 0.0])]
    scale = [float(x) for x in ext.get("scale", [1.0, 1.0])]
    rotation = float(ext.get("rotation", 0.0))
    if len(offset) != 2 or len(scale) != 2 or not np.isfinite([*offset, *scale, rotation]).all():
        raise ValueError(f"{TEXTURE_TRANSFORM}: offset, rotation or scale malformed")
    c, s = math.cos(rotation), math.sin(rotation)
    matrix = np.array([[c * scale[0], s * scale[1], offset[0]],
                       [-s * scale[0], c * scale[1], offset[1]]])
    return _set_index(ext.get("texCoord", texcoord)), matrix


def alpha_mode(material: dict) -> tuple[str, float]:
    """(alphaMode, the cutoff the bake's rays use) of a glTF material: OPAQUE (0: never cut
    out), MASK (its alphaCutoff, default 0.5) or BLEND, baked as MASK at 0.5 (a ray either
    passes or not).  ValueError for a malformed one."""
    mode = material.get("alphaMode", "OPAQUE")
    if mode not in ("OPAQUE", "MASK", "BLEND"):
        raise ValueError(f"alphaMode {mode!r} is not OPAQUE, MASK or BLEND")
    if mode == "OPAQUE":
        return mode, 0.0
    cutoff = material.get("alphaCutoff", 0.5) if mode == "MASK" else 0.5
    if isinstance(cutoff, bool) or not isinstance(cutoff, (int, float)) or not 0 <= cutoff < math.inf:
        raise ValueError(f"alphaCutoff {cutoff!r} is not a number ≥ 0")
    return mode, float(cutoff)


def _set_index(value) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise ValueError(f"texCoord {value!r} is not a UV set index")
    return value


def unshown_extensions(doc: dict) -> list[str]:
    """The document's required extensions (extensionsRequired) that the viewer does not show."""
    required = doc.get("extensionsRequired")
    if not isinstance(required, list):
        return []
    return [str(e) for e in required if e not in SHOWN_EXTENSIONS]
