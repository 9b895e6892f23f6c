"""Hostile schedulers: `--scheduler` addresses that are not a Dask scheduler's, servers that
accept and never answer, answer HTTP or garbage, a scheduler killed mid-bake, SIGTERM at each
stage.

Each is one line on stderr and exit 2 (SIGTERM: 143) within a bounded time, without a
traceback (no TypeError, MemoryError, Client.__del__ or asyncio text), and no bundle written.
The servers are threads of the test on 127.0.0.1, started and stopped by it; each bake is a
child process with a time limit, so a regression fails instead of hanging.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from viewer.cli import main

pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[2]
MESH = ROOT / "tests" / "golden" / "inputs" / "floor-wall.glb"
SMALL = ("--resolution", "16", "--rays", "4", "--quiet")
LIMIT_S = 60
# `vismap ARGS` with the connection's bound set to $BOUND seconds
CLI = """
import os, sys
from baker.rays import cluster
cluster.CONNECT_TIMEOUT_S = float(os.environ["BOUND"])
from viewer.cli import main
sys.exit(main(sys.argv[1:]))
"""
NOT_SAID = ("Traceback", "TypeError", "MemoryError", "Client.__del__", "asyncio", "Exception ignored")


def start(*args, bound: float = 2.0) -> subprocess.Popen:
    env = dict(os.environ, BOUND=str(bound), PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-c", CLI, *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(child: subprocess.Popen, timeout: float = LIMIT_S) -> tuple[int, str, float]:
    """(exit status, stderr, seconds) of a child, killed and failed past `timeout`."""
    t0 = time.monotonic()
    try:
        _, err = child.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        child.kill()
        child.communicate()
        pytest.fail(f"still running after {timeout} s (hung)")
    return child.returncode, err, time.monotonic() - t0


def one_line(code: int, err: str, expected: int, *needles: str) -> str:
    lines = err.strip().splitlines()
    assert code == expected and len(lines) == 1, (code, err)
    assert not any(word in err for word in NOT_SAID), err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


@contextlib.contextmanager
def server(kind: str):
    """A TCP server on 127.0.0.1 (a thread): 'silent' accepts and never answers, 'http'
    answers as a web server, 'bogus' sends garbage frames, 'huge' a frame of 2^60 bytes.
    Yields its tcp:// address; stopped, its connections closed, on the way out."""
    listener = socket.socket()
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    listener.bind(("127.0.0.1", 0))
    listener.listen(8)
    listener.settimeout(0.2)
    stop, conns = threading.Event(), []

    def serve():
        while not stop.is_set():
            try:
                conn, _ = listener.accept()
            except OSError:
                continue
            conns.append(conn)
            try:
                if kind == "http":
                    conn.settimeout(5)
                    conn.recv(4096)
                    conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
                elif kind == "bogus":
                    conn.sendall(b"\xff" * 8 + bytes(range(256)) * 4)
                elif kind == "huge":
                    conn.sendall(struct.pack("<QQ", 1 << 60, 1) + b"x" * 64)
            except OSError:
                pass

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{listener.getsockname()[1]}"
    finally:
        stop.set()
        thread.join(5)
        for conn in conns:
            conn.close()
        listener.close()


def test_a_server_that_accepts_and_never_answers_is_one_line_within_the_bound(tmp_path):
    with server("silent") as address:
        code, err, seconds = finish(start("bake", MESH, "-o", tmp_path / "b.vm", *SMALL,
                                          "--scheduler", address, bound=2.0))
    one_line(code, err, 2, "accepted the connection but sent no Dask handshake within 2 s")
    assert seconds < 2.0 + 15           # the bound, and the start of a Python process
    assert not (tmp_path / "b.vm").exists()


@pytest.mark.parametrize("kind", ["http", "bogus", "huge"])
def test_a_server_that_is_not_a_scheduler_is_one_line_at_once(tmp_path, kind):
    with server(kind) as address:
        code, err, _ = finish(start("bake", MESH, "-o", tmp_path / "b.vm", *SMALL,
                                    "--scheduler", address, bound=30.0), timeout=25)
    one_line(code, err, 2, "is not a Dask scheduler")   # at once: well before the 30 s bound
    assert not (tmp_path / "b.vm").exists()


@pytest.mark.parametrize("address, needle", [
    ("", "--scheduler '': no address"),
    ("  ", "--scheduler '  ': no address"),
    ("127.0.0.1", "not HOST:PORT"),
    ("tcp://127.0.0.1", "not HOST:PORT"),
    ("tcp://127.0.0.1:99999", "not HOST:PORT"),
    ("tcp://127.0.0.1:8786/path", "not HOST:PORT"),
    ("tcp://:8786", "not HOST:PORT"),
    ("tls://127.0.0.1:8786", "the tls:// scheme is not supported"),
    ("ucx://127.0.0.1:8786", "the ucx:// scheme is not supported"),
    ("inproc://thing", "the inproc:// scheme is not supported"),
    ("ws://127.0.0.1:8786", "tcp:// only"),
    ("tcp://a\nb:1", "--scheduler 'tcp://a\\nb:1': not HOST:PORT"),
])
@pytest.mark.parametrize("verb", ["bake", "bake-many"])
def test_an_address_vismap_cannot_use_is_one_line_at_once(tmp_path, capsys, address, needle, verb):
    t0 = time.monotonic()
    out = ("-o", tmp_path / ("b.vm" if verb == "bake" else "many"))
    assert main([verb, str(MESH), *map(str, out), *SMALL, "--scheduler", address]) == 2
    err = capsys.readouterr().err
    one_line(2, err, 2, needle)
    assert time.monotonic() - t0 < 10 and list(tmp_path.iterdir()) == []


def test_the_help_says_the_bound_and_the_schemes(capsys):
    from baker.rays.cluster import CONNECT_TIMEOUT_S

    with pytest.raises(SystemExit):
        main(["bake", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"within {CONNECT_TIMEOUT_S:g} s is one line" in text and "tcp:// only" in text


def test_sigterm_while_connecting_ends_the_bake_cleanly(tmp_path):
    with server("silent") as address:
        child = start("bake", MESH, "-o", tmp_path / "b.vm", *SMALL, "--scheduler", address,
                      bound=40.0)
        time.sleep(3.0)                                 # in the handshake's wait
        child.send_signal(signal.SIGTERM)
        code, err, seconds = finish(child, timeout=20)
    one_line(code, err, 143, "terminated")
    assert not (tmp_path / "b.vm").exists()


@pytest.fixture
def lonely_scheduler():
    """A real Dask scheduler (in this process, no workers): its tcp:// address."""
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=0, processes=False, protocol="tcp://",
                                       host="127.0.0.1", dashboard_address=None)
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


def test_sigterm_while_waiting_for_workers_ends_the_bake_cleanly(tmp_path, lonely_scheduler):
    """The handshake passes (a real scheduler), then the bake waits for a first worker: SIGTERM."""
    child = start("bake", MESH, "-o", tmp_path / "b.vm", *SMALL, "--scheduler", lonely_scheduler,
                  bound=20.0)
    time.sleep(6.0)
    child.send_signal(signal.SIGTERM)
    code, err, _ = finish(child, timeout=30)
    one_line(code, err, 143, "terminated")
    assert not (tmp_path / "b.vm").exists()


def _dask(*args) -> subprocess.Popen:
    return subprocess.Popen([str(Path(sys.executable).parent / "dask"), *args], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)


@pytest.mark.slow
@pytest.mark.parametrize("stage", ["kill the scheduler", "sigterm the bake", "kill it under bake-many"])
def test_a_scheduler_killed_or_a_sigterm_mid_bake_is_one_line(tmp_path, stage):
    """A scheduler and one worker as processes; the bake (several seconds of tiles) loses the
    scheduler to kill -9, or gets SIGTERM: one line (no asyncio traceback text; SIGTERM: and
    the line of the tiles kept for a resume), no bundle."""
    from scenes.library import scene_path

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    scheduler = _dask("scheduler", "--host", "127.0.0.1", "--port", str(port), "--dashboard-address", ":0")
    worker = None
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 1):
                break
            time.sleep(0.3)
        worker = _dask("worker", address, "--nthreads", "1", "--no-dashboard")
        mesh = scene_path("sphere-over-plane")
        flags = ("--resolution", "512", "--rays", "1024", "--quiet", "--scheduler", address)
        if stage == "kill it under bake-many":      # two assets, each one task
            (tmp_path / "src").mkdir()
            copies = [tmp_path / "src" / f"{n}{mesh.suffix}" for n in "ab"]
            for copy in copies:
                copy.write_bytes(mesh.read_bytes())
            child = start("bake-many", *copies, "-o", tmp_path / "many", *flags, bound=20.0)
        else:
            child = start("bake", mesh, "-o", tmp_path / "b.vm", *flags, bound=20.0)
        time.sleep(12.0)                                 # connected, tiles running
        assert child.poll() is None, child.communicate()
        if stage == "kill the scheduler":
            os.killpg(scheduler.pid, signal.SIGKILL)
            code, err, _ = finish(child, timeout=60)
            one_line(code, err, 2, "the connection to the scheduler was lost")
        elif stage == "kill it under bake-many":      # each asset one line, exit 1
            os.killpg(scheduler.pid, signal.SIGKILL)
            code, err, _ = finish(child, timeout=60)
            lines = err.strip().splitlines()
            assert code == 1 and len(lines) == 3, err
            assert all("failed: the connection to the scheduler was lost" in line for line in lines[:2])
            assert lines[2] == "vismap bake-many: 2 of 2 assets failed"
            assert not any(word in err for word in NOT_SAID), err
            assert not (tmp_path / "many").exists() or list((tmp_path / "many").iterdir()) == []
        else:                 # the finished tiles kept for a resume are said, in a line of their own
            child.send_signal(signal.SIGTERM)
            code, err, _ = finish(child, timeout=30)
            kept = [line for line in err.splitlines() if line.startswith("kept ") and "finished tiles" in line]
            one_line(code, "\n".join(line for line in err.splitlines() if line not in kept), 143,
                     "terminated")
        assert not (tmp_path / "b.vm").exists()
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)
