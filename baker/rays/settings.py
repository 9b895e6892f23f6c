"""The options of a bake's rays as one table: each RaySettings field with its `vismap bake` flag,
default, range or choices, and help.

RaySettings (baker.rays.visibility) takes its defaults and its checks from here and
viewer.cli.bake builds its flags from it, so that a default, a range or a choice list lives in
one place.  No numerical library is imported here: the command line reads the table to build
`vismap bake --help` (tests/system/test_startup.py).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..common.errors import UserError
from ..common.names import SEED_MAX, THREADS_MAX

WEIGHTINGS = ("uniform", "cosine")   # the hemisphere warps (baker.rays.sampling.WARPS)

# Adaptive stopping rules: the seed's "no change in consecutive batches", or the estimate's error.
# `--adaptive` alone is the seed's rule: the "error" rule saved no rays at equal V
# error on the face mask, Lucy or the bunny on a plane (`vismap bench`).
ADAPTIVE_RULES = ("seed", "error")
DEFAULT_RULE = "seed"


@dataclass(frozen=True)
class Option:
    """One setting: its field, its `vismap bake` flag (None: not on the command line), its type
    (bool: a switch), default and help, and the values it takes: lo ≤ value ≤ hi (lo < value
    when lo_open), or one of `choices`.  `invalid` is the message for a refused value where it
    is not check_number's ({flag}, {value}, {lo}, {hi}, {choices}); `integer`: only an int (not
    a bool) will do."""

    field: str
    flag: str | None
    type: type
    default: object
    help: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple | None = None
    invalid: str | None = None
    integer: bool = False
    metavar: str | None = None


def check_option(option: Option, value) -> None:
    """UserError, naming the option's flag, unless `value` is one the option takes.  None is
    taken where it is the default (unset: unlimited, all cores)."""
    from ..common.checks import check_number   # numpy: imported by a check, not by the parser

    if value is None and option.default is None:
        return
    if option.invalid is None:            # a number (or nothing to check): check_number's words
        if option.lo is not None or option.hi is not None:
            check_number(value, option.flag, option.lo, option.hi, lo_open=option.lo_open)
        return
    if option.choices is not None:
        refused = value not in option.choices
    else:                                 # a range in words of its own
        refused = ((option.integer and (not isinstance(value, int) or isinstance(value, bool)))
                   or not option.lo <= value <= option.hi)
    if refused:
        raise UserError(option.invalid.format(flag=option.flag, value=value, lo=option.lo,
                                              hi=option.hi, choices=" or ".join(option.choices or ())))


# In the order RaySettings.validate checks them.  The weighting is cosine, chosen from the
# Figure 4 tables (lower error than the seed's uniform weighting in 6 of the 8 environments
# without lights and in all 8 with them; docs/quality.md); `weighting="uniform"`
# (`--weighting uniform`) is the seed's.
RAY_OPTIONS = (
    Option("weighting", "--weighting", str, "cosine",
           "ray distribution over the hemisphere: cosine (z = √ξ₂; measured better) or "
           "uniform (the seed)",
           choices=WEIGHTINGS, invalid="unknown {flag} {value!r} (choose {choices})"),
    Option("rays", "--rays", int, 100, "rays per texel (the cap when --adaptive)", lo=1),
    Option("seed", "--seed", int, 0, "seed of the per-texel Halton offsets (0 to 2^32 - 1)",
           lo=0, hi=SEED_MAX),
    Option("adaptive", "--adaptive", bool, False,
           "adaptive iterations, stopping by RULE: seed (seed §4: V and B stop changing "
           "for --patience batches) or error (the Agresti–Coull standard error of V "
           "≤ --v-error and the angular standard error of B ≤ --b-error); alone: "
           f"{DEFAULT_RULE} (the error rule measured no cheaper at equal V "
           "error: `vismap bench`)", metavar="RULE"),
    Option("batch", "--batch", int, 16, "rays per adaptive iteration", lo=1),
    Option("patience", "--patience", int, 2, "consecutive calm iterations before a texel stops",
           lo=1),
    Option("tolerance", "--tolerance", float, 0.01, "largest change of V that counts as calm",
           lo=0, hi=1),
    Option("angle_tolerance", "--angle-tolerance", float, 2.0,
           "largest change of B (degrees) that counts as calm", lo=0, hi=180),
    Option("rule", "--adaptive", str, DEFAULT_RULE, "the rule of --adaptive (RULE)",
           choices=ADAPTIVE_RULES, invalid="unknown {flag} rule {value!r} (choose {choices})"),
    Option("v_error", "--v-error", float, 0.02,
           "--adaptive error: standard error of V at which a texel stops", lo=0, hi=1),
    Option("b_error", "--b-error", float, 6.0,
           "--adaptive error: angular standard error of B (degrees) at which a texel stops",
           lo=0, hi=180),
    Option("min_rays", "--min-rays", int, 32, "--adaptive error: rays a texel casts before it may stop",
           lo=1),
    Option("ao_only", "--ao-only", bool, False,
           "ambient occlusion only (seed §5): no direction work; B is stored as N"),
    Option("max_distance", "--max-distance", float, None,
           "occluders farther than this (object units) are ignored (default: unlimited)",
           lo=0, lo_open=True),
    Option("threads", "--threads", int, None, "worker threads (default: all cores)",
           lo=1, hi=THREADS_MAX),
    Option("ignore_backfaces", "--ignore-backfaces", bool, False,
           "hits on the back of a face (not a double-sided one) do not occlude, as the bakers' "
           "option: rays pass through one-sided shells from inside"),
)
RAY = {option.field: option for option in RAY_OPTIONS}
