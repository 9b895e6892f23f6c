"""Progress lines on stderr for long work: shown only on a terminal and when not --quiet.

Two kinds, both silent unless enabled (default: stderr is a terminal; callers pass
`enabled=False` for --quiet, see `enabled`):

* Progress — a stage that counts `done / total` (tracing, filtering rows): percentage, elapsed
  time and an ETA extrapolated from the rate so far.
* Stage — a stage that cannot count (a library call: the mesh loader, the xatlas child, the
  bundle write): a ticker thread rewrites "label: 12 s of about 40 s" from an estimate made
  before it started (baker.pipeline.bake.estimate_bake, from measured rates).
"""

from __future__ import annotations

import sys
import threading
import time


def enabled(quiet: bool) -> bool | None:
    """The `enabled` argument for --quiet: False when quiet, None (terminal or not) otherwise."""
    return False if quiet else None


def duration(seconds: float) -> str:
    """A short human duration: 0.3 s, 42 s, 3.5 min, 2.1 h, 4.6 days."""
    seconds = max(float(seconds), 0.0)
    if seconds < 10:
        return f"{seconds:.1f} s"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


class Progress:
    """Report `done / total` for a named stage with elapsed time and ETA, at most 4 times a second."""

    def __init__(self, label: str, total: int, enabled: bool | None = None):
        self.label, self.total, self.done = label, max(int(total), 1), 0
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._start = self._last = time.perf_counter()
        self._shown = False

    def eta(self) -> float | None:
        """Seconds left at the rate so far (None before any work is done)."""
        if self.done <= 0:
            return None
        elapsed = time.perf_counter() - self._start
        return elapsed * max(self.total - self.done, 0) / self.done

    def line(self) -> str:
        now = time.perf_counter()
        pct = 100.0 * min(self.done, self.total) / self.total
        eta = self.eta()
        tail = "" if eta is None or self.done >= self.total else f", ETA {duration(eta)}"
        return f"{self.label}: {pct:5.1f}%  ({now - self._start:6.1f} s{tail})"

    def advance(self, n: int = 1) -> None:
        self.done += n
        now = time.perf_counter()
        if self.enabled and (now - self._last > 0.25 or self.done >= self.total):
            self._last = now
            self._shown = True
            sys.stderr.write("\r" + self.line() + "   ")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled and self._shown:
            sys.stderr.write("\n")
            sys.stderr.flush()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Stage:
    """A stage without a count: `with Stage("loading", estimate_s, enabled):` shows a ticking
    "loading: 12 s of about 40 s" line (a daemon thread, twice a second) while the body runs;
    nothing for a stage done within `delay` seconds."""

    def __init__(self, label: str, estimate_s: float | None = None, enabled: bool | None = None,
                 interval: float = 0.5, delay: float = 1.0):
        self.label, self.estimate = label, estimate_s
        self.delay, self._shown = delay, False
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.interval = interval
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._start = time.perf_counter()
        self.seconds = 0.0

    def line(self) -> str:
        elapsed = time.perf_counter() - self._start
        about = f" of about {duration(self.estimate)}" if self.estimate else ""
        return f"{self.label}: {elapsed:6.1f} s{about}"

    def _tick(self) -> None:
        if self._stop.wait(self.delay):      # a quick stage prints nothing
            return
        while True:
            self._shown = True
            sys.stderr.write("\r" + self.line() + "   ")
            sys.stderr.flush()
            if self._stop.wait(self.interval):
                return

    def __enter__(self) -> "Stage":
        self._start = time.perf_counter()
        if self.enabled:
            self._thread = threading.Thread(target=self._tick, daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.seconds = time.perf_counter() - self._start
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            if self._shown:
                sys.stderr.write("\r" + self.line() + " (done)   \n")
                sys.stderr.flush()


def warn(line: str, report=None) -> None:
    """A warning for the user: told to `report(line)` when the caller collects them, else one
    line on stderr."""
    if report:
        report(line)
    else:
        print(line, file=sys.stderr)


def info(message: str, quiet: bool = False) -> None:
    """One line of information for the user on stdout, unless quiet."""
    if not quiet:
        print(message, flush=True)
