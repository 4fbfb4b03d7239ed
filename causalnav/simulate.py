"""The Robot-Following simulator and its hidden rater (docs/simulator.md).

The real SEAN TOGETHER data cannot be redistributed, so causalnav ships **simulated**
episodes that look like it: a procedurally generated warehouse (shelf blocks about
21.5 m x 5 m in rows with 5 m aisles, posts, wall stubs, outer walls), a navigation goal, a
unicycle robot (``|v| <= 0.5 m/s``, ``|omega| <= 1.5 rad/s``) running one of eight scripted
behaviours, a human follower that trails it with a lag and a preferred gap, and 0-4
pedestrians moving with a social-force model. Each 8-s window (5 Hz, 41 frames) is rated by
a **hidden rater**: per-participant random effects plus latent perceived competence,
intention and surprise driven by what the robot does *and* by things the CBN cannot see
(pedestrian and wall proximity, the follower's gap), plus noise, cut into 1-5 Likert scores.

Entry points
------------
:func:`simulate_bundle`
    A whole dataset bundle (the default one is ``assets/robot_following_sim``).
:class:`HiddenRater`
    Rates *any* trajectory in the bundle frame format, so counterfactual behaviour can be
    rated by simulated people (the simulated user study, docs/evaluation.md).
:func:`simulate_follower`
    Re-simulates the follower behind a changed robot path.

Reproducibility: every random quantity comes from a stream derived from one integer seed
with ``numpy.random.SeedSequence(seed, spawn_key=(kind, i, j))`` — one stream per scene, per
participant and per sample — so a sample does not depend on how many others are generated
or in which order. All equations and parameter values are in ``docs/simulator.md``.
"""

from __future__ import annotations

import math
import re
import weakref
from dataclasses import asdict, dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
import pandas as pd

from ._random import RandomState, check_random_state, derive_seed
from .exceptions import ConfigError
from .features import misalignment
from .features import wrap_angle as _wrap
from .maps import OccupancyMap

if TYPE_CHECKING:  # pragma: no cover
    from .bundle import Bundle

__all__ = [
    "BEHAVIOURS",
    "SimulatorConfig",
    "FollowerStyle",
    "CueWeights",
    "HiddenRater",
    "ParticipantEffects",
    "PerceptionCues",
    "Latent",
    "Rating",
    "SimulatedParticipant",
    "simulate_bundle",
    "simulate_follower",
    "generate_warehouse",
    "sample_behaviours",
    "participants_from_bundle",
]

#: The scripted robot behaviours, in the order used for ``behaviour_weights``.
BEHAVIOURS = ("direct", "hesitate", "stop", "rotate_away", "spin", "back_up", "detour",
              "oscillate")

N_AGENT_SLOTS = 4  # agent_0 .. agent_3 columns; SPEC: 0-4 pedestrians

# spawn_key prefixes of the independent random streams (see module docstring).
_KEY_SCENE, _KEY_PARTICIPANT, _KEY_EPISODE, _KEY_RATING = 0, 1, 2, 3
# Stored poses are rounded to 1 mm / 1 mrad (finer than VR tracking needs): it halves the
# parquet file. Speeds computed from stored frames are therefore exact only to ~0.01 m/s.
# The rater sees the rounded poses, so re-rating a stored sample reproduces its rating.
_POSE_DECIMALS = 3


def _stream(seed: int, *key: int) -> np.random.Generator:
    """The independent generator for ``(seed, key)``; never the global RNG."""
    return check_random_state(np.random.default_rng(np.random.SeedSequence(seed,
                                                                           spawn_key=key)))


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)


# =========================================================================================
# Configuration
# =========================================================================================

# Tuned (seed 20250101, default CausalModel) so the counterfactual search at the paper's
# epsilon = 0.9, m = 5 solves most held-out samples predicted low: more ``stop`` and
# ``hesitate`` (mid behaviours one interval path away from driving on), fewer detours and
# back-ups (they spread samples over sparse position clusters); docs/simulator.md.
_DEFAULT_BEHAVIOUR_WEIGHTS = (("direct", 0.24), ("hesitate", 0.14), ("stop", 0.18),
                              ("rotate_away", 0.09), ("spin", 0.07), ("back_up", 0.08),
                              ("detour", 0.08), ("oscillate", 0.12))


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
            object.__setattr__(self, "behaviour_weights",
                               tuple((str(n), float(w)) for n, w in self.behaviour_weights.items()))
        self._validate()

    def _validate(self) -> None:
        _check(isinstance(self.n_scenes, (int, np.integer)) and 1 <= self.n_scenes <= 26,
               f"n_scenes must be an integer in 1..26; got {self.n_scenes!r}.")
        _check(self.window_s > 0 and self.frame_rate_hz > 0,
               f"window_s and frame_rate_hz must be > 0; got {self.window_s!r}, "
               f"{self.frame_rate_hz!r}.")
        n = self.window_s * self.frame_rate_hz
        _check(abs(n - round(n)) < 1e-9 and round(n) >= 1,
               f"window_s * frame_rate_hz must be a whole number of frame periods; got "
               f"{self.window_s} s * {self.frame_rate_hz} Hz = {n}.")
        _check(isinstance(self.substeps, (int, np.integer)) and self.substeps >= 1,
               f"substeps must be an integer >= 1; got {self.substeps!r}.")
        for name in ("map_resolution_m", "robot_max_speed_mps", "robot_max_omega_rps",
                     "robot_max_accel_mps2", "robot_max_alpha_rps2", "robot_radius_m",
                     "agent_relaxation_s", "follower_relaxation_s", "agent_radius_m",
                     "agent_repulsion_range_m", "wall_repulsion_range_m", "heading_gain_per_s"):
            v = getattr(self, name)
            _check(isinstance(v, (int, float)) and math.isfinite(v) and v > 0,
                   f"{name} must be a positive number; got {v!r}.")
        for name in ("shelf_length_m", "shelf_width_m", "aisle_width_m", "cross_aisle_m",
                     "margin_m", "shelf_rows", "shelf_columns", "n_posts", "n_wall_stubs",
                     "start_goal_distance_m", "cruise_speed_mps", "follower_gap_m",
                     "follower_lag_s", "follower_gain_per_s", "follower_max_speed_mps",
                     "agent_spawn_radius_m"):
            v = getattr(self, name)
            _check(isinstance(v, tuple) and len(v) == 2 and 0 <= v[0] <= v[1],
                   f"{name} must be a range (low, high) with 0 <= low <= high; got {v!r}.")
        _check(self.cruise_speed_mps[1] <= self.robot_max_speed_mps,
               f"cruise_speed_mps {self.cruise_speed_mps} exceeds robot_max_speed_mps "
               f"{self.robot_max_speed_mps}.")
        names = [n for n, _ in self.behaviour_weights]
        unknown = sorted(set(names) - set(BEHAVIOURS))
        _check(not unknown and len(set(names)) == len(names),
               f"behaviour_weights names must be distinct and among {BEHAVIOURS}; got "
               f"{names}.")
        w = [wt for _, wt in self.behaviour_weights]
        _check(all(x >= 0 for x in w) and sum(w) > 0,
               f"behaviour_weights must be >= 0 and not all zero; got {w}.")
        _check(len(self.agent_count_weights) == N_AGENT_SLOTS + 1
               and all(x >= 0 for x in self.agent_count_weights)
               and sum(self.agent_count_weights) > 0,
               f"agent_count_weights must be {N_AGENT_SLOTS + 1} non-negative weights "
               f"(P of 0..{N_AGENT_SLOTS} pedestrians); got {self.agent_count_weights!r}.")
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
    def from_dict(cls, d: Mapping[str, Any]) -> "SimulatorConfig":
        """Inverse of :meth:`to_dict`; unknown keys raise ConfigError."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        _check(not unknown, f"unknown simulator config keys {unknown}; expected a subset of "
                            f"{sorted(known)}.")
        return cls(**dict(d))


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
    return FollowerStyle(gap_m=float(rng.uniform(*cfg.follower_gap_m)),
                         lag_s=float(rng.uniform(*cfg.follower_lag_s)),
                         gain_per_s=float(rng.uniform(*cfg.follower_gain_per_s)),
                         max_speed_mps=float(rng.uniform(*cfg.follower_max_speed_mps)),
                         noise_mps=cfg.follower_noise_mps,
                         relaxation_s=cfg.follower_relaxation_s,
                         radius_m=cfg.follower_radius_m,
                         min_distance_m=cfg.follower_min_distance_m)


# =========================================================================================
# Warehouse maps and clearance fields
# =========================================================================================

def generate_warehouse(random_state: RandomState = None,
                       config: SimulatorConfig | None = None) -> OccupancyMap:
    """A procedurally generated warehouse occupancy map.

    Shelf blocks (``shelf_length_m`` x ``shelf_width_m``, about 21.5 m x 5 m) in
    ``shelf_rows`` rows separated by ``aisle_width_m`` aisles and ``shelf_columns`` columns
    separated by a cross aisle; open margins; a few square posts and wall stubs in the open
    areas; outer walls. Like the SEAN warehouse map, but smaller and varied by the seed.

    Parameters
    ----------
    random_state : int, Generator or None
    config : SimulatorConfig, optional

    Returns
    -------
    OccupancyMap
        Resolution ``config.map_resolution_m``, origin chosen so the warehouse is centred
        on (0, 0); yaw 0.
    """
    cfg = config or SimulatorConfig()
    rng = check_random_state(random_state)
    res = cfg.map_resolution_m
    n_rows = int(rng.integers(cfg.shelf_rows[0], cfg.shelf_rows[1] + 1))
    n_cols = int(rng.integers(cfg.shelf_columns[0], cfg.shelf_columns[1] + 1))
    length = rng.uniform(*cfg.shelf_length_m)
    width = rng.uniform(*cfg.shelf_width_m)
    aisle = rng.uniform(*cfg.aisle_width_m)
    cross = rng.uniform(*cfg.cross_aisle_m)
    ml, mr, mb, mt = rng.uniform(*cfg.margin_m, size=4)
    wall = cfg.wall_thickness_m
    size_x = wall + ml + n_cols * length + (n_cols - 1) * cross + mr + wall
    size_y = wall + mb + n_rows * width + (n_rows - 1) * aisle + mt + wall
    nx, ny = int(math.ceil(size_x / res)), int(math.ceil(size_y / res))
    occ = np.zeros((ny, nx), dtype=bool)  # row 0 = bottom while drawing; flipped at the end

    def fill(x0: float, y0: float, x1: float, y1: float) -> None:
        c0, c1 = max(int(math.floor(x0 / res)), 0), min(int(math.ceil(x1 / res)), nx)
        r0, r1 = max(int(math.floor(y0 / res)), 0), min(int(math.ceil(y1 / res)), ny)
        occ[r0:r1, c0:c1] = True

    fill(0, 0, size_x, wall)
    fill(0, size_y - wall, size_x, size_y)
    fill(0, 0, wall, size_y)
    fill(size_x - wall, 0, size_x, size_y)
    shelves = []
    for c in range(n_cols):
        x0 = wall + ml + c * (length + cross)
        for r in range(n_rows):
            y0 = wall + mb + r * (width + aisle)
            shelves.append((x0, y0, x0 + length, y0 + width))
            fill(x0, y0, x0 + length, y0 + width)
    # Wall stubs: from the left or right outer wall toward the shelves, level with a shelf
    # row (as in the SEAN map), leaving a passage of at least 2 m before the shelves.
    for _ in range(int(rng.integers(cfg.n_wall_stubs[0], cfg.n_wall_stubs[1] + 1))):
        x0s, y0s, x1s, y1s = shelves[int(rng.integers(len(shelves)))]
        y = (y0s + y1s) / 2 + rng.uniform(-1.0, 1.0)
        if rng.random() < 0.5:
            stub = min(rng.uniform(3.0, 7.0), ml - 2.0)
            if stub > 1.0:
                fill(wall, y - wall / 2, wall + stub, y + wall / 2)
        else:
            stub = min(rng.uniform(3.0, 7.0), mr - 2.0)
            if stub > 1.0:
                fill(size_x - wall - stub, y - wall / 2, size_x - wall, y + wall / 2)
    # Posts in the open areas, at least 1.5 m from shelves and walls so aisles stay open.
    n_posts = int(rng.integers(cfg.n_posts[0], cfg.n_posts[1] + 1))
    placed = 0
    for _ in range(50 * max(n_posts, 1)):
        if placed >= n_posts:
            break
        px, py = rng.uniform(wall + 1.5, size_x - wall - 1.5), rng.uniform(wall + 1.5,
                                                                           size_y - wall - 1.5)
        if any(x0 - 1.5 < px < x1 + 1.5 and y0 - 1.5 < py < y1 + 1.5
               for x0, y0, x1, y1 in shelves):
            continue
        h = cfg.post_size_m / 2
        fill(px - h, py - h, px + h, py + h)
        placed += 1
    origin = (-round(nx / 2) * res, -round(ny / 2) * res, 0.0)
    return OccupancyMap.from_occupancy(occ[::-1], res, origin)


class _Field:
    """Clearance (distance to the nearest occupied cell centre, metres) and its gradient.

    Built from an :class:`OccupancyMap`'s ``occupied`` cells; lookups go through the map's
    own ``world_to_cell`` so there is one definition of where a point falls.
    """

    def __init__(self, occupancy_map: OccupancyMap):
        from scipy.ndimage import distance_transform_edt

        self.map = occupancy_map
        occupied = np.asarray(occupancy_map.occupied)
        if occupied.any():
            clearance = distance_transform_edt(~occupied) * occupancy_map.resolution
        else:
            clearance = np.full(occupied.shape, np.inf)
        self.clearance = clearance
        finite = np.where(np.isfinite(clearance), clearance, 0.0)
        # Rows run downward (row 0 = top), so +y is -row.
        d_row, d_col = np.gradient(finite, occupancy_map.resolution)
        norm = np.hypot(d_row, d_col)
        norm[norm == 0] = 1.0
        self.normal_x, self.normal_y = d_col / norm, -d_row / norm
        yaw = occupancy_map.origin[2]
        if yaw != 0.0:  # gradients live in the grid frame; rotate them into the world
            c, s = math.cos(yaw), math.sin(yaw)
            self.normal_x, self.normal_y = (c * self.normal_x - s * self.normal_y,
                                            s * self.normal_x + c * self.normal_y)

    def _cells(self, x, y):
        row, col = self.map.world_to_cell(x, y)
        row, col = np.asarray(row), np.asarray(col)
        h, w = self.clearance.shape
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        return np.clip(row, 0, h - 1), np.clip(col, 0, w - 1), inside

    def clearance_at(self, x, y, outside: float = 0.0) -> np.ndarray:
        """Clearance at world points (broadcast shape); ``outside`` beyond the grid."""
        row, col, inside = self._cells(x, y)
        return np.where(inside, self.clearance[row, col], outside)

    def normal_at(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Unit vector pointing away from the nearest obstacle (zero outside the grid)."""
        row, col, inside = self._cells(x, y)
        return (np.where(inside, self.normal_x[row, col], 0.0),
                np.where(inside, self.normal_y[row, col], 0.0))


_FIELD_CACHE: "weakref.WeakKeyDictionary[OccupancyMap, _Field]" = weakref.WeakKeyDictionary()


def _field(occupancy_map: OccupancyMap) -> _Field:
    """The (cached) clearance field of a map; maps are immutable, so caching is safe."""
    f = _FIELD_CACHE.get(occupancy_map)
    if f is None:
        f = _FIELD_CACHE[occupancy_map] = _Field(occupancy_map)
    return f


# =========================================================================================
# Per-sample draws (all randomness of an episode happens here, from the sample's stream)
# =========================================================================================

def _segments_clear(fld: _Field, x0, y0, x1, y1, clearance: float,
                    step: float = 0.1) -> np.ndarray:
    """Which straight segments (x0, y0) -> (x1, y1) keep ``clearance`` all along.

    Arrays of shape (m,) broadcast together; returns bool (m,). One map lookup for all.
    """
    x0, y0, x1, y1 = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=float))
                                           for v in (x0, y0, x1, y1)))
    if x0.size == 0:
        return np.zeros(0, dtype=bool)
    n = max(int(np.max(np.hypot(x1 - x0, y1 - y0)) / step), 1) + 1
    s = np.linspace(0.0, 1.0, n)
    px = x0[:, None] + s * (x1 - x0)[:, None]
    py = y0[:, None] + s * (y1 - y0)[:, None]
    return np.all(fld.clearance_at(px, py) >= clearance, axis=1)


def _free_point(rng: np.random.Generator, fld: _Field, clearance: float) -> tuple[float, float]:
    xmin, xmax, ymin, ymax = fld.map.extent
    for _ in range(200):  # a batch of candidates per round keeps this cheap
        xs, ys = rng.uniform(xmin, xmax, 32), rng.uniform(ymin, ymax, 32)
        ok = np.flatnonzero(fld.clearance_at(xs, ys) >= clearance)
        if ok.size:
            return float(xs[ok[0]]), float(ys[ok[0]])
    raise ConfigError(f"the map has no free point with {clearance} m clearance; use a larger "
                      f"map or smaller clearances.")


def _free_ray_length(fld: _Field, x, y, angles, max_len: float, clearance: float):
    """For each angle, how far one can walk from (x, y) keeping ``clearance``, metres."""
    steps = np.arange(1, int(max_len / 0.2) + 1) * 0.2
    px = x + np.cos(angles)[:, None] * steps
    py = y + np.sin(angles)[:, None] * steps
    blocked = fld.clearance_at(px, py) < clearance
    first = np.where(blocked.any(axis=1), blocked.argmax(axis=1), steps.size)
    return np.where(first > 0, steps[np.maximum(first - 1, 0)], 0.0)


def _gate(rng: np.random.Generator, n: int, dt: float) -> np.ndarray:
    """Speed multiplier for 'hesitate': stop-and-go pulses or a uniformly slow crawl."""
    if rng.random() < 0.6:
        gate = np.empty(n)
        go = rng.random() < 0.5
        k = 0
        while k < n:
            dur = rng.uniform(0.8, 2.0) if go else rng.uniform(0.6, 1.8)
            m = max(int(round(dur / dt)), 1)
            gate[k:k + m] = 1.0 if go else 0.0
            k += m
            go = not go
        return gate
    return np.full(n, rng.uniform(0.15, 0.45))


def _draw_episode(rng: np.random.Generator, fields_: Sequence[_Field], cfg: SimulatorConfig,
                  style: FollowerStyle) -> dict[str, Any]:
    """Everything random about one episode, as scalars and small arrays."""
    n_sub = (cfg.n_frames - 1) * cfg.substeps
    dt = 1.0 / (cfg.frame_rate_hz * cfg.substeps)
    # Behaviour first: sample_behaviours() re-derives it from this very first draw.
    behaviour = int(rng.choice(len(BEHAVIOURS), p=cfg.behaviour_probabilities))
    scene = int(rng.integers(len(fields_)))
    fld = fields_[scene]
    gx, gy = _free_point(rng, fld, cfg.goal_clearance_m)
    # Start: a free point at the drawn distance, preferably with a clear straight line to
    # the goal (the robot's scripted driving is straight-line; a planner is out of scope).
    # Candidates are drawn in one batch so the map is consulted twice, not 60 times.
    los = cfg.robot_radius_m + 0.1
    d = rng.uniform(*cfg.start_goal_distance_m, size=60)
    a = rng.uniform(-math.pi, math.pi, size=60)
    cx, cy = gx + d * np.cos(a), gy + d * np.sin(a)
    free = np.flatnonzero(fld.clearance_at(cx, cy) >= cfg.start_clearance_m)
    visible = free[_segments_clear(fld, cx[free], cy[free], gx, gy, los)]
    if visible.size:
        start = (float(cx[visible[0]]), float(cy[visible[0]]))
    elif free.size:
        start = (float(cx[free[0]]), float(cy[free[0]]))
    else:
        start = _free_point(rng, fld, cfg.start_clearance_m)
    sx, sy = start
    bearing = math.atan2(gy - sy, gx - sx)
    if rng.random() < cfg.start_aligned_prob:
        offset = rng.normal(0.0, cfg.start_misalignment_sd_rad)
    else:
        offset = rng.uniform(-math.pi, math.pi)
    th0 = float(_wrap(bearing + offset))
    v_des = rng.uniform(*cfg.cruise_speed_mps)
    v0 = float(rng.uniform(0.0, v_des) * max(0.0, math.cos(offset)) ** 2)
    sign = 1.0 if rng.random() < 0.5 else -1.0

    spec: dict[str, Any] = dict(
        behaviour=behaviour, scene=scene, x0=sx, y0=sy, th0=th0, v0=v0, gx=gx, gy=gy,
        v_des=v_des, sign=sign, t_switch=0.0, aux_speed=0.0, aux_rate=0.0, osc_amp=0.0,
        osc_freq=0.0, osc_phase=0.0, wpx=gx, wpy=gy, then_goto=0.0, gate=np.ones(n_sub))
    name = BEHAVIOURS[behaviour]
    if name == "hesitate":
        spec["gate"] = _gate(rng, n_sub, dt)
    elif name == "stop":
        spec["t_switch"] = rng.uniform(0.0, 2.5)
    elif name == "rotate_away":
        spec["t_switch"] = rng.uniform(0.0, 2.0)
        spec["aux_rate"] = rng.uniform(0.6, 1.0) * math.pi   # how far past the goal bearing
        spec["aux_speed"] = rng.uniform(0.0, 0.3)            # creeping away after turning
    elif name == "spin":
        spec["t_switch"] = rng.uniform(0.0, 1.5)
        spec["aux_rate"] = rng.uniform(0.8, cfg.robot_max_omega_rps)
        spec["aux_speed"] = rng.uniform(0.0, 0.05)
    elif name == "back_up":
        spec["t_switch"] = rng.uniform(2.0, 6.0)
        spec["aux_speed"] = rng.uniform(0.15, 0.4)
        spec["aux_rate"] = rng.uniform(0.0, 0.2)
        spec["then_goto"] = float(rng.random() < 0.5)
    elif name == "detour":
        # A waypoint beside the straight line, 2-4.5 m off it, on whichever side is free.
        mx, my = (sx + gx) / 2, (sy + gy) / 2
        px, py = -math.sin(bearing), math.cos(bearing)
        off = rng.uniform(2.0, 4.5)
        sides = np.array([sign, -sign])
        wx, wy = mx + sides * off * px, my + sides * off * py
        ok = np.flatnonzero((fld.clearance_at(wx, wy) >= cfg.start_clearance_m)
                            & _segments_clear(fld, sx, sy, wx, wy, los))
        if ok.size:
            spec["wpx"], spec["wpy"] = float(wx[ok[0]]), float(wy[ok[0]])
    elif name == "oscillate":
        spec["osc_amp"] = rng.uniform(0.5, 1.2)
        spec["osc_freq"] = rng.uniform(0.2, 0.5)
        spec["osc_phase"] = rng.uniform(0.0, 2 * math.pi)

    # Follower starts behind the robot near its preferred gap, in free space; later
    # candidates are closer and spread wider, so one is free even beside a wall.
    k = np.arange(40)
    gap0 = np.maximum(0.6, style.gap_m * rng.uniform(0.8, 1.4, size=40) * (1.0 - k / 60))
    a = th0 + math.pi + rng.normal(0.0, 1.0, size=40) * (0.35 + 0.05 * k)
    cx, cy = sx + gap0 * np.cos(a), sy + gap0 * np.sin(a)
    ok = np.flatnonzero(fld.clearance_at(cx, cy) >= style.radius_m + 0.05)
    if ok.size:
        hx, hy = float(cx[ok[0]]), float(cy[ok[0]])
    else:  # start clearance guarantees a free point 0.5 m away in any direction
        hx, hy = sx - 0.5 * math.cos(th0), sy - 0.5 * math.sin(th0)
    hth = math.atan2(sy - hy, sx - hx) + rng.normal(0.0, 0.2)
    spec.update(hx=hx, hy=hy, hth=hth, follower_noise=rng.standard_normal((n_sub, 2)))

    # Pedestrians: spawned around the robot, walking along a free ray to a far goal.
    n_agents = int(rng.choice(N_AGENT_SLOTS + 1, p=np.asarray(cfg.agent_count_weights)
                              / sum(cfg.agent_count_weights)))
    a_pos = np.full((N_AGENT_SLOTS, 2), np.nan)
    a_goal = np.full((N_AGENT_SLOTS, 2), np.nan)
    a_speed = np.zeros(N_AGENT_SLOTS)
    n_cand = 40
    r = rng.uniform(*cfg.agent_spawn_radius_m, size=n_cand)
    a = rng.uniform(-math.pi, math.pi, size=n_cand)
    cx, cy = sx + r * np.cos(a), sy + r * np.sin(a)
    free = fld.clearance_at(cx, cy) >= cfg.agent_radius_m + 0.2
    taken = [(sx, sy, 1.5), (hx, hy, 1.0)]
    k = 0
    for c in range(n_cand if n_agents else 0):
        if k >= n_agents:
            break
        ax, ay = float(cx[c]), float(cy[c])
        if not free[c] or any(math.hypot(ax - ox, ay - oy) < m for ox, oy, m in taken):
            continue
        angles = rng.uniform(0, 2 * math.pi) + np.arange(16) * (2 * math.pi / 16)
        lengths = _free_ray_length(fld, ax, ay, angles, 15.0, cfg.agent_radius_m + 0.1)
        ok = lengths >= 4.0
        standing = rng.random() < cfg.agent_standing_prob
        if ok.any() and not standing:
            p = np.where(ok, lengths, 0.0)
            i = int(rng.choice(16, p=p / p.sum()))
            a_goal[k] = (ax + (lengths[i] - 0.5) * math.cos(angles[i]),
                         ay + (lengths[i] - 0.5) * math.sin(angles[i]))
            a_speed[k] = float(np.clip(rng.normal(cfg.agent_desired_speed_mps,
                                                  cfg.agent_speed_sd_mps), 0.8, 1.8))
        else:
            a_goal[k] = (ax, ay)
        a_pos[k] = (ax, ay)
        taken.append((ax, ay, 1.0))
        k += 1
    spec.update(agent_pos=a_pos, agent_goal=a_goal, agent_speed=a_speed)
    return spec


def _stack(specs: Sequence[dict[str, Any]]) -> dict[str, np.ndarray]:
    return {k: np.stack([np.asarray(s[k], dtype=float) for s in specs]) for k in specs[0]}


# =========================================================================================
# Dynamics (batched over samples of one scene; every operation is elementwise per sample)
# =========================================================================================

def _goto(x, y, th, tx, ty, v_des, cfg: SimulatorConfig):
    """Unicycle pursuit of a point: turn toward it, drive when roughly facing it."""
    dx, dy = tx - x, ty - y
    dist = np.hypot(dx, dy)
    err = _wrap(np.arctan2(dy, dx) - th)
    w = cfg.heading_gain_per_s * err
    v = v_des * np.maximum(np.cos(err), 0.0) ** 3 * np.minimum(dist / cfg.slow_radius_m, 1.0)
    arrived = dist < cfg.arrive_radius_m
    return np.where(arrived, 0.0, v), np.where(arrived, 0.0, w), dist


def _integrate_robot(s: dict[str, np.ndarray], fld: _Field, cfg: SimulatorConfig) -> np.ndarray:
    """Robot poses on the integration grid, shape (B, n_sub + 1, 3)."""
    n_sub = s["gate"].shape[1]
    dt = 1.0 / (cfg.frame_rate_hz * cfg.substeps)
    b = s["behaviour"].astype(int)
    is_ = {name: b == i for i, name in enumerate(BEHAVIOURS)}
    x, y, th, v = s["x0"].copy(), s["y0"].copy(), s["th0"].copy(), s["v0"].copy()
    w = np.zeros_like(x)
    gx, gy, v_des, sign = s["gx"], s["gy"], s["v_des"], s["sign"]
    # rotate_away: a heading fixed at the start, past the goal bearing by aux_rate
    away = np.arctan2(gy - s["y0"], gx - s["x0"]) + sign * s["aux_rate"]
    reached_wp = np.zeros(x.shape, dtype=bool)
    out = np.empty((x.size, n_sub + 1, 3))
    out[:, 0] = np.stack([x, y, th], axis=1)
    for k in range(n_sub):
        t = k * dt
        before = t < s["t_switch"]
        # detour: head for the waypoint until within 0.6 m of it, then for the goal
        reached_wp |= np.hypot(s["wpx"] - x, s["wpy"] - y) < 0.6
        use_wp = is_["detour"] & ~reached_wp
        tx, ty = np.where(use_wp, s["wpx"], gx), np.where(use_wp, s["wpy"], gy)
        vg, wg, _ = _goto(x, y, th, tx, ty, v_des, cfg)

        err_away = _wrap(away - th)
        v_away = s["aux_speed"] * np.maximum(np.cos(err_away), 0.0) ** 3
        w_away = cfg.heading_gain_per_s * err_away

        osc_target = (np.arctan2(gy - y, gx - x)
                      + s["osc_amp"] * np.sin(2 * np.pi * s["osc_freq"] * t + s["osc_phase"]))
        w_osc = cfg.heading_gain_per_s * _wrap(osc_target - th)
        near_goal = np.hypot(gx - x, gy - y) < cfg.arrive_radius_m
        v_osc = np.where(near_goal, 0.0, 0.7 * v_des)

        goto_after = s["then_goto"] > 0
        # behaviour -> commanded (v, omega) this step; "before" = still in the first phase
        commands = {
            "direct": (vg, wg),
            "hesitate": (vg * s["gate"][:, k], wg),
            "stop": (np.where(before, vg, 0.0), np.where(before, wg, 0.0)),
            "rotate_away": (np.where(before, vg, v_away), np.where(before, wg, w_away)),
            "spin": (np.where(before, vg, s["aux_speed"]),
                     np.where(before, wg, sign * s["aux_rate"])),
            "back_up": (np.where(before, -s["aux_speed"], np.where(goto_after, vg, 0.0)),
                        np.where(before, sign * s["aux_rate"], np.where(goto_after, wg, 0.0))),
            "detour": (vg, wg),
            "oscillate": (v_osc, w_osc),
        }
        masks = [is_[name] for name in BEHAVIOURS]
        vc = np.select(masks, [commands[name][0] for name in BEHAVIOURS])
        wc = np.select(masks, [commands[name][1] for name in BEHAVIOURS])
        # acceleration limits, then velocity limits
        v = v + np.clip(vc - v, -cfg.robot_max_accel_mps2 * dt, cfg.robot_max_accel_mps2 * dt)
        v = np.clip(v, -cfg.robot_max_speed_mps, cfg.robot_max_speed_mps)
        w = w + np.clip(wc - w, -cfg.robot_max_alpha_rps2 * dt, cfg.robot_max_alpha_rps2 * dt)
        w = np.clip(w, -cfg.robot_max_omega_rps, cfg.robot_max_omega_rps)
        x, y, moved = _move(fld, x, y, v * np.cos(th) * dt, v * np.sin(th) * dt,
                            cfg.robot_radius_m)
        v = np.where(moved, v, 0.0)  # blocked: the robot stops and must accelerate again
        th = th + w * dt
        out[:, k + 1] = np.stack([x, y, th], axis=1)
    return out


def _move(fld: _Field | None, x, y, dx, dy, radius: float):
    """Step by (dx, dy) unless that enters an obstacle; then slide along x or y, or stay.

    Returns new x, y and whether any motion happened.
    """
    if fld is None:
        return x + dx, y + dy, np.ones(x.shape, dtype=bool)
    nx, ny = x + dx, y + dy
    ok = fld.clearance_at(nx, ny) >= radius
    ok_x = fld.clearance_at(nx, y) >= radius
    ok_y = fld.clearance_at(x, ny) >= radius
    new_x = np.where(ok | (~ok & ok_x), nx, x)
    new_y = np.where(ok | (~ok & ~ok_x & ok_y), ny, y)
    return new_x, new_y, ok | ok_x | ok_y


def _integrate_follower(t: np.ndarray, robot: np.ndarray, human0: np.ndarray,
                        noise: np.ndarray, style: Mapping[str, np.ndarray],
                        fld: _Field | None) -> np.ndarray:
    """Follower poses, shape (B, n, 3), for robot poses (B, n, 3) on times t (n,).

    The follower walks toward the robot's trail point ``lag`` seconds back, at a speed set
    by how far it is beyond its preferred gap; its velocity relaxes toward that with noise.
    """
    n = t.size
    B = robot.shape[0]
    out = np.empty((B, n, 3))
    hx, hy, hth = human0[:, 0].copy(), human0[:, 1].copy(), human0[:, 2].copy()
    vx, vy = np.zeros(B), np.zeros(B)
    out[:, 0] = np.stack([hx, hy, hth], axis=1)
    rows = np.arange(B)
    for k in range(n - 1):
        dt = t[k + 1] - t[k]
        # trail point at time t_k - lag (the robot's pose at t_0 before the window starts)
        tau = np.maximum(t[k] - style["lag_s"], t[0])
        j = np.clip(np.searchsorted(t, tau, side="right"), 1, n - 1)
        f = np.clip((tau - t[j - 1]) / (t[j] - t[j - 1]), 0.0, 1.0)
        tx = robot[rows, j - 1, 0] + f * (robot[rows, j, 0] - robot[rows, j - 1, 0])
        ty = robot[rows, j - 1, 1] + f * (robot[rows, j, 1] - robot[rows, j - 1, 1])
        rx, ry = robot[:, k, 0], robot[:, k, 1]
        to_robot = np.hypot(rx - hx, ry - hy)
        dxt, dyt = tx - hx, ty - hy
        dist_t = np.hypot(dxt, dyt)
        speed = np.clip(style["gain_per_s"] * (to_robot - style["gap_m"]), 0.0,
                        style["max_speed_mps"])
        speed = np.where(dist_t < 0.1, 0.0, speed)
        ux, uy = dxt / np.maximum(dist_t, 1e-9), dyt / np.maximum(dist_t, 1e-9)
        # A robot backing into the follower makes them step back rather than collide.
        too_close = to_robot < style["min_distance_m"]
        back = np.clip(2.0 * style["gain_per_s"] * (style["min_distance_m"] - to_robot), 0.0,
                       style["max_speed_mps"])
        ax_, ay_ = (hx - rx) / np.maximum(to_robot, 1e-9), (hy - ry) / np.maximum(to_robot, 1e-9)
        want_x = np.where(too_close, back * ax_, speed * ux)
        want_y = np.where(too_close, back * ay_, speed * uy)
        relax = np.minimum(dt / style["relaxation_s"], 1.0)
        sd = style["noise_mps"] * math.sqrt(dt)
        vx = vx + relax * (want_x - vx) + sd * noise[:, k, 0]
        vy = vy + relax * (want_y - vy) + sd * noise[:, k, 1]
        sp = np.hypot(vx, vy)
        cap = np.minimum(1.0, style["max_speed_mps"] / np.maximum(sp, 1e-9))
        vx, vy = vx * cap, vy * cap
        hx, hy, moved = _move(fld, hx, hy, vx * dt, vy * dt, float(style["radius_m"][0]))
        vx, vy = np.where(moved, vx, 0.0), np.where(moved, vy, 0.0)
        # Face the walking direction; when (nearly) standing, turn to watch the robot.
        walking = np.hypot(vx, vy) > 0.15
        target = np.where(walking, np.arctan2(vy, vx), np.arctan2(ry - hy, rx - hx))
        hth = hth + np.clip(_wrap(target - hth), -3.0 * dt, 3.0 * dt)
        out[:, k + 1] = np.stack([hx, hy, hth], axis=1)
    return out


def _integrate_agents(s: dict[str, np.ndarray], robot: np.ndarray, human: np.ndarray,
                      fld: _Field, cfg: SimulatorConfig) -> np.ndarray:
    """Pedestrian poses (B, n, A, 3) by the social-force model; NaN for absent slots."""
    B, n = robot.shape[0], robot.shape[1]
    dt = 1.0 / (cfg.frame_rate_hz * cfg.substeps)
    present = np.isfinite(s["agent_pos"][..., 0])                      # (B, A)
    far = 1e6  # absent agents are parked far away, where every force is exactly 0
    p = np.where(present[..., None], s["agent_pos"], far)              # (B, A, 2)
    goal = np.where(present[..., None], s["agent_goal"], far)
    v0 = s["agent_speed"]                                               # (B, A)
    d = goal - p
    dist = np.hypot(d[..., 0], d[..., 1])
    vel = v0[..., None] * d / np.maximum(dist, 1e-9)[..., None]
    heading = np.arctan2(d[..., 1], d[..., 0])
    A, r = s["agent_pos"].shape[1], cfg.agent_radius_m
    out = np.full((B, n, A, 3), np.nan)
    out[:, 0, :, :2], out[:, 0, :, 2] = p, heading
    eye = np.eye(A, dtype=bool)
    for k in range(n - 1):
        d = goal - p
        dist = np.hypot(d[..., 0], d[..., 1])
        desired = np.where((dist > 0.5)[..., None],
                           v0[..., None] * d / np.maximum(dist, 1e-9)[..., None], 0.0)
        force = (desired - vel) / cfg.agent_relaxation_s
        # others: every other agent, the robot and the follower (all with radius r)
        others = np.concatenate([p, robot[:, k, None, :2], human[:, k, None, :2]], axis=1)
        diff = p[:, :, None, :] - others[:, None, :, :]                 # (B, A, A + 2, 2)
        dd = np.hypot(diff[..., 0], diff[..., 1])
        self_pair = np.zeros(dd.shape, dtype=bool)
        self_pair[:, :, :A] = eye
        dd = np.where(self_pair, np.inf, dd)
        nij = diff / np.maximum(dd, 1e-9)[..., None]
        sp = np.hypot(vel[..., 0], vel[..., 1])
        ex = np.where(sp > 1e-6, vel[..., 0] / np.maximum(sp, 1e-9), np.cos(heading))
        ey = np.where(sp > 1e-6, vel[..., 1] / np.maximum(sp, 1e-9), np.sin(heading))
        cos_phi = -(nij[..., 0] * ex[..., None] + nij[..., 1] * ey[..., None])
        lam = cfg.agent_anisotropy
        mag = (cfg.agent_repulsion_mps2 * np.exp((2 * r - dd) / cfg.agent_repulsion_range_m)
               * (lam + (1 - lam) * (1 + cos_phi) / 2))
        force = force + (mag[..., None] * nij).sum(axis=2)
        clr = fld.clearance_at(p[..., 0], p[..., 1], outside=np.inf)
        wx, wy = fld.normal_at(p[..., 0], p[..., 1])
        wmag = cfg.wall_repulsion_mps2 * np.exp(np.minimum(
            (r - clr) / cfg.wall_repulsion_range_m, 50.0))
        force = force + np.stack([wmag * wx, wmag * wy], axis=-1)
        vel = vel + force * dt
        sp = np.hypot(vel[..., 0], vel[..., 1])
        cap = np.minimum(1.0, cfg.agent_max_speed_factor * np.maximum(v0, 0.3)
                         / np.maximum(sp, 1e-9))
        vel = vel * cap[..., None]
        nx, ny, moved = _move(fld, p[..., 0], p[..., 1], vel[..., 0] * dt, vel[..., 1] * dt,
                              r / 2)
        vel = np.where(moved[..., None], vel, 0.0)
        p = np.where(present[..., None], np.stack([nx, ny], axis=-1), far)
        sp = np.hypot(vel[..., 0], vel[..., 1])
        heading = np.where(sp > 0.05, np.arctan2(vel[..., 1], vel[..., 0]), heading)
        out[:, k + 1, :, :2], out[:, k + 1, :, 2] = p, heading
    out[~np.broadcast_to(present[:, None, :], (B, n, A))] = np.nan
    return out


def simulate_follower(t, robot_xytheta, human0, random_state: RandomState = None,
                      params: FollowerStyle | None = None,
                      occupancy_map: OccupancyMap | None = None) -> np.ndarray:
    """Simulate the human follower behind a given robot trajectory.

    Used by counterfactual behaviour synthesis to re-simulate the follower for a changed
    robot path (only meaningful for simulated bundles, whose follower model this is).

    Parameters
    ----------
    t : array_like of shape (n,), seconds
        Strictly increasing frame times.
    robot_xytheta : array_like of shape (n, 3)
        Robot pose per frame: x, y (metres), theta (radians CCW from +x).
    human0 : array_like of shape (3,)
        Follower pose at ``t[0]``.
    random_state : int, Generator or None
        Velocity noise.
    params : FollowerStyle, optional
        The participant's following style (defaults to ``FollowerStyle()``).
    occupancy_map : OccupancyMap, optional
        When given, the follower does not walk into occupied cells.

    Returns
    -------
    ndarray of shape (n, 3)
        Follower x, y (metres), theta (radians) per frame.

    Notes
    -----
    Integration runs with steps of at most 0.1 s (each frame interval is split evenly,
    robot poses interpolated linearly), so the same style gives the same follower whether
    the robot path comes at 5 Hz or at the simulator's internal 10 Hz.
    """
    t = np.asarray(t, dtype=float)
    robot = np.asarray(robot_xytheta, dtype=float)
    human0 = np.asarray(human0, dtype=float)
    if t.ndim != 1 or t.size < 2 or robot.shape != (t.size, 3) or human0.shape != (3,):
        raise ConfigError(f"simulate_follower needs t of shape (n,), n >= 2, robot_xytheta of "
                          f"shape (n, 3) and human0 of shape (3,); got {t.shape}, "
                          f"{robot.shape} and {human0.shape}.")
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0) and np.all(np.isfinite(robot))
            and np.all(np.isfinite(human0))):
        raise ConfigError("simulate_follower needs finite values and strictly increasing t.")
    rng = check_random_state(random_state)
    style = params or FollowerStyle()
    # Refine to steps <= 0.1 s; 1e-9 keeps an exact 0.1 s interval from splitting in two.
    splits = np.maximum(np.ceil(np.diff(t) / 0.1 - 1e-9).astype(int), 1)
    fine_t = np.concatenate([t[k] + (t[k + 1] - t[k]) * np.arange(m) / m
                             for k, m in enumerate(splits)] + [t[-1:]])
    idx = np.concatenate([[0], np.cumsum(splits)])
    theta = np.unwrap(robot[:, 2])
    fine = np.stack([np.interp(fine_t, t, robot[:, 0]), np.interp(fine_t, t, robot[:, 1]),
                     np.interp(fine_t, t, theta)], axis=1)
    noise = rng.standard_normal((fine_t.size - 1, 2))
    fld = _field(occupancy_map) if occupancy_map is not None else None
    out = _integrate_follower(fine_t, fine[None], human0[None], noise[None],
                              _style_arrays([style]), fld)
    return out[0, idx]


def _style_arrays(styles: Sequence[FollowerStyle]) -> dict[str, np.ndarray]:
    return {f.name: np.array([getattr(s, f.name) for s in styles], dtype=float)
            for f in fields(FollowerStyle)}


# =========================================================================================
# The hidden rater
# =========================================================================================

CUES = ("progress", "alignment", "spin", "stop", "pedestrians", "walls", "gap")


@dataclass(frozen=True)
class CueWeights:
    """Linear weights of one latent perception on the :class:`PerceptionCues`.

    ``latent = intercept + bias + sensitivity * sum(weight_c * cue_c)`` (bias only for
    competence and intention). Positive weights raise the perception.
    """

    intercept: float
    progress: float
    alignment: float
    spin: float
    stop: float
    pedestrians: float
    walls: float
    gap: float

    def score(self, cues: Mapping[str, np.ndarray]) -> np.ndarray:
        """``sum(weight_c * cue_c)`` (without the intercept), elementwise."""
        return sum(getattr(self, c) * np.asarray(cues[c], dtype=float) for c in CUES)


@dataclass(frozen=True)
class PerceptionCues:
    """What the hidden rater perceives in one 8-s window (all dimensionless).

    Attributes
    ----------
    progress : float in [-1, 1]
        Goal-distance reduction over the window divided by what was achievable
        (``min(reference_speed * T, d_0 - arrival_radius)``, at least 0.5 m).
    alignment : float in [-1, 1]
        Mean cosine of the misalignment to the goal over frames not yet at the goal.
    spin : float in [0, 2]
        Rotation beyond what aligning needed: ``(sum |dtheta| - theta_0 - slack) / 2 pi``.
    stop : float in [0, 1]
        Share of frame intervals standing still (not rotating) while not at the goal.
    pedestrians : float in [0, 1]
        Closest approach of a pedestrian inside personal space (0 none, 1 contact).
    walls : float in [0, 1]
        Closest approach of an obstacle inside the comfort clearance (0 without a map).
    gap : float in [0, 1]
        Mean follower-robot distance beyond the comfortable gap.
    """

    progress: float
    alignment: float
    spin: float
    stop: float
    pedestrians: float
    walls: float
    gap: float


@dataclass(frozen=True)
class ParticipantEffects:
    """One simulated rater's random effects.

    Attributes
    ----------
    participant_id : str
    bias : float
        Added to latent competence and intention (harsh < 0 < lenient), latent units.
    sensitivity : float
        Multiplies the cue-driven part of every latent (how strongly behaviour matters).
    """

    participant_id: str
    bias: float = 0.0
    sensitivity: float = 1.0


@dataclass(frozen=True)
class Latent:
    """Expected latent perceptions (before noise), latent units; Likert cuts at
    :attr:`HiddenRater.thresholds`."""

    competence: float
    intention: float
    surprise: float


@dataclass(frozen=True)
class Rating:
    """Likert ratings 1-5 of one window by one rater."""

    competence: int
    intention: int
    surprise: int


def _default_competence() -> CueWeights:
    return CueWeights(intercept=-0.45, progress=1.8, alignment=1.0, spin=-1.2, stop=-1.0,
                      pedestrians=-0.7, walls=-0.6, gap=-0.8)


def _default_intention() -> CueWeights:
    return CueWeights(intercept=-0.6, progress=1.2, alignment=1.5, spin=-1.5, stop=-0.7,
                      pedestrians=-0.4, walls=-0.3, gap=-0.5)


def _default_surprise() -> CueWeights:
    return CueWeights(intercept=-0.6, progress=-0.3, alignment=-0.6, spin=1.5, stop=0.8,
                      pedestrians=0.8, walls=0.4, gap=0.0)


@dataclass(frozen=True)
class HiddenRater:
    """The simulated people who rate the robot (docs/simulator.md): documented, seeded, hidden.

    For a window with cues ``c`` (:class:`PerceptionCues`) and a participant with random
    effects ``(b, s)``::

        z_comp = w_comp.intercept + b + s * w_comp . c + sigma * (sqrt(rho) e0 + sqrt(1-rho) e1)
        z_int  = w_int.intercept  + b + s * w_int . c  + sigma * (sqrt(rho) e0 + sqrt(1-rho) e2)
        z_surp = w_surp.intercept     + s * w_surp . c + sigma * e3
        rating = 1 + #{k : z > thresholds[k]}            (e0..e3 standard normal)

    and ``high = rating >= 4``. Participants draw ``b ~ N(0, bias_sd)`` and
    ``log s ~ N(0, sensitivity_log_sd)``.

    Attributes
    ----------
    competence, intention, surprise : CueWeights
    thresholds : tuple of 4 floats
        Increasing Likert cut points on the latent scale.
    noise_sd : float
        sigma, latent units.
    noise_correlation : float in [0, 1]
        rho: share of noise common to competence and intention.
    bias_sd, sensitivity_log_sd : float
        Spread of the participant random effects.
    reference_speed_mps : float
        Speed defining full progress (the robot's limit, 0.5 m/s).
    arrival_radius_m : float
        Within this of the goal the robot counts as arrived (no alignment or stop cue).
    stop_speed_mps, stop_omega_rps : float
        Below both, a frame interval counts as standing still.
    spin_slack_rad : float
        Rotation beyond the initial misalignment that is still not "spinning".
    personal_space_m, contact_distance_m : float
        Pedestrian cue: 0 at personal space, 1 at contact distance.
    wall_comfort_m, wall_contact_m : float
        Wall cue: 0 at comfort clearance, 1 at contact clearance (the robot radius).
    gap_comfort_m, gap_scale_m : float
        Gap cue = clip((mean follower distance - comfort) / scale, 0, 1).
    """

    competence: CueWeights = field(default_factory=_default_competence)
    intention: CueWeights = field(default_factory=_default_intention)
    surprise: CueWeights = field(default_factory=_default_surprise)
    thresholds: tuple[float, float, float, float] = (-1.5, -0.5, 0.5, 1.5)
    noise_sd: float = 0.6
    noise_correlation: float = 0.3
    bias_sd: float = 0.4
    sensitivity_log_sd: float = 0.25
    reference_speed_mps: float = 0.5
    arrival_radius_m: float = 0.5
    stop_speed_mps: float = 0.05
    stop_omega_rps: float = 0.2
    spin_slack_rad: float = math.pi / 4
    personal_space_m: float = 1.2
    contact_distance_m: float = 0.5
    wall_comfort_m: float = 0.9
    wall_contact_m: float = 0.3
    gap_comfort_m: float = 1.8
    gap_scale_m: float = 1.0

    def __post_init__(self) -> None:
        for name in ("competence", "intention", "surprise"):
            v = getattr(self, name)
            if isinstance(v, Mapping):
                object.__setattr__(self, name, _cue_weights_from(v, name))
        th = tuple(float(x) for x in self.thresholds)
        _check(len(th) == 4 and all(a < b for a, b in zip(th, th[1:])),
               f"thresholds must be 4 increasing cut points; got {self.thresholds!r}.")
        object.__setattr__(self, "thresholds", th)
        _check(self.noise_sd >= 0 and self.bias_sd >= 0 and self.sensitivity_log_sd >= 0,
               "noise_sd, bias_sd and sensitivity_log_sd must be >= 0.")
        _check(0.0 <= self.noise_correlation <= 1.0,
               f"noise_correlation must be in [0, 1]; got {self.noise_correlation!r}.")
        _check(self.personal_space_m > self.contact_distance_m
               and self.wall_comfort_m > self.wall_contact_m and self.gap_scale_m > 0
               and self.reference_speed_mps > 0,
               "personal_space_m > contact_distance_m, wall_comfort_m > wall_contact_m, "
               "gap_scale_m > 0 and reference_speed_mps > 0 are required.")

    # -- construction --------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain YAML/JSON-safe dict; :meth:`from_dict` inverts it."""
        d = asdict(self)
        d["thresholds"] = list(self.thresholds)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "HiddenRater":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        _check(not unknown, f"unknown hidden-rater keys {unknown}; expected a subset of "
                            f"{sorted(known)}.")
        return cls(**dict(d))

    @classmethod
    def from_bundle(cls, bundle: "Bundle") -> "HiddenRater":
        """The hidden rater that rated a simulated bundle.

        Raises
        ------
        ConfigError
            When the bundle was not made by :func:`simulate_bundle` (its
            ``dataset.yaml`` has no ``provenance.simulator.rater``).
        """
        return cls.from_dict(_simulator_provenance(bundle)["rater"])

    def draw_participants(self, n: int, random_state: RandomState = None,
                          prefix: str = "R") -> list[ParticipantEffects]:
        """Draw ``n`` new raters (ids ``R01``, ``R02``, ...).

        Parameters
        ----------
        n : int >= 0
        random_state : int, Generator or None
        prefix : str
            Id prefix; ids are zero-padded to the width of ``n``.
        """
        _check(isinstance(n, (int, np.integer)) and n >= 0,
               f"n must be a non-negative integer; got {n!r}.")
        rng = check_random_state(random_state)
        z = rng.standard_normal((int(n), 2))
        width = max(2, len(str(n)))
        return [ParticipantEffects(f"{prefix}{i + 1:0{width}d}",
                                   bias=float(self.bias_sd * z[i, 0]),
                                   sensitivity=float(math.exp(self.sensitivity_log_sd * z[i, 1])))
                for i in range(int(n))]

    # -- perception ----------------------------------------------------------------------
    def cues(self, frames: pd.DataFrame,
             occupancy_map: OccupancyMap | None = None) -> PerceptionCues:
        """The perception cues of one sample's frames (bundle frame format).

        Parameters
        ----------
        frames : DataFrame
            One sample: ``t``, ``robot_x/y/theta``, ``goal_x/y``, ``human_x/y`` and
            optionally ``agent_<k>_x/y``; rows in time order (sorted here by ``t``).
        occupancy_map : OccupancyMap, optional
            For the wall cue; without it the cue is 0.
        """
        arrays = _frame_arrays(frames)
        clearance = None
        if occupancy_map is not None:
            clearance = _field(occupancy_map).clearance_at(arrays["robot"][..., 0],
                                                           arrays["robot"][..., 1],
                                                           outside=np.inf)
        c = self._cues_batch(arrays["t"], arrays["robot"], arrays["goal"], arrays["human"],
                             arrays["agents"], clearance)
        return PerceptionCues(**{k: float(v[0]) for k, v in c.items()})

    def _cues_batch(self, t, robot, goal, human, agents, clearance) -> dict[str, np.ndarray]:
        """Cues for B windows: t (n,), robot (B, n, 3), goal (B, 2), human (B, n, 2),
        agents (B, n, A, 2) with NaN for absent, clearance (B, n) or None."""
        rx, ry, rth = robot[..., 0], robot[..., 1], robot[..., 2]
        gx, gy = goal[:, 0:1], goal[:, 1:2]
        d = np.hypot(gx - rx, gy - ry)
        mis = misalignment(rx, ry, rth, gx, gy)  # the CBN's theta_t, same definition
        T = float(t[-1] - t[0])
        achievable = np.clip(d[:, 0] - self.arrival_radius_m, 0.5,
                             max(self.reference_speed_mps * T, 0.5))
        progress = np.clip((d[:, 0] - d[:, -1]) / achievable, -1.0, 1.0)
        active = d > self.arrival_radius_m
        n_active = active.sum(axis=1)
        alignment = np.where(n_active > 0,
                             (np.cos(mis) * active).sum(axis=1) / np.maximum(n_active, 1), 1.0)
        dth = np.abs(np.diff(np.unwrap(rth, axis=1), axis=1))
        spin = np.clip((dth.sum(axis=1) - mis[:, 0] - self.spin_slack_rad) / (2 * np.pi),
                       0.0, 2.0)
        dt = np.diff(t)
        speed = np.hypot(np.diff(rx, axis=1), np.diff(ry, axis=1)) / dt
        still = ((speed < self.stop_speed_mps) & (dth / dt < self.stop_omega_rps)
                 & active[:, :-1])
        stop = still.mean(axis=1)
        if agents.shape[2]:
            da = np.hypot(agents[..., 0] - rx[..., None], agents[..., 1] - ry[..., None])
            dmin = np.where(np.isnan(da), np.inf, da).min(axis=(1, 2))
        else:
            dmin = np.full(rx.shape[0], np.inf)
        peds = np.clip((self.personal_space_m - dmin)
                       / (self.personal_space_m - self.contact_distance_m), 0.0, 1.0)
        if clearance is None:
            walls = np.zeros(rx.shape[0])
        else:
            walls = np.clip((self.wall_comfort_m - clearance.min(axis=1))
                            / (self.wall_comfort_m - self.wall_contact_m), 0.0, 1.0)
        h = np.hypot(human[..., 0] - rx, human[..., 1] - ry)
        gap = np.clip((h.mean(axis=1) - self.gap_comfort_m) / self.gap_scale_m, 0.0, 1.0)
        return dict(progress=progress, alignment=alignment, spin=spin, stop=stop,
                    pedestrians=peds, walls=walls, gap=gap)

    def _latent_from_cues(self, cues: Mapping[str, np.ndarray], bias, sensitivity):
        return (self.competence.intercept + bias + sensitivity * self.competence.score(cues),
                self.intention.intercept + bias + sensitivity * self.intention.score(cues),
                self.surprise.intercept + sensitivity * self.surprise.score(cues))

    def _ratings_from_latent(self, zc, zi, zs, e: np.ndarray) -> np.ndarray:
        """e: (..., 4) standard normals -> ratings (..., 3) ints in 1..5."""
        rho, sd = self.noise_correlation, self.noise_sd
        common = math.sqrt(rho) * e[..., 0]
        own = math.sqrt(1.0 - rho)
        z = np.stack([zc + sd * (common + own * e[..., 1]),
                      zi + sd * (common + own * e[..., 2]),
                      zs + sd * e[..., 3]], axis=-1)
        return 1 + (z[..., None] > np.asarray(self.thresholds)).sum(axis=-1)

    def latent(self, frames: pd.DataFrame, participant: ParticipantEffects | None = None,
               occupancy_map: OccupancyMap | None = None) -> Latent:
        """Expected latent perceptions (no noise) of one sample.

        ``participant=None`` is the population-average rater (bias 0, sensitivity 1).
        """
        c = asdict(self.cues(frames, occupancy_map))
        p = participant or ParticipantEffects("average")
        zc, zi, zs = self._latent_from_cues(c, p.bias, p.sensitivity)
        return Latent(float(zc), float(zi), float(zs))

    def rate(self, frames: pd.DataFrame, participant: ParticipantEffects,
             random_state: RandomState = None,
             occupancy_map: OccupancyMap | None = None) -> Rating:
        """Rate one sample's frames (any trajectory in the bundle frame format).

        Parameters
        ----------
        frames : DataFrame
            One sample (see :meth:`cues`).
        participant : ParticipantEffects
        random_state : int, Generator or None
            The rating noise (4 standard normals drawn per call).
        occupancy_map : OccupancyMap, optional
            The sample's map, for the wall cue (the simulator always uses it).

        Returns
        -------
        Rating
            Integers in 1..5.
        """
        rng = check_random_state(random_state)
        lat = self.latent(frames, participant, occupancy_map)
        r = self._ratings_from_latent(lat.competence, lat.intention, lat.surprise,
                                      rng.standard_normal(4))
        return Rating(int(r[0]), int(r[1]), int(r[2]))


def _cue_weights_from(v: Mapping[str, Any], name: str) -> CueWeights:
    known = {f.name for f in fields(CueWeights)}
    _check(set(v) == known, f"hidden-rater '{name}' weights need exactly the keys "
                            f"{sorted(known)}; got {sorted(v)}.")
    return CueWeights(**{k: float(x) for k, x in v.items()})


def _frame_arrays(frames: pd.DataFrame) -> dict[str, np.ndarray]:
    """One sample's frames -> the batched arrays the rater uses (B = 1)."""
    need = ("t", "robot_x", "robot_y", "robot_theta", "goal_x", "goal_y", "human_x", "human_y")
    missing = [c for c in need if c not in frames.columns]
    _check(not missing, f"frames lack the columns {missing}; expected the bundle frame "
                        f"format (see docs/bundle-format.md).")
    _check(len(frames) >= 2, f"frames need at least 2 rows; got {len(frames)}.")
    if "sample_id" in frames.columns:
        _check(frames["sample_id"].nunique() <= 1,
               "frames must hold a single sample; got several sample_id values.")
    f = frames.sort_values("t", kind="stable")
    col = lambda c: f[c].to_numpy(dtype=float)  # noqa: E731
    ids = [m[1] for c in f.columns if (m := re.fullmatch(r"agent_(.+)_x", str(c)))
           and f"agent_{m[1]}_y" in f.columns]
    agents = np.stack([np.stack([col(f"agent_{k}_x"), col(f"agent_{k}_y")], axis=-1)
                       for k in ids], axis=1) if ids else np.zeros((len(f), 0, 2))
    return dict(t=col("t"),
                robot=np.stack([col("robot_x"), col("robot_y"), col("robot_theta")], -1)[None],
                goal=np.array([[col("goal_x")[0], col("goal_y")[0]]]),
                human=np.stack([col("human_x"), col("human_y")], -1)[None],
                agents=agents[None])


# =========================================================================================
# The bundle
# =========================================================================================

@dataclass(frozen=True)
class SimulatedParticipant:
    """A bundle participant as the simulator made them: follower and rater in one person
    (in SEAN TOGETHER the follower rates the robot)."""

    participant_id: str
    effects: ParticipantEffects
    follower: FollowerStyle


def _ids(n_participants: int, samples_per_participant: int):
    wp = max(2, len(str(n_participants)))
    ws = max(2, len(str(samples_per_participant)))
    pids = [f"P{i + 1:0{wp}d}" for i in range(n_participants)]
    sids = [[f"{pids[i]}_S{j + 1:0{ws}d}" for j in range(samples_per_participant)]
            for i in range(n_participants)]
    return pids, sids


def _participant(seed: int, i: int, pid: str, rater: HiddenRater,
                 cfg: SimulatorConfig) -> SimulatedParticipant:
    effects = rater.draw_participants(1, _stream(seed, _KEY_PARTICIPANT, i, 0))[0]
    return SimulatedParticipant(pid, replace(effects, participant_id=pid),
                                _draw_follower_style(_stream(seed, _KEY_PARTICIPANT, i, 1),
                                                     cfg))


def _scenes(seed: int, cfg: SimulatorConfig) -> dict[str, OccupancyMap]:
    return {f"warehouse_{chr(ord('a') + s)}": generate_warehouse(
        _stream(seed, _KEY_SCENE, s), cfg) for s in range(cfg.n_scenes)}


def simulate_bundle(n_participants: int = 60, samples_per_participant: int = 50,
                    random_state: RandomState = 0, config: SimulatorConfig | None = None,
                    rater: HiddenRater | None = None, progress: bool = False) -> "Bundle":
    """Simulate a Robot-Following dataset bundle rated by the hidden rater.

    Parameters
    ----------
    n_participants : int >= 1
        Simulated people; each follows the robot and rates every window they follow.
    samples_per_participant : int >= 1
        Rated 8-s windows per participant.
    random_state : int, Generator or None
        An int is the seed recorded in the provenance; a Generator or None first draws
        one. Same seed and config -> identical episodes (and bundle bytes).
    config : SimulatorConfig, optional
    rater : HiddenRater, optional
        Defaults to ``HiddenRater()``.
    progress : bool
        Show a tqdm progress bar on stderr.

    Returns
    -------
    Bundle
        ``episodes`` with the bundle columns (docs/bundle-format.md) (41 frames per sample at 5 Hz, world frame,
        metres, radians), ``maps`` keyed by ``scene_id``, and
        ``meta.provenance["simulator"]`` holding seed, sizes, config, rater parameters and
        library version (everything needed to regenerate the bundle and to rebuild the
        :class:`HiddenRater`).
    """
    from . import __version__

    cfg = config or SimulatorConfig()
    rater = rater or HiddenRater()
    for name, v in (("n_participants", n_participants),
                    ("samples_per_participant", samples_per_participant)):
        _check(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1,
               f"{name} must be an integer >= 1; got {v!r}.")
    if isinstance(random_state, (int, np.integer)) and not isinstance(random_state, bool):
        _check(random_state >= 0, f"the seed must be a non-negative integer; got "
                                  f"{random_state}.")
        seed = int(random_state)
    else:
        seed = derive_seed(check_random_state(random_state))
    n_p, n_s = int(n_participants), int(samples_per_participant)

    maps = _scenes(seed, cfg)
    scene_ids = list(maps)
    flds = [_field(maps[s]) for s in scene_ids]
    pids, sids = _ids(n_p, n_s)
    people = [_participant(seed, i, pids[i], rater, cfg) for i in range(n_p)]

    bar = _progress_bar(n_p * n_s + len(scene_ids), progress)
    specs, owner = [], []
    for i in range(n_p):
        for j in range(n_s):
            specs.append(_draw_episode(_stream(seed, _KEY_EPISODE, i, j), flds, cfg,
                                       people[i].follower))
            owner.append(i)
        bar.update(n_s)
    owner_arr = np.asarray(owner)
    scene_of = np.array([s["scene"] for s in specs], dtype=int)

    n_frames, sub = cfg.n_frames, cfg.substeps
    t_fine = np.arange((n_frames - 1) * sub + 1) / (cfg.frame_rate_hz * sub)
    B = len(specs)
    robot = np.empty((B, n_frames, 3))
    human = np.empty((B, n_frames, 3))
    agents = np.empty((B, n_frames, N_AGENT_SLOTS, 3))
    for s_idx, fld in enumerate(flds):
        members = np.flatnonzero(scene_of == s_idx)
        if members.size == 0:
            bar.update(1)
            continue
        st = _stack([specs[m] for m in members])
        r_fine = _integrate_robot(st, fld, cfg)
        styles = _style_arrays([people[owner_arr[m]].follower for m in members])
        h0 = np.stack([st["hx"], st["hy"], st["hth"]], axis=1)
        h_fine = _integrate_follower(t_fine, r_fine, h0, st["follower_noise"], styles, fld)
        a_fine = _integrate_agents(st, r_fine, h_fine, fld, cfg)
        robot[members], human[members] = r_fine[:, ::sub], h_fine[:, ::sub]
        agents[members] = a_fine[:, ::sub]
        bar.update(1)
    bar.close()

    # What the bundle stores (wrapped headings, NaN for unobserved pedestrians, rounded)
    robot[..., 2], human[..., 2], agents[..., 2] = (_wrap(robot[..., 2]), _wrap(human[..., 2]),
                                                    _wrap(agents[..., 2]))
    far = (np.hypot(agents[..., 0] - robot[..., 0, None], agents[..., 1] - robot[..., 1, None])
           > cfg.agent_observation_radius_m)
    agents[far] = np.nan
    robot, human, agents = (np.round(a, _POSE_DECIMALS) for a in (robot, human, agents))
    goal = np.round(np.stack([[s["gx"], s["gy"]] for s in specs]), _POSE_DECIMALS)

    # Ratings: cues from exactly the stored frames, noise from each sample's rating stream.
    t = cfg.frame_times
    clearance = np.empty((B, n_frames))
    for s_idx, fld in enumerate(flds):
        m = scene_of == s_idx
        clearance[m] = fld.clearance_at(robot[m, :, 0], robot[m, :, 1], outside=np.inf)
    cues = rater._cues_batch(t, robot, goal, human[..., :2], agents[..., :2], clearance)
    bias = np.array([people[i].effects.bias for i in owner])
    sens = np.array([people[i].effects.sensitivity for i in owner])
    zc, zi, zs = rater._latent_from_cues(cues, bias, sens)
    noise = np.stack([_stream(seed, _KEY_RATING, i, j).standard_normal(4)
                      for i in range(n_p) for j in range(n_s)])
    ratings = rater._ratings_from_latent(zc, zi, zs, noise).astype(float)

    episodes = _episodes_frame(t, robot, goal, human, agents, ratings,
                               [pids[i] for i in owner], [x for row in sids for x in row],
                               [scene_ids[k] for k in scene_of])
    counts = np.bincount([s["behaviour"] for s in specs], minlength=len(BEHAVIOURS))
    provenance = {"simulator": {
        "generator": "causalnav.simulate.simulate_bundle",
        "library_version": __version__,
        "seed": seed,
        "n_participants": n_p,
        "samples_per_participant": n_s,
        "scenes": scene_ids,
        "behaviour_counts": {b: int(c) for b, c in zip(BEHAVIOURS, counts)},
        "config": cfg.to_dict(),
        "rater": rater.to_dict(),
    }}
    return _make_bundle(episodes, maps, provenance, cfg, seed)


def _episodes_frame(t, robot, goal, human, agents, ratings, pid_per_sample, sid_per_sample,
                    scene_per_sample) -> pd.DataFrame:
    B, n = robot.shape[:2]
    rep = lambda v: np.repeat(np.asarray(v), n)  # noqa: E731
    cols: dict[str, Any] = {
        "participant_id": rep(pid_per_sample).astype(object),
        "sample_id": rep(sid_per_sample).astype(object),
        "t": np.tile(t, B),
        "robot_x": robot[..., 0].ravel(), "robot_y": robot[..., 1].ravel(),
        "robot_theta": robot[..., 2].ravel(),
        "goal_x": rep(goal[:, 0]), "goal_y": rep(goal[:, 1]),
        "human_x": human[..., 0].ravel(), "human_y": human[..., 1].ravel(),
        "human_theta": human[..., 2].ravel(),
        "competence": rep(ratings[:, 0]), "intention": rep(ratings[:, 1]),
        "surprise": rep(ratings[:, 2]),
    }
    for k in range(agents.shape[2]):
        for j, ax in enumerate(("x", "y", "theta")):
            cols[f"agent_{k}_{ax}"] = agents[:, :, k, j].ravel()
    cols["scene_id"] = rep(scene_per_sample).astype(object)
    return pd.DataFrame(cols)


def _make_bundle(episodes: pd.DataFrame, maps: dict[str, OccupancyMap],
                 provenance: dict[str, Any], cfg: SimulatorConfig, seed: int) -> "Bundle":
    from .bundle import BundleMeta, bundle_from_frames

    meta = BundleMeta(
        name="robot_following_sim",
        description=("SIMULATED Robot-Following episodes (causalnav simulator, seed "
                     f"{seed}); not real SEAN TOGETHER data. Ratings come from the "
                     "simulator's hidden rater model; see docs/simulator.md."),
        window_s=float(cfg.window_s), rating_scale=(1, 5), high_threshold=4,
        frame="world", units="metres/radians", provenance=provenance)
    # The same validation as a loaded file: a simulator bug cannot produce a bad bundle.
    return bundle_from_frames(meta, episodes, maps, source=f"simulate_bundle(seed={seed})")


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress_bar(total: int, enabled: bool):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc="simulating", unit="sample", leave=False)


# =========================================================================================
# Reading the simulator's truth back from a bundle
# =========================================================================================

def _simulator_provenance(bundle: "Bundle") -> Mapping[str, Any]:
    prov = getattr(bundle.meta, "provenance", None) or {}
    sim = prov.get("simulator") if isinstance(prov, Mapping) else None
    where = getattr(bundle, "source", "") or getattr(bundle.meta, "name", "the bundle")
    if not isinstance(sim, Mapping) or "rater" not in sim or "seed" not in sim:
        raise ConfigError(
            f"{where}: this bundle was not made by causalnav's simulator (its dataset.yaml "
            f"has no provenance.simulator with a seed and rater), so it has no hidden rater. "
            f"The simulated user study and follower re-simulation need a simulated bundle, "
            f"e.g. `python -m causalnav simulate --out DIR`.")
    return sim


def participants_from_bundle(bundle: "Bundle") -> dict[str, SimulatedParticipant]:
    """The simulated participants of a simulated bundle (random effects and follower style),
    reconstructed from its recorded seed.

    Raises
    ------
    ConfigError
        When the bundle was not made by :func:`simulate_bundle`.
    """
    sim = _simulator_provenance(bundle)
    rater = HiddenRater.from_dict(sim["rater"])
    cfg = SimulatorConfig.from_dict(sim["config"])
    n_p = int(sim["n_participants"])
    pids, _ = _ids(n_p, int(sim["samples_per_participant"]))
    return {pids[i]: _participant(int(sim["seed"]), i, pids[i], rater, cfg)
            for i in range(n_p)}


def sample_behaviours(bundle: "Bundle") -> pd.Series:
    """The scripted behaviour behind each sample of a simulated bundle (ground truth the
    CBN never sees), re-derived from the recorded seed.

    Returns
    -------
    Series of str, indexed by sample_id, one of :data:`BEHAVIOURS`
        Only samples present in ``bundle.episodes``, in their order.
    """
    sim = _simulator_provenance(bundle)
    cfg = SimulatorConfig.from_dict(sim["config"])
    seed, n_p = int(sim["seed"]), int(sim["n_participants"])
    n_s = int(sim["samples_per_participant"])
    _, sids = _ids(n_p, n_s)
    p = cfg.behaviour_probabilities
    # _draw_episode draws the behaviour first from the sample's own stream.
    labels = {sids[i][j]: BEHAVIOURS[int(_stream(seed, _KEY_EPISODE, i, j).choice(
        len(BEHAVIOURS), p=p))] for i in range(n_p) for j in range(n_s)}
    order = pd.unique(bundle.episodes["sample_id"].astype(str))
    return pd.Series([labels.get(s) for s in order], index=pd.Index(order, name="sample_id"),
                     name="behaviour")
