"""Results -> plotly figures. Pure: data in, ``go.Figure`` out; no fitting, no ``st.*``.

Layout of this module
---------------------
* **Shared look** — :data:`COLORS` (the paper's colour scheme: robot blue, follower red,
  goal green, pedestrians grey) and :data:`TEMPLATE`, a plotly template with transparent
  backgrounds and mid-grey text that reads on light and dark pages alike. Every figure
  function applies it through :func:`apply_style`.
* **DAG** — the CBN structure: :func:`dag_layout`, :func:`dag_figure` (static, exportable),
  :func:`dag_html` (interactive pyvis view from the same positions), :func:`dag_dot`.
* **Top-down animation** — :func:`topdown_animation`: original vs counterfactual robot
  behaviour (:class:`causalnav.search.trajectory.Counterfactual`), world or robot-centred view.

* **Clusters and intervals** — :func:`cluster_figure` (centroids with member spread),
  :func:`edges_figure` (quantile bins), in metres/degrees over seconds.
* **CPDs and search** — :func:`cpd_heatmap` (P(target=1 | parents) with support and the m
  cut-off), :func:`search_figure` (the BFS replayed on the configuration grid).

Further sections go below, each under its own
banner comment, using :data:`COLORS` and :func:`apply_style`; add their public names to
``__all__`` in the block for that section.

Files are written by :mod:`causalnav.export`, never here.
"""

from __future__ import annotations

import functools
import json
import re
from collections.abc import Iterable, Mapping
from typing import Any

import networkx as nx
import numpy as np
import plotly.graph_objects as go

from ..exceptions import ConfigError
from .style import _MONO, COLORS, apply_style

__all__ = [
    "NODE_KINDS",
    "dag_layout",
    "dag_figure",
    "dag_html",
    "dag_dot",
]


# =============================================================================================
# DAG
# =============================================================================================

#: Node kind of each paper variable (paper Tbl. 1), which sets its colour: robot behaviour
#: (what the robot can change), the rated outcomes, the follower's response.
NODE_KINDS: dict[str, str] = {
    "initial_robot_rotation": "robot",
    "robot_rotation_change": "robot",
    "total_robot_rotation": "robot",
    "robot_pos_change": "robot",
    "competence": "outcome",
    "intention": "outcome",
    "human_pos_change": "follower",
}
_KIND_COLOR = {
    "robot": COLORS["robot"],
    "outcome": COLORS["outcome"],
    "follower": COLORS["follower"],
    "other": COLORS["pedestrian"],
}
_KIND_LABEL = {
    "robot": "robot behaviour",
    "outcome": "perception (rated)",
    "follower": "follower response",
    "other": "other",
}

# Tie-break order inside a layer: the order the paper discusses the variables in.
_CANONICAL = tuple(NODE_KINDS)

# Geometry of the static figure, shared by the layout search so that "an arrow passes
# through a label" is judged in the pixels the figure is drawn in.
_DAG_WIDTH, _DAG_HEIGHT = 1400, 900
_DAG_MARGIN = dict(l=20, r=20, t=70, b=20)
_LABEL_SIZE = 15  # px, monospace
_CHAR_W = 0.6 * _LABEL_SIZE  # width of a monospace character
_PAD = 7  # px between label and box edge
_BOX_H = _LABEL_SIZE * 1.25 + 2 * _PAD
_X_STEP = 0.5  # x positions are multiples of this (in slot units)
_GAP = 120  # px at least between two boxes of one layer (room for arrowheads)
_PYVIS_SCALE = (260.0, 140.0)  # px per layout unit (x, y) in the interactive view


def _edge_list(edges) -> list[tuple[str, str]]:
    """(parent, child) string pairs from an edge list or any object with ``.edges``."""
    raw = getattr(edges, "edges", edges)
    out: list[tuple[str, str]] = []
    for e in raw:
        try:
            parent, child = e
        except (TypeError, ValueError):
            raise ConfigError(
                f"DAG edge {e!r}: expected a (parent, child) pair of variable names."
            ) from None
        out.append((str(parent), str(child)))
    if not out:
        raise ConfigError("the DAG has no edges; expected at least one (parent, child) pair.")
    return list(dict.fromkeys(out))  # drop duplicates, keep order


def _digraph(edges) -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_edges_from(_edge_list(edges))
    if not nx.is_directed_acyclic_graph(g):
        cycle = " -> ".join(u for u, _ in nx.find_cycle(g))
        raise ConfigError(
            f"the structure has a cycle ({cycle}); expected a DAG. Remove one of the cycle's edges."
        )
    return g


def _rank(node: str) -> tuple[int, str]:
    return (_CANONICAL.index(node) if node in _CANONICAL else len(_CANONICAL), node)


def _box_half(node: str) -> tuple[float, float]:
    """Half width and half height (px) of a node's label box."""
    return (len(node) * _CHAR_W + 2 * _PAD) / 2, _BOX_H / 2


class _Geometry:
    """Maps layout coordinates (x in slots, y = -layer) to figure pixels."""

    def __init__(self, n_layers: int, half_span: float):
        self.x_range = (-half_span - 0.75, half_span + 0.75)
        self.y_range = (-(n_layers - 1) - 0.35, 0.35)
        plot_w = _DAG_WIDTH - _DAG_MARGIN["l"] - _DAG_MARGIN["r"]
        plot_h = _DAG_HEIGHT - _DAG_MARGIN["t"] - _DAG_MARGIN["b"]
        self.px_x = plot_w / (self.x_range[1] - self.x_range[0])
        self.px_y = plot_h / (self.y_range[1] - self.y_range[0])


def _half_span(layers: list[list[str]]) -> float:
    return max(2.0, max(len(layer) for layer in layers) / 2 + 0.5)


def _layout_cost(
    xs: np.ndarray, ys: np.ndarray, e_idx: np.ndarray, half: np.ndarray, geo: _Geometry
) -> float:
    """How unreadable a placement is: arrows through other nodes' boxes (worst), crossing
    arrows, then long horizontal detours and distance from the centre."""
    px = np.stack([xs * geo.px_x, ys * geo.px_y], axis=1)  # (N, 2) pixels
    a, b = px[e_idx[:, 0]], px[e_idx[:, 1]]  # (E, 2) endpoints
    t = np.linspace(0.0, 1.0, 41)[None, :, None]
    pts = a[:, None, :] + t * (b - a)[:, None, :]  # (E, K, 2) points along arrows
    inside = (np.abs(pts[:, :, None, 0] - px[None, None, :, 0]) < half[None, None, :, 0] + 10) & (
        np.abs(pts[:, :, None, 1] - px[None, None, :, 1]) < half[None, None, :, 1] + 8
    )
    hits = inside.any(axis=1)  # (E, N)
    incident = np.zeros_like(hits)
    incident[np.arange(len(e_idx)), e_idx[:, 0]] = True
    incident[np.arange(len(e_idx)), e_idx[:, 1]] = True
    through = int((hits & ~incident).sum())
    # proper crossings between arrows that share no node
    r = b - a
    d = a[None, :, :] - a[:, None, :]  # (E, E, 2): q_j - p_i
    den = r[:, None, 0] * r[None, :, 1] - r[:, None, 1] * r[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (d[..., 0] * r[None, :, 1] - d[..., 1] * r[None, :, 0]) / den
        v = (d[..., 0] * r[:, None, 1] - d[..., 1] * r[:, None, 0]) / den
    disjoint = (
        (e_idx[:, None, 0] != e_idx[None, :, 0])
        & (e_idx[:, None, 0] != e_idx[None, :, 1])
        & (e_idx[:, None, 1] != e_idx[None, :, 0])
        & (e_idx[:, None, 1] != e_idx[None, :, 1])
    )
    cross = disjoint & (np.abs(den) > 1e-9) & (u > 0) & (u < 1) & (v > 0) & (v < 1)
    crossings = int(np.triu(cross, 1).sum())
    # boxes in one layer must not overlap
    same_layer = ys[:, None] == ys[None, :]
    too_close = np.abs(px[:, None, 0] - px[None, :, 0]) < half[:, None, 0] + half[None, :, 0] + _GAP
    overlap = int(np.triu(same_layer & too_close, 1).sum())
    detour = float(np.abs(xs[e_idx[:, 0]] - xs[e_idx[:, 1]]).sum())
    return (
        1000.0 * overlap
        + 100.0 * through
        + 10.0 * crossings
        + detour
        + 0.1 * float(np.abs(xs).sum())
    )


def dag_layout(edges) -> dict[str, tuple[float, float]]:
    """Fixed, deterministic positions for drawing a DAG top to bottom.

    Layers are networkx's topological generations (sources on top: for the default
    structure ``initial_robot_rotation`` first, the rated outcomes near the bottom and
    ``human_pos_change`` last). Within layers, x positions on a half-slot grid are chosen
    by coordinate descent on a readability cost: no arrow through another node's label,
    then few crossings, then short sideways detours. The same input always gives the
    same positions; they are shared by :func:`dag_figure` and :func:`dag_html`.

    Parameters
    ----------
    edges : iterable of (parent, child) or an object with ``.edges``
        The structure.

    Returns
    -------
    dict
        node -> (x, y): x in slots (about -2..2; one label fits in a slot), y = -layer
        (0 on top).

    Raises
    ------
    ConfigError
        No edges, a malformed edge, or a cycle.
    """
    return dict(_layout(tuple(sorted(_edge_list(edges)))))


@functools.lru_cache(maxsize=64)
def _layout(edges: tuple[tuple[str, str], ...]) -> tuple[tuple[str, tuple[float, float]], ...]:
    # cached: a dashboard rerun draws the same structure several times
    g = _digraph(edges)
    layers = [sorted(gen, key=_rank) for gen in nx.topological_generations(g)]
    order = [n for layer in layers for n in layer]
    index = {n: i for i, n in enumerate(order)}
    e_idx = np.array([(index[u], index[v]) for u, v in g.edges], dtype=int)
    half = np.array([_box_half(n) for n in order])
    span = _half_span(layers)
    geo = _Geometry(len(layers), span)
    ys = np.array([float(-k) for k, layer in enumerate(layers) for _ in layer])
    xs = np.array(
        [j - (len(layer) - 1) / 2 for layer in layers for j in range(len(layer))], dtype=float
    )
    # candidates nearest the centre first, so ties keep the drawing compact and symmetric
    steps = np.arange(-span, span + 1e-9, _X_STEP)
    candidates = sorted(steps, key=lambda c: (abs(c), c))
    best = _layout_cost(xs, ys, e_idx, half, geo)
    for _ in range(10):
        improved = False
        for i in range(len(order)):
            keep = xs[i]
            for c in candidates:
                if c == keep:
                    continue
                xs[i] = c
                cost = _layout_cost(xs, ys, e_idx, half, geo)
                if cost < best - 1e-9:
                    best, keep, improved = cost, c, True
            xs[i] = keep
        if not improved:
            break
    # centre the drawing (a shift on the grid changes nothing else the cost measures)
    xs -= np.round((xs.min() + xs.max()) / 2 / _X_STEP) * _X_STEP
    return tuple((n, (float(xs[index[n]]), float(ys[index[n]]))) for n in order)


def _node_kind(node: str) -> str:
    return NODE_KINDS.get(node, "other")


def _hover_html(text: str) -> str:
    return text.replace("\n", "<br>")


def dag_figure(
    edges,
    *,
    node_info: Mapping[str, str] | None = None,
    highlight: Iterable[str] = (),
    marginals: Mapping[str, Any] | None = None,
    evidence: Mapping[str, int] | None = None,
    title: str | None = None,
) -> go.Figure:
    """The CBN structure as a static plotly figure (exportable to PNG/SVG/PDF/HTML).

    Each node is a label box coloured by kind (robot behaviour blue, rated perception
    purple, follower response red) over a marker that carries the hover text; each edge
    is one arrow annotation from the parent's box to the child's. Drawn for 1400 x 900 px
    at :func:`dag_layout`'s positions; no axes or grid.

    Parameters
    ----------
    edges : iterable of (parent, child) or an object with ``.edges``
    node_info : mapping of str to str, optional
        Hover text per node (e.g. the intervals in units); newlines become line breaks.
    highlight : iterable of str
        Nodes to emphasise (amber border); arrows between two of them are amber too.
    marginals : mapping of str to array_like, optional
        A probability vector per node (e.g. :func:`causalnav.model.inference.posterior_marginals`
        for one sample): drawn beside the node's box as a bar sparkline, one bar per
        interval (0 left), with the most probable one; the vectors are in
        ``layout.meta["marginals"]``.
    evidence : mapping of str to int, optional
        Observed nodes: labelled with their value ("= 2 (observed)") instead of bars.
    title : str, optional
        Figure title; default "CBN structure".

    Returns
    -------
    plotly.graph_objects.Figure
        ``fig.data[0]`` (named "nodes") has one marker per node, in the order of
        :func:`dag_layout`; ``meta`` holds the node names and edges.
    """
    edge_list = _edge_list(edges)
    pos = dag_layout(edge_list)
    nodes = list(pos)
    node_info = dict(node_info or {})
    marked = set(highlight)
    unknown = marked - set(nodes)
    if unknown:
        raise ConfigError(
            f"highlight names node(s) {sorted(unknown)} that are not in the "
            f"DAG; expected some of {', '.join(nodes)}."
        )
    n_layers = int(round(-min(y for _, y in pos.values()))) + 1
    span = max(2.0, max(abs(x) for x, _ in pos.values()))
    geo = _Geometry(n_layers, span)

    fig = go.Figure()
    kinds = [_node_kind(n) for n in nodes]
    hover = [
        f"<b>{n}</b><br>{_KIND_LABEL[k]}"
        + (f"<br><br>{_hover_html(node_info[n])}" if n in node_info else "")
        for n, k in zip(nodes, kinds)
    ]
    fig.add_trace(
        go.Scatter(
            name="nodes",
            x=[pos[n][0] for n in nodes],
            y=[pos[n][1] for n in nodes],
            mode="markers",
            showlegend=False,
            customdata=nodes,
            hovertext=hover,
            hoverinfo="text",
            # the marker sits under its label box and makes the whole box hoverable
            marker=dict(
                symbol="square", size=_BOX_H, opacity=0.01, color=[_KIND_COLOR[k] for k in kinds]
            ),
        )
    )
    for kind in ("robot", "outcome", "follower", "other"):
        if kind in kinds:  # legend entries only
            fig.add_trace(
                go.Scatter(
                    name=_KIND_LABEL[kind],
                    x=[None],
                    y=[None],
                    mode="markers",
                    marker=dict(symbol="square", size=14, color=_KIND_COLOR[kind]),
                    hoverinfo="skip",
                )
            )

    annotations = []
    for parent, child in edge_list:
        (x0, y0), (x1, y1) = pos[parent], pos[child]
        dx, dy = (x0 - x1) * geo.px_x, (y0 - y1) * geo.px_y
        both = parent in marked and child in marked
        annotations.append(
            dict(
                x=x1,
                y=y1,
                ax=x0,
                ay=y0,
                xref="x",
                yref="y",
                axref="x",
                ayref="y",
                text="",
                showarrow=True,
                arrowhead=2,
                arrowsize=1.1,
                arrowwidth=2.6 if both else 1.6,
                arrowcolor=COLORS["highlight"] if both else COLORS["edge"],
                standoff=_boundary(child, dx, dy) + 2,
                startstandoff=_boundary(parent, dx, dy) + 1,
                hovertext=f"{parent} → {child}",
            )
        )
    for n, k in zip(nodes, kinds):
        on = n in marked
        annotations.append(
            dict(
                x=pos[n][0],
                y=pos[n][1],
                xref="x",
                yref="y",
                text=n,
                showarrow=False,
                font=dict(family=_MONO, size=_LABEL_SIZE, color=COLORS["on_color"]),
                bgcolor=_KIND_COLOR[k],
                borderpad=_PAD - (3 if on else 1),
                bordercolor=COLORS["highlight"] if on else _KIND_COLOR[k],
                borderwidth=3 if on else 1,
                opacity=1.0,
            )
        )
    extra = (
        _marginal_bars(annotations, pos, marginals or {}, evidence or {})
        if marginals or evidence
        else {}
    )
    fig.update_layout(
        annotations=annotations,
        width=_DAG_WIDTH,
        height=_DAG_HEIGHT,
        margin=_DAG_MARGIN,
        hovermode="closest",
        dragmode=False,
        xaxis=dict(visible=False, range=list(geo.x_range), fixedrange=True),
        yaxis=dict(visible=False, range=list(geo.y_range), fixedrange=True),
        legend=dict(orientation="h", x=1.0, xanchor="right", y=1.0, yanchor="bottom"),
        meta=dict(nodes=nodes, edges=[list(e) for e in edge_list], **extra),
    )
    return apply_style(fig, title=title if title is not None else "CBN structure")


_SPARK = "▁▂▃▄▅▆▇█"


def _sparkline(p: np.ndarray) -> str:
    """A probability vector as block characters, one per interval (0 left)."""
    top = float(np.nanmax(p)) if np.isfinite(p).any() and np.nanmax(p) > 0 else 1.0
    return "".join(
        _SPARK[int(round((len(_SPARK) - 1) * v / top))] if np.isfinite(v) else "?" for v in p
    )


def _marginal_bars(annotations: list, pos, marginals, evidence) -> dict:
    """Each node's probability vector right of its box as a bar sparkline with the most
    probable value (in place); an observed node gets its value instead. Annotations are
    offset in pixels from the node, so they stay beside it at any figure width."""
    for n in [*evidence, *marginals]:
        if n not in pos:
            raise ConfigError(f"marginals / evidence name {n!r}, which is not a node of the DAG.")
    shown = {}
    for n in pos:
        if n in evidence:
            text = f"= {int(evidence[n])} (observed)"
        elif n in marginals:
            p = np.asarray(marginals[n], dtype=float)
            shown[n] = [float(v) for v in p]
            label = (
                f"P(1) = {p[1]:.2f}"
                if len(p) == 2
                else f"most likely {int(np.nanargmax(p))}: {np.nanmax(p):.2f}"
            )
            text = f"<span style='color:{COLORS['highlight']}'>{_sparkline(p)}</span> {label}"
        else:
            continue
        annotations.append(
            dict(
                x=pos[n][0],
                y=pos[n][1],
                xref="x",
                yref="y",
                xanchor="left",
                xshift=_box_half(n)[0] + 6,
                showarrow=False,
                text=text,
                font=dict(family=_MONO, size=13, color=COLORS["text"]),
                bgcolor="rgba(255, 255, 255, 0.85)",
            )
        )
    return {"marginals": shown, "evidence": {k: int(v) for k, v in evidence.items()}}


def _boundary(node: str, dx: float, dy: float) -> float:
    """Distance (px) from a box's centre to its border along direction (dx, dy)."""
    hw, hh = _box_half(node)
    norm = float(np.hypot(dx, dy)) or 1.0
    ux, uy = abs(dx) / norm, abs(dy) / norm
    return min(hw / ux if ux > 1e-9 else np.inf, hh / uy if uy > 1e-9 else np.inf)


# pyvis' template links Bootstrap (and, outside "in_line", vis-network) from CDNs.
_EXTERNAL_TAG = re.compile(
    r"<script\b[^>]*\bsrc\s*=\s*[\"']?\s*(?:https?:)?//[^>]*>\s*</script\s*>"
    r"|<link\b[^>]*\bhref\s*=\s*[\"']?\s*(?:https?:)?//[^>]*>",
    re.IGNORECASE,
)


def dag_html(edges, *, node_info: Mapping[str, str] | None = None, height: str = "600px") -> str:
    """An interactive, self-contained HTML view of the DAG (pyvis / vis-network).

    Nodes start at :func:`dag_layout`'s positions (physics off; they can be dragged),
    coloured as in :func:`dag_figure`, with ``node_info`` as tooltips. vis-network is
    inlined and every external ``<script src>``/``<link href>`` of pyvis' template is
    removed, so the page makes no network request (e.g. in ``st.iframe``).

    Parameters
    ----------
    edges : iterable of (parent, child) or an object with ``.edges``
    node_info : mapping of str to str, optional
        Tooltip text per node; newlines are kept.
    height : str, default "600px"
        CSS height of the canvas.

    Returns
    -------
    str
        The HTML page.
    """
    from pyvis.network import Network

    from .._io import external_resources

    edge_list = _edge_list(edges)
    pos = dag_layout(edge_list)
    node_info = dict(node_info or {})
    net = Network(
        height=height, width="100%", directed=True, cdn_resources="in_line", bgcolor="rgba(0,0,0,0)"
    )
    sx, sy = _PYVIS_SCALE
    for n, (x, y) in pos.items():
        kind = _node_kind(n)
        tip = f"{n}\n{_KIND_LABEL[kind]}" + (f"\n\n{node_info[n]}" if n in node_info else "")
        net.add_node(
            n,
            label=n,
            title=tip,
            x=x * sx,
            y=-y * sy,
            physics=False,
            shape="box",
            color=dict(
                background=_KIND_COLOR[kind],
                border=_KIND_COLOR[kind],
                highlight=dict(background=_KIND_COLOR[kind], border=COLORS["highlight"]),
            ),
            font=dict(color=COLORS["on_color"], face="monospace", size=15),
            margin=8,
        )
    for parent, child in edge_list:
        net.add_edge(parent, child, color=COLORS["edge"], width=1.6)
    net.set_options(
        json.dumps(
            {
                "physics": {"enabled": False},
                "edges": {"arrows": {"to": {"enabled": True, "scaleFactor": 0.8}}, "smooth": False},
                "interaction": {"hover": True, "tooltipDelay": 80, "dragNodes": True},
            }
        )
    )
    html = _EXTERNAL_TAG.sub("", net.generate_html())
    # vis-network's tooltip is nowrap; keep the line breaks of node_info
    html = html.replace("</head>", "<style>.vis-tooltip{white-space:pre-line}</style>\n</head>", 1)
    left = external_resources(html)
    if left:  # pyvis changed its template: refuse rather than ship a page that goes online
        raise RuntimeError(f"dag_html: external resources remain after stripping: {left}")
    return html


def _dot_id(name: str) -> str:
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def dag_dot(edges) -> str:
    """The DAG in Graphviz DOT (top to bottom, boxes coloured by kind).

    Parameters
    ----------
    edges : iterable of (parent, child) or an object with ``.edges``

    Returns
    -------
    str
        ``digraph causalnav { ... }``, nodes in :func:`dag_layout` order, one edge per line.
    """
    edge_list = _edge_list(edges)
    nodes = list(dag_layout(edge_list))
    lines = [
        "digraph causalnav {",
        "  rankdir=TB;",
        '  node [shape=box, style="filled", fontname="monospace", fontcolor="white"];',
    ]
    for n in nodes:
        color = _KIND_COLOR[_node_kind(n)]
        lines.append(f'  {_dot_id(n)} [fillcolor="{color}", color="{color}"];')
    for parent, child in edge_list:
        lines.append(f"  {_dot_id(parent)} -> {_dot_id(child)};")
    lines.append("}")
    return "\n".join(lines) + "\n"
