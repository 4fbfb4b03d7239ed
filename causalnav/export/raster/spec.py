"""Reading a plotly figure dict: the template under the layout, typed arrays, fonts,
JavaScript rounding - what :mod:`.layout`, :mod:`.axes`, :mod:`.guides` and :mod:`.scene`
share.
"""

from __future__ import annotations

import copy
import math
import re

import numpy as np

__all__ = [
    "AXIS_KEY",
    "MID_SHIFT",
    "CAP_SHIFT",
    "MINUS",
    "DEFAULT_FONT",
    "jsround",
    "as_array",
    "merged_layout",
    "font_of",
]


AXIS_KEY = re.compile(r"^([xy])axis(\d*)$")
MID_SHIFT, CAP_SHIFT = 0.35, 0.70
MINUS = "\u2212"
DEFAULT_FONT = {"family": '"Open Sans", verdana, arial, sans-serif', "size": 12,
                "color": "#444"}


def jsround(v: float) -> int:
    """JavaScript's ``Math.round``: halves round up (Python's ``round`` rounds them to even)."""
    return int(math.floor(v + 0.5))


def as_array(value, *, ndim: int = 1) -> np.ndarray:
    """A float array of a plotly data value: a list, an ndarray, or plotly's typed-array
    dict ``{"dtype", "bdata", "shape"}`` (what ``fig.to_dict()`` gives for numpy data)."""
    if isinstance(value, dict) and "bdata" in value:
        import base64

        arr = np.frombuffer(base64.b64decode(value["bdata"]), dtype=np.dtype(value["dtype"]))
        shape = value.get("shape")
        if shape:
            dims = [int(v) for v in str(shape).split(",")] if isinstance(shape, str) else shape
            arr = arr.reshape(dims)
        return arr.astype(float)
    if value is None:
        return np.asarray([], dtype=float)
    arr = np.asarray([np.nan if v is None else v for v in value] if isinstance(value, (list, tuple))
                     and ndim == 1 else value, dtype=float)
    return arr if ndim != 1 else arr.reshape(-1) if arr.ndim > 1 else arr


# --- the layout under its template ------------------------------------------------------------

def _deep_over(under: dict, over: dict) -> dict:
    out = copy.deepcopy(under)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_over(out[key], value)
        else:
            out[key] = value
    return out


def merged_layout(fig_dict: dict) -> dict:
    """The layout with its template's layout underneath (the template's ``xaxis`` /
    ``yaxis`` apply to every x / y axis, as in plotly.js)."""
    layout = copy.deepcopy(fig_dict.get("layout") or {})
    template = layout.pop("template", None) or {}
    base = copy.deepcopy(template.get("layout") or {}) if isinstance(template, dict) else {}
    for key in list(layout):
        m = AXIS_KEY.match(key)
        if m and m.group(2) and f"{m.group(1)}axis" in base:
            layout[key] = _deep_over(base[f"{m.group(1)}axis"], layout[key])
    return _deep_over(base, layout)


def font_of(spec: dict | None, base: dict) -> dict:
    return {**base, **{k: v for k, v in (spec or {}).items() if v is not None}}
