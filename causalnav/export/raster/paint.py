"""Pixels: CSS colours and a :class:`Canvas` that paints in layout pixels at any scale.

A trace's lines, fills and markers (:class:`Marks`) are drawn together by Pillow on a
transparent premultiplied layer :data:`SUPERSAMPLE` times larger, reduced (the
anti-aliasing) and laid over the picture with the trace's opacity, as a browser composites
an SVG group (an ink replaces what it covers on the layer: a trace does not darken where its
own marks overlap). Rectangles snap to whole pixels (plotly.js's ``crispEdges``), images
stretch over their box, text is FreeType's at the final size.
"""

from __future__ import annotations

import functools
import itertools
import math
import re

import numpy as np

from .text import font, runs

SUPERSAMPLE = 3  # sub-pixels per pixel and axis for lines, fills and markers


@functools.lru_cache(maxsize=512)
def rgba(color, opacity: float = 1.0) -> tuple[int, int, int, int]:
    """(r, g, b, a), 0-255, of a CSS colour with its alpha times ``opacity``."""
    from PIL import ImageColor

    c = str(color).strip()
    m = re.match(r"rgba?\(([^)]*)\)", c.replace(" ", ""))
    if m:
        parts = [float(p) for p in m.group(1).split(",")]
        rgb, a = [round(v) for v in parts[:3]], parts[3] if len(parts) > 3 else 1.0
    else:
        rgb = list(ImageColor.getrgb(c))
        a = rgb.pop(3) / 255 if len(rgb) > 3 else 1.0
    red, green, blue = rgb[:3]
    return red, green, blue, round(255 * max(0.0, min(1.0, a * opacity)))


def dashed(points: list, on: float, off: float) -> list:
    """A polyline split into dashes of ``on`` px, ``off`` px apart."""
    pieces, cur, pos, drawing, period = [], [points[0]], 0.0, True, on
    for (x0, y0), (x1, y1) in itertools.pairwise(points):
        seg, t = math.hypot(x1 - x0, y1 - y0), 0.0
        while seg - t > period - pos:
            t += period - pos
            p = (x0 + (x1 - x0) * t / seg, y0 + (y1 - y0) * t / seg)
            if drawing:
                pieces.append(cur + [p])
            cur, drawing, pos = [p], not drawing, 0.0
            period = on if drawing else off
        pos += seg - t
        if drawing:
            cur.append((x1, y1))
    return pieces + [cur] if drawing and len(cur) > 1 else pieces


def _meet(a, b):
    box = (max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3]))
    return box if box[2] > box[0] and box[3] > box[1] else None


class Canvas:
    """Paints onto an RGB ``PIL.Image`` at ``scale`` pixels per layout pixel. Boxes are
    ``(x0, y0, x1, y1)`` in layout pixels; a ``clip`` box limits what a call paints."""

    def __init__(self, image, scale: float = 1.0):
        self.image, self.k = image, float(scale)

    def pixels(self, box, *, snap: bool = True) -> tuple[int, int, int, int]:
        """The pixel box of a layout box: the nearest edges, or every pixel it touches."""
        if snap:
            return tuple(math.floor(v * self.k + 0.5) for v in box)
        lo, hi = (math.floor(v * self.k) for v in box[:2]), (math.ceil(v * self.k) for v in box[2:])
        return (*lo, *hi)

    def visible(self, px, clip=None):
        """A pixel box met with the image and the clip, or None."""
        out = _meet(px, (0, 0) + self.image.size)
        return out if out is None or clip is None else _meet(out, self.pixels(clip))

    def rect(self, box, color, clip=None) -> None:
        """A crisp filled rectangle."""
        from PIL import ImageDraw

        px = self.visible(self.pixels(box), clip)
        if px is not None and color[3]:  # Pillow's rectangle includes its far edges
            draw = ImageDraw.Draw(self.image, "RGBA")
            draw.rectangle([px[0], px[1], px[2] - 1, px[3] - 1], fill=color)

    def picture(self, image, box, clip=None) -> None:
        """An RGBA ``PIL.Image`` stretched over ``box`` (nearest neighbour)."""
        full = self.pixels(box)
        px = self.visible(full, clip)
        if px is not None:
            im = image.resize((full[2] - full[0], full[3] - full[1]), 0).crop(
                (px[0] - full[0], px[1] - full[1], px[2] - full[0], px[3] - full[1])
            )
            self.image.paste(im.convert("RGB"), px[:2], im.getchannel("A"))

    def text(self, text, spec: dict, x: float, y: float, anchor: str, *, turned=False) -> None:
        """A text block in the font and colour of ``spec``, placed by :func:`.text.runs`."""
        for run in runs(text, spec, x, y, anchor, turned=turned):
            self._draw_run(run, rgba(spec["color"]), turned)

    def _draw_run(self, run, color, turned: bool) -> None:
        """One :class:`.text.Run`; ``turned``: -90 degrees about its start (y-axis titles)."""
        from PIL import Image, ImageDraw

        f = font(run.path, run.size * self.k)
        x, y = run.x * self.k, run.y * self.k
        if not turned:
            ImageDraw.Draw(self.image).text((x, y), run.text, font=f, fill=color[:3], anchor="ls")
            return
        l, t, r, b = f.getbbox(run.text, anchor="ls")
        mask = Image.new("L", (math.ceil(r - l) + 2, math.ceil(b - t) + 2), 0)
        ImageDraw.Draw(mask).text((1 - l, 1 - t), run.text, font=f, fill=255, anchor="ls")
        # turned -90 degrees, the start (1 - l, 1 - t) in the mask moves to (1 - t, w - 2 + l)
        left, top = round(x - 1 + t), round(y - mask.width + 2 - l)
        mask = mask.transpose(Image.Transpose.ROTATE_90)
        self.image.paste(color[:3], (left, top, left + mask.width, top + mask.height), mask)


class Marks:
    """One group's lines and fills in layout px, painted together by :meth:`paint`."""

    def __init__(self, canvas: Canvas, clip, opacity: float = 1.0):
        self.canvas, self.clip, self.opacity = canvas, clip, float(opacity)
        self.ops: list = []
        self.lo, self.hi = np.full(2, math.inf), np.full(2, -math.inf)  # of what they cover

    def _add(self, kind: str, pts: np.ndarray, ink, width: float) -> None:
        self.ops.append((kind, pts, ink, width))
        pad = width / 2 + 1
        self.lo = np.minimum(self.lo, pts.min(axis=0) - pad)
        self.hi = np.maximum(self.hi, pts.max(axis=0) + pad)

    def polygon(self, points, fill=None, stroke=None, width: float = 0.0) -> None:
        pts = np.asarray(points, dtype=float)
        if len(pts) > 2 and fill is not None and fill[3]:
            self._add("polygon", pts, fill, 0.0)
        if stroke is not None and width > 0:  # closed: the first corner joined too
            self.line(np.vstack([pts, pts[:2]]), stroke, width)

    def line(self, points, color, width: float, dash=None) -> None:
        """A polyline, broken at non-finite points (as plotly breaks lines at gaps)."""
        pts = np.asarray(points, dtype=float)
        for run in np.split(pts, np.flatnonzero(~np.isfinite(pts).all(axis=1))):
            run = run[np.isfinite(run).all(axis=1)]
            if len(run) > 1 and color[3] and width > 0:
                for piece in [run] if dash is None else dashed(run.tolist(), *dash):
                    self._add("line", np.asarray(piece), color, width)

    def paint(self) -> None:
        from PIL import Image, ImageDraw

        c, ss = self.canvas, SUPERSAMPLE
        px = c.visible(c.pixels((*self.lo, *self.hi), snap=False), self.clip) if self.ops else None
        if px is None:
            return
        layer = Image.new("RGBa", ((px[2] - px[0]) * ss, (px[3] - px[1]) * ss), (0, 0, 0, 0))
        draw = ImageDraw.Draw(layer)
        for kind, pts, (r, g, b, a), width in self.ops:
            # Pillow fills [ceil(x0 - 0.5), floor(x1)] of the sub-pixels: a quarter off
            xy = [tuple(p) for p in pts * c.k * ss - np.array(px[:2]) * ss - 0.25]
            ink = (r * a // 255, g * a // 255, b * a // 255, a)  # premultiplied
            if kind == "polygon":
                draw.polygon(xy, fill=ink)
            else:
                draw.line(xy, fill=ink, width=max(1, round(width * c.k * ss)), joint="curve")
        small = np.asarray(layer.reduce(ss)) * self.opacity  # premultiplied: all scale
        small = Image.fromarray(np.round(small).astype(np.uint8), "RGBa").convert("RGBA")
        c.image.paste(small.convert("RGB"), px[:2], small.getchannel("A"))
