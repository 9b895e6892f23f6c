"""Figures 1, 2, 3, 5 and 6 of `vismap figures`, one function each: (Work, out folder) →
record for the manifest.  Figure 4 and its real-data table are in viewer.figures.figure4, the
animation, adaptive sampling and mip-mapping figures in viewer.figures.extras."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from baker.common.display import display, luminance_statistic, scale_for_key, to_uint8

from . import layout as lay
from . import plots
from .layout import Cell
from ..view_data import ViewSettings

SHORT_LABELS = {"overcast": "overcast (low frequency, low range)", "clear-sky": "clear sky (sun 10⁴ × sky)",
                "interior": "interior (small bright lights)"}


def _light(data) -> np.ndarray:
    """The point light of Figures 1 and 6: above, left of and in front of the mask."""
    from ..camera import bounding_sphere

    center, radius = bounding_sphere(data.vertices)
    return center + radius * np.array([-1.3, 1.6, 2.4])


def _point_lit(work, data, size: int):
    """(radiance (size, size, 3), V per pixel, mask) of the point-lit mask, 2× supersampled."""
    ss = 2
    viewer = work.viewer(data, (size * ss, size * ss), gbuffer=True)
    try:
        camera = work.camera(data)
        rad, mask = plots.point_light_radiance(viewer, camera, _light(data))
        ao = viewer.linear(camera, ViewSettings(mode="ao", albedo=1.0, background=False))
        depth = viewer.target.read_depth()
    finally:
        viewer.release()
    return (plots.box_down(rad, ss), plots.box_down(ao[..., 0], ss), plots.box_down(mask, ss),
            depth, camera)


def figure1(work, out: Path) -> dict:
    from dataclasses import replace

    s = work.sizes
    data = work.scene(work.main_bundle, None)
    rad, _, mask, _, camera = _point_lit(work, data, s.figure1)
    # the 99.5th percentile on the mask to 0.9, no tone map (rad is grey: R is its luminance)
    scale = scale_for_key(luminance_statistic(rad[..., 0], 99.5, mask > 0.5), 0.9)
    lit = np.where((mask > 0.0)[..., None], to_uint8(display(rad * scale, 0.0, "none")), 0).astype(np.uint8)
    flat_settings = ViewSettings(mode="flat", albedo=1.0, background=False, tonemap="none")
    viewer = work.viewer(data, (s.figure1, s.figure1))
    try:
        model = viewer.image(camera, flat_settings)
    finally:
        viewer.release()
    # a close-up of the triangles around the mask's right eye and the side of the nose
    from ..camera import bounding_sphere

    center, radius = bounding_sphere(data.vertices)
    d = max(s.figure1 // 2, 48)
    # the surface point nearest (in x, y) to the mask's right eye socket, in front
    want = center[:2] + radius * np.array([-0.26, 0.13])
    near_xy = np.linalg.norm(data.vertices[:, :2] - want, axis=1)
    candidates = np.flatnonzero(near_xy < near_xy.min() + 0.02 * radius)
    target = data.vertices[candidates[np.argmax(data.vertices[candidates, 2])]]
    close = replace(camera, target=tuple(float(v) for v in target), fov_y=7.0)
    viewer = work.viewer(data, (d, d), msaa=0)
    try:
        base = viewer.image(close, flat_settings)
        depth = viewer.target.read_depth()
    finally:
        viewer.release()
    base = np.where(depth[..., None] < 1.0, (0.6 * base + 0.4 * 235).astype(np.uint8), 255).astype(np.uint8)
    wire = plots.wireframe(data.vertices, data.faces, close, (d, d), depth, base, supersample=3, opacity=0.8)
    tri = len(data.faces)
    img = lay.grid([[Cell(model, "the model"), Cell(wire, "its triangles (close-up, right eye)"),
                     Cell(lit, "diffusely shaded with a point light")]],
                   title="Figure 1 — the face model (left) diffusely shaded with a point light (right)",
                   notes=[f"The face mask made by scenes/facemask.py: {tri:,} triangles (the seed's has 37,584), "
                          f"{len(data.vertices):,} vertices, one planar UV chart. Left: the viewer's flat draw "
                          "(a fixed directional light). Right: Lambert (ρ/π)·I·max(0, N·l)/d² for a point "
                          "light above left in front, per pixel from the headless viewer's G-buffer "
                          "(interpolated normals, positions from depth), no shadows, 2×2 supersampled."])
    lay.save_png(img, out / "figure1-face-mask.png")
    return {"triangles": tri}


def figure2(work, out: Path) -> dict:
    s = work.sizes
    b = work.main_bundle
    m = b.meta
    cov = b.coverage
    side = min(s.vm_resolution, 320)
    small = max(s.vm_resolution // 2, 64) if s.vm_resolution >= 128 else s.vm_resolution
    colour = to_uint8((0.5 * b.bent + 0.5) * b.visibility[..., None])
    top = lay.fit(lay.masked(colour, cov, lay.EMPTY_LIGHT), side, side)
    chans = [("visibility V", b.visibility, 0.0, 1.0), ("bent normal x", b.bent[..., 0], -1.0, 1.0),
             ("bent normal y", b.bent[..., 1], -1.0, 1.0), ("bent normal z", b.bent[..., 2], -1.0, 1.0)]
    bottom = [Cell(lay.fit(lay.masked(lay.grey(v, lo, hi), cov, lay.EMPTY_LIGHT), small, small),
                   f"{label}  [{lo:g}, {hi:g}]") for label, v, lo, hi in chans]
    title = "Figure 2 — the visibility map (top) and its four channels (bottom)"
    notes = [f"{m['resolution']}×{m['resolution']} map, {m['rays']} rays per texel ({m['weighting']}, the seed's "
             f"Halton sampler), {m['texels']:,} texels with surface: {m['rays_cast']:,} rays in "
             f"{m['seconds']:.2f} s = {m['rays_per_second'] / 1e6:.2f} M rays/s on {m.get('threads')} threads "
             f"(whole bake {m['total_seconds']:.2f} s; the seed: about 5 minutes on a 1 GHz Pentium III).",
             "Top: RGB = 0.5·B + 0.5 scaled by V. Bottom: V in [0, 1]; B.x, B.y, B.z (object space, +Y up, "
             "the mask faces +Z) mapped from [-1, 1]. Pale blue: texels without surface (gutters, "
             "filled for mip-mapping but not shown)."]
    img = lay.grid([[Cell(top)]], title="", notes=None)
    below = lay.grid([bottom], title="", notes=notes, gap=8)
    canvas = lay.titled(_stack([img, below]), title)
    lay.save_png(canvas, out / "figure2-visibility-map.png")
    return {"bake": {k: m[k] for k in ("resolution", "rays", "texels", "rays_cast", "seconds",
                                       "rays_per_second", "total_seconds", "threads")}}


def _stack(images):
    """Stack PIL images vertically, centred, on white."""
    from PIL import Image

    w = max(i.size[0] for i in images)
    h = sum(i.size[1] for i in images)
    canvas = Image.new("RGB", (w, h), lay.BACKGROUND)
    y = 0
    for i in images:
        canvas.paste(i, ((w - i.size[0]) // 2, y))
        y += i.size[1]
    return canvas


def env_thumb(radiance: np.ndarray, width: int, exposure: float) -> np.ndarray:
    from baker.environments.equirect import area_downsample

    small = area_downsample(radiance, max(width // 2, 1)).astype(np.float32)
    return to_uint8(display(small, exposure))


def figure3(work, out: Path) -> dict:
    from baker.shading import shade as shading

    s = work.sizes
    b = work.main_bundle
    cols, record = [], {}
    for name in quality_envs():
        radiance, E = work.environments[name]
        ev_env = lay.key_exposure(radiance)
        env = env_thumb(radiance, s.env_width, ev_env)
        filt = lay.fit(to_uint8(display(E / np.pi, lay.key_exposure(E))), s.env_width, s.env_width // 2)
        data = work.scene(b, name)
        viewer = work.viewer(data, (s.cell, s.cell))
        try:
            from ..headless import auto_exposure

            camera = work.camera(data)
            settings = ViewSettings(mode="vm", background=False)
            ev = auto_exposure(viewer, camera, settings, angles=(0.0,))
            render = viewer.image(camera, settings.but(exposure=ev))
        finally:
            viewer.release()
        shaded = shading.shade_vm(b, E)
        side = min(s.cell, s.vm_resolution)
        smap = lay.fit(lay.masked(to_uint8(display(shaded, ev)), b.coverage, lay.EMPTY), side, side)
        cols.append([Cell(env), Cell(filt), Cell(smap), Cell(render, f"exposure {ev:+.1f} EV")])
        record[name] = {"exposure_ev": round(ev, 2)}
    rows = [list(r) for r in zip(*cols)]
    img = lay.grid(rows, title="Figure 3 — from environment to final render (one column per environment)",
                   col_labels=[SHORT_LABELS[n] for n in quality_envs()],
                   row_labels=["1) environment", "2) cosine-\nfiltered", "3) diffuse\nshaded map\n(VM, texture\nspace)",
                               "4) final render\n(headless\nviewer)"],
                   notes=[f"Rows as in the seed: 1) the environment (equirect, +Y up, tone-mapped); 2) its cosine "
                          "filtering E(n)/π (exact convolution, 128×64; its own exposure: a sun makes it much brighter than the sky); 3) the diffuse "
                          f"shaded map (ρ/π)·V·E(B) of the {s.vm_resolution}² VM in texture space; 4) the mask "
                          "in the headless viewer (one VM fetch and one irradiance lookup per fragment); rows "
                          "3 and 4 share an exposure. ACES tone map, sRGB."])
    lay.save_png(img, out / "figure3-environments.png")
    return record


def quality_envs():
    """The seed's three lighting profiles (Figure 3); Figure 4's tables add the carport."""
    from .work import ENVIRONMENTS

    return tuple(name for name in ENVIRONMENTS if name in SHORT_LABELS)


def figure5(work, out: Path) -> dict:
    from baker.rays import sampling

    size = 300 if work.sizes.name == "full" else 120
    cells = []
    for n in (10, 110, 1110):
        d = sampling.canonical_directions(sampling.halton_2d(n), np.zeros((1, 2)), "uniform")[0]
        cells.append(Cell(plots.hemisphere_panel(d, size), f"{n} rays"))
    img = lay.grid([cells], title="Figure 5 — distribution of 10, 110 and 1110 hemispherical ray samples",
                   notes=["The seed's sampler: the 2-D Halton sequence (bases 2, 3) of its incremental C++ class, "
                          "mapped by x = cos 2πξ₁·√(1−ξ₂²), y = sin 2πξ₁·√(1−ξ₂²), z = ξ₂ (uniform in solid "
                          "angle), without a per-texel offset. Seen from 25° above the base plane; near points "
                          "darker."])
    lay.save_png(img, out / "figure5-ray-directions.png", colours=64)
    return {}


def figure6(work, out: Path) -> dict:
    s = work.sizes
    data = work.scene(work.main_bundle, None)
    rad, vis, mask, _, camera = _point_lit(work, data, s.figure1)
    peak = luminance_statistic(rad[..., 0], 99.5, mask > 0.5)  # rad is grey: R is its luminance
    # the point light (its brightest pixels at 0.55) plus a uniform ambient term of 0.15
    lit = 0.55 * rad / max(peak, 1e-12) + 0.15 * mask[..., None]
    without = to_uint8(display(lit, 0.0, "none"))
    with_ao = to_uint8(display(lit * vis[..., None], 0.0, "none"))
    viewer = work.viewer(data, (s.figure1, s.figure1))
    try:
        ao = viewer.image(camera, ViewSettings(mode="ao", albedo=1.0, background=False, tonemap="none"))
    finally:
        viewer.release()
    top = lay.grid([[Cell(ao, "AO map on a white surface (ρ = 1, the VM under L = 1)")]], title="")
    bottom = lay.grid([[Cell(without, "without AO texturing"), Cell(with_ao, "with AO texturing")]], title="",
                      notes=["Bottom: a point light plus a uniform ambient term, Lambertian, the whole frame "
                             "multiplied (right) by the AO map V looked up per pixel (premultiplied, as the seed "
                             "suggests): view-independent, so free at run time."])
    img = lay.titled(_stack([top, bottom]), "Figure 6 — top: ambient occlusion map applied to a white surface; "
                                            "bottom: a frame without and with AO texturing")
    lay.save_png(img, out / "figure6-ambient-occlusion.png")
    return {}
