"""Reading a bundle back: its version, its files, its maps checked, and that map and mesh
belong together (a mesh.glb that is not the one baked: bundle.mismatch says what changed).

The bundle's files are read as vismap wrote them: regular files, not links (a named pipe, a
device or a link is refused in one line, never opened), and no more bytes than they can hold
(baker.common.safe_files)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..common.errors import UserError
from ..common.folders import sha256_file
from ..common.images import read_image
from ..common.safe_files import read_bytes, regular_file
from .mismatch import mesh_mismatch
from .spec import _LAYOUTS, BUNDLE_FILES, PROJECTION_CHANNEL, READ_VERSIONS, REQUIRED_KEYS, Bundle

MAX_RECORD_BYTES = 16 << 20     # bake.json: a few kilobytes as written
MAX_MAP_CHANNELS = 8            # visibility.exr: 7 channels (version 2), 5 (version 1)


def read_bundle(path: str | os.PathLike, check_mesh: bool = True) -> Bundle:
    """Read and validate a bundle: its version, its files, and that map and mesh belong together."""
    path = Path(path)
    if not path.is_dir():
        raise UserError(f"{path}: no such bundle folder")
    meta_path = path / "bake.json"
    if not os.path.lexists(meta_path):
        raise UserError(f"{path}: not a vismap bundle (no bake.json)")
    try:
        meta = json.loads(read_bytes(meta_path, MAX_RECORD_BYTES), parse_constant=_no_constant)
    except (OSError, ValueError) as exc:
        raise UserError(f"{meta_path}: unreadable bake.json ({exc})") from None
    except RecursionError:
        raise UserError(f"{meta_path}: unreadable bake.json (nested too deeply)") from None
    if not isinstance(meta, dict):
        raise UserError(f"{meta_path}: not a bake record (expected a JSON object)")
    version = meta.get("version")
    if version not in READ_VERSIONS or isinstance(version, bool):
        raise UserError(f"{path}: bundle version {version!r}, this vismap reads versions "
                        f"{', '.join(map(str, READ_VERSIONS))}; bake it again")
    missing = [k for k in REQUIRED_KEYS if k not in meta]
    if missing:
        raise UserError(f"{meta_path}: missing keys {', '.join(missing)}")
    res = meta["resolution"]
    if not isinstance(res, int) or isinstance(res, bool) or res < 1:
        raise UserError(f"{meta_path}: resolution {res!r} is not a positive integer")
    for name in BUNDLE_FILES:
        if not os.path.lexists(path / name):
            raise UserError(f"{path}: bundle is missing {name}")
        regular_file(path / name)          # a pipe, a device or a link: refused, never opened
    if check_mesh:
        digest = sha256_file(path / "mesh.glb", follow=False)
        if digest != meta["bundle_mesh_sha256"]:
            raise UserError(mesh_mismatch(path, meta, digest))
    exr = path / "visibility.exr"
    # no more values than bake.json's resolution declares (R × R, each layout's channels)
    pixels, attrs = read_image(exr, follow=False, max_values=res * res * MAX_MAP_CHANNELS)
    if attrs.get("vismap:version") != version:
        raise UserError(f"{exr}: wrong or missing vismap:version (bake.json says {version})")
    v_names, b_names, c_name = _LAYOUTS[version]
    names = attrs["channelnames"]
    try:
        v_index = [names.index(c) for c in v_names]
        b_index = [names.index(c) for c in b_names]
        c_index = names.index(c_name)
    except ValueError:
        expected = ", ".join(v_names + b_names + (c_name,))
        raise UserError(f"{exr}: channels {', '.join(names)}, expected {expected}") from None
    if pixels.shape[:2] != (res, res):
        raise UserError(f"{exr}: size {pixels.shape[1]}×{pixels.shape[0]}, bake.json says {res}")
    v = pixels[:, :, v_index[0]]
    if any(not np.array_equal(pixels[:, :, i], v, equal_nan=True) for i in v_index[1:]):
        raise UserError(f"{exr}: channels {', '.join(v_names)} differ, they all hold V "
                        "(an edited map; bake it again)")
    bundle = Bundle(path=path, meta=meta, visibility=v, bent=pixels[:, :, b_index],
                    coverage=pixels[:, :, c_index] > 0.5)
    if PROJECTION_CHANNEL in names:       # a --from bake's (optional: older bundles have none)
        bundle.projection = pixels[:, :, names.index(PROJECTION_CHANNEL)] > 0.5
    _check_maps(exr, pixels[:, :, v_index[:1] + b_index + [c_index]], bundle)
    return bundle


def _no_constant(name: str):
    """json.loads hook: NaN and Infinity are not JSON (vismap writes with allow_nan=False)."""
    raise ValueError(f"{name} is not a JSON number")


def _check_maps(where: Path, channels: np.ndarray, bundle: Bundle) -> None:
    """UserError unless the maps are finite, V in [0, 1] and B unit length where covered."""
    if not np.isfinite(channels).all():
        raise UserError(f"{where}: holds NaN or infinite values (a corrupt map; bake it again)")
    if not bundle.coverage.any():
        raise UserError(f"{where}: no texel is covered (a corrupt map; bake it again)")
    v = bundle.visibility
    if v.min() < -1e-6 or v.max() > 1 + 1e-6:
        raise UserError(f"{where}: visibility outside [0, 1] (a corrupt map; bake it again)")
    # in float64: a damaged map's 1e30 squares past float32's range (an overflow warning)
    length = np.linalg.norm(bundle.bent[bundle.coverage].astype(np.float64), axis=-1)
    if np.abs(length - 1).max() > 1e-3:
        raise UserError(f"{where}: bent normals are not unit vectors (zero or scaled: "
                        "a corrupt map; bake it again)")
