"""Structure learning and the DAG's implied independencies, through pgmpy (docs/structure.md).

The second module of ``causalnav.model`` that imports pgmpy (``cbn.py`` is the first), for
the same reason: it is where the model meets pgmpy. ``cbn.py`` uses pgmpy as the oracle its
fast CPD code is tested against; this module uses pgmpy's structure estimators and its
d-separation, which causalnav does not reimplement. pgmpy is imported inside the functions
only (``import causalnav`` stays fast).

* :func:`tiers_of` -- the tier order of a structure (robot behaviour < the rated outcomes <
  what follows them), the constraint every learner gets: no edge from a later tier to an
  earlier one.
* :func:`implied_independencies` -- the local Markov statements of a DAG, one pair at a time:
  ``X ⊥ Y | Pa(X)`` for every non-descendant ``Y`` of ``X`` that is not a parent.
* :func:`learn_edges` -- hill climbing (BIC or BDeu score) or PC on integer codes.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import pandas as pd

from ..exceptions import ConfigError
from .structure import Structure

__all__ = [
    "LEARNERS",
    "tiers_of",
    "implied_independencies",
    "learn_edges",
    "learn_many",
]

#: Structure learners: hill climbing with the BIC or the BDeu score, and PC (G-test).
LEARNERS = ("hc_bic", "hc_bdeu", "pc")

_SCORES = {"hc_bic": "bic-d", "hc_bdeu": "bdeu"}


def tiers_of(structure: Structure) -> tuple[tuple[str, ...], ...]:
    """The tiers of ``structure``'s nodes: behaviour, outcomes, responses.

    Tier 1 holds every node that is neither an outcome nor a descendant of one (the robot's
    behaviour in the default DAG), tier 2 the outcomes (the perceptions), tier 3 the
    descendants of outcomes (the human's response, ``human_pos_change``). Empty tiers are
    dropped. A learner may add edges within a tier in either direction and from an earlier
    tier to a later one, never backwards.

    Examples
    --------
    >>> from causalnav.model.structure import DEFAULT_STRUCTURE
    >>> [len(t) for t in tiers_of(DEFAULT_STRUCTURE)]
    [4, 2, 1]
    >>> tiers_of(DEFAULT_STRUCTURE)[2]
    ('human_pos_change',)
    """
    outcomes = set(structure.outcomes)
    after: set[str] = set()
    frontier = list(outcomes)
    while frontier:
        for child in structure.children(frontier.pop()):
            if child not in after:
                after.add(child)
                frontier.append(child)
    tiers = (
        [n for n in structure.nodes if n not in outcomes and n not in after],
        [n for n in structure.nodes if n in outcomes],
        [n for n in structure.nodes if n in after and n not in outcomes],
    )
    return tuple(tuple(t) for t in tiers if t)


def _pgmpy_dag(nodes: Sequence[str], edges: Sequence[tuple[str, str]]):
    from pgmpy.base import DAG

    dag = DAG()
    dag.add_nodes_from(nodes)
    dag.add_edges_from(edges)
    return dag


def implied_independencies(structure: Structure) -> tuple[tuple[str, str, tuple[str, ...]], ...]:
    """Every local Markov statement of the DAG, split into pairs.

    pgmpy's ``DAG.local_independencies`` gives, for each node X, X ⊥ (non-descendants minus
    parents) | Pa(X); each is split here into one statement per non-descendant Y, which is
    what a chi-square test of two variables can check.

    Returns
    -------
    tuple of (x, y, z)
        ``x`` a node, ``y`` a non-descendant non-parent of it, ``z`` the parents of ``x`` (in
        the structure's node order). Ordered by ``x``, then ``y``, in node order; a statement
        that is another one with ``x`` and ``y`` swapped is listed once.

    Examples
    --------
    >>> s = Structure.from_text("a -> b\\nb -> y", variables=("a", "b", "y"), outcomes=("y",))
    >>> implied_independencies(s)
    (('y', 'a', ('b',)),)
    """
    order = {n: i for i, n in enumerate(structure.nodes)}
    dag = _pgmpy_dag(structure.nodes, structure.edges)
    out = []
    for assertion in dag.local_independencies(list(structure.nodes)).get_assertions():
        x_set, y_set, z_set = assertion.get_assertion()
        (x,) = tuple(x_set)
        z = tuple(sorted(z_set, key=order.__getitem__))
        for y in sorted(y_set, key=order.__getitem__):
            # X ⊥ Y | Z and Y ⊥ X | Z (both nodes with the same parents) are one test
            if (str(y), str(x), z) not in out:
                out.append((str(x), str(y), z))
    out.sort(key=lambda s: (order[s[0]], order[s[1]]))
    return tuple(out)


def learn_edges(
    codes: pd.DataFrame,
    method: str,
    *,
    tiers: Sequence[Sequence[str]] | None = None,
    significance_level: float = 0.05,
) -> tuple[tuple[str, str], ...]:
    """Learn a DAG from integer codes with pgmpy.

    Parameters
    ----------
    codes : DataFrame of shape (n_samples, n_variables)
        Interval codes (no missing values); every column is a node.
    method : {"hc_bic", "hc_bdeu", "pc"}
        Hill climbing from the empty graph with the BIC or the BDeu score (pgmpy's
        ``HillClimbSearch``, ``bic-d`` / ``bdeu``), or PC (``PC``, stable variant, G-test at
        ``significance_level``). PC's undirected edges are oriented by pgmpy's
        ``PDAG.to_dag`` (one consistent extension).
    tiers : sequence of node groups, optional
        Temporal order (pgmpy's ``ExpertKnowledge(temporal_order=...)``): no edge from a later
        group to an earlier one. Must cover every column.

    Returns
    -------
    tuple of (parent, child), sorted.
    """
    from pgmpy.causal_discovery import PC, ExpertKnowledge, HillClimbSearch

    if method not in LEARNERS:
        raise ConfigError(f"structure learner {method!r}: expected one of {', '.join(LEARNERS)}.")
    # pgmpy iterates sets of candidate edges and keeps the first of equal scores (and
    # score-equivalent DAGs score equally): with str names that order follows Python's
    # per-process string hashing. Integer names hash to themselves, so every process (and
    # every run) breaks ties the same way.
    names = [str(c) for c in codes.columns]
    number = {n: i for i, n in enumerate(names)}
    data = codes.astype("int64")
    data.columns = pd.RangeIndex(len(names))  # what a range() becomes
    knowledge = (
        ExpertKnowledge(temporal_order=[[number[n] for n in t] for t in tiers]) if tiers else None
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pgmpy's FutureWarnings about its own modules
        if method in _SCORES:
            est = HillClimbSearch(
                scoring_method=_SCORES[method],
                expert_knowledge=knowledge,
                return_type="dag",
                show_progress=False,
            ).fit(data)
        else:
            est = PC(
                variant="stable",
                ci_test="g_sq",
                significance_level=significance_level,
                expert_knowledge=knowledge,
                return_type="dag",
                n_jobs=1,
                show_progress=False,
            ).fit(data)
    return tuple(sorted((names[u], names[v]) for u, v in est.causal_graph_.edges()))


def learn_many(
    codes: pd.DataFrame,
    row_sets: Sequence,
    method: str,
    *,
    tiers: Sequence[Sequence[str]] | None = None,
) -> list[tuple[tuple[str, str], ...]]:
    """:func:`learn_edges` on ``codes.iloc[rows]`` for each ``rows`` of ``row_sets`` (one
    batch of a bootstrap: one process imports pgmpy once for many resamples)."""
    return [
        learn_edges(codes.iloc[rows].reset_index(drop=True), method, tiers=tiers)
        for rows in row_sets
    ]
