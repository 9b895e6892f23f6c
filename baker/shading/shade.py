"""Diffuse shading in texture space: the seed's diffuse shaded map, its comparisons, one entry.

Every map here is (R, R, 3) float32 linear RADIANCE of a Lambertian surface of albedo ρ,
before exposure and tone mapping, with row 0 at the top of the texture (baker.bundle) —
exactly the shading models of docs/conventions.md (baker.common.shading_models names them):

* "vm" (seed §1, Figure 3 row 3):  (ρ/π) · V · E_α(B), one bilinear lookup of the cosine-filtered
  map per texel (E_α(n) = E(R_y(−α) n), baker.environments.equirect.sample_bilinear: GL_LINEAR, REPEAT in
  u, CLAMP_TO_EDGE in v).  Computed for every texel: the bundle's V and B are gutter-filled,
  so the shaded map is mip-safe too.  A `--weighting cosine` bundle gives V_cos · E(B_cos).
* "no-occlusion":  (ρ/π) · E_α(N), N the shading normal re-rasterised from the bundle's mesh
  (baker.shading.surface), gutters filled by pull-push.
* "reference":  the ray-traced direct lighting of baker.shading.reference.
* "vm-lights":  the seed's VM on the environment's residual plus its compact lights with soft
  shadows (baker.environments.lights splits them off; baker.rays.light_visibility traces them):
      (ρ/π) · [ V · E_res,α(B)  +  Σ_l P_l · max(0, N · l_α) · vis_l ],   l_α = R_y(α) d_l.
  For a cosine-weighted bundle E_res(B) is read through the bent cone of aperture sin²θ = V
  (baker.environments.cone_irradiance).  The lights' term is computed on surface texels and gutter-filled;
  the VM term everywhere.  On smooth faces the shadow rays start from the curved surface of the
  vertex normals (the shadow terminator offset, `shadow_ray_starts`); the bake's V and B do not.
* "vm-transfer":  vm-lights' shadowed lights, and for the residual the bundle's shadowed SH
  transfer (`vismap bake --transfer`, bands 0–4) against the residual's coefficients rotated
  exactly about +Y (baker.environments.shn, baker.common.sh):
      (ρ/π) · [ Σ_k T_k L_res,k(α)  +  Σ_l P_l · max(0, N · l_α) · vis_l ].
  One fraction and one direction cannot say which part of a wide one-sided light is blocked;
  the transfer can (Sloan, Kautz & Snyder 2002).  Needs a bundle with transfer.exr.
`shade` makes any of them; baker.bundle.shaded keeps them in the bundle.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..environments import equirect
from ..bundle.spec import Bundle
from ..environments.cone_irradiance import cone_lookup, cone_stack
from ..common.errors import UserError
from ..common.images import srgb_preview, write_exr, write_png
from ..environments.irradiance import DEFAULT_SIZE, irradiance_map
from ..rays.light_visibility import DEFAULT_LIGHT_RAYS, light_visibility, terminator_origins
from ..environments.lights import DEFAULT_MAX_LIGHTS, Light, split_environment
from ..environments.shn import residual_coefficients, sh_rotate_y
from .reference import shade_reference
from ..bundle.shaded import normalise_rotation
from ..common.shading_models import check_albedo, DEFAULT_ALBEDO, DEFAULT_SAMPLES, MODELS
from .surface import bundle_mesh, bundle_occluder, surface_texels

_LIGHT_BLOCK_TEXELS = 2048     # texels per visibility batch (fixed: results do not depend on it)


def _vm_radiance(visibility: np.ndarray, e: np.ndarray, albedo: float) -> np.ndarray:
    """(ρ/π) · V · e, (..., 3) float32: the seed's model once the irradiance e is looked up."""
    return ((albedo / np.pi) * np.asarray(visibility)[..., None] * e).astype(np.float32)


def shade_vm_texels(visibility: np.ndarray, bent: np.ndarray, E: np.ndarray,
                    rotation: float = 0.0, albedo: float = DEFAULT_ALBEDO) -> np.ndarray:
    """(ρ/π) · V · E(R_y(−α) B): V (...), B (..., 3) unit, E an equirect irradiance map."""
    lookup = equirect.environment_lookup_direction(bent, rotation) if rotation else bent
    e = equirect.sample_bilinear(np.asarray(E, dtype=np.float32), lookup)
    return _vm_radiance(visibility, e, albedo)


def shade_vm(bundle: Bundle, E: np.ndarray, rotation: float = 0.0,
             albedo: float = DEFAULT_ALBEDO) -> np.ndarray:
    """The diffuse shaded map (R, R, 3) float32 of the bundle's VM under irradiance map E."""
    return shade_vm_texels(bundle.visibility, bundle.bent, E, rotation, albedo)


def shade_no_occlusion(bundle: Bundle, E: np.ndarray, rotation: float = 0.0,
                       albedo: float = DEFAULT_ALBEDO) -> np.ndarray:
    """(ρ/π) · E(R_y(−α) N) per texel (R, R, 3) float32, gutters filled."""
    surface = surface_texels(bundle)
    return surface.to_map(shade_vm_texels(np.ones(len(surface.index)), surface.normal, E,
                                          rotation, albedo))


@dataclass
class Shaded:
    """A shaded map and how it was made (`info` goes into the index and the EXR header)."""

    rgb: np.ndarray
    model: str
    info: dict


def shade(bundle: Bundle, radiance: np.ndarray, model: str, rotation_deg: float = 0.0,
          albedo: float = DEFAULT_ALBEDO, samples: int = DEFAULT_SAMPLES, seed: int = 0,
          threads: int | None = None, E: np.ndarray | None = None, progress=None,
          max_lights: int = DEFAULT_MAX_LIGHTS) -> Shaded:
    """Shade `bundle` under the environment `radiance` (equirect, full resolution) by `model`.

    E: the environment's exact irradiance map (irradiance_map defaults) when already computed
    (vm, no-occlusion); max_lights: vm-lights' most lights split off the environment.
    """
    if model not in MODELS:
        raise UserError(f"unknown shading model {model!r} (choose {', '.join(MODELS)})")
    check_albedo(albedo)
    alpha = np.radians(float(rotation_deg))
    start = time.perf_counter()
    info = {"model": model, "albedo": float(albedo), "rotation_deg": normalise_rotation(rotation_deg),
            "weighting": bundle.meta.get("weighting")}
    if model == "reference":
        result = shade_reference(bundle, radiance, alpha, albedo, samples, seed, threads, progress)
        info.update(samples=result.samples, seed=int(seed), noise=result.noise, rays=result.rays)
        rgb = result.rgb
    elif model == "vm-lights":
        lights, E_res, cone = residual_lighting(radiance, max_lights, uses_cone(bundle))
        rgb = shade_vm_lights(bundle, E_res, lights, alpha, albedo, seed=seed, threads=threads,
                              cone=cone)
        info.update(irradiance=("bent-cone stack of the residual" if cone is not None else
                                "exact {}x{} of the residual".format(*DEFAULT_SIZE)),
                    lights=[light.as_dict() for light in lights], light_rays=DEFAULT_LIGHT_RAYS)
    elif model == "vm-transfer":
        check_transfer(bundle)
        lights, coeffs = residual_coefficients(radiance, max_lights)
        rgb = shade_vm_transfer(bundle, coeffs, lights, alpha, albedo, seed=seed, threads=threads)
        info.update(irradiance="SH bands 0-4 of the residual, shadowed transfer",
                    lights=[light.as_dict() for light in lights], light_rays=DEFAULT_LIGHT_RAYS)
    else:
        if E is None:
            E = irradiance_map(radiance)
            info.update(irradiance="exact {}x{}".format(*DEFAULT_SIZE))
        else:
            info.update(irradiance=f"given {E.shape[1]}x{E.shape[0]}")
        rgb = (shade_vm if model == "vm" else shade_no_occlusion)(bundle, E, alpha, albedo)
    info["seconds"] = round(time.perf_counter() - start, 4)
    return Shaded(rgb=rgb, model=model, info=info)


def uses_cone(bundle: Bundle) -> bool:
    """Whether vm-lights reads the residual through the bent cone (baker.environments.cone_irradiance): for
    cosine-weighted bundles, where it measurably helps."""
    return bundle.meta.get("weighting") == "cosine"


def residual_lighting(radiance: np.ndarray, max_lights: int = DEFAULT_MAX_LIGHTS,
                      cone: bool = False) -> tuple[list[Light], np.ndarray, np.ndarray | None]:
    """What vm-lights reads of an environment: (its compact lights, the residual's exact
    irradiance map, the residual's bent-cone stack when `cone`, else None)."""
    split = split_environment(radiance, max_lights)
    residual = split.residual
    return split.lights, irradiance_map(residual), (cone_stack(residual) if cone else None)


def shade_vm_lights(bundle: Bundle, E_residual: np.ndarray, lights: list[Light],
                    rotation: float = 0.0, albedo: float = DEFAULT_ALBEDO,
                    rays: int = DEFAULT_LIGHT_RAYS, seed: int = 0,
                    threads: int | None = None, cone: np.ndarray | None = None) -> np.ndarray:
    """The vm-lights map (R, R, 3) float32: see the module docstring; rotation α in radians.

    cone: the residual's baker.environments.cone_irradiance stack; used for a cosine-weighted bundle
    (`uses_cone`) instead of E_residual.
    """
    if cone is not None and uses_cone(bundle):
        e = cone_lookup(cone, bundle.visibility, bundle.bent, rotation)
        rgb = _vm_radiance(bundle.visibility, e, albedo)
    else:
        rgb = shade_vm_texels(bundle.visibility, bundle.bent, E_residual, rotation, albedo)
    if not lights:
        return rgb
    return rgb + lights_radiance(bundle, lights, rotation, albedo, rays, seed, threads)


def check_transfer(bundle: Bundle) -> None:
    """UserError unless the bundle carries the shadowed transfer (vm-transfer needs it)."""
    if bundle.transfer is None:
        raise UserError(f"{bundle.path}: no transfer.exr, which the vm-transfer model needs "
                        "(bake it again with --transfer)")


def shade_vm_transfer(bundle: Bundle, coeffs: np.ndarray, lights: list[Light],
                      rotation: float = 0.0, albedo: float = DEFAULT_ALBEDO,
                      rays: int = DEFAULT_LIGHT_RAYS, seed: int = 0,
                      threads: int | None = None) -> np.ndarray:
    """The vm-transfer map (R, R, 3) float32 (module doc): coeffs (25, 3) the residual's SH
    coefficients in the unrotated map's frame; rotation α in radians."""
    check_transfer(bundle)
    rotated = sh_rotate_y(coeffs, rotation)
    t = bundle.transfer.reshape(-1, bundle.transfer.shape[-1]).astype(np.float64)
    rgb = ((albedo / np.pi) * (t @ rotated)).reshape(bundle.transfer.shape[:2] + (3,))
    rgb = rgb.astype(np.float32)
    if not lights:
        return rgb
    return rgb + lights_radiance(bundle, lights, rotation, albedo, rays, seed, threads)


def lights_radiance(bundle: Bundle, lights: list[Light], rotation: float = 0.0,
                    albedo: float = DEFAULT_ALBEDO, rays: int = DEFAULT_LIGHT_RAYS, seed: int = 0,
                    threads: int | None = None) -> np.ndarray:
    """(ρ/π) Σ_l P_l · max(0, N · l_α) · vis_l per texel (R, R, 3) float32, gutters filled:
    the lights' term of vm-lights and vm-transfer, their soft shadows ray-traced."""
    surface = surface_texels(bundle)
    mesh = bundle_mesh(bundle)
    occluder = bundle_occluder(bundle, threads)
    direct = np.zeros((len(surface.index), 3))
    starts = None                        # the shadow rays' starts: per texel, whatever the light
    for k, light in enumerate(lights):
        l_world = light.world_direction(rotation)
        facing = np.maximum(surface.normal @ l_world, 0.0)
        vis = np.zeros(len(surface.index))
        lit = np.flatnonzero(facing > 0.0)
        for s in range(0, len(lit), _LIGHT_BLOCK_TEXELS):
            block = lit[s:s + _LIGHT_BLOCK_TEXELS]
            if starts is None:
                starts = _all_shadow_ray_starts(surface, mesh)
            origin, horizon = starts[0][block], starts[1][block]
            vis[block] = light_visibility(occluder, origin, surface.geometric_normal[block], l_world,
                                          light.angular_radius, rays, seed=(int(seed), k, s),
                                          horizon=horizon)
        direct += (facing * vis)[:, None] * np.asarray(light.power)[None, :]
    return surface.to_map((albedo / np.pi) * direct)


def _all_shadow_ray_starts(surface, mesh) -> tuple[np.ndarray, np.ndarray]:
    """`shadow_ray_starts` of every texel of `surface`, (k, 3) each, a block at a time (the
    terminator's temporaries stay a block's): the same for every light."""
    k = len(surface.index)
    origin, horizon = np.empty((k, 3)), np.empty((k, 3))
    for s in range(0, k, _LIGHT_BLOCK_TEXELS):
        block = np.arange(s, min(s + _LIGHT_BLOCK_TEXELS, k))
        origin[block], horizon[block] = shadow_ray_starts(surface, mesh, block)
    return origin, horizon


def shadow_ray_starts(surface, mesh, block: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(origins, horizon normals) (n, 3) of the lights' shadow rays from the texels `block` of
    `surface` (baker.shading.surface.SurfaceTexels) on `mesh`: the shadow terminator's start
    points (baker.rays.light_visibility.terminator_origins) and, where they moved, the shading
    normal's plane as the horizon; elsewhere the texel's point and geometric normal, bit for bit."""
    corners = np.asarray(mesh.faces)[surface.face[block]]
    origin, moved = terminator_origins(surface.position[block], surface.barycentric[block],
                                       mesh.vertices[corners], mesh.normals[corners])
    horizon = np.where(moved[:, None], surface.normal[block], surface.geometric_normal[block])
    return origin, horizon


def write_shaded_outputs(path, rgb: np.ndarray, info: dict, mask: np.ndarray | None = None) -> tuple[Path, Path]:
    """Write OUT.exr (linear radiance, info in the header) and OUT.png (tone-mapped) atomically."""
    path = Path(path)
    write_exr(path, rgb, ("R", "G", "B"), {"vismap:kind": "shaded",
                                           "vismap:entry": json.dumps(info, sort_keys=True)})
    png = path.with_suffix(".png")
    write_png(png, srgb_preview(rgb, mask))
    return path, png
