"""Pose tracks from a recording and their resampling onto a time grid.

A :class:`Track` is one object's poses at the times they were recorded (integer
nanoseconds, strictly increasing). :func:`resample` evaluates it at grid times: linearly
for x and y, along the shorter arc for the heading, never extrapolating, and marking every
grid time that falls before the first pose, after the last, or inside a gap longer than
the limit. ``docs/recordings.md`` ("Resampling") states the rules.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...geometry import wrap_angle

__all__ = [
    "Track",
    "Sampled",
    "OK",
    "BEFORE",
    "AFTER",
    "GAP",
    "track_from_samples",
    "headings",
    "resample",
    "compose",
    "invert",
]

#: Status of one grid time in :class:`Sampled`.
OK, BEFORE, AFTER, GAP = 0, 1, 2, 3

#: Below this speed (m/s) a velocity gives no heading; below this step (m) neither does motion.
MIN_SPEED = 1e-6
MIN_STEP = 1e-6


@dataclass(frozen=True)
class Track:
    """Poses of one object at the times they were recorded.

    Attributes
    ----------
    t_ns : ndarray of int64, shape (n,)
        Strictly increasing times, nanoseconds.
    x, y : ndarray of float, shape (n,)
        Metres.
    theta : ndarray of float, shape (n,)
        Heading, radians CCW from +x.
    """

    t_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray

    def __len__(self) -> int:
        return len(self.t_ns)


@dataclass(frozen=True)
class Sampled:
    """A track evaluated at grid times; ``status`` says which values are real.

    Attributes
    ----------
    x, y, theta : ndarray of float, shape (m,)
        NaN where ``status != OK``.
    status : ndarray of int8, shape (m,)
        ``OK``, ``BEFORE`` (grid time before the first pose), ``AFTER`` (after the last) or
        ``GAP`` (between two poses further apart than the limit).
    """

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    status: np.ndarray


def headings(t_ns, x, y, vx=None, vy=None) -> np.ndarray:
    """The heading of a track that records no orientation (a person, a tracker id).

    The rule (``docs/recordings.md``, "Headings"): where the velocity is given and its
    speed is at least ``MIN_SPEED``, ``atan2(vy, vx)``; else the direction of the motion
    from the previous pose to this one (from this one to the next for the first pose),
    where that step is at least ``MIN_STEP``; else the last heading found before (the
    first one found after, at the start of a track). A track that never moves faces +x (0).

    Parameters
    ----------
    t_ns : ndarray of shape (n,)
        Times (used only for their order).
    x, y : ndarray of shape (n,), metres
    vx, vy : ndarray of shape (n,), m/s, optional

    Returns
    -------
    ndarray of shape (n,), radians
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    n = len(x)
    theta = np.full(n, np.nan)
    if vx is not None and vy is not None:
        vx = np.asarray(vx, float)
        vy = np.asarray(vy, float)
        moving = np.hypot(vx, vy) >= MIN_SPEED
        theta[moving] = np.arctan2(vy[moving], vx[moving])
    if n >= 2:
        dx, dy = np.diff(x), np.diff(y)
        step = np.arctan2(dy, dx)
        stepped = np.hypot(dx, dy) >= MIN_STEP
        back = np.full(n, np.nan)
        back[1:][stepped] = step[stepped]
        if stepped[0]:
            back[0] = step[0]
        fill = np.isnan(theta)
        theta[fill] = back[fill]
    known = ~np.isnan(theta)
    if not known.any():
        return np.zeros(n)
    idx = np.where(known, np.arange(n), -1)
    idx = np.maximum.accumulate(idx)
    first = int(np.argmax(known))
    idx[idx < 0] = first
    return theta[idx]


def track_from_samples(t_ns, x, y, theta) -> tuple[Track, list[tuple[int, int]]]:
    """A Track from samples in recording order, and where time went backwards.

    Samples with equal times keep the last one (a republished pose). A time earlier than
    the one before it is not reordered: it is returned as ``(previous_ns, this_ns)`` in the
    second value, and the caller reports it.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    x, y, theta = (np.asarray(a, dtype=float) for a in (x, y, theta))
    back = np.flatnonzero(np.diff(t) < 0)
    backwards = [(int(t[i]), int(t[i + 1])) for i in back]
    order = np.argsort(t, kind="stable")
    t, x, y, theta = t[order], x[order], y[order], theta[order]
    keep = np.ones(len(t), dtype=bool)
    keep[:-1] = t[1:] != t[:-1]
    return Track(t[keep], x[keep], y[keep], theta[keep]), backwards


def resample(track: Track, grid_ns: np.ndarray, max_gap_ns: int) -> Sampled:
    """Evaluate ``track`` at ``grid_ns`` (int64 nanoseconds), never extrapolating.

    At a grid time equal to a recorded time the recorded pose is returned unchanged; between
    two recorded poses at most ``max_gap_ns`` apart, x and y are interpolated linearly and
    the heading along the shorter arc (wrapped to [-pi, pi)). Anything else is NaN with its
    status.
    """
    grid = np.asarray(grid_ns, dtype=np.int64)
    m, n = len(grid), len(track)
    out = [np.full(m, np.nan) for _ in range(3)]
    status = np.full(m, BEFORE, dtype=np.int8)
    if n == 0:
        return Sampled(out[0], out[1], out[2], status)
    t = track.t_ns
    i = np.searchsorted(t, grid, side="right") - 1
    exact = (i >= 0) & (t[np.maximum(i, 0)] == grid)
    inside = (i >= 0) & (i < n - 1) & ~exact
    status[i >= n - 1] = AFTER
    status[exact] = OK
    j = np.where(inside, i, 0)
    span = t[j + 1] - t[j]
    status[inside & (span > max_gap_ns)] = GAP
    inner = inside & (span <= max_gap_ns)
    status[inner] = OK
    ie = i[exact]
    for arr, src in zip(out, (track.x, track.y, track.theta)):
        arr[exact] = src[ie]
    k = j[inner]
    frac = (grid[inner] - t[k]) / span[inner]
    out[0][inner] = track.x[k] + frac * (track.x[k + 1] - track.x[k])
    out[1][inner] = track.y[k] + frac * (track.y[k + 1] - track.y[k])
    turn = wrap_angle(track.theta[k + 1] - track.theta[k])
    out[2][inner] = wrap_angle(track.theta[k] + frac * turn)
    return Sampled(out[0], out[1], out[2], status)


def compose(a: tuple, b: tuple) -> tuple:
    """Planar poses ``a ∘ b`` (b expressed in a's frame), each ``(x, y, theta)`` arrays."""
    ax, ay, at = a
    bx, by, bt = b
    c, s = np.cos(at), np.sin(at)
    return ax + c * bx - s * by, ay + s * bx + c * by, at + bt


def invert(a: tuple) -> tuple:
    """The inverse of planar pose ``a = (x, y, theta)``."""
    x, y, t = a
    c, s = np.cos(t), np.sin(t)
    return -(c * x + s * y), s * x - c * y, -t
