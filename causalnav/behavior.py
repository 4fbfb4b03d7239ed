"""Counterfactual robot trajectories from a search solution (docs/method.md, paper §V).

The paper's counterfactual videos were made by letting the robot "follow the average cluster
means of alternative ``robot_pos_change`` and ``robot_rotation_change`` clusters": position
along a straight line toward the goal, "rotations were down-scaled if smaller than the
cluster maximum but not increased", the two applied independently and in sync; the follower
and pedestrians kept unchanged. Here:

* goal distance ``d'(t) = max(d_0 + c_pos(t), d_min)`` along the straight line from the
  robot's start to the goal (``d_min`` = 1 cm: the robot stops just short of the goal so its
  bearing to the goal, and with it the misalignment, stays defined);
* misalignment ``theta'(t) = theta_0 + s * c_rot(t)`` on the same side of the goal direction
  as the original (the sign of the original's initial signed misalignment), i.e. heading
  ``= bearing to goal - side * theta'(t)``, with the paper's down-scaling
  ``s = min(1, theta_0 / max_t(-c_rot(t)), (pi - theta_0) / max_t(c_rot(t)))``
  (:func:`rotation_scale`): theta' never crosses 0 or pi and never turns more than the
  centroid. ``rotation="clip"`` keeps the older rule (add the centroid in full, clip to
  [0, pi]) as an option;
* ``c_pos``, ``c_rot`` are the solution clusters' centroids on the ``K + 1`` point grid
  (1 Hz), linearly interpolated to the bundle's frame times;
* follower and pedestrians replayed unchanged (``follower="replay"``, the paper), or the
  follower re-simulated with the simulator's follower model (``follower="resimulate"``,
  simulated bundles only; pedestrians are still replayed);
* a trajectory that crosses an occupied cell of the sample's scene map is flagged
  (:class:`Collisions`), the original's as well for comparison.

**Round trip.** The Tbl. 1 features of the synthesized frames, computed by exactly the code
that computes them for data (:func:`causalnav.features.features_from_arrays`), give the
trajectory's *realised state* (:attr:`Counterfactual.realised_state`) and the P the model
gives it. :func:`behaviour_space` computes the same for every (position, rotation) cluster
pair of a sample at once -- the table the realisable search (:mod:`causalnav.realisable`)
walks -- through the same synthesis code, so what is shown is what was judged.
:func:`round_trip` compares a trajectory with the clusters it was asked to follow and says
why they differ (the goal clip, the down-scaled or clipped rotation).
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
from .features import (OUTCOMES, Features, features_from_arrays, features_of_trajectories,
                       wrap_angle)

if TYPE_CHECKING:  # pragma: no cover
    from .bundle import Bundle
    from .maps import OccupancyMap
    from .realisable import BehaviourSpace

__all__ = [
    "FOLLOWER_MODES",
    "ROTATION_RULES",
    "GOAL_STANDOFF_M",
    "Collisions",
    "Counterfactual",
    "synthesize",
    "behaviour_space",
    "rotation_scale",
    "check_rotation",
    "round_trip",
    "find_collisions",
    "frames_features",
    "search_space",
]

#: How the follower behaves in the counterfactual.
FOLLOWER_MODES = ("replay", "resimulate")
#: How a rotation profile that would overshoot 0 or 180 degrees is applied (first: default).
ROTATION_RULES = ("scale", "clip")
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
        ``rotation="clip"`` only: frames where ``theta_0 + c_rot(t)`` fell outside [0, pi].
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
    mode : {"realisable", "paper"} or None
        The search mode of the solution (None for a hand-given state).
    rotation : {"scale", "clip"}
        The rotation rule used; ``rotation_scale`` is the factor ``s`` applied to the
        centroid (1.0 when it fits or with ``"clip"``).
    realised_state : mapping of str to int
        The state this trajectory really lands in, over the target's parents: ``codes``
        restricted to them. This is what the model judges the shown behaviour by.
    realised_probability : float
        ``P(target = 1 | realised_state)``, the minimum over the targets for ``"both"``.
    realised_probabilities : mapping of str to float
        Per target.
    realised_support : int
        Training count of ``realised_state``.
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
    mode: str | None = None
    rotation: str = "scale"
    rotation_scale: float = 1.0
    realised_state: Mapping[str, int] = field(default_factory=dict)
    realised_probability: float = float("nan")
    realised_probabilities: Mapping[str, float] = field(default_factory=dict)
    realised_support: int = 0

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
        if self.rotation == "scale" and self.rotation_scale < 1.0:
            out.append(f"the rotation cluster turns more than the misalignment allows (it "
                       f"starts {math.degrees(self.theta0):.0f}° off the goal); its profile "
                       f"is down-scaled to {100 * self.rotation_scale:.0f}% so the robot "
                       "turns just to the bound, never past it (the paper's rule)")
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

    def proximity(self) -> dict[str, float]:
        """How far the counterfactual robot is from the original, frame by frame.

        Returns
        -------
        dict
            ``mean_m``, ``max_m``: robot displacement (metres); ``mean_deg``, ``max_deg``:
            absolute heading difference (degrees, wrapped to [0, 180]).
        """
        o, f = self.original, self.frames
        d = np.hypot(f["robot_x"].to_numpy(float) - o["robot_x"].to_numpy(float),
                     f["robot_y"].to_numpy(float) - o["robot_y"].to_numpy(float))
        h = np.degrees(np.abs(wrap_angle(f["robot_theta"].to_numpy(float)
                                         - o["robot_theta"].to_numpy(float))))
        return {"mean_m": float(d.mean()), "max_m": float(d.max()),
                "mean_deg": float(h.mean()), "max_deg": float(h.max())}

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
            "mode": self.mode, "rotation": self.rotation,
            "rotation_scale": self.rotation_scale,
            "realised_state": dict(self.realised_state),
            "realised_probability": self.realised_probability,
            "realised_probabilities": dict(self.realised_probabilities),
            "realised_support": self.realised_support,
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

def _solution_state(solution: Any) -> tuple[dict, str | None, str | None]:
    """(state mapping, target or None, search mode or None) from a result or a mapping."""
    result = getattr(solution, "result", solution)  # an Explanation carries its SearchResult
    if hasattr(result, "status") and hasattr(result, "solution"):
        if result.status != "solved":
            hint = ("it is already above epsilon, nothing needs to change"
                    if result.status == "already_high" else
                    "no supported state reaches epsilon; try a lower epsilon or min_support")
            raise ConfigError(f"the search result has status {result.status!r}, so there is "
                              f"no solution to synthesize ({hint}).")
        return dict(result.solution), result.target, getattr(result, "mode", None)
    if isinstance(solution, Mapping):
        return dict(solution), None, None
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


@dataclass(frozen=True, eq=False)
class _Origin:
    """What every candidate behaviour of one sample starts from (computed once per sample)."""

    original: pd.DataFrame
    features: Features
    start: Mapping[str, int]  # the sample's interval codes (every non-outcome variable)
    t: np.ndarray             # frame times, seconds, shape (m,)
    grid: np.ndarray          # the discretizer's grid, seconds, shape (K + 1,)
    gx: np.ndarray
    gy: np.ndarray
    d0: float
    theta0: float
    side: int
    ux: float
    uy: float
    # frame t in grid interval [j0, j0 + 1] at fraction w (np.interp's weights)
    j0: np.ndarray
    w: np.ndarray


def _origin(model, bundle: "Bundle", sample_id: str) -> _Origin:
    meta = bundle.meta
    original = bundle.sample(sample_id)
    feats = frames_features(original, window_s=meta.window_s, n_steps=int(model.n_steps),
                            high_threshold=meta.high_threshold)
    grid = np.asarray(model.discretizer_.times_, dtype=float)
    t = original["t"].to_numpy(dtype=float)
    rx, ry = original["robot_x"].to_numpy(float), original["robot_y"].to_numpy(float)
    gx, gy = original["goal_x"].to_numpy(float), original["goal_y"].to_numpy(float)
    # the start pose on the grid's t = 0 (the features hold end values the same way)
    x0, y0 = float(np.interp(grid[0], t, rx)), float(np.interp(grid[0], t, ry))
    gx0, gy0 = float(np.interp(grid[0], t, gx)), float(np.interp(grid[0], t, gy))
    d0 = math.hypot(gx0 - x0, gy0 - y0)
    if d0 > 1e-9:
        ux, uy = (x0 - gx0) / d0, (y0 - gy0) / d0  # from the goal toward the start
    else:  # the robot starts on the goal: back away opposite to its heading
        th0 = float(np.interp(grid[0], t, np.unwrap(original["robot_theta"].to_numpy(float))))
        ux, uy = -math.cos(th0), -math.sin(th0)
    tc = np.clip(t, grid[0], grid[-1])
    j0 = np.clip(np.searchsorted(grid, tc, side="right") - 1, 0, len(grid) - 2)
    w = (tc - grid[j0]) / (grid[j0 + 1] - grid[j0])
    return _Origin(original=original, features=feats, start=MappingProxyType(
        _codes_of(model, feats)), t=t, grid=grid, gx=gx, gy=gy, d0=d0,
        theta0=float(feats.scalars[_INIT][0]), side=_side(original), ux=ux, uy=uy, j0=j0, w=w)


def _at_frames(o: _Origin, c: np.ndarray) -> np.ndarray:
    """Centroid rows ``c`` of shape (n, K + 1) at the frame times, shape (n, m)."""
    return c[:, o.j0] + o.w * (c[:, o.j0 + 1] - c[:, o.j0])


def rotation_scale(theta0: float, centroid) -> float:
    """The paper's down-scaling of a rotation profile: ``s`` in (0, 1].

    "Rotations were down-scaled if smaller than the cluster maximum but not increased": the
    misalignment ``theta0 + s * c_rot(t)`` must stay in [0, pi], so a profile that turns
    toward the goal by more than ``theta0`` (or away by more than ``pi - theta0``) is
    scaled down to just reach 0 (or pi); a profile that fits is kept (``s = 1``), never
    enlarged.

    Parameters
    ----------
    theta0 : float
        Initial misalignment, radians in [0, pi].
    centroid : array_like of shape (K + 1,)
        The rotation cluster's centroid ``theta_k - theta_0``, radians.

    Examples
    --------
    >>> import math
    >>> rotation_scale(math.radians(30), [0.0, -math.radians(20), -math.radians(60)])
    0.5
    >>> rotation_scale(math.radians(30), [0.0, -math.radians(10)])
    1.0
    """
    s = _rotation_scales(float(theta0), np.atleast_2d(np.asarray(centroid, dtype=float)))
    return float(s[0])


def _rotation_scales(theta0: float, c: np.ndarray) -> np.ndarray:
    toward = np.maximum(-c.min(axis=1), 0.0)
    away = np.maximum(c.max(axis=1), 0.0)
    s = np.ones(len(c))
    over = toward > theta0  # divide only where the bound is crossed (toward > 0 there)
    s[over] = np.minimum(s[over], theta0 / toward[over])
    over = away > math.pi - theta0
    s[over] = np.minimum(s[over], (math.pi - theta0) / away[over])
    return s


def _robot_motion(o: _Origin, c_pos: np.ndarray, c_rot: np.ndarray, rotation: str) -> dict:
    """Counterfactual robot poses of ``n`` behaviours of one sample, shape (n, m) each.

    One code path for one trajectory (:func:`synthesize`) and for every candidate at once
    (:func:`behaviour_space`): row ``i`` depends on ``c_pos[i]`` and ``c_rot[i]`` only.
    """
    raw_d = o.d0 + _at_frames(o, c_pos)
    dist = np.maximum(raw_d, GOAL_STANDOFF_M)
    rot = _at_frames(o, c_rot)
    if rotation == "scale":
        scale = _rotation_scales(o.theta0, c_rot)
        raw_th = o.theta0 + scale[:, None] * rot
    else:
        scale = np.ones(len(c_rot))
        raw_th = o.theta0 + rot
    # In "scale" mode the bounds are reached at most, never crossed: the clip only removes
    # rounding (a few ulp). In "clip" mode it is the rule itself.
    theta = np.clip(raw_th, 0.0, math.pi)
    cx, cy = o.gx + o.ux * dist, o.gy + o.uy * dist
    bearing = np.arctan2(o.gy - cy, o.gx - cx)
    heading = wrap_angle(bearing - o.side * theta)
    return {"x": cx, "y": cy, "heading": heading, "dist": dist, "theta": theta,
            "goal_clip": raw_d < GOAL_STANDOFF_M,
            "low": raw_th < -1e-12, "high": raw_th > math.pi + 1e-12, "scale": scale}


def check_rotation(rotation: str) -> str:
    """``rotation`` if it is one of :data:`ROTATION_RULES`, else a ConfigError naming them."""
    if rotation not in ROTATION_RULES:
        raise ConfigError(f"rotation={rotation!r}: expected one of {', '.join(ROTATION_RULES)} "
                          "('scale' down-scales a rotation that would overshoot, as the paper; "
                          "'clip' turns at full speed and holds at 0 or 180 degrees).")
    return rotation


def behaviour_space(model, bundle: "Bundle", sample_id: str, *,
                    rotation: str = "scale") -> "BehaviourSpace":
    """Every behaviour the robot controls for one sample, and the state each one realises.

    Each (position cluster, rotation cluster) pair is synthesized from the sample's own
    start exactly as :func:`synthesize` does it, its Tbl. 1 features recomputed (the data
    code path, :func:`causalnav.features.features_of_trajectories`) and encoded with the
    model: the interval codes the shown trajectory would really have.

    Parameters
    ----------
    model : CausalModel
    bundle : Bundle
    sample_id : str
    rotation : {"scale", "clip"}
        The rotation rule of the synthesis (see :func:`synthesize`).

    Returns
    -------
    BehaviourSpace
    """
    from .realisable import BEHAVIOUR_VARIABLES, BehaviourSpace

    rotation = check_rotation(rotation)
    o = _origin(model, bundle, sample_id)
    disc = model.discretizer_
    cp = np.asarray(disc.centroids_[_POS], dtype=float)
    cr = np.asarray(disc.centroids_[_ROT], dtype=float)
    ip, ir = np.meshgrid(np.arange(len(cp)), np.arange(len(cr)), indexing="ij")
    ip, ir = ip.ravel(), ir.ravel()
    motion = _robot_motion(o, cp[ip], cr[ir], rotation)
    codes = _encode_motion(model, bundle, o, motion)
    shape = (len(cp), len(cr))
    return BehaviourSpace(
        sample_id=str(sample_id), variables=BEHAVIOUR_VARIABLES, cardinality=shape,
        start=(int(o.start[_POS]), int(o.start[_ROT])),
        codes={v: c.reshape(shape) for v, c in codes.items()}, rotation=rotation,
        sample_codes=dict(o.start))


def _encode_motion(model, bundle: "Bundle", o: _Origin, motion: dict,
                   human: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Interval codes (every non-outcome variable) of ``n`` synthesized robot motions."""
    n, m = motion["x"].shape
    f = o.original
    hx = f["human_x"].to_numpy(float) if human is None else human[:, 0]
    hy = f["human_y"].to_numpy(float) if human is None else human[:, 1]
    poses = np.empty((n, m, 7))
    poses[..., 0], poses[..., 1], poses[..., 2] = motion["x"], motion["y"], motion["heading"]
    poses[..., 3], poses[..., 4], poses[..., 5], poses[..., 6] = o.gx, o.gy, hx, hy
    feats = features_of_trajectories(o.t, poses, window_s=bundle.meta.window_s,
                                     n_steps=int(model.n_steps),
                                     high_threshold=bundle.meta.high_threshold)
    codes = model.encode(feats)
    return {v: codes[v].to_numpy(dtype=np.int64) for v in codes.columns if v not in OUTCOMES}


def synthesize(model, bundle: "Bundle", sample_id: str, solution: Any, *,
               target: str | None = None, follower: str = "replay",
               rotation: str = "scale", random_state=0) -> Counterfactual:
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
        either mode, or a state ``{variable: interval}``. Only the position and rotation
        clusters are used (the robot follows their centroids); ones missing from a mapping
        are the sample's own.
    target : {"competence", "intention", "both"}, optional
        Recorded in the result and used for the realised state's probability (default: the
        search result's target, else "competence").
    follower : {"replay", "resimulate"}
        ``"resimulate"`` needs a bundle made by :func:`causalnav.simulate.simulate_bundle`.
    rotation : {"scale", "clip"}
        ``"scale"`` (default, the paper): a rotation profile that would turn past the goal
        direction (or past facing away) is down-scaled as a whole so the misalignment just
        reaches 0 (or pi) and never crosses it; one that fits is kept. ``"clip"``: the
        profile is added in full and the misalignment held at the bound (turns at full speed,
        then stops turning).
    random_state : int, Generator or None
        The follower model's noise (``"resimulate"`` only).

    Returns
    -------
    Counterfactual

    Raises
    ------
    ConfigError
        Unknown sample, unsolved search result, an interval that does not exist, an unknown
        target, follower mode or rotation rule, or ``"resimulate"`` on a bundle that is not
        simulated.
    """
    if follower not in FOLLOWER_MODES:
        raise ConfigError(f"follower={follower!r}: expected one of {', '.join(FOLLOWER_MODES)} "
                          "('replay' keeps the recorded follower, as the paper did).")
    rotation = check_rotation(rotation)
    state, found_target, mode = _solution_state(solution)
    target = target or found_target or "competence"
    if target not in (*OUTCOMES, "both"):
        raise ConfigError(f"target={target!r}: expected one of {', '.join(OUTCOMES)}, both "
                          "(the outcome the solution was searched for).")
    meta = bundle.meta
    o = _origin(model, bundle, sample_id)
    original, start = o.original, dict(o.start)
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
    c_pos = np.asarray(disc.centroids_[_POS][pos_c], dtype=float)
    c_rot = np.asarray(disc.centroids_[_ROT][rot_c], dtype=float)
    motion = _robot_motion(o, c_pos[None], c_rot[None], rotation)
    cx, cy, heading = motion["x"][0], motion["y"][0], motion["heading"][0]
    low, high = motion["low"][0], motion["high"][0]
    clipped = low | high if rotation == "clip" else np.zeros_like(low)
    bound = (None if rotation != "clip" else "both" if low.any() and high.any()
             else "0" if low.any() else "pi" if high.any() else None)

    frames = original.copy()
    frames["robot_x"], frames["robot_y"], frames["robot_theta"] = cx, cy, heading
    frames["sample_id"] = f"{sample_id}_cf"
    for c in _RATING_COLUMNS:
        if c in frames:
            frames[c] = np.nan
    if follower == "resimulate":
        frames = _resimulate_follower(bundle, original, frames, random_state)

    cf_feats = frames_features(frames, window_s=meta.window_s, n_steps=int(model.n_steps),
                               high_threshold=meta.high_threshold)
    codes = _codes_of(model, cf_feats)
    space = search_space(model, target)
    realised = tuple(codes[v] for v in space.variables)
    per_target = {t: float(space.probability[t][realised]) for t in space.targets}
    scene = _scene_of(original)
    occ_map = bundle.maps.get(scene) if scene else None
    t = o.t
    rx, ry = original["robot_x"].to_numpy(float), original["robot_y"].to_numpy(float)
    return Counterfactual(
        sample_id=str(sample_id), participant_id=str(original["participant_id"].iloc[0]),
        target=str(target), follower=follower, original=original, frames=frames,
        solution=MappingProxyType({k: int(v) for k, v in state.items()}),
        start=MappingProxyType(start), codes=MappingProxyType(codes),
        position_cluster=pos_c, rotation_cluster=rot_c, grid_times=_ro(o.grid),
        position_centroid=_ro(c_pos), rotation_centroid=_ro(c_rot),
        distance=_ro(motion["dist"][0]), misalignment=_ro(motion["theta"][0]),
        d0=o.d0, theta0=o.theta0, side=o.side,
        goal_clipped=tuple(int(i) for i in np.flatnonzero(motion["goal_clip"][0])),
        rotation_clipped=tuple(int(i) for i in np.flatnonzero(clipped)),
        rotation_clip_bound=bound,
        collisions=find_collisions(t, cx, cy, occ_map, scene),
        original_collisions=find_collisions(t, rx, ry, occ_map, scene),
        scene_id=scene, occupancy_map=occ_map,
        probabilities=MappingProxyType(_full_evidence(model, cf_feats)),
        original_probabilities=MappingProxyType(_full_evidence(model, o.features)),
        window_s=float(meta.window_s), mode=mode, rotation=rotation,
        rotation_scale=float(motion["scale"][0]),
        realised_state=MappingProxyType(dict(zip(space.variables, map(int, realised)))),
        realised_probability=min(per_target.values()),
        realised_probabilities=MappingProxyType(per_target),
        realised_support=int(space.support[realised]),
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
        elif cf.rotation_scale < 1.0:
            why = (f"the down-scaled rotation ({100 * cf.rotation_scale:.0f}% of the centroid; "
                   f"it starts {math.degrees(cf.theta0):.0f}° off the goal)")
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
