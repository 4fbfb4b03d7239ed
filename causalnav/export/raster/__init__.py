"""Figures drawn with Pillow, without a browser: PNGs of the explanation bundle's figures and
the frames of the top-down animation.

Rendering through kaleido costs a Chromium start (~2-5 s on two busy cores) plus ~0.3-1 s a
figure. This package draws the figures causalnav exports from the same figure dict the
browser gets, in three steps:

* :mod:`.layout` (with :mod:`.guides`) lays the figure out as plotly.js does: the template,
  plotly's defaults, autoranged axes with automatic ticks, legends and colorbars, and the
  margins that ``automargin``, colorbars and outside legends push;
* :mod:`.scene` turns that into drawing primitives in plotly.js's paint order;
* :mod:`.paint` paints them with Pillow (supersampled polygons and lines, crisp grid lines,
  fonts as Chromium picks them, transparency kept).

It covers the subset of plotly those figures use - scatter traces (lines, dashes,
``fill="toself"``, plotly's marker symbols with angles and ``-open`` variants), heatmaps on
uniform grids with ``texttemplate="%{text}"`` and colorbars, linear axes (fixed or
autoranged, ``matches``, ``scaleanchor`` with ``constrain="domain"``), horizontal legends,
annotations with or without arrows, rectangle shapes, PNG layout images, titles - and says
what it does not cover (:func:`unsupported`), so :mod:`causalnav.export` falls back to
kaleido for any other figure. The test suite compares its output with kaleido's for every
figure of the explanation bundle and for animation frames.
"""

from __future__ import annotations

import io
import math
from typing import Any, Callable

from .layout import resolve
from .spec import AXIS_KEY, as_array, merged_layout
from .paint import Canvas, rgba
from .text import font_file
from .shapes import MARKER_SYMBOLS
from .scene import (
    above_prims,
    annotation_prims,
    below_prims,
    figure_prims,
    ordered_traces,
    plot_rect,
    trace_prims,
)

__all__ = [
    "unsupported",
    "figure_image",
    "figure_png",
    "frame_renderer",
]

# --- what can be drawn ------------------------------------------------------------------------

_TAGS_OK = ("br", "b", "/b", "sup", "/sup", "sub", "/sub")


def _text_problem(text: Any) -> str | None:
    import re

    for tag in re.findall(r"<\s*([^\s>]+)[^>]*>", str(text or "")):
        if tag.lower().rstrip("/") not in _TAGS_OK and tag.lower() not in _TAGS_OK:
            return f"text markup <{tag}>"
    return None


def _font_problem(spec: dict | None, what: str) -> str | None:
    family = (spec or {}).get("family")
    if family is not None and font_file(family) is None:
        return f"{what}: no installed font for {family!r}"
    return None


def unsupported(fig_dict: dict, width: float | None = None,
                height: float | None = None) -> str | None:
    """Why this package cannot draw the figure faithfully, or None if it can.

    Parameters
    ----------
    fig_dict : dict
        A plotly figure as a dict (``fig.to_dict()``), frames included.
    width, height : float, optional
        The size it will be drawn at (default: its layout's, else 700 x 500).

    Returns
    -------
    str or None
        The first construct outside the supported subset (see the package docstring).
    """
    from PIL import features

    if not features.check("raqm"):
        return "Pillow without libraqm: text would be laid out unlike Chromium's"
    layout = merged_layout(fig_dict)
    margin = {"l": 80, "r": 80, "t": 100, "b": 80, **(layout.get("margin") or {})}
    w = width or layout.get("width") or 700
    h = height or layout.get("height") or 500
    if w - margin["l"] - margin["r"] < 64 or h - margin["t"] - margin["b"] < 64:
        return f"a {w:g} x {h:g} px figure leaves its plot area under 64 px between margins"
    font = {"family": '"Open Sans", verdana, arial, sans-serif', **(layout.get("font") or {})}
    if font_file(font["family"]) is None:
        return f"no installed font for {font['family']!r}"
    title = layout.get("title") or {}
    if isinstance(title, dict) and (title.get("subtitle") or {}).get("text"):
        return "title subtitles"
    for problem in (_font_problem(title.get("font") if isinstance(title, dict) else None,
                                  "title"), _text_problem(title.get("text") if isinstance(
                                      title, dict) else title)):
        if problem:
            return problem
    legend = layout.get("legend") or {}
    if legend.get("orientation") != "h" and layout.get("showlegend") is not False:
        from .guides import legend_items
        from .layout import Resolved

        probe = Resolved(layout=layout, width=w, height=h, font=font)
        probe.traces = [dict(t, type=t.get("type", "scatter"), visible=t.get("visible", True))
                        for t in fig_dict.get("data") or []]
        if legend_items(probe):
            return "legend: only a horizontal legend (orientation='h') or none"
    if (legend.get("title") or {}).get("text"):
        return "legend titles"
    frames = fig_dict.get("frames") or []
    axes = [k for k in layout if AXIS_KEY.match(k)]
    for key in axes:
        ax = layout[key]
        if ax.get("type") not in (None, "linear", "-"):
            return f"{key}: only linear axes"
        for attr in ("tickvals", "ticktext", "tickformat", "tickprefix", "ticksuffix",
                     "tickangle", "rangeslider", "overlaying", "categoryorder"):
            if ax.get(attr) not in (None, "", False) and not (attr == "tickangle"
                                                             and ax[attr] == "auto"):
                return f"{key}.{attr}"
        if ax.get("showline") or ax.get("mirror") or ax.get("side") not in (None, "bottom", "left"):
            return f"{key}: axis lines, mirrors and top/right sides are not drawn"
        if ax.get("ticks") == "inside" or ax.get("ticklabelposition") not in (None, "outside"):
            return f"{key}: inside ticks or tick labels"
        if ax.get("rangemode") not in (None, "normal"):
            return f"{key}.rangemode"
        if ax.get("scaleanchor") and (ax.get("constrain") != "domain" or ax.get("range") is None):
            return f"{key}: scaleanchor needs constrain='domain' and a fixed range"
        rng = ax.get("range")
        if rng is not None and max(abs(float(v)) for v in rng) >= 1e4:
            return f"{key}: tick labels of 10^4 and more (exponents) are not drawn"
        problem = _font_problem(ax.get("tickfont"), key) or _text_problem(
            (ax.get("title") or {}).get("text") if isinstance(ax.get("title"), dict) else
            ax.get("title"))
        if problem:
            return problem
        if frames:
            if ax.get("automargin") is not False:
                return f"{key}.automargin: must be False in an animation (margins from the layout)"
            if ax.get("range") is None or ax.get("autorange") not in (None, False):
                return f"{key}: an animation needs fixed axis ranges"
    base = list(fig_dict.get("data") or [])
    for frame in frames:
        if frame.get("layout"):
            return "frames that change the layout"
        for idx, tr in zip(frame.get("traces") or range(len(frame.get("data") or [])),
                           frame.get("data") or []):
            kind = tr.get("type", "scatter")
            if int(idx) >= len(base) or kind != base[int(idx)].get("type", "scatter"):
                return "frames that add traces or change their type"
            if set(tr) - {"type", "x", "y", "z", "marker"} or set(
                    tr.get("marker") or {}) - {"angle", "size"}:
                return "frames that change more than positions, values and marker angles"
    for tr in base:
        problem = _trace_problem(tr)
        if problem:
            return problem
    for shape in layout.get("shapes") or []:
        if shape.get("type", "rect") != "rect":
            return f"shape type {shape.get('type')!r}"
    for img in layout.get("images") or []:
        if not str(img.get("source", "")).startswith("data:image/png;base64,") \
                or img.get("sizing", "contain") != "stretch" \
                or img.get("layer", "above") != "below" \
                or (img.get("xanchor", "left"), img.get("yanchor", "top")) != ("left", "top") \
                or not str(img.get("xref", "")).startswith("x") \
                or not str(img.get("yref", "")).startswith("y") \
                or str(img.get("xref", "")).endswith("domain"):
            return "layout images: only PNG data URIs stretched below the traces in data units"
    for ann in layout.get("annotations") or []:
        if ann.get("textangle") or ann.get("width") or ann.get("height"):
            return "annotations with an angle or a fixed size"
        if ann.get("showarrow", True) and (int(ann.get("arrowhead", 1)) > 3 or ann.get(
                "arrowside", "end") != "end"):
            return "annotation arrowheads other than 0-3 at the end"
        if ann.get("align", "center") != "center":
            return "annotations aligned left or right"
        problem = _text_problem(ann.get("text")) or _font_problem(ann.get("font"), "annotation")
        if problem:
            return problem
    return None


def _trace_problem(tr: dict) -> str | None:
    kind = tr.get("type", "scatter")
    if kind not in ("scatter", "heatmap"):
        return f"trace type {kind!r}"
    if tr.get("error_x") or tr.get("error_y"):
        return "error bars"
    if kind == "heatmap":
        if tr.get("zsmooth") not in (None, False) or tr.get("xgap") or tr.get("ygap"):
            return "heatmap: zsmooth or gaps"
        if tr.get("connectgaps") or tr.get("coloraxis") or tr.get("transpose"):
            return "heatmap: connectgaps, coloraxis or transpose"
        if not isinstance(tr.get("colorscale"), (list, tuple)):
            return "heatmap: needs an explicit colorscale"
        if tr.get("texttemplate") not in (None, "", "%{text}"):
            return f"heatmap texttemplate {tr.get('texttemplate')!r}"
        for letter in ("x", "y"):
            vals = tr.get(letter)
            if vals is not None and len(as_array(vals)) > 2:
                d = [b - a for a, b in zip(as_array(vals)[:-1], as_array(vals)[1:])]
                if max(d) - min(d) > abs(sum(d) / len(d)) / 100:
                    return "heatmap on a non-uniform grid"
        cb = tr.get("colorbar") or {}
        if cb and (set(cb) - {"title", "thickness", "len", "x", "y", "tickfont", "outlinewidth",
                              "outlinecolor", "xpad", "ypad", "dtick", "tick0", "nticks"}
                   or ((cb.get("title") or {}).get("side") not in (None, "top")
                       if isinstance(cb.get("title"), dict) else False)):
            return "colorbar options beyond title, size and position"
        return None
    mode = str(tr.get("mode", "lines"))
    if "text" in mode or tr.get("fill") not in (None, "none", "toself"):
        return f"scatter mode {tr.get('mode')!r} / fill {tr.get('fill')!r}"
    if (tr.get("line") or {}).get("shape", "linear") != "linear":
        return "scatter line shapes other than linear"
    dash = (tr.get("line") or {}).get("dash", "solid")
    if dash not in (None, "solid", "dot", "dash", "longdash"):
        return f"line dash {dash!r}"
    marker = tr.get("marker") or {}
    symbol = marker.get("symbol", "circle")
    base = symbol[:-5] if isinstance(symbol, str) and symbol.endswith("-open") else symbol
    if not isinstance(symbol, str) or base not in MARKER_SYMBOLS:
        return f"marker symbol {symbol!r}"
    color = marker.get("color")
    if isinstance(color, (list, tuple)) and any(not isinstance(c, str) for c in color):
        return "marker colours from a colorscale"
    if isinstance(color, dict) or marker.get("colorscale") or marker.get("showscale"):
        return "marker colours from a colorscale"
    for letter in ("x", "y"):
        vals = tr.get(letter)
        if isinstance(vals, (list, tuple)) and any(isinstance(v, str) for v in vals):
            return f"scatter {letter}: category or date values"
    return None


# --- drawing ----------------------------------------------------------------------------------

def _size_of(fig_dict: dict, width, height) -> tuple[int, int]:
    layout = merged_layout(fig_dict)
    return int(width or layout.get("width") or 700), int(height or layout.get("height") or 500)


def figure_image(fig_dict: dict, *, width: int | None = None, height: int | None = None,
                 scale: float = 1.0):
    """A still figure drawn with Pillow: an RGBA ``PIL.Image`` of ``round(width * scale)`` x
    ``round(height * scale)`` px, transparent where the figure's paper is.

    Call :func:`unsupported` first: figures outside the subset are drawn wrongly.
    """
    w, h = _size_of(fig_dict, width, height)
    res = resolve(fig_dict, w, h)
    transparent = rgba(res.layout.get("paper_bgcolor", "#fff"))[3] < 255
    canvas = Canvas(w, h, scale, transparent=transparent)
    canvas.paint(figure_prims(res, scale))
    return canvas.rgba()


def figure_png(fig_dict: dict, *, width: int | None = None, height: int | None = None,
               scale: float = 1.0, compress_level: int = 6) -> bytes:
    """:func:`figure_image` as PNG bytes (deterministic: no timestamps, no metadata)."""
    buf = io.BytesIO()
    figure_image(fig_dict, width=width, height=height, scale=scale).save(
        buf, format="PNG", compress_level=compress_level)
    return buf.getvalue()


def frame_renderer(fig_dict: dict, states: list[dict], *, width: int, height: int,
                   scale: float = 1.0) -> Callable[[int], Any]:
    """A function drawing still ``k`` of ``states`` as an RGB ``PIL.Image``.

    Parameters
    ----------
    fig_dict : dict
        The animated figure (``fig.to_dict()``, with ``frames``): which traces its frames
        update decides what is drawn once (the world view's map) and what every frame.
    states : list of dict
        The still figures, from :func:`causalnav.export.animation_frames`.
    width, height : int
        Frame size in layout pixels.
    scale : float, default 1.0
        Pixel multiplier.

    Returns
    -------
    callable
        ``render(k) -> PIL.Image.Image`` (RGB, ``round(width * scale)`` x
        ``round(height * scale)``, transparency flattened onto white, as GIF/MP4 need).
        Each is the still as kaleido draws it, except the legend, which keeps the first
        still's symbols (as plotly.js does while an animation plays). Call
        :func:`unsupported` first: figures outside the subset are drawn wrongly.
    """
    res = resolve(states[0], width, height)
    updated: set[int] = set()
    for frame in fig_dict.get("frames") or []:
        idx = frame.get("traces")
        updated.update(range(len(frame.get("data") or [])) if idx is None else map(int, idx))
    order = ordered_traces(res)
    static, dynamic = {}, {}
    for key, idxs in order.items():
        cut = next((n for n, i in enumerate(idxs) if i in updated), len(idxs))
        static[key], dynamic[key] = idxs[:cut], idxs[cut:]
    n_traces = len(states[0]["data"])
    shared = [a for a in (res.layout.get("annotations") or [])
              if all(a in (s["layout"].get("annotations") or []) for s in states)]

    base = Canvas(width, height, scale, transparent=False).paint(below_prims(res, static))
    # the legend as in the first still, as plotly.js keeps it while an animation plays
    over = Canvas(width, height, scale, transparent=True).paint(
        above_prims(res, scale, annotations=shared)).rgba()
    background = base.rgb().copy()
    background.paste(over.convert("RGB"), (0, 0), over.getchannel("A"))
    # per frame only the plot areas of moving traces are painted again: each from the
    # picture under the traces, with what lies above pasted back over it
    regions = {}
    for key, idxs in dynamic.items():
        if idxs:
            x0, y0, x1, y1 = plot_rect(res, key)
            box = (max(0, int(x0 * scale)), max(0, int(y0 * scale)),
                   min(background.width, int(math.ceil(x1 * scale))),
                   min(background.height, int(math.ceil(y1 * scale))))
            layer = over.crop(box)
            regions[key] = (box, base.rgb().crop(box), layer.convert("RGB"),
                            layer.getchannel("A"))

    def render(k: int):
        state = states[k]
        data = state["data"]
        if len(data) != n_traces:
            raise ValueError("every still must have the same traces")
        im = background.copy()
        for key, (box, under, above, alpha) in regions.items():
            canvas = Canvas(0, 0, scale, images=[under.copy()], origin=box[:2])
            canvas.paint([p for i in dynamic[key] for p in trace_prims(res, i, data[i])])
            region = canvas.rgb()
            region.paste(above, (0, 0), alpha)
            im.paste(region, box[:2])
        extra = [p for ann in state["layout"].get("annotations") or [] if ann not in shared
                 for p in annotation_prims(res, ann)]
        if extra:
            Canvas(0, 0, scale, images=[im]).paint(extra)
        return im

    return render
