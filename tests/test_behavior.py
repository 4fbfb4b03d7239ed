"""Tests for causalnav.search.synthesis: counterfactual trajectories from a search solution
(docs/method.md "Behaviour synthesis").

Geometry is checked on hand-made samples (a robot standing still at a chosen distance and
misalignment) with the centroids of a model trained on a small simulated bundle; the round
trip on every solved sample of that bundle, on the default bundle of ``assets/`` when it is
there, and systematically over all cluster pairs.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from cf_support import SEAN_MAP, default_assets, geometry_bundle, small_world, solved_samples
from hypothesis import given
from hypothesis import strategies as st

from causalnav import ConfigError
from causalnav.data.maps import read_map
from causalnav.geometry import misalignment, wrap_angle
from causalnav.search.synthesis import GOAL_STANDOFF_M, rotation_scale, synthesize
from causalnav.search.trajectory import (
    Collisions,
    Counterfactual,
    find_collisions,
    frames_features,
    round_trip,
)

POS, ROT = "robot_pos_change", "robot_rotation_change"
TOT, INIT = "total_robot_rotation", "initial_robot_rotation"


@pytest.fixture(scope="module")
def world():
    return small_world()


@pytest.fixture(scope="module")
def model(world):
    return world[1]


@pytest.fixture(scope="module")
def geo():
    """Samples: far (20 m) at 60° left/right, near the goal (0.5 m), nearly aligned (10°),
    nearly reversed (175°)."""
    return geometry_bundle(
        {
            "far_left": dict(theta0_deg=60, side=1),
            "far_right": dict(theta0_deg=60, side=-1),
            "near": dict(goal=(0.5, 0.0), theta0_deg=60, side=1),
            "aligned": dict(theta0_deg=10, side=1),
            "reversed": dict(theta0_deg=175, side=-1),
        }
    )


def centroids(model, var):
    return model.discretizer_.centroids_[var]


def rot_cluster(model, theta0_deg, *, clipped: bool):
    """A rotation cluster whose centroid (added to theta0) stays inside / leaves [0, 180]."""
    c = np.degrees(centroids(model, ROT))
    inside = [(theta0_deg + row >= 0).all() and (theta0_deg + row <= 180).all() for row in c]
    want = [i for i, ok in enumerate(inside) if ok != clipped]
    assert want, "the small model has no such cluster"
    return want[0]


def grid_rows(cf):
    """Frame index of each grid time."""
    t = cf.times
    return [int(np.argmin(np.abs(t - g))) for g in cf.grid_times]


# --- geometry ----------------------------------------------------------------------------


def test_straight_line_to_goal(model, geo):
    cf = synthesize(model, geo, "far_left", {POS: 0, ROT: 5})
    x, y = cf.frames["robot_x"].to_numpy(), cf.frames["robot_y"].to_numpy()
    gx, gy = 20.0, 0.0
    # on the line start (0, 0) -> goal (20, 0), moving toward the goal
    np.testing.assert_allclose(y, 0.0, atol=1e-12)
    assert np.all(np.diff(np.hypot(gx - x, gy - y)) <= 1e-12)
    assert x[-1] > 1.0


def test_straight_line_for_an_oblique_goal(model):
    b = geometry_bundle({"s": dict(start=(2.0, -1.0), goal=(-4.0, 7.0), theta0_deg=30)})
    cf = synthesize(model, b, "s", {POS: 1})
    x, y = cf.frames["robot_x"].to_numpy(), cf.frames["robot_y"].to_numpy()
    ux, uy = -6.0 / 10.0, 8.0 / 10.0  # unit vector start -> goal
    cross = (x - 2.0) * uy - (y + 1.0) * ux
    np.testing.assert_allclose(cross, 0.0, atol=1e-12)


@pytest.mark.parametrize("sample", ["far_left", "far_right"])
def test_distance_and_misalignment_follow_centroids_at_grid_times_in_sync(model, geo, sample):
    rot = rot_cluster(model, 60, clipped=False)
    for pos in range(model.cardinality_[POS]):
        cf = synthesize(model, geo, sample, {POS: pos, ROT: rot})
        rows = grid_rows(cf)
        f = cf.frames.iloc[rows]
        d = np.hypot(f["goal_x"] - f["robot_x"], f["goal_y"] - f["robot_y"]).to_numpy()
        th = misalignment(f["robot_x"], f["robot_y"], f["robot_theta"], f["goal_x"], f["goal_y"])
        # both series at the same grid times: applied independently, in sync
        np.testing.assert_allclose(d, 20.0 + centroids(model, POS)[pos], atol=1e-9)
        np.testing.assert_allclose(th, math.radians(60) + centroids(model, ROT)[rot], atol=1e-9)
        assert cf.goal_clipped == () and cf.rotation_clipped == ()


def test_interpolated_between_grid_times(model, geo):
    cf = synthesize(model, geo, "far_left", {POS: 0, ROT: 3})
    t = cf.times
    expected = 20.0 + np.interp(t, cf.grid_times, centroids(model, POS)[0])
    np.testing.assert_allclose(cf.distance, expected, atol=1e-12)
    f = cf.frames
    np.testing.assert_allclose(
        np.hypot(f.goal_x - f.robot_x, f.goal_y - f.robot_y), expected, atol=1e-9
    )


def test_same_side_as_the_original(model, geo):
    rot = rot_cluster(model, 60, clipped=False)
    for sample, side in (("far_left", 1), ("far_right", -1)):
        cf = synthesize(model, geo, sample, {ROT: rot})
        assert cf.side == side
        f = cf.frames
        bearing = np.arctan2(f.goal_y - f.robot_y, f.goal_x - f.robot_x)
        signed = np.asarray(wrap_angle(bearing - f.robot_theta))
        assert np.all(side * signed >= -1e-12)  # never crosses to the other side


def test_rotation_downscaled_toward_the_goal_reaches_zero_never_past(model, geo):
    """The paper's rule: a turn larger than the misalignment is scaled down as a whole."""
    rot = int(np.argmin(centroids(model, ROT)[:, -1]))  # the most "toward the goal" cluster
    c = centroids(model, ROT)[rot]
    assert math.degrees(-c.min()) > 10
    cf = synthesize(model, geo, "aligned", {ROT: rot})
    s = math.radians(10) / -c.min()
    assert cf.rotation == "scale" and cf.rotation_scale == pytest.approx(s)
    assert cf.rotation_clipped == () and cf.rotation_clip_bound is None
    assert cf.misalignment.min() == pytest.approx(0.0, abs=1e-12)
    assert cf.misalignment.min() >= 0.0 and cf.misalignment.max() <= math.pi
    # the whole profile is scaled (turns more slowly), not cut off at full speed
    np.testing.assert_allclose(
        cf.misalignment, math.radians(10) + s * np.interp(cf.times, cf.grid_times, c), atol=1e-12
    )
    f = cf.frames
    th = misalignment(f.robot_x, f.robot_y, f.robot_theta, f.goal_x, f.goal_y)
    np.testing.assert_allclose(th, cf.misalignment, atol=1e-9)
    assert any("down-scaled" in n for n in cf.notes)


def test_rotation_downscaled_away_reaches_pi_never_past(model, geo):
    rot = int(np.argmax(centroids(model, ROT).max(axis=1)))
    c = centroids(model, ROT)[rot]
    assert math.degrees(c.max()) > 5
    cf = synthesize(model, geo, "reversed", {ROT: rot})
    assert cf.rotation_scale == pytest.approx((math.pi - math.radians(175)) / c.max())
    assert cf.misalignment.max() == pytest.approx(math.pi)
    assert np.all(cf.misalignment <= math.pi) and np.all(cf.misalignment >= 0.0)


@given(
    theta0=st.floats(0.0, math.pi),
    profile=st.lists(st.floats(-math.pi, math.pi), min_size=2, max_size=12),
)
def test_downscaled_rotation_never_crosses_the_bounds_nor_exceeds_the_centroid(theta0, profile):
    c = np.array([0.0] + profile)
    s = rotation_scale(theta0, c)
    assert 0.0 <= s <= 1.0
    th = theta0 + s * c
    assert th.min() >= -1e-12 and th.max() <= math.pi + 1e-12
    assert np.all(np.abs(s * c) <= np.abs(c))  # never turns more than the centroid
    fits = -c.min() <= theta0 and c.max() <= math.pi - theta0  # the rule's own test
    assert (s == 1.0) == fits or math.isclose(s, 1.0)


def test_rotation_clipped_at_zero_never_overshoots(model, geo):
    rot = int(np.argmin(centroids(model, ROT)[:, -1]))  # the most "toward the goal" cluster
    assert math.degrees(-centroids(model, ROT)[rot].min()) > 10
    cf = synthesize(model, geo, "aligned", {ROT: rot}, rotation="clip")
    assert cf.rotation_clipped and cf.rotation_clip_bound == "0"
    assert cf.misalignment.min() == 0.0 and cf.misalignment.max() <= math.radians(10) + 1e-12
    f = cf.frames
    th = misalignment(f.robot_x, f.robot_y, f.robot_theta, f.goal_x, f.goal_y)
    np.testing.assert_allclose(th, cf.misalignment, atol=1e-9)
    assert any("0°" in n for n in cf.notes)


def test_rotation_clipped_at_pi(model, geo):
    rot = int(np.argmax(centroids(model, ROT).max(axis=1)))
    assert math.degrees(centroids(model, ROT)[rot].max()) > 5
    cf = synthesize(model, geo, "reversed", {ROT: rot}, rotation="clip")
    assert cf.rotation_clip_bound in ("pi", "both")
    assert cf.misalignment.max() == pytest.approx(math.pi)
    assert np.all(cf.misalignment <= math.pi)


def test_goal_clip_stops_short_of_the_goal(model, geo):
    cf = synthesize(model, geo, "near", {POS: 0})  # approaches by ~3.5 m, starts 0.5 m away
    assert cf.goal_clipped
    assert cf.distance.min() == pytest.approx(GOAL_STANDOFF_M)
    last = cf.frames.iloc[-1]
    assert math.hypot(last.goal_x - last.robot_x, last.goal_y - last.robot_y) == pytest.approx(
        GOAL_STANDOFF_M
    )
    # still facing the goal side it was: the bearing stays defined 1 cm short of the goal
    assert (
        0
        <= float(
            misalignment(last.robot_x, last.robot_y, last.robot_theta, last.goal_x, last.goal_y)
        )
        <= math.pi
    )
    assert any("past the goal" in n for n in cf.notes)
    rt = round_trip(model, cf)
    if not rt[POS]["ok"]:
        assert "goal clip" in " ".join(rt["reasons"])


def test_increasing_distance_moves_away_along_the_line(model, geo):
    pos = int(np.argmax(centroids(model, POS)[:, -1]))
    assert centroids(model, POS)[pos][-1] > 0
    cf = synthesize(model, geo, "far_left", {POS: pos})
    x = cf.frames["robot_x"].to_numpy()
    assert x.min() < 0.0  # behind the start, away from the goal at +x
    np.testing.assert_allclose(cf.frames["robot_y"], 0.0, atol=1e-12)


# --- what is replayed -----------------------------------------------------------------------


def test_follower_and_pedestrians_replayed_unchanged(world):
    bundle, model = world
    sid = bundle.sample_ids[3]
    cf = synthesize(model, bundle, sid, {POS: 0})
    orig = bundle.sample(sid)
    same = [
        "t",
        "goal_x",
        "goal_y",
        "human_x",
        "human_y",
        "human_theta",
        "participant_id",
        "scene_id",
    ] + [c for c in orig.columns if c.startswith("agent_")]
    for c in same:
        assert cf.frames[c].equals(orig[c]), c
    assert cf.original.equals(orig)
    assert (cf.frames["sample_id"] == f"{sid}_cf").all()
    assert cf.frames[["competence", "intention", "surprise"]].isna().all().all()
    assert list(cf.frames.columns) == list(orig.columns)
    assert np.all((cf.frames["robot_theta"] >= -math.pi) & (cf.frames["robot_theta"] < math.pi))


def test_follower_resimulated_on_a_simulated_bundle(world):
    bundle, model = world
    sid = bundle.sample_ids[3]
    a = synthesize(model, bundle, sid, {POS: 0}, follower="resimulate", random_state=7)
    b = synthesize(model, bundle, sid, {POS: 0}, follower="resimulate", random_state=7)
    orig = bundle.sample(sid)
    assert a.frames[["human_x", "human_y"]].equals(b.frames[["human_x", "human_y"]])  # seeded
    assert a.frames["human_x"].iloc[0] == pytest.approx(orig["human_x"].iloc[0])
    assert not np.allclose(a.frames["human_x"], orig["human_x"])
    agents = [c for c in orig.columns if c.startswith("agent_")]
    assert a.frames[agents].equals(orig[agents])  # pedestrians still replayed
    assert a.follower == "resimulate" and any("re-simulated" in n for n in a.notes)


def test_resimulate_refused_without_the_simulator(model, geo):
    with pytest.raises(ConfigError, match="simulated bundle"):
        synthesize(model, geo, "far_left", {POS: 0}, follower="resimulate")


# --- collisions -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sean_map():
    return read_map(SEAN_MAP)


def test_sean_map_has_a_shelf_where_the_tests_expect_it(sean_map):
    assert sean_map.is_occupied(5.0, 30.0)
    assert not sean_map.is_occupied(5.0, 26.5)
    assert not sean_map.is_occupied(5.0, 35.0)


def test_find_collisions_through_a_shelf(sean_map):
    t = np.linspace(0, 8, 41)
    y = np.linspace(26.5, 35.0, 41)  # straight through the shelf at y ~ 28..32
    c = find_collisions(t, np.full(41, 5.0), y, sean_map, "sean")
    assert c.checked and c.any and c.scene_id == "sean"
    inside = [i for i in range(41) if sean_map.is_occupied(5.0, y[i])]
    assert set(inside) <= set(c.frames)
    assert c.frames == tuple(range(c.frames[0], c.frames[-1] + 1))  # one contiguous crossing
    assert 0 < c.first_time <= t[c.frames[0]]
    assert sean_map.is_occupied(*c.first_point)
    assert "t = " in c.describe()


def test_find_collisions_sees_a_wall_between_frames(sean_map):
    # two frames on either side of the shelf: no frame is inside, the segment is
    c = find_collisions([0.0, 1.0], [5.0, 5.0], [26.5, 35.0], sean_map)
    assert not sean_map.is_occupied(5.0, 26.5) and not sean_map.is_occupied(5.0, 35.0)
    assert c.frames == (1,) and 0 < c.first_time < 1


def test_find_collisions_free_path_and_no_map(sean_map):
    t = np.linspace(0, 8, 41)
    free = find_collisions(t, np.linspace(0.0, 4.0, 41), np.full(41, 25.0), sean_map)
    assert free.checked and not free.any and free.first_time is None
    assert not find_collisions(t, t, t, None).checked
    assert "no scene map" in Collisions(checked=False).describe()


def test_counterfactual_through_a_shelf_is_flagged(model, sean_map):
    # start 1.5 m below the shelf, goal beyond it: approaching the goal crosses the shelf
    b = geometry_bundle(
        {"shelf": dict(start=(5.0, 26.5), goal=(5.0, 36.0), theta0_deg=20, scene_id="sean")},
        maps={"sean": sean_map},
    )
    cf = synthesize(model, b, "shelf", {POS: 0})
    assert cf.collisions.checked and cf.collisions.any
    assert cf.collisions.first_time > 0
    assert not cf.original_collisions.any  # the original stands still in the aisle
    assert cf.occupancy_map is sean_map
    assert any("occupied map cell" in n for n in cf.notes)


# --- the result object and validation ------------------------------------------------------


def test_counterfactual_is_frozen_and_summarises(model, geo):
    cf = synthesize(model, geo, "far_left", {POS: 0})
    assert isinstance(cf, Counterfactual)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cf.target = "intention"
    with pytest.raises(TypeError):
        cf.codes[POS] = 3
    d = cf.to_dict()
    assert d["solution"] == {POS: 0} and d["position_cluster"] == 0
    assert set(cf.probabilities) == {"competence", "intention"}
    assert d["codes"] == dict(cf.codes) and d["collisions"]["checked"] is False


def test_missing_clusters_default_to_the_samples_own(model, geo):
    cf = synthesize(model, geo, "far_left", {TOT: 0})
    assert cf.position_cluster == cf.start[POS] and cf.rotation_cluster == cf.start[ROT]


def test_synthesize_refuses_bad_input(model, geo, world):
    with pytest.raises(ConfigError, match="follower"):
        synthesize(model, geo, "far_left", {POS: 0}, follower="ghost")
    with pytest.raises(ConfigError, match="target"):
        synthesize(model, geo, "far_left", {POS: 0}, target="surprise")
    with pytest.raises(ConfigError, match="does not exist"):
        synthesize(model, geo, "far_left", {POS: 99})
    with pytest.raises(ConfigError, match="not model variables"):
        synthesize(model, geo, "far_left", {"speed": 1})
    with pytest.raises(ConfigError, match="unknown sample_id"):
        synthesize(model, geo, "nope", {POS: 0})
    with pytest.raises(ConfigError, match="expected a solved SearchResult"):
        synthesize(model, geo, "far_left", 3)
    from causalnav.search.explain import explain_sample, search_overview

    # a sample the model already expects to be perceived as competent (which one depends on
    # the simulated data, so it is looked up rather than assumed)
    bundle = world[0]
    overview = search_overview(model, bundle, epsilon=0.5)
    sid = overview.loc[overview["status"] == "already_high", "sample_id"].iloc[0]
    e = explain_sample(model, bundle, sid, epsilon=0.5)
    assert e.status == "already_high"
    with pytest.raises(ConfigError, match="already_high"):
        synthesize(model, bundle, sid, e)


def test_frames_features_equal_compute_features(world):
    from causalnav.model.features import compute_features

    bundle, model = world
    full = compute_features(bundle)
    sid = bundle.sample_ids[5]
    one = frames_features(bundle.sample(sid))
    i = full.index_of(sid)
    for v in one.series:
        np.testing.assert_array_equal(one.series[v][0], full.series[v][i])
    for v in one.scalars:
        assert one.scalars[v][0] == full.scalars[v][i]


# --- round trip ---------------------------------------------------------------------------


def test_round_trip_exact_for_every_cluster_pair_without_clipping(model, geo):
    """d0 = 20 m (no goal clip): every (position, rotation) pair the 60° start can realise
    without leaving [0°, 180°] discretizes back exactly; clipped ones say why."""
    n_pos, n_rot = model.cardinality_[POS], model.cardinality_[ROT]
    exact = clipped = 0
    for pos in range(n_pos):
        for rot in range(n_rot):
            cf = synthesize(model, geo, "far_left", {POS: pos, ROT: rot})
            rt = round_trip(model, cf)
            assert dict(cf.codes) == {v: rt[v]["got"] for v in (POS, ROT, TOT, INIT)} | {
                "human_pos_change": cf.codes["human_pos_change"]
            }
            if cf.rotation_scale == 1.0:
                assert rt["ok"], (pos, rot, rt["reasons"])
                assert rt["max_deviation"][POS] < 1e-9 and rt["max_deviation"][ROT] < 1e-9
                exact += 1
            else:
                clipped += 1
                if not rt["ok"]:
                    assert any("down-scaled" in r for r in rt["reasons"]), rt["reasons"]
                    assert not any("unexplained" in r for r in rt["reasons"])
    assert exact > 0 and clipped > 0


def _round_trip_report(model, bundle, sample_ids):
    """Round trip of every solved sample: (rate, n, failures with reasons)."""
    solved = solved_samples(model, bundle, sample_ids)
    failures = []
    for e in solved:
        cf = synthesize(model, bundle, e.sample_id, e)
        rt = round_trip(model, cf)
        if not rt["ok"]:
            failures.append((e.sample_id, cf, rt))
        else:
            assert rt["max_deviation"][POS] < 1e-6 or cf.goal_clipped
    n = len(solved)
    return (1 - len(failures) / n if n else float("nan")), n, failures


def test_round_trip_of_low_held_out_samples(record_property):
    """Every held-out sample of the default bundle predicted low and solved at ε = 0.9,
    m = 5: the rate is reported; every failure must come from a clip and say so."""
    bundle, model = default_assets()
    pred = model.predict(bundle).set_index("sample_id")
    ids = [s for s in model.test_ids_ if pred.loc[s, "p_competence"] < 0.5]
    where = "default bundle, held-out samples predicted low"
    rate, n, failures = _round_trip_report(model, bundle, ids)
    record_property("round_trip_rate", rate)
    print(f"\nround trip ({where}): {n - len(failures)}/{n} = {rate:.1%}")
    assert n > 0
    for sid, cf, rt in failures:
        print(f"  {sid}: " + "; ".join(rt["reasons"]))
        assert cf.rotation_scale < 1 or cf.goal_clipped, (sid, rt)
        assert rt["reasons"] and not any("unexplained" in r for r in rt["reasons"])
