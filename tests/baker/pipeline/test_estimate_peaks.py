"""The estimate's peak memory against the measured one: the high-water mark (VmHWM) of a fresh
process per bake_file, as `vismap bench --only from` measures it (docs/benchmarks.md#high-to-low).
Never under the peak, so that a bake the estimate lets through fits; and not far over it, so
that it does not refuse bakes that fit.  Slow: each bake is a process of its own."""

from __future__ import annotations

import pytest

from scenes.grid import write_height_grid_ply
from viewer.bench.big import _child
from viewer.bench.high_to_low import _FROM

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("high_n, low_n, what", [
    (0, 10_000, "the texel stages"),
    (0, 100_000, "the UV overlap test"),
    (300_000, 10_000, "HIGH's part"),
])
def test_estimate_is_above_the_peak_and_near_it(tmp_path, high_n, low_n, what):
    low = write_height_grid_ply(tmp_path / "low.ply", low_n)
    high = write_height_grid_ply(tmp_path / "high.ply", high_n, uvs=False) if high_n else ""
    r = _child(_FROM, low, high, tmp_path / "out.vm", 1024, 4)
    # measured 269, 447–491 and 376 MB against estimates of 309, 572 and 442 MB: the bench's
    # goal is within 20 % at 1024² × 64; two threads' overlapping chunks move a peak by ~10 %
    assert r["peak"] <= r["estimate"] <= 1.35 * r["peak"], (what, r["peak"] / 1e6, r["estimate"] / 1e6)
