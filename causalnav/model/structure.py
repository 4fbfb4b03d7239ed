"""The CBN structure (a DAG over the Tbl. 1 variables) and the default one."""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..exceptions import ConfigError
from ..vocabulary import OUTCOMES
from .features import VARIABLES

__all__ = [
    "DEFAULT_STRUCTURE_TEXT",
    "DEFAULT_STRUCTURE",
    "Structure",
    "default_structure",
    "structure_for",
]


DEFAULT_STRUCTURE_TEXT = (
    "initial_robot_rotation -> robot_rotation_change, total_robot_rotation\n"
    "robot_rotation_change  -> total_robot_rotation, robot_pos_change\n"
    "total_robot_rotation   -> robot_pos_change\n"
    "initial_robot_rotation, total_robot_rotation, robot_rotation_change, robot_pos_change"
    " -> competence, intention\n"
    "competence, intention, robot_pos_change -> human_pos_change\n"
)


_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _edge_text(edge: tuple[str, str]) -> str:
    return f"{edge[0]} -> {edge[1]}"


def _check_known(names: Sequence[str], variables: Sequence[str], where: str) -> None:
    unknown = [n for n in names if n not in variables]
    if unknown:
        raise ConfigError(
            f"{where} unknown variable(s) {', '.join(repr(u) for u in unknown)}; "
            f"expected one of {', '.join(variables)}. Fix the spelling or drop "
            "the edge."
        )


@dataclass(frozen=True)
class Structure:
    """A CBN's DAG as an edge list, validated on construction.

    Parameters
    ----------
    edges : iterable of (parent, child) pairs
        Duplicates are dropped (first occurrence kept). A node's parents are listed in the
        order its incoming edges appear; that order is the axis order of its CPD.
    outcomes : tuple of str
        The rated (unobserved at prediction time) variables. Each must have a parent.
    variables : tuple of str
        Every name an edge may use; anything else is an unknown variable.

    Raises
    ------
    ConfigError
        An edge is malformed or names an unknown variable, an outcome has no parent, or the
        graph has a cycle (the message spells the cycle).

    Examples
    --------
    >>> s = Structure.from_text("a -> b\\na, b -> y", variables=("a", "b", "y"),
    ...                         outcomes=("y",))
    >>> s.parents("y"), s.topological_order
    (('a', 'b'), ('a', 'b', 'y'))
    >>> Structure.from_text("a -> y\\ny -> a", variables=("a", "y"), outcomes=("y",))
    Traceback (most recent call last):
    ...
    causalnav.exceptions.ConfigError: structure: the graph has a cycle: a -> y -> a; a CBN must
      be acyclic. Remove or reverse one of these edges.
    """

    edges: tuple[tuple[str, str], ...]
    outcomes: tuple[str, ...] = OUTCOMES
    variables: tuple[str, ...] = VARIABLES
    _parents: Mapping[str, tuple[str, ...]] = field(init=False, repr=False, compare=False)
    _order: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        variables = tuple(str(v) for v in self.variables)
        outcomes = tuple(str(v) for v in self.outcomes)
        unknown_outcomes = [o for o in outcomes if o not in variables]
        if unknown_outcomes:
            raise ConfigError(
                f"structure: outcome(s) {unknown_outcomes} are not among the variables "
                f"{list(variables)}; list each outcome as a variable too."
            )
        edges: list[tuple[str, str]] = []
        for edge in self.edges:
            if (
                isinstance(edge, (str, bytes))
                or not isinstance(edge, Sequence)
                or len(edge) != 2
                or not all(isinstance(n, str) for n in edge)
            ):
                raise ConfigError(
                    f"structure: edge {edge!r} is not a (parent, child) pair of names; "
                    "expected e.g. ('robot_pos_change', 'competence')."
                )
            pair = (edge[0].strip(), edge[1].strip())
            if pair not in edges:
                edges.append(pair)
        if not edges:
            raise ConfigError(
                "structure: no edges; expected at least one 'parent -> child' "
                "edge into each outcome. Start from DEFAULT_STRUCTURE_TEXT."
            )
        for edge in edges:
            _check_known(edge, variables, f"structure: edge '{_edge_text(edge)}' uses")
        parents: dict[str, list[str]] = {}
        for parent, child in edges:
            parents.setdefault(parent, [])
            parents.setdefault(child, []).append(parent)
        for outcome in outcomes:
            if not parents.get(outcome):
                raise ConfigError(
                    f"structure: outcome '{outcome}' has no parents; expected at least one "
                    f"edge 'X -> {outcome}' (the CBN predicts it from its parents). "
                    f"Add e.g. 'robot_pos_change -> {outcome}'."
                )
        cycle = _find_cycle(edges)
        if cycle:
            raise ConfigError(
                f"structure: the graph has a cycle: {' -> '.join(cycle)}; a CBN must be "
                "acyclic. Remove or reverse one of these edges."
            )
        # Nodes in the order of `variables`, so every structure lists them the same way.
        nodes = [v for v in variables if v in parents]
        object.__setattr__(self, "edges", tuple(edges))
        object.__setattr__(self, "outcomes", outcomes)
        object.__setattr__(self, "variables", variables)
        object.__setattr__(self, "_parents", {v: tuple(parents[v]) for v in nodes})
        object.__setattr__(self, "_order", _topological_order(nodes, self._parents))

    # queries
    @property
    def nodes(self) -> tuple[str, ...]:
        """Every variable that appears in an edge, in the order of ``variables``."""
        return tuple(self._parents)

    @property
    def topological_order(self) -> tuple[str, ...]:
        """Nodes with every parent before its children (ties broken by ``nodes`` order)."""
        return self._order

    def parents(self, node: str) -> tuple[str, ...]:
        """The parents of ``node`` in edge order (the CPD axis order)."""
        try:
            return self._parents[node]
        except KeyError:
            raise ConfigError(
                f"structure: '{node}' is not a node; the nodes are {', '.join(self.nodes)}."
            ) from None

    def children(self, node: str) -> tuple[str, ...]:
        """The children of ``node``, in ``nodes`` order."""
        self.parents(node)
        return tuple(v for v in self.nodes if node in self._parents[v])

    # text and dict forms
    @classmethod
    def from_text(
        cls, text: str, *, outcomes: Sequence[str] = OUTCOMES, variables: Sequence[str] = VARIABLES
    ) -> Structure:
        """Parse lines ``a, b -> c, d`` (every left name to every right name).

        Blank lines and ``#`` comments are ignored. Errors name the line.
        """
        edges: list[tuple[str, str]] = []
        for number, raw in enumerate(str(text).splitlines(), start=1):
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            sides = line.split("->")
            if len(sides) != 2:
                raise ConfigError(
                    f"structure line {number}: {raw.strip()!r} is not an edge line; expected "
                    "'parent[, parent ...] -> child[, child ...]' with exactly one '->'."
                )
            groups = []
            for side in sides:
                names = [n.strip() for n in side.split(",")]
                bad = [n for n in names if not _NAME.match(n)]
                if bad:
                    raise ConfigError(
                        f"structure line {number}: {raw.strip()!r} has an empty or malformed "
                        f"name {bad[0]!r}; expected comma-separated variable names."
                    )
                _check_known(names, variables, f"structure line {number}:")
                groups.append(names)
            edges.extend((p, c) for p in groups[0] for c in groups[1])
        return cls(tuple(edges), outcomes=tuple(outcomes), variables=tuple(variables))

    def to_text(self) -> str:
        """One line per run of edges leaving the same parent; ``from_text`` reads it back."""
        lines: list[list[Any]] = []
        for parent, child in self.edges:
            if lines and lines[-1][0] == parent:
                lines[-1][1].append(child)
            else:
                lines.append([parent, [child]])
        return "".join(f"{p} -> {', '.join(cs)}\n" for p, cs in lines)

    def to_dict(self) -> dict:
        return {
            "edges": [list(e) for e in self.edges],
            "outcomes": list(self.outcomes),
            "variables": list(self.variables),
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> Structure:
        return cls(
            tuple(tuple(e) for e in data["edges"]),
            outcomes=tuple(data["outcomes"]),
            variables=tuple(data["variables"]),
        )


def _dag(nodes: Sequence[str], edges: Sequence[tuple[str, str]]):
    """The graph as a networkx DiGraph, nodes in ``nodes`` order."""
    import networkx as nx

    g = nx.DiGraph()
    g.add_nodes_from(nodes)
    g.add_edges_from(edges)
    return g


def _find_cycle(edges: Sequence[tuple[str, str]]) -> list[str] | None:
    """A cycle as a closed node list (first == last), or None; deterministic (the depth-first
    search of networkx, from the nodes in the order the edges name them)."""
    import networkx as nx

    try:
        cycle = nx.find_cycle(_dag([n for e in edges for n in e], edges))
    except nx.NetworkXNoCycle:
        return None
    return [u for u, _ in cycle] + [cycle[-1][1]]


def _topological_order(nodes: Sequence[str], parents: Mapping[str, tuple[str, ...]]):
    """Every parent before its children; among the nodes ready at once, the first in
    ``nodes`` order."""
    import networkx as nx

    rank = {v: i for i, v in enumerate(nodes)}
    g = _dag(nodes, [(p, v) for v in nodes for p in parents[v]])
    return tuple(nx.lexicographical_topological_sort(g, key=rank.__getitem__))


DEFAULT_STRUCTURE = Structure.from_text(DEFAULT_STRUCTURE_TEXT)


#: The parents the default DAG gives a rating beyond competence and intention (the parents
#: of competence and intention: the robot's four variables).
_ROBOT_PARENTS = (
    "initial_robot_rotation",
    "total_robot_rotation",
    "robot_rotation_change",
    "robot_pos_change",
)


def _ordered_outcomes(outcomes: Sequence[str]) -> tuple[str, ...]:
    """``outcomes`` with competence and intention first (the order of every table)."""
    outcomes = tuple(dict.fromkeys(str(o) for o in outcomes))
    return (*[o for o in OUTCOMES if o in outcomes], *[o for o in outcomes if o not in OUTCOMES])


def default_structure(outcomes: Sequence[str] = OUTCOMES) -> Structure:
    """The default DAG with each outcome beyond competence and intention added as a node
    whose parents are the robot's four variables (those of competence and intention) and
    that has no children.

    >>> s = default_structure(("competence", "intention", "surprise"))
    >>> s.parents("surprise") == s.parents("competence"), s.outcomes[-1]
    (True, 'surprise')
    >>> default_structure() is DEFAULT_STRUCTURE
    True
    """
    outcomes = _ordered_outcomes(outcomes)
    extra = tuple(o for o in outcomes if o not in OUTCOMES)
    if outcomes == OUTCOMES:
        return DEFAULT_STRUCTURE
    text = DEFAULT_STRUCTURE_TEXT + "".join(f"{', '.join(_ROBOT_PARENTS)} -> {o}\n" for o in extra)
    return Structure.from_text(text, outcomes=outcomes, variables=(*VARIABLES, *extra))


def structure_for(
    text: str | None,
    ratings: Sequence[str],
    outcomes: Sequence[str] | None = None,
    *,
    where: str = "structure",
) -> Structure:
    """The structure of edge-list ``text`` (None: :func:`default_structure`) whose nodes may
    be any of the declared ``ratings``.

    Parameters
    ----------
    text : str or None
    ratings : sequence of str
        The ratings the bundle declares (``Bundle.declared_ratings`` names).
    outcomes : sequence of str, optional
        The outcomes to model; each must be declared. Default: competence and intention,
        and every other declared rating the text names.
    where : str
        How messages name the text (e.g. the file).

    Raises
    ------
    ConfigError
        An outcome or a node that is not a declared rating (named), a rating node that is
        not among ``outcomes``, or any problem :meth:`Structure.from_text` finds.
    """
    ratings = tuple(ratings)
    listed = ", ".join(ratings) or "none"
    if outcomes is not None:
        outcomes = _ordered_outcomes(outcomes)
        unknown = [o for o in outcomes if o not in ratings]
        if unknown:
            raise ConfigError(
                f"outcome(s) {', '.join(repr(u) for u in unknown)} not declared by the "
                f"bundle (it declares {listed}); declare them in dataset.yaml's 'ratings:' "
                "list (docs/bundle-format.md) or drop them.",
                params=("outcomes",),
            )
        missing = [o for o in OUTCOMES if o not in outcomes]
        if missing:
            raise ConfigError(
                f"outcomes {list(outcomes)} lack {', '.join(missing)}; a model predicts "
                f"{' and '.join(OUTCOMES)} and any further declared rating.",
                params=("outcomes",),
            )
    if text is None:
        return default_structure(outcomes if outcomes is not None else OUTCOMES)
    names: set[str] = set()
    for raw in str(text).splitlines():
        for side in raw.split("#", 1)[0].split("->"):
            names.update(n.strip() for n in side.split(",") if n.strip())
    non_rating = [v for v in VARIABLES if v not in OUTCOMES]
    undeclared = sorted(
        n for n in names if _NAME.match(n) and n not in non_rating and n not in ratings
    )
    if undeclared:
        raise ConfigError(
            f"{where}: {', '.join(repr(u) for u in undeclared)} is neither a Tbl. 1 variable "
            f"({', '.join(non_rating)}) nor a rating the bundle declares ({listed}); fix the "
            "spelling, or declare the rating in dataset.yaml's 'ratings:' list "
            "(docs/bundle-format.md)."
        )
    named = [r for r in ratings if r in names]
    if outcomes is None:
        outcomes = _ordered_outcomes((*OUTCOMES, *named))
    else:
        stray = [r for r in named if r not in outcomes]
        if stray:
            raise ConfigError(
                f"{where} names the rating(s) {', '.join(repr(r) for r in stray)}, not among "
                f"the outcomes {list(outcomes)}; add them to the outcomes (train "
                f"--outcomes ... {' '.join(stray)}) or drop their edges.",
                params=("outcomes",),
            )
    extra = tuple(o for o in outcomes if o not in VARIABLES)
    return Structure.from_text(text, outcomes=outcomes, variables=(*VARIABLES, *extra))


def as_structure(structure: Structure | str | Iterable[tuple[str, str]]) -> Structure:
    """Accept a :class:`Structure`, edge-list text, or an iterable of (parent, child) pairs."""
    if isinstance(structure, Structure):
        return structure
    if isinstance(structure, str):
        return Structure.from_text(structure)
    try:
        edges = tuple(structure)
    except TypeError:
        raise ConfigError(
            f"structure: got {type(structure).__name__}; expected a Structure, "
            "edge-list text or a list of (parent, child) pairs."
        ) from None
    return Structure(edges)
