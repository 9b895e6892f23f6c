"""`vismap bake-many` here (no cluster: tests/baker/rays/test_cluster.py): every asset into DIR/<stem>.vm
with the same flags and the same bytes as `vismap bake`, colliding stems told apart, a bad file
failing alone (exit 1), bad arguments refused before any work (exit 2)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from baker.pipeline import batch
from baker.bundle.read import read_bundle
from baker.common.folders import sha256_file
from baker.common.errors import UserError
from scenes.library import scene_path
from viewer.cli import main

FLAGS = ("--resolution", "32", "--rays", "8", "--seed", "4")


def test_output_names_tell_colliding_stems_apart(tmp_path):
    paths = [Path("lib/chair/model.glb"), Path("lib/table/model.obj"), Path("x/head.glb"),
             Path("y/chair/model.ply"), Path("chair_model.glb")]
    names = [p.name for p in batch.output_names(paths, tmp_path)]
    assert names == ["chair_model.vm", "table_model.vm", "head.vm", "chair_model-2.vm",
                     "chair_model-3.vm"]
    assert len(set(names)) == len(names)
    # the plain case: the stem
    assert [p.name for p in batch.output_names([Path("a.glb"), Path("b.obj")], tmp_path)] == ["a.vm", "b.vm"]


def test_inputs_expand_globs_once_in_order(tmp_path):
    for name in ("b.glb", "a.glb", "sub/c.glb", "sub/d.obj"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_bytes(b"")
    got = batch.expand_inputs([str(tmp_path / "b.glb"), str(tmp_path / "**" / "*.glb")])
    assert [p.relative_to(tmp_path).as_posix() for p in got] == ["b.glb", "a.glb", "sub/c.glb"]
    assert batch.expand_inputs([str(tmp_path / "missing.glb")]) == [tmp_path / "missing.glb"]
    with pytest.raises(UserError, match="matches no file"):
        batch.expand_inputs([str(tmp_path / "*.stl")])


def test_bake_many_bakes_all_but_the_bad_file(tmp_path, capsys):
    src = tmp_path / "src"
    src.mkdir()
    for name in ("sphere-over-plane", "open-plane"):
        shutil.copy(scene_path(name), src / f"{name}.glb")
    (src / "zz-broken.glb").write_bytes(b"glTF but not really")
    out = tmp_path / "out"
    code = main(["bake-many", str(src / "*.glb"), str(tmp_path / "nowhere.obj"), "-o", str(out), *FLAGS])
    captured = capsys.readouterr()
    assert code == 1
    failures = captured.err.splitlines()
    assert len(failures) == 2 and all(" failed: " in line for line in failures)
    assert any("zz-broken.glb" in line for line in failures)
    assert any("nowhere.obj" in line for line in failures)
    table = [line for line in captured.out.splitlines() if line.startswith("| ")]
    assert len(table) == 1 + 4 and table[0].startswith("| asset | bundle | triangles | texels | seconds | status")
    assert sum(line.endswith("| ok |") for line in table) == 2
    assert "2 of 4 baked, 2 failed" in captured.out
    assert sorted(p.name for p in out.iterdir()) == ["open-plane.vm", "sphere-over-plane.vm"]
    # the same bytes as `vismap bake` with the same flags
    for name in ("sphere-over-plane", "open-plane"):
        one = tmp_path / f"{name}-alone.vm"
        assert main(["bake", str(src / f"{name}.glb"), "-o", str(one), "--quiet", *FLAGS]) == 0
        for f in ("visibility.exr", "ao.png", "bent_normals.png", "mesh.glb"):
            assert sha256_file(one / f) == sha256_file(out / f"{name}.vm" / f), (name, f)
        assert read_bundle(out / f"{name}.vm").meta["seed"] == 4


def test_bake_many_all_good_is_exit_0(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["bake-many", str(scene_path("open-plane")), "-o", str(out), "--quiet", *FLAGS]) == 0
    assert capsys.readouterr().out == ""
    assert read_bundle(out / (scene_path("open-plane").stem + ".vm")).resolution == 32


@pytest.mark.parametrize("argv, message", [
    (["bake-many", "-o", "DIR"], "no mesh given"),
    (["bake-many", "NOWHERE/*.glb", "-o", "DIR"], "matches no file"),
    (["bake-many", "MESH", "-o", "DIR", "--resolution", "3"], "resolution 3 out of range"),
])
def test_bad_arguments_are_exit_2(tmp_path, capsys, argv, message):
    argv = [a.replace("DIR", str(tmp_path / "o")).replace("NOWHERE", str(tmp_path / "none"))
            .replace("MESH", str(scene_path("open-plane"))) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_missing_output_flag_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bake-many", str(scene_path("open-plane"))])
    assert exc.value.code == 2


def test_adaptive_gives_the_mesh_back(tmp_path):
    out = tmp_path / "o"
    assert main(["bake-many", "--adaptive", str(scene_path("open-plane")), "-o", str(out), "--quiet",
                 "--resolution", "16", "--rays", "32"]) == 0
    assert read_bundle(out / (scene_path("open-plane").stem + ".vm")).meta["adaptive"] is True
