"""The model verbs: ``train``, ``predict`` and ``export`` (causalnav/model/)."""

from __future__ import annotations

import sys

from ..vocabulary import ESTIMATORS, MODEL_FORMATS
from ._common import (
    EXIT_OK,
    load_model_reporting_warnings,
    parse_bins,
    read_structure,
    structure_text,
    verb,
    writable,
)


def _run_train(args) -> int:
    from ..data.bundle import load_bundle
    from ..model.causal_model import CausalModel

    bins = parse_bins(args.bins)
    structure_text(args.structure)  # an unreadable file before the bundle is read
    writable(args.out)
    model = CausalModel(
        bins=bins,
        estimator=args.estimator,
        equivalent_sample_size=args.ess,
        test_size=args.test_size,
        random_state=args.seed,
    )
    model.check_params()  # settings errors before the bundle is read
    bundle = load_bundle(args.bundle)
    # the structure's nodes may be any rating the bundle declares
    model.structure = read_structure(
        args.structure, [r.name for r in bundle.declared_ratings], args.outcomes
    )
    model.fit(bundle)
    model.save(args.out)
    print(
        f"trained a CBN ({args.estimator}) of {', '.join(model.outcomes_)} on "
        f"{model.cbn_.n_train_} rated samples of {model.data_['name']!r}, "
        f"{len(model.test_ids_)} held out; wrote {args.out}"
    )
    return EXIT_OK


@verb("train", "fit discretizer and CBN on a bundle; write the model JSON artifact", _run_train)
def _add_train(p):
    p.add_argument("bundle", metavar="BUNDLE", help="bundle folder or .zip (with ratings)")
    p.add_argument("--out", required=True, metavar="MODEL.json", help="model file to write")
    p.add_argument(
        "--bins",
        nargs="+",
        action="extend",
        metavar="VAR=K",
        help="intervals per variable, e.g. robot_pos_change=10 human_pos_change=4",
    )
    p.add_argument(
        "--estimator",
        choices=ESTIMATORS,
        default=ESTIMATORS[0],
        help=f"parameter estimation (default {ESTIMATORS[0]})",
    )
    p.add_argument(
        "--ess",
        type=float,
        default=10.0,
        metavar="X",
        help="BDeu equivalent sample size (default 10)",
    )
    p.add_argument(
        "--test-size",
        type=int,
        default=120,
        metavar="N",
        help="rated samples held out, stratified by participant (default 120)",
    )
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    p.add_argument(
        "--structure",
        metavar="FILE",
        help="edge-list text file ('a, b -> c' lines) whose nodes are the Tbl. 1 "
        "variables and the bundle's declared ratings; default: the paper's "
        "DAG (docs/method.md)",
    )
    p.add_argument(
        "--outcomes",
        nargs="+",
        metavar="RATING",
        help="ratings to model, each declared by the bundle, competence and "
        "intention among them (default: competence intention, and any other "
        "rating the --structure file names), e.g. competence intention "
        "surprise",
    )


#: Files and folders that are ROS bags (ROS 1 .bag; ROS 2 .db3 / .mcap or a folder with
#: metadata.yaml), read through causalnav.data.recordings with --mapping.
_BAG_SUFFIXES = (".bag", ".db3", ".mcap")


def timeline_run(source: str, mapping: str | None = None):
    """What ``--timeline SOURCE [--mapping M.yaml]`` names, as the input of
    :func:`~causalnav.model.timeline.predict_timeline`: a bundle (each sample a run), or a
    ROS bag read with its mapping into one run table (``read_run``, the continuous stretch
    where robot, human and goal are known: ``complete_run``; docs/recordings.md).
    """
    import os

    from ..data.bundle import load_bundle
    from ..exceptions import ConfigError

    is_bag = source.lower().endswith(_BAG_SUFFIXES) or (
        os.path.isdir(source) and os.path.isfile(os.path.join(source, "metadata.yaml"))
    )
    if is_bag:
        if not mapping:
            raise ConfigError(
                f"--timeline {source!r} is a ROS bag: it needs --mapping "
                "MAPPING.yaml (which topics are the robot, the human and the "
                "goal; 'import bag BAG --list' suggests one, "
                "docs/recordings.md)."
            )
        from ..data.recordings import read_run

        return read_run(source, mapping)
    if mapping:
        raise ConfigError(
            f"--mapping {mapping!r} is only for ROS bags; --timeline "
            f"{source!r} is read as a bundle. Drop --mapping."
        )
    return load_bundle(source)


def _predict_table(args):
    """The CSV table of ``predict``: per sample, or per window with --timeline."""
    from ..data.bundle import load_bundle
    from ..exceptions import ConfigError
    from ..model.timeline import predict_timeline

    if (args.bundle is None) == (args.timeline is None):
        raise ConfigError(
            "predict takes a BUNDLE (one row per sample) or --timeline BUNDLE "
            "(one row per sliding window), not both and not neither."
        )
    if args.timeline is None:
        if args.step is not None or args.mapping is not None:
            raise ConfigError(
                "--step and --mapping go with --timeline; drop them or add --timeline BUNDLE."
            )
        return load_model_reporting_warnings(args.model).predict(load_bundle(args.bundle))
    model = load_model_reporting_warnings(args.model)
    run = timeline_run(args.timeline, args.mapping)
    step = 1.0 if args.step is None else args.step
    if "bag" not in getattr(run, "attrs", {}):  # a bundle: each sample is a run
        return predict_timeline(model, run, step=step).to_frame()
    from ..model.timeline import timeline_of_stretches

    return timeline_of_stretches(model, run, step=step)


def _run_predict(args) -> int:
    from .._io import write_text_atomic as _write_text

    if args.out:
        writable(args.out)
    table = _predict_table(args)
    text = table.to_csv(index=False, lineterminator="\n")
    if args.out:
        _write_text(args.out, text)
        what = "window predictions" if args.timeline else "predictions"
        print(f"wrote {len(table)} {what} to {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return EXIT_OK


@verb(
    "predict",
    "predict competence and intention for every sample of a bundle, or for "
    "sliding windows over whole runs (--timeline); CSV",
    _run_predict,
)
def _add_predict(p):
    p.add_argument("model", metavar="MODEL.json", help="model written by train")
    p.add_argument(
        "bundle", metavar="BUNDLE", nargs="?", help="bundle folder or .zip: one row per sample"
    )
    p.add_argument(
        "--timeline",
        metavar="BUNDLE|BAG",
        help="instead: every sample of this bundle, or the whole ROS bag (with "
        "--mapping), as a run cut into sliding windows of the model's "
        "length; one row per window (docs/timeline.md)",
    )
    p.add_argument(
        "--step",
        type=float,
        metavar="S",
        help="with --timeline: seconds between window starts (default 1)",
    )
    p.add_argument(
        "--mapping",
        metavar="MAPPING.yaml",
        help="with --timeline BAG: which topics hold the robot, the human and the "
        "goal (docs/recordings.md)",
    )
    p.add_argument("--out", metavar="FILE.csv", help="CSV file to write (default: stdout)")


def _write_dot(model, path: str):
    from .._io import write_text_atomic
    from ..figures.dag import dag_dot

    return write_text_atomic(path, dag_dot(model.structure_))


#: --out extensions -> --format of `export` (XMLBIF: pyAgrum opens only .bifxml)
_EXPORT_EXTENSIONS = {
    ".bif": "bif",
    ".bifxml": "xmlbif",
    ".xmlbif": "xmlbif",
    ".xml": "xmlbif",
    ".json": "json",
    ".dot": "dot",
    ".gv": "dot",
}
_EXPORT_DEFAULT_EXT = {"bif": ".bif", "xmlbif": ".bifxml", "dot": ".dot"}


def _export_target(args) -> tuple[str, str]:
    """(format, output path) of `export`: either may follow from the other."""
    import os

    from ..exceptions import ConfigError

    ext = os.path.splitext(args.out)[1].lower() if args.out else ""
    fmt = args.format
    if fmt is None:
        if not args.out:
            raise ConfigError(
                "export needs --format (bif, xmlbif, json or dot) or an --out "
                "file whose extension says it (.bif, .bifxml, .json, .dot)."
            )
        fmt = _EXPORT_EXTENSIONS.get(ext)
        if fmt is None:
            raise ConfigError(
                f"--out {args.out!r}: cannot tell the format from the extension "
                f"{ext or '(none)'}; expected one of "
                f"{', '.join(_EXPORT_EXTENSIONS)}, or pass --format."
            )
    elif args.out and ext in _EXPORT_EXTENSIONS and _EXPORT_EXTENSIONS[ext] != fmt:
        raise ConfigError(
            f"--format {fmt} does not match --out {args.out!r} (a "
            f"{_EXPORT_EXTENSIONS[ext]} extension); change one of them."
        )
    out = args.out
    if not out:
        if fmt == "json":
            raise ConfigError(
                "--format json needs --out FILE.json (the default would be the model file itself)."
            )
        stem = args.model[: -len(".json")] if args.model.lower().endswith(".json") else args.model
        out = stem + _EXPORT_DEFAULT_EXT[fmt]
    return fmt, out


def _run_export(args) -> int:
    fmt, out = _export_target(args)
    writable(out)
    model = load_model_reporting_warnings(args.model)
    write = {
        "json": model.save,
        "bif": model.to_bif,
        "xmlbif": model.to_xmlbif,
        "dot": lambda path: _write_dot(model, path),
    }[fmt]
    write(out)
    print(f"wrote {fmt} to {out}", file=sys.stderr)
    return EXIT_OK


@verb(
    "export", "write a trained model as BIF, XMLBIF, the JSON artifact or a DOT graph", _run_export
)
def _add_export(p):
    p.add_argument("model", metavar="MODEL.json", help="model written by train")
    p.add_argument(
        "--format",
        choices=MODEL_FORMATS,
        help="bif (GeNIe, Hugin, Netica, pyAgrum, pgmpy, bnlearn), xmlbif (pgmpy, "
        "pyAgrum, Weka), json (the artifact) or dot (the DAG for Graphviz: "
        "dot -Tpdf); default: from the extension of --out",
    )
    p.add_argument(
        "--out",
        metavar="FILE",
        help="file to write (.bif, .bifxml or .xmlbif, .json, .dot); default: the "
        "model's path with .bif / .bifxml / .dot (docs/export.md)",
    )
