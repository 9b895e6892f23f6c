"""Files read from folders anyone may have written into (a bundle, a cache, a checkpoint):
regular files only, symbolic links not followed, every read bounded.

A named pipe would block an open or a read forever, a device (/dev/zero) would be read for
gigabytes, a link would lead a read, a lock or a delete to a file the user never named.  So:

- `regular_file(path)`: its lstat, UserError unless it is a regular file (nothing is opened);
- `open_regular(path, max_bytes)`: the file opened for reading without following a link and
  without blocking (O_NOFOLLOW | O_NONBLOCK), checked again through its descriptor, at most
  `max_bytes` long; `create=True` opens it read-write, created when missing, never truncated
  (a lock file);
- `read_bytes(path, max_bytes)`: its bytes;
- `load_npz(path, max_bytes)`: the arrays of an .npz, the sizes its zip directory declares
  checked before anything is decompressed (no deflate bomb), no pickles;
- `real_folder(path)`: UserError unless `path` is a folder itself (not a link to one);
- `check_outputs(outputs, inputs)`: UserError when an output is an input (resolved paths,
  links followed; the same file under two names) or lies in a vismap bundle (`bundle_around`:
  a folder holding bake.json and visibility.exr), before anything is written.

`follow=True` follows a link the user named themselves (an input file given on the command
line).  Every refusal is a one-line UserError naming the path and what it is.
"""

from __future__ import annotations

import os
import stat
from typing import BinaryIO

import numpy as np

from .errors import UserError

_KINDS = ((stat.S_ISLNK, "a symbolic link (vismap does not follow links here)"),
          (stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe"), (stat.S_ISSOCK, "a socket"),
          (stat.S_ISCHR, "a device"), (stat.S_ISBLK, "a device"))


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def _check(path, st: os.stat_result, max_bytes: int | None) -> os.stat_result:
    if not stat.S_ISREG(st.st_mode):
        raise UserError(f"{path}: not a regular file, it is {_kind(st.st_mode)}")
    if max_bytes is not None and st.st_size > max_bytes:
        raise UserError(f"{path}: {st.st_size} bytes, more than the {max_bytes} this file can hold")
    return st


def regular_file(path: str | os.PathLike, max_bytes: int | None = None,
                 follow: bool = False) -> os.stat_result:
    """The (l)stat of `path`; UserError when it is missing, not a regular file (a link, unless
    `follow`) or longer than `max_bytes`.  Opens nothing."""
    try:
        st = os.stat(path, follow_symlinks=follow)
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    return _check(path, st, max_bytes)


def open_regular(path: str | os.PathLike, max_bytes: int | None = None, follow: bool = False,
                 create: bool = False) -> BinaryIO:
    """`path` opened as a binary file object: for reading, or read-write and created when
    missing with `create` (never truncated).  UserError as `regular_file`; the check is made
    before the open (a pipe or device is never opened) and again on the descriptor."""
    if not create or os.path.lexists(path):
        regular_file(path, max_bytes, follow)
    flags = (os.O_RDWR | os.O_CREAT if create else os.O_RDONLY) | os.O_NONBLOCK \
        | (0 if follow else os.O_NOFOLLOW)
    try:
        fd = os.open(path, flags, 0o666)
    except OSError as exc:
        raise UserError(f"{path}: cannot open it ({exc.strerror or exc})") from None
    try:
        _check(path, os.fstat(fd), max_bytes)   # replaced between the stat and the open
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "r+b" if create else "rb")


def read_at_most(fh: BinaryIO, limit: int) -> bytes:
    """Up to `limit` bytes of `fh` (limit + 1 when there are more), in 1 MiB chunks: a read of
    `limit` bytes at once would allocate all of them first, however short the file (and a /proc
    file says 0 bytes whatever it holds)."""
    chunks, size = [], 0
    while size <= limit:
        chunk = fh.read(min(1 << 20, limit + 1 - size))
        if not chunk:
            break
        chunks.append(chunk)
        size += len(chunk)
    return b"".join(chunks)


def read_bytes(path: str | os.PathLike, max_bytes: int, follow: bool = False) -> bytes:
    """The bytes of regular file `path`, at most `max_bytes` of them (UserError otherwise)."""
    with open_regular(path, max_bytes, follow) as fh:
        data = read_at_most(fh, max_bytes)
    if len(data) > max_bytes:                   # grew since it was checked
        raise UserError(f"{path}: more than the {max_bytes} bytes this file can hold")
    return data


def real_folder(path: str | os.PathLike) -> None:
    """UserError unless `path` is a folder itself, not a link to one (nor missing)."""
    try:
        st = os.lstat(path)
    except OSError as exc:
        raise UserError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if not stat.S_ISDIR(st.st_mode):
        raise UserError(f"{path}: not a folder, it is {_kind(st.st_mode)}")


def load_npz(path: str | os.PathLike, max_bytes: int) -> dict[str, np.ndarray]:
    """Every array of the .npz at `path`, allow_pickle off.  UserError unless it is a regular
    file (lstat: a pipe or a link is never opened) of at most `max_bytes`, whose members
    declare (in the zip's directory, read before anything is decompressed) at most
    `max_bytes` in all: a deflate bomb is refused at once, and zipfile decompresses no member
    past its declared size."""
    regular_file(path, max_bytes)
    try:
        with np.load(path, allow_pickle=False) as npz:
            if sum(m.file_size for m in npz.zip.infolist()) > max_bytes:
                raise UserError(f"{path}: its arrays declare more than the {max_bytes} bytes "
                                "this file can hold")
            return {name: npz[name] for name in npz.files}
    except UserError:
        raise
    except Exception as exc:    # not a zip (AttributeError: an .npy), cut short, bad headers
        raise UserError(f"{path}: not a readable .npz ({type(exc).__name__})") from None


BUNDLE_MARKERS = ("bake.json", "visibility.exr")   # what makes a folder a vismap bundle


def is_bundle(folder: str | os.PathLike) -> bool:
    """Whether `folder` is a vismap bundle (holds bake.json and visibility.exr; links not followed)."""
    return all(os.path.isfile(os.path.join(folder, name)) for name in BUNDLE_MARKERS) \
        and not os.path.islink(folder)


def bundle_around(path: str | os.PathLike) -> str | None:
    """The vismap bundle that resolved `path` is, or lies in (its nearest one), else None."""
    here = os.path.realpath(path)
    while True:
        if os.path.isdir(here) and is_bundle(here):
            return here
        parent = os.path.dirname(here)
        if parent == here:
            return None
        here = parent


def _same(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)              # a hard link: one file under two names
    except OSError:
        return False


def check_outputs(outputs, inputs=(), what: str = "output", folder: bool = False) -> None:
    """UserError (one line) when a file a verb will write is one it reads, or lies in a vismap
    bundle (a bundle's own files are the bake's; shade keeps its results in `shaded/` itself).
    `outputs`, `inputs`: paths (missing ones are compared by their resolved names); `folder`:
    the outputs are bundles, replaced whole, so each may be one but not lie in one."""
    inputs = [i for i in inputs if i is not None]
    for out in outputs:
        for given in inputs:
            if _same(out, given):
                raise UserError(f"{out}: the {what} would overwrite the input {given}; "
                                "name another file")
        bundle = bundle_around(os.path.dirname(os.path.realpath(out)) if folder else out)
        if bundle is not None:
            raise UserError(f"{out}: the {what} would be written in the vismap bundle {bundle}, "
                            "whose files are the bake's; write it outside the bundle")
