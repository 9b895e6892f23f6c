"""The project's showcase mesh: an open face-mask surface, made by our own generator.

The seed's example (its Figure 1) is a face mask of 37,584 triangles. `make_face_mask` builds a
mask of the same size as a displaced grid:

* a (GRID+1)×(GRID+1) vertex grid over the square [-1, 1]² is mapped onto a disc by the
  elliptical square-to-disc map (x = s√(1 − t²/2), y = t√(1 − s²/2)), then onto an egg-shaped
  face outline (narrower at the chin), so the rim is smooth, not a staircase;
* each vertex is displaced along +Z by a height field z(x, y): an ellipsoidal dome (the mask
  curves back towards its rim) plus sculpted features — deep eye sockets, a brow ridge that
  overhangs them, a raised nose with steep sides and nostrils, cheekbones, nasolabial folds,
  lips with a mouth groove, the hollow under the lower lip and a chin;
* GRID = 137 gives 2·137² = 37,538 triangles (−0.12 % from the seed's 37,584).

Coordinates: +Y up, the mask faces +Z (towards the viewer), right-handed; 1.0 unit tall
(y ∈ [−0.5, 0.5]), about 0.78 wide, about 0.4 deep. Winding is counter-clockwise seen from +Z,
so face normals point to +Z. UVs are the planar projection u = x + ½, v = y + ½ (OpenGL
convention, v up; one chart, injective, inside [0, 1]²). Smooth vertex normals. Deterministic:
no randomness at all.
"""

from __future__ import annotations

import numpy as np
import trimesh

GRID = 137          #: quads per side of the parameter grid: 2·GRID² triangles
HEIGHT = 1.0        #: mask height (y extent)
SEED_TRIANGLES = 37_584


def _gauss(x, y, cx, cy, sx, sy):
    return np.exp(-(((x - cx) / sx) ** 2 + ((y - cy) / sy) ** 2))


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def face_height(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The mask's height field z(x, y) (float64) in mask units (1.0 = mask height)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    ax = np.abs(x)
    # Dome: an ellipsoid larger than the outline, so the slope at the rim stays finite.
    rx, ry, depth = 0.46, 0.72, 0.32
    q = np.clip(1.0 - (x / rx) ** 2 - (y / ry) ** 2, 0.02, None)
    z = depth * np.sqrt(q)
    # Forehead slightly flatter/wider, chin narrower: bias the dome by y.
    z += 0.02 * _gauss(x, y, 0.0, 0.30, 0.30, 0.15)

    # Brow ridge: a curved ridge over each eye, overhanging the sockets.
    brow_y = 0.145 + 0.04 * np.exp(-((ax - 0.15) / 0.08) ** 2) - 0.10 * (ax - 0.15) ** 2
    brow = np.exp(-((y - brow_y) / 0.035) ** 2) * np.exp(-((ax - 0.14) / 0.13) ** 2)
    z += 0.045 * brow
    # Glabella (between the brows) slightly raised, into the nose bridge.
    z += 0.02 * _gauss(x, y, 0.0, 0.13, 0.05, 0.05)

    # Eye sockets: deep elliptical hollows, steep at the top (under the brow).
    for sx in (-1.0, 1.0):
        ex, ey = sx * 0.145, 0.065
        socket = _gauss(x, y, ex, ey, 0.085, 0.055)
        z -= 0.085 * socket
        # the eyeball / closed eyelid: a small dome inside the socket
        z += 0.035 * _gauss(x, y, ex, ey - 0.005, 0.045, 0.028)
        # eyelid crease: a thin groove above the lid
        z -= 0.008 * _gauss(x, y, ex, ey + 0.035, 0.05, 0.010)
        # cheekbone below and outside the eye
        z += 0.035 * _gauss(x, y, sx * 0.19, -0.05, 0.08, 0.06)
        # hollow of the temple, outside the eye
        z -= 0.02 * _gauss(x, y, sx * 0.30, 0.10, 0.05, 0.10)

    # Nose: a ridge from the bridge to the tip, growing in height and width towards the tip.
    t = _smoothstep(0.10, -0.13, y)                       # 0 at the bridge, 1 at the tip
    along = _smoothstep(0.14, 0.08, y) * _smoothstep(-0.215, -0.15, y)
    half_width = 0.020 + 0.030 * t
    nose = along * np.exp(-(x / half_width) ** 2) * (0.030 + 0.065 * t ** 1.5)
    z += nose
    # tip and alae (the wings of the nose), with a crease where they meet the cheek
    z += 0.022 * _gauss(x, y, 0.0, -0.135, 0.030, 0.030)
    for sx in (-1.0, 1.0):
        z += 0.030 * _gauss(x, y, sx * 0.045, -0.150, 0.022, 0.022)
        z -= 0.030 * _gauss(x, y, sx * 0.073, -0.135, 0.012, 0.030)      # alar crease
        z -= 0.035 * _gauss(x, y, sx * 0.025, -0.172, 0.012, 0.008)      # nostril
        # nasolabial fold: a groove from the nose wing down to the mouth corner
        fold_x = sx * (0.080 + 0.35 * (-0.15 - y).clip(0.0, None))
        fold = np.exp(-((x - fold_x) / 0.014) ** 2) * _smoothstep(-0.14, -0.18, y) \
            * _smoothstep(-0.31, -0.26, y)
        z -= 0.009 * fold
    # philtrum groove under the nose
    z -= 0.006 * _gauss(x, y, 0.0, -0.205, 0.008, 0.02)

    # Mouth: muzzle bulge, lips, the mouth groove, the hollow under the lower lip, the chin.
    z += 0.030 * _gauss(x, y, 0.0, -0.26, 0.14, 0.08)
    lip_w = np.exp(-(x / 0.075) ** 4)
    z += 0.022 * lip_w * np.exp(-((y + 0.234 - 0.6 * x ** 2 + 0.006 * np.exp(-(x / 0.012) ** 2)) / 0.014) ** 2)  # upper lip
    z += 0.026 * lip_w * np.exp(-((y + 0.274 - 0.9 * x ** 2) / 0.018) ** 2)  # lower lip
    z -= 0.022 * np.exp(-(x / 0.09) ** 4) * np.exp(-((y + 0.252 - 0.8 * x ** 2) / 0.006) ** 2)
    for sx in (-1.0, 1.0):                                                       # mouth corners
        z -= 0.012 * _gauss(x, y, sx * 0.088, -0.252, 0.012, 0.012)
    z -= 0.026 * _gauss(x, y, 0.0, -0.315, 0.06, 0.016)                          # under the lip
    z += 0.040 * _gauss(x, y, 0.0, -0.385, 0.085, 0.05)                          # chin
    return z


def _outline(s: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Map the square [-1, 1]² onto the egg-shaped face outline (injective, orientation-preserving)."""
    dx = s * np.sqrt(1.0 - 0.5 * t * t)
    dy = t * np.sqrt(1.0 - 0.5 * s * s)
    y = 0.5 * HEIGHT * dy
    # half-width: 0.39 at the temples, narrowing to the chin
    width = 0.39 * (1.0 - 0.16 * np.clip(-dy, 0.0, 1.0) ** 2)
    x = width * dx
    return x, y


def make_face_mask(grid: int = GRID) -> trimesh.Trimesh:
    """The face mask: an open, deterministic surface of 2·grid² triangles (default 37,538).

    Faces +Z, +Y up, 1 unit tall, smooth vertex normals, planar UVs (u = x + ½, v = y + ½)
    attached as `trimesh.visual.TextureVisuals(uv=...)`.
    """
    n = grid + 1
    lin = np.linspace(-1.0, 1.0, n)
    s, t = np.meshgrid(lin, lin, indexing="xy")          # s along x (columns), t along y (rows)
    x, y = _outline(s, t)
    z = face_height(x, y)
    vertices = np.stack([x, y, z], axis=-1).reshape(-1, 3)

    idx = np.arange(n * n).reshape(n, n)                 # idx[row(t), col(s)]
    a = idx[:-1, :-1]
    b = idx[:-1, 1:]
    c = idx[1:, 1:]
    d = idx[1:, :-1]
    # split each quad along its shorter diagonal (in 3-D), keeping CCW order seen from +Z
    va, vb, vc, vd = (vertices[k.ravel()] for k in (a, b, c, d))
    ac = np.linalg.norm(vc - va, axis=1)
    bd = np.linalg.norm(vd - vb, axis=1)
    use_ac = (ac <= bd)
    a, b, c, d = (k.ravel() for k in (a, b, c, d))
    f1 = np.where(use_ac[:, None], np.stack([a, b, c], 1), np.stack([a, b, d], 1))
    f2 = np.where(use_ac[:, None], np.stack([a, c, d], 1), np.stack([b, c, d], 1))
    faces = np.stack([f1, f2], axis=1).reshape(-1, 3).astype(np.int64)

    uv = np.stack([vertices[:, 0] + 0.5, vertices[:, 1] + 0.5], axis=1)
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    mesh.visual = trimesh.visual.TextureVisuals(uv=uv)
    # cache smooth (area-weighted) vertex normals so they are exported with the mesh
    _ = mesh.vertex_normals
    return mesh
