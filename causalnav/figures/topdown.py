"""Top-down views and the animated original-vs-counterfactual replay."""

from __future__ import annotations

import hashlib
import json
import re
from typing import Any, NamedTuple

import numpy as np
import plotly.graph_objects as go

from .._validation import check_choice
from .._version import __version__
from ..exceptions import ConfigError
from ..vocabulary import LAYOUTS, VIEWS, target_outcomes
from .style import COLORS, apply_style

__all__ = [
    "TOPDOWN_VIEWS",
    "TOPDOWN_LAYOUTS",
    "topdown_animation",
    "realised_probability",
    "STAMP",
    "animation_digest",
]


# The paper's study videos (Fig. "topdown_navigation"): robot blue arrow, follower red, other
# agents grey, goal a green rectangle, obstacles black on white, and grey outside the 7.2 m
# map crop around the robot; the robot stays centred facing up while the scene moves.

#: Views of :func:`topdown_animation`: the world frame, or centred on the robot facing up.
TOPDOWN_VIEWS = VIEWS
#: Layouts: two panels with a shared scale, or both robots in one panel.
TOPDOWN_LAYOUTS = LAYOUTS

_CROP_M = 7.2  # the paper's local map crop (its public space), metres
_ROBOT_VIEW_HALF_M = 4.5  # half-width of the robot-centred view, metres
_ROBOT_VIEW_CELL_M = 0.2  # map cell drawn in the robot view (36 x 36 over the crop)
_WORLD_MAP_CELLS = 12_000  # at most this many map cells drawn in the world view
_WORLD_PAD_M = 1.5  # margin around the scene in the world view
_GOAL_HALF_M = 0.4  # the goal is drawn as a 0.8 m square
_COLLISION = "#d62728"  # red, for flagged collisions (an "x", never an arrow)
_OUTSIDE = "rgba(128, 128, 128, 0.35)"  # grey beyond the map crop (robot view)
_MAP_SCALE: list[list[Any]] = [[0.0, "#ffffff"], [0.5, "#c8c8c8"], [1.0, COLORS["obstacle"]]]
_AGENT_COLUMN = re.compile(r"^agent_(.+)_x$")

#: The key of the layout's ``meta`` under which :func:`topdown_animation` stores the
#: :func:`animation_digest` of the figure it built.
STAMP = "causalnav.topdown_animation"


def _scene_arrays(frames) -> dict:
    """Poses of one sample's frames as arrays (world metres, radians)."""
    col = lambda c: frames[c].to_numpy(dtype=float)  # noqa: E731
    agents = [
        m.group(1)
        for c in frames.columns
        if (m := _AGENT_COLUMN.match(c)) and f"agent_{m.group(1)}_y" in frames
    ]
    n = len(frames)
    ax = np.full((n, len(agents)), np.nan)
    ay, ath = ax.copy(), np.zeros((n, len(agents)))
    for j, a in enumerate(agents):
        ax[:, j], ay[:, j] = col(f"agent_{a}_x"), col(f"agent_{a}_y")
        if f"agent_{a}_theta" in frames:
            ath[:, j] = np.nan_to_num(col(f"agent_{a}_theta"))
    return {
        "t": col("t"),
        "robot": np.column_stack([col("robot_x"), col("robot_y"), col("robot_theta")]),
        "human": np.column_stack([col("human_x"), col("human_y"), col("human_theta")]),
        "goal": np.column_stack([col("goal_x"), col("goal_y")]),
        "ax": ax,
        "ay": ay,
        "ath": ath,
    }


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
    out[inside] = np.where(
        occupancy_map.occupied[r, c], 1.0, np.where(occupancy_map.occupancy[r, c] < 0, 0.5, 0.0)
    )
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


_MAP_IMAGE_PX = 1200  # the map image's longer side, pixels (see _map_image)


def _map_image(mx: np.ndarray, my: np.ndarray, z: np.ndarray) -> tuple[str, tuple]:
    """A map grid (cell centres, values in [0, 1]) as a PNG data URI, in the map colours,
    and its extent ``(x0, x1, y0, y1)`` in metres (cell edges)."""
    import base64
    import io

    from PIL import Image

    stops = np.array([float(s) for s, _ in _MAP_SCALE])
    rgb = np.array(
        [[int(str(c)[i : i + 2], 16) for i in (1, 3, 5)] for _, c in _MAP_SCALE], dtype=float
    )
    v = np.clip(np.nan_to_num(np.asarray(z, float), nan=0.5), 0, 1)
    pixels = np.stack([np.interp(v, stops, rgb[:, j]) for j in range(3)], axis=-1)
    image = Image.fromarray(np.round(pixels[::-1]).astype(np.uint8), "RGB")  # top row first
    # Browsers stretch a layout image smoothly: upsampled (nearest) to about the pixels of a
    # plot area, the cell edges stay sharp. Three colours: a palette PNG of a few kB.
    k = max(1, int(np.ceil(_MAP_IMAGE_PX / max(image.size))))
    image = image.resize((image.width * k, image.height * k), Image.Resampling.NEAREST)
    buf = io.BytesIO()
    image.convert("P", palette=Image.Palette.ADAPTIVE, colors=16).save(
        buf, format="PNG", optimize=True
    )
    dx = float(mx[1] - mx[0]) if len(mx) > 1 else 1.0
    dy = float(my[1] - my[0]) if len(my) > 1 else 1.0
    box = (
        float(mx[0]) - dx / 2,
        float(mx[-1]) + dx / 2,
        float(my[0]) - dy / 2,
        float(my[-1]) + dy / 2,
    )
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode(), box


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


def _goal_direction(goal, view: _View, common: dict) -> dict:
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
    return dict(
        common,
        name="goal direction",
        x=x,
        y=y,
        mode="markers",
        legendgroup="goal",
        showlegend=False,
        marker=dict(symbol="arrow", size=14, color=COLORS["goal"], angle=angle),
    )


def _world_ranges(scenes) -> tuple[list[float], list[float]]:
    xs, ys = [], []
    for s in scenes:
        for a, b in (
            (s["robot"][:, 0], s["robot"][:, 1]),
            (s["human"][:, 0], s["human"][:, 1]),
            (s["goal"][:, 0], s["goal"][:, 1]),
            (s["ax"].ravel(), s["ay"].ravel()),
        ):
            ok = np.isfinite(a) & np.isfinite(b)
            xs.append(a[ok])
            ys.append(b[ok])
    x, y = np.concatenate(xs), np.concatenate(ys)
    cx, cy = (x.min() + x.max()) / 2, (y.min() + y.max()) / 2
    half = max(x.max() - x.min(), y.max() - y.min()) / 2 + _WORLD_PAD_M
    return [cx - half, cx + half], [cy - half, cy + half]


def _dynamic_traces(
    scene,
    k: int,
    view: _View,
    panel: str,
    *,
    show_legend: bool,
    collisions,
    robot_label: str = "robot",
    robot_opacity: float = 1.0,
    scene_parts: bool = True,
) -> list[dict]:
    """The moving parts of one panel at frame k, as trace dicts (names are the roles)."""
    r = scene["robot"]
    out = []
    common = dict(type="scatter", meta=panel, hoverinfo="skip")
    if scene_parts:
        gx, gy = _goal_polygon(scene["goal"][k, 0], scene["goal"][k, 1], view)
        out.append(
            dict(
                common,
                name="goal",
                x=gx,
                y=gy,
                mode="lines",
                fill="toself",
                fillcolor=COLORS["goal"],
                opacity=0.6,
                line=dict(color=COLORS["goal"], width=1),
                legendgroup="goal",
                showlegend=show_legend,
            )
        )
        hx, hy = view.xy(scene["human"][: k + 1, 0], scene["human"][: k + 1, 1])
        out.append(
            dict(
                common,
                name="follower trail",
                x=hx,
                y=hy,
                mode="lines",
                line=dict(color=COLORS["follower"], width=2, dash="dot"),
                opacity=0.6,
                legendgroup="follower",
                showlegend=False,
            )
        )
    if scene_parts and view.robot:
        out.append(_goal_direction(scene["goal"][k], view, common))
    tx, ty = view.xy(r[: k + 1, 0], r[: k + 1, 1])
    out.append(
        dict(
            common,
            name=f"{robot_label} trail",
            x=tx,
            y=ty,
            mode="lines",
            line=dict(color=COLORS["robot"], width=2.5),
            opacity=0.7 * robot_opacity,
            legendgroup=robot_label,
            showlegend=False,
        )
    )
    if scene_parts:
        ax, ay = view.xy(scene["ax"][k], scene["ay"][k])
        ok = np.isfinite(ax) & np.isfinite(ay)
        out.append(
            dict(
                common,
                name="pedestrians",
                x=ax[ok],
                y=ay[ok],
                mode="markers",
                legendgroup="pedestrians",
                showlegend=show_legend,
                marker=dict(
                    symbol="arrow",
                    size=15,
                    color=COLORS["pedestrian"],
                    angle=view.marker_angle(scene["ath"][k][ok]),
                ),
            )
        )
        hx, hy = view.xy(scene["human"][k, 0], scene["human"][k, 1])
        out.append(
            dict(
                common,
                name="follower",
                x=np.atleast_1d(hx),
                y=np.atleast_1d(hy),
                mode="markers",
                legendgroup="follower",
                showlegend=show_legend,
                marker=dict(
                    symbol="arrow",
                    size=18,
                    color=COLORS["follower"],
                    angle=np.atleast_1d(view.marker_angle(scene["human"][k, 2])),
                ),
            )
        )
    px, py = view.xy(r[k, 0], r[k, 1])
    out.append(
        dict(
            common,
            name=robot_label,
            x=np.atleast_1d(px),
            y=np.atleast_1d(py),
            mode="markers",
            legendgroup=robot_label,
            showlegend=show_legend,
            opacity=robot_opacity,
            marker=dict(
                symbol="arrow",
                size=22,
                color=COLORS["robot"],
                line=dict(color=COLORS["on_color"], width=1),
                angle=np.atleast_1d(view.marker_angle(r[k, 2])),
            ),
        )
    )
    if collisions is not None and collisions.any:
        idx = list(collisions.frames)
        cx, cy = view.xy(r[idx, 0], r[idx, 1])
        out.append(
            dict(
                common,
                name="collision",
                x=cx,
                y=cy,
                mode="markers",
                legendgroup="collision",
                showlegend=show_legend,
                marker=dict(
                    symbol="x", size=11, color=_COLLISION, line=dict(color=_COLLISION, width=1)
                ),
            )
        )
    return out


def _moving_part(trace: dict) -> dict:
    """What a frame must carry of a trace: positions, values, marker angles (plotly.js
    merges it into the trace; colours, names and the rest stay those of the base figure)."""
    out = {k: _plain(trace[k]) for k in ("type", "x", "y", "z") if k in trace}
    angle = trace.get("marker", {}).get("angle")
    if angle is not None:
        out["marker"] = {"angle": _plain(angle)}
    return out


def _plain(v):
    """Short 1-D arrays as lists: plotly validates those faster than numpy arrays (whose
    dataframe-library check costs ~0.3 ms each); the map's 2-D values stay an array."""
    if isinstance(v, np.ndarray) and v.ndim == 1:
        return v.tolist()
    return v


_SIZE = {1: (640, 720), 2: (1100, 720)}  # figure px, by number of panels
_MARGIN = dict(l=70, r=20, t=130, b=150)  # fixed: no automargin, the frames' layout is known
_SPACING = 0.06  # between the panels, of the plot area's width
_SHORT = {
    "robot_pos_change": "position",
    "robot_rotation_change": "rotation",
    "total_robot_rotation": "total rotation",
    "initial_robot_rotation": "initial rotation",
}


class _Panel(NamedTuple):
    name: str  # the traces' meta: "original", "counterfactual" or "overlay"
    scene: dict  # _scene_arrays of the robot the panel follows
    collisions: Any  # the collisions flagged in it (search.trajectory.Collisions, or None)
    behind: dict | None  # the overlay's original robot, faded under everything else
    title: str


def _panels(cf, layout: str) -> list[_Panel]:
    """Original and counterfactual side by side, or both robots in one panel."""
    orig, new = _scene_arrays(cf.original), _scene_arrays(cf.frames)
    # every interval the solution changes (unchanged ones are left out)
    change = (
        ", ".join(
            f"{label} {cf.start.get(v)} → {cf.solution[v]}"
            for v, label in _SHORT.items()
            if v in cf.solution and cf.solution[v] != cf.start.get(v)
        )
        or "no change"
    )
    if layout == "side_by_side":
        return [
            _Panel("original", orig, cf.original_collisions, None, "Original"),
            _Panel(
                "counterfactual", new, cf.collisions, None, f"Counterfactual<br><sup>{change}</sup>"
            ),
        ]
    return [
        _Panel(
            "overlay",
            new,
            cf.collisions,
            orig,
            f"Original (faded) and counterfactual<br><sup>{change}</sup>",
        )
    ]


def _tick_step(span: float, length_px: float) -> float:
    """A 1-2-5 tick step giving ticks about 80 px apart over ``span`` data units."""
    raw = max(span, 1e-9) * 80.0 / max(length_px, 1.0)
    base = 10.0 ** np.floor(np.log10(raw))
    return float(next(m * base for m in (1, 2, 5, 10) if m * base >= raw * 0.999))


def _ticks(rng, step: float) -> dict:
    """The multiples of ``step`` in ``rng`` as tick values and texts (plotly's: no trailing
    zeros, a true minus sign)."""
    decimals = max(0, -int(np.floor(np.log10(step) + 1e-9)))
    first, last = int(np.ceil(rng[0] / step - 1e-9)), int(np.floor(rng[1] / step + 1e-9))
    values = [round(k * step, decimals) for k in range(first, last + 1)]
    texts = [
        f"{abs(v):.{decimals}f}".rstrip("0").rstrip(".") if decimals else f"{abs(v):.0f}"
        for v in values
    ]
    return dict(
        tickmode="array",
        tickvals=values,
        ticktext=[("−" if v < 0 else "") + t for v, t in zip(values, texts)],
    )


def _panel_grid(panels: list[_Panel], view: str, xr, yr) -> go.Figure:
    """The panels and their titles, the figure's size and margins, and on every panel the
    same square ranges and ticks: a layout that does not depend on the frames (the Pillow
    frames of :mod:`causalnav.export.raster` paint it as plotly.js lays it out)."""
    from plotly.subplots import make_subplots

    n = len(panels)
    fig = make_subplots(
        rows=1, cols=n, subplot_titles=[p.title for p in panels], horizontal_spacing=_SPACING
    )
    width, height = _SIZE[n]
    # the panels are squares (scaleanchor), this many px a side
    side = min(
        (width - _MARGIN["l"] - _MARGIN["r"]) * (1.0 - _SPACING * (n - 1)) / n,
        height - _MARGIN["t"] - _MARGIN["b"],
    )
    step = _tick_step(xr[1] - xr[0], side)
    x_title, y_title = (
        ("x (m)", "y (m)")
        if view == "world"
        else ("right of the robot (m)", "ahead of the robot (m)")
    )
    fixed = dict(automargin=False, showgrid=False, zeroline=False, constrain="domain")
    for p in range(n):
        sx = "" if p == 0 else str(p + 1)
        fig.update_layout(
            {
                f"xaxis{sx}": dict(
                    fixed,
                    range=xr,
                    title_text=x_title,
                    scaleanchor=f"y{sx}",
                    scaleratio=1,
                    **_ticks(xr, step),
                ),
                f"yaxis{sx}": dict(
                    fixed, range=yr, title_text=y_title if p == 0 else None, **_ticks(yr, step)
                ),
            }
        )
    fig.update_layout(
        width=width,
        height=height,
        margin=_MARGIN,
        legend=dict(orientation="h", x=0.0, xanchor="left", y=1.09, yanchor="bottom"),
    )
    return fig


def _frame_traces(panels: list[_Panel], view: str, omap, k: int) -> tuple[list, list]:
    """Every panel's traces at frame ``k``, and the panel (0, 1, ...) of each."""
    traces, where = [], []
    for p, panel in enumerate(panels):
        v = _View(view, panel.scene["robot"][k])
        group = []
        # The world view's map is a layout image (_add_map): an animation whose frames leave
        # a heatmap out drops it during Play in the browser; an image survives frames.
        if omap is not None and view == "robot":
            mx, my, z = _robot_map(omap, v)
            group.append(
                dict(
                    type="heatmap",
                    name="map",
                    meta=panel.name,
                    x=mx,
                    y=my,
                    z=z,
                    colorscale=_MAP_SCALE,
                    zmin=0,
                    zmax=1,
                    showscale=False,
                    hoverinfo="skip",
                    showlegend=False,
                )
            )
        if panel.behind is not None:  # the overlay's original robot, under everything else
            group += _dynamic_traces(
                panel.behind,
                k,
                v,
                panel.name,
                show_legend=p == 0,
                collisions=None,
                robot_label="original robot",
                robot_opacity=0.35,
                scene_parts=False,
            )
        group += _dynamic_traces(
            panel.scene,
            k,
            v,
            panel.name,
            show_legend=p == 0,
            collisions=panel.collisions,
            robot_label=("robot" if panel.behind is None else "counterfactual robot"),
        )
        traces += group
        where += [p] * len(group)
    return traces, where


def _add_scene(fig: go.Figure, panels: list[_Panel], view: str, omap, xr, yr) -> None:
    """The first frame's traces, and what lies under them: the world view's map image, the
    robot view's grey beyond the map crop (as in the paper's videos)."""
    traces, where = _frame_traces(panels, view, omap, 0)
    for tr, p in zip(traces, where):
        tr = {k: _plain(v) for k, v in tr.items()}
        if "marker" in tr:
            tr["marker"] = {k: _plain(v) for k, v in tr["marker"].items()}
        fig.add_trace(tr, row=1, col=p + 1)
    if omap is None:
        return
    source, box = _map_image(*_world_map(omap, xr, yr)) if view == "world" else (None, None)
    for p in range(len(panels)):
        sx = "" if p == 0 else str(p + 1)
        if view == "world":
            assert box is not None  # the world view has its map image
            fig.add_layout_image(
                source=source,
                xref=f"x{sx}",
                yref=f"y{sx}",
                x=box[0],
                y=box[3],
                sizex=box[1] - box[0],
                sizey=box[3] - box[2],
                xanchor="left",
                yanchor="top",
                sizing="stretch",
                layer="below",
                name="map",
            )
        else:
            fig.add_shape(
                type="rect",
                x0=xr[0],
                x1=xr[1],
                y0=yr[0],
                y1=yr[1],
                layer="below",
                fillcolor=_OUTSIDE,
                line_width=0,
                xref=f"x{sx}",
                yref=f"y{sx}",
            )


def _frames(panels: list[_Panel], view: str, omap) -> list[dict]:
    """One frame per bundle frame: every trace's positions, values and marker angles."""
    n = len(panels[-1].scene["t"])
    frames = []
    for k in range(n):
        traces, _ = _frame_traces(panels, view, omap, k)
        frames.append(
            dict(
                name=str(k),
                data=[_moving_part(tr) for tr in traces],
                traces=list(range(len(traces))),
            )
        )
    return frames


def _add_notes(fig: go.Figure, cf, panels: list[_Panel]) -> None:
    """The collisions flagged in each panel, and the realised P of the counterfactual
    behaviour above its panel."""
    for p, panel in enumerate(panels):
        if panel.collisions is not None and panel.collisions.any:
            sx = "" if p == 0 else str(p + 1)
            fig.add_annotation(
                text=f"⚠ {panel.collisions.describe()}",
                xref=f"x{sx} domain",
                yref=f"y{sx} domain",
                x=0.5,
                y=0.01,
                showarrow=False,
                font=dict(color=_COLLISION, size=13),
                bgcolor="rgba(255,255,255,0.8)",
            )
    p_real = realised_probability(cf)
    if p_real is not None:
        sx = "" if len(panels) == 1 else str(len(panels))
        outcome = (
            cf.target
            if "," not in cf.target and cf.target != "both"
            else "both outcomes"
            if cf.target == "both"
            else "all of " + cf.target.replace(",", ", ")
        )
        fig.add_annotation(
            text=f"realised P({outcome} high) = {p_real:.2f}",
            xref=f"x{sx} domain",
            yref="paper",
            x=1.0,
            y=1.09,
            xanchor="right",
            yanchor="bottom",
            showarrow=False,
            font=dict(color=COLORS["counterfactual"], size=14),
            name="realised P",
        )


def _add_player(fig: go.Figure, t: np.ndarray, *, redraw: bool) -> None:
    """Play and pause buttons and a time slider, playing in real time."""
    n = len(t)
    rate = (n - 1) / (t[-1] - t[0]) if n > 1 and t[-1] > t[0] else 5.0
    still = {"duration": 0, "redraw": redraw}
    fig.update_layout(
        updatemenus=[
            dict(
                type="buttons",
                direction="left",
                x=0.0,
                y=-0.17,
                xanchor="left",
                yanchor="top",
                showactive=False,
                buttons=[
                    dict(
                        label="▶ Play",
                        method="animate",
                        args=[
                            None,
                            {
                                "frame": {"duration": 1000.0 / rate, "redraw": redraw},
                                "fromcurrent": True,
                                "mode": "immediate",
                                "transition": {"duration": 0},
                            },
                        ],
                    ),
                    dict(
                        label="❚❚ Pause",
                        method="animate",
                        args=[
                            [None],
                            {
                                "frame": dict(still, redraw=False),
                                "mode": "immediate",
                                "transition": {"duration": 0},
                            },
                        ],
                    ),
                ],
            )
        ],
        sliders=[
            dict(
                active=0,
                x=0.2,
                y=-0.13,
                len=0.8,
                xanchor="left",
                yanchor="top",
                currentvalue=dict(prefix="t = ", suffix=" s", xanchor="right"),
                pad=dict(t=10),
                steps=[
                    dict(
                        label=f"{t[k] - t[0]:.1f}",
                        method="animate",
                        args=[
                            [str(k)],
                            {"mode": "immediate", "frame": still, "transition": {"duration": 0}},
                        ],
                    )
                    for k in range(n)
                ],
            )
        ],
    )


def realised_probability(cf) -> float | None:
    """The P shown in the counterfactual panel: P(target high) of the behaviour realised.

    ``cf.realised_probability`` (the model's P(target = 1) at the parent state the
    synthesized trajectory really lands in, the minimum over the targets for ``"both"``)
    where the counterfactual carries it (not None, not NaN); otherwise the smallest of
    ``cf.probabilities`` (the counterfactual's P with full evidence, over the target's
    outcomes). None when neither is known.
    """
    value = getattr(cf, "realised_probability", None)
    if value is not None and float(value) == float(value):
        return float(value)
    probs = dict(getattr(cf, "probabilities", None) or {})
    try:
        targets = target_outcomes(cf.target)
    except ConfigError:
        targets = ()
    wanted = [o for o in probs if o in targets]
    return float(min(probs[o] for o in wanted)) if wanted else None


def topdown_animation(
    cf,
    *,
    view: str = "world",
    occupancy_map=None,
    layout: str = "side_by_side",
    title: str | None = None,
) -> go.Figure:
    """Animated top-down view of the original and the counterfactual robot behaviour.

    Parameters
    ----------
    cf : causalnav.search.trajectory.Counterfactual
        From :func:`causalnav.search.synthesis.synthesize`.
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
        every trace except the world view's static map. The counterfactual panel carries
        an annotation (``name="realised P"``) with :func:`realised_probability`. The layout
        is fixed (size, margins, ranges, tick values), so that the Pillow frames of
        :mod:`causalnav.export.raster` paint it as plotly.js lays it out; the layout's
        ``meta`` carries the figure's :func:`animation_digest` (under :data:`STAMP`), and
        the painter paints only a figure whose digest still matches (a changed figure's
        frames come from kaleido).

    Raises
    ------
    ConfigError
        Unknown view or layout.
    """
    check_choice(
        "view",
        view,
        TOPDOWN_VIEWS,
        hint="'robot' keeps the robot centred, as in the paper's videos",
    )
    check_choice("layout", layout, TOPDOWN_LAYOUTS)
    omap = (
        getattr(cf, "occupancy_map", None)
        if occupancy_map is None
        else (None if occupancy_map is False else occupancy_map)
    )
    panels = _panels(cf, layout)
    if view == "world":
        xr, yr = _world_ranges([s for p in panels for s in (p.behind, p.scene) if s is not None])
    else:
        h = _ROBOT_VIEW_HALF_M
        xr, yr = [-h, h], [-h, h]
    fig = _panel_grid(panels, view, xr, yr)
    _add_scene(fig, panels, view, omap, xr, yr)
    fig.frames = _frames(panels, view, omap)
    _add_notes(fig, cf, panels)
    _add_player(fig, panels[-1].scene["t"], redraw=view == "robot")
    apply_style(
        fig,
        title=title
        or f"Sample {cf.sample_id}: original vs counterfactual robot behaviour ({cf.target})",
    )
    fig.update_layout(title=dict(y=0.98, yanchor="top"))
    fig.layout.meta = {STAMP: animation_digest(fig.to_dict())}
    return fig


def animation_digest(fig_dict: dict) -> str:
    """The SHA-256 of causalnav's version and a figure dict, its layout's ``meta`` left out:
    the stamp :func:`topdown_animation` leaves in that ``meta`` (under :data:`STAMP`), by
    which :mod:`causalnav.export.raster` knows a figure it paints is one it was built for, as
    it was built, by this version (a figure saved by another one goes to kaleido). Keys are
    sorted, so the digest survives a JSON round trip. A figure stamped by another caller is
    painted as if this function had built it, with no further check.

    Raises
    ------
    TypeError
        A value JSON cannot hold (other than a NumPy array or scalar).
    """
    layout = {k: v for k, v in (fig_dict.get("layout") or {}).items() if k != "meta"}
    text = json.dumps(
        {**fig_dict, "layout": layout},
        sort_keys=True,
        separators=(",", ":"),
        default=lambda v: v.tolist() if isinstance(v, (np.ndarray, np.generic)) else _refuse(v),
    )
    return hashlib.sha256(f"causalnav {__version__}\n{text}".encode()).hexdigest()


def _refuse(value):
    raise TypeError(f"{type(value).__name__} is not JSON")
