"""Text for the frames: the font Chromium picks, plotly's markup, sizes from FreeType.

* **Fonts.** Of a CSS ``font-family`` list, the first family installed, where Arial and
  Helvetica are Liberation Sans (the metric twin fontconfig gives Chromium) and
  ``sans-serif`` is DejaVu Sans; Pillow finds the file in the system's font folders.
* **Sizes** are Pillow's FreeType measures: ``getlength`` (kerned by libraqm when Pillow has
  it) for widths, ``getmetrics`` for heights - taken at 4096 px, where they are the font's
  ascent and descent in em: at small sizes FreeType rounds them outward, Chromium each to
  the nearest pixel (a 16 px Liberation Sans line is 17 px high in Chromium, 19 px in
  FreeType's own rounding).
* **Markup**: plotly's ``<br>`` (lines 1.3 em apart) and ``<sup>`` (70 % size, 0.6 em up).
"""

from __future__ import annotations

import functools
import math
import re
from typing import Any, NamedTuple

LINE_SPACING = 1.3  # plotly.js: line height in font sizes
TAGS = ("br", "sup", "/sup")
_FILES = {"liberation sans": "LiberationSans-Regular.ttf", "dejavu sans": "DejaVuSans.ttf"}
_ALIASES = {"arial": "liberation sans", "helvetica": "liberation sans", "sans-serif": "dejavu sans"}


@functools.lru_cache(maxsize=64)
def font_file(family: str) -> str | None:
    """The font file Chromium uses for a CSS ``font-family`` list here, or None."""
    from PIL import ImageFont

    for raw in str(family or "").split(","):
        name = raw.strip().strip("'\"").strip().lower()
        file = _FILES.get(_ALIASES.get(name, name))
        try:
            if file:
                return str(ImageFont.truetype(file, 10).path)
        except OSError:
            continue
    return None


@functools.lru_cache(maxsize=256)
def font(path: str, px: float):
    """A Pillow FreeType font of ``px`` pixels."""
    from PIL import ImageFont, features

    engine = ImageFont.Layout.RAQM if features.check("raqm") else ImageFont.Layout.BASIC
    return ImageFont.truetype(path, max(1.0, px), layout_engine=engine)


@functools.lru_cache(maxsize=256)
def metrics(path: str, px: float) -> tuple[int, int]:
    """(ascent, descent) of a font at ``px`` pixels, each rounded as Chromium rounds them."""
    ascent, descent = (v / 4096 for v in font(path, 4096).getmetrics())
    return math.floor(ascent * px + 0.5), math.floor(descent * px + 0.5)


def markup(text: Any) -> list[list[tuple[str, bool]]]:
    """Lines of (text, superscript) pieces of plotly's markup, entities decoded."""
    lines: list[list[tuple[str, bool]]] = [[]]
    sup = False
    for token in re.split(r"(<[^>]*>)", str(text if text is not None else "")):
        tag = token[1:-1].strip().lower().rstrip("/").strip() if token[:1] == "<" else None
        if tag == "br":
            lines.append([])
        elif tag in ("sup", "/sup"):
            sup = tag == "sup"
        elif tag is None and token:
            plain = token.replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&")
            lines[-1].append((plain, sup))
    return lines


def _piece_font(spec: dict, sup: bool) -> tuple[str, float, float]:
    """(font file, size, baseline shift) of a piece."""
    size = float(spec["size"]) * (0.7 if sup else 1.0)
    path = font_file(spec["family"])
    assert path is not None  # unsupported() refuses a family with no font file here
    return path, size, -0.6 * size if sup else 0.0


class Block(NamedTuple):
    width: float  # of the widest line
    top: float  # of the box, from the first baseline (negative: above it)
    bottom: float


def measure(text: Any, spec: dict) -> Block:
    """The box of a text block whose first baseline is at 0."""
    width, top, bottom = 0.0, math.inf, -math.inf
    for k, pieces in enumerate(markup(text)):
        x = 0.0
        for piece, sup in pieces:
            path, size, dy = _piece_font(spec, sup)
            ascent, descent = metrics(path, size)
            base = k * LINE_SPACING * float(spec["size"]) + dy
            top, bottom = min(top, base - ascent), max(bottom, base + descent)
            x += font(path, size).getlength(piece)
        width = max(width, x)
    return Block(width, top, bottom) if top < math.inf else Block(0.0, 0.0, 0.0)


class Run(NamedTuple):
    """A piece of text to draw: where its baseline starts, its font file and size."""

    x: float
    y: float
    text: str
    path: str
    size: float


def runs(
    text: Any, spec: dict, x: float, y: float, anchor: str, *, turned: bool = False
) -> list[Run]:
    """The pieces of a text block: line k's baseline 1.3 k em below ``y``, each line
    anchored (start, middle, end) at ``x``; ``turned``: the block turned -90 degrees about
    (x, y), as a y-axis title."""
    out = []
    for k, pieces in enumerate(markup(text)):
        parts = [(piece, *_piece_font(spec, sup)) for piece, sup in pieces if piece]
        widths = [font(path, size).getlength(piece) for piece, path, size, _ in parts]
        dx = -{"start": 0.0, "middle": 0.5, "end": 1.0}[anchor] * sum(widths)
        for (piece, path, size, shift), width in zip(parts, widths):
            dy = k * LINE_SPACING * float(spec["size"]) + shift
            at = (x + dy, y - dx) if turned else (x + dx, y + dy)
            out.append(Run(*at, piece, path, size))
            dx += width
    return out
