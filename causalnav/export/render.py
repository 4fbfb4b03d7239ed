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

Plotly cannot export an animation to GIF or MP4: :mod:`.animation` rebuilds the figure's
state at each frame (what plotly.js shows while playing), has Pillow paint the frames of a
:func:`causalnav.figures.topdown_animation` figure (:mod:`.raster`) or the shared server
render them in one batch, and assembles them with Pillow (GIF) or the ffmpeg binary bundled
with imageio-ffmpeg (MP4).

Heavy libraries (plotly, kaleido, Pillow, imageio-ffmpeg) are imported on first use, so
``import causalnav`` stays fast.
"""

from __future__ import annotations

import atexit
import copy
import os
import re
import shutil
import tempfile
import threading
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .._io import check_output_path, write_bytes_atomic
from ..exceptions import ConfigError

__all__ = [
    "FIGURE_FORMATS",
    "MIME_TYPES",
    "figure_to_bytes",
    "figures_to_bytes",
    "server_started",
    "write_figure",
]


FIGURE_FORMATS = ("png", "svg", "pdf", "html")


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


_HTML_DIV_ID = "causalnav-figure"  # fixed, so the same figure gives the same HTML bytes


# --- formats --------------------------------------------------------------------------------


def _resolve_format(fmt: str | None, path: Path | None, allowed: tuple[str, ...], what: str) -> str:
    if fmt is None:
        if path is None or not path.suffix:
            raise ConfigError(
                f"cannot tell the {what} format of {str(path)!r}: no file "
                f"extension; expected one of {', '.join(allowed)}. Add an "
                "extension or pass fmt=."
            )
        fmt = path.suffix
        source = f"the extension of {path.name!r}"
    else:
        source = "fmt"
    fmt = str(fmt).lower().lstrip(".")
    if fmt not in allowed:
        raise ConfigError(
            f"unknown {what} format {fmt!r} (from {source}); expected one of "
            f"{', '.join(allowed)}. Use a matching file extension or pass fmt=."
        )
    return fmt


def _as_figure_dict(fig: Any) -> dict:
    """A deep-copied plain-dict form of a plotly figure (``go.Figure`` or dict)."""
    if hasattr(fig, "to_dict"):
        return fig.to_dict()
    if isinstance(fig, dict):
        return copy.deepcopy(fig)
    raise ConfigError(f"expected a plotly figure (go.Figure or dict), got {type(fig).__name__}.")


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
        raise ConfigError(
            f"image size {w} x {h} px is impossible; expected positive width and height."
        )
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


def _find_browser() -> str:
    """The Chromium kaleido will use, or a ConfigError saying how to get one."""
    path = os.environ.get("BROWSER_PATH")
    if not path:
        try:
            from choreographer.browsers.chromium import Chromium

            path = Chromium.find_browser(skip_local=False)
        except Exception:  # noqa: BLE001 - the lookup is best effort; fall back to PATH
            path = None
        path = path or next(
            (
                p
                for p in map(
                    shutil.which, ("chromium", "chromium-browser", "google-chrome", "chrome")
                )
                if p
            ),
            None,
        )
    if not path or not (os.path.isfile(path) and os.access(path, os.X_OK)):
        where = (
            f"BROWSER_PATH={path!r} is not an executable"
            if os.environ.get("BROWSER_PATH")
            else "no Chromium or Chrome found"
        )
        raise ConfigError(
            f"static image export needs a Chromium browser: {where}. "
            "Install Debian's package (apt-get install -y chromium) or set "
            "BROWSER_PATH to a Chrome/Chromium executable; HTML export works "
            "without one."
        )
    return path


def server_started() -> bool:
    """Whether this process's kaleido server has been started (and not stopped since)."""
    return _server_started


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


def _call_server(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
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
                raise ConfigError(
                    "the Chromium browser used for static image export stopped "
                    "while starting; expected a working Chromium. Check that "
                    "`chromium --headless --no-sandbox --dump-dom about:blank` "
                    "runs, or set BROWSER_PATH to another Chrome/Chromium."
                )
    if "error" in result:
        err = result["error"]
        if "ChromeNotFound" in type(err).__name__ or "Kaleido requires Google Chrome" in str(err):
            raise ConfigError(
                f"static image export could not start Chromium ({err}); install "
                "chromium or set BROWSER_PATH."
            ) from err
        raise err
    return result["value"]


# --- figures ------------------------------------------------------------------------------------


def _html_bytes(
    fig_dict: dict, width: int | None, height: int | None, *, auto_play: bool = False
) -> bytes:
    import plotly.io as pio

    html = pio.to_html(
        fig_dict,
        include_plotlyjs=True,  # inline plotly.js: the file works offline
        include_mathjax=False,  # never the MathJax CDN
        full_html=True,
        auto_play=auto_play,
        validate=False,
        div_id=_HTML_DIV_ID,
        default_width=f"{width}px" if width else "100%",
        default_height=f"{height}px" if height else "100%",
    )
    return html.encode("utf-8")


def figure_to_bytes(
    fig: Any, fmt: str, *, scale: float = 2.0, width: int | None = None, height: int | None = None
) -> bytes:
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
        Unknown format, impossible size or scale, or no Chromium for PNG, SVG or PDF.
    """
    return figures_to_bytes([(fig, fmt)], scale=scale, width=width, height=height)[0]


def figures_to_bytes(
    items, *, scale: float = 2.0, width: int | None = None, height: int | None = None
) -> list[bytes]:
    """Render several figures at once: :func:`figure_to_bytes` for each ``(fig, fmt)`` pair.

    The renders kaleido makes go to the shared server as one batch, which it spreads over
    its browser tabs (two on a two-core machine), so many figures render faster than one
    by one.

    Parameters
    ----------
    items : iterable of (figure, str)
        Each figure with its format (``"png"``, ``"svg"``, ``"pdf"`` or ``"html"``).
    scale, width, height
        As in :func:`figure_to_bytes`, for every item.

    Returns
    -------
    list of bytes
        In the order of ``items``. The same figure always gives the same bytes on the same
        Chromium: SVG ids and PDF timestamps are made deterministic.

    Raises
    ------
    ConfigError
        Unknown format, impossible size or scale, or no Chromium for PNG, SVG or PDF.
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
    out = [_html_bytes(d, width, height) if f == "html" else b"" for d, f, _ in jobs]
    static = [k for k, (_, f, _) in enumerate(jobs) if f != "html"]
    sizes = {k: s for k, (_, _, s) in enumerate(jobs) if s is not None}  # the static ones
    if not static:
        return out
    scale = _check_scale(scale)
    import kaleido

    with tempfile.TemporaryDirectory(prefix="causalnav-figures-") as tmp:
        paths = {k: Path(tmp) / f"figure{k:05d}.{jobs[k][1]}" for k in static}
        specs = [
            {
                "fig": jobs[k][0],
                "path": paths[k],
                "opts": {
                    "format": jobs[k][1],
                    "width": sizes[k][0],
                    "height": sizes[k][1],
                    "scale": scale,
                },
            }
            for k in static
        ]
        # cancel_on_error=True: a failed figure raises instead of silently going missing
        _call_server(kaleido.write_fig_from_object_sync, specs, cancel_on_error=True)
        for k in static:
            data = paths[k].read_bytes()
            fmt = jobs[k][1]
            out[k] = (
                _canonical_svg(data)
                if fmt == "svg"
                else _canonical_pdf(data)
                if fmt == "pdf"
                else data
            )
    return out


# plotly.js names SVG ids after a random per-plot uid (``clip3f9a2cxyplot``, ``defs-3f9a2c``)
# and the trace uids, random unless set (figure_to_bytes sets them); renaming the ids in
# order of first appearance makes the same figure give the same SVG bytes.
_SVG_ID = re.compile(
    r"""(\bid=")([^"]+)(")|(url\(['"]?#)([^)'"]+)(['"]?\))|"""
    r"""((?:xlink:)?href="#)([^"]+)(")"""
)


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


def write_figure(
    fig: Any,
    path: str | os.PathLike,
    *,
    fmt: str | None = None,
    scale: float = 2.0,
    width: int | None = None,
    height: int | None = None,
) -> Path:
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
    check_output_path(path)  # fail before a possibly slow render
    return write_bytes_atomic(
        path, figure_to_bytes(fig, fmt, scale=scale, width=width, height=height)
    )
