"""Fast numpy readers for the common shapes of PLY, OBJ and STL, giving what meshes.load's
trimesh path gives for a single-part file: (vertices float64 (n, 3), faces int64 (m, 3), the
file's vertex normals or None, UVs or None).

`read_mesh(path)` returns that tuple, or None when the file is of a shape these readers do not
take (then trimesh reads it): anything unusual falls back rather than risk a wrong mesh.  A file
that is plainly corrupt (a binary PLY whose header does not match its size) raises ValueError
with the reason.  One module per format (meshes.obj, meshes.ply, meshes.stl), the ascii number
parsers they share in meshes.ascii_numbers; tests/baker/meshes/test_mesh_readers.py compares them with trimesh.
"""

from __future__ import annotations

from pathlib import Path

from .obj import read_obj
from .ply import read_ply
from .stl import read_stl


def read_mesh(path) -> tuple | None:
    """(vertices, faces, normals or None, uvs or None) of a PLY/OBJ/STL file, or None where
    trimesh should read it (see the module doc).  ValueError: the file is corrupt."""
    path = Path(path)
    ext = path.suffix.lower()
    reader = {".ply": read_ply, ".obj": read_obj, ".stl": read_stl}.get(ext)
    if reader is None:
        return None
    result = reader(path)
    if result is None or len(result[1]) == 0 or len(result[0]) == 0:
        return None                        # no faces: trimesh says what it is
    return result
