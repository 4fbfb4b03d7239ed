"""One streaming pass over a bag: every message of the mapped topics is deserialized once,
reduced to a few numbers and dropped, so memory grows with the poses kept, never with the
bag. The result is a :class:`~causalnav.data.recordings.run.Run`.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from ...exceptions import BundleError, Problem
from ..limits import limit_problem, over
from ..maps import OccupancyMap
from . import messages as m
from .bags import bag_name, check_topics, normalise_type, open_bag
from .mapping import PoseSource, RecordingMapping
from .run import Collector, PoseStream, Run
from .tf import TfTree

__all__ = ["read_bag_run", "TF_TOPICS"]

TF_TOPICS = ("/tf", "/tf_static")
_NS = 1_000_000_000


class _Pass:
    """The state of one pass: collectors, transforms, the map, and the earliest/latest time."""

    def __init__(self, mapping: RecordingMapping, bag: str):
        self.mapping, self.bag = mapping, bag
        self.robot, self.human, self.goal = Collector(), Collector(), Collector()
        self.agents: dict[str, Collector] = {}
        self.edges: dict[tuple[str, str], Collector] = {}
        self.static: dict[tuple[str, str], tuple[float, float, float]] = {}
        self.grid = None
        self.header = mapping.time_source == "header"

    def span(self) -> tuple[int, int]:
        """The earliest and latest time of the poses kept (0, 0 when none)."""
        kept = [
            np.frombuffer(c.t, np.int64)
            for c in (
                self.robot,
                self.human,
                self.goal,
                *self.agents.values(),
                *self.edges.values(),
            )
            if len(c)
        ]
        if not kept:
            return 0, 0
        return min(int(k.min()) for k in kept), max(int(k.max()) for k in kept)


def _handlers(
    mapping: RecordingMapping, state: _Pass, types: dict[str, str]
) -> dict[str, list[Callable]]:
    """topic -> the functions ``(msg, log_ns)`` that take what the mapping wants from it.

    A People or AgentStates topic gets one function for everything read from it (the
    human, and the pedestrians), so each message is unpacked once."""
    out: dict[str, list[Callable]] = {}
    crowds: dict[str, dict[str, Collector]] = {}
    for source, target in ((mapping.robot, state.robot), (mapping.human, state.human)):
        if source.topic is None:  # a TF pair: read from /tf and /tf_static, not a topic
            continue
        kind = types.get(source.topic)
        if kind in m.POSE_TYPES:
            out.setdefault(source.topic, []).append(_poses(state, target, kind))
        elif kind in (m.PEOPLE, m.AGENTS):
            key = source.name if kind == m.PEOPLE else source.id
            assert key is not None  # _check_selection asked for it
            crowds.setdefault(source.topic, {})[key] = target
    peds = mapping.pedestrians_topic
    for topic in dict.fromkeys([*crowds, *([peds] if peds else [])]):
        out.setdefault(topic, []).append(
            _crowd(state, types[topic], crowds.get(topic, {}), others=topic == peds)
        )
    if mapping.goal_topic:
        out.setdefault(mapping.goal_topic, []).append(_poses(state, state.goal, m.POSE_STAMPED))
    if mapping.map_topic:

        def grid(msg, log_ns):
            state.grid = m.grid_of(msg)  # the last one received wins (map_server latches)

        out.setdefault(mapping.map_topic, []).append(grid)
    if mapping.uses_tf():
        for topic in TF_TOPICS:
            if topic in types:
                out.setdefault(topic, []).append(_transforms(state, topic == "/tf_static"))
    return out


def _poses(state: _Pass, target: Collector, kind: str) -> Callable:
    header = state.header

    def take(msg, log_ns):
        t, x, y, th = m.pose_of(msg, kind)
        target.add(t if header else log_ns, x, y, th)

    return take


def _crowd(state: _Pass, kind: str, picked: dict[str, Collector], others: bool) -> Callable:
    """People (by name) or AgentStates (by id): the picked ones into their collectors, and,
    with ``others``, every other one as a pedestrian (pedsim robots, type 2, never)."""
    agents, header = state.agents, state.header

    def collector(key: str) -> Collector | None:
        found = picked.get(key)
        if found is not None or not others:
            return found
        key = key.replace(" ", "_")
        found = agents.get(key)
        if found is None:  # not setdefault: that would build a Collector per person
            found = agents[key] = Collector()
        return found

    if kind == m.PEOPLE:

        def take(msg, log_ns):
            t = m.stamp_ns(msg.header.stamp) if header else log_ns
            for name, x, y, vx, vy in m.people_of(msg):
                c = collector(name)
                if c is not None:
                    c.add(t, x, y, vx=vx, vy=vy)
    else:

        def take(msg, log_ns):
            t = m.stamp_ns(msg.header.stamp) if header else log_ns
            for ident, typ, x, y, th, vx, vy in m.agents_of(msg):
                c = collector(ident) if typ != 2 or ident in picked else None
                if c is not None:
                    c.add(t, x, y, th, vx, vy)

    return take


def _transforms(state: _Pass, static: bool) -> Callable:
    header = state.header

    def take(msg, log_ns):
        for parent, child, stamp, x, y, th in m.transforms_of(msg):
            if static:
                state.static[(parent, child)] = (x, y, th)
            else:
                t = stamp if header else log_ns
                edge = state.edges.get((parent, child))
                if edge is None:
                    edge = state.edges[(parent, child)] = Collector()
                edge.add(t, x, y, th)

    return take


def _wanted(mapping: RecordingMapping) -> dict[str, tuple[str, ...]]:
    wanted: dict[str, tuple[str, ...]] = {}
    for source in (mapping.robot, mapping.human):
        if source.topic:  # a People / AgentStates topic also needs name / id (checked next)
            wanted[source.topic] = m.POSE_TYPES + (m.PEOPLE, m.AGENTS)
    if mapping.pedestrians_topic:
        wanted[mapping.pedestrians_topic] = (m.PEOPLE, m.AGENTS)
    if mapping.goal_topic:
        wanted[mapping.goal_topic] = m.GOAL_TYPES
    if mapping.map_topic:
        wanted[mapping.map_topic] = (m.GRID,)
    return wanted


def read_bag_run(path: str | os.PathLike, mapping: RecordingMapping) -> Run:
    """Stream one bag into a :class:`Run` as ``mapping`` says.

    Raises
    ------
    BundleError
        Every problem of this bag: unreadable file, missing topic or other type, a message
        that does not decode, time going backwards, a TF chain that never connects, a
        mapped object with no message at all.
    """
    bag = bag_name(path)
    problems: list[Problem] = []
    with open_bag(path) as reader:
        conns = check_topics(reader, _wanted(mapping), bag, problems)
        tf_conns = (
            [
                c
                for c in reader.connections
                if c.topic in TF_TOPICS and normalise_type(c.msgtype) == m.TF
            ]
            if mapping.uses_tf()
            else []
        )
        if mapping.uses_tf() and not tf_conns:
            problems.append(
                Problem(
                    "the mapping reads TF frames but the recording has no "
                    "/tf or /tf_static topic of type tf2_msgs/TFMessage.",
                    file=bag,
                )
            )
        if problems:
            raise BundleError(problems, source=bag)
        types = {c.topic: normalise_type(c.msgtype) for cs in conns.values() for c in cs}
        types.update({c.topic: m.TF for c in tf_conns})
        _check_selection(mapping, types, bag, problems)
        if problems:
            raise BundleError(problems, source=bag)
        state = _Pass(mapping, bag)
        handlers = _handlers(mapping, state, types)
        selected = [c for cs in conns.values() for c in cs] + tf_conns
        _stream(reader, selected, handlers, state, problems)
    return _finish(state, mapping, bag, problems)


def _check_selection(
    mapping: RecordingMapping, types: dict[str, str], bag: str, problems: list[Problem]
) -> None:
    """A People topic needs the person's name, an AgentStates topic the agent's id."""
    for role, source in (("robot", mapping.robot), ("human", mapping.human)):
        if source.topic is None:  # a TF pair
            continue
        kind = types.get(source.topic)
        if kind == m.PEOPLE and source.name is None:
            problems.append(
                Problem(
                    f"{source.topic} is people_msgs/People: give {role}.name, "
                    f"the person's name (run 'import bag BAG --list' for the "
                    f"names seen).",
                    file=bag,
                )
            )
        elif kind == m.AGENTS and source.id is None:
            problems.append(
                Problem(
                    f"{source.topic} is pedsim_msgs/AgentStates: give {role}.id, the agent's id.",
                    file=bag,
                )
            )


def _stream(reader, connections, handlers, state: _Pass, problems: list[Problem]) -> None:
    """Every message through its handlers; a message that does not decode or cannot be used
    is reported once per topic, and a file that breaks off stops the pass with a problem."""
    failed: set[str] = set()
    messages = reader.messages(connections=connections)
    n, log_ns = -1, 0
    try:
        for n, (conn, log_ns, raw) in enumerate(messages):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
                for handle in handlers.get(conn.topic, ()):
                    handle(msg, log_ns)
            except Exception as err:  # untrusted content: a problem, not a traceback
                if conn.topic not in failed:
                    failed.add(conn.topic)
                    problems.append(
                        Problem(
                            f"a message on {conn.topic} at {log_ns / _NS:.3f} s (receive time) "
                            f"cannot be read as {conn.msgtype} ({_short(err)}); the recording "
                            f"is corrupt.",
                            file=state.bag,
                        )
                    )
                continue
            if n % 4096 == 4095 and _over_limits(state, problems):
                return
    except Exception as err:  # rosbags raises many kinds when a file breaks off
        problems.append(
            Problem(
                f"reading stopped after {n + 1} messages (the last at "
                f"{log_ns / _NS:.3f} s, receive time): {_short(err)}. The "
                f"recording is truncated or corrupt; a ROS 1 bag whose "
                f"recorder was killed needs 'rosbag reindex'.",
                file=state.bag,
            )
        )
        return
    _over_limits(state, problems)


def _short(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return text[0][:160] if text else type(err).__name__


def _over_limits(state: _Pass, problems: list[Problem]) -> bool:
    """Stop reading (with the limit's problem) once a recording holds more than the limits
    allow: poses kept, or pedestrian tracks."""
    kept = sum(
        len(c)
        for c in (
            state.robot,
            state.human,
            state.goal,
            *state.agents.values(),
            *state.edges.values(),
        )
    )
    if over("recording_poses", kept):
        problems.append(
            limit_problem("recording_poses", kept, "the poses read so far", file=state.bag)
        )
        return True
    if over("agents", len(state.agents)):
        problems.append(
            limit_problem(
                "agents", len(state.agents), "the pedestrian tracks read so far", file=state.bag
            )
        )
        return True
    return False


def _track(collector: Collector, what: str, bag: str, problems: list[Problem], t0: float):
    track, backwards = collector.track()
    if len(collector) > 1 and len(track) == 1:
        problems.append(
            Problem(
                f"every pose of {what} has the same time "
                f"({track.t_ns[0] / _NS:.3f} s): its header stamps are not "
                f"set. Use time.source: receive in the mapping.",
                file=bag,
            )
        )
    for before, after in backwards[:3]:
        problems.append(
            Problem(
                f"time goes backwards on {what}: {after / _NS - t0:.3f} s "
                f"after {before / _NS - t0:.3f} s (seconds from the run's "
                f"start). Expected increasing stamps; if the recording "
                f"restarted its clock, import the parts as separate bags, "
                f"or use time.source: receive.",
                file=bag,
            )
        )
    return track


def _finish(state: _Pass, mapping: RecordingMapping, bag: str, problems: list[Problem]) -> Run:
    t0_ns, t1_ns = state.span()
    t0 = t0_ns / _NS
    tree = TfTree(
        dynamic={
            e: _track(c, f"TF {e[0]} -> {e[1]}", bag, problems, t0) for e, c in state.edges.items()
        },
        static=dict(state.static),
    )
    streams = {}
    for role, source, coll in (
        ("robot", mapping.robot, state.robot),
        ("human", mapping.human, state.human),
    ):
        streams[role] = _stream_of(role, source, coll, tree, bag, problems, t0)
    agents = {
        k: _track(c, f"pedestrian {k}", bag, problems, t0) for k, c in sorted(state.agents.items())
    }
    goal = None
    if mapping.goal_topic:
        goal = _track(state.goal, f"goal {mapping.goal_topic}", bag, problems, t0)
        if len(goal) == 0:
            problems.append(Problem(f"no goal was received on {mapping.goal_topic}.", file=bag))
    scene_map = None
    if mapping.map_topic:
        if state.grid is None:
            problems.append(Problem(f"no map was received on {mapping.map_topic}.", file=bag))
        else:
            grid, res, origin = state.grid
            scene_map = OccupancyMap.from_occupancy(grid, res, origin)
    if problems:
        raise BundleError(problems, source=bag)
    robot, human = streams["robot"], streams["human"]
    assert robot is not None and human is not None  # _stream_of listed a problem otherwise
    return Run(
        name=bag,
        t0_ns=t0_ns,
        end_ns=t1_ns,
        robot=robot,
        human=human,
        agents=agents,
        goal=goal,
        scene_map=scene_map,
    )


def _stream_of(
    role,
    source: PoseSource,
    coll: Collector,
    tree: TfTree,
    bag: str,
    problems: list[Problem],
    t0: float,
) -> PoseStream | None:
    if source.parent is not None:
        assert source.child is not None  # the mapping's tf gives both frames
        label = f"TF {source.parent} -> {source.child}"
        steps = tree.chain(source.parent.lstrip("/"), source.child.lstrip("/"))
        if steps is None:
            frames = ", ".join(tree.frames()) or "none"
            problems.append(
                Problem(
                    f"no chain of /tf and /tf_static transforms connects "
                    f"{source.parent} to {source.child} (the {role}'s pose). "
                    f"Frames in the recording: {frames}.",
                    file=bag,
                )
            )
            return None
        return PoseStream(label=label, tree=tree, steps=tuple(steps))
    label = (
        f"topic {source.topic}"
        + (f" person {source.name!r}" if source.name else "")
        + (f" agent {source.id}" if source.id else "")
    )
    if len(coll) == 0:
        problems.append(Problem(f"no {role} pose in the recording ({label}).", file=bag))
        return None
    return PoseStream(label=label, track=_track(coll, label, bag, problems, t0))
