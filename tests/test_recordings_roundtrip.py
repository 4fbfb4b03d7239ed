"""Bundle samples written as bags by rosbags' own writers (ROS 1, ROS 2 sqlite3, ROS 2 MCAP)
import back to the same samples, columns, ratings and poses (causalnav.data.recordings)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import yaml
from recordings_support import (
    BASE_S,
    FORMATS,
    MAPPING,
    SPACING_S,
    bag_path,
    messages_for,
    ratings_frame,
    window_messages,
    write_bag,
)

import causalnav
from causalnav.data.bundle import load_bundle
from causalnav.data.recordings import import_bags, import_table, read_run

POSES = [
    "robot_x",
    "robot_y",
    "robot_theta",
    "goal_x",
    "goal_y",
    "human_x",
    "human_y",
    "human_theta",
]
N_SAMPLES = 40


@pytest.fixture(scope="module")
def original():
    bundle = load_bundle("assets/robot_following_sim")
    e = bundle.episodes
    ids = e.loc[e.scene_id == "warehouse_a", "sample_id"].unique()[:N_SAMPLES]
    return bundle, e[e.sample_id.isin(ids)].reset_index(drop=True)


@pytest.fixture(scope="module")
def bags(original, tmp_path_factory):
    bundle, sub = original
    folder = tmp_path_factory.mktemp("bags")
    (folder / "mapping.yaml").write_text(yaml.safe_dump(MAPPING))
    out = {}
    for fmt in FORMATS:
        items = window_messages(
            sub, messages_for(fmt), np.random.default_rng(7), bundle.maps["warehouse_a"]
        )
        path = write_bag(bag_path(folder, f"run_{fmt}", fmt), fmt, items)
        ratings = folder / f"ratings_{fmt}.csv"
        ratings_frame(sub, path.name).to_csv(ratings, index=False)
        out[fmt] = (path, ratings)
    return folder, out


def _angle_diff(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi)


def _assert_same_windows(imported: pd.DataFrame, sub: pd.DataFrame, tol: float) -> None:
    assert list(imported.sample_id.unique()) == list(sub.sample_id.unique())
    assert (imported.participant_id.to_numpy() == sub.participant_id.to_numpy()).all()
    np.testing.assert_allclose(imported.t, sub.t, atol=1e-9)
    for r in ("competence", "intention", "surprise"):
        assert (imported[r].to_numpy() == sub[r].to_numpy()).all(), r
    for col in POSES:
        a, b = imported[col].to_numpy(float), sub[col].to_numpy(float)
        diff = _angle_diff(a, b) if col.endswith("theta") else np.abs(a - b)
        assert diff.max() <= tol, (col, diff.max())
    seen = [c for c in sub.columns if c.startswith("agent_") and sub[c].notna().any()]
    assert seen, "the samples should hold pedestrians"
    for col in seen:
        a, b = imported[col].to_numpy(float), sub[col].to_numpy(float)
        assert (np.isnan(a) == np.isnan(b)).all(), col
        ok = ~np.isnan(b)
        diff = _angle_diff(a[ok], b[ok]) if col.endswith("theta") else np.abs(a[ok] - b[ok])
        assert diff.max() <= tol, (col, diff.max())


@pytest.mark.parametrize("fmt", FORMATS)
def test_bags_give_back_the_samples(fmt, original, bags, tmp_path):
    bundle, sub = original
    folder, made = bags
    path, ratings = made[fmt]
    out = tmp_path / "imported"
    imported = import_bags([path], ratings, folder / "mapping.yaml", out)
    _assert_same_windows(imported.episodes, sub, 1e-6)
    expected_cols = {c for c in sub.columns if not c.startswith("agent_") or sub[c].notna().any()}
    assert set(imported.episodes.columns) == expected_cols
    again = load_bundle(out)  # written, and reads back valid
    assert again.sample_ids == imported.sample_ids
    grid, old = again.maps["warehouse_a"], bundle.maps["warehouse_a"]
    assert np.array_equal(grid.occupancy, old.occupancy)
    assert grid.origin == pytest.approx(old.origin) and grid.resolution == old.resolution


def test_model_trained_on_imported_equals_original(original, bags):
    bundle, sub = original
    folder, made = bags
    path, ratings = made["mcap"]
    imported = import_bags([path], ratings, folder / "mapping.yaml")
    meta = {
        **{k: getattr(bundle.meta, k) for k in ("window_s", "rating_scale", "high_threshold")},
        "name": "orig",
    }
    orig = causalnav.bundle_from_frames(meta, sub, maps={"warehouse_a": bundle.maps["warehouse_a"]})
    a = causalnav.CausalModel(test_size=8).fit(orig)
    b = causalnav.CausalModel(test_size=8).fit(imported)
    for target in ("competence", "intention"):
        np.testing.assert_allclose(
            a.probability_table(target), b.probability_table(target), atol=1e-12
        )
    pa, pb = a.predict(orig), b.predict(imported)
    pd.testing.assert_frame_equal(pa.reset_index(drop=True), pb.reset_index(drop=True))


def test_mcap_read_by_the_independent_mcap_reader(original, bags):
    """The MCAP file holds what was written, read without rosbags."""
    from mcap.reader import make_reader

    _, sub = original
    _, made = bags
    path, _ = made["mcap"]
    files = sorted(path.glob("*.mcap"))
    assert len(files) == 1
    counts: dict[str, int] = {}
    with open(files[0], "rb") as f:
        reader = make_reader(f)
        for schema, channel, _message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/tf":
                assert schema.name == "tf2_msgs/msg/TFMessage"
    assert counts["/tf"] == len(sub) and counts["/people"] == len(sub)
    assert counts["/move_base_simple/goal"] == sub.sample_id.nunique()
    assert counts["/tf_static"] == 1 and counts["/map"] == 1


def test_read_run_is_the_whole_run_on_a_grid(original, bags):
    _, sub = original
    folder, made = bags
    path, _ = made["sqlite3"]
    run = read_run(path, folder / "mapping.yaml", rate_hz=10.0)
    first = sub[sub.sample_id == sub.sample_id.iloc[0]]
    # the run starts at the first message read (the goal, 0.5 s before window 0)
    assert run.attrs["t0_ns"] == round((BASE_S - 0.5) * 1e9)
    rows = run.iloc[np.round((first.t.to_numpy() + 0.5) * 10).astype(int)]
    np.testing.assert_allclose(rows.t, first.t + 0.5, atol=1e-9)
    np.testing.assert_allclose(rows.robot_x, first.robot_x, atol=1e-6)
    np.testing.assert_allclose(rows.human_y, first.human_y, atol=1e-6)
    between = run[(run.t > 8.5 + 0.3) & (run.t < SPACING_S - 0.3)]  # no data between windows
    assert between.robot_x.isna().all() and len(between) > 0
    assert {"t", *POSES} <= set(run.columns)


def test_50hz_bag_resampled_to_5hz_within_bound(tmp_path):
    """A 50 Hz bag (stamps jittered by up to 2 ms) resampled to 5 Hz: the error is bounded
    by what linear interpolation over one 20 ms step can miss (docs/recordings.md)."""
    rng = np.random.default_rng(3)
    fmt = "mcap"
    m = messages_for(fmt)
    t = np.arange(0, 10.0, 0.02) + rng.uniform(-0.002, 0.002, 500)
    t[0] = 0.0
    # a smooth path: a circle of radius 2 m at 0.5 rad/s (speed 1 m/s)
    x, y = 2 * np.cos(0.5 * t), 2 * np.sin(0.5 * t)
    th = 0.5 * t + np.pi / 2
    base = round(BASE_S * 1e9)
    items = [
        (
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            base,
            m.tf([(base, "map", "odom", 0.0, 0.0, 0.0)]),
        ),
        (
            "/move_base_simple/goal",
            "geometry_msgs/msg/PoseStamped",
            base,
            m.pose_stamped(base, 5.0, 5.0),
        ),
    ]
    for ti, xi, yi, thi in zip(t, x, y, th):
        ns = base + round(ti * 1e9)
        items.append(
            ("/tf", "tf2_msgs/msg/TFMessage", ns, m.tf([(ns, "odom", "base_link", xi, yi, thi)]))
        )
        items.append(
            ("/people", "people_msgs/msg/People", ns, m.people(ns, [("human", xi + 1, yi, thi)]))
        )
    path = write_bag(tmp_path / "run50", fmt, sorted(items, key=lambda i: i[2]))
    pd.DataFrame(
        [
            {
                "participant_id": "P",
                "sample_id": "S",
                "bag": "run50",
                "start": 1.0,
                "competence": 3,
                "intention": 4,
            }
        ]
    ).to_csv(tmp_path / "r.csv", index=False)
    mapping = {**MAPPING, "time": {"source": "header", "ratings": "relative"}}
    mapping.pop("map")
    ep = import_bags([path], tmp_path / "r.csv", mapping).episodes
    tt = 1.0 + ep.t.to_numpy()
    ex, ey = 2 * np.cos(0.5 * tt), 2 * np.sin(0.5 * tt)
    # chord error of a 2 m circle over a <= 24 ms step at 1 m/s: r(1 - cos(dphi/2)) < 1e-4 m
    bound = 1e-4
    assert np.abs(ep.robot_x - ex).max() < bound and np.abs(ep.robot_y - ey).max() < bound
    assert _angle_diff(ep.robot_theta, 0.5 * tt + np.pi / 2).max() < 1e-9 + 0.5 * 0.024
    assert np.abs(ep.human_x - (ex + 1)).max() < bound


def test_tracker_table_round_trip(original, tmp_path):
    _, sub = original
    sub = sub[sub.sample_id.isin(sub.sample_id.unique()[:5])].reset_index(drop=True)
    rows, ratings = [], []
    agents = sorted(
        {
            c[6:-2]
            for c in sub.columns
            if c.startswith("agent_") and c.endswith("_x") and sub[c].notna().any()
        }
    )
    for i, (sid, s) in enumerate(sub.groupby("sample_id", sort=False)):
        start = i * SPACING_S
        for r in s.itertuples(index=False):
            t = start + r.t
            rows.append((t, "robot", r.robot_x, r.robot_y, r.robot_theta))
            rows.append((t, "human", r.human_x, r.human_y, r.human_theta))
            for k in agents:
                if not np.isnan(getattr(r, f"agent_{k}_x")):
                    rows.append(
                        (
                            t,
                            k,
                            getattr(r, f"agent_{k}_x"),
                            getattr(r, f"agent_{k}_y"),
                            getattr(r, f"agent_{k}_theta"),
                        )
                    )
        g = s.iloc[0]
        ratings.append(
            {
                "participant_id": g.participant_id,
                "sample_id": sid,
                "start": start,
                "competence": int(g.competence),
                "intention": int(g.intention),
                "surprise": int(g.surprise),
                "gx": g.goal_x,
                "gy": g.goal_y,
            }
        )
    table = pd.DataFrame(rows, columns=["t", "id", "x", "y", "theta"])
    table.to_parquet(tmp_path / "tracks.parquet")
    pd.DataFrame(ratings).to_csv(tmp_path / "r.csv", index=False)
    mapping = {
        "robot": {"id": "robot"},
        "human": {"id": "human"},
        "goal": {"columns": ["gx", "gy"]},
        "time": {"ratings": "relative", "max_gap_s": 0.3},
    }
    out = import_table(tmp_path / "tracks.parquet", tmp_path / "r.csv", mapping, tmp_path / "b")
    ep = out.episodes
    sub = sub.drop(columns=["scene_id"])
    _assert_same_windows(ep, sub, 1e-6)
    assert (tmp_path / "b" / "dataset.yaml").is_file()
