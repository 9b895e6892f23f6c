"""visibility.exr opens everywhere: one part, no layer (dot) in a channel name, R = G = B = V,
and the named channels coverage, bent_x/y/z described in its header; read back exactly, and
version 1 bundles (the old channel names) still read.  With oiiotool, exrheader or Blender
installed, what those tools make of it (and Blender of mesh.glb's occlusion texture)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import OpenImageIO as oiio
import pytest

from baker.bundle.spec import CHANNEL_MEANINGS, PLAIN_VERSION, VISIBILITY_CHANNELS
from baker.bundle.read import read_bundle
from baker.bundle.write import write_bundle
from baker.common.errors import UserError
from baker.common.images import read_image, write_exr
from scenes.library import scene_path
from viewer.cli import main

RES = 32


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    """The face mask at 32²: kept UVs, so gutters (coverage 0) and V that varies."""
    out = tmp_path_factory.mktemp("exr") / "mask.vm"
    assert main(["bake", str(scene_path("face-mask")), "-o", str(out), "--quiet",
                 "--resolution", str(RES), "--rays", "8"]) == 0
    return read_bundle(out)


def exr_channels(path) -> tuple[list[str], np.ndarray, int, dict]:
    """(channel names, float32 pixels, number of parts, header attributes), straight from OIIO."""
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        parts = 1
        while inp.seek_subimage(parts, 0):
            parts += 1
        inp.seek_subimage(0, 0)
        spec = inp.spec()
        pixels = np.asarray(inp.read_image(0, 0, 0, spec.nchannels, "float"))
        attrs = {a.name: a.value for a in spec.extra_attribs}
        return list(spec.channelnames), pixels.reshape(spec.height, spec.width, -1), parts, attrs
    finally:
        inp.close()


def test_layout_is_one_part_plain_rgb_with_named_channels(bundle):
    names, pixels, parts, attrs = exr_channels(bundle.path / "visibility.exr")
    assert parts == 1                                    # a second part: Blender multilayer
    assert sorted(names) == sorted(VISIBILITY_CHANNELS)
    assert names[:3] == ["R", "G", "B"]
    assert not [n for n in names if "." in n]            # a dot: a layer, Blender multilayer
    assert "A" not in names                              # no premultiplied coverage alpha
    assert pixels.dtype == np.float32
    channel = {n: pixels[..., i] for i, n in enumerate(names)}
    for c in "RGB":                                      # the viewer-visible V is the bundle's V
        np.testing.assert_array_equal(channel[c], bundle.visibility)
    np.testing.assert_array_equal(channel["coverage"], bundle.coverage.astype(np.float32))
    np.testing.assert_array_equal(np.dstack([channel[f"bent_{a}"] for a in "xyz"]), bundle.bent)
    assert 0 < bundle.coverage.mean() < 1 and np.ptp(bundle.visibility[bundle.coverage]) > 0.1
    assert attrs["vismap:version"] == PLAIN_VERSION == bundle.meta["version"]   # no transfer: 2
    for name in ("R, G, B", "coverage", "bent_x, bent_y, bent_z"):
        assert name in attrs["vismap:channels"]
    assert attrs["vismap:channels"] == CHANNEL_MEANINGS


def test_v_in_rgb_is_the_ao_png_value(bundle):
    """R, G, B against the other file of the bundle that holds V: ao.png's 16-bit grey."""
    ao, _ = read_image(bundle.path / "ao.png")
    _, pixels, _, _ = exr_channels(bundle.path / "visibility.exr")
    for c in range(3):
        np.testing.assert_allclose(pixels[..., c], ao[..., 0], atol=0.5 / 65535 + 1e-7, rtol=0)


def _box():
    import trimesh
    mesh = trimesh.creation.box(extents=(1, 1, 1))
    return trimesh.Trimesh(mesh.vertices, mesh.faces, process=False,
                           visual=trimesh.visual.TextureVisuals(uv=0.5 + 0.4 * mesh.vertices[:, :2]))


def _meta(res):
    return {"resolution": res, "rays": 4, "weighting": "cosine", "adaptive": False, "seed": 0,
            "texels": res * res, "rays_cast": 0, "seconds": 0.0, "rays_per_second": 0.0,
            "total_seconds": 0.0, "mesh_sha256": "0" * 64, "uv_source": "mesh", "mesh": "box.obj",
            "triangles": 12}


def test_write_then_read_is_exact(tmp_path):
    """Arbitrary float32 maps (not the 16-bit steps of a PNG) come back bit for bit."""
    rng = np.random.default_rng(7)
    v = rng.random((16, 16), dtype=np.float32)
    b = rng.normal(size=(16, 16, 3)).astype(np.float32)
    b /= np.linalg.norm(b, axis=-1, keepdims=True)
    cov = rng.random((16, 16)) < 0.6
    out = write_bundle(tmp_path / "box.vm", _box(), v, b, cov, _meta(16))
    back = read_bundle(out)
    np.testing.assert_array_equal(back.visibility, v)
    np.testing.assert_array_equal(back.bent, b)
    np.testing.assert_array_equal(back.coverage, cov)


def to_version_1(path):
    """Rewrite a bundle as version 1 wrote it: visibility.exr with the old names, version 1."""
    pixels, attrs = read_image(path / "visibility.exr")
    names = attrs["channelnames"]
    col = {n: pixels[..., names.index(n)] for n in names}
    old = np.dstack([col["R"], col["bent_x"], col["bent_y"], col["bent_z"], col["coverage"]])
    write_exr(path / "visibility.exr", old, ("visibility", "bent.x", "bent.y", "bent.z", "coverage"),
              {"vismap:version": 1})
    meta = json.loads((path / "bake.json").read_text())
    meta.pop("bundle_mesh")
    (path / "bake.json").write_text(json.dumps(dict(meta, version=1)))


def test_version_1_bundles_still_read(bundle, tmp_path):
    old = tmp_path / "old.vm"
    shutil.copytree(bundle.path, old)
    to_version_1(old)
    back = read_bundle(old)
    assert back.meta["version"] == 1
    np.testing.assert_array_equal(back.visibility, bundle.visibility)
    np.testing.assert_array_equal(back.bent, bundle.bent)
    np.testing.assert_array_equal(back.coverage, bundle.coverage)


def test_old_layout_under_the_new_version_is_one_line(bundle, tmp_path):
    old = tmp_path / "mixed.vm"
    shutil.copytree(bundle.path, old)
    to_version_1(old)
    meta = json.loads((old / "bake.json").read_text())
    (old / "bake.json").write_text(json.dumps(dict(meta, version=2)))
    with pytest.raises(UserError, match="vismap:version"):
        read_bundle(old)
    pixels, attrs = read_image(old / "visibility.exr")
    write_exr(old / "visibility.exr", pixels, attrs["channelnames"], {"vismap:version": 2})
    with pytest.raises(UserError, match="expected R, G, B, bent_x"):
        read_bundle(old)


def test_rgb_that_differ_are_refused(bundle, tmp_path):
    """R, G and B all hold V: an edit that changes one of them is not a map vismap wrote."""
    copy = tmp_path / "edited.vm"
    shutil.copytree(bundle.path, copy)
    pixels, attrs = read_image(copy / "visibility.exr")
    g = attrs["channelnames"].index("G")
    pixels[5, 7, g] = pixels[5, 7, g] * 0.5
    write_exr(copy / "visibility.exr", pixels, attrs["channelnames"], {"vismap:version": 2})
    with pytest.raises(UserError, match="R, G, B differ"):
        read_bundle(copy)


@pytest.mark.parametrize("version", [0, 4, True, "2", None])
def test_unknown_versions_say_bake_it_again(bundle, tmp_path, version):
    copy = tmp_path / "v.vm"
    shutil.copytree(bundle.path, copy)
    meta = json.loads((copy / "bake.json").read_text())
    (copy / "bake.json").write_text(json.dumps(dict(meta, version=version)))
    with pytest.raises(UserError, match="bake it again"):
        read_bundle(copy)


# ------------------------------------------------------------- what other tools make of it

@pytest.mark.skipif(shutil.which("oiiotool") is None, reason="oiiotool is not installed")
def test_oiiotool_lists_the_channels_and_their_meaning(bundle):
    info = subprocess.run(["oiiotool", "--info", "-v", str(bundle.path / "visibility.exr")],
                          capture_output=True, text=True, timeout=60, check=True).stdout
    listed = next(line for line in info.splitlines() if "channel list:" in line)
    assert [c.strip() for c in listed.split(":", 1)[1].split(",")][:3] == ["R", "G", "B"]
    assert sorted(c.strip() for c in listed.split(":", 1)[1].split(",")) == sorted(VISIBILITY_CHANNELS)
    assert re.search(rf":\s+{RES} x\s+{RES}, 7 channel, float openexr", info), info
    assert "vismap:channels" in info and "bent normal" in info and "coverage: 1 where" in info


@pytest.mark.skipif(shutil.which("exrheader") is None, reason="exrheader (openexr) is not installed")
def test_exrheader_sees_one_scanline_part(bundle):
    text = subprocess.run(["exrheader", str(bundle.path / "visibility.exr")],
                          capture_output=True, text=True, timeout=60, check=True).stdout
    assert "flags 0x0" in text                   # single part, no multi-part / deep bits
    for name in VISIBILITY_CHANNELS:
        assert f"    {name}, 32-bit floating-point" in text
    assert "vismap:channels (type string)" in text


BLENDER_SCRIPT = r'''
import json, sys
import bpy
import numpy
if not hasattr(numpy, "bool"):      # Debian 12's Blender 3.4 glTF importer uses np.bool (numpy < 1.24)
    numpy.bool = bool
exr, glb = sys.argv[sys.argv.index("--") + 1:]
img = bpy.data.images.load(exr)
out = {"exr": {"size": list(img.size), "type": img.type, "channels": img.channels,
               "pixels": list(img.pixels[:])}}
bpy.ops.import_scene.gltf(filepath=glb)
found = []
for mat in bpy.data.materials:
    if not mat.use_nodes:
        continue
    for node in mat.node_tree.nodes:
        if node.bl_idname != "ShaderNodeGroup" or "glTF" not in (node.node_tree.name if node.node_tree else ""):
            continue
        socket = node.inputs.get("Occlusion")
        seen, upstream = [], [link.from_node for link in socket.links] if socket else []
        while upstream:
            n = upstream.pop()
            seen.append(n.bl_idname)
            if n.bl_idname == "ShaderNodeTexImage" and n.image:
                found.append({"material": mat.name, "group": node.node_tree.name, "path": seen,
                              "size": list(n.image.size), "colorspace": n.image.colorspace_settings.name,
                              "red": list(n.image.pixels[:])[0::n.image.channels]})
                break
            upstream += [l.from_node for i in n.inputs for l in i.links]
out["occlusion"] = found
print("VISMAP" + json.dumps(out))
'''


def run_blender(*files) -> dict:
    done = subprocess.run(["blender", "-b", "--factory-startup", "--python-expr", BLENDER_SCRIPT,
                           "--", *map(str, files)], capture_output=True, text=True, timeout=300)
    lines = [line for line in done.stdout.splitlines() if line.startswith("VISMAP")]
    assert lines, done.stdout[-2000:] + done.stderr[-2000:]
    return json.loads(lines[-1][len("VISMAP"):])


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("blender") is None, reason="Blender is not installed")
def test_blender_sees_v_and_wires_the_occlusion_texture(bundle):
    seen = run_blender(bundle.path / "visibility.exr", bundle.path / "mesh.glb")
    exr = seen["exr"]
    assert exr["size"] == [RES, RES] and exr["type"] == "IMAGE", exr["size"]  # not 0×0 multilayer
    rgba = np.asarray(exr["pixels"], dtype=np.float32).reshape(RES, RES, exr["channels"])[::-1]
    for c in range(3):                                   # Blender's rows run bottom-up
        np.testing.assert_array_equal(rgba[..., c], bundle.visibility)
    occlusion = seen["occlusion"]
    assert len(occlusion) == 1, occlusion                # one material, its Occlusion wired
    assert occlusion[0]["size"] == [RES, RES] and occlusion[0]["colorspace"] == "Non-Color"
    red = np.asarray(occlusion[0]["red"]).reshape(RES, RES)[::-1]
    np.testing.assert_allclose(red, bundle.visibility, atol=0.5 / 65535 + 1e-6, rtol=0)
