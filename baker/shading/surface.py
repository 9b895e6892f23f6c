"""The surface behind each texel of a bundle, re-rasterised from its mesh (baker.texels.gbuffer).

The bake rasterises exactly the float32 mesh that mesh.glb stores, so re-rasterising the
bundle's mesh finds the baked texels; `texel_geometry` checks that and caches the result on
the Bundle object.  `surface_texels` gathers the texels with surface for ray tracing (and puts
their results back, gutters filled by pull-push like the VM); `bundle_occluder` is the Embree
scene of the bundle's mesh they are traced against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..bundle.spec import Bundle
from ..common.errors import UserError
from ..texels.filtering import pull_push_fill
from ..texels.rasterizer import rasterize
from ..meshes.mesh import Mesh

# Fraction of covered texels where the re-rasterised coverage may differ from the bundle's.  The
# bake rasterises exactly the float32 mesh that mesh.glb stores, so in practice none differ.
_MISMATCH_TOLERANCE = 0.001


@dataclass
class TexelGeometry:
    """Per-texel surface of a bundle, re-rasterised from its mesh: (R, R, 3) float64 arrays.

    mask: (R, R) bool texels with surface values both in the bundle and in the G-buffer;
    face: (R, R) int32 the triangle behind each texel (−1 where empty) and barycentric:
    (R, R, 3) float32 the point's weights of its corners (the lights' shadow terminator needs
    them, baker.rays.light_visibility.terminator_origins: float32 weights move its small shift
    by ~1e-7 of itself, at 12 bytes a texel).
    """

    position: np.ndarray
    normal: np.ndarray
    geometric_normal: np.ndarray
    mask: np.ndarray
    face: np.ndarray | None = None
    barycentric: np.ndarray | None = None


def bundle_mesh(bundle: Bundle):
    """The bundle's mesh as a baker.meshes.mesh.Mesh (positions, faces, vertex normals, UVs)."""
    tm = bundle.mesh()
    uv = getattr(tm.visual, "uv", None)
    if uv is None or len(uv) != len(tm.vertices):
        raise UserError(f"{bundle.path}: mesh.glb has no UVs (not a vismap bundle mesh)")
    normals = np.asarray(tm.vertex_normals, dtype=np.float64)
    return Mesh(vertices=np.asarray(tm.vertices, dtype=np.float64),
                faces=np.asarray(tm.faces, dtype=np.int64), normals=normals,
                uvs=np.asarray(uv, dtype=np.float64), name=str(bundle.path.name),
                source_sha256=str(bundle.meta.get("mesh_sha256", "")), skipped_degenerate=0)


def texel_geometry(bundle: Bundle) -> TexelGeometry:
    """Position, shading and geometric normals per texel (baker.texels.rasterizer.rasterize), computed
    once per Bundle object (kept on it).

    Raises UserError when the re-rasterised coverage disagrees with the bundle's on more than
    0.1 % of its texels (the mesh and the map do not belong together); `mask` is where both agree
    that there is surface.
    """
    if bundle.texel_geometry is not None:
        return bundle.texel_geometry
    gbuf = rasterize(bundle_mesh(bundle), bundle.resolution)
    covered = bundle.coverage
    differ = int((gbuf.valid != covered).sum())
    if differ > _MISMATCH_TOLERANCE * max(int(covered.sum()), 1):
        raise UserError(f"{bundle.path}: the mesh does not match the visibility map "
                        f"({differ} of {int(covered.sum())} covered texels differ)")
    b12 = gbuf.texel_barycentric
    barycentric = gbuf.full(np.column_stack([1.0 - b12[:, 0] - b12[:, 1], b12]).astype(np.float32), 0.0)
    bundle.texel_geometry = TexelGeometry(position=gbuf.position, normal=gbuf.normal,
                                          geometric_normal=gbuf.geometric_normal,
                                          mask=gbuf.valid & covered, face=gbuf.full(gbuf.texel_face, -1),
                                          barycentric=barycentric)
    return bundle.texel_geometry


@dataclass
class SurfaceTexels:
    """The texels with surface, row-major: flat indices into the (R, R) map and their position,
    shading normal and geometric normal, (k, 3) float64 each; their face (k,) int32 and
    barycentrics (k, 3) float32."""

    mask: np.ndarray
    index: np.ndarray
    position: np.ndarray
    normal: np.ndarray
    geometric_normal: np.ndarray
    face: np.ndarray | None = None
    barycentric: np.ndarray | None = None

    def to_map(self, values: np.ndarray) -> np.ndarray:
        """values (k, 3) at these texels as an (R, R, 3) float32 map, gutters filled."""
        rgb = np.zeros(self.mask.shape + (3,), dtype=np.float32)
        rgb.reshape(-1, 3)[self.index] = values
        return fill_gutters(rgb, self.mask)


def surface_texels(bundle: Bundle) -> SurfaceTexels:
    """The bundle's texels with surface (`texel_geometry`'s mask) and their geometry, gathered."""
    geo = texel_geometry(bundle)
    index = np.flatnonzero(geo.mask.reshape(-1))
    return SurfaceTexels(mask=geo.mask, index=index,
                         position=geo.position.reshape(-1, 3)[index],
                         normal=geo.normal.reshape(-1, 3)[index],
                         geometric_normal=geo.geometric_normal.reshape(-1, 3)[index],
                         face=geo.face.reshape(-1)[index], barycentric=geo.barycentric.reshape(-1, 3)[index])


def bundle_occluder(bundle: Bundle, threads: int | None = None):
    """The Embree scene (baker.rays.raytrace.Occluder) of the bundle's mesh, `threads` per query."""
    from ..rays.raytrace import Occluder       # Embree only where rays are traced

    mesh = bundle_mesh(bundle)
    return Occluder(mesh.vertices, mesh.faces, threads=threads)


def fill_gutters(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """rgb (R, R, 3) with the texels outside `mask` filled by pull-push from those inside."""
    if mask.all() or not mask.any():
        return rgb
    return pull_push_fill(rgb, mask).astype(np.float32)
