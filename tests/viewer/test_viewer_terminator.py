"""The shadow terminator in the viewer's vm-lights frames: the shadow-map lookups start from the
fragment moved onto the curved surface (shaders/terminator.glsl, fetched in shaders/shadows.glsl),
so on a smooth low-poly sphere under a small low sun (tests/terminator_scene.py) the frame is the
smooth sphere's exact answer, (ρ/π)·P·max(0, N·l) wherever N faces the light, where the flat
triangles' lookups leave faceted bands; a plate between the sun and the sphere still shadows it;
the frame agrees with the baker's texture-space map; a wide light gets the exact share of its
disc above the tangent plane; flat meshes draw the same bits as without the offset; several
materials (draws in material order) find their own triangles.  A failing comparison leaves its
images behind (conftest's `frame_artifacts`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import terminator_scene as ts
from baker.environments.lights import Light
from viewer.camera import Camera
from viewer.headless import HeadlessViewer
from viewer.view_data import SceneData, ViewSettings

pytestmark = pytest.mark.gl
ALBEDO = 0.7
MARGIN, BAND = 0.02, 0.3          # N·l above the sun's disc, and the band along the terminator
SIZE = (240, 240)
CAMERA = Camera(eye=tuple(ts.CENTRE + 3.2 * ts.VIEW), target=tuple(ts.CENTRE), fov_y=21.0, near=1.0, far=6.0)
SETTINGS = ViewSettings(mode="vm-lights", albedo=ALBEDO, background=False, mipmaps=False)
BLACK = np.zeros((16, 32, 3), np.float32)


def scene_of(mesh, lights, look=None) -> SceneData:
    """V = 1 and B = N, a black residual: the frame is the lights' term alone."""
    vm = np.zeros((32, 32, 4), np.float32)
    vm[..., 0] = 1.0
    return SceneData(vertices=np.asarray(mesh.vertices, np.float32), normals=np.asarray(mesh.vertex_normals, np.float32),
                     uv=np.asarray(mesh.visual.uv, np.float32), faces=np.asarray(mesh.faces, np.uint32), vm=vm,
                     environment=BLACK, irradiance=BLACK, lights=list(lights), residual_irradiance=BLACK, look=look)


def frame(viewer, terminator: bool = True, settings=SETTINGS):
    """(linear frame, unit shading normals, mesh mask) with the terminator offset on or off."""
    viewer.renderer._light_resources(math.radians(settings.env_rotation))
    viewer.renderer.shadows.terminator = terminator
    linear = viewer.linear(CAMERA, settings)
    normal = viewer.target.read_gbuffer()[1][..., :3].astype(np.float64)
    length = np.linalg.norm(normal, axis=-1, keepdims=True)
    return linear, normal / np.maximum(length, 1e-9), (linear[..., 3] > 0.5) & (length[..., 0] > 0.5)


def visibility(linear, normal, light=None):
    """The lit fraction per pixel: the frame over (ρ/π)·P·max(0, N·l) (0 where N·l ≤ 0)."""
    light = light or ts.sun_light()
    facing = np.maximum(normal @ np.asarray(light.direction), 0.0)
    full = ALBEDO / np.pi * light.power[0] * facing
    return np.divide(linear[..., 0], full, out=np.zeros_like(full), where=facing > 1e-6)


@pytest.fixture(scope="module", params=[1, 2], ids=["80-faces", "320-faces"])
def sphere_viewer(request, ctx):
    mesh = ts.smooth_sphere(request.param, plate=True)
    viewer = HeadlessViewer(scene_of(mesh, [ts.sun_light()]), size=SIZE, gbuffer=True, ctx=ctx)
    yield viewer, mesh
    viewer.release()


def band_of(normal, on):
    cosine = normal @ ts.SUN
    clearance = ts.plate_hit(normal)[1]
    sphere = on & (np.abs(np.linalg.norm(normal, axis=-1) - 1) < 1e-3)
    return sphere & (cosine > MARGIN) & (cosine < BAND) & (clearance < -0.03), sphere


def test_frame_along_the_terminator_is_the_smooth_spheres_answer(sphere_viewer, frame_artifacts):
    viewer, _ = sphere_viewer
    linear, normal, on = frame(viewer)
    band, sphere = band_of(normal, on)
    assert band.sum() > 800
    vis = visibility(linear, normal)
    exact = ALBEDO / np.pi * ts.SUN_POWER[0] * np.maximum(normal @ ts.SUN, 0.0)
    before, *_ = frame(viewer, terminator=False)
    vis_before = visibility(before, normal)
    print(f"viewer, N·l in ({MARGIN}, {BAND}): lit-fraction error mean {np.mean(1 - vis[band]):.2e} "
          f"max {np.max(np.abs(1 - vis[band])):.2e}; from the flat triangles mean "
          f"{np.mean(1 - vis_before[band]):.3f}, {np.mean(vis_before[band] < 0.5):.1%} in shadow")
    with frame_artifacts("terminator-band", np.where(band, exact, 0.0), np.where(band, linear[..., 0], 0.0)):
        assert np.abs(1.0 - vis[band]).max() < 2e-3
        lit = sphere & (normal @ ts.SUN > MARGIN) & (ts.plate_hit(normal)[1] < -0.03)
        assert np.abs(1.0 - vis[lit]).max() < 2e-3      # the whole lit side: no acne either
    # the teeth: without the offset the faceted bands are dark
    assert np.mean(1.0 - vis_before[band]) > 0.02 and (vis_before[band] < 0.01).sum() > 40


def test_the_plate_still_shadows_the_sphere(sphere_viewer):
    viewer, _ = sphere_viewer
    linear, normal, on = frame(viewer)
    _, sphere = band_of(normal, on)
    hit, clearance = ts.plate_hit(normal)
    umbra = sphere & hit & (clearance > 0.03)
    assert umbra.sum() > 100
    assert visibility(linear, normal)[umbra].max() < 1e-3


def test_frame_matches_the_texture_space_map(sphere_viewer, tmp_path, frame_artifacts):
    """The baker's vm-lights map (its own terminator offset) drawn in `shaded` mode and the
    real-time frame agree on the sphere to 1 % relative RMSE; both offsets off they would
    agree too, so the map is also compared with the exact answer: the map's lit fraction is
    1 along the band."""
    from baker.shading import shade as shading

    viewer, mesh = sphere_viewer
    bundle = ts.bundle_of(mesh, tmp_path)
    viewer.renderer.set_shaded("shaded", shading.shade_vm_lights(bundle, BLACK, [ts.sun_light()], 0.0, ALBEDO))
    realtime, normal, on = frame(viewer)
    baked = viewer.linear(CAMERA, SETTINGS.but(mode="shaded"))
    band, sphere = band_of(normal, on)
    mask = sphere & (baked[..., 3] > 0.5)
    edge = np.abs(ts.plate_hit(normal)[1]) < 0.05      # the plate's shadow edge: a few texels wide

    def rel_rmse(a, where):
        return float(np.sqrt(((a[where, :3] - baked[where, :3]) ** 2).sum() / (baked[where, :3] ** 2).sum()))

    print(f"frame vs map on the sphere: {100 * rel_rmse(realtime, mask):.2f} %, away from the plate's "
          f"shadow edge {100 * rel_rmse(realtime, mask & ~edge):.2f} %, along the band {100 * rel_rmse(realtime, band):.2f} %")
    with frame_artifacts("terminator-map", baked[..., :3], realtime[..., :3]):
        assert rel_rmse(realtime, mask) < 0.08                  # the map's texels blur the plate's shadow
        assert rel_rmse(realtime, mask & ~edge) < 0.02 and rel_rmse(realtime, band) < 0.02
    # the map is bilinear between texels: along the band, 1 to within its filtering (0.80 and
    # 0.94 on average from the flat triangles)
    assert np.mean(visibility(baked, normal)[band]) > 0.99


def test_a_wide_light_sees_the_share_of_its_disc_above_the_tangent_plane(ctx, frame_artifacts):
    """A 10° lamp: on the convex smooth sphere the lit fraction is exactly the share of the disc
    above the tangent plane, (acos(−t) + t √(1 − t²))/π with t = N·l / sin r (no plate)."""
    lamp = Light(direction=tuple(ts.SUN), power=ts.SUN_POWER, angular_radius=math.radians(10.0), fraction=0.9)
    viewer = HeadlessViewer(scene_of(ts.smooth_sphere(1), [lamp]), size=SIZE, gbuffer=True, ctx=ctx)
    try:
        linear, normal, on = frame(viewer)
        cosine = normal @ ts.SUN
        t = np.clip(cosine / math.sin(lamp.angular_radius), -1, 1)
        exact = ALBEDO / np.pi * lamp.power[0] * np.maximum(cosine, 0) * (np.arccos(-t) + t * np.sqrt(1 - t * t)) / np.pi
        near = on & (cosine > MARGIN) & (cosine < 0.4)
        assert near.sum() > 800
        scale = ALBEDO / np.pi * lamp.power[0]
        with frame_artifacts("wide-light", np.where(on, exact, 0.0), np.where(on, linear[..., 0], 0.0)):
            assert np.abs(linear[..., 0] - exact)[on].max() < 2e-3 * scale
        before, *_ = frame(viewer, terminator=False)
        print(f"10° lamp, N·l in ({MARGIN}, 0.4): error mean {np.abs(linear[..., 0] - exact)[near].mean() / scale:.2e}"
              f" of P·ρ/π, from the flat triangles {np.abs(before[..., 0] - exact)[near].mean() / scale:.3f}")
        assert np.abs(before[..., 0] - exact)[near].mean() > 0.01 * scale
    finally:
        viewer.release()


def test_flat_meshes_draw_the_same_bits(ctx):
    """A flat-shaded box on a plane under a low sun: every face is flat, so the frame with the
    offset is the frame without it, bit for bit (shadows included)."""
    import trimesh

    box = trimesh.creation.box(extents=(0.6, 0.6, 0.6))
    box.apply_translation(ts.CENTRE)
    ground = trimesh.Trimesh(vertices=[[-3, 0, -3], [3, 0, -3], [3, 0, 3], [-3, 0, 3]], faces=[[0, 2, 1], [0, 3, 2]])
    parts = [box, ground]
    tris = np.concatenate([np.asarray(m.vertices)[np.asarray(m.faces)] for m in parts])
    normals = np.concatenate([np.repeat(np.asarray(m.face_normals)[:, None], 3, axis=1) for m in parts])
    mesh = trimesh.Trimesh(vertices=tris.reshape(-1, 3), faces=np.arange(3 * len(tris)).reshape(-1, 3),
                           vertex_normals=normals.reshape(-1, 3), process=False,
                           visual=trimesh.visual.TextureVisuals(uv=np.full((3 * len(tris), 2), 0.5)))
    viewer = HeadlessViewer(scene_of(mesh, [ts.sun_light()]), size=SIZE, gbuffer=True, ctx=ctx)
    try:
        with_offset, _, on = frame(viewer)
        without, *_ = frame(viewer, terminator=False)
        assert on.sum() > 5000 and (with_offset[on, 0] == 0).sum() > 500     # the box's shadow is there
        assert with_offset.tobytes() == without.tobytes()
    finally:
        viewer.release()


def test_draws_per_material_find_their_own_triangles(ctx, frame_artifacts):
    """Two materials on alternate faces: the renderer draws the faces in material order, one
    draw each; the terminator's triangles are looked up in that order (gl_PrimitiveID + the
    draw's first face), so the band is as exact as with one draw."""
    from baker.gltf.look import Look, MaterialLook

    mesh = ts.smooth_sphere(1)
    n, m = len(mesh.vertices), len(mesh.faces)
    grey = (ALBEDO, ALBEDO, ALBEDO, 1.0)
    look = Look(material=(np.arange(m) % 2).astype(np.int32), colour_uv=np.zeros((n, 2), np.float32),
                vertex_colour=np.ones((n, 4), np.float32),
                materials=[MaterialLook("a", grey, double_sided=True), MaterialLook("b", grey, double_sided=True)])
    viewer = HeadlessViewer(scene_of(mesh, [ts.sun_light()], look=look), size=SIZE, gbuffer=True, ctx=ctx)
    try:
        assert len(viewer.renderer.draws) == 2 and not (viewer.renderer.face_order == np.arange(m)).all()
        linear, normal, on = frame(viewer, settings=SETTINGS.but(albedo=None))
        band, _ = band_of(normal, on)
        assert band.sum() > 800
        vis = visibility(linear, normal)
        with frame_artifacts("materials-band", np.where(band, 1.0, 0.0), np.where(band, vis, 0.0)):
            assert np.abs(1.0 - vis[band]).max() < 2e-3
    finally:
        viewer.release()
