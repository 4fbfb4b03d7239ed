"""``python -m causalnav``: the command-line interface (``SPEC.md`` §11).

Each verb is a pair of functions: ``_add_<verb>(subparsers)`` declares its arguments and
``_run_<verb>(args) -> int`` does the work by calling the library. Exit status: 0 success,
2 the input or arguments are wrong (every problem on stderr, no traceback), 1 an internal
error.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from typing import Callable, Sequence

from .exceptions import CausalNavError

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse that reports a wrong argument with exit 2 and a hint, never a traceback."""

    def error(self, message: str):  # pragma: no cover - exercised through main()
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n"
                              f"Run '{self.prog} --help' for the arguments.\n")


# --- verbs -----------------------------------------------------------------------------
# Each verb registers itself in _VERBS below; keep the order of SPEC.md §11.

_VERBS: list[tuple[str, str, Callable, Callable]] = []


def _verb(name: str, help_text: str):
    """Register ``_add``/``_run`` functions for a verb (used as a decorator on ``_add``)."""

    def register(add: Callable) -> Callable:
        run = globals()[f"_run_{name}"]
        _VERBS.append((name, help_text, add, run))
        return add

    return register


# validate (the bundle boundary; library code in causalnav/bundle.py)

def _run_validate(args) -> int:
    from .bundle import load_bundle

    bundle = load_bundle(args.bundle)  # BundleError -> main() prints every problem, exit 2
    print(bundle.summary())
    print(f"OK: {args.bundle} is a valid bundle.")
    return EXIT_OK


@_verb("validate", "Check a dataset bundle and print a summary")
def _add_validate(p):
    p.add_argument("bundle", metavar="BUNDLE",
                   help="bundle folder or .zip (see docs/bundle-format.md)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m causalnav",
                     description="Causal Bayesian Networks that explain and improve a "
                                 "social-navigation robot's perceived competence.")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"causalnav {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    sub.required = True
    for name, help_text, add, run in _VERBS:
        p = sub.add_parser(name, help=help_text, description=help_text)
        add(p)
        p.set_defaults(_run=run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status instead of exiting (tests call this)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse's own exits (--help, usage errors)
        return int(exc.code or 0)
    try:
        return int(args._run(args) or EXIT_OK)
    except CausalNavError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERNAL
    except Exception:  # a bug: say so, with the traceback, and exit 1
        print("internal error (this is a bug in causalnav; please report it):", file=sys.stderr)
        traceback.print_exc()
        return EXIT_INTERNAL
