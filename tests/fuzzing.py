"""What the property-based tests of readers (tests/system/test_*_fuzz.py) share: hypothesis'
settings (derandomised, so a run is repeatable) and `bounded`, the rule every generated input
is held to: a valid result or a one-line UserError, never another exception, under a memory
bound.  Import it after `pytest.importorskip("hypothesis")`."""

from __future__ import annotations

import tracemalloc

from hypothesis import HealthCheck, settings

from baker.common.errors import UserError

MEMORY_BOUND = 256 << 20          # bytes any one small input may make a reader allocate
FUZZ = settings(max_examples=100, deadline=5000, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large])


def bounded(fn, *args):
    """fn(*args) → ("ok", result) or ("user", message); any other exception propagates (the
    test fails); the traced peak must stay under MEMORY_BOUND."""
    tracemalloc.start()
    try:
        try:
            return "ok", fn(*args)
        except UserError as exc:
            message = str(exc)
            assert message and "\n" not in message.strip(), repr(message)
            return "user", message
        finally:
            peak = tracemalloc.get_traced_memory()[1]
            assert peak < MEMORY_BOUND, f"{peak / 1e6:.0f} MB"
    finally:
        tracemalloc.stop()
