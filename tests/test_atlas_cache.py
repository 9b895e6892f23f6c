"""The atlas cache (baker.atlas_cache): a re-bake reuses the atlas without starting xatlas and
gives the same bytes; entries are keyed by what decides the atlas, written atomically, and
never trusted (a corrupt or stale entry is rebuilt)."""

from __future__ import annotations

import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh

from baker import atlas as atlas_mod
from baker import atlas_cache
from baker.atlas import ensure_uvs, uv_problems
from baker.mesh import Mesh, crease_normals
from viewer.cli import main


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    """The atlas cache on, in this test's own folder: `<VISMAP_CACHE>/../atlases`."""
    monkeypatch.setenv("VISMAP_CACHE", str(tmp_path / "cache" / "scenes"))
    monkeypatch.setenv(atlas_cache.ENABLE_ENV, "1")
    root = atlas_cache.cache_root()
    assert root == tmp_path / "cache" / "atlases"
    return root


def ball(subdivisions=2) -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    v, f, n, _ = crease_normals(np.asarray(s.vertices), np.asarray(s.faces, dtype=np.int64), None)
    return Mesh(vertices=v, faces=f, normals=n, uvs=None, name="ball", source_sha256="",
                skipped_degenerate=0)


def no_child(monkeypatch):
    """From here on, starting the xatlas child fails the test."""
    def refuse(*args, **kwargs):
        raise AssertionError("the xatlas child was started")
    monkeypatch.setattr(atlas_mod, "run_child", refuse)


def entries(root: Path) -> list[Path]:
    return sorted(root.glob("*.npz"))


def test_cache_root_follows_the_scene_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("VISMAP_CACHE", str(tmp_path / "x" / "scenes"))
    assert atlas_cache.cache_root() == tmp_path / "x" / "atlases"
    monkeypatch.delenv("VISMAP_CACHE")
    assert atlas_cache.cache_root() == Path.home() / ".cache" / "vismap" / "atlases"
    for value, on in (("0", False), ("off", False), ("1", True), ("", True)):
        monkeypatch.setenv(atlas_cache.ENABLE_ENV, value)
        assert atlas_cache.enabled() is on


def test_a_rebake_reuses_the_atlas_and_gives_the_same_bytes(cache, tmp_path, monkeypatch, capsys):
    mesh_file = tmp_path / "ball.ply"
    trimesh.creation.icosphere(subdivisions=2).export(mesh_file)     # no UVs: an atlas is built
    flags = ["--resolution", "48", "--rays", "8"]
    assert main(["bake", str(mesh_file), "-o", str(tmp_path / "a.vm"), *flags]) == 0
    first = capsys.readouterr().out
    assert "atlas: built by xatlas, cached" in first
    assert len(entries(cache)) == 1
    no_child(monkeypatch)
    assert main(["bake", str(mesh_file), "-o", str(tmp_path / "b.vm"), *flags]) == 0
    assert "atlas: from the cache" in capsys.readouterr().out
    for name in ("visibility.exr", "mesh.glb"):
        assert (tmp_path / "a.vm" / name).read_bytes() == (tmp_path / "b.vm" / name).read_bytes(), name


def test_the_key_is_what_decides_the_atlas(cache, monkeypatch):
    mesh = ball()
    ensure_uvs(mesh, "atlas", resolution=64, padding=2)
    ensure_uvs(mesh, "atlas", resolution=96, padding=2)     # resolution: another entry
    ensure_uvs(mesh, "atlas", resolution=64, padding=1)     # padding: another
    moved = replace(mesh, vertices=mesh.vertices * [1, 1.5, 1])
    ensure_uvs(moved, "atlas", resolution=64, padding=2)    # mesh content: another
    assert len(entries(cache)) == 4
    # the same mesh scaled by 4 (exactly) is the same input to xatlas (a unit copy): a hit
    no_child(monkeypatch)
    shifted = replace(mesh, vertices=mesh.vertices * 4.0)
    out, _ = ensure_uvs(shifted, "atlas", resolution=64, padding=2)
    again, _ = ensure_uvs(mesh, "atlas", resolution=64, padding=2)
    np.testing.assert_array_equal(out.uvs, again.uvs)
    # the worker's code is part of the key
    monkeypatch.setattr(atlas_cache, "_code_version", lambda: "another worker")
    with pytest.raises(AssertionError, match="xatlas child"):
        ensure_uvs(mesh, "atlas", resolution=64, padding=2)


def _corrupt(path: Path, how: str) -> None:
    if how == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
        return
    if how == "garbage":
        path.write_bytes(b"not a zip at all")
        return
    with np.load(path) as d:
        fields = {k: np.array(d[k]) for k in d.files}
    if how == "index out of range":
        fields["indices"][0, 0] = len(fields["vmapping"]) + 5
    elif how == "vertex map out of range":
        fields["vmapping"][-1] = 10**6
    elif how == "nan uv":
        fields["uv"][3, 1] = np.nan
    elif how == "wrong shape":
        fields["uv"] = fields["uv"][:-1]
    elif how == "old format":
        fields["format_version"] = np.int64(atlas_cache.FORMAT_VERSION - 1)
    elif how == "other key":
        fields["key"] = np.str_("0" * 64)
    with open(path, "wb") as fh:
        np.savez(fh, **fields)


@pytest.mark.parametrize("how", ["truncated", "garbage", "index out of range", "vertex map out of range",
                                 "nan uv", "wrong shape", "old format", "other key"])
def test_a_corrupt_entry_is_ignored_and_rebuilt(cache, monkeypatch, how):
    mesh = ball(1)
    good, _ = ensure_uvs(mesh, "atlas", resolution=64)
    (entry,) = entries(cache)
    _corrupt(entry, how)
    calls = []
    original = atlas_mod.run_child
    monkeypatch.setattr(atlas_mod, "run_child", lambda *a, **k: calls.append(1) or original(*a, **k))
    rebuilt, _ = ensure_uvs(mesh, "atlas", resolution=64)
    assert calls, "a corrupt entry was trusted"
    assert uv_problems(rebuilt) is None
    np.testing.assert_array_equal(rebuilt.uvs, good.uvs)
    np.testing.assert_array_equal(rebuilt.faces, good.faces)
    no_child(monkeypatch)                       # and the entry is whole again
    ensure_uvs(mesh, "atlas", resolution=64)


def test_off_writes_nothing_and_an_unwritable_cache_is_not_an_error(cache, monkeypatch, tmp_path):
    monkeypatch.setenv(atlas_cache.ENABLE_ENV, "0")
    ensure_uvs(ball(1), "atlas", resolution=32)
    assert not cache.exists()
    monkeypatch.setenv(atlas_cache.ENABLE_ENV, "1")
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("VISMAP_CACHE", str(blocker / "scenes"))     # atlases/ under a file
    lines = []
    out, _ = ensure_uvs(ball(1), "atlas", resolution=32, report=lines.append)
    assert uv_problems(out) is None and "could not be written" in lines[0]


def test_concurrent_bakes_share_one_whole_entry(cache):
    mesh, results, errors = ball(1), [], []

    def one():
        try:
            results.append(ensure_uvs(mesh, "atlas", resolution=64)[0])
        except Exception as exc:   # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=one) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for r in results[1:]:
        np.testing.assert_array_equal(r.uvs, results[0].uvs)
    assert len(entries(cache)) == 1
    assert [p.name for p in cache.iterdir()] == [entries(cache)[0].name]   # no temporary left
    key = entries(cache)[0].stem
    assert atlas_cache.load(key, len(mesh.vertices), len(mesh.faces)) is not None
