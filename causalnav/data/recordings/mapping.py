"""The mapping file: where each bundle column comes from in a recording.

Parsed and checked once by :func:`parse_mapping`, which lists every problem (unknown keys
with a "did you mean" hint); ``docs/recordings.md`` ("The mapping") documents every field.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...exceptions import BundleError, Problem
from ...vocabulary import RATINGS_TIMES, TIME_SOURCES
from ..limits import load_yaml
from ..maps import yaml_error_text

__all__ = ["PoseSource", "RecordingMapping", "parse_mapping"]


_POSE_KEYS = ("topic", "tf", "name", "id")
_TF_KEYS = ("parent", "child")
_SECTIONS: dict[str, tuple[str, ...]] = {
    "robot": _POSE_KEYS,
    "human": _POSE_KEYS,
    "pedestrians": ("topic", "ids"),
    "goal": ("topic", "columns"),
    "map": ("topic", "folder", "scene"),
    "time": ("source", "ratings", "max_gap_s"),
    "bundle": ("name", "description", "window_s", "rate_hz", "rating_scale", "high_threshold"),
}


@dataclass(frozen=True)
class PoseSource:
    """Where one object's pose comes from (exactly one of ``topic``, ``tf``, ``id``).

    Attributes
    ----------
    topic : str or None
        A pose topic (Odometry, PoseStamped, PoseWithCovarianceStamped), a
        ``people_msgs/People`` topic (with ``name``) or ``pedsim_msgs/AgentStates`` (``id``).
    parent, child : str or None
        A TF frame pair: the child frame's pose in the parent frame (``tf:`` in the file).
    name : str or None
        The person's ``name`` in a People message.
    id : str or None
        The agent id of AgentStates, or the track id of a tracker table.
    """

    topic: str | None = None
    parent: str | None = None
    child: str | None = None
    name: str | None = None
    id: str | None = None


@dataclass(frozen=True)
class RecordingMapping:
    """A checked mapping file (see ``docs/recordings.md``, "The mapping").

    Attributes
    ----------
    robot, human : PoseSource
    pedestrians_topic : str or None
        People (every person but the human) or AgentStates (every agent but the human and
        robots, ``type == 2``).
    goal_topic : str or None
        PoseStamped; per window, the last goal received at or before its start.
    goal_columns : (str, str) or None
        Columns of the ratings sheet holding the goal instead.
    map_topic, map_folder, scene : str or None
    time_source : {"header", "receive"}
    ratings_time : {"relative", "absolute"}
        Ratings ``start``/``end`` in seconds from the run's start, or on the recording's clock.
    max_gap_s : float
        The longest span between two poses that is interpolated over.
    meta : mapping
        The ``dataset.yaml`` of the bundle (name, description, window_s, rating_scale,
        high_threshold).
    rate_hz : float
        The bundle's frame rate.
    """

    robot: PoseSource
    human: PoseSource
    pedestrians_topic: str | None = None
    goal_topic: str | None = None
    goal_columns: tuple[str, str] | None = None
    map_topic: str | None = None
    map_folder: str | None = None
    scene: str | None = None
    time_source: str = "header"
    ratings_time: str = "relative"
    max_gap_s: float = 0.5
    meta: Mapping[str, Any] = field(default_factory=dict)
    rate_hz: float = 5.0

    @property
    def window_s(self) -> float:
        return float(self.meta.get("window_s", 8.0))

    def topics(self) -> list[str]:
        """Every topic the mapping reads (TF topics not included)."""
        names = [
            self.robot.topic,
            self.human.topic,
            self.pedestrians_topic,
            self.goal_topic,
            self.map_topic,
        ]
        return list(dict.fromkeys(n for n in names if n))

    def uses_tf(self) -> bool:
        return self.robot.parent is not None or self.human.parent is not None


def _unknown(keys, allowed, where: str, problems: list[Problem], file: str) -> None:
    for key in keys:
        if key in allowed:
            continue
        close = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        problems.append(
            Problem(
                f"unknown key {key!r} in {where}.{hint} Expected one of {', '.join(allowed)}.",
                file=file,
            )
        )


def _text(value, where: str, problems: list[Problem], file: str) -> str | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (str, int)) or str(value) == "":
        problems.append(Problem(f"{where}={value!r}: expected a non-empty text.", file=file))
        return None
    return str(value)


def _number(value, where: str, problems: list[Problem], file: str, default: float) -> float:
    if value is None:
        return default
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        problems.append(Problem(f"{where}={value!r}: expected a number > 0.", file=file))
        return default
    return float(value)


def _pose(doc, where: str, problems: list[Problem], file: str) -> PoseSource:
    if not isinstance(doc, dict):
        problems.append(
            Problem(
                f"{where} must be a mapping with one of topic, tf or id; got {doc!r}.", file=file
            )
        )
        return PoseSource()
    _unknown(doc, _POSE_KEYS, where, problems, file)
    topic = _text(doc.get("topic"), f"{where}.topic", problems, file)
    parent = child = None
    if "tf" in doc:
        tf = doc["tf"]
        if not isinstance(tf, dict) or not {"parent", "child"} <= set(tf):
            problems.append(
                Problem(
                    f"{where}.tf={tf!r}: expected a mapping "
                    f"{{parent: FRAME, child: FRAME}}, e.g. "
                    f"{{parent: map, child: base_link}}.",
                    file=file,
                )
            )
        else:
            _unknown(tf, _TF_KEYS, f"{where}.tf", problems, file)
            parent = _text(tf.get("parent"), f"{where}.tf.parent", problems, file)
            child = _text(tf.get("child"), f"{where}.tf.child", problems, file)
    ident = _text(doc.get("id"), f"{where}.id", problems, file)
    name = _text(doc.get("name"), f"{where}.name", problems, file)
    kinds = [
        k
        for k, present in (
            ("topic", topic is not None),
            ("tf", "tf" in doc),
            ("id", ident is not None and topic is None),
        )
        if present
    ]
    if len(kinds) != 1:
        problems.append(
            Problem(
                f"{where}: expected exactly one of topic (a pose, People or "
                f"AgentStates topic), tf ({{parent, child}}) or id (a "
                f"tracker table's track); got {kinds or 'none'}.",
                file=file,
            )
        )
    return PoseSource(topic=topic, parent=parent, child=child, name=name, id=ident)


def _choice(value, choices, where, problems, file, default):
    if value is None:
        return default
    if value not in choices:
        problems.append(
            Problem(f"{where}={value!r}: expected one of {', '.join(choices)}.", file=file)
        )
        return default
    return value


def parse_mapping(source: str | os.PathLike | Mapping[str, Any]) -> RecordingMapping:
    """Read and check a mapping file (a path, or its already parsed content).

    Raises
    ------
    BundleError
        Listing every problem: unknown keys (with "did you mean"), missing sections,
        wrong values.
    """
    file, doc = _load(source)
    problems: list[Problem] = []
    if not isinstance(doc, dict):
        raise BundleError(
            [
                Problem(
                    f"expected a YAML mapping with sections "
                    f"{', '.join(_SECTIONS)}; got {type(doc).__name__}.",
                    file=file,
                )
            ],
            source=file,
        )
    _unknown(doc, tuple(_SECTIONS), "the mapping", problems, file)
    poses = {}
    for role in ("robot", "human"):
        if role in doc:
            poses[role] = _pose(doc[role], role, problems, file)
        else:
            problems.append(
                Problem(
                    f"missing section {role!r}: say where the {role}'s pose "
                    f"comes from (topic, tf or id).",
                    file=file,
                )
            )
            poses[role] = PoseSource()
    sec = _sections(doc, problems, file)
    goal, mp, tm, bundle = sec["goal"], sec["map"], sec["time"], sec["bundle"]
    result = RecordingMapping(
        robot=poses["robot"],
        human=poses["human"],
        pedestrians_topic=_text(
            sec["pedestrians"].get("topic"), "pedestrians.topic", problems, file
        ),
        goal_topic=_text(goal.get("topic"), "goal.topic", problems, file),
        goal_columns=_goal_columns(goal, problems, file),
        map_topic=_text(mp.get("topic"), "map.topic", problems, file),
        map_folder=_text(mp.get("folder"), "map.folder", problems, file),
        scene=_text(mp.get("scene"), "map.scene", problems, file),
        time_source=_choice(
            tm.get("source"), TIME_SOURCES, "time.source", problems, file, "header"
        ),
        ratings_time=_choice(
            tm.get("ratings"), RATINGS_TIMES, "time.ratings", problems, file, "relative"
        ),
        max_gap_s=_number(tm.get("max_gap_s"), "time.max_gap_s", problems, file, 0.5),
        meta=_meta(bundle, problems, file),
        rate_hz=_number(bundle.get("rate_hz"), "bundle.rate_hz", problems, file, 5.0),
    )
    _check_together(result, problems, file)
    if problems:
        raise BundleError(problems, source=file)
    return result


def _sections(doc: dict, problems: list[Problem], file: str) -> dict[str, dict]:
    """The optional sections, each a mapping (empty when absent), unknown keys reported."""
    out = {}
    for name in ("pedestrians", "goal", "map", "time", "bundle"):
        sec = doc.get(name) or {}
        if not isinstance(sec, dict):
            problems.append(Problem(f"{name} must be a mapping; got {sec!r}.", file=file))
            sec = {}
        _unknown(sec, _SECTIONS[name], name, problems, file)
        out[name] = sec
    return out


def _goal_columns(goal: dict, problems: list[Problem], file: str):
    columns = goal.get("columns")
    if columns is None:
        return None
    if not (
        isinstance(columns, list) and len(columns) == 2 and all(isinstance(c, str) for c in columns)
    ):
        problems.append(
            Problem(
                f"goal.columns={columns!r}: expected two column names of "
                f"the ratings sheet, e.g. [goal_x, goal_y].",
                file=file,
            )
        )
        return None
    return tuple(columns)


def _meta(bundle: dict, problems: list[Problem], file: str) -> dict:
    """The dataset.yaml fields of the ``bundle`` section (checked fully by
    bundle_from_frames; the scale is checked here because the ratings sheet needs it)."""
    meta = {k: bundle[k] for k in _SECTIONS["bundle"] if k in bundle and k != "rate_hz"}
    meta.setdefault("name", "imported")
    meta["window_s"] = _number(bundle.get("window_s"), "bundle.window_s", problems, file, 8.0)
    scale = meta.get("rating_scale", [1, 5])
    if not (
        isinstance(scale, (list, tuple))
        and len(scale) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) for v in scale)
        and scale[0] < scale[1]
    ):
        problems.append(
            Problem(
                f"bundle.rating_scale={scale!r}: expected [lowest, highest] integers, e.g. [1, 5].",
                file=file,
            )
        )
        scale = [1, 5]
    meta["rating_scale"] = [int(scale[0]), int(scale[1])]
    return meta


def _check_together(result: RecordingMapping, problems: list[Problem], file: str) -> None:
    if result.goal_topic and result.goal_columns:
        problems.append(Problem("goal: give either topic or columns, not both.", file=file))
    if not result.goal_topic and not result.goal_columns:
        problems.append(
            Problem(
                "missing goal: give goal.topic (a PoseStamped topic such as "
                "/move_base_simple/goal) or goal.columns (two columns of the "
                "ratings sheet).",
                file=file,
            )
        )
    if result.map_topic and result.map_folder:
        problems.append(Problem("map: give either topic or folder, not both.", file=file))
    for role, source in (("robot", result.robot), ("human", result.human)):
        if (
            source.topic
            and source.name is None
            and source.id is None
            and source.topic == result.pedestrians_topic
        ):
            problems.append(
                Problem(
                    f"{role}.topic is the pedestrians' topic: give "
                    f"{role}.name (a People person) or {role}.id (an "
                    f"AgentStates agent) to pick one.",
                    file=file,
                )
            )


def _load(source) -> tuple[str, Any]:
    if isinstance(source, Mapping):
        return "mapping", dict(source)
    path = Path(source)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise BundleError(
            [
                Problem(
                    f"cannot read the mapping file: {err}. Expected a YAML "
                    f"file (docs/recordings.md, 'The mapping').",
                    file=str(path),
                )
            ],
            source=str(path),
        ) from None
    import yaml

    try:
        return str(path), load_yaml(text, str(path))
    except yaml.YAMLError as err:
        raise BundleError(
            [Problem(f"not valid YAML: {yaml_error_text(err)}", file=str(path))], source=str(path)
        ) from None
