"""Tangent-space bent normals: per-texel tangent frames of a baked mesh, the conversions from
and to object space, and the encodings engines read (Unreal, Unity, Substance, xNormal).

Frame per texel (MikkTSpace's "per-pixel" convention, what a glTF shader does with the
interpolated NORMAL and TANGENT attributes): the G-buffer's triangle and barycentrics
(baker.texels.rasterizer.rasterize, the same texels and points the bake used), then
    N = normalize(interpolated vertex normal)           (the bake's shading normal)
    T = normalize(t − (N·t) N),  t = interpolated corner tangent xyz  (Gram–Schmidt)
    B = w · cross(N, T),         w = sign of the interpolated corner w (±1)
an orthonormal frame, so a unit bent normal stays unit and the inverse is the transpose.
(MikkTSpace's cheapest decode, normalize(x·t + y·B + z·n) with the raw interpolants, differs
from this by the interpolants' loss of length inside a triangle: second order in curvature.)

Tangent-space components (x, y, z) = (B·T, B·B_frame, B·N): x toward +u, z along the normal.
convention "opengl" (glTF, Blender, Unity, Substance's default): y toward +v, up the image.
convention "directx" (Unreal, 3ds Max): y toward −v (green flipped).
Texels outside the G-buffer (gutters) hold the neutral (0, 0, 1).

Files (written by baker.bundle; maps' row 0 is the top of the texture, v = 1):
  bent_normals_tangent.png  16-bit RGB, linear data (gAMA 1.0, no sRGB chunk): R, G, B =
                            0.5·(x, y, z) + 0.5, so the neutral (0, 0, 1) is (0.5, 0.5, 1.0)
  bent_normals_tangent.exr  float32 channels R, G, B = x, y, z in [−1, 1]; attribute
                            vismap:tangent_space names the convention
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .rasterizer import rasterize
from .gbuffer import unit_shading_normals
from ..meshes.mesh import Mesh
from ..meshes.tangents import corner_tangents, row_dot

CONVENTIONS = ("opengl", "directx")
TANGENT_PNG = "bent_normals_tangent.png"
TANGENT_EXR = "bent_normals_tangent.exr"
TANGENT_EXR_CHANNELS = ("R", "G", "B")
NEUTRAL = np.array([0.0, 0.0, 1.0])


@dataclass
class TexelFrames:
    """Per-texel orthonormal tangent frames; all (R, R, 3) float64 except sign and valid."""

    tangent: np.ndarray      # T, unit, orthogonal to normal
    bitangent: np.ndarray    # B = sign · cross(N, T)
    normal: np.ndarray       # N, the interpolated unit shading normal
    sign: np.ndarray         # (R, R) float64 ±1 (1 in gutters)
    valid: np.ndarray        # (R, R) bool, the G-buffer's texels

    @property
    def resolution(self) -> int:
        return int(self.valid.shape[0])


def texel_frames(mesh: Mesh, corner_tangents: np.ndarray, resolution: int) -> TexelFrames:
    """The tangent frame of every texel of `mesh` (with UVs) at `resolution`, as full maps.

    corner_tangents: (m, 3, 4) per face corner (baker.meshes.tangents.corner_tangents, or a glTF
    TANGENT attribute read back per corner).  The texels, their triangles, barycentrics and
    shading normals are baker.texels.rasterizer.rasterize's, the very ones the bake used.  For tests and
    small maps; `tangent_space_bent` converts a map a tile at a time without full frame maps.
    """
    g, ct = _rasterised(mesh, corner_tangents, resolution)
    tan, bit, n, sign = _frames(g, ct, 0, len(g.texels))
    valid = g.valid

    def full(values, fill):
        out = np.empty((resolution, resolution) + values.shape[1:])
        out[...] = fill
        out[valid] = values
        return out

    return TexelFrames(tangent=full(tan, [1.0, 0.0, 0.0]), bitangent=full(bit, [0.0, 1.0, 0.0]),
                       normal=full(n, [0.0, 0.0, 1.0]), sign=full(sign, 1.0), valid=valid)


def tangent_space_bent(mesh: Mesh, corner_tangents: np.ndarray, bent: np.ndarray,
                       convention: str = "opengl", gbuffer=None) -> np.ndarray:
    """`to_tangent_space(bent, texel_frames(...))` as (R, R, 3) float32, computed a tile of
    covered texels at a time (the frames never exist as full maps: 4096² stays in memory).
    gbuffer: rasterize(mesh, R) when the caller has it (the bake's own)."""
    green = _check_convention(convention)
    R = bent.shape[0]
    g, ct = _rasterised(mesh, corner_tangents, R, gbuffer)
    out = np.empty((R * R, 3), dtype=np.float32)
    out[:] = NEUTRAL
    flat = np.asarray(bent).reshape(-1, 3)
    # per face corner (m, 3, 7): shading normal, tangent xyz, w: one gather per texel, not three
    corner = np.concatenate([np.asarray(mesh.normals, np.float64)[np.asarray(mesh.faces)], ct],
                            axis=2)

    def convert(start: int) -> None:          # tiles write disjoint texels: thread-safe
        stop = min(start + _TILE, len(g.texels))
        texels = g.texels[start:stop]
        out[texels] = _tile_tangent_bent(corner, g.face_normal, g.texel_face[start:stop],
                                         g.texel_barycentric[start:stop], flat[texels], green)

    starts = range(0, len(g.texels), _TILE)
    if len(starts) > 1 and _WORKERS > 1:      # numpy releases the GIL: tiles on every core
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(_WORKERS, thread_name_prefix="vismap-frames") as pool:
            for _ in pool.map(convert, starts):
                pass
    else:
        for start in starts:
            convert(start)
    return out.reshape(R, R, 3)


_TILE = 1 << 14        # texels converted at once (temporaries stay in cache: 2¹⁶ is 1.5x slower)
_WORKERS = min(os.cpu_count() or 1, 8)


def _tile_tangent_bent(corner: np.ndarray, face_normal: np.ndarray, f: np.ndarray,
                       b12: np.ndarray, bent: np.ndarray, green: float) -> np.ndarray:
    """(k, 3) tangent-space bent normals of k texels (faces f, barycentrics b12, object-space
    `bent`): `_frames` and `to_tangent_space` fused, with the bitangent's dot product taken as
    the triple product b · (N × T) and no frame arrays kept (a tile costs a third as much)."""
    bary = np.empty((len(f), 3))
    bary[:, 1:] = b12
    bary[:, 0] = 1.0 - bary[:, 1] - bary[:, 2]
    v = np.einsum("kj,kjd->kd", bary, corner[f])                  # (k, 7) interpolated
    n, t = unit_shading_normals(v[:, :3], face_normal[f]), v[:, 3:6]   # GBuffer.geometry's N
    tan = _orthonormal_tangent(t, n)
    b = np.asarray(bent, dtype=np.float64)
    y = (b[:, 0] * (n[:, 1] * tan[:, 2] - n[:, 2] * tan[:, 1])
         + b[:, 1] * (n[:, 2] * tan[:, 0] - n[:, 0] * tan[:, 2])
         + b[:, 2] * (n[:, 0] * tan[:, 1] - n[:, 1] * tan[:, 0]))
    y *= np.where(v[:, 6] < 0, -green, green)
    return np.stack([row_dot(b, tan), y, row_dot(b, n)], axis=1)


def _rasterised(mesh: Mesh, corner_tangents: np.ndarray, resolution: int, gbuffer=None):
    """The bake's G-buffer of `mesh` (`gbuffer`, else rasterised now) and the checked
    (m, 3, 4) corner tangents."""
    if mesh.uvs is None:
        raise ValueError("tangent frames need a mesh with UVs")
    m = len(mesh.faces)
    ct = np.asarray(corner_tangents, dtype=np.float64)
    if ct.shape != (m, 3, 4):
        raise ValueError(f"corner_tangents must be (m, 3, 4) = ({m}, 3, 4), not {ct.shape}")
    if gbuffer is not None and gbuffer.resolution == resolution and gbuffer.mesh is mesh:
        return gbuffer, ct
    return rasterize(mesh, resolution), ct


def _frames(g, ct: np.ndarray, start: int, stop: int):
    """(T, B, N, sign) of the covered texels g.texels[start:stop]: the corner tangents at each
    texel's barycentrics, Gram–Schmidt'd against its shading normal (GBuffer.geometry)."""
    f = g.texel_face[start:stop]
    bary = np.empty((len(f), 3))
    bary[:, 1:] = g.texel_barycentric[start:stop]
    bary[:, 0] = 1.0 - bary[:, 1] - bary[:, 2]
    n = g.geometry(start, stop, positions=False)[1]
    t = np.einsum("kj,kjd->kd", bary, ct[f, :, :3])
    w = np.einsum("kj,kj->k", bary, ct[f, :, 3])
    sign = np.where(w < 0, -1.0, 1.0)
    tan = _orthonormal_tangent(t, n)
    return tan, sign[:, None] * np.cross(n, tan), n, sign


def _orthonormal_tangent(t: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Gram–Schmidt of t against unit n; where t is (nearly) along n, x (or y) instead."""
    t = t - row_dot(t, n)[:, None] * n
    length = np.sqrt(row_dot(t, t))
    bad = length <= 1e-9
    if bad.any():
        x = np.zeros((int(bad.sum()), 3))
        along = np.abs(n[bad, 0]) > 0.9
        x[~along, 0] = 1.0
        x[along, 1] = 1.0
        x -= row_dot(x, n[bad])[:, None] * n[bad]
        t[bad] = x
        length[bad] = np.sqrt(row_dot(x, x))
    return t / length[:, None]


def _check_convention(convention: str) -> float:
    if convention not in CONVENTIONS:
        raise ValueError(f"convention must be one of {CONVENTIONS}, not {convention!r}")
    return 1.0 if convention == "opengl" else -1.0


def to_tangent_space(bent: np.ndarray, frames: TexelFrames,
                     convention: str = "opengl") -> np.ndarray:
    """(R, R, 3) object-space vectors -> (R, R, 3) tangent-space (x, y, z); gutters (0, 0, 1)."""
    green = _check_convention(convention)
    bent = np.asarray(bent, dtype=np.float64)
    if bent.shape != frames.tangent.shape:
        raise ValueError(f"bent must be {frames.tangent.shape}, not {bent.shape}")
    out = np.stack([(bent * frames.tangent).sum(-1), green * (bent * frames.bitangent).sum(-1),
                    (bent * frames.normal).sum(-1)], axis=-1)
    out[~frames.valid] = NEUTRAL
    return out


def to_object_space(tangent_bent: np.ndarray, frames: TexelFrames,
                    convention: str = "opengl") -> np.ndarray:
    """The inverse of `to_tangent_space`: (R, R, 3) object-space vectors; gutters (0, 0, 0)."""
    green = _check_convention(convention)
    tb = np.asarray(tangent_bent, dtype=np.float64)
    if tb.shape != frames.tangent.shape:
        raise ValueError(f"tangent_bent must be {frames.tangent.shape}, not {tb.shape}")
    out = (tb[..., 0:1] * frames.tangent + (green * tb[..., 1:2]) * frames.bitangent
           + tb[..., 2:3] * frames.normal)
    out[~frames.valid] = 0.0
    return out


def tangent_png_pixels(tangent_bent: np.ndarray, bits: int = 16) -> np.ndarray:
    """(R, R, 3) tangent-space vectors -> the PNG's linear RGB, 0.5·v + 0.5 quantised to
    uint16 (bits=16, bent_normals_tangent.png) or uint8 (bits=8)."""
    if bits not in (8, 16):
        raise ValueError("bits must be 8 or 16")
    top = 65535.0 if bits == 16 else 255.0
    encoded = np.clip(0.5 * np.asarray(tangent_bent, dtype=np.float64) + 0.5, 0.0, 1.0)
    return np.round(encoded * top).astype(np.uint16 if bits == 16 else np.uint8)


def tangent_from_png_pixels(pixels: np.ndarray) -> np.ndarray:
    """The decode of `tangent_png_pixels` (8 or 16 bit by dtype): 2·p/max − 1, not
    renormalised."""
    pixels = np.asarray(pixels)
    top = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}.get(pixels.dtype)
    if top is None:
        raise ValueError(f"PNG pixels must be uint8 or uint16, not {pixels.dtype}")
    return 2.0 * (pixels.astype(np.float64) / top) - 1.0


def tangent_exr_pixels(tangent_bent: np.ndarray) -> np.ndarray:
    """(R, R, 3) float32 x, y, z in [−1, 1]: the channels R, G, B of bent_normals_tangent.exr."""
    return np.clip(np.asarray(tangent_bent, dtype=np.float64), -1.0, 1.0).astype(np.float32)


def write_tangent_maps(folder: str | os.PathLike, tangent_bent: np.ndarray,
                       convention: str = "opengl", png_pool=None):
    """Write bent_normals_tangent.png (16-bit, linear) and .exr into `folder` (atomic writes,
    baker.common.images); for the bundle, which writes into its temporary folder.  A float
    `tangent_bent` is clipped to [-1, 1] in place.

    png_pool: an executor to write the PNG on while the EXR is written here; then the PNG's
    future is returned (its .result() raises a failed write), else None."""
    from pathlib import Path

    from ..common.images import write_exr, write_png

    _check_convention(convention)
    folder = Path(folder)
    # clipped in place first (no full-size copy at 4096²), which leaves the PNG's codes as
    # they are: 0.5·v + 0.5 maps [-1, 1] onto [0, 1] exactly and write_png clips to [0, 1];
    # then 0.5·v + 0.5 in the map's own precision (tangent_png_pixels' codes for a float64
    # map) quantised by write_png a block of rows at a time, and the EXR, from the same array
    tb = np.asarray(tangent_bent)
    if tb.dtype not in (np.float32, np.float64):
        tb = tb.astype(np.float32)
    np.clip(tb, -1.0, 1.0, out=tb)
    png = dict(path=folder / TANGENT_PNG, pixels=tb, bits=16, colour="linear", scale=0.5, offset=0.5)
    future = png_pool.submit(write_png, **png) if png_pool is not None else write_png(**png)
    write_exr(folder / TANGENT_EXR, tb, TANGENT_EXR_CHANNELS, {
        "vismap:tangent_space": f"MikkTSpace per-pixel (B = w cross(N, T)), {convention} "
                                "(y " + ("+v" if convention == "opengl" else "-v") + "); "
                                "row 0 = top (v=1); gutters (0,0,1)",
    })
    return future


def bundle_tangents(asset: Mesh, bent: np.ndarray, convention: str = "opengl", gbuffer=None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(corner tangents (m, 3, 4), tangent-space bent map (R, R, 3)) for a baked mesh.

    The frames are glTF's: a source primitive's own TANGENT where it has one (kept in mesh.glb),
    else MikkTSpace on the UVs glTF derives tangents from (baker.gltf.readback.frame_uvs: the
    normalTexture's set, else TEXCOORD_0, else the baked UVs), so an engine that reads mesh.glb's
    TANGENT decodes the map to the bake's object-space bent normals."""
    tangents = asset_corner_tangents(asset)
    return tangents, tangent_space_bent(asset, tangents, bent, convention, gbuffer)


def asset_corner_tangents(asset: Mesh) -> np.ndarray:
    """(m, 3, 4) glTF's tangent frames per face corner of a baked mesh: the source's own TANGENT
    where a primitive has one, else MikkTSpace on baker.gltf.readback.frame_uvs' UVs."""
    from ..gltf.readback import frame_uvs, source_tangents

    tangents = corner_tangents(asset.vertices, asset.normals, asset.faces, frame_uvs(asset))
    own = source_tangents(asset)
    if own is not None:
        keep = ~np.isnan(own[:, 0, 0])
        tangents[keep] = own[keep]
    return tangents
