"""The bundle's mesh.glb is the source asset plus the occlusion texture ("Keep the
source"): a multi-object glTF scene (scenes.gltf_scene) baked and read back.  The output is read
with pygltflib and numpy, not with vismap's reader, and every mesh.glb passes the glTF-Validator."""

from __future__ import annotations

import copy
import json
import struct

import numpy as np
import pytest

from baker.pipeline.bake import BakeSettings, bake_file, prepare_mesh
from baker.bundle.read import read_bundle
from baker.common.errors import UserError
from baker.texels.rasterizer import rasterize
from baker.gltf.readback import frame_uvs, source_tangents
from baker.gltf.writer import write_glb
from baker.gltf.source import triangles_of
from baker.meshes.load import load_mesh
from baker.shading.surface import bundle_mesh, texel_geometry
from gltf_validation import assert_valid_gltf
from scenes import gltf_scene

RES, RAYS = 48, 32


def doc_of(path) -> dict:
    data = open(path, "rb").read()
    (length,) = struct.unpack("<I", data[12:16])
    return json.loads(data[20:20 + length])


def attribute(path, accessor_index: int) -> np.ndarray:
    """An accessor of a GLB decoded with pygltflib's document and numpy (tightly packed or strided)."""
    import pygltflib

    g = pygltflib.GLTF2.load(str(path))
    blob = g.binary_blob()
    acc = g.accessors[accessor_index]
    view = g.bufferViews[acc.bufferView]
    dtype = np.dtype({5121: "u1", 5123: "<u2", 5125: "<u4", 5126: "<f4"}[acc.componentType])
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc.type]
    stride = view.byteStride or dtype.itemsize * width
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    return np.ndarray((acc.count, width), dtype, buffer=blob, offset=start, strides=(stride, dtype.itemsize)).copy()


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gltf-scene")
    path = gltf_scene.write_scene(folder / "scene.glb")
    bundle = read_bundle(bake_file(path, folder / "scene.vm", resolution=RES, rays=RAYS))
    return path, bundle


def test_scene_json_is_kept_with_only_the_expected_additions(scene):
    path, bundle = scene
    before, after = doc_of(path), doc_of(bundle.path / "mesh.glb")
    assert_valid_gltf(bundle.path / "mesh.glb")
    for key in ("asset", "scene", "scenes", "cameras", "samplers"):
        assert after[key] == before[key], key
    assert after["extras"]["made_by"] == before["extras"]["made_by"]
    # nodes: the same names, hierarchy and transforms; BoxB (the second instance) has its own mesh
    assert len(after["nodes"]) == len(before["nodes"])
    for b, a in zip(before["nodes"], after["nodes"]):
        assert {k: v for k, v in a.items() if k != "mesh"} == {k: v for k, v in b.items() if k != "mesh"}
    names = [n["name"] for n in after["nodes"]]
    box_a, box_b = after["nodes"][names.index("BoxA")], after["nodes"][names.index("BoxB")]
    assert box_a["mesh"] == before["nodes"][names.index("BoxA")]["mesh"] and box_b["mesh"] == len(before["meshes"])
    assert [m["name"] for m in after["meshes"]] == ["Ground", "Box", "Box"]
    # materials: everything kept, the occlusion texture added (the atlas: TEXCOORD_2 for the floor,
    # whose TEXCOORD_0/1 are taken; TEXCOORD_0 for the boxes, which had no UVs)
    ao_texture = len(before["textures"])
    assert after["textures"][:ao_texture] == before["textures"]
    assert after["images"][0]["name"] == "checker" and after["images"][0]["mimeType"] == "image/png"
    assert len(after["materials"]) == len(before["materials"])
    for b, a, k in zip(before["materials"], after["materials"], (2, 0)):
        assert {key: v for key, v in a.items() if key != "occlusionTexture"} == b
        assert a["occlusionTexture"] == {"index": ao_texture, "texCoord": k}
    record = after["extras"]["vismap"]
    assert record["uv_set_generated"] and record["baked_primitives"] == [[1, 0, 0, 2], [3, 1, 0, 0], [4, 2, 0, 0]]
    ground = after["meshes"][0]["primitives"][0]["attributes"]
    # added: the atlas (TEXCOORD_2 on the ground, TEXCOORD_0 on the boxes, which had no UVs)
    # and TANGENT (the frames of bent_normals_tangent.*)
    assert set(ground) == {"POSITION", "TEXCOORD_0", "TEXCOORD_1", "COLOR_0", "NORMAL", "TEXCOORD_2",
                           "TANGENT"}
    assert set(after["meshes"][1]["primitives"][0]["attributes"]) == {"POSITION", "NORMAL", "TEXCOORD_0",
                                                                       "TANGENT"}
    assert after["accessors"][ground["COLOR_0"]]["componentType"] == 5121
    assert after["accessors"][ground["COLOR_0"]]["normalized"] is True


def test_source_attributes_and_faces_are_copied_verbatim(scene):
    """Every output vertex carries a source vertex's attributes bit for bit, and the faces are the
    source's faces in order and winding (BoxB's mirror included)."""
    path, bundle = scene
    out = bundle.path / "mesh.glb"
    before, after = doc_of(path), doc_of(out)
    for mesh_out, mesh_src in ((0, 0), (1, 1), (2, 1)):
        pa = after["meshes"][mesh_out]["primitives"][0]
        pb = before["meshes"][mesh_src]["primitives"][0]
        src = {k: attribute(path, a) for k, a in pb["attributes"].items()}
        dst = {k: attribute(out, pa["attributes"][k]) for k in src}
        rows_src = np.hstack([src[k].view(np.uint8).reshape(len(src[k]), -1) for k in sorted(src)])
        rows_dst = np.hstack([dst[k].view(np.uint8).reshape(len(dst[k]), -1) for k in sorted(src)])
        assert {r.tobytes() for r in rows_dst} == {r.tobytes() for r in rows_src}
        faces_src = attribute(path, pb["indices"]).reshape(-1, 3)
        faces_dst = attribute(out, pa["indices"]).reshape(-1, 3)
        np.testing.assert_array_equal(dst["POSITION"][faces_dst], src["POSITION"][faces_src])
    normals = attribute(out, after["meshes"][0]["primitives"][0]["attributes"]["NORMAL"])
    np.testing.assert_allclose(normals, np.tile([0.0, 1.0, 0.0], (len(normals), 1)), atol=1e-6)


def test_occluder_darkens_the_facing_side(scene):
    """BoxA's side that faces BoxB (world −z, after Objects' 90° turn) sees less sky than its far side."""
    _, bundle = scene
    tg = texel_geometry(bundle)
    centre = np.array([0.25, 0.5, 0.5])             # Root + R_y(90°) · (-1, 0.5, 0)
    half = np.array([0.4, 0.5, 0.25])               # R_y(90°) of the half extents (0.25, 0.5, 0.4)
    inside = (np.abs(tg.position - centre) <= half + 1e-4).all(axis=-1) & tg.mask
    facing = inside & (tg.normal @ [0, 0, -1] > 0.99)
    away = inside & (tg.normal @ [0, 0, 1] > 0.99)
    assert facing.sum() > 20 and away.sum() > 20
    v_facing, v_away = bundle.visibility[facing].mean(), bundle.visibility[away].mean()
    assert v_facing < v_away - 0.05, (v_facing, v_away)


def test_bundle_mesh_re_rasterises_to_the_baked_texels(scene):
    _, bundle = scene
    gbuf = rasterize(bundle_mesh(bundle), bundle.resolution)
    np.testing.assert_array_equal(gbuf.valid, bundle.coverage)
    assert texel_geometry(bundle).mask.sum() == bundle.coverage.sum()


def test_look_has_both_materials_and_the_colours(scene):
    _, bundle = scene
    mesh = bundle.mesh()
    look = bundle.look()
    names = [m.name for m in look.materials]
    assert sorted(names) == ["Floor", "Paint"]
    floor, paint = look.materials[names.index("Floor")], look.materials[names.index("Paint")]
    assert floor.base_colour == tuple(gltf_scene.FLOOR_FACTOR) and paint.base_colour == tuple(gltf_scene.PAINT_FACTOR)
    assert paint.double_sided and not floor.double_sided and paint.texture is None
    c = gltf_scene.TEXTURE_SRGB[..., :3] / 255.0
    expected = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    np.testing.assert_allclose(floor.texture[..., :3], expected, rtol=1e-6)
    assert abs(floor.texture[1, 1, 0] - 0.2158605) < 1e-6            # sRGB 128
    on_floor = look.material[:] == names.index("Floor")
    assert on_floor.sum() == 2 * gltf_scene.GRID ** 2 and (~on_floor).sum() == 24
    # the floor's vertices: colours and base-colour UVs from their positions (Root moves it)
    floor_vertices = np.unique(mesh.faces[on_floor])
    x = mesh.vertices[floor_vertices, 0] - 0.25
    z = mesh.vertices[floor_vertices, 2] + 0.5
    u, v = (x + 2) / 4, (z + 2) / 4
    np.testing.assert_allclose(look.colour_uv[floor_vertices], np.column_stack([u, 1 - v]), atol=1e-6)
    np.testing.assert_allclose(look.vertex_colour[floor_vertices, :2], np.round(255 * np.column_stack([u, v])) / 255,
                               atol=1e-6)
    assert (look.vertex_colour[np.unique(mesh.faces[~on_floor])] == 1).all()


def test_uv_set_1_bakes_into_the_second_set(tmp_path):
    path = gltf_scene.write_scene(tmp_path / "ground.glb", objects=("ground",))
    b1 = read_bundle(bake_file(path, tmp_path / "one.vm", resolution=RES, rays=4, uv_set=1))
    b0 = read_bundle(bake_file(path, tmp_path / "zero.vm", resolution=RES, rays=4))
    assert b1.meta["uv_source"] == "mesh" and b0.meta["uv_source"] == "mesh"
    doc = doc_of(b1.path / "mesh.glb")
    assert doc["materials"][0]["occlusionTexture"]["texCoord"] == 1
    assert set(doc["meshes"][0]["primitives"][0]["attributes"]) == {
        "POSITION", "NORMAL", "TEXCOORD_0", "TEXCOORD_1", "COLOR_0", "TANGENT"}
    assert_valid_gltf(b1.path / "mesh.glb")
    # set 1 is the floor rotated and scaled into [0.1, 0.9]²; set 0 fills the square
    centre = (np.arange(RES) + 0.5) / RES
    inner = (centre > 0.1 - 1.0 / RES) & (centre < 0.9 + 1.0 / RES)
    assert not b1.coverage[~inner].any() and b1.coverage[np.ix_(inner, inner)].mean() > 0.95
    assert b0.coverage.all()
    uv = b1.mesh().visual.uv
    _, _, uv1, _, _ = gltf_scene.ground_arrays()
    expected = np.column_stack([uv1[:, 0], 1 - uv1[:, 1]]).astype(np.float64)
    assert {tuple(r) for r in np.round(uv, 5)} == {tuple(r) for r in np.round(expected, 5)}
    with pytest.raises(UserError, match="UV sets 0, 1"):
        load_mesh(path, uv_set=2)


def test_uvs_shifted_by_whole_tiles_are_baked_and_kept(tmp_path):
    """TEXCOORD_1 two tiles right and one up: baked where it wraps to, written untouched, with
    the offset the bake used in _VISMAP_UV_OFFSET; the same texels as the unshifted set."""
    plain = gltf_scene.write_scene(tmp_path / "plain.glb", objects=("ground",))
    shifted = gltf_scene.write_scene(tmp_path / "shifted.glb", objects=("ground",), uv1_shift=(2, -1))
    b = read_bundle(bake_file(shifted, tmp_path / "s.vm", resolution=RES, rays=4, uv_set=1))
    ref = read_bundle(bake_file(plain, tmp_path / "p.vm", resolution=RES, rays=4, uv_set=1))
    assert b.meta["uv_source"] == "mesh"
    np.testing.assert_array_equal(b.coverage, ref.coverage)
    out = b.path / "mesh.glb"
    attrs = doc_of(out)["meshes"][0]["primitives"][0]["attributes"]
    src = doc_of(shifted)["meshes"][0]["primitives"][0]["attributes"]
    assert {r.tobytes() for r in attribute(out, attrs["TEXCOORD_1"])} == \
        {r.tobytes() for r in attribute(shifted, src["TEXCOORD_1"])}
    np.testing.assert_array_equal(np.unique(attribute(out, attrs["_VISMAP_UV_OFFSET"]), axis=0), [[-2.0, 1.0]])
    texel_geometry(b)
    assert_valid_gltf(out)


def test_draco_source_round_trips_uncompressed(tmp_path):
    DracoPy = pytest.importorskip("DracoPy")
    positions, uv0, _, _, faces = gltf_scene.ground_arrays()
    blob = DracoPy.encode(positions.astype(np.float64), faces.astype(np.uint32), tex_coord=uv0.astype(np.float64), preserve_order=True,
                          quantization_bits=16)
    ids = {a["attribute_type"]: a["unique_id"] for a in DracoPy.decode(blob).attributes}
    doc = {"asset": {"version": "2.0"}, "extensionsUsed": ["KHR_draco_mesh_compression"],
           "extensionsRequired": ["KHR_draco_mesh_compression"],
           "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"name": "Floor", "mesh": 0}],
           "meshes": [{"name": "Floor", "primitives": [{
               "attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "mode": 4,
               "extensions": {"KHR_draco_mesh_compression": {
                   "bufferView": 0, "attributes": {"POSITION": ids[0], "TEXCOORD_0": ids[3]}}}}]}],
           "accessors": [{"componentType": 5126, "count": len(positions), "type": "VEC3",
                          "min": positions.min(0).tolist(), "max": positions.max(0).tolist()},
                         {"componentType": 5126, "count": len(positions), "type": "VEC2"},
                         {"componentType": 5123, "count": faces.size, "type": "SCALAR"}],
           "bufferViews": [{"buffer": 0, "byteLength": len(blob)}], "buffers": [{"byteLength": len(blob)}]}
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    body = blob + b"\0" * (-len(blob) % 4)
    data = (struct.pack("<4sII", b"glTF", 2, 28 + len(text) + len(body)) + struct.pack("<I4s", len(text), b"JSON")
            + text + struct.pack("<I4s", len(body), b"BIN\x00") + body)
    path = tmp_path / "draco.glb"
    path.write_bytes(data)
    b = read_bundle(bake_file(path, tmp_path / "d.vm", resolution=RES, rays=4))
    after = doc_of(b.path / "mesh.glb")
    assert "extensionsUsed" not in after and "extensionsRequired" not in after
    prim = after["meshes"][0]["primitives"][0]
    assert "extensions" not in prim and after["nodes"][0]["name"] == "Floor"
    assert prim["material"] == 0 and after["materials"][0]["name"] == "vismap_default"
    assert b.meta["uv_source"] == "mesh" and b.coverage.all()
    texel_geometry(b)
    assert_valid_gltf(b.path / "mesh.glb")


def test_primitive_without_material_keeps_its_uvs(tmp_path):
    """trimesh dropped the UVs of a primitive without material; vismap's reader keeps them."""
    path = gltf_scene.write_scene(tmp_path / "g.glb", objects=("ground",))
    doc = doc_of(path)
    stripped = copy.deepcopy(doc)
    del stripped["meshes"][0]["primitives"][0]["material"]
    data = path.read_bytes()
    (length,) = struct.unpack("<I", data[12:16])
    text = json.dumps(stripped).encode()
    text += b" " * (-len(text) % 4)
    rest = data[20 + length:]
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 20 + len(text) + len(rest))
                     + struct.pack("<I4s", len(text), b"JSON") + text + rest)
    mesh = load_mesh(path)
    assert mesh.uvs is not None and mesh.uv_set == 0
    b = read_bundle(bake_file(path, tmp_path / "g.vm", resolution=RES, rays=4, uv="keep"))
    after = doc_of(b.path / "mesh.glb")
    assert after["materials"][-1] == {"name": "vismap_default",
                                      "occlusionTexture": {"index": len(after["textures"]) - 1, "texCoord": 0}}
    # without a material the ground shows its COLOR_0 times glTF's default base colour (1), not the grey
    look = b.look()
    assert [m.base_colour for m in look.materials] == [(1.0, 1.0, 1.0, 1.0)]
    _, _, _, colour, _ = gltf_scene.ground_arrays()
    np.testing.assert_array_equal(look.vertex_colour, colour / np.float32(255))   # the vertex order kept
    assert_valid_gltf(b.path / "mesh.glb")


def test_tangents_are_written_in_local_space(scene, tmp_path):
    """corner_tangents (world) become TANGENT in each node's space: xyz by M⁻¹, unit, w flipped by
    BoxB's mirror; vertices are split where corners disagree."""
    path, bundle = scene
    mesh, _ = prepare_mesh(path, BakeSettings(resolution=RES))
    tangents = np.zeros((len(mesh.faces), 3, 4))
    tangents[..., 0] = 1.0
    tangents[..., 3] = np.where(np.arange(len(mesh.faces)) % 2 == 0, 1.0, -1.0)[:, None]
    out = tmp_path / "t.glb"
    write_glb(out, None, bundle.path / "ao.png", asset=mesh, corner_tangents=tangents)
    assert_valid_gltf(out)
    after = doc_of(out)
    objects = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])           # R_y(90°): world x = −(Objects z)
    for mesh_index, node in ((1, "BoxA"), (2, "BoxB")):
        prim = after["meshes"][mesh_index]["primitives"][0]
        t = attribute(out, prim["attributes"]["TANGENT"])
        trs = gltf_scene.BOX_A if node == "BoxA" else gltf_scene.BOX_B
        x, y, z, w = trs.get("rotation", [0, 0, 0, 1])
        r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        linear = objects @ r @ np.diag(trs["scale"])
        expected = np.linalg.solve(linear, [1.0, 0, 0])
        np.testing.assert_allclose(t[:, :3], np.tile(expected / np.linalg.norm(expected), (len(t), 1)), atol=1e-6)
        sign = np.sign(np.linalg.det(linear))
        assert set(np.unique(t[:, 3])) == {-1.0, 1.0}
        faces = attribute(out, prim["indices"]).reshape(-1, 3)
        # face k of the box (source order) had w = ±1 by the parity of its index in the bake
        first = {"BoxA": 32, "BoxB": 44}[node]
        np.testing.assert_array_equal(t[faces[:, 0], 3], sign * np.where((first + np.arange(12)) % 2 == 0, 1, -1))


def test_a_source_tangent_is_kept_and_exposed(tmp_path):
    """The ground's own TANGENT is written as it was (corner_tangents do not replace it) and
    source_tangents gives it per corner in world space; the boxes, without, get NaN."""
    path = gltf_scene.write_scene(tmp_path / "t.glb", ground_tangents=True)
    mesh, _ = prepare_mesh(path, BakeSettings(resolution=RES))
    world = source_tangents(mesh)
    ground = mesh.face_primitive == 0
    np.testing.assert_allclose(world[ground].reshape(-1, 4), np.tile([1.0, 0, 0, 1], (3 * ground.sum(), 1)))
    assert np.isnan(world[~ground]).all()
    from baker.common.images import write_png
    write_png(tmp_path / "ao.png", np.full((8, 8), 0.5), bits=16, colour="linear")
    out = tmp_path / "out.glb"
    write_glb(out, None, tmp_path / "ao.png", asset=mesh, corner_tangents=np.zeros((len(mesh.faces), 3, 4)) + [0, 0, 1, 1])
    prim = doc_of(out)["meshes"][0]["primitives"][0]
    t = attribute(out, prim["attributes"]["TANGENT"])
    np.testing.assert_array_equal(t, np.tile(np.float32([1, 0, 0, 1]), (len(t), 1)))
    assert_valid_gltf(out)


def test_frame_uvs_follow_the_normal_texture_set(scene):
    path, _ = scene
    mesh, _ = prepare_mesh(path, BakeSettings(resolution=RES))
    ground = mesh.face_primitive == 0
    _, uv0, uv1, _, faces = gltf_scene.ground_arrays()
    np.testing.assert_allclose(frame_uvs(mesh)[ground], np.column_stack([uv0[:, 0], 1 - uv0[:, 1]])[faces],
                               atol=1e-7)
    np.testing.assert_array_equal(frame_uvs(mesh)[~ground], mesh.uvs[mesh.faces[~ground]])
    mesh.source.doc["materials"][0]["normalTexture"] = {"index": 0, "texCoord": 1}
    np.testing.assert_allclose(frame_uvs(mesh)[ground], np.column_stack([uv1[:, 0], 1 - uv1[:, 1]])[faces],
                               atol=1e-7)


def test_strips_and_fans_become_triangles():
    """glTF's rules: strip triangle i = (v_i, v_{i+1+i%2}, v_{i+2-i%2}); fan i = (v_{i+1}, v_{i+2}, v_0)."""
    i = np.arange(6)
    np.testing.assert_array_equal(triangles_of(5, i), [[0, 1, 2], [1, 3, 2], [2, 3, 4], [3, 5, 4]])
    np.testing.assert_array_equal(triangles_of(6, i), [[1, 2, 0], [2, 3, 0], [3, 4, 0], [4, 5, 0]])
    np.testing.assert_array_equal(triangles_of(4, i), [[0, 1, 2], [3, 4, 5]])


def test_non_gltf_source_is_one_named_node(tmp_path):
    path = tmp_path / "quad.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
                    "f 1/1 4/4 3/3\nf 1/1 3/3 2/2\n")
    b = read_bundle(bake_file(path, tmp_path / "q.vm", resolution=16, rays=4))
    after = doc_of(b.path / "mesh.glb")
    assert [n["name"] for n in after["nodes"]] == ["quad"] and after["meshes"][0]["name"] == "quad"
    assert after["materials"][0]["occlusionTexture"] == {"index": 0, "texCoord": 0}
    assert b.look().materials[0].name == "default"
    assert_valid_gltf(b.path / "mesh.glb")
    with pytest.raises(UserError, match="uv-set 1"):
        load_mesh(path, uv_set=1)


def test_accessors_decode_stride_normalized_and_sparse():
    """Interleaved normalized shorts with a byteStride, and a sparse accessor over zeros."""
    from baker.gltf.source import accessor

    values = np.array([[32767, -32768, 0], [16384, 1, -1]], "<i2")
    interleaved = np.zeros((2, 8), np.uint8)                    # 6 bytes of data, 2 of padding
    interleaved[:, :6] = values.view(np.uint8).reshape(2, 6)
    sparse_index = np.array([2], "<u2").tobytes() + b"\0\0"
    sparse_value = np.array([1.5, -2.0], "<f4").tobytes()
    buffer = interleaved.tobytes() + sparse_index + sparse_value
    doc = {"bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 16, "byteStride": 8},
                           {"buffer": 0, "byteOffset": 16, "byteLength": 4},
                           {"buffer": 0, "byteOffset": 20, "byteLength": 8}],
           "accessors": [{"bufferView": 0, "componentType": 5122, "normalized": True, "count": 2, "type": "VEC3"},
                         {"componentType": 5126, "count": 4, "type": "VEC2", "sparse": {
                             "count": 1, "indices": {"bufferView": 1, "componentType": 5123},
                             "values": {"bufferView": 2}}}]}
    raw = accessor(doc, [buffer], 0)
    np.testing.assert_array_equal(raw.values, values)
    np.testing.assert_array_equal(raw.floats(), [[1.0, -1.0, 0.0], [16384 / 32767, 1 / 32767, -1 / 32767]])
    np.testing.assert_array_equal(accessor(doc, [buffer], 1).values, [[0, 0], [0, 0], [1.5, -2.0], [0, 0]])
    doc["bufferViews"][0]["byteLength"] = 13       # the second element needs bytes 8..13: one short
    with pytest.raises(ValueError, match="runs past"):
        accessor(doc, [buffer], 0)


def test_an_occlusion_texture_of_the_source_is_replaced_and_said(tmp_path, scene):
    path, bundle = scene
    mesh, _ = prepare_mesh(path, BakeSettings(resolution=RES))
    mesh.source.doc["materials"][1]["occlusionTexture"] = {"index": 0, "strength": 0.5}
    lines = []
    out = tmp_path / "o.glb"
    write_glb(out, None, bundle.path / "ao.png", asset=mesh, report=lines.append)
    after = doc_of(out)
    assert after["materials"][1]["occlusionTexture"] == {"index": 1, "texCoord": 0}
    assert lines == ["material Paint: its occlusionTexture is replaced by the baked AO (ao.png)",
                     "mesh.glb: the atlas is a new UV set, TEXCOORD_0 and TEXCOORD_2 (the occlusion "
                     "texture's texCoord); the asset's own UV sets and textures are kept as they were"]
    assert after["extras"]["vismap"]["replaced_occlusion"] == ["Paint"]


def test_a_gltf_with_external_buffer_and_image_is_embedded(tmp_path):
    """A .gltf beside its .bin and .png: mesh.glb holds both (no uri left), and the same scene."""
    data = gltf_scene.scene_glb()
    (length,) = struct.unpack("<I", data[12:16])
    doc = json.loads(data[20:20 + length])
    binary = data[28 + length:]
    view = doc["bufferViews"][doc["images"][0].pop("bufferView")]
    (tmp_path / "checker.png").write_bytes(binary[view["byteOffset"]:view["byteOffset"] + view["byteLength"]])
    doc["images"][0]["uri"] = "checker.png"
    (tmp_path / "scene.bin").write_bytes(binary)
    doc["buffers"][0]["uri"] = "scene.bin"
    path = tmp_path / "scene.gltf"
    path.write_text(json.dumps(doc))
    b = read_bundle(bake_file(path, tmp_path / "e.vm", resolution=RES, rays=4))
    after = doc_of(b.path / "mesh.glb")
    assert all("uri" not in i and "bufferView" in i for i in after["images"])
    assert "uri" not in after["buffers"][0]
    assert [n["name"] for n in after["nodes"]] == ["Root", "Ground", "Objects", "BoxA", "BoxB", "Camera"]
    assert b.look().materials[0].texture is not None
    assert_valid_gltf(b.path / "mesh.glb")


def test_a_broken_reference_the_bake_did_not_need_falls_back_to_the_baked_mesh(tmp_path, scene):
    path, bundle = scene
    mesh, _ = prepare_mesh(path, BakeSettings(resolution=RES))
    mesh.source.doc["animations"] = [{"channels": [], "samplers": [{"input": 999, "output": 0}]}]
    lines = []
    out = tmp_path / "f.glb"
    write_glb(out, None, bundle.path / "ao.png", asset=mesh, report=lines.append)
    assert len(lines) == 1 and "cannot be written back (IndexError" in lines[0]
    assert [n["name"] for n in doc_of(out)["nodes"]] == ["scene"]
    assert_valid_gltf(out)


@pytest.mark.parametrize("agree", [True, False])
@pytest.mark.parametrize("sparse", [False, True])
def test_unique_corners_is_unique_rows(agree, sparse, monkeypatch):
    """The corner split's fast path (one key, extras agreeing per key) gives unique_rows' answer
    without calling it, and its fallback calls it."""
    import baker.common.rows
    from baker.gltf.glb import unique_corners as _unique_corners
    from baker.common.rows import unique_rows

    calls = []
    monkeypatch.setattr(baker.common.rows, "unique_rows",
                        lambda *c: calls.append(len(c)) or unique_rows(*c))

    rng = np.random.default_rng(3 + agree + 2 * sparse)
    a = rng.integers(0, 500, 6000) * (10 ** 9 if sparse else 1)
    b = rng.integers(0, 3, 6000)
    per_key = rng.integers(-5, 5, (3, 4000))
    extra = [per_key[k][(a // (10 ** 9 if sparse else 1)) % 4000] for k in range(3)]
    if not agree:
        extra[1] = extra[1].copy()
        extra[1][::97] += 1
    for keys in ([a], [a, b]):
        got = _unique_corners(keys, extra)
        want = unique_rows(*keys, *extra)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
    assert (calls == []) == agree
