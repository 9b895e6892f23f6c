"""`vismap bake MESH`: a thin command line over baker.pipeline.bake (BakeSettings → bundle)."""

from __future__ import annotations

import argparse
import contextlib
import json
from pathlib import Path

from baker.pipeline.settings import BAKE, BAKE_OPTIONS
from baker.rays.settings import ADAPTIVE_RULES, RAY, RAY_OPTIONS

from . import DefaultsHelp

# the baker (trimesh, scipy, Embree, OpenImageIO) is imported by `run`, not by the parser: see
# tests/system/test_startup.py.  The flags are built from the settings' tables (baker.rays.settings,
# baker.pipeline.settings), so their defaults, ranges and choices are the library's own.

DEFAULT_WEIGHTING = RAY["weighting"].default

# the settings' flags in the order `--help` lists them: the bake's and the rays' interleaved
# (`rule` is the RULE of --adaptive; padding has no flag)
FLAG_ORDER = ("resolution", "rays", "weighting", "seed", "adaptive", "batch", "patience",
              "tolerance", "angle_tolerance", "v_error", "b_error", "min_rays", "ao_only", "blur",
              "max_distance", "threads", "uv", "normal_convention", "tangent_space", "uv_set",
              "crease_angle", "ignore_backfaces", "ignore_normal_map", "ray_distance",
              "ray_distance_unit", "match_by_name", "low_occludes")
OPTIONS = {**BAKE, **RAY}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "bake", help="bake a mesh's visibility map into a bundle",
        description="Bake the visibility map (V, bent normal B) of a triangle mesh (seed §1-§5).",
        formatter_class=DefaultsHelp)
    p.add_argument("mesh", nargs="?", help="mesh file: OBJ, PLY, STL, OFF, glTF/GLB")
    p.add_argument("-o", "--output", help="bundle folder (default: <mesh stem>.vm/ beside the mesh)")
    p.add_argument("--from", dest="high", metavar="HIGH",
                   help="bake the detail of this high-poly mesh into MESH's texels (MESH is the "
                        "low-poly mesh; any format the baker reads): normal.png too")
    p.add_argument("--cage", metavar="CAGE",
                   help="with --from: rays start on this mesh of MESH's faces and go toward MESH")
    add_bake_options(p)
    p.set_defaults(func=run)


def add_bake_options(p) -> None:
    """The flags of one bake (shared by `vismap bake` and `vismap bake-many`)."""
    for name in FLAG_ORDER:
        add_option(p, OPTIONS[name])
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


def add_option(p, option) -> None:
    """The argparse flag of one settings Option: `--adaptive [RULE]`, a switch for a bool (its
    --no- flag for one that defaults to True), else a value of the option's type."""
    if option.field == "adaptive":
        p.add_argument(option.flag, nargs="?", const=RAY["rule"].default, default=None,
                       metavar=option.metavar, help=option.help)
    elif option.type is bool and option.default:
        # SUPPRESS: no "(default: True)" in the help; settings_from_args reads an absent flag as the default
        p.add_argument(option.flag, dest=option.field, action="store_false",
                       default=argparse.SUPPRESS, help=option.help)
    elif option.type is bool:
        p.add_argument(option.flag, dest=option.field, action="store_true", help=option.help)
    else:   # a choice is matched as typed, a number converted by its type
        p.add_argument(option.flag, dest=option.field, type=None if option.choices else option.type,
                       choices=option.choices, default=option.default, metavar=option.metavar,
                       help=option.help)


def __getattr__(name: str):
    if name == "bake_file":       # re-exported, imported on first use
        from baker.pipeline.bake import bake_file

        return bake_file
    raise AttributeError(name)


def settings_from_args(args):
    """The flags as BakeSettings (BakeSettings.validate checks every value, naming its flag)."""
    from baker.pipeline.bake import BakeSettings
    from baker.rays.visibility import RaySettings

    def values(options) -> dict:   # a flag absent from args (--no-tangent-space not given): the default
        return {o.field: getattr(args, o.field, o.default) for o in options
                if o.flag and o.field not in ("adaptive", "rule")}

    rays = RaySettings(**values(RAY_OPTIONS), adaptive=args.adaptive is not None,
                       rule=args.adaptive or RAY["rule"].default)
    return BakeSettings(rays=rays, **values(BAKE_OPTIONS))


def resolve_mesh_and_rule(args) -> None:
    """`--adaptive` takes an optional RULE, so in `vismap bake --adaptive head.glb` argparse
    hands the mesh to --adaptive: give it back.  UserError for an unknown rule or no mesh."""
    from baker.common.errors import UserError

    if args.adaptive is not None and args.adaptive not in ADAPTIVE_RULES:
        if args.mesh is not None:
            raise UserError(f"--adaptive {args.adaptive!r}: unknown rule "
                            f"(choose {' or '.join(ADAPTIVE_RULES)})")
        args.mesh, args.adaptive = args.adaptive, RAY["rule"].default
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
    if getattr(args, "cage", None) and not getattr(args, "high", None):
        from baker.common.errors import UserError

        raise UserError("--cage needs --from HIGH (a cage is where the rays toward MESH start)")
    out = Path(args.output) if args.output else default_output(args.mesh)
    with cluster_runner(args.scheduler, args.quiet) as runner:
        bundle = bake_file(args.mesh, out, settings, force=args.force, quiet=args.quiet,
                           runner=runner, resume=not args.no_resume,
                           high=getattr(args, "high", None), cage=getattr(args, "cage", None))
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
