"""Message types rosbags does not know: the shipped ``people_msgs`` / ``pedsim_msgs``
definitions (``msgs/``, copied unchanged from upstream; ``msgs/README.md`` says from where)
and ``tf2_msgs/msg/TFMessage`` for ROS 1, registered into a fresh rosbags typestore.

A typestore is built on each call (a few milliseconds) and owned by the caller: nothing is
cached at module level.
"""

from __future__ import annotations

from importlib import resources
from typing import Any

__all__ = ["MSG_PACKAGES", "shipped_definitions", "typestore"]

#: The message packages shipped as ``.msg`` files under ``causalnav/data/recordings/msgs/``.
MSG_PACKAGES = ("people_msgs", "pedsim_msgs")

_TF_MESSAGE = ("tf2_msgs/msg/TFMessage", "geometry_msgs/TransformStamped[] transforms\n")


def shipped_definitions() -> dict[str, str]:
    """Every shipped definition, ``"pkg/msg/Name" -> .msg text`` (sorted by name).

    >>> sorted(shipped_definitions())[:2]
    ['pedsim_msgs/msg/AgentForce', 'pedsim_msgs/msg/AgentState']
    """
    root = resources.files(__package__).joinpath("msgs")
    found: dict[str, str] = {}
    for package in MSG_PACKAGES:
        folder = root.joinpath(package, "msg")
        for entry in sorted(folder.iterdir(), key=lambda e: e.name):
            if entry.name.endswith(".msg"):
                name = f"{package}/msg/{entry.name[:-4]}"
                found[name] = entry.read_text(encoding="utf-8")
    return dict(sorted(found.items()))


def typestore(ros: int = 2) -> Any:
    """A rosbags typestore with the shipped types registered.

    Parameters
    ----------
    ros : {1, 2}
        1: ``Stores.ROS1_NOETIC`` plus ``tf2_msgs/msg/TFMessage`` (which that store lacks);
        2: ``Stores.ROS2_HUMBLE``.

    Returns
    -------
    rosbags.typesys.store.Typestore
        Knows ``people_msgs/msg/People``, ``Person``, ``PersonStamped``,
        ``PositionMeasurement(Array)`` and ``pedsim_msgs/msg/AgentStates``, ``AgentState``,
        ``AgentForce`` besides the store's own types.
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
    types: dict = {}
    for name, text in shipped_definitions().items():
        types.update(get_types_from_msg(text, name))
    if ros == 1 and _TF_MESSAGE[0] not in store.fielddefs:
        types.update(get_types_from_msg(_TF_MESSAGE[1], _TF_MESSAGE[0]))
    store.register(types)
    return store
