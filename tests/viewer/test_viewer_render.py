"""The viewer's frames (headless EGL, llvmpipe) against the same models evaluated in numpy.

The mesh shader's GBUFFER variant writes the interpolated uv and normal of every pixel to two
more attachments; numpy then evaluates each mode (viewer.numpy_shading, on baker.environments.equirect) at a
few hundred of those pixels and the frame must agree: linear radiance to a small relative
error, the display image (baker.common.display) within two 8-bit steps.  A failing comparison leaves
the expected, actual and difference images behind (conftest's `frame_artifacts`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from frames import assert_frame_matches
from baker.common import display
from baker.environments import equirect
from baker.uvs.grid import texel_centres_uv
from baker.environments.irradiance import irradiance_map
from viewer import numpy_shading
from scenes import synthetic
from viewer.camera import Camera, default_camera
from viewer.headless import HeadlessViewer
from viewer.scene import white_environment
from viewer.view_data import SceneData, ViewSettings

pytestmark = pytest.mark.gl
SIZE = (96, 96)
CAMERA = Camera(eye=(0.8, 0.6, 2.8), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov_y=50.0,
                near=1.0, far=5.0)


def scene_data(env: np.ndarray | None = None, vm=None, mesh=None) -> SceneData:
    mesh = synthetic.wavy_sheet(32) if mesh is None else mesh
    vis, bent = synthetic.smooth_vm(64) if vm is None else vm
    if env is None:
        env, irr = white_environment()
    else:
        irr = irradiance_map(env)
    res = vis.shape[0]
    uv = texel_centres_uv(res)
    shaded = {"reference": np.dstack([0.2 + 0.5 * uv[..., 0], 0.3 + 0.2 * uv[..., 1], 0.4 * np.ones_like(vis)]),
              "shaded": np.dstack([0.6 * vis, 0.5 * vis, 0.3 + 0.1 * uv[..., 0]])}
    # vm-transfer: the clamped cosine's coefficients of B, scaled by V (smooth, not symmetric)
    from baker.common.sh import clamped_cosine_coefficients
    from baker.environments.shn import sh_project

    unit = bent / np.linalg.norm(bent, axis=-1, keepdims=True)
    transfer = (clamped_cosine_coefficients(unit) * (0.3 + 0.6 * vis[..., None])).astype(np.float32)
    return SceneData(vertices=np.asarray(mesh.vertices, np.float32), normals=np.asarray(mesh.vertex_normals, np.float32),
                     uv=np.asarray(mesh.visual.uv, np.float32), faces=np.asarray(mesh.faces, np.uint32),
                     vm=np.dstack([vis, bent]).astype(np.float32), environment=env, irradiance=irr,
                     shaded={k: v.astype(np.float32) for k, v in shaded.items()},
                     transfer=transfer, residual_sh=sh_project(env))


@pytest.fixture(scope="module")
def sky():
    return synthetic.sky(32)


@pytest.fixture(scope="module")
def gviewer(ctx, sky):
    v = HeadlessViewer(scene_data(sky), size=SIZE, gbuffer=True, ctx=ctx)
    yield v
    v.release()


def pixel_rays(camera: Camera, size) -> np.ndarray:
    """(H, W, 3) world directions through pixel centres, row 0 at the top."""
    w, h = size
    proj, view = camera.projection(w / h), camera.view()
    x = ((np.arange(w) + 0.5) / w) * 2 - 1
    y = 1 - ((np.arange(h) + 0.5) / h) * 2
    xx, yy = np.meshgrid(x, y)
    d_eye = np.stack([xx / proj[0, 0], yy / proj[1, 1], -np.ones_like(xx)], -1)
    return d_eye @ view[:3, :3]  # R^T d for each row vector


def model_frame(viewer: HeadlessViewer, settings: ViewSettings, rows, cols):
    """numpy radiance (n, 3) of settings.mode at the chosen pixels, from the G-buffer."""
    uv, normal = viewer.target.read_gbuffer()
    uv, normal = uv[rows, cols].astype(np.float64), normal[rows, cols].astype(np.float64)
    vm = viewer.scene.vm
    v = numpy_shading.bilinear_texture(vm[..., 0], uv)
    b = numpy_shading.bilinear_texture(vm[..., 1:4], uv)
    shaded = None
    if settings.mode in ("reference", "shaded"):
        shaded = numpy_shading.bilinear_texture(viewer.scene.shaded[settings.mode], uv)
    irradiance = viewer.scene.irradiance  # vm-lights without lights: residual = environment
    if settings.mode in numpy_shading.LIGHT_MODES and viewer.scene.residual_irradiance is not None:
        irradiance = viewer.scene.residual_irradiance
    transfer = None
    if settings.mode == "vm-transfer":      # the GPU filters the half floats it holds
        transfer = numpy_shading.bilinear_texture(viewer.scene.transfer.astype(np.float16), uv)
    return numpy_shading.shade(settings.mode, v, b, normal, irradiance.astype(np.float64),
                       math.radians(settings.env_rotation), settings.albedo, shaded,
                       lights=viewer.scene.lights, transfer=transfer, sh=viewer.scene.residual_sh)


def mesh_pixels(alpha: np.ndarray, n: int = 300, seed: int = 7):
    rows, cols = np.nonzero(alpha > 0.5)
    assert len(rows) > 2000, "the mesh should cover a good part of the frame"
    pick = np.random.default_rng(seed).choice(len(rows), size=min(n, len(rows)), replace=False)
    return rows[pick], cols[pick]


@pytest.mark.parametrize("mode", numpy_shading.MODES)
@pytest.mark.parametrize("rotation", [0.0, 137.0])
def test_modes_match_numpy(gviewer, mode, rotation, frame_artifacts):
    settings = ViewSettings(mode=mode, env_rotation=rotation, albedo=0.7, exposure=0.5, mipmaps=False)
    linear = gviewer.linear(CAMERA, settings)
    rows, cols = mesh_pixels(linear[..., 3])
    expected = model_frame(gviewer, settings, rows, cols)
    assert_frame_matches(gviewer, settings, linear, rows, cols, expected, frame_artifacts)


@pytest.mark.parametrize("tonemap", ["aces", "reinhard", "none"])
def test_background_is_the_rotated_environment(gviewer, sky, tonemap, frame_artifacts):
    settings = ViewSettings(mode="vm", env_rotation=63.0, exposure=-0.5, tonemap=tonemap)
    linear = gviewer.linear(CAMERA, settings)
    rows, cols = np.nonzero(linear[..., 3] == 0.0)
    assert len(rows) > 500
    at = (rows, cols, linear.shape[:2])
    d = pixel_rays(CAMERA, SIZE)[rows, cols]
    expected = equirect.sample_bilinear(sky.astype(np.float64),
                                        equirect.environment_lookup_direction(d, math.radians(63.0)))
    with frame_artifacts("background-linear", expected, linear[rows, cols, :3], at=at):
        np.testing.assert_allclose(linear[rows, cols, :3], expected, rtol=2e-3, atol=1e-3)
    gviewer.renderer.display(gviewer.target, settings)
    shown = gviewer.target.read_display()[rows, cols].astype(int)
    want = np.round(display.display(expected, settings.exposure, tonemap) * 255)
    with frame_artifacts(f"background-{tonemap}", want / 255, shown / 255, at=at, encoded=True):
        assert np.abs(shown - want).max() <= 2


def test_no_background_is_transparent_black(gviewer):
    linear = gviewer.linear(CAMERA, ViewSettings(background=False))
    off = linear[..., 3] == 0
    assert off.any() and (linear[off] == 0).all()
    assert set(np.unique(linear[..., 3])) <= {0.0, 1.0}


@pytest.fixture(scope="module")
def viewer(ctx, sky):
    v = HeadlessViewer(scene_data(sky), size=SIZE, ctx=ctx)
    yield v
    v.release()


def test_full_turn_returns_the_same_frame(viewer, frame_artifacts):
    a = viewer.image(CAMERA, ViewSettings(env_rotation=25.0))
    b = viewer.image(CAMERA, ViewSettings(env_rotation=25.0 + 360.0))
    with frame_artifacts("turned-360", a / 255, b / 255, encoded=True):
        assert np.abs(a.astype(int) - b.astype(int)).max() <= 1
    c = viewer.image(CAMERA, ViewSettings(env_rotation=25.0 + 90.0))
    assert np.abs(a.astype(int) - c.astype(int)).max() > 10  # rotation does change the frame


def test_quarter_turn_equals_rotated_environment(ctx, viewer, sky, frame_artifacts):
    # L_rot(d) = L(R_y(-90°) d); R_y(-α) moves φ to φ + α, so column i of the rotated map is
    # column i + W/4 of the original: np.roll(L, -W/4, axis=1).
    rolled = np.roll(sky, -sky.shape[1] // 4, axis=1)
    other = HeadlessViewer(scene_data(rolled), size=SIZE, ctx=ctx)
    try:
        for mode in ("vm", "no-occlusion"):
            a = viewer.linear(CAMERA, ViewSettings(mode=mode, env_rotation=90.0))
            b = other.linear(CAMERA, ViewSettings(mode=mode, env_rotation=0.0))
            with frame_artifacts(f"{mode}-turned-90", b, a):
                np.testing.assert_allclose(a, b, rtol=2e-3, atol=2e-4)
    finally:
        other.release()


def test_ao_equals_vm_under_white(ctx, frame_artifacts):
    white = HeadlessViewer(scene_data(None), size=SIZE, ctx=ctx)
    try:
        for albedo in (0.5, 1.0):
            vm = white.linear(CAMERA, ViewSettings(mode="vm", albedo=albedo, env_rotation=40.0))
            ao = white.linear(CAMERA, ViewSettings(mode="ao", albedo=albedo))
            assert (vm[..., 3] > 0.5).sum() > 2000
            with frame_artifacts(f"ao-vm-{albedo:g}", ao, vm):
                np.testing.assert_allclose(vm, ao, rtol=1e-5, atol=1e-6)
    finally:
        white.release()


def test_msaa_frame_matches_single_sample_inside(ctx, sky, frame_artifacts):
    v = HeadlessViewer(scene_data(sky), size=SIZE, samples=4, ctx=ctx)
    try:
        ms = v.linear(CAMERA, ViewSettings(mipmaps=False))
    finally:
        v.release()
    single = HeadlessViewer(scene_data(sky), size=SIZE, ctx=ctx)
    try:
        one = single.linear(CAMERA, ViewSettings(mipmaps=False))
    finally:
        single.release()
    edge = (ms[..., 3] > 0) & (ms[..., 3] < 1)
    assert edge.sum() > 20  # silhouette pixels are blended
    inside = (ms[..., 3] == 1) & (one[..., 3] == 1)
    with frame_artifacts("msaa", np.where(inside[..., None], one, 0), np.where(inside[..., None], ms, 0)):
        np.testing.assert_allclose(ms[inside], one[inside], rtol=0.02, atol=0.01)


# -- mipmaps -----------------------------------------------------------------------------------
def facing_quad(split: bool = False):
    """A unit square facing +Z; split=True: two charts (left/right halves) apart in UV."""
    import trimesh

    if not split:
        v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
        uv = (v[:, :2] + 1) / 2
        f = [[0, 1, 2], [0, 2, 3]]
    else:  # left half -> u in [0.04, 0.46], right half -> u in [0.54, 0.96]; seam at x = 0
        v = np.array([[-1, -1, 0], [0, -1, 0], [0, 1, 0], [-1, 1, 0],
                      [0, -1, 0], [1, -1, 0], [1, 1, 0], [0, 1, 0]], float)
        uv = np.array([[0.04, 0.04], [0.46, 0.04], [0.46, 0.96], [0.04, 0.96],
                       [0.54, 0.04], [0.96, 0.04], [0.96, 0.96], [0.54, 0.96]])
        f = [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]]
    mesh = trimesh.Trimesh(vertices=v, faces=f, process=False, visual=trimesh.visual.TextureVisuals(uv=uv))
    mesh.vertex_normals
    return mesh


FRONT = Camera(eye=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0), fov_y=40.0, near=1.0, far=5.0)


def box_down(img: np.ndarray, f: int) -> np.ndarray:
    h, w = img.shape[:2]
    return img.reshape(h // f, f, w // f, f, -1).mean(axis=(1, 3))


def test_mipmaps_remove_aliasing_of_a_minified_checkerboard(ctx, frame_artifacts):
    r = 256
    checker = ((np.arange(r)[:, None] + np.arange(r)[None, :]) % 2).astype(np.float32)
    bent = np.zeros((r, r, 3), np.float32)
    bent[..., 2] = 1.0
    data = scene_data(None, vm=(checker, bent), mesh=facing_quad())
    settings = ViewSettings(mode="ao", albedo=1.0, background=False)
    small = HeadlessViewer(data, size=(48, 48), ctx=ctx)
    big = HeadlessViewer(data, size=(48 * 8, 48 * 8), ctx=ctx)
    try:
        mip = small.linear(FRONT, settings)
        raw = small.linear(FRONT, settings.but(mipmaps=False))
        ref = box_down(big.linear(FRONT, settings.but(mipmaps=False)), 8)  # supersampled
    finally:
        small.release()
        big.release()
    inside = (ref[..., 3] > 0.999) & (mip[..., 3] == 1)
    assert inside.sum() > 400
    err_mip = np.abs(mip[..., 0] - ref[..., 0])[inside]
    err_raw = np.abs(raw[..., 0] - ref[..., 0])[inside]
    assert np.abs(ref[..., 0][inside] - 0.5).max() < 0.05   # the reference is the average, 1/2
    with frame_artifacts("mipmaps", ref, mip):
        assert err_mip.max() < 0.06
    with frame_artifacts("no-mipmaps", ref, raw):
        assert err_raw.mean() > 5 * err_mip.mean()           # without mipmaps: aliasing


def test_no_background_bleeding_at_chart_seams(ctx):
    from baker.texels.filtering import pull_push_fill

    r = 128
    uv = texel_centres_uv(r)
    u = uv[..., 0]
    valid = ((u > 0.04) & (u < 0.46)) | ((u > 0.54) & (u < 0.96))
    valid &= (uv[..., 1] > 0.04) & (uv[..., 1] < 0.96)
    vis = np.where(valid, 1.0, 0.0).astype(np.float32)  # chart texels 1, background 0
    bent = np.zeros((r, r, 3), np.float32)
    bent[..., 2] = 1.0
    filled = pull_push_fill(vis[..., None], valid)[..., 0].astype(np.float32)
    settings = ViewSettings(mode="ao", albedo=1.0, background=False)
    results = {}
    for name, v in (("filled", filled), ("unfilled", vis)):
        viewer = HeadlessViewer(scene_data(None, vm=(v, bent), mesh=facing_quad(split=True)),
                                size=(32, 32), ctx=ctx)
        try:
            results[name] = viewer.linear(FRONT, settings)
        finally:
            viewer.release()
    on = results["filled"][..., 3] == 1
    assert on.sum() > 200
    assert results["filled"][..., 0][on].min() > 0.98         # the seam and border stay lit
    assert results["unfilled"][..., 0][on].min() < 0.9        # the test sees bleeding when present


def test_default_camera_frames_the_mesh(ctx, sky):
    data = scene_data(sky)
    v = HeadlessViewer(data, size=(64, 48), ctx=ctx)
    try:
        cam = default_camera(data.vertices)
        alpha = v.linear(cam, ViewSettings())[..., 3]
    finally:
        v.release()
    rows, cols = np.nonzero(alpha)
    assert alpha.mean() > 0.15
    assert rows.min() > 0 and cols.min() > 0 and rows.max() < 47 and cols.max() < 63  # all inside
