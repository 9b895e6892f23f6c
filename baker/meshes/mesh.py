"""The triangle mesh every stage works on (`Mesh`), and its conversion to trimesh."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .faces import face_normals

if TYPE_CHECKING:   # trimesh (with scipy, ~0.4 s) is imported by the functions that build
    import trimesh  # meshes: the bake's first line comes before it


@dataclass
class Mesh:
    vertices: np.ndarray      # (n, 3) float64, object space, +Y up
    faces: np.ndarray         # (m, 3) int64
    normals: np.ndarray       # (n, 3) float64 unit vertex shading normals
    uvs: np.ndarray | None    # (n, 2) float64, OpenGL convention (v up), or None
    name: str
    source_sha256: str        # sha256 of the input file's bytes
    skipped_degenerate: int   # faces dropped as degenerate (zero area, repeated index)
    # where the UVs and the faces came from (every step keeps the faces' order, so these stay
    # valid through welding, normals and the atlas; baker.gltf.writer writes the asset back):
    uv_set: int | None = None                  # the file's UV set in `uvs`; None: generated
    uv_note: str | None = None                 # why `uvs` is None though the file has UVs
    source: object = None                      # baker.gltf.source.GltfSource of a glTF file
    face_primitive: np.ndarray | None = None   # (m,) int32: its GltfSource.primitives index
    corner_vertex: np.ndarray | None = None    # (m, 3) int64: each corner's source vertex

    @property
    def face_normals(self) -> np.ndarray:
        """(m, 3) unit geometric normals, counter-clockwise winding (zero for zero area)."""
        return face_normals(self.vertices, self.faces)



def to_trimesh(mesh: Mesh) -> trimesh.Trimesh:
    """The mesh as a trimesh.Trimesh (no processing), with its vertex normals and UVs."""
    import trimesh

    visual = None
    if mesh.uvs is not None:
        visual = trimesh.visual.TextureVisuals(uv=np.asarray(mesh.uvs, dtype=np.float64))
    tm = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces,
                         vertex_normals=mesh.normals, visual=visual, process=False)
    return tm
