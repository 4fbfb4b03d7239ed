"""The hidden rater model: perception cues -> competence/intention ratings (simulated)."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import pandas as pd

from ..._random import RandomState, check_random_state
from ...geometry import misalignment
from ..maps import OccupancyMap
from .config import _check, _from_fields, _simulator_provenance
from .warehouse import _field

if TYPE_CHECKING:  # pragma: no cover
    from ..format import Bundle


__all__ = [
    "CueWeights",
    "HiddenRater",
    "ParticipantEffects",
    "PerceptionCues",
    "Latent",
    "Rating",
]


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
        # (sum() starts from the int 0, which the first array term absorbs)
        return cast(
            np.ndarray, sum(getattr(self, c) * np.asarray(cues[c], dtype=float) for c in CUES)
        )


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
    return CueWeights(
        intercept=-0.45,
        progress=1.8,
        alignment=1.0,
        spin=-1.2,
        stop=-1.0,
        pedestrians=-0.7,
        walls=-0.6,
        gap=-0.8,
    )


def _default_intention() -> CueWeights:
    return CueWeights(
        intercept=-0.6,
        progress=1.2,
        alignment=1.5,
        spin=-1.5,
        stop=-0.7,
        pedestrians=-0.4,
        walls=-0.3,
        gap=-0.5,
    )


def _default_surprise() -> CueWeights:
    return CueWeights(
        intercept=-0.6,
        progress=-0.3,
        alignment=-0.6,
        spin=1.5,
        stop=0.8,
        pedestrians=0.8,
        walls=0.4,
        gap=0.0,
    )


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
        _check(
            len(th) == 4 and all(a < b for a, b in zip(th, th[1:])),
            f"thresholds must be 4 increasing cut points; got {self.thresholds!r}.",
        )
        object.__setattr__(self, "thresholds", th)
        _check(
            self.noise_sd >= 0 and self.bias_sd >= 0 and self.sensitivity_log_sd >= 0,
            "noise_sd, bias_sd and sensitivity_log_sd must be >= 0.",
        )
        _check(
            0.0 <= self.noise_correlation <= 1.0,
            f"noise_correlation must be in [0, 1]; got {self.noise_correlation!r}.",
        )
        _check(
            self.personal_space_m > self.contact_distance_m
            and self.wall_comfort_m > self.wall_contact_m
            and self.gap_scale_m > 0
            and self.reference_speed_mps > 0,
            "personal_space_m > contact_distance_m, wall_comfort_m > wall_contact_m, "
            "gap_scale_m > 0 and reference_speed_mps > 0 are required.",
        )

    # -- construction --------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain YAML/JSON-safe dict; :meth:`from_dict` inverts it."""
        d = asdict(self)
        d["thresholds"] = list(self.thresholds)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> HiddenRater:
        return _from_fields(cls, d, "hidden-rater")

    @classmethod
    def from_bundle(cls, bundle: Bundle) -> HiddenRater:
        """The hidden rater that rated a simulated bundle.

        Raises
        ------
        ConfigError
            When the bundle was not made by :func:`simulate_bundle` (its
            ``dataset.yaml`` has no ``provenance.simulator.rater``).
        """
        return cls.from_dict(_simulator_provenance(bundle)["rater"])

    def draw_participants(
        self, n: int, random_state: RandomState = None, prefix: str = "R"
    ) -> list[ParticipantEffects]:
        """Draw ``n`` new raters (ids ``R01``, ``R02``, ...).

        Parameters
        ----------
        n : int >= 0
        random_state : int, Generator or None
        prefix : str
            Id prefix; ids are zero-padded to the width of ``n``.
        """
        _check(
            isinstance(n, (int, np.integer)) and n >= 0,
            f"n must be a non-negative integer; got {n!r}.",
        )
        rng = check_random_state(random_state)
        z = rng.standard_normal((int(n), 2))
        width = max(2, len(str(n)))
        return [
            ParticipantEffects(
                f"{prefix}{i + 1:0{width}d}",
                bias=float(self.bias_sd * z[i, 0]),
                sensitivity=float(math.exp(self.sensitivity_log_sd * z[i, 1])),
            )
            for i in range(int(n))
        ]

    # -- perception ----------------------------------------------------------------------
    def cues(
        self, frames: pd.DataFrame, occupancy_map: OccupancyMap | None = None
    ) -> PerceptionCues:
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
            clearance = _field(occupancy_map).clearance_at(
                arrays["robot"][..., 0], arrays["robot"][..., 1], outside=np.inf
            )
        c = self._cues_batch(
            arrays["t"],
            arrays["robot"],
            arrays["goal"],
            arrays["human"],
            arrays["agents"],
            clearance,
        )
        return PerceptionCues(**{k: float(v[0]) for k, v in c.items()})

    def _cues_batch(self, t, robot, goal, human, agents, clearance) -> dict[str, np.ndarray]:
        """Cues for B windows: t (n,), robot (B, n, 3), goal (B, 2), human (B, n, 2),
        agents (B, n, A, 2) with NaN for absent, clearance (B, n) or None."""
        rx, ry, rth = robot[..., 0], robot[..., 1], robot[..., 2]
        gx, gy = goal[:, 0:1], goal[:, 1:2]
        d = np.hypot(gx - rx, gy - ry)
        mis = misalignment(rx, ry, rth, gx, gy)  # the CBN's theta_t, same definition
        T = float(t[-1] - t[0])
        achievable = np.clip(
            d[:, 0] - self.arrival_radius_m, 0.5, max(self.reference_speed_mps * T, 0.5)
        )
        progress = np.clip((d[:, 0] - d[:, -1]) / achievable, -1.0, 1.0)
        active = d > self.arrival_radius_m
        n_active = active.sum(axis=1)
        alignment = np.where(
            n_active > 0, (np.cos(mis) * active).sum(axis=1) / np.maximum(n_active, 1), 1.0
        )
        dth = np.abs(np.diff(np.unwrap(rth, axis=1), axis=1))
        spin = np.clip((dth.sum(axis=1) - mis[:, 0] - self.spin_slack_rad) / (2 * np.pi), 0.0, 2.0)
        dt = np.diff(t)
        speed = np.hypot(np.diff(rx, axis=1), np.diff(ry, axis=1)) / dt
        still = (speed < self.stop_speed_mps) & (dth / dt < self.stop_omega_rps) & active[:, :-1]
        stop = still.mean(axis=1)
        if agents.shape[2]:
            da = np.hypot(agents[..., 0] - rx[..., None], agents[..., 1] - ry[..., None])
            dmin = np.where(np.isnan(da), np.inf, da).min(axis=(1, 2))
        else:
            dmin = np.full(rx.shape[0], np.inf)
        peds = np.clip(
            (self.personal_space_m - dmin) / (self.personal_space_m - self.contact_distance_m),
            0.0,
            1.0,
        )
        if clearance is None:
            walls = np.zeros(rx.shape[0])
        else:
            walls = np.clip(
                (self.wall_comfort_m - clearance.min(axis=1))
                / (self.wall_comfort_m - self.wall_contact_m),
                0.0,
                1.0,
            )
        h = np.hypot(human[..., 0] - rx, human[..., 1] - ry)
        gap = np.clip((h.mean(axis=1) - self.gap_comfort_m) / self.gap_scale_m, 0.0, 1.0)
        return dict(
            progress=progress,
            alignment=alignment,
            spin=spin,
            stop=stop,
            pedestrians=peds,
            walls=walls,
            gap=gap,
        )

    def _latent_from_cues(self, cues: Mapping[str, np.ndarray], bias, sensitivity):
        return (
            self.competence.intercept + bias + sensitivity * self.competence.score(cues),
            self.intention.intercept + bias + sensitivity * self.intention.score(cues),
            self.surprise.intercept + sensitivity * self.surprise.score(cues),
        )

    def _ratings_from_latent(self, zc, zi, zs, e: np.ndarray) -> np.ndarray:
        """e: (..., 4) standard normals -> ratings (..., 3) ints in 1..5."""
        rho, sd = self.noise_correlation, self.noise_sd
        common = math.sqrt(rho) * e[..., 0]
        own = math.sqrt(1.0 - rho)
        z = np.stack(
            [
                zc + sd * (common + own * e[..., 1]),
                zi + sd * (common + own * e[..., 2]),
                zs + sd * e[..., 3],
            ],
            axis=-1,
        )
        return 1 + (z[..., None] > np.asarray(self.thresholds)).sum(axis=-1)

    def latent(
        self,
        frames: pd.DataFrame,
        participant: ParticipantEffects | None = None,
        occupancy_map: OccupancyMap | None = None,
    ) -> Latent:
        """Expected latent perceptions (no noise) of one sample.

        ``participant=None`` is the population-average rater (bias 0, sensitivity 1).
        """
        c = asdict(self.cues(frames, occupancy_map))
        p = participant or ParticipantEffects("average")
        zc, zi, zs = self._latent_from_cues(c, p.bias, p.sensitivity)
        return Latent(float(zc), float(zi), float(zs))

    def rate(
        self,
        frames: pd.DataFrame,
        participant: ParticipantEffects,
        random_state: RandomState = None,
        occupancy_map: OccupancyMap | None = None,
    ) -> Rating:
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
        r = self._ratings_from_latent(
            lat.competence, lat.intention, lat.surprise, rng.standard_normal(4)
        )
        return Rating(int(r[0]), int(r[1]), int(r[2]))


def _cue_weights_from(v: Mapping[str, Any], name: str) -> CueWeights:
    known = {f.name for f in fields(CueWeights)}
    _check(
        set(v) == known,
        f"hidden-rater '{name}' weights need exactly the keys {sorted(known)}; got {sorted(v)}.",
    )
    return CueWeights(**{k: float(x) for k, x in v.items()})


def _frame_arrays(frames: pd.DataFrame) -> dict[str, np.ndarray]:
    """One sample's frames -> the batched arrays the rater uses (B = 1)."""
    need = ("t", "robot_x", "robot_y", "robot_theta", "goal_x", "goal_y", "human_x", "human_y")
    missing = [c for c in need if c not in frames.columns]
    _check(
        not missing,
        f"frames lack the columns {missing}; expected the bundle frame "
        f"format (see docs/bundle-format.md).",
    )
    _check(len(frames) >= 2, f"frames need at least 2 rows; got {len(frames)}.")
    if "sample_id" in frames.columns:
        _check(
            frames["sample_id"].nunique() <= 1,
            "frames must hold a single sample; got several sample_id values.",
        )
    f = frames.sort_values("t", kind="stable")
    col = lambda c: f[c].to_numpy(dtype=float)  # noqa: E731
    ids = [
        m[1]
        for c in f.columns
        if (m := re.fullmatch(r"agent_(.+)_x", str(c))) and f"agent_{m[1]}_y" in f.columns
    ]
    agents = (
        np.stack(
            [np.stack([col(f"agent_{k}_x"), col(f"agent_{k}_y")], axis=-1) for k in ids], axis=1
        )
        if ids
        else np.zeros((len(f), 0, 2))
    )
    return dict(
        t=col("t"),
        robot=np.stack([col("robot_x"), col("robot_y"), col("robot_theta")], -1)[None],
        goal=np.array([[col("goal_x")[0], col("goal_y")[0]]]),
        human=np.stack([col("human_x"), col("human_y")], -1)[None],
        agents=agents[None],
    )
