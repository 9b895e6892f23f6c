"""Figure 4 of `vismap figures` and its table on real HDR environments: the quality numbers
(viewer.figures.quality) written as Markdown and JSON, and the models rendered side by side.
Each function: (Work, out folder) → record for the manifest."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from baker.common.images import atomic_path

from . import layout as lay
from . import quality
from .layout import Cell
from .seed import env_thumb
from .work import ENVIRONMENTS
from ..view_data import ViewSettings

ENV_LABELS = {"overcast": "overcast\n(low frequency,\nlow range)",
              "clear-sky": "clear sky\n(sun 10⁴ × sky)",
              "interior": "interior\n(small bright\nlights)",
              "carport": "carport\n(wide, low,\none-sided)"}


def figure4(work, out: Path) -> dict:
    s = work.sizes
    uniform, cosine = work.quality_bundles
    results = []
    for name in ENVIRONMENTS:
        radiance, E = work.environments[name]
        work.log(f"  {name}: reference at {len(s.rotations)} rotations, {s.reference_samples} samples/texel")
        q = quality.evaluate(name, uniform, cosine, radiance, E, s.rotations, s.reference_samples,
                             image_rotation=s.image_rotation, threads=work.threads, log=work.log)
        work.log(f"  {name}: rel. RMSE " + ", ".join(f"{quality.MODEL_LABELS[m]} {100 * q.pooled[m]['rel_rmse']:.1f} %"
                                                    for m in quality.MODELS)
                 + f" (reference noise {100 * q.noise:.1f} %, {q.seconds:.0f} s)")
        results.append(q)
    setup = _quality_setup(s, uniform, "the four procedural environments (scenes/environments.py)")
    md = quality.markdown(results, "Figure 4 — quality against the physically accurate reference", setup)
    record = {"setup": setup, "environments": [q.record() for q in results]}
    _write_text(out / "figure4-quality.md", md)
    _write_text(out / "figure4-quality.json", json.dumps(record, indent=2) + "\n")
    # pictures: each model rendered by the viewer at the image rotation
    rows, labels = [], []
    for q in results:
        from baker.environments.equirect import rotate_environment

        radiance = rotate_environment(work.environments[q.name][0], math.radians(s.image_rotation))
        env = env_thumb(radiance, s.env_width * 3 // 4, lay.key_exposure(radiance))
        frames = _model_frames(work, uniform, cosine, q)
        rows.append([Cell(env, f"rotated {s.image_rotation:g}°")]
                    + [Cell(frames[m], quality.caption(q, m, s.image_rotation))
                       for m in ("no-occlusion", "vm-uniform", "vm-cosine", "vm-lights-cosine", "vm-transfer",
                                 "reference")])
        labels.append(ENV_LABELS[q.name])
    table = [f"{q.name}: " + ", ".join(f"{quality.MODEL_LABELS[m]} {100 * q.pooled[m]['rel_rmse']:.1f} % "
                                       f"(bias {100 * q.pooled[m]['bias']:+.1f} %)" for m in quality.MODELS)
             + f"; reference noise {100 * q.noise:.1f} %." for q in results]
    img = lay.grid(rows, title="Figure 4 — no occlusion, the VM (uniform, as the seed; cosine-weighted), "
                               "the VM with shadowed lights, physically accurate",
                   col_labels=["environment", "2) no occlusion", "3) uniform VM\n(seed)", "cosine-\nweighted VM",
                               "cosine VM\n+ shadowed\nlights", "lights +\nSH transfer", "4) physically\naccurate"],
                   row_labels=labels,
                   notes=[f"Pictures at environment rotation {s.image_rotation:g}°, each row at the reference's "
                          "exposure; under each, its relative RMSE and bias against the reference at that "
                          f"rotation. Averaged over rotations {', '.join(f'{r:g}°' for r in s.rotations)} "
                          "(relative RMSE and bias in texture space, texels with surface):"] + table
                         + ["VM + lights: the environment's compact lights (baker.environments.lights) split off with ray-"
                            "traced soft shadows, the VM on the residual; lights + SH transfer: the same lights, "
                            "the residual through the shadowed SH transfer (bands 0-4). Reference: ray-traced direct "
                            "lighting ∫L·Vis·max(0, N·ω)dω, environment and cosine sampling combined by MIS; "
                            "its noise from two independent halves. See figure4-quality.md for the "
                            "per-rotation numbers."])
    lay.save_png(img, out / "figure4-quality.png")
    return {"environments": {q.name: {"pooled": q.pooled, "reference_noise": q.noise,
                                      "light_fraction": q.light_fraction} for q in results}}


def _quality_setup(s, bundle, what: str) -> str:
    return (f"Face mask baked at {bundle.resolution}×{bundle.resolution} with {bundle.meta['rays']} rays per "
            f"texel (uniform, as the seed, and cosine-weighted), under {what}. Relative RMSE "
            "sqrt(Σ(X−R)²/ΣR²) and bias (ΣX−ΣR)/ΣR against the ray-traced reference R "
            f"({s.reference_samples} MIS samples per texel), in texture space over the "
            f"{int(bundle.coverage.sum()):,} texels with surface and the RGB channels at each environment rotation "
            f"({', '.join(f'{r:g}°' for r in s.rotations)}), then averaged over the rotations; albedo 0.8. "
            "The reference's own noise (two independent halves; the largest over the rotations) adds in "
            "quadrature to every RMSE. Best model per row in bold.")


def _model_frames(work, uniform, cosine, q) -> dict:
    """uint8 frames of the five models at the image rotation, at the reference's exposure."""
    s = work.sizes
    frames = {}
    data = work.scene(uniform, q.name)
    viewer = work.viewer(data, (s.cell, s.cell))
    try:
        camera = work.camera(data)
        viewer.renderer.set_shaded("reference", q.maps["reference"])
        base = ViewSettings(env_rotation=s.image_rotation, background=False)
        ref = viewer.linear(camera, base.but(mode="reference"))
        ev = lay.key_exposure(ref, ref[..., 3] > 0.5, key=0.3)
        for mode, key in (("no-occlusion", "no-occlusion"), ("vm", "vm-uniform"), ("reference", "reference")):
            frames[key] = viewer.image(camera, base.but(mode=mode, exposure=ev))
    finally:
        viewer.release()
    viewer = work.viewer(work.scene(cosine, q.name), (s.cell, s.cell))
    try:
        frames["vm-cosine"] = viewer.image(camera, base.but(mode="vm", exposure=ev))
        # the texture-space vm-lights map (ray-traced shadows) shown through the map mode
        viewer.renderer.set_shaded("shaded", q.maps["vm-lights-cosine"])
        frames["vm-lights-cosine"] = viewer.image(camera, base.but(mode="shaded", exposure=ev))
        viewer.renderer.set_shaded("shaded", q.maps["vm-transfer"])
        frames["vm-transfer"] = viewer.image(camera, base.but(mode="shaded", exposure=ev))
    finally:
        viewer.release()
    return frames


def real_table(work, out: Path, data_dir: Path) -> dict | None:
    from baker.environments.envmap import load_environment
    from baker.environments.irradiance import irradiance_map

    hdrs = sorted(data_dir.glob("*.hdr")) if data_dir.is_dir() else []
    if not hdrs:
        work.log(f"--real: no .hdr environments in {data_dir}; skipping the real-data table")
        return None
    s = work.sizes
    uniform, cosine = work.quality_bundles
    results = []
    for path in hdrs:
        env = load_environment(path)
        E = irradiance_map(env.radiance).astype(np.float32)
        work.log(f"  {path.name}: {env.radiance.shape[1]}×{env.radiance.shape[0]}"
                 + (f", {env.clamped} bad pixels clamped" if env.clamped else ""))
        q = quality.evaluate(path.stem, uniform, cosine, env.radiance, E, s.rotations, s.reference_samples,
                             threads=work.threads, log=work.log)
        work.log("    " + ", ".join(f"{quality.MODEL_LABELS[m]} {100 * q.pooled[m]['rel_rmse']:.1f} %"
                                    for m in quality.MODELS) + f" (noise {100 * q.noise:.1f} %)")
        results.append(q)
    setup = _quality_setup(s, uniform, f"the real HDR environments of {data_dir.parent.name}/{data_dir.name}/ "
                                       "(see its README for sources and licences)")
    md = quality.markdown(results, "Figure 4 on real HDR environments", setup)
    _write_text(out / "figure4-quality-real.md", md)
    _write_text(out / "figure4-quality-real.json",
                json.dumps({"setup": setup, "environments": [q.record() for q in results]}, indent=2) + "\n")
    return {"environments": {q.name: {"pooled": q.pooled, "reference_noise": q.noise} for q in results}}


def _write_text(path: Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
