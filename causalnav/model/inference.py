"""Exact queries on a fitted CBN: marginals, posteriors, mutual information.

The network is small (seven discrete nodes), so every query is one :func:`numpy.einsum`
over the CPDs: the joint ``P(X) = prod_v P(v | Pa(v))`` contracted onto the query's
variables, with evidence applied by slicing each CPD. Nothing is materialised beyond what
``einsum``'s contraction path needs, and pgmpy is not involved (the tests compare with
pgmpy's VariableElimination).

Used by the dashboard's Model page (mutual information of every variable with each outcome;
the posterior marginals of every node for one sample) and by the what-if editor.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from .._validation import check_choice
from ..exceptions import ConfigError

__all__ = [
    "marginal",
    "posterior_marginals",
    "mutual_information",
    "MutualInformation",
]


def _cbn(model: Any):
    """The fitted CBN of a CausalModel (or the CBN itself)."""
    cbn = getattr(model, "cbn_", model)
    if not hasattr(cbn, "cpds_"):
        raise ConfigError(
            "the model is not fitted; fit it (CausalModel().fit(bundle)) or "
            "load one (load_model(path)) first."
        )
    return cbn


def _check_evidence(cbn, evidence: Mapping[str, int] | None) -> dict[str, int]:
    out = {}
    for v, k in (evidence or {}).items():
        if v not in cbn.cardinality_:
            raise ConfigError(
                f"evidence names {v!r}, which is not a node of the network; "
                f"expected some of {', '.join(cbn.structure_.nodes)}."
            )
        if (
            isinstance(k, bool)
            or not isinstance(k, (int, np.integer))
            or not 0 <= k < cbn.cardinality_[v]
        ):
            raise ConfigError(
                f"evidence {v}={k!r}: expected an interval index 0..{cbn.cardinality_[v] - 1}."
            )
        out[v] = int(k)
    return out


def _contract(cbn, query: Sequence[str], evidence: Mapping[str, int]) -> np.ndarray:
    """Unnormalised P(query, evidence), one axis per query variable (in order)."""
    nodes = cbn.structure_.nodes
    letters = {v: i for i, v in enumerate(nodes)}  # einsum's sublist labels are ints
    operands: list = []
    for v in nodes:
        family = (v, *cbn.structure_.parents(v))
        cpd = np.asarray(cbn.cpds_[v], dtype=float)
        index = tuple(evidence[f] if f in evidence else slice(None) for f in family)
        operands.append(cpd[index])
        operands.append([letters[f] for f in family if f not in evidence])
    out = [letters[v] for v in query]
    # einsum's sublist form: operand, axes, operand, axes, ..., output axes
    return np.einsum(*operands, [*out], optimize=True) if operands else np.ones(())


def marginal(
    model, variables: Sequence[str] | str, evidence: Mapping[str, int] | None = None
) -> np.ndarray:
    """``P(variables | evidence)`` under the network, exact.

    Parameters
    ----------
    model : CausalModel or CBN
        Fitted.
    variables : str or sequence of str
        Query nodes (distinct, not in ``evidence``).
    evidence : mapping of str to int, optional
        Observed interval indices.

    Returns
    -------
    ndarray
        One axis per query variable; sums to 1. NaN everywhere if the evidence has
        probability zero under the model.

    Examples
    --------
    >>> from causalnav import load_model
    >>> m = load_model("assets/robot_following_sim.model.json")
    >>> p = marginal(m, "competence")
    >>> p.shape, round(float(p.sum()), 12)
    ((2,), 1.0)
    """
    cbn = _cbn(model)
    variables = [variables] if isinstance(variables, str) else list(variables)
    evidence = _check_evidence(cbn, evidence)
    bad = [v for v in variables if v not in cbn.cardinality_ or v in evidence]
    if bad or len(set(variables)) != len(variables):
        raise ConfigError(
            f"marginal of {variables}: expected distinct nodes of the network "
            f"that are not observed (problem: {bad or 'repeated names'})."
        )
    table = _contract(cbn, variables, evidence)
    total = float(table.sum())
    if total <= 0:
        return np.full(table.shape, np.nan)
    return table / total


def posterior_marginals(model, evidence: Mapping[str, int]) -> dict[str, np.ndarray]:
    """Every node's marginal given ``evidence`` (observed nodes get a one-hot vector).

    Returns
    -------
    dict of str to ndarray of shape (cardinality,)
        In network node order.
    """
    cbn = _cbn(model)
    evidence = _check_evidence(cbn, evidence)
    out = {}
    for v in cbn.structure_.nodes:
        if v in evidence:
            one = np.zeros(cbn.cardinality_[v])
            one[evidence[v]] = 1.0
            out[v] = one
        else:
            out[v] = marginal(cbn, v, evidence)
    return out


@dataclass(frozen=True)
class MutualInformation:
    """Mutual information of each variable with one outcome, under the network.

    Attributes
    ----------
    target : str
    bits : mapping of str to float
        ``I(variable; target)`` in bits, every other node of the network.
    target_entropy : float
        ``H(target)`` in bits (the upper bound of every value).
    """

    target: str
    bits: Mapping[str, float]
    target_entropy: float

    def ranked(self) -> list[tuple[str, float]]:
        """(variable, bits), most informative first (ties by name)."""
        return sorted(self.bits.items(), key=lambda kv: (-kv[1], kv[0]))


def _entropy_bits(p: np.ndarray) -> float:
    p = p[p > 0]
    return float(-(p * np.log2(p)).sum())


def mutual_information(
    model, target: str, variables: Iterable[str] | None = None
) -> MutualInformation:
    """``I(X; target)`` for every other node ``X`` (or ``variables``), exact, in bits.

    Computed from the pair marginals ``P(X, target)`` of the fitted network (not from the
    training counts): what the model believes, so a variable with no path to the target has
    zero.

    Examples
    --------
    >>> from causalnav import load_model
    >>> mi = mutual_information(load_model("assets/robot_following_sim.model.json"),
    ...                         "competence")
    >>> 0 <= min(mi.bits.values()) and max(mi.bits.values()) <= mi.target_entropy
    True
    """
    cbn = _cbn(model)
    check_choice("target", target, cbn.structure_.nodes)
    names = [v for v in (variables or cbn.structure_.nodes) if v != target]
    py = marginal(cbn, target)
    bits = {}
    for v in names:
        pxy = marginal(cbn, [v, target])
        px = pxy.sum(axis=1, keepdims=True)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(pxy > 0, pxy / (px * py[None, :]), 1.0)
        value = float((pxy * np.log2(ratio)).sum())
        bits[v] = max(0.0, value) if math.isfinite(value) else float("nan")
    return MutualInformation(
        target=target, bits=MappingProxyType(bits), target_entropy=_entropy_bits(py)
    )
