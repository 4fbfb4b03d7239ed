"""Counterfactual trajectories as results: collisions, features of frames, the round trip."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from ..geometry import wrap_angle
from ..model.features import Features, features_from_arrays
from ..vocabulary import OUTCOMES, model_outcomes

if TYPE_CHECKING:  # pragma: no cover
    from ..data.maps import OccupancyMap


__all__ = [
    "Collisions",
    "Counterfactual",
    "round_trip",
    "find_collisions",
    "frames_features",
    "search_space",
]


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
        return (
            f"crosses an occupied map cell at t = {self.first_time:.1f} s "
            f"({n} frame{'s' if n != 1 else ''} flagged)"
        )

    def to_dict(self) -> dict:
        return {
            "checked": self.checked,
            "scene_id": self.scene_id,
            "frames": list(self.frames),
            "times": list(self.times),
            "first_time": self.first_time,
            "first_point": None if self.first_point is None else list(self.first_point),
        }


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
    feasibility : Feasibility or None
        The trajectory's checks against walls, people and kinematics
        (:mod:`causalnav.search.feasibility`); ``feasibility.repaired`` when its path was
        moved around them. None when not checked (paper mode, ``feasibility="none"``).
    limits : FeasibilityLimits or None
        The limits it was checked with.
    scene : Scene or None
        The replayed walls and people (for :meth:`clearance`).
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
    feasibility: Any = None
    limits: Any = None
    scene: Any = field(default=None, repr=False)

    @property
    def repaired(self) -> bool:
        """The path was moved around walls or people (the behaviour kept)."""
        return bool(self.feasibility is not None and self.feasibility.repaired)

    def check(self, limits) -> Any:
        """This trajectory's :class:`~causalnav.search.feasibility.Feasibility` against
        ``limits`` (a FeasibilityLimits), without any repair: e.g. how a counterfactual the
        search did not check (paper mode, ``feasibility="none"``) fares."""
        from .feasibility import check_motion

        f = self.frames
        return check_motion(
            self.scene,
            limits,
            f["robot_x"].to_numpy(float)[None],
            f["robot_y"].to_numpy(float)[None],
            f["robot_theta"].to_numpy(float)[None],
        )[0]

    def clearance(self) -> pd.DataFrame:
        """Nearest wall, pedestrian and follower over time, original and counterfactual.

        Returns
        -------
        DataFrame
            ``t`` and, for ``original`` and ``counterfactual``, ``<robot>_map`` (absent
            without a map), ``<robot>_pedestrians`` (NaN where no pedestrian is present),
            ``<robot>_follower``; metres.
        """
        from .feasibility import clearance_series

        out = {"t": self.times}
        for name, f in (("original", self.original), ("counterfactual", self.frames)):
            d = clearance_series(
                self.scene, f["robot_x"].to_numpy(float), f["robot_y"].to_numpy(float)
            )
            for k in ("map", "pedestrians", "follower"):
                if k in d:
                    out[f"{name}_{k}"] = np.where(np.isfinite(d[k]), d[k], np.nan)
        return pd.DataFrame(out)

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
            out.append(
                f"the position cluster ends {_m(over)} past the goal (the robot starts "
                f"{_m(self.d0)} from it); it waits at the goal from t = {t:.1f} s "
                "instead"
            )
        if self.rotation == "scale" and self.rotation_scale < 1.0:
            out.append(
                f"the rotation cluster turns more than the misalignment allows (it "
                f"starts {math.degrees(self.theta0):.0f}° off the goal); its profile "
                f"is down-scaled to {100 * self.rotation_scale:.0f}% so the robot "
                "turns just to the bound, never past it (the paper's rule)"
            )
        if self.rotation_clipped:
            bound = {
                "0": "0° (facing the goal)",
                "pi": "180° (facing away)",
                "both": "0° and 180°",
            }[self.rotation_clip_bound or "0"]
            out.append(
                f"the rotation cluster asks for more turning than the misalignment "
                f"allows (it starts {math.degrees(self.theta0):.0f}° off the goal); "
                f"the misalignment is held at {bound} in "
                f"{len(self.rotation_clipped)} frame(s)"
            )
        if self.collisions.checked:
            out.append(
                f"the counterfactual robot {self.collisions.describe()}"
                + (
                    ""
                    if not self.original_collisions.any
                    else f"; the original robot {self.original_collisions.describe()}"
                )
            )
        if self.feasibility is not None:
            out.append(f"feasibility: the counterfactual {self.feasibility.describe()}")
        if self.follower == "replay":
            out.append("the follower and pedestrians are replayed unchanged (as in the paper)")
        else:
            out.append(
                "the follower is re-simulated with the simulator's follower model; "
                "pedestrians are replayed unchanged"
            )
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
        d = np.hypot(
            f["robot_x"].to_numpy(float) - o["robot_x"].to_numpy(float),
            f["robot_y"].to_numpy(float) - o["robot_y"].to_numpy(float),
        )
        h = np.degrees(
            np.abs(wrap_angle(f["robot_theta"].to_numpy(float) - o["robot_theta"].to_numpy(float)))
        )
        return {
            "mean_m": float(d.mean()),
            "max_m": float(d.max()),
            "mean_deg": float(h.mean()),
            "max_deg": float(h.max()),
        }

    def to_dict(self) -> dict:
        """A JSON-safe summary (no frames)."""
        return {
            "sample_id": self.sample_id,
            "target": self.target,
            "follower": self.follower,
            "solution": dict(self.solution),
            "start": dict(self.start),
            "codes": dict(self.codes),
            "position_cluster": self.position_cluster,
            "rotation_cluster": self.rotation_cluster,
            "goal_clipped": list(self.goal_clipped),
            "rotation_clipped": list(self.rotation_clipped),
            "rotation_clip_bound": self.rotation_clip_bound,
            "collisions": self.collisions.to_dict(),
            "original_collisions": self.original_collisions.to_dict(),
            "probabilities": dict(self.probabilities),
            "original_probabilities": dict(self.original_probabilities),
            "mode": self.mode,
            "rotation": self.rotation,
            "rotation_scale": self.rotation_scale,
            "realised_state": dict(self.realised_state),
            "realised_probability": self.realised_probability,
            "realised_probabilities": dict(self.realised_probabilities),
            "realised_support": self.realised_support,
            "feasibility": None if self.feasibility is None else self.feasibility.to_dict(),
            "limits": None if self.limits is None else self.limits.to_dict(),
            "notes": list(self.notes),
        }


def _m(v: float) -> str:
    v = abs(float(v))
    return f"{v:.2f} m" if v < 0.995 else f"{v:.1f} m"


# --------------------------------------------------------------------------------------------
# Features of one sample's frames (the same code as for data)
# --------------------------------------------------------------------------------------------


def frames_features(
    frames: pd.DataFrame,
    *,
    window_s: float = 8.0,
    n_steps: int = 8,
    high_threshold: float = 4.0,
    ratings: Mapping[str, float] | None = None,
) -> Features:
    """Tbl. 1 features of one sample's frames (a bundle sample or a counterfactual).

    Goes through :func:`causalnav.model.features.features_from_arrays`, the code that computes
    features for a bundle.

    Parameters
    ----------
    frames : DataFrame
        One sample in the bundle format (``t``, robot, goal and human poses; ratings
        optional).
    window_s, n_steps, high_threshold
        As the bundle's meta and the model's ``n_steps``.
    ratings : mapping of str to float, optional
        Further ratings to read from ``frames`` (a bundle's declared ones beyond
        competence and intention), each with its high threshold.
    """
    col = lambda c: frames[c].to_numpy(dtype=float)  # noqa: E731
    rating = {
        o: (float(frames[o].iloc[0]) if o in frames and len(frames) else np.nan) for o in OUTCOMES
    }
    extra = {
        o: (float(frames[o].iloc[0]) if o in frames and len(frames) else np.nan)
        for o in (ratings or {})
        if o not in OUTCOMES
    }
    return features_from_arrays(
        col("t"),
        col("robot_x"),
        col("robot_y"),
        col("robot_theta"),
        col("goal_x"),
        col("goal_y"),
        col("human_x"),
        col("human_y"),
        window_s=window_s,
        n_steps=n_steps,
        sample_id=str(frames["sample_id"].iloc[0]) if "sample_id" in frames else "trajectory",
        participant_id=str(frames["participant_id"].iloc[0]) if "participant_id" in frames else "",
        high_threshold=high_threshold,
        ratings=extra,
        thresholds=dict(ratings or {}),
        **rating,
    )


def _codes_of(model, features: Features) -> dict[str, int]:
    codes = model.encode(features)
    outcomes = model_outcomes(model)
    return {v: int(codes[v].iloc[0]) for v in codes.columns if v not in outcomes}


def _full_evidence(model, features: Features) -> dict[str, float]:
    return {o: float(model.predict_proba(features, o)[0]) for o in model_outcomes(model)}


# --------------------------------------------------------------------------------------------
# Collisions
# --------------------------------------------------------------------------------------------


def find_collisions(
    t, x, y, occupancy_map: OccupancyMap | None, scene_id: str | None = None
) -> Collisions:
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
        frac = (
            np.arange(n_sub.sum()) - np.repeat(np.cumsum(n_sub) - n_sub, n_sub) + 1
        ) / np.repeat(n_sub, n_sub)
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
    return Collisions(
        checked=True,
        scene_id=scene_id,
        frames=frames,
        times=tuple(float(t[i]) for i in frames),
        first_time=first_time,
        first_point=first_point,
    )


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
        why = (
            "the goal clip (the cluster would pass the goal; the robot waits there)"
            if cf.goal_clipped
            else "an unexplained difference (please report it)"
        )
        reasons.append(
            f"position cluster {expected[_POS]} came back as {got[_POS]} because of "
            f"{why}; the series differs from the centroid by up to {dev_pos:.2f} m"
        )
    if not out[_ROT]["ok"]:
        if cf.rotation_clipped:
            assert cf.rotation_clip_bound is not None  # set with rotation_clipped
            b = {"0": "0°", "pi": "180°", "both": "0° and 180°"}[cf.rotation_clip_bound]
            why = (
                f"the misalignment clip at {b} (it starts {math.degrees(cf.theta0):.0f}° "
                "off the goal)"
            )
        elif cf.rotation_scale < 1.0:
            why = (
                f"the down-scaled rotation ({100 * cf.rotation_scale:.0f}% of the centroid; "
                f"it starts {math.degrees(cf.theta0):.0f}° off the goal)"
            )
        elif cf.goal_clipped:
            why = "the goal clip (at the goal the bearing, and so the misalignment, changes)"
        else:
            why = "an unexplained difference (please report it)"
        reasons.append(
            f"rotation cluster {expected[_ROT]} came back as {got[_ROT]} because of "
            f"{why}; the series differs from the centroid by up to {dev_rot:.0f}°"
        )
    if not out[_INIT]["ok"]:
        reasons.append(
            f"the solution changes initial_robot_rotation to interval "
            f"{expected[_INIT]}, but the trajectory starts from the sample's own "
            f"pose (interval {got[_INIT]}); no trajectory can change where it "
            "starts (informational, not part of ok)"
        )
    if not out[_TOT]["ok"]:
        reasons.append(
            f"total_robot_rotation came back in interval {got[_TOT]}, not "
            f"{expected[_TOT]}: the summed misalignment follows from the rotation "
            "cluster and the start, it is not set independently (informational, "
            "not part of ok)"
        )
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
    out["solution_state_reached"] = all(
        got[v] == int(cf.solution[v]) for v in space.variables if v in cf.solution
    )
    return out


# --------------------------------------------------------------------------------------------
# Search spaces, built once per (fitted model, target)
# --------------------------------------------------------------------------------------------


def search_space(model, target: str):
    """``SearchSpace.from_model(model, target)``, cached per fitted model and target.

    The entry goes with the model (garbage-collected) and is rebuilt when the model was
    refitted (its ``cbn_`` changed); the store is :data:`causalnav.search.cache.DEFAULT_CACHE`,
    safe to use from several threads.
    """
    from .bfs import SearchSpace
    from .cache import DEFAULT_CACHE

    return DEFAULT_CACHE.model_value(
        model, ("space", str(target)), lambda: SearchSpace.from_model(model, target)
    )
