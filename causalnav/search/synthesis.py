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
that computes them for data (:func:`causalnav.model.features.features_from_arrays`), give the
trajectory's *realised state* (:attr:`Counterfactual.realised_state`) and the P the model
gives it. :func:`behaviour_space` computes the same for every (position, rotation) cluster
pair of a sample at once -- the table the realisable search (:mod:`causalnav.search.realisable`)
walks -- through the same synthesis code, so what is shown is what was judged.
:func:`round_trip` compares a trajectory with the clusters it was asked to follow and says
why they differ (the goal clip, the down-scaled or clipped rotation).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from .._validation import check_choice
from ..exceptions import ConfigError
from ..geometry import wrap_angle
from ..model.features import Features, features_of_trajectories
from ..vocabulary import FOLLOWER_MODES, ROTATION_RULES, model_outcomes, target_outcomes
from .feasibility import (
    Feasibility,
    FeasibilityLimits,
    Scene,
    WallField,
    check_motion,
    feasibility_limits,
    repair_motion,
    robot_statistics,
)
from .trajectory import (
    _INIT,
    _POS,
    _RATING_COLUMNS,
    _ROT,
    Counterfactual,
    _codes_of,
    _full_evidence,
    find_collisions,
    frames_features,
    search_space,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..data.format import Bundle
    from ..model.protocol import FittedModel
    from .realisable import BehaviourSpace


__all__ = [
    "ROTATION_RULES",
    "GOAL_STANDOFF_M",
    "synthesize",
    "behaviour_space",
    "rotation_scale",
    "check_rotation",
    "bundle_limits",
    "sample_scene",
    "BehaviourChecks",
    "behaviour_checks",
]


#: The counterfactual robot stops this far short of the goal (metres), never on it.
GOAL_STANDOFF_M = 0.01


# --------------------------------------------------------------------------------------------
# Synthesis
# --------------------------------------------------------------------------------------------


def _solution_state(solution: Any) -> tuple[dict, str | None, str | None]:
    """(state mapping, target or None, search mode or None) from a result or a mapping."""
    result = getattr(solution, "result", solution)  # an Explanation carries its SearchResult
    if hasattr(result, "status") and hasattr(result, "solution"):
        if result.status != "solved":
            hint = (
                "it is already above epsilon, nothing needs to change"
                if result.status == "already_high"
                else "no supported state reaches epsilon; try a lower epsilon or min_support"
            )
            raise ConfigError(
                f"the search result has status {result.status!r}, so there is "
                f"no solution to synthesize ({hint})."
            )
        return dict(result.solution), result.target, getattr(result, "mode", None)
    if isinstance(solution, Mapping):
        return dict(solution), None, None
    raise ConfigError(
        f"solution={type(solution).__name__}: expected a solved SearchResult, "
        "an Explanation or a mapping variable -> interval index."
    )


def _side(frames: pd.DataFrame) -> int:
    """Sign of wrap(bearing - heading) at the start; the first non-zero one if that is 0."""
    bearing = np.arctan2(
        frames["goal_y"].to_numpy(float) - frames["robot_y"].to_numpy(float),
        frames["goal_x"].to_numpy(float) - frames["robot_x"].to_numpy(float),
    )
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
    t: np.ndarray  # frame times, seconds, shape (m,)
    grid: np.ndarray  # the discretizer's grid, seconds, shape (K + 1,)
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


def _origin(model, bundle: Bundle, sample_id: str) -> _Origin:
    meta = bundle.meta
    original = bundle.sample(sample_id)
    feats = frames_features(
        original,
        window_s=meta.window_s,
        n_steps=int(model.n_steps),
        high_threshold=meta.high_threshold,
    )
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
    return _Origin(
        original=original,
        features=feats,
        start=MappingProxyType(_codes_of(model, feats)),
        t=t,
        grid=grid,
        gx=gx,
        gy=gy,
        d0=d0,
        theta0=float(feats.scalars[_INIT][0]),
        side=_side(original),
        ux=ux,
        uy=uy,
        j0=j0,
        w=w,
    )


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
    return {
        "x": cx,
        "y": cy,
        "heading": heading,
        "dist": dist,
        "theta": theta,
        "goal_clip": raw_d < GOAL_STANDOFF_M,
        "low": raw_th < -1e-12,
        "high": raw_th > math.pi + 1e-12,
        "scale": scale,
    }


def check_rotation(rotation: str) -> str:
    """``rotation`` if it is one of :data:`ROTATION_RULES`, else a ConfigError naming them."""
    return check_choice(
        "rotation",
        rotation,
        ROTATION_RULES,
        hint="'scale' down-scales a rotation that would overshoot, as the "
        "paper; 'clip' turns at full speed and holds at 0 or 180 degrees",
    )


def behaviour_space(
    model, bundle: Bundle, sample_id: str, *, rotation: str = "scale"
) -> BehaviourSpace:
    """Every behaviour the robot controls for one sample, and the state each one realises.

    Each (position cluster, rotation cluster) pair is synthesized from the sample's own
    start exactly as :func:`synthesize` does it, its Tbl. 1 features recomputed (the data
    code path, :func:`causalnav.model.features.features_of_trajectories`) and encoded with the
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
        Cached per (fitted model, bundle object, sample, rule): it does not depend on the
        search thresholds, so moving epsilon or m never synthesizes again.
    """
    rotation = check_rotation(rotation)
    return cached(
        model,
        bundle,
        ("behaviours", str(sample_id), rotation),
        lambda: _behaviour_space(model, bundle, sample_id, rotation),
    )


def cached(model, bundle: Bundle, key: tuple, make):
    """``make()``, remembered per fitted model, bundle object and ``key``.

    For what depends on the model and the data only (a sample's behaviour space, a bundle's
    interval codes), never on search settings. An entry is dropped with its model, not
    reused for another bundle object, and rebuilt when the model was refitted; the store is
    :data:`causalnav.search.cache.DEFAULT_CACHE` (one lock, safe across threads).
    """
    from .cache import DEFAULT_CACHE

    return DEFAULT_CACHE.bundle_value(model, bundle, key, make)


def _every_motion(model, o: _Origin, rotation: str):
    """Every (position, rotation) cluster pair's robot motion from one sample's start:
    (position centroids, rotation centroids, pair indices ip, ir, motion rows)."""
    disc = model.discretizer_
    cp = np.asarray(disc.centroids_[_POS], dtype=float)
    cr = np.asarray(disc.centroids_[_ROT], dtype=float)
    grid = np.meshgrid(np.arange(len(cp)), np.arange(len(cr)), indexing="ij")
    ip, ir = grid[0].ravel(), grid[1].ravel()
    return cp, cr, ip, ir, _robot_motion(o, cp[ip], cr[ir], rotation)


def _behaviour_space(model, bundle: Bundle, sample_id: str, rotation: str):
    from .realisable import BEHAVIOUR_VARIABLES, BehaviourSpace

    o = _origin(model, bundle, sample_id)
    cp, cr, ip, ir, motion = _every_motion(model, o, rotation)
    codes = _encode_motion(model, bundle, o, motion)
    shape = (len(cp), len(cr))
    return BehaviourSpace(
        sample_id=str(sample_id),
        variables=BEHAVIOUR_VARIABLES,
        cardinality=shape,
        start=(int(o.start[_POS]), int(o.start[_ROT])),
        codes={v: c.reshape(shape) for v, c in codes.items()},
        rotation=rotation,
        sample_codes=dict(o.start),
    )


def _encode_motion(
    model, bundle: Bundle, o: _Origin, motion: dict, human: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """Interval codes (every non-outcome variable) of ``n`` synthesized robot motions."""
    n, m = motion["x"].shape
    f = o.original
    hx = f["human_x"].to_numpy(float) if human is None else human[:, 0]
    hy = f["human_y"].to_numpy(float) if human is None else human[:, 1]
    poses = np.empty((n, m, 7))
    poses[..., 0], poses[..., 1], poses[..., 2] = motion["x"], motion["y"], motion["heading"]
    poses[..., 3], poses[..., 4], poses[..., 5], poses[..., 6] = o.gx, o.gy, hx, hy
    feats = features_of_trajectories(
        o.t,
        poses,
        window_s=bundle.meta.window_s,
        n_steps=int(model.n_steps),
        high_threshold=bundle.meta.high_threshold,
    )
    codes = model.encode(feats)
    outcomes = model_outcomes(model)
    return {v: codes[v].to_numpy(dtype=np.int64) for v in codes.columns if v not in outcomes}


# --------------------------------------------------------------------------------------------
# Feasibility of every behaviour of a sample (docs/counterfactuals.md, "Feasibility")
# --------------------------------------------------------------------------------------------


def bundle_limits(model, bundle: Bundle, checks: str = "all", **overrides) -> FeasibilityLimits:
    """:func:`causalnav.search.feasibility.feasibility_limits` of ``bundle``, its robots'
    statistics computed once per (model, bundle object)."""
    from ..data.cache import derived

    def statistics():
        whole = bundle.whole_table
        if whole is not None and whole.stored_statistics is not None:
            return robot_statistics(bundle)  # the table's footer's: nothing to compute or keep
        # a pure function of the data (all 1.23 M frames of a 10x study: ~0.4 s): kept with
        # the validated episodes by content hash; a partial bundle (load_bundle(samples=...))
        # shares its whole table's
        key = bundle.content_key if whole is None else whole.key
        return derived(key, "robot_statistics", lambda: robot_statistics(bundle))

    stats = cached(model, bundle, ("robot_statistics",), statistics)
    return feasibility_limits(bundle, checks=checks, statistics=stats, **overrides)


def sample_scene(model, bundle: Bundle, original: pd.DataFrame) -> Scene:
    """The walls and replayed people one sample's counterfactuals are checked against."""
    scene_id = _scene_of(original)
    occ = bundle.maps.get(scene_id) if scene_id else None
    walls = (
        None if occ is None else cached(model, bundle, ("walls", scene_id), lambda: WallField(occ))
    )
    return Scene.of(original, bundle.agent_ids, walls)


@dataclass(frozen=True, eq=False)
class BehaviourChecks:
    """Every behaviour of one sample checked for feasibility; repairs made on demand.

    Attributes
    ----------
    limits : FeasibilityLimits
    feasibility : mapping of (int, int) to Feasibility
        Per behaviour (position cluster, rotation cluster), the unrepaired trajectory's checks.
    """

    limits: FeasibilityLimits
    feasibility: Mapping[tuple[int, int], Feasibility]
    _repair: Any

    def repaired(self, behaviour: tuple[int, int]) -> tuple[Feasibility, dict] | None:
        """The repaired trajectory's checks and interval codes, or None (no route, or the
        repaired trajectory still fails a check). Only for clearance-only failures."""
        f = self.feasibility[(*behaviour,)]
        if not f.clearance_only:
            return None
        return self._repair(tuple(int(i) for i in behaviour), f)


def behaviour_checks(
    model, bundle: Bundle, sample_id: str, limits: FeasibilityLimits, *, rotation: str = "scale"
) -> BehaviourChecks:
    """Check every behaviour of a sample (cached per model, bundle, sample, rule, limits)."""
    rotation = check_rotation(rotation)
    return cached(
        model,
        bundle,
        ("checks", str(sample_id), rotation, limits.key()),
        lambda: _behaviour_checks(model, bundle, sample_id, limits, rotation),
    )


def _behaviour_checks(model, bundle, sample_id, limits, rotation) -> BehaviourChecks:
    o = _origin(model, bundle, sample_id)
    cp, cr, ip, ir, motion = _every_motion(model, o, rotation)
    scene = sample_scene(model, bundle, o.original)
    checks = check_motion(scene, limits, motion["x"], motion["y"], motion["heading"])
    table = MappingProxyType({(int(a), int(b)): f for a, b, f in zip(ip, ir, checks)})
    memo: dict = {}

    def repair(behaviour, failed: Feasibility):
        if behaviour not in memo:
            row = _robot_motion(o, cp[[behaviour[0]]], cr[[behaviour[1]]], rotation)
            fixed = _repaired(o, scene, limits, row, failed)
            memo[behaviour] = (
                None
                if fixed is None
                else (
                    fixed[0],
                    {v: int(c[0]) for v, c in _encode_motion(model, bundle, o, fixed[1]).items()},
                )
            )
        return memo[behaviour]

    return BehaviourChecks(limits=limits, feasibility=table, _repair=repair)


def _repaired(
    o: _Origin, scene: Scene, limits: FeasibilityLimits, motion: dict, failed: Feasibility
) -> tuple[Feasibility, dict] | None:
    """One behaviour's motion (rows of shape (1, m)) moved around walls and people, and its
    checks; None when there is no route or the repaired path still fails a check."""
    fixed = repair_motion(
        scene,
        limits,
        {"dist": motion["dist"][0], "theta": motion["theta"][0]},
        gx=o.gx,
        gy=o.gy,
        ux=o.ux,
        uy=o.uy,
        side=o.side,
        first_failure=min(f.t for f in failed.failures),
    )
    if fixed is None:
        return None
    f = check_motion(scene, limits, fixed["x"][None], fixed["y"][None], fixed["heading"][None])[0]
    if not f.ok:
        return None
    moved = float(np.max(np.hypot(fixed["x"] - motion["x"][0], fixed["y"] - motion["y"][0])))
    f = Feasibility(
        checks=f.checks,
        worst=f.worst,
        repaired=True,
        repair_failures=failed.failures,
        max_offset=moved,
    )
    out = dict(motion)
    out["x"], out["y"], out["heading"] = fixed["x"][None], fixed["y"][None], fixed["heading"][None]
    return f, out


def synthesize(
    model: FittedModel,
    bundle: Bundle,
    sample_id: str,
    solution: Any,
    *,
    target: str | None = None,
    follower: str = "replay",
    rotation: str = "scale",
    random_state=0,
    feasibility: FeasibilityLimits | None = None,
) -> Counterfactual:
    """The counterfactual robot behaviour that realises a search solution for one sample.

    Parameters
    ----------
    model : FittedModel
        A fitted :class:`~causalnav.model.causal_model.CausalModel` (or any
        :class:`~causalnav.model.protocol.FittedModel`); its discretizer gives the cluster
        centroids.
    bundle : Bundle
        Holds the sample (and its scene map, if any).
    sample_id : str
    solution : SearchResult, Explanation or mapping of str to int
        A solved search result (or an :class:`~causalnav.search.explain.Explanation` holding one),
        either mode, or a state ``{variable: interval}``. Only the position and rotation
        clusters are used (the robot follows their centroids); ones missing from a mapping
        are the sample's own.
    target : {"competence", "intention", "both"}, optional
        Recorded in the result and used for the realised state's probability (default: the
        search result's target, else "competence").
    follower : {"replay", "resimulate"}
        ``"resimulate"`` needs a bundle made by :func:`causalnav.data.simulate.simulate_bundle`.
    rotation : {"scale", "clip"}
        ``"scale"`` (default, the paper): a rotation profile that would turn past the goal
        direction (or past facing away) is down-scaled as a whole so the misalignment just
        reaches 0 (or pi) and never crosses it; one that fits is kept. ``"clip"``: the
        profile is added in full and the misalignment held at the bound (turns at full speed,
        then stops turning).
    random_state : int, Generator or None
        The follower model's noise (``"resimulate"`` only).
    feasibility : FeasibilityLimits, optional
        Check the trajectory against walls, people and kinematics
        (:mod:`causalnav.search.feasibility`) and, when it fails only on clearance, repair
        its path as the realisable search does. Default: the limits a realisable search
        result ran with, else no checks.

    Returns
    -------
    Counterfactual

    Raises
    ------
    ConfigError
        Unknown sample, unsolved search result, an interval that does not exist, an unknown
        target, follower mode or rotation rule, or ``"resimulate"`` on a bundle that is not
        simulated.

    Examples
    --------
    >>> from causalnav import explain_sample, load_bundle, load_model
    >>> bundle = load_bundle("assets/robot_following_sim")
    >>> model = load_model("assets/robot_following_sim.model.json")
    >>> cf = synthesize(model, bundle, "P10_S43", explain_sample(model, bundle, "P10_S43"))
    >>> len(cf.frames) == len(cf.original) == 41    # 8 s at 5 Hz, like the sample
    True
    >>> cf.realised_probability > 0.9 and cf.realised_support > 5
    True
    """
    check_choice(
        "follower",
        follower,
        FOLLOWER_MODES,
        hint="'replay' keeps the recorded follower, as the paper did",
    )
    rotation = check_rotation(rotation)
    state, found_target, mode = _solution_state(solution)
    target = target or found_target or "competence"
    target_outcomes(target, model_outcomes(model))
    meta = bundle.meta
    o = _origin(model, bundle, sample_id)
    original, start = o.original, dict(o.start)
    disc = model.discretizer_
    unknown = [v for v in state if v not in start]
    if unknown:
        raise ConfigError(
            f"solution names {unknown}, which are not model variables; expected "
            f"some of {list(start)}."
        )
    for v, i in state.items():
        k = model.cardinality_[v]
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < k:
            raise ConfigError(
                f"solution {v}={i!r} does not exist; expected an interval 0..{k - 1}."
            )
    pos_c = int(state.get(_POS, start[_POS]))
    rot_c = int(state.get(_ROT, start[_ROT]))
    c_pos = np.asarray(disc.centroids_[_POS][pos_c], dtype=float)
    c_rot = np.asarray(disc.centroids_[_ROT][rot_c], dtype=float)
    motion = _robot_motion(o, c_pos[None], c_rot[None], rotation)
    limits = feasibility if feasibility is not None else _limits_of(solution)
    replayed = sample_scene(model, bundle, original)
    checked = None
    if limits is not None:
        checked = check_motion(replayed, limits, motion["x"], motion["y"], motion["heading"])[0]
        if checked.clearance_only:
            fixed = _repaired(o, replayed, limits, motion, checked)
            if fixed is not None:
                checked, motion = fixed
    cx, cy, heading = motion["x"][0], motion["y"][0], motion["heading"][0]
    low, high = motion["low"][0], motion["high"][0]
    clipped = low | high if rotation == "clip" else np.zeros_like(low)
    bound = (
        None
        if rotation != "clip"
        else "both"
        if low.any() and high.any()
        else "0"
        if low.any()
        else "pi"
        if high.any()
        else None
    )

    frames = original.copy()
    frames["robot_x"], frames["robot_y"], frames["robot_theta"] = cx, cy, heading
    frames["sample_id"] = f"{sample_id}_cf"
    for c in (*_RATING_COLUMNS, *(r.name for r in meta.ratings)):
        if c in frames:
            frames[c] = np.nan
    if follower == "resimulate":
        frames = _resimulate_follower(bundle, original, frames, random_state)

    cf_feats = frames_features(
        frames,
        window_s=meta.window_s,
        n_steps=int(model.n_steps),
        high_threshold=meta.high_threshold,
    )
    codes = _codes_of(model, cf_feats)
    space = search_space(model, target)
    realised = tuple(codes[v] for v in space.variables)
    per_target = {t: float(space.probability[t][realised]) for t in space.targets}
    scene = _scene_of(original)
    occ_map = bundle.maps.get(scene) if scene else None
    t = o.t
    rx, ry = original["robot_x"].to_numpy(float), original["robot_y"].to_numpy(float)
    return Counterfactual(
        sample_id=str(sample_id),
        participant_id=str(original["participant_id"].iloc[0]),
        target=str(target),
        follower=follower,
        original=original,
        frames=frames,
        solution=MappingProxyType({k: int(v) for k, v in state.items()}),
        start=MappingProxyType(start),
        codes=MappingProxyType(codes),
        position_cluster=pos_c,
        rotation_cluster=rot_c,
        grid_times=_ro(o.grid),
        position_centroid=_ro(c_pos),
        rotation_centroid=_ro(c_rot),
        distance=_ro(motion["dist"][0]),
        misalignment=_ro(motion["theta"][0]),
        d0=o.d0,
        theta0=o.theta0,
        side=o.side,
        goal_clipped=tuple(int(i) for i in np.flatnonzero(motion["goal_clip"][0])),
        rotation_clipped=tuple(int(i) for i in np.flatnonzero(clipped)),
        rotation_clip_bound=bound,
        collisions=find_collisions(t, cx, cy, occ_map, scene),
        original_collisions=find_collisions(t, rx, ry, occ_map, scene),
        scene_id=scene,
        occupancy_map=occ_map,
        probabilities=MappingProxyType(_full_evidence(model, cf_feats)),
        original_probabilities=MappingProxyType(_full_evidence(model, o.features)),
        window_s=float(meta.window_s),
        mode=mode,
        rotation=rotation,
        rotation_scale=float(motion["scale"][0]),
        realised_state=MappingProxyType(dict(zip(space.variables, map(int, realised)))),
        realised_probability=min(per_target.values()),
        realised_probabilities=MappingProxyType(per_target),
        realised_support=int(space.support[realised]),
        feasibility=checked,
        limits=limits,
        scene=replayed,
    )


def _limits_of(solution: Any) -> FeasibilityLimits | None:
    result = getattr(solution, "result", solution)
    limits = getattr(result, "feasibility", None)
    return None if limits is None else FeasibilityLimits.from_dict(limits)


def _ro(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


def _scene_of(frames: pd.DataFrame) -> str | None:
    if "scene_id" not in frames or not len(frames):
        return None
    s = frames["scene_id"].iloc[0]
    return str(s) if isinstance(s, str) and s else None


def _resimulate_follower(
    bundle, original: pd.DataFrame, frames: pd.DataFrame, random_state
) -> pd.DataFrame:
    from ..data.simulate.dynamics import simulate_follower
    from ..data.simulate.simulator import participants_from_bundle

    if not bundle.is_simulated:
        raise ConfigError(
            f"follower='resimulate' needs a simulated bundle (made by simulate_bundle or the "
            f"simulate command), whose follower model is known; "
            f"{bundle.source or bundle.meta.name!r} is not one. "
            "Use follower='replay' (the paper's choice)."
        )
    pid = str(original["participant_id"].iloc[0])
    people = participants_from_bundle(bundle)
    if pid not in people:
        raise ConfigError(
            f"participant {pid!r} is not among the simulator's participants "
            f"({len(people)}); the bundle was edited after simulation. Use "
            "follower='replay'."
        )
    t = frames["t"].to_numpy(float)
    robot = frames[["robot_x", "robot_y", "robot_theta"]].to_numpy(float)
    human0 = original[["human_x", "human_y", "human_theta"]].to_numpy(float)[0]
    scene = _scene_of(original)
    human = simulate_follower(
        t,
        robot,
        human0,
        random_state=random_state,
        params=people[pid].follower,
        occupancy_map=bundle.maps.get(scene) if scene else None,
    )
    out = frames.copy()
    out["human_x"], out["human_y"] = human[:, 0], human[:, 1]
    out["human_theta"] = wrap_angle(human[:, 2])
    return out
