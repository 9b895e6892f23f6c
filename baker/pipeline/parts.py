"""The parts of a --from bake's meshes (docs/high-to-low.md): faces grouped by their glTF part
names (`X_low` with `X_high`, --match-by-name) or, for LOW's other parts as occluders
(--low-occludes), by connected piece; a part as a mesh of its own."""

from __future__ import annotations

import numpy as np

from ..common.errors import UserError
from ..meshes.mesh import Mesh


def part_names(mesh: Mesh) -> np.ndarray | None:
    """(m,) object array: each face's part name (its glTF node's name, else its mesh's), or
    None when the file has no named parts (not glTF)."""
    src = getattr(mesh, "source", None)
    if src is None or mesh.face_primitive is None:
        return None
    nodes, meshes = src.doc.get("nodes", []), src.doc.get("meshes", [])
    names = np.array([str(nodes[sp.node].get("name") or meshes[sp.mesh].get("name") or "")
                      for sp in src.primitives] or [""], dtype=object)
    return names[np.asarray(mesh.face_primitive)]


def low_parts(low: Mesh) -> np.ndarray:
    """(m,) int: each LOW face's part, its glTF part name where the file has names, else its
    connected piece (faces that share a point, whatever seams split its vertices)."""
    names = part_names(low)
    if names is not None:
        return np.unique(names.astype(str), return_inverse=True)[1].reshape(-1)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    _, point = np.unique(np.asarray(low.vertices), axis=0, return_inverse=True)
    corner = point.reshape(-1)[np.asarray(low.faces)].reshape(-1)
    m, n = len(low.faces), int(corner.max()) + 1
    # faces 0..m−1 and points m..m+n−1, each face joined to its three points
    graph = coo_matrix((np.ones(3 * m), (np.repeat(np.arange(m), 3), corner + m)), shape=(m + n,) * 2)
    return connected_components(graph, directed=False)[1][:m]


def _stems(names: np.ndarray, suffix: str) -> np.ndarray:
    """Each name's stem where it ends in `suffix` (any case), else None."""
    return np.array([n[:-len(suffix)].lower() if n.lower().endswith(suffix) else None for n in names],
                    dtype=object)


def name_groups(low: Mesh, high: Mesh) -> list[tuple[np.ndarray | None, np.ndarray | None]]:
    """--match-by-name: [(LOW face mask, HIGH face indices)], one per stem X of LOW's parts
    `X_low` (HIGH's `X_high` faces; none: all its texels keep LOW's own), then LOW's other
    parts onto all of HIGH.  UserError (one line) where either file has no part names."""
    low_names, high_names = part_names(low), part_names(high)
    for names, which in ((low_names, "LOW"), (high_names, "HIGH")):
        if names is None:
            raise UserError(f"--match-by-name: {which} ({which == 'LOW' and low.name or high.name}) "
                            "has no named parts; it takes glTF/GLB files whose nodes (or meshes) "
                            "are named X_low and X_high")
    low_stem, high_stem = _stems(low_names, "_low"), _stems(high_names, "_high")
    groups = []
    for stem in sorted({s for s in low_stem if s is not None}):
        groups.append((low_stem == stem, np.flatnonzero(high_stem == stem)))
    rest = np.array([s is None for s in low_stem])
    if rest.any():
        groups.append((rest, None))
    return groups


def submesh(mesh: Mesh, faces: np.ndarray) -> Mesh:
    """The faces `faces` of `mesh` alone, with only the vertices they use (in their order)."""
    used, inverse = np.unique(np.asarray(mesh.faces)[faces], return_inverse=True)
    return Mesh(vertices=np.asarray(mesh.vertices)[used], faces=inverse.reshape(-1, 3).astype(np.int64),
                normals=np.asarray(mesh.normals)[used], uvs=None, name=mesh.name,
                source_sha256=mesh.source_sha256, skipped_degenerate=0)
