"""Import throughput against rosbags' own read-and-deserialize (causalnav.data.recordings).

    python benchmarks/import_bench.py [--minutes 30] [--repeats 3] [--format mcap]

Generates a bag of a following run (``--minutes`` long; odometry on /odom and TF
``odom -> base_link`` on /tf at 50 Hz, ``map -> odom`` on /tf_static, ``people_msgs/People``
with the human and three pedestrians on /people at 10 Hz, a goal every 60 s) with rosbags'
writer, and a ratings sheet of back-to-back 8-s windows over the whole run. Then, in this
process and in turn ``--repeats`` times:

* **baseline**: ``AnyReader`` over the connections the import reads (/tf, /tf_static,
  /people, /goal_pose), every message deserialized and nothing else;
* **import**: ``import_bags`` of the same bag and sheet (robot from TF, human and
  pedestrians from /people), up to the validated Bundle (nothing written).

Prints the best time of each, the ratio import / baseline (target <= 1.5) and the peak
memory the import adds (tracemalloc, Python allocations).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from causalnav.data.recordings import import_bags  # noqa: E402
from causalnav.data.recordings.writer import bag_path, messages_for, write_bag  # noqa: E402

S = 1_000_000_000
MAPPING = {
    "robot": {"tf": {"parent": "map", "child": "base_link"}},
    "human": {"topic": "/people", "name": "human"},
    "pedestrians": {"topic": "/people"},
    "goal": {"topic": "/goal_pose"},
    "time": {"source": "header", "ratings": "relative"},
    "bundle": {"name": "bench"},
}
READ_TOPICS = ("/tf", "/tf_static", "/people", "/goal_pose")


def _odometry(m, ns, x, y, th):
    T = m.T
    v3 = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    return T["nav_msgs/msg/Odometry"](
        header=m.header(ns, "odom"),
        child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](position=m.point(x, y), orientation=m.quat(th)),
            covariance=np.zeros(36),
        ),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=v3, angular=v3), covariance=np.zeros(36)
        ),
    )


def _items(minutes: float, m):
    """The run's messages in time order (a generator: the bag is never held in memory)."""
    t0 = 100 * S
    yield "/tf_static", "tf2_msgs/msg/TFMessage", t0, m.tf([(t0, "map", "odom", 0, 0, 0)])
    n = int(minutes * 60 * 50)
    for i in range(n):
        t = i / 50
        ns = t0 + i * (S // 50)
        x, y, th = 3 * math.cos(0.05 * t), 3 * math.sin(0.05 * t), 0.05 * t + math.pi / 2
        if i % 3000 == 0:
            yield "/goal_pose", "geometry_msgs/msg/PoseStamped", ns, m.pose_stamped(ns, -x, -y)
        yield "/odom", "nav_msgs/msg/Odometry", ns, _odometry(m, ns, x, y, th)
        yield "/tf", "tf2_msgs/msg/TFMessage", ns, m.tf([(ns, "odom", "base_link", x, y, th)])
        if i % 5 == 0:
            persons = [("human", 1.2 * x, 1.2 * y, th)] + [
                (f"p{k}", x + k, y - k, th + k) for k in range(1, 4)
            ]
            yield "/people", "people_msgs/msg/People", ns, m.people(ns, persons)


def make_bag(folder: Path, minutes: float, fmt: str) -> tuple[Path, Path]:
    path = write_bag(bag_path(folder, "run", fmt), fmt, _items(minutes, messages_for(fmt)))
    starts = np.arange(0.0, minutes * 60 - 8.5, 8.0)
    pd.DataFrame(
        {
            "participant_id": [f"P{i % 10}" for i in range(len(starts))],
            "sample_id": [f"S{i}" for i in range(len(starts))],
            "bag": path.name,
            "start": starts,
            "competence": 3,
            "intention": 4,
        }
    ).to_csv(folder / "ratings.csv", index=False)
    return path, folder / "ratings.csv"


def baseline(path: Path) -> int:
    from rosbags.highlevel import AnyReader

    from causalnav.data.recordings.types import typestore

    n = 0
    ros = 1 if path.suffix == ".bag" else 2
    with AnyReader([path], default_typestore=typestore(ros)) as reader:
        conns = [c for c in reader.connections if c.topic in READ_TOPICS]
        for conn, _, raw in reader.messages(connections=conns):
            reader.deserialize(raw, conn.msgtype)
            n += 1
    return n


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--format", choices=("ros1", "sqlite3", "mcap"), default="mcap")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        path, ratings = make_bag(Path(tmp), args.minutes, args.format)
        size = sum(f.stat().st_size for f in Path(tmp).rglob("*") if f.is_file())
        print(
            f"bag: {args.minutes:g} min, {args.format}, {size / 2**20:.1f} MiB, written in "
            f"{time.perf_counter() - start:.1f} s"
        )
        base, imp = [], []
        for _ in range(args.repeats):
            t = time.perf_counter()
            n = baseline(path)
            base.append(time.perf_counter() - t)
            t = time.perf_counter()
            bundle = import_bags([path], ratings, MAPPING)
            imp.append(time.perf_counter() - t)
        tracemalloc.start()
        import_bags([path], ratings, MAPPING)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    print(
        f"baseline (rosbags read + deserialize, {n} messages): best {min(base):.2f} s "
        f"of {', '.join(f'{b:.2f}' for b in base)}"
    )
    print(
        f"import_bags ({len(bundle.sample_ids)} windows): best {min(imp):.2f} s of "
        f"{', '.join(f'{b:.2f}' for b in imp)}"
    )
    print(f"ratio import / baseline: {min(imp) / min(base):.2f} (target <= 1.5)")
    print(
        f"peak Python memory during one import: {peak / 2**20:.1f} MiB (bag {size / 2**20:.1f} MiB)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
