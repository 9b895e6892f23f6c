"""`vismap view` and `vismap demo` through viewer.cli.main: files written, bad input → one line, exit 2."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from baker.common.images import read_image, write_exr
from scenes import synthetic
from viewer.cli import main
from frames import sheet_and_sky

pytestmark = [pytest.mark.gl, pytest.mark.usefixtures("needs_egl")]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("view")
    bundle, env = sheet_and_sky(tmp)
    return {"bundle": str(bundle), "env": str(env), "tmp": tmp}


def view(files, *extra):
    return main(["view", files["bundle"], "--env", files["env"], "--size", "64x48", "--msaa", "0", *extra])


def test_png_screenshot(files, tmp_path):
    out = tmp_path / "shot.png"
    assert view(files, "--headless", "--screenshot", str(out), "--eye", "0.5,0.4,3", "--fov", "45") == 0
    pixels, _ = read_image(out)
    assert pixels.shape == (48, 64, 3)
    assert pixels.std() > 0.02


def test_exr_screenshot_is_linear_with_mesh_alpha(files, tmp_path):
    out = tmp_path / "shot.exr"
    assert view(files, "--screenshot", str(out), "--exposure", "3", "--mode", "ao", "--albedo", "0.5") == 0
    pixels, attrs = read_image(out)
    assert pixels.shape == (48, 64, 4)
    alpha = pixels[..., 3]
    assert set(np.unique(alpha)) == {0.0, 1.0}
    on = alpha == 1
    vis = np.asarray(synthetic.smooth_vm(32)[0])
    # ao = rho·V, no exposure, no tone map
    assert 0.5 * vis.min() - 1e-3 <= pixels[on, 0].min() and pixels[on, 0].max() <= 0.5 * vis.max() + 1e-3
    assert attrs.get("vismap:mode") == "ao"


def test_white_environment_when_env_omitted(files, tmp_path):
    out = tmp_path / "white.exr"
    assert main(["view", files["bundle"], "--size", "32x32", "--screenshot", str(out), "--msaa", "0"]) == 0
    pixels, _ = read_image(out)
    np.testing.assert_allclose(pixels[pixels[..., 3] == 0, :3], 1.0, rtol=1e-6)  # L = 1 behind


def test_gif_turntable(files, tmp_path):
    from PIL import Image

    out = tmp_path / "turn.gif"
    assert view(files, "--turntable", str(out), "--frames", "4") == 0
    with Image.open(out) as gif:
        assert gif.n_frames == 4
        frames = []
        for k in range(4):
            gif.seek(k)
            frames.append(np.asarray(gif.convert("RGB"), dtype=int))
    assert np.abs(frames[0] - frames[2]).max() > 10  # the environment turned


def test_mp4_without_ffmpeg_is_a_clear_error(files, tmp_path, capsys, monkeypatch):
    from viewer import capture

    monkeypatch.setattr(capture, "_ffmpeg", lambda: None)
    assert view(files, "--turntable", str(tmp_path / "t.mp4")) == 2
    assert "ffmpeg" in capsys.readouterr().err


def broken_bundle(files):
    broken = files["tmp"] / "broken.vm"
    if not broken.exists():
        shutil.copytree(files["bundle"], broken)
        (broken / "bake.json").write_text("{not json")
    return str(broken)


BAD = {
    "missing bundle": (lambda f: ["view", str(f["tmp"] / "nope.vm"), "--screenshot", "x.png"], "no such bundle"),
    "broken bundle": (lambda f: ["view", broken_bundle(f), "--screenshot", "x.png"], "bake.json"),
    "unknown mode": (lambda f: ["view", f["bundle"], "--mode", "phong", "--screenshot", "x.png"], "unknown mode"),
    "zero size": (lambda f: ["view", f["bundle"], "--size", "0x48", "--screenshot", "x.png"], "--size"),
    "bad size": (lambda f: ["view", f["bundle"], "--size", "big", "--screenshot", "x.png"], "--size"),
    "huge size": (lambda f: ["view", f["bundle"], "--size", "100000x48", "--screenshot", "x.png"], "limit"),
    "unknown format": (lambda f: ["view", f["bundle"], "--screenshot", "x.jpg"], "unknown screenshot format"),
    "unknown turntable": (lambda f: ["view", f["bundle"], "--turntable", "x.avi"], "unknown turntable format"),
    "malformed eye": (lambda f: ["view", f["bundle"], "--eye", "1,2", "--screenshot", "x.png"], "--eye"),
    "eye on target": (lambda f: ["view", f["bundle"], "--eye", "0,0,0", "--target", "0,0,0",
                                 "--screenshot", "x.png"], "same point"),
    "unknown tonemap": (lambda f: ["view", f["bundle"], "--tonemap", "filmic", "--screenshot", "x.png"], "tone map"),
    "headless, no output": (lambda f: ["view", f["bundle"], "--headless"], "--headless needs"),
    "missing env": (lambda f: ["view", f["bundle"], "--env", str(f["tmp"] / "none.hdr"), "--screenshot", "x.png"],
                    "no such file"),
    "reference without map": (lambda f: ["view", f["bundle"], "--env", f["env"], "--mode", "reference",
                                         "--screenshot", "x.png"], "reference"),
    "irradiance without env": (lambda f: ["view", f["bundle"], "--irradiance", f["env"], "--screenshot", "x.png"],
                               "--irradiance needs --env"),
    "albedo nan": (lambda f: ["view", f["bundle"], "--albedo", "nan", "--screenshot", "x.png"], "--albedo"),
    "albedo above 1": (lambda f: ["view", f["bundle"], "--albedo", "1.5", "--screenshot", "x.png"], "--albedo"),
    "albedo negative": (lambda f: ["view", f["bundle"], "--albedo", "-0.1", "--screenshot", "x.png"], "--albedo"),
    "rotation inf": (lambda f: ["view", f["bundle"], "--env-rotation", "inf", "--screenshot", "x.png"],
                     "--env-rotation"),
    "rotation nan": (lambda f: ["view", f["bundle"], "--env-rotation", "nan", "--screenshot", "x.png"],
                     "--env-rotation"),
    "exposure nan": (lambda f: ["view", f["bundle"], "--exposure", "nan", "--screenshot", "x.png"], "--exposure"),
    "exposure -inf": (lambda f: ["view", f["bundle"], "--exposure=-inf", "--screenshot", "x.png"], "--exposure"),
    "exposure word": (lambda f: ["view", f["bundle"], "--exposure", "bright", "--screenshot", "x.png"], "--exposure"),
    "too many frames": (lambda f: ["view", f["bundle"], "--turntable", "x.gif", "--frames", "3601"], "at most 3600"),
    "no frames": (lambda f: ["view", f["bundle"], "--turntable", "x.gif", "--frames", "0"], "--frames"),
    "fps nan": (lambda f: ["view", f["bundle"], "--turntable", "x.gif", "--fps", "nan"], "--fps"),
    "anisotropy nan": (lambda f: ["view", f["bundle"], "--anisotropy", "nan", "--screenshot", "x.png"],
                       "--anisotropy"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_one_line_exit_2(files, case, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv, needle = BAD[case]
    assert main(argv(files)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("vismap view: error:") and needle in err
    assert not list(tmp_path.iterdir())  # nothing written


def test_reference_mode_uses_the_stored_map_and_lists_others(files, tmp_path, capsys):
    from baker.bundle import shaded as shaded_store
    from baker.common.folders import sha256_file

    bundle = tmp_path / "with-maps.vm"
    shutil.copytree(files["bundle"], bundle)
    sha = sha256_file(files["env"])
    stored = np.full((32, 32, 3), 0.25, np.float32)
    shaded_store.store_shaded(bundle, sha, 30.0, "reference", stored, {"albedo": 0.5}, png=False)
    out = tmp_path / "ref.exr"
    argv = ["view", str(bundle), "--env", files["env"], "--size", "64x48", "--msaa", "0",
            "--mode", "reference", "--env-rotation", "30", "--albedo", "1.0", "--screenshot", str(out)]
    assert main(argv) == 0
    pixels, _ = read_image(out)
    on = pixels[..., 3] == 1
    assert on.sum() > 300
    np.testing.assert_allclose(pixels[on, :3], 0.5, rtol=1e-5)  # rescaled from albedo 0.5 to 1
    argv[argv.index("30")] = "31"
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "stored: reference" in err and "rot 30" in err
    assert main(argv[:argv.index("--mode")] + ["--mode", "shaded", "--screenshot", str(out)]) == 2


def test_demo_headless_writes_screenshots_and_turntable(files, tmp_path, monkeypatch, capsys):
    from viewer.cli import demo

    monkeypatch.setattr(demo, "demo_bundle", lambda quiet=False: __import__("pathlib").Path(files["bundle"]))
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "demo-out"
    assert main(["demo", "-o", str(out), "--size", "48x36", "--frames", "3", "--environment", "overcast"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([f"{m}.png" for m in demo.DEMO_MODES] + ["vm.exr", "turntable.gif"])
    assert "turntable.gif" in capsys.readouterr().out


def test_view_without_display_suggests_headless(files, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", files["bundle"]]) == 2
    err = capsys.readouterr().err
    assert "--headless" in err and len(err.strip().splitlines()) == 1


def test_missing_egl_names_the_system_packages(files, monkeypatch, capsys, tmp_path):
    import moderngl

    def no_egl(*args, **kwargs):
        raise Exception("libEGL.so.1: cannot open shared object file")

    monkeypatch.setattr(moderngl, "create_standalone_context", no_egl)
    assert view(files, "--screenshot", str(tmp_path / "x.png")) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "libegl1" in err and "libgl1-mesa-dri" in err


# -- --irradiance: only with the environment it was filtered from, at rotation 0 -------------
def filter_env(files, out, *extra):
    assert main(["filter-env", files["env"], "-o", str(out), "--size", "64x32", "--no-report", "-q", *extra]) == 0
    return str(out)


def mesh_radiance(path):
    pixels, _ = read_image(path)
    on = pixels[..., 3] == 1
    assert on.sum() > 300
    return pixels[on, :3]


def test_irradiance_from_filter_env_is_used(files, tmp_path):
    irr = filter_env(files, tmp_path / "irr.exr")
    with_irr, without = tmp_path / "with.exr", tmp_path / "without.exr"
    assert view(files, "--irradiance", irr, "--screenshot", str(with_irr), "--env-rotation", "40") == 0
    assert view(files, "--screenshot", str(without), "--env-rotation", "40") == 0
    a, b = mesh_radiance(with_irr), mesh_radiance(without)
    assert np.abs(a - b).mean() / b.mean() < 0.03  # the same E, filtered at another size


def test_irradiance_of_another_environment_is_refused(files, tmp_path, capsys):
    other = tmp_path / "other.exr"
    write_exr(other, np.roll(synthetic.sky(16), 5, axis=1))
    irr = main(["filter-env", str(other), "-o", str(tmp_path / "irr.exr"), "--size", "64x32",
                "--no-report", "-q"])
    assert irr == 0
    out = tmp_path / "x.png"
    assert view(files, "--irradiance", str(tmp_path / "irr.exr"), "--screenshot", str(out)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "another environment" in err and "sha256" in err
    assert not out.exists()


def test_pre_rotated_irradiance_is_refused(files, tmp_path, capsys):
    irr = filter_env(files, tmp_path / "irr30.exr", "--rotation", "30")
    out = tmp_path / "x.png"
    assert view(files, "--irradiance", irr, "--screenshot", str(out)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "rotated by 30°" in err and "--env-rotation" in err
    assert not out.exists()
    # a full turn is no rotation at all
    irr360 = filter_env(files, tmp_path / "irr360.exr", "--rotation", "360")
    assert view(files, "--irradiance", irr360, "--screenshot", str(out)) == 0


def test_foreign_irradiance_exr_is_accepted(files, tmp_path):
    from baker.environments.irradiance import irradiance_map

    foreign = tmp_path / "foreign.exr"
    E = irradiance_map(synthetic.sky(16))
    write_exr(foreign, np.full_like(E, 2.0 * np.pi))  # no vismap header: taken as it is
    out = tmp_path / "f.exr"
    assert view(files, "--irradiance", str(foreign), "--mode", "no-occlusion", "--albedo", "0.5",
                "--screenshot", str(out)) == 0
    np.testing.assert_allclose(mesh_radiance(out), 0.5 / np.pi * 2.0 * np.pi, rtol=1e-5)


# -- shader errors reach the command line as file:line and numbered source, no traceback ------
def test_broken_shader_is_reported_with_file_and_line(files, tmp_path, capsys, monkeypatch):
    from viewer import shaders

    original = shaders.read_shader_file

    def broken(name):
        text = original(name)
        if name == "mesh.frag.glsl":
            lines = text.splitlines()
            k = next(i for i, ln in enumerate(lines) if ln.strip().startswith("out_radiance ="))
            lines[k] = "    out_radiance = vec4(c, undefined_thing);"
            text = "\n".join(lines) + "\n"
        return text

    monkeypatch.setattr(shaders, "read_shader_file", broken)
    line = next(i + 1 for i, ln in enumerate(broken("mesh.frag.glsl").splitlines()) if "undefined_thing" in ln)
    assert view(files, "--screenshot", str(tmp_path / "x.png")) == 2
    err = capsys.readouterr().err
    first = err.splitlines()[0]
    assert first.startswith(f"vismap view: error: shaders/mesh.frag.glsl:{line}: error"), first
    assert "undefined_thing" in first
    assert f">{line:4d}|     out_radiance = vec4(c, undefined_thing);" in err
    assert "Traceback" not in err
    assert not (tmp_path / "x.png").exists()
