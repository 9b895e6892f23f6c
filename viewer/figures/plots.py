"""Pictures drawn in numpy and PIL for `vismap figures`: a point-lit frame from the viewer's
G-buffer (Figure 1, 6), a hidden-face-culled wireframe (Figure 1), hemisphere direction plots
(Figure 5) and a small log-log plot (adaptive sampling).
"""

from __future__ import annotations

import math

import numpy as np

from baker.common.shading_models import DEFAULT_ALBEDO

from .layout import INK, MUTED, clean, font


# --- point light (Figure 1, 6) -----------------------------------------------------------------

def world_positions(depth: np.ndarray, camera, size) -> np.ndarray:
    """(H, W, 3) world positions from window depth (row 0 at the top) by inverting P·V."""
    w, h = size
    ndc_x = (np.arange(w) + 0.5) / w * 2.0 - 1.0
    ndc_y = 1.0 - (np.arange(h) + 0.5) / h * 2.0
    x, y = np.meshgrid(ndc_x, ndc_y)
    z = depth.astype(np.float64) * 2.0 - 1.0
    clip = np.stack([x, y, z, np.ones_like(z)], axis=-1)
    inv = np.linalg.inv(camera.projection(w / h) @ camera.view())
    p = clip @ inv.T
    return p[..., :3] / p[..., 3:4]


def point_light_radiance(viewer, camera, light: np.ndarray, albedo: float = DEFAULT_ALBEDO,
                         intensity: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Lambertian radiance (ρ/π)·I·max(0, N·l)/d² per pixel of a G-buffer HeadlessViewer (no
    shadows: "diffusely shaded with a point light"), and the mesh mask.  N: the interpolated
    shading normal the viewer's fragment shader sees."""
    from ..view_data import ViewSettings

    viewer.linear(camera, ViewSettings(mode="ao", albedo=1.0, background=False))
    uv, normal = viewer.target.read_gbuffer()
    depth = viewer.target.read_depth()
    mask = depth < 1.0
    pos = world_positions(depth, camera, viewer.target.size)
    to_light = np.asarray(light, dtype=np.float64) - pos
    dist2 = np.sum(to_light ** 2, axis=-1)
    l = to_light / np.sqrt(np.maximum(dist2, 1e-12))[..., None]
    n = normal / np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
    # a face seen from behind shows its back: light it with the flipped normal
    view_dir = np.asarray(camera.eye, dtype=np.float64) - pos
    n = np.where((np.sum(n * view_dir, axis=-1) < 0)[..., None], -n, n)
    cos = np.maximum(np.sum(n * l, axis=-1), 0.0)
    rad = albedo / math.pi * intensity * cos / np.maximum(dist2, 1e-12)
    rad = np.where(mask, rad, 0.0)
    return np.repeat(rad[..., None], 3, axis=-1), mask


def box_down(img: np.ndarray, f: int) -> np.ndarray:
    """Average f×f blocks of an (H, W, ...) array (H, W multiples of f)."""
    if f == 1:
        return np.asarray(img, dtype=np.float64)
    h, w = img.shape[:2]
    a = np.asarray(img, dtype=np.float64)[: h // f * f, : w // f * f]
    return a.reshape(h // f, f, w // f, f, *a.shape[2:]).mean(axis=(1, 3))


# --- wireframe (Figure 1) ---------------------------------------------------------------------

def wireframe(vertices, faces, camera, size, depth: np.ndarray, base: np.ndarray,
              supersample: int = 2, colour=(30, 30, 30), opacity: float = 0.55,
              depth_margin: float = 2e-3) -> np.ndarray:
    """The mesh's visible edges drawn over `base` (H, W, 3 uint8): front faces whose centre is
    not hidden by the depth buffer (window depth, row 0 at the top) of the same camera."""
    from PIL import Image, ImageDraw

    w, h = size
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    clip = np.c_[v, np.ones(len(v))] @ (camera.projection(w / h) @ camera.view()).T
    ndc = clip[:, :3] / clip[:, 3:4]
    sx = (ndc[:, 0] + 1) / 2 * w
    sy = (1 - ndc[:, 1]) / 2 * h
    sz = (ndc[:, 2] + 1) / 2
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    area = (sx[b] - sx[a]) * (sy[c] - sy[a]) - (sx[c] - sx[a]) * (sy[b] - sy[a])
    cx, cy = (sx[a] + sx[b] + sx[c]) / 3, (sy[a] + sy[b] + sy[c]) / 3
    cz = (sz[a] + sz[b] + sz[c]) / 3
    ix = np.clip(cx.astype(int), 0, w - 1)
    iy = np.clip(cy.astype(int), 0, h - 1)
    # a face is drawn when it faces the camera (y down: counter-clockwise is negative) and its centre
    # is not behind the depth buffer (the farthest depth of the 3×3 pixels about it, plus a margin
    # for slanted faces; what hides behind this open mask lies far behind its front)
    pad = np.pad(depth, 1, mode="edge")
    far = np.max([pad[1 + dy:1 + dy + h, 1 + dx:1 + dx + w] for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)
    visible = (area < 0) & (cz <= far[iy, ix] + depth_margin)
    edges = np.concatenate([f[visible][:, [0, 1]], f[visible][:, [1, 2]], f[visible][:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    s = supersample
    layer = Image.new("L", (w * s, h * s), 0)
    draw = ImageDraw.Draw(layer)
    for i, j in edges:
        draw.line([(sx[i] * s, sy[i] * s), (sx[j] * s, sy[j] * s)], fill=255, width=1)
    cover = np.asarray(layer.resize((w, h), Image.BOX), dtype=np.float64)[..., None] / 255.0 * opacity
    out = np.asarray(base, dtype=np.float64) * (1 - cover) + np.asarray(colour, dtype=np.float64) * cover
    return np.round(out).astype(np.uint8)


# --- hemisphere directions (Figure 5) -----------------------------------------------------------

def hemisphere_panel(directions: np.ndarray, size: int = 280, title: str = "",
                     elevation_deg: float = 25.0, azimuth_deg: float = 30.0):
    """Directions (n, 3) on the +Z hemisphere seen obliquely (orthographic, +Z up on the page):
    the unit circle of the base and the hemisphere's outline, near points dark, far ones light."""
    from PIL import Image, ImageDraw

    s = 3                                   # supersampling
    height = int(round(size * 0.7))
    img = Image.new("RGB", (size * s, height * s), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    # camera basis: look towards the origin from direction (cos el cos az, cos el sin az, sin el)
    eye = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    right = np.cross([0.0, 0.0, 1.0], eye)
    right /= np.linalg.norm(right)
    up = np.cross(eye, right)
    r = 0.40 * size * s
    cx, cy = size * s / 2, r + 0.06 * height * s   # the outline reaches r above the centre

    def project(p):
        p = np.atleast_2d(p)
        return cx + r * (p @ right), cy - r * (p @ up), p @ eye

    t = np.linspace(0, 2 * math.pi, 361)
    base = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], axis=-1)
    bx, by, bd = project(base)
    for k in range(360):                    # base circle: the far half dashed-light
        col = (150, 150, 150) if bd[k] >= 0 or k % 6 < 3 else (255, 255, 255)
        draw.line([(bx[k], by[k]), (bx[k + 1], by[k + 1])], fill=col, width=s)
    # the hemisphere's silhouette: the great circle perpendicular to the view, upper half
    sil = np.array([math.cos(a) * right + math.sin(a) * up for a in np.linspace(0, math.pi, 181)])
    sil = sil[sil[:, 2] >= -1e-9] if len(sil) else sil
    px, py, _ = project(sil)
    draw.line(list(zip(px, py)), fill=(150, 150, 150), width=s)
    ax, ay, _ = project(np.array([[0, 0, 0], [0, 0, 1.12]]))
    draw.line([(ax[0], ay[0]), (ax[1], ay[1])], fill=(120, 120, 120), width=s)
    d = np.asarray(directions, dtype=np.float64)
    x, y, depth = project(d)
    order = np.argsort(depth)               # far first
    dot = max(s * 1.2, s * 3.2 * (110 / max(len(d), 110)) ** 0.35)
    for k in order:
        near = 0.5 + 0.5 * depth[k]         # 0 far … 1 near
        col = tuple(int(round(v)) for v in np.array([200, 60, 40]) * near + np.array([245, 190, 170]) * (1 - near))
        draw.ellipse([x[k] - dot, y[k] - dot, x[k] + dot, y[k] + dot], fill=col)
    img = img.resize((size, height), Image.LANCZOS)
    if title:
        ImageDraw.Draw(img).text((8, 6), clean(title), fill=INK, font=font(15))
    return img


# --- a small log-log plot (adaptive sampling) ----------------------------------------------

def loglog_plot(curve: list[tuple[float, float]], point: tuple[float, float], equal: float,
                size=(300, 240), xlabel: str = "rays per texel (mean)", ylabel: str = "RMSE of V"):
    """Fixed-ray RMSE curve (x, y) with the adaptive bake's point and its equal-error fixed count."""
    from PIL import Image, ImageDraw

    w, h = size
    img = Image.new("RGB", size, (255, 255, 255))
    draw = ImageDraw.Draw(img)
    f = font(11)
    left, right, top, bottom = 46, 10, 10, 36
    xs = np.log10([c[0] for c in curve] + [point[0], equal])
    ys = np.log10([c[1] for c in curve] + [point[1]])
    x0, x1 = math.floor(xs.min() * 4) / 4, math.ceil(xs.max() * 4) / 4
    y0, y1 = math.floor(ys.min() * 4) / 4, math.ceil(ys.max() * 4) / 4

    def to_px(x, y):
        return (left + (math.log10(x) - x0) / (x1 - x0) * (w - left - right),
                h - bottom - (math.log10(y) - y0) / (y1 - y0) * (h - top - bottom))

    draw.rectangle([left, top, w - right, h - bottom], outline=(160, 160, 160))
    for e in range(math.ceil(x0), math.floor(x1) + 1):
        for m in (1, 2, 5):
            v = m * 10 ** e
            if x0 <= math.log10(v) <= x1:
                px, _ = to_px(v, 10 ** y0)
                draw.line([(px, h - bottom), (px, h - bottom + 3)], fill=INK)
                draw.text((px - draw.textlength(f"{v:g}", font=f) / 2, h - bottom + 4), f"{v:g}", fill=INK, font=f)
    for e in range(math.floor(y0), math.ceil(y1) + 1):
        for m in (1, 2, 5):
            v = m * 10 ** e
            if y0 <= math.log10(v) <= y1:
                _, py = to_px(10 ** x0, v)
                draw.line([(left - 3, py), (left, py)], fill=INK)
                draw.text((2, py - 6), f"{v:g}", fill=INK, font=f)
    pts = [to_px(x, y) for x, y in curve]
    draw.line(pts, fill=(60, 90, 180), width=2)
    for p in pts:
        draw.ellipse([p[0] - 3, p[1] - 3, p[0] + 3, p[1] + 3], fill=(60, 90, 180))
    ap = to_px(*point)
    ep = to_px(equal, point[1])
    draw.line([ap, ep], fill=(200, 60, 40), width=1)
    draw.ellipse([ap[0] - 5, ap[1] - 5, ap[0] + 5, ap[1] + 5], fill=(200, 60, 40))
    draw.ellipse([ep[0] - 3, ep[1] - 3, ep[0] + 3, ep[1] + 3], outline=(200, 60, 40), width=2)
    xlabel, ylabel = clean(xlabel), clean(ylabel)
    draw.text((left + (w - left - right) / 2 - draw.textlength(xlabel, font=f) / 2, h - 16), xlabel,
              fill=MUTED, font=f)
    draw.text((left + 6, top + 4), ylabel + "  (blue: fixed, red: adaptive)", fill=MUTED, font=f)
    return img
