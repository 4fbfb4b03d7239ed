"""Animation frames painted with Pillow, without a browser: the GIF and MP4 frames of
:func:`causalnav.figures.topdown_animation`'s figures.

Chromium (kaleido) lays out and rasterises every frame (~0.15-0.3 s each on two cores);
this package paints them from the same figure dict the browser gets, in milliseconds. It
paints only what that function builds, as it built it: a layout the figure fixes (margins
instead of ``automargin``, fixed square ranges, ticks given as ``tickvals`` /
``ticktext``, a horizontal legend above the panels), the traces, map image or heatmap,
shapes and annotations it makes. The function stamps its figure with a digest of the
whole figure (:func:`causalnav.figures.topdown.animation_digest`); :func:`unsupported`
finds no stamp, or a stamp the figure no longer matches, and
:mod:`causalnav.export.animation` then has kaleido render the frames of any other or
changed figure. :mod:`.layout` says where plotly.js puts each part of a frame (nothing is
solved), :mod:`.scene` paints a still in plotly.js's order onto a :class:`.paint.Canvas`,
:mod:`.text` measures and draws text with Pillow's FreeType. Static figures (PNG, SVG,
PDF) always come from kaleido.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

from ...figures.topdown import STAMP, animation_digest
from .layout import MARGIN, frame_layout, merged_layout
from .paint import Canvas
from .scene import paint_annotation, paint_order, paint_over, paint_trace, paint_under
from .text import TAGS, font_file

__all__ = ["frame_renderer", "unsupported"]


def unsupported(
    fig_dict: dict, width: float | None = None, height: float | None = None
) -> str | None:
    """Why the frames of this animation are not painted here, or None if they are.

    Parameters
    ----------
    fig_dict : dict
        A plotly figure as a dict (``fig.to_dict()``), frames included.
    width, height : float, optional
        The frame size (default: the figure's layout's).

    Returns
    -------
    str or None
        None for a figure of :func:`causalnav.figures.topdown_animation`, unchanged, whose
        texts hold no markup but ``<br>`` and ``<sup>`` (nor a line break or control
        character of their own) and whose fonts are installed, at a size that leaves at
        least 64 px between its margins and its legend on the frame; else the first
        reason.
    """
    meta = (fig_dict.get("layout") or {}).get("meta")
    stamp = meta.get(STAMP) if isinstance(meta, dict) else None
    if stamp is None:
        return "not a figure of figures.topdown_animation (no stamp in its layout's meta)"
    try:
        if stamp != animation_digest(fig_dict):
            return "changed since figures.topdown_animation built it (its stamp does not match)"
    except (TypeError, ValueError) as err:  # a value JSON cannot hold, a key not a string
        return f"a part it cannot read ({err})"
    layout = merged_layout(fig_dict)
    w, h = width or layout["width"], height or layout["height"]
    margin = {**MARGIN, **(layout.get("margin") or {})}
    if min(w - margin["l"] - margin["r"], h - margin["t"] - margin["b"]) < 64:
        return f"a {w:g} x {h:g} px frame leaves under 64 px between its margins"
    if problem := _text_problem(layout, "layout"):
        return problem
    legend = frame_layout(fig_dict, w, h).legend
    if legend and not legend["fits"]:
        return (
            f"at {w:g} x {h:g} px the legend would leave the frame (plotly.js then widens "
            "the margins; the painter does not)"
        )
    return None


def _text_problem(node, path: str) -> str | None:
    """The first text with markup other than ``<br>``/``<sup>`` or a line break or control
    character of its own (the title, the changes in the panels' titles and the notes take
    words from the caller and the bundle), or font not installed."""
    if isinstance(node, (dict, list)):
        for k, v in node.items() if isinstance(node, dict) else enumerate(node):
            if problem := _text_problem(v, f"{path}.{k}"):
                return problem
        return None
    key = path.rsplit(".", 1)[-1]
    if key == "family" and font_file(node) is None:
        return f"{path}: no installed font for {node!r}"
    if key != "text":
        return None
    if re.search(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]", str(node)):
        return f"{path}: a line break or control character (plotly's line break is <br>)"
    tags = re.findall(r"<\s*(/?[^\s>/]+)[^>]*>", str(node))
    return next((f"{path}: text markup <{t}>" for t in tags if t.lower() not in TAGS), None)


def frame_renderer(
    states: list[dict], *, width: int, height: int, scale: float = 1.0
) -> Callable[[int], Any]:
    """A function painting still ``k`` of ``states`` as an RGB ``PIL.Image``.

    Parameters
    ----------
    states : list of dict
        The stills of an animation :func:`unsupported` accepts, from
        :func:`causalnav.export.animation_frames` (its frames move every trace).
    width, height : int
        Frame size in layout pixels.
    scale : float, default 1.0
        Pixel multiplier.

    Returns
    -------
    callable
        ``render(k) -> PIL.Image.Image``, RGB, ``round(width * scale)`` x
        ``round(height * scale)``, a transparent paper on white (as GIF and MP4 need). The
        legend keeps the first still's symbols, as plotly.js keeps its legend while an
        animation plays. Other figures than :func:`unsupported` accepts are painted wrongly.
    """
    from PIL import Image

    frame = frame_layout(states[0], width, height)
    base = Canvas(Image.new("RGB", (round(width * scale), round(height * scale))), scale)
    paint_under(base, frame)
    moving = []  # (pixel box of a plot area, what lies under its traces: every frame moves them)
    for key, idxs in paint_order(frame).items():
        box = base.visible(base.pixels(frame.rect(key), snap=False))
        moving.append((box, base.image.crop(box), idxs))
    paint_over(base, frame)  # the annotations: every frame, over the traces

    def render(k: int):
        data = states[k]["data"]
        canvas = Canvas(base.image.copy(), scale)
        for box, under, idxs in moving:
            canvas.image.paste(under, box[:2])
            for i in idxs:
                paint_trace(canvas, frame, data[i])
        for ann in states[k]["layout"].get("annotations") or []:
            paint_annotation(canvas, frame, ann)
        return canvas.image

    return render
