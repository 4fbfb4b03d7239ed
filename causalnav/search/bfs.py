"""Counterfactual search (paper Alg. 2; docs/method.md "Counterfactual search") with a full trace.

Given a sample's current state -- one interval index per parent of the target -- find the
smallest change to the robot's behaviour that the CBN expects to be perceived as competent
(or intentional, or both). The search is a breadth-first search over single-interval changes:

1. If ``P(target = 1 | start) > epsilon`` already, the result is ``"already_high"``.
2. Neighbours change **one** variable by **±1 interval**, generated in a fixed order:
   ``robot_pos_change``, ``robot_rotation_change``, ``total_robot_rotation``, then any other
   mutable variable in ``variables`` order; ``-1`` before ``+1``; out-of-range moves skipped.
3. A neighbour already queued or visited is ``"already_seen"``. Otherwise it is considered only
   if its training support is ``> min_support`` (else ``"support_le_m"``: neither accepted nor
   expanded); then it is the solution if ``P > epsilon`` (``"accepted"``, the search stops),
   else ``"below_epsilon"`` and it is queued.
4. Tier 1 keeps the ``last_resort`` variables (default ``initial_robot_rotation``) fixed; only
   if tier 1 finds nothing, tier 2 repeats the search from the start with them mutable too.
   ``immutable`` variables are never changed.

The module does not import :mod:`causalnav.model.cbn`: a :class:`SearchSpace` holds the tables the
search needs and :meth:`SearchSpace.from_model` builds one from anything that offers
``parents``, ``cardinality_``, ``probability_table`` and ``support_table``.

Probabilities for several targets
---------------------------------
With ``target="both"`` a state succeeds when *every* target is above ``epsilon``, i.e. when
``min_t P(t = 1 | state) > epsilon``. Every ``probability`` attribute of the results
(``start_probability``, ``solution_probability``, :class:`PathStep`, :class:`TraceEvent`,
:class:`Candidate`) is this *criterion value* -- the number compared with ``epsilon``, equal to
the plain probability for a single target. The per-target values are kept beside it
(``start_probabilities``, ``solution_probabilities``, ``PathStep.probabilities``). In
:meth:`SearchResult.to_dict` a probability is a number for a single target and, for several
targets, an object ``{"competence": p, "intention": p, "min": p}``; trace events always carry
the criterion number.
"""

from __future__ import annotations

import numbers
from collections import deque
from collections.abc import Callable, Hashable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from itertools import product
from types import MappingProxyType
from typing import Any, TypeVar

import numpy as np

from .._validation import check_epsilon, check_min_support
from ..exceptions import ConfigError
from ..vocabulary import OUTCOMES, model_outcomes, target_outcomes
from .trace import Candidate, NoSolutionCertificate, PathStep, SearchResult, TierSummary, TraceEvent

__all__ = [
    "NEIGHBOUR_ORDER",
    "TARGETS",
    "VERDICTS",
    "SearchSpace",
    "generic_bfs",
    "search",
]


#: Variables whose neighbours are generated first, in this order (paper Alg. 2).
NEIGHBOUR_ORDER = ("robot_pos_change", "robot_rotation_change", "total_robot_rotation")
#: The targets ``"both"`` stands for (the rated outcomes).
TARGETS = OUTCOMES
#: Verdicts of a neighbour event, in the order Alg. 2 decides them.
VERDICTS = ("already_seen", "support_le_m", "accepted", "below_epsilon", "infeasible")

_N_CANDIDATES = 5


# --------------------------------------------------------------------------------------------
# The search space
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Index:
    """Flat, list-based views of a SearchSpace, built once per space for fast lookups."""

    strides: tuple[int, ...]
    states: list  # flat index -> state tuple
    support: list  # flat index -> int
    probability: dict  # target -> list of float, flat index -> P(target = 1 | state)
    criterion: dict = field(default_factory=dict)  # targets tuple -> list of min over targets

    def criterion_for(self, targets: tuple[str, ...]) -> list:
        crit = self.criterion.get(targets)
        if crit is None:
            if len(targets) == 1:
                crit = self.probability[targets[0]]
            else:
                crit = np.min([self.probability[t] for t in targets], axis=0).tolist()
            self.criterion[targets] = crit
        return crit


@dataclass(frozen=True, eq=False)
class SearchSpace:
    """The tables the counterfactual search needs, over one set of discrete variables.

    Parameters
    ----------
    variables : tuple of str
        The state's variables (the target's parents), in axis order.
    cardinality : tuple of int
        Number of intervals of each variable.
    probability : mapping of str to ndarray of shape ``cardinality``
        ``target -> P(target = 1 | state)``, one axis per variable in ``variables`` order.
    support : ndarray of int, shape ``cardinality``
        Training count of each configuration of ``variables``.

    Raises
    ------
    ConfigError
        If the shapes, names or values are inconsistent.
    """

    variables: tuple[str, ...]
    cardinality: tuple[int, ...]
    probability: Mapping[str, np.ndarray]
    support: np.ndarray

    def __post_init__(self) -> None:
        variables = tuple(self.variables)
        if not variables or not all(isinstance(v, str) for v in variables):
            raise ConfigError(
                f"SearchSpace variables={self.variables!r}: expected a non-empty sequence of "
                "variable names (str). Pass the target's parents, e.g. model.parents(target)."
            )
        if len(set(variables)) != len(variables):
            raise ConfigError(
                f"SearchSpace variables={variables!r} contain duplicates: expected each "
                "variable once. Remove the repeated names."
            )
        try:
            cardinality = tuple(int(c) for c in self.cardinality)
        except (TypeError, ValueError):
            cardinality = ()
        if len(cardinality) != len(variables) or any(c < 1 for c in cardinality):
            raise ConfigError(
                f"SearchSpace cardinality={self.cardinality!r}: expected one positive int per "
                f"variable ({len(variables)} variables). Pass the number of intervals of each."
            )
        if not isinstance(self.probability, Mapping) or not self.probability:
            raise ConfigError(
                f"SearchSpace probability={type(self.probability).__name__}: expected a "
                "non-empty mapping target -> array of P(target = 1 | state). Pass e.g. "
                "{'competence': table}."
            )
        tables = {}
        for target, table in self.probability.items():
            arr = np.array(table, dtype=float)  # a private copy
            if arr.shape != cardinality:
                raise ConfigError(
                    f"SearchSpace probability[{target!r}] has shape {arr.shape}: expected "
                    f"{cardinality} (one axis per variable of {variables}). Transpose or "
                    "broadcast the table onto the variables' axes."
                )
            if not np.all(np.isfinite(arr)) or arr.min() < 0 or arr.max() > 1:
                raise ConfigError(
                    f"SearchSpace probability[{target!r}] has values outside [0, 1] or NaN: "
                    "expected probabilities. Check the model's CPDs."
                )
            arr.flags.writeable = False
            tables[str(target)] = arr
        sup = np.array(self.support)
        if sup.shape != cardinality:
            raise ConfigError(
                f"SearchSpace support has shape {sup.shape}: expected {cardinality}. Pass the "
                "training counts of each configuration of the variables."
            )
        if sup.size and (
            not np.all(np.isfinite(sup)) or np.any(sup < 0) or np.any(sup != np.round(sup))
        ):
            raise ConfigError(
                "SearchSpace support has negative or non-integer counts: expected training "
                "counts (ints >= 0). Check model.support_table."
            )
        sup = sup.astype(np.int64)
        sup.flags.writeable = False
        object.__setattr__(self, "variables", variables)
        object.__setattr__(self, "cardinality", cardinality)
        object.__setattr__(self, "probability", MappingProxyType(tables))
        object.__setattr__(self, "support", sup)

    @property
    def targets(self) -> tuple[str, ...]:
        """The targets this space has a probability table for."""
        return tuple(self.probability)

    @classmethod
    def from_model(cls, model: Any, target: str) -> SearchSpace:
        """Build the search space of a fitted model for ``target``.

        Parameters
        ----------
        model : object
            Anything with ``parents(target) -> tuple[str, ...]``, ``cardinality_[var] -> int``,
            ``probability_table(target) -> ndarray`` (P(target = 1 | parents), one axis per
            parent in ``parents(target)`` order) and ``support_table(variables) -> ndarray``
            (training counts, one axis per variable). :class:`causalnav.model.cbn.CBN` is one.
        target : str
            An outcome of the model, a comma-separated set of them (every one must
            succeed) or ``"both"`` (competence and intention). A set uses the union of the
            targets' parents (the first target's first, then the others' new ones),
            broadcasts each target's table onto the union's axes and takes the support over
            the union.
        """
        targets = target_outcomes(target, model_outcomes(model))
        variables: list[str] = []
        for t in targets:
            for v in model.parents(t):
                if v not in variables:
                    variables.append(v)
        cardinality = tuple(int(model.cardinality_[v]) for v in variables)
        probability = {}
        for t in targets:
            parents = tuple(model.parents(t))
            table = np.asarray(model.probability_table(t), dtype=float)
            probability[t] = _broadcast_table(table, parents, tuple(variables), cardinality)
        support = np.asarray(model.support_table(tuple(variables)))
        return cls(tuple(variables), cardinality, probability, support)

    def criterion(self, targets: tuple[str, ...] | None = None) -> np.ndarray:
        """The criterion table: ``min`` over ``targets`` (default every target) of
        ``P(target = 1 | state)``, an array of shape ``cardinality``."""
        targets = self.targets if targets is None else tuple(targets)
        return np.min(
            np.stack([np.asarray(self.probability[t], dtype=float) for t in targets]), axis=0
        )

    @cached_property
    def _index(self) -> _Index:
        # Python lists beat numpy scalar indexing by ~10x in the search's inner loop.
        strides = []
        acc = 1
        for c in reversed(self.cardinality):
            strides.append(acc)
            acc *= c
        return _Index(
            strides=tuple(reversed(strides)),
            states=list(product(*(range(c) for c in self.cardinality))),
            support=self.support.ravel().tolist(),
            probability={t: a.ravel().tolist() for t, a in self.probability.items()},
        )


def _broadcast_table(
    table: np.ndarray,
    axes: tuple[str, ...],
    variables: tuple[str, ...],
    cardinality: tuple[int, ...],
) -> np.ndarray:
    """Lay ``table`` (one axis per name in ``axes``) onto ``variables``' axes."""
    if table.ndim != len(axes):
        raise ConfigError(
            f"probability table has {table.ndim} axes for {len(axes)} parents {axes}: expected "
            "one axis per parent. Check model.probability_table."
        )
    order = [axes.index(v) for v in variables if v in axes]
    moved = np.transpose(table, order)
    shape = [cardinality[i] if v in axes else 1 for i, v in enumerate(variables)]
    return np.broadcast_to(moved.reshape(shape), cardinality).copy()


# --------------------------------------------------------------------------------------------
# Generic BFS
# --------------------------------------------------------------------------------------------

_Node = TypeVar("_Node", bound=Hashable)


def generic_bfs(
    source: _Node,
    neighbours: Callable[[_Node], Iterable[tuple[Any, _Node]]],
    *,
    admit: Callable[[_Node], bool] | None = None,
    is_goal: Callable[[_Node], bool] | None = None,
) -> Iterator[tuple]:
    """Breadth-first search from ``source``, yielding every step as data.

    Like networkx's ``generic_bfs_edges``, the graph is only a neighbour function; the order
    is deterministic (FIFO queue, neighbours in the order ``neighbours`` yields them).

    Parameters
    ----------
    source : hashable
        The start node; it is expanded whatever ``admit`` says of it.
    neighbours : callable
        ``neighbours(node)`` yields ``(label, child)`` pairs; ``label`` is passed through.
    admit : callable, optional
        ``admit(child)`` is False for nodes that must be neither accepted nor queued. Such a
        node is not marked seen, so it is rejected again when reached from another node.
    is_goal : callable, optional
        Checked when an admitted child is first generated; the first goal ends the search.

    Yields
    ------
    ("expand", node, frontier_size)
        ``node`` was popped; ``frontier_size`` nodes remain queued.
    ("neighbour", node, child, label, outcome)
        ``outcome`` is ``"seen"`` (queued or expanded before), ``"rejected"`` (not
        admitted), ``"goal"`` (the last event) or ``"queued"``.
    """
    seen = {source}
    queue = deque([source])
    while queue:
        node = queue.popleft()
        yield ("expand", node, len(queue))
        for label, child in neighbours(node):
            if child in seen:
                outcome = "seen"
            elif admit is not None and not admit(child):
                outcome = "rejected"
            elif is_goal is not None and is_goal(child):
                yield ("neighbour", node, child, label, "goal")
                return
            else:
                seen.add(child)
                queue.append(child)
                outcome = "queued"
            yield ("neighbour", node, child, label, outcome)


# --------------------------------------------------------------------------------------------
# Alg. 2
# --------------------------------------------------------------------------------------------


def _trace_event(
    kind,
    tier,
    state,
    parent,
    variable,
    delta,
    probability,
    support,
    verdict,
    frontier_size,
    realised=None,
    feasibility=None,
) -> TraceEvent:
    """``TraceEvent(...)`` with every field given, at under half the cost.

    The generated frozen ``__init__`` sets each field through ``object.__setattr__``
    (~1.2 us per event); a search that exhausts a 4x4x10x11 space records ~16,000 events.
    """
    obj = object.__new__(TraceEvent)
    object.__setattr__(
        obj,
        "__dict__",
        {
            "kind": kind,
            "tier": tier,
            "state": state,
            "parent": parent,
            "variable": variable,
            "delta": delta,
            "probability": probability,
            "support": support,
            "verdict": verdict,
            "frontier_size": frontier_size,
            "realised": realised,
            "feasibility": feasibility,
        },
    )
    return obj


def search(
    space: SearchSpace,
    start: Mapping[str, int] | Sequence[int],
    *,
    target: str,
    epsilon: float = 0.9,
    min_support: int = 5,
    immutable: Iterable[str] = (),
    last_resort: Iterable[str] = ("initial_robot_rotation",),
) -> SearchResult:
    """Find the nearest supported state the model expects to succeed (paper Alg. 2).

    Parameters
    ----------
    space : SearchSpace
    start : mapping of str to int, or sequence of int
        The sample's current state: an interval index per variable of ``space`` (a sequence
        is in ``space.variables`` order).
    target : str
        ``"competence"``, ``"intention"``, ``"both"`` (every one of them above epsilon) or
        any other table name of ``space``.
    epsilon : float, default 0.9
        Success threshold, strictly between 0 and 1; success is ``P > epsilon``.
    min_support : int, default 5
        A state is considered only if its training count is ``> min_support``.
    immutable : iterable of str, default ()
        Variables never changed. Names that are not variables of the space are ignored
        (they cannot change anyway).
    last_resort : iterable of str, default ("initial_robot_rotation",)
        Variables changed only in tier 2, which runs only if tier 1 finds nothing.

    Returns
    -------
    SearchResult

    Raises
    ------
    ConfigError
        For an unknown target, epsilon outside (0, 1), a negative or non-int min_support, or
        a start state over the wrong variables or out of range.

    Examples
    --------
    Two variables (hand-made tables): from (0, 0), two single-interval steps of the position
    cluster reach P = 0.95 with support 8 > 5.

    >>> import numpy as np
    >>> space = SearchSpace(("robot_pos_change", "robot_rotation_change"), (3, 2),
    ...                     {"competence": np.array([[0.2, 0.4], [0.6, 0.5], [0.95, 0.3]])},
    ...                     np.array([[10, 10], [9, 10], [8, 3]]))
    >>> r = search(space, (0, 0), target="competence")
    >>> r.status, r.solution, [(s.from_, s.to) for s in r.path]
    ('solved', {'robot_pos_change': 2, 'robot_rotation_change': 0}, [(0, 1), (1, 2)])
    >>> search(space, (0, 0), target="competence", epsilon=0.99).status
    'no_solution'
    """
    targets = _check_target(space, target)
    epsilon = check_epsilon(epsilon)
    min_support = check_min_support(min_support)
    start_state = _check_start(space, start)
    immutable = _check_names(immutable, "immutable")
    last_resort = _check_names(last_resort, "last_resort")

    index = space._index
    names = space.variables
    crit = index.criterion_for(targets)
    sup = index.support
    states = index.states
    strides = index.strides
    start_i = sum(i * s for i, s in zip(start_state, strides))

    def per_target(i: int) -> dict:
        return {t: index.probability[t][i] for t in targets}

    common = dict(
        target=target,
        targets=targets,
        epsilon=epsilon,
        min_support=min_support,
        variables=names,
        start=dict(zip(names, start_state)),
        start_probability=crit[start_i],
        start_probabilities=per_target(start_i),
        start_support=sup[start_i],
        immutable=immutable,
        last_resort=last_resort,
        mode="paper",
        state_variables=names,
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

    ordered = [v for v in NEIGHBOUR_ORDER if v in names]
    ordered += [v for v in names if v not in NEIGHBOUR_ORDER]
    tier_vars = [
        [v for v in ordered if v not in immutable and v not in last_resort],
        [v for v in ordered if v not in immutable],
    ]
    if tier_vars[1] == tier_vars[0]:
        del tier_vars[1]  # no last-resort variable in this space: tier 2 would repeat tier 1

    trace: list[TraceEvent] = []
    summaries = []
    for tier, mutable in enumerate(tier_vars, start=1):
        found, parents, summary = _run_tier(
            space, crit, start_i, mutable, epsilon, min_support, tier, trace
        )
        summaries.append(summary)
        if found is not None:
            path = []
            node = found
            while node != start_i:
                parent, k, delta = parents[node]
                before = states[parent][k]
                path.append(
                    PathStep(
                        variable=names[k],
                        from_=before,
                        to=before + delta,
                        probability=crit[node],
                        support=sup[node],
                        state=states[node],
                        probabilities=per_target(node),
                    )
                )
                node = parent
            return SearchResult(
                status="solved",
                solution=dict(zip(names, states[found])),
                solution_probability=crit[found],
                solution_probabilities=per_target(found),
                tier=tier,
                path=tuple(reversed(path)),
                expanded=sum(s.expanded for s in summaries),
                trace=tuple(trace),
                certificate=None,
                **common,
            )

    certificate = _certificate(
        space, crit, start_state, tier_vars[-1], epsilon, min_support, summaries, trace
    )
    return SearchResult(
        status="no_solution",
        solution=None,
        solution_probability=None,
        solution_probabilities=None,
        tier=None,
        path=(),
        expanded=sum(s.expanded for s in summaries),
        trace=tuple(trace),
        certificate=certificate,
        **common,
    )


def _run_tier(
    space: SearchSpace,
    crit: list,
    start_i: int,
    mutable: list[str],
    epsilon: float,
    m: int,
    tier: int,
    trace: list,
) -> tuple[int | None, dict, TierSummary]:
    """One BFS of Alg. 2 over flat state indices; appends its events to ``trace``."""
    index = space._index
    names = space.variables
    states = index.states
    sup = index.support
    moves = [
        (names.index(v), index.strides[names.index(v)], space.cardinality[names.index(v)] - 1)
        for v in mutable
    ]

    def neighbours(i):
        st = states[i]
        for k, stride, top in moves:
            x = st[k]
            if x > 0:
                yield (k, -1), i - stride
            if x < top:
                yield (k, 1), i + stride

    parents: dict = {}
    low: set = set()
    expanded = 0
    found = None
    event = _trace_event
    append = trace.append
    verdicts = {
        "seen": "already_seen",
        "rejected": "support_le_m",
        "goal": "accepted",
        "queued": "below_epsilon",
    }
    for ev in generic_bfs(
        start_i, neighbours, admit=lambda j: sup[j] > m, is_goal=lambda j: crit[j] > epsilon
    ):
        if ev[0] == "expand":
            i = ev[1]
            expanded += 1
            append(event("expand", tier, states[i], None, None, None, crit[i], sup[i], None, ev[2]))
            continue
        _, i, j, (k, delta), outcome = ev
        if outcome == "queued" or outcome == "goal":
            parents[j] = (i, k, delta)
            p = crit[j]
            if outcome == "goal":
                found = j
        else:
            p = None
            if outcome == "rejected":
                low.add(j)
        append(
            event(
                "neighbour",
                tier,
                states[j],
                states[i],
                names[k],
                delta,
                p,
                sup[j],
                verdicts[outcome],
                None,
            )
        )
    summary = TierSummary(
        tier=tier,
        mutable=tuple(mutable),
        expanded=expanded,
        reachable=len(parents) - (found is not None),
        low_support=len(low),
    )
    return found, parents, summary


def _certificate(
    space: SearchSpace,
    crit: list,
    start_state: tuple[int, ...],
    mutable: list[str],
    epsilon: float,
    m: int,
    summaries: list,
    trace: list,
) -> NoSolutionCertificate:
    names = space.variables
    # The searchable space: the start's values on fixed variables, every value on mutable ones.
    where = tuple(slice(None) if v in mutable else start_state[k] for k, v in enumerate(names))
    p = np.asarray(crit).reshape(space.cardinality)[where]
    s = space.support[where]
    above = p > epsilon
    n_above = int(np.count_nonzero(above))
    failing: dict[tuple[int, ...], tuple[int, str]] = {}  # state -> support, verdict
    for e in trace:
        if e.kind == "neighbour" and e.verdict in ("below_epsilon", "support_le_m"):
            assert e.support is not None  # every neighbour has its training count
            failing.setdefault(e.state, (e.support, e.verdict))
    index = space._index
    strides = index.strides
    candidates = sorted(
        (
            Candidate(
                state=state,
                probability=crit[sum(a * b for a, b in zip(state, strides))],
                support=s,
                verdict=v,
            )
            for state, (s, v) in failing.items()
        ),
        key=lambda c: (-c.probability, c.state),
    )
    return NoSolutionCertificate(
        tiers=tuple(summaries),
        binding="min_support" if n_above else "epsilon",
        n_states=int(p.size),
        n_above_epsilon=n_above,
        n_above_epsilon_supported=int(np.count_nonzero(above & (s > m))),
        best_candidates=tuple(candidates[:_N_CANDIDATES]),
    )


# --------------------------------------------------------------------------------------------
# Validation (once, on entry)
# --------------------------------------------------------------------------------------------


def _check_target(space: SearchSpace, target: Any) -> tuple[str, ...]:
    try:
        targets = target_outcomes(target)
    except ConfigError:
        targets = ()
    if targets and all(t in space.probability for t in targets):
        return targets
    known = list(space.targets) + (["both"] if all(t in space.probability for t in TARGETS) else [])
    raise ConfigError(
        f"target={target!r}: this search space has tables for {known}. Pick one of those "
        "(build the space with SearchSpace.from_model(model, target) for the target you "
        "want).",
        params=("target",),
    )


def _check_names(names: Any, what: str) -> tuple[str, ...]:
    if isinstance(names, str):
        names = (names,)
    try:
        out = tuple(names)
    except TypeError:
        out = None
    if out is None or not all(isinstance(n, str) for n in out):
        raise ConfigError(
            f"{what}={names!r}: expected a sequence of variable names (str). Pass e.g. "
            f"{what}=('initial_robot_rotation',)."
        )
    return out


def _check_start(space: SearchSpace, start: Any) -> tuple[int, ...]:
    names = space.variables
    values: list[Any] | None  # None: start is not a sequence
    if isinstance(start, Mapping):
        missing = [v for v in names if v not in start]
        extra = [k for k in start if k not in names]
        if missing or extra:
            raise ConfigError(
                f"start state over {sorted(map(str, start))}: expected exactly the variables "
                f"{list(names)} (missing {missing}, unexpected {extra}). Pass one interval "
                "index per variable of the search space."
            )
        values = [start[v] for v in names]
    else:
        try:
            values = list(start)
        except TypeError:
            values = None
        if values is None or len(values) != len(names):
            raise ConfigError(
                f"start={start!r}: expected a mapping or a sequence of {len(names)} interval "
                f"indices in the order {list(names)}. Pass one index per variable."
            )
    bad = [
        (v, x, c)
        for v, x, c in zip(names, values, space.cardinality)
        if isinstance(x, bool) or not isinstance(x, numbers.Integral) or not 0 <= int(x) < c
    ]
    if bad:
        detail = ", ".join(f"{v}={x!r} (expected an int in 0..{c - 1})" for v, x, c in bad)
        raise ConfigError(
            f"start state out of range: {detail}. Pass interval indices the model knows "
            "(discretize the sample with the model's discretizers)."
        )
    return tuple(int(x) for x in values)
