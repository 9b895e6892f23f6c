"""`vismap bake MESH`: a thin command line over baker.bake (BakeSettings → bundle)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

# the baker (trimesh, scipy, Embree, OpenImageIO) is imported by `run`, not by the parser: see
# tests/test_startup.py

# The command line's weighting: cosine, chosen from the Figure 4 tables (lower error than the
# seed's uniform weighting on every environment but one, with or without lights; README,
# "Quality").  The library (RaySettings) keeps the seed's uniform; `--weighting uniform` is the seed.
DEFAULT_WEIGHTING = "cosine"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "bake", help="bake a mesh's visibility map into a bundle",
        description="Bake the visibility map (V, bent normal B) of a triangle mesh (seed §1-§5).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("mesh", help="mesh file: OBJ, PLY, STL, OFF, glTF/GLB")
    p.add_argument("-o", "--output", help="bundle folder (default: <mesh stem>.vm/ beside the mesh)")
    p.add_argument("--resolution", type=int, default=400, help="square map size in texels")
    p.add_argument("--rays", type=int, default=100, help="rays per texel (the cap when --adaptive)")
    p.add_argument("--weighting", choices=("uniform", "cosine"), default=DEFAULT_WEIGHTING,
                   help="ray distribution over the hemisphere: cosine (z = √ξ₂; measured better) or uniform (the seed)")
    p.add_argument("--seed", type=int, default=0, help="seed of the per-texel Halton offsets (0 to 2^32 - 1)")
    p.add_argument("--adaptive", action="store_true", help="adaptive iterations (seed §4)")
    p.add_argument("--batch", type=int, default=16, help="rays per adaptive iteration")
    p.add_argument("--patience", type=int, default=2,
                   help="consecutive calm iterations before a texel stops")
    p.add_argument("--tolerance", type=float, default=0.01,
                   help="largest change of V that counts as calm")
    p.add_argument("--angle-tolerance", type=float, default=2.0,
                   help="largest change of B (degrees) that counts as calm")
    p.add_argument("--ao-only", action="store_true",
                   help="ambient occlusion only (seed §5): no direction work; B is stored as N")
    p.add_argument("--blur", type=float, default=0.0, metavar="SIGMA",
                   help="chart-aware Gaussian blur in texels (0: off; at most 64)")
    p.add_argument("--max-distance", type=float, default=None,
                   help="occluders farther than this (object units) are ignored (default: unlimited)")
    p.add_argument("--threads", type=int, default=None, help="worker threads (default: all cores)")
    p.add_argument("--uv", choices=("auto", "keep", "atlas"), default="auto",
                   help="keep the mesh's UVs, build an xatlas atlas, or keep them when valid")
    p.add_argument("--crease-angle", type=float, default=60.0,
                   help="normals are split where faces meet at more than this (degrees), "
                        "when the file has none")
    p.add_argument("--force", action="store_true",
                   help="replace an incomplete bundle (its files without bake.json); a folder "
                        "holding anything vismap did not write is never replaced")
    p.add_argument("--quiet", action="store_true", help="no progress or summary")
    p.set_defaults(func=run)


def __getattr__(name: str):
    if name == "bake_file":       # re-exported, imported on first use
        from baker.bake import bake_file

        return bake_file
    raise AttributeError(name)


def settings_from_args(args):
    """The flags as BakeSettings; UserError naming the flag for a value out of range
    (resolution and ray count: BakeSettings.validate)."""
    from baker.bake import BakeSettings
    from baker.checks import check_number
    from baker.filtering import BLUR_MAX
    from baker.visibility import RaySettings

    check_number(args.blur, "--blur", 0, BLUR_MAX)
    check_number(args.crease_angle, "--crease-angle", 0, 180)
    rays = RaySettings(rays=args.rays, weighting=args.weighting, seed=args.seed,
                       adaptive=args.adaptive, batch=args.batch, patience=args.patience,
                       tolerance=args.tolerance, angle_tolerance=args.angle_tolerance,
                       ao_only=args.ao_only, max_distance=args.max_distance, threads=args.threads)
    return BakeSettings(resolution=args.resolution, rays=rays, blur=args.blur, uv=args.uv,
                        crease_angle=args.crease_angle)


def run(args) -> int:
    from baker.bake import bake_file, default_output
    from baker.progress import info

    settings = settings_from_args(args)
    settings.validate()
    settings.rays.validate()   # NaN and the flags BakeSettings does not range-check
    out = Path(args.output) if args.output else default_output(args.mesh)
    bundle = bake_file(args.mesh, out, settings, force=args.force, quiet=args.quiet)
    meta = json.loads((bundle / "bake.json").read_text())
    dist = meta["rays_per_texel"]
    info(f"wrote {bundle}/: {meta['texels']} texels, {meta['rays_cast']:,} rays in "
         f"{meta['seconds']:.2f} s ({meta['rays_per_second'] / 1e6:.2f} M rays/s), "
         f"total {meta['total_seconds']:.2f} s", args.quiet)
    if settings.rays.adaptive:
        info(f"rays per texel: min {dist['min']}, median {dist['median']:.0f}, mean {dist['mean']:.1f}, "
             f"p90 {dist['p90']:.0f}, max {dist['max']} (cap {settings.rays.rays})", args.quiet)
    return 0
