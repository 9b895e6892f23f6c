"""The window's ao and shaded modes under Xvfb: ao shows the map on a white surface at its own
exposure (0 relative to the one the window picked for the radiance modes, E and T still work,
--exposure and --tonemap win), and key 5 shows the stored map `--shaded-model` names.

Like tests/viewer/test_viewer_window.py, the window runs in a subprocess on an Xvfb display
started here; the test skips when Xvfb is absent.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from frames import sheet_and_sky

pytestmark = pytest.mark.window

SCRIPT = textwrap.dedent("""
    import argparse, json, sys
    import glfw, numpy as np
    from viewer import app as appmod
    from viewer import scene as scenes
    from viewer.cli import view as view_cli
    bundle, env = sys.argv[1:3]
    p = argparse.ArgumentParser(); p.add_argument("bundle"); view_cli.add_view_arguments(p)
    report = {}

    def window(*flags):
        request = view_cli.request_from_args(p.parse_args([bundle, "--env", env, "--size", "96x72", *flags]))
        return appmod.App(scenes.load_scene(bundle, env), request)

    def key(app, k, mods=0):
        app.on_key(app.window, k, 0, glfw.PRESS, mods)

    def shown(app):
        s = app.shown()
        return [s.mode, s.albedo, round(s.exposure, 6), s.tonemap]

    app = window()
    report["start"] = [app.settings.exposure, shown(app)]
    app.frame()
    key(app, glfw.KEY_2)                                       # ao
    report["ao"] = shown(app)
    np.save("ao-linear.npy", app.linear(app.camera, app.settings))    # before exposure and tone map
    report["ao_shot"] = str(app.screenshot())                          # as the window shows it
    key(app, glfw.KEY_E, glfw.MOD_SHIFT)
    report["ao_darker"] = shown(app)
    key(app, glfw.KEY_T)                                        # after "none": ACES
    report["ao_t"] = shown(app)
    key(app, glfw.KEY_1)
    report["vm_after"] = [shown(app), app.settings.exposure]
    key(app, glfw.KEY_5)                                        # shaded: vm-lights is stored, vm is not
    report["shaded_vm"] = [app.settings.mode, app.status]
    app.close()

    app = window("--exposure", "1.5", "--tonemap", "reinhard", "--shaded-model", "vm-lights")
    key(app, glfw.KEY_2)
    report["ao_given"] = shown(app)
    key(app, glfw.KEY_5)
    app.frame()
    report["shaded_lights"] = [app.settings.mode, app.status, app.overlay_lines()[0].split("   ")[0]]
    app.close()

    app = window("--mode", "ao", "--albedo", "0.4")
    report["ao_start"] = [shown(app), app.exposure_base]
    app.close()
    print("REPORT" + json.dumps(report))
""")


def test_window_ao_and_shaded_modes(xvfb, tmp_path):
    from baker.bundle import shaded as shaded_store
    from baker.common.folders import sha256_file

    bundle, env = sheet_and_sky(tmp_path, 16)
    shaded_store.store_shaded(bundle, sha256_file(env), 0.0, "vm-lights",
                              np.full((32, 32, 3), 0.25, np.float32), png=False)
    run_env = dict(os.environ, DISPLAY=xvfb, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    run_env.pop("WAYLAND_DISPLAY", None)
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(bundle), str(env)],
                          capture_output=True, text=True, timeout=120, env=run_env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(next(ln for ln in proc.stdout.splitlines() if ln.startswith("REPORT"))[len("REPORT"):])
    picked, start = report["start"]
    assert picked != 0.0 and start == ["vm", None, round(picked, 6), "aces"]
    assert report["ao"] == ["ao", 1.0, 0.0, "none"]          # a white surface, V = 1 white
    from PIL import Image

    from baker.common.display import display, to_uint8

    linear = np.load(tmp_path / "ao-linear.npy")
    on = linear[..., 3] == 1
    assert on.sum() > 200 and linear[on, 0].max() > 0.85        # ρ = 1: V itself (V ≤ 0.9 here)
    with Image.open(tmp_path / report["ao_shot"]) as im:
        shot = np.asarray(im.convert("RGB"), np.float64)
    want = to_uint8(display(linear[..., :3], 0.0, "none")).astype(np.float64)
    assert np.abs(shot[on] - want[on]).max() <= 2                 # shown linearly: V = 1 white
    assert report["ao_darker"] == ["ao", 1.0, -0.5, "none"]
    assert report["ao_t"] == ["ao", 1.0, -0.5, "aces"]
    assert report["vm_after"] == [["vm", None, round(picked - 0.5, 6), "aces"], picked - 0.5]
    assert report["shaded_vm"][0] == "vm" and "vismap shade --model vm" in report["shaded_vm"][1]
    assert report["ao_given"] == ["ao", 1.0, 1.5, "reinhard"]  # --exposure and --tonemap win
    assert report["shaded_lights"] == ["shaded", "", "mode shaded (vm-lights)"]
    shown, base = report["ao_start"]
    assert shown == ["ao", 0.4, 0.0, "none"] and base is not None
