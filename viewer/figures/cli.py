"""`vismap figures -o DIR`: the seed's figures 1–6, its quality comparison with numbers, the
environment-rotation animation, adaptive sampling and mip-mapping — from the bundled scenes.

Everything is made here from `scenes.library` (the face mask, the three procedural
environments), baked fresh in a temporary folder (so the printed bake times are this run's),
rendered through the headless viewer (EGL) and laid out with PIL (viewer.figures.layout).
`--real` adds the Figure 4 table for the HDRs in ../shared/data.  `--size small` (or `--quick`)
runs the same pipeline at tiny resolutions, ray and sample counts: that is what the test runs.

Outputs (in DIR): see `OUTPUTS`; `figures.json` records the sizes, the numbers and the time
each figure took.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

from baker.common.errors import UserError
from viewer.cli import DefaultsHelp
from scenes.library import shared_data_dir

from .work import SIZES, Work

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


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "figures", help="regenerate the seed's figures, the quality table and the animation",
        description="Bake the face mask, shade it under the three procedural environments and write "
                    "the seed's Figures 1-6 (labelled PNGs), the Figure 4 quality table (Markdown and "
                    "JSON), the environment-rotation GIF, the adaptive-sampling heat map and the "
                    "mip-mapping comparison. A few minutes on 2 cores at --size full.",
        formatter_class=DefaultsHelp)
    p.add_argument("-o", "--output", default="docs/figures", help="output folder")
    p.add_argument("--size", default="full", choices=sorted(SIZES),
                   help="full: the seed's sizes; small: tiny resolutions and counts (tests)")
    p.add_argument("--quick", action="store_true", help="same as --size small")
    p.add_argument("--real", action="store_true",
                   help="also the Figure 4 table for the HDR environments in --data")
    p.add_argument("--data", default=str(shared_data_dir()), help="folder of real .hdr environments for --real")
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
            from . import extras, figure4
            from . import seed as make

            steps = {"1": make.figure1, "2": make.figure2, "3": make.figure3, "4": figure4.figure4,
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
                record = figure4.real_table(work, out, Path(args.data))
                if record is not None:
                    record["seconds"] = round(time.perf_counter() - t0, 2)
                    manifest["real"] = record
        finally:
            work.release()
    manifest["seconds_last_run"] = round(time.perf_counter() - start, 1)
    manifest["last_run_figures"] = only + (["real"] if args.real else [])
    from baker.common.images import atomic_path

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
