"""The paper's hyper-parameter protocol: the Λ grid search, nested CV, evaluate()."""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Any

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
#   * the counting, CPDs, posterior and F1 run compiled (_search_kernel.pair_f1, numba,
#     imported only here): for each (Λ_R, Λ_P), one table per (r, p) cell of a validation
#     sample holds the training counts per (elementary interval of I, of T, c, n) and their
#     2-d prefix sum, so N(u, c, n) of every (Λ_I, Λ_T) is 4 corner reads; only the
#     validation samples' own parent configurations are ever looked up. The competence and
#     intention counts are its marginals (additivity over n resp. c).
# Counts are NOT additive across splits: every split refits the discretizer, so a sample's
# interval can differ between splits (subtracting held-out counts from full-data counts
# would leak the held-out participants into the intervals).
# The kernel's arithmetic repeats CBN.fit / CBN.predict_proba operation by operation, so the
# probabilities are bit-identical to a plain Discretizer + CBN refit, and its table is the
# former numpy loop's (tests/oracles.py::pair_f1_numpy) exactly (tests check both).


@dataclass(frozen=True, eq=False)
class _SearchData:
    """The arrays the search kernel needs (rated samples only), cheap to send to workers."""

    series: Mapping[str, np.ndarray]
    scalars: Mapping[str, np.ndarray]
    y: np.ndarray  # (n, 2) int, competence / intention
    groups: np.ndarray  # (n,) int participant index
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
        distinct={v: int(len(np.unique(x, axis=0))) for v, x in series.items()},
    )
    return data, tuple(str(p) for p in pids)


def _series_seeds(random_state: int) -> dict[str, int]:
    """The k-means seed of each series variable, drawn exactly as ``Discretizer.fit`` does."""
    from .._random import check_random_state, derive_seed
    from ..model.features import SERIES_VARIABLES

    rng = check_random_state(random_state)
    return {var: derive_seed(rng) for var in SERIES_VARIABLES}


def _search_codes(
    data: _SearchData,
    train: np.ndarray,
    var: str,
    ks: Sequence[int],
    seeds: Mapping[str, int],
    n_init: int,
    refit: bool = False,
) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Codes of series variable ``var`` for every Λ in ``ks`` when k-means is fitted on the
    ``train`` rows: ``{k: (codes of train rows, codes of the other rows)}``.

    The centroids equal ``Discretizer.fit``'s k-means bit for bit (``KMeansData``) and the
    codes equal ``Discretizer.transform``'s (``nearest_checked``); tests check both.
    ``refit=True`` does it the plain way instead -- one ``KMeans.fit`` per Λ and
    ``nearest_centre`` (the Discretizer's own functions), the baseline benchmarks compare with.
    """
    from ..model.discretize import KMeansData, kmeans_fit_ordered, nearest_centre, nearest_checked

    X = data.series[var]
    Xtr = X[train]
    n_val = int(len(X) - len(Xtr))
    # distinct(train) >= distinct(all) - n_val: count exactly only when that bound fails
    if data.distinct[var] - n_val < max(ks):
        distinct = len(np.unique(Xtr, axis=0))
        if max(ks) > distinct:
            raise ConfigError(
                f"Λ={max(ks)} clusters for {var!r} but a training split has "
                f"only {distinct} distinct series; shrink the grid"
            )
    out = {}
    if refit:
        for k in ks:
            codes = nearest_centre(X, kmeans_fit_ordered(Xtr, k, seeds[var], n_init))
            out[int(k)] = (codes[train], codes[~train])
        return out
    centroids = KMeansData(Xtr).centroids_many(ks, seeds[var], n_init)
    x_norms = (X**2).sum(axis=1)
    Xt = np.ascontiguousarray(X.T)
    for k in ks:
        codes = nearest_checked(X, centroids[k], x_norms, Xt)
        out[int(k)] = (codes[train], codes[~train])
    return out


@dataclass(frozen=True, eq=False)
class _PairCodes:
    """The interval codes of one training set ("all but ``pair``") under every Λ of the grid:
    ``{Λ: (train codes, validation codes)}`` per series variable, ``{Λ: (train codes,
    validation codes, number of intervals)}`` per scalar, and the outcomes."""

    rot: Mapping[int, tuple[np.ndarray, np.ndarray]]
    pos: Mapping[int, tuple[np.ndarray, np.ndarray]]
    hum: Mapping[int, tuple[np.ndarray, np.ndarray]]
    ini: Mapping[int, tuple[np.ndarray, np.ndarray, int]]
    tot: Mapping[int, tuple[np.ndarray, np.ndarray, int]]
    y_tr: np.ndarray  # (n_train, 2) competence, intention
    y_val: np.ndarray  # (n_val, 2)
    member: np.ndarray  # (n_val,) 0 / 1: the validation participant, pair order


def _pair_codes(
    data: _SearchData,
    pair: tuple[int, int],
    grid: BinGrid,
    n_init: int,
    seeds: Mapping[str, int],
    refit: bool = False,
) -> _PairCodes:
    """Discretize the training set "all but ``pair``" under every Λ of ``grid``."""
    from ..model.intervals import bin_index, quantile_edges_many

    a, b = pair
    train = (data.groups != a) & (data.groups != b)
    val = ~train
    n_train = int(train.sum())

    def scalar_codes(var, ks):
        if max(ks) > n_train:
            raise ConfigError(
                f"Λ={max(ks)} quantile bins for {var!r} but a training split "
                f"has only {n_train} samples; shrink the grid"
            )
        x = data.scalars[var]
        x_tr, x_val = x[train], x[val]
        return {
            k: (bin_index(x_tr, e), bin_index(x_val, e), len(e) - 1)
            for k, (e, _) in quantile_edges_many(x_tr, ks, var).items()
        }

    return _PairCodes(
        rot=_search_codes(
            data, train, "robot_rotation_change", grid.rotation, seeds, n_init, refit
        ),
        pos=_search_codes(data, train, "robot_pos_change", grid.position, seeds, n_init, refit),
        hum=_search_codes(data, train, "human_pos_change", grid.human, seeds, n_init, refit),
        ini=scalar_codes("initial_robot_rotation", grid.initial),
        tot=scalar_codes("total_robot_rotation", grid.total),
        y_tr=data.y[train],
        y_val=data.y[val],
        member=(data.groups[val] == b).astype(np.int64),
    )


def _pair_f1(codes: _PairCodes, grid: BinGrid, estimator: str, ess: float) -> np.ndarray:
    """Counting, CPDs, posterior and F1 of every configuration (the compiled kernel, imported
    here so that importing causalnav does not load numba)."""
    from ._search_kernel import pair_f1

    def stack(table, ks):
        return tuple(
            np.ascontiguousarray(np.stack([table[k][j] for k in ks]), dtype=np.int64)
            for j in (0, 1)
        )

    def sizes(values):
        return np.array(values, dtype=np.int64)

    i_tr, i_val = stack(codes.ini, grid.initial)
    t_tr, t_val = stack(codes.tot, grid.total)
    r_tr, r_val = stack(codes.rot, grid.rotation)
    p_tr, p_val = stack(codes.pos, grid.position)
    h_tr, h_val = stack(codes.hum, grid.human)
    y_tr = np.ascontiguousarray(codes.y_tr, dtype=np.int64)
    return pair_f1(
        i_tr,
        i_val,
        sizes([codes.ini[k][2] for k in grid.initial]),
        t_tr,
        t_val,
        sizes([codes.tot[k][2] for k in grid.total]),
        r_tr,
        r_val,
        sizes(grid.rotation),
        p_tr,
        p_val,
        sizes(grid.position),
        h_tr,
        h_val,
        sizes(grid.human),
        np.ascontiguousarray(y_tr[:, 0]),
        np.ascontiguousarray(y_tr[:, 1]),
        np.ascontiguousarray(codes.y_val, dtype=np.int64),
        np.ascontiguousarray(codes.member, dtype=np.int64),
        estimator == "mle",
        float(ess),
    )


def _pair_scores(
    data: _SearchData,
    pair: tuple[int, int],
    grid: BinGrid,
    estimator: str,
    ess: float,
    n_init: int,
    seeds: Mapping[str, int],
    refit: bool = False,
) -> np.ndarray:
    """Validation F1 of every configuration for the training set "all but ``pair``".

    Returns
    -------
    ndarray of shape (2 targets, 2 validation participants (pair order), n_configurations)
        NaN where F1 is undefined (no high rating and no high prediction).
    """
    return _pair_f1(_pair_codes(data, pair, grid, n_init, seeds, refit), grid, estimator, ess)


def _pair_batch(data, pairs, grid, estimator, ess, n_init, seeds, refit=False) -> list:
    from ..model.discretize import single_thread

    # One thread, as Discretizer.fit runs k-means; entered once per batch (cheap).
    with single_thread():
        return [
            (pair, _pair_scores(data, pair, grid, estimator, ess, n_init, seeds, refit))
            for pair in pairs
        ]


def warm_up() -> None:
    """Compile every numba loop a search runs (k-means, codes, the counting kernel), or load
    them from numba's cache, on a tiny made-up problem: the first compile on a machine takes
    ~10-20 s, which callers with a time budget (the test suite) pay up front."""
    from ..model.features import SERIES_VARIABLES

    rng = np.random.default_rng(0)
    n, groups = 36, np.repeat(np.arange(3), 12)
    series = {v: rng.normal(size=(n, 3)) for v in SERIES_VARIABLES}
    data = _SearchData(
        series=series,
        scalars={v: rng.normal(size=n) for v in _SCALAR_VARS},
        y=rng.integers(0, 2, size=(n, 2)).astype(np.int64),
        groups=groups,
        distinct={v: n for v in series},
    )
    grid = BinGrid(initial=(2,), total=(2,), rotation=(2,), position=(2, 3), human=(2,))
    for estimator in ("mle", "bdeu"):
        _pair_batch(data, [(0, 1)], grid, estimator, 10.0, 1, _series_seeds(0))


def search_bins(
    data,
    grid: BinGrid | str = "paper",
    *,
    select_on: str = "mean",
    estimator: str = "mle",
    equivalent_sample_size: float = 10.0,
    structure=None,
    n_init: int = 1,
    random_state: int = 0,
    n_steps: int = 8,
    n_jobs: int = 1,
    pairs: Sequence[tuple[str, str]] | None = None,
    progress: bool | None = None,
    zero_division: str = "zero",
    keep_splits: bool | None = None,
) -> BinSelection:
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
    settings = _check_settings(
        structure,
        estimator,
        equivalent_sample_size,
        random_state,
        n_init,
        None,
        zero_division=zero_division,
    )
    if as_structure(settings.structure).edges != DEFAULT_STRUCTURE.edges:
        raise ConfigError(
            "the Λ search's vectorised path supports the default structure only; "
            "evaluate a custom structure with protocol 'lopo' and explicit bins"
        )
    n_jobs = _check_jobs(n_jobs)
    _, features = _features_of(data, n_steps)
    _check_participants(features, 3)
    sdata, pids = _search_data(features)
    index = {p: i for i, p in enumerate(pids)}
    if pairs is None:
        todo: list[tuple[int, ...]] = list(itertools.combinations(range(len(pids)), 2))
    else:
        try:
            todo = sorted({tuple(sorted((index[str(a)], index[str(b)]))) for a, b in pairs})
        except KeyError as err:
            raise ConfigError(
                f"pairs name participant {err.args[0]!r}, which has no rated "
                f"samples; expected ids such as {pids[0]!r}"
            ) from None
        if any(a == b for a, b in todo):
            raise ConfigError("a pair must name two different participants")
    seeds = _series_seeds(settings.random_state)
    # up to 8 training sets per task (the 1,770 of 60 participants: 222 tasks), but at least
    # one task per worker
    workers = n_jobs if n_jobs > 0 else (os.cpu_count() or 1)
    per_task = max(1, min(8, len(todo) // workers))
    chunks = [todo[i : i + per_task] for i in range(0, len(todo), per_task)]
    tasks = [
        delayed(_pair_batch)(
            sdata,
            chunk,
            grid,
            settings.estimator,
            settings.equivalent_sample_size,
            settings.n_init,
            seeds,
        )
        for chunk in chunks
    ]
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
        runner = (
            map(lambda t: t[0](*t[1], **t[2]), tasks)
            if n_jobs == 1 or len(tasks) <= 1
            else Parallel(n_jobs=n_jobs, return_as="generator")(tasks)
        )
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
    return BinSelection(
        grid=grid,
        participants=pids,
        f1_sum=f1_sum,
        n_defined=n_defined,
        n_computed=n_computed,
        select_on=select_on,
        n_splits=2 * len(todo),
        seconds=time.perf_counter() - t0,
        zero_division=settings.zero_division,
        val_f1=val_f1,
    )


def evaluate_paper_protocol(
    data,
    *,
    grid: BinGrid | str = "paper",
    nested: bool = False,
    select_on: str = "mean",
    baseline: str | None = "rf",
    structure=None,
    estimator: str = "mle",
    equivalent_sample_size: float = 10.0,
    search_n_init: int = 1,
    n_init: int = 10,
    random_state: int = 0,
    n_steps: int = 8,
    rf_params: Mapping[str, Any] | None = None,
    n_jobs: int = 1,
    progress: bool | None = None,
    keep_models: bool = False,
    zero_division: str = "zero",
    selection: BinSelection | None = None,
) -> EvaluationResult:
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
        selection = search_bins(
            features,
            grid,
            select_on=select_on,
            estimator=estimator,
            equivalent_sample_size=equivalent_sample_size,
            structure=structure,
            n_init=search_n_init,
            random_state=random_state,
            n_jobs=n_jobs,
            progress=progress,
            zero_division=zero_division,
        )
    elif not isinstance(selection, BinSelection):
        raise ConfigError(f"selection must be a search_bins result, got {type(selection).__name__}")
    else:
        pids = tuple(str(p) for p in np.unique(features.participant_ids[_rated(features)]))
        if tuple(selection.participants) != pids:
            raise ConfigError(
                "selection was searched on other participants than this data's; "
                "run search_bins on the same bundle"
            )
        select_on, zero_division = selection.select_on, selection.zero_division
    timing["search"] = selection.seconds
    best = selection.grid.bins_of(selection.best())
    fold_bins = None
    bins = best
    if nested:
        fold_bins = {
            p: selection.grid.bins_of(selection.best_for_test(p)) for p in selection.participants
        }
        # the headline Λ of a nested run: the most frequent per-fold choice
        keys = [tuple(sorted(b.items())) for b in fold_bins.values()]
        headline = max(set(keys), key=lambda k: (keys.count(k), -keys.index(k)))
        bins = dict(headline)
    result = _evaluate_with_bins(
        bundle,
        features,
        "nested" if nested else "paper",
        bins,
        selection,
        baseline,
        structure,
        estimator,
        equivalent_sample_size,
        n_init,
        random_state,
        rf_params,
        n_jobs,
        progress,
        keep_models,
        timing,
        t_start,
        fold_bins,
        zero_division=zero_division,
    )
    config = dict(result.config)
    config.update(
        {"grid": selection.grid.to_dict(), "select_on": select_on, "search_n_init": search_n_init}
    )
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
