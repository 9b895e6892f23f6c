"""The offscreen framebuffers a frame is drawn into: float radiance (optionally multisampled,
optionally with a G-buffer for tests) and the tone-mapped RGBA8 display image."""

from __future__ import annotations

import numpy as np


class FrameTarget:
    """An offscreen float framebuffer (RGBA32F + depth), optionally multisampled, plus an
    RGBA8 display framebuffer of the same size.  gbuffer=True adds two RGBA32F attachments
    (interpolated uv, normal) written by the mesh shader's GBUFFER variant (tests)."""

    def __init__(self, ctx, width: int, height: int, samples: int = 0, gbuffer: bool = False):
        self.ctx, self.size, self.samples, self.gbuffer = ctx, (int(width), int(height)), int(samples), gbuffer
        if gbuffer and samples:
            raise ValueError("the G-buffer variant renders without multisampling")
        w, h = self.size
        self.color = ctx.texture((w, h), 4, dtype="f4")
        self.color.filter = (ctx.NEAREST, ctx.NEAREST)
        self.depth = ctx.depth_texture((w, h))
        extra = [ctx.texture((w, h), 4, dtype="f4") for _ in range(2 if gbuffer else 0)]
        self.extra = extra
        self.resolved = ctx.framebuffer(color_attachments=[self.color] + extra, depth_attachment=self.depth)
        if samples:
            self._ms_color = ctx.renderbuffer((w, h), 4, samples=samples, dtype="f4")
            self._ms_depth = ctx.depth_renderbuffer((w, h), samples=samples)
            self.scene = ctx.framebuffer(color_attachments=[self._ms_color], depth_attachment=self._ms_depth)
        else:
            self._ms_color = self._ms_depth = None
            self.scene = self.resolved
        self.display_texture = ctx.texture((w, h), 4)
        self.display = ctx.framebuffer(color_attachments=[self.display_texture])

    def resolve(self) -> None:
        if self.samples:
            self.ctx.copy_framebuffer(self.resolved, self.scene)

    def read_linear(self) -> np.ndarray:
        """(H, W, 4) float32 linear radiance + alpha, row 0 at the top of the frame."""
        return self._read(self.resolved, 0)

    def read_gbuffer(self) -> tuple[np.ndarray, np.ndarray]:
        """(H, W, 2) interpolated uv and (H, W, 3) normal (zero off the mesh), row 0 at the top."""
        return self._read(self.resolved, 1)[..., :2], self._read(self.resolved, 2)[..., :3]

    def read_depth(self) -> np.ndarray:
        """(H, W) float32 window-space depth in [0, 1] (1 = nothing drawn), row 0 at the top."""
        w, h = self.size
        data = np.frombuffer(self.depth.read(), dtype=np.float32).reshape(h, w)
        return data[::-1].copy()

    def read_display(self) -> np.ndarray:
        """(H, W, 3) uint8 sRGB display image, row 0 at the top."""
        w, h = self.size
        data = np.frombuffer(self.display.read(components=3, alignment=1), dtype=np.uint8)
        return data.reshape(h, w, 3)[::-1].copy()

    def _read(self, fbo, attachment: int) -> np.ndarray:
        w, h = self.size
        data = np.frombuffer(fbo.read(components=4, dtype="f4", attachment=attachment), dtype=np.float32)
        return data.reshape(h, w, 4)[::-1].copy()

    def release(self) -> None:
        ctx = self.ctx
        if ctx.fbo in (self.scene, self.resolved, self.display):
            ctx.detect_framebuffer(0).use()  # never leave a deleted framebuffer bound
        objects = [self.scene, self.resolved, self.display, self.color, self.depth, self.display_texture,
                   *self.extra, self._ms_color, self._ms_depth]
        unique = {id(obj): obj for obj in objects if obj is not None}  # scene is resolved without MSAA
        for obj in unique.values():
            obj.release()
