"""What-if queries over the search tables: a hand-set state, sensitivity, every minimal change.

Pure functions of a :class:`~causalnav.search.bfs.SearchSpace` (and, for the realisable
mode, a :class:`~causalnav.search.realisable.BehaviourSpace`), as GeNIe/Netica users expect from a
Bayesian network tool:

* :func:`evaluate_state` -- P(competence), P(intention) and the support of any parent state;
* :func:`sensitivity` -- how far P(target) moves as each variable sweeps its intervals with the
  others held (a tornado chart, :func:`causalnav.figures.tornado_figure`);
* :func:`minimal_solutions` -- every solution at the search's minimal number of changes, not
  only the first one BFS meets (DiCE calls this diversity).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ..exceptions import ConfigError
from .bfs import SearchSpace
from .realisable import BehaviourSpace
from .trace import SearchResult

__all__ = [
    "StateEvaluation",
    "Sensitivity",
    "evaluate_state",
    "sensitivity",
    "minimal_solutions",
]


def _state_tuple(space: SearchSpace, state: Mapping[str, int] | Sequence[int]) -> tuple:
    from .bfs import _check_start

    return _check_start(space, state)


@dataclass(frozen=True)
class StateEvaluation:
    """What the model says of one state.

    Attributes
    ----------
    state : mapping of str to int
        Over the space's variables.
    probabilities : mapping of str to float
        ``P(target = 1 | state)`` per target of the space.
    probability : float
        Their minimum (the criterion for ``"both"``).
    support : int
        Training count of the state.
    """

    state: Mapping[str, int]
    probabilities: Mapping[str, float]
    probability: float
    support: int


def evaluate_state(space: SearchSpace, state: Mapping[str, int] | Sequence[int]) -> StateEvaluation:
    """P of every target of ``space`` and the support of ``state``.

    Examples
    --------
    >>> import numpy as np
    >>> s = SearchSpace(("a", "b"), (2, 2), {"competence": np.array([[.1, .2], [.3, .9]]),
    ...                                      "intention": np.array([[.5, .5], [.5, .7]])},
    ...                 np.array([[4, 3], [2, 8]]))
    >>> e = evaluate_state(s, {"a": 1, "b": 1})
    >>> e.probabilities["competence"], e.probability, e.support
    (0.9, 0.7, 8)
    """
    st = _state_tuple(space, state)
    per = {t: float(space.probability[t][st]) for t in space.targets}
    return StateEvaluation(
        state=MappingProxyType(dict(zip(space.variables, st))),
        probabilities=MappingProxyType(per),
        probability=min(per.values()),
        support=int(space.support[st]),
    )


@dataclass(frozen=True)
class Sensitivity:
    """P(target) as each variable sweeps its intervals, the others held at ``state``.

    Attributes
    ----------
    target : str
    state : mapping of str to int
    baseline : float
        P(target = 1 | state).
    curves : mapping of str to ndarray of shape (cardinality,)
        Per variable, P(target = 1) at each of its intervals.
    support : mapping of str to ndarray of int
        The matching training counts.
    """

    target: str
    state: Mapping[str, int]
    baseline: float
    curves: Mapping[str, np.ndarray]
    support: Mapping[str, np.ndarray]

    def low(self, variable: str) -> float:
        return float(self.curves[variable].min())

    def high(self, variable: str) -> float:
        return float(self.curves[variable].max())

    def ranked(self) -> list[str]:
        """Variables by the width of their range, widest first (ties by name)."""
        return sorted(self.curves, key=lambda v: (-(self.high(v) - self.low(v)), v))


def sensitivity(
    space: SearchSpace, state: Mapping[str, int] | Sequence[int], target: str
) -> Sensitivity:
    """One-at-a-time sweep of every variable of ``space`` around ``state``.

    Parameters
    ----------
    space : SearchSpace
    state : mapping or sequence of int
    target : str
        A target of ``space`` (``"both"``: the minimum over its targets).

    Examples
    --------
    >>> import numpy as np
    >>> s = SearchSpace(("a", "b"), (3, 2), {"competence": np.array(
    ...     [[.1, .2], [.4, .3], [.9, .5]])}, np.ones((3, 2), int))
    >>> r = sensitivity(s, (1, 0), "competence")
    >>> r.curves["a"].tolist(), r.curves["b"].tolist(), r.ranked()
    ([0.1, 0.4, 0.9], [0.4, 0.3], ['a', 'b'])
    """
    from .bfs import _check_target

    targets = _check_target(space, target)
    st = _state_tuple(space, state)
    table = np.minimum.reduce([np.asarray(space.probability[t], float) for t in targets])
    curves, support = {}, {}
    for k, v in enumerate(space.variables):
        where = tuple(slice(None) if j == k else x for j, x in enumerate(st))
        curves[v] = np.array(table[where], dtype=float)
        support[v] = np.array(space.support[where], dtype=np.int64)
        curves[v].flags.writeable = support[v].flags.writeable = False
    return Sensitivity(
        target=target,
        state=MappingProxyType(dict(zip(space.variables, st))),
        baseline=float(table[st]),
        curves=MappingProxyType(curves),
        support=MappingProxyType(support),
    )


def minimal_solutions(
    result: SearchResult, space: SearchSpace, behaviours: BehaviourSpace | None = None
) -> tuple[tuple[int, ...], ...]:
    """Every solution with as few single-interval changes as ``result``'s, in BFS order.

    The BFS stops at the first qualifying state; here the whole level it was found on is
    completed under the same rules (mutable variables of the solution's tier, ``immutable``
    respected, the same thresholds), so the solution is one of several equally small changes.

    Parameters
    ----------
    result : SearchResult
        Solved (else the answer is empty).
    space : SearchSpace
        The target's parents.
    behaviours : BehaviourSpace, optional
        Required for a realisable-mode result.

    Returns
    -------
    tuple of state tuples
        Over ``result.variables`` (behaviours in realisable mode), the result's solution
        first.
    """
    if result.status != "solved":
        return ()
    depth = len(result.path)
    targets = result.targets
    crit = np.minimum.reduce([np.asarray(space.probability[t], float) for t in targets])
    eps, m = result.epsilon, result.min_support
    start = result.start_state
    if result.mode == "realisable":
        if behaviours is None:
            raise ConfigError(
                "minimal_solutions of a realisable result needs its "
                "BehaviourSpace (Explanation.behaviours)."
            )
        real = behaviours.realised(space.variables)
        frozen = [k for k, v in enumerate(result.variables) if v in result.immutable]
        assert result.sample_state is not None  # a realisable result has the sample's state
        own = tuple(result.sample_state[v] for v in space.variables)
        held = [
            k
            for k, v in enumerate(space.variables)
            if v in result.immutable and v not in result.variables
        ]
        found = []
        for b in np.ndindex(*behaviours.cardinality):
            if any(b[k] != start[k] for k in frozen):
                continue
            if sum(abs(x - y) for x, y in zip(b, start)) != depth:
                continue
            r = tuple(real[b])
            if crit[r] > eps and space.support[r] > m and all(r[k] == own[k] for k in held):
                found.append(tuple(int(x) for x in b))
    else:
        tier_mutable = next(s.mutable for s in _tiers(result) if s.tier == result.tier)
        moves = [result.variables.index(v) for v in tier_mutable]
        card = space.cardinality
        level, seen, found = [start], {start}, []
        for d in range(1, depth + 1):
            nxt = []
            for node in level:
                for k in moves:
                    for delta in (-1, 1):
                        x = node[k] + delta
                        if not 0 <= x < card[k]:
                            continue
                        child = node[:k] + (x,) + node[k + 1 :]
                        if child in seen or space.support[child] <= m:
                            continue
                        seen.add(child)
                        if crit[child] > eps:
                            if d == depth:
                                found.append(child)
                        else:
                            nxt.append(child)
            level = nxt
    first = result.solution_state
    assert first is not None  # solved
    return tuple([first] + [s for s in found if s != first])


def _tiers(result: SearchResult):
    """The tiers the paper search ran (re-derived: a solved result carries no certificate)."""
    from .bfs import NEIGHBOUR_ORDER
    from .trace import TierSummary

    names = result.variables
    ordered = [v for v in NEIGHBOUR_ORDER if v in names] + [
        v for v in names if v not in NEIGHBOUR_ORDER
    ]
    t1 = tuple(v for v in ordered if v not in result.immutable and v not in result.last_resort)
    t2 = tuple(v for v in ordered if v not in result.immutable)
    return [TierSummary(1, t1, 0, 0, 0), TierSummary(2, t2, 0, 0, 0)]
