"""What a run costs, said up front: estimates, refusals, progress with ETA,
and the filter's fast path for any output width."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest

from baker.pipeline import costs as bk
from baker.pipeline.bake import BakeSettings
from baker.environments import equirect, irradiance as ir
from baker.common.errors import UserError
from baker.common.images import write_exr
from baker.common.progress import duration, Progress, Stage
from baker.rays.visibility import RaySettings
from scenes import library
from viewer.cli import main


def run_cli(argv, capsys):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    captured = capsys.readouterr()
    return code, captured.out.strip().splitlines(), captured.err.strip().splitlines()


@pytest.fixture(scope="module")
def plane():
    return library.scene_path("open-plane")


# --- bake: estimates and refusals --------------------------------------------------------------

def test_huge_bake_refused_up_front_with_the_numbers(plane, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv(bk.MEMORY_ENV, raising=False)
    monkeypatch.delenv(bk.MAX_RAYS_ENV, raising=False)
    t = time.perf_counter()
    code, out, err = run_cli(["bake", plane, "-o", tmp_path / "x.vm", "--resolution", "8192",
                              "--rays", "65536"], capsys)
    assert time.perf_counter() - t < 10          # before loading, rasterising or tracing
    assert code == 2 and len(err) == 1 and "Traceback" not in err[0], err
    assert ("GB of memory" in err[0]) or ("rays" in err[0] and "limit" in err[0]), err
    assert out and out[0].startswith("estimate:") and "2,6" in out[0]   # ~2.6·10¹² rays said
    assert not (tmp_path / "x.vm").exists()


def test_ray_budget_refused_with_time_estimate(plane, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv(bk.MAX_RAYS_ENV, "1000")
    code, out, err = run_cli(["bake", plane, "-o", tmp_path / "x.vm", "--resolution", "64",
                              "--rays", "16"], capsys)
    assert code == 2 and len(err) == 1, err
    assert "rays" in err[0] and "M rays/s" in err[0] and bk.MAX_RAYS_ENV in err[0]


def test_memory_limit_refused(plane, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv(bk.MEMORY_ENV, "100M")
    code, _, err = run_cli(["bake", plane, "-o", tmp_path / "x.vm", "--resolution", "1024",
                            "--rays", "4"], capsys)
    assert code == 2 and len(err) == 1 and "of memory" in err[0] and "available" in err[0], err
    assert not (tmp_path / "x.vm").exists()


@pytest.mark.parametrize("text", ["nonsense", "-5G", "nan"])
def test_bad_memory_limit_is_one_line(plane, tmp_path, capsys, monkeypatch, text):
    monkeypatch.setenv(bk.MEMORY_ENV, text)
    code, _, err = run_cli(["bake", plane, "-o", tmp_path / "x.vm", "--resolution", "16"], capsys)
    assert code == 2 and len(err) == 1 and bk.MEMORY_ENV in err[0], err


def test_exact_count_after_rasterising(plane, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv(bk.MEMORY_ENV, raising=False)
    monkeypatch.delenv(bk.MAX_RAYS_ENV, raising=False)
    code, out, _ = run_cli(["bake", plane, "-o", tmp_path / "x.vm", "--resolution", "32",
                            "--rays", "8"], capsys)
    assert code == 0
    estimates = [line for line in out if line.startswith("estimate:")]
    assert len(estimates) == 1 and "about" not in estimates[0].split("texels")[0]   # one, exact
    import json
    meta = json.loads((tmp_path / "x.vm" / "bake.json").read_text())
    assert f"{meta['triangles']:,} triangles, {meta['texels']:,} texels, {meta['texels'] * 8:,} rays" in estimates[0]


def test_quiet_bake_prints_nothing(plane, tmp_path, capsys):
    code, out, err = run_cli(["bake", plane, "-o", tmp_path / "x.vm", "--resolution", "16",
                              "--rays", "4", "--quiet"], capsys)
    assert code == 0 and out == [] and err == []


def test_estimate_model():
    s = BakeSettings(resolution=1000, rays=RaySettings(rays=100, threads=2))
    e = bk.estimate_bake(10_000_000, s)
    assert e.peak_bytes == bk.FIXED_BYTES + 10_000_000 * bk.BYTES_PER_TRIANGLE + 10 ** 6 * bk.BYTES_PER_TEXEL
    assert e.rays == int(10 ** 6 * bk.COVERAGE_GUESS) * 100 and not e.texels_exact
    e = bk.estimate_bake(10, s, texels=1234)
    assert e.rays == 123400 and e.texels_exact
    assert e.trace_seconds == pytest.approx(123400 / (2 * bk.RAYS_PER_SECOND_PER_THREAD))
    # 20 M triangles need ~19 GB: refused where less is available
    e = bk.estimate_bake(20_000_000, s)
    assert e.peak_bytes > 19e9


def test_available_memory(monkeypatch):
    monkeypatch.setenv(bk.MEMORY_ENV, "2G")
    assert bk.available_memory() == 2 << 30
    monkeypatch.delenv(bk.MEMORY_ENV)
    assert bk.available_memory() > 1 << 20


def test_guess_triangles(tmp_path):
    p = tmp_path / "m.stl"
    p.write_bytes(b"\0" * (84 + 50 * 1000))
    assert abs(bk.guess_triangles(p) - 1000) <= 2


# --- progress --------------------------------------------------------------------------------

def test_progress_shows_eta(monkeypatch):
    buf = io.StringIO()
    monkeypatch.setattr("sys.stderr", buf)
    p = Progress("tracing", 100, enabled=True)
    p._start -= 10.0                     # 10 s for the first quarter: 30 s to go
    p._last -= 10.0
    p.advance(25)
    p.close()
    text = buf.getvalue()
    assert "tracing:  25.0%" in text and "ETA 30 s" in text and text.endswith("\n")


def test_progress_off_when_not_a_terminal(monkeypatch):
    buf = io.StringIO()                  # StringIO.isatty() is False
    monkeypatch.setattr("sys.stderr", buf)
    p = Progress("x", 10)
    p.advance(10)
    p.close()
    with Stage("y", 1.0, delay=0.0, interval=0.01):
        time.sleep(0.05)
    assert buf.getvalue() == ""


def test_stage_ticks_only_when_slow(monkeypatch):
    buf = io.StringIO()
    monkeypatch.setattr("sys.stderr", buf)
    with Stage("quick", 5.0, enabled=True, delay=1.0):
        pass
    assert buf.getvalue() == ""
    with Stage("loading", 40.0, enabled=True, delay=0.0, interval=0.01):
        time.sleep(0.05)
    assert "loading:" in buf.getvalue() and "of about 40 s" in buf.getvalue()
    assert buf.getvalue().endswith("(done)   \n")


def test_duration():
    assert duration(0.3) == "0.3 s" and duration(5) == "5.0 s" and duration(42) == "42 s"
    assert duration(600) == "10.0 min" and duration(7200) == "2.0 h"
    assert duration(2.2e5) == "2.5 days"


# --- filter-env: the FFT for any widths -------------------------------------------------------

def _direct_at(src, height, width, rotation, rows, cols):
    d = ir._output_directions(height, width, rotation)[rows, cols]
    return ir._exact_direct(src, d)


@pytest.mark.parametrize("src_shape,size,rotation", [
    ((32, 64), (128, 64), 0.3),     # output a multiple of the source width
    ((32, 64), (16, 8), 0.0),       # the source a multiple of the output (the old fast path)
    ((24, 48), (20, 10), 0.7),      # neither: lcm 240 > 4·48, the source resampled to 40
    ((32, 64), (22, 11), 0.1),      # lcm 704 > 4·64: resampled to 66
    ((33, 66), (256, 128), 0.2),    # lcm 8448 > 4·256: resampled to 128
])
def test_fft_equals_direct_product_any_widths(src_shape, size, rotation):
    rng = np.random.default_rng(3)
    src = rng.random((*src_shape, 3)) ** 4
    width, height = size
    used = ir._column_resample(src, ir.fft_source_width(src.shape[1], width))
    E = ir._exact_fft(used, height, width, rotation)
    D = ir._exact_direct(used, ir._output_directions(height, width, rotation).reshape(-1, 3))
    np.testing.assert_allclose(E, D.reshape(E.shape), rtol=0, atol=1e-12 * D.max())


def test_column_resample_keeps_power():
    src = np.random.default_rng(0).random((8, 48, 3))
    for w in (40, 66, 96, 16):
        out = ir._column_resample(src, w)
        np.testing.assert_allclose(out.mean(axis=1), src.mean(axis=1), rtol=1e-12)


@pytest.mark.slow
def test_4096_map_from_512_env_in_seconds():
    rng = np.random.default_rng(5)
    L = (rng.random((256, 512, 3)) ** 8 * 10).astype(np.float32)
    L[40:44, 100:104] = 500.0                      # a small bright light
    t = time.perf_counter()
    E = ir.irradiance_map(L, (4096, 2048))
    seconds = time.perf_counter() - t
    assert E.shape == (2048, 4096, 3) and seconds < 60, seconds   # ~7 s on 2 shared cores
    # the direct matrix product over the same source at 300 sampled directions
    src = equirect.area_downsample(L, ir.DEFAULT_SOURCE_HEIGHT)
    assert ir.fft_source_width(src.shape[1], 4096) == src.shape[1]   # no resampling needed
    rows, cols = rng.integers(0, 2048, 300), rng.integers(0, 4096, 300)
    rows[:4], cols[:4] = (0, 2047, 1024, 1023), (0, 4095, 17, 2048)   # poles and equator
    D = _direct_at(src, 2048, 4096, 0.0, rows, cols)
    np.testing.assert_allclose(E[rows, cols], D, rtol=1e-5, atol=1e-6 * D.max())


def test_direct_path_is_bounded():
    with pytest.raises(UserError, match="exceeds"):
        ir._exact_direct(np.broadcast_to(np.ones(1), (4096, 8192, 3)), np.zeros((1 << 20, 3)))


@pytest.mark.slow
def test_filter_env_4096_cli_with_progress(tmp_path, capsys):
    rng = np.random.default_rng(1)
    env = tmp_path / "env.exr"
    write_exr(env, (rng.random((256, 512, 3)) * 2).astype(np.float32))
    t = time.perf_counter()
    code, out, err = run_cli(["filter-env", env, "-o", tmp_path / "e.exr", "--size", "4096x2048",
                              "--lights", "0", "--no-report"], capsys)
    assert code == 0 and err == [], err
    assert time.perf_counter() - t < 90
