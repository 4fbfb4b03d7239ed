"""Pixels from drawing primitives: colours, the primitives, the canvas.

The scene (:mod:`.scene`) describes a figure as a list of primitives in plotly.js's paint
order - rectangles, polygons and polylines, ellipses, text, raster images and groups with
an opacity - in layout pixels; :class:`Canvas` paints them with Pillow at any scale.

* **Anti-aliasing.** Pillow does not anti-alias polygons and lines, so consecutive vector
  primitives are drawn once onto a transparent premultiplied (``RGBa``) layer enlarged
  :data:`SUPERSAMPLE` times, which is reduced and laid over the canvas (on that layer an
  ink replaces what lies under it, so a translucent one that overlaps an earlier one
  starts a new layer). Strokes become polygons (quads with round joins), so lines and
  fills share one rasterisation. Grid lines, ticks and outlines are "crisp" (plotly.js's
  ``shape-rendering: crispEdges``): snapped to whole pixels, not smoothed. Text is drawn at
  the final size (FreeType smooths it), with libraqm's kerning, in the fonts :mod:`.text`
  picks.
* **Transparency.** plotly figures usually have a transparent paper, and kaleido's PNGs keep
  it. The canvas is painted twice, on white and on black; a pixel's alpha is 1 - (white -
  black) and its colour the black result divided by the alpha, exact for any stack of
  "over" blends. Opaque papers and animation frames use the white canvas only.
* **Group opacity** (a trace's ``opacity``): the children are painted onto a copy of the
  region, which is then blended with the original by the opacity - how a browser
  composites a group.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .shapes import dashed, marker_shape, stroke_polygons
from .text import Box, Color, Text, _font  # noqa: F401 (Text: drawn here, made there)

__all__ = [
    "SUPERSAMPLE",
    "rgba",
    "Rect",
    "Line",
    "Poly",
    "Ellipse",
    "Text",
    "Raster",
    "Group",
    "Canvas",
    "dash_pattern",
    "marker_prims",
]


SUPERSAMPLE = 2  # sub-pixels per pixel and axis for polygons, lines and markers



# --- colours ----------------------------------------------------------------------------------

@functools.lru_cache(maxsize=512)
def rgba(color: Any, opacity: float = 1.0) -> Color:
    """(r, g, b, a) of a CSS colour (``#rgb``, ``#rrggbb``, ``rgb()``, ``rgba()``, names)
    with its alpha times ``opacity``."""
    from PIL import ImageColor

    c = str(color).strip()
    m = re.match(r"rgba?\(([^)]*)\)", c.replace(" ", ""))
    if m:
        parts = [float(p) for p in m.group(1).split(",")]
        r, g, b = (int(round(v)) for v in parts[:3])
        a = parts[3] if len(parts) > 3 else 1.0
    elif c.lower() == "transparent":
        r, g, b, a = 0, 0, 0, 0.0
    else:
        rgb = ImageColor.getrgb(c)
        r, g, b = rgb[:3]
        a = rgb[3] / 255 if len(rgb) > 3 else 1.0
    return r, g, b, int(round(255 * max(0.0, min(1.0, a * opacity))))


# --- primitives (layout px; ``clip`` a layout-px rectangle or None) ---------------------------



@dataclass
class Rect:
    x0: float
    y0: float
    x1: float
    y1: float
    fill: Color | None = None
    stroke: Color | None = None
    width: float = 0.0
    crisp: bool = False
    clip: Box | None = None


@dataclass
class Line:
    """A crisp horizontal or vertical line (grid, tick, zero line)."""
    x0: float
    y0: float
    x1: float
    y1: float
    color: Color
    width: float = 1.0
    clip: Box | None = None


@dataclass
class Poly:
    points: np.ndarray  # (n, 2)
    closed: bool = True
    fill: Color | None = None
    stroke: Color | None = None
    width: float = 0.0
    dash: tuple | None = None  # (on, off) px
    clip: Box | None = None


@dataclass
class Ellipse:
    cx: float
    cy: float
    rx: float
    ry: float
    fill: Color | None = None
    stroke: Color | None = None
    width: float = 0.0
    clip: Box | None = None


@dataclass
class Raster:
    x0: float
    y0: float
    x1: float
    y1: float
    pixels: np.ndarray  # (h, w, 4) uint8, stretched over the box (nearest neighbour)
    clip: Box | None = None


@dataclass
class Group:
    children: list
    opacity: float
    box: Box  # layout px bounding the children
    clip: Box | None = None


_VECTOR = (Rect, Poly, Ellipse)


# --- the canvas -------------------------------------------------------------------------------

class Canvas:
    """Paints primitives at ``scale`` pixels per layout pixel onto white (and black, for
    transparency) images; :meth:`rgba` / :meth:`rgb` give the result."""

    def __init__(self, width: float, height: float, scale: float = 1.0, *,
                 transparent: bool = True, images: list | None = None,
                 origin: tuple[int, int] = (0, 0)):
        from PIL import Image

        self.k = float(scale)
        self.origin = origin
        if images is None:
            size = (int(round(width * scale)), int(round(height * scale)))
            images = [Image.new("RGB", size, (255, 255, 255))]
            if transparent:
                images.append(Image.new("RGB", size, (0, 0, 0)))
        self.images = images

    @property
    def size(self) -> tuple[int, int]:
        return self.images[0].size

    def copy(self) -> "Canvas":
        return Canvas(0, 0, self.k, images=[im.copy() for im in self.images], origin=self.origin)

    # pixel boxes -----------------------------------------------------------------------
    def _pixel_box(self, box: Box, pad: float = 0.0) -> tuple[int, int, int, int]:
        k, (ox, oy) = self.k, self.origin
        return (int(math.floor(box[0] * k - pad)) - ox, int(math.floor(box[1] * k - pad)) - oy,
                int(math.ceil(box[2] * k + pad)) - ox, int(math.ceil(box[3] * k + pad)) - oy)

    def _clip_box(self, clip: Box | None) -> tuple[int, int, int, int]:
        w, h = self.size
        if clip is None:
            return 0, 0, w, h
        k, (ox, oy) = self.k, self.origin
        return (max(0, int(round(clip[0] * k)) - ox), max(0, int(round(clip[1] * k)) - oy),
                min(w, int(round(clip[2] * k)) - ox), min(h, int(round(clip[3] * k)) - oy))

    @staticmethod
    def _meet(a, b):
        box = (max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3]))
        return box if box[2] > box[0] and box[3] > box[1] else None

    # painting --------------------------------------------------------------------------
    def paint(self, prims: Sequence) -> "Canvas":
        i = 0
        while i < len(prims):
            p = prims[i]
            if isinstance(p, _VECTOR) and not (isinstance(p, Rect) and p.crisp):
                j = i + 1
                while (j < len(prims) and isinstance(prims[j], _VECTOR)
                       and not (isinstance(prims[j], Rect) and prims[j].crisp)
                       and prims[j].clip == p.clip):
                    j += 1
                self._vectors(prims[i:j])
                i = j
                continue
            if isinstance(p, Text):
                self._text(p)
            elif isinstance(p, (Line, Rect)):
                self._crisp(p)
            elif isinstance(p, Raster):
                self._raster(p)
            elif isinstance(p, Group):
                self._group(p)
            i += 1
        return self

    def _crisp(self, p) -> None:
        from PIL import ImageDraw

        k, (ox, oy) = self.k, self.origin
        clip = self._clip_box(p.clip)

        def span(a, b, w):  # a band of width w centred on [a, b], snapped to pixels
            lo, hi = min(a, b) * k, max(a, b) * k
            if hi - lo < 1e-9:
                lo = int(math.floor(lo - w * k / 2 + 0.5))
                return lo, lo + max(1, int(round(w * k)))
            return int(math.floor(lo + 0.5)), int(math.floor(hi + 0.5))

        if isinstance(p, Line):
            x0, x1 = span(p.x0, p.x1, p.width)
            y0, y1 = span(p.y0, p.y1, p.width)
            boxes = [((x0 - ox, y0 - oy, x1 - ox, y1 - oy), p.color)]
        else:
            x0, x1 = int(math.floor(p.x0 * k + 0.5)), int(math.floor(p.x1 * k + 0.5))
            y0, y1 = int(math.floor(p.y0 * k + 0.5)), int(math.floor(p.y1 * k + 0.5))
            boxes = []
            if p.fill is not None and p.fill[3]:
                boxes.append(((x0 - ox, y0 - oy, x1 - ox, y1 - oy), p.fill))
            if p.stroke is not None and p.stroke[3] and p.width > 0:
                w = max(1, int(round(p.width * k)))
                h = w // 2
                for b in ((x0 - h, y0 - h, x1 + w - h, y0 - h + w),
                          (x0 - h, y1 - h, x1 + w - h, y1 - h + w),
                          (x0 - h, y0 - h + w, x0 - h + w, y1 - h),
                          (x1 - h, y0 - h + w, x1 - h + w, y1 - h)):
                    boxes.append(((b[0] - ox, b[1] - oy, b[2] - ox, b[3] - oy), p.stroke))
        for box, color in boxes:
            box = self._meet(box, clip)
            if box is None:
                continue
            for im in self.images:
                ImageDraw.Draw(im, "RGBA").rectangle([box[0], box[1], box[2] - 1, box[3] - 1],
                                                     fill=color)

    def _vectors(self, prims) -> None:
        """Consecutive polygons, lines and ellipses: drawn once, supersampled, on a
        transparent premultiplied layer (an opaque ink replaces what is under it, which is
        what "over" does), reduced, and laid over every canvas image."""
        boxes = [self._bounds(p) for p in prims]
        # a translucent primitive over an earlier one of the same batch must blend with
        # it: it starts a new batch
        start, union = 0, None
        for i, (p, b) in enumerate(zip(prims, boxes)):
            if union is not None and _translucent(p) and self._meet(b, union) is not None:
                self._batch(prims[start:i], boxes[start:i])
                start, union = i, None
            union = b if union is None else (min(union[0], b[0]), min(union[1], b[1]),
                                             max(union[2], b[2]), max(union[3], b[3]))
        self._batch(prims[start:], boxes[start:])

    def _batch(self, prims, boxes) -> None:
        from PIL import Image, ImageDraw

        if not prims:
            return
        k, ss = self.k, SUPERSAMPLE
        box = (min(b[0] for b in boxes), min(b[1] for b in boxes),
               max(b[2] for b in boxes), max(b[3] for b in boxes))
        box = self._meet(box, self._clip_box(prims[0].clip))
        if box is None:
            return
        ox, oy = self.origin
        fx, fy = box[0] + ox, box[1] + oy  # absolute pixel of the region's corner

        def pt(x, y):  # Pillow fills [ceil(x0 - 0.5), floor(x1)]: a quarter off both
            return ((x * k - fx) * ss - 0.25, (y * k - fy) * ss - 0.25)

        w, h = box[2] - box[0], box[3] - box[1]
        layer = Image.new("RGBa", (w * ss, h * ss), (0, 0, 0, 0))
        draw = ImageDraw.Draw(layer)
        for p in prims:
            self._draw_vector(draw, layer, _premultiplied(p), pt, k * ss)
        small = layer.reduce(ss).convert("RGBA")
        rgb, alpha = small.convert("RGB"), small.getchannel("A")
        for im in self.images:
            im.paste(rgb, box[:2], alpha)

    def _bounds(self, p) -> tuple[int, int, int, int]:
        if isinstance(p, Ellipse):
            pad = (p.width / 2 + 1) * self.k
            return self._pixel_box((p.cx - p.rx, p.cy - p.ry, p.cx + p.rx, p.cy + p.ry), pad)
        if isinstance(p, Rect):
            return self._pixel_box((p.x0, p.y0, p.x1, p.y1), (p.width / 2 + 1) * self.k)
        pts = np.asarray(p.points, dtype=float)
        ok = np.isfinite(pts).all(axis=1)
        if not ok.any():
            return (0, 0, 0, 0)
        pts = pts[ok]
        return self._pixel_box((pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(),
                                pts[:, 1].max()), (p.width / 2 + 1) * self.k)

    def _draw_vector(self, draw, big, p, pt, f: float) -> None:
        if isinstance(p, Ellipse):
            cx, cy = pt(p.cx, p.cy)
            cx, cy = cx + 0.25, cy + 0.25  # ellipses take inclusive pixel boxes instead
            rx, ry = p.rx * f, p.ry * f
            if p.fill is not None and p.fill[3]:
                draw.ellipse([cx - rx, cy - ry, cx + rx - 1, cy + ry - 1], fill=p.fill)
            if p.stroke is not None and p.stroke[3] and p.width > 0:
                h = p.width * f / 2
                draw.ellipse([cx - rx - h, cy - ry - h, cx + rx + h - 1, cy + ry + h - 1],
                             outline=p.stroke, width=max(1, int(round(p.width * f))))
            return
        if isinstance(p, Rect):  # SVG rectangles: mitred corners, the stroke centred
            (ax, ay), (bx, by) = pt(p.x0, p.y0), pt(p.x1, p.y1)
            if p.fill is not None and p.fill[3]:
                draw.polygon([(ax, ay), (bx, ay), (bx, by), (ax, by)], fill=p.fill)
            if p.stroke is not None and p.stroke[3] and p.width > 0:
                h = p.width * f / 2
                for x0, y0, x1, y1 in ((ax - h, ay - h, bx + h, ay + h),
                                       (ax - h, by - h, bx + h, by + h),
                                       (ax - h, ay + h, ax + h, by - h),
                                       (bx - h, ay + h, bx + h, by - h)):
                    draw.polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], fill=p.stroke)
            return
        closed, fill, stroke, width, dash = p.closed, p.fill, p.stroke, p.width, p.dash
        for run in _runs(p.points, pt):
            if closed and fill is not None and fill[3] and len(run) > 2:
                draw.polygon(run, fill=fill)
            if stroke is None or not stroke[3] or width <= 0 or len(run) < 2:
                continue
            line = run + run[:2] if closed else run
            pieces = [line] if dash is None else dashed(line, dash[0] * f, dash[1] * f)
            # (on the layer each ink replaces: overlapping segments do not darken)
            for q in (q for piece in pieces for q in stroke_polygons(piece, width * f)):
                draw.polygon(q, fill=stroke)

    def _text(self, p: Text) -> None:
        from PIL import ImageDraw

        if not p.text or not p.color[3]:
            return
        k, (ox, oy) = self.k, self.origin
        font = _font(p.font, p.size * k)
        anchor = {"start": "ls", "middle": "ms", "end": "rs"}[p.anchor]
        x, y = p.x * k - ox, p.y * k - oy
        clip = self._clip_box(p.clip)
        if not p.angle:
            if p.clip is None:
                for im in self.images:
                    ImageDraw.Draw(im, "RGBA").text((x, y), p.text, font=font, fill=p.color,
                                                    anchor=anchor)
                return
            mask, (mx, my) = _text_mask(p.text, font, anchor, 0.0)
        else:
            mask, (mx, my) = _text_mask(p.text, font, anchor, p.angle)
        left, top = int(round(x - mx)), int(round(y - my))
        box = self._meet((left, top, left + mask.width, top + mask.height), clip)
        if box is None:
            return
        mask = mask.crop((box[0] - left, box[1] - top, box[2] - left, box[3] - top))
        if p.color[3] < 255:
            mask = mask.point(lambda v: v * p.color[3] // 255)
        for im in self.images:
            im.paste(p.color[:3], box[:2] + box[2:], mask)

    def _raster(self, p: Raster) -> None:
        from PIL import Image

        k, (ox, oy) = self.k, self.origin
        x0, y0 = int(math.floor(p.x0 * k + 0.5)) - ox, int(math.floor(p.y0 * k + 0.5)) - oy
        x1, y1 = int(math.floor(p.x1 * k + 0.5)) - ox, int(math.floor(p.y1 * k + 0.5)) - oy
        if x1 <= x0 or y1 <= y0:
            return
        img = Image.fromarray(np.ascontiguousarray(p.pixels), "RGBA").resize(
            (x1 - x0, y1 - y0), Image.NEAREST)
        box = self._meet((x0, y0, x1, y1), self._clip_box(p.clip))
        if box is None:
            return
        img = img.crop((box[0] - x0, box[1] - y0, box[2] - x0, box[3] - y0))
        rgb, alpha = img.convert("RGB"), img.getchannel("A")
        for im in self.images:
            im.paste(rgb, box[:2], alpha)

    def _group(self, g: Group) -> None:
        from PIL import Image

        box = self._meet(self._pixel_box(g.box, 2 * self.k), self._clip_box(g.clip))
        if box is None:
            return
        ox, oy = self.origin
        below = [im.crop(box) for im in self.images]
        sub = Canvas(0, 0, self.k, images=[b.copy() for b in below],
                     origin=(box[0] + ox, box[1] + oy))
        sub.paint(g.children)
        for im, old, new in zip(self.images, below, sub.images):
            im.paste(Image.blend(old, new, float(g.opacity)), box[:2])

    # results -----------------------------------------------------------------------------
    def rgb(self):
        """The picture on white (an RGB ``PIL.Image``)."""
        return self.images[0]

    def rgba(self):
        """The picture with its transparency (RGBA ``PIL.Image``; opaque if painted on
        white only)."""
        from PIL import Image, ImageChops

        if len(self.images) == 1:
            return self.images[0].convert("RGBA")
        white, black = self.images
        # white - black = (1 - alpha) x 255 in every channel; black = colour x alpha
        alpha = ImageChops.invert(ImageChops.subtract(white, black).convert("L"))
        return Image.merge("RGBa", (*black.split(), alpha)).convert("RGBA")


def _translucent(p) -> bool:
    return any(c is not None and 0 < c[3] < 255 for c in (p.fill, p.stroke))


def _pm(c):
    return None if c is None else (c[0] * c[3] // 255, c[1] * c[3] // 255, c[2] * c[3] // 255,
                                   c[3])


def _premultiplied(p):
    """The primitive with its inks premultiplied by their alpha (for an ``RGBa`` layer)."""
    import copy

    q = copy.copy(p)
    q.fill, q.stroke = _pm(p.fill), _pm(p.stroke)
    return q


def _runs(points, pt) -> list[list[tuple[float, float]]]:
    """Runs of finite points in pixel coordinates (plotly breaks lines at gaps)."""
    pts = np.asarray(points, dtype=float)
    runs, cur = [], []
    for x, y in pts:
        if math.isfinite(x) and math.isfinite(y):
            cur.append(pt(x, y))
        elif cur:
            runs.append(cur)
            cur = []
    if cur:
        runs.append(cur)
    return runs


def _text_mask(text: str, font, anchor: str, angle: float):
    """(L mask of the text, (x, y) of its anchor point in the mask), turned by ``angle``."""
    from PIL import Image, ImageDraw

    l, t, r, b = font.getbbox(text, anchor=anchor)
    pad = 2
    w, h = int(math.ceil(r - l)) + 2 * pad, int(math.ceil(b - t)) + 2 * pad
    mask = Image.new("L", (w, h), 0)
    ax, ay = pad - l, pad - t
    ImageDraw.Draw(mask).text((ax, ay), text, font=font, fill=255, anchor=anchor)
    if not angle:
        return mask, (ax, ay)
    side = int(math.ceil(2 * math.hypot(max(ax, w - ax), max(ay, h - ay)))) + 2
    square = Image.new("L", (side, side), 0)
    c = side / 2
    square.paste(mask, (int(round(c - ax)), int(round(c - ay))))
    # PIL turns counter-clockwise for positive angles; SVG's rotate() clockwise
    return square.rotate(-angle, resample=Image.BICUBIC, center=(c, c)), (c, c)


# --- plotly dashes and markers as primitives --------------------------------------------

def dash_pattern(dash, width: float):
    """(on, off) px of plotly's ``dash`` names for a line of ``width`` px."""
    if dash in (None, "solid"):
        return None
    d = max(float(width), 3.0)
    return {"dot": (d, d), "dash": (3 * d, 3 * d), "longdash": (5 * d, 5 * d)}[dash]


def marker_prims(symbol: str, x: float, y: float, size: float, angle: float, color,
                 marker: dict, opacity: float = 1.0, clip=None) -> list:
    """One plotly marker at (x, y) px."""
    is_open = symbol.endswith("-open")
    base = symbol[:-5] if is_open else symbol
    mline = marker.get("line") or {}
    lw = float(mline.get("width", 0) or 0)
    mo = float(marker.get("opacity", 1.0)) * opacity
    fill = None if is_open else rgba(color, mo)
    if is_open:
        stroke, lw = rgba(color, mo), (lw or 1.0)
    else:
        lcolor = mline.get("color", "#444")
        stroke = rgba(lcolor if isinstance(lcolor, str) else "#444", mo) if lw else None
    kind, shape = marker_shape(base, size / 2, angle)
    if kind == "circle":
        return [Ellipse(x, y, shape, shape, fill=fill, stroke=stroke, width=lw, clip=clip)]
    return [Poly(poly + [x, y], closed=True, fill=fill, stroke=stroke, width=lw, clip=clip)
            for poly in shape]
