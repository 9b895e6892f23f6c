"""Pictures for `vismap figures`: the figures' exposure rule, labelled grids (PIL), GIFs,
colour maps.

Everything here takes numpy arrays or PIL images and knows nothing of bakes or GL: the
figure pipeline (viewer.figures) renders and measures, this module lays out and writes.
Tone maps and the sRGB encoding are baker.common.display's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from baker.common.display import exposure_for_key, luminance, luminance_statistic, to_uint8
from baker.common.images import atomic_path

BACKGROUND = (255, 255, 255)
INK = (20, 20, 20)
MUTED = (90, 90, 90)
EMPTY = (40, 40, 40)           # texels without surface in texture-space pictures of radiance
EMPTY_LIGHT = (214, 226, 240)  # … and in pictures of data (grey maps, heat maps)


_FONTS: dict = {}
UNICODE_FONT = "DejaVuSans.ttf"   # has every glyph the captions use; PIL finds it in the system fonts
_ASCII = {"—": "-", "–": "-", "⁴": "^4", "²": "^2", "∫": "int ", "ρ": "rho", "π": "pi", "·": "*", "≤": "<=",
          "≈": "~", "×": "x", "ξ": "xi", "√": "sqrt", "₁": "1", "₂": "2", "θ": "theta", "ω": "w",
          "α": "alpha", "Σ": "sum ", "−": "-", "′": "'"}


def font(size: int):
    """DejaVu Sans at `size` px where installed, else PIL's default font (then `clean` text)."""
    from PIL import ImageFont

    if size not in _FONTS:
        try:
            _FONTS[size] = ImageFont.truetype(UNICODE_FONT, size)
        except OSError:
            try:
                _FONTS[size] = ImageFont.load_default(size=size)
            except TypeError:  # Pillow < 10.1: a fixed bitmap font
                _FONTS[size] = ImageFont.load_default()
    return _FONTS[size]


def clean(text: str, f=None) -> str:
    """`text` as the font can draw it: ASCII stand-ins for symbols when DejaVu is missing."""
    f = f if f is not None else font(12)
    if "DejaVu" in str(getattr(f, "path", "")):
        return text
    return "".join(_ASCII.get(ch, ch) for ch in text)


# --- exposure and data pictures ---------------------------------------------------------------

def key_exposure(rgb: np.ndarray, mask: np.ndarray | None = None, key: float = 0.25) -> float:
    """The figures' exposure rule (baker.common.display's key rule): the EV that maps the median of
    the positive luminance of linear RGB (over mask) to `key` before the tone map."""
    lum = luminance(np.asarray(rgb, dtype=np.float64)[..., :3])
    return exposure_for_key(luminance_statistic(lum, "median", mask, positive_only=True), key)


def grey(values: np.ndarray, lo: float = 0.0, hi: float = 1.0) -> np.ndarray:
    """(H, W) values mapped linearly from [lo, hi] to 8-bit grey (no sRGB curve: data, not light)."""
    return to_uint8((np.asarray(values, dtype=np.float64) - lo) / (hi - lo))


def masked(image: np.ndarray, mask: np.ndarray, colour=EMPTY) -> np.ndarray:
    """image (H, W[, 3]) uint8 with texels outside mask set to `colour`."""
    out = np.array(image, copy=True)
    if out.ndim == 2:
        out = np.repeat(out[..., None], 3, axis=2)
    out[~mask] = colour
    return out


# Viridis at 9 stops (matplotlib's values), interpolated linearly.
_VIRIDIS = np.array([
    [68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
    [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]], dtype=np.float64)


def viridis(t: np.ndarray) -> np.ndarray:
    """(…,) values in [0, 1] → (…, 3) uint8 viridis colours."""
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0) * (len(_VIRIDIS) - 1)
    i = np.minimum(np.floor(t).astype(int), len(_VIRIDIS) - 2)
    f = (t - i)[..., None]
    return np.round(_VIRIDIS[i] * (1 - f) + _VIRIDIS[i + 1] * f).astype(np.uint8)


def colour_bar(width: int, height: int, lo: float, hi: float, label: str, ticks=None):
    """A horizontal viridis bar with tick labels underneath, as a PIL image."""
    from PIL import Image, ImageDraw

    bar = np.repeat(viridis(np.linspace(0, 1, width))[None], height, axis=0)
    f = font(12)
    img = Image.new("RGB", (width + 40, height + 38), BACKGROUND)
    img.paste(Image.fromarray(bar), (20, 0))
    draw = ImageDraw.Draw(img)
    ticks = ticks if ticks is not None else np.linspace(lo, hi, 5)
    for t in ticks:
        x = 20 + (t - lo) / (hi - lo) * (width - 1)
        draw.line([(x, height), (x, height + 4)], fill=INK)
        text = f"{t:g}"
        draw.text((x - draw.textlength(text, font=f) / 2, height + 5), text, fill=INK, font=f)
    label = clean(label, f)
    draw.text((20 + width / 2 - draw.textlength(label, font=f) / 2, height + 21), label, fill=INK, font=f)
    return img


def pil(image):
    """A PIL image from a PIL image or an (H, W[, 3]) uint8 array."""
    from PIL import Image

    if isinstance(image, Image.Image):
        return image.convert("RGB")
    a = np.asarray(image)
    if a.dtype != np.uint8:
        a = to_uint8(a)
    return Image.fromarray(a if a.ndim == 3 else a, mode=None).convert("RGB")


def fit(image, width: int | None = None, height: int | None = None, nearest: bool = False):
    """Resize keeping the aspect ratio to the given width or height (LANCZOS, or NEAREST)."""
    from PIL import Image

    img = pil(image)
    w, h = img.size
    if width is not None and height is not None:
        size = (width, height)
    elif width is not None:
        size = (width, max(1, round(h * width / w)))
    elif height is not None:
        size = (max(1, round(w * height / h)), height)
    else:
        return img
    if size == img.size:
        return img
    return img.resize(size, Image.NEAREST if nearest else Image.LANCZOS)


# --- labelled grids -------------------------------------------------------------------------

@dataclass
class Cell:
    """One picture of a grid and the lines printed under it."""

    image: object
    caption: str = ""


def grid(rows: list[list[Cell | None]], title: str, col_labels=None, row_labels=None,
         notes: list[str] | None = None, gap: int = 8, margin: int = 12, title_size: int = 18,
         label_size: int = 14, caption_size: int = 12):
    """Lay out rows of cells on a white canvas: title, column headers, row labels, captions,
    footnotes.  Cells of a column are centred in the column's widest cell."""
    from PIL import Image, ImageDraw

    f_title, f_label, f_cap = font(title_size), font(label_size), font(caption_size)
    title = clean(title or "", f_title)
    col_labels = [clean(c, f_label) for c in col_labels] if col_labels else col_labels
    row_labels = [clean(c or "", f_label) for c in row_labels] if row_labels else row_labels
    notes = [clean(n, f_cap) for n in notes or []]
    probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    n_cols = max(len(r) for r in rows)
    imgs = [[pil(c.image) if c is not None else None for c in r] + [None] * (n_cols - len(r)) for r in rows]
    caps = [[(clean(c.caption, f_cap) if c is not None else "") for c in r] + [""] * (n_cols - len(r)) for r in rows]
    col_w = [max((im.size[0] for im in (row[j] for row in imgs) if im is not None), default=0)
             for j in range(n_cols)]
    cap_lines = [max((len(c.splitlines()) for c in row if c), default=0) for row in caps]
    line_h = caption_size + 4
    row_h = [max((im.size[1] for im in row if im is not None), default=0) + cap_lines[i] * line_h
             for i, row in enumerate(imgs)]
    label_w = 0
    if row_labels:
        label_w = max(max(probe.textlength(line, font=f_label) for line in lab.splitlines())
                      for lab in row_labels if lab) + gap if any(row_labels) else 0
        label_w = int(math.ceil(label_w))
    head_h = (label_size + 8) * max((len(c.splitlines()) for c in col_labels), default=1) if col_labels else 0
    title_h = title_size + 10 if title else 0
    wrapped_notes = []
    width = int(margin * 2 + label_w + sum(col_w) + gap * (n_cols - 1))
    if title:
        width = max(width, int(math.ceil(probe.textlength(title, font=f_title))) + 2 * margin)
    for note in notes or []:
        wrapped_notes += _wrap(probe, note, f_cap, width - 2 * margin)
    height = int(margin * 2 + title_h + head_h + sum(row_h) + gap * (len(rows) - 1)
                 + (len(wrapped_notes) * line_h + gap if wrapped_notes else 0))
    canvas = Image.new("RGB", (width, height), BACKGROUND)
    draw = ImageDraw.Draw(canvas)
    y = margin
    if title:
        draw.text((margin, y), title, fill=INK, font=f_title)
        y += title_h
    content_w = int(margin * 2 + label_w + sum(col_w) + gap * (n_cols - 1))
    x_off = (width - content_w) // 2           # a title wider than the cells: centre the cells
    xs = [x_off + margin + label_w + sum(col_w[:j]) + gap * j for j in range(n_cols)]
    if col_labels:
        for j, text in enumerate(col_labels):
            for k, line in enumerate(text.splitlines()):
                tw = probe.textlength(line, font=f_label)
                draw.text((xs[j] + (col_w[j] - tw) / 2, y + k * (label_size + 6)), line, fill=INK, font=f_label)
        y += head_h
    for i, row in enumerate(imgs):
        img_h = row_h[i] - cap_lines[i] * line_h
        if row_labels and row_labels[i]:
            lines = row_labels[i].splitlines()
            ty = y + img_h / 2 - len(lines) * (label_size + 4) / 2
            for k, line in enumerate(lines):
                draw.text((margin, ty + k * (label_size + 4)), line, fill=INK, font=f_label)
        for j, im in enumerate(row):
            if im is None:
                continue
            x = xs[j] + (col_w[j] - im.size[0]) // 2
            canvas.paste(im, (x, int(y + (img_h - im.size[1]) / 2)))
            for k, line in enumerate(caps[i][j].splitlines()):
                tw = probe.textlength(line, font=f_cap)
                draw.text((xs[j] + (col_w[j] - tw) / 2, y + img_h + 2 + k * line_h), line,
                          fill=MUTED, font=f_cap)
        y += row_h[i] + gap
    for k, line in enumerate(wrapped_notes):
        draw.text((margin, y + k * line_h), line, fill=MUTED, font=f_cap)
    return canvas


def titled(image, title: str, size: int = 18, margin: int = 12):
    """A PIL image with a title line above it, at the left."""
    from PIL import Image, ImageDraw

    img = pil(image)
    f = font(size)
    title = clean(title, f)
    tw = int(math.ceil(ImageDraw.Draw(img).textlength(title, font=f)))
    w = max(img.size[0], tw + 2 * margin)
    canvas = Image.new("RGB", (w, img.size[1] + size + 10 + margin), BACKGROUND)
    ImageDraw.Draw(canvas).text((margin, margin), title, fill=INK, font=f)
    canvas.paste(img, ((w - img.size[0]) // 2, size + 10 + margin))
    return canvas


def _wrap(draw, text: str, f, width: float) -> list[str]:
    out, line = [], ""
    for word in text.split():
        trial = f"{line} {word}".strip()
        if line and draw.textlength(trial, font=f) > width:
            out.append(line)
            line = word
        else:
            line = trial
    return out + ([line] if line else [])


# --- files ------------------------------------------------------------------------------------

def save_png(image, path: Path, colours: int | None = None) -> Path:
    """Write a PIL image (or uint8 array) as an optimised PNG, atomically; `colours`: quantise
    to a palette of that many colours first (for flat diagrams)."""
    img = pil(image)
    if colours:
        img = img.quantize(colours, dither=0)
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG", optimize=True)
    return Path(path)


def save_gif(frames: list[np.ndarray], path: Path, fps: float = 15.0, colours: int = 128) -> Path:
    """An animated GIF with one palette for all frames (from a sample of them), atomically."""
    from PIL import Image

    pics = [pil(f) for f in frames]
    w, h = pics[0].size
    step = max(1, len(pics) // 6)
    sample = pics[::step]
    strip = Image.new("RGB", (w, h * len(sample)))
    for k, p in enumerate(sample):
        strip.paste(p, (0, k * h))
    palette = strip.quantize(colours, method=Image.Quantize.MEDIANCUT, dither=0)
    quantised = [p.quantize(palette=palette, dither=Image.Dither.FLOYDSTEINBERG) for p in pics]
    with atomic_path(path) as tmp:
        quantised[0].save(tmp, format="GIF", save_all=True, append_images=quantised[1:],
                          duration=int(round(1000.0 / fps)), loop=0, optimize=True, disposal=1)
    return Path(path)
