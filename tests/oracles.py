"""Reference implementations the fast paths are tested against (test oracles, not library).

* :func:`fit_pgmpy` -- :meth:`causalnav.model.cbn.CBN.fit`, the CPDs from pgmpy's own
  estimators;
* :func:`predict_proba_pgmpy` -- :meth:`CBN.predict_proba` by pgmpy's VariableElimination;
* :func:`split_val_f1_reference` -- one (test, validation) split and one Λ of the paper's
  protocol the straightforward way (Discretizer + CBN refitted), the reference of the Λ
  search in causalnav/evaluation/protocol.py.

They are slow (pgmpy takes seconds to import). ``tests/`` imports them as ``oracles``;
``benchmarks/`` puts ``tests/`` on ``sys.path`` to time the library against them.
"""

from __future__ import annotations

import warnings
from typing import Mapping

import numpy as np
import pandas as pd

from causalnav.exceptions import ModelError
from causalnav.model.cbn import CBN, _as_codes


def fit_pgmpy(cbn: CBN, codes: pd.DataFrame, cardinality: Mapping[str, int]) -> CBN:
    """``cbn.fit(codes, cardinality)``, but the CPDs come from pgmpy's estimators."""
    from pgmpy.models import DiscreteBayesianNetwork
    from pgmpy.parameter_estimator import DiscreteBayesianEstimator, DiscreteMLE

    structure, estimator, ess, card, X = cbn._prepare(codes, cardinality)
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
    return cbn._store(structure, card, X, cpds)


def predict_proba_pgmpy(cbn: CBN, codes: pd.DataFrame, target: str) -> np.ndarray:
    """``cbn.predict_proba(codes, target)`` by pgmpy's VariableElimination: one query per
    distinct evidence row; NaN where pgmpy finds the evidence impossible."""
    with warnings.catch_warnings():  # pgmpy 1.1.2 warns about its own StructureScore
        warnings.simplefilter("ignore", FutureWarning)
        from pgmpy.inference import VariableElimination

    cbn._check_fitted()
    cbn._check_outcome(target)
    observed = cbn._observed()
    X = _as_codes(codes, observed, cbn.cardinality_, ModelError, "codes")
    inference = VariableElimination(cbn.to_pgmpy())
    unique, inverse = np.unique(X, axis=0, return_inverse=True)
    answers = np.empty(len(unique))
    for i, row in enumerate(unique):
        evidence = {v: int(k) for v, k in zip(observed, row)}
        factor = inference.query([target], evidence=evidence, show_progress=False)
        answers[i] = factor.values[factor.state_names[target].index(1)]
    return answers[np.asarray(inverse).ravel()]


def split_val_f1_reference(features, test_pid: str, val_pid: str, bins: Mapping[str, int],
                           structure=None, estimator="mle", equivalent_sample_size=10.0,
                           n_init: int = 1, random_state: int = 0,
                           pgmpy: bool = False) -> tuple[float, float]:
    """Validation F1 (competence, intention) of one (test, validation) split and one Λ:
    Discretizer + CBN fitted on every other participant (with ``pgmpy=True`` the CBN is
    fitted and queried by pgmpy). What the Λ search must reproduce."""
    from causalnav.evaluation.cv import _check_settings, _fit_fold, _rated
    from causalnav.evaluation.metrics import TARGETS, binary_scores

    settings = _check_settings(structure, estimator, equivalent_sample_size, random_state,
                               n_init, None)
    pids = features.participant_ids.astype(str)
    rated = _rated(features)
    train_idx = np.flatnonzero(rated & (pids != test_pid) & (pids != val_pid))
    val_idx = np.flatnonzero(rated & (pids == val_pid))
    disc, cbn = _fit_fold(features, train_idx, bins, settings)
    if pgmpy:
        train = features.subset(train_idx)
        cbn = fit_pgmpy(CBN(settings.structure, settings.estimator,
                            settings.equivalent_sample_size),
                        disc.transform(train), disc.cardinality_)
    codes = disc.transform(features.subset(val_idx))
    f1 = []
    for target in TARGETS:
        p = predict_proba_pgmpy(cbn, codes, target) if pgmpy else cbn.predict_proba(codes,
                                                                                    target)
        y = features.outcomes[target][val_idx].astype(np.int64)
        f1.append(binary_scores(y, (p >= 0.5).astype(np.int64), "exclude")["f1"])
    return f1[0], f1[1]
