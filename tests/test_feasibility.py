"""Feasibility of counterfactuals (causalnav.search.feasibility; docs/counterfactuals.md,
"Feasibility"): walls, people and kinematics inside the realisable search, and the repair.

The scenarios put an obstacle on the path a sample's counterfactual takes today and check
that the search sees it; the oracle below recomputes every check with plain loops, apart
from the code under test."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
from cf_support import default_assets
from scipy import ndimage

from causalnav import explain_sample, synthesize
from causalnav.cli import main
from causalnav.data.bundle import load_bundle, write_bundle
from causalnav.data.maps import OccupancyMap
from causalnav.exceptions import BundleError, ConfigError
from causalnav.search.explain import low_samples
from causalnav.search.feasibility import FeasibilityLimits, feasibility_limits, robot_statistics
from causalnav.search.trajectory import frames_features

SAMPLE = "P10_S43"  # solved at epsilon 0.9, m 5 without any obstacle


@pytest.fixture(scope="module")
def world():
    return default_assets()


@pytest.fixture(scope="module")
def today(world):
    """The sample's counterfactual with no checks: the behaviour and path of today."""
    bundle, model = world
    e = explain_sample(model, bundle, SAMPLE, feasibility="none")
    assert e.status == "solved"
    cf = synthesize(model, bundle, SAMPLE, e)
    behaviour = tuple(e.result.solution[v] for v in e.result.variables)
    return e, cf, behaviour


def _event_of(result, behaviour):
    """The trace event that judged ``behaviour`` (the one carrying its feasibility)."""
    events = [
        e
        for e in result.trace
        if e.kind == "neighbour" and e.state == behaviour and e.feasibility is not None
    ]
    assert events, f"behaviour {behaviour} was never judged for feasibility"
    return events[0]


# --- the oracle: every check by hand -----------------------------------------------------


def oracle_failures(bundle, original, frames, limits: FeasibilityLimits) -> list[str]:
    """Which checks ``frames`` (a counterfactual) breaks, computed frame by frame."""
    t = frames["t"].to_numpy(float)
    x, y = frames["robot_x"].to_numpy(float), frames["robot_y"].to_numpy(float)
    ox, oy = original["robot_x"].to_numpy(float), original["robot_y"].to_numpy(float)
    failed = set()
    for i in range(len(t)):
        for k in bundle.agent_ids:
            ax, ay = original[f"agent_{k}_x"].iloc[i], original[f"agent_{k}_y"].iloc[i]
            if np.isnan(ax):
                continue
            bound = min(limits.clearance_pedestrians, math.hypot(ax - ox[i], ay - oy[i]))
            if math.hypot(ax - x[i], ay - y[i]) < bound - 1e-9:
                failed.add("pedestrians")
        hx, hy = original["human_x"].iloc[i], original["human_y"].iloc[i]
        bound = min(limits.clearance_follower, math.hypot(hx - ox[i], hy - oy[i]))
        if math.hypot(hx - x[i], hy - y[i]) < bound - 1e-9:
            failed.add("follower")
    scene = original["scene_id"].iloc[0]
    occ = bundle.maps[scene]
    edt = ndimage.distance_transform_edt(~occ.occupied) * occ.resolution - occ.resolution / 2
    for px, py, qx, qy in ((x, y, ox, oy),):
        r, c = occ.world_to_cell(px, py)
        ro, co = occ.world_to_cell(qx, qy)
        if np.any(edt[r, c] < np.minimum(limits.robot_radius, edt[ro, co]) - 1e-9):
            failed.add("map")
    dt = np.diff(t)
    vx, vy = np.diff(x) / dt, np.diff(y) / dt
    th = frames["robot_theta"].to_numpy(float)
    if np.max(np.hypot(vx, vy)) > limits.speed + 1e-9:
        failed.add("speed")
    if np.max(np.abs(np.angle(np.exp(1j * np.diff(th)))) / dt) > limits.turn_rate + 1e-9:
        failed.add("turn_rate")
    if np.max(np.hypot(np.diff(vx), np.diff(vy)) / dt[1:]) > limits.acceleration + 1e-9:
        failed.add("acceleration")
    return sorted(failed)


# --- limits ------------------------------------------------------------------------------


def test_limits_come_from_the_bundles_robots(world):
    bundle, _ = world
    stats = robot_statistics(bundle)
    ep = bundle.episodes
    d = np.concatenate(
        [
            np.hypot(ep[f"agent_{k}_x"] - ep.robot_x, ep[f"agent_{k}_y"] - ep.robot_y)
            .dropna()
            .to_numpy()
            for k in bundle.agent_ids
        ]
    )
    assert stats["clearance_pedestrians"] == pytest.approx(np.percentile(d, 1))
    assert stats["clearance_pedestrians"] == pytest.approx(0.62, abs=0.005)  # the issue's
    limits = feasibility_limits(bundle)
    assert limits.sources["speed"] == "bundle robots (99th percentile)"
    assert limits.sources["robot_radius"] == "default" and limits.robot_radius == 0.3
    assert limits.speed == pytest.approx(stats["speed"])


def test_dataset_yaml_limits_win_over_the_robots(tmp_path, world):
    bundle, _ = world
    meta = dataclasses.replace(
        bundle.meta,
        robot_radius=0.25,
        clearance={"pedestrians": 0.8, "follower": 0.4},
        limits={"speed": 0.3},
    )
    small = dataclasses.replace(bundle, meta=meta)
    limits = feasibility_limits(small)
    assert (
        limits.robot_radius,
        limits.clearance_pedestrians,
        limits.clearance_follower,
        limits.speed,
    ) == (0.25, 0.8, 0.4, 0.3)
    assert limits.sources["clearance_follower"] == "dataset.yaml"
    assert feasibility_limits(small, clearance=1.0).clearance_follower == 1.0


@pytest.mark.parametrize(
    "yaml_text, key",
    [
        ("robot_radius: -0.3\n", "robot_radius"),
        ("clearance: abc\n", "clearance"),
        ("limits: {speed: -1}\n", "limits.speed"),
        ("limits: {sped: 0.5}\n", "sped"),
    ],
)
def test_bad_dataset_yaml_limits_are_named(tmp_path, yaml_text, key):
    from conftest import write_bundle_dir

    folder = write_bundle_dir(tmp_path / "b")
    meta = folder / "dataset.yaml"
    meta.write_text(meta.read_text() + yaml_text)
    with pytest.raises(BundleError, match=key.replace(".", r"\.")):
        load_bundle(folder)
    assert main(["validate", str(folder)]) == 2


def test_dataset_yaml_limits_round_trip(tmp_path, world):
    bundle, _ = world
    meta = dataclasses.replace(
        bundle.meta,
        robot_radius=0.25,
        clearance={"pedestrians": 0.8, "follower": 0.4},
        limits={"speed": 0.3, "acceleration": 2.0},
    )
    small = dataclasses.replace(bundle, meta=meta)
    back = load_bundle(write_bundle(small, tmp_path / "b"))
    assert back.meta.robot_radius == 0.25 and dict(back.meta.clearance) == dict(meta.clearance)
    assert dict(back.meta.limits) == {"speed": 0.3, "acceleration": 2.0}


@pytest.mark.parametrize(
    "option, value",
    [
        ("--robot-radius", "-1"),
        ("--clearance", "0"),
        ("--max-speed", "abc"),
        ("--feasibility", "some"),
    ],
)
def test_cli_rejects_bad_limits(option, value, capsys):
    code = main(
        [
            "explain",
            "assets/robot_following_sim.model.json",
            "assets/robot_following_sim",
            "--sample",
            SAMPLE,
            option,
            value,
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert option in err and "Traceback" not in err


# --- the checks inside the search --------------------------------------------------------


def _wall_across(bundle, frames, frame: int) -> OccupancyMap:
    """The sample's scene map with a wall 3 m long and 0.2 m thick across the path at
    ``frame`` (perpendicular to the robot's motion there)."""
    occ = bundle.maps[frames["scene_id"].iloc[0]]
    grid = occ.occupancy.copy()
    x, y = frames["robot_x"].to_numpy(float), frames["robot_y"].to_numpy(float)
    d = np.array([x[frame + 1] - x[frame - 1], y[frame + 1] - y[frame - 1]])
    d /= np.linalg.norm(d)
    n = np.array([-d[1], d[0]])
    for s in np.linspace(-1.5, 1.5, 61):
        for w in np.linspace(-0.1, 0.1, 5):
            r, c = occ.world_to_cell(x[frame] + s * n[0] + w * d[0], y[frame] + s * n[1] + w * d[1])
            grid[r, c] = 100
    return OccupancyMap.from_occupancy(grid, occ.resolution, occ.origin)


def test_a_wall_across_the_path_rejects_the_candidate(world, today):
    bundle, model = world
    e, cf, behaviour = today
    scene = cf.frames["scene_id"].iloc[0]
    walled = dataclasses.replace(
        bundle, maps={**bundle.maps, scene: _wall_across(bundle, cf.frames, 20)}
    )
    r = explain_sample(model, walled, SAMPLE).result
    ev = _event_of(r, behaviour)
    f = ev.feasibility
    if ev.verdict == "infeasible":
        assert f.failures[0].check == "map"
        assert 2.0 < f.failures[0].t < 4.4  # the wall stands at frame 20 (t = 4 s)
        assert r.solution != e.result.solution or r.status != "solved"
    else:  # repaired around it: only possible by leaving the line
        assert ev.verdict == "accepted" and f.repaired
        assert f.repair_failures[0].check == "map"
    assert (
        "map" in (f.failures or f.repair_failures)[0].describe()
        or "map cell" in (f.failures or f.repair_failures)[0].describe()
    )


def _pedestrian_on(bundle, cf, frames: range):
    """The bundle with pedestrian 0 of the sample standing on the counterfactual's path at
    the given frames (absent elsewhere)."""
    ep = bundle.episodes.copy()
    rows = np.flatnonzero(ep["sample_id"].to_numpy() == SAMPLE)
    px = np.full(len(rows), np.nan)
    py = np.full(len(rows), np.nan)
    for i in frames:
        px[i] = cf.frames["robot_x"].iloc[i]
        py[i] = cf.frames["robot_y"].iloc[i]
    ep.loc[ep.index[rows], "agent_0_x"] = px
    ep.loc[ep.index[rows], "agent_0_y"] = py
    ep.loc[ep.index[rows], "agent_0_theta"] = np.where(np.isnan(px), np.nan, 0.0)
    return dataclasses.replace(bundle, episodes=ep)


def test_a_pedestrian_on_the_path_rejects_or_repairs_the_candidate(world, today):
    bundle, model = world
    e, cf, behaviour = today
    crowded = _pedestrian_on(bundle, cf, range(18, 23))
    r = explain_sample(model, crowded, SAMPLE).result
    ev = _event_of(r, behaviour)
    failure = (ev.feasibility.failures or ev.feasibility.repair_failures)[0]
    assert failure.check == "pedestrians" and failure.who == "0"
    assert failure.t == pytest.approx(3.6) and failure.value < 0.05
    assert "from pedestrian 0 at t = 3.6 s (clearance 0.62 m)" in failure.describe()
    if ev.verdict == "accepted":  # repaired: the shown trajectory keeps its distance
        shown = synthesize(model, crowded, SAMPLE, r)
        assert shown.repaired
        assert (
            oracle_failures(
                crowded,
                crowded.sample(SAMPLE),
                shown.frames,
                FeasibilityLimits.from_dict(r.feasibility),
            )
            == []
        )
    else:
        assert ev.verdict == "infeasible"


def test_a_speed_limit_below_the_centroid_rejects_it(world, today):
    bundle, model = world
    e, cf, behaviour = today
    peak = float(
        np.max(
            np.hypot(np.diff(cf.frames.robot_x), np.diff(cf.frames.robot_y)) / np.diff(cf.frames.t)
        )
    )
    limits = feasibility_limits(bundle, speed=peak * 0.8)
    r = explain_sample(model, bundle, SAMPLE, feasibility=limits).result
    ev = _event_of(r, behaviour)
    assert ev.verdict == "infeasible"
    assert [f.check for f in ev.feasibility.failures][:1] == ["speed"]
    first = ev.feasibility.failures[0]
    assert peak * 0.8 < first.value <= peak + 1e-12 and first.limit == peak * 0.8
    assert ev.feasibility.worst["speed"] == pytest.approx(peak, rel=1e-9)
    if r.status == "no_solution":
        assert r.certificate.binding == "feasibility"
        assert r.certificate.infeasible_checks.get("speed", 0) >= 1
    d = r.to_dict(SAMPLE)
    assert any(
        t.get("feasibility", {}).get("failures", [{}])[0].get("check") == "speed"
        for t in d["trace"]
        if t.get("verdict") == "infeasible"
    )


def test_paper_mode_is_never_checked(world):
    bundle, model = world
    a = explain_sample(model, bundle, SAMPLE, mode="paper").to_dict()
    b = explain_sample(model, bundle, SAMPLE, mode="paper", feasibility="none").to_dict()
    assert a == b and a["feasibility"] is None


@pytest.fixture(scope="module")
def default_runs(world):
    """Every held-out sample predicted low, explained with every check (the default)."""
    bundle, model = world
    pred = model.predict(bundle)
    pred["split"] = model.split_of(pred["sample_id"])
    ids = list(low_samples(pred, "competence")["sample_id"])
    return [(sid, explain_sample(model, bundle, sid)) for sid in ids]


def test_every_accepted_counterfactual_passes_every_check(world, default_runs):
    bundle, model = world
    solved = [(sid, e) for sid, e in default_runs if e.status == "solved"]
    assert len(default_runs) == 71 and len(solved) >= 50  # the target
    for sid, e in solved:
        cf = synthesize(model, bundle, sid, e)
        limits = FeasibilityLimits.from_dict(e.result.feasibility)
        assert oracle_failures(bundle, cf.original, cf.frames, limits) == [], sid
        assert cf.feasibility.ok and cf.realised_probability > 0.9 and cf.realised_support > 5


def test_repaired_trajectories_re_encode_to_their_state(world, default_runs):
    bundle, model = world
    repaired = [(sid, e) for sid, e in default_runs if e.status == "solved" and e.result.repaired]
    assert repaired, "the default bundle has repaired counterfactuals"
    for sid, e in repaired:
        cf = synthesize(model, bundle, sid, e)
        assert cf.repaired
        feats = frames_features(
            cf.frames, window_s=bundle.meta.window_s, n_steps=int(model.n_steps)
        )
        codes = model.encode(feats)
        got = {v: int(codes[v].iloc[0]) for v in e.result.realised_state}
        assert got == dict(e.result.realised_state), sid
        # the behaviour is kept: goal distance and misalignment exactly as before the repair
        plain = synthesize(model, bundle, sid, dict(e.result.solution), feasibility=None)
        assert np.allclose(cf.distance, plain.distance)
        moved = np.hypot(
            cf.frames.robot_x - plain.frames.robot_x, cf.frames.robot_y - plain.frames.robot_y
        )
        assert moved.max() > 0.01 and moved.iloc[0] == 0.0
        gd = np.hypot(cf.frames.goal_x - cf.frames.robot_x, cf.frames.goal_y - cf.frames.robot_y)
        assert np.allclose(gd, plain.distance, atol=1e-9)


def test_without_checks_the_old_answers_come_back(world, default_runs):
    """feasibility="none" is the search before this feature: 57 solved."""
    bundle, model = world
    n = sum(
        explain_sample(model, bundle, sid, feasibility="none").status == "solved"
        for sid, _ in default_runs
    )
    assert n == 57


def test_clearance_series_against_the_oracle(world, today):
    bundle, model = world
    e, cf, _ = today
    table = cf.clearance() if cf.scene is not None else None
    full = synthesize(model, bundle, SAMPLE, explain_sample(model, bundle, SAMPLE))
    table = full.clearance()
    assert list(table.columns[:1]) == ["t"] and len(table) == len(full.frames)
    f, o = full.frames, full.original
    i = 20
    ped = min(
        math.hypot(
            o[f"agent_{k}_x"].iloc[i] - f.robot_x.iloc[i],
            o[f"agent_{k}_y"].iloc[i] - f.robot_y.iloc[i],
        )
        for k in bundle.agent_ids
        if not np.isnan(o[f"agent_{k}_x"].iloc[i])
    )
    assert table["counterfactual_pedestrians"].iloc[i] == pytest.approx(ped)
    assert table["original_follower"].iloc[i] == pytest.approx(
        math.hypot(o.human_x.iloc[i] - o.robot_x.iloc[i], o.human_y.iloc[i] - o.robot_y.iloc[i])
    )
    assert isinstance(table, pd.DataFrame)


def test_unknown_feasibility_choice_is_named(world):
    bundle, model = world
    with pytest.raises(ConfigError, match="feasibility"):
        explain_sample(model, bundle, SAMPLE, feasibility="walls")


def test_replay_and_figure_show_infeasible_behaviours(world):
    """Infeasible behaviours are expanded like any other: the replay queues them, and the
    search figure marks them (P26_S44: every approved behaviour passes too close to someone)."""
    from causalnav import figures
    from causalnav.search.explain import figure_space

    bundle, model = world
    e = explain_sample(model, bundle, "P26_S44")
    r = e.result
    assert r.status == "no_solution" and r.certificate.binding == "feasibility"
    bad = {ev.state for ev in r.trace if ev.verdict == "infeasible"}
    assert bad and r.certificate.n_infeasible == len(bad)
    for step in range(len(r.trace) + 1):
        replay = r.states_at(step)
    assert replay.infeasible == frozenset(bad)
    fig = figures.search_figure(r, len(r.trace), space=figure_space(model, e))
    assert any(t.name == "infeasible" for t in fig.data)
    assert "No feasible behaviour" in " ".join(e.words)


def test_results_with_checks_are_strict_json(world, capsys):
    """No pedestrian or no map means an infinite distance; the JSON says null, never
    Infinity (which strict JSON readers refuse)."""
    import json

    bundle, model = world
    e = explain_sample(model, bundle, "P26_S44")
    json.dumps(e.to_dict(), allow_nan=False)
    cf = synthesize(model, bundle, SAMPLE, explain_sample(model, bundle, SAMPLE))
    json.dumps(cf.to_dict(), allow_nan=False)
    assert (
        main(
            [
                "explain",
                "assets/robot_following_sim.model.json",
                "assets/robot_following_sim",
                "--sample",
                "P26_S44",
                "--json",
            ]
        )
        == 0
    )
    json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(c))
