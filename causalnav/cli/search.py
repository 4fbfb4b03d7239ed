"""The counterfactual verbs: ``explain`` (and its explanation bundle) and ``render``
(causalnav/search/, causalnav/export/)."""

from __future__ import annotations

import sys

from ..vocabulary import ANIMATION_FORMATS, FIGURE_FORMATS, FOLLOWER_MODES, LAYOUTS, VIEWS
from ._common import EXIT_OK, add_search_options, explain_args, verb, writable

_BUNDLE_OPTIONS = {
    "view": "--view",
    "follower": "--follower",
    "formats": "--formats",
    "no_gif": "--no-gif",
    "gif_frames": "--gif-frames",
}


def _check_bundle_out(args) -> None:
    """--bundle-out must name a writable .zip; the bundle options need --bundle-out."""
    import os

    from ..exceptions import ConfigError

    if args.bundle_out is None:
        given = [
            flag
            for name, flag in _BUNDLE_OPTIONS.items()
            if getattr(args, name) not in (None, False)
        ]
        if given:
            raise ConfigError(
                f"{', '.join(given)}: only used with --bundle-out (the "
                "explanation bundle); add --bundle-out FILE.zip or leave "
                f"{'it' if len(given) == 1 else 'them'} out."
            )
        return
    ext = os.path.splitext(args.bundle_out)[1].lower()
    if ext != ".zip":
        raise ConfigError(
            f"--bundle-out {args.bundle_out!r}: unknown extension "
            f"{ext or '(none)'}; the explanation bundle is a .zip "
            "(e.g. --bundle-out explanation.zip)."
        )
    if args.gif_frames is not None and args.gif_frames < 2:
        raise ConfigError(f"--gif-frames {args.gif_frames}: expected at least 2 frames.")
    writable(args.bundle_out, "--bundle-out")


def _run_explain(args) -> int:
    from ..export.report import BUNDLE_FIGURE_FORMATS, explanation_json, warm_up

    _check_bundle_out(args)

    model, bundle, explanation = explain_args(args, whole=args.bundle_out is not None)
    formats = tuple(f for f in (args.formats or BUNDLE_FIGURE_FORMATS) if f != "none")
    if args.bundle_out is not None and set(formats) & {"png", "svg", "pdf"}:
        warm_up()  # the sample exists: Chromium starts while the bundle is built
    if args.json:
        sys.stdout.write(explanation_json(explanation))
    else:
        result = explanation.result
        print(
            f"status    {result.status} (target {result.target}, epsilon "
            f"{result.epsilon:g}, min support {result.min_support}, {result.mode} mode)"
        )
        print(explanation.text)
    if args.bundle_out is not None:
        import zipfile

        from ..export.report import write_explanation_bundle

        path = write_explanation_bundle(
            model,
            bundle,
            explanation.sample_id,
            args.bundle_out,
            target=args.target,
            epsilon=args.epsilon,
            min_support=args.min_support,
            mode=args.mode,
            view=args.view or VIEWS[0],
            follower=args.follower or FOLLOWER_MODES[0],
            include_gif=not args.no_gif,
            figure_formats=formats,
            gif_max_frames=args.gif_frames,
            feasibility=_limits_of(explanation),
        )
        with zipfile.ZipFile(path) as zf:
            n = len(zf.namelist())
        print(
            f"wrote {path}: explanation bundle of sample {explanation.sample_id}, {n} "
            f"files, {path.stat().st_size / 1e6:.1f} MB (see its README.md)",
            file=sys.stderr,
        )
    return EXIT_OK


def _limits_of(explanation):
    """The feasibility limits the realisable search of ``explanation`` ran with, or "none"."""
    from ..search.feasibility import FeasibilityLimits

    real = explanation.by_mode.get("realisable")
    if real is None or real.feasibility is None:
        return "none"
    return FeasibilityLimits.from_dict(real.feasibility)


@verb("explain", "search the counterfactual of one sample and explain it", _run_explain)
def _add_explain(p):
    add_search_options(p)
    p.add_argument(
        "--json",
        action="store_true",
        help="print the JSON object (keys in docs/counterfactuals.md) instead of text",
    )
    g = p.add_argument_group("explanation bundle (a reproducible .zip; docs/export.md)")
    g.add_argument(
        "--bundle-out",
        metavar="FILE.zip",
        help="also write the explanation bundle: explain.json, the model (JSON, "
        "BIF, XMLBIF as .bifxml), figures, the animation, counterfactual.csv, "
        "README.md",
    )
    g.add_argument(
        "--view",
        choices=VIEWS,
        default=None,
        help="the bundle's animation: world frame (default) or robot-centred",
    )
    g.add_argument(
        "--follower",
        choices=FOLLOWER_MODES,
        default=None,
        help="follower in the counterfactual: replay (default, the paper) or "
        "re-simulate (simulated bundles only)",
    )
    g.add_argument(
        "--formats",
        nargs="+",
        choices=(*FIGURE_FORMATS, "none"),
        metavar="FMT",
        help="figure formats in the bundle, any of png svg pdf html (default png), or none",
    )
    g.add_argument("--no-gif", action="store_true", help="leave out animation.gif")
    g.add_argument(
        "--gif-frames",
        type=int,
        metavar="N",
        help="at most N evenly spaced GIF frames (default: every frame)",
    )


#: --out extensions of `render`: the animations, then one frame as a still image.
_STILL_FORMATS = tuple(f for f in FIGURE_FORMATS if f not in ANIMATION_FORMATS)
_RENDER_FORMATS = (*ANIMATION_FORMATS, *_STILL_FORMATS)
#: The animations played at a frame rate (an HTML animation keeps the figure's own timing).
_TIMED_FORMATS = tuple(f for f in ANIMATION_FORMATS if f != "html")


def _run_render(args) -> int:
    import os

    from ..exceptions import ConfigError
    from ..export.plan import PLAN_FORMATS
    from ..search.synthesis import synthesize

    ext = os.path.splitext(args.out)[1].lower().lstrip(".")
    plan = "." + ext in PLAN_FORMATS
    if ext not in _RENDER_FORMATS and not plan:
        raise ConfigError(
            f"--out {args.out!r}: unknown extension "
            f"{('.' + ext) if ext else '(none)'}"
            f"; expected one of {', '.join('.' + f for f in _RENDER_FORMATS)} "
            "(.html/.gif/.mp4 animate, .png/.svg/.pdf show one frame) or a plan "
            f"a robot loads: {', '.join(PLAN_FORMATS)} (ROS 2 MCAP, ROS 2 "
            "sqlite3, ROS 1 bag, CSV; docs/export.md)."
        )
    animated = ext in ANIMATION_FORMATS
    if plan:
        for flag, value in (
            ("--frame", args.frame),
            ("--fps", args.fps),
            ("--max-frames", args.max_frames),
            ("--width", args.width),
            ("--height", args.height),
        ):
            if value is not None:
                raise ConfigError(
                    f"{flag} {value} does not apply to a plan (.{ext}); leave it out."
                )
    for flag, value, allowed in (
        ("--frame", args.frame, _STILL_FORMATS),
        ("--fps", args.fps, _TIMED_FORMATS),
        ("--max-frames", args.max_frames, _TIMED_FORMATS),
    ):
        if value is not None and ext not in allowed:
            raise ConfigError(
                f"{flag} {value} applies to {'/'.join('.' + a for a in allowed)} "
                f"only, not .{ext}; leave it out or change --out."
            )
    for flag, value in (("--width", args.width), ("--height", args.height), ("--fps", args.fps)):
        if value is not None and not value > 0:
            raise ConfigError(f"{flag} {value}: expected a positive number.")
    if ext == "mp4":
        from ..export.animation import check_mp4

        check_mp4()  # before the work: no ffmpeg, no MP4
    writable(args.out)
    model, bundle, explanation = explain_args(args)
    if explanation.status != "solved":
        why = explanation.words[2] if len(explanation.words) > 2 else explanation.status
        raise ConfigError(
            f"sample {explanation.sample_id!r} has no counterfactual to render "
            f"(status {explanation.status}): {why} Run 'explain' for the "
            "details."
        )
    cf = synthesize(model, bundle, explanation.sample_id, explanation, follower=args.follower)
    if plan:
        return _write_plan(cf, args)
    from ..export.animation import animation_frames, write_animation
    from ..export.render import write_figure
    from ..figures.topdown import topdown_animation

    fig = topdown_animation(cf, view=args.view, layout=args.layout)
    n = len(fig.frames)
    if animated:
        write_animation(
            fig,
            args.out,
            fps=args.fps,
            width=args.width,
            height=args.height,
            max_frames=args.max_frames,
        )
        kept = n if ext == "html" else min(n, args.max_frames or n)  # evenly spaced, distinct
        shown = f"{kept} frames" + (f" of {n}" if kept != n else "")
    else:
        k = n - 1 if args.frame is None else args.frame
        if not -n <= k < n:
            raise ConfigError(
                f"--frame {args.frame}: the animation has frames 0..{n - 1}; "
                "pick one of those (default: the last)."
            )
        write_figure(animation_frames(fig)[k], args.out, width=args.width, height=args.height)
        shown = f"frame {k % n} of {n}"
    for note in cf.notes:
        print(f"note: {note}", file=sys.stderr)
    print(f"wrote {args.out}: sample {cf.sample_id}, {args.view} view, {shown}", file=sys.stderr)
    return EXIT_OK


def _write_plan(cf, args) -> int:
    from ..export.plan import plan_of, write_plan

    p = plan_of(cf)
    write_plan(p, args.out, frame_id=args.frame_id)
    for note in cf.notes:
        print(f"note: {note}", file=sys.stderr)
    print(
        f"wrote {args.out}: the plan of sample {cf.sample_id} ({len(p.t)} poses, frame "
        f"{args.frame_id!r}{', repaired path' if p.repaired else ''}); a differential-drive "
        f"base following (v, omega) alone would drift up to {p.unicycle_drift:.2f} m "
        '(docs/export.md, "Plans")',
        file=sys.stderr,
    )
    return EXIT_OK


@verb("render", "animate one sample's original vs counterfactual robot behaviour", _run_render)
def _add_render(p):
    add_search_options(p)
    p.add_argument(
        "--out",
        required=True,
        metavar="FILE",
        help="file to write: .html, .gif or .mp4 (animation); .png, .svg or .pdf "
        "(one frame); .mcap, .db3, .bag or .csv (the plan: ROS 2 MCAP, ROS 2 "
        "sqlite3, ROS 1 bag, CSV)",
    )
    p.add_argument(
        "--frame-id",
        default="world",
        metavar="FRAME",
        help="plans: the frame_id of every pose (default world, the bundle's frame)",
    )
    p.add_argument(
        "--view",
        choices=VIEWS,
        default=VIEWS[0],
        help="world frame, or robot-centred facing up as in the paper's videos",
    )
    p.add_argument(
        "--layout",
        choices=LAYOUTS,
        default=LAYOUTS[0],
        help="two panels with a shared scale, or both robots in one (default side_by_side)",
    )
    p.add_argument(
        "--follower",
        choices=FOLLOWER_MODES,
        default=FOLLOWER_MODES[0],
        help="replay the recorded follower (the paper) or re-simulate it (simulated bundles only)",
    )
    p.add_argument(
        "--frame",
        type=int,
        default=None,
        metavar="K",
        help="for .png/.svg/.pdf: the frame to show (default: the last)",
    )
    p.add_argument(
        "--fps",
        type=float,
        default=None,
        metavar="F",
        help="for .gif/.mp4: frames per second (default: the bundle's frame rate; GIF at most 50)",
    )
    p.add_argument(
        "--max-frames",
        type=int,
        default=None,
        metavar="N",
        help="for .gif/.mp4: at most N evenly spaced frames, same playing time "
        "(default: every frame)",
    )
    p.add_argument(
        "--width",
        type=int,
        default=None,
        metavar="PX",
        help="image or frame width in pixels (default: the figure's, 1100 side by side)",
    )
    p.add_argument(
        "--height",
        type=int,
        default=None,
        metavar="PX",
        help="image or frame height in pixels (default: the figure's)",
    )
