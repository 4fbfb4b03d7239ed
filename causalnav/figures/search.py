"""Search figures: the BFS over the grid, node info, trajectories."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import plotly.graph_objects as go

from .clusters import _grid_axes
from .style import COLORS, apply_style
from .topdown import _MAP_SCALE, _scene_arrays, _world_map, _world_ranges

if TYPE_CHECKING:
    from ..model.protocol import FittedModel

__all__ = [
    "paths_figure",
    "search_figure",
    "model_node_info",
    "trajectories_figure",
]


def search_figure(
    result, step: int | None = None, *, space=None, title: str | None = None
) -> go.Figure:
    """The BFS of :func:`causalnav.search.bfs.search` drawn on the configuration grid.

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
    card = space.cardinality if space is not None else None
    n_facets = 1
    if facet is not None:
        n_facets = (
            card[facet] if card is not None else 1 + max(s[facet] for s in _all_states(result))
        )
    fig = make_subplots(
        rows=1,
        cols=n_facets,
        shared_yaxes=True,
        horizontal_spacing=0.02,
        subplot_titles=[
            f"{variables[facet]}={j}" if facet is not None else "" for j in range(n_facets)
        ],
    )

    def on_panel(states, j):
        keep = [
            s
            for s in states
            if (facet is None or s[facet] == j) and all(s[i] == anchor[i] for i in rest)
        ]
        return [s[c] for s in keep], [s[r] for s in keep]

    if space is not None:
        probs = space.probability
        table = np.minimum.reduce([np.asarray(probs[t], float) for t in probs])
        for j in range(n_facets):
            idx: list[slice | int] = [slice(None)] * len(variables)
            if facet is not None:
                idx[facet] = j
            for i in rest:
                idx[i] = anchor[i]
            z = table[tuple(idx)]
            if r > c:
                z = z.T
            fig.add_trace(
                go.Heatmap(
                    z=z,
                    zmin=0,
                    zmax=1,
                    colorscale="RdBu",
                    opacity=0.55,
                    showscale=(j == 0),
                    colorbar=dict(title="P"),
                    hovertemplate="P=%{z:.2f}<extra></extra>",
                    name="P",
                ),
                row=1,
                col=j + 1,
            )
    layers = [
        ("visited", replay.visited, dict(symbol="circle", size=11, color=COLORS["pedestrian"])),
        (
            "frontier",
            replay.frontier,
            dict(symbol="circle-open", size=15, line_width=3, color=COLORS["highlight"]),
        ),
        (
            "support ≤ m",
            sorted(replay.low_support),
            dict(symbol="x", size=11, color=COLORS["follower"]),
        ),
        ("start", [result.start_state], dict(symbol="diamond", size=15, color=COLORS["robot"])),
    ]
    if getattr(replay, "infeasible", None):
        layers.insert(
            3,
            (
                "infeasible",
                sorted(replay.infeasible),
                dict(symbol="square-x-open", size=14, line_width=2, color=COLORS["follower"]),
            ),
        )
    if replay.current is not None:
        layers.append(
            (
                "expanding",
                [replay.current],
                dict(symbol="circle-open", size=24, line_width=4, color=COLORS["robot"]),
            )
        )
    done = replay.solution is not None
    if done:
        path_states = [result.start_state] + [tuple(p.state) for p in result.path]
        layers.append(
            ("solution", [replay.solution], dict(symbol="star", size=20, color=COLORS["goal"]))
        )
    for j in range(n_facets):
        if done:
            xs, ys = on_panel(path_states, j)
            fig.add_trace(
                go.Scatter(
                    x=xs,
                    y=ys,
                    mode="lines",
                    name="path",
                    showlegend=j == 0,
                    legendgroup="path",
                    line=dict(color=COLORS["goal"], width=3),
                ),
                row=1,
                col=j + 1,
            )
        for name, states, marker in layers:
            xs, ys = on_panel(states, j)
            fig.add_trace(
                go.Scatter(
                    x=xs,
                    y=ys,
                    mode="markers",
                    name=name,
                    legendgroup=name,
                    showlegend=j == 0,
                    marker=marker,
                    hovertemplate=f"{name}<br>{variables[c]}=%{{x}}, "
                    f"{variables[r]}=%{{y}}<extra></extra>",
                ),
                row=1,
                col=j + 1,
            )
    if card is not None:
        fig.update_xaxes(range=[-0.5, card[c] - 0.5])
        fig.update_yaxes(range=[card[r] - 0.5, -0.5])
    else:
        fig.update_yaxes(autorange="reversed")
    fig.update_xaxes(dtick=1, title_text=f"{variables[c]}")
    fig.update_yaxes(dtick=1, title_text=f"{variables[r]}", col=1)
    tier = replay.tier or 1
    fixed_txt = ", ".join(f"{variables[i]}={anchor[i]}" for i in rest)
    apply_style(
        fig,
        title=title
        or f"BFS step {step}/{len(result.trace)} (tier {tier}"
        f"{', ' + fixed_txt if fixed_txt else ''})",
    )
    fig.update_layout(
        height=460, margin=dict(l=60, r=20, t=80, b=50), legend=dict(orientation="h", y=-0.18)
    )
    return fig


def _all_states(result):
    yield result.start_state
    for e in result.trace:
        yield tuple(e.state)


def model_node_info(model: FittedModel) -> dict[str, str]:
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
    colors: dict[int | None, str] = {1: COLORS["goal"], 0: COLORS["follower"]}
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
        fig.add_trace(
            go.Scatter(
                x=x,
                y=y,
                mode="lines",
                name=label,
                legendgroup=label,
                showlegend=label not in shown,
                line=dict(color=colors.get(high, COLORS["pedestrian"]), width=2),
                hovertemplate=f"{sid} ({label})<extra></extra>",
            )
        )
        fig.add_trace(
            go.Scatter(
                x=[x[0]],
                y=[y[0]],
                mode="markers",
                showlegend=False,
                legendgroup=label,
                hoverinfo="skip",
                marker=dict(color=colors.get(high, COLORS["pedestrian"]), size=7),
            )
        )
        shown.add(label)
    fig.add_trace(
        go.Scatter(
            x=[0],
            y=[0],
            mode="markers",
            name="goal",
            marker=dict(symbol="square", size=14, color=COLORS["goal"]),
        )
    )
    fig.update_xaxes(title_text="m (goal at 0, start on the left)", zeroline=False)
    fig.update_yaxes(title_text="m", scaleanchor="x", zeroline=False)
    apply_style(fig, title=title or "Example robot trajectories, goal-centred")
    fig.update_layout(height=420, margin=dict(l=50, r=20, t=60, b=50))
    return fig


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
        fig.add_trace(
            go.Heatmap(
                name="map",
                x=mx,
                y=my,
                z=z,
                colorscale=_MAP_SCALE,
                zmin=0,
                zmax=1,
                showscale=False,
                hoverinfo="skip",
            )
        )
    for name, scene, color, dash in (
        ("original robot", orig, COLORS["robot"], "dot"),
        ("counterfactual robot", new, COLORS["counterfactual"], "solid"),
    ):
        r = scene["robot"]
        fig.add_trace(
            go.Scatter(
                name=name,
                x=r[:, 0],
                y=r[:, 1],
                mode="lines+markers",
                line=dict(color=color, width=3, dash=dash),
                marker=dict(size=[0] * (len(r) - 1) + [11], color=color),
                hovertemplate="%{x:.2f} m, %{y:.2f} m<extra>" + name + "</extra>",
            )
        )
    h = orig["human"]
    fig.add_trace(
        go.Scatter(
            name="follower",
            x=h[:, 0],
            y=h[:, 1],
            mode="lines",
            line=dict(color=COLORS["follower"], width=2, dash="dot"),
        )
    )
    g = orig["goal"][-1]
    fig.add_trace(
        go.Scatter(
            name="goal",
            x=[g[0]],
            y=[g[1]],
            mode="markers",
            marker=dict(symbol="star", size=16, color=COLORS["goal"]),
        )
    )
    p = getattr(cf, "realised_probability", float("nan"))
    fig.update_layout(
        xaxis=dict(title="x (m)", range=xr, constrain="domain"),
        yaxis=dict(title="y (m)", range=yr, scaleanchor="x"),
        height=460,
        legend=dict(orientation="h", y=1.02, yanchor="bottom"),
    )
    return apply_style(
        fig,
        title=title
        if title is not None
        else f"Robot paths (the counterfactual lands at P({cf.target}) = {p:.2f})",
    )
