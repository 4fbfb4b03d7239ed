"""``python -m causalnav``: the command-line interface (README "Command line").

One module per verb group (``data``: simulate, validate; ``recordings``: import;
``model``: train, predict, export;
``search``: explain, render; ``evaluation``: evaluate, study), each verb a pair of functions:
``_add_<verb>(parser)`` declares its arguments and ``_run_<verb>(args) -> int`` does the work
by calling the library. What they share (options declared once, output checks) is in
``_common``. Exit status: 0 success, 2 the input or arguments are wrong (every problem on
stderr, no traceback), 1 an internal error.

Library errors name parameters (``epsilon=1.5: expected ...``); when one names a parameter
an option of the verb sets, ``main`` adds a line saying which (``hint: epsilon is
--epsilon on the command line``).
"""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Sequence

from ..exceptions import CausalNavError
from . import data, evaluation, model, recordings, search  # noqa: F401  (each registers its verbs)
from ._common import EXIT_INTERNAL, EXIT_OK, EXIT_USAGE, VERBS, option_hint

__all__ = ["main", "build_parser", "VERB_ORDER"]

#: The verbs in the order of README "Command line" (and of ``--help``).
VERB_ORDER = (
    "simulate",
    "validate",
    "import",
    "train",
    "predict",
    "explain",
    "evaluate",
    "study",
    "export",
    "render",
)


class _Parser(argparse.ArgumentParser):
    """argparse that reports a wrong argument with exit 2 and a hint, never a traceback."""

    def error(self, message: str):  # pragma: no cover - exercised through main()
        self.print_usage(sys.stderr)
        self.exit(
            EXIT_USAGE,
            f"{self.prog}: error: {message}\nRun '{self.prog} --help' for the arguments.\n",
        )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="python -m causalnav",
        description="Causal Bayesian Networks that explain and improve a "
        "social-navigation robot's perceived competence.",
    )
    from .._version import __version__

    parser.add_argument("--version", action="version", version=f"causalnav {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    sub.required = True
    for name in VERB_ORDER:
        help_text, add, run = VERBS[name]
        p = sub.add_parser(name, help=help_text, description=help_text)
        add(p)
        p.set_defaults(_run=run, _parser=p)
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
        hint = option_hint(getattr(err, "params", ()), args._parser)
        if hint:
            print(hint, file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERNAL
    except Exception:  # a bug: say so, with the traceback, and exit 1
        print("internal error (this is a bug in causalnav; please report it):", file=sys.stderr)
        traceback.print_exc()
        return EXIT_INTERNAL
