"""baker.common.safe_files: regular files only (a named pipe or a device is refused before it is
opened), links not followed unless asked, every read bounded (a deflate bomb refused from the zip
directory); and the readers built on it (images, sha256, folder locks).  Each call that could
block on a pipe runs under an alarm, so a regression fails instead of hanging."""

from __future__ import annotations

import contextlib
import os
import signal
import zipfile

import numpy as np
import pytest

from baker.common.errors import UserError
from baker.common.folders import sha256_file
from baker.common.images import read_image, write_exr
from baker.common.locks import try_lock
from baker.common.safe_files import (load_npz, open_regular, read_bytes, real_folder,
                                     regular_file)


@contextlib.contextmanager
def within(seconds: int = 5):
    """Fail (TimeoutError) instead of blocking past `seconds` (SIGALRM breaks a blocked open)."""
    def expire(*_):
        raise TimeoutError(f"still blocked after {seconds} s")
    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture
def files(tmp_path):
    """A regular file, a folder, a named pipe, links to the file and the folder, a device."""
    (tmp_path / "file").write_bytes(b"0123456789")
    (tmp_path / "folder").mkdir()
    os.mkfifo(tmp_path / "pipe")
    (tmp_path / "link").symlink_to(tmp_path / "file")
    (tmp_path / "folder-link").symlink_to(tmp_path / "folder")
    yield tmp_path
    (tmp_path / "pipe").unlink()


@pytest.mark.parametrize("name, what", [("missing", "no such file"), ("folder", "a folder"),
                                        ("pipe", "a named pipe"), ("link", "a symbolic link"),
                                        ("/dev/zero", "a device")])
def test_only_regular_files_are_read(files, name, what):
    path = files / name
    for call in (lambda: regular_file(path), lambda: read_bytes(path, 100),
                 lambda: open_regular(path).close(), lambda: load_npz(path, 100)):
        with within(), pytest.raises(UserError, match=what) as caught:
            call()
        assert str(path) in str(caught.value) and "\n" not in str(caught.value)


def test_a_link_is_followed_only_when_asked(files):
    assert read_bytes(files / "link", 100, follow=True) == b"0123456789"
    with within(), pytest.raises(UserError, match="a named pipe"):
        read_bytes(files / "pipe", 100, follow=True)


def test_reads_are_bounded(files):
    assert read_bytes(files / "file", 10) == b"0123456789"
    with pytest.raises(UserError, match="10 bytes, more than the 9"):
        read_bytes(files / "file", 9)


def test_a_lock_file_is_created_never_truncated_and_never_followed(files):
    with open_regular(files / "new.lock", create=True) as fh:
        assert fh.read() == b""
    with open_regular(files / "file", create=True) as fh:
        assert fh.read() == b"0123456789"          # opened as it is
    for name, what in (("link", "a symbolic link"), ("pipe", "a named pipe")):
        with within(), pytest.raises(UserError, match=what):
            open_regular(files / name, create=True)
    assert (files / "file").read_bytes() == b"0123456789"


def test_a_folder_must_be_itself(files):
    real_folder(files / "folder")
    for name, what in (("folder-link", "a symbolic link"), ("file", "not a folder")):
        with pytest.raises(UserError, match=what):
            real_folder(files / name)


def test_npz_arrays_are_read_within_their_declared_size(tmp_path):
    arrays = {"a": np.arange(1000, dtype=np.int64), "b": np.ones((10, 3), np.float32)}
    for save in (np.savez, np.savez_compressed):
        save(tmp_path / "ok.npz", **arrays)
        got = load_npz(tmp_path / "ok.npz", 64 << 10)
        assert set(got) == {"a", "b"} and all(np.array_equal(got[k], v) for k, v in arrays.items())
    # a deflate bomb: 16 MiB of zeros in 16 kB, refused from the zip directory, before inflating
    with zipfile.ZipFile(tmp_path / "bomb.npz", "w", zipfile.ZIP_DEFLATED) as z:
        with z.open("a.npy", "w") as member:
            np.lib.format.write_array_header_1_0(member, {"descr": "<f8", "fortran_order": False,
                                                          "shape": (1 << 21,)})
            member.write(bytes(16 << 20))
    assert (tmp_path / "bomb.npz").stat().st_size < 64 << 10
    with pytest.raises(UserError, match="declare more than the 65536 bytes"):
        load_npz(tmp_path / "bomb.npz", 64 << 10)
    # not an .npz, cut short, pickled objects: one line each
    (tmp_path / "text.npz").write_text("not a zip")
    np.save(tmp_path / "plain.npy", arrays["a"])
    np.savez(tmp_path / "objects.npz", a=np.array([{"x": 1}], dtype=object))
    whole = (tmp_path / "ok.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(whole[: len(whole) // 2])
    for name in ("text.npz", "plain.npy", "objects.npz", "cut.npz"):
        with pytest.raises(UserError, match="not a readable .npz") as caught:
            load_npz(tmp_path / name, 64 << 10)
        assert "\n" not in str(caught.value)


def test_the_readers_built_on_it(files, tmp_path):
    write_exr(tmp_path / "map.exr", np.zeros((4, 4, 3), np.float32))
    assert read_image(tmp_path / "map.exr", max_values=48)[0].shape == (4, 4, 3)
    with pytest.raises(UserError, match="4×4 with 3 channels, more than the 47"):
        read_image(tmp_path / "map.exr", max_values=47)
    (tmp_path / "map-link.exr").symlink_to(tmp_path / "map.exr")
    assert read_image(tmp_path / "map-link.exr")[0].shape == (4, 4, 3)   # a user's link: followed
    with pytest.raises(UserError, match="a symbolic link"):
        read_image(tmp_path / "map-link.exr", follow=False)
    for call in (lambda: read_image(files / "pipe"), lambda: sha256_file(files / "pipe"),
                 lambda: read_image("/dev/zero"), lambda: sha256_file("/dev/zero")):
        with within(), pytest.raises(UserError, match="a named pipe|a device"):
            call()
    with pytest.raises(UserError, match="a symbolic link"):
        sha256_file(files / "link", follow=False)
    assert sha256_file(files / "link") == sha256_file(files / "file")
    with pytest.raises(OSError):
        try_lock(files / "folder-link")             # a lock is never taken through a link
