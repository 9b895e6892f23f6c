"""`vismap bake MESH`: a thin command line over baker.pipeline.bake (BakeSettings → bundle)."""

from __future__ import annotations

import argparse
import contextlib
import json
from pathlib import Path

from . import DefaultsHelp

# the baker (trimesh, scipy, Embree, OpenImageIO) is imported by `run`, not by the parser: see
# tests/test_startup.py

# The command line's weighting: cosine, chosen from the Figure 4 tables (lower error than the
# seed's uniform weighting on every environment but one, with or without lights; README,
# "Quality").  The library (RaySettings) keeps the seed's uniform; `--weighting uniform` is the seed.
DEFAULT_WEIGHTING = "cosine"

# `--adaptive RULE` (baker.rays.visibility.ADAPTIVE_RULES, spelled here so the parser needs no baker
# import).  `--adaptive` alone is the seed's rule: the "error" rule (issue 12) saved no rays at
# equal V error on the face mask, Lucy or the bunny on a plane (`vismap bench`).
ADAPTIVE_CHOICES = ("seed", "error")
DEFAULT_ADAPTIVE_RULE = "seed"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "bake", help="bake a mesh's visibility map into a bundle",
        description="Bake the visibility map (V, bent normal B) of a triangle mesh (seed §1-§5).",
        formatter_class=DefaultsHelp)
    p.add_argument("mesh", nargs="?", help="mesh file: OBJ, PLY, STL, OFF, glTF/GLB")
    p.add_argument("-o", "--output", help="bundle folder (default: <mesh stem>.vm/ beside the mesh)")
    add_bake_options(p)
    p.set_defaults(func=run)


def add_bake_options(p) -> None:
    """The flags of one bake (shared by `vismap bake` and `vismap bake-many`)."""
    p.add_argument("--resolution", type=int, default=400, help="square map size in texels")
    p.add_argument("--rays", type=int, default=100, help="rays per texel (the cap when --adaptive)")
    p.add_argument("--weighting", choices=("uniform", "cosine"), default=DEFAULT_WEIGHTING,
                   help="ray distribution over the hemisphere: cosine (z = √ξ₂; measured better) or uniform (the seed)")
    p.add_argument("--seed", type=int, default=0, help="seed of the per-texel Halton offsets (0 to 2^32 - 1)")
    p.add_argument("--adaptive", nargs="?", const=DEFAULT_ADAPTIVE_RULE, default=None, metavar="RULE",
                   help="adaptive iterations, stopping by RULE: seed (seed §4: V and B stop changing "
                        "for --patience batches) or error (the Agresti–Coull standard error of V "
                        "≤ --v-error and the angular standard error of B ≤ --b-error); alone: "
                        f"{DEFAULT_ADAPTIVE_RULE} (the error rule measured no cheaper at equal V "
                        "error: `vismap bench`)")
    p.add_argument("--batch", type=int, default=16, help="rays per adaptive iteration")
    p.add_argument("--patience", type=int, default=2,
                   help="consecutive calm iterations before a texel stops")
    p.add_argument("--tolerance", type=float, default=0.01,
                   help="largest change of V that counts as calm")
    p.add_argument("--angle-tolerance", type=float, default=2.0,
                   help="largest change of B (degrees) that counts as calm")
    p.add_argument("--v-error", type=float, default=0.02,
                   help="--adaptive error: standard error of V at which a texel stops")
    p.add_argument("--b-error", type=float, default=6.0,
                   help="--adaptive error: angular standard error of B (degrees) at which a texel stops")
    p.add_argument("--min-rays", type=int, default=32,
                   help="--adaptive error: rays a texel casts before it may stop")
    p.add_argument("--ao-only", action="store_true",
                   help="ambient occlusion only (seed §5): no direction work; B is stored as N")
    p.add_argument("--blur", type=float, default=0.0, metavar="SIGMA",
                   help="chart-aware Gaussian blur in texels (0: off; at most 64)")
    p.add_argument("--max-distance", type=float, default=None,
                   help="occluders farther than this (object units) are ignored (default: unlimited)")
    p.add_argument("--threads", type=int, default=None, help="worker threads (default: all cores)")
    p.add_argument("--uv", choices=("auto", "keep", "atlas"), default="auto",
                   help="keep the mesh's UVs, build an xatlas atlas, or keep them when valid")
    p.add_argument("--normal-convention", choices=("opengl", "directx"), default="opengl",
                   help="green channel of bent_normals_tangent.*: opengl (+Y up: glTF, Blender, "
                        "Unity) or directx (flipped: Unreal)")
    p.add_argument("--no-tangent-space", dest="tangent_space", action="store_false",
                   default=argparse.SUPPRESS,
                   help="object space only: no bent_normals_tangent.* and no TANGENT in mesh.glb "
                        "(MikkTSpace and the conversion cost ~8 s per million triangles, ~15 s "
                        "at 4096²); without it both are written")
    p.add_argument("--uv-set", type=int, default=0, metavar="N",
                   help="the source's UV set (glTF TEXCOORD_N) to bake into when its UVs are kept")
    p.add_argument("--crease-angle", type=float, default=60.0,
                   help="normals are split where faces meet at more than this (degrees), "
                        "when the file has none")
    p.add_argument("--force", action="store_true",
                   help="replace an incomplete bundle (its files without bake.json); a folder "
                        "holding anything vismap did not write is never replaced")
    p.add_argument("--quiet", action="store_true", help="no progress or summary")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="trace the tiles on the Dask cluster of this scheduler (tcp://host:8786; "
                        "start one with `dask scheduler` and `dask worker ADDRESS`): the same bytes "
                        "as a local bake; --threads is then the workers' own")
    p.add_argument("--no-resume", action="store_true",
                   help="discard the finished tiles an interrupted bake of the same output kept "
                        "(.NAME.partial/ beside it) instead of going on from them")


def __getattr__(name: str):
    if name == "bake_file":       # re-exported, imported on first use
        from baker.pipeline.bake import bake_file

        return bake_file
    raise AttributeError(name)


def settings_from_args(args):
    """The flags as BakeSettings (BakeSettings.validate checks every value, naming its flag)."""
    from baker.pipeline.bake import BakeSettings
    from baker.rays.visibility import RaySettings

    rays = RaySettings(rays=args.rays, weighting=args.weighting, seed=args.seed,
                       adaptive=args.adaptive is not None, rule=args.adaptive or "seed",
                       batch=args.batch, patience=args.patience,
                       tolerance=args.tolerance, angle_tolerance=args.angle_tolerance,
                       v_error=args.v_error, b_error=args.b_error, min_rays=args.min_rays,
                       ao_only=args.ao_only, max_distance=args.max_distance, threads=args.threads)
    return BakeSettings(resolution=args.resolution, rays=rays, blur=args.blur, uv=args.uv,
                        crease_angle=args.crease_angle, uv_set=args.uv_set,
                        normal_convention=args.normal_convention,
                        tangent_space=getattr(args, "tangent_space", True))


def resolve_mesh_and_rule(args) -> None:
    """`--adaptive` takes an optional RULE, so in `vismap bake --adaptive head.glb` argparse
    hands the mesh to --adaptive: give it back.  UserError for an unknown rule or no mesh."""
    from baker.common.errors import UserError

    if args.adaptive is not None and args.adaptive not in ADAPTIVE_CHOICES:
        if args.mesh is not None:
            raise UserError(f"--adaptive {args.adaptive!r}: unknown rule "
                            f"(choose {' or '.join(ADAPTIVE_CHOICES)})")
        args.mesh, args.adaptive = args.adaptive, DEFAULT_ADAPTIVE_RULE
    if args.mesh is None:
        raise UserError("a mesh file is required (vismap bake MESH)")


@contextlib.contextmanager
def cluster_client(address: str | None, quiet: bool):
    """The distributed.Client of `--scheduler ADDRESS` (None without one), closed on the way out."""
    if not address:
        yield None
        return
    from baker.rays.cluster import connect, workers_threads
    from baker.common.progress import info

    client = connect(address)
    try:
        workers, threads = workers_threads(client)
        info(f"cluster {address}: {workers} workers, {threads} threads", quiet)
        yield client
    finally:
        client.close()


@contextlib.contextmanager
def cluster_runner(address: str | None, quiet: bool):
    """The tile runner of `--scheduler ADDRESS` (None: local)."""
    with cluster_client(address, quiet) as client:
        if client is None:
            yield None
        else:
            from baker.rays.cluster import DaskRunner

            yield DaskRunner(client)


def run(args) -> int:
    from baker.pipeline.bake import bake_file, default_output
    from baker.common.progress import info

    resolve_mesh_and_rule(args)
    settings = settings_from_args(args)
    settings.validate()
    out = Path(args.output) if args.output else default_output(args.mesh)
    with cluster_runner(args.scheduler, args.quiet) as runner:
        bundle = bake_file(args.mesh, out, settings, force=args.force, quiet=args.quiet,
                           runner=runner, resume=not args.no_resume)
    meta = json.loads((bundle / "bake.json").read_text())
    dist = meta["rays_per_texel"]
    tiles = meta["tiles"]
    resumed = (f", {tiles['resumed']} of {tiles['count']} tiles from the interrupted bake"
               if tiles["resumed"] else "")
    info(f"wrote {bundle}/: {meta['texels']} texels, {meta['rays_cast']:,} rays{resumed}; "
         f"tracing {meta['seconds']:.2f} s ({meta['rays_per_second'] / 1e6:.2f} M rays/s), "
         f"total {meta['total_seconds']:.2f} s", args.quiet)
    if settings.rays.adaptive:
        info(f"rays per texel: min {dist['min']}, median {dist['median']:.0f}, mean {dist['mean']:.1f}, "
             f"p90 {dist['p90']:.0f}, max {dist['max']} (cap {settings.rays.rays}, "
             f"rule {settings.rays.rule})", args.quiet)
    return 0
