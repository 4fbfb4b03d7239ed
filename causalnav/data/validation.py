"""Bundle validation: the episode table checked column by column, every problem listed.

The column constants of the bundle format (docs/bundle-format.md) and the checks behind
:func:`causalnav.data.bundle.load_bundle`.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from ..exceptions import Problem
from .format import (
    _AGENT_PARTS,
    _AGENT_RE,
    _ID_COLUMNS,
    _MAX_LISTED,
    _NA_TOKENS,
    _POSE_COLUMNS,
    EXTRA_RATING_COLUMNS,
    RATING_COLUMNS,
    REQUIRED_COLUMNS,
    BundleMeta,
    _natural_key,
)
from .limits import limit_problem, over
from .maps import OccupancyMap

# -- column conversion -----------------------------------------------------------------


def _float_or_nan(v: Any) -> float:
    """A cell as float: too large -> +-inf (reported as infinite), not a number -> NaN."""
    if isinstance(v, str) and "_" in v:  # Python's float() accepts "1_000"; pandas does not
        return math.nan
    try:
        return float(v)
    except OverflowError:  # a Python int beyond float64
        negative = v < 0 if isinstance(v, int) else str(v).strip().startswith("-")
        return -math.inf if negative else math.inf
    except (TypeError, ValueError):
        return math.nan


def _as_float(s: pd.Series) -> tuple[np.ndarray, np.ndarray]:
    """(float64 values with NaN for missing, bool mask of cells that are not numbers)."""
    if pd.api.types.is_bool_dtype(s):
        return np.full(len(s), np.nan), s.notna().to_numpy()
    if pd.api.types.is_numeric_dtype(s):
        return s.to_numpy(dtype=np.float64, na_value=np.nan), np.zeros(len(s), bool)
    try:
        num = pd.to_numeric(s, errors="coerce")
    except OverflowError:  # an integer beyond float64 (e.g. 400 digits): cell by cell
        num = pd.Series(
            [_float_or_nan(v) for v in s.to_numpy(dtype=object)], index=s.index, dtype=np.float64
        )
    vals = num.to_numpy(dtype=np.float64, na_value=np.nan)
    missing = s.isna().to_numpy().copy()
    is_str = np.array([isinstance(v, str) for v in s.to_numpy(dtype=object)], dtype=bool)
    if is_str.any():
        stripped = s[is_str].astype(str).str.strip()
        missing[is_str] |= stripped.isin(_NA_TOKENS).to_numpy()
    return vals, np.isnan(vals) & ~missing


def _as_ids(s: pd.Series) -> tuple[np.ndarray, np.ndarray]:
    """(object array of str ids, bool mask of empty cells).

    Works on the distinct values only (ids repeat on every frame), which keeps 125k rows
    fast.
    """
    codes, uniq = pd.factorize(s, use_na_sentinel=True)
    texts = []
    for u in uniq.tolist():
        if isinstance(u, float) and u.is_integer():
            # an int column with a gap becomes float in pandas/parquet: "3", not "3.0"
            texts.append(str(int(u)))
        else:
            texts.append(str(u))
    texts.append("")  # code -1 (missing) indexes this
    table = np.array(texts, dtype=object)
    blank = np.array([t.strip() == "" for t in texts], dtype=bool)
    return table[codes], blank[codes]


# -- row-level problem reporting --------------------------------------------------------


class _Reporter:
    """Collects row problems with sample id, column and row; caps each (check, column)."""

    def __init__(self, problems: list[Problem], file: str, sids: np.ndarray | None):
        self.problems = problems
        self.file = file
        self.sids = sids

    def sid(self, row: int) -> str | None:
        if self.sids is None:
            return None
        s = self.sids[row]
        return None if s is None else str(s)

    def rows(self, rows: np.ndarray, column: str | None, message, what: str) -> None:
        """``message(row) -> str`` for each listed row; ``what`` names the problem in the
        summary line for rows beyond the cap."""
        rows = np.asarray(rows, dtype=np.int64)
        for r in rows[:_MAX_LISTED].tolist():
            self.problems.append(
                Problem(message(r), file=self.file, sample_id=self.sid(r), column=column, row=r)
            )
        rest = rows[_MAX_LISTED:]
        if len(rest):
            samples = []
            if self.sids is not None:
                samples = list(dict.fromkeys(str(s) for s in self.sids[rest] if s is not None))
            eg = ", ".join(samples[:5]) + (", ..." if len(samples) > 5 else "")
            plural = "s" if len(samples) != 1 else ""
            in_samples = f", in {len(samples)} sample{plural}: {eg}" if samples else ""
            self.problems.append(
                Problem(
                    f"... and {len(rest)} more rows with {what} (rows {rest[0]} to "
                    f"{rest[-1]}{in_samples}).",
                    file=self.file,
                    column=column,
                )
            )


def _cell(v: Any) -> str:
    """A table cell as the user wrote it: numbers plainly, text quoted."""
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, float, np.integer, np.floating)):
        return f"{float(v):g}"
    return repr(v)


# -- validation --------------------------------------------------------------------------


def size_problems(
    n_rows: int,
    columns: list[str],
    file: str,
    *,
    n_samples: int | None = None,
    n_participants: int | None = None,
) -> list[Problem]:
    """The first size limit an episodes table of this shape exceeds, as the validator
    reports it (a list of at most one :class:`Problem`): rows, columns, cells, pedestrian
    tracks, then (when given) samples and participants. ``simulate`` asks this before it
    simulates, so a study that would be refused fails at once with the same message."""
    n_agents = len({m.group(1) for c in columns if (m := _AGENT_RE.match(c))})
    for key, got, subject in (
        ("rows", n_rows, "the number of rows"),
        ("columns", len(columns), "the number of columns"),
        ("cells", n_rows * len(columns), "rows x columns"),
        ("agents", n_agents, "the number of pedestrian tracks"),
        ("samples", n_samples, "the number of samples"),
        ("participants", n_participants, "the number of participants"),
    ):
        if got is not None and over(key, got):
            return [limit_problem(key, got, subject, file=file)]
    return []


def _validate_episodes(
    df: pd.DataFrame,
    meta: BundleMeta,
    maps: Mapping[str, OccupancyMap],
    file: str,
    problems: list[Problem],
    broken_maps: frozenset[str] | set[str] = frozenset(),
) -> pd.DataFrame | None:
    """Check every rule of docs/bundle-format.md; return the internal form, or None when a
    problem was found (all of them are appended to ``problems``).

    The steps, in the order their problems are listed: the table's shape (unique column
    names, rows, size limits), the required columns, the ids, the sample and participant
    limits, the poses, the ratings, the pedestrians, the scenes, then each sample's
    participant and time axis. The first three and the limits stop the validation; the
    others all report.
    """
    n_before = len(problems)
    checked = _checked_shape(df, file, problems)
    if checked is None:
        return None
    df = checked
    rating_columns = _rating_columns(meta)
    if not _check_required(df, rating_columns, file, problems):
        return None
    ids, empties = _read_ids(df)
    sids = None
    if "sample_id" in ids:
        sids = ids["sample_id"].astype(object)  # a copy; None where empty
        sids[empties["sample_id"]] = None
    rep = _Reporter(problems, file, sids)
    _report_empty_ids(ids, empties, rep)
    codes = None if sids is None else pd.factorize(pd.Series(sids, dtype=object))[0]
    too_many = _count_problems(codes, ids, file)
    if too_many:
        problems.extend(too_many)
        return None
    poses = _read_poses(df, rep)
    ratings = _read_ratings(df, meta, rating_columns, codes, rep)
    agents = _read_pedestrians(df, rep)
    scenes = _read_scenes(df, maps, broken_maps, codes, rep)
    if codes is not None and "participant_id" in ids:
        _check_one_participant(codes, ids["participant_id"], empties["participant_id"], rep)
    if codes is not None and "t" in poses:
        _check_time(poses["t"], codes, meta.window_s, rep)
    if len(problems) > n_before:
        return None
    assert codes is not None  # sample_id is required: without it a problem was reported
    return _internal_form(df, ids, poses, ratings, rating_columns, scenes, agents, codes)


def _checked_shape(df: pd.DataFrame, file: str, problems: list[Problem]) -> pd.DataFrame | None:
    """The table with str column names (a new frame: the caller's is never touched), or None
    when a column name repeats, there are no rows, or a size limit is exceeded."""
    columns = [str(c) for c in df.columns]
    if len(set(columns)) != len(columns):
        for d in sorted({c for c in columns if columns.count(c) > 1}):
            problems.append(
                Problem(
                    f"column '{d}' appears more than once; every column name must be unique.",
                    file=file,
                    column=d,
                )
            )
        return None
    df = df.set_axis(columns, axis=1)
    if len(df) == 0:
        problems.append(Problem("has no rows; expected one row per frame.", file=file))
        return None
    too_big = size_problems(len(df), columns, file)
    if too_big:
        problems.extend(too_big)
        return None
    return df


def _rating_columns(meta: BundleMeta) -> tuple[str, ...]:
    """The rating columns a table may have: the built-in ones, then those ``meta`` declares."""
    declared = (r.name for r in meta.ratings)
    return tuple(dict.fromkeys((*RATING_COLUMNS, *EXTRA_RATING_COLUMNS, *declared)))


def _check_required(
    df: pd.DataFrame, rating_columns: tuple[str, ...], file: str, problems: list[Problem]
) -> bool:
    """Report each missing required column (with a hint from a near name); False when none
    of them is there (not an episodes table at all: nothing more to check)."""
    columns = list(df.columns)
    known = set(REQUIRED_COLUMNS + rating_columns + ("scene_id",))
    unknown = [x for x in columns if x not in known and not _AGENT_RE.match(x)]
    missing_required = [c for c in REQUIRED_COLUMNS if c not in df]
    if len(missing_required) == len(REQUIRED_COLUMNS):
        shown = ", ".join(columns[:6]) + (", ..." if len(columns) > 6 else "")
        problems.append(
            Problem(
                f"does not look like an episodes table: none of the required columns "
                f"({', '.join(REQUIRED_COLUMNS)}) is there; its columns are: {shown}. See "
                f"docs/bundle-format.md.",
                file=file,
            )
        )
        return False
    for c in missing_required:
        # a hint only from columns causalnav does not know (a typo, another case)
        close = [x for x in unknown if x.lower() == c.lower()]
        close = close or difflib.get_close_matches(c, unknown, n=1, cutoff=0.8)
        hint = (
            f" There is a column '{close[0]}'; names are case-sensitive and exact." if close else ""
        )
        problems.append(
            Problem(
                f"missing required column '{c}' (the required columns are "
                f"listed in docs/bundle-format.md).{hint}",
                file=file,
                column=c,
            )
        )
    return True


def _read_ids(df: pd.DataFrame) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The id columns that are there: (column -> str ids, column -> mask of empty cells)."""
    ids: dict[str, np.ndarray] = {}
    empties: dict[str, np.ndarray] = {}
    for c in _ID_COLUMNS:
        if c in df:
            ids[c], empties[c] = _as_ids(df[c])
    return ids, empties


def _report_empty_ids(
    ids: dict[str, np.ndarray], empties: dict[str, np.ndarray], rep: _Reporter
) -> None:
    for c in _ID_COLUMNS:
        if c in ids:
            rep.rows(
                np.flatnonzero(empties[c]),
                c,
                lambda r, c=c: f"empty {c}; every row needs a {c} (text).",
                f"an empty {c}",
            )


def _count_problems(
    codes: np.ndarray | None, ids: dict[str, np.ndarray], file: str
) -> list[Problem]:
    """The sample limit, then the participant limit, as at most one :class:`Problem`."""
    if codes is not None:
        n_samples = int(codes.max()) + 1 if len(codes) else 0
        if over("samples", n_samples):
            return [limit_problem("samples", n_samples, "the number of samples", file=file)]
    if "participant_id" in ids:
        n_part = len(pd.unique(ids["participant_id"]))
        if over("participants", n_part):
            return [limit_problem("participants", n_part, "the number of participants", file=file)]
    return []


def _read_poses(df: pd.DataFrame, rep: _Reporter) -> dict[str, np.ndarray]:
    """t and the pose/goal coordinates that are there, as floats; reports cells that are
    not numbers, missing or infinite."""
    floats: dict[str, np.ndarray] = {}
    for c in _POSE_COLUMNS:
        if c not in df:
            continue
        vals, nonnum = _as_float(df[c])
        floats[c] = vals
        rep.rows(
            np.flatnonzero(nonnum),
            c,
            lambda r, c=c: (
                f"non-numeric value {_cell(df[c].iat[r])}; expected a "
                f"number ({'seconds' if c == 't' else 'metres or radians'})."
            ),
            "non-numeric values",
        )
        rep.rows(
            np.flatnonzero(np.isnan(vals) & ~nonnum),
            c,
            lambda r, c=c: f"missing value (empty/NaN); {c} is required in every frame.",
            "missing values",
        )
        rep.rows(
            np.flatnonzero(np.isinf(vals)),
            c,
            lambda r, c=c: f"infinite value {_inf_str(floats[c][r])}; expected a finite number.",
            "infinite values",
        )
    return floats


def _read_ratings(
    df: pd.DataFrame,
    meta: BundleMeta,
    rating_columns: tuple[str, ...],
    codes: np.ndarray | None,
    rep: _Reporter,
) -> dict[str, np.ndarray]:
    """The rating columns that are there, as floats; reports a bad rating once per sample
    and a rating that is not the same on every frame of its sample."""
    declared = {r.name: r for r in meta.ratings}
    ratings: dict[str, np.ndarray] = {}
    for c in rating_columns:
        if c not in df:
            continue
        lo, hi = declared[c].scale if c in declared else meta.rating_scale
        scale_name = f"the scale of rating '{c}'" if c in declared else "rating_scale"
        ratings[c] = _read_rating(df[c], lo, hi, scale_name, codes, rep)
    return ratings


def _read_rating(
    s: pd.Series, lo: int, hi: int, scale_name: str, codes: np.ndarray | None, rep: _Reporter
) -> np.ndarray:
    c = str(s.name)
    vals, nonnum = _as_float(s)
    bad_val = (
        nonnum
        | np.isinf(vals)
        | (np.isfinite(vals) & ((vals != np.round(vals)) | (vals < lo) | (vals > hi)))
    )

    def why(r: int) -> str:
        v = vals[r]
        what = (
            "is not a number"
            if nonnum[r]
            else f"is outside {scale_name} [{lo}, {hi}]"
            if (v < lo or v > hi)
            else "is not a whole number"
        )
        return (
            f"rating {_cell(s.iat[r])} {what}; use whole numbers {lo}..{hi}, or "
            f"leave the cells of an unrated sample empty."
        )

    # A rating repeats on every frame of its sample: report a bad one once per sample.
    rep.rows(_first_per_sample(np.flatnonzero(bad_val), codes), c, why, "invalid ratings")
    if codes is not None:
        _check_constant(vals, codes, c, rep)
    return vals


def _read_pedestrians(df: pd.DataFrame, rep: _Reporter) -> dict[str, np.ndarray]:
    """The columns of every complete pedestrian (agent_<k>_x, _y, _theta), as floats, in
    natural order of k; reports incomplete column groups, cells that are not numbers or
    infinite, and positions with only x or only y."""
    agent_parts: dict[str, dict[str, str]] = {}
    for c in df.columns:
        m = _AGENT_RE.match(c)
        if m:
            agent_parts.setdefault(m.group(1), {})[m.group(2)] = c
    complete: dict[str, np.ndarray] = {}
    for k in sorted(agent_parts, key=_natural_key):
        floats = _read_pedestrian(df, k, agent_parts[k], rep)
        if floats is not None:
            complete.update((f"agent_{k}_{p}", floats[f"agent_{k}_{p}"]) for p in _AGENT_PARTS)
    return complete


def _read_pedestrian(
    df: pd.DataFrame, k: str, parts: dict[str, str], rep: _Reporter
) -> dict[str, np.ndarray] | None:
    """Pedestrian ``k``'s columns (``parts``: x/y/theta -> column) as floats, or None when
    one of the three is missing."""
    missing = [p for p in _AGENT_PARTS if p not in parts]
    for p in missing:
        have = ", ".join(parts[q] for q in _AGENT_PARTS if q in parts)
        rep.problems.append(
            Problem(
                f"pedestrian columns incomplete: {have} present but agent_{k}_{p} missing; "
                f"each pedestrian needs agent_{k}_x, agent_{k}_y and agent_{k}_theta (NaN in "
                f"frames where it is absent).",
                file=rep.file,
                column=f"agent_{k}_{p}",
            )
        )
    floats: dict[str, np.ndarray] = {}
    for c in parts.values():
        vals, nonnum = _as_float(df[c])
        floats[c] = vals
        rep.rows(
            np.flatnonzero(nonnum),
            c,
            lambda r, c=c: (
                f"non-numeric value {_cell(df[c].iat[r])}; expected a "
                f"number or empty (pedestrian absent)."
            ),
            "non-numeric values",
        )
        rep.rows(
            np.flatnonzero(np.isinf(vals)),
            c,
            lambda r: "infinite value; expected a finite number or empty.",
            "infinite values",
        )
    if missing:
        return None
    x, y = floats[parts["x"]], floats[parts["y"]]
    rep.rows(
        np.flatnonzero(np.isnan(x) != np.isnan(y)),
        parts["x"],
        lambda r: (
            f"agent_{k}_x and agent_{k}_y must be both given or both "
            f"empty in a frame; here only one is."
        ),
        f"half-given agent_{k} positions",
    )
    return floats


def _read_scenes(
    df: pd.DataFrame,
    maps: Mapping[str, OccupancyMap],
    broken_maps: frozenset[str] | set[str],
    codes: np.ndarray | None,
    rep: _Reporter,
) -> np.ndarray | None:
    """The scene_id column ("" where empty), or None when there is none; reports a scene
    without a map and a scene that changes within a sample."""
    if "scene_id" not in df:
        return None
    scene_vals, scene_empty = _as_ids(df["scene_id"])
    scene_vals = np.where(scene_empty, "", scene_vals).astype(object)
    for s in pd.unique(scene_vals[~scene_empty]):
        # a scene whose map failed to load is already reported against the map file
        if s not in maps and s not in broken_maps:
            r = int(np.flatnonzero(scene_vals == s)[0])
            known = ", ".join(sorted(maps)) or "none"
            rep.problems.append(
                Problem(
                    f"scene_id {s!r} has no map: expected maps/{s}/map.yaml in the bundle "
                    f"(maps found: {known}). Add the map, or leave scene_id empty.",
                    file=rep.file,
                    sample_id=rep.sid(r),
                    column="scene_id",
                    row=r,
                )
            )
    if codes is not None:
        _check_constant_text(scene_vals, codes, "scene_id", rep)
    return scene_vals


def _internal_form(
    df: pd.DataFrame,
    ids: dict[str, np.ndarray],
    poses: dict[str, np.ndarray],
    ratings: dict[str, np.ndarray],
    rating_columns: tuple[str, ...],
    scenes: np.ndarray | None,
    agents: dict[str, np.ndarray],
    codes: np.ndarray,
) -> pd.DataFrame:
    """The validated table: typed columns in the format's order, then the other columns as
    given; rows sorted by sample, then t."""
    out: dict[str, Any] = {}
    for c in _ID_COLUMNS:
        out[c] = pd.Series(ids[c], dtype="str")
    for c in _POSE_COLUMNS:
        out[c] = poses[c]
    for c in RATING_COLUMNS:
        out[c] = ratings.get(c, np.full(len(df), np.nan))
    for c in rating_columns[len(RATING_COLUMNS) :]:
        if c in ratings:
            out[c] = ratings[c]
    if scenes is not None:
        out["scene_id"] = pd.Series(scenes, dtype="str")
    out.update(agents)
    for c in df.columns:
        if c not in out:
            out[c] = df[c].reset_index(drop=True)
    table = pd.DataFrame(out)
    order = np.lexsort((poses["t"], codes))
    return table.take(order).reset_index(drop=True)


def _inf_str(v: float) -> str:
    return "inf" if v > 0 else "-inf"


def _first_per_sample(rows: np.ndarray, codes: np.ndarray | None) -> np.ndarray:
    if codes is None or len(rows) == 0:
        return rows
    c = codes[rows]
    keep = (c < 0) | ~pd.Series(c).duplicated().to_numpy()
    return rows[keep]


def _group(codes: np.ndarray, valid: np.ndarray):
    """Rows with code >= 0 and ``valid``, stable-sorted by sample code: (rows, codes, starts)."""
    rows = np.flatnonzero((codes >= 0) & valid)
    order = np.argsort(codes[rows], kind="stable")
    rows = rows[order]
    sc = codes[rows]
    starts = np.flatnonzero(np.r_[True, sc[1:] != sc[:-1]]) if len(sc) else np.array([], int)
    return rows, sc, starts


def _check_constant(vals: np.ndarray, codes: np.ndarray, col: str, rep: _Reporter) -> None:
    rows, sc, starts = _group(codes, np.ones(len(vals), bool))
    if len(rows) == 0:
        return
    v = vals[rows]
    sizes = np.diff(np.r_[starts, len(rows)])
    rated = np.add.reduceat(~np.isnan(v), starts)
    mixed = (rated > 0) & (rated < sizes)
    vmin = np.fmin.reduceat(v, starts)
    vmax = np.fmax.reduceat(v, starts)
    changes = vmin != vmax  # NaN-free where rated > 0 thanks to fmin/fmax
    g_mixed = np.flatnonzero(mixed)
    if len(g_mixed):
        first_nan = _first_row_where(np.isnan(v), starts, sizes, g_mixed)
        info = {int(rows[i]): (int(rated[g]), int(sizes[g])) for i, g in zip(first_nan, g_mixed)}
        rep.rows(
            rows[first_nan],
            col,
            lambda r: (
                f"rating given in {info[r][0]} of {info[r][1]} frames of the sample "
                f"and empty in the others; give it on every frame, or on none for "
                f"an unrated sample."
            ),
            "partly missing ratings",
        )
    g_change = np.flatnonzero(changes & (rated > 0))
    if len(g_change):
        first_val = np.where(np.isnan(v), np.nan, v)
        # the first row whose value differs from the sample's first rated value
        ref = np.repeat(vmin, sizes)
        differs = ~np.isnan(first_val) & (first_val != ref)
        first_diff = _first_row_where(differs, starts, sizes, g_change)
        info = {int(rows[i]): (vmin[g], vmax[g]) for i, g in zip(first_diff, g_change)}
        rep.rows(
            rows[first_diff],
            col,
            lambda r: (
                f"rating changes within the sample (values from {info[r][0]:g} "
                f"to {info[r][1]:g}); a rating is for the whole window, so it must be "
                f"the same on every frame."
            ),
            "ratings that change within a sample",
        )


def _first_row_where(
    mask: np.ndarray, starts: np.ndarray, sizes: np.ndarray, groups: np.ndarray
) -> np.ndarray:
    """For each group index in ``groups``, the position (into the grouped arrays) of its
    first row where ``mask`` holds (the mask must hold somewhere in each group)."""
    pos = np.flatnonzero(mask)
    gid = np.repeat(np.arange(len(starts)), sizes)[pos]
    first = pd.Series(pos).groupby(gid).min()
    return first.reindex(groups).to_numpy(dtype=np.int64)


def _check_constant_text(vals: np.ndarray, codes: np.ndarray, col: str, rep: _Reporter) -> None:
    vcodes, _ = pd.factorize(pd.Series(vals, dtype=object))
    rows, sc, starts = _group(codes, np.ones(len(vals), bool))
    if len(rows) == 0:
        return
    v = vcodes[rows]
    sizes = np.diff(np.r_[starts, len(rows)])
    vmin = np.minimum.reduceat(v, starts)
    vmax = np.maximum.reduceat(v, starts)
    g = np.flatnonzero(vmin != vmax)
    if len(g):
        ref = np.repeat(v[starts], sizes)
        first = _first_row_where(v != ref, starts, sizes, g)
        rep.rows(
            rows[first],
            col,
            lambda r: (
                f"{col} changes within the sample (to {vals[r]!r}); a sample happens in one scene."
            ),
            f"{col} changing within a sample",
        )


def _check_one_participant(
    codes: np.ndarray, pids: np.ndarray, pempty: np.ndarray, rep: _Reporter
) -> None:
    named = pids.astype(object)  # a copy; None where empty
    named[pempty] = None
    pcodes, puniq = pd.factorize(named)
    rows, sc, starts = _group(codes, pcodes >= 0)
    if len(rows) == 0:
        return
    p = pcodes[rows]
    pmin = np.minimum.reduceat(p, starts)
    pmax = np.maximum.reduceat(p, starts)
    for g in np.flatnonzero(pmin != pmax).tolist():
        a = starts[g]
        b = starts[g + 1] if g + 1 < len(starts) else len(rows)
        who = [str(puniq[i]) for i in pd.unique(p[a:b])]
        r = int(rows[a:b][p[a:b] != p[a]][0])
        rep.problems.append(
            Problem(
                f"sample_id belongs to {len(who)} participants ({', '.join(who[:5])}); a sample "
                f"id must be unique in the bundle, so give each participant's windows their own "
                f"ids (e.g. '<participant>-<n>').",
                file=rep.file,
                sample_id=rep.sid(r),
                column="sample_id",
                row=r,
            )
        )


def _check_time(t: np.ndarray, codes: np.ndarray, window_s: float, rep: _Reporter) -> None:
    rows, sc, starts = _group(codes, np.isfinite(t))
    if len(rows) == 0:
        return
    st = t[rows]
    sizes = np.diff(np.r_[starts, len(rows)])
    same = sc[1:] == sc[:-1]
    dt = np.diff(st)
    dup = np.flatnonzero(same & (dt == 0)) + 1
    rep.rows(
        rows[dup],
        "t",
        lambda r: (
            f"duplicate t = {t[r]:g} s (the sample already has a frame at that "
            f"time); t must increase strictly within a sample."
        ),
        "duplicate t",
    )
    dec = np.flatnonzero(same & (dt < 0)) + 1
    prev = {int(rows[i]): float(st[i - 1]) for i in dec[:_MAX_LISTED].tolist()}
    rep.rows(
        rows[dec],
        "t",
        lambda r: (
            f"t decreases from {prev.get(r, float('nan')):g} s to {t[r]:g} s; the "
            f"frames of a sample must be in time order."
        ),
        "decreasing t",
    )

    single = np.flatnonzero(sizes == 1)
    rep.rows(
        rows[starts[single]],
        "t",
        lambda r: (
            f"the sample has a single frame; it needs frames covering "
            f"[0, {window_s:g}] s (window_s)."
        ),
        "single-frame samples",
    )

    # frame period = the sample's median positive time step
    pos = same & (dt > 0)
    period = np.full(len(starts), np.nan)
    if pos.any():
        med = pd.Series(dt[pos]).groupby(sc[1:][pos]).median()
        code_to_group = pd.Series(np.arange(len(starts)), index=sc[starts])
        period[code_to_group.loc[med.index].to_numpy()] = med.to_numpy()
    tmin = np.minimum.reduceat(st, starts)
    tmax = np.maximum.reduceat(st, starts)
    ok = (sizes > 1) & np.isfinite(period)
    tol = 1e-9 * max(1.0, window_s)
    early = np.flatnonzero(ok & (np.abs(tmin) > period + tol))
    info = {int(rows[starts[g]]): (tmin[g], period[g]) for g in early.tolist()}
    rep.rows(
        rows[starts[early]],
        "t",
        lambda r: (
            f"t starts at {info[r][0]:g} s; a window must start at 0 (within one "
            f"frame period, {info[r][1]:g} s). Subtract the window's start time."
        ),
        "windows not starting at 0",
    )
    short = np.flatnonzero(ok & (tmax < window_s - period - tol))
    info2 = {int(rows[starts[g]]): (tmax[g], period[g]) for g in short.tolist()}
    rep.rows(
        rows[starts[short]],
        "t",
        lambda r: (
            f"window too short: t reaches {info2[r][0]:g} s but window_s is "
            f"{window_s:g} s (allowed gap: one frame period, {info2[r][1]:g} s). "
            f"Drop the sample or fix window_s in dataset.yaml."
        ),
        "windows too short",
    )
