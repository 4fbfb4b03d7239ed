"""What-if figures: the sensitivity tornado and mutual information."""

from __future__ import annotations

import plotly.graph_objects as go

from .clusters import _rgba
from .style import COLORS, apply_style

__all__ = [
    "tornado_figure",
    "mutual_information_figure",
]


def tornado_figure(sens, *, epsilon: float | None = None, title: str | None = None) -> go.Figure:
    """A tornado chart of :func:`causalnav.search.whatif.sensitivity`: for each variable the range
    of P(target) as it sweeps its intervals with the others held, widest on top.

    Traces: ``"range"`` (one horizontal bar per variable from its lowest to its highest P),
    ``"intervals"`` (every interval's P as a dot, hover: interval and support) and
    ``"state"`` (the held state's P, a vertical line).
    """
    order = list(reversed(sens.ranked()))  # plotly draws the first category at the bottom
    lows = [sens.low(v) for v in order]
    highs = [sens.high(v) for v in order]
    fig = go.Figure()
    fig.add_trace(
        go.Bar(
            name="range",
            y=order,
            x=[h - lo for lo, h in zip(lows, highs)],
            base=lows,
            orientation="h",
            marker_color=_rgba(COLORS["robot"], 0.35),
            hovertemplate="%{y}: P from %{base:.2f} to %{x:.2f} wider<extra></extra>",
        )
    )
    px, py, text = [], [], []
    for v in order:
        for i, (p, n) in enumerate(zip(sens.curves[v], sens.support[v])):
            px.append(float(p))
            py.append(v)
            text.append(
                f"{v} = {i}{' (now)' if i == sens.state[v] else ''}: P = {p:.2f}, support {int(n)}"
            )
    fig.add_trace(
        go.Scatter(
            name="intervals",
            x=px,
            y=py,
            mode="markers",
            marker=dict(color=COLORS["robot"], size=8),
            hovertext=text,
            hoverinfo="text",
        )
    )
    fig.add_vline(
        x=sens.baseline,
        line=dict(color=COLORS["text"], width=2),
        annotation_text=f"now {sens.baseline:.2f}",
    )
    fig.add_trace(
        go.Scatter(
            name="state",
            x=[sens.baseline],
            y=[order[-1]],
            mode="markers",
            marker=dict(size=0.1, opacity=0),
            showlegend=False,
            hoverinfo="skip",
        )
    )
    if epsilon is not None:
        fig.add_vline(
            x=epsilon,
            line=dict(color=COLORS["highlight"], dash="dash"),
            annotation_text=f"ε = {epsilon:g}",
            annotation_position="bottom right",
        )
    fig.update_layout(
        xaxis=dict(title=f"P({sens.target} = 1)", range=[0, 1]),
        yaxis=dict(title=None),
        height=120 + 60 * len(order),
        showlegend=False,
    )
    return apply_style(
        fig,
        title=title
        if title is not None
        else f"Sensitivity of P({sens.target}): each variable swept, others held",
    )


def mutual_information_figure(infos, *, title: str | None = None) -> go.Figure:
    """Grouped bars of :func:`causalnav.model.inference.mutual_information` for several targets.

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
        fig.add_trace(
            go.Bar(
                name=mi.target,
                x=variables,
                y=[mi.bits.get(v, 0.0) for v in variables],
                marker_color=color,
                hovertemplate="%{x}: %{y:.3f} bits",
            )
        )
    fig.update_layout(
        barmode="group", yaxis=dict(title="mutual information (bits)"), xaxis=dict(title=None)
    )
    return apply_style(
        fig,
        title=title
        if title is not None
        else "What each variable tells about the outcome (under the model)",
    )
