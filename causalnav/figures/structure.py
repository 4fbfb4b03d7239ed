"""The structure report drawn on the DAG: edge width = bootstrap strength (docs/structure.md).

Takes a :class:`causalnav.evaluation.structure.StructureReport` by duck type (``structure``,
``strength``, ``n_bootstrap``); never imports ``causalnav.evaluation``.
"""

from __future__ import annotations

from typing import Any

import plotly.graph_objects as go

from ..exceptions import ConfigError
from .dag import _boundary, _Geometry, dag_figure, dag_layout
from .style import COLORS

__all__ = [
    "EDGE_AGREEMENT",
    "structure_agreement_figure",
]

#: How an edge is drawn: in both the expert DAG and the bootstrap-averaged one, in the expert
#: DAG only, or learned only (a pair learned in at least ``threshold`` of the resamples).
EDGE_AGREEMENT = {
    "both": ("expert and learned", COLORS["edge"]),
    "expert_only": ("expert only", COLORS["highlight"]),
    "learned_only": ("learned only", COLORS["counterfactual"]),
}
_MIN_WIDTH, _MAX_WIDTH = 0.8, 9.0  # px at strength 0 and 1


def _width(strength: float) -> float:
    return _MIN_WIDTH + (_MAX_WIDTH - _MIN_WIDTH) * float(strength)


def structure_agreement_figure(
    report: Any, *, threshold: float = 0.5, title: str | None = None
) -> go.Figure:
    """The expert DAG with each edge's bootstrap strength as its line width.

    Every expert edge keeps its direction; its colour says whether the bootstrap agrees
    (strength >= ``threshold``: "expert and learned", grey) or not ("expert only", amber).
    Every pair learned in at least ``threshold`` of the resamples that the expert DAG lacks
    is added ("learned only", teal) in the direction learned more often. Nodes are drawn
    exactly as :func:`~causalnav.figures.dag.dag_figure` draws the expert DAG.

    Parameters
    ----------
    report : StructureReport
        With a bootstrap (``n_bootstrap > 0``).
    threshold : float in (0, 1]
        The strength from which an edge counts as learned (bnlearn's averaged network).
    title : str, optional

    Returns
    -------
    plotly.graph_objects.Figure
        ``layout.meta["agreement"]``: one ``{a, b, strength, kind}`` per drawn edge, in the
        order of the arrows; one legend trace per kind present.

    Raises
    ------
    ConfigError
        The report has no bootstrap, or ``threshold`` is outside (0, 1].
    """
    if not getattr(report, "strength", ()) or not getattr(report, "n_bootstrap", 0):
        raise ConfigError(
            "the structure report has no edge strength (it was made with "
            "n_bootstrap=0); make it again with n_bootstrap=200.",
            params=("n_bootstrap",),
        )
    if not 0 < float(threshold) <= 1:
        raise ConfigError(f"threshold {threshold!r}: expected a number in (0, 1], e.g. 0.5.")
    expert = [tuple(e) for e in report.structure]
    fig = dag_figure(
        expert,
        title=title
        if title is not None
        else f"Edge strength over {report.n_bootstrap} bootstrap resamples "
        f"(line width; learned from {threshold:g})",
    )
    pos = dag_layout(expert)
    n_layers = int(round(-min(y for _, y in pos.values()))) + 1
    geo = _Geometry(n_layers, max(2.0, max(abs(x) for x, _ in pos.values())))
    by_pair = {frozenset((s.a, s.b)): s for s in report.strength}

    drawn = []
    for parent, child in expert:
        s = by_pair.get(frozenset((parent, child)))
        strength = 0.0 if s is None else s.strength
        drawn.append((parent, child, strength, "both" if strength >= threshold else "expert_only"))
    expert_pairs = {frozenset(e) for e in expert}
    for s in report.strength:
        if (
            frozenset((s.a, s.b)) not in expert_pairs
            and s.strength >= threshold
            and s.a in pos
            and s.b in pos
        ):
            drawn.append((s.a, s.b, s.strength, "learned_only"))

    labels = [a for a in fig.layout.annotations if a.showarrow is False]
    arrows = []
    for parent, child, strength, kind in drawn:
        (x0, y0), (x1, y1) = pos[parent], pos[child]
        dx, dy = (x0 - x1) * geo.px_x, (y0 - y1) * geo.px_y
        arrows.append(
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
                arrowsize=0.6,
                arrowwidth=_width(strength),
                arrowcolor=EDGE_AGREEMENT[kind][1],
                standoff=_boundary(child, dx, dy) + 2,
                startstandoff=_boundary(parent, dx, dy) + 1,
                hovertext=f"{parent} → {child}: strength {strength:.2f} "
                f"({EDGE_AGREEMENT[kind][0]})",
            )
        )
    # arrows first, so the label boxes are drawn over their ends
    fig.layout.annotations = arrows + list(labels)  # update_layout would merge by index
    for kind in EDGE_AGREEMENT:
        if any(k == kind for *_, k in drawn):
            fig.add_trace(
                go.Scatter(
                    name=EDGE_AGREEMENT[kind][0],
                    x=[None],
                    y=[None],
                    mode="lines",
                    hoverinfo="skip",
                    line=dict(color=EDGE_AGREEMENT[kind][1], width=4),
                )
            )
    meta = dict(fig.layout.meta)
    meta["agreement"] = [{"a": a, "b": b, "strength": float(s), "kind": k} for a, b, s, k in drawn]
    fig.update_layout(meta=meta)
    return fig
