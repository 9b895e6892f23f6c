"""Finished tiles kept on disk, so that an interrupted bake goes on from them (baker.rays.tiles).

`.NAME.partial/` beside the bundle NAME (`checkpoint_folder`) holds `key.json` and one
`tile-NNNNNN.npz` per finished tile, each written atomically (baker.common.images.atomic_path: a file
is whole or absent, whatever interrupts it, Ctrl-C or SIGTERM included), under the key of
everything the tiles' results depend on (baker.rays.tiles.TileJob.key: the mesh, the covered texels,
the ray settings, the tile layout, the code).  The folder is flock-ed (baker.common.locks)
while a bake uses it.

* The next bake of the same output with the same key reads the tiles back and traces only the
  others.  Resuming is automatic: a tile read back is the tile traced again, bit for bit, so
  there is nothing for the user to choose (`vismap bake --no-resume` discards them instead).
* Another key or an unreadable key file (not JSON, nested too deeply, not a regular file):
  one line, the folder is emptied of this module's files, every tile traced.  A tile file that
  is not exactly a tile of this key (cut short, other shape, values out of range, larger than
  a tile can be, not a regular file): one line for all of them, those tiles traced again.
* Another live bake holding the lock: one line, this bake keeps no tiles and leaves it alone.
* A `.NAME.partial` that is not a folder itself (a link to one): one line, this bake keeps no
  tiles and leaves it, and what it leads to, alone.
* A write that fails (full disk): one line, the bake goes on without a checkpoint.
* A finished bake removes the folder.
* Only this module's own files are ever deleted (`key.json`, `tile-NNNNNN.npz` and the
  temporary files of their writes), never followed through a link; anything else in the
  folder is left where it is (and the folder with it).  Files are read without following
  links, only when regular, and bounded by what a tile or a key can hold
  (baker.common.safe_files): a named pipe never blocks a bake.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from ..common.errors import UserError
from ..common.images import atomic_path
from ..common.locks import try_lock, unlock
from ..common.sh import TRANSFER_COEFFICIENTS
from ..common.safe_files import load_npz, read_bytes, real_folder
from .visibility import PointVisibility

_TILE_NAME = re.compile(r"tile-(\d{6})\.npz")
_KEY_NAME = "key.json"
# what this module writes: the key, the tiles, and atomic_path's temporaries of either
_OWN_NAME = re.compile(r"key\.json|tile-\d{6}\.npz|\.(?:key|tile-\d{6})\.[A-Za-z0-9_]{8}\.(?:json|npz)")
MAX_KEY_BYTES = 1 << 16           # key.json: a hash and three numbers


def checkpoint_folder(out: str | os.PathLike) -> Path:
    """Where the finished tiles of a bake into bundle `out` are kept: `.NAME.partial/` beside it."""
    out = Path(out)
    return out.parent / f".{out.name}.partial"


class Checkpoint:
    """Finished tiles of one bake on disk (see the module docstring).  `open` takes the
    folder's lock; a checkpoint that cannot be written turns itself off (one line) and the bake
    goes on without it."""

    def __init__(self, folder: str | os.PathLike, report: Callable[[str], None] = lambda line: None):
        self.folder = Path(folder)
        self.report = report
        self.active = False
        self._fd: int | None = None
        self._key = ""
        self.kept = 0

    # -- lifetime --------------------------------------------------------------------------
    def open(self) -> bool:
        """Create and lock the folder; False (and a line) when another bake holds it or it
        cannot be made."""
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            real_folder(self.folder)         # a link: neither followed nor removed
            fd = try_lock(self.folder)
        except UserError as exc:
            self.report(f"checkpoint {exc}; this bake keeps no finished tiles and leaves it alone")
            return False
        except OSError as exc:
            self.report(f"checkpoint {self.folder}: cannot create it ({exc.strerror or exc}); "
                        "this bake keeps no finished tiles")
            return False
        if fd is None:
            self.report(f"checkpoint {self.folder}: another bake of this output is using it; "
                        "this one keeps no finished tiles")
            return False
        self._fd, self.active = fd, True
        return True

    def close(self) -> None:
        if self._fd is not None:
            unlock(self._fd)
            self._fd = None
        self.active = False

    def remove(self) -> None:
        """After a finished bake: the folder goes (unless another bake holds it, or it holds
        files this module did not write: then only its own go)."""
        if not self.active:
            if not self.folder.is_dir() or self.folder.is_symlink():
                return
            report, self.report = self.report, lambda line: None
            try:
                if not self.open():
                    return
            finally:
                self.report = report
        with contextlib.suppress(OSError):
            self._clear(os.listdir(self.folder))
            os.rmdir(self.folder)           # fails, and stays, while anything else is in it
        self.close()

    def __enter__(self) -> "Checkpoint":
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- contents --------------------------------------------------------------------------
    def load(self, job, vis: np.ndarray, bent: np.ndarray, rays: np.ndarray,
             transfer: np.ndarray | None = None) -> set[int]:
        """Fill the tiles kept under job's key into vis, bent, rays (and transfer, for a bake
        with it); returns their indices.
        This module's other files in the folder (another key, corrupt tiles) are removed, with
        one line."""
        if not self.active:
            return set()
        self._key = job.key
        key_file = self.folder / _KEY_NAME
        names = sorted(p.name for p in self.folder.iterdir())
        tiles = [n for n in names if _TILE_NAME.fullmatch(n)]
        try:
            stored = (json.loads(read_bytes(key_file, MAX_KEY_BYTES))["key"]
                      if os.path.lexists(key_file) else None)
        except (UserError, OSError, ValueError, KeyError, TypeError, RecursionError):
            stored = "unreadable"            # RecursionError: nested too deeply
        if stored != self._key:
            if stored is not None or tiles:
                why = {None: "no key.json", "unreadable": "an unreadable key.json"}.get(
                    stored, "from a bake of other settings or another mesh")
                self.report(f"checkpoint {self.folder}: {why}; ignored, every tile is traced")
            self._clear(names)
            return self._write_key(job)
        for n in names:
            if n != _KEY_NAME and not _TILE_NAME.fullmatch(n):
                self._unlink(n)            # a write interrupted before its rename
        done, bad = set(), 0
        for n in tiles:
            i = int(_TILE_NAME.fullmatch(n).group(1))
            got = self._read_tile(n, i, job)
            if got is None:
                bad += 1
                self._unlink(n)
                continue
            s = job.span(i)
            vis[s], bent[s], rays[s] = got[:3]
            if transfer is not None:
                transfer[s] = got[3]
            done.add(i)
        if bad:
            self.report(f"checkpoint {self.folder}: {bad} corrupt tile file(s) ignored, traced again")
        if done:
            self.report(f"checkpoint {self.folder}: resuming from {len(done)} of {job.tiles} "
                        "finished tiles")
        self.kept = len(done)
        return done

    def save(self, i: int, result: PointVisibility) -> None:
        """Keep tile i, atomically; a failed write turns the checkpoint off (one line)."""
        if not self.active:
            return
        try:
            with atomic_path(self.folder / f"tile-{i:06d}.npz") as tmp:
                with open(tmp, "wb") as fh:
                    extra = {} if result.transfer is None else {"transfer": result.transfer}
                    np.savez(fh, key=np.str_(self._key), tile=np.int64(i),
                             visibility=result.visibility, bent=result.bent, rays=result.rays,
                             **extra)
            self.kept += 1
        except UserError as exc:
            self.report(f"checkpoint {self.folder}: {exc}; no more tiles are kept")
            self.close()

    def _read_tile(self, name: str, i: int, job):
        """(visibility, bent, rays) of a kept tile, or None when it is not exactly tile i of this key."""
        if i >= job.tiles:
            return None
        n = job.tile_len(i)
        with_transfer = bool(getattr(job.settings, "transfer", False))
        per_texel = 32 + (4 * TRANSFER_COEFFICIENTS if with_transfer else 0)
        try:      # at most a tile's arrays (20 bytes a texel, and the transfer's float32s) and its
            # key, plus the .npz's own
            d = load_npz(self.folder / name, per_texel * n + 8 * len(self._key) + (1 << 16))
            if str(d["key"]) != self._key or int(d["tile"]) != i:
                return None
            v, b, r = d["visibility"], d["bent"], d["rays"]
            t = d["transfer"] if with_transfer else None
        except Exception:      # truncated, not a zip, too large, not a file, missing fields:
            return None        # traced again
        cap = job.settings.rays
        ok = (v.shape == (n,) and v.dtype == np.float32 and b.shape == (n, 3) and b.dtype == np.float32
              and r.shape == (n,) and r.dtype == np.int32 and bool(np.isfinite(v).all())
              and bool(np.isfinite(b).all()) and float(v.min()) >= 0 and float(v.max()) <= 1
              and int(r.min()) >= 1 and int(r.max()) <= cap)
        if with_transfer:
            ok = ok and t.shape == (n, TRANSFER_COEFFICIENTS) and t.dtype == np.float32 and bool(np.isfinite(t).all())
            return (v, b, r, t) if ok else None
        return (v, b, r) if ok else None

    def _write_key(self, job) -> set[int]:
        try:
            with atomic_path(self.folder / _KEY_NAME) as tmp:
                tmp.write_text(json.dumps({"key": self._key, "tiles": job.tiles,
                                           "tile_texels": job.tile_size, "texels": job.count}) + "\n")
        except UserError as exc:
            self.report(f"checkpoint {self.folder}: {exc}; this bake keeps no finished tiles")
            self.close()
        return set()

    def _clear(self, names: Iterable[str]) -> None:
        for n in names:
            self._unlink(n)

    def _unlink(self, name: str) -> None:
        """Delete `name` when it is this module's (a link: the link, never what it leads to)."""
        if _OWN_NAME.fullmatch(name):
            with contextlib.suppress(OSError):
                os.unlink(self.folder / name)
