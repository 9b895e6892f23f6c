"""A real glTF asset through bake → bundle → viewer: the headless viewer shows its materials.

The multi-object scene (scenes.gltf_scene) is baked; `vismap view --mode no-occlusion` renders ρ
under the default white environment, so
dividing its linear EXR screenshot by the `--albedo 0.8` one gives each pixel's base colour:
the boxes' factor-only paint must appear as it is in the file, and no pixel keeps the grey.
"""

from __future__ import annotations

import numpy as np
import pytest

from baker.pipeline.bake import bake_file
from baker.common.images import read_image
from scenes.gltf_scene import PAINT_FACTOR, write_scene
from viewer.cli import main

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def scene_bundle(tmp_path_factory):
    folder = tmp_path_factory.mktemp("asset")
    return bake_file(write_scene(folder / "scene.glb"), folder / "scene.vm", resolution=64, rays=16)


def _shot(bundle, path, *extra) -> np.ndarray:
    assert main(["view", str(bundle), "--mode", "no-occlusion", "--screenshot", str(path),
                 "--size", "160x120", *extra]) == 0
    return read_image(path)[0]


def test_the_viewer_shows_the_assets_own_colours(scene_bundle, tmp_path):
    coloured = _shot(scene_bundle, tmp_path / "colour.exr")
    grey = _shot(scene_bundle, tmp_path / "grey.exr", "--albedo", "0.8")
    mesh = (coloured[..., 3] > 0.5) & (grey[..., 3] > 0.5)
    lit = mesh & (grey[..., :3].min(axis=-1) > 0.05)
    assert lit.sum() > 500
    base = 0.8 * coloured[lit, :3] / grey[lit, :3]          # ρ per pixel: ao = ρ·V
    paint = np.abs(base - np.asarray(PAINT_FACTOR[:3])).max(axis=-1) < 0.01
    assert paint.mean() > 0.05, "the boxes' paint (factor only) does not show"
    assert (np.abs(base - 0.8).max(axis=-1) > 0.05).mean() > 0.95, "pixels left grey"
    # the grey frame is grey: the override replaces every colour
    g = grey[lit, :3]
    assert np.abs(g - g.mean(axis=-1, keepdims=True)).max() < 1e-4


def test_the_textures_sampler_comes_from_the_file(scene_bundle):
    from baker.bundle.read import read_bundle
    from baker.gltf.look import CLAMP, NEAREST, Sampler

    look = read_bundle(scene_bundle).look()
    textured = [m for m in look.materials if m.texture is not None]
    assert len(textured) == 1 and textured[0].sampler == Sampler(NEAREST, CLAMP, CLAMP)
    assert all(m.sampler is None for m in look.materials if m.texture is None)


# ----------------------------------------------------------------------------------------
# vertex colours without a material, KHR_texture_transform, required extensions: baked small
# assets (scenes.gltf_scene) seen with V = 1 (ao then shows ρ itself)

FRONT_SIZE = (128, 128)


def baked(tmp_path, name: str, data: bytes, **options):
    path = tmp_path / f"{name}.glb"
    path.write_bytes(data)
    return bake_file(path, tmp_path / f"{name}.vm", resolution=32, rays=8, **options)


def unit_vm_frame(ctx, bundle, camera, size):
    """The bundle's ao frame (linear) with V = 1 and B = 0 everywhere: each pixel is ρ."""
    from viewer.headless import HeadlessViewer
    from viewer.scene import load_scene
    from viewer.view_data import ViewSettings

    scene = load_scene(bundle)
    r = scene.data.vm.shape[0]
    scene.data.vm = np.dstack([np.ones((r, r)), np.zeros((r, r, 3))]).astype(np.float32)
    viewer = HeadlessViewer(scene.data, size=size, ctx=ctx)
    try:
        return viewer.linear(camera, ViewSettings(mode="ao", albedo=None, background=False, mipmaps=False))
    finally:
        viewer.release()


def test_vertex_colours_without_a_material_are_drawn(ctx, tmp_path, frame_artifacts):
    """BoxVertexColors' case: the faces seen show their COLOR_0 (× 1), exactly as with an
    empty material, and no pixel is grey or white."""
    from scenes.gltf_scene import BOX_FACE_COLOURS, vertex_colour_box_glb
    from viewer.camera import Camera

    camera = Camera(eye=(1.6, 1.3, 2.1), target=(0.0, 0.0, 0.0), fov_y=40.0, near=0.5, far=6.0)
    bare = unit_vm_frame(ctx, baked(tmp_path, "bare", vertex_colour_box_glb()), camera, (96, 96))
    empty = unit_vm_frame(ctx, baked(tmp_path, "empty", vertex_colour_box_glb(material=True)), camera, (96, 96))
    assert np.array_equal(bare, empty)
    on = bare[..., 3] > 0.5
    assert on.sum() > 2000
    colours = bare[on, :3].astype(np.float64)
    distance = np.abs(colours[:, None, :] - BOX_FACE_COLOURS[None, :, :3]).max(axis=-1)   # (pixels, 6)
    face = distance.argmin(axis=1)
    with frame_artifacts("vertex-colours", np.where(on[..., None], bare[..., :3], 0), bare[..., :3]):
        assert distance.min(axis=1).max() < 1e-5
        # +x, +y and +z face the camera: BOX_FACE_COLOURS 1, 3 and 5, each a good part of the box
        assert set(np.unique(face)) == {1, 3, 5} and np.bincount(face, minlength=6)[[1, 3, 5]].min() > 300


def spec_texel(uv_gltf: np.ndarray, ext: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(row, column, distance to the nearest texel edge in texels) of the 4 × 4 card texture
    under KHR_texture_transform `ext`, REPEAT, evaluated from the extension's definition: scale,
    a counter-clockwise turn in glTF's v-down UVs (+u towards −v), offset; row 0 = v 0 = the top."""
    import math

    s = uv_gltf * np.asarray(ext.get("scale", (1.0, 1.0)))
    r = ext.get("rotation", 0.0)
    z = (s[:, 0] - 1j * s[:, 1]) * complex(math.cos(r), math.sin(r))
    uv = np.column_stack([z.real, -z.imag]) + np.asarray(ext.get("offset", (0.0, 0.0)))
    texel = uv * 4
    edge = np.abs(texel - np.round(texel)).min(axis=1)
    return np.floor(texel[:, 1]).astype(int) % 4, np.floor(texel[:, 0]).astype(int) % 4, edge


@pytest.mark.parametrize("ext", [{"offset": [0.5, 0.25], "rotation": 0.7, "scale": [2.0, -1.5], "texCoord": 1},
                                 {"offset": [1.0, 0.0], "scale": [-1.0, 1.0]}],
                         ids=["all", "unmirrored"])
def test_the_texture_transform_is_drawn(ctx, tmp_path, ext, frame_artifacts):
    """A card whose base colour has KHR_texture_transform (required): at every pixel away from a
    texel edge, the frame shows the texel the extension picks at that point of the card."""
    from baker.bundle.read import read_bundle
    from baker.gltf.readback import read_look
    from scenes.gltf_scene import card_glb
    from viewer import numpy_shading
    from viewer.camera import Camera

    camera = Camera(eye=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0), fov_y=40.0, near=1.0, far=5.0)
    bundle = baked(tmp_path, "card", card_glb(ext, required=["KHR_texture_transform"]), uv="keep")
    frame = unit_vm_frame(ctx, bundle, camera, FRONT_SIZE)
    # the pixel centres' points on the card (z = 0)
    w, h = FRONT_SIZE
    rows, cols = np.nonzero(frame[..., 3] > 0.5)
    assert len(rows) > 0.6 * w * h
    inverse = np.linalg.inv(camera.projection(w / h) @ camera.view())
    ndc = np.column_stack([(cols + 0.5) / w * 2 - 1, 1 - (rows + 0.5) / h * 2])
    near = np.c_[ndc, -np.ones(len(ndc)), np.ones(len(ndc))] @ inverse.T
    far = np.c_[ndc, np.ones(len(ndc)), np.ones(len(ndc))] @ inverse.T
    near, far = near[:, :3] / near[:, 3:], far[:, :3] / far[:, 3:]
    point = near + (-near[:, 2:] / (far[:, 2:] - near[:, 2:])) * (far - near)
    # the card's UV sets at those points (card_arrays: affine in x and y)
    u0, v0 = (point[:, 0] + 1) / 2, (1 - point[:, 1]) / 2
    uv = np.column_stack([u0, v0]) if ext.get("texCoord", 0) == 0 else np.column_stack([0.25 + 0.5 * v0, 0.75 - 0.5 * u0])
    row, col, edge = spec_texel(uv, ext)
    away = edge > 0.08
    assert away.mean() > 0.5
    texture = read_look(bundle / "mesh.glb", read_bundle(bundle).mesh()).materials[0].texture
    want = numpy_shading.uploaded_texture(texture)[row[away], col[away], :3].astype(np.float64)
    got = frame[rows[away], cols[away], :3]
    picture = np.zeros((h, w, 3))
    picture[rows[away], cols[away]] = want
    with frame_artifacts(f"texture-transform-{len(ext)}", picture, frame[..., :3]):
        np.testing.assert_allclose(got, want, rtol=1e-5)
    assert len({(a, b) for a, b in zip(row[away], col[away])}) >= 8     # many texels, not one colour


def test_the_view_command_names_a_required_extension_it_does_not_show(tmp_path, capsys):
    """`vismap view --headless --screenshot` of an asset requiring KHR_materials_unlit: the frame
    is written and stderr holds one line naming the extension; requiring KHR_texture_transform
    (shown) says nothing."""
    from scenes.gltf_scene import card_glb

    unlit = baked(tmp_path, "unlit", card_glb(required=["KHR_materials_unlit"], unlit=True), uv="keep")
    shown = baked(tmp_path, "shown", card_glb({"rotation": 0.3}, required=["KHR_texture_transform"]), uv="keep")
    for bundle, lines in ((unlit, 1), (shown, 0)):
        capsys.readouterr()
        assert main(["view", str(bundle), "--headless", "--screenshot", str(tmp_path / "shot.png"),
                     "--size", "64x48"]) == 0
        err = capsys.readouterr().err.splitlines()
        assert len(err) == lines, err
        if lines:
            assert err[0] == (f"{bundle / 'mesh.glb'}: warning: the asset requires KHR_materials_unlit, "
                              "which the viewer does not show; it is drawn without it")
        assert (tmp_path / "shot.png").is_file()
