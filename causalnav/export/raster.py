"""Animation frames drawn with Pillow, without a browser: the top-down scene at ~20 ms a frame.

Rendering every frame of an animation through kaleido costs ~0.15-0.3 s a frame (Chromium
lays out and rasterises the whole figure, then reloads its page) plus a browser start of
~2-3 s. This module draws the frames of the figures causalnav animates - the top-down scene
of :func:`causalnav.figures.topdown_animation` - directly with Pillow, from the same figure
dict the browser gets: the same trace arrays (map cells, robot, follower, pedestrians, goal,
trails), axis ranges, margins, titles, legend and annotations. Nothing is recomputed from the
scene, so the frames cannot drift from the plotly figure; the test suite compares a
mid-animation frame with kaleido's render of the same time step (robot pixel position, map
pixels, legend colours).

It understands the subset of plotly those figures use - scatter traces (lines, dotted
lines, ``fill="toself"``, markers ``arrow``/``circle``/``square``/``x``/``triangle-*`` with
angles), heatmaps on uniform grids, rectangle shapes, annotations, a horizontal legend, axes
with fixed ranges, linear ticks, ``constrain="domain"`` and ``scaleanchor`` - and says what
it does not understand (:func:`unsupported`), so :mod:`causalnav.export` falls back to
kaleido for any other figure.

Geometry follows plotly.js: the plot area is the figure size less the margins (axes must
not use ``automargin``, which depends on text measured in the browser), each axis spans its
domain, and a ``scaleanchor`` pair with ``constrain="domain"`` shrinks the longer side of
the domain about its centre until both axes have the same pixels per unit. Lines and markers
are drawn at twice the size and reduced (anti-aliasing); text uses DejaVu Sans, the font
Chromium falls back to here for the figures' font list, so text positions match to a few
pixels, not exactly.
"""

from __future__ import annotations

import copy
import functools
import math
import re
from pathlib import Path
from typing import Any, Callable

import numpy as np

__all__ = [
    "unsupported",
    "frame_renderer",
]


_SS = 2  # supersampling factor of the plot areas
_LINE_SPACING = 1.3  # plotly.js's line height, in font sizes
_SYMBOLS = ("circle", "square", "x", "arrow", "triangle-up", "triangle-down",
            "triangle-left", "triangle-right")
_AXIS_KEY = re.compile(r"^([xy])axis(\d*)$")
_FONT_FILES = {
    False: ("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/TTF/DejaVuSans.ttf",
            "/Library/Fonts/DejaVuSans.ttf"),
    True: ("/usr/share/fonts/truetype/dejavu/DejaVuSans-Bold.ttf",
           "/usr/share/fonts/dejavu/DejaVuSans-Bold.ttf",
           "/usr/share/fonts/TTF/DejaVuSans-Bold.ttf"),
}


def _array(value, *, ndim: int = 1) -> np.ndarray:
    """A float array of a plotly data value: a list, an ndarray, or plotly's typed-array
    dict ``{"dtype", "bdata", "shape"}`` (what ``fig.to_dict()`` gives for numpy data)."""
    if isinstance(value, dict) and "bdata" in value:
        import base64

        arr = np.frombuffer(base64.b64decode(value["bdata"]), dtype=np.dtype(value["dtype"]))
        shape = value.get("shape")
        if shape:
            dims = [int(v) for v in str(shape).split(",")] if isinstance(shape, str) else shape
            arr = arr.reshape(dims)
        return arr.astype(float)
    arr = np.asarray(value if value is not None else [], dtype=float)
    return arr if ndim != 1 else arr.reshape(-1) if arr.ndim > 1 else arr


# --- colours and text ---------------------------------------------------------------------

@functools.lru_cache(maxsize=256)
def _rgba(color: str, opacity: float = 1.0) -> tuple[int, int, int, int]:
    """(r, g, b, a) of a CSS colour (``#rrggbb``, ``rgb()``, ``rgba()``, names) times
    ``opacity``."""
    from PIL import ImageColor

    c = str(color).strip()
    m = re.match(r"rgba?\(([^)]*)\)", c.replace(" ", ""))
    if m:
        parts = [float(p) for p in m.group(1).split(",")]
        r, g, b = (int(round(v)) for v in parts[:3])
        a = parts[3] if len(parts) > 3 else 1.0
    else:
        rgb = ImageColor.getrgb(c)
        r, g, b = rgb[:3]
        a = rgb[3] / 255 if len(rgb) > 3 else 1.0
    return r, g, b, int(round(255 * max(0.0, min(1.0, a * opacity))))


@functools.lru_cache(maxsize=64)
def _font(size: float, bold: bool = False):
    from PIL import ImageFont

    px = max(1, int(round(size)))
    for path in _FONT_FILES[bold] + _FONT_FILES[False]:
        if Path(path).is_file():
            return ImageFont.truetype(path, px)
    return ImageFont.load_default(px)  # Pillow's own scalable font


def _lines(text: str, size: float) -> list[tuple[str, float, bool]]:
    """plotly's text markup (``<br>``, ``<sup>``, ``<sub>``, ``<b>``, ``<i>``) as lines of
    (plain text, font size, bold); a line wholly in ``<sup>``/``<sub>`` is smaller."""
    out = []
    for line in re.split(r"<br\s*/?>", str(text), flags=re.I):
        small = bool(re.fullmatch(r"\s*<su[pb]>.*</su[pb]>\s*", line, flags=re.I | re.S))
        bold = bool(re.search(r"<b>", line, flags=re.I))
        plain = re.sub(r"<[^>]+>", "", line)
        plain = (plain.replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&"))
        out.append((plain, size * 0.7 if small else size, bold))
    return out


def _text_size(lines) -> tuple[float, float]:
    w = max((_font(s, b).getlength(t) for t, s, b in lines), default=0.0)
    h = sum(_LINE_SPACING * s for _, s, _ in lines)
    return w, h


def _draw_text(draw, lines, x: float, y: float, xanchor: str, yanchor: str, color,
               k: float = 1.0, bgcolor=None, pad: float = 0.0, angle: float = 0.0,
               image=None) -> None:
    """Draw a block of lines with its box anchored at (x, y) (layout px, times k)."""
    w, h = _text_size(lines)
    x0 = x - {"left": 0.0, "center": w / 2, "right": w}[xanchor]
    y0 = y - {"top": 0.0, "middle": h / 2, "bottom": h}[yanchor]
    if angle:  # a rotated block (the y-axis title): draw upright on its own layer, rotate
        from PIL import Image, ImageDraw

        layer = Image.new("RGBA", (int(math.ceil(w * k)) + 4, int(math.ceil(h * k)) + 4))
        _draw_text(ImageDraw.Draw(layer), lines, 2 / k, 2 / k, "left", "top", color, k)
        layer = layer.rotate(angle, expand=True, resample=Image.BICUBIC)
        image.alpha_composite(layer, (int(round(x * k - layer.width / 2)),
                                      int(round(y * k - layer.height / 2))))
        return
    if bgcolor is not None and _rgba(bgcolor)[3] > 0:
        draw.rectangle([(x0 - pad) * k, (y0 - pad) * k, (x0 + w + pad) * k,
                        (y0 + h + pad) * k], fill=_rgba(bgcolor))
    cy = y0
    for text, size, bold in lines:
        slot = _LINE_SPACING * size
        tx = {"left": x0, "center": x0 + w / 2, "right": x0 + w}[xanchor]
        anchor = {"left": "lm", "center": "mm", "right": "rm"}[xanchor]
        draw.text((tx * k, (cy + slot / 2) * k), text, font=_font(size * k, bold),
                  fill=_rgba(color), anchor=anchor)
        cy += slot


# --- what we can draw -------------------------------------------------------------------------

def _merged_layout(fig_dict: dict) -> dict:
    """The layout with its template's layout underneath (template axes apply to all)."""
    layout = copy.deepcopy(fig_dict.get("layout") or {})
    template = (layout.pop("template", None) or {})
    base = copy.deepcopy((template or {}).get("layout") or {}) if isinstance(template, dict) else {}

    def merge(dst, src):
        for key, value in src.items():
            if isinstance(value, dict) and isinstance(dst.get(key), dict):
                merge(dst[key], value)
            else:
                dst[key] = value
    for key in list(layout):
        m = _AXIS_KEY.match(key)
        if m and m.group(2) and f"{m.group(1)}axis" in base:
            layout[key] = _deep_over(base[f"{m.group(1)}axis"], layout[key])
    merge(base, layout)
    return base


def _deep_over(under: dict, over: dict) -> dict:
    out = copy.deepcopy(under)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_over(out[key], value)
        else:
            out[key] = value
    return out


def unsupported(fig_dict: dict, width: float | None = None,
                height: float | None = None) -> str | None:
    """Why :func:`frame_renderer` cannot draw this figure faithfully, or None if it can.

    Parameters
    ----------
    fig_dict : dict
        A plotly figure as a dict (``fig.to_dict()``), frames included.
    width, height : float, optional
        The size it will be drawn at (default: its layout's).

    Returns
    -------
    str or None
        The first construct outside the supported subset (see the module docstring).
    """
    layout = _merged_layout(fig_dict)
    margin = {"l": 80, "r": 80, "t": 100, "b": 80, **(layout.get("margin") or {})}
    w = width or layout.get("width") or 700
    h = height or layout.get("height") or 500
    if w - margin["l"] - margin["r"] < 64 or h - margin["t"] - margin["b"] < 64:
        # plotly.js then shrinks the margins by rules of its own
        return f"a {w:g} x {h:g} px figure leaves its plot area under 64 px between margins"
    if layout.get("showlegend") is not False and (layout.get("legend") or {}).get(
            "orientation") != "h":
        return "legend: only a horizontal legend (orientation='h') or none"
    axes = [k for k in layout if _AXIS_KEY.match(k)]
    if not axes:
        return "no axes"
    for key in axes:
        ax = layout[key]
        if ax.get("automargin") is not False:
            return f"{key}.automargin: must be False (margins from the layout alone)"
        if ax.get("range") is None or ax.get("autorange") not in (None, False):
            return f"{key}: needs a fixed range"
        if ax.get("showgrid") is not False or ax.get("zeroline") is not False:
            return f"{key}: grid and zero lines are not drawn (set showgrid/zeroline False)"
        if ax.get("showline") or ax.get("ticks") or ax.get("type") not in (None, "linear", "-"):
            return f"{key}: axis lines, tick marks and non-linear axes are not drawn"
        if ax.get("tickmode") != "linear" or ax.get("dtick") is None:
            return f"{key}: needs tickmode='linear' and a dtick"
        if ax.get("scaleanchor") and ax.get("constrain") != "domain":
            return f"{key}: scaleanchor needs constrain='domain'"
    base = list(fig_dict.get("data") or [])
    for frame in fig_dict.get("frames") or []:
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
        kind = tr.get("type", "scatter")
        if kind not in ("scatter", "heatmap"):
            return f"trace type {kind!r}"
        if kind == "heatmap" and (tr.get("zsmooth") not in (None, False)
                                  or tr.get("showscale") is not False):
            return "heatmap: only zsmooth=False without a colour bar"
        if "text" in str(tr.get("mode", "")) or tr.get("fill") not in (None, "none", "toself"):
            return f"scatter mode {tr.get('mode')!r} / fill {tr.get('fill')!r}"
        symbol = (tr.get("marker") or {}).get("symbol", "circle")
        if not isinstance(symbol, str) or symbol not in _SYMBOLS:
            return f"marker symbol {symbol!r}"
        dash = (tr.get("line") or {}).get("dash", "solid")
        if dash not in ("solid", "dot", "dash"):
            return f"line dash {dash!r}"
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
        if ann.get("showarrow", True) or ann.get("textangle"):
            return "annotations with arrows or angles"
    return None


# --- geometry ----------------------------------------------------------------------------------

class _Axis:
    def __init__(self, letter: str, spec: dict, gs: tuple[float, float, float, float]):
        l, t, w, h = gs
        self.letter = letter
        self.spec = spec
        self.range = [float(v) for v in spec["range"]]
        d0, d1 = (float(v) for v in spec.get("domain") or (0.0, 1.0))
        self.domain_offset = l + d0 * w if letter == "x" else t + (1 - d1) * h
        self.domain_length = (d1 - d0) * (w if letter == "x" else h)
        self.offset, self.length = self.domain_offset, self.domain_length

    @property
    def m(self) -> float:
        return self.length / (self.range[1] - self.range[0])

    def to_px(self, v):
        v = np.asarray(v, dtype=float)
        if self.letter == "x":
            return self.offset + (v - self.range[0]) * self.m
        return self.offset + (self.range[1] - v) * self.m


def _geometry(layout: dict, width: int, height: int):
    margin = {"l": 80, "r": 80, "t": 100, "b": 80, **(layout.get("margin") or {})}
    gs = (float(margin["l"]), float(margin["t"]),
          float(width - margin["l"] - margin["r"]), float(height - margin["t"] - margin["b"]))
    axes = {}
    for key in layout:
        m = _AXIS_KEY.match(key)
        if m:
            axes[m.group(1) + m.group(2)] = _Axis(m.group(1), layout[key], gs)
    for name, ax in axes.items():
        anchor = ax.spec.get("scaleanchor")
        if not anchor or anchor not in axes:
            continue
        other = axes[anchor]
        ratio = float(ax.spec.get("scaleratio", 1.0))
        # px per unit: this axis = ratio * the other's; the longer domain shrinks
        target = min(ax.m, ratio * other.m)
        for a, m in ((ax, target), (other, target / ratio)):
            new = m * (a.range[1] - a.range[0])
            a.offset += (a.length - new) / 2  # constraintoward center / middle
            a.length = new
    return gs, axes


# --- drawing primitives -------------------------------------------------------------------------

def _rotate(points: np.ndarray, angle_deg: float) -> np.ndarray:
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)  # SVG rotate(): clockwise on screen (y down)
    return np.column_stack([points[:, 0] * c - points[:, 1] * s,
                            points[:, 0] * s + points[:, 1] * c])


def _symbol_polygons(symbol: str, r: float) -> list[np.ndarray]:
    """plotly.js's marker paths (symbol_defs.js) around (0, 0), unrotated, screen px."""
    if symbol == "arrow":  # tip at the point, a 72-degree head behind it
        n, a = 2 * r * math.cos(math.pi / 2.5), 2 * r * math.sin(math.pi / 2.5)
        return [np.array([[0.0, 0.0], [-n, a], [n, a]])]
    if symbol == "square":
        return [np.array([[-r, -r], [r, -r], [r, r], [-r, r]])]
    if symbol.startswith("triangle-"):
        rt, r2 = r * 2 / math.sqrt(3), r / 2
        up = np.array([[-rt, r2], [rt, r2], [0.0, -r]])
        turn = {"up": 0, "right": 90, "down": 180, "left": 270}[symbol.split("-", 1)[1]]
        return [_rotate(up, turn)]
    if symbol == "x":  # two crossed bars
        bar = np.array([[-r, -0.3 * r], [r, -0.3 * r], [r, 0.3 * r], [-r, 0.3 * r]])
        return [_rotate(bar, 45), _rotate(bar, -45)]
    return []  # circle: drawn as an ellipse


def _draw_marker(draw, symbol: str, x: float, y: float, size: float, angle: float, fill,
                 line_color, line_width: float, k: float) -> None:
    r = size / 2 * k
    if symbol == "circle":
        draw.ellipse([x - r, y - r, x + r, y + r], fill=fill,
                     outline=line_color if line_width > 0 else None,
                     width=max(1, int(round(line_width * k))) if line_width > 0 else 0)
        return
    for poly in _symbol_polygons(symbol, r):
        pts = _rotate(poly, angle) + [x, y]
        flat = [tuple(p) for p in pts]
        draw.polygon(flat, fill=fill)
        if line_width > 0 and line_color is not None:
            draw.line(flat + [flat[0]], fill=line_color, width=max(1, int(round(line_width * k))),
                      joint="curve")


def _segments(xs: np.ndarray, ys: np.ndarray) -> list[list[tuple[float, float]]]:
    """Runs of finite points (plotly breaks lines at gaps)."""
    ok = np.isfinite(xs) & np.isfinite(ys)
    runs, cur = [], []
    for good, x, y in zip(ok, xs, ys):
        if good:
            cur.append((float(x), float(y)))
        elif cur:
            runs.append(cur)
            cur = []
    if cur:
        runs.append(cur)
    return runs


def _dashed(points: list[tuple[float, float]], on: float, off: float):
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


def _colorscale(scale, n: int = 256) -> np.ndarray:
    """A (n, 3) lookup table of a plotly colorscale ``[[v, colour], ...]``."""
    stops = np.array([float(v) for v, _ in scale])
    rgb = np.array([_rgba(c)[:3] for _, c in scale], dtype=float)
    v = np.linspace(0, 1, n)
    return np.stack([np.interp(v, stops, rgb[:, i]) for i in range(3)], axis=1).round()


def _edges(centres: np.ndarray) -> np.ndarray:
    if len(centres) == 1:
        return np.array([centres[0] - 0.5, centres[0] + 0.5])
    mid = (centres[1:] + centres[:-1]) / 2
    return np.concatenate([[2 * centres[0] - mid[0]], mid, [2 * centres[-1] - mid[-1]]])


def _heatmap_image(trace: dict, xa: _Axis, ya: _Axis, origin: tuple[float, float], k: float):
    """(RGBA image, (left, top)) of a heatmap in the region's pixels."""
    from PIL import Image

    z = _array(trace["z"], ndim=2)
    ny, nx_ = z.shape
    xs = _array(trace["x"]) if "x" in trace else np.arange(nx_, dtype=float)
    ys = _array(trace["y"]) if "y" in trace else np.arange(ny, dtype=float)
    zmin, zmax = float(trace.get("zmin", np.nanmin(z))), float(trace.get("zmax", np.nanmax(z)))
    lut = _colorscale(trace.get("colorscale") or [[0, "#000000"], [1, "#ffffff"]])
    norm = np.clip((z - zmin) / ((zmax - zmin) or 1.0), 0, 1)
    idx = np.nan_to_num(norm * (len(lut) - 1)).round().astype(int)
    rgba = np.zeros((ny, nx_, 4), dtype=np.uint8)
    rgba[..., :3] = lut[idx]
    rgba[..., 3] = np.where(np.isfinite(z), round(255 * float(trace.get("opacity", 1.0))), 0)
    xe, ye = _edges(xs), _edges(ys)
    px = (xa.to_px(xe) - origin[0]) * k
    py = (ya.to_px(ye) - origin[1]) * k
    if px[-1] < px[0]:
        rgba, px = rgba[:, ::-1], px[::-1]
    if py[-1] < py[0]:  # y up: the first row is the bottom one
        rgba, py = rgba[::-1], py[::-1]
    left, top = int(round(px[0])), int(round(py[0]))
    w, h = int(round(px[-1])) - left, int(round(py[-1])) - top
    if w <= 0 or h <= 0:
        return None, (0, 0)
    return Image.fromarray(rgba, "RGBA").resize((w, h), Image.NEAREST), (left, top)


# --- the renderer ---------------------------------------------------------------------------------

def _subplot_of(trace: dict) -> tuple[str, str]:
    return str(trace.get("xaxis", "x")), str(trace.get("yaxis", "y"))


def _draw_trace(image, draw, trace: dict, xa: _Axis, ya: _Axis, origin, k: float) -> None:
    """One trace onto ``image`` whose (0, 0) is layout point ``origin``, at k px per px."""
    if trace.get("visible", True) is not True:
        return
    if trace.get("type", "scatter") == "heatmap":
        im, (left, top) = _heatmap_image(trace, xa, ya, origin, k)
        if im is not None:  # clipped to the region, as plotly clips to the plot area
            box = (max(-left, 0), max(-top, 0), min(im.width, image.width - left),
                   min(im.height, image.height - top))
            if box[2] > box[0] and box[3] > box[1]:
                piece = im.crop(box)
                image.paste(piece, (left + box[0], top + box[1]), piece)
        return
    opacity = float(trace.get("opacity", 1.0))
    xs = (xa.to_px(_array(trace.get("x"))) - origin[0]) * k
    ys = (ya.to_px(_array(trace.get("y"))) - origin[1]) * k
    if opacity < 1.0:
        # plotly fades the trace as one group: draw it opaque on a layer over its bounding
        # box, then blend the layer once (overlapping segments must not darken)
        from PIL import Image, ImageDraw

        ok = np.isfinite(xs) & np.isfinite(ys)
        if not ok.any():
            return
        pad = k * (2 + max(float((trace.get("line") or {}).get("width", 2)), float(np.max(
            _array((trace.get("marker") or {}).get("size", 6), ndim=0)))))
        x0 = int(max(0, np.floor(xs[ok].min() - pad)))
        y0 = int(max(0, np.floor(ys[ok].min() - pad)))
        x1 = int(min(image.width, np.ceil(xs[ok].max() + pad)))
        y1 = int(min(image.height, np.ceil(ys[ok].max() + pad)))
        if x1 <= x0 or y1 <= y0:
            return
        layer = Image.new("RGBA", (x1 - x0, y1 - y0), (0, 0, 0, 0))
        _draw_trace(layer, ImageDraw.Draw(layer), dict(trace, opacity=1.0), xa, ya,
                    (origin[0] + x0 / k, origin[1] + y0 / k), k)
        alpha = layer.getchannel("A").point(lambda a: round(a * opacity))
        image.paste(layer.convert("RGB"), (x0, y0), alpha)
        return
    mode = str(trace.get("mode", "lines+markers" if len(xs) < 20 else "lines"))
    line = trace.get("line") or {}
    line_color = line.get("color", "#444444")
    if trace.get("fill") == "toself":
        fill = trace.get("fillcolor") or line_color
        fill_rgba = _rgba(fill, opacity if trace.get("fillcolor") else 0.5 * opacity)
        for run in _segments(xs, ys):
            if len(run) > 2:
                draw.polygon(run, fill=fill_rgba)
    if "lines" in mode and float(line.get("width", 2)) > 0:
        width = float(line.get("width", 2))
        rgba = _rgba(line_color, opacity)
        lw = max(1, int(round(width * k)))
        for run in _segments(xs, ys):
            if len(run) < 2:
                continue
            dash = line.get("dash", "solid")
            pieces = [run] if dash == "solid" else _dashed(
                run, *(((max(width, 3)) * k,) * 2 if dash == "dot" else
                       (3 * max(width, 3) * k, 3 * max(width, 3) * k)))
            for piece in pieces:
                draw.line(piece, fill=rgba, width=lw, joint="curve")
    if "markers" in mode:
        marker = trace.get("marker") or {}
        n = len(xs)
        size = np.broadcast_to(_array(marker.get("size", 6), ndim=0), (n,))
        angle = np.broadcast_to(_array(marker.get("angle", 0.0), ndim=0), (n,))
        mopacity = float(marker.get("opacity", 1.0)) * opacity
        fill = _rgba(marker.get("color", line_color), mopacity)
        mline = marker.get("line") or {}
        lwidth = float(mline.get("width", 0) or 0)
        lcolor = _rgba(mline.get("color", "#444444"), mopacity) if lwidth else None
        symbol = marker.get("symbol", "circle")
        for i in range(n):
            if np.isfinite(xs[i]) and np.isfinite(ys[i]):
                _draw_marker(draw, symbol, xs[i], ys[i], size[i], angle[i], fill, lcolor,
                             lwidth, k)


def _legend_items(data: list[dict]) -> list[dict]:
    return [tr for tr in data if tr.get("type", "scatter") == "scatter"
            and tr.get("showlegend", True) is not False and tr.get("name")]


def _draw_legend(image, draw, layout: dict, gs, items: list[dict], k: float) -> None:
    if not items or layout.get("showlegend") is False:
        return
    legend = layout.get("legend") or {}
    l, t, w, h = gs
    font = {**(layout.get("font") or {}), **(legend.get("font") or {})}
    size = float(font.get("size", 12))
    color = font.get("color", "#444444")
    x0 = l + float(legend.get("x", 0.0)) * w
    y = t + (1 - float(legend.get("y", 1.02))) * h
    row_h = max(size * _LINE_SPACING, 16.0) + 2 * 5  # item height and plotly's itemgap 5
    # items wrap to a new row past the plot area's width, as in plotly.js
    widths = [40 + _text_size(_lines(tr["name"], size))[0] + 5 for tr in items]
    rows, used = [0], 0.0
    for width in widths:
        if used and used + width > w * (1 - float(legend.get("x", 0.0))):
            rows.append(rows[-1] + 1)
            used = 0.0
        else:
            rows.append(rows[-1])
        used += width
    rows = rows[1:]
    pitch = 32.0  # px between row centres (measured against kaleido)
    # item centres as plotly.js places them (measured against kaleido: within ~2 px); a
    # legend anchored at its bottom grows upwards
    last = {"bottom": y - row_h / 2 - 1, "top": y + row_h / 2 + 1,
            "middle": y}.get(legend.get("yanchor", "auto"), y - row_h / 2)
    first = last - rows[-1] * pitch if legend.get("yanchor", "auto") == "bottom" else last
    x, row = x0, 0
    for tr, item_row in zip(items, rows):
        if item_row != row:
            x, row = x0, item_row
        cy = first + row * pitch
        marker, line = tr.get("marker") or {}, tr.get("line") or {}
        mode = str(tr.get("mode", "lines"))
        opacity = float(tr.get("opacity", 1.0))
        sx = x + 20
        if tr.get("fill") == "toself":
            fill = _rgba(tr.get("fillcolor") or line.get("color", "#444444"), opacity)
            draw.rectangle([(sx - 15) * k, (cy - 3) * k, (sx + 15) * k, (cy + 3) * k], fill=fill)
        elif "lines" in mode:
            draw.line([((sx - 15) * k, cy * k), ((sx + 15) * k, cy * k)],
                      fill=_rgba(line.get("color", "#444444"), opacity),
                      width=max(1, int(round(min(float(line.get("width", 2)), 5) * k))))
        if "markers" in mode:
            angle = _array(marker.get("angle", 0.0), ndim=0).ravel()
            angle = float(angle[0]) if angle.size else 0.0
            size_ = min(float(_array(marker.get("size", 6), ndim=0).ravel()[0]), 16.0)
            mline = marker.get("line") or {}
            lw = min(float(mline.get("width", 0) or 0), 2.0)
            mo = float(marker.get("opacity", 1.0)) * opacity
            _draw_marker(draw, marker.get("symbol", "circle"), sx * k, cy * k, size_, angle,
                         _rgba(marker.get("color", "#444444"), mo),
                         _rgba(mline.get("color", "#444444"), mo) if lw else None, lw, k)
        lines = _lines(tr["name"], size)
        _draw_text(draw, lines, x + 40, cy, "left", "middle", color, k)
        x += 40 + _text_size(lines)[0] + 5


def _tick_values(ax: _Axis) -> list[float]:
    dtick, tick0 = float(ax.spec["dtick"]), float(ax.spec.get("tick0", 0.0))
    lo, hi = sorted(ax.range)
    first = math.ceil((lo - tick0) / dtick - 1e-9)
    last = math.floor((hi - tick0) / dtick + 1e-9)
    return [tick0 + i * dtick for i in range(first, last + 1)]


def _tick_label(v: float, dtick: float) -> str:
    decimals = max(0, -int(math.floor(math.log10(dtick) + 1e-9))) if dtick < 1 else 0
    text = f"{abs(v):.{decimals}f}"
    return ("\u2212" + text) if v < 0 and float(text) != 0 else text


def _draw_axes(image, draw, layout: dict, axes: dict[str, _Axis], k: float) -> None:
    base_font = layout.get("font") or {}
    for name, ax in axes.items():
        spec = ax.spec
        if spec.get("visible") is False:
            continue
        font = {**base_font, **(spec.get("tickfont") or {})}
        size, color = float(font.get("size", 12)), font.get("color", "#444444")
        anchor = axes.get(spec.get("anchor") or ("y" if ax.letter == "x" else "x"))
        labels = []
        for v in _tick_values(ax):
            text = _tick_label(v, float(spec["dtick"]))
            p = float(ax.to_px(v))
            if ax.letter == "x":
                base = (anchor.domain_offset + anchor.domain_length) if anchor else 0.0
                _draw_text(draw, [(text, size, False)], p, base + 18.5, "center", "middle",
                           color, k)
            else:
                base = anchor.offset if anchor else 0.0
                _draw_text(draw, [(text, size, False)], base - 10, p, "right", "middle",
                           color, k)
            labels.append(_font(size).getlength(text))
        title = spec.get("title") or {}
        text = title.get("text") if isinstance(title, dict) else title
        if not text:
            continue
        tfont = {**base_font, **(title.get("font") or {} if isinstance(title, dict) else {})}
        # plotly.js: an axis title is 1.2 x the figure's font unless set
        tsize = float((title.get("font") or {}).get("size") if isinstance(title, dict) and (
            title.get("font") or {}).get("size") else round(1.2 * float(base_font.get("size", 12))))
        tcolor = tfont.get("color", "#444444")
        lines = _lines(text, tsize)
        centre = ax.offset + ax.length / 2
        if ax.letter == "x":
            base = (anchor.domain_offset + anchor.domain_length) if anchor else 0.0
            _draw_text(draw, lines, centre, base + 55.5, "center", "middle", tcolor, k)
        else:
            base = anchor.offset if anchor else 0.0
            offset = max(labels, default=0.0) + 10 + 4 + _text_size(lines)[1] / 2
            _draw_text(draw, lines, base - offset, centre, "center", "middle", tcolor, k,
                       angle=90, image=image)


def _annotation_anchor(value: str | None, pos: float, horizontal: bool) -> str:
    if value in (None, "auto"):
        if pos < 1 / 3:
            return "left" if horizontal else "bottom"
        if pos > 2 / 3:
            return "right" if horizontal else "top"
        return "center" if horizontal else "middle"
    return value


def _ref_px(ref: str, v: float, axes: dict[str, _Axis], gs, letter: str) -> float:
    l, t, w, h = gs
    ref = str(ref or "paper")
    if ref == "paper":
        return l + v * w if letter == "x" else t + (1 - v) * h
    if ref.endswith(" domain"):
        ax = axes[ref.split()[0]]
        return ax.offset + v * ax.length if letter == "x" else ax.offset + (1 - v) * ax.length
    return float(axes[ref].to_px(v))


def _draw_annotation(image, draw, layout: dict, ann: dict, axes, gs, k: float) -> None:
    if ann.get("visible", True) is False or not ann.get("text"):
        return
    font = {**(layout.get("font") or {}), **(ann.get("font") or {})}
    size, color = float(font.get("size", 12)), font.get("color", "#444444")
    x = _ref_px(ann.get("xref", "paper"), float(ann.get("x", 0.5)), axes, gs, "x")
    y = _ref_px(ann.get("yref", "paper"), float(ann.get("y", 0.5)), axes, gs, "y")
    x += float(ann.get("xshift", 0) or 0)
    y -= float(ann.get("yshift", 0) or 0)
    pad = float(ann.get("borderpad", 1)) + float(ann.get("borderwidth", 1))
    xanchor = _annotation_anchor(ann.get("xanchor"), float(ann.get("x", 0.5)), True)
    yanchor = _annotation_anchor(ann.get("yanchor"), float(ann.get("y", 0.5)), False)
    # the box (text + pad) is what the anchor places
    dx = {"left": pad, "center": 0.0, "right": -pad}[xanchor]
    dy = {"top": pad, "middle": 0.0, "bottom": -pad}[yanchor]
    _draw_text(draw, _lines(ann["text"], size), x + dx, y + dy, xanchor, yanchor, color, k,
               bgcolor=ann.get("bgcolor"), pad=pad)


def _draw_title(draw, layout: dict, width: int, height: int, k: float) -> None:
    title = layout.get("title") or {}
    text = title.get("text") if isinstance(title, dict) else title
    if not text:
        return
    font = {**(layout.get("font") or {}), **(title.get("font") or {})}
    size, color = float(font.get("size", 17)), font.get("color", "#444444")
    x = float(title.get("x", 0.5)) * width
    y = (1 - float(title.get("y", 0.98))) * height - 4.5  # plotly's baseline, measured
    _draw_text(draw, _lines(text, size), x, y, title.get("xanchor", "left")
               if title.get("xanchor") in ("left", "center", "right") else "center",
               title.get("yanchor", "top") if title.get("yanchor") in ("top", "middle", "bottom")
               else "top", color, k)


def _draw_image(base, img: dict, axes, rects, scale: float) -> None:
    """A layout image (PNG data URI, stretched over its data box) onto ``base``."""
    import base64
    import io

    from PIL import Image

    xa, ya = axes[img["xref"]], axes[img["yref"]]
    x0, x1 = float(img["x"]), float(img["x"]) + float(img["sizex"])
    y1, y0 = float(img["y"]), float(img["y"]) - float(img["sizey"])
    left, right = xa.to_px(x0) * scale, xa.to_px(x1) * scale
    top, bottom = ya.to_px(y1) * scale, ya.to_px(y0) * scale
    data = base64.b64decode(str(img["source"]).split(",", 1)[1])
    picture = Image.open(io.BytesIO(data)).convert("RGBA")
    w, h = int(round(right)) - int(round(left)), int(round(bottom)) - int(round(top))
    if w <= 0 or h <= 0:
        return
    picture = picture.resize((w, h), Image.NEAREST)
    opacity = float(img.get("opacity", 1.0))
    if opacity < 1.0:
        picture.putalpha(picture.getchannel("A").point(lambda a: round(a * opacity)))
    cx0, cy0, cx1, cy1 = rects[(img["xref"], img["yref"])]
    ox, oy = int(round(left)), int(round(top))
    box = (max(cx0 - ox, 0), max(cy0 - oy, 0), min(w, cx1 - ox), min(h, cy1 - oy))
    if box[2] > box[0] and box[3] > box[1]:
        piece = picture.crop(box)
        base.paste(piece, (ox + box[0], oy + box[1]), piece)


def _shape_box(shape: dict, axes, gs) -> tuple[float, float, float, float]:
    xr, yr = shape.get("xref", "x"), shape.get("yref", "y")
    x0 = _ref_px(xr, float(shape["x0"]), axes, gs, "x")
    x1 = _ref_px(xr, float(shape["x1"]), axes, gs, "x")
    y0 = _ref_px(yr, float(shape["y0"]), axes, gs, "y")
    y1 = _ref_px(yr, float(shape["y1"]), axes, gs, "y")
    return min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)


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
        Call :func:`unsupported` first: figures outside the subset are drawn wrongly.
    """
    from PIL import Image, ImageDraw

    layout = _merged_layout(states[0])
    gs, axes = _geometry(layout, width, height)
    W, H = int(round(width * scale)), int(round(height * scale))
    n_traces = len(states[0]["data"])
    frames = fig_dict.get("frames") or []
    updated: set[int] = set()
    for frame in frames:
        idx = frame.get("traces")
        updated.update(range(len(frame.get("data") or [])) if idx is None else map(int, idx))
    # plotly draws each subplot's heatmaps under its scatters, in trace order
    subplots: dict[tuple[str, str], list[int]] = {}
    for i, tr in enumerate(states[0]["data"]):
        subplots.setdefault(_subplot_of(tr), []).append(i)
    for key in subplots:
        subplots[key].sort(key=lambda i: (states[0]["data"][i].get("type", "scatter") != "heatmap", i))
    static_prefix = {key: [] for key in subplots}
    for key, order in subplots.items():
        for i in order:
            if i in updated:
                break
            static_prefix[key].append(i)
    rects = {}
    for key in subplots:
        xa, ya = axes[key[0]], axes[key[1]]
        rects[key] = (int(math.floor(xa.offset * scale)), int(math.floor(ya.offset * scale)),
                      int(math.ceil((xa.offset + xa.length) * scale)),
                      int(math.ceil((ya.offset + ya.length) * scale)))

    # below: paper, shapes below the traces, the traces no frame changes
    # RGB, so that RGBA ink blends (on an RGBA image Pillow would replace the pixels)
    base = Image.new("RGB", (W, H), (255, 255, 255))
    draw = ImageDraw.Draw(base, "RGBA")
    draw.rectangle([0, 0, W, H], fill=_rgba(layout.get("paper_bgcolor", "#ffffff")))
    for key, (x0, y0, x1, y1) in rects.items():
        draw.rectangle([x0, y0, x1 - 1, y1 - 1], fill=_rgba(layout.get("plot_bgcolor", "#ffffff")))
    shapes = layout.get("shapes") or []
    for shape in shapes:
        if shape.get("layer", "above") == "below":
            x0, y0, x1, y1 = _shape_box(shape, axes, gs)
            draw.rectangle([x0 * scale, y0 * scale, x1 * scale, y1 * scale],
                           fill=_rgba(shape.get("fillcolor", "rgba(0,0,0,0)"),
                                      float(shape.get("opacity", 1.0))))
    for img in layout.get("images") or []:  # below the traces, clipped to the plot area
        _draw_image(base, img, axes, rects, scale)
    for key, idxs in static_prefix.items():  # each clipped to its plot area
        x0, y0, x1, y1 = rects[key]
        region = base.crop((x0, y0, x1, y1))
        rdraw = ImageDraw.Draw(region, "RGBA")
        for i in idxs:
            _draw_trace(region, rdraw, states[0]["data"][i], axes[key[0]], axes[key[1]],
                        (x0 / scale, y0 / scale), scale)
        base.paste(region, (x0, y0))

    # above: shapes above, axes, titles, legend, the annotations every still shares
    top = Image.new("RGBA", (W, H), (0, 0, 0, 0))
    tdraw = ImageDraw.Draw(top, "RGBA")
    for shape in shapes:
        if shape.get("layer", "above") != "below":
            x0, y0, x1, y1 = _shape_box(shape, axes, gs)
            tdraw.rectangle([x0 * scale, y0 * scale, x1 * scale, y1 * scale],
                            fill=_rgba(shape.get("fillcolor", "rgba(0,0,0,0)"),
                                       float(shape.get("opacity", 1.0))))
    _draw_axes(top, tdraw, layout, axes, scale)
    _draw_title(tdraw, layout, width, height, scale)
    _draw_legend(top, tdraw, layout, gs, _legend_items(states[0]["data"]), scale)
    shared = [a for a in (layout.get("annotations") or [])
              if all(a in (s["layout"].get("annotations") or []) for s in states)]
    for ann in shared:
        _draw_annotation(top, tdraw, layout, ann, axes, gs, scale)
    background = base.copy()
    background.paste(top, (0, 0), top)
    # per plot area, once: the static picture at the supersampled size, and what lies on top
    under, over = {}, {}
    for key, (x0, y0, x1, y1) in rects.items():
        region = base.crop((x0, y0, x1, y1))
        under[key] = region.resize((region.width * _SS, region.height * _SS), Image.NEAREST)
        over[key] = top.crop((x0, y0, x1, y1))

    def render(k: int):
        state = states[k]
        im = background.copy()
        data = state["data"]
        if len(data) != n_traces:
            raise ValueError("every still must have the same traces")
        for key, order in subplots.items():
            x0, y0, x1, y1 = rects[key]
            region = under[key].copy()
            rdraw = ImageDraw.Draw(region, "RGBA")  # RGBA ink blends onto the RGB region
            xa, ya = axes[key[0]], axes[key[1]]
            for i in order[len(static_prefix[key]):]:
                _draw_trace(region, rdraw, data[i], xa, ya, (x0 / scale, y0 / scale),
                            scale * _SS)
            region = region.reduce(_SS)
            region.paste(over[key], (0, 0), over[key])
            im.paste(region, (x0, y0))
        own = [a for a in (state["layout"].get("annotations") or []) if a not in shared]
        if own:
            adraw = ImageDraw.Draw(im, "RGBA")
            for ann in own:
                _draw_annotation(im, adraw, layout, ann, axes, gs, scale)
        return im

    return render
