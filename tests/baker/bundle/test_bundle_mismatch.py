"""A bundle whose mesh.glb is not the one baked: read_bundle says in one line what changed
(triangle and vertex counts, bounding box, UVs, against bake.json's "bundle_mesh"), both hashes,
and the command that bakes the source again; it loads mesh.glb only when the hash differs."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest
import trimesh

import baker.bundle.spec as bundle_spec
from baker.bundle.spec import mesh_record
from baker.bundle.read import read_bundle
from baker.common.folders import sha256_file
from baker.common.errors import UserError
from baker.common.images import write_exr
from scenes import analytic
from scenes.library import scene_path
from viewer.cli import main


def bake(tmp_path_factory, scene, res=32):
    out = tmp_path_factory.mktemp(scene) / f"{scene}.vm"
    assert main(["bake", str(scene_path(scene)), "-o", str(out), "--quiet",
                 "--resolution", str(res), "--rays", "4"]) == 0
    return out


@pytest.fixture(scope="module")
def mask(tmp_path_factory):
    return bake(tmp_path_factory, "face-mask")


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    return bake(tmp_path_factory, "sphere-over-plane")


def load(glb) -> trimesh.Trimesh:
    return trimesh.load(str(glb), force="mesh", process=False)


def edited(bundle, tmp_path, edit):
    """A copy of `bundle` whose mesh.glb went through `edit(path)`; the refusal's text."""
    copy = tmp_path / bundle.name
    shutil.copytree(bundle, copy)
    edit(copy / "mesh.glb")
    with pytest.raises(UserError) as caught:
        read_bundle(copy)
    text = str(caught.value)
    assert len(text.splitlines()) == 1 and "belong together" in text, text
    meta = json.loads((copy / "bake.json").read_text())
    assert f"sha256 {sha256_file(copy / 'mesh.glb')[:12]}…" in text
    assert f"bake.json says {meta['bundle_mesh_sha256'][:12]}…" in text
    assert text.endswith(f"vismap bake {meta['mesh']} -o {copy} --resolution 32 --rays 4"), text
    return text


def export(mesh, glb):
    glb.write_bytes(mesh.export(file_type="glb"))


def test_the_record_is_what_mesh_glb_holds_exactly(tmp_path_factory):
    """The open plane: 8×8 quads over the UV rectangle OPEN_PLANE_UV, so the UV area and
    bounds are known exactly; the counts are those trimesh reads back."""
    out = bake(tmp_path_factory, "open-plane", res=16)
    meta = json.loads((out / "bake.json").read_text())
    record = meta["bundle_mesh"]
    assert record == mesh_record(load(out / "mesh.glb"))
    assert record["triangles"] == meta["triangles"] == 128 and record["vertices"] == 81
    u0, v0, u1, v1 = analytic.OPEN_PLANE_UV
    assert record["uv"]["area"] == pytest.approx((u1 - u0) * (v1 - v0), rel=1e-6)
    np.testing.assert_allclose(record["uv"]["bounds"], [[u0, v0], [u1, v1]], atol=1e-7)


def test_merged_vertices_and_seams_are_named(sphere, tmp_path):
    """merge_vertices across UV seams (merge_tex): fewer vertices, and the seams' UVs change."""
    before = load(sphere / "mesh.glb")
    merged = before.copy()
    merged.merge_vertices(merge_tex=True, merge_norm=True)
    assert len(merged.vertices) < len(before.vertices)
    text = edited(sphere, tmp_path, lambda glb: export(merged, glb))
    assert f"it has {len(merged.vertices):,} vertices where the bake wrote {len(before.vertices):,}" in text
    assert "different UVs" in text
    assert f"(the same: {len(before.faces):,} triangles, bounding box)" in text


def test_split_vertices_keep_the_uvs(mask, tmp_path):
    """A tool that writes every triangle with its own three vertices: counts change, UVs not."""
    soup = load(mask / "mesh.glb")
    faces = len(soup.faces)
    soup.unmerge_vertices()
    text = edited(mask, tmp_path, lambda glb: export(soup, glb))
    assert f"it has {3 * faces:,} vertices where the bake wrote" in text
    assert f"(the same: {faces:,} triangles, bounding box, UVs)" in text


def test_dropped_uvs(mask, tmp_path):
    mesh = load(mask / "mesh.glb")
    bare = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    text = edited(mask, tmp_path, lambda glb: export(bare, glb))
    assert "it has no UVs (the baked UVs were dropped)" in text
    assert f"{len(mesh.faces):,} triangles, {len(mesh.vertices):,} vertices, bounding box)" in text


def test_other_uvs(mask, tmp_path):
    mesh = load(mask / "mesh.glb")
    area = mesh_record(mesh)["uv"]["area"]
    mesh.visual.uv = 0.5 * mesh.visual.uv
    text = edited(mask, tmp_path, lambda glb: export(mesh, glb))
    assert f"different UVs (UV area {area / 4:.4g} where the baked UVs cover {area:.4g})" in text


def test_fewer_triangles_and_a_move(mask, tmp_path):
    mesh = load(mask / "mesh.glb")
    faces = len(mesh.faces)
    mesh.update_faces(np.arange(faces) < faces // 2)
    mesh.apply_translation([0.0, 0.0, 1.0])
    text = edited(mask, tmp_path, lambda glb: export(mesh, glb))
    assert f"{faces // 2:,} triangles where the bake wrote {faces:,}" in text
    assert "a different bounding box (moved, rotated or scaled)" in text


def test_same_mesh_other_bytes(mask, tmp_path):
    """A plain re-export (or one byte appended): nothing bake.json records differs, and the line
    says so instead of inventing a change."""
    text = edited(mask, tmp_path, lambda glb: export(load(glb), glb))
    assert re.search(r"its [\d,]+ triangles, [\d,]+ vertices, bounding box, UVs are the bake's "
                     r"as far as bake.json tells, but not its bytes", text), text

    def append(glb):
        with open(glb, "ab") as fh:
            fh.write(b"\0")
    assert "but not its bytes" in edited(mask, tmp_path / "b", append)


def test_a_corrupt_glb_is_one_line(mask, tmp_path):
    text = edited(mask, tmp_path, lambda glb: glb.write_bytes(glb.read_bytes()[:600]))
    assert "it cannot be read: unreadable mesh" in text


def test_points_instead_of_triangles_is_one_line(mask, tmp_path):
    cloud = trimesh.PointCloud(load(mask / "mesh.glb").vertices)
    text = edited(mask, tmp_path, lambda glb: export(cloud, glb))
    assert "it cannot be read: " in text


def test_a_version_1_bundle_compares_the_triangles(mask, tmp_path):
    """Version 1 bake.json has no "bundle_mesh": its "triangles" is what can be compared."""
    copy = tmp_path / "v1" / "mask.vm"
    shutil.copytree(mask, copy)
    meta = json.loads((copy / "bake.json").read_text())
    meta.pop("bundle_mesh")
    (copy / "bake.json").write_text(json.dumps(meta))
    mesh = load(copy / "mesh.glb")
    mesh.update_faces(np.arange(len(mesh.faces)) % 3 != 0)
    text = edited(copy, tmp_path, lambda glb: export(mesh, glb))
    assert f"it has {len(mesh.faces):,} triangles where the bake wrote {meta['triangles']:,}" in text
    assert "vertices" not in text.split("; sha256")[0] and "UVs" not in text


def test_the_command_line_is_one_line_exit_2(mask, tmp_path, capsys):
    copy = tmp_path / "cli.vm"
    shutil.copytree(mask, copy)
    export(trimesh.Trimesh(load(copy / "mesh.glb").vertices, load(copy / "mesh.glb").faces,
                           process=False), copy / "mesh.glb")
    env = tmp_path / "sky.exr"
    write_exr(env, np.ones((8, 16, 3), np.float32))
    capsys.readouterr()
    assert main(["shade", str(copy), str(env), "--no-store"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert "no UVs" in err and "vismap bake face-mask" in err


def test_the_mesh_is_loaded_only_when_the_hash_differs(mask, monkeypatch):
    def refuse(path):
        raise AssertionError("mesh.glb loaded for a bundle whose hash matches")
    monkeypatch.setattr(bundle_spec, "load_bundle_mesh", refuse)
    assert read_bundle(mask).resolution == 32


REEXPORT = r'''
import sys, bpy, numpy
if not hasattr(numpy, "bool"):      # Debian 12's Blender 3.4 glTF importer uses np.bool (numpy < 1.24)
    numpy.bool = bool
src, dst = sys.argv[sys.argv.index("--") + 1:]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=src)
bpy.ops.export_scene.gltf(filepath=dst, export_format="GLB")
'''


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("blender") is None, reason="Blender is not installed")
def test_a_blender_re_export_is_named_as_such(mask, tmp_path):
    """Blender's glTF round trip keeps counts, bounds and UVs (to float32 rounding)."""
    def reexport(glb):
        src = tmp_path / "src.glb"
        shutil.copy(glb, src)
        subprocess.run(["blender", "-b", "--factory-startup", "--python-expr", REEXPORT, "--",
                        str(src), str(glb)], capture_output=True, timeout=300, check=True)
        assert sha256_file(glb) != sha256_file(src)
    text = edited(mask, tmp_path, reexport)
    assert "bounding box, UVs are the bake's as far as bake.json tells, but not its bytes" in text
