"""The texel G-buffer: the covered texels of an R × R map and the surface behind each
(made by texels.rasterizer, which says which texels are covered and by what).

Storage: only the covered texels — flat index (int64), face (int32), barycentrics 1 and 2
(float64: positions on map-sized triangles are exact to 1e-9, which float32 barycentrics
would round at 1e-7 of the triangle) and coverage (float32, exact: sums of sixteenths) —
32 bytes per covered texel.  Positions and normals are interpolated on demand in float64, a
tile at a time (`GBuffer.geometry`); the full (R, R) maps (`position`, `normal`,
`geometric_normal`, `chart`, `face`, `coverage`, `valid`) are built on each access.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..meshes.mesh import Mesh
from .charts import chart_ids

GEOMETRY_CHUNK = 1 << 15       # texels interpolated at once (bounded temporaries)


@dataclass(eq=False)
class GBuffer:
    """The covered texels of an R × R map and the surface behind each (see the module notes)."""

    resolution: int
    texels: np.ndarray             # (k,) int64 row-major flat indices of the valid texels, ascending
    texel_face: np.ndarray         # (k,) int32 face of each
    texel_barycentric: np.ndarray  # (k, 2) float64 barycentrics 1 and 2 (0 is 1 − both)
    texel_coverage: np.ndarray     # (k,) float32 fraction of the texel inside triangles
    mesh: Mesh = field(repr=False)
    face_normal: np.ndarray = field(repr=False)   # (m, 3) float64 unit geometric normals
    _face_chart: np.ndarray | None = field(default=None, repr=False)

    @property
    def nbytes(self) -> int:
        """Bytes the G-buffer holds per covered texel, summed (its per-face arrays aside)."""
        return sum(a.nbytes for a in (self.texels, self.texel_face, self.texel_barycentric,
                                      self.texel_coverage))

    # --- the covered texels (order of `texels`), what the bake's per-texel stages work on ---
    def geometry(self, start: int = 0, stop: int | None = None, positions: bool = True,
                 inset: float = 0.0):
        """(position, shading normal, geometric normal), each (n, 3) float64, of the covered
        texels texels[start:stop], interpolated now (bounded temporaries): a tile's worth.
        positions=False: the position is None (the tangent frames need only the normals).

        inset > 0: positions are kept at least `inset` (object units) inside their triangle
        (`inset_barycentrics`), as ray origins must be: a point on a triangle's edge, where the
        conservative band's closest points lie, is on the plane of the neighbouring face at a
        concave crease, and every ray from it would hit that face at t = 0 (V = 0)."""
        f = self.texel_face[start:stop]
        b12 = self.texel_barycentric[start:stop]
        n = len(f)
        position = np.empty((n, 3)) if positions else None
        normal = np.empty((n, 3))
        faces, fn = np.asarray(self.mesh.faces), self.face_normal
        for s in range(0, n, GEOMETRY_CHUNK):
            e = min(s + GEOMETRY_CHUNK, n)
            b = np.empty((e - s, 3))
            b[:, 1:] = b12[s:e]
            b[:, 0] = 1.0 - b12[s:e, 0] - b12[s:e, 1]
            corners = faces[f[s:e]]
            if positions:
                tri = self.mesh.vertices[corners]
                at = inset_barycentrics(b, tri, inset) if inset > 0 else b
                position[s:e] = np.einsum("kj,kjd->kd", at, tri)
            ns = np.einsum("kj,kjd->kd", b, self.mesh.normals[corners])
            normal[s:e] = unit_shading_normals(ns, fn[f[s:e]])
        return position, normal, fn[f]

    def for_frames(self) -> "GBuffer":
        """This G-buffer as the writer's tangent frames need it: barycentrics as float32 (24
        bytes per texel, not 32), the same arrays otherwise (so it costs 8 new bytes per texel
        while the bake still holds the texels, faces and coverage).  Float32 barycentrics move
        a frame by ~1e-7, far below the 16-bit maps' step."""
        return GBuffer(resolution=self.resolution, texels=self.texels, texel_face=self.texel_face,
                       texel_barycentric=self.texel_barycentric.astype(np.float32),
                       texel_coverage=self.texel_coverage, mesh=self.mesh,
                       face_normal=self.face_normal, _face_chart=self._face_chart)

    @property
    def texel_position(self) -> np.ndarray:
        """(k, 3) float64 surface point of each valid texel (built on each access)."""
        return self.geometry()[0]

    @property
    def texel_normal(self) -> np.ndarray:
        """(k, 3) float64 unit shading normal of each valid texel (built on each access)."""
        return self.geometry()[1]

    @property
    def texel_geometric_normal(self) -> np.ndarray:
        """(k, 3) float64 unit face normal of each valid texel."""
        return self.face_normal[self.texel_face]

    @property
    def face_chart(self) -> np.ndarray:
        """(m,) int32 chart of each face (chart_ids), computed on first use."""
        if self._face_chart is None:
            self._face_chart = chart_ids(self.mesh)
        return self._face_chart

    @property
    def texel_chart(self) -> np.ndarray:
        """(k,) int32 chart of each valid texel."""
        return self.face_chart[self.texel_face]

    # --- full (R, R) maps, built on each access ---------------------------------------------
    def full(self, values: np.ndarray, fill=0, dtype=None) -> np.ndarray:
        """Per-covered-texel values (k, ...) spread onto the (R, R, ...) map, `fill` elsewhere."""
        values = np.asarray(values)
        R = self.resolution
        out = np.full((R * R,) + values.shape[1:], fill, dtype=dtype or values.dtype)
        out[self.texels] = values
        return out.reshape((R, R) + values.shape[1:])

    @property
    def valid(self) -> np.ndarray:
        """(R, R) bool texels that hold surface values."""
        return self.full(np.ones(len(self.texels), dtype=bool), False)

    @property
    def position(self) -> np.ndarray:
        """(R, R, 3) float64 object-space surface point, 0 where empty."""
        return self.full(self.texel_position, 0.0)

    @property
    def normal(self) -> np.ndarray:
        """(R, R, 3) float64 unit shading normal, 0 where empty."""
        return self.full(self.texel_normal, 0.0)

    @property
    def geometric_normal(self) -> np.ndarray:
        """(R, R, 3) float64 unit face normal, 0 where empty."""
        return self.full(self.texel_geometric_normal, 0.0)

    @property
    def chart(self) -> np.ndarray:
        """(R, R) int32 chart id, −1 where empty."""
        return self.full(self.texel_chart, -1)

    @property
    def face(self) -> np.ndarray:
        """(R, R) int64 face index, −1 where empty."""
        return self.full(self.texel_face, -1, np.int64)

    @property
    def coverage(self) -> np.ndarray:
        """(R, R) float32 fraction of each texel inside triangles, 0 where empty."""
        return self.full(self.texel_coverage, 0.0)


def inset_barycentrics(b: np.ndarray, tri: np.ndarray, inset: float) -> np.ndarray:
    """Barycentrics (k, 3) moved so that the point lies at least `inset` from every edge of its
    triangle (k, 3, 3): b_i ≥ e_i = min(inset / h_i, 1/3), h_i the altitude from corner i, the
    excess taken from the other weights in proportion to what they have above their own floor.
    Points already that far inside keep their barycentrics bit for bit."""
    e0, e1, e2 = (tri[:, (i + 1) % 3] - tri[:, i] for i in range(3))        # edge i: i -> i+1
    double_area = np.linalg.norm(np.cross(e0, -e2), axis=1)
    opposite = np.stack([np.linalg.norm(e1, axis=1), np.linalg.norm(e2, axis=1),
                         np.linalg.norm(e0, axis=1)], axis=1)          # the edge facing corner i
    altitude = double_area[:, None] / np.maximum(opposite, 1e-300)
    floor = np.minimum(inset / np.maximum(altitude, 1e-300), 1.0 / 3.0)
    short = (b < floor).any(axis=1)
    if not short.any():
        return b
    out = b.copy()
    bs, fs = b[short], floor[short]
    above = np.maximum(bs - fs, 0.0)
    total = above.sum(axis=1, keepdims=True)
    share = np.divide(above, total, out=np.full_like(above, 1.0 / 3.0), where=total > 0)
    out[short] = fs + (1.0 - fs.sum(axis=1, keepdims=True)) * share
    return out


def unit_shading_normals(interpolated: np.ndarray, face_normal: np.ndarray) -> np.ndarray:
    """Interpolated vertex normals (k, 3) made unit; the face normal where they cancel (length
    ≤ 1e-12).  The bake's rule, shared by the tangent frames so both see the same N."""
    length = np.linalg.norm(interpolated, axis=1, keepdims=True)
    return np.where(length > 1e-12, interpolated / np.maximum(length, 1e-300), face_normal)
