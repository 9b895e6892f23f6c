"""The viewer's shading maths in numpy, the reference its GLSL is tested against, and the one
table of the numbers the GLSL selects by.

Everything follows DESIGN.md ("Shading models", "Colour") and baker/equirect.py; the GLSL
twins live in shaders/mesh.frag.glsl (`shade`) and shaders/tonemap.glsl (baker.display's
`tonemap`, `linear_to_srgb`).  The shaders name modes and tone maps only (MODE_VM,
TONEMAP_ACES, ...): `GLSL_CONSTANTS` gives those names their numbers, from MODE_INDEX and
TONEMAP_INDEX (and the size of the light arrays, MAX_SHADOWED_LIGHTS), and viewer.shaders
injects them into every shader as #defines.
"""

from __future__ import annotations

import numpy as np

from baker import equirect
from baker.display import TONEMAPS

# Viewer modes.  "shaded" shows the texture-space map of the baker's `vm` model that
# `vismap shade` stored in the bundle (viewer.scene.SHADED_MODELS), "reference" the stored
# ray-traced one; "vm-lights" is the VM on the residual of the environment plus its compact
# lights (baker.lights), each shadowed in real time by a shadow map (viewer.shadows);
# "flat" (a fixed directional light, no maps) is for the figures only.  New modes are appended,
# so the numbers (and the window's keys 1..N) of the others stay.
MODES = ("vm", "ao", "no-occlusion", "reference", "shaded", "visibility", "bent", "vm-lights")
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
          cone: np.ndarray | None = None) -> np.ndarray:
    """Radiance (..., 3) of one mode at points with V (...,), B (..., 3) as filtered (not yet
    re-normalised), interpolated normals N (..., 3); irradiance: (h, w, 3) equirect E; alpha:
    environment rotation in radians; shaded: (..., 3) texture-space radiance for the map modes.

    vm-lights: irradiance is the residual's E_res, lights the baker.lights.Light list and
    light_visibility (..., len(lights)) each light's visible fraction (default 1: numpy has no
    shadow maps, the caller gives what it knows):
    (ρ/π)·[V·E_res(B) + Σ_l P_l·max(0, N·R_y(α) d_l)·vis_l]; with `cone` (the residual's
    bent-cone stack, for a cosine-weighted VM) V·Ē_θ(B), sin²θ = V, replaces V·E_res(B).
    """
    n = normal / np.linalg.norm(normal, axis=-1, keepdims=True)
    length = np.linalg.norm(bent, axis=-1, keepdims=True)
    b = np.where(length > 1e-6, bent / np.maximum(length, 1e-30), n)
    v = np.asarray(visibility, dtype=np.float64)[..., None]
    if mode == "vm":
        e = equirect.sample_bilinear(irradiance, equirect.environment_lookup_direction(b, alpha))
        return albedo / np.pi * v * e
    if mode == "vm-lights":
        if cone is not None:   # the bent cone (baker.cone_irradiance) for a cosine-weighted VM
            from baker.cone_irradiance import cone_lookup

            e = cone_lookup(cone, v[..., 0], b, alpha)
        else:
            e = equirect.sample_bilinear(irradiance, equirect.environment_lookup_direction(b, alpha))
        return albedo / np.pi * (v * e + light_irradiance(n, lights, alpha, light_visibility))
    if mode == "ao":
        return np.repeat(albedo * v, 3, axis=-1)
    if mode == "no-occlusion":
        e = equirect.sample_bilinear(irradiance, equirect.environment_lookup_direction(n, alpha))
        return albedo / np.pi * e
    if mode in ("reference", "shaded"):
        return np.asarray(shaded, dtype=np.float64)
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


def bilinear_texture(image_top_first: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """GL_LINEAR + CLAMP_TO_EDGE lookup of a map stored row 0 = top (v = 1) at GL uv (..., 2).

    The viewer uploads such maps flipped, so GL's t = v addresses row (1 − v)·R from the top.
    """
    from baker.bilinear import bilinear

    img = np.asarray(image_top_first, dtype=np.float64)[::-1]
    h, w = img.shape[:2]
    return bilinear(img, uv[..., 0] * w - 0.5, uv[..., 1] * h - 0.5)
