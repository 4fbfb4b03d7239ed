"""Realisable counterfactual search (beyond the paper; the default mode; docs/counterfactuals.md).

The paper's Alg. 2 (:func:`causalnav.search.bfs.search`) moves every parent of the target,
``total_robot_rotation`` and ``initial_robot_rotation`` included, as if the robot could set
them. But the first follows from the start misalignment and the rotation series, and the
second is where the robot starts. The realisable search moves only what the robot controls
and judges what it really gets:

1. A **behaviour** is a (``robot_pos_change``, ``robot_rotation_change``) cluster pair: the
   centroids the counterfactual robot follows. Moves change one of them by ±1, in the order
   of Alg. 2 (position, then rotation; -1 before +1), breadth first from the sample's own
   clusters.
2. Each behaviour is synthesized from the sample's own start
   (:func:`causalnav.search.synthesis.behaviour_space`) and its Tbl. 1 features are recomputed and
   encoded by the model: the **realised state** (every parent of the target).
3. The first behaviour in BFS order whose realised state has ``P(target = 1) > epsilon`` and
   support ``> min_support`` (every target for ``"both"``) is the solution. The behaviour
   space has at most ``K_pos * K_rot`` points, so every behaviour is expanded: one whose
   realised state has low support is not accepted but is expanded (a behaviour can always be
   performed; only the state it lands in needs training evidence).
4. No solution: the certificate names the binding threshold; a paper-mode solution that
   changes ``initial_robot_rotation`` is reported as needing a better-aligned start.

``"already_high"`` is judged, as in Alg. 2, by the sample's own state: what the robot did.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from .._validation import check_epsilon, check_min_support
from ..exceptions import ConfigError
from .bfs import (
    _N_CANDIDATES,
    NEIGHBOUR_ORDER,
    SearchSpace,
    _check_names,
    _check_start,
    _check_target,
    _trace_event,
    generic_bfs,
)
from .trace import Candidate, NoSolutionCertificate, PathStep, SearchResult, TierSummary

__all__ = [
    "BEHAVIOUR_VARIABLES",
    "BehaviourSpace",
    "search_realisable",
]


#: The variables a behaviour sets, in neighbour order (a subset of Alg. 2's order).
BEHAVIOUR_VARIABLES = tuple(
    v for v in NEIGHBOUR_ORDER if v in ("robot_pos_change", "robot_rotation_change")
)


@dataclass(frozen=True, eq=False)
class BehaviourSpace:
    """Every behaviour of one sample and the interval codes its trajectory realises.

    Parameters
    ----------
    sample_id : str
    variables : tuple of str
        :data:`BEHAVIOUR_VARIABLES`, the axes of every table.
    cardinality : tuple of int
        ``(K_pos, K_rot)``.
    start : tuple of int
        The sample's own clusters.
    codes : mapping of str to ndarray of int, shape ``cardinality``
        Per model variable (outcomes excluded): the interval code of the trajectory
        synthesized for each behaviour.
    rotation : str
        The synthesis' rotation rule.
    sample_codes : mapping of str to int
        The sample's own interval codes.
    """

    sample_id: str
    variables: tuple[str, ...]
    cardinality: tuple[int, ...]
    start: tuple[int, ...]
    codes: Mapping[str, np.ndarray]
    rotation: str = "scale"
    sample_codes: Mapping[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        shape = tuple(int(c) for c in self.cardinality)
        if len(shape) != len(self.variables) or len(self.start) != len(shape):
            raise ConfigError(
                f"BehaviourSpace: {len(self.variables)} variables, cardinality "
                f"{self.cardinality!r}, start {self.start!r}: expected one entry "
                "per behaviour variable."
            )
        tables = {}
        for v, c in self.codes.items():
            a = np.array(c, dtype=np.int64)
            if a.shape != shape:
                raise ConfigError(
                    f"BehaviourSpace codes[{v!r}] has shape {a.shape}: expected "
                    f"{shape} (one code per behaviour)."
                )
            a.flags.writeable = False
            tables[str(v)] = a
        object.__setattr__(self, "cardinality", shape)
        object.__setattr__(self, "start", tuple(int(x) for x in self.start))
        object.__setattr__(self, "codes", MappingProxyType(tables))
        object.__setattr__(self, "sample_codes", MappingProxyType(dict(self.sample_codes)))

    def realised(self, variables: Sequence[str]) -> np.ndarray:
        """Realised states over ``variables``: int array of shape ``cardinality + (n,)``."""
        missing = [v for v in variables if v not in self.codes]
        if missing:
            raise ConfigError(
                f"the behaviour space has no codes for {missing}; expected some "
                f"of {list(self.codes)}."
            )
        return np.stack([self.codes[v] for v in variables], axis=-1)

    def as_space(self, space: SearchSpace) -> SearchSpace:
        """The behaviour grid as a :class:`SearchSpace`: each behaviour's realised P, support.

        For figures (the search drawn on the behaviour grid) and tables.
        """
        flat = _flat(space, self.realised(space.variables))
        return SearchSpace(
            self.variables,
            self.cardinality,
            {t: np.asarray(p, float).ravel()[flat] for t, p in space.probability.items()},
            space.support.ravel()[flat],
        )


def _flat(space: SearchSpace, states: np.ndarray) -> np.ndarray:
    return (states * np.asarray(space._index.strides)).sum(axis=-1)


def search_realisable(
    space: SearchSpace,
    behaviours: BehaviourSpace,
    start: Mapping[str, int] | Sequence[int],
    *,
    target: str,
    epsilon: float = 0.9,
    min_support: int = 5,
    immutable: Iterable[str] = (),
    paper: SearchResult | None = None,
    checks: Any = None,
) -> SearchResult:
    """The nearest behaviour whose synthesized trajectory the model expects to succeed.

    Parameters
    ----------
    space : SearchSpace
        The target's parents (``SearchSpace.from_model(model, target)``).
    behaviours : BehaviourSpace
        The sample's behaviours and their realised codes.
    start : mapping or sequence of int
        The sample's own state over ``space.variables``.
    target, epsilon, min_support
        As :func:`causalnav.search.bfs.search`.
    immutable : iterable of str
        Variables that may not change: a behaviour variable is never moved; any other parent
        (``total_robot_rotation``, ``initial_robot_rotation``) must come out of the
        trajectory at the sample's own interval for a behaviour to be accepted.
    paper : SearchResult, optional
        The paper-mode result for the same sample, for the certificate's
        ``needs_better_start``.
    checks : BehaviourChecks, optional (duck-typed: ``feasibility[b]`` and ``repaired(b)``)
        The feasibility of every behaviour (:func:`causalnav.search.synthesis.behaviour_checks`).
        A behaviour whose realised state is approved but whose trajectory fails a check is
        repaired when it fails only on clearance, else rejected with the verdict
        ``"infeasible"`` (the event's ``feasibility`` says which check, when and by how
        much), and the search goes on. None: no checks (the paper's synthesis as is).

    Returns
    -------
    SearchResult
        ``mode="realisable"``: states are behaviours over ``behaviours.variables``; trace
        events and path steps carry their realised states; ``realised_*`` describe the
        solution's.

    Examples
    --------
    Two clusters each, one parent table (hand-made): behaviour (1, 0) realises a state
    with P = 0.95 and support 9.

    >>> import numpy as np
    >>> space = SearchSpace(("robot_pos_change", "robot_rotation_change"), (2, 2),
    ...                     {"competence": np.array([[0.2, 0.5], [0.95, 0.3]])},
    ...                     np.array([[10, 10], [9, 10]]))
    >>> b = BehaviourSpace("s", ("robot_pos_change", "robot_rotation_change"), (2, 2),
    ...                    (0, 0), {"robot_pos_change": [[0, 0], [1, 1]],
    ...                             "robot_rotation_change": [[0, 1], [0, 1]]})
    >>> r = search_realisable(space, b, (0, 0), target="competence")
    >>> r.status, r.solution, r.realised_probability
    ('solved', {'robot_pos_change': 1, 'robot_rotation_change': 0}, 0.95)
    """
    targets = _check_target(space, target)
    epsilon = check_epsilon(epsilon)
    min_support = check_min_support(min_support)
    start_state = _check_start(space, start)
    immutable = _check_names(immutable, "immutable")

    index = space._index
    crit, sup = index.criterion_for(targets), index.support
    start_i = sum(i * s for i, s in zip(start_state, index.strides))
    realised = behaviours.realised(space.variables)
    flat = _flat(space, realised)
    shape = behaviours.cardinality
    bvars = behaviours.variables
    # behaviour -> (realised state, flat index of it), as lists for the inner loop
    r_state = {b: tuple(int(x) for x in realised[b]) for b in np.ndindex(*shape)}
    r_flat = {b: int(flat[b]) for b in np.ndindex(*shape)}

    def per_target(i: int) -> dict:
        return {t: index.probability[t][i] for t in targets}

    common = dict(
        target=target,
        targets=targets,
        epsilon=epsilon,
        min_support=min_support,
        variables=bvars,
        start=dict(zip(bvars, behaviours.start)),
        start_probability=crit[start_i],
        start_probabilities=per_target(start_i),
        start_support=sup[start_i],
        immutable=immutable,
        last_resort=(),
        mode="realisable",
        state_variables=space.variables,
        sample_state=dict(zip(space.variables, start_state)),
        feasibility=None if checks is None else checks.limits.to_dict(),
    )
    if crit[start_i] > epsilon:
        return SearchResult(
            status="already_high",
            solution=None,
            solution_probability=None,
            solution_probabilities=None,
            tier=None,
            path=(),
            expanded=0,
            trace=(),
            certificate=None,
            **common,
        )

    mutable = [v for v in bvars if v not in immutable]
    moves = [(bvars.index(v), shape[bvars.index(v)] - 1) for v in mutable]

    def neighbours(b):
        for k, top in moves:
            x = b[k]
            if x > 0:
                yield (k, -1), b[:k] + (x - 1,) + b[k + 1 :]
            if x < top:
                yield (k, 1), b[:k] + (x + 1,) + b[k + 1 :]

    # a frozen variable the robot does not set directly (total or initial rotation) must
    # come out of the trajectory unchanged
    held = [
        (k, start_state[k])
        for k, v in enumerate(space.variables)
        if v in immutable and v not in bvars
    ]

    def approved(state: tuple) -> bool:
        i = sum(x * st for x, st in zip(state, index.strides))
        return crit[i] > epsilon and sup[i] > min_support and all(state[k] == x for k, x in held)

    judged: dict = {}  # behaviour -> (Feasibility, realised state) for approved behaviours

    def good(b) -> bool:
        if not approved(r_state[b]):
            return False
        if checks is None:
            return True
        f = checks.feasibility[b]
        state = r_state[b]
        if not f.ok:
            fixed = checks.repaired(b)
            if fixed is not None:
                f, codes = fixed
                state = tuple(codes[v] for v in space.variables)
        judged[b] = (f, state)
        return f.ok and approved(state)

    trace: list = []
    parents: dict = {}
    low: set = set()
    expanded = 0
    found = None
    for ev in generic_bfs(behaviours.start, neighbours, is_goal=good):
        if ev[0] == "expand":
            b = ev[1]
            i = r_flat[b]
            expanded += 1
            trace.append(
                _trace_event(
                    "expand", 1, b, None, None, None, crit[i], sup[i], None, ev[2], r_state[b]
                )
            )
            continue
        _, b, child, (k, delta), outcome = ev
        i = r_flat[child]
        if outcome == "seen":
            trace.append(
                _trace_event(
                    "neighbour",
                    1,
                    child,
                    b,
                    bvars[k],
                    delta,
                    None,
                    sup[i],
                    "already_seen",
                    None,
                    r_state[child],
                )
            )
            continue
        parents[child] = (b, k, delta)
        feas = judged.get(child, (None,))[0]
        if outcome == "goal":
            verdict, found = "accepted", child
            r_state[child] = judged.get(child, (None, r_state[child]))[1]
            r_flat[child] = sum(x * st for x, st in zip(r_state[child], index.strides))
        elif feas is not None:
            verdict = "infeasible"
        elif crit[i] > epsilon:
            verdict = "support_le_m"
            low.add(child)
        else:
            verdict = "below_epsilon"
        trace.append(
            _trace_event(
                "neighbour",
                1,
                child,
                b,
                bvars[k],
                delta,
                crit[i],
                sup[i],
                verdict,
                None,
                r_state[child],
                feas,
            )
        )
    n_infeasible = sum(1 for f, _ in judged.values() if not f.ok)
    n_repaired = sum(1 for f, _ in judged.values() if f.repaired)
    summary = TierSummary(
        tier=1,
        mutable=tuple(mutable),
        expanded=expanded,
        reachable=len(parents) - (found is not None),
        low_support=len(low),
    )
    if found is not None:
        path = []
        node = found
        while node != behaviours.start:
            parent, k, delta = parents[node]
            i = r_flat[node]
            path.append(
                PathStep(
                    variable=bvars[k],
                    from_=parent[k],
                    to=parent[k] + delta,
                    probability=crit[i],
                    support=sup[i],
                    state=node,
                    probabilities=per_target(i),
                    realised=r_state[node],
                )
            )
            node = parent
        i = r_flat[found]
        return SearchResult(
            status="solved",
            solution=dict(zip(bvars, found)),
            solution_probability=crit[i],
            solution_probabilities=per_target(i),
            tier=1,
            path=tuple(reversed(path)),
            expanded=expanded,
            trace=tuple(trace),
            certificate=None,
            realised_state=dict(zip(space.variables, r_state[found])),
            realised_probability=crit[i],
            realised_probabilities=per_target(i),
            realised_support=sup[i],
            solution_feasibility=judged.get(found, (None,))[0],
            n_infeasible=n_infeasible,
            n_repaired=n_repaired,
            **common,
        )

    # no solution: judge every behaviour the moves can reach (fixed ones at the start)
    reach = [
        b
        for b in np.ndindex(*shape)
        if all(b[j] == behaviours.start[j] for j, v in enumerate(bvars) if v in immutable)
    ]
    above = [b for b in reach if crit[r_flat[b]] > epsilon]
    best = sorted(
        (
            Candidate(
                state=b,
                probability=crit[r_flat[b]],
                support=sup[r_flat[b]],
                verdict="infeasible"
                if b in judged
                else "support_le_m"
                if crit[r_flat[b]] > epsilon
                else "below_epsilon",
            )
            for b in reach
            if b != behaviours.start
        ),
        # approved but infeasible first: they failed only on the robot's limits
        key=lambda c: (c.verdict != "infeasible", -c.probability, c.state),
    )
    paper_solution = None
    better_start = False
    if paper is not None and paper.status == "solved":
        assert paper.solution is not None  # solved
        paper_solution = dict(paper.solution)
        better_start = any(
            paper.solution[v] != paper.start[v]
            for v in paper.variables
            if v == "initial_robot_rotation"
        )
    infeasible: dict = {}
    for f, _ in judged.values():
        for failure in f.failures[:1]:
            infeasible[failure.check] = infeasible.get(failure.check, 0) + 1
    binding = "feasibility" if judged else "min_support" if above else "epsilon"
    certificate = NoSolutionCertificate(
        tiers=(summary,),
        binding=binding,
        n_states=len(reach),
        n_above_epsilon=len(above),
        n_above_epsilon_supported=0,
        best_candidates=tuple(best[:_N_CANDIDATES]),
        paper_solution=paper_solution,
        needs_better_start=better_start,
        n_infeasible=n_infeasible,
        infeasible_checks=infeasible,
    )
    return SearchResult(
        status="no_solution",
        solution=None,
        solution_probability=None,
        solution_probabilities=None,
        tier=None,
        path=(),
        expanded=expanded,
        trace=tuple(trace),
        certificate=certificate,
        n_infeasible=n_infeasible,
        n_repaired=n_repaired,
        **common,
    )
