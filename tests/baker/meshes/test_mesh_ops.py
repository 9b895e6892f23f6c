"""baker.meshes against the seed's baker.meshes.load functions (copied below as the reference):
the same results bit for bit (crease_normals up to the
order of its output vertices, compared corner by corner), on random meshes full of repeated
positions, zero-area faces and seams, on a cube (crease splitting) and a sphere (smoothness)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from baker.common import rows
from baker.common.rows import unique_rows
from baker.meshes import faces as face_blocks
from baker.meshes.faces import degenerate_faces, face_geometry
from baker.meshes.normals import crease_normals
from baker.meshes.weld import drop_unused, weld


class M:
    """The seed's implementations (baker/mesh.py before the switch to baker.meshes), kept
    here as the reference the fast ones must equal."""

    @staticmethod
    def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        tri = vertices[faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return np.divide(n, length, out=np.zeros_like(n), where=length > 0)

    @staticmethod
    def weld(vertices, faces, normals=None, uvs=None):
        """Merge vertices exactly equal in position and in every attribute present."""
        cols = [vertices]
        if normals is not None:
            cols.append(normals)
        if uvs is not None:
            cols.append(uvs)
        first, inverse = M._unique_rows(np.concatenate(cols, axis=1))
        if len(first) == len(vertices):
            return vertices, faces, normals, uvs
        order = np.sort(first)                   # keep the file's vertex order
        remap = np.empty(len(first), dtype=np.int64)
        rank = np.empty(len(vertices), dtype=np.int64)
        rank[order] = np.arange(len(order))
        remap[:] = rank[first]
        new_index = remap[inverse]
        return (vertices[order], new_index[faces],
                None if normals is None else normals[order],
                None if uvs is None else uvs[order])

    @staticmethod
    def degenerate_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """(m,) bool: a repeated vertex index, or an area negligible against the mesh size."""
        repeated = ((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2])
                    | (faces[:, 0] == faces[:, 2]))
        tri = vertices[faces]
        double_area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        used = vertices[np.unique(faces)] if len(faces) else vertices
        diag = float(np.linalg.norm(used.max(axis=0) - used.min(axis=0))) if len(used) else 0.0
        tiny = double_area <= (1e-14 * diag * diag if diag > 0 else 0.0)
        return repeated | tiny

    @staticmethod
    def _drop_unused(vertices, faces, normals, uvs):
        used = np.zeros(len(vertices), dtype=bool)
        used[faces.reshape(-1)] = True
        if used.all():
            return vertices, faces, normals, uvs
        remap = np.cumsum(used) - 1
        return (vertices[used], remap[faces], None if normals is None else normals[used],
                None if uvs is None else uvs[used])

    @staticmethod
    def _corner_angles(tri: np.ndarray) -> np.ndarray:
        """(m, 3) interior angle at each corner of each triangle."""
        angles = np.empty(tri.shape[:2])
        for k in range(3):   # three corners, not a loop over triangles
            a = tri[:, (k + 1) % 3] - tri[:, k]
            b = tri[:, (k + 2) % 3] - tri[:, k]
            cosang = np.einsum("ij,ij->i", a, b) / np.maximum(
                np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
            angles[:, k] = np.arccos(np.clip(cosang, -1.0, 1.0))
        return angles

    @staticmethod
    def crease_normals(vertices, faces, uvs, crease_angle: float = 60.0):
        """Angle-weighted smooth normals with a crease angle; vertices split where needed.

        Corners of faces around one position (vertices at the same position count as one, so a
        UV seam does not become a crease) average the normals of those faces whose normal lies
        within `crease_angle` degrees of their own face's.  Returns (vertices, faces, normals,
        uvs), with vertices duplicated where their corners' normals differ.
        """
        m = len(faces)
        fn = M.face_normals(vertices, faces)
        weights = M._corner_angles(vertices[faces])                     # (m, 3)
        _, pos_id = M._unique_rows(vertices)
        corner_pos = pos_id[faces].reshape(-1)                        # (3m,)
        corner_face = np.repeat(np.arange(m), 3)
        corner_w = weights.reshape(-1)

        order = np.argsort(corner_pos, kind="stable")
        sorted_pos = corner_pos[order]
        starts = np.flatnonzero(np.r_[True, sorted_pos[1:] != sorted_pos[:-1]])
        sizes = np.diff(np.r_[starts, len(order)])
        cos_crease = np.cos(np.radians(float(crease_angle)))

        acc = np.zeros((3 * m, 3))
        # pairs (corner i, corner j) in the same position group, built in chunks of groups
        group_of = np.repeat(np.arange(len(starts)), sizes)           # group of sorted corner
        pair_counts = sizes[group_of]                                 # each corner pairs with its group
        cum = np.cumsum(pair_counts)
        chunk = 4_000_000
        lo = 0
        while lo < len(order):
            base = cum[lo - 1] if lo else 0
            hi = int(np.searchsorted(cum, base + chunk, side="right"))
            hi = max(hi, lo + 1)
            idx = np.arange(lo, hi)
            counts = pair_counts[idx]
            i_sorted = np.repeat(idx, counts)
            within = np.arange(len(i_sorted)) - np.repeat(np.cumsum(counts) - counts, counts)
            j_sorted = starts[group_of[i_sorted]] + within
            ci, cj = order[i_sorted], order[j_sorted]
            fi, fj = corner_face[ci], corner_face[cj]
            ok = np.einsum("ij,ij->i", fn[fi], fn[fj]) >= cos_crease - 1e-12
            ok |= fi == fj
            contrib = fn[fj[ok]] * corner_w[cj[ok]][:, None]
            M._scatter_add(acc, ci[ok], contrib)
            lo = hi

        length = np.linalg.norm(acc, axis=1, keepdims=True)
        corner_n = np.where(length > 1e-300, acc / np.maximum(length, 1e-300), fn[corner_face])
        # one vertex per (original vertex, corner normal); quantise to merge equal normals
        corner_v = faces.reshape(-1)
        q = np.round(corner_n * 1e9).astype(np.int64)
        first, inverse = M._unique_rows(np.concatenate([corner_v[:, None], q], axis=1))
        new_vertices = vertices[corner_v[first]]
        new_normals = corner_n[first]
        new_uvs = None if uvs is None else uvs[corner_v[first]]
        new_faces = inverse.reshape(m, 3).astype(np.int64)
        return new_vertices, new_faces, new_normals, new_uvs

    @staticmethod
    def _scatter_add(target: np.ndarray, index: np.ndarray, values: np.ndarray) -> None:
        """target[index] += values with repeated indices, via bincount (much faster than add.at)."""
        n = len(target)
        for k in range(target.shape[1]):
            target[:, k] += np.bincount(index, weights=values[:, k], minlength=n)

    @staticmethod
    def _unique_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(index of each distinct row's first occurrence, id of every row); rows equal bit for
        bit are one (floats: -0.0 counts as 0.0).  Much faster than np.unique(axis=0)."""
        rows = np.asarray(rows)
        if rows.dtype.kind == "f":
            rows = rows.astype(np.float64) + 0.0
        rows = np.ascontiguousarray(rows)
        void = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).reshape(-1)
        _, first, inverse = np.unique(void, return_index=True, return_inverse=True)
        return first, inverse.reshape(-1)



def same(a, b):
    """Equal arrays of one dtype, or both None."""
    if a is None or b is None:
        return a is None and b is None
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)


def random_mesh(seed, n=40, m=90, levels=3):
    """Coordinates on a coarse lattice: many equal positions, -0.0s, repeated indices, zero
    areas; UVs and normals from small sets, so some vertices weld and some do not."""
    rng = np.random.default_rng(seed)
    v = rng.integers(0, levels, (n, 3)).astype(np.float64)
    v[rng.random(n) < 0.2] *= -0.0
    f = rng.integers(0, n, (m, 3)).astype(np.int64)
    normals = rng.integers(0, 2, (n, 3)).astype(np.float64)
    uvs = rng.integers(0, 2, (n, 2)).astype(np.float64)
    return v, f, normals, uvs


def assert_crease_equal(v, f, uvs, angle):
    """crease_normals equal to baker.meshes.load's: same vertex count, and every face corner has the
    same position, normal and UV bit for bit (faces in input order, corners too)."""
    a = M.crease_normals(v, f, uvs, angle)
    b = crease_normals(v, f, uvs, angle)
    assert len(a[0]) == len(b[0]) and len(a[2]) == len(b[2])
    assert b[1].dtype == np.int64 and b[1].shape == f.shape
    assert np.array_equal(a[0][a[1]], b[0][b[1]])
    assert np.array_equal(a[2][a[1]], b[2][b[1]])
    if uvs is None:
        assert b[3] is None
    else:
        assert np.array_equal(a[3][a[1]], b[3][b[1]])
    # the documented order: by (input vertex, first corner using it)
    source = np.full(len(b[0]), -1)
    source[b[1].reshape(-1)] = f.reshape(-1)
    assert np.array_equal(source[b[1]], f)               # each output vertex has one source
    first = np.full(len(b[0]), f.size)
    np.minimum.at(first, b[1].reshape(-1), np.arange(f.size))
    assert np.array_equal(np.lexsort((first, source)), np.arange(len(b[0])))
    return b


@pytest.mark.parametrize("seed", range(12))
def test_weld_drop_degenerate_equal_mesh_py_on_random_meshes(seed):
    v, f, n, uv = random_mesh(seed)
    for args in [(v, f, None, None), (v, f, n, None), (v, f, None, uv), (v, f, n, uv)]:
        for x, y in zip(M.weld(*args), weld(*args)):
            assert same(x, y)
    assert same(M.degenerate_faces(v, f), degenerate_faces(v, f))
    some = f[: len(f) // 5]                      # most vertices unused
    for x, y in zip(M._drop_unused(v, some, n, uv), drop_unused(v, some, n, uv)):
        assert same(x, y)
    for x, y in zip(M._drop_unused(v, some, None, None), drop_unused(v, some, None, None)):
        assert same(x, y)


def test_drop_unused_cuts_any_number_of_attributes_and_the_readers_use_it():
    """drop_unused takes any per-vertex attributes (the OBJ reader's UV and normal picks, None
    kept); the PLY reader with UVs drops unused vertices through it (as trimesh does)."""
    from baker.meshes.ply import read_ply

    v = np.arange(15, dtype=np.float64).reshape(5, 3)
    f = np.array([[4, 0, 2]])
    picks = np.array([10, 11, 12, 13, 14])
    got = drop_unused(v, f, picks, None, picks[:, None])
    assert [x.tolist() if x is not None else None for x in got] == \
        [v[[0, 2, 4]].tolist(), [[2, 0, 1]], [10, 12, 14], None, [[10], [12], [14]]]
    full = np.array([[0, 1, 2], [2, 3, 4]])
    assert all(x is y for x, y in zip(drop_unused(v, full, picks), (v, full, picks)))
    ply = b"".join([b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n",
                    b"property float z\nproperty float s\nproperty float t\nelement face 1\n",
                    b"property list uchar int vertex_indices\nend_header\n",
                    b"0 0 0 0 0\n1 0 0 1 0\n9 9 9 .5 .5\n0 1 0 0 1\n3 0 1 3\n"])
    vertices, faces, normals, uvs = read_ply(ply)
    assert vertices.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]] and faces.tolist() == [[0, 1, 2]]
    assert normals is None and uvs.tolist() == [[0, 0], [1, 0], [0, 1]]


def test_weld_merges_exactly_equal_rows_only():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [-0.0, 0, 0], [0, 0, 1e-300]], dtype=np.float64)
    f = np.array([[0, 1, 2], [3, 1, 4]])
    wv, wf, _, _ = weld(v, f)
    assert wv.tolist() == [[0, 0, 0], [1, 0, 0], [0, 0, 1e-300]]
    assert wf.tolist() == [[0, 1, 0], [0, 1, 2]]
    uv = np.array([[0, 0], [1, 1], [0, 1], [0, 0], [0, 0]], dtype=np.float64)
    wv, wf, _, wuv = weld(v, f, None, uv)      # the UV seam at vertex 2 stays
    assert len(wv) == 4 and wf.tolist() == [[0, 1, 2], [0, 1, 3]]


def test_a_hash_collision_falls_back_to_an_exact_sort():
    v, f, n, uv = random_mesh(3)
    want_first, want_inverse = unique_rows(v, uv)
    colliding = lambda cols: np.zeros(len(cols[0]), dtype=np.uint64)   # every row collides
    first, inverse = unique_rows(v, uv, hash_fn=colliding)
    assert np.array_equal(first, want_first) and np.array_equal(inverse, want_inverse)
    # and the groups are those of baker.meshes.load's byte-wise unique, numbered by first row
    ref_first, ref_inverse = M._unique_rows(np.concatenate([v, uv], axis=1))
    assert len(ref_first) < len(v) and np.array_equal(np.sort(ref_first), first)
    assert np.array_equal(first[inverse], ref_first[ref_inverse])


@pytest.mark.parametrize("seed", range(16))
def test_crease_normals_equal_mesh_py_on_random_meshes(seed):
    v, f, _, uv = random_mesh(seed, levels=2 + seed % 3)
    angle = float(np.random.default_rng(seed).uniform(0, 180))
    for a in (angle, 0.0, 60.0, 90.0, 180.0):
        assert_crease_equal(v, f, uv if seed % 2 else None, a)


@pytest.mark.parametrize("angle, count", [(0, 24), (30, 24), (60, 24), (89.9, 24), (90, 8),
                                          (100, 8), (180, 8)])
def test_cube_splits_at_its_edges_below_90_degrees(angle, count):
    box = trimesh.creation.box()
    v, f = np.asarray(box.vertices), np.asarray(box.faces, dtype=np.int64)
    nv, nf, nn, _ = assert_crease_equal(v, f, None, angle)
    assert len(nv) == count
    if count == 24:      # flat: every corner's normal is its face's
        np.testing.assert_allclose(nn[nf.reshape(-1)], np.repeat(M.face_normals(v, f), 3, axis=0),
                                   atol=1e-15)


@pytest.mark.parametrize("angle", [1.0, 60.0, 180.0])
def test_sphere_is_smooth_and_not_split(angle):
    s = trimesh.creation.icosphere(subdivisions=3)
    v, f = np.asarray(s.vertices), np.asarray(s.faces, dtype=np.int64)
    nv, nf, nn, _ = assert_crease_equal(v, f, None, angle)
    if angle > 10:
        assert len(nv) == len(v) and np.array_equal(nv, v) and np.array_equal(nf, f)
        assert np.einsum("ij,ij->i", nn, v / np.linalg.norm(v, axis=1, keepdims=True)).min() > 0.999


def test_blocks_do_not_change_results(monkeypatch):
    """Per-face work done in blocks of 7 faces equals the one-block result, bit for bit."""
    s = trimesh.creation.icosphere(subdivisions=2)
    v, f = np.asarray(s.vertices) * 3.7, np.asarray(s.faces, dtype=np.int64)
    whole = face_geometry(v, f), degenerate_faces(v, f), crease_normals(v, f, None, 45.0)
    monkeypatch.setattr(face_blocks, "BLOCK", 7)
    blocked = face_geometry(v, f), degenerate_faces(v, f), crease_normals(v, f, None, 45.0)
    assert all(np.array_equal(a, b) for a, b in zip(whole[0], blocked[0]))
    assert np.array_equal(whole[1], blocked[1])
    assert all(np.array_equal(a, b) for a, b in zip(whole[2][:3], blocked[2][:3]))
    assert np.array_equal(face_geometry(v, f)[0], M.face_normals(v, f))
    assert np.array_equal(face_geometry(v, f)[1], M._corner_angles(v[f]))


def test_uv_seam_is_no_crease_and_keeps_its_uvs():
    """A grid with a UV seam down its middle: positions shared across the seam get one
    normal (the seam is not a crease), vertices stay split by UV."""
    x, y = np.meshgrid(np.linspace(0, 1, 5), np.linspace(0, 1, 5))
    z = 0.2 * np.sin(3 * x) * np.cos(2 * y)
    v = np.stack([x.ravel(), y.ravel(), z.ravel()], 1)
    i = np.arange(20).reshape(4, 5)[:, :4].ravel()
    f = np.concatenate([np.stack([i, i + 1, i + 6], 1), np.stack([i, i + 6, i + 5], 1)]).astype(np.int64)
    # duplicate the column x = 0.5 with other UVs, for the faces on its right
    col = np.flatnonzero(np.isclose(v[:, 0], 0.5))
    v2 = np.concatenate([v, v[col]])
    uv = np.concatenate([v[:, :2], v[col, :2] + [0.5, 0]])
    remap = np.arange(len(v))
    remap[col] = len(v) + np.arange(len(col))
    right = v[f].mean(axis=1)[:, 0] > 0.5
    f2 = f.copy()
    f2[right] = remap[f[right]]
    nv, nf, nn, nuv = assert_crease_equal(v2, f2, uv, 60.0)
    assert len(nv) == len(v2)
    a, b = nn[nf.reshape(-1)], nv[nf.reshape(-1)]
    for c in col:   # both copies of a seam position carry one normal
        assert len(np.unique(a[(b == v[c]).all(axis=1)], axis=0)) == 1


def reference_groups(*arrays):
    """(first, inverse) of unique_rows by its definition, from the seed's byte-wise unique:
    groups numbered by first row."""
    cols = [np.asarray(a, dtype=np.float64).reshape(len(a), -1) for a in arrays]
    ref_first, ref_inverse = M._unique_rows(np.concatenate(cols, axis=1))
    order = np.argsort(ref_first)
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    return ref_first[order], rank[ref_inverse]


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("hash_kind", ["good", "two_bits", "first_column"])
@pytest.mark.parametrize("duplicates", ["many", "few", "none"])
def test_unique_rows_equals_the_definition_on_every_path(seed, hash_kind, duplicates):
    """Dense duplicates (the labelled path), a few (the exact sort of those rows only), none
    (the early exit); hashes that collide in runs of interleaved different rows (runs split
    exactly) or along one column: always the groups of the byte-wise unique."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 3000))
    if duplicates == "many":
        v = rng.integers(0, 4, (n, 3)).astype(np.float64)
    elif duplicates == "few":
        v = rng.normal(size=(n, 3))
        k = max(1, n // 40)
        v[rng.integers(0, n, k)] = v[rng.integers(0, n, k)]
    else:
        v = rng.normal(size=(n, 3))
    v[rng.random(n) < 0.1] *= -0.0                       # -0.0 equals 0.0
    uv = rng.integers(0, 2, (n, 2)).astype(np.float64) * (duplicates == "many")
    hashes = {"good": rows._hash,
              "two_bits": lambda cols: (cols[0].view(np.uint64) & np.uint64(3)) << np.uint64(62),
              "first_column": lambda cols: cols[0].view(np.uint64) * np.uint64(0x9E3779B97F4A7C15)}
    first, inverse = unique_rows(v, uv, hash_fn=hashes[hash_kind])
    want_first, want_inverse = reference_groups(v, uv)
    assert first.dtype == np.int64 and inverse.dtype == np.int64
    assert np.array_equal(first, want_first) and np.array_equal(inverse, want_inverse)


def test_unique_rows_of_float32_soups_and_int_columns():
    """An STL-like soup (each position repeated in several triangles, float32 values) and
    integer columns next to float ones: the byte-wise unique's groups."""
    rng = np.random.default_rng(7)
    pos = rng.random((500, 3)).astype(np.float32).astype(np.float64)
    soup = pos[rng.integers(0, 500, 6000)]
    first, inverse = unique_rows(soup)
    want = reference_groups(soup)
    assert np.array_equal(first, want[0]) and np.array_equal(inverse, want[1])
    ids = rng.integers(0, 3, 6000)
    first, inverse = unique_rows(ids, soup)
    want = reference_groups(ids, soup)
    assert np.array_equal(first, want[0]) and np.array_equal(inverse, want[1])
