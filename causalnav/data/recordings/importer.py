"""Recordings in: bags or a tracker table plus a ratings sheet become a validated Bundle;
a whole bag becomes a run table."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..._validation import check_int
from ...exceptions import BundleError, Problem
from ..bundle import bundle_from_frames, write_bundle
from ..format import Bundle
from ..maps import OccupancyMap, read_map
from .bags import bag_name
from .mapping import RecordingMapping, parse_mapping
from .ratings import Rating, read_ratings
from .run import Run
from .stream import read_bag_run
from .table import read_table_run
from .windows import POSE_COLUMNS, cut_window, run_table, stack_windows

__all__ = ["import_bags", "import_table", "read_run", "complete_run"]

MappingSource = str | os.PathLike | Mapping[str, Any] | RecordingMapping


def _mapping(source: MappingSource) -> RecordingMapping:
    return source if isinstance(source, RecordingMapping) else parse_mapping(source)


def read_run(
    bag_path: str | os.PathLike, mapping: MappingSource, rate_hz: float | None = None
) -> pd.DataFrame:
    """A whole recording laid on a regular time grid: the table a sliding-window predictor
    (a timeline) reads.

    The bag is streamed once (memory grows with the poses kept, not the bag's size).

    Parameters
    ----------
    bag_path : path
        A ROS 1 ``.bag``, a ROS 2 bag folder, or a ``.db3`` / ``.mcap`` file.
    mapping : path, mapping or RecordingMapping
        As for :func:`import_bags` (``goal`` may name ratings columns: then goal_x/goal_y
        are NaN here).
    rate_hz : float, optional
        The grid's rate (default the mapping's ``bundle.rate_hz``, 5 Hz).

    Returns
    -------
    DataFrame
        One row per grid time from the run's first to its last time (``docs/recordings.md``,
        "Windows"), columns:

        ``t`` : float, seconds since the run's start (``attrs["t0_ns"]``: the earliest time
        of the poses read, ``/tf_static`` and the map excluded, nanoseconds on the
        mapping's clock);
        ``robot_x``, ``robot_y`` (metres), ``robot_theta`` (radians CCW from +x);
        ``goal_x``, ``goal_y``: the last goal received at or before ``t``;
        ``human_x``, ``human_y``, ``human_theta``;
        ``agent_<k>_x``, ``agent_<k>_y``, ``agent_<k>_theta`` for every pedestrian key
        ``k`` (a person's name, an agent's id).
        A value is NaN where the resampling rules give none (before the first pose, after
        the last, inside a gap over ``time.max_gap_s``); ``attrs["bag"]`` names the bag.

    Raises
    ------
    BundleError
        As :func:`import_bags` for the bag and the mapping.
    """
    m = _mapping(mapping)
    run = read_bag_run(bag_path, m)
    table = run_table(run, m, rate_hz)
    table.attrs.update({"t0_ns": run.t0_ns, "bag": run.name})
    return table


def complete_run(run: pd.DataFrame) -> pd.DataFrame:
    """The frames of a :func:`read_run` table where the robot, the human and the goal are
    all known: what a sliding-window predictor needs.

    Frames before every stream has started (e.g. before the first goal) and after one has
    ended are dropped; a stretch of unknown frames in between cannot be bridged.

    Raises
    ------
    BundleError
        No complete frame, or incomplete frames between complete ones (the message gives
        where; raise ``time.max_gap_s`` in the mapping, or import the rated windows with
        :func:`import_bags` instead).
    """
    need = ["t", *POSE_COLUMNS]
    ok = np.isfinite(run[need].to_numpy(float)).all(axis=1)
    bag = run.attrs.get("bag", "run")
    if not ok.any():
        raise BundleError(
            [
                Problem(
                    "no frame has the robot, the human and the goal all "
                    "known; check the mapping's topics and time.max_gap_s.",
                    file=bag,
                )
            ],
            source=bag,
        )
    first, last = int(np.argmax(ok)), len(ok) - int(np.argmax(ok[::-1])) - 1
    holes = np.flatnonzero(~ok[first : last + 1]) + first
    if holes.size:
        t = run["t"].to_numpy(float)
        raise BundleError(
            [
                Problem(
                    f"the run has {holes.size} frame(s) without a robot, human or goal pose "
                    f"between "
                    f"{t[first]:.3f} s and {t[last]:.3f} s (the first at {t[holes[0]]:.3f} s); a "
                    f"timeline needs one continuous stretch. Raise time.max_gap_s in the mapping "
                    f"(docs/recordings.md), or import the rated windows as a bundle.",
                    file=bag,
                )
            ],
            source=bag,
        )
    out = run.iloc[first : last + 1].reset_index(drop=True)
    out.attrs.update(run.attrs)
    return out


def complete_stretches(run: pd.DataFrame, min_duration_s: float = 0.0) -> list[pd.DataFrame]:
    """Every continuous stretch of a :func:`read_run` table where the robot, the human and
    the goal are all known, lasting at least ``min_duration_s`` (e.g. one window).

    A recording whose streams stop and start again (a bag recorded only around its rated
    windows, a tracker that lost the robot) has several; each gets its own sliding windows.
    Each stretch keeps the run's ``attrs`` and adds ``attrs["stretch"]`` (0, 1, ...) and
    ``attrs["t_offset"]`` (its start, seconds from the run's start); its ``t`` starts at 0.

    Raises
    ------
    BundleError
        No stretch is long enough (the message gives the longest).
    """
    need = ["t", *POSE_COLUMNS]
    ok = np.isfinite(run[need].to_numpy(float)).all(axis=1)
    t = run["t"].to_numpy(float)
    bag = run.attrs.get("bag", "run")
    edges = np.flatnonzero(np.diff(np.r_[0, ok.astype(np.int8), 0]))
    spans = list(zip(edges[::2], edges[1::2]))  # [start, stop) of each complete stretch
    out: list[pd.DataFrame] = []
    longest = 0.0
    for start, stop in spans:
        length = float(t[stop - 1] - t[start])
        longest = max(longest, length)
        if length + 1e-9 < min_duration_s:
            continue
        part = run.iloc[start:stop].reset_index(drop=True)
        part["t"] = part["t"] - float(t[start])
        part.attrs.update(run.attrs)
        part.attrs.update(stretch=len(out), t_offset=float(t[start]))
        out.append(part)
    if not out:
        raise BundleError(
            [
                Problem(
                    f"no stretch of the run has the robot, the human and the goal all known for "
                    f"{min_duration_s:g} s (the longest: {longest:.3f} s of {len(spans)} "
                    f"stretch(es)); "
                    "check the mapping's topics and time.max_gap_s (docs/recordings.md).",
                    file=bag,
                )
            ],
            source=bag,
        )
    return out


def _runs(
    paths: Sequence,
    ratings: list[Rating],
    mapping: RecordingMapping,
    problems: list[Problem],
    n_jobs: int,
) -> dict[str, Run]:
    names = {}
    for p in paths:
        name = bag_name(p)
        if name in names:
            problems.append(
                Problem(
                    f"two bags are named {name!r}; the ratings sheet's bag "
                    f"column could not tell them apart. Rename one.",
                    file=name,
                )
            )
        names[name] = p
    stems = {Path(n).stem: n for n in names}
    for r in ratings:
        if r.bag is None:
            problems.append(
                Problem(
                    "the bag cell is empty; name the bag this window rates.",
                    file="ratings",
                    sample_id=r.sample_id,
                    row=r.row,
                    column="bag",
                )
            )
        elif r.bag not in names and r.bag not in stems:
            problems.append(
                Problem(
                    f"the window names bag {r.bag!r}, which was not given "
                    f"(bags: {', '.join(names)}).",
                    file="ratings",
                    sample_id=r.sample_id,
                    row=r.row,
                    column="bag",
                )
            )
    if problems:
        return {}
    used = [n for n in names if any(r.bag in (n, Path(n).stem) for r in ratings)]
    results = _map(lambda n: _read_one(names[n], mapping), used, n_jobs)
    runs = {}
    for name, result in zip(used, results):
        if isinstance(result, list):
            problems.extend(result)
        else:
            runs[name] = result
            runs.setdefault(Path(name).stem, result)
    return runs


def _read_one(path, mapping) -> Run | list[Problem]:
    """A bag's Run, or its problems (returned, not raised: they cross process boundaries
    under joblib, and every bag's problems are reported together)."""
    try:
        return read_bag_run(path, mapping)
    except BundleError as err:
        return list(err.problems)


def _map(func, items, n_jobs: int) -> list:
    """``func`` over ``items``: here when ``n_jobs == 1``, else with joblib (processes, or
    the active backend such as dask); the same function either way."""
    if n_jobs == 1 or len(items) < 2:
        return [func(i) for i in items]
    from joblib import Parallel, delayed

    return Parallel(n_jobs=n_jobs)(delayed(func)(i) for i in items)


def _bundle(
    runs: dict[str, Run],
    ratings: list[Rating],
    mapping: RecordingMapping,
    problems: list[Problem],
    source: str,
) -> Bundle:
    frames = []
    maps: dict[str, OccupancyMap] = {}
    folder_map = _folder_map(mapping, problems)
    for r in ratings:
        run = runs.get(r.bag) if r.bag is not None else next(iter(runs.values()))
        if run is None:
            continue
        frame = cut_window(run, r, mapping, problems)
        if frame is None:
            continue
        scene = _scene(run, mapping, folder_map, maps, problems)
        if scene is not None:
            frame["scene_id"] = np.full(len(frame["t"]), scene, dtype=object)
        frames.append(frame)
    if problems:
        raise BundleError(problems, source=source)
    episodes = stack_windows(frames)
    meta = dict(mapping.meta)
    meta.setdefault("description", f"imported from {source} by causalnav")
    meta["provenance"] = {
        "imported_from": sorted({r.name for r in runs.values()}),
        "rate_hz": mapping.rate_hz,
        "time_source": mapping.time_source,
        "max_gap_s": mapping.max_gap_s,
    }
    return bundle_from_frames(meta, episodes, maps=maps, source=source)


def _folder_map(mapping: RecordingMapping, problems: list[Problem]):
    if not mapping.map_folder:
        return None
    try:
        return read_map(Path(mapping.map_folder) / "map.yaml")
    except BundleError as err:
        problems.extend(err.problems)
        return None


def _scene(
    run: Run,
    mapping: RecordingMapping,
    folder_map: OccupancyMap | None,
    maps: dict,
    problems: list[Problem],
) -> str | None:
    """The scene of the run's windows, its map added to ``maps``."""
    if folder_map is not None:
        assert mapping.map_folder is not None  # folder_map was read from it
        name = mapping.scene or Path(mapping.map_folder).name
        maps[name] = folder_map
        return name
    if run.scene_map is not None:
        name = mapping.scene or Path(run.name).stem
        if name in maps and not maps[name].equals(run.scene_map):
            problems.append(
                Problem(
                    f"map.scene {name!r} names different maps in different "
                    f"bags; leave map.scene out (each bag's map is then named "
                    f"after the bag) or import the bags separately.",
                    file=run.name,
                )
            )
        maps[name] = run.scene_map
        return name
    return None


def import_bags(
    bag_paths: Sequence[str | os.PathLike],
    ratings: str | os.PathLike,
    mapping: MappingSource,
    out: str | os.PathLike | None = None,
    *,
    table_format: str = "parquet",
    overwrite: bool = False,
    n_jobs: int = 1,
) -> Bundle:
    """Import rated windows from ROS bags into a validated bundle (and write it).

    Parameters
    ----------
    bag_paths : sequence of paths
        ROS 1 ``.bag`` files, ROS 2 bag folders, ``.db3`` / ``.mcap`` files; each one run.
        Only the bags the ratings sheet names are read.
    ratings : path
        The ratings sheet (``docs/recordings.md``, "The ratings sheet").
    mapping : path, mapping or RecordingMapping
        The mapping file (``docs/recordings.md``, "The mapping").
    out : path, optional
        Write the bundle there with :func:`~causalnav.data.bundle.write_bundle` (atomic:
        the folder appears only when complete).
    table_format, overwrite
        As :func:`~causalnav.data.bundle.write_bundle`.
    n_jobs : int
        Read bags in this many processes with joblib (-1: every core, or every worker inside
        ``causalnav.evaluation.dask_backend``); 1 reads them here, one by one. The same
        function reads each bag either way.

    Returns
    -------
    Bundle

    Raises
    ------
    BundleError
        Listing every problem of the mapping, the sheet, each bag and each window; nothing
        is written then.
    """
    if n_jobs != -1:
        check_int("n_jobs", n_jobs, low=1, expected="-1 (every core) or an int >= 1")
    m = _mapping(mapping)
    rows = read_ratings(ratings, m)
    problems: list[Problem] = []
    runs = _runs(list(bag_paths), rows, m, problems, n_jobs)
    bundle = _bundle(runs, rows, m, problems, source=", ".join(bag_name(p) for p in bag_paths))
    if out is not None:
        write_bundle(bundle, out, table_format, overwrite=overwrite)
    return bundle


def import_table(
    table_path: str | os.PathLike,
    ratings: str | os.PathLike,
    mapping: MappingSource,
    out: str | os.PathLike | None = None,
    *,
    table_format: str = "parquet",
    overwrite: bool = False,
) -> Bundle:
    """Import rated windows from a tracker's long table (``t, id, x, y[, theta]``).

    The mapping's ``robot.id`` and ``human.id`` pick the two tracks, every other id is a
    pedestrian (``agent_<id>``); the goal comes from ``goal.columns`` of the sheet, whose
    ``bag`` column is optional (when given it must name the table's file). Otherwise as
    :func:`import_bags`.
    """
    m = _mapping(mapping)
    rows = read_ratings(ratings, m, need_bag=False)
    run = read_table_run(table_path, m)
    problems: list[Problem] = []
    for r in rows:
        if r.bag is not None and r.bag not in (run.name, Path(run.name).stem):
            problems.append(
                Problem(
                    f"the window names {r.bag!r}, not the table {run.name!r}.",
                    file="ratings",
                    sample_id=r.sample_id,
                    row=r.row,
                    column="bag",
                )
            )
    rows = [dataclasses.replace(r, bag=None) for r in rows]
    bundle = _bundle({run.name: run}, rows, m, problems, source=run.name)
    if out is not None:
        write_bundle(bundle, out, table_format, overwrite=overwrite)
    return bundle
