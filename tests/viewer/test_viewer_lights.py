"""The vm-lights mode: the VM on the residual plus compact lights shadowed by shadow maps.

On a sphere over a plane under one small sun (viewer.synthetic.sun_sky: a dim constant sky and
a bright disc, split by hand into the disc's Light and the residual sky), the plane's shadow of
the sphere is known exactly: a plane point p is in the umbra where the line p + t·l passes within
the radius (less the penumbra) of the sphere's centre.  There the frame is darker than `vm`
and equals the numpy twin with visibility 0; far outside it equals the twin with visibility 1;
the disc's centroid is the projection of the sphere's centre along R_y(α)·l, so it moves as
the environment turns.  On the wavy sheet under lights it cannot shadow, the whole frame equals
the twin (one, two and four lights).  A wall standing on a plane checks the bias: the shadow
starts at the wall's foot (no peter-panning) and the sunny side is fully lit (no acne).  A
failing comparison leaves its images behind (conftest's `frame_artifacts`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from baker.environments.irradiance import irradiance_map
from scenes import synthetic
from viewer import numpy_shading
from viewer.camera import Camera
from viewer.headless import HeadlessViewer
from viewer.view_data import SceneData, ViewSettings

pytestmark = pytest.mark.gl
RADIUS, CENTRE = 0.5, np.array([0.0, 1.0, 0.0])         # scenes.analytic.sphere_over_plane's
SUN = np.array([0.45, 0.8, 0.25]) / np.linalg.norm([0.45, 0.8, 0.25])
ALBEDO = 0.7
TOP = Camera(eye=(0.0, 6.0, 0.01), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=50.0,
             near=2.0, far=8.0)
SIZE = (160, 160)


def uniform_vm(resolution: int = 32) -> np.ndarray:
    """V = 1, B = 0: the shaders (and the twin) then take B = N."""
    vm = np.zeros((resolution, resolution, 4), np.float32)
    vm[..., 0] = 1.0
    return vm


def scene_of(mesh, env, residual, lights, vm=None) -> SceneData:
    return SceneData(vertices=np.asarray(mesh.vertices, np.float32),
                     normals=np.asarray(mesh.vertex_normals, np.float32),
                     uv=np.asarray(mesh.visual.uv, np.float32), faces=np.asarray(mesh.faces, np.uint32),
                     vm=uniform_vm() if vm is None else vm, environment=env, irradiance=irradiance_map(env),
                     lights=lights, residual_irradiance=irradiance_map(residual))


@pytest.fixture(scope="module")
def sun_viewer(ctx):
    from scenes.analytic import sphere_over_plane

    env, residual, lights = synthetic.sun_sky([SUN], [(6.0, 5.5, 5.0)], radius_deg=0.5)
    v = HeadlessViewer(scene_of(sphere_over_plane(RADIUS, CENTRE[1]), env, residual, lights),
                       size=SIZE, gbuffer=True, ctx=ctx)
    yield v
    v.release()


def world_points(viewer: HeadlessViewer, camera: Camera) -> np.ndarray:
    """(H, W, 3) world positions of the frame's pixel centres, from its depth buffer."""
    w, h = viewer.target.size
    depth = viewer.target.read_depth().astype(np.float64)
    x = (np.arange(w) + 0.5) / w * 2 - 1
    y = 1 - (np.arange(h) + 0.5) / h * 2
    xx, yy = np.meshgrid(x, y)
    clip = np.stack([xx, yy, 2 * depth - 1, np.ones_like(xx)], -1)
    inv = np.linalg.inv(camera.projection(w / h) @ camera.view())
    p = clip @ inv.T
    return p[..., :3] / p[..., 3:4]


def twin(viewer, settings, rows, cols, visibility):
    """numpy_shading's vm-lights at the pixels, the lights' visibility given."""
    uv, normal = viewer.target.read_gbuffer()
    uv, normal = uv[rows, cols].astype(np.float64), normal[rows, cols].astype(np.float64)
    vm = viewer.scene.vm
    v = numpy_shading.bilinear_texture(vm[..., 0], uv)
    b = numpy_shading.bilinear_texture(vm[..., 1:4], uv)
    return numpy_shading.shade(settings.mode, v, b, normal, viewer.scene.residual_irradiance.astype(np.float64),
                               math.radians(settings.env_rotation), settings.albedo,
                               lights=viewer.scene.lights, light_visibility=visibility)


def shadow_distance(points: np.ndarray, light_dir: np.ndarray) -> np.ndarray:
    """Distance of the sphere's centre from the line p + t·l (t > 0 only: toward the light)."""
    rel = CENTRE - points
    t = rel @ light_dir
    closest = np.linalg.norm(rel - t[..., None] * light_dir, axis=-1)
    return np.where(t > 0, closest, np.inf)


def frames(viewer, settings):
    lights = viewer.linear(TOP, settings)
    points = world_points(viewer, TOP)
    vm = viewer.linear(TOP, settings.but(mode="vm"))
    viewer.linear(TOP, settings)  # the G-buffer of the vm-lights frame again
    return lights, vm, points


@pytest.mark.parametrize("rotation", [0.0, 130.0])
def test_sun_shadow_of_a_sphere_on_a_plane(sun_viewer, rotation, frame_artifacts):
    settings = ViewSettings(mode="vm-lights", env_rotation=rotation, albedo=ALBEDO, background=False)
    lit, vm, points = frames(sun_viewer, settings)
    light = sun_viewer.scene.lights[0].world_direction(math.radians(rotation))
    on_plane = (lit[..., 3] > 0.5) & (np.abs(points[..., 1]) < 1e-3)
    dist = shadow_distance(points, light)
    umbra = on_plane & (dist < 0.8 * RADIUS)
    far = on_plane & (dist > 1.3 * RADIUS)
    assert umbra.sum() > 150 and far.sum() > 3000
    # in the umbra: darker than vm, and the twin with the light hidden
    rows, cols = np.nonzero(umbra)
    at = (rows, cols, lit.shape[:2])
    hidden = twin(sun_viewer, settings, rows, cols, np.zeros((len(rows), 1)))
    with frame_artifacts(f"umbra-{rotation:g}", hidden, lit[rows, cols, :3], at=at):
        np.testing.assert_allclose(lit[rows, cols, :3], hidden, rtol=5e-3, atol=1e-4)
    sun_term = ALBEDO / np.pi * np.asarray(sun_viewer.scene.lights[0].power) * light[1]
    assert (vm[rows, cols, :3] - lit[rows, cols, :3] > 0.9 * sun_term).all()
    # far outside: the shadow factor is 1 (no acne on the plane)
    rows, cols = np.nonzero(far)
    at = (rows, cols, lit.shape[:2])
    seen = twin(sun_viewer, settings, rows, cols, np.ones((len(rows), 1)))
    with frame_artifacts(f"lit-{rotation:g}", seen, lit[rows, cols, :3], at=at):
        np.testing.assert_allclose(lit[rows, cols, :3], seen, rtol=3e-3, atol=1e-4)
    # and the lit side of the sphere too (self-shadowing acne would show here)
    normal = sun_viewer.target.read_gbuffer()[1]
    sphere_lit = (lit[..., 3] > 0.5) & (points[..., 1] > 0.6) & ((normal @ light) > 0.3)
    rows, cols = np.nonzero(sphere_lit)
    assert len(rows) > 100
    seen = twin(sun_viewer, settings, rows, cols, np.ones((len(rows), 1)))
    with frame_artifacts(f"sphere-lit-{rotation:g}", seen, lit[rows, cols, :3], at=(rows, cols, lit.shape[:2])):
        np.testing.assert_allclose(lit[rows, cols, :3], seen, rtol=3e-3, atol=1e-4)


def shadow_centroids(viewer, settings, light_dir):
    """(measured, exact) centroids of the shadow on the visible plane: the pixels whose shadow
    factor (from the frame and the twin at visibility 0 and 1) is below ½, and those whose line
    toward the light passes within the sphere's radius."""
    lit, _, points = frames(viewer, settings)
    on_plane = (lit[..., 3] > 0.5) & (np.abs(points[..., 1]) < 1e-3)
    rows, cols = np.nonzero(on_plane)
    seen = twin(viewer, settings, rows, cols, np.ones((len(rows), 1)))
    hidden = twin(viewer, settings, rows, cols, np.zeros((len(rows), 1)))
    factor = (lit[rows, cols, 0] - hidden[:, 0]) / (seen[:, 0] - hidden[:, 0])
    p = points[rows, cols]
    shadow, exact = factor < 0.5, shadow_distance(p, light_dir) < RADIUS
    assert shadow.sum() > 150 and exact.sum() > 150
    return p[shadow].mean(axis=0), p[exact].mean(axis=0)


def test_turning_the_environment_moves_the_shadow(sun_viewer):
    centres = []
    for rotation in (0.0, 75.0, 200.0):
        settings = ViewSettings(mode="vm-lights", env_rotation=rotation, albedo=ALBEDO, background=False)
        light = sun_viewer.scene.lights[0].world_direction(math.radians(rotation))
        got, expected = shadow_centroids(sun_viewer, settings, light)
        # a pixel is 0.035 units here, a shadow-map texel 0.004
        np.testing.assert_allclose(got[[0, 2]], expected[[0, 2]], atol=0.02)
        centres.append(got)
    # the shadow went round the sphere's foot (the projection of its centre turns by α)
    ground = CENTRE - CENTRE[1] / SUN[1] * SUN
    for rotation, got in zip((0.0, 75.0, 200.0), centres):
        turn = math.atan2(got[0], got[2]) - math.atan2(ground[0], ground[2])
        assert abs(math.remainder(turn - math.radians(rotation), 2 * math.pi)) < math.radians(8)
    shadows = sun_viewer.renderer.shadows
    before = shadows.renders
    settings = ViewSettings(mode="vm-lights", env_rotation=200.0, albedo=ALBEDO)
    sun_viewer.linear(TOP, settings)
    sun_viewer.linear(Camera(eye=(2.0, 4.0, 3.0), target=(0.0, 0.5, 0.0)), settings)
    assert shadows.renders == before                   # the camera moves: nothing rebuilt
    sun_viewer.linear(TOP, settings.but(env_rotation=200.0 + 360.0))
    assert shadows.renders == before                   # the same rotation
    sun_viewer.linear(TOP, settings.but(env_rotation=201.0))
    assert shadows.renders == before + 1               # the environment turned: rebuilt once


SHEET_CAMERA = Camera(eye=(0.8, 0.6, 2.8), target=(0.0, 0.0, 0.0), fov_y=50.0, near=1.0, far=5.0)


@pytest.mark.parametrize("rotation", [0.0, 137.0])
def test_unshadowed_frame_matches_the_numpy_twin(ctx, rotation, frame_artifacts):
    """The wavy sheet (slopes ≤ 27°) under two lights ≥ 60° above its base plane cannot shadow
    itself: every pixel is lit, and the frame is the twin with visibility 1 (at 137° the lights
    are behind the sheet: N·l ≤ 0, the residual alone)."""
    dirs = [(0.3, 0.2, 0.93), (-0.35, 0.25, 0.9)]
    env, _, lights = synthetic.sun_sky(dirs, [(3.0, 2.5, 2.0), (0.5, 0.8, 1.5)], radius_deg=2.0)
    residual = synthetic.sky(32)
    vis, bent = synthetic.smooth_vm(64)
    data = scene_of(synthetic.wavy_sheet(32), env, residual, lights, vm=np.dstack([vis, bent]))
    viewer = HeadlessViewer(data, size=(96, 96), gbuffer=True, ctx=ctx)
    try:
        settings = ViewSettings(mode="vm-lights", env_rotation=rotation, albedo=ALBEDO, exposure=0.5,
                                mipmaps=False)
        linear = viewer.linear(SHEET_CAMERA, settings)
        rows, cols = np.nonzero(linear[..., 3] > 0.5)
        assert len(rows) > 2000
        expected = twin(viewer, settings, rows, cols, np.ones((len(rows), 2)))
        with frame_artifacts(f"sheet-{rotation:g}", expected, linear[rows, cols, :3],
                             at=(rows, cols, linear.shape[:2])):
            np.testing.assert_allclose(linear[rows, cols, :3], expected, rtol=3e-3, atol=1e-3)
        if rotation == 0.0:  # the lights do light it: vm-lights is not just the residual
            base = twin(viewer, settings, rows, cols, np.zeros((len(rows), 2)))
            assert (expected - base).mean() > 0.2 * expected.mean()
    finally:
        viewer.release()


def test_four_lights_and_no_lights(ctx, frame_artifacts):
    """Four lights fill a 2 × 2 atlas; the twin agrees on the unshadowed sheet.  Without lights
    (and no residual: residual = the environment) vm-lights is vm."""
    dirs = [(0.3, 0.2, 0.93), (-0.35, 0.25, 0.9), (0.1, -0.3, 0.95), (-0.2, -0.2, 0.96)]
    powers = [(1.0, 0.5, 0.2), (0.2, 0.5, 1.0), (0.6, 0.6, 0.6), (0.3, 0.9, 0.3)]
    env, residual, lights = synthetic.sun_sky(dirs, powers, radius_deg=5.0)
    vis, bent = synthetic.smooth_vm(64)
    data = scene_of(synthetic.wavy_sheet(32), env, residual, lights, vm=np.dstack([vis, bent]))
    viewer = HeadlessViewer(data, size=(96, 96), gbuffer=True, ctx=ctx)
    try:
        settings = ViewSettings(mode="vm-lights", albedo=ALBEDO, mipmaps=False)
        linear = viewer.linear(SHEET_CAMERA, settings)
        assert viewer.renderer.shadows.size == (2 * viewer.renderer.shadows.tile,) * 2
        rows, cols = np.nonzero(linear[..., 3] > 0.5)
        expected = twin(viewer, settings, rows, cols, np.ones((len(rows), 4)))
        with frame_artifacts("four-lights", expected, linear[rows, cols, :3], at=(rows, cols, linear.shape[:2])):
            np.testing.assert_allclose(linear[rows, cols, :3], expected, rtol=3e-3, atol=1e-3)
    finally:
        viewer.release()
    data = SceneData(vertices=data.vertices, normals=data.normals, uv=data.uv, faces=data.faces, vm=data.vm,
                     environment=env, irradiance=data.irradiance)
    viewer = HeadlessViewer(data, size=(96, 96), ctx=ctx)
    try:
        a = viewer.linear(SHEET_CAMERA, ViewSettings(mode="vm-lights", env_rotation=30.0))
        b = viewer.linear(SHEET_CAMERA, ViewSettings(mode="vm", env_rotation=30.0))
        assert viewer.renderer.shadows is None
        with frame_artifacts("no-lights", b, a):
            np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)
    finally:
        viewer.release()


def test_numpy_twin_of_vm_lights():
    from baker.environments.lights import Light

    rng = np.random.default_rng(2)
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    v, b = rng.random(50), n + 0.1 * rng.normal(size=(50, 3))
    irr = irradiance_map(synthetic.sky(16))
    light = Light(direction=(0.0, 0.6, 0.8), power=(2.0, 1.0, 0.5), angular_radius=0.01, fraction=0.5)
    alpha = 0.7
    base = numpy_shading.shade("vm", v, b, n, irr, alpha, ALBEDO)
    assert np.allclose(numpy_shading.shade("vm-lights", v, b, n, irr, alpha, ALBEDO), base)
    vis = rng.random((50, 1))
    got = numpy_shading.shade("vm-lights", v, b, n, irr, alpha, ALBEDO, lights=[light], light_visibility=vis)
    l_world = light.world_direction(alpha)
    want = base + ALBEDO / np.pi * np.maximum(n @ l_world, 0)[:, None] * vis * np.array(light.power)
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_load_scene_prepares_lights_only_for_vm_lights(ctx, tmp_path):
    """load_scene splits the environment (baker.environments.lights) for vm-lights, and otherwise leaves the
    split to the first vm-lights frame; the white environment has no light and E_res = π."""
    from baker.common.images import write_exr
    from viewer import scene as scenes

    bundle = synthetic.write_synthetic_bundle(tmp_path / "b", resolution=16)
    white = scenes.load_scene(bundle, mode="vm-lights")
    assert white.data.lights == [] and white.data.split is None
    np.testing.assert_allclose(white.data.residual_irradiance, np.pi, rtol=1e-6)
    env, residual, _ = synthetic.sun_sky([SUN], [(6.0, 5.5, 5.0)], radius_deg=0.5)
    write_exr(tmp_path / "sun.exr", env)
    eager = scenes.load_scene(bundle, tmp_path / "sun.exr", mode="vm-lights")
    (light,) = eager.data.lights
    assert np.degrees(np.arccos(np.dot(light.direction, SUN))) < 2.0 and light.fraction > 0.5
    np.testing.assert_allclose(eager.data.residual_irradiance, irradiance_map(residual), rtol=0.05, atol=0.02)
    lazy = scenes.load_scene(bundle, tmp_path / "sun.exr")
    assert lazy.data.lights == [] and lazy.data.residual_irradiance is None and lazy.data.split is not None
    viewer = HeadlessViewer(lazy.data, size=(32, 32), ctx=ctx)
    try:
        viewer.linear(SHEET_CAMERA, ViewSettings(mode="vm"))
        assert lazy.data.split is not None                      # other modes never split
        viewer.linear(SHEET_CAMERA, ViewSettings(mode="vm-lights"))
        assert lazy.data.split is None and len(lazy.data.lights) == 1
        assert viewer.renderer.shadows is not None
    finally:
        viewer.release()


def wall_on_plane():
    """A 6 × 6 plane y = 0 and standing on it a unit square wall x = 0.5 (one sheet, like the
    face mask: the shadow map holds the wall itself, so a bias shows as light under its foot)."""
    import trimesh

    vertices = np.array([[-3, 0, -3], [3, 0, -3], [3, 0, 3], [-3, 0, 3],
                         [0.5, 0, -0.5], [0.5, 0, 0.5], [0.5, 1, 0.5], [0.5, 1, -0.5]], float)
    faces = [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7]]
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False,
                           visual=trimesh.visual.TextureVisuals(uv=np.full((8, 2), 0.5)))
    mesh.vertex_normals
    return mesh


def test_contact_shadow_starts_at_the_contact_line(ctx, frame_artifacts):
    """No peter-panning: the plane is in shadow right beside the wall's foot on the side away
    from the sun (from the second pixel, 0.005 units or 1.4 shadow-map texels, on; the first one
    is the filter's half-lit edge), and lit on the sunny
    side of the foot (no acne) and beyond the shadow's far end."""
    light_dir = np.array([-0.5, 1.0, 0.0]) / np.linalg.norm([-0.5, 1.0, 0.0])
    env, residual, lights = synthetic.sun_sky([light_dir], [(5.0, 5.0, 5.0)], radius_deg=0.5)
    viewer = HeadlessViewer(scene_of(wall_on_plane(), env, residual, lights), size=(320, 320), gbuffer=True, ctx=ctx)
    camera = Camera(eye=(0.5, 3.0, 0.0), target=(0.5, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=30.0, near=1.0, far=4.0)
    try:
        settings = ViewSettings(mode="vm-lights", albedo=ALBEDO, background=False)
        lit = viewer.linear(camera, settings)
        points = world_points(viewer, camera)
        up = np.abs(viewer.target.read_gbuffer()[1][..., 1]) > 0.99       # the plane, not the wall
        rows, cols = np.nonzero((lit[..., 3] > 0.5) & up & (np.abs(points[..., 1]) < 1e-3) & (np.abs(points[..., 2]) < 0.3))
        seen = twin(viewer, settings, rows, cols, np.ones((len(rows), 1)))
        hidden = twin(viewer, settings, rows, cols, np.zeros((len(rows), 1)))
        factor = (lit[rows, cols, 0] - hidden[:, 0]) / (seen[:, 0] - hidden[:, 0])
        x = points[rows, cols, 0]
        # the filter's smallest kernel (a texel, 0.0035 units) softens the edge at the foot itself
        foot, contact = (x > 0.5) & (x < 0.505), (x > 0.505) & (x < 0.52)
        beyond, sunny = (x > 1.08) & (x < 1.3), (x > 0.38) & (x < 0.5)
        assert contact.sum() > 20 and beyond.sum() > 500 and sunny.sum() > 300
        image = np.zeros(lit.shape[:2])
        image[rows, cols] = factor
        with frame_artifacts("contact-shadow-factor", np.where(lit[..., 3] > 0, 0.5, 0), image):
            assert factor[contact].max() < 0.05 and factor[foot].mean() < 0.7
            assert factor[(x > 0.52) & (x < 0.98)].max() < 0.05    # the whole shadow, no light leaking
            assert factor[beyond].min() > 0.999 and factor[sunny].min() > 0.999
    finally:
        viewer.release()


def test_light_frames_hold_the_mesh_inside_their_tiles():
    """Every vertex lands inside its tile, the kernel's margin free, at depth in (0, 1), depth
    growing away from the light; the atlas layouts are 1 × 1, 2 × 1 and 2 × 2."""
    from viewer.shadows import MARGIN_TEXELS, LightFrame, atlas_layout, hull_points

    points = hull_points(synthetic.wavy_sheet(16).vertices)
    tile = 256
    for count in (1, 2, 3, 4):
        size, origins = atlas_layout(count, tile)
        assert size == ((1 if count == 1 else 2) * tile, (1 if count <= 2 else 2) * tile)
        for k, origin in enumerate(origins[:count]):
            d = np.array([0.3, 0.8 - 0.3 * k, 0.5])
            frame = LightFrame.fit(d / np.linalg.norm(d), points, math.tan(0.05), tile, size, origin)
            q = np.c_[points, np.ones(len(points))] @ frame.lookup.T
            s0, t0 = origin[0] / size[0], origin[1] / size[1]
            margin = (MARGIN_TEXELS - 1) / np.array(size)
            assert (q[:, 0] > s0 + margin[0]).all() and (q[:, 0] < s0 + tile / size[0] - margin[0]).all()
            assert (q[:, 1] > t0 + margin[1]).all() and (q[:, 1] < t0 + tile / size[1] - margin[1]).all()
            assert (q[:, 2] > 0).all() and (q[:, 2] < 1).all()
            toward = points @ frame.direction
            assert np.corrcoef(toward, q[:, 2])[0, 1] < -0.999   # nearer the light: smaller depth
            np.testing.assert_allclose(frame.penumbra_scale, 0.05 * frame.depth_world / frame.texel_world, rtol=1e-3)


# --- the frame against the baker's texture-space map -------------------------------------------

@pytest.fixture(scope="module")
def mask_under_sun(ctx, tmp_path_factory):
    """The face mask baked cosine-weighted, under the procedural clear sky (one sun: 78 % of the
    power), its vm-lights map made in texture space by the baker (ray-traced shadows, bent cone)."""
    from baker.shading import shade as shading
    from baker.pipeline.bake import bake_file
    from baker.bundle.read import read_bundle
    from scenes.library import scene_path
    from viewer import scene as scenes

    path = bake_file(scene_path("face-mask"), tmp_path_factory.mktemp("mask") / "m.vm", resolution=400,
                     rays=64, weighting="cosine", force=True, quiet=True)
    env = scene_path("clear-sky")
    loaded = scenes.load_scene(path, env, mode="vm-lights")
    assert loaded.cone and len(loaded.data.lights) == 1 and loaded.data.residual_cone is not None
    bundle = read_bundle(path)
    maps = {rot: shading.shade(bundle, loaded.data.environment, "vm-lights", rot).rgb for rot in (40.0, 200.0)}
    viewer = HeadlessViewer(loaded.data, size=(240, 240), samples=0, ctx=ctx)
    yield viewer, maps
    viewer.release()


@pytest.mark.parametrize("rotation", [40.0, 200.0])
def test_frame_matches_the_texture_space_map(mask_under_sun, rotation, frame_artifacts):
    """Within 3 % relative RMSE on the mesh (shadow-map resolution and PCSS against 64 traced rays
    per texel are what differ); the seed's `vm` frame is much further from it (the test has teeth)."""
    viewer, maps = mask_under_sun
    camera = viewer.clip(viewer.default_camera())
    base = ViewSettings(env_rotation=rotation, background=False)
    realtime = viewer.linear(camera, base.but(mode="vm-lights"))
    viewer.renderer.set_shaded("shaded", maps[rotation])
    baked = viewer.linear(camera, base.but(mode="shaded"))
    seed = viewer.linear(camera, base.but(mode="vm"))
    on = (realtime[..., 3] > 0.5) & (baked[..., 3] > 0.5)
    assert on.sum() > 10_000

    def rel_rmse(a):
        return float(np.sqrt(((a[on, :3] - baked[on, :3]) ** 2).sum() / (baked[on, :3] ** 2).sum()))

    with frame_artifacts(f"mask-vm-lights-{rotation:g}", baked[..., :3], realtime[..., :3]):
        print(f"vm-lights frame vs map at {rotation:g}: {100 * rel_rmse(realtime):.2f} %, vm {100 * rel_rmse(seed):.2f} %")
        assert rel_rmse(realtime) < 0.03
    assert rel_rmse(seed) > 2 * rel_rmse(realtime)
