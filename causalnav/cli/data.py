"""The data verbs: ``simulate`` (causalnav/data/simulate/) and ``validate`` (the bundle
boundary, causalnav/data/bundle.py)."""

from __future__ import annotations

import sys

from ._common import EXIT_OK, verb


def _run_simulate(args) -> int:
    import os
    import time

    from ..data.bundle import write_bundle
    from ..data.simulate.simulator import simulate_bundle
    from ..exceptions import ConfigError

    out = os.path.abspath(args.out)
    if os.path.exists(out) and not os.path.isdir(out):
        raise ConfigError(
            f"--out {args.out!r} exists and is not a folder; choose a new or empty folder."
        )
    if os.path.isdir(out) and os.listdir(out) and not args.force:
        raise ConfigError(
            f"--out {args.out!r} is not empty; choose a new or empty folder, "
            "or pass --force to replace the bundle in it."
        )
    parent = os.path.dirname(out)
    try:  # fail before the simulation, not after it
        os.makedirs(parent, exist_ok=True)
    except OSError as err:
        raise ConfigError(
            f"--out {args.out!r} cannot be created ({err.strerror or err}); choose another folder."
        ) from None
    if not os.access(out if os.path.isdir(out) else parent, os.W_OK | os.X_OK):
        raise ConfigError(
            f"--out {args.out!r} cannot be written (no write permission in "
            f"{parent!r}); choose another folder."
        )
    start = time.perf_counter()  # simulate_bundle checks the sizes and the seed first
    bundle = simulate_bundle(
        args.participants,
        args.samples_per_participant,
        random_state=args.seed,
        progress=sys.stderr.isatty(),
    )
    try:
        path = write_bundle(bundle, out, overwrite=args.force)
    except OSError as err:
        raise ConfigError(
            f"cannot write the bundle to {args.out!r}: {err.strerror or err}."
        ) from None
    per = bundle.episodes.groupby("sample_id", sort=False)[["competence", "intention"]].first()
    high = (per >= bundle.meta.high_threshold).mean() * 100
    print(
        f"wrote {path}: {len(per)} simulated samples ({args.participants} participants x "
        f"{args.samples_per_participant}), {len(bundle.maps)} scenes, seed {args.seed}; "
        f"high competence {high['competence']:.1f} %, high intention "
        f"{high['intention']:.1f} %; {time.perf_counter() - start:.1f} s"
    )
    return EXIT_OK


@verb(
    "simulate",
    "generate a simulated Robot-Following dataset bundle (hidden-rater ratings)",
    _run_simulate,
)
def _add_simulate(p):
    p.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="bundle folder to create (new or empty; see --force)",
    )
    p.add_argument(
        "--participants",
        type=int,
        default=60,
        metavar="N",
        help="simulated participants (default 60)",
    )
    p.add_argument(
        "--samples-per-participant",
        type=int,
        default=50,
        metavar="N",
        help="rated 8-s windows per participant (default 50)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="S",
        help="random seed; the same seed gives identical files (default 0)",
    )
    p.add_argument("--force", action="store_true", help="replace the bundle already in --out")


def _run_validate(args) -> int:
    from ..data.bundle import load_bundle

    bundle = load_bundle(args.bundle)  # BundleError -> main() prints every problem, exit 2
    print(bundle.summary())
    print(f"OK: {args.bundle} is a valid bundle.")
    return EXIT_OK


@verb("validate", "check a dataset bundle and print a summary", _run_validate)
def _add_validate(p):
    p.add_argument(
        "bundle", metavar="BUNDLE", help="bundle folder or .zip (see docs/bundle-format.md)"
    )
