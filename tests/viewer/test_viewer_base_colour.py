"""The viewer shows the asset's base colour (baker.gltf.look) times the lighting of each mode.

A Look built by hand on the wavy sheet: the left half of the faces a factor-only red material,
the right half a checker texture whose base-colour UVs differ from the baked ones (u twice over:
REPEAT), vertex colours on the bottom band.  The GPU frame must equal the numpy reference
(viewer.numpy_shading.base_colour × shade) at pixels whose face and barycentric weights come
from the G-buffer (face id and interpolated baked UV); red faces have G = B = 0 exactly; on a
quad facing the camera the checker's cells sit where the texture puts them (row 0 at the top,
v up); `albedo=0.5` gives the plain grey frame and plain_look today's frame, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from frames import assert_frame_matches
from baker.common.errors import UserError
from baker.uvs.grid import texel_centres_uv
from baker.gltf.look import Look, MaterialLook, plain_look
from baker.common.shading_models import DEFAULT_ALBEDO
from scenes import synthetic
from viewer import numpy_shading
from viewer.camera import Camera
from viewer.headless import HeadlessViewer
from viewer.view_data import SceneData, ViewSettings, map_albedo
from viewer.scene import white_environment

pytestmark = pytest.mark.gl
SIZE = (96, 96)
CAMERA = Camera(eye=(0.8, 0.6, 2.8), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov_y=50.0,
                near=1.0, far=5.0)
FRONT = Camera(eye=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0), fov_y=40.0, near=1.0, far=5.0)
BACK = Camera(eye=(0.0, 0.0, -3.0), target=(0.0, 0.0, 0.0), fov_y=40.0, near=1.0, far=5.0)
RED = (0.9, 0.0, 0.0, 1.0)
CELLS, CELL = 4, 8          # the checker: 4 × 4 cells of 8 × 8 texels
TINT = (1.0, 0.6, 0.3, 1.0)  # the vertex colour of the bottom band


def checker() -> np.ndarray:
    """(32, 32, 4) linear RGBA, row 0 at the top: cell (r, c) from the top left has
    R = 0.15 + 0.2·c, G = 0.15 + 0.2·r and B 0.9 or 0.1 by parity, so place and orientation show."""
    r, c = np.divmod(np.arange(CELLS * CELLS), CELLS)
    cells = np.stack([0.15 + 0.2 * c, 0.15 + 0.2 * r, np.where((r + c) % 2 == 0, 0.9, 0.1),
                      np.ones(CELLS * CELLS)], -1).reshape(CELLS, CELLS, 4)
    return np.repeat(np.repeat(cells, CELL, axis=0), CELL, axis=1).astype(np.float32)


def cell_colour(r: int, c: int) -> np.ndarray:
    return numpy_shading.uploaded_texture(checker())[r * CELL, c * CELL, :3].astype(np.float64)


def sheet_look(mesh, double_sided: bool = False) -> Look:
    """Left faces red (factor only), right faces the checker at UVs (2u, v); vertices below
    y = −0.4 tinted."""
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    material = (vertices[faces, 0].mean(axis=1) > 0).astype(np.int32)
    uv = np.asarray(mesh.visual.uv, np.float32)
    colour = np.ones((len(vertices), 4), np.float32)
    colour[vertices[:, 1] < -0.4] = TINT
    return Look(material=material, colour_uv=uv * np.float32([2.0, 1.0]), vertex_colour=colour,
                materials=[MaterialLook("red", RED, double_sided=double_sided),
                           MaterialLook("checker", (1.0, 1.0, 1.0, 1.0), checker(), double_sided)])


def scene_data(mesh, look, env=None, vm=None) -> SceneData:
    from baker.environments.irradiance import irradiance_map

    vis, bent = synthetic.smooth_vm(64) if vm is None else vm
    if env is None:
        env, irr = white_environment()
    else:
        irr = irradiance_map(env)
    uv = texel_centres_uv(vis.shape[0])
    shaded = {"reference": np.dstack([0.2 + 0.5 * uv[..., 0], 0.3 + 0.2 * uv[..., 1], 0.4 * np.ones_like(vis)]),
              "shaded": np.dstack([0.6 * vis, 0.5 * vis, 0.3 + 0.1 * uv[..., 0]])}
    # vm-transfer: the clamped cosine's coefficients of B, scaled by V (smooth, not symmetric)
    from baker.common.sh import clamped_cosine_coefficients
    from baker.environments.shn import sh_project

    length = np.linalg.norm(bent, axis=-1, keepdims=True)
    unit = np.where(length > 0, bent / np.maximum(length, 1e-30), (0.0, 0.0, 1.0))   # gutters: zero B
    transfer = (clamped_cosine_coefficients(unit) * (0.3 + 0.6 * vis[..., None])).astype(np.float32)
    return SceneData(vertices=np.asarray(mesh.vertices, np.float32),
                     normals=np.asarray(mesh.vertex_normals, np.float32),
                     uv=np.asarray(mesh.visual.uv, np.float32), faces=np.asarray(mesh.faces, np.uint32),
                     vm=np.dstack([vis, bent]).astype(np.float32), environment=env, irradiance=irr,
                     shaded={k: v.astype(np.float32) for k, v in shaded.items()}, look=look,
                     transfer=transfer, residual_sh=sh_project(env))


def facing_quad():
    """A square [−1, 1]² at z = 0 facing +Z (counter-clockwise from the front), UVs (x+1)/2."""
    import trimesh

    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    mesh = trimesh.Trimesh(vertices=v, faces=[[0, 1, 2], [0, 2, 3]], process=False,
                           visual=trimesh.visual.TextureVisuals(uv=(v[:, :2] + 1) / 2))
    mesh.vertex_normals
    return mesh


def quad_look(mesh, double_sided: bool = False) -> Look:
    n = len(mesh.vertices)
    return Look(material=np.zeros(len(mesh.faces), np.int32),
                colour_uv=np.asarray(mesh.visual.uv, np.float32), vertex_colour=np.ones((n, 4), np.float32),
                materials=[MaterialLook("checker", (1.0, 1.0, 1.0, 1.0), checker(), double_sided)])


def unit_vm(resolution: int = 16):
    """V = 1, B = 0 (the shaders then take B = N): ao shows ρ itself."""
    return np.ones((resolution, resolution), np.float32), np.zeros((resolution, resolution, 3), np.float32)


def attachment(viewer: HeadlessViewer, k: int) -> np.ndarray:
    """(H, W, 4) float32 colour attachment k of the frame, row 0 at the top."""
    w, h = viewer.target.size
    data = np.frombuffer(viewer.target.resolved.read(components=4, dtype="f4", attachment=k), np.float32)
    return data.reshape(h, w, 4)[::-1]


def surface_at(viewer: HeadlessViewer, rows, cols):
    """(face, barycentric weights (n, 3), GPU-interpolated base-colour UV) at pixels, from the
    G-buffer's face id (in the renderer's draw order) and interpolated baked UV."""
    uvs, normal = attachment(viewer, 1)[rows, cols], attachment(viewer, 2)[rows, cols]
    face = viewer.renderer.face_order[np.rint(normal[:, 3]).astype(np.int64)]
    corners = np.asarray(viewer.scene.uv, np.float64)[viewer.scene.faces[face]]     # (n, 3, 2)
    edges = np.stack([corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]], axis=-1)
    l12 = np.linalg.solve(edges, (uvs[:, :2] - corners[:, 0])[..., None])[..., 0]
    weights = np.column_stack([1.0 - l12.sum(axis=1), l12])
    return face, weights, uvs[:, 2:].astype(np.float64)


def mesh_pixels(alpha: np.ndarray, n: int = 300, seed: int = 7):
    rows, cols = np.nonzero(alpha > 0.5)
    assert len(rows) > 2000, "the mesh should cover a good part of the frame"
    pick = np.random.default_rng(seed).choice(len(rows), size=min(n, len(rows)), replace=False)
    return rows[pick], cols[pick]


def project(camera: Camera, size, points) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the pixels that world points (n, 3) fall in, row 0 at the top."""
    w, h = size
    p = np.c_[points, np.ones(len(points))] @ (camera.projection(w / h) @ camera.view()).T
    ndc = p[:, :2] / p[:, 3:]
    return (np.floor((1 - ndc[:, 1]) / 2 * h).astype(int), np.floor((ndc[:, 0] + 1) / 2 * w).astype(int))


@pytest.fixture(scope="module")
def sheet():
    return synthetic.wavy_sheet(32)


@pytest.fixture(scope="module")
def gviewer(ctx, sheet):
    v = HeadlessViewer(scene_data(sheet, sheet_look(sheet), synthetic.sky(32)), size=SIZE, gbuffer=True, ctx=ctx)
    yield v
    v.release()


@pytest.mark.parametrize("mode", numpy_shading.MODES)
@pytest.mark.parametrize("rotation", [0.0, 137.0])
def test_coloured_frame_matches_numpy(gviewer, mode, rotation, frame_artifacts):
    settings = ViewSettings(mode=mode, env_rotation=rotation, albedo=None, exposure=0.5, mipmaps=False)
    linear = gviewer.linear(CAMERA, settings)
    rows, cols = mesh_pixels(linear[..., 3])
    rho = None   # the colour modes show their values, uncoloured
    if mode not in numpy_shading.COLOUR_MODES:
        face, weights, gpu_colour_uv = surface_at(gviewer, rows, cols)
        assert (weights > -1e-4).all() and (weights < 1 + 1e-4).all()
        look = gviewer.scene.look
        corners = gviewer.scene.faces[face]
        np.testing.assert_allclose(gpu_colour_uv, (look.colour_uv[corners] * weights[..., None]).sum(axis=1),
                                   atol=2e-5)
        assert set(look.material[face]) == {0, 1}            # both materials are in the sample
        assert (look.vertex_colour[corners, 1] < 1).any()    # and the tinted band
        rho = numpy_shading.base_colour(look, gviewer.scene.faces, face, weights)
    uv, normal = gviewer.target.read_gbuffer()
    uv, normal = uv[rows, cols].astype(np.float64), normal[rows, cols].astype(np.float64)
    vm = gviewer.scene.vm
    shaded = (numpy_shading.bilinear_texture(gviewer.scene.shaded[mode], uv)
              if mode in ("reference", "shaded") else None)
    transfer = (numpy_shading.bilinear_texture(gviewer.scene.transfer.astype(np.float16), uv)
                if mode == "vm-transfer" else None)       # the GPU filters the half floats it holds
    expected = numpy_shading.shade(mode, numpy_shading.bilinear_texture(vm[..., 0], uv),
                                   numpy_shading.bilinear_texture(vm[..., 1:4], uv), normal,
                                   gviewer.scene.irradiance.astype(np.float64), math.radians(rotation),
                                   0.0, shaded, base_colour=rho, transfer=transfer,
                                   sh=gviewer.scene.residual_sh)
    assert_frame_matches(gviewer, settings, linear, rows, cols, expected, frame_artifacts)


def test_red_faces_are_red(gviewer):
    linear = gviewer.linear(CAMERA, ViewSettings(mode="vm", env_rotation=50.0, albedo=None))
    rows, cols = np.nonzero(linear[..., 3] > 0.5)
    face, _, _ = surface_at(gviewer, rows, cols)
    red = gviewer.scene.look.material[face] == 0
    assert 1000 < red.sum() < len(red) - 1000
    assert (linear[rows[red], cols[red], 1:3] == 0.0).all()     # G = B = 0·(…): exactly nothing
    assert linear[rows[red], cols[red], 0].min() > 0.01
    other = linear[rows[~red], cols[~red]]
    assert other[:, 1].min() > 0.01 and other[:, 2].max() > 0.1  # the checker's green and blue


@pytest.mark.parametrize("double_sided", [False, True])
def test_checker_in_place_and_upright(ctx, double_sided, frame_artifacts):
    quad = facing_quad()
    viewer = HeadlessViewer(scene_data(quad, quad_look(quad, double_sided), vm=unit_vm()),
                            size=(64, 64), ctx=ctx)
    settings = ViewSettings(mode="ao", albedo=None, background=False, mipmaps=False)
    try:
        front = viewer.linear(FRONT, settings)
        back = viewer.linear(BACK, settings)
    finally:
        viewer.release()
    # cell (r, c) from the texture's top left: u ∈ [c, c + 1]/4, v ∈ [1 − (r + 1)/4, 1 − r/4]
    r, c = np.divmod(np.arange(CELLS * CELLS), CELLS)
    centres = np.c_[2 * (c + 0.5) / CELLS - 1, 1 - 2 * (r + 0.5) / CELLS, np.zeros(len(r))]
    rows, cols = project(FRONT, (64, 64), centres)
    want = np.array([cell_colour(i, j) for i, j in zip(r, c)])
    with frame_artifacts("checker-cells", want, front[rows, cols, :3], at=(rows, cols, (64, 64))):
        np.testing.assert_allclose(front[rows, cols, :3], want, rtol=1e-5)
    # the picture's top-left cell is row 0, column 0; its right neighbour redder, the one below greener
    assert rows[0] < rows[CELLS] and cols[0] < cols[1]
    # seen from behind: culled when single-sided (glTF), drawn mirrored when double-sided
    assert front[..., 3].mean() > 0.5
    if double_sided:
        rows_b, cols_b = project(BACK, (64, 64), centres)
        np.testing.assert_allclose(back[rows_b, cols_b, :3], want, rtol=1e-5)
        assert cols_b[0] > cols_b[1]                        # u runs right to left from behind
    else:
        assert (back[..., 3] == 0).all()


def test_base_textures_are_mipmapped(ctx):
    quad = facing_quad()
    fine = np.zeros((256, 256, 4), np.float32)
    fine[..., :3] = ((np.arange(256)[:, None] + np.arange(256)[None, :]) % 2)[..., None]
    fine[..., 3] = 1.0
    look = quad_look(quad)
    look.materials[0].texture = fine
    viewer = HeadlessViewer(scene_data(quad, look, vm=unit_vm()), size=(32, 32), ctx=ctx)
    settings = ViewSettings(mode="ao", albedo=None, background=False)
    try:
        mip = viewer.linear(FRONT, settings)
        raw = viewer.linear(FRONT, settings.but(mipmaps=False))
    finally:
        viewer.release()
    on = mip[..., 3] == 1
    assert on.sum() > 400
    err_mip, err_raw = np.abs(mip[on, :3] - 0.5), np.abs(raw[on, :3] - 0.5)
    assert err_mip.max() < 0.05                              # the average of the texels
    assert err_raw.mean() > 5 * err_mip.mean()               # without mipmaps: aliasing


@pytest.mark.parametrize("double_sided", [False, True])
def test_albedo_override_gives_the_grey_frame(ctx, sheet, double_sided):
    # the sheet seen from the front shows no back faces: culling them changes nothing here
    env = synthetic.sky(32)
    coloured = HeadlessViewer(scene_data(sheet, sheet_look(sheet, double_sided), env), size=SIZE, ctx=ctx)
    plain = HeadlessViewer(scene_data(sheet, None, env), size=SIZE, ctx=ctx)
    try:
        for mode in ("vm", "ao", "no-occlusion", "shaded"):
            settings = ViewSettings(mode=mode, env_rotation=30.0, albedo=0.5)
            grey = coloured.linear(CAMERA, settings)
            assert (grey[..., 3] > 0.5).sum() > 2000
            assert np.array_equal(grey, plain.linear(CAMERA, settings)), mode
            assert not np.array_equal(grey, coloured.linear(CAMERA, settings.but(albedo=None))), mode
        assert np.array_equal(coloured.image(CAMERA, ViewSettings(albedo=0.5)),
                              plain.image(CAMERA, ViewSettings(albedo=0.5)))
    finally:
        coloured.release()
        plain.release()


def test_plain_look_gives_todays_frame(ctx, sheet):
    env = synthetic.sky(32)
    n, m = len(sheet.vertices), len(sheet.faces)
    today = HeadlessViewer(scene_data(sheet, None, env), size=SIZE, ctx=ctx)
    plain = HeadlessViewer(scene_data(sheet, plain_look(n, m), env), size=SIZE, ctx=ctx)
    try:
        for mode in numpy_shading.MODES:
            want = today.image(CAMERA, ViewSettings(mode=mode, env_rotation=70.0))   # grey DEFAULT_ALBEDO
            for albedo in (None, DEFAULT_ALBEDO):
                got = plain.image(CAMERA, ViewSettings(mode=mode, env_rotation=70.0, albedo=albedo))
                assert np.array_equal(got, want), (mode, albedo)
    finally:
        today.release()
        plain.release()
    assert map_albedo(plain_look(n, m, 0.6), None) == 0.6 and map_albedo(sheet_look(sheet), None) == 1.0
    assert map_albedo(sheet_look(sheet), 0.3) == 0.3


def test_load_scene_takes_the_look_and_refuses_one_that_does_not_fit(tmp_path, sheet):
    from viewer.scene import load_scene

    bundle = synthetic.write_synthetic_bundle(tmp_path / "b", mesh=sheet, resolution=32)
    mesh_faces = len(load_scene(bundle).data.faces)
    scene = load_scene(bundle)
    assert scene.data.look is not None and len(scene.data.look.material) == mesh_faces
    from baker.bundle.read import read_bundle

    mesh = read_bundle(bundle).mesh()
    look = sheet_look(mesh)
    assert load_scene(bundle, look=look).data.look is look
    bad = Look(material=look.material[:-1], colour_uv=look.colour_uv, vertex_colour=look.vertex_colour,
               materials=look.materials)
    with pytest.raises(UserError, match="do not fit"):
        load_scene(bundle, look=bad)
    outside = Look(material=look.material + 5, colour_uv=look.colour_uv, vertex_colour=look.vertex_colour,
                   materials=look.materials)
    with pytest.raises(UserError, match="outside"):
        load_scene(bundle, look=outside)


def test_view_command_shows_the_bundles_colours_unless_albedo_is_given(tmp_path, sheet, monkeypatch):
    from baker.bundle.spec import Bundle
    from baker.common.images import read_image
    from viewer.cli import main

    bundle = synthetic.write_synthetic_bundle(tmp_path / "b", mesh=sheet, resolution=32)
    monkeypatch.setattr(Bundle, "look", lambda self: sheet_look(self.mesh()))
    shots = {}
    for name, extra in (("asset", []), ("grey", ["--albedo", "0.5"])):
        out = tmp_path / f"{name}.exr"
        assert main(["view", str(bundle), "--screenshot", str(out), "--mode", "no-occlusion", "--size", "64x48",
                     "--msaa", "0", "--eye", "0,0,3.2", "--no-background"] + extra) == 0
        shots[name] = read_image(out)[0]
    asset, grey = shots["asset"], shots["grey"]
    on = (asset[..., 3] == 1) & (grey[..., 3] == 1)
    left, right = on & (np.arange(64) < 28), on & (np.arange(64) >= 36)   # red half, checker half
    assert left.sum() > 200 and right.sum() > 200
    assert (asset[left, 1:3] == 0).all() and asset[left, 0].min() > 0.05
    assert asset[right, 2].max() > 0.3 and asset[right, 1].min() > 0.01
    assert np.array_equal(grey[on, 0], grey[on, 1]) and np.array_equal(grey[on, 1], grey[on, 2])


@pytest.mark.parametrize("mag, wrap", [("nearest", "clamp"), ("linear", "clamp"), ("nearest", "repeat")])
def test_the_textures_glTF_sampler_is_honoured(ctx, mag, wrap, frame_artifacts):
    """A 2 × 2 texture over base-colour UVs from −0.5 to 1.5 on a quad facing the camera: with
    the asset's sampler (NEAREST / LINEAR, CLAMP_TO_EDGE / REPEAT) the frame equals the numpy
    lookup; NEAREST shows only the four texel colours, CLAMP the edge texels beyond [0, 1]."""
    from baker.gltf.look import CLAMP, LINEAR, NEAREST, REPEAT, Sampler

    quad = facing_quad()
    texels = np.array([[[0.9, 0.1, 0.1, 1], [0.1, 0.9, 0.1, 1]],
                       [[0.1, 0.1, 0.9, 1], [0.9, 0.9, 0.1, 1]]], np.float32)   # row 0 = top
    sampler = Sampler(NEAREST if mag == "nearest" else LINEAR,
                      *(2 * (CLAMP if wrap == "clamp" else REPEAT,)))
    n = len(quad.vertices)
    look = Look(material=np.zeros(len(quad.faces), np.int32),
                colour_uv=(2.0 * np.asarray(quad.visual.uv, np.float32) - 0.5),
                vertex_colour=np.ones((n, 4), np.float32),
                materials=[MaterialLook("sampled", (1.0, 1.0, 1.0, 1.0), texels, False, sampler)])
    viewer = HeadlessViewer(scene_data(quad, look, vm=unit_vm()), size=(64, 64), ctx=ctx)
    try:
        front = viewer.linear(FRONT, ViewSettings(mode="ao", albedo=None, background=False,
                                                  mipmaps=False))
    finally:
        viewer.release()
    # points where the lookup is flat, so that a pixel centre half a pixel from the point reads
    # the same value: NEAREST away from texel edges; LINEAR + CLAMP beyond the texel centres
    # (u, v < 0.25 or > 0.75: REPEAT would blend the opposite texel in there)
    s = np.linspace(-0.9, 0.9, 13)
    x, y = np.meshgrid(s, s)
    points = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    uv = 2.0 * (points[:, :2] + 1) / 2 - 0.5
    if mag == "nearest":
        away = (np.abs(np.mod(uv * 2, 1.0) - 0.5) < 0.4).all(axis=1)
    else:
        away = ((uv < 0.2) | (uv > 0.8)).all(axis=1)
    rows, cols = project(FRONT, (64, 64), points[away])
    want = numpy_shading.sampled_texture(numpy_shading.uploaded_texture(texels)[..., :3],
                                         uv[away], sampler)
    got = front[rows, cols, :3]
    with frame_artifacts(f"sampler-{mag}-{wrap}", want, got, at=(rows, cols, (64, 64))):
        np.testing.assert_allclose(got, want, rtol=2e-3, atol=2e-3)
    if mag == "nearest":
        palette = numpy_shading.uploaded_texture(texels)[..., :3].reshape(-1, 3).astype(np.float64)
        nearest = np.abs(got[:, None, :] - palette[None]).max(axis=-1).min(axis=1)
        assert nearest.max() < 1e-3                  # only the four texel colours
    if wrap == "clamp":                              # beyond u > 1, v > 1: the top-right texel
        corner = (uv[away] > 1.05).all(axis=1)
        assert corner.any()
        np.testing.assert_allclose(got[corner], np.broadcast_to(texels[0, 1, :3], got[corner].shape),
                                   atol=2e-3)
