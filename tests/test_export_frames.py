"""GIF/MP4 frames drawn with Pillow (causalnav.export.raster) against kaleido's render of the same
still: robot pixel position, map pixels, legend colours; the time label and realised P."""

from __future__ import annotations

import copy
import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from causalnav import explain_sample, load_bundle, load_model, synthesize
from causalnav import export, figures
from causalnav import exceptions as export_exceptions
from causalnav.export import animation as export_animation
from causalnav.export import render as export_render
from causalnav.export import report as export_report
from causalnav.export import raster
from causalnav.export.raster import layout as raster_layout
from causalnav.export.raster.paint import rgba as paint_rgba
from causalnav.figures import COLORS

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "assets" / "robot_following_sim.model.json"
BUNDLE = ROOT / "assets" / "robot_following_sim"
SAMPLE, EPS, M = "P01_S48", 0.8, 2


@pytest.fixture(scope="module")
def cf():
    model, bundle = load_model(MODEL), load_bundle(BUNDLE)
    exp = explain_sample(model, bundle, SAMPLE, epsilon=EPS, min_support=M)
    assert exp.status == "solved"
    return synthesize(model, bundle, SAMPLE, exp)


def rgb(png: bytes) -> np.ndarray:
    im = Image.open(io.BytesIO(png)).convert("RGBA")
    white = Image.new("RGBA", im.size, (255, 255, 255, 255))
    return np.asarray(Image.alpha_composite(white, im).convert("RGB")).astype(int)


def near(img: np.ndarray, color: str, tol: float = 30.0) -> np.ndarray:
    target = np.array(paint_rgba(color)[:3])
    return np.linalg.norm(img - target, axis=2) <= tol


def blend(color: str, opacity: float) -> str:
    r, g, b, _ = paint_rgba(color)
    return "#%02x%02x%02x" % tuple(round(opacity * c + (1 - opacity) * 255) for c in (r, g, b))


@pytest.fixture(scope="module", params=[("world", "side_by_side"), ("robot", "side_by_side"),
                                        ("world", "overlay")], ids=lambda p: "-".join(p))
def pair(request, cf):
    """(view, figure dict, still index, kaleido pixels, Pillow pixels, plot rects) at
    mid-animation."""
    view, layout = request.param
    fig = figures.topdown_animation(cf, view=view, layout=layout).to_dict()
    states = export.animation_frames(fig)
    k = len(states) // 2
    w, h = fig["layout"]["width"], fig["layout"]["height"]
    assert raster.unsupported(fig) is None
    pillow = np.asarray(raster.frame_renderer(fig, states, width=w, height=h)(k)).astype(int)
    kaleido = rgb(export.figure_to_bytes(states[k], "png", scale=1))
    axes = raster_layout.resolve(states[k], w, h).axes
    rects = [(axes[x].offset, axes[y].offset, axes[x].offset + axes[x].length,
              axes[y].offset + axes[y].length) for x, y in (("x", "y"), ("x2", "y2"))
             if x in axes]
    return view, fig, k, kaleido, pillow, rects


def test_same_size(pair):
    _, fig, _, kaleido, pillow, _ = pair
    assert kaleido.shape == pillow.shape == (fig["layout"]["height"], fig["layout"]["width"], 3)


def test_robot_at_the_same_pixel_in_each_panel(pair, cf):
    view, fig, k, kaleido, pillow, rects = pair
    for x0, y0, x1, y1 in rects:
        sl = np.s_[int(y0):int(y1), int(x0):int(x1)]
        centres = []
        for img in (kaleido, pillow):
            ys, xs = np.nonzero(near(img[sl], COLORS["robot"], 25))
            assert len(xs) > 30, "no robot marker found"
            centres.append((xs.mean() + x0, ys.mean() + y0))
        (kx, ky), (px, py) = centres
        assert abs(kx - px) <= 1.5 and abs(ky - py) <= 1.5, (view, centres)
    # and where the data says: the robot view keeps it at the centre
    if view == "robot":
        x0, y0, x1, y1 = rects[-1]
        assert abs(kx - (x0 + x1) / 2) < 12 and abs(ky - (y0 + y1) / 2) < 20


def test_map_pixels_agree(pair):
    view, _, _, kaleido, pillow, rects = pair
    for x0, y0, x1, y1 in rects:
        # inside by 2 px: plotly and Pillow may round the plot area's edge differently
        sl = np.s_[int(y0) + 2:int(y1) - 2, int(x0) + 2:int(x1) - 2]
        k_occ, p_occ = kaleido[sl].sum(axis=2) < 60, pillow[sl].sum(axis=2) < 60  # obstacles
        assert k_occ.sum() > 500
        assert (k_occ & p_occ).sum() / (k_occ | p_occ).sum() >= 0.97
        if view == "robot":  # grey beyond the map crop
            grey = blend("#808080", 0.35)
            k_out, p_out = near(kaleido[sl], grey, 12), near(pillow[sl], grey, 12)
            assert k_out.sum() > 500
            assert (k_out & p_out).sum() / (k_out | p_out).sum() >= 0.95
        # everything else is white in both, up to the moving parts
        k_white, p_white = kaleido[sl].min(axis=2) > 245, pillow[sl].min(axis=2) > 245
        assert (k_white & p_white).sum() / (k_white | p_white).sum() >= 0.97


def test_whole_frame_agrees(pair):
    """Beyond the marks: titles, ticks, legend, annotations - under 2 % of the pixels differ
    by more than 40 of 255 (text edges, and the legend's symbols, which keep the first
    still's marker angles while kaleido's still shows this one's)."""
    _, _, _, kaleido, pillow, _ = pair
    d = np.abs(kaleido - pillow).max(axis=2)
    assert (d > 40).mean() < 0.02 and d.mean() < 3, ((d > 40).mean(), d.mean())


def test_legend_colours_and_order(pair):
    """The overlay's legend wraps to two rows (as plotly.js wraps it)."""
    _, _, _, kaleido, pillow, rects = pair
    top = int(rects[0][1])
    band = np.s_[32:top - 25, :600]  # the legend rows: below the title, above the subplot titles
    colours = [blend(COLORS["goal"], 0.6), COLORS["pedestrian"], COLORS["follower"],
               COLORS["robot"]]
    order = []
    for img in (kaleido, pillow):
        xs = []
        for c in colours:
            hits = np.nonzero(near(img[band], c, 25))[1]
            assert len(hits) >= 10, c
            xs.append(hits.mean())
        order.append(list(np.argsort(xs)))
    assert order[0] == order[1]
    if len(rects) == 2:
        assert order[0] == [0, 1, 2, 3]  # goal, pedestrians, follower, robot


def test_every_still_carries_its_time(cf):
    fig = figures.topdown_animation(cf)
    states = export.animation_frames(fig, max_frames=5)
    labels = [[a for a in s["layout"]["annotations"] if a.get("name") == "time"]
              for s in states]
    assert [len(x) for x in labels] == [1] * 5
    t = cf.frames["t"].to_numpy() - cf.frames["t"].iloc[0]
    kept = export_animation._frame_indices(len(t), 5)
    assert [x[0]["text"] for x in labels] == [f"t = {t[i]:.1f} s" for i in kept]
    # drawn: the label's corner differs between the first and the last frame
    d = fig.to_dict()
    render = raster.frame_renderer(d, export.animation_frames(d), width=1100, height=720)
    first, last = np.asarray(render(0)), np.asarray(render(len(d["frames"]) - 1))
    corner = np.s_[570:720, 900:1100]
    assert (first[corner] != last[corner]).any()


def test_gif_frames_show_time_and_realised_p(cf):
    gif = export.animation_to_bytes(figures.topdown_animation(cf), "gif", max_frames=3)
    with Image.open(io.BytesIO(gif)) as im:
        assert im.n_frames == 3
        frames = []
        for i in range(3):
            im.seek(i)
            frames.append(np.asarray(im.convert("RGB")).astype(int))
    # (tolerance 60: the GIF's shared 255-colour palette moves colours a little)
    teal = [near(f[40:100, 600:], COLORS["counterfactual"], 60).sum() for f in frames]
    assert min(teal) > 50  # the realised P, teal, above the counterfactual panel in each
    assert (frames[0][570:, 900:] != frames[-1][570:, 900:]).any()  # the time changes


def test_realised_probability_prefers_the_counterfactuals_own(cf):
    """``Counterfactual.realised_probability`` where there is one, else the smallest of
    ``probabilities`` over the target's outcomes (NaN: not known; works with and without
    that attribute)."""
    own = copy.copy(cf)
    object.__setattr__(own, "realised_probability", 0.4242)
    assert figures.realised_probability(own) == 0.4242
    fig = figures.topdown_animation(own)
    assert [a.text for a in fig.layout.annotations if a.name == "realised P"] == [
        f"realised P({cf.target} high) = 0.42"]
    without = copy.copy(cf)
    object.__setattr__(without, "realised_probability", float("nan"))  # not known
    fallback = min(v for o, v in cf.probabilities.items() if cf.target in (o, "both"))
    assert figures.realised_probability(without) == fallback
    fig = figures.topdown_animation(without)
    assert [a.text for a in fig.layout.annotations if a.name == "realised P"] == [
        f"realised P({cf.target} high) = {fallback:.2f}"]


def test_auto_uses_pillow_and_falls_back_to_kaleido(cf, monkeypatch):
    fig = figures.topdown_animation(cf)
    d = fig.to_dict()
    states = export.animation_frames(d, max_frames=2)
    _, used = export_animation._frame_source(d, states, 1100, 720, 1.0, "auto")
    assert used == "pillow"
    d["layout"]["xaxis"]["automargin"] = True
    with pytest.raises(export_exceptions.ConfigError, match="automargin"):
        export_animation._frame_source(d, states, 1100, 720, 1.0, "pillow")
    calls = []

    def fake_kaleido(items, **kw):  # records the batch instead of starting Chromium
        calls.append(len(items))
        return [b""] * len(items)

    monkeypatch.setattr(export_animation, "figures_to_bytes", fake_kaleido)
    monkeypatch.setattr(export_render, "figures_to_bytes", fake_kaleido)
    monkeypatch.setattr(export_report, "figures_to_bytes", fake_kaleido)
    _, used = export_animation._frame_source(d, states, 1100, 720, 1.0, "auto")
    assert used == "kaleido" and calls == [2]


def test_pillow_frames_are_faster_than_kaleido_frames(cf):
    """The point of drawing them (benchmarks/README.md: ~7-10x for a whole GIF). Relative,
    in one process, so a busy machine slows both."""
    import time

    d = figures.topdown_animation(cf).to_dict()
    states = export.animation_frames(d, max_frames=4)
    export.figure_to_bytes(states[0], "png", scale=1)  # the server runs before timing
    t0 = time.perf_counter()
    render = raster.frame_renderer(d, states, width=1100, height=720)
    for k in range(len(states)):
        render(k)
    pillow = time.perf_counter() - t0
    t0 = time.perf_counter()
    export.figures_to_bytes([(s, "png") for s in states], scale=1)
    kaleido = time.perf_counter() - t0
    assert kaleido > 2 * pillow, (pillow, kaleido)
