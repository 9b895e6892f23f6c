"""Checks for numbers where they enter (flags, settings, files): one line naming the problem.

Every number a user gives goes through `check_number` (finite, in range); float32 is the
precision maps, meshes and GPU uniforms are stored and used in, so a value must also stay
finite there (`FLOAT32_MAX`).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import UserError
from .names import SEED_MAX, THREADS_MAX  # noqa: F401  (checked here; their home is names)

FLOAT32_MAX = float(np.finfo(np.float32).max)
ROTATION_LIMIT = 1e6   # degrees: float32 keeps them to 0.06°
MAX_COORDINATE = 1e18  # |x| beyond this: float32 squared distances overflow (shaders, Embree)
EXPOSURE_LIMIT = 32.0  # EV: radiance × 2^±32 stays finite in float32 (radiance ≤ 1e20)


def _bound(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def check_number(value, name: str, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False):
    """`value` unchanged when it is a finite number (in float32 too) with lo ≤ value ≤ hi
    (lo < value when `lo_open`); otherwise UserError "NAME VALUE: must be ..."."""
    try:
        x = float(value)
    except OverflowError:   # an integer beyond float64
        x = math.inf if value > 0 else -math.inf
    except (TypeError, ValueError):
        raise UserError(f"{name} {value!r}: not a number") from None
    finite = math.isfinite(x) and abs(x) <= FLOAT32_MAX
    if finite and (lo is None or (x > lo if lo_open else x >= lo)) and (hi is None or x <= hi):
        return value
    parts = []
    if lo is not None:
        parts.append(f"above {_bound(lo)}" if lo_open else f"at least {_bound(lo)}")
    if hi is not None:
        parts.append(f"at most {_bound(hi)}")
    what = " and ".join(parts)
    if lo is not None and hi is not None and not lo_open:
        what = f"between {_bound(lo)} and {_bound(hi)}"
    if not finite and not isinstance(value, int):
        what = "a finite number" + (f", {what}" if what else "")
    raise UserError(f"{name} {value}: must be {what}")


def check_finite_array(values: np.ndarray, what: str) -> np.ndarray:
    """`values` when every element is finite in float32; otherwise UserError naming `what`."""
    with np.errstate(over="ignore", invalid="ignore"):
        ok = np.isfinite(np.asarray(values).astype(np.float32, copy=False)).all()
    if not ok:
        raise UserError(f"{what} is not finite in float32 (NaN, or overflow)")
    return values


def check_rotation(value, name: str):
    """A rotation in degrees: finite and within ±ROTATION_LIMIT."""
    return check_number(value, name, -ROTATION_LIMIT, ROTATION_LIMIT)
