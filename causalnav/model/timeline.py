"""Predictions over a whole recording: sliding windows, not only the rated ones.

A *run* is one continuous recording of poses: a DataFrame with the columns
:data:`RUN_COLUMNS` (``t`` in seconds, strictly increasing, at any rate; positions in metres,
headings in radians). :func:`predict_timeline` cuts windows ``[s, s + window_s]`` every
``step`` seconds from the run's first frame, resamples each onto the frame grid a bundle
window has (``rate`` Hz, default 5 Hz as in SEAN TOGETHER: ``u_i = i * window_s / n`` with
``n = round(window_s * rate)``), and predicts each window with the model exactly as
``model.predict(bundle)`` predicts a bundle sample: the same Tbl. 1 code
(:mod:`causalnav.model.features`) and the same discretizer and CBN.

Resampling rule (docs/timeline.md):

* robot and human positions: linear interpolation between the two frames around each time;
* headings (``robot_theta``, ``human_theta``): unwrapped over the whole run, interpolated
  linearly, then wrapped to [-pi, pi), so a turn through ±pi is not read as a spin through 0;
* the goal (``goal_x``, ``goal_y``): the last goal at or before each time (held, never
  interpolated: halfway between two goals is no goal);
* ``agent_<k>_*`` columns are ignored (the CBN does not use pedestrians).

A :class:`~causalnav.data.format.Bundle` is accepted too: each sample is a run of its own.
A sample as long as the window (the bundle rule: it covers ``[0, window_s]`` within one
frame period) gives one window, which *is* that sample (:attr:`Timeline.sample_ids`); a
longer sample gets sliding windows (named ``<sample_id>_w0001`` ...; the first keeps the
sample id when the bundle's window is the model's).

:func:`cut_windows` writes the same windows as a bundle, so any window can be explained,
rendered or saved like a rated one, and ``model.predict(cut_windows(...))`` equals the
timeline's numbers (tests/test_timeline.py).

Examples
--------
Window by window on a live stream of poses: keep the last ``window_s`` seconds in a deque
and predict the window that ends at the newest pose with :func:`predict_latest`.

>>> from collections import deque
>>> import numpy as np
>>> from causalnav import load_model
>>> model = load_model("assets/robot_following_sim.model.json")
>>> recent = deque()
>>> def on_pose(pose):                      # pose: one tuple in RUN_COLUMNS order
...     recent.append(pose)
...     while len(recent) > 2 and recent[-1][0] - recent[1][0] >= 8.0:
...         recent.popleft()                # keep just over the last 8 s
...     if recent[-1][0] - recent[0][0] < 8.0:
...         return None                     # not 8 s of poses yet
...     return predict_latest(model, pd.DataFrame(list(recent), columns=RUN_COLUMNS))
>>> for i in range(500):                    # 10 s of a robot driving to a goal at 50 Hz
...     t = i / 50
...     latest = on_pose((t, 0.3 * t, 0.0, 0.0, 5.0, 0.0, 0.3 * t - 1.5, 0.0, 0.0))
>>> round(float(latest.t_start[0]), 6), round(float(latest.t_end[0]), 6)
(1.98, 9.98)
>>> bool(0.0 <= latest.p_competence[0] <= 1.0), len(latest)
(True, 1)
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .._validation import check_interval
from ..exceptions import ConfigError
from ..geometry import wrap_angle
from ..vocabulary import OUTCOMES
from .features import _POSE_COLUMNS, _features_from_long, unwrap_segments

__all__ = [
    "RUN_COLUMNS",
    "TIMELINE_COLUMNS",
    "Timeline",
    "predict_timeline",
    "predict_latest",
    "cut_windows",
    "timeline_of_stretches",
]

#: Columns of a run table: time, then the poses of a bundle frame (docs/bundle-format.md).
RUN_COLUMNS = (
    "t",
    "robot_x",
    "robot_y",
    "robot_theta",
    "goal_x",
    "goal_y",
    "human_x",
    "human_y",
    "human_theta",
)
#: Columns of :meth:`Timeline.to_frame` (the ``predict --timeline`` CSV).
TIMELINE_COLUMNS = (
    "run",
    "window",
    "t_start",
    "t_end",
    "p_competence",
    "p_intention",
    "competence_pred",
    "intention_pred",
)

_VALUES = RUN_COLUMNS[1:]
_ANGLES = tuple(i for i, c in enumerate(_VALUES) if c.endswith("_theta"))
_HELD = tuple(i for i, c in enumerate(_VALUES) if c.startswith("goal_"))
_TO_FEATURES = [_VALUES.index(c) for c in _POSE_COLUMNS]
_TOL = 1e-9
_PER_WINDOW = (
    "run_ids",
    "window_ids",
    "participant_ids",
    "sample_ids",
    "t_start",
    "t_end",
    "p_competence",
    "p_intention",
    "competence_pred",
    "intention_pred",
    "frames",
)


def _readonly(a, dtype=float) -> np.ndarray:
    a = np.array(a, dtype=dtype)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Timeline:
    """Predictions for sliding windows over one or more runs (arrays are read-only).

    Attributes
    ----------
    run_ids : ndarray of str, shape (W,)
        The run each window was cut from (a bundle's sample id, or the ``run_id`` given).
    window_ids : ndarray of str, shape (W,)
        Unique window names; the ``sample_id`` of the window in :meth:`window_frames` and
        :func:`cut_windows`.
    participant_ids : ndarray of str, shape (W,)
    sample_ids : ndarray of str, shape (W,)
        The bundle sample the window is, for a bundle given as input: the first window of
        each sample when the bundle's ``window_s`` is the timeline's (the window the
        bundle's own features read; open it on the Explain page). ``""`` otherwise.
    t_start, t_end : ndarray of shape (W,), seconds
        Window bounds on the run's own clock (its ``t`` column).
    p_competence, p_intention : ndarray of shape (W,)
        P(outcome = 1 | the window's variables), as ``CausalModel.predict``.
    competence_pred, intention_pred : ndarray of int, shape (W,)
        1 when the probability is ``>= 0.5``.
    frame_times : ndarray of shape (n + 1,), seconds
        The frame grid of every window, ``0 .. window_s`` at ``rate`` Hz.
    frames : ndarray of shape (W, n + 1, 8)
        Each window's poses on that grid, columns ``RUN_COLUMNS[1:]``.
    window_s, step, rate : float
        Window length (s), distance between window starts (s) and frame rate (Hz).
    """

    run_ids: np.ndarray
    window_ids: np.ndarray
    participant_ids: np.ndarray
    sample_ids: np.ndarray
    t_start: np.ndarray
    t_end: np.ndarray
    p_competence: np.ndarray
    p_intention: np.ndarray
    competence_pred: np.ndarray
    intention_pred: np.ndarray
    frame_times: np.ndarray
    frames: np.ndarray
    window_s: float
    step: float
    rate: float

    def __post_init__(self):
        for name in ("run_ids", "window_ids", "participant_ids", "sample_ids"):
            object.__setattr__(self, name, _readonly(getattr(self, name), object))
        for name in ("t_start", "t_end", "p_competence", "p_intention", "frame_times", "frames"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))
        for name in ("competence_pred", "intention_pred"):
            object.__setattr__(self, name, _readonly(getattr(self, name), np.int64))

    def __len__(self) -> int:
        return len(self.window_ids)

    def __repr__(self) -> str:
        return (
            f"Timeline(windows={len(self)}, runs={len(set(self.run_ids))}, "
            f"window_s={self.window_s:g}, step={self.step:g}, rate={self.rate:g})"
        )

    def probability(self, target: str) -> np.ndarray:
        """``p_competence`` or ``p_intention``."""
        if target not in OUTCOMES:
            raise ConfigError(
                f"target={target!r}: expected one of {', '.join(OUTCOMES)}", params=("target",)
            )
        return getattr(self, f"p_{target}")

    def to_frame(self) -> pd.DataFrame:
        """One row per window, columns :data:`TIMELINE_COLUMNS` (``window`` = window id)."""
        return pd.DataFrame(
            {
                "run": self.run_ids.astype(str),
                "window": self.window_ids.astype(str),
                "t_start": self.t_start,
                "t_end": self.t_end,
                "p_competence": self.p_competence,
                "p_intention": self.p_intention,
                "competence_pred": self.competence_pred,
                "intention_pred": self.intention_pred,
            },
            columns=list(TIMELINE_COLUMNS),
        )

    def window_frames(self, k: int) -> pd.DataFrame:
        """Window ``k`` as a bundle episodes table: one sample, ``t`` from 0 to ``window_s``.

        Its ``sample_id`` is ``window_ids[k]``; no ratings. ``bundle_from_frames`` (or
        :func:`cut_windows`) turns it into a bundle that explains, renders and predicts
        like any other.
        """
        if isinstance(k, bool) or not (
            isinstance(k, (int, np.integer)) and -len(self) <= k < len(self)
        ):
            raise ConfigError(
                f"window k={k!r}: expected an int in 0..{len(self) - 1} "
                f"(this timeline has {len(self)} windows)",
                params=("k",),
            )
        return _frames_table(self, [int(k) % len(self)])

    def window_bundle(self, k: int, *, name: str | None = None):
        """Window ``k`` as a validated one-sample :class:`~causalnav.data.format.Bundle`
        (unrated; its sample id is ``window_ids[k]``), to explain or render it."""
        from ..data.bundle import bundle_from_frames

        frames = self.window_frames(k)
        sid = str(frames["sample_id"].iloc[0])
        return bundle_from_frames(
            {"name": name or sid, "window_s": self.window_s},
            frames,
            source=f"timeline window {sid}",
        )

    def subset(self, mask_or_indices) -> Timeline:
        """The windows selected by a boolean mask or integer indices, in that order."""
        from .features import selection

        sel = selection(mask_or_indices, len(self))
        per_window = {f: getattr(self, f)[sel] for f in _PER_WINDOW}
        return dataclasses.replace(self, **per_window)

    def episodes(self) -> pd.DataFrame:
        """Every window as one bundle episodes table (samples in timeline order)."""
        return _frames_table(self, range(len(self)))


def _frames_table(tl: Timeline, rows) -> pd.DataFrame:
    rows = list(rows)
    m = len(tl.frame_times)
    cols = {
        "participant_id": np.repeat(tl.participant_ids[rows], m).astype(str),
        "sample_id": np.repeat(tl.window_ids[rows], m).astype(str),
        "t": np.tile(tl.frame_times, len(rows)),
    }
    block = tl.frames[rows].reshape(-1, len(_VALUES))
    for i, c in enumerate(_VALUES):
        cols[c] = block[:, i]
    return pd.DataFrame(cols)


# --- input --------------------------------------------------------------------------------


def _run_arrays(run: pd.DataFrame, label: str) -> tuple[np.ndarray, np.ndarray]:
    """``(t of shape (N,), values of shape (N, 8))`` of a checked run table."""
    if not isinstance(run, pd.DataFrame):
        raise ConfigError(
            f"run is a {type(run).__name__}; expected a pandas DataFrame with "
            f"columns {', '.join(RUN_COLUMNS)}, or a Bundle"
        )
    missing = [c for c in RUN_COLUMNS if c not in run.columns]
    if missing:
        raise ConfigError(
            f"{label} lacks column(s) {', '.join(missing)}; a run needs "
            f"{', '.join(RUN_COLUMNS)} (seconds, metres, radians)"
        )
    try:
        data = run[list(RUN_COLUMNS)].to_numpy(dtype=float)
    except (TypeError, ValueError):
        bad = [c for c in RUN_COLUMNS if not pd.api.types.is_numeric_dtype(run[c])]
        raise ConfigError(
            f"{label}: column(s) {', '.join(bad)} are not numeric; expected "
            "numbers (seconds, metres, radians)"
        ) from None
    if len(data) < 2:
        raise ConfigError(f"{label} has {len(data)} frame(s); a run needs at least 2")
    finite = np.isfinite(data)
    if not finite.all():
        row, col = np.argwhere(~finite)[0]
        raise ConfigError(
            f"{label}: {int((~finite).any(axis=1).sum())} frame(s) have "
            f"missing or infinite values (first: row {row}, column "
            f"{RUN_COLUMNS[col]}); drop or fill those frames"
        )
    t = data[:, 0]
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        r = int(back[0]) + 1
        raise ConfigError(
            f"{label}: t is not strictly increasing ({back.size} step(s) of "
            f"zero or less; first at row {r}: {t[r - 1]:g} s then {t[r]:g} s); "
            "sort the frames by t and drop duplicates"
        )
    return t, data[:, 1:]


def _check_settings(model, step, window_s, rate) -> tuple[float, float, float]:
    if window_s is None:
        window_s = float(model.discretizer_.window_s_) if hasattr(model, "discretizer_") else 8.0
    window_s = check_interval(
        "window_s", window_s, 0, None, hint="the window length in seconds, e.g. 8.0"
    )
    step = check_interval("step", step, 0, None, hint="seconds between window starts, e.g. 1.0")
    trained = getattr(getattr(model, "discretizer_", None), "window_s_", None)
    if trained is not None and abs(window_s - float(trained)) > _TOL * max(1.0, window_s):
        warnings.warn(
            f"window_s={window_s:g} s differs from the {float(trained):g}-s windows "
            "the model was trained on: its intervals describe "
            f"{float(trained):g}-s behaviour, so these predictions extrapolate",
            UserWarning,
            stacklevel=3,
        )
    rate = check_interval(
        "rate", rate, 0, None, hint="frames per second of a window, e.g. 5.0 as in a bundle"
    )
    if round(window_s * rate) < 1:
        raise ConfigError(
            f"rate={rate:g} Hz gives no frame interval in window_s={window_s:g} "
            "s; expected window_s * rate >= 1",
            params=("rate",),
        )
    return step, window_s, rate


# --- cutting ------------------------------------------------------------------------------


def _frames_before(codes, t, q_codes, q_t) -> np.ndarray:
    """For each query, the index of the last frame of its run at or before its time (-1
    if none; then the run's first frame is meant). Frames are sorted by (code, t); one
    lexicographic sort serves every run, exactly (no offsets added to times)."""
    n = len(t)
    order = np.lexsort(
        (np.r_[np.zeros(n), np.ones(len(q_t))], np.r_[t, q_t], np.r_[codes, q_codes])
    )
    is_frame = order < n
    frames_so_far = np.cumsum(is_frame)
    out = np.empty(len(q_t), dtype=np.int64)
    out[order[~is_frame] - n] = frames_so_far[~is_frame] - 1
    return out


def _interpolate(t, values, seg_starts, q_codes, q_t) -> np.ndarray:
    """The runs' values at query times (run ``q_codes``), shape (Q, 8), by the module's rule.

    Positions linear, headings unwrapped-linear-wrapped, goal held; outside a run its end
    frames are held (as ``np.interp``).
    """
    seg_ends = np.r_[seg_starts[1:], len(t)]
    codes = np.repeat(np.arange(len(seg_starts)), seg_ends - seg_starts)
    before = _frames_before(codes, t, q_codes, q_t)
    lo, hi = seg_starts[q_codes], seg_ends[q_codes]
    j0 = np.clip(before, lo, hi - 2)
    frac = np.clip((q_t - t[j0]) / (t[j0 + 1] - t[j0]), 0.0, 1.0)[:, None]
    v = np.array(values)
    for i in _ANGLES:
        v[:, i] = unwrap_segments(v[:, i], seg_starts)
    out = v[j0] + frac * (v[j0 + 1] - v[j0])
    held = np.clip(before, lo, hi - 1)
    for i in _HELD:
        out[:, i] = v[held, i]
    for i in _ANGLES:
        out[:, i] = wrap_angle(out[:, i])
    return out


def _window_counts(spans: np.ndarray, window_s: float, step: float) -> np.ndarray:
    """Windows ``[t0 + j * step, ... + window_s]`` that fit in runs of these spans (>= 1)."""
    room = np.maximum(spans - window_s, 0.0)
    return np.floor(room / step + _TOL).astype(np.int64) + 1


def _check_span(t: np.ndarray, window_s: float, label: str) -> None:
    span = float(t[-1] - t[0])
    if span < window_s - _TOL * max(1.0, window_s):
        raise ConfigError(
            f"{label} spans {span:g} s, shorter than one window (window_s="
            f"{window_s:g} s); record a longer run or pass a smaller window_s",
            params=("window_s",),
        )


def _check_size(n_windows: int, n_frames: int, step: float) -> None:
    """Refuse a timeline whose resampled frames would exceed the episodes-table row limit
    (the memory bound a bundle has; docs/bundle-format.md, "Limits")."""
    from ..data.limits import LIMITS, limit

    rows, cap = n_windows * n_frames, limit("rows")
    if rows > cap:
        env = LIMITS["rows"].env
        raise ConfigError(
            f"step={step:g} s gives {n_windows:,} windows of {n_frames} frames, "
            f"{rows:,} resampled frames in all, above the limit of {cap:,} ({env}, the "
            f"rows a bundle may have); pass a larger step, or raise the limit with "
            f"{env}={2 * rows} if the memory is there (docs/bundle-format.md, 'Limits').",
            params=("step",),
        )


def _check_sample_spans(spans, intervals, sample_ids, window_s: float) -> None:
    """Bundle samples must cover the timeline's window within one (mean) frame period, the
    rule the bundle itself was validated with for its own ``window_s``."""
    period = spans / np.maximum(intervals, 1)
    short = np.flatnonzero(spans + period < window_s - _TOL * max(1.0, window_s))
    if short.size:
        i = short[0]
        raise ConfigError(
            f"{short.size} of {len(spans)} bundle samples are shorter than one "
            f"window (window_s={window_s:g} s; first: {sample_ids[i]!r} spans "
            f"{spans[i]:g} s); use a bundle whose samples are at least "
            "window_s long, or pass a smaller window_s",
            params=("window_s",),
        )


@dataclass(frozen=True)
class _Cut:
    """Windows cut from runs, before prediction."""

    run_ids: np.ndarray
    window_ids: np.ndarray
    participant_ids: np.ndarray
    sample_ids: np.ndarray
    t_start: np.ndarray
    frame_times: np.ndarray
    frames: np.ndarray  # (W, n + 1, 8)


def _runs(source, run_id, participant_id):
    """``(t, values, seg_starts, run ids, participant ids, bundle window_s)`` of the input;
    the last is None for a run table."""
    if isinstance(source, pd.DataFrame):
        t, values = _run_arrays(source, f"run {run_id!r}")
        return (
            t,
            values,
            np.array([0]),
            np.array([str(run_id)], object),
            np.array([str(participant_id) or str(run_id)], object),
            None,
        )
    episodes = getattr(source, "episodes", None)
    if not isinstance(episodes, pd.DataFrame) or "sample_id" not in episodes:
        raise ConfigError(
            f"run is a {type(source).__name__}; expected a pandas DataFrame "
            f"with columns {', '.join(RUN_COLUMNS)}, or a Bundle"
        )
    if len(episodes) == 0:
        raise ConfigError("the bundle has no samples; a timeline needs at least one run")
    # a Bundle is validated and sorted by sample then t (docs/architecture.md): trusted
    sid = episodes["sample_id"].to_numpy(dtype=object)
    starts = np.flatnonzero(np.r_[True, sid[1:] != sid[:-1]])
    data = episodes[list(RUN_COLUMNS)].to_numpy(dtype=float)
    pids = episodes["participant_id"].to_numpy(dtype=object)[starts]
    return (
        data[:, 0],
        data[:, 1:],
        starts,
        sid[starts].astype(str).astype(object),
        pids.astype(str).astype(object),
        float(source.meta.window_s),
    )


def _cut(source, step, window_s, rate, run_id, participant_id, latest=False) -> _Cut:
    """Every window of a run table, or of each sample of a bundle."""
    t, values, seg, runs, pids, bundle_window = _runs(source, run_id, participant_id)
    is_bundle = bundle_window is not None
    seg_ends = np.r_[seg[1:], len(t)]
    spans = t[seg_ends - 1] - t[seg]
    if is_bundle:
        _check_sample_spans(spans, (seg_ends - seg - 1), runs, window_s)
    else:
        _check_span(t, window_s, f"run {run_id!r}")
    counts = np.ones(len(seg), np.int64) if latest else _window_counts(spans, window_s, step)
    code = np.repeat(np.arange(len(seg)), counts)
    j = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    starts = (t[seg_ends - 1] - window_s) if latest else t[seg][code] + j * step
    n = int(round(window_s * rate))
    _check_size(int(counts.sum()), n + 1, step)
    frame_times = np.arange(n + 1) * (window_s / n)
    q_t = (starts[:, None] + frame_times[None, :]).ravel()
    q_code = np.repeat(code, n + 1)
    frames = _interpolate(t, values, seg, q_code, q_t).reshape(len(starts), n + 1, -1)
    width = max(4, len(str(int(counts.max()) - 1)))
    # the first window of a bundle sample is the sample itself (the window compute_features
    # reads: from its first frame, window_s long) when the bundle's window is the model's
    same = is_bundle and abs(bundle_window - window_s) <= _TOL * max(1.0, window_s)
    whole = (j == 0) & same
    ids = np.array(
        [runs[c] if w else f"{runs[c]}_w{k:0{width}d}" for c, k, w in zip(code, j, whole)],
        dtype=object,
    )
    samples = np.where(whole, runs[code], "").astype(object)
    return _Cut(runs[code], ids, pids[code], samples, starts, frame_times, frames)


# --- predicting ---------------------------------------------------------------------------


def _predict(model, cut: _Cut, step, window_s, rate) -> Timeline:
    w, m = cut.frames.shape[:2]
    poses = cut.frames[:, :, _TO_FEATURES].reshape(w * m, len(_POSE_COLUMNS))
    nan = np.full(w, np.nan)
    features = _features_from_long(
        np.tile(cut.frame_times, w),
        poses,
        np.arange(w) * m,
        sample_ids=cut.window_ids,
        participant_ids=cut.participant_ids,
        ratings={o: nan for o in OUTCOMES},
        window_s=window_s,
        high_threshold=4.0,
        n_steps=int(model.n_steps),
    )
    table = model.predict(features)
    return Timeline(
        run_ids=cut.run_ids,
        window_ids=cut.window_ids,
        participant_ids=cut.participant_ids,
        sample_ids=cut.sample_ids,
        t_start=cut.t_start,
        t_end=cut.t_start + window_s,
        p_competence=table["p_competence"].to_numpy(float),
        p_intention=table["p_intention"].to_numpy(float),
        competence_pred=table["competence_pred"].to_numpy(np.int64),
        intention_pred=table["intention_pred"].to_numpy(np.int64),
        frame_times=cut.frame_times,
        frames=cut.frames,
        window_s=window_s,
        step=step,
        rate=rate,
    )


def predict_timeline(
    model,
    run,
    *,
    step: float = 1.0,
    window_s: float | None = None,
    rate: float = 5.0,
    run_id: str = "run",
    participant_id: str = "",
) -> Timeline:
    """P(competence) and P(intention) of sliding windows over a whole recording.

    Parameters
    ----------
    model : CausalModel
        Fitted (or loaded with ``load_model``).
    run : DataFrame or Bundle
        One continuous recording with columns :data:`RUN_COLUMNS` (others ignored), ``t``
        in seconds strictly increasing, any rate; or a bundle, each sample its own run.
    step : float
        Seconds between window starts (> 0); windows start at the run's first frame.
    window_s : float, optional
        Window length, seconds (default: the model's, 8 s for the paper's).
    rate : float
        Frame rate (Hz) each window is resampled to before the Tbl. 1 features (default
        5 Hz, the bundle's).
    run_id, participant_id : str
        Names of a run table's windows (``<run_id>_w0000`` ...); a bundle's come from it.

    Returns
    -------
    Timeline
        One entry per window, runs in input order, windows in time order.

    Raises
    ------
    ConfigError
        Missing or non-numeric columns, missing values, ``t`` not strictly increasing, a
        run shorter than one window, ``step``, ``window_s`` or ``rate`` not > 0.

    Examples
    --------
    >>> from causalnav import load_bundle, load_model
    >>> model = load_model("assets/robot_following_sim.model.json")
    >>> bundle = load_bundle("assets/robot_following_sim")
    >>> tl = predict_timeline(model, bundle)          # 3,000 samples of 8 s: one window each
    >>> len(tl), tl.sample_ids[0]
    (3000, 'P01_S01')
    """
    model._check_fitted()
    step, window_s, rate = _check_settings(model, step, window_s, rate)
    cut = _cut(run, step, window_s, rate, run_id, participant_id)
    return _predict(model, cut, step, window_s, rate)


def predict_latest(
    model,
    run,
    *,
    window_s: float | None = None,
    rate: float = 5.0,
    run_id: str = "live",
    participant_id: str = "",
) -> Timeline:
    """The one window that ends at the run's last frame (for a live stream of poses).

    Same parameters, checks and result as :func:`predict_timeline` (with one window,
    ``[t_last - window_s, t_last]``); ``run`` must span at least ``window_s``.
    """
    model._check_fitted()
    step, window_s, rate = _check_settings(model, 1.0, window_s, rate)
    if not isinstance(run, pd.DataFrame):
        raise ConfigError(
            f"run is a {type(run).__name__}; predict_latest takes one run "
            f"table with columns {', '.join(RUN_COLUMNS)}"
        )
    cut = _cut(run, step, window_s, rate, run_id, participant_id, latest=True)
    return _predict(model, cut, step, window_s, rate)


def cut_windows(
    run,
    *,
    step: float = 1.0,
    window_s: float = 8.0,
    rate: float = 5.0,
    run_id: str = "run",
    participant_id: str = "",
    name: str = "timeline",
):
    """The windows :func:`predict_timeline` predicts, as a validated :class:`Bundle`.

    Same windows, ids and frames (``sample_id`` = :attr:`Timeline.window_ids`), unrated;
    ``model.predict`` of it gives the timeline's probabilities.

    Parameters
    ----------
    run, step, window_s, rate, run_id, participant_id
        As for :func:`predict_timeline` (``window_s`` must be given: there is no model).
    name : str
        The bundle's name.

    Returns
    -------
    Bundle
    """
    from ..data.bundle import bundle_from_frames

    step, window_s, rate = _check_settings(None, step, window_s, rate)
    cut = _cut(run, step, window_s, rate, run_id, participant_id)
    episodes = _frames_table(_as_unpredicted(cut, step, window_s, rate), range(len(cut.t_start)))
    return bundle_from_frames(
        {"name": name, "window_s": window_s}, episodes, source=f"windows of {name}"
    )


def _as_unpredicted(cut: _Cut, step, window_s, rate) -> Timeline:
    nan = np.full(len(cut.t_start), np.nan)
    zero = np.zeros(len(cut.t_start), np.int64)
    return Timeline(
        cut.run_ids,
        cut.window_ids,
        cut.participant_ids,
        cut.sample_ids,
        cut.t_start,
        cut.t_start + window_s,
        nan,
        nan,
        zero,
        zero,
        cut.frame_times,
        cut.frames,
        window_s,
        step,
        rate,
    )


def timeline_of_stretches(model, run: pd.DataFrame, *, step: float = 1.0) -> pd.DataFrame:
    """Sliding windows over every continuous stretch of a recording's run table.

    ``run`` is :func:`causalnav.data.recordings.read_run`'s table; each stretch where the
    robot, the human and the goal are all known and that lasts one window
    (:func:`causalnav.data.recordings.complete_stretches`) gets :func:`predict_timeline`.

    Returns
    -------
    DataFrame
        :meth:`Timeline.to_frame` of every stretch, one after the other; ``t_start`` and
        ``t_end`` in seconds from the run's start; runs named ``<bag>``, or ``<bag>#<k>``
        when there are several stretches.
    """
    from ..data.recordings import complete_stretches

    window = float(getattr(model.discretizer_, "window_s_", 8.0))
    parts = complete_stretches(run, min_duration_s=window)
    bag = run.attrs.get("bag", "run")
    tables = []
    for part in parts:
        name = bag if len(parts) == 1 else f"{bag}#{part.attrs['stretch']}"
        table = predict_timeline(model, part, step=step, run_id=name).to_frame()
        table[["t_start", "t_end"]] += part.attrs["t_offset"]
        tables.append(table)
    return pd.concat(tables, ignore_index=True)
