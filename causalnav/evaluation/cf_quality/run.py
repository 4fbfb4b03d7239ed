"""The report itself: every held-out sample predicted low, every method, judged the same way."""

from __future__ import annotations

import math
import sys
import time
from types import MappingProxyType
from typing import TYPE_CHECKING, Iterable, Mapping

import numpy as np

from ..._validation import (Problems, check_choice, check_epsilon, check_int,
                           check_min_support)
from ...exceptions import ConfigError
from ...search.bfs import search
from ...search.realisable import BEHAVIOUR_VARIABLES, search_realisable
from ...search.feasibility import FeasibilityLimits
from ...search.synthesis import (behaviour_checks, behaviour_space, bundle_limits,
                                 check_rotation, synthesize)
from ...search.trajectory import search_space
from ...search.whatif import minimal_solutions
from ...vocabulary import OUTCOMES

from .anchors import _Dice, _Nearest, dice_available
from .measures import expected_rating, parent_log_likelihood, trajectory_proximity
from .outcomes import (ANCHORS, CF_TARGETS, METHODS, _POS, _ROT, CFQualityReport, MethodOutcome,
                       _compare, _summarise)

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


def counterfactual_quality(model, bundle: "Bundle", *, target: str = "competence",
                           epsilon: float = 0.9, min_support: int = 5,
                           rotation: str = "scale", anchors: Iterable[str] = ANCHORS,
                           dice_total_cfs: int = 4, random_state: int = 0,
                           sample_ids: Iterable[str] | None = None,
                           progress: bool | None = None,
                           feasibility="all") -> CFQualityReport:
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
    test_ids = tuple(getattr(model, "test_ids_", ()))
    if not test_ids:
        raise ConfigError("the model has no held-out samples (trained with test_size=0); the "
                          "report judges held-out samples predicted low -- train with a "
                          "held-out set (the default test_size=120).")
    pred = model.predict(bundle)
    pred = pred[pred["sample_id"].isin(set(test_ids))]
    if not len(pred):
        raise ConfigError(f"none of the model's {len(test_ids)} held-out samples (e.g. "
                          f"{test_ids[0]!r}) is in this bundle; pass the bundle the model was "
                          "trained on.")
    low = (pred[[f"{t}_pred" for t in targets]] == 0).any(axis=1)
    ids = pred.loc[low, "sample_id"].astype(str).tolist()
    if sample_ids is not None:
        wanted = [str(s) for s in sample_ids]
        unknown = [s for s in wanted if s not in set(ids)]
        if unknown:
            raise ConfigError(f"{len(unknown)} sample id(s) are not held-out samples predicted "
                              f"low on {target} (first: {unknown[0]!r}); {len(ids)} are, e.g. "
                              f"{ids[:3]}.")
        ids = [s for s in ids if s in set(wanted)]

    limits = feasibility if isinstance(feasibility, FeasibilityLimits) else \
        bundle_limits(model, bundle, feasibility)
    checked = limits.checks != "none"
    space = search_space(model, target)
    V = space.variables
    index = space._index
    crit = np.asarray(index.criterion_for(targets)).reshape(space.cardinality)
    sup = space.support
    loglik = parent_log_likelihood(model, V)
    codes = model.encode(bundle)
    simulated = bool(bundle.is_simulated)
    rater = None
    if simulated:
        from ...data.simulate.rater import HiddenRater

        rater = HiddenRater.from_bundle(bundle)

    methods = ["realisable", "paper", *[m for m in METHODS if m in anchors]]
    want_dice = any(m.startswith("dice_") for m in methods)
    dice, dice_note = None, ""
    if want_dice:
        if dice_available():
            rated = codes.loc[np.asarray(model.split_of(list(codes.index))) == "train"]
            rated = rated.dropna(subset=list(targets))
            dice = _Dice(space, targets, rated, dice_total_cfs, random_state)
            if not dice.vary:
                dice, dice_note = None, ("the target's parents include no behaviour "
                                         "variable; DiCE has nothing to vary")
        else:
            dice_note = ("dice-ml is not installed (a development dependency: pip install "
                         "-r requirements-dev.txt); not run")
    t0 = time.perf_counter()
    nearest = _Nearest(model, bundle, codes, targets) if "wit_nearest" in methods else None
    wit_index_s = time.perf_counter() - t0

    def valid(state: tuple) -> bool:
        return bool(crit[state] > epsilon and sup[state] > min_support)

    def ll(state: tuple) -> float | None:
        v = float(loglik[state])
        return v if math.isfinite(v) else None

    outcomes: dict[str, list[MethodOutcome]] = {m: [] for m in methods}
    from tqdm.auto import tqdm

    bar = tqdm(ids, desc="counterfactual quality", file=sys.stderr, leave=False,
               dynamic_ncols=True, disable=None if progress is None else not progress)
    for sid in bar:
        row = codes.loc[sid]
        start = tuple(int(row[v]) for v in V)
        own_b = (int(row[_POS]), int(row[_ROT]))
        t = time.perf_counter()
        paper = search(space, start, target=target, epsilon=epsilon, min_support=min_support)
        t_paper = time.perf_counter() - t
        if paper.status == "already_high":
            for m in methods:
                outcomes[m].append(MethodOutcome(sid, m, "already_high",
                                                 sample_log_likelihood=ll(start)))
            continue
        t = time.perf_counter()
        bs = behaviour_space(model, bundle, sid, rotation=rotation)
        checks = (behaviour_checks(model, bundle, sid, limits, rotation=rotation)
                  if checked else None)
        real = search_realisable(space, bs, start, target=target, epsilon=epsilon,
                                 min_support=min_support, paper=paper, checks=checks)
        t_real = time.perf_counter() - t
        realised_of = bs.realised(V)  # behaviour -> realised parent state

        cache: dict = {}

        def judge(method, behaviour, searched, seconds, diversity, div_real, note=""):
            if behaviour is None:
                return MethodOutcome(sid, method, "no_solution", seconds=seconds, note=note,
                                     sample_log_likelihood=ll(start))
            if behaviour not in cache:
                cache[behaviour] = synthesize(model, bundle, sid, dict(zip(
                    BEHAVIOUR_VARIABLES, behaviour)), target=target, rotation=rotation,
                    feasibility=limits if checked else None)
            cf = cache[behaviour]
            rs = tuple(int(cf.realised_state[v]) for v in V)
            rating_o, rating_c, high = {}, {}, None
            if rater is not None:
                high = True
                for o in targets:
                    rating_o[o] = orig_ratings[o]
                    rating_c[o], p_high = expected_rating(rater, cf.frames, o,
                                                          cf.occupancy_map)
                    high = high and p_high > 0.5
            return MethodOutcome(
                sid, method, "solved", behaviour=tuple(behaviour),
                searched_state=None if searched is None else dict(zip(V, map(int, searched))),
                realised_state=dict(zip(V, rs)),
                realised_probability=float(cf.realised_probability),
                realised_support=int(cf.realised_support), realised_valid=valid(rs),
                clusters_changed=sum(a != b for a, b in zip(behaviour, own_b)),
                parents_changed=sum(a != b for a, b in zip(rs, start)),
                steps=sum(abs(a - b) for a, b in zip(behaviour, own_b)),
                proximity=trajectory_proximity(cf.original, cf.frames),
                log_likelihood=ll(rs), sample_log_likelihood=ll(start),
                rating_original=rating_o, rating_counterfactual=rating_c, rater_high=high,
                diversity=diversity, diversity_realised=div_real, seconds=seconds, note=note,
                feasible=None if cf.feasibility is None else cf.feasibility.ok,
                repaired=cf.repaired,
                feasibility="" if cf.feasibility is None else cf.feasibility.describe())

        orig_ratings = {}
        if rater is not None:
            original = bundle.sample(sid)
            scene = original["scene_id"].iloc[0] if "scene_id" in original else ""
            omap = bundle.maps.get(scene) if isinstance(scene, str) and scene else None
            for o in targets:
                orig_ratings[o] = expected_rating(rater, original, o, omap)[0]

        def realised_valid_b(b) -> bool:
            return valid(tuple(int(x) for x in realised_of[b]))

        # realisable: behaviours at the solution's depth (L1 on the grid) that qualify
        if real.status == "solved":
            b = tuple(real.solution[v] for v in BEHAVIOUR_VARIABLES)
            lvl = minimal_solutions(real, space, bs)
            outcomes["realisable"].append(judge("realisable", b, tuple(
                real.realised_state[v] for v in V), t_real, len(lvl), len(lvl)))
        else:
            outcomes["realisable"].append(judge("realisable", None, None, t_real, None, None))
        # paper: states at the solution's depth in its tier that pass Alg. 2's test
        if paper.status == "solved":
            sol = tuple(paper.solution[v] for v in V)
            lvl = minimal_solutions(paper, space)
            beh = {(n[V.index(_POS)], n[V.index(_ROT)]) for n in lvl}
            b = (sol[V.index(_POS)], sol[V.index(_ROT)])
            outcomes["paper"].append(judge("paper", b, sol, t_paper, len(lvl),
                                           sum(realised_valid_b(x) for x in beh)))
        else:
            outcomes["paper"].append(judge("paper", None, None, t_paper, None, None))
        # DiCE
        for m in ("dice_random", "dice_genetic"):
            if m not in methods:
                continue
            if dice is None:
                outcomes[m].append(MethodOutcome(sid, m, "no_solution", note=dice_note))
                continue
            t = time.perf_counter()
            proposals, note = dice.propose(m.split("_")[1], start, epsilon)
            secs = time.perf_counter() - t
            if not proposals:
                outcomes[m].append(judge(m, None, None, secs, None, None, note))
                continue
            behs = [(p[V.index(_POS)], p[V.index(_ROT)]) for p in proposals]
            dist = [abs(b[0] - own_b[0]) + abs(b[1] - own_b[1]) for b in behs]
            k = int(np.argmin(dist))  # fewest steps, DiCE's order among ties
            at_min = {b for b, d in zip(behs, dist) if d == dist[k]}
            outcomes[m].append(judge(m, behs[k], proposals[k], secs, len(at_min),
                                     sum(realised_valid_b(x) for x in at_min)))
        # What-If Tool's nearest counterfactual
        if nearest is not None:
            t = time.perf_counter()
            b, n_tied, tid = nearest.nearest(bundle.sample(sid))
            secs = time.perf_counter() - t
            if b is None:
                outcomes["wit_nearest"].append(judge("wit_nearest", None, None, secs, None,
                                                     None, "no training sample is rated high"))
            else:
                outcomes["wit_nearest"].append(judge(
                    "wit_nearest", b, None, secs, n_tied, int(realised_valid_b(b)),
                    f"nearest training sample {tid}"))

    bar.close()
    summaries = {}
    for m in methods:
        available = not (m.startswith("dice_") and dice is None)
        summaries[m] = _summarise(m, outcomes[m], targets, simulated, available,
                                  "" if available else dice_note)
    comparisons: list = []
    for m in methods[1:]:
        if summaries[m].available:
            comparisons.extend(_compare(outcomes["realisable"], outcomes[m], m, targets,
                                        simulated))
    config = {
        "target": target, "targets": list(targets), "epsilon": epsilon,
        "min_support": min_support, "rotation": rotation, "follower": "replay",
        "anchors": list(anchors), "dice_available": dice_available(),
        "dice_total_cfs": int(dice_total_cfs), "random_state": int(random_state),
        "model": getattr(model, "data_", {}).get("name") if isinstance(
            getattr(model, "data_", None), Mapping) else None,
        "bundle": bundle.meta.name, "simulated": simulated, "held_out": len(test_ids),
        "predicted_low": len(ids), "wit_index_seconds": wit_index_s,
        "feasibility": limits.to_dict(),
        "rater": ("the population-average hidden rater (bias 0, sensitivity 1); expected "
                  "rating and P(rating >= 4) computed exactly over the rating noise, no "
                  "random draws; 'rated high' = P(rating >= 4) > 0.5 in every target "
                  "outcome") if simulated else None,
    }
    return CFQualityReport(
        config=MappingProxyType(config), sample_ids=tuple(ids), methods=tuple(methods),
        outcomes=MappingProxyType({m: tuple(v) for m, v in outcomes.items()}),
        summaries=MappingProxyType(summaries), comparisons=tuple(comparisons),
        seconds=time.perf_counter() - t_start)
