"""Benchmark of start-up: `vismap --help`, a verb's --help, and the first line of
`vismap bake`, each in a fresh process, as a ratio to `python -c pass` measured in the same run.

`run(quick=False) -> list[dict]` prints a table and returns its rows; `vismap bench` calls it.
Each figure is the best of a few runs (the least disturbed by a noisy machine).  The parser
imports no numerical library (tests/system/test_startup.py checks that, not these times); the bake's
first line still waits for the baker's imports (trimesh, scipy, Embree, OpenImageIO).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from baker.common.children import child

GOAL_SECONDS = 0.3     # the goal for `vismap --help` and the first line of any verb


def _vismap() -> list[str]:
    """The installed `vismap` script beside this Python, else the same entry point by -c."""
    script = Path(sys.executable).with_name("vismap")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-c", "import sys; from viewer.cli import main; sys.exit(main())"]


def first_line_seconds(command: list[str], timeout: float = 120.0) -> float:
    """Seconds from starting `command` to its first line on stdout or stderr (or its exit)."""
    start = time.perf_counter()
    with child(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
               env=dict(os.environ, PYTHONUNBUFFERED="1")) as proc:   # killed if we stop early
        proc.stdout.readline()
        seconds = time.perf_counter() - start
        proc.communicate(timeout=timeout)
        return seconds


def _best(command: list[str], repeats: int) -> float:
    return min(first_line_seconds(command) for _ in range(repeats))


def _small_mesh(folder: Path) -> Path:
    import trimesh

    path = folder / "ball.ply"
    trimesh.creation.icosphere(subdivisions=2).export(path)
    return path


def run(quick: bool = False) -> list[dict]:
    repeats = 3 if quick else 7
    vismap = _vismap()
    base = _best([sys.executable, "-c", "pass"], repeats)
    rows: list[dict] = [{"task": "python -c pass (the baseline)", "seconds": base}]
    with tempfile.TemporaryDirectory(prefix="vismap-bench-startup-") as tmp:
        mesh = _small_mesh(Path(tmp))
        cases = [("vismap --help", [*vismap, "--help"]),
                 ("vismap bake --help", [*vismap, "bake", "--help"]),
                 ("vismap view --help", [*vismap, "view", "--help"]),
                 ("vismap bake: its first line (the estimate)",
                  [*vismap, "bake", str(mesh), "-o", str(Path(tmp) / "b.vm"), "--force",
                   "--resolution", "16", "--rays", "1"])]
        for task, command in cases:
            rows.append({"task": task, "seconds": _best(command, repeats)})
    for row in rows:
        row["ratio"] = row["seconds"] / max(base, 1e-9)
        row["goal_met"] = row["seconds"] <= GOAL_SECONDS
    print(f"{'start-up benchmark (best of ' + str(repeats) + ')':<46} {'seconds':>8} "
          f"{'× python':>9}  ≤ {GOAL_SECONDS} s")
    for row in rows:
        print(f"{row['task']:<46} {row['seconds']:8.3f} {row['ratio']:9.1f}  "
              f"{'yes' if row['goal_met'] else 'no'}")
    return rows
