"""Crease normals: angle-weighted smooth normals with a crease angle, vertices split where
their corners disagree (a cube stays flat, a sphere is smooth).

Each face corner averages the normals of the faces around its position that lie within the
crease angle of its own face.  Fast path: a position whose face normals all lie within half the
crease angle (less a margin far above rounding) of its normalised angle-weighted sum has every
pair of faces within the crease angle, so each of its corners gets that whole sum (computed
once, by bincount, in corner order); only the other positions (creases, cones wider than the
angle, zero sums) take the pair-by-pair path (`_pair_sums`), which sums in the same order up
to PAIR_LIMIT corners a position; larger ones (a cone's apex) sum through a tree of cells on the
sphere (`_cap_sums`), linear in corners, equal but for rounding (the pair-by-pair sum is
quadratic: 65 s for a cone of 24 k sections; tests/baker/meshes/test_normals_valence.py).
Per-corner normals are stored only for those corners.  Every corner's position, UV and normal
equal the plain pair-by-pair algorithm's bit for bit below PAIR_LIMIT
(tests/baker/meshes/test_mesh_ops.py keeps it); the new vertices are ordered by (input vertex, first face corner that uses it).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ..common.rows import unique_rows
from . import faces as face_blocks
from .faces import face_geometry


def _index_dtype(n: int):
    return np.int32 if n < 2 ** 31 - 1 else np.int64


#: positions with more corners than this take the cap-sum tree (`_cap_sums`), not all pairs
PAIR_LIMIT = 128


def _pair_sums(vertices, faces, corners, corner_pos, fn, cos_crease):
    """baker.meshes.load's pair-by-pair sums for the given corners (ascending corner ids, all the
    corners of their positions): acc[i] = Σ fn[f_j] w_j over corners j at corner i's position
    whose face is within the crease angle of i's (or is i's face), summed in the same order at
    positions of up to PAIR_LIMIT corners; larger ones (a cone's apex) take `_cap_sums`, linear
    in corners, equal but for the order of summation.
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
    rows = np.flatnonzero(pair_counts <= PAIR_LIMIT)    # sorted rows of the small positions
    cum = np.cumsum(pair_counts[rows])
    chunk = 4_000_000
    lo = 0
    while lo < len(rows):
        base = cum[lo - 1] if lo else 0
        hi = max(int(np.searchsorted(cum, base + chunk, side="right")), lo + 1)
        idx = rows[lo:hi]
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
    for g in np.flatnonzero(sizes > PAIR_LIMIT):
        local = order[starts[g]:starts[g] + sizes[g]]
        f = corners[local] // 3
        acc[local] = _cap_sums(fn[f], fn[f] * w[local][:, None], f, cos_crease - 1e-12)
    return acc


_LEVELS = tuple(0.5 / 4 ** k for k in range(6))   # cell sizes of the nested grids, 1/2 to 1/2048
_PAIRS = 2_000_000                                 # (query, cell or member) pairs at a time


def _cap_sums(n, v, face, threshold):
    """acc[i] = Σ v_j over members j with n_i·n_j ≥ threshold or face_j = face_i: the cap sums of
    one position's corners, near-linear in s rather than O(s²) (a cone of 24 k sections: 0.4 s;
    quadratic only where most pairs lie within a finest cell of the cap's edge, and then in
    bounded pieces).  The unit normals are put in nested
    grids (cells of size 1/2, 1/8, ... 1/2048, exactly nested as powers of 2); each cell keeps its
    sum, centre and angular radius r.  A cell at angle a from a query lies wholly inside the cap
    of angle Θ = acos(threshold) when a + r < Θ − 1e-7 and wholly outside when a − r > Θ + 1e-7
    (the triangle inequality; the margin is far above acos's rounding, which is below 2e-8), so
    only the cells across the cap's edge are opened, and only the finest of those test their
    members with the exact rule.  A zero normal (a zero-area face) adds nothing; as a query it
    takes every member when 0 ≥ threshold and none otherwise, as the exact rule does."""
    s = len(n)
    acc = np.zeros((s, 3))
    live = n.any(axis=1)
    if not live.any():
        return acc
    if threshold <= 0.0:
        acc[~live] = v[live].sum(axis=0)
    theta = float(np.arccos(np.clip(threshold, -1.0, 1.0)))
    members = np.flatnonzero(live)
    keys = [np.floor(n[members] / h).astype(np.int64) for h in _LEVELS]
    flat = [(k[:, 0] * 8192 + k[:, 1]) * 8192 + k[:, 2] for k in keys]    # |k| <= 2049
    by_cell = np.lexsort(flat[::-1])
    srt = members[by_cell]
    fine = [f[by_cell] for f in flat]
    mn, mv, mf = n[srt], v[srt], face[srt]
    cells = []                                  # per level: starts, ends, sum, centre, radius
    for f in fine:
        st = np.flatnonzero(np.r_[True, f[1:] != f[:-1]])
        en = np.r_[st[1:], len(f)]
        total = np.add.reduceat(mv, st, axis=0)
        centre = np.add.reduceat(mn, st, axis=0)
        centre /= np.maximum(np.linalg.norm(centre, axis=1, keepdims=True), 1e-300)
        cell_of = np.repeat(np.arange(len(st)), en - st)
        ang = np.arccos(np.clip(np.einsum("ij,ij->i", mn, centre[cell_of]), -1.0, 1.0))
        cells.append((st, en, total, centre, np.maximum.reduceat(ang, st) + 1e-9))

    def descend(q, c, level):
        """Pairs (query q, cell c of `level`): whole cells inside added, edge cells opened into
        their children (or, past the finest, their members, tested exactly), a piece of at most
        _PAIRS pairs at a time, so memory stays bounded even where every pair is on an edge."""
        if level == len(cells):
            ok = np.einsum("ij,ij->i", n[q], mn[c]) >= threshold
            ok |= face[q] == mf[c]
            for k in range(3):
                acc[:, k] += np.bincount(q[ok], weights=mv[c[ok], k], minlength=s)
            return
        st, en, total, centre, radius = cells[level]
        a = np.arccos(np.clip(np.einsum("ij,ij->i", n[q], centre[c]), -1.0, 1.0))
        inside = a + radius[c] < theta - 1e-7
        edge = ~inside & (a - radius[c] <= theta + 1e-7)
        for k in range(3):
            acc[:, k] += np.bincount(q[inside], weights=total[c[inside], k], minlength=s)
        q, c = q[edge], c[edge]
        if level + 1 < len(cells):                  # open the edge cells into their children
            child = cells[level + 1][0]
            lo = np.searchsorted(child, st[c])
            count = np.searchsorted(child, en[c]) - lo
        else:                                       # the finest: open into members
            lo, count = st[c], en[c] - st[c]
        cum = np.cumsum(count)
        i = 0
        while i < len(q):
            base = int(cum[i - 1]) if i else 0
            j = max(int(np.searchsorted(cum, base + _PAIRS, side="right")), i + 1)
            k = count[i:j]
            qq = np.repeat(q[i:j], k)
            cc = np.repeat(lo[i:j], k) + (np.arange(len(qq)) - np.repeat(np.cumsum(k) - k, k))
            descend(qq, cc, level + 1)
            i = j

    queries = np.flatnonzero(live)
    top = len(cells[0][0])
    step = max(1, _PAIRS // top)
    for q0 in range(0, len(queries), step):
        chunk = queries[q0:q0 + step]
        descend(np.repeat(chunk, top), np.tile(np.arange(top), len(chunk)), 0)
    return acc


def _unit_or(acc, fallback):
    length = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.where(length > 1e-300, acc / np.maximum(length, 1e-300), fallback)


def crease_normals(vertices, faces, uvs, crease_angle: float = 60.0):
    """Angle-weighted smooth normals with a crease angle; vertices split where needed.
    = baker.meshes.load.crease_normals up to the order of the output vertices (see the module doc):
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

    # each position's whole angle-weighted sum, in corner order (baker.meshes.load's order), made
    # unit in place (positions with a zero sum keep a flag: their corners take the exact path)
    pos_normal = np.empty((n_pos, 3))

    def position_sum(k):                      # the three sums on threads (bincount frees the GIL)
        pos_normal[:, k] = np.bincount(corner_pos, weights=(fn[:, k:k + 1] * w).reshape(-1),
                                       minlength=n_pos)

    if face_blocks.WORKERS > 1 and m > face_blocks.BLOCK:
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
    to it; the margin is far above rounding, and baker.meshes.load's test allows 1e-12 more)."""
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

    face_blocks.each_block(m, work)
    outside[zero_face] = False
    return np.bincount(corner_pos[outside.reshape(-1)], minlength=n_pos) > 0


def _split_vertices(vertices, uvs, faces, corner_v, special, sc, sc_n, normal_of_v, itype):
    """One output vertex per (input vertex, quantised corner normal), as baker.meshes.load: plain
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
