"""Web benchmark: the exported site of the face mask (its size; the goal is under 10 MB) and its
first frame in headless Chromium from a local server (the goal: under 2 s), against a blank page
loaded the same way in the same run.

The clock is the server's (viewer.web.serve.SiteServer keeps each request's arrival): from the
request of index.html to the page's `first-frame-drawn` request, which it sends once the first
frame is finished (gl.finish): the blobs fetched and uploaded, the programs compiled, the
shadow maps rendered, one frame drawn.  The blank page makes a WebGL2 context and sends the same
request at once, so its time is the browser's own (on SwiftShader, starting the GL is most of it).  The face mask is Lee Perry-Smith's head from
../shared/data under its studio (a few small bright lamps: vm-lights' shadow maps), baked here
at 512² with 64 rays; without ../shared, the library's face mask under its default sky.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

GOAL_SECONDS = 2.0
GOAL_MB = 10.0
SIZE = (1280, 720)
SIZE_TEXT = f"{SIZE[0]}x{SIZE[1]}"
MODES = ("vm", "vm-lights")   # the page's first mode, and the costliest (shadow maps rendered first)


def _first_frame_seconds(folder: Path, page: str, repeats: int) -> float:
    from ..web import browser
    from ..web.serve import SiteServer

    best = float("inf")
    with SiteServer(folder) as server:
        for _ in range(repeats):
            server.requests.clear()
            browser.dump_dom(f"{server.url}{page}", budget_ms=20000, size=SIZE)
            times = dict(server.requests)
            start = min((t for p, t in server.requests if p.startswith(f"/{page.split('?')[0]}")), default=None)
            end = times.get("/first-frame-drawn")
            if start is None or end is None:
                raise RuntimeError(f"the page never reported its first frame ({sorted(times)})")
            best = min(best, end - start)
    return best


def _scene(folder: Path):
    """(bundle, environment, label) of the benchmark."""
    from baker.pipeline.bake import bake_file
    from scenes import library

    data = library.shared_data_dir()
    head, studio = data / "leeperrysmith_head.glb", data / "studio_small_03_1k.hdr"
    if head.is_file() and studio.is_file():
        return bake_file(head, folder / "head.vm", resolution=512, rays=64), studio, "Lee Perry-Smith head, 512², studio"
    mesh = library.scene_path(library.DEFAULT_MESH)
    env = library.scene_path(library.DEFAULT_ENVIRONMENT)
    return bake_file(mesh, folder / "mask.vm", resolution=512, rays=64), env, "face mask (library), 512², clear sky"


def run(quick: bool = False) -> list[dict]:
    from ..cli.export_web import export
    from ..web import browser
    from ..web.export import folder_bytes

    if browser.chromium() is None:
        print("web benchmark: no chromium on this machine (skipped)")
        return []
    repeats = 1 if quick else 3
    with tempfile.TemporaryDirectory(prefix="vismap-bench-web-") as tmp:
        tmp = Path(tmp)
        bundle, env, label = _scene(tmp)
        start = time.perf_counter()
        site = export(bundle, env, tmp / "site")
        export_s = time.perf_counter() - start
        (site / "blank.html").write_text('<!DOCTYPE html><canvas id="c"></canvas><script>'
                                         'document.getElementById("c").getContext("webgl2");'
                                         'fetch("first-frame-drawn")</script>')
        rows = []
        for mode in MODES:   # the blank page between, so that load drifts bias neither
            blank = _first_frame_seconds(site, "blank.html", repeats)
            first = _first_frame_seconds(site, f"index.html?beacon=1&mode={mode}&size={SIZE[0]}x{SIZE[1]}", repeats)
            rows.append({"benchmark": "web first frame", "scene": label, "size": f"{SIZE[0]}x{SIZE[1]}",
                         "mode": mode, "site_mb": folder_bytes(site) / 1e6, "export_s": export_s,
                         "first_frame_s": first, "blank_webgl_page_s": blank, "page_own_s": first - blank,
                         "vs_blank": first / max(blank, 1e-9), "browser": "headless Chromium, SwiftShader"})
    for row in rows:
        row["goal_met"] = row["first_frame_s"] <= GOAL_SECONDS and row["site_mb"] <= GOAL_MB
    print(f"web: {label}; site {rows[0]['site_mb']:.1f} MB (goal < {GOAL_MB:g}), exported in {export_s:.1f} s; "
          f"best of {repeats}")
    print(f"{'first frame at ' + SIZE_TEXT:<28}{'seconds':>8}{'blank WebGL2 page':>19}{'page own':>10}  < {GOAL_SECONDS:g} s")
    for row in rows:
        print(f"{row['mode']:<28}{row['first_frame_s']:8.2f}{row['blank_webgl_page_s']:19.2f}{row['page_own_s']:10.2f}  "
              f"{'yes' if row['goal_met'] else 'no'}")
    return rows
