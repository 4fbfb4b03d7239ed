"""causalnav.model.timeline: sliding-window predictions over whole recordings."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from causalnav import ConfigError, load_bundle, load_model
from causalnav.data.bundle import bundle_from_frames
from causalnav.geometry import wrap_angle
from causalnav.model.timeline import (
    RUN_COLUMNS,
    TIMELINE_COLUMNS,
    cut_windows,
    predict_latest,
    predict_timeline,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def model():
    return load_model(ROOT / "assets" / "robot_following_sim.model.json")


@pytest.fixture(scope="module")
def bundle():
    return load_bundle(ROOT / "assets" / "robot_following_sim")


def synthetic_run(seconds: float = 60.0, hz: float = 50.0, t0: float = 1000.0) -> pd.DataFrame:
    """A robot that drives, stops, spins and backs up toward goals that change, with its
    heading crossing ±pi, and a follower behind it (t on an arbitrary clock)."""
    t = np.arange(0.0, seconds, 1.0 / hz)
    speed = 0.4 * (np.sin(t / 3.0) > -0.3) - 0.2 * (np.sin(t / 5.0) > 0.8)
    omega = 0.9 * np.sin(t / 4.0) + 1.5 * (np.cos(t / 7.0) > 0.85)
    theta = 3.0 + np.cumsum(omega) / hz
    x = np.cumsum(speed * np.cos(theta)) / hz
    y = np.cumsum(speed * np.sin(theta)) / hz
    goal = np.where((t // 17) % 2 == 0, 1.0, -1.0)
    return pd.DataFrame(
        {
            "t": t0 + t,
            "robot_x": x,
            "robot_y": y,
            "robot_theta": wrap_angle(theta),
            "goal_x": 6.0 * goal,
            "goal_y": 3.0 + 0 * t,
            "human_x": x - 1.5 * np.cos(theta - 0.3),
            "human_y": y - 1.5 * np.sin(theta - 0.3),
            "human_theta": wrap_angle(theta - 0.3),
            "agent_0_x": np.nan,
            "agent_0_y": np.nan,
            "agent_0_theta": np.nan,  # ignored
        }
    )


def test_timeline_equals_predict_on_the_same_windows_cut_as_a_bundle(model):
    run = synthetic_run()
    tl = predict_timeline(model, run, step=0.5)
    windows = cut_windows(run, step=0.5, window_s=8.0)
    table = model.predict(windows).set_index("sample_id").loc[list(tl.window_ids)]
    assert len(tl) == len(windows.sample_ids) == 104  # floor((59.98 - 8) / 0.5) + 1
    for o in ("competence", "intention"):
        np.testing.assert_allclose(tl.probability(o), table[f"p_{o}"], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(getattr(tl, f"{o}_pred"), table[f"{o}_pred"])
    # the run exercises the model: not every window gets the same prediction
    assert np.ptp(tl.p_competence) > 0.2 and len(set(tl.competence_pred)) == 2


def test_a_bundle_in_gives_each_sample_as_its_own_window(model, bundle):
    tl = predict_timeline(model, bundle)
    table = model.predict(bundle)
    assert list(tl.window_ids) == list(table["sample_id"]) == list(tl.sample_ids)
    assert list(tl.run_ids) == list(table["sample_id"])
    np.testing.assert_allclose(tl.p_competence, table["p_competence"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(tl.p_intention, table["p_intention"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(tl.t_start, 0.0)
    np.testing.assert_array_equal(tl.t_end, 8.0)


def test_longer_bundle_samples_get_sliding_windows_the_first_being_the_sample(model):
    from conftest import TINY_META, make_episodes

    long = bundle_from_frames(TINY_META, make_episodes(n_frames=101))  # 20 s, window_s 8
    tl = predict_timeline(model, long, step=3.0)
    first = long.sample_ids[0]
    assert list(tl.window_ids[:5]) == [
        first,
        f"{first}_w0001",
        f"{first}_w0002",
        f"{first}_w0003",
        f"{first}_w0004",
    ]
    assert list(tl.sample_ids[:5]) == [first, "", "", "", ""]
    np.testing.assert_allclose(tl.t_start[:5], [0.0, 3.0, 6.0, 9.0, 12.0])
    table = model.predict(long).set_index("sample_id")
    for sid in long.sample_ids:  # the first window of each sample is predicted as the sample
        k = list(tl.window_ids).index(sid)
        assert tl.p_competence[k] == pytest.approx(table.loc[sid, "p_competence"], abs=1e-12)
    # a bundle whose window is not the model's: no window is a sample
    meta = {**TINY_META, "window_s": 20.0}
    other = predict_timeline(model, bundle_from_frames(meta, make_episodes(n_frames=101)))
    assert set(other.sample_ids) == {""}


def _upsampled(sample: pd.DataFrame, hz: float, t0: float) -> pd.DataFrame:
    """A bundle sample as a 50 Hz run: linear between its frames, headings on the circle."""
    t = np.arange(0.0, 8.0 + 1e-9, 1.0 / hz)
    out = {"t": t0 + t}
    for c in RUN_COLUMNS[1:]:
        v = sample[c].to_numpy(float)
        if c.endswith("_theta"):
            v = np.unwrap(v)
        out[c] = np.interp(t, sample["t"].to_numpy(float), v)
        if c.startswith("goal_"):  # a bundle's goal is constant within a sample
            out[c] = np.full(len(t), v[0])
    return pd.DataFrame(out)


def test_a_50hz_run_resampled_to_5hz_gives_back_the_bundle_window(model, bundle):
    ids = bundle.sample_ids[::150]  # 20 samples of every kind of behaviour
    table = model.predict(bundle).set_index("sample_id")
    for sid in ids:
        sample = bundle.sample(sid)
        tl = predict_timeline(model, _upsampled(sample, 50.0, t0=37.5), step=1.0)
        assert len(tl) == 1 and tl.t_start[0] == 37.5 and tl.sample_ids[0] == ""
        frames = tl.window_frames(0)
        np.testing.assert_allclose(frames["t"], sample["t"], atol=1e-12)
        for c in ("robot_x", "robot_y", "human_x", "human_y", "goal_x", "goal_y"):
            np.testing.assert_allclose(frames[c], sample[c], atol=1e-9, err_msg=c)
        for c in ("robot_theta", "human_theta"):
            np.testing.assert_allclose(wrap_angle(frames[c] - sample[c]), 0.0, atol=1e-9)
        assert tl.p_competence[0] == pytest.approx(table.loc[sid, "p_competence"], abs=1e-9)
        assert tl.p_intention[0] == pytest.approx(table.loc[sid, "p_intention"], abs=1e-9)


def test_window_starts_every_step_from_the_first_frame(model):
    run = synthetic_run(seconds=20.0, t0=5.0)  # t from 5.0 to 24.98
    tl = predict_timeline(model, run, step=1.0)
    np.testing.assert_allclose(tl.t_start, 5.0 + np.arange(12))
    np.testing.assert_allclose(tl.t_end - tl.t_start, 8.0)
    assert list(tl.window_ids[:2]) == ["run_w0000", "run_w0001"]
    assert len(predict_timeline(model, run, step=5.0)) == 3  # starts 5, 10, 15
    assert len(predict_timeline(model, run, step=100.0)) == 1
    with pytest.warns(UserWarning, match="differs from the 8-s windows the model was trained"):
        assert len(predict_timeline(model, run, window_s=4.0, step=4.0)) == 4  # 5, 9, 13, 17


def test_headings_are_interpolated_on_the_circle_and_goals_held(model):
    t = np.arange(0.0, 11.0)  # 1 Hz
    run = pd.DataFrame(
        {
            "t": t,
            "robot_x": 0.1 * t,
            "robot_y": 0 * t,
            "robot_theta": wrap_angle(3.0 + 0.1 * t),
            "goal_x": np.where(t < 4, 5.0, -5.0),
            "goal_y": 0 * t,
            "human_x": 0.1 * t - 1,
            "human_y": 0 * t,
            "human_theta": wrap_angle(-3.0 - 0.1 * t),
        }
    )
    frames = predict_timeline(model, run).window_frames(0)
    u = frames["t"].to_numpy()
    assert len(u) == 41 and u[-1] == 8.0
    np.testing.assert_allclose(wrap_angle(frames["robot_theta"] - (3.0 + 0.1 * u)), 0, atol=1e-12)
    np.testing.assert_allclose(wrap_angle(frames["human_theta"] - (-3.0 - 0.1 * u)), 0, atol=1e-12)
    assert np.all(np.abs(frames["robot_theta"]) > 2.4)  # crossed pi, never swept through 0
    np.testing.assert_array_equal(frames["goal_x"], np.where(u < 4, 5.0, -5.0))
    np.testing.assert_allclose(frames["robot_x"], 0.1 * u, atol=1e-12)


def test_window_frames_make_a_one_sample_bundle(model):
    tl = predict_timeline(model, synthetic_run(seconds=30.0), step=2.0)
    k = 5
    one = bundle_from_frames({"name": "one window"}, tl.window_frames(k))
    assert one.sample_ids == [tl.window_ids[k]]
    assert tl.window_bundle(k).episodes[list(RUN_COLUMNS)].equals(one.episodes[list(RUN_COLUMNS)])
    assert model.predict(one)["p_competence"].iloc[0] == pytest.approx(
        tl.p_competence[k], abs=1e-12
    )
    assert tl.window_frames(-1)["sample_id"].iloc[0] == tl.window_ids[-1]
    with pytest.raises(ConfigError, match="expected an int in 0..10"):
        tl.window_frames(11)


def test_predict_latest_is_the_window_ending_at_the_last_frame(model):
    run = synthetic_run(seconds=20.0, t0=0.0)  # last frame at 19.98
    latest = predict_latest(model, run)
    assert len(latest) == 1
    assert latest.t_start[0] == pytest.approx(11.98) and latest.t_end[0] == pytest.approx(19.98)
    same = predict_timeline(model, run[run["t"] >= 11.98 - 1e-9], step=1.0)
    assert same.p_competence[0] == pytest.approx(latest.p_competence[0], abs=1e-12)


def test_to_frame_has_the_csv_columns_and_the_result_is_frozen(model):
    tl = predict_timeline(model, synthetic_run(seconds=12.0), step=1.0)
    frame = tl.to_frame()
    assert tuple(frame.columns) == TIMELINE_COLUMNS and len(frame) == len(tl) == 4
    assert frame["run"].eq("run").all()
    with pytest.raises(dataclasses.FrozenInstanceError):
        tl.step = 2.0
    with pytest.raises(ValueError):
        tl.p_competence[0] = 0.0


@pytest.mark.parametrize(
    "change, expected",
    [
        (lambda r: r.drop(columns=["human_theta", "goal_y"]), "lacks column.*goal_y, human_theta"),
        (
            lambda r: r.assign(t=r["t"].where(r.index != 7, r["t"][3])),
            "not strictly increasing.*row 7",
        ),
        (
            lambda r: r.assign(robot_x=r["robot_x"].where(r.index != 9)),
            "missing or infinite.*row 9",
        ),
        (lambda r: r.assign(robot_y="north"), "robot_y are not numeric"),
        (lambda r: r.iloc[:100], "spans 1.98 s, shorter than one window"),
        (lambda r: r.iloc[:1], "1 frame"),
    ],
)
def test_bad_runs_are_refused_with_what_was_wrong(model, change, expected):
    with pytest.raises(ConfigError, match=expected):
        predict_timeline(model, change(synthetic_run(seconds=12.0)))


@pytest.mark.parametrize(
    "kw, expected",
    [
        ({"step": 0}, "step=0: expected a number > 0"),
        ({"step": -1.0}, "step=-1.0: expected a number > 0"),
        ({"window_s": 0.0}, "window_s=0.0: expected a number > 0"),
        ({"rate": float("nan")}, "rate=nan"),
    ],
)
def test_bad_settings_are_refused(model, kw, expected):
    with pytest.raises(ConfigError, match=expected):
        predict_timeline(model, synthetic_run(seconds=12.0), **kw)


def test_a_timeline_beyond_the_row_limit_is_refused(model, monkeypatch):
    monkeypatch.setenv("CAUSALNAV_MAX_ROWS", "1000")
    run = synthetic_run(seconds=40.0)
    assert len(predict_timeline(model, run, step=2.0)) == 16  # 16 x 41 = 656 frames
    with pytest.raises(
        ConfigError,
        match="step=1 s gives 32 windows of 41 frames, 1,312 .*CAUSALNAV_MAX_ROWS.*larger step",
    ):
        predict_timeline(model, run, step=1.0)


def test_bundle_samples_shorter_than_the_window_are_refused(model):
    from conftest import TINY_META, make_episodes

    short = bundle_from_frames({**TINY_META, "window_s": 4.0}, make_episodes(n_frames=21))
    with pytest.raises(
        ConfigError,
        match="4 of 4 bundle samples are shorter than one window "
        r"\(window_s=8 s; first: .* spans 4 s\)",
    ):
        predict_timeline(model, short)
    with pytest.warns(UserWarning, match="differs from the 8-s windows"):
        assert len(predict_timeline(model, short, window_s=4.0)) == 4


def test_something_else_than_a_run_is_refused(model):
    with pytest.raises(ConfigError, match="expected a pandas DataFrame"):
        predict_timeline(model, {"t": [0, 1]})


# --- the command line: predict --timeline ---------------------------------------------------

MODEL_FILE = str(ROOT / "assets" / "robot_following_sim.model.json")


@pytest.fixture(scope="module")
def recording_dir(tmp_path_factory):
    """Two 30 s runs as the samples of a bundle whose window is the run (no ratings)."""
    from causalnav.data.bundle import write_bundle

    frames = []
    for i, t0 in enumerate((0.0, 500.0)):
        run = synthetic_run(seconds=30.02, t0=t0).drop(
            columns=["agent_0_x", "agent_0_y", "agent_0_theta"]
        )
        frames.append(run.assign(t=run["t"] - t0, participant_id="P1", sample_id=f"run{i}"))
    runs = bundle_from_frames({"name": "recordings", "window_s": 30.0}, pd.concat(frames))
    return str(write_bundle(runs, tmp_path_factory.mktemp("rec") / "recordings", "csv"))


def test_cli_predict_timeline_writes_one_row_per_window(model, recording_dir, tmp_path, capsys):
    from causalnav.cli import main

    out = tmp_path / "timeline.csv"
    assert (
        main(["predict", MODEL_FILE, "--timeline", recording_dir, "--step", "2", "--out", str(out)])
        == 0
    )
    assert "wrote 24 window predictions" in capsys.readouterr().err
    table = pd.read_csv(out)
    assert list(table.columns) == list(TIMELINE_COLUMNS)
    assert list(table["run"].unique()) == ["run0", "run1"]
    np.testing.assert_allclose(table["t_start"][:12], 2.0 * np.arange(12))
    expected = predict_timeline(model, synthetic_run(seconds=30.02, t0=0.0), step=2.0)
    np.testing.assert_allclose(table["p_competence"][:12], expected.p_competence, atol=1e-12)
    np.testing.assert_array_equal(table["intention_pred"][:12], expected.intention_pred)
    assert main(["predict", MODEL_FILE, "--timeline", recording_dir]) == 0  # --step 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == ",".join(TIMELINE_COLUMNS) and len(lines) == 1 + 2 * 23


@pytest.mark.parametrize(
    "args, message",
    [
        (["--timeline", "run.bag"], "is a ROS bag: it needs --mapping MAPPING.yaml"),
        (["--timeline", "run.mcap", "--mapping", "m.yaml"], "cannot read the mapping file"),
        (["--timeline", "REC", "--mapping", "m.yaml"], "--mapping 'm.yaml' is only for ROS bags"),
        (["--timeline", "REC", "--step", "0"], "step=0.0: expected a number > 0"),
        (["REC", "--timeline", "REC"], "not both and not neither"),
        ([], "not both and not neither"),
        (["REC", "--step", "2"], "--step and --mapping go with --timeline"),
        (["--timeline", "no/such/folder"], "no/such/folder"),
    ],
)
def test_cli_predict_timeline_refuses_bad_input(recording_dir, args, message, capsys):
    from causalnav.cli import main

    argv = ["predict", MODEL_FILE, *(recording_dir if a == "REC" else a for a in args)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


# --- the figure -----------------------------------------------------------------------------


def test_timeline_figure_draws_both_probabilities_and_shades_low_competence(model):
    from causalnav.figures import timeline_figure

    tl = predict_timeline(model, synthetic_run(), step=1.0)
    fig = timeline_figure(tl, epsilon=0.8)
    comp, intent = fig.data[0], fig.data[1]
    assert (comp.name, intent.name) == ("P(competence)", "P(intention)")
    np.testing.assert_allclose(comp.x, tl.t_start)
    np.testing.assert_allclose(comp.y, tl.p_competence)
    np.testing.assert_allclose(intent.y, tl.p_intention)
    assert fig.layout.xaxis.title.text == "window start (s)"
    assert fig.layout.yaxis.title.text == "P(rated high)"
    rects = [s for s in fig.layout.shapes if s.type == "rect"]
    lines = sorted(s.y0 for s in fig.layout.shapes if s.type == "line" and s.y0 == s.y1)
    assert lines == [0.5, 0.8]
    # one rectangle per stretch of consecutive low windows, covering exactly those starts
    low = tl.competence_pred == 0
    stretches = int(low[0]) + int(np.sum(low[1:] & ~low[:-1]))
    assert len(rects) == stretches >= 1
    inside = np.zeros(len(tl), bool)
    for r in rects:
        inside |= (tl.t_start >= r.x0) & (tl.t_start <= r.x1)
    np.testing.assert_array_equal(inside, low)


def test_timeline_figure_lays_several_runs_end_to_end(model, bundle):
    from causalnav.figures import timeline_figure

    tl = predict_timeline(model, bundle)
    some = [i for i, r in enumerate(tl.run_ids) if r.startswith("P02_")]
    part = tl.subset(some)
    assert list(part.window_ids) == [tl.window_ids[i] for i in some]
    np.testing.assert_array_equal(part.frames, tl.frames[some])
    assert len(tl.subset(tl.competence_pred == 0)) == int(np.sum(tl.competence_pred == 0))
    fig = timeline_figure(part)
    np.testing.assert_allclose(fig.data[0].x, 8.0 * np.arange(50))  # 50 samples of 8 s
    assert "50 runs end to end" in fig.layout.xaxis.title.text
    assert sum(s.type == "line" and s.x0 == s.x1 for s in fig.layout.shapes) == 49
    assert list(fig.data[0].customdata[:, 0]) == list(part.window_ids)


# --- properties of the resampling -----------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(
    hz=hs.floats(2.0, 120.0),
    jitter=hs.floats(0.0, 0.45),
    seconds=hs.floats(8.5, 30.0),
    step=hs.floats(0.3, 6.0),
    t0=hs.floats(-1e4, 1e4),
    seed=hs.integers(0, 2**16),
)
def test_motion_linear_in_time_is_resampled_exactly_at_any_rate(
    model, hz, jitter, seconds, step, t0, seed
):
    """Whatever the input rate and jitter in the stamps, a robot moving and turning at
    constant speed is at ``p0 + v * (s + u)`` in every resampled frame (a turn through ±pi
    included), and the windows start every ``step`` seconds from the first frame."""
    rng = np.random.default_rng(seed)
    n = int(seconds * hz) + 1
    t = np.arange(n) / hz + rng.uniform(0, jitter, n) / hz  # increasing: jitter < 1 period
    vx, vy, w = 0.4, -0.1, 0.9
    run = pd.DataFrame(
        {
            "t": t0 + t,
            "robot_x": vx * t,
            "robot_y": vy * t,
            "robot_theta": wrap_angle(3.0 + w * t),
            "goal_x": 5.0 + 0 * t,
            "goal_y": 1.0 + 0 * t,
            "human_x": vx * t - 1,
            "human_y": vy * t,
            "human_theta": wrap_angle(-3.0 - w * t),
        }
    )
    tl = predict_timeline(model, run, step=step)
    span = t[-1] - t[0]
    assert len(tl) == int(np.floor((span - 8.0) / step + 1e-9)) + 1
    np.testing.assert_allclose(tl.t_start, t0 + t[0] + step * np.arange(len(tl)), atol=1e-6)
    at = (tl.t_start - t0)[:, None] + tl.frame_times[None, :]  # (W, 41), run time
    frames = tl.frames
    np.testing.assert_allclose(frames[..., 0], vx * at, atol=1e-9)
    np.testing.assert_allclose(frames[..., 1], vy * at, atol=1e-9)
    np.testing.assert_allclose(wrap_angle(frames[..., 2] - (3.0 + w * at)), 0.0, atol=1e-9)
    np.testing.assert_allclose(wrap_angle(frames[..., 7] - (-3.0 - w * at)), 0.0, atol=1e-9)
    assert np.all(frames[..., 2] >= -np.pi) and np.all(frames[..., 2] < np.pi)
