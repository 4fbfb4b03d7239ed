"""Text as Chromium lays it out: fonts, metrics, widths, plotly's markup, text blocks.

* **Fonts** follow Chromium on Linux: the first family of a CSS font list that is installed,
  where Arial and Helvetica are Liberation Sans (the metric-compatible fonts fontconfig
  substitutes) and the generic families DejaVu.
* **Metrics** come from the font files themselves (``hhea``, ``hmtx``, ``cmap``, ``glyf``):
  a text box is ``round(ascent) + round(descent)`` high, as Chromium rounds them, and as wide
  as the glyph advances (HarfBuzz's 1/64 px, kerned) widened to the ink of the last glyph
  rounded out to a pixel - what ``getBBox`` returns, which is what plotly.js measures its
  legends, annotation boxes and automargins with.
* **Markup**: plotly's ``<br>`` (lines 1.3 em apart), ``<b>``, ``<sup>`` and ``<sub>`` (70 %
  size, 0.6 em up / 0.3 em down); other tags are dropped
  (:func:`causalnav.export.raster.unsupported` refuses figures that use them).
"""

from __future__ import annotations

import functools
import math
import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "Text",
    "LINE_SPACING",
    "font_file",
    "font_metrics",
    "text_width",
    "markup",
    "measure",
    "text_prims",
]


LINE_SPACING = 1.3  # plotly.js: line height in font sizes
_SUP_SIZE, _SUP_SHIFT, _SUB_SHIFT = 0.7, -0.6, 0.3  # of the smaller size


# --- fonts ------------------------------------------------------------------------------------

_FONT_DIRS = ("/usr/share/fonts/truetype", "/usr/share/fonts", "/usr/local/share/fonts",
              "/Library/Fonts", str(Path.home() / ".fonts"))
# family (lower case) -> (regular, bold) file names
_FAMILIES = {
    "liberation sans": ("LiberationSans-Regular.ttf", "LiberationSans-Bold.ttf"),
    "liberation serif": ("LiberationSerif-Regular.ttf", "LiberationSerif-Bold.ttf"),
    "liberation mono": ("LiberationMono-Regular.ttf", "LiberationMono-Bold.ttf"),
    "dejavu sans": ("DejaVuSans.ttf", "DejaVuSans-Bold.ttf"),
    "dejavu serif": ("DejaVuSerif.ttf", "DejaVuSerif-Bold.ttf"),
    "dejavu sans mono": ("DejaVuSansMono.ttf", "DejaVuSansMono-Bold.ttf"),
}
# what fontconfig substitutes and Chromium accepts (metric-compatible aliases, generics)
_ALIASES = {
    "arial": "liberation sans", "helvetica": "liberation sans", "arimo": "liberation sans",
    "times new roman": "liberation serif", "times": "liberation serif",
    "courier new": "liberation mono", "courier": "liberation mono",
    "sans-serif": "dejavu sans", "serif": "dejavu serif", "monospace": "dejavu sans mono",
}


@functools.lru_cache(maxsize=None)
def _find(name: str) -> str | None:
    for root in _FONT_DIRS:
        base = Path(root)
        if not base.is_dir():
            continue
        direct = [p for p in (base / name, base / "dejavu" / name, base / "liberation" / name)
                  if p.is_file()]
        if direct:
            return str(direct[0])
        hits = sorted(base.rglob(name))
        if hits:
            return str(hits[0])
    return None


@functools.lru_cache(maxsize=128)
def font_file(family: str, bold: bool = False) -> str | None:
    """The font file Chromium uses for a CSS ``font-family`` list here, or None."""
    for raw in str(family or "").split(","):
        name = raw.strip().strip("'\"").strip().lower()
        name = _ALIASES.get(name, name)
        files = _FAMILIES.get(name)
        if files:
            path = _find(files[1] if bold else files[0]) or _find(files[0])
            if path:
                return path
    return None


@functools.lru_cache(maxsize=256)
def _font(path: str, px: float):
    from PIL import ImageFont

    return ImageFont.truetype(path, max(1.0, px), layout_engine=ImageFont.Layout.RAQM)


class _Face:
    """The few TrueType tables text measurement needs: ``head``, ``hhea``, ``hmtx``,
    ``cmap`` (formats 4 and 12) and the glyph boxes of ``glyf``."""

    def __init__(self, path: str):
        data = Path(path).read_bytes()
        n = struct.unpack(">H", data[4:6])[0]
        t = {}
        for i in range(n):
            tag, _, offset, length = struct.unpack(">4sIII", data[12 + 16 * i: 28 + 16 * i])
            t[tag] = (offset, length)
        head = t[b"head"][0]
        self.upm = struct.unpack(">H", data[head + 18: head + 20])[0]
        loca_long = struct.unpack(">h", data[head + 50: head + 52])[0] == 1
        hhea = t[b"hhea"][0]
        asc, desc = struct.unpack(">hh", data[hhea + 4: hhea + 8])
        self.ascent, self.descent = asc / self.upm, -desc / self.upm
        n_metrics = struct.unpack(">H", data[hhea + 34: hhea + 36])[0]
        hmtx = t[b"hmtx"][0]
        adv = struct.unpack(f">{2 * n_metrics}H", data[hmtx: hmtx + 4 * n_metrics])[0::2]
        self._adv = adv
        self._cmap = self._read_cmap(data, t[b"cmap"][0])
        self._data, self._loca_long = data, loca_long
        self._loca, self._glyf = t.get(b"loca", (0, 0))[0], t.get(b"glyf", (0, 0))[0]

    @staticmethod
    def _read_cmap(data: bytes, base: int) -> dict[int, int]:
        n = struct.unpack(">H", data[base + 2: base + 4])[0]
        best = None
        for i in range(n):
            pid, eid, off = struct.unpack(">HHI", data[base + 4 + 8 * i: base + 12 + 8 * i])
            fmt = struct.unpack(">H", data[base + off: base + off + 2])[0]
            if pid in (0, 3) and fmt in (4, 12) and (best is None or fmt > best[1]):
                best = (base + off, fmt)
        out: dict[int, int] = {}
        if best is None:
            return out
        o, fmt = best
        if fmt == 12:
            groups = struct.unpack(">I", data[o + 12: o + 16])[0]
            for g in range(groups):
                start, end, gid = struct.unpack(">III", data[o + 16 + 12 * g: o + 28 + 12 * g])
                for c in range(start, min(end, start + 0x30000) + 1):
                    out[c] = gid + c - start
            return out
        segs = struct.unpack(">H", data[o + 6: o + 8])[0] // 2
        ends = struct.unpack(f">{segs}H", data[o + 14: o + 14 + 2 * segs])
        p = o + 16 + 2 * segs
        starts = struct.unpack(f">{segs}H", data[p: p + 2 * segs])
        deltas = struct.unpack(f">{segs}h", data[p + 2 * segs: p + 4 * segs])
        ro = p + 4 * segs
        offsets = struct.unpack(f">{segs}H", data[ro: ro + 2 * segs])
        for k in range(segs):
            for c in range(starts[k], ends[k] + 1):
                if c == 0xFFFF:
                    continue
                if offsets[k] == 0:
                    out[c] = (c + deltas[k]) & 0xFFFF
                else:
                    at = ro + 2 * k + offsets[k] + 2 * (c - starts[k])
                    gid = struct.unpack(">H", data[at: at + 2])[0]
                    out[c] = (gid + deltas[k]) & 0xFFFF if gid else 0
        return out

    def advance(self, ch: str) -> float:
        gid = self._cmap.get(ord(ch), 0)
        return self._adv[min(gid, len(self._adv) - 1)] / self.upm

    def ink(self, ch: str) -> tuple[float, float] | None:
        """(xMin, xMax) of a glyph in em, or None for an empty glyph."""
        gid = self._cmap.get(ord(ch), 0)
        d, o = self._data, self._loca
        if not self._glyf:
            return None
        if self._loca_long:
            a, b = struct.unpack(">II", d[o + 4 * gid: o + 4 * gid + 8])
        else:
            a, b = (2 * v for v in struct.unpack(">HH", d[o + 2 * gid: o + 2 * gid + 4]))
        if b <= a:
            return None
        x0, _, x1, _ = struct.unpack(">hhhh", d[self._glyf + a + 2: self._glyf + a + 10])
        return x0 / self.upm, x1 / self.upm


@functools.lru_cache(maxsize=32)
def _face(path: str) -> _Face:
    return _Face(path)


def font_metrics(path: str, size: float) -> tuple[int, int]:
    """(ascent, descent) of a font at ``size`` px, rounded as Chromium rounds them."""
    face = _face(path)
    return int(math.floor(face.ascent * size + 0.5)), int(math.floor(face.descent * size + 0.5))


def text_width(text: str, path: str, size: float) -> float:
    """Width in px of one line of plain text as Chromium's ``getBBox`` gives it: the glyph
    advances in 1/64 px (as HarfBuzz positions them), kerned, widened to the last glyph's
    ink rounded out to a whole pixel (and to the first one's on the left)."""
    if not text:
        return 0.0
    face, font = _face(path), _font(path, size)

    def adv(c):
        return math.floor(face.advance(c) * size * 64 + 0.5) / 64

    kerning = float(font.getlength(text)) - sum(float(font.getlength(c)) for c in text)
    width = sum(adv(c) for c in text) + kerning
    right, left = width, 0.0
    ink = face.ink(text[-1])
    if ink is not None:
        right = max(width, width - adv(text[-1]) + math.ceil(ink[1] * size - 1e-9))
    ink = face.ink(text[0])
    if ink is not None:
        left = min(0.0, math.floor(ink[0] * size + 1e-9))
    return right - left




# --- plotly's markup --------------------------------------------------------------------------

@dataclass(frozen=True)
class Seg:
    text: str
    bold: bool = False
    shift: int = 0  # 1 superscript, -1 subscript


_TOKEN = re.compile(r"(<[^>]*>)")


def markup(text: Any) -> list[list[Seg]]:
    """Lines of segments of plotly's text markup (entities decoded, unknown tags dropped)."""
    lines: list[list[Seg]] = [[]]
    bold, shift = False, 0
    for token in _TOKEN.split(str(text if text is not None else "")):
        if not token:
            continue
        if token.startswith("<"):
            tag = token[1:-1].strip().lower()
            name = tag.split()[0] if tag else ""
            if name in ("br", "br/"):
                lines.append([])
            elif name == "b":
                bold = True
            elif name == "/b":
                bold = False
            elif name == "sup":
                shift = 1
            elif name == "sub":
                shift = -1
            elif name in ("/sup", "/sub"):
                shift = 0
            continue
        plain = token.replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&")
        lines[-1].append(Seg(plain, bold, shift))
    return lines


def _seg_font(seg: Seg, font: dict) -> tuple[str, float, float]:
    """(font file, size, baseline shift px) of a segment."""
    size = float(font["size"])
    path = font_file(font["family"], seg.bold) or font_file(font["family"])
    if seg.shift:
        small = size * _SUP_SIZE
        return path, small, small * (_SUP_SHIFT if seg.shift > 0 else _SUB_SHIFT)
    return path, size, 0.0


def _advance(text: str, path: str, size: float) -> float:
    return float(_font(path, size).getlength(text)) if text else 0.0


@dataclass
class Block:
    width: float   # getBBox width (widest line)
    top: float     # of the box, relative to the first baseline (negative: above it)
    bottom: float
    lines: int

    @property
    def height(self) -> float:
        return self.bottom - self.top


def measure(text: Any, font: dict) -> Block:
    """The ``getBBox`` of a text block whose first baseline is at 0."""
    size = float(font["size"])
    width, top, bottom = 0.0, math.inf, -math.inf
    lines = markup(text)
    for k, segs in enumerate(lines):
        segs = [s for s in segs if s.text]
        x = 0.0
        for i, seg in enumerate(segs):
            path, sz, dy = _seg_font(seg, font)
            asc, desc = font_metrics(path, sz)
            base = k * LINE_SPACING * size + dy
            top, bottom = min(top, base - asc), max(bottom, base + desc)
            if i == len(segs) - 1:
                x += text_width(seg.text, path, sz)
            else:
                x += _advance(seg.text, path, sz)
        width = max(width, x)
    if top == math.inf:
        return Block(0.0, 0.0, 0.0, len(lines))
    return Block(width, top, bottom, len(lines))


#: (r, g, b, a), 0-255, and (x0, y0, x1, y1): the primitives' colour and clip box.
Color = tuple
Box = tuple


@dataclass
class Text:
    """One line of text; ``y`` is its baseline; ``angle`` turns it about (x, y), degrees,
    clockwise as SVG's rotate()."""
    x: float
    y: float
    text: str
    font: str  # file
    size: float
    color: Color
    anchor: str = "start"  # start | middle | end
    angle: float = 0.0
    clip: Box | None = None


def text_prims(text: Any, font: dict, x: float, y: float, anchor: str, color, *,
               angle: float = 0.0, clip=None) -> list:
    """Text primitives of a block: line k's baseline 1.3 k em below ``y`` (turned with the
    block by ``angle``), each line anchored at ``x`` (start, middle or end)."""
    size = float(font["size"])
    a = math.radians(angle)
    ca, sa = math.cos(a), math.sin(a)
    out = []
    for k, segs in enumerate(markup(text)):
        segs = [s for s in segs if s.text]
        if not segs:
            continue
        off = k * LINE_SPACING * size
        lx, ly = x - off * sa, y + off * ca
        if len(segs) == 1 and not segs[0].shift:
            path, sz, _ = _seg_font(segs[0], font)
            out.append(Text(lx, ly, segs[0].text, path, sz, color, anchor, angle, clip))
            continue
        parts = [(seg, *_seg_font(seg, font)) for seg in segs]
        total = sum(_advance(seg.text, p, sz) for seg, p, sz, _ in parts)
        cursor = {"start": 0.0, "middle": -total / 2, "end": -total}[anchor]
        for seg, path, sz, dy in parts:
            px, py = lx + cursor * ca - dy * sa, ly + cursor * sa + dy * ca
            out.append(Text(px, py, seg.text, path, sz, color, "start", angle, clip))
            cursor += _advance(seg.text, path, sz)
    return out
