"""The viewer cuts out what the bake's rays pass through: glTF MASK (BLEND as MASK at 0.5).

A card [−1, 1]² facing the camera, its base-colour texture an 8 × 8 checkerboard of alpha 1 and
ALPHA_LOW cells: with a cutoff above ALPHA_LOW the low cells are holes, the background (alpha 0
in the frame) showing through exactly where the texture puts them (each pixel centre's cell,
pixels within half a pixel of a cell edge left out) and over half the card's area; in vm (the
BASE_COLOUR variant), ao and grey vm (no BASE_COLOUR: the CUTOUTS variant alone) and a colour
mode.  MASK at 0.5 and BLEND cut the same holes, OPAQUE and MASK below ALPHA_LOW none; the
factor's and COLOR_0's alphas count too; with LINEAR magnification the frame cuts where the
bake's own alpha lookup (baker.rays.passes.sample_alpha) is below the cutoff.  A grey look keeps
its grey; a look without cut-outs compiles no CUTOUTS.  Under a sun, vm-lights' shadow of a cut
card on the ground has the holes: lit where the line to the sun passes a hole, and lit over
about half the shadow's area.  read_look gives each material the bake's cutoff.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from baker.gltf.look import LINEAR, NEAREST, Look, MaterialLook, Sampler, alpha_mode
from scenes import synthetic
from viewer.camera import Camera
from viewer.headless import HeadlessViewer
from viewer.scene import white_environment
from viewer.view_data import SceneData, ViewSettings

pytestmark = pytest.mark.gl
CELLS, TEXELS = 8, 4            # the checkerboard: 8 × 8 cells of 4 × 4 texels
ALPHA_LOW = 0.3                 # the alpha of the odd cells
SIZE = (128, 128)
FOV = 40.0
FRONT = Camera(eye=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0), fov_y=FOV, near=1.0, far=5.0)


def checker_rgba() -> np.ndarray:
    """(32, 32, 4) linear RGBA, row 0 at the top (v = 1): white, alpha 1 where the cell's
    row + column (from the top left) is even, ALPHA_LOW where odd."""
    i = np.arange(CELLS * TEXELS) // TEXELS
    rgba = np.ones((CELLS * TEXELS, CELLS * TEXELS, 4), np.float32)
    rgba[..., 3] = np.where((i[:, None] + i[None, :]) % 2 == 0, 1.0, ALPHA_LOW)
    return rgba


def card_mesh():
    """The square [−1, 1]² at z = 0 facing +Z, UVs (x + 1)/2, (y + 1)/2 (v up)."""
    import trimesh

    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    mesh = trimesh.Trimesh(vertices=v, faces=[[0, 1, 2], [0, 2, 3]], process=False,
                           visual=trimesh.visual.TextureVisuals(uv=(v[:, :2] + 1) / 2))
    mesh.vertex_normals
    return mesh


def card_look(mesh, mode="MASK", cutoff=0.5, factor_alpha=1.0, vertex_alpha=None, texture=True,
              mag_filter=NEAREST) -> Look:
    """The card's one material (`mode`, `cutoff`), the checker's texels magnified as `mag_filter`
    says (NEAREST: the cells' edges exactly)."""
    cut = alpha_mode({"alphaMode": mode, **({"alphaCutoff": cutoff} if mode == "MASK" else {})})
    colour = np.ones((len(mesh.vertices), 4), np.float32)
    if vertex_alpha is not None:
        colour[:, 3] = vertex_alpha
    material = MaterialLook("card", (0.8, 0.8, 0.8, factor_alpha), checker_rgba() if texture else None,
                            True, Sampler(mag_filter=mag_filter), *cut)
    return Look(material=np.zeros(len(mesh.faces), np.int32), colour_uv=np.asarray(mesh.visual.uv, np.float32),
                vertex_colour=colour, materials=[material])


def scene_data(mesh, look, env=None, residual=None, lights=None) -> SceneData:
    from baker.environments.irradiance import irradiance_map

    if env is None:
        env, irr = white_environment()
    else:
        irr = irradiance_map(env)
    vm = np.zeros((16, 16, 4), np.float32)
    vm[..., 0] = 1.0                                  # V = 1, B = 0 (the shaders take B = N)
    return SceneData(vertices=np.asarray(mesh.vertices, np.float32),
                     normals=np.asarray(mesh.vertex_normals, np.float32),
                     uv=np.asarray(mesh.visual.uv, np.float32), faces=np.asarray(mesh.faces, np.uint32),
                     vm=vm, environment=env, irradiance=irr, look=look, lights=lights or [],
                     residual_irradiance=None if residual is None else irradiance_map(residual))


def frame_alpha(ctx, look, settings, mesh=None) -> np.ndarray:
    mesh = card_mesh() if mesh is None else mesh
    viewer = HeadlessViewer(scene_data(mesh, look), size=SIZE, ctx=ctx)
    try:
        return viewer.linear(FRONT, settings)[..., 3]
    finally:
        viewer.release()


def pixel_card_points():
    """(H, W, 2) the card's (x, y) under each pixel centre (FRONT looks down −Z at z = 0 from 3),
    and the pixel's size in card units."""
    w, h = SIZE
    half = 3.0 * math.tan(math.radians(FOV) / 2)       # the half-height seen at distance 3
    x = ((np.arange(w) + 0.5) / w * 2 - 1) * half * w / h
    y = (1 - (np.arange(h) + 0.5) / h * 2) * half
    xx, yy = np.meshgrid(x, y)
    return np.stack([xx, yy], -1), 2 * half / h


def expected_cover(points, pixel, cut_low: bool):
    """(covered, decided): whether each pixel centre is on the card and not in a hole, and
    whether it is farther than 0.6 of a pixel from every cell edge (the decided ones)."""
    x, y = points[..., 0], points[..., 1]
    s, t = (x + 1) / 2 * CELLS, (1 - (y + 1) / 2) * CELLS      # cells from the texture's top left
    inside = (np.abs(x) < 1) & (np.abs(y) < 1)
    edge = 0.6 * pixel * CELLS / 2
    decided = (np.abs(s - np.round(s)) > edge) & (np.abs(t - np.round(t)) > edge)
    odd = (np.floor(s) + np.floor(t)) % 2 == 1
    return inside & ~(odd & cut_low), decided


@pytest.mark.parametrize("mode, albedo", [("vm", None), ("ao", 1.0), ("vm", 0.5), ("flat", 0.5),
                                          ("visibility", None)])
def test_holes_where_the_alpha_is_below_the_cutoff(ctx, mode, albedo, frame_artifacts):
    settings = ViewSettings(mode=mode, albedo=albedo, background=False, mipmaps=False)
    alpha = frame_alpha(ctx, card_look(card_mesh()), settings)
    points, pixel = pixel_card_points()
    want, decided = expected_cover(points, pixel, cut_low=True)
    with frame_artifacts(f"cutout-{mode}", want.astype(float), alpha):
        assert decided.sum() > 0.7 * decided.size
        np.testing.assert_array_equal(alpha[decided] > 0.5, want[decided])
    # the card's area seen face-on is (2 / pixel)² pixels; half of it is opaque
    area = (2 / pixel) ** 2
    assert abs((alpha > 0.5).sum() - 0.5 * area) < 0.01 * area


def test_filtered_alpha_is_the_bakes(ctx, frame_artifacts):
    """With LINEAR magnification the holes shrink and round off; the frame cuts where the bake's
    own lookup (baker.rays.passes.sample_alpha) of the texture at the pixel's UV is below 0.5,
    away from that contour (0.15 in alpha: under a pixel)."""
    from baker.rays.passes import AlphaTexture, sample_alpha

    settings = ViewSettings(mode="ao", albedo=1.0, background=False, mipmaps=False)
    alpha = frame_alpha(ctx, card_look(card_mesh(), mag_filter=LINEAR), settings)
    points, _ = pixel_card_points()
    inside = (np.abs(points[..., 0]) < 1) & (np.abs(points[..., 1]) < 1)
    uv = (points[inside] + 1) / 2
    baked = sample_alpha(AlphaTexture(checker_rgba()[..., 3], LINEAR), uv)
    clear = np.abs(baked - 0.5) > 0.15
    assert clear.mean() > 0.7 and (baked[clear] < 0.5).mean() > 0.3
    np.testing.assert_array_equal(alpha[inside][clear] > 0.5, baked[clear] >= 0.5)
    # the holes shrink: between a low and an opaque texel alpha reaches 0.5 at (0.5 − 0.3)/0.7
    # of the way, short of the cells' edge midway
    nearest = frame_alpha(ctx, card_look(card_mesh()), settings)
    assert (alpha > 0.5).sum() > (nearest > 0.5).sum() + 500


@pytest.mark.parametrize("mode, cutoff, cut_low", [("MASK", 0.5, True), ("BLEND", None, True),
                                                   ("OPAQUE", None, False), ("MASK", 0.25, False)])
def test_mask_blend_and_opaque(ctx, mode, cutoff, cut_low):
    """BLEND is drawn as MASK at 0.5 (as baked); OPAQUE never cuts; a cutoff below ALPHA_LOW
    keeps every cell."""
    alpha = frame_alpha(ctx, card_look(card_mesh(), mode, cutoff), ViewSettings(mode="vm", background=False,
                                                                               mipmaps=False))
    points, pixel = pixel_card_points()
    want, decided = expected_cover(points, pixel, cut_low)
    np.testing.assert_array_equal(alpha[decided] > 0.5, want[decided])


def test_factor_and_vertex_alpha_count(ctx):
    """Factor alpha 0.4 under a cutoff of 0.5 cuts the whole card; COLOR_0's alpha 0 on the left
    corners and 1 on the right (alpha (x + 1)/2 across the card) cuts its left half."""
    settings = ViewSettings(mode="vm", albedo=0.5, background=False, mipmaps=False)
    mesh = card_mesh()
    assert (frame_alpha(ctx, card_look(mesh, factor_alpha=0.4, texture=False), settings) == 0).all()
    whole = frame_alpha(ctx, card_look(mesh, "OPAQUE", texture=False), settings)
    half = frame_alpha(ctx, card_look(mesh, vertex_alpha=(mesh.vertices[:, 0] > 0).astype(float),
                                      texture=False), settings)
    x = pixel_card_points()[0][..., 0]
    assert (whole[np.abs(x) < 0.95] > 0.5).mean() > 0.5
    assert (half[(x < -0.02) & (whole > 0.5)] == 0).all()
    assert (half[(x > 0.02) & (whole > 0.5)] > 0.5).all()


@pytest.mark.parametrize("mode", ["vm", "reference"])
def test_a_grey_cut_look_is_its_grey(ctx, mode):
    """One untextured grey material (a uniform grey, as plain_look's) cut by COLOR_0's alpha is
    drawn per material with the grey variant: where drawn, the very radiance of its opaque
    twin's single draw (reference: the stored map, fetched at that grey by
    view_data.map_albedo, as it is; not times the grey again through BASE_COLOUR)."""
    mesh = card_mesh()
    settings = ViewSettings(mode=mode, albedo=None, background=False, mipmaps=False)
    frames = []
    for look in (card_look(mesh, "OPAQUE", texture=False),
                 card_look(mesh, vertex_alpha=(mesh.vertices[:, 0] > 0).astype(float), texture=False)):
        data = scene_data(mesh, look)
        data.shaded["reference"] = np.full((16, 16, 3), 0.25, np.float32)
        viewer = HeadlessViewer(data, size=SIZE, ctx=ctx)
        try:
            assert viewer.renderer.grey == pytest.approx(0.8)
            frames.append(viewer.linear(FRONT, settings))
        finally:
            viewer.release()
    whole, half = frames
    drawn = half[..., 3] > 0.5
    assert 0.3 < drawn.sum() / (whole[..., 3] > 0.5).sum() < 0.7
    np.testing.assert_array_equal(half[drawn], whole[drawn])


def test_no_cutouts_no_define(ctx):
    """A look without MASK or BLEND compiles the variants it compiled before: no CUTOUTS."""
    mesh = card_mesh()
    viewer = HeadlessViewer(scene_data(mesh, card_look(mesh, "OPAQUE")), size=(16, 16), ctx=ctx)
    try:
        viewer.linear(FRONT, ViewSettings(mode="vm", background=False))
        assert not viewer.renderer.cutouts
        prog, _ = viewer.renderer.mesh_program("vm", True)
        assert "alpha_cutoff" not in prog
        cut = HeadlessViewer(scene_data(mesh, card_look(mesh)), size=(16, 16), ctx=ctx)
        try:
            assert "alpha_cutoff" in cut.renderer.mesh_program("ao", False)[0]
        finally:
            cut.release()
    finally:
        viewer.release()


# -- the shadow of a cut card ------------------------------------------------------------------
HEIGHT = 1.0                                             # the card's height over the ground
SUN = np.array([2.0, 1.0, 0.0]) / math.sqrt(5.0)        # its shadow falls on x ∈ [−3, −1]
TOP = Camera(eye=(-2.0, 4.0, 0.01), target=(-2.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=50.0,
             near=1.0, far=6.0)


def card_over_ground(mode: str):
    """A 10 × 10 ground y = 0 (material 0, opaque grey) and the checker card at y = HEIGHT over
    x, z ∈ [−1, 1] facing up (material 1, `mode`), its UVs s = (x + 1)/2, v = (z + 1)/2."""
    import trimesh

    g = np.array([[-5, 0, -5], [5, 0, -5], [5, 0, 5], [-5, 0, 5]], float)
    c = np.array([[-1, HEIGHT, -1], [1, HEIGHT, -1], [1, HEIGHT, 1], [-1, HEIGHT, 1]], float)
    v = np.vstack([g, c])
    uv = np.column_stack([(v[:, 0] + 1) / 2, (v[:, 2] + 1) / 2])
    mesh = trimesh.Trimesh(vertices=v, faces=[[0, 2, 1], [0, 3, 2], [4, 6, 5], [4, 7, 6]], process=False,
                           visual=trimesh.visual.TextureVisuals(uv=uv))
    mesh.vertex_normals
    card = card_look(mesh, mode).materials[0]
    look = Look(material=np.array([0, 0, 1, 1], np.int32), colour_uv=uv.astype(np.float32),
                vertex_colour=np.ones((8, 4), np.float32),
                materials=[MaterialLook("ground", (0.7, 0.7, 0.7, 1.0), double_sided=True), card])
    return mesh, look


def ground_frame(ctx, mode: str) -> np.ndarray:
    env, residual, lights = synthetic.sun_sky([SUN], [(5.0, 5.0, 5.0)], radius_deg=0.5)
    mesh, look = card_over_ground(mode)
    viewer = HeadlessViewer(scene_data(mesh, look, env, residual, lights), size=SIZE, ctx=ctx)
    try:
        return viewer.linear(TOP, ViewSettings(mode="vm-lights", albedo=0.7, background=False, mipmaps=False))
    finally:
        viewer.release()


def test_the_shadow_of_a_cut_card_has_its_holes(ctx, frame_artifacts):
    cut, solid = ground_frame(ctx, "MASK"), ground_frame(ctx, "OPAQUE")
    # the ground point under each pixel centre (TOP looks straight down from y = 4 at (−2, 0))
    w, h = SIZE
    half = 4.0 * math.tan(math.radians(50.0) / 2)
    x = -2.0 + ((np.arange(w) + 0.5) / w * 2 - 1) * half
    z = ((np.arange(h) + 0.5) / h * 2 - 1) * half
    xx, zz = np.meshgrid(x, z)
    # where the line toward the sun meets the card: x + 2·HEIGHT, z
    s, t = (xx + 2 * HEIGHT + 1) / 2 * CELLS, (1 - (zz + 1) / 2) * CELLS
    under = (np.abs(xx + 2 * HEIGHT) < 0.95) & (np.abs(zz) < 0.95)
    far = (np.abs(xx + 2 * HEIGHT) > 1.1) | (np.abs(zz) > 1.1)
    pixel = 2 * half / h
    decided = under & (np.abs(s - np.round(s)) > 2 * pixel * CELLS / 2) & (np.abs(t - np.round(t)) > 2 * pixel * CELLS / 2)
    hole = (np.floor(s) + np.floor(t)) % 2 == 1
    lit, dark = np.median(solid[far, 0]), np.median(solid[under, 0])
    assert dark < 0.5 * lit                              # the opaque card's shadow is dark
    factor = (cut[..., 0] - dark) / (lit - dark)         # the sun's visibility on the ground
    with frame_artifacts("cutout-shadow", np.where(hole & under, 1.0, 0.0), factor):
        assert factor[decided & hole].min() > 0.95 and factor[decided & ~hole].max() < 0.05
        assert abs(factor[under].mean() - 0.5) < 0.03   # lit over the holes' share of the card
        np.testing.assert_allclose(cut[far, 0], solid[far, 0], rtol=1e-6)


def test_read_look_gives_the_bakes_cutoffs(tmp_path):
    """baker.gltf.readback.read_look: MASK keeps its alphaCutoff, BLEND is MASK at 0.5 (said in
    one line), OPAQUE 0; as baker.gltf.materials.cutouts gives the bake's rays."""
    import trimesh

    from baker.gltf.readback import load_bundle_mesh, read_look

    def quad(x, mode, cutoff=None):
        mesh = trimesh.Trimesh([[x, 0, 0], [x + 1, 0, 0], [x + 1, 1, 0], [x, 1, 0]], [[0, 1, 2], [0, 2, 3]],
                               process=False)
        mesh.visual = trimesh.visual.TextureVisuals(uv=[[0, 0], [1, 0], [1, 1], [0, 1]],
                                                    material=trimesh.visual.material.PBRMaterial(
                                                        name=mode.lower(), baseColorFactor=[200, 200, 200, 255],
                                                        alphaMode=mode, alphaCutoff=cutoff))
        return mesh

    path = tmp_path / "quads.glb"
    path.write_bytes(trimesh.Scene([quad(0, "MASK", 0.3), quad(2, "BLEND"), quad(4, "OPAQUE")]).export(file_type="glb"))
    said = []
    look = read_look(path, load_bundle_mesh(path), report=said.append)
    got = {m.name: (m.alpha_mode, m.alpha_cutoff) for m in look.materials}
    assert got == {"mask": ("MASK", pytest.approx(0.3)), "blend": ("BLEND", 0.5), "opaque": ("OPAQUE", 0.0)}
    assert look.cutouts and len(said) == 1 and "BLEND material blend drawn as MASK at alpha 0.5" in said[0]
