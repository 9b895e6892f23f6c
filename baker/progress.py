"""Progress lines on stderr for long work: shown only on a terminal and when not --quiet."""

from __future__ import annotations

import sys
import time


class Progress:
    """Report `done / total` for a named stage, at most a few times per second."""

    def __init__(self, label: str, total: int, enabled: bool | None = None):
        self.label, self.total, self.done = label, max(int(total), 1), 0
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._start = self._last = time.perf_counter()

    def advance(self, n: int = 1) -> None:
        self.done += n
        now = time.perf_counter()
        if self.enabled and (now - self._last > 0.25 or self.done >= self.total):
            self._last = now
            pct = 100.0 * min(self.done, self.total) / self.total
            sys.stderr.write(f"\r{self.label}: {pct:5.1f}%  ({now - self._start:6.1f} s)")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def info(message: str, quiet: bool = False) -> None:
    """One line of information for the user on stdout, unless quiet."""
    if not quiet:
        print(message, flush=True)
