"""A bag recorded by real ROS 1 tooling (Debian's roscore, rospy and ``rosbag record``),
imported by causalnav and compared with what was published (docs/recordings.md).

A rospy node publishes a short following run on a loopback roscore -- the robot as TF
``map -> odom -> base_link``, the follower and a pedestrian as ``people_msgs/People``, the
goal as ``PoseStamped`` -- with header stamps on an exact 10 Hz grid and motion linear in
time, so the 5 Hz bundle frames are known exactly. ``rosbag record`` is stopped with SIGINT
so that it indexes the bag. Debian packages: python3-rospy python3-rosbag python3-roslaunch
python3-tf2-msgs python3-geometry-msgs (``.ci/run`` installs them); without them the test
skips, except in CI, where it fails.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SYSTEM_PYTHON = "/usr/bin/python3"  # Debian's, which has rospy (a venv's may not)
MSGS = ROOT / "causalnav" / "data" / "recordings" / "msgs"
LIVE_NODE = ROOT / "docs" / "scripts" / "ros1_live_timeline.py"
MODEL = ROOT / "assets" / "robot_following_sim.model.json"


def _ros_missing() -> str | None:
    for tool in ("roscore", "rosbag"):
        if shutil.which(tool) is None:
            return (
                f"{tool} not found (apt-get install python3-rospy python3-rosbag "
                "python3-roslaunch python3-tf2-msgs python3-geometry-msgs)"
            )
    probe = subprocess.run(
        [SYSTEM_PYTHON, "-c", "import rospy, genpy.dynamic, tf2_msgs.msg"],
        capture_output=True,
        text=True,
    )
    if probe.returncode:
        return f"{SYSTEM_PYTHON} cannot import rospy: {probe.stderr.strip()[-200:]}"
    return None


MISSING = _ros_missing()
# In CI (.ci/run installs ROS 1) a missing ROS is a failure of the fixture, never a skip.
if MISSING and not os.environ.get("CI"):
    pytestmark = pytest.mark.skip(reason=f"ROS 1 not installed here: {MISSING}")

RATE_HZ = 10.0
DURATION_S = 11.0
T0 = 1_700_000_000.0  # the stamps' origin (wall-clock-like, so tools treat them as times)

PUBLISHER = textwrap.dedent('''
    """Publish a short following run with exact stamps; write what was published."""
    import json, math, sys, time

    import genpy.dynamic
    import rospy
    from geometry_msgs.msg import PoseStamped, TransformStamped
    from tf2_msgs.msg import TFMessage

    definition, out, rate, duration, t0 = sys.argv[1], sys.argv[2], float(sys.argv[3]), \\
        float(sys.argv[4]), float(sys.argv[5])
    types = genpy.dynamic.generate_dynamic("people_msgs/People", open(definition).read())
    People, Person = types["people_msgs/People"], types["people_msgs/Person"]
    Point = types["geometry_msgs/Point"]

    rospy.init_node("causalnav_following_run", disable_signals=True)
    pub_tf = rospy.Publisher("/tf", TFMessage, queue_size=1000)
    pub_static = rospy.Publisher("/tf_static", TFMessage, queue_size=10, latch=True)
    pub_people = rospy.Publisher("/people", People, queue_size=1000)
    pub_goal = rospy.Publisher("/move_base_simple/goal", PoseStamped, queue_size=10,
                               latch=True)
    time.sleep(2.0)  # let rosbag record subscribe

    def stamp(t):
        return rospy.Time.from_sec(t0 + t)

    def robot(t):   # map -> base_link: linear motion, turning at a constant rate
        return 1.0 + 0.3 * t, 2.0 + 0.1 * t, 0.2 + 0.05 * t

    def human(t):
        return 0.2 + 0.3 * t, 1.5 + 0.1 * t

    def walker(t):
        return 6.0 - 0.8 * t, 4.0

    odom = TransformStamped()  # map -> odom: a fixed offset, on /tf_static
    odom.header.frame_id, odom.child_frame_id = "map", "odom"
    odom.header.stamp = stamp(0.0)
    odom.transform.translation.x, odom.transform.translation.y = 0.5, -0.25
    odom.transform.rotation.w = 1.0
    pub_static.publish(TFMessage(transforms=[odom]))
    goal = PoseStamped()
    goal.header.frame_id, goal.header.stamp = "map", stamp(0.0)
    goal.pose.position.x, goal.pose.position.y, goal.pose.orientation.w = 8.0, 3.5, 1.0
    pub_goal.publish(goal)

    sent = []
    n = int(duration * rate) + 1
    start = time.time()
    for k in range(n):
        t = k / rate
        x, y, th = robot(t)
        tr = TransformStamped()
        tr.header.frame_id, tr.child_frame_id, tr.header.stamp = "odom", "base_link", stamp(t)
        tr.transform.translation.x, tr.transform.translation.y = x - 0.5, y + 0.25
        tr.transform.rotation.z, tr.transform.rotation.w = math.sin(th / 2), math.cos(th / 2)
        pub_tf.publish(TFMessage(transforms=[tr]))
        hx, hy = human(t)
        wx, wy = walker(t)
        msg = People()
        msg.header.frame_id, msg.header.stamp = "map", stamp(t)
        msg.people = [Person(name="human", position=Point(hx, hy, 0.0),
                             velocity=Point(0.3, 0.1, 0.0), reliability=1.0, tagnames=[],
                             tags=[]),
                      Person(name="walker7", position=Point(wx, wy, 0.0),
                             velocity=Point(-0.8, 0.0, 0.0), reliability=1.0, tagnames=[],
                             tags=[])]
        pub_people.publish(msg)
        sent.append({"t": t, "robot": [x, y, th], "human": [hx, hy], "walker": [wx, wy]})
        time.sleep(max(0.0, start + (k + 1) / rate - time.time()))
    time.sleep(1.0)  # let the recorder write the last messages
    json.dump(sent, open(out, "w"))
''')


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _definition(tmp: Path) -> Path:
    """people_msgs/People with every type it uses, as ROS 1 bags and genpy write it."""
    sep = "\n" + "=" * 80 + "\n"
    parts = [
        (MSGS / "people_msgs" / "msg" / "People.msg").read_text().strip(),
        "MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id",
        "MSG: people_msgs/Person\n"
        + (MSGS / "people_msgs" / "msg" / "Person.msg").read_text().strip(),
        "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z",
    ]
    path = tmp / "People.full.msg"
    path.write_text(sep.join(parts) + "\n")
    return path


def _stop(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 20.0) -> None:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """(bag path, what was published): a run recorded by ``rosbag record``."""
    if MISSING:
        pytest.fail(f"ROS 1 is needed in CI (.ci/run installs it): {MISSING}")
    tmp = tmp_path_factory.mktemp("ros1")
    port = _free_port()
    env = {
        **os.environ,
        "ROS_MASTER_URI": f"http://127.0.0.1:{port}",
        "ROS_HOSTNAME": "127.0.0.1",
        "ROS_HOME": str(tmp / "ros_home"),
        "ROS_LOG_DIR": str(tmp / "ros_log"),
        "PYTHONPATH": "",
    }
    env.pop("VIRTUAL_ENV", None)
    env["PATH"] = "/usr/bin:/bin"
    log = open(tmp / "roscore.log", "w")
    core = subprocess.Popen(
        ["roscore", "-p", str(port)],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    procs = [core]
    try:
        deadline = time.time() + 30
        while time.time() < deadline:
            probe = subprocess.run(
                ["rosparam", "get", "/rosdistro"], env=env, capture_output=True, text=True
            )
            if probe.returncode == 0:
                break
            time.sleep(0.5)
        else:
            pytest.fail(f"roscore did not start: {(tmp / 'roscore.log').read_text()[-500:]}")
        bag = tmp / "run.bag"
        # the live node (the venv's Python, with Debian's rospy found by the script)
        live = subprocess.Popen(
            [sys.executable, str(LIVE_NODE), str(MODEL)],
            env=env,
            cwd=ROOT,
            stdout=open(tmp / "live.log", "w"),
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        procs.append(live)
        rec = subprocess.Popen(
            [
                "rosbag",
                "record",
                "-O",
                str(bag),
                "/tf",
                "/tf_static",
                "/people",
                "/move_base_simple/goal",
                "/causalnav/perception",
                "__name:=recorder",
            ],
            env=env,
            cwd=tmp,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        procs.append(rec)
        script = tmp / "publish.py"
        script.write_text(PUBLISHER)
        sent_file = tmp / "sent.json"
        pub = subprocess.run(
            [
                SYSTEM_PYTHON,
                str(script),
                str(_definition(tmp)),
                str(sent_file),
                str(RATE_HZ),
                str(DURATION_S),
                str(T0),
            ],
            env=env,
            capture_output=True,
            text=True,
            timeout=90,
        )
        assert pub.returncode == 0, pub.stderr[-2000:]
        time.sleep(2.0)  # the live node's last predictions reach the recorder
        assert live.poll() is None, (tmp / "live.log").read_text()[-2000:]
        _stop(rec)  # SIGINT: the recorder indexes the bag and renames run.bag.active
        deadline = time.time() + 20
        while not bag.exists() and time.time() < deadline:
            time.sleep(0.2)
        assert bag.exists(), list(tmp.iterdir())
        return bag, json.loads(sent_file.read_text())
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
                try:
                    p.wait(15)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
        log.close()


MAPPING = """\
robot:
  tf: {parent: map, child: base_link}
human:
  topic: /people
  name: human
pedestrians:
  topic: /people
goal:
  topic: /move_base_simple/goal
time:
  source: header
  ratings: absolute
bundle:
  name: ros1_recorded
"""


def test_rosbag_record_output_lists_and_imports(recorded, tmp_path):
    from causalnav.data.recordings import import_bags, list_topics

    bag, sent = recorded
    listing = list_topics(bag)
    text = str(listing)
    for topic in ("/tf", "/tf_static", "/people", "/move_base_simple/goal"):
        assert topic in text
    start = T0 + 1.0
    (tmp_path / "ratings.csv").write_text(
        "participant_id,sample_id,bag,start,competence,intention\n"
        f"p1,w1,{bag.name},{start:.3f},4,2\n"
    )
    (tmp_path / "mapping.yaml").write_text(MAPPING)
    bundle = import_bags([bag], tmp_path / "ratings.csv", tmp_path / "mapping.yaml")
    ep = bundle.sample("w1")
    assert len(ep) == 41 and float(ep["t"].iloc[-1]) == pytest.approx(8.0)
    assert ep["competence"].iloc[0] == 4 and ep["intention"].iloc[0] == 2
    # what was published, on the bundle's 5 Hz grid (motion is linear in time: exact)
    t = ep["t"].to_numpy(float) + 1.0
    want = np.array([[1.0 + 0.3 * s, 2.0 + 0.1 * s, 0.2 + 0.05 * s] for s in t])
    got = ep[["robot_x", "robot_y", "robot_theta"]].to_numpy(float)
    assert np.abs(got - want).max() < 1e-6
    human = ep[["human_x", "human_y"]].to_numpy(float)
    assert np.abs(human - np.c_[0.2 + 0.3 * t, 1.5 + 0.1 * t]).max() < 1e-6
    # the follower's heading from its velocity (people_msgs/Person has no orientation)
    assert np.allclose(ep["human_theta"], np.arctan2(0.1, 0.3), atol=1e-6)
    assert np.allclose(ep[["goal_x", "goal_y"]].to_numpy(float), [8.0, 3.5])
    walkers = [c for c in ep.columns if c.startswith("agent_") and c.endswith("_x")]
    assert len(walkers) == 1
    assert np.abs(ep[walkers[0]].to_numpy(float) - (6.0 - 0.8 * t)).max() < 1e-6
    assert len(sent) == int(DURATION_S * RATE_HZ) + 1


def test_the_live_node_publishes_the_timeline_of_the_last_window(recorded):
    """docs/scripts/ros1_live_timeline.py, run against the same roscore, published one
    prediction per second of stamps; each equals predict_latest on the poses it had."""
    import pandas as pd
    from rosbags.highlevel import AnyReader

    from causalnav import load_model
    from causalnav.model.timeline import predict_latest

    bag, sent = recorded
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/causalnav/perception"]
        assert conns, "the live node published nothing"
        got = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    # the first window ends 8 s after the first complete frame; then one per second
    assert len(got) >= int(DURATION_S - 8.0)
    model = load_model(MODEL)
    rows = [
        {
            "t": T0 + s["t"],
            "robot_x": s["robot"][0],
            "robot_y": s["robot"][1],
            "robot_theta": s["robot"][2],
            "goal_x": 8.0,
            "goal_y": 3.5,
            "human_x": s["human"][0],
            "human_y": s["human"][1],
            "human_theta": np.arctan2(0.1, 0.3),
        }
        for s in sent
    ]
    table = pd.DataFrame(rows)
    ends = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got]
    assert np.all(np.diff(ends) > 0.99)
    for m, end in zip(got, ends):
        window = table[(table.t <= end + 1e-6) & (table.t >= end - 9.0 - 1e-6)]
        want = predict_latest(model, window.reset_index(drop=True))
        assert 0.0 <= m.point.x <= 1.0
        assert m.point.x == pytest.approx(float(want.p_competence[0]), abs=1e-6)
        assert m.point.y == pytest.approx(float(want.p_intention[0]), abs=1e-6)
