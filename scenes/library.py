"""Named scenes as files, generated on first use and cached.

`scene_path(name)` returns a file for each named scene, generating it once (atomically) in the
cache folder: `$VISMAP_CACHE` if set, else `~/.cache/vismap/scenes`.  This module is also the
one place that knows where cached bundles (`bundle_cache_path`) and the real data beside the
repository (`shared_data_dir`) live.

* meshes (`MESH_NAMES`): binary glTF (`.glb`) with POSITION, NORMAL and TEXCOORD_0 (the
  generator's UVs; trimesh flips v on export and back on load, so `trimesh.load(path)` gives
  the generator's OpenGL-convention UVs to float32 precision). trimesh loads a .glb as a
  `Scene` holding one geometry.
* environments (`ENVIRONMENT_NAMES`): linear float EXR equirect maps (channels R, G, B),
  height 256 (512×256).

The file name carries the generator's version (e.g. `face-mask-v1.glb`): bump `VERSIONS[name]`
when a generator's output changes, and a new file is generated beside the old one.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import trimesh

# trimesh, the generators and baker.common.images (OpenImageIO) are imported where they are used, so
# that `vismap --help` and the parsers that read this module's names start fast

MESH_NAMES = ("face-mask", "open-plane", "floor-wall", "sphere-over-plane")
ENVIRONMENT_NAMES = ("overcast", "clear-sky", "interior", "carport")
SCENE_NAMES = MESH_NAMES + ENVIRONMENT_NAMES

DEFAULT_MESH = "face-mask"
DEFAULT_ENVIRONMENT = "clear-sky"

ENVIRONMENT_HEIGHT = 256

#: generator version per scene; part of the cached file's name
VERSIONS = {
    "face-mask": 1,
    "open-plane": 1,
    "floor-wall": 1,
    "sphere-over-plane": 1,
    "overcast": 1,
    "clear-sky": 1,
    "interior": 1,
    "carport": 1,
}

#: mesh name → (generator module in `scenes`, function)
_MESH_MAKERS: dict[str, tuple[str, str]] = {
    "face-mask": ("facemask", "make_face_mask"),
    "open-plane": ("analytic", "open_plane"),
    "floor-wall": ("analytic", "floor_and_wall"),
    "sphere-over-plane": ("analytic", "sphere_over_plane"),
}


def cache_dir() -> Path:
    """The scene cache folder (not created here)."""
    env = os.environ.get("VISMAP_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "vismap" / "scenes"


def bundle_cache_path(name: str, resolution: int, rays: int, weighting: str) -> Path:
    """Where a cached bake of the named mesh lives (the demo's and the viewer benchmark's)."""
    stem = Path(file_name(name)).stem
    return cache_dir().parent / "bundles" / f"{stem}-r{resolution}-n{rays}-{weighting}.vm"


def shared_data_dir() -> Path:
    """`../shared/data` beside the repository: real meshes and HDRIs for benchmarks, the real
    Figure 4 table and the tests that skip where it is absent (never copied into the repo)."""
    return Path(__file__).resolve().parents[2] / "shared" / "data"


def make_mesh(name: str) -> trimesh.Trimesh:
    """The named mesh, generated in memory (no file)."""
    if name not in _MESH_MAKERS:
        raise KeyError(f"unknown mesh {name!r}; known: {', '.join(MESH_NAMES)}")
    from . import analytic, facemask

    module, function = _MESH_MAKERS[name]
    return getattr({"analytic": analytic, "facemask": facemask}[module], function)()


def file_name(name: str) -> str:
    """The cached file's name for a scene, e.g. 'face-mask-v1.glb'."""
    if name not in VERSIONS:
        raise KeyError(f"unknown scene {name!r}; known: {', '.join(SCENE_NAMES)}")
    suffix = ".glb" if name in MESH_NAMES else ".exr"
    return f"{name}-v{VERSIONS[name]}{suffix}"


def mesh_bytes(name: str) -> bytes:
    """The named mesh as .glb bytes (deterministic)."""
    return make_mesh(name).export(file_type="glb", include_normals=True)


def scene_path(name: str) -> Path:
    """Path of the named scene's file, generating it (once, atomically) when missing."""
    path = cache_dir() / file_name(name)
    if path.is_file():
        return path
    from baker.common.images import atomic_path

    from . import environments

    if name in MESH_NAMES:
        data = mesh_bytes(name)
        with atomic_path(path) as tmp:
            tmp.write_bytes(data)
            tmp.chmod(0o644)
    else:
        with atomic_path(path) as tmp:
            environments.write_environment(name, tmp, height=ENVIRONMENT_HEIGHT)
            tmp.chmod(0o644)
    return path
