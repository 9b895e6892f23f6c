"""Draw a baked mesh lit by its visibility map under a rotating environment (moderngl, GL 3.3).

Two passes per frame: the scene into a float framebuffer (`FrameTarget`: linear radiance,
alpha 1 on the mesh, 0 on the background), then `display` into any 8-bit target (exposure,
tone map, sRGB).  Nothing is re-baked when the camera, the environment or its rotation
changes: the fragment shader does one VM fetch and one irradiance lookup (vm-lights: of the
residual's irradiance, plus the lights' shadow-map lookups; the maps, viewer.shadows, are
re-rendered only when the environment's rotation changes).

Texture orientation: maps from the bundle have row 0 at the top (v = 1) and are uploaded
flipped so that GL's t = v; equirect maps have row 0 at +Y (v = 0) and are uploaded as they
are, so that t = v samples row v·H exactly as baker.equirect.sample_bilinear does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from baker.shading_models import DEFAULT_ALBEDO

from . import numpy_shading, shaders
from .camera import Camera, gl_bytes
from .framebuffers import FrameTarget


VM_DTYPE = "f4"   # the VM texture: "f4" RGBA32F or "f2" RGBA16F (on llvmpipe 16F passes the tests but draws ~4 % slower)


@dataclass(frozen=True)
class ViewSettings:
    """What a frame shows. mode: one of viewer.numpy_shading.MODE_INDEX ("shaded": the stored
    baker `vm` map); env_rotation in degrees; exposure in EV (radiance × 2^EV); tonemap: one
    of baker.display.TONEMAPS."""

    mode: str = "vm"
    env_rotation: float = 0.0
    albedo: float = DEFAULT_ALBEDO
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
    lights: the environment's compact lights (baker.lights.Light, at most
    numpy_shading.MAX_SHADOWED_LIGHTS) and residual_irradiance the residual's E (layout of
    `irradiance`), for the vm-lights mode; None: no split (residual = environment, no lights).
    residual_cone: the residual's bent-cone stack (baker.cone_irradiance, (K, h, 2h, 3)), which
    vm-lights reads instead of residual_irradiance for a cosine-weighted VM; None: not used.
    split: set by viewer.scene.load_scene so that the split is made only when a light mode is
    first drawn (the window's keys switch modes); other modes never pay for it.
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


class Renderer:
    """GL resources for one scene; draw frames with `render` then `display`."""

    def __init__(self, ctx, scene: SceneData, gbuffer: bool = False, shadow_tile: int | None = None,
                 vm_dtype: str = VM_DTYPE):
        from .shadows import DEFAULT_TILE

        self.ctx, self.scene, self.gbuffer, self.vm_dtype = ctx, scene, gbuffer, vm_dtype
        self.shadow_tile = DEFAULT_TILE if shadow_tile is None else int(shadow_tile)
        vertex_data = np.hstack([scene.vertices, scene.normals, scene.uv]).astype("f4")
        self._vbo = ctx.buffer(np.ascontiguousarray(vertex_data).tobytes())
        self._ibo = ctx.buffer(np.ascontiguousarray(scene.faces, dtype="u4").tobytes())
        self.vm_texture = self._map_texture(scene.vm, 4, self.vm_dtype)
        self.irradiance_texture = self._equirect_texture(scene.irradiance)
        self.environment_texture = self._equirect_texture(scene.environment)
        self.shaded_textures = {m: self._map_texture(a, 3) for m, a in scene.shaded.items()}
        self.residual_texture = None     # vm-lights: made on first use (viewer.shadows too)
        self.cone_texture = None
        self.shadows = None
        self._mesh_programs: dict = {}   # mode or (mode, lights) -> (program, vertex array); programs are shared
        self._background = shaders.program(ctx, "fullscreen.vert.glsl", "background.frag.glsl")
        self._post = shaders.program(ctx, "fullscreen.vert.glsl", "post.frag.glsl")
        self._background_vao = ctx.vertex_array(self._background, [])
        self._post_vao = ctx.vertex_array(self._post, [])
        self._mipmaps = None

    # -- resources -------------------------------------------------------------------------
    def _map_texture(self, image: np.ndarray, components: int, dtype: str = "f4"):
        img = np.asarray(image, dtype=np.float32)[::-1, :, :components]
        img = np.ascontiguousarray(img.astype(np.float16) if dtype == "f2" else img)
        h, w = img.shape[:2]
        tex = self.ctx.texture((w, h), components, img.tobytes(), dtype=dtype)
        tex.repeat_x = tex.repeat_y = False  # atlas charts end at the border: never wrap
        tex.build_mipmaps()
        return tex

    def _equirect_texture(self, image: np.ndarray):
        img = np.asarray(image, dtype=np.float32)[:, :, :3]
        limit = int(self.ctx.info.get("GL_MAX_TEXTURE_SIZE", 4096))
        if img.shape[1] > limit:  # solid-angle area average down to what the GL takes
            from baker.equirect import area_downsample

            img = area_downsample(img, limit // 2).astype(np.float32)
        img = np.ascontiguousarray(img)
        h, w = img.shape[:2]
        tex = self.ctx.texture((w, h), 3, img.tobytes(), dtype="f4")
        tex.repeat_x, tex.repeat_y = True, False
        tex.filter = (self.ctx.LINEAR, self.ctx.LINEAR)
        return tex

    def _cone_texture(self, stack: np.ndarray):
        """The bent-cone stack as one 3-D texture: trilinear filtering reads a layer bilinearly
        and interpolates between layers (sin²θ_k = (k + 1)/K sits at r = (k + ½)/K, so r = V − ½/K)."""
        stack = np.ascontiguousarray(np.asarray(stack, dtype=np.float32)[..., :3])
        k, h, w = stack.shape[:3]
        tex = self.ctx.texture3d((w, h, k), 3, stack.tobytes(), dtype="f4")
        tex.repeat_x, tex.repeat_y, tex.repeat_z = True, False, False
        tex.filter = (self.ctx.LINEAR, self.ctx.LINEAR)
        return tex

    def set_shaded(self, mode: str, image: np.ndarray) -> None:
        """Provide (or replace) the texture-space radiance map for 'reference' or 'shaded'."""
        if mode in self.shaded_textures:
            self.shaded_textures[mode].release()
        self.scene.shaded[mode] = image
        self.shaded_textures[mode] = self._map_texture(image, 3)
        self._mipmaps = None  # filtering of the new texture is set on the next draw

    def set_lights(self, lights, residual_irradiance, residual_cone=None) -> None:
        """Provide (or replace) the vm-lights mode's lights, residual irradiance map and (for a
        cosine-weighted VM) the residual's bent-cone stack."""
        self._release_lights()
        self.scene.lights, self.scene.residual_irradiance = list(lights), residual_irradiance
        self.scene.residual_cone = residual_cone
        self.scene.split = None
        self._mesh_programs = {k: v for k, v in self._mesh_programs.items()
                               if not (isinstance(k, tuple) and k[0] in numpy_shading.LIGHT_MODES)}

    def _light_resources(self, alpha: float):
        """(residual irradiance texture, ShadowMaps or None) of vm-lights, the maps up to date."""
        scene = self.scene
        if scene.split is not None:
            self.set_lights(*scene.split())  # clears scene.split
        if self.residual_texture is None:
            self.residual_texture = (self.irradiance_texture if scene.residual_irradiance is None
                                     else self._equirect_texture(scene.residual_irradiance))
        if scene.residual_cone is not None and self.cone_texture is None:
            self.cone_texture = self._cone_texture(scene.residual_cone)
        if scene.lights and self.shadows is None:
            from .shadows import ShadowMaps

            self.shadows = ShadowMaps(self.ctx, self._vbo, self._ibo, scene.vertices, scene.lights,
                                      tile=self.shadow_tile)
        if self.shadows is not None:
            self.shadows.update(alpha)
        return self.residual_texture, self.shadows

    def _release_lights(self) -> None:
        if self.residual_texture is not None and self.residual_texture is not self.irradiance_texture:
            self.residual_texture.release()
        if self.shadows is not None:
            self.shadows.release()
        if self.cone_texture is not None:
            self.cone_texture.release()
        self.residual_texture = self.shadows = self.cone_texture = None

    def mesh_program(self, mode: str):
        """The program (viewer.shaders' cache) and this scene's vertex array of one mode; the
        light modes have one variant per number of lights (SHADOW_LIGHTS, an unrolled loop)."""
        key = mode
        cone = self.scene.residual_cone is not None
        if mode in numpy_shading.LIGHT_MODES:
            key = (mode, len(self.scene.lights), cone)
        if key not in self._mesh_programs:
            if mode not in numpy_shading.MODE_INDEX:
                raise KeyError(f"unknown mode {mode!r}")
            defines = {"MODE": numpy_shading.glsl_name("MODE", mode)}
            if mode in numpy_shading.LIGHT_MODES:
                defines["SHADOW_LIGHTS"] = len(self.scene.lights)
                if cone:
                    defines["CONE_LAYERS"] = len(self.scene.residual_cone)
            if self.gbuffer:
                defines["GBUFFER"] = None
            prog = shaders.program(self.ctx, "mesh.vert.glsl", "mesh.frag.glsl", defines)
            vao = self.ctx.vertex_array(prog, [(self._vbo, "3f 3f 2f", "in_position", "in_normal", "in_uv")],
                                        self._ibo, skip_errors=True)
            self._mesh_programs[key] = (prog, vao)
        return self._mesh_programs[key]

    def _set_filtering(self, mipmaps: bool, anisotropy: float) -> None:
        """Trilinear (+ anisotropic) or plain bilinear filtering of the texture-space maps."""
        state = (mipmaps, anisotropy)
        if self._mipmaps == state:
            return
        ctx = self.ctx
        aniso = float(min(max(anisotropy, 1.0), ctx.max_anisotropy or 1.0)) if mipmaps else 1.0
        for tex in [self.vm_texture, *self.shaded_textures.values()]:
            tex.filter = (ctx.LINEAR_MIPMAP_LINEAR if mipmaps else ctx.LINEAR, ctx.LINEAR)
            tex.anisotropy = aniso
        self._mipmaps = state

    # -- drawing ---------------------------------------------------------------------------
    def render(self, target: FrameTarget, camera: Camera, settings: ViewSettings) -> None:
        """Draw the scene (linear radiance) into target's float framebuffer."""
        ctx = self.ctx
        w, h = target.size
        view, proj = camera.view(), camera.projection(w / h)
        alpha = math.radians(settings.env_rotation)
        lights = self._light_resources(alpha) if settings.mode in numpy_shading.LIGHT_MODES else None
        target.scene.use()
        ctx.viewport = (0, 0, w, h)
        target.scene.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.disable(ctx.BLEND | ctx.CULL_FACE)
        ctx.enable(ctx.DEPTH_TEST)
        ctx.depth_func = "<"
        self._draw_mesh(camera, proj @ view, settings, alpha, lights)
        if settings.background:
            # after the mesh, at depth 1 with <=: only pixels the mesh left empty are shaded
            ctx.depth_func = "<="
            prog = self._background
            self.environment_texture.use(0)
            prog["environment_map"] = 0
            prog["view_to_world"].write(gl_bytes(view[:3, :3].T))
            prog["inv_focal"] = (1.0 / proj[0, 0], 1.0 / proj[1, 1])
            prog["env_angle"] = alpha
            self._background_vao.render(vertices=3)
            ctx.depth_func = "<"
        target.resolve()

    def _draw_mesh(self, camera, view_projection, settings, alpha, lights=None) -> None:
        mode = settings.mode
        if mode in ("reference", "shaded") and mode not in self.shaded_textures:
            raise KeyError(f"no {mode} map loaded")
        self._set_filtering(settings.mipmaps, settings.anisotropy)
        prog, vao = self.mesh_program(mode)
        self.vm_texture.use(0)
        (self.irradiance_texture if lights is None else lights[0]).use(1)
        if mode in self.shaded_textures:
            self.shaded_textures[mode].use(2)
        if lights is not None and self.cone_texture is not None:
            self.cone_texture.use(5)
            prog["cone_map"] = 5
        if lights is not None:
            if lights[1] is not None:
                lights[1].bind(prog, 3, 4)
            else:  # no lights: the loop is empty; the samplers still need units of their own
                for name, value in (("light_count", 0), ("shadow_compare", 3), ("shadow_depth", 4)):
                    if name in prog:
                        prog[name] = value
        values = {"vm_map": 0, "irradiance_map": 1, "shaded_map": 2, "albedo": settings.albedo,
                  "env_angle": alpha,
                  "flat_light": tuple(np.array([0.3, 0.8, 0.5]) / np.linalg.norm([0.3, 0.8, 0.5]))}
        for name, value in values.items():
            if name in prog:
                prog[name] = value
        prog["view_projection"].write(gl_bytes(view_projection))
        vao.render()
        if lights is not None and lights[1] is not None:
            self.ctx.clear_samplers(3, 5)  # units 3, 4 back to their textures' own state

    def display(self, target: FrameTarget, settings: ViewSettings, framebuffer=None) -> None:
        """Tone-map target's linear frame into `framebuffer` (default: target.display)."""
        ctx = self.ctx
        fbo = framebuffer if framebuffer is not None else target.display
        fbo.use()
        ctx.viewport = (0, 0, *target.size)
        ctx.disable(ctx.DEPTH_TEST | ctx.BLEND)
        target.color.use(0)
        prog = self._post
        prog["radiance"] = 0
        prog["exposure_scale"] = 2.0 ** settings.exposure
        prog["tonemap_op"] = numpy_shading.TONEMAP_INDEX[settings.tonemap]
        prog["raw_mesh"] = settings.mode in numpy_shading.COLOUR_MODES
        self._post_vao.render(vertices=3)

    def release(self) -> None:
        """Release this scene's buffers, textures and vertex arrays (the programs are shared:
        viewer.shaders keeps them for the context)."""
        self._release_lights()
        for _, vao in self._mesh_programs.values():
            vao.release()
        for obj in (self._background_vao, self._post_vao, self._vbo, self._ibo, self.vm_texture,
                    self.irradiance_texture, self.environment_texture, *self.shaded_textures.values()):
            obj.release()
