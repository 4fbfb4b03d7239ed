"""A still painted in plotly.js's order: under the traces (paper, plot backgrounds, layout
images, the lower shapes), the traces (heatmaps under scatters, each clipped to its plot
area), over them (ticks and their labels, axis titles, the legend, the title, annotations).
"""

from __future__ import annotations

import base64
import io
import math

import numpy as np

from .layout import (
    Frame,
    annotation_box,
    axis_title,
    font_of,
    jsround,
    tick_labels,
    title_anchor,
    trace_axes,
)
from .paint import Canvas, Marks, rgba
from .text import LINE_SPACING, markup


def as_array(value, *, ndim: int = 1) -> np.ndarray:
    """Floats of a plotly data value: a list, an array or plotly's typed-array dict."""
    if isinstance(value, dict):
        arr = np.frombuffer(base64.b64decode(value["bdata"]), dtype=np.dtype(value["dtype"]))
        shape = value.get("shape")
        arr = arr.reshape([int(v) for v in str(shape).split(",")]) if shape else arr
    elif isinstance(value, (list, tuple)) and ndim == 1:  # None: a gap
        arr = np.asarray([np.nan if v is None else v for v in value], dtype=float)
    else:
        arr = np.asarray([] if value is None else value, dtype=float)
    return arr.astype(float).reshape(-1) if ndim == 1 else arr.astype(float)


def marker_polygon(symbol: str, r: float, angle: float = 0.0) -> np.ndarray:
    """plotly.js's path of a marker of radius ``r`` (half its size) around (0, 0), turned
    clockwise by ``angle`` degrees as SVG's ``rotate()``."""
    if symbol == "arrow":  # tip at the point, a 72-degree head behind it
        n, a = 2 * r * math.cos(math.pi / 2.5), 2 * r * math.sin(math.pi / 2.5)
        pts = [(0.0, 0.0), (-n, a), (n, a)]
    else:  # "x": two crossed bars as one outline, plotly.js's moves from (0, q)
        q = math.floor(r * 0.8 / math.sqrt(2) * 100 + 0.5) / 100
        move = {"ne": (q, q), "se": (q, -q), "sw": (-q, -q), "nw": (-q, q)}
        steps = [move[m] for m in "ne se sw se sw nw sw nw ne nw ne".split()]
        pts = np.cumsum([(0.0, q), *steps], axis=0).tolist()
    c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    return np.asarray(pts) @ np.array([[c, s], [-s, c]])


def dash_pattern(dash, width: float):
    """(on, off) px of plotly's ``dash`` names for a line of ``width`` px, None if solid."""
    if dash in (None, "solid"):
        return None
    d = max(float(width), 3.0)
    return {"dot": (d, d), "dash": (3 * d, 3 * d), "longdash": (5 * d, 5 * d)}[dash]


def paint_under(canvas: Canvas, frame: Frame) -> None:
    from PIL import Image

    page = (0, 0, frame.width, frame.height)
    canvas.rect(page, (255, 255, 255, 255))  # what a transparent paper is flattened onto
    canvas.rect(page, rgba(frame.layout.get("paper_bgcolor", "#fff")))
    for key in frame.subplots:
        canvas.rect(frame.rect(key), rgba(frame.layout.get("plot_bgcolor", "#fff")))
    for img in frame.layout.get("images") or []:  # PNGs stretched in data units
        x, y, xr, yr = float(img["x"]), float(img["y"]), img["xref"], img["yref"]
        box = (
            frame.px(xr, x, "x"),
            frame.px(yr, y, "y"),
            frame.px(xr, x + float(img["sizex"]), "x"),
            frame.px(yr, y - float(img["sizey"]), "y"),
        )
        png = Image.open(io.BytesIO(base64.b64decode(img["source"].split(",", 1)[1])))
        canvas.picture(png.convert("RGBA"), box, frame.rect((xr, yr)))
    for shape in frame.layout.get("shapes") or []:  # filled rectangles
        xr, yr = shape.get("xref", "x"), shape.get("yref", "y")
        xs = sorted(frame.px(xr, float(shape[k]), "x") for k in ("x0", "x1"))
        ys = sorted(frame.px(yr, float(shape[k]), "y") for k in ("y0", "y1"))
        ink = rgba(shape.get("fillcolor", "rgba(0,0,0,0)"), shape.get("opacity", 1))
        canvas.rect((xs[0], ys[0], xs[1], ys[1]), ink, frame.rect((xr, yr)))


def paint_order(frame: Frame) -> dict:
    """{subplot: [trace index, ...]} in the order plotly.js paints them: heatmaps first."""
    out: dict = {key: [] for key in frame.subplots}
    for i, tr in sorted(enumerate(frame.traces), key=lambda p: (p[1]["type"] != "heatmap", p[0])):
        out[trace_axes(tr)].append(i)
    return out


def paint_trace(canvas: Canvas, frame: Frame, trace: dict) -> None:
    key = trace_axes(trace)
    xa, ya = frame.axes[key[0]], frame.axes[key[1]]
    if trace["type"] == "heatmap":
        return _heatmap(canvas, frame, trace, xa, ya)
    x, y = as_array(trace.get("x")), as_array(trace.get("y"))
    n = min(len(x), len(y))
    pts = np.column_stack([xa.to_px(x[:n]), ya.to_px(y[:n])])
    line = trace.get("line") or {}
    color = line.get("color")  # (a trace without one has only markers, of their own colour)
    marks = Marks(canvas, frame.rect(key), float(trace.get("opacity", 1.0)))
    if trace.get("fill") == "toself":
        marks.polygon(pts[np.isfinite(pts).all(axis=1)], rgba(trace["fillcolor"]))
    width = float(line.get("width", 2))
    mode = trace["mode"]
    if "lines" in mode:
        marks.line(pts, rgba(color), width, dash_pattern(line.get("dash"), width))
    if "markers" in mode:
        marker = trace.get("marker") or {}
        sizes = np.broadcast_to(as_array(marker.get("size", 6), ndim=0), (n,))
        angles = np.broadcast_to(as_array(marker.get("angle", 0.0), ndim=0), (n,))
        for at, size, angle in zip(np.round(pts, 2), sizes, angles):
            if np.isfinite(at).all():
                _marker(marks, marker, at, size, angle)
    marks.paint()


def _marker(marks: Marks, marker: dict, at, size: float, angle: float) -> None:
    outline = marker.get("line") or {}
    shape = marker_polygon(marker["symbol"], float(size) / 2, float(angle)) + at
    stroke, width = rgba(outline.get("color", "#444")), float(outline.get("width", 0) or 0)
    marks.polygon(shape, rgba(marker["color"]), stroke, width)


def _heatmap(canvas: Canvas, frame: Frame, trace: dict, xa, ya) -> None:
    """Cells on a uniform grid (``x``/``y`` their centres), NaN transparent."""
    from PIL import Image

    z = as_array(trace.get("z"), ndim=2)
    cx, cy = as_array(trace.get("x")), as_array(trace.get("y"))
    dx, dy = (cx[-1] - cx[0]) / max(len(cx) - 1, 1), (cy[-1] - cy[0]) / max(len(cy) - 1, 1)
    zmin, zmax = float(trace["zmin"]), float(trace["zmax"])
    stops = [float(v) for v, _ in trace["colorscale"]]
    inks = np.array([rgba(c) for _, c in trace["colorscale"]], float)
    v = (z[::-1] - zmin) / ((zmax - zmin) or 1.0)  # the top row first
    cells = np.stack([np.interp(np.nan_to_num(v), stops, inks[:, j]) for j in range(4)], -1)
    cells[~np.isfinite(v)] = 0
    x0, x1 = sorted(float(xa.to_px(c)) for c in (cx[0] - dx / 2, cx[-1] + dx / 2))
    y0, y1 = sorted(float(ya.to_px(c)) for c in (cy[0] - dy / 2, cy[-1] + dy / 2))
    box = (x0, y0, x0 + jsround(x1 - x0), y0 + jsround(y1 - y0))
    image = Image.fromarray(np.floor(cells + 0.5).astype(np.uint8), "RGBA")
    canvas.picture(image, box, frame.rect((xa.id, ya.id)))


def paint_over(canvas: Canvas, frame: Frame) -> None:
    """Ticks and their labels, axis titles, the legend and the title (the annotations, which
    a still may change, are :func:`paint_annotation`'s)."""
    for ax in frame.axes.values():
        s, edge, sign = ax.spec, ax.edge(frame), 1 if ax.id[0] == "x" else -1
        if s["ticks"] == "outside":  # from a pixel off the edge (past plotly's axis line)
            a, b = sorted((edge + sign, edge + sign * (1 + s["ticklen"])))
            half = float(s["tickwidth"]) / 2
            for p in (float(ax.to_px(v)) for v, _ in ax.ticks()):
                box = (p - half, a, p + half, b) if sign > 0 else (a, p - half, b, p + half)
                canvas.rect(box, rgba(s["tickcolor"]))
        for x, y, text, anchor in tick_labels(frame, ax):
            canvas.text(text, s["tickfont"], x, y, anchor)
        if s["title"].get("text"):
            x, y = axis_title(frame, ax)
            canvas.text(s["title"]["text"], s["title"]["font"], x, y, "middle", turned=sign < 0)
    _legend(canvas, frame)
    title = frame.layout.get("title") or {}
    if title.get("text"):
        font = font_of(title.get("font"), {**frame.font, "size": jsround(1.4 * frame.font["size"])})
        x, y, anchor = title_anchor(frame, title, float(font["size"]), len(markup(title["text"])))
        canvas.text(title["text"], font, x, y, anchor)


def paint_annotation(canvas: Canvas, frame: Frame, ann: dict) -> None:
    box, x, y = annotation_box(frame, ann)
    canvas.rect(box, rgba(ann.get("bgcolor", "rgba(0,0,0,0)")))
    canvas.text(ann["text"], font_of(ann.get("font"), frame.font), x, y, "middle")


def _legend(canvas: Canvas, frame: Frame) -> None:
    """Each item's symbol as plotly.js draws it (a fill 5-35 px, a line at its top, a marker
    of at most 16 px at 20 px) and its text 40 px in."""
    leg = frame.legend
    if not leg:
        return
    font = leg["font"]
    for it in leg["items"]:
        ox, oy = leg["x"] + it["_x"], leg["y"] + it["_y"]
        marks = Marks(canvas, None, float(it.get("opacity", 1.0)))
        line, marker, mode = it.get("line") or {}, it.get("marker") or {}, str(it.get("mode"))
        color, fill = line.get("color"), it.get("fill") == "toself"
        if fill:
            box = [(ox + 5, oy - 2), (ox + 35, oy - 2), (ox + 35, oy + 4), (ox + 5, oy + 4)]
            marks.polygon(box, rgba(it["fillcolor"]))
        width = min(float(line.get("width", 2)), 5.0)
        if "lines" in mode:
            ends = [(ox + 5, oy - 2 * fill), (ox + 35, oy - 2 * fill)]
            marks.line(ends, rgba(color), width, dash_pattern(line.get("dash"), width))
        if "markers" in mode:  # the first point's size and angle
            sizes = as_array(marker.get("size", 6), ndim=0).ravel()
            angles = as_array(marker.get("angle", 0), ndim=0).ravel()
            angle = float(angles[0]) if angles.size else 0.0
            _marker(marks, marker, (ox + 20, oy), min(float(sizes[0]), 16.0), angle)
        marks.paint()
        n_lines = len(markup(it["name"]))  # centred on the symbol
        y = oy - float(font["size"]) * LINE_SPACING * ((n_lines - 1) / 2 - 0.3)
        canvas.text(it["name"], font, ox + 40, y, "start")
