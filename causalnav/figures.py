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

Further sections (clusters, CPDs, search, top-down animation) go below, each under its own
banner comment, using :data:`COLORS` and :func:`apply_style`; add their public names to
``__all__`` in the block for that section.

Files are written by :mod:`causalnav.export`, never here.
"""

from __future__ import annotations

import functools
import json
import re
from typing import Iterable, Mapping

import networkx as nx
import numpy as np
import plotly.graph_objects as go

from .exceptions import ConfigError

__all__ = [
    # shared look
    "COLORS",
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

#: Node kind of each paper variable (SPEC §4), which sets its colour: robot behaviour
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
               highlight: Iterable[str] = (), title: str | None = None) -> go.Figure:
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
    fig.update_layout(
        annotations=annotations, width=_DAG_WIDTH, height=_DAG_HEIGHT,
        margin=_DAG_MARGIN, hovermode="closest", dragmode=False,
        xaxis=dict(visible=False, range=list(geo.x_range), fixedrange=True),
        yaxis=dict(visible=False, range=list(geo.y_range), fixedrange=True),
        legend=dict(orientation="h", x=1.0, xanchor="right", y=1.0, yanchor="bottom"),
        meta=dict(nodes=nodes, edges=[list(e) for e in edge_list]),
    )
    return apply_style(fig, title=title if title is not None else "CBN structure")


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
        out.append(dict(common, name="goal", x=gx.tolist(), y=gy.tolist(), mode="lines",
                        fill="toself", fillcolor=COLORS["goal"], opacity=0.6,
                        line=dict(color=COLORS["goal"], width=1), legendgroup="goal",
                        showlegend=show_legend))
        hx, hy = view.xy(scene["human"][: k + 1, 0], scene["human"][: k + 1, 1])
        out.append(dict(common, name="follower trail", x=hx.tolist(), y=hy.tolist(),
                        mode="lines", line=dict(color=COLORS["follower"], width=2, dash="dot"),
                        opacity=0.6, legendgroup="follower", showlegend=False))
    if scene_parts and view.robot:
        out.append(_goal_direction(scene["goal"][k], view, common))
    tx, ty = view.xy(r[: k + 1, 0], r[: k + 1, 1])
    out.append(dict(common, name=f"{robot_label} trail", x=tx.tolist(), y=ty.tolist(),
                    mode="lines", line=dict(color=COLORS["robot"], width=2.5),
                    opacity=0.7 * robot_opacity, legendgroup=robot_label, showlegend=False))
    if scene_parts:
        ax, ay = view.xy(scene["ax"][k], scene["ay"][k])
        ok = np.isfinite(ax) & np.isfinite(ay)
        out.append(dict(common, name="pedestrians", x=ax[ok].tolist(), y=ay[ok].tolist(),
                        mode="markers", legendgroup="pedestrians", showlegend=show_legend,
                        marker=dict(symbol="arrow", size=15, color=COLORS["pedestrian"],
                                    angle=view.marker_angle(scene["ath"][k][ok]).tolist())))
        hx, hy = view.xy(scene["human"][k, 0], scene["human"][k, 1])
        out.append(dict(common, name="follower", x=[float(hx)], y=[float(hy)], mode="markers",
                        legendgroup="follower", showlegend=show_legend,
                        marker=dict(symbol="arrow", size=18, color=COLORS["follower"],
                                    angle=[float(view.marker_angle(scene["human"][k, 2]))])))
    px, py = view.xy(r[k, 0], r[k, 1])
    out.append(dict(common, name=robot_label, x=[float(px)], y=[float(py)], mode="markers",
                    legendgroup=robot_label, showlegend=show_legend, opacity=robot_opacity,
                    marker=dict(symbol="arrow", size=22, color=COLORS["robot"],
                                line=dict(color=COLORS["on_color"], width=1),
                                angle=[float(view.marker_angle(r[k, 2]))])))
    if collisions is not None and collisions.any:
        idx = list(collisions.frames)
        cx, cy = view.xy(r[idx, 0], r[idx, 1])
        out.append(dict(common, name="collision", x=cx.tolist(), y=cy.tolist(),
                        mode="markers", legendgroup="collision", showlegend=show_legend,
                        marker=dict(symbol="x", size=11, color=_COLLISION,
                                    line=dict(color=_COLLISION, width=1))))
    return out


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
        every trace except the world view's static map.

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
    change = (f"position {cf.start.get('robot_pos_change')} → {cf.position_cluster}, rotation "
              f"{cf.start.get('robot_rotation_change')} → {cf.rotation_cluster}")
    if layout == "side_by_side":
        panels = [("original", orig, cf.original_collisions, None),
                  ("counterfactual", new, cf.collisions, None)]
        titles = ["Original", f"Counterfactual ({change})"]
    else:
        panels = [("overlay", new, cf.collisions, orig)]
        titles = [f"Original (faded) and counterfactual ({change})"]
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
            if omap is not None and (view == "robot" or with_static):
                if view == "world":
                    mx, my, z = _world_map(omap, xr, yr)
                else:
                    mx, my, z = _robot_map(omap, v)
                traces.append(dict(type="heatmap", name="map", meta=name, x=mx.tolist(),
                                   y=my.tolist(), z=np.where(np.isnan(z), None, z).tolist(),
                                   colorscale=_MAP_SCALE, zmin=0, zmax=1, showscale=False,
                                   hoverinfo="skip", showlegend=False))
                axes.append(p)
            if behind is not None:  # the overlay's original robot, under everything else
                for tr in _dynamic_traces(behind, k, v, name, show_legend=first,
                                          collisions=None, robot_label="original robot",
                                          robot_opacity=0.35, scene_parts=False):
                    traces.append(tr)
                    axes.append(p)
            for tr in _dynamic_traces(scene, k, v, name, show_legend=first, collisions=coll):
                traces.append(tr)
                axes.append(p)
        return traces, axes

    base, axes = panel_traces(0, views_at(0), with_static=True)
    for tr, p in zip(base, axes):
        fig.add_trace(tr, row=1, col=p + 1)
    static = [i for i, tr in enumerate(base) if tr["name"] == "map" and view == "world"]
    dynamic = [i for i in range(len(base)) if i not in static]
    frames = []
    for k in range(n):
        traces, _ = panel_traces(k, views_at(k), with_static=False)
        frames.append(go.Frame(name=str(k), data=traces, traces=dynamic))
    fig.frames = frames

    # axes: equal scale, same ranges in every panel
    x_title, y_title = (("x (m)", "y (m)") if view == "world"
                        else ("right of the robot (m)", "ahead of the robot (m)"))
    for p in range(n_panels):
        sx = "" if p == 0 else str(p + 1)
        fig.update_layout({f"xaxis{sx}": dict(range=xr, title_text=x_title, constrain="domain",
                                              scaleanchor=f"y{sx}", scaleratio=1,
                                              showgrid=False, zeroline=False),
                           f"yaxis{sx}": dict(range=yr, title_text=y_title if p == 0 else None,
                                              constrain="domain", showgrid=False,
                                              zeroline=False)})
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

    rate = (n - 1) / (t[-1] - t[0]) if n > 1 and t[-1] > t[0] else 5.0
    duration = 1000.0 / rate
    redraw = view == "robot"
    fig.update_layout(
        updatemenus=[dict(type="buttons", direction="left", x=0.0, y=-0.08, xanchor="left",
                          yanchor="top", showactive=False, buttons=[
                              dict(label="▶ Play", method="animate",
                                   args=[None, {"frame": {"duration": duration, "redraw": redraw},
                                                "fromcurrent": True, "mode": "immediate",
                                                "transition": {"duration": 0}}]),
                              dict(label="❚❚ Pause", method="animate",
                                   args=[[None], {"frame": {"duration": 0, "redraw": False},
                                                  "mode": "immediate",
                                                  "transition": {"duration": 0}}])])],
        sliders=[dict(active=0, x=0.12, y=-0.04, len=0.88, xanchor="left", yanchor="top",
                      currentvalue=dict(prefix="t = ", suffix=" s"), pad=dict(t=30),
                      steps=[dict(label=f"{t[k] - t[0]:.1f}", method="animate",
                                  args=[[str(k)], {"mode": "immediate",
                                                   "frame": {"duration": 0, "redraw": redraw},
                                                   "transition": {"duration": 0}}])
                             for k in range(n)])],
        width=1100 if n_panels == 2 else 640, height=680,
        margin=dict(l=60, r=20, t=130, b=110),
        legend=dict(orientation="h", x=0.0, xanchor="left", y=1.09, yanchor="bottom"),
    )
    apply_style(fig, title=title or f"Sample {cf.sample_id}: original vs counterfactual "
                                    f"robot behaviour ({cf.target})")
    fig.update_layout(title=dict(y=0.98, yanchor="top"))
    return fig
