"""Can a robot execute a counterfactual? Walls, people and kinematics (docs/counterfactuals.md).

The paper's synthesis moves the robot along the straight line to the goal and replays the
follower and the pedestrians unchanged; nothing in it looks at them. Here every candidate
trajectory of the realisable search is checked before it is accepted:

* ``map``: the robot's footprint (a disc of radius ``robot_radius``) stays off occupied map
  cells. The distance from the robot's centre to the nearest occupied cell is the Euclidean
  distance transform of the grid (scipy) between cell centres, less half a cell; it is
  checked at every frame and at the midpoint of every segment between frames.
* ``pedestrians`` and ``follower``: the distance (centre to centre) to every other pedestrian
  and to the follower stays at or above the clearance in every frame.
* ``speed``, ``turn_rate``, ``acceleration``: the peak of ``|Δp| / Δt``, ``|wrap(Δθ)| / Δt``
  and ``|Δv| / Δt`` (velocity vectors) between frames stays within the limits.

The people and the map are *replayed* as recorded, so a frame where the recorded robot itself
was closer than the clearance cannot be held against the counterfactual: the bound at each
frame is the clearance or what the recorded robot kept at that moment, whichever is smaller
(at ``t = 0`` both robots stand on the same spot).

Where the limits come from (:func:`feasibility_limits`): the call's arguments (the CLI's
options), else ``dataset.yaml`` (``robot_radius``, ``clearance``, ``limits``), else the
bundle's own robots (clearance: the 1st percentile of the distances they kept; limits: the
99th percentile of what they did), else :data:`DEFAULT_LIMITS`.

**Repair** (:func:`repair_motion`). A candidate that fails only on clearance keeps its
behaviour and moves its path: at every frame the robot keeps its goal distance ``d'(t)`` and
its misalignment ``θ'(t)`` exactly, but may sit elsewhere on the circle of radius ``d'(t)``
around the goal. A minimum-cost path over (frame, lateral offset) cells, scikit-image's
``graph.MCP_Geometric`` with blocked cells impassable, finds the route that deviates least
from the straight line. Goal distance and misalignment -- the features the behaviour is made
of -- are untouched; the repaired trajectory is still re-encoded and accepted only if it lands
in an approved state and passes every check, kinematics included.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from .._validation import Problems, check_choice, check_interval
from ..data.statistics import statistics_columns, table_statistics
from ..geometry import wrap_angle
from ..vocabulary import FEASIBILITY_CHECKS

__all__ = [
    "FEASIBILITY_CHECKS",
    "CHECKS",
    "CLEARANCE_CHECKS",
    "DEFAULT_LIMITS",
    "CheckFailure",
    "Feasibility",
    "FeasibilityLimits",
    "Scene",
    "WallField",
    "REPAIR_STEP_M",
    "REPAIR_REACH_M",
    "feasibility_limits",
    "robot_statistics",
    "check_motion",
    "repair_motion",
    "clearance_series",
]


#: The checks, in the order a failure is reported.
CHECKS = ("map", "pedestrians", "follower", "speed", "turn_rate", "acceleration")

#: The checks a repair may fix (it moves the path, never the timing).
CLEARANCE_CHECKS = ("map", "pedestrians", "follower")

#: The documented constants used where neither dataset.yaml nor the bundle's robots say:
#: a 0.3 m footprint radius (a small indoor base), 0.5 m to any person, 0.5 m/s, 1.5 rad/s
#: and 1.0 m/s² (the simulated robots' own caps, docs/simulator.md).
DEFAULT_LIMITS = MappingProxyType(
    {
        "robot_radius": 0.3,
        "clearance_pedestrians": 0.5,
        "clearance_follower": 0.5,
        "speed": 0.5,
        "turn_rate": 1.5,
        "acceleration": 1.0,
    }
)

_UNITS = {
    "map": "m",
    "pedestrians": "m",
    "follower": "m",
    "speed": "m/s",
    "turn_rate": "rad/s",
    "acceleration": "m/s²",
}
_LIMIT_OF = {
    "map": "robot_radius",
    "pedestrians": "clearance_pedestrians",
    "follower": "clearance_follower",
    "speed": "speed",
    "turn_rate": "turn_rate",
    "acceleration": "acceleration",
}


# --------------------------------------------------------------------------------------------
# Limits
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FeasibilityLimits:
    """The bounds a counterfactual trajectory must keep, and where each one came from.

    Attributes
    ----------
    checks : {"all", "map", "none"}
        Which checks apply: ``"map"`` only the footprint against occupied cells.
    robot_radius : float
        Footprint radius, metres.
    clearance_pedestrians, clearance_follower : float
        Least centre-to-centre distance to a pedestrian / the follower, metres.
    speed, turn_rate, acceleration : float
        Peak m/s, rad/s, m/s².
    sources : mapping of str to str
        Per bound: ``"argument"``, ``"dataset.yaml"``, ``"bundle robots (99th percentile)"``,
        ``"bundle robots (1st percentile)"`` or ``"default"``.
    """

    checks: str = "all"
    robot_radius: float = DEFAULT_LIMITS["robot_radius"]
    clearance_pedestrians: float = DEFAULT_LIMITS["clearance_pedestrians"]
    clearance_follower: float = DEFAULT_LIMITS["clearance_follower"]
    speed: float = DEFAULT_LIMITS["speed"]
    turn_rate: float = DEFAULT_LIMITS["turn_rate"]
    acceleration: float = DEFAULT_LIMITS["acceleration"]
    sources: Mapping[str, str] = field(default_factory=dict)

    @property
    def active(self) -> tuple[str, ...]:
        """The checks that apply, in :data:`CHECKS` order."""
        return {"all": CHECKS, "map": ("map",), "none": ()}[self.checks]

    def limit(self, check: str) -> float:
        return float(getattr(self, _LIMIT_OF[check]))

    def key(self) -> tuple:
        """Hashable: what a cached feasibility table depends on."""
        return (self.checks,) + tuple(round(self.limit(c), 12) for c in CHECKS)

    def to_dict(self) -> dict:
        out: dict[str, Any] = {"checks": self.checks}
        out.update({k: float(getattr(self, k)) for k in DEFAULT_LIMITS})
        out["sources"] = dict(self.sources)
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> FeasibilityLimits:
        return cls(
            checks=str(d.get("checks", "all")),
            **{k: float(d[k]) for k in DEFAULT_LIMITS if k in d},
            sources=dict(d.get("sources", {})),
        )

    def describe(self) -> str:
        """One line, e.g. ``"map (radius 0.30 m), people (0.62 m / follower 0.62 m), ..."``."""
        if self.checks == "none":
            return "no feasibility checks"
        text = f"footprint radius {self.robot_radius:.2f} m against the map"
        if self.checks == "all":
            text += (
                f"; clearance {self.clearance_pedestrians:.2f} m to pedestrians, "
                f"{self.clearance_follower:.2f} m to the follower; speed ≤ "
                f"{self.speed:.2f} m/s, turn rate ≤ {self.turn_rate:.2f} rad/s, "
                f"acceleration ≤ {self.acceleration:.2f} m/s²"
            )
        return text


def robot_statistics(bundle) -> dict[str, float | None]:
    """What the bundle's recorded robots did: the data behind the bundle-derived limits
    (:func:`causalnav.data.statistics.table_statistics` of every row).

    Returns
    -------
    dict
        The five statistics :func:`~causalnav.data.statistics.table_statistics` returns.

    A bundle loaded for some samples only (``Bundle.partial``) is measured over every row
    of its whole table: the statistics its Parquet footer carries for those very rows
    (written by ``write_bundle``), else its columns read one by one.
    """
    whole = bundle.whole_table
    if whole is None:
        return table_statistics(bundle.episodes, bundle.agent_ids)
    if whole.stored_statistics is not None:
        return dict(whole.stored_statistics)
    return table_statistics(whole.columns(statistics_columns(bundle.agent_ids)), bundle.agent_ids)


def _check_bound(problems: Problems, name: str, value) -> float | None:
    if value is None:
        return None
    return problems.check(
        check_interval,
        name,
        value,
        low=0,
        closed="neither",
        hint="metres for a radius or a clearance; m/s, rad/s, m/s² for a limit",
    )


def feasibility_limits(
    bundle,
    *,
    checks: str = "all",
    robot_radius: float | None = None,
    clearance: float | None = None,
    speed: float | None = None,
    turn_rate: float | None = None,
    acceleration: float | None = None,
    statistics: Mapping[str, float | None] | None = None,
) -> FeasibilityLimits:
    """The limits for a bundle: arguments, else dataset.yaml, else its robots, else defaults.

    Parameters
    ----------
    bundle : Bundle
    checks : {"all", "map", "none"}
    robot_radius, clearance, speed, turn_rate, acceleration : float, optional
        Override every other source (``clearance`` sets both the pedestrians' and the
        follower's). Each must be a positive number.
    statistics : mapping, optional
        :func:`robot_statistics` of the bundle, when the caller has it already.

    Raises
    ------
    ConfigError
        An unknown ``checks`` or a bound that is not a positive number (each named).
    """
    problems = Problems("cannot check feasibility")
    checks = problems.check(
        check_choice,
        "feasibility",
        checks,
        FEASIBILITY_CHECKS,
        hint="'all' checks walls, people and kinematics",
    )
    given = {
        "robot_radius": _check_bound(problems, "robot_radius", robot_radius),
        "clearance_pedestrians": _check_bound(problems, "clearance", clearance),
        "speed": _check_bound(problems, "speed", speed),
        "turn_rate": _check_bound(problems, "turn_rate", turn_rate),
        "acceleration": _check_bound(problems, "acceleration", acceleration),
    }
    problems.raise_if_any()
    given["clearance_follower"] = given["clearance_pedestrians"]
    meta = bundle.meta
    declared = {
        "robot_radius": meta.robot_radius,
        "clearance_pedestrians": meta.clearance.get("pedestrians"),
        "clearance_follower": meta.clearance.get("follower"),
        **{k: meta.limits.get(k) for k in ("speed", "turn_rate", "acceleration")},
    }
    stats = robot_statistics(bundle) if statistics is None else statistics
    values, sources = {}, {}
    for k, default in DEFAULT_LIMITS.items():
        pct = "1st" if k.startswith("clearance") else "99th"
        for value, source in (
            (given[k], "argument"),
            (declared[k], "dataset.yaml"),
            (stats.get(k), f"bundle robots ({pct} percentile)"),
            (default, "default"),
        ):
            if value is not None and value > 0:
                values[k], sources[k] = float(value), source
                break
    return FeasibilityLimits(checks=checks, sources=MappingProxyType(sources), **values)


# --------------------------------------------------------------------------------------------
# The scene a trajectory is checked against
# --------------------------------------------------------------------------------------------


class WallField:
    """Distance from any world point to the nearest occupied cell of a map, metres.

    The Euclidean distance transform (``scipy.ndimage.distance_transform_edt``) between cell
    centres, less half a cell; points off the grid, and maps without an occupied cell, are
    infinitely far from a wall.
    """

    def __init__(self, occupancy_map) -> None:
        from scipy import ndimage

        self.map = occupancy_map
        occ = np.asarray(occupancy_map.occupied, dtype=bool)
        if occ.any():
            dist = ndimage.distance_transform_edt(~occ) * occupancy_map.resolution
            self.field = np.maximum(dist - occupancy_map.resolution / 2.0, 0.0)
        else:
            self.field = np.full(occ.shape, np.inf)
        self.field.setflags(write=False)

    def distance(self, x, y) -> np.ndarray:
        row, col = self.map.world_to_cell(x, y)
        row, col = np.asarray(row), np.asarray(col)
        h, w = self.field.shape
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        out = np.full(row.shape, np.inf)
        out[inside] = self.field[row[inside], col[inside]]
        return out


@dataclass(frozen=True, eq=False)
class Scene:
    """What one sample's counterfactuals are checked against (everything replayed).

    Attributes
    ----------
    t : ndarray of shape (m,), seconds
    agents : ndarray of shape (m, A, 2), metres
        Other pedestrians; NaN where absent.
    agent_ids : tuple of str
    human : ndarray of shape (m, 2), metres
        The follower.
    walls : WallField or None
    original : mapping of str to ndarray of shape (m,) (map: (2m - 1,))
        The recorded robot's distance to the nearest wall / pedestrian / the follower per
        frame: a frame's bound is the clearance or this, whichever is smaller.
    """

    t: np.ndarray
    agents: np.ndarray
    agent_ids: tuple[str, ...]
    human: np.ndarray
    walls: WallField | None
    original: Mapping[str, np.ndarray]

    @classmethod
    def of(cls, frames, agent_ids, walls: WallField | None) -> Scene:
        """The scene of one sample's recorded frames (bundle columns)."""
        t = frames["t"].to_numpy(float)
        ids = tuple(str(k) for k in agent_ids)
        agents = np.full((len(t), len(ids), 2), np.nan)
        for j, k in enumerate(ids):
            agents[:, j, 0] = frames[f"agent_{k}_x"].to_numpy(float)
            agents[:, j, 1] = frames[f"agent_{k}_y"].to_numpy(float)
        human = frames[["human_x", "human_y"]].to_numpy(float)
        scene = cls(t=t, agents=agents, agent_ids=ids, human=human, walls=walls, original={})
        x = frames["robot_x"].to_numpy(float)[None]
        y = frames["robot_y"].to_numpy(float)[None]
        d = scene.distances(x, y)
        object.__setattr__(scene, "original", MappingProxyType({k: v[0] for k, v in d.items()}))
        return scene

    def distances(self, x: np.ndarray, y: np.ndarray) -> dict[str, np.ndarray]:
        """Per robot trajectory (rows of ``x``, ``y``, shape (n, m)): the distances checked.

        ``map``: shape (n, 2m - 1), frames and segment midpoints interleaved; ``pedestrians``:
        (n, m), the nearest present pedestrian (inf when none); ``pedestrian_index``: which;
        ``follower``: (n, m).
        """
        out: dict[str, np.ndarray] = {}
        if self.walls is not None:
            px = np.empty((x.shape[0], 2 * x.shape[1] - 1))
            py = np.empty_like(px)
            px[:, 0::2], py[:, 0::2] = x, y
            px[:, 1::2], py[:, 1::2] = (x[:, 1:] + x[:, :-1]) / 2, (y[:, 1:] + y[:, :-1]) / 2
            out["map"] = self.walls.distance(px, py)
        if self.agents.shape[1]:
            d = np.hypot(
                self.agents[None, :, :, 0] - x[..., None], self.agents[None, :, :, 1] - y[..., None]
            )
            d = np.where(np.isnan(d), np.inf, d)
            out["pedestrian_index"] = np.argmin(d, axis=-1)
            out["pedestrians"] = np.min(d, axis=-1)
        else:
            out["pedestrians"] = np.full(x.shape, np.inf)
            out["pedestrian_index"] = np.zeros(x.shape, dtype=int)
        out["follower"] = np.hypot(self.human[None, :, 0] - x, self.human[None, :, 1] - y)
        return out

    def bounds(self, limits: FeasibilityLimits) -> dict[str, np.ndarray]:
        """Per clearance check, the bound at every checked point (see the module docstring)."""
        out = {}
        for check in CLEARANCE_CHECKS:
            if check in self.original:
                out[check] = np.minimum(limits.limit(check), self.original[check])
        return out


# --------------------------------------------------------------------------------------------
# Results of the checks
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CheckFailure:
    """One failed check: which, when, the value and the bound.

    Attributes
    ----------
    check : str
        One of :data:`CHECKS`.
    t : float
        Seconds into the window (the first time the bound is broken).
    value, limit : float
        The value there and the bound it broke (units of :data:`CHECKS`: m, m/s, rad/s, m/s²).
    who : str or None
        ``pedestrians``: the pedestrian's id.
    """

    check: str
    t: float
    value: float
    limit: float
    who: str | None = None

    def describe(self) -> str:
        """E.g. ``"passes 0.31 m from pedestrian 2 at t = 4.6 s (clearance 0.62 m)"``."""
        at = f"at t = {self.t:.1f} s"
        if self.check == "map":
            return (
                f"comes {self.value:.2f} m from an occupied map cell {at} (footprint "
                f"radius {self.limit:.2f} m)"
            )
        if self.check == "pedestrians":
            return (
                f"passes {self.value:.2f} m from pedestrian {self.who} {at} (clearance "
                f"{self.limit:.2f} m)"
            )
        if self.check == "follower":
            return (
                f"passes {self.value:.2f} m from the follower {at} (clearance {self.limit:.2f} m)"
            )
        what = {"speed": "drives at", "turn_rate": "turns at", "acceleration": "accelerates at"}
        return (
            f"{what[self.check]} {self.value:.2f} {_UNITS[self.check]} {at} (limit "
            f"{self.limit:.2f} {_UNITS[self.check]})"
        )

    def to_dict(self) -> dict:
        return {
            "check": self.check,
            "t": float(self.t),
            "value": float(self.value),
            "limit": float(self.limit),
            "who": self.who,
            "text": self.describe(),
        }


@dataclass(frozen=True)
class Feasibility:
    """The checks of one trajectory.

    Attributes
    ----------
    checks : tuple of str
        The checks that were applied.
    failures : tuple of CheckFailure
        The first failure of each failed check, in :data:`CHECKS` order; empty when feasible.
    worst : mapping of str to float
        Per applied check the worst value over the window (least distance, m; peak rate).
    repaired : bool
        The trajectory is a repaired one (:func:`repair_motion`); ``repair_failures`` are
        the checks the unrepaired candidate failed.
    repair_failures : tuple of CheckFailure
    max_offset : float
        Repaired only: the largest distance between the repaired and the unrepaired robot,
        metres.
    """

    checks: tuple[str, ...]
    failures: tuple[CheckFailure, ...] = ()
    worst: Mapping[str, float] = field(default_factory=dict)
    repaired: bool = False
    repair_failures: tuple[CheckFailure, ...] = ()
    max_offset: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def clearance_only(self) -> bool:
        """Every failure is one a repair may fix (walls or people)."""
        return bool(self.failures) and all(f.check in CLEARANCE_CHECKS for f in self.failures)

    def describe(self) -> str:
        if not self.checks:
            return "not checked for feasibility"
        if self.failures:
            return "; ".join(f.describe() for f in self.failures)
        text = "passes every check (" + ", ".join(self.checks) + ")"
        if self.repaired:
            text += (
                f", after a repair that moved the path by up to {self.max_offset:.2f} m "
                "around " + "; ".join(f.describe() for f in self.repair_failures)
            )
        return text

    def to_dict(self) -> dict:
        return {
            "ok": self.ok,
            "checks": list(self.checks),
            "failures": [f.to_dict() for f in self.failures],
            # JSON has no infinity: None where nothing was near (no pedestrian, no map)
            "worst": {k: (float(v) if math.isfinite(v) else None) for k, v in self.worst.items()},
            "repaired": self.repaired,
            "repair_failures": [f.to_dict() for f in self.repair_failures],
            "max_offset": float(self.max_offset),
            "text": self.describe(),
        }


def _kinematics(
    t: np.ndarray, x: np.ndarray, y: np.ndarray, heading: np.ndarray
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per check (values of shape (n, k), their times of shape (k,))."""
    dt = np.diff(t)
    vx, vy = np.diff(x, axis=1) / dt, np.diff(y, axis=1) / dt
    return {
        "speed": (np.hypot(vx, vy), t[1:]),
        "turn_rate": (np.abs(wrap_angle(np.diff(heading, axis=1))) / dt, t[1:]),
        "acceleration": (np.hypot(np.diff(vx, axis=1), np.diff(vy, axis=1)) / dt[1:], t[1:-1]),
    }


def check_motion(
    scene: Scene, limits: FeasibilityLimits, x: np.ndarray, y: np.ndarray, heading: np.ndarray
) -> list[Feasibility]:
    """Check ``n`` robot trajectories of one sample at once.

    Parameters
    ----------
    scene : Scene
    limits : FeasibilityLimits
    x, y, heading : ndarray of shape (n, m)
        World metres and radians at the scene's frame times.

    Returns
    -------
    list of Feasibility, one per row
    """
    active = limits.active
    x, y, heading = np.atleast_2d(x), np.atleast_2d(y), np.atleast_2d(heading)
    n = x.shape[0]
    if not active:
        return [Feasibility(checks=()) for _ in range(n)]
    failures: list[list[CheckFailure]] = [[] for _ in range(n)]
    worst: list[dict[str, float]] = [{} for _ in range(n)]
    for check, values, bad, times, who in _measured(scene, limits, x, y, heading):
        peak = values.min(axis=1) if check in CLEARANCE_CHECKS else values.max(axis=1)
        for i in range(n):
            worst[i][check] = float(peak[i])
            if bad[i].any():
                j = int(np.argmax(bad[i]))
                failures[i].append(
                    CheckFailure(
                        check,
                        float(times[j]),
                        float(values[i, j]),
                        limits.limit(check),
                        None if who is None else scene.agent_ids[int(who[i, j])],
                    )
                )
    return [
        Feasibility(checks=active, failures=tuple(failures[i]), worst=MappingProxyType(worst[i]))
        for i in range(n)
    ]


def _measured(
    scene: Scene, limits: FeasibilityLimits, x: np.ndarray, y: np.ndarray, heading: np.ndarray
):
    """Per active check, in :data:`CHECKS` order: ``(check, values (n, k), broken (n, k),
    times (k,), pedestrian index (n, k) or None)`` -- the one rule both
    :func:`check_motion` and the repair's candidate filter apply."""
    active = limits.active
    t = scene.t
    dist = scene.distances(x, y)
    bounds = scene.bounds(limits)
    tm = np.empty(max(2 * len(t) - 1, 0))
    tm[0::2], tm[1::2] = t, (t[1:] + t[:-1]) / 2
    times = {"map": tm, "pedestrians": t, "follower": t}
    for check in CLEARANCE_CHECKS:
        if check in active and check in dist:
            values = dist[check]
            yield (
                check,
                values,
                values < bounds[check] - 1e-9,
                times[check],
                dist["pedestrian_index"] if check == "pedestrians" else None,
            )
    if len(t) > 2:
        for check, (values, tk) in _kinematics(t, x, y, heading).items():
            if check in active:
                yield check, values, values > limits.limit(check) + 1e-9, tk, None


# --------------------------------------------------------------------------------------------
# Repair: the same goal distance and misalignment along a collision-free route
# --------------------------------------------------------------------------------------------

#: Lateral resolution (metres of arc) and reach of the repair's grid.
REPAIR_STEP_M = 0.02
REPAIR_REACH_M = 3.0


def _arc_positions(gx, gy, ux: float, uy: float, dist: np.ndarray, offset: np.ndarray):
    """Positions on the circle of radius ``dist`` around the goal, ``offset`` metres of arc
    from the straight line (positive counter-clockwise). Shapes broadcast."""
    phi = offset / np.maximum(dist, 1e-6)
    phi = np.clip(phi, -math.pi, math.pi)
    c, s = np.cos(phi), np.sin(phi)
    return gx + dist * (c * ux - s * uy), gy + dist * (s * ux + c * uy)


def repair_motion(
    scene: Scene,
    limits: FeasibilityLimits,
    motion: Mapping[str, np.ndarray],
    *,
    gx,
    gy,
    ux: float,
    uy: float,
    side: int,
    first_failure: float | None = None,
) -> dict | None:
    """Move one trajectory's path around walls and people, keeping ``d'(t)`` and ``θ'(t)``.

    The robot keeps its goal distance and misalignment at every frame and moves along the
    circle of radius ``d'(t)`` around the goal, by a lateral offset ``s(t)`` (metres of arc;
    ``s(0) = 0``: it starts where the recorded robot started). Candidate offsets:

    1. **routes over the grid**: cells (frame, offset :data:`REPAIR_STEP_M` apart, up to
       :data:`REPAIR_REACH_M` either side) where the robot would break a clearance bound,
       plus a margin, are blocked; scikit-image's ``graph.MCP`` finds the cheapest route
       from the start through free cells (one frame per step, at most the speed limit
       sideways; a cell costs more the further it lies from the straight line), and the
       route is smoothed with Gaussian filters of several widths;
    2. **local deformations**: smooth swerves (a quintic smoothstep, zero speed and
       acceleration at both ends) of several sizes, sides and durations around the first
       failure -- off the line and back, or off the line for good.

    Every candidate is checked (:func:`check_motion`: every check, kinematics included);
    the one with the smallest largest offset that passes all of them is the repair.

    Parameters
    ----------
    scene, limits
    motion : mapping
        One behaviour's ``dist`` and ``theta`` (goal distance, m, and misalignment, rad in
        [0, pi]), shape (m,) each, at the scene's frame times.
    gx, gy : float or ndarray of shape (m,)
        The goal, world metres.
    ux, uy : float
        Unit vector from the goal toward the start (the straight line the synthesis uses).
    side : {+1, -1}
        heading = bearing to goal - side * misalignment.
    first_failure : float, optional
        When the unrepaired path first breaks a clearance bound, seconds (centres the
        swerves; default the middle of the window).

    Returns
    -------
    dict or None
        ``x``, ``y``, ``heading`` (shape (m,)) and ``offset`` (metres of arc per frame), or
        None when no candidate passes every check.
    """
    dist, theta, t = np.asarray(motion["dist"]), np.asarray(motion["theta"]), scene.t
    m = len(t)
    gxa, gya = np.broadcast_to(gx, (m,)), np.broadcast_to(gy, (m,))
    t_fail = float(t[m // 2]) if first_failure is None else float(first_failure)
    offset = np.concatenate([_routes(scene, limits, dist, gxa, gya, ux, uy), _swerves(t, t_fail)])
    offset[:, 0] = 0.0
    x, y = _arc_positions(gxa[None], gya[None], ux, uy, dist[None], offset)
    heading = wrap_angle(np.arctan2(gya[None] - y, gxa[None] - x) - side * theta[None])
    ok = _passes(scene, limits, x, y, heading)
    if not ok.any():
        return None
    size = np.where(ok, np.abs(offset).max(axis=1), np.inf)
    i = int(np.argmin(size))
    return {"x": x[i], "y": y[i], "heading": heading[i], "offset": offset[i]}


#: Extra room the grid routes keep around blocked cells (so smoothing stays clear), metres,
#: and the Gaussian widths (frames) they are smoothed with; 0 is the route itself.
_REPAIR_MARGINS_M = (0.15, 0.05)
_REPAIR_SMOOTHING = (4.0, 3.0, 2.0, 1.0, 0.0)
#: The swerves: sizes (metres), durations of the move aside (seconds), holds (seconds).
_SWERVE_SIZES_M = tuple(np.round(np.arange(0.1, 1.55, 0.1), 2))
_SWERVE_DURATIONS_S = (1.0, 2.0, 3.0, 4.0)
_SWERVE_HOLDS_S = (0.0, 1.0, 2.0, None)  # None: stays aside


def _routes(scene: Scene, limits: FeasibilityLimits, dist, gx, gy, ux, uy) -> np.ndarray:
    """Smoothed minimum-cost routes over the (frame, offset) grid, shape (k, m)."""
    from scipy.ndimage import gaussian_filter1d
    from skimage.graph import MCP

    t = scene.t
    m = len(t)
    half = int(round(REPAIR_REACH_M / REPAIR_STEP_M))
    offsets = np.arange(-half, half + 1) * REPAIR_STEP_M
    cx, cy = _arc_positions(gx[:, None], gy[:, None], ux, uy, dist[:, None], offsets[None])
    dt = float(np.median(np.diff(t))) if m > 1 else 1.0
    reach = max(1, int(math.ceil(limits.speed * dt / REPAIR_STEP_M)))
    moves = [(1, k) for k in range(-reach, reach + 1)]
    out = []
    for margin in _REPAIR_MARGINS_M:
        blocked = _blocked(scene, limits, cx, cy, margin)
        blocked[0] = True
        blocked[0, half] = False  # the start: where the recorded robot stood
        costs = np.where(blocked, np.inf, 1.0 + np.abs(offsets)[None, :] / REPAIR_REACH_M)
        mcp = MCP(costs, offsets=moves)
        cumulative, _ = mcp.find_costs([(0, half)])
        last = cumulative[-1]
        if not np.isfinite(last).any():
            continue
        route = offsets[[c for _, c in mcp.traceback((m - 1, int(np.argmin(last))))]]
        padded = np.r_[np.zeros(m), route]  # at rest on the line before the window
        for sigma in _REPAIR_SMOOTHING:
            out.append(gaussian_filter1d(padded, sigma, mode="nearest")[m:] if sigma else route)
    return np.array(out).reshape(-1, m)


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (u * (6.0 * u - 15.0) + 10.0)


def _swerves(t: np.ndarray, t_fail: float) -> np.ndarray:
    """Smooth swerves around ``t_fail``, shape (k, m): every size, side, duration, hold."""
    rows = []
    for duration in _SWERVE_DURATIONS_S:
        for start in np.arange(max(0.0, t_fail - duration - 1.0), t_fail + 1e-9, 0.4):
            aside = _smoothstep((t - start) / duration)
            for hold in _SWERVE_HOLDS_S:
                back = (
                    0.0 if hold is None else _smoothstep((t - start - duration - hold) / duration)
                )
                rows.append(aside - back)
    shapes = np.array(rows)
    sizes = np.array(_SWERVE_SIZES_M)
    return np.concatenate(
        [shapes[:, None, :] * sizes[None, :, None], -shapes[:, None, :] * sizes[None, :, None]]
    ).reshape(-1, len(t))


def _passes(
    scene: Scene, limits: FeasibilityLimits, x: np.ndarray, y: np.ndarray, heading: np.ndarray
) -> np.ndarray:
    """bool (n,): which trajectories pass every active check (:func:`check_motion`'s rule,
    without the reports)."""
    ok = np.ones(x.shape[0], dtype=bool)
    for _, _, bad, _, _ in _measured(scene, limits, x, y, heading):
        ok &= ~bad.any(axis=1)
    return ok


def _blocked(
    scene: Scene, limits: FeasibilityLimits, cx: np.ndarray, cy: np.ndarray, margin: float = 0.0
) -> np.ndarray:
    """Cells (frames x offsets) where a robot would break a clearance bound by ``margin``."""
    m, k = cx.shape
    blocked = np.zeros((m, k), dtype=bool)
    active = limits.active
    bounds = scene.bounds(limits)
    if "map" in active and scene.walls is not None:
        wall = scene.walls.distance(cx, cy)
        # the frame points of the map bound (every other entry: frames, then midpoints)
        blocked |= wall < bounds["map"][0::2, None] + margin
    if "pedestrians" in active and scene.agents.shape[1]:
        d = np.hypot(
            scene.agents[:, None, :, 0] - cx[..., None], scene.agents[:, None, :, 1] - cy[..., None]
        )
        d = np.where(np.isnan(d), np.inf, d).min(axis=-1)
        blocked |= d < bounds["pedestrians"][:, None] + margin
    if "follower" in active:
        d = np.hypot(scene.human[:, None, 0] - cx, scene.human[:, None, 1] - cy)
        blocked |= d < bounds["follower"][:, None] + margin
    return blocked


def clearance_series(scene: Scene, x, y) -> dict[str, np.ndarray]:
    """Nearest wall, pedestrian and follower over time for one robot trajectory.

    Returns
    -------
    dict
        ``t`` (m,), ``map`` (m,) or absent without a map, ``pedestrians`` (m,; inf where
        no pedestrian is present), ``follower`` (m,); metres.
    """
    d = scene.distances(np.atleast_2d(x), np.atleast_2d(y))
    out = {"t": scene.t, "pedestrians": d["pedestrians"][0], "follower": d["follower"][0]}
    if "map" in d:
        out["map"] = d["map"][0][0::2]
    return out
