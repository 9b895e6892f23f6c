"""Many bakes in one command (`vismap bake-many MESH... -o DIR`): here, or on a Dask cluster.

* Inputs: paths and (quoted) globs, expanded here (`**` recurses), in the order given, each
  file once.  A glob that matches nothing is a bad argument; a path that is not a readable
  mesh is a failed asset like any other.  `**` follows no link to a folder (a link loop would
  never end), never enters /proc, /sys or /dev, nor a vismap bundle (a re-run on the same glob
  must not bake its own outputs), and stops past MAX_GLOB_ENTRIES entries with one line.
* Outputs: `DIR/<stem>.vm/`.  Stems that collide (`chair/model.glb`, `table/model.glb`) are
  told apart by their folder, `DIR/chair_model.vm/`, `DIR/table_model.vm/`, and where that
  still collides by a number, `-2`, `-3`, in the order given: the name depends only on the
  list of inputs, never on which bake finishes first.
* Local (no client): one asset after another, each over all threads (baker.pipeline.bake.bake_file,
  with its checkpoint and resume).
* On a cluster, the rule: an asset whose ray count is about TILED_RAYS or more (estimated from
  the settings before loading: COVERAGE_GUESS · R² · rays, minutes of one machine) is baked as
  `vismap bake --scheduler` bakes one, its tiles spread over the workers (and checkpointed),
  one such asset after another; every smaller asset is one task that bakes it whole on one
  worker thread (load, atlas, rasterise, trace, fill), whose result this process writes.
  Workers read the mesh files themselves, so they must see them at the same (absolute) paths.
* A failed asset (a UserError, an unreadable file, an error of a library) is one line and the
  others go on.
"""

from __future__ import annotations

import glob
import json
import os
import sys
import time
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

from .bake import KEEP_GBUFFER, BakeSettings, bake_file, bake_mesh, write_result
from ..bundle.write import check_output_folder
from .costs import COVERAGE_GUESS
from ..common.errors import UserError
from ..common.safe_files import bundle_around, is_bundle

TILED_RAYS = 1 << 30        # ≈ 1.1e9 rays: half a minute or more of a 2-core machine
_GLOB_CHARS = set("*?[")
MAX_GLOB_ENTRIES = 1_000_000      # folder entries one `**` may look at (a whole disk: name less)
SPECIAL_TREES = ("/proc", "/sys", "/dev")   # files that are not files: never searched


@dataclass
class AssetResult:
    """One asset of a bake-many: where it went and how it ended."""

    source: str                 # the path as found
    out: Path
    ok: bool = False
    message: str = ""
    triangles: int | None = None
    texels: int | None = None
    seconds: float | None = None


def expand_inputs(items: list[str]) -> list[Path]:
    """Paths and globs → the files, in order, each once; UserError for a glob matching nothing
    or no input at all."""
    found, seen = [], set()
    for item in items:
        if not Path(item).exists() and _GLOB_CHARS & set(item):
            budget = [MAX_GLOB_ENTRIES]
            matches = sorted(set(_glob(item, budget)))
            matches = [m for m in matches if os.path.isfile(m) and bundle_around(m) is None]
            if not matches:
                special = any(_special(p) for p in glob.glob(_head(item)[0] or "."))
                raise UserError(f"{item!r} matches no file" + (
                    f" (vismap searches no {', '.join(SPECIAL_TREES)})" if special else ""))
        else:
            matches = [item]
        for m in matches:
            key = Path(m).resolve()
            if key not in seen:
                seen.add(key)
                found.append(Path(m))
    if not found:
        raise UserError("no mesh given (vismap bake-many MESH... -o DIR)")
    return found


def _head(pattern: str) -> tuple[str, str | None]:
    """(the pattern up to its first `**` part, the rest after it; None: no `**`)."""
    parts = pattern.split(os.sep)
    if "**" not in parts:
        return pattern, None
    i = parts.index("**")
    return os.sep.join(parts[:i]), os.sep.join(parts[i + 1:])


def _special(path: str) -> bool:
    real = os.path.realpath(path)
    return any(real == t or real.startswith(t + os.sep) for t in SPECIAL_TREES)


def _glob(pattern: str, budget: list[int]):
    """The paths `pattern` matches, as glob.glob(recursive=True) would, but with `**` walked
    here: no link to a folder followed, no special tree nor vismap bundle entered, at most
    budget[0] entries looked at (UserError past it)."""
    head, rest = _head(pattern)
    if rest is None:
        yield from glob.glob(pattern)
        return
    for root in glob.glob(head) if head else [""]:
        if not os.path.isdir(root or ".") or _special(root or "."):
            continue
        for folder in _walk(root, budget, pattern):
            if rest:
                yield from _glob(os.path.join(glob.escape(folder), rest) if folder else rest, budget)
            else:
                yield folder
                yield from (os.path.join(folder, f) for f in _files(folder))


def _walk(root: str, budget: list[int], pattern: str):
    """`root` and every folder below it, depth first, as `**` sees them (glob's rules: hidden
    folders left out), without links, special trees or bundles; each entry costs the budget."""
    stack = [root]
    while stack:
        folder = stack.pop()
        yield folder
        try:
            entries = list(os.scandir(folder or "."))
        except OSError:
            continue
        budget[0] -= len(entries)
        if budget[0] < 0:
            raise UserError(f"{pattern!r}: more than {MAX_GLOB_ENTRIES:,} entries searched; "
                            "name a narrower folder")
        subs = [os.path.join(folder, e.name) if folder else e.name for e in entries
                if not e.name.startswith(".") and e.is_dir(follow_symlinks=False)]
        stack += sorted((s for s in subs if not _special(s) and not is_bundle(s)), reverse=True)


def _files(folder: str) -> list[str]:
    try:
        return [e.name for e in os.scandir(folder or ".") if not e.name.startswith(".")]
    except OSError:
        return []


def output_names(paths: list[Path], out_dir: Path) -> list[Path]:
    """DIR/<stem>.vm per path, colliding stems told apart (see the module docstring)."""
    stems = [p.stem for p in paths]
    counts = Counter(s.lower() for s in stems)
    names = [f"{p.resolve().parent.name}_{p.stem}" if counts[p.stem.lower()] > 1 else p.stem
             for p in paths]
    taken: Counter = Counter()
    unique = []
    for name in names:
        taken[name.lower()] += 1
        n = taken[name.lower()]
        unique.append(name if n == 1 else f"{name}-{n}")
    # a numbered name may meet a plain one ("a-2" given as a stem): number on until free
    seen: set[str] = set()
    final = []
    for name in unique:
        candidate, n = name, 1
        while candidate.lower() in seen:
            n += 1
            candidate = f"{name}-{n}"
        seen.add(candidate.lower())
        final.append(out_dir / f"{candidate}.vm")
    return final


def tiled(settings: BakeSettings) -> bool:
    """Whether an asset of these settings is spread over the cluster in tiles (the rule above)."""
    return COVERAGE_GUESS * settings.resolution ** 2 * settings.rays.rays >= TILED_RAYS


def _describe(exc: BaseException) -> str:
    if isinstance(exc, UserError):
        return str(exc)
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror or exc}"
    from ..rays.cluster import LOST, failure_reason   # a task's error: its first line

    reason = failure_reason(exc)
    return reason if reason == LOST else f"unexpected {reason}"


def _record(result: AssetResult, meta: dict) -> None:
    result.ok = True
    result.triangles, result.texels = meta.get("triangles"), meta.get("texels")
    result.seconds = meta.get("total_seconds")


def bake_many(paths: list[Path], out_dir: Path, settings: BakeSettings, force: bool = False,
              client=None, resume: bool = True, report: Callable[[AssetResult, int, int], None] | None = None,
              debug: bool = False, highs: dict | None = None) -> list[AssetResult]:
    """Bake every path into out_dir (see the module docstring); report(result, done, total) as
    each asset ends.  Never raises for one asset's failure (debug=True: unexpected errors do).
    highs: {path: HIGH mesh} for the paths baked --from one (baker.pipeline.pairs.pair_inputs)."""
    highs = highs or {}
    settings.validate()
    outs = output_names(paths, out_dir)
    results = [AssetResult(str(p), o) for p, o in zip(paths, outs)]
    total, done = len(results), 0

    def finish(r: AssetResult) -> None:
        nonlocal done
        done += 1
        if report is not None:
            report(r, done, total)

    todo = []
    for p, r in zip(paths, results):
        try:
            check_output_folder(r.out, force)
            todo.append((p, r))
        except UserError as exc:
            r.message = str(exc)
            finish(r)
    if client is None or tiled(settings):
        runner = None
        if client is not None:
            from ..rays.cluster import DaskRunner

            runner = DaskRunner(client)
        for p, r in todo:
            start = time.perf_counter()
            try:
                bake_file(p, r.out, settings, force=force, quiet=True, runner=runner, resume=resume,
                          high=highs.get(p))
                _record(r, json.loads((r.out / "bake.json").read_text()))
            except Exception as exc:     # one asset's failure: said, and the others go on
                _failed(r, exc, debug)
                r.seconds = round(time.perf_counter() - start, 3)
            finish(r)
        return results
    _on_cluster(client, todo, settings, force, finish, debug, highs)
    return results


def _failed(r, exc: Exception, debug: bool) -> None:
    """Record why asset `r` failed; with --debug an unexpected error is raised instead."""
    if debug and not isinstance(exc, (UserError, OSError)):
        raise exc
    r.message = _describe(exc)


def _asset_task(path: str, settings: BakeSettings, high: str | None = None):
    """One whole asset on a worker thread: its BakeResult (written by the caller).  A G-buffer
    over KEEP_GBUFFER (kept for the tangent frames: 24 bytes a texel) is dropped rather than
    sent back: the caller's writer rasterises again, as a bake without it does."""
    result = bake_mesh(path, replace(settings, rays=replace(settings.rays, threads=1)), quiet=True,
                       high=high)
    if result.gbuffer is not None and result.gbuffer.nbytes > KEEP_GBUFFER:
        result.gbuffer = None
    return result


def _on_cluster(client, todo, settings, force, finish, debug, highs=None) -> None:
    """Every asset of `todo` one task; each result written here as it comes."""
    from distributed import as_completed

    pending = {}
    for p, r in todo:
        high = (highs or {}).get(p)
        fut = client.submit(_asset_task, str(Path(p).resolve()), settings,
                            None if high is None else str(Path(high).resolve()), pure=False)
        pending[fut.key] = (fut, r)
    try:
        for fut in as_completed([f for f, _ in pending.values()], loop=client.loop):
            _, r = pending.pop(fut.key)
            try:
                result = fut.result()
                write_result(r.out, result, settings, force=force)
                _record(r, result.meta)
            except Exception as exc:     # one asset's failure: said, and the others go on
                _failed(r, exc, debug)
            fut.release()
            finish(r)
    finally:
        if pending:
            client.cancel([f for f, _ in pending.values()])


def shown(text) -> str:
    """`text` on one line: control characters (a newline in a file name) as escapes."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


def summary_table(results: list[AssetResult]) -> str:
    """The end-of-run table: asset, triangles, texels, seconds, status (names escaped: one row
    per asset whatever its name holds, a `|` included)."""
    lines = ["| asset | bundle | triangles | texels | seconds | status |", "|---|---|---:|---:|---:|---|"]
    cell = lambda text: shown(text).replace("|", "\\|")
    for r in results:
        num = lambda v, fmt: "—" if v is None else format(v, fmt)
        status = "ok" if r.ok else f"failed: {r.message}"
        lines.append(f"| {cell(r.source)} | {cell(r.out.name)} | {num(r.triangles, ',')} | "
                     f"{num(r.texels, ',')} | {num(r.seconds, '.2f')} | {cell(status)} |")
    ok = sum(r.ok for r in results)
    lines.append(f"\n{ok} of {len(results)} baked" + (f", {len(results) - ok} failed" if ok < len(results) else ""))
    return "\n".join(lines)


def print_failure(r: AssetResult) -> None:
    """One line on stderr for a failed asset."""
    message = r.message.removeprefix(f"{r.source}: ")
    print(f"vismap bake-many: {shown(r.source)}: failed: {shown(message)}", file=sys.stderr, flush=True)
