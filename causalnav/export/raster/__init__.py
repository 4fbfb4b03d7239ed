"""Animation frames painted with Pillow, without a browser: the GIF and MP4 frames of
:func:`causalnav.figures.topdown_animation`.

Chromium (kaleido) lays out and rasterises every frame (~0.15-0.3 s each on two cores);
this package paints them from the same figure dict the browser gets, in milliseconds, for
an animation whose layout the figure fixes: margins instead of ``automargin``, fixed axis
ranges, ticks given as ``tickvals`` / ``ticktext``, a horizontal legend outside the plot
area. :mod:`.layout` says where plotly.js puts each part of such a frame (nothing is
solved), :mod:`.scene` paints a still in plotly.js's order onto a :class:`.paint.Canvas`,
:mod:`.text` measures and draws text with Pillow's FreeType. :func:`unsupported` says why a
figure is outside that subset; :mod:`causalnav.export.animation` then has kaleido render
its frames. Static figures (PNG, SVG, PDF) always come from kaleido.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from numbers import Real
from typing import Any

import numpy as np

from .layout import AXIS_KEY, MARGIN, frame_layout, merged_layout, trace_axes
from .paint import Canvas
from .scene import (
    MARKER_SYMBOLS,
    as_array,
    paint_annotation,
    paint_order,
    paint_over,
    paint_trace,
    paint_under,
)
from .text import TAGS, font_file

__all__ = ["frame_renderer", "unsupported"]


# What the painter reads, part by part: a key maps to None (any value), the values painted
# (a tuple), a type or a pattern the value must have, or the schema of its own parts ([schema]:
# a list of them). Anything else is not painted: the animation goes to kaleido.
def _any(names: str, **rest) -> dict:
    return {**dict.fromkeys(names.split()), **rest}


_FONT = _any("family size color")
_XY = {"xanchor": ("left", "center", "right"), "yanchor": ("top", "middle", "bottom")}
_AXIS = _any(
    "anchor domain range scaleanchor scaleratio tickvals ticktext ticklen tickwidth "
    "tickcolor showticklabels gridcolor zerolinecolor linecolor",
    automargin=(False,),
    showgrid=(False,),
    zeroline=(False,),
    constrain=("domain",),
    tickmode=("array",),
    ticks=("", "outside"),
    type=("linear", "-"),
    tickfont=_FONT,
    title=_any("text", font=_FONT),
)
_LEGEND = _any(
    "x y tracegroupgap",
    orientation=("h",),
    font=_FONT,
    **_XY,
    bgcolor=("rgba(0, 0, 0, 0)", "rgba(0,0,0,0)"),
)
_ANNOTATION = _any(
    "text x y xref yref xshift yshift bgcolor name visible",
    showarrow=(False,),
    font=_FONT,
    xanchor=("auto", *_XY["xanchor"]),
    yanchor=("auto", *_XY["yanchor"]),
)
_SHAPE = _any(
    "x0 x1 y0 y1 xref yref fillcolor opacity name",
    type=("rect",),
    layer=("below",),
    line={"width": (0,)},
)
_IMAGE = _any(
    "x y sizex sizey name",
    source=re.compile(r"data:image/png;base64,"),
    sizing=("stretch",),
    layer=("below",),
    xanchor=("left",),
    yanchor=("top",),
    xref=re.compile(r"x\d*$"),
    yref=re.compile(r"y\d*$"),
)
_LAYOUT = _any(  # (updatemenus, sliders, hover and colorscale defaults: not in a still)
    "width height paper_bgcolor plot_bgcolor colorway showlegend updatemenus sliders "
    "hovermode hoverlabel colorscale",
    margin=_any("l r t b"),
    font=_FONT,
    title=_any("text x y", font=_FONT, **_XY),
    legend=_LEGEND,
    annotations=[_ANNOTATION],
    shapes=[_SHAPE],
    images=[_IMAGE],
)
_TRACE = "type name meta uid hoverinfo showlegend legendgroup xaxis yaxis x y opacity"
_TRACES = {
    "scatter": _any(
        _TRACE,
        visible=(True, False),
        mode=("lines", "markers", "lines+markers"),
        fill=("none", "toself"),
        fillcolor=None,
        line=_any("color width", dash=("solid", "dot", "dash", "longdash")),
        marker=_any("size angle", symbol=MARKER_SYMBOLS, color=str, line=_any("color width")),
    ),
    "heatmap": _any(
        _TRACE + " z zmin zmax", visible=(True, False), colorscale=list, showscale=(False,)
    ),
}
_FRAME = _any("name traces group", data=[_any("type x y z", marker=_any("angle"))])


def _outside(schema, value, path: str) -> str | None:
    """The first part of ``value`` that ``schema`` does not cover, or None."""
    if isinstance(schema, dict) and isinstance(value, dict):
        for k, v in value.items():
            if k not in schema:
                return f"{path}.{k}"
            if problem := _outside(schema[k], v, f"{path}.{k}"):
                return problem
        return None
    if isinstance(schema, list):
        for i, v in enumerate(value or []):
            if problem := _outside(schema[0], v, f"{path}[{i}]"):
                return problem
        return None
    if schema is None:
        return None
    if isinstance(schema, type):
        ok = isinstance(value, schema)
    elif isinstance(schema, re.Pattern):
        ok = bool(schema.match(str(value)))
    else:  # the values painted (a dict schema here: a value that is not a dict)
        ok = not isinstance(schema, dict) and value in schema
    return None if ok else f"{path}={value!r}"[:120]


def _text_problem(node, path: str) -> str | None:
    """The first text with markup other than ``<br>``/``<sup>``, or font not installed."""
    if isinstance(node, (dict, list)):
        for k, v in node.items() if isinstance(node, dict) else enumerate(node):
            if problem := _text_problem(v, f"{path}.{k}"):
                return problem
        return None
    key = path.rsplit(".", 1)[-1]
    if key == "family" and font_file(node) is None:
        return f"{path}: no installed font for {node!r}"
    return _markup_problem(node, path) if key == "text" else None


def _markup_problem(text, path: str) -> str | None:
    """The first markup tag in ``text`` other than ``<br>``/``<sup>``, or None."""
    tags = re.findall(r"<\s*(/?[^\s>/]+)[^>]*>", str(text))
    return next((f"{path}: text markup <{t}>" for t in tags if t.lower() not in TAGS), None)


def unsupported(
    fig_dict: dict, width: float | None = None, height: float | None = None
) -> str | None:
    """Why the frames of this animation cannot be painted here, or None if they can.

    Parameters
    ----------
    fig_dict : dict
        A plotly figure as a dict (``fig.to_dict()``), frames included.
    width, height : float, optional
        The frame size (default: the figure's layout's, else 700 x 500).

    Returns
    -------
    str or None
        The first part of the figure outside what the package paints (its docstring).
    """
    layout = merged_layout(fig_dict)
    w, h = width or layout.get("width") or 700, height or layout.get("height") or 500
    margin = {**MARGIN, **(layout.get("margin") or {})}
    if min(w - margin["l"] - margin["r"], h - margin["t"] - margin["b"]) < 64:
        return f"a {w:g} x {h:g} px frame leaves its plot area under 64 px between margins"
    for i, tr in enumerate(fig_dict.get("data") or []):
        kind = tr.get("type", "scatter")
        if kind not in _TRACES:
            return f"trace type {kind!r}"
        if problem := _outside(_TRACES[kind], tr, f"data[{i}]") or _trace_problem(tr, i):
            return problem
    axes = {k: _AXIS for k in layout if AXIS_KEY.match(k)}
    template = (fig_dict.get("layout") or {}).get("template") or {}
    title = layout.get("title") or {}
    return (
        _outside([_FRAME], fig_dict.get("frames"), "frames")
        or _outside(_LAYOUT | axes, layout, "layout")
        or ("layout.template.data: trace defaults" if template.get("data") else None)
        or (
            "layout.title: needs x, y, xanchor and yanchor"
            if title.get("text")
            and any(title.get(k) in (None, "auto") for k in ("x", "y", "xanchor", "yanchor"))
            else None
        )
        or _text_problem(layout, "layout")
        or _layout_problem(fig_dict, layout, w, h)
    )


def _trace_problem(tr: dict, i: int) -> str | None:
    """What the schema cannot say of a trace: a mode and marker symbol given, no markup in its
    name, a heatmap's grid."""
    if tr.get("type", "scatter") == "scatter" and "mode" not in tr:
        return f"data[{i}].mode: must be given"
    if tr.get("name") is not None and (problem := _markup_problem(tr["name"], f"data[{i}].name")):
        return problem  # (a legend item's text)
    symbol = (tr.get("marker") or {}).get("symbol")  # (the schema has checked marker)
    if "markers" in str(tr.get("mode")) and symbol not in MARKER_SYMBOLS:
        return f"data[{i}].marker.symbol: one of {', '.join(MARKER_SYMBOLS)} must be given"
    for letter in ("x", "y") if tr.get("type") == "heatmap" else ():
        d = np.diff(as_array(tr.get(letter)))
        if not len(d) or d.min() <= 0 or d.max() - d.min() > d.mean() / 100:
            return f"data[{i}]: a heatmap needs {letter} on an increasing, uniform grid"
    return None


def _layout_problem(fig_dict: dict, layout: dict, width: float, height: float) -> str | None:
    """What the schema cannot say of the rest: frames keep each trace's type, the traces' axes
    have fixed ranges and ticks, a legend lies above or below the plot area, grouped."""
    data = fig_dict.get("data") or []
    types = [tr.get("type", "scatter") for tr in data]
    for f in fig_dict.get("frames") or []:
        changes = f.get("data") or []
        for idx, tr in zip(f.get("traces") or range(len(changes)), changes):
            if int(idx) >= len(types) or tr.get("type", "scatter") != types[int(idx)]:
                return "frames that add traces or change their type"
    for a in sorted({a for tr in data for a in trace_axes(tr)}):
        key = f"{a[0]}axis{a[1:]}"  # "y2" -> "yaxis2"
        ax = layout.get(key) or {}
        rng = ax.get("range")
        if not (
            isinstance(rng, (list, tuple))
            and len(rng) == 2
            and all(isinstance(v, Real) and not isinstance(v, bool) for v in rng)
            and rng[0] < rng[1]
        ):  # (plotly's partial autorange has a None end, a date axis strings)
            return f"{key}: needs a fixed, increasing range"
        if ax.get("showgrid") is not False or ax.get("zeroline") is not False:
            return f"{key}: grid and zero lines (showgrid and zeroline must be False)"
        if ax.get("scaleanchor") and ax.get("constrain") != "domain":
            return f"{key}.scaleanchor: needs constrain='domain'"
        if (ax.get("showticklabels") is not False or ax.get("ticks") == "outside") and (
            ax.get("tickvals") is None or len(ax["tickvals"]) != len(ax.get("ticktext") or [])
        ):
            return f"{key}: ticks must be given as tickvals and ticktext"
    frame = frame_layout(fig_dict, width, height)
    # the painter's defaults: an annotation's or shape's refs "x"/"y"; an image's are given
    for part, default in (("annotations", "{}"), ("shapes", "{}"), ("images", None)):
        for n, item in enumerate(layout.get(part) or []):
            for letter in "xy":
                ref = item.get(f"{letter}ref") or (default and default.format(letter))
                if ref != "paper" and str(ref).removesuffix(" domain") not in frame.axes:
                    return f"layout.{part}[{n}].{letter}ref={ref!r}: no such axis drawn"
    for key in fig_dict.get("layout") or {}:  # the figure's own axes (not its template's)
        m = AXIS_KEY.match(key)
        if m and f"{m.group(1)}{m.group(2)}" not in frame.axes:
            return f"layout.{key}: no visible trace on it (plotly.js still draws its ticks)"
    legend = frame.legend
    if legend and (layout.get("legend") or {}).get("orientation") != "h":
        return "legend: only horizontal (legend.orientation='h'; plotly's default is vertical)"
    if legend and 0 <= float((layout.get("legend") or {}).get("y", -0.1)) <= 1:
        return "legend: only above or below the plot area (y > 1 or y < 0)"
    if legend and not all(it.get("legendgroup") for it in legend["items"]):
        return "legend: every item in a legendgroup (painted as plotly.js's grouped legend)"
    return None


def frame_renderer(
    fig_dict: dict, states: list[dict], *, width: int, height: int, scale: float = 1.0
) -> Callable[[int], Any]:
    """A function painting still ``k`` of ``states`` as an RGB ``PIL.Image``.

    Parameters
    ----------
    fig_dict : dict
        The animated figure (``fig.to_dict()``, with ``frames``): the traces its frames do
        not update are painted once, under the others.
    states : list of dict
        The stills, from :func:`causalnav.export.animation_frames`.
    width, height : int
        Frame size in layout pixels.
    scale : float, default 1.0
        Pixel multiplier.

    Returns
    -------
    callable
        ``render(k) -> PIL.Image.Image``, RGB, ``round(width * scale)`` x
        ``round(height * scale)``, a transparent paper on white (as GIF and MP4 need). The
        legend keeps the first still's symbols, as plotly.js keeps its legend while an
        animation plays. Call :func:`unsupported` first: other figures are painted wrongly.
    """
    from PIL import Image

    frame = frame_layout(states[0], width, height)
    updated: set[int] = set()
    for f in fig_dict.get("frames") or []:
        idx = f.get("traces")
        updated.update(range(len(f.get("data") or [])) if idx is None else map(int, idx))
    base = Canvas(Image.new("RGB", (round(width * scale), round(height * scale))), scale)
    paint_under(base, frame)
    moving = []  # (pixel box of a plot area, what lies under its traces, the traces painted
    for key, idxs in paint_order(frame).items():  # per frame: from the first updated on)
        cut = next((n for n, i in enumerate(idxs) if i in updated), len(idxs))
        for i in idxs[:cut]:
            paint_trace(base, frame, i, frame.traces[i])
        if idxs[cut:]:
            box = base.visible(base.pixels(frame.rect(key), snap=False))
            moving.append((box, base.image.crop(box), idxs[cut:]))
    paint_over(base, frame)  # the annotations: every frame, over the traces
    n_traces = len(states[0]["data"])

    def render(k: int):
        data = states[k]["data"]
        if len(data) != n_traces:
            raise ValueError("every still must have the same traces")
        canvas = Canvas(base.image.copy(), scale)
        for box, under, idxs in moving:
            canvas.image.paste(under, box[:2])
            for i in idxs:
                paint_trace(canvas, frame, i, data[i])
        for ann in states[k]["layout"].get("annotations") or []:
            paint_annotation(canvas, frame, ann)
        return canvas.image

    return render
