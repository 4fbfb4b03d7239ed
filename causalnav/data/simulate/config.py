"""Simulator configuration and follower styles."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from ..._random import check_random_state
from ..._validation import check_int, check_interval
from ...exceptions import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    from ..format import Bundle


__all__ = [
    "BEHAVIOURS",
    "SimulatorConfig",
    "FollowerStyle",
]


#: The scripted robot behaviours, in the order used for ``behaviour_weights``.
BEHAVIOURS = ("direct", "hesitate", "stop", "rotate_away", "spin", "back_up", "detour", "oscillate")

N_AGENT_SLOTS = 4  # agent_0 .. agent_3 columns: up to 4 pedestrians per sample

# spawn_key prefixes of the independent random streams (see module docstring).
_KEY_SCENE, _KEY_PARTICIPANT, _KEY_EPISODE, _KEY_RATING = 0, 1, 2, 3
# Stored poses are rounded to 1 mm / 1 mrad (finer than VR tracking needs): it halves the
# parquet file. Speeds computed from stored frames are therefore exact only to ~0.01 m/s.
# The rater sees the rounded poses, so re-rating a stored sample reproduces its rating.
_POSE_DECIMALS = 3


def _stream(seed: int, *key: int) -> np.random.Generator:
    """The independent generator for ``(seed, key)``; never the global RNG."""
    return check_random_state(np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key)))


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)


def _from_fields(cls, d: Mapping[str, Any], what: str):
    """``cls(**d)`` for a dataclass, refusing keys that are not its fields."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(d) - known)
    _check(not unknown, f"unknown {what} keys {unknown}; expected a subset of {sorted(known)}.")
    return cls(**dict(d))


# =========================================================================================
# Configuration
# =========================================================================================

# Tuned (seed 20250101, default CausalModel) so the counterfactual search at the paper's
# epsilon = 0.9, m = 5 solves most held-out samples predicted low: more ``stop`` and
# ``hesitate`` (mid behaviours one interval path away from driving on), fewer detours and
# back-ups (they spread samples over sparse position clusters); docs/simulator.md.
_DEFAULT_BEHAVIOUR_WEIGHTS = (
    ("direct", 0.24),
    ("hesitate", 0.14),
    ("stop", 0.18),
    ("rotate_away", 0.09),
    ("spin", 0.07),
    ("back_up", 0.08),
    ("detour", 0.08),
    ("oscillate", 0.12),
)


@dataclass(frozen=True)
class SimulatorConfig:
    """Every parameter of the simulator (units in the names: m, s, rad, m/s, rad/s).

    Ranges ``(low, high)`` are sampled uniformly per scene, participant or sample. The
    defaults make episodes resemble SEAN TOGETHER's Robot-Following task; see
    ``docs/simulator.md`` for the meaning of each one.

    Attributes
    ----------
    n_scenes : int
        Number of procedurally generated warehouse variants (``scene_id`` ``warehouse_a``,
        ``warehouse_b``, ...); each sample is placed in one drawn uniformly.
    window_s, frame_rate_hz : float
        Length of a rated window and frame rate of the stored frames (8 s at 5 Hz gives
        41 frames, t = 0, 0.2, ..., 8.0).
    substeps : int
        Integration steps per frame (dynamics run at ``frame_rate_hz * substeps``).
    map_resolution_m : float
        Occupancy-map cell size.
    shelf_length_m, shelf_width_m, aisle_width_m, cross_aisle_m, margin_m : (float, float)
        Warehouse layout: shelf blocks of length x width in rows separated by aisles,
        columns of blocks separated by a cross aisle, open margins to the outer walls.
    shelf_rows, shelf_columns : (int, int)
        Inclusive ranges of the number of block rows and columns.
    wall_thickness_m, post_size_m : float
        Outer walls and wall stubs; square posts.
    n_posts, n_wall_stubs : (int, int)
        Inclusive ranges of free-standing posts and wall stubs per scene.
    robot_max_speed_mps, robot_max_omega_rps : float
        Unicycle limits ``|v|``, ``|omega|``.
    robot_max_accel_mps2, robot_max_alpha_rps2 : float
        Acceleration limits (smooth starts and stops).
    robot_radius_m : float
        The robot centre never comes closer than this to an occupied cell centre; a step
        that would slides along the free axis or stops.
    heading_gain_per_s : float
        Proportional heading controller ``omega = k * heading_error``.
    arrive_radius_m, slow_radius_m : float
        The robot stops within ``arrive`` of its target and slows down linearly within
        ``slow``.
    goal_clearance_m, start_clearance_m : float
        Minimum distance of the goal / start to obstacles.
    start_goal_distance_m : (float, float)
        Robot start distance from the goal.
    start_aligned_prob, start_misalignment_sd_rad : float
        With this probability the robot starts roughly facing the goal (normal offset
        with this s.d.), otherwise with a uniform heading.
    behaviour_weights : tuple of (name, weight)
        Mix of :data:`BEHAVIOURS` (normalised).
    cruise_speed_mps : (float, float)
        Forward speed of goal-directed driving.
    follower_gap_m, follower_lag_s, follower_gain_per_s, follower_max_speed_mps : (float, float)
        Per-participant follower style (see :class:`FollowerStyle`).
    follower_noise_mps, follower_relaxation_s : float
        Velocity noise (per sqrt(s)) and velocity relaxation time of the follower.
    follower_radius_m : float
        Follower clearance to obstacles.
    follower_min_distance_m : float
        The follower steps back when the robot comes closer than this.
    agent_count_weights : tuple of 5 floats
        P(0, 1, 2, 3, 4 pedestrians) per sample (normalised).
    agent_spawn_radius_m : (float, float)
        Pedestrians start in this annulus around the robot.
    agent_desired_speed_mps, agent_speed_sd_mps : float
        Social force: desired walking speed (normal, clipped to [0.8, 1.8]).
    agent_standing_prob : float
        Probability that a pedestrian stands (desired speed 0).
    agent_relaxation_s : float
        Time to reach the desired velocity.
    agent_radius_m : float
        Body radius (robot and follower use it too in the repulsion).
    agent_repulsion_mps2, agent_repulsion_range_m, agent_anisotropy : float
        Helbing-Molnar repulsion ``A * exp((2 r - d) / B)`` weighted by
        ``lambda + (1 - lambda) (1 + cos phi) / 2``.
    wall_repulsion_mps2, wall_repulsion_range_m : float
        Wall repulsion ``A_w * exp((r - c) / B_w)`` along the clearance gradient.
    agent_max_speed_factor : float
        Speed cap as a multiple of the desired speed.
    agent_observation_radius_m : float
        Pedestrians farther than this from the robot are recorded as NaN (SEAN keeps agents
        within the robot's 7.2-m public space).
    """

    n_scenes: int = 3
    window_s: float = 8.0
    frame_rate_hz: float = 5.0
    substeps: int = 2
    map_resolution_m: float = 0.1
    shelf_length_m: tuple[float, float] = (20.5, 22.5)
    shelf_width_m: tuple[float, float] = (4.8, 5.2)
    aisle_width_m: tuple[float, float] = (4.5, 5.5)
    cross_aisle_m: tuple[float, float] = (5.0, 8.0)
    margin_m: tuple[float, float] = (5.0, 9.0)
    shelf_rows: tuple[int, int] = (3, 4)
    shelf_columns: tuple[int, int] = (1, 2)
    wall_thickness_m: float = 0.3
    post_size_m: float = 0.5
    n_posts: tuple[int, int] = (3, 8)
    n_wall_stubs: tuple[int, int] = (1, 3)
    robot_max_speed_mps: float = 0.5
    robot_max_omega_rps: float = 1.5
    robot_max_accel_mps2: float = 1.0
    robot_max_alpha_rps2: float = 4.0
    robot_radius_m: float = 0.3
    heading_gain_per_s: float = 2.5
    arrive_radius_m: float = 0.3
    slow_radius_m: float = 1.0
    goal_clearance_m: float = 1.0
    start_clearance_m: float = 0.8
    start_goal_distance_m: tuple[float, float] = (2.5, 10.0)
    start_aligned_prob: float = 0.6
    start_misalignment_sd_rad: float = 0.35
    behaviour_weights: tuple[tuple[str, float], ...] = _DEFAULT_BEHAVIOUR_WEIGHTS
    cruise_speed_mps: tuple[float, float] = (0.35, 0.5)
    follower_gap_m: tuple[float, float] = (1.0, 2.0)
    follower_lag_s: tuple[float, float] = (0.4, 1.2)
    follower_gain_per_s: tuple[float, float] = (0.8, 1.6)
    follower_max_speed_mps: tuple[float, float] = (1.2, 1.6)
    follower_noise_mps: float = 0.08
    follower_relaxation_s: float = 0.4
    follower_radius_m: float = 0.25
    follower_min_distance_m: float = 0.7
    agent_count_weights: tuple[float, ...] = (0.25, 0.25, 0.2, 0.15, 0.15)
    agent_spawn_radius_m: tuple[float, float] = (1.5, 7.0)
    agent_desired_speed_mps: float = 1.3
    agent_speed_sd_mps: float = 0.15
    agent_standing_prob: float = 0.15
    agent_relaxation_s: float = 0.5
    agent_radius_m: float = 0.3
    agent_repulsion_mps2: float = 2.1
    agent_repulsion_range_m: float = 0.3
    agent_anisotropy: float = 0.5
    wall_repulsion_mps2: float = 5.0
    wall_repulsion_range_m: float = 0.2
    agent_max_speed_factor: float = 1.3
    agent_observation_radius_m: float = 7.2

    def __post_init__(self) -> None:
        # Normalise sequences (e.g. lists from YAML) to tuples so the config stays hashable.
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, list) or (isinstance(v, tuple) and f.name == "behaviour_weights"):
                if f.name == "behaviour_weights":
                    v = tuple((str(n), float(w)) for n, w in v)
                else:
                    v = tuple(v)
                object.__setattr__(self, f.name, v)
        if isinstance(self.behaviour_weights, Mapping):
            object.__setattr__(
                self,
                "behaviour_weights",
                tuple((str(n), float(w)) for n, w in self.behaviour_weights.items()),
            )
        self._validate()

    def _validate(self) -> None:
        check_int("n_scenes", self.n_scenes, low=1, high=26, hint="scenes are named a..z")
        _check(
            self.window_s > 0 and self.frame_rate_hz > 0,
            f"window_s and frame_rate_hz must be > 0; got {self.window_s!r}, "
            f"{self.frame_rate_hz!r}.",
        )
        n = self.window_s * self.frame_rate_hz
        _check(
            abs(n - round(n)) < 1e-9 and round(n) >= 1,
            f"window_s * frame_rate_hz must be a whole number of frame periods; got "
            f"{self.window_s} s * {self.frame_rate_hz} Hz = {n}.",
        )
        check_int("substeps", self.substeps, low=1)
        for name in (
            "map_resolution_m",
            "robot_max_speed_mps",
            "robot_max_omega_rps",
            "robot_max_accel_mps2",
            "robot_max_alpha_rps2",
            "robot_radius_m",
            "agent_relaxation_s",
            "follower_relaxation_s",
            "agent_radius_m",
            "agent_repulsion_range_m",
            "wall_repulsion_range_m",
            "heading_gain_per_s",
        ):
            check_interval(name, getattr(self, name), low=0, expected="a positive number")
        for name in (
            "shelf_length_m",
            "shelf_width_m",
            "aisle_width_m",
            "cross_aisle_m",
            "margin_m",
            "shelf_rows",
            "shelf_columns",
            "n_posts",
            "n_wall_stubs",
            "start_goal_distance_m",
            "cruise_speed_mps",
            "follower_gap_m",
            "follower_lag_s",
            "follower_gain_per_s",
            "follower_max_speed_mps",
            "agent_spawn_radius_m",
        ):
            v = getattr(self, name)
            _check(
                isinstance(v, tuple) and len(v) == 2 and 0 <= v[0] <= v[1],
                f"{name} must be a range (low, high) with 0 <= low <= high; got {v!r}.",
            )
        _check(
            self.cruise_speed_mps[1] <= self.robot_max_speed_mps,
            f"cruise_speed_mps {self.cruise_speed_mps} exceeds robot_max_speed_mps "
            f"{self.robot_max_speed_mps}.",
        )
        names = [n for n, _ in self.behaviour_weights]
        unknown = sorted(set(names) - set(BEHAVIOURS))
        _check(
            not unknown and len(set(names)) == len(names),
            f"behaviour_weights names must be distinct and among {BEHAVIOURS}; got {names}.",
        )
        w = [wt for _, wt in self.behaviour_weights]
        _check(
            all(x >= 0 for x in w) and sum(w) > 0,
            f"behaviour_weights must be >= 0 and not all zero; got {w}.",
        )
        _check(
            len(self.agent_count_weights) == N_AGENT_SLOTS + 1
            and all(x >= 0 for x in self.agent_count_weights)
            and sum(self.agent_count_weights) > 0,
            f"agent_count_weights must be {N_AGENT_SLOTS + 1} non-negative weights "
            f"(P of 0..{N_AGENT_SLOTS} pedestrians); got {self.agent_count_weights!r}.",
        )
        for name in ("start_aligned_prob", "agent_standing_prob", "agent_anisotropy"):
            v = getattr(self, name)
            _check(0.0 <= v <= 1.0, f"{name} must be in [0, 1]; got {v!r}.")

    # -- derived -------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        """Frames per window (41 for 8 s at 5 Hz)."""
        return int(round(self.window_s * self.frame_rate_hz)) + 1

    @property
    def frame_times(self) -> np.ndarray:
        """ndarray of shape (n_frames,), seconds: 0, 1/f, ..., window_s."""
        return np.arange(self.n_frames) / float(self.frame_rate_hz)

    @property
    def behaviour_probabilities(self) -> np.ndarray:
        """ndarray of shape (len(BEHAVIOURS),): the normalised mix, in BEHAVIOURS order."""
        w = dict(self.behaviour_weights)
        p = np.array([float(w.get(b, 0.0)) for b in BEHAVIOURS])
        return p / p.sum()

    # -- (de)serialisation for dataset.yaml -----------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain YAML/JSON-safe dict (tuples as lists, behaviour weights as a mapping)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "behaviour_weights":
                out[f.name] = {n: float(w) for n, w in v}
            elif isinstance(v, tuple):
                out[f.name] = [x.item() if isinstance(x, np.generic) else x for x in v]
            else:
                out[f.name] = v.item() if isinstance(v, np.generic) else v
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SimulatorConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ConfigError."""
        return _from_fields(cls, d, "simulator config")


@dataclass(frozen=True)
class FollowerStyle:
    """How one participant follows the robot (drawn per participant).

    Attributes
    ----------
    gap_m : float
        Preferred distance to the robot, metres.
    lag_s : float
        The follower walks toward where the robot was ``lag_s`` seconds ago (its trail).
    gain_per_s : float
        Desired speed = ``gain * (distance to robot - gap)``, clipped to [0, max_speed].
    max_speed_mps : float
        Walking speed limit.
    noise_mps : float
        Velocity noise, m/s per sqrt(s).
    relaxation_s : float
        Time constant with which the velocity follows the desired velocity.
    radius_m : float
        Clearance kept to obstacles when a map is given.
    min_distance_m : float
        Closer to the robot than this, the follower steps back.
    """

    gap_m: float = 1.5
    lag_s: float = 0.8
    gain_per_s: float = 1.2
    max_speed_mps: float = 1.4
    noise_mps: float = 0.08
    relaxation_s: float = 0.4
    radius_m: float = 0.25
    min_distance_m: float = 0.7


def _draw_follower_style(rng: np.random.Generator, cfg: SimulatorConfig) -> FollowerStyle:
    return FollowerStyle(
        gap_m=float(rng.uniform(*cfg.follower_gap_m)),
        lag_s=float(rng.uniform(*cfg.follower_lag_s)),
        gain_per_s=float(rng.uniform(*cfg.follower_gain_per_s)),
        max_speed_mps=float(rng.uniform(*cfg.follower_max_speed_mps)),
        noise_mps=cfg.follower_noise_mps,
        relaxation_s=cfg.follower_relaxation_s,
        radius_m=cfg.follower_radius_m,
        min_distance_m=cfg.follower_min_distance_m,
    )


def _simulator_provenance(bundle: Bundle) -> Mapping[str, Any]:
    prov = getattr(bundle.meta, "provenance", None) or {}
    sim = prov.get("simulator") if isinstance(prov, Mapping) else None
    where = getattr(bundle, "source", "") or getattr(bundle.meta, "name", "the bundle")
    if not isinstance(sim, Mapping) or "rater" not in sim or "seed" not in sim:
        raise ConfigError(
            f"{where}: this bundle was not made by causalnav's simulator (its dataset.yaml "
            f"has no provenance.simulator with a seed and rater), so it has no hidden rater. "
            f"The simulated user study and follower re-simulation need a simulated bundle, "
            f"e.g. one made by simulate_bundle (or the simulate command)."
        )
    return sim
