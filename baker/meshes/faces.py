"""Per-face geometry of a triangle mesh in blocks on threads: unit face normals, corner angles,
degenerate faces.

Blocks of BLOCK faces on WORKERS threads (numpy releases the GIL), so no (m, 3, 3) array of
corner positions exists at once; each result is equal bit for bit to the plain whole-array
formula (tests/baker/meshes/test_mesh_ops.py keeps it as the reference).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

BLOCK = 1 << 17               # faces per block of per-face work (~30 MB of temporaries each)
WORKERS = min(os.cpu_count() or 1, 8)     # threads for the blocks (numpy releases the GIL)


def _blocks(m: int):
    for lo in range(0, m, BLOCK):
        yield lo, min(lo + BLOCK, m)


def each_block(m: int, work) -> None:
    """work(lo, hi) for every block of faces, on WORKERS threads (each writes its own rows)."""
    blocks = list(_blocks(m))
    if WORKERS <= 1 or len(blocks) <= 1:
        for lo, hi in blocks:
            work(lo, hi)
        return
    with ThreadPoolExecutor(WORKERS) as pool:
        for future in [pool.submit(work, lo, hi) for lo, hi in blocks]:
            future.result()


def face_normals(vertices, faces) -> np.ndarray:
    """(m, 3) unit geometric normals (zero for zero area) = baker.meshes.faces.face_normals, in blocks."""
    return face_geometry(vertices, faces)[0]


def corner_angles(vertices, faces) -> np.ndarray:
    """(m, 3) interior angle at each corner = baker.meshes.load._corner_angles(vertices[faces])."""
    return face_geometry(vertices, faces)[1]


def face_geometry(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """(face normals, corner angles) in one pass over the faces, equal bit for bit to
    baker.meshes.load's face_normals and _corner_angles: the three edges are formed once (a corner's
    edge vectors are these or their exact negations, which change neither norms nor the sign
    pattern of the dot products' rounding)."""
    m = len(faces)
    fn = np.empty((m, 3))
    angles = np.empty((m, 3))

    def work(lo, hi):
        tri = np.take(vertices, faces[lo:hi], axis=0)        # = vertices[faces[lo:hi]], faster
        e01 = tri[:, 1] - tri[:, 0]
        e02 = tri[:, 2] - tri[:, 0]
        e12 = tri[:, 2] - tri[:, 1]
        del tri
        n = np.cross(e01, e02)
        length = np.linalg.norm(n, axis=1, keepdims=True)
        fn[lo:hi] = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
        del n, length
        l01, l02, l12 = (np.linalg.norm(e, axis=1) for e in (e01, e02, e12))
        # corner 0: (e01, e02); corner 1: (e12, -e01); corner 2: (-e02, -e12)
        for k, dot, la, lb in ((0, np.einsum("ij,ij->i", e01, e02), l01, l02),
                               (1, -np.einsum("ij,ij->i", e12, e01), l12, l01),
                               (2, np.einsum("ij,ij->i", e02, e12), l02, l12)):
            cosang = dot / np.maximum(la * lb, 1e-300)
            angles[lo:hi, k] = np.arccos(np.clip(cosang, -1.0, 1.0))

    each_block(m, work)
    return fn, angles


def degenerate_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) bool: a repeated vertex index, or an area negligible against the mesh size (the
    used vertices' bounding-box diagonal).  = baker.meshes.load.degenerate_faces."""
    m = len(faces)
    repeated = ((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2])
                | (faces[:, 0] == faces[:, 2]))
    if m:
        used = np.zeros(len(vertices), dtype=bool)
        used[faces.reshape(-1)] = True
        pts = vertices if used.all() else vertices[used]         # no copy when all used
        lo = np.array([pts[:, k].min() for k in range(3)])
        hi = np.array([pts[:, k].max() for k in range(3)])
        diag = float(np.linalg.norm(hi - lo))
    else:
        diag = 0.0
    limit = 1e-14 * diag * diag if diag > 0 else 0.0
    tiny = np.empty(m, dtype=bool)

    def work(lo_, hi_):
        tri = np.take(vertices, faces[lo_:hi_], axis=0)
        double_area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        tiny[lo_:hi_] = double_area <= limit

    each_block(m, work)
    return repeated | tiny
