"""Legends and colorbars: their sizes, where plotly.js puts them, what they push, their
primitives.

The numbers are plotly.js's (``legend/draw.js`` and ``colorbar/draw.js`` of the plotly.js
that kaleido runs): legend items 40 px of symbol before the text, ``itemGap`` 5, rows of
``max(1.3 x size, 16) + 3`` px, groups ``tracegroupgap`` apart, wrapping at the plot width;
colorbars 30 px thick at x = 1.02 with 10 px pads, their title on top, their ticks an
autoranged axis of the shortened bar.
"""

from __future__ import annotations

import math

import numpy as np

from .axes import Axis, axis_ticks
from .spec import MID_SHIFT, as_array, font_of, jsround
from .paint import Group, Poly, Raster, Rect, Text, dash_pattern, marker_prims, rgba
from .text import LINE_SPACING, font_file, measure, text_prims, text_width

__all__ = [
    "FROM_TL",
    "FROM_BR",
    "legend_items",
    "place_legend",
    "place_colorbars",
    "legend_prims",
    "colorbar_prims",
    "colorscale_rgba",
]


FROM_TL = {"left": 0.0, "center": 0.5, "right": 1.0, "bottom": 1.0, "middle": 0.5, "top": 0.0}
FROM_BR = {"left": 1.0, "center": 0.5, "right": 0.0, "bottom": 0.0, "middle": 0.5, "top": 1.0}
_ITEM_GAP = 5.0
_ITEM_WIDTH = 30.0


def _x_anchor(value, x: float) -> str:
    if value in ("left", "center", "right"):
        return value
    return "right" if x >= 2 / 3 else "left" if x <= 1 / 3 else "center"


def _y_anchor(value, y: float) -> str:
    if value in ("top", "middle", "bottom"):
        return value
    return "top" if y >= 2 / 3 else "bottom" if y <= 1 / 3 else "middle"


# --- legend -----------------------------------------------------------------------------------

def legend_items(res) -> list[dict]:
    """The traces the legend lists, in its order (grouped by ``legendgroup`` when any trace
    has one), or [] when plotly.js shows no legend."""
    layout = res.layout
    candidates, count = [], 0
    for i, t in enumerate(res.traces):
        if t["visible"] is False or t["type"] != "scatter":
            continue
        shown = t.get("showlegend", True)
        if shown is False:
            continue
        count += 2 if t.get("showlegend") is True else 1
        candidates.append(dict(t, name=t.get("name") if t.get("name") is not None
                               else f"trace {i}"))
    show = layout.get("showlegend")
    if show is False or (show is None and count <= 1) or not candidates:
        return []
    if any(t.get("legendgroup") not in (None, "") for t in candidates):
        order, groups = [], {}
        for t in candidates:
            g = t.get("legendgroup") or f"\0{id(t)}"
            if g not in groups:
                groups[g] = []
                order.append(g)
            groups[g].append(t)
        return [dict(t, _group=k) for k, g in enumerate(order) for t in groups[g]]
    return candidates


def place_legend(res) -> dict | None:
    """Items with their positions, the legend box and its margin push (horizontal
    legends)."""
    items = legend_items(res)
    if not items:
        return None
    spec = res.layout.get("legend") or {}
    horizontal = spec.get("orientation") == "h"
    font = font_of(spec.get("font"), res.font)
    size = float(font["size"])
    l, t, w, h = res.size
    x = float(spec.get("x", 0.0 if horizontal else 1.02))
    y = float(spec.get("y", -0.1 if horizontal else 1.0))
    xanchor = _x_anchor(spec.get("xanchor", "left"), x)
    yanchor = _y_anchor(spec.get("yanchor", "top" if horizontal else "auto"), y)
    border = float(spec.get("borderwidth", 0) or 0)
    gap = float(spec.get("tracegroupgap", 10))
    p = _ITEM_WIDTH + 2 * _ITEM_GAP
    for it in items:
        block = measure(it["name"], font)
        it["_lines"] = block.lines
        it["_width"] = block.width
        it["_height"] = max(size * LINE_SPACING * block.lines, 16) + 3
    grouped = "_group" in items[0]
    below, above = y < 0 or (y == 0 and yanchor == "top"), y > 1 or (y == 1 and yanchor == "bottom")
    left_out = x < 0 or (x == 0 and xanchor == "right")
    right_out = x > 1 or (x == 1 and xanchor == "left")
    if left_out:
        max_w = (l + w) if (below or above) and xanchor == "left" else res.width / 2
    elif right_out:
        max_w = (res.width - l) if (below or above) and xanchor == "right" else res.width / 2
    else:
        max_w = w
    max_w = max(max_w, 2 * p)
    width = height = 0.0
    if grouped:
        row_w, col_x, row_y, row_h = 0.0, 0.0, 0.0, 0.0
        n_groups = items[-1]["_group"] + 1
        for g in range(n_groups):
            members = [it for it in items if it["_group"] == g]
            gw = max(p + it["_width"] for it in members)
            gh = 0.0
            for it in members:
                it["_dy"] = border + _ITEM_GAP + it["_height"] / 2 + gh
                gh += it["_height"]
            step = gw + _ITEM_GAP
            if col_x > 0 and step + border + col_x > max_w:
                row_w = max(row_w, col_x)
                col_x = 0.0
                row_y += row_h + gap
                row_h = gh
            else:
                row_h = max(row_h, gh)
            for it in members:
                it["_x"], it["_y"] = col_x, row_y + it["_dy"]
                it["_toggle"] = gw + _ITEM_GAP / 2
            col_x += step
        width = max(row_w, col_x) + border
        height = row_y + row_h + 2 * (border + _ITEM_GAP)
    else:
        total = sum(p + it["_width"] for it in items)
        one_row = total + 2 * border + (len(items) - 1) * _ITEM_GAP < max_w
        widest = max(p + it["_width"] for it in items)
        q = row_y = row_h = used = last = 0.0
        for it in items:
            own = p + it["_width"]
            step = (own if one_row else widest) + _ITEM_GAP
            if step + border + q - _ITEM_GAP >= max_w:
                used = max(used, last)
                q = 0.0
                row_y += row_h
                height += row_h
                row_h = 0.0
            it["_x"], it["_y"] = border + q, border + row_y + it["_height"] / 2 + _ITEM_GAP
            it["_toggle"] = own + _ITEM_GAP / 2
            last = q + own + _ITEM_GAP
            q += step
            row_h = max(row_h, it["_height"])
        if one_row:
            width, height = q + 2 * border, row_h + 2 * (border + _ITEM_GAP)
        else:
            width, height = max(used, last) + 2 * border, height + row_h + 2 * (border + _ITEM_GAP)
    width, height = math.ceil(width), math.ceil(height)
    eff_h = min(height, max(0.5 * res.height, 30))
    lx = l + w * x - FROM_TL[xanchor] * width
    ly = t + h * (1 - y) - FROM_TL[yanchor] * eff_h
    lx = min(max(lx, 0.0), res.width - width)
    ly = min(max(ly, 0.0), res.height - eff_h)
    push = {"x": x, "y": y, "l": width * FROM_TL[xanchor], "r": width * FROM_BR[xanchor],
            "b": eff_h * FROM_BR[yanchor], "t": eff_h * FROM_TL[yanchor]}
    return {"items": items, "x": lx, "y": ly, "width": width, "height": eff_h,
            "font": font, "spec": spec, "push": push}


def legend_prims(res) -> list:
    """The legend box and its items' symbols and texts."""
    leg = res.legend
    if not leg:
        return []
    spec, font = leg["spec"], leg["font"]
    size = float(font["size"])
    color = rgba(font["color"])
    prims = []
    bg = rgba(spec.get("bgcolor", res.layout.get("paper_bgcolor", "#fff")))
    bw = float(spec.get("borderwidth", 0) or 0)
    if bg[3] or bw:
        prims.append(Rect(leg["x"] + bw / 2, leg["y"] + bw / 2, leg["x"] + leg["width"] - bw / 2,
                          leg["y"] + leg["height"] - bw / 2, fill=bg if bg[3] else None,
                          stroke=rgba(spec.get("bordercolor", "#444")) if bw else None,
                          width=bw, crisp=True))
    for it in leg["items"]:
        ox, oy = leg["x"] + it["_x"], leg["y"] + it["_y"]
        opacity = float(it.get("opacity", 1.0)) * (0.5 if it["visible"] == "legendonly" else 1.0)
        symbol = _legend_symbol(it, ox, oy)
        if symbol and opacity < 1:
            prims.append(Group(symbol, opacity, (ox, oy - 12, ox + 40, oy + 12)))
        else:
            prims += symbol
        first = oy - size * LINE_SPACING * ((it["_lines"] - 1) / 2 - 0.3)
        prims += text_prims(it["name"], font, ox + 2 * _ITEM_GAP + _ITEM_WIDTH, first,
                            "start", color)
    return prims


def _legend_symbol(tr: dict, ox: float, oy: float) -> list:
    out = []
    mode = str(tr.get("mode", "lines"))
    line = tr.get("line") or {}
    marker = tr.get("marker") or {}
    if tr.get("fill") == "toself":
        fill = tr.get("fillcolor") or line.get("color", "#444")
        out.append(Poly(np.array([[ox + 5, oy - 2], [ox + 35, oy - 2], [ox + 35, oy + 4],
                                  [ox + 5, oy + 4]]), fill=rgba(fill)))
    if "lines" in mode and float(line.get("width", 2)) > 0:

        width = min(float(line.get("width", 2)), 5.0)
        out.append(Poly(np.array([[ox + 5, oy], [ox + 35, oy]]), closed=False,
                        stroke=rgba(line.get("color", "#444")), width=width,
                        dash=dash_pattern(line.get("dash"), width)))
    if "markers" in mode:

        size = min(float(as_array(marker.get("size", 6), ndim=0).ravel()[0]), 16.0)
        angle = as_array(marker.get("angle", 0.0), ndim=0).ravel()
        color = marker.get("color", line.get("color", "#444"))
        if isinstance(color, (list, tuple)):
            color = color[0] if color else "#444"
        out += marker_prims(str(marker.get("symbol", "circle")), ox + 20, oy, size,
                            float(angle[0]) if angle.size else 0.0, color, marker)
    return out


# --- colorbars --------------------------------------------------------------------------------

def colorscale_rgba(scale, values: np.ndarray) -> np.ndarray:
    """RGBA (0-255, rounded as plotly.js) of a colorscale ``[[v, colour], ...]`` at ``values``
    in [0, 1] (NaN -> transparent)."""
    stops = np.array([float(v) for v, _ in scale])
    cols = np.array([rgba(c) for _, c in scale], dtype=float)
    v = np.clip(np.nan_to_num(values, nan=0.0), 0, 1)
    out = np.stack([np.interp(v, stops, cols[:, i]) for i in range(4)], axis=-1)
    out = np.round(out).astype(np.uint8)
    out[~np.isfinite(values)] = 0
    return out


def place_colorbars(res, margin: dict) -> list[dict]:
    """Geometry and margin push of each heatmap's colorbar (vertical, title on top)."""
    out = []
    l, t, w, h = res.size
    for tr in res.traces:
        if tr["type"] != "heatmap" or tr["visible"] is not True or tr.get("showscale") is False:
            continue
        cb = tr.get("colorbar") or {}
        z = as_array(tr.get("z"), ndim=2)
        zmin = float(tr["zmin"]) if tr.get("zmin") is not None else float(np.nanmin(z))
        zmax = float(tr["zmax"]) if tr.get("zmax") is not None else float(np.nanmax(z))
        tickfont = font_of(cb.get("tickfont"), res.font)
        title = cb.get("title") or {}
        title = {"text": title} if isinstance(title, str) else dict(title)
        tfont = font_of(title.get("font"), {**tickfont, "size": jsround(1.2 * tickfont["size"])})
        xpad, ypad = float(cb.get("xpad", 10)), float(cb.get("ypad", 10))
        outline = float(cb.get("outlinewidth", 1))
        border = float(cb.get("borderwidth", 0))
        thick = jsround(float(cb.get("thickness", 30)))
        cbx, cby = float(cb.get("x", 1.02)), float(cb.get("y", 0.5))
        length = jsround(float(cb.get("len", 1)) * h)
        x_left = jsround(cbx * w + xpad)               # relative to the plot's left
        q = cby - 0.5 * length / h                       # yanchor middle
        d0, d1 = q + ypad / h, q + length / h - ypad / h
        text = title.get("text") or ""
        title_h = 0.0
        title_x = xpad + l + w * cbx - outline / 2
        title_y = (ypad + t + h * (1 - q - length / h) + 3 + float(tfont["size"]) * 0.75
                   - outline / 2)
        tw = 0.0
        if text:
            block = measure(text, tfont)
            tw, title_h = block.width, block.height + 5
            d1 -= title_h / h
        ax = Axis(id="cb", spec={"tickmode": cb.get("tickmode", "auto"), "dtick": cb.get("dtick"),
                                 "tick0": cb.get("tick0", 0.0), "nticks": cb.get("nticks")},
                  letter="y")
        if ax.spec["dtick"] is not None:
            ax.spec["tickmode"] = "linear"
        ax.offset, ax.length = t + (1 - d1) * h, (d1 - d0) * h
        ax.range = [zmin, zmax]
        axis_ticks(ax)
        tsize = float(tickfont["size"])
        tpath = font_file(tickfont["family"])
        label_x = l + x_left + thick + outline / 2 + 0.2 * tsize + 0.5
        labels = [(txt, label_x, float(ax.to_px(v)) + MID_SHIFT * tsize) for v, txt in ax.ticks]
        label_w = max((text_width(txt, tpath, tsize) for txt, _, _ in labels), default=0.0)
        pe = thick + outline / 2 + label_w
        if text:
            pe = max(pe, title_x + tw - l - x_left)
        full = 2 * xpad + pe + border + outline / 2
        out.append({
            "trace": tr, "font": tickfont, "title": text, "title_font": tfont,
            "title_xy": (title_x, title_y), "labels": labels,
            "bar": (l + x_left, ax.offset, l + x_left + thick, ax.offset + ax.length),
            "range": (zmin, zmax), "outline": outline,
            "outline_color": cb.get("outlinecolor", "#444"),
            "push": {"x": cbx, "y": 0.5, "l": 0.0, "r": full, "t": 0.0, "b": 0.0,
                     "yt": cby + float(cb.get("len", 1)) * 0.5,
                     "yb": cby - float(cb.get("len", 1)) * 0.5},
        })
    return out


def colorbar_prims(res, scale: float) -> list:
    prims = []
    for cb in res.colorbars:
        tr = cb["trace"]
        x0, y0, x1, y1 = cb["bar"]
        n = max(2, int(round((y1 - y0) * scale)))
        frac = 1 - (np.arange(n) + 0.5) / n  # top row first
        col = colorscale_rgba(_scale(tr), frac)
        col[:, 3] = 255  # colorbars are opaque, whatever the colorscale's alpha
        prims.append(Raster(x0, y0, x1, y1, col.reshape(n, 1, 4)))
        if cb["outline"] > 0:
            prims.append(Rect(x0, y0, x1, y1, stroke=rgba(cb["outline_color"]),
                              width=cb["outline"], crisp=True))
        font = cb["font"]
        path = font_file(font["family"])
        for txt, x, y in cb["labels"]:
            prims.append(Text(x, y, txt, path, float(font["size"]), rgba(font["color"])))
        if cb["title"]:
            tf = cb["title_font"]
            tx, ty = cb["title_xy"]
            prims += text_prims(cb["title"], tf, tx, ty, "start", rgba(tf["color"]))
    return prims


def _scale(tr: dict):
    scale = tr.get("colorscale")
    if tr.get("reversescale"):
        scale = [[1 - float(v), c] for v, c in reversed(scale)]
    return scale
