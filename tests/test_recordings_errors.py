"""Bad recordings, mappings and ratings each give a CausalNavError naming the problem, and
nothing is written (causalnav.data.recordings)."""

from __future__ import annotations

import copy

import numpy as np
import pandas as pd
import pytest
import yaml
from recordings_support import (
    MAPPING,
    bag_path,
    messages_for,
    ratings_frame,
    window_messages,
    write_bag,
)

from causalnav.data.bundle import load_bundle
from causalnav.data.recordings import import_bags, parse_mapping
from causalnav.exceptions import CausalNavError


@pytest.fixture(scope="module")
def sub():
    e = load_bundle("assets/robot_following_sim").episodes
    ids = e.loc[e.scene_id == "warehouse_a", "sample_id"].unique()[:3]
    return e[e.sample_id.isin(ids)].reset_index(drop=True)


def _bag(tmp_path, sub, fmt="mcap", edit=None, name="run"):
    items = window_messages(sub, messages_for(fmt), np.random.default_rng(1))
    if edit is not None:
        items = edit(items)
    path = write_bag(bag_path(tmp_path, name, fmt), fmt, items)
    ratings = tmp_path / "ratings.csv"
    ratings_frame(sub, path.name).to_csv(ratings, index=False)
    return path, ratings


def _mapping(**changes):
    m = copy.deepcopy(MAPPING)
    m.pop("map")
    for k, v in changes.items():
        m[k] = v
    return m


def _refused(tmp_path, bags, ratings, mapping, *needles):
    out = tmp_path / "out"
    with pytest.raises(CausalNavError) as err:
        import_bags(bags, ratings, mapping, out)
    text = str(err.value)
    for needle in needles:
        assert needle in text, text
    assert not out.exists()
    return text


def test_a_good_bag_imports(tmp_path, sub):  # the baseline every case below breaks
    path, ratings = _bag(tmp_path, sub)
    assert len(import_bags([path], ratings, _mapping()).sample_ids) == 3


def test_truncated_bag(tmp_path, sub):
    path, ratings = _bag(tmp_path, sub, fmt="ros1", name="broken")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    _refused(tmp_path, [path], ratings, _mapping(), "cannot read", "broken.bag")


def test_not_a_bag(tmp_path, sub):
    fake = tmp_path / "notes.bag"
    fake.write_text("hello, not a bag\n")
    _, ratings = _bag(tmp_path, sub)
    ratings_frame(sub, "notes.bag").to_csv(ratings, index=False)
    _refused(tmp_path, [fake], ratings, _mapping(), "cannot read", "notes.bag")


def test_missing_topic_with_hint(tmp_path, sub):
    path, ratings = _bag(tmp_path, sub)
    _refused(
        tmp_path,
        [path],
        ratings,
        _mapping(goal={"topic": "/move_base_simple/goals"}),
        "topic /move_base_simple/goals is not in the recording",
        "Did you mean /move_base_simple/goal",
    )


def test_wrong_type(tmp_path, sub):
    path, ratings = _bag(tmp_path, sub)
    _refused(
        tmp_path,
        [path],
        ratings,
        _mapping(goal={"topic": "/people"}),
        "topic /people has type people_msgs/msg/People",
        "geometry_msgs/msg/PoseStamped",
    )


def test_tf_chain_never_connects(tmp_path, sub):
    path, ratings = _bag(tmp_path, sub)
    _refused(
        tmp_path,
        [path],
        ratings,
        _mapping(robot={"tf": {"parent": "map", "child": "base_footprint"}}),
        "no chain of /tf and /tf_static transforms connects map to base_footprint",
        "base_link",
    )


def test_window_with_no_human_message(tmp_path, sub):
    path, ratings = _bag(tmp_path, sub)
    r = pd.read_csv(ratings)
    r.loc[1, "start"] = 5000.0  # far past the recording
    r.to_csv(ratings, index=False)
    text = _refused(
        tmp_path,
        [path],
        ratings,
        _mapping(),
        "no human message inside the window",
        "no robot message inside the window",
    )
    assert sub.sample_id.unique()[1] in text


def test_gap_over_the_limit(tmp_path, sub):
    def drop_some_people(items):
        people = [i for i, it in enumerate(items) if it[0] == "/people"]
        gone = set(people[10:14])  # 4 frames of window 0: a 1 s gap
        return [it for i, it in enumerate(items) if i not in gone]

    path, ratings = _bag(tmp_path, sub, edit=drop_some_people)
    _refused(
        tmp_path,
        [path],
        ratings,
        _mapping(),
        "gap longer than time.max_gap_s=0.3",
        sub.sample_id.iloc[0],
    )


def test_time_going_backwards(tmp_path, sub):
    m = messages_for("mcap")

    def backwards(items):
        people = [i for i, it in enumerate(items) if it[0] == "/people"]
        i = people[20]
        topic, typ, log_ns, msg = items[i]
        items[i] = (
            topic,
            typ,
            log_ns,
            m.people(log_ns - 5_000_000_000, [("human", 0.0, 0.0, 0.0)]),
        )
        return items

    path, ratings = _bag(tmp_path, sub, edit=backwards)
    _refused(tmp_path, [path], ratings, _mapping(), "time goes backwards")


def test_ratings_row_naming_an_unknown_bag(tmp_path, sub):
    path, ratings = _bag(tmp_path, sub)
    r = pd.read_csv(ratings)
    r.loc[2, "bag"] = "other_run"
    r.to_csv(ratings, index=False)
    _refused(
        tmp_path, [path], ratings, _mapping(), "names bag 'other_run', which was not given", "row 2"
    )


def test_ratings_outside_the_scale(tmp_path, sub):
    path, ratings = _bag(tmp_path, sub)
    r = pd.read_csv(ratings)
    r.loc[0, "competence"] = 7
    r.loc[1, "intention"] = 0
    r.to_csv(ratings, index=False)
    _refused(
        tmp_path,
        [path],
        ratings,
        _mapping(),
        "rating 7 is outside the scale",
        "rating 0 is outside the scale",
        "column competence",
        "column intention",
    )


def test_unknown_mapping_key_gets_a_hint(tmp_path):
    doc = copy.deepcopy(MAPPING)
    doc["pedestrian"] = doc.pop("pedestrians")
    doc["time"]["max_gap"] = 0.2
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(CausalNavError) as err:
        parse_mapping(tmp_path / "m.yaml")
    text = str(err.value)
    assert "unknown key 'pedestrian'" in text and "Did you mean 'pedestrians'?" in text
    assert "unknown key 'max_gap' in time. Did you mean 'max_gap_s'?" in text


def test_every_problem_is_listed_together(tmp_path, sub):
    path, ratings = _bag(tmp_path, sub)
    r = pd.read_csv(ratings, dtype=str)
    r.loc[0, "competence"] = "9"
    r.loc[1, "start"] = "soon"
    r.to_csv(ratings, index=False)
    r.loc[2, "end"] = "inf"
    r.to_csv(ratings, index=False)
    text = _refused(
        tmp_path,
        [path],
        ratings,
        _mapping(),
        "rating 9",
        "'soon' is not a finite number",
        "'inf' is not a finite number",
    )
    assert "problems found" in text


def test_person_topic_needs_a_name(tmp_path, sub):
    path, ratings = _bag(tmp_path, sub)
    _refused(
        tmp_path,
        [path],
        ratings,
        _mapping(human={"topic": "/people"}, pedestrians={}),
        "/people is people_msgs/People: give human.name",
    )


def test_pose_limit_refuses_a_huge_recording(tmp_path, sub, monkeypatch):
    path, ratings = _bag(tmp_path, sub)
    monkeypatch.setenv("CAUSALNAV_MAX_RECORDING_POSES", "100")
    _refused(
        tmp_path,
        [path],
        ratings,
        _mapping(),
        "CAUSALNAV_MAX_RECORDING_POSES",
        "above the limit of 100 poses",
    )


def test_table_row_limit(tmp_path, monkeypatch):
    from causalnav.data.recordings import import_table

    pd.DataFrame({"t": [0.0, 0.2, 0.4], "id": ["r"] * 3, "x": [0.0] * 3, "y": [0.0] * 3}).to_csv(
        tmp_path / "t.csv", index=False
    )
    pd.DataFrame(
        [{"participant_id": "P", "sample_id": "S", "start": 0.0, "gx": 0.0, "gy": 0.0}]
    ).to_csv(tmp_path / "r.csv", index=False)
    monkeypatch.setenv("CAUSALNAV_MAX_RECORDING_POSES", "2")
    with pytest.raises(CausalNavError) as err:
        import_table(
            tmp_path / "t.csv",
            tmp_path / "r.csv",
            {"robot": {"id": "r"}, "human": {"id": "h"}, "goal": {"columns": ["gx", "gy"]}},
            tmp_path / "out",
        )
    assert "CAUSALNAV_MAX_RECORDING_POSES" in str(err.value)
    assert not (tmp_path / "out").exists()


def test_table_with_a_goal_topic_has_no_goal(tmp_path):
    """A tracker table has no goal track: with goal.topic instead of goal.columns every
    window is refused for want of a goal (it crashed on the missing track before)."""
    from causalnav.data.recordings import import_table

    t = np.arange(0.0, 10.0, 0.1)
    pd.DataFrame(
        {
            "t": np.r_[t, t],
            "id": ["r"] * len(t) + ["h"] * len(t),
            "x": np.r_[t, t - 1.0],
            "y": 0.0,
            "theta": 0.0,
        }
    ).to_csv(tmp_path / "t.csv", index=False)
    pd.DataFrame(
        [{"participant_id": "P", "sample_id": "S", "start": 0.5, "competence": 4, "intention": 4}]
    ).to_csv(tmp_path / "r.csv", index=False)
    with pytest.raises(CausalNavError) as err:
        import_table(
            tmp_path / "t.csv",
            tmp_path / "r.csv",
            {
                "robot": {"id": "r"},
                "human": {"id": "h"},
                "goal": {"topic": "/goal"},
                "time": {"ratings": "relative"},
            },
            tmp_path / "out",
        )
    assert "[file t.csv, sample S] no goal received" in str(err.value)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("fmt", ["ros1", "mcap", "sqlite3"])
def test_bytes_overwritten_inside_a_bag(tmp_path, sub, fmt):
    """64 random bytes in the middle of the file: refused with a problem (which one depends
    on what they hit), never a traceback."""
    path, ratings = _bag(tmp_path, sub, fmt=fmt)
    target = (
        path if fmt == "ros1" else next(p for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
    )
    rng = np.random.default_rng(0)
    data = bytearray(target.read_bytes())
    i = len(data) // 2
    data[i : i + 64] = rng.integers(0, 256, 64, dtype=np.uint8).tobytes()
    target.write_bytes(bytes(data))
    _refused(tmp_path, [path], ratings, _mapping(), "problem")


def test_ratings_sheet_without_rows(tmp_path, sub):
    path, ratings = _bag(tmp_path, sub)
    pd.read_csv(ratings).iloc[:0].to_csv(ratings, index=False)
    _refused(tmp_path, [path], ratings, _mapping(), "header but no rows")
