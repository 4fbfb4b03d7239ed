"""Files out: figures and animations as PNG/SVG/PDF/HTML/GIF/MP4, the explanation bundle.

render (static figures through kaleido's Chromium, one long-lived server per process),
raster (the frames of figures.topdown_animation's figures painted with Pillow, no
browser) < animation (GIF/MP4/HTML) < report (explanation bundle). Atomic writes and zips
are in causalnav._io, the bottom floor, so that the model can save a file without
importing this package. Imports figures, search, model, data and the ground floor.
"""

from __future__ import annotations

from .._io import external_resources, make_zip, write_bytes_atomic, write_text_atomic, zip_bytes
from ..vocabulary import BUNDLE_VIEWS
from .animation import (
    ANIMATION_FORMATS,
    FRAME_RENDERERS,
    animation_frames,
    animation_to_bytes,
    check_mp4,
    write_animation,
)
from .render import (
    FIGURE_FORMATS,
    MIME_TYPES,
    figure_to_bytes,
    figures_to_bytes,
    write_figure,
)
from .report import (
    BUNDLE_FIGURE_FORMATS,
    bundle_figures,
    bundle_file_name,
    explanation_bundle,
    explanation_json,
    warm_up,
    write_explanation_bundle,
)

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
    "bundle_figures",
]
