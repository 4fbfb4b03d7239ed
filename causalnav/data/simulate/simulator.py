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

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from ..._random import RandomState, check_random_state, derive_seed
from ..._validation import check_int
from ...geometry import wrap_angle as _wrap
from ..maps import OccupancyMap
from .config import (
    _KEY_EPISODE,
    _KEY_PARTICIPANT,
    _KEY_RATING,
    _KEY_SCENE,
    _POSE_DECIMALS,
    BEHAVIOURS,
    N_AGENT_SLOTS,
    FollowerStyle,
    SimulatorConfig,
    _draw_follower_style,
    _simulator_provenance,
    _stream,
)
from .dynamics import (
    _draw_episode,
    _integrate_agents,
    _integrate_follower,
    _integrate_robot,
    _stack,
    _style_arrays,
)
from .rater import HiddenRater, ParticipantEffects
from .warehouse import _field, generate_warehouse

if TYPE_CHECKING:  # pragma: no cover
    from ..format import Bundle


__all__ = [
    "SimulatedParticipant",
    "simulate_bundle",
    "sample_behaviours",
    "participants_from_bundle",
]

#: ``provenance.simulator.generator`` of a simulated bundle: the public path of
#: :func:`simulate_bundle` (``causalnav.data.simulate`` re-exports it).
GENERATOR = "causalnav.data.simulate.simulate_bundle"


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
    sids = [
        [f"{pids[i]}_S{j + 1:0{ws}d}" for j in range(samples_per_participant)]
        for i in range(n_participants)
    ]
    return pids, sids


def _participant(
    seed: int, i: int, pid: str, rater: HiddenRater, cfg: SimulatorConfig
) -> SimulatedParticipant:
    effects = rater.draw_participants(1, _stream(seed, _KEY_PARTICIPANT, i, 0))[0]
    return SimulatedParticipant(
        pid,
        replace(effects, participant_id=pid),
        _draw_follower_style(_stream(seed, _KEY_PARTICIPANT, i, 1), cfg),
    )


def _scenes(seed: int, cfg: SimulatorConfig) -> dict[str, OccupancyMap]:
    return {
        f"warehouse_{chr(ord('a') + s)}": generate_warehouse(_stream(seed, _KEY_SCENE, s), cfg)
        for s in range(cfg.n_scenes)
    }


def simulate_bundle(
    n_participants: int = 60,
    samples_per_participant: int = 50,
    random_state: RandomState = 0,
    config: SimulatorConfig | None = None,
    rater: HiddenRater | None = None,
    progress: bool = False,
) -> Bundle:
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
        ``episodes`` with the bundle columns (docs/bundle-format.md) (41 frames per sample
        at 5 Hz, world frame, metres, radians), ``maps`` keyed by ``scene_id``, and
        ``meta.provenance["simulator"]`` holding seed, sizes, config, rater parameters and
        library version (everything needed to regenerate the bundle and to rebuild the
        :class:`HiddenRater`).

    Examples
    --------
    >>> b = simulate_bundle(2, 3, random_state=1)
    >>> b.sample_ids[:4], len(b.episodes), b.meta.provenance["simulator"]["seed"]
    (['P01_S01', 'P01_S02', 'P01_S03', 'P02_S01'], 246, 1)
    """
    from ..._version import __version__

    cfg = config or SimulatorConfig()
    rater = rater or HiddenRater()
    n_p = check_int("n_participants", n_participants, low=1)
    n_s = check_int("samples_per_participant", samples_per_participant, low=1)
    if isinstance(random_state, (int, np.integer)) and not isinstance(random_state, bool):
        seed = check_int(
            "random_state", random_state, low=0, hint="the seed recorded in the provenance"
        )
    else:
        seed = derive_seed(check_random_state(random_state))

    _check_size(n_p, n_s, cfg, seed)
    maps = _scenes(seed, cfg)
    scene_ids = list(maps)
    flds = [_field(maps[s]) for s in scene_ids]
    pids, sids = _ids(n_p, n_s)
    people = [_participant(seed, i, pids[i], rater, cfg) for i in range(n_p)]

    bar = _progress_bar(n_p * n_s + len(scene_ids), progress)
    specs, owner = [], []
    for i in range(n_p):
        for j in range(n_s):
            specs.append(
                _draw_episode(_stream(seed, _KEY_EPISODE, i, j), flds, cfg, people[i].follower)
            )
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
    robot[..., 2], human[..., 2], agents[..., 2] = (
        _wrap(robot[..., 2]),
        _wrap(human[..., 2]),
        _wrap(agents[..., 2]),
    )
    far = (
        np.hypot(agents[..., 0] - robot[..., 0, None], agents[..., 1] - robot[..., 1, None])
        > cfg.agent_observation_radius_m
    )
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
    noise = np.stack(
        [
            _stream(seed, _KEY_RATING, i, j).standard_normal(4)
            for i in range(n_p)
            for j in range(n_s)
        ]
    )
    ratings = rater._ratings_from_latent(zc, zi, zs, noise).astype(float)

    episodes = _episodes_frame(
        t,
        robot,
        goal,
        human,
        agents,
        ratings,
        [pids[i] for i in owner],
        [x for row in sids for x in row],
        [scene_ids[k] for k in scene_of],
    )
    counts = np.bincount([s["behaviour"] for s in specs], minlength=len(BEHAVIOURS))
    provenance = {
        "simulator": {
            "generator": GENERATOR,
            "library_version": __version__,
            "seed": seed,
            "n_participants": n_p,
            "samples_per_participant": n_s,
            "scenes": scene_ids,
            "behaviour_counts": {b: int(c) for b, c in zip(BEHAVIOURS, counts)},
            "config": cfg.to_dict(),
            "rater": rater.to_dict(),
        }
    }
    return _make_bundle(episodes, maps, provenance, cfg, seed)


def _check_size(n_p: int, n_s: int, cfg: SimulatorConfig, seed: int) -> None:
    """Refuse, before simulating, a bundle the validation at the end would refuse for its
    size (the same message; docs/bundle-format.md, "Limits")."""
    from ...exceptions import BundleError
    from ..validation import size_problems

    n = cfg.n_frames
    empty = _episodes_frame(
        cfg.frame_times,
        np.empty((0, n, 3)),
        np.empty((0, 2)),
        np.empty((0, n, 3)),
        np.empty((0, n, N_AGENT_SLOTS, 3)),
        np.empty((0, 4)),
        [],
        [],
        [],
    )
    problems = size_problems(
        n_p * n_s * n,
        [str(c) for c in empty.columns],
        "episodes",
        n_samples=n_p * n_s,
        n_participants=n_p,
    )
    if problems:
        raise BundleError(problems, source=f"simulate_bundle(seed={seed})")


def _episodes_frame(
    t, robot, goal, human, agents, ratings, pid_per_sample, sid_per_sample, scene_per_sample
) -> pd.DataFrame:
    B, n = robot.shape[:2]
    rep = lambda v: np.repeat(np.asarray(v), n)  # noqa: E731
    cols: dict[str, Any] = {
        "participant_id": rep(pid_per_sample).astype(object),
        "sample_id": rep(sid_per_sample).astype(object),
        "t": np.tile(t, B),
        "robot_x": robot[..., 0].ravel(),
        "robot_y": robot[..., 1].ravel(),
        "robot_theta": robot[..., 2].ravel(),
        "goal_x": rep(goal[:, 0]),
        "goal_y": rep(goal[:, 1]),
        "human_x": human[..., 0].ravel(),
        "human_y": human[..., 1].ravel(),
        "human_theta": human[..., 2].ravel(),
        "competence": rep(ratings[:, 0]),
        "intention": rep(ratings[:, 1]),
        "surprise": rep(ratings[:, 2]),
    }
    for k in range(agents.shape[2]):
        for j, ax in enumerate(("x", "y", "theta")):
            cols[f"agent_{k}_{ax}"] = agents[:, :, k, j].ravel()
    cols["scene_id"] = rep(scene_per_sample).astype(object)
    return pd.DataFrame(cols)


def _make_bundle(
    episodes: pd.DataFrame,
    maps: dict[str, OccupancyMap],
    provenance: dict[str, Any],
    cfg: SimulatorConfig,
    seed: int,
) -> Bundle:
    from ..bundle import bundle_from_frames
    from ..format import BundleMeta

    meta = BundleMeta(
        name="robot_following_sim",
        description=(
            "SIMULATED Robot-Following episodes (causalnav simulator, seed "
            f"{seed}); not real SEAN TOGETHER data. Ratings come from the "
            "simulator's hidden rater model; see docs/simulator.md."
        ),
        window_s=float(cfg.window_s),
        rating_scale=(1, 5),
        high_threshold=4,
        frame="world",
        units="metres/radians",
        provenance=provenance,
    )
    # The same validation as a loaded file: a simulator bug cannot produce a bad bundle.
    return bundle_from_frames(meta, episodes, maps, source=f"simulate_bundle(seed={seed})")


def _progress_bar(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc="simulating", unit="sample", leave=False, disable=not enabled)


def participants_from_bundle(bundle: Bundle) -> dict[str, SimulatedParticipant]:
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
    return {pids[i]: _participant(int(sim["seed"]), i, pids[i], rater, cfg) for i in range(n_p)}


def sample_behaviours(bundle: Bundle) -> pd.Series:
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
    labels = {
        sids[i][j]: BEHAVIOURS[int(_stream(seed, _KEY_EPISODE, i, j).choice(len(BEHAVIOURS), p=p))]
        for i in range(n_p)
        for j in range(n_s)
    }
    order = pd.unique(bundle.episodes["sample_id"].astype(str))
    return pd.Series(
        [labels.get(s) for s in order], index=pd.Index(order, name="sample_id"), name="behaviour"
    )
