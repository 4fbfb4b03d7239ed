"""Plans a robot's stack loads (causalnav.export.plan; docs/export.md, "Plans").

Each format is written with rosbags' own writers and read back with rosbags, the MCAP file
also with the independent ``mcap`` reader; the poses must equal the synthesized trajectory
and the Twist commands must integrate back to it."""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pandas as pd
import pytest
from cf_support import default_assets

from causalnav import explain_sample, synthesize
from causalnav.cli import main
from causalnav.exceptions import ConfigError
from causalnav.export.plan import PLAN_FORMATS, TOPICS, integrate_twists, plan_of, write_plan

SAMPLE = "P10_S43"
MODEL, BUNDLE = "assets/robot_following_sim.model.json", "assets/robot_following_sim"
#: The documented bound on Twist integration (docs/export.md): rounding only.
INTEGRATION_BOUND = 1e-9


@pytest.fixture(scope="module")
def cf():
    bundle, model = default_assets()
    return synthesize(model, bundle, SAMPLE, explain_sample(model, bundle, SAMPLE))


def _yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def _read_rosbags(path):
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, reader.deserialize(raw, conn.msgtype)))
    return out


def _poses(msgs):
    return np.array(
        [[m.pose.position.x, m.pose.position.y, _yaw(m.pose.orientation)] for m in msgs]
    )


@pytest.mark.parametrize("ext", [".mcap", ".db3", ".bag"])
def test_bag_plans_read_back_with_rosbags(tmp_path, cf, ext):
    p = plan_of(cf)
    path = write_plan(p, tmp_path / f"plan{ext}")
    got = _read_rosbags(path)
    assert set(got) == set(TOPICS.values())
    f = cf.frames
    want = np.c_[f.robot_x, f.robot_y, f.robot_theta]
    timed = [m for _, m in got[TOPICS["pose"]]]
    assert len(timed) == len(f)
    poses = _poses(timed)
    assert np.abs(poses[:, :2] - want[:, :2]).max() < 1e-12
    assert np.abs(np.angle(np.exp(1j * (poses[:, 2] - want[:, 2])))).max() < 1e-12
    assert {m.header.frame_id for m in timed} == {"world"}
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in timed])
    assert np.allclose(stamps, f.t, atol=1e-9)
    ((_, path_msg),) = got[TOPICS["path"]]
    assert np.allclose(_poses(path_msg.poses), poses)
    original = _poses([m for _, m in got[TOPICS["original_pose"]]])
    assert np.allclose(original[:, :2], cf.original[["robot_x", "robot_y"]].to_numpy())
    twists = [m for _, m in got[TOPICS["cmd_vel"]]]
    v = np.array([m.linear.x for m in twists])
    vl = np.array([m.linear.y for m in twists])
    w = np.array([m.angular.z for m in twists])
    x, y, th = integrate_twists(f.t.to_numpy(), poses[0], v, vl, w)
    assert np.hypot(x - poses[:, 0], y - poses[:, 1]).max() < INTEGRATION_BOUND
    assert np.abs(np.angle(np.exp(1j * (th - poses[:, 2])))).max() < INTEGRATION_BOUND


def test_mcap_plan_reads_with_the_mcap_package(tmp_path, cf):
    """A second, independent reader of the MCAP container (the CDR payload decoded by
    rosbags)."""
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    path = write_plan(plan_of(cf), tmp_path / "plan.mcap")
    store = get_typestore(Stores.ROS2_HUMBLE)
    topics, poses = {}, []
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages():
            topics[channel.topic] = schema.name
            if channel.topic == TOPICS["pose"]:
                msg = store.deserialize_cdr(message.data, "geometry_msgs/msg/PoseStamped")
                poses.append((message.log_time, msg.pose.position.x, msg.pose.position.y))
    assert topics[TOPICS["path"]] == "nav_msgs/msg/Path"
    assert topics[TOPICS["cmd_vel"]] == "geometry_msgs/msg/Twist"
    got = np.array([(x, y) for _, x, y in sorted(poses)])
    assert np.abs(got - cf.frames[["robot_x", "robot_y"]].to_numpy()).max() < 1e-12


def test_csv_plan(tmp_path, cf):
    p = plan_of(cf)
    table = pd.read_csv(write_plan(p, tmp_path / "plan.csv"))
    assert list(table.columns) == ["t", "x", "y", "theta", "v", "omega", "v_lateral"]
    assert np.allclose(table[["x", "y"]], cf.frames[["robot_x", "robot_y"]], atol=1e-6)
    x, y, _ = integrate_twists(
        table.t, (table.x[0], table.y[0], table.theta[0]), table.v, table.v_lateral, table.omega
    )
    assert np.hypot(x - table.x, y - table.y).max() < 1e-5  # 9 significant digits
    # a differential-drive base ignoring v_lateral drifts: reported, and really that much
    xd, yd, _ = integrate_twists(p.t, (p.x[0], p.y[0], p.theta[0]), p.v, 0 * p.v, p.omega)
    assert p.unicycle_drift == pytest.approx(np.hypot(xd - p.x, yd - p.y).max())


def test_twists_of_a_pure_rotation_and_a_straight_line():
    """Hand-worked: a robot turning on the spot, then driving straight ahead."""
    from causalnav.export.plan import _twists

    t = np.array([0.0, 1.0, 2.0])
    v, vl, w = _twists(
        t, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.0]), np.array([math.pi / 2, 0.0, 0.0])
    )
    assert np.allclose(w, [-math.pi / 2, 0.0, 0.0]) and np.allclose(v[:2], [0.0, 1.0])
    assert np.allclose(vl, 0.0)
    x, y, th = integrate_twists(t, (0.0, 0.0, math.pi / 2), v, vl, w)
    assert (
        np.allclose(x, [0, 0, 1]) and np.allclose(y, 0.0) and np.allclose(th, [math.pi / 2, 0, 0])
    )


def test_unknown_plan_extension_names_the_choices(tmp_path, cf):
    with pytest.raises(ConfigError, match=r"\.mcap.*\.db3.*\.bag.*\.csv"):
        write_plan(plan_of(cf), tmp_path / "plan.yaml")


@pytest.mark.parametrize("ext", sorted(PLAN_FORMATS))
def test_render_writes_a_plan(tmp_path, ext, capsys):
    out = tmp_path / f"plan{ext}"
    assert main(["render", MODEL, BUNDLE, "--sample", SAMPLE, "--out", str(out)]) == 0
    assert out.is_file() and out.stat().st_size > 0
    assert "the plan of sample" in capsys.readouterr().err


def test_render_refuses_a_wrong_plan_extension_and_frame_options(tmp_path, capsys):
    assert (
        main(["render", MODEL, BUNDLE, "--sample", SAMPLE, "--out", str(tmp_path / "plan.rosbag")])
        == 2
    )
    err = capsys.readouterr().err
    assert ".mcap" in err and ".bag" in err and "Traceback" not in err
    assert (
        main(
            [
                "render",
                MODEL,
                BUNDLE,
                "--sample",
                SAMPLE,
                "--out",
                str(tmp_path / "plan.csv"),
                "--fps",
                "5",
            ]
        )
        == 2
    )
    assert "does not apply to a plan" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_explanation_bundle_holds_the_plan(tmp_path, capsys):
    out = tmp_path / "x.zip"
    assert (
        main(
            [
                "explain",
                MODEL,
                BUNDLE,
                "--sample",
                SAMPLE,
                "--bundle-out",
                str(out),
                "--no-gif",
                "--formats",
                "none",
            ]
        )
        == 0
    )
    with zipfile.ZipFile(out) as zf:
        names = set(zf.namelist())
        assert {"plan.csv", "plan.mcap"} <= names
        (tmp_path / "p.mcap").write_bytes(zf.read("plan.mcap"))
    got = _read_rosbags(tmp_path / "p.mcap")
    assert len(got[TOPICS["pose"]]) == 41


def test_ros1_plan_reads_with_debians_rosbag(tmp_path, cf):
    """A second, independent ROS 1 reader: Debian's rosbag (the real ROS 1 library, under
    the system Python). Skips where ROS 1 is not installed, except in CI."""
    import json
    import os
    import subprocess

    probe = subprocess.run(["/usr/bin/python3", "-c", "import rosbag"], capture_output=True)
    if probe.returncode:
        if os.environ.get("CI"):
            pytest.fail("CI must have Debian's python3-rosbag (.ci/run installs it)")
        pytest.skip("Debian's python3-rosbag is not installed")
    path = write_plan(plan_of(cf), tmp_path / "plan.bag")
    script = (
        "import json, sys, rosbag\n"
        "out = []\n"
        "for topic, msg, t in rosbag.Bag(sys.argv[1]).read_messages("
        "topics=['/causalnav/plan/pose']):\n"
        "    out.append([msg.header.stamp.to_sec(), msg.pose.position.x, "
        "msg.pose.position.y, msg.header.frame_id])\n"
        "print(json.dumps(out))\n"
    )
    run = subprocess.run(
        ["/usr/bin/python3", "-c", script, str(path)],
        capture_output=True,
        text=True,
        env={"PATH": "/usr/bin:/bin"},
    )
    assert run.returncode == 0, run.stderr[-2000:]
    got = json.loads(run.stdout)
    assert len(got) == len(cf.frames) and {g[3] for g in got} == {"world"}
    xy = np.array([g[1:3] for g in got])
    assert np.abs(xy - cf.frames[["robot_x", "robot_y"]].to_numpy()).max() < 1e-12
    assert np.allclose([g[0] for g in got], cf.frames["t"], atol=1e-9)


def test_sqlite3_plan_reads_with_the_sqlite3_module(tmp_path, cf):
    """The ROS 2 sqlite3 file opened with Python's own sqlite3 (rosbag2's schema: topics,
    messages), the CDR payloads decoded by rosbags' typestore."""
    import sqlite3

    from rosbags.typesys import Stores, get_typestore

    path = write_plan(plan_of(cf), tmp_path / "plan.db3")
    store = get_typestore(Stores.ROS2_HUMBLE)
    with sqlite3.connect(path) as db:
        topics = dict(db.execute("SELECT name, type FROM topics").fetchall())
        rows = db.execute(
            "SELECT m.timestamp, m.data FROM messages m JOIN topics t ON "
            "m.topic_id = t.id WHERE t.name = ? ORDER BY m.timestamp",
            (TOPICS["pose"],),
        ).fetchall()
    assert topics[TOPICS["cmd_vel"]] == "geometry_msgs/msg/Twist"
    poses = [
        store.deserialize_cdr(bytes(data), "geometry_msgs/msg/PoseStamped") for _, data in rows
    ]
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in poses])
    assert np.abs(xy - cf.frames[["robot_x", "robot_y"]].to_numpy()).max() < 1e-12
