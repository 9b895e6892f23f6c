"""Turntables are streamed (no list of frames in memory) and their frame count is capped.

These need no GL: a stand-in viewer hands out fresh numpy frames, counted as they are made.
"""

from __future__ import annotations

import stat
import sys
import textwrap
import tracemalloc

import numpy as np
import pytest

from baker.common.errors import UserError
from viewer import capture
from viewer.camera import Camera
from viewer.view_data import ViewSettings

CAMERA = Camera(eye=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov_y=40.0)


class FakeViewer:
    """`image(camera, settings)` → a new (H, W, 3) uint8 frame that depends on the rotation
    (a shifted copy of one pattern: making a frame allocates that frame and nothing more)."""

    def __init__(self, size=(96, 64)):
        self.size, self.calls = size, 0
        w, h = size
        x = np.linspace(0.0, 1.0, w)[None, :, None]
        y = np.linspace(0.0, 1.0, h)[:, None, None]
        pattern = 127.5 * (1 + np.sin(2 * np.pi * x) * np.cos(np.pi * y + np.array([0.0, 1.0, 2.0])))
        self.pattern = pattern.astype(np.uint8)

    def image(self, camera, settings):
        self.calls += 1
        shift = int(round(settings.env_rotation / 360.0 * self.size[0]))
        return np.roll(self.pattern, shift, axis=1)


def traced_peak(write) -> int:
    """Peak traced Python/numpy memory while `write()` runs, after one warm-up run."""
    write(2)  # imports and first-call caches out of the way
    tracemalloc.start()
    try:
        write(None)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def frame_bytes(viewer: FakeViewer) -> int:
    w, h = viewer.size
    return w * h * 3


def test_gif_frames_are_streamed_not_held(tmp_path):
    from PIL import Image

    viewer, frames = FakeViewer(), 96  # one pixel of shift a frame: no two frames alike
    peak = traced_peak(lambda n: capture.write_turntable(viewer, tmp_path / "t.gif", CAMERA,
                                                          ViewSettings(), frames=n or frames))
    assert viewer.calls == 2 + frames
    # a list of the RGB frames would be 96 frames' worth; streaming holds a handful at most
    # (numpy's buffers are traced; PIL's palette frames live outside Python's allocator)
    assert peak < 40 * frame_bytes(viewer), peak / frame_bytes(viewer)
    with Image.open(tmp_path / "t.gif") as gif:
        assert gif.n_frames == frames
        gif.seek(0)
        first = np.asarray(gif.convert("RGB"), dtype=int)
    expected = viewer.image(CAMERA, ViewSettings()).astype(int)
    assert np.abs(first - expected).mean() < 4  # the adaptive palette is close to the frame


def fake_ffmpeg(tmp_path):
    """A stand-in ffmpeg: copies stdin to the output (the last argument), or fails on request."""
    script = tmp_path / "ffmpeg"
    script.write_text(textwrap.dedent(f"""\
        #!{sys.executable}
        import os, sys
        data = sys.stdin.buffer.read()
        if os.environ.get("FAKE_FFMPEG_FAIL"):
            sys.stderr.write("fake failure\\n")
            sys.exit(1)
        open(sys.argv[-1], "wb").write(data)
        """))
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return str(script)


def test_mp4_frames_are_piped_one_by_one(tmp_path, monkeypatch):
    exe = fake_ffmpeg(tmp_path)
    monkeypatch.setattr(capture, "_ffmpeg", lambda: exe)
    viewer, frames, out = FakeViewer(), 60, tmp_path / "t.mp4"
    peak = traced_peak(lambda n: capture.write_turntable(viewer, out, CAMERA, ViewSettings(),
                                                          frames=n or frames))
    assert out.stat().st_size == frames * frame_bytes(viewer)  # every frame reached ffmpeg
    assert peak < 20 * frame_bytes(viewer), peak / frame_bytes(viewer)


def test_mp4_ffmpeg_failure_is_a_user_error_and_leaves_nothing(tmp_path, monkeypatch):
    exe = fake_ffmpeg(tmp_path)
    monkeypatch.setattr(capture, "_ffmpeg", lambda: exe)
    monkeypatch.setenv("FAKE_FFMPEG_FAIL", "1")
    with pytest.raises(UserError, match="ffmpeg failed.*fake failure"):
        capture.write_turntable(FakeViewer(), tmp_path / "t.mp4", CAMERA, ViewSettings(), frames=3)
    assert not (tmp_path / "t.mp4").exists()


@pytest.mark.parametrize("frames", [0, -3, capture.MAX_TURNTABLE_FRAMES + 1])
def test_frame_count_is_capped(tmp_path, frames):
    viewer = FakeViewer()
    with pytest.raises(UserError, match="--frames"):
        capture.write_turntable(viewer, tmp_path / "t.gif", CAMERA, ViewSettings(), frames=frames)
    assert viewer.calls == 0 and not (tmp_path / "t.gif").exists()


def test_the_cap_itself_is_allowed():
    capture.check_frames(capture.MAX_TURNTABLE_FRAMES)
    capture.check_frames(1)
