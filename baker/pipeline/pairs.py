"""bake-many's high-to-low pairs (docs/high-to-low.md): `LOW:HIGH` items, and `X_low.*` with
`X_high.*` found by stem (`--pair-by-stem`); each LOW is then baked --from its HIGH."""

from __future__ import annotations

from pathlib import Path

from ..common.errors import UserError


def pair_inputs(items: list[str], expand, by_stem: bool = False) -> tuple[list[Path], dict]:
    """bake-many's inputs as (LOW paths, {LOW path: HIGH path}): an item `LOW:HIGH` (not itself
    a file) is a pair; with by_stem, `X_high.*` among the expanded inputs is the HIGH of
    `X_low.*` in the same folder (UserError, one line, for a `_high` without its `_low`).
    expand: baker.pipeline.batch.expand_inputs (globs to files)."""
    plain, highs = [], {}
    for item in items:
        low, sep, high = str(item).rpartition(":")
        if sep and low and high and not Path(item).exists():
            for part in (low, high):
                if not Path(part).is_file():
                    raise UserError(f"{item!r}: LOW:HIGH, but {part} is not a file")
            plain.append(low)
            highs[Path(low)] = Path(high)
        else:
            plain.append(item)
    paths = expand(plain)
    if by_stem:
        def stem(p: Path, suffix: str):
            s = p.stem
            return (p.resolve().parent, s[:-len(suffix)].lower()) if s.lower().endswith(suffix) else None

        lows = {stem(p, "_low"): p for p in paths if stem(p, "_low")}
        for p in [p for p in paths if stem(p, "_high")]:
            low = lows.get(stem(p, "_high"))
            if low is None:
                raise UserError(f"{p}: a _high mesh without its _low beside it among the inputs")
            highs.setdefault(low, p)
            paths.remove(p)
    return paths, highs
