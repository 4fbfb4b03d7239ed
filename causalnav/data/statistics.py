"""What a bundle's recorded robots did: the statistics behind the bundle-derived feasibility
limits (:func:`causalnav.search.feasibility.feasibility_limits`), and their copy in the footer
of a Parquet table written by :func:`causalnav.data.write_bundle`.

The statistics need the time, robot, follower and pedestrian columns of every row (1.23 M
rows in a study 10x the default: ~0.4-0.6 s in a fresh process, more than the rest of an
``explain``). ``write_bundle`` has the table in hand, so it stores them in the Parquet
file's key-value metadata under :data:`FOOTER_KEY`, with the SHA-256 of the bytes before
the footer (every data page) and :data:`VERSION`. :func:`stored_statistics` returns them only
when both still match: a table changed by any tool has other data pages, and its stored
statistics are ignored (computed again); a change of :func:`table_statistics` must bump
:data:`VERSION` (``tests/test_partial_load.py`` fails otherwise).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ..geometry import wrap_angle

__all__ = [
    "FOOTER_KEY",
    "VERSION",
    "statistics_columns",
    "table_statistics",
    "footer_metadata",
    "stored_statistics",
]

#: The Parquet key-value metadata key holding the statistics.
FOOTER_KEY = b"causalnav.robot_statistics"
#: The definition of :func:`table_statistics`; stored statistics of another are ignored.
VERSION = 1
_MAX_ENTRY = 4096  # bytes of the footer entry read at most


def statistics_columns(agent_ids: Sequence[str]) -> list[str]:
    """The columns :func:`table_statistics` reads."""
    people = [f"agent_{k}_{a}" for k in agent_ids for a in "xy"]
    return ["sample_id", "t", "robot_x", "robot_y", "robot_theta", "human_x", "human_y", *people]


def _finite_percentile(values: np.ndarray, q: float) -> float | None:
    values = values[np.isfinite(values)]
    return float(np.percentile(values, q)) if len(values) else None


def table_statistics(
    ep: Mapping[str, Any] | pd.DataFrame, agent_ids: Sequence[str]
) -> dict[str, float | None]:
    """The robots' statistics of a table sorted like ``Bundle.episodes``.

    Parameters
    ----------
    ep : mapping of str to array-like
        The :func:`statistics_columns` (a DataFrame or a dict of arrays); ``sample_id`` in
        any form whose equal values mark one sample's rows.
    agent_ids : sequence of str
        The ``k`` of the ``agent_<k>_x/_y`` columns.

    Returns
    -------
    dict
        ``clearance_pedestrians``: 1st percentile of every (frame, pedestrian) distance,
        metres; ``clearance_follower``: 1st percentile of the robot-follower distance;
        ``speed``, ``turn_rate``, ``acceleration``: 99th percentile of the frame-to-frame
        values (m/s, rad/s, m/s²). None where the table has no such data.
    """

    def col(name: str) -> np.ndarray:
        return np.asarray(ep[name], dtype=np.float64)

    sid = np.asarray(ep["sample_id"])
    t, x, y, th = col("t"), col("robot_x"), col("robot_y"), col("robot_theta")
    same = sid[1:] == sid[:-1]  # consecutive frames of one sample
    dt = np.diff(t)
    vx, vy = np.diff(x) / dt, np.diff(y) / dt
    speed = np.hypot(vx, vy)[same]
    turn = (np.abs(wrap_angle(np.diff(th))) / dt)[same]
    both = same[1:] & same[:-1]
    acc = (np.hypot(np.diff(vx), np.diff(vy)) / dt[1:])[both]
    # every (frame, pedestrian) distance, in one array filled in place
    people = np.empty((len(agent_ids), len(x)))
    for row, k in zip(people, agent_ids):
        np.hypot(col(f"agent_{k}_x") - x, col(f"agent_{k}_y") - y, out=row)
    follower = np.hypot(col("human_x") - x, col("human_y") - y)
    return {
        "clearance_pedestrians": (_finite_percentile(people.ravel(), 1) if len(people) else None),
        "clearance_follower": _finite_percentile(follower, 1),
        "speed": _finite_percentile(speed, 99),
        "turn_rate": _finite_percentile(turn, 99),
        "acceleration": _finite_percentile(acc, 99),
    }


def footer_metadata(
    stats: Mapping[str, float | None], data_pages: bytes | memoryview
) -> dict[bytes, bytes]:
    """The key-value metadata storing ``stats`` for a Parquet file whose bytes before the
    footer are ``data_pages``."""
    doc = {"version": VERSION, "sha256": hashlib.sha256(data_pages).hexdigest(), **stats}
    return {FOOTER_KEY: json.dumps(doc, allow_nan=False).encode()}


def stored_statistics(data: bytes) -> dict[str, float | None] | None:
    """The statistics a Parquet file carries (:func:`footer_metadata`), or None: when it
    carries none, another :data:`VERSION`'s, or data pages other than those they were
    computed from."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        raw = (pq.read_metadata(pa.BufferReader(data)).metadata or {}).get(FOOTER_KEY)
        # ours is ~250 bytes of flat JSON; anything long or nested is not (and a deep
        # nesting would exhaust json's recursion)
        doc = json.loads(raw) if raw and len(raw) <= _MAX_ENTRY else None
    except (pa.ArrowException, OSError, ValueError, RecursionError):
        return None
    if not isinstance(doc, dict) or doc.pop("version", None) != VERSION:
        return None
    footer = 8 + int.from_bytes(data[-8:-4], "little")  # footer, its length, "PAR1"
    if doc.pop("sha256", None) != hashlib.sha256(memoryview(data)[:-footer]).hexdigest():
        return None
    keys = ("clearance_pedestrians", "clearance_follower", "speed", "turn_rate", "acceleration")
    finite = all(v is None or (isinstance(v, float) and math.isfinite(v)) for v in doc.values())
    if set(doc) != set(keys) or not finite:  # (json reads NaN and Infinity; ours has neither)
        return None
    return {k: doc[k] for k in keys}
