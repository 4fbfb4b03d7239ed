"""Tests for causalnav.model.features (paper Tbl. 1 variables)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from causalnav.data.format import Bundle, BundleMeta
from causalnav.exceptions import ConfigError
from causalnav.geometry import misalignment
from causalnav.model.features import (
    CONTINUOUS_VARIABLES,
    SERIES_VARIABLES,
    UNITS,
    VARIABLES,
    Features,
    compute_features,
    features_from_arrays,
    grid_times,
    resample,
)
from causalnav.vocabulary import OUTCOMES


def _episode(sample_id, participant_id, t, rx, ry, rth, gx, gy, hx, hy, comp, intent):
    n = len(t)
    full = lambda v: np.broadcast_to(np.asarray(v, float), (n,))  # noqa: E731
    return pd.DataFrame(
        {
            "participant_id": participant_id,
            "sample_id": sample_id,
            "t": t,
            "robot_x": full(rx),
            "robot_y": full(ry),
            "robot_theta": full(rth),
            "goal_x": full(gx),
            "goal_y": full(gy),
            "human_x": full(hx),
            "human_y": full(hy),
            "human_theta": 0.0,
            "competence": comp,
            "intention": intent,
        }
    )


@pytest.fixture
def small_bundle() -> Bundle:
    """Three samples: a straight approach (41 frames), a spin in place (9 frames), unrated."""
    t1 = np.linspace(0.0, 8.0, 41)
    a = _episode("a", "p1", t1, 0.5 * t1, 0.0, 0.0, 10.0, 0.0, 0.5 * t1 - 1.0, 0.0, 4.0, 3.0)
    t2 = np.linspace(0.0, 8.0, 9)
    # heading 0 -> 0.2 rad/s CCW; goal straight ahead at (5, 0); follower drifts away in y
    b = _episode("b", "p2", t2, 0.0, 0.0, 0.2 * t2, 5.0, 0.0, -1.0, 0.1 * t2, 5.0, 1.0)
    c = _episode("c", "p1", t1, 0.0, 0.0, np.pi / 2, 0.0, 3.0, -1.0, 0.0, np.nan, np.nan)
    return Bundle(
        meta=BundleMeta(name="small", window_s=8.0, high_threshold=4),
        episodes=pd.concat([a, b, c], ignore_index=True),
    )


# --- misalignment ------------------------------------------------------------------------


def test_misalignment_wraps_across_pi():
    # heading 3.1, goal bearing -3.1: the short way round is 2*pi - 6.2 = 0.0832 rad
    gx, gy = np.cos(-3.1), np.sin(-3.1)
    theta = misalignment(0.0, 0.0, 3.1, gx, gy)
    assert theta == pytest.approx(2 * np.pi - 6.2, abs=1e-12)
    assert theta == pytest.approx(0.0832, abs=1e-4)


def test_misalignment_is_absolute_and_ignores_winding():
    # goal at +x; heading +0.5 and -0.5 are equally misaligned; extra turns change nothing
    assert misalignment(0, 0, 0.5, 1, 0) == pytest.approx(0.5)
    assert misalignment(0, 0, -0.5, 1, 0) == pytest.approx(0.5)
    assert misalignment(0, 0, 0.5 + 4 * np.pi, 1, 0) == pytest.approx(0.5)
    assert misalignment(0, 0, np.pi, 1, 0) == pytest.approx(np.pi)


@given(
    st.floats(-50, 50),
    st.floats(-50, 50),
    st.floats(-20, 20),
    st.floats(-50, 50),
    st.floats(-50, 50),
)
@settings(max_examples=60, deadline=None)
def test_misalignment_in_zero_pi(rx, ry, rth, gx, gy):
    theta = misalignment(rx, ry, rth, gx, gy)
    assert 0.0 <= theta <= np.pi


# --- resampling ----------------------------------------------------------------------------


def test_resample_unwraps_heading_crossing_pi():
    t = np.array([0.0, 1.0, 2.0])
    heading = np.array([3.0, -3.0, -2.9])  # CCW through +pi: 3.0 -> 3.283 -> 3.383 unwrapped
    grid = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    got = resample(t, heading, grid, angular=True)
    two_pi = 2 * np.pi
    expected = [3.0, (3.0 + (two_pi - 3.0)) / 2, two_pi - 3.0, two_pi - 2.95, two_pi - 2.9]
    np.testing.assert_allclose(got, expected, atol=1e-12)
    assert got[1] == pytest.approx(np.pi, abs=1e-12)
    # without unwrapping the midpoint would be interpolated through 0 - facing the other way
    assert resample(t, heading, grid)[1] == pytest.approx(0.0, abs=1e-12)


def test_resample_holds_end_values_like_np_interp():
    t = np.array([0.1, 1.0, 7.9])
    v = np.array([1.0, 2.0, 5.0])
    grid = grid_times(8.0, 8)
    np.testing.assert_allclose(resample(t, v, grid), np.interp(grid, t, v), atol=1e-12)


def test_resample_2d_matches_rowwise_interp():
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0, 8, (5, 12)), axis=1)
    v = rng.normal(size=(5, 12)) * 4
    grid = grid_times(8.0, 8)
    got = resample(t, v, grid, angular=True)
    for i in range(5):
        np.testing.assert_allclose(got[i], np.interp(grid, t[i], np.unwrap(v[i])), atol=1e-12)


def test_resample_rejects_mismatched_shapes():
    with pytest.raises(ConfigError, match="same shape"):
        resample([0, 1, 2], [0, 1], [0.5])


def test_grid_times_and_bad_n_steps():
    np.testing.assert_allclose(grid_times(8.0, 8), np.arange(9.0))
    np.testing.assert_allclose(grid_times(8.0, 4), [0, 2, 4, 6, 8])
    with pytest.raises(ConfigError, match="positive integer"):
        grid_times(8.0, 0)


# --- Tbl. 1 variables --------------------------------------------------------------------------


def test_straight_approach_hand_computed(small_bundle):
    f = compute_features(small_bundle)
    i = f.index_of("a")
    k = np.arange(9.0)
    np.testing.assert_allclose(f.series["robot_pos_change"][i], -0.5 * k, atol=1e-12)
    np.testing.assert_allclose(f.series["robot_rotation_change"][i], 0.0, atol=1e-12)
    np.testing.assert_allclose(f.series["human_pos_change"][i], 0.0, atol=1e-12)
    assert f.scalars["initial_robot_rotation"][i] == pytest.approx(0.0)
    assert f.scalars["total_robot_rotation"][i] == pytest.approx(0.0)
    assert f.outcomes["competence"][i] == 1.0  # rating 4 >= threshold 4
    assert f.outcomes["intention"][i] == 0.0  # rating 3


def test_spin_in_place_hand_computed(small_bundle):
    f = compute_features(small_bundle)
    i = f.index_of("b")
    theta = 0.2 * np.arange(9.0)  # goal straight ahead, heading 0.2 t
    np.testing.assert_allclose(f.series["robot_rotation_change"][i], theta, atol=1e-12)
    assert f.scalars["total_robot_rotation"][i] == pytest.approx(theta.sum())  # 7.2 rad
    np.testing.assert_allclose(f.series["robot_pos_change"][i], 0.0, atol=1e-12)
    h = np.hypot(1.0, 0.1 * np.arange(9.0))
    np.testing.assert_allclose(f.series["human_pos_change"][i], h - 1.0, atol=1e-12)
    assert f.outcomes["competence"][i] == 1.0 and f.outcomes["intention"][i] == 0.0


def test_unrated_sample_is_nan_and_order_kept(small_bundle):
    f = compute_features(small_bundle)
    assert list(f.sample_ids) == ["a", "b", "c"]
    assert list(f.participant_ids) == ["p1", "p2", "p1"]
    assert np.isnan(f.outcomes["competence"][2]) and np.isnan(f.outcomes["intention"][2])
    assert f.scalars["initial_robot_rotation"][2] == pytest.approx(0.0)  # facing the goal


def test_heading_crossing_pi_between_frames():
    # two frames, heading 3.0 -> -3.0 CCW through pi, goal at bearing pi; at t = 4 the
    # robot faces the goal (theta 0). Without unwrapping it would face away (theta = pi).
    f = features_from_arrays([0.0, 8.0], [0, 0], [0, 0], [3.0, -3.0], -10.0, 0.0, 1.0, 0.0)
    d0 = np.pi - 3.0
    rot = f.series["robot_rotation_change"][0]
    assert f.scalars["initial_robot_rotation"][0] == pytest.approx(d0)
    assert rot[4] == pytest.approx(-d0, abs=1e-12)
    assert rot[8] == pytest.approx(0.0, abs=1e-12)
    assert np.all(rot <= 1e-12)


def test_features_from_arrays_equals_compute_features(small_bundle):
    f = compute_features(small_bundle)
    for sid, g in small_bundle.episodes.groupby("sample_id", sort=False):
        one = features_from_arrays(
            g.t,
            g.robot_x,
            g.robot_y,
            g.robot_theta,
            g.goal_x,
            g.goal_y,
            g.human_x,
            g.human_y,
            competence=g.competence.iloc[0],
            intention=g.intention.iloc[0],
        )
        i = f.index_of(sid)
        for var in SERIES_VARIABLES:
            np.testing.assert_array_equal(one.series[var][0], f.series[var][i])
        for var in CONTINUOUS_VARIABLES:
            assert one.scalars[var][0] == f.scalars[var][i]
        for var in OUTCOMES:
            np.testing.assert_array_equal(one.outcomes[var], f.outcomes[var][[i]])


def test_features_from_arrays_validates_shapes():
    with pytest.raises(ConfigError, match="robot_y"):
        features_from_arrays([0, 1, 2], [0, 0, 0], [0, 0], 0, 1, 0, 0, 0)
    with pytest.raises(ConfigError, match="strictly increasing"):
        features_from_arrays([0, 2, 1], [0, 0, 0], [0, 0, 0], 0, 1, 0, 0, 0)


def test_missing_rating_columns_give_nan(small_bundle):
    ep = small_bundle.episodes.drop(columns=["competence", "intention"])
    f = compute_features(Bundle(meta=small_bundle.meta, episodes=ep))
    assert all(np.isnan(f.outcomes[v]).all() for v in OUTCOMES)


def test_n_steps_configurable(small_bundle):
    f = compute_features(small_bundle, n_steps=4)
    assert f.n_steps == 4 and f.series["robot_pos_change"].shape == (3, 5)
    np.testing.assert_allclose(f.series["robot_pos_change"][0], [0, -1, -2, -3, -4], atol=1e-12)


# --- the Features container ---------------------------------------------------------------------


def test_features_subset_len_and_index_of(small_bundle):
    f = compute_features(small_bundle)
    assert len(f) == 3
    s = f.subset(np.array([True, False, True]))
    assert list(s.sample_ids) == ["a", "c"] and len(s) == 2
    np.testing.assert_array_equal(s.series["robot_pos_change"][1], f.series["robot_pos_change"][2])
    r = f.subset([2, 0])
    assert list(r.sample_ids) == ["c", "a"] and r.index_of("a") == 1
    assert r.window_s == 8.0 and r.high_threshold == 4.0
    assert len(f.subset([])) == 0
    with pytest.raises(ConfigError, match="boolean mask"):
        f.subset(np.array([True, False]))
    with pytest.raises(ConfigError, match="not among"):
        f.index_of("nope")


def test_features_are_read_only_copies():
    arr = np.zeros((2, 3))
    f = Features(
        np.array(["x", "y"]), np.array(["p", "p"]), [0, 1, 2], {"robot_pos_change": arr}, {}, {}
    )
    assert arr.flags.writeable  # the caller's array is left alone
    with pytest.raises(ValueError):
        f.series["robot_pos_change"][0, 0] = 1.0
    with pytest.raises(ConfigError, match="shape"):
        Features(np.array(["x"]), np.array(["p"]), [0, 1, 2], {"robot_pos_change": arr}, {}, {})


def test_to_frame_and_values(small_bundle):
    f = compute_features(small_bundle)
    df = f.to_frame()
    assert list(df.index) == ["a", "b", "c"] and df.index.name == "sample_id"
    assert "robot_pos_change_8" in df and "total_robot_rotation" in df and "competence" in df
    assert df.loc["a", "robot_pos_change_8"] == pytest.approx(-4.0)
    assert df.shape[1] == 1 + 3 * 9 + 2 + 2
    assert f.values("initial_robot_rotation") is f.scalars["initial_robot_rotation"]
    with pytest.raises(ConfigError, match="unknown variable"):
        f.values("speed")


def test_constants_cover_every_variable():
    assert set(VARIABLES) == {*SERIES_VARIABLES, *CONTINUOUS_VARIABLES, *OUTCOMES}
    assert set(UNITS) == set(VARIABLES)
    assert UNITS["robot_pos_change"].unit == "m"
    assert UNITS["initial_robot_rotation"].to_display(np.pi) == pytest.approx(180.0)


def test_compute_features_on_3000_samples_equals_one_sample_at_a_time():
    """The vectorised pass over 3,000 samples x 41 frames gives each sample the features it
    gets alone, in bundle order (its speed: benchmarks/steps_bench.py)."""
    n, m = 3000, 41
    rng = np.random.default_rng(0)
    t = np.tile(np.linspace(0, 8, m), n)
    cols = {
        c: rng.normal(size=n * m)
        for c in ("robot_x", "robot_y", "robot_theta", "goal_x", "goal_y", "human_x", "human_y")
    }
    ep = pd.DataFrame(
        {
            "participant_id": np.repeat([f"p{i % 60}" for i in range(n)], m),
            "sample_id": np.repeat([f"s{i}" for i in range(n)], m),
            "t": t,
            **cols,
            "human_theta": 0.0,
            "competence": np.repeat(rng.integers(1, 6, n).astype(float), m),
            "intention": np.repeat(rng.integers(1, 6, n).astype(float), m),
        }
    )
    f = compute_features(Bundle(meta=BundleMeta(name="big"), episodes=ep))
    assert len(f) == n and list(f.sample_ids[:3]) == ["s0", "s1", "s2"]
    for i in (0, 1234, n - 1):
        one = compute_features(
            Bundle(meta=BundleMeta(name="one"), episodes=ep[ep["sample_id"] == f"s{i}"])
        )
        assert one.sample_ids[0] == f.sample_ids[i]
        for v in SERIES_VARIABLES:
            np.testing.assert_allclose(f.series[v][i], one.series[v][0], rtol=0, atol=1e-12)
        for v in CONTINUOUS_VARIABLES:
            assert f.scalars[v][i] == pytest.approx(one.scalars[v][0], abs=1e-12)
        for o in OUTCOMES:
            assert f.outcomes[o][i] == one.outcomes[o][0]
