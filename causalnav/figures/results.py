"""Evaluation and study figures."""

from __future__ import annotations

import math
from typing import Any

import plotly.graph_objects as go

from ..vocabulary import METRICS as _METRICS
from ..vocabulary import OUTCOMES
from .style import COLORS, apply_style

# The figures read result objects by their attributes (causalnav.evaluation.result.
# EvaluationResult, causalnav.evaluation.study.StudyResult) and never import them: the
# evaluation layer sits above the figures (docs/architecture.md).

__all__ = [
    "evaluation_figure",
    "participant_spread_figure",
    "study_figure",
]


_METHOD_COLORS = {"cbn": COLORS["robot"], "rf": COLORS["pedestrian"]}
_METHOD_NAMES = {"cbn": "CBN", "rf": "Random Forest"}


def evaluation_figure(result: Any, *, title: str | None = None) -> go.Figure:
    """Tbl. 2 as grouped bars: mean ± std over participants per metric, CBN vs baseline.

    Parameters
    ----------
    result : EvaluationResult
        From ``evaluate``/``evaluate_lopo``, or read back from a REPORT.json with
        ``EvaluationResult.from_dict``.
    """
    from plotly.subplots import make_subplots

    targets = [t for t in OUTCOMES if any(k[0] == t for k in result.scores)]
    fig = make_subplots(
        rows=1,
        cols=len(targets),
        shared_yaxes=True,
        subplot_titles=[t.capitalize() for t in targets],
    )
    for j, target in enumerate(targets):
        for method in result.methods:
            scores = result.scores.get((target, method))
            if scores is None:
                continue
            summary = scores.summary
            fig.add_trace(
                go.Bar(
                    x=list(_METRICS),
                    y=[_finite(summary[m].mean) for m in _METRICS],
                    error_y=dict(
                        type="data", array=[_finite(summary[m].std) or 0 for m in _METRICS]
                    ),
                    name=_METHOD_NAMES.get(method, method),
                    legendgroup=method,
                    showlegend=j == 0,
                    marker_color=_METHOD_COLORS.get(method),
                    hovertemplate="%{x}: %{y:.3f}<extra>"
                    + _METHOD_NAMES.get(method, method)
                    + "</extra>",
                ),
                row=1,
                col=j + 1,
            )
    fig.update_yaxes(range=[0, 1.05], title_text="mean ± std over participants", col=1)
    apply_style(
        fig,
        title=title
        or f"Leave-one-participant-out ({result.protocol}), "
        f"{len(result.participants)} participants",
    )
    fig.update_layout(barmode="group", height=420, margin=dict(l=60, r=20, t=80, b=40))
    return fig


def participant_spread_figure(
    result: Any, metric: str = "f1", *, title: str | None = None
) -> go.Figure:
    """Per-participant spread of one metric (box + points), per target and method."""
    fig = go.Figure()
    for target in OUTCOMES:
        for method in result.methods:
            scores = result.scores.get((target, method))
            if scores is None:
                continue
            rows = [
                r
                for r in scores.per_participant
                if metric not in r.undefined and math.isfinite(getattr(r, metric))
            ]
            values = [getattr(r, metric) for r in rows]
            ids = [r.participant_id for r in rows]
            fig.add_trace(
                go.Box(
                    x=[target] * len(values),
                    y=values,
                    name=_METHOD_NAMES.get(method, method),
                    legendgroup=method,
                    offsetgroup=method,
                    boxpoints="all",
                    jitter=0.4,
                    pointpos=0,
                    text=ids,
                    marker=dict(size=5, color=_METHOD_COLORS.get(method)),
                    line=dict(color=_METHOD_COLORS.get(method)),
                    hovertemplate="%{text}: %{y:.3f}<extra></extra>",
                    showlegend=target == OUTCOMES[0],
                )
            )
    fig.update_yaxes(title_text=f"{metric} per held-out participant", range=[-0.02, 1.02])
    apply_style(fig, title=title or f"Per-participant {metric}")
    fig.update_layout(boxmode="group", height=420, margin=dict(l=60, r=20, t=60, b=40))
    return fig


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def study_figure(study: Any, *, title: str | None = None) -> go.Figure:
    """Simulated user study: mean rating ± SE, original vs counterfactual, per phase, with
    the paper's human figures as hollow markers (clearly labelled).

    ``study`` is a ``StudyResult`` (from ``run_study``, or ``StudyResult.from_dict`` of a
    STUDY.json)."""
    phases = [p for p in ("H1", "H2") if p in study.phases]
    paper = study.paper_humans
    fig = go.Figure()
    for cond, color in (("original", COLORS["pedestrian"]), ("counterfactual", COLORS["robot"])):
        fig.add_trace(
            go.Bar(
                x=phases,
                y=[_finite(study.phases[p].mean[cond]) for p in phases],
                error_y=dict(
                    type="data", array=[_finite(study.phases[p].se[cond]) or 0 for p in phases]
                ),
                name=f"{cond} (simulated raters)",
                marker_color=color,
                offsetgroup=cond,
            )
        )
        fig.add_trace(
            go.Scatter(
                x=phases,
                y=[paper.get(p, {}).get("mean", {}).get(cond) for p in phases],
                mode="markers",
                name=f"{cond} (paper's humans)",
                offsetgroup=cond,
                # white-filled, so it shows on top of its own condition's bar
                marker=dict(
                    symbol="diamond", size=14, color="white", line=dict(width=2.5, color=color)
                ),
            )
        )
    fig.update_yaxes(title_text="mean rating (1-5) ± SE", range=[1, 5])
    apply_style(fig, title=title or "Simulated user study (hidden rater, not humans)")
    fig.update_layout(
        barmode="group", scattermode="group", height=420, margin=dict(l=60, r=20, t=60, b=40)
    )
    return fig
