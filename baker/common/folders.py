"""Folders written whole (a bundle): built in a locked temporary folder beside the target,
then swapped in, so that a reader or an interrupted run sees the old folder or the new one.

- `temp_folder(target)`: `.NAME.tmp-XXXX` beside it, flock-ed (baker.common.locks) while
  it is written, removed on the way out, whatever happens.
- `swap_in(new, target)`: one atomic exchange (Linux renameat2 RENAME_EXCHANGE); where that
  is missing, two renames with the old folder kept as `.NAME.old-XXXX` in between, which
  `recover(target)` puts back if the process died there.
- `remove_stale(target)`: temporary folders of dead writers (lock free, a while old) go.
- `probe_writable(target)`: create and remove a folder where the target will be written,
  before any work is done (os.access means nothing for root, or for /proc).

No symbolic link is followed to a lock or a delete: the locks are taken with O_NOFOLLOW
(baker.common.locks), and links named like these folders are left alone.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import glob
import hashlib
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Iterator

from .errors import UserError
from .images import current_umask, nearest_folder, write_error
from .locks import try_lock, unlock
from .safe_files import open_regular

STALE_AFTER_S = 10.0   # an unlocked temporary folder this old has no writer (it locks at once)


def _temp_prefix(target: Path) -> str:
    return f".{target.name}.tmp-"


def _old_prefix(target: Path) -> str:
    return f".{target.name}.old-"


def probe_writable(target: Path) -> None:
    """UserError unless a folder can be created (and removed) where `target` will be written."""
    target = Path(target)
    parent = nearest_folder(target)
    if not parent.is_dir():
        raise UserError(f"{target}: cannot create it, {parent} is not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=_temp_prefix(target), dir=parent))
    except OSError as exc:
        raise UserError(f"{target}: cannot write in {parent} ({exc.strerror or exc})") from None


@contextlib.contextmanager
def temp_folder(target: Path) -> Iterator[Path]:
    """A locked, empty temporary folder beside `target` (ordinary permissions); removed on exit
    (after `swap_in`, it holds the previous folder)."""
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with locked_temp_dir(_temp_prefix(target), target.parent) as tmp:
            os.chmod(tmp, 0o777 & ~current_umask())  # mkdtemp makes 0700; a bundle is an ordinary folder
            yield tmp
    except OSError as exc:
        raise write_error(target, exc) from None


@contextlib.contextmanager
def locked_temp_dir(prefix: str, parent: str | os.PathLike | None = None) -> Iterator[Path]:
    """mkdtemp(prefix, parent) holding its flock until it is removed on exit, whatever happens;
    `remove_stale_in` removes those a dead process left."""
    tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    fd = None
    try:
        fd = try_lock(tmp)
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if fd is not None:
            unlock(fd)


def remove_stale(target: Path) -> list[Path]:
    """Remove the temporary folders beside `target` whose writer is gone; see `remove_stale_in`."""
    target = Path(target)
    return remove_stale_in(target.parent, _temp_prefix(target))


def remove_stale_in(parent: str | os.PathLike, prefix: str) -> list[Path]:
    """Remove the folders `parent/prefix*` whose writer is gone (their lock can be taken and
    they are older than STALE_AFTER_S); a live one is never touched.  Returns those removed."""
    removed = []
    try:
        candidates = sorted(Path(parent).glob(glob.escape(prefix) + "*"))
    except OSError:
        return removed
    for folder in candidates:
        try:
            if not folder.is_dir() or folder.is_symlink() \
                    or time.time() - folder.lstat().st_mtime < STALE_AFTER_S:
                continue
            fd = try_lock(folder)
        except OSError:
            continue
        if fd is None:
            continue
        try:
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
        finally:
            unlock(fd)
    return removed


def recover(target: Path) -> Path | None:
    """After a run that died between the two renames of `swap_in`'s fallback: put the old
    folder back when `target` is missing (returns it); remove leftovers when it is there."""
    target = Path(target)
    try:
        olds = sorted(target.parent.glob(glob.escape(_old_prefix(target)) + "*"),
                      key=lambda p: p.lstat().st_mtime)
    except OSError:
        return None
    olds = [p for p in olds if p.is_dir() and not p.is_symlink()]
    restored = None
    if olds and not os.path.lexists(target):
        try:
            os.rename(olds.pop(), target)
            restored = target
        except OSError as exc:
            raise UserError(f"{target}: cannot restore the previous folder from an interrupted "
                            f"replace ({exc.strerror})") from None
    if os.path.lexists(target):
        for old in olds:
            shutil.rmtree(old, ignore_errors=True)
    return restored


def swap_in(new: Path, target: Path) -> None:
    """Put folder `new` at `target`; the previous `target`, if any, ends up at `new`."""
    new, target = Path(new), Path(target)
    if not os.path.lexists(target):
        os.rename(new, target)
    elif not _exchange(new, target):
        old = _move_aside(target)
        try:
            os.rename(new, target)
        except BaseException:
            os.rename(old, target)
            raise
        os.rename(old, new)


def _move_aside(target: Path) -> Path:
    """Rename `target` to a fresh `.NAME.old-XXXX` beside it (what `recover` looks for)."""
    old = Path(tempfile.mkdtemp(prefix=_old_prefix(target), dir=target.parent))
    os.rmdir(old)
    os.rename(target, old)
    return old


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (renameat2); False where the system cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint)
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def sha256_file(path: str | os.PathLike, follow: bool = True) -> str:
    """Hex SHA-256 of a regular file's bytes (a named pipe or a device: a one-line UserError,
    never a read that blocks or never ends; a link followed only with `follow`)."""
    digest = hashlib.sha256()
    with open_regular(path, follow=follow) as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()
