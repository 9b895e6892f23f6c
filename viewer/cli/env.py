"""CLI verbs `vismap filter-env` (cosine-filter an environment, split off its compact lights) and
`vismap shade` (texture-space diffuse shading of a bundle: vm, no-occlusion, reference,
vm-lights; `--compare` against the reference).

A thin layer over baker.environments.envmap, baker.environments.irradiance and baker.shading.shade; bad input raises
UserError (one line, exit 2).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from baker.common.errors import UserError
from baker.common.shading_models import DEFAULT_ALBEDO, DEFAULT_SAMPLES, MODELS
from baker.environments.defaults import (DEFAULT_MAX_LIGHTS, DEFAULT_SIZE, DEFAULT_SOURCE_HEIGHT, MAPPINGS,
                                         METHODS)

from . import DefaultsHelp, parse_wxh

# numpy and the baker's numerical modules are imported by the verbs, not by the parser (a fast
# `vismap --help`, tests/system/test_startup.py): the names and defaults the parser shows come from
# baker.environments.defaults, which has no numpy

SIZE_LIMIT = 4096
SOURCE_HEIGHT_LIMIT = 8192
SAMPLES_LIMIT = 4096       # per texel: a block of 1024 texels then holds ~4 M samples
LIGHTS_LIMIT = 16


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = parse_wxh(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {text!r} is not WIDTHxHEIGHT (e.g. 128x64)") from None
    if h < 1 or w != 2 * h or w > SIZE_LIMIT:
        raise argparse.ArgumentTypeError(f"size {text!r} must be 2:1 (e.g. 128x64), at most {SIZE_LIMIT} wide")
    return w, h


def register(subparsers) -> None:
    fmt = DefaultsHelp
    p = subparsers.add_parser(
        "filter-env", formatter_class=fmt,
        help="cosine-filter an HDR environment into an irradiance map (EXR, SH9 in its header)",
        description="Cosine-filter an HDR environment: E(n) = ∫ L(ω) max(0, n·ω) dω as an equirect "
                    "EXR (SH9 coefficients of L and of E in its header) and a PNG preview; prints "
                    "how far SH9 and the exact map are from full-resolution quadrature.")
    p.add_argument("env", help="environment (.hdr/.exr; equirect 2:1, or an angular probe)")
    p.add_argument("-o", "--output", help="output EXR (default: <env stem>-irradiance.exr here)")
    p.add_argument("--size", type=_size, default=DEFAULT_SIZE, metavar="WxH", help="output size")
    p.add_argument("--method", choices=METHODS, default="exact", help="filtering method")
    p.add_argument("--rotation", type=float, default=0.0, metavar="DEG",
                   help="rotate the environment about +Y by this many degrees first")
    p.add_argument("--mapping", choices=MAPPINGS, default="equirect",
                   help="the input's mapping (angular: Debevec light probe)")
    p.add_argument("--source-height", type=int, default=DEFAULT_SOURCE_HEIGHT, metavar="ROWS",
                   help="exact method: area-average the environment to this many rows first")
    p.add_argument("--lights", type=int, default=DEFAULT_MAX_LIGHTS, metavar="K",
                   help="split off at most K compact lights (sun, lamps): OUT.lights.json and the "
                        f"residual's map OUT.residual.exr (0: off; at most {LIGHTS_LIMIT})")
    p.add_argument("--no-report", action="store_true", help="skip the SH9/exact error report")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run_filter_env)

    s = subparsers.add_parser(
        "shade", formatter_class=fmt,
        help="diffuse-shade a bundle in texture space (vm, no-occlusion, reference, vm-lights)",
        description="Shade a bake bundle under an environment in texture space: the seed's "
                    "diffuse shaded map (vm), shading that ignores occlusion (no-occlusion), the "
                    "ray-traced physically accurate direct lighting (reference), or the VM with the "
                    "environment's compact lights casting soft shadows (vm-lights). Writes a "
                    "linear EXR and a PNG, and stores the map in <bundle>/shaded/ for the viewer.")
    s.add_argument("bundle", help="bake bundle folder")
    s.add_argument("env", help="environment (.hdr/.exr)")
    s.add_argument("--model", choices=MODELS, default="vm",
                   help="vm: (ρ/π)·V·E(B); no-occlusion: (ρ/π)·E(N); reference: ray-traced (ρ/π)∫L·Vis·cos; "
                        "vm-lights: the VM on the residual plus the compact lights with ray-traced soft shadows")
    s.add_argument("--lights", type=int, default=DEFAULT_MAX_LIGHTS, metavar="K",
                   help=f"vm-lights: at most K lights split off the environment (0 to {LIGHTS_LIMIT})")
    s.add_argument("--rotation", type=float, default=0.0, metavar="DEG",
                   help="environment rotation about +Y, degrees")
    s.add_argument("--albedo", type=float, default=DEFAULT_ALBEDO, help="diffuse albedo ρ (radiance = ρ/π · ...)")
    s.add_argument("-o", "--output", help="also write the map here (EXR, plus a PNG beside it)")
    s.add_argument("--samples", type=int, default=DEFAULT_SAMPLES,
                   help=f"reference: samples per texel (4 to {SAMPLES_LIMIT})")
    s.add_argument("--seed", type=int, default=0, help="reference: random seed (0 to 2^32 - 1)")
    s.add_argument("--threads", type=int, default=None, help="reference: threads (None: all cores)")
    s.add_argument("--mapping", choices=MAPPINGS, default="equirect",
                   help="the environment's mapping")
    s.add_argument("--compare", action="store_true",
                   help="compare vm, no-occlusion and vm-lights (and --compare-bundle VMs) against the reference")
    s.add_argument("--compare-bundle", action="append", default=[], metavar="OTHER",
                   help="another bundle of the same mesh (e.g. --weighting cosine) to compare")
    s.add_argument("--no-store", action="store_true", help="do not store results in the bundle")
    s.add_argument("--json", action="store_true", help="print the result as JSON")
    s.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    s.set_defaults(func=run_shade)


# --- filter-env -------------------------------------------------------------------------------

def run_filter_env(args) -> int:
    import numpy as np

    from baker.common.checks import check_number, check_rotation
    from baker.environments.envmap import load_environment
    from baker.common.images import check_writable
    from baker.common.progress import info, Progress
    from baker.environments.irradiance import (filter_environment, filtering_errors, REPORT_MAX_REFERENCE_HEIGHT, write_irradiance)
    from baker.common.images import srgb_preview, write_png

    quiet = args.quiet or args.json
    rotation = check_rotation(args.rotation, "--rotation")
    check_number(args.source_height, "--source-height", 1, SOURCE_HEIGHT_LIMIT)
    check_number(args.lights, "--lights", 0, LIGHTS_LIMIT)
    out = Path(args.output) if args.output else Path(Path(args.env).stem + "-irradiance.exr")
    if out.suffix.lower() != ".exr":
        raise UserError(f"{out}: output must be an .exr file")
    check_writable(out)
    env = load_environment(args.env, args.mapping)
    h, w = env.radiance.shape[:2]
    if env.clamped:
        info(f"{args.env}: {env.clamped} pixels were NaN, inf or negative; clamped to 0", quiet)
    with Progress("filtering", args.size[1], enabled=False if quiet else None) as progress:
        E, sh9 = filter_environment(env.radiance, args.size, args.method, math.radians(rotation),
                                    args.source_height, progress)
    write_irradiance(out, E, sh9, {
        "method": args.method, "rotation_deg": float(rotation), "environment_sha256": env.sha256,
        "environment": Path(args.env).name, "mapping": args.mapping,
        "source_height": int(min(args.source_height, h)), "clamped_pixels": int(env.clamped)})
    png = out.with_suffix(".png")
    write_png(png, srgb_preview(E / np.pi))
    result = {"output": str(out), "preview": str(png), "size": f"{args.size[0]}x{args.size[1]}",
              "method": args.method, "rotation_deg": rotation, "environment": f"{w}x{h}",
              "clamped_pixels": env.clamped, "sh9": np.asarray(sh9).tolist()}
    info(f"wrote {out} ({args.size[0]}x{args.size[1]}, {args.method}, rotation {rotation:g}°) "
         f"and {png}", quiet)
    if args.lights:
        result["lights"] = _split_lights(env, out, args, rotation, quiet)
    if not args.no_report:
        with Progress("error report", 1, enabled=False if quiet else None) as progress:
            progress.total = min(2 * args.size[1], REPORT_MAX_REFERENCE_HEIGHT)   # reference rows
            report = filtering_errors(env.radiance, args.size, args.source_height,
                                      E if args.method == "exact" and not rotation else None, progress)
        result["errors"] = report
        for name, label in (("sh9", "SH9"), ("exact", f"exact {args.size[0]}x{args.size[1]}")):
            r = report[name]
            info(f"{label:>14} vs full-resolution quadrature: mean {100 * r['mean']:.2f} %, "
                 f"dark-side max {100 * r['dark_max']:.1f} %", quiet)
    if args.json:
        print(json.dumps(_json_safe(result), indent=2, allow_nan=False))
    return 0


def lights_paths(irradiance_path) -> tuple[Path, Path]:
    """(OUT.lights.json, OUT.residual.exr) beside an irradiance map OUT.exr."""
    out = Path(irradiance_path)
    return out.with_suffix(".lights.json"), out.with_suffix(".residual.exr")


def _split_lights(env, out: Path, args, rotation: float, quiet: bool) -> dict:
    """filter-env --lights: split, filter the residual, write both files and report."""
    from baker.environments.irradiance import filter_environment, write_irradiance
    from baker.environments.lights import Light, lights_document, split_environment, write_lights
    from baker.common.progress import info, Progress

    alpha = math.radians(rotation)
    split = split_environment(env.radiance, args.lights)
    # the files describe the map as written: lights turn with the environment's rotation
    split.lights = [Light(direction=tuple(float(v) for v in light.world_direction(alpha)), power=light.power,
                          angular_radius=light.angular_radius, fraction=light.fraction,
                          solid_angle=light.solid_angle) for light in split.lights]
    json_path, residual_path = lights_paths(out)
    doc = lights_document(split, env.sha256, args.lights)
    doc["rotation_deg"] = float(rotation)
    with Progress("filtering the residual", args.size[1], enabled=False if quiet else None) as progress:
        E_res, sh9_res = filter_environment(split.residual, args.size, args.method, alpha,
                                            args.source_height, progress)
    write_irradiance(residual_path, E_res, sh9_res, {
        "method": args.method, "rotation_deg": float(rotation), "environment_sha256": env.sha256,
        "environment": Path(args.env).name, "mapping": args.mapping, "residual_of_lights": len(split.lights),
        "source_height": int(min(args.source_height, env.radiance.shape[0]))})
    write_lights(json_path, doc)
    for line in split.report():
        info(line, quiet)
    held = sum(light.fraction for light in split.lights)
    info(f"wrote {json_path} ({len(split.lights)} lights, {100 * held:.1f} % of the power) and "
         f"{residual_path} (the residual's irradiance)", quiet)
    return {"file": str(json_path), "residual": str(residual_path), "lights": doc["lights"],
            "fraction": held}


# --- shade ------------------------------------------------------------------------------------

def _check_comparable(bundle, other) -> None:
    import numpy as np

    if other.resolution != bundle.resolution or other.meta.get("mesh_sha256") != bundle.meta.get("mesh_sha256"):
        raise UserError(f"{other.path}: not a bake of the same mesh at the same resolution as {bundle.path}")
    if not np.array_equal(other.coverage, bundle.coverage):
        raise UserError(f"{other.path}: its texel layout differs from {bundle.path}; cannot compare")


def run_shade(args) -> int:
    import numpy as np

    from baker.bundle.read import read_bundle
    from baker.common.checks import check_number, check_rotation, SEED_MAX, THREADS_MAX
    from baker.common.images import check_writable
    from baker.common.progress import info, Progress
    from baker.environments.envmap import load_environment
    from baker.environments.irradiance import irradiance_map
    from baker.shading import metrics, shade as shading
    from baker.bundle import shaded as shaded_store
    from baker.common import shading_models
    from baker.shading.surface import texel_geometry

    quiet = args.quiet or args.json
    rotation = check_rotation(args.rotation, "--rotation")
    shading_models.check_albedo(args.albedo)
    check_number(args.samples, "--samples", 4, SAMPLES_LIMIT)
    check_number(args.seed, "--seed", 0, SEED_MAX)
    if args.threads is not None:
        check_number(args.threads, "--threads", 1, THREADS_MAX)
    if args.compare_bundle and not args.compare:
        args.compare = True
    check_number(args.lights, "--lights", 0, LIGHTS_LIMIT)
    if args.output and Path(args.output).suffix.lower() != ".exr":
        raise UserError(f"{args.output}: output must be an .exr file")
    if args.output:
        check_writable(args.output)
    bundle = read_bundle(args.bundle)
    if not args.no_store:
        shaded_store.check_store(bundle.path)
    others = [read_bundle(p) for p in args.compare_bundle]
    for other in others:
        _check_comparable(bundle, other)
    env = load_environment(args.env, args.mapping)
    if env.clamped:
        info(f"{args.env}: {env.clamped} pixels were NaN, inf or negative; clamped to 0", quiet)
    E = irradiance_map(env.radiance)
    models = list(shading_models.MODELS) if args.compare else [args.model]
    results: dict[str, shading.Shaded] = {}
    for model in models:
        progress = None
        if model == "reference":
            progress = Progress("reference", int(bundle.coverage.sum()), enabled=False if quiet else None)
        results[model] = shading.shade(bundle, env.radiance, model, rotation, args.albedo,
                                       args.samples, args.seed, args.threads, E=E, progress=progress,
                                       max_lights=args.lights)
        if progress is not None:
            progress.close()
        r = results[model]
        extra = (f", {r.info['samples']} samples, noise {100 * r.info['noise']:.2f} %"
                 if model == "reference" else
                 f", {len(r.info['lights'])} lights" if model == "vm-lights" else "")
        info(f"{model}: {r.info['seconds']:.3f} s{extra}", quiet)
        if not args.no_store:
            shaded_store.store_shaded(bundle.path, env.sha256, rotation, model, r.rgb, r.info)
    mask = texel_geometry(bundle).mask if set(results) & {"reference", "no-occlusion", "vm-lights"} \
        else bundle.coverage
    chosen = results[args.model]
    output = {"bundle": str(bundle.path), "environment": str(args.env), "env_sha256": env.sha256,
              "rotation_deg": shaded_store.normalise_rotation(rotation), "albedo": args.albedo,
              "models": {m: r.info for m, r in results.items()}}
    if args.output:
        exr, png = shading.write_shaded_outputs(args.output, chosen.rgb, chosen.info, mask)
        info(f"wrote {exr} and {png}", quiet)
        output["output"] = str(exr)
    if not args.no_store:
        info(f"stored in {bundle.path / shaded_store.SHADED_DIR}", quiet)
    if args.compare:
        ref = results["reference"].rgb
        rows = []
        for model in ("vm", "no-occlusion", "vm-lights"):
            weighting = bundle.meta.get("weighting", "?")
            label = {"vm": f"vm ({weighting})", "vm-lights": f"vm-lights ({weighting})"}.get(model, model)
            rows.append({"model": label, "bundle": str(bundle.path),
                         **metrics.compare_maps(results[model].rgb, ref, mask)})
        for other in others:
            rgb = shading.shade(other, env.radiance, "vm", rotation, args.albedo, E=E).rgb
            if not args.no_store:
                shaded_store.store_shaded(other.path, env.sha256, rotation, "vm", rgb,
                                     {"albedo": float(args.albedo), "weighting": other.meta.get("weighting")})
            rows.append({"model": f"vm ({other.meta.get('weighting', '?')})", "bundle": str(other.path),
                         **metrics.compare_maps(rgb, ref, mask)})
        noise = results["reference"].info["noise"]
        for row in rows:   # the reference's own noise adds in quadrature: take it out
            row["rel_rmse_excess"] = float(np.sqrt(max(row["rel_rmse"] ** 2 - noise ** 2, 0.0)))
        output["comparison"] = {"reference_noise": noise, "rows": rows}
        if not quiet:
            print(f"against the reference ({results['reference'].info['samples']} samples, noise "
                  f"{100 * results['reference'].info['noise']:.2f} %) over {rows[0]['texels']} texels:")
            print(f"  {'model':<18} {'rel. RMSE':>10} {'less noise':>11} {'bias':>9}  bundle")
            for row in rows:
                print(f"  {row['model']:<18} {100 * row['rel_rmse']:8.2f} % {100 * row['rel_rmse_excess']:9.2f} % "
                      f"{100 * row['bias']:+8.2f} %  {row['bundle']}")
    if args.json:
        print(json.dumps(_json_safe(output), indent=2, allow_nan=False))
    return 0


def _json_safe(value):
    """`value` with every NaN or infinity as null (JSON has neither: a black environment's
    relative errors, 0 / 0, are undefined), numpy scalars as floats."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (str, bool, int)) or value is None:
        return value
    try:
        number = float(value)
    except (TypeError, ValueError):
        return str(value)
    return number if math.isfinite(number) else None
