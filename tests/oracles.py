"""Reference implementations the fast paths are tested against (test oracles, not library).

* :func:`fit_pgmpy` -- :meth:`causalnav.model.cbn.CBN.fit`, the CPDs from pgmpy's own
  estimators;
* :func:`predict_proba_pgmpy` -- :meth:`CBN.predict_proba` by pgmpy's VariableElimination;
* :func:`split_val_f1_reference` -- one (test, validation) split and one Λ of the paper's
  protocol the straightforward way (Discretizer refitted, the CBN counted with pandas and
  queried sample by sample here), the reference of the Λ search in
  causalnav/evaluation/protocol.py;
* :func:`pair_f1_numpy` -- the search's counting, CPDs, posterior and F1 of one training set
  in numpy (what ``protocol._pair_scores`` ran before its compiled kernel), and
  :func:`f1_rows`, its F1 of many configurations by one matrix product.

They are slow (pgmpy takes seconds to import). ``tests/`` imports them as ``oracles``;
``benchmarks/`` puts ``tests/`` on ``sys.path`` to time the library against them.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping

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
        est = DiscreteBayesianEstimator(
            prior_type="BDeu", equivalent_sample_size=ess, state_names=state_names
        )
    network = DiscreteBayesianNetwork(list(structure.edges))
    network.add_nodes_from(structure.nodes)
    network.fit(data, estimator=est)
    cpds = {}
    for v in structure.nodes:
        cpd = network.get_cpds(v)
        if [list(cpd.state_names[x]) for x in cpd.variables] != [
            state_names[x] for x in cpd.variables
        ]:  # pragma: no cover - pgmpy change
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


def _cpd(counts: np.ndarray, estimator: str, ess: float) -> np.ndarray:
    """Family counts (axis 0 = the variable) to P(variable | parents), as pgmpy 1.1.2 does:
    MLE gives a parent configuration never seen 1 / card per state; BDeu adds
    ess / (card * configurations) to every cell. Written here, not taken from
    ``causalnav.model.cbn.estimate_cpd``, so the oracles do not share it."""
    counts = np.asarray(counts, dtype=float)
    if estimator == "mle":
        seen = counts.sum(axis=0, keepdims=True) > 0
        counts = np.where(seen, counts, 1.0)
    else:
        counts = counts + ess / counts.size
    return counts / counts.sum(axis=0, keepdims=True)


def _plain_cbn(
    train: pd.DataFrame,
    card: Mapping[str, int],
    parents: Mapping[str, list],
    estimator: str,
    ess: float,
) -> dict:
    """Every CPD by counting the rows of ``train`` (codes) with pandas."""
    cpds = {}
    for v, pa in parents.items():
        counts = np.zeros([card[x] for x in (v, *pa)])
        for key, n in train.groupby([v, *pa]).size().items():
            counts[key if isinstance(key, tuple) else (key,)] = n
        cpds[v] = _cpd(counts, estimator, ess)
    return cpds


def _plain_posterior(
    cpds: dict, parents: Mapping[str, list], outcomes: tuple, row: Mapping[str, int], target: str
) -> float:
    """P(target = 1 | the row's non-outcome codes), enumerating the outcomes' joint states.
    Only the CPDs of the outcomes and of their children depend on them; weights multiply
    the outcomes' first, then the children's, and sum in product order (the arithmetic of
    ``CBN.predict_proba``, so that a posterior at exactly 0.5 comes out the same). Evidence
    impossible under the model: the children are dropped (P(target | its parents))."""
    import itertools

    children = [v for v in parents if v not in outcomes and any(p in outcomes for p in parents[v])]
    num = den = num_own = den_own = 0.0
    for states in itertools.product((0, 1), repeat=len(outcomes)):
        values = {**row, **dict(zip(outcomes, states))}
        weight = 1.0
        for v in outcomes:
            weight = weight * cpds[v][tuple(values[x] for x in (v, *parents[v]))]
        own = weight
        for v in children:
            weight = weight * cpds[v][tuple(values[x] for x in (v, *parents[v]))]
        den, den_own = den + weight, den_own + own
        if values[target] == 1:
            num, num_own = num + weight, num_own + own
    return num / den if den > 0 else num_own / den_own


def _plain_f1(y: np.ndarray, pred: np.ndarray) -> float:
    """2 tp / (2 tp + fp + fn); NaN where that is 0 / 0 (``zero_division="exclude"``)."""
    tp = int(np.sum((y == 1) & (pred == 1)))
    den = 2 * tp + int(np.sum((y == 0) & (pred == 1))) + int(np.sum((y == 1) & (pred == 0)))
    return 2 * tp / den if den else float("nan")


def split_val_f1_reference(
    features,
    test_pid: str,
    val_pid: str,
    bins: Mapping[str, int],
    structure=None,
    estimator="mle",
    equivalent_sample_size=10.0,
    n_init: int = 1,
    random_state: int = 0,
    pgmpy: bool = False,
) -> tuple[float, float]:
    """Validation F1 (competence, intention) of one (test, validation) split and one Λ:
    a Discretizer fitted on every other participant's rated samples, then the CBN counted,
    normalised and queried here, one validation sample at a time (with ``pgmpy=True`` the
    CBN is fitted and queried by pgmpy). What the Λ search must reproduce. It takes the
    Discretizer from the library (k-means is tested against scikit-learn on its own) but
    none of the cross-validation's fold code nor the CBN's estimator."""
    from causalnav.model.discretize import Discretizer
    from causalnav.model.structure import DEFAULT_STRUCTURE, as_structure

    edges = list(as_structure(DEFAULT_STRUCTURE if structure is None else structure).edges)
    outcomes = ("competence", "intention")
    estimator = str(estimator).lower()
    pids = features.participant_ids.astype(str)
    rated = ~np.isnan(features.outcomes["competence"]) & ~np.isnan(features.outcomes["intention"])
    train_idx = np.flatnonzero(rated & (pids != test_pid) & (pids != val_pid))
    val_idx = np.flatnonzero(rated & (pids == val_pid))
    train = features.subset(train_idx)
    disc = Discretizer(bins=dict(bins), random_state=random_state, n_init=n_init).fit(train)
    card = disc.cardinality_
    train_codes = disc.transform(train).astype(np.int64)
    codes = disc.transform(features.subset(val_idx))
    if pgmpy:
        cbn = fit_pgmpy(CBN(edges, estimator, equivalent_sample_size), train_codes, card)
    else:
        nodes = {v for e in edges for v in e}
        parents = {v: [p for p, c in edges if c == v] for v in sorted(nodes)}
        cpds = _plain_cbn(train_codes, card, parents, estimator, float(equivalent_sample_size))
        rows = codes.drop(columns=list(outcomes)).astype(np.int64).to_dict("records")
    f1 = []
    for target in outcomes:
        if pgmpy:
            p = predict_proba_pgmpy(cbn, codes, target)
        else:
            p = np.array([_plain_posterior(cpds, parents, outcomes, r, target) for r in rows])
        y = features.outcomes[target][val_idx].astype(np.int64)
        f1.append(_plain_f1(y, (p >= 0.5).astype(np.int64)))
    return f1[0], f1[1]


def f1_rows(pred: np.ndarray, pos: np.ndarray, neg: np.ndarray) -> np.ndarray:
    """F1 per (configuration, participant): pred (J, n) bool; pos, neg (n, G) 0/1 masks of
    the high / low rated samples of each participant. NaN where 2 tp + fp + fn = 0."""
    p = pred.astype(np.float64)
    tp = p @ pos
    fp = p @ neg
    fn = pos.sum(axis=0) - tp
    den = 2 * tp + fp + fn
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, 2 * tp / den, np.nan)


def pair_f1_numpy(
    codes, grid, estimator: str, ess: float, fallbacks: list | None = None
) -> np.ndarray:
    """The Λ search's counting, CPDs, posterior and F1 in numpy, as
    ``causalnav.evaluation.protocol._pair_scores`` did them before the compiled kernel
    (``_search_kernel.pair_f1``), which must give this table exactly. ``codes``: a
    ``protocol._PairCodes`` (of ``grid`` or of a grid with more Λ). Returns (2 targets,
    2 participants, n_configurations). ``fallbacks``, if given, receives (number of
    (configuration, sample) cells with evidence impossible under MLE, how many of those the
    fallback labels 0 -- where the unguarded test would say 1), one entry per (Λ_P, Λ_H,
    target) that has any."""
    import itertools
    import math

    rot, pos, hum, ini, tot = codes.rot, codes.pos, codes.hum, codes.ini, codes.tot
    member = np.column_stack([codes.member == 0, codes.member == 1]).astype(float)
    y_tr, y_val = codes.y_tr, codes.y_val
    c_tr, n_tr = y_tr[:, 0], y_tr[:, 1]
    n_val = len(y_val)
    pos_neg = [
        (member * (y_val[:, ti] == 1)[:, None], member * (y_val[:, ti] == 0)[:, None])
        for ti in range(2)
    ]

    # The 25 (or |initial| x |total|) (Λ_I, Λ_T) combinations, stacked: combination j's
    # parent index (i * |T| + t) lives at offset start_it[j] of a flat (I, T) axis.
    combos = list(itertools.product(grid.initial, grid.total))
    q_it = np.array([ini[i][2] * tot[t][2] for i, t in combos], dtype=np.int64)  # (J,)
    start_it = np.concatenate([[0], np.cumsum(q_it)[:-1]])
    base_tr = 4 * np.stack(
        [
            s + ini[i][0] * tot[t][2] + tot[t][0]  # (J, n_tr)
            for s, (i, t) in zip(start_it, combos)
        ]
    )
    base_val = 4 * np.stack(
        [
            s + ini[i][1] * tot[t][2] + tot[t][1]  # (J, n_val)
            for s, (i, t) in zip(start_it, combos)
        ]
    )
    cn_tr = c_tr * 2 + n_tr
    Q = int(q_it.sum())
    n_h, n_r, n_j = len(grid.human), len(grid.rotation), len(combos)
    kR = np.array(grid.rotation, dtype=np.int64)
    r_tr = np.stack([rot[k][0] for k in grid.rotation])  # (R, n_tr)
    r_val = np.stack([rot[k][1] for k in grid.rotation])  # (R, n_val)
    out = np.full((2, 2, n_j, n_r, len(grid.position), n_h), np.nan)
    if estimator != "mle":
        # CBN: counts + ess / counts.size, counts.size = 2 * q (q = I*T*R*P parent configs).
        q_cells = q_it[None, :] * kR[:, None]  # (R, J) / kP

    for jp, kP in enumerate(grid.position):
        p_tr, p_val = pos[kP]
        # human_pos_change | competence, intention, robot_pos_change (parents in edge order),
        # one table per Λ_H: g[c][n] has shape (H, 1, 1, n_val)
        gs = []
        for kH in grid.human:
            h_tr, h_val = hum[kH]
            dims = (kH, 2, 2, kP)
            hc = np.bincount(
                np.ravel_multi_index((h_tr, c_tr, n_tr, p_tr), dims), minlength=math.prod(dims)
            ).reshape(dims)
            th = _cpd(hc, estimator, ess)
            gs.append([[th[h_val, c, n, p_val] for n in (0, 1)] for c in (0, 1)])
        g = [[np.stack([gh[c][n] for gh in gs])[:, None, None, :] for n in (0, 1)] for c in (0, 1)]
        # Counts N(u, c, n) of every (Λ_I, Λ_T) at once, one flat array per Λ_R: u = (r, p, it)
        # sits at ((r * kP + p) * Q + it) * 4 + (c, n), so a key is one sum of two
        # precomputed parts. One bincount per Λ_R keeps its keys in cache (twice as fast as
        # one bincount for every Λ_R at once).
        rp_tr = 4 * Q * (r_tr * kP + p_tr[None, :]) + cn_tr[None, :]  # (R, n_tr)
        rp_val = 4 * Q * (r_val * kP + p_val[None, :])  # (R, n_val)
        quad = np.arange(4)
        jv = np.empty((4, n_r, n_j, n_val), dtype=np.int64)  # (c, n) = 00 01 10 11 first
        for jr in range(n_r):
            joint = np.bincount((base_tr + rp_tr[jr]).ravel(), minlength=4 * Q * int(kR[jr]) * kP)
            # only the parent configurations of validation samples are ever looked up
            jv[:, jr] = np.moveaxis(joint[(base_val + rp_val[jr])[..., None] + quad], -1, 0)
        theta = {}
        # marginal counts (exact integers): competence sums out n, intention sums out c
        for name, (c0, c1) in (
            ("c", (jv[0] + jv[1], jv[2] + jv[3])),
            ("n", (jv[0] + jv[2], jv[1] + jv[3])),
        ):
            c0, c1 = c0.astype(np.float64), c1.astype(np.float64)
            if estimator == "mle":
                unseen = (c0 + c1) == 0
                c0 = np.where(unseen, 1.0, c0)
                c1 = np.where(unseen, 1.0, c1)
            else:
                alpha = np.array([[ess / int(2 * q * kP) for q in row] for row in q_cells])[
                    :, :, None
                ]
                c0, c1 = c0 + alpha, c1 + alpha
            total = c0 + c1
            theta[name] = (c0 / total, c1 / total)
        C0, C1 = theta["c"]
        N0, N1 = theta["n"]
        # CBN._posterior: states (c, n) in product order; weight = ((1*P(c))*P(n))*P(h|..),
        # den = ((w00 + w01) + w10) + w11; label 1 when num / den >= 0.5, compared here as
        # num >= 0.5 * den (the same for positive floats: rounding the quotient cannot cross
        # 0.5, and halving is exact).
        o00, o01, o10, o11 = C0 * N0, C0 * N1, C1 * N0, C1 * N1  # (R, J, n_val)
        preds = np.empty((2, n_h, n_r, n_j, n_val), dtype=bool)
        half_own = None
        for jh in range(n_h):  # one Λ_H at a time: (R, J, n_val) arrays stay in cache
            w00, w01 = o00 * g[0][0][jh], o01 * g[0][1][jh]
            w10, w11 = o10 * g[1][0][jh], o11 * g[1][1][jh]
            half = 0.5 * (((w00 + w01) + w10) + w11)
            np.greater_equal(w10 + w11, half, out=preds[0, jh])
            np.greater_equal(w01 + w11, half, out=preds[1, jh])
            if half.min() <= 0:  # evidence impossible under MLE: P(y | parents) there
                if half_own is None:
                    half_own = 0.5 * (((o00 + o01) + o10) + o11)
                impossible = half <= 0
                for ti, own in enumerate(((o10 + o11), (o01 + o11))):
                    fallback = (own >= half_own)[impossible]
                    if fallbacks is not None:
                        fallbacks.append((int(impossible.sum()), int((~fallback).sum())))
                    preds[ti, jh][impossible] = fallback
        for ti, pred in enumerate(preds):
            f1 = f1_rows(pred.reshape(-1, n_val), *pos_neg[ti])  # (H*R*J, 2)
            out[ti, :, :, :, jp, :] = f1.reshape(n_h, n_r, n_j, 2).transpose(3, 2, 1, 0)
    # (target, participant, I*T combos, R, P, H) -> configuration order (I, T, R, P, H)
    return out.reshape(2, 2, -1)
