"""Child processes (baker.common.children.child): a child still running when its block is left,
by an exception, a return or its parent being terminated, is killed and reaped; a child that
finished keeps its exit status."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from baker.common.children import child

ROOT = Path(__file__).resolve().parents[3]
SLEEPER = [sys.executable, "-c", "import time; time.sleep(600)"]


def gone(pid: int, within: float = 10.0) -> bool:
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.02)
    return False


def test_a_child_left_running_is_killed_when_the_block_raises():
    with pytest.raises(KeyboardInterrupt):
        with child(SLEEPER) as proc:
            raise KeyboardInterrupt
    assert proc.returncode == -signal.SIGKILL           # killed, and reaped (no zombie)


def test_a_finished_child_keeps_its_exit_status():
    with child([sys.executable, "-c", "raise SystemExit(3)"], stdout=subprocess.DEVNULL) as proc:
        proc.wait()
    assert proc.returncode == 3


def test_a_child_dies_with_its_parent_terminated(tmp_path):
    """The parent turns SIGTERM into an exception, as the vismap CLI does: its child goes too."""
    pid_file = tmp_path / "child.pid"
    parent = subprocess.Popen([sys.executable, "-c", f"""
import signal, sys, time
from baker.common.children import child

def terminated(*_):
    raise SystemExit(143)

signal.signal(signal.SIGTERM, terminated)
with child({SLEEPER!r}) as proc:
    open({str(pid_file)!r}, "w").write(str(proc.pid))
    time.sleep(600)
"""], cwd=ROOT)
    try:
        deadline = time.monotonic() + 60
        while not (pid_file.exists() and pid_file.read_text()):
            assert parent.poll() is None and time.monotonic() < deadline, "the parent did not start"
            time.sleep(0.02)
        parent.send_signal(signal.SIGTERM)
        assert parent.wait(timeout=30) == 143
        assert gone(int(pid_file.read_text())), "the child outlived its parent"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        if pid_file.exists() and pid_file.read_text():
            with contextlib.suppress(ProcessLookupError):   # a child left by a failed test
                os.kill(int(pid_file.read_text()), signal.SIGKILL)
