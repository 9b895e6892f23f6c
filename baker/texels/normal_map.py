"""The asset's own normal map in the bake: each texel's hemisphere and cosine are about the
mapped normal where its material has a normalTexture (as Substance's "use normal map"), unless
`--ignore-normal-map`.

Decoding (glTF 2.0's normalTexture, what its sample viewer's shader does per pixel): the texture's
RGB as stored, sampled as its sampler says at the texel's interpolated normalTexture UV
(baker.common.texture_lookup), gives n_t = normalize((2·rgb − 1) · (scale, scale, 1)); the frame is
baker.texels.tangent_space's per-pixel MikkTSpace one, T = normalize(t − (N·t) N) of the
interpolated corner tangent t against the interpolated shading normal N, B = w · cross(N, T);
the mapped normal is normalize(x·T + y·B + z·N) (y toward +v: glTF's OpenGL convention).  Only
the shading normal changes: ray origins keep their offset along the geometric normal, and
directions below the geometric surface still count as occluded (baker.rays.visibility).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..common.texture_lookup import sample_texture
from ..gltf.materials import normal_textures
from ..meshes.tangents import row_dot
from .tangent_space import _orthonormal_tangent, asset_corner_tangents


@dataclass
class NormalMap:
    """Per face of the baked mesh (m faces): its normal texture (−1: none), the texture's UVs and
    the tangent frame (m, 3, 4) at its corners; the textures as
    (rgb (H, W, 3) float32, scale, mag_filter, wrap_s, wrap_t)."""

    texture: np.ndarray
    corner_uv: np.ndarray
    corner_tangent: np.ndarray
    textures: list

    def key_arrays(self) -> tuple:
        """(name, array) pairs of everything the mapped normals depend on: for the tiles' key."""
        named = [("normal map faces", self.texture), ("normal map uvs", self.corner_uv),
                 ("normal map tangents", self.corner_tangent)]
        for i, (rgb, *rest) in enumerate(self.textures):
            named += [(f"normal map {i}", rgb), (f"normal map {i} sampler", np.array(rest, float))]
        return tuple(named)

    def apply(self, normal: np.ndarray, face: np.ndarray, b12: np.ndarray) -> np.ndarray:
        """The mapped unit normals (k, 3) float64 of texels on faces `face` at barycentrics 1 and
        2 `b12`, whose interpolated unit shading normals are `normal` (unchanged off the map)."""
        tex = self.texture[face]
        sel = np.flatnonzero(tex >= 0)
        if not len(sel):
            return normal
        out = np.array(normal, dtype=np.float64)
        f = face[sel]
        bary = np.empty((len(sel), 3))
        bary[:, 1:] = b12[sel]
        bary[:, 0] = 1.0 - bary[:, 1] - bary[:, 2]
        n = out[sel]
        ct = self.corner_tangent[f]
        tan = _orthonormal_tangent(np.einsum("kj,kjd->kd", bary, ct[:, :, :3]), n)
        sign = np.where(np.einsum("kj,kj->k", bary, ct[:, :, 3]) < 0, -1.0, 1.0)
        bit = sign[:, None] * np.cross(n, tan)
        uv = np.einsum("kj,kjd->kd", bary, self.corner_uv[f])
        local = np.empty((len(sel), 3))
        for i in np.unique(tex[sel]):
            rgb, scale, mag, wrap_s, wrap_t = self.textures[i]
            at = np.flatnonzero(tex[sel] == i)
            local[at] = 2.0 * sample_texture(rgb, uv[at], mag, wrap_s, wrap_t).astype(np.float64) - 1.0
            local[at, :2] *= scale
        mapped = local[:, :1] * tan + local[:, 1:2] * bit + local[:, 2:] * n
        length = np.sqrt(row_dot(mapped, mapped))
        ok = length > 1e-12                      # a zero texel: the interpolated normal stays
        out[sel[ok]] = mapped[ok] / length[ok, None]
        return out


def load_normal_map(mesh) -> NormalMap | None:
    """The NormalMap of a baked Mesh from a glTF source; None without any normalTexture."""
    maps = normal_textures(mesh)
    if maps is None:
        return None
    return NormalMap(maps["texture"], maps["corner_uv"], asset_corner_tangents(mesh),
                     maps["textures"])


def mapped_geometry(gbuffer, normal_map: NormalMap | None, inset: float):
    """`GBuffer.geometry` with origins inset by `inset` (its (start, stop) tile form), the shading
    normals mapped by `normal_map` where it has one."""
    plain = functools.partial(gbuffer.geometry, inset=inset)
    if normal_map is None:
        return plain

    def geometry(start: int = 0, stop: int | None = None, positions: bool = True):
        position, normal, geo = plain(start, stop, positions=positions)
        return (position, normal_map.apply(normal, gbuffer.texel_face[start:stop],
                                           gbuffer.texel_barycentric[start:stop]), geo)

    return geometry
