"""What every verb of the CLI shares: the verb table, exit codes, options declared once,
output-path checks, and the translation of a library error into the option that fixes it.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

from ..vocabulary import BACKENDS, EXPLAIN_TARGETS, MODES

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE = 0, 1, 2

#: name -> (help, add, run); ``causalnav.cli.VERB_ORDER`` lists them as README "Command line".
VERBS: dict[str, tuple[str, Callable, Callable]] = {}


def verb(name: str, help_text: str, run: Callable):
    """Register a verb: decorates ``_add_<verb>(parser)``; ``run(args) -> int`` does the work."""

    def register(add: Callable) -> Callable:
        VERBS[name] = (help_text, add, run)
        return add

    return register


# --- library parameters and the options that set them ----------------------------------------

#: Where a library parameter's option is not ``--`` + its name with dashes.
PARAM_OPTIONS = {
    "random_state": "--seed",
    "n_jobs": "--jobs",
    "equivalent_sample_size": "--ess",
    "n_scenarios": "--scenarios",
    "n_raters": "--raters",
    "n_participants": "--participants",
    "sample_id": "--sample",
    "figure_formats": "--formats",
    "gif_max_frames": "--gif-frames",
    "fmt": "--format",
    "n_bootstrap": "--bootstrap",
    "speed": "--max-speed",
    "turn_rate": "--max-turn-rate",
    "acceleration": "--max-acceleration",
}


def option_hint(params: Sequence[str], parser) -> str | None:
    """``"hint: epsilon is --epsilon on the command line"`` for the parameters of a library
    error that an option of ``parser`` sets (library messages name parameters, not options).
    """
    offered = {s for action in parser._actions for s in action.option_strings}
    pairs = []
    for param in dict.fromkeys(params):
        option = PARAM_OPTIONS.get(param, "--" + param.replace("_", "-"))
        if option in offered:
            pairs.append(f"{param} is {option}")
    return f"hint: {', '.join(pairs)} on the command line" if pairs else None


# --- options declared once -------------------------------------------------------------------


def add_thresholds(p, *, target: bool = True, any_outcome: bool = False) -> None:
    """--target, --epsilon, --min-support: the search settings (explain, render, evaluate,
    study; study has no --target). With ``any_outcome`` (explain, render) --target is any
    outcome of the model or a comma-separated set, checked against the model (exit 2 and
    the outcomes it has); else one of :data:`EXPLAIN_TARGETS`."""
    if target and any_outcome:
        p.add_argument(
            "--target",
            default=EXPLAIN_TARGETS[0],
            metavar="OUTCOME[,OUTCOME]",
            help=f"outcome to raise: any outcome of the model, or a "
            f"comma-separated set that must all succeed ('both' = "
            f"competence,intention) (default {EXPLAIN_TARGETS[0]})",
        )
    elif target:
        p.add_argument(
            "--target",
            choices=EXPLAIN_TARGETS,
            default=EXPLAIN_TARGETS[0],
            help=f"outcome to raise (default {EXPLAIN_TARGETS[0]})",
        )
    p.add_argument(
        "--epsilon",
        type=float,
        default=0.9,
        metavar="E",
        help="success threshold, P > E, 0 < E < 1 (default 0.9, the paper's)",
    )
    p.add_argument(
        "--min-support",
        type=int,
        default=5,
        metavar="M",
        help="consider states seen more than M times in training (default 5)",
    )


def add_mode_option(p) -> None:
    p.add_argument(
        "--mode",
        choices=MODES,
        default=MODES[0],
        help="realisable (default): search the behaviours the robot controls and "
        "judge the state its trajectory lands in; paper: the paper's Alg. 2 "
        "over every parent (docs/counterfactuals.md)",
    )


def add_search_options(p) -> None:
    """MODEL.json BUNDLE --sample ID and the search settings (explain, render)."""
    p.add_argument("model", metavar="MODEL.json", help="model written by train")
    p.add_argument("bundle", metavar="BUNDLE", help="bundle folder or .zip holding the sample")
    p.add_argument("--sample", required=True, metavar="ID", help="sample_id to explain")
    add_thresholds(p, any_outcome=True)
    add_mode_option(p)
    add_feasibility_options(p)


def add_feasibility_options(p) -> None:
    """--feasibility and the limits it checks against (docs/counterfactuals.md,
    "Feasibility"); each limit overrides dataset.yaml and the bundle's robots."""
    from ..search.feasibility import FEASIBILITY_CHECKS

    g = p.add_argument_group("feasibility (realisable mode; docs/counterfactuals.md)")
    g.add_argument(
        "--feasibility",
        choices=FEASIBILITY_CHECKS,
        default=FEASIBILITY_CHECKS[0],
        help="check each candidate against walls, people and kinematics (all, "
        "the default), walls only (map), or not at all (none)",
    )
    g.add_argument(
        "--robot-radius",
        type=float,
        metavar="M",
        help="footprint radius, metres (default: dataset.yaml, else 0.3)",
    )
    g.add_argument(
        "--clearance",
        type=float,
        metavar="M",
        help="least distance to a pedestrian or the follower, metres (default: "
        "dataset.yaml, else the 1st percentile the bundle's robots kept)",
    )
    g.add_argument(
        "--max-speed",
        type=float,
        metavar="V",
        help="peak speed, m/s (default: dataset.yaml, else the bundle's robots' 99th percentile)",
    )
    g.add_argument(
        "--max-turn-rate",
        type=float,
        metavar="W",
        help="peak turn rate, rad/s (default as --max-speed)",
    )
    g.add_argument(
        "--max-acceleration",
        type=float,
        metavar="A",
        help="peak acceleration, m/s² (default as --max-speed)",
    )


def feasibility_args(model, bundle, args):
    """The FeasibilityLimits the feasibility options ask for."""
    from ..search.synthesis import bundle_limits

    return bundle_limits(
        model,
        bundle,
        args.feasibility,
        robot_radius=args.robot_radius,
        clearance=args.clearance,
        speed=args.max_speed,
        turn_rate=args.max_turn_rate,
        acceleration=args.max_acceleration,
    )


def add_parallel_options(p, jobs_help: str) -> None:
    """--jobs, --backend, --scheduler: where parallel work runs (evaluate, import)."""
    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        metavar="N",
        help=jobs_help + "; with --backend dask: workers of a local cluster (default 2)",
    )
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default=BACKENDS[0],
        help="where parallel work runs: loky = local processes (default), dask = "
        "a Dask cluster (pip install '.[dask]')",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS|local",
        help="with --backend dask: a running scheduler's address (e.g. "
        "tcp://10.0.0.5:8786) or local (a LocalCluster here; the default)",
    )


def parallel(args):
    """``(n_jobs, context)`` for --jobs/--backend/--scheduler: with dask, the context is a
    joblib dask backend (every worker unless --jobs says otherwise), else nothing."""
    import contextlib

    from ..exceptions import ConfigError

    if args.scheduler is not None and args.backend != "dask":
        raise ConfigError(f"--scheduler {args.scheduler} needs --backend dask")
    if args.backend != "dask":
        return args.jobs, contextlib.nullcontext()
    from ..evaluation.cv import dask_backend

    jobs = -1 if args.jobs == 1 else args.jobs
    return jobs, dask_backend(
        args.scheduler or "local", n_workers=2 if args.jobs in (1, -1) else max(1, args.jobs)
    )


# --- arguments into library values -----------------------------------------------------------


def parse_bins(items: Sequence[str] | None) -> dict[str, int] | None:
    """``["VAR=K", ...]`` -> ``{VAR: K}``; names and K >= 2 are checked by the Discretizer."""
    if not items:
        return None
    import re

    from ..exceptions import ConfigError

    bins: dict[str, int] = {}
    for item in items:
        match = re.fullmatch(r"\s*([A-Za-z_]\w*)\s*=\s*([+-]?\d+)\s*", item)
        if not match:
            raise ConfigError(
                f"--bins {item!r} is malformed; expected VAR=K with an integer "
                "K, e.g. --bins robot_pos_change=10 human_pos_change=4"
            )
        bins[match[1]] = int(match[2])
    return bins


def structure_text(path: str | None) -> str | None:
    """The text of a ``--structure FILE`` option (None without one)."""
    from ..exceptions import ConfigError

    if not path:
        return None
    try:
        with open(path, encoding="utf-8") as f:
            return f.read()
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(
            f"--structure {path!r} cannot be read ({err}); expected "
            "a text file with lines 'parent, parent -> child'."
        ) from None


def read_structure(path: str | None, ratings=None, outcomes=None):
    """The structure of a ``--structure FILE`` option (edge-list text), or the default.

    With ``ratings`` (the bundle's declared rating names) the file may name any of them and
    ``outcomes`` (``--outcomes``) are checked against them
    (:func:`~causalnav.model.structure.structure_for`); without, only the Tbl. 1 variables.
    """
    from ..model.structure import DEFAULT_STRUCTURE, Structure, structure_for

    text = structure_text(path)
    if ratings is not None:
        return structure_for(
            text, ratings, outcomes, where=f"--structure {path!r}" if path else "structure"
        )
    return DEFAULT_STRUCTURE if text is None else Structure.from_text(text)


def writable(path: str, option: str = "--out") -> str:
    """Refuse an output path that cannot be written before doing any work."""
    import os

    from ..exceptions import ConfigError

    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise ConfigError(f"{option} {path!r} is a folder; expected a file path.")
    if not os.path.isdir(folder) or not os.access(folder, os.W_OK | os.X_OK):
        raise ConfigError(
            f"{option} {path!r} cannot be written: folder {folder!r} does not "
            "exist or is not writable; create it or choose another path."
        )
    return path


def load_model_reporting_warnings(path: str):
    """load_model, with a version warning shown as one 'warning:' line on stderr."""
    import warnings

    from ..model.causal_model import load_model

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        model = load_model(path)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    return model


def explain_args(args, *, whole: bool = False):
    """Model, bundle and the explanation of --sample (every setting checked first).

    Only --sample's rows are read and validated (``load_bundle(samples=...)``; the robots'
    statistics read their columns of every row) unless ``whole``: what needs the other
    samples (an explanation bundle's cluster figures) asks for the whole bundle."""
    from ..data.bundle import load_bundle
    from ..search.explain import explain_sample

    model = load_model_reporting_warnings(args.model)
    bundle = load_bundle(args.bundle, samples=None if whole else [args.sample])
    explanation = explain_sample(
        model,
        bundle,
        args.sample,
        target=args.target,
        epsilon=args.epsilon,
        min_support=args.min_support,
        mode=args.mode,
        feasibility=feasibility_args(model, bundle, args),
    )
    return model, bundle, explanation
