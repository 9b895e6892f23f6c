"""A glTF texture image decoded for the viewer, bounded by its declared size.

The image's header (PNG IHDR, JPEG SOF: PIL's Image.open reads only that) gives its width ×
height before any pixel is decoded.  A texture over MAX_DECODE_PIXELS (8,192²: 256 MB of RGBA
bytes) is refused in one line, except a JPEG, which libjpeg decodes at 1/2, 1/4 or 1/8 scale
(PIL's draft) to fit; a base colour decoded for the viewer wider or taller than MAX_SIDE
(4,096, what it draws) is box-averaged down by a power of 2 in linear light, in bands of rows, so that no float copy
of the full image exists (RGBA float32 at 4,096² is 256 MB); what the bake looks up (cut-outs'
alpha, normal maps) keeps its full size.  PIL's own bomb check (a warning
from 89 M pixels, an error from 179 M) is replaced by these bounds.  docs/command-line.md, "view".
"""

from __future__ import annotations

import io

import numpy as np

from ..common.display import srgb_to_linear
from ..common.errors import UserError

MAX_DECODE_PIXELS = 8192 * 8192        # declared pixels decoded at all (a JPEG: after its draft)
MAX_SIDE = 4096                        # what the viewer keeps of a texture's width and height


def decode_texture(data: bytes, where: str, srgb: bool = True,
                   reduce: bool = True) -> np.ndarray | None:
    """(H, W, 4) float32 RGBA (row 0 at the top) of an encoded image, RGB decoded from sRGB to
    linear (srgb=False: as stored, a normal map's data), at most MAX_SIDE a side (reduce=False:
    its full size, for the bake's lookups); None when PIL cannot read it; UserError when it
    declares more than MAX_DECODE_PIXELS and cannot be decoded smaller."""
    from PIL import Image, UnidentifiedImageError

    saved = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None          # the bounds below, from the declared size, instead
    try:
        with Image.open(io.BytesIO(data)) as im:
            w, h = im.size
            if w * h > MAX_DECODE_PIXELS and im.format == "JPEG":
                im.draft("RGB", (max(1, w // 8), max(1, h // 8)) if w * h > 16 * MAX_DECODE_PIXELS
                         else (-(-w // 4), -(-h // 4)) if w * h > 4 * MAX_DECODE_PIXELS
                         else (-(-w // 2), -(-h // 2)))
            dw, dh = im.size
            if dw * dh > MAX_DECODE_PIXELS:
                raise UserError(f"{where}: declares {w:,}×{h:,} pixels ({w * h * 4 / 1e6:,.0f} MB "
                                f"to decode), more than the viewer decodes ({MAX_DECODE_PIXELS:,} "
                                f"pixels, 8,192²); downscale it to at most {MAX_SIDE:,}²")
            rgba = np.asarray(im.convert("RGBA"))
    except (UnidentifiedImageError, OSError, TypeError, ValueError, Image.DecompressionBombError):
        return None
    finally:
        Image.MAX_IMAGE_PIXELS = saved
    return _linear_reduced(rgba, srgb, MAX_SIDE if reduce else None)


def _linear_reduced(rgba: np.ndarray, srgb: bool, side: int | None) -> np.ndarray:
    """uint8 RGBA → float32 (RGB from sRGB to linear when `srgb`), box-averaged by the power of
    2 that brings the longer side to at most `side` (edge rows and columns that do not fill a
    box dropped, as the renderer's halving does), a band of rows at a time."""
    h, w = rgba.shape[:2]
    f = 1
    while side is not None and max(h, w) // f > side:
        f *= 2
    if f == 1:
        out = rgba.astype(np.float32) / 255.0
        if srgb:
            out[..., :3] = srgb_to_linear(out[..., :3])
        return out
    oh, ow = h // f, w // f
    out = np.empty((oh, ow, 4), np.float32)
    band = max(1, (1 << 22) // max(ow * f * f, 1))      # output rows per band (~16 M values)
    for r in range(0, oh, band):
        rows = rgba[r * f:min(r + band, oh) * f, :ow * f].astype(np.float32) / 255.0
        if srgb:
            rows[..., :3] = srgb_to_linear(rows[..., :3])
        out[r:r + len(rows) // f] = rows.reshape(len(rows) // f, f, ow, f, 4).mean(axis=(1, 3))
    return out
