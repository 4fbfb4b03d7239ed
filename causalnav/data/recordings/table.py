"""A tracker's long table (``t, id, x, y[, theta]``; OptiTrack, Vicon, people trackers) as a
:class:`~causalnav.data.recordings.run.Run`."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from ...exceptions import BundleError, Problem
from ..limits import limit_problem, over
from .mapping import RecordingMapping
from .run import Collector, PoseStream, Run
from .tracks import Track

__all__ = ["read_table_run", "TABLE_COLUMNS"]

TABLE_COLUMNS = ("t", "id", "x", "y")
_NS = 1_000_000_000


def _rows(path: Path) -> int:
    """Rows the table claims (Parquet footer) or holds (CSV lines), before parsing it."""
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return pq.ParquetFile(path).metadata.num_rows
    lines = 0
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            lines += chunk.count(b"\n")
    return max(lines - 1, 0)


def _load(path: Path, file: str) -> pd.DataFrame:
    try:
        rows = _rows(path)
        if over("recording_poses", rows):
            raise BundleError(
                [limit_problem("recording_poses", rows, "the rows of the table", file=file)],
                source=str(path),
            )
        if path.suffix == ".parquet":
            return pd.read_parquet(path)
        return pd.read_csv(path, dtype={"id": str})
    except BundleError:
        raise
    except Exception as err:  # pandas/pyarrow raise many kinds for a broken file
        raise BundleError(
            [
                Problem(
                    f"cannot read the table: {type(err).__name__}: "
                    f"{str(err).splitlines()[0] if str(err) else ''}. Expected "
                    f"a CSV or Parquet file with columns t, id, x, y[, theta].",
                    file=file,
                )
            ],
            source=str(path),
        ) from None


def _numeric(table: pd.DataFrame, file: str, problems: list[Problem]) -> dict:
    cols = {}
    for c in ("t", "x", "y") + (("theta",) if "theta" in table.columns else ()):
        values = pd.to_numeric(table[c], errors="coerce").to_numpy(float)
        bad = np.flatnonzero(~np.isfinite(values))
        if c == "theta":
            bad = np.flatnonzero(table[c].notna().to_numpy() & ~np.isfinite(values))
        for row in bad[:5]:
            problems.append(
                Problem(
                    f"{table[c].iloc[row]!r} is not a finite number.",
                    file=file,
                    column=c,
                    row=int(row),
                )
            )
        cols[c] = values
    return cols


def read_table_run(path: str | os.PathLike, mapping: RecordingMapping) -> Run:
    """Read a tracker table; ``robot.id`` and ``human.id`` pick two tracks, every other id
    is a pedestrian. ``t`` is seconds; a missing or empty ``theta`` follows the heading rule
    (``docs/recordings.md``, "Headings").

    Raises
    ------
    BundleError
        Missing columns, non-numbers, an id not in the table, time going backwards in a track.
    """
    p = Path(path)
    file = p.name
    table = _load(p, file)
    problems: list[Problem] = []
    missing = [c for c in TABLE_COLUMNS if c not in table.columns]
    if missing:
        raise BundleError(
            [
                Problem(
                    f"missing column(s) {', '.join(missing)}; the table has "
                    f"{', '.join(map(str, table.columns))}.",
                    file=file,
                )
            ],
            source=str(p),
        )
    cols = _numeric(table, file, problems)
    ids = table["id"].astype(str).str.strip().to_numpy()
    for role, source in (("robot", mapping.robot), ("human", mapping.human)):
        if source.id is None:
            problems.append(
                Problem(
                    f"a table needs {role}.id in the mapping (the track id of the {role}).",
                    file=file,
                )
            )
        elif source.id not in set(ids):
            shown = ", ".join(sorted(set(ids))[:10])
            problems.append(
                Problem(
                    f"{role}.id {source.id!r} is not in column id (ids: {shown}).",
                    file=file,
                    column="id",
                )
            )
    if problems:
        raise BundleError(problems, source=str(p))
    t_ns = np.round(cols["t"] * _NS).astype(np.int64)
    tracks: dict[str, Track] = {}
    theta_all = cols.get("theta", np.full(len(ids), np.nan))
    for key in dict.fromkeys(ids):
        rows = np.flatnonzero(ids == key)
        c = Collector()
        c.t.frombytes(t_ns[rows].tobytes())
        for name, values in (("x", cols["x"]), ("y", cols["y"]), ("theta", theta_all)):
            getattr(c, name).frombytes(np.ascontiguousarray(values[rows], float).tobytes())
        nan = np.full(len(rows), np.nan).tobytes()
        c.vx.frombytes(nan)
        c.vy.frombytes(nan)
        track, backwards = c.track()
        for before, after in backwards[:3]:
            problems.append(
                Problem(
                    f"time goes backwards in track {key}: t={after / _NS:g} "
                    f"after t={before / _NS:g}.",
                    file=file,
                    column="t",
                )
            )
        tracks[key] = track
    if problems:
        raise BundleError(problems, source=str(p))
    assert mapping.robot.id is not None and mapping.human.id is not None  # else a problem
    robot, human = tracks.pop(mapping.robot.id), tracks.pop(mapping.human.id)
    return Run(
        name=file,
        t0_ns=int(t_ns.min()),
        end_ns=int(t_ns.max()),
        robot=PoseStream(label=f"track {mapping.robot.id}", track=robot),
        human=PoseStream(label=f"track {mapping.human.id}", track=human),
        agents=tracks,
        goal=None,
        scene_map=None,
    )
