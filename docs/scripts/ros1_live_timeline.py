"""A ROS 1 node that predicts, live, how the robot is perceived (docs/timeline.md, "Live").

It listens to TF (the robot as the frame chain world -> ... -> robot), a ``people_msgs/People``
topic (the follower by name) and the goal (``PoseStamped``), keeps the last window of poses
and, every ``--step`` seconds of stamps, publishes P(competence) and P(intention) of the
window that ends at the newest pose, as ``geometry_msgs/PointStamped`` on ``--out``
(``point.x`` = P(competence), ``point.y`` = P(intention), ``header.stamp`` = the window's end,
``header.frame_id`` = the model's name). The prediction is
:func:`causalnav.model.timeline.predict_latest`, the same code as ``predict --timeline``.

    python docs/scripts/ros1_live_timeline.py assets/robot_following_sim.model.json \\
        [--world map] [--robot base_link] [--people /people] [--human human] \\
        [--goal /move_base_simple/goal] [--step 1.0] [--out /causalnav/perception]

Run it with the Python that has causalnav; Debian's rospy (``python3-rospy``, pure Python)
is found in ``/usr/lib/python3/dist-packages`` when it is not importable otherwise. Tested
against a real roscore in ``tests/test_ros1_recorded.py``. A sketch for a lab to adapt
(ROS 2 would use rclpy the same way), not a hardened node: it assumes the follower and the
robot are stamped on one clock and takes TF as planar (x, y, yaw).
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # causalnav from the checkout
try:
    import rospy  # noqa: F401
except ImportError:  # a venv beside Debian's ROS 1
    sys.path.append("/usr/lib/python3/dist-packages")

import genpy.dynamic  # noqa: E402
import pandas as pd  # noqa: E402
import rospy  # noqa: E402
from geometry_msgs.msg import PointStamped, PoseStamped  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402

from causalnav import load_model  # noqa: E402
from causalnav.model.timeline import predict_latest  # noqa: E402


def yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def compose(a, b):
    ax, ay, at = a
    bx, by, bt = b
    c, s = math.cos(at), math.sin(at)
    return ax + c * bx - s * by, ay + s * bx + c * by, at + bt


class LivePerception:
    """The node's state: the latest transforms, the follower and goal by stamp, the window."""

    def __init__(self, model, world: str, robot: str, human: str, step: float):
        self.model, self.world, self.robot, self.human, self.step = model, world, robot, human, step
        self.window = float(model.discretizer_.window_s_)
        self.edges: dict[str, tuple[str, tuple]] = {}  # child -> (parent, planar pose)
        self.robot_at: dict[int, tuple] = {}  # stamp (ns) -> robot pose in the world
        self.human_at: dict[int, tuple] = {}
        self.goal = None
        self.rows: collections.deque = collections.deque()
        self.next_end = None

    def world_pose(self, frame: str):
        pose, seen = (0.0, 0.0, 0.0), set()
        while frame != self.world:
            if frame in seen or frame not in self.edges:
                return None
            seen.add(frame)
            parent, edge = self.edges[frame]
            pose = compose(edge, pose)
            frame = parent
        return pose

    def on_tf(self, msg) -> None:
        for tr in msg.transforms:
            t = tr.transform
            child = tr.child_frame_id.lstrip("/")
            self.edges[child] = (
                tr.header.frame_id.lstrip("/"),
                (t.translation.x, t.translation.y, yaw(t.rotation)),
            )
            if child == self.robot:
                pose = self.world_pose(self.robot)
                if pose is not None:
                    self.robot_at[tr.header.stamp.to_nsec()] = pose
                    self.join(tr.header.stamp.to_nsec())

    def on_people(self, msg) -> None:
        for person in msg.people:
            if person.name == self.human:
                v = person.velocity
                heading = math.atan2(v.y, v.x) if (v.x or v.y) else float("nan")
                self.human_at[msg.header.stamp.to_nsec()] = (
                    person.position.x,
                    person.position.y,
                    heading,
                )
                self.join(msg.header.stamp.to_nsec())

    def on_goal(self, msg) -> None:
        self.goal = (msg.pose.position.x, msg.pose.position.y)

    def join(self, ns: int):
        """A frame once the robot and the follower share a stamp (and a goal is known)."""
        if ns not in self.robot_at or ns not in self.human_at or self.goal is None:
            return None
        (rx, ry, rt), (hx, hy, ht) = self.robot_at.pop(ns), self.human_at.pop(ns)
        self.rows.append(
            {
                "t": ns * 1e-9,
                "robot_x": rx,
                "robot_y": ry,
                "robot_theta": rt,
                "goal_x": self.goal[0],
                "goal_y": self.goal[1],
                "human_x": hx,
                "human_y": hy,
                "human_theta": ht if ht == ht else 0.0,
            }
        )
        while self.rows and self.rows[-1]["t"] - self.rows[0]["t"] > self.window + 1.0:
            self.rows.popleft()
        return None

    def predict(self):
        end = self.rows[-1]["t"]
        if end - self.rows[0]["t"] < self.window - 1e-9:
            return None
        if self.next_end is not None and end < self.next_end - 1e-9:
            return None
        self.next_end = end + self.step
        tl = predict_latest(self.model, pd.DataFrame(list(self.rows)))
        out = PointStamped()
        out.header.stamp = rospy.Time.from_sec(end)
        out.header.frame_id = str(self.model.data_.get("name", "model"))
        out.point.x, out.point.y = float(tl.p_competence[0]), float(tl.p_intention[0])
        return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model", help="model written by train")
    p.add_argument("--world", default="map")
    p.add_argument("--robot", default="base_link")
    p.add_argument("--people", default="/people")
    p.add_argument("--human", default="human", help="the follower's name in People")
    p.add_argument("--goal", default="/move_base_simple/goal")
    p.add_argument("--step", type=float, default=1.0)
    p.add_argument("--out", default="/causalnav/perception")
    args = p.parse_args(rospy.myargv(argv or sys.argv)[1:])
    node = LivePerception(load_model(args.model), args.world, args.robot, args.human, args.step)
    rospy.init_node("causalnav_live_perception")
    pub = rospy.Publisher(args.out, PointStamped, queue_size=100)
    people_types: dict = {}

    def on_people(raw) -> None:  # people_msgs is in no Debian package: decode by definition
        header = raw._connection_header
        kind = header["type"]
        if kind not in people_types:
            people_types[kind] = genpy.dynamic.generate_dynamic(kind, header["message_definition"])[
                kind
            ]
        node.on_people(people_types[kind]().deserialize(raw._buff))
        flush()

    def flush() -> None:
        while node.rows and (msg := node.predict()) is not None:
            pub.publish(msg)

    def on_tf(msg) -> None:
        node.on_tf(msg)
        flush()

    rospy.Subscriber("/tf", TFMessage, on_tf, queue_size=1000)
    rospy.Subscriber("/tf_static", TFMessage, on_tf, queue_size=10)
    rospy.Subscriber(args.people, rospy.AnyMsg, on_people, queue_size=1000)
    rospy.Subscriber(args.goal, PoseStamped, node.on_goal, queue_size=10)
    rospy.spin()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
