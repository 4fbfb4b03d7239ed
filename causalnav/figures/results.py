"""Evaluation and study figures.
"""

from __future__ import annotations

from typing import Mapping

import plotly.graph_objects as go

from ..vocabulary import METRICS as _METRICS, OUTCOMES
from .style import COLORS, apply_style

__all__ = [
    "evaluation_figure",
    "participant_spread_figure",
    "study_figure",
]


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

    targets = [t for t in OUTCOMES if t in report]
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
