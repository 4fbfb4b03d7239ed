"""The evaluation verbs: ``evaluate`` (paper Tbl. 2; with ``--protocol counterfactuals``
the counterfactual quality report; with ``--protocol structure`` the DAG checked against
the data) and ``study`` (the simulated user study);
causalnav/evaluation/."""

from __future__ import annotations

import sys

from ..vocabulary import (
    ANCHORS,
    BASELINES,
    COUNTERFACTUAL_PROTOCOL,
    ESTIMATORS,
    FOLLOWER_MODES,
    GRID_NAMES,
    PROTOCOLS,
    RANDOM_EFFECTS,
    STRUCTURE_PROTOCOL,
    ZERO_DIVISION,
)
from ._common import (
    EXIT_OK,
    add_feasibility_options,
    add_mode_option,
    add_parallel_options,
    add_thresholds,
    feasibility_args,
    load_model_reporting_warnings,
    parallel,
    parse_bins,
    read_structure,
    verb,
    writable,
)


def _run_evaluate(args) -> int:
    if args.protocol == STRUCTURE_PROTOCOL:
        return _run_structure(args)
    given = [
        flag
        for flag, v in (("--bootstrap", args.bootstrap), ("--structure", args.structure))
        if v is not None
    ]
    if given:
        from ..exceptions import ConfigError

        raise ConfigError(
            f"{', '.join(given)}: used by --protocol {STRUCTURE_PROTOCOL} only, "
            f"not {args.protocol!r}; add --protocol {STRUCTURE_PROTOCOL} or "
            "leave them out."
        )
    if args.protocol == COUNTERFACTUAL_PROTOCOL or args.model is not None:
        return _run_cf_quality(args)
    from ..data.bundle import load_bundle
    from ..evaluation.protocol import evaluate
    from ..exceptions import ConfigError

    writable(args.out)
    for option in ("markdown", "csv", "surface"):
        if getattr(args, option):
            writable(getattr(args, option), f"--{option}")
    bins = parse_bins(args.bins)
    if bins and args.protocol != "lopo":
        raise ConfigError(
            f"--bins fixes Λ, but protocol {args.protocol!r} selects it; use "
            "--bins with --protocol lopo only."
        )
    if args.surface and args.protocol == "lopo":
        raise ConfigError(
            "--surface writes the Λ search's validation surface, which only "
            "--protocol paper or nested computes"
        )
    jobs, backend = parallel(args)
    bundle = load_bundle(args.bundle)
    kwargs = {"bins": bins} if args.protocol == "lopo" else {"grid": args.grid}
    with backend:
        result = evaluate(
            bundle,
            protocol=args.protocol,
            baseline=None if args.baseline == "none" else args.baseline,
            estimator=args.estimator,
            random_state=args.seed,
            n_jobs=jobs,
            zero_division=args.zero_division,
            progress=sys.stderr.isatty(),
            **kwargs,
        )
    result.to_json(args.out)
    if args.surface:
        assert result.selection is not None  # paper or nested (--surface refused with lopo)
        result.selection.table().to_csv(args.surface, index=False, float_format="%.6f")
    if args.markdown:
        from .._io import write_text_atomic

        write_text_atomic(args.markdown, result.to_markdown() + "\n")
    if args.csv:
        result.to_csv(args.csv)
    print(result.to_markdown())
    print(
        f"wrote {args.out} ({result.protocol}, {len(result.participants)} participants, "
        f"{result.timing['total']:.1f} s)",
        file=sys.stderr,
    )
    return EXIT_OK


@verb(
    "evaluate",
    "cross-validate the CBN (LOPO, paper's Λ protocol) against a RF baseline",
    _run_evaluate,
)
def _add_evaluate(p):
    p.add_argument("bundle", metavar="BUNDLE", help="bundle folder or .zip (rated samples)")
    p.add_argument(
        "--protocol",
        choices=(*PROTOCOLS, COUNTERFACTUAL_PROTOCOL, STRUCTURE_PROTOCOL),
        default=PROTOCOLS[0],
        help="lopo: fixed Λ; paper: select Λ on all (test, validation) splits, "
        "then LOPO; nested: select Λ per outer fold; counterfactuals: the "
        "counterfactual quality report of --model; structure: does the data "
        "agree with the DAG (docs/structure.md) (default lopo)",
    )
    p.add_argument(
        "--baseline",
        choices=(*BASELINES, "none"),
        default=BASELINES[0],
        help="Random-Forest baseline on the same folds (default rf)",
    )
    p.add_argument(
        "--grid",
        choices=GRID_NAMES,
        default=GRID_NAMES[0],
        help="Λ grid of paper/nested: paper = Λ of every variable, 21,175 "
        "configurations (human_pos_change 2-8); paper-human4 = the same with "
        "human_pos_change fixed at 4 (3,025); quick = 32 (default paper)",
    )
    p.add_argument("--bins", nargs="+", metavar="VAR=K", help="Λ per variable (lopo only)")
    p.add_argument(
        "--estimator",
        choices=ESTIMATORS,
        default=ESTIMATORS[0],
        help=f"CPD estimator (default {ESTIMATORS[0]})",
    )
    add_parallel_options(p, "parallel workers (joblib; -1 = every core; default 1)")
    p.add_argument(
        "--zero-division",
        choices=ZERO_DIVISION,
        default=ZERO_DIVISION[0],
        help="a metric with a zero denominator scores 0 (scikit-learn's "
        "zero_division=0; default) or is left out of the means (exclude); "
        "the report gives both",
    )
    p.add_argument(
        "--seed", type=int, default=0, metavar="S", help="k-means and forest seed (default 0)"
    )
    p.add_argument("--out", required=True, metavar="REPORT.json", help="report to write")
    p.add_argument("--markdown", metavar="FILE.md", help="also write the Tbl. 2 Markdown")
    p.add_argument("--csv", metavar="FILE.csv", help="also write the Tbl. 2 CSV")
    p.add_argument(
        "--surface",
        metavar="FILE.csv",
        help="paper/nested: also write the validation surface, one row per Λ "
        "configuration (mean validation F1 per target and the criterion)",
    )
    _add_cf_quality(p)
    g = p.add_argument_group("--protocol structure (docs/structure.md)")
    g.add_argument(
        "--bootstrap",
        type=int,
        metavar="N",
        help="bootstrap resamples of the edge strength (default 200; 0 = skip)",
    )
    g.add_argument(
        "--structure",
        metavar="FILE",
        help="the DAG to check, an edge-list text file ('a, b -> c' lines) as "
        "train --structure takes; default: the paper's DAG",
    )


def _run_structure(args) -> int:
    from ..data.bundle import load_bundle
    from ..evaluation.structure import check_structure
    from ..exceptions import ConfigError

    given = [
        flag
        for flag, v in (("--model", args.model), ("--csv", args.csv), ("--surface", args.surface))
        if v
    ]
    if args.backend != "loky" or args.scheduler:
        given.append("--backend/--scheduler")
    if given:
        raise ConfigError(
            f"{', '.join(given)}: not used by --protocol {STRUCTURE_PROTOCOL}; leave them out."
        )
    n_bootstrap = 200 if args.bootstrap is None else args.bootstrap
    if n_bootstrap < 0:
        raise ConfigError(
            f"--bootstrap {n_bootstrap}: expected an int >= 0 (resamples; 0 "
            "skips the edge strength), e.g. 200."
        )
    if args.jobs != -1 and args.jobs < 1:
        raise ConfigError(f"--jobs {args.jobs}: expected an int >= 1, or -1 for every core.")
    structure = read_structure(args.structure)
    writable(args.out)
    if args.markdown:
        writable(args.markdown, "--markdown")
    bins = parse_bins(args.bins)
    bundle = load_bundle(args.bundle)
    report = check_structure(
        bundle,
        structure=structure,
        bins=bins,
        estimator=args.estimator,
        n_bootstrap=n_bootstrap,
        n_jobs=args.jobs,
        random_state=args.seed,
        progress=sys.stderr.isatty(),
    )
    report.to_json(args.out)
    text = report.to_markdown()
    if args.markdown:
        from .._io import write_text_atomic

        write_text_atomic(args.markdown, text + "\n")
    print(text)
    timing = report.timing
    print(
        f"wrote {args.out} ({len(report.tests)} tests, {len(report.rejected)} rejected; "
        f"bootstrap {timing.get('bootstrap', 0.0):.1f} s, total {timing['total']:.1f} s)",
        file=sys.stderr,
    )
    return EXIT_OK


def _run_cf_quality(args) -> int:
    from ..data.bundle import load_bundle
    from ..evaluation.cf_quality import counterfactual_quality, report_markdown_path
    from ..exceptions import ConfigError

    if args.protocol != COUNTERFACTUAL_PROTOCOL:
        raise ConfigError(
            f"--model is used by --protocol counterfactuals only, not "
            f"{args.protocol!r}; add --protocol counterfactuals or leave --model "
            "out."
        )
    if args.model is None:
        raise ConfigError(
            "--protocol counterfactuals judges a trained model's "
            "counterfactuals: add --model MODEL.json (written by `python -m "
            "causalnav train BUNDLE --out MODEL.json` on the same bundle)."
        )
    given = [flag for flag, v in (("--bins", args.bins), ("--csv", args.csv)) if v]
    if given:
        raise ConfigError(
            f"{', '.join(given)}: not used by --protocol counterfactuals; leave them out."
        )
    writable(args.out)
    markdown = args.markdown or report_markdown_path(args.out)
    writable(markdown, "--markdown")
    model = load_model_reporting_warnings(args.model)
    bundle = load_bundle(args.bundle)
    report = counterfactual_quality(
        model,
        bundle,
        target=args.target,
        epsilon=args.epsilon,
        min_support=args.min_support,
        anchors=() if "none" in args.anchors else args.anchors,
        random_state=args.seed,
        progress=sys.stderr.isatty(),
        feasibility=feasibility_args(model, bundle, args),
    )
    report.to_json(args.out)
    from .._io import write_text_atomic

    text = report.to_markdown()
    write_text_atomic(markdown, text + "\n")
    print(text)
    print(
        f"wrote {args.out} and {markdown} ({len(report.sample_ids)} samples, "
        f"{report.seconds:.1f} s)",
        file=sys.stderr,
    )
    return EXIT_OK


def _add_cf_quality(p):
    g = p.add_argument_group("--protocol counterfactuals (docs/counterfactual-quality.md)")
    g.add_argument(
        "--model",
        metavar="MODEL.json",
        help="the trained model whose counterfactuals are judged (required)",
    )
    add_thresholds(g)
    g.add_argument(
        "--anchors",
        nargs="+",
        choices=(*ANCHORS, "none"),
        default=list(ANCHORS),
        metavar="NAME",
        help=f"anchors beside both modes: {' '.join(ANCHORS)} "
        "(default all; DiCE needs dice-ml) or none",
    )
    add_feasibility_options(p)


def _run_study(args) -> int:
    from ..data.bundle import load_bundle
    from ..evaluation.study import run_study

    writable(args.out)
    model = load_model_reporting_warnings(args.model)
    bundle = load_bundle(args.bundle)
    result = run_study(
        model,
        bundle,
        n_scenarios=args.scenarios,
        n_raters=args.raters,
        epsilon=args.epsilon,
        min_support=args.min_support,
        follower=args.follower,
        random_effects=args.random_effects,
        random_state=args.seed,
        mode=args.mode,
        progress=sys.stderr.isatty(),
        feasibility=feasibility_args(model, bundle, args),
    )
    result.to_json(args.out)
    print(result.to_markdown())
    print(f"wrote {args.out} ({result.seconds:.1f} s)", file=sys.stderr)
    return EXIT_OK


@verb(
    "study", "simulated user study of counterfactual behaviour (simulated bundles only)", _run_study
)
def _add_study(p):
    p.add_argument("model", metavar="MODEL.json", help="model written by train (held-out set)")
    p.add_argument(
        "bundle",
        metavar="BUNDLE",
        help="the simulated bundle the model was trained on (has the hidden rater)",
    )
    p.add_argument("--out", required=True, metavar="STUDY.json", help="results to write")
    p.add_argument(
        "--scenarios",
        type=int,
        default=10,
        metavar="N",
        help="scenarios per phase (default 10, the paper's)",
    )
    p.add_argument(
        "--raters",
        type=int,
        default=40,
        metavar="N",
        help="new simulated raters per phase (default 40, the paper's)",
    )
    add_thresholds(p, target=False)
    p.add_argument(
        "--follower",
        choices=FOLLOWER_MODES,
        default=FOLLOWER_MODES[0],
        help="follower in the counterfactual: replayed (paper) or re-simulated",
    )
    add_mode_option(p)
    add_feasibility_options(p)
    p.add_argument(
        "--random-effects",
        choices=RANDOM_EFFECTS,
        default=RANDOM_EFFECTS[0],
        help=f"mixed-model random effects (default {RANDOM_EFFECTS[0]}; nested = "
        "the paper's wording)",
    )
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
