"""Scenes for the viewer: a bundle and an environment (file or white) loaded into a SceneData.

`load_scene` reads the files and checks that they belong together (an irradiance map filtered
from this environment, at rotation 0), and the asset's base colours (`Bundle.look`,
baker.gltf.look) and normal maps (baker.gltf.materials.read_normal_look) for the renderer to
show; `shaded_map` finds a texture-space map that `vismap shade` stored in the bundle for the
modes that show one; `add_lights` splits the environment into its compact lights and a residual
(baker.environments.lights) for the vm-lights mode: load_scene does it when asked for that
mode, and otherwise leaves the SceneData a `split` to run when that mode is first drawn (the
window's keys).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from baker.common.errors import UserError
from baker.common.shading_models import MODELS

from .numpy_shading import LIGHT_MODES, MAX_SHADOWED_LIGHTS
from .view_data import SceneData, check_look, map_albedo

WHITE_HEIGHT = 16


@dataclass
class LoadedScene:
    """A SceneData plus what the CLI needs to report and key shaded maps."""

    data: SceneData
    bundle_path: Path
    env_sha256: str | None      # None: the white environment (L = 1)
    env_label: str
    cone: bool = False          # vm-lights reads the residual through the bent cone (cosine VM)


def white_environment() -> tuple[np.ndarray, np.ndarray]:
    """L = 1 everywhere and its exact irradiance E = π (docs/conventions.md, "Irradiance": a constant L = 1 gives π)."""
    env = np.ones((WHITE_HEIGHT, 2 * WHITE_HEIGHT, 3), np.float32)
    return env, np.full_like(env, np.pi)


def mesh_arrays(mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, normals, uv, faces) of a trimesh mesh with UVs, as the renderer wants them."""
    uv = getattr(mesh.visual, "uv", None)
    if uv is None or len(uv) != len(mesh.vertices):
        raise UserError("the bundle's mesh has no per-vertex UVs (bake it again)")
    return (np.asarray(mesh.vertices, np.float32), np.asarray(mesh.vertex_normals, np.float32),
            np.asarray(uv, np.float32), np.asarray(mesh.faces, np.uint32))


def vertex_tangents(vertices, normals, faces, uv) -> np.ndarray:
    """(n, 4) float32 MikkTSpace tangents per vertex (baker.meshes.tangents) on the normal map's
    UVs, for a bundle whose mesh.glb has no TANGENT: each vertex takes its first corner's."""
    from baker.meshes.tangents import corner_tangents

    faces = np.asarray(faces, np.int64)
    corners = corner_tangents(np.asarray(vertices, np.float64), np.asarray(normals, np.float64),
                              faces, np.asarray(uv, np.float64)[faces])
    tangent = np.zeros((len(vertices), 4))
    tangent[faces[::-1].ravel()] = corners[::-1].reshape(-1, 4)     # the first corner written last
    return tangent.astype(np.float32)


def load_scene(bundle_path, env_path=None, irradiance_path=None, mapping: str = "equirect",
               mode: str | None = None, look=None) -> LoadedScene:
    """Read a bundle and an environment (None: white) into a LoadedScene; UserError on bad input.
    mode: the view mode, so that what it needs beyond the rest is prepared (vm-lights: the
    split, `add_lights`); other modes cost nothing more.  look: the base colours to show
    (baker.gltf.look.Look for the bundle mesh's vertices and faces); None: the bundle's own."""
    from baker.bundle.read import read_bundle

    bundle = read_bundle(bundle_path)
    vertices, normals, uv, faces = mesh_arrays(bundle.mesh())  # UserError for a corrupt mesh.glb
    look = bundle.look() if look is None else look
    check_look(look, len(vertices), len(faces))
    if look.normal is None:            # the asset's normal maps, applied to the shading normal
        from baker.gltf.materials import read_normal_look

        look.normal = read_normal_look(bundle.path / "mesh.glb", look)
        if look.normal is not None and look.normal.tangent is None:
            look.normal.tangent = vertex_tangents(vertices, normals, faces, look.normal.uv)
    vm = np.dstack([bundle.visibility, bundle.bent]).astype(np.float32)
    if env_path is None:
        if irradiance_path is not None:
            raise UserError("--irradiance needs --env (the environment it was filtered from: "
                            "the background and the shaded-map keys come from it)")
        environment, irradiance = white_environment()
        sha, label = None, "white (L = 1)"
    else:
        from baker.environments.envmap import load_environment
        from baker.environments.irradiance import irradiance_map, read_irradiance

        env = load_environment(env_path, mapping=mapping)
        environment, sha, label = env.radiance, env.sha256, Path(env_path).name
        if irradiance_path is not None:
            check_irradiance_matches(irradiance_path, env_path, env.sha256)
            irradiance, _ = read_irradiance(irradiance_path)
        else:
            irradiance = irradiance_map(environment)
    data = SceneData(vertices=vertices, normals=normals, uv=uv, faces=faces, vm=vm,
                     environment=environment, irradiance=irradiance, look=look)
    scene = LoadedScene(data=data, bundle_path=Path(bundle_path), env_sha256=sha, env_label=label)
    from baker.shading.shade import uses_cone

    white = sha is None
    cone = uses_cone(bundle)
    scene.cone = cone
    data.split = lambda: split_lights(environment, white, cone)   # made when a light mode is first drawn
    if mode in LIGHT_MODES:
        add_lights(scene)
    return scene


def split_lights(environment: np.ndarray, white: bool = False, cone: bool = False):
    """(lights, residual irradiance, residual cone stack or None) of an environment for
    vm-lights: baker.shading.shade.residual_lighting with at most MAX_SHADOWED_LIGHTS lights, as
    `vismap shade --model vm-lights` computes it; `cone` for a cosine-weighted VM
    (baker.shading.shade.uses_cone).  white: the L = 1 environment, no lights and E_res = π exactly
    (every cone layer too)."""
    if white:
        from baker.environments.cone_irradiance import cone_stack

        env, E = white_environment()
        return [], E, (cone_stack(env) if cone else None)
    from baker.shading.shade import residual_lighting

    return residual_lighting(environment, MAX_SHADOWED_LIGHTS, cone)


def add_lights(scene: LoadedScene) -> LoadedScene:
    """Fill scene.data.lights and residual_irradiance now (once; see `split_lights`)."""
    data = scene.data
    if data.split is not None or data.residual_irradiance is None:
        data.lights, data.residual_irradiance, data.residual_cone = split_lights(
            data.environment, scene.env_sha256 is None, scene.cone)
        data.split = None
    return scene


def check_irradiance_matches(irradiance_path, env_path, env_sha256: str) -> None:
    """UserError unless the irradiance EXR can be used with this environment as the viewer
    uses it: its header (from `vismap filter-env`), when present, must name the same
    environment and no rotation (the viewer rotates at lookup; a pre-rotated map would turn
    twice).  A foreign EXR without our header is accepted as it is."""
    from baker.environments.irradiance import irradiance_attributes

    attrs = irradiance_attributes(irradiance_path)  # UserError for a missing or unreadable file
    stored_sha = attrs.get("environment_sha256")
    if stored_sha is not None and str(stored_sha) != env_sha256:
        raise UserError(f"{irradiance_path}: filtered from another environment than {env_path} "
                        f"(sha256 {str(stored_sha)[:12]}… ≠ {env_sha256[:12]}…); "
                        "run `vismap filter-env` on this one or omit --irradiance")
    rotation = attrs.get("rotation_deg")
    if rotation is not None:
        try:
            value = float(rotation)
        except (TypeError, ValueError):
            raise UserError(f"{irradiance_path}: unreadable vismap:rotation_deg {rotation!r}") from None
        if value % 360.0 != 0.0:
            raise UserError(f"{irradiance_path}: filtered with the environment rotated by {value:g}°; "
                            "the viewer rotates at lookup (--env-rotation), so give it a map "
                            "filtered at rotation 0")


# Viewer modes that show a texture-space map stored by `vismap shade`, and the baker model
# whose map each one shows by default: "shaded" (the command line's name) is the baker's `vm`
# model, (ρ/π)·V·E(B) evaluated per texel, which the live `vm` mode evaluates per fragment;
# `vismap view --shaded-model` makes it show another of SHADED_MODE_MODELS instead.
SHADED_MODELS = {"reference": "reference", "shaded": "vm"}
SHADED_MODE_MODELS = tuple(m for m in MODELS if m != "reference")   # it has a mode of its own


def shaded_map(scene: LoadedScene, mode: str, rotation_deg: float, albedo: float | None,
               model: str | None = None) -> np.ndarray:
    """The stored texture-space radiance map of `mode` for this environment, rotation and
    albedo (baker.bundle.shaded rescales the stored map, radiance being linear in ρ), or UserError
    listing what the bundle holds.  albedo None: the map the renderer multiplies by the asset's
    base colour (view_data.map_albedo: albedo 1, or the grey of a look without colours).
    model: the baker model whose map the 'shaded' mode shows (SHADED_MODE_MODELS); None: the
    mode's own (SHADED_MODELS)."""
    from baker.bundle.shaded import describe_shaded, find_shaded

    albedo = map_albedo(scene.data.look, albedo)
    model_name = SHADED_MODELS[mode] if model is None or mode != "shaded" else model
    if model_name not in SHADED_MODE_MODELS + ("reference",):
        raise UserError(f"unknown shaded model {model_name!r} (choose {', '.join(SHADED_MODE_MODELS)})")
    found = None
    if scene.env_sha256 is not None:
        found = find_shaded(scene.bundle_path, scene.env_sha256, rotation_deg, model_name, albedo=albedo)
    if found is None:
        raise UserError(f"{scene.bundle_path}: no {model_name!r} map for environment {scene.env_label} "
                        f"at rotation {rotation_deg:g}° (make one with `vismap shade --model {model_name}`); "
                        f"{describe_shaded(scene.bundle_path)}")
    return np.asarray(found, dtype=np.float32)


# The ao mode's own look (docs/command-line.md, "Modes"; the seed's Figure 6): the map on a white
# surface, ρ·V = V, shown linearly so that V = 1 is white and V = 0.5 is sRGB mid-grey.  What the
# user set (--albedo, --exposure, --tonemap, or the window's keys) wins.
AO_ALBEDO = 1.0
AO_EXPOSURE = 0.0
AO_TONEMAP = "none"


def shown_settings(settings, exposure_base: float | None = None, tonemap_chosen: bool = False):
    """The ViewSettings a frame of `settings` is drawn with: themselves, except in ao mode, where
    albedo None (no --albedo: the asset's colours elsewhere) is AO_ALBEDO, the tone map is
    AO_TONEMAP unless `tonemap_chosen`, and the exposure is AO_EXPOSURE plus what the user added
    to `exposure_base` (the EV the window picked itself for the radiance modes; None: the
    exposure as it is, given by the user or 0 headless)."""
    if settings.mode != "ao":
        return settings
    exposure = settings.exposure if exposure_base is None else AO_EXPOSURE + settings.exposure - exposure_base
    return settings.but(albedo=AO_ALBEDO if settings.albedo is None else settings.albedo,
                        exposure=exposure, tonemap=settings.tonemap if tonemap_chosen else AO_TONEMAP)
