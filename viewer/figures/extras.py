"""The animation, adaptive-sampling and mip-mapping figures of `vismap figures`, one function
each: (Work, out folder) → record for the manifest."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import layout as lay
from . import plots
from .layout import Cell
from ..view_data import ViewSettings


def animation(work, out: Path) -> dict:
    from PIL import ImageDraw

    from ..capture import turntable_frames
    from ..headless import auto_exposure

    s = work.sizes
    data = work.scene(work.main_bundle, "clear-sky")
    viewer = work.viewer(data, s.gif_size)
    try:
        camera = work.camera(data)
        settings = ViewSettings(mode="vm", background=True)
        settings = settings.but(exposure=auto_exposure(viewer, camera, settings))
        frames = []
        f = lay.font(max(10, s.gif_size[1] // 18))
        for k, frame in enumerate(turntable_frames(viewer, camera, settings, s.gif_frames)):
            img = lay.pil(frame)
            ImageDraw.Draw(img).text((6, 4), f"environment {360 * k / s.gif_frames:5.1f}°", fill=(255, 255, 255),
                                     font=f, stroke_width=1, stroke_fill=(0, 0, 0))
            frames.append(img)
    finally:
        viewer.release()
    lay.save_gif(frames, out / "animation-environment-rotation.gif", fps=12.0)
    return {"frames": s.gif_frames, "size": list(s.gif_size), "environment": "clear-sky",
            "exposure_ev": round(settings.exposure, 2)}


def adaptive(work, out: Path) -> dict:
    from baker.pipeline.bake import BakeSettings, bake_mesh
    from baker.rays.visibility import RaySettings

    s = work.sizes
    res = s.adaptive_resolution

    def bake(**kw):
        return bake_mesh(work.mesh_path, BakeSettings(resolution=res, rays=RaySettings(threads=work.threads, weighting="uniform", **kw)))

    work.log(f"  reference: {s.adaptive_reference} rays per texel (another seed), {res}×{res}")
    ref = bake(rays=s.adaptive_reference, seed=1)  # full VM: the error of B too
    cov = ref.coverage

    def rmse(r):
        return float(np.sqrt(np.mean((r.visibility[cov].astype(np.float64) - ref.visibility[cov]) ** 2)))

    def angle(r):
        c = np.clip(np.sum(r.bent[cov].astype(np.float64) * ref.bent[cov], axis=-1), -1.0, 1.0)
        return float(np.degrees(np.sqrt(np.mean(np.arccos(c) ** 2))))

    fixed = []
    for n in s.fixed_counts:
        r = bake(rays=n)
        fixed.append({"rays": n, "rmse": rmse(r), "bent_rmse_deg": angle(r), "seconds": r.meta["seconds"]})
    work.log("  fixed: " + ", ".join(f"{f['rays']} → {f['rmse']:.4f}" for f in fixed))
    ad = bake(rays=s.adaptive_cap, adaptive=True, rule="seed")  # the seed's rule, by name
    mean_rays = float(ad.rays_per_texel[cov].mean())
    err = rmse(ad)
    fr, fe = np.log([f["rays"] for f in fixed]), np.log([f["rmse"] for f in fixed])
    order = np.argsort(fe)
    equal = float(np.exp(np.interp(math.log(err), fe[order], fr[order])))
    saved = 1.0 - mean_rays / equal
    err_b = angle(ad)
    fa = np.log([f["bent_rmse_deg"] for f in fixed])
    order_b = np.argsort(fa)
    equal_b = float(np.exp(np.interp(math.log(err_b), fa[order_b], fr[order_b])))
    st = ad.meta["settings"]["rays"]
    work.log(f"  adaptive: mean {mean_rays:.1f} rays/texel, RMSE {err:.4f}; fixed needs {equal:.0f}: "
             f"{100 * saved:.0f} % saved")
    heat = lay.viridis(ad.rays_per_texel / s.adaptive_cap)
    side = max(res, 320) if s.name == "full" else res
    heat_img = lay.fit(lay.masked(heat, cov, lay.EMPTY_LIGHT), side, side, nearest=True)
    bar = lay.colour_bar(min(side, 300), 14, 0, s.adaptive_cap, "rays cast per texel",
                         ticks=np.linspace(0, s.adaptive_cap, 5))
    plot = plots.loglog_plot([(f["rays"], f["rmse"]) for f in fixed], (mean_rays, err), equal,
                             size=(320, 250) if s.name == "full" else (160, 120))
    notes = [f"{res}×{res} face-mask VM, adaptive: batches of {st['batch']} rays continuing the Halton sequence; "
             f"a texel stops after {st['patience']} consecutive batches change V by ≤ {st['tolerance']} and B by "
             f"≤ {st['angle_tolerance']}°, or at {s.adaptive_cap} rays. Mean {mean_rays:.1f} rays per texel "
             f"(median {np.median(ad.rays_per_texel[cov]):.0f}), RMSE of V {err:.4f} against a "
             f"{s.adaptive_reference}-ray bake with another seed. Fixed sampling needs {equal:.0f} rays per texel "
             f"for the same RMSE (log-log interpolation of {', '.join(str(f['rays']) for f in fixed)} rays): "
             f"{100 * saved:.0f} % of the rays saved. For the bent normal: RMS angle {err_b:.2f}° against the "
             f"reference, which fixed sampling reaches with {equal_b:.0f} rays ({100 * (1 - mean_rays / equal_b):.0f} % "
             "saved). Texels stop early (dark) only where V and B settle fast; on this mask most texels are "
             f"partly occluded (mean V {float(ad.visibility[cov].mean()):.2f}), so these tolerances save little."]
    img = lay.grid([[Cell(heat_img), Cell(plot, f"fixed {equal:.0f} rays ≈ adaptive {mean_rays:.0f} rays")],
                    [Cell(bar), None]],
                   title="Adaptive sampling (seed §4) — rays spent per texel, and the rays saved at equal error",
                   col_labels=["rays per texel (texture space)", "error against rays"], notes=notes)
    lay.save_png(img, out / "adaptive-sampling.png")
    return {"resolution": res, "cap": s.adaptive_cap, "mean_rays": mean_rays, "rmse": err,
            "fixed": fixed, "fixed_rays_at_equal_error": equal, "rays_saved": saved,
            "bent_rmse_deg": err_b, "fixed_rays_at_equal_bent_error": equal_b,
            "rays_saved_at_equal_bent_error": 1.0 - mean_rays / equal_b,
            "reference_rays": s.adaptive_reference, "adaptive_seconds": ad.meta["seconds"]}


def mipmaps(work, out: Path) -> dict:
    s = work.sizes
    n, ss, zoom = s.mip_frame, s.mip_supersample, s.mip_zoom
    rows, record = [], {}
    cases = [("ao", None, "AO (V)"), ("vm", "interior", "VM, interior")]
    for mode, env, label in cases:
        data = work.scene(work.main_bundle, env)
        base = ViewSettings(mode=mode, background=False,
                            **({"albedo": 1.0, "tonemap": "none"} if mode == "ao" else {}))
        small = work.viewer(data, (n, n), msaa=0)
        big = work.viewer(data, (n * ss, n * ss), msaa=0)
        try:
            camera = work.camera(data)
            if mode != "ao":
                from ..headless import auto_exposure

                base = base.but(exposure=auto_exposure(small, camera, base, angles=(0.0,)))
            truth = plots.box_down(big.linear(camera, base), ss)
            inside = truth[..., 3] > 0.999
            frames, errs = {}, {}
            for mip in (False, True):
                lin = small.linear(camera, base.but(mipmaps=mip))
                frames[mip] = small.image(camera, base.but(mipmaps=mip))
                d = lin[..., :3][inside] - truth[..., :3][inside]
                errs[mip] = float(np.sqrt(np.mean(d ** 2)) / max(np.sqrt(np.mean(truth[..., :3][inside] ** 2)), 1e-12))
            big_img = big.image(camera, base)
        finally:
            small.release()
            big.release()
        truth_img = lay.fit(big_img, n, n)   # LANCZOS-downsampled display of the supersampled frame
        up = lambda im: lay.fit(im, n * zoom, n * zoom, nearest=True)
        rows.append([Cell(up(frames[False]), f"rel. RMSE {100 * errs[False]:.1f} %"),
                     Cell(up(frames[True]), f"rel. RMSE {100 * errs[True]:.1f} %"),
                     Cell(up(truth_img), f"{ss}×{ss} supersampled")])
        record[mode] = {"no_mipmaps_rel_rmse": errs[False], "mipmaps_rel_rmse": errs[True]}
        work.log(f"  {label}: rel. RMSE against {ss}×{ss} supersampling: no mipmaps "
                 f"{100 * errs[False]:.1f} %, mipmaps {100 * errs[True]:.1f} %")
    texels = s.vm_resolution
    img = lay.grid(rows, title="Mip-mapping — the VM minified, without and with mipmaps",
                   col_labels=["VM without mipmaps\n(bilinear)", "VM with mipmaps\n(trilinear, anisotropic)",
                               "reference"],
                   row_labels=[c[2] for c in cases],
                   notes=[f"The {texels}×{texels} VM on a {n}×{n} frame (several texels per pixel), shown "
                          f"enlarged {zoom}× (nearest). Without mipmaps each pixel reads one bilinear tap of a "
                          "noisy, detailed map and aliases; the gutter-filled VM mip-maps cleanly. Relative RMSE "
                          f"over pixels inside the mask, against the same frame rendered {ss}×{ss} larger and "
                          "box-filtered (no MSAA anywhere)."])
    lay.save_png(img, out / "mipmapping.png")
    return record
