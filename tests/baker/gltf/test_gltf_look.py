"""What the viewer is told to show of a baked glTF (baker.gltf.readback.read_look): vertex
colours of primitives without a material (COLOR_0 × glTF's default base colour 1), the base
colour's KHR_texture_transform (offset, rotation, scale, texCoord) applied to its UVs, and one
line naming a required extension the viewer does not show.  The assets are small ones made with
pygltflib (scenes.gltf_scene); every mesh.glb passes the glTF-Validator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baker.bundle.read import read_bundle
from baker.common.errors import UserError
from baker.common.shading_models import DEFAULT_ALBEDO
from baker.gltf.look import plain_look
from baker.gltf.readback import read_look, texture_transform
from baker.pipeline.bake import bake_file
from gltf_validation import assert_valid_gltf
from scenes import gltf_scene
from test_gltf_asset import attribute, doc_of

RES, RAYS = 32, 8
#: every property of the extension at once: a turn, a mirror and a stretch, an offset, set 1
FULL = {"offset": [0.5, 0.25], "rotation": 0.7, "scale": [2.0, -1.5], "texCoord": 1}


def bake(tmp_path, name: str, data: bytes, **options):
    path = tmp_path / f"{name}.glb"
    path.write_bytes(data)
    return read_bundle(bake_file(path, tmp_path / f"{name}.vm", resolution=RES, rays=RAYS, **options))


def spec_transform(uv: np.ndarray, offset=(0.0, 0.0), rotation=0.0, scale=(1.0, 1.0)) -> np.ndarray:
    """KHR_texture_transform of glTF UVs (v down), evaluated on its own: scale each component,
    turn by `rotation` counter-clockwise in the v-down UV plane as the image shows it (a positive
    turn takes +u towards −v, up the image: the direction of the implementations and the sample
    model TextureTransformTest, KhronosGroup/glTF#1563), then offset."""
    scaled = np.asarray(uv, np.float64) * np.asarray(scale, np.float64)
    # as complex numbers u + i·v' with v' = −v (up), a counter-clockwise turn is × e^{i·r}
    z = (scaled[:, 0] - 1j * scaled[:, 1]) * complex(math.cos(rotation), math.sin(rotation))
    return np.column_stack([z.real, -z.imag]) + np.asarray(offset, np.float64)


# ----------------------------------------------------------------------------------------
# vertex colours without a material

@pytest.mark.parametrize("width", [4, 3])
def test_vertex_colours_show_without_a_material(tmp_path, width):
    """BoxVertexColors' case: no material, COLOR_0 per face; the look is COLOR_0 × (1, 1, 1, 1),
    as with an empty material, and neither is the grey."""
    bare = bake(tmp_path, "bare", gltf_scene.vertex_colour_box_glb(width))
    empty = bake(tmp_path, "empty", gltf_scene.vertex_colour_box_glb(width, material=True))
    for b in (bare, empty):
        assert_valid_gltf(b.path / "mesh.glb")
    look, reference = bare.look(), empty.look()
    assert [m.base_colour for m in look.materials] == [(1.0, 1.0, 1.0, 1.0)]
    assert look.materials[0].texture is None and not look.materials[0].double_sided   # glTF's default
    want = np.ones((24, 4), np.float32)
    want[:, :width] = np.repeat(gltf_scene.BOX_FACE_COLOURS[:, :width], 4, axis=0)
    # mesh.glb keeps the box's 24 vertices in their order (nothing splits them)
    np.testing.assert_array_equal(look.vertex_colour, want)
    np.testing.assert_array_equal(look.vertex_colour, reference.vertex_colour)
    np.testing.assert_array_equal(look.material, reference.material)
    assert [m.base_colour for m in reference.materials] == [(1.0, 1.0, 1.0, 1.0)]


def test_beside_a_vertex_coloured_box_a_bare_box_stays_grey(tmp_path):
    b = bake(tmp_path, "two", gltf_scene.vertex_colour_box_glb(plain_box=True))
    look = b.look()
    assert [(m.name, m.base_colour) for m in look.materials] == [
        ("default, vertex colours", (1.0, 1.0, 1.0, 1.0)),
        ("default", (DEFAULT_ALBEDO, DEFAULT_ALBEDO, DEFAULT_ALBEDO, 1.0))]
    np.testing.assert_array_equal(look.material, np.repeat([0, 1], 12))
    np.testing.assert_array_equal(look.vertex_colour[:24], np.repeat(gltf_scene.BOX_FACE_COLOURS, 4, axis=0))
    assert (look.vertex_colour[24:] == 1).all()
    assert_valid_gltf(b.path / "mesh.glb")


def test_a_mesh_with_neither_materials_nor_vertex_colours_is_the_plain_grey(tmp_path):
    b = bake(tmp_path, "grid", gltf_scene.shuffled_grid_glb(), uv="keep")
    mesh = b.mesh()
    look, plain = b.look(), plain_look(len(mesh.vertices), len(mesh.faces))
    assert look.materials == plain.materials
    for name in ("material", "colour_uv", "vertex_colour"):
        got, want = getattr(look, name), getattr(plain, name)
        assert got.dtype == want.dtype and np.array_equal(got, want), name


# ----------------------------------------------------------------------------------------
# KHR_texture_transform

def test_the_transform_matches_the_extension_at_sample_points():
    rng = np.random.default_rng(18)
    uv = rng.uniform(-1.5, 2.5, (200, 2))
    for ext in (FULL, {"rotation": -2.1}, {"scale": [0.5, 3.0]}, {"offset": [-0.25, 1.0]},
                {"offset": [0.1, 0.2], "rotation": 4.0, "scale": [-1.0, 0.75]}):
        uv_set, matrix = texture_transform({"index": 0, "texCoord": 0,
                                            "extensions": {"KHR_texture_transform": ext}})
        assert uv_set == ext.get("texCoord", 0)
        got = uv @ matrix[:, :2].T + matrix[:, 2]
        want = spec_transform(uv, ext.get("offset", (0, 0)), ext.get("rotation", 0.0), ext.get("scale", (1, 1)))
        np.testing.assert_allclose(got, want, atol=1e-12)
    assert texture_transform({"index": 0, "texCoord": 1}) == (1, None)
    assert texture_transform({"index": 0}) == (0, None)


def test_the_extensions_own_example_is_the_lower_left_quadrant_turned_clockwise():
    """The README's example: offset (0, 1), rotation π/2, scale ½ shows the image's lower left
    quadrant turned 90° clockwise: the surface's top edge (v = 0) runs up the image's left edge."""
    _, matrix = texture_transform({"index": 0, "extensions": {"KHR_texture_transform": {
        "offset": [0, 1], "rotation": 1.57079632679, "scale": [0.5, 0.5]}}})
    corners = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    image = corners @ matrix[:, :2].T + matrix[:, 2]
    np.testing.assert_allclose(image, [[0.0, 1.0], [0.0, 0.5], [0.5, 1.0], [0.5, 0.5]], atol=1e-9)


@pytest.mark.parametrize("ext", [FULL, {"offset": [1.0, 0.0], "scale": [-1.0, 1.0]}],
                         ids=["all", "unmirrored"])
def test_the_looks_colour_uvs_are_the_transformed_set(tmp_path, ext):
    """At random points of every face, the look's interpolated base-colour UVs (v up) are the
    extension evaluated on the source's set (texCoord of the extension over the textureInfo's),
    and mesh.glb keeps the extension, required, and validates."""
    b = bake(tmp_path, "card", gltf_scene.card_glb(ext, required=["KHR_texture_transform"]), uv="keep")
    out = b.path / "mesh.glb"
    assert_valid_gltf(out)
    doc = doc_of(out)
    assert doc["extensionsRequired"] == ["KHR_texture_transform"] and "KHR_texture_transform" in doc["extensionsUsed"]
    assert doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] == {
        "KHR_texture_transform": ext}
    prim = doc["meshes"][0]["primitives"][0]
    source_uv = attribute(out, prim["attributes"][f"TEXCOORD_{ext.get('texCoord', 0)}"]).astype(np.float64)
    faces = attribute(out, prim["indices"]).reshape(-1, 3).astype(np.int64)
    mesh = b.mesh()
    np.testing.assert_array_equal(mesh.faces, faces)
    look = b.look()
    rng = np.random.default_rng(7)
    w = rng.dirichlet(np.ones(3), (len(faces), 5))                     # (m, 5, 3) barycentric
    at = lambda per_vertex: np.einsum("mkc,mcd->mkd", w, per_vertex[faces]).reshape(-1, 2)
    want = spec_transform(at(source_uv), ext.get("offset", (0, 0)), ext.get("rotation", 0.0),
                          ext.get("scale", (1, 1)))
    got = at(np.asarray(look.colour_uv, np.float64))
    np.testing.assert_allclose(got, np.column_stack([want[:, 0], 1 - want[:, 1]]), atol=2e-6)


def test_without_the_extension_the_uvs_are_the_textureinfos_set(tmp_path):
    b = bake(tmp_path, "card", gltf_scene.card_glb(texcoord=1), uv="keep")
    _, _, uv1, _ = gltf_scene.card_arrays()
    np.testing.assert_allclose(b.look().colour_uv, np.column_stack([uv1[:, 0], 1 - uv1[:, 1]]), atol=1e-7)


def edited_source(monkeypatch, edit) -> None:
    """mesh.glb read back with its document changed by `edit(doc)` (what another tool might write)."""
    import baker.gltf.source as source

    real = source.load_source

    def load(path):
        s = real(path)
        edit(s.doc)
        return s

    monkeypatch.setattr(source, "load_source", load)


def test_a_malformed_transform_is_one_line(tmp_path, monkeypatch):
    b = bake(tmp_path, "card", gltf_scene.card_glb({"rotation": 0.5}), uv="keep")
    mesh = b.mesh()
    info = lambda doc: doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]
    edited_source(monkeypatch, lambda doc: info(doc)["extensions"]["KHR_texture_transform"].update(scale=[1.0]))
    with pytest.raises(UserError, match="material 0 is malformed .*KHR_texture_transform"):
        read_look(b.path / "mesh.glb", mesh)


# ----------------------------------------------------------------------------------------
# required extensions

def test_a_required_extension_the_viewer_does_not_show_is_one_line(tmp_path, capsys):
    b = bake(tmp_path, "unlit", gltf_scene.card_glb(required=["KHR_materials_unlit"], unlit=True), uv="keep")
    assert_valid_gltf(b.path / "mesh.glb")
    assert doc_of(b.path / "mesh.glb")["extensionsRequired"] == ["KHR_materials_unlit"]
    capsys.readouterr()
    lines = []
    read_look(b.path / "mesh.glb", b.mesh(), report=lines.append)
    assert lines == [f"{b.path / 'mesh.glb'}: warning: the asset requires KHR_materials_unlit, which "
                     "the viewer does not show; it is drawn without it"]
    b.look()                                     # without report: the same line on stderr
    err = capsys.readouterr().err
    assert err.splitlines() == lines


def test_shown_required_extensions_say_nothing_and_several_unshown_are_one_line(tmp_path, capsys,
                                                                              monkeypatch):
    b = bake(tmp_path, "card", gltf_scene.card_glb(FULL, required=["KHR_texture_transform"]), uv="keep")
    capsys.readouterr()
    b.look()
    assert capsys.readouterr().err == ""
    edited_source(monkeypatch, lambda doc: doc.update(extensionsRequired=[
        "KHR_texture_transform", "KHR_texture_basisu", "EXT_vendor_thing"]))
    lines = []
    read_look(b.path / "mesh.glb", b.mesh(), report=lines.append)
    assert len(lines) == 1 and "requires KHR_texture_basisu, EXT_vendor_thing, which the viewer" in lines[0]
    assert lines[0].endswith("drawn without them") and "KHR_texture_transform" not in lines[0]


def test_a_quantized_card_requires_nothing_unshown(tmp_path, capsys):
    """KHR_mesh_quantization (required): SHORT positions scaled by the node, BYTE normals, and
    the look's UVs from normalized UNSIGNED_SHORT texture coordinates; no warning, and the
    mesh.glb keeps the quantized accessors and validates."""
    import io
    import json
    import struct

    from PIL import Image

    positions, uv0, _, faces = gltf_scene.card_arrays()
    q = np.zeros((len(positions), 4), "<i2")                          # VEC3 + padding: stride 8
    q[:, :3] = np.rint(positions * 3)
    normals = np.tile(np.array([0, 0, 127, 0], "i1"), (len(positions), 1))   # stride 4
    uv = np.rint(uv0 * 65535).astype("<u2")
    png = io.BytesIO()
    Image.fromarray(gltf_scene.CARD_TEXTURE_SRGB, "RGBA").save(png, format="PNG")
    parts = [q.tobytes(), normals.tobytes(), uv.tobytes(), faces.astype("<u2").tobytes(), png.getvalue()]
    views, blob = [], b""
    for data in parts:
        blob += b"\0" * (-len(blob) % 4)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        blob += data
    views[0].update(byteStride=8, target=34962)
    views[1].update(byteStride=4, target=34962)
    views[2].update(target=34962)
    views[3].update(target=34963)
    doc = {"asset": {"version": "2.0"}, "extensionsUsed": ["KHR_mesh_quantization"],
           "extensionsRequired": ["KHR_mesh_quantization"], "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"name": "Card", "mesh": 0, "scale": [1 / 3, 1 / 3, 1 / 3]}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2},
                                       "indices": 3, "material": 0}]}],
           "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
           "textures": [{"source": 0}], "images": [{"bufferView": 4, "mimeType": "image/png"}],
           "accessors": [
               {"bufferView": 0, "componentType": 5122, "count": len(q), "type": "VEC3",
                "min": q[:, :3].min(0).tolist(), "max": q[:, :3].max(0).tolist()},
               {"bufferView": 1, "componentType": 5120, "normalized": True, "count": len(q), "type": "VEC3"},
               {"bufferView": 2, "componentType": 5123, "normalized": True, "count": len(q), "type": "VEC2"},
               {"bufferView": 3, "componentType": 5123, "count": faces.size, "type": "SCALAR"}],
           "bufferViews": views, "buffers": [{"byteLength": len(blob)}]}
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    data = (struct.pack("<4sII", b"glTF", 2, 28 + len(text) + len(blob)) + struct.pack("<I4s", len(text), b"JSON")
            + text + struct.pack("<I4s", len(blob), b"BIN\x00") + blob)
    b = bake(tmp_path, "quantized", data, uv="keep")
    out = b.path / "mesh.glb"
    assert_valid_gltf(tmp_path / "quantized.glb")
    assert_valid_gltf(out)
    after = doc_of(out)
    assert after["extensionsRequired"] == ["KHR_mesh_quantization"]
    attrs = after["meshes"][0]["primitives"][0]["attributes"]
    assert [after["accessors"][attrs[k]]["componentType"] for k in ("POSITION", "NORMAL", "TEXCOORD_0")] == [5122, 5120, 5123]
    capsys.readouterr()
    look = b.look()
    assert capsys.readouterr().err == ""
    mesh = b.mesh()
    np.testing.assert_allclose(mesh.vertices[:, :2], positions[:, :2], atol=1e-6)
    np.testing.assert_allclose(look.colour_uv, np.column_stack([uv0[:, 0], 1 - uv0[:, 1]]), atol=1e-6)
    assert look.materials[0].texture is not None
