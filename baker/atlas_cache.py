"""The atlas cache: xatlas' result kept on disk, keyed by everything that decides it.

xatlas is most of a bake without UVs (Lucy, 100k triangles: ~25 s of 26 s) and gives the same
atlas for the same input, so `baker.atlas` looks its result up here first.  The key is a
SHA-256 of: the float32 unit positions, uint32 faces and float32 normals exactly as the worker
is given them; the resolution and padding; the chart cap and the other worker parameters
(`baker.atlas` passes them as `options`); the source of `baker.xatlas_worker` and the xatlas
package's version (the code version of the atlas step); and `FORMAT_VERSION`.

* Where: `cache_root()` — `atlases/` beside the scene cache (`$VISMAP_CACHE/../atlases`, else
  `~/.cache/vismap/atlases`; scenes.library's rule, restated here because baker does not import
  scenes).  `VISMAP_ATLAS_CACHE=0` turns the cache off.
* Safe under concurrent bakes: an entry is written to a temporary file and renamed into place
  (baker.images.atomic_path), so a reader sees a whole entry or none; two bakes that both miss
  write the same bytes, and the last rename wins.
* Never trusted: an entry that cannot be read, has another format version or key, or fails the
  checks of `valid` (shapes, index ranges, finite UVs in [0, 1]) is ignored and rebuilt.
* Best effort: a cache that cannot be written (read-only, full disk) only costs the next bake
  its atlas again.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from pathlib import Path

import numpy as np

FORMAT_VERSION = 1
ENABLE_ENV = "VISMAP_ATLAS_CACHE"     # "0" (or "off", "no", "false"): no cache
_FIELDS = ("vmapping", "indices", "uv", "size")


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
    a positive size, `faces` triangles indexing the new vertices, each new vertex mapped to an
    old one, finite UVs in [0, 1]."""
    try:
        size = np.asarray(out["size"])
        vmapping, indices, uv = (np.asarray(out[k]) for k in ("vmapping", "indices", "uv"))
        if size.shape != (4,) or size.dtype.kind not in "iu":
            return False
        width, height, atlas_count, _ = (int(x) for x in size)
        n = len(vmapping)
        return (width > 0 and height > 0 and atlas_count == 1
                and vmapping.ndim == 1 and vmapping.dtype.kind in "iu" and n > 0
                and int(vmapping.min()) >= 0 and int(vmapping.max()) < vertices
                and indices.shape == (faces, 3) and indices.dtype.kind in "iu"
                and int(indices.min()) >= 0 and int(indices.max()) < n
                and uv.shape == (n, 2) and uv.dtype.kind == "f"
                and bool(np.isfinite(uv).all()) and float(uv.min()) >= 0.0 and float(uv.max()) <= 1.0)
    except (KeyError, TypeError, ValueError):
        return False


def load(key: str, vertices: int, faces: int) -> dict | None:
    """The cached worker result for `key`, or None (absent, unreadable, stale or invalid)."""
    path = entry_path(key)
    try:
        with np.load(path, allow_pickle=False) as d:
            if int(d["format_version"]) != FORMAT_VERSION or str(d["key"]) != key:
                return None
            out = {k: np.array(d[k]) for k in _FIELDS}
    except Exception:   # missing, truncated, not a zip, wrong fields: a miss, rebuilt
        return None
    return out if valid(out, vertices, faces) else None


def store(key: str, out: dict) -> bool:
    """Write `out` (the worker's vmapping, indices, uv, size) under `key`, atomically; False
    when the cache cannot be written (never an error: the bake goes on)."""
    from .errors import UserError
    from .images import atomic_path

    with contextlib.suppress(OSError, UserError):
        with atomic_path(entry_path(key)) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, format_version=np.int64(FORMAT_VERSION), key=np.str_(key),
                         **{k: np.asarray(out[k]) for k in _FIELDS})
        return True
    return False
