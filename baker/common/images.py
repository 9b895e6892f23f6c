"""Image files through OpenImageIO: float EXR/HDR in, EXR/PNG out, always atomically.

Arrays are (H, W, C) with row 0 at the top of the image. EXR and HDR hold linear values;
PNG writers take values already encoded (0..1), as 8- or 16-bit.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

import numpy as np
import OpenImageIO as oiio

from .display import linear_to_srgb, luminance, luminance_statistic, scale_for_key
from .errors import UserError
from .safe_files import regular_file


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside `path` (same suffix); rename it over `path` on success.

    A failed or interrupted write leaves the previous file (or none), never a partial one; an
    OSError of the write (a full disk, a read-only folder) becomes a one-line UserError.
    """
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{path}: is a folder, expected a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    except OSError as exc:
        raise UserError(f"{path}: cannot write here ({exc.strerror})") from None
    os.close(fd)
    tmp = Path(tmp)
    try:
        try:
            yield tmp
            os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp makes 0600; outputs are ordinary files
            os.replace(tmp, path)
        except OSError as exc:
            raise write_error(path, exc) from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def check_writable(path: str | os.PathLike) -> None:
    """UserError unless a file can be created (and removed) where `path` will be written: call
    it before long work whose result goes there (os.access means nothing for root or /proc)."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{path}: is a folder, expected a file name")
    folder = nearest_folder(path)
    if not folder.is_dir():
        raise UserError(f"{path}: cannot create it, {folder} is not a folder")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=folder)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise UserError(f"{path}: cannot write in {folder} ({exc.strerror or exc})") from None


def nearest_folder(path: str | os.PathLike) -> Path:
    """The folder that holds `path`, or its nearest existing ancestor (a write creates the rest)."""
    folder = Path(os.path.abspath(path)).parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return folder


def write_error(path: str | os.PathLike, exc: OSError) -> UserError:
    """The one-line UserError for an OSError while writing `path`."""
    return UserError(f"{path}: cannot write ({exc.strerror or exc})")


def current_umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _error(geterror) -> str:
    """OIIO's error text; it quotes the file's bytes, which may not be UTF-8 (then the Python
    binding raises UnicodeDecodeError: the error itself is then unreadable)."""
    try:
        return geterror()
    except UnicodeDecodeError:
        return "a corrupt header"


def _first_line(text: str) -> str:
    """An OIIO error (often several lines: the plugin's, then the library's) as one line."""
    lines = [line.strip() for line in str(text).splitlines() if line.strip()]
    return lines[0][:200] if lines else ""


@contextlib.contextmanager
def _c_stderr_silenced():
    """Discard what C code writes to file descriptor 2 meanwhile (Python's sys.stderr is
    untouched when it is not fd 2, e.g. under pytest's capture)."""
    try:
        saved = os.dup(2)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def image_size(path: str | os.PathLike, follow: bool = True) -> tuple[int, int, int]:
    """(width, height, channels) that an image's header declares (PNG IHDR, EXR dataWindow, the
    HDR resolution line: OIIO's ImageInput spec), no pixel read; UserError as read_image."""
    path = Path(path)
    regular_file(path, follow=follow)
    with _c_stderr_silenced():
        inp = oiio.ImageInput.open(str(path))
        if inp is None:
            raise UserError(f"{path}: cannot read image ({_first_line(_error(oiio.geterror)) or 'unknown format'})")
        try:
            spec = inp.spec()
            return int(spec.width), int(spec.height) * max(int(spec.depth), 1), int(spec.nchannels)
        finally:
            inp.close()


def read_image(path: str | os.PathLike, follow: bool = True,
               max_values: int | None = None) -> tuple[np.ndarray, dict]:
    """Read any image OIIO knows as float32 (H, W, C); returns (pixels, header attributes).

    Header attributes include "channelnames" (tuple of str). Raises UserError when the file is
    missing, not a regular file (a named pipe, a device: never opened), a symbolic link unless
    `follow`, unreadable, or when its header declares more than `max_values` values
    (W × H × C: refused before the pixels are read).
    """
    path = Path(path)
    regular_file(path, follow=follow)
    with _c_stderr_silenced():      # libpng and friends print their own "libpng error: ..." lines
        inp = oiio.ImageInput.open(str(path))
        if inp is None:
            raise UserError(f"{path}: cannot read image ({_first_line(_error(oiio.geterror)) or 'unknown format'})")
        try:
            spec = inp.spec()
            values = spec.width * spec.height * max(spec.depth, 1) * spec.nchannels
            if max_values is not None and values > max_values:
                raise UserError(f"{path}: {spec.width}×{spec.height} with {spec.nchannels} channels, "
                                f"more than the {max_values} values expected here")
            pixels = inp.read_image(0, 0, 0, spec.nchannels, "float")
            if pixels is None:
                raise UserError(f"{path}: corrupt image ({_first_line(_error(inp.geterror)) or 'unreadable'})")
            try:
                attrs = {a.name: a.value for a in spec.extra_attribs}
                attrs["channelnames"] = tuple(spec.channelnames)
            except UnicodeDecodeError:     # names or values that are not UTF-8: a corrupt header
                raise UserError(f"{path}: corrupt image (its header is not UTF-8 text)") from None
        finally:
            inp.close()
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    return pixels, attrs


def write_exr(path: str | os.PathLike, pixels, channels: tuple[str, ...] | None = None,
              attributes: dict | None = None, half: bool = False) -> None:
    """Write float pixels as OpenEXR with named channels and string/number attributes.

    pixels: an (H, W) or (H, W, C) array, or a sequence of such arrays whose channels follow
    one another (e.g. (V, coverage, B)): these are interleaved a block of rows at a time, so
    no (H, W, C) copy of the whole image is made.  Same bytes either way.
    """
    if isinstance(pixels, (list, tuple)):
        planes = [np.asarray(p) for p in pixels]
        planes = [p[:, :, None] if p.ndim == 2 else p for p in planes]
        h, w = planes[0].shape[:2]
        if any(p.shape[:2] != (h, w) for p in planes):
            raise ValueError("every plane of an EXR must have the same height and width")
        c = sum(p.shape[2] for p in planes)
        step = max(1, EXR_BLOCK_VALUES // max(w * c, 1))

        def blocks():
            for y in range(0, h, step):
                yield y, np.concatenate([np.asarray(p[y:y + step], dtype=np.float32) for p in planes],
                                        axis=2)
        data = blocks
    else:
        data = np.ascontiguousarray(pixels, dtype=np.float32)
        if data.ndim == 2:
            data = data[:, :, None]
        h, w, c = data.shape
    spec = oiio.ImageSpec(w, h, c, "half" if half else "float")
    if channels is not None:
        spec.channelnames = tuple(channels)
    spec.attribute("compression", EXR_COMPRESSION)
    spec.attribute("DateTime", "")  # otherwise stamped with the time: same input, same bytes
    for key, value in (attributes or {}).items():
        spec.attribute(key, value if isinstance(value, (int, float)) else str(value))
    _write(path, spec, data)


EXR_BLOCK_VALUES = 1 << 21  # values interleaved at once from separate planes (a multiple of 16 rows
                            # is not needed: OpenEXR gathers whole zip blocks itself)


# zip at zlib level 1: 0.8× the time of the default level 6 for ~1.5 % more bytes (a 2048² ×
# 7-channel map: 0.77 s against 0.95 s); still plain ZIP_COMPRESSION to every reader
EXR_COMPRESSION = "zip:1"
PNG_COLOUR_TAGS = {"srgb": "sRGB", "linear": "linear"}
PNG_ZLIB_LEVEL = 1
PNG_FILTER_UP = 32          # libpng's PNG_FILTER_UP
PNG_BLOCK_VALUES = 1 << 21  # values converted at once (bounded temporaries)


def write_png(path: str | os.PathLike, pixels: np.ndarray, bits: int = 8, colour: str = "srgb",
              scale: float | None = None, offset: float | None = None) -> None:
    """Write encoded values in [0, 1] (H, W) or (H, W, C) as an 8- or 16-bit PNG.

    scale, offset: write pixels · scale + offset (in the pixels' own dtype, as that expression
    would be evaluated on the whole array) without a full-size copy, e.g. 0.5 · B + 0.5.

    `colour` is what the values are and how the file is tagged: "srgb" (sRGB-encoded previews,
    screenshots: sRGB, gAMA 0.45455 and cHRM chunks) or "linear" (data, e.g. AO or bent
    normals: a gAMA of 1.0 and no sRGB/cHRM chunk, so colour-managed tools decode 0.5 as 0.5).
    """
    if colour not in PNG_COLOUR_TAGS:
        raise ValueError(f"colour must be one of {sorted(PNG_COLOUR_TAGS)}, not {colour!r}")
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    h, w, c = pixels.shape
    fmt, dtype, top = ("uint16", np.uint16, 65535.0) if bits == 16 else ("uint8", np.uint8, 255.0)
    step = max(1, PNG_BLOCK_VALUES // max(w * c, 1))

    def blocks():                    # float64 as before, quantised a block of rows at a time:
        for y in range(0, h, step):  # no whole-image copy (the 4096² tangent map: 100 MB)
            block = pixels[y:y + step]
            if scale is not None:
                block = scale * block
            if offset is not None:
                block = block + offset
            block = np.clip(np.asarray(block, dtype=np.float64), 0.0, 1.0)
            block *= top
            yield y, np.round(block, out=block).astype(dtype)
    spec = oiio.ImageSpec(w, h, c, fmt)
    spec.attribute("oiio:ColorSpace", PNG_COLOUR_TAGS[colour])  # OIIO's PNG writer: chunks from it
    # speed over the last few per cent of size: zlib level 1 and the "up" row filter
    # write a 4096² map several times faster than the defaults (6, adaptive) at about the same size
    spec.attribute("png:compressionLevel", PNG_ZLIB_LEVEL)
    spec.attribute("png:filter", PNG_FILTER_UP)
    _write(path, spec, blocks)


def _write(path: str | os.PathLike, spec: "oiio.ImageSpec", data) -> None:
    """Write `data`, an array of the whole image or a callable yielding (first row, block of
    rows) in order, atomically."""
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise UserError(f"{path}: cannot write this image format ({oiio.geterror().strip()})")
        try:
            if not out.open(str(tmp), spec):
                raise UserError(f"{path}: write failed ({out.geterror().strip()})")
            if callable(data):
                for y, block in data():
                    if not out.write_scanlines(y, y + len(block), 0, np.ascontiguousarray(block)):
                        raise UserError(f"{path}: write failed ({out.geterror().strip()})")
            elif not out.write_image(data):
                raise UserError(f"{path}: write failed ({out.geterror().strip()})")
        finally:
            out.close()


def srgb_preview(rgb: np.ndarray, mask: np.ndarray | None = None, exposure: float | None = None) -> np.ndarray:
    """sRGB-encoded [0, 1] preview of linear RGB for PNG files beside EXRs: rgb · 2^exposure,
    clipped; exposure None = auto (the 99th percentile of the positive Rec. 709 luminance over
    `mask` maps to 0.9).  The rules (luminance, key, sRGB) are baker.common.display's."""
    rgb = np.asarray(rgb, dtype=np.float64)
    if exposure is None:
        scale = scale_for_key(luminance_statistic(luminance(rgb), 99, mask, positive_only=True), 0.9)
    else:
        scale = 2.0 ** float(exposure)
    return linear_to_srgb(rgb * scale)
