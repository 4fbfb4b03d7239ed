"""Opening a recording with rosbags: ROS 1 ``.bag``, ROS 2 bag folders (sqlite3 or MCAP)
and bare ``.db3`` / ``.mcap`` files, with every failure turned into a :class:`Problem`.
"""

from __future__ import annotations

import contextlib
import difflib
import os
from collections.abc import Iterator
from pathlib import Path

from ...exceptions import BundleError, Problem
from .types import typestore

__all__ = ["bag_name", "open_bag", "normalise_type", "check_topics"]


def bag_name(path: str | os.PathLike) -> str:
    """The name a ratings sheet uses for a bag: its file or folder name."""
    return Path(path).name or str(path)


def normalise_type(msgtype: str) -> str:
    """``nav_msgs/Odometry`` and ``nav_msgs/msg/Odometry`` -> ``nav_msgs/msg/Odometry``."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else msgtype


def _first_line(err: BaseException) -> str:
    text = " ".join(str(a) for a in err.args) if err.args else type(err).__name__
    line = text.strip().splitlines()[0] if text.strip() else type(err).__name__
    return line if len(line) <= 160 else line[:157] + "..."


def _refusal(path: Path, err: BaseException) -> Problem:
    what = _first_line(err)
    if "Could not parse" in what:
        why = (
            "rosbags cannot parse a message definition stored in it (a bag with service "
            "events, or a definition rosbags does not support)"
        )
    else:
        why = f"rosbags cannot read it ({type(err).__name__}: {what})"
    return Problem(
        f"cannot read {path} as a recording: {why}. Expected a ROS 1 .bag file, "
        f"a ROS 2 bag folder (with metadata.yaml) or a .db3/.mcap file written by "
        f"a ROS recorder; if it is one, it may be truncated or corrupt (a ROS 1 "
        f"bag whose recorder was killed needs 'rosbag reindex').",
        file=bag_name(path),
    )


@contextlib.contextmanager
def open_bag(path: str | os.PathLike) -> Iterator:
    """An open ``rosbags.highlevel.AnyReader`` for one recording.

    Raises
    ------
    BundleError
        The path is missing, is not a recording, or rosbags cannot read it (no traceback:
        the message names the file and says why).
    """
    from rosbags.highlevel import AnyReader

    p = Path(path)
    if not p.exists():
        raise BundleError(
            [
                Problem(
                    f"no such file or folder: {p}. Expected a ROS 1 .bag, a "
                    f"ROS 2 bag folder or a .db3/.mcap file.",
                    file=bag_name(p),
                )
            ],
            source=str(p),
        )
    ros = 1 if p.suffix == ".bag" else 2
    try:
        reader = AnyReader([p], default_typestore=typestore(ros))
        reader.open()
    except Exception as err:  # rosbags raises many kinds for a broken file
        raise BundleError([_refusal(p, err)], source=str(p)) from None
    try:
        yield reader
    finally:
        with contextlib.suppress(Exception):
            reader.close()


def check_topics(
    reader, wanted: dict[str, tuple[str, ...]], bag: str, problems: list[Problem]
) -> dict[str, list]:
    """The connections of each wanted topic whose type is one of the allowed ones.

    ``wanted`` maps a topic to the message types it may have; a missing topic (with the
    closest names the bag has) or another type is a problem.
    """
    found: dict[str, list] = {}
    have = {c.topic for c in reader.connections}
    for topic, types in wanted.items():
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            close = difflib.get_close_matches(topic, sorted(have), n=3, cutoff=0.5)
            hint = f" Did you mean {', '.join(close)}?" if close else ""
            problems.append(
                Problem(
                    f"topic {topic} is not in the recording.{hint} It has "
                    f"{', '.join(sorted(have)) or 'no topics'}; run "
                    f"'import bag BAG --list' to see them.",
                    file=bag,
                )
            )
            continue
        bad = sorted({c.msgtype for c in conns if normalise_type(c.msgtype) not in types})
        if bad:
            problems.append(
                Problem(
                    f"topic {topic} has type {', '.join(bad)}; the mapping "
                    f"needs {' or '.join(types)} there.",
                    file=bag,
                )
            )
            continue
        found[topic] = conns
    return found
