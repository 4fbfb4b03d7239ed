"""A counterfactual as a plan a robot's stack loads: ROS 2 MCAP / sqlite3, ROS 1 bag, CSV.

The plan is the trajectory the dashboard animates (the accepted, feasible and -- where
needed -- repaired counterfactual), as the robot would execute it, in the bundle's world
frame (docs/export.md, "Plans"):

* timed poses ``(t, x, y, theta)`` at the bundle's frame times;
* velocity commands per frame interval, the body-frame twist ``(v, v_lateral, omega)`` that
  carries each pose exactly to the next (the SE(2) logarithm of the relative pose, divided by
  the interval): integrated with the SE(2) exponential they give the path back to rounding.
  The synthesis moves the robot along the line to the goal whatever its heading, so a plan
  generally needs sideways motion (``v_lateral``): a holonomic base executes it as it is; a
  differential-drive base following ``(v, omega)`` alone drifts by
  :attr:`Plan.unicycle_drift` (reported, never hidden).

Bags are written with rosbags' own writers (no ROS install), topics:

=================================  ==========================  =================================
topic                              type                        what
=================================  ==========================  =================================
``/causalnav/plan``                ``nav_msgs/Path``           the whole plan, once, at its start
``/causalnav/plan/pose``           ``geometry_msgs/PoseStamped``  one pose per frame, at its time
``/causalnav/plan/cmd_vel``        ``geometry_msgs/Twist``     the command for each interval
``/causalnav/original/path``       ``nav_msgs/Path``           the recorded robot, for comparison
``/causalnav/original/pose``       ``geometry_msgs/PoseStamped``  the recorded robot per frame
=================================  ==========================  =================================

Every header's ``frame_id`` is :data:`FRAME_ID` (``"world"``, the bundle's frame; pass
another with ``frame_id=``). Times are the window's seconds, plus ``start_time``.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import write_text_atomic
from ..exceptions import ConfigError
from ..geometry import wrap_angle

__all__ = [
    "PLAN_FORMATS",
    "FRAME_ID",
    "TOPICS",
    "Plan",
    "plan_of",
    "write_plan",
    "plan_format",
    "integrate_twists",
]

#: Plan file extensions and what they hold.
PLAN_FORMATS = {
    ".mcap": "ROS 2 bag, MCAP storage",
    ".db3": "ROS 2 bag, sqlite3 storage",
    ".bag": "ROS 1 bag",
    ".csv": "CSV: t, x, y, theta, v, omega, v_lateral",
}

#: The frame every pose is in: the bundle's world frame.
FRAME_ID = "world"

TOPICS = {
    "path": "/causalnav/plan",
    "pose": "/causalnav/plan/pose",
    "cmd_vel": "/causalnav/plan/cmd_vel",
    "original_path": "/causalnav/original/path",
    "original_pose": "/causalnav/original/pose",
}


@dataclass(frozen=True, eq=False)
class Plan:
    """Timed poses and the velocity commands between them.

    Attributes
    ----------
    sample_id : str
    t : ndarray of shape (m,), seconds
    x, y, theta : ndarray of shape (m,), world metres / radians
    v, v_lateral, omega : ndarray of shape (m,)
        The body-frame twist held from frame ``i`` to ``i + 1`` (m/s, m/s, rad/s); the last
        entry is zero (stop).
    original : ndarray of shape (m, 3)
        The recorded robot's poses, for comparison.
    repaired : bool
        The plan's path was moved around walls or people (the behaviour kept).
    """

    sample_id: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    v_lateral: np.ndarray
    omega: np.ndarray
    original: np.ndarray
    repaired: bool = False

    @property
    def unicycle_drift(self) -> float:
        """How far (metres) a differential-drive base ends up from the plan at worst when it
        follows ``(v, omega)`` alone, ignoring ``v_lateral``."""
        px, py, _ = integrate_twists(
            self.t, (self.x[0], self.y[0], self.theta[0]), self.v, np.zeros_like(self.v), self.omega
        )
        return float(np.max(np.hypot(px - self.x, py - self.y)))

    def table(self):
        """The CSV table: ``t, x, y, theta, v, omega, v_lateral``."""
        import pandas as pd

        return pd.DataFrame(
            {
                "t": self.t,
                "x": self.x,
                "y": self.y,
                "theta": self.theta,
                "v": self.v,
                "omega": self.omega,
                "v_lateral": self.v_lateral,
            }
        )


def _twists(t, x, y, theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body-frame twists carrying each pose exactly to the next (SE(2) log / dt)."""
    dt = np.diff(t)
    c, s = np.cos(theta[:-1]), np.sin(theta[:-1])
    gx, gy = np.diff(x), np.diff(y)
    bx, by = c * gx + s * gy, -s * gx + c * gy  # the step in the body frame
    a = wrap_angle(np.diff(theta))
    small = np.abs(a) < 1e-9
    safe = np.where(small, 1.0, a)
    # V(a)^-1 for V = [[sin a, -(1 - cos a)], [1 - cos a, sin a]] / a
    half = safe / 2.0
    cot = np.where(small, 0.0, half / np.tan(np.where(small, 1.0, half)))
    ux = np.where(small, bx, cot * bx + half * by)
    uy = np.where(small, by, -half * bx + cot * by)
    v, vl, w = ux / dt, uy / dt, a / dt
    return np.r_[v, 0.0], np.r_[vl, 0.0], np.r_[w, 0.0]


def integrate_twists(t, start, v, v_lateral, omega) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses from a start pose and body-frame twists held over each interval (SE(2) exp).

    Parameters
    ----------
    t : array_like of shape (m,), seconds
    start : (x, y, theta)
    v, v_lateral, omega : array_like of shape (m,)
        Twist ``i`` is held from ``t[i]`` to ``t[i + 1]`` (the last one is unused).

    Returns
    -------
    x, y, theta : ndarray of shape (m,)
    """
    t = np.asarray(t, float)
    x, y, th = [float(start[0])], [float(start[1])], [float(start[2])]
    for i, dt in enumerate(np.diff(t)):
        a = omega[i] * dt
        bx, by = v[i] * dt, v_lateral[i] * dt
        if abs(a) < 1e-9:
            sx, sy = bx, by
        else:
            sa, ca = math.sin(a), math.cos(a)
            sx = (sa * bx - (1 - ca) * by) / a
            sy = ((1 - ca) * bx + sa * by) / a
        c, s = math.cos(th[-1]), math.sin(th[-1])
        x.append(x[-1] + c * sx - s * sy)
        y.append(y[-1] + s * sx + c * sy)
        th.append(float(wrap_angle(th[-1] + a)))
    return np.array(x), np.array(y), np.array(th)


def plan_of(counterfactual) -> Plan:
    """The plan of a :class:`~causalnav.search.trajectory.Counterfactual` (its frames)."""
    f = counterfactual.frames
    t = f["t"].to_numpy(float)
    x, y = f["robot_x"].to_numpy(float), f["robot_y"].to_numpy(float)
    theta = wrap_angle(f["robot_theta"].to_numpy(float))
    v, vl, w = _twists(t, x, y, theta)
    o = counterfactual.original
    original = o[["robot_x", "robot_y", "robot_theta"]].to_numpy(float)
    return Plan(
        sample_id=str(counterfactual.sample_id),
        t=t,
        x=x,
        y=y,
        theta=theta,
        v=v,
        v_lateral=vl,
        omega=w,
        original=original,
        repaired=bool(getattr(counterfactual, "repaired", False)),
    )


def plan_format(path: str | os.PathLike) -> str:
    """The plan format of ``path``'s extension, or a ConfigError listing the choices."""
    ext = os.path.splitext(str(path))[1].lower()
    if ext not in PLAN_FORMATS:
        choices = "; ".join(f"{k} ({v})" for k, v in PLAN_FORMATS.items())
        raise ConfigError(
            f"plan file {str(path)!r}: unknown extension {ext or '(none)'}; "
            f"expected one of {choices}.",
            params=("out",),
        )
    return ext


def write_plan(
    plan: Plan, path: str | os.PathLike, *, frame_id: str = FRAME_ID, start_time: float = 0.0
) -> Path:
    """Write ``plan`` to ``path``; the format follows the extension (:data:`PLAN_FORMATS`).

    The file appears only when complete (written in a temporary folder, then moved).
    """
    ext = plan_format(path)
    path = Path(path)
    if ext == ".csv":
        write_text_atomic(path, plan.table().to_csv(index=False, float_format="%.9g"))
        return path
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=".plan-") as tmp:
        made = _write_bag(plan, Path(tmp), ext, frame_id, float(start_time))
        os.replace(made, path)
    return path


def _write_bag(plan: Plan, tmp: Path, ext: str, frame_id: str, start: float) -> Path:
    from rosbags.typesys import Stores, get_typestore

    ros1 = ext == ".bag"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    messages = list(_messages(plan, store, frame_id, start, ros1))
    if ros1:
        from rosbags.rosbag1 import Writer as Writer1

        out = tmp / "plan.bag"
        with Writer1(out) as writer:
            conns = {
                topic: writer.add_connection(topic, msgtype, typestore=store)
                for topic, msgtype in _topic_types()
            }
            for topic, stamp, msg in messages:
                writer.write(
                    conns[topic], stamp, store.serialize_ros1(msg, dict(_topic_types())[topic])
                )
        return out
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if ext == ".mcap" else StoragePlugin.SQLITE3
    folder = tmp / "plan"
    with Writer(folder, version=9, storage_plugin=plugin) as writer:
        conns = {
            topic: writer.add_connection(topic, msgtype, typestore=store)
            for topic, msgtype in _topic_types()
        }
        for topic, stamp, msg in messages:
            writer.write(conns[topic], stamp, store.serialize_cdr(msg, dict(_topic_types())[topic]))
    made = [p for p in folder.iterdir() if p.suffix == ext]
    return made[0]


def _topic_types() -> list[tuple[str, str]]:
    return [
        (TOPICS["path"], "nav_msgs/msg/Path"),
        (TOPICS["pose"], "geometry_msgs/msg/PoseStamped"),
        (TOPICS["cmd_vel"], "geometry_msgs/msg/Twist"),
        (TOPICS["original_path"], "nav_msgs/msg/Path"),
        (TOPICS["original_pose"], "geometry_msgs/msg/PoseStamped"),
    ]


def _messages(plan: Plan, store, frame_id: str, start: float, ros1: bool):
    """(topic, bag time in ns, message) in time order."""
    T = store.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    Pose, PoseStamped = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/PoseStamped"]
    Point, Quat = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    Twist, Vector3 = T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/Vector3"]
    Path_ = T["nav_msgs/msg/Path"]

    def header(ns: int, seq: int):
        stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        return (
            Header(seq=seq, stamp=stamp, frame_id=frame_id)
            if ros1
            else Header(stamp=stamp, frame_id=frame_id)
        )

    def pose(ns, seq, x, y, th):
        return PoseStamped(
            header=header(ns, seq),
            pose=Pose(
                position=Point(x=float(x), y=float(y), z=0.0),
                orientation=Quat(x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2)),
            ),
        )

    ns = [int(round((start + ti) * 1e9)) for ti in plan.t]
    planned = [
        pose(n, i, x, y, th) for i, (n, x, y, th) in enumerate(zip(ns, plan.x, plan.y, plan.theta))
    ]
    recorded = [pose(n, i, *p) for i, (n, p) in enumerate(zip(ns, plan.original))]
    yield TOPICS["path"], ns[0], Path_(header=header(ns[0], 0), poses=planned)
    yield TOPICS["original_path"], ns[0], Path_(header=header(ns[0], 0), poses=recorded)
    for i, n in enumerate(ns):
        yield TOPICS["pose"], n, planned[i]
        yield TOPICS["original_pose"], n, recorded[i]
        yield (
            TOPICS["cmd_vel"],
            n,
            Twist(
                linear=Vector3(x=float(plan.v[i]), y=float(plan.v_lateral[i]), z=0.0),
                angular=Vector3(x=0.0, y=0.0, z=float(plan.omega[i])),
            ),
        )
