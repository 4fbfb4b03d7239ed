"""What each supported message type contributes: planar poses, people, agents, transforms,
occupancy grids. Pure functions of one deserialized rosbags message.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "POSE_TYPES",
    "PEOPLE",
    "AGENTS",
    "TF",
    "GRID",
    "GOAL_TYPES",
    "stamp_ns",
    "yaw",
    "pose_of",
    "people_of",
    "agents_of",
    "transforms_of",
    "grid_of",
]

ODOMETRY = "nav_msgs/msg/Odometry"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COV = "geometry_msgs/msg/PoseWithCovarianceStamped"
POSE_TYPES = (ODOMETRY, POSE_STAMPED, POSE_COV)
GOAL_TYPES = (POSE_STAMPED,)
PEOPLE = "people_msgs/msg/People"
AGENTS = "pedsim_msgs/msg/AgentStates"
TF = "tf2_msgs/msg/TFMessage"
GRID = "nav_msgs/msg/OccupancyGrid"

#: map_saver's thresholds (ROS navigation): >= 65 occupied, 0..25 free, else unknown.
_OCCUPIED_AT, _FREE_UP_TO = 65, 25


def stamp_ns(stamp) -> int:
    """A ``builtin_interfaces/Time`` (ROS 1 and ROS 2 alike in rosbags) in nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def yaw(q) -> float:
    """The heading (rotation about z) of a quaternion, radians."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_of(msg, msgtype: str) -> tuple[int, float, float, float]:
    """``(stamp_ns, x, y, theta)`` of an Odometry, PoseStamped or PoseWithCovarianceStamped."""
    pose = msg.pose if msgtype == POSE_STAMPED else msg.pose.pose
    p = pose.position
    return stamp_ns(msg.header.stamp), float(p.x), float(p.y), yaw(pose.orientation)


def people_of(msg) -> list[tuple[str, float, float, float, float]]:
    """``(name, x, y, vx, vy)`` of every person of a ``people_msgs/People``."""
    return [
        (
            str(p.name),
            float(p.position.x),
            float(p.position.y),
            float(p.velocity.x),
            float(p.velocity.y),
        )
        for p in msg.people
    ]


def agents_of(msg) -> list[tuple[str, int, float, float, float, float, float]]:
    """``(id, type, x, y, theta, vx, vy)`` of every agent of ``pedsim_msgs/AgentStates``;
    theta is NaN where the orientation is not set (a zero quaternion)."""
    out = []
    for a in msg.agent_states:
        q = a.pose.orientation
        set_ = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w > 0.25
        out.append(
            (
                str(a.id),
                int(a.type),
                float(a.pose.position.x),
                float(a.pose.position.y),
                yaw(q) if set_ else math.nan,
                float(a.twist.linear.x),
                float(a.twist.linear.y),
            )
        )
    return out


def transforms_of(msg) -> list[tuple[str, str, int, float, float, float]]:
    """``(parent, child, stamp_ns, x, y, yaw)`` of every transform of a TFMessage."""
    out = []
    for tr in msg.transforms:
        t = tr.transform.translation
        out.append(
            (
                tr.header.frame_id.lstrip("/"),
                tr.child_frame_id.lstrip("/"),
                stamp_ns(tr.header.stamp),
                float(t.x),
                float(t.y),
                yaw(tr.transform.rotation),
            )
        )
    return out


def grid_of(msg):
    """An OccupancyGrid as ``(grid (H, W) of 100/0/-1, row 0 = top; resolution; origin)``,
    thresholded as map_saver saves it."""
    info = msg.info
    data = np.asarray(msg.data, dtype=np.int16).reshape(int(info.height), int(info.width))
    grid = np.full(data.shape, -1, dtype=np.int16)
    grid[(data >= 0) & (data <= _FREE_UP_TO)] = 0
    grid[data >= _OCCUPIED_AT] = 100
    o = info.origin
    # resolution is a float32 in the message: its shortest decimal, as map_saver writes it
    resolution = float(str(np.float32(info.resolution)))
    return grid[::-1], resolution, (float(o.position.x), float(o.position.y), yaw(o.orientation))
