"""The frame painter's layout (causalnav.export.raster) against plotly.js's, read from
kaleido's SVG of the same top-down still: plot areas, tick labels, axis titles, the title,
annotation boxes, legend items; text measured by Pillow's FreeType against Chromium's; what
the painter refuses, and why."""

from __future__ import annotations

import copy
import io
import re
from pathlib import Path

import numpy as np
import plotly.graph_objects as go
import pytest
from cf_support import default_counterfactual

from causalnav import (
    export,
    figures,
)
from causalnav.export import raster
from causalnav.export.raster.layout import (
    annotation_box,
    axis_title,
    frame_layout,
    tick_labels,
)
from causalnav.export.raster.text import font_file, measure
from causalnav.figures import apply_style

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "assets" / "robot_following_sim.model.json"
BUNDLE = ROOT / "assets" / "robot_following_sim"
SAMPLE, EPS, M = "P01_S48", 0.8, 2
VARIANTS = [("world", "side_by_side"), ("robot", "side_by_side"), ("world", "overlay")]


@pytest.fixture(scope="module")
def cf():
    return default_counterfactual(SAMPLE, EPS, M)


@pytest.fixture(scope="module", params=VARIANTS, ids=lambda p: "-".join(p))
def still(request, cf):
    """(animated figure dict, its mid-animation still, kaleido's SVG of that still)."""
    view, layout = request.param
    fig = figures.topdown_animation(cf, view=view, layout=layout).to_dict()
    states = export.animation_frames(fig)
    state = states[len(states) // 2]
    svg = export.figure_to_bytes(state, "svg").decode()
    return fig, state, re.sub(r' style="[^"]*"', "", svg)


def geometry(fig: dict, state: dict):
    return frame_layout(state, fig["layout"]["width"], fig["layout"]["height"])


def floats(text: str) -> list[float]:
    return [float(v) for v in re.findall(r"-?[\d.]+(?:e-?\d+)?", text)]


def test_the_painter_covers_every_topdown_animation(still):
    fig, _, _ = still
    assert raster.unsupported(fig) is None


def test_plot_areas_are_plotlys(still):
    """The margins, the domains and the scaleanchor shrink put every plot area where
    plotly.js does, to a hundredth of a pixel."""
    fig, state, svg = still
    frame = geometry(fig, state)
    got = sorted(frame.rect(key) for key in frame.subplots)
    rects = re.findall(
        r'<rect class="bg" x="([\d.]+)" y="([\d.]+)" width="([\d.]+)" '
        r'height="([\d.]+)"/>',
        svg,
    )[: len(got)]
    want = sorted((x, y, x + w, y + h) for x, y, w, h in (map(float, r) for r in rects))
    assert np.allclose(got, want, atol=0.01), (got, want)


def test_tick_labels_are_plotlys(still):
    """The figure's tick texts, anchored where plotly.js anchors them (0.01 px)."""
    fig, state, svg = still
    frame = geometry(fig, state)
    got = sorted(
        (text, round(x, 2), round(y, 2))
        for ax in frame.axes.values()
        for x, y, text, _ in tick_labels(frame, ax)
    )
    want = []
    for m in re.finditer(
        r'<g class="([xy])\d*tick"><text text-anchor="\w+" x="([-\d.]+)" '
        r'y="([-\d.]+)" transform="translate\(([-\d.]+),([-\d.]+)\)">([^<]*)<',
        svg,
    ):
        x, y = float(m[2]) + float(m[4]), float(m[3]) + float(m[5])
        want.append((m[6], round(x, 2), round(y, 2)))
    assert len(got) >= 6 and got == sorted(want)


def test_axis_titles_and_title_are_plotlys(still):
    fig, state, svg = still
    frame = geometry(fig, state)
    for a, ax in frame.axes.items():
        m = re.search(rf'<text class="{a}title"[^>]* x="([-\d.]+)" y="([-\d.]+)"', svg)
        if ax.spec["title"].get("text"):
            assert axis_title(frame, ax) == pytest.approx((float(m[1]), float(m[2])), abs=0.01)
        else:
            assert m is None
    x, y = (float(v) for v in re.search(r'class="gtitle" x="([\d.]+)" y="([\d.]+)"', svg).groups())
    title = fig["layout"]["title"]
    assert (x, y) == pytest.approx(
        ((title.get("x") or 0.01) * frame.width, (1 - title["y"]) * frame.height)
    )


def test_annotation_boxes_are_plotlys(still):
    """Each annotation's box (from its text's FreeType size) within a pixel of Chromium's,
    its text's baseline within half a pixel and its centre within one (a box anchored by
    its right edge moves its text by the difference of the two widths, rounded to a
    pixel)."""
    fig, state, svg = still
    frame = geometry(fig, state)
    boxes = re.findall(
        r'<g class="cursor-pointer" transform="translate\(([-\d.]+),([-\d.]+)\)">'
        r'<rect class="bg" x="0.5" y="0.5" width="([\d.]+)" height="([\d.]+)"/>'
        r'<text class="annotation-text" text-anchor="middle" x="([\d.]+)" '
        r'y="([\d.]+)"',
        svg,
    )
    annotations = state["layout"]["annotations"]
    assert len(boxes) == len(annotations) >= 3
    for ann, (x, y, w, h, tx, ty) in zip(annotations, boxes):
        (left, top, right, bottom), cx, base = annotation_box(frame, ann)
        x, y, w, h, tx, ty = map(float, (x, y, w, h, tx, ty))
        assert np.allclose((left, top, right, bottom), (x, y, x + w + 1, y + h + 1), atol=1), ann
        assert abs(cx - (x + tx)) <= 1.0 and abs(base - (y + ty)) <= 0.5, ann["text"]


def test_legend_items_are_plotlys(still):
    """Items in plotly.js's order, rows and columns; x within a pixel (the text widths are
    FreeType's, Chromium's differ by fractions of a pixel), y exact."""
    fig, state, svg = still
    leg = geometry(fig, state).legend
    lx, ly = floats(re.search(r'class="legend"[^>]*translate\(([^)]*)\)', svg)[1])
    items = re.findall(
        r'<g class="groups" transform="(?:translate\(([\d.]+),([\d.]+)\))?">'
        r'<g class="traces" transform="translate\(0,([\d.]+)\)"><text '
        r'class="legendtext"[^>]*>([^<]*)<',
        svg,
    )
    want = [
        (name, lx + float(gx or 0), ly + float(gy or 0) + float(ty)) for gx, gy, ty, name in items
    ]
    got = [(it["name"], leg["x"] + it["_x"], leg["y"] + it["_y"]) for it in leg["items"]]
    assert [n for n, _, _ in got] == [n for n, _, _ in want]
    assert np.abs(np.array([x for _, x, _ in got]) - [x for _, x, _ in want]).max() <= 1.0
    assert [y for _, _, y in got] == pytest.approx([y for _, _, y in want], abs=0.01)


def test_text_sizes_are_freetypes_and_near_chromiums(still):
    """Pillow's FreeType measures (not a parser of the font file): Arial is Liberation
    Sans, as fontconfig gives it to Chromium, and the widths Chromium centred the
    annotations by agree within half a pixel."""
    fig, state, svg = still
    family = fig["layout"]["template"]["layout"]["font"]["family"]
    assert Path(font_file(family)).name == "LiberationSans-Regular.ttf"
    assert Path(font_file("'No Such Font', sans-serif")).name == "DejaVuSans.ttf"
    frame = geometry(fig, state)
    centres = [
        float(v)
        for v in re.findall(
            r'<text class="annotation-text" text-anchor="middle" '
            r'x="([\d.]+)"',
            svg,
        )
    ]
    for ann, centre in zip(state["layout"]["annotations"], centres):
        font = {**frame.font, **(ann.get("font") or {})}
        chromium = 2 * (centre - 2)  # the text's centre sits border + pad (2 px) in
        assert abs(measure(ann["text"], font).width - chromium) <= 0.5, ann["text"]


def test_another_size_keeps_one_scale(cf):
    """At a size the figure was not laid out for, the scaleanchor rule still puts the plot
    areas where plotly.js does."""
    fig = figures.topdown_animation(cf).to_dict()
    state = export.animation_frames(fig, max_frames=2)[0]
    assert raster.unsupported(fig, 800, 520) is None
    frame = frame_layout(state, 800, 520)
    svg = re.sub(
        r' style="[^"]*"', "", export.figure_to_bytes(state, "svg", width=800, height=520).decode()
    )
    rects = re.findall(
        r'<rect class="bg" x="([\d.]+)" y="([\d.]+)" width="([\d.]+)" '
        r'height="([\d.]+)"/>',
        svg,
    )[:2]
    want = sorted((x, y, x + w, y + h) for x, y, w, h in (map(float, r) for r in rects))
    assert np.allclose(sorted(frame.rect(k) for k in frame.subplots), want, atol=0.01)


# --- what the painter refuses -----------------------------------------------------------------


@pytest.fixture(scope="module")
def animated(cf):
    return figures.topdown_animation(cf).to_dict()


def changed(fig: dict, path: str, value) -> dict:
    out = copy.deepcopy(fig)
    *keys, last = path.split(".")
    node = out
    for k in keys:
        node = node[int(k)] if isinstance(node, list) else node.setdefault(k, {})
    node[last] = value
    return out


@pytest.mark.parametrize(
    "path, value, reason",
    [
        ("layout.xaxis.automargin", True, "automargin"),
        ("layout.yaxis2.range", None, "fixed, increasing range"),
        ("layout.yaxis2.range", [4.5, -4.5], "fixed, increasing range"),
        ("layout.xaxis.tickvals", None, "tickvals and ticktext"),
        ("layout.xaxis.showgrid", True, "layout.xaxis.showgrid=True"),
        ("layout.xaxis.type", "log", "layout.xaxis.type='log'"),
        ("layout.legend.orientation", "v", "layout.legend.orientation='v'"),
        ("layout.legend.y", 0.5, "above or below the plot area"),
        ("layout.legend.xanchor", "auto", "layout.legend.xanchor='auto'"),
        ("data.0.legendgroup", None, "every item in a legendgroup"),
        ("layout.font.family", "No Such Font", "no installed font"),
        ("layout.width", 130, "under 64 px"),
        ("layout.annotations.0.text", "<i>Original</i>", "markup <i>"),
        ("layout.annotations.0.showarrow", True, "layout.annotations[0].showarrow=True"),
        ("layout.images.0.opacity", 0.5, "layout.images[0].opacity"),
        ("data.0.line.shape", "spline", "data[0].line.shape"),
        ("data.3.marker.symbol", "star", "data[3].marker.symbol='star'"),
        ("data.3.marker.color", ["#000", "#fff"], "data[3].marker.color=['#000', '#fff']"),
        ("frames.1.layout", {"title": {"text": "moved"}}, "frames[1].layout"),
        ("frames.1.data.0.line", {"width": 3}, "frames[1].data[0].line"),
    ],
)
def test_unsupported_says_why(animated, path, value, reason):
    assert reason in (raster.unsupported(changed(animated, path, value)) or "")


@pytest.mark.parametrize(
    "path, value, reason",
    [
        ("layout.zzbogus", 1, "layout.zzbogus"),
        ("layout.annotations.1.arrowhead", 2, "layout.annotations[1].arrowhead"),
        ("layout.images.0.xref", "paper", "layout.images[0].xref='paper'"),
        ("layout.xaxis.title", "x (m)", "layout.xaxis.title='x (m)'"),
        ("layout.legend.font.family", "No Such Font", "layout.legend.font.family: no installed"),
        ("frames.2.data.4.marker.size", [3], "frames[2].data[4].marker.size"),
        ("layout.template.data", {"scatter": [{}]}, "layout.template.data: trace defaults"),
        ("layout.title.x", None, "layout.title: needs x, y, xanchor and yanchor"),
        ("frames.0.traces", [99], "frames that add traces or change their type"),
        ("data.0.xaxis", 1, "1axis: needs a fixed, increasing range"),
        ("layout.legend", {"y": 1.09}, "legend: only horizontal"),  # plotly's default: vertical
        ("data.0.name", "<b>robot</b>", "data[0].name: text markup <b>"),
    ],
)
def test_unsupported_refuses_each_kind_of_part(animated, path, value, reason):
    """Every way the whitelist is walked (a key it lacks, a list item's key, a pattern, a part
    that must be a dict, a font, a frame's data, the template) and every rule beyond it
    refuses, naming the part; a part of an unexpected type is refused, not raised on."""
    assert reason in (raster.unsupported(changed(animated, path, value)) or "")


def test_a_plain_plotly_animation_is_left_to_kaleido():
    """plotly's defaults (automargin from the template, autoranged axes, automatic ticks)
    are a layout to solve, which the painter does not do."""
    fig = apply_style(
        go.Figure(
            go.Scatter(x=[0, 1], y=[1, 0], mode="lines"),
            frames=[go.Frame(data=[go.Scatter(x=[1, 2])])],
        )
    )
    assert "automargin" in raster.unsupported(fig.to_dict())
    fig.update_xaxes(automargin=False)
    fig.update_yaxes(automargin=False)
    assert "fixed, increasing range" in raster.unsupported(fig.to_dict())
    fig.update_xaxes(range=[0, 2])
    fig.update_yaxes(range=[0, 2])
    assert "grid and zero lines" in raster.unsupported(fig.to_dict())
    fig.update_xaxes(showgrid=False, zeroline=False)
    fig.update_yaxes(showgrid=False, zeroline=False)
    assert "tickvals and ticktext" in raster.unsupported(fig.to_dict())
    bar = go.Figure(go.Bar(x=[1, 2], y=[3, 4])).to_dict()
    assert "trace type 'bar'" in raster.unsupported(bar)


def test_a_legend_symbol_without_a_colour_takes_its_traces(cf):
    """A legend item whose trace gives no colour is drawn in the colorway's colour for the
    trace's index, as plotly.js draws it and as the trace itself is painted."""
    fig = figures.topdown_animation(cf).to_dict()
    state = export.animation_frames(fig)[0]
    i = next(
        k
        for k, tr in enumerate(fig["data"])
        if tr.get("legendgroup") and "lines" in str(tr.get("mode"))
    )
    for f in (fig, state):
        f["data"][i]["line"].pop("color")
    fig["layout"]["colorway"] = state["layout"]["colorway"] = ["#00ff00"]
    assert raster.unsupported(fig) is None
    w, h = fig["layout"]["width"], fig["layout"]["height"]
    legend = frame_layout(state, w, h).legend
    item = next(it for it in legend["items"] if it["_index"] == i)
    image = np.asarray(raster.frame_renderer(fig, [state], width=w, height=h)(0))
    x, y = round(legend["x"] + item["_x"] + 12), round(legend["y"] + item["_y"])
    patch = image[y - 3 : y + 2, x - 2 : x + 3].reshape(-1, 3).astype(int)
    # green (the line's opacity blends it with the paper), not plotly's grey text colour
    assert (patch[:, 1] - patch[:, [0, 2]].max(axis=1) > 80).any(), patch


def test_legend_rows_count_every_spelling_of_a_line_break(cf):
    fig = figures.topdown_animation(cf).to_dict()
    w, h = fig["layout"]["width"], fig["layout"]["height"]
    heights = []
    for br in ("<br>", "<br/>", "<BR>", "<br />"):
        state = copy.deepcopy(export.animation_frames(fig)[0])
        state["data"][0]["name"] = f"two{br}lines"
        heights.append(frame_layout(state, w, h).legend["height"])
    assert len(set(heights)) == 1


@pytest.mark.parametrize(
    "path, value, reason",
    [
        # plotly's partial autorange: one end fixed, the other autoranged
        ("layout.yaxis2.range", [None, -8.0], "needs a fixed, increasing range"),
        ("layout.xaxis.range", ["2024-01-01", "2024-02-01"], "needs a fixed, increasing range"),
        # an axis no drawn trace uses (plotly.js moves such a ref to another axis)
        ("layout.annotations.0.xref", "x3", "layout.annotations[0].xref='x3': no such axis"),
        ("layout.annotations.2.xref", "x3 domain", "layout.annotations[2].xref='x3 domain'"),
        ("layout.images.0.yref", "y3", "layout.images[0].yref='y3': no such axis"),
        ("layout.shapes", [{"type": "rect", "x0": 0, "x1": 1, "y0": 0, "y1": 1}], "shapes[0]"),
    ],
)
def test_unsupported_refuses_what_plotly_accepts_and_the_painter_cannot_place(
    animated, path, value, reason
):
    """Valid plotly figures whose frames the painter could not place are refused (and so
    left to kaleido), never raised on: here or in the painter."""
    fig = changed(animated, path, value)
    if path == "layout.shapes":  # its default refs "x", "y": none here once the axes are 2
        for tr in fig["data"]:
            tr["xaxis"], tr["yaxis"] = "x2", "y2"
        for img in fig["layout"]["images"]:
            img["xref"], img["yref"] = "x2", "y2"
    assert reason in (raster.unsupported(fig) or "")


def test_a_heatmaps_opacity_is_painted_as_plotly_js_paints_it():
    """plotly.js lays a heatmap over the plot area at its trace's opacity; the painter once
    painted it opaque."""
    from PIL import Image

    ax = {
        "range": [-0.5, 1.5],
        "showgrid": False,
        "zeroline": False,
        "automargin": False,
        "tickmode": "array",
        "tickvals": [0, 1],
        "ticktext": ["0", "1"],
    }
    heatmap = go.Heatmap(
        z=[[0, 1], [1, 0]],
        x=[0, 1],
        y=[0, 1],
        colorscale=[[0, "#0000ff"], [1, "#ff0000"]],
        showscale=False,
        opacity=0.5,
    )
    fig = go.Figure(heatmap).update_layout(
        width=300, height=300, margin={"l": 40, "r": 40, "t": 40, "b": 40}, xaxis=ax, yaxis=ax
    )
    d = fig.to_dict()
    d["layout"].pop("template")
    assert raster.unsupported(d) is None
    painted = np.asarray(raster.frame_renderer(d, [d], width=300, height=300)(0)).astype(int)
    png = Image.open(io.BytesIO(export.figure_to_bytes(d, "png", scale=1))).convert("RGBA")
    white = Image.new("RGBA", png.size, (255, 255, 255, 255))
    kaleido = np.asarray(Image.alpha_composite(white, png).convert("RGB")).astype(int)
    for x, y in ((100, 200), (200, 200)):  # a blue cell, a red one: half over white
        assert np.abs(painted[y, x] - kaleido[y, x]).max() <= 2, (painted[y, x], kaleido[y, x])


def test_an_axis_without_a_visible_trace_is_left_to_kaleido(animated):
    """plotly.js draws the ticks and title of an axis whose traces are all hidden; the
    painter draws only the subplots of visible traces, so such a figure goes to kaleido."""
    fig = copy.deepcopy(animated)
    for tr in fig["data"]:
        if tr.get("xaxis") == "x2":
            tr["visible"] = False
    layout = fig["layout"]
    for part in ("annotations", "shapes", "images"):  # nothing else refers to the panel
        layout[part] = [p for p in layout.get(part) or [] if "2" not in str(p.get("xref"))]
    assert "layout.xaxis2: no visible trace on it" in (raster.unsupported(fig) or "")
