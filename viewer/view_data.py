"""What a Renderer is given: the scene's arrays (`SceneData`), what a frame shows
(`ViewSettings`), and the checks and choices of the asset's look (base colour or a grey)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from baker.common.errors import UserError
from baker.common.shading_models import DEFAULT_ALBEDO
from baker.gltf.look import Look


@dataclass(frozen=True)
class ViewSettings:
    """What a frame shows. mode: one of viewer.numpy_shading.MODE_INDEX ("shaded": the stored
    baker `vm` map); env_rotation in degrees; albedo: a uniform grey ρ that overrides the
    asset's colours, or None to show its base colour (SceneData.look; the stored maps of
    'reference' and 'shaded' must then be those of albedo 1, see `map_albedo`); exposure in EV
    (radiance × 2^EV); tonemap: one of baker.common.display.TONEMAPS."""

    mode: str = "vm"
    env_rotation: float = 0.0
    albedo: float | None = DEFAULT_ALBEDO
    exposure: float = 0.0
    tonemap: str = "aces"
    mipmaps: bool = True
    background: bool = True
    anisotropy: float = 16.0   # maximum anisotropic filtering ratio with mipmaps (1: off); clamped to the GL's

    def but(self, **changes) -> "ViewSettings":
        return replace(self, **changes)


@dataclass
class SceneData:
    """Everything a Renderer uploads.

    vertices, normals: (n, 3) float32 object space; uv: (n, 2) float32 GL v-up; faces: (m, 3)
    uint32; vm: (R, R, 4) float32 V, B.xyz with row 0 at the top; environment: (H, 2H, 3)
    float32 radiance, row 0 at +Y; irradiance: (h, 2h, 3) float32 E(n), same layout;
    shaded: {mode: (R, R, 3) float32 radiance, row 0 at the top} for the modes that show a
    stored texture-space map: 'reference' (ray traced) and 'shaded' (the baker's vm model).
    lights: the environment's compact lights (baker.environments.lights.Light, at most
    numpy_shading.MAX_SHADOWED_LIGHTS) and residual_irradiance the residual's E (layout of
    `irradiance`), for the vm-lights mode; None: no split (residual = environment, no lights).
    residual_cone: the residual's bent-cone stack (baker.environments.cone_irradiance, (K, h, 2h, 3)), which
    vm-lights reads instead of residual_irradiance for a cosine-weighted VM; None: not used.
    split: set by viewer.scene.load_scene so that the split is made only when a light mode is
    first drawn (the window's keys switch modes); other modes never pay for it.
    look: the asset's base colours (baker.gltf.look.Look, indexed like vertices and faces); None:
    grey (baker.gltf.look.plain_look).  transfer: the bundle's transfer.exr (R, R, 25), row 0 at
    the top, and residual_sh the residual's coefficients (computed on first need when None), for
    the vm-transfer mode (viewer.transfer_maps).
    """

    vertices: np.ndarray
    normals: np.ndarray
    uv: np.ndarray
    faces: np.ndarray
    vm: np.ndarray
    environment: np.ndarray
    irradiance: np.ndarray
    shaded: dict = field(default_factory=dict)
    lights: list = field(default_factory=list)
    residual_irradiance: np.ndarray | None = None
    residual_cone: np.ndarray | None = None
    split: object = None   # None, or a function () -> (lights, residual_irradiance, cone) run on first need
    look: Look | None = None
    transfer: np.ndarray | None = None      # (R, R, 25) the bundle's shadowed SH transfer, or None
    residual_sh: np.ndarray | None = None   # (25, 3) the residual's SH coefficients (vm-transfer)


def uniform_grey(look: Look | None) -> float | None:
    """The grey ρ of a look that is one untextured grey material without vertex colours
    (plain_look; None: DEFAULT_ALBEDO), or None for a look with colours of its own."""
    if look is None:
        return DEFAULT_ALBEDO
    if len(look.materials) != 1:
        return None
    material = look.materials[0]
    r, g, b = (float(x) for x in material.base_colour[:3])
    if material.texture is not None or not r == g == b or not np.all(look.vertex_colour[:, :3] == 1.0):
        return None
    return r


def check_look(look, vertex_count: int, face_count: int) -> None:
    """UserError unless `look` fits a mesh of these counts (one material per face, one UV and
    colour per vertex, textures (H, W, 4))."""
    material = np.asarray(look.material)
    problem = None
    if material.shape != (face_count,):
        problem = f"{material.shape[0] if material.ndim else 0} face materials for {face_count} faces"
    elif face_count and (material.min() < 0 or material.max() >= len(look.materials)):
        problem = f"a face material outside the {len(look.materials)} materials"
    elif np.shape(look.colour_uv) != (vertex_count, 2) or np.shape(look.vertex_colour) != (vertex_count, 4):
        problem = f"base-colour UVs or vertex colours not one per vertex ({vertex_count})"
    else:
        for m in look.materials:
            if m.texture is not None and (np.ndim(m.texture) != 3 or np.shape(m.texture)[2] != 4
                                          or min(np.shape(m.texture)[:2]) < 1):
                problem = f"material {m.name!r}: texture of shape {np.shape(m.texture)}, not (H, W, 4)"
    if problem:
        raise UserError(f"the bundle's materials do not fit its mesh: {problem} (bake it again)")


def map_albedo(look: Look | None, albedo: float | None) -> float:
    """The albedo at which the stored 'reference' and 'shaded' maps are fetched for a frame
    (radiance is linear in ρ): the override, the look's uniform grey, or 1 (the shader then
    multiplies by the base colour)."""
    if albedo is not None:
        return albedo
    grey = uniform_grey(look)
    return 1.0 if grey is None else grey
