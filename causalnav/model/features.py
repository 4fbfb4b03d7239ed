"""The CBN variables of paper Tbl. 1, computed from trajectories (docs/method.md "Variables").

Each rated window is resampled onto a uniform grid ``t_k = k * window_s / K``, ``k = 0..K``
(default ``K = 8``, i.e. 1 Hz over 8 s) by linear interpolation of the raw poses (headings
unwrapped first). On that grid:

* ``theta_k = |wrap(atan2(goal_y - robot_y, goal_x - robot_x) - robot_theta)|`` in [0, pi],
  the robot's misalignment to the goal, radians;
* ``d_k = ||goal - robot||`` and ``h_k = ||human - robot||``, metres.

The variables are

=========================  ======================  ===========
``robot_rotation_change``  ``theta_k - theta_0``   time series, rad
``total_robot_rotation``   ``sum_k theta_k``       continuous, rad
``initial_robot_rotation`` ``theta_0``             continuous, rad
``robot_pos_change``       ``d_k - d_0``           time series, m
``human_pos_change``       ``h_k - h_0``           time series, m
``competence``             rating >= threshold     categorical 0/1 (NaN = unrated)
``intention``              rating >= threshold     categorical 0/1 (NaN = unrated)
=========================  ======================  ===========

Everything here is a pure function of arrays; :func:`compute_features` is the adapter from a
:class:`~causalnav.data.format.Bundle`, :func:`features_from_arrays` the one for a single
trajectory (e.g. a synthesized counterfactual). Both go through the same code.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from ..exceptions import ConfigError
from ..geometry import misalignment
from ..vocabulary import OUTCOMES

if TYPE_CHECKING:  # pragma: no cover
    from ..data.format import Bundle


__all__ = [
    "SERIES_VARIABLES",
    "CONTINUOUS_VARIABLES",
    "VARIABLES",
    "UNITS",
    "VariableUnit",
    "Features",
    "compute_features",
    "features_from_arrays",
    "features_of_trajectories",
    "resample",
    "grid_times",
]


SERIES_VARIABLES = ("robot_rotation_change", "robot_pos_change", "human_pos_change")
CONTINUOUS_VARIABLES = ("total_robot_rotation", "initial_robot_rotation")


#: All CBN variables, in the order of paper Tbl. 1.
VARIABLES = (
    "robot_rotation_change",
    "total_robot_rotation",
    "initial_robot_rotation",
    "robot_pos_change",
    "competence",
    "intention",
    "human_pos_change",
)


def selection(mask_or_indices, n: int, hint: str = "") -> np.ndarray:
    """Integer row indices from a boolean mask of shape (n,) or integer indices (the
    ``subset()`` argument of :class:`Features` and ``Timeline``)."""
    sel = np.asarray(mask_or_indices)
    if sel.dtype == bool:
        if sel.shape != (n,):
            raise ConfigError(f"boolean mask has shape {sel.shape}, expected ({n},)")
        return np.flatnonzero(sel)
    if sel.size == 0:
        return sel.astype(np.int64)
    if not np.issubdtype(sel.dtype, np.integer):
        raise ConfigError(
            f"subset() takes a boolean mask or integer indices, got dtype {sel.dtype}{hint}"
        )
    return sel


@dataclass(frozen=True)
class VariableUnit:
    """How a variable is measured and how it is shown to researchers.

    Attributes
    ----------
    unit : str
        Unit of the stored values ("rad", "m", or "" for outcomes).
    display_unit : str
        Unit shown in text and figures ("°", "m", "").
    display_scale : float
        Multiply a stored value by this to get the displayed value.
    quantity : str
        What the value measures, in words.
    """

    unit: str
    display_unit: str
    display_scale: float
    quantity: str

    def to_display(self, values):
        """Stored units -> display units (radians -> degrees; metres unchanged)."""
        return np.asarray(values, dtype=float) * self.display_scale


class _Units(dict):
    """The units of the Tbl. 1 variables; any other name is a rating (no unit)."""

    def __missing__(self, key: str) -> VariableUnit:
        return VariableUnit("", "", 1.0, str(key))


_DEG = float(180.0 / np.pi)
UNITS: Mapping[str, VariableUnit] = _Units(
    {
        "robot_rotation_change": VariableUnit("rad", "°", _DEG, "misalignment to goal"),
        "total_robot_rotation": VariableUnit("rad", "°", _DEG, "summed misalignment to goal"),
        "initial_robot_rotation": VariableUnit("rad", "°", _DEG, "initial misalignment to goal"),
        "robot_pos_change": VariableUnit("m", "m", 1.0, "distance to goal"),
        "human_pos_change": VariableUnit("m", "m", 1.0, "follower-robot distance"),
        "competence": VariableUnit("", "", 1.0, "perceived competence"),
        "intention": VariableUnit("", "", 1.0, "perceived intention clarity"),
    }
)


def _readonly(a, dtype) -> np.ndarray:
    """A read-only copy (never freezes the caller's array)."""
    a = np.array(a, dtype=dtype)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Features:
    """Tbl. 1 variables for ``n`` samples on a ``K + 1`` point grid.

    Arrays are read-only (results may be shared through caches).

    Attributes
    ----------
    sample_ids : ndarray of str, shape (n,)
    participant_ids : ndarray of str, shape (n,)
    times : ndarray of shape (K + 1,), seconds
        The grid ``k * window_s / K``.
    series : mapping of str to ndarray of shape (n, K + 1)
        :data:`SERIES_VARIABLES`; radians (rotation) or metres (distances). Column 0 is 0.
    scalars : mapping of str to ndarray of shape (n,)
        :data:`CONTINUOUS_VARIABLES`, radians.
    outcomes : mapping of str to ndarray of shape (n,), float
        :data:`OUTCOMES`: 1.0 high, 0.0 low, NaN unrated.
    window_s : float
        Window length, seconds.
    high_threshold : float
        Ratings ``>=`` this were coded 1.
    """

    sample_ids: np.ndarray
    participant_ids: np.ndarray
    times: np.ndarray
    series: Mapping[str, np.ndarray]
    scalars: Mapping[str, np.ndarray]
    outcomes: Mapping[str, np.ndarray]
    window_s: float = 8.0
    high_threshold: float = 4.0

    def __post_init__(self):
        n = len(self.sample_ids)
        ids = _readonly(self.sample_ids, object)
        pids = _readonly(self.participant_ids, object)
        times = _readonly(self.times, float)
        series = {k: _readonly(v, float) for k, v in self.series.items()}
        scalars = {k: _readonly(v, float) for k, v in self.scalars.items()}
        outcomes = {k: _readonly(v, float) for k, v in self.outcomes.items()}
        if len(pids) != n:
            raise ConfigError(
                f"participant_ids has {len(pids)} entries, sample_ids {n}; "
                "give one participant per sample"
            )
        for name, arr, shape in [(k, v, (n, len(times))) for k, v in series.items()] + [
            (k, v, (n,)) for k, v in {**scalars, **outcomes}.items()
        ]:
            if arr.shape != shape:
                raise ConfigError(
                    f"feature {name!r} has shape {arr.shape}, expected {shape} "
                    "(n samples x grid points)"
                )
        object.__setattr__(self, "sample_ids", ids)
        object.__setattr__(self, "participant_ids", pids)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "series", series)
        object.__setattr__(self, "scalars", scalars)
        object.__setattr__(self, "outcomes", outcomes)
        object.__setattr__(self, "window_s", float(self.window_s))

    def __len__(self) -> int:
        return len(self.sample_ids)

    def __repr__(self) -> str:
        return (
            f"Features(n={len(self)}, K={self.n_steps}, window_s={self.window_s}, "
            f"variables={list(self.variables)})"
        )

    @property
    def n_steps(self) -> int:
        """K, the number of grid intervals (the grid has K + 1 points)."""
        return len(self.times) - 1

    @property
    def variables(self) -> tuple[str, ...]:
        """The variables present, in Tbl. 1 order."""
        have = {*self.series, *self.scalars, *self.outcomes}
        return tuple(v for v in VARIABLES if v in have) + tuple(sorted(have.difference(VARIABLES)))

    def values(self, variable: str) -> np.ndarray:
        """The array of one variable: shape (n, K + 1) for series, (n,) otherwise."""
        for group in (self.series, self.scalars, self.outcomes):
            if variable in group:
                return group[variable]
        raise ConfigError(
            f"unknown variable {variable!r}; expected one of {', '.join(self.variables)}"
        )

    @cached_property
    def _index(self) -> dict[str, int]:
        return {s: i for i, s in enumerate(self.sample_ids)}

    def index_of(self, sample_id: str) -> int:
        """Row of ``sample_id``.

        Raises
        ------
        ConfigError
            If the sample is not in these features.
        """
        try:
            return self._index[str(sample_id)]
        except KeyError:
            examples = ", ".join(map(str, self.sample_ids[:3]))
            raise ConfigError(
                f"sample {sample_id!r} is not among these {len(self)} samples "
                f"(e.g. {examples}); pick a sample_id from the bundle"
            ) from None

    def subset(self, mask_or_indices) -> Features:
        """A new :class:`Features` with the selected rows, in the given order.

        Parameters
        ----------
        mask_or_indices : array of bool of shape (n,), or array of int
            Boolean mask or integer row indices.
        """
        sel = selection(
            mask_or_indices, len(self), hint="; use features.index_of(sample_id) for ids"
        )
        return Features(
            sample_ids=self.sample_ids[sel],
            participant_ids=self.participant_ids[sel],
            times=self.times,
            series={k: v[sel] for k, v in self.series.items()},
            scalars={k: v[sel] for k, v in self.scalars.items()},
            outcomes={k: v[sel] for k, v in self.outcomes.items()},
            window_s=self.window_s,
            high_threshold=self.high_threshold,
        )

    def to_frame(self) -> pd.DataFrame:
        """Flatten to one row per sample (e.g. for a Random-Forest baseline).

        Returns
        -------
        DataFrame indexed by ``sample_id`` with column ``participant_id``, series columns
        ``<variable>_<k>`` for ``k = 0..K`` (value at ``times[k]``), scalar columns and
        outcome columns (float, NaN = unrated).
        """
        cols: dict[str, np.ndarray] = {"participant_id": self.participant_ids}
        for name in self.variables:
            if name in self.series:
                for k in range(self.n_steps + 1):
                    cols[f"{name}_{k}"] = self.series[name][:, k]
            elif name in self.scalars:
                cols[name] = self.scalars[name]
        for name in self.outcomes:
            cols[name] = self.outcomes[name]
        return pd.DataFrame(cols, index=pd.Index(self.sample_ids, name="sample_id"))


def grid_times(window_s: float, n_steps: int = 8) -> np.ndarray:
    """The resampling grid ``t_k = k * window_s / K``, ``k = 0..K``; shape (K + 1,), seconds."""
    if int(n_steps) != n_steps or n_steps < 1:
        raise ConfigError(
            f"n_steps must be a positive integer, got {n_steps!r}; e.g. 8 (1 Hz over 8 s)"
        )
    return np.arange(int(n_steps) + 1) * (float(window_s) / int(n_steps))


def unwrap_segments(theta: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """``np.unwrap`` applied within each segment of a long array (segments never mix).

    Works in whole turns so that a segment without a jump is returned bit for bit.
    """
    d = np.diff(theta, prepend=theta[:1])
    turns = np.where(np.abs(d) > np.pi, np.floor((d + np.pi) / (2.0 * np.pi)), 0.0)
    turns[starts] = 0.0
    c = np.cumsum(turns)  # integer-valued, exact
    lengths = np.diff(np.append(starts, len(theta)))
    return theta - 2.0 * np.pi * (c - np.repeat(c[starts], lengths))


def _unwrap_columns(theta: np.ndarray) -> np.ndarray:
    """:func:`unwrap_segments` of one segment applied to every column of ``theta`` (m, n).

    The same elementwise operations, so each column equals the 1-D result bit for bit.
    """
    d = np.diff(theta, axis=0, prepend=theta[:1])
    turns = np.where(np.abs(d) > np.pi, np.floor((d + np.pi) / (2.0 * np.pi)), 0.0)
    turns[0] = 0.0
    c = np.cumsum(turns, axis=0)  # integer-valued, exact
    return theta - 2.0 * np.pi * (c - c[:1])


def resample_segments(
    t: np.ndarray, values: np.ndarray, starts: np.ndarray, grid: np.ndarray
) -> np.ndarray:
    """Linear interpolation of many samples stored back to back.

    Parameters
    ----------
    t : ndarray of shape (N,), seconds; strictly increasing within each segment
    values : ndarray of shape (N, C)
    starts : ndarray of shape (n,), int; first row of each segment (ascending, starts[0] = 0)
    grid : ndarray of shape (G,), seconds

    Returns
    -------
    ndarray of shape (n, G, C)
        Like ``np.interp`` per segment and column: outside a segment's time range the end
        values are held (never extrapolated).
    """
    n, N = len(starts), len(t)
    ends = np.append(starts[1:], N)
    # A globally increasing key lets one searchsorted serve every segment.
    # Segment i occupies keys [offset_i, offset_i + its duration]; clipping below makes
    # grid points outside a segment's range safe wherever searchsorted puts them.
    t0 = t[starts]
    rel = t - np.repeat(t0, ends - starts)
    offset = np.arange(n, dtype=float) * (float(np.max(rel)) + 1.0)
    key = rel + np.repeat(offset, ends - starts)
    gkey = (grid[None, :] - t0[:, None]) + offset[:, None]  # (n, G)
    idx = np.searchsorted(key, gkey.ravel(), side="right").reshape(n, -1) - 1
    lo = starts[:, None]
    hi = np.maximum(starts, ends - 2)[:, None]
    j0 = np.clip(idx, lo, hi)
    j1 = np.minimum(j0 + 1, (ends - 1)[:, None])
    dt = t[j1] - t[j0]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(dt > 0, (grid[None, :] - t[j0]) / dt, 0.0)
    frac = np.clip(frac, 0.0, 1.0)[..., None]
    return values[j0] + frac * (values[j1] - values[j0])


def resample(t, values, grid, angular: bool = False) -> np.ndarray:
    """Linearly interpolate one or many series onto ``grid``.

    Parameters
    ----------
    t : array_like of shape (m,) or (n, m), seconds, strictly increasing along the last axis
    values : array_like, same shape as ``t``
        Radians when ``angular``.
    grid : array_like of shape (G,), seconds
    angular : bool
        Unwrap ``values`` (``np.unwrap``) before interpolating, so a heading crossing ±pi
        is interpolated through ±pi and not through 0. The result stays unwrapped.

    Returns
    -------
    ndarray of shape (G,) or (n, G)
        Outside the time range of a series its end values are held (as ``np.interp``).
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(values, dtype=float)
    grid = np.asarray(grid, dtype=float)
    if t.shape != v.shape or t.ndim not in (1, 2) or t.shape[-1] < 1:
        raise ConfigError(
            f"t and values must have the same shape (m,) or (n, m), got {t.shape} and {v.shape}"
        )
    one = t.ndim == 1
    t2, v2 = np.atleast_2d(t), np.atleast_2d(v)
    n, m = t2.shape
    starts = np.arange(n) * m
    tf, vf = t2.ravel(), v2.ravel()
    if angular:
        vf = unwrap_segments(vf, starts)
    out = resample_segments(tf, vf[:, None], starts, grid)[..., 0]
    return out[0] if one else out


# --- Tbl. 1 from poses -----------------------------------------------------------------

#: Pose columns resampled onto the grid (robot_theta is unwrapped first).
_POSE_COLUMNS = ("robot_x", "robot_y", "robot_theta", "goal_x", "goal_y", "human_x", "human_y")


def _variables_from_grid(p: np.ndarray) -> tuple[dict, dict]:
    """Tbl. 1 series and scalars from poses on the grid, ``p`` of shape (n, K + 1, 7)."""
    rx, ry, rth, gx, gy, hx, hy = np.moveaxis(p, -1, 0)
    theta = misalignment(rx, ry, rth, gx, gy)
    d = np.hypot(gx - rx, gy - ry)
    h = np.hypot(hx - rx, hy - ry)
    series = {
        "robot_rotation_change": theta - theta[:, :1],
        "robot_pos_change": d - d[:, :1],
        "human_pos_change": h - h[:, :1],
    }
    scalars = {
        "total_robot_rotation": theta.sum(axis=1),
        "initial_robot_rotation": theta[:, 0].copy(),
    }
    return series, scalars


def _binary_outcome(rating: np.ndarray, high_threshold: float) -> np.ndarray:
    rating = np.asarray(rating, dtype=float)
    return np.where(np.isnan(rating), np.nan, (rating >= high_threshold).astype(float))


def _features_from_long(
    t,
    poses,
    starts,
    *,
    sample_ids,
    participant_ids,
    ratings,
    window_s,
    high_threshold,
    n_steps,
    thresholds=None,
) -> Features:
    grid = grid_times(window_s, n_steps)
    poses = np.array(poses, dtype=float)  # (N, 7), copied: theta is unwrapped in place
    poses[:, 2] = unwrap_segments(poses[:, 2], starts)
    on_grid = resample_segments(np.asarray(t, float), poses, starts, grid)
    series, scalars = _variables_from_grid(on_grid)
    thresholds = thresholds or {}
    outcomes = {
        k: _binary_outcome(v, thresholds.get(k, high_threshold)) for k, v in ratings.items()
    }
    return Features(
        sample_ids=sample_ids,
        participant_ids=participant_ids,
        times=grid,
        series=series,
        scalars=scalars,
        outcomes=outcomes,
        window_s=window_s,
        high_threshold=high_threshold,
    )


def compute_features(
    bundle: Bundle, n_steps: int = 8, outcomes: Sequence[str] | None = None
) -> Features:
    """Tbl. 1 variables of every sample in a bundle.

    Parameters
    ----------
    bundle : Bundle
        Validated; ``episodes`` sorted by sample then ``t``.
    n_steps : int
        K; the grid has K + 1 points ``k * window_s / K`` (default 8 = 1 Hz over 8 s).
    outcomes : sequence of str, optional
        The ratings to code (default :data:`~causalnav.vocabulary.OUTCOMES`); each must be
        one the bundle declares (``Bundle.declared_ratings``).

    Returns
    -------
    Features
        One row per sample, in the bundle's sample order. Outcomes are 1 where the rating
        is ``>=`` its declared high threshold (``bundle.meta.high_threshold`` for the
        defaults), 0 below, NaN where unrated or when the bundle has no rating column.

    Raises
    ------
    ConfigError
        An outcome the bundle does not declare (named).

    Examples
    --------
    >>> from causalnav import load_bundle
    >>> f = compute_features(load_bundle("assets/robot_following_sim"))
    >>> len(f), f.series["robot_pos_change"].shape   # 3,000 samples, K + 1 = 9 grid points
    (3000, (3000, 9))
    >>> sorted(f.scalars)
    ['initial_robot_rotation', 'total_robot_rotation']
    """
    outcomes = OUTCOMES if outcomes is None else tuple(outcomes)
    meta = bundle.meta
    declared = (
        {r.name: r for r in meta.declared_ratings(tuple(bundle.episodes.columns))}
        if hasattr(meta, "declared_ratings")
        else {}
    )
    unknown = [o for o in outcomes if o not in declared and o not in OUTCOMES]
    if unknown:
        raise ConfigError(
            f"outcome(s) {', '.join(repr(u) for u in unknown)} not declared by bundle "
            f"{bundle.meta.name!r}; it declares {', '.join(declared) or 'no ratings'}. "
            "Add the rating to dataset.yaml's 'ratings:' list (docs/bundle-format.md) or "
            "pick a declared one.",
            params=("outcomes",),
        )
    thresholds = {o: float(declared[o].high_threshold) for o in outcomes if o in declared}
    ep = bundle.episodes
    codes, _ = pd.factorize(ep["sample_id"], sort=False)
    if len(codes) and np.any(np.diff(codes) < 0):
        # Bundles are sorted by sample; keep working (stable, t order kept) if one is not.
        order = np.argsort(codes, kind="stable")
        ep, codes = ep.iloc[order], codes[order]
    starts = (
        np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]]) if len(codes) else np.zeros(0, int)
    )
    if len(starts) == 0:
        return _empty_features(bundle.meta.window_s, bundle.meta.high_threshold, n_steps, outcomes)
    first = ep.iloc[starts]
    ratings = {
        k: (first[k].to_numpy(dtype=float) if k in ep.columns else np.full(len(starts), np.nan))
        for k in outcomes
    }
    return _features_from_long(
        ep["t"].to_numpy(dtype=float),
        ep[list(_POSE_COLUMNS)].to_numpy(dtype=float),
        starts,
        sample_ids=first["sample_id"].astype(str).to_numpy(dtype=object),
        participant_ids=first["participant_id"].astype(str).to_numpy(dtype=object),
        ratings=ratings,
        window_s=float(bundle.meta.window_s),
        high_threshold=float(bundle.meta.high_threshold),
        n_steps=n_steps,
        thresholds=thresholds,
    )


def _empty_features(window_s, high_threshold, n_steps, outcomes=OUTCOMES) -> Features:
    grid = grid_times(window_s, n_steps)
    e = np.zeros(0)
    return Features(
        np.zeros(0, object),
        np.zeros(0, object),
        grid,
        {k: np.zeros((0, len(grid))) for k in SERIES_VARIABLES},
        {k: e for k in CONTINUOUS_VARIABLES},
        {k: e for k in outcomes},
        window_s,
        high_threshold,
    )


def features_from_arrays(
    t,
    robot_x,
    robot_y,
    robot_theta,
    goal_x,
    goal_y,
    human_x,
    human_y,
    *,
    window_s: float = 8.0,
    n_steps: int = 8,
    sample_id: str = "trajectory",
    participant_id: str = "",
    competence: float = np.nan,
    intention: float = np.nan,
    surprise: float | None = None,
    high_threshold: float = 4.0,
    ratings: Mapping[str, float] | None = None,
    thresholds: Mapping[str, float] | None = None,
) -> Features:
    """Tbl. 1 variables of ONE trajectory given as arrays (same code as :func:`compute_features`).

    Parameters
    ----------
    t : array_like of shape (m,), seconds since the window start, strictly increasing
    robot_x, robot_y : array_like of shape (m,), metres
    robot_theta : array_like of shape (m,), radians (any winding)
    goal_x, goal_y, human_x, human_y : array_like of shape (m,) or scalars, metres
    window_s : float
        Window length, seconds.
    n_steps : int
        K.
    sample_id, participant_id : str
    competence, intention : float
        Likert ratings (NaN = unrated), coded with ``high_threshold``.
    surprise : float, optional
        A third rating, coded the same way (left out when None).
    ratings : mapping of str to float, optional
        Further ratings by name (a bundle's declared ones).
    thresholds : mapping of str to float, optional
        A rating's own high threshold (default ``high_threshold``).

    Returns
    -------
    Features
        With a single row.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) < 1:
        raise ConfigError(f"t must be a 1-D array of frame times, got shape {t.shape}")
    m = len(t)
    cols = []
    for name, arr in zip(
        _POSE_COLUMNS, (robot_x, robot_y, robot_theta, goal_x, goal_y, human_x, human_y)
    ):
        a = np.asarray(arr, dtype=float)
        if a.ndim == 0:
            a = np.full(m, float(a))
        if a.shape != (m,):
            raise ConfigError(f"{name} has shape {a.shape}, expected ({m},) like t")
        cols.append(a)
    if m > 1 and np.any(np.diff(t) <= 0):
        raise ConfigError("t must be strictly increasing; sort the frames and drop duplicates")
    return _features_from_long(
        t,
        np.column_stack(cols),
        np.array([0]),
        sample_ids=np.array([str(sample_id)], dtype=object),
        participant_ids=np.array([str(participant_id)], dtype=object),
        ratings={
            k: np.array([v], float)
            for k, v in {
                "competence": competence,
                "intention": intention,
                **({} if surprise is None else {"surprise": surprise}),
                **dict(ratings or {}),
            }.items()
        },
        window_s=float(window_s),
        high_threshold=float(high_threshold),
        n_steps=n_steps,
        thresholds=thresholds,
    )


def features_of_trajectories(
    t,
    poses,
    *,
    window_s: float = 8.0,
    n_steps: int = 8,
    sample_ids: Sequence[str] | None = None,
    participant_id: str = "",
    high_threshold: float = 4.0,
) -> Features:
    """Tbl. 1 variables of many trajectories that share one time axis (unrated).

    Built for candidate behaviours of one sample (every one has the sample's frame times).
    Each trajectory gets exactly the numbers :func:`features_from_arrays` gives it alone:
    the trajectories are laid side by side as columns of one segment, so the interpolation
    indices and weights are the single-trajectory ones and every later step is elementwise
    or a reduction along a trajectory's own row.

    Parameters
    ----------
    t : array_like of shape (m,), seconds, strictly increasing
    poses : array_like of shape (n, m, 7)
        Per trajectory and frame: robot_x, robot_y (m), robot_theta (rad, any winding),
        goal_x, goal_y, human_x, human_y (m).
    window_s, n_steps, high_threshold
        As for :func:`features_from_arrays`.
    sample_ids : sequence of str, optional
        Default ``"trajectory_0" ...``.
    participant_id : str

    Returns
    -------
    Features
        One row per trajectory, outcomes NaN.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 8.0, 41)
    >>> one = np.stack([t * 0.1, 0 * t, 0 * t, 5 + 0 * t, 0 * t, -1 + 0 * t, 0 * t], axis=1)
    >>> f = features_of_trajectories(t, np.stack([one, one]))
    >>> len(f), round(float(f.series["robot_pos_change"][1, -1]), 2)
    (2, -0.8)
    """
    t = np.asarray(t, dtype=float)
    poses = np.array(poses, dtype=float)  # copied: headings are unwrapped in place
    if poses.ndim != 3 or poses.shape[1:] != (len(t), len(_POSE_COLUMNS)):
        raise ConfigError(
            f"poses has shape {poses.shape}: expected (n, {len(t)}, "
            f"{len(_POSE_COLUMNS)}), one row per trajectory and frame of t"
        )
    n = poses.shape[0]
    ids = (
        np.array([f"trajectory_{i}" for i in range(n)], dtype=object)
        if sample_ids is None
        else np.array([str(s) for s in sample_ids], dtype=object)
    )
    grid = grid_times(window_s, n_steps)
    # frames x (trajectory, column): one segment, so the single-trajectory interpolation
    columns = np.ascontiguousarray(np.moveaxis(poses, 0, 1)).reshape(len(t), -1)
    columns[:, 2 :: len(_POSE_COLUMNS)] = _unwrap_columns(columns[:, 2 :: len(_POSE_COLUMNS)])
    on_grid = resample_segments(t, columns, np.array([0]), grid)[0]  # (G, n * 7)
    on_grid = np.ascontiguousarray(
        on_grid.reshape(len(grid), n, len(_POSE_COLUMNS)).transpose(1, 0, 2)
    )
    series, scalars = _variables_from_grid(on_grid)
    nan = np.full(n, np.nan)
    return Features(
        sample_ids=ids,
        participant_ids=np.array([str(participant_id)] * n, dtype=object),
        times=grid,
        series=series,
        scalars=scalars,
        outcomes={k: nan for k in OUTCOMES},
        window_s=float(window_s),
        high_threshold=float(high_threshold),
    )
