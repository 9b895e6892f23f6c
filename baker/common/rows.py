"""Equal rows of arrays side by side, found fast and exactly (`unique_rows`): welding vertices,
corners of the bundle's mesh.glb, positions of crease normals.

Equal rows are found by a 64-bit hash of the rows' bits, whose high bits are packed with the row
index in one uint64 and sorted by value (numpy's SIMD sort, ~8x an argsort), instead of
np.unique on a void view (a byte-wise sort).  Every row is then compared with its group's first
row, in file order (cache-friendly: equal rows of a mesh lie near each other); rows of one hash
that differ (a collision) are grouped by an exact lexsort of those rows alone.  Mostly distinct
rows (a welded mesh) skip the labelling: only the rows sharing a hash are sorted exactly.
Same groups as np.unique over the rows' bytes (tests/baker/meshes/test_mesh_ops.py keeps that reference).
"""

from __future__ import annotations

import numpy as np

_MIX = np.uint64(0x9E3779B97F4A7C15)
_MIX2 = np.uint64(0xBF58476D1CE4E5B9)
_CHUNK = 1 << 18              # rows per chunk of elementwise work on long arrays (cache-sized)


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
    counts as 0.0), as baker.meshes.load._unique_rows, whose groups are numbered in byte order.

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
