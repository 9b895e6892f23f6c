"""Hostile paths: glTF uris that leave the asset's folder, outputs named over inputs, globs
through link loops and over vismap's own bundles.

A glTF uri is a data: URI or a file in the asset's folder: an absolute path, '..', its
%-encoded spelling, a link out of the folder, a URL are one line and exit 2 (unless
`--trust-uris`), and a pipe or a device is never read.  An output that is an input, or lies in
a bundle, is refused before anything is written.  Each run that a regression could block is a
child process with a time limit; a canary file outside the named folders must appear in no
output, and a victim folder survives byte for byte.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

from baker.bundle.read import read_bundle
from baker.common.errors import UserError
from hostile import (CANARY, SKY, SMALL, _no_hostile_files_left, contents,  # noqa: F401
                     one_line, vismap)


# --- 1. glTF uris --------------------------------------------------------------------------

def quad_gltf(folder: Path, buffer_uri: str = "quad.bin", image_uri: str | None = None,
              **extra) -> tuple[Path, bytes]:
    """A unit quad (2 triangles, TEXCOORD_0) as quad.gltf with its buffer quad.bin beside it;
    `buffer_uri`, `image_uri` (a base-colour image) and `extra` document keys as given."""
    folder.mkdir(parents=True, exist_ok=True)
    p = np.float32([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    uv = np.float32([[0, 1], [1, 1], [1, 0], [0, 0]])
    blob = p.tobytes() + uv.tobytes() + np.uint16([0, 1, 2, 0, 2, 3]).tobytes()
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2}]}],
           "buffers": [{"uri": buffer_uri, "byteLength": len(blob)}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                           {"buffer": 0, "byteOffset": 48, "byteLength": 32},
                           {"buffer": 0, "byteOffset": 80, "byteLength": 12}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                          "min": [0, 0, 0], "max": [1, 1, 0]},
                         {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
                         {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}]}
    if image_uri is not None:
        doc.update(images=[{"uri": image_uri}], textures=[{"source": 0}],
                   materials=[{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}])
        doc["meshes"][0]["primitives"][0]["material"] = 0
    doc.update(extra)
    (folder / "quad.bin").write_bytes(blob)
    (folder / "quad.gltf").write_text(json.dumps(doc))
    return folder / "quad.gltf", blob


@pytest.fixture
def outside(tmp_path) -> Path:
    """A folder beside the asset's holding a canary (as an image) and a buffer-shaped canary."""
    folder = tmp_path / "outside"
    folder.mkdir()
    (folder / "canary.png").write_text(CANARY)
    (folder / "canary.bin").write_bytes(CANARY.encode().ljust(92, b"!"))
    return folder


def escapes(tmp_path: Path, outside: Path, name: str) -> dict[str, str]:
    """uris that leave the asset's folder tmp_path/asset for the canary `name` in `outside`."""
    asset = tmp_path / "asset"
    asset.mkdir(exist_ok=True)
    os.symlink(outside / name, asset / f"link-{name}")
    os.symlink(outside, asset / "linked-folder")
    return {"absolute": str(outside / name), "dotdot": f"../outside/{name}",
            "deep dotdot": f"sub/../../outside/{name}",
            "percent": f"%2E%2E/outside/{name}", "percent slash": f"..%2Foutside%2F{name}",
            "file url": f"file://{outside / name}", "link": f"link-{name}",
            "linked folder": f"linked-folder/{name}", "environ": "/proc/self/environ"}


@pytest.mark.parametrize("field", ["image", "buffer"])
def test_a_uri_that_leaves_the_folder_is_one_line_and_reads_nothing(tmp_path, outside, field):
    name = "canary.png" if field == "image" else "canary.bin"
    for how, uri in escapes(tmp_path, outside, name).items():
        path, _ = quad_gltf(tmp_path / "asset", **({"image_uri": uri} if field == "image"
                                                   else {"buffer_uri": uri}))
        out = tmp_path / "out.vm"
        run = vismap("bake", path, "-o", out, *SMALL)
        err = one_line(run, 2, f"{field} 0 uri")
        assert ("is a URL" if how == "file url" else "leaves the asset's folder") in err, (how, err)
        assert not out.exists(), how


def test_a_uri_inside_the_folder_through_a_link_that_stays_in_it_is_read(tmp_path):
    path, blob = quad_gltf(tmp_path / "asset", buffer_uri="data/quad.bin")
    (tmp_path / "asset" / "store").mkdir()
    (tmp_path / "asset" / "quad.bin").rename(tmp_path / "asset" / "store" / "quad.bin")
    os.symlink("store", tmp_path / "asset" / "data")
    run = vismap("bake", path, "-o", tmp_path / "in.vm", *SMALL)
    assert run.returncode == 0 and run.stderr == "", run.stderr
    assert read_bundle(tmp_path / "in.vm").meta["triangles"] == 2


def test_trust_uris_reads_a_buffer_outside_the_folder(tmp_path):
    path, blob = quad_gltf(tmp_path / "asset")
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "asset" / "quad.bin").rename(tmp_path / "elsewhere" / "quad.bin")
    quad_gltf(tmp_path / "asset", buffer_uri=str(tmp_path / "elsewhere" / "quad.bin"))
    (tmp_path / "asset" / "quad.bin").unlink()
    one_line(vismap("bake", path, "-o", tmp_path / "t.vm", *SMALL), 2, "--trust-uris")
    run = vismap("bake", path, "-o", tmp_path / "t.vm", "--trust-uris", *SMALL)
    assert run.returncode == 0 and run.stderr == "", run.stderr
    meta = json.loads((tmp_path / "t.vm" / "bake.json").read_text())
    assert meta["settings"]["trust_uris"] is True and meta["triangles"] == 2


def test_trust_uris_reads_a_cut_out_texture_outside_the_folder(tmp_path):
    """The textures the bake itself looks up (a MASK material's alpha) are read under the same
    rule: refused out of the folder, read with --trust-uris."""
    from PIL import Image

    Image.new("RGBA", (4, 4), (255, 255, 255, 0)).save(tmp_path / "alpha.png")
    path, _ = quad_gltf(tmp_path / "asset", image_uri="../alpha.png")
    doc = json.loads(path.read_text())
    doc["materials"][0].update(alphaMode="MASK")
    path.write_text(json.dumps(doc))
    one_line(vismap("bake", path, "-o", tmp_path / "t.vm", *SMALL), 2, "--trust-uris")
    run = vismap("bake", path, "-o", tmp_path / "t.vm", "--trust-uris", *SMALL)
    assert run.returncode == 0 and run.stderr == "", run.stderr
    assert json.loads((tmp_path / "t.vm" / "bake.json").read_text())["cutout_faces"] == 2


def test_a_special_file_as_a_uri_never_blocks_nor_reads_forever(tmp_path):
    """A named pipe in the folder and, trusted, /dev/zero: one line each, at once."""
    for field in ("image", "buffer"):
        asset = tmp_path / field
        path, _ = quad_gltf(asset)
        os.mkfifo(asset / "pipe")
        quad_gltf(asset, **({"image_uri": "pipe"} if field == "image" else {"buffer_uri": "pipe"}))
        one_line(vismap("bake", path, "-o", tmp_path / "p.vm", *SMALL, timeout=30), 2, "a named pipe")
        quad_gltf(asset, **({"image_uri": "/dev/zero"} if field == "image" else {"buffer_uri": "/dev/zero"}))
        one_line(vismap("bake", path, "-o", tmp_path / "p.vm", "--trust-uris", *SMALL, timeout=30),
                 2, "a device")
        assert not (tmp_path / "p.vm").exists()


def test_a_trusted_proc_file_is_read_only_as_far_as_the_buffer_declares(tmp_path):
    """/proc/self/environ as a buffer of 92 bytes, trusted: at most 92 bytes are read (the
    quad's geometry from them is what it is: a valid bake or one line, never more bytes)."""
    from baker.gltf.draco import buffer_data

    path, blob = quad_gltf(tmp_path / "asset", buffer_uri="/proc/self/environ")
    doc = json.loads(path.read_text())
    with pytest.raises(UserError, match="leaves the asset's folder"):
        buffer_data(path, doc, None)
    data = buffer_data(path, doc, None, trusted=True)[0]
    assert len(data) <= len(blob)


def test_a_crafted_bundle_mesh_glb_makes_view_read_nothing_outside(tmp_path, outside):
    """A bundle whose mesh.glb (and bake.json's sha256 of it) was rewritten to name a file
    outside as its image: reading its look is one line, the canary unread."""
    path, _ = quad_gltf(tmp_path / "asset")
    bundle = tmp_path / "crafted.vm"
    assert vismap("bake", path, "-o", bundle, *SMALL).returncode == 0
    glb = bundle / "mesh.glb"
    data = glb.read_bytes()
    (n,) = struct.unpack("<I", data[12:16])
    doc, rest = json.loads(data[20:20 + n]), data[20 + n:]
    doc["images"] = [{"uri": "../outside/canary.png"}]
    doc["textures"] = [{"source": 0}]
    doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<I4s", len(text), b"JSON") + text + rest
    glb.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    meta = json.loads((bundle / "bake.json").read_text())
    meta["bundle_mesh_sha256"] = hashlib.sha256(glb.read_bytes()).hexdigest()
    (bundle / "bake.json").write_text(json.dumps(meta))
    try:
        with pytest.raises(UserError, match="image 0 uri '../outside/canary.png' leaves") as info:
            read_bundle(bundle).look()
        assert CANARY not in str(info.value) and "\n" not in str(info.value)
    finally:
        shutil.rmtree(bundle)       # not a bundle the session's glTF-Validator scan should read


@pytest.mark.parametrize("edit, needle", [
    ({"extensionsRequired": ["EXT_vendor_thing"], "extensionsUsed": ["EXT_vendor_thing"]},
     "requires the extension 'EXT_vendor_thing', which vismap does not read"),
    ({"extensionsRequired": ["EXT_mesh_gpu_instancing"], "extensionsUsed": ["EXT_mesh_gpu_instancing"]},
     "requires the extension 'EXT_mesh_gpu_instancing'"),
    ({"extensionsRequired": [7]}, "requires the extension '7'"),
    ({"extensionsRequired": "KHR_texture_transform"}, "'extensionsRequired' is not a list"),
    ({"asset": {"version": "3.0"}}, "asset.version '3.0': vismap reads glTF 2.0"),
    ({"asset": {"version": 2}}, "asset.version '2'"),
    ({"asset": {"version": "2.0", "minVersion": "2.1"}}, "asset.minVersion '2.1'"),
])
def test_a_required_extension_or_a_version_vismap_does_not_read_is_one_line(tmp_path, edit, needle):
    path, _ = quad_gltf(tmp_path / "asset", **edit)
    one_line(vismap("bake", path, "-o", tmp_path / "e.vm", *SMALL), 2, needle)
    assert not (tmp_path / "e.vm").exists()


def test_required_extensions_of_appearance_only_are_baked(tmp_path):
    """KHR_materials_* and the texture formats change nothing vismap bakes: kept, baked."""
    names = ["KHR_materials_clearcoat", "KHR_texture_basisu", "KHR_mesh_quantization"]
    path, _ = quad_gltf(tmp_path / "asset", extensionsRequired=names, extensionsUsed=names,
                        asset={"version": "2.1", "minVersion": "2.0"})
    run = vismap("bake", path, "-o", tmp_path / "k.vm", *SMALL)
    assert run.returncode == 0 and run.stderr == "", run.stderr
    shutil.rmtree(tmp_path / "k.vm")   # requires what it does not use: not for the glTF-Validator


def test_a_bounded_read_allocates_what_it_reads_not_its_bound(tmp_path):
    """read_at_most reads in chunks: a 10-byte file under a 1 GiB bound costs kilobytes, and a
    /proc file (whose size says 0) is read whole, up to the bound."""
    import tracemalloc

    from baker.common.safe_files import read_at_most

    (tmp_path / "small").write_bytes(b"0123456789")
    tracemalloc.start()
    try:
        with open(tmp_path / "small", "rb") as fh:
            assert read_at_most(fh, 1 << 30) == b"0123456789"
        assert tracemalloc.get_traced_memory()[1] < 1 << 22
    finally:
        tracemalloc.stop()
    with open("/proc/self/status", "rb") as fh:
        assert b"Name:" in read_at_most(fh, 1 << 16)
    with open(tmp_path / "small", "rb") as fh:
        assert read_at_most(fh, 4) == b"01234"          # one more than the bound: "longer"


# --- 2. outputs over inputs ----------------------------------------------------------------

@pytest.fixture(scope="module")
def baked(tmp_path_factory) -> Path:
    """One small bundle of the quad, copied by each test that needs one."""
    folder = tmp_path_factory.mktemp("quad")
    path, _ = quad_gltf(folder / "asset")
    assert vismap("bake", path, "-o", folder / "B.vm", *SMALL).returncode == 0
    return folder / "B.vm"


@pytest.fixture
def work(baked, tmp_path) -> Path:
    """tmp_path holding B.vm (a copy of the quad's bundle), sky.exr, and links to sky.exr."""
    shutil.copytree(baked, tmp_path / "B.vm")
    shutil.copy(SKY, tmp_path / "sky.exr")
    shutil.copy(SKY, tmp_path / "in.residual.exr")
    os.link(tmp_path / "sky.exr", tmp_path / "hard.exr")
    os.symlink("sky.exr", tmp_path / "soft.exr")
    (tmp_path / "sky.png").write_bytes(b"a picture of mine")
    return tmp_path


def cli(capsys, folder: Path, *args) -> tuple[int, str]:
    """`vismap ARGS` in this process, from `folder`: (exit status, stderr)."""
    from viewer.cli import main

    here = os.getcwd()
    os.chdir(folder)
    try:
        code = main([str(a) for a in args])
    finally:
        os.chdir(here)
    return code, capsys.readouterr().err


@pytest.mark.parametrize("args, needle", [
    (("shade", "B.vm", "sky.exr", "--no-store", "-o", "B.vm/visibility.exr"), "in the vismap bundle"),
    (("shade", "B.vm", "sky.exr", "--no-store", "-o", "B.vm/shaded/mine.exr"), "in the vismap bundle"),
    (("shade", "B.vm", "sky.exr", "--no-store", "-o", "sky.exr"), "overwrite the input sky.exr"),
    (("shade", "B.vm", "sky.exr", "--no-store", "-o", "hard.exr"), "overwrite the input sky.exr"),
    (("filter-env", "sky.exr", "-o", "sky.exr"), "overwrite the input sky.exr"),
    (("filter-env", "soft.exr", "-o", "./nowhere/../sky.exr"), "overwrite the input soft.exr"),
    (("filter-env", "sky.exr", "-o", "hard.exr"), "overwrite the input sky.exr"),
    (("filter-env", "in.residual.exr", "-o", "in.exr"), "in.residual.exr: the output would overwrite"),
    (("filter-env", "sky.exr", "-o", "sky.exr", "--lights", "0"), "overwrite the input"),
    (("filter-env", "sky.exr", "-o", "B.vm/irradiance.exr"), "in the vismap bundle"),
    (("bake", "B.vm/mesh.glb", "-o", "B.vm/inner.vm", *SMALL), "in the vismap bundle"),
])
def test_an_output_over_an_input_or_in_a_bundle_is_refused_and_nothing_is_written(work, capsys, args, needle):
    before = contents(work)
    code, err = cli(capsys, work, *args)
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err
    assert contents(work) == before


def test_the_preview_beside_an_output_is_an_output_too(work, capsys):
    """filter-env writes OUT.png beside OUT.exr: over the input sky.png, it is refused."""
    before = contents(work)
    code, err = cli(capsys, work, "filter-env", "soft.exr", "-o", "sky.exr")
    assert code == 2 and "overwrite the input soft.exr" in err
    os.unlink(work / "soft.exr")
    code, err = cli(capsys, work, "filter-env", "sky.png", "-o", "sky.exr")
    assert code == 2 and "sky.png: the output would overwrite the input sky.png" in err
    assert contents(work) == before


def test_an_output_beside_a_bundle_is_written(work, capsys):
    code, err = cli(capsys, work, "shade", "B.vm", "sky.exr", "--no-store", "-o", "lit.exr", "--quiet")
    assert code == 0 and err == "" and (work / "lit.exr").is_file() and (work / "lit.png").is_file()
    # a bundle baked again from its own mesh.glb: read whole before the new folder is swapped in
    code, err = cli(capsys, work, "bake", "B.vm/mesh.glb", "-o", "B.vm", *SMALL)
    assert code == 0 and err == "" and read_bundle(work / "B.vm").meta["triangles"] == 2


# --- 3. bake-many globs --------------------------------------------------------------------

QUAD_OBJ = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n"


def test_a_glob_through_a_link_loop_finishes_and_finds_each_mesh_once(tmp_path):
    from baker.pipeline.batch import expand_inputs

    d = tmp_path / "D"
    (d / "a" / "b").mkdir(parents=True)
    (d / "a" / "one.obj").write_text(QUAD_OBJ)
    (d / "a" / "b" / "two.obj").write_text(QUAD_OBJ)
    for i in range(4):                       # followed, 4 links per folder: 4^depth paths
        os.symlink(d, d / "a" / "b" / f"loop{i}")
    os.symlink(d / "a", d / "alias")
    os.symlink(tmp_path / "outside-canary", d / "dangling")
    got = expand_inputs([str(d / "**" / "*.obj")])
    assert [p.relative_to(d).as_posix() for p in got] == ["a/b/two.obj", "a/one.obj"]
    run = vismap("bake-many", d / "**" / "*.obj", "-o", tmp_path / "out", *SMALL, timeout=120)
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["one.vm", "two.vm"]


def test_a_glob_over_proc_or_sys_is_one_line_at_once(tmp_path):
    for pattern in ("/proc/**/*.obj", "/sys/**/*.obj", "/dev/**/*.obj"):
        err = one_line(vismap("bake-many", pattern, "-o", tmp_path / "out", *SMALL, timeout=30),
                       2, "matches no file", "searches no /proc")
        assert repr(pattern) in err
    assert not (tmp_path / "out").exists()


def test_a_glob_past_its_bound_is_one_line(tmp_path, monkeypatch):
    from baker.pipeline import batch

    for i in range(30):
        (tmp_path / "many" / f"f{i}").mkdir(parents=True)
    monkeypatch.setattr(batch, "MAX_GLOB_ENTRIES", 20)
    with pytest.raises(UserError, match="more than 20 entries searched; name a narrower folder"):
        batch.expand_inputs([str(tmp_path / "many" / "**" / "*.obj")])


def test_a_rerun_on_the_same_glob_bakes_no_bundle_of_its_own(tmp_path):
    d = tmp_path / "D"
    (d / "sub").mkdir(parents=True)
    (d / "a.obj").write_text(QUAD_OBJ)
    (d / "sub" / "b.obj").write_text(QUAD_OBJ)
    for _ in range(2):                       # into D itself: its bundles land beside the meshes
        run = vismap("bake-many", d / "**" / "*.obj", "-o", d, "--force", *SMALL, timeout=120)
        assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in d.iterdir()) == ["a.obj", "a.vm", "b.vm", "sub"]
    found = vismap("bake-many", d / "**" / "*", "-o", tmp_path / "o", "--quiet", timeout=120)
    # mesh.glb inside a.vm/ and b.vm/ is never an input: only the two meshes are baked
    assert found.returncode == 0, found.stderr
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["a.vm", "b.vm"]


def test_bake_many_into_an_existing_bundle_is_refused(baked, tmp_path):
    shutil.copytree(baked, tmp_path / "B.vm")
    (tmp_path / "m.obj").write_text(QUAD_OBJ)
    before = contents(tmp_path / "B.vm")
    for out in (tmp_path / "B.vm", tmp_path / "B.vm" / "inner"):
        one_line(vismap("bake-many", tmp_path / "m.obj", "-o", out, *SMALL), 2, "in the vismap bundle")
    assert contents(tmp_path / "B.vm") == before


def test_a_newline_in_a_mesh_name_keeps_the_table_one_row_per_asset(tmp_path):
    (tmp_path / "bad\nname.obj").write_text(QUAD_OBJ)
    (tmp_path / "pipe|d.obj").write_text("not a mesh")
    (tmp_path / "ok.obj").write_text(QUAD_OBJ)
    run = vismap("bake-many", tmp_path / "*.obj", "-o", tmp_path / "out", "--resolution", "16",
                 "--rays", "4", timeout=120)
    assert run.returncode == 1
    rows = [line for line in run.stdout.splitlines() if line.startswith("| ")]
    assert len(rows) == 4 and all(line.count(" | ") == 5 for line in rows), run.stdout
    assert any("bad\\nname.obj" in row and "| ok |" in row for row in rows), rows
    assert any("pipe\\|d.obj" in row and "failed" in row for row in rows), rows
    err = run.stderr.strip().splitlines()
    assert len(err) == 1 and "pipe|d.obj: failed" in err[0], run.stderr


# --- 5. the lights file: a side output for engines, read back by its reference reader --------

def test_the_lights_file_holds_the_lights_shade_uses_and_reads_back_validated(work, capsys):
    """filter-env's OUT.lights.json is what `shade --model vm-lights` splits off the same
    environment itself (vismap's verbs read the environment, not the file); read_lights gives
    them back, refuses the file for another environment, and never blocks on a pipe."""
    from baker.common.folders import sha256_file
    from baker.environments.lights import Light, read_lights

    code, err = cli(capsys, work, "filter-env", "sky.exr", "-o", "irr.exr", "--no-report", "--quiet")
    assert code == 0 and err == ""
    from viewer.cli import main

    assert main(["shade", str(work / "B.vm"), str(work / "sky.exr"), "--model", "vm-lights",
                 "--no-store", "--json"]) == 0
    shaded = json.loads(capsys.readouterr().out)["models"]["vm-lights"]["lights"]
    sha = sha256_file(work / "sky.exr")
    lights = read_lights(work / "irr.lights.json", environment_sha256=sha)
    assert lights and lights == [Light.from_dict(d) for d in shaded]
    with pytest.raises(UserError, match="the lights of another environment"):
        read_lights(work / "irr.lights.json", environment_sha256="0" * 64)
    os.mkfifo(work / "pipe.lights.json")
    with pytest.raises(UserError, match="pipe.lights.json: not a regular file, it is a named pipe"):
        read_lights(work / "pipe.lights.json")
