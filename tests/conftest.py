"""Shared test fixtures: seeded RNG, the real-data folder (skip cleanly when absent), the GL
context and its error check, and the images a failing frame comparison leaves behind."""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path

import numpy as np
import pytest

from scenes.library import shared_data_dir

SHARED_DATA = shared_data_dir()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def shared_data() -> Path:
    """../shared/data beside the repository; tests that need it skip where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is absent")
    return SHARED_DATA


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    """Generated scenes go to one cache per test session, never the user's home."""
    cache = tmp_path_factory.getbasetemp() / "vismap-cache"
    monkeypatch.setenv("VISMAP_CACHE", str(cache))


@pytest.fixture(scope="module")
def ctx():
    """One headless OpenGL 3.3 context per test module (EGL); skips cleanly where there is none.

    A surfaceless EGL context has no complete default framebuffer, and transform feedback
    draws still need one bound, so a 1×1 framebuffer is bound for the module's lifetime.
    """
    moderngl = pytest.importorskip("moderngl")
    try:
        context = moderngl.create_standalone_context(backend="egl", require=330)
    except Exception as exc:  # no EGL, no GL 3.3: any failure means "cannot test GL here"
        pytest.skip(f"no headless OpenGL 3.3 through EGL: {exc}")
    fbo = context.simple_framebuffer((1, 1))
    fbo.use()
    yield context
    fbo.release()
    context.release()


@pytest.fixture(scope="module")
def needs_egl():
    """Skips the module cleanly where no headless OpenGL 3.3 context can be made through EGL
    (for tests that make their own, through the command line)."""
    moderngl = pytest.importorskip("moderngl")
    try:
        moderngl.create_standalone_context(backend="egl", require=330).release()
    except Exception as exc:
        pytest.skip(f"no headless OpenGL 3.3 through EGL: {exc}")


@pytest.fixture(autouse=True)
def _gl_errors(request):
    """ctx.error is GL_NO_ERROR before and after every test that uses the GL context, directly
    or through another fixture (moderngl's tests/conftest.py)."""
    if "ctx" not in request.fixturenames:
        yield
        return
    context = request.getfixturevalue("ctx")
    # made current (and left so): a test that ran `vismap view` made, and dropped, a context of
    # its own, and the module's fixtures draw in this one
    context.__enter__()
    assert context.error == "GL_NO_ERROR"
    yield
    assert context.error == "GL_NO_ERROR"


ARTIFACTS = "VISMAP_TEST_ARTIFACTS"


@pytest.fixture
def frame_artifacts(request, tmp_path_factory):
    """`with frame_artifacts(name, expected, actual): <assertions>` — when an assertion in the
    block fails, the expected and actual images and their difference are written as PNGs to
    $VISMAP_TEST_ARTIFACTS/<test>/ (default: <pytest's tmp folder>/frame-artifacts/<test>/)
    and named in the failure's message.  expected, actual: (H, W) or (H, W, C) arrays, C ≥ 3
    (RGB shown): linear values, shown sRGB-encoded at a common scale, or with encoded=True
    display values in [0, 1] as they are; with at=(rows, cols, (H, W)) the arrays are the (n, C)
    values at those pixels of an H × W frame (black elsewhere)."""
    test = re.sub(r"[^\w.-]+", "_", request.node.nodeid).strip("_")
    root = os.environ.get(ARTIFACTS)
    base = Path(root) if root else tmp_path_factory.getbasetemp() / "frame-artifacts"

    @contextlib.contextmanager
    def guard(name: str, expected, actual, at=None, encoded: bool = False):
        try:
            yield
        except AssertionError as exc:
            if at is not None:
                expected, actual = (_scatter(at, values) for values in (expected, actual))
            written = write_frame_diff(base / test, name, expected, actual, encoded)
            listing = "\n".join(f"  {label}: {path}" for label, path in written.items())
            raise AssertionError(f"{exc}\nframes of {name!r} written:\n{listing}").with_traceback(
                exc.__traceback__) from None

    return guard


def write_frame_diff(folder: Path, name: str, expected, actual, encoded: bool = False) -> dict[str, Path]:
    """Write NAME-expected.png, NAME-actual.png and NAME-difference.png (|actual − expected|
    summed over RGB, white = the largest) to `folder`; returns {label: path}.  Linear values
    are shown sRGB-encoded, both scaled by one factor; encoded=True: values in [0, 1] as they are."""
    from PIL import Image

    from baker.common.display import linear_to_srgb, to_uint8

    def rgb(a):
        a = np.nan_to_num(np.asarray(a, dtype=np.float64))
        return np.repeat(a[..., None], 3, axis=-1) if a.ndim == 2 else a[..., :3]

    e, a = rgb(expected), rgb(actual)
    if encoded:
        show = to_uint8
    else:
        scale = max(float(np.percentile(np.abs(np.concatenate([e.ravel(), a.ravel()])), 99.5)), 1e-12)
        show = lambda x: to_uint8(linear_to_srgb(x / scale))
    diff = np.abs(a - e).sum(axis=-1)
    images = {"expected": show(e), "actual": show(a), "difference": to_uint8(diff / max(float(diff.max()), 1e-30))}
    folder.mkdir(parents=True, exist_ok=True)
    written, stem = {}, re.sub(r"[^\w.-]+", "_", name)
    for label, image in images.items():
        path = folder / f"{stem}-{label}.png"
        Image.fromarray(image).save(path)
        written[label] = path
    return written


def _scatter(at, values) -> np.ndarray:
    """An (H, W, C) image, zero but for `values` (n, C) at the pixels at = (rows, cols, (H, W))."""
    rows, cols, (h, w) = at
    values = np.asarray(values, dtype=np.float64)
    image = np.zeros((h, w) + values.shape[1:])
    image[rows, cols] = values
    return image


@pytest.fixture(scope="module")
def plane_bake(tmp_path_factory) -> dict:
    """A small real bake of the open plane (16², 8 rays) and a constant environment beside it:
    the hostile-input tests mutate copies of these."""
    from baker.common.images import write_exr
    from scenes import library
    from viewer.cli import main

    tmp = tmp_path_factory.mktemp("plane-bake")
    bundle = tmp / "plane.vm"
    assert main(["bake", str(library.scene_path("open-plane")), "-o", str(bundle),
                 "--resolution", "16", "--rays", "8", "--quiet"]) == 0
    env = tmp / "env.exr"
    write_exr(env, np.ones((8, 16, 3), np.float32))
    return {"bundle": bundle, "env": env, "mesh": library.scene_path("open-plane"), "tmp": tmp}


@pytest.fixture(autouse=True)
def _no_atlas_cache(monkeypatch):
    """xatlas runs in every test (the tests of its child process count on it); the atlas
    cache's own tests (tests/baker/uvs/test_atlas_cache.py) turn it back on in a folder of their own."""
    monkeypatch.setenv("VISMAP_ATLAS_CACHE", "0")


def pytest_sessionfinish(session, exitstatus):
    """Every mesh.glb the tests wrote as a bundle's (its sha256 is bake.json's) passes the Khronos
    glTF-Validator with zero errors and zero warnings (tests/gltf_validation.py); a failure
    fails the session, naming the files and the validator's messages (pytest_terminal_summary)."""
    import hashlib
    import json

    from gltf_validation import problems, validate, validator_missing

    factory = getattr(session.config, "_tmp_path_factory", None)
    base = getattr(factory, "_basetemp", None)
    if base is None or not Path(base).is_dir():
        return
    missing = validator_missing()
    if missing:
        session.config._gltf_lines = [f"glTF-Validator not run on the tests' bundles: {missing}"]
        return
    by_digest = {}
    for glb in sorted(Path(base).rglob("mesh.glb")):
        record = glb.parent / "bake.json"
        # only regular files, not followed through links: the hostile-input tests leave named
        # pipes and links to devices behind, which would block or flood this scan
        if any(f.is_symlink() or not f.is_file() for f in (glb, record)):
            continue
        try:
            meta = json.loads(record.read_text())
            digest = hashlib.sha256(glb.read_bytes()).hexdigest()
        except (OSError, ValueError, RecursionError):   # the hostile-input tests' bake.json files
            continue
        if isinstance(meta, dict) and meta.get("bundle_mesh_sha256") == digest:
            by_digest.setdefault(digest, glb)
    reports = validate(by_digest.values())
    failed = [p for p in map(problems, reports) if p]
    session.config._gltf_lines = [f"glTF-Validator: {len(reports)} distinct bundle mesh.glb "
                                  f"files, {len(failed)} with errors or warnings", *failed]
    if failed:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    for line in getattr(config, "_gltf_lines", []):
        terminalreporter.write_line(line, red=not line.startswith("glTF-Validator"))


def _free_display() -> int:
    for n in range(90, 300):
        if not Path(f"/tmp/.X{n}-lock").exists() and not Path(f"/tmp/.X11-unix/X{n}").exists():
            return n
    pytest.skip("no free X display number")


@pytest.fixture(scope="module")
def xvfb():
    """An Xvfb display (":N") for the window tests of one module; skips cleanly without Xvfb."""
    import shutil
    import subprocess
    import time

    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("Xvfb is not installed (apt-get install xvfb)")
    n = _free_display()
    proc = subprocess.Popen([exe, f":{n}", "-screen", "0", "640x480x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    socket = Path(f"/tmp/.X11-unix/X{n}")
    deadline = time.monotonic() + 10
    while not socket.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.skip("Xvfb did not start")
        time.sleep(0.05)
    yield f":{n}"
    proc.terminate()
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
