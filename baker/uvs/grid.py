"""The texel grid: where a UV lands on an R × R map, and the UV of each texel centre.

Map orientation (every map of a bundle): row 0 is the TOP of the texture (v = 1); texel (r, c)
has its centre at u = (c + ½)/R, v = 1 − (r + ½)/R.  In texel coordinates X = u·R − ½ (column),
Y = (1 − v)·R − ½ (row) the texel centres are the integer points.
"""

from __future__ import annotations

import numpy as np


def texel_coordinates(uvs: np.ndarray, resolution: int) -> np.ndarray:
    """(n, 2) UVs (OpenGL, v up) -> texel coordinates (X column, Y row), centres at integers."""
    uvs = np.asarray(uvs, dtype=np.float64)
    return np.stack([uvs[:, 0] * resolution - 0.5, (1.0 - uvs[:, 1]) * resolution - 0.5], axis=1)


def texel_centres_uv(resolution: int) -> np.ndarray:
    """(R, R, 2) UV of each texel centre (row 0 at the top)."""
    c = (np.arange(resolution) + 0.5) / resolution
    u, v = np.meshgrid(c, 1.0 - c)
    return np.stack([u, v], axis=-1)
