"""Cutting a run into rated windows on the bundle's time grid, and laying a whole run on a
grid (the run table). ``docs/recordings.md`` ("Windows") states the rules.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from ...exceptions import Problem
from .mapping import RecordingMapping
from .ratings import Rating
from .run import Run
from .tracks import AFTER, BEFORE, GAP, OK, Sampled, resample

__all__ = ["grid_ns", "cut_window", "stack_windows", "run_table", "POSE_COLUMNS"]

_NS = 1_000_000_000
POSE_COLUMNS = (
    "robot_x",
    "robot_y",
    "robot_theta",
    "goal_x",
    "goal_y",
    "human_x",
    "human_y",
    "human_theta",
)


def grid_ns(start_ns: int, end_ns: int, rate_hz: float) -> np.ndarray:
    """Grid times from ``start_ns`` to ``end_ns`` (both included when on the grid) at
    ``rate_hz``, in integer nanoseconds (so a recorded stamp on the grid matches exactly)."""
    n = int(math.floor((end_ns - start_ns) * rate_hz / _NS + 1e-6)) + 1
    return start_ns + np.round(np.arange(n) * (_NS / rate_hz)).astype(np.int64)


def _status_problems(
    s: Sampled,
    grid: np.ndarray,
    what: str,
    label: str,
    rating: Rating,
    bag: str,
    max_gap_s: float,
    origin_ns: int,
) -> list[Problem]:
    """The problems of one object in one window; times on the ratings sheet's clock."""
    where: dict[str, Any] = dict(file=bag, sample_id=rating.sample_id)
    a, b = rating.start_s, rating.end_s
    out = []
    rel = lambda ns: (ns - origin_ns) / _NS  # noqa: E731 - the sheet's clock
    if (s.status == BEFORE).all() or (s.status == AFTER).all():
        out.append(
            Problem(f"no {what} message inside the window [{a:.3f}, {b:.3f}] s ({label}).", **where)
        )
        return out
    for code, text in ((BEFORE, "starts before the first"), (AFTER, "runs past the last")):
        hit = np.flatnonzero(s.status == code)
        if hit.size:
            out.append(
                Problem(
                    f"the window [{a:.3f}, {b:.3f}] s {text} {what} pose "
                    f"({label}): no {what} pose from {rel(grid[hit[0]]):.3f} s "
                    f"to {rel(grid[hit[-1]]):.3f} s. Move the window inside the "
                    f"recording.",
                    **where,
                )
            )
    hit = np.flatnonzero(s.status == GAP)
    if hit.size:
        out.append(
            Problem(
                f"the {what} poses ({label}) have a gap longer than "
                f"time.max_gap_s={max_gap_s:g} s around {rel(grid[hit[0]]):.3f} s "
                f"({hit.size} grid times inside it); raise time.max_gap_s or "
                f"drop the window.",
                **where,
            )
        )
    return out


def _goal(run: Run, rating: Rating, start_ns: int, end_ns: int):
    if rating.goal is not None:
        return rating.goal
    g = run.goal
    if g is None:  # a tracker table's run: no goal topic, the goal comes from the ratings
        return None
    i = int(np.searchsorted(g.t_ns, start_ns, side="right")) - 1
    if i < 0:
        i = 0 if len(g) and g.t_ns[0] <= end_ns else -1
    return None if i < 0 else (float(g.x[i]), float(g.y[i]))


def cut_window(
    run: Run, rating: Rating, mapping: RecordingMapping, problems: list[Problem]
) -> dict[str, np.ndarray] | None:
    """One rated window as bundle columns (``t`` from 0; one array per column, ids and
    ratings repeated), or None with its problems added. :func:`stack_windows` makes them
    a table."""
    origin = run.t0_ns if mapping.ratings_time == "relative" else 0
    start = origin + round(rating.start_s * _NS)
    end = origin + round(rating.end_s * _NS)
    grid = grid_ns(start, end, mapping.rate_hz)
    gap = round(mapping.max_gap_s * _NS)
    sampled, bad = {}, []
    for what, stream in (("robot", run.robot), ("human", run.human)):
        sampled[what] = stream.sample(grid, gap)
        bad += _status_problems(
            sampled[what], grid, what, stream.label, rating, run.name, mapping.max_gap_s, origin
        )
    goal = _goal(run, rating, start, end)
    if goal is None:
        bad.append(
            Problem(
                f"no goal received before or inside the window "
                f"[{rating.start_s:.3f}, {rating.end_s:.3f}] s on "
                f"{mapping.goal_topic}.",
                file=run.name,
                sample_id=rating.sample_id,
            )
        )
    problems.extend(bad)
    if bad:
        return None
    robot, human = sampled["robot"], sampled["human"]
    n = len(grid)
    frame = {
        "participant_id": np.full(n, rating.participant_id, dtype=object),
        "sample_id": np.full(n, rating.sample_id, dtype=object),
        "t": (grid - start) / _NS,
        "robot_x": robot.x,
        "robot_y": robot.y,
        "robot_theta": robot.theta,
        "goal_x": np.full(n, goal[0]),
        "goal_y": np.full(n, goal[1]),
        "human_x": human.x,
        "human_y": human.y,
        "human_theta": human.theta,
    }
    for name, value in rating.ratings.items():
        frame[name] = np.full(n, value)
    frame.update(_agents(run, grid, gap))
    return frame


def stack_windows(windows: list[dict[str, np.ndarray]]) -> pd.DataFrame:
    """Windows from :func:`cut_window` as one table, in order; a column some windows lack
    (a pedestrian, a rating) is NaN (empty text for ``scene_id``) in those."""
    columns = list(dict.fromkeys(c for w in windows for c in w))
    table = {}
    for c in columns:
        parts = []
        for w in windows:
            n = len(w["t"])
            parts.append(
                w[c]
                if c in w
                else np.full(
                    n, "" if c == "scene_id" else np.nan, dtype=object if c == "scene_id" else float
                )
            )
        table[c] = np.concatenate(parts)
    return pd.DataFrame(table)


def _agents(run: Run, grid: np.ndarray, gap: int) -> dict[str, np.ndarray]:
    """Pedestrians on the grid: NaN wherever one is not seen (no rule is broken by that)."""
    out = {}
    for key, track in run.agents.items():
        s = resample(track, grid, gap)
        if (s.status == OK).any():
            out[f"agent_{key}_x"], out[f"agent_{key}_y"] = s.x, s.y
            out[f"agent_{key}_theta"] = s.theta
    return out


def run_table(run: Run, mapping: RecordingMapping, rate_hz: float | None = None) -> pd.DataFrame:
    """The whole run on a grid from its first to its last time (see ``read_run``)."""
    grid = grid_ns(run.t0_ns, run.end_ns, rate_hz or mapping.rate_hz)
    gap = round(mapping.max_gap_s * _NS)
    robot = run.robot.sample(grid, gap)
    human = run.human.sample(grid, gap)
    table = {
        "t": (grid - run.t0_ns) / _NS,
        "robot_x": robot.x,
        "robot_y": robot.y,
        "robot_theta": robot.theta,
    }
    gx = np.full(len(grid), np.nan)
    gy = np.full(len(grid), np.nan)
    if run.goal is not None and len(run.goal):
        i = np.searchsorted(run.goal.t_ns, grid, side="right") - 1
        ok = i >= 0
        gx[ok], gy[ok] = run.goal.x[i[ok]], run.goal.y[i[ok]]
    table.update(
        {
            "goal_x": gx,
            "goal_y": gy,
            "human_x": human.x,
            "human_y": human.y,
            "human_theta": human.theta,
        }
    )
    table.update(_agents(run, grid, gap))
    return pd.DataFrame(table)
