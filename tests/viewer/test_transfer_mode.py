"""The vm-transfer mode: the bundle's shadowed SH transfer (seven RGBA16F layers) against the
residual's rotated SH coefficients (a uniform array), plus vm-lights' shadowed lights.

On the wavy sheet under two lights it cannot shadow, the frame equals the numpy twin
(viewer.numpy_shading.shade: the transfer bilinearly filtered as the GPU does, half floats);
on a baked floor and wall it equals the baker's texture-space vm-transfer map shown through the
shaded mode (Σ_k T_k L_k is linear, so filtering the transfer or the product is one thing);
a bundle without transfer.exr is one line.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from baker.common.errors import UserError
from baker.common.images import write_exr
from baker.common.sh import clamped_cosine_coefficients
from baker.environments.irradiance import irradiance_map
from baker.environments.shn import sh_project
from scenes import synthetic
from viewer import numpy_shading
from viewer.camera import Camera
from viewer.headless import HeadlessViewer
from viewer.transfer_maps import packed_layers, rotated_coefficients
from viewer.view_data import SceneData, ViewSettings

pytestmark = pytest.mark.gl
ALBEDO = 0.7
SHEET_CAMERA = Camera(eye=(0.8, 0.6, 2.8), target=(0.0, 0.0, 0.0), fov_y=50.0, near=1.0, far=5.0)


def smooth_transfer(resolution: int = 48) -> np.ndarray:
    """(R, R, 25) float32, row 0 at the top: the clamped cosine's coefficients of a smoothly
    turning direction, scaled by a smooth V in [0.3, 0.9]: not symmetric in u or v."""
    vis, bent = synthetic.smooth_vm(resolution)
    t = clamped_cosine_coefficients(bent / np.linalg.norm(bent, axis=-1, keepdims=True))
    return (t * (0.3 + 0.6 * vis[..., None])).astype(np.float32)


def test_packing_and_coefficients():
    t = np.arange(2 * 2 * 25, dtype=np.float32).reshape(2, 2, 25)
    layers = packed_layers(t)
    assert layers.shape == (7, 2, 2, 4) and layers.dtype == np.float16
    np.testing.assert_array_equal(layers[0, 0, 0], t[1, 0, :4])          # flipped: t = v
    np.testing.assert_array_equal(layers[6, 1, 1], [t[0, 1, 24], 0, 0, 0])
    c = rotated_coefficients(np.ones((25, 3)), 0.0)
    assert c.shape == (28, 3) and not c[25:].any()


@pytest.mark.parametrize("rotation", [0.0, 137.0])
def test_frame_matches_the_numpy_twin(ctx, rotation, frame_artifacts):
    dirs = [(0.3, 0.2, 0.93), (-0.35, 0.25, 0.9)]
    env, _, lights = synthetic.sun_sky(dirs, [(3.0, 2.5, 2.0), (0.5, 0.8, 1.5)], radius_deg=2.0)
    residual = synthetic.sky(32)
    mesh = synthetic.wavy_sheet(32)
    transfer = smooth_transfer()
    vis, bent = synthetic.smooth_vm(48)
    data = SceneData(vertices=np.asarray(mesh.vertices, np.float32),
                     normals=np.asarray(mesh.vertex_normals, np.float32),
                     uv=np.asarray(mesh.visual.uv, np.float32), faces=np.asarray(mesh.faces, np.uint32),
                     vm=np.dstack([vis, bent]).astype(np.float32), environment=env,
                     irradiance=irradiance_map(env), lights=lights,
                     residual_irradiance=irradiance_map(residual), transfer=transfer,
                     residual_sh=sh_project(residual))
    viewer = HeadlessViewer(data, size=(96, 96), gbuffer=True, ctx=ctx)
    try:
        settings = ViewSettings(mode="vm-transfer", env_rotation=rotation, albedo=ALBEDO,
                                exposure=0.5, mipmaps=False)
        linear = viewer.linear(SHEET_CAMERA, settings)
        rows, cols = np.nonzero(linear[..., 3] > 0.5)
        assert len(rows) > 2000
        uv, normal = viewer.target.read_gbuffer()
        uv, normal = uv[rows, cols].astype(np.float64), normal[rows, cols].astype(np.float64)
        t = numpy_shading.bilinear_texture(transfer.astype(np.float16).astype(np.float64), uv)
        expected = numpy_shading.shade("vm-transfer", None, np.zeros_like(normal), normal, None,
                                       math.radians(rotation), ALBEDO, lights=lights,
                                       light_visibility=np.ones((len(rows), 2)), transfer=t,
                                       sh=data.residual_sh)
        with frame_artifacts(f"transfer-sheet-{rotation:g}", expected, linear[rows, cols, :3],
                             at=(rows, cols, linear.shape[:2])):
            np.testing.assert_allclose(linear[rows, cols, :3], expected, rtol=3e-3, atol=1e-3)
        vm_lights = viewer.linear(SHEET_CAMERA, settings.but(mode="vm-lights"))
        assert not np.allclose(vm_lights[rows, cols, :3], linear[rows, cols, :3], rtol=0.02)
    finally:
        viewer.release()


@pytest.fixture(scope="module")
def floor_wall(tmp_path_factory):
    from baker.pipeline.bake import bake_file
    from scenes.library import scene_path

    folder = tmp_path_factory.mktemp("transfer-view")
    env = synthetic.sky(32)
    write_exr(folder / "sky.exr", env, ("R", "G", "B"))
    with_t = bake_file(scene_path("floor-wall"), folder / "t.vm", resolution=48, rays=64,
                       transfer=True, quiet=True)
    plain = bake_file(scene_path("floor-wall"), folder / "p.vm", resolution=48, rays=16, quiet=True)
    return folder / "sky.exr", with_t, plain


def test_frame_matches_the_texture_space_map(ctx, floor_wall, frame_artifacts):
    from baker.bundle.read import read_bundle
    from baker.environments.lights import split_environment
    from baker.shading.shade import shade_vm_transfer
    from viewer.camera import default_camera
    from viewer.scene import load_scene

    env_path, bundle_path, _ = floor_wall
    scene = load_scene(bundle_path, env_path, mode="vm-transfer")
    bundle = read_bundle(bundle_path)
    split = split_environment(scene.data.environment, numpy_shading.MAX_SHADOWED_LIGHTS)
    assert not split.lights and not scene.data.lights       # a soft sky: the transfer alone
    alpha = 40.0
    texture_space = shade_vm_transfer(bundle, sh_project(split.residual), [], math.radians(alpha), ALBEDO)
    scene.data.shaded["shaded"] = texture_space
    viewer = HeadlessViewer(scene.data, size=(96, 96), ctx=ctx)
    try:
        camera = default_camera(scene.data.vertices, fov_y=35.0)
        settings = ViewSettings(mode="vm-transfer", env_rotation=alpha, albedo=ALBEDO, mipmaps=False,
                                background=False)
        got = viewer.linear(camera, settings)
        want = viewer.linear(camera, settings.but(mode="shaded"))
        on = got[..., 3] > 0.5
        assert on.sum() > 800
        with frame_artifacts("transfer-floor-wall", want[on][:, :3], got[on][:, :3]):
            np.testing.assert_allclose(got[on][:, :3], want[on][:, :3], rtol=2e-3, atol=2e-4)
    finally:
        viewer.release()


def test_a_bundle_without_transfer_is_one_line(ctx, floor_wall):
    from viewer.camera import default_camera
    from viewer.scene import load_scene

    env_path, _, plain = floor_wall
    scene = load_scene(plain, env_path)
    viewer = HeadlessViewer(scene.data, size=(32, 32), ctx=ctx)
    try:
        with pytest.raises(UserError, match="--transfer"):
            viewer.linear(default_camera(scene.data.vertices), ViewSettings(mode="vm-transfer"))
    finally:
        viewer.release()
