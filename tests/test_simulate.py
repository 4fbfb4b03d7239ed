"""Tests of causalnav.data.simulate: the Robot-Following simulator and its hidden rater."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from causalnav import ConfigError
from causalnav.cli import main
from causalnav.data.bundle import bundle_from_frames, load_bundle, write_bundle
from causalnav.data.format import BundleMeta
from causalnav.data.simulate import (
    BEHAVIOURS,
    FollowerStyle,
    HiddenRater,
    ParticipantEffects,
    PerceptionCues,
    Rating,
    SimulatorConfig,
    generate_warehouse,
    participants_from_bundle,
    sample_behaviours,
    simulate_bundle,
    simulate_follower,
)
from causalnav.data.simulate.config import _KEY_RATING, _stream

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_BUNDLE = ROOT / "assets" / "robot_following_sim"
# Recorded in assets/README.md and docs/simulator.md.
DEFAULT_SEED, DEFAULT_PARTICIPANTS, DEFAULT_SAMPLES = 20250101, 60, 50
N_FRAMES = 41
# Stored poses are rounded to 1 mm / 1 mrad, so a speed computed from two stored frames
# 0.2 s apart is off by at most 2 * sqrt(2) * 0.0005 / 0.2 = 0.0071 m/s (0.005 rad/s).
ROUNDING_SLACK = 0.0075

SPEC_COLUMNS = (
    [
        "participant_id",
        "sample_id",
        "t",
        "robot_x",
        "robot_y",
        "robot_theta",
        "goal_x",
        "goal_y",
        "human_x",
        "human_y",
        "human_theta",
        "competence",
        "intention",
        "surprise",
    ]
    + [f"agent_{k}_{a}" for k in range(4) for a in ("x", "y", "theta")]
    + ["scene_id"]
)


@pytest.fixture(scope="module")
def small():
    return simulate_bundle(6, 10, random_state=11)


def _per_sample(bundle) -> pd.DataFrame:
    return bundle.episodes.groupby("sample_id", sort=False).first()


def _arrays(bundle, col):
    return bundle.episodes[col].to_numpy().reshape(-1, N_FRAMES)


def _straight_approach(speed=0.5, n=N_FRAMES, d0=6.0):
    """Robot facing the goal and driving at it; follower 1.5 m behind."""
    t = np.arange(n) * 0.2
    x = np.minimum(speed * t, d0 - 0.3)
    return pd.DataFrame(
        {
            "t": t,
            "robot_x": x,
            "robot_y": 0.0,
            "robot_theta": 0.0,
            "goal_x": d0,
            "goal_y": 0.0,
            "human_x": x - 1.5,
            "human_y": 0.0,
            "human_theta": 0.0,
        }
    )


def _spin_in_place(omega=1.2, n=N_FRAMES, d0=6.0):
    t = np.arange(n) * 0.2
    theta = (omega * t + np.pi) % (2 * np.pi) - np.pi
    return pd.DataFrame(
        {
            "t": t,
            "robot_x": 0.0,
            "robot_y": 0.0,
            "robot_theta": theta,
            "goal_x": d0,
            "goal_y": 0.0,
            "human_x": -1.5,
            "human_y": 0.0,
            "human_theta": 0.0,
        }
    )


# --- the bundle -------------------------------------------------------------------------


def test_columns_frames_and_ids_follow_spec(small):
    e = small.episodes
    assert sorted(e.columns) == sorted(SPEC_COLUMNS)  # bundle_from_frames fixes the order
    assert len(e) == 6 * 10 * N_FRAMES
    t = _arrays(small, "t")
    np.testing.assert_allclose(t, np.tile(np.arange(N_FRAMES) * 0.2, (60, 1)), atol=1e-12)
    assert e["sample_id"].nunique() == 60 and e["participant_id"].nunique() == 6
    assert set(e["scene_id"]) <= set(small.maps) and len(small.maps) == 3
    assert small.meta.window_s == 8.0 and "SIMULATED" in small.meta.description


def test_same_seed_same_frames_different_seed_differs():
    a = simulate_bundle(2, 4, random_state=3)
    b = simulate_bundle(2, 4, random_state=3)
    c = simulate_bundle(2, 4, random_state=4)
    pd.testing.assert_frame_equal(a.episodes, b.episodes)
    assert a.meta.provenance == b.meta.provenance
    assert all(a.maps[k].equals(b.maps[k]) for k in a.maps)
    assert not np.allclose(a.episodes["robot_x"], c.episodes["robot_x"])


def test_a_sample_does_not_depend_on_how_many_others_are_generated():
    few = simulate_bundle(2, 3, random_state=9).episodes
    many = simulate_bundle(3, 5, random_state=9).episodes
    # sample ids are zero-padded to the count's width, which is 2 digits in both runs
    first = few[few["sample_id"] == "P01_S02"].reset_index(drop=True)
    same = many[many["sample_id"] == "P01_S02"].reset_index(drop=True)
    pd.testing.assert_frame_equal(first, same)


def test_velocity_limits_respected(small):
    x, y, th = (_arrays(small, c) for c in ("robot_x", "robot_y", "robot_theta"))
    speed = np.hypot(np.diff(x), np.diff(y)) / 0.2
    omega = np.abs((np.diff(th) + np.pi) % (2 * np.pi) - np.pi) / 0.2
    assert speed.max() <= 0.5 + ROUNDING_SLACK
    assert omega.max() <= 1.5 + ROUNDING_SLACK


def test_robot_and_follower_never_inside_occupied_cells(small):
    e = small.episodes
    for scene, m in small.maps.items():
        rows = e[e["scene_id"] == scene]
        assert not m.is_occupied(rows["robot_x"], rows["robot_y"]).any()
        assert not m.is_occupied(rows["human_x"], rows["human_y"]).any()


def test_ratings_are_integers_1_to_5_constant_per_sample(small):
    e = small.episodes
    for col in ("competence", "intention", "surprise"):
        v = e[col].to_numpy()
        assert np.all(np.isin(v, [1, 2, 3, 4, 5])), col
        assert (e.groupby("sample_id")[col].nunique() == 1).all(), col


def test_behaviours_give_diverse_series(small):
    beh = sample_behaviours(small)
    assert len(beh) == 60 and set(beh) <= set(BEHAVIOURS) and beh.nunique() >= 5
    counts = small.meta.provenance["simulator"]["behaviour_counts"]
    assert beh.value_counts().to_dict() == {k: v for k, v in counts.items() if v}
    d = np.hypot(
        _arrays(small, "goal_x") - _arrays(small, "robot_x"),
        _arrays(small, "goal_y") - _arrays(small, "robot_y"),
    )
    h = np.hypot(
        _arrays(small, "human_x") - _arrays(small, "robot_x"),
        _arrays(small, "human_y") - _arrays(small, "robot_y"),
    )
    net = d[:, -1] - d[:, 0]
    assert net.min() < -3.0 and net.max() > 0.0  # approaches and retreats
    assert np.std(h[:, -1] - h[:, 0]) > 0.2
    turned = np.abs(np.diff(np.unwrap(_arrays(small, "robot_theta"), axis=1))).sum(axis=1)
    assert turned.max() > 2 * np.pi and np.median(turned) < np.pi


def test_pedestrians_absent_as_nan_and_walk_at_about_1_3_mps(small):
    e = small.episodes
    x = _arrays(small, "agent_0_x")
    assert np.isnan(x).any() and np.isfinite(x).any()
    # a slot is either observed fully (x, y, theta) or not at all
    for k in range(4):
        nan = e[[f"agent_{k}_{a}" for a in ("x", "y", "theta")]].isna().to_numpy()
        assert (nan.all(axis=1) | ~nan.any(axis=1)).all()
    speeds = np.hypot(np.diff(x), np.diff(_arrays(small, "agent_0_y"))) / 0.2
    moving = speeds[np.isfinite(speeds) & (speeds > 0.3)]
    assert 1.0 < np.median(moving) < 1.6


def test_provenance_rebuilds_config_and_rater_through_files(small, tmp_path):
    write_bundle(small, tmp_path / "b")
    loaded = load_bundle(tmp_path / "b")
    sim = loaded.meta.provenance["simulator"]
    assert sim["seed"] == 11 and sim["n_participants"] == 6
    assert SimulatorConfig.from_dict(sim["config"]) == SimulatorConfig()
    assert HiddenRater.from_bundle(loaded) == HiddenRater()
    people = participants_from_bundle(loaded)
    assert sorted(people) == sorted(loaded.episodes["participant_id"].unique())
    assert sample_behaviours(loaded).equals(sample_behaviours(small))


def test_provenance_names_the_generator_that_made_the_bundle(small):
    """``generator`` is an importable path to the very function (not a stale module)."""
    import importlib

    from causalnav.data.simulate import simulate_bundle

    module, _, name = small.meta.provenance["simulator"]["generator"].rpartition(".")
    assert getattr(importlib.import_module(module), name) is simulate_bundle
    shipped = load_bundle(DEFAULT_BUNDLE).meta.provenance["simulator"]["generator"]
    assert shipped == small.meta.provenance["simulator"]["generator"]


def test_from_bundle_refuses_a_bundle_that_was_not_simulated(small):
    plain = bundle_from_frames(BundleMeta(name="real"), small.episodes.drop(columns="scene_id"))
    with pytest.raises(ConfigError, match="not made by causalnav's simulator"):
        HiddenRater.from_bundle(plain)
    with pytest.raises(ConfigError, match="made by simulate_bundle"):
        participants_from_bundle(plain)


def test_rerating_a_stored_sample_reproduces_its_rating(small):
    """The public rate() is the very model that rated the bundle."""
    rater = HiddenRater.from_bundle(small)
    people = participants_from_bundle(small)
    seed = small.meta.provenance["simulator"]["seed"]
    per = _per_sample(small)
    for n, (sid, frames) in enumerate(small.episodes.groupby("sample_id", sort=False)):
        if n % 7:
            continue
        pid, scene = frames["participant_id"].iloc[0], frames["scene_id"].iloc[0]
        i, j = int(pid[1:]) - 1, int(sid.split("_S")[1]) - 1
        r = rater.rate(
            frames,
            people[pid].effects,
            _stream(seed, _KEY_RATING, i, j),
            occupancy_map=small.maps[scene],
        )
        assert (r.competence, r.intention, r.surprise) == tuple(
            per.loc[sid, ["competence", "intention", "surprise"]].astype(int)
        )


def test_bad_arguments_raise_config_error():
    with pytest.raises(ConfigError, match="n_participants"):
        simulate_bundle(0, 5)
    with pytest.raises(ConfigError, match="seed"):
        simulate_bundle(1, 1, random_state=-1)
    with pytest.raises(ConfigError, match="robot_max_speed_mps"):
        SimulatorConfig(robot_max_speed_mps=-1.0)
    with pytest.raises(ConfigError, match="behaviour_weights"):
        SimulatorConfig(behaviour_weights=(("teleport", 1.0),))
    with pytest.raises(ConfigError, match="unknown simulator config keys"):
        SimulatorConfig.from_dict({"warp_speed": 9})


def test_config_behaviour_mix_is_respected():
    cfg = SimulatorConfig(behaviour_weights=(("spin", 1.0),))
    b = simulate_bundle(1, 4, random_state=2, config=cfg)
    assert set(sample_behaviours(b)) == {"spin"}
    assert (_per_sample(b)["competence"] <= 3).all()


def test_generate_warehouse_is_seeded_and_walled():
    a, b, c = generate_warehouse(5), generate_warehouse(5), generate_warehouse(6)
    assert a.equals(b) and not a.equals(c)
    occ = a.occupied
    assert occ[0].all() and occ[-1].all() and occ[:, 0].all() and occ[:, -1].all()
    assert 0.1 < occ.mean() < 0.5 and a.resolution == 0.1

    # shelf blocks about 21.5 m x 5 m: the longest run of occupied cells inside the walls
    def longest_run(cells):
        edges = np.diff(np.r_[0, cells.astype(int), 0])
        return (np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)).max(initial=0)

    inner = occ[5:-5, 5:-5]
    assert 20.0 <= max(longest_run(r) for r in inner) * a.resolution <= 23.0
    assert 4.7 <= max(longest_run(c) for c in inner.T) * a.resolution <= 5.3


# --- the hidden rater -------------------------------------------------------------------


def test_straight_aligned_approach_rated_higher_than_spinning_in_place():
    rater = HiddenRater()
    people = rater.draw_participants(300, random_state=1)
    rng = np.random.default_rng(2)
    straight, spin = _straight_approach(), _spin_in_place()
    a = np.array(
        [[r.competence, r.intention] for p in people for r in [rater.rate(straight, p, rng)]],
        dtype=float,
    )
    b = np.array(
        [[r.competence, r.intention] for p in people for r in [rater.rate(spin, p, rng)]],
        dtype=float,
    )
    diff = a - b
    se = diff.std(axis=0, ddof=1) / math.sqrt(len(diff))
    assert (diff.mean(axis=0) > 1.0).all()
    assert (diff.mean(axis=0) / se > 10).all()  # paired z far beyond any chance level
    assert rater.latent(straight).competence > rater.latent(spin).competence


def test_rating_is_reproducible_with_a_fixed_seed():
    rater = HiddenRater()
    p = ParticipantEffects("X", bias=0.2, sensitivity=1.1)
    frames = _straight_approach(speed=0.3)
    r1 = rater.rate(frames, p, random_state=5)
    assert r1 == rater.rate(frames, p, random_state=5)
    assert isinstance(r1, Rating) and all(
        isinstance(v, int) for v in (r1.competence, r1.intention, r1.surprise)
    )
    draws = {rater.rate(frames, p, random_state=s).competence for s in range(40)}
    assert len(draws) > 1  # the noise is real


def test_draw_participants_is_seeded():
    rater = HiddenRater()
    a, b = rater.draw_participants(5, 3), rater.draw_participants(5, 3)
    assert a == b and [p.participant_id for p in a] == ["R01", "R02", "R03", "R04", "R05"]
    assert all(p.sensitivity > 0 for p in a)
    assert rater.draw_participants(5, 4) != a


def test_unmodelled_cues_lower_competence():
    """Pedestrians, walls and the follower's gap matter although the CBN never sees them."""
    rater = HiddenRater()
    base = _straight_approach()
    crowded = base.assign(agent_0_x=base["robot_x"] + 0.6, agent_0_y=0.0, agent_0_theta=0.0)
    lagging = base.assign(human_x=base["robot_x"] - 3.5)
    c0, c1, c2 = (rater.cues(f) for f in (base, crowded, lagging))
    assert c0.pedestrians == 0 and c1.pedestrians > 0.5 and c2.gap > 0.5 and c0.walls == 0
    assert rater.latent(crowded).competence < rater.latent(base).competence
    assert rater.latent(lagging).competence < rater.latent(base).competence


def test_rater_round_trips_through_dict():
    r = HiddenRater(noise_sd=0.3)
    assert HiddenRater.from_dict(r.to_dict()) == r
    with pytest.raises(ConfigError, match="thresholds"):
        HiddenRater(thresholds=(1.0, 0.0, 2.0, 3.0))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 60))
def test_any_trajectory_gets_valid_ratings_and_bounded_cues(seed, n):
    rng = np.random.default_rng(seed)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.05, 0.5, n - 1)])
    frames = pd.DataFrame(
        {
            "t": t,
            "robot_x": rng.normal(0, 3, n),
            "robot_y": rng.normal(0, 3, n),
            "robot_theta": rng.uniform(-10, 10, n),
            "goal_x": rng.normal(),
            "goal_y": rng.normal(),
            "human_x": rng.normal(0, 3, n),
            "human_y": rng.normal(0, 3, n),
            "human_theta": 0.0,
            "agent_a_x": np.where(rng.random(n) < 0.5, np.nan, rng.normal(0, 3, n)),
            "agent_a_y": rng.normal(0, 3, n),
        }
    )
    rater = HiddenRater()
    r = rater.rate(frames, rater.draw_participants(1, seed)[0], seed)
    assert all(1 <= v <= 5 for v in (r.competence, r.intention, r.surprise))
    c = rater.cues(frames)
    assert -1 <= c.progress <= 1 and -1 <= c.alignment <= 1 and 0 <= c.spin <= 2
    assert all(0 <= getattr(c, k) <= 1 for k in ("stop", "pedestrians", "walls", "gap"))


def test_rate_rejects_frames_without_poses():
    with pytest.raises(ConfigError, match="lack the columns"):
        HiddenRater().rate(pd.DataFrame({"t": [0.0, 1.0]}), ParticipantEffects("x"), 0)


def test_wall_cue_uses_the_map(small):
    scene = next(iter(small.maps))
    m = small.maps[scene]
    xmin, _, ymin, _ = m.extent
    # hugging the bottom outer wall (0.3 m thick): robot centre 0.6 m from its face
    frames = _straight_approach().assign(robot_y=ymin + 0.9, human_y=ymin + 0.9, goal_y=ymin + 0.9)
    frames[["robot_x", "human_x", "goal_x"]] += xmin + 5.0
    assert HiddenRater().cues(frames, m).walls > 0.3
    assert HiddenRater().cues(frames).walls == 0.0
    assert isinstance(HiddenRater().cues(frames, m), PerceptionCues)


# --- the follower -----------------------------------------------------------------------


def test_follower_trails_the_robot_at_its_gap():
    n = N_FRAMES
    t = np.arange(n) * 0.2
    robot = np.stack([0.4 * t, np.zeros(n), np.zeros(n)], axis=1)
    style = FollowerStyle(gap_m=1.5, lag_s=0.8, noise_mps=0.0)
    h = simulate_follower(t, robot, np.array([-1.5, 0.0, 0.0]), random_state=0, params=style)
    assert h.shape == (n, 3)
    gap = np.hypot(*(robot[:, :2] - h[:, :2]).T)
    assert 1.3 < gap[-1] < 2.5 and np.all(h[1:, 0] >= h[:-1, 0] - 1e-9)
    assert abs(h[-1, 2]) < 0.3  # facing the walking direction
    # the same style at 10 Hz input gives (nearly) the same follower
    t10 = np.arange(2 * n - 1) * 0.1
    r10 = np.stack([0.4 * t10, np.zeros_like(t10), np.zeros_like(t10)], axis=1)
    h10 = simulate_follower(t10, r10, np.array([-1.5, 0.0, 0.0]), 0, style)
    np.testing.assert_allclose(h10[::2], h, atol=1e-9)


def test_follower_is_seeded_and_steps_back_from_a_reversing_robot():
    n = N_FRAMES
    t = np.arange(n) * 0.2
    robot = np.stack([-0.4 * t, np.zeros(n), np.zeros(n)], axis=1)
    h0 = np.array([-1.2, 0.0, 0.0])
    a = simulate_follower(t, robot, h0, 4)
    assert np.array_equal(a, simulate_follower(t, robot, h0, 4))
    assert not np.array_equal(a, simulate_follower(t, robot, h0, 5))
    assert np.hypot(*(robot[:, :2] - a[:, :2]).T).min() > 0.3
    with pytest.raises(ConfigError, match="simulate_follower"):
        simulate_follower(t, robot[:, :2], h0, 0)


# --- command line -----------------------------------------------------------------------


def test_cli_simulate_writes_a_valid_bundle(tmp_path, capsys):
    out = tmp_path / "sim"
    args = [
        "simulate",
        "--out",
        str(out),
        "--participants",
        "2",
        "--samples-per-participant",
        "3",
        "--seed",
        "5",
    ]
    assert main(args) == 0
    assert "6 simulated samples" in capsys.readouterr().out
    b = load_bundle(out)
    assert b.meta.provenance["simulator"]["seed"] == 5
    assert main(args) == 2  # not empty, no --force
    assert "--force" in capsys.readouterr().err
    assert main(args + ["--force"]) == 0


@pytest.mark.parametrize(
    "extra, message, option",
    [
        (["--participants", "0"], "n_participants=0: expected an int >= 1", "--participants"),
        (
            ["--samples-per-participant", "-3"],
            "samples_per_participant=-3: expected an int >= 1",
            "--samples-per-participant",
        ),
        (["--seed", "-1"], "random_state=-1: expected an int >= 0", "--seed"),
    ],
)
def test_cli_simulate_bad_arguments_exit_2(tmp_path, capsys, extra, message, option):
    """The library's message (parameter names), and the CLI's hint naming the option."""
    assert main(["simulate", "--out", str(tmp_path / "x")] + extra) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert f" is {option} on the command line" in err
    assert not (tmp_path / "x").exists()


def test_cli_simulate_refuses_a_file_as_out(tmp_path, capsys):
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert main(["simulate", "--out", str(f)]) == 2
    assert "not a folder" in capsys.readouterr().err


# --- the default bundle -----------------------------------------------------------------


def test_default_bundle_class_balance():
    b = load_bundle(DEFAULT_BUNDLE)
    per = _per_sample(b)
    assert len(per) == DEFAULT_PARTICIPANTS * DEFAULT_SAMPLES
    for col in ("competence", "intention"):
        share = (per[col] >= 4).mean()
        assert 0.35 <= share <= 0.65, (col, share)


def test_default_bundle_regenerates_identically(tmp_path):
    """Same seed -> the committed files, byte for byte (SHA-256 of every file)."""
    bundle = simulate_bundle(DEFAULT_PARTICIPANTS, DEFAULT_SAMPLES, random_state=DEFAULT_SEED)
    out = write_bundle(bundle, tmp_path / "robot_following_sim")

    def digests(folder: Path) -> dict[str, str]:
        return {
            str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*"))
            if p.is_file()
        }

    assert digests(out) == digests(DEFAULT_BUNDLE)


def test_progress_bar_only_when_asked(capsys):
    """tqdm's own ``disable=`` switches the bar (no stand-in bar class)."""
    simulate_bundle(1, 2, random_state=3, progress=False)
    assert "simulating" not in capsys.readouterr().err
    simulate_bundle(1, 2, random_state=3, progress=True)
    assert "simulating" in capsys.readouterr().err


@pytest.mark.parametrize(
    "env, key",
    [
        ({"CAUSALNAV_MAX_ROWS": "100"}, "ROWS"),
        ({"CAUSALNAV_MAX_CELLS": "1000"}, "CELLS"),
        ({"CAUSALNAV_MAX_SAMPLES": "5"}, "SAMPLES"),
        ({"CAUSALNAV_MAX_PARTICIPANTS": "1"}, "PARTICIPANTS"),
    ],
)
def test_simulate_refuses_an_oversized_study_before_simulating_with_the_same_message(
    monkeypatch, capsys, tmp_path, env, key
):
    from causalnav import BundleError
    from causalnav.data.simulate import simulator

    small = simulate_bundle(2, 3, random_state=0)  # within the default limits
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    # what the validation says of those very episodes...
    with pytest.raises(BundleError) as after:
        bundle_from_frames(
            small.meta, small.episodes, dict(small.maps), source="simulate_bundle(seed=0)"
        )
    # ...is what simulate says before simulating anything
    with pytest.raises(BundleError) as before:
        simulate_bundle(2, 3, random_state=0)
    assert str(before.value) == str(after.value) and f"CAUSALNAV_MAX_{key}" in str(before.value)
    # a study far too big fails at once, exit status 2: not one scene or episode is drawn
    # (before the check it simulated for minutes first)
    drawn = []

    def never(*args, **kwargs):
        drawn.append(args)
        raise AssertionError("simulated before the size check")

    monkeypatch.setattr(simulator, "_scenes", never)
    monkeypatch.setattr(simulator, "_draw_episode", never)
    code = main(
        [
            "simulate",
            "--out",
            str(tmp_path / "big"),
            "--participants",
            "6000",
            "--samples-per-participant",
            "500",
        ]
    )
    assert code == 2 and drawn == []
    assert "above the limit" in capsys.readouterr().err
    assert not (tmp_path / "big").exists() or not any((tmp_path / "big").iterdir())
