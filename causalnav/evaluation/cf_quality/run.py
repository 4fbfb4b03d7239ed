"""The report itself: every held-out sample predicted low, every method, judged the same way."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from ..._validation import Problems, check_choice, check_epsilon, check_int, check_min_support
from ...exceptions import ConfigError
from ...search.bfs import search
from ...search.feasibility import FeasibilityLimits
from ...search.realisable import BEHAVIOUR_VARIABLES, search_realisable
from ...search.synthesis import (
    behaviour_checks,
    behaviour_space,
    bundle_limits,
    check_rotation,
    synthesize,
)
from ...search.trajectory import search_space
from ...search.whatif import minimal_solutions
from ...vocabulary import OUTCOMES
from .anchors import _Dice, _Nearest, dice_available
from .measures import expected_rating, parent_log_likelihood, trajectory_proximity
from .outcomes import (
    _POS,
    _ROT,
    ANCHORS,
    CF_TARGETS,
    METHODS,
    CFQualityReport,
    MethodOutcome,
    _compare,
    _summarise,
)

if TYPE_CHECKING:  # pragma: no cover
    from ...data.format import Bundle


# --------------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------------


def _check(target, epsilon, min_support, rotation, anchors, dice_total_cfs) -> tuple:
    p = Problems("cannot build the counterfactual quality report")
    p.check(check_choice, "target", target, CF_TARGETS)
    p.check(check_epsilon, epsilon)
    p.check(check_min_support, min_support)
    p.check(check_rotation, rotation)
    anchors = tuple(anchors) if not isinstance(anchors, str) else (anchors,)
    for a in anchors:
        p.check(check_choice, "anchors", a, ANCHORS, hint="some of them, or none")
    p.check(check_int, "dice_total_cfs", dice_total_cfs, low=1)
    p.raise_if_any()
    return anchors


def counterfactual_quality(
    model,
    bundle: Bundle,
    *,
    target: str = "competence",
    epsilon: float = 0.9,
    min_support: int = 5,
    rotation: str = "scale",
    anchors: Iterable[str] = ANCHORS,
    dice_total_cfs: int = 4,
    random_state: int = 0,
    sample_ids: Iterable[str] | None = None,
    progress: bool | None = None,
    feasibility="all",
) -> CFQualityReport:
    """Judge both search modes and the anchors on every held-out sample predicted low.

    Parameters
    ----------
    model : CausalModel
        Fitted with a held-out set (``test_size > 0``).
    bundle : Bundle
        The bundle the model was trained on.
    target : {"competence", "intention", "both"}
        Samples predicted low on it (for ``"both"``: low on either outcome) are judged;
        success is ``P > epsilon`` for every target outcome.
    epsilon, min_support
        The search thresholds (paper: 0.9, 5).
    rotation : {"scale", "clip"}
        The synthesis' rotation rule, for every method.
    anchors : iterable of str
        Which of :data:`ANCHORS` to run. DiCE methods are reported as unavailable (not an
        error) when ``dice-ml`` is not installed.
    dice_total_cfs : int
        Counterfactuals DiCE is asked for per sample.
    random_state : int
        DiCE's seed (the only randomness; the rater is used through exact expectations).
    sample_ids : iterable of str, optional
        Restrict to these held-out predicted-low samples (default: all of them).
    progress : bool, optional
        A progress bar on stderr; None: only when stderr is a terminal.
    feasibility : {"all", "map", "none"} or FeasibilityLimits, default "all"
        The checks of :mod:`causalnav.search.feasibility`: the realisable search uses them
        (as :func:`causalnav.search.explain.explain_sample` does), and every method's
        trajectory is judged by the same checks, repaired where its path can be moved
        around walls and people (``MethodOutcome.feasible``, ``repaired``).

    Returns
    -------
    CFQualityReport

    Raises
    ------
    ConfigError
        Bad settings, a model without a held-out set, or held-out samples missing from
        the bundle.
    """
    t_start = time.perf_counter()
    anchors = _check(target, epsilon, min_support, rotation, anchors, dice_total_cfs)
    epsilon, min_support = float(epsilon), int(min_support)
    targets = OUTCOMES if target == "both" else (target,)
    test_ids, ids = _predicted_low(model, bundle, target, targets, sample_ids)
    limits = (
        feasibility
        if isinstance(feasibility, FeasibilityLimits)
        else bundle_limits(model, bundle, feasibility)
    )
    ctx = _Context.build(model, bundle, target, targets, epsilon, min_support, rotation, limits)
    methods = ["realisable", "paper", *[m for m in METHODS if m in anchors]]
    dice, dice_note = _dice_anchor(ctx, methods, dice_total_cfs, random_state)
    t0 = time.perf_counter()
    nearest = _Nearest(model, bundle, ctx.codes, targets) if "wit_nearest" in methods else None
    wit_index_s = time.perf_counter() - t0

    outcomes: dict[str, list[MethodOutcome]] = {m: [] for m in methods}
    from tqdm.auto import tqdm

    bar = tqdm(
        ids,
        desc="counterfactual quality",
        file=sys.stderr,
        leave=False,
        dynamic_ncols=True,
        disable=None if progress is None else not progress,
    )
    for sid in bar:
        for m, outcome in _judge_sample(ctx, sid, methods, dice, dice_note, nearest).items():
            outcomes[m].append(outcome)
    bar.close()

    summaries = {}
    for m in methods:
        available = not (m.startswith("dice_") and dice is None)
        summaries[m] = _summarise(
            m, outcomes[m], targets, ctx.simulated, available, "" if available else dice_note
        )
    comparisons: list = []
    for m in methods[1:]:
        if summaries[m].available:
            comparisons.extend(
                _compare(outcomes["realisable"], outcomes[m], m, targets, ctx.simulated)
            )
    config = {
        "target": target,
        "targets": list(targets),
        "epsilon": epsilon,
        "min_support": min_support,
        "rotation": rotation,
        "follower": "replay",
        "anchors": list(anchors),
        "dice_available": dice_available(),
        "dice_total_cfs": int(dice_total_cfs),
        "random_state": int(random_state),
        "model": getattr(model, "data_", {}).get("name")
        if isinstance(getattr(model, "data_", None), Mapping)
        else None,
        "bundle": bundle.meta.name,
        "simulated": ctx.simulated,
        "held_out": len(test_ids),
        "predicted_low": len(ids),
        "wit_index_seconds": wit_index_s,
        "feasibility": limits.to_dict(),
        "rater": (
            "the population-average hidden rater (bias 0, sensitivity 1); expected "
            "rating and P(rating >= 4) computed exactly over the rating noise, no "
            "random draws; 'rated high' = P(rating >= 4) > 0.5 in every target "
            "outcome"
        )
        if ctx.simulated
        else None,
    }
    return CFQualityReport(
        config=MappingProxyType(config),
        sample_ids=tuple(ids),
        methods=tuple(methods),
        outcomes=MappingProxyType({m: tuple(v) for m, v in outcomes.items()}),
        summaries=MappingProxyType(summaries),
        comparisons=tuple(comparisons),
        seconds=time.perf_counter() - t_start,
    )


# --------------------------------------------------------------------------------------------
# The steps
# --------------------------------------------------------------------------------------------


def _predicted_low(model, bundle, target, targets, sample_ids) -> tuple[tuple, list[str]]:
    """(the model's held-out ids, the held-out samples predicted low on ``targets``)."""
    test_ids = tuple(getattr(model, "test_ids_", ()))
    if not test_ids:
        raise ConfigError(
            "the model has no held-out samples (trained with test_size=0); the "
            "report judges held-out samples predicted low -- train with a "
            "held-out set (the default test_size=120)."
        )
    pred = model.predict(bundle)
    pred = pred[pred["sample_id"].isin(set(test_ids))]
    if not len(pred):
        raise ConfigError(
            f"none of the model's {len(test_ids)} held-out samples (e.g. "
            f"{test_ids[0]!r}) is in this bundle; pass the bundle the model was "
            "trained on."
        )
    low = (pred[[f"{t}_pred" for t in targets]] == 0).any(axis=1)
    ids = pred.loc[low, "sample_id"].astype(str).tolist()
    if sample_ids is not None:
        wanted = [str(s) for s in sample_ids]
        unknown = [s for s in wanted if s not in set(ids)]
        if unknown:
            raise ConfigError(
                f"{len(unknown)} sample id(s) are not held-out samples predicted "
                f"low on {target} (first: {unknown[0]!r}); {len(ids)} are, e.g. "
                f"{ids[:3]}."
            )
        ids = [s for s in ids if s in set(wanted)]
    return test_ids, ids


@dataclass(frozen=True, eq=False)
class _Context:
    """What judging any sample needs: the model, the search space and its tables, the
    rater, the thresholds, the feasibility limits."""

    model: Any
    bundle: Any
    target: str
    targets: tuple[str, ...]
    epsilon: float
    min_support: int
    rotation: str
    limits: FeasibilityLimits
    space: Any
    crit: np.ndarray
    loglik: np.ndarray
    codes: Any
    rater: Any

    @classmethod
    def build(cls, model, bundle, target, targets, epsilon, min_support, rotation, limits):
        space = search_space(model, target)
        crit = np.asarray(space.criterion(targets)).reshape(space.cardinality)
        rater = None
        if bundle.is_simulated:
            from ...data.simulate.rater import HiddenRater

            rater = HiddenRater.from_bundle(bundle)
        return cls(
            model=model,
            bundle=bundle,
            target=target,
            targets=targets,
            epsilon=epsilon,
            min_support=min_support,
            rotation=rotation,
            limits=limits,
            space=space,
            crit=crit,
            loglik=parent_log_likelihood(model, space.variables),
            codes=model.encode(bundle),
            rater=rater,
        )

    @property
    def simulated(self) -> bool:
        return self.rater is not None

    @property
    def checked(self) -> bool:
        return self.limits.checks != "none"

    def valid(self, state: tuple) -> bool:
        """P > epsilon and support > m: the realised state is one the model approves."""
        return bool(
            self.crit[state] > self.epsilon and self.space.support[state] > self.min_support
        )

    def ll(self, state: tuple) -> float | None:
        v = float(self.loglik[state])
        return v if math.isfinite(v) else None


def _dice_anchor(ctx: _Context, methods, dice_total_cfs, random_state):
    """(the DiCE runner or None, why not)."""
    if not any(m.startswith("dice_") for m in methods):
        return None, ""
    if not dice_available():
        return None, (
            "dice-ml is not installed (a development dependency: pip install "
            "-r requirements-dev.txt); not run"
        )
    codes = ctx.codes
    rated = codes.loc[np.asarray(ctx.model.split_of(list(codes.index))) == "train"]
    rated = rated.dropna(subset=list(ctx.targets))
    dice = _Dice(ctx.space, ctx.targets, rated, dice_total_cfs, random_state)
    if not dice.vary:
        return None, (
            "the target's parents include no behaviour variable; DiCE has nothing to vary"
        )
    return dice, ""


class _SampleJudge:
    """One sample: its start, its own behaviour, the original's expected ratings, and every
    method's behaviour synthesized once and judged the same way."""

    def __init__(self, ctx: _Context, sid: str):
        V = ctx.space.variables
        row = ctx.codes.loc[sid]
        self.ctx, self.sid = ctx, sid
        self.start = tuple(int(row[v]) for v in V)
        self.own = (int(row[_POS]), int(row[_ROT]))
        self.realised_of: np.ndarray | None = None  # behaviour -> realised state, once searched
        self._synthesized: dict = {}
        self._ratings: dict | None = None

    def no_solution(self, method, seconds=0.0, note="") -> MethodOutcome:
        return MethodOutcome(
            self.sid,
            method,
            "no_solution",
            seconds=seconds,
            note=note,
            sample_log_likelihood=self.ctx.ll(self.start),
        )

    def realised_valid(self, behaviour) -> bool:
        assert self.realised_of is not None  # asked only after the search
        return self.ctx.valid(tuple(int(x) for x in self.realised_of[behaviour]))

    def original_ratings(self) -> dict:
        ctx = self.ctx
        if self._ratings is None:
            self._ratings = {}
            if ctx.rater is not None:
                original = ctx.bundle.sample(self.sid)
                scene = original["scene_id"].iloc[0] if "scene_id" in original else ""
                omap = ctx.bundle.maps.get(scene) if isinstance(scene, str) and scene else None
                for o in ctx.targets:
                    self._ratings[o] = expected_rating(ctx.rater, original, o, omap)[0]
        return self._ratings

    def solved(
        self, method, behaviour, searched, seconds, diversity, div_real, note=""
    ) -> MethodOutcome:
        """The outcome of ``method`` proposing ``behaviour`` (synthesized, checked,
        re-encoded, rated)."""
        ctx, V = self.ctx, self.ctx.space.variables
        behaviour = tuple(behaviour)
        if behaviour not in self._synthesized:
            self._synthesized[behaviour] = synthesize(
                ctx.model,
                ctx.bundle,
                self.sid,
                dict(zip(BEHAVIOUR_VARIABLES, behaviour)),
                target=ctx.target,
                rotation=ctx.rotation,
                feasibility=ctx.limits if ctx.checked else None,
            )
        cf = self._synthesized[behaviour]
        rs = tuple(int(cf.realised_state[v]) for v in V)
        rating_o, rating_c, high = {}, {}, None
        if ctx.rater is not None:
            high = True
            for o in ctx.targets:
                rating_o[o] = self.original_ratings()[o]
                rating_c[o], p_high = expected_rating(ctx.rater, cf.frames, o, cf.occupancy_map)
                high = high and p_high > 0.5
        return MethodOutcome(
            self.sid,
            method,
            "solved",
            behaviour=behaviour,
            searched_state=None if searched is None else dict(zip(V, map(int, searched))),
            realised_state=dict(zip(V, rs)),
            realised_probability=float(cf.realised_probability),
            realised_support=int(cf.realised_support),
            realised_valid=ctx.valid(rs),
            clusters_changed=sum(a != b for a, b in zip(behaviour, self.own)),
            parents_changed=sum(a != b for a, b in zip(rs, self.start)),
            steps=sum(abs(a - b) for a, b in zip(behaviour, self.own)),
            proximity=trajectory_proximity(cf.original, cf.frames),
            log_likelihood=ctx.ll(rs),
            sample_log_likelihood=ctx.ll(self.start),
            rating_original=rating_o,
            rating_counterfactual=rating_c,
            rater_high=high,
            diversity=diversity,
            diversity_realised=div_real,
            seconds=seconds,
            note=note,
            feasible=None if cf.feasibility is None else cf.feasibility.ok,
            repaired=cf.repaired,
            feasibility="" if cf.feasibility is None else cf.feasibility.describe(),
        )


def _judge_sample(
    ctx: _Context, sid: str, methods, dice, dice_note, nearest
) -> dict[str, MethodOutcome]:
    """Every method on one sample: both searches, then the anchors."""
    j = _SampleJudge(ctx, sid)
    space, V = ctx.space, ctx.space.variables
    t = time.perf_counter()
    paper = search(
        space, j.start, target=ctx.target, epsilon=ctx.epsilon, min_support=ctx.min_support
    )
    t_paper = time.perf_counter() - t
    if paper.status == "already_high":
        return {
            m: MethodOutcome(sid, m, "already_high", sample_log_likelihood=ctx.ll(j.start))
            for m in methods
        }
    t = time.perf_counter()
    bs = behaviour_space(ctx.model, ctx.bundle, sid, rotation=ctx.rotation)
    checks = (
        behaviour_checks(ctx.model, ctx.bundle, sid, ctx.limits, rotation=ctx.rotation)
        if ctx.checked
        else None
    )
    real = search_realisable(
        space,
        bs,
        j.start,
        target=ctx.target,
        epsilon=ctx.epsilon,
        min_support=ctx.min_support,
        paper=paper,
        checks=checks,
    )
    t_real = time.perf_counter() - t
    j.realised_of = bs.realised(V)
    out: dict[str, MethodOutcome] = {}
    # realisable: behaviours at the solution's depth (L1 on the grid) that qualify
    if real.status == "solved":
        assert real.solution is not None and real.realised_state is not None  # solved
        lvl = minimal_solutions(real, space, bs)
        out["realisable"] = j.solved(
            "realisable",
            tuple(real.solution[v] for v in BEHAVIOUR_VARIABLES),
            tuple(real.realised_state[v] for v in V),
            t_real,
            len(lvl),
            len(lvl),
        )
    else:
        out["realisable"] = j.no_solution("realisable", t_real)
    # paper: states at the solution's depth in its tier that pass Alg. 2's test
    if paper.status == "solved":
        assert paper.solution is not None  # solved
        sol = tuple(paper.solution[v] for v in V)
        lvl = minimal_solutions(paper, space)
        behs = {(n[V.index(_POS)], n[V.index(_ROT)]) for n in lvl}
        out["paper"] = j.solved(
            "paper",
            (sol[V.index(_POS)], sol[V.index(_ROT)]),
            sol,
            t_paper,
            len(lvl),
            sum(j.realised_valid(b) for b in behs),
        )
    else:
        out["paper"] = j.no_solution("paper", t_paper)
    for m in ("dice_random", "dice_genetic"):
        if m in methods:
            out[m] = _judge_dice(j, m, dice, dice_note)
    if nearest is not None:
        out["wit_nearest"] = _judge_nearest(j, nearest)
    return out


def _judge_dice(j: _SampleJudge, method: str, dice, dice_note: str) -> MethodOutcome:
    """DiCE's proposal with the fewest steps (DiCE's order among ties)."""
    if dice is None:
        return MethodOutcome(j.sid, method, "no_solution", note=dice_note)
    V = j.ctx.space.variables
    t = time.perf_counter()
    proposals, note = dice.propose(method.split("_")[1], j.start, j.ctx.epsilon)
    secs = time.perf_counter() - t
    if not proposals:
        return j.no_solution(method, secs, note)
    behs = [(p[V.index(_POS)], p[V.index(_ROT)]) for p in proposals]
    dist = [abs(b[0] - j.own[0]) + abs(b[1] - j.own[1]) for b in behs]
    k = int(np.argmin(dist))
    at_min = {b for b, d in zip(behs, dist) if d == dist[k]}
    return j.solved(
        method, behs[k], proposals[k], secs, len(at_min), sum(j.realised_valid(b) for b in at_min)
    )


def _judge_nearest(j: _SampleJudge, nearest) -> MethodOutcome:
    """The What-If Tool's nearest counterfactual: the nearest training sample rated high."""
    t = time.perf_counter()
    b, n_tied, tid = nearest.nearest(j.ctx.bundle.sample(j.sid))
    secs = time.perf_counter() - t
    if b is None:
        return j.no_solution("wit_nearest", secs, "no training sample is rated high")
    return j.solved(
        "wit_nearest",
        b,
        None,
        secs,
        n_tied,
        int(j.realised_valid(b)),
        f"nearest training sample {tid}",
    )
