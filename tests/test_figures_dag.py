"""causalnav.figures, DAG section: layout, static figure, self-contained pyvis view, DOT."""

from __future__ import annotations

import io
import json
import re
from html.parser import HTMLParser

import numpy as np
import pytest
from conftest import PAPER_EDGES
from PIL import Image

from causalnav import export, figures
from causalnav.exceptions import ConfigError
from causalnav.figures import dag as figures_dag

VARIABLES = {v for e in PAPER_EDGES for v in e}
INFO = {"robot_pos_change": "0: -3.1 m (approaches)\n9: +0.4 m", "competence": "0 low / 1 high"}


def test_cbn_default_structure_is_the_spec_one():
    cbn = pytest.importorskip("causalnav.model.cbn")
    assert set(map(tuple, cbn.DEFAULT_STRUCTURE.edges)) == set(PAPER_EDGES)
    # the figures accept the Structure object itself
    assert figures.dag_layout(cbn.DEFAULT_STRUCTURE) == figures.dag_layout(PAPER_EDGES)


# --- layout -------------------------------------------------------------------------------------


def test_layout_is_layered_top_to_bottom():
    pos = figures.dag_layout(PAPER_EDGES)
    assert set(pos) == VARIABLES
    ys = {n: y for n, (_, y) in pos.items()}
    assert ys["initial_robot_rotation"] == max(ys.values()) == 0
    assert ys["human_pos_change"] == min(ys.values())
    assert ys["competence"] == ys["intention"] == ys["human_pos_change"] + 1
    for parent, child in PAPER_EDGES:
        assert ys[parent] > ys[child], (parent, child)
    assert len(set(pos.values())) == len(pos)


def test_layout_is_deterministic_and_ignores_edge_order():
    first = figures.dag_layout(PAPER_EDGES)
    assert figures.dag_layout(PAPER_EDGES) == first
    assert figures.dag_layout(list(reversed(PAPER_EDGES))) == first


def test_no_arrow_crosses_another_nodes_label():
    """Checked in the pixels of the drawn figure, from the figure's own axes and labels."""
    fig = figures.dag_figure(PAPER_EDGES)
    lay = fig.layout
    x0, x1 = lay.xaxis.range
    y0, y1 = lay.yaxis.range
    sx = (lay.width - lay.margin.l - lay.margin.r) / (x1 - x0)
    sy = (lay.height - lay.margin.t - lay.margin.b) / (y1 - y0)
    boxes = {a.text: a for a in lay.annotations if not a.showarrow}
    for arrow in (a for a in lay.annotations if a.showarrow):
        t = np.linspace(0.05, 0.95, 200)
        px = (arrow.ax + t * (arrow.x - arrow.ax)) * sx
        py = (arrow.ay + t * (arrow.y - arrow.ay)) * sy
        for name, box in boxes.items():
            if (box.x, box.y) in ((arrow.x, arrow.y), (arrow.ax, arrow.ay)):
                continue  # its own endpoints
            half_w = len(name) * 0.6 * box.font.size / 2 + box.borderpad
            half_h = box.font.size * 0.65 + box.borderpad
            inside = (np.abs(px - box.x * sx) < half_w) & (np.abs(py - box.y * sy) < half_h)
            assert not inside.any(), f"{arrow.hovertext} crosses {name}"


def test_cycles_and_bad_edges_are_config_errors():
    with pytest.raises(ConfigError, match="cycle"):
        figures.dag_layout([("a", "b"), ("b", "c"), ("c", "a")])
    with pytest.raises(ConfigError, match="pair"):
        figures.dag_layout([("a", "b", "c")])
    with pytest.raises(ConfigError, match="no edges"):
        figures.dag_figure([])


def test_other_structures_lay_out_too():
    edges = [
        ("initial_robot_rotation", "competence"),
        ("robot_pos_change", "competence"),
        ("competence", "human_pos_change"),
        ("custom_var", "human_pos_change"),
    ]
    pos = figures.dag_layout(edges)
    assert set(pos) == {v for e in edges for v in e}
    assert pos["human_pos_change"][1] < pos["competence"][1]


# --- static figure --------------------------------------------------------------------------------


def test_figure_has_one_marker_per_node_and_one_arrow_per_edge():
    fig = figures.dag_figure(PAPER_EDGES, node_info=INFO)
    nodes = fig.data[0]
    assert nodes.name == "nodes"
    assert len(nodes.x) == len(VARIABLES) and set(nodes.customdata) == VARIABLES
    pos = figures.dag_layout(PAPER_EDGES)
    for name, x, y in zip(nodes.customdata, nodes.x, nodes.y):
        assert (x, y) == pos[name]
    arrows = [a for a in fig.layout.annotations if a.showarrow]
    assert len(arrows) == len(PAPER_EDGES)
    assert {((a.ax, a.ay), (a.x, a.y)) for a in arrows} == {
        (pos[p], pos[c]) for p, c in PAPER_EDGES
    }
    assert all(a.axref == "x" and a.ayref == "y" and a.arrowhead for a in arrows)


def test_figure_colours_hover_and_look():
    fig = figures.dag_figure(PAPER_EDGES, node_info=INFO, title="Default DAG")
    nodes = fig.data[0]
    colour = dict(zip(nodes.customdata, nodes.marker.color))
    assert colour["robot_pos_change"] == figures.COLORS["robot"]
    assert colour["human_pos_change"] == figures.COLORS["follower"]
    assert colour["competence"] == colour["intention"] == figures.COLORS["outcome"]
    hover = dict(zip(nodes.customdata, nodes.hovertext))
    assert "0: -3.1 m (approaches)<br>9: +0.4 m" in hover["robot_pos_change"]
    assert fig.layout.xaxis.visible is False and fig.layout.yaxis.visible is False
    assert (fig.layout.width, fig.layout.height) == (1400, 900)
    assert fig.layout.title.text == "Default DAG"
    assert fig.layout.template.layout.paper_bgcolor == "rgba(0, 0, 0, 0)"


def test_highlight():
    fig = figures.dag_figure(PAPER_EDGES, highlight=["robot_pos_change", "competence"])
    boxes = {a.text: a for a in fig.layout.annotations if not a.showarrow}
    assert boxes["competence"].bordercolor == figures.COLORS["highlight"]
    assert boxes["intention"].bordercolor != figures.COLORS["highlight"]
    amber = [
        a.hovertext
        for a in fig.layout.annotations
        if a.showarrow and a.arrowcolor == figures.COLORS["highlight"]
    ]
    assert amber == ["robot_pos_change → competence"]
    with pytest.raises(ConfigError, match="not in the DAG"):
        figures.dag_figure(PAPER_EDGES, highlight=["speed"])


def test_scene_colours_follow_the_paper():
    c = figures.COLORS
    assert {"robot", "follower", "goal", "pedestrian"} <= set(c)
    r, g, b = (int(c["robot"][i : i + 2], 16) for i in (1, 3, 5))
    assert b > r and b > g  # blue
    r, g, b = (int(c["follower"][i : i + 2], 16) for i in (1, 3, 5))
    assert r > g and r > b  # red
    r, g, b = (int(c["goal"][i : i + 2], 16) for i in (1, 3, 5))
    assert g > r and g > b  # green


def test_dag_figure_exports(tmp_path):
    fig = figures.dag_figure(PAPER_EDGES, node_info=INFO)
    png = export.figure_to_bytes(fig, "png", scale=1)
    assert Image.open(io.BytesIO(png)).size == (1400, 900)
    svg = export.figure_to_bytes(fig, "svg").decode()
    assert svg.count("robot_pos_change") >= 1


# --- interactive view -----------------------------------------------------------------------------


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.external, self.script_src = [], []

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name in ("src", "href") and value and re.match(r"\s*(https?:)?//", value, re.I):
                self.external.append((tag, value))
            if tag == "script" and name == "src":
                self.script_src.append(value)


def test_pyvis_html_is_self_contained():
    html = figures.dag_html(PAPER_EDGES, node_info=INFO, height="500px")
    tags = _Tags()
    tags.feed(html)
    assert tags.external == []
    assert tags.script_src == []  # everything inline
    assert "bootstrap" not in html.lower()
    assert "vis.Network" in html and len(html) > 300_000  # vis-network inlined
    assert "height: 500px" in html


def test_pyvis_html_uses_the_static_positions():
    html = figures.dag_html(PAPER_EDGES, node_info=INFO)
    m = re.search(r"nodes = new vis\.DataSet\((\[.*?\])\);", html, re.S)
    nodes = {n["id"]: n for n in json.loads(m.group(1))}
    assert set(nodes) == VARIABLES
    sx, sy = figures_dag._PYVIS_SCALE
    for name, (x, y) in figures.dag_layout(PAPER_EDGES).items():
        # the same picture, scaled to canvas pixels (y grows downwards there)
        assert (nodes[name]["x"], nodes[name]["y"]) == pytest.approx((x * sx, -y * sy))
        assert nodes[name]["physics"] is False
    assert "3.1 m (approaches)\n9: +0.4 m" in nodes["robot_pos_change"]["title"]
    assert '"enabled": false' in html  # physics off


# --- DOT ------------------------------------------------------------------------------------------


def test_dot_lists_every_node_and_edge():
    dot = figures.dag_dot(PAPER_EDGES)
    assert dot.startswith("digraph causalnav {") and dot.rstrip().endswith("}")
    for parent, child in PAPER_EDGES:
        assert f'"{parent}" -> "{child}";' in dot
    assert dot.count("fillcolor=") == len(VARIABLES)
    assert figures.dag_dot([('a "quoted"', "b")]).count('"a \\"quoted\\""') == 2


def _contrast(hex_a: str, hex_b: str) -> float:
    def lum(h):
        c = [int(h[i : i + 2], 16) / 255 for i in (1, 3, 5)]
        c = [x / 12.92 if x <= 0.04045 else ((x + 0.055) / 1.055) ** 2.4 for x in c]
        return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]

    lo, hi = sorted([lum(hex_a), lum(hex_b)])
    return (hi + 0.05) / (lo + 0.05)


def test_colours_read_on_light_and_dark_pages():
    marks = {
        k: v
        for k, v in figures.COLORS.items()
        if v.startswith("#") and k not in ("obstacle", "on_color")
    }
    for name, colour in marks.items():
        for page in ("#ffffff", "#0e1117"):  # white; Streamlit's dark background
            assert _contrast(colour, page) >= 3.2, (name, colour, page)
    for kind in ("robot", "outcome", "follower"):  # white labels on the node boxes
        assert _contrast(figures.COLORS["on_color"], figures.COLORS[kind]) >= 4.0
