"""The atlas cache (baker.uvs.atlas_cache): a re-bake reuses the atlas without starting xatlas and
gives the same bytes; entries are keyed by what decides the atlas, written atomically, and
never trusted (a corrupt or stale entry is rebuilt)."""

from __future__ import annotations

import os
import re
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh

from baker.uvs import atlas as atlas_mod
from baker.uvs import atlas_cache
from baker.uvs.atlas import ensure_uvs
from baker.uvs.plan import uv_problems
from baker.meshes.mesh import Mesh
from baker.meshes.normals import crease_normals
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


# --- the cap: least recently used entries go after a store, nothing else in the folder does ---

def tiny() -> dict:
    """A worker result that passes `valid` for a mesh of 3 vertices and 1 face."""
    return {"vmapping": np.arange(3, dtype=np.uint32), "indices": np.array([[0, 1, 2]], np.uint32),
            "uv": np.array([[0, 0], [1, 0], [0, 1]], np.float32), "size": np.array([8, 8, 1, 0], np.int32)}


def key(n: int) -> str:
    return f"{n:064x}"


def put(n: int, mtime: float) -> Path:
    """Entry `n`, stored (under the default cap) and dated `mtime`."""
    assert atlas_cache.store(key(n), tiny())
    path = atlas_cache.entry_path(key(n))
    os.utime(path, (mtime, mtime))
    return path


def kept(root: Path) -> set[int]:
    """The entries in `root` (files or not), by number."""
    return {int(p.stem, 16) for p in root.iterdir() if re.fullmatch(r"[0-9a-f]{64}\.npz", p.name)}


@pytest.fixture
def five(cache, monkeypatch) -> int:
    """Entries 0..4, dated oldest (0) to newest (4), a day ago; the size of one (all equal)."""
    monkeypatch.delenv(atlas_cache.MAX_ENV, raising=False)
    day_ago = time.time() - 86400
    sizes = {put(n, day_ago + 60 * n).stat().st_size for n in range(5)}
    (size,) = sizes
    return size


def test_a_store_over_the_cap_removes_the_least_recently_used(cache, five, monkeypatch):
    monkeypatch.setenv(atlas_cache.MAX_ENV, str(3 * five + five // 2))    # room for 3.5 entries
    lines = []
    assert atlas_cache.store(key(9), tiny(), report=lines.append)
    assert kept(cache) == {3, 4, 9}                 # 6 entries: the 3 oldest went, in age order
    assert lines == [f"atlas cache: removed 3 least recently used entries to stay under "
                     f"{(3 * five + five // 2) / 1024:.3g} KiB ({atlas_cache.MAX_ENV})"]
    assert atlas_cache.store(key(10), tiny())
    assert kept(cache) == {4, 9, 10}


def test_under_the_cap_nothing_is_removed(cache, five, monkeypatch):
    monkeypatch.setenv(atlas_cache.MAX_ENV, str(6 * five))
    assert atlas_cache.store(key(9), tiny())
    assert kept(cache) == {0, 1, 2, 3, 4, 9}
    monkeypatch.setenv(atlas_cache.MAX_ENV, str(6 * five))     # exactly at the cap: all stay
    assert atlas_cache.store(key(9), tiny())
    assert kept(cache) == {0, 1, 2, 3, 4, 9}


def test_a_hit_makes_an_entry_the_most_recently_used(cache, five, monkeypatch):
    before = atlas_cache.entry_path(key(0)).stat().st_mtime
    assert atlas_cache.load(key(0), 3, 1) is not None           # the oldest, used now
    assert atlas_cache.entry_path(key(0)).stat().st_mtime > before + 3600
    assert atlas_cache.load(key(1), 3, 2) is None               # a miss (invalid here) refreshes nothing
    assert atlas_cache.entry_path(key(1)).stat().st_mtime < before + 3600
    monkeypatch.setenv(atlas_cache.MAX_ENV, str(3 * five))
    assert atlas_cache.store(key(9), tiny())
    assert kept(cache) == {0, 4, 9}


def test_the_new_entry_stays_even_alone_over_the_cap(cache, five, monkeypatch):
    monkeypatch.setenv(atlas_cache.MAX_ENV, "1")
    assert atlas_cache.store(key(9), tiny())
    assert kept(cache) == {9}
    assert atlas_cache.load(key(9), 3, 1) is not None


def test_only_entries_are_counted_or_removed(cache, five, monkeypatch, tmp_path):
    old = time.time() - 2 * atlas_cache.STALE_TEMP_S
    big = b"x" * (100 * five)
    others = {"notes.txt": big, f"{key(5)}.npz.bak": big, f"{key(0xabc).upper()}.npz": big,
              f"{key(7)}.npy": big, f"{key(8)[:-1]}.npz": big, "a.npz": big,
              f".{key(0)}.abc123_x.npz": b"a writer at work"}
    for name, data in others.items():
        (cache / name).write_bytes(data)
        os.utime(cache / name, (old, old))
    os.utime(cache / f".{key(0)}.abc123_x.npz")                  # fresh: a live writer's
    stale = cache / f".{key(1)}.k2j4_9zq.npz"                   # a crashed writer's, 2 h old
    stale.write_bytes(big)
    os.utime(stale, (old, old))
    (cache / f"{key(11)}.npz").mkdir()                          # named like an entry, not a file
    outside = tmp_path / "elsewhere.npz"
    outside.write_bytes(big)
    (cache / f"{key(12)}.npz").symlink_to(outside)              # nor is a link
    monkeypatch.setenv(atlas_cache.MAX_ENV, str(6 * five))      # the 6 entries fit: nothing else counts
    assert atlas_cache.store(key(9), tiny())
    assert kept(cache) - {11, 12} == {0, 1, 2, 3, 4, 9}
    assert not stale.exists()
    for name, data in others.items():
        assert (cache / name).read_bytes() == data, name
    assert (cache / f"{key(11)}.npz").is_dir() and (cache / f"{key(12)}.npz").is_symlink()
    monkeypatch.setenv(atlas_cache.MAX_ENV, "1")
    assert atlas_cache.store(key(9), tiny())
    assert kept(cache) - {11, 12} == {9}
    assert outside.read_bytes() == big
    for name, data in others.items():
        assert (cache / name).read_bytes() == data, name


def test_files_another_bake_removes_or_uses_meanwhile_are_skipped(cache, five, monkeypatch):
    """Another process, simulated: entry 0 goes between the listing and its stat, entry 1 just
    before our unlink (it still counts as gone), entry 2 is used (a hit) before we unlink it."""
    real_stat, real_unlink = os.stat, os.unlink
    stats = {}

    def stat(path, *args, **kwargs):
        name = os.path.basename(path)
        stats[name] = stats.get(name, 0) + 1
        if name == f"{key(0)}.npz":
            real_unlink(path)
        if name == f"{key(2)}.npz" and stats[name] == 2:
            os.utime(path)
        return real_stat(path, *args, **kwargs)

    def unlink(path, *args, **kwargs):
        if os.path.basename(path) == f"{key(1)}.npz":
            real_unlink(path)
        return real_unlink(path, *args, **kwargs)

    monkeypatch.setattr(os, "stat", stat)
    monkeypatch.setattr(os, "unlink", unlink)
    monkeypatch.setenv(atlas_cache.MAX_ENV, str(3 * five))
    assert atlas_cache.store(key(9), tiny())                    # 6 entries, room for 3
    assert kept(cache) == {2, 4, 9}                             # 0, 1 gone; 2 used: 3 went instead


def test_an_entry_evicted_while_read_is_read_whole_or_missed(cache, five, monkeypatch):
    real_load = np.load

    def load_then_evicted(path, *args, **kwargs):
        d = real_load(path, *args, **kwargs)
        os.unlink(path)                                         # gone after the open
        return d

    monkeypatch.setattr(np, "load", load_then_evicted)
    out = atlas_cache.load(key(0), 3, 1)                        # the open file reads whole
    assert out is not None and all(np.array_equal(out[k], v) for k, v in tiny().items())
    assert not atlas_cache.entry_path(key(0)).exists()
    monkeypatch.setattr(np, "load", real_load)
    assert atlas_cache.load(key(0), 3, 1) is None               # gone before: a miss


def test_the_folder_is_listed_after_a_store_never_on_a_hit(cache, five, monkeypatch):
    listed, real_listdir = [], os.listdir
    monkeypatch.setattr(os, "listdir", lambda p: listed.append(p) or real_listdir(p))
    for n in range(5):
        assert atlas_cache.load(key(n), 3, 1) is not None
    assert listed == []
    assert atlas_cache.store(key(9), tiny())
    assert listed == [cache]


@pytest.mark.parametrize("text, n", [("123456", 123456), ("500M", 500 << 20), ("2G", 2 << 30),
                                     ("2g", 2 << 30), ("64K", 65536), ("64kb", 65536),
                                     ("1.5GiB", 3 << 29), (" 3 T ", 3 << 40), ("100B", 100),
                                     (".5K", 512), ("123456789012345678901", 123456789012345678901)])
def test_sizes_parse(text, n):
    assert atlas_cache.parse_size(text) == n


@pytest.mark.parametrize("text", ["0", "0M", "0.0", "-1", "abc", "2X", "1e9", "G", "2 GB B", "100iB",
                                  "0.4", "inf"])
def test_what_is_no_size(text):
    assert atlas_cache.parse_size(text) is None


def test_the_cap_defaults_to_2_gib_and_a_bad_one_says_so_once(monkeypatch, capsys):
    monkeypatch.setattr(atlas_cache, "_warned", set())
    monkeypatch.delenv(atlas_cache.MAX_ENV, raising=False)
    lines = []
    assert atlas_cache.max_bytes(lines.append) == atlas_cache.DEFAULT_MAX_BYTES == 2 * 1024**3
    monkeypatch.setenv(atlas_cache.MAX_ENV, "")
    assert atlas_cache.max_bytes(lines.append) == 2 << 30
    monkeypatch.setenv(atlas_cache.MAX_ENV, "750M")
    assert atlas_cache.max_bytes(lines.append) == 750 << 20
    assert lines == []
    for value, why in (("0", "is no cap (to turn the cache off: VISMAP_ATLAS_CACHE=0)"),
                       ("lots", "is not a size in bytes (e.g. 500M, 2G)")):
        monkeypatch.setenv(atlas_cache.MAX_ENV, value)
        for _ in range(3):
            assert atlas_cache.max_bytes(lines.append) == 2 << 30
        assert lines == [f"warning: {atlas_cache.MAX_ENV}={value!r} {why}; the atlas cache keeps "
                         f"its default cap of 2 GiB"]
        lines.clear()
    monkeypatch.setenv(atlas_cache.MAX_ENV, "2Q")                # no report: one line on stderr
    assert atlas_cache.max_bytes() == atlas_cache.max_bytes() == 2 << 30
    assert capsys.readouterr().err.count(f"{atlas_cache.MAX_ENV}='2Q' is not a size") == 1


def test_a_bad_cap_still_caches_and_bounds(cache, five, monkeypatch, capsys):
    monkeypatch.setattr(atlas_cache, "_warned", set())
    monkeypatch.setenv(atlas_cache.MAX_ENV, "0")
    assert atlas_cache.store(key(9), tiny())
    assert kept(cache) == {0, 1, 2, 3, 4, 9}                    # the default cap: all fit
    assert "is no cap" in capsys.readouterr().err


def test_concurrent_stores_and_loads_stay_bounded_and_never_raise(cache, monkeypatch):
    monkeypatch.setenv(atlas_cache.MAX_ENV, "1")
    assert atlas_cache.store(key(0), tiny())
    size = atlas_cache.entry_path(key(0)).stat().st_size
    monkeypatch.setenv(atlas_cache.MAX_ENV, str(4 * size))
    errors, stored = [], []

    def bake(first):
        try:
            for n in range(first, first + 40):
                stored.append(atlas_cache.store(key(n), tiny()))
                for m in (n, n - 3, n + 500):
                    out = atlas_cache.load(key(m), 3, 1)
                    assert out is None or atlas_cache.valid(out, 3, 1)
        except Exception as exc:   # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=bake, args=(1000 * t,)) for t in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and all(stored) and len(stored) == 160
    assert 1 <= len(entries(cache)) <= 4 + 3    # each store ends at the cap, bar the others' new ones
    assert atlas_cache.store(key(99), tiny())
    assert 99 in kept(cache) and 1 <= len(entries(cache)) <= 4
    assert [p for p in cache.iterdir() if p.name.startswith(".")] == []


def test_a_bake_under_a_tiny_cap_keeps_its_own_atlas(cache, monkeypatch):
    monkeypatch.setenv(atlas_cache.MAX_ENV, "1")
    ensure_uvs(ball(1), "atlas", resolution=32)
    ensure_uvs(ball(2), "atlas", resolution=32)                 # the first atlas goes
    assert len(entries(cache)) == 1
    no_child(monkeypatch)
    ensure_uvs(ball(2), "atlas", resolution=32)                 # the last one is a hit
