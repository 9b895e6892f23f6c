"""What the figures share: their sizes (full and small) and the work several of them reuse.

`Work` makes bundles, environments and one GL context on first use, so that every figure
pulls what it needs and nothing is made twice in a run.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from scenes.library import ENVIRONMENT_NAMES as ENVIRONMENTS


@dataclass(frozen=True)
class Sizes:
    """Resolutions and counts of one figure set."""

    name: str
    vm_resolution: int = 400          # Figures 2, 3, 6, animation, mipmaps: the seed's 400×400 …
    vm_rays: int = 100                # … with 100 rays
    quality_resolution: int = 128     # Figure 4 (texture-space comparison)
    reference_samples: int = 2048     # per texel, per rotation
    rotations: tuple = (0.0, 90.0, 180.0, 270.0)
    image_rotation: float = 90.0      # the rotation Figure 4's pictures show
    cell: int = 240                   # rendered frames in Figures 3, 4
    figure1: int = 400
    env_width: int = 256
    gif_size: tuple = (320, 240)
    gif_frames: int = 36
    adaptive_resolution: int = 200
    adaptive_cap: int = 256
    adaptive_reference: int = 1024
    fixed_counts: tuple = (16, 32, 64, 128, 256)
    mip_frame: int = 56
    mip_zoom: int = 4
    mip_supersample: int = 8
    msaa: int = 4


SIZES = {
    "full": Sizes("full"),
    "small": Sizes("small", vm_resolution=48, vm_rays=16, quality_resolution=32, reference_samples=1024,
                   cell=64, figure1=96, env_width=64, gif_size=(64, 48), gif_frames=4,
                   adaptive_resolution=32, adaptive_cap=64, adaptive_reference=256,
                   fixed_counts=(8, 16, 32, 64), mip_frame=24, mip_zoom=2, mip_supersample=4, msaa=0),
}


class Work:
    """What several figures share, made once on first use: bundles, environments, a GL context."""

    def __init__(self, sizes: Sizes, tmp: Path, threads: int | None, log):
        self.sizes, self.tmp, self.threads, self.log = sizes, tmp, threads, log
        self._ctx = None

    # -- scenes --------------------------------------------------------------------------------
    @cached_property
    def mesh_path(self) -> Path:
        from scenes.library import scene_path

        return scene_path("face-mask")

    def bake(self, name: str, resolution: int, rays: int, weighting: str = "uniform",
             transfer: bool = False):
        from baker.pipeline.bake import bake_file
        from baker.bundle.read import read_bundle

        self.log(f"baking the face mask: {resolution}×{resolution}, {rays} rays, {weighting}"
                 + (", with the SH transfer" if transfer else ""))
        path = bake_file(self.mesh_path, self.tmp / f"{name}.vm", resolution=resolution, rays=rays,
                         weighting=weighting, threads=self.threads, force=True, quiet=True,
                         **({"transfer": True} if transfer else {}))
        bundle = read_bundle(path)
        m = bundle.meta
        self.log(f"  {m['texels']:,} texels, {m['rays_cast']:,} rays in {m['seconds']:.2f} s "
                 f"({m['rays_per_second'] / 1e6:.2f} M rays/s)")
        return bundle

    @cached_property
    def main_bundle(self):
        return self.bake("face-mask", self.sizes.vm_resolution, self.sizes.vm_rays)

    @cached_property
    def quality_bundles(self):
        res = self.sizes.quality_resolution
        return (self.bake("quality-uniform", res, self.sizes.vm_rays),
                self.bake("quality-cosine", res, self.sizes.vm_rays, "cosine", transfer=True))

    @cached_property
    def environments(self) -> dict:
        """name → (radiance (H, 2H, 3), exact irradiance map E)."""
        import numpy as np

        from baker.environments.envmap import load_environment
        from baker.environments.irradiance import irradiance_map
        from scenes.library import scene_path

        envs = {}
        for name in ENVIRONMENTS:
            env = load_environment(scene_path(name))
            envs[name] = (env.radiance, irradiance_map(env.radiance).astype(np.float32))
        return envs

    # -- rendering -----------------------------------------------------------------------------
    @property
    def ctx(self):
        if self._ctx is None:
            from .. import context

            self._ctx = context.headless_context()
        return self._ctx

    def scene(self, bundle, env: str | None):
        """SceneData of a bundle under a named environment (None: white, L = 1)."""
        import numpy as np

        from ..scene import mesh_arrays, white_environment
        from ..view_data import SceneData

        vertices, normals, uv, faces = mesh_arrays(bundle.mesh())
        radiance, E = white_environment() if env is None else self.environments[env]
        vm = np.dstack([bundle.visibility, bundle.bent]).astype(np.float32)
        return SceneData(vertices=vertices, normals=normals, uv=uv, faces=faces, vm=vm,
                         environment=radiance, irradiance=E)

    def viewer(self, data, size, gbuffer: bool = False, msaa: int | None = None):
        from ..headless import HeadlessViewer

        samples = 0 if gbuffer else (self.sizes.msaa if msaa is None else msaa)
        return HeadlessViewer(data, size=tuple(size), samples=samples, gbuffer=gbuffer, ctx=self.ctx)

    def camera(self, data):
        from ..camera import default_camera

        return default_camera(data.vertices, fov_y=35.0)

    def release(self) -> None:
        if self._ctx is not None:
            self._ctx.release()
            self._ctx = None
