"""Which faces of a glTF source are double-sided (their material's `doubleSided`): the bake
traces both sides of those and keeps the more open one (baker.rays.visibility)."""

from __future__ import annotations

import numpy as np


def double_sided_faces(mesh) -> np.ndarray | None:
    """(m,) bool per face of a baked Mesh from a glTF source: its primitive's material is
    doubleSided.  None when no face is (or the mesh is not from a glTF file)."""
    source, face_primitive = getattr(mesh, "source", None), getattr(mesh, "face_primitive", None)
    if source is None or face_primitive is None or not len(source.primitives):
        return None
    materials = source.doc.get("materials") or []

    def double_sided(k) -> bool:
        return (isinstance(k, int) and 0 <= k < len(materials) and isinstance(materials[k], dict)
                and materials[k].get("doubleSided") is True)

    per_primitive = np.array([double_sided(p.material) for p in source.primitives], dtype=bool)
    faces = per_primitive[np.asarray(face_primitive, dtype=np.int64)]
    return faces if faces.any() else None
