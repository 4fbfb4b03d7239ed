"""Animations to GIF/MP4/HTML: frames, encoders, write_animation."""

from __future__ import annotations

import copy
import io
import os
import tempfile
from pathlib import Path
from typing import Any

from .. import vocabulary
from .._io import check_output_path, write_bytes_atomic
from ..exceptions import ConfigError
from .render import (
    _as_figure_dict,
    _check_scale,
    _html_bytes,
    _resolve_format,
    _resolve_size,
    figures_to_bytes,
)

__all__ = [
    "ANIMATION_FORMATS",
    "animation_to_bytes",
    "animation_frames",
    "FRAME_RENDERERS",
    "write_animation",
    "check_mp4",
]


ANIMATION_FORMATS = ("html", "gif", "mp4")


_DEFAULT_FPS = 10.0
_MAX_GIF_FPS = 50.0  # browsers play GIF delays under 20 ms as 100 ms


def _tree_copy(value):
    """A copy of the dicts (and lists of dicts) of a figure tree, sharing the leaves.

    Frame updates replace leaves (arrays, numbers, strings) and never change them in place,
    so the stills can share them: a full ``deepcopy`` per still costs ~10 ms a frame."""
    if isinstance(value, dict):
        return {k: _tree_copy(v) for k, v in value.items()}
    if isinstance(value, list) and value and isinstance(value[0], dict):
        return [_tree_copy(v) for v in value]
    return value


def _merge(dst: dict, src: dict) -> None:
    """Merge ``src`` into ``dst`` the way plotly.js applies frame updates: nested objects
    merge key by key, everything else (numbers, strings, arrays) is replaced."""
    for key, value in src.items():
        if isinstance(value, dict) and isinstance(dst.get(key), dict):
            _merge(dst[key], value)
        else:
            dst[key] = _tree_copy(value)


def _apply_frame(data: list[dict], layout: dict, frame: dict) -> None:
    frame_data = frame.get("data") or []
    indices = frame.get("traces")
    if indices is None:
        indices = range(len(frame_data))
    for idx, trace in zip(indices, frame_data):
        idx = int(idx)
        while idx >= len(data):
            data.append({})
        current = data[idx]
        if "type" in trace and current.get("type", "scatter") != trace["type"]:
            data[idx] = _tree_copy(trace)
        else:
            _merge(current, trace)
    if frame.get("layout"):
        _merge(layout, frame["layout"])


def _frame_indices(n: int, max_frames: int | None) -> list[int]:
    if max_frames is None or n <= max_frames:
        return list(range(n))
    if not (isinstance(max_frames, int) and max_frames >= 2):
        raise ConfigError(
            f"max_frames={max_frames!r}; expected an int >= 2 (or None for all frames)."
        )
    # evenly spaced, first and last frame kept
    return sorted({round(i * (n - 1) / (max_frames - 1)) for i in range(max_frames)})


def animation_frames(fig: Any, *, max_frames: int | None = None) -> list[dict]:
    """The still figure (as a dict) shown at each frame of a plotly animation.

    Frames are applied in order onto the base figure, as plotly.js does while playing (a
    frame's ``baseframe`` is applied first); sliders and play buttons are removed because a
    still image cannot use them.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure or dict
        A figure with ``frames``.
    max_frames : int, optional
        Keep at most this many frames, evenly spaced, first and last included.

    Returns
    -------
    list of dict
        One plotly figure dict per (kept) frame.

    Raises
    ------
    ConfigError
        The figure has no frames, or ``max_frames`` is not an int >= 2.
    """
    fig_dict = _as_figure_dict(fig)
    frames = fig_dict.get("frames") or []
    if not frames:
        raise ConfigError(
            "the figure has no animation frames; expected a plotly figure with "
            "`frames`. Use write_figure for a still image."
        )
    by_name = {f["name"]: f for f in frames if f.get("name") is not None}
    data = copy.deepcopy(fig_dict.get("data") or [])
    layout = copy.deepcopy(fig_dict.get("layout") or {})
    keep = set(_frame_indices(len(frames), max_frames))
    times = _slider_labels(layout)
    states = []
    for i, frame in enumerate(frames):
        chain, seen, base = [frame], set(), frame.get("baseframe")
        while base is not None and base in by_name and base not in seen:
            seen.add(base)
            chain.append(by_name[base])
            base = by_name[base].get("baseframe")
        for f in reversed(chain):
            _apply_frame(data, layout, f)
        if i in keep:
            still_layout = _tree_copy(layout)
            still_layout.pop("sliders", None)
            still_layout.pop("updatemenus", None)
            label = times.get(frame.get("name"))
            if label is not None:
                still_layout["annotations"] = [*(still_layout.get("annotations") or []), label]
            states.append({"data": _tree_copy(data), "layout": still_layout})
    return states


def _slider_labels(layout: dict) -> dict[str, dict]:
    """Frame name -> the annotation a still shows instead of the slider: its current value
    (e.g. ``t = 1.6 s``: the prefix, the step's label and the suffix), bottom right."""
    for slider in layout.get("sliders") or []:
        current = slider.get("currentvalue") or {}
        if current.get("visible") is False:
            continue
        prefix, suffix = current.get("prefix") or "", current.get("suffix") or ""
        out = {}
        for step in slider.get("steps") or []:
            args = step.get("args") or []
            names = args[0] if args and isinstance(args[0], (list, tuple)) else None
            if step.get("method", "animate") == "animate" and names and len(names) == 1:
                out[str(names[0])] = {
                    "text": f"{prefix}{step.get('label', names[0])}{suffix}",
                    "xref": "paper",
                    "yref": "paper",
                    "x": 1.0,
                    "y": float(slider.get("y", -0.1)),
                    "xanchor": "right",
                    "yanchor": "top",
                    "showarrow": False,
                    "font": {"size": 16},
                    "name": "time",
                }
        if out:
            return out
    return {}


def _figure_fps(fig_dict: dict) -> float | None:
    """The frame rate of the figure's own play button, if it has one."""
    for menu in (fig_dict.get("layout") or {}).get("updatemenus") or []:
        for button in menu.get("buttons") or []:
            args = button.get("args") or []
            if button.get("method") == "animate" and len(args) > 1 and isinstance(args[1], dict):
                duration = (args[1].get("frame") or {}).get("duration")
                if isinstance(duration, (int, float)) and duration > 0:
                    return 1000.0 / duration
    return None


#: How :func:`animation_to_bytes` draws GIF/MP4 frames: ``"pillow"`` (causalnav.export.raster,
#: no browser; the figures of :func:`causalnav.figures.topdown_animation`, unchanged),
#: ``"kaleido"`` (every frame through Chromium) or ``"auto"`` (Pillow where
#: :func:`causalnav.export.raster.unsupported` finds nothing, else kaleido).
FRAME_RENDERERS = vocabulary.FRAME_RENDERERS


def _frame_source(
    fig_dict: dict, states: list[dict], width: int, height: int, scale: float, renderer: str
):
    """``(get(k) -> RGB image, renderer used)`` for the stills of an animation."""
    from . import raster

    if renderer not in FRAME_RENDERERS:
        raise ConfigError(f"renderer={renderer!r}; expected one of {', '.join(FRAME_RENDERERS)}.")
    why = "asked for" if renderer == "kaleido" else raster.unsupported(fig_dict, width, height)
    if renderer == "pillow" and why is not None:
        raise ConfigError(
            f"renderer='pillow' cannot paint this animation's frames ({why}); it paints "
            "the figures of figures.topdown_animation as that function built them. Use "
            "renderer='kaleido' or 'auto'.",
            params=("renderer",),
        )
    if why is None:
        return raster.frame_renderer(states, width=width, height=height, scale=scale), "pillow"
    # one batch through the shared server, flattened one at a time as they are used
    pngs = figures_to_bytes([(s, "png") for s in states], scale=scale, width=width, height=height)
    return (lambda k: _flatten(pngs[k])), "kaleido"


def _flatten(png: bytes):
    """An RGB image of a PNG, transparent areas composited onto white."""
    from PIL import Image

    im = Image.open(io.BytesIO(png))
    im.load()
    if im.mode in ("RGBA", "LA") or "transparency" in im.info:
        rgba = im.convert("RGBA")
        white = Image.new("RGBA", rgba.size, (255, 255, 255, 255))
        return Image.alpha_composite(white, rgba).convert("RGB")
    return im.convert("RGB")


def _gif_bytes(get, n: int, duration_ms: float) -> bytes:
    """Assemble frames ``get(0) .. get(n - 1)`` (RGB images) into a looping GIF with one
    shared, optimised palette.

    Frames are made one at a time and kept as 8-bit palette images (a third of RGB), so
    long animations fit in memory.
    """
    import numpy as np
    from PIL import Image

    # One palette for all frames, from a montage of up to 8 frames: colours stay stable
    # (no flicker) and Pillow can store each frame as the small rectangle that changed.
    picks = list(range(n))[:: max(1, n // 8)][:8]
    cache = {k: get(k) for k in picks}
    sample = [cache[k] for k in picks]
    thumb_w, thumb_h = max(1, sample[0].width // 2), max(1, sample[0].height // 2)
    montage = Image.new("RGB", (thumb_w, thumb_h * len(sample)))
    for k, im in enumerate(sample):
        # nearest neighbour keeps thin text and marks in their own colours
        montage.paste(im.resize((thumb_w, thumb_h), Image.Resampling.NEAREST), (0, k * thumb_h))
    palette_im = montage.quantize(
        colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )
    base_palette = palette_im.getpalette()
    assert base_palette is not None  # quantize() makes a palette image
    base_palette = base_palette[: 255 * 3]
    base_palette += [0, 0, 0] * (255 - len(base_palette) // 3)
    # Pillow merges a frame identical to the previous one into it, which would make the
    # GIF's frame count differ from the figure's. Slot 255 repeats the background colour,
    # so a repeated frame can differ in one pixel's index while looking the same.
    frames, previous, background, palette = [], None, 0, base_palette
    for k in range(n):
        image = cache.pop(k) if k in cache else get(k)
        frame = image.quantize(palette=palette_im, dither=Image.Dither.NONE)
        if k == 0:
            counts = np.bincount(np.asarray(frame).ravel(), minlength=256)
            background = int(counts.argmax())
            palette = base_palette + base_palette[3 * background : 3 * background + 3]
        raw = frame.tobytes()
        if raw == previous:
            arr = np.asarray(frame).copy()
            hits = np.flatnonzero(arr.ravel() == background)
            if hits.size:
                arr.ravel()[hits[0]] = 255
                frame = Image.fromarray(arr, mode="P")
                raw = frame.tobytes()
        frame.putpalette(palette)
        frames.append(frame)
        previous = raw
    buf = io.BytesIO()
    frames[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=duration_ms,
        loop=0,
        optimize=False,
        disposal=1,
    )
    return buf.getvalue()


def check_mp4() -> None:
    """Raise ConfigError unless MP4 export can work (imageio-ffmpeg and its ffmpeg binary).

    Call it before slow work (the CLI does, before rendering any frame).
    """
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as err:
        raise ConfigError(
            f"MP4 export needs ffmpeg, which comes with the imageio-ffmpeg "
            f"package ({err}); install it (pip install imageio-ffmpeg) or "
            "export a GIF instead."
        ) from err


def _mp4_bytes(get, n: int, fps: float) -> bytes:
    """Encode frames ``get(0) .. get(n - 1)`` (RGB images) as H.264 MP4 with
    imageio-ffmpeg's bundled ffmpeg (streamed)."""
    check_mp4()
    import imageio_ffmpeg
    import numpy as np
    from PIL import Image

    first = get(0)
    w, h = first.size
    # H.264 in yuv420p needs even dimensions: pad with white rather than resample
    W, H = w + w % 2, h + h % 2
    with tempfile.TemporaryDirectory(prefix="causalnav-mp4-") as tmp:
        out = os.path.join(tmp, "animation.mp4")
        writer = imageio_ffmpeg.write_frames(
            out,
            (W, H),
            fps=fps,
            codec="libx264",
            pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p",
            macro_block_size=1,
            quality=8,
            ffmpeg_log_level="error",
            output_params=["-movflags", "+faststart"],
        )
        writer.send(None)
        for k in range(n):
            im = first if k == 0 else get(k)
            if (W, H) != im.size:
                canvas = Image.new("RGB", (W, H), (255, 255, 255))
                canvas.paste(im, (0, 0))
                im = canvas
            writer.send(np.ascontiguousarray(np.asarray(im, dtype=np.uint8)))
        writer.close()
        return Path(out).read_bytes()


def animation_to_bytes(
    fig: Any,
    fmt: str,
    *,
    fps: float | None = None,
    width: int | None = None,
    height: int | None = None,
    scale: float = 1.0,
    max_frames: int | None = None,
    renderer: str = "auto",
) -> bytes:
    """Render a plotly animation (a figure with ``frames``) to HTML, GIF or MP4 bytes.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure or dict
        The animated figure; it is not modified.
    fmt : {"html", "gif", "mp4"}
        HTML keeps play/pause and the slider (plotly.js inlined, nothing external, does not
        start playing by itself); GIF loops forever; MP4 is H.264.
    fps : float, optional
        Frames per second; default: the figure's play button's frame duration, else 10.
        GIF allows at most 50. Ignored for HTML.
    width, height : int, optional
        Frame size in layout pixels; default: the figure's layout, else 700 x 500.
    scale : float, default 1.0
        Pixel multiplier of the frames (GIF and MP4).
    max_frames : int, optional
        Keep at most this many frames, evenly spaced (first and last kept); the playing
        time stays that of the full animation. Default: all frames.
    renderer : {"auto", "pillow", "kaleido"}, default "auto"
        How GIF/MP4 frames are drawn (:data:`FRAME_RENDERERS`): ``"pillow"`` with
        :mod:`causalnav.export.raster` (no browser, ~10-20 ms a frame; the figures of
        :func:`causalnav.figures.topdown_animation` only, unchanged), ``"kaleido"`` through Chromium
        (any figure, ~0.15-0.3 s a frame), ``"auto"`` Pillow where it can. Ignored for HTML.

    Returns
    -------
    bytes
        The file. A GIF has exactly one frame per (kept) figure frame; every frame shows
        the slider's current value (``t = 1.6 s``) where the figure has a slider.

    Raises
    ------
    ConfigError
        Unknown format, no frames, impossible fps/size/scale, no Chromium (GIF/MP4 drawn by
        kaleido), no ffmpeg (MP4), or ``renderer="pillow"`` for a figure it cannot draw.
    """
    fmt = _resolve_format(fmt, None, ANIMATION_FORMATS, "animation")
    if fmt == "mp4":
        check_mp4()  # before rendering every frame
    fig_dict = _as_figure_dict(fig)
    if fmt == "html":
        return _html_bytes(fig_dict, width, height)
    if fps is None:
        fps = _figure_fps(fig_dict) or _DEFAULT_FPS
    limit = _MAX_GIF_FPS if fmt == "gif" else 120.0
    if not (isinstance(fps, (int, float)) and 0 < fps <= limit):
        hint = (
            " (browsers slow down GIF frames shorter than 20 ms; use mp4 for more)"
            if fmt == "gif"
            else ""
        )
        raise ConfigError(f"fps={fps!r}; expected a number in (0, {limit:g}] for {fmt}{hint}.")
    n_total = len(fig_dict.get("frames") or [])
    states = animation_frames(fig_dict, max_frames=max_frames)
    w, h = _resolve_size(fig_dict, width, height)
    get, _ = _frame_source(fig_dict, states, w, h, _check_scale(scale), renderer)
    # fewer frames, same playing time
    frame_ms = 1000.0 / fps * n_total / len(states)
    if fmt == "gif":
        return _gif_bytes(get, len(states), frame_ms)
    return _mp4_bytes(get, len(states), 1000.0 / frame_ms)


def write_animation(
    fig: Any,
    path: str | os.PathLike,
    *,
    fmt: str | None = None,
    fps: float | None = None,
    width: int | None = None,
    height: int | None = None,
    scale: float = 1.0,
    max_frames: int | None = None,
    renderer: str = "auto",
) -> Path:
    """Render an animation and write it to ``path`` atomically.

    ``fmt`` defaults to the file extension (.html, .gif, .mp4); the other arguments are
    those of :func:`animation_to_bytes`. Returns ``path``.
    """
    path = Path(path)
    fmt = _resolve_format(fmt, path, ANIMATION_FORMATS, "animation")
    check_output_path(path)
    return write_bytes_atomic(
        path,
        animation_to_bytes(
            fig,
            fmt,
            fps=fps,
            width=width,
            height=height,
            scale=scale,
            max_frames=max_frames,
            renderer=renderer,
        ),
    )
