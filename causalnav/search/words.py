"""Explanations in words and units: changes, steps, trace events."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

from .trace import SearchResult

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd


__all__ = [
    "describe_change",
    "describe_step",
    "describe_event",
    "trace_table",
]


_POS, _ROT = "robot_pos_change", "robot_rotation_change"
_TOT, _INIT = "total_robot_rotation", "initial_robot_rotation"
_LABEL = {
    _POS: "position cluster",
    _ROT: "rotation cluster",
    _TOT: "total-rotation interval",
    _INIT: "initial-rotation interval",
    "human_pos_change": "follower cluster",
}
_SHORT = {_POS: "position", _ROT: "rotation", _TOT: "total rotation", _INIT: "initial rotation"}
_STILL_M = 0.05  # |net change| below this counts as keeping the distance (metres)
_STILL_DEG = 2.0  # ... as keeping the orientation (degrees)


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


def describe_change(
    model, variable: str, before: int, after: int, *, theta0: float | None = None
) -> str:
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
            text += (
                f"; the robot starts only {_deg(theta0)} off the goal, so it can turn at "
                f"most that far toward it"
            )
        return text
    if variable in (_TOT, _INIT):
        more = "less" if after < before else "more"
        what = (
            "misaligned to the goal in total over the window"
            if variable == _TOT
            else "misaligned to the goal at the start"
        )
        q = "summed misalignment" if variable == _TOT else "initial misalignment"
        text = (
            f"be {more} {what}: {q} {disc.describe_interval(variable, after)} instead of "
            f"{disc.describe_interval(variable, before)} {arrow}"
        )
        if variable == _INIT:
            text += (
                "; this changes the situation the robot starts in, not only its "
                "behaviour (the search's last resort)"
            )
        return text
    return (
        f"{variable}: {disc.describe_interval(variable, after)} instead of "
        f"{disc.describe_interval(variable, before)} {arrow}"
    )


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
    where = (
        ""
        if step.realised is None
        else f" → realises {_state_words(result.state_variables, step.realised)}"
    )
    return (
        f"{k + 1}. {step.variable} {step.from_} → {step.to} ({meaning}){where}: "
        f"{_p(result, step.probability, step.probabilities)}, support {step.support}"
    )


def _words(
    model,
    result: SearchResult,
    sample_id: str,
    prediction: Mapping[str, float],
    observed: Mapping[str, float],
    split: str,
    theta0: float,
) -> tuple[str, ...]:
    eps, m = result.epsilon, result.min_support
    targets = result.targets
    tname = " and ".join(targets)
    pred = ", ".join(
        f"{o} {'high' if prediction[o] >= 0.5 else 'low'} (P = {prediction[o]:.2f}"
        + (
            ""
            if math.isnan(observed.get(o, math.nan))
            else f", rated {'high' if observed[o] >= 0.5 else 'low'}"
        )
        + ")"
        for o in targets
    )
    where = {"test": "held-out", "train": "training"}.get(split, "not used in training")
    words = [
        f"Sample {sample_id} ({where} sample): the model predicts {pred} from all "
        "observed variables, including the follower's motion."
    ]
    own = (
        result.start_state
        if result.sample_state is None
        else tuple(result.sample_state[v] for v in result.state_variables)
    )
    words.append(
        f"From the robot's behaviour alone "
        f"({_state_words(result.state_variables or result.variables, own)}"
        f"; support {result.start_support}): "
        f"{_p(result, result.start_probability, result.start_probabilities)}."
    )
    if result.status == "already_high":
        words.append(
            f"That is above ε = {eps:g} already: the model expects the behaviour to be "
            f"perceived as high in {tname}; nothing needs to change."
        )
        return tuple(words)
    if result.status == "solved":
        sol = result.solution
        assert sol is not None  # solved
        changes = [v for v in result.variables if sol[v] != result.start[v]]
        words.append(
            f"To be perceived as high in {tname} (P > {eps:g}, support > {m}), the robot should:"
        )
        for v in sorted(changes, key=lambda v: list(_LABEL).index(v) if v in _LABEL else 9):
            words.append("- " + describe_change(model, v, result.start[v], sol[v], theta0=theta0))
        n = len(result.path)
        found = (
            f"found after {n} single-interval step{'s' if n != 1 else ''}, "
            f"{result.expanded} {'behaviours' if result.mode == 'realisable' else 'states'}"
            " expanded"
        )
        if result.mode == "realisable":
            # a solved realisable search judged its solution by the realised state
            assert result.realised_state is not None and result.realised_probability is not None
            words.append(
                f"The trajectory that does this from the sample's own start lands in "
                f"{_state_words(result.state_variables, _values(result.realised_state, result))}"
                f", where the model expects "
                f"{_p(result, result.realised_probability, result.realised_probabilities)} "
                f"(support {result.realised_support}); {found}."
            )
            words.extend(_feasibility_words(result))
        else:
            assert result.solution_probability is not None  # solved
            words.append(
                f"The model then expects "
                f"{_p(result, result.solution_probability, result.solution_probabilities)} "
                f"(support {result.path[-1].support}); found in tier {result.tier} after "
                f"{n} single-interval step{'s' if n != 1 else ''}, {result.expanded} states "
                "expanded."
            )
            if result.realised_state is not None and result.realised_state != result.solution:
                assert result.realised_probability is not None  # set with realised_state
                realised = _state_words(
                    result.state_variables, _values(result.realised_state, result)
                )
                words.append(
                    "The paper's search sets every parent as if the robot could; the "
                    "trajectory that follows its clusters from this start lands in "
                    f"{realised} instead: "
                    f"{_p(result, result.realised_probability, result.realised_probabilities)}"
                    f", support {result.realised_support}."
                )
        return tuple(words)
    # no solution
    c = result.certificate
    assert c is not None  # an unsolved search says why
    if result.mode == "realisable":
        n_b = c.n_states
        if c.binding == "feasibility":
            checks = ", ".join(f"{k} {n}" for k, n in (c.infeasible_checks or {}).items())
            words.append(
                f"No feasible behaviour reaches P > ε = {eps:g}: {c.n_infeasible} "
                f"behaviour(s) land in an approved state (P > ε, support > m = {m}), "
                "but each trajectory breaks a feasibility check and no repair keeps "
                f"it clear (first failed check: {checks}). Relax the limits "
                "(--clearance, --max-speed, ...) or see each one in the trace."
            )
        elif c.binding == "epsilon":
            words.append(
                f"No behaviour reaches P > ε = {eps:g}: none of the {n_b} behaviours "
                "the robot controls (position x rotation clusters), synthesized from "
                "this sample's start, lands in a state above ε. Only a lower ε can "
                "give a solution."
            )
        else:
            words.append(
                f"No supported behaviour reaches P > ε = {eps:g}: {c.n_above_epsilon}"
                f" of the {n_b} behaviours the robot controls land in a state above ε,"
                f" but each such state has support ≤ m = {m} (seen ≤ {m} times in "
                "training). A lower m (or more data) can give a solution."
            )
        if c.needs_better_start:
            p = c.paper_solution
            assert p is not None and result.sample_state is not None  # set with the flag
            words.append(
                "The paper's search finds a solution only by changing the initial "
                f"misalignment (initial rotation {result.sample_state.get(_INIT)} → "
                f"{p.get(_INIT)}): it would need a better-aligned start, which no "
                "behaviour from this start can give."
            )
        elif c.paper_solution is not None:
            words.append(
                "The paper's search finds a state above ε, but no trajectory from "
                "this start lands in it (the summed misalignment follows from the "
                "start and the rotation)."
            )
    elif c.binding == "epsilon":
        words.append(
            f"No behaviour reaches P > ε = {eps:g}: none of the {c.n_states} states "
            "the search may vary has a probability above ε, whatever its support. "
            "Only a lower ε can give a solution."
        )
    else:
        words.append(
            f"No supported behaviour reaches P > ε = {eps:g}: {c.n_above_epsilon} of "
            f"the {c.n_states} states the search may vary are above ε, but each has "
            f"support ≤ m = {m} (seen ≤ {m} times in training) or is reachable only "
            f"through such states ({c.n_above_epsilon_supported} of them have "
            "support > m). A lower m (or more data) can give a solution."
        )
    if result.mode != "realisable":
        for s in c.tiers:
            words.append(
                f"Tier {s.tier} (varying "
                f"{', '.join(_SHORT.get(v, v) for v in s.mutable)}): {s.expanded} "
                f"states expanded, {s.reachable} supported states reached, "
                f"{s.low_support} rejected for support ≤ {m}."
            )
    if c.best_candidates:
        words.append("Best candidates that failed:")
        for k in c.best_candidates:
            diff = [
                f"{_SHORT.get(v, v)} {result.start[v]} → {i}"
                for v, i in zip(result.variables, k.state)
                if i != result.start[v]
            ]
            why = {"below_epsilon": "below ε", "infeasible": "infeasible"}.get(
                k.verdict, f"support ≤ {m}"
            )
            words.append(
                f"- {', '.join(diff) or 'the start'}: P = {k.probability:.2f}, "
                f"support {k.support} ({why})"
            )
    return tuple(words)


def _feasibility_words(result: SearchResult) -> list[str]:
    """The accepted trajectory's feasibility and the candidates it rejected, in words."""
    f = result.solution_feasibility
    if f is None:
        return []
    out = [f"Feasibility: the trajectory {f.describe()}."]
    if result.n_infeasible:
        n = result.n_infeasible
        out.append(
            f"{n} nearer behaviour{'s' if n != 1 else ''} landing in an approved state "
            f"{'were' if n != 1 else 'was'} rejected as infeasible (see the trace)."
        )
    return out


def _values(state: Mapping[str, int], result: SearchResult) -> tuple[int, ...]:
    return tuple(state[v] for v in result.state_variables)


def trace_table(result: SearchResult, step: int | None = None) -> pd.DataFrame:
    """The first ``step`` trace events (default all) as a table, one row per event.

    Columns: ``event`` (1-based), ``kind``, ``tier``, ``state``, ``change``, ``realised``
    (realisable mode: the state the behaviour lands in), ``P``, ``support``, ``verdict``,
    ``check`` (realisable mode with feasibility checks: why an ``infeasible`` behaviour was
    rejected -- the check, the time and the value -- or that an accepted one passes, after a
    repair where one was needed).
    """
    import pandas as pd

    events = result.trace if step is None else result.trace[:step]
    rows = [
        {
            "event": i + 1,
            "kind": e.kind,
            "tier": e.tier,
            "state": str(e.state),
            "change": "" if e.variable is None else f"{e.variable} {e.delta:+d}",
            "realised": "" if e.realised is None else str(e.realised),
            "P": e.probability,
            "support": e.support,
            "verdict": e.verdict,
            "check": "" if e.feasibility is None else e.feasibility.describe(),
        }
        for i, e in enumerate(events)
    ]
    table = pd.DataFrame(
        rows,
        columns=[
            "event",
            "kind",
            "tier",
            "state",
            "change",
            "realised",
            "P",
            "support",
            "verdict",
            "check",
        ],
    )
    return table.astype({"event": "Int64", "support": "Int64"})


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
        return (
            f"expand {what} {e.state} (tier {e.tier}); frontier "
            f"{len(replay.frontier)}, visited {len(replay.visited)}."
        )
    p = "–" if e.probability is None else f"{e.probability:.3f}"
    lands = "" if e.realised is None else f", realises {e.realised}"
    checked = "" if e.feasibility is None else f" ({e.feasibility.describe()})"
    assert e.verdict is not None  # every neighbour has one
    return (
        f"neighbour {e.state} ({e.variable} {e.delta:+d}{lands}): P = {p}, "
        f"support {e.support} → {e.verdict.replace('_', ' ')}{checked}."
    )
