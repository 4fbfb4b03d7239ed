"""One recorded run as tracks: what a bag (or a tracker table) becomes before it is cut
into windows or laid on a grid.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, field

import numpy as np

from ..maps import OccupancyMap
from .tf import TfTree
from .tracks import Sampled, Track, headings, resample, track_from_samples

__all__ = ["PoseStream", "Run", "Collector"]


@dataclass(frozen=True)
class PoseStream:
    """The robot's or the human's poses: a recorded track, or a chain of TF transforms.

    Attributes
    ----------
    label : str
        Where it comes from, for messages (``"topic /odom"``, ``"TF map -> base_link"``).
    track : Track or None
    tree : TfTree or None
    steps : tuple
        The chain of transforms (from :meth:`TfTree.chain`) when ``tree`` is set.
    """

    label: str
    track: Track | None = None
    tree: TfTree | None = None
    steps: tuple = ()

    def sample(self, grid_ns: np.ndarray, max_gap_ns: int) -> Sampled:
        if self.tree is not None:
            return self.tree.lookup(list(self.steps), grid_ns, max_gap_ns)
        assert self.track is not None  # a stream is a recorded track or a TF chain
        return resample(self.track, grid_ns, max_gap_ns)


@dataclass(frozen=True)
class Run:
    """A run: the tracks of one recording.

    Attributes
    ----------
    name : str
        The bag's file or folder name (what the ratings sheet's ``bag`` column names).
    t0_ns, end_ns : int
        The earliest and latest time of the poses read (robot, human, pedestrians, goals,
        ``/tf`` transforms; ``/tf_static`` and the map excluded), nanoseconds on the
        mapping's clock.
    robot, human : PoseStream
    agents : mapping of str to Track
        Other pedestrians by key (a person's name, an agent's id).
    goal : Track or None
        Goals received (theta unused).
    scene_map : OccupancyMap or None
    """

    name: str
    t0_ns: int
    end_ns: int
    robot: PoseStream
    human: PoseStream
    agents: dict = field(default_factory=dict)
    goal: Track | None = None
    scene_map: OccupancyMap | None = None


class Collector:
    """Samples of one object gathered while streaming, in recording order (a local, short
    lived accumulator: one per object and pass). Kept in typed arrays, 48 bytes a pose."""

    def __init__(self) -> None:
        self.t = array("q")
        self.x, self.y, self.theta = array("d"), array("d"), array("d")
        self.vx, self.vy = array("d"), array("d")

    def add(
        self,
        t: int,
        x: float,
        y: float,
        theta: float = math.nan,
        vx: float = math.nan,
        vy: float = math.nan,
    ) -> None:
        self.t.append(t)
        self.x.append(x)
        self.y.append(y)
        self.theta.append(theta)
        self.vx.append(vx)
        self.vy.append(vy)

    def __len__(self) -> int:
        return len(self.t)

    def track(self) -> tuple[Track, list[tuple[int, int]]]:
        """The Track (headings filled by :func:`headings` where none was recorded) and
        where time went backwards."""
        theta = np.asarray(self.theta, float)
        missing = np.isnan(theta)
        if missing.any():
            order = np.argsort(np.asarray(self.t, np.int64), kind="stable")
            inv = np.empty_like(order)
            inv[order] = np.arange(len(order))
            vx, vy = np.asarray(self.vx, float)[order], np.asarray(self.vy, float)[order]
            vx, vy = np.nan_to_num(vx), np.nan_to_num(vy)
            derived = headings(None, np.asarray(self.x)[order], np.asarray(self.y)[order], vx, vy)[
                inv
            ]
            theta = np.where(missing, derived, theta)
        return track_from_samples(np.frombuffer(self.t, np.int64), self.x, self.y, theta)
