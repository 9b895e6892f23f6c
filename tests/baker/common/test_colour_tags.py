"""PNG colour tags: the bundle's data maps (ao.png, bent_normals.png) say they are linear (gAMA
1.0, no sRGB or cHRM chunk); previews and screenshots stay sRGB; the occlusion image inside
mesh.glb is ao.png's 16-bit grey, without colour chunks.  Checked on the files' raw chunks."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from baker.common.images import read_image, write_png
from scenes.library import scene_path
from viewer.cli import main

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
COLOUR_CHUNKS = ("sRGB", "gAMA", "cHRM", "iCCP", "cICP")


def png_chunks(data: bytes) -> list[tuple[str, bytes]]:
    """(type, payload) of every chunk up to IEND (what follows IEND, e.g. GLB padding, is not PNG)."""
    assert data[:8] == PNG_SIGNATURE, "not a PNG"
    chunks, i = [], 8
    while i + 8 <= len(data):
        (length,) = struct.unpack(">I", data[i:i + 4])
        kind = data[i + 4:i + 8].decode("ascii")
        chunks.append((kind, data[i + 8:i + 8 + length]))
        i += 12 + length
        if kind == "IEND":
            break
    assert chunks and chunks[-1][0] == "IEND", "truncated PNG"
    return chunks


def ihdr(chunks) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) from IHDR."""
    payload = dict(chunks)["IHDR"]
    w, h, depth, colour_type = struct.unpack(">IIBB", payload[:10])
    return w, h, depth, colour_type


def assert_linear(chunks) -> None:
    kinds = [k for k, _ in chunks]
    assert "sRGB" not in kinds and "cHRM" not in kinds and "iCCP" not in kinds, kinds
    gama = dict(chunks).get("gAMA")
    if gama is not None:
        assert struct.unpack(">I", gama)[0] == 100000   # gamma 1.0: values are linear


def assert_srgb(chunks) -> None:
    kinds = dict(chunks)
    assert "sRGB" in kinds
    assert struct.unpack(">I", kinds["gAMA"])[0] == 45455


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    out = tmp_path_factory.mktemp("colour") / "out.vm"
    assert main(["bake", str(scene_path("sphere-over-plane")), "-o", str(out), "--quiet",
                 "--resolution", "32", "--rays", "8"]) == 0
    return out


@pytest.mark.parametrize("name", ["ao.png", "bent_normals.png"])
def test_bundle_data_maps_are_tagged_linear(bundle, name):
    chunks = png_chunks((bundle / name).read_bytes())
    assert_linear(chunks)
    assert struct.unpack(">I", dict(chunks)["gAMA"])[0] == 100000
    depth = ihdr(chunks)[2]
    assert depth == (16 if name == "ao.png" else 8)


def test_linear_tag_keeps_values(tmp_path):
    """0.5 is written as 0.5 and read back as 0.5 (OIIO does not convert on read)."""
    path = tmp_path / "half.png"
    write_png(path, np.full((4, 4), 0.5), bits=16, colour="linear")
    pixels, attrs = read_image(path)
    assert np.allclose(pixels, 0.5, atol=1 / 65535)
    assert "lin" in str(attrs.get("oiio:ColorSpace", "")).lower()


def test_previews_stay_srgb(tmp_path):
    """write_png's default is sRGB: the previews and screenshots hold sRGB-encoded values."""
    path = tmp_path / "preview.png"
    write_png(path, np.full((4, 4, 3), 0.5))
    assert_srgb(png_chunks(path.read_bytes()))


def test_unknown_colour_refused(tmp_path):
    with pytest.raises(ValueError):
        write_png(tmp_path / "x.png", np.zeros((2, 2)), colour="gamma22")


def test_glb_occlusion_image_is_16_bit_and_untagged(bundle):
    data = (bundle / "mesh.glb").read_bytes()
    magic, _, _ = struct.unpack("<4sII", data[:12])
    assert magic == b"glTF"
    json_length, json_kind = struct.unpack("<I4s", data[12:20])
    assert json_kind == b"JSON"
    gltf = json.loads(data[20:20 + json_length])
    bin_start = 20 + json_length + 8
    occlusion = gltf["materials"][0]["occlusionTexture"]["index"]
    image = gltf["images"][gltf["textures"][occlusion]["source"]]
    assert image["mimeType"] == "image/png"
    view = gltf["bufferViews"][image["bufferView"]]
    start = bin_start + view.get("byteOffset", 0)
    chunks = png_chunks(data[start:start + view["byteLength"]])
    w, h, depth, colour_type = ihdr(chunks)
    assert (w, h, depth, colour_type) == (32, 32, 16, 0)          # 16-bit grey
    assert not [k for k, _ in chunks if k in COLOUR_CHUNKS]        # glTF: occlusion is linear
    # the same V as ao.png, texel for texel
    ao, _ = read_image(bundle / "ao.png")
    from io import BytesIO

    from PIL import Image
    embedded = np.asarray(Image.open(BytesIO(data[start:start + view["byteLength"]])), dtype=np.float64)
    assert np.array_equal(np.round(ao[:, :, 0] * 65535), embedded)
