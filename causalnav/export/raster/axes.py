"""Axes as plotly.js lays them out: defaults, autorange, tick steps and texts, tick label
boxes, what ``automargin`` pushes, where axis titles go.

The rules are plotly.js's (``cartesian/axes.js``, ``autorange.js``, the axis defaults):
ticks are "outside" when the figure sets a tick length, width or colour (not its
template) or the axis carries a heatmap; an autorange pads marker traces by
``max(size / 1.6, 3)`` px and 5 % of the axis; an automatic tick step is 1, 2 or 5 x 10^n
for ``length / 40`` (y) or ``length / 80`` (x) px per tick, 4 to 9 of them; tick labels
have ``2 - floor(log10(dtick))`` decimals without trailing zeros and a true minus sign.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .spec import MID_SHIFT, MINUS, as_array, font_of, jsround
from .text import font_file, font_metrics, measure, text_width

__all__ = [
    "Axis",
    "axis_defaults",
    "extremes",
    "auto_range",
    "axis_ticks",
    "place_axes",
    "line_position",
    "tick_labels",
    "axis_push",
    "axis_title",
]


def _fmt_tick(v: float, tickround: int) -> str:
    neg = v < 0
    v = abs(v)
    if v < 10 ** (-tickround) / 2:
        return "0"
    if tickround == 0:
        text = str(jsround(v))
    elif tickround < 0:
        step = 10 ** (-tickround)
        text = str(jsround(v / step) * step)
    else:
        text = f"{v:.{min(20, tickround)}f}".rstrip("0").rstrip(".")
    return MINUS + text if neg else text


def _round_up(val: float, options=(2, 5, 10)) -> float:
    for o in options:  # plotly's roundUp: the first option above the value
        if o > val:
            return o
    return options[-1]


@dataclass
class Axis:
    id: str                  # "x", "y2"
    spec: dict               # the merged input
    letter: str = "x"
    domain: tuple = (0.0, 1.0)
    anchor: str | None = None
    offset: float = 0.0      # px of the domain start (left or top)
    length: float = 1.0
    range: list = field(default_factory=lambda: [0.0, 1.0])
    autorange: Any = False
    ticks: list = field(default_factory=list)   # (value, text)
    dtick: float = 1.0
    visible: bool = True
    matched_by: list = field(default_factory=list)

    def get(self, key, default=None):
        v = self.spec.get(key, default)
        return default if v is None else v

    @property
    def m(self) -> float:
        return self.length / (self.range[1] - self.range[0])

    def to_px(self, v):
        v = np.asarray(v, dtype=float)
        if self.letter == "x":
            return self.offset + (v - self.range[0]) * self.m
        return self.offset + (self.range[1] - v) * self.m

    # resolved attributes (plotly.js defaults)
    def bool(self, key: str, default: bool) -> bool:
        v = self.spec.get(key)
        return default if v is None else bool(v)


def axis_defaults(ax: Axis, font: dict, *, outer_ticks: bool) -> None:
    """plotly.js's defaults for the attributes drawn (in ``ax.spec``, in place)."""
    s = ax.spec
    s.setdefault("visible", True)
    ax.visible = bool(s["visible"])
    ax.domain = tuple(float(v) for v in (s.get("domain") or (0.0, 1.0)))
    ax.anchor = s.get("anchor") or ("y" if ax.letter == "x" else "x")
    s.setdefault("side", "bottom" if ax.letter == "x" else "left")
    ticks = s.get("ticks")
    if ticks is None:
        ticks = "outside" if outer_ticks else ""
    s["ticks"] = ticks
    s.setdefault("ticklen", 5)
    s.setdefault("tickwidth", 1)
    s.setdefault("tickcolor", "#444")
    s.setdefault("showticklabels", True)
    s["tickfont"] = font_of(s.get("tickfont"), font)
    title = s.get("title") or {}
    if isinstance(title, str):
        title = {"text": title}
    title = dict(title)
    title["font"] = font_of(title.get("font"), {**font, "size": jsround(1.2 * font["size"])})
    s["title"] = title
    s.setdefault("showgrid", True)
    s.setdefault("gridcolor", "#eee")
    s.setdefault("gridwidth", 1)
    s.setdefault("zeroline", True)
    s.setdefault("zerolinecolor", "#444")
    s.setdefault("zerolinewidth", 1)
    s.setdefault("showline", False)
    s.setdefault("automargin", False)
    if s.get("range") is not None and s.get("autorange") in (None, False):
        ax.autorange = False
        ax.range = [float(v) for v in s["range"]]
    else:
        ax.autorange = "reversed" if s.get("autorange") == "reversed" else True
    if s.get("dtick") is not None and s.get("tickmode") in (None, "linear"):
        s["tickmode"] = "linear"
    s.setdefault("tickmode", "auto")
    s.setdefault("tick0", 0.0)


def extremes(trace: dict, letter: str) -> list[tuple[float, float, bool]]:
    """(value, pad px, wants the 5 % pad) points of a trace on its x or y axis (plotly.js
    ``findExtremes`` of scatter ``calc`` / heatmap ``calc``)."""
    kind = trace.get("type", "scatter")
    if kind == "heatmap":
        z = as_array(trace.get("z"), ndim=2)
        n = z.shape[1] if letter == "x" else z.shape[0]
        vals = as_array(trace.get(letter)) if trace.get(letter) is not None else None
        if vals is None or not len(vals):
            start = float(trace.get(f"{letter}0", 0.0))
            step = float(trace.get(f"d{letter}", 1.0))
            edges = start + step * (np.arange(n + 1) - 0.5)
        elif len(vals) == n + 1:
            edges = vals
        elif len(vals) == 1:
            edges = np.array([vals[0] - 0.5, vals[0] + 0.5])
        else:
            mids = (vals[1:] + vals[:-1]) / 2
            edges = np.concatenate([[1.5 * vals[0] - 0.5 * vals[1]], mids,
                                    [1.5 * vals[-1] - 0.5 * vals[-2]]])
        return [(float(edges.min()), 0.0, False), (float(edges.max()), 0.0, False)]
    x, y = as_array(trace.get("x")), as_array(trace.get("y"))
    n = min(len(x), len(y))
    data = (x if letter == "x" else y)[:n]
    mode = str(trace.get("mode", "lines+markers" if n < 20 else "lines"))
    markers = "markers" in mode
    fill = trace.get("fill") or "none"
    ppad = np.zeros(n)
    if markers:
        marker = trace.get("marker") or {}
        size = np.broadcast_to(as_array(marker.get("size", 6), ndim=0), (n,)) if n else []
        sizeref = 1.6 * float(marker.get("sizeref", 1) or 1)
        ppad = np.maximum(np.asarray(size, dtype=float) / sizeref, 3.0)
    padded = True
    if letter == "x":
        if fill in ("tonexty", "tozeroy") or not markers:
            padded, ppad = False, np.zeros(n)
    elif fill in ("tonextx", "tozerox"):
        padded = False
    ok = np.isfinite(data)
    return [(float(v), float(p), padded) for v, p in zip(data[ok], ppad[ok])]


def auto_range(points: list, length: float, reversed_: bool) -> list[float]:
    """plotly.js ``getAutoRange`` (rangemode normal) for points (value, pad px, extrapad)."""
    if not points:
        return [1.0, -1.0] if reversed_ else [-1.0, 1.0]
    extrappad = 0.05 * length
    pts = sorted(set(points))

    def pad(p):
        return p[1] + (extrappad if p[2] else 0.0)

    vals = [p[0] for p in pts]
    lo_all, hi_all = min(vals), max(vals)
    if lo_all == hi_all:
        out = [lo_all - 1, lo_all + 1]
    else:
        # candidates: for each value the largest pad (others are dominated)
        best_pad: dict[float, float] = {}
        for p in pts:
            best_pad[p[0]] = max(best_pad.get(p[0], 0.0), pad(p))
        cands = sorted(best_pad.items())
        mins = [c for i, c in enumerate(cands) if all(c[1] > o[1] for o in cands[:i])]
        maxs = [c for i, c in enumerate(cands)
                if all(c[1] > o[1] for o in cands[i + 1:])]
        min_span = length / 10
        mbest, best = 0.0, None
        for vmin, pmin in mins:
            for vmax, pmax in maxs:
                dv = vmax - vmin
                if dv <= 0:
                    continue
                dp = length - pmin - pmax
                if dp > min_span:
                    if dv / dp > mbest:
                        mbest, best = dv / dp, (vmin, pmin, vmax, pmax)
                elif dv / length > mbest:
                    mbest, best = dv / length, (vmin, 0.0, vmax, 0.0)
        vmin, pmin, vmax, pmax = best
        mbest = (vmax - vmin) / (length - pmin - pmax)
        out = [vmin - mbest * pmin, vmax + mbest * pmax]
    return out[::-1] if reversed_ else out


def axis_ticks(ax: Axis) -> None:
    """Tick values and texts (plotly.js ``prepTicks`` / ``calcTicks`` / ``tickText``)."""
    lo, hi = sorted(ax.range)
    if ax.get("tickmode") == "linear":
        dtick = float(ax.spec["dtick"])
        tick0 = float(ax.get("tick0", 0.0))
    else:
        nt = ax.get("nticks") or (min(max(ax.length / (40 if ax.letter == "y" else 80), 4), 9)
                                  + 1)
        rough = (hi - lo) / nt
        base = 10 ** math.floor(math.log10(rough))
        dtick = base * _round_up(rough / base)
        tick0 = 0.0
    ax.dtick = dtick
    slop = (hi - lo) * 1e-4
    first = math.ceil((lo - slop - tick0) / dtick)
    last = math.floor((hi + slop - tick0) / dtick)
    tickround = 2 - math.floor(math.log10(dtick) + 0.01)
    values = []
    for i in range(first, last + 1):
        v = tick0 + i * dtick
        r = tick0 + jsround((v - tick0) / dtick) * dtick
        values.append(r if abs(v - r) < abs(dtick) * 1e-6 else v)
    ax.ticks = [(v, _fmt_tick(v, tickround)) for v in values]


def place_axes(res) -> None:
    l, t, w, h = res.size
    for ax in res.axes.values():
        d0, d1 = ax.domain
        if ax.letter == "x":
            ax.offset, ax.length = l + d0 * w, (d1 - d0) * w
        else:
            ax.offset, ax.length = t + (1 - d1) * h, (d1 - d0) * h
    for ax in res.axes.values():  # scaleanchor with constrain="domain": the longer shrinks
        other = res.axes.get(ax.get("scaleanchor") or "")
        if other is None or ax.autorange or other.autorange:
            continue
        ratio = float(ax.get("scaleratio", 1.0))
        target = min(abs(ax.m), ratio * abs(other.m))
        for a, m in ((ax, target), (other, target / ratio)):
            new = m * abs(a.range[1] - a.range[0])
            a.offset += (a.length - new) / 2
            a.length = new


def line_position(res, ax: Axis) -> float:
    """Where the axis line sits (px): the anchor's edge, half a line width outside."""
    anchor = res.axes.get(ax.anchor)
    if ax.letter == "x":
        base = (anchor.offset + anchor.length) if anchor else res.size[1] + res.size[3]
        return base + 0.5
    base = anchor.offset if anchor else res.size[0]
    return base - 0.5


def tick_labels(res, ax: Axis) -> list[dict]:
    """The tick labels as drawn: text, anchor point (x, baseline y), anchor and box."""
    s = ax.spec
    if not (ax.visible and s["showticklabels"]):
        return []
    font = s["tickfont"]
    size = float(font["size"])
    path = font_file(font["family"])
    asc, desc = font_metrics(path, size)
    pos = line_position(res, ax)
    outside = s["ticks"] == "outside"
    standoff = (float(s["ticklen"]) if outside else 0.0) + (0.2 * size if outside else 0.0) + 0.5
    out = []
    for v, text in ax.ticks:
        p = float(ax.to_px(v))
        w = text_width(text, path, size)
        if ax.letter == "x":
            x, y, anchor = p, pos + standoff + size, "middle"
            box = (x - w / 2, y - asc, x + w / 2, y + desc)
        else:
            x, y, anchor = pos - standoff, p + MID_SHIFT * size, "end"
            box = (x - w, y - asc, x, y + desc)
        out.append({"text": text, "x": x, "y": y, "anchor": anchor, "box": box})
    return out


def axis_push(res, ax: Axis) -> dict | None:
    s = ax.spec
    if not (ax.visible and s.get("automargin")):
        return None
    labels = tick_labels(res, ax)
    ticklen = float(s["ticklen"]) if s["ticks"] == "outside" else 0.0
    anchor = res.axes.get(ax.anchor)
    pos = line_position(res, ax) - (0.5 if ax.letter == "x" else -0.5)
    push = {"x": 0.0, "y": 0.0, "l": 0.0, "r": 0.0, "t": 0.0, "b": 0.0}
    title = s["title"].get("text") or ""
    title_depth = float(s["title"]["font"]["size"]) if title else 0.0
    if labels:
        left = min(b["box"][0] for b in labels)
        right = max(b["box"][2] for b in labels)
        top = min(b["box"][1] for b in labels)
        bottom = max(b["box"][3] for b in labels)
    if ax.letter == "x":
        depth = max(bottom - pos if labels else 0.0, ticklen)
        push["b"] = depth + title_depth
        push["y"] = anchor.domain[0] if anchor else 0.0
        if labels:
            if right - (ax.offset + ax.length) > 0:
                push["xr"], push["r"] = 1.0, right - (ax.offset + ax.length)
            if ax.offset - left > 0:
                push["xl"], push["l"] = 0.0, ax.offset - left
    else:
        depth = max(pos - left if labels else 0.0, ticklen)
        push["l"] = depth + title_depth
        push["x"] = anchor.domain[0] if anchor else 0.0
        if labels:
            if bottom - (ax.offset + ax.length) > 0:
                push["yb"], push["b"] = 0.0, bottom - (ax.offset + ax.length)
            if ax.offset - top > 0:
                push["yt"], push["t"] = 1.0, ax.offset - top
    return push


def axis_title(res, ax: Axis) -> tuple[float, float, float, float]:
    """(x, y of the title's anchor (centre, baseline), and plotly's "avoid" shift x, y)."""
    s = ax.spec
    title = s["title"]
    fs = float(title["font"]["size"])
    o = 10 + 1.5 * fs
    if ax.letter == "x":
        o += fs * (1.5 if s["showticklabels"] else 0.5)
    else:
        o += fs * (0.5 if s["showticklabels"] else 0.0)
    anchor = res.axes.get(ax.anchor)
    if ax.letter == "x":
        pos = (anchor.offset + anchor.length) if anchor else res.size[1] + res.size[3]
        x, y = ax.offset + ax.length / 2, pos + o
    else:
        pos = anchor.offset if anchor else res.size[0]
        x, y = pos - o, ax.offset + ax.length / 2
    m = measure(title.get("text") or "", title["font"])
    if ax.letter == "x":
        box = [x - m.width / 2, y + m.top, x + m.width / 2, y + m.bottom]
        side, sign = "bottom", 1
    else:  # turned -90 degrees about (x, y): what is above the baseline points left
        box = [x + m.top, y - m.width / 2, x + m.bottom, y + m.width / 2]
        side, sign = "left", -1
    edge = {"left": 0.0, "bottom": res.height}[side]
    index = {"left": 0, "bottom": 3}[side]
    max_shift = sign * (edge - box[index])
    shift = 0.0
    if max_shift < 0:
        shift = max_shift
    else:
        pad = 2.0
        for lab in tick_labels(res, ax):
            b = lab["box"]
            if (b[0] - pad < box[2] and box[0] < b[2] + pad and b[1] - pad < box[3]
                    and box[1] < b[3] + pad):
                opposite = {"left": 2, "bottom": 1}[side]
                shift = max(shift, sign * (b[index] - box[opposite]) + pad)
        shift = min(max_shift, shift)
    # plotly translates the title by (-shift, 0) on the left, (0, shift) at the bottom
    dx, dy = (-shift, 0.0) if ax.letter == "y" else (0.0, shift)
    return x, y, dx, dy
