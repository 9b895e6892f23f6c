"""`vismap view`'s stored-map and AO modes through viewer.cli.main: `--mode shaded` shows the map
of any texture-space model `vismap shade` stored (`--shaded-model vm-lights`), and the ao mode
is by default the map on a white surface shown linearly (V = 1 white), unless --albedo,
--exposure or --tonemap say otherwise; the demo's ao.png is that look."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from baker.common.display import display, to_uint8
from baker.common.images import read_image
from scenes import synthetic
from viewer.cli import main
from frames import sheet_and_sky

pytestmark = [pytest.mark.gl, pytest.mark.usefixtures("needs_egl")]

SIZE = ("--size", "64x48", "--msaa", "0")


@pytest.fixture(scope="module")
def sheet(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ao")
    bundle, env = sheet_and_sky(tmp)
    return {"bundle": str(bundle), "env": str(env)}


@pytest.fixture(scope="module")
def scene_bake(tmp_path_factory):
    """The golden scene (boxes on a floor under the clear sky and its sun), baked small, with
    the map `vismap shade --model vm-lights` stores; no `vm` map."""
    from pathlib import Path

    inputs = Path(__file__).resolve().parents[1] / "golden" / "inputs"
    tmp = tmp_path_factory.mktemp("shaded")
    bundle, env = tmp / "scene.vm", tmp / "sky.exr"
    shutil.copy(inputs / "sky.exr", env)
    assert main(["bake", str(inputs / "scene.glb"), "-o", str(bundle), "--resolution", "24",
                 "--rays", "8", "--quiet"]) == 0
    assert main(["shade", str(bundle), str(env), "--model", "vm-lights", "--lights", "2"]) == 0
    return {"bundle": bundle, "env": env, "tmp": tmp}


def run_view(bundle, env, *extra):
    return main(["view", str(bundle), "--env", str(env), *SIZE, *extra])


def library_frame(bundle, env, model: str) -> np.ndarray:
    """The linear frame of mode shaded holding the stored `model` map, through the library."""
    from viewer import scene as scenes
    from viewer.camera import framing_camera
    from viewer.headless import HeadlessViewer
    from viewer.view_data import ViewSettings

    scene = scenes.load_scene(bundle, env)
    scene.data.shaded["shaded"] = scenes.shaded_map(scene, "shaded", 0.0, None, model)
    viewer = HeadlessViewer(scene.data, size=(64, 48), samples=0)
    try:
        camera = framing_camera(scene.data.vertices, 35.0, None, None, None)
        return viewer.linear(camera, ViewSettings(mode="shaded", albedo=None))
    finally:
        viewer.release()


# ------------------------------------------------------------------ the shaded mode's models

def test_shaded_mode_shows_the_stored_vm_lights_map(scene_bake, tmp_path, capsys):
    out = tmp_path / "lights.exr"
    assert run_view(scene_bake["bundle"], scene_bake["env"], "--mode", "shaded",
                    "--shaded-model", "vm-lights", "--screenshot", str(out)) == 0
    pixels, _ = read_image(out)
    on = pixels[..., 3] == 1
    assert on.sum() > 200
    want = library_frame(scene_bake["bundle"], scene_bake["env"], "vm-lights")
    np.testing.assert_allclose(pixels[on, :3], want[on, :3], rtol=2e-3, atol=1e-4)   # EXR half floats
    # the same frame with the live vm-lights mode (the same model, per fragment, shadow maps)
    live = tmp_path / "live.exr"
    assert run_view(scene_bake["bundle"], scene_bake["env"], "--mode", "vm-lights", "--screenshot", str(live)) == 0
    live_pixels, _ = read_image(live)
    both = on & (live_pixels[..., 3] == 1)
    ratio = pixels[both, :3].mean() / live_pixels[both, :3].mean()
    assert 0.8 < ratio < 1.25, ratio


def test_shaded_mode_without_the_model_s_map_is_one_line_naming_it(scene_bake, tmp_path, capsys):
    for argv, needles in (
            (["--mode", "shaded"], ["no 'vm' map", "vismap shade --model vm", "stored: vm-lights"]),
            (["--mode", "shaded", "--shaded-model", "no-occlusion"], ["no 'no-occlusion' map",
                                                                      "vismap shade --model no-occlusion"]),
            (["--mode", "shaded", "--shaded-model", "reference"], ["--shaded-model 'reference'",
                                                                   "--mode reference"]),
            (["--mode", "shaded", "--shaded-model", "bogus"], ["--shaded-model 'bogus'", "vm-lights"])):
        assert run_view(scene_bake["bundle"], scene_bake["env"], *argv, "--screenshot", str(tmp_path / "x.png")) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("vismap view: error:"), err
        assert all(n in err[0] for n in needles), err
    assert not list(tmp_path.iterdir())


def test_shaded_mode_keeps_showing_the_vm_map_by_default(scene_bake, tmp_path):
    """A stored `vm` map beside the vm-lights one: plain --mode shaded shows vm, and the two differ."""
    bundle = tmp_path / "both.vm"
    shutil.copytree(scene_bake["bundle"], bundle)
    assert main(["shade", str(bundle), str(scene_bake["env"]), "--model", "vm", "--json"]) == 0
    out = tmp_path / "vm.exr"
    assert run_view(bundle, scene_bake["env"], "--mode", "shaded", "--screenshot", str(out)) == 0
    pixels, _ = read_image(out)
    on = pixels[..., 3] == 1
    np.testing.assert_allclose(pixels[on, :3], library_frame(bundle, scene_bake["env"], "vm")[on, :3],
                               rtol=2e-3, atol=1e-4)
    lights = library_frame(bundle, scene_bake["env"], "vm-lights")
    assert np.abs(pixels[on, :3] - lights[on, :3]).max() > 0.01     # the sun's shadows


# ------------------------------------------------------------------------- the ao mode's look

def ao_frames(sheet, tmp_path, *extra):
    exr, png = tmp_path / "ao.exr", tmp_path / "ao.png"
    for out in (exr, png):
        assert run_view(sheet["bundle"], sheet["env"], "--mode", "ao", "--no-background", *extra,
                        "--screenshot", str(out)) == 0
    linear, _ = read_image(exr)
    shown, _ = read_image(png)
    return linear, np.rint(shown * 255.0), linear[..., 3] == 1


def test_ao_is_the_map_on_a_white_surface_shown_linearly(sheet, tmp_path):
    linear, shown, on = ao_frames(sheet, tmp_path)
    vis = np.asarray(synthetic.smooth_vm(32)[0])
    # ρ = 1 (not the grey 0.8 of a mesh without materials): the radiance is V itself
    assert vis.min() - 1e-3 <= linear[on, 0].min() and linear[on, 0].max() <= vis.max() + 1e-3
    assert linear[on, 0].max() > 0.85 > 0.8 * vis.max()
    # exposure 0, no tone map: the PNG is V in sRGB (V = 1 would be 255)
    want = to_uint8(display(linear[..., :3], 0.0, "none")).astype(np.float64)
    assert np.abs(shown[on] - want[on]).max() <= 2
    assert np.abs(want[on] - to_uint8(display(linear[..., :3], 0.0, "aces"))[on]).max() > 10


@pytest.mark.parametrize("flags, albedo, exposure, tonemap", [
    (("--albedo", "0.5"), 0.5, 0.0, "none"),
    (("--exposure", "1"), 1.0, 1.0, "none"),
    (("--exposure", "-1.5"), 1.0, -1.5, "none"),
    (("--tonemap", "aces"), 1.0, 0.0, "aces"),
    (("--tonemap", "reinhard", "--exposure", "0.5", "--albedo", "0.7"), 0.7, 0.5, "reinhard"),
])
def test_ao_keeps_what_the_user_gives(sheet, tmp_path, flags, albedo, exposure, tonemap):
    linear, shown, on = ao_frames(sheet, tmp_path, *flags)
    vis = np.asarray(synthetic.smooth_vm(32)[0])
    assert linear[on, 0].max() == pytest.approx(albedo * vis.max(), abs=0.03)
    want = to_uint8(display(linear[..., :3], exposure, tonemap)).astype(np.float64)
    assert np.abs(shown[on] - want[on]).max() <= 2


def test_other_modes_keep_their_look(sheet, tmp_path):
    """vm without flags: ACES at exposure 0 and the grey 0.8 of a mesh without materials."""
    out = tmp_path / "vm.png"
    assert run_view(sheet["bundle"], sheet["env"], "--mode", "no-occlusion", "--no-background",
                    "--screenshot", str(out)) == 0
    exr = tmp_path / "vm.exr"
    assert run_view(sheet["bundle"], sheet["env"], "--mode", "no-occlusion", "--no-background",
                    "--screenshot", str(exr)) == 0
    linear, _ = read_image(exr)
    shown, _ = read_image(out)
    on = linear[..., 3] == 1
    want = to_uint8(display(linear[..., :3], 0.0, "aces")).astype(np.float64)
    assert np.abs(np.rint(shown * 255.0)[on] - want[on]).max() <= 2


def test_demo_ao_png_is_the_white_surface(sheet, tmp_path, monkeypatch):
    """The demo's frames: the radiance modes at the auto exposure, ao at its own look."""
    from pathlib import Path

    from viewer import capture
    from viewer.cli import demo

    seen = {}
    write = capture.write_screenshot

    def recording(viewer, path, camera, settings):
        seen[Path(path).name] = settings
        return write(viewer, path, camera, settings)

    monkeypatch.setattr(demo, "demo_bundle", lambda quiet=False: Path(sheet["bundle"]))
    monkeypatch.setattr(capture, "write_screenshot", recording)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "demo-out"
    assert main(["demo", "-o", str(out), "--size", "48x36", "--frames", "2", "--environment", "overcast"]) == 0
    ao, vm = seen["ao.png"], seen["vm.png"]
    assert (ao.mode, ao.albedo, ao.exposure, ao.tonemap) == ("ao", 1.0, 0.0, "none")
    assert (vm.mode, vm.albedo, vm.tonemap) == ("vm", None, "aces") and vm.exposure != 0.0
    assert seen["no-occlusion.png"].exposure == vm.exposure
    shown, _ = read_image(out / "ao.png")
    assert shown.max() > 0.9       # V near 1 is near white


# ----------------------------------------------------------------- the rule, without a window

def test_shown_settings_of_each_mode():
    from viewer.scene import shown_settings
    from viewer.view_data import ViewSettings

    vm = ViewSettings(mode="vm", albedo=None, exposure=1.25, tonemap="aces")
    assert shown_settings(vm, 1.25) is vm and shown_settings(vm) is vm
    ao = vm.but(mode="ao")
    assert shown_settings(ao) == ao.but(albedo=1.0, tonemap="none")              # headless: as given
    assert shown_settings(ao, 1.25) == ao.but(albedo=1.0, exposure=0.0, tonemap="none")   # the window's pick
    assert shown_settings(ao.but(exposure=0.75), 1.25).exposure == -0.5          # E / Shift-E on top of it
    assert shown_settings(ao.but(albedo=0.3), 1.25, tonemap_chosen=True) == ao.but(albedo=0.3, exposure=0.0)
