"""Headless frames: load a bundle and an environment, render through EGL, write images.

`load_scene` turns files into a `SceneData`; `HeadlessViewer` owns an EGL context, a Renderer
and a FrameTarget and returns frames as numpy arrays; `write_screenshot` and `write_turntable`
write PNG (tone-mapped sRGB), EXR (linear radiance, alpha 1 on the mesh, 0 elsewhere), GIF
or MP4.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from baker.errors import UserError

from . import context as glcontext
from .camera import Camera, bounding_sphere, default_camera
from .renderer import FrameTarget, Renderer, SceneData, ViewSettings

SCREENSHOT_FORMATS = (".png", ".exr")
TURNTABLE_FORMATS = (".gif", ".mp4")
WHITE_HEIGHT = 16
MAX_TURNTABLE_FRAMES = 3600   # a frame per 0.1° of turn; GIF frames are held until written


@dataclass
class LoadedScene:
    """A SceneData plus what the CLI needs to report and key shaded maps."""

    data: SceneData
    bundle_path: Path
    env_sha256: str | None      # None: the white environment (L = 1)
    env_label: str


def white_environment() -> tuple[np.ndarray, np.ndarray]:
    """L = 1 everywhere and its exact irradiance E = π (DESIGN.md: a constant L = 1 gives π)."""
    env = np.ones((WHITE_HEIGHT, 2 * WHITE_HEIGHT, 3), np.float32)
    return env, np.full_like(env, np.pi)


def mesh_arrays(mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, normals, uv, faces) of a trimesh mesh with UVs, as the renderer wants them."""
    uv = getattr(mesh.visual, "uv", None)
    if uv is None or len(uv) != len(mesh.vertices):
        raise UserError("the bundle's mesh has no per-vertex UVs (bake it again)")
    return (np.asarray(mesh.vertices, np.float32), np.asarray(mesh.vertex_normals, np.float32),
            np.asarray(uv, np.float32), np.asarray(mesh.faces, np.uint32))


def load_scene(bundle_path, env_path=None, irradiance_path=None, mapping: str = "equirect") -> LoadedScene:
    """Read a bundle and an environment (None: white) into a LoadedScene; UserError on bad input."""
    from baker.bundle import read_bundle

    bundle = read_bundle(bundle_path)
    try:
        mesh = bundle.mesh()
    except UserError:
        raise
    except Exception as exc:  # trimesh raises many types for a corrupt glb
        raise UserError(f"{bundle.path / 'mesh.glb'}: unreadable mesh ({exc})") from None
    vertices, normals, uv, faces = mesh_arrays(mesh)
    vm = np.dstack([bundle.visibility, bundle.bent]).astype(np.float32)
    if env_path is None:
        if irradiance_path is not None:
            raise UserError("--irradiance needs --env (the environment it was filtered from: "
                            "the background and the shaded-map keys come from it)")
        environment, irradiance = white_environment()
        sha, label = None, "white (L = 1)"
    else:
        from baker.envmap import load_environment
        from baker.irradiance import irradiance_map, read_irradiance

        env = load_environment(env_path, mapping=mapping)
        environment, sha, label = env.radiance, env.sha256, Path(env_path).name
        if irradiance_path is not None:
            check_irradiance_matches(irradiance_path, env_path, env.sha256)
            irradiance, _ = read_irradiance(irradiance_path)
        else:
            irradiance = irradiance_map(environment)
    data = SceneData(vertices=vertices, normals=normals, uv=uv, faces=faces, vm=vm,
                     environment=environment, irradiance=irradiance)
    return LoadedScene(data=data, bundle_path=Path(bundle_path), env_sha256=sha, env_label=label)


def check_irradiance_matches(irradiance_path, env_path, env_sha256: str) -> None:
    """UserError unless the irradiance EXR can be used with this environment as the viewer
    uses it: its header (from `vismap filter-env`), when present, must name the same
    environment and no rotation (the viewer rotates at lookup; a pre-rotated map would turn
    twice).  A foreign EXR without our header is accepted as it is."""
    from baker.irradiance import irradiance_attributes

    try:
        attrs = irradiance_attributes(irradiance_path)
    except UserError:
        raise
    except Exception as exc:
        raise UserError(f"{irradiance_path}: unreadable irradiance map ({exc})") from None
    stored_sha = attrs.get("environment_sha256")
    if stored_sha is not None and str(stored_sha) != env_sha256:
        raise UserError(f"{irradiance_path}: filtered from another environment than {env_path} "
                        f"(sha256 {str(stored_sha)[:12]}… ≠ {env_sha256[:12]}…); "
                        "run `vismap filter-env` on this one or omit --irradiance")
    rotation = attrs.get("rotation_deg")
    if rotation is not None:
        try:
            value = float(rotation)
        except (TypeError, ValueError):
            raise UserError(f"{irradiance_path}: unreadable vismap:rotation_deg {rotation!r}") from None
        if value % 360.0 != 0.0:
            raise UserError(f"{irradiance_path}: filtered with the environment rotated by {value:g}°; "
                            "the viewer rotates at lookup (--env-rotation), so give it a map "
                            "filtered at rotation 0")


# -- shaded maps (baker.shading) ------------------------------------------------------------
SHADED_MODELS = {"reference": "reference", "shaded": "vm"}


def shaded_map(scene: LoadedScene, mode: str, rotation_deg: float, albedo: float) -> np.ndarray:
    """The stored texture-space radiance map of `mode` for this environment, rotation and
    albedo (baker.shading rescales the stored map, radiance being linear in ρ), or UserError
    listing what the bundle holds."""
    try:
        from baker.shading import describe_shaded, find_shaded
    except ImportError:
        raise UserError(f"mode {mode!r} needs baker.shading, which this installation lacks") from None
    model_name = SHADED_MODELS[mode]
    found = None
    if scene.env_sha256 is not None:
        found = find_shaded(scene.bundle_path, scene.env_sha256, rotation_deg, model_name, albedo=albedo)
    if found is None:
        raise UserError(f"{scene.bundle_path}: no {model_name!r} map for environment {scene.env_label} "
                        f"at rotation {rotation_deg:g}° (make one with `vismap shade`); "
                        f"{describe_shaded(scene.bundle_path)}")
    return np.asarray(found, dtype=np.float32)


# -- frames ---------------------------------------------------------------------------------
def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UserError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 1280x720") from None
    if w <= 0 or h <= 0:
        raise UserError(f"--size {text!r}: width and height must be positive")
    return w, h


def check_size(ctx, size: tuple[int, int]) -> None:
    """UserError when a frame of `size` exceeds the GL's texture, renderbuffer or viewport limit."""
    lim = glcontext.limits(ctx)
    top = min(lim["max_texture_size"], lim["max_renderbuffer_size"], *lim["max_viewport"])
    if max(size) > top:
        raise UserError(f"--size {size[0]}x{size[1]}: beyond this GL's limit of {top} pixels per side")


class HeadlessViewer:
    """An EGL context with one scene: `frame(camera, settings)` → linear and display images."""

    def __init__(self, scene: SceneData, size=(640, 480), samples: int = 0, gbuffer: bool = False, ctx=None):
        self.ctx = ctx if ctx is not None else glcontext.headless_context()
        check_size(self.ctx, size)
        samples = min(samples, glcontext.limits(self.ctx)["max_samples"])
        self.renderer = Renderer(self.ctx, scene, gbuffer=gbuffer)
        self.target = FrameTarget(self.ctx, *size, samples=samples, gbuffer=gbuffer)
        self.scene = scene

    def default_camera(self, fov_y: float = 35.0) -> Camera:
        return default_camera(self.scene.vertices, fov_y=fov_y)

    def clip(self, camera: Camera) -> Camera:
        """The camera with near/far fitted to the mesh's bounding sphere."""
        center, radius = bounding_sphere(self.scene.vertices)
        return camera.with_clip_for(center, radius)

    def render(self, camera: Camera, settings: ViewSettings) -> None:
        self.renderer.render(self.target, camera, settings)
        self.renderer.display(self.target, settings)

    def linear(self, camera: Camera, settings: ViewSettings) -> np.ndarray:
        """(H, W, 4) float32: linear radiance (before exposure) and alpha (1 on the mesh)."""
        self.renderer.render(self.target, camera, settings)
        return self.target.read_linear()

    def image(self, camera: Camera, settings: ViewSettings) -> np.ndarray:
        """(H, W, 3) uint8 tone-mapped sRGB frame."""
        self.render(camera, settings)
        return self.target.read_display()

    def release(self) -> None:
        self.target.release()
        self.renderer.release()


def auto_exposure(viewer, camera: Camera, settings: ViewSettings,
                  angles=(0.0, 90.0, 180.0, 270.0), key: float = 0.3) -> float:
    """An exposure (EV) that maps the median radiance on the mesh to `key` before the tone map,
    at the brightest of a few environment rotations (so a turntable never blows out); 0 when
    nothing is lit.  viewer: anything with `linear(camera, settings)` (HeadlessViewer, App)."""
    from baker.envmap import luminance

    medians = []
    for angle in angles:
        frame = viewer.linear(camera, settings.but(env_rotation=settings.env_rotation + angle))
        on = frame[..., 3] > 0.5
        if on.any():
            medians.append(float(np.median(luminance(frame[on, :3]))))
    top = max(medians, default=0.0)
    return float(np.log2(key / top)) if top > 0 else 0.0


def write_screenshot(viewer: HeadlessViewer, path, camera: Camera, settings: ViewSettings) -> Path:
    """PNG: tone-mapped sRGB; EXR: linear radiance (no exposure, no tone map) with alpha."""
    from baker.images import write_exr, write_png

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


def turntable_frames(viewer: HeadlessViewer, camera: Camera, settings: ViewSettings, frames: int):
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


def write_turntable(viewer: HeadlessViewer, path, camera: Camera, settings: ViewSettings,
                    frames: int = 36, fps: float = 15.0) -> Path:
    """A GIF (PIL) or MP4 (ffmpeg) of the environment turning once around the mesh, atomically.

    Frames are streamed as they are rendered: into ffmpeg's stdin for MP4; for GIF, each is
    quantised to a palette image (1 byte a pixel) as it is produced and handed to PIL through
    a generator (PIL keeps the palette frames until it writes the file, never the RGB ones).
    """
    from baker.images import atomic_path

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
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:
        return None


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
