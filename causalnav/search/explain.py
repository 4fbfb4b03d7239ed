"""Explain one sample: search for a counterfactual and say what it means in words and units.

:func:`explain_sample` is the one entry point the CLI (``explain``, ``render``) and the
dashboard's Explain page use: it validates its arguments, encodes the sample with the
model's discretizers and runs both search modes on it. The realisable search
(:func:`causalnav.search.realisable.search_realisable`, the default ``mode``) moves only the
behaviours the robot controls and judges the state its synthesized trajectory lands in
(each candidate's trajectory checked against walls, people and kinematics unless
``feasibility="none"``); the paper's Alg. 2 (:func:`causalnav.search.bfs.search`) moves
every parent of the target, and its solution's realised state is filled in
(:func:`with_realised`). It returns an :class:`Explanation` that carries the chosen mode's
:class:`SearchResult` (both in ``by_mode``), the sample's interval codes, the model's
full-evidence prediction and the explanation in words, e.g.

* "reduce the distance to the goal by about 3.9 m over 8 s instead of 0.20 m (position
  cluster 6 → 3)"
* "rotate toward the goal by 40° instead of away by 15° (rotation cluster 8 → 4)"

Series clusters are described by their centroid's last value (the net change over the
window), quantile bins by their training range, both in metres and degrees.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING

from .._validation import Problems, check_choice, check_epsilon, check_min_support
from ..exceptions import ConfigError
from ..vocabulary import MODES, model_outcomes, target_outcomes
from .bfs import SearchSpace, search
from .feasibility import FeasibilityLimits
from .realisable import BehaviourSpace, search_realisable
from .synthesis import behaviour_checks, behaviour_space, bundle_limits, cached, check_rotation
from .trace import SearchResult
from .trajectory import frames_features, search_space
from .words import _INIT, _SHORT, _state_words, _values, _words, describe_step

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from ..data.format import Bundle
    from ..model.protocol import FittedModel


__all__ = [
    "Explanation",
    "explain_sample",
    "search_overview",
    "alternatives",
    "compare_modes",
    "figure_space",
    "low_samples",
    "rank_by_search",
    "try_state",
    "CELLS",
    "with_realised",
]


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
# The entry point
# --------------------------------------------------------------------------------------------


def _check_sample(bundle: Bundle, sample_id) -> str:
    ids = bundle.sample_ids
    sid = str(sample_id)
    if sid in set(ids):
        return sid
    close = difflib.get_close_matches(sid, ids, n=3, cutoff=0.5)
    hint = (
        f"did you mean {', '.join(repr(c) for c in close)}?"
        if close
        else f"e.g. {', '.join(repr(s) for s in ids[:3])}"
    )
    raise ConfigError(
        f"sample {sample_id!r} is not in bundle {bundle.meta.name!r} ({len(ids)} samples); {hint}",
        params=("sample_id",),
    )


def _check_mode(mode) -> str:
    return check_choice(
        "mode",
        mode,
        MODES,
        hint="'realisable' searches the behaviours the robot controls and "
        "judges the state its trajectory lands in; 'paper' is the "
        "paper's Alg. 2",
    )


def with_realised(
    result: SearchResult, space: SearchSpace, behaviours: BehaviourSpace
) -> SearchResult:
    """A paper-mode result with the realised state of its solution's trajectory filled in.

    The paper solution's position and rotation clusters are synthesized from the sample's
    start (``behaviours`` holds that trajectory's codes); the result is unchanged otherwise.
    """
    if result.mode != "paper" or result.status != "solved":
        return result
    from dataclasses import replace

    assert result.solution is not None  # a solved result has its solution
    b = tuple(
        int(result.solution.get(v, behaviours.start[k])) for k, v in enumerate(behaviours.variables)
    )
    realised = tuple(int(x) for x in behaviours.realised(space.variables)[b])
    i = sum(x * st for x, st in zip(realised, space._index.strides))
    per_target = {t: space._index.probability[t][i] for t in result.targets}
    return replace(
        result,
        realised_state=dict(zip(space.variables, realised)),
        realised_probability=min(per_target.values()),
        realised_probabilities=per_target,
        realised_support=space._index.support[i],
    )


def _search_both(
    model,
    bundle: Bundle,
    sid: str,
    space: SearchSpace,
    start: tuple,
    *,
    target: str,
    epsilon: float,
    min_support: int,
    immutable,
    last_resort,
    rotation: str,
    limits: FeasibilityLimits,
) -> tuple[dict[str, SearchResult], BehaviourSpace]:
    behaviours = behaviour_space(model, bundle, sid, rotation=rotation)
    checks = (
        None
        if limits.checks == "none"
        else behaviour_checks(model, bundle, sid, limits, rotation=rotation)
    )
    paper = search(
        space,
        start,
        target=target,
        epsilon=epsilon,
        min_support=min_support,
        immutable=immutable,
        last_resort=last_resort,
    )
    paper = with_realised(paper, space, behaviours)
    real = search_realisable(
        space,
        behaviours,
        start,
        target=target,
        epsilon=epsilon,
        min_support=min_support,
        immutable=immutable,
        paper=paper,
        checks=checks,
    )
    return {"realisable": real, "paper": paper}, behaviours


def explain_sample(
    model: FittedModel,
    bundle: Bundle,
    sample_id: str,
    *,
    target: str = "competence",
    epsilon: float = 0.9,
    min_support: int = 5,
    mode: str = "realisable",
    rotation: str = "scale",
    immutable: Iterable[str] = (),
    last_resort: Iterable[str] = ("initial_robot_rotation",),
    feasibility: str | FeasibilityLimits = "all",
) -> Explanation:
    """Search a counterfactual for one sample and explain it in words and units.

    Parameters
    ----------
    model : CausalModel
        Fitted (or loaded with :func:`causalnav.load_model`).
    bundle : Bundle
        Holds the sample.
    sample_id : str
    target : str
        An outcome of the model, a comma-separated set of them that must all succeed, or
        ``"both"`` (competence and intention).
    epsilon : float, default 0.9
        Success threshold, strictly between 0 and 1 (success is ``P > epsilon``).
    min_support : int, default 5
        A state is considered only if its training count is ``> min_support``.
    mode : {"realisable", "paper"}, default "realisable"
        ``"realisable"``: :func:`causalnav.search.realisable.search_realisable` (the behaviours the
        robot controls, judged by the state the synthesized trajectory lands in);
        ``"paper"``: the paper's Alg. 2 (:func:`causalnav.search.bfs.search`). Both are
        run; ``Explanation.by_mode`` holds both, ``result`` the chosen one.
    rotation : {"scale", "clip"}, default "scale"
        The synthesis' rotation rule (:func:`causalnav.search.synthesis.synthesize`).
    immutable, last_resort : iterable of str
        As in :func:`causalnav.search.bfs.search` (``last_resort`` is paper mode only).
    feasibility : {"all", "map", "none"} or FeasibilityLimits, default "all"
        Realisable mode: check each candidate's trajectory against walls (``"map"``), and
        people and kinematics too (``"all"``), repairing clearance failures, before it is
        accepted (:mod:`causalnav.search.feasibility`); the limits come from the bundle
        (:func:`causalnav.search.feasibility.feasibility_limits`) unless given whole.
        Paper mode is never checked.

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
    problems = Problems("cannot explain")
    outcomes = model_outcomes(model)
    problems.check(target_outcomes, target, outcomes)
    problems.check(check_epsilon, epsilon)
    problems.check(check_min_support, min_support)
    problems.check(_check_mode, mode)
    problems.check(check_rotation, rotation)
    sid = problems.check(_check_sample, bundle, sample_id)
    limits = (
        feasibility
        if isinstance(feasibility, FeasibilityLimits)
        else problems.check(bundle_limits, model, bundle, feasibility)
    )
    problems.raise_if_any()

    frames = bundle.sample(sid)
    declared = {r.name: float(r.high_threshold) for r in bundle.declared_ratings}
    feats = frames_features(
        frames,
        window_s=bundle.meta.window_s,
        n_steps=int(model.n_steps),
        high_threshold=bundle.meta.high_threshold,
        ratings={o: declared[o] for o in outcomes if o in declared},
    )
    codes = model.encode(feats)
    start_all = {v: int(codes[v].iloc[0]) for v in codes.columns if v not in outcomes}
    space = search_space(model, target)
    start = tuple(start_all[v] for v in space.variables)
    by_mode, behaviours = _search_both(
        model,
        bundle,
        sid,
        space,
        start,
        target=target,
        epsilon=float(epsilon),
        min_support=int(min_support),
        immutable=immutable,
        last_resort=last_resort,
        rotation=rotation,
        limits=limits,
    )
    result = by_mode[mode]
    prediction = {o: float(model.predict_proba(feats, o)[0]) for o in outcomes}
    observed = {
        o: float(feats.outcomes[o][0]) if o in feats.outcomes else float("nan") for o in outcomes
    }
    split = str(model.split_of([sid])[0])
    theta0 = float(feats.scalars[_INIT][0])
    words = _words(model, result, sid, prediction, observed, split, theta0)
    steps = tuple(describe_step(model, result, k) for k in range(len(result.path)))
    return Explanation(
        sample_id=sid,
        participant_id=str(feats.participant_ids[0]),
        split=split,
        target=target,
        result=result,
        start=MappingProxyType(start_all),
        prediction=MappingProxyType(prediction),
        observed=MappingProxyType(observed),
        words=words,
        step_words=steps,
        mode=mode,
        by_mode=MappingProxyType(by_mode),
        behaviours=behaviours,
    )


def compare_modes(explanation: Explanation) -> pd.DataFrame:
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
        rows.append(
            {
                "mode": mode,
                "status": r.status,
                "changes": len(r.path) if solved else None,
                "searched": _state_words(r.variables, r.solution_state) if solved else "",
                "p_searched": r.solution_probability,
                "realised": ""
                if real is None
                else _state_words(r.state_variables, _values(real, r)),
                "p_realised": r.realised_probability,
                "support_realised": r.realised_support,
                "valid": bool(
                    solved
                    and r.realised_probability is not None
                    and r.realised_probability > r.epsilon
                    and r.realised_support is not None
                    and r.realised_support > r.min_support
                ),
            }
        )
    table = pd.DataFrame(
        rows,
        columns=[
            "mode",
            "status",
            "changes",
            "searched",
            "p_searched",
            "realised",
            "p_realised",
            "support_realised",
            "valid",
        ],
    )
    # counts stay integers with a gap where there is none (not 8.0 beside NaN)
    return table.astype({"changes": "Int64", "support_realised": "Int64"})


def alternatives(model, bundle: Bundle, explanation: Explanation) -> pd.DataFrame:
    """Every minimal-change solution of an explanation, with P, support and proximity.

    :func:`causalnav.search.whatif.minimal_solutions` lists the solutions with as few changes as the
    one found (frozen variables -- ``immutable`` -- never change); each is synthesized from
    the sample's start and judged by the state its trajectory lands in.

    Returns
    -------
    DataFrame
        One row per solution, the search's own first: ``changes`` (in words), ``searched``
        (the state or behaviour), ``realised`` (the trajectory's state), ``p_realised``,
        ``support_realised``, ``mean_m`` / ``max_m`` (robot displacement from the original,
        metres), ``mean_deg`` / ``max_deg`` (heading change, degrees), ``feasibility`` (the
        trajectory's checks in words, repaired where it can be; empty in paper mode). Empty
        unless solved.
    """
    import pandas as pd

    from .synthesis import synthesize
    from .whatif import minimal_solutions

    r = explanation.result
    cols = [
        "changes",
        "searched",
        "realised",
        "p_realised",
        "support_realised",
        "mean_m",
        "max_m",
        "mean_deg",
        "max_deg",
        "feasibility",
    ]
    limits = None if r.feasibility is None else FeasibilityLimits.from_dict(r.feasibility)
    space = search_space(model, explanation.target)
    rows = []
    for state in minimal_solutions(r, space, explanation.behaviours):
        sol = dict(zip(r.variables, state))
        cf = synthesize(
            model,
            bundle,
            explanation.sample_id,
            sol,
            target=explanation.target,
            rotation=explanation.behaviours.rotation
            if explanation.behaviours is not None
            else "scale",
            feasibility=limits,
        )
        changes = ", ".join(
            f"{_SHORT.get(v, v)} {r.start[v]} → {sol[v]}"
            for v in r.variables
            if sol[v] != r.start[v]
        )
        rows.append(
            {
                "changes": changes,
                "searched": _state_words(r.variables, state),
                "realised": _state_words(
                    space.variables, tuple(cf.realised_state[v] for v in space.variables)
                ),
                "p_realised": cf.realised_probability,
                "support_realised": cf.realised_support,
                **cf.proximity(),
                "feasibility": ("" if cf.feasibility is None else cf.feasibility.describe()),
            }
        )
    return pd.DataFrame(rows, columns=cols).astype({"support_realised": "Int64"})


def figure_space(model, explanation: Explanation) -> SearchSpace:
    """The space to draw ``explanation.result`` on (:func:`causalnav.figures.search_figure`).

    Paper mode: the target's parents. Realisable mode: the behaviour grid, each behaviour
    coloured by the P and support of the state its trajectory realises.
    """
    space = search_space(model, explanation.target)
    if explanation.result.mode == "realisable" and explanation.behaviours is not None:
        return explanation.behaviours.as_space(space)
    return space


def search_overview(
    model,
    bundle: Bundle,
    sample_ids: Iterable[str] | None = None,
    *,
    target: str = "competence",
    epsilon: float = 0.9,
    min_support: int = 5,
    mode: str = "realisable",
    immutable: Iterable[str] = (),
    feasibility: str | FeasibilityLimits = "all",
) -> pd.DataFrame:
    """The search outcome of many samples at once (for tables: which ones can be improved).

    The searches of :func:`explain_sample` with its default rotation rule and
    ``last_resort``, without words or the paper solution's realised state; one encoding of
    the bundle for all samples. Every sample gets the paper's Alg. 2; in realisable mode a
    sample whose own state has ``P(target = 1) <= epsilon`` then gets the realisable search,
    whose result is the row.

    Parameters
    ----------
    sample_ids : iterable of str, optional
        Default: every sample of the bundle, in bundle order.
    mode : {"realisable", "paper"}
    immutable : iterable of str
        Variables that may not change (as :func:`explain_sample`).
    feasibility : {"all", "map", "none"} or FeasibilityLimits
        As :func:`explain_sample`.

    Returns
    -------
    DataFrame
        One row per sample: ``sample_id``, ``status`` (``solved`` / ``already_high`` /
        ``no_solution``), ``changes`` (path length, an integer; missing -- ``pd.NA`` -- unless
        solved), ``tier``, ``p_start`` and ``p_solution`` (P(target = 1 | state); NaN without a
        solution; in realisable mode the realised state's).
    """
    import pandas as pd

    mode = _check_mode(mode)
    limits = (
        feasibility
        if isinstance(feasibility, FeasibilityLimits)
        else bundle_limits(model, bundle, feasibility)
    )
    codes = cached(model, bundle, ("codes",), lambda: model.encode(bundle))
    ids = list(codes.index) if sample_ids is None else [str(s) for s in sample_ids]
    missing = [s for s in ids if s not in codes.index]
    if missing:
        raise ConfigError(
            f"{len(missing)} sample id(s) not in the bundle (first: "
            f"{missing[0]!r}); pass ids from bundle.sample_ids."
        )
    space = search_space(model, target)
    states = codes.loc[ids, list(space.variables)].to_numpy(dtype=int)
    rows = []
    for sid, state in zip(ids, states):
        state = tuple(int(v) for v in state)
        r = search(
            space,
            state,
            target=target,
            epsilon=float(epsilon),
            min_support=int(min_support),
            immutable=tuple(immutable),
        )
        if mode == "realisable" and r.start_probability <= epsilon:
            checks = (
                None if limits.checks == "none" else behaviour_checks(model, bundle, sid, limits)
            )
            r = search_realisable(
                space,
                behaviour_space(model, bundle, sid),
                state,
                target=target,
                epsilon=float(epsilon),
                min_support=int(min_support),
                immutable=tuple(immutable),
                checks=checks,
            )
        solved = r.status == "solved"
        rows.append(
            {
                "sample_id": sid,
                "status": r.status,
                "changes": len(r.path) if solved else pd.NA,
                "tier": r.tier,
                "p_start": float(r.start_probability),
                "p_solution": (
                    float(r.solution_probability)
                    if solved and r.solution_probability is not None
                    else math.nan
                ),
            }
        )
    table = pd.DataFrame(
        rows, columns=["sample_id", "status", "changes", "tier", "p_start", "p_solution"]
    )
    return table.astype({"changes": "Int64"})


#: Which predicted-low samples a list shows: every one, or a study cell (paper §V).
CELLS = {"all": "predicted low", "H1": "H1: rated low too", "H2": "H2: rated high"}


def low_samples(
    predictions: pd.DataFrame,
    target: str = "competence",
    *,
    held_out: bool = True,
    cell: str = "all",
) -> pd.DataFrame:
    """The samples predicted low for ``target``, as the Explain page and the study pick them.

    Parameters
    ----------
    predictions : DataFrame
        :meth:`CausalModel.predict` output with a ``split`` column
        (:meth:`CausalModel.split_of`).
    target : str
        An outcome, a comma-separated set of them or ``"both"`` (competence and
        intention): predicted low on any of them.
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
    check_choice("cell", cell, CELLS)
    outcomes = target_outcomes(target)
    low = (predictions[[f"{o}_pred" for o in outcomes]] == 0).any(axis=1)
    rows = predictions[low]
    if held_out:
        rows = rows[rows["split"] == "test"]
    if cell != "all":
        truth = rows[[f"{o}_true" for o in outcomes]]
        rows = rows[(truth == (0 if cell == "H1" else 1)).fillna(False).all(axis=1)]
    return rows.reset_index(drop=True)


def rank_by_search(table: pd.DataFrame, overview: pd.DataFrame) -> pd.DataFrame:
    """``table`` with the search's ``status`` and ``changes`` (:func:`search_overview`),
    solved samples first, then already high, then unsolved; by sample id within each."""
    out = table.merge(overview[["sample_id", "status", "changes"]], on="sample_id", how="left")
    order = {"solved": 0, "already_high": 1, "no_solution": 2}
    return out.sort_values(
        ["status", "sample_id"],
        key=lambda c: c.map(order) if c.name == "status" else c,
        kind="stable",
    ).reset_index(drop=True)


def try_state(
    model,
    bundle: Bundle,
    sample_id: str,
    state: Mapping[str, int],
    *,
    target: str = "competence",
    rotation: str = "scale",
) -> dict:
    """A hand-set parent state: what the model says of it, and what a robot gets that
    follows its position and rotation clusters from the sample's start.

    The Explain page's what-if editor. Formerly ``what_if``, a name that clashed with the
    module :mod:`causalnav.search.whatif` (whose
    :func:`~causalnav.search.whatif.evaluate_state` it calls; CHANGELOG.md).

    Parameters
    ----------
    state : mapping of str to int
        An interval per parent of the outcomes (``SearchSpace.from_model(model, "both")``'s
        variables).

    Returns
    -------
    dict
        ``set`` (:class:`causalnav.search.whatif.StateEvaluation` of ``state``: P per outcome and
        support) and ``trajectory`` (the :class:`~causalnav.search.trajectory.Counterfactual` that
        follows the state's clusters; its ``realised_state`` / ``realised_probabilities`` /
        ``realised_support`` say what the model judges the trajectory by).
    """
    from .synthesis import synthesize
    from .whatif import evaluate_state

    both = search_space(model, "both")
    evaluation = evaluate_state(both, state)
    behaviour = {
        v: int(state[v]) for v in ("robot_pos_change", "robot_rotation_change") if v in state
    }
    cf = synthesize(model, bundle, sample_id, behaviour, target=target, rotation=rotation)
    return {"set": evaluation, "trajectory": cf}
