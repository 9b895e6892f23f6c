"""What a texel of the conservative band takes, and how much of a texel a triangle covers:
the closest point of the closest triangle, and the 4×4-subsample coverage (texels.rasterizer)."""

from __future__ import annotations

import numpy as np


_SUB = 4                       # coverage subsamples per axis
_SUB_OFFSETS = (np.arange(_SUB) + 0.5) / _SUB - 0.5


def closest_points(out, ot, col, row, pix, A, D, len2, flat):
    """For band pairs (triangle ot, texel centre (col, row)): the closest point of the triangle.

    Returns, one per texel of this chunk (its closest triangle, ties: the lowest face; the pairs
    come in ascending face order), (pix, d2, face, edge, t): the squared distance in texels and
    the point at parameter t along edge `edge`.  A zero-area UV triangle only within 1 texel.
    """
    rx = col[:, None] - A[ot, :, 0]
    ry = row[:, None] - A[ot, :, 1]
    dx = D[ot, :, 0]
    dy = D[ot, :, 1]
    t = np.clip((rx * dx + ry * dy) / len2[ot], 0.0, 1.0)
    ex = rx - t * dx
    ey = ry - t * dy
    d2e = ex * ex + ey * ey
    kmin = np.argmin(d2e, axis=1)
    r_ = np.arange(len(ot))
    d2 = d2e[r_, kmin]
    tk = t[r_, kmin]
    okf = ~flat[ot] | (d2 <= 1.0 + 1e-9)
    pix, ot, d2, tk, kmin = pix[okf], ot[okf], d2[okf], tk[okf], kmin[okf]
    order = np.lexsort((d2, pix))                           # stable: ties keep face order
    opo = pix[order]
    first = order[np.r_[True, opo[1:] != opo[:-1]]]
    return pix[first], d2[first], ot[first].astype(np.int32), kmin[first], tk[first]



def subsample_coverage(E: np.ndarray, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Fraction of the 4×4 subsamples of each texel inside the triangle, float32.

    E: (3, p) oriented edge functions at the texel centre, alpha and beta (3, p) their x and
    y coefficients, so that E at centre + (ox, oy) is E + α·ox + β·oy (in float32).
    """
    ox, oy = np.meshgrid(_SUB_OFFSETS, _SUB_OFFSETS)
    ox = ox.reshape(-1).astype(np.float32)
    oy = oy.reshape(-1).astype(np.float32)
    e = E.astype(np.float32)
    a = alpha.astype(np.float32)
    b = beta.astype(np.float32)
    inside = (e[0, :, None] + a[0, :, None] * ox + b[0, :, None] * oy) >= 0
    for k in (1, 2):   # the other two edges
        inside &= (e[k, :, None] + a[k, :, None] * ox + b[k, :, None] * oy) >= 0
    count = np.bitwise_count(inside.view(np.uint64))        # 16 bools: two words of 0/1 bytes
    return (count[:, 0] + count[:, 1]).astype(np.float32) / np.float32(_SUB * _SUB)
