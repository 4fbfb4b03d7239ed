"""Tests for causalnav.model.discretize (paper Alg. 1)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.base import clone

from causalnav.exceptions import ConfigError, ModelError, NotFittedError
from causalnav.model.discretize import DEFAULT_BINS, Discretizer
from causalnav.model.features import CONTINUOUS_VARIABLES, SERIES_VARIABLES, VARIABLES, Features
from causalnav.vocabulary import OUTCOMES

SMALL_BINS = {
    "robot_rotation_change": 2,
    "robot_pos_change": 3,
    "human_pos_change": 2,
    "total_robot_rotation": 2,
    "initial_robot_rotation": 4,
}


def make_features(
    n: int = 10,
    n_steps: int = 2,
    seed: int = 0,
    series=None,
    scalars=None,
    outcomes=None,
    window_s: float = 8.0,
) -> Features:
    """Random features with the given variables overridden (all others present)."""
    rng = np.random.default_rng(seed)
    s = {
        v: np.cumsum(np.c_[np.zeros(n), rng.normal(size=(n, n_steps))], axis=1)
        for v in SERIES_VARIABLES
    }
    c = {v: rng.uniform(0, np.pi, n) for v in CONTINUOUS_VARIABLES}
    o = {v: rng.integers(0, 2, n).astype(float) for v in OUTCOMES}
    s.update(series or {})
    c.update(scalars or {})
    o.update(outcomes or {})
    return Features(
        np.array([f"s{i}" for i in range(n)]),
        np.array([f"p{i % 3}" for i in range(n)]),
        np.linspace(0, window_s, n_steps + 1),
        s,
        c,
        o,
        window_s=window_s,
    )


# --- continuous: quantile bins, by hand -------------------------------------------------------


def test_quantile_edges_hand_computed():
    x = np.arange(10.0)  # np.quantile(x, i/4) = 0, 2.25, 4.5, 6.75, 9
    d = Discretizer(bins=SMALL_BINS).fit(make_features(scalars={"initial_robot_rotation": x}))
    np.testing.assert_allclose(d.edges_["initial_robot_rotation"], [0, 2.25, 4.5, 6.75, 9])
    assert d.cardinality_["initial_robot_rotation"] == 4
    assert "initial_robot_rotation" not in d.merged_
    probe = make_features(
        n=7, scalars={"initial_robot_rotation": np.array([-1.0, 2.0, 2.25, 2.3, 4.5, 6.8, 100.0])}
    )
    codes = d.transform(probe)["initial_robot_rotation"].tolist()
    # right-closed bins (bnlearn / R cut, include.lowest); outside the range -> end bins
    assert codes == [0, 0, 0, 1, 1, 3, 3]
    np.testing.assert_array_equal(d.counts_["initial_robot_rotation"], [3, 2, 2, 3])


def test_duplicate_quantile_edges_merge_and_say_so():
    x = np.array([0, 0, 0, 0, 0, 0, 1, 2, 3, 4.0])  # quantiles 0, 0, 0, 1.75, 4
    d = Discretizer(bins=SMALL_BINS).fit(make_features(scalars={"initial_robot_rotation": x}))
    np.testing.assert_allclose(d.edges_["initial_robot_rotation"], [0, 1.75, 4])
    assert d.cardinality_["initial_robot_rotation"] == 2
    msg = d.merged_["initial_robot_rotation"]
    assert "4 quantile bins requested" in msg and "merged into 2 bins" in msg
    codes = d.transform(make_features(scalars={"initial_robot_rotation": x}))
    assert codes["initial_robot_rotation"].tolist() == [0] * 7 + [1] * 3


def test_constant_variable_gets_one_bin():
    d = Discretizer(bins=SMALL_BINS).fit(
        make_features(scalars={"total_robot_rotation": np.full(10, 2.0)})
    )
    assert d.cardinality_["total_robot_rotation"] == 1
    np.testing.assert_array_equal(d.edges_["total_robot_rotation"], [2.0, 2.0])
    assert "merged into 1 bin" in d.merged_["total_robot_rotation"]
    assert set(d.transform(make_features(seed=3))["total_robot_rotation"]) == {0}


# --- time series: k-means, ordered by last value, by hand ---------------------------------------

GROUPS = {  # 10 series of 3 points; three well-separated groups (shuffled below)
    "approach": [[0, -1, -2], [0, -1, -2.2], [0, -0.8, -1.8]],
    "hold": [[0, 0.2, 0.5], [0, 0.3, 0.5], [0, 0.1, 0.5]],
    "retreat": [[0, 1, 3], [0, 2, 3], [0, 1.5, 3], [0, 1.5, 3]],
}


def _grouped_series():
    rows = [(name, r) for name, rs in GROUPS.items() for r in rs]
    order = [7, 2, 9, 4, 0, 5, 8, 1, 6, 3]
    return [rows[i][0] for i in order], np.array([rows[i][1] for i in order], float)


def test_clusters_renumbered_by_last_value_hand_computed():
    names, X = _grouped_series()
    d = Discretizer(bins=SMALL_BINS).fit(make_features(series={"robot_pos_change": X}))
    expected = np.array([np.mean(GROUPS[g], axis=0) for g in ("approach", "hold", "retreat")])
    np.testing.assert_allclose(d.centroids_["robot_pos_change"], expected, atol=1e-12)
    codes = d.transform(make_features(series={"robot_pos_change": X}))["robot_pos_change"]
    assert codes.tolist() == [{"approach": 0, "hold": 1, "retreat": 2}[g] for g in names]
    spread = d.spread_["robot_pos_change"]
    np.testing.assert_array_equal(spread.counts, [3, 3, 4])
    np.testing.assert_allclose(spread.std[2], np.std(GROUPS["retreat"], axis=0))
    np.testing.assert_allclose(spread.p10[1], np.percentile(GROUPS["hold"], 10, axis=0))
    np.testing.assert_allclose(spread.p90[0], np.percentile(GROUPS["approach"], 90, axis=0))
    # runtime mapping: nearest centroid
    new = make_features(n=2, series={"robot_pos_change": np.array([[0, -0.9, -2.1], [0, 1, 2.6]])})
    assert d.transform(new)["robot_pos_change"].tolist() == [0, 2]
    assert d.describe_interval("robot_pos_change", 0) == "distance to goal −2.0 m over 8 s"
    assert d.describe_interval("robot_pos_change", 1) == "distance to goal +0.50 m over 8 s"
    np.testing.assert_allclose(d.interval_value("robot_pos_change", 2), [0, 1.5, 3])


def test_equal_last_values_ordered_by_earlier_values():
    X = np.array([[0, 1, 1]] * 5 + [[0, -1, 1]] * 5, float)
    d = Discretizer(bins=SMALL_BINS).fit(make_features(series={"robot_rotation_change": X}))
    np.testing.assert_allclose(d.centroids_["robot_rotation_change"], [[0, -1, 1], [0, 1, 1]])


# --- outcomes -----------------------------------------------------------------------------------


def test_outcomes_always_two_states_and_nullable():
    y = np.array([1.0] * 6 + [np.nan] * 4)  # only "high" seen in training
    f = make_features(outcomes={"competence": y})
    d = Discretizer(bins=SMALL_BINS).fit(f)
    assert d.cardinality_["competence"] == 2 and d.states_["competence"] == [0, 1]
    assert d.state_names_["competence"] == ["low", "high"]
    np.testing.assert_array_equal(d.counts_["competence"], [0, 6])
    df = d.transform(f)
    assert str(df["competence"].dtype) == "Int64" and df["competence"].isna().sum() == 4
    assert df["competence"].dropna().tolist() == [1] * 6
    assert df["robot_pos_change"].dtype == np.int64
    assert list(df.columns) == list(VARIABLES) and df.index.name == "sample_id"
    assert d.describe_interval("competence", 0) == "low"
    assert d.interval_value("intention", 1) == 1.0


# --- description in researcher units ---------------------------------------------------------


def test_describe_continuous_in_degrees():
    x = np.deg2rad(np.arange(10) * 20.0)  # edges 0°, 45°, 90°, 135°, 180°
    d = Discretizer(bins=SMALL_BINS).fit(make_features(scalars={"initial_robot_rotation": x}))
    assert d.describe_interval("initial_robot_rotation", 1) == "45°–90°"
    assert d.interval_value("initial_robot_rotation", 1) == pytest.approx(np.deg2rad(67.5))
    r = np.deg2rad(np.array([[0, -10, -30]] * 5 + [[0, 20, 45]] * 5))
    d = Discretizer(bins=SMALL_BINS).fit(make_features(series={"robot_rotation_change": r}))
    assert d.describe_interval("robot_rotation_change", 0) == "misalignment to goal −30° over 8 s"
    assert d.describe_interval("robot_rotation_change", 1) == "misalignment to goal +45° over 8 s"
    with pytest.raises(ConfigError, match="0..1"):
        d.describe_interval("robot_rotation_change", 2)
    with pytest.raises(ConfigError, match="unknown variable"):
        d.interval_value("speed", 0)


# --- settings ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "bins, match",
    [
        ({"speed": 3}, "unknown variable 'speed'"),
        ({"competence": 2}, "categorical"),
        ({"robot_pos_change": 1}, "at least 2"),
        ({"robot_pos_change": 2.5}, "must be an integer"),
        ({"robot_pos_change": "3"}, "must be an integer"),
        ({"robot_pos_change": True}, "must be an integer"),
        ({**SMALL_BINS, "initial_robot_rotation": 11}, "only 10 training samples"),
        ({**SMALL_BINS, "robot_pos_change": 11}, "only 10 distinct series"),
    ],
)
def test_bad_settings_raise_config_error(bins, match):
    with pytest.raises(ConfigError, match=match):
        Discretizer(bins=bins).fit(make_features())


def test_every_problem_reported_and_n_init_checked():
    with pytest.raises(ConfigError) as err:
        Discretizer(bins={"speed": 3, "robot_pos_change": 0}, n_init=0).fit(make_features())
    msg = str(err.value)
    assert "speed" in msg and "at least 2" in msg and "n_init" in msg


def test_duplicate_series_limit_distinct_clusters():
    X = np.array([[0, 1, 2]] * 8 + [[0, 0, 0]] * 2, float)
    with pytest.raises(ConfigError, match="only 2 distinct series"):
        Discretizer(bins=SMALL_BINS).fit(make_features(series={"robot_pos_change": X}))


def test_not_fitted_errors():
    d = Discretizer()
    for call in (
        lambda: d.transform(make_features()),
        d.to_dict,
        lambda: d.describe_interval("robot_pos_change", 0),
        lambda: d.interval_value("robot_pos_change", 0),
    ):
        with pytest.raises(NotFittedError, match="not fitted"):
            call()
    assert isinstance(NotFittedError("x"), AttributeError)


def test_estimator_contract():
    d = Discretizer(bins={"human_pos_change": 3}, random_state=5, n_init=4)
    assert d.get_params() == {"bins": {"human_pos_change": 3}, "random_state": 5, "n_init": 4}
    c = clone(d)
    assert c.get_params() == d.get_params() and not hasattr(c, "cardinality_")
    assert d.fit(make_features(n=30)) is d
    assert d.bins_ == {**DEFAULT_BINS, "human_pos_change": 3}
    with pytest.raises(ConfigError, match="no parameter"):
        d.set_params(speed=1)


def test_wrong_grid_refused():
    d = Discretizer(bins=SMALL_BINS).fit(make_features())
    with pytest.raises(ModelError, match="n_steps=2"):
        d.transform(make_features(n_steps=4))


# --- determinism and persistence -------------------------------------------------------------


def test_same_seed_same_discretizer():
    f = make_features(n=60, n_steps=4, seed=2)
    a = Discretizer(bins=SMALL_BINS, random_state=7).fit(f).to_dict()
    b = Discretizer(bins=SMALL_BINS, random_state=7).fit(f).to_dict()
    assert json.dumps(a) == json.dumps(b)
    g1 = Discretizer(bins=SMALL_BINS, random_state=np.random.default_rng(3)).fit(f)
    g2 = Discretizer(bins=SMALL_BINS, random_state=np.random.default_rng(3)).fit(f)
    for v in SERIES_VARIABLES:
        np.testing.assert_array_equal(g1.centroids_[v], g2.centroids_[v])


def test_json_round_trip_exact():
    f = make_features(n=50, n_steps=8, seed=4)
    d = Discretizer(bins=SMALL_BINS).fit(f)
    text = json.dumps(d.to_dict(), allow_nan=False)  # strict JSON
    e = Discretizer.from_dict(json.loads(text))
    for v in SERIES_VARIABLES:
        np.testing.assert_array_equal(e.centroids_[v], d.centroids_[v])  # bit for bit
        np.testing.assert_array_equal(e.spread_[v].p90, d.spread_[v].p90)
    for v in CONTINUOUS_VARIABLES:
        np.testing.assert_array_equal(e.edges_[v], d.edges_[v])
    pd.testing.assert_frame_equal(e.transform(f), d.transform(f))
    assert e.cardinality_ == d.cardinality_ and e.merged_ == d.merged_
    assert e.describe_interval("robot_pos_change", 0) == d.describe_interval("robot_pos_change", 0)
    np.testing.assert_array_equal(e.times_, d.times_)


def test_from_dict_refuses_foreign_or_broken():
    d = Discretizer(bins=SMALL_BINS).fit(make_features()).to_dict()
    with pytest.raises(ModelError, match="not a causalnav discretizer"):
        Discretizer.from_dict({"format": "other"})
    with pytest.raises(ModelError, match="version"):
        Discretizer.from_dict({**d, "version": 99})
    broken = json.loads(json.dumps(d))
    del broken["variables"]["robot_pos_change"]["centroids"]
    with pytest.raises(ModelError, match="incomplete"):
        Discretizer.from_dict(broken)


# --- properties ------------------------------------------------------------------------------


@st.composite
def fitted_case(draw):
    n = draw(st.integers(6, 40))
    n_steps = draw(st.sampled_from([1, 2, 4]))
    seed = draw(st.integers(0, 2**16))
    coarse = draw(st.booleans())  # coarse scalars force ties and merged quantile edges
    f = make_features(n=n, n_steps=n_steps, seed=seed)
    if coarse:
        f = make_features(
            n=n,
            n_steps=n_steps,
            seed=seed,
            scalars={v: np.round(f.scalars[v]) for v in CONTINUOUS_VARIABLES},
        )
    bins = {v: draw(st.integers(2, min(6, n))) for v in DEFAULT_BINS}
    return f, Discretizer(bins=bins, random_state=seed, n_init=2).fit(f)


@given(fitted_case())
@settings(max_examples=25, deadline=None)
def test_properties_of_a_fitted_discretizer(case):
    f, d = case
    df = d.transform(f)
    for v in VARIABLES:
        codes = df[v].dropna().to_numpy(dtype=int)
        assert codes.min(initial=0) >= 0 and codes.max(initial=0) < d.cardinality_[v]
        assert d.cardinality_[v] <= d.bins_.get(v, 2)
    for v in SERIES_VARIABLES:
        last = d.centroids_[v][:, -1]
        assert np.all(np.diff(last) >= 0)  # ordered by last value
        assert d.spread_[v].counts.sum() == len(f)
        np.testing.assert_array_equal(np.bincount(df[v], minlength=len(last)), d.spread_[v].counts)
    for v in CONTINUOUS_VARIABLES:
        assert np.all(np.diff(d.edges_[v]) > 0) or d.cardinality_[v] == 1
        assert d.counts_[v].sum() == len(f)
    pd.testing.assert_frame_equal(d.transform(f), df)  # stable
    e = Discretizer.from_dict(json.loads(json.dumps(d.to_dict())))
    pd.testing.assert_frame_equal(e.transform(f), df)  # round trip


def test_fit_on_3000_samples():
    """The default bins on 3,000 samples: every variable gets its cardinality and every
    sample a code (the fit's speed: benchmarks/steps_bench.py)."""
    f = make_features(n=3000, n_steps=8, seed=1)
    d = Discretizer().fit(f)
    assert d.cardinality_["robot_rotation_change"] == 11
    codes = d.transform(f)
    assert len(codes) == 3000
    for v in DEFAULT_BINS:
        assert codes[v].between(0, d.cardinality_[v] - 1).all()
        assert d.counts_[v].sum() == 3000
