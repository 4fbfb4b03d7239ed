"""The timeline figure: P(competence) and P(intention) of sliding windows over whole runs."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
import plotly.graph_objects as go

from .style import COLORS, apply_style

# Reads a causalnav.model.timeline.Timeline by its attributes (run_ids, window_ids, t_start,
# t_end, p_competence, p_intention, competence_pred, window_s).

__all__ = [
    "timeline_positions",
    "timeline_figure",
]

_LOW_FILL = "rgba(224, 65, 58, 0.16)"  # COLORS["follower"], faint: behind the lines


def timeline_positions(timeline: Any) -> np.ndarray:
    """Where each window sits on the figure's x axis, seconds.

    One run: its window starts, on the run's clock. Several runs: laid end to end from 0 in timeline
    order, each starting where the previous one's last window ended, so the axis is elapsed
    recording time.
    """
    runs = np.asarray(timeline.run_ids, dtype=object)
    start = np.asarray(timeline.t_start, dtype=float)
    end = np.asarray(timeline.t_end, dtype=float)
    if len(runs) == 0:
        return np.zeros(0)
    first = np.flatnonzero(np.r_[True, runs[1:] != runs[:-1]])
    if len(first) == 1:
        return start.copy()
    last = np.r_[first[1:], len(runs)] - 1
    lengths = end[last] - start[first]
    offsets = np.r_[0.0, np.cumsum(lengths)[:-1]]
    counts = np.diff(np.r_[first, len(runs)])
    return start - np.repeat(start[first] - offsets, counts)


def _low_spans(x: np.ndarray, low: np.ndarray, half: float) -> list[tuple[float, float]]:
    """Runs of consecutive low windows as (x0, x1), each window ``half`` wide on each side."""
    spans, i = [], 0
    while i < len(x):
        if not low[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(x) and low[j + 1]:
            j += 1
        spans.append((float(x[i] - half), float(x[j] + half)))
        i = j + 1
    return spans


def timeline_figure(
    timeline: Any, *, epsilon: float | None = None, title: str | None = None
) -> go.Figure:
    """P(competence) and P(intention) over window start time, low-competence spans shaded.

    Parameters
    ----------
    timeline : Timeline
        From ``causalnav.model.timeline.predict_timeline``.
    epsilon : float, optional
        Also draw the explanation threshold ε (P > ε counts as explained high).
    title : str, optional

    Returns
    -------
    go.Figure
        Two line traces (``P(competence)``, ``P(intention)``), a legend entry for the
        shading, a horizontal line at 0.5 (the label threshold) and one at ε if given, one
        shaded rectangle per stretch of consecutive windows predicted low for competence,
        and a dotted vertical line where each run after the first begins.
    """
    x = timeline_positions(timeline)
    runs = np.asarray(timeline.run_ids, dtype=object)
    ids = np.asarray(timeline.window_ids, dtype=object)
    gaps = np.diff(x)
    half = 0.5 * (float(np.median(gaps)) if len(gaps) else float(timeline.window_s))
    custom = (
        np.stack([ids, runs, np.asarray(timeline.t_start), np.asarray(timeline.t_end)], axis=1)
        if len(x)
        else None
    )
    fig = go.Figure()
    for target, color in (("competence", COLORS["robot"]), ("intention", COLORS["outcome"])):
        fig.add_trace(
            go.Scatter(
                x=x,
                y=np.asarray(getattr(timeline, f"p_{target}")),
                name=f"P({target})",
                mode="lines+markers" if len(x) <= 200 else "lines",
                line=dict(color=color),
                marker=dict(size=5),
                customdata=custom,
                hovertemplate="window %{customdata[0]} (run %{customdata[1]})<br>"
                "%{customdata[2]:.2f}–%{customdata[3]:.2f} s<br>"
                f"P({target}) = " + "%{y:.2f}<extra></extra>",
            )
        )
    fig.add_trace(
        go.Scatter(
            x=[None],
            y=[None],
            mode="markers",
            name="competence predicted low",
            marker=dict(symbol="square", size=12, color=_LOW_FILL),
            hoverinfo="skip",
        )
    )
    low = np.asarray(timeline.competence_pred) == 0
    for x0, x1 in _low_spans(x, low, half):
        fig.add_vrect(
            x0=x0,
            x1=x1,
            fillcolor=_LOW_FILL,
            line_width=0,
            layer="below",
            name="competence predicted low",
        )
    fig.add_hline(
        y=0.5,
        line=dict(color=COLORS["edge"], dash="dash", width=1),
        annotation_text="0.5",
        annotation_position="right",
        name="label threshold",
    )
    if epsilon is not None:
        fig.add_hline(
            y=float(epsilon),
            line=dict(color=COLORS["highlight"], dash="dot", width=1),
            annotation_text=f"ε = {float(epsilon):g}",
            annotation_position="right",
            name="epsilon",
        )
    first: Iterable[int] = np.flatnonzero(np.r_[False, runs[1:] != runs[:-1]]) if len(runs) else []
    for i in first:
        fig.add_vline(
            x=float(x[i]), line=dict(color=COLORS["grid"], dash="dot", width=1), name="run boundary"
        )
    n_runs = len(set(runs.tolist()))
    fig.update_xaxes(
        title_text="window start (s)"
        if n_runs <= 1
        else f"window start, {n_runs} runs end to end (s)"
    )
    fig.update_yaxes(title_text="P(rated high)", range=[-0.02, 1.02])
    apply_style(
        fig,
        title=title
        or f"Predicted perception over {len(x)} windows of {float(timeline.window_s):g} s",
    )
    fig.update_layout(
        height=380,
        margin=dict(l=60, r=80, t=70, b=50),
        hovermode="closest",
        legend=dict(orientation="h", yanchor="bottom", y=1.0, x=0),
    )
    return fig
