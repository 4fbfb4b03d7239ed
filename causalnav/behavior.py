"""Counterfactual robot trajectories from a search solution (``SPEC.md`` §7, paper §study).

The paper's counterfactual videos were made by letting the robot "follow the average cluster
means of alternative ``robot_pos_change`` and ``robot_rotation_change`` clusters": position
along a straight line toward the goal, rotations down-scaled but never increased, the two
applied independently and in sync; the follower and pedestrians kept unchanged. Here:

* goal distance ``d'(t) = max(d_0 + c_pos(t), d_min)`` along the straight line from the
  robot's start to the goal (``d_min`` = 1 cm: the robot stops just short of the goal so its
  bearing to the goal, and with it the misalignment, stays defined);
* misalignment ``theta'(t) = clip(theta_0 + c_rot(t), 0, pi)`` on the same side of the goal
  direction as the original (the sign of the original's initial signed misalignment), i.e.
  heading ``= bearing to goal - s * theta'(t)``;
* ``c_pos``, ``c_rot`` are the solution clusters' centroids on the ``K + 1`` point grid
  (1 Hz), linearly interpolated to the bundle's frame times;
* follower and pedestrians replayed unchanged (``follower="replay"``, the paper), or the
  follower re-simulated with the simulator's follower model (``follower="resimulate"``,
  simulated bundles only; pedestrians are still replayed);
* a trajectory that crosses an occupied cell of the sample's scene map is flagged
  (:class:`Collisions`), the original's as well for comparison.

**Round trip.** The Tbl. 1 features of the synthesized frames, computed by exactly the code
that computes them for data (:func:`causalnav.features.features_from_arrays`), must
discretize back to the solution's position and rotation clusters; :func:`round_trip` checks
it and says why when it does not (the goal clip, the 0 / 180 degree clip).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
import pandas as pd

from .exceptions import ConfigError
from .features import OUTCOMES, Features, features_from_arrays, misalignment, wrap_angle

if TYPE_CHECKING:  # pragma: no cover
    from .bundle import Bundle
    from .maps import OccupancyMap

__all__ = [
    "FOLLOWER_MODES",
    "GOAL_STANDOFF_M",
    "Collisions",
    "Counterfactual",
    "synthesize",
    "round_trip",
    "find_collisions",
    "frames_features",
    "search_space",
]

#: How the follower behaves in the counterfactual.
FOLLOWER_MODES = ("replay", "resimulate")
#: The counterfactual robot stops this far short of the goal (metres), never on it.
GOAL_STANDOFF_M = 0.01

_POS, _ROT = "robot_pos_change", "robot_rotation_change"
_TOT, _INIT = "total_robot_rotation", "initial_robot_rotation"
_BEHAVIOUR = (_POS, _ROT, _TOT, _INIT)
_RATING_COLUMNS = ("competence", "intention", "surprise")


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Collisions:
    """Where a robot trajectory crosses occupied map cells (the robot as a point).

    The path between consecutive frames is checked at steps of at most half a map cell, so
    a straight segment cannot skip a cell.

    Attributes
    ----------
    checked : bool
        False when the sample has no scene map (then nothing is flagged).
    scene_id : str or None
    frames : tuple of int
        Frame indices ``i`` whose position, or the path from frame ``i - 1`` to it, lies in
        an occupied cell.
    times : tuple of float
        The frame times of ``frames``, seconds.
    first_time : float or None
        When the path first enters an occupied cell, seconds (interpolated along the segment).
    first_point : (float, float) or None
        Where, world metres.
    """

    checked: bool
    scene_id: str | None = None
    frames: tuple[int, ...] = ()
    times: tuple[float, ...] = ()
    first_time: float | None = None
    first_point: tuple[float, float] | None = None

    @property
    def any(self) -> bool:
        """True when some frame is flagged."""
        return bool(self.frames)

    def describe(self) -> str:
        """One sentence, e.g. ``"crosses an occupied map cell at t = 3.2 s (6 frames)"``."""
        if not self.checked:
            return "not checked for collisions (the sample has no scene map)"
        if not self.frames:
            return "stays in free (or unknown) map cells"
        n = len(self.frames)
        return (f"crosses an occupied map cell at t = {self.first_time:.1f} s "
                f"({n} frame{'s' if n != 1 else ''} flagged)")

    def to_dict(self) -> dict:
        return {"checked": self.checked, "scene_id": self.scene_id,
                "frames": list(self.frames), "times": list(self.times),
                "first_time": self.first_time,
                "first_point": None if self.first_point is None else list(self.first_point)}


@dataclass(frozen=True, eq=False)
class Counterfactual:
    """A synthesized counterfactual robot behaviour next to the original one.

    Attributes
    ----------
    sample_id, participant_id : str
    target : str
        The target the solution was searched for (``"competence"``, ``"intention"``,
        ``"both"``).
    follower : {"replay", "resimulate"}
    original : DataFrame
        The sample's frames, as in the bundle.
    frames : DataFrame
        The counterfactual frames in the bundle format: same columns and times; robot pose
        replaced (heading wrapped to [-pi, pi)); follower replaced when re-simulated;
        ``sample_id`` gets the suffix ``"_cf"`` and the ratings are NaN (nobody rated it).
    solution : mapping of str to int
        The state the behaviour realises (the search's solution, over the target's parents).
    start : mapping of str to int
        The original's interval codes (every non-outcome variable).
    codes : mapping of str to int
        The interval codes of the synthesized trajectory, computed from ``frames`` exactly
        as for data: the round trip.
    position_cluster, rotation_cluster : int
        The clusters whose centroids the robot follows.
    grid_times : ndarray of shape (K + 1,), seconds
    position_centroid : ndarray of shape (K + 1,), metres
        ``c_pos`` on the grid.
    rotation_centroid : ndarray of shape (K + 1,), radians
        ``c_rot`` on the grid.
    distance : ndarray of shape (n_frames,), metres
        The counterfactual goal distance ``d'(t)`` at the frame times (after the goal clip).
    misalignment : ndarray of shape (n_frames,), radians in [0, pi]
        ``theta'(t)`` at the frame times (after the clip).
    d0, theta0 : float
        The original's goal distance (m) and misalignment (rad) at t = 0.
    side : {+1, -1}
        Which side of the goal direction the heading lies on: heading = bearing - side *
        theta'. The original's sign of ``wrap(bearing - heading)`` at t = 0.
    goal_clipped : tuple of int
        Frames where ``d_0 + c_pos(t)`` would be below :data:`GOAL_STANDOFF_M` (the robot
        waits at the goal instead of passing through it).
    rotation_clipped : tuple of int
        Frames where ``theta_0 + c_rot(t)`` fell outside [0, pi].
    rotation_clip_bound : {"0", "pi", "both", None}
        Which bound clipped.
    collisions, original_collisions : Collisions
    scene_id : str or None
    occupancy_map : OccupancyMap or None
        The sample's scene map (for figures).
    probabilities, original_probabilities : mapping of str to float
        ``P(outcome = 1 | every observed variable)`` of the counterfactual and of the
        original (full evidence, including the follower's motion), per outcome.
    window_s : float
    """

    sample_id: str
    participant_id: str
    target: str
    follower: str
    original: pd.DataFrame
    frames: pd.DataFrame
    solution: Mapping[str, int]
    start: Mapping[str, int]
    codes: Mapping[str, int]
    position_cluster: int
    rotation_cluster: int
    grid_times: np.ndarray
    position_centroid: np.ndarray
    rotation_centroid: np.ndarray
    distance: np.ndarray
    misalignment: np.ndarray
    d0: float
    theta0: float
    side: int
    goal_clipped: tuple[int, ...]
    rotation_clipped: tuple[int, ...]
    rotation_clip_bound: str | None
    collisions: Collisions
    original_collisions: Collisions
    scene_id: str | None
    occupancy_map: Any = field(default=None, repr=False)
    probabilities: Mapping[str, float] = field(default_factory=dict)
    original_probabilities: Mapping[str, float] = field(default_factory=dict)
    window_s: float = 8.0

    @property
    def times(self) -> np.ndarray:
        """Frame times, seconds, shape (n_frames,)."""
        return self.frames["t"].to_numpy(dtype=float)

    @property
    def notes(self) -> tuple[str, ...]:
        """What to know about this trajectory, in words (clips, collisions, follower)."""
        out = []
        if self.goal_clipped:
            t = self.times[self.goal_clipped[0]]
            over = max(0.0, -float(self.d0 + np.min(self.position_centroid)))
            out.append(f"the position cluster ends {_m(over)} past the goal (the robot starts "
                       f"{_m(self.d0)} from it); it waits at the goal from t = {t:.1f} s "
                       "instead")
        if self.rotation_clipped:
            bound = {"0": "0° (facing the goal)", "pi": "180° (facing away)",
                     "both": "0° and 180°"}[self.rotation_clip_bound or "0"]
            out.append(f"the rotation cluster asks for more turning than the misalignment "
                       f"allows (it starts {math.degrees(self.theta0):.0f}° off the goal); "
                       f"the misalignment is held at {bound} in "
                       f"{len(self.rotation_clipped)} frame(s)")
        if self.collisions.checked:
            out.append(f"the counterfactual robot {self.collisions.describe()}"
                       + ("" if not self.original_collisions.any else
                          f"; the original robot {self.original_collisions.describe()}"))
        if self.follower == "replay":
            out.append("the follower and pedestrians are replayed unchanged (as in the paper)")
        else:
            out.append("the follower is re-simulated with the simulator's follower model; "
                       "pedestrians are replayed unchanged")
        return tuple(out)

    def to_dict(self) -> dict:
        """A JSON-safe summary (no frames)."""
        return {
            "sample_id": self.sample_id, "target": self.target, "follower": self.follower,
            "solution": dict(self.solution), "start": dict(self.start),
            "codes": dict(self.codes),
            "position_cluster": self.position_cluster, "rotation_cluster": self.rotation_cluster,
            "goal_clipped": list(self.goal_clipped),
            "rotation_clipped": list(self.rotation_clipped),
            "rotation_clip_bound": self.rotation_clip_bound,
            "collisions": self.collisions.to_dict(),
            "original_collisions": self.original_collisions.to_dict(),
            "probabilities": dict(self.probabilities),
            "original_probabilities": dict(self.original_probabilities),
            "notes": list(self.notes),
        }


def _m(v: float) -> str:
    v = abs(float(v))
    return f"{v:.2f} m" if v < 0.995 else f"{v:.1f} m"


# --------------------------------------------------------------------------------------------
# Features of one sample's frames (the same code as for data)
# --------------------------------------------------------------------------------------------

def frames_features(frames: pd.DataFrame, *, window_s: float = 8.0, n_steps: int = 8,
                    high_threshold: float = 4.0) -> Features:
    """Tbl. 1 features of one sample's frames (a bundle sample or a counterfactual).

    Goes through :func:`causalnav.features.features_from_arrays`, the code that computes
    features for a bundle.

    Parameters
    ----------
    frames : DataFrame
        One sample in the bundle format (``t``, robot, goal and human poses; ratings
        optional).
    window_s, n_steps, high_threshold
        As the bundle's meta and the model's ``n_steps``.
    """
    col = lambda c: frames[c].to_numpy(dtype=float)  # noqa: E731
    rating = {o: (float(frames[o].iloc[0]) if o in frames and len(frames) else np.nan)
              for o in OUTCOMES}
    return features_from_arrays(
        col("t"), col("robot_x"), col("robot_y"), col("robot_theta"), col("goal_x"),
        col("goal_y"), col("human_x"), col("human_y"), window_s=window_s, n_steps=n_steps,
        sample_id=str(frames["sample_id"].iloc[0]) if "sample_id" in frames else "trajectory",
        participant_id=str(frames["participant_id"].iloc[0]) if "participant_id" in frames
        else "", high_threshold=high_threshold, **rating)


def _codes_of(model, features: Features) -> dict[str, int]:
    codes = model.encode(features)
    return {v: int(codes[v].iloc[0]) for v in codes.columns if v not in OUTCOMES}


def _full_evidence(model, features: Features) -> dict[str, float]:
    return {o: float(model.predict_proba(features, o)[0]) for o in OUTCOMES}


# --------------------------------------------------------------------------------------------
# Collisions
# --------------------------------------------------------------------------------------------

def find_collisions(t, x, y, occupancy_map: "OccupancyMap | None",
                    scene_id: str | None = None) -> Collisions:
    """Frames where a point robot's path crosses occupied cells of ``occupancy_map``.

    Parameters
    ----------
    t : array_like of shape (n,), seconds
    x, y : array_like of shape (n,), world metres
    occupancy_map : OccupancyMap or None
        None gives ``Collisions(checked=False)``.
    scene_id : str, optional
        Recorded in the result.
    """
    if occupancy_map is None:
        return Collisions(checked=False, scene_id=scene_id)
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    step = occupancy_map.resolution / 2.0
    hit_frames = []
    first_time = first_point = None
    if len(t) and bool(occupancy_map.is_occupied(x[0], y[0])):
        hit_frames.append(0)
        first_time, first_point = float(t[0]), (float(x[0]), float(y[0]))
    if len(t) > 1:
        seg = np.hypot(np.diff(x), np.diff(y))
        n_sub = np.maximum(np.ceil(seg / step).astype(int), 1)
        # points along every segment (i-1 -> i], fractions in (0, 1]
        owner = np.repeat(np.arange(1, len(t)), n_sub)
        frac = (np.arange(n_sub.sum()) - np.repeat(np.cumsum(n_sub) - n_sub, n_sub) + 1) \
            / np.repeat(n_sub, n_sub)
        px = x[owner - 1] + frac * (x[owner] - x[owner - 1])
        py = y[owner - 1] + frac * (y[owner] - y[owner - 1])
        occ = np.asarray(occupancy_map.is_occupied(px, py), dtype=bool)
        if occ.any():
            hit_frames.extend(np.unique(owner[occ]).tolist())
            if first_time is None:
                j = int(np.flatnonzero(occ)[0])
                i = owner[j]
                first_time = float(t[i - 1] + frac[j] * (t[i] - t[i - 1]))
                first_point = (float(px[j]), float(py[j]))
    frames = tuple(sorted(set(int(i) for i in hit_frames)))
    return Collisions(checked=True, scene_id=scene_id, frames=frames,
                      times=tuple(float(t[i]) for i in frames), first_time=first_time,
                      first_point=first_point)


# --------------------------------------------------------------------------------------------
# Synthesis
# --------------------------------------------------------------------------------------------

def _solution_state(solution: Any) -> tuple[dict, str | None]:
    """(state mapping, target or None) from a SearchResult, an Explanation or a mapping."""
    result = getattr(solution, "result", solution)  # an Explanation carries its SearchResult
    if hasattr(result, "status") and hasattr(result, "solution"):
        if result.status != "solved":
            hint = ("it is already above epsilon, nothing needs to change"
                    if result.status == "already_high" else
                    "no supported state reaches epsilon; try a lower --epsilon or "
                    "--min-support")
            raise ConfigError(f"the search result has status {result.status!r}, so there is "
                              f"no solution to synthesize ({hint}).")
        return dict(result.solution), result.target
    if isinstance(solution, Mapping):
        return dict(solution), None
    raise ConfigError(f"solution={type(solution).__name__}: expected a solved SearchResult, "
                      "an Explanation or a mapping variable -> interval index.")


def _side(frames: pd.DataFrame) -> int:
    """Sign of wrap(bearing - heading) at the start; the first non-zero one if that is 0."""
    bearing = np.arctan2(frames["goal_y"].to_numpy(float) - frames["robot_y"].to_numpy(float),
                         frames["goal_x"].to_numpy(float) - frames["robot_x"].to_numpy(float))
    signed = wrap_angle(bearing - frames["robot_theta"].to_numpy(float))
    nz = np.flatnonzero(np.abs(signed) > 1e-12)
    if len(nz) == 0:
        return 1
    s = signed[nz[0]]
    # exactly pi is -pi after wrapping; either side is then the same pose
    return 1 if s > 0 else -1


def synthesize(model, bundle: "Bundle", sample_id: str, solution: Any, *,
               target: str | None = None, follower: str = "replay",
               random_state=0) -> Counterfactual:
    """The counterfactual robot behaviour that realises a search solution for one sample.

    Parameters
    ----------
    model : CausalModel
        Fitted; its discretizer gives the cluster centroids.
    bundle : Bundle
        Holds the sample (and its scene map, if any).
    sample_id : str
    solution : SearchResult, Explanation or mapping of str to int
        A solved search result (or an :class:`~causalnav.explain.Explanation` holding one),
        or a state ``{variable: interval}``. Position and rotation clusters missing from a
        mapping are the sample's own.
    target : {"competence", "intention", "both"}, optional
        Recorded in the result and used by :func:`round_trip` (default: the search result's
        target, else "competence").
    follower : {"replay", "resimulate"}
        ``"resimulate"`` needs a bundle made by :func:`causalnav.simulate.simulate_bundle`.
    random_state : int, Generator or None
        The follower model's noise (``"resimulate"`` only).

    Returns
    -------
    Counterfactual

    Raises
    ------
    ConfigError
        Unknown sample, unsolved search result, an interval that does not exist, an unknown
        target or follower mode, or ``"resimulate"`` on a bundle that is not simulated.
    """
    if follower not in FOLLOWER_MODES:
        raise ConfigError(f"follower={follower!r}: expected one of {', '.join(FOLLOWER_MODES)} "
                          "('replay' keeps the recorded follower, as the paper did).")
    state, found_target = _solution_state(solution)
    target = target or found_target or "competence"
    if target not in (*OUTCOMES, "both"):
        raise ConfigError(f"target={target!r}: expected one of {', '.join(OUTCOMES)}, both "
                          "(the outcome the solution was searched for).")
    meta = bundle.meta
    original = bundle.sample(sample_id)
    n_steps = int(model.n_steps)
    feats = frames_features(original, window_s=meta.window_s, n_steps=n_steps,
                            high_threshold=meta.high_threshold)
    start = _codes_of(model, feats)
    disc = model.discretizer_
    unknown = [v for v in state if v not in start]
    if unknown:
        raise ConfigError(f"solution names {unknown}, which are not model variables; expected "
                          f"some of {list(start)}.")
    for v, i in state.items():
        k = model.cardinality_[v]
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < k:
            raise ConfigError(f"solution {v}={i!r} does not exist; expected an interval "
                              f"0..{k - 1}.")
    pos_c = int(state.get(_POS, start[_POS]))
    rot_c = int(state.get(_ROT, start[_ROT]))
    grid = np.asarray(disc.times_, dtype=float)
    c_pos = np.asarray(disc.centroids_[_POS][pos_c], dtype=float)
    c_rot = np.asarray(disc.centroids_[_ROT][rot_c], dtype=float)

    t = original["t"].to_numpy(dtype=float)
    rx, ry = original["robot_x"].to_numpy(float), original["robot_y"].to_numpy(float)
    gx, gy = original["goal_x"].to_numpy(float), original["goal_y"].to_numpy(float)
    # the start pose on the grid's t = 0 (the features hold end values the same way)
    x0, y0 = float(np.interp(grid[0], t, rx)), float(np.interp(grid[0], t, ry))
    gx0, gy0 = float(np.interp(grid[0], t, gx)), float(np.interp(grid[0], t, gy))
    d0 = math.hypot(gx0 - x0, gy0 - y0)
    theta0 = float(feats.scalars[_INIT][0])
    side = _side(original)
    if d0 > 1e-9:
        ux, uy = (x0 - gx0) / d0, (y0 - gy0) / d0  # from the goal toward the start
    else:  # the robot starts on the goal: back away opposite to its heading
        th0 = float(np.interp(grid[0], t, np.unwrap(original["robot_theta"].to_numpy(float))))
        ux, uy = -math.cos(th0), -math.sin(th0)

    raw_d = d0 + np.interp(t, grid, c_pos)
    dist = np.maximum(raw_d, GOAL_STANDOFF_M)
    goal_clipped = tuple(int(i) for i in np.flatnonzero(raw_d < GOAL_STANDOFF_M))
    raw_th = theta0 + np.interp(t, grid, c_rot)
    theta = np.clip(raw_th, 0.0, math.pi)
    low, high = raw_th < 0.0, raw_th > math.pi
    rotation_clipped = tuple(int(i) for i in np.flatnonzero(low | high))
    bound = ("both" if low.any() and high.any() else "0" if low.any()
             else "pi" if high.any() else None)

    cx, cy = gx + ux * dist, gy + uy * dist
    bearing = np.arctan2(gy - cy, gx - cx)
    heading = wrap_angle(bearing - side * theta)

    frames = original.copy()
    frames["robot_x"], frames["robot_y"], frames["robot_theta"] = cx, cy, heading
    frames["sample_id"] = f"{sample_id}_cf"
    for c in _RATING_COLUMNS:
        if c in frames:
            frames[c] = np.nan
    if follower == "resimulate":
        frames = _resimulate_follower(bundle, original, frames, random_state)

    cf_feats = frames_features(frames, window_s=meta.window_s, n_steps=n_steps,
                               high_threshold=meta.high_threshold)
    codes = _codes_of(model, cf_feats)
    scene = _scene_of(original)
    occ_map = bundle.maps.get(scene) if scene else None
    return Counterfactual(
        sample_id=str(sample_id), participant_id=str(original["participant_id"].iloc[0]),
        target=str(target), follower=follower, original=original, frames=frames,
        solution=MappingProxyType({k: int(v) for k, v in state.items()}),
        start=MappingProxyType(start), codes=MappingProxyType(codes),
        position_cluster=pos_c, rotation_cluster=rot_c, grid_times=_ro(grid),
        position_centroid=_ro(c_pos), rotation_centroid=_ro(c_rot), distance=_ro(dist),
        misalignment=_ro(theta), d0=d0, theta0=theta0, side=side,
        goal_clipped=goal_clipped, rotation_clipped=rotation_clipped,
        rotation_clip_bound=bound,
        collisions=find_collisions(t, cx, cy, occ_map, scene),
        original_collisions=find_collisions(t, rx, ry, occ_map, scene),
        scene_id=scene, occupancy_map=occ_map,
        probabilities=MappingProxyType(_full_evidence(model, cf_feats)),
        original_probabilities=MappingProxyType(_full_evidence(model, feats)),
        window_s=float(meta.window_s),
    )


def _ro(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


def _scene_of(frames: pd.DataFrame) -> str | None:
    if "scene_id" not in frames or not len(frames):
        return None
    s = frames["scene_id"].iloc[0]
    return str(s) if isinstance(s, str) and s else None


def _resimulate_follower(bundle, original: pd.DataFrame, frames: pd.DataFrame,
                         random_state) -> pd.DataFrame:
    from .simulate import participants_from_bundle, simulate_follower

    if not bundle.is_simulated:
        raise ConfigError(
            f"follower='resimulate' needs a simulated bundle (made by `python -m causalnav "
            f"simulate`), whose follower model is known; {bundle.source or bundle.meta.name!r} "
            "is not one. Use follower='replay' (the paper's choice).")
    pid = str(original["participant_id"].iloc[0])
    people = participants_from_bundle(bundle)
    if pid not in people:
        raise ConfigError(f"participant {pid!r} is not among the simulator's participants "
                          f"({len(people)}); the bundle was edited after simulation. Use "
                          "follower='replay'.")
    t = frames["t"].to_numpy(float)
    robot = frames[["robot_x", "robot_y", "robot_theta"]].to_numpy(float)
    human0 = original[["human_x", "human_y", "human_theta"]].to_numpy(float)[0]
    scene = _scene_of(original)
    human = simulate_follower(t, robot, human0, random_state=random_state,
                              params=people[pid].follower,
                              occupancy_map=bundle.maps.get(scene) if scene else None)
    out = frames.copy()
    out["human_x"], out["human_y"] = human[:, 0], human[:, 1]
    out["human_theta"] = wrap_angle(human[:, 2])
    return out


# --------------------------------------------------------------------------------------------
# Round trip
# --------------------------------------------------------------------------------------------

def round_trip(model, cf: Counterfactual) -> dict:
    """Do the synthesized trajectory's features discretize back to the solution's clusters?

    Recomputes the features of ``cf.frames`` (the code path of data) and encodes them with
    ``model``.

    Returns
    -------
    dict
        ``ok`` (position and rotation clusters both match), then per variable of the
        behaviour (``robot_pos_change``, ``robot_rotation_change``, and, for information,
        ``total_robot_rotation`` and ``initial_robot_rotation``) ``{"expected", "got",
        "ok"}``; ``expected`` is the solution's interval (the sample's own where the
        solution does not name the variable). ``max_deviation`` gives the largest grid
        difference between the synthesized series and the centroid (metres / degrees), and
        ``reasons`` explains every mismatch in words (goal clip, 0/180 degree clip,
        a solution that changes the initial misalignment, which no trajectory starting from
        the sample's pose can do). ``state``, ``probability`` (criterion: min over the
        targets), ``probabilities`` and ``support`` describe the parent state the
        trajectory really lands in, per the model; ``solution_state_reached`` is True when
        that is the solution itself.
    """
    feats = frames_features(cf.frames, window_s=cf.window_s, n_steps=int(model.n_steps))
    got = _codes_of(model, feats)
    expected = {v: int(cf.solution.get(v, cf.start[v])) for v in _BEHAVIOUR}
    out: dict[str, Any] = {}
    for v in _BEHAVIOUR:
        out[v] = {"expected": expected[v], "got": got[v], "ok": got[v] == expected[v]}
    dev_pos = float(np.max(np.abs(feats.series[_POS][0] - cf.position_centroid)))
    dev_rot = float(np.degrees(np.max(np.abs(feats.series[_ROT][0] - cf.rotation_centroid))))
    out["max_deviation"] = {_POS: dev_pos, _ROT: dev_rot}
    reasons = []
    if not out[_POS]["ok"]:
        why = ("the goal clip (the cluster would pass the goal; the robot waits there)"
               if cf.goal_clipped else "an unexplained difference (please report it)")
        reasons.append(f"position cluster {expected[_POS]} came back as {got[_POS]} because of "
                       f"{why}; the series differs from the centroid by up to {dev_pos:.2f} m")
    if not out[_ROT]["ok"]:
        if cf.rotation_clipped:
            b = {"0": "0°", "pi": "180°", "both": "0° and 180°"}[cf.rotation_clip_bound]
            why = (f"the misalignment clip at {b} (it starts {math.degrees(cf.theta0):.0f}° "
                   "off the goal)")
        elif cf.goal_clipped:
            why = "the goal clip (at the goal the bearing, and so the misalignment, changes)"
        else:
            why = "an unexplained difference (please report it)"
        reasons.append(f"rotation cluster {expected[_ROT]} came back as {got[_ROT]} because of "
                       f"{why}; the series differs from the centroid by up to {dev_rot:.0f}°")
    if not out[_INIT]["ok"]:
        reasons.append(f"the solution changes initial_robot_rotation to interval "
                       f"{expected[_INIT]}, but the trajectory starts from the sample's own "
                       f"pose (interval {got[_INIT]}); no trajectory can change where it "
                       "starts (informational, not part of ok)")
    if not out[_TOT]["ok"]:
        reasons.append(f"total_robot_rotation came back in interval {got[_TOT]}, not "
                       f"{expected[_TOT]}: the summed misalignment follows from the rotation "
                       "cluster and the start, it is not set independently (informational, "
                       "not part of ok)")
    out["ok"] = bool(out[_POS]["ok"] and out[_ROT]["ok"])
    out["reasons"] = reasons
    # What the model says of the state the trajectory really lands in (may differ from the
    # solution's when a clip moved a cluster or the summed misalignment moved a bin).
    space = search_space(model, cf.target)
    realised = tuple(got[v] for v in space.variables)
    per_target = {t: float(space.probability[t][realised]) for t in space.targets}
    out["state"] = dict(zip(space.variables, realised))
    out["probability"] = min(per_target.values())
    out["probabilities"] = per_target
    out["support"] = int(space.support[realised])
    out["solution_state_reached"] = all(got[v] == int(cf.solution[v]) for v in space.variables
                                        if v in cf.solution)
    return out


# --------------------------------------------------------------------------------------------
# Search spaces, built once per (fitted model, target)
# --------------------------------------------------------------------------------------------

_SPACES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def search_space(model, target: str):
    """``SearchSpace.from_model(model, target)``, cached per fitted model and target.

    The cache entry is dropped when the model is garbage-collected, and rebuilt when the
    model was refitted (its ``cbn_`` changed).
    """
    from .counterfactual import SearchSpace

    entry = _SPACES.get(model)
    cbn = getattr(model, "cbn_", None)
    if entry is None or entry[0] is not cbn:
        entry = (cbn, {})
        try:
            _SPACES[model] = entry
        except TypeError:  # not weak-referenceable: build without caching
            pass
    spaces = entry[1]
    if target not in spaces:
        spaces[target] = SearchSpace.from_model(model, target)
    return spaces[target]
