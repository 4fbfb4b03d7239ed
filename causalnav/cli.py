"""``python -m causalnav``: the command-line interface (README "Command line").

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
# Each verb registers itself in _VERBS below; keep the order of README "Command line".

_VERBS: list[tuple[str, str, Callable, Callable]] = []


def _verb(name: str, help_text: str):
    """Register ``_add``/``_run`` functions for a verb (used as a decorator on ``_add``)."""

    def register(add: Callable) -> Callable:
        run = globals()[f"_run_{name}"]
        _VERBS.append((name, help_text, add, run))
        return add

    return register


# simulate (library code in causalnav/data/simulate/)

def _run_simulate(args) -> int:
    import os
    import time

    from .data.bundle import write_bundle
    from .exceptions import ConfigError
    from .data.simulate.simulator import simulate_bundle

    for option, value in (("--participants", args.participants),
                          ("--samples-per-participant", args.samples_per_participant)):
        if value < 1:
            raise ConfigError(f"{option} must be >= 1; got {value}.")
    if args.seed < 0:
        raise ConfigError(f"--seed must be a non-negative integer; got {args.seed}.")
    out = os.path.abspath(args.out)
    if os.path.exists(out) and not os.path.isdir(out):
        raise ConfigError(f"--out {args.out!r} exists and is not a folder; choose a new or "
                          "empty folder.")
    if os.path.isdir(out) and os.listdir(out) and not args.force:
        raise ConfigError(f"--out {args.out!r} is not empty; choose a new or empty folder, "
                          "or pass --force to replace the bundle in it.")
    parent = os.path.dirname(out)
    try:  # fail before the simulation, not after it
        os.makedirs(parent, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out {args.out!r} cannot be created ({err.strerror or err}); "
                          "choose another folder.") from None
    if not os.access(out if os.path.isdir(out) else parent, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {args.out!r} cannot be written (no write permission in "
                          f"{parent!r}); choose another folder.")
    start = time.perf_counter()
    bundle = simulate_bundle(args.participants, args.samples_per_participant,
                             random_state=args.seed, progress=sys.stderr.isatty())
    try:
        path = write_bundle(bundle, out, overwrite=args.force)
    except OSError as err:
        raise ConfigError(f"cannot write the bundle to {args.out!r}: "
                          f"{err.strerror or err}.") from None
    per = bundle.episodes.groupby("sample_id", sort=False)[["competence", "intention"]].first()
    high = (per >= bundle.meta.high_threshold).mean() * 100
    print(f"wrote {path}: {len(per)} simulated samples ({args.participants} participants x "
          f"{args.samples_per_participant}), {len(bundle.maps)} scenes, seed {args.seed}; "
          f"high competence {high['competence']:.1f} %, high intention "
          f"{high['intention']:.1f} %; {time.perf_counter() - start:.1f} s")
    return EXIT_OK


@_verb("simulate", "generate a simulated Robot-Following dataset bundle (hidden-rater ratings)")
def _add_simulate(p):
    p.add_argument("--out", required=True, metavar="DIR",
                   help="bundle folder to create (new or empty; see --force)")
    p.add_argument("--participants", type=int, default=60, metavar="N",
                   help="simulated participants (default 60)")
    p.add_argument("--samples-per-participant", type=int, default=50, metavar="N",
                   help="rated 8-s windows per participant (default 50)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="random seed; the same seed gives identical files (default 0)")
    p.add_argument("--force", action="store_true",
                   help="replace the bundle already in --out")


# validate (the bundle boundary; library code in causalnav/data/bundle.py)

def _run_validate(args) -> int:
    from .data.bundle import load_bundle

    bundle = load_bundle(args.bundle)  # BundleError -> main() prints every problem, exit 2
    print(bundle.summary())
    print(f"OK: {args.bundle} is a valid bundle.")
    return EXIT_OK


@_verb("validate", "check a dataset bundle and print a summary")
def _add_validate(p):
    p.add_argument("bundle", metavar="BUNDLE",
                   help="bundle folder or .zip (see docs/bundle-format.md)")


# train / predict / export (the CBN's verbs; library code in causalnav/model/cbn.py)

def _parse_bins(items: Sequence[str] | None) -> dict[str, int] | None:
    """``["VAR=K", ...]`` -> ``{VAR: K}``; names and K >= 2 are checked by the Discretizer."""
    if not items:
        return None
    import re

    from .exceptions import ConfigError

    bins: dict[str, int] = {}
    for item in items:
        match = re.fullmatch(r"\s*([A-Za-z_]\w*)\s*=\s*([+-]?\d+)\s*", item)
        if not match:
            raise ConfigError(f"--bins {item!r} is malformed; expected VAR=K with an integer "
                              "K, e.g. --bins robot_pos_change=10 human_pos_change=4")
        bins[match[1]] = int(match[2])
    return bins


def _writable(path: str, option: str = "--out") -> str:
    """Refuse an output path that cannot be written before doing any work."""
    import os

    from .exceptions import ConfigError

    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise ConfigError(f"{option} {path!r} is a folder; expected a file path.")
    if not os.path.isdir(folder) or not os.access(folder, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {path!r} cannot be written: folder {folder!r} does not "
                          "exist or is not writable; create it or choose another path.")
    return path


def _load_model_reporting_warnings(path: str):
    """load_model, with a version warning shown as one 'warning:' line on stderr."""
    import warnings

    from .model.causal_model import load_model

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        model = load_model(path)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    return model


def _run_train(args) -> int:
    from .data.bundle import load_bundle
    from .model.structure import DEFAULT_STRUCTURE, Structure
    from .model.causal_model import CausalModel
    from .exceptions import ConfigError

    bins = _parse_bins(args.bins)
    structure = DEFAULT_STRUCTURE
    if args.structure:
        try:
            with open(args.structure, encoding="utf-8") as f:
                text = f.read()
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigError(f"--structure {args.structure!r} cannot be read ({err}); expected "
                              "a text file with lines 'parent, parent -> child'.") from None
        structure = Structure.from_text(text)
    _writable(args.out)
    model = CausalModel(bins=bins, structure=structure, estimator=args.estimator,
                        equivalent_sample_size=args.ess, test_size=args.test_size,
                        random_state=args.seed)
    model._check_params()  # settings errors before the bundle is read
    model.fit(load_bundle(args.bundle))
    model.save(args.out)
    print(f"trained a CBN ({args.estimator}) on {model.cbn_.n_train_} rated samples of "
          f"{model.data_['name']!r}, {len(model.test_ids_)} held out; wrote {args.out}")
    return EXIT_OK


@_verb("train", "fit discretizer and CBN on a bundle; write the model JSON artifact")
def _add_train(p):
    p.add_argument("bundle", metavar="BUNDLE", help="bundle folder or .zip (with ratings)")
    p.add_argument("--out", required=True, metavar="MODEL.json", help="model file to write")
    p.add_argument("--bins", nargs="+", action="extend", metavar="VAR=K",
                   help="intervals per variable, e.g. robot_pos_change=10 human_pos_change=4")
    p.add_argument("--estimator", choices=("mle", "bdeu"), default="mle",
                   help="parameter estimation (default mle)")
    p.add_argument("--ess", type=float, default=10.0, metavar="X",
                   help="BDeu equivalent sample size (default 10)")
    p.add_argument("--test-size", type=int, default=120, metavar="N",
                   help="rated samples held out, stratified by participant (default 120)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    p.add_argument("--structure", metavar="FILE",
                   help="edge-list text file ('a, b -> c' lines); default: the paper's DAG (docs/method.md)")


def _run_predict(args) -> int:
    from .data.bundle import load_bundle
    from ._io import write_text_atomic as _write_text

    if args.out:
        _writable(args.out)
    model = _load_model_reporting_warnings(args.model)
    table = model.predict(load_bundle(args.bundle))
    text = table.to_csv(index=False, lineterminator="\n")
    if args.out:
        _write_text(args.out, text)
        print(f"wrote {len(table)} predictions to {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return EXIT_OK


@_verb("predict", "predict competence and intention for every sample of a bundle (CSV)")
def _add_predict(p):
    p.add_argument("model", metavar="MODEL.json", help="model written by train")
    p.add_argument("bundle", metavar="BUNDLE", help="bundle folder or .zip")
    p.add_argument("--out", metavar="FILE.csv", help="CSV file to write (default: stdout)")


# explain / render (counterfactuals; library code in causalnav/search/explain.py, behavior.py)

def _explain_args(args):
    """Model, bundle and the explanation of --sample (every setting checked first)."""
    from .data.bundle import load_bundle
    from .search.explain import explain_sample

    model = _load_model_reporting_warnings(args.model)
    bundle = load_bundle(args.bundle)
    explanation = explain_sample(model, bundle, args.sample, target=args.target,
                                 epsilon=args.epsilon, min_support=args.min_support,
                                 mode=args.mode)
    return model, bundle, explanation


_BUNDLE_OPTIONS = {"view": "--view", "follower": "--follower", "formats": "--formats",
                   "no_gif": "--no-gif", "gif_frames": "--gif-frames",
                   "renderer": "--renderer"}


def _check_bundle_out(args) -> None:
    """--bundle-out must name a writable .zip; the bundle options need --bundle-out."""
    import os

    from .exceptions import ConfigError

    if args.bundle_out is None:
        given = [flag for name, flag in _BUNDLE_OPTIONS.items()
                 if getattr(args, name) not in (None, False)]
        if given:
            raise ConfigError(f"{', '.join(given)}: only used with --bundle-out (the "
                              "explanation bundle); add --bundle-out FILE.zip or leave "
                              f"{'it' if len(given) == 1 else 'them'} out.")
        return
    ext = os.path.splitext(args.bundle_out)[1].lower()
    if ext != ".zip":
        raise ConfigError(f"--bundle-out {args.bundle_out!r}: unknown extension "
                          f"{ext or '(none)'}; the explanation bundle is a .zip "
                          "(e.g. --bundle-out explanation.zip).")
    if args.gif_frames is not None and args.gif_frames < 2:
        raise ConfigError(f"--gif-frames {args.gif_frames}: expected at least 2 frames.")
    _writable(args.bundle_out, "--bundle-out")


def _run_explain(args) -> int:
    from .export.report import explanation_json

    _check_bundle_out(args)
    from .export.report import BUNDLE_FIGURE_FORMATS

    model, bundle, explanation = _explain_args(args)
    if args.json:
        sys.stdout.write(explanation_json(explanation))
    else:
        result = explanation.result
        print(f"status    {result.status} (target {result.target}, epsilon "
              f"{result.epsilon:g}, min support {result.min_support}, {result.mode} mode)")
        print(explanation.text)
    if args.bundle_out is not None:
        import zipfile

        from .export.report import write_explanation_bundle

        formats = tuple(f for f in (args.formats or BUNDLE_FIGURE_FORMATS) if f != "none")
        path = write_explanation_bundle(
            model, bundle, explanation.sample_id, args.bundle_out, target=args.target,
            epsilon=args.epsilon, min_support=args.min_support, mode=args.mode,
            view=args.view or "world",
            follower=args.follower or "replay", include_gif=not args.no_gif,
            figure_formats=formats, gif_max_frames=args.gif_frames,
            renderer=args.renderer or "auto")
        with zipfile.ZipFile(path) as zf:
            n = len(zf.namelist())
        print(f"wrote {path}: explanation bundle of sample {explanation.sample_id}, {n} "
              f"files, {path.stat().st_size / 1e6:.1f} MB (see its README.md)", file=sys.stderr)
    return EXIT_OK


def _add_search_options(p):
    p.add_argument("model", metavar="MODEL.json", help="model written by train")
    p.add_argument("bundle", metavar="BUNDLE", help="bundle folder or .zip holding the sample")
    p.add_argument("--sample", required=True, metavar="ID", help="sample_id to explain")
    _add_thresholds(p)
    _add_mode_option(p)


def _add_thresholds(p):
    """--target, --epsilon, --min-support: the search settings (explain, render, evaluate)."""
    p.add_argument("--target", choices=("competence", "intention", "both"),
                   default="competence", help="outcome to raise (default competence)")
    p.add_argument("--epsilon", type=float, default=0.9, metavar="E",
                   help="success threshold, P > E, 0 < E < 1 (default 0.9, the paper's)")
    p.add_argument("--min-support", type=int, default=5, metavar="M",
                   help="consider states seen more than M times in training (default 5)")


def _add_mode_option(p):
    from .vocabulary import MODES

    p.add_argument("--mode", choices=MODES, default=MODES[0],
                   help="realisable (default): search the behaviours the robot controls and "
                        "judge the state its trajectory lands in; paper: the paper's Alg. 2 "
                        "over every parent (docs/counterfactuals.md)")


@_verb("explain", "search the counterfactual of one sample and explain it")
def _add_explain(p):
    _add_search_options(p)
    p.add_argument("--json", action="store_true",
                   help="print the JSON object (keys in docs/counterfactuals.md) instead of "
                        "text")
    g = p.add_argument_group("explanation bundle (a reproducible .zip; docs/export.md)")
    g.add_argument("--bundle-out", metavar="FILE.zip",
                   help="also write the explanation bundle: explain.json, the model (JSON, "
                        "BIF, XMLBIF as .bifxml), figures, the animation, counterfactual.csv, "
                        "README.md")
    g.add_argument("--view", choices=("world", "robot"), default=None,
                   help="the bundle's animation: world frame (default) or robot-centred")
    g.add_argument("--follower", choices=("replay", "resimulate"), default=None,
                   help="follower in the counterfactual: replay (default, the paper) or "
                        "re-simulate (simulated bundles only)")
    g.add_argument("--formats", nargs="+", choices=("png", "svg", "pdf", "html", "none"),
                   metavar="FMT", help="figure formats in the bundle, any of png svg pdf "
                                       "html (default png), or none")
    g.add_argument("--no-gif", action="store_true",
                   help="leave out animation.gif")
    g.add_argument("--gif-frames", type=int, metavar="N",
                   help="at most N evenly spaced GIF frames (default: every frame)")
    g.add_argument("--renderer", choices=("auto", "pillow", "kaleido"), default=None,
                   help="who draws the PNG figures: auto (default: Pillow, no browser, "
                        "Chromium for a figure Pillow does not draw), pillow, or kaleido "
                        "(Chromium)")


# evaluate / study (paper Tbl. 2 and user study; library code in causalnav/evaluation/)

def _run_evaluate(args) -> int:
    if args.protocol == "counterfactuals" or args.model is not None:
        return _run_cf_quality(args)
    import contextlib

    from .data.bundle import load_bundle
    from .exceptions import ConfigError
    from .evaluation.cv import dask_backend
    from .evaluation.protocol import evaluate

    _writable(args.out)
    for option in ("markdown", "csv", "surface"):
        if getattr(args, option):
            _writable(getattr(args, option), f"--{option}")
    bins = _parse_bins(args.bins)
    if bins and args.protocol != "lopo":
        raise ConfigError(f"--bins fixes Λ, but protocol {args.protocol!r} selects it; use "
                          "--bins with --protocol lopo only.")
    if args.surface and args.protocol == "lopo":
        raise ConfigError("--surface writes the Λ search's validation surface, which only "
                          "--protocol paper or nested computes")
    if args.scheduler is not None and args.backend != "dask":
        raise ConfigError(f"--scheduler {args.scheduler} needs --backend dask")
    bundle = load_bundle(args.bundle)
    kwargs = {"bins": bins} if args.protocol == "lopo" else {"grid": args.grid}
    jobs = args.jobs
    backend = contextlib.nullcontext()
    if args.backend == "dask":
        # every worker of the cluster unless --jobs says otherwise
        jobs = -1 if args.jobs == 1 else args.jobs
        backend = dask_backend(args.scheduler or "local",
                               n_workers=2 if args.jobs in (1, -1) else max(1, args.jobs))
    with backend:
        result = evaluate(bundle, protocol=args.protocol,
                          baseline=None if args.baseline == "none" else args.baseline,
                          estimator=args.estimator, random_state=args.seed, n_jobs=jobs,
                          zero_division=args.zero_division, progress=sys.stderr.isatty(),
                          **kwargs)
    result.to_json(args.out)
    if args.surface:
        result.selection.table().to_csv(args.surface, index=False, float_format="%.6f")
    if args.markdown:
        from ._io import write_text_atomic

        write_text_atomic(args.markdown, result.to_markdown() + "\n")
    if args.csv:
        result.to_csv(args.csv)
    print(result.to_markdown())
    print(f"wrote {args.out} ({result.protocol}, {len(result.participants)} participants, "
          f"{result.timing['total']:.1f} s)", file=sys.stderr)
    return EXIT_OK


@_verb("evaluate", "cross-validate the CBN (LOPO, paper's Λ protocol) against a RF baseline")
def _add_evaluate(p):
    p.add_argument("bundle", metavar="BUNDLE", help="bundle folder or .zip (rated samples)")
    p.add_argument("--protocol", choices=("lopo", "paper", "nested", "counterfactuals"),
                   default="lopo",
                   help="lopo: fixed Λ; paper: select Λ on all (test, validation) splits, "
                        "then LOPO; nested: select Λ per outer fold; counterfactuals: the "
                        "counterfactual quality report of --model (default lopo)")
    p.add_argument("--baseline", choices=("rf", "none"), default="rf",
                   help="Random-Forest baseline on the same folds (default rf)")
    p.add_argument("--grid", choices=("quick", "paper", "paper-human4"), default="paper",
                   help="Λ grid of paper/nested: paper = Λ of every variable, 21,175 "
                        "configurations (human_pos_change 2-8); paper-human4 = the same with "
                        "human_pos_change fixed at 4 (3,025); quick = 32 (default paper)")
    p.add_argument("--bins", nargs="+", metavar="VAR=K", help="Λ per variable (lopo only)")
    p.add_argument("--estimator", choices=("mle", "bdeu"), default="mle",
                   help="CPD estimator (default mle)")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="parallel workers (joblib; -1 = every core; default 1); with "
                        "--backend dask: workers of a local cluster (default 2)")
    p.add_argument("--backend", choices=("loky", "dask"), default="loky",
                   help="where parallel work runs: loky = local processes (default), dask = "
                        "a Dask cluster (pip install '.[dask]')")
    p.add_argument("--scheduler", metavar="ADDRESS|local",
                   help="with --backend dask: a running scheduler's address (e.g. "
                        "tcp://10.0.0.5:8786) or local (a LocalCluster here; the default)")
    p.add_argument("--zero-division", choices=("zero", "exclude"), default="zero",
                   help="a metric with a zero denominator scores 0 (scikit-learn's "
                        "zero_division=0; default) or is left out of the means (exclude); "
                        "the report gives both")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="k-means and forest seed (default 0)")
    p.add_argument("--out", required=True, metavar="REPORT.json", help="report to write")
    p.add_argument("--markdown", metavar="FILE.md", help="also write the Tbl. 2 Markdown")
    p.add_argument("--csv", metavar="FILE.csv", help="also write the Tbl. 2 CSV")
    p.add_argument("--surface", metavar="FILE.csv",
                   help="paper/nested: also write the validation surface, one row per Λ "
                        "configuration (mean validation F1 per target and the criterion)")
    _add_cf_quality(p)


# evaluate --protocol counterfactuals (library code in causalnav/evaluation/cf_quality.py)

def _run_cf_quality(args) -> int:
    from .data.bundle import load_bundle
    from .evaluation.cf_quality import counterfactual_quality, report_markdown_path
    from .exceptions import ConfigError

    if args.protocol != "counterfactuals":
        raise ConfigError(f"--model is used by --protocol counterfactuals only, not "
                          f"{args.protocol!r}; add --protocol counterfactuals or leave --model "
                          "out.")
    if args.model is None:
        raise ConfigError("--protocol counterfactuals judges a trained model's "
                          "counterfactuals: add --model MODEL.json (written by `python -m "
                          "causalnav train BUNDLE --out MODEL.json` on the same bundle).")
    given = [flag for flag, v in (("--bins", args.bins), ("--csv", args.csv)) if v]
    if given:
        raise ConfigError(f"{', '.join(given)}: not used by --protocol counterfactuals; "
                          "leave them out.")
    _writable(args.out)
    markdown = args.markdown or report_markdown_path(args.out)
    _writable(markdown, "--markdown")
    model = _load_model_reporting_warnings(args.model)
    bundle = load_bundle(args.bundle)
    report = counterfactual_quality(model, bundle, target=args.target, epsilon=args.epsilon,
                                    min_support=args.min_support,
                                    anchors=() if "none" in args.anchors else args.anchors,
                                    random_state=args.seed, progress=sys.stderr.isatty())
    report.to_json(args.out)
    from ._io import write_text_atomic

    text = report.to_markdown()
    write_text_atomic(markdown, text + "\n")
    print(text)
    print(f"wrote {args.out} and {markdown} ({len(report.sample_ids)} samples, "
          f"{report.seconds:.1f} s)", file=sys.stderr)
    return EXIT_OK


def _add_cf_quality(p):
    from .evaluation.cf_quality import ANCHORS

    g = p.add_argument_group("--protocol counterfactuals (docs/counterfactual-quality.md)")
    g.add_argument("--model", metavar="MODEL.json",
                   help="the trained model whose counterfactuals are judged (required)")
    _add_thresholds(g)
    g.add_argument("--anchors", nargs="+", choices=(*ANCHORS, "none"), default=list(ANCHORS),
                   metavar="NAME", help=f"anchors beside both modes: {' '.join(ANCHORS)} "
                                        "(default all; DiCE needs dice-ml) or none")


def _run_study(args) -> int:
    from .data.bundle import load_bundle
    from .evaluation.study import run_study

    _writable(args.out)
    model = _load_model_reporting_warnings(args.model)
    bundle = load_bundle(args.bundle)
    result = run_study(model, bundle, n_scenarios=args.scenarios, n_raters=args.raters,
                       epsilon=args.epsilon, min_support=args.min_support,
                       follower=args.follower, random_effects=args.random_effects,
                       random_state=args.seed, mode=args.mode,
                       progress=sys.stderr.isatty())
    result.to_json(args.out)
    print(result.to_markdown())
    print(f"wrote {args.out} ({result.seconds:.1f} s)", file=sys.stderr)
    return EXIT_OK


@_verb("study", "simulated user study of counterfactual behaviour (simulated bundles only)")
def _add_study(p):
    p.add_argument("model", metavar="MODEL.json", help="model written by train (held-out set)")
    p.add_argument("bundle", metavar="BUNDLE",
                   help="the simulated bundle the model was trained on (has the hidden rater)")
    p.add_argument("--out", required=True, metavar="STUDY.json", help="results to write")
    p.add_argument("--scenarios", type=int, default=10, metavar="N",
                   help="scenarios per phase (default 10, the paper's)")
    p.add_argument("--raters", type=int, default=40, metavar="N",
                   help="new simulated raters per phase (default 40, the paper's)")
    p.add_argument("--epsilon", type=float, default=0.9, metavar="E",
                   help="search success threshold (default 0.9)")
    p.add_argument("--min-support", type=int, default=5, metavar="M",
                   help="search support threshold (default 5)")
    p.add_argument("--follower", choices=("replay", "resimulate"), default="replay",
                   help="follower in the counterfactual: replayed (paper) or re-simulated")
    _add_mode_option(p)
    p.add_argument("--random-effects", choices=("crossed", "nested"), default="crossed",
                   help="mixed-model random effects (default crossed; nested = the paper's "
                        "wording)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")


def _write_dot(model, path: str):
    from ._io import write_text_atomic
    from .figures.dag import dag_dot

    return write_text_atomic(path, dag_dot(model.structure_))


#: --out extensions -> --format of `export` (XMLBIF: pyAgrum opens only .bifxml)
_EXPORT_EXTENSIONS = {".bif": "bif", ".bifxml": "xmlbif", ".xmlbif": "xmlbif", ".xml": "xmlbif",
                      ".json": "json", ".dot": "dot", ".gv": "dot"}
_EXPORT_DEFAULT_EXT = {"bif": ".bif", "xmlbif": ".bifxml", "dot": ".dot"}


def _export_target(args) -> tuple[str, str]:
    """(format, output path) of `export`: either may follow from the other."""
    import os

    from .exceptions import ConfigError

    ext = os.path.splitext(args.out)[1].lower() if args.out else ""
    fmt = args.format
    if fmt is None:
        if not args.out:
            raise ConfigError("export needs --format (bif, xmlbif, json or dot) or an --out "
                              "file whose extension says it (.bif, .bifxml, .json, .dot).")
        fmt = _EXPORT_EXTENSIONS.get(ext)
        if fmt is None:
            raise ConfigError(f"--out {args.out!r}: cannot tell the format from the extension "
                              f"{ext or '(none)'}; expected one of "
                              f"{', '.join(_EXPORT_EXTENSIONS)}, or pass --format.")
    elif args.out and ext in _EXPORT_EXTENSIONS and _EXPORT_EXTENSIONS[ext] != fmt:
        raise ConfigError(f"--format {fmt} does not match --out {args.out!r} (a "
                          f"{_EXPORT_EXTENSIONS[ext]} extension); change one of them.")
    out = args.out
    if not out:
        if fmt == "json":
            raise ConfigError("--format json needs --out FILE.json (the default would be the "
                              "model file itself).")
        stem = args.model[:-len(".json")] if args.model.lower().endswith(".json") else args.model
        out = stem + _EXPORT_DEFAULT_EXT[fmt]
    return fmt, out


def _run_export(args) -> int:
    fmt, out = _export_target(args)
    _writable(out)
    model = _load_model_reporting_warnings(args.model)
    write = {"json": model.save, "bif": model.to_bif, "xmlbif": model.to_xmlbif,
             "dot": lambda path: _write_dot(model, path)}[fmt]
    write(out)
    print(f"wrote {fmt} to {out}", file=sys.stderr)
    return EXIT_OK


@_verb("export", "write a trained model as BIF, XMLBIF, the JSON artifact or a DOT graph")
def _add_export(p):
    p.add_argument("model", metavar="MODEL.json", help="model written by train")
    p.add_argument("--format", choices=("bif", "xmlbif", "json", "dot"),
                   help="bif (GeNIe, Hugin, Netica, pyAgrum, pgmpy, bnlearn), xmlbif (pgmpy, "
                        "pyAgrum, Weka), json (the artifact) or dot (the DAG for Graphviz: "
                        "dot -Tpdf); default: from the extension of --out")
    p.add_argument("--out", metavar="FILE",
                   help="file to write (.bif, .bifxml or .xmlbif, .json, .dot); default: the "
                        "model's path with .bif / .bifxml / .dot (docs/export.md)")


_RENDER_FORMATS = ("html", "gif", "mp4", "png", "svg", "pdf")


def _run_render(args) -> int:
    import os

    from .search.synthesis import synthesize
    from .exceptions import ConfigError

    ext = os.path.splitext(args.out)[1].lower().lstrip(".")
    if ext not in _RENDER_FORMATS:
        raise ConfigError(f"--out {args.out!r}: unknown extension {('.' + ext) if ext else '(none)'}"
                          f"; expected one of {', '.join('.' + f for f in _RENDER_FORMATS)} "
                          "(.html/.gif/.mp4 animate, .png/.svg/.pdf show one frame).")
    animated = ext in ("html", "gif", "mp4")
    for flag, value, allowed in (("--frame", args.frame, ("png", "svg", "pdf")),
                                 ("--fps", args.fps, ("gif", "mp4")),
                                 ("--max-frames", args.max_frames, ("gif", "mp4"))):
        if value is not None and ext not in allowed:
            raise ConfigError(f"{flag} {value} applies to {'/'.join('.' + a for a in allowed)} "
                              f"only, not .{ext}; leave it out or change --out.")
    for flag, value in (("--width", args.width), ("--height", args.height),
                        ("--fps", args.fps)):
        if value is not None and not value > 0:
            raise ConfigError(f"{flag} {value}: expected a positive number.")
    if ext == "mp4":
        from .export.animation import check_mp4

        check_mp4()  # before the work: no ffmpeg, no MP4
    _writable(args.out)
    model, bundle, explanation = _explain_args(args)
    if explanation.status != "solved":
        why = explanation.words[2] if len(explanation.words) > 2 else explanation.status
        raise ConfigError(f"sample {explanation.sample_id!r} has no counterfactual to render "
                          f"(status {explanation.status}): {why} Run 'explain' for the "
                          "details.")
    cf = synthesize(model, bundle, explanation.sample_id, explanation, follower=args.follower)
    from .export.animation import animation_frames, write_animation
    from .export.render import write_figure
    from .figures.topdown import topdown_animation

    fig = topdown_animation(cf, view=args.view, layout=args.layout)
    n = len(fig.frames)
    if animated:
        write_animation(fig, args.out, fps=args.fps, width=args.width, height=args.height,
                        max_frames=args.max_frames)
        kept = n if ext == "html" else min(n, args.max_frames or n)  # evenly spaced, distinct
        shown = f"{kept} frames" + (f" of {n}" if kept != n else "")
    else:
        k = n - 1 if args.frame is None else args.frame
        if not -n <= k < n:
            raise ConfigError(f"--frame {args.frame}: the animation has frames 0..{n - 1}; "
                              "pick one of those (default: the last).")
        write_figure(animation_frames(fig)[k], args.out, width=args.width, height=args.height)
        shown = f"frame {k % n} of {n}"
    for note in cf.notes:
        print(f"note: {note}", file=sys.stderr)
    print(f"wrote {args.out}: sample {cf.sample_id}, {args.view} view, {shown}", file=sys.stderr)
    return EXIT_OK


@_verb("render", "animate one sample's original vs counterfactual robot behaviour")
def _add_render(p):
    _add_search_options(p)
    p.add_argument("--out", required=True, metavar="FILE",
                   help="file to write: .html, .gif or .mp4 (animation); .png, .svg or .pdf "
                        "(one frame)")
    p.add_argument("--view", choices=("world", "robot"), default="world",
                   help="world frame, or robot-centred facing up as in the paper's videos")
    p.add_argument("--layout", choices=("side_by_side", "overlay"), default="side_by_side",
                   help="two panels with a shared scale, or both robots in one (default "
                        "side_by_side)")
    p.add_argument("--follower", choices=("replay", "resimulate"), default="replay",
                   help="replay the recorded follower (the paper) or re-simulate it "
                        "(simulated bundles only)")
    p.add_argument("--frame", type=int, default=None, metavar="K",
                   help="for .png/.svg/.pdf: the frame to show (default: the last)")
    p.add_argument("--fps", type=float, default=None, metavar="F",
                   help="for .gif/.mp4: frames per second (default: the bundle's frame rate; "
                        "GIF at most 50)")
    p.add_argument("--max-frames", type=int, default=None, metavar="N",
                   help="for .gif/.mp4: at most N evenly spaced frames, same playing time "
                        "(default: every frame)")
    p.add_argument("--width", type=int, default=None, metavar="PX",
                   help="image or frame width in pixels (default: the figure's, 1100 side by "
                        "side)")
    p.add_argument("--height", type=int, default=None, metavar="PX",
                   help="image or frame height in pixels (default: the figure's)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m causalnav",
                     description="Causal Bayesian Networks that explain and improve a "
                                 "social-navigation robot's perceived competence.")
    from ._version import __version__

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
