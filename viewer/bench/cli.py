"""`vismap bench`: the benchmark tables (bake, environment, viewer, start-up, cluster, big bakes, web, Cycles), as ratios
within one run.

Not timed tests: these machines are shared and noisy, so every figure that matters is a ratio
against a baseline measured in the same run (raw Embree on the same rays, a flat-shaded draw
of the same mesh).
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

from baker.common.errors import UserError
from viewer.cli import DefaultsHelp

SECTIONS = {
    "bake": "viewer.bench.bake",
    "env": "viewer.bench.env",
    "viewer": "viewer.bench.view",
    "startup": "viewer.bench.startup",
    "cluster": "viewer.bench.cluster",
    "big": "viewer.bench.big",
    "from": "viewer.bench.high_to_low",
    "web": "viewer.bench.web",
    "cycles": "viewer.bench.cycles_peer",
}


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="run the benchmarks and print their tables",
                              formatter_class=DefaultsHelp)
    p.add_argument("--only", default=",".join(SECTIONS),
                   help="comma-separated sections to run: " + ", ".join(SECTIONS))
    p.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    p.add_argument("--json", metavar="OUT", help="also write all rows as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in SECTIONS]
    if unknown:
        raise UserError(f"unknown benchmark section {', '.join(unknown)} (choose from {', '.join(SECTIONS)})")
    results = {}
    for name in names:
        module = importlib.import_module(SECTIONS[name])
        results[name] = module.run(quick=args.quick)
        print(flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, default=str) + "\n")
    return 0
