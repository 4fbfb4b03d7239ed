"""Resampling and the heading rule, hand-computed (causalnav.data.recordings.tracks, .tf)."""

from __future__ import annotations

import math

import numpy as np

from causalnav.data.recordings.tf import TfTree
from causalnav.data.recordings.tracks import (
    AFTER,
    BEFORE,
    GAP,
    OK,
    Track,
    headings,
    resample,
    track_from_samples,
)

S = 1_000_000_000


def _track(t_s, x, y, th):
    return Track(
        np.round(np.asarray(t_s) * S).astype(np.int64),
        np.asarray(x, float),
        np.asarray(y, float),
        np.asarray(th, float),
    )


def test_linear_positions_and_shorter_arc_angles():
    tr = _track([0, 1, 2], [0, 1, 3], [0, 0, 0], [3.0, -3.0, 0.0])
    s = resample(tr, np.array([0, S // 2, S, 3 * S // 2]), max_gap_ns=S)
    np.testing.assert_allclose(s.x, [0, 0.5, 1, 2])
    # from 3.0 to -3.0 the shorter arc crosses pi: the midpoint is pi (wrapped to -pi)
    assert abs(abs(s.theta[1]) - math.pi) < 1e-12
    assert s.theta[0] == 3.0 and s.theta[2] == -3.0  # recorded values unchanged
    assert (s.status == OK).all()


def test_never_extrapolates_and_marks_gaps():
    tr = _track([1, 2, 4], [0, 1, 2], [0, 0, 0], [0, 0, 0])
    s = resample(tr, np.array([0, 1, 3, 4, 5]) * S, max_gap_ns=S)
    assert list(s.status) == [BEFORE, OK, GAP, OK, AFTER]
    assert np.isnan(s.x[[0, 2, 4]]).all()
    s = resample(tr, np.array([3]) * S, max_gap_ns=2 * S)
    assert s.status[0] == OK and s.x[0] == 1.5


def test_heading_from_velocity_else_motion_else_held():
    t = np.arange(5)
    x = np.array([0.0, 0.0, 1.0, 1.0, 1.0])
    y = np.array([0.0, 0.0, 0.0, 1.0, 1.0])
    vx = np.array([0.0, 0.0, 0.0, 0.0, -1.0])
    vy = np.zeros(5)
    th = headings(t, x, y, vx, vy)
    # 0: no velocity, no step before; the first step found later (+x) is back-filled
    # 2: moved +x; 3: moved +y; 4: velocity -x wins over the (absent) motion
    np.testing.assert_allclose(th, [0.0, 0.0, 0.0, math.pi / 2, math.pi])
    assert (headings(t, np.ones(5), np.ones(5)) == 0).all()  # never moves: faces +x


def test_time_going_backwards_is_reported_not_reordered_silently():
    track, back = track_from_samples([0, 2 * S, S, 3 * S, 3 * S], [0, 2, 1, 3, 4], [0] * 5, [0] * 5)
    assert back == [(2 * S, S)]
    assert list(track.t_ns) == [0, S, 2 * S, 3 * S] and track.x[-1] == 4  # last of equal


def test_tf_chain_composes_and_inverts():
    # map -> odom (static, translated and turned 90 deg), base_link child of odom
    odom = (1.0, 2.0, math.pi / 2)
    tree = TfTree(
        dynamic={("odom", "base_link"): _track([0, 1], [1, 1], [0, 0], [0, 0])},
        static={("map", "odom"): odom},
    )
    steps = tree.chain("map", "base_link")
    s = tree.lookup(steps, np.array([0, S]), S)
    np.testing.assert_allclose(s.x, [1.0, 1.0], atol=1e-12)  # 1 m along odom's x = +y in map
    np.testing.assert_allclose(s.y, [3.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(s.theta, [math.pi / 2] * 2, atol=1e-12)
    back = tree.lookup(tree.chain("base_link", "map"), np.array([0]), S)
    np.testing.assert_allclose([back.x[0], back.y[0]], [-3.0, 1.0], atol=1e-12)
    assert tree.chain("map", "body_1") is None
