"""`vismap figures -o DIR`: the seed's figures 1–6, its quality comparison with numbers, the
environment-rotation animation, adaptive sampling and mip-mapping — from the bundled scenes.

Everything is made here from `scenes.library` (the face mask, the three procedural
environments), baked fresh in a temporary folder (so the printed bake times are this run's),
rendered through the headless viewer (EGL) and laid out with PIL (viewer.figures_layout).
`--real` adds the Figure 4 table for the HDRs in ../shared/data.  `--size small` (or `--quick`)
runs the same pipeline at tiny resolutions, ray and sample counts: that is what the test runs.

Outputs (in DIR): see `OUTPUTS`; `figures.json` records the sizes, the numbers and the time
each figure took.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from baker.errors import UserError

DATA_DIR = Path(__file__).resolve().parents[2] / "shared" / "data"
ENVIRONMENTS = ("overcast", "clear-sky", "interior")
FIGURES = ("1", "2", "3", "4", "5", "6", "animation", "adaptive", "mipmaps")
OUTPUTS = {
    "1": ["figure1-face-mask.png"],
    "2": ["figure2-visibility-map.png"],
    "3": ["figure3-environments.png"],
    "4": ["figure4-quality.png", "figure4-quality.md", "figure4-quality.json"],
    "5": ["figure5-ray-directions.png"],
    "6": ["figure6-ambient-occlusion.png"],
    "animation": ["animation-environment-rotation.gif"],
    "adaptive": ["adaptive-sampling.png"],
    "mipmaps": ["mipmapping.png"],
}
REAL_OUTPUTS = ["figure4-quality-real.md", "figure4-quality-real.json"]
MANIFEST = "figures.json"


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


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "figures", help="regenerate the seed's figures, the quality table and the animation",
        description="Bake the face mask, shade it under the three procedural environments and write "
                    "the seed's Figures 1-6 (labelled PNGs), the Figure 4 quality table (Markdown and "
                    "JSON), the environment-rotation GIF, the adaptive-sampling heat map and the "
                    "mip-mapping comparison. A few minutes on 2 cores at --size full.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("-o", "--output", default="docs/figures", help="output folder")
    p.add_argument("--size", default="full", choices=sorted(SIZES),
                   help="full: the seed's sizes; small: tiny resolutions and counts (tests)")
    p.add_argument("--quick", action="store_true", help="same as --size small")
    p.add_argument("--real", action="store_true",
                   help="also the Figure 4 table for the HDR environments in --data")
    p.add_argument("--data", default=str(DATA_DIR), help="folder of real .hdr environments for --real")
    p.add_argument("--only", default=",".join(FIGURES),
                   help=f"comma-separated subset of {','.join(FIGURES)}")
    p.add_argument("--threads", type=int, default=None, help="threads for ray tracing (None: all cores)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)


class Log:
    """Progress lines on stderr: `figures [12.3 s] message`."""

    def __init__(self, quiet: bool):
        self.quiet, self.start = quiet, time.perf_counter()

    def __call__(self, message: str) -> None:
        if not self.quiet:
            print(f"figures [{time.perf_counter() - self.start:6.1f} s] {message}", file=sys.stderr, flush=True)


def run(args) -> int:
    sizes = SIZES["small" if args.quick else args.size]
    only = [s.strip() for s in str(args.only).split(",") if s.strip()]
    unknown = [s for s in only if s not in FIGURES]
    if unknown or not only:
        raise UserError(f"--only {args.only!r}: choose from {','.join(FIGURES)}")
    if args.threads is not None and args.threads < 1:
        raise UserError("--threads must be at least 1")
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    log = Log(args.quiet)
    start = time.perf_counter()
    manifest = _read_manifest(out)
    manifest.update(size=sizes.name, sizes=asdict(sizes))
    manifest.setdefault("figures", {})
    with tempfile.TemporaryDirectory(prefix="vismap-figures-") as tmp:
        work = Work(sizes, Path(tmp), args.threads, log)
        try:
            from . import figures_extras as extras
            from . import figures_make as make

            steps = {"1": make.figure1, "2": make.figure2, "3": make.figure3, "4": make.figure4,
                     "5": make.figure5, "6": make.figure6, "animation": extras.animation,
                     "adaptive": extras.adaptive, "mipmaps": extras.mipmaps}
            for k, name in enumerate(only, 1):
                t0 = time.perf_counter()
                log(f"({k}/{len(only)}) {_TITLES[name]}")
                record = steps[name](work, out) or {}
                record["seconds"] = round(time.perf_counter() - t0, 2)
                record["files"] = {f: (out / f).stat().st_size for f in OUTPUTS[name]}
                manifest["figures"][name] = record
            if args.real:
                t0 = time.perf_counter()
                log("real HDR environments (Figure 4 table)")
                record = make.real_table(work, out, Path(args.data))
                if record is not None:
                    record["seconds"] = round(time.perf_counter() - t0, 2)
                    manifest["real"] = record
        finally:
            work.release()
    manifest["seconds_last_run"] = round(time.perf_counter() - start, 1)
    manifest["last_run_figures"] = only + (["real"] if args.real else [])
    from baker.images import atomic_path

    with atomic_path(out / MANIFEST) as tmp:
        tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    if not args.quiet:
        print(f"wrote {len(only)} figure(s) to {out} in {manifest['seconds_last_run']:.1f} s:")
        names = [f for n in only for f in OUTPUTS[n]]
        if args.real and (out / REAL_OUTPUTS[0]).exists():
            names += REAL_OUTPUTS
        for f in names + [MANIFEST]:
            print(f"  {out / f}  ({(out / f).stat().st_size / 1024:.0f} kB)")
    return 0


_TITLES = {"1": "Figure 1: the face mask, wireframe and point-lit", "2": "Figure 2: the visibility map",
           "3": "Figure 3: environments, cosine-filtered, shaded maps, renders",
           "4": "Figure 4: quality against the physically accurate reference",
           "5": "Figure 5: hemisphere ray directions", "6": "Figure 6: ambient occlusion",
           "animation": "animation: the environment turning", "adaptive": "adaptive sampling heat map",
           "mipmaps": "mip-mapping: minified with and without VM mipmaps"}


def _read_manifest(out: Path) -> dict:
    try:
        data = json.loads((out / MANIFEST).read_text())
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


class Work:
    """What several figures share, made once on first use: bundles, environments, a GL context."""

    def __init__(self, sizes: Sizes, tmp: Path, threads: int | None, log: Log):
        self.sizes, self.tmp, self.threads, self.log = sizes, tmp, threads, log
        self._ctx = None

    # -- scenes --------------------------------------------------------------------------------
    @cached_property
    def mesh_path(self) -> Path:
        from scenes.library import scene_path

        return scene_path("face-mask")

    def bake(self, name: str, resolution: int, rays: int, weighting: str = "uniform"):
        from baker.bake import bake_file
        from baker.bundle import read_bundle

        self.log(f"baking the face mask: {resolution}×{resolution}, {rays} rays, {weighting}")
        path = bake_file(self.mesh_path, self.tmp / f"{name}.vm", resolution=resolution, rays=rays,
                         weighting=weighting, threads=self.threads, force=True, quiet=True)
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
                self.bake("quality-cosine", res, self.sizes.vm_rays, "cosine"))

    @cached_property
    def environments(self) -> dict:
        """name → (radiance (H, 2H, 3), exact irradiance map E)."""
        from baker.envmap import load_environment
        from baker.irradiance import irradiance_map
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
            from . import context

            self._ctx = context.headless_context()
        return self._ctx

    def scene(self, bundle, env: str | None):
        """SceneData of a bundle under a named environment (None: white, L = 1)."""
        from .headless import mesh_arrays, white_environment
        from .renderer import SceneData

        vertices, normals, uv, faces = mesh_arrays(bundle.mesh())
        radiance, E = white_environment() if env is None else self.environments[env]
        vm = np.dstack([bundle.visibility, bundle.bent]).astype(np.float32)
        return SceneData(vertices=vertices, normals=normals, uv=uv, faces=faces, vm=vm,
                         environment=radiance, irradiance=E)

    def viewer(self, data, size, gbuffer: bool = False, msaa: int | None = None):
        from .headless import HeadlessViewer

        samples = 0 if gbuffer else (self.sizes.msaa if msaa is None else msaa)
        return HeadlessViewer(data, size=tuple(size), samples=samples, gbuffer=gbuffer, ctx=self.ctx)

    def camera(self, data):
        from .camera import default_camera

        return default_camera(data.vertices, fov_y=35.0)

    def release(self) -> None:
        if self._ctx is not None:
            self._ctx.release()
            self._ctx = None
