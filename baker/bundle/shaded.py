"""Shaded maps stored in a bundle (`<bundle>/shaded/`), for the viewer's map modes.

One EXR per (environment sha256, rotation in degrees rounded to 0.001 after reduction to
[0, 360), model), listed in `index.json` (written atomically under a lock).  The stored map
is the radiance for the albedo recorded with it; `find_shaded(..., albedo=ρ)` rescales
(radiance is linear in ρ).  Entries whose mesh changed since are ignored.

No link is followed and only regular files are opened (baker.common.safe_files): a `shaded/`
that is a link, or a lock or index that is a link, a named pipe or a device, is refused in one
line by `check_store` (and the lock itself), and read as an empty store.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import re
import time
from pathlib import Path

import numpy as np

from ..common.errors import UserError
from ..common.images import (atomic_path, check_writable, read_image, srgb_preview, write_exr, write_png)
from ..common.safe_files import open_regular, read_bytes, real_folder, regular_file
from ..common.shading_models import DEFAULT_ALBEDO, MODELS

SHADED_DIR = "shaded"
INDEX_NAME = "index.json"
INDEX_VERSION = 1
ROTATION_DECIMALS = 3
LOCK_NAME = ".lock"
MAX_JSON_BYTES = 16 << 20       # index.json, bake.json: kilobytes as written
MAP_CHANNELS = 4                # a stored map: R, G, B (at most RGBA read back)
MIN_ALBEDO = 1e-6               # a stored map's albedo: 0, or this to 1 (rescaled by ρ / ρ₀)


def normalise_rotation(rotation_deg: float) -> float:
    """Rotation in degrees reduced to [0, 360) and rounded to 0.001 (the storage key)."""
    r = round(float(rotation_deg) % 360.0, ROTATION_DECIMALS)
    return 0.0 if r >= 360.0 else r + 0.0


def _shaded_dir(bundle_path) -> Path:
    return Path(bundle_path) / SHADED_DIR


def _file_name(env_sha256: str, rotation_deg: float, model: str) -> str:
    return f"{model}-{env_sha256[:16]}-rot{normalise_rotation(rotation_deg):07.3f}.exr"


# the names this store writes: maps (MODEL-HEX16-rotDDD.DDD.exr and .png), the index, its
# lock, and the temporary files of baker.common.images.atomic_path (".STEM.XXXXXXXX.SUFFIX")
_MAP = rf"(?:{'|'.join(re.escape(m) for m in MODELS)})-[0-9a-f]{{16}}-rot\d{{3}}\.\d{{3}}"
MAP_FILE = re.compile(rf"{_MAP}\.exr")
OWN_ENTRY = re.compile(rf"{_MAP}\.(?:exr|png)|{re.escape(INDEX_NAME)}|{re.escape(LOCK_NAME)}"
                       rf"|\.(?:{_MAP}|index)\.[A-Za-z0-9_]{{8}}\.(?:exr|png|json)")


def is_own_entry(name: str) -> bool:
    """True for a file name this store writes in `<bundle>/shaded/`."""
    return OWN_ENTRY.fullmatch(name) is not None


def _map_path(folder: Path, entry: dict) -> Path | None:
    """The map file an index entry names, or None unless it is a plain name of this store's
    own pattern (an index must not lead out of its folder: "../../etc/x.exr", "/tmp/x.exr")."""
    name = entry.get("file")
    if not isinstance(name, str) or MAP_FILE.fullmatch(name) is None:
        return None
    return folder / name


@contextlib.contextmanager
def _index_lock(folder: Path):
    folder.mkdir(parents=True, exist_ok=True)
    real_folder(folder)                                 # not a link to another folder
    with open_regular(folder / LOCK_NAME, create=True) as fh:   # not followed, not truncated
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _read_json(path: Path, *folders: Path):
    """The JSON in regular file `path` (not a link) in `folders` (not links either), or None
    when there is none to read."""
    try:
        for folder in folders:
            real_folder(folder)
        return json.loads(read_bytes(path, MAX_JSON_BYTES))
    except (UserError, OSError, ValueError, RecursionError):   # RecursionError: nested too deeply
        return None


def _read_index(folder: Path) -> list[dict]:
    data = _read_json(folder / INDEX_NAME, folder)
    if not isinstance(data, dict) or data.get("version") != INDEX_VERSION \
            or not isinstance(data.get("entries"), list):
        return []
    return [e for e in data["entries"] if _valid_entry(folder, e)]


def _valid_entry(folder: Path, e) -> bool:
    """An index entry this store could have written (others, e.g. crafted, are ignored)."""
    return (isinstance(e, dict) and _map_path(folder, e) is not None and e.get("model") in MODELS
            and isinstance(e.get("env_sha256"), str) and _finite(e.get("rotation_deg"))
            and _finite(e.get("albedo", DEFAULT_ALBEDO)))


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _bundle_meta(bundle_path) -> dict:
    meta = _read_json(Path(bundle_path) / "bake.json")
    return meta if isinstance(meta, dict) else {}


def store_shaded(bundle_path, env_sha256: str, rotation_deg: float, model: str, rgb: np.ndarray,
                 info: dict | None = None, png: bool = True) -> Path:
    """Write a shaded map into `<bundle>/shaded/` and record it in index.json; returns its path.

    rgb (R, R, 3) linear radiance (row 0 at the top).  An entry with the same key is replaced.
    info: extra fields for the entry (albedo — default DEFAULT_ALBEDO —, samples, noise, ...).
    """
    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}")
    if re.fullmatch(r"[0-9a-f]{64}", env_sha256) is None:
        raise ValueError(f"env_sha256 {env_sha256!r} is not a hex SHA-256 digest")
    folder = _shaded_dir(bundle_path)
    rot = normalise_rotation(rotation_deg)
    name = _file_name(env_sha256, rot, model)
    meta = _bundle_meta(bundle_path)
    entry = {"albedo": DEFAULT_ALBEDO, **(info or {})}
    entry.update(file=name, model=model, env_sha256=env_sha256, rotation_deg=rot,
                 resolution=int(rgb.shape[0]), bundle_mesh_sha256=meta.get("bundle_mesh_sha256"),
                 weighting=meta.get("weighting"), created=time.strftime("%Y-%m-%dT%H:%M:%S"))
    attrs = {"vismap:kind": "shaded", "vismap:entry": json.dumps(entry, sort_keys=True),
             "vismap:conventions": "linear radiance (albedo/pi) x model, row 0 = top (v=1)"}
    try:
        _store(folder, name, rgb, attrs, entry, png)
    except OSError as exc:
        raise UserError(f"{folder}: cannot store the shaded map ({exc.strerror or exc}); "
                        "use --no-store") from None
    return folder / name


def _store(folder: Path, name: str, rgb: np.ndarray, attrs: dict, entry: dict, png: bool) -> None:
    """Write the map (and its preview) and replace its entry in index.json, under the lock."""
    env_sha256, rot, model = entry["env_sha256"], entry["rotation_deg"], entry["model"]
    with _index_lock(folder):
        for leftover in folder.glob(".*"):  # every write here holds the lock: these are dead
            if leftover.name != LOCK_NAME and is_own_entry(leftover.name):
                leftover.unlink(missing_ok=True)
        write_exr(folder / name, rgb, ("R", "G", "B"), attrs)
        if png:
            write_png((folder / name).with_suffix(".png"), srgb_preview(rgb))
        entries = [e for e in _read_index(folder)
                   if not (e.get("env_sha256") == env_sha256 and e.get("rotation_deg") == rot
                           and e.get("model") == model)]
        entries.append(entry)
        entries.sort(key=lambda e: (e.get("model", ""), e.get("env_sha256", ""), e.get("rotation_deg", 0.0)))
        with atomic_path(folder / INDEX_NAME) as tmp:
            tmp.write_text(json.dumps({"version": INDEX_VERSION, "entries": entries}, indent=2) + "\n")


def check_store(bundle_path) -> None:
    """UserError unless `store_shaded` can write into the bundle: call it before the work."""
    folder = _shaded_dir(bundle_path)
    try:
        if os.path.lexists(folder):
            real_folder(folder)
            for name in (LOCK_NAME, INDEX_NAME):
                if os.path.lexists(folder / name):
                    regular_file(folder / name)
        check_writable(folder / INDEX_NAME)
    except UserError as exc:
        raise UserError(f"{exc}; use --no-store to shade without storing") from None


def list_shaded(bundle_path) -> list[dict]:
    """The index entries of the shaded maps stored in the bundle that are still current
    (mesh unchanged, file present): dicts with model, env_sha256, rotation_deg, albedo, file..."""
    folder = _shaded_dir(bundle_path)
    current = _bundle_meta(bundle_path).get("bundle_mesh_sha256")
    return [e for e in _read_index(folder) if e.get("bundle_mesh_sha256") == current
            and (path := _map_path(folder, e)) is not None and _is_regular(path)]


def _is_regular(path: Path) -> bool:
    try:
        regular_file(path)
        return True
    except UserError:
        return False


def find_shaded(bundle_path, env_sha256: str, rotation_deg: float, model: str,
                albedo: float | None = None) -> np.ndarray | None:
    """The stored (R, R, 3) float32 map for this key, or None when there is none.

    albedo: rescale the stored radiance to this albedo (None: as stored).  UserError for a
    damaged entry: an albedo neither 0 nor in [MIN_ALBEDO, 1], a map not RGB at the bundle's
    resolution.
    """
    rot = normalise_rotation(rotation_deg)
    res = _bundle_meta(bundle_path).get("resolution")
    most = res * res * MAP_CHANNELS if isinstance(res, int) and res > 0 else 0  # bake.json's size
    for entry in list_shaded(bundle_path):
        if entry.get("env_sha256") == env_sha256 and entry.get("model") == model \
                and entry.get("rotation_deg") == rot:
            path = _map_path(_shaded_dir(bundle_path), entry)
            stored = float(entry.get("albedo", DEFAULT_ALBEDO))
            if not (stored == 0.0 or MIN_ALBEDO <= stored <= 1.0):   # 1e-300: ρ/ρ₀ overflows
                raise UserError(f"{_shaded_dir(bundle_path) / INDEX_NAME}: the albedo {stored:g} "
                                f"recorded for {path.name} is not 0 nor between {MIN_ALBEDO:g} "
                                "and 1; run vismap shade again to replace it")
            pixels, _ = read_image(path, follow=False, max_values=most)
            if pixels.shape[2] < 3 or (isinstance(res, int) and pixels.shape[:2] != (res, res)):
                raise UserError(f"{path}: a stored map of {pixels.shape[1]}×{pixels.shape[0]} "
                                f"with {pixels.shape[2]} channel(s), not the bundle's {res}² RGB; "
                                "run vismap shade again to replace it")
            rgb = np.ascontiguousarray(pixels[:, :, :3], dtype=np.float32)
            if albedo is not None and stored > 0 and albedo != stored:
                rgb = rgb * np.float32(albedo / stored)
            return rgb
    return None


def describe_shaded(bundle_path) -> str:
    """One line listing what is stored (for 'no shaded map matches' messages)."""
    entries = list_shaded(bundle_path)
    if not entries:
        return "no shaded maps are stored in this bundle (run vismap shade)"
    parts = [f"{e['model']} env {e['env_sha256'][:12]} rot {e['rotation_deg']:g}°" for e in entries]
    return "stored: " + "; ".join(parts)
