"""House style of every figure: colours, fonts, the plotly template."""

from __future__ import annotations

import plotly.graph_objects as go

__all__ = [
    "COLORS",
    "TEMPLATE",
    "apply_style",
]


#: Colours used by every figure. The scene colours follow the paper's top-down figure
#: (robot blue, follower red, goal green, other agents grey, obstacles black on the map
#: image). Except ``obstacle`` and ``on_color``, all are mid-luminance: at least 3.2:1
#: contrast on white and on Streamlit's dark background (#0e1117), so marks read on both.
COLORS: dict[str, str] = {
    "robot": "#2b7bd0",  # blue
    "follower": "#e0413a",  # red (the human follower)
    "goal": "#2ca02c",  # green
    "pedestrian": "#8c8c8c",  # grey (other agents)
    "obstacle": "#000000",  # occupied map cells
    "outcome": "#9467bd",  # purple: the rated perceptions (competence, intention)
    "highlight": "#b8860b",  # amber: emphasis (selected nodes, search path)
    "counterfactual": "#138a99",  # teal: a synthesized alternative next to the original
    "edge": "#8c8c8c",  # arrows and connectors
    "text": "#747a85",  # 4.3:1 on white, 4.4:1 on #0e1117
    "grid": "rgba(128, 128, 128, 0.25)",
    "on_color": "#ffffff",  # text drawn on a coloured fill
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
        colorway=[
            COLORS["robot"],
            COLORS["follower"],
            COLORS["goal"],
            COLORS["outcome"],
            COLORS["highlight"],
            COLORS["counterfactual"],
            COLORS["pedestrian"],
        ],
        xaxis=dict(
            gridcolor=COLORS["grid"],
            zerolinecolor=COLORS["grid"],
            linecolor=COLORS["grid"],
            tickcolor=COLORS["grid"],
            automargin=True,
        ),
        yaxis=dict(
            gridcolor=COLORS["grid"],
            zerolinecolor=COLORS["grid"],
            linecolor=COLORS["grid"],
            tickcolor=COLORS["grid"],
            automargin=True,
        ),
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
