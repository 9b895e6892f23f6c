"""Fast, memory-lean versions of the loader's mesh steps (issue 12: 10M triangles in ≤ 20 s and
≤ 3 GB): `weld`, `degenerate_faces`, `drop_unused` and `crease_normals`, drop-in for the
seed's baker.mesh `weld`, `degenerate_faces`, `_drop_unused` and `crease_normals` (kept in
tests/test_mesh_ops.py as the reference).

Same inputs, same outputs: `weld`, `degenerate_faces` and `drop_unused` give arrays equal bit
for bit to the seed's; `crease_normals` gives the same vertices, normals, UVs and faces up to
the ORDER of its output vertices (faces stay in input order, their corners too): here the new
vertices are sorted by (input vertex, first face corner that uses it), where the seed's
follow np.unique's byte order.  Every corner's vertex position, UV and normal are equal bit for
bit (tests/test_mesh_ops.py checks it).

How they are faster:
  * equal rows are found by a 64-bit hash of the rows' bits, whose high bits are packed with
    the row index in one uint64 and sorted by value (numpy's SIMD sort, ~8x an argsort),
    instead of np.unique on a void view (a byte-wise sort).  Every row is then compared with
    its group's first row, in file order (cache-friendly: equal rows of a mesh lie near each
    other); rows of one hash that differ (a collision) are grouped by an exact lexsort of
    those rows alone.  Mostly distinct rows (a welded mesh) skip the labelling: only the rows
    sharing a hash are sorted exactly;
  * per-face work (normals, corner angles, areas) runs in blocks of faces on WORKERS threads
    (numpy releases the GIL), so no (m, 3, 3) array of corner positions exists at once;
  * crease normals: a position whose face normals all lie within half the crease angle
    (less a margin far above rounding) of its normalised angle-weighted sum has every pair
    of faces within the crease angle, so each of its corners gets that whole sum (computed
    once, by bincount, in the order baker.mesh sums it, so the result is the same bit for
    bit); only the other positions (creases, cones wider than the angle, zero sums) take
    baker.mesh's pair-by-pair path.  Per-corner normals are stored only for those corners.

Length: about 500 lines, because crease_normals' fast path needs its exact pair path beside it
(for crease positions) and the output-vertex bookkeeping that keeps baker.mesh's results, and
unique_rows its three paths (many equal rows, few, collisions); each helper is used by the
functions next to it and nowhere else.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

BLOCK = 1 << 17               # faces per block of per-face work (~30 MB of temporaries each)
WORKERS = min(os.cpu_count() or 1, 8)     # threads for the blocks (numpy releases the GIL)
_MIX = np.uint64(0x9E3779B97F4A7C15)
_MIX2 = np.uint64(0xBF58476D1CE4E5B9)
_CHUNK = 1 << 18              # rows per chunk of elementwise work on long arrays (cache-sized)


# ---------------------------------------------------------------------------- equal rows

def _columns(arrays) -> list[np.ndarray]:
    """The rows' 64-bit integer matrices, (n, k) each (floats as bits, -0.0 as 0.0)."""
    mats = []
    for a in arrays:
        a = np.asarray(a)
        if a.ndim == 1:
            a = a[:, None]
        if a.dtype.kind == "f":
            a = np.ascontiguousarray(a, dtype=np.float64)
            if (a.view(np.int64) == np.iinfo(np.int64).min).any():    # the bits of -0.0
                a = a + 0.0                         # -0.0 + 0.0 is +0.0 (else no copy)
            a = a.view(np.int64)
        else:
            a = a.astype(np.int64, copy=False)
        mats.append(a)
    return mats


def _hash(cols: list[np.ndarray]) -> np.ndarray:
    """A 64-bit hash of the rows (its high bits are what the sort uses: well mixed)."""
    h = np.full(len(cols[0]), 0x243F6A8885A308D3, dtype=np.uint64)
    for c in cols:                                  # strided columns: no copies
        h ^= c.view(np.uint64)
        h *= _MIX
        h ^= h >> np.uint64(29)
    h *= _MIX2
    h ^= h >> np.uint64(32)
    return h


def _hash_runs(cols: list[np.ndarray], hash_fn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(order, starts, same): the rows sorted by hash, ties by row index (the hash's high bits
    and the row index, packed in one uint64, sorted by value: numpy's SIMD sort, ~8x an
    argsort); starts: where each run of one hash begins; same[i]: sorted rows i, i+1 share
    a hash."""
    n = len(cols[0])
    bits = max(1, (n - 1).bit_length())
    mask = np.uint64((1 << bits) - 1)
    key = np.empty(n, dtype=np.uint64)
    for lo in range(0, n, _CHUNK):                 # in chunks: the temporaries stay in cache
        hi = min(lo + _CHUNK, n)
        part = key[lo:hi]
        part[:] = hash_fn([c[lo:hi] for c in cols])
        part &= ~mask
        part |= np.arange(lo, hi, dtype=np.uint64)
    key.sort()
    same = np.empty(max(n - 1, 0), dtype=bool)
    for lo in range(0, n, _CHUNK):
        hi = min(lo + _CHUNK, n)
        np.less_equal(key[lo + 1:hi + 1] ^ key[lo:min(hi, n - 1)], mask, out=same[lo:hi])
    key &= mask                                     # the row indices, in place
    return key.view(np.int64), np.flatnonzero(np.r_[True, ~same]), same


def unique_rows(*arrays, hash_fn=_hash) -> tuple[np.ndarray, np.ndarray]:
    """(first, inverse) of the rows formed by the arrays side by side (each (n,) or (n, k)):
    first[g] = index of group g's first row, ascending (groups numbered by first
    appearance); inverse[i] = group of row i.  Rows equal bit for bit are one (floats: -0.0
    counts as 0.0), as baker.mesh._unique_rows, whose groups are numbered in byte order.

    Rows of one hash are taken as one group, then every row is compared with its group's
    first row in file order (equal rows of a mesh lie near each other: cache-friendly
    gathers); a run of one hash holding different rows (a collision) is split exactly."""
    mats = _columns(arrays)
    cols = [m[:, k] for m in mats for k in range(m.shape[1])]
    n = len(cols[0])
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    order, starts, same = _hash_runs(cols, hash_fn)
    if len(starts) == n:                  # all hashes distinct: each row its own group
        ids = np.arange(n, dtype=np.int64)
        return ids, ids.copy()
    in_run = np.zeros(n, dtype=bool)                # sorted rows sharing their hash
    in_run[:-1] = same
    in_run[1:] |= same
    del same
    pos = np.flatnonzero(in_run)
    del in_run
    if len(pos) <= n // 8:                          # mostly distinct rows: group those alone
        return _few_equal(cols, order[pos], n)
    del pos
    runs = len(starts)
    rank, first = _by_first(order[starts], n)       # runs numbered by their first row
    label = np.empty(n, dtype=np.int64)             # each row's run (by first appearance)
    label[order] = np.repeat(rank, np.diff(np.r_[starts, n]))
    del order, starts, rank
    wrong = np.zeros(n, dtype=bool)                 # rows unequal to their run's first row
    for lo in range(0, n, _CHUNK):
        hi = min(lo + _CHUNK, n)
        rep = first[label[lo:hi]]
        for m in mats:
            for k in range(m.shape[1]):
                wrong[lo:hi] |= m[rep, k] != m[lo:hi, k]
    if not wrong.any():
        return first, label
    bad_run = np.zeros(runs, dtype=bool)            # collisions: split those runs exactly
    bad_run[label[wrong]] = True
    rows, new = _sorted_exactly(cols, np.flatnonzero(bad_run[label]))
    label[rows] = runs + np.cumsum(new) - 1
    first = np.concatenate([first, rows[new]])
    first[np.flatnonzero(bad_run)] = n              # emptied runs: ranked last, never used
    rank, first = _by_first(first, n)
    return first[first < n], rank[label]


def _sorted_exactly(cols: list[np.ndarray], rows: np.ndarray):
    """(rows ordered by their values, ties by row index; new[i]: row i starts a group of
    equal rows) for ascending `rows`: the exact sort of the rows a hash cannot tell apart."""
    sub = [c[rows] for c in cols]
    lex = np.lexsort([rows] + sub[::-1])            # by row value, ties by row index
    new = np.r_[True, np.zeros(len(rows) - 1, dtype=bool)]
    for c in sub:
        cs = c[lex]
        new[1:] |= cs[1:] != cs[:-1]
    return rows[lex], new


def _few_equal(cols: list[np.ndarray], rows: np.ndarray, n: int):
    """unique_rows' (first, inverse) where only `rows` (those sharing a hash) may equal
    others: they are sorted exactly, the rest are each a group of one."""
    rows, new = _sorted_exactly(cols, np.sort(rows))
    first_of = np.arange(n, dtype=np.int64)         # each row's group's first row
    first_of[rows] = np.repeat(rows[new], np.diff(np.r_[np.flatnonzero(new), len(rows)]))
    is_first = first_of == np.arange(n)
    rank = np.cumsum(is_first, dtype=np.int64)
    rank -= 1
    return np.flatnonzero(is_first), rank[first_of]


def _by_first(first: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(rank, sorted first) of groups given by their first rows (distinct, ≤ n: n sorts last
    of all): rank[g] = g's place in ascending first."""
    g = len(first)
    bits = max(1, n.bit_length(), (g - 1).bit_length())
    rank = np.empty(g, dtype=np.int64)
    if 2 * bits <= 64:                              # sort (first, group) packed: SIMD sort
        packed = first.astype(np.uint64) << np.uint64(bits)
        packed |= np.arange(g, dtype=np.uint64)
        packed.sort()
        rank[(packed & np.uint64((1 << bits) - 1)).astype(np.intp)] = np.arange(g)
        return rank, (packed >> np.uint64(bits)).astype(np.int64)
    by_first = np.argsort(first, kind="stable")
    rank[by_first] = np.arange(g)
    return rank, first[by_first].astype(np.int64)


# ---------------------------------------------------------------------------- weld, drop

def weld(vertices, faces, normals=None, uvs=None):
    """Merge vertices exactly equal in position and in every attribute present (the file's
    vertex order kept: each group sits where its first vertex was).  = baker.mesh.weld."""
    arrays = [vertices] + [a for a in (normals, uvs) if a is not None]
    first, inverse = unique_rows(*arrays)
    if len(first) == len(vertices):
        return vertices, faces, normals, uvs
    return (vertices[first], inverse[faces],
            None if normals is None else normals[first],
            None if uvs is None else uvs[first])


def drop_unused(vertices, faces, normals, uvs):
    """Remove vertices no face uses (faces renumbered, order kept).  = baker.mesh._drop_unused."""
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.reshape(-1)] = True
    if used.all():
        return vertices, faces, normals, uvs
    remap = np.cumsum(used, dtype=np.int64) - 1
    return (vertices[used], remap[faces], None if normals is None else normals[used],
            None if uvs is None else uvs[used])


# ---------------------------------------------------------------------------- per-face work

def _blocks(m: int):
    for lo in range(0, m, BLOCK):
        yield lo, min(lo + BLOCK, m)


def _each_block(m: int, work) -> None:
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
    """(m, 3) unit geometric normals (zero for zero area) = baker.mesh.face_normals, in blocks."""
    return face_geometry(vertices, faces)[0]


def corner_angles(vertices, faces) -> np.ndarray:
    """(m, 3) interior angle at each corner = baker.mesh._corner_angles(vertices[faces])."""
    return face_geometry(vertices, faces)[1]


def face_geometry(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """(face normals, corner angles) in one pass over the faces, equal bit for bit to
    baker.mesh's face_normals and _corner_angles: the three edges are formed once (a corner's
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

    _each_block(m, work)
    return fn, angles


def degenerate_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) bool: a repeated vertex index, or an area negligible against the mesh size (the
    used vertices' bounding-box diagonal).  = baker.mesh.degenerate_faces."""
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

    _each_block(m, work)
    return repeated | tiny


# ---------------------------------------------------------------------------- crease normals

def _index_dtype(n: int):
    return np.int32 if n < 2 ** 31 - 1 else np.int64


def _pair_sums(vertices, faces, corners, corner_pos, fn, cos_crease):
    """baker.mesh's pair-by-pair sums for the given corners (ascending corner ids, all the
    corners of their positions): acc[i] = Σ fn[f_j] w_j over corners j at corner i's position
    whose face is within the crease angle of i's (or is i's face), summed in the same order.
    The corner angles w are recomputed for these corners' faces (the same values)."""
    face_ids = np.unique(corners // 3)
    w_local = face_geometry(vertices, faces[face_ids])[1]
    w = w_local[np.searchsorted(face_ids, corners // 3), corners % 3]   # w of corners[i]
    pos = corner_pos[corners]
    order = np.argsort(pos, kind="stable")          # local ids, by position, then corner id
    sorted_pos = pos[order]
    starts = np.flatnonzero(np.r_[True, sorted_pos[1:] != sorted_pos[:-1]])
    sizes = np.diff(np.r_[starts, len(order)])
    acc = np.zeros((len(corners), 3))
    group_of = np.repeat(np.arange(len(starts)), sizes)
    pair_counts = sizes[group_of]
    cum = np.cumsum(pair_counts)
    chunk = 4_000_000
    lo = 0
    while lo < len(order):
        base = cum[lo - 1] if lo else 0
        hi = max(int(np.searchsorted(cum, base + chunk, side="right")), lo + 1)
        idx = np.arange(lo, hi)
        counts = pair_counts[idx]
        i_sorted = np.repeat(idx, counts)
        within = np.arange(len(i_sorted)) - np.repeat(np.cumsum(counts) - counts, counts)
        j_sorted = starts[group_of[i_sorted]] + within
        li, lj = order[i_sorted], order[j_sorted]
        fi, fj = corners[li] // 3, corners[lj] // 3
        ok = np.einsum("ij,ij->i", fn[fi], fn[fj]) >= cos_crease - 1e-12
        ok |= fi == fj
        contrib = fn[fj[ok]] * w[lj[ok]][:, None]
        for k in range(3):
            acc[:, k] += np.bincount(li[ok], weights=contrib[:, k], minlength=len(corners))
        lo = hi
    return acc


def _unit_or(acc, fallback):
    length = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.where(length > 1e-300, acc / np.maximum(length, 1e-300), fallback)


def crease_normals(vertices, faces, uvs, crease_angle: float = 60.0):
    """Angle-weighted smooth normals with a crease angle; vertices split where needed.
    = baker.mesh.crease_normals up to the order of the output vertices (see the module doc):
    returns (vertices, faces, normals, uvs)."""
    m = len(faces)
    n_vert = len(vertices)
    itype = _index_dtype(max(3 * m, n_vert) + 1)
    _, pos_of_v = unique_rows(vertices)
    pos_of_v = pos_of_v.astype(itype)
    n_pos = int(pos_of_v.max()) + 1 if len(pos_of_v) else 0
    corner_v = faces.reshape(-1)                                    # a view
    corner_pos = pos_of_v[corner_v].astype(np.intp)       # intp: bincount takes it uncopied
    cos_crease = float(np.cos(np.radians(float(crease_angle))))
    threshold = cos_crease - 1e-12
    fn, w = face_geometry(vertices, faces)
    zero_face = ~fn.any(axis=1)                                     # zero-area faces: fn = 0

    # each position's whole angle-weighted sum, in corner order (baker.mesh's order), made
    # unit in place (positions with a zero sum keep a flag: their corners take the exact path)
    pos_normal = np.empty((n_pos, 3))

    def position_sum(k):                      # the three sums on threads (bincount frees the GIL)
        pos_normal[:, k] = np.bincount(corner_pos, weights=(fn[:, k:k + 1] * w).reshape(-1),
                                       minlength=n_pos)

    if WORKERS > 1 and m > BLOCK:
        with ThreadPoolExecutor(3) as pool:
            list(pool.map(position_sum, range(3)))
    else:
        for k in range(3):
            position_sum(k)
    del w                                     # recomputed below for the few faces that need it
    tlen = np.linalg.norm(pos_normal, axis=1)
    ok = tlen > 1e-300
    pos_normal /= np.maximum(tlen, 1e-300)[:, None]
    del tlen
    bad_pos = _wide_positions(fn, corner_pos, zero_face, pos_normal, ok, crease_angle, threshold)
    bad_pos |= ~ok

    # special corners: their normal is not their position's (a wide position, a zero face)
    special = bad_pos[corner_pos]
    special |= np.repeat(zero_face, 3)
    sc = np.flatnonzero(special).astype(itype)                      # ascending
    sc_n = np.empty((len(sc), 3))
    on_bad = bad_pos[corner_pos[sc]]
    if on_bad.any():
        bad_corners = np.flatnonzero(bad_pos[corner_pos]).astype(itype)
        acc = _pair_sums(vertices, faces, bad_corners, corner_pos, fn, cos_crease)
        where = np.searchsorted(bad_corners, sc[on_bad])
        sc_n[on_bad] = _unit_or(acc[where], fn[sc[on_bad] // 3])
        del acc, bad_corners
    zero_good = ~on_bad                                             # zero faces, good positions
    if zero_good.any():
        zc = sc[zero_good]
        if threshold <= 0.0:           # every face passes a zero face's test: the whole sum
            zp = corner_pos[zc]        # (= the unit position sum; ok is true on good positions)
            sc_n[zero_good] = pos_normal[zp]
        else:                          # only zero faces pass: a zero sum, the zero normal
            sc_n[zero_good] = fn[zc // 3]
    del corner_pos, bad_pos
    return _split_vertices(vertices, uvs, faces, corner_v, special, sc, sc_n,
                           pos_normal[pos_of_v], itype)


def _wide_positions(fn, corner_pos, zero_face, pos_normal, ok, crease_angle,
                    threshold) -> np.ndarray:
    """(n_pos,) bool: positions not proven to have every pair of (non-zero) faces within the
    crease angle.  Proof: every face normal within half the angle, less 1e-6 rad, of one unit
    vector (the position's normal; the angle between two faces is at most the sum of theirs
    to it; the margin is far above rounding, and baker.mesh's test allows 1e-12 more)."""
    m = len(fn)
    n_pos = len(pos_normal)
    if threshold <= -1.0:
        return np.zeros(n_pos, dtype=bool)
    half = np.radians(float(crease_angle)) / 2 - 1e-6
    if half < 5e-4:
        return np.ones(n_pos, dtype=bool)
    cols = [np.where(ok, pos_normal[:, k], 0.0) for k in range(3)]    # contiguous: fast takes
    limit = np.cos(half)
    outside = np.empty((m, 3), dtype=bool)
    pos3 = corner_pos.reshape(m, 3)

    def work(lo, hi):
        dots = fn[lo:hi, 0:1] * cols[0][pos3[lo:hi]]
        dots += fn[lo:hi, 1:2] * cols[1][pos3[lo:hi]]
        dots += fn[lo:hi, 2:3] * cols[2][pos3[lo:hi]]
        outside[lo:hi] = dots < limit

    _each_block(m, work)
    outside[zero_face] = False
    return np.bincount(corner_pos[outside.reshape(-1)], minlength=n_pos) > 0


def _split_vertices(vertices, uvs, faces, corner_v, special, sc, sc_n, normal_of_v, itype):
    """One output vertex per (input vertex, quantised corner normal), as baker.mesh: plain
    corners take their vertex's position normal, special corners (sc, normals sc_n) their own;
    a group's normal is its first corner's.  Output sorted by (input vertex, first corner)."""
    m = len(faces)
    n_vert = len(vertices)
    has_plain = np.zeros(n_vert, dtype=bool)
    has_plain[corner_v[~special]] = True
    rec_v = np.flatnonzero(has_plain).astype(itype)                 # one record per such vertex
    sv = corner_v[sc]
    if len(sc) == 0:                                                # nothing split: fast path
        remap = np.full(n_vert, -1, dtype=np.int64)
        remap[rec_v] = np.arange(len(rec_v))
        return (vertices[rec_v], remap[faces], normal_of_v[rec_v],
                None if uvs is None else uvs[rec_v])
    has_special = np.zeros(n_vert, dtype=bool)
    has_special[sv] = True
    # first plain corner of the vertices that also have special corners (the others need none)
    rec_c = np.zeros(len(rec_v), dtype=np.int64)
    both = has_special[rec_v]
    if both.any():
        mixed_plain = np.flatnonzero(~special & has_special[corner_v])
        first = np.full(n_vert, 3 * m, dtype=np.int64)
        np.minimum.at(first, corner_v[mixed_plain], mixed_plain)
        rec_c[both] = first[rec_v[both]]
        del first, mixed_plain
    all_v = np.concatenate([rec_v.astype(np.int64), sv.astype(np.int64)])
    all_c = np.concatenate([rec_c, sc.astype(np.int64)])
    all_n = np.concatenate([normal_of_v[rec_v], sc_n])
    idx = np.flatnonzero(has_special[all_v])                        # records that may merge
    group = np.arange(len(all_v))
    keep = np.ones(len(all_v), dtype=bool)
    by_corner = idx[np.argsort(all_c[idx], kind="stable")]
    q = np.round(all_n[by_corner] * 1e9).astype(np.int64)
    first, inverse = unique_rows(all_v[by_corner], q)
    keep[idx] = False
    keep[by_corner[first]] = True
    group[by_corner] = by_corner[first][inverse]
    kept = np.flatnonzero(keep)
    out = kept[np.argsort(all_v[kept] * (3 * m + 1) + all_c[kept], kind="stable")]
    new_id = np.empty(len(all_v), dtype=np.int64)
    new_id[out] = np.arange(len(out))
    rec_id = new_id[group]                                          # output vertex of each record
    plain_record = np.full(n_vert, -1, dtype=np.int64)
    plain_record[rec_v] = rec_id[:len(rec_v)]
    corner_out = plain_record[corner_v]
    corner_out[sc] = rec_id[len(rec_v):]
    out_v = all_v[out]
    return (vertices[out_v], corner_out.reshape(m, 3), all_n[out],
            None if uvs is None else uvs[out_v])
