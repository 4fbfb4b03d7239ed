"""Discretization figures: clusters, interval edges, CPD heatmaps."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np
import plotly.graph_objects as go

from ..exceptions import ConfigError
from .style import COLORS, apply_style

__all__ = [
    "cluster_figure",
    "edges_figure",
    "cpd_heatmap",
]


_PANEL_COLS = 4


def _unit(variable: str):
    from ..model.features import UNITS

    return UNITS[variable]


def cluster_figure(
    discretizer, variable: str, *, highlight: Iterable[int] = (), title: str | None = None
) -> go.Figure:
    """Centroids of a time-series variable, one panel per cluster, with member spread.

    Parameters
    ----------
    discretizer : fitted :class:`causalnav.model.discretize.Discretizer`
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
    titles = [
        f"{i}: n={int(spread.counts[i])}, net {unit.to_display(centroids[i, -1]):+.1f}"
        f"{unit.display_unit}"
        for i in range(k)
    ]
    fig = make_subplots(
        rows=rows,
        cols=_PANEL_COLS,
        shared_xaxes=True,
        shared_yaxes=True,
        subplot_titles=titles,
        horizontal_spacing=0.03,
        vertical_spacing=0.09,
    )
    color = COLORS["follower"] if variable == "human_pos_change" else COLORS["robot"]
    for i in range(k):
        r, c = divmod(i, _PANEL_COLS)
        lo, hi = unit.to_display(spread.p10[i]), unit.to_display(spread.p90[i])
        line_color = COLORS["highlight"] if i in highlight else color
        fig.add_trace(
            go.Scatter(
                x=np.concatenate([times, times[::-1]]),
                y=np.concatenate([hi, lo[::-1]]),
                mode="lines",
                fill="toself",
                fillcolor=_rgba(line_color, 0.18),
                line=dict(width=0),
                hoverinfo="skip",
                showlegend=False,
                name=f"cluster {i} 10-90 %",
            ),
            row=r + 1,
            col=c + 1,
        )
        fig.add_trace(
            go.Scatter(
                x=times,
                y=unit.to_display(centroids[i]),
                mode="lines+markers",
                line=dict(color=line_color, width=3 if i in highlight else 2),
                marker=dict(size=4, color=line_color),
                name=f"cluster {i}",
                showlegend=False,
                hovertemplate=f"cluster {i}<br>t=%{{x:.0f}} s<br>%{{y:.2f}} {unit.display_unit}"
                "<extra></extra>",
            ),
            row=r + 1,
            col=c + 1,
        )
    fig.update_xaxes(title_text="s", row=rows)
    fig.update_yaxes(title_text=f"{unit.display_unit}", col=1)
    fig.update_annotations(font_size=12)
    apply_style(
        fig, title=title or (f"{variable}: {unit.quantity} change (centroid, 10-90 % of members)")
    )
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
    fig.add_trace(
        go.Bar(
            x=(e[:-1] + e[1:]) / 2,
            y=counts[:k],
            width=np.diff(e) * 0.96,
            marker_color=COLORS["robot"],
            text=[f"bin {i}" for i in range(k)],
            textposition="inside",
            customdata=np.stack([e[:-1], e[1:]], axis=1),
            hovertemplate="%{text}: %{customdata[0]:.1f} to %{customdata[1]:.1f}"
            f" {unit.display_unit}<br>%{{y:.0f}} training samples<extra></extra>",
            name="bins",
        )
    )
    fig.update_xaxes(
        title_text=f"{variable} ({unit.display_unit})", tickvals=e, ticktext=[f"{v:.0f}" for v in e]
    )
    fig.update_yaxes(title_text="training samples")
    apply_style(fig, title=title or f"{variable}: quantile bins")
    fig.update_layout(height=320, bargap=0, margin=dict(l=50, r=20, t=60, b=50))
    if variable in getattr(discretizer, "merged_", {}):
        fig.add_annotation(
            text=str(discretizer.merged_[variable]),
            xref="paper",
            yref="paper",
            x=0,
            y=1.12,
            showarrow=False,
            font_size=11,
        )
    return fig


def _rgba(hex_color: str, alpha: float) -> str:
    h = hex_color.lstrip("#")
    r, g, b = (int(h[i : i + 2], 16) for i in (0, 2, 4))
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


def cpd_heatmap(
    variables: tuple[str, ...],
    probability: np.ndarray,
    support: np.ndarray,
    *,
    fixed: Mapping[str, int],
    min_support: int = 5,
    target: str = "competence",
    epsilon: float | None = None,
    title: str | None = None,
) -> go.Figure:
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
    fig.add_trace(
        go.Heatmap(
            z=p,
            zmin=0,
            zmax=1,
            colorscale="RdBu",
            text=text,
            texttemplate="%{text}",
            textfont=dict(size=10),
            colorbar=dict(title=f"P({target}=1)"),
            hovertemplate=f"{variables[r]} %{{y}}<br>{variables[c]} %{{x}}<br>P=%{{z:.3f}}"
            "<extra></extra>",
            name="P",
        )
    )
    fig.add_trace(
        go.Heatmap(
            z=np.where(low, 1.0, np.nan),
            zmin=0,
            zmax=1,
            showscale=False,
            hoverinfo="skip",
            colorscale=[[0, "rgba(128,128,128,0.75)"], [1, "rgba(128,128,128,0.75)"]],
            name=f"support ≤ m={min_support}",
        )
    )
    if epsilon is not None:
        ys, xs = np.nonzero((p > epsilon) & ~low)
        fig.add_trace(
            go.Scatter(
                x=xs,
                y=ys,
                mode="markers",
                name=f"P > ε={epsilon:g}",
                marker=dict(symbol="square-open", size=26, line_width=2, color=COLORS["goal"]),
            )
        )
    fixed_txt = ", ".join(
        f"{v}={fixed.get(v, 0)}" for i, v in enumerate(variables) if i not in (r, c)
    )
    fig.update_xaxes(title_text=f"{variables[c]} (cluster)", dtick=1)
    fig.update_yaxes(title_text=f"{variables[r]} (cluster)", dtick=1, autorange="reversed")
    apply_style(
        fig,
        title=title or (f"P({target}=1 | parents) at {fixed_txt}; grey: support ≤ {min_support}"),
    )
    fig.update_layout(
        height=560, margin=dict(l=60, r=20, t=70, b=60), legend=dict(orientation="h", y=-0.15)
    )
    return fig
