"""The Causal Bayesian Network of the paper (paper §III; docs/method.md "CBN") and its saved form.

Four pieces live here:

* :class:`Structure` -- the DAG as data (an edge list), validated once: no cycles, no unknown
  variables, every outcome has parents. It parses from and prints to ``a, b -> c, d`` text.
* :class:`CBN` -- an estimator on integer codes. ``fit`` counts with ``numpy.bincount`` and
  normalises (MLE or BDeu, exactly as pgmpy 1.1.2 does); ``predict_proba`` answers
  P(outcome = 1 | every observed variable) by enumerating the unobserved outcomes. pgmpy is
  the reference: :meth:`CBN.fit_pgmpy`, :meth:`CBN.predict_proba_pgmpy` and
  :meth:`CBN.to_pgmpy` give the same numbers the slow way, and a test proves they agree.
* :class:`CausalModel` -- the bundle-level model: features, held-out split, discretizer and
  CBN, with the predictions table of ``predict``.
* The artifact -- :meth:`CausalModel.save` / :func:`load_model`: versioned JSON with a
  content hash (no pickle), plus BIF and XMLBIF export (written here: states ``c0``/``q0``/
  ``low``, their meaning in metres/degrees as properties; docs/export.md).

This is the only module that imports pgmpy, and only inside functions: importing
``pgmpy.models`` costs 2-3 s, and ``import causalnav`` must stay fast (a test checks it).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from ._params import ParamsMixin
from .exceptions import CausalNavError, ConfigError, ModelError, NotFittedError
from ._random import check_random_state, derive_seed
from .discretize import Discretizer
from .features import OUTCOMES, VARIABLES, Features, compute_features

__all__ = [
    "DEFAULT_STRUCTURE_TEXT",
    "DEFAULT_STRUCTURE",
    "ESTIMATORS",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "PREDICTION_COLUMNS",
    "Structure",
    "CBN",
    "CausalModel",
    "load_model",
]

ESTIMATORS = ("mle", "bdeu")

DEFAULT_STRUCTURE_TEXT = """\
initial_robot_rotation -> robot_rotation_change, total_robot_rotation
robot_rotation_change  -> total_robot_rotation, robot_pos_change
total_robot_rotation   -> robot_pos_change
initial_robot_rotation, total_robot_rotation, robot_rotation_change, robot_pos_change -> competence, intention
competence, intention, robot_pos_change -> human_pos_change
"""

FORMAT_NAME = "causalnav-model"
FORMAT_VERSION = "1.0"

PREDICTION_COLUMNS = (
    "sample_id", "participant_id", "p_competence", "p_intention",
    "competence_pred", "intention_pred", "competence_true", "intention_true",
)

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_STATE_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")  # GeNIe / Netica: starts with a letter


# --- structure -----------------------------------------------------------------------------

def _edge_text(edge: tuple[str, str]) -> str:
    return f"{edge[0]} -> {edge[1]}"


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
                f"{list(variables)}; list each outcome as a variable too.")
        edges: list[tuple[str, str]] = []
        for edge in self.edges:
            if (isinstance(edge, (str, bytes)) or not isinstance(edge, Sequence)
                    or len(edge) != 2 or not all(isinstance(n, str) for n in edge)):
                raise ConfigError(
                    f"structure: edge {edge!r} is not a (parent, child) pair of names; "
                    "expected e.g. ('robot_pos_change', 'competence').")
            pair = (edge[0].strip(), edge[1].strip())
            if pair not in edges:
                edges.append(pair)
        if not edges:
            raise ConfigError("structure: no edges; expected at least one 'parent -> child' "
                              "edge into each outcome. Start from DEFAULT_STRUCTURE_TEXT.")
        for edge in edges:
            unknown = [n for n in edge if n not in variables]
            if unknown:
                raise ConfigError(
                    f"structure: edge '{_edge_text(edge)}' uses unknown variable(s) "
                    f"{', '.join(repr(u) for u in unknown)}; expected one of "
                    f"{', '.join(variables)}. Fix the spelling or drop the edge.")
        parents: dict[str, list[str]] = {}
        for parent, child in edges:
            parents.setdefault(parent, [])
            parents.setdefault(child, []).append(parent)
        for outcome in outcomes:
            if not parents.get(outcome):
                raise ConfigError(
                    f"structure: outcome '{outcome}' has no parents; expected at least one "
                    f"edge 'X -> {outcome}' (the CBN predicts it from its parents). "
                    f"Add e.g. 'robot_pos_change -> {outcome}'.")
        cycle = _find_cycle(edges)
        if cycle:
            raise ConfigError(
                f"structure: the graph has a cycle: {' -> '.join(cycle)}; a CBN must be "
                "acyclic. Remove or reverse one of these edges.")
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
            raise ConfigError(f"structure: '{node}' is not a node; the nodes are "
                              f"{', '.join(self.nodes)}.") from None

    def children(self, node: str) -> tuple[str, ...]:
        """The children of ``node``, in ``nodes`` order."""
        self.parents(node)
        return tuple(v for v in self.nodes if node in self._parents[v])

    # text and dict forms
    @classmethod
    def from_text(cls, text: str, *, outcomes: Sequence[str] = OUTCOMES,
                  variables: Sequence[str] = VARIABLES) -> "Structure":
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
                    "'parent[, parent ...] -> child[, child ...]' with exactly one '->'.")
            groups = []
            for side in sides:
                names = [n.strip() for n in side.split(",")]
                bad = [n for n in names if not _NAME.match(n)]
                if bad:
                    raise ConfigError(
                        f"structure line {number}: {raw.strip()!r} has an empty or malformed "
                        f"name {bad[0]!r}; expected comma-separated variable names.")
                unknown = [n for n in names if n not in variables]
                if unknown:
                    raise ConfigError(
                        f"structure line {number}: unknown variable(s) "
                        f"{', '.join(repr(u) for u in unknown)}; expected one of "
                        f"{', '.join(variables)}. Fix the spelling or drop the edge.")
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
        return {"edges": [list(e) for e in self.edges], "outcomes": list(self.outcomes),
                "variables": list(self.variables)}

    @classmethod
    def from_dict(cls, data: Mapping) -> "Structure":
        return cls(tuple(tuple(e) for e in data["edges"]), outcomes=tuple(data["outcomes"]),
                   variables=tuple(data["variables"]))


def _find_cycle(edges: Sequence[tuple[str, str]]) -> list[str] | None:
    """A cycle as a closed node list (first == last), or None; deterministic."""
    children: dict[str, list[str]] = {}
    for parent, child in edges:
        children.setdefault(parent, []).append(child)
        children.setdefault(child, [])
    state = {n: 0 for n in children}  # 0 new, 1 on the stack, 2 done
    for start in children:
        if state[start]:
            continue
        stack = [(start, iter(children[start]))]
        path = [start]
        state[start] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                stack.pop()
                path.pop()
                state[node] = 2
            elif state[nxt] == 1:
                return path[path.index(nxt):] + [nxt]
            elif state[nxt] == 0:
                state[nxt] = 1
                stack.append((nxt, iter(children[nxt])))
                path.append(nxt)
    return None


def _topological_order(nodes: Sequence[str], parents: Mapping[str, tuple[str, ...]]):
    done: list[str] = []
    while len(done) < len(nodes):
        for v in nodes:
            if v not in done and all(p in done for p in parents[v]):
                done.append(v)
                break
    return tuple(done)


DEFAULT_STRUCTURE = Structure.from_text(DEFAULT_STRUCTURE_TEXT)


def as_structure(structure: Structure | str | Iterable) -> Structure:
    """Accept a :class:`Structure`, edge-list text, or an iterable of (parent, child) pairs."""
    if isinstance(structure, Structure):
        return structure
    if isinstance(structure, str):
        return Structure.from_text(structure)
    try:
        edges = tuple(structure)
    except TypeError:
        raise ConfigError(f"structure: got {type(structure).__name__}; expected a Structure, "
                          "edge-list text or a list of (parent, child) pairs.") from None
    return Structure(edges)


# --- the estimator on integer codes ------------------------------------------------------------

def _as_codes(codes: pd.DataFrame, variables: Sequence[str], cardinality: Mapping[str, int],
              error: type[CausalNavError], what: str) -> np.ndarray:
    """Columns ``variables`` of ``codes`` as an int64 matrix, every value in [0, card)."""
    if not isinstance(codes, pd.DataFrame):
        raise error(f"{what}: got {type(codes).__name__}; expected a DataFrame of integer "
                    "codes with one column per variable.")
    missing = [v for v in variables if v not in codes.columns]
    if missing:
        raise error(f"{what}: missing column(s) {missing}; expected codes for "
                    f"{', '.join(variables)}.")
    # Fast path for the hot loops of cross-validation: one float copy of the whole frame
    # (selecting columns first costs ~10x more in pandas), checked at once. Anything
    # irregular falls through to the per-column checks, which name the bad value.
    if all(dt.kind in "iufb" for dt in codes.dtypes):
        columns = list(codes.columns)
        values = codes.to_numpy(dtype=float, na_value=np.nan)[
            :, [columns.index(v) for v in variables]]
        cards = np.array([cardinality[v] for v in variables], dtype=float)
        if not (~np.isfinite(values) | (values != np.round(values)) | (values < 0)
                | (values >= cards)).any():
            return values.astype(np.int64)
    out = np.empty((len(codes), len(variables)), dtype=np.int64)
    for j, v in enumerate(variables):
        column = codes[v]
        if column.dtype.kind in "iu" and not column.hasnans:  # common case: no float copy
            values = column.to_numpy(dtype=np.int64)
            if len(values) == 0 or (values.min() >= 0 and values.max() < cardinality[v]):
                out[:, j] = values
                continue
        values = pd.to_numeric(column, errors="coerce").to_numpy(dtype=float, na_value=np.nan)
        bad = ~np.isfinite(values) | (values != np.round(values)) | (values < 0) \
            | (values >= cardinality[v])
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise error(
                f"{what}: column '{v}' has {int(bad.sum())} value(s) that are not interval "
                f"codes 0..{cardinality[v] - 1} (first: {codes[v].iloc[i]!r} at row "
                f"{codes.index[i]!r}); encode the data with the same discretizer the model "
                "was fitted with.")
        out[:, j] = values.astype(np.int64)
    return out


def _family_counts(X: np.ndarray, columns: Sequence[int], dims: Sequence[int]) -> np.ndarray:
    """Counts of every configuration of ``X[:, columns]``, shape ``dims``."""
    if not columns:
        return np.array(len(X), dtype=np.int64)
    flat = np.ravel_multi_index(tuple(X[:, c] for c in columns), tuple(dims))
    return np.bincount(flat, minlength=math.prod(dims)).reshape(tuple(dims))


def _estimate(counts: np.ndarray, estimator: str, ess: float) -> np.ndarray:
    """Normalise family counts (axis 0 = the variable) into a CPD, exactly as pgmpy 1.1.2.

    MLE: a parent configuration never seen gets count 1 per state, i.e. uniform
    (``DiscreteMLE._estimate_cpd``). BDeu: every cell gets pseudo count
    ess / (card_var * n_parent_configurations) (``DiscreteBayesianEstimator``).
    """
    counts = counts.astype(float)
    if estimator == "mle":
        totals = counts.sum(axis=0, keepdims=True)
        counts = np.where(totals == 0, 1.0, counts)
    else:
        counts = counts + ess / counts.size
    return counts / counts.sum(axis=0, keepdims=True)


class CBN(ParamsMixin):
    """A discrete CBN fitted on integer interval codes (paper §III; docs/method.md "CBN").

    Parameters
    ----------
    structure : Structure, str or list of (parent, child)
        The DAG (default :data:`DEFAULT_STRUCTURE`); text is parsed by
        :meth:`Structure.from_text`.
    estimator : {"mle", "bdeu"}
        Maximum likelihood, or Bayesian with a BDeu prior.
    equivalent_sample_size : float
        The BDeu prior's equivalent sample size (ignored by MLE).

    Attributes
    ----------
    structure_ : Structure
    cardinality_ : dict of str to int
        Number of intervals of every node.
    cpds_ : dict of str to ndarray of shape (card_var, *card_parents)
        P(var | parents), parents in ``structure_.parents(var)`` order; axis 0 sums to 1.
    supports_ : dict of str to ndarray of int, shape (*card_parents)
        Training count of every parent configuration of each outcome.
    train_configurations_ : ndarray of int, shape (n_unique, n_nodes)
        The distinct training rows (columns in ``structure_.nodes`` order) ...
    train_counts_ : ndarray of int, shape (n_unique,)
        ... and how often each occurred; every support count derives from these.
    n_train_ : int
        Rated rows the parameters were estimated from.
    """

    _param_names = ("structure", "estimator", "equivalent_sample_size")

    def __init__(self, structure: Structure | str | Iterable = DEFAULT_STRUCTURE,
                 estimator: str = "mle", equivalent_sample_size: float = 10.0):
        self.structure = structure
        self.estimator = estimator
        self.equivalent_sample_size = equivalent_sample_size

    def __repr__(self) -> str:
        est = self.estimator if self.estimator != "mle" else None
        args = [f"estimator={est!r}"] if est else []
        if self.estimator == "bdeu" or self.equivalent_sample_size != 10.0:
            args.append(f"equivalent_sample_size={self.equivalent_sample_size!r}")
        if self.structure is not DEFAULT_STRUCTURE:
            args.insert(0, "structure=...")
        return f"CBN({', '.join(args)})"

    # fitting
    def _check_params(self) -> tuple[Structure, str, float]:
        structure = as_structure(self.structure)
        estimator = str(self.estimator).lower()
        if estimator not in ESTIMATORS:
            raise ConfigError(f"estimator {self.estimator!r} is not known; expected one of "
                              f"{', '.join(ESTIMATORS)}.")
        try:
            ess = float(self.equivalent_sample_size)
        except (TypeError, ValueError):
            ess = float("nan")
        if not (math.isfinite(ess) and ess > 0):
            raise ConfigError(f"equivalent_sample_size {self.equivalent_sample_size!r} is not "
                              "a positive number; expected e.g. 10.")
        return structure, estimator, ess

    def _prepare(self, codes: pd.DataFrame, cardinality: Mapping[str, int]):
        structure, estimator, ess = self._check_params()
        nodes = structure.nodes
        card: dict[str, int] = {}
        for v in nodes:
            k = cardinality.get(v) if isinstance(cardinality, Mapping) else None
            if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)) or k < 1:
                raise ConfigError(f"cardinality of '{v}' is {k!r}; expected a positive int "
                                  "(the number of intervals) for every node.")
            if v in structure.outcomes and k < 2:
                raise ConfigError(f"cardinality of outcome '{v}' is {k}; expected 2 (low/high).")
            card[v] = int(k)
        if not isinstance(codes, pd.DataFrame):
            raise ConfigError(f"codes: got {type(codes).__name__}; expected a DataFrame of "
                              "integer codes with one column per variable.")
        missing = [v for v in nodes if v not in codes.columns]
        if missing:
            raise ConfigError(f"codes: missing column(s) {missing}; expected codes for "
                              f"{', '.join(nodes)}.")
        rated = np.ones(len(codes), dtype=bool)
        for o in structure.outcomes:
            column = codes[o]
            if column.dtype.kind not in "iufb":  # text and the like: coerce, invalid -> NaN
                column = pd.to_numeric(column, errors="coerce")
            values = column.to_numpy(dtype=float, na_value=np.nan)
            rated &= np.isfinite(values) & (values >= 0)
        if not rated.any():
            raise ConfigError(
                f"codes: none of the {len(codes)} rows has every outcome "
                f"({', '.join(structure.outcomes)}) rated; the CBN learns from rated samples. "
                "Train on a bundle with competence and intention ratings.")
        X = _as_codes(codes if rated.all() else codes.loc[rated], nodes, card, ConfigError,
                      "codes")
        return structure, estimator, ess, card, X

    def _store(self, structure: Structure, card: dict, X: np.ndarray,
               cpds: dict[str, np.ndarray], family_counts: Mapping | None = None) -> "CBN":
        dims = [card[v] for v in structure.nodes]
        if math.prod(dims) < 2**62:  # one flat index per row: far faster than unique(axis=0)
            flat, counts = np.unique(np.ravel_multi_index(X.T, dims), return_counts=True)
            configurations = np.column_stack(np.unravel_index(flat, dims)).reshape(-1, len(dims))
        else:  # pragma: no cover - needs an absurd number of intervals
            configurations, counts = np.unique(X, axis=0, return_counts=True)
        self.structure_ = structure
        self.cardinality_ = card
        self.cpds_ = cpds
        self.train_configurations_ = configurations.astype(np.int64)
        self.train_counts_ = counts.astype(np.int64)
        self.n_train_ = int(len(X))
        # an outcome's support = its family counts summed over the outcome's own states
        if family_counts is None:
            family_counts = {o: _family_counts(X, [structure.nodes.index(v) for v in
                                                   (o, *structure.parents(o))],
                                               [card[v] for v in (o, *structure.parents(o))])
                             for o in structure.outcomes}
        self.supports_ = {o: family_counts[o].sum(axis=0) for o in structure.outcomes}
        return self

    def fit(self, codes: pd.DataFrame, cardinality: Mapping[str, int]) -> "CBN":
        """Estimate every CPD from the rows whose outcomes are all rated.

        Parameters
        ----------
        codes : DataFrame of int codes, one column per node (extra columns ignored)
            Outcome cells that are NaN or negative mark unrated rows, which are skipped.
        cardinality : mapping of str to int
            Intervals per node; codes must lie in ``0 .. cardinality - 1``.
        """
        structure, estimator, ess, card, X = self._prepare(codes, cardinality)
        col = {v: j for j, v in enumerate(structure.nodes)}
        cpds, counts = {}, {}
        for v in structure.nodes:
            family = (v, *structure.parents(v))
            counts[v] = _family_counts(X, [col[f] for f in family], [card[f] for f in family])
            cpds[v] = _estimate(counts[v], estimator, ess)
        return self._store(structure, card, X, cpds, counts)

    def fit_pgmpy(self, codes: pd.DataFrame, cardinality: Mapping[str, int]) -> "CBN":
        """Like :meth:`fit`, but the CPDs come from pgmpy's own estimators (reference path).

        Slow (imports pgmpy); used by tests and benchmarks to show :meth:`fit` is identical.
        """
        from pgmpy.models import DiscreteBayesianNetwork
        from pgmpy.parameter_estimator import DiscreteBayesianEstimator, DiscreteMLE

        structure, estimator, ess, card, X = self._prepare(codes, cardinality)
        data = pd.DataFrame(X, columns=list(structure.nodes))
        state_names = {v: list(range(card[v])) for v in structure.nodes}
        if estimator == "mle":
            est = DiscreteMLE(state_names=state_names)
        else:
            est = DiscreteBayesianEstimator(prior_type="BDeu", equivalent_sample_size=ess,
                                            state_names=state_names)
        network = DiscreteBayesianNetwork(list(structure.edges))
        network.add_nodes_from(structure.nodes)
        network.fit(data, estimator=est)
        cpds = {}
        for v in structure.nodes:
            cpd = network.get_cpds(v)
            if [list(cpd.state_names[x]) for x in cpd.variables] != \
                    [state_names[x] for x in cpd.variables]:  # pragma: no cover - pgmpy change
                raise ModelError(f"pgmpy reordered the states of {cpd.variables}")
            order = [0] + [1 + cpd.variables[1:].index(p) for p in structure.parents(v)]
            cpds[v] = np.transpose(np.asarray(cpd.values, dtype=float), order).copy()
        return self._store(structure, card, X, cpds)

    # queries on the fitted model
    def _check_fitted(self) -> None:
        if not hasattr(self, "cpds_"):
            raise NotFittedError("this CBN is not fitted yet; call fit(codes, cardinality) "
                                 "first (or load a saved model with load_model).")

    def _check_outcome(self, target: str) -> str:
        if target not in self.structure_.outcomes:
            raise ConfigError(f"target {target!r} is not an outcome; expected one of "
                              f"{', '.join(self.structure_.outcomes)}.")
        return target

    def parents(self, target: str) -> tuple[str, ...]:
        """Parents of ``target``, in the axis order of its tables."""
        self._check_fitted()
        return self.structure_.parents(target)

    def probability_table(self, target: str) -> np.ndarray:
        """P(target = 1 | parents), shape ``(*card_parents)`` in :meth:`parents` order."""
        self._check_fitted()
        return self.cpds_[self._check_outcome(target)][1].copy()

    def support_table(self, variables: Sequence[str] | str) -> np.ndarray:
        """Training counts of every configuration of ``variables``, one axis per variable.

        Counts are over the rated training rows (``n_train_`` in total).
        """
        self._check_fitted()
        variables = [variables] if isinstance(variables, str) else list(variables)
        nodes = self.structure_.nodes
        unknown = [v for v in variables if v not in nodes]
        if unknown or len(set(variables)) != len(variables):
            raise ConfigError(f"support_table: variables {variables} must be distinct nodes "
                              f"of the structure ({', '.join(nodes)}).")
        dims = [self.cardinality_[v] for v in variables]
        if not variables:
            return np.array(self.n_train_, dtype=np.int64)
        cols = [nodes.index(v) for v in variables]
        flat = np.ravel_multi_index(tuple(self.train_configurations_[:, c] for c in cols), dims)
        out = np.zeros(math.prod(dims), dtype=np.int64)
        np.add.at(out, flat, self.train_counts_)
        return out.reshape(dims)

    def _observed(self) -> tuple[str, ...]:
        return tuple(v for v in self.structure_.nodes if v not in self.structure_.outcomes)

    def predict_proba(self, codes: pd.DataFrame, target: str) -> np.ndarray:
        """P(target = 1 | every non-outcome variable), exact, for each row of ``codes``.

        The other outcomes are unobserved and summed out. With every non-outcome variable
        observed, P(outcomes, observed) is the product of the CPDs, and only the factors that
        mention an outcome depend on the outcomes' values; so the posterior is that product,
        enumerated over the outcomes' joint states (4 for the default structure) and
        normalised -- vectorised over rows. If the evidence has probability zero under the
        model (possible with MLE on unseen data; pgmpy answers NaN there) the evidence on the
        outcomes' children is dropped and P(target = 1 | its parents, ...) is returned.

        Parameters
        ----------
        codes : DataFrame of int codes with a column per non-outcome node
            (outcome columns, if present, are ignored).

        Returns
        -------
        ndarray of shape (n_rows,)
        """
        self._check_fitted()
        self._check_outcome(target)
        observed = self._observed()
        X = _as_codes(codes, observed, self.cardinality_, ModelError, "codes")
        return self._posterior({v: X[:, j] for j, v in enumerate(observed)}, target)

    def _posterior(self, values: dict[str, np.ndarray], target: str) -> np.ndarray:
        s = self.structure_
        outcomes = s.outcomes
        factors = [v for v in s.nodes
                   if v in outcomes or any(p in outcomes for p in s.parents(v))]
        own = [v for v in factors if v in outcomes]
        n = len(next(iter(values.values()))) if values else 1
        values = dict(values)
        num = {"all": np.zeros(n), "own": np.zeros(n)}
        den = {"all": np.zeros(n), "own": np.zeros(n)}
        ti = outcomes.index(target)
        for states in itertools.product(*(range(self.cardinality_[o]) for o in outcomes)):
            for o, k in zip(outcomes, states):
                values[o] = np.full(n, k, dtype=np.int64)
            weight = np.ones(n)
            for v in own:
                weight = weight * self.cpds_[v][tuple(values[x] for x in (v, *s.parents(v)))]
            w_own = weight
            for v in factors:
                if v not in outcomes:
                    weight = weight * self.cpds_[v][tuple(values[x]
                                                          for x in (v, *s.parents(v)))]
            den["all"] += weight
            den["own"] += w_own
            if states[ti] == 1:
                num["all"] += weight
                num["own"] += w_own
        impossible = den["all"] <= 0
        with np.errstate(invalid="ignore", divide="ignore"):
            p = np.where(impossible, num["own"] / den["own"], num["all"] / den["all"])
        return np.clip(p, 0.0, 1.0)

    def predict(self, codes: pd.DataFrame, target: str) -> np.ndarray:
        """Label 1 where :meth:`predict_proba` >= 0.5, else 0 (int array)."""
        return (self.predict_proba(codes, target) >= 0.5).astype(np.int64)

    def predict_proba_pgmpy(self, codes: pd.DataFrame, target: str) -> np.ndarray:
        """:meth:`predict_proba` by pgmpy's VariableElimination (reference path, slow).

        One query per distinct evidence row; NaN where pgmpy finds the evidence impossible.
        """
        with warnings.catch_warnings():  # pgmpy 1.1.2 warns about its own StructureScore
            warnings.simplefilter("ignore", FutureWarning)
            from pgmpy.inference import VariableElimination

        self._check_fitted()
        self._check_outcome(target)
        observed = self._observed()
        X = _as_codes(codes, observed, self.cardinality_, ModelError, "codes")
        inference = VariableElimination(self.to_pgmpy())
        unique, inverse = np.unique(X, axis=0, return_inverse=True)
        answers = np.empty(len(unique))
        for i, row in enumerate(unique):
            evidence = {v: int(k) for v, k in zip(observed, row)}
            factor = inference.query([target], evidence=evidence, show_progress=False)
            answers[i] = factor.values[factor.state_names[target].index(1)]
        return answers[np.asarray(inverse).ravel()]

    # pgmpy and file formats
    def to_pgmpy(self):
        """The fitted network as a pgmpy ``DiscreteBayesianNetwork`` with integer states."""
        from pgmpy.factors.discrete import TabularCPD
        from pgmpy.models import DiscreteBayesianNetwork

        self._check_fitted()
        s, card = self.structure_, self.cardinality_
        network = DiscreteBayesianNetwork(list(s.edges))
        network.add_nodes_from(s.nodes)
        cpds = []
        for v in s.nodes:
            pa = list(s.parents(v))
            cpds.append(TabularCPD(
                v, card[v], self.cpds_[v].reshape(card[v], -1),
                evidence=pa or None, evidence_card=[card[p] for p in pa] or None,
                state_names={x: list(range(card[x])) for x in [v, *pa]}))
        network.add_cpds(*cpds)
        network.check_model()
        return network

    def _state_names(self, state_names: Mapping[str, Sequence[str]] | None) -> dict:
        """Each variable's state names: given ones (checked), else ``s0``, ``s1``, ..."""
        card = self.cardinality_
        names = {v: [f"s{k}" for k in range(card[v])] for v in self.structure_.nodes}
        for v, given in (state_names or {}).items():
            given = [str(g) for g in given]
            if v not in names or len(given) != card[v] or len(set(given)) != len(given) or \
                    not all(_STATE_NAME.fullmatch(g) for g in given):
                raise ModelError(f"state names {given!r} for {v!r}: expected {card.get(v)} "
                                 "distinct names that start with a letter and hold only "
                                 "letters, digits and '_' (BN tools such as GeNIe and "
                                 "Netica require that).")
            names[v] = given
        return names

    def network_text(self, fmt: str, *, state_names: Mapping[str, Sequence[str]] | None = None,
                     properties: Mapping[str, Sequence[tuple[str, str]]] | None = None,
                     name: str = "causalnav") -> str:
        """The fitted network as BIF or XMLBIF text (written here, not by pgmpy).

        Parameters
        ----------
        fmt : {"bif", "xmlbif"}
        state_names : mapping of str to list of str, optional
            Per variable, the names of its states in index order (default ``s0``, ``s1``,
            ...): they must start with a letter (GeNIe, Netica and Hugin reject names such
            as ``0``).
        properties : mapping of str to list of (key, value), optional
            Per variable, properties written with it (BIF ``property key = value ;``,
            XMLBIF ``<PROPERTY>key = value</PROPERTY>``); ASCII, no ``;``.
        name : str
            The network's name.

        Returns
        -------
        str
            Probabilities as Python's shortest round-trip decimal (``repr``), so a reader
            that parses doubles gets the model's numbers exactly. BIF lists each parent
            configuration with its distribution (``(c0, q1) 0.25, 0.75;``); XMLBIF tables
            have the child varying fastest, then the last parent.
        """
        from xml.sax.saxutils import escape

        self._check_fitted()
        if fmt not in ("bif", "xmlbif"):
            raise ConfigError(f"network format {fmt!r}: expected 'bif' or 'xmlbif'.")
        names = self._state_names(state_names)
        props = {v: [(str(k), str(x)) for k, x in (properties or {}).get(v, ())]
                 for v in self.structure_.nodes}
        for v, items in props.items():
            for k, x in items:
                if ";" in k + x or not (k + x).isascii() or "\n" in k + x:
                    raise ModelError(f"property {k!r} = {x!r} of {v!r}: expected ASCII text "
                                     "without ';' or line breaks.")
        nodes = list(self.structure_.nodes)
        num = lambda p: repr(float(p))  # noqa: E731 - shortest exact decimal
        if fmt == "bif":
            out = [f"network {name} {{", "}"]
            for v in nodes:
                out.append(f"variable {v} {{")
                out.append(f"    type discrete [ {len(names[v])} ] {{ {', '.join(names[v])} }};")
                out += [f"    property {k} = {x} ;" for k, x in props[v]]
                out.append("}")
            for v in nodes:
                pa = list(self.structure_.parents(v))
                table = self.cpds_[v]
                if not pa:
                    out.append(f"probability ( {v} ) {{")
                    out.append(f"    table {', '.join(num(p) for p in table)};")
                else:
                    out.append(f"probability ( {v} | {', '.join(pa)} ) {{")
                    for combo in itertools.product(*(range(len(names[p])) for p in pa)):
                        states = ", ".join(names[p][k] for p, k in zip(pa, combo))
                        values = ", ".join(num(p) for p in table[(slice(None), *combo)])
                        out.append(f"    ({states}) {values};")
                out.append("}")
            return "\n".join(out) + "\n"
        out = ['<?xml version="1.0" encoding="UTF-8"?>', '<BIF VERSION="0.3">', "<NETWORK>",
               f"<NAME>{escape(name)}</NAME>"]
        for v in nodes:
            out.append('<VARIABLE TYPE="nature">')
            out.append(f"    <NAME>{escape(v)}</NAME>")
            out += [f"    <OUTCOME>{escape(n)}</OUTCOME>" for n in names[v]]
            out += [f"    <PROPERTY>{escape(k)} = {escape(x)}</PROPERTY>" for k, x in props[v]]
            out.append("</VARIABLE>")
        for v in nodes:
            pa = list(self.structure_.parents(v))
            out.append("<DEFINITION>")
            out.append(f"    <FOR>{escape(v)}</FOR>")
            out += [f"    <GIVEN>{escape(p)}</GIVEN>" for p in pa]
            values = np.moveaxis(self.cpds_[v], 0, -1).ravel()  # child fastest
            out.append(f"    <TABLE>{' '.join(num(p) for p in values)}</TABLE>")
            out.append("</DEFINITION>")
        out += ["</NETWORK>", "</BIF>"]
        return "\n".join(out) + "\n"

    def to_bif(self, path: str | os.PathLike, **options) -> Path:
        """Write :meth:`network_text` ``("bif", **options)`` atomically (GeNIe, Hugin,
        Netica, pyAgrum, pgmpy, R bnlearn). Returns ``path``."""
        return _write_text(path, self.network_text("bif", **options))

    def to_xmlbif(self, path: str | os.PathLike, **options) -> Path:
        """Write :meth:`network_text` ``("xmlbif", **options)`` atomically (pgmpy, Weka,
        pyAgrum - which opens it only under the ``.bifxml`` extension). Returns ``path``."""
        return _write_text(path, self.network_text("xmlbif", **options))

    def to_dict(self) -> dict:
        """JSON-ready parameters and fitted state (see :func:`load_model`)."""
        self._check_fitted()
        s = self.structure_
        return {
            "estimator": str(self.estimator).lower(),
            "equivalent_sample_size": float(self.equivalent_sample_size),
            "structure": s.to_dict(),
            "cardinality": dict(self.cardinality_),
            "cpds": {v: {"parents": list(s.parents(v)), "values": self.cpds_[v].tolist()}
                     for v in s.nodes},
            "supports": {o: {"parents": list(s.parents(o)), "counts": self.supports_[o].tolist()}
                         for o in s.outcomes},
            "training": {"variables": list(s.nodes), "n_rows": self.n_train_,
                         "configurations": self.train_configurations_.tolist(),
                         "counts": self.train_counts_.tolist()},
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> "CBN":
        """Rebuild a fitted CBN from :meth:`to_dict`; ModelError if it does not add up."""
        structure = Structure.from_dict(data["structure"])
        cbn = cls(structure=structure, estimator=data["estimator"],
                  equivalent_sample_size=data["equivalent_sample_size"])
        card = {v: int(data["cardinality"][v]) for v in structure.nodes}
        cpds = {}
        for v in structure.nodes:
            entry = data["cpds"][v]
            if list(entry["parents"]) != list(structure.parents(v)):
                raise ModelError(f"the CPD of '{v}' lists parents {entry['parents']}, but the "
                                 f"structure says {list(structure.parents(v))}.")
            values = np.asarray(entry["values"], dtype=float)
            shape = (card[v], *(card[p] for p in structure.parents(v)))
            if values.shape != shape or not np.allclose(values.sum(axis=0), 1.0, atol=1e-9):
                raise ModelError(f"the CPD of '{v}' has shape {values.shape} (expected "
                                 f"{shape}) or columns that do not sum to 1.")
            cpds[v] = values
        training = data["training"]
        if list(training["variables"]) != list(structure.nodes):
            raise ModelError("the training table's columns do not match the structure's nodes.")
        configurations = np.asarray(training["configurations"], dtype=np.int64).reshape(
            -1, len(structure.nodes))
        counts = np.asarray(training["counts"], dtype=np.int64)
        limits = np.array([card[v] for v in structure.nodes])
        if (len(counts) != len(configurations) or (configurations < 0).any()
                or (configurations >= limits).any() or (counts <= 0).any()):
            raise ModelError("the training table has codes outside the cardinalities.")
        X = np.repeat(configurations, counts, axis=0)
        cbn._check_params()
        return cbn._store(structure, card, X, cpds)


# --- the bundle-level model -----------------------------------------------------------------

def _write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` atomically (one implementation for every file causalnav writes)."""
    from ._io import write_text_atomic

    return write_text_atomic(path, text)


def _canonical(content: Mapping) -> bytes:
    """The bytes the content hash covers: sorted keys, no whitespace, no NaN."""
    return json.dumps(content, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                      allow_nan=False).encode("utf-8")


def _sha256(content: Mapping) -> str:
    return hashlib.sha256(_canonical(content)).hexdigest()


def _stratified_holdout(participants: np.ndarray, eligible: np.ndarray, n_test: int,
                        rng: np.random.Generator) -> np.ndarray:
    """Rows (sorted) of ``n_test`` eligible samples, spread over participants in proportion.

    Participant p with n_p eligible samples gets floor(n_test * n_p / N) test samples, and
    the remaining ones go to the largest remainders (ties in a seeded random order); within
    a participant the samples are drawn uniformly without replacement.
    """
    rows = np.flatnonzero(eligible)
    if n_test == 0:
        return np.zeros(0, dtype=np.int64)
    people, inverse = np.unique(participants[rows].astype(str), return_inverse=True)
    sizes = np.bincount(inverse, minlength=len(people))
    total = int(sizes.sum())
    exact = n_test * sizes
    quota = exact // total
    remainder = exact % total
    order = np.lexsort((rng.permutation(len(people)), -remainder))
    quota[order[: n_test - int(quota.sum())]] += 1
    chosen = [rng.choice(rows[inverse == i], size=int(q), replace=False)
              for i, q in enumerate(quota) if q]
    return np.sort(np.concatenate(chosen)).astype(np.int64)


class CausalModel(ParamsMixin):
    """The fitted bundle-level model: Tbl. 1 features -> Alg. 1 intervals -> CBN.

    ``fit(bundle)`` computes the features of every sample, holds out ``test_size`` rated
    samples (spread over participants in proportion to their rated samples, seeded), fits
    the :class:`~causalnav.discretize.Discretizer` on the remaining (training) samples and
    the :class:`CBN` on the rated ones among them.

    Parameters
    ----------
    bins : mapping of str to int, optional
        Λ per variable (defaults: the discretizer's, i.e. the paper's selection).
    structure : Structure, str or list of (parent, child)
    estimator : {"mle", "bdeu"}
    equivalent_sample_size : float
        BDeu only.
    n_steps : int
        K of the feature grid (8 = 1 Hz over 8 s).
    test_size : int
        Rated samples held out (0 = train on everything).
    random_state : int, Generator or None
        Seeds the hold-out draw and the discretizer's k-means (two derived seeds).

    Attributes
    ----------
    discretizer_ : Discretizer
    cbn_ : CBN
    cardinality_ : dict of str to int
        Intervals of every CBN node (the CBN's ``cardinality_``).
    train_ids_ : tuple of str
        Samples the discretizer was fitted on (the CBN used the rated ones among them).
    test_ids_ : tuple of str
        Held-out rated samples.
    data_ : dict
        Name and sample counts of the training bundle (provenance).
    """

    _param_names = ("bins", "structure", "estimator", "equivalent_sample_size", "n_steps",
                    "test_size", "random_state")

    def __init__(self, bins: Mapping[str, int] | None = None,
                 structure: Structure | str | Iterable = DEFAULT_STRUCTURE,
                 estimator: str = "mle", equivalent_sample_size: float = 10.0,
                 n_steps: int = 8, test_size: int = 120, random_state=0):
        self.bins = bins
        self.structure = structure
        self.estimator = estimator
        self.equivalent_sample_size = equivalent_sample_size
        self.n_steps = n_steps
        self.test_size = test_size
        self.random_state = random_state

    def __repr__(self) -> str:
        shown = {k: v for k, v in self.get_params().items()
                 if not (k == "structure" and v is DEFAULT_STRUCTURE)}
        return "CausalModel(" + ", ".join(f"{k}={v!r}" for k, v in shown.items()) + ")"

    # fitting
    def _check_params(self) -> Structure:
        structure = as_structure(self.structure)
        if tuple(structure.outcomes) != OUTCOMES:
            raise ConfigError(f"structure outcomes are {list(structure.outcomes)}; a "
                              f"CausalModel predicts {', '.join(OUTCOMES)}.")
        for name in ("n_steps", "test_size"):
            value = getattr(self, name)
            low = 1 if name == "n_steps" else 0
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) \
                    or value < low:
                raise ConfigError(f"{name} is {value!r}; expected an integer >= {low}.")
        CBN(structure, self.estimator, self.equivalent_sample_size)._check_params()
        # Λ names and values now; Λ against the training data is checked by Discretizer.fit
        Discretizer(bins=self.bins)._resolve_bins()
        return structure

    def fit(self, bundle) -> "CausalModel":
        """Compute features, hold out the test samples, fit discretizer and CBN.

        Raises
        ------
        ConfigError
            Bad settings (structure, Λ, estimator, test_size) or a bundle without ratings.
        """
        structure = self._check_params()
        features = compute_features(bundle, n_steps=int(self.n_steps))
        rated = np.ones(len(features), dtype=bool)
        for o in OUTCOMES:
            rated &= np.isfinite(features.outcomes[o])
        name = getattr(getattr(bundle, "meta", None), "name", "bundle")
        if not rated.any():
            raise ConfigError(
                f"bundle {name!r} has no rated samples ({len(features)} samples, none with "
                "both competence and intention ratings); training needs ratings. Give "
                "train a bundle with the competence and intention columns filled in.")
        n_rated = int(rated.sum())
        if self.test_size >= n_rated:
            raise ConfigError(
                f"test_size {self.test_size} would hold out all {n_rated} rated samples of "
                f"bundle {name!r}; expected 0 <= test_size < {n_rated} (use --test-size).")
        rng = check_random_state(self.random_state)
        split_seed, kmeans_seed = derive_seed(rng), derive_seed(rng)
        test_rows = _stratified_holdout(features.participant_ids, rated, int(self.test_size),
                                        np.random.default_rng(split_seed))
        train = np.ones(len(features), dtype=bool)
        train[test_rows] = False
        train_features = features.subset(train)
        discretizer = Discretizer(bins=self.bins, random_state=kmeans_seed).fit(train_features)
        codes = discretizer.transform(train_features)
        cbn = CBN(structure, self.estimator, self.equivalent_sample_size).fit(
            codes, discretizer.cardinality_)
        self.discretizer_ = discretizer
        self.cbn_ = cbn
        self.cardinality_ = cbn.cardinality_
        self.train_ids_ = tuple(str(s) for s in train_features.sample_ids)
        self.test_ids_ = tuple(str(s) for s in features.sample_ids[test_rows])
        self.data_ = {"name": str(name), "n_samples": int(len(features)),
                      "n_rated": n_rated, "n_train_rated": int(cbn.n_train_)}
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "cbn_"):
            raise NotFittedError("this CausalModel is not fitted yet; call fit(bundle) first "
                                 "(or load a saved model with load_model(path)).")

    # the CBN's interface, for counterfactual search and the dashboard
    @property
    def structure_(self) -> Structure:
        self._check_fitted()
        return self.cbn_.structure_

    def parents(self, target: str) -> tuple[str, ...]:
        self._check_fitted()
        return self.cbn_.parents(target)

    def probability_table(self, target: str) -> np.ndarray:
        self._check_fitted()
        return self.cbn_.probability_table(target)

    def support_table(self, variables: Sequence[str] | str) -> np.ndarray:
        self._check_fitted()
        return self.cbn_.support_table(variables)

    # using it
    def encode(self, data) -> pd.DataFrame:
        """Interval codes of a bundle or :class:`~causalnav.features.Features`.

        Returns
        -------
        DataFrame indexed by ``sample_id``, one column per variable (outcomes nullable).

        Raises
        ------
        ModelError
            The features cannot be encoded (another grid, non-finite values).
        """
        self._check_fitted()
        features = data if isinstance(data, Features) else compute_features(
            data, n_steps=int(self.n_steps))
        for group in (features.series, features.scalars):
            for v, values in group.items():
                bad = ~np.isfinite(values).reshape(len(features), -1).all(axis=1)
                if bad.any():
                    raise ModelError(
                        f"cannot encode: {int(bad.sum())} sample(s) have non-finite "
                        f"'{v}' values (first: {features.sample_ids[np.flatnonzero(bad)[0]]}); "
                        "check their poses in the bundle.")
        try:
            return self.discretizer_.transform(features)
        except ModelError:
            raise
        except (CausalNavError, ValueError, KeyError) as err:
            raise ModelError(f"cannot encode these features with the model's discretizer: "
                             f"{err}; compute them as the training data were "
                             f"(n_steps={self.n_steps}).") from None

    def predict_proba(self, data, target: str) -> np.ndarray:
        """P(target = 1 | observed variables) for every sample of a bundle / Features."""
        return self.cbn_.predict_proba(self.encode(data), target)

    def predict(self, data) -> pd.DataFrame:
        """The predictions table (the ``predict`` CSV columns, README "Command line").

        Returns
        -------
        DataFrame with columns :data:`PREDICTION_COLUMNS`, one row per sample in bundle
        order: probabilities (float), labels (int, 1 when p >= 0.5) and the true labels
        (nullable Int64, <NA> for unrated samples).
        """
        self._check_fitted()
        features = data if isinstance(data, Features) else compute_features(
            data, n_steps=int(self.n_steps))
        codes = self.encode(features)
        out = {"sample_id": [str(s) for s in features.sample_ids],
               "participant_id": [str(p) for p in features.participant_ids]}
        probabilities = {o: self.cbn_.predict_proba(codes, o) for o in OUTCOMES}
        for o in OUTCOMES:
            out[f"p_{o}"] = probabilities[o]
        for o in OUTCOMES:
            out[f"{o}_pred"] = (probabilities[o] >= 0.5).astype(np.int64)
        for o in OUTCOMES:
            out[f"{o}_true"] = pd.array(features.outcomes[o], dtype="Int64")
        return pd.DataFrame(out, columns=list(PREDICTION_COLUMNS))

    def split_of(self, sample_ids: Iterable[str]) -> np.ndarray:
        """``"train"``, ``"test"`` or ``"unseen"`` for each sample id (not in the CSV)."""
        self._check_fitted()
        train, test = set(self.train_ids_), set(self.test_ids_)
        return np.array(["test" if s in test else "train" if s in train else "unseen"
                         for s in map(str, sample_ids)], dtype=object)

    # the artifact
    def _config(self) -> dict:
        rs = self.random_state
        return {
            "bins": None if self.bins is None else {str(k): int(v) for k, v in
                                                    dict(self.bins).items()},
            "estimator": str(self.estimator).lower(),
            "equivalent_sample_size": float(self.equivalent_sample_size),
            "n_steps": int(self.n_steps),
            "test_size": int(self.test_size),
            # A Generator cannot be saved; the stored ids and tables still reproduce the model.
            "random_state": int(rs) if isinstance(rs, (int, np.integer)) else None,
        }

    def to_dict(self) -> dict:
        """The artifact's content (everything but the hash); JSON-ready."""
        from . import __version__

        self._check_fitted()
        cbn = self.cbn_.to_dict()
        return {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "causalnav_version": __version__,
            "config": self._config(),
            "structure": cbn["structure"],
            "discretizer": self.discretizer_.to_dict(),
            "cardinality": cbn["cardinality"],
            "cpds": cbn["cpds"],
            "supports": cbn["supports"],
            "training": cbn["training"],
            "train_ids": list(self.train_ids_),
            "test_ids": list(self.test_ids_),
            "data": dict(self.data_),
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the versioned JSON artifact atomically; returns the path.

        The file holds :meth:`to_dict` plus ``sha256``, the SHA-256 of the canonical JSON
        (sorted keys, no whitespace) of everything else; :func:`load_model` checks it.
        """
        return _write_text(path, self.to_json())

    def to_json(self) -> str:
        """The artifact as text, exactly what :meth:`save` writes."""
        content = self.to_dict()
        document = {**content, "sha256": _sha256(content)}
        return json.dumps(document, indent=1, allow_nan=False) + "\n"

    def network_annotations(self) -> tuple[dict[str, list[str]], dict[str, list[tuple[str, str]]]]:
        """State names and properties for the BIF / XMLBIF files of this model.

        Returns
        -------
        state_names : dict of str to list of str
            Clusters of a time series ``c0``, ``c1``, ... (k-means, ordered by net change);
            quantile bins ``q0``, ``q1``, ...; the outcomes ``low``, ``high``.
        properties : dict of str to list of (str, str)
            Per variable its ``kind``, ``unit`` (m or deg) and quantity, and per state what
            it means in metres / degrees: a bin's bounds (exact, in degrees), a cluster's
            centroid at the start and end of the window and its net change.
        """
        self._check_fitted()
        from .features import UNITS

        d = self.discretizer_
        names, props = {}, {}
        for v, k in self.cardinality_.items():
            kind = d.kinds_[v]
            u = UNITS[v]
            unit = {"°": "deg", "m": "m"}.get(u.display_unit, "")
            items = [("kind", {"series": "k-means clusters of a time series",
                               "continuous": "quantile bins",
                               "categorical": "rated outcome"}[kind])]
            if unit:
                items += [("unit", unit), ("quantity", u.quantity)]
            if kind == "series":
                names[v] = [f"c{i}" for i in range(k)]
                for i in range(k):
                    c = np.asarray(u.to_display(d.centroids_[v][i]), dtype=float)
                    items.append((names[v][i], f"centroid from {c[0]:.6g} to {c[-1]:.6g} {unit}"
                                  f" (net change {c[-1] - c[0]:+.6g} {unit} over "
                                  f"{d.window_s_:g} s)"))
            elif kind == "continuous":
                names[v] = [f"q{i}" for i in range(k)]
                edges = [float(e) for e in np.asarray(u.to_display(d.edges_[v]), dtype=float)]
                for i in range(k):
                    lo = "[" if i == 0 else "("
                    items.append((names[v][i], f"{lo}{edges[i]!r}, {edges[i + 1]!r}] {unit}"))
            else:
                names[v] = [str(n) for n in d.state_names_[v]]
                items += [(n, f"rating state {i}") for i, n in enumerate(names[v])]
            props[v] = items
        return names, props

    def _network_options(self) -> dict:
        names, props = self.network_annotations()
        return {"state_names": names, "properties": props}

    def network_text(self, fmt: str) -> str:
        """BIF or XMLBIF text of the network, states named and described
        (:meth:`network_annotations`); see :meth:`CBN.network_text`."""
        self._check_fitted()
        return self.cbn_.network_text(fmt, **self._network_options())

    def to_bif(self, path: str | os.PathLike) -> Path:
        """Write the network as BIF (:meth:`network_text`); returns ``path``."""
        self._check_fitted()
        return self.cbn_.to_bif(path, **self._network_options())

    def to_xmlbif(self, path: str | os.PathLike) -> Path:
        """Write the network as XMLBIF (:meth:`network_text`). Name the file ``.bifxml``:
        pyAgrum opens XMLBIF only under that extension. Returns ``path``."""
        self._check_fitted()
        return self.cbn_.to_xmlbif(path, **self._network_options())

    def to_pgmpy(self):
        self._check_fitted()
        return self.cbn_.to_pgmpy()

    @classmethod
    def from_dict(cls, content: Mapping) -> "CausalModel":
        """Rebuild from :meth:`to_dict` (no hash or version checks; see :func:`load_model`)."""
        config = content["config"]
        structure = Structure.from_dict(content["structure"])
        model = cls(bins=config["bins"], structure=structure, estimator=config["estimator"],
                    equivalent_sample_size=config["equivalent_sample_size"],
                    n_steps=config["n_steps"], test_size=config["test_size"],
                    random_state=config["random_state"])
        model._check_params()
        cbn = CBN.from_dict({"estimator": config["estimator"],
                             "equivalent_sample_size": config["equivalent_sample_size"],
                             **{k: content[k] for k in ("structure", "cardinality", "cpds",
                                                        "supports", "training")}})
        discretizer = Discretizer.from_dict(content["discretizer"])
        mismatch = [v for v in structure.nodes
                    if discretizer.cardinality_.get(v) != cbn.cardinality_[v]]
        if mismatch:
            raise ModelError(f"the discretizer and the CPDs disagree on the intervals of "
                             f"{mismatch}.")
        model.discretizer_ = discretizer
        model.cbn_ = cbn
        model.cardinality_ = cbn.cardinality_
        model.train_ids_ = tuple(str(s) for s in content["train_ids"])
        model.test_ids_ = tuple(str(s) for s in content["test_ids"])
        model.data_ = dict(content.get("data", {}))
        return model


def load_model(path: str | os.PathLike | bytes, *, name: str | None = None) -> CausalModel:
    """Read a model saved by :meth:`CausalModel.save`, refusing anything doubtful.

    Checks, in order: the file is JSON of format :data:`FORMAT_NAME`; its major format
    version is this library's (else refused: retrain); its SHA-256 content hash matches
    (else refused: edited by hand or corrupted); a different causalnav version only warns.

    Raises
    ------
    ModelError
        With the reason and what to do.
    """
    from . import __version__

    from .limits import limit_message, over

    retrain = "retrain with 'python -m causalnav train BUNDLE --out MODEL.json'"
    raw: bytes | None = None
    if isinstance(path, (bytes, bytearray)):  # an upload: the artifact's bytes
        raw, path = bytes(path), Path(name or "uploaded model")
        size = len(raw)
    else:
        path = Path(path)
        try:
            size = path.stat().st_size if path.is_file() else 0
        except OSError:
            size = 0  # read_bytes below reports it
    if over("model_bytes", size):
        raise ModelError(f"{str(path)!r}: " + limit_message("model_bytes", size,
                                                            "the model file"))
    if raw is None:
        try:
            raw = path.read_bytes()
        except OSError as err:
            raise ModelError(f"cannot read model {str(path)!r}: {err.strerror or err}; "
                             f"expected the JSON file written by 'train --out'.") from None
    try:
        document = json.loads(raw.decode("utf-8"))
    except RecursionError:  # brackets nested thousands deep
        raise ModelError(f"{str(path)!r} is not a causalnav model: its JSON nests deeper "
                         f"than Python can read; the file is corrupted or hostile; "
                         f"{retrain}.") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ModelError(f"{str(path)!r} is not a causalnav model: not valid JSON ({err}); "
                         f"the file is corrupted or of another kind; {retrain}.") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT_NAME:
        found = document.get("format") if isinstance(document, dict) else type(document).__name__
        raise ModelError(f"{str(path)!r} is not a causalnav model (format {found!r}, expected "
                         f"{FORMAT_NAME!r}); pass a file written by 'train --out'.")
    version = str(document.get("format_version"))
    if version.split(".")[0] != FORMAT_VERSION.split(".")[0]:
        raise ModelError(f"{str(path)!r} has model format version {version}, this causalnav "
                         f"{__version__} reads {FORMAT_VERSION.split('.')[0]}.x; {retrain} "
                         "(or use the causalnav version that wrote it).")
    stored = document.pop("sha256", None)
    try:
        actual = _sha256(document)
    except ValueError:  # NaN or infinity smuggled in
        actual = None
    if stored != actual:
        reason = "has no content hash" if stored is None else "fails its content-hash check"
        raise ModelError(f"{str(path)!r} {reason}: it was edited by hand or corrupted after "
                         f"it was saved; restore the original file or {retrain}.")
    if document.get("causalnav_version") != __version__:
        warnings.warn(f"{str(path)} was saved by causalnav {document.get('causalnav_version')}"
                      f"; this is {__version__}. It loads, but retrain if predictions matter.",
                      UserWarning, stacklevel=2)
    try:
        return CausalModel.from_dict(document)
    except ModelError as err:
        raise ModelError(f"{str(path)!r} is inconsistent: {err} {retrain}.") from None
    except (CausalNavError, KeyError, TypeError, ValueError, IndexError) as err:
        raise ModelError(f"{str(path)!r} is incomplete or malformed ({type(err).__name__}: "
                         f"{err}); {retrain}.") from None
