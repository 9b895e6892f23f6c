"""Tiles on a Dask cluster (distributed): `vismap bake --scheduler tcp://host:port`.

* `connect(address)`: a distributed.Client of a running scheduler.  The address is checked
  first (tcp:// only, a host and a port), then `probe` opens the connection itself and reads
  the scheduler's handshake within CONNECT_TIMEOUT_S, so that a server that accepts and never
  answers, an HTTP server or bogus frames are one line (distributed's own handshake waits
  forever, and a Client that failed prints a traceback when collected).  Once connected,
  distributed's and asyncio's loggers are silenced: a scheduler that dies mid-bake is the one
  line of the tile that could not be traced, not pages of asyncio tracebacks.
* `DaskRunner(client)`: a tile runner for baker.rays.tiles.run_tiles.  The mesh (vertices, faces) is
  scattered once to every worker; each tile is one pure task whose arguments carry its texels'
  inputs (≤ TILE_TEXELS_MAX texels, a few MB: the scheduler holds them, so a tile whose worker
  dies is simply run again elsewhere — Dask's own retry).  At most `window` tiles are in the
  cluster at a time, so the scheduler's memory stays bounded whatever the map's size.
* On a worker, `_tile_task` keeps one Occluder per mesh (keyed by the mesh's SHA-256) for the
  life of the worker process and traces with one thread: the worker's threads are the
  parallelism.  The result per texel is the local bake's, bit for bit (baker.rays.tiles).
"""

from __future__ import annotations

import logging
import socket
import struct
import sys
import threading
import time
import urllib.parse
from collections import OrderedDict
from dataclasses import replace
from typing import Iterator

from ..common.errors import UserError
from .raytrace import Occluder
from .tiles import TileJob, trace_tile
from .visibility import PointVisibility

CONNECT_TIMEOUT_S = 20.0  # how long a scheduler that does not answer is waited for
OCCLUDERS_KEPT = 2        # Occluders a worker keeps (bake-many: the mesh before stays a while)
_occluders: OrderedDict[str, Occluder] = OrderedDict()
_lock = threading.Lock()


SCHEMES = ("tcp",)        # what --scheduler takes (tls://, ucx://, inproc://, ws:// are refused)
HANDSHAKE_MAX_BYTES = 1 << 16   # a Dask handshake is ~60 bytes: anything longer is not one
QUIET_LOGGERS = ("distributed", "asyncio", "tornado")


def _shown(address: str) -> str:
    return address if address.isprintable() and address else repr(address)


def check_address(address: str) -> tuple[str, str, int]:
    """(tcp://host:port, host, port) of `address` (tcp://host:port or host:port; [v6]:port);
    UserError for an empty address, another scheme, no host, no port or a port out of range."""
    shown = _shown(address)
    if not address.strip():
        raise UserError(f"--scheduler {address!r}: no address; give the scheduler's tcp://HOST:PORT")
    scheme = address.split("://", 1)[0].lower() if "://" in address else "tcp"
    if scheme not in SCHEMES:
        raise UserError(f"--scheduler {shown}: the {scheme}:// scheme is not supported; vismap "
                        f"connects to a Dask scheduler over tcp:// only (tcp://HOST:PORT or HOST:PORT)")
    rest = address.split("://", 1)[-1]
    try:
        parts = urllib.parse.urlsplit("tcp://" + rest)
        host, port = parts.hostname, parts.port
    except ValueError:
        host = port = None
        parts = None
    if parts is None or not address.isprintable() or not host or port is None or port == 0 or parts.path or parts.query \
            or parts.fragment or parts.username or parts.password:
        raise UserError(f"--scheduler {shown}: not HOST:PORT (a Dask scheduler's address, e.g. "
                        "tcp://127.0.0.1:8786)")
    return f"tcp://{parts.netloc}", host, port


def _handshake() -> bytes:
    """A Dask client's handshake as it goes on the wire (sent first, so that a server of
    another protocol, HTTP, answers at once and is told apart; a scheduler sends its own)."""
    import msgpack

    hello = msgpack.packb({"compression": None, "python": tuple(sys.version_info[:3]),
                           "pickle-protocol": 5})
    body = struct.pack("<QQ", 1, len(hello)) + hello
    return struct.pack("<Q", len(body)) + body


def probe(address: str, host: str, port: int, timeout: float) -> None:
    """UserError unless a Dask scheduler answers at host:port within `timeout` seconds in all:
    the connection, then its handshake (frame count, frame lengths, one msgpack map holding
    'compression')."""
    deadline = time.monotonic() + timeout
    where = f"--scheduler {_shown(address)}"
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except OSError as exc:
        raise UserError(f"{where}: no Dask scheduler answers "
                        f"({exc.strerror or type(exc).__name__})") from None
    try:
        def read(n: int) -> bytes:
            data = b""
            while len(data) < n:
                sock.settimeout(max(deadline - time.monotonic(), 0.001))
                chunk = sock.recv(n - len(data))
                if not chunk:
                    raise ConnectionError("it closed the connection")
                data += chunk
            return data

        try:
            sock.sendall(_handshake())
            (total,) = struct.unpack("<Q", read(8))
            if not 8 <= total <= HANDSHAKE_MAX_BYTES:
                raise ValueError
            body = read(total)
            (frames,) = struct.unpack_from("<Q", body)
            if not 1 <= frames <= 16 or 8 * (1 + frames) > total:
                raise ValueError
            lengths = struct.unpack_from(f"<{frames}Q", body, 8)
            if sum(lengths) != total - 8 * (1 + frames):
                raise ValueError
            import msgpack

            first = body[8 * (1 + frames):8 * (1 + frames) + lengths[0]]
            hello = msgpack.unpackb(first, raw=False, strict_map_key=False)
            if not isinstance(hello, dict) or "compression" not in hello:
                raise ValueError
        except (socket.timeout, TimeoutError):
            raise UserError(f"{where}: accepted the connection but sent no Dask handshake within "
                            f"{timeout:g} s (not a Dask scheduler, or a stuck one)") from None
        except Exception:                   # short, garbage, an HTTP reply, not msgpack
            raise UserError(f"{where}: what answers there is not a Dask scheduler (its first "
                            "message is not Dask's handshake)") from None
    finally:
        sock.close()


def _quiet_failed_clients() -> None:
    """A Client whose start failed is closed again when collected, and prints a traceback
    ("Exception ignored in Client.__del__"): say nothing of those, nothing else changes."""
    previous = sys.unraisablehook
    if getattr(previous, "vismap_quiet", False):
        return

    def hook(unraisable):
        if "Client.__del__" not in repr(getattr(unraisable, "object", "")):
            previous(unraisable)

    hook.vismap_quiet = True
    sys.unraisablehook = hook


def quiet_logs() -> None:
    """distributed's, asyncio's and tornado's log lines off (each of their loggers: distributed
    gives some their own level): vismap says what went wrong, in one line."""
    names = [n for n in list(logging.root.manager.loggerDict)
             if any(n == q or n.startswith(q + ".") for q in QUIET_LOGGERS)]
    for name in {*QUIET_LOGGERS, *names}:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def connect(address: str, timeout: float | None = None):
    """A distributed.Client of the scheduler at `address` (tcp://host:port, or host:port);
    UserError for a bad address, when distributed is missing or no scheduler answers (the
    connection and the handshake) within `timeout` seconds (default CONNECT_TIMEOUT_S)."""
    address, host, port = check_address(address)
    try:
        import dask
        from distributed import Client
    except ImportError:
        raise UserError("--scheduler needs Dask's distributed package (pip install distributed)") from None
    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
    probe(address, host, port, timeout)
    quiet_logs()
    _quiet_failed_clients()
    try:
        with dask.config.set({"distributed.comm.timeouts.connect": f"{timeout}s"}):
            client = Client(address, timeout=timeout, set_as_default=False)
        quiet_logs()                           # the loggers of the modules the Client imported
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        reason = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else type(exc).__name__
        raise UserError(f"--scheduler {_shown(address)}: no Dask scheduler answers ({reason})") from None
    return client


LOST = "the connection to the scheduler was lost (it stopped, or the network did)"


def failure_reason(exc: BaseException) -> str:
    """One line of why a task failed (a lost scheduler's message runs over two)."""
    text = str(exc).strip()
    if "scheduler-connection-lost" in text:
        return LOST
    return f"{type(exc).__name__}: {text.splitlines()[0][:200]}" if text else type(exc).__name__


def workers_threads(client) -> tuple[int, int]:
    """(workers, threads in all) of the cluster now; waits briefly for a first worker."""
    info = client.scheduler_info()
    if not info.get("workers"):
        try:
            client.wait_for_workers(1, timeout=30)
        except (TimeoutError, OSError):
            raise UserError(f"the Dask scheduler at {client.scheduler.address} has no workers "
                            "(start some: dask worker ADDRESS)") from None
        info = client.scheduler_info()
    workers = info.get("workers", {})
    return len(workers), sum(int(w.get("nthreads", 1)) for w in workers.values())


def _occluder(key: str, vertices, faces, passes=None) -> Occluder:
    """This worker's Occluder of the mesh `key`, built once."""
    with _lock:
        occ = _occluders.get(key)
        if occ is None:
            occ = Occluder(vertices, faces, threads=1, passes=passes)
            _occluders[key] = occ
            while len(_occluders) > OCCLUDERS_KEPT:
                _occluders.popitem(last=False)
        else:
            _occluders.move_to_end(key)
        return occ


def _tile_task(mesh_key: str, vertices, faces, inputs: tuple, settings, offset_count: int,
               passes=None):
    """One tile on a worker: (visibility, bent, rays) arrays, and the transfer when baked."""
    occ = _occluder(mesh_key, vertices, faces, passes)
    r = trace_tile(occ, inputs, replace(settings, threads=1), offset_count)
    return (r.visibility, r.bent, r.rays) + (() if r.transfer is None else (r.transfer,))


class DaskRunner:
    """Tiles as tasks on the cluster behind `client` (see the module docstring)."""

    advances_per_tile = True

    def __init__(self, client, window: int | None = None):
        self.client = client
        self.workers, self.threads = workers_threads(client)
        self.window = window or max(4, 2 * self.threads)

    def describe(self) -> dict:
        return {"runner": "dask", "scheduler": self.client.scheduler.address,
                "workers": self.workers, "threads": self.threads}

    def run(self, job: TileJob, todo: list[int], progress=None) -> Iterator[tuple[int, PointVisibility]]:
        from distributed import as_completed

        if not todo:
            return
        client = self.client
        vertices, faces = client.scatter([job.vertices, job.faces], broadcast=True, hash=True)
        passes = None if job.passes is None else client.scatter(job.passes, broadcast=True, hash=True)
        settings = replace(job.settings, threads=1)
        prefix = f"vismap-tile-{job.key[:20]}"
        pending = iter(todo)
        index = {}

        def submit(i):
            fut = client.submit(_tile_task, job.mesh_key, vertices, faces, job.inputs(i), settings,
                                job.offset_count, passes, key=f"{prefix}-{i}", pure=True)
            index[fut.key] = i
            return fut

        first = [submit(i) for _, i in zip(range(self.window), pending)]
        queue = as_completed(first, loop=client.loop)
        try:
            for fut in queue:
                i = index.pop(fut.key)
                try:
                    v, b, r, *t = fut.result()
                except Exception as exc:      # a task that failed (KilledWorker after retries, ...)
                    raise UserError(f"the cluster could not trace tile {i}: {failure_reason(exc)}") from None
                fut.release()
                nxt = next(pending, None)
                if nxt is not None:
                    queue.add(submit(nxt))
                yield i, PointVisibility(v, b, r, t[0] if t else None)
        finally:
            left = list(queue.futures)
            queue.clear()
            if left:
                client.cancel(left)
            vertices.release()
            faces.release()
            if passes is not None:
                passes.release()
