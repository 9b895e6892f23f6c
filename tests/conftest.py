"""Shared test fixtures: seeded RNG, the real-data folder (skip cleanly when absent)."""

from __future__ import annotations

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
