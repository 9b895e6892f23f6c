"""The viewer's shading maths in numpy, the reference its GLSL is tested against, and the one
table of the numbers the GLSL selects by.

Everything follows docs/conventions.md ("Shading models", "Colour") and
baker/environments/equirect.py; the GLSL
twins live in shaders/mesh.frag.glsl (`shade`) and shaders/tonemap.glsl (baker.common.display's
`tonemap`, `linear_to_srgb`).  The shaders name modes and tone maps only (MODE_VM,
TONEMAP_ACES, ...): `GLSL_CONSTANTS` gives those names their numbers, from MODE_INDEX and
TONEMAP_INDEX (and the size of the light arrays, MAX_SHADOWED_LIGHTS), and viewer.shaders
injects them into every shader as #defines.

The asset's base colour (baker.gltf.look: factor × texture at the base-colour UVs × vertex colour,
all linear; `base_colour`) replaces the grey albedo ρ in every radiance mode, as the GLSL's
BASE_COLOUR variant does; textures are looked up as the viewer holds them (`uploaded_texture`:
RGBA16F, GL_LINEAR, REPEAT).  The asset's normal maps tilt the shading normal N of every mode
(`mapped_normal`, the GLSL's NORMAL_MAP variant).
"""

from __future__ import annotations

import numpy as np

from baker.environments import equirect
from baker.common.display import TONEMAPS

from .modes import MODES

# Viewer modes (viewer.modes) by number; "flat" (a fixed directional light, no maps) is for the
# figures only.
MODE_INDEX = {name: i for i, name in enumerate(MODES)} | {"flat": len(MODES)}
COLOUR_MODES = ("visibility", "bent")       # shown as values, not as radiance
LIGHT_MODES = ("vm-lights",)                # modes that use the split environment's lights
MAX_SHADOWED_LIGHTS = 4                     # lights the viewer draws (the brightest first)
TONEMAP_INDEX = {name: i for i, name in enumerate(TONEMAPS)}


def glsl_name(prefix: str, name: str) -> str:
    """The GLSL name of a mode or tone map: glsl_name("MODE", "no-occlusion") = "MODE_NO_OCCLUSION"."""
    return f"{prefix}_{name.upper().replace('-', '_')}"


GLSL_CONSTANTS = ({glsl_name("MODE", m): i for m, i in MODE_INDEX.items()}
                  | {glsl_name("TONEMAP", t): i for t, i in TONEMAP_INDEX.items()}
                  | {"MAX_SHADOWED_LIGHTS": MAX_SHADOWED_LIGHTS})


def shade(mode: str, visibility: np.ndarray, bent: np.ndarray, normal: np.ndarray,
          irradiance: np.ndarray | None, alpha: float, albedo: float,
          shaded: np.ndarray | None = None, lights=(), light_visibility=None,
          cone: np.ndarray | None = None, base_colour: np.ndarray | None = None) -> np.ndarray:
    """Radiance (..., 3) of one mode at points with V (...,), B (..., 3) as filtered (not yet
    re-normalised), interpolated normals N (..., 3); irradiance: (h, w, 3) equirect E; alpha:
    environment rotation in radians; shaded: (..., 3) texture-space radiance for the map modes.

    vm-lights: irradiance is the residual's E_res, lights the baker.environments.lights.Light list and
    light_visibility (..., len(lights)) each light's visible fraction (default 1: numpy has no
    shadow maps, the caller gives what it knows):
    (ρ/π)·[V·E_res(B) + Σ_l P_l·max(0, N·R_y(α) d_l)·vis_l]; with `cone` (the residual's
    bent-cone stack, for a cosine-weighted VM) V·Ē_θ(B), sin²θ = V, replaces V·E_res(B).

    base_colour: the asset's linear base colour (..., 3) (`base_colour`), which replaces the
    scalar albedo, and tints the stored maps of 'reference' and 'shaded' (stored at albedo 1
    for that); the colour modes ('visibility', 'bent') show their values as they are.
    """
    if base_colour is not None:
        albedo = np.asarray(base_colour, dtype=np.float64)
    n = normal / np.linalg.norm(normal, axis=-1, keepdims=True)
    length = np.linalg.norm(bent, axis=-1, keepdims=True)
    b = np.where(length > 1e-6, bent / np.maximum(length, 1e-30), n)
    v = np.asarray(visibility, dtype=np.float64)[..., None]
    if mode == "vm":
        e = equirect.sample_bilinear(irradiance, equirect.environment_lookup_direction(b, alpha))
        return albedo / np.pi * v * e
    if mode == "vm-lights":
        if cone is not None:   # the bent cone (baker.environments.cone_irradiance) for a cosine-weighted VM
            from baker.environments.cone_irradiance import cone_lookup

            e = cone_lookup(cone, v[..., 0], b, alpha)
        else:
            e = equirect.sample_bilinear(irradiance, equirect.environment_lookup_direction(b, alpha))
        return albedo / np.pi * (v * e + light_irradiance(n, lights, alpha, light_visibility))
    if mode == "ao":
        if base_colour is not None:
            return albedo * v
        return np.repeat(albedo * v, 3, axis=-1)
    if mode == "no-occlusion":
        e = equirect.sample_bilinear(irradiance, equirect.environment_lookup_direction(n, alpha))
        return albedo / np.pi * e
    if mode in ("reference", "shaded"):
        return np.asarray(shaded, dtype=np.float64) * (1.0 if base_colour is None else albedo)
    if mode == "visibility":
        return np.repeat(v, 3, axis=-1)
    if mode == "bent":
        return 0.5 * b + 0.5
    raise ValueError(f"unknown mode {mode!r}")


def light_irradiance(normal: np.ndarray, lights, alpha: float, visibility=None) -> np.ndarray:
    """Σ_l P_l·max(0, N·l_world)·vis_l (..., 3) for unit normals (..., 3); visibility
    (..., len(lights)) or None (all 1)."""
    out = np.zeros(np.shape(normal)[:-1] + (3,))
    for k, light in enumerate(lights):
        cos = np.maximum(normal @ light.world_direction(alpha), 0.0)
        if visibility is not None:
            cos = cos * np.asarray(visibility, dtype=np.float64)[..., k]
        out += cos[..., None] * np.asarray(light.power, dtype=np.float64)
    return out


def triangle_weights(position: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Barycentric weights (m, 3) of points (m, 3) in triangles (m, 3, 3), clamped to the triangle
    and summing to 1; the centroid for a degenerate one (shaders/terminator.glsl's twin)."""
    a, b, c = (np.asarray(corners, dtype=np.float64)[:, i] for i in range(3))
    e1, e2, d = b - a, c - a, np.asarray(position, dtype=np.float64) - a
    dot = lambda x, y: np.einsum("md,md->m", x, y)
    d00, d01, d11, d20, d21 = dot(e1, e1), dot(e1, e2), dot(e2, e2), dot(d, e1), dot(d, e2)
    den = d00 * d11 - d01 * d01
    s = np.divide(1.0, den, out=np.zeros_like(den), where=den > 0)
    w = np.where((den > 0)[:, None], np.stack([np.zeros_like(den), (d11 * d20 - d01 * d21) * s,
                                               (d00 * d21 - d01 * d20) * s], 1), [0.0, 1 / 3, 1 / 3])
    w[:, 0] = 1.0 - w[:, 1] - w[:, 2]
    w = np.maximum(w, 0.0)
    return w / np.maximum(w.sum(axis=1, keepdims=True), 1e-30)


def shadow_start(position: np.ndarray, corners: np.ndarray, corner_normals: np.ndarray):
    """(q, curved): where vm-lights' shadow lookups of fragments at `position` (m, 3) on the
    triangles corners (m, 3, 3) with vertex normals (m, 3, 3) start, and whether that is on the
    curved surface (then the lookups use the shading normal's plane): the weights of the point
    (`triangle_weights`), then the baker's terminator offset
    (baker.rays.light_visibility.terminator_origins), as shaders/shadows.glsl's `shadow_start`."""
    from baker.rays.light_visibility import terminator_origins

    return terminator_origins(position, triangle_weights(position, corners), corners, corner_normals)


def bilinear_texture(image_top_first: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """GL_LINEAR + CLAMP_TO_EDGE lookup of a map stored row 0 = top (v = 1) at GL uv (..., 2).

    The viewer uploads such maps flipped, so GL's t = v addresses row (1 − v)·R from the top.
    """
    from baker.common.bilinear import bilinear

    img = np.asarray(image_top_first, dtype=np.float64)[::-1]
    h, w = img.shape[:2]
    return bilinear(img, uv[..., 0] * w - 0.5, uv[..., 1] * h - 0.5)


def sampled_texture(image_top_first: np.ndarray, uv: np.ndarray, sampler=None) -> np.ndarray:
    """A base-colour texture looked up as the GL does with its glTF sampler (baker.gltf.look.Sampler;
    None: linear, repeat): GL_NEAREST or GL_LINEAR magnification, REPEAT or CLAMP_TO_EDGE per
    axis (mirrored repeat is drawn as repeat, as the viewer does), no minification."""
    from baker.common.bilinear import bilinear
    from baker.gltf.look import CLAMP, NEAREST, Sampler

    sampler = sampler or Sampler()
    img = np.asarray(image_top_first, dtype=np.float64)[::-1]      # row 0 = v 0
    h, w = img.shape[:2]
    x, y = uv[..., 0] * w, uv[..., 1] * h                          # texel coordinates, edges at integers
    clamp_x, clamp_y = sampler.wrap_s == CLAMP, sampler.wrap_t == CLAMP
    if sampler.mag_filter == NEAREST:
        i = np.floor(x).astype(np.int64)
        j = np.floor(y).astype(np.int64)
        i = np.clip(i, 0, w - 1) if clamp_x else np.mod(i, w)
        j = np.clip(j, 0, h - 1) if clamp_y else np.mod(j, h)
        return img[j, i]
    if not clamp_y:                                                 # repeat in v: one more row
        img = np.concatenate([img, img[:1]])
        y = np.mod(y - 0.5, h)
    else:
        y = y - 0.5
    return bilinear(img, x - 0.5, y, wrap_x=not clamp_x)


def uploaded_texture(texture: np.ndarray) -> np.ndarray:
    """A base-colour texture (H, W, 4) as the viewer holds it: RGBA16F, linear. Half floats keep
    the linear values that baker.gltf.look decoded (8-bit sRGB, 16-bit and float sources alike) to
    a relative 2⁻¹¹, at half the memory of RGBA32F, and filter and mip-map in linear."""
    return np.ascontiguousarray(np.asarray(texture, dtype=np.float32).astype(np.float16))


def base_colour(look, faces: np.ndarray, face: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The asset's linear base colour (..., 3) at points of the mesh: `face` (...) indexes
    `faces` (m, 3) and `look.material`, `weights` (..., 3) are the barycentric weights of that
    face's corners.  factor × texture (`sampled_texture` of `uploaded_texture`, at the
    interpolated base-colour UVs) × interpolated vertex colour; alpha is not used."""
    face = np.asarray(face, dtype=np.int64)
    corners = np.asarray(faces, dtype=np.int64)[face]                  # (..., 3)
    w = np.asarray(weights, dtype=np.float64)[..., None]
    uv = (np.asarray(look.colour_uv, np.float64)[corners] * w).sum(axis=-2)
    vertex = (np.asarray(look.vertex_colour, np.float64)[corners, :3] * w).sum(axis=-2)
    material = np.asarray(look.material)[face]
    out = np.zeros(face.shape + (3,))
    for k, mat in enumerate(look.materials):     # one vectorised lookup per material
        on = material == k
        colour = np.asarray(mat.base_colour[:3], dtype=np.float64)
        if mat.texture is not None:
            colour = colour * sampled_texture(uploaded_texture(mat.texture)[..., :3], uv[on],
                                              getattr(mat, "sampler", None))
        out[on] = colour * vertex[on]
    return out


def mapped_normal(normal: np.ndarray, tangent: np.ndarray, normal_uv: np.ndarray,
                  texture: np.ndarray, scale: float = 1.0, sampler=None) -> np.ndarray:
    """The shading normal (..., 3) as the GLSL's NORMAL_MAP variant (`mapped_normal`) makes it
    from interpolated normals, TANGENTs (..., 4) and normalTexture UVs (..., 2): the map's RGB
    (texture (H, W, 3) as stored, row 0 = top) as the viewer holds it (`uploaded_texture`) and
    samples it (`sampled_texture`), n_t = (2 rgb − 1)·(scale, scale, 1), in the frame
    T = normalize(t − (N·t) N), B = sign(w)·cross(N, T); N where T or the result vanishes."""
    n = np.asarray(normal, np.float64)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    t4 = np.asarray(tangent, np.float64)
    t = t4[..., :3] - np.sum(n * t4[..., :3], axis=-1, keepdims=True) * n
    length = np.linalg.norm(t, axis=-1, keepdims=True)
    t = t / np.maximum(length, 1e-30)
    b = np.where(t4[..., 3:] < 0, -1.0, 1.0) * np.cross(n, t)
    rgba = np.concatenate([texture, np.ones(np.shape(texture)[:2] + (1,))], axis=2)
    m = 2.0 * sampled_texture(uploaded_texture(rgba)[..., :3], normal_uv, sampler) - 1.0
    p = scale * m[..., :1] * t + scale * m[..., 1:2] * b + m[..., 2:] * n
    lp = np.linalg.norm(p, axis=-1, keepdims=True)
    ok = (length > 1e-9) & (lp > 1e-12)
    return np.where(ok, p / np.maximum(lp, 1e-30), n)
