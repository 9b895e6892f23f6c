"""Hostile files in the folders vismap reads and writes: symbolic links, named pipes, devices,
poisoned and oversized cache entries, deep JSON.

vismap follows no link it did not make, opens only regular files (a pipe or a device is never
opened), bounds every read and deletes only its own files.  So each case is one line on stderr
and exit 2, or a valid result with the bad file treated as absent (a cache entry, a checkpoint
tile or key: as a corrupt one); never a hang or a traceback.  A victim folder or file that a
link points at survives byte for byte, and a canary's content appears in no output.  Every run
a regression could block is a child process with a time limit, so it fails instead of hanging.
"""

from __future__ import annotations

import io
import os
import shutil
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest

from baker.bundle import shaded as shaded_store
from baker.bundle.read import read_bundle
from baker.common import locks
from baker.common.errors import UserError
from baker.rays.checkpoint import checkpoint_folder
from baker.uvs import atlas_cache
from scenes.library import scene_path
from viewer.cli import main
from hostile import (ATLAS, LIMIT_S, ROOT, SKY, SMALL, _no_hostile_files_left, atlas_bake,  # noqa: F401
                     cache, contents, counting_child, no_error, one_line, victim, vismap)


@pytest.fixture(scope="module")
def baked(tmp_path_factory) -> Path:
    """One small bundle, copied by each test that needs one."""
    out = tmp_path_factory.mktemp("baked") / "b.vm"
    assert main(["bake", str(scene_path("open-plane")), "-o", str(out), *SMALL]) == 0
    return out


@pytest.fixture
def bundle(baked, tmp_path) -> Path:
    out = tmp_path / "b.vm"
    shutil.copytree(baked, out)
    return out


# --- 1. links inside a bundle and beside it are not followed --------------------------------

def test_a_lock_that_is_a_link_truncates_nothing(bundle, tmp_path):
    target = tmp_path / "victim.txt"
    target.write_text("not vismap's")
    (bundle / "shaded").mkdir()
    (bundle / "shaded" / ".lock").symlink_to(target)
    one_line(vismap("shade", bundle, SKY, "--quiet"), 2, "shaded/.lock", "symbolic link", "--no-store")
    assert target.read_text() == "not vismap's"
    with pytest.raises(UserError, match="symbolic link"):          # the store itself refuses too
        shaded_store.store_shaded(bundle, "ab" * 32, 0.0, "vm", np.zeros((16, 16, 3), np.float32))
    assert target.read_text() == "not vismap's"


def test_a_shaded_folder_that_is_a_link_is_neither_written_nor_read(baked, bundle, tmp_path):
    # the victim: another bundle's store of the same mesh (its entries would match)
    other = tmp_path / "other.vm"
    shutil.copytree(baked, other)
    no_error(vismap("shade", other, SKY, "--quiet"))
    before = contents(other)
    (bundle / "shaded").symlink_to(other / "shaded")
    one_line(vismap("shade", bundle, SKY, "--quiet"), 2, "b.vm/shaded", "symbolic link")
    assert contents(other) == before
    assert shaded_store.list_shaded(other) and shaded_store.list_shaded(bundle) == []
    one_line(vismap("view", bundle, "--env", SKY, "--mode", "shaded", "--screenshot",
                    tmp_path / "x.png"), 2, "no shaded maps are stored")
    assert not (tmp_path / "x.png").exists()


def test_an_index_and_a_map_that_are_links_are_not_read(baked, bundle, tmp_path):
    """A canary store (another bake of the same mesh): its maps must not reach this bundle's."""
    canary = tmp_path / "canary.vm"
    shutil.copytree(baked, canary)
    no_error(vismap("shade", canary, SKY, "--quiet"))
    (entry,) = shaded_store.list_shaded(canary)
    (bundle / "shaded").mkdir()
    for name in ("index.json", entry["file"]):
        (bundle / "shaded" / name).symlink_to(canary / "shaded" / name)
    assert shaded_store.list_shaded(bundle) == []
    assert shaded_store.find_shaded(bundle, entry["env_sha256"], 0.0, "vm") is None
    one_line(vismap("shade", bundle, SKY, "--quiet"), 2, "index.json", "symbolic link")
    (bundle / "shaded" / "index.json").unlink()      # the index alone: the linked map is not listed
    shutil.copy(canary / "shaded" / "index.json", bundle / "shaded" / "index.json")
    assert shaded_store.list_shaded(bundle) == []


@pytest.mark.parametrize("name", ["bake.json", "mesh.glb", "visibility.exr"])
def test_a_bundle_file_that_is_a_link_is_refused(bundle, tmp_path, name):
    canary = tmp_path / f"canary-{name}"
    (bundle / name).rename(canary)
    (bundle / name).symlink_to(canary)
    one_line(vismap("shade", bundle, SKY, "--quiet", "--no-store"), 2, name, "symbolic link")
    with pytest.raises(UserError, match="symbolic link"):
        read_bundle(bundle)


def test_a_checkpoint_folder_that_is_a_link_is_left_alone(tmp_path):
    out = tmp_path / "b.vm"
    before = victim(tmp_path / "victim")
    checkpoint_folder(out).symlink_to(tmp_path / "victim")
    run = vismap("bake", scene_path("open-plane"), "-o", out, "--resolution", "32", "--rays", "4",
                 checkpoint="ON")
    assert run.returncode == 0 and run.stderr == "", run.stderr
    lines = [line for line in run.stdout.splitlines() if line.startswith("checkpoint ")]
    assert len(lines) == 1 and "symbolic link" in lines[0] and "keeps no finished tiles" in lines[0]
    assert contents(tmp_path / "victim") == before
    assert sorted(p.name for p in (tmp_path / "victim").iterdir()) == ["index.json", "precious.txt", "sub"]
    assert checkpoint_folder(out).is_symlink() and read_bundle(out).meta["tiles"]["resumed"] == 0


def test_a_checkpoint_deletes_only_its_own_files(tmp_path):
    """Another key: its tiles go, the user's files in the folder (and the folder) stay."""
    out = tmp_path / "b.vm"
    folder = checkpoint_folder(out)
    no_error(vismap("bake", scene_path("open-plane"), "-o", out, *SMALL, checkpoint="KEEP"))
    assert (folder / "key.json").is_file() and (folder / "tile-000000.npz").is_file()
    theirs = victim(folder / "theirs")
    (folder / "notes.txt").write_text("mine")
    no_error(vismap("bake", scene_path("open-plane"), "-o", out, *SMALL, "--seed", "5",
                    checkpoint="ON"))
    assert sorted(p.name for p in folder.iterdir()) == ["notes.txt", "theirs"]
    assert contents(folder / "theirs") == theirs and (folder / "notes.txt").read_text() == "mine"


def test_a_linked_checkpoint_tile_is_not_read(tmp_path):
    """A canary tile of the same key (its V all 0.123) behind a link: traced again instead."""
    out, keep = tmp_path / "b.vm", tmp_path / "keep.vm"
    no_error(vismap("bake", scene_path("open-plane"), "-o", keep, *SMALL, checkpoint="KEEP"))
    folder = checkpoint_folder(keep)
    canary = tmp_path / "canary.npz"
    with np.load(folder / "tile-000000.npz") as d:
        fields = {k: d[k] for k in d.files}
    fields["visibility"] = np.full_like(fields["visibility"], 0.123)
    np.savez(canary, **fields)
    # the checkpoint of `out`: the same key, every tile but the first kept, the first a link
    shutil.copytree(folder, checkpoint_folder(out))
    (checkpoint_folder(out) / "tile-000000.npz").unlink()
    (checkpoint_folder(out) / "tile-000000.npz").symlink_to(canary)
    run = vismap("bake", scene_path("open-plane"), "-o", out, "--resolution", "16", "--rays", "4",
                 checkpoint="ON")
    assert run.returncode == 0 and run.stderr == "", run.stderr
    assert sum("1 corrupt tile" in line for line in run.stdout.splitlines()) == 1
    assert not np.isclose(read_bundle(out).visibility, 0.123).any()
    assert canary.is_file() and not checkpoint_folder(out).exists()


def test_links_named_like_the_bundles_temporary_folders_are_left_alone(tmp_path):
    out = tmp_path / "b.vm"
    before = victim(tmp_path / "victim")
    links = [tmp_path / ".b.vm.tmp-abc12345", tmp_path / ".b.vm.old-abc12345"]
    for link in links:
        link.symlink_to(tmp_path / "victim")
        os.utime(link, (time.time() - 3600,) * 2, follow_symlinks=False)   # "stale"
    with pytest.raises(OSError):
        locks.try_lock(links[0])                    # a lock is never taken through a link
    no_error(vismap("bake", scene_path("open-plane"), "-o", out, *SMALL))  # no bundle: none restored
    no_error(vismap("bake", scene_path("open-plane"), "-o", out, *SMALL, "--rays", "8"))
    assert read_bundle(out).meta["rays"] == 8
    assert all(link.is_symlink() for link in links) and contents(tmp_path / "victim") == before


# --- 2. named pipes and devices: refused or absent at once, never opened ---------------------

@pytest.mark.parametrize("name", [".lock", "index.json"])
def test_a_named_pipe_in_the_shaded_store_blocks_nothing(bundle, tmp_path, name):
    (bundle / "shaded").mkdir()
    os.mkfifo(bundle / "shaded" / name)
    one_line(vismap("shade", bundle, SKY, "--quiet"), 2, name, "named pipe", "--no-store")
    no_error(vismap("shade", bundle, SKY, "--quiet", "--no-store"))
    one_line(vismap("view", bundle, "--env", SKY, "--mode", "shaded", "--screenshot",
                    tmp_path / "x.png"), 2, "no shaded maps are stored")


@pytest.mark.parametrize("name, make", [
    ("bake.json", "fifo"), ("mesh.glb", "fifo"), ("visibility.exr", "fifo"),
    ("visibility.exr", "/dev/zero"), ("mesh.glb", "/dev/zero"), ("ao.png", "fifo")])
def test_a_special_file_in_a_bundle_is_one_line(bundle, tmp_path, name, make):
    (bundle / name).unlink()
    if make == "fifo":
        os.mkfifo(bundle / name)
    else:
        (bundle / name).symlink_to(make)
    what = "named pipe" if make == "fifo" else "symbolic link"
    one_line(vismap("shade", bundle, SKY, "--quiet", "--no-store"), 2, name, what)
    one_line(vismap("view", bundle, "--env", SKY, "--screenshot", tmp_path / "x.png"), 2, name, what)


def test_a_named_pipe_or_a_device_as_an_environment_is_one_line(bundle, tmp_path):
    os.mkfifo(tmp_path / "sky.exr")
    one_line(vismap("shade", bundle, tmp_path / "sky.exr", "--quiet"), 2, "sky.exr", "named pipe")
    one_line(vismap("shade", bundle, "/dev/zero", "--quiet"), 2, "/dev/zero", "a device")


@pytest.mark.parametrize("name", ["key.json", "tile-000001.npz"])
def test_a_named_pipe_in_a_checkpoint_is_a_stale_key_or_a_corrupt_tile(tmp_path, name):
    out = tmp_path / "b.vm"
    no_error(vismap("bake", scene_path("open-plane"), "-o", out, *SMALL, checkpoint="KEEP"))
    folder = checkpoint_folder(out)
    (folder / name).unlink()
    os.mkfifo(folder / name)
    run = vismap("bake", scene_path("open-plane"), "-o", out, "--resolution", "16", "--rays", "4",
                 checkpoint="ON")
    assert run.returncode == 0 and run.stderr == "", run.stderr
    said = [line for line in run.stdout.splitlines() if line.startswith("checkpoint ")]
    assert said and ("unreadable key.json" if name == "key.json" else "1 corrupt tile") in said[0]
    assert read_bundle(out).coverage.any() and not folder.exists()


def test_a_key_nested_100000_deep_is_a_stale_checkpoint(tmp_path):
    out = tmp_path / "b.vm"
    folder = checkpoint_folder(out)
    no_error(vismap("bake", scene_path("open-plane"), "-o", out, *SMALL, checkpoint="KEEP"))
    (folder / "key.json").write_text("[" * 100_000 + "]" * 100_000)
    run = vismap("bake", scene_path("open-plane"), "-o", out, "--resolution", "16", "--rays", "4",
                 checkpoint="ON")
    assert run.returncode == 0 and run.stderr == "", run.stderr
    assert sum("unreadable key.json" in line for line in run.stdout.splitlines()) == 1
    assert read_bundle(out).meta["tiles"]["resumed"] == 0


# --- 3. the atlas cache: an entry that is not xatlas' for this mesh is a miss -----------------


@pytest.mark.parametrize("how", ["collapsed", "shrunk", "stretched", "scrambled", "a vertex unused"])
def test_a_poisoned_entry_with_valid_shapes_is_a_miss(cache, tmp_path, monkeypatch, how):
    texels = atlas_bake(tmp_path / "clean.vm")
    (entry,) = cache.glob("*.npz")
    with np.load(entry) as d:
        fields = {k: d[k] for k in d.files}
    uv, size = fields["uv"], fields["size"]
    if how == "collapsed":                  # every UV at one point: 4 texels
        fields["uv"] = np.full_like(uv, 0.5)
    elif how == "shrunk":                   # a tenth of the area
        fields["uv"] = uv * 0.3
    elif how == "stretched":                # a size that squashes the layout into a strip
        fields["size"] = np.array([size[0], size[1] * 50, size[2], size[3]], size.dtype)
    elif how == "scrambled":                # every UV anywhere: triangles over one another
        fields["uv"] = np.random.default_rng(5).random(uv.shape)
    else:                                   # an extra vertex no face uses
        fields["vmapping"] = np.append(fields["vmapping"], fields["vmapping"][:1])
        fields["uv"] = np.vstack([uv, uv[:1]])
    np.savez(entry, **fields)
    calls = counting_child(monkeypatch)
    assert atlas_bake(tmp_path / "b.vm") == texels
    assert calls, "the poisoned entry was used"


def test_a_named_pipe_or_a_link_as_an_entry_blocks_no_bake(cache, tmp_path):
    atlas_bake(tmp_path / "clean.vm", "sphere-over-plane")
    atlas_bake(tmp_path / "clean2.vm", "floor-wall")
    first, second = sorted(cache.glob("*.npz"))
    first.unlink()
    os.mkfifo(first)
    second.unlink()
    second.symlink_to("/dev/zero")
    run = vismap("bake-many", scene_path("sphere-over-plane"), scene_path("floor-wall"),
                 "-o", tmp_path / "many", *ATLAS)
    assert run.returncode == 0 and run.stderr == "", run.stderr
    assert len(list((tmp_path / "many").glob("*.vm"))) == 2
    for entry in (first, second):       # rebuilt: the link and the pipe replaced, not written through
        assert entry.is_file() and not entry.is_symlink()


def deflate_bomb(path: Path, arrays: dict[str, np.ndarray], name: str, zeros: int) -> None:
    """An .npz of `arrays` whose member `name` is an .npy of `zeros` zero bytes, deflated
    (about 1000:1), as zipfile would write it (without spending the time to compress it)."""
    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(head, {"descr": "<f8", "fortran_order": False,
                                                 "shape": (zeros // 16, 2)})
    chunk, count = bytes(1 << 24), zeros >> 24
    deflate = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = deflate.compress(head.getvalue() + chunk) + deflate.flush(zlib.Z_FULL_FLUSH)
    same = deflate.compress(chunk) + deflate.flush(zlib.Z_FULL_FLUSH)   # each next chunk alike
    crc = zlib.crc32(head.getvalue())
    for _ in range(count):
        crc = zlib.crc32(chunk, crc)
    members = []
    for key, value in arrays.items():
        buf = io.BytesIO()
        np.save(buf, value)
        members.append((key, buf.getvalue(), 0, zlib.crc32(buf.getvalue()), len(buf.getvalue())))
    members.append((name, first + same * (count - 1) + deflate.flush(), 8, crc,
                    len(head.getvalue()) + zeros))
    body = directory = b""
    for key, data, method, crc, size in members:
        n = f"{key}.npy".encode()
        fields = struct.pack("<5H3I", 20, 0, method, 0, 0x21, crc, len(data), size)
        directory += b"PK\1\2" + struct.pack("<H", 20) + fields \
            + struct.pack("<5H2I", len(n), 0, 0, 0, 0, 0, len(body)) + n
        body += b"PK\3\4" + fields + struct.pack("<2H", len(n), 0) + n + data
    path.write_bytes(body + directory + b"PK\5\6" + struct.pack(
        "<4H2IH", 0, 0, len(members), len(members), len(directory), len(body), 0))


def test_a_deflate_bomb_entry_is_a_miss_at_once(cache, tmp_path):
    atlas_bake(tmp_path / "clean.vm")
    (entry,) = cache.glob("*.npz")
    with np.load(entry) as d:
        fields = {k: d[k] for k in d.files if k != "uv"}
    faces = len(fields["indices"])
    deflate_bomb(entry, fields, "uv", 1 << 28)          # 256 MiB of zeros in about 250 kB
    assert entry.stat().st_size < atlas_cache._max_entry_bytes(faces)   # not refused by its size
    code = f"""
import re, time
from pathlib import Path
from baker.uvs import atlas_cache
start = time.perf_counter()
out = atlas_cache.load({entry.stem!r}, {int(fields['vmapping'].max()) + 1}, {faces})
peak = re.search(r"VmHWM:\\s*(\\d+) kB", Path("/proc/self/status").read_text()).group(1)
print(out is None, time.perf_counter() - start, peak)
"""
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=LIMIT_S)
    missed, seconds, peak_kib = run.stdout.split()
    assert missed == "True" and float(seconds) < 2 and int(peak_kib) < 150_000, run.stdout   # was 556 MB
