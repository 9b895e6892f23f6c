"""The bake bundle: a folder holding a mesh, its visibility map and the bake's record.

The format is specified in docs/bundle-format.md (files, channels, header attributes, bake.json,
the shaded/ store, versions); this module holds its names (files, channels, versions, the keys
bake.json must have) and the `Bundle` read back (bundle.read).  Every map's row 0 is the top of
the texture (v = 1; uvs.grid).  vismap replaces only its own bundles: a folder holding anything
else (`foreign_entries`) is refused (bundle.write).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


BUNDLE_VERSION = 2
READ_VERSIONS = (1, 2)          # version 1: the same files, visibility.exr with the old names
VISIBILITY_CHANNELS = ("R", "G", "B", "coverage", "bent_x", "bent_y", "bent_z")
CHANNEL_MEANINGS = ("R, G, B: visibility V in [0, 1] (ambient occlusion), the same in all three; "
                    "coverage: 1 where a texel holds surface values, 0 in gutters (filled in); "
                    "bent_x, bent_y, bent_z: unit bent normal, object space")
# a --from bake's extra channel (optional: bundles without it read as before)
PROJECTION_CHANNEL = "projection"
PROJECTION_MEANING = ("projection: 1 where the texel was projected onto the HIGH mesh, 0 where "
                      "its ray found none and LOW's own bake was kept")
# per version: the channels holding V (all equal), B (x, y, z) and coverage
_LAYOUTS = {1: (("visibility",), ("bent.x", "bent.y", "bent.z"), "coverage"),
            2: (("R", "G", "B"), ("bent_x", "bent_y", "bent_z"), "coverage")}
BUNDLE_FILES = ("mesh.glb", "visibility.exr", "ao.png", "bent_normals.png", "bake.json")
NORMAL_PNG = "normal.png"       # a --from bake's normal map (baker.pipeline.projection)
OPTIONAL_FILES = ("bent_normals_tangent.png", "bent_normals_tangent.exr",   # baker.texels.tangent_space
                  NORMAL_PNG)
REQUIRED_KEYS = ("version", "resolution", "rays", "weighting", "adaptive", "seed", "texels",
                 "rays_cast", "seconds", "rays_per_second", "total_seconds", "mesh_sha256",
                 "uv_source", "bundle_mesh_sha256")


@dataclass
class Bundle:
    """A bundle read back from disk.

    visibility: (R, R) float32 in [0, 1];  bent: (R, R, 3) float32 unit vectors, object space;
    coverage: (R, R) bool, texels that hold surface values (baked or conservatively covered);
    meta: the bake.json dictionary; projection: a --from bake's (R, R) bool, True where the
    texel was projected onto HIGH (None for other bakes).  `mesh()` loads mesh.glb (trimesh, with UVs);
    texel_geometry: baker.shading.surface' re-rasterised surface, kept here once computed.
    """

    path: Path
    meta: dict
    visibility: np.ndarray
    bent: np.ndarray
    coverage: np.ndarray
    _mesh: object = field(default=None, repr=False)
    texel_geometry: object = field(default=None, repr=False)
    projection: np.ndarray | None = None   # (R, R) bool: a --from bake's projected texels

    @property
    def resolution(self) -> int:
        return int(self.meta["resolution"])

    def mesh(self):
        """The baked mesh as a trimesh.Trimesh with `visual.uv` (OpenGL v-up), loaded once."""
        if self._mesh is None:
            self._mesh = load_bundle_mesh(self.path / "mesh.glb")
        return self._mesh

    def look(self):
        """The asset's own colours for the viewer (baker.gltf.look.Look), for `mesh()`'s faces."""
        from ..gltf.readback import read_look

        return read_look(self.path / "mesh.glb", self.mesh())


def load_bundle_arrays(path: Path):
    """mesh.glb's flattened arrays, without trimesh (baker.gltf.readback.load_bundle_arrays)."""
    from ..gltf.readback import load_bundle_arrays as load

    return load(path)


def load_bundle_mesh(path: Path):
    """mesh.glb as one flattened trimesh.Trimesh whose `visual.uv` are the baked UVs (baker.gltf.writer)."""
    from ..gltf.readback import load_bundle_mesh as load

    return load(path)


def is_bundle(path: Path) -> bool:
    """True when `path` is a folder holding bake.json and nothing vismap did not write."""
    path = Path(path)
    return (path / "bake.json").is_file() and not foreign_entries(path)


def foreign_entries(path: Path) -> list[str]:
    """The entries of folder `path` that are not a bundle's (BUNDLE_FILES, shaded/ with the
    names baker.bundle.shaded writes), as relative names; [] for a bundle or an empty folder."""
    from .shaded import SHADED_DIR, is_own_entry

    foreign = []
    for entry in sorted(Path(path).iterdir()):
        if entry.name in BUNDLE_FILES + OPTIONAL_FILES and entry.is_file():
            continue
        if entry.name == SHADED_DIR and entry.is_dir() and not entry.is_symlink():
            foreign += [f"{SHADED_DIR}/{e.name}" for e in sorted(entry.iterdir())
                        if not (is_own_entry(e.name) and e.is_file())]
            continue
        foreign.append(entry.name + ("/" if entry.is_dir() else ""))
    return foreign


def mesh_record(mesh) -> dict:
    """What bake.json keeps of mesh.glb as read back (load_bundle_mesh): triangle and vertex
    counts, position bounds and, of the baked UVs, their total area and bounds (None without
    UVs).  Order-free, so a merge or reorder of vertices keeps the UV part; `mesh_mismatch`
    compares it with a changed mesh.glb.  mesh: a trimesh or baker.gltf.readback.BundleArrays."""
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
    uv = getattr(mesh, "uv", None) if not hasattr(mesh, "visual") else getattr(mesh.visual, "uv", None)
    record = {"triangles": int(len(faces)), "vertices": int(len(vertices)),
              "bounds": _bounds(vertices), "uv": None}
    if uv is not None and len(uv) == len(vertices) and len(vertices):
        uv = np.asarray(uv, dtype=np.float64)[:, :2]
        corner = uv[faces]
        edge1, edge2 = corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]
        area = 0.5 * np.abs(edge1[:, 0] * edge2[:, 1] - edge1[:, 1] * edge2[:, 0]).sum()
        record["uv"] = {"area": float(area), "bounds": _bounds(uv)}
    return record


def _bounds(points: np.ndarray) -> list:
    """[[min...], [max...]] of an (N, D) array as plain floats ([] when empty)."""
    if not len(points):
        return []
    return [points.min(axis=0).tolist(), points.max(axis=0).tolist()]
