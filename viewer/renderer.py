"""Draw a baked mesh lit by its visibility map under a rotating environment (moderngl, GL 3.3).

Two passes per frame: the scene into a float framebuffer (`FrameTarget`: linear radiance,
alpha 1 on the mesh, 0 on the background), then `display` into any 8-bit target (exposure,
tone map, sRGB).  Nothing is re-baked when the camera, the environment or its rotation
changes: the fragment shader does one VM fetch and one irradiance lookup (vm-lights: of the
residual's irradiance, plus the lights' shadow-map lookups; the maps, viewer.shadows, are
re-rendered only when the environment's rotation changes).

Colour: the reflectance is the asset's base colour (SceneData.look, baker.gltf.look: factor ×
texture × vertex colour, linear; the mesh shader's BASE_COLOUR variant, one draw per material,
back faces culled for single-sided materials as glTF asks) when ViewSettings.albedo is None,
and a uniform grey otherwise.  A look of one untextured grey material without vertex colours
(baker.gltf.look.plain_look, a mesh without materials) is drawn as the seed drew every mesh: the
grey variant, one draw, both sides, so those frames are unchanged bit for bit.  Base-colour
textures are uploaded once as RGBA16F with mipmaps (numpy_shading.uploaded_texture), REPEAT.
The asset's normal maps (Look.normal, baker.gltf.look.NormalLook) are applied to the shading
normal of every mode (the NORMAL_MAP variant: a third vertex buffer of TANGENT and the maps' UVs,
each material's map as stored, like a base-colour texture); a look without any draws exactly as
before.  Cut-outs (MaterialLook.alpha_cutoff: MASK, BLEND as MASK at 0.5, as baked) discard the
fragments whose alpha is below it in every mode and in the shadow maps (the CUTOUTS variant: the
colour buffer, base_factor and base_map even without BASE_COLOUR; drawn per material, a grey look
too); a look without any: no define.

Texture orientation: maps from the bundle, and base-colour textures, have row 0 at the top
(v = 1) and are uploaded flipped so that GL's t = v; equirect maps have row 0 at +Y (v = 0) and
are uploaded as they are, so that t = v samples row v·H exactly as baker.environments.equirect.sample_bilinear does.

Length: one Renderer holds one scene's GL resources (maps, environment, lights, materials) and
draws them; its parts share the buffers and the per-frame state, so they stay in one module.
"""

from __future__ import annotations

import math

import numpy as np

from baker.gltf.look import CLAMP, NEAREST, Look, Sampler

from . import numpy_shading, shaders
from .camera import Camera, gl_bytes
from .framebuffers import FrameTarget
from .view_data import SceneData, ViewSettings, check_look, uniform_grey

VM_DTYPE = "f4"   # the VM texture: "f4" RGBA32F or "f2" RGBA16F (on llvmpipe 16F passes the tests but draws ~4 % slower)


class Renderer:
    """GL resources for one scene; draw frames with `render` then `display`."""

    def __init__(self, ctx, scene: SceneData, gbuffer: bool = False, shadow_tile: int | None = None,
                 vm_dtype: str = VM_DTYPE):
        from .shadows import DEFAULT_TILE

        self.ctx, self.scene, self.gbuffer, self.vm_dtype = ctx, scene, gbuffer, vm_dtype
        self.shadow_tile = DEFAULT_TILE if shadow_tile is None else int(shadow_tile)
        vertex_data = np.hstack([scene.vertices, scene.normals, scene.uv]).astype("f4")
        self._vbo = ctx.buffer(np.ascontiguousarray(vertex_data).tobytes())
        self._setup_look(scene.look, len(scene.vertices), len(scene.faces))
        self._setup_normal_maps(scene.look)
        self._ibo = ctx.buffer(np.ascontiguousarray(scene.faces[self.face_order], dtype="u4").tobytes())
        self.vm_texture = self._map_texture(scene.vm, 4, self.vm_dtype)
        self.irradiance_texture = self._equirect_texture(scene.irradiance)
        self.environment_texture = self._equirect_texture(scene.environment)
        self.shaded_textures = {m: self._map_texture(a, 3) for m, a in scene.shaded.items()}
        self.residual_texture = None     # vm-lights: made on first use (viewer.shadows too)
        self.cone_texture = None
        self.transfer_maps = None        # vm-transfer: viewer.transfer_maps, made on first use
        self.shadows = None
        self._mesh_programs: dict = {}   # mode or (mode, lights) -> (program, vertex array); programs are shared
        self._background = shaders.program(ctx, "fullscreen.vert.glsl", "background.frag.glsl")
        self._post = shaders.program(ctx, "fullscreen.vert.glsl", "post.frag.glsl")
        self._background_vao = ctx.vertex_array(self._background, [])
        self._post_vao = ctx.vertex_array(self._post, [])
        self._mipmaps = None

    # -- resources -------------------------------------------------------------------------
    def _setup_look(self, look: Look | None, vertex_count: int, face_count: int) -> None:
        """The faces in material order (`face_order`: draw position → face), one draw per
        material (`draws`: material, first face, count); for a look with colours the second
        vertex buffer (base-colour UVs, vertex colour) and each material's texture, uploaded
        once (`base_textures`, a white texel for an untextured material)."""
        if look is not None:
            check_look(look, vertex_count, face_count)
        self.cutouts = look is not None and look.cutouts   # the CUTOUTS variant, every mode
        self.grey = uniform_grey(look)                     # cut-outs: drawn per material even so
        self.look = look
        self._colour_vbo = None
        self.base_textures: list = []
        if self.grey is not None and not self.cutouts:   # the seed's drawing: one draw, both sides
            self.face_order = np.arange(face_count)
            self.draws = [(0, 0, face_count)]
            return
        material = np.asarray(look.material)
        self.face_order = np.argsort(material, kind="stable")
        counts = np.bincount(material, minlength=len(look.materials))
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self.draws = [(k, int(starts[k]), int(counts[k])) for k in range(len(counts)) if counts[k]]
        colour = np.hstack([np.asarray(look.colour_uv, "f4"), np.asarray(look.vertex_colour, "f4")])
        self._colour_vbo = self.ctx.buffer(np.ascontiguousarray(colour, dtype="f4").tobytes())
        white = None
        for mat in look.materials:
            if mat.texture is None:
                if white is None:
                    white = self._base_texture(np.ones((1, 1, 4), np.float32))
                self.base_textures.append(white)
            else:
                self.base_textures.append(self._base_texture(mat.texture, mat.sampler))

    def _setup_normal_maps(self, look: Look | None) -> None:
        """The normal maps' vertex buffer (TANGENT, their UVs) and each material's map (None:
        none), when the look has any (`normal_textures`; else nothing, and no NORMAL_MAP)."""
        normal = None if look is None else look.normal
        self._normal_vbo, self.normal_textures = None, []
        if normal is None:
            return
        data = np.hstack([np.asarray(normal.tangent, "f4"), np.asarray(normal.uv, "f4")])
        self._normal_vbo = self.ctx.buffer(np.ascontiguousarray(data, dtype="f4").tobytes())
        for entry in normal.maps:
            if entry is None:
                self.normal_textures.append(None)
                continue
            rgb, scale, sampler = entry
            rgba = np.concatenate([rgb, np.ones(rgb.shape[:2] + (1,), np.float32)], axis=2)
            self.normal_textures.append((self._base_texture(rgba, sampler), float(scale)))

    @property
    def _asset_textures(self) -> list:
        """The asset's textures: base colours (the white texel once per material) and normal maps."""
        return [*self.base_textures, *(e[0] for e in self.normal_textures if e is not None)]

    def _bind_normal_map(self, prog, k: int) -> None:
        """Material k's normal map on unit 9 (normal_mapped 0 where it has none)."""
        if self._normal_vbo is None or "normal_mapped" not in prog:
            return
        entry = self.normal_textures[k] if k < len(self.normal_textures) else None
        prog["normal_mapped"] = int(entry is not None)
        if entry is not None:
            entry[0].use(9)
            prog["normal_map"], prog["normal_scale"] = 9, entry[1]

    def _base_texture(self, image: np.ndarray, sampler=None):
        """A base-colour texture (H, W, 4) linear, row 0 at the top: RGBA16F (halved until the
        GL takes it), flipped so that t = v, with mipmaps; wrapped and magnified as its glTF
        `sampler` says (baker.gltf.look.Sampler; mirrored repeat is drawn as repeat)."""
        img = np.asarray(image, dtype=np.float32)
        limit = int(self.ctx.info.get("GL_MAX_TEXTURE_SIZE", 4096))
        while max(img.shape[:2]) > limit:   # a 2×2 box average per halving (odd edges dropped)
            h, w = (img.shape[0] // 2) * 2, (img.shape[1] // 2) * 2
            img = img[:h, :w].reshape(h // 2, 2, w // 2, 2, 4).mean(axis=(1, 3))
        img = numpy_shading.uploaded_texture(img[::-1])
        tex = self.ctx.texture((img.shape[1], img.shape[0]), 4, img.tobytes(), dtype="f2")
        sampler = sampler or Sampler()
        tex.repeat_x, tex.repeat_y = sampler.wrap_s != CLAMP, sampler.wrap_t != CLAMP
        tex.build_mipmaps()
        tex.extra = sampler.mag_filter      # the magnification filter, set with the others
        return tex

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
            from baker.environments.equirect import area_downsample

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
            from .shadows import scene_shadow_maps

            self.shadows = scene_shadow_maps(self)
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

    def mesh_program(self, mode: str, base_colour: bool = False):
        """The program (viewer.shaders' cache) and this scene's vertex array of one mode; the
        light modes have one variant per number of lights (SHADOW_LIGHTS, an unrolled loop);
        base_colour: the BASE_COLOUR variant (the look's colours), for a look that has them."""
        base_colour = bool(base_colour) and self._colour_vbo is not None
        key = (mode, base_colour)
        cone = self.scene.residual_cone is not None
        if mode in numpy_shading.LIGHT_MODES:
            key = (mode, base_colour, len(self.scene.lights), cone)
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
            buffers = [(self._vbo, "3f 3f 2f", "in_position", "in_normal", "in_uv")]
            if self._normal_vbo is not None:
                defines["NORMAL_MAP"] = None
                buffers.append((self._normal_vbo, "4f 2f", "in_tangent", "in_normal_uv"))
            defines.update({k: None for k, on in (("BASE_COLOUR", base_colour), ("CUTOUTS", self.cutouts)) if on})
            if base_colour or self.cutouts:
                buffers.append((self._colour_vbo, "2f 4f", "in_colour_uv", "in_colour"))
            prog = shaders.program(self.ctx, "mesh.vert.glsl", "mesh.frag.glsl", defines)
            vao = self.ctx.vertex_array(prog, buffers, self._ibo, skip_errors=True)
            self._mesh_programs[key] = (prog, vao)
        return self._mesh_programs[key]

    def _set_filtering(self, mipmaps: bool, anisotropy: float) -> None:
        """Trilinear (+ anisotropic) or plain bilinear filtering of the texture-space maps."""
        state = (mipmaps, anisotropy)
        if self._mipmaps == state:
            return
        ctx = self.ctx
        aniso = float(min(max(anisotropy, 1.0), ctx.max_anisotropy or 1.0)) if mipmaps else 1.0
        if self.transfer_maps is not None:   # trilinear; no anisotropy: seven fetches a fragment
            self.transfer_maps.texture.filter = (ctx.LINEAR_MIPMAP_LINEAR if mipmaps else ctx.LINEAR,
                                                 ctx.LINEAR)
        for tex in [self.vm_texture, *self.shaded_textures.values()]:
            tex.filter = (ctx.LINEAR_MIPMAP_LINEAR if mipmaps else ctx.LINEAR, ctx.LINEAR)
            tex.anisotropy = aniso
        for tex in self._asset_textures:   # the asset's magnification filter (glTF sampler)
            nearest = getattr(tex, "extra", None) == NEAREST
            tex.filter = (ctx.LINEAR_MIPMAP_LINEAR if mipmaps else ctx.LINEAR,
                          ctx.NEAREST if nearest else ctx.LINEAR)
            tex.anisotropy = aniso
        self._mipmaps = state

    # -- drawing ---------------------------------------------------------------------------
    def render(self, target: FrameTarget, camera: Camera, settings: ViewSettings) -> None:
        """Draw the scene (linear radiance) into target's float framebuffer."""
        ctx = self.ctx
        w, h = target.size
        view, proj = camera.view(), camera.projection(w / h)
        alpha = math.radians(settings.env_rotation)
        self._set_filtering(settings.mipmaps, settings.anisotropy)   # before the shadow maps' cut-outs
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
        base_colour = (settings.albedo is None and self.grey is None
                       and mode not in numpy_shading.COLOUR_MODES)   # those show values, not colour
        prog, vao = self.mesh_program(mode, base_colour)
        self.vm_texture.use(0)
        (self.irradiance_texture if lights is None else lights[0]).use(1)
        if mode in self.shaded_textures:
            self.shaded_textures[mode].use(2)
        if lights is not None and self.cone_texture is not None and "cone_map" in prog:
            self.cone_texture.use(5)
            prog["cone_map"] = 5
        if mode == "vm-transfer":
            if self.transfer_maps is None:
                from .transfer_maps import TransferMaps

                self.transfer_maps = TransferMaps(self.ctx, self.scene)
                self._mipmaps = None                  # its filtering set with the VM's
                self._set_filtering(settings.mipmaps, settings.anisotropy)
            self.transfer_maps.bind(prog, 10, alpha)
        if lights is not None:
            if lights[1] is not None:
                lights[1].bind(prog, 3, 4)
            else:  # no lights: the loop is empty; the samplers still need units of their own
                for name, value in (("light_count", 0), ("shadow_compare", 3), ("shadow_depth", 4),
                                    ("shadow_faces", 7), ("shadow_vertices", 8)):
                    if name in prog:
                        prog[name] = value
        albedo = settings.albedo if settings.albedo is not None else (self.grey or 0.0)
        values = {"vm_map": 0, "irradiance_map": 1, "shaded_map": 2, "albedo": albedo, "base_map": 6,
                  "env_angle": alpha, "shadow_face_offset": 0,
                  "flat_light": tuple(np.array([0.3, 0.8, 0.5]) / np.linalg.norm([0.3, 0.8, 0.5]))}
        for name, value in values.items():
            if name in prog:
                prog[name] = value
        prog["view_projection"].write(gl_bytes(view_projection))
        if self.grey is not None and not self.cutouts:
            self._bind_normal_map(prog, 0)
            vao.render()                 # the seed's single draw, both sides
        else:
            self._draw_materials(prog, vao, base_colour)
        if lights is not None and lights[1] is not None:
            self.ctx.clear_samplers(3, 5)  # units 3, 4 back to their textures' own state

    def _draw_materials(self, prog, vao, base_colour: bool) -> None:
        """One draw per material of the look: its factor and texture (BASE_COLOUR), back faces
        culled unless it is double-sided (glTF's doubleSided; counter-clockwise is the front)."""
        ctx = self.ctx
        ctx.front_face, ctx.cull_face = "ccw", "back"
        for k, first, count in self.draws:
            material = self.look.materials[k]
            if material.double_sided:
                ctx.disable(ctx.CULL_FACE)
            else:
                ctx.enable(ctx.CULL_FACE)
            if base_colour or self.cutouts:
                self.base_textures[k].use(6)
                for name, value in (("base_factor", tuple(float(x) for x in material.base_colour)),
                                    ("face_offset", first), ("alpha_cutoff", material.alpha_cutoff)):
                    if name in prog:
                        prog[name] = value
            self._bind_normal_map(prog, k)
            if "shadow_face_offset" in prog:   # vm-lights: the terminator's faces in draw order
                prog["shadow_face_offset"] = first
            if "two_sided" in prog:           # back faces of a double-sided material: -N
                prog["two_sided"] = int(material.double_sided)
            vao.render(vertices=3 * count, first=3 * first)
        ctx.disable(ctx.CULL_FACE)
        if "two_sided" in prog:
            prog["two_sided"] = 0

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
        if self.transfer_maps is not None:
            self.transfer_maps.release()
        for _, vao in self._mesh_programs.values():
            vao.release()
        unique_textures = {id(t): t for t in self._asset_textures}.values()   # the white texel is shared
        for obj in (self._background_vao, self._post_vao, self._vbo, self._ibo, self.vm_texture,
                    self.irradiance_texture, self.environment_texture, *self.shaded_textures.values(),
                    *unique_textures, *([self._colour_vbo] if self._colour_vbo is not None else []),
                    *([self._normal_vbo] if self._normal_vbo is not None else [])):
            obj.release()
