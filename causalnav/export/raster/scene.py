"""A resolved figure as drawing primitives, in plotly.js's paint order.

Per subplot: its background, grid lines, zero lines, the traces (heatmaps under scatters, each
clipped to the plot area: fills, lines, markers, heatmap cells and their text), then the
axis ticks and tick labels; above all subplots the shapes and images of the upper layer,
the legend, colorbars, the title, axis titles and annotations (arrows and boxes). Every
number comes from :mod:`.layout` / :mod:`.guides`; this module only says what to paint.
"""

from __future__ import annotations

import math

import numpy as np

from .guides import colorbar_prims, colorscale_rgba, legend_prims
from .axes import line_position, tick_labels
from .layout import Resolved
from .spec import CAP_SHIFT, MID_SHIFT, as_array, font_of, jsround
from .paint import (Ellipse, Group, Line, Poly, Raster, Rect, Text, dash_pattern,  # noqa: F401
                    marker_prims, rgba)
from .shapes import ARROWHEADS
from .text import LINE_SPACING, font_file, markup, measure, text_prims

__all__ = [
    "plot_rect",
    "prims_box",
    "trace_prims",
    "below_prims",
    "above_prims",
    "annotation_prims",
    "figure_prims",
]


_DEFAULT_COLORWAY = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                     "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"]
def plot_rect(res: Resolved, key) -> tuple:
    xa, ya = res.axes[key[0]], res.axes[key[1]]
    return (xa.offset, ya.offset, xa.offset + xa.length, ya.offset + ya.length)


def _trace_color(res: Resolved, index: int) -> str:
    way = res.layout.get("colorway") or _DEFAULT_COLORWAY
    return way[index % len(way)]


def trace_prims(res: Resolved, index: int, trace: dict) -> list:
    """The primitives of one trace (visible ones only), clipped to its plot area."""
    if trace.get("visible", True) is not True:
        return []
    key = (str(trace.get("xaxis") or "x"), str(trace.get("yaxis") or "y"))
    xa, ya = res.axes[key[0]], res.axes[key[1]]
    clip = plot_rect(res, key)
    if trace.get("type", "scatter") == "heatmap":
        prims = _heatmap(res, trace, xa, ya, clip)
    else:
        prims = _scatter(res, index, trace, xa, ya, clip)
    opacity = float(trace.get("opacity", 1.0))
    if opacity < 1.0 and prims and trace.get("type", "scatter") != "heatmap":
        return [Group(prims, opacity, prims_box(prims), clip=clip)]
    return prims


def prims_box(prims) -> tuple:
    """A layout-px box around primitives (strokes included)."""
    x0 = y0 = math.inf
    x1 = y1 = -math.inf
    for p in prims:
        if isinstance(p, Ellipse):
            pad = p.width / 2
            bx = (p.cx - p.rx - pad, p.cy - p.ry - pad, p.cx + p.rx + pad, p.cy + p.ry + pad)
        elif isinstance(p, Poly):
            pts = np.asarray(p.points, dtype=float)
            pts = pts[np.isfinite(pts).all(axis=1)]
            if not len(pts):
                continue
            pad = p.width / 2
            bx = (pts[:, 0].min() - pad, pts[:, 1].min() - pad, pts[:, 0].max() + pad,
                  pts[:, 1].max() + pad)
        else:
            bx = (p.x0, p.y0, p.x1, p.y1) if hasattr(p, "x1") else (-math.inf,) * 2 + (
                math.inf,) * 2
        x0, y0, x1, y1 = min(x0, bx[0]), min(y0, bx[1]), max(x1, bx[2]), max(y1, bx[3])
    return (x0, y0, x1, y1)


def _scatter(res, index, trace, xa, ya, clip) -> list:
    x, y = as_array(trace.get("x")), as_array(trace.get("y"))
    n = min(len(x), len(y))
    if not n:
        return []
    px, py = xa.to_px(x[:n]), ya.to_px(y[:n])
    pts = np.column_stack([px, py])
    mode = str(trace.get("mode", "lines+markers" if n < 20 else "lines"))
    line = trace.get("line") or {}
    color = line.get("color") or _trace_color(res, index)
    prims = []
    if trace.get("fill") == "toself":
        fill = trace.get("fillcolor") or rgba_string(rgba(color, 0.5))
        ok = np.isfinite(pts).all(axis=1)
        if ok.sum() > 2:
            prims.append(Poly(pts[ok], closed=True, fill=rgba(fill), clip=clip))
    width = float(line.get("width", 2))
    if "lines" in mode and width > 0:
        prims.append(Poly(pts, closed=False, stroke=rgba(color), width=width,
                          dash=dash_pattern(line.get("dash"), width), clip=clip))
    if "markers" in mode:
        marker = trace.get("marker") or {}
        size = np.broadcast_to(as_array(marker.get("size", 6), ndim=0), (n,))
        angle = np.broadcast_to(as_array(marker.get("angle", 0.0), ndim=0), (n,))
        mcolor = marker.get("color", color)
        colors = mcolor if isinstance(mcolor, (list, tuple)) else [mcolor] * n
        symbol = str(marker.get("symbol", "circle"))
        for i in range(n):
            if np.isfinite(px[i]) and np.isfinite(py[i]):
                prims += marker_prims(symbol, round(px[i], 2), round(py[i], 2),
                                      float(size[i]), float(angle[i]), colors[i], marker,
                                      clip=clip)
    return prims


def rgba_string(c) -> str:
    return f"rgba({c[0]}, {c[1]}, {c[2]}, {c[3] / 255:.6g})"


def _edges(trace: dict, letter: str, n: int) -> np.ndarray:
    vals = as_array(trace.get(letter)) if trace.get(letter) is not None else None
    if vals is None or not len(vals):
        start, step = float(trace.get(f"{letter}0", 0.0)), float(trace.get(f"d{letter}", 1.0))
        return start + step * (np.arange(n + 1) - 0.5)
    if len(vals) == n + 1:
        return vals
    if len(vals) == 1:
        return np.array([vals[0] - 0.5, vals[0] + 0.5])
    mids = (vals[1:] + vals[:-1]) / 2
    return np.concatenate([[1.5 * vals[0] - 0.5 * vals[1]], mids,
                           [1.5 * vals[-1] - 0.5 * vals[-2]]])


def _heatmap(res, trace, xa, ya, clip) -> list:
    z = as_array(trace.get("z"), ndim=2)
    ny, nx = z.shape
    xe, ye = _edges(trace, "x", nx), _edges(trace, "y", ny)
    zmin = float(trace["zmin"]) if trace.get("zmin") is not None else float(np.nanmin(z))
    zmax = float(trace["zmax"]) if trace.get("zmax") is not None else float(np.nanmax(z))
    frac = (z - zmin) / ((zmax - zmin) or 1.0)
    scale = trace.get("colorscale")
    if trace.get("reversescale"):
        scale = [[1 - float(v), c] for v, c in reversed(scale)]
    cells = colorscale_rgba(scale, np.where(np.isfinite(z), frac, np.nan))
    # plot-area px of the brick edges (plotly.js: c2p relative to the axis, then rounded)
    x0, x1 = float(xa.to_px(xe[0])), float(xa.to_px(xe[-1]))
    y0, y1 = float(ya.to_px(ye[0])), float(ya.to_px(ye[-1]))
    if x1 < x0:
        cells, (x0, x1) = cells[:, ::-1], (x1, x0)
    if y1 < y0:
        cells, (y0, y1) = cells[::-1], (y1, y0)
    opacity = float(trace.get("opacity", 1.0))
    if opacity < 1:
        cells = cells.copy()
        cells[..., 3] = np.round(cells[..., 3] * opacity).astype(np.uint8)
    w, h = jsround(x1 - x0), jsround(y1 - y0)
    prims = [Raster(x0, y0, x0 + w, y0 + h, cells, clip=clip)]
    if trace.get("texttemplate"):
        prims += _heatmap_text(res, trace, z, xe, ye, xa, ya, scale, zmin, zmax, clip)
    return prims


def _contrast(c) -> tuple:
    r, g, b, a = (int(v) for v in c)
    if a < 255:  # combined with white first
        f = a / 255
        r, g, b = (jsround(v * f + 255 * (1 - f)) for v in (r, g, b))
    dark = (r * 299 + g * 587 + b * 114) / 1000 < 128
    return rgba("#fff") if dark else rgba("#444")


def _heatmap_text(res, trace, z, xe, ye, xa, ya, scale, zmin, zmax, clip) -> list:
    text = trace.get("text")
    tf = trace.get("textfont") or {}
    font = font_of(tf, res.font)
    size = tf.get("size")
    cx = (xe[1:] + xe[:-1]) / 2
    cy = (ye[1:] + ye[:-1]) / 2
    entries = []
    for i, yv in enumerate(cy):
        py = jsround(float(ya.to_px(yv)) - ya.offset)
        if not 0 <= py <= ya.length:
            continue
        for j, xv in enumerate(cx):
            px = jsround(float(xa.to_px(xv)) - xa.offset)
            if not 0 <= px <= xa.length:
                continue
            t = text[i][j] if text is not None and i < len(text) and j < len(text[i]) else ""
            if t in (None, False, ""):
                continue
            lines = str(t).split("<br>")
            entries.append((px, py, str(t), len(lines), z[i, j]))
    if size in (None, "auto"):
        size = res.font["size"]  # (plotly's auto size; causalnav's figures set it)
    size = float(size)
    prims = []
    for px, py, t, n_lines, zv in entries:
        if tf.get("color") not in (None, "auto"):
            color = rgba(tf["color"])
        elif np.isfinite(zv):
            color = _contrast(tuple(colorscale_rgba(scale, np.array(
                [(zv - zmin) / ((zmax - zmin) or 1.0)]))[0]))
        else:
            color = _contrast(rgba(res.layout.get("plot_bgcolor", "#fff")))
        y0 = py - size * (n_lines * LINE_SPACING / 2 - 1)
        prims += text_prims(t, {**font, "size": size}, xa.offset + px, ya.offset + y0,
                            "middle", color, clip=clip)
    return prims


# --- axes -------------------------------------------------------------------------------------

def _grid_prims(res: Resolved, key) -> list:
    prims = []
    for a in key:
        ax = res.axes[a]
        other = res.axes[key[1] if a == key[0] else key[0]]
        s = ax.spec
        if not ax.visible:
            continue
        lo, hi = other.offset, other.offset + other.length
        if s["showgrid"]:
            color, width = rgba(s["gridcolor"]), float(s["gridwidth"])
            for v, _ in ax.ticks:
                p = float(ax.to_px(v))
                if not (1 < p - ax.offset < ax.length - 1):
                    continue
                prims.append(Line(p, lo, p, hi, color, width) if ax.letter == "x"
                             else Line(lo, p, hi, p, color, width))
    for a in key:
        ax = res.axes[a]
        other = res.axes[key[1] if a == key[0] else key[0]]
        s = ax.spec
        if ax.visible and s["zeroline"] and ax.range[0] * ax.range[1] <= 0:
            p = float(ax.to_px(0.0))
            color, width = rgba(s["zerolinecolor"]), float(s["zerolinewidth"])
            lo, hi = other.offset, other.offset + other.length
            prims.append(Line(p, lo, p, hi, color, width) if ax.letter == "x"
                         else Line(lo, p, hi, p, color, width))
    return prims


def _axis_prims(res: Resolved, ax) -> list:
    s = ax.spec
    if not ax.visible:
        return []
    prims = []
    pos = line_position(res, ax)
    if s["ticks"] == "outside":
        color, width, n = rgba(s["tickcolor"]), float(s["tickwidth"]), float(s["ticklen"])
        for v, _ in ax.ticks:
            p = float(ax.to_px(v))
            if ax.letter == "x":
                prims.append(Line(p, pos + 0.5, p, pos + 0.5 + n, color, width))
            else:
                prims.append(Line(pos - 0.5 - n, p, pos - 0.5, p, color, width))
    font = s["tickfont"]
    path = font_file(font["family"])
    color = rgba(font["color"])
    for lab in tick_labels(res, ax):
        prims.append(Text(lab["x"], lab["y"], lab["text"], path, float(font["size"]), color,
                          anchor=lab["anchor"]))
    return prims


def _title_prims(res: Resolved) -> list:
    layout = res.layout
    title = layout.get("title") or {}
    if isinstance(title, str):
        title = {"text": title}
    text = title.get("text")
    if not text:
        return []
    font = font_of(title.get("font"), {**res.font, "size": jsround(1.4 * res.font["size"])})
    x = float(title.get("x", 0.5)) * res.width
    xanchor = title.get("xanchor", "auto")
    if xanchor == "auto":
        xanchor = "left" if x < res.width / 3 else "right" if x > 2 * res.width / 3 else "center"
    anchor = {"left": "start", "center": "middle", "right": "end"}[xanchor]
    size = float(font["size"])
    n_lines = len(markup(text))
    if title.get("y", "auto") == "auto":
        y = res.size[1] / 2
    else:
        y = (1 - float(title["y"])) * res.height
        ya = title.get("yanchor", "auto")
        if ya == "auto":
            ya = "top" if float(title["y"]) > 0.5 else "bottom"
        y += {"top": CAP_SHIFT * size, "middle": MID_SHIFT * size, "bottom": 0.0}[ya]
        if ya == "middle":
            y -= (n_lines - 1) * LINE_SPACING * size / 2
        elif ya == "bottom":
            y -= (n_lines - 1) * LINE_SPACING * size
    return text_prims(text, font, x, y, anchor, rgba(font["color"]))


def _axis_title_prims(res: Resolved) -> list:
    prims = []
    for a, (x, y, dx, dy) in res.titles.items():
        ax = res.axes[a]
        title = ax.spec["title"]
        font = title["font"]
        prims += text_prims(title["text"], font, x + dx, y + dy, "middle", rgba(font["color"]),
                            angle=0.0 if ax.letter == "x" else -90.0)
    return prims


# --- shapes, images, annotations --------------------------------------------------------------

def _ref_px(res: Resolved, ref, v: float, letter: str) -> float:
    l, t, w, h = res.size
    ref = str(ref or "paper")
    if ref == "paper":
        return l + v * w if letter == "x" else t + (1 - v) * h
    if ref.endswith(" domain"):
        ax = res.axes[ref.split()[0]]
        return ax.offset + v * ax.length if letter == "x" else ax.offset + (1 - v) * ax.length
    return float(res.axes[ref].to_px(v))


def _shape_prims(res: Resolved, layer: str) -> list:
    prims = []
    for shape in res.layout.get("shapes") or []:
        if (shape.get("layer", "above") == "below") != (layer == "below"):
            continue
        xr, yr = shape.get("xref", "x"), shape.get("yref", "y")
        x0, x1 = (_ref_px(res, xr, float(shape[k]), "x") for k in ("x0", "x1"))
        y0, y1 = (_ref_px(res, yr, float(shape[k]), "y") for k in ("y0", "y1"))
        line = shape.get("line") or {}
        lw = float(line.get("width", 2)) if line else 0.0
        opacity = float(shape.get("opacity", 1.0))
        prims.append(Rect(min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1),
                          fill=rgba(shape.get("fillcolor", "rgba(0,0,0,0)"), opacity),
                          stroke=rgba(line.get("color", "#444"), opacity) if lw else None,
                          width=lw))
    return prims


def _image_prims(res: Resolved, layer: str) -> list:
    import base64
    import io

    from PIL import Image

    prims = []
    for img in res.layout.get("images") or []:
        if (img.get("layer", "above") == "below") != (layer == "below"):
            continue
        xa, ya = res.axes[img["xref"]], res.axes[img["yref"]]
        x0, x1 = float(img["x"]), float(img["x"]) + float(img["sizex"])
        y1, y0 = float(img["y"]), float(img["y"]) - float(img["sizey"])
        data = base64.b64decode(str(img["source"]).split(",", 1)[1])
        pixels = np.asarray(Image.open(io.BytesIO(data)).convert("RGBA")).copy()
        opacity = float(img.get("opacity", 1.0))
        if opacity < 1.0:
            pixels[..., 3] = np.round(pixels[..., 3] * opacity).astype(np.uint8)
        clip = plot_rect(res, (img["xref"], img["yref"]))
        prims.append(Raster(float(xa.to_px(x0)), float(ya.to_px(y1)), float(xa.to_px(x1)),
                            float(ya.to_px(y0)), pixels, clip=clip))
    return prims


def _anchor_factor(value, pos: float) -> float:
    if value in (None, "auto"):
        value = "left" if pos < 1 / 3 else "right" if pos > 2 / 3 else "center"
    return {"center": 0.0, "middle": 0.0, "left": 0.5, "bottom": -0.5, "right": -0.5,
            "top": 0.5}[value]


def annotation_prims(res: Resolved, ann: dict) -> list:
    """One annotation: its arrow (line and head), then its box and text (plotly.js
    ``annotations/draw.js`` for ``textangle`` 0)."""
    if ann.get("visible", True) is False:
        return []
    show_arrow = ann.get("showarrow", True)
    text = ann.get("text")
    if text in (None, ""):
        text = " " if show_arrow else ""
    if not text and not show_arrow:
        return []
    font = font_of(ann.get("font"), res.font)
    bw, bp = float(ann.get("borderwidth", 1)), float(ann.get("borderpad", 1))
    e = bw + bp
    block = measure(text, font) if text.strip() else None
    tw, th, top_off = (block.width, block.height, -block.top) if block else (0.0, 0.0, 0.0)
    U, V = jsround(tw + 2 * e), jsround(th + 2 * e)
    centre, head = {}, {}
    for letter, extent in (("x", U), ("y", V)):
        ref = ann.get(f"{letter}ref") or letter
        val = float(ann.get(letter, 0.5))
        shift = float(ann.get(f"{letter}shift", 0) or 0) * (1 if letter == "x" else -1)
        p = _ref_px(res, ref, val, letter)
        frac = 0.5 if ref not in ("paper",) and not str(ref).endswith(" domain") else (
            val if letter == "x" else 1 - val)
        if show_arrow:
            head[letter] = p + shift
            aref = ann.get(f"a{letter}ref")
            a = float(ann.get(f"a{letter}", -10 if letter == "x" else -30))
            tail = _ref_px(res, ref, a, letter) if aref == ref else p + a
            we = extent * _anchor_factor(ann.get(f"{letter}anchor"), 0.5)
            centre[letter] = tail + we + shift
            head[f"t{letter}"] = tail + shift
        else:
            centre[letter] = p + extent * _anchor_factor(ann.get(f"{letter}anchor"), frac) + shift
    left, top = jsround(centre["x"] - U / 2), jsround(centre["y"] - V / 2)
    prims = []
    if show_arrow:  # clipped by the box's rectangle (its stroke's centre line)
        hw, hh = (U - bw) / 2, (V - bw) / 2
        prims += _arrow(ann, head, (centre["x"] - hw, centre["y"] - hh, centre["x"] + hw,
                                    centre["y"] + hh))
    bg, border = rgba(ann.get("bgcolor", "rgba(0,0,0,0)")), rgba(ann.get("bordercolor",
                                                                          "rgba(0,0,0,0)"))
    if bg[3] or (border[3] and bw):
        prims.append(Rect(left + bw / 2, top + bw / 2, left + U - bw / 2, top + V - bw / 2,
                          fill=bg if bg[3] else None, stroke=border if bw and border[3] else None,
                          width=bw))
    if block:
        prims += text_prims(text, font, left + e + tw / 2, top + e + top_off, "middle",
                            rgba(font["color"]))
    opacity = float(ann.get("opacity", 1.0))
    if opacity < 1 and prims:
        return [Group(prims, opacity, (0, 0, res.width, res.height))]
    return prims


def _segment_hit(p0, p1, q0, q1):
    """Where segment p0-p1 crosses q0-q1, or None (plotly's segmentsIntersect)."""
    a, b = p1[0] - p0[0], p1[1] - p0[1]
    c, d = q1[0] - q0[0], q1[1] - q0[1]
    den = a * d - c * b
    if den == 0:
        return None
    u = ((q0[0] - p0[0]) * d - c * (q0[1] - p0[1])) / den
    v = ((q0[0] - p0[0]) * b - a * (q0[1] - p0[1])) / den
    if u < 0 or u > 1 or v < 0 or v > 1:
        return None
    return (p0[0] + a * u, p0[1] + b * u)


def _arrow(ann: dict, head: dict, box) -> list:
    hx, hy = head["x"], head["y"]
    sx, sy = head["tx"], head["ty"]
    x0, y0, x1, y1 = box
    edges = [((x0, y0), (x0, y1)), ((x0, y1), (x1, y1)), ((x1, y1), (x1, y0)), ((x1, y0), (x0, y0))]
    inside = sum(_segment_hit((hx, hy), (hx + 1e6, hy + 1e6), a, b) is not None
                 for a, b in edges) % 2 == 1
    if inside:
        return []
    for a, b in edges:
        hit = _segment_hit((sx, sy), (hx, hy), a, b)
        if hit:
            sx, sy = hit
    color = rgba(ann.get("arrowcolor", "#444"))
    aw = float(ann.get("arrowwidth", 2))
    size = float(ann.get("arrowsize", 1)) * aw
    head_def = ARROWHEADS[int(ann.get("arrowhead", 1))]
    backoff = head_def[1] * size if head_def else 0.0
    f = backoff + float(ann.get("standoff", 0))
    h = float(ann.get("startstandoff", 0))
    total = math.hypot(hx - sx, hy - sy)
    if total < f + h or total == 0:
        return []
    ux, uy = (hx - sx) / total, (hy - sy) / total
    a = (sx + ux * h, sy + uy * h)
    b = (sx + ux * (total - f), sy + uy * (total - f))
    prims = [Poly(np.array([a, b]), closed=False, stroke=color, width=aw)]
    if head_def:
        angle = math.atan2(uy, ux)
        c, s = math.cos(angle), math.sin(angle)
        pts = np.array(head_def[0]) * size
        pts = np.column_stack([pts[:, 0] * c - pts[:, 1] * s, pts[:, 0] * s + pts[:, 1] * c])
        prims.append(Poly(pts + [b[0], b[1]], closed=True, fill=color))
    return prims


# --- the whole figure -------------------------------------------------------------------------

def _subplot_order(res: Resolved) -> list:
    def num(a):
        return int(a[1:] or 1)

    return sorted(res.subplots, key=lambda k: (num(k[0]), num(k[1])))


def below_prims(res: Resolved, subplot_traces: dict | None = None) -> list:
    """Paper, plot backgrounds, lower shapes and images, and per subplot its grid, zero
    lines and (when given, as ``{subplot: [trace index, ...]}``) some of its traces."""
    layout = res.layout
    prims = []
    paper = rgba(layout.get("paper_bgcolor", "#fff"))
    if paper[3]:
        prims.append(Rect(0, 0, res.width, res.height, fill=paper, crisp=True))
    plot_bg = rgba(layout.get("plot_bgcolor", "#fff"))
    for key in _subplot_order(res):
        if plot_bg[3]:
            x0, y0, x1, y1 = plot_rect(res, key)
            prims.append(Rect(x0, y0, x1, y1, fill=plot_bg, crisp=True))
    prims += _shape_prims(res, "below") + _image_prims(res, "below")
    for key in _subplot_order(res):
        prims += _grid_prims(res, key)
        for i in (subplot_traces or {}).get(key, []):
            prims += trace_prims(res, i, res.traces[i])
    return prims


def ordered_traces(res: Resolved) -> dict:
    """{subplot: [trace index, ...]} in paint order: heatmaps under scatters."""
    out: dict = {key: [] for key in res.subplots}
    for i, t in enumerate(res.traces):
        key = (str(t.get("xaxis") or "x"), str(t.get("yaxis") or "y"))
        if key in out:
            out[key].append(i)
    for key in out:
        out[key].sort(key=lambda i: (res.traces[i]["type"] != "heatmap", i))
    return out


def above_prims(res: Resolved, scale: float, annotations=None) -> list:
    """Axis ticks and labels, upper shapes and images, legend, colorbars, title, axis titles
    and annotations (``annotations``: which ones; default all)."""
    prims = []
    done = set()
    for key in _subplot_order(res):
        for a in key:
            if a not in done:
                done.add(a)
                prims += _axis_prims(res, res.axes[a])
    prims += _shape_prims(res, "above") + _image_prims(res, "above")
    prims += legend_prims(res) + colorbar_prims(res, scale)
    prims += _title_prims(res)
    prims += _axis_title_prims(res)
    for ann in (res.layout.get("annotations") or []) if annotations is None else annotations:
        prims += annotation_prims(res, ann)
    return prims


def figure_prims(res: Resolved, scale: float) -> list:
    """Every primitive of a still figure, in paint order."""
    return below_prims(res, ordered_traces(res)) + above_prims(res, scale)
