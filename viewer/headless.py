"""Headless frames: an EGL context with one scene, rendering to numpy arrays.

`HeadlessViewer` owns an EGL context, a Renderer and a FrameTarget and returns frames as
arrays (linear radiance with alpha, or tone-mapped sRGB); `auto_exposure` picks an exposure
from such frames.  Files are written by viewer.capture.
"""

from __future__ import annotations

import numpy as np

from baker.common.checks import EXPOSURE_LIMIT
from baker.common.display import exposure_for_key, luminance, luminance_statistic
from baker.common.errors import UserError

from . import context as glcontext
from .camera import Camera, bounding_sphere, default_camera
from .framebuffers import FrameTarget
from .renderer import Renderer
from .view_data import SceneData, ViewSettings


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
        try:
            self.target = FrameTarget(self.ctx, *size, samples=samples, gbuffer=gbuffer)
        except Exception as exc:   # moderngl.Error: incomplete frame buffer, out of memory
            self.renderer.release()
            reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise UserError(f"--size {size[0]}x{size[1]}: this GL cannot make a frame buffer "
                            f"that large ({reason[:120]})") from None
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
    """An exposure (EV) that maps the median luminance on the mesh to `key` before the tone map,
    at the brightest of a few environment rotations (so a turntable never blows out); 0 when
    nothing is lit (baker.common.display's key rule).  viewer: anything with `linear(camera,
    settings)` (HeadlessViewer, App).  Clamped to ±EXPOSURE_LIMIT, like --exposure."""
    medians = []
    for angle in angles:
        frame = viewer.linear(camera, settings.but(env_rotation=settings.env_rotation + angle))
        on = frame[..., 3] > 0.5
        if on.any():
            medians.append(luminance_statistic(luminance(frame[..., :3]), "median", on))
    ev = exposure_for_key(max(medians, default=0.0), key)
    return float(np.clip(ev, -EXPOSURE_LIMIT, EXPOSURE_LIMIT))
