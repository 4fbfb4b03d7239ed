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
  behaviour (:class:`causalnav.behavior.Counterfactual`), world or robot-centred view.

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
from typing import Any, Iterable, Mapping

import networkx as nx
import numpy as np
import plotly.graph_objects as go

from .exceptions import ConfigError

__all__ = [
    # shared look
    "COLORS",
    "tornado_figure",
    "paths_figure",
    "mutual_information_figure",
    "TEMPLATE",
    "apply_style",
    # DAG
    "NODE_KINDS",
    "dag_layout",
    "dag_figure",
    "dag_html",
    "dag_dot",
    # top-down animation
    "TOPDOWN_VIEWS",
    "TOPDOWN_LAYOUTS",
    "topdown_animation",
    "realised_probability",
    # clusters and intervals
    "cluster_figure",
    "edges_figure",
    # CPDs and search
    "cpd_heatmap",
    "search_figure",
    "model_node_info",
    # data
    "trajectories_figure",
    # evaluation
    "evaluation_figure",
    "participant_spread_figure",
    "study_figure",
]


# =============================================================================================
# Shared look
# =============================================================================================

#: Colours used by every figure. The scene colours follow the paper's top-down figure
#: (robot blue, follower red, goal green, other agents grey, obstacles black on the map
#: image). Except ``obstacle`` and ``on_color``, all are mid-luminance: at least 3.2:1
#: contrast on white and on Streamlit's dark background (#0e1117), so marks read on both.
COLORS: dict[str, str] = {
    "robot": "#2b7bd0",        # blue
    "follower": "#e0413a",     # red (the human follower)
    "goal": "#2ca02c",         # green
    "pedestrian": "#8c8c8c",   # grey (other agents)
    "obstacle": "#000000",     # occupied map cells
    "outcome": "#9467bd",      # purple: the rated perceptions (competence, intention)
    "highlight": "#b8860b",    # amber: emphasis (selected nodes, search path)
    "counterfactual": "#138a99",  # teal: a synthesized alternative next to the original
    "edge": "#8c8c8c",         # arrows and connectors
    "text": "#747a85",         # 4.3:1 on white, 4.4:1 on #0e1117
    "grid": "rgba(128, 128, 128, 0.25)",
    "on_color": "#ffffff",     # text drawn on a coloured fill
}

_FONT = "Inter, 'Helvetica Neue', Arial, sans-serif"
_MONO = "'DejaVu Sans Mono', Menlo, Consolas, 'Courier New', monospace"

#: Plotly template: transparent paper and plot area (the page's colour shows through),
#: mid-grey text, faint grids, and a colourway that starts with the scene colours.
TEMPLATE = go.layout.Template(
    layout=go.Layout(
        font=dict(family=_FONT, size=14, color=COLORS["text"]),
        title=dict(font=dict(size=18, color=COLORS["text"]), x=0.01, xanchor="left"),
        paper_bgcolor="rgba(0, 0, 0, 0)",
        plot_bgcolor="rgba(0, 0, 0, 0)",
        colorway=[COLORS["robot"], COLORS["follower"], COLORS["goal"], COLORS["outcome"],
                  COLORS["highlight"], COLORS["counterfactual"], COLORS["pedestrian"]],
        xaxis=dict(gridcolor=COLORS["grid"], zerolinecolor=COLORS["grid"],
                   linecolor=COLORS["grid"], tickcolor=COLORS["grid"], automargin=True),
        yaxis=dict(gridcolor=COLORS["grid"], zerolinecolor=COLORS["grid"],
                   linecolor=COLORS["grid"], tickcolor=COLORS["grid"], automargin=True),
        legend=dict(bgcolor="rgba(0, 0, 0, 0)"),
        hoverlabel=dict(font=dict(family=_FONT, size=13)),
        colorscale=dict(sequential="Viridis", diverging="RdBu"),
    )
)


def apply_style(fig: go.Figure, *, title: str | None = None) -> go.Figure:
    """Apply :data:`TEMPLATE` (and a title) to ``fig`` in place; returns ``fig``."""
    fig.update_layout(template=TEMPLATE)
    if title is not None:
        fig.update_layout(title_text=title)
    return fig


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
_KIND_COLOR = {"robot": COLORS["robot"], "outcome": COLORS["outcome"],
               "follower": COLORS["follower"], "other": COLORS["pedestrian"]}
_KIND_LABEL = {"robot": "robot behaviour", "outcome": "perception (rated)",
               "follower": "follower response", "other": "other"}

# Tie-break order inside a layer: the order the paper discusses the variables in.
_CANONICAL = tuple(NODE_KINDS)

# Geometry of the static figure, shared by the layout search so that "an arrow passes
# through a label" is judged in the pixels the figure is drawn in.
_DAG_WIDTH, _DAG_HEIGHT = 1400, 900
_DAG_MARGIN = dict(l=20, r=20, t=70, b=20)
_LABEL_SIZE = 15            # px, monospace
_CHAR_W = 0.6 * _LABEL_SIZE  # width of a monospace character
_PAD = 7                    # px between label and box edge
_BOX_H = _LABEL_SIZE * 1.25 + 2 * _PAD
_X_STEP = 0.5               # x positions are multiples of this (in slot units)
_GAP = 120                  # px at least between two boxes of one layer (room for arrowheads)
_PYVIS_SCALE = (260.0, 140.0)  # px per layout unit (x, y) in the interactive view


def _edge_list(edges) -> list[tuple[str, str]]:
    """(parent, child) string pairs from an edge list or any object with ``.edges``."""
    raw = getattr(edges, "edges", edges)
    out: list[tuple[str, str]] = []
    for e in raw:
        try:
            parent, child = e
        except (TypeError, ValueError):
            raise ConfigError(f"DAG edge {e!r}: expected a (parent, child) pair of "
                              "variable names.") from None
        out.append((str(parent), str(child)))
    if not out:
        raise ConfigError("the DAG has no edges; expected at least one (parent, child) pair.")
    return list(dict.fromkeys(out))  # drop duplicates, keep order


def _digraph(edges) -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_edges_from(_edge_list(edges))
    if not nx.is_directed_acyclic_graph(g):
        cycle = " -> ".join(u for u, _ in nx.find_cycle(g))
        raise ConfigError(f"the structure has a cycle ({cycle}); expected a DAG. Remove one "
                          "of the cycle's edges.")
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


def _layout_cost(xs: np.ndarray, ys: np.ndarray, e_idx: np.ndarray,
                 half: np.ndarray, geo: _Geometry) -> float:
    """How unreadable a placement is: arrows through other nodes' boxes (worst), crossing
    arrows, then long horizontal detours and distance from the centre."""
    px = np.stack([xs * geo.px_x, ys * geo.px_y], axis=1)  # (N, 2) pixels
    a, b = px[e_idx[:, 0]], px[e_idx[:, 1]]                 # (E, 2) endpoints
    t = np.linspace(0.0, 1.0, 41)[None, :, None]
    pts = a[:, None, :] + t * (b - a)[:, None, :]           # (E, K, 2) points along arrows
    inside = ((np.abs(pts[:, :, None, 0] - px[None, None, :, 0]) < half[None, None, :, 0] + 10)
              & (np.abs(pts[:, :, None, 1] - px[None, None, :, 1]) < half[None, None, :, 1] + 8))
    hits = inside.any(axis=1)                               # (E, N)
    incident = np.zeros_like(hits)
    incident[np.arange(len(e_idx)), e_idx[:, 0]] = True
    incident[np.arange(len(e_idx)), e_idx[:, 1]] = True
    through = int((hits & ~incident).sum())
    # proper crossings between arrows that share no node
    r = b - a
    d = a[None, :, :] - a[:, None, :]                        # (E, E, 2): q_j - p_i
    den = r[:, None, 0] * r[None, :, 1] - r[:, None, 1] * r[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (d[..., 0] * r[None, :, 1] - d[..., 1] * r[None, :, 0]) / den
        v = (d[..., 0] * r[:, None, 1] - d[..., 1] * r[:, None, 0]) / den
    disjoint = ((e_idx[:, None, 0] != e_idx[None, :, 0]) & (e_idx[:, None, 0] != e_idx[None, :, 1])
                & (e_idx[:, None, 1] != e_idx[None, :, 0]) & (e_idx[:, None, 1] != e_idx[None, :, 1]))
    cross = disjoint & (np.abs(den) > 1e-9) & (u > 0) & (u < 1) & (v > 0) & (v < 1)
    crossings = int(np.triu(cross, 1).sum())
    # boxes in one layer must not overlap
    same_layer = ys[:, None] == ys[None, :]
    too_close = np.abs(px[:, None, 0] - px[None, :, 0]) < half[:, None, 0] + half[None, :, 0] + _GAP
    overlap = int(np.triu(same_layer & too_close, 1).sum())
    detour = float(np.abs(xs[e_idx[:, 0]] - xs[e_idx[:, 1]]).sum())
    return 1000.0 * overlap + 100.0 * through + 10.0 * crossings + detour + 0.1 * float(
        np.abs(xs).sum())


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
    xs = np.array([j - (len(layer) - 1) / 2 for layer in layers for j in range(len(layer))],
                  dtype=float)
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


def dag_figure(edges, *, node_info: Mapping[str, str] | None = None,
               highlight: Iterable[str] = (), marginals: Mapping[str, Any] | None = None,
               evidence: Mapping[str, int] | None = None,
               title: str | None = None) -> go.Figure:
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
        A probability vector per node (e.g. :func:`causalnav.inference.posterior_marginals`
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
        raise ConfigError(f"highlight names node(s) {sorted(unknown)} that are not in the "
                          f"DAG; expected some of {', '.join(nodes)}.")
    n_layers = int(round(-min(y for _, y in pos.values()))) + 1
    span = max(2.0, max(abs(x) for x, _ in pos.values()))
    geo = _Geometry(n_layers, span)

    fig = go.Figure()
    kinds = [_node_kind(n) for n in nodes]
    hover = [f"<b>{n}</b><br>{_KIND_LABEL[k]}"
             + (f"<br><br>{_hover_html(node_info[n])}" if n in node_info else "")
             for n, k in zip(nodes, kinds)]
    fig.add_trace(go.Scatter(
        name="nodes", x=[pos[n][0] for n in nodes], y=[pos[n][1] for n in nodes],
        mode="markers", showlegend=False, customdata=nodes, hovertext=hover,
        hoverinfo="text",
        # the marker sits under its label box and makes the whole box hoverable
        marker=dict(symbol="square", size=_BOX_H, opacity=0.01,
                    color=[_KIND_COLOR[k] for k in kinds]),
    ))
    for kind in ("robot", "outcome", "follower", "other"):
        if kind in kinds:  # legend entries only
            fig.add_trace(go.Scatter(
                name=_KIND_LABEL[kind], x=[None], y=[None], mode="markers",
                marker=dict(symbol="square", size=14, color=_KIND_COLOR[kind]),
                hoverinfo="skip"))

    annotations = []
    for parent, child in edge_list:
        (x0, y0), (x1, y1) = pos[parent], pos[child]
        dx, dy = (x0 - x1) * geo.px_x, (y0 - y1) * geo.px_y
        both = parent in marked and child in marked
        annotations.append(dict(
            x=x1, y=y1, ax=x0, ay=y0, xref="x", yref="y", axref="x", ayref="y", text="",
            showarrow=True, arrowhead=2, arrowsize=1.1, arrowwidth=2.6 if both else 1.6,
            arrowcolor=COLORS["highlight"] if both else COLORS["edge"],
            standoff=_boundary(child, dx, dy) + 2, startstandoff=_boundary(parent, dx, dy) + 1,
            hovertext=f"{parent} → {child}",
        ))
    for n, k in zip(nodes, kinds):
        on = n in marked
        annotations.append(dict(
            x=pos[n][0], y=pos[n][1], xref="x", yref="y", text=n, showarrow=False,
            font=dict(family=_MONO, size=_LABEL_SIZE, color=COLORS["on_color"]),
            bgcolor=_KIND_COLOR[k], borderpad=_PAD - (3 if on else 1),
            bordercolor=COLORS["highlight"] if on else _KIND_COLOR[k],
            borderwidth=3 if on else 1, opacity=1.0,
        ))
    extra = (_marginal_bars(annotations, pos, marginals or {}, evidence or {})
             if marginals or evidence else {})
    fig.update_layout(
        annotations=annotations, width=_DAG_WIDTH, height=_DAG_HEIGHT,
        margin=_DAG_MARGIN, hovermode="closest", dragmode=False,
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
    return "".join(_SPARK[int(round((len(_SPARK) - 1) * v / top))] if np.isfinite(v) else "?"
                   for v in p)


def _marginal_bars(annotations: list, pos, marginals, evidence) -> dict:
    """Each node's probability vector right of its box as a bar sparkline with the most
    probable value (in place); an observed node gets its value instead. Annotations are
    offset in pixels from the node, so they stay beside it at any figure width."""
    for n in [*evidence, *marginals]:
        if n not in pos:
            raise ConfigError(f"marginals / evidence name {n!r}, which is not a node of the "
                              "DAG.")
    shown = {}
    for n in pos:
        if n in evidence:
            text = f"= {int(evidence[n])} (observed)"
        elif n in marginals:
            p = np.asarray(marginals[n], dtype=float)
            shown[n] = [float(v) for v in p]
            label = (f"P(1) = {p[1]:.2f}" if len(p) == 2 else
                     f"most likely {int(np.nanargmax(p))}: {np.nanmax(p):.2f}")
            text = f"<span style='color:{COLORS['highlight']}'>{_sparkline(p)}</span> {label}"
        else:
            continue
        annotations.append(dict(x=pos[n][0], y=pos[n][1], xref="x", yref="y",
                                xanchor="left", xshift=_box_half(n)[0] + 6, showarrow=False,
                                text=text, font=dict(family=_MONO, size=13,
                                                     color=COLORS["text"]),
                                bgcolor="rgba(255, 255, 255, 0.85)"))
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
    re.IGNORECASE)


def dag_html(edges, *, node_info: Mapping[str, str] | None = None,
             height: str = "600px") -> str:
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

    from .export import external_resources

    edge_list = _edge_list(edges)
    pos = dag_layout(edge_list)
    node_info = dict(node_info or {})
    net = Network(height=height, width="100%", directed=True, cdn_resources="in_line",
                  bgcolor="rgba(0,0,0,0)")
    sx, sy = _PYVIS_SCALE
    for n, (x, y) in pos.items():
        kind = _node_kind(n)
        tip = f"{n}\n{_KIND_LABEL[kind]}" + (f"\n\n{node_info[n]}" if n in node_info else "")
        net.add_node(n, label=n, title=tip, x=x * sx, y=-y * sy, physics=False, shape="box",
                     color=dict(background=_KIND_COLOR[kind], border=_KIND_COLOR[kind],
                                highlight=dict(background=_KIND_COLOR[kind],
                                               border=COLORS["highlight"])),
                     font=dict(color=COLORS["on_color"], face="monospace", size=15),
                     margin=8)
    for parent, child in edge_list:
        net.add_edge(parent, child, color=COLORS["edge"], width=1.6)
    net.set_options(json.dumps({
        "physics": {"enabled": False},
        "edges": {"arrows": {"to": {"enabled": True, "scaleFactor": 0.8}},
                  "smooth": False},
        "interaction": {"hover": True, "tooltipDelay": 80, "dragNodes": True},
    }))
    html = _EXTERNAL_TAG.sub("", net.generate_html())
    # vis-network's tooltip is nowrap; keep the line breaks of node_info
    html = html.replace("</head>", "<style>.vis-tooltip{white-space:pre-line}</style>\n"
                        "</head>", 1)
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
    lines = ["digraph causalnav {", "  rankdir=TB;",
             '  node [shape=box, style="filled", fontname="monospace", fontcolor="white"];']
    for n in nodes:
        color = _KIND_COLOR[_node_kind(n)]
        lines.append(f'  {_dot_id(n)} [fillcolor="{color}", color="{color}"];')
    for parent, child in edge_list:
        lines.append(f"  {_dot_id(parent)} -> {_dot_id(child)};")
    lines.append("}")
    return "\n".join(lines) + "\n"


# =============================================================================================
# Top-down animation (original vs counterfactual robot behaviour)
# =============================================================================================
# The paper's study videos (Fig. "topdown_navigation"): robot blue arrow, follower red, other
# agents grey, goal a green rectangle, obstacles black on white, and grey outside the 7.2 m
# map crop around the robot; the robot stays centred facing up while the scene moves.

#: Views of :func:`topdown_animation`: the world frame, or centred on the robot facing up.
TOPDOWN_VIEWS = ("world", "robot")
#: Layouts: two panels with a shared scale, or both robots in one panel.
TOPDOWN_LAYOUTS = ("side_by_side", "overlay")

_CROP_M = 7.2              # the paper's local map crop (its public space), metres
_ROBOT_VIEW_HALF_M = 4.5   # half-width of the robot-centred view, metres
_ROBOT_VIEW_CELL_M = 0.2   # map cell drawn in the robot view (36 x 36 over the crop)
_WORLD_MAP_CELLS = 12_000  # at most this many map cells drawn in the world view
_WORLD_PAD_M = 1.5         # margin around the scene in the world view
_GOAL_HALF_M = 0.4         # the goal is drawn as a 0.8 m square
_COLLISION = "#d62728"     # red, for flagged collisions (an "x", never an arrow)
_OUTSIDE = "rgba(128, 128, 128, 0.35)"   # grey beyond the map crop (robot view)
_MAP_SCALE = [[0.0, "#ffffff"], [0.5, "#c8c8c8"], [1.0, COLORS["obstacle"]]]
_AGENT_COLUMN = re.compile(r"^agent_(.+)_x$")


def _scene_arrays(frames) -> dict:
    """Poses of one sample's frames as arrays (world metres, radians)."""
    col = lambda c: frames[c].to_numpy(dtype=float)  # noqa: E731
    agents = [m.group(1) for c in frames.columns if (m := _AGENT_COLUMN.match(c))
              and f"agent_{m.group(1)}_y" in frames]
    n = len(frames)
    ax = np.full((n, len(agents)), np.nan)
    ay, ath = ax.copy(), np.zeros((n, len(agents)))
    for j, a in enumerate(agents):
        ax[:, j], ay[:, j] = col(f"agent_{a}_x"), col(f"agent_{a}_y")
        if f"agent_{a}_theta" in frames:
            ath[:, j] = np.nan_to_num(col(f"agent_{a}_theta"))
    return {"t": col("t"), "robot": np.column_stack([col("robot_x"), col("robot_y"),
                                                     col("robot_theta")]),
            "human": np.column_stack([col("human_x"), col("human_y"), col("human_theta")]),
            "goal": np.column_stack([col("goal_x"), col("goal_y")]),
            "ax": ax, "ay": ay, "ath": ath}


class _View:
    """World -> screen coordinates for one frame: identity, or centred on a robot pose."""

    def __init__(self, view: str, pose=None):
        self.robot = view == "robot"
        if self.robot:
            self.x0, self.y0, th = (float(v) for v in pose)
            self.th = th
            self.s, self.c = float(np.sin(th)), float(np.cos(th))

    def xy(self, x, y):
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if not self.robot:
            return x, y
        dx, dy = x - self.x0, y - self.y0
        return dx * self.s - dy * self.c, dx * self.c + dy * self.s

    def world(self, sx, sy):
        """Screen -> world (robot view only)."""
        return (self.x0 + sx * self.s + sy * self.c, self.y0 - sx * self.c + sy * self.s)

    def marker_angle(self, heading):
        """plotly ``marker.angle`` (degrees clockwise from up) of a world heading."""
        heading = np.asarray(heading, dtype=float)
        if self.robot:
            return np.degrees(self.th - heading)
        return 90.0 - np.degrees(heading)


def _map_values(occupancy_map, x, y) -> np.ndarray:
    """1 occupied, 0 free, 0.5 unknown, NaN outside the map, at world points."""
    row, col = occupancy_map.world_to_cell(x, y)
    row, col = np.asarray(row), np.asarray(col)
    h, w = occupancy_map.shape
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    out = np.full(row.shape, np.nan)
    r, c = row[inside], col[inside]
    out[inside] = np.where(occupancy_map.occupied[r, c], 1.0,
                           np.where(occupancy_map.occupancy[r, c] < 0, 0.5, 0.0))
    return out


def _block_reduce(v: np.ndarray, f: int) -> np.ndarray:
    """f x f blocks of map values -> one: occupied wins (thin walls stay), then free."""
    if f <= 1:
        return v
    h, w = (v.shape[0] // f) * f, (v.shape[1] // f) * f
    b = v[:h, :w].reshape(h // f, f, w // f, f).swapaxes(1, 2).reshape(h // f, w // f, -1)
    occ = np.any(b == 1.0, axis=2)
    free = np.any(b == 0.0, axis=2)
    unknown = np.any(b == 0.5, axis=2)
    return np.where(occ, 1.0, np.where(free, 0.0, np.where(unknown, 0.5, np.nan)))


_MAP_IMAGE_PX = 1200  # the map image's longer side, pixels (see _map_image)


def _map_image(mx: np.ndarray, my: np.ndarray, z: np.ndarray) -> tuple[str, tuple]:
    """A map grid (cell centres, values in [0, 1]) as a PNG data URI, in the map colours,
    and its extent ``(x0, x1, y0, y1)`` in metres (cell edges)."""
    import base64
    import io

    from PIL import Image

    stops = np.array([s for s, _ in _MAP_SCALE])
    rgb = np.array([[int(c[i:i + 2], 16) for i in (1, 3, 5)] for _, c in _MAP_SCALE], float)
    v = np.clip(np.nan_to_num(np.asarray(z, float), nan=0.5), 0, 1)
    pixels = np.stack([np.interp(v, stops, rgb[:, j]) for j in range(3)], axis=-1)
    image = Image.fromarray(np.round(pixels[::-1]).astype(np.uint8), "RGB")  # top row first
    # Browsers stretch a layout image smoothly: upsampled (nearest) to about the pixels of a
    # plot area, the cell edges stay sharp. Three colours: a palette PNG of a few kB.
    k = max(1, int(np.ceil(_MAP_IMAGE_PX / max(image.size))))
    image = image.resize((image.width * k, image.height * k), Image.NEAREST)
    buf = io.BytesIO()
    image.convert("P", palette=Image.ADAPTIVE, colors=16).save(buf, format="PNG",
                                                                optimize=True)
    dx = float(mx[1] - mx[0]) if len(mx) > 1 else 1.0
    dy = float(my[1] - my[0]) if len(my) > 1 else 1.0
    box = (float(mx[0]) - dx / 2, float(mx[-1]) + dx / 2, float(my[0]) - dy / 2,
           float(my[-1]) + dy / 2)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode(), box


def _world_map(occupancy_map, xr, yr):
    """Map values on a world-aligned grid over the ranges, at most _WORLD_MAP_CELLS cells."""
    res = occupancy_map.resolution
    span = max(xr[1] - xr[0], yr[1] - yr[0])
    factor = max(1, int(np.ceil(span / res / np.sqrt(_WORLD_MAP_CELLS))))
    nx_ = max(1, int((xr[1] - xr[0]) / res) // factor * factor)
    ny_ = max(1, int((yr[1] - yr[0]) / res) // factor * factor)
    xs = xr[0] + (np.arange(nx_) + 0.5) * res
    ys = yr[0] + (np.arange(ny_) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    z = _block_reduce(_map_values(occupancy_map, gx, gy), factor)
    cx = xs[: len(xs) // factor * factor].reshape(-1, factor).mean(axis=1) if factor > 1 else xs
    cy = ys[: len(ys) // factor * factor].reshape(-1, factor).mean(axis=1) if factor > 1 else ys
    return cx, cy, z


def _robot_map(occupancy_map, view: _View):
    """Map values on the robot-centred crop (2 x 2 samples per drawn cell, reduced)."""
    n = int(round(_CROP_M / _ROBOT_VIEW_CELL_M))
    fine = (np.arange(2 * n) + 0.5) * (_ROBOT_VIEW_CELL_M / 2) - _CROP_M / 2
    sx, sy = np.meshgrid(fine, fine)
    wx, wy = view.world(sx, sy)
    z = _block_reduce(_map_values(occupancy_map, wx, wy), 2)
    centres = (np.arange(n) + 0.5) * _ROBOT_VIEW_CELL_M - _CROP_M / 2
    return centres, centres, z


def _goal_polygon(gx: float, gy: float, view: _View):
    h = _GOAL_HALF_M
    px = np.array([gx - h, gx + h, gx + h, gx - h, gx - h])
    py = np.array([gy - h, gy - h, gy + h, gy + h, gy - h])
    return view.xy(px, py)


def _goal_direction(goal, view: "_View", common: dict) -> dict:
    """Robot view: a green arrow at the view's edge pointing at a goal outside the view."""
    gx, gy = view.xy(goal[0], goal[1])
    gx, gy = float(gx), float(gy)
    edge = _ROBOT_VIEW_HALF_M - 0.3
    far = max(abs(gx), abs(gy)) > _ROBOT_VIEW_HALF_M
    x, y, angle = [], [], []
    if far:
        f = edge / max(abs(gx), abs(gy))
        x, y = [gx * f], [gy * f]
        angle = [float(90.0 - np.degrees(np.arctan2(gy, gx)))]
    return dict(common, name="goal direction", x=x, y=y, mode="markers",
                legendgroup="goal", showlegend=False,
                marker=dict(symbol="arrow", size=14, color=COLORS["goal"], angle=angle))


def _world_ranges(scenes) -> tuple[list[float], list[float]]:
    xs, ys = [], []
    for s in scenes:
        for a, b in ((s["robot"][:, 0], s["robot"][:, 1]), (s["human"][:, 0], s["human"][:, 1]),
                     (s["goal"][:, 0], s["goal"][:, 1]), (s["ax"].ravel(), s["ay"].ravel())):
            ok = np.isfinite(a) & np.isfinite(b)
            xs.append(a[ok])
            ys.append(b[ok])
    x, y = np.concatenate(xs), np.concatenate(ys)
    cx, cy = (x.min() + x.max()) / 2, (y.min() + y.max()) / 2
    half = max(x.max() - x.min(), y.max() - y.min()) / 2 + _WORLD_PAD_M
    return [cx - half, cx + half], [cy - half, cy + half]


def _dynamic_traces(scene, k: int, view: _View, panel: str, *, show_legend: bool,
                    collisions, robot_label: str = "robot", robot_opacity: float = 1.0,
                    scene_parts: bool = True) -> list[dict]:
    """The moving parts of one panel at frame k, as trace dicts (names are the roles)."""
    r = scene["robot"]
    out = []
    common = dict(type="scatter", meta=panel, hoverinfo="skip")
    if scene_parts:
        gx, gy = _goal_polygon(scene["goal"][k, 0], scene["goal"][k, 1], view)
        out.append(dict(common, name="goal", x=gx, y=gy, mode="lines",
                        fill="toself", fillcolor=COLORS["goal"], opacity=0.6,
                        line=dict(color=COLORS["goal"], width=1), legendgroup="goal",
                        showlegend=show_legend))
        hx, hy = view.xy(scene["human"][: k + 1, 0], scene["human"][: k + 1, 1])
        out.append(dict(common, name="follower trail", x=hx, y=hy,
                        mode="lines", line=dict(color=COLORS["follower"], width=2, dash="dot"),
                        opacity=0.6, legendgroup="follower", showlegend=False))
    if scene_parts and view.robot:
        out.append(_goal_direction(scene["goal"][k], view, common))
    tx, ty = view.xy(r[: k + 1, 0], r[: k + 1, 1])
    out.append(dict(common, name=f"{robot_label} trail", x=tx, y=ty,
                    mode="lines", line=dict(color=COLORS["robot"], width=2.5),
                    opacity=0.7 * robot_opacity, legendgroup=robot_label, showlegend=False))
    if scene_parts:
        ax, ay = view.xy(scene["ax"][k], scene["ay"][k])
        ok = np.isfinite(ax) & np.isfinite(ay)
        out.append(dict(common, name="pedestrians", x=ax[ok], y=ay[ok],
                        mode="markers", legendgroup="pedestrians", showlegend=show_legend,
                        marker=dict(symbol="arrow", size=15, color=COLORS["pedestrian"],
                                    angle=view.marker_angle(scene["ath"][k][ok]))))
        hx, hy = view.xy(scene["human"][k, 0], scene["human"][k, 1])
        out.append(dict(common, name="follower", x=np.atleast_1d(hx), y=np.atleast_1d(hy), mode="markers",
                        legendgroup="follower", showlegend=show_legend,
                        marker=dict(symbol="arrow", size=18, color=COLORS["follower"],
                                    angle=np.atleast_1d(view.marker_angle(scene["human"][k, 2])))))
    px, py = view.xy(r[k, 0], r[k, 1])
    out.append(dict(common, name=robot_label, x=np.atleast_1d(px), y=np.atleast_1d(py), mode="markers",
                    legendgroup=robot_label, showlegend=show_legend, opacity=robot_opacity,
                    marker=dict(symbol="arrow", size=22, color=COLORS["robot"],
                                line=dict(color=COLORS["on_color"], width=1),
                                angle=np.atleast_1d(view.marker_angle(r[k, 2])))))
    if collisions is not None and collisions.any:
        idx = list(collisions.frames)
        cx, cy = view.xy(r[idx, 0], r[idx, 1])
        out.append(dict(common, name="collision", x=cx, y=cy,
                        mode="markers", legendgroup="collision", showlegend=show_legend,
                        marker=dict(symbol="x", size=11, color=_COLLISION,
                                    line=dict(color=_COLLISION, width=1))))
    return out


def _moving_part(trace: dict) -> dict:
    """What a frame must carry of a trace: positions, values, marker angles (plotly.js
    merges it into the trace; colours, names and the rest stay those of the base figure)."""
    out = {k: _plain(trace[k]) for k in ("type", "x", "y", "z") if k in trace}
    angle = trace.get("marker", {}).get("angle")
    if angle is not None:
        out["marker"] = {"angle": _plain(angle)}
    return out


def _plain(v):
    """Short 1-D arrays as lists: plotly validates those faster than numpy arrays (whose
    dataframe-library check costs ~0.3 ms each); the map's 2-D values stay an array."""
    if isinstance(v, np.ndarray) and v.ndim == 1:
        return v.tolist()
    return v


def _tick_step(span: float, length_px: float) -> float:
    """A 1-2-5 tick step giving ticks about 80 px apart over ``span`` data units."""
    raw = max(span, 1e-9) * 80.0 / max(length_px, 1.0)
    base = 10.0 ** np.floor(np.log10(raw))
    return float(next(m * base for m in (1, 2, 5, 10) if m * base >= raw * 0.999))


def realised_probability(cf) -> float | None:
    """The P shown in the counterfactual panel: P(target high) of the behaviour realised.

    ``cf.realised_probability`` (the model's P(target = 1) at the parent state the
    synthesized trajectory really lands in, the minimum over the targets for ``"both"``)
    where the counterfactual carries it (not None, not NaN); otherwise the smallest of
    ``cf.probabilities`` (the counterfactual's P with full evidence, over the target's
    outcomes). None when neither is known.
    """
    value = getattr(cf, "realised_probability", None)
    if value is not None and float(value) == float(value):
        return float(value)
    probs = dict(getattr(cf, "probabilities", None) or {})
    wanted = [o for o in probs if cf.target in (o, "both")]
    return float(min(probs[o] for o in wanted)) if wanted else None


def topdown_animation(cf, *, view: str = "world", occupancy_map=None,
                      layout: str = "side_by_side", title: str | None = None) -> go.Figure:
    """Animated top-down view of the original and the counterfactual robot behaviour.

    Parameters
    ----------
    cf : causalnav.behavior.Counterfactual
        From :func:`causalnav.behavior.synthesize`.
    view : {"world", "robot"}
        ``"world"``: the world frame, a static map crop around the scene. ``"robot"``: as the
        paper's study videos, the robot fixed at the centre facing up and everything else
        (map, goal, follower, pedestrians, trails) moving around it; the 7.2 m map crop
        around the robot is drawn, grey beyond it.
    occupancy_map : OccupancyMap or False, optional
        The map to draw; default the sample's scene map carried by ``cf``; ``False`` for
        none.
    layout : {"side_by_side", "overlay"}
        Two panels (original left, counterfactual right) with the same scale, or one panel
        with the original robot faded behind the counterfactual one (centred on the
        counterfactual robot in the robot view).
    title : str, optional

    Returns
    -------
    go.Figure
        One plotly frame per bundle frame (named ``"0"``, ``"1"``, ...), a play/pause menu
        and a time slider. Traces carry the panel in ``meta`` (``"original"``,
        ``"counterfactual"``, or ``"overlay"``) and the role as ``name`` (``map``, ``goal``,
        ``robot``, ``robot trail``, ``follower``, ``follower trail``, ``pedestrians``,
        ``collision``; in the overlay also ``original robot`` and its trail). Frames update
        every trace except the world view's static map. The counterfactual panel carries
        an annotation (``name="realised P"``) with :func:`realised_probability`. Axes have
        fixed margins and a linear tick step, so that the Pillow frames of
        :mod:`causalnav.raster` reproduce the panels pixel for pixel.

    Raises
    ------
    ConfigError
        Unknown view or layout.
    """
    if view not in TOPDOWN_VIEWS:
        raise ConfigError(f"view={view!r}: expected one of {', '.join(TOPDOWN_VIEWS)} "
                          "('robot' keeps the robot centred, as in the paper's videos).")
    if layout not in TOPDOWN_LAYOUTS:
        raise ConfigError(f"layout={layout!r}: expected one of {', '.join(TOPDOWN_LAYOUTS)}.")
    omap = getattr(cf, "occupancy_map", None) if occupancy_map is None else (
        None if occupancy_map is False else occupancy_map)
    orig, new = _scene_arrays(cf.original), _scene_arrays(cf.frames)
    t = new["t"]
    n = len(t)
    short = {"robot_pos_change": "position", "robot_rotation_change": "rotation",
             "total_robot_rotation": "total rotation",
             "initial_robot_rotation": "initial rotation"}
    # every interval the solution changes (unchanged ones are left out)
    change = ", ".join(f"{label} {cf.start.get(v)} → {cf.solution[v]}"
                       for v, label in short.items()
                       if v in cf.solution and cf.solution[v] != cf.start.get(v)) or "no change"
    if layout == "side_by_side":
        panels = [("original", orig, cf.original_collisions, None),
                  ("counterfactual", new, cf.collisions, None)]
        titles = ["Original", f"Counterfactual<br><sup>{change}</sup>"]
    else:
        panels = [("overlay", new, cf.collisions, orig)]
        titles = [f"Original (faded) and counterfactual<br><sup>{change}</sup>"]
    n_panels = len(panels)
    from plotly.subplots import make_subplots

    fig = make_subplots(rows=1, cols=n_panels, subplot_titles=titles,
                        horizontal_spacing=0.06)
    if view == "world":
        xr, yr = _world_ranges([orig, new])
    else:
        h = _ROBOT_VIEW_HALF_M
        xr, yr = [-h, h], [-h, h]

    def views_at(k):
        return [_View(view, scene["robot"][k]) for _, scene, _, _ in panels]

    def panel_traces(k, views, with_static: bool):
        """All traces of every panel at frame k; static ones only when asked."""
        traces, axes = [], []
        for p, ((name, scene, coll, behind), v) in enumerate(zip(panels, views)):
            first = p == 0
            # The world view's map is a layout image (below): an animation whose frames leave
            # a heatmap out drops it during Play in the browser; an image survives frames.
            if omap is not None and view == "robot":
                mx, my, z = _robot_map(omap, v)
                traces.append(dict(type="heatmap", name="map", meta=name, x=mx,
                                   y=my, z=z,
                                   colorscale=_MAP_SCALE, zmin=0, zmax=1, showscale=False,
                                   hoverinfo="skip", showlegend=False))
                axes.append(p)
            if behind is not None:  # the overlay's original robot, under everything else
                for tr in _dynamic_traces(behind, k, v, name, show_legend=first,
                                          collisions=None, robot_label="original robot",
                                          robot_opacity=0.35, scene_parts=False):
                    traces.append(tr)
                    axes.append(p)
            label = "robot" if behind is None else "counterfactual robot"
            for tr in _dynamic_traces(scene, k, v, name, show_legend=first, collisions=coll,
                                      robot_label=label):
                traces.append(tr)
                axes.append(p)
        return traces, axes

    base, axes = panel_traces(0, views_at(0), with_static=True)
    for tr, p in zip(base, axes):
        tr = {k: _plain(v) for k, v in tr.items()}
        if "marker" in tr:
            tr["marker"] = {k: _plain(v) for k, v in tr["marker"].items()}
        fig.add_trace(tr, row=1, col=p + 1)
    if omap is not None and view == "world":
        source, box = _map_image(*_world_map(omap, xr, yr))
        for p in range(n_panels):
            sx = "" if p == 0 else str(p + 1)
            fig.add_layout_image(source=source, xref=f"x{sx}", yref=f"y{sx}", x=box[0],
                                 y=box[3], sizex=box[1] - box[0], sizey=box[3] - box[2],
                                 xanchor="left", yanchor="top", sizing="stretch",
                                 layer="below", name="map")
    dynamic = list(range(len(base)))
    frames = []
    for k in range(n):
        traces, _ = panel_traces(k, views_at(k), with_static=False)
        frames.append(dict(name=str(k), data=[_moving_part(tr) for tr in traces],
                           traces=dynamic))
    fig.frames = frames

    # axes: equal scale, same ranges in every panel. Ticks and margins are fixed (no
    # automargin, a linear tick step) so that the panels' pixel geometry follows from the
    # layout alone: the Pillow frames of causalnav.raster draw the same picture.
    width, height = (1100 if n_panels == 2 else 640), 720
    margin = dict(l=70, r=20, t=130, b=150)
    side_px = min((width - margin["l"] - margin["r"]) * (1.0 - 0.06 * (n_panels - 1))
                  / n_panels, height - margin["t"] - margin["b"])
    dtick = _tick_step(xr[1] - xr[0], side_px)
    x_title, y_title = (("x (m)", "y (m)") if view == "world"
                        else ("right of the robot (m)", "ahead of the robot (m)"))
    ticks = dict(tickmode="linear", tick0=0.0, dtick=dtick, automargin=False,
                 showgrid=False, zeroline=False, constrain="domain")
    for p in range(n_panels):
        sx = "" if p == 0 else str(p + 1)
        fig.update_layout({f"xaxis{sx}": dict(ticks, range=xr, title_text=x_title,
                                              scaleanchor=f"y{sx}", scaleratio=1),
                           f"yaxis{sx}": dict(ticks, range=yr,
                                              title_text=y_title if p == 0 else None)})
        if view == "robot" and omap is not None:
            # grey beyond the map crop, as in the paper's videos
            fig.add_shape(type="rect", x0=xr[0], x1=xr[1], y0=yr[0], y1=yr[1], layer="below",
                          fillcolor=_OUTSIDE, line_width=0, xref=f"x{sx}", yref=f"y{sx}")
    # collision flags
    for p, (name, _, coll, _) in enumerate(panels):
        if coll is not None and coll.any:
            sx = "" if p == 0 else str(p + 1)
            fig.add_annotation(text=f"⚠ {coll.describe()}", xref=f"x{sx} domain",
                               yref=f"y{sx} domain", x=0.5, y=0.01, showarrow=False,
                               font=dict(color=_COLLISION, size=13), bgcolor="rgba(255,255,255,0.8)")

    # the realised P of the counterfactual behaviour, in its panel
    p_real = realised_probability(cf)
    if p_real is not None:
        sx = "" if n_panels == 1 else str(n_panels)
        outcome = cf.target if cf.target != "both" else "both outcomes"
        fig.add_annotation(text=f"realised P({outcome} high) = {p_real:.2f}",
                           xref=f"x{sx} domain", yref="paper", x=1.0, y=1.09,
                           xanchor="right", yanchor="bottom", showarrow=False,
                           font=dict(color=COLORS["counterfactual"], size=14),
                           name="realised P")

    rate = (n - 1) / (t[-1] - t[0]) if n > 1 and t[-1] > t[0] else 5.0
    duration = 1000.0 / rate
    redraw = view == "robot"
    fig.update_layout(
        updatemenus=[dict(type="buttons", direction="left", x=0.0, y=-0.17, xanchor="left",
                          yanchor="top", showactive=False, buttons=[
                              dict(label="▶ Play", method="animate",
                                   args=[None, {"frame": {"duration": duration, "redraw": redraw},
                                                "fromcurrent": True, "mode": "immediate",
                                                "transition": {"duration": 0}}]),
                              dict(label="❚❚ Pause", method="animate",
                                   args=[[None], {"frame": {"duration": 0, "redraw": False},
                                                  "mode": "immediate",
                                                  "transition": {"duration": 0}}])])],
        sliders=[dict(active=0, x=0.2, y=-0.13, len=0.8, xanchor="left", yanchor="top",
                      currentvalue=dict(prefix="t = ", suffix=" s", xanchor="right"),
                      pad=dict(t=10),
                      steps=[dict(label=f"{t[k] - t[0]:.1f}", method="animate",
                                  args=[[str(k)], {"mode": "immediate",
                                                   "frame": {"duration": 0, "redraw": redraw},
                                                   "transition": {"duration": 0}}])
                             for k in range(n)])],
        width=width, height=height, margin=margin,
        legend=dict(orientation="h", x=0.0, xanchor="left", y=1.09, yanchor="bottom"),
    )
    apply_style(fig, title=title or f"Sample {cf.sample_id}: original vs counterfactual "
                                    f"robot behaviour ({cf.target})")
    fig.update_layout(title=dict(y=0.98, yanchor="top"))
    return fig


# =============================================================================================
# Clusters and intervals (paper Alg. 1): what each interval index means, in real units
# =============================================================================================

_PANEL_COLS = 4


def _unit(variable: str):
    from .features import UNITS

    return UNITS[variable]


def cluster_figure(discretizer, variable: str, *, highlight: Iterable[int] = (),
                   title: str | None = None) -> go.Figure:
    """Centroids of a time-series variable, one panel per cluster, with member spread.

    Parameters
    ----------
    discretizer : fitted :class:`causalnav.discretize.Discretizer`
    variable : str
        One of ``robot_pos_change``, ``robot_rotation_change``, ``human_pos_change``.
    highlight : iterable of int
        Cluster indices to emphasise (e.g. the start and solution of a search).

    Returns
    -------
    go.Figure
        Panel ``i`` shows cluster ``i`` (the index the search uses): the centroid over
        seconds in display units (metres or degrees) and the 10-90 % band of its training
        members; the panel title gives the member count and the net change.
    """
    from plotly.subplots import make_subplots

    centroids = np.asarray(discretizer.centroids_[variable], dtype=float)
    spread = discretizer.spread_[variable]
    times = np.asarray(discretizer.times_, dtype=float)
    unit = _unit(variable)
    k = centroids.shape[0]
    rows = int(np.ceil(k / _PANEL_COLS))
    highlight = set(int(h) for h in highlight)
    titles = [f"{i}: n={int(spread.counts[i])}, net {unit.to_display(centroids[i, -1]):+.1f}"
              f"{unit.display_unit}" for i in range(k)]
    fig = make_subplots(rows=rows, cols=_PANEL_COLS, shared_xaxes=True, shared_yaxes=True,
                        subplot_titles=titles, horizontal_spacing=0.03, vertical_spacing=0.09)
    color = COLORS["follower"] if variable == "human_pos_change" else COLORS["robot"]
    for i in range(k):
        r, c = divmod(i, _PANEL_COLS)
        lo, hi = unit.to_display(spread.p10[i]), unit.to_display(spread.p90[i])
        line_color = COLORS["highlight"] if i in highlight else color
        fig.add_trace(go.Scatter(
            x=np.concatenate([times, times[::-1]]), y=np.concatenate([hi, lo[::-1]]),
            mode="lines", fill="toself", fillcolor=_rgba(line_color, 0.18), line=dict(width=0),
            hoverinfo="skip", showlegend=False, name=f"cluster {i} 10-90 %"), row=r + 1, col=c + 1)
        fig.add_trace(go.Scatter(
            x=times, y=unit.to_display(centroids[i]), mode="lines+markers",
            line=dict(color=line_color, width=3 if i in highlight else 2),
            marker=dict(size=4, color=line_color), name=f"cluster {i}", showlegend=False,
            hovertemplate=f"cluster {i}<br>t=%{{x:.0f}} s<br>%{{y:.2f}} {unit.display_unit}"
                          "<extra></extra>"), row=r + 1, col=c + 1)
    fig.update_xaxes(title_text="s", row=rows)
    fig.update_yaxes(title_text=f"{unit.display_unit}", col=1)
    fig.update_annotations(font_size=12)
    apply_style(fig, title=title or f"{variable}: {unit.quantity} change (centroid, 10-90 % of members)")
    fig.update_layout(height=max(260, 200 * rows + 80), margin=dict(l=50, r=20, t=80, b=40))
    return fig


def edges_figure(discretizer, variable: str, *, title: str | None = None) -> go.Figure:
    """Quantile bins of a continuous variable (display units) with training counts."""
    edges = np.asarray(discretizer.edges_[variable], dtype=float)
    counts = np.asarray(discretizer.counts_[variable], dtype=float)
    unit = _unit(variable)
    e = unit.to_display(edges)
    k = len(e) - 1
    fig = go.Figure()
    fig.add_trace(go.Bar(
        x=(e[:-1] + e[1:]) / 2, y=counts[:k], width=np.diff(e) * 0.96,
        marker_color=COLORS["robot"], text=[f"bin {i}" for i in range(k)], textposition="inside",
        customdata=np.stack([e[:-1], e[1:]], axis=1),
        hovertemplate="%{text}: %{customdata[0]:.1f} to %{customdata[1]:.1f}"
                      f" {unit.display_unit}<br>%{{y:.0f}} training samples<extra></extra>",
        name="bins"))
    fig.update_xaxes(title_text=f"{variable} ({unit.display_unit})", tickvals=e,
                     ticktext=[f"{v:.0f}" for v in e])
    fig.update_yaxes(title_text="training samples")
    apply_style(fig, title=title or f"{variable}: quantile bins")
    fig.update_layout(height=320, bargap=0, margin=dict(l=50, r=20, t=60, b=50))
    if variable in getattr(discretizer, "merged_", {}):
        fig.add_annotation(text=str(discretizer.merged_[variable]), xref="paper", yref="paper",
                           x=0, y=1.12, showarrow=False, font_size=11)
    return fig


def _rgba(hex_color: str, alpha: float) -> str:
    h = hex_color.lstrip("#")
    r, g, b = (int(h[i:i + 2], 16) for i in (0, 2, 4))
    return f"rgba({r}, {g}, {b}, {alpha})"


# =============================================================================================
# CPDs: P(target = 1 | parents) over the position x rotation clusters
# =============================================================================================

_POS, _ROT = "robot_pos_change", "robot_rotation_change"


def _grid_axes(variables: tuple[str, ...]) -> tuple[int, int]:
    """Axes (row variable, column variable) of the 2-D slice: position x rotation if present."""
    names = list(variables)
    row = names.index(_POS) if _POS in names else 0
    col = names.index(_ROT) if _ROT in names else (1 if row != 1 else 0)
    if len(names) < 2:
        raise ConfigError("a CPD heatmap needs a target with at least two parents")
    return row, col


def cpd_heatmap(variables: tuple[str, ...], probability: np.ndarray, support: np.ndarray, *,
                fixed: Mapping[str, int], min_support: int = 5, target: str = "competence",
                epsilon: float | None = None, title: str | None = None) -> go.Figure:
    """Heatmap of P(target = 1 | parents) over position x rotation clusters.

    Parameters
    ----------
    variables : tuple of str
        The parents, in the axis order of ``probability`` and ``support``.
    probability, support : ndarray
        P(target = 1 | parents) and the training count of each configuration.
    fixed : mapping of str to int
        The interval of every other parent (e.g. initial and total rotation bins).
    min_support : int
        The search's m: cells with support <= m are hatched grey (the search ignores them).
    """
    r, c = _grid_axes(variables)
    index = []
    for i, v in enumerate(variables):
        index.append(slice(None) if i in (r, c) else int(fixed.get(v, 0)))
    p = np.asarray(probability, dtype=float)[tuple(index)]
    s = np.asarray(support)[tuple(index)]
    if r > c:
        p, s = p.T, s.T
    low = s <= min_support
    text = np.vectorize(lambda pv, sv: f"{pv:.2f}<br>n={sv}")(p, s)
    fig = go.Figure()
    fig.add_trace(go.Heatmap(
        z=p, zmin=0, zmax=1, colorscale="RdBu", text=text, texttemplate="%{text}",
        textfont=dict(size=10), colorbar=dict(title=f"P({target}=1)"),
        hovertemplate=f"{variables[r]} %{{y}}<br>{variables[c]} %{{x}}<br>P=%{{z:.3f}}"
                      "<extra></extra>", name="P"))
    fig.add_trace(go.Heatmap(
        z=np.where(low, 1.0, np.nan), zmin=0, zmax=1, showscale=False, hoverinfo="skip",
        colorscale=[[0, "rgba(128,128,128,0.75)"], [1, "rgba(128,128,128,0.75)"]],
        name=f"support ≤ m={min_support}"))
    if epsilon is not None:
        ys, xs = np.nonzero((p > epsilon) & ~low)
        fig.add_trace(go.Scatter(x=xs, y=ys, mode="markers", name=f"P > ε={epsilon:g}",
                                 marker=dict(symbol="square-open", size=26, line_width=2,
                                             color=COLORS["goal"])))
    fixed_txt = ", ".join(f"{v}={fixed.get(v, 0)}" for i, v in enumerate(variables)
                          if i not in (r, c))
    fig.update_xaxes(title_text=f"{variables[c]} (cluster)", dtick=1)
    fig.update_yaxes(title_text=f"{variables[r]} (cluster)", dtick=1, autorange="reversed")
    apply_style(fig, title=title or f"P({target}=1 | parents) at {fixed_txt}; grey: support ≤ {min_support}")
    fig.update_layout(height=560, margin=dict(l=60, r=20, t=70, b=60),
                      legend=dict(orientation="h", y=-0.15))
    return fig


# =============================================================================================
# Search: the BFS over parent configurations, step by step
# =============================================================================================


def search_figure(result, step: int | None = None, *, space=None, title: str | None = None
                  ) -> go.Figure:
    """The BFS of :func:`causalnav.counterfactual.search` drawn on the configuration grid.

    Panels are the ``total_robot_rotation`` bins (or the third variable), each a
    position x rotation grid at the current tier's ``initial_robot_rotation``. Marks: the
    start (blue), visited states (grey), the frontier (amber ring), states pruned for support
    <= m (x), the state being expanded (large blue ring), and, once reached, the solution
    (green star) with the path of single-interval changes.

    Parameters
    ----------
    result : SearchResult
    step : int, optional
        Replay the first ``step`` trace events; default: the whole trace.
    space : SearchSpace, optional
        When given, the background shows P(target = 1 | state) of each configuration.
    """
    from plotly.subplots import make_subplots

    step = len(result.trace) if step is None else int(step)
    replay = result.states_at(step)
    variables = tuple(result.variables)
    r, c = _grid_axes(variables)
    others = [i for i in range(len(variables)) if i not in (r, c)]
    if "total_robot_rotation" in variables and variables.index("total_robot_rotation") in others:
        others.remove(variables.index("total_robot_rotation"))
        others.insert(0, variables.index("total_robot_rotation"))
    facet = others[0] if others else None
    rest = others[1:]
    anchor = replay.current or result.start_state
    card = (space.cardinality if space is not None else None)
    n_facets = 1
    if facet is not None:
        n_facets = (card[facet] if card is not None else
                    1 + max(s[facet] for s in _all_states(result)))
    fig = make_subplots(rows=1, cols=n_facets, shared_yaxes=True, horizontal_spacing=0.02,
                        subplot_titles=[f"{variables[facet]}={j}" if facet is not None else ""
                                        for j in range(n_facets)])

    def on_panel(states, j):
        keep = [s for s in states if (facet is None or s[facet] == j)
                and all(s[i] == anchor[i] for i in rest)]
        return [s[c] for s in keep], [s[r] for s in keep]

    if space is not None:
        probs = space.probability
        table = np.minimum.reduce([np.asarray(probs[t], float) for t in probs])
        for j in range(n_facets):
            idx = [slice(None)] * len(variables)
            if facet is not None:
                idx[facet] = j
            for i in rest:
                idx[i] = anchor[i]
            z = table[tuple(idx)]
            if r > c:
                z = z.T
            fig.add_trace(go.Heatmap(z=z, zmin=0, zmax=1, colorscale="RdBu", opacity=0.55,
                                     showscale=(j == 0), colorbar=dict(title="P"),
                                     hovertemplate="P=%{z:.2f}<extra></extra>", name="P"),
                          row=1, col=j + 1)
    layers = [
        ("visited", replay.visited, dict(symbol="circle", size=11, color=COLORS["pedestrian"])),
        ("frontier", replay.frontier, dict(symbol="circle-open", size=15, line_width=3,
                                           color=COLORS["highlight"])),
        ("support ≤ m", sorted(replay.low_support), dict(symbol="x", size=11,
                                                         color=COLORS["follower"])),
        ("start", [result.start_state], dict(symbol="diamond", size=15, color=COLORS["robot"])),
    ]
    if replay.current is not None:
        layers.append(("expanding", [replay.current],
                       dict(symbol="circle-open", size=24, line_width=4, color=COLORS["robot"])))
    done = replay.solution is not None
    if done:
        path_states = [result.start_state] + [tuple(p.state) for p in result.path]
        layers.append(("solution", [replay.solution],
                       dict(symbol="star", size=20, color=COLORS["goal"])))
    for j in range(n_facets):
        if done:
            xs, ys = on_panel(path_states, j)
            fig.add_trace(go.Scatter(x=xs, y=ys, mode="lines", name="path", showlegend=j == 0,
                                     legendgroup="path", line=dict(color=COLORS["goal"], width=3)),
                          row=1, col=j + 1)
        for name, states, marker in layers:
            xs, ys = on_panel(states, j)
            fig.add_trace(go.Scatter(x=xs, y=ys, mode="markers", name=name, legendgroup=name,
                                     showlegend=j == 0, marker=marker,
                                     hovertemplate=f"{name}<br>{variables[c]}=%{{x}}, "
                                                   f"{variables[r]}=%{{y}}<extra></extra>"),
                          row=1, col=j + 1)
    if card is not None:
        fig.update_xaxes(range=[-0.5, card[c] - 0.5])
        fig.update_yaxes(range=[card[r] - 0.5, -0.5])
    else:
        fig.update_yaxes(autorange="reversed")
    fig.update_xaxes(dtick=1, title_text=f"{variables[c]}")
    fig.update_yaxes(dtick=1, title_text=f"{variables[r]}", col=1)
    tier = replay.tier or 1
    fixed_txt = ", ".join(f"{variables[i]}={anchor[i]}" for i in rest)
    apply_style(fig, title=title or f"BFS step {step}/{len(result.trace)} (tier {tier}"
                                    f"{', ' + fixed_txt if fixed_txt else ''})")
    fig.update_layout(height=460, margin=dict(l=60, r=20, t=80, b=50),
                      legend=dict(orientation="h", y=-0.18))
    return fig


def _all_states(result):
    yield result.start_state
    for e in result.trace:
        yield tuple(e.state)


def model_node_info(model) -> dict[str, str]:
    """Hover text for each DAG node of a fitted model: its intervals in researcher units."""
    disc = model.discretizer_
    info = {}
    for variable, k in model.cardinality_.items():
        if variable in ("competence", "intention"):
            info[variable] = f"{variable}: 0 = low (rating 1-3), 1 = high (4-5)"
            continue
        lines = [f"{variable} ({k} intervals)"]
        lines += [f"{i}: {disc.describe_interval(variable, i)}" for i in range(k)]
        info[variable] = "\n".join(lines)
    return info


# =============================================================================================
# Data: example trajectories
# =============================================================================================


def trajectories_figure(bundle, sample_ids, *, title: str | None = None) -> go.Figure:
    """Robot paths of a few samples, goal-centred: the goal at the origin, the robot's start
    on the -x axis (so every approach runs left to right); colour by rated competence."""
    ep = bundle.episodes
    fig = go.Figure()
    colors = {1: COLORS["goal"], 0: COLORS["follower"]}
    shown = set()
    for sid in sample_ids:
        f = ep[ep["sample_id"] == sid]
        if f.empty:
            continue
        gx, gy = f["goal_x"].to_numpy(), f["goal_y"].to_numpy()
        dx, dy = f["robot_x"].to_numpy() - gx, f["robot_y"].to_numpy() - gy
        ang = np.pi - np.arctan2(dy[0], dx[0])
        ca, sa = np.cos(ang), np.sin(ang)
        x, y = ca * dx - sa * dy, sa * dx + ca * dy
        rating = f["competence"].iloc[0]
        high = None if not np.isfinite(rating) else int(rating >= bundle.meta.high_threshold)
        label = {1: "high competence", 0: "low competence", None: "unrated"}[high]
        fig.add_trace(go.Scatter(
            x=x, y=y, mode="lines", name=label, legendgroup=label,
            showlegend=label not in shown,
            line=dict(color=colors.get(high, COLORS["pedestrian"]), width=2),
            hovertemplate=f"{sid} ({label})<extra></extra>"))
        fig.add_trace(go.Scatter(x=[x[0]], y=[y[0]], mode="markers", showlegend=False,
                                 legendgroup=label, hoverinfo="skip",
                                 marker=dict(color=colors.get(high, COLORS["pedestrian"]), size=7)))
        shown.add(label)
    fig.add_trace(go.Scatter(x=[0], y=[0], mode="markers", name="goal",
                             marker=dict(symbol="square", size=14, color=COLORS["goal"])))
    fig.update_xaxes(title_text="m (goal at 0, start on the left)", zeroline=False)
    fig.update_yaxes(title_text="m", scaleanchor="x", zeroline=False)
    apply_style(fig, title=title or "Example robot trajectories, goal-centred")
    fig.update_layout(height=420, margin=dict(l=50, r=20, t=60, b=50))
    return fig


# =============================================================================================
# Evaluation: paper Tbl. 2 and the simulated user study, from their JSON reports
# =============================================================================================

_METRICS = ("f1", "accuracy", "precision", "recall")
_METHOD_COLORS = {"cbn": COLORS["robot"], "rf": COLORS["pedestrian"]}
_METHOD_NAMES = {"cbn": "CBN", "rf": "Random Forest"}


def evaluation_figure(report: Mapping, *, title: str | None = None) -> go.Figure:
    """Tbl. 2 as grouped bars: mean ± std over participants per metric, CBN vs baseline.

    Parameters
    ----------
    report : mapping
        An ``evaluate`` REPORT.json (``EvaluationResult.to_dict()``).
    """
    from plotly.subplots import make_subplots

    targets = [t for t in ("competence", "intention") if t in report]
    fig = make_subplots(rows=1, cols=len(targets), shared_yaxes=True,
                        subplot_titles=[t.capitalize() for t in targets])
    for j, target in enumerate(targets):
        for method, scores in report[target].items():
            fig.add_trace(go.Bar(
                x=list(_METRICS), y=[scores[m]["mean"] for m in _METRICS],
                error_y=dict(type="data", array=[scores[m]["std"] or 0 for m in _METRICS]),
                name=_METHOD_NAMES.get(method, method), legendgroup=method,
                showlegend=j == 0, marker_color=_METHOD_COLORS.get(method),
                hovertemplate="%{x}: %{y:.3f}<extra>" + _METHOD_NAMES.get(method, method)
                              + "</extra>"), row=1, col=j + 1)
    fig.update_yaxes(range=[0, 1.05], title_text="mean ± std over participants", col=1)
    apply_style(fig, title=title or f"Leave-one-participant-out ({report.get('protocol')}), "
                                    f"{len(report.get('participants', []))} participants")
    fig.update_layout(barmode="group", height=420, margin=dict(l=60, r=20, t=80, b=40))
    return fig


def participant_spread_figure(report: Mapping, metric: str = "f1", *,
                              title: str | None = None) -> go.Figure:
    """Per-participant spread of one metric (box + points), per target and method."""
    fig = go.Figure()
    for target in ("competence", "intention"):
        for method, scores in report.get(target, {}).items():
            values = [r[metric] for r in scores["per_participant"] if r[metric] is not None]
            ids = [r["participant_id"] for r in scores["per_participant"] if r[metric] is not None]
            fig.add_trace(go.Box(
                x=[target] * len(values), y=values, name=_METHOD_NAMES.get(method, method),
                legendgroup=method, offsetgroup=method, boxpoints="all", jitter=0.4,
                pointpos=0, text=ids, marker=dict(size=5, color=_METHOD_COLORS.get(method)),
                line=dict(color=_METHOD_COLORS.get(method)),
                hovertemplate="%{text}: %{y:.3f}<extra></extra>",
                showlegend=target == "competence"))
    fig.update_yaxes(title_text=f"{metric} per held-out participant", range=[-0.02, 1.02])
    apply_style(fig, title=title or f"Per-participant {metric}")
    fig.update_layout(boxmode="group", height=420, margin=dict(l=60, r=20, t=60, b=40))
    return fig


def study_figure(study: Mapping, *, title: str | None = None) -> go.Figure:
    """Simulated user study: mean rating ± SE, original vs counterfactual, per phase, with
    the paper's human figures as hollow markers (clearly labelled)."""
    phases = [p for p in ("H1", "H2") if p in study.get("phases", {})]
    fig = go.Figure()
    for cond, color in (("original", COLORS["pedestrian"]), ("counterfactual", COLORS["robot"])):
        fig.add_trace(go.Bar(
            x=phases, y=[study["phases"][p]["mean"][cond] for p in phases],
            error_y=dict(type="data", array=[study["phases"][p]["se"][cond] or 0 for p in phases]),
            name=f"{cond} (simulated raters)", marker_color=color, offsetgroup=cond))
        paper = study.get("paper_humans", {})
        fig.add_trace(go.Scatter(
            x=phases, y=[paper.get(p, {}).get("mean", {}).get(cond) for p in phases],
            mode="markers", name=f"{cond} (paper's humans)", offsetgroup=cond,
            marker=dict(symbol="diamond-open", size=14, line_width=2, color=color)))
    fig.update_yaxes(title_text="mean rating (1-5) ± SE", range=[1, 5])
    apply_style(fig, title=title or "Simulated user study (hidden rater, not humans)")
    fig.update_layout(barmode="group", scattermode="group", height=420,
                      margin=dict(l=60, r=20, t=60, b=40))
    return fig


# =============================================================================================
# What-if: sensitivity and mutual information
# =============================================================================================


def tornado_figure(sens, *, epsilon: float | None = None, title: str | None = None
                   ) -> go.Figure:
    """A tornado chart of :func:`causalnav.whatif.sensitivity`: for each variable the range
    of P(target) as it sweeps its intervals with the others held, widest on top.

    Traces: ``"range"`` (one horizontal bar per variable from its lowest to its highest P),
    ``"intervals"`` (every interval's P as a dot, hover: interval and support) and
    ``"state"`` (the held state's P, a vertical line).
    """
    order = list(reversed(sens.ranked()))  # plotly draws the first category at the bottom
    lows = [sens.low(v) for v in order]
    highs = [sens.high(v) for v in order]
    fig = go.Figure()
    fig.add_trace(go.Bar(name="range", y=order, x=[h - lo for lo, h in zip(lows, highs)],
                         base=lows, orientation="h", marker_color=_rgba(COLORS["robot"], 0.35),
                         hovertemplate="%{y}: P from %{base:.2f} to %{x:.2f} wider"
                                       "<extra></extra>"))
    px, py, text = [], [], []
    for v in order:
        for i, (p, n) in enumerate(zip(sens.curves[v], sens.support[v])):
            px.append(float(p))
            py.append(v)
            text.append(f"{v} = {i}{' (now)' if i == sens.state[v] else ''}: P = {p:.2f}, "
                        f"support {int(n)}")
    fig.add_trace(go.Scatter(name="intervals", x=px, y=py, mode="markers",
                             marker=dict(color=COLORS["robot"], size=8), hovertext=text,
                             hoverinfo="text"))
    fig.add_vline(x=sens.baseline, line=dict(color=COLORS["text"], width=2),
                  annotation_text=f"now {sens.baseline:.2f}")
    fig.add_trace(go.Scatter(name="state", x=[sens.baseline], y=[order[-1]], mode="markers",
                             marker=dict(size=0.1, opacity=0), showlegend=False,
                             hoverinfo="skip"))
    if epsilon is not None:
        fig.add_vline(x=epsilon, line=dict(color=COLORS["highlight"], dash="dash"),
                      annotation_text=f"ε = {epsilon:g}", annotation_position="bottom right")
    fig.update_layout(xaxis=dict(title=f"P({sens.target} = 1)", range=[0, 1]),
                      yaxis=dict(title=None), height=120 + 60 * len(order), showlegend=False)
    return apply_style(fig, title=title if title is not None else
                       f"Sensitivity of P({sens.target}): each variable swept, others held")


def mutual_information_figure(infos, *, title: str | None = None) -> go.Figure:
    """Grouped bars of :func:`causalnav.inference.mutual_information` for several targets.

    Parameters
    ----------
    infos : sequence of MutualInformation
        One trace per target (named by it), bars in bits per variable.
    """
    fig = go.Figure()
    variables = []
    for mi in infos:
        for v, _ in mi.ranked():
            if v not in variables and v not in [m.target for m in infos]:
                variables.append(v)
    for mi, color in zip(infos, (COLORS["outcome"], COLORS["counterfactual"])):
        fig.add_trace(go.Bar(name=mi.target, x=variables, y=[mi.bits.get(v, 0.0)
                                                             for v in variables],
                             marker_color=color, hovertemplate="%{x}: %{y:.3f} bits"))
    fig.update_layout(barmode="group", yaxis=dict(title="mutual information (bits)"),
                      xaxis=dict(title=None))
    return apply_style(fig, title=title if title is not None else
                       "What each variable tells about the outcome (under the model)")


def paths_figure(cf, *, title: str | None = None) -> go.Figure:
    """The original and a counterfactual robot path in one static world-frame panel.

    Lighter than :func:`topdown_animation` (no frames): for the what-if editor. Traces:
    ``"map"`` (when the sample has a scene map), ``"original robot"``, ``"counterfactual
    robot"`` (lines with a marker at the end), ``"follower"`` and ``"goal"``.
    """
    orig, new = _scene_arrays(cf.original), _scene_arrays(cf.frames)
    xr, yr = _world_ranges([orig, new])
    fig = go.Figure()
    omap = getattr(cf, "occupancy_map", None)
    if omap is not None:
        mx, my, z = _world_map(omap, xr, yr)
        fig.add_trace(go.Heatmap(name="map", x=mx, y=my, z=z, colorscale=_MAP_SCALE, zmin=0,
                                 zmax=1, showscale=False, hoverinfo="skip"))
    for name, scene, color, dash in (("original robot", orig, COLORS["robot"], "dot"),
                                     ("counterfactual robot", new, COLORS["counterfactual"],
                                      "solid")):
        r = scene["robot"]
        fig.add_trace(go.Scatter(name=name, x=r[:, 0], y=r[:, 1], mode="lines+markers",
                                 line=dict(color=color, width=3, dash=dash),
                                 marker=dict(size=[0] * (len(r) - 1) + [11], color=color),
                                 hovertemplate="%{x:.2f} m, %{y:.2f} m<extra>" + name
                                               + "</extra>"))
    h = orig["human"]
    fig.add_trace(go.Scatter(name="follower", x=h[:, 0], y=h[:, 1], mode="lines",
                             line=dict(color=COLORS["follower"], width=2, dash="dot")))
    g = orig["goal"][-1]
    fig.add_trace(go.Scatter(name="goal", x=[g[0]], y=[g[1]], mode="markers",
                             marker=dict(symbol="star", size=16, color=COLORS["goal"])))
    p = getattr(cf, "realised_probability", float("nan"))
    fig.update_layout(xaxis=dict(title="x (m)", range=xr, constrain="domain"),
                      yaxis=dict(title="y (m)", range=yr, scaleanchor="x"),
                      height=460, legend=dict(orientation="h", y=1.02, yanchor="bottom"))
    return apply_style(fig, title=title if title is not None else
                       f"Robot paths (the counterfactual lands at P({cf.target}) = {p:.2f})")
