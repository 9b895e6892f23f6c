"""`vismap view BUNDLE` (live window or headless frames): a thin CLI layer.

The parser builds a `ViewRequest` (camera pieces, ViewSettings, outputs); `run` validates it,
loads the scene (viewer.scene), then hands it to viewer.headless and viewer.capture
(screenshots, turntables) or viewer.app (the glfw window); `--web` hands it to viewer.cli.export_web.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace
from pathlib import Path

from typing import TYPE_CHECKING

# numpy and the viewer are imported by the verb, not by the parser (a fast `vismap --help`,
# tests/system/test_startup.py): the names its help lists come from modules without numpy, and the
# flags' defaults are checked equal to their homes' there
from baker.common import shading_models
from baker.common.errors import UserError
from baker.common.names import TONEMAPS
from baker.environments.defaults import MAPPINGS

from ..modes import MODES
from . import DefaultsHelp, parse_wxh

# the baker models whose stored map the shaded mode can show (viewer.scene.SHADED_MODE_MODELS,
# derived here too, from the same home, without numpy for the parser)
SHADED_MODE_MODELS = tuple(m for m in shading_models.MODELS if m != "reference")

if TYPE_CHECKING:
    from ..view_data import ViewSettings

# the camera and frames of a view, `vismap demo`'s too
DEFAULT_FOV = 35.0             # degrees
DEFAULT_MSAA = 4
DEFAULT_FRAMES = 36            # a turntable's
DEFAULT_FPS = 15.0

FOV_RANGE = (1.0, 179.0)       # degrees
SIZE_LIMIT = 8192              # pixels per side of a frame
PIXELS_LIMIT = 8192 * 4096     # pixels per frame (float32 frame buffers, multisampled)
MSAA_LIMIT = 64
FPS_LIMIT = 1000.0


def register(subparsers) -> None:
    fmt = DefaultsHelp
    p = subparsers.add_parser(
        "view", help="show a bundle lit by an environment (window, or headless frames)",
        description="Shade a baked mesh with its visibility map under a rotating environment "
                    "(seed: (rho/pi) V E(B)). Without --headless a glfw window opens; press H there.",
        formatter_class=fmt)
    p.add_argument("bundle", help="bake bundle folder (from `vismap bake`)")
    add_view_arguments(p)
    p.add_argument("--web", action="store_true", help="serve the page of `vismap export-web` on "
                                                     "127.0.0.1 (a free port) and print its URL")
    p.set_defaults(func=run)


def add_view_arguments(p) -> None:
    p.add_argument("--env", help="HDR environment (.hdr/.exr); omitted: a white environment, L = 1")
    p.add_argument("--irradiance", help="precomputed irradiance EXR (from `vismap filter-env`) "
                                        "instead of filtering --env on load")
    p.add_argument("--mapping", default="equirect", help=f"environment mapping: {' or '.join(MAPPINGS)}")
    p.add_argument("--headless", action="store_true", help="no window: render through EGL")
    p.add_argument("--screenshot", metavar="OUT.png|OUT.exr",
                   help="write one frame: PNG tone-mapped sRGB, EXR linear radiance with alpha")
    p.add_argument("--turntable", metavar="OUT.gif|OUT.mp4",
                   help="write the environment turning a full circle")
    p.add_argument("--frames", type=int, default=DEFAULT_FRAMES, help="turntable frames (1 to 3600)")
    p.add_argument("--fps", type=float, default=DEFAULT_FPS, help="turntable frame rate")
    p.add_argument("--mode", default="vm", help=f"shading: {', '.join(MODES)} (reference and shaded show "
                                                 "maps stored by `vismap shade`: ray traced, and its vm model)")
    p.add_argument("--size", default="960x720", metavar="WxH",
                   help=f"frame (or window) size, at most {SIZE_LIMIT} per side")
    p.add_argument("--eye", metavar="X,Y,Z", help="camera position; omitted: framing the mesh")
    p.add_argument("--target", metavar="X,Y,Z", help="point looked at; omitted: the mesh's centre")
    p.add_argument("--up", metavar="X,Y,Z", help="camera up; omitted: +Y")
    p.add_argument("--fov", type=float, default=DEFAULT_FOV, help="vertical field of view, degrees (1 to 179)")
    p.add_argument("--env-rotation", type=float, default=0.0, help="environment rotation about +Y, degrees")
    p.add_argument("--albedo", type=float, default=None,
                   help="show a uniform grey diffuse albedo rho (0 to 1) instead of the asset's base "
                        "colour (its materials' factors, textures and vertex colours, in linear); "
                        f"omitted: the asset's colours, grey {shading_models.DEFAULT_ALBEDO:g} "
                        "for a mesh without materials")
    p.add_argument("--exposure", default=None, help="exposure in EV (radiance x 2^EV, -32 to 32), or 'auto' "
                                                    "(the mesh's median radiance to 0.3); omitted: 0, "
                                                    "and 'auto' in the window")
    p.add_argument("--tonemap", default="aces", action=StoreGiven, help=f"tone map: {', '.join(TONEMAPS)}")
    p.add_argument("--no-mipmaps", action="store_true", help="sample the VM without mipmaps")
    p.add_argument("--anisotropy", type=float, default=16.0,
                   help="anisotropic filtering of the VM with mipmaps (1: off; clamped to the GL's maximum)")
    p.add_argument("--no-background", action="store_true", help="black background instead of the environment")
    p.add_argument("--msaa", type=int, default=DEFAULT_MSAA, help="multisample count (0: off)")
    p.add_argument("--auto-rotate", action="store_true", help="window: start with the environment turning")
    p.add_argument("--shaded-model", default="vm", metavar="MODEL",
                   help=f"the stored map that mode shaded shows: {', '.join(SHADED_MODE_MODELS)} (each "
                        "stored by `vismap shade --model MODEL`; reference has a mode of its own)")


class StoreGiven(argparse.Action):
    """Store the value, and `<dest>_given` = True: whether the user chose it (the ao mode has a
    look of its own for what the user left alone: viewer.scene.shown_settings)."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        setattr(namespace, f"{self.dest}_given", True)


@dataclass(frozen=True)
class ViewRequest:
    bundle: str
    env: str | None
    irradiance: str | None
    mapping: str
    settings: ViewSettings
    size: tuple
    eye: tuple | None
    target: tuple | None
    up: tuple | None
    fov: float
    msaa: int
    screenshot: str | None
    turntable: str | None
    frames: int
    fps: float
    headless: bool
    auto_rotate: bool
    auto_exposure: bool = False
    shaded_model: str = "vm"        # the baker model whose stored map mode "shaded" shows
    exposure_given: bool = False    # --exposure given (a number or 'auto'): the ao mode keeps it
    tonemap_given: bool = False     # --tonemap given: the ao mode keeps it


def parse_vec3(text: str | None, flag: str):
    from baker.common.checks import MAX_COORDINATE

    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise UserError(f"{flag} {text!r}: expected three numbers X,Y,Z")
    if max(abs(v) for v in values) > MAX_COORDINATE:
        raise UserError(f"{flag} {text!r}: coordinates must be within ±{MAX_COORDINATE:g} "
                        "(float32 geometry)")
    return values


def check_albedo(albedo: float) -> None:
    """UserError unless ρ is finite and 0 ≤ ρ ≤ 1: baker.shading.shade's rule, worded for the flag."""
    try:
        shading_models.check_albedo(albedo)
    except UserError:
        raise UserError(f"--albedo {albedo}: must be a number between 0 and 1") from None


def request_from_args(args) -> ViewRequest:
    from baker.common.checks import check_number, check_rotation, EXPOSURE_LIMIT

    from ..view_data import ViewSettings

    if args.mode not in MODES:
        raise UserError(f"unknown mode {args.mode!r} (choose {', '.join(MODES)})")
    if args.tonemap not in TONEMAPS:
        raise UserError(f"unknown tone map {args.tonemap!r} (choose {', '.join(TONEMAPS)})")
    check_number(args.fov, "--fov", *FOV_RANGE)
    check_number(args.anisotropy, "--anisotropy", 1, 1024)
    check_number(args.msaa, "--msaa", 0, MSAA_LIMIT)
    check_rotation(args.env_rotation, "--env-rotation")
    if args.albedo is not None:
        check_albedo(args.albedo)
    shaded_model = getattr(args, "shaded_model", "vm")
    if shaded_model not in SHADED_MODE_MODELS:
        hint = " (the ray-traced map has a mode of its own: --mode reference)" if shaded_model == "reference" else ""
        raise UserError(f"--shaded-model {shaded_model!r}: choose {', '.join(SHADED_MODE_MODELS)}{hint}")
    if args.irradiance is not None and args.env is None:
        raise UserError("--irradiance needs --env (the environment it was filtered from)")
    window = not (args.headless or args.screenshot or args.turntable)
    auto = str(args.exposure).strip().lower() == "auto" or (args.exposure is None and window)
    try:
        exposure = 0.0 if auto or args.exposure is None else float(args.exposure)
    except ValueError:
        raise UserError(f"--exposure {args.exposure!r}: expected a number of EV or 'auto'") from None
    if not (math.isfinite(exposure) and abs(exposure) <= EXPOSURE_LIMIT):
        raise UserError(f"--exposure {args.exposure!r}: must be a number of EV between "
                        f"{-EXPOSURE_LIMIT:g} and {EXPOSURE_LIMIT:g}, or 'auto'")
    settings = ViewSettings(mode=args.mode, env_rotation=args.env_rotation, albedo=args.albedo,
                            exposure=exposure, tonemap=args.tonemap,
                            mipmaps=not args.no_mipmaps, background=not args.no_background,
                            anisotropy=args.anisotropy)
    return ViewRequest(bundle=args.bundle, env=args.env, irradiance=args.irradiance, mapping=args.mapping,
                       settings=settings, size=parse_size(args.size),
                       eye=parse_vec3(args.eye, "--eye"), target=parse_vec3(args.target, "--target"),
                       up=parse_vec3(args.up, "--up"), fov=args.fov, msaa=args.msaa,
                       screenshot=args.screenshot, turntable=args.turntable, frames=args.frames,
                       fps=args.fps, headless=args.headless, auto_rotate=args.auto_rotate,
                       auto_exposure=auto, shaded_model=shaded_model,
                       exposure_given=args.exposure is not None,
                       tonemap_given=bool(getattr(args, "tonemap_given", False)))


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = parse_wxh(text)
    except ValueError:
        raise UserError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 1280x720") from None
    if w <= 0 or h <= 0:
        raise UserError(f"--size {text!r}: width and height must be positive")
    if max(w, h) > SIZE_LIMIT or w * h > PIXELS_LIMIT:
        raise UserError(f"--size {text!r}: beyond the limit of {SIZE_LIMIT} pixels per side "
                        f"and {PIXELS_LIMIT} pixels in all")
    return w, h


def camera_for(request: ViewRequest, vertices):
    """The framing camera of the request's mesh, with the eye/target/up/fov the user gave."""
    from ..camera import framing_camera

    return framing_camera(vertices, request.fov, request.eye, request.target, request.up)


def check_outputs(request: ViewRequest) -> None:
    from baker.common.checks import check_number

    from ..capture import SCREENSHOT_FORMATS, check_frames, check_turntable_path

    if request.screenshot and Path(request.screenshot).suffix.lower() not in SCREENSHOT_FORMATS:
        raise UserError(f"{request.screenshot}: unknown screenshot format "
                        f"(use {' or '.join(SCREENSHOT_FORMATS)})")
    if request.turntable:
        check_turntable_path(request.turntable)
        check_frames(request.frames)
        check_number(request.fps, "--fps", 0, FPS_LIMIT, lo_open=True)
    if request.headless and not (request.screenshot or request.turntable):
        raise UserError("--headless needs --screenshot OUT.png|OUT.exr or --turntable OUT.gif|OUT.mp4")
    from baker.common.safe_files import check_outputs   # not over an input, nor in a bundle
    check_outputs([o for o in (request.screenshot, request.turntable) if o],
                  [request.bundle, request.env, request.irradiance])


def run(args) -> int:
    request = request_from_args(args)
    if getattr(args, "web", False):
        from .export_web import serve_site

        return serve_site(request)
    check_outputs(request)
    from .. import scene as scenes

    scene = scenes.load_scene(request.bundle, request.env, request.irradiance, request.mapping)
    mode = request.settings.mode
    if mode in scenes.SHADED_MODELS:
        scene.data.shaded[mode] = scenes.shaded_map(scene, mode, request.settings.env_rotation,
                                                       request.settings.albedo, request.shaded_model)
        if request.turntable:
            raise UserError(f"--turntable turns the environment; mode {mode!r} shows a map "
                            "stored for one rotation")
    if request.screenshot or request.turntable or request.headless:
        return render_files(request, scene)
    from .. import app

    return app.run_window(scene, request)


def render_files(request: ViewRequest, scene) -> int:
    from .. import capture, headless
    from ..scene import shown_settings

    viewer = headless.HeadlessViewer(scene.data, size=request.size, samples=request.msaa)
    try:
        camera = camera_for(request, scene.data.vertices)
        # ao: a white surface shown linearly unless --albedo, --tonemap say otherwise (headless,
        # the exposure is the one given, or 0)
        settings = shown_settings(request.settings, tonemap_chosen=request.tonemap_given)
        if request.auto_exposure:
            settings = settings.but(exposure=headless.auto_exposure(viewer, camera, settings))
            print(f"exposure {settings.exposure:+.2f} EV (auto)")
        request = replace(request, settings=settings)
        if request.screenshot:
            path = capture.write_screenshot(viewer, request.screenshot, camera, request.settings)
            print(f"wrote {path}")
        if request.turntable:
            path = capture.write_turntable(viewer, request.turntable, camera, request.settings,
                                            frames=request.frames, fps=request.fps)
            print(f"wrote {path} ({request.frames} frames)")
    finally:
        viewer.release()
    return 0
