"""Explain one sample: search for a counterfactual and say what it means in words and units.

:func:`explain_sample` is the one entry point the CLI (``explain``, ``render``) and the
dashboard's Explain page use: it validates its arguments, encodes the sample with the
model's discretizers, runs the paper's Alg. 2 (:func:`causalnav.counterfactual.search`)
and returns an :class:`Explanation` that carries the :class:`SearchResult`, the sample's
interval codes, the model's full-evidence prediction and the explanation in words, e.g.

* "reduce the distance to the goal by about 3.9 m over 8 s instead of 0.20 m (position
  cluster 6 → 3)"
* "rotate toward the goal by 40° instead of away by 15° (rotation cluster 8 → 4)"

Series clusters are described by their centroid's last value (the net change over the
window), quantile bins by their training range, both in metres and degrees.
"""

from __future__ import annotations

import difflib
import math
import numbers
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Iterable, Mapping

from .behavior import behaviour_space, check_rotation, frames_features, search_space
from .counterfactual import SearchResult, SearchSpace, search
from .exceptions import ConfigError
from .features import OUTCOMES
from .realisable import MODES, BehaviourSpace, search_realisable

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from .bundle import Bundle

__all__ = ["EXPLAIN_TARGETS", "Explanation", "explain_sample", "search_overview",
           "alternatives", "describe_change", "describe_step", "describe_event", "compare_modes",
           "figure_space", "low_samples", "rank_by_search", "what_if", "CELLS",
           "trace_table", "with_realised"]

#: Targets ``explain_sample`` accepts.
EXPLAIN_TARGETS = ("competence", "intention", "both")

_POS, _ROT = "robot_pos_change", "robot_rotation_change"
_TOT, _INIT = "total_robot_rotation", "initial_robot_rotation"
_LABEL = {_POS: "position cluster", _ROT: "rotation cluster",
          _TOT: "total-rotation interval", _INIT: "initial-rotation interval",
          "human_pos_change": "follower cluster"}
_SHORT = {_POS: "position", _ROT: "rotation", _TOT: "total rotation",
          _INIT: "initial rotation"}
_STILL_M = 0.05     # |net change| below this counts as keeping the distance (metres)
_STILL_DEG = 2.0    # ... as keeping the orientation (degrees)


@dataclass(frozen=True)
class Explanation:
    """Why a sample is predicted as it is and what change the model expects to help.

    Attributes
    ----------
    sample_id, participant_id : str
    split : {"train", "test", "unseen"}
        Whether the model saw the sample in training.
    target : str
    result : SearchResult
        The search (trace, path, certificate); ``result.to_dict(sample_id=...)`` is the
        ``explain --json`` object.
    start : mapping of str to int
        The sample's interval codes, every non-outcome variable.
    prediction : mapping of str to float
        ``P(outcome = 1 | every observed variable)`` per outcome (including the follower's
        motion), the model's prediction for the sample.
    observed : mapping of str to float
        The rating outcomes (1 high, 0 low, NaN unrated).
    words : tuple of str
        The explanation, one sentence per entry (see :attr:`text`).
    step_words : tuple of str
        One line per path step.
    mode : {"realisable", "paper"}
        The mode of ``result``.
    by_mode : mapping of str to SearchResult
        Both modes' results for the same sample and settings (``by_mode[mode] is result``);
        the paper-mode one carries the realised state of its synthesized solution.
    behaviours : BehaviourSpace
        The sample's behaviours and the states they realise.
    """

    sample_id: str
    participant_id: str
    split: str
    target: str
    result: SearchResult
    start: Mapping[str, int]
    prediction: Mapping[str, float]
    observed: Mapping[str, float]
    words: tuple[str, ...]
    step_words: tuple[str, ...]
    mode: str = "realisable"
    by_mode: Mapping[str, SearchResult] = field(default_factory=dict)
    behaviours: BehaviourSpace | None = None

    @property
    def status(self) -> str:
        return self.result.status

    @property
    def text(self) -> str:
        """The words as a paragraph per entry, then the path steps."""
        lines = list(self.words)
        if self.step_words:
            lines.append("Path (one single-interval change per step):")
            lines.extend(f"  {s}" for s in self.step_words)
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The ``explain --json`` object (keys in docs/counterfactuals.md)."""
        return self.result.to_dict(sample_id=self.sample_id)


# --------------------------------------------------------------------------------------------
# Words
# --------------------------------------------------------------------------------------------

def _m(v: float) -> str:
    v = abs(float(v))
    return f"{v:.2f} m" if v < 0.995 else f"{v:.1f} m"


def _deg(v_rad: float) -> str:
    return f"{abs(math.degrees(float(v_rad))):.0f}°"


def _position_words(net_new: float, net_old: float, window_s: float) -> str:
    def full(net):
        if abs(net) < _STILL_M:
            return "keep its distance to the goal"
        verb = "reduce" if net < 0 else "increase"
        return f"{verb} the distance to the goal by about {_m(net)}"

    def short(net, same_sign):
        if abs(net) < _STILL_M:
            return f"keeping it (about {_m(net)})"
        if same_sign:
            return _m(net)
        return f"{'reducing' if net < 0 else 'increasing'} it by {_m(net)}"

    same = (net_new < 0) == (net_old < 0) and abs(net_new) >= _STILL_M
    return f"{full(net_new)} over {window_s:g} s instead of {short(net_old, same)}"


def _rotation_words(net_new: float, net_old: float, window_s: float) -> str:
    d_new, d_old = math.degrees(net_new), math.degrees(net_old)

    def full(d):
        if abs(d) < _STILL_DEG:
            return "keep its orientation to the goal"
        return f"rotate {'toward' if d < 0 else 'away from'} the goal by {abs(d):.0f}°"

    def short(d, same_sign):
        if abs(d) < _STILL_DEG:
            return f"keeping its orientation ({d:+.0f}°)".replace("-", "\u2212")
        if same_sign:
            return f"{abs(d):.0f}°"
        return f"{'toward' if d < 0 else 'away'} by {abs(d):.0f}°"

    same = (d_new < 0) == (d_old < 0) and abs(d_new) >= _STILL_DEG
    return f"{full(d_new)} over {window_s:g} s instead of {short(d_old, same)}"


def describe_change(model, variable: str, before: int, after: int, *,
                    theta0: float | None = None) -> str:
    """One change of one variable in words and units.

    Parameters
    ----------
    model : CausalModel
    variable : str
    before, after : int
        Interval indices.
    theta0 : float, optional
        The sample's initial misalignment (radians); notes when a rotation toward the goal
        is larger than the misalignment it can remove.

    Examples
    --------
    ``"reduce the distance to the goal by about 3.9 m over 8 s instead of 0.20 m (position
    cluster 6 → 3)"``
    """
    disc = model.discretizer_
    label = _LABEL.get(variable, f"{variable} interval")
    arrow = f"({label} {before} → {after})"
    w = disc.window_s_
    if variable == _POS:
        c = disc.centroids_[_POS]
        return f"{_position_words(c[after][-1], c[before][-1], w)} {arrow}"
    if variable == _ROT:
        c = disc.centroids_[_ROT]
        text = f"{_rotation_words(c[after][-1], c[before][-1], w)} {arrow}"
        turn = -float(min(c[after]))
        if theta0 is not None and turn > theta0 + math.radians(1):
            text += (f"; the robot starts only {_deg(theta0)} off the goal, so it can turn at "
                     f"most that far toward it")
        return text
    if variable in (_TOT, _INIT):
        more = "less" if after < before else "more"
        what = ("misaligned to the goal in total over the window" if variable == _TOT
                else "misaligned to the goal at the start")
        q = "summed misalignment" if variable == _TOT else "initial misalignment"
        text = (f"be {more} {what}: {q} {disc.describe_interval(variable, after)} instead of "
                f"{disc.describe_interval(variable, before)} {arrow}")
        if variable == _INIT:
            text += ("; this changes the situation the robot starts in, not only its "
                     "behaviour (the search's last resort)")
        return text
    return (f"{variable}: {disc.describe_interval(variable, after)} instead of "
            f"{disc.describe_interval(variable, before)} {arrow}")


def _p(result: SearchResult, value: float, per_target: Mapping[str, float] | None) -> str:
    def f(v: float) -> str:
        # next to epsilon, two decimals could read as above it: show the third
        return f"{v:.3f}" if abs(v - result.epsilon) < 0.005 else f"{v:.2f}"

    if len(result.targets) == 1 or not per_target:
        return f"P({result.targets[0]} high) = {f(value)}"
    inner = ", ".join(f"P({t} high) = {f(per_target[t])}" for t in result.targets)
    return f"{inner} (min {f(value)})"


def _state_words(variables, state) -> str:
    return ", ".join(f"{_SHORT.get(v, v)} {i}" for v, i in zip(variables, state))


def describe_step(model, result: SearchResult, k: int) -> str:
    """Path step ``k`` (0-based) in one line: the change, its meaning, P and support.

    In realisable mode P and support are those of the state the behaviour realises.
    """
    step = result.path[k]
    meaning = model.discretizer_.describe_interval(step.variable, step.to)
    where = ("" if step.realised is None else
             f" → realises {_state_words(result.state_variables, step.realised)}")
    return (f"{k + 1}. {step.variable} {step.from_} → {step.to} ({meaning}){where}: "
            f"{_p(result, step.probability, step.probabilities)}, support {step.support}")


def _words(model, result: SearchResult, sample_id: str, prediction: Mapping[str, float],
           observed: Mapping[str, float], split: str, theta0: float) -> tuple[str, ...]:
    eps, m = result.epsilon, result.min_support
    targets = result.targets
    tname = " and ".join(targets)
    pred = ", ".join(
        f"{o} {'high' if prediction[o] >= 0.5 else 'low'} (P = {prediction[o]:.2f}"
        + ("" if math.isnan(observed.get(o, math.nan)) else
           f", rated {'high' if observed[o] >= 0.5 else 'low'}") + ")"
        for o in targets)
    where = {"test": "held-out", "train": "training"}.get(split, "not used in training")
    words = [f"Sample {sample_id} ({where} sample): the model predicts {pred} from all "
             "observed variables, including the follower's motion."]
    own = (result.start_state if result.sample_state is None
           else tuple(result.sample_state[v] for v in result.state_variables))
    words.append(f"From the robot's behaviour alone "
                 f"({_state_words(result.state_variables or result.variables, own)}"
                 f"; support {result.start_support}): "
                 f"{_p(result, result.start_probability, result.start_probabilities)}.")
    if result.status == "already_high":
        words.append(f"That is above ε = {eps:g} already: the model expects the behaviour to be "
                     f"perceived as high in {tname}; nothing needs to change.")
        return tuple(words)
    if result.status == "solved":
        sol = result.solution
        changes = [v for v in result.variables if sol[v] != result.start[v]]
        words.append(f"To be perceived as high in {tname} (P > {eps:g}, support > {m}), "
                     "the robot should:")
        for v in sorted(changes, key=lambda v: (list(_LABEL).index(v) if v in _LABEL else 9)):
            words.append("- " + describe_change(model, v, result.start[v], sol[v],
                                                theta0=theta0))
        n = len(result.path)
        found = (f"found after {n} single-interval step{'s' if n != 1 else ''}, "
                 f"{result.expanded} {'behaviours' if result.mode == 'realisable' else 'states'}"
                 " expanded")
        if result.mode == "realisable":
            words.append(
                f"The trajectory that does this from the sample's own start lands in "
                f"{_state_words(result.state_variables, _values(result.realised_state, result))}"
                f", where the model expects "
                f"{_p(result, result.realised_probability, result.realised_probabilities)} "
                f"(support {result.realised_support}); {found}.")
        else:
            words.append(
                f"The model then expects "
                f"{_p(result, result.solution_probability, result.solution_probabilities)} "
                f"(support {result.path[-1].support}); found in tier {result.tier} after "
                f"{n} single-interval step{'s' if n != 1 else ''}, {result.expanded} states "
                "expanded.")
            if result.realised_state is not None and \
                    result.realised_state != result.solution:
                words.append(
                    "The paper's search sets every parent as if the robot could; the "
                    "trajectory that follows its clusters from this start lands in "
                    f"{_state_words(result.state_variables, _values(result.realised_state, result))}"
                    f" instead: "
                    f"{_p(result, result.realised_probability, result.realised_probabilities)}"
                    f", support {result.realised_support}.")
        return tuple(words)
    # no solution
    c = result.certificate
    if result.mode == "realisable":
        n_b = c.n_states
        if c.binding == "epsilon":
            words.append(f"No behaviour reaches P > ε = {eps:g}: none of the {n_b} behaviours "
                         "the robot controls (position x rotation clusters), synthesized from "
                         "this sample's start, lands in a state above ε. Only a lower ε can "
                         "give a solution.")
        else:
            words.append(f"No supported behaviour reaches P > ε = {eps:g}: {c.n_above_epsilon}"
                         f" of the {n_b} behaviours the robot controls land in a state above ε,"
                         f" but each such state has support ≤ m = {m} (seen ≤ {m} times in "
                         "training). A lower m (or more data) can give a solution.")
        if c.needs_better_start:
            p = c.paper_solution
            words.append("The paper's search finds a solution only by changing the initial "
                         f"misalignment (initial rotation {result.sample_state.get(_INIT)} → "
                         f"{p.get(_INIT)}): it would need a better-aligned start, which no "
                         "behaviour from this start can give.")
        elif c.paper_solution is not None:
            words.append("The paper's search finds a state above ε, but no trajectory from "
                         "this start lands in it (the summed misalignment follows from the "
                         "start and the rotation).")
    elif c.binding == "epsilon":
        words.append(f"No behaviour reaches P > ε = {eps:g}: none of the {c.n_states} states "
                     "the search may vary has a probability above ε, whatever its support. "
                     "Only a lower ε can give a solution.")
    else:
        words.append(f"No supported behaviour reaches P > ε = {eps:g}: {c.n_above_epsilon} of "
                     f"the {c.n_states} states the search may vary are above ε, but each has "
                     f"support ≤ m = {m} (seen ≤ {m} times in training) or is reachable only "
                     f"through such states ({c.n_above_epsilon_supported} of them have "
                     "support > m). A lower m (or more data) can give a solution.")
    if result.mode != "realisable":
        for s in c.tiers:
            words.append(f"Tier {s.tier} (varying "
                         f"{', '.join(_SHORT.get(v, v) for v in s.mutable)}): {s.expanded} "
                         f"states expanded, {s.reachable} supported states reached, "
                         f"{s.low_support} rejected for support ≤ {m}.")
    if c.best_candidates:
        words.append("Best candidates that failed:")
        for k in c.best_candidates:
            diff = [f"{_SHORT.get(v, v)} {result.start[v]} → {i}"
                    for v, i in zip(result.variables, k.state) if i != result.start[v]]
            why = "below ε" if k.verdict == "below_epsilon" else f"support ≤ {m}"
            words.append(f"- {', '.join(diff) or 'the start'}: P = {k.probability:.2f}, "
                         f"support {k.support} ({why})")
    return tuple(words)


def _values(state: Mapping[str, int], result: SearchResult) -> tuple[int, ...]:
    return tuple(state[v] for v in result.state_variables)


# --------------------------------------------------------------------------------------------
# The entry point
# --------------------------------------------------------------------------------------------

def _check_sample(bundle: "Bundle", sample_id) -> str:
    ids = bundle.sample_ids
    sid = str(sample_id)
    if sid in set(ids):
        return sid
    close = difflib.get_close_matches(sid, ids, n=3, cutoff=0.5)
    hint = (f"did you mean {', '.join(repr(c) for c in close)}?" if close else
            f"e.g. {', '.join(repr(s) for s in ids[:3])}")
    raise ConfigError(f"sample {sample_id!r} is not in bundle "
                      f"{bundle.meta.name!r} ({len(ids)} samples); {hint}")


def _check_mode(mode) -> str:
    if not (isinstance(mode, str) and mode in MODES):
        raise ConfigError(f"mode={mode!r}: expected one of {', '.join(MODES)} ('realisable' "
                          "searches the behaviours the robot controls and judges the state its "
                          "trajectory lands in; 'paper' is the paper's Alg. 2).")
    return mode


def with_realised(result: SearchResult, space: SearchSpace,
                  behaviours: BehaviourSpace) -> SearchResult:
    """A paper-mode result with the realised state of its solution's trajectory filled in.

    The paper solution's position and rotation clusters are synthesized from the sample's
    start (``behaviours`` holds that trajectory's codes); the result is unchanged otherwise.
    """
    if result.mode != "paper" or result.status != "solved":
        return result
    from dataclasses import replace

    b = tuple(int(result.solution.get(v, behaviours.start[k]))
              for k, v in enumerate(behaviours.variables))
    realised = tuple(int(x) for x in behaviours.realised(space.variables)[b])
    i = sum(x * st for x, st in zip(realised, space._index.strides))
    per_target = {t: space._index.probability[t][i] for t in result.targets}
    return replace(result, realised_state=dict(zip(space.variables, realised)),
                   realised_probability=min(per_target.values()),
                   realised_probabilities=per_target,
                   realised_support=space._index.support[i])


def _search_both(model, bundle: "Bundle", sid: str, space: SearchSpace, start: tuple, *,
                 target: str, epsilon: float, min_support: int, immutable, last_resort,
                 rotation: str) -> tuple[dict[str, SearchResult], BehaviourSpace]:
    behaviours = behaviour_space(model, bundle, sid, rotation=rotation)
    paper = search(space, start, target=target, epsilon=epsilon, min_support=min_support,
                   immutable=immutable, last_resort=last_resort)
    paper = with_realised(paper, space, behaviours)
    real = search_realisable(space, behaviours, start, target=target, epsilon=epsilon,
                             min_support=min_support, immutable=immutable, paper=paper)
    return {"realisable": real, "paper": paper}, behaviours


def explain_sample(model, bundle: "Bundle", sample_id: str, *, target: str = "competence",
                   epsilon: float = 0.9, min_support: int = 5, mode: str = "realisable",
                   rotation: str = "scale", immutable: Iterable[str] = (),
                   last_resort: Iterable[str] = ("initial_robot_rotation",)) -> Explanation:
    """Search a counterfactual for one sample and explain it in words and units.

    Parameters
    ----------
    model : CausalModel
        Fitted (or loaded with :func:`causalnav.load_model`).
    bundle : Bundle
        Holds the sample.
    sample_id : str
    target : {"competence", "intention", "both"}
    epsilon : float, default 0.9
        Success threshold, strictly between 0 and 1 (success is ``P > epsilon``).
    min_support : int, default 5
        A state is considered only if its training count is ``> min_support``.
    mode : {"realisable", "paper"}, default "realisable"
        ``"realisable"``: :func:`causalnav.realisable.search_realisable` (the behaviours the
        robot controls, judged by the state the synthesized trajectory lands in);
        ``"paper"``: the paper's Alg. 2 (:func:`causalnav.counterfactual.search`). Both are
        run; ``Explanation.by_mode`` holds both, ``result`` the chosen one.
    rotation : {"scale", "clip"}, default "scale"
        The synthesis' rotation rule (:func:`causalnav.behavior.synthesize`).
    immutable, last_resort : iterable of str
        As in :func:`causalnav.counterfactual.search` (``last_resort`` is paper mode only).

    Returns
    -------
    Explanation

    Raises
    ------
    ConfigError
        Unknown sample (named, with the closest ids), target not an outcome, epsilon
        outside (0, 1), min_support negative or not an int, an unknown mode or rotation rule.

    Examples
    --------
    >>> from causalnav import load_bundle, load_model
    >>> bundle = load_bundle("assets/robot_following_sim")
    >>> model = load_model("assets/robot_following_sim.model.json")
    >>> exp = explain_sample(model, bundle, "P10_S43")
    >>> exp.mode, exp.status
    ('realisable', 'solved')
    >>> exp.result.realised_probability > 0.9 and exp.result.realised_support > 5
    True
    """
    problems = []
    if not (isinstance(target, str) and target in EXPLAIN_TARGETS):
        problems.append(f"target={target!r}: expected one of {', '.join(EXPLAIN_TARGETS)} "
                        "(the rated outcomes, or both)")
    if isinstance(epsilon, bool) or not isinstance(epsilon, numbers.Real) \
            or not math.isfinite(epsilon) or not 0 < epsilon < 1:
        problems.append(f"epsilon={epsilon!r}: expected a number strictly between 0 and 1 "
                        "(success is P > epsilon; the paper uses 0.9)")
    if isinstance(min_support, bool) or not isinstance(min_support, numbers.Integral) \
            or min_support < 0:
        problems.append(f"min_support={min_support!r}: expected an integer >= 0 (a state "
                        "counts only if seen more than m times in training; the paper uses 5)")
    for check, value in ((_check_mode, mode), (check_rotation, rotation)):
        try:
            check(value)
        except ConfigError as err:
            problems.append(str(err))
    try:
        sid = _check_sample(bundle, sample_id)
    except ConfigError as err:
        problems.append(str(err))
    if problems:
        raise ConfigError("cannot explain:\n  - " + "\n  - ".join(problems)
                          if len(problems) > 1 else f"cannot explain: {problems[0]}")

    frames = bundle.sample(sid)
    feats = frames_features(frames, window_s=bundle.meta.window_s, n_steps=int(model.n_steps),
                            high_threshold=bundle.meta.high_threshold)
    codes = model.encode(feats)
    start_all = {v: int(codes[v].iloc[0]) for v in codes.columns if v not in OUTCOMES}
    space = search_space(model, target)
    start = tuple(start_all[v] for v in space.variables)
    by_mode, behaviours = _search_both(
        model, bundle, sid, space, start, target=target, epsilon=float(epsilon),
        min_support=int(min_support), immutable=immutable, last_resort=last_resort,
        rotation=rotation)
    result = by_mode[mode]
    prediction = {o: float(model.predict_proba(feats, o)[0]) for o in OUTCOMES}
    observed = {o: float(feats.outcomes[o][0]) for o in OUTCOMES}
    split = str(model.split_of([sid])[0])
    theta0 = float(feats.scalars[_INIT][0])
    words = _words(model, result, sid, prediction, observed, split, theta0)
    steps = tuple(describe_step(model, result, k) for k in range(len(result.path)))
    return Explanation(sample_id=sid, participant_id=str(feats.participant_ids[0]),
                       split=split, target=target, result=result,
                       start=MappingProxyType(start_all),
                       prediction=MappingProxyType(prediction),
                       observed=MappingProxyType(observed), words=words, step_words=steps,
                       mode=mode, by_mode=MappingProxyType(by_mode), behaviours=behaviours)


def compare_modes(explanation: Explanation) -> "pd.DataFrame":
    """Both search modes of one explanation side by side, one row per mode.

    Columns: ``mode``, ``status``, ``changes`` (single-interval steps), ``searched`` (the
    state the search accepted: a parent state in paper mode, a behaviour in realisable
    mode), ``p_searched``, ``realised`` (the state the synthesized trajectory lands in),
    ``p_realised``, ``support_realised`` and ``valid`` (the realised state has P > epsilon
    and support > m: what the shown trajectory really gets).
    """
    import pandas as pd

    rows = []
    for mode in MODES:
        r = explanation.by_mode.get(mode)
        if r is None:
            continue
        solved = r.status == "solved"
        real = r.realised_state
        rows.append({
            "mode": mode, "status": r.status, "changes": len(r.path) if solved else None,
            "searched": _state_words(r.variables, r.solution_state) if solved else "",
            "p_searched": r.solution_probability,
            "realised": "" if real is None else _state_words(r.state_variables,
                                                             _values(real, r)),
            "p_realised": r.realised_probability,
            "support_realised": r.realised_support,
            "valid": bool(solved and r.realised_probability is not None
                          and r.realised_probability > r.epsilon
                          and r.realised_support > r.min_support)})
    return pd.DataFrame(rows, columns=["mode", "status", "changes", "searched", "p_searched",
                                       "realised", "p_realised", "support_realised", "valid"])


def trace_table(result: SearchResult, step: int | None = None) -> "pd.DataFrame":
    """The first ``step`` trace events (default all) as a table, one row per event.

    Columns: ``event`` (1-based), ``kind``, ``tier``, ``state``, ``change``, ``realised``
    (realisable mode: the state the behaviour lands in), ``P``, ``support``, ``verdict``.
    """
    import pandas as pd

    events = result.trace if step is None else result.trace[:step]
    rows = [{"event": i + 1, "kind": e.kind, "tier": e.tier, "state": str(e.state),
             "change": "" if e.variable is None else f"{e.variable} {e.delta:+d}",
             "realised": "" if e.realised is None else str(e.realised),
             "P": e.probability, "support": e.support, "verdict": e.verdict}
            for i, e in enumerate(events)]
    return pd.DataFrame(rows, columns=["event", "kind", "tier", "state", "change", "realised",
                                       "P", "support", "verdict"])


def describe_event(result: SearchResult, step: int) -> str | None:
    """Trace event ``step`` (1-based; the last one applied after ``step`` events) in words.

    None before the first event.
    """
    if step < 1:
        return None
    e = result.trace[step - 1]
    replay = result.states_at(step)
    if e.kind == "expand":
        what = "behaviour" if result.mode == "realisable" else "state"
        return (f"expand {what} {e.state} (tier {e.tier}); frontier "
                f"{len(replay.frontier)}, visited {len(replay.visited)}.")
    p = "–" if e.probability is None else f"{e.probability:.3f}"
    lands = "" if e.realised is None else f", realises {e.realised}"
    return (f"neighbour {e.state} ({e.variable} {e.delta:+d}{lands}): P = {p}, "
            f"support {e.support} → {e.verdict.replace('_', ' ')}.")


def alternatives(model, bundle: "Bundle", explanation: Explanation) -> "pd.DataFrame":
    """Every minimal-change solution of an explanation, with P, support and proximity.

    :func:`causalnav.whatif.minimal_solutions` lists the solutions with as few changes as the
    one found (frozen variables -- ``immutable`` -- never change); each is synthesized from
    the sample's start and judged by the state its trajectory lands in.

    Returns
    -------
    DataFrame
        One row per solution, the search's own first: ``changes`` (in words), ``searched``
        (the state or behaviour), ``realised`` (the trajectory's state), ``p_realised``,
        ``support_realised``, ``mean_m`` / ``max_m`` (robot displacement from the original,
        metres), ``mean_deg`` / ``max_deg`` (heading change, degrees). Empty unless solved.
    """
    import pandas as pd

    from .behavior import synthesize
    from .whatif import minimal_solutions

    r = explanation.result
    cols = ["changes", "searched", "realised", "p_realised", "support_realised", "mean_m",
            "max_m", "mean_deg", "max_deg"]
    space = search_space(model, explanation.target)
    rows = []
    for state in minimal_solutions(r, space, explanation.behaviours):
        sol = dict(zip(r.variables, state))
        cf = synthesize(model, bundle, explanation.sample_id, sol, target=explanation.target,
                        rotation=explanation.behaviours.rotation
                        if explanation.behaviours is not None else "scale")
        changes = ", ".join(f"{_SHORT.get(v, v)} {r.start[v]} → {sol[v]}"
                            for v in r.variables if sol[v] != r.start[v])
        rows.append({"changes": changes, "searched": _state_words(r.variables, state),
                     "realised": _state_words(space.variables,
                                              tuple(cf.realised_state[v]
                                                    for v in space.variables)),
                     "p_realised": cf.realised_probability,
                     "support_realised": cf.realised_support, **cf.proximity()})
    return pd.DataFrame(rows, columns=cols)


def figure_space(model, explanation: Explanation) -> SearchSpace:
    """The space to draw ``explanation.result`` on (:func:`causalnav.figures.search_figure`).

    Paper mode: the target's parents. Realisable mode: the behaviour grid, each behaviour
    coloured by the P and support of the state its trajectory realises.
    """
    space = search_space(model, explanation.target)
    if explanation.result.mode == "realisable" and explanation.behaviours is not None:
        return explanation.behaviours.as_space(space)
    return space


def search_overview(model, bundle: "Bundle", sample_ids: Iterable[str] | None = None, *,
                    target: str = "competence", epsilon: float = 0.9,
                    min_support: int = 5, mode: str = "realisable",
                    immutable: Iterable[str] = ()) -> "pd.DataFrame":
    """The search outcome of many samples at once (for tables: which ones can be improved).

    Runs the same search as :func:`explain_sample` without building words; one encoding
    of the bundle for all samples.

    Parameters
    ----------
    sample_ids : iterable of str, optional
        Default: every sample of the bundle, in bundle order.
    mode : {"realisable", "paper"}
    immutable : iterable of str
        Variables that may not change (as :func:`explain_sample`).

    Returns
    -------
    DataFrame
        One row per sample: ``sample_id``, ``status`` (``solved`` / ``already_high`` /
        ``no_solution``), ``changes`` (path length, NaN unless solved), ``tier``,
        ``p_start`` and ``p_solution`` (P(target = 1 | state); NaN without a solution; in
        realisable mode the realised state's).
    """
    import pandas as pd

    mode = _check_mode(mode)
    codes = model.encode(bundle)
    ids = list(codes.index) if sample_ids is None else [str(s) for s in sample_ids]
    missing = [s for s in ids if s not in codes.index]
    if missing:
        raise ConfigError(f"{len(missing)} sample id(s) not in the bundle (first: "
                          f"{missing[0]!r}); pass ids from bundle.sample_ids.")
    space = search_space(model, target)
    states = codes.loc[ids, list(space.variables)].to_numpy(dtype=int)
    rows = []
    for sid, state in zip(ids, states):
        state = tuple(int(v) for v in state)
        r = search(space, state, target=target, epsilon=float(epsilon),
                   min_support=int(min_support), immutable=tuple(immutable))
        if mode == "realisable" and r.start_probability <= epsilon:
            r = search_realisable(space, behaviour_space(model, bundle, sid), state,
                                  target=target, epsilon=float(epsilon),
                                  min_support=int(min_support), immutable=tuple(immutable))
        solved = r.status == "solved"
        rows.append({"sample_id": sid, "status": r.status,
                     "changes": len(r.path) if solved else math.nan, "tier": r.tier,
                     "p_start": float(r.start_probability),
                     "p_solution": float(r.solution_probability) if solved else math.nan})
    return pd.DataFrame(rows, columns=["sample_id", "status", "changes", "tier", "p_start",
                                       "p_solution"])


#: Which predicted-low samples a list shows: every one, or a study cell (paper §V).
CELLS = {"all": "predicted low", "H1": "H1: rated low too", "H2": "H2: rated high"}


def low_samples(predictions: "pd.DataFrame", target: str = "competence", *,
                held_out: bool = True, cell: str = "all") -> "pd.DataFrame":
    """The samples predicted low for ``target``, as the Explain page and the study pick them.

    Parameters
    ----------
    predictions : DataFrame
        :meth:`CausalModel.predict` output with a ``split`` column
        (:meth:`CausalModel.split_of`).
    target : {"competence", "intention", "both"}
        ``"both"``: predicted low on either outcome.
    held_out : bool
        Only the model's held-out samples (``split == "test"``).
    cell : {"all", "H1", "H2"}
        ``"H1"``: also rated low (the prediction is right); ``"H2"``: rated high (wrong); for
        ``"both"`` on every outcome.

    Returns
    -------
    DataFrame
        The matching rows, in the table's order, index reset.
    """
    if cell not in CELLS:
        raise ConfigError(f"cell={cell!r}: expected one of {', '.join(CELLS)}.")
    outcomes = OUTCOMES if target == "both" else (target,)
    low = (predictions[[f"{o}_pred" for o in outcomes]] == 0).any(axis=1)
    rows = predictions[low]
    if held_out:
        rows = rows[rows["split"] == "test"]
    if cell != "all":
        truth = rows[[f"{o}_true" for o in outcomes]]
        rows = rows[(truth == (0 if cell == "H1" else 1)).fillna(False).all(axis=1)]
    return rows.reset_index(drop=True)


def rank_by_search(table: "pd.DataFrame", overview: "pd.DataFrame") -> "pd.DataFrame":
    """``table`` with the search's ``status`` and ``changes`` (:func:`search_overview`),
    solved samples first, then already high, then unsolved; by sample id within each."""
    out = table.merge(overview[["sample_id", "status", "changes"]], on="sample_id",
                      how="left")
    order = {"solved": 0, "already_high": 1, "no_solution": 2}
    return out.sort_values(["status", "sample_id"],
                           key=lambda c: c.map(order) if c.name == "status" else c,
                           kind="stable").reset_index(drop=True)


def what_if(model, bundle: "Bundle", sample_id: str, state: Mapping[str, int], *,
            target: str = "competence", rotation: str = "scale") -> dict:
    """A hand-set parent state: what the model says of it, and what a robot gets that
    follows its position and rotation clusters from the sample's start.

    Parameters
    ----------
    state : mapping of str to int
        An interval per parent of the outcomes (``SearchSpace.from_model(model, "both")``'s
        variables).

    Returns
    -------
    dict
        ``set`` (:class:`causalnav.whatif.StateEvaluation` of ``state``: P per outcome and
        support) and ``trajectory`` (the :class:`~causalnav.behavior.Counterfactual` that
        follows the state's clusters; its ``realised_state`` / ``realised_probabilities`` /
        ``realised_support`` say what the model judges the trajectory by).
    """
    from .behavior import synthesize
    from .whatif import evaluate_state

    both = search_space(model, "both")
    evaluation = evaluate_state(both, state)
    behaviour = {v: int(state[v]) for v in ("robot_pos_change", "robot_rotation_change")
                 if v in state}
    cf = synthesize(model, bundle, sample_id, behaviour, target=target, rotation=rotation)
    return {"set": evaluation, "trajectory": cf}
