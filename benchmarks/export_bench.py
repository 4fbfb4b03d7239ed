"""Export timings: GIF/MP4/bundle against `explain`, Pillow against kaleido frames, PNGs.

Run from the repository root::

    python benchmarks/export_bench.py [--repeats 3] [--figures 10] [--baseline 5] [--frames 41]

Prints one JSON object:

* ``cli``: whole ``python -m causalnav`` processes on the default model and bundle (sample
  P01_S48, ε 0.8, m 2), run in turn ``--repeats`` times (medians; every time listed):
  ``explain`` (the baseline), ``render --out x.gif``, ``render --out x.mp4`` and ``explain
  --bundle-out`` (default options: its five PNGs drawn by Chromium, whose start is
  included); ``ratios`` divides each by ``explain`` of the same run. Targets (issue #24):
  GIF and MP4 <= 3, bundle <= 10.
* ``topdown_frames``: the same sample's 41-frame top-down animation to GIF in this process,
  frames painted by Pillow (``renderer="pillow"``, ``causalnav.export.raster``) and by kaleido
  in one batch over its tabs (``renderer="kaleido"``, server already running): the
  measurement the frame painter is kept for.
* ``stamp``: what the frame painter's stamp costs, per view (world, robot): the whole
  ``figures.topdown_animation`` (the baseline), the stamp it includes (``to_dict`` and
  ``animation_digest``) and its share of that, and ``raster.unsupported``'s check; means
  of 5 in this process.
* ``bundle_pngs``: the explanation bundle's five PNG figures (scale 2) of that sample in this
  process, drawn by kaleido from a cold start (the server stopped first: what a CLI process
  pays) and with the server running.
* ``interop``: the largest difference between pyAgrum's LazyPropagation posteriors (on the
  exported BIF / XMLBIF) and ``predict_proba``, over every default sample.

* ``png_shared_server``: ten PNG exports through ``causalnav.export.figure_to_bytes``, which
  starts one long-lived kaleido server on first use (its start-up is reported separately).
* ``png_browser_per_figure``: the baseline. ``kaleido.calc_fig`` (the async API) opens a
  fresh ``Kaleido`` - a new Chromium - for every call, whether or not the server runs; this is
  what ``fig.write_image`` costs without a server. Measured for ``--baseline`` figures and
  reported per figure (10 x the per-figure time is the extrapolated cost of ten).
* ``ratio_per_figure``: baseline per-figure time / shared-server per-figure time.
* ``gif``/``mp4``: a synthetic animation (two subplots: top-down scene with robot,
  follower, goal and three pedestrians; distance-to-goal series) of ``--frames`` frames at
  900 x 450 px (outside what Pillow draws: kaleido frames in one batch), assembled with
  Pillow / ffmpeg.
* ``gif_frames_one_call_each``: the same frames rendered with one server call per frame
  (no batch), to show what batching buys.
* ``checks``: the timing claims the test suite used to assert (a test keeps correctness
  only): a PNG through the running server under 2 s, Pillow frames over 2x faster than
  kaleido's; and the three CLI targets.
* ``raster_lines``: the lines of ``causalnav/export/raster/*.py``; ``machine``: nproc, the CPU
  model, the load average before and after.
"""

from __future__ import annotations

import argparse
import asyncio
import io
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import plotly.graph_objects as go  # noqa: E402
from _server import machine  # noqa: E402  (benchmarks/_server.py, beside this file)
from plotly.subplots import make_subplots  # noqa: E402

from causalnav import export  # noqa: E402
from causalnav.export import render as export_render  # noqa: E402
from causalnav.figures import COLORS, apply_style  # noqa: E402


def still_figure(seed: int) -> go.Figure:
    rng = np.random.default_rng(seed)
    fig = go.Figure()
    for k in range(3):
        fig.add_trace(
            go.Scatter(
                x=np.arange(50), y=np.cumsum(rng.normal(size=50)), mode="lines", name=f"series {k}"
            )
        )
    fig.update_layout(title=f"figure {seed}", width=700, height=450)
    return apply_style(fig)


def animation(n_frames: int) -> go.Figure:
    """Top-down scene (left) and distance to goal (right), one frame per 0.2 s."""
    t = np.linspace(0, 8, n_frames)
    robot = np.stack([0.4 * t, 0.3 * np.sin(t / 2)], axis=1)
    follower = robot - np.array([1.2, 0.0])
    peds = [np.stack([6 - 0.9 * t + k, 2.0 - k + 0.1 * t], axis=1) for k in range(3)]
    goal = np.array([4.0, 0.5])
    dist = np.linalg.norm(goal - robot, axis=1)

    def traces(i: int) -> list:
        sl = slice(0, i + 1)
        return [
            go.Scatter(
                x=robot[sl, 0],
                y=robot[sl, 1],
                mode="lines",
                line=dict(color=COLORS["robot"], width=2),
                name="robot path",
            ),
            go.Scatter(
                x=[robot[i, 0]],
                y=[robot[i, 1]],
                mode="markers",
                marker=dict(color=COLORS["robot"], size=14, symbol="triangle-right"),
                name="robot",
            ),
            go.Scatter(
                x=[follower[i, 0]],
                y=[follower[i, 1]],
                mode="markers",
                marker=dict(color=COLORS["follower"], size=12),
                name="follower",
            ),
            go.Scatter(
                x=[p[i, 0] for p in peds],
                y=[p[i, 1] for p in peds],
                mode="markers",
                marker=dict(color=COLORS["pedestrian"], size=10),
                name="pedestrians",
            ),
            go.Scatter(
                x=[goal[0]],
                y=[goal[1]],
                mode="markers",
                marker=dict(color=COLORS["goal"], size=18, symbol="square"),
                name="goal",
            ),
            go.Scatter(
                x=t[sl],
                y=dist[sl],
                mode="lines",
                line=dict(color=COLORS["robot"]),
                name="distance",
                xaxis="x2",
                yaxis="y2",
            ),
        ]

    fig = make_subplots(
        rows=1,
        cols=2,
        column_widths=[0.6, 0.4],
        subplot_titles=("top-down (m)", "distance to goal (m)"),
    )
    for tr in traces(0):
        fig.add_trace(tr)
    fig.frames = [go.Frame(data=traces(i), name=str(i)) for i in range(n_frames)]
    fig.update_layout(
        width=900,
        height=450,
        showlegend=False,
        xaxis=dict(range=[-2, 8]),
        yaxis=dict(range=[-3, 3], scaleanchor="x"),
        xaxis2=dict(range=[0, 8]),
        yaxis2=dict(range=[0, 5]),
        updatemenus=[
            dict(
                type="buttons",
                buttons=[
                    dict(label="Play", method="animate", args=[None, {"frame": {"duration": 200}}])
                ],
            )
        ],
        sliders=[
            dict(
                steps=[
                    dict(method="animate", args=[[str(i)]], label=f"{t[i]:.1f}")
                    for i in range(n_frames)
                ]
            )
        ],
    )
    return apply_style(fig)


ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "assets" / "robot_following_sim.model.json"
BUNDLE = ROOT / "assets" / "robot_following_sim"
SEARCH = ["--sample", "P01_S48", "--epsilon", "0.8", "--min-support", "2"]


def cli_ratios(repeats: int) -> dict:
    """Whole CLI processes, interleaved so that load changes hit every command alike."""
    import statistics
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory(prefix="export-bench-") as tmp:
        commands = {
            "explain": ["explain", str(MODEL), str(BUNDLE), *SEARCH],
            "gif": ["render", str(MODEL), str(BUNDLE), *SEARCH, "--out", f"{tmp}/x.gif"],
            "mp4": ["render", str(MODEL), str(BUNDLE), *SEARCH, "--out", f"{tmp}/x.mp4"],
            "bundle": ["explain", str(MODEL), str(BUNDLE), *SEARCH, "--bundle-out", f"{tmp}/b.zip"],
        }
        times: dict[str, list[float]] = {k: [] for k in commands}
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        for _ in range(repeats):
            for name, argv in commands.items():
                t0 = time.perf_counter()
                subprocess.run(
                    [sys.executable, "-m", "causalnav", *argv],
                    check=True,
                    cwd=tmp,
                    env=env,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
                times[name].append(round(time.perf_counter() - t0, 3))
        sizes = {
            "gif": os.path.getsize(f"{tmp}/x.gif"),
            "mp4": os.path.getsize(f"{tmp}/x.mp4"),
            "bundle": os.path.getsize(f"{tmp}/b.zip"),
        }
    median = {k: round(statistics.median(v), 3) for k, v in times.items()}
    return {
        "median_s": median,
        "all_s": times,
        "bytes": sizes,
        "ratios": {k: round(median[k] / median["explain"], 2) for k in ("gif", "mp4", "bundle")},
        "targets": TARGETS,
    }


TARGETS = {"gif": 3, "mp4": 3, "bundle": 10}


def topdown_frames() -> dict:
    """One sample's animation to GIF with each frame renderer, in this process."""
    from causalnav import explain_sample, figures, load_bundle, load_model, synthesize

    model, bundle = load_model(MODEL), load_bundle(BUNDLE)
    exp = explain_sample(model, bundle, "P01_S48", epsilon=0.8, min_support=2)
    anim = figures.topdown_animation(synthesize(model, bundle, "P01_S48", exp))
    out = {"frames": len(anim.frames)}
    export.figure_to_bytes(go.Figure(), "png", scale=1)  # the server runs: no start-up here
    for renderer in ("pillow", "kaleido"):
        t0 = time.perf_counter()
        gif = export.animation_to_bytes(anim, "gif", renderer=renderer)
        out[f"{renderer}_s"] = round(time.perf_counter() - t0, 3)
        out[f"{renderer}_bytes"] = len(gif)
    out["kaleido_over_pillow"] = round(out["kaleido_s"] / out["pillow_s"], 1)
    return out


def stamp_cost(repeats: int = 5) -> dict:
    """What the painter's stamp costs, per view: ``topdown_animation`` whole (the baseline),
    the stamp it includes (``to_dict`` and ``animation_digest``), and ``raster.unsupported``'s
    check of a figure; means of ``repeats`` in this process, ms."""
    from causalnav import explain_sample, figures, load_bundle, load_model, synthesize
    from causalnav.export import raster
    from causalnav.figures.topdown import animation_digest

    model, bundle = load_model(MODEL), load_bundle(BUNDLE)
    exp = explain_sample(model, bundle, "P01_S48", epsilon=0.8, min_support=2)
    cf = synthesize(model, bundle, "P01_S48", exp)

    def mean_ms(call) -> float:
        t0 = time.perf_counter()
        for _ in range(repeats):
            call()
        return round((time.perf_counter() - t0) / repeats * 1000, 1)

    out = {}
    for view in ("world", "robot"):
        fig = figures.topdown_animation(cf, view=view)
        d = fig.to_dict()
        build = mean_ms(lambda view=view: figures.topdown_animation(cf, view=view))
        stamp = mean_ms(lambda fig=fig: animation_digest(fig.to_dict()))
        check = mean_ms(lambda d=d: raster.unsupported(d))
        out[view] = {
            "build_ms": build,
            "stamp_ms": stamp,
            "stamp_share_of_build": round(stamp / build, 2),
            "check_ms": check,
        }
    return out


def bundle_pngs() -> dict:
    """The explanation bundle's PNGs by kaleido: cold (browser start included), then warm."""
    from causalnav import explain_sample, load_bundle, load_model

    model, bundle = load_model(MODEL), load_bundle(BUNDLE)
    exp = explain_sample(model, bundle, "P01_S48", epsilon=0.8, min_support=2)
    figs = [fig.to_dict() for fig in export.bundle_figures(model, exp).values()]
    out = {"figures": len(figs)}
    export_render._stop_server()
    for name in ("kaleido_cold_s", "kaleido_warm_s"):
        t0 = time.perf_counter()
        pngs = export.figures_to_bytes([(fig, "png") for fig in figs])
        out[name] = round(time.perf_counter() - t0, 3)
    out["kaleido_bytes"] = sum(map(len, pngs))
    return out


def raster_lines() -> int:
    return sum(
        len(p.read_text().splitlines())
        for p in (ROOT / "causalnav" / "export" / "raster").glob("*.py")
    )


def interop() -> dict:
    """Largest |pyAgrum posterior - predict_proba| over every default sample, per format."""
    import tempfile

    import pyagrum as gum

    from causalnav import load_bundle, load_model
    from causalnav.vocabulary import OUTCOMES

    model, bundle = load_model(MODEL), load_bundle(BUNDLE)
    names, _ = model.network_annotations()
    observed = [v for v in model.structure_.nodes if v not in OUTCOMES]
    codes = model.encode(bundle)[observed].to_numpy(dtype=int)
    unique, inverse = np.unique(codes, axis=0, return_inverse=True)
    out = {"samples": len(codes)}
    with tempfile.TemporaryDirectory() as tmp:
        for fmt, ext in (("bif", "bif"), ("xmlbif", "bifxml")):
            path = Path(tmp) / f"model.{ext}"
            getattr(model, f"to_{fmt}")(path)
            ie = gum.LazyPropagation(gum.loadBN(str(path)))
            worst = 0.0
            for target in OUTCOMES:
                got = np.empty(len(unique))
                for i, row in enumerate(unique):
                    ie.setEvidence({v: names[v][k] for v, k in zip(observed, row)})
                    ie.makeInference()
                    got[i] = ie.posterior(target).toarray()[1]
                expected = model.predict_proba(bundle, target)
                worst = max(worst, float(np.max(np.abs(got[np.ravel(inverse)] - expected))))
            out[f"{fmt}_max_abs_error"] = worst
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--figures", type=int, default=10)
    ap.add_argument("--baseline", type=int, default=5)
    ap.add_argument("--frames", type=int, default=41)
    args = ap.parse_args()
    import kaleido

    load_before = os.getloadavg()[0]
    cli = cli_ratios(args.repeats)  # first: nothing of this process competes with it

    figs = [still_figure(i) for i in range(args.figures)]
    opts = {"format": "png", "width": 700, "height": 450, "scale": 2}

    # Baseline first, before our server exists: a fresh browser per figure.
    base_times = []
    for fig in figs[: args.baseline]:
        t0 = time.perf_counter()
        png = asyncio.run(kaleido.calc_fig(fig.to_dict(), opts, kopts={"mathjax": False}))
        base_times.append(time.perf_counter() - t0)
        assert png.startswith(b"\x89PNG")

    t0 = time.perf_counter()
    export.figure_to_bytes(go.Figure(), "png", scale=1)  # starts the shared server
    startup = time.perf_counter() - t0
    t0 = time.perf_counter()
    for fig in figs:
        assert export.figure_to_bytes(fig, "png", scale=2).startswith(b"\x89PNG")
    shared = time.perf_counter() - t0

    anim = animation(args.frames)
    t0 = time.perf_counter()
    gif = export.animation_to_bytes(anim, "gif", renderer="kaleido")
    gif_s = time.perf_counter() - t0
    from PIL import Image

    n_gif = Image.open(io.BytesIO(gif)).n_frames
    t0 = time.perf_counter()
    mp4 = export.animation_to_bytes(anim, "mp4", renderer="kaleido")
    mp4_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for state in export.animation_frames(anim):
        export.figure_to_bytes(state, "png", scale=1, width=900, height=450)
    one_by_one = time.perf_counter() - t0

    base_per = float(np.mean(base_times))
    shared_per = shared / len(figs)
    frames = topdown_frames()
    stamp = stamp_cost()
    agreement = interop()
    pngs = bundle_pngs()
    checks = {f"{k}_within_target": cli["ratios"][k] <= TARGETS[k] for k in TARGETS}
    checks["png_through_server_under_2s"] = shared_per < 2.0
    checks["pillow_frames_over_2x_faster"] = frames["kaleido_over_pillow"] > 2
    print(
        json.dumps(
            {
                "cli": cli,
                "checks": checks,
                "topdown_frames": frames,
                "stamp": stamp,
                "bundle_pngs": pngs,
                "interop": agreement,
                "png_shared_server": {
                    "figures": len(figs),
                    "total_s": round(shared, 3),
                    "per_figure_s": round(shared_per, 3),
                    "server_startup_s": round(startup, 3),
                },
                "png_browser_per_figure": {
                    "figures": len(base_times),
                    "per_figure_s": round(base_per, 3),
                    "extrapolated_total_for_ten_s": round(10 * base_per, 3),
                },
                "ratio_per_figure": round(base_per / shared_per, 1),
                "ratio_ten_including_server_startup": round(
                    10 * base_per / (startup + shared_per * 10), 1
                ),
                "gif": {
                    "frames": args.frames,
                    "gif_n_frames": n_gif,
                    "size_px": [900, 450],
                    "seconds": round(gif_s, 3),
                    "per_frame_s": round(gif_s / args.frames, 3),
                    "bytes": len(gif),
                },
                "mp4": {"frames": args.frames, "seconds": round(mp4_s, 3), "bytes": len(mp4)},
                "gif_frames_one_call_each_s": round(one_by_one, 3),
                "kaleido_tabs": export_render._SERVER_TABS,
                "raster_lines": raster_lines(),
                "machine": machine(load_before, "kaleido", "plotly", "pillow"),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
