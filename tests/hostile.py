"""What the hostile-input tests (tests/system/test_hostile_*.py) share: `vismap` in-process with
every warning an error, or as a child with a time limit (so a regression fails instead of
hanging); the one-line checks; byte-for-byte snapshots of folders; the links-and-pipes clean-up;
the atlas-cache bakes."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SKY = ROOT / "tests" / "golden" / "inputs" / "sky.exr"
SMALL = ("--resolution", "16", "--rays", "4", "--quiet")
ATLAS = ("--resolution", "64", "--rays", "4", "--quiet", "--uv", "atlas", "--force")
LIMIT_S = 60
CANARY = "CANARY-7f3a-do-not-read"     # a file outside the named folders holds it: no output may
# `vismap ARGS` in a child, optionally with a checkpoint kept by every bake (tiles of 64 texels,
# however few the rays: baker.rays.tiles) and, with KEEP, left in place when the bake finishes
CLI = """
import os, sys
if os.environ.get("CHECKPOINT"):
    from baker.rays import checkpoint, tiles
    tiles.CHECKPOINT_RAYS, tiles.tile_texels = 0, lambda rays: 64
    if os.environ["CHECKPOINT"] == "KEEP":
        checkpoint.Checkpoint.remove = lambda self: None
from viewer.cli import main
sys.exit(main(sys.argv[1:]))
"""


def vismap(*args, checkpoint: str = "", timeout: float = LIMIT_S, cwd: Path = ROOT
           ) -> subprocess.CompletedProcess:
    """Run `vismap ARGS` as a child, failing the test (not hanging it) past `timeout` seconds."""
    env = dict(os.environ, CHECKPOINT=checkpoint, PYTHONPATH=str(ROOT))
    try:
        return subprocess.run([sys.executable, "-c", CLI, *map(str, args)], cwd=cwd, env=env,
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"vismap {' '.join(map(str, args))} still ran after {timeout} s (blocked)")


def one_line(run: subprocess.CompletedProcess, code: int, *needles: str) -> str:
    """The child's one stderr line, with exit status `code`, holding every needle and no canary."""
    err = run.stderr.strip()
    assert run.returncode == code and len(err.splitlines()) == 1 and "Traceback" not in err, \
        (run.returncode, run.stderr)
    for needle in needles:
        assert needle in err, err
    assert CANARY not in run.stdout + run.stderr
    return err


def no_error(run: subprocess.CompletedProcess) -> None:
    assert run.returncode == 0 and run.stderr == "", (run.returncode, run.stderr)


def run_cli(argv, capsys, stdout=None) -> tuple[int, list[str]]:
    """(exit status, stderr lines) of `vismap ARGV` in this process, every warning an error
    (argparse's usage errors exit through SystemExit); `stdout`, a list, gets what it printed."""
    from viewer.cli import main

    with warnings.catch_warnings(), np.errstate(over="raise", divide="raise", invalid="raise"):
        warnings.simplefilter("error")
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
    captured = capsys.readouterr()
    if stdout is not None:
        stdout.append(captured.out)
    return code, captured.err.strip().splitlines()


def assert_one_line(code, err, needle):
    assert code == 2, err
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert needle in err[0], err


def contents(folder: Path) -> dict[str, bytes]:
    """Every file under `folder` and its bytes (links not followed)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and not p.is_symlink()}


def victim(folder: Path) -> dict[str, bytes]:
    """A folder of someone else's files (and a subfolder) that a link will point at."""
    (folder / "sub").mkdir(parents=True)
    (folder / "precious.txt").write_text("keep me")
    (folder / "index.json").write_text('{"mine": true}\n')
    (folder / "sub" / "notes.md").write_text("mine too")
    return contents(folder)


@pytest.fixture(autouse=True)
def _no_hostile_files_left(tmp_path):
    """After each test, its pipes and links go: the session's own scan of the tests' bundles
    (conftest.py, the glTF-Validator) reads mesh.glb and bake.json files as they are.  Autouse
    in every module that imports it."""
    yield
    for path in sorted(tmp_path.rglob("*")):
        if path.is_symlink() or path.is_fifo():
            path.unlink()


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    """A fresh atlas cache, turned on, for this test."""
    from baker.uvs import atlas_cache

    monkeypatch.setenv("VISMAP_CACHE", str(tmp_path / "cache" / "scenes"))
    monkeypatch.setenv(atlas_cache.ENABLE_ENV, "1")
    return atlas_cache.cache_root()


def atlas_bake(out: Path, name: str = "sphere-over-plane") -> int:
    """A bake into `out` with an xatlas atlas; returns its covered texels."""
    from baker.bundle.read import read_bundle
    from scenes.library import scene_path
    from viewer.cli import main

    assert main(["bake", str(scene_path(name)), "-o", str(out), *ATLAS]) == 0
    return int(read_bundle(out).coverage.sum())


def counting_child(monkeypatch) -> list:
    """A list that gains an item each time the bake runs the xatlas child (a cache miss)."""
    from baker.uvs import atlas as atlas_mod

    calls, original = [], atlas_mod.run_child
    monkeypatch.setattr(atlas_mod, "run_child", lambda *a, **k: calls.append(1) or original(*a, **k))
    return calls
