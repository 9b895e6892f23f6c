"""Rays pass cut-outs (glTF alphaMode MASK, BLEND as MASK at 0.5) and, with --ignore-backfaces,
the backs of faces (baker.rays.passes, baker.rays.raytrace.Occluder's rounds).

The exact answer for a cut-out is the same surface with its holes cut in the geometry: traced
with the same rays (same points, texel ids and seed) the two give the same V, up to the rays
that graze a hole's edge; the tolerance is the ray count's (tests/baker/rays/test_visibility.py).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from PIL import Image

from baker.gltf.materials import cutouts
from baker.meshes.load import load_mesh
from baker.rays.passes import RayPasses, ray_passes, sample_alpha, AlphaTexture, REPEAT, CLAMP, MIRROR
from baker.rays.raytrace import Occluder
from baker.rays.visibility import RaySettings, visibility_at_points
from baker.bundle.read import read_bundle
from viewer.cli import main

CELLS, TEXELS = 8, 4           # an 8 × 8 checkerboard, 4 × 4 texels a cell
HEIGHT = 0.25                  # the card above the ground


def checker_alpha() -> np.ndarray:
    """(32, 32) alpha, row 0 = the image's top (glTF t = 0): cell (row i, column j) opaque
    where i + j is even."""
    i = np.arange(CELLS * TEXELS) // TEXELS
    return ((i[:, None] + i[None, :]) % 2 == 0).astype(np.float32)


def card(alpha_mode="MASK", factor_alpha=255, texture=True) -> trimesh.Trimesh:
    """The 2 × 2 card at y = HEIGHT over x, z ∈ [−1, 1], facing down to the ground, its glTF UV
    s = (x + 1)/2, t = (z + 1)/2 (trimesh stores v = 1 − t)."""
    x = np.array([-1.0, 1.0, 1.0, -1.0])
    z = np.array([-1.0, -1.0, 1.0, 1.0])
    v = np.column_stack([x, np.full(4, HEIGHT), z])
    uv = np.column_stack([(x + 1) / 2, 1 - (z + 1) / 2])
    image = None
    if texture:
        rgba = np.full((CELLS * TEXELS, CELLS * TEXELS, 4), 255, np.uint8)
        rgba[..., 3] = (checker_alpha() * 255).astype(np.uint8)
        image = Image.fromarray(rgba, "RGBA")
    material = trimesh.visual.material.PBRMaterial(
        name="card", baseColorFactor=[255, 255, 255, factor_alpha], baseColorTexture=image,
        alphaMode=alpha_mode, alphaCutoff=0.5 if alpha_mode == "MASK" else None)
    mesh = trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)   # normal −Y: down
    mesh.visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
    return mesh


def ground(size=20.0) -> trimesh.Trimesh:
    s = size / 2
    mesh = trimesh.Trimesh([[-s, 0, -s], [-s, 0, s], [s, 0, s], [s, 0, -s]], [[0, 1, 2], [0, 2, 3]],
                           process=False)
    mesh.visual = trimesh.visual.TextureVisuals(
        uv=[[0, 0], [0, 1], [1, 1], [1, 0]],
        material=trimesh.visual.material.PBRMaterial(name="ground", baseColorFactor=[128] * 4))
    return mesh


def holed_card() -> trimesh.Trimesh:
    """The card's opaque cells as geometry: cell (i, j) covers t ∈ [i/8, (i+1)/8] (z) and
    s ∈ [j/8, (j+1)/8] (x)."""
    quads = []
    for i in range(CELLS):
        for j in range(CELLS):
            if (i + j) % 2:
                continue
            x0, x1 = -1 + 2 * j / CELLS, -1 + 2 * (j + 1) / CELLS
            z0, z1 = -1 + 2 * i / CELLS, -1 + 2 * (i + 1) / CELLS
            quads.append(trimesh.Trimesh([[x0, HEIGHT, z0], [x1, HEIGHT, z0], [x1, HEIGHT, z1],
                                          [x0, HEIGHT, z1]], [[0, 1, 2], [0, 2, 3]], process=False))
    return trimesh.util.concatenate(quads)


def glb(path, *meshes):
    path.write_bytes(trimesh.Scene(list(meshes)).export(file_type="glb"))
    return path


def ground_points(k, rng):
    p = np.zeros((k, 3))
    p[:, [0, 2]] = rng.uniform(-0.9, 0.9, size=(k, 2))
    return p


def trace(occ, p, rays=256):
    up = np.broadcast_to([0.0, 1.0, 0.0], p.shape).copy()
    return visibility_at_points(occ, p, up, up, np.arange(len(p)),
                                RaySettings(rays=rays, weighting="uniform", threads=1), len(p))


def occluder_of(path, ignore_backfaces=False):
    mesh = load_mesh(path)
    passes = ray_passes(cutouts(mesh), None, ignore_backfaces, len(mesh.faces))
    return Occluder(mesh.vertices, mesh.faces, threads=1, passes=passes), passes


def test_checkerboard_cutouts_give_the_ground_the_holed_planes_v(tmp_path, rng):
    k, n = 300, 256
    p = ground_points(k, rng)
    occ, passes = occluder_of(glb(tmp_path / "card.glb", ground(), card()))
    assert passes is not None and np.count_nonzero(passes.cutoff > 0) == 2
    cut = trace(occ, p, n).visibility
    holes = trimesh.util.concatenate([ground(), holed_card()])
    exact = trace(Occluder(holes.vertices, holes.faces, threads=1), p, n).visibility
    # the same rays: only those that graze a cell's edge (within float32 of it) may differ
    sd = np.sqrt(exact * (1 - exact) / n)
    assert np.all(np.abs(cut - exact) <= np.maximum(5 * sd, 1.5 / n))
    assert abs(cut.mean() - exact.mean()) < 5 * np.sqrt(0.25 / (n * k))
    assert np.mean(cut == exact) > 0.95
    # negative control: the card without its holes occludes more
    solid = trimesh.util.concatenate([ground(), card(texture=False)])
    closed = trace(Occluder(solid.vertices, solid.faces, threads=1), p, n).visibility
    assert closed.mean() < exact.mean() - 0.1
    assert occ.unfinished == 0


@pytest.mark.parametrize("mode, factor, passes_all", [("MASK", 100, True), ("MASK", 200, False),
                                                      ("BLEND", 100, True), ("OPAQUE", 0, False)])
def test_the_factor_alone_cuts_out_against_the_cutoff(tmp_path, rng, mode, factor, passes_all):
    """No texture: alpha = baseColorFactor's (100/255 < 0.5 passes, 200/255 does not); BLEND
    is MASK at 0.5; OPAQUE never passes whatever its alpha (and makes no rounds at all)."""
    p = ground_points(50, rng)
    occ, passes = occluder_of(glb(tmp_path / "c.glb", ground(), card(mode, factor, texture=False)))
    v = trace(occ, p, 64).visibility
    bare = ground()
    free = trace(Occluder(bare.vertices, bare.faces, threads=1), p, 64).visibility
    if passes_all:
        np.testing.assert_array_equal(v, free)
    else:
        assert v.mean() < free.mean() - 0.3
    if mode == "OPAQUE":
        assert passes is None and occ.passes is None


def test_a_blend_material_is_said_in_one_line(tmp_path, capsys):
    path = glb(tmp_path / "b.glb", ground(), card("BLEND"))
    out = tmp_path / "b.vm"
    assert main(["bake", str(path), "-o", str(out), "--resolution", "32", "--rays", "16"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if "BLEND" in line]
    assert lines == ["1 BLEND material baked as MASK at alphaCutoff 0.5 (a ray passes or stops)"]
    assert json.loads((out / "bake.json").read_text())["cutout_faces"] == 2


def test_sampling_wraps_and_filters_as_gl(rng):
    """Texel centres read their own value (nearest and bilinear); REPEAT, CLAMP_TO_EDGE and
    MIRRORED_REPEAT fold u as GL does; bilinear halfway between two texels is their mean."""
    a = rng.random((4, 8)).astype(np.float32)
    r, c = np.meshgrid(np.arange(4), np.arange(8), indexing="ij")
    uv = np.column_stack([((c + 0.5) / 8).ravel(), (1 - (r + 0.5) / 4).ravel()])
    for mag in (9728, 9729):
        np.testing.assert_allclose(sample_alpha(AlphaTexture(a, mag), uv), a.ravel(), atol=1e-6)
    row = 1 - 0.5 / 4                                    # the top row's centre (v up)

    def at(mode, u, mag=9728):
        return sample_alpha(AlphaTexture(a, mag, wrap_s=mode), np.array([[u, row]]))[0]

    assert at(REPEAT, 1.3) == a[0, 2] and at(REPEAT, -0.7) == a[0, 2]
    assert at(MIRROR, 1.3) == a[0, 5] and at(MIRROR, 0.3) == a[0, 2]
    assert at(CLAMP, 5.0) == a[0, 7] and at(CLAMP, -3.0) == a[0, 0]
    assert at(REPEAT, 1.0 / 8, 9729) == pytest.approx((a[0, 0] + a[0, 1]) / 2)
    assert at(REPEAT, 0.0, 9729) == pytest.approx((a[0, 7] + a[0, 0]) / 2)     # wraps around
    assert at(CLAMP, 0.0, 9729) == pytest.approx(a[0, 0])


def shell(inward: bool) -> trimesh.Trimesh:
    s = trimesh.creation.icosphere(subdivisions=2)
    if inward:
        s.invert()
    return s


def test_ignore_backfaces_sees_out_of_a_one_sided_shell_from_inside(rng):
    """From inside an outward shell every ray meets a back face: V = 0 normally, 1 with the
    option; from outside (floor point under a shell) the front faces still occlude."""
    sphere = shell(False)
    inside = rng.uniform(-0.3, 0.3, size=(40, 3))
    up = np.broadcast_to([0.0, 1.0, 0.0], inside.shape).copy()
    settings = RaySettings(rays=64, weighting="uniform", threads=1)

    def v(occ, p):
        return visibility_at_points(occ, p, up[:len(p)], up[:len(p)], np.arange(len(p)), settings,
                                    len(p)).visibility

    plain = Occluder(sphere.vertices, sphere.faces, threads=1)
    backs = Occluder(sphere.vertices, sphere.faces, threads=1,
                     passes=ray_passes(None, None, True, len(sphere.faces)))
    np.testing.assert_array_equal(v(plain, inside), 0.0)
    np.testing.assert_array_equal(v(backs, inside), 1.0)
    # outside, below the shell: the shell's front (lower) faces occlude the same with or without
    below = np.column_stack([rng.uniform(-0.3, 0.3, 40), np.full(40, -1.5), rng.uniform(-0.3, 0.3, 40)])
    np.testing.assert_array_equal(v(backs, below), v(plain, below))
    assert v(plain, below).mean() < 0.9
    # an inward shell: from inside its faces are fronts, so the option changes nothing
    inward = shell(True)
    inner = Occluder(inward.vertices, inward.faces, threads=1,
                     passes=ray_passes(None, None, True, len(inward.faces)))
    np.testing.assert_array_equal(v(inner, inside), 0.0)
    # double-sided faces have no back: they occlude from both sides
    two = Occluder(sphere.vertices, sphere.faces, threads=1,
                   passes=ray_passes(None, np.ones(len(sphere.faces), bool), True, len(sphere.faces)))
    assert two.passes is None
    np.testing.assert_array_equal(v(two, inside), 0.0)


def test_rounds_are_bounded(rng):
    """Stacked cut-out cards beyond max_rounds: the rays left count as occluded, and are
    counted."""
    quads = [trimesh.Trimesh([[-5, y, -5], [5, y, -5], [5, y, 5], [-5, y, 5]], [[0, 1, 2], [0, 2, 3]],
                             process=False) for y in np.arange(1, 6)]
    stack = trimesh.util.concatenate(quads)
    m = len(stack.faces)
    passes = RayPasses(cutoff=np.full(m, 0.5, np.float32), corner_alpha=np.zeros((m, 3), np.float32),
                       corner_uv=np.zeros((m, 3, 2), np.float32), texture=np.full(m, -1, np.int32),
                       max_rounds=3)
    occ = Occluder(stack.vertices, stack.faces, threads=1, passes=passes)
    o = np.tile([0.3, 0.0, 0.1], (10, 1))
    d = np.tile([0.0, 1.0, 0.0], (10, 1))
    assert occ.occluded(o, d).all() and occ.unfinished == 10
    many = Occluder(stack.vertices, stack.faces, threads=1,
                    passes=RayPasses(**{**passes.__dict__, "max_rounds": 6, "_maybe": None}))
    assert not many.occluded(o, d).any() and many.unfinished == 0
    # within max_distance: a ray that stops before the next card is free after one pass
    assert not occ.occluded(o, d, max_distance=1.5).any()


def test_vismap_bake_ignore_backfaces(tmp_path):
    """`vismap bake --ignore-backfaces`: a card inside a one-sided outward sphere sees only the
    sphere's backs, so it is closed (V = 0) by default and open (V = 1) with the flag, while the
    sphere's outside is open either way; bake.json's settings record the flag."""
    sphere = shell(False)
    sphere.apply_scale(3.0)
    inner = trimesh.Trimesh([[-1, 0, -1], [-1, 0, 1], [1, 0, 1], [1, 0, -1]], [[0, 1, 2], [0, 2, 3]],
                            process=False)
    path = tmp_path / "inside.glb"
    path.write_bytes(trimesh.Scene([sphere, inner]).export(file_type="glb"))
    v = {}
    for name, extra in (("plain", []), ("backs", ["--ignore-backfaces"])):
        out = tmp_path / f"{name}.vm"
        assert main(["bake", str(path), "-o", str(out), "--resolution", "48", "--rays", "32",
                     "--uv", "atlas", "--quiet", *extra]) == 0
        b = read_bundle(out)
        v[name] = b.visibility[b.coverage]
        assert b.meta["settings"]["rays"]["ignore_backfaces"] is bool(extra)
    closed = v["plain"] < 0.05
    assert 0.02 < closed.mean() < 0.5                          # the card's texels
    # everything open with the flag (the outside's few grazing rays into neighbouring facets
    # of the low-poly sphere aside: V ≥ 0.9, as without it)
    assert v["backs"].min() > 0.9 and v["backs"].mean() > 0.98
    assert np.sort(v["plain"][~closed])[0] > 0.9


@pytest.mark.slow
def test_a_cluster_bake_of_cutouts_gives_the_local_bytes(tmp_path):
    """The passes travel to the workers (DaskRunner scatters them): the same V and B."""
    from bake_runs import local_cluster
    from baker.pipeline.bake import BakeSettings, bake_mesh
    from baker.rays.cluster import DaskRunner

    path = glb(tmp_path / "card.glb", ground(), card())
    settings = BakeSettings(resolution=32, rays=RaySettings(rays=32, ignore_backfaces=True))
    local = bake_mesh(path, settings)
    with local_cluster(1) as (client, _):
        remote = bake_mesh(path, settings, runner=DaskRunner(client), tile_texels=256)
    assert local.meta["cutout_faces"] == remote.meta["cutout_faces"] == 2
    np.testing.assert_array_equal(local.visibility, remote.visibility)
    np.testing.assert_array_equal(local.bent, remote.bent)


@pytest.mark.parametrize("material", [{"alphaMode": "SOMETIMES"},
                                      {"alphaMode": "MASK", "alphaCutoff": "half"},
                                      {"alphaMode": "MASK", "alphaCutoff": -1}])
def test_a_malformed_alpha_mode_is_one_line(tmp_path, capsys, material):
    from surfaces import normal_mapped_plane_gltf

    path = normal_mapped_plane_gltf(tmp_path / "bad.gltf", None)
    doc = json.loads(path.read_text())
    doc["materials"][0].update(material)
    path.write_text(json.dumps(doc))
    assert main(["bake", str(path), "-o", str(tmp_path / "bad.vm"), "--resolution", "16",
                 "--rays", "8", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "material 0 is malformed" in err[0] and "Traceback" not in err[0]


def test_the_tiles_key_sees_the_passes():
    """A checkpoint of a bake with other cut-outs (or none) is not resumed: the passes are in
    the occluder's key; without passes the key is today's."""
    from baker.rays.tiles import TileJob

    mesh = trimesh.util.concatenate([ground(), holed_card()])
    m = len(mesh.faces)

    def job(passes):
        return TileJob(mesh.vertices, mesh.faces, np.arange(4), None, RaySettings(), 16, 4,
                       passes=passes)

    a = ray_passes(None, None, True, m)
    b = ray_passes(None, np.arange(m) % 2 == 0, True, m)
    keys = {job(None).mesh_key, job(a).mesh_key, job(b).mesh_key}
    assert len(keys) == 3
    plain = TileJob(mesh.vertices, mesh.faces, np.arange(4), None, RaySettings(), 16, 4)
    assert plain.mesh_key == job(None).mesh_key
