"""Real-time shadows of the split environment's compact lights (mode `vm-lights`).

One depth-only shadow map per light (at most numpy_shading.MAX_SHADOWED_LIGHTS), the tiles of
one depth texture (an atlas: one sampler, any number of lights): tile k is an orthographic view
of the mesh along the light's world direction R_y(α)·d_k, fitted to the mesh's convex hull as
seen from the light (square texels, a margin for the filter kernel).  The maps are rebuilt when
the environment rotation (or the light list) changes, and only then: turning the camera costs
nothing here.

`LightFrame` is the numpy half (the matrices and the scales the shader needs); `ShadowMaps`
owns the GL texture, renders the tiles and sets the uniforms of shaders/shadows.glsl, which
filters them (PCSS):

* a blocker search (5 taps: the centre and 4 on a Vogel disc) over the disc the light's cone
  can cast a penumbra into: radius tan(r)·(receiver depth − the map's near plane) in texels;
* no blocker: the light is fully visible (exactly 1);
* else PCF over a disc of radius tan(r)·(receiver − mean blocker distance), the penumbra a disc
  light of angular radius r casts past an occluder edge that far away: 8 hardware-compared
  (bilinear, 2×2) taps, uniform over the disc; a 0.5° sun gets about a texel, a 10° lamp tens;
  radii are clamped to [MIN_KERNEL_TEXELS, MAX_KERNEL_TEXELS]; the tap pattern is turned per
  pixel (noise rather than banding in wide penumbrae);
* depth compared against the receiver's plane (its geometric normal, from the derivatives of the
  fragment's position: exact within a triangle) extrapolated to each tap (receiver-plane depth
  bias, so a wide kernel on a sloped receiver neither self-shadows nor needs a larger bias),
  minus a slope-scaled bias of SLOPE_BIAS_TEXELS texels × the plane's depth slope and a
  constant CONSTANT_BIAS (of the depth range) for the depth texture's rounding.  The tiles are
  rendered with a small glPolygonOffset as a margin; a factor of 1.5 already detaches contact
  shadows by about 1.5 texels (tests/viewer/test_viewer_lights.py's contact test sees it).

* cut-outs (a look with MASK or BLEND materials, viewer.renderer): the tiles are drawn per
  material, the cut-out ones with the mesh shader's alpha test (shaders/shadow.frag.glsl's
  CUTOUTS: one texture fetch per fragment, and no early depth test), so a card's shadow has
  its holes; the opaque ones with the plain program.

* the shadow terminator: on a smooth face the lookups start from the fragment moved onto the
  curved surface of its vertex normals (baker.rays.light_visibility's terminator offset, in
  shaders/terminator.glsl), whose plane is then the shading normal's (receiver plane, normal
  offset, the disc's share above it); the triangle comes from two data textures
  (`terminator_arrays`: faces in draw order, found by gl_PrimitiveID plus the draw's first face,
  and vertices), 4 texel fetches a fragment.  Flat faces (flag 0) keep the flat lookups, bit for bit.

Cost on llvmpipe: it runs both sides of a branch under a lane mask, and a loop's body at least
once, so early-outs save nothing; a frame pays the 13 taps of every light at every pixel of the
mesh.  The light loop is unrolled per light count (renderer variants): no lights, no cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import shaders
from .camera import gl_bytes
from .numpy_shading import MAX_SHADOWED_LIGHTS

DEFAULT_TILE = 2048            # shadow-map texels per side, per light
MAX_KERNEL_TEXELS = 48.0       # largest blocker-search / PCF radius, texels
MIN_KERNEL_TEXELS = 1.0        # smallest PCF radius (anti-aliased edge of a point-like light)
SLOPE_BIAS_TEXELS = 1.5        # slope-scaled bias: texels of the receiver plane's depth slope
CONSTANT_BIAS = 2e-5           # of the depth range
NORMAL_OFFSET_TEXELS = 2.0     # the receiver moved off its surface, texels × sin(g, l)
POLYGON_OFFSET = (0.5, 1.0)    # glPolygonOffset(factor, units) of the shadow pass: a margin
MARGIN_TEXELS = MAX_KERNEL_TEXELS + 2.0  # empty border of each tile: the kernel never leaves it
DATA_WIDTH = 4096              # texels per row of the terminator's triangle textures (a power of two)
MAX_ANGULAR_RADIUS = 1.4      # radians: a light's penumbra is fitted for at most this radius (tan stays finite)


def hull_points(vertices: np.ndarray, limit: int = 2048) -> np.ndarray:
    """Points whose projections bound the mesh's in every direction: the vertices of its convex
    hull (all vertices when there are few; the bounding box's corners when the hull fails)."""
    pts = np.asarray(vertices, dtype=np.float64)
    if len(pts) <= limit:
        return pts
    try:
        from scipy.spatial import ConvexHull

        return pts[ConvexHull(pts).vertices]
    except Exception:  # coplanar points (QhullError) or no scipy: the bounding box's corners
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


@dataclass(frozen=True)
class LightFrame:
    """The orthographic view of one light: world → tile NDC (`ndc`, for rendering the tile) and
    world → atlas (s, t, depth) in [0, 1] (`lookup`, for the shader), depth 0 nearest the light.

    texel_world: a texel's side in world units; depth_world: the depth range in world units;
    penumbra_scale K: the PCF radius in texels per unit of stored depth between receiver and
    blocker, tan r · depth_world / texel_world."""

    direction: np.ndarray
    ndc: np.ndarray
    lookup: np.ndarray
    tile_rect: tuple            # (s0, t0, s1, t1): the tile's first and last texel centres
    texel_world: float
    depth_world: float
    penumbra_scale: float

    @staticmethod
    def fit(direction, points: np.ndarray, tan_radius: float, tile: int, atlas_size: tuple,
            origin: tuple) -> "LightFrame":
        """The frame of a light toward unit `direction` (world) over `points` (n, 3); the tile
        of `tile` texels sits at texel `origin` (x, y) of an atlas of `atlas_size` (w, h)."""
        l = np.asarray(direction, dtype=np.float64)
        l = l / np.linalg.norm(l)
        ref = np.array([0.0, 1.0, 0.0]) if abs(l[1]) < 0.99 else np.array([1.0, 0.0, 0.0])
        e1 = np.cross(ref, l)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(l, e1)
        x, y, z = points @ e1, points @ e2, points @ l
        cx, cy = 0.5 * (x.max() + x.min()), 0.5 * (y.max() + y.min())
        half = 0.5 * max(x.max() - x.min(), y.max() - y.min(), 1e-9)
        half *= tile / (tile - 2.0 * MARGIN_TEXELS)             # room for the kernel
        pad = 0.01 * (z.max() - z.min()) + 1e-6 * half
        z_near, z_far = z.max() + pad, z.min() - pad            # z grows toward the light
        depth_world = z_near - z_far
        view = np.eye(4)
        view[0, :3], view[0, 3] = e1 / half, -cx / half          # x_ndc
        view[1, :3], view[1, 3] = e2 / half, -cy / half          # y_ndc
        view[2, :3], view[2, 3] = -2.0 * l / depth_world, 2.0 * z_near / depth_world - 1.0
        aw, ah = atlas_size
        s0, t0 = origin[0] / aw, origin[1] / ah
        sw, th = tile / aw, tile / ah
        to_atlas = np.array([[0.5 * sw, 0, 0, s0 + 0.5 * sw], [0, 0.5 * th, 0, t0 + 0.5 * th],
                             [0, 0, 0.5, 0.5], [0, 0, 0, 1.0]])
        texel_world = 2.0 * half / tile
        return LightFrame(direction=l, ndc=view, lookup=to_atlas @ view,
                          tile_rect=(s0 + 0.5 / aw, t0 + 0.5 / ah, s0 + sw - 0.5 / aw, t0 + th - 0.5 / ah),
                          texel_world=texel_world, depth_world=depth_world,
                          penumbra_scale=tan_radius * depth_world / texel_world)


def scene_shadow_maps(renderer) -> "ShadowMaps":
    """The ShadowMaps of a viewer.renderer.Renderer's scene: its buffers and lights, its faces in
    draw order for the terminator, its draws' materials when its look has cut-outs."""
    scene = renderer.scene
    cutouts = None
    if renderer.cutouts:
        cutouts = (renderer._colour_vbo, [(first, count, renderer.base_textures[k], renderer.look.materials[k])
                                          for k, first, count in renderer.draws])
    return ShadowMaps(renderer.ctx, renderer._vbo, renderer._ibo, scene.vertices, scene.lights,
                      tile=renderer.shadow_tile, normals=scene.normals,
                      faces=np.asarray(scene.faces)[renderer.face_order], cutouts=cutouts)


def atlas_layout(count: int, tile: int) -> tuple[tuple[int, int], list[tuple[int, int]]]:
    """(atlas (w, h), tile origins) for `count` tiles: 1 × 1, 2 × 1 or 2 × 2."""
    cols = 1 if count <= 1 else 2
    rows = 1 if count <= 2 else 2
    origins = [((k % cols) * tile, (k // cols) * tile) for k in range(max(count, 1))]
    return (cols * tile, rows * tile), origins


class ShadowMaps:
    """The shadow-map atlas of a scene's lights; `update(alpha)` re-renders it when α changed."""

    def __init__(self, ctx, vbo, ibo, vertices: np.ndarray, lights, tile: int = DEFAULT_TILE,
                 normals: np.ndarray | None = None, faces: np.ndarray | None = None, cutouts=None):
        """normals (n, 3) and faces (m, 3) in draw order: the triangles of the terminator offset
        (`terminator_textures`); without them every face is drawn as flat.  cutouts: (the
        colour buffer (base-colour UV, RGBA), [(first face, count, base-colour texture,
        MaterialLook)] per draw) of a look with cut-outs, which the tiles then have too."""
        if len(lights) > MAX_SHADOWED_LIGHTS:
            raise ValueError(f"at most {MAX_SHADOWED_LIGHTS} shadowed lights, got {len(lights)}")
        limit = int(ctx.info.get("GL_MAX_TEXTURE_SIZE", 4096))
        self.terminator = True   # the terminator offset on (False: lookups from the flat triangles)
        self.face_texture, self.vertex_texture = terminator_textures(ctx, vertices, normals, faces)
        cols = 1 if len(lights) <= 1 else 2
        self.ctx, self.lights = ctx, list(lights)
        self.tile = int(min(tile, limit // cols))
        self.size, self.origins = atlas_layout(len(lights), self.tile)
        self.points = hull_points(vertices)
        self.depth = ctx.depth_texture(self.size)
        self.fbo = ctx.framebuffer(depth_attachment=self.depth)
        # one texture, two samplers: hardware comparison with bilinear PCF, and raw depths
        self.compare = ctx.sampler(texture=self.depth, filter=(ctx.LINEAR, ctx.LINEAR),
                                   compare_func="<=", repeat_x=False, repeat_y=False)
        self.raw = ctx.sampler(texture=self.depth, filter=(ctx.NEAREST, ctx.NEAREST),
                               compare_func="", repeat_x=False, repeat_y=False)
        self.program = shaders.program(ctx, "shadow.vert.glsl", "shadow.frag.glsl")
        buffers = [(vbo, "3f 3f 2f", "in_position", "in_normal", "in_uv")]
        self.vao = ctx.vertex_array(self.program, buffers, ibo, skip_errors=True)
        self.cutouts = self.cut_program = self.cut_vao = None
        if cutouts is not None:   # the opaque materials keep the plain program (early depth test)
            self.cutouts = cutouts[1]
            self.cut_program = shaders.program(ctx, "shadow.vert.glsl", "shadow.frag.glsl", {"CUTOUTS": None})
            self.cut_vao = ctx.vertex_array(self.cut_program, buffers + [(cutouts[0], "2f 4f", "in_colour_uv",
                                                                           "in_colour")], ibo, skip_errors=True)
        self.frames: list[LightFrame] = []
        self.alpha = None
        self.renders = 0   # how many times the atlas was rendered (tests: rebuilt only on change)

    def update(self, alpha: float) -> None:
        """Re-render the tiles for the environment rotated by α (radians) unless they show it."""
        key = round(math.remainder(alpha, 2.0 * math.pi), 9)
        if key == self.alpha:
            return
        ctx = self.ctx
        self.frames = [LightFrame.fit(light.world_direction(alpha), self.points,
                                      math.tan(min(light.angular_radius, MAX_ANGULAR_RADIUS)), self.tile, self.size, origin)
                       for light, origin in zip(self.lights, self.origins)]
        previous = ctx.fbo
        self.fbo.use()
        self.fbo.clear(depth=1.0)
        ctx.enable(ctx.DEPTH_TEST)
        ctx.disable(ctx.CULL_FACE | ctx.BLEND)
        ctx.depth_func = "<"
        ctx.polygon_offset = POLYGON_OFFSET
        for frame, origin in zip(self.frames, self.origins):
            ctx.viewport = (origin[0], origin[1], self.tile, self.tile)
            self.program["light_ndc"].write(gl_bytes(frame.ndc))
            if self.cutouts is None:
                self.vao.render()
                continue
            self.cut_program["light_ndc"].write(gl_bytes(frame.ndc))
            for first, count, texture, material in self.cutouts:   # each cut-out material's alpha test
                if material.alpha_cutoff <= 0:
                    self.vao.render(vertices=3 * count, first=3 * first)
                    continue
                texture.use(6)
                prog = self.cut_program
                prog["base_map"], prog["base_alpha"] = 6, float(material.base_colour[3])
                prog["alpha_cutoff"] = float(material.alpha_cutoff)
                self.cut_vao.render(vertices=3 * count, first=3 * first)
        ctx.polygon_offset = (0.0, 0.0)
        if previous is not None:
            previous.use()
        self.alpha = key
        self.renders += 1

    def bind(self, prog, compare_unit: int, raw_unit: int, face_unit: int = 7, vertex_unit: int = 8) -> None:
        """Bind the samplers and the terminator's triangles and set the light uniforms of
        shaders/shadows.glsl (shadow_face_offset is the caller's, per draw)."""
        self.compare.use(compare_unit)
        self.raw.use(raw_unit)
        self.face_texture.use(face_unit)
        self.vertex_texture.use(vertex_unit)
        n = MAX_SHADOWED_LIGHTS
        dirs, powers, rects, params = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 4)), np.zeros((n, 4))
        sin_radius = np.zeros(n)
        mats = np.tile(np.eye(4), (n, 1, 1))
        for k, (light, frame) in enumerate(zip(self.lights, self.frames)):
            dirs[k], powers[k], rects[k], mats[k] = frame.direction, light.power, frame.tile_rect, frame.lookup
            sin_radius[k] = np.sin(light.angular_radius)
            params[k] = (frame.penumbra_scale, MAX_KERNEL_TEXELS, MIN_KERNEL_TEXELS, 0.0)
        values = {"shadow_compare": compare_unit, "shadow_depth": raw_unit, "light_count": len(self.frames),
                  "shadow_texel": (1.0 / self.size[0], 1.0 / self.size[1]),
                  "shadow_bias": (CONSTANT_BIAS, SLOPE_BIAS_TEXELS), "shadow_normal_offset": NORMAL_OFFSET_TEXELS,
                  "shadow_faces": face_unit, "shadow_vertices": vertex_unit, "shadow_terminator": int(self.terminator),
                  "shadow_data_shift": self.face_texture.width.bit_length() - 1}
        arrays = {"light_dir": dirs.astype("f4"), "light_power": powers.astype("f4"),
                  "light_sin_radius": sin_radius.astype("f4"),
                  "shadow_rect": rects.astype("f4"), "shadow_params": params.astype("f4"),
                  "shadow_matrix": np.ascontiguousarray(mats.transpose(0, 2, 1), dtype="f4")}  # column-major
        for name, value in values.items():
            if name in prog:   # the GLSL compiler drops what a variant does not use
                prog[name] = value
        for name, data in arrays.items():
            if name in prog:   # ... and trims arrays to the lights a variant has
                prog[name].write(data[:prog[name].array_length].tobytes())

    def release(self) -> None:
        ctx = self.ctx
        if ctx.fbo is self.fbo:
            ctx.detect_framebuffer(0).use()
        for obj in (self.vao, self.compare, self.raw, self.fbo, self.depth, self.face_texture,
                    self.vertex_texture, *([self.cut_vao] if self.cut_vao is not None else [])):
            obj.release()


def terminator_arrays(vertices: np.ndarray, normals: np.ndarray | None, faces: np.ndarray | None,
                      width: int = DATA_WIDTH) -> tuple[np.ndarray, np.ndarray]:
    """The terminator offset's triangles as shaders/shadows.glsl reads them, row-major in rows
    of `width` texels (a power of two): per face (its rows of `faces`, in draw order) RGBA32UI (corners' vertex
    numbers, 1 where smooth: baker.rays.light_visibility.smooth_faces of the float32 values),
    per vertex one RGBA32UI texel (the float32 position's bits, the unit normal as `octahedral`
    coordinates: within 5e-5 rad).  Without normals or faces: one flat dummy face."""
    from baker.rays.light_visibility import smooth_faces

    position = np.asarray(vertices, dtype=np.float32)
    if normals is None or faces is None or not len(faces):
        faces, normals = np.zeros((1, 3), np.int64), np.zeros_like(position)
    n = np.asarray(normals, dtype=np.float64)
    n = (n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)).astype(np.float32)
    faces = np.asarray(faces, dtype=np.int64)
    smooth = smooth_faces(position.astype(np.float64)[faces], n.astype(np.float64)[faces])
    face_data = np.zeros((len(faces), 4), np.uint32)
    face_data[:, :3], face_data[:, 3] = faces, smooth
    vertex_data = np.zeros((len(position), 4), np.uint32)
    vertex_data[:, :3], vertex_data[:, 3] = position.view(np.uint32), octahedral(n)
    return _rows(face_data, width), _rows(vertex_data, width)


def octahedral(normals: np.ndarray) -> np.ndarray:
    """Unit normals (n, 3) as uint32 (n,): octahedral coordinates (x, y) in [−1, 1], the lower
    hemisphere folded over the diagonals, as signed 16-bit integers (x low, y high) of 32767
    steps; shaders/shadows.glsl's `triangle_corner` decodes them (zero normals give +Z)."""
    n = np.asarray(normals, dtype=np.float64)
    n = n / np.maximum(np.abs(n).sum(axis=1, keepdims=True), 1e-30)
    x, y, z = n[:, 0], n[:, 1], n[:, 2]
    sx, sy = np.where(x >= 0, 1.0, -1.0), np.where(y >= 0, 1.0, -1.0)
    fx, fy = np.where(z < 0, (1 - np.abs(y)) * sx, x), np.where(z < 0, (1 - np.abs(x)) * sy, y)
    q = np.round(np.clip(np.stack([fx, fy], 1), -1, 1) * 32767).astype(np.int16).view(np.uint16)
    return q[:, 0].astype(np.uint32) | (q[:, 1].astype(np.uint32) << 16)


def _rows(texels: np.ndarray, width: int) -> np.ndarray:
    """(k, 4) texels as a (rows, width, 4) image, zero-padded."""
    rows = max(1, -(-len(texels) // width))
    out = np.zeros((rows * width, 4), texels.dtype)
    out[:len(texels)] = texels
    return out.reshape(rows, width, 4)


def terminator_textures(ctx, vertices, normals, faces):
    """(face texture RGBA32UI, vertex texture RGBA32F) of `terminator_arrays`, nearest (texelFetch)."""
    limit = int(ctx.info.get("GL_MAX_TEXTURE_SIZE", 4096))
    width = min(DATA_WIDTH, 1 << (limit.bit_length() - 1))      # a power of two: shifts, not divisions
    out = []
    for image, dtype in zip(terminator_arrays(vertices, normals, faces, width), ("u4", "u4")):
        tex = ctx.texture((image.shape[1], image.shape[0]), 4, np.ascontiguousarray(image).tobytes(), dtype=dtype)
        tex.filter = (ctx.NEAREST, ctx.NEAREST)
        tex.repeat_x = tex.repeat_y = False
        out.append(tex)
    return tuple(out)
