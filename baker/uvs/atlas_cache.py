"""The atlas cache: xatlas' result kept on disk, keyed by everything that decides it.

xatlas is most of a bake without UVs (Lucy, 100k triangles: ~25 s of 26 s) and gives the same
atlas for the same input, so `baker.uvs.atlas` looks its result up here first.  The key is a
SHA-256 of: the float32 unit positions, uint32 faces and float32 normals exactly as the worker
is given them; the resolution and padding; the chart cap and the other worker parameters
(`baker.uvs.atlas` passes them as `options`); the source of `baker.uvs.xatlas_worker` and the xatlas
package's version (the code version of the atlas step); and `FORMAT_VERSION`.

* Where: `cache_root()` — `atlases/` beside the scene cache (`$VISMAP_CACHE/../atlases`, else
  `~/.cache/vismap/atlases`; scenes.library's rule, restated here because baker does not import
  scenes).  `VISMAP_ATLAS_CACHE=0` turns the cache off.
* Safe under concurrent bakes: an entry is written to a temporary file and renamed into place
  (baker.common.images.atomic_path), so a reader sees a whole entry or none; two bakes that both miss
  write the same bytes, and the last rename wins.
* Never trusted: an entry that cannot be read, has another format version or key, or fails the
  checks of `valid` (shapes, index ranges, finite UVs in [0, 1], a layout that fills its atlas
  as xatlas' does), or is not an atlas of the mesh it is looked up for (`serves`: the vertex
  mapping gives back its faces, the faces' areas kept in proportion) is ignored and rebuilt.  It is read bounded (baker.common.safe_files): a
  regular file, not a link, no larger than an atlas of the mesh's faces can be, nor its arrays
  as the .npz's zip directory declares them, checked before anything is decompressed (a named
  pipe, a device or a deflate bomb is a miss, at once).
* Bounded: after a store (a miss, which already cost xatlas' seconds; never on a hit) the
  folder is listed and, while its entries total more than `max_bytes()` (VISMAP_ATLAS_CACHE_MAX,
  default 2 GiB), the least recently used are deleted (`evict`) — but never the one just stored.
  "Used" is the entry's mtime, which `load` refreshes on a hit (atime is unreliable: noatime,
  relatime).  Only files named as `entry_path` names them are counted or deleted, and temporary
  files of crashed writers (`.<key>.<random>.npz`, from atomic_path) once over an hour old.
  No lock: every step tolerates another bake storing, evicting or reading at once (a file gone
  between the listing and its stat or unlink is skipped; a reader whose entry goes just misses).
* Best effort: a cache that cannot be written (read-only, full disk) only costs the next bake
  its atlas again.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import stat
import time
from fractions import Fraction
from pathlib import Path

import numpy as np

from ..common.progress import warn

FORMAT_VERSION = 1
ENABLE_ENV = "VISMAP_ATLAS_CACHE"     # "0" (or "off", "no", "false"): no cache
_FIELDS = ("vmapping", "indices", "uv", "size")
MAX_ENV = "VISMAP_ATLAS_CACHE_MAX"    # the cap in bytes: 123456, 500M, 2G (K, M, G, T: powers of 1024)
DEFAULT_MAX_BYTES = 2 << 30
STALE_TEMP_S = 3600.0                 # a temporary entry this old has no writer (it takes < 1 s)
_ENTRY_NAME = re.compile(r"[0-9a-f]{64}\.npz")                 # entry_path: <sha256 key>.npz
_TEMP_NAME = re.compile(r"\.[0-9a-f]{64}\.[a-z0-9_]+\.npz")     # atomic_path: .<stem>.<mkstemp>.npz
_SIZE = re.compile(r"(\d+(?:\.\d*)?|\.\d+)\s*(?:([kmgt])(?:i?b)?|b)?", re.IGNORECASE)
_warned: set[str] = set()


def cache_root() -> Path:
    """The atlas cache folder (not created here): `atlases/` beside the scene cache."""
    env = os.environ.get("VISMAP_CACHE")
    scenes = Path(env) if env else Path.home() / ".cache" / "vismap" / "scenes"
    return scenes.parent / "atlases"


def enabled() -> bool:
    return os.environ.get(ENABLE_ENV, "1").strip().lower() not in ("0", "off", "no", "false")


def _code_version() -> str:
    import importlib.metadata

    worker = Path(__file__).with_name("xatlas_worker.py").read_bytes()
    try:
        xatlas_version = importlib.metadata.version("xatlas")
    except importlib.metadata.PackageNotFoundError:
        xatlas_version = "?"
    return hashlib.sha256(worker).hexdigest() + "/xatlas-" + xatlas_version


def atlas_key(positions: np.ndarray, indices: np.ndarray, normals: np.ndarray,
              resolution: int, padding: int, options: dict) -> str:
    """The hex key of the atlas xatlas builds from exactly these inputs."""
    h = hashlib.sha256()
    h.update(f"vismap-atlas/{FORMAT_VERSION}/{_code_version()}\n".encode())
    h.update(f"resolution={int(resolution)} padding={int(padding)} "
             f"options={sorted(options.items())!r}\n".encode())
    for name, a, dtype in (("positions", positions, np.float32), ("indices", indices, np.uint32),
                           ("normals", normals, np.float32)):
        a = np.ascontiguousarray(a, dtype=dtype)
        h.update(f"{name}{a.shape}\n".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def entry_path(key: str) -> Path:
    return cache_root() / f"{key}.npz"


def valid(out: dict, vertices: int, faces: int) -> bool:
    """Whether a worker result can be used for a mesh of `vertices` and `faces`: one atlas of
    a positive size, `faces` triangles indexing the new vertices (at most three per face, each
    used), each new vertex mapped to an old one, finite UVs in [0, 1], and a layout as xatlas
    makes it (`_fills_its_atlas`: not collapsed, shrunk or stretched)."""
    try:
        size = np.asarray(out["size"])
        vmapping, indices, uv = (np.asarray(out[k]) for k in ("vmapping", "indices", "uv"))
        if size.shape != (4,) or size.dtype.kind not in "iu":
            return False
        width, height, atlas_count, _ = (int(x) for x in size)
        n = len(vmapping)
        return (width > 0 and height > 0 and atlas_count == 1
                and vmapping.ndim == 1 and vmapping.dtype.kind in "iu" and 0 < n <= 3 * faces
                and int(vmapping.min()) >= 0 and int(vmapping.max()) < vertices
                and indices.shape == (faces, 3) and indices.dtype.kind in "iu"
                and int(indices.min()) >= 0 and int(indices.max()) < n
                and bool(np.bincount(indices.reshape(-1).astype(np.int64), minlength=n).all())
                and uv.shape == (n, 2) and uv.dtype.kind == "f"
                and bool(np.isfinite(uv).all()) and float(uv.min()) >= 0.0 and float(uv.max()) <= 1.0
                and _fills_its_atlas(uv, indices, width, height))
    except (KeyError, TypeError, ValueError):
        return False


# xatlas crops its atlas to the charts, with half a texel of (bilinear) margin on each side
# (whatever the mesh, resolution or padding): charts that stop further from a side are not its
MAX_MARGIN_TEXELS = 1.0


def _fills_its_atlas(uv: np.ndarray, indices: np.ndarray, width: int, height: int) -> bool:
    """The layout reaches every side of its width × height atlas (within MAX_MARGIN_TEXELS),
    and its triangles cover some of the atlas but no more than all of it (charts do not
    overlap).  UVs shrunk, collapsed to a point or a line, or a size that stretches them, fail."""
    texels = uv.astype(np.float64) * (width, height)
    margins = np.concatenate([texels.min(axis=0), (width, height) - texels.max(axis=0)])
    if margins.max() > MAX_MARGIN_TEXELS:
        return False
    corners = texels[indices]
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    return 0.0 < area <= width * height * (1 + 1e-6)


# the share of the mesh's area whose faces must keep their area in the atlas within a factor of
# AREA_FACTOR of the mean (measured on xatlas' atlases of the scenes, icospheres, a torus and the
# face mask: every face is within 0.5–2, 98 % within 0.85–1.25)
AREA_FACTOR = 4.0
AREA_SHARE = 0.9


def serves(out: dict, positions: np.ndarray, faces: np.ndarray) -> bool:
    """Whether a result (already `valid` for the counts) is an atlas of this very mesh: its
    vertex mapping gives back every face's corners (xatlas keeps faces and corners in order),
    and its layout keeps the faces' areas in proportion (texels per unit area uniform, as
    xatlas packs: at least AREA_SHARE of the mesh's area on faces whose share of the atlas'
    area is within a factor AREA_FACTOR of their share of the mesh's).  An atlas of another
    mesh with the same counts, or one warped or stretched in part, fails."""
    try:
        vmapping = np.asarray(out["vmapping"], dtype=np.int64)
        indices = np.asarray(out["indices"], dtype=np.int64)
        if not np.array_equal(vmapping[indices], np.asarray(faces, dtype=np.int64)):
            return False
        uv = np.asarray(out["uv"], dtype=np.float64)[indices]
        e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
        flat = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        p = np.asarray(positions, dtype=np.float64)[faces]
        solid = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        total_flat, total_solid = float(flat.sum()), float(solid.sum())
        if not (total_flat > 0 and total_solid > 0 and np.isfinite(total_solid)):
            return False
        # share of the atlas vs share of the mesh: f_i / F within [1/k, k] of s_i / S
        a, b = flat * total_solid, solid * total_flat
        kept = (a * AREA_FACTOR >= b) & (a <= b * AREA_FACTOR)
        return float(solid[kept].sum()) >= AREA_SHARE * total_solid
    except (KeyError, TypeError, ValueError, IndexError):
        return False


def _max_entry_bytes(faces: int) -> int:
    """The most an entry of a mesh of `faces` triangles can hold: at most 3·faces new vertices
    (vmapping, 8 bytes; uv, 16), faces × 3 indices (8 bytes), and the zip's and headers' own."""
    return 96 * faces + (1 << 16)


def load(key: str, vertices: int, faces: int, mesh: tuple | None = None) -> dict | None:
    """The cached worker result for `key`, or None (absent, unreadable, stale or invalid, or,
    given the `mesh` (positions, faces) it is for, not an atlas of it: `serves`)."""
    from ..common.safe_files import load_npz

    path = entry_path(key)
    try:
        d = load_npz(path, _max_entry_bytes(faces))
        if int(d["format_version"]) != FORMAT_VERSION or str(d["key"]) != key:
            return None
        out = {k: d[k] for k in _FIELDS}
    except Exception:   # missing, evicted, truncated, not a zip, too large, not a regular
        return None     # file, wrong fields: a miss, rebuilt
    if not valid(out, vertices, faces) or (mesh is not None and not serves(out, *mesh)):
        return None
    with contextlib.suppress(OSError):  # used now: last in line for eviction (evicted meanwhile: fine)
        os.utime(path)
    return out


def store(key: str, out: dict, report=None) -> bool:
    """Write `out` (the worker's vmapping, indices, uv, size) under `key`, atomically, then
    evict down to `max_bytes()`; False when the cache cannot be written (never an error: the
    bake goes on).  `report` (a line callback) hears of a bad cap and of evictions."""
    from ..common.errors import UserError
    from ..common.images import atomic_path

    try:
        with atomic_path(entry_path(key)) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, format_version=np.int64(FORMAT_VERSION), key=np.str_(key),
                         **{k: np.asarray(out[k]) for k in _FIELDS})
    except (OSError, UserError):
        return False
    cap = max_bytes(report)
    with contextlib.suppress(OSError):
        removed = evict(key, cap)
        if removed and report:
            report(f"atlas cache: removed {len(removed)} least recently used "
                   f"entr{'y' if len(removed) == 1 else 'ies'} to stay under {_human(cap)} ({MAX_ENV})")
    return True


def parse_size(text: str) -> int | None:
    """Bytes from "123456", "500M", "2G", "1.5GiB", "64kb" (K, M, G, T: powers of 1024; case and
    a trailing B or iB ignored; a fraction of a byte rounded down); None unless at least 1 byte,
    or for a text over 64 characters (no cap is that long; Python would refuse its digits)."""
    m = _SIZE.fullmatch(text.strip()) if len(text) <= 64 else None    # 5,000 digits: no size
    if not m:
        return None
    n = int(Fraction(m.group(1)) * 1024 ** " kmgt".index((m.group(2) or " ").lower()))
    return n if n > 0 else None


def max_bytes(report=None) -> int:
    """The cap from VISMAP_ATLAS_CACHE_MAX (unset or empty: 2 GiB).  "0" or a value that is no
    size falls back to the default and says so once per process, to `report` or stderr: a
    mistyped cap must neither stop a bake nor fill the disk."""
    raw = os.environ.get(MAX_ENV, "").strip()
    if not raw:
        return DEFAULT_MAX_BYTES
    n = parse_size(raw)
    if n is not None:
        return n
    if raw not in _warned:
        _warned.add(raw)
        m = _SIZE.fullmatch(raw) if len(raw) <= 64 else None
        why = ("is no cap (to turn the cache off: VISMAP_ATLAS_CACHE=0)"
               if m and float(m.group(1)) == 0 else "is not a size in bytes (e.g. 500M, 2G)")
        shown = repr(raw) if len(raw) <= 64 else f"{raw[:20]!r}… ({len(raw):,} characters)"
        line = (f"warning: {MAX_ENV}={shown} {why}; the atlas cache keeps its default cap of "
                f"{_human(DEFAULT_MAX_BYTES)}")
        warn(line, report)
    return DEFAULT_MAX_BYTES


def evict(keep: str, cap: int) -> list[Path]:
    """Delete the least recently used entries (oldest mtime first) until the entries total at
    most `cap` bytes, never the entry of `keep`; also temporary files older than STALE_TEMP_S.
    Anything else in the folder is neither counted nor touched.  A file another bake removes
    or uses (a newer mtime) meanwhile is skipped.  Returns the entries deleted."""
    root = cache_root()
    try:
        names = os.listdir(root)
    except OSError:
        return []
    now, total, candidates = time.time(), 0, []
    for name in names:
        is_entry = _ENTRY_NAME.fullmatch(name) is not None
        if not is_entry and _TEMP_NAME.fullmatch(name) is None:
            continue
        path = root / name
        try:
            st = os.stat(path, follow_symlinks=False)
            if not stat.S_ISREG(st.st_mode):
                continue
            if not is_entry:
                if now - st.st_mtime > STALE_TEMP_S:
                    os.unlink(path)
                continue
        except OSError:     # gone meanwhile (another bake evicted or renamed it): skip
            continue
        total += st.st_size
        if name != f"{keep}.npz":
            candidates.append((st.st_mtime_ns, name, st.st_size))
    removed = []
    for mtime_ns, name, size in sorted(candidates):
        if total <= cap:
            break
        path = root / name
        try:
            if os.stat(path, follow_symlinks=False).st_mtime_ns != mtime_ns:
                continue    # used (load) or rewritten since the listing: no longer the oldest
            os.unlink(path)
        except FileNotFoundError:   # another bake evicted it first: gone all the same
            total -= size
            continue
        except OSError:
            continue
        total -= size
        removed.append(path)
    return removed


def _human(n: int) -> str:
    for unit, scale in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n} bytes"
