"""The Causal Bayesian Network of the paper (paper §III; docs/method.md "CBN") and its saved form.

Four pieces live here:

* :class:`Structure` -- the DAG as data (an edge list), validated once: no cycles, no unknown
  variables, every outcome has parents. It parses from and prints to ``a, b -> c, d`` text.
* :class:`CBN` -- an estimator on integer codes. ``fit`` counts with ``numpy.bincount`` and
  normalises (MLE or BDeu, exactly as pgmpy 1.1.2 does); ``predict_proba`` answers
  P(outcome = 1 | every observed variable) by enumerating the unobserved outcomes. pgmpy is
  the reference: the tests fit and query the same data with pgmpy (``tests/oracles.py``,
  through :meth:`CBN.to_pgmpy`) and prove the numbers agree.
* :class:`CausalModel` -- the bundle-level model: features, held-out split, discretizer and
  CBN, with the predictions table of ``predict``.
* The artifact -- :meth:`CausalModel.save` / :func:`load_model`: versioned JSON with a
  content hash (no pickle), plus BIF and XMLBIF export (written here: states ``c0``/``q0``/
  ``low``, their meaning in metres/degrees as properties; docs/export.md).

This is the only module that imports pgmpy, and only inside functions: importing
``pgmpy.models`` costs 2-3 s, and ``import causalnav`` must stay fast (a test checks it).
"""

from __future__ import annotations

import itertools
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from .._params import ParamsMixin
from .._validation import check_choice, check_interval
from ..exceptions import CausalNavError, ConfigError, ModelError, NotFittedError
from ..vocabulary import ESTIMATORS
from .artifact import _write_text
from .structure import DEFAULT_STRUCTURE, Structure, as_structure

__all__ = [
    "CBN",
]


_STATE_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")  # GeNIe / Netica: starts with a letter


# --- the estimator on integer codes ------------------------------------------------------------


def _check_frame(
    codes: pd.DataFrame, variables: Sequence[str], error: type[CausalNavError], what: str
) -> None:
    """``codes`` is a DataFrame with a column for each of ``variables``."""
    if not isinstance(codes, pd.DataFrame):
        raise error(
            f"{what}: got {type(codes).__name__}; expected a DataFrame of integer "
            "codes with one column per variable."
        )
    missing = [v for v in variables if v not in codes.columns]
    if missing:
        raise error(
            f"{what}: missing column(s) {missing}; expected codes for {', '.join(variables)}."
        )


def _as_codes(
    codes: pd.DataFrame,
    variables: Sequence[str],
    cardinality: Mapping[str, int],
    error: type[CausalNavError],
    what: str,
) -> np.ndarray:
    """Columns ``variables`` of ``codes`` as an int64 matrix, every value in [0, card)."""
    _check_frame(codes, variables, error, what)
    # Fast path for the hot loops of cross-validation: one float copy of the whole frame
    # (selecting columns first costs ~10x more in pandas), checked at once. Anything
    # irregular falls through to the per-column checks, which name the bad value.
    if all(dt.kind in "iufb" for dt in codes.dtypes):
        columns = list(codes.columns)
        values = codes.to_numpy(dtype=float, na_value=np.nan)[
            :, [columns.index(v) for v in variables]
        ]
        cards = np.array([cardinality[v] for v in variables], dtype=float)
        if not (
            ~np.isfinite(values) | (values != np.round(values)) | (values < 0) | (values >= cards)
        ).any():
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
        bad = (
            ~np.isfinite(values)
            | (values != np.round(values))
            | (values < 0)
            | (values >= cardinality[v])
        )
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise error(
                f"{what}: column '{v}' has {int(bad.sum())} value(s) that are not interval "
                f"codes 0..{cardinality[v] - 1} (first: {codes[v].iloc[i]!r} at row "
                f"{codes.index[i]!r}); encode the data with the same discretizer the model "
                "was fitted with."
            )
        out[:, j] = values.astype(np.int64)
    return out


def _family_counts(X: np.ndarray, columns: Sequence[int], dims: Sequence[int]) -> np.ndarray:
    """Counts of every configuration of ``X[:, columns]``, shape ``dims``."""
    if not columns:
        return np.array(len(X), dtype=np.int64)
    flat = np.ravel_multi_index(tuple(X[:, c] for c in columns), tuple(dims))
    return np.bincount(flat, minlength=math.prod(dims)).reshape(tuple(dims))


def estimate_cpd(counts: np.ndarray, estimator: str, ess: float) -> np.ndarray:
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

    def __init__(
        self,
        structure: Structure | str | Iterable = DEFAULT_STRUCTURE,
        estimator: str = "mle",
        equivalent_sample_size: float = 10.0,
    ):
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
    def check_params(self) -> tuple[Structure, str, float]:
        """Check the settings without fitting (as :meth:`fit` does first).

        Returns
        -------
        (Structure, str, float)
            The structure, the estimator's name and the equivalent sample size.

        Raises
        ------
        ConfigError
            A structure, estimator or equivalent sample size that cannot be used.
        """
        structure = as_structure(self.structure)
        estimator = self.estimator.lower() if isinstance(self.estimator, str) else self.estimator
        estimator = check_choice("estimator", estimator, ESTIMATORS)
        ess = check_interval(
            "equivalent_sample_size",
            self.equivalent_sample_size,
            low=0,
            expected="a positive number",
            hint="the BDeu prior's; e.g. 10",
        )
        return structure, estimator, ess

    def _prepare(self, codes: pd.DataFrame, cardinality: Mapping[str, int]):
        structure, estimator, ess = self.check_params()
        nodes = structure.nodes
        card: dict[str, int] = {}
        for v in nodes:
            k = cardinality.get(v) if isinstance(cardinality, Mapping) else None
            if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)) or k < 1:
                raise ConfigError(
                    f"cardinality of '{v}' is {k!r}; expected a positive int "
                    "(the number of intervals) for every node."
                )
            if v in structure.outcomes and k < 2:
                raise ConfigError(f"cardinality of outcome '{v}' is {k}; expected 2 (low/high).")
            card[v] = int(k)
        _check_frame(codes, nodes, ConfigError, "codes")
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
                "Train on a bundle with competence and intention ratings."
            )
        X = _as_codes(codes if rated.all() else codes.loc[rated], nodes, card, ConfigError, "codes")
        return structure, estimator, ess, card, X

    def _store(
        self,
        structure: Structure,
        card: dict,
        X: np.ndarray,
        cpds: dict[str, np.ndarray],
        family_counts: Mapping | None = None,
    ) -> CBN:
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
            family_counts = {
                o: _family_counts(
                    X,
                    [structure.nodes.index(v) for v in (o, *structure.parents(o))],
                    [card[v] for v in (o, *structure.parents(o))],
                )
                for o in structure.outcomes
            }
        self.supports_ = {o: family_counts[o].sum(axis=0) for o in structure.outcomes}
        return self

    def fit(self, codes: pd.DataFrame, cardinality: Mapping[str, int]) -> CBN:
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
            cpds[v] = estimate_cpd(counts[v], estimator, ess)
        return self._store(structure, card, X, cpds, counts)

    # queries on the fitted model
    def _check_fitted(self) -> None:
        if not hasattr(self, "cpds_"):
            raise NotFittedError(
                "this CBN is not fitted yet; call fit(codes, cardinality) "
                "first (or load a saved model with load_model)."
            )

    def _check_outcome(self, target: str) -> str:
        return check_choice(
            "target", target, self.structure_.outcomes, hint="the outcomes of the structure"
        )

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
            raise ConfigError(
                f"support_table: variables {variables} must be distinct nodes "
                f"of the structure ({', '.join(nodes)})."
            )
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
        factors = [v for v in s.nodes if v in outcomes or any(p in outcomes for p in s.parents(v))]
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
                    weight = weight * self.cpds_[v][tuple(values[x] for x in (v, *s.parents(v)))]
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
            cpds.append(
                TabularCPD(
                    v,
                    card[v],
                    self.cpds_[v].reshape(card[v], -1),
                    evidence=pa or None,
                    evidence_card=[card[p] for p in pa] or None,
                    state_names={x: list(range(card[x])) for x in [v, *pa]},
                )
            )
        network.add_cpds(*cpds)
        network.check_model()
        return network

    def _state_names(self, state_names: Mapping[str, Sequence[str]] | None) -> dict:
        """Each variable's state names: given ones (checked), else ``s0``, ``s1``, ..."""
        card = self.cardinality_
        names = {v: [f"s{k}" for k in range(card[v])] for v in self.structure_.nodes}
        for v, given in (state_names or {}).items():
            given = [str(g) for g in given]
            if (
                v not in names
                or len(given) != card[v]
                or len(set(given)) != len(given)
                or not all(_STATE_NAME.fullmatch(g) for g in given)
            ):
                raise ModelError(
                    f"state names {given!r} for {v!r}: expected {card.get(v)} "
                    "distinct names that start with a letter and hold only "
                    "letters, digits and '_' (BN tools such as GeNIe and "
                    "Netica require that)."
                )
            names[v] = given
        return names

    def network_text(
        self,
        fmt: str,
        *,
        state_names: Mapping[str, Sequence[str]] | None = None,
        properties: Mapping[str, Sequence[tuple[str, str]]] | None = None,
        name: str = "causalnav",
    ) -> str:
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
        props = {
            v: [(str(k), str(x)) for k, x in (properties or {}).get(v, ())]
            for v in self.structure_.nodes
        }
        for v, items in props.items():
            for k, x in items:
                if ";" in k + x or not (k + x).isascii() or "\n" in k + x:
                    raise ModelError(
                        f"property {k!r} = {x!r} of {v!r}: expected ASCII text "
                        "without ';' or line breaks."
                    )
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
                        values = ", ".join(num(p) for p in table[(slice(None),) + combo])
                        out.append(f"    ({states}) {values};")
                out.append("}")
            return "\n".join(out) + "\n"
        out = [
            '<?xml version="1.0" encoding="UTF-8"?>',
            '<BIF VERSION="0.3">',
            "<NETWORK>",
            f"<NAME>{escape(name)}</NAME>",
        ]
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
            flat = np.moveaxis(self.cpds_[v], 0, -1).ravel()  # child fastest
            out.append(f"    <TABLE>{' '.join(num(p) for p in flat)}</TABLE>")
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
            "cpds": {
                v: {"parents": list(s.parents(v)), "values": self.cpds_[v].tolist()}
                for v in s.nodes
            },
            "supports": {
                o: {"parents": list(s.parents(o)), "counts": self.supports_[o].tolist()}
                for o in s.outcomes
            },
            "training": {
                "variables": list(s.nodes),
                "n_rows": self.n_train_,
                "configurations": self.train_configurations_.tolist(),
                "counts": self.train_counts_.tolist(),
            },
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> CBN:
        """Rebuild a fitted CBN from :meth:`to_dict`; ModelError if it does not add up."""
        structure = Structure.from_dict(data["structure"])
        cbn = cls(
            structure=structure,
            estimator=data["estimator"],
            equivalent_sample_size=data["equivalent_sample_size"],
        )
        card = {v: int(data["cardinality"][v]) for v in structure.nodes}
        cpds = {}
        for v in structure.nodes:
            entry = data["cpds"][v]
            if list(entry["parents"]) != list(structure.parents(v)):
                raise ModelError(
                    f"the CPD of '{v}' lists parents {entry['parents']}, but the "
                    f"structure says {list(structure.parents(v))}."
                )
            values = np.asarray(entry["values"], dtype=float)
            shape = (card[v], *(card[p] for p in structure.parents(v)))
            if values.shape != shape or not np.allclose(values.sum(axis=0), 1.0, atol=1e-9):
                raise ModelError(
                    f"the CPD of '{v}' has shape {values.shape} (expected "
                    f"{shape}) or columns that do not sum to 1."
                )
            cpds[v] = values
        training = data["training"]
        if list(training["variables"]) != list(structure.nodes):
            raise ModelError("the training table's columns do not match the structure's nodes.")
        configurations = np.asarray(training["configurations"], dtype=np.int64).reshape(
            -1, len(structure.nodes)
        )
        counts = np.asarray(training["counts"], dtype=np.int64)
        limits = np.array([card[v] for v in structure.nodes])
        if (
            len(counts) != len(configurations)
            or (configurations < 0).any()
            or (configurations >= limits).any()
            or (counts <= 0).any()
        ):
            raise ModelError("the training table has codes outside the cardinalities.")
        X = np.repeat(configurations, counts, axis=0)
        cbn.check_params()
        return cbn._store(structure, card, X, cpds)
