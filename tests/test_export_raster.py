"""The frame painter's layout (causalnav.export.raster) against plotly.js's, read from
kaleido's SVG of the same top-down still: plot areas, tick labels, axis titles, the title,
annotation boxes, legend items; text measured by Pillow's FreeType against Chromium's; the
stamp by which it paints only figures.topdown_animation's figures, unchanged."""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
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
from causalnav.figures.topdown import STAMP, animation_digest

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


# --- what the painter paints, and what it leaves to kaleido ----------------------------------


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


@pytest.mark.parametrize("view", figures.TOPDOWN_VIEWS)
@pytest.mark.parametrize("layout", figures.TOPDOWN_LAYOUTS)
def test_every_topdown_animation_is_stamped_and_painted(cf, view, layout, tmp_path):
    """Every view and layout, with and without its map, carries a stamp its figure matches,
    also after a JSON round trip and after plotly's own write_json / read_json."""
    for omap in (None, False):
        fig = figures.topdown_animation(cf, view=view, layout=layout, occupancy_map=omap)
        d = fig.to_dict()
        assert d["layout"]["meta"] == {STAMP: animation_digest(d)}
        assert raster.unsupported(d) is None
        assert raster.unsupported(json.loads(json.dumps(d))) is None
    pio.write_json(fig, tmp_path / "fig.json")
    assert raster.unsupported(pio.read_json(tmp_path / "fig.json").to_dict()) is None


@pytest.mark.parametrize(
    "path, value",
    [
        ("layout.xaxis.automargin", True),  # a layout value the painter does not solve
        ("layout.legend.orientation", "v"),
        ("layout.zzbogus", 1),  # a key added
        ("layout.template.layout.font.size", 20),  # the template
        ("data.0.line.color", "#00ff00"),  # a trace's style
        ("data.3.x", [0.0, 1.0]),  # a trace's data
        ("frames.1.data.0.line", {"width": 3}),  # a frame
        ("layout.meta", {STAMP: "0" * 64}),  # another stamp
    ],
)
def test_a_changed_figure_is_left_to_kaleido(animated, path, value):
    assert "stamp does not match" in (raster.unsupported(changed(animated, path, value)) or "")


def test_a_figure_another_version_stamped_is_left_to_kaleido(cf, monkeypatch):
    """A figure saved by another causalnav may be laid out unlike what this painter paints."""
    from causalnav.figures import topdown

    monkeypatch.setattr(topdown, "__version__", "0.0.0-older")
    older = figures.topdown_animation(cf).to_dict()
    monkeypatch.undo()
    assert "stamp does not match" in (raster.unsupported(older) or "")


def test_a_removed_part_is_left_to_kaleido(animated):
    fig = copy.deepcopy(animated)
    del fig["layout"]["images"]
    assert "stamp does not match" in (raster.unsupported(fig) or "")


def test_a_figure_without_the_stamp_is_left_to_kaleido(animated):
    plain = apply_style(
        go.Figure(
            go.Scatter(x=[0, 1], y=[1, 0], mode="lines"),
            frames=[go.Frame(data=[go.Scatter(x=[1, 2])])],
        )
    )
    assert "no stamp" in (raster.unsupported(plain.to_dict()) or "")
    for meta in (None, "a string", {"other": 1}):
        fig = changed(animated, "layout.meta", meta)
        assert "no stamp" in (raster.unsupported(fig) or "")


def test_a_value_json_cannot_hold_is_named_not_raised(animated):
    fig = changed(animated, "layout.zzbogus", {1, 2})
    assert "a part it cannot read" in (raster.unsupported(fig) or "")


def test_a_frame_too_small_is_left_to_kaleido(animated):
    assert "under 64 px" in (raster.unsupported(animated, 130, 720) or "")
    assert raster.unsupported(animated, 800, 520) is None


def test_a_size_whose_legend_leaves_the_frame_is_left_to_kaleido(animated, cf):
    """Where the legend would leave the paper, plotly.js widens the margins (here the top
    one, so every plot area moves down); the painter does not, so such a size is refused."""
    for w, h in ((2000, 1500), (160, 350)):
        assert "legend would leave the frame" in (raster.unsupported(animated, w, h) or "")
    state = export.animation_frames(animated, max_frames=2)[0]
    svg = export.figure_to_bytes(state, "svg", width=2000, height=1500).decode()
    top = float(re.search(r'<rect class="bg" x="[\d.]+" y="([\d.]+)"', svg).group(1))
    painted = frame_layout(state, 2000, 1500).rect(("x", "y"))[1]
    assert top > painted + 5, (top, painted)  # plotly.js pushed the margin: 302 px, not 291


def test_markup_beyond_br_and_sup_is_left_to_kaleido(cf):
    """The title and the panels' changes take words from the caller and the bundle: markup
    the painter does not draw (bold here) goes to kaleido."""
    bold = figures.topdown_animation(cf, title="<b>Run 3</b>").to_dict()
    assert "layout.title.text: text markup <b>" in (raster.unsupported(bold) or "")
    for own in ("Run\n3", "Run\r3", "Run\x853", "Run\u20283"):  # (Pillow's raqm raised on them)
        fig = figures.topdown_animation(cf, title=own).to_dict()
        assert "line break or control character" in (raster.unsupported(fig) or "")
    plain = figures.topdown_animation(cf, title="Run 3<br><sup>the robot slows</sup>")
    assert raster.unsupported(plain.to_dict()) is None


def test_a_font_not_installed_is_left_to_kaleido(animated, monkeypatch):
    monkeypatch.setattr(raster, "font_file", lambda family: None)
    assert "no installed font" in (raster.unsupported(animated) or "")


def test_legend_rows_count_every_spelling_of_a_line_break(cf):
    fig = figures.topdown_animation(cf).to_dict()
    w, h = fig["layout"]["width"], fig["layout"]["height"]
    heights = []
    for br in ("<br>", "<br/>", "<BR>", "<br />"):
        state = copy.deepcopy(export.animation_frames(fig)[0])
        state["data"][0]["name"] = f"two{br}lines"
        heights.append(frame_layout(state, w, h).legend["height"])
    assert len(set(heights)) == 1
