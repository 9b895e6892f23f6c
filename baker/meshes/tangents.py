"""MikkTSpace tangents per face corner: the tangent frame glTF specifies for a primitive
without a TANGENT attribute, so that a tangent-space map baked here reads back in any engine.

This is Morten Mikkelsen's algorithm (mikktspace.c, as used by Blender, Unreal, Unity,
xNormal), for triangles, with its default angular threshold (180°), in vectorised numpy:

  1. Inputs are rounded to float32 (what a glTF holds).  Corners equal in position, normal
     and UV (bit for bit, -0 = +0) are one vertex: its id is the first such corner.
  2. A triangle with two equal corner positions is *degenerate*: it takes no part, and each
     of its corners later copies the result of the first good corner of the same vertex.
  3. Per triangle: first-order derivatives dP/ds, dP/dt from positions and UVs (Mikkelsen's
     eq. 18/19), normalised and oriented; orientation = sign of the UV area (positive:
     "orientation preserving").  A triangle whose UV area or derivative is zero (|x| ≤
     FLT_MIN) is "group with anything": it contributes nothing and joins the first group
     that reaches it, taking that group's orientation (MikkTSpace's one order dependency,
     reproduced: groups are visited in the order of their first corner).
  4. Triangles are neighbours across an edge of two vertex ids used in opposite directions
     (several: the k-th of one direction pairs with the k-th of the other, in face order, as
     mikktspace.c's sorted pairing does).  A *group* is a vertex's fan of corners joined
     through neighbours of one orientation.
  5. Each group's tangent: the sum over its corners of dP/ds projected onto the vertex
     normal's plane and normalised, weighted by the corner angle (edges projected too),
     normalised.  w = +1 for an orientation-preserving group, −1 otherwise.

Convention (glTF 2.0, MikkTSpace): bitangent = w · cross(N, T).  T follows +u (dP/du),
the bitangent +v (dP/dv) wherever the winding agrees with N (counter-clockwise seen from N).

Two departures, only where MikkTSpace has no tangent at all, so that every output is a unit
vector orthogonal to the normal (glTF requires a unit TANGENT): a zero sum (dP/du along N)
and a corner no group reached (a lone zero-UV-area fan) give the unit vector of x (or y
when x is along N) orthogonal to N; MikkTSpace leaves zero or (1, 0, 0) there.  Subgroups
(MikkTSpace's split of a vertex's fan where two projected derivatives are opposite, cos = -1
in float32) are reproduced; where the cosine is within float32 rounding of -1 the split can
differ from mikktspace.c's own float32 arithmetic.

Length: about 380 lines, because steps 1–5 are one pipeline over the same arrays, and the
one order-dependent step (3) must follow mikktspace.c exactly to give its answer.
"""

from __future__ import annotations

import numpy as np

FLT_MIN = float(np.finfo(np.float32).tiny)


def corner_tangents(vertices: np.ndarray, normals: np.ndarray, faces: np.ndarray,
                    corner_uvs: np.ndarray) -> np.ndarray:
    """(m, 3, 4) float64 MikkTSpace tangent per face corner: xyz unit and orthogonal to the
    vertex normal, w = ±1 the handedness (bitangent = w · cross(N, T)).

    vertices (n, 3), normals (n, 3) unit vertex normals, faces (m, 3) vertex indices,
    corner_uvs (m, 3, 2) the UV of each face corner in OpenGL's convention (v up, as
    baker.meshes.load holds them).  The result is glTF's TANGENT as it stands: MikkTSpace on glTF's
    own v-down UVs gives the same xyz and the opposite w, which glTF tools negate (three.js's
    computeMikkTSpaceTangents, negateSign=true), so that the bitangent points up the image
    (+v here) as glTF's OpenGL-convention normal textures want.
    """
    faces = np.asarray(faces, dtype=np.int64)
    m = len(faces)
    if m == 0:
        return np.zeros((0, 3, 4))
    vertices, normals = np.asarray(vertices), np.asarray(normals)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or normals.shape != vertices.shape:
        raise ValueError("corner_tangents: vertices and normals must both be (n, 3)")
    if np.shape(corner_uvs) != (m, 3, 2) or faces.shape != (m, 3):
        raise ValueError(f"corner_tangents: faces must be (m, 3) and corner_uvs (m, 3, 2), "
                         f"not {faces.shape} and {np.shape(corner_uvs)}")
    P = _f32(vertices)[faces]                                   # (m, 3, 3)
    N = _f32(normals)[faces]
    UV = _f32(corner_uvs)
    if not (np.isfinite(P).all() and np.isfinite(N).all() and np.isfinite(UV).all()):
        raise ValueError("corner_tangents: positions, normals and UVs must be finite")

    vid = _vertex_ids(vertices, normals, faces, UV)                          # (3m,)
    degenerate = ((P[:, 0] == P[:, 1]).all(1) | (P[:, 0] == P[:, 2]).all(1)
                  | (P[:, 1] == P[:, 2]).all(1))
    good = ~degenerate

    n = N.reshape(3 * m, 3)
    vos, vot, orient, any_group, s, t, angle = _per_corner(P, UV, n)
    any_group &= good
    solid = good & ~any_group                                   # contributes and seeds groups

    link_a, link_b = _corner_links(vid.reshape(m, 3), good)
    group, group_orient = _groups(m, link_a, link_b, solid, any_group, orient)

    tangent = _group_tangents(group, len(group_orient), np.repeat(solid, 3),
                              np.repeat(any_group, 3), s, t, angle)
    sign = np.full(3 * m, -1.0)                                 # MikkTSpace's default: w = -1
    assigned = group >= 0
    sign[assigned] = np.where(group_orient[group[assigned]], 1.0, -1.0)

    # degenerate triangles: each corner copies the first good corner of its vertex
    bad_corners = np.flatnonzero(np.repeat(degenerate, 3))
    if len(bad_corners) and good.any():
        good_corners = np.flatnonzero(np.repeat(good, 3))
        first_good = np.full(3 * m, -1, dtype=np.int64)
        gv = vid[good_corners]
        order = np.argsort(gv, kind="stable")
        gvo = gv[order]
        lead = np.r_[True, gvo[1:] != gvo[:-1]]
        first_good[gvo[lead]] = good_corners[order[lead]]
        src = first_good[vid[bad_corners]]
        ok = src >= 0
        tangent[bad_corners[ok]] = tangent[src[ok]]
        sign[bad_corners[ok]] = sign[src[ok]]

    tangent = _complete(tangent, n)
    return np.concatenate([tangent, sign[:, None]], axis=1).reshape(m, 3, 4)


def _f32(a) -> np.ndarray:
    """float32-rounded values as float64 (-0.0 made +0.0, so equal values weld)."""
    return np.asarray(a, dtype=np.float32).astype(np.float64) + 0.0


def _vertex_ids(vertices, normals, faces: np.ndarray, UV: np.ndarray) -> np.ndarray:
    """(3m,) for each corner the index of the first corner equal to it in float32 position,
    normal and UV (bit for bit, but -0.0 = 0.0, as mikktspace.c's float comparisons have it).

    Positions and normals are per vertex: the vertices equal in both are found first (n rows
    of 6), so the corners are compared by (that class, u, v) only: 3 columns, not 8."""
    from ..common.rows import unique_rows

    _, vertex_class = unique_rows(_f32(vertices), _f32(normals))
    first, inverse = unique_rows(vertex_class[faces].reshape(-1), UV.reshape(-1, 2))
    return first[inverse]


def _face_derivatives(P: np.ndarray, UV: np.ndarray):
    """Per triangle: unit oriented dP/ds and dP/dt (m, 3) each (Mikkelsen's vOs, vOt), the
    orientation (UV area > 0), and whether it is "group with anything" (UV area, |dP/ds| or
    |dP/dt| zero)."""
    d1 = P[:, 1] - P[:, 0]
    d2 = P[:, 2] - P[:, 0]
    t21 = UV[:, 1] - UV[:, 0]
    t31 = UV[:, 2] - UV[:, 0]
    # the UV area's sign and zero test in float32 arithmetic, as mikktspace.c does them: a
    # nearly collinear UV triangle is then classified (orientation, zero) as it classifies it
    uv32 = UV.astype(np.float32)
    a32, b32 = uv32[:, 1] - uv32[:, 0], uv32[:, 2] - uv32[:, 0]
    area2 = (a32[:, 0] * b32[:, 1] - a32[:, 1] * b32[:, 0]).astype(np.float64)
    os_ = t31[:, 1, None] * d1 - t21[:, 1, None] * d2               # eq. 18
    ot_ = -t31[:, 0, None] * d1 + t21[:, 0, None] * d2              # eq. 19
    orient = area2 > 0
    len_s = _length(os_)
    len_t = _length(ot_)
    nonzero_area = np.abs(area2) > FLT_MIN
    sign = np.where(orient, 1.0, -1.0)
    vos = np.where((nonzero_area & (len_s > FLT_MIN))[:, None],
                   os_ * (sign / np.where(len_s > 0, len_s, 1.0))[:, None], 0.0)
    vot = np.where((nonzero_area & (len_t > FLT_MIN))[:, None],
                   ot_ * (sign / np.where(len_t > 0, len_t, 1.0))[:, None], 0.0)
    abs_area = np.where(nonzero_area, np.abs(area2), 1.0)
    healthy = nonzero_area & (len_s / abs_area > FLT_MIN) & (len_t / abs_area > FLT_MIN)
    return vos, vot, orient, ~healthy


def _per_corner(P: np.ndarray, UV: np.ndarray, n: np.ndarray):
    """The per-face and per-corner arithmetic, by blocks of faces on every core (baker.common.parallel:
    each value depends on its own face only, so the blocks change no bit): per face
    `_face_derivatives`; per corner dP/ds and dP/dt projected on the normal's plane and
    normalised (s, t), and the corner angles."""
    from ..common.parallel import in_blocks

    m = len(P)
    vos, vot, s, t = (np.empty((k, 3)) for k in (m, m, 3 * m, 3 * m))
    orient, any_group = np.empty(m, dtype=bool), np.empty(m, dtype=bool)
    angle = np.empty(3 * m)

    def block(a: int, b: int) -> None:
        vos[a:b], vot[a:b], orient[a:b], any_group[a:b] = _face_derivatives(P[a:b], UV[a:b])
        nb = n[3 * a:3 * b]
        s[3 * a:3 * b] = _normalize_safe(_project(np.repeat(vos[a:b], 3, axis=0), nb))
        t[3 * a:3 * b] = _normalize_safe(_project(np.repeat(vot[a:b], 3, axis=0), nb))
        angle[3 * a:3 * b] = _corner_angles(P[a:b], nb)

    in_blocks(block, m, _BLOCK)
    return vos, vot, orient, any_group, s, t, angle


_BLOCK = 1 << 13        # faces per block of _per_corner (temporaries stay in cache; measured)


def _group_tangents(group, n_groups, solid, any_corner, s, t, angle):
    """(3m, 3) tangent per corner (zero where none): the angle-weighted sum over its group of
    s (dP/ds projected on the vertex normal's plane, normalised; t: dP/dt), normalised (step 5).

    With the 180° threshold a group splits only where two of its projected dP/ds (or dP/dt)
    are opposite (cos = -1 in float32): then each corner sums the members that are not
    opposite to its own triangle's (MikkTSpace's subgroups), pair by pair, for those groups.
    """
    assigned = group >= 0
    contributes = solid & assigned
    g = group[contributes]
    total = np.stack([np.bincount(g, weights=angle[contributes] * s[contributes, k],
                                  minlength=n_groups) for k in range(3)], axis=1)
    tangent = np.zeros_like(s)
    tangent[assigned] = _normalize_safe(total)[group[assigned]]

    # groups that may split: a solid member not clearly within the hemisphere of the group's
    # mean direction (for s or t); clearly within (cos > 1e-3) rules out cos = -1 in float32
    split = np.zeros(n_groups, dtype=bool)
    for v in (s, t):
        mean = _normalize_safe(np.stack([np.bincount(g, weights=v[contributes, k],
                                                     minlength=n_groups) for k in range(3)], 1))
        near = row_dot(v[contributes], mean[g]) <= 1e-3
        split[g[near]] = True
    if not split.any():
        return tangent
    corners = np.flatnonzero(assigned & split[np.maximum(group, 0)])
    order = np.argsort(group[corners], kind="stable")
    corners = corners[order]
    gc = group[corners]
    start = np.flatnonzero(np.r_[True, gc[1:] != gc[:-1]])
    size = np.diff(np.r_[start, len(corners)])
    # all (corner, member) pairs within each flagged group
    rep = np.repeat(size, size)
    first = np.repeat(start, size)
    i = np.repeat(np.arange(len(corners)), rep)
    j = first.repeat(rep) + (np.arange(rep.sum()) - np.repeat(np.cumsum(rep) - rep, rep))
    ci, cj = corners[i], corners[j]
    s32, t32 = s.astype(np.float32), t.astype(np.float32)
    cos_s = _dot32(s32[ci], s32[cj])
    cos_t = _dot32(t32[ci], t32[cj])
    member = (any_corner[ci] | any_corner[cj] | (ci // 3 == cj // 3)
              | ((cos_s > np.float32(-1.0)) & (cos_t > np.float32(-1.0))))
    use = member & solid[cj]
    w = np.where(use, angle[cj], 0.0)
    total = np.stack([np.bincount(i, weights=w * s[cj, k], minlength=len(corners))
                      for k in range(3)], axis=1)
    tangent[corners] = _normalize_safe(total)
    return tangent


def _dot32(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row dot products in float32, summed x + y + z as mikktspace.c sums them."""
    return (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]) + a[:, 2] * b[:, 2]


def _corner_links(vid: np.ndarray, good: np.ndarray):
    """Corner pairs (a, b) at one vertex on either side of a neighbour edge (step 4)."""
    faces = np.flatnonzero(good)
    if not len(faces):
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    e = np.tile(np.arange(3), len(faces))
    f = np.repeat(faces, 3)
    a = vid[f, e]
    b = vid[f, (e + 1) % 3]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    direction = (a > b).astype(np.int64)
    bits = max(int(vid.max()), 1).bit_length()        # vertex ids < 2^bits
    packed = 2 * bits + 1 <= 62                        # (lo, hi, direction) in one int64
    if packed:         # f ascends already: a stable sort of one key = lexsort of four, 4x faster
        order = np.argsort((lo << (bits + 1)) | (hi << 1) | direction, kind="stable")
    else:
        order = np.lexsort((f, direction, hi, lo))               # by edge, direction, face
    lo, hi, direction, f, e = lo[order], hi[order], direction[order], f[order], e[order]
    key_change = np.r_[True, (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])
                       | (direction[1:] != direction[:-1])]
    start = np.maximum.accumulate(np.where(key_change, np.arange(len(lo)), 0))
    rank = np.arange(len(lo)) - start                            # k-th of its direction
    rank_bits = max(int(rank.max()), 1).bit_length()
    if packed and 2 * bits + rank_bits + 1 <= 62:      # (lo, hi, rank, direction) in one int64
        order = np.argsort((((lo << bits) | hi) << (rank_bits + 1)) | (rank << 1) | direction,
                           kind="stable")
    else:
        order = np.lexsort((direction, rank, hi, lo))
    lo, hi, rank, direction, f, e = (x[order] for x in (lo, hi, rank, direction, f, e))
    pair = np.flatnonzero((lo[:-1] == lo[1:]) & (hi[:-1] == hi[1:]) & (rank[:-1] == rank[1:])
                          & (direction[:-1] == 0) & (direction[1:] == 1))
    fa, ea, fb, eb = f[pair], e[pair], f[pair + 1], e[pair + 1]
    # edge ea of fa runs corner ea -> ea+1; edge eb of fb runs the other way round
    ca0, ca1 = 3 * fa + ea, 3 * fa + (ea + 1) % 3
    cb0, cb1 = 3 * fb + eb, 3 * fb + (eb + 1) % 3
    return np.r_[ca0, ca1], np.r_[cb1, cb0]


def _groups(m: int, link_a: np.ndarray, link_b: np.ndarray, solid: np.ndarray,
            any_group: np.ndarray, orient: np.ndarray):
    """(3m,) group id per corner (-1: none) and (groups,) orientation of each group.

    Solid corners join through links whose two triangles have one orientation (connected
    components).  "Group with anything" triangles are then resolved in MikkTSpace's order:
    groups by their first corner; each takes the unresolved such corners it reaches (which
    take its orientation) and, through them, merges the groups of its orientation beyond.
    """
    from ..common.graph import connected_components

    nc = 3 * m
    face_a, face_b = link_a // 3, link_b // 3
    corner_orient = np.repeat(orient, 3)
    corner_solid = np.repeat(solid, 3)
    keep = corner_solid[link_a] & corner_solid[link_b] & (orient[face_a] == orient[face_b])
    _, label = connected_components(nc, link_a[keep], link_b[keep])
    label = np.where(corner_solid, label, -1)
    # renumber by first corner: id order = MikkTSpace's group order
    solid_corners = np.flatnonzero(corner_solid)
    uniq, first = np.unique(label[solid_corners], return_index=True)
    rank = np.empty(len(uniq), dtype=np.int64)
    rank[np.argsort(solid_corners[first])] = np.arange(len(uniq))
    remap = np.full(nc, -1, dtype=np.int64)
    remap[uniq] = rank
    group = np.where(corner_solid, remap[np.maximum(label, 0)], -1)
    group_orient = np.zeros(len(uniq), dtype=bool)
    group_orient[group[solid_corners]] = corner_orient[solid_corners]
    if any_group.any():
        group = _resolve_any(group, group_orient, link_a, link_b, np.repeat(any_group, 3),
                             orient.copy())
    return group, group_orient


def _resolve_any(group, group_orient, link_a, link_b, corner_any, orient):
    """Step 3's order-dependent part: a loop over the "group with anything" corners only
    (rare: zero-area UV triangles), visiting groups in MikkTSpace's order."""
    a = np.r_[link_a, link_b]
    b = np.r_[link_b, link_a]
    order = np.argsort(a, kind="stable")
    a, b = a[order], b[order]
    bounds = np.searchsorted(a, np.arange(len(group) + 1))
    neighbours = lambda c: b[bounds[c]:bounds[c + 1]]            # noqa: E731
    near_any = corner_any[b] & (group[a] >= 0)                   # solid corner -> any corner
    touching = {}
    for g_, c in zip(group[a[near_any]].tolist(), b[near_any].tolist()):
        touching.setdefault(g_, []).append(c)
    parent = np.arange(len(group_orient))
    decided = np.zeros(len(orient), dtype=bool)
    any_group_of = np.full(len(group), -1, dtype=np.int64)
    for g_ in sorted(touching):
        if parent[g_] != g_:
            continue
        want = bool(group_orient[g_])
        stack = list(touching[g_])
        while stack:
            c = stack.pop()
            f = c // 3
            if any_group_of[c] >= 0:
                continue
            if not decided[f]:
                decided[f] = True
                orient[f] = want
            if bool(orient[f]) != want:
                continue
            any_group_of[c] = g_
            for nb in neighbours(c).tolist():
                if corner_any[nb]:
                    stack.append(nb)
                    continue
                h = int(parent[group[nb]])
                if h != g_ and bool(group_orient[h]) == want:
                    parent[h] = g_
                    stack.extend(touching.get(h, ()))
    # merged groups take their root; a root never merges into a later group (that group
    # would have reached it through a corner the root had already visited or blocked)
    solid = group >= 0
    group = group.copy()
    group[solid] = parent[group[solid]]
    group[corner_any] = any_group_of[corner_any]
    return group


def row_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row dot products of (k, 3) arrays (einsum: several times faster than (a * b).sum(1))."""
    return np.einsum("ij,ij->i", a, b)



def _length(v: np.ndarray) -> np.ndarray:
    return np.sqrt(row_dot(v, v))


def _project(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """v − (v·n) n, with one temporary."""
    out = n * row_dot(v, n)[:, None]
    return np.subtract(v, out, out=out)


def _normalize_safe(v: np.ndarray) -> np.ndarray:
    """v / |v|, zero stays zero (MikkTSpace's NormalizeSafe)."""
    v = np.asarray(v, dtype=np.float64)      # bincount of nothing is an int array
    length = _length(v)[:, None]
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def _corner_angles(P: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(3m,) angle at each corner between its two edges projected on the normal's plane."""
    p1 = P.reshape(-1, 3)
    p0 = np.roll(P, 1, axis=1).reshape(-1, 3)                   # previous corner
    p2 = np.roll(P, -1, axis=1).reshape(-1, 3)                  # next corner
    v1 = _normalize_safe(_project(p0 - p1, n))
    v2 = _normalize_safe(_project(p2 - p1, n))
    return np.arccos(np.clip(row_dot(v1, v2), -1.0, 1.0))


def _complete(t: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Unit tangents orthogonal to n: t where it is one, else x (or y) made orthogonal."""
    nn = _normalize_safe(n)
    missing = _length(t) < 0.5
    missing |= np.abs(row_dot(t, nn)) > 1e-6
    if missing.any():
        k = np.flatnonzero(missing)
        x = np.zeros((len(k), 3))
        along = np.abs(nn[k, 0]) > 0.9
        x[~along, 0] = 1.0
        x[along, 1] = 1.0
        t = t.copy()
        t[k] = _normalize_safe(_project(x, nn[k]))
    return t
