"""The ratings sheet: one row per rated window (``docs/recordings.md``, "The ratings sheet")."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from ...exceptions import BundleError, Problem
from ..limits import limit_problem, over
from .mapping import RecordingMapping

__all__ = ["Rating", "read_ratings", "RATING_NAMES"]

RATING_NAMES = ("competence", "intention", "surprise")
_REQUIRED = ("participant_id", "sample_id", "start")


@dataclass(frozen=True)
class Rating:
    """One rated window.

    Attributes
    ----------
    row : int
        0-based data row of the sheet (for messages).
    participant_id, sample_id : str
    bag : str or None
        The recording it rates (a bag's file or folder name); None in a sheet without it.
    start_s, end_s : float
        Seconds, on the clock ``time.ratings`` says; ``end_s`` is ``start_s + window_s``
        where the sheet has no ``end``.
    ratings : mapping of str to float
        competence, intention and, when present, surprise (NaN for an empty cell).
    goal : (float, float) or None
        From the mapping's ``goal.columns``.
    """

    row: int
    participant_id: str
    sample_id: str
    bag: str | None
    start_s: float
    end_s: float
    ratings: dict
    goal: tuple[float, float] | None = None


def _number(value, column: str, row: int, sample: str, file: str, problems) -> float:
    if value is None or (isinstance(value, float) and math.isnan(value)) or str(value) == "":
        return math.nan
    try:
        out = float(value)
    except (TypeError, ValueError):
        out = math.nan
    if not math.isfinite(out):
        problems.append(
            Problem(
                f"{value!r} is not a finite number.",
                file=file,
                sample_id=sample or None,
                column=column,
                row=row,
            )
        )
        out = math.nan
    return out


def read_ratings(
    path: str | os.PathLike, mapping: RecordingMapping, *, need_bag: bool = True
) -> list[Rating]:
    """Read and check the ratings sheet (CSV).

    Raises
    ------
    BundleError
        Every problem with its row: missing columns, non-numbers, a rating outside the
        mapping's ``rating_scale`` or not an integer, ``end <= start`` or a window shorter
        than ``window_s``, a duplicate ``sample_id``.
    """
    file = Path(path).name
    try:
        table = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (OSError, ValueError, UnicodeDecodeError) as err:
        raise BundleError(
            [
                Problem(
                    f"cannot read the ratings sheet: {err}. Expected a CSV file with a header row.",
                    file=file,
                )
            ],
            source=str(path),
        ) from None
    required = _REQUIRED + (("bag",) if need_bag else ())
    if mapping.goal_columns:
        required += mapping.goal_columns
    problems: list[Problem] = []
    missing = [c for c in required if c not in table.columns]
    if missing:
        problems.append(
            Problem(
                f"missing column(s) {', '.join(missing)}; the sheet has "
                f"{', '.join(table.columns)}. Expected one row per rated "
                f"window: {', '.join(required)}, end (optional), "
                f"competence, intention[, surprise].",
                file=file,
            )
        )
        raise BundleError(problems, source=str(path))
    if len(table) == 0:
        raise BundleError(
            [
                Problem(
                    "the sheet has a header but no rows; expected one row per rated window.",
                    file=file,
                )
            ],
            source=str(path),
        )
    if over("samples", len(table)):
        raise BundleError(
            [limit_problem("samples", len(table), "the rows of the ratings sheet", file=file)],
            source=str(path),
        )
    out = [_row(i, rec, mapping, file, problems) for i, rec in enumerate(table.to_dict("records"))]
    frames = sum(
        int((r.end_s - r.start_s) * mapping.rate_hz) + 1 for r in out if r.end_s > r.start_s
    )
    if over("rows", frames):
        problems.append(
            limit_problem(
                "rows", frames, "the frames the windows of the sheet would give", file=file
            )
        )
    seen: dict[str, int] = {}
    for r in out:
        if r.sample_id in seen:
            problems.append(
                Problem(
                    f"sample_id {r.sample_id!r} is used again (first in row "
                    f"{seen[r.sample_id]}); every window needs its own.",
                    file=file,
                    sample_id=r.sample_id,
                    row=r.row,
                )
            )
        seen.setdefault(r.sample_id, r.row)
    if problems:
        raise BundleError(problems, source=str(path))
    return out


def _row(i: int, rec: dict, mapping: RecordingMapping, file: str, problems) -> Rating:
    sample = str(rec["sample_id"]).strip()
    where: dict[str, Any] = dict(file=file, sample_id=sample or None, row=i)
    for col in ("participant_id", "sample_id"):
        if not str(rec[col]).strip():
            problems.append(Problem("empty; every window needs one.", column=col, **where))
    start = _number(rec["start"], "start", i, sample, file, problems)
    if not str(rec["start"]).strip():
        problems.append(
            Problem("start is empty; give the window's start in seconds.", column="start", **where)
        )
    end = _number(rec.get("end", ""), "end", i, sample, file, problems)
    window = mapping.window_s
    if math.isnan(end):
        end = start + window
    elif end <= start:
        problems.append(
            Problem(f"end {end:g} s is not after start {start:g} s.", column="end", **where)
        )
    elif end - start < window - 1e-9:
        problems.append(
            Problem(
                f"the window [{start:g}, {end:g}] s lasts {end - start:g} s, "
                f"less than the bundle's window_s={window:g}.",
                column="end",
                **where,
            )
        )
    lo, hi = mapping.meta.get("rating_scale", (1, 5))
    ratings = {}
    for name in RATING_NAMES:
        if name not in rec:
            continue
        v = _number(rec[name], name, i, sample, file, problems)
        if not math.isnan(v) and (v != int(v) or not lo <= v <= hi):
            problems.append(
                Problem(
                    f"rating {v:g} is outside the scale: expected an integer "
                    f"from {lo} to {hi} (bundle.rating_scale in the mapping).",
                    column=name,
                    **where,
                )
            )
        ratings[name] = v
    goal = None
    if mapping.goal_columns:
        gx, gy = (_number(rec[c], c, i, sample, file, problems) for c in mapping.goal_columns)
        if math.isnan(gx) or math.isnan(gy):
            problems.append(
                Problem(
                    "the goal is empty; goal.columns needs numbers.",
                    column=mapping.goal_columns[0],
                    **where,
                )
            )
        goal = (gx, gy)
    bag = str(rec["bag"]).strip() if "bag" in rec and str(rec["bag"]).strip() else None
    return Rating(
        row=i,
        participant_id=str(rec["participant_id"]).strip(),
        sample_id=sample,
        bag=bag,
        start_s=start,
        end_s=end,
        ratings=ratings,
        goal=goal,
    )
