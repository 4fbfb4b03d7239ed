"""``import bag BAG --list``: what a recording holds, and a mapping for the topics it knows."""

from __future__ import annotations

import os
from dataclasses import dataclass

from . import messages as m
from .bags import bag_name, normalise_type, open_bag

__all__ = ["TopicSummary", "BagListing", "list_topics"]

_NS = 1_000_000_000
_PEEK = 50  # messages deserialized per People / TF topic to learn names and frames
_GOAL_TOPICS = ("/move_base_simple/goal", "/goal_pose", "/goal")


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a recording (times are receive times).

    Attributes
    ----------
    topic, msgtype : str
    count : int
    rate_hz : float
        ``(count - 1) / span``; NaN with fewer than two messages.
    start_s, end_s : float
        First and last message, seconds from the recording's start; NaN with none.
    """

    topic: str
    msgtype: str
    count: int
    rate_hz: float
    start_s: float
    end_s: float


@dataclass(frozen=True)
class BagListing:
    """What :func:`list_topics` found; ``str()`` gives the text ``--list`` prints.

    Attributes
    ----------
    bag : str
    start_ns, end_ns : int
        The recording's first and last receive time, nanoseconds.
    topics : tuple of TopicSummary
        Sorted by topic.
    suggested_mapping : str
        A mapping file (YAML) for the topics it recognises; check it before use.
    notes : tuple of str
        What the listing could not establish (e.g. messages rosbags does not yield).
    """

    bag: str
    start_ns: int
    end_ns: int
    topics: tuple
    suggested_mapping: str
    notes: tuple = ()

    def __str__(self) -> str:
        width = max([len(t.topic) for t in self.topics] + [5])
        twidth = max([len(t.msgtype) for t in self.topics] + [4])
        lines = [
            f"{self.bag}: {len(self.topics)} topics, {(self.end_ns - self.start_ns) / _NS:.3f} s",
            f"{'topic':<{width}}  {'type':<{twidth}}  {'count':>7}  {'rate Hz':>8}  "
            f"{'from s':>9}  {'to s':>9}",
        ]
        for t in self.topics:
            lines.append(
                f"{t.topic:<{width}}  {t.msgtype:<{twidth}}  {t.count:>7}  "
                f"{t.rate_hz:>8.2f}  {t.start_s:>9.3f}  {t.end_s:>9.3f}"
            )
        lines += [f"note: {n}" for n in self.notes]
        lines += [
            "",
            "# suggested mapping (check every line; docs/recordings.md):",
            self.suggested_mapping.rstrip(),
        ]
        return "\n".join(lines)


def list_topics(path: str | os.PathLike) -> BagListing:
    """Every topic of a recording with its type, message count, rate and time span, and a
    suggested mapping (``docs/recordings.md``, "Listing a bag").

    Reads every message's receive time (not its content), plus up to 50 messages of each
    People and TF topic to learn person names and frames.

    Raises
    ------
    BundleError
        The file is not a recording rosbags can read (the message says why).

    Examples
    --------
    >>> listing = list_topics("../shared/real/rosbag2_recorded/sqlite3_talker")  # doctest: +SKIP
    """
    with open_bag(path) as reader:
        times: dict[str, list[int]] = {}
        for conn, log_ns, _ in reader.messages():
            span = times.setdefault(conn.topic, [log_ns, log_ns, 0])
            span[0], span[1], span[2] = min(span[0], log_ns), max(span[1], log_ns), span[2] + 1
        start, end = reader.start_time, reader.end_time
        types: dict[str, str] = {}
        counts: dict[str, int] = {}
        for c in reader.connections:
            types.setdefault(c.topic, normalise_type(c.msgtype))
            counts[c.topic] = counts.get(c.topic, 0) + int(c.msgcount)
        topics, unread = [], []
        for topic in sorted(types):
            first, last, n = times.get(topic, [0, 0, 0])  # the times only count if n
            if n < counts[topic]:
                unread.append(f"{topic} ({counts[topic]} in the metadata, {n} read)")
            rate = (n - 1) / ((last - first) / _NS) if n > 1 and last > first else float("nan")
            topics.append(
                TopicSummary(
                    topic,
                    types[topic],
                    max(n, counts[topic]),
                    rate,
                    (first - start) / _NS if n else float("nan"),
                    (last - start) / _NS if n else float("nan"),
                )
            )
        notes: tuple[str, ...] = ()
        if unread:
            notes = (
                f"rosbags yields fewer messages than the bag's metadata counts for "
                f"{', '.join(unread)}: rate and times are shown only for what it read, "
                f"and an import would see only those messages.",
            )
        peek = _peek(reader, types)
    return BagListing(
        bag_name(path), start, end, tuple(topics), suggest_mapping(types, peek), notes
    )


def _peek(reader, types: dict[str, str]) -> dict[str, set]:
    """Person names of People topics, agent ids of AgentStates and TF frames (child, parent)."""
    found: dict[str, set] = {}
    for topic, kind in types.items():
        if kind not in (m.PEOPLE, m.TF, m.AGENTS):
            continue
        conns = [c for c in reader.connections if c.topic == topic]
        seen = found.setdefault(topic, set())
        for i, (conn, _, raw) in enumerate(reader.messages(connections=conns)):
            if i >= _PEEK:
                break
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception:  # listing stays useful even if one message is broken
                continue
            if kind == m.PEOPLE:
                seen.update(p[0] for p in m.people_of(msg))
            elif kind == m.AGENTS:
                seen.update(a[0] for a in m.agents_of(msg))
            else:
                seen.update((t[0], t[1]) for t in m.transforms_of(msg))
    return found


def _robot(types, peek) -> list[str]:
    frames = {f for t in ("/tf", "/tf_static") for f in peek.get(t, ())}
    children = {c for _, c in frames}
    for base in ("base_link", "base_footprint"):
        if base in children:
            parents = {p for p, _ in frames}
            root = "map" if "map" in parents else ("odom" if "odom" in parents else None)
            if root:
                return ["robot:", f"  tf: {{parent: {root}, child: {base}}}"]
    for topic, kind in sorted(types.items()):
        if kind == m.ODOMETRY:
            return ["robot:", f"  topic: {topic}"]
    return ["robot:", "  topic: /odom  # no Odometry topic or map/odom -> base_link TF found"]


def _human(types, peek) -> tuple[list[str], list[str]]:
    people = [t for t, k in sorted(types.items()) if k == m.PEOPLE]
    agents = [t for t, k in sorted(types.items()) if k == m.AGENTS]
    bodies = sorted(c for t in ("/tf",) for _, c in peek.get(t, ()) if c.startswith("body_"))
    peds: list[str] = []
    if people:
        names = sorted(peek.get(people[0], ()))
        likely = [n for n in names if "human" in n.lower() or "follow" in n.lower()]
        first = (likely or names or ["PERSON_NAME"])[0]
        human = [
            "human:",
            f"  topic: {people[0]}",
            f"  name: {first!r}  # names seen: {', '.join(names[:8]) or 'none'}",
        ]
        peds = ["pedestrians:", f"  topic: {people[0]}"]
    elif bodies:
        human = ["human:", f"  tf: {{parent: map, child: {bodies[0]}}}  # ROS4HRI"]
    else:
        human = ["human:", "  topic: /human_pose  # no People topic or body_<id> frame found"]
    if agents and not peds:
        peds = ["pedestrians:", f"  topic: {agents[0]}"]
    return human, peds


def suggest_mapping(types: dict[str, str], peek: dict[str, set]) -> str:
    """A mapping file (YAML text) for the recognised topics of a recording."""
    lines = _robot(types, peek)
    human, peds = _human(types, peek)
    lines += human + peds
    goals = [t for t in _GOAL_TOPICS if types.get(t) == m.POSE_STAMPED]
    lines += [
        "goal:",
        f"  topic: {goals[0]}"
        if goals
        else "  topic: /move_base_simple/goal  # no goal topic found; or columns: [gx, gy]",
    ]
    grids = [t for t, k in sorted(types.items()) if k == m.GRID]
    if grids:
        lines += ["map:", f"  topic: {grids[0]}"]
    lines += [
        "time:",
        "  source: header",
        "  ratings: relative",
        "  max_gap_s: 0.5",
        "bundle:",
        "  name: imported",
        "  window_s: 8.0",
        "  rate_hz: 5.0",
    ]
    return "\n".join(lines) + "\n"
