"""Files out: figures (PNG/SVG/PDF/HTML), animations (HTML/GIF/MP4), zips, atomic writes.

Everything here renders to bytes first and only then touches the file system, through
:func:`write_bytes_atomic` (a temp file in the target directory, then ``os.replace``), so a
failure never leaves a half-written file and never damages a file that was already there.

Static images come from kaleido driving the system Chromium. Starting a browser costs ~2-3 s,
so the first static export starts **one** long-lived kaleido server
(``kaleido.start_sync_server(mathjax=False)``) that every later export reuses (~0.2 s each);
it is stopped at interpreter exit. ``mathjax=False`` matters: otherwise kaleido fetches
MathJax from a CDN, which fails offline. HTML output inlines plotly.js (~5 MB) and makes no
network request.

Plotly cannot export an animation to GIF or MP4: :func:`animation_to_bytes` rebuilds the
figure's state at each frame (what plotly.js shows while playing), renders all frames in one
batch through the shared server and assembles them with Pillow (GIF) or the ffmpeg binary
bundled with imageio-ffmpeg (MP4).

Heavy libraries (plotly, kaleido, Pillow, imageio-ffmpeg) are imported on first use, so
``import causalnav`` stays fast.
"""

from __future__ import annotations

import atexit
import copy
import io
import os
import re
import shutil
import tempfile
import threading
import warnings
import zipfile
from html.parser import HTMLParser
from pathlib import Path
from typing import Any, Mapping

from ._io import _check_target, write_bytes_atomic, write_text_atomic
from .exceptions import ConfigError

__all__ = [
    "FIGURE_FORMATS",
    "ANIMATION_FORMATS",
    "MIME_TYPES",
    "figure_to_bytes",
    "figures_to_bytes",
    "write_figure",
    "animation_to_bytes",
    "animation_frames",
    "FRAME_RENDERERS",
    "write_animation",
    "check_mp4",
    "warm_up",
    "write_bytes_atomic",
    "write_text_atomic",
    "zip_bytes",
    "make_zip",
    "external_resources",
    "BUNDLE_VIEWS",
    "BUNDLE_FIGURE_FORMATS",
    "explanation_bundle",
    "write_explanation_bundle",
    "explanation_json",
    "bundle_file_name",
]

FIGURE_FORMATS = ("png", "svg", "pdf", "html")
#: The figure formats of an explanation bundle unless asked for others: one PNG each.
BUNDLE_FIGURE_FORMATS = ("png",)
ANIMATION_FORMATS = ("html", "gif", "mp4")

#: Content types, e.g. for ``st.download_button(mime=...)``.
MIME_TYPES = {
    "png": "image/png",
    "svg": "image/svg+xml",
    "pdf": "application/pdf",
    "html": "text/html",
    "gif": "image/gif",
    "mp4": "video/mp4",
    "zip": "application/zip",
    "json": "application/json",
    "csv": "text/csv",
    "bif": "text/plain",
    "xmlbif": "application/xml",
    "bifxml": "application/xml",
    "dot": "text/vnd.graphviz",
}

_DEFAULT_FPS = 10.0
_MAX_GIF_FPS = 50.0  # browsers play GIF delays under 20 ms as 100 ms
_ZIP_TIMESTAMP = (1980, 1, 1, 0, 0, 0)  # the earliest a zip can hold: fixed, so zips are reproducible
_HTML_DIV_ID = "causalnav-figure"  # fixed, so the same figure gives the same HTML bytes


# --- atomic files ------------------------------------------------------------------------------
# write_bytes_atomic / write_text_atomic: one implementation for every file causalnav writes,
# on the ground floor (causalnav/_io.py) so the data layer can use it too; public from here.


# --- zip ----------------------------------------------------------------------------------------

def _check_member_name(name: str) -> None:
    parts = name.split("/")
    if (not isinstance(name, str) or not name or name.startswith("/") or "\\" in name
            or any(p in ("", ".", "..") for p in parts)):
        raise ConfigError(f"zip member name {name!r} is not allowed; expected a relative path "
                          "with '/' separators and no empty, '.' or '..' parts "
                          "(e.g. 'figures/dag.png').")


def zip_bytes(members: Mapping[str, bytes | str]) -> bytes:
    """A deterministic zip archive of ``members`` as bytes.

    Parameters
    ----------
    members : mapping of str to bytes or str
        Archive path -> content, written in the mapping's order; ``str`` content is encoded
        as UTF-8.

    Returns
    -------
    bytes
        The same members always give the same bytes: timestamps are fixed to 1980-01-01,
        permissions to 0644, compression to deflate level 9.
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, content in members.items():
            _check_member_name(name)
            if isinstance(content, str):
                content = content.encode("utf-8")
            info = zipfile.ZipInfo(name, date_time=_ZIP_TIMESTAMP)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # Unix, whatever the host, for identical bytes
            info.external_attr = (0o100644 & 0xFFFF) << 16
            zf.writestr(info, bytes(content), compresslevel=9)
    return buf.getvalue()


def make_zip(members: Mapping[str, bytes | str], path: str | os.PathLike) -> Path:
    """Write a deterministic zip of ``members`` to ``path`` atomically.

    See :func:`zip_bytes` for the archive and :func:`write_bytes_atomic` for the write.
    """
    return write_bytes_atomic(path, zip_bytes(members))


# --- formats --------------------------------------------------------------------------------

def _resolve_format(fmt: str | None, path: Path | None, allowed: tuple[str, ...],
                    what: str) -> str:
    if fmt is None:
        if path is None or not path.suffix:
            raise ConfigError(f"cannot tell the {what} format of {str(path)!r}: no file "
                              f"extension; expected one of {', '.join(allowed)}. Add an "
                              "extension or pass fmt=.")
        fmt = path.suffix
        source = f"the extension of {path.name!r}"
    else:
        source = "fmt"
    fmt = str(fmt).lower().lstrip(".")
    if fmt not in allowed:
        raise ConfigError(f"unknown {what} format {fmt!r} (from {source}); expected one of "
                          f"{', '.join(allowed)}. Use a matching file extension or pass fmt=.")
    return fmt


def _as_figure_dict(fig: Any) -> dict:
    """A deep-copied plain-dict form of a plotly figure (``go.Figure`` or dict)."""
    if hasattr(fig, "to_dict"):
        return fig.to_dict()
    if isinstance(fig, dict):
        return copy.deepcopy(fig)
    raise ConfigError(f"expected a plotly figure (go.Figure or dict), got "
                      f"{type(fig).__name__}.")


def _resolve_size(fig_dict: dict, width: int | None, height: int | None) -> tuple[int, int]:
    """Width and height in layout pixels: argument, else the figure's layout, its
    template's layout, else plotly's defaults (700 x 500)."""
    import plotly.io as pio

    layout = fig_dict.get("layout") or {}
    template = layout.get("template")
    tmpl = (template.get("layout") or {}) if isinstance(template, dict) else {}
    w = width or layout.get("width") or tmpl.get("width") or pio.defaults.default_width
    h = height or layout.get("height") or tmpl.get("height") or pio.defaults.default_height
    if w <= 0 or h <= 0:
        raise ConfigError(f"image size {w} x {h} px is impossible; expected positive width "
                          "and height.")
    return int(w), int(h)


def _check_scale(scale: float) -> float:
    if not (isinstance(scale, (int, float)) and 0 < scale <= 10):
        raise ConfigError(f"scale={scale!r}; expected a number in (0, 10] (2 gives crisp PNGs).")
    return float(scale)


# --- the shared kaleido server -------------------------------------------------------------------

# kaleido's sync server answers through one shared queue: two threads calling it at once
# (Streamlit runs each session in its own thread) could receive each other's image. One lock
# serialises every call.
_server_lock = threading.Lock()
_server_started = False
# Two tabs let a batch (the frames of an animation) render in parallel on two cores; a
# single figure uses one tab either way.
_SERVER_TABS = max(1, min(2, os.cpu_count() or 1))
_warm_up_lock = threading.Lock()
_warm_up_thread: threading.Thread | None = None


def warm_up() -> threading.Thread:
    """Start the shared kaleido server in the background (one tiny render), and return.

    Starting Chromium takes ~2-4 s, which a caller that will export static images soon can
    overlap with its own work (the explanation bundle searches, synthesizes and draws the
    animation meanwhile). Failures are silent here: the next real export reports them.

    Returns
    -------
    threading.Thread
        The daemon thread doing it (``join()`` it to wait).
    """
    global _warm_up_thread
    with _warm_up_lock:
        if _warm_up_thread is not None and (_warm_up_thread.is_alive() or _server_started):
            return _warm_up_thread  # once is enough

        def run() -> None:
            try:
                figures_to_bytes([({"data": [], "layout": {}}, "png")], scale=1, width=10,
                                 height=10)
            except Exception:  # noqa: BLE001 - reported by the export that needs the server
                pass

        _warm_up_thread = threading.Thread(target=run, name="causalnav-kaleido-warm-up",
                                           daemon=True)
        _warm_up_thread.start()
        return _warm_up_thread


def _find_browser() -> str:
    """The Chromium kaleido will use, or a ConfigError saying how to get one."""
    path = os.environ.get("BROWSER_PATH")
    if not path:
        try:
            from choreographer.browsers.chromium import Chromium

            path = Chromium.find_browser(skip_local=False)
        except Exception:  # noqa: BLE001 - the lookup is best effort; fall back to PATH
            path = None
        path = path or next((p for p in map(shutil.which, (
            "chromium", "chromium-browser", "google-chrome", "chrome")) if p), None)
    if not path or not (os.path.isfile(path) and os.access(path, os.X_OK)):
        where = f"BROWSER_PATH={path!r} is not an executable" if os.environ.get(
            "BROWSER_PATH") else "no Chromium or Chrome found"
        raise ConfigError(f"static image export needs a Chromium browser: {where}. "
                          "Install Debian's package (apt-get install -y chromium) or set "
                          "BROWSER_PATH to a Chrome/Chromium executable; HTML export works "
                          "without one.")
    return path


def _stop_server() -> None:
    global _server_started
    import kaleido

    with _server_lock:
        kaleido.stop_sync_server(silence_warnings=True)
        _server_started = False


def _ensure_server() -> None:
    """Start the long-lived kaleido server once (call with ``_server_lock`` held)."""
    global _server_started
    import kaleido

    if _server_started and kaleido._global_server.is_running():  # noqa: SLF001
        return
    _find_browser()
    kaleido.start_sync_server(n=_SERVER_TABS, mathjax=False, silence_warnings=True)
    if not _server_started:
        atexit.register(_stop_server)
    _server_started = True


def _call_server(fn, *args, **kwargs):
    """Run ``fn`` (which talks to the kaleido server) and return its result.

    If the browser dies while starting, kaleido's server thread ends and a caller would
    wait forever on its queue; the call therefore runs in a helper thread while this one
    watches the server thread.
    """
    import kaleido

    global _server_started
    with _server_lock:
        _ensure_server()
        server_thread = getattr(kaleido._global_server, "_thread", None)  # noqa: SLF001
        result: dict[str, Any] = {}

        def run() -> None:
            try:
                with warnings.catch_warnings():
                    # plotly passes its default headers as kopts, which a running server
                    # ignores (it was started with what we need) and warns about each time.
                    warnings.filterwarnings("ignore", message="The kopts argument is ignored")
                    result["value"] = fn(*args, **kwargs)
            except BaseException as err:  # noqa: BLE001 - re-raised in the caller
                result["error"] = err

        worker = threading.Thread(target=run, name="causalnav-kaleido-call", daemon=True)
        worker.start()
        while worker.is_alive():
            worker.join(0.1)
            if worker.is_alive() and server_thread is not None and not server_thread.is_alive():
                kaleido.stop_sync_server(silence_warnings=True)
                _server_started = False
                raise ConfigError("the Chromium browser used for static image export stopped "
                                  "while starting; expected a working Chromium. Check that "
                                  "`chromium --headless --no-sandbox --dump-dom about:blank` "
                                  "runs, or set BROWSER_PATH to another Chrome/Chromium.")
    if "error" in result:
        err = result["error"]
        if ("ChromeNotFound" in type(err).__name__
                or "Kaleido requires Google Chrome" in str(err)):
            raise ConfigError(f"static image export could not start Chromium ({err}); install "
                              "chromium or set BROWSER_PATH.") from err
        raise err
    return result["value"]


# --- figures ------------------------------------------------------------------------------------

def _html_bytes(fig_dict: dict, width: int | None, height: int | None, *,
                auto_play: bool = False) -> bytes:
    import plotly.io as pio

    html = pio.to_html(
        fig_dict,
        include_plotlyjs=True,   # inline plotly.js: the file works offline
        include_mathjax=False,   # never the MathJax CDN
        full_html=True,
        auto_play=auto_play,
        validate=False,
        div_id=_HTML_DIV_ID,
        default_width=f"{width}px" if width else "100%",
        default_height=f"{height}px" if height else "100%",
    )
    return html.encode("utf-8")


def figure_to_bytes(fig: Any, fmt: str, *, scale: float = 2.0, width: int | None = None,
                    height: int | None = None) -> bytes:
    """Render a plotly figure to the bytes of a PNG, SVG, PDF or self-contained HTML file.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure or dict
        The figure; it is not modified.
    fmt : {"png", "svg", "pdf", "html"}
        Output format (a leading dot and upper case are accepted).
    scale : float, default 2.0
        Pixel multiplier for PNG (2 gives sharp images on high-DPI screens and in print).
        SVG and PDF are vector formats: it only multiplies their nominal page size. HTML
        ignores it.
    width, height : int, optional
        Size in layout pixels; default: the figure's layout, else 700 x 500. HTML without
        them fills the browser window.

    Returns
    -------
    bytes
        The file content. HTML inlines plotly.js and references nothing external.

    Raises
    ------
    ConfigError
        Unknown format, impossible size or scale, or no Chromium for PNG/SVG/PDF.
    """
    return figures_to_bytes([(fig, fmt)], scale=scale, width=width, height=height)[0]


def figures_to_bytes(items, *, scale: float = 2.0, width: int | None = None,
                     height: int | None = None) -> list[bytes]:
    """Render several figures at once: :func:`figure_to_bytes` for each ``(fig, fmt)`` pair.

    The PNG/SVG/PDF renders go to the shared server as one batch, which it spreads over its
    browser tabs (two on a two-core machine), so many figures render faster than one by one.

    Parameters
    ----------
    items : iterable of (figure, str)
        Each figure with its format (``"png"``, ``"svg"``, ``"pdf"`` or ``"html"``).
    scale, width, height
        As in :func:`figure_to_bytes`, for every item.

    Returns
    -------
    list of bytes
        In the order of ``items``. The same figure always gives the same bytes (on the same
        Chromium): SVG ids and PDF timestamps are made deterministic.
    """
    jobs = []
    for fig, fmt in items:
        fmt = _resolve_format(fmt, None, FIGURE_FORMATS, "figure")
        fig_dict = _as_figure_dict(fig)
        if fmt == "svg":
            for i, trace in enumerate(fig_dict.get("data") or []):
                trace.setdefault("uid", f"t{i}")  # else random: in the SVG's class names
        size = None if fmt == "html" else _resolve_size(fig_dict, width, height)
        jobs.append((fig_dict, fmt, size))
    out: list[bytes] = [_html_bytes(d, width, height) if f == "html" else b""
                        for d, f, _ in jobs]
    static = [k for k, (_, f, _) in enumerate(jobs) if f != "html"]
    if not static:
        return out
    import kaleido

    scale = _check_scale(scale)
    with tempfile.TemporaryDirectory(prefix="causalnav-figures-") as tmp:
        paths = {k: Path(tmp) / f"figure{k:05d}.{jobs[k][1]}" for k in static}
        specs = [{"fig": jobs[k][0], "path": paths[k],
                  "opts": {"format": jobs[k][1], "width": jobs[k][2][0],
                           "height": jobs[k][2][1], "scale": scale}} for k in static]
        # cancel_on_error=True: a failed figure raises instead of silently going missing
        _call_server(kaleido.write_fig_from_object_sync, specs, cancel_on_error=True)
        for k in static:
            data = paths[k].read_bytes()
            fmt = jobs[k][1]
            out[k] = (_canonical_svg(data) if fmt == "svg" else
                      _canonical_pdf(data) if fmt == "pdf" else data)
    return out


# plotly.js names SVG ids after a random per-plot uid (``clip3f9a2cxyplot``, ``defs-3f9a2c``)
# and the trace uids, random unless set (figure_to_bytes sets them); renaming the ids in
# order of first appearance makes the same figure give the same SVG bytes.
_SVG_ID = re.compile(r"""(\bid=")([^"]+)(")|(url\(['"]?#)([^)'"]+)(['"]?\))|"""
                     r"""((?:xlink:)?href="#)([^"]+)(")""")


def _canonical_svg(data: bytes) -> bytes:
    text = data.decode("utf-8")
    names: dict[str, str] = {}
    for match in re.finditer(r'\bid="([^"]+)"', text):
        names.setdefault(match[1], f"cn{len(names)}")

    def rename(match: re.Match) -> str:
        for k in (1, 4, 7):
            if match[k] is not None:
                return match[k] + names.get(match[k + 1], match[k + 1]) + match[k + 2]
        return match[0]  # pragma: no cover - one of the alternatives always matched

    return _SVG_ID.sub(rename, text).encode("utf-8")


# Chromium stamps PDFs with the time of rendering; a fixed stamp of the same length keeps the
# cross-reference offsets valid and makes the same figure give the same PDF bytes.
_PDF_DATE = re.compile(rb"(/(?:CreationDate|ModDate) ?\(D:)\d{14}")


def _canonical_pdf(data: bytes) -> bytes:
    return _PDF_DATE.sub(rb"\g<1>19800101000000", data)


def write_figure(fig: Any, path: str | os.PathLike, *, fmt: str | None = None,
                 scale: float = 2.0, width: int | None = None,
                 height: int | None = None) -> Path:
    """Render ``fig`` and write it to ``path`` atomically.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure or dict
    path : str or path-like
        Target file; its directory must exist.
    fmt : {"png", "svg", "pdf", "html"}, optional
        Default: from the file extension.
    scale, width, height
        As in :func:`figure_to_bytes`.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ConfigError
        Unknown format or extension, unwritable path, or rendering impossible. Nothing is
        written unless the whole file could be.
    """
    path = Path(path)
    fmt = _resolve_format(fmt, path, FIGURE_FORMATS, "figure")
    _check_target(path)  # fail before a possibly slow render
    return write_bytes_atomic(path, figure_to_bytes(fig, fmt, scale=scale, width=width,
                                                    height=height))


# --- animations ---------------------------------------------------------------------------------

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
        raise ConfigError(f"max_frames={max_frames!r}; expected an int >= 2 (or None for all "
                          "frames).")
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
        raise ConfigError("the figure has no animation frames; expected a plotly figure with "
                          "`frames`. Use write_figure for a still image.")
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
                    "xref": "paper", "yref": "paper", "x": 1.0,
                    "y": float(slider.get("y", -0.1)), "xanchor": "right", "yanchor": "top",
                    "showarrow": False, "font": {"size": 16}, "name": "time"}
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


#: How :func:`animation_to_bytes` draws GIF/MP4 frames: ``"pillow"`` (causalnav.raster, no
#: browser), ``"kaleido"`` (every frame through Chromium) or ``"auto"`` (Pillow when the
#: figure is within what it draws faithfully, else kaleido).
FRAME_RENDERERS = ("auto", "pillow", "kaleido")


def _frame_source(fig_dict: dict, states: list[dict], width: int, height: int,
                  scale: float, renderer: str):
    """``(get(k) -> RGB image, renderer used)`` for the stills of an animation."""
    from . import raster

    if renderer not in FRAME_RENDERERS:
        raise ConfigError(f"renderer={renderer!r}; expected one of "
                          f"{', '.join(FRAME_RENDERERS)}.")
    why = raster.unsupported(fig_dict, width, height) if renderer != "kaleido" else "asked for"
    if renderer == "pillow" and why is not None:
        raise ConfigError(f"renderer='pillow' cannot draw this figure ({why}); expected a "
                          "figure like figures.topdown_animation's. Use renderer='kaleido' "
                          "or 'auto'.")
    if why is None:
        return raster.frame_renderer(fig_dict, states, width=width, height=height,
                                     scale=scale), "pillow"
    # one batch through the shared server, flattened one at a time as they are used
    pngs = figures_to_bytes([(s, "png") for s in states], scale=scale, width=width,
                            height=height)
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
        montage.paste(im.resize((thumb_w, thumb_h)), (0, k * thumb_h))
    palette_im = montage.quantize(colors=255, method=Image.Quantize.MEDIANCUT,
                                  dither=Image.Dither.NONE)
    base_palette = palette_im.getpalette()[: 255 * 3]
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
            palette = base_palette + base_palette[3 * background: 3 * background + 3]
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
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:],
                   duration=duration_ms, loop=0, optimize=False, disposal=1)
    return buf.getvalue()


def check_mp4() -> None:
    """Raise ConfigError unless MP4 export can work (imageio-ffmpeg and its ffmpeg binary).

    Call it before slow work (the CLI does, before rendering any frame).
    """
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as err:
        raise ConfigError(f"MP4 export needs ffmpeg, which comes with the imageio-ffmpeg "
                          f"package ({err}); install it (pip install imageio-ffmpeg) or "
                          "export a GIF instead.") from err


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
            out, (W, H), fps=fps, codec="libx264", pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p", macro_block_size=1, quality=8,
            ffmpeg_log_level="error", output_params=["-movflags", "+faststart"])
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


def animation_to_bytes(fig: Any, fmt: str, *, fps: float | None = None,
                       width: int | None = None, height: int | None = None,
                       scale: float = 1.0, max_frames: int | None = None,
                       renderer: str = "auto") -> bytes:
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
        :mod:`causalnav.raster` (no browser, ~10-20 ms a frame; figures like
        :func:`causalnav.figures.topdown_animation` only), ``"kaleido"`` through Chromium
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
        hint = " (browsers slow down GIF frames shorter than 20 ms; use mp4 for more)" \
            if fmt == "gif" else ""
        raise ConfigError(f"fps={fps!r}; expected a number in (0, {limit:g}] for "
                          f"{fmt}{hint}.")
    n_total = len(fig_dict.get("frames") or [])
    states = animation_frames(fig_dict, max_frames=max_frames)
    w, h = _resolve_size(fig_dict, width, height)
    get, _ = _frame_source(fig_dict, states, w, h, _check_scale(scale), renderer)
    # fewer frames, same playing time
    frame_ms = 1000.0 / fps * n_total / len(states)
    if fmt == "gif":
        return _gif_bytes(get, len(states), frame_ms)
    return _mp4_bytes(get, len(states), 1000.0 / frame_ms)


def write_animation(fig: Any, path: str | os.PathLike, *, fmt: str | None = None,
                    fps: float | None = None, width: int | None = None,
                    height: int | None = None, scale: float = 1.0,
                    max_frames: int | None = None, renderer: str = "auto") -> Path:
    """Render an animation and write it to ``path`` atomically.

    ``fmt`` defaults to the file extension (.html, .gif, .mp4); the other arguments are
    those of :func:`animation_to_bytes`. Returns ``path``.
    """
    path = Path(path)
    fmt = _resolve_format(fmt, path, ANIMATION_FORMATS, "animation")
    _check_target(path)
    return write_bytes_atomic(path, animation_to_bytes(
        fig, fmt, fps=fps, width=width, height=height, scale=scale, max_frames=max_frames,
        renderer=renderer))


# --- HTML self-containment --------------------------------------------------------------------

class _ResourceScanner(HTMLParser):
    # attributes through which a browser fetches something by itself
    _FETCHING = {"src", "href", "data", "poster", "srcset", "action", "background"}

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.found: list[str] = []

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name in self._FETCHING and value:
                v = value.strip().lower()
                if v.startswith(("http://", "https://", "//")):
                    self.found.append(f"<{tag} {name}={value!r}>")

    handle_startendtag = handle_starttag


def external_resources(html: str) -> list[str]:
    """Tags of ``html`` that would make the browser fetch something from the network.

    Only markup counts (``<script src>``, ``<link href>``, ``<img src>``, ...): URLs inside
    inline scripts (plotly.js's link to plotly.com, map attributions) are not requests.
    An empty list means the page works offline.
    """
    scanner = _ResourceScanner()
    scanner.feed(html)
    scanner.close()
    return scanner.found


# --- the explanation bundle -------------------------------------------------------------------

#: The ``view`` values of :func:`explanation_bundle` (as :func:`causalnav.figures.topdown_animation`).
BUNDLE_VIEWS = ("world", "robot")


def explanation_json(explanation) -> str:
    """The ``explain --json`` text of an explanation: one line of JSON and a newline.

    The CLI prints exactly this and the explanation bundle stores it as ``explain.json``, so
    ``explain ... --json | sha256sum`` checks a bundle's ``explain.json``.
    """
    import json

    return json.dumps(explanation.to_dict(), allow_nan=False) + "\n"


def _check_bundle_options(view: str, follower: str, figure_formats, gif_max_frames
                          ) -> tuple[str, ...]:
    problems = []
    if view not in BUNDLE_VIEWS:
        problems.append(f"view={view!r}: expected one of {', '.join(BUNDLE_VIEWS)}")
    if follower not in ("replay", "resimulate"):
        problems.append(f"follower={follower!r}: expected 'replay' (the paper) or 'resimulate'")
    if isinstance(figure_formats, str):
        figure_formats = (figure_formats,)
    formats: list[str] = []
    for fmt in figure_formats:
        f = str(fmt).lower().lstrip(".")
        if f not in FIGURE_FORMATS:
            problems.append(f"figure format {fmt!r}: expected some of {', '.join(FIGURE_FORMATS)}")
        elif f not in formats:
            formats.append(f)
    if gif_max_frames is not None and (isinstance(gif_max_frames, bool) or not isinstance(
            gif_max_frames, int) or gif_max_frames < 2):
        problems.append(f"gif_max_frames={gif_max_frames!r}: expected an int >= 2, or None "
                        "for every frame")
    if problems:
        raise ConfigError("cannot build the explanation bundle: " + "; ".join(problems) + ".")
    return tuple(formats)


def _sha(data: bytes) -> str:
    import hashlib

    return hashlib.sha256(data).hexdigest()


def bundle_file_name(sample_id: str, target: str) -> str:
    """The default file name of an explanation bundle, e.g. ``explanation_P01_S01_competence.zip``."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "-", str(sample_id)).strip("-.") or "sample"
    return f"explanation_{safe}_{target}.zip"


def _reproduce_args(bundle_source: str, sample_id: str, target: str, mode: str,
                    epsilon: float, min_support: int, view: str, follower: str,
                    include_gif: bool,
                    formats: tuple[str, ...], gif_max_frames: int | None) -> list[str]:
    """The ``explain`` arguments (after ``MODEL.json``) that rebuild the same bundle, less
    ``--bundle-out``: the search's (up to ``--min-support``), then the bundle's options."""
    args = [bundle_source or "BUNDLE", "--sample", str(sample_id), "--target", target,
            "--mode", mode, "--epsilon", repr(float(epsilon)), "--min-support", str(int(min_support))]
    if view != "world":
        args += ["--view", view]
    if follower != "replay":
        args += ["--follower", follower]
    if formats != BUNDLE_FIGURE_FORMATS:
        args += ["--formats", *formats] if formats else ["--formats", "none"]
    if not include_gif:
        args.append("--no-gif")
    if gif_max_frames is not None:
        args += ["--gif-frames", str(gif_max_frames)]
    return args


def _words_markdown(words) -> str:
    """Sentences as Markdown paragraphs; entries starting ``"- "`` stay list items."""
    out: list[str] = []
    for w in words:
        if w.startswith("- ") and out and (out[-1].startswith("- ") or out[-1].endswith(":")):
            out.append(w)
        else:
            out += ["", w] if out else [w]
    return "\n".join(out)


def explanation_bundle(model, bundle, sample_id: str, *, target: str = "competence",
                       epsilon: float = 0.9, min_support: int = 5,
                       mode: str = "realisable", view: str = "world",
                       follower: str = "replay", include_gif: bool = True,
                       figure_formats=BUNDLE_FIGURE_FORMATS,
                       gif_max_frames: int | None = None
                       ) -> bytes:
    """A shareable, reproducible .zip explaining one sample's counterfactual.

    Members, in this order (``figures/`` in each of ``figure_formats``):

    ``README.md``
        The explanation in words, the settings (ε, m, target, Λ per variable, estimator,
        seed, library version, dataset name and source), the command that rebuilds the
        bundle, and the size and SHA-256 of every other member.
    ``explain.json``
        Exactly what ``explain --json`` prints (with the full trace).
    ``model.json``, ``model.bif``, ``model.bifxml``
        The model artifact and the network in BIF and XMLBIF (states ``c0``/``q0``/``low``
        with their meaning in metres and degrees as properties; GeNIe, Hugin, Netica,
        pyAgrum, pgmpy, bnlearn; ``docs/export.md`` says which tool opens which).
    ``counterfactual.csv``, ``animation.html``, ``animation.gif``
        Only when the search is solved: the synthesized frames (bundle columns), the
        original-vs-counterfactual animation (self-contained HTML) and, with
        ``include_gif``, as a looping GIF.
    ``figures/dag.*``
        The DAG; the variables the solution changes and the target are highlighted.
    ``figures/cpd_<outcome>.*``
        P(outcome = 1 | parents) over position x rotation clusters at the sample's other
        parent intervals (initial and total rotation), one per target outcome.
    ``figures/search.*``
        The BFS at its last step (start, visited, pruned, solution and path).
    ``figures/clusters_robot_pos_change.*``, ``figures/clusters_robot_rotation_change.*``
        The position and rotation cluster centroids, the sample's and the solution's
        highlighted.

    Parameters
    ----------
    model : CausalModel
        Fitted or loaded.
    bundle : Bundle
        The dataset holding the sample (not included in the zip; its ``source`` goes into
        the command).
    sample_id : str
    target, epsilon, min_support, mode
        As in :func:`causalnav.explain.explain_sample`.
    view : {"world", "robot"}
        The animation's view.
    follower : {"replay", "resimulate"}
        As in :func:`causalnav.behavior.synthesize`.
    include_gif : bool, default True
        The GIF (frames drawn with Pillow, see :func:`animation_to_bytes`; ~1 s).
    figure_formats : iterable of {"png", "svg", "pdf", "html"}, default ("png",)
        Formats of each figure (:data:`BUNDLE_FIGURE_FORMATS`); empty for none. Each HTML
        figure carries its own plotly.js (~1.5 MB compressed).
    gif_max_frames : int, optional
        Keep at most this many GIF frames (evenly spaced, same playing time).

    Returns
    -------
    bytes
        The zip. Deterministic: the same model, data and options give the same bytes (on
        the same renderer: PNG and PDF pixels come from the system Chromium and its fonts,
        the GIF's from Pillow and the DejaVu Sans font; the JSON, BIF, XMLBIF, CSV, SVG and
        HTML members do not depend on either).

    Raises
    ------
    ConfigError
        A bad option, an unknown sample, or rendering impossible (no Chromium for
        PNG/PDF/GIF).
    """
    return zip_bytes(_explanation_members(
        model, bundle, sample_id, target=target, epsilon=epsilon, min_support=min_support,
        mode=mode, view=view, follower=follower, include_gif=include_gif, figure_formats=figure_formats,
        gif_max_frames=gif_max_frames))


def write_explanation_bundle(model, bundle, sample_id: str, path: str | os.PathLike,
                             **options) -> Path:
    """Build :func:`explanation_bundle` and write it to ``path`` atomically.

    The target is checked before the (slow) build; nothing is written unless the whole
    zip was built. ``options`` are those of :func:`explanation_bundle`. Returns ``path``.
    """
    path = Path(path)
    _check_target(path)
    return write_bytes_atomic(path, explanation_bundle(model, bundle, sample_id, **options))


def _explanation_members(model, bundle, sample_id, *, target, epsilon, min_support, mode,
                         view, follower, include_gif, figure_formats, gif_max_frames
                         ) -> dict[str, bytes]:
    # heavy and higher-level modules on first use: `import causalnav` stays light
    from . import __version__
    from . import figures
    from .behavior import round_trip, search_space, synthesize
    from .explain import explain_sample, figure_space

    formats = _check_bundle_options(view, follower, figure_formats, gif_max_frames)
    explanation = explain_sample(model, bundle, sample_id, target=target, epsilon=epsilon,
                                 min_support=min_support, mode=mode)
    if set(formats) - {"html"}:
        # Chromium starts while the synthesis, the figures and the animation are made; only
        # once the sample is known to exist (a browser starting makes a failing run slow
        # to exit, since the exit stops it)
        warm_up()
    result = explanation.result
    sid = explanation.sample_id
    solved = result.status == "solved"
    cf = synthesize(model, bundle, sid, explanation, follower=follower) if solved else None

    members: dict[str, bytes] = {}
    members["explain.json"] = explanation_json(explanation).encode("utf-8")
    members["model.json"] = model.to_json().encode("utf-8")
    # the model's own writers (cbn.py writes both formats itself, without pgmpy)
    members["model.bif"] = model.network_text("bif").encode("utf-8")
    members["model.bifxml"] = model.network_text("xmlbif").encode("utf-8")

    pos, rot = "robot_pos_change", "robot_rotation_change"
    start = dict(explanation.start)
    solution = dict(result.solution or {})
    changed = [v for v in result.variables if solution and solution[v] != start[v]]
    outcomes = result.targets
    figs: dict[str, Any] = {}
    figs["dag"] = figures.dag_figure(
        list(model.structure_.edges), node_info=figures.model_node_info(model),
        highlight=(*changed, *outcomes) if changed else (),
        title=(f"Causal model; highlighted: what the counterfactual of {sid} changes"
               if changed else None))
    for outcome in outcomes:
        parents = model.parents(outcome)
        figs[f"cpd_{outcome}"] = figures.cpd_heatmap(
            parents, model.probability_table(outcome), model.support_table(parents),
            fixed={v: start[v] for v in parents if v not in (pos, rot)},
            min_support=result.min_support, target=outcome, epsilon=result.epsilon)
    figs["search"] = figures.search_figure(result, space=figure_space(model, explanation))
    for variable in (pos, rot):
        marks = {start[variable], solution.get(variable, start[variable])}
        figs[f"clusters_{variable}"] = figures.cluster_figure(model.discretizer_, variable,
                                                              highlight=sorted(marks))
    jobs = [(name, fig, fmt) for name, fig in figs.items() for fmt in formats]
    # Chromium renders the figures while this thread draws the animation with Pillow
    rendered: dict[str, Any] = {}

    def render_figures() -> None:
        try:
            rendered["value"] = figures_to_bytes([(fig, fmt) for _, fig, fmt in jobs])
        except BaseException as err:  # noqa: BLE001 - re-raised below
            rendered["error"] = err

    worker = threading.Thread(target=render_figures, name="causalnav-bundle-figures",
                              daemon=True)
    worker.start()

    gif_frames = None
    if solved:
        members["counterfactual.csv"] = cf.frames.to_csv(
            index=False, lineterminator="\n").encode("utf-8")
        animation = figures.topdown_animation(cf, view=view)
        members["animation.html"] = animation_to_bytes(animation, "html")
        if include_gif:
            members["animation.gif"] = animation_to_bytes(animation, "gif",
                                                          max_frames=gif_max_frames)
            gif_frames = len(_frame_indices(len(animation.frames), gif_max_frames))
    worker.join()
    if "error" in rendered:
        raise rendered["error"]
    for (name, _, fmt), data in zip(jobs, rendered["value"]):
        members[f"figures/{name}.{fmt}"] = data

    readme = _bundle_readme(
        model, bundle, explanation, cf, round_trip(model, cf) if solved else None, members,
        gif_frames, view=view, follower=follower, version=__version__,
        command_args=_reproduce_args(bundle.source, sid, target, mode, epsilon, min_support,
                                     view,
                                     follower, include_gif, formats, gif_max_frames))
    return {"README.md": readme.encode("utf-8"), **members}


def _bundle_readme(model, bundle, explanation, cf, trip, members: Mapping[str, bytes],
                   gif_frames: int | None, *, view: str, follower: str, version: str,
                   command_args: list[str]) -> str:
    import json
    import shlex

    result = explanation.result
    sid, target = explanation.sample_id, explanation.target
    artifact = json.loads(members["model.json"])
    config = artifact["config"]
    name = bundle_file_name(sid, target)
    folder = name[:-len(".zip")]
    lam = ", ".join(f"{v} = {k}" for v, k in model.cardinality_.items()
                    if v not in ("competence", "intention"))
    status = {"solved": f"solved ({result.mode} mode, tier {result.tier}), {len(result.path)} "
                        f"single-interval step(s), {result.expanded} states expanded",
              "already_high": "already high (nothing to change)",
              "no_solution": f"no solution ({result.expanded} states expanded)"}[result.status]
    estimator = config["estimator"] + (f" (equivalent sample size {config['equivalent_sample_size']:g})"
                                       if config["estimator"] == "bdeu" else "")
    lines = [f"# Explanation of sample {sid} ({target})", "",
             f"Built by causalnav {version} (`causalnav.export.explanation_bundle`) from the "
             f"model in `model.json` and sample {sid} of the dataset bundle "
             f"{bundle.meta.name!r}.", "",
             "## The explanation", "", _words_markdown(explanation.words)]
    if explanation.step_words:
        lines += ["", "Path (one single-interval change per step):", "",
                  *explanation.step_words]
    if cf is not None:
        p_new = ", ".join(f"P({o} high) = {cf.probabilities[o]:.2f}" for o in cf.probabilities)
        p_old = ", ".join(f"{cf.original_probabilities[o]:.2f}" for o in cf.original_probabilities)
        lines += ["", "## The counterfactual behaviour", "",
                  f"The robot follows position cluster {cf.position_cluster} and rotation "
                  f"cluster {cf.rotation_cluster} (`counterfactual.csv`, `animation.html`"
                  + (", `animation.gif`" if gif_frames else "") + "). Its trajectory lands "
                  f"in the state {dict(cf.realised_state)}, where the model gives "
                  f"P({target} high) = {cf.realised_probability:.2f} (support "
                  f"{cf.realised_support}). With the follower's motion as well, the model "
                  f"gives {p_new} (original: {p_old}).", ""]
        lines += [f"- {note}" for note in cf.notes]
        ok = "yes" if trip["ok"] else "no: " + "; ".join(trip["reasons"])
        lines += [f"- round trip (its features discretize back to the solution's position "
                  f"and rotation clusters): {ok}"]
    else:
        lines += ["", f"There is no counterfactual behaviour to show (status "
                      f"{result.status}), so the bundle has no animation and no "
                      "counterfactual.csv."]
    settings = [
        ("target", target), ("ε (success: P > ε)", f"{result.epsilon:g}"),
        ("m (support > m)", str(result.min_support)), ("status", status),
        ("Λ (intervals per variable)", lam), ("estimator", estimator),
        ("model seed (`random_state`)", str(config["random_state"])),
        ("held-out rated samples (`test_size`)", str(config["test_size"])),
        ("sample split", explanation.split),
        ("animation", f"{view} view, follower {follower}"
         + (" (follower model seed 0)" if follower == "resimulate" else "")
         if cf is not None else "none"),
        ("causalnav version", f"{version} (model saved by {artifact['causalnav_version']})"),
        ("dataset bundle", f"{bundle.meta.name!r}, source `{bundle.source or 'unknown'}` "
                           "(not included)"),
        ("model content hash (`sha256` in model.json)", f"`{artifact['sha256']}`"),
        ("SHA-256 of model.json", f"`{_sha(members['model.json'])}`"),
        ("SHA-256 of explain.json", f"`{_sha(members['explain.json'])}`"),
    ]
    if gif_frames:
        settings.append(("GIF frames", str(gif_frames)))
    lines += ["", "## Settings", "", "| setting | value |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in settings]
    explain = ["python", "-m", "causalnav", "explain", f"{folder}/model.json"]
    search_args = command_args[:command_args.index("--min-support") + 2]
    lines += ["", "## Reproduce", "",
              "With causalnav and the dataset bundle (the path above, or your copy of it):", "",
              "```sh", f"unzip {name} -d {folder}",
              f"{shlex.join(explain + search_args)} --json | sha256sum    "
              "# = the SHA-256 of explain.json",
              f"{shlex.join(explain + command_args)} --bundle-out again.zip    "
              "# this bundle again", "```", "",
              "The JSON, BIF, XMLBIF, CSV, SVG and HTML members come out byte-identical; "
              "PNG and PDF pixels depend on the Chromium and fonts that render them, the "
              "GIF's on Pillow and its font.",
              "In Python: `causalnav.export.explanation_bundle(load_model(...), "
              "load_bundle(...), ...)` with the same settings.", "",
              "## Files", "", "SHA-256 of every other file in this bundle:", "",
              "| file | bytes | SHA-256 |", "|---|---:|---|"]
    lines += [f"| `{k}` | {len(v)} | `{_sha(v)}` |" for k, v in members.items()]
    return "\n".join(lines) + "\n"
