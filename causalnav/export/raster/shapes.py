"""The geometry of marks: plotly's marker symbols and arrowheads, dashes, stroke outlines.

Marker paths are plotly.js's ``symbol_defs`` (radius ``r`` = half the marker size, the
same two-decimal rounding), arrowheads its ``arrow_paths`` (a path in units of
``arrowwidth x arrowsize``, and how far the line stops short of the tip).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "MARKER_SYMBOLS",
    "ARROWHEADS",
    "marker_shape",
    "dashed",
    "stroke_polygons",
]


#: plotly.js ``arrow_paths`` 0-3: (polygon, backoff), None for no head.
ARROWHEADS = [None, ([(-2.4, -3), (-2.4, 3), (0.6, 0)], 0.6),
              ([(-3.7, -2.5), (-3.7, 2.5), (1.3, 0)], 1.3),
              ([(-4.45, -3), (-1.65, -0.2), (-1.65, 0.2), (-4.45, 3), (1.55, 0)], 1.55)]


def _r2(v: float) -> float:  # plotly.js: Math.round(v * 100) / 100
    return math.floor(v * 100 + 0.5) / 100


def _rotate(points: np.ndarray, angle_deg: float) -> np.ndarray:
    if not angle_deg:
        return points
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)  # SVG rotate(): clockwise on screen (y down)
    return np.column_stack([points[:, 0] * c - points[:, 1] * s,
                            points[:, 0] * s + points[:, 1] * c])


MARKER_SYMBOLS = ("circle", "square", "diamond", "cross", "x", "triangle-up", "triangle-down",
                  "triangle-left", "triangle-right", "star", "arrow")


def marker_shape(symbol: str, r: float, angle: float = 0.0):
    """``("circle", r)`` or ``("polygons", [array (n, 2), ...])`` of a plotly marker of
    radius ``r`` (half its ``size``) around (0, 0), rotated by ``angle`` degrees."""
    if symbol == "circle":
        return "circle", _r2(r)
    if symbol == "square":
        q = _r2(r)
        polys = [[(q, q), (-q, q), (-q, -q), (q, -q)]]
    elif symbol == "diamond":
        q = _r2(r * 1.3)
        polys = [[(q, 0), (0, q), (-q, 0), (0, -q)]]
    elif symbol == "cross":
        a, b = _r2(r * 0.4), _r2(r * 1.2)
        polys = [[(b, a), (a, a), (a, b), (-a, b), (-a, a), (-b, a), (-b, -a), (-a, -a),
                  (-a, -b), (a, -b), (a, -a), (b, -a)]]
    elif symbol == "x":
        q = _r2(r * 0.8 / math.sqrt(2))
        steps = [(q, q), (q, -q), (-q, -q), (q, -q), (-q, -q), (-q, q), (-q, -q), (-q, q),
                 (q, q), (-q, q), (q, q)]
        pts, (x, y) = [(0.0, q)], (0.0, q)
        for dx, dy in steps:
            x, y = x + dx, y + dy
            pts.append((x, y))
        polys = [pts]
    elif symbol.startswith("triangle-"):
        a, b, c = _r2(r * 2 / math.sqrt(3)), _r2(r / 2), _r2(r)
        polys = [{"up": [(-a, b), (a, b), (0, -c)], "down": [(-a, -b), (a, -b), (0, c)],
                  "left": [(b, -a), (b, a), (-c, 0)],
                  "right": [(-b, -a), (-b, a), (c, 0)]}[symbol.split("-", 1)[1]]]
    elif symbol == "star":
        rs = r * 1.4
        x1, x2, x3, x4 = (_r2(rs * f) for f in (0.225, 0.951, 0.363, 0.588))
        y1, y2, y3, y4, y5 = (_r2(rs * f) for f in (-1, -0.309, 0.118, 0.809, 0.382))
        polys = [[(x1, y2), (x2, y2), (x3, y3), (x4, y4), (0, y5), (-x4, y4), (-x3, y3),
                  (-x2, y2), (-x1, y2), (0, y1)]]
    elif symbol == "arrow":  # tip at the point, a 72-degree head behind it
        n, a = 2 * r * math.cos(math.pi / 2.5), 2 * r * math.sin(math.pi / 2.5)
        polys = [[(0.0, 0.0), (-n, a), (n, a)]]
    else:
        raise ValueError(f"marker symbol {symbol!r}")
    return "polygons", [_rotate(np.asarray(p, dtype=float), angle) for p in polys]


def dashed(points: list[tuple[float, float]], on: float, off: float):
    """Split a polyline into dash pieces of ``on`` px separated by ``off`` px."""
    pieces, cur, pos, drawing = [], [points[0]], 0.0, True
    period = on
    for (x0, y0), (x1, y1) in zip(points, points[1:]):
        seg = math.hypot(x1 - x0, y1 - y0)
        t = 0.0
        while seg - t > period - pos:
            t += period - pos
            px, py = x0 + (x1 - x0) * t / seg, y0 + (y1 - y0) * t / seg
            if drawing:
                cur.append((px, py))
                pieces.append(cur)
            else:
                cur = [(px, py)]
            drawing = not drawing
            pos, period = 0.0, (on if drawing else off)
        pos += seg - t
        if drawing:
            cur.append((x1, y1))
    if drawing and len(cur) > 1:
        pieces.append(cur)
    return pieces


def stroke_polygons(points, width: float) -> list:
    """A polyline's stroke as polygons: one quad per segment (butt ends) and, at each
    inner vertex, a round join."""
    h = width / 2
    out = []
    for (x0, y0), (x1, y1) in zip(points, points[1:]):
        dx, dy = x1 - x0, y1 - y0
        n = math.hypot(dx, dy)
        if n == 0:
            continue
        nx, ny = -dy / n * h, dx / n * h
        out.append([(x0 + nx, y0 + ny), (x1 + nx, y1 + ny), (x1 - nx, y1 - ny),
                    (x0 - nx, y0 - ny)])
    if len(points) > 2 and h > 0.5:
        steps = max(8, int(h * 2))
        for x, y in points[1:-1]:
            out.append([(x + h * math.cos(2 * math.pi * i / steps),
                         y + h * math.sin(2 * math.pi * i / steps)) for i in range(steps)])
    return out
