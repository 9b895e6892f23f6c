"""On-screen text: lines rendered with PIL's default font into an RGBA texture, drawn as a
screen-space rectangle with premultiplied alpha (no GUI toolkit)."""

from __future__ import annotations

import numpy as np

from . import shaders


def text_image(lines: list[str], padding: int = 6, spacing: int = 3, font_size: int = 13) -> np.ndarray:
    """(h, w, 4) uint8 premultiplied RGBA: white text on a translucent dark panel."""
    from PIL import Image, ImageDraw, ImageFont

    try:
        font = ImageFont.load_default(size=font_size)  # Pillow ≥ 10.1 with FreeType: scalable
    except (TypeError, ValueError, OSError):
        font = ImageFont.load_default()              # the fixed bitmap font
    probe = ImageDraw.Draw(Image.new("L", (1, 1)))
    boxes = [probe.textbbox((0, 0), line or " ", font=font) for line in lines]
    line_h = max(b[3] for b in boxes) + spacing
    width = max(b[2] for b in boxes) + 2 * padding
    height = line_h * len(lines) + 2 * padding
    mask = Image.new("L", (width, height), 0)
    draw = ImageDraw.Draw(mask)
    for i, line in enumerate(lines):
        draw.text((padding, padding + i * line_h), line, fill=255, font=font)
    text = np.asarray(mask, dtype=np.float32) / 255.0
    panel = 0.55
    alpha = panel + (1.0 - panel) * text                # text is opaque, the panel translucent
    rgb = text[..., None] * np.ones(3)                  # premultiplied: white·text over black
    return (np.dstack([rgb, alpha]) * 255.0 + 0.5).astype(np.uint8)


class Overlay:
    """A text panel in a corner of the window; `set_lines` re-renders only when text changes."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.program = shaders.program(ctx, "overlay.vert.glsl", "overlay.frag.glsl")
        self.vao = ctx.vertex_array(self.program, [])
        self.texture = None
        self._lines: list[str] | None = None

    def set_lines(self, lines: list[str]) -> None:
        if lines == self._lines:
            return
        self._lines = list(lines)
        img = text_image(lines)
        h, w = img.shape[:2]
        if self.texture is None or self.texture.size != (w, h):
            if self.texture is not None:
                self.texture.release()
            self.texture = self.ctx.texture((w, h), 4)
            self.texture.filter = (self.ctx.NEAREST, self.ctx.NEAREST)
        self.texture.write(np.ascontiguousarray(img).tobytes())

    def draw(self, viewport_size: tuple[int, int], margin: int = 8) -> None:
        """Draw the panel at the top-left corner, one texel per pixel."""
        if self.texture is None:
            return
        vw, vh = viewport_size
        tw, th = self.texture.size
        x0, y1 = -1.0 + 2.0 * margin / vw, 1.0 - 2.0 * margin / vh
        x1, y0 = x0 + 2.0 * tw / vw, y1 - 2.0 * th / vh
        ctx = self.ctx
        ctx.enable(ctx.BLEND)
        ctx.blend_func = ctx.ONE, ctx.ONE_MINUS_SRC_ALPHA
        self.texture.use(0)
        self.program["text"] = 0
        self.program["rect"] = (x0, y0, x1, y1)
        self.vao.render(ctx.TRIANGLE_STRIP, vertices=4)
        ctx.disable(ctx.BLEND)

    def release(self) -> None:
        """Release the vertex array and texture (the program is viewer.shaders' to keep)."""
        self.vao.release()
        if self.texture is not None:
            self.texture.release()
