"""Frames to files: screenshots (PNG tone-mapped sRGB, EXR linear radiance with alpha) and
turntables (GIF through PIL, MP4 through ffmpeg), all written atomically and streamed.

`viewer` arguments are anything with `image(camera, settings)` and `linear(camera, settings)`
(viewer.headless.HeadlessViewer, viewer.app.App).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np

from baker.common.errors import UserError
from baker.common.images import atomic_path, write_exr, write_png

from .camera import Camera
from .view_data import ViewSettings

SCREENSHOT_FORMATS = (".png", ".exr")
TURNTABLE_FORMATS = (".gif", ".mp4")
MAX_TURNTABLE_FRAMES = 3600   # a frame per 0.1° of turn; GIF frames are held until written


def write_screenshot(viewer, path, camera: Camera, settings: ViewSettings) -> Path:
    """PNG: tone-mapped sRGB; EXR: linear radiance (no exposure, no tone map) with alpha."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".png":
        write_png(path, viewer.image(camera, settings).astype(np.float64) / 255.0)
    elif suffix == ".exr":
        write_exr(path, viewer.linear(camera, settings), ("R", "G", "B", "A"),
                  {"vismap:mode": settings.mode, "vismap:env_rotation_deg": float(settings.env_rotation),
                   "vismap:units": "linear radiance before exposure and tone map; A = 1 on the mesh"})
    else:
        raise UserError(f"{path}: unknown screenshot format (use {' or '.join(SCREENSHOT_FORMATS)})")
    return path


def turntable_frames(viewer, camera: Camera, settings: ViewSettings, frames: int):
    """Yield (H, W, 3) uint8 frames with the environment turning a full circle (k·360°/frames)."""
    for k in range(frames):
        angle = settings.env_rotation + 360.0 * k / frames
        yield viewer.image(camera, settings.but(env_rotation=angle))


def check_turntable_path(path) -> None:
    suffix = Path(path).suffix.lower()
    if suffix not in TURNTABLE_FORMATS:
        raise UserError(f"{path}: unknown turntable format (use {' or '.join(TURNTABLE_FORMATS)})")
    if suffix == ".mp4" and _ffmpeg() is None:
        raise UserError(f"{path}: MP4 needs ffmpeg (install the ffmpeg package or "
                        f"`pip install imageio-ffmpeg`), or write a .gif")


def check_frames(frames: int) -> None:
    """UserError unless 1 ≤ frames ≤ MAX_TURNTABLE_FRAMES."""
    if frames < 1:
        raise UserError(f"--frames {frames}: need at least one frame")
    if frames > MAX_TURNTABLE_FRAMES:
        raise UserError(f"--frames {frames}: at most {MAX_TURNTABLE_FRAMES} "
                        f"(one frame per 0.1° of turn)")


def write_turntable(viewer, path, camera: Camera, settings: ViewSettings,
                    frames: int = 36, fps: float = 15.0) -> Path:
    """A GIF (PIL) or MP4 (ffmpeg) of the environment turning once around the mesh, atomically.

    Frames are streamed as they are rendered: into ffmpeg's stdin for MP4; for GIF, each is
    quantised to a palette image (1 byte a pixel) as it is produced and handed to PIL through
    a generator (PIL keeps the palette frames until it writes the file, never the RGB ones).
    """
    path = Path(path)
    check_turntable_path(path)
    check_frames(frames)
    images = turntable_frames(viewer, camera, settings, frames)
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".gif":
            _write_gif(tmp, images, fps)
        else:
            _write_mp4(tmp, images, fps)
    return path


def _write_gif(path: Path, images, fps: float) -> None:
    from PIL import Image

    def palette_frames():
        for frame in images:
            yield Image.fromarray(np.ascontiguousarray(frame)).convert("P", palette=Image.Palette.ADAPTIVE)

    frames = palette_frames()
    first = next(frames)
    first.save(path, format="GIF", save_all=True, append_images=frames,
               duration=int(round(1000.0 / fps)), loop=0)


def _ffmpeg() -> str | None:
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg  # optional: a bundled ffmpeg
    except ImportError:
        return None
    return imageio_ffmpeg.get_ffmpeg_exe()


def _write_mp4(path: Path, images, fps: float) -> None:
    """Pipe (H, W, 3) uint8 frames one by one into ffmpeg (H.264, yuv420p)."""
    import subprocess

    images = iter(images)
    first = np.ascontiguousarray(next(images))
    h, w = first.shape[:2]
    pad_w, pad_h = w + (w % 2), h + (h % 2)  # yuv420p needs even sizes
    cmd = [_ffmpeg(), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
           "-s", f"{w}x{h}", "-r", f"{fps}", "-i", "-", "-vf", f"pad={pad_w}:{pad_h}",
           "-pix_fmt", "yuv420p", "-f", "mp4", str(path)]
    with tempfile.TemporaryFile() as errors:
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=errors)
        try:
            try:
                proc.stdin.write(first.tobytes())
                for frame in images:
                    proc.stdin.write(np.ascontiguousarray(frame).tobytes())
            except BrokenPipeError:
                pass  # ffmpeg stopped early: its exit status and log say why
            finally:
                proc.stdin.close()
            returncode = proc.wait()
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        if returncode != 0:
            errors.seek(0)
            log = errors.read().decode(errors="replace").strip()
            raise UserError(f"{path}: ffmpeg failed ({log[:200]})")
