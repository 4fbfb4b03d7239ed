"""Bundle samples written as a ROS bag with rosbags' own writers: the other direction of
the importer, to replay a bundle in ROS tools, and what the round-trip tests and the
tutorial (``docs/recordings.md``) import.

The robot is written as TF (``map -> odom`` in /tf_static, ``odom -> base_link`` in /tf),
the human and pedestrians as ``people_msgs/People`` (velocity a unit vector along the
heading, so the heading rule gives it back), the goal as ``PoseStamped`` 0.5 s before each
window, and the scene's map as ``nav_msgs/OccupancyGrid``. Header stamps are the bundle's
frame times (window ``i`` starts at ``BASE_S + i * SPACING_S`` seconds); receive times
are later by a seeded jitter of up to 3 ms.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..._random import check_random_state
from .tracks import compose, invert
from .types import typestore

__all__ = [
    "FORMATS",
    "SAMPLE_MAPPING",
    "MessageBuilder",
    "messages_for",
    "window_messages",
    "write_bag",
    "bag_path",
    "ratings_frame",
    "write_samples_bag",
]

BASE_S = 1000.0
SPACING_S = 10.0
ODOM = (1.5, -2.0, 0.4)  # map -> odom, a non-trivial static transform
FORMATS = ("ros1", "sqlite3", "mcap")
_NS = 1_000_000_000


class MessageBuilder:
    """rosbags message objects for one typestore (headers, poses, TF, People, grids)."""

    def __init__(self, ts):
        self.ts = ts
        T = ts.types
        self.Time = T["builtin_interfaces/msg/Time"]
        self.Header = T["std_msgs/msg/Header"]
        self.T = T

    def header(self, ns: int, frame: str = "map", seq: int = 0):
        t = self.Time(sec=ns // _NS, nanosec=ns % _NS)
        if "seq" in [f[0] for f in self.ts.fielddefs["std_msgs/msg/Header"][1]]:
            return self.Header(seq=seq, stamp=t, frame_id=frame)
        return self.Header(stamp=t, frame_id=frame)

    def quat(self, yaw: float):
        return self.T["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
        )

    def point(self, x, y, z=0.0):
        return self.T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z))

    def tf(self, items):
        """items: (ns, parent, child, x, y, yaw)."""
        T = self.T
        trs = [
            T["geometry_msgs/msg/TransformStamped"](
                header=self.header(ns, parent),
                child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=0.0),
                    rotation=self.quat(th),
                ),
            )
            for ns, parent, child, x, y, th in items
        ]
        return T["tf2_msgs/msg/TFMessage"](transforms=trs)

    def people(self, ns, persons):
        """persons: (name, x, y, theta)."""
        P = self.T["people_msgs/msg/Person"]
        out = [
            P(
                name=name,
                position=self.point(x, y),
                velocity=self.point(math.cos(th), math.sin(th)),
                reliability=1.0,
                tagnames=[],
                tags=[],
            )
            for name, x, y, th in persons
        ]
        return self.T["people_msgs/msg/People"](header=self.header(ns), people=out)

    def pose_stamped(self, ns, x, y, th=0.0):
        T = self.T
        return T["geometry_msgs/msg/PoseStamped"](
            header=self.header(ns),
            pose=T["geometry_msgs/msg/Pose"](position=self.point(x, y), orientation=self.quat(th)),
        )

    def grid(self, ns, occupancy_map):
        T = self.T
        occ = np.asarray(occupancy_map.occupancy)[::-1]  # OccupancyGrid row 0 is the bottom
        h, w = occ.shape
        ox, oy, oyaw = occupancy_map.origin
        info = T["nav_msgs/msg/MapMetaData"](
            map_load_time=self.Time(sec=0, nanosec=0),
            resolution=float(occupancy_map.resolution),
            width=w,
            height=h,
            origin=T["geometry_msgs/msg/Pose"](
                position=self.point(ox, oy), orientation=self.quat(oyaw)
            ),
        )
        return T["nav_msgs/msg/OccupancyGrid"](
            header=self.header(ns), info=info, data=occ.astype(np.int8).ravel()
        )


def window_messages(
    episodes: pd.DataFrame, m: MessageBuilder, rng, scene_map=None, times: str = "exact"
):
    """Yield ``(topic, msgtype, log_ns, msg)`` for the samples of ``episodes`` in time order.

    ``times="exact"``: stamps at the bundle's frame times; else the frames are taken as
    they are (the caller built them at its own times, in ``t``).
    """
    out = []
    base = round(BASE_S * _NS)
    out.append(
        (
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            base - _NS,
            m.tf([(base - _NS, "map", "odom", *ODOM)]),
        )
    )
    if scene_map is not None:
        out.append(
            ("/map", "nav_msgs/msg/OccupancyGrid", base - _NS, m.grid(base - _NS, scene_map))
        )
    agents = sorted(
        {c[6:-2] for c in episodes.columns if c.startswith("agent_") and c.endswith("_x")}
    )
    for i, (_sid, s) in enumerate(episodes.groupby("sample_id", sort=False)):
        start = base + round(i * SPACING_S * _NS)
        g = s.iloc[0]
        out.append(
            (
                "/move_base_simple/goal",
                "geometry_msgs/msg/PoseStamped",
                start - _NS // 2,
                m.pose_stamped(start - _NS // 2, g.goal_x, g.goal_y),
            )
        )
        odom = invert(tuple(np.array([v]) for v in ODOM))
        row: Any  # float columns (pandas-stubs types a row's fields as any scalar)
        for row in s.itertuples(index=False):
            ns = start + round(row.t * _NS)
            rx, ry, rth = (
                float(a[0])
                for a in compose(
                    odom,
                    (np.array([row.robot_x]), np.array([row.robot_y]), np.array([row.robot_theta])),
                )
            )
            jitter = int(rng.integers(0, 3_000_000))
            out.append(
                (
                    "/tf",
                    "tf2_msgs/msg/TFMessage",
                    ns + jitter,
                    m.tf([(ns, "odom", "base_link", rx, ry, rth)]),
                )
            )
            persons = [("human", row.human_x, row.human_y, row.human_theta)]
            for k in agents:
                x = getattr(row, f"agent_{k}_x")
                if not math.isnan(x):
                    persons.append(
                        (k, x, getattr(row, f"agent_{k}_y"), getattr(row, f"agent_{k}_theta"))
                    )
            out.append(
                ("/people", "people_msgs/msg/People", ns + jitter + 1000, m.people(ns, persons))
            )
    out.sort(key=lambda item: item[2])
    return out


def write_bag(path: Path, fmt: str, items) -> Path:
    """Write ``(topic, msgtype, log_ns, msg)`` items with rosbags' writer for ``fmt``."""
    ts = typestore(1 if fmt == "ros1" else 2)
    writer: Writer1 | Writer2
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer as Writer1

        writer, serialize = Writer1(path), ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
        writer, serialize = Writer2(path, version=9, storage_plugin=plugin), ts.serialize_cdr
    with writer:
        conns = {}
        for topic, msgtype, log_ns, msg in items:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], log_ns, serialize(msg, msgtype))
    return path


def bag_path(folder: Path, name: str, fmt: str) -> Path:
    """``name.bag`` for ROS 1, a folder ``name`` for ROS 2."""
    return folder / (f"{name}.bag" if fmt == "ros1" else name)


def messages_for(fmt: str) -> MessageBuilder:
    """A MessageBuilder for a storage format (``"ros1"``, ``"sqlite3"`` or ``"mcap"``)."""
    return MessageBuilder(typestore(1 if fmt == "ros1" else 2))


def ratings_frame(episodes: pd.DataFrame, bag: str) -> pd.DataFrame:
    """The ratings sheet of the windows :func:`window_messages` wrote (absolute starts)."""
    rows = []
    for i, (sid, s) in enumerate(episodes.groupby("sample_id", sort=False)):
        g = s.iloc[0]
        rows.append(
            {
                "participant_id": g.participant_id,
                "sample_id": sid,
                "bag": bag,
                "start": BASE_S + i * SPACING_S,
                "competence": int(g.competence),
                "intention": int(g.intention),
                "surprise": int(g.surprise),
            }
        )
    return pd.DataFrame(rows)


#: The mapping that reads what :func:`window_messages` writes.
SAMPLE_MAPPING = {
    "robot": {"tf": {"parent": "map", "child": "base_link"}},
    "human": {"topic": "/people", "name": "human"},
    "pedestrians": {"topic": "/people"},
    "goal": {"topic": "/move_base_simple/goal"},
    "map": {"topic": "/map", "scene": "warehouse_a"},
    "time": {"source": "header", "ratings": "absolute", "max_gap_s": 0.3},
    "bundle": {"name": "example_run", "window_s": 8.0, "rate_hz": 5.0},
}


def write_samples_bag(
    episodes: pd.DataFrame,
    folder: str | os.PathLike,
    name: str = "run",
    fmt: str = "mcap",
    scene_map=None,
    random_state=0,
) -> Path:
    """Write the samples of ``episodes`` as one bag, with its ratings sheet and mapping.

    Parameters
    ----------
    episodes : DataFrame
        Bundle rows (``Bundle.episodes`` or a selection of its samples).
    folder : path
        Receives the bag (``name.bag`` or a ROS 2 folder ``name``), ``ratings.csv`` and
        ``mapping.yaml``.
    fmt : {"ros1", "sqlite3", "mcap"}
    scene_map : OccupancyMap, optional
        Published once on /map.
    random_state : int or Generator
        Seeds the receive-time jitter.

    Returns
    -------
    Path
        The bag.
    """
    import yaml

    if fmt not in FORMATS:
        from ...exceptions import ConfigError

        raise ConfigError(f"fmt={fmt!r}: expected one of {', '.join(FORMATS)}.", params=("fmt",))
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = check_random_state(random_state)
    items = window_messages(episodes, messages_for(fmt), rng, scene_map)
    path = write_bag(bag_path(folder, name, fmt), fmt, items)
    ratings_frame(episodes, path.name).to_csv(folder / "ratings.csv", index=False)
    mapping = dict(SAMPLE_MAPPING)
    if scene_map is None:
        mapping.pop("map")
    (folder / "mapping.yaml").write_text(yaml.safe_dump(mapping, sort_keys=False))
    return path
