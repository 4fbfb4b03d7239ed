"""GIF/MP4 frames painted with Pillow (causalnav.export.raster) against kaleido's render of
the same still: robot pixel position, map pixels, legend colours, the whole frame; the time
label and realised P. (Speed: benchmarks/export_bench.py, ``topdown_frames``.)"""

from __future__ import annotations

import copy
import io
from pathlib import Path

import numpy as np
import pytest
from cf_support import default_counterfactual
from PIL import Image

from causalnav import exceptions as export_exceptions
from causalnav import export, figures
from causalnav.export import animation as export_animation
from causalnav.export import raster
from causalnav.export import render as export_render
from causalnav.export import report as export_report
from causalnav.export.raster.layout import frame_layout
from causalnav.export.raster.paint import rgba as paint_rgba
from causalnav.figures import COLORS

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "assets" / "robot_following_sim.model.json"
BUNDLE = ROOT / "assets" / "robot_following_sim"
SAMPLE, EPS, M = "P01_S48", 0.8, 2


@pytest.fixture(scope="module")
def cf():
    return default_counterfactual(SAMPLE, EPS, M)


def rgb(png: bytes) -> np.ndarray:
    im = Image.open(io.BytesIO(png)).convert("RGBA")
    white = Image.new("RGBA", im.size, (255, 255, 255, 255))
    return np.asarray(Image.alpha_composite(white, im).convert("RGB")).astype(int)


def near(img: np.ndarray, color: str, tol: float = 30.0) -> np.ndarray:
    target = np.array(paint_rgba(color)[:3])
    return np.linalg.norm(img - target, axis=2) <= tol


def blend(color: str, opacity: float) -> str:
    r, g, b, _ = paint_rgba(color)
    return "#" + "".join(f"{round(opacity * c + (1 - opacity) * 255):02x}" for c in (r, g, b))


@pytest.fixture(
    scope="module",
    params=[("world", "side_by_side"), ("robot", "side_by_side"), ("world", "overlay")],
    ids=lambda p: "-".join(p),
)
def pair(request, cf):
    """(view, figure dict, still index, kaleido pixels, Pillow pixels, plot rects) at
    mid-animation."""
    view, layout = request.param
    fig = figures.topdown_animation(cf, view=view, layout=layout).to_dict()
    states = export.animation_frames(fig)
    k = len(states) // 2
    w, h = fig["layout"]["width"], fig["layout"]["height"]
    assert raster.unsupported(fig) is None
    pillow = np.asarray(raster.frame_renderer(states, width=w, height=h)(k)).astype(int)
    kaleido = rgb(export.figure_to_bytes(states[k], "png", scale=1))
    frame = frame_layout(states[k], w, h)
    rects = [frame.rect(key) for key in (("x", "y"), ("x2", "y2")) if key[0] in frame.axes]
    return view, fig, k, kaleido, pillow, rects


def test_same_size(pair):
    _, fig, _, kaleido, pillow, _ = pair
    assert kaleido.shape == pillow.shape == (fig["layout"]["height"], fig["layout"]["width"], 3)


def test_robot_at_the_same_pixel_in_each_panel(pair, cf):
    view, fig, k, kaleido, pillow, rects = pair
    for x0, y0, x1, y1 in rects:
        sl = np.s_[int(y0) : int(y1), int(x0) : int(x1)]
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
        sl = np.s_[int(y0) + 2 : int(y1) - 2, int(x0) + 2 : int(x1) - 2]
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


def outside_the_legend(pair, pillow) -> np.ndarray:
    """Per pixel, the largest channel difference to kaleido's still, outside the legend box
    (whose symbols keep the first still's marker angles, as plotly.js keeps its legend
    while an animation plays; kaleido's still shows this one's)."""
    _, fig, k, kaleido, _, _ = pair
    leg = frame_layout(
        export.animation_frames(fig)[k], fig["layout"]["width"], fig["layout"]["height"]
    ).legend
    d = np.abs(kaleido - pillow).max(axis=2)
    keep = np.ones(d.shape, bool)
    keep[
        int(leg["y"]) : int(np.ceil(leg["y"] + leg["height"])),
        int(leg["x"]) : int(np.ceil(leg["x"] + leg["width"])),
    ] = False
    return d[keep]


def test_whole_frame_agrees(pair):
    """Beyond the marks: titles, ticks, annotations - under 1.25 % of the pixels differ by
    more than 40 of 255, mean difference under 1.25 (measured: 0.5-0.9 %, 0.80-1.02: text
    edges, FreeType in Pillow against FreeType in Skia)."""
    d = outside_the_legend(pair, pair[4])
    assert (d > 40).mean() < 0.0125 and d.mean() < 1.25, ((d > 40).mean(), d.mean())


def test_the_whole_frame_check_sees_a_one_pixel_shift(pair):
    """The check above is not vacuous: the same still painted 1 px to the right (margins
    l + 1, r - 1) fails it."""
    _, fig, k, _, _, _ = pair
    moved = copy.deepcopy(fig)
    margin = moved["layout"]["margin"]
    margin.update(l=margin["l"] + 1, r=margin["r"] - 1)
    w, h = fig["layout"]["width"], fig["layout"]["height"]
    render = raster.frame_renderer(export.animation_frames(moved), width=w, height=h)
    d = outside_the_legend(pair, np.asarray(render(k)).astype(int))
    assert (d > 40).mean() >= 0.0125 or d.mean() >= 1.25, ((d > 40).mean(), d.mean())


def test_texts_are_painted_where_kaleido_paints_them(pair):
    """Each text band - the title, tick labels, axis titles (the y title turned), the time
    label - inked over the same box (its dark pixels' extent within 1.5 px) and about as
    much (the sum of darkness within 25 %: FreeType in Pillow hints glyphs unlike Skia), all
    outside the legend box (whose symbols differ by design)."""
    _, fig, k, kaleido, pillow, rects = pair
    w, h = fig["layout"]["width"], fig["layout"]["height"]
    leg = frame_layout(export.animation_frames(fig)[k], w, h).legend
    left, top, bottom = rects[0][0], rects[0][1], rects[0][3]
    bands = {
        "title": (0, 0, w, 32),
        "y ticks": (left - 30, top, left - 3, bottom),
        "y title": (0, top, left - 30, bottom),
        "time": (w - 150, bottom + 50, w, h),
    }
    for i, (x0, _, x1, _) in enumerate(rects):
        bands[f"x ticks {i}"] = (x0, bottom + 3, x1, bottom + 30)
        bands[f"x title {i}"] = (x0, bottom + 40, x1, bottom + 80)
    ink = {}
    for name, img in (("kaleido", kaleido), ("pillow", pillow)):
        dark = 255 - img.min(axis=2)
        dark[
            int(leg["y"]) : int(leg["y"] + leg["height"]) + 1,
            int(leg["x"]) : int(leg["x"] + leg["width"]) + 1,
        ] = 0
        for band, (x0, y0, x1, y1) in bands.items():
            part = dark[int(y0) : int(y1), int(x0) : int(x1)]
            ys, xs = np.nonzero(part > 75)
            ink[name, band] = (
                (part.sum(), xs.min() + x0, ys.min() + y0, xs.max() + x0, ys.max() + y0)
                if len(xs)
                else (0,)
            )
    for band in bands:
        (sk, *bk), (sp, *bp) = ink["kaleido", band], ink["pillow", band]
        assert sk > 2000 and abs(sp - sk) <= 0.25 * sk, (band, sk, sp)
        assert np.abs(np.subtract(bk, bp)).max() <= 1.5, (band, bk, bp)


def test_legend_colours_and_order(pair):
    """The overlay's legend wraps to two rows (as plotly.js wraps it)."""
    _, _, _, kaleido, pillow, rects = pair
    top = int(rects[0][1])
    band = np.s_[32 : top - 25, :600]  # the legend rows: below the title, above the subplot titles
    colours = [
        blend(COLORS["goal"], 0.6),
        COLORS["pedestrian"],
        COLORS["follower"],
        COLORS["robot"],
    ]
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
    labels = [[a for a in s["layout"]["annotations"] if a.get("name") == "time"] for s in states]
    assert [len(x) for x in labels] == [1] * 5
    t = cf.frames["t"].to_numpy() - cf.frames["t"].iloc[0]
    kept = export_animation._frame_indices(len(t), 5)
    assert [x[0]["text"] for x in labels] == [f"t = {t[i]:.1f} s" for i in kept]
    # drawn: the label's corner differs between the first and the last frame
    d = fig.to_dict()
    render = raster.frame_renderer(export.animation_frames(d), width=1100, height=720)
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
        f"realised P({cf.target} high) = 0.42"
    ]
    without = copy.copy(cf)
    object.__setattr__(without, "realised_probability", float("nan"))  # not known
    fallback = min(v for o, v in cf.probabilities.items() if cf.target in (o, "both"))
    assert figures.realised_probability(without) == fallback
    fig = figures.topdown_animation(without)
    assert [a.text for a in fig.layout.annotations if a.name == "realised P"] == [
        f"realised P({cf.target} high) = {fallback:.2f}"
    ]


def test_auto_uses_pillow_and_falls_back_to_kaleido(cf, monkeypatch):
    fig = figures.topdown_animation(cf)
    d = fig.to_dict()
    states = export.animation_frames(d, max_frames=2)
    _, used = export_animation._frame_source(d, states, 1100, 720, 1.0, "auto")
    assert used == "pillow"
    d["layout"]["xaxis"]["automargin"] = True
    with pytest.raises(export_exceptions.ConfigError, match="stamp does not match"):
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


@pytest.mark.parametrize(
    "part, value",
    [("margin", {"l": None}), ("legend", {"y": "x"}), ("paper_bgcolor", "notacolor")],
)
def test_a_raw_dict_plotly_would_refuse_goes_to_kaleido(cf, monkeypatch, part, value):
    """Values plotly's validators refuse can reach the painter only in a raw dict, changed
    after topdown_animation stamped it: its frames go to kaleido (renderer='pillow' names
    why), never into the painter."""
    d = figures.topdown_animation(cf).to_dict()
    layout = d["layout"]
    layout[part] = {**layout.get(part, {}), **value} if isinstance(value, dict) else value
    states = export.animation_frames(d, max_frames=2)
    calls = []

    def fake_kaleido(items, **kw):
        calls.append(len(items))
        return [b""] * len(items)

    monkeypatch.setattr(export_animation, "figures_to_bytes", fake_kaleido)
    monkeypatch.setattr(raster, "frame_renderer", None)  # never reached
    _, used = export_animation._frame_source(d, states, 1100, 720, 1.0, "auto")
    assert used == "kaleido" and calls == [2]
    with pytest.raises(export_exceptions.ConfigError, match="stamp does not match"):
        export_animation._frame_source(d, states, 1100, 720, 1.0, "pillow")


def test_a_raw_dict_with_a_bad_margin_still_becomes_a_gif(cf):
    d = figures.topdown_animation(cf).to_dict()
    d["layout"]["margin"]["l"] = None  # plotly.js falls back to its default margin
    gif = export.animation_to_bytes(d, "gif", max_frames=2)
    assert gif[:6] in (b"GIF87a", b"GIF89a")
