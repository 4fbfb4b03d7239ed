"""A transform tree from ``/tf`` and ``/tf_static``, looked up the way tf2 does: every
transform of the chain between two frames is evaluated at the query time, then composed.

Transforms are taken as planar (x, y and yaw; z, roll and pitch are dropped before
composing), which is exact for a robot and people moving on a floor.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .tracks import OK, Sampled, compose, invert, resample

__all__ = ["TfTree", "strip_frame"]


def strip_frame(frame: str) -> str:
    """A frame id without ROS 1's leading slash (``/map`` and ``map`` are the same frame)."""
    return frame.lstrip("/")


@dataclass(frozen=True)
class TfTree:
    """Transforms by ``(parent, child)``.

    Attributes
    ----------
    dynamic : mapping of (str, str) to Track
        From ``/tf``: the child's pose in the parent frame over time.
    static : mapping of (str, str) to (float, float, float)
        From ``/tf_static``: time-independent (the last one received wins).
    """

    dynamic: dict = field(default_factory=dict)
    static: dict = field(default_factory=dict)

    def frames(self) -> list[str]:
        """Every frame named by a transform, sorted."""
        names = {f for edge in (*self.dynamic, *self.static) for f in edge}
        return sorted(names)

    def chain(self, parent: str, child: str) -> list[tuple[str, str, bool]] | None:
        """The transforms from ``parent`` to ``child`` as ``(a, b, forward)`` steps, or None
        when no chain connects them (breadth-first: the shortest chain)."""
        links: dict[str, list[tuple[str, str, bool]]] = {}
        for a, b in (*self.dynamic, *self.static):
            links.setdefault(a, []).append((a, b, True))
            links.setdefault(b, []).append((b, a, False))
        previous: dict[str, tuple[str, str, bool] | None] = {parent: None}
        queue = deque([parent])
        while queue:
            frame = queue.popleft()
            if frame == child:
                steps = []
                while (step := previous[frame]) is not None:
                    steps.append(step)
                    frame = step[0]
                return steps[::-1]
            for step in sorted(links.get(frame, [])):
                if step[1] not in previous:
                    previous[step[1]] = step
                    queue.append(step[1])
        return None

    def lookup(
        self, steps: list[tuple[str, str, bool]], grid_ns: np.ndarray, max_gap_ns: int
    ) -> Sampled:
        """The child's pose in the parent frame at ``grid_ns`` through ``steps`` (from
        :meth:`chain`); a grid time is ``OK`` only where every dynamic transform is."""
        m = len(grid_ns)
        pose = (np.zeros(m), np.zeros(m), np.zeros(m))
        status = np.full(m, OK, dtype=np.int8)
        for a, b, forward in steps:
            edge = (a, b) if forward else (b, a)
            if edge in self.static:
                x, y, t = self.static[edge]
                part = (np.full(m, x), np.full(m, y), np.full(m, t))
            else:
                s = resample(self.dynamic[edge], grid_ns, max_gap_ns)
                part = (s.x, s.y, s.theta)
                worse = (status == OK) & (s.status != OK)
                status[worse] = s.status[worse]
            pose = compose(pose, part if forward else invert(part))
        x, y, theta = pose
        if not (len(steps) == 1 and steps[0][2]):  # one forward transform: as recorded
            theta = (theta + np.pi) % (2.0 * np.pi) - np.pi
        bad = status != OK
        return Sampled(
            np.where(bad, np.nan, x), np.where(bad, np.nan, y), np.where(bad, np.nan, theta), status
        )
