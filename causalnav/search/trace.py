"""Search result objects: path steps, trace events, tiers, the no-solution certificate."""

from __future__ import annotations

import numbers
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..exceptions import ConfigError

__all__ = [
    "PathStep",
    "TraceEvent",
    "Candidate",
    "TierSummary",
    "NoSolutionCertificate",
    "ReplayState",
    "SearchResult",
]


@dataclass(frozen=True)
class PathStep:
    """One single-interval change on the way from the start to the solution.

    Attributes
    ----------
    variable : str
        The variable changed.
    from_, to : int
        Its interval index before and after (``|to - from_| == 1``).
    probability : float
        Criterion value of the state after the step (min over targets for ``"both"``).
    support : int
        Training count of the state after the step.
    state : tuple of int
        The state after the step, in ``variables`` order.
    probabilities : mapping of str to float
        P(target = 1 | state after the step) per target.
    realised : tuple of int or None
        Realisable mode: the state the behaviour after the step really lands in (over
        :attr:`SearchResult.state_variables`); ``probability``, ``support`` and
        ``probabilities`` are that state's. None in paper mode (``state`` is the state).
    """

    variable: str
    from_: int
    to: int
    probability: float
    support: int
    state: tuple[int, ...]
    probabilities: Mapping[str, float]
    realised: tuple[int, ...] | None = None


@dataclass(frozen=True)
class TraceEvent:
    """One step of the search, in order.

    ``kind == "expand"``: ``state`` was popped from the queue and is expanded in ``tier``;
    ``frontier_size`` states remain queued; ``probability`` and ``support`` are the state's.

    ``kind == "neighbour"``: ``state`` was generated from ``parent`` by changing ``variable`` by
    ``delta`` (±1); ``verdict`` is one of :data:`VERDICTS`; ``support`` is its training count;
    ``probability`` is its criterion value, or None when it was not evaluated
    (``"already_seen"``, ``"support_le_m"``).

    Realisable mode (:func:`causalnav.search.realisable.search_realisable`): ``state`` is a
    behaviour (position, rotation cluster), ``realised`` the state its synthesized trajectory lands
    in, and ``probability`` / ``support`` are the realised state's (evaluated for every verdict
    but ``"already_seen"``); a ``"support_le_m"`` behaviour is still expanded. With
    feasibility checks, ``feasibility`` (a :class:`~causalnav.search.feasibility.Feasibility`)
    is set for every behaviour whose realised state was approved: ``"infeasible"`` ones say
    which check failed, when and by how much; an ``"accepted"`` one may be ``repaired``.
    An ``"infeasible"`` behaviour is expanded like any other.
    """

    kind: str
    tier: int
    state: tuple[int, ...]
    parent: tuple[int, ...] | None = None
    variable: str | None = None
    delta: int | None = None
    probability: float | None = None
    support: int | None = None
    verdict: str | None = None
    frontier_size: int | None = None
    realised: tuple[int, ...] | None = None
    feasibility: Any = None


@dataclass(frozen=True)
class Candidate:
    """A state the search reached that failed, with why (``below_epsilon``/``support_le_m``)."""

    state: tuple[int, ...]
    probability: float
    support: int
    verdict: str


@dataclass(frozen=True)
class TierSummary:
    """What one tier of the search covered.

    Attributes
    ----------
    tier : int
    mutable : tuple of str
        Variables the tier may change, in neighbour order.
    expanded : int
        States expanded (the start included).
    reachable : int
        Distinct states with support > m reached through supported states (start excluded).
    low_support : int
        Distinct neighbouring states rejected because their support is <= m.
    """

    tier: int
    mutable: tuple[str, ...]
    expanded: int
    reachable: int
    low_support: int


@dataclass(frozen=True)
class NoSolutionCertificate:
    """Why the search found nothing.

    Attributes
    ----------
    tiers : tuple of TierSummary
        Each tier searched, in order.
    binding : {"epsilon", "min_support", "feasibility"}
        ``"epsilon"``: no state of the searchable space (states equal to the start on the
        variables the last tier keeps fixed) has P > epsilon, so only a lower epsilon can give
        a solution. ``"min_support"``: such states exist (``n_above_epsilon > 0``) but each
        has support <= m or is cut off from the start by states with support <= m.
    n_states : int
        Size of the searchable space.
    n_above_epsilon : int
        States of the searchable space with P > epsilon, whatever their support.
    n_above_epsilon_supported : int
        Of those, the ones with support > m (all unreachable, or the search would have
        found one).
    best_candidates : tuple of Candidate
        The best failing states the search reached (both verdicts), highest probability
        first, ties in state order; at most five.
    paper_solution : dict of str to int or None
        Realisable mode: the paper-mode (Alg. 2) solution over the target's parents, when
        there is one.
    needs_better_start : bool
        Realisable mode: the paper-mode solution changes ``initial_robot_rotation`` -- it
        would need a better-aligned start, which no behaviour from this start can give.
    n_infeasible : int
        Realisable mode with feasibility checks: behaviours whose realised state was
        approved (P > epsilon, support > m) but whose trajectory failed a check and could
        not be repaired. ``binding`` is then ``"feasibility"``.
    infeasible_checks : mapping of str to int or None
        How many of those failed first on each check (``map``, ``pedestrians``, ...).
    """

    tiers: tuple[TierSummary, ...]
    binding: str
    n_states: int
    n_above_epsilon: int
    n_above_epsilon_supported: int
    best_candidates: tuple[Candidate, ...]
    paper_solution: dict | None = None
    needs_better_start: bool = False
    n_infeasible: int = 0
    infeasible_checks: Mapping[str, int] | None = None


@dataclass(frozen=True)
class ReplayState:
    """The search as it stood after the first ``step`` trace events (for replay/animation).

    Attributes
    ----------
    step : int
    tier : int or None
        The tier the last applied event belongs to (None before any event).
    current : tuple of int or None
        The state being expanded.
    frontier : tuple of tuple of int
        The queue, front first.
    visited : tuple of tuple of int
        States expanded so far in this tier, in order.
    low_support : frozenset of tuple of int
        States rejected for support <= m so far in this tier.
    infeasible : frozenset of tuple of int
        Realisable mode: behaviours rejected by a feasibility check so far (still expanded).
    solution : tuple of int or None
        The accepted state, once the accepting event is applied.
    event : TraceEvent or None
        The last applied event.
    """

    step: int
    tier: int | None
    current: tuple[int, ...] | None
    frontier: tuple[tuple[int, ...], ...]
    visited: tuple[tuple[int, ...], ...]
    low_support: frozenset
    solution: tuple[int, ...] | None
    event: TraceEvent | None
    infeasible: frozenset = frozenset()


@dataclass(frozen=True)
class SearchResult:
    """Everything one counterfactual search did and found.

    Attributes
    ----------
    target : str
        ``"competence"``, ``"intention"`` or ``"both"`` (or another table name of the space).
    targets : tuple of str
        The targets the criterion takes the minimum over.
    epsilon : float
    min_support : int
    status : {"solved", "already_high", "no_solution"}
    variables : tuple of str
        The state's variables; states are int tuples in this order.
    start : dict of str to int
    start_probability : float
        Criterion value of the start (see the module docstring).
    start_probabilities : dict of str to float
    start_support : int
        The start's training count (the start is expanded whatever it is).
    solution : dict of str to int or None
    solution_probability : float or None
    solution_probabilities : dict of str to float or None
    tier : int or None
        The tier the solution was found in.
    path : tuple of PathStep
        Start to solution, one single-interval change per step; empty unless solved.
    expanded : int
        States expanded, all tiers together.
    trace : tuple of TraceEvent
    certificate : NoSolutionCertificate or None
        Only for ``"no_solution"``.
    immutable, last_resort : tuple of str
        The configuration the search ran with.
    mode : {"paper", "realisable"}
        ``"paper"``: Alg. 2 over the target's parents (states are parent states).
        ``"realisable"``: the search over the behaviours the robot controls
        (:func:`causalnav.search.realisable.search_realisable`); ``variables`` are the position and
        rotation clusters and every state is a behaviour, judged by the state it realises.
    state_variables : tuple of str
        The target's parents, the variables of ``realised_state`` and ``sample_state``
        (equal to ``variables`` in paper mode).
    sample_state : dict of str to int or None
        Realisable mode: the sample's own parent state (``start_probability`` and
        ``start_support`` are its values; ``start`` is the sample's own behaviour).
    realised_state : dict of str to int or None
        The state the solution's synthesized trajectory really lands in. Realisable mode:
        always set when solved (and accepted on it). Paper mode: set by
        :func:`causalnav.search.explain.explain_sample`, which synthesizes the paper solution;
        None from the table-only :func:`search`.
    realised_probability : float or None
        Criterion value of ``realised_state``; ``realised_probabilities`` per target.
    realised_support : int or None
        Training count of ``realised_state``.
    feasibility : dict or None
        Realisable mode with checks: the limits the trajectories were checked with
        (:meth:`FeasibilityLimits.to_dict`); None in paper mode or without checks.
    solution_feasibility : Feasibility or None
        The accepted trajectory's checks (``repaired`` when its path was moved).
    n_infeasible : int
        Approved behaviours rejected because a check failed (not repaired).
    n_repaired : int
        Approved behaviours that failed only on clearance and were repaired (at most one is
        accepted: the search stops there).
    """

    target: str
    targets: tuple[str, ...]
    epsilon: float
    min_support: int
    status: str
    variables: tuple[str, ...]
    start: dict
    start_probability: float
    start_probabilities: dict
    start_support: int
    solution: dict | None
    solution_probability: float | None
    solution_probabilities: dict | None
    tier: int | None
    path: tuple[PathStep, ...]
    expanded: int
    trace: tuple[TraceEvent, ...]
    certificate: NoSolutionCertificate | None
    immutable: tuple[str, ...] = ()
    last_resort: tuple[str, ...] = ()
    mode: str = "paper"
    state_variables: tuple[str, ...] = ()
    sample_state: dict | None = None
    realised_state: dict | None = None
    realised_probability: float | None = None
    realised_probabilities: dict | None = None
    realised_support: int | None = None
    feasibility: dict | None = None
    solution_feasibility: Any = None
    n_infeasible: int = 0
    n_repaired: int = 0

    @property
    def repaired(self) -> bool:
        """The solution's trajectory was repaired (its path moved around walls or people)."""
        return bool(self.solution_feasibility is not None and self.solution_feasibility.repaired)

    @property
    def start_state(self) -> tuple[int, ...]:
        return tuple(self.start[v] for v in self.variables)

    @property
    def solution_state(self) -> tuple[int, ...] | None:
        return None if self.solution is None else tuple(self.solution[v] for v in self.variables)

    def states_at(self, step: int) -> ReplayState:
        """Replay the first ``step`` trace events (``0 <= step <= len(trace)``).

        The queue starts as ``[start]`` in each tier; an ``expand`` event pops its state,
        a ``below_epsilon`` neighbour is appended, an ``accepted`` one is the solution.
        """
        if (
            isinstance(step, bool)
            or not isinstance(step, numbers.Integral)
            or not 0 <= step <= len(self.trace)
        ):
            raise ConfigError(
                f"step={step!r}: expected an int from 0 to {len(self.trace)} (the number of "
                "trace events to apply). Pick a step in that range."
            )
        start = self.start_state
        tier = None
        current = None
        frontier: deque = deque([start])
        visited: list = []
        low: set = set()
        infeasible: set = set()
        solution = None
        event = None
        for event in self.trace[:step]:
            if event.tier != tier:
                tier, current, frontier, visited, low = event.tier, None, deque([start]), [], set()
            if event.kind == "expand":
                frontier.popleft()  # the expanded state is always the queue's head
                current = event.state
                visited.append(event.state)
            elif event.verdict == "below_epsilon":
                frontier.append(event.state)
            elif event.verdict == "support_le_m":
                low.add(event.state)
                if self.mode == "realisable":  # low-support behaviours are still expanded
                    frontier.append(event.state)
            elif event.verdict == "infeasible":  # rejected, but expanded like any behaviour
                infeasible.add(event.state)
                frontier.append(event.state)
            elif event.verdict == "accepted":
                solution = event.state
        return ReplayState(
            step=int(step),
            tier=tier,
            current=current,
            frontier=tuple(frontier),
            visited=tuple(visited),
            low_support=frozenset(low),
            solution=solution,
            event=event,
            infeasible=frozenset(infeasible),
        )

    def to_dict(self, sample_id: str | None = None) -> dict:
        """The ``explain --json`` object (JSON-safe Python types; docs/counterfactuals.md).

        Keys: ``sample_id, target, epsilon, min_support, status, start, start_probability,
        solution, solution_probability, tier, path, expanded, trace, certificate, mode,
        sample_state, realised_state, realised_probability, realised_support``. A
        probability is a number for one target and ``{target: p, ..., "min": p}`` for several;
        trace events carry the criterion number. States are ``{variable: index}`` objects.
        """
        names = self.variables
        memo: dict = {}

        def st(state):
            # fresh dict per occurrence (callers may mutate), built from a memoised item list
            if state is None:
                return None
            items = memo.get(state)
            if items is None:
                items = memo[state] = tuple(zip(names, map(int, state)))
            return dict(items)

        svars = self.state_variables or names

        def rs(state):
            return None if state is None else dict(zip(svars, map(int, state)))

        def prob(value, per_target):
            if value is None:
                return None
            if len(self.targets) == 1:
                return float(value)
            out = {t: float(per_target[t]) for t in self.targets}
            out["min"] = float(value)
            return out

        trace = []
        for e in self.trace:
            if e.kind == "expand":
                trace.append(
                    {
                        "kind": "expand",
                        "tier": e.tier,
                        "state": st(e.state),
                        "probability": e.probability,
                        "support": e.support,
                        "frontier_size": e.frontier_size,
                    }
                )
            else:
                trace.append(
                    {
                        "kind": "neighbour",
                        "tier": e.tier,
                        "state": st(e.state),
                        "parent": st(e.parent),
                        "variable": e.variable,
                        "delta": e.delta,
                        "probability": e.probability,
                        "support": e.support,
                        "verdict": e.verdict,
                    }
                )
            if e.realised is not None:
                trace[-1]["realised"] = rs(e.realised)
            if e.feasibility is not None:
                trace[-1]["feasibility"] = e.feasibility.to_dict()
        cert = None
        if self.certificate is not None:
            c = self.certificate
            cert = {
                "tiers": [
                    {
                        "tier": s.tier,
                        "mutable": list(s.mutable),
                        "expanded": s.expanded,
                        "reachable": s.reachable,
                        "low_support": s.low_support,
                    }
                    for s in c.tiers
                ],
                "binding": c.binding,
                "n_states": c.n_states,
                "n_above_epsilon": c.n_above_epsilon,
                "n_above_epsilon_supported": c.n_above_epsilon_supported,
                "best_candidates": [
                    {
                        "state": st(k.state),
                        "probability": float(k.probability),
                        "support": int(k.support),
                        "verdict": k.verdict,
                    }
                    for k in c.best_candidates
                ],
                "paper_solution": None if c.paper_solution is None else dict(c.paper_solution),
                "needs_better_start": bool(c.needs_better_start),
                "n_infeasible": int(c.n_infeasible),
                "infeasible_checks": dict(c.infeasible_checks or {}),
            }
        return {
            "sample_id": sample_id,
            "target": self.target,
            "epsilon": float(self.epsilon),
            "min_support": int(self.min_support),
            "status": self.status,
            "start": dict(self.start),
            "start_probability": prob(self.start_probability, self.start_probabilities),
            "solution": None if self.solution is None else dict(self.solution),
            "solution_probability": prob(self.solution_probability, self.solution_probabilities),
            "tier": self.tier,
            "path": [
                {
                    "variable": p.variable,
                    "from": p.from_,
                    "to": p.to,
                    "probability": prob(p.probability, p.probabilities),
                    "support": p.support,
                }
                for p in self.path
            ],
            "expanded": self.expanded,
            "trace": trace,
            "certificate": cert,
            "mode": self.mode,
            "sample_state": None if self.sample_state is None else dict(self.sample_state),
            "realised_state": (None if self.realised_state is None else dict(self.realised_state)),
            "realised_probability": prob(self.realised_probability, self.realised_probabilities),
            "realised_support": (
                None if self.realised_support is None else int(self.realised_support)
            ),
            "feasibility": None if self.feasibility is None else dict(self.feasibility),
            "solution_feasibility": (
                None if self.solution_feasibility is None else self.solution_feasibility.to_dict()
            ),
            "n_infeasible": int(self.n_infeasible),
            "n_repaired": int(self.n_repaired),
        }
