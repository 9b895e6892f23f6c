"""High-poly onto low-poly (baker.pipeline.projection): a flat LOW plane over a HIGH plane with a
bump gives, at every texel, the V and B of HIGH baked at the projected point (found here by brute
force: the HIGH triangle under the texel in the xz plane), the normal map decodes to HIGH's
normal there, misses keep LOW's own bake and are marked, a cage gives the normal projection's
result."""

from __future__ import annotations

import numpy as np
import pytest

from baker.bundle.read import read_bundle
from baker.common.errors import UserError
from baker.meshes.load import load_mesh
from baker.meshes.tangents import corner_tangents
from baker.pipeline import projection
from baker.pipeline.projection import _subset
from baker.pipeline.bake import BakeSettings, bake_mesh, prepare_mesh
from baker.rays.raytrace import Occluder, origin_offset
from baker.rays.visibility import RaySettings, visibility_at_points
from baker.texels.gbuffer import GBuffer
from baker.texels.rasterizer import rasterize
from baker.texels.tangent_space import texel_frames, to_object_space
from surfaces import bump_plane, flat_plane, grid_chart, write_obj

RES, RAYS, HEIGHT = 48, 32, 0.3


def low_plane(path, height=HEIGHT, offset=0.0):
    return flat_plane(path, height + offset)


def up(s, t):
    return np.broadcast_to([0.0, 1.0, 0.0], s.shape + (3,))


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("projection")
    high = bump_plane(tmp / "high.obj")
    return {"low": low_plane(tmp / "low.obj"), "high": high, "cage": low_plane(tmp / "cage.obj", offset=0.2),
            "tmp": tmp}


def settings(**kw):
    return BakeSettings(resolution=RES, rays=RaySettings(rays=RAYS, seed=3), **kw)


def brute_force(scene, s, flat_only=False):
    """(LOW's G-buffer, HIGH, HIGH's G-buffer of LOW's texels): each texel's point dropped
    straight down onto the HIGH triangle that holds it in xz (flat_only: LOW's texels at
    y = HEIGHT only, the G-buffer cut to them)."""
    low, _ = prepare_mesh(scene["low"], s)
    g = rasterize(low, RES)
    if flat_only:
        g = _subset(g, np.flatnonzero(np.abs(g.geometry()[0][:, 1] - HEIGHT) < 1e-6))
    high = load_mesh(scene["high"], crease_angle=s.crease_angle)
    p = g.geometry()[0][:, [0, 2]]
    tri = np.asarray(high.vertices)[np.asarray(high.faces)][:, :, [0, 2]]       # (m, 3, 2)
    a, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    w = p[:, None, :] - a[None]                                                 # (k, m, 2)
    b1 = (w[..., 0] * e2[:, 1] - w[..., 1] * e2[:, 0]) / det
    b2 = (e1[:, 0] * w[..., 1] - e1[:, 1] * w[..., 0]) / det
    inside = (b1 >= -1e-12) & (b2 >= -1e-12) & (b1 + b2 <= 1 + 1e-12)
    assert inside.any(axis=1).all()
    face = inside.argmax(axis=1)
    rows = np.arange(len(p))
    hg = GBuffer(RES, g.texels, face.astype(np.int32), np.stack([b1[rows, face], b2[rows, face]], 1),
                 g.texel_coverage, high, high.face_normals)
    return g, high, hg


def test_projected_texels_are_high_baked_there(scene):
    s = settings(ray_distance="0.35", ray_distance_unit="mesh")
    result = bake_mesh(scene["low"], s, high=scene["high"])
    g, high, hg = brute_force(scene, s)
    position, normal, geo = hg.geometry(inset=origin_offset(high.vertices))
    want = visibility_at_points(Occluder(high.vertices, high.faces), position, normal, geo, g.texels,
                                s.rays, RES * RES)
    got_v = result.visibility.reshape(-1)[g.texels]
    got_b = result.bent.reshape(-1, 3)[g.texels]
    assert (result.projection.reshape(-1)[g.texels] == 1).all()
    assert result.meta["projection"]["kept_low"] == 0
    assert np.array_equal(got_v, want.visibility)
    np.testing.assert_allclose(got_b, want.bent, atol=1e-6)
    assert got_v.min() < 0.95          # the bump's foot is occluded: not a trivially open scene
    # the normal map: HIGH's shading normal there, object space (the writer's input)
    np.testing.assert_allclose(result.normal.reshape(-1, 3)[g.texels], hg.geometry()[1], atol=1e-9)
    assert np.degrees(np.arccos(hg.geometry()[1][:, 1].min())) > 20      # tilted normals


def test_short_distance_misses_keep_low_own(scene):
    """With 0.1 below LOW, only the bump's top (h ≥ 0.2) is found: the rest keep LOW's own
    bake (an open plane), and are counted and marked."""
    s = settings(ray_distance="0.1", ray_distance_unit="mesh")
    result = bake_mesh(scene["low"], s, high=scene["high"])
    own = bake_mesh(scene["low"], s)
    g, high, hg = brute_force(scene, s)
    h = hg.geometry()[0][:, 1]
    mark = result.projection.reshape(-1)[g.texels]
    clear = np.abs(h - (HEIGHT - 0.1)) > 1e-6
    assert np.array_equal(mark[clear] == 1, h[clear] >= HEIGHT - 0.1)
    assert 0 < mark.sum() < len(mark) / 2
    assert result.meta["projection"]["kept_low"] == int((mark == 0).sum())
    miss = mark == 0
    assert np.array_equal(result.visibility.reshape(-1)[g.texels][miss],
                          own.visibility.reshape(-1)[g.texels][miss])
    assert np.array_equal(result.bent.reshape(-1, 3)[g.texels][miss],
                          own.bent.reshape(-1, 3)[g.texels][miss])
    # and the normal map keeps LOW's own normal there
    assert np.allclose(result.normal.reshape(-1, 3)[g.texels][miss], [0, 1, 0])


def test_front_and_back_distances(scene):
    """The nearer hit within FRONT outward, BACK inward: HIGH lies below LOW, so a long FRONT
    with a short BACK finds nothing; relative distances are in LOW's diagonals (√2 here)."""
    outward = bake_mesh(scene["low"], settings(ray_distance="1,0.01", ray_distance_unit="mesh"),
                        high=scene["high"])
    assert outward.meta["projection"]["projected"] == 0
    relative = bake_mesh(scene["low"], settings(ray_distance="0.25"), high=scene["high"])
    assert relative.meta["projection"]["back"] == pytest.approx(0.25 * np.sqrt(2))
    assert relative.meta["projection"]["kept_low"] == 0


def test_cage_matches_normal_projection(scene):
    """A cage 0.2 above LOW along its normals, rays from it toward LOW and 0.35 past it: the
    normal projection's result, bit for bit."""
    s = settings(ray_distance="0.35", ray_distance_unit="mesh")
    plain = bake_mesh(scene["low"], s, high=scene["high"])
    caged = bake_mesh(scene["low"], s, high=scene["high"], cage=scene["cage"])
    assert np.array_equal(caged.visibility, plain.visibility)
    np.testing.assert_allclose(caged.bent, plain.bent, atol=1e-6)
    np.testing.assert_allclose(caged.normal, plain.normal, atol=1e-9)
    assert caged.meta["projection"]["cage"]["path"] == "cage.obj"


def test_cage_of_other_topology_refused(scene, tmp_path):
    P, N, UV, F = grid_chart(3, 3, lambda s, t: np.stack([s, np.full_like(s, 0.5), t], -1), up,
                             lambda s, t: np.stack([s, t], -1))
    other = write_obj(tmp_path / "other.obj", P, UV, F, N)
    with pytest.raises(UserError, match="the cage has 18 triangles, LOW has 32"):
        bake_mesh(scene["low"], settings(), high=scene["high"], cage=other)
    shuffled = tmp_path / "shuffled.obj"
    text = scene["cage"].read_text().splitlines()
    faces = [t for t in text if t.startswith("f ")]
    shuffled.write_text("\n".join([t for t in text if not t.startswith("f ")] + faces[::-1]) + "\n")
    with pytest.raises(UserError, match="the cage's faces are not LOW's"):
        bake_mesh(scene["low"], settings(), high=scene["high"], cage=shuffled)


@pytest.mark.parametrize("text", ["", "a", "1,2,3", "0", "0,0", "-1", "nan", "inf,1"])
def test_ray_distance_refused(text):
    with pytest.raises(UserError, match="--ray-distance"):
        projection.parse_ray_distance(text)


def test_ray_distance_forms():
    assert projection.parse_ray_distance("0.5") == (0.5, 0.5)
    assert projection.parse_ray_distance("0.5,0") == (0.5, 0.0)


def test_normal_map_decodes_to_high_normal(scene, tmp_path):
    """normal.png, decoded with LOW's frames (MikkTSpace TANGENT, as mesh.glb carries), is HIGH's
    normal at the projected point within the 16-bit step; mesh.glb names it normalTexture."""
    import json

    from baker.common.images import read_image
    import struct

    from viewer.cli import main

    out = tmp_path / "low.vm"
    assert main(["bake", str(scene["low"]), "--from", str(scene["high"]), "-o", str(out),
                 "--resolution", str(RES), "--rays", str(RAYS), "--seed", "3", "--ray-distance",
                 "0.35", "--ray-distance-unit", "mesh", "--quiet"]) == 0
    s = settings()
    g, high, hg = brute_force(scene, s)
    low, _ = prepare_mesh(scene["low"], s)
    pixels, _ = read_image(out / "normal.png")
    assert pixels.shape == (RES, RES, 3)
    frames = texel_frames(low, corner_tangents(low.vertices, low.normals, low.faces, low.uvs[low.faces]), RES)
    decoded = to_object_space(2.0 * pixels.astype(np.float64) - 1.0, frames).reshape(-1, 3)[g.texels]
    np.testing.assert_allclose(decoded, hg.geometry()[1], atol=4 / 65535)
    # the tangent-space bent normals fit LOW's frames too: they decode to the object-space B
    bent_t, _ = read_image(out / "bent_normals_tangent.png")
    bent = to_object_space(2.0 * bent_t.astype(np.float64) - 1.0, frames).reshape(-1, 3)[g.texels]
    b_obj = read_bundle(out).bent.reshape(-1, 3)[g.texels]
    np.testing.assert_allclose(bent, b_obj, atol=4 / 65535)
    assert np.degrees(np.arccos(np.clip(b_obj[:, 1], -1, 1))).max() > 20     # HIGH's, not LOW's
    data = (out / "mesh.glb").read_bytes()
    (length,) = struct.unpack("<I", data[12:16])
    doc = json.loads(data[20:20 + length])
    material = doc["materials"][0]
    assert material["normalTexture"] == {"index": 1, "texCoord": 0}
    assert doc["images"][doc["textures"][1]["source"]]["name"] == "vismap_normal"
    meta = json.loads((out / "bake.json").read_text())
    assert meta["projection"]["high"]["path"] == "high.obj"


def _glb(path, parts):
    """A GLB of named nodes: parts = [(name, P, UV, F)]."""
    import trimesh

    scene = trimesh.Scene()
    for name, P, UV, F in parts:
        mesh = trimesh.Trimesh(P, F, process=False,
                               visual=trimesh.visual.TextureVisuals(uv=UV))
        scene.add_geometry(mesh, node_name=name, geom_name=name)
    path.write_bytes(scene.export(file_type="glb"))
    return path


@pytest.fixture(scope="module")
def close_parts(tmp_path_factory):
    """Two LOW/HIGH pairs, A and B = A moved (0.9, 0.15, 0), so close that without names A's
    texels near x = 1 find B's HIGH (0.15 below, nearer than A's) and B's HIGH shades A's;
    their LOW UVs apart (A in u < 0.5, B in u > 0.5).  Files of both, and of each alone."""
    tmp = tmp_path_factory.mktemp("by-name")
    shift = np.array([0.9, 0.15, 0.0])

    def surface(s, t):
        x, z = -0.1 + 1.2 * s, -0.1 + 1.2 * t
        return np.stack([x, 0.25 * np.exp(-((x - 0.5) ** 2 + (z - 0.5) ** 2) / 0.03), z], -1)

    lp, _, luv, lf = grid_chart(4, 4, lambda s, t: np.stack([s, np.full_like(s, HEIGHT), t], -1), up,
                                lambda s, t: np.stack([0.05 + 0.4 * s, 0.05 + 0.9 * t], -1))
    hp, _, huv, hf = grid_chart(30, 30, surface, up, lambda s, t: np.stack([s, t], -1))
    parts = {"A_low": (lp, luv, lf), "B_low": (lp + shift, luv + [0.5, 0.0], lf),
             "A_high": (hp, huv, hf), "B_high": (hp + shift, huv, hf)}
    files = {name: _glb(tmp / f"{name}.glb", [(name, *parts[name])]) for name in parts}
    files["low"] = _glb(tmp / "low.glb", [(n, *parts[n]) for n in ("A_low", "B_low")])
    files["high"] = _glb(tmp / "high.glb", [(n, *parts[n]) for n in ("A_high", "B_high")])
    return files


def test_by_name_equals_exploded(close_parts):
    """--match-by-name on the close parts gives, at A's texels, the bake of A alone onto A's
    HIGH alone (the parts infinitely far apart), and at B's, B's: bit for bit.  Without names
    the parts project onto and shade each other."""
    f = close_parts
    s = settings(ray_distance="0.35", ray_distance_unit="mesh", match_by_name=True)
    named = bake_mesh(f["low"], s, high=f["high"])
    assert named.meta["projection"]["kept_low"] == 0
    plain = bake_mesh(f["low"], settings(ray_distance="0.35", ray_distance_unit="mesh"), high=f["high"])
    differ = np.zeros(named.visibility.shape, bool)
    for part in "AB":
        alone = bake_mesh(f[f"{part}_low"], settings(ray_distance="0.35", ray_distance_unit="mesh"),
                          high=f[f"{part}_high"])
        mask = alone.coverage
        assert mask.sum() > 500
        assert np.array_equal(named.visibility[mask], alone.visibility[mask])
        assert np.array_equal(named.bent[mask], alone.bent[mask])
        assert np.array_equal(named.normal[mask], alone.normal[mask])
        differ |= mask & (plain.visibility != alone.visibility)
    assert differ.sum() > 50


def test_by_name_needs_named_parts(scene):
    with pytest.raises(UserError, match="--match-by-name: LOW .* has no named parts"):
        bake_mesh(scene["low"], settings(match_by_name=True), high=scene["high"])


def test_gltf_asset_gets_the_normal_texture(close_parts, tmp_path):
    """A glTF LOW keeps its document; every baked material gets normal.png as normalTexture
    (the glTF-Validator checks the file at the session's end); directx flips the green only."""
    import json
    import struct

    from baker.common.images import read_image
    from viewer.cli import main

    for convention in ("opengl", "directx"):
        out = tmp_path / f"{convention}.vm"
        assert main(["bake", str(close_parts["low"]), "--from", str(close_parts["high"]), "-o",
                     str(out), "--match-by-name", "--resolution", "32", "--rays", "8",
                     "--ray-distance", "0.35", "--ray-distance-unit", "mesh",
                     "--normal-convention", convention, "--quiet"]) == 0
        data = (out / "mesh.glb").read_bytes()
        (length,) = struct.unpack("<I", data[12:16])
        doc = json.loads(data[20:20 + length])
        names = {t.get("name"): i for i, t in enumerate(doc["textures"])}
        materials = {p["material"] for m in doc["meshes"] for p in m["primitives"]}
        assert materials and all(doc["materials"][m]["normalTexture"]["index"] == names["vismap_normal"]
                                 for m in materials)
        assert {n["name"] for n in doc["nodes"]} >= {"A_low", "B_low"}
    gl, _ = read_image(tmp_path / "opengl.vm" / "normal.png")
    dx, _ = read_image(tmp_path / "directx.vm" / "normal.png")
    assert np.array_equal(gl[..., [0, 2]], dx[..., [0, 2]])
    assert np.abs(gl[..., 1] - (1 - dx[..., 1])).max() <= 1.5 / 65535
    assert np.abs(gl[..., 1] - 0.5).max() > 0.05


def test_low_occludes_adds_low_other_parts(scene, tmp_path):
    """--low-occludes: LOW's other connected pieces (a wall beside the plane) occlude the
    plane's projected points too, its own piece (the plane above HIGH) never: V and B are
    those of HIGH plus the wall at the brute-force points; without the flag the wall is not
    seen."""
    P, N, UV, F = grid_chart(4, 4, lambda s, t: np.stack([s, np.full_like(s, HEIGHT), t], -1), up,
                             lambda s, t: np.stack([0.05 + 0.4 * s, 0.05 + 0.9 * t], -1))
    wall = grid_chart(4, 4, lambda s, t: np.stack([np.full_like(s, 1.3), 0.6 * s, t], -1),
                      lambda s, t: np.broadcast_to([-1.0, 0.0, 0.0], s.shape + (3,)),
                      lambda s, t: np.stack([0.55 + 0.4 * s, 0.05 + 0.9 * t], -1), offset=len(P))
    low = write_obj(tmp_path / "low_wall.obj", np.concatenate([P, wall[0]]),
                    np.concatenate([UV, wall[2]]), np.concatenate([F, wall[3]]),
                    np.concatenate([N, wall[1]]))
    pair = {"low": low, "high": scene["high"]}
    s = settings(ray_distance="0.35", ray_distance_unit="mesh", low_occludes=True)
    with_wall = bake_mesh(low, s, high=scene["high"])
    assert with_wall.meta["projection"]["low_occludes"] is True
    without = bake_mesh(low, settings(ray_distance="0.35", ray_distance_unit="mesh"), high=scene["high"])
    g, high, hg = brute_force(pair, s, flat_only=True)
    lowm, _ = prepare_mesh(low, s)
    walls = np.flatnonzero(np.asarray(lowm.vertices)[np.asarray(lowm.faces)][:, :, 0].min(axis=1) > 1.2)
    assert len(walls) == 32
    occluder = Occluder(np.concatenate([high.vertices, lowm.vertices]),
                        np.concatenate([high.faces, np.asarray(lowm.faces)[walls] + len(high.vertices)]))
    position, normal, geo = hg.geometry(inset=origin_offset(high.vertices))
    want = visibility_at_points(occluder, position, normal, geo, g.texels, s.rays, RES * RES)
    assert np.array_equal(with_wall.visibility.reshape(-1)[g.texels], want.visibility)
    np.testing.assert_allclose(with_wall.bent.reshape(-1, 3)[g.texels], want.bent, atol=1e-6)
    darker = without.visibility.reshape(-1)[g.texels] - want.visibility
    assert darker.min() >= 0 and (darker > 0).sum() > 20
