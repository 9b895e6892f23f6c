"""`vismap demo`: bake the face mask once (cached) and show it under the default environment.

With a display it opens the live window; headless it writes screenshots of a few modes, a
linear EXR and a turntable GIF.  The bundle cache is scenes.library's.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from baker.common.errors import UserError
from scenes.library import DEFAULT_ENVIRONMENT, ENVIRONMENT_NAMES

from . import DefaultsHelp
from .bake import DEFAULT_WEIGHTING
from .view import (DEFAULT_FOV, DEFAULT_FPS, DEFAULT_FRAMES, DEFAULT_MSAA, ViewRequest, camera_for,
                   parse_size)

DEMO_MODES = ("vm", "vm-lights", "ao", "no-occlusion", "visibility", "bent")
DEMO_RESOLUTION, DEMO_RAYS = 400, 100


def register(subparsers) -> None:
    d = subparsers.add_parser(
        "demo", help="bake the face mask (cached) and show it under the default environment",
        description="Bake the default face-mask scene under the default environment (cached after "
                    "the first run); open the live viewer when a display is available, else write "
                    "screenshots of a few modes and a turntable GIF.",
        formatter_class=DefaultsHelp)
    d.add_argument("-o", "--output", default="demo-out", help="folder for the headless results")
    d.add_argument("--headless", action="store_true", help="write files even when a display exists")
    d.add_argument("--size", default="640x480", help="frame size WxH of the headless results")
    d.add_argument("--frames", type=int, default=DEFAULT_FRAMES, help="turntable frames (1 to 3600)")
    d.add_argument("--environment", default=None,
                   help=f"named environment ({', '.join(ENVIRONMENT_NAMES)}); default: {DEFAULT_ENVIRONMENT}")
    d.add_argument("--quiet", action="store_true", help="no progress")
    d.set_defaults(func=run_demo)


def demo_bundle(quiet: bool = False) -> Path:
    """The face mask's bundle, baked once (resolution 400, 100 rays, the default weighting) into
    the bundle cache."""
    from baker.pipeline.bake import bake_file
    from baker.bundle.read import read_bundle
    from scenes import library

    mesh = library.scene_path(library.DEFAULT_MESH)
    out = library.bundle_cache_path(library.DEFAULT_MESH, DEMO_RESOLUTION, DEMO_RAYS, DEFAULT_WEIGHTING)
    if out.is_dir():
        try:
            read_bundle(out)
            return out
        except UserError:
            pass  # stale or broken: bake again
    if not quiet:
        print(f"baking {mesh.name} ({DEMO_RESOLUTION}² texels, {DEMO_RAYS} rays each, "
              f"{DEFAULT_WEIGHTING}) into {out} (once; cached)", file=sys.stderr)
    return bake_file(mesh, out, resolution=DEMO_RESOLUTION, rays=DEMO_RAYS, weighting=DEFAULT_WEIGHTING,
                     force=True, quiet=quiet)


def run_demo(args) -> int:
    from scenes import library

    from .. import capture, headless
    from .. import context as glcontext
    from ..view_data import ViewSettings
    from ..scene import load_scene, shown_settings

    size = parse_size(args.size)
    capture.check_frames(args.frames)
    env_name = args.environment or library.DEFAULT_ENVIRONMENT
    if env_name not in library.ENVIRONMENT_NAMES:
        raise UserError(f"unknown environment {env_name!r} (choose {', '.join(library.ENVIRONMENT_NAMES)})")
    bundle = demo_bundle(quiet=args.quiet)
    env = library.scene_path(env_name)
    scene = load_scene(bundle, env)
    base = dict(bundle=str(bundle), env=str(env), irradiance=None, mapping="equirect",
                settings=ViewSettings(albedo=None), size=size, eye=None, target=None, up=None,
                fov=DEFAULT_FOV, msaa=DEFAULT_MSAA, screenshot=None, turntable=None,
                frames=args.frames, fps=DEFAULT_FPS, headless=True, auto_rotate=True,
                auto_exposure=True)
    if not args.headless and glcontext.display_available():
        from .. import app

        return app.run_window(scene, ViewRequest(**dict(base, size=(1280, 720), headless=False)))
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    request = ViewRequest(**base)
    viewer = headless.HeadlessViewer(scene.data, size=size, samples=request.msaa)
    try:
        camera = camera_for(request, scene.data.vertices)
        request = replace(request, settings=request.settings.but(
            exposure=headless.auto_exposure(viewer, camera, request.settings)))
        written = []
        for mode in DEMO_MODES:
            # ao is ρ·V under a white environment: its own look, the map on a white surface shown
            # linearly (V = 1 white, as the seed's Figure 6), whatever the exposure picked above
            settings = shown_settings(request.settings.but(mode=mode), exposure_base=request.settings.exposure)
            written.append(capture.write_screenshot(viewer, out / f"{mode}.png", camera, settings))
        written.append(capture.write_screenshot(viewer, out / "vm.exr", camera, request.settings))
        written.append(capture.write_turntable(viewer, out / "turntable.gif", camera,
                                                request.settings, frames=args.frames))
    finally:
        viewer.release()
    for path in written:
        print(f"wrote {path}")
    return 0
