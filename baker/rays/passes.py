"""Which ray hits do not occlude: cut-outs (glTF alphaMode MASK, BLEND taken as MASK at 0.5) and,
with `--ignore-backfaces`, the backs of faces.

`RayPasses` holds, per face of the occluding mesh, what decides whether a hit at barycentrics
(u, v) lets the ray go on: the alpha cutoff (0: the face always occludes), the base-colour alpha
at its three corners (baseColorFactor alpha × COLOR_0 alpha: both linear across the face, so
their product is interpolated as one), the base-colour UVs at its corners (KHR_texture_transform
applied, v up) and the alpha channel of its baseColorTexture, sampled as the glTF sampler says
(baker.common.texture_lookup).  A hit
passes where factor × texture × vertex colour alpha < cutoff (glTF: "fully transparent
otherwise"), or where it is on the back of a face that `back_passes` marks: d · N_g > 0, N_g the
counter-clockwise face normal.  baker.rays.raytrace.Occluder continues rays past such hits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..common.texture_lookup import CLAMP, LINEAR, MIRROR, NEAREST, REPEAT, sample_texture

__all__ = ["AlphaTexture", "RayPasses", "ray_passes", "sample_alpha", "CLAMP", "MIRROR", "NEAREST",
           "REPEAT"]


@dataclass(frozen=True)
class AlphaTexture:
    """A base-colour texture's alpha (H, W) float32, row 0 = the image's top (glTF v = 0), and
    its sampler's magnification filter and wrap modes (GL enums)."""

    alpha: np.ndarray
    mag_filter: int = LINEAR
    wrap_s: int = REPEAT
    wrap_t: int = REPEAT


@dataclass
class RayPasses:
    """Per face of the occluder (m faces): what lets a hit pass (module docstring).

    cutoff (m,) float32: a hit passes where its alpha is below it (0: never).  corner_alpha
    (m, 3) float32, corner_uv (m, 3, 2) float32 (v up), texture (m,) int32 index into
    `textures` (−1: no texture): needed only where cutoff > 0.  back_passes (m,) bool or None:
    hits on these faces' backs pass.  max_rounds: how many hits a ray may pass before it counts
    as occluded (a bound on the rounds; rays left then are counted, `Occluder.unfinished`)."""

    cutoff: np.ndarray | None = None
    corner_alpha: np.ndarray | None = None
    corner_uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    textures: tuple = ()
    back_passes: np.ndarray | None = None
    max_rounds: int = 64
    _maybe: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def maybe(self) -> np.ndarray | None:
        """(m,) bool: faces a hit may pass (the others always occlude); None when none may."""
        if self._maybe is None:
            m = [a for a in ((self.cutoff > 0) if self.cutoff is not None else None,
                             self.back_passes) if a is not None]
            maybe = np.logical_or.reduce(m) if m else np.zeros(0, bool)
            self._maybe = maybe if maybe.any() else np.zeros(0, bool)
        return self._maybe if len(self._maybe) else None

    @property
    def active(self) -> bool:
        return self.maybe is not None

    def key_arrays(self) -> tuple:
        """(name, array) pairs of everything a hit's passing depends on: for cache keys."""
        named = [(name, getattr(self, name)) for name in
                 ("cutoff", "corner_alpha", "corner_uv", "texture", "back_passes")
                 if getattr(self, name) is not None]
        for i, t in enumerate(self.textures):
            named += [(f"texture {i}", t.alpha),
                      (f"sampler {i}", np.array([t.mag_filter, t.wrap_s, t.wrap_t]))]
        return (*named, ("max_rounds", np.array([self.max_rounds])))

    def passes(self, face: np.ndarray, u: np.ndarray, v: np.ndarray, direction: np.ndarray,
               geo_normal: np.ndarray) -> np.ndarray:
        """(h,) bool: the hits on faces `face` at Embree barycentrics (u, v) (weights of corners
        1 and 2) along `direction` let the ray pass.  geo_normal (h, 3): the faces' normals."""
        out = np.zeros(len(face), dtype=bool)
        if self.back_passes is not None:
            back = np.einsum("ij,ij->i", direction, geo_normal) > 0
            out |= back & self.back_passes[face]
        if self.cutoff is not None:
            cutoff = self.cutoff[face]
            todo = np.flatnonzero((cutoff > 0) & ~out)
            if len(todo):
                out[todo] = self.alpha(face[todo], u[todo], v[todo]) < cutoff[todo]
        return out

    def alpha(self, face: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Base-colour alpha at barycentrics (u, v) of faces `face`: corners interpolated, times
        the texture's alpha at the interpolated UV."""
        w = np.column_stack([1.0 - u - v, u, v]).astype(np.float32)
        alpha = np.einsum("ij,ij->i", w, self.corner_alpha[face])
        tex = self.texture[face]
        for i in np.unique(tex[tex >= 0]):
            sel = np.flatnonzero(tex == i)
            uv = np.einsum("ij,ijk->ik", w[sel], self.corner_uv[face[sel]])
            alpha[sel] *= sample_alpha(self.textures[i], uv)
        return alpha


def sample_alpha(texture: AlphaTexture, uv: np.ndarray) -> np.ndarray:
    """The texture's alpha at UVs (k, 2) (v up), as its sampler reads it."""
    return sample_texture(texture.alpha, uv, texture.mag_filter, texture.wrap_s, texture.wrap_t)


def ray_passes(cutouts: dict | None, two_sided: np.ndarray | None, ignore_backfaces: bool,
               face_count: int, report=None) -> RayPasses | None:
    """The RayPasses of a bake (None: every hit occludes, the plain OCCLUDED path).

    cutouts: baker.gltf.materials.cutouts' fields (None: no cut-out face); ignore_backfaces: hits
    on the back of a face pass, except on double-sided faces (`two_sided` (m,) bool), which have
    no back.  report(line) is told that BLEND materials are baked as MASK at 0.5."""
    fields, textures = {}, ()
    if cutouts is not None:
        fields = {k: cutouts[k] for k in ("cutoff", "corner_alpha", "corner_uv", "texture")}
        textures = tuple(AlphaTexture(*t) for t in cutouts["textures"])
        if cutouts.get("blend") and report is not None:
            report(f"{cutouts['blend']} BLEND material{'s' if cutouts['blend'] > 1 else ''} "
                   "baked as MASK at alphaCutoff 0.5 (a ray passes or stops)")
    back = None
    if ignore_backfaces:
        back = np.ones(face_count, bool) if two_sided is None else ~np.asarray(two_sided, bool)
    passes = RayPasses(**fields, textures=textures, back_passes=back)
    return passes if passes.active else None
