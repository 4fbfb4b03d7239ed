"""How close the robot comes to walls and people, over time: original vs counterfactual."""

from __future__ import annotations

import plotly.graph_objects as go
from plotly.subplots import make_subplots

from .style import COLORS, apply_style

__all__ = ["clearance_figure"]

#: (column suffix, panel title, the limit attribute of FeasibilityLimits)
_PANELS = (
    ("map", "nearest occupied map cell", "robot_radius"),
    ("pedestrians", "nearest pedestrian", "clearance_pedestrians"),
    ("follower", "the follower", "clearance_follower"),
)


def clearance_figure(counterfactual, limits=None) -> go.Figure:
    """Distance to the nearest wall, pedestrian and the follower over the window.

    One panel per kind (the map's only when the sample has one): the original robot dashed,
    the counterfactual solid, the limit it is checked against as a horizontal line (when the
    counterfactual was checked, :attr:`Counterfactual.limits`).

    Parameters
    ----------
    counterfactual : Counterfactual
        From :func:`causalnav.search.synthesis.synthesize` (its :meth:`clearance` table).
    limits : FeasibilityLimits, optional
        The limits to draw; default the ones the counterfactual was checked with.

    Returns
    -------
    go.Figure
    """
    table = counterfactual.clearance()
    panels = [p for p in _PANELS if f"original_{p[0]}" in table]
    fig = make_subplots(
        rows=1,
        cols=len(panels),
        subplot_titles=[p[1] for p in panels],
        shared_xaxes=True,
        horizontal_spacing=0.07,
    )
    limits = counterfactual.limits if limits is None else limits
    for col, (kind, _, limit) in enumerate(panels, start=1):
        for who, dash, colour in (
            ("original", "dot", COLORS["robot"]),
            ("counterfactual", "solid", COLORS["counterfactual"]),
        ):
            fig.add_trace(
                go.Scatter(
                    x=table["t"],
                    y=table[f"{who}_{kind}"],
                    mode="lines",
                    name=who,
                    legendgroup=who,
                    showlegend=col == 1,
                    line={"color": colour, "dash": dash, "width": 2},
                    hovertemplate="t = %{x:.1f} s: %{y:.2f} m<extra>" + who + "</extra>",
                ),
                row=1,
                col=col,
            )
        if (
            limits is not None
            and limits.checks != "none"
            and (kind == "map" or limits.checks == "all")
        ):
            bound = float(getattr(limits, limit))
            fig.add_hline(
                y=bound,
                line={"color": COLORS["follower"], "dash": "dash", "width": 1},
                annotation_text=f"limit {bound:.2f} m",
                annotation_position="top left",
                row=1,
                col=col,
            )
        fig.update_xaxes(title_text="t (s)", row=1, col=col)
        fig.update_yaxes(
            title_text="distance (m)" if col == 1 else None, rangemode="tozero", row=1, col=col
        )
    apply_style(fig, title=f"Clearance over time, sample {counterfactual.sample_id}")
    fig.update_layout(
        height=360,
        margin={"t": 110},
        legend={"orientation": "h", "x": 1.0, "xanchor": "right", "y": 1.3},
    )
    return fig
