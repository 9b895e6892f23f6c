"""2-D triangles on a texel grid: edge functions and (triangle, texel) candidate pairs.

Shared by the G-buffer rasteriser (baker.texels.gbuffer) and the UV overlap test (baker.uvs.atlas).  The
triangles P (m, 3, 2) are in texel coordinates (baker.uvs.grid.texel_coordinates: x column,
y row, texel centres at the integers).

Edge k of a triangle runs from A_k = P[k+1] by D_k = P[k+2] − P[k+1]; it is opposite vertex
k.  Its oriented edge function E_k(x, y) = α x + β y + γ (`TriangleEdges.coefficients`) is
≥ 0 on the triangle's side whatever the winding (the sign of the doubled signed area flips
it), E_k / |2·area| is barycentric k, and E_k + (|dx| + |dy|)·h ≥ 0 for all k is the
separating-axis test of the square of half-size h about (x, y) against the edge lines.

Candidate pairs are the texels whose centre lies within a padding of a triangle's bounding
box, enumerated in chunks of bounded size, triangles in ascending order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class TriangleEdges:
    """The edges of m triangles: start points A (m, 3, 2), vectors D (m, 3, 2), doubled signed
    area area2 (m,) and the winding sign (m,) (−1 for clockwise, else +1)."""

    A: np.ndarray
    D: np.ndarray
    area2: np.ndarray
    sign: np.ndarray

    @classmethod
    def of(cls, P: np.ndarray) -> "TriangleEdges":
        """The edges of triangles P (m, 3, 2)."""
        area2 = ((P[:, 1, 0] - P[:, 0, 0]) * (P[:, 2, 1] - P[:, 0, 1])
                 - (P[:, 1, 1] - P[:, 0, 1]) * (P[:, 2, 0] - P[:, 0, 0]))
        A = P[:, [1, 2, 0]]
        D = P[:, [2, 0, 1]] - A
        return cls(A=A, D=D, area2=area2, sign=np.where(area2 < 0, -1.0, 1.0))

    def coefficients(self) -> np.ndarray:
        """(m, 3, 4) per edge: α, β, γ of the oriented edge function, and |dx| + |dy|."""
        return self.by_edge().transpose(2, 1, 0)

    def by_edge(self) -> np.ndarray:
        """The same values as (4, 3, m), contiguous: α, β, γ and reach, each (edge, triangle),
        the layout the rasteriser reads (no (m, 3, 4) array and transposed copy)."""
        dx, dy = self.D[..., 0].T, self.D[..., 1].T              # (3, m)
        ax, ay = self.A[..., 0].T, self.A[..., 1].T
        sign = self.sign
        coef = np.empty((4,) + dx.shape)
        np.multiply(-dy, sign, out=coef[0])
        np.multiply(dx, sign, out=coef[1])
        np.multiply(dy * ax - dx * ay, sign, out=coef[2])
        np.add(np.abs(dx), np.abs(dy), out=coef[3])
        return coef


def candidate_pairs(P: np.ndarray, resolution: int, pad: float, extent=None):
    """Per triangle of P (m, 3, 2): (lo (m, 2) first column and row, w (m,) columns, n (m,)
    texels) of the texels whose centre is within `pad` (Chebyshev) of its bounding box on an
    R × R grid; n = 0 for a box wholly outside the grid or a triangle with non-finite points
    (whose lo and w mean nothing).  extent: corner_extent(P) when the caller has it."""
    pmin, pmax = extent if extent is not None else corner_extent(P)
    fmin = np.nan_to_num(pmin, nan=-1e9, posinf=1e9, neginf=-1e9)
    fmax = np.nan_to_num(pmax, nan=-1e9, posinf=1e9, neginf=-1e9)
    lo = np.ceil(np.clip(fmin - pad, -1, resolution)).astype(np.int64)
    hi = np.floor(np.clip(fmax + pad, -1, resolution)).astype(np.int64)
    lo = np.clip(lo, 0, resolution - 1)
    hi = np.clip(hi, -1, resolution - 1)
    w = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0)
    h = np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    # a box entirely outside the map clips to an empty range
    outside = ((pmax[:, 0] + pad < 0) | (pmax[:, 1] + pad < 0)
               | (pmin[:, 0] - pad > resolution - 1) | (pmin[:, 1] - pad > resolution - 1)
               | ~(np.isfinite(pmin[:, 0]) & np.isfinite(pmin[:, 1])
                 & np.isfinite(pmax[:, 0]) & np.isfinite(pmax[:, 1])))
    n = np.where(outside, 0, w * h)
    return lo, w, n


def corner_extent(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) (m, 2) over the three corners of triangles P (m, 3, 2), NaN where a corner is
    NaN (elementwise across corners: far faster than a reduction over an axis of length 3)."""
    return (np.minimum(np.minimum(P[:, 0], P[:, 1]), P[:, 2]),
            np.maximum(np.maximum(P[:, 0], P[:, 1]), P[:, 2]))


def runs(start: np.ndarray, n: np.ndarray, limit: int):
    """Yield (run index, value) arrays of at most `limit` entries: for each run i in order the
    values start[i], start[i] + 1, ..., start[i] + n[i] − 1 (no division: one row's texels, or
    one box's rows)."""
    cum = np.cumsum(n)
    total = int(cum[-1]) if len(cum) else 0
    first = cum - n
    offset = np.asarray(start) - first
    for p0 in range(0, total, limit):
        p1 = min(p0 + limit, total)
        t0 = int(np.searchsorted(cum, p0, side="right"))
        t1 = int(np.searchsorted(cum, p1 - 1, side="right")) + 1
        counts = np.minimum(cum[t0:t1], p1) - np.maximum(first[t0:t1], p0)
        idx = np.repeat(np.arange(t0, t1), counts)
        yield idx, offset[idx] + np.arange(p0, p1)


def pair_chunks(lo: np.ndarray, w: np.ndarray, n: np.ndarray, limit: int):
    """Yield (triangle, col, row) arrays of at most `limit` candidate pairs each, in pair order
    (triangles ascending; one large triangle may span several chunks): pair k of triangle t is
    texel (lo[t] + (k mod w[t], k div w[t])) of its box; memory is bounded whatever the sizes."""
    for tri, k in runs(np.zeros(len(n), dtype=np.int64), n, limit):
        wt = w[tri]
        yield tri, lo[tri, 0] + k % wt, lo[tri, 1] + k // wt
