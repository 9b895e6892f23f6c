"""`vismap bake-many MESH... -o DIR [--scheduler ADDRESS]`: many assets, the bake flags applied
to all (baker.pipeline.batch says the rules: names, tiles or whole tasks on a cluster, failures).

Exit status: 0 when every asset was baked, 1 when some failed (each said in one line, the
others baked), 2 for bad arguments (nothing baked).
"""

from __future__ import annotations

import sys
from pathlib import Path

from baker.rays.settings import ADAPTIVE_RULES, RAY
from viewer.cli.bake import add_bake_options, cluster_client

from . import DefaultsHelp


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "bake-many", help="bake many meshes into DIR/<stem>.vm/, here or on a Dask cluster",
        description="Bake every mesh (paths, or quoted globs such as 'assets/**/*.glb') into "
                    "DIR/<stem>.vm/ with the same flags; a failed asset is reported in one line "
                    "and the others go on; a table sums up.  Exit 0: all baked, 1: some failed, "
                    "2: bad arguments.",
        formatter_class=DefaultsHelp)
    p.add_argument("meshes", nargs="*", metavar="MESH", help="mesh files or quoted globs")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="folder of the bundles")
    p.add_argument("--pair-by-stem", action="store_true",
                   help="bake X_low.* --from X_high.* where both are among the inputs (a pair "
                        "can also be given as LOW:HIGH)")
    add_bake_options(p)
    p.set_defaults(func=run)


def resolve_meshes_and_rule(args) -> None:
    """`--adaptive` takes an optional RULE, so `--adaptive a.glb b.glb` hands a.glb to it: give
    it back (as `vismap bake` does)."""
    from baker.common.errors import UserError

    if args.adaptive is not None and args.adaptive not in ADAPTIVE_RULES:
        args.meshes.insert(0, args.adaptive)
        args.adaptive = RAY["rule"].default
    if not args.meshes:
        raise UserError("no mesh given (vismap bake-many MESH... -o DIR)")


def run(args) -> int:
    from baker.pipeline import batch
    from baker.common.errors import UserError
    from viewer.cli.bake import settings_from_args

    resolve_meshes_and_rule(args)
    settings = settings_from_args(args)
    settings.validate()
    from baker.pipeline.pairs import pair_inputs

    paths, highs = pair_inputs(args.meshes, batch.expand_inputs, args.pair_by_stem)
    out_dir = Path(args.output)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"{out_dir}: exists and is not a folder")
    def report(r, done, total):
        if not r.ok:
            batch.print_failure(r)
        elif not args.quiet:
            print(f"[{done}/{total}] {r.source} → {r.out}: {r.triangles:,} triangles, "
                  f"{r.texels:,} texels, {r.seconds:.2f} s", flush=True)

    if not args.quiet:
        print(f"{len(paths)} meshes → {out_dir}/", flush=True)
    with cluster_client(args.scheduler, args.quiet) as client:
        if client is not None and not args.quiet:
            print("on the cluster: " + ("each asset in tiles over the workers" if batch.tiled(settings)
                                        else "each asset one task"), flush=True)
        results = batch.bake_many(paths, out_dir, settings, force=args.force, client=client,
                                  resume=not args.no_resume, report=report, debug=getattr(args, "debug", False),
                                  highs=highs)
    if not args.quiet:
        print("\n" + batch.summary_table(results), flush=True)
    failed = sum(not r.ok for r in results)
    if failed and args.quiet:
        print(f"vismap bake-many: {failed} of {len(results)} assets failed", file=sys.stderr)
    return 1 if failed else 0
