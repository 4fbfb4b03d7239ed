"""The explanation bundle: explain.json, figures, the README, one zip."""

from __future__ import annotations

import os
import re
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .._io import check_output_path, write_bytes_atomic, zip_bytes
from ..exceptions import ConfigError
from ..vocabulary import BUNDLE_VIEWS
from .animation import _frame_indices, animation_to_bytes
from .render import FIGURE_FORMATS, figures_to_bytes, server_started

__all__ = [
    "warm_up",
    "BUNDLE_FIGURE_FORMATS",
    "explanation_bundle",
    "write_explanation_bundle",
    "explanation_json",
    "bundle_file_name",
    "bundle_figures",
]


#: The figure formats of an explanation bundle unless asked for others: one PNG each.
BUNDLE_FIGURE_FORMATS = ("png",)


_warm_up_lock = threading.Lock()
_warm_up_thread: threading.Thread | None = None


def warm_up() -> threading.Thread:
    """Start the shared kaleido server in the background (one tiny render), and return.

    Starting Chromium takes ~2-4 s, which a caller that will export static images soon can
    overlap with its own work (the explanation bundle searches, synthesizes and draws the
    animation meanwhile). Failures are silent here: the next real export reports them.

    Returns
    -------
    threading.Thread
        The daemon thread doing it (``join()`` it to wait).
    """
    global _warm_up_thread
    with _warm_up_lock:
        if _warm_up_thread is not None and (_warm_up_thread.is_alive() or server_started()):
            return _warm_up_thread  # once is enough

        def run() -> None:
            try:
                figures_to_bytes(
                    [({"data": [], "layout": {}}, "png")], scale=1, width=10, height=10
                )
            except Exception:  # noqa: BLE001 - reported by the export that needs the server
                pass

        _warm_up_thread = threading.Thread(
            target=run, name="causalnav-kaleido-warm-up", daemon=True
        )
        _warm_up_thread.start()
        return _warm_up_thread


def explanation_json(explanation) -> str:
    """The ``explain --json`` text of an explanation: one line of JSON and a newline.

    The CLI prints exactly this and the explanation bundle stores it as ``explain.json``, so
    ``explain ... --json | sha256sum`` checks a bundle's ``explain.json``.
    """
    import json

    return json.dumps(explanation.to_dict(), allow_nan=False) + "\n"


def _check_bundle_options(
    view: str, follower: str, figure_formats, gif_max_frames
) -> tuple[str, ...]:
    problems = []
    if view not in BUNDLE_VIEWS:
        problems.append(f"view={view!r}: expected one of {', '.join(BUNDLE_VIEWS)}")
    if follower not in ("replay", "resimulate"):
        problems.append(f"follower={follower!r}: expected 'replay' (the paper) or 'resimulate'")
    if isinstance(figure_formats, str):
        figure_formats = (figure_formats,)
    formats: list[str] = []
    for fmt in figure_formats:
        f = str(fmt).lower().lstrip(".")
        if f not in FIGURE_FORMATS:
            problems.append(f"figure format {fmt!r}: expected some of {', '.join(FIGURE_FORMATS)}")
        elif f not in formats:
            formats.append(f)
    if gif_max_frames is not None and (
        isinstance(gif_max_frames, bool)
        or not isinstance(gif_max_frames, int)
        or gif_max_frames < 2
    ):
        problems.append(
            f"gif_max_frames={gif_max_frames!r}: expected an int >= 2, or None for every frame"
        )
    if problems:
        raise ConfigError("cannot build the explanation bundle: " + "; ".join(problems) + ".")
    return tuple(formats)


def _sha(data: bytes) -> str:
    import hashlib

    return hashlib.sha256(data).hexdigest()


def bundle_file_name(sample_id: str, target: str) -> str:
    """The default file name of an explanation bundle, e.g.
    ``explanation_P01_S01_competence.zip``."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "-", str(sample_id)).strip("-.") or "sample"
    return f"explanation_{safe}_{target}.zip"


def _reproduce_args(
    bundle_source: str,
    sample_id: str,
    target: str,
    mode: str,
    epsilon: float,
    min_support: int,
    view: str,
    follower: str,
    include_gif: bool,
    formats: tuple[str, ...],
    gif_max_frames: int | None,
) -> list[str]:
    """The ``explain`` arguments (after ``MODEL.json``) that rebuild the same bundle, less
    ``--bundle-out``: the search's (up to ``--min-support``), then the bundle's options."""
    args = [
        bundle_source or "BUNDLE",
        "--sample",
        str(sample_id),
        "--target",
        target,
        "--mode",
        mode,
        "--epsilon",
        repr(float(epsilon)),
        "--min-support",
        str(int(min_support)),
    ]
    if view != "world":
        args += ["--view", view]
    if follower != "replay":
        args += ["--follower", follower]
    if formats != BUNDLE_FIGURE_FORMATS:
        args += ["--formats", *formats] if formats else ["--formats", "none"]
    if not include_gif:
        args.append("--no-gif")
    if gif_max_frames is not None:
        args += ["--gif-frames", str(gif_max_frames)]
    return args


def _words_markdown(words) -> str:
    """Sentences as Markdown paragraphs; entries starting ``"- "`` stay list items."""
    out: list[str] = []
    for w in words:
        if w.startswith("- ") and out and (out[-1].startswith("- ") or out[-1].endswith(":")):
            out.append(w)
        else:
            out += ["", w] if out else [w]
    return "\n".join(out)


def _plan_members(cf) -> dict[str, bytes]:
    """``plan.csv`` and ``plan.mcap`` of a counterfactual (written through a temporary
    folder: rosbags writes files)."""
    import tempfile
    from pathlib import Path

    from .plan import plan_of, write_plan

    plan = plan_of(cf)
    with tempfile.TemporaryDirectory(prefix="causalnav-plan-") as tmp:
        out = {}
        for name in ("plan.csv", "plan.mcap"):
            out[name] = write_plan(plan, Path(tmp) / name).read_bytes()
    return out


def explanation_bundle(
    model,
    bundle,
    sample_id: str,
    *,
    target: str = "competence",
    epsilon: float = 0.9,
    min_support: int = 5,
    mode: str = "realisable",
    view: str = "world",
    follower: str = "replay",
    include_gif: bool = True,
    figure_formats=BUNDLE_FIGURE_FORMATS,
    gif_max_frames: int | None = None,
    feasibility="all",
) -> bytes:
    """A shareable, reproducible .zip explaining one sample's counterfactual.

    docs/export.md, "Explanation bundle", lists the members in their order (README.md,
    explain.json, the model files, the counterfactual and its plan, the animation, the
    figures), every option and what keeps the bytes the same. ``target``, ``epsilon``,
    ``min_support``, ``mode`` and ``feasibility`` are those of
    :func:`causalnav.search.explain.explain_sample`.

    Returns
    -------
    bytes
        The zip: the same model, data and options give the same bytes (what the pixels of
        the PNG, PDF and GIF members depend on: docs/export.md).

    Raises
    ------
    ConfigError
        A bad option, an unknown sample, or no Chromium for PNG, SVG or PDF figures.
    """
    return zip_bytes(
        _explanation_members(
            model,
            bundle,
            sample_id,
            target=target,
            epsilon=epsilon,
            min_support=min_support,
            mode=mode,
            view=view,
            follower=follower,
            include_gif=include_gif,
            figure_formats=figure_formats,
            gif_max_frames=gif_max_frames,
            feasibility=feasibility,
        )
    )


def write_explanation_bundle(
    model, bundle, sample_id: str, path: str | os.PathLike, **options
) -> Path:
    """Build :func:`explanation_bundle` and write it to ``path`` atomically.

    The target is checked before the (slow) build; nothing is written unless the whole
    zip was built. ``options`` are those of :func:`explanation_bundle`. Returns ``path``.
    """
    path = Path(path)
    check_output_path(path)
    return write_bytes_atomic(path, explanation_bundle(model, bundle, sample_id, **options))


def bundle_figures(model, explanation) -> dict[str, Any]:
    """The explanation bundle's figures (plotly ``Figure`` by file name, without extension)
    of an explanation: the DAG, a CPD heatmap per target outcome, the search, the position
    and rotation clusters."""
    from .. import figures
    from ..search.explain import figure_space

    result = explanation.result
    sid = explanation.sample_id
    pos, rot = "robot_pos_change", "robot_rotation_change"
    start = dict(explanation.start)
    solution = dict(result.solution or {})
    changed = [v for v in result.variables if solution and solution[v] != start[v]]
    outcomes = result.targets
    figs: dict[str, Any] = {}
    figs["dag"] = figures.dag_figure(
        list(model.structure_.edges),
        node_info=figures.model_node_info(model),
        highlight=(*changed, *outcomes) if changed else (),
        title=(
            f"Causal model; highlighted: what the counterfactual of {sid} changes"
            if changed
            else None
        ),
    )
    for outcome in outcomes:
        parents = model.parents(outcome)
        figs[f"cpd_{outcome}"] = figures.cpd_heatmap(
            parents,
            model.probability_table(outcome),
            model.support_table(parents),
            fixed={v: start[v] for v in parents if v not in (pos, rot)},
            min_support=result.min_support,
            target=outcome,
            epsilon=result.epsilon,
        )
    figs["search"] = figures.search_figure(result, space=figure_space(model, explanation))
    for variable in (pos, rot):
        marks = {start[variable], solution.get(variable, start[variable])}
        figs[f"clusters_{variable}"] = figures.cluster_figure(
            model.discretizer_, variable, highlight=sorted(marks)
        )
    return figs


def _explanation_members(
    model,
    bundle,
    sample_id,
    *,
    target,
    epsilon,
    min_support,
    mode,
    view,
    follower,
    include_gif,
    figure_formats,
    gif_max_frames,
    feasibility="all",
) -> dict[str, bytes]:
    # heavy and higher-level modules on first use: `import causalnav` stays light
    from .. import figures
    from .._version import __version__
    from ..search.explain import explain_sample
    from ..search.synthesis import synthesize
    from ..search.trajectory import round_trip

    formats = _check_bundle_options(view, follower, figure_formats, gif_max_frames)
    explanation = explain_sample(
        model,
        bundle,
        sample_id,
        target=target,
        epsilon=epsilon,
        min_support=min_support,
        mode=mode,
        feasibility=feasibility,
    )
    if set(formats) & {"png", "svg", "pdf"}:
        # Chromium starts while the synthesis, the figures and the animation are made; only
        # once the sample is known to exist (a browser starting makes a failing run slow
        # to exit, since the exit stops it)
        warm_up()
    result = explanation.result
    sid = explanation.sample_id
    solved = result.status == "solved"
    cf = synthesize(model, bundle, sid, explanation, follower=follower) if solved else None

    members: dict[str, bytes] = {}
    members["explain.json"] = explanation_json(explanation).encode("utf-8")
    members["model.json"] = model.to_json().encode("utf-8")
    # the model's own writers (cbn.py writes both formats itself, without pgmpy)
    members["model.bif"] = model.network_text("bif").encode("utf-8")
    members["model.bifxml"] = model.network_text("xmlbif").encode("utf-8")

    figs = bundle_figures(model, explanation)
    jobs = [(name, fig.to_dict(), fmt) for name, fig in figs.items() for fmt in formats]
    # the figures are drawn (by Chromium) while this thread draws the animation (by Pillow)
    rendered: dict[str, Any] = {}

    def draw_figures() -> None:
        try:
            rendered["value"] = figures_to_bytes([(fig, fmt) for _, fig, fmt in jobs])
        except ConfigError as err:  # no Chromium: say how to build the bundle without one
            needs = "/".join(f for f in formats if f != "html")
            rendered["error"] = ConfigError(
                f"{err} The bundle's {needs} figures need it; figure_formats=('html',) or () "
                "builds the bundle without a browser.",
                params=("figure_formats",),
            )
            rendered["error"].__cause__ = err
        except BaseException as err:  # noqa: BLE001 - re-raised below
            rendered["error"] = err

    worker = threading.Thread(target=draw_figures, name="causalnav-bundle-figures", daemon=True)
    worker.start()

    gif_frames = None
    if cf is not None:  # solved
        members["counterfactual.csv"] = cf.frames.to_csv(index=False, lineterminator="\n").encode(
            "utf-8"
        )
        members.update(_plan_members(cf))
        animation = figures.topdown_animation(cf, view=view)
        members["animation.html"] = animation_to_bytes(animation, "html")
        if include_gif:
            members["animation.gif"] = animation_to_bytes(
                animation, "gif", max_frames=gif_max_frames
            )
            gif_frames = len(_frame_indices(len(animation.frames), gif_max_frames))
    worker.join()
    if "error" in rendered:
        raise rendered["error"]
    for (name, _, fmt), data in zip(jobs, rendered["value"]):
        members[f"figures/{name}.{fmt}"] = data

    readme = _bundle_readme(
        model,
        bundle,
        explanation,
        cf,
        round_trip(model, cf) if cf is not None else None,
        members,
        gif_frames,
        view=view,
        follower=follower,
        version=__version__,
        command_args=_reproduce_args(
            bundle.source,
            sid,
            target,
            mode,
            epsilon,
            min_support,
            view,
            follower,
            include_gif,
            formats,
            gif_max_frames,
        ),
    )
    return {"README.md": readme.encode("utf-8"), **members}


def _bundle_readme(
    model,
    bundle,
    explanation,
    cf,
    trip,
    members: Mapping[str, bytes],
    gif_frames: int | None,
    *,
    view: str,
    follower: str,
    version: str,
    command_args: list[str],
) -> str:
    import json
    import shlex

    result = explanation.result
    sid, target = explanation.sample_id, explanation.target
    artifact = json.loads(members["model.json"])
    config = artifact["config"]
    name = bundle_file_name(sid, target)
    folder = name[: -len(".zip")]
    lam = ", ".join(
        f"{v} = {k}" for v, k in model.cardinality_.items() if v not in ("competence", "intention")
    )
    status = {
        "solved": f"solved ({result.mode} mode, tier {result.tier}), {len(result.path)} "
        f"single-interval step(s), {result.expanded} states expanded",
        "already_high": "already high (nothing to change)",
        "no_solution": f"no solution ({result.expanded} states expanded)",
    }[result.status]
    estimator = config["estimator"] + (
        f" (equivalent sample size {config['equivalent_sample_size']:g})"
        if config["estimator"] == "bdeu"
        else ""
    )
    lines = [
        f"# Explanation of sample {sid} ({target})",
        "",
        f"Built by causalnav {version} (`causalnav.export.explanation_bundle`) from the "
        f"model in `model.json` and sample {sid} of the dataset bundle "
        f"{bundle.meta.name!r}.",
        "",
        "## The explanation",
        "",
        _words_markdown(explanation.words),
    ]
    if explanation.step_words:
        lines += ["", "Path (one single-interval change per step):", "", *explanation.step_words]
    if cf is not None:
        p_new = ", ".join(f"P({o} high) = {cf.probabilities[o]:.2f}" for o in cf.probabilities)
        p_old = ", ".join(f"{cf.original_probabilities[o]:.2f}" for o in cf.original_probabilities)
        lines += [
            "",
            "## The counterfactual behaviour",
            "",
            f"The robot follows position cluster {cf.position_cluster} and rotation "
            f"cluster {cf.rotation_cluster} (`counterfactual.csv`, `animation.html`"
            + (", `animation.gif`" if gif_frames else "")
            + "). Its trajectory lands "
            f"in the state {dict(cf.realised_state)}, where the model gives "
            f"P({target} high) = {cf.realised_probability:.2f} (support "
            f"{cf.realised_support}). With the follower's motion as well, the model "
            f"gives {p_new} (original: {p_old}).",
            "",
            "The plan a robot loads: `plan.csv` (t, x, y, theta, v, omega, v_lateral) "
            "and `plan.mcap` (ROS 2: nav_msgs/Path, timed PoseStamped, Twist "
            "commands, the original robot for comparison; frame `world`).",
            "",
        ]
        lines += [f"- {note}" for note in cf.notes]
        ok = "yes" if trip["ok"] else "no: " + "; ".join(trip["reasons"])
        lines += [
            f"- round trip (its features discretize back to the solution's position "
            f"and rotation clusters): {ok}"
        ]
    else:
        lines += [
            "",
            f"There is no counterfactual behaviour to show (status "
            f"{result.status}), so the bundle has no animation and no "
            "counterfactual.csv.",
        ]
    settings = [
        ("target", target),
        ("ε (success: P > ε)", f"{result.epsilon:g}"),
        ("m (support > m)", str(result.min_support)),
        ("status", status),
        ("Λ (intervals per variable)", lam),
        ("estimator", estimator),
        ("model seed (`random_state`)", str(config["random_state"])),
        ("held-out rated samples (`test_size`)", str(config["test_size"])),
        ("sample split", explanation.split),
        (
            "animation",
            f"{view} view, follower {follower}"
            + (" (follower model seed 0)" if follower == "resimulate" else "")
            if cf is not None
            else "none",
        ),
        ("causalnav version", f"{version} (model saved by {artifact['causalnav_version']})"),
        (
            "dataset bundle",
            f"{bundle.meta.name!r}, source `{bundle.source or 'unknown'}` (not included)",
        ),
        ("model content hash (`sha256` in model.json)", f"`{artifact['sha256']}`"),
        ("SHA-256 of model.json", f"`{_sha(members['model.json'])}`"),
        ("SHA-256 of explain.json", f"`{_sha(members['explain.json'])}`"),
    ]
    if gif_frames:
        settings.append(("GIF frames", str(gif_frames)))
    lines += ["", "## Settings", "", "| setting | value |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in settings]
    explain = ["python", "-m", "causalnav", "explain", f"{folder}/model.json"]
    search_args = command_args[: command_args.index("--min-support") + 2]
    lines += [
        "",
        "## Reproduce",
        "",
        "With causalnav and the dataset bundle (the path above, or your copy of it):",
        "",
        "```sh",
        f"unzip {name} -d {folder}",
        f"{shlex.join(explain + search_args)} --json | sha256sum    "
        "# = the SHA-256 of explain.json",
        f"{shlex.join(explain + command_args)} --bundle-out again.zip    # this bundle again",
        "```",
        "",
        "The JSON, BIF, XMLBIF, CSV, SVG and HTML members come out byte-identical; "
        "the GIF's pixels depend on Pillow and the fonts it finds (Liberation Sans, "
        "DejaVu), those of the PNG and PDF figures (drawn by Chromium) on Chromium "
        "and its fonts.",
        "In Python: `causalnav.export.explanation_bundle(load_model(...), "
        "load_bundle(...), ...)` with the same settings.",
        "",
        "## Files",
        "",
        "SHA-256 of every other file in this bundle:",
        "",
        "| file | bytes | SHA-256 |",
        "|---|---:|---|",
    ]
    lines += [f"| `{k}` | {len(v)} | `{_sha(v)}` |" for k, v in members.items()]
    return "\n".join(lines) + "\n"
