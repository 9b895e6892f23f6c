"""Headless Chromium on an exported page: the frames it drew (the page's test hook, `?test=1`)
and its errors, read from the DOM it dumps (`--dump-dom`), for the tests and `vismap bench`.

WebGL2 headless runs on SwiftShader (`SWIFTSHADER`: ANGLE's CPU renderer, float render targets
included); `--virtual-time-budget` lets the page's fetches and promises finish before the dump.
"""

from __future__ import annotations

import base64
import html
import json
import re
import shutil
import subprocess

import numpy as np

SWIFTSHADER = ("--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
               "--disable-gpu-sandbox", "--no-first-run", "--disable-extensions")
BUDGET_MS = 60000


def chromium() -> str | None:
    """The Chromium executable (Debian's `chromium`, or `chromium-browser`, `google-chrome`), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def dump_dom(url: str, budget_ms: int = BUDGET_MS, timeout_s: float = 300.0, size=(800, 600)) -> str:
    """The DOM of `url` after the page has run (virtual time `budget_ms`)."""
    exe = chromium()
    if exe is None:
        raise RuntimeError("no chromium on this machine")
    args = [exe, *SWIFTSHADER, f"--window-size={size[0]},{size[1]}", f"--virtual-time-budget={budget_ms}",
            "--dump-dom", url]
    done = subprocess.run(args, capture_output=True, text=True, timeout=timeout_s)
    return done.stdout


def field(dom: str, name: str) -> str | None:
    """The text of the page's `<pre id=name>`, unescaped, or None."""
    match = re.search(rf'<pre id="{re.escape(name)}"[^>]*>(.*?)</pre>', dom, re.S)
    return html.unescape(match.group(1)) if match else None


def page_frames(dom: str, size: tuple[int, int]) -> list[dict]:
    """The page's frames: [{mode, rotation, linear (H, W, 4) float32, display (H, W, 3) uint8}],
    rows from the top (the page reads them bottom up); RuntimeError with the page's errors."""
    status, errors = field(dom, "status"), field(dom, "errors")
    if status != "done" or errors:
        raise RuntimeError(f"the page reports {status!r}: {errors or 'no errors given'}")
    w, h = size
    frames = []
    for f in json.loads(field(dom, "frames") or "[]"):
        linear = np.frombuffer(base64.b64decode(f["linear"]), np.float32).reshape(h, w, 4)[::-1]
        shown = np.frombuffer(base64.b64decode(f["display"]), np.uint8).reshape(h, w, 4)[::-1, :, :3]
        frames.append({"mode": f["mode"], "rotation": f["rotation"], "linear": linear.copy(), "display": shown.copy()})
    return frames
