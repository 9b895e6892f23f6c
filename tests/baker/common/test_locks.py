"""Folder locks (baker.common.locks): the flock every writer's folder holds (bundle temporaries,
checkpoints).  A second locker is refused at once, in this process or another; the lock goes
with its holder, even one killed outright."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from baker.common.locks import try_lock, unlock

ROOT = Path(__file__).resolve().parents[3]


def test_a_second_locker_is_refused_until_the_first_lets_go(tmp_path):
    first = try_lock(tmp_path)
    assert first is not None
    try:
        assert try_lock(tmp_path) is None          # refused, not waited for (same process too)
    finally:
        unlock(first)
    again = try_lock(tmp_path)
    assert again is not None
    unlock(again)


def test_another_process_is_refused_and_a_killed_holder_lets_go(tmp_path):
    ready = tmp_path / "ready"
    holder = subprocess.Popen([sys.executable, "-c",
                               "import time\nfrom baker.common.locks import try_lock\n"
                               f"assert try_lock({str(tmp_path)!r}) is not None\n"
                               f"open({str(ready)!r}, 'w').close()\ntime.sleep(600)\n"],
                              cwd=ROOT)
    try:
        deadline = time.monotonic() + 60
        while not ready.exists():
            assert holder.poll() is None and time.monotonic() < deadline, "the holder did not start"
            time.sleep(0.02)
        assert try_lock(tmp_path) is None
    finally:
        holder.send_signal(signal.SIGKILL)         # no clean-up: the kernel drops the lock
        holder.wait()
    fd = try_lock(tmp_path)
    assert fd is not None
    unlock(fd)


def test_a_missing_folder_is_an_os_error_not_a_held_lock(tmp_path):
    with pytest.raises(OSError):
        try_lock(tmp_path / "missing")
