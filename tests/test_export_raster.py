"""The explanation bundle's PNG figures drawn with Pillow (causalnav.export.raster) against
kaleido's render of the same figure dicts: the layout plotly.js computes (from kaleido's SVG:
plot areas, tick labels, legend, colorbar, text widths), the pixels (on white and on a dark
page, so transparency counts), the renderer choice and its fallback."""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np
import plotly.graph_objects as go
import pytest
from PIL import Image

from causalnav import ConfigError, explain_sample, load_bundle, load_model
from causalnav import export
from causalnav.export import raster
from causalnav.export import render as export_render
from causalnav.export.raster.layout import resolve
from causalnav.export.raster.text import font_file, text_width
from causalnav.figures import apply_style

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "assets" / "robot_following_sim.model.json"
BUNDLE = ROOT / "assets" / "robot_following_sim"
SAMPLE, EPS, M = "P01_S48", 0.8, 2
NAMES = ("dag", "cpd_competence", "search", "clusters_robot_pos_change",
         "clusters_robot_rotation_change")
DARK = (14, 17, 23)  # Streamlit's dark page


@pytest.fixture(scope="module")
def figs():
    model, bundle = load_model(MODEL), load_bundle(BUNDLE)
    exp = explain_sample(model, bundle, SAMPLE, epsilon=EPS, min_support=M)
    assert exp.status == "solved"
    out = {name: fig.to_dict() for name, fig in export.bundle_figures(model, exp).items()}
    assert tuple(out) == NAMES
    return out


@pytest.fixture(scope="module")
def kaleido_pngs(figs):
    pngs = export.figures_to_bytes([(figs[n], "png") for n in NAMES], renderer="kaleido")
    return dict(zip(NAMES, pngs))


@pytest.fixture(scope="module")
def kaleido_svgs(figs):
    svgs = export.figures_to_bytes([(figs[n], "svg") for n in NAMES])
    return {n: re.sub(r' style="[^"]*"', "", s.decode()) for n, s in zip(NAMES, svgs)}


def flat(png: bytes, background=(255, 255, 255)) -> np.ndarray:
    im = Image.open(io.BytesIO(png)).convert("RGBA")
    under = Image.new("RGBA", im.size, background + (255,))
    return np.asarray(Image.alpha_composite(under, im).convert("RGB")).astype(int)


def disagreement(a: bytes, b: bytes, background) -> tuple[float, float]:
    """(mean |difference|, share of pixels differing by more than 40 in some channel)."""
    d = np.abs(flat(a, background) - flat(b, background)).max(axis=2)
    return float(d.mean()), float((d > 40).mean())


def size_of(fig: dict) -> tuple[int, int]:
    layout = fig["layout"]
    return int(layout.get("width") or 700), int(layout.get("height") or 500)


# --- the layout: plotly.js's, read back from kaleido's SVG ------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_supported(figs, name):
    assert raster.unsupported(figs[name]) is None


@pytest.mark.parametrize("name", NAMES)
def test_plot_areas_match_plotly(figs, kaleido_svgs, name):
    """Every subplot's background rectangle (after automargin, colorbar and legend pushes)
    where plotly.js put it, to the pixel."""
    res = resolve(figs[name], *size_of(figs[name]))
    got = sorted((round(ax.offset), round(ay.offset), round(ax.length), round(ay.length))
                 for ax, ay in ((res.axes[x], res.axes[y]) for x, y in res.subplots))
    svg = re.findall(r'<rect class="bg" x="([\d.]+)" y="([\d.]+)" width="([\d.]+)" '
                     r'height="([\d.]+)"/>', kaleido_svgs[name])
    want = sorted(tuple(round(float(v)) for v in r) for r in svg[:len(got)])
    assert got == want


@pytest.mark.parametrize("name", NAMES)
def test_tick_labels_match_plotly(figs, kaleido_svgs, name):
    """Tick texts (automatic steps, decimals, minus signs) and their anchor points."""
    from causalnav.export.raster.axes import tick_labels

    res = resolve(figs[name], *size_of(figs[name]))
    got = sorted((lab["text"], round(lab["x"] if a[0] == "y" else lab["y"], 1))
                 for a, ax in res.axes.items() for lab in tick_labels(res, ax))
    svg = kaleido_svgs[name]
    want = []
    for m in re.finditer(r'<g class="([xy]\d*)tick"><text text-anchor="\w+" x="([\d.]+)" '
                         r'y="([\d.]+)"[^>]*>([^<]*)</text>', svg):
        want.append((m[4], round(float(m[2]) if m[1][0] == "y" else float(m[3]), 1)))
    assert got == sorted(want)


def test_text_widths_are_chromiums(kaleido_svgs, figs):
    """Legend items sit where plotly.js put them: their widths are Chromium's text boxes."""
    res = resolve(figs["search"], *size_of(figs["search"]))
    got = [(it["name"], res.legend["x"] + it["_x"]) for it in res.legend["items"]]
    svg = kaleido_svgs["search"]
    lx, ly = (float(v) for v in re.search(r'class="legend"[^>]*translate\(([\d.]+),([\d.]+)\)',
                                           svg).groups())
    groups = re.findall(r'<g class="groups" transform="(?:translate\(([\d.]+),[\d.]+\))?">'
                        r'<g class="traces"[^>]*><text class="legendtext"[^>]*>([^<]*)<', svg)
    want = [(text, lx + float(x or 0)) for x, text in groups]
    assert [n for n, _ in got] == [n for n, _ in want]
    assert np.abs(np.array([x for _, x in got]) - [x for _, x in want]).max() < 0.25
    path = font_file("Inter, 'Helvetica Neue', Arial, sans-serif")
    assert Path(path).name == "LiberationSans-Regular.ttf"  # Arial's metric twin
    assert abs(text_width("frontier", path, 14) - 43.91) < 0.05  # 'r' ink past its advance


def test_colorbar_matches_plotly(figs, kaleido_svgs):
    res = resolve(figs["cpd_competence"], 700, 560)
    (cb,) = res.colorbars
    svg = kaleido_svgs["cpd_competence"]
    fill = re.search(r'<g class="cbfills" transform="translate\(0,([\d.]+)\)"><rect [^>]*'
                     r'x="([\d.]+)" y="[\d.]+" width="([\d.]+)" height="([\d.]+)"', svg)
    top, x, w, h = (float(v) for v in fill.groups())
    l, t, _, _ = res.size
    assert cb["bar"] == pytest.approx((l + x, t + top, l + x + w, t + top + h), abs=0.5)
    assert [txt for txt, _, _ in cb["labels"]] == ["0", "0.2", "0.4", "0.6", "0.8", "1"]


# --- the pixels -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def pillow_pngs(figs):
    return {n: raster.figure_png(figs[n], scale=2) for n in NAMES}


@pytest.mark.parametrize("name", NAMES)
def test_same_png_shape_and_transparency(figs, pillow_pngs, kaleido_pngs, name):
    w, h = size_of(figs[name])
    for png in (pillow_pngs[name], kaleido_pngs[name]):
        im = Image.open(io.BytesIO(png))
        assert (im.format, im.mode, im.size) == ("PNG", "RGBA", (2 * w, 2 * h))
    a = np.asarray(Image.open(io.BytesIO(pillow_pngs[name])))[..., 3]
    b = np.asarray(Image.open(io.BytesIO(kaleido_pngs[name])))[..., 3]
    # the transparent paper stays transparent wherever kaleido's is
    assert ((a == 0) == (b == 0)).mean() > 0.98


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("background", [(255, 255, 255), DARK], ids=["white", "dark"])
def test_pixels_match_kaleido(pillow_pngs, kaleido_pngs, name, background):
    """On a white and a dark page: under 1.5 % of the pixels differ visibly (more than 40
    of 255 in a channel) - anti-aliased text edges, mostly; the measured worst is ~0.7 %."""
    mean, share = disagreement(pillow_pngs[name], kaleido_pngs[name], background)
    assert share < 0.015 and mean < 2.5, (mean, share)


def test_the_pixel_check_sees_a_small_shift(figs, kaleido_pngs):
    """The comparison above is not vacuous: the DAG drawn 3 px too far right fails it."""
    moved = dict(figs["dag"], layout={**figs["dag"]["layout"],
                                      "margin": {"l": 23, "r": 17, "t": 70, "b": 20}})
    mean, share = disagreement(raster.figure_png(moved, scale=2), kaleido_pngs["dag"],
                               (255, 255, 255))
    assert share > 0.015


def test_pillow_is_faster_than_kaleido(figs):
    """Why the bundle draws its PNGs with Pillow: a process that exports them has to start
    Chromium first (relative, in one process, so a busy machine slows both; with the
    server already running kaleido is about as fast as Pillow - ~0.4 s a figure each)."""
    import time

    t0 = time.perf_counter()
    for n in NAMES:
        raster.figure_png(figs[n], scale=2)
    pillow = time.perf_counter() - t0
    export_render._stop_server()
    t0 = time.perf_counter()
    export.figures_to_bytes([(figs[n], "png") for n in NAMES], renderer="kaleido")
    kaleido = time.perf_counter() - t0
    assert kaleido > 1.5 * pillow, (pillow, kaleido)


# --- choosing the renderer --------------------------------------------------------------------

def bar_chart() -> dict:
    return apply_style(go.Figure(go.Bar(x=[1, 2], y=[3, 4]))).to_dict()


def test_auto_draws_what_pillow_covers_and_sends_the_rest_to_kaleido(figs, monkeypatch):
    calls = []

    def fake_server(fn, specs, **kw):  # records the batch instead of starting Chromium
        calls.append(len(specs))
        for spec in specs:
            Path(spec["path"]).write_bytes(b"kaleido")

    monkeypatch.setattr(export_render, "_call_server", fake_server)
    assert raster.unsupported(bar_chart()) == "trace type 'bar'"
    out = export_render.render_figures([(figs["search"], "png"), (bar_chart(), "png")],
                                       renderer="auto")
    assert [who for _, who in out] == ["pillow", "kaleido"] and calls == [1]
    assert out[0][0][:8] == b"\x89PNG\r\n\x1a\n" and out[1][0] == b"kaleido"
    assert export_render.needs_browser([(figs["search"], "png")], renderer="auto") is False
    assert export_render.needs_browser([(figs["search"], "svg")], renderer="auto") is True
    assert export_render.needs_browser([(bar_chart(), "png")], renderer="auto") is True
    with pytest.raises(ConfigError, match="renderer='pillow' cannot draw this figure"):
        export.figure_to_bytes(bar_chart(), "png", renderer="pillow")
    with pytest.raises(ConfigError, match="renderer='crayon'"):
        export.figure_to_bytes(bar_chart(), "png", renderer="crayon")


@pytest.mark.parametrize("change, reason", [
    ({"legend": {"orientation": "v"}}, "horizontal legend"),
    ({"xaxis": {"type": "log"}}, "linear axes"),
    ({"xaxis": {"tickvals": [1, 2]}}, "tickvals"),
    ({"annotations": [{"text": "<i>x</i>", "showarrow": False}]}, "markup <i>"),
    ({"font": {"family": "No Such Font"}}, "no installed font"),
    ({"width": 130}, "under 64 px"),
])
def test_unsupported_says_why(figs, change, reason):
    fig = dict(figs["search"], layout={**figs["search"]["layout"], **change})
    assert reason in (raster.unsupported(fig) or "")
