"""Formats vismap does not read as such: Draco-compressed glTF is decoded with DracoPy (or
refused in one line that names KHR_draco_mesh_compression and how to convert); FBX and USD
are refused in one line that says how to convert them to glTF."""

from __future__ import annotations

import base64
import json
import struct
import sys

import numpy as np
import pytest

from baker.gltf.draco import DRACO, decompressed_glb
from baker.meshes.load import load_mesh
from scenes.library import scene_path
from viewer.cli import main

DracoPy = pytest.importorskip("DracoPy")


def glb_bytes(gltf: dict, binary: bytes = b"") -> bytes:
    text = json.dumps(gltf).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    parts = [struct.pack("<I4s", len(text), b"JSON"), text]
    if binary:
        parts += [struct.pack("<I4s", len(binary), b"BIN\x00"), binary]
    body = b"".join(parts)
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def draco_gltf(vertices, faces, uvs, blob_length: int, ids: dict) -> dict:
    """A one-primitive glTF whose geometry is a Draco blob (bufferView 0)."""
    n = len(vertices)
    return {
        "asset": {"version": "2.0"},
        "extensionsUsed": [DRACO], "extensionsRequired": [DRACO],
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]}}],  # trimesh keeps UVs only then
        "meshes": [{"primitives": [{
            "attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "mode": 4, "material": 0,
            "extensions": {DRACO: {"bufferView": 0, "attributes": ids}}}]}],
        "accessors": [
            {"componentType": 5126, "count": n, "type": "VEC3",
             "min": np.min(vertices, 0).tolist(), "max": np.max(vertices, 0).tolist()},
            {"componentType": 5126, "count": n, "type": "VEC2"},
            {"componentType": 5125, "count": 3 * len(faces), "type": "SCALAR"}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": blob_length}],
        "buffers": [{"byteLength": blob_length}],
    }


def draco_glb(mesh) -> bytes:
    """The mesh (vertices, faces, UVs in OpenGL convention) as a Draco-compressed GLB."""
    uv_gltf = np.column_stack([mesh.uvs[:, 0], 1.0 - mesh.uvs[:, 1]])   # glTF's v is down
    blob = DracoPy.encode(mesh.vertices, mesh.faces.astype(np.uint32), tex_coord=uv_gltf,
                          preserve_order=True, quantization_bits=16)
    decoded = DracoPy.decode(blob)
    by_type = {a["attribute_type"]: a["unique_id"] for a in decoded.attributes}
    ids = {"POSITION": by_type[0], "TEXCOORD_0": by_type[3]}
    return glb_bytes(draco_gltf(mesh.vertices, mesh.faces, uv_gltf, len(blob), ids), blob)


def refused(capsys, argv) -> str:
    code = main(["bake", *argv, "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


@pytest.fixture(scope="module")
def plane():
    return load_mesh(scene_path("sphere-over-plane"))


def test_draco_glb_is_decoded(tmp_path, plane):
    path = tmp_path / "draco.glb"
    path.write_bytes(draco_glb(plane))
    assert b"KHR_draco_mesh_compression" in path.read_bytes()
    mesh = load_mesh(path)
    extent = np.ptp(plane.vertices, axis=0).max()
    assert len(mesh.faces) == len(plane.faces)
    # the same surface within Draco's 16-bit quantisation (the loader re-welds and re-splits
    # vertices, so compare point sets and areas, not arrays)
    from scipy.spatial import cKDTree

    tol = 4 * extent / 2 ** 16
    assert cKDTree(plane.vertices).query(mesh.vertices)[0].max() < tol
    assert cKDTree(mesh.vertices).query(plane.vertices)[0].max() < tol

    def area(m):
        t = m.vertices[m.faces]
        return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum()

    assert area(mesh) == pytest.approx(area(plane), rel=1e-3)
    assert mesh.uvs is not None
    near = cKDTree(np.column_stack([plane.vertices, plane.uvs]))
    assert near.query(np.column_stack([mesh.vertices, mesh.uvs]))[0].max() < 1e-3


def test_draco_glb_bakes(tmp_path, plane):
    path = tmp_path / "draco.glb"
    path.write_bytes(draco_glb(plane))
    out = tmp_path / "out.vm"
    assert main(["bake", str(path), "-o", str(out), "--quiet", "--resolution", "32",
                 "--rays", "8"]) == 0
    assert (out / "visibility.exr").is_file()


def test_draco_declared_but_corrupt_is_one_line(tmp_path, capsys):
    """A GLB whose JSON requires Draco and whose Draco data is not decodable."""
    gltf = draco_gltf(np.zeros((3, 3)), np.array([[0, 1, 2]]), None, 16,
                      {"POSITION": 0, "TEXCOORD_0": 1})
    path = tmp_path / "bad.glb"
    path.write_bytes(glb_bytes(gltf, b"\x01" * 16))
    err = refused(capsys, [str(path), "-o", str(tmp_path / "o.vm")])
    assert DRACO in err and "bad.glb" in err and "gltf-transform" in err
    assert "degenerate" not in err
    assert not (tmp_path / "o.vm").exists()


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_draco_without_decoder_is_one_line(tmp_path, capsys, monkeypatch, suffix):
    """Without DracoPy: refused, naming the extension and how to convert (GLB: the JSON chunk's
    extensionsRequired; .gltf: extensionsUsed only, a data: URI buffer)."""
    monkeypatch.setitem(sys.modules, "DracoPy", None)     # import DracoPy -> ImportError
    gltf = draco_gltf(np.zeros((3, 3)), np.array([[0, 1, 2]]), None, 16,
                      {"POSITION": 0, "TEXCOORD_0": 1})
    path = tmp_path / f"mesh{suffix}"
    if suffix == ".glb":
        path.write_bytes(glb_bytes(gltf, b"\0" * 16))
    else:
        del gltf["extensionsRequired"]
        gltf["buffers"][0]["uri"] = "data:application/octet-stream;base64," + \
            base64.b64encode(b"\0" * 16).decode()
        path.write_text(json.dumps(gltf))
    err = refused(capsys, [str(path), "-o", str(tmp_path / "o.vm")])
    assert DRACO in err and "DracoPy" in err and "gltf-transform cp" in err


def test_plain_gltf_untouched(plane):
    assert decompressed_glb(scene_path("sphere-over-plane")) is None


@pytest.mark.parametrize("suffix, needle", [(".fbx", "FBX"), (".usd", "USD"), (".usda", "USD"),
                                            (".usdc", "USD"), (".usdz", "USD")])
def test_fbx_and_usd_say_how_to_convert(tmp_path, capsys, suffix, needle):
    path = tmp_path / f"asset{suffix}"
    path.write_bytes(b"")
    err = refused(capsys, [str(path), "-o", str(tmp_path / "o.vm")])
    assert needle in err and "glTF" in err and f"asset{suffix}" in err
    assert "Blender" in err
    if needle == "USD":
        assert "usd2gltf" in err


@pytest.mark.parametrize("broken", [
    {"meshes": True},
    {"meshes": [{"primitives": [{"attributes": {}, "extensions": {DRACO: {"bufferView": 7}}}]}]},
    {"buffers": [{"byteLength": 4, "uri": "missing.bin"}]},
    {"bufferViews": "x"},
])
def test_draco_malformed_is_one_line(tmp_path, capsys, broken):
    """A file that declares Draco but whose structure is broken: one line, never a traceback."""
    gltf = dict(draco_gltf(np.zeros((3, 3)), np.array([[0, 1, 2]]), None, 16,
                           {"POSITION": 0, "TEXCOORD_0": 1}), **broken)
    path = tmp_path / "broken.glb"
    path.write_bytes(glb_bytes(gltf, b"\0" * 16))
    err = refused(capsys, [str(path), "-o", str(tmp_path / "o.vm")])
    assert "broken.glb" in err
