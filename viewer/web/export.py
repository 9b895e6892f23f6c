"""`export_site`: a bundle and an environment as a static folder the web page shows (docs/web.md).

What the page uploads is what viewer.renderer uploads, as arrays, so that both draw the same
numbers: the mesh's vertex arrays and its faces in the renderer's draw order (per material),
the VM (V, B) with rows flipped to GL's v-up, the environment's irradiance (vm-lights: the
residual's, and for a cosine-weighted VM its bent-cone stack), the compact lights with the
points their shadow maps are fitted to (viewer.shadows.hull_points) and the terminator's
triangle textures (viewer.shadows.terminator_arrays), and the base-colour textures as the viewer
holds them (viewer.numpy_shading.uploaded_texture), and its normal maps with their TANGENT frames.  Each array is one little-endian blob
(`.bin`) described by `site.json` (format "vismap-web", `MANIFEST_VERSION`); the shader programs
are the ES text of the same shaders/*.glsl (viewer.shaders, target "es"), one per variant, in
`shaders.json`.  The page (index.html, vismap.js: package data of this package) and the bundle's
mesh.glb are copied as they are.  The folder is written whole (baker.common.folders).
"""

from __future__ import annotations

import json
import shutil
from importlib import resources
from pathlib import Path

import numpy as np

from baker.common import folders
from baker.common.display import TONEMAPS
from baker.common.errors import UserError

from .. import numpy_shading, shaders
from ..camera import bounding_sphere, default_camera
from ..modes import WEB_MODES
from ..view_data import check_look, uniform_grey

MANIFEST_VERSION = 1
FORMAT = "vismap-web"
PAGE_FILES = ("index.html", "vismap.js")
#: the modes the page draws (the desktop's others show maps stored per rotation: not exported)
BACKGROUND_WIDTH = 512       # the background environment, area-averaged down to this width (the size budget)
MAX_TEXTURE = 4096           # the page's largest texture side (WebGL2 guarantees 2048; most GPUs 4096+)


def _blob(folder: Path, name: str, array: np.ndarray, dtype: str) -> dict:
    """Write `array` as dtype (little-endian) to folder/name.bin; its manifest entry."""
    data = np.ascontiguousarray(np.asarray(array).astype(np.dtype(dtype).newbyteorder("<")))
    (folder / f"{name}.bin").write_bytes(data.tobytes())
    return {"file": f"{name}.bin", "dtype": np.dtype(dtype).name, "shape": list(data.shape)}


def single_draw(look) -> bool:
    """Whether the renderer draws a look in the seed's one draw: a uniform grey
    (view_data.uniform_grey) without cut-outs (those are drawn per material, CUTOUTS)."""
    return uniform_grey(look) is not None and not (look is not None and look.cutouts)


def draw_order(look, face_count: int):
    """(face order, draws [(material, first face, count)]) as viewer.renderer.Renderer draws a look:
    the seed's single draw for a uniform grey, else the faces sorted by material."""
    if single_draw(look):
        return np.arange(face_count), [(0, 0, face_count)]
    material = np.asarray(look.material)
    order = np.argsort(material, kind="stable")
    counts = np.bincount(material, minlength=len(look.materials))
    firsts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return order, [(k, int(f), int(c)) for k, (f, c) in enumerate(zip(firsts, counts)) if c]


def check_exportable(data) -> None:
    """UserError for a scene the page cannot draw (one line: what and why)."""
    h, w = np.shape(data.vm)[:2]
    if max(h, w) > MAX_TEXTURE:
        raise UserError(f"the bundle's maps are {w}x{h}: beyond the {MAX_TEXTURE} texels per side "
                        "the web page allows (bake at a lower --resolution)")
    env = np.asarray(data.environment)
    if not np.isfinite(env).all():
        raise UserError("the environment has non-finite radiance: the web page cannot show it")
    if np.abs(np.asarray(data.irradiance)).max() > np.finfo(np.float32).max / 4:
        raise UserError("the environment's irradiance does not fit float32")
    if len(data.vertices) >= 2 ** 31 // 3 or len(data.faces) == 0:
        raise UserError("the bundle's mesh has no faces, or too many for the web page")


def program_sources(mode: str, base_colour: bool, light_count: int, cone_layers: int | None,
                    normal_map: bool = False, cutouts: bool = False) -> dict:
    """The ES vertex and fragment text of one mesh-program variant, the defines as
    viewer.renderer.Renderer.mesh_program gives them."""
    defines = {"MODE": numpy_shading.glsl_name("MODE", mode)}
    if mode in numpy_shading.LIGHT_MODES:
        defines["SHADOW_LIGHTS"] = light_count
        if cone_layers:
            defines["CONE_LAYERS"] = cone_layers
    if normal_map:
        defines["NORMAL_MAP"] = None
    if base_colour:
        defines["BASE_COLOUR"] = None
    if cutouts:
        defines["CUTOUTS"] = None
    return _stages("mesh.vert.glsl", "mesh.frag.glsl", defines)


def _stages(vertex: str, fragment: str, defines: dict | None = None) -> dict:
    """A program's ES text and, per stage, where each of its lines came from: "FILE:LINE" or ""
    (Chrome's compile logs count the lines of the text as given, #line aside; the page names
    shaders/FILE:LINE with this)."""
    vs, fs = (shaders.resolve(name, defines, target="es") for name in (vertex, fragment))
    where = lambda src: [f"{o[0]}:{o[1]}" if o else "" for o in src.origins]
    return {"vertex": vs.text, "fragment": fs.text, "vertex_origins": where(vs), "fragment_origins": where(fs)}


def all_programs(base_colour: bool, light_count: int, cone_layers: int | None, normal_map: bool = False,
                 cutouts: bool = False) -> dict:
    """Every program the page may compile: "mesh:MODE:0|1" (1: BASE_COLOUR; every one NORMAL_MAP
    when the look has normal maps, CUTOUTS when it has cut-outs, as the renderer compiles them),
    background, post, shadow, and "shadow:cutouts" for a look with cut-outs."""
    out = {}
    for mode in WEB_MODES:
        for colour in ((False, True) if base_colour else (False,)):
            out[f"mesh:{mode}:{int(colour)}"] = program_sources(mode, colour, light_count, cone_layers,
                                                                normal_map, cutouts)
    for key, (vs, fs) in {"background": ("fullscreen.vert.glsl", "background.frag.glsl"),
                          "post": ("fullscreen.vert.glsl", "post.frag.glsl"),
                          "shadow": ("shadow.vert.glsl", "shadow.frag.glsl")}.items():
        out[key] = _stages(vs, fs)
    if cutouts:   # the cut-out materials' shadow pass (viewer.shadows.ShadowMaps: the opaque ones keep "shadow")
        out["shadow:cutouts"] = _stages("shadow.vert.glsl", "shadow.frag.glsl", {"CUTOUTS": None})
    return out


def write_arrays(folder: Path, data, cone: bool) -> dict:
    """The scene's blobs in `folder`; the manifest's "arrays", "draws", "materials", "lights"."""
    from baker.environments.equirect import area_downsample

    from ..shadows import hull_points, terminator_arrays

    look = data.look
    order, draws = draw_order(look, len(data.faces))
    faces = np.asarray(data.faces, dtype=np.uint32)[order]
    arrays = {"position": _blob(folder, "position", data.vertices, "f4"),
              "normal": _blob(folder, "normal", data.normals, "f4"),
              "uv": _blob(folder, "uv", data.uv, "f4"),
              "faces": _blob(folder, "faces", faces, "u4"),
              "vm": _blob(folder, "vm", np.asarray(data.vm, np.float32)[::-1], "f2"),
              "irradiance": _blob(folder, "irradiance", data.irradiance[..., :3], "f4")}
    env = np.asarray(data.environment, np.float32)[..., :3]
    if env.shape[1] > BACKGROUND_WIDTH:
        env = area_downsample(env, BACKGROUND_WIDTH // 2)
    arrays["environment"] = _blob(folder, "environment", env, "f4")
    grey = uniform_grey(look)
    materials = []
    if not single_draw(look):
        arrays["colour_uv"] = _blob(folder, "colour_uv", look.colour_uv, "f4")
        arrays["vertex_colour"] = _blob(folder, "vertex_colour", look.vertex_colour, "f4")
        for k, mat in enumerate(look.materials):
            entry = {"name": mat.name, "base_colour": [float(x) for x in mat.base_colour],
                     "double_sided": bool(mat.double_sided), "texture": None}
            if mat.alpha_cutoff > 0:   # MASK, BLEND as MASK at 0.5: fragments below are discarded
                entry.update(alpha_mode=mat.alpha_mode, alpha_cutoff=float(mat.alpha_cutoff))
            if mat.texture is not None:
                img = numpy_shading.uploaded_texture(np.asarray(mat.texture)[::-1])
                entry["texture"] = f"base_{k}"
                arrays[f"base_{k}"] = _blob(folder, f"base_{k}", img, "f2")
                if mat.sampler is not None:
                    entry["sampler"] = {"mag_filter": mat.sampler.mag_filter, "wrap_s": mat.sampler.wrap_s,
                                        "wrap_t": mat.sampler.wrap_t}
            materials.append(entry)
    normal = None if look is None else getattr(look, "normal", None)
    normal_maps = None
    if normal is not None:   # renderer._setup_normal_maps: TANGENT and the maps' UVs, each material's map
        tangent = np.zeros((len(data.vertices), 4)) if normal.tangent is None else normal.tangent
        arrays["tangent"] = _blob(folder, "tangent", tangent, "f4")
        arrays["normal_uv"] = _blob(folder, "normal_uv", normal.uv, "f4")
        normal_maps = []
        for k, entry in enumerate(normal.maps):
            if entry is None:
                normal_maps.append(None)
                continue
            rgb, scale, sampler = entry
            rgba = np.concatenate([rgb, np.ones(np.shape(rgb)[:2] + (1,), np.float32)], axis=2)
            arrays[f"normal_{k}"] = _blob(folder, f"normal_{k}",
                                          numpy_shading.uploaded_texture(rgba[::-1]), "f2")
            normal_maps.append({"texture": f"normal_{k}", "scale": float(scale),
                                "sampler": None if sampler is None else {
                                    "mag_filter": sampler.mag_filter, "wrap_s": sampler.wrap_s,
                                    "wrap_t": sampler.wrap_t}})
    lights = [{"direction": [float(v) for v in light.direction], "power": [float(v) for v in light.power],
               "angular_radius": float(light.angular_radius)} for light in data.lights]
    if data.residual_irradiance is not None:
        arrays["residual"] = _blob(folder, "residual", data.residual_irradiance[..., :3], "f4")
    if cone and data.residual_cone is not None:
        arrays["cone"] = _blob(folder, "cone", np.asarray(data.residual_cone)[..., :3], "f4")
    if lights:
        arrays["hull"] = _blob(folder, "hull", hull_points(data.vertices), "f4")
    tri_faces, tri_vertices = terminator_arrays(data.vertices, data.normals, faces)
    arrays["shadow_faces"] = _blob(folder, "shadow_faces", tri_faces, "u4")
    arrays["shadow_vertices"] = _blob(folder, "shadow_vertices", tri_vertices, "u4")
    parts = {"arrays": arrays, "draws": [list(d) for d in draws], "materials": materials,
             "grey": grey, "lights": lights, "normal_maps": normal_maps}
    if look is not None and look.cutouts:
        parts["cutouts"] = True
    return parts


def manifest(data, parts: dict, settings: dict, cone_layers: int | None) -> dict:
    """site.json: the format, the arrays, the camera, the constants the page's uniforms take
    from the desktop's modules (so no number has two homes), and the page's starting settings."""
    import inspect

    from baker.common.checks import EXPOSURE_LIMIT
    from baker.common.display import LUMINANCE_WEIGHTS

    from .. import shadows
    from ..headless import auto_exposure
    from ..app import AUTO_ROTATE_DEG_PER_S, TONEMAP_CYCLE
    from ..modes import MODES
    from ..scene import AO_ALBEDO, AO_EXPOSURE, AO_TONEMAP

    auto = inspect.signature(auto_exposure)    # the window's rule: its angles and key
    cam = default_camera(data.vertices)
    center, radius = bounding_sphere(data.vertices)
    return {"format": FORMAT, "version": MANIFEST_VERSION, **parts,
            "modes": list(WEB_MODES), "mode_numbers": {m: numpy_shading.MODE_INDEX[m] for m in WEB_MODES},
            "colour_modes": list(numpy_shading.COLOUR_MODES), "tonemaps": {t: numpy_shading.TONEMAP_INDEX[t]
                                                                          for t in TONEMAPS},
            "camera": {"eye": list(cam.eye), "target": list(cam.target), "up": list(cam.up),
                       "fov_y": cam.fov_y, "center": [float(c) for c in center], "radius": radius},
            "cone_layers": cone_layers,
            "ao": {"albedo": AO_ALBEDO, "exposure": AO_EXPOSURE, "tonemap": AO_TONEMAP},
            "auto_exposure": {"angles": list(auto.parameters["angles"].default), "key": auto.parameters["key"].default,
                              "limit": EXPOSURE_LIMIT, "luminance": list(LUMINANCE_WEIGHTS)},
            "shadow": {"tile": shadows.DEFAULT_TILE, "max_kernel": shadows.MAX_KERNEL_TEXELS,
                       "min_kernel": shadows.MIN_KERNEL_TEXELS, "slope_bias": shadows.SLOPE_BIAS_TEXELS,
                       "constant_bias": shadows.CONSTANT_BIAS, "normal_offset": shadows.NORMAL_OFFSET_TEXELS,
                       "polygon_offset": list(shadows.POLYGON_OFFSET), "margin": shadows.MARGIN_TEXELS,
                       "max_angular_radius": shadows.MAX_ANGULAR_RADIUS, "data_width": shadows.DATA_WIDTH},
            "ui": {"key_modes": list(MODES), "tonemap_cycle": list(TONEMAP_CYCLE),
                   "auto_rotate_deg_per_s": AUTO_ROTATE_DEG_PER_S},
            "settings": settings}


def export_site(scene, out, settings: dict | None = None) -> Path:
    """Write the site of a viewer.scene.LoadedScene (its lights split) to folder `out`, whole;
    settings: the page's starting values (mode, exposure: EV or "auto", tonemap, albedo, rotation)."""
    from ..scene import add_lights

    data = scene.data
    if data.look is not None:
        check_look(data.look, len(data.vertices), len(data.faces))
    check_exportable(data)
    if scene.env_sha256 is None:   # white, L = 1: no lights, and every cone layer is E = π, the irradiance
        data.lights, data.residual_irradiance, data.residual_cone, data.split = [], data.irradiance, None, None
    add_lights(scene)
    if len(data.lights) > numpy_shading.MAX_SHADOWED_LIGHTS:
        raise UserError(f"{len(data.lights)} lights: the page shadows at most {numpy_shading.MAX_SHADOWED_LIGHTS}")
    cone_layers = len(data.residual_cone) if scene.cone and data.residual_cone is not None else None
    out = Path(out)
    if out.exists() and not (out / "site.json").is_file():
        if not out.is_dir() or any(out.iterdir()):
            raise UserError(f"{out}: exists and is not a site export-web wrote (choose another -o)")
    folders.probe_writable(out)
    folders.remove_stale(out)
    with folders.temp_folder(out) as tmp:
        parts = write_arrays(tmp, data, cone_layers is not None)
        programs = all_programs(data.look is not None and uniform_grey(data.look) is None,
                                len(data.lights), cone_layers, parts["normal_maps"] is not None,
                                bool(parts.get("cutouts")))
        (tmp / "shaders.json").write_text(json.dumps(programs), encoding="utf-8")
        start = {"mode": "vm", "exposure": "auto", "tonemap": "aces", "albedo": None, "rotation": 0.0,
                 **(settings or {})}
        (tmp / "site.json").write_text(json.dumps(manifest(data, parts, start, cone_layers), indent=1),
                                       encoding="utf-8")
        for name in PAGE_FILES:
            (tmp / name).write_bytes(resources.files(__package__).joinpath(name).read_bytes())
        mesh = Path(scene.bundle_path) / "mesh.glb"
        if mesh.is_file():
            shutil.copyfile(mesh, tmp / "mesh.glb")
        folders.swap_in(tmp, out)
    return out


def folder_bytes(folder) -> int:
    """The total size of the files in a site folder (the size budget: docs/web.md)."""
    return sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file())

