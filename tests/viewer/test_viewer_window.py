"""The glfw window under Xvfb: it opens, draws frames with the overlay, takes a screenshot on a
key press (through the key callback glfw calls), follows a resize and closes cleanly.

The window runs in a subprocess with DISPLAY set to an Xvfb server started here on a free
display number; the test skips when Xvfb is absent (CI installs it: .ci/run).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from frames import sheet_and_sky

pytestmark = pytest.mark.window

SCRIPT = textwrap.dedent("""
    import json, sys
    import glfw, numpy as np
    from viewer import app as appmod
    from viewer import scene as scenes
    from viewer.cli import view as view_cli
    import argparse
    bundle, env, shots = sys.argv[1:4]
    p = argparse.ArgumentParser(); p.add_argument("bundle"); view_cli.add_view_arguments(p)
    request = view_cli.request_from_args(p.parse_args([bundle, "--env", env, "--size", "160x120"]))
    app = appmod.App(scenes.load_scene(bundle, env), request, screenshot_dir=shots)
    report = {"initial_exposure": app.settings.exposure}
    # no --exposure: the window picks it as --exposure auto does; given, or headless, it is kept
    from viewer.headless import auto_exposure
    report["auto_exposure"] = auto_exposure(app, app.camera, app.settings.but(exposure=0.0))
    given = view_cli.request_from_args(p.parse_args([bundle, "--env", env, "--exposure", "0"]))
    shot = view_cli.request_from_args(p.parse_args([bundle, "--env", env, "--screenshot", "x.png"]))
    report["given_auto"] = [request.auto_exposure, given.auto_exposure, shot.auto_exposure]
    app.run(max_frames=5)
    shown = app.frame(capture=True)
    report["shape"] = list(shown.shape)
    report["overlay_bright"] = int((shown[:30, :100] > 240).all(axis=2).sum())   # white text
    report["mesh_std"] = float(shown[40:100, 50:110].std())
    app.on_key(app.window, glfw.KEY_S, glfw.get_key_scancode(glfw.KEY_S), glfw.PRESS, 0)
    app.on_key(app.window, glfw.KEY_8, 0, glfw.PRESS, 0)   # vm-lights: splits the environment
    report["lights_mode"], report["lights_status"] = app.settings.mode, app.status
    app.frame()
    app.on_key(app.window, glfw.KEY_2, 0, glfw.PRESS, 0)
    app.on_key(app.window, glfw.KEY_E, 0, glfw.PRESS, glfw.MOD_SHIFT)
    app.on_key(app.window, glfw.KEY_A, 0, glfw.PRESS, 0)
    report["mode"], report["exposure"] = app.settings.mode, app.settings.exposure
    report["auto_rotate"] = app.auto_rotate
    report["screenshots"] = [str(s) for s in app.screenshots]
    glfw.set_window_size(app.window, 200, 150)
    for _ in range(20):
        app.frame()
        if app.target.size == tuple(glfw.get_framebuffer_size(app.window)):
            break
    report["resized"] = list(app.target.size)
    app.on_key(app.window, glfw.KEY_ESCAPE, 0, glfw.PRESS, 0)
    report["closing"] = app.should_close()
    report["run_rc"] = app.run()
    app.close()
    print("REPORT" + json.dumps(report))
""")


def test_window_opens_renders_screenshots_and_closes(xvfb, tmp_path):
    bundle, env = sheet_and_sky(tmp_path, 16)
    shots = tmp_path / "shots"
    shots.mkdir()
    repo = Path(__file__).resolve().parents[2]
    run_env = dict(os.environ, DISPLAY=xvfb, PYTHONPATH=str(repo))
    run_env.pop("WAYLAND_DISPLAY", None)
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(bundle), str(env), str(shots)],
                          capture_output=True, text=True, timeout=120, env=run_env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("REPORT"))
    report = json.loads(line[len("REPORT"):])
    assert report["shape"] == [120, 160, 3]
    assert report["overlay_bright"] > 20          # the text overlay is drawn
    assert report["mesh_std"] > 1.0               # and the shaded mesh behind it
    assert report["given_auto"] == [True, False, False]
    assert report["initial_exposure"] == report["auto_exposure"] != 0.0
    assert report["lights_mode"] == "vm-lights" and "shadowed light" in report["lights_status"]
    assert report["mode"] == "ao" and report["auto_rotate"] is True
    assert report["exposure"] == report["initial_exposure"] - 0.5
    (shot,) = report["screenshots"]
    from PIL import Image

    with Image.open(shot) as im:
        assert im.size == (160, 120)
    assert report["resized"] == [200, 150]
    assert report["closing"] is True and report["run_rc"] == 0
