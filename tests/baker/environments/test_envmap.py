"""Environments: loading, validation, angular probes, rotation, and the filter-env verb."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from baker.environments import equirect
from baker.environments.envmap import (angular_direction_from_uv, angular_to_equirect, angular_uv_from_direction, equirect_to_angular, load_environment)
from baker.environments.equirect import rotate_environment
from baker.common.errors import UserError
from baker.common.images import write_exr
from viewer.cli import main


def smooth_env(h=32):
    d = equirect.pixel_directions(h)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([1.2 + y, 1.0 + 0.5 * x * z, 0.8 + 0.3 * z], axis=-1).astype(np.float32)


def test_load_exr_and_hdr(tmp_path):
    img = smooth_env(16)
    write_exr(tmp_path / "e.exr", img)
    env = load_environment(tmp_path / "e.exr")
    np.testing.assert_array_equal(env.radiance, img)
    assert env.clamped == 0 and len(env.sha256) == 64
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(oiio.ImageSpec(32, 16, 3, "float"))
    buf.set_pixels(oiio.ROI(), img)
    assert buf.write(str(tmp_path / "e.hdr"))
    hdr = load_environment(tmp_path / "e.hdr")
    np.testing.assert_allclose(hdr.radiance, img, atol=img.max() / 128)  # RGBE: shared exponent


def test_grey_and_alpha_channels(tmp_path):
    write_exr(tmp_path / "g.exr", np.full((8, 16, 1), 2.0))
    assert load_environment(tmp_path / "g.exr").radiance.shape == (8, 16, 3)
    write_exr(tmp_path / "a.exr", np.full((8, 16, 4), 3.0))
    np.testing.assert_array_equal(load_environment(tmp_path / "a.exr").radiance, 3.0)


def test_bad_pixels_are_counted_and_clamped(tmp_path):
    img = np.ones((8, 16, 3), np.float32)
    img[0, 0, 0] = np.nan
    img[1, 2] = np.inf
    img[3, 4, 2] = -0.01
    img[5, 6, 1] = -np.inf
    write_exr(tmp_path / "bad.exr", img)
    env = load_environment(tmp_path / "bad.exr")
    assert env.clamped == 4
    assert np.isfinite(env.radiance).all() and env.radiance.min() == 0.0
    assert env.radiance[0, 0, 0] == 0 and env.radiance[0, 0, 1] == 1


@pytest.mark.parametrize("fill", ["nan", "inf", "mixed"])
def test_an_environment_without_one_finite_pixel_is_refused(tmp_path, fill):
    """Every pixel NaN or infinite (in some channel): nothing to light with, one line naming the
    file, instead of a black map and a numpy warning."""
    img = np.full((8, 16, 3), {"nan": np.nan, "inf": np.inf, "mixed": -np.inf}[fill], np.float32)
    if fill == "mixed":
        img[::2, :, 1] = np.nan
        img[:, ::3] = [1.0, np.inf, 2.0]     # finite channels, but no pixel wholly finite
    write_exr(tmp_path / "bad.exr", img)
    with pytest.raises(UserError) as info:
        load_environment(tmp_path / "bad.exr")
    msg = str(info.value)
    assert "\n" not in msg and str(tmp_path / "bad.exr") in msg and "every pixel is NaN or infinite" in msg


def test_one_finite_pixel_is_enough(tmp_path):
    img = np.full((8, 16, 3), np.nan, np.float32)
    img[2, 3] = [4.0, 2.0, 1.0]
    write_exr(tmp_path / "one.exr", img)
    env = load_environment(tmp_path / "one.exr")
    assert env.clamped == 8 * 16 - 1 and env.radiance.sum() == 7.0


def test_an_all_nan_environment_through_the_verbs_is_one_line_exit_2(tmp_path, capsys, recwarn):
    from scenes import synthetic

    bundle = synthetic.write_synthetic_bundle(tmp_path / "sheet.vm", resolution=16)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    write_exr(tmp_path / "nan.exr", np.full((8, 16, 3), np.nan, np.float32))
    for argv in (["filter-env", str(tmp_path / "nan.exr"), "-o", str(tmp_path / "out.exr")],
                 ["shade", str(bundle), str(tmp_path / "nan.exr")]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "nan.exr: every pixel is NaN or infinite" in err[0], err
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == sorted(before + [Path("nan.exr")])


def test_bad_files(tmp_path):
    with pytest.raises(UserError, match="no such file"):
        load_environment(tmp_path / "missing.hdr")
    (tmp_path / "junk.exr").write_bytes(b"this is not an image at all" * 10)
    with pytest.raises(UserError):
        load_environment(tmp_path / "junk.exr")
    write_exr(tmp_path / "good.exr", smooth_env(64))
    data = (tmp_path / "good.exr").read_bytes()
    (tmp_path / "trunc.exr").write_bytes(data[: len(data) // 2])
    with pytest.raises(UserError):
        load_environment(tmp_path / "trunc.exr")
    write_exr(tmp_path / "square.exr", np.ones((16, 16, 3)))
    with pytest.raises(UserError, match="not a 2:1"):
        load_environment(tmp_path / "square.exr")
    write_exr(tmp_path / "wide.exr", np.ones((16, 40, 3)))
    with pytest.raises(UserError, match="not a 2:1"):
        load_environment(tmp_path / "wide.exr")
    with pytest.raises(UserError, match="not a square"):
        load_environment(tmp_path / "wide.exr", mapping="angular")
    with pytest.raises(UserError, match="mapping"):
        load_environment(tmp_path / "good.exr", mapping="cube")


# --- angular probes -----------------------------------------------------------------------------

def test_angular_convention_known_values():
    u, v = angular_uv_from_direction(np.array([[0, 0, -1.0], [1, 0, 0], [0, 1, 0], [0, -1, 0]]))
    np.testing.assert_allclose(u, [0, 0.5, 0, 0], atol=1e-12)   # r = acos(0)/π = ½ at 90°
    np.testing.assert_allclose(v, [0, 0, 0.5, -0.5], atol=1e-12)
    d = angular_direction_from_uv(np.array([0.999999]), np.array([0.0]))
    np.testing.assert_allclose(d[0], [0, 0, 1], atol=1e-4)        # the rim is +Z


def test_angular_direction_round_trip(rng):
    d = rng.normal(size=(1000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    u, v = angular_uv_from_direction(d)
    assert (np.hypot(u, v) <= 1 + 1e-12).all()
    np.testing.assert_allclose(angular_direction_from_uv(u, v), d, atol=1e-9)


def test_angular_probe_image_round_trip(tmp_path):
    img = smooth_env(64)
    probe = equirect_to_angular(img, 256)
    back = angular_to_equirect(probe, 64)
    # compare away from the probe's rim (directions near +Z are squeezed into its last pixels)
    d = equirect.pixel_directions(64)
    u, v = angular_uv_from_direction(d)
    inner = np.hypot(u, v) < 0.85
    np.testing.assert_allclose(back[inner], img[inner], rtol=0.01, atol=0.01)
    write_exr(tmp_path / "probe.exr", probe)
    env = load_environment(tmp_path / "probe.exr", mapping="angular")
    assert env.radiance.shape == (128, 256, 3) and env.mapping == "angular"


# --- rotation -----------------------------------------------------------------------------------

def test_rotate_environment_convention(rng):
    img = smooth_env(32) * rng.random((32, 64, 1)).astype(np.float32)
    alpha = 2 * np.pi * 11 / 64
    rot = rotate_environment(img, alpha)
    d = equirect.pixel_directions(32)
    expected = equirect.sample_bilinear(img, equirect.environment_lookup_direction(d, alpha))
    np.testing.assert_allclose(rot, expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(rotate_environment(img, 2 * np.pi), img)
    # a fractional shift interpolates linearly in u
    half = rotate_environment(img, np.pi / 64)
    np.testing.assert_allclose(half, 0.5 * (img + np.roll(img, -1, axis=1)), rtol=1e-6)


# --- the filter-env verb ------------------------------------------------------------------------

def test_filter_env_cli(tmp_path, capsys):
    from baker.environments.irradiance import read_irradiance

    write_exr(tmp_path / "env.exr", smooth_env(64))
    out = tmp_path / "irr.exr"
    assert main(["filter-env", str(tmp_path / "env.exr"), "-o", str(out), "--size", "32x16"]) == 0
    text = capsys.readouterr().out
    assert "SH9" in text and "dark-side max" in text
    E, sh9 = read_irradiance(out)
    assert E.shape == (16, 32, 3) and sh9.shape == (9, 3)
    assert out.with_suffix(".png").is_file()
    assert main(["filter-env", str(tmp_path / "env.exr"), "-o", str(tmp_path / "s.exr"), "--size",
                 "32x16", "--method", "sh9", "--rotation", "45", "--json"]) == 0
    import json

    result = json.loads(capsys.readouterr().out)
    assert result["method"] == "sh9" and "errors" in result


@pytest.mark.parametrize("argv_tail,needle", [
    (["missing.hdr"], "no such file"),
    (["square.exr"], "not a 2:1"),
    (["env.exr", "--rotation", "nan"], "finite"),
    (["env.exr", "-o", "x.png"], ".exr"),
])
def test_filter_env_bad_input_exits_2(tmp_path, capsys, argv_tail, needle, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write_exr(tmp_path / "square.exr", np.ones((8, 8, 3)))
    write_exr(tmp_path / "env.exr", np.ones((8, 16, 3)))
    assert main(["filter-env", *argv_tail]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def test_filter_env_bad_size_is_a_usage_error(tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["filter-env", "env.exr", "--size", "100x100"])
    assert info.value.code == 2


def test_filter_env_cli_angular_probe(tmp_path, capsys):
    from baker.environments.irradiance import irradiance_map, read_irradiance

    img = smooth_env(64)
    write_exr(tmp_path / "probe.exr", equirect_to_angular(img, 256))
    out = tmp_path / "p.exr"
    assert main(["filter-env", str(tmp_path / "probe.exr"), "--mapping", "angular", "-o", str(out),
                 "--size", "32x16", "--no-report", "-q"]) == 0
    assert capsys.readouterr().out == ""
    E, _ = read_irradiance(out)
    # the probe's rim loses a little: E agrees with the equirect original to ~1 %
    np.testing.assert_allclose(E, irradiance_map(img, (32, 16)), rtol=0.02)
