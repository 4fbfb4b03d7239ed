"""``list_topics`` on bags written by ROS 2's own recorder, the refusal of the one rosbags
cannot parse, and the shipped message definitions (causalnav.data.recordings)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from recordings_support import MAPPING, bag_path, messages_for, window_messages, write_bag

from causalnav.data.recordings import list_topics, parse_mapping, shipped_definitions
from causalnav.data.recordings.types import typestore
from causalnav.exceptions import CausalNavError

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "real"
RECORDED = REAL / "rosbag2_recorded"
UPSTREAM = REAL / "ros_msgs"
SHIPPED = ROOT / "causalnav" / "data" / "recordings" / "msgs"

needs_recorded = pytest.mark.skipif(
    not RECORDED.is_dir(), reason=f"{RECORDED} (real rosbag2 recordings) is absent"
)


@needs_recorded
@pytest.mark.parametrize("folder", ["sqlite3_cdr_test", "mcap_cdr_test"])
def test_lists_recorder_bags(folder):
    listing = list_topics(RECORDED / folder)
    by = {t.topic: t for t in listing.topics}
    meta = yaml.safe_load((RECORDED / folder / "metadata.yaml").read_text())
    counts = {
        t["topic_metadata"]["name"]: t["message_count"]
        for t in meta["rosbag2_bagfile_information"]["topics_with_message_count"]
    }
    assert {t: by[t].count for t in by} == counts
    assert by["/test_topic"].msgtype == "test_msgs/msg/BasicTypes"
    assert by["/array_topic"].rate_hz > 0 and by["/array_topic"].end_s > 0
    assert "suggested mapping" in str(listing)


@needs_recorded
def test_talker_folder_counts_come_from_the_metadata():
    """rosbags yields none of this recorder bag's messages through its metadata.yaml (the
    topic ids differ); the listing says so instead of reporting zero messages."""
    listing = list_topics(RECORDED / "sqlite3_talker")
    by = {t.topic: t for t in listing.topics}
    assert by["/topic"].count == 10 and by["/rosout"].count == 10
    assert listing.notes and "fewer messages than the bag's metadata" in listing.notes[0]
    bare = list_topics(RECORDED / "mcap_talker" / "talker.mcap")
    assert {t.topic: t.count for t in bare.topics}["/topic"] == 10 and not bare.notes


@needs_recorded
def test_service_event_bag_is_refused_clearly():
    with pytest.raises(CausalNavError) as err:
        list_topics(RECORDED / "mcap_bag_with_topics_and_service_events")
    text = str(err.value)
    assert "rosbags cannot parse a message definition" in text and "service" in text
    assert "Traceback" not in text and len(text) < 1200


def test_shipped_definitions_equal_upstream():
    if not UPSTREAM.is_dir():
        pytest.skip(f"{UPSTREAM} (upstream definitions) is absent")
    upstream = sorted(p.relative_to(UPSTREAM) for p in UPSTREAM.rglob("*") if p.is_file())
    shipped = sorted(p.relative_to(SHIPPED) for p in SHIPPED.rglob("*") if p.is_file())
    assert shipped == upstream
    for rel in upstream:
        assert (SHIPPED / rel).read_bytes() == (UPSTREAM / rel).read_bytes(), rel
    assert "people_msgs/msg/People" in shipped_definitions()


def test_pyproject_ships_every_definition_file():
    """pip install (not only the checkout) gets the .msg files and their attribution."""
    import tomllib
    from pathlib import PurePosixPath

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    patterns = config["tool"]["setuptools"]["package-data"]["causalnav.data.recordings"]
    for path in SHIPPED.rglob("*"):
        if path.is_file():
            rel = str(path.relative_to(SHIPPED.parent))
            assert any(PurePosixPath(rel).match(pat) for pat in patterns), rel  # no **


@pytest.mark.parametrize("ros", [1, 2])
def test_typestores_know_the_shipped_types(ros):
    store = typestore(ros)
    for name in ("people_msgs/msg/People", "pedsim_msgs/msg/AgentStates", "tf2_msgs/msg/TFMessage"):
        assert name in store.fielddefs


@pytest.mark.parametrize("fmt", ["ros1", "sqlite3", "mcap"])
def test_suggested_mapping_of_a_people_bag_parses(tmp_path, fmt):
    from causalnav.data.bundle import load_bundle

    e = load_bundle("assets/robot_following_sim").episodes
    sub = e[e.sample_id == e.sample_id.iloc[0]]
    path = write_bag(
        bag_path(tmp_path, "run", fmt),
        fmt,
        window_messages(sub, messages_for(fmt), np.random.default_rng(0)),
    )
    listing = list_topics(path)
    by = {t.topic: t for t in listing.topics}
    assert by["/tf"].count == len(sub) and math.isclose(by["/tf"].rate_hz, 5.0, rel_tol=0.02)
    mapping = parse_mapping(yaml.safe_load(listing.suggested_mapping))
    assert (mapping.robot.parent, mapping.robot.child) == ("map", "base_link")
    assert mapping.human.topic == "/people" and mapping.human.name == "human"
    assert mapping.goal_topic == MAPPING["goal"]["topic"]
