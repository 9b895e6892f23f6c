"""The mesh's own UVs: can a bake use them, and how (`plan_uvs`).

Usable UVs do not overlap (a texel centre strictly inside two triangles) and lie in [0, 1]²,
or do once each chart is moved by whole tiles (a little left outside is clipped).  Mirrored
(clockwise) triangles are fine.  The overlap test rasterises the UV triangles at a moderate
resolution (`overlap_resolution`), vectorised.  baker.uvs.atlas builds an atlas when they fail.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .grid import texel_coordinates
from ..common.parallel import ordered_map
from ..meshes.mesh import Mesh
from .triangles import TriangleEdges, candidate_pairs, pair_chunks

_OVERLAP_TOLERANCE = 1e-3      # texels: centres this close to an edge do not count as inside
CLIP_TOLERANCE = 0.01          # of the UV area: outside [0,1]² once charts are moved, still baked


@dataclass
class UvPlan:
    """What the bake can do with a mesh's own UVs (see `plan_uvs`)."""

    uvs: np.ndarray | None      # the UVs to bake into (charts shifted into [0,1]²; when they only
                                # overlap, the UVs `--uv keep` bakes anyway), or None
    problem: str | None         # uv_problems' word when they cannot be used
    reason: str | None          # the sentence the user reads when they are not used
    note: str | None = None     # what was tolerated (charts shifted, area clipped)


def uv_problems(mesh: Mesh, resolution: int | None = None) -> str | None:
    """None when the mesh's UVs are usable for a bake, else a short reason:
    "none", "not finite", "outside [0,1]²" or "overlapping"."""
    return plan_uvs(mesh, resolution).problem


def plan_uvs(mesh: Mesh, resolution: int | None = None) -> UvPlan:
    """Whether the mesh's UVs can be baked into, and how.

    UVs in [0,1]² without overlap are used as they are.  UVs outside: each chart (faces
    connected through shared vertices) moves by the whole tiles that put its area-weighted
    centre in the unit square (glTF's default REPEAT sampler reads the same texels from the
    untouched source UVs); what still lies outside is clipped, up to CLIP_TOLERANCE of the UV
    area.  Either way they must not overlap (a texel centre inside two triangles)."""
    if mesh.uvs is None:
        return UvPlan(None, "none", f"UVs from xatlas: {mesh.uv_note or 'the mesh has no UVs'}")
    uv = np.asarray(mesh.uvs, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if not np.isfinite(uv).all():
        return UvPlan(None, "not finite", "UVs from xatlas: the mesh's UVs are not finite")
    if resolution is None:
        # texel centres sample the layout; more triangles need a finer grid to be seen
        resolution = int(np.clip(4 * np.sqrt(len(faces)), 256, 2048))
    is_used = np.zeros(len(uv), dtype=bool)                  # the UVs faces use (a mask,
    is_used[faces.reshape(-1)] = True                        # not np.unique's sort of 3m)
    used = uv[is_used]
    eps = 1e-6
    note = None
    if (used < -eps).any() or (used > 1 + eps).any():
        shifted, moved, charts = _shift_charts(uv, faces)
        outside, total = _area_outside(shifted[faces])
        fraction = outside / total if total > 0 else 1.0
        if fraction > CLIP_TOLERANCE:
            return UvPlan(None, "outside [0,1]²", "UVs from xatlas: the mesh's UVs lie outside "
                          f"[0,1] ({100 * fraction:.2g} % of their area, even with each UV island "
                          "moved by whole texture repeats into the 0-1 square)")
        overlap = _overlap_count(shifted, faces, resolution)
        if overlap:
            return UvPlan(shifted, "overlapping", "UVs from xatlas: the mesh's UVs are outside [0,1] "
                          f"and overlapping once wrapped ({overlap} texel centres in two triangles)")
        parts = []
        if moved:
            parts.append(_moved_note(mesh, uv, shifted, is_used, moved, charts))
        if outside > 0:
            parts.append(f"{100 * fraction:.2g} % of the UV area lies outside [0,1] and is not "
                         "baked (clipped)")
        return UvPlan(shifted, None, None, "UVs kept: " + "; ".join(parts) if parts else None)
    overlap = _overlap_count(uv, faces, resolution)
    if overlap:
        return UvPlan(mesh.uvs, "overlapping", "UVs from xatlas: the mesh's UVs are overlapping "
                      f"({overlap} texel centres in two triangles)")
    return UvPlan(mesh.uvs, None, None, note)


def _moved_note(mesh: Mesh, uv: np.ndarray, shifted: np.ndarray, is_used: np.ndarray,
                moved: int, charts: int) -> str:
    """What the bake did to UV islands (charts) that lie outside the 0-1 square, and why, in the
    asset's own coordinates (a glTF's v points down: v_file = 1 - v) and UV set: each was moved
    by whole texture repeats into the square, where a bake has texels; the asset's UVs read the
    same texels through a repeating texture (glTF's default wrap)."""
    offset = np.round(shifted - uv)
    on = is_used & (offset != 0).any(axis=1)
    gltf = mesh.source is not None
    before, step = uv[on], offset[on]
    if gltf:                                     # as the file holds them: v down
        before = np.column_stack([before[:, 0], 1.0 - before[:, 1]])
        step = step * [1.0, -1.0]
    lo, hi = before.min(axis=0), before.max(axis=0)
    where = f"u {lo[0]:.3g} to {hi[0]:.3g}, v {lo[1]:.3g} to {hi[1]:.3g}"
    steps = np.unique(step, axis=0)
    if len(steps) == 1:
        by = " and ".join(f"{s:+g} in {axis}" for s, axis in zip(steps[0] + 0.0, "uv") if s != 0)
    else:
        top = np.abs(step).max(axis=0)
        by = "up to " + " and ".join(f"{s:g} in {axis}" for s, axis in zip(top, "uv") if s != 0)
    them = "it" if moved == 1 else "each"
    uv_set = f"{mesh.uv_set}" if mesh.uv_set is not None else "0"
    of = f" of TEXCOORD_{uv_set}" if gltf else ""
    kept = ("mesh.glb keeps the asset's UVs (the shift is in _VISMAP_UV_OFFSET), which" if gltf else
            "mesh.glb holds the moved UVs, and the asset's own")
    islands = (f"the one UV island{of} lies" if charts == 1 else
               f"all {charts} UV islands{of} lie" if moved == charts else
               f"{moved} of the {charts} UV islands{of} lie{'s' if moved == 1 else ''}")
    return (f"{islands} outside the 0-1 "
            f"texture square ({where}); the bake moved {them} by whole texture repeats ({by}) "
            f"into the square, because the maps it bakes cover only that square; {kept} read the "
            "same texels through a repeating texture (glTF's default wrap)")


def _shift_charts(uv: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, int, int]:
    """(UVs with every chart moved by whole tiles towards [0,1]², number of charts moved,
    number of charts)."""
    from ..common.graph import connected_components

    rows = np.concatenate([faces[:, 0], faces[:, 1]])
    cols = np.concatenate([faces[:, 1], faces[:, 2]])
    count, label = connected_components(len(uv), rows, cols)
    tri = uv[faces]
    area = np.abs(_cross2(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])) + 1e-30
    chart = label[faces[:, 0]]
    weight = np.bincount(chart, weights=area, minlength=count)
    centre = np.stack([np.bincount(chart, weights=area * tri[:, :, k].mean(axis=1), minlength=count)
                       for k in (0, 1)], axis=1) / np.maximum(weight, 1e-300)[:, None]
    offset = -np.floor(centre)
    offset[weight == 0] = 0
    charts = np.unique(chart)
    moved = int((np.abs(offset[charts]).sum(axis=1) > 0).sum())
    return uv + offset[label], moved, len(charts)


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _area_outside(tri: np.ndarray) -> tuple[float, float]:
    """(UV area outside [0,1]², total UV area) of triangles (m, 3, 2), exactly: the area inside
    is the boundary integral of the intersection (Green), made of the triangle's edges clipped
    to the square and the square's edges clipped to the triangle."""
    signed = 0.5 * _cross2(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    total = float(np.abs(signed).sum())
    out_of = ((tri < 0) | (tri > 1)).any(axis=(1, 2)) & (signed != 0)
    t = tri[out_of]
    t = np.where((signed[out_of] < 0)[:, None, None], t[:, [0, 2, 1]], t)   # counter-clockwise
    if not len(t):
        return 0.0, total
    inside = np.zeros(len(t))
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64)
    box_normals = np.array([[1, 0], [-1, 0], [0, 1], [0, -1]], dtype=np.float64)
    box_offsets = np.array([0, -1, 0, -1], dtype=np.float64)
    for k in range(3):                       # triangle edges inside the square (non-strict)
        p, q = t[:, k], t[:, (k + 1) % 3]
        inside += _clipped_shoelace(p, q, np.broadcast_to(box_normals, (len(t), 4, 2)),
                                    np.broadcast_to(box_offsets, (len(t), 4)), strict=False)
    edge = t[:, [1, 2, 0]] - t                                   # (n, 3, 2)
    tri_normals = np.stack([-edge[..., 1], edge[..., 0]], axis=-1)   # inward for CCW
    tri_offsets = np.einsum("nkd,nkd->nk", tri_normals, t)
    for k in range(4):                       # square edges strictly inside the triangle
        p = np.broadcast_to(square[k], (len(t), 2))
        q = np.broadcast_to(square[(k + 1) % 4], (len(t), 2))
        inside += _clipped_shoelace(p, q, tri_normals, tri_offsets, strict=True)
    outside = float(np.abs(signed[out_of]).sum() - np.clip(inside, 0, None).sum())
    return max(outside, 0.0), total


def _clipped_shoelace(p, q, normals, offsets, strict: bool) -> np.ndarray:
    """½ (a × b) of each segment p→q clipped to the half-planes normal·x ≥ offset (n, k)."""
    d = q - p
    nd = np.einsum("nkd,nd->nk", normals, d)
    slack = np.einsum("nkd,nd->nk", normals, p) - offsets          # ≥ 0 inside at t = 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -slack / nd
    lo = np.where(nd > 0, t, -np.inf).max(axis=1, initial=0.0)
    hi = np.where(nd < 0, t, np.inf).min(axis=1, initial=1.0)
    parallel_out = (nd == 0) & ((slack <= 1e-12) if strict else (slack < 0))
    keep = (hi > lo) & ~parallel_out.any(axis=1)
    a = p + np.clip(lo, 0, 1)[:, None] * d
    b = p + np.clip(hi, 0, 1)[:, None] * d
    return np.where(keep, 0.5 * _cross2(a, b), 0.0)


def _overlap_count(uv: np.ndarray, faces: np.ndarray, R: int) -> int:
    """Texel centres strictly inside (by more than a tolerance) two or more triangles.

    Blocks of triangles are counted on every core (baker.common.parallel; integer counts, so the
    order of the sums does not matter), each from its own small arrays: no per-triangle array
    of the whole mesh is made."""
    corners = texel_coordinates(uv, R)                       # per vertex: (n, 2)
    faces = np.asarray(faces)

    def block_counts(first: int) -> np.ndarray:
        P = corners[faces[first:first + _OVERLAP_BLOCK]]
        edges = TriangleEdges.of(P)                          # baker.uvs.triangles
        held = np.abs(edges.area2) > 1e-12                   # zero-area triangles hold no centre
        A, D, sign = edges.A, edges.D, edges.sign
        if not held.all():
            P, A, D, sign = P[held], A[held], D[held], sign[held]
        # edge functions divided by the edge length: signed distance in texels
        inv_len = 1.0 / np.sqrt((D ** 2).sum(axis=2))
        counts = np.zeros(R * R, dtype=np.int32)
        for t, col, row in pair_chunks(*candidate_pairs(P, R, 0.0), 1 << 20):
            rx = col[:, None] - A[t, :, 0]
            ry = row[:, None] - A[t, :, 1]
            dist = (D[t, :, 0] * ry - D[t, :, 1] * rx) * (sign[t][:, None] * inv_len[t])
            inside = (dist > _OVERLAP_TOLERANCE).all(axis=1)
            counts += np.bincount((row * R + col)[inside], minlength=R * R).astype(np.int32)
        return counts

    total = np.zeros(R * R, dtype=np.int32)
    for counts in ordered_map(block_counts, range(0, len(faces), _OVERLAP_BLOCK)):
        total += counts
    return int((total > 1).sum())


_OVERLAP_BLOCK = 1 << 16        # triangles per block of the overlap test (small arrays: cache)


def overlap_resolution(faces: int, bake_resolution: int) -> int:
    """The grid whose texel centres the overlap test samples for a bake at `bake_resolution`:
    finer for more triangles (4·√faces, 256 to 2048), but no finer than twice the bake's own
    (an overlap that holds no centre of a half-texel grid claims no texel of this bake; at 1 M
    triangles and 400² this is 800² instead of 2048², 3.5 s less)."""
    return int(min(np.clip(4 * np.sqrt(faces), 256, 2048), max(2 * bake_resolution, 256)))
