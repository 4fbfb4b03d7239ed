"""The paper's hyper-parameter protocol: the Λ grid search, nested CV, evaluate().
"""

from __future__ import annotations

import itertools
import math
import os
import time
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np

from .._validation import check_choice, invalid
from ..exceptions import ConfigError
from ..vocabulary import PROTOCOLS
from .cv import (
    _check_baseline,
    _check_jobs,
    _check_participants,
    _check_settings,
    _evaluate_with_bins,
    _features_of,
    _progress,
    _rated,
    evaluate_lopo,
)
from .grid import BinGrid, BinSelection, _as_grid
from .metrics import _SCALAR_VARS, TARGETS
from .result import EvaluationResult

__all__ = [
    "evaluate",
    "evaluate_paper_protocol",
    "search_bins",
]


#
# Cost model (docs/evaluation.md). Ordered splits (t, v) and (v, t) train on the same 58
# participants, so each unordered pair {a, b} is one training set scored on a and on b
# (1,770 training sets for 60 participants). Per training set:
#   * k-means once per Λ of each series variable (11 + 11 + 1 fits) and quantile edges per
#     Λ of each scalar (5 + 5) -- exactly the Discretizer's own functions and seeds;
#   * with every sample observed, P(c | evidence) only involves the CPDs of competence,
#     intention (parents I, T, R, P) and human_pos_change (parents c, n, P); the other CPDs
#     cancel. So per configuration only the joint counts N(u, c, n) over the parent
#     configuration u = (I, T, R, P) are needed, and the human table depends on Λ_P alone;
#   * for each (Λ_R, Λ_P) pair, ONE bincount counts N(u, c, n) for all 25 (Λ_I, Λ_T)
#     combinations at once (each combination gets its own offset in one flat array); the
#     competence and intention counts are its marginals (additivity over n resp. c).
# Counts are NOT additive across splits: every split refits the discretizer, so a sample's
# interval can differ between splits (subtracting held-out counts from full-data counts
# would leak the held-out participants into the intervals).
# The arithmetic below repeats CBN.fit / CBN.predict_proba operation by operation, so the
# probabilities are bit-identical to a plain Discretizer + CBN refit (tests check this).


@dataclass(frozen=True, eq=False)
class _SearchData:
    """The arrays the search kernel needs (rated samples only), cheap to send to workers."""

    series: Mapping[str, np.ndarray]
    scalars: Mapping[str, np.ndarray]
    y: np.ndarray          # (n, 2) int, competence / intention
    groups: np.ndarray     # (n,) int participant index
    distinct: Mapping[str, int]  # distinct series per series variable, all samples


def _search_data(features) -> tuple[_SearchData, tuple[str, ...]]:
    from ..model.features import SERIES_VARIABLES

    rated = _rated(features)
    pids, groups = np.unique(features.participant_ids[rated].astype(str), return_inverse=True)
    series = {v: np.ascontiguousarray(features.series[v][rated]) for v in SERIES_VARIABLES}
    data = _SearchData(
        series=series,
        scalars={v: np.ascontiguousarray(features.scalars[v][rated]) for v in _SCALAR_VARS},
        y=np.column_stack([features.outcomes[t][rated] for t in TARGETS]).astype(np.int64),
        groups=groups.astype(np.int64),
        distinct={v: int(len(np.unique(x, axis=0))) for v, x in series.items()})
    return data, tuple(str(p) for p in pids)


def _series_seeds(random_state: int) -> dict[str, int]:
    """The k-means seed of each series variable, drawn exactly as ``Discretizer.fit`` does."""
    from .._random import check_random_state, derive_seed
    from ..model.features import SERIES_VARIABLES

    rng = check_random_state(random_state)
    return {var: derive_seed(rng) for var in SERIES_VARIABLES}


def _f1_rows(pred: np.ndarray, pos: np.ndarray, neg: np.ndarray) -> np.ndarray:
    """F1 per (configuration, participant): pred (J, n) bool; pos, neg (n, G) 0/1 masks of
    the high / low rated samples of each participant. NaN where 2 tp + fp + fn = 0."""
    p = pred.astype(np.float64)
    tp = p @ pos
    fp = p @ neg
    fn = pos.sum(axis=0) - tp
    den = 2 * tp + fp + fn
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, 2 * tp / den, np.nan)


def _search_codes(data: _SearchData, train: np.ndarray, var: str, ks: Sequence[int],
                  seeds: Mapping[str, int], n_init: int,
                  refit: bool = False) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Codes of series variable ``var`` for every Λ in ``ks`` when k-means is fitted on the
    ``train`` rows: ``{k: (codes of train rows, codes of the other rows)}``.

    The centroids equal ``Discretizer.fit``'s k-means bit for bit (``KMeansData``) and the
    codes equal ``Discretizer.transform``'s (``nearest_checked``); tests check both.
    ``refit=True`` does it the plain way instead -- one ``KMeans.fit`` per Λ and
    ``nearest_centre`` (the Discretizer's own functions), the baseline benchmarks compare with.
    """
    from ..model.discretize import (KMeansData, kmeans_fit_ordered, nearest_centre,
                                    nearest_checked)

    X = data.series[var]
    Xtr = X[train]
    n_val = int(len(X) - len(Xtr))
    # distinct(train) >= distinct(all) - n_val: count exactly only when that bound fails
    if data.distinct[var] - n_val < max(ks):
        distinct = len(np.unique(Xtr, axis=0))
        if max(ks) > distinct:
            raise ConfigError(f"Λ={max(ks)} clusters for {var!r} but a training split has "
                              f"only {distinct} distinct series; shrink the grid")
    out = {}
    if refit:
        for k in ks:
            codes = nearest_centre(X, kmeans_fit_ordered(Xtr, k, seeds[var], n_init))
            out[int(k)] = (codes[train], codes[~train])
        return out
    centroids = KMeansData(Xtr).centroids_many(ks, seeds[var], n_init)
    x_norms = (X ** 2).sum(axis=1)
    Xt = np.ascontiguousarray(X.T)
    for k in ks:
        codes = nearest_checked(X, centroids[k], x_norms, Xt)
        out[int(k)] = (codes[train], codes[~train])
    return out


def _pair_scores(data: _SearchData, pair: tuple[int, int], grid: BinGrid, estimator: str,
                 ess: float, n_init: int, seeds: Mapping[str, int],
                 refit: bool = False) -> np.ndarray:
    """Validation F1 of every configuration for the training set "all but ``pair``".

    Returns
    -------
    ndarray of shape (2 targets, 2 validation participants (pair order), n_configurations)
        NaN where F1 is undefined (no high rating and no high prediction).
    """
    from ..model.cbn import estimate_cpd
    from ..model.discretize import bin_index, quantile_edges

    a, b = pair
    train = (data.groups != a) & (data.groups != b)
    val = ~train
    member = np.column_stack([data.groups[val] == a, data.groups[val] == b]).astype(float)
    y_tr, y_val = data.y[train], data.y[val]
    c_tr, n_tr = y_tr[:, 0], y_tr[:, 1]
    n_train, n_val = int(train.sum()), int(val.sum())
    pos_neg = [(member * (y_val[:, ti] == 1)[:, None], member * (y_val[:, ti] == 0)[:, None])
               for ti in range(2)]

    def scalar_codes(var, ks):
        x = data.scalars[var]
        out = {}
        for k in ks:
            if k > n_train:
                raise ConfigError(f"Λ={k} quantile bins for {var!r} but a training split has "
                                  f"only {n_train} samples; shrink the grid")
            e, _ = quantile_edges(x[train], k, var)
            out[k] = (bin_index(x[train], e), bin_index(x[val], e), len(e) - 1)
        return out

    rot = _search_codes(data, train, "robot_rotation_change", grid.rotation, seeds, n_init,
                        refit)
    pos = _search_codes(data, train, "robot_pos_change", grid.position, seeds, n_init, refit)
    hum = _search_codes(data, train, "human_pos_change", grid.human, seeds, n_init, refit)
    ini = scalar_codes("initial_robot_rotation", grid.initial)
    tot = scalar_codes("total_robot_rotation", grid.total)

    # The 25 (or |initial| x |total|) (Λ_I, Λ_T) combinations, stacked: combination j's
    # parent index (i * |T| + t) lives at offset start_it[j] of a flat (I, T) axis.
    combos = list(itertools.product(grid.initial, grid.total))
    q_it = np.array([ini[i][2] * tot[t][2] for i, t in combos], dtype=np.int64)   # (J,)
    start_it = np.concatenate([[0], np.cumsum(q_it)[:-1]])
    base_tr = 4 * np.stack([s + ini[i][0] * tot[t][2] + tot[t][0]                # (J, n_tr)
                            for s, (i, t) in zip(start_it, combos)])
    base_val = 4 * np.stack([s + ini[i][1] * tot[t][2] + tot[t][1]               # (J, n_val)
                             for s, (i, t) in zip(start_it, combos)])
    cn_tr = c_tr * 2 + n_tr
    Q = int(q_it.sum())
    n_h, n_r, n_j = len(grid.human), len(grid.rotation), len(combos)
    kR = np.array(grid.rotation, dtype=np.int64)
    r_tr = np.stack([rot[k][0] for k in grid.rotation])                          # (R, n_tr)
    r_val = np.stack([rot[k][1] for k in grid.rotation])                         # (R, n_val)
    out = np.full((2, 2, n_j, n_r, len(grid.position), n_h), np.nan)
    if estimator != "mle":
        # CBN: counts + ess / counts.size, counts.size = 2 * q (q = I*T*R*P parent configs).
        q_cells = q_it[None, :] * kR[:, None]                                     # (R, J) / kP

    for jp, kP in enumerate(grid.position):
        p_tr, p_val = pos[kP]
        # human_pos_change | competence, intention, robot_pos_change (parents in edge order),
        # one table per Λ_H: g[c][n] has shape (H, 1, 1, n_val)
        gs = []
        for kH in grid.human:
            h_tr, h_val = hum[kH]
            dims = (kH, 2, 2, kP)
            hc = np.bincount(np.ravel_multi_index((h_tr, c_tr, n_tr, p_tr), dims),
                             minlength=math.prod(dims)).reshape(dims)
            th = estimate_cpd(hc, estimator, ess)
            gs.append([[th[h_val, c, n, p_val] for n in (0, 1)] for c in (0, 1)])
        g = [[np.stack([gh[c][n] for gh in gs])[:, None, None, :] for n in (0, 1)]
             for c in (0, 1)]
        # Counts N(u, c, n) of every (Λ_I, Λ_T) at once, one flat array per Λ_R: u = (r, p, it)
        # sits at ((r * kP + p) * Q + it) * 4 + (c, n), so a key is one sum of two
        # precomputed parts. One bincount per Λ_R keeps its keys in cache (twice as fast as
        # one bincount for every Λ_R at once).
        rp_tr = 4 * Q * (r_tr * kP + p_tr[None, :]) + cn_tr[None, :]              # (R, n_tr)
        rp_val = 4 * Q * (r_val * kP + p_val[None, :])                             # (R, n_val)
        quad = np.arange(4)
        jv = np.empty((4, n_r, n_j, n_val), dtype=np.int64)  # (c, n) = 00 01 10 11 first
        for jr in range(n_r):
            joint = np.bincount((base_tr + rp_tr[jr]).ravel(), minlength=4 * Q * int(kR[jr]) * kP)
            # only the parent configurations of validation samples are ever looked up
            jv[:, jr] = np.moveaxis(joint[(base_val + rp_val[jr])[..., None] + quad], -1, 0)
        theta = {}
        # marginal counts (exact integers): competence sums out n, intention sums out c
        for name, (c0, c1) in (("c", (jv[0] + jv[1], jv[2] + jv[3])),
                               ("n", (jv[0] + jv[2], jv[1] + jv[3]))):
            c0, c1 = c0.astype(np.float64), c1.astype(np.float64)
            if estimator == "mle":
                unseen = (c0 + c1) == 0
                c0 = np.where(unseen, 1.0, c0)
                c1 = np.where(unseen, 1.0, c1)
            else:
                alpha = np.array([[ess / int(2 * q * kP) for q in row]
                                  for row in q_cells])[:, :, None]
                c0, c1 = c0 + alpha, c1 + alpha
            total = c0 + c1
            theta[name] = (c0 / total, c1 / total)
        C0, C1 = theta["c"]
        N0, N1 = theta["n"]
        # CBN._posterior: states (c, n) in product order; weight = ((1*P(c))*P(n))*P(h|..),
        # den = ((w00 + w01) + w10) + w11; label 1 when num / den >= 0.5, compared here as
        # num >= 0.5 * den (the same for positive floats: rounding the quotient cannot cross
        # 0.5, and halving is exact).
        o00, o01, o10, o11 = C0 * N0, C0 * N1, C1 * N0, C1 * N1                      # (R, J, n_val)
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
                    preds[ti, jh][impossible] = (own >= half_own)[impossible]
        for ti, pred in enumerate(preds):
            f1 = _f1_rows(pred.reshape(-1, n_val), *pos_neg[ti])                      # (H*R*J, 2)
            out[ti, :, :, :, jp, :] = f1.reshape(n_h, n_r, n_j, 2).transpose(3, 2, 1, 0)
    # (target, participant, I*T combos, R, P, H) -> configuration order (I, T, R, P, H)
    return out.reshape(2, 2, -1)


def _pair_batch(data, pairs, grid, estimator, ess, n_init, seeds, refit=False) -> list:
    from ..model.discretize import single_thread

    # One thread, as Discretizer.fit runs k-means; entered once per batch (cheap).
    with single_thread():
        return [(pair, _pair_scores(data, pair, grid, estimator, ess, n_init, seeds, refit))
                for pair in pairs]


def search_bins(data, grid: BinGrid | str = "paper", *, select_on: str = "mean",
                estimator: str = "mle", equivalent_sample_size: float = 10.0,
                structure=None, n_init: int = 1, random_state: int = 0, n_steps: int = 8,
                n_jobs: int = 1, pairs: Sequence[tuple[str, str]] | None = None,
                progress: bool | None = None, zero_division: str = "zero",
                keep_splits: bool | None = None) -> BinSelection:
    """Validation F1 of every Λ configuration on every (test, validation) split.

    For P participants there are P (P - 1) ordered splits; the training set of (t, v) is
    every other participant's rated samples, on which the Discretizer (k-means with
    ``n_init`` restarts and the Discretizer's own seeds; quantile edges) and the CBN are
    fitted for each configuration; F1 is measured on v. The result supports the paper's
    selection (best mean over all splits) and the strict nested one (per test participant).

    Parameters
    ----------
    data : Bundle or Features
    grid : BinGrid or {"paper", "paper-human4", "quick"}
    select_on : {"mean", "competence", "intention"}
        Criterion: the average of both targets' mean validation F1 (one Λ serves both
        outcomes of the network), or one target's.
    estimator, equivalent_sample_size, structure
        The CBN. The vectorised path needs the default structure.
    n_init : int
        k-means restarts during the search (default 1: the cost is dominated by k-means).
    random_state : int
    n_jobs : int
        Training sets in parallel (joblib; any joblib backend -- e.g. inside
        :func:`dask_backend` -- distributes them). Results do not depend on it.
    pairs : sequence of (participant, participant), optional
        Only these unordered pairs (each gives two ordered splits); default every pair.
        Benchmarks time a subset and extrapolate.
    progress : bool or None
        Progress bar on stderr; None = only when stderr is a terminal.
    zero_division : {"zero", "exclude"}
        An undefined validation F1 counts as 0 in the criterion (default) or is left out.
    keep_splits : bool or None
        Keep every split's F1 in ``BinSelection.val_f1``; None = when it takes at most
        64 MB.

    Returns
    -------
    BinSelection
        Per test participant and configuration, the sum and count of the validation F1.
    """
    from joblib import delayed

    from ..model.structure import DEFAULT_STRUCTURE, as_structure

    t0 = time.perf_counter()
    grid = _as_grid(grid)
    check_choice("select_on", select_on, ("mean", *TARGETS))
    settings = _check_settings(structure, estimator, equivalent_sample_size, random_state,
                               n_init, None, zero_division=zero_division)
    if as_structure(settings.structure).edges != DEFAULT_STRUCTURE.edges:
        raise ConfigError("the Λ search's vectorised path supports the default structure only; "
                          "evaluate a custom structure with protocol 'lopo' and explicit bins")
    n_jobs = _check_jobs(n_jobs)
    _, features = _features_of(data, n_steps)
    _check_participants(features, 3)
    sdata, pids = _search_data(features)
    index = {p: i for i, p in enumerate(pids)}
    if pairs is None:
        todo = list(itertools.combinations(range(len(pids)), 2))
    else:
        try:
            todo = sorted({tuple(sorted((index[str(a)], index[str(b)]))) for a, b in pairs})
        except KeyError as err:
            raise ConfigError(f"pairs name participant {err.args[0]!r}, which has no rated "
                              f"samples; expected ids such as {pids[0]!r}") from None
        if any(a == b for a, b in todo):
            raise ConfigError("a pair must name two different participants")
    seeds = _series_seeds(settings.random_state)
    # up to 8 training sets per task (the 1,770 of 60 participants: 222 tasks), but at least
    # one task per worker
    workers = n_jobs if n_jobs > 0 else (os.cpu_count() or 1)
    per_task = max(1, min(8, len(todo) // workers))
    chunks = [todo[i:i + per_task] for i in range(0, len(todo), per_task)]
    tasks = [delayed(_pair_batch)(sdata, chunk, grid, settings.estimator,
                                  settings.equivalent_sample_size, settings.n_init, seeds)
             for chunk in chunks]
    P = len(pids)
    if keep_splits is None:
        keep_splits = 2 * P * P * grid.size * 8 <= 64 * 2**20
    val_f1 = np.full((2, P, P, grid.size), np.nan) if keep_splits else None
    f1_sum = np.zeros((2, P, grid.size))
    n_defined = np.zeros((2, P, grid.size), dtype=np.int32)
    n_computed = np.zeros(P, dtype=np.int64)
    bar = _progress(len(todo), f"Λ search ({grid.size} configurations)", progress)
    try:
        from joblib import Parallel

        # In pair order whatever n_jobs is, so the float sums (and the selection) are the same.
        runner = (map(lambda t: t[0](*t[1], **t[2]), tasks) if n_jobs == 1 or len(tasks) <= 1
                  else Parallel(n_jobs=n_jobs, return_as="generator")(tasks))
        for batch in runner:
            for (a, b), f1 in batch:
                for t, v, col in ((b, a, 0), (a, b, 1)):  # (test, validation, column)
                    f = f1[:, col]
                    ok = ~np.isnan(f)
                    f1_sum[:, t] += np.where(ok, f, 0.0)
                    n_defined[:, t] += ok
                    n_computed[t] += 1
                    if val_f1 is not None:
                        val_f1[:, t, v] = f
            bar.update(len(batch))
    finally:
        bar.close()
    return BinSelection(grid=grid, participants=pids, f1_sum=f1_sum, n_defined=n_defined,
                        n_computed=n_computed, select_on=select_on, n_splits=2 * len(todo),
                        seconds=time.perf_counter() - t0,
                        zero_division=settings.zero_division, val_f1=val_f1)


def evaluate_paper_protocol(data, *, grid: BinGrid | str = "paper", nested: bool = False,
                            select_on: str = "mean", baseline: str | None = "rf",
                            structure=None, estimator: str = "mle",
                            equivalent_sample_size: float = 10.0, search_n_init: int = 1,
                            n_init: int = 10, random_state: int = 0, n_steps: int = 8,
                            rf_params: Mapping[str, Any] | None = None, n_jobs: int = 1,
                            progress: bool | None = None, keep_models: bool = False,
                            zero_division: str = "zero",
                            selection: "BinSelection | None" = None) -> EvaluationResult:
    """The paper's protocol: select Λ on (test, validation) splits, then LOPO with it.

    ``nested=False`` (protocol ``"paper"``): Λ with the best mean validation F1 over all
    P (P - 1) splits, then one LOPO with that Λ (as the paper; the selection has seen every
    participant as a validation participant, so its LOPO is slightly optimistic).
    ``nested=True`` (protocol ``"nested"``): for each outer test participant t, Λ_t is the
    best mean over the splits (t, v) only -- t's data never enters its own selection -- and
    fold t of the LOPO uses Λ_t. Both come from one :func:`search_bins` table.

    Parameters are those of :func:`search_bins` and :func:`evaluate_lopo`;
    ``search_n_init`` is the k-means restarts during the search, ``n_init`` in the final
    LOPO (where it matches ``train``). ``selection``: a :func:`search_bins` result on the
    same data to select from instead of searching again (so one search serves both
    protocols); its grid, criterion and zero-division policy are used, ``grid``,
    ``select_on`` and ``search_n_init`` are then ignored.
    """
    t_start = time.perf_counter()
    bundle, features = _features_of(data, n_steps)
    _check_baseline(baseline, bundle)
    timing = {"features": time.perf_counter() - t_start}
    if selection is None:
        selection = search_bins(features, grid, select_on=select_on, estimator=estimator,
                                equivalent_sample_size=equivalent_sample_size,
                                structure=structure, n_init=search_n_init,
                                random_state=random_state, n_jobs=n_jobs, progress=progress,
                                zero_division=zero_division)
    elif not isinstance(selection, BinSelection):
        raise ConfigError(f"selection must be a search_bins result, got "
                          f"{type(selection).__name__}")
    else:
        pids = tuple(str(p) for p in np.unique(features.participant_ids[_rated(features)]))
        if tuple(selection.participants) != pids:
            raise ConfigError("selection was searched on other participants than this data's; "
                              "run search_bins on the same bundle")
        select_on, zero_division = selection.select_on, selection.zero_division
    timing["search"] = selection.seconds
    best = selection.grid.bins_of(selection.best())
    fold_bins = None
    bins = best
    if nested:
        fold_bins = {p: selection.grid.bins_of(selection.best_for_test(p))
                     for p in selection.participants}
        # the headline Λ of a nested run: the most frequent per-fold choice
        keys = [tuple(sorted(b.items())) for b in fold_bins.values()]
        bins = dict(max(set(keys), key=lambda k: (keys.count(k), -keys.index(k))))
    result = _evaluate_with_bins(bundle, features, "nested" if nested else "paper", bins,
                                 selection, baseline, structure, estimator,
                                 equivalent_sample_size, n_init, random_state, rf_params,
                                 n_jobs, progress, keep_models, timing, t_start, fold_bins,
                                 zero_division=zero_division)
    config = dict(result.config)
    config.update({"grid": selection.grid.to_dict(), "select_on": select_on,
                   "search_n_init": search_n_init})
    return replace(result, config=MappingProxyType(config))


def evaluate(data, protocol: str = "lopo", **kwargs) -> EvaluationResult:
    """Dispatch to :func:`evaluate_lopo` (``"lopo"``) or :func:`evaluate_paper_protocol`
    (``"paper"``, ``"nested"``). ``grid`` is ignored by ``"lopo"``."""
    if protocol == "lopo":
        kwargs.pop("grid", None)
        kwargs.pop("select_on", None)
        kwargs.pop("search_n_init", None)
        return evaluate_lopo(data, **kwargs)
    if protocol in ("paper", "nested"):
        return evaluate_paper_protocol(data, nested=protocol == "nested", **kwargs)
    raise invalid("protocol", protocol, f"one of {', '.join(PROTOCOLS)}")
