"""Where plotly.js puts the parts of a frame whose layout the figure fixes.

Nothing is solved: the plot area is the figure less its margins (no automargin), each axis
spans its domain over its fixed range (a ``scaleanchor`` pair with ``constrain="domain"``
shrinks the longer side about its centre, plotly.js's rule), and ticks are the figure's
``tickvals`` / ``ticktext``. Text is measured only for the legend's flow and annotation
boxes; the offsets are plotly.js's constants (``cartesian/axes.js``, ``legend/draw.js``,
``annotations/draw.js``, ``components/titles``).
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from .text import LINE_SPACING, markup, measure

AXIS_KEY = re.compile(r"^([xy])axis(\d*)$")
DEFAULT_FONT = {"family": '"Open Sans", verdana, arial, sans-serif', "size": 12, "color": "#444"}
MARGIN = {"l": 80, "r": 80, "t": 100, "b": 80}  # plotly.js's default margins
CAP_SHIFT, MID_SHIFT = 0.70, 0.35  # plotly.js: baselines of top- and middle-anchored text
# where an anchor sits across its box, from its left or top
_ACROSS = {"left": 0.0, "center": 0.5, "right": 1.0, "top": 0.0, "middle": 0.5, "bottom": 1.0}
_AXIS_DEFAULTS = {"ticklen": 5, "tickwidth": 1, "tickcolor": "#444", "showticklabels": True}


def jsround(v: float) -> int:
    """JavaScript's ``Math.round`` (halves up)."""
    return math.floor(v + 0.5)


def _over(under: dict, over: dict) -> dict:
    out = copy.deepcopy(under)
    for key, value in over.items():
        nested = isinstance(value, dict) and isinstance(out.get(key), dict)
        out[key] = _over(out[key], value) if nested else value
    return out


def merged_layout(fig_dict: dict) -> dict:
    """The layout over its template's (whose ``xaxis``/``yaxis`` are under every axis)."""
    layout = dict(fig_dict.get("layout") or {})
    template = layout.pop("template", None) or {}
    base = (template.get("layout") or {}) if isinstance(template, dict) else {}
    for key, axis in list(layout.items()):
        m = AXIS_KEY.match(key)
        if m and m.group(2) and f"{m.group(1)}axis" in base:
            layout[key] = _over(base[f"{m.group(1)}axis"], axis)
    return _over(base, layout)


def font_of(spec: dict | None, base: dict) -> dict:
    return {**base, **{k: v for k, v in (spec or {}).items() if v is not None}}


@dataclass
class Axis:
    id: str  # "x", "y2"
    spec: dict  # the merged layout's axis with the defaults of what is drawn
    offset: float  # px where its domain starts (left or top)
    length: float
    range: tuple

    def to_px(self, v):
        m = self.length / (self.range[1] - self.range[0])
        v = np.asarray(v, dtype=float)
        return self.offset + ((v - self.range[0]) if self.id[0] == "x" else (self.range[1] - v)) * m

    def ticks(self) -> list[tuple[float, str]]:
        """(value, text) of the ticks inside the range."""
        lo, hi = sorted(self.range)
        pad = (hi - lo) * 1e-9
        given = zip(self.spec.get("tickvals") or (), self.spec.get("ticktext") or ())
        return [(float(v), str(t)) for v, t in given if lo - pad <= v <= hi + pad]

    def edge(self, frame: Frame) -> float:
        """The plot area's edge the axis is drawn at: its anchor's bottom (x) or left (y)."""
        other = frame.axes.get(self.spec.get("anchor") or ("y" if self.id[0] == "x" else "x"))
        if self.id[0] == "x":
            return other.offset + other.length if other else frame.plot[1] + frame.plot[3]
        return other.offset if other else frame.plot[0]


@dataclass
class Frame:
    """A still's geometry: the plot area ``plot`` (l, t, w, h), its axes, subplots (x id,
    y id), traces and the legend's items and box."""

    layout: dict
    width: float
    height: float
    font: dict
    plot: tuple
    axes: dict
    subplots: list
    traces: list
    legend: dict | None = None

    def rect(self, key) -> tuple[float, float, float, float]:
        xa, ya = self.axes[key[0]], self.axes[key[1]]
        return (xa.offset, ya.offset, xa.offset + xa.length, ya.offset + ya.length)

    def px(self, ref, v: float, letter: str) -> float:
        """plotly's ``xref``/``yref``: "paper", "x2 domain" or an axis's data units."""
        ref = str(ref or "paper")
        if ref == "paper":
            l, t, w, h = self.plot
            return l + v * w if letter == "x" else t + (1 - v) * h
        ax = self.axes[ref.split()[0]]
        if ref.endswith(" domain"):
            return ax.offset + (v if letter == "x" else 1 - v) * ax.length
        return float(ax.to_px(v))


def trace_axes(trace: dict) -> tuple[str, str]:
    return str(trace.get("xaxis") or "x"), str(trace.get("yaxis") or "y")


def frame_layout(fig_dict: dict, width: float, height: float) -> Frame:
    """The geometry of a still at ``width`` x ``height`` px, as the figure fixes it
    (:func:`causalnav.export.raster.unsupported` says whether it does)."""
    layout = merged_layout(fig_dict)
    font = font_of(layout.get("font"), DEFAULT_FONT)
    margin = {**MARGIN, **(layout.get("margin") or {})}
    l, r, t, b = (jsround(float(margin[k])) for k in "lrtb")
    plot = (l, t, jsround(width) - l - r, jsround(height) - t - b)
    traces = list(fig_dict.get("data") or [])
    subplots = list(dict.fromkeys(trace_axes(tr) for tr in traces))
    axes: dict[str, Any] = {}
    for key in subplots:
        heatmap = any(tr["type"] == "heatmap" and trace_axes(tr) == key for tr in traces)
        for a in key:
            if a not in axes:
                axes[a] = _axis(a, layout.get(f"{a[0]}axis{a[1:]}") or {}, font, plot, heatmap)
    for ax in axes.values():  # scaleanchor, constrain="domain": the longer side shrinks
        other = axes.get(ax.spec.get("scaleanchor") or "")
        if other is not None:
            ratio = float(ax.spec.get("scaleratio", 1.0))
            per_unit = min(
                ax.length / abs(np.subtract(*ax.range)),
                ratio * other.length / abs(np.subtract(*other.range)),
            )
            for a, m in ((ax, per_unit), (other, per_unit / ratio)):
                new = m * abs(a.range[1] - a.range[0])
                a.offset, a.length = a.offset + (a.length - new) / 2, new
    frame = Frame(layout, float(width), float(height), font, plot, axes, subplots, traces)
    frame.legend = place_legend(frame)
    return frame


def _axis(a: str, raw: dict, font: dict, plot: tuple, heatmap: bool) -> Axis:
    """An axis with plotly.js's defaults for what is drawn (outside ticks on a heatmap's)."""
    spec = {**_AXIS_DEFAULTS, "ticks": "outside" if heatmap else "", **copy.deepcopy(raw)}
    spec["tickfont"] = font_of(spec.get("tickfont"), font)
    title = dict(spec.get("title") or {})
    title["font"] = font_of(title.get("font"), {**font, "size": jsround(1.2 * font["size"])})
    spec["title"] = title
    d0, d1 = (float(v) for v in spec.get("domain") or (0.0, 1.0))
    l, t, w, h = plot
    offset, length = (
        (l + d0 * w, (d1 - d0) * w) if a[0] == "x" else (t + (1 - d1) * h, (d1 - d0) * h)
    )
    return Axis(a, spec, offset, length, tuple(float(v) for v in spec["range"]))


def tick_labels(frame: Frame, ax: Axis) -> list[tuple[float, float, str, str]]:
    """(x, baseline y, text, anchor) of each tick label."""
    s = ax.spec
    if not s["showticklabels"]:
        return []
    size = float(s["tickfont"]["size"])
    gap = (float(s["ticklen"]) + 0.2 * size if s["ticks"] == "outside" else 0.0) + 1.0
    edge = ax.edge(frame)
    if ax.id[0] == "x":
        return [(float(ax.to_px(v)), edge + gap + size, t, "middle") for v, t in ax.ticks()]
    return [(edge - gap, float(ax.to_px(v)) + MID_SHIFT * size, t, "end") for v, t in ax.ticks()]


def axis_title(frame: Frame, ax: Axis) -> tuple[float, float]:
    """The anchor (centre, baseline) of an axis title; a y title turns -90 degrees about it."""
    fs, labels = float(ax.spec["title"]["font"]["size"]), ax.spec["showticklabels"]
    past_labels = (1.5 if labels else 0.5) if ax.id[0] == "x" else (0.5 if labels else 0.0)
    gap = 10 + 1.5 * fs + fs * past_labels
    if ax.id[0] == "x":
        return ax.offset + ax.length / 2, ax.edge(frame) + gap
    return ax.edge(frame) - gap, ax.offset + ax.length / 2


def title_anchor(frame: Frame, title: dict, size: float, n_lines: int) -> tuple:
    """(x, first baseline, anchor) of the figure's title (``x``, ``y`` and anchors given)."""
    yanchor = title["yanchor"]
    lift = _ACROSS[yanchor] * (n_lines - 1) * LINE_SPACING
    shift = {"top": CAP_SHIFT, "middle": MID_SHIFT, "bottom": 0.0}[yanchor] - lift
    base = (1 - float(title["y"])) * frame.height + size * shift
    anchor = {"left": "start", "center": "middle", "right": "end"}[title["xanchor"]]
    return float(title["x"]) * frame.width, base, anchor


def annotation_box(frame: Frame, ann: dict) -> tuple[tuple, float, float]:
    """(box (l, t, r, b), x of its text's centre, first baseline) of an annotation without
    an arrow: the text's box, 2 px of border and padding around, anchored as plotly.js does."""
    pad = 2.0  # plotly.js's default border and padding, 1 px each
    block = measure(ann.get("text") or "", font_of(ann.get("font"), frame.font))
    size = (jsround(block.width + 2 * pad), jsround(block.bottom - block.top + 2 * pad))
    centre = []
    for letter, extent in zip("xy", size):
        ref, v = ann.get(f"{letter}ref") or letter, float(ann.get(letter, 0.5))
        anchor = ann.get(f"{letter}anchor") or "auto"
        if anchor == "auto":  # by the position across the paper; centred at a data position
            on_paper = ref == "paper" or str(ref).endswith(" domain")
            frac = (v if letter == "x" else 1 - v) if on_paper else 0.5
            anchor = "left" if frac < 1 / 3 else "right" if frac > 2 / 3 else "center"
        shift = {"left": 0.5, "top": 0.5, "right": -0.5, "bottom": -0.5}.get(anchor, 0.0)
        centre.append(frame.px(ref, v, letter) + extent * shift)
    left, top = jsround(centre[0] - size[0] / 2), jsround(centre[1] - size[1] / 2)
    box = (left, top, left + size[0], top + size[1])
    return box, left + pad + block.width / 2, top + pad - block.top


def place_legend(frame: Frame) -> dict | None:
    """A horizontal legend of the shown scatter traces: one column per legend group (items
    40 px of symbol, then the text), columns 5 px apart, a new row (``tracegroupgap``
    below) where the next column would pass the plot width."""
    items, count = [], 0
    for tr in frame.traces:
        if tr["type"] != "scatter" or tr.get("showlegend") is False:
            continue
        count += 2 if tr.get("showlegend") is True else 1  # True: a legend even for one
        items.append(dict(tr, name=str(tr["name"])))
    show = frame.layout.get("showlegend")
    if show is False or (show is None and count <= 1):
        return None
    spec = frame.layout.get("legend") or {}
    font = font_of(spec.get("font"), frame.font)
    groups: dict = {}
    for k, it in enumerate(items):
        groups.setdefault(it.get("legendgroup") or f"\0{k}", []).append(it)
    w, gap = frame.plot[2], float(spec.get("tracegroupgap", 10))
    x0 = row_y = row_h = width = 0.0
    for members in groups.values():
        column = max(40 + measure(it["name"], font).width for it in members) + 5
        if x0 > 0 and x0 + column > w:
            x0, row_y, row_h = 0.0, row_y + row_h + gap, 0.0
        y = 0.0
        for it in members:
            height = max(float(font["size"]) * LINE_SPACING * len(markup(it["name"])), 16) + 3
            it["_x"], it["_y"] = x0, row_y + 5 + height / 2 + y
            y += height
        x0, row_h, width = x0 + column, max(row_h, y), max(width, x0 + column)
    width, height = math.ceil(width), math.ceil(row_y + row_h + 10)
    l, t, _, h = frame.plot
    xa, ya = _ACROSS[spec.get("xanchor") or "left"], _ACROSS[spec.get("yanchor") or "top"]
    x = l + w * float(spec.get("x", 0.0)) - xa * width
    y = t + h * (1 - float(spec.get("y", -0.1))) - ya * height
    return {
        "items": [it for m in groups.values() for it in m],
        "font": font,
        "x": x,
        "y": y,
        "width": width,
        "height": height,
        # else plotly.js widens the margins to keep the legend on the paper (autoexpand)
        "fits": 0 <= x <= frame.width - width and 0 <= y <= frame.height - height,
    }
