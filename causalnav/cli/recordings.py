"""The ``import`` verb: ROS bags and tracker tables into bundles (causalnav/data/recordings/,
docs/recordings.md).

``import bag BAG... --ratings R.csv --mapping M.yaml --out BUNDLE``, ``import bag BAG --list``
and ``import table FILE --mapping M.yaml --ratings R.csv --out BUNDLE``.
"""

from __future__ import annotations

from ..vocabulary import RECORDING_SOURCES, TABLE_FORMATS
from ._common import EXIT_OK, add_parallel_options, parallel, verb


def _check_out(args) -> None:
    import os

    from ..exceptions import ConfigError

    out = os.path.abspath(args.out)
    if os.path.exists(out) and (not os.path.isdir(out) or os.listdir(out)) and not args.force:
        raise ConfigError(
            f"--out {args.out!r} exists and is not an empty folder; choose a "
            "new folder, or pass --force to replace the bundle in it."
        )
    parent = os.path.dirname(out)
    if not os.path.isdir(parent) or not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(
            f"--out {args.out!r} cannot be written: folder {parent!r} does not "
            "exist or is not writable; create it or choose another folder."
        )


def _need(args, *options: str) -> None:
    from ..exceptions import ConfigError

    missing = [o for o in options if getattr(args, o.strip("-").replace("-", "_")) is None]
    if missing:
        raise ConfigError(
            f"import {args.source}: {' and '.join(missing)} "
            f"{'is' if len(missing) == 1 else 'are'} required (or --list to "
            f"see a bag's topics); see docs/recordings.md."
        )


def _run_import(args) -> int:
    from ..data.recordings import import_bags, import_table, list_topics
    from ..exceptions import ConfigError

    if args.list:
        if args.source != "bag":
            raise ConfigError("--list works on bags: import bag BAG --list.")
        for i, path in enumerate(args.files):
            print(("\n" if i else "") + str(list_topics(path)))
        return EXIT_OK
    _need(args, "--ratings", "--mapping", "--out")
    jobs, backend = parallel(args)
    _check_out(args)
    if args.source == "bag":
        with backend:
            bundle = import_bags(
                args.files,
                args.ratings,
                args.mapping,
                args.out,
                table_format=args.table_format,
                overwrite=args.force,
                n_jobs=jobs,
            )
    else:
        if len(args.files) != 1:
            raise ConfigError(f"import table takes one table; got {len(args.files)}.")
        bundle = import_table(
            args.files[0],
            args.ratings,
            args.mapping,
            args.out,
            table_format=args.table_format,
            overwrite=args.force,
        )
    print(bundle.summary())
    print(
        f"wrote {args.out}: {len(bundle.sample_ids)} windows from "
        f"{len(args.files)} {'bag' if args.source == 'bag' else 'table'}"
        f"{'s' if len(args.files) > 1 else ''}."
    )
    return EXIT_OK


@verb("import", "import rated windows from ROS bags or a tracker table into a bundle", _run_import)
def _add_import(p):
    p.add_argument(
        "source",
        choices=RECORDING_SOURCES,
        help="bag: ROS 1 .bag, ROS 2 bag folders or .db3/.mcap files; table: a "
        "CSV/Parquet long table t, id, x, y[, theta]",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="the recordings (one run each)")
    p.add_argument(
        "--list",
        action="store_true",
        help="print every topic (type, count, rate, time span) and a suggested mapping, and stop",
    )
    p.add_argument("--ratings", metavar="R.csv", help="the ratings sheet, one row per window")
    p.add_argument(
        "--mapping",
        metavar="M.yaml",
        help="where each bundle column comes from (docs/recordings.md)",
    )
    p.add_argument("--out", metavar="BUNDLE", help="bundle folder to create (new or empty)")
    p.add_argument(
        "--table-format",
        choices=TABLE_FORMATS,
        default=TABLE_FORMATS[0],
        help=f"episodes table format (default {TABLE_FORMATS[0]})",
    )
    add_parallel_options(p, "read bags in N processes (joblib; -1 = every core; default 1)")
    p.add_argument("--force", action="store_true", help="replace the bundle already in --out")
