"""What the viewer needs to show an asset as the artist made it: per-face materials, their
base colour (factor and texture, in linear), the UVs those textures use and vertex colours.

Filled from the bundle's mesh.glb by baker.gltf.writer.read_look; a mesh without materials gets
`plain_look`: one grey material of DEFAULT_ALBEDO, as the seed's viewer showed every mesh.
All arrays are indexed like the flattened bundle mesh (`Bundle.mesh()`: its faces and vertices).
"""

from __future__ import annotations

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


REPEAT, CLAMP, MIRROR = 10497, 33071, 33648            # glTF wrap modes (GL enums)
NEAREST, LINEAR = 9728, 9729                            # glTF magFilter values (GL enums)


@dataclass(frozen=True)
class Sampler:
    """A glTF sampler: magnification filter and wrap modes (GL enum values, as glTF stores them).
    minFilter is not kept: the viewer minifies every base-colour texture trilinearly."""

    mag_filter: int = LINEAR
    wrap_s: int = REPEAT
    wrap_t: int = REPEAT


@dataclass
class Look:
    """Per-face material index, the base-colour UVs and vertex colours of the bundle mesh."""

    material: np.ndarray            # (m,) int32: index into `materials`, per face
    colour_uv: np.ndarray           # (n, 2) float32: UVs of each vertex's base-colour texture (v up)
    vertex_colour: np.ndarray       # (n, 4) float32 linear RGBA (COLOR_0), ones when none
    materials: list[MaterialLook] = field(default_factory=list)

    @property
    def textured(self) -> bool:
        return any(m.texture is not None for m in self.materials)


def plain_look(vertex_count: int, face_count: int, albedo: float = DEFAULT_ALBEDO) -> Look:
    """One untextured grey material of `albedo` for every face, no vertex colours."""
    return Look(material=np.zeros(face_count, np.int32),
                colour_uv=np.zeros((vertex_count, 2), np.float32),
                vertex_colour=np.ones((vertex_count, 4), np.float32),
                materials=[MaterialLook("default", (albedo, albedo, albedo, 1.0))])
