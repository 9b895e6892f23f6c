"""The `vismap` program: one parser, one verb per stage (docs/command-line.md).

Each verb lives in its own module exposing `register(subparsers)`; that function adds a
sub-parser whose `func` default is `run(args) -> int`. A UserError (or an OSError nothing turned
into one) prints one line and exits 2 (`--debug` shows the traceback); Ctrl-C exits 130 and
SIGTERM 143, both after the usual clean-up of temporary files.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import re
import signal
import sys

from baker.common.errors import UserError

VERB_MODULES = (
    "viewer.cli.bake",     # vismap bake
    "viewer.cli.bake_many",  # vismap bake-many
    "viewer.cli.env",      # vismap filter-env, vismap shade
    "viewer.cli.view",     # vismap view
    "viewer.cli.export_web",  # vismap export-web
    "viewer.cli.demo",     # vismap demo
    "viewer.figures.cli",  # vismap figures
    "viewer.bench.cli",    # vismap bench
)


class DefaultsHelp(argparse.ArgumentDefaultsHelpFormatter):
    """Help that shows an option's default where it says something: not "(default: None)" for
    an option whose help already says what happens without it, nor False for a flag."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


def parse_wxh(text: str) -> tuple[int, int]:
    """"WIDTHxHEIGHT" (x or X) as two ints; ValueError when it is not that.  The one parser of
    `--size`: each verb words its own errors and limits."""
    w, h = (int(v) for v in text.lower().split("x"))
    return w, h


# A value that starts with "-" but is a number or a comma vector of numbers ("-5", "-1e-3",
# "-inf", "-5,21,-12"): argparse asks its parser's `_negative_number_matcher` whether such an
# argument is a value rather than an option, and its own matches plain "-5" and "-0.5" only.
_UNSIGNED = r"(?:(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?|inf(?:inity)?|nan)"
NEGATIVE_VALUE = re.compile(rf"-{_UNSIGNED}(?:,[-+]?{_UNSIGNED})*$", re.IGNORECASE)


class OneLineParser(argparse.ArgumentParser):
    """argparse with usage errors on one line (exit 2), like every other vismap user error, and
    negative numbers and vectors taken as values (`--eye -5,21,-12`, `--exposure -1.5`): the
    verbs' parsers are OneLineParsers too (add_subparsers makes its parsers of the parent's class),
    and none of their options looks like a number."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_VALUE

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="vismap", description="Image-based diffuse lighting with visibility maps.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    subparsers = parser.add_subparsers(dest="verb", metavar="VERB")
    for name in VERB_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every `finally` removes its temporary files."""


def _raise_terminated(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second one must not cut the clean-up short
    raise Terminated()


@contextlib.contextmanager
def _sigterm_raises():
    """SIGTERM raises Terminated while the verb runs (main thread only), then as before."""
    try:
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


# what an interrupted verb leaves: its output is written atomically, so nothing half-made, and
# whatever was there before (a bundle, an image, or nothing) is as it was
UNFINISHED = "nothing was written (earlier output, if any, is as it was)"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with _sigterm_raises():
            return int(args.func(args) or 0)
    except UserError as exc:
        if args.debug:
            raise
        print(f"vismap {args.verb}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a write or read the verb did not turn into a UserError itself
        if args.debug:
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"vismap {args.verb}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except Terminated:
        print(f"vismap {args.verb}: terminated; {UNFINISHED}", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"vismap {args.verb}: interrupted; {UNFINISHED}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
