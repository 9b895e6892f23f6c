"""`vismap export-web BUNDLE --env ENV -o SITE/`: the bundle lit by an environment as a static web
site (viewer.web.export; docs/web.md), and `serve_site`, which `vismap view --web` uses."""

from __future__ import annotations

import math
import sys

from baker.common.errors import UserError
from baker.common.names import TONEMAPS
from baker.environments.defaults import MAPPINGS
from ..modes import WEB_MODES

from . import DefaultsHelp, Terminated



def register(subparsers) -> None:
    p = subparsers.add_parser(
        "export-web", help="write a static web page showing a bundle lit by an environment (WebGL2)",
        description="Write a self-contained static folder (index.html, its script, the maps and the "
                    "environment's irradiance and lights) that shows the bundle in any WebGL2 browser, "
                    "offline, from any static web server (docs/web.md).",
        formatter_class=DefaultsHelp)
    p.add_argument("bundle", help="bake bundle folder (from `vismap bake`)")
    p.add_argument("--env", help="HDR environment (.hdr/.exr); omitted: a white environment, L = 1")
    p.add_argument("--mapping", default="equirect", help=f"environment mapping: {' or '.join(MAPPINGS)}")
    p.add_argument("-o", "--output", required=True, help="the site folder to write (replaced whole)")
    p.add_argument("--mode", default="vm", help=f"the page's first mode: {', '.join(WEB_MODES)}")
    p.add_argument("--exposure", default="auto", help="the page's first exposure: EV, or 'auto' (the "
                                                      "window's rule: the mesh's median radiance to 0.3)")
    p.add_argument("--tonemap", default="aces", help=f"the page's first tone map: {', '.join(TONEMAPS)}")
    p.add_argument("--env-rotation", type=float, default=0.0, help="the page's first environment rotation, degrees")
    p.add_argument("--albedo", type=float, default=None,
                   help="start with a uniform grey albedo (0 to 1) instead of the asset's base colour")
    p.set_defaults(func=run)


def page_settings(args) -> dict:
    """The page's starting settings from the flags; UserError for a bad one."""
    from baker.common import shading_models
    from baker.common.checks import EXPOSURE_LIMIT, check_rotation

    if args.mode not in WEB_MODES:
        raise UserError(f"unknown mode {args.mode!r} for the web page (choose {', '.join(WEB_MODES)})")
    if args.tonemap not in TONEMAPS:
        raise UserError(f"unknown tone map {args.tonemap!r} (choose {', '.join(TONEMAPS)})")
    exposure = "auto"
    if str(args.exposure).strip().lower() != "auto":
        try:
            exposure = float(args.exposure)
        except ValueError:
            exposure = math.nan
        if not (math.isfinite(exposure) and abs(exposure) <= EXPOSURE_LIMIT):
            raise UserError(f"--exposure {args.exposure!r}: must be a number of EV between {-EXPOSURE_LIMIT:g} "
                            f"and {EXPOSURE_LIMIT:g}, or 'auto'")
    check_rotation(args.env_rotation, "--env-rotation")
    if args.albedo is not None:
        try:
            shading_models.check_albedo(args.albedo)
        except UserError:
            raise UserError(f"--albedo {args.albedo}: must be a number between 0 and 1") from None
    return {"mode": args.mode, "exposure": exposure, "tonemap": args.tonemap,
            "rotation": args.env_rotation, "albedo": args.albedo}


def export(bundle, env, output, mapping: str = "equirect", settings: dict | None = None):
    """Load the scene and write its site; the folder."""
    from ..scene import load_scene
    from ..web.export import export_site

    scene = load_scene(bundle, env, mapping=mapping)   # export_site splits the lights
    return export_site(scene, output, settings)


def run(args) -> int:
    from ..web.export import folder_bytes

    settings = page_settings(args)
    out = export(args.bundle, args.env, args.output, args.mapping, settings)
    print(f"wrote {out} ({folder_bytes(out) / 1e6:.1f} MB); open it from a web server, "
          f"e.g. `python -m http.server -d {out}`")
    return 0


def serve_site(request) -> int:
    """`vismap view --web`: export to a temporary folder, serve it on 127.0.0.1 until Ctrl-C."""
    import tempfile
    import threading

    from ..web.serve import SiteServer

    settings = {"mode": request.settings.mode if request.settings.mode in WEB_MODES else "vm",
                "exposure": "auto" if request.auto_exposure else request.settings.exposure,
                "tonemap": request.settings.tonemap,
                "rotation": request.settings.env_rotation, "albedo": request.settings.albedo}
    with tempfile.TemporaryDirectory(prefix="vismap-web-") as tmp:
        site = export(request.bundle, request.env, f"{tmp}/site", request.mapping, settings)
        with SiteServer(site) as server:
            print(f"serving {request.bundle} at {server.url}  (Ctrl-C stops)", flush=True)
            try:
                threading.Event().wait()
            except Terminated:
                raise               # SIGTERM: the CLI's exit 143, after the clean-up
            except KeyboardInterrupt:
                print("stopped", file=sys.stderr)
    return 0
