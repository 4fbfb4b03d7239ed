"""Where plotly.js puts things: :func:`resolve` lays a figure out before it is drawn.

The template goes under the layout, every used axis gets plotly's defaults (:mod:`.axes`),
autoranged axes their ranges and every axis its ticks, legends and colorbars their places
(:mod:`.guides`), and the margins grow to fit what ``automargin``, colorbars and legends
outside the plot push - plotly.js's ``autoMargin`` solver, each push padded by
min(12 px, the margins), repeated until the margins settle as plotly.js redraws until they
do. Text sizes come from the fonts Chromium uses (:mod:`.text`), so labels land where the
browser puts them. Only what :func:`causalnav.export.raster.unsupported` accepts is
modelled.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

from .axes import (
    Axis,
    auto_range,
    axis_defaults,
    axis_push,
    axis_ticks,
    axis_title,
    extremes,
    place_axes,
)
from .guides import place_colorbars, place_legend
from .spec import AXIS_KEY, DEFAULT_FONT, font_of, jsround, merged_layout

__all__ = [
    "Resolved",
    "resolve",
]


# --- the resolved figure ----------------------------------------------------------------------

@dataclass
class Resolved:
    layout: dict
    width: float
    height: float
    font: dict
    size: tuple = (0.0, 0.0, 1.0, 1.0)       # l, t, w, h of the plot area
    axes: dict = field(default_factory=dict)  # id -> Axis (the used ones)
    subplots: list = field(default_factory=list)  # (x id, y id), in trace order
    traces: list = field(default_factory=list)
    legend: dict | None = None
    colorbars: list = field(default_factory=list)
    titles: dict = field(default_factory=dict)  # axis id -> (x, y, shift x, shift y)


def _trace_axes(trace: dict) -> tuple[str, str]:
    return str(trace.get("xaxis") or "x"), str(trace.get("yaxis") or "y")


def _layout_axis_name(axis_id: str) -> str:
    return f"{axis_id[0]}axis{axis_id[1:]}"


def resolve(fig_dict: dict, width: float, height: float) -> Resolved:
    """The figure's geometry as plotly.js lays it out at ``width`` x ``height`` px."""
    layout = merged_layout(fig_dict)
    raw = fig_dict.get("layout") or {}
    font = font_of(layout.get("font"), DEFAULT_FONT)
    res = Resolved(layout=layout, width=float(width), height=float(height), font=font)
    traces = [dict(t) for t in fig_dict.get("data") or []]
    for t in traces:
        t.setdefault("type", "scatter")
        t.setdefault("visible", True)
    res.traces = traces

    # the axes: those the traces use (axes only matched by others are not drawn)
    used: list[str] = []
    outer: set[str] = set()
    for t in traces:
        if t["visible"] is False:
            continue
        xa, ya = _trace_axes(t)
        for a in (xa, ya):
            if a not in used:
                used.append(a)
        if (xa, ya) not in res.subplots:
            res.subplots.append((xa, ya))
        if t["type"] == "heatmap":
            outer.update((xa, ya))
    if not used:
        for key in layout:
            m = AXIS_KEY.match(key)
            if m:
                used.append(m.group(1) + m.group(2))
    for a in used:
        name = _layout_axis_name(a)
        spec = copy.deepcopy(layout.get(name) or {})
        # ticks are "outside" when the figure (not its template) sets tick length, width or
        # colour, or on heatmap axes (plotly.js coerce2 / outerTicks)
        tick_set = any((raw.get(name) or {}).get(k) is not None
                       for k in ("ticklen", "tickwidth", "tickcolor"))
        ax = Axis(id=a, spec=spec, letter=a[0])
        axis_defaults(ax, font, outer_ticks=a in outer or tick_set)
        res.axes[a] = ax
    for a, ax in res.axes.items():
        m = ax.get("matches")
        if m in res.axes:
            res.axes[m].matched_by.append(a)
    points = {a: [] for a in res.axes}
    for t in traces:
        if t["visible"] is not True:
            continue
        xa, ya = _trace_axes(t)
        points[xa] += extremes(t, "x")
        points[ya] += extremes(t, "y")

    margin = {"l": 80, "r": 80, "t": 100, "b": 80, "pad": 0, **(layout.get("margin") or {})}
    size = _size(width, height, margin, {})
    pushes: dict[str, dict] = {}
    for _ in range(8):
        res.size = size
        place_axes(res)
        for a, ax in res.axes.items():
            if ax.autorange:
                group = [a] + ax.matched_by
                master = ax.get("matches")
                if master in res.axes:
                    group = [master] + res.axes[master].matched_by
                pts = []
                for g in group:
                    ratio = ax.length / res.axes[g].length
                    pts += [(v, p * ratio, e) for v, p, e in points[g]]
                ax.range = auto_range(pts, ax.length, ax.autorange == "reversed")
            axis_ticks(ax)
        pushes = {}
        for a, ax in res.axes.items():
            push = axis_push(res, ax)
            if push:
                pushes[a] = push
        res.colorbars = place_colorbars(res, margin)
        for i, cb in enumerate(res.colorbars):
            pushes[f"cb{i}"] = cb["push"]
        res.legend = place_legend(res)
        if res.legend and res.legend.get("push"):
            pushes["legend"] = res.legend["push"]
        new = _size(width, height, margin, pushes)
        if all(abs(a - b) <= 1 for a, b in zip(new, size)):
            size = new
            break
        size = new
    res.size = size
    place_axes(res)
    res.titles = {a: axis_title(res, ax) for a, ax in res.axes.items()
                  if ax.visible and (ax.spec["title"].get("text") or "")}
    return res


def _size(width: float, height: float, margin: dict, pushes: dict) -> tuple:
    """plotly.js ``autoMargin`` + ``doAutoMargin``: the plot area (l, t, w, h) that fits every
    pushed item, each padded by min(12, margins)."""
    ml, mr, mt, mb = (float(margin[k]) for k in "lrtb")
    if margin.get("autoexpand") is False:
        pushes = {}
    pad = min(12.0, ml, mr, mt, mb)
    items = {"base": {"l": (0.0, ml), "r": (1.0, mr), "t": (1.0, mt), "b": (0.0, mb)}}
    uw = min(max(width - ml - mr, 2), 64)
    uh = min(max(height - mt - mb, 2), 64)
    fw, fh = max(0.0, width - uw), max(0.0, height - uh)
    for key, p in pushes.items():
        p = dict(p)
        if fw and (p["l"] + p["r"]) / fw > 1:
            s = (p["l"] + p["r"]) / fw
            p["l"], p["r"] = p["l"] / s, p["r"] / s
        if fh and (p["t"] + p["b"]) / fh > 1:
            s = (p["t"] + p["b"]) / fh
            p["t"], p["b"] = p["t"] / s, p["b"] / s
        items[key] = {"l": (p.get("xl", p["x"]), p["l"] + pad),
                      "r": (p.get("xr", p["x"]), p["r"] + pad),
                      "b": (p.get("yb", p["y"]), p["b"] + pad),
                      "t": (p.get("yt", p["y"]), p["t"] + pad)}
    l, r, t, b = ml, mr, mt, mb
    for a in items.values():
        fl, pl = a["l"]
        fb, pb = a["b"]
        for c in items.values():
            fr, pr = c["r"]
            if fr > fl:
                new_l = (pl * fr + (pr - width) * fl) / (fr - fl)
                new_r = (pr * (1 - fl) + (pl - width) * (1 - fr)) / (fr - fl)
                if new_l + new_r > l + r:
                    l, r = new_l, new_r
            ft, pt = c["t"]
            if ft > fb:
                new_b = (pb * ft + (pt - height) * fb) / (ft - fb)
                new_t = (pt * (1 - fb) + (pb - height) * (1 - ft)) / (ft - fb)
                if new_b + new_t > b + t:
                    b, t = new_b, new_t
    cw = min(max(width - ml - mr, 2), 64)
    ch = min(max(height - mt - mb, 2), 64)
    vw, vh = max(0.0, width - cw), max(0.0, height - ch)
    if vw and (l + r) / vw > 1:
        s = (l + r) / vw
        l, r = l / s, r / s
    if vh and (b + t) / vh > 1:
        s = (b + t) / vh
        b, t = b / s, t / s
    L, R, T, B = (int(math.floor(v + 0.5)) for v in (l, r, t, b))
    return (float(L), float(T), float(jsround(width) - L - R), float(jsround(height) - T - B))
