"""Evaluation of the CBN (paper Tbl. 2 and user study; ``docs/evaluation.md``).

* :func:`evaluate_lopo` -- leave-one-participant-out cross-validation (scikit-learn's
  ``LeaveOneGroupOut`` on ``participant_id``). Each fold fits the :class:`Discretizer` and
  the :class:`CBN` on the training participants' rated samples only and predicts the
  held-out participant with P(y = 1 | every observed variable) (label 1 when >= 0.5). The
  Random-Forest baseline (:func:`navigation_features`) runs on the same folds.
* :func:`evaluate_paper_protocol` -- the paper's hyper-parameter protocol for Λ: for every
  ordered (test, validation) pair of participants, train on the others, score validation F1
  for every Λ of a grid, select the Λ with the best mean, rerun LOPO with it. With
  ``nested=True`` the selection is made per outer fold (strict nested CV). The grid scores
  come from :func:`search_bins`, a vectorised path that gives bit-identical predictions to
  a plain ``Discretizer`` + ``CBN`` refit (see ``docs/evaluation.md`` for its cost model).
* :func:`run_study` -- the simulated user study (bundles with the hidden rater only).

Policies (``docs/evaluation.md``):

* metrics per held-out participant; summaries are the mean and the **population** standard
  deviation (``ddof=0``, NumPy's default) over participants -- macro averages, as the paper;
  pooled figures use every held-out prediction at once;
* **zero division -> 0 by default** (scikit-learn's ``zero_division=0``; the arithmetic is
  scikit-learn's): a participant whose precision, recall or F1 has a zero denominator (e.g.
  no high ratings and no high predictions) scores 0 for that metric and stays in the mean,
  std and the Λ selection. ``zero_division="exclude"`` (scikit-learn's ``np.nan``) leaves it
  out instead; every report also gives the summaries under the other policy.
"""

from __future__ import annotations

import contextlib
import os
import platform
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from .._validation import check_choice, check_int, invalid
from ..exceptions import ConfigError
from ..vocabulary import BACKENDS, BASELINES  # BACKENDS: where parallel work runs
from .baseline import RF_PARAMS, navigation_features
from .metrics import TARGETS, MethodScores, _check_zero_division, _method_scores
from .result import EvaluationResult, FoldModel

__all__ = [
    "evaluate_lopo",
    "lopo_structures",
    "dask_backend",
    "BACKENDS",
]


@dataclass(frozen=True)
class _Settings:
    structure: Any
    estimator: str
    equivalent_sample_size: float
    random_state: int
    n_init: int
    rf_params: Mapping[str, Any] | None
    keep_models: bool = False
    zero_division: str = "zero"
    #: More CBN structures scored on the same folds, with the same discretizer (name -> it).
    more_structures: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))


def _check_settings(
    structure,
    estimator,
    equivalent_sample_size,
    random_state,
    n_init,
    rf_params,
    keep_models=False,
    zero_division="zero",
) -> _Settings:
    from ..model.cbn import CBN
    from ..model.structure import DEFAULT_STRUCTURE, as_structure

    structure = DEFAULT_STRUCTURE if structure is None else as_structure(structure)
    CBN(structure, estimator, equivalent_sample_size).check_params()  # raises ConfigError
    check_int(
        "random_state", random_state, hint="every fold must use the same k-means seeds; e.g. 0"
    )
    check_int("n_init", n_init, low=1, hint="e.g. 10")
    if rf_params is not None:
        rf_params = MappingProxyType({**RF_PARAMS, **dict(rf_params)})
    return _Settings(
        structure,
        str(estimator).lower(),
        float(equivalent_sample_size),
        int(random_state),
        int(n_init),
        rf_params,
        bool(keep_models),
        _check_zero_division(zero_division),
    )


def _check_jobs(n_jobs) -> int:
    if isinstance(n_jobs, (int, np.integer)) and n_jobs == -1:
        return -1
    return check_int("n_jobs", n_jobs, low=1, expected="an int >= 1, or -1 for every core")


def _features_of(data, n_steps: int = 8):
    """(bundle or None, Features) from a Bundle or a Features object."""
    from ..model.features import Features, compute_features

    if isinstance(data, Features):
        return None, data
    if hasattr(data, "episodes") and hasattr(data, "meta"):
        return data, compute_features(data, n_steps=n_steps)
    raise ConfigError(
        f"expected a Bundle (causalnav.load_bundle) or Features, got {type(data).__name__}"
    )


def _rated(features) -> np.ndarray:
    """Samples with both ratings: the only ones any model is fitted on."""
    return ~np.isnan(features.outcomes["competence"]) & ~np.isnan(features.outcomes["intention"])


def _check_participants(features, minimum: int) -> np.ndarray:
    rated = _rated(features)
    pids = np.unique(features.participant_ids[rated]).astype(str)
    if len(pids) < minimum:
        raise ConfigError(
            f"the data has {len(pids)} participant(s) with rated samples; this "
            f"protocol needs at least {minimum} (it holds participants out). "
            "Use a bundle with more participants"
        )
    return pids


def _progress(total: int, desc: str, progress: bool | None):
    from tqdm.auto import tqdm

    # disable=None: on only when stderr is a terminal; True/False force it.
    return tqdm(
        total=total,
        desc=desc,
        file=sys.stderr,
        leave=False,
        dynamic_ncols=True,
        disable=None if progress is None else not progress,
    )


def _parallel(tasks: list, n_jobs: int, bar) -> list:
    """Run joblib ``delayed`` tasks, updating ``bar`` as they finish; results in order."""
    from joblib import Parallel

    if n_jobs == 1 or len(tasks) <= 1:
        results = []
        for t in tasks:
            fn, args, kwargs = t
            results.append(fn(*args, **kwargs))
            bar.update(1)
        return results
    results = []
    for r in Parallel(n_jobs=n_jobs, return_as="generator")(tasks):
        results.append(r)
        bar.update(1)
    return results


# --------------------------------------------------------------------------------------------
# LOPO
# --------------------------------------------------------------------------------------------


def _fit_fold(features, train_idx: np.ndarray, bins: Mapping[str, int] | None, settings: _Settings):
    """Discretizer and CBN fitted on ``features[train_idx]`` only (rated rows)."""
    from ..model.cbn import CBN
    from ..model.discretize import Discretizer

    train = features.subset(train_idx)
    disc = Discretizer(
        bins=dict(bins) if bins else None,
        random_state=settings.random_state,
        n_init=settings.n_init,
    ).fit(train)
    cbn = CBN(settings.structure, settings.estimator, settings.equivalent_sample_size).fit(
        disc.transform(train), disc.cardinality_
    )
    return disc, cbn


def _lopo_fold(
    features,
    nav: np.ndarray | None,
    pid: str,
    train_idx: np.ndarray,
    test_idx: np.ndarray,
    bins,
    settings: _Settings,
) -> dict:
    t0 = time.perf_counter()
    disc, cbn = _fit_fold(features, train_idx, bins, settings)
    codes = disc.transform(features.subset(test_idx))
    out: dict[str, Any] = {"pid": pid, "cbn": {t: cbn.predict_proba(codes, t) for t in TARGETS}}
    if settings.more_structures:
        from ..model.cbn import CBN

        train_codes = disc.transform(features.subset(train_idx))
        for name, structure in settings.more_structures.items():
            other = CBN(structure, settings.estimator, settings.equivalent_sample_size).fit(
                train_codes, disc.cardinality_
            )
            out[name] = {t: other.predict_proba(codes, t) for t in TARGETS}
    out["t_cbn"] = time.perf_counter() - t0
    forests = {}
    if nav is not None:
        from sklearn.ensemble import RandomForestClassifier

        t0 = time.perf_counter()
        out["rf"] = {}
        for target in TARGETS:
            y = features.outcomes[target][train_idx].astype(np.int64)
            assert settings.rf_params is not None  # set whenever the baseline runs (nav)
            rf = RandomForestClassifier(**settings.rf_params).fit(nav[train_idx], y)
            proba = rf.predict_proba(nav[test_idx])
            p1 = (
                proba[:, list(rf.classes_).index(1)]
                if 1 in rf.classes_
                else np.zeros(len(test_idx))
            )
            # what rf.predict returns (scikit-learn's ForestClassifier.predict), without
            # running the trees a second time
            label = rf.classes_.take(np.argmax(proba, axis=1), axis=0)
            out["rf"][target] = (p1, label.astype(np.int64))
            forests[target] = rf
        out["t_rf"] = time.perf_counter() - t0
    if settings.keep_models:
        out["model"] = FoldModel(
            pid,
            MappingProxyType(dict(disc.bins_)),
            disc,
            cbn,
            MappingProxyType(forests) if nav is not None else None,
            features.sample_ids[train_idx],
        )
    return out


def _concat(parts: list) -> np.ndarray:
    """The folds' arrays end to end (an empty array when there are none)."""
    return np.concatenate(parts) if parts else np.zeros(0)


def _run_lopo(
    features,
    nav: np.ndarray | None,
    fold_bins: Mapping[str, Mapping[str, int]],
    settings: _Settings,
    n_jobs: int,
    progress,
) -> tuple[dict, list, dict, list]:
    """LeaveOneGroupOut over participants; per-target MethodScores."""
    from joblib import delayed
    from sklearn.model_selection import LeaveOneGroupOut

    evaluable = ~np.isnan(features.outcomes["competence"]) | ~np.isnan(
        features.outcomes["intention"]
    )
    idx = np.flatnonzero(evaluable)
    groups = features.participant_ids[idx].astype(str)
    rated = _rated(features)
    tasks, order = [], []
    for tr, te in LeaveOneGroupOut().split(idx, groups=groups):
        pid = str(groups[te[0]])
        train_idx = idx[tr][rated[idx[tr]]]
        test_idx = idx[te]
        order.append(pid)
        tasks.append(
            delayed(_lopo_fold)(features, nav, pid, train_idx, test_idx, fold_bins[pid], settings)
        )
    bar = _progress(len(tasks), "LOPO folds", progress)
    try:
        results = _parallel(tasks, n_jobs, bar)
    finally:
        bar.close()
    timing = {
        "lopo_cbn_cpu": float(sum(r["t_cbn"] for r in results)),
        "lopo_rf_cpu": float(sum(r.get("t_rf", 0.0) for r in results)),
    }
    scores: dict[tuple[str, str], MethodScores] = {}
    test_sets = {pid: idx[groups == pid] for pid in order}
    methods = ["cbn"] + (["rf"] if nav is not None else []) + list(settings.more_structures)
    for target in TARGETS:
        y_all = features.outcomes[target]
        for method in methods:
            ids, pids, yt, yp, pr = [], [], [], [], []
            for r in results:
                te = test_sets[r["pid"]]
                if method != "rf":
                    p = r[method][target]
                    label = (p >= 0.5).astype(np.int64)
                else:
                    p, label = r["rf"][target]
                keep = ~np.isnan(y_all[te])
                ids.append(features.sample_ids[te][keep])
                pids.append(np.full(int(keep.sum()), r["pid"], dtype=object))
                yt.append(y_all[te][keep].astype(np.int64))
                yp.append(label[keep])
                pr.append(np.asarray(p, dtype=float)[keep])
            scores[(target, method)] = _method_scores(
                method,
                target,
                _concat(pids).astype(str),
                _concat(ids),
                _concat(yt).astype(np.int64),
                _concat(yp).astype(np.int64),
                _concat(pr),
                order,
                fold_bins,
                settings.zero_division,
            )
    models = [r["model"] for r in results if "model" in r]
    return scores, models, timing, order


def evaluate_lopo(
    data,
    *,
    bins: Mapping[str, int] | None = None,
    baseline: str | None = "rf",
    structure=None,
    estimator: str = "mle",
    equivalent_sample_size: float = 10.0,
    n_init: int = 10,
    random_state: int = 0,
    n_steps: int = 8,
    rf_params: Mapping[str, Any] | None = None,
    n_jobs: int = 1,
    progress: bool | None = None,
    keep_models: bool = False,
    zero_division: str = "zero",
) -> EvaluationResult:
    """Leave-one-participant-out CV of the CBN (and the RF baseline), paper Tbl. 2.

    Parameters
    ----------
    data : Bundle or Features
        The RF baseline needs a Bundle (raw poses); with Features use ``baseline=None``.
    bins : mapping of str to int, optional
        Λ per variable (Discretizer defaults: the paper's 4 / 4 / 11 / 10, and 4).
    baseline : {"rf", None}
    structure, estimator, equivalent_sample_size
        The CBN (default structure, MLE).
    n_init : int
        k-means restarts per series variable (the Discretizer's default, 10).
    random_state : int
        Seeds k-means (the same seeds in every fold) and the forest.
    n_steps : int
        K of the feature grid.
    rf_params : mapping, optional
        Overrides of :data:`RF_PARAMS`.
    n_jobs : int
        Folds in parallel (joblib); -1 = every core.
    progress : bool or None
        Progress bar on stderr; None = only when stderr is a terminal.
    keep_models : bool
        Keep every fold's fitted discretizer, CBN and forests in ``fold_models``.
    zero_division : {"zero", "exclude"}
        A metric with a zero denominator scores 0 (scikit-learn's ``zero_division=0``,
        default) or is left out of the summaries (``"exclude"``). The report gives the
        summaries under the other policy too.

    Returns
    -------
    EvaluationResult
        ``protocol="lopo"``.
    """
    t_start = time.perf_counter()
    bundle, features = _features_of(data, n_steps)
    return _evaluate_with_bins(
        bundle,
        features,
        "lopo",
        bins,
        None,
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
        {"features": time.perf_counter() - t_start},
        t_start,
        zero_division=zero_division,
    )


def lopo_structures(
    data,
    structures: Mapping[str, Any],
    *,
    bins: Mapping[str, int] | None = None,
    estimator: str = "mle",
    equivalent_sample_size: float = 10.0,
    n_init: int = 10,
    random_state: int = 0,
    n_steps: int = 8,
    n_jobs: int = 1,
    progress: bool | None = None,
) -> dict[str, dict[str, MethodScores]]:
    """LOPO scores of several CBN structures on the same folds, with the same discretizer.

    Each fold fits the :class:`Discretizer` once (exactly as :func:`evaluate_lopo`) and a
    CBN per structure on its codes, so the structures differ in nothing but their edges.

    Parameters
    ----------
    data : Bundle or Features
    structures : mapping of name -> Structure (or edge-list text)
        The first is scored as :func:`evaluate_lopo` scores its ``structure``; names must not
        be ``cbn``, ``rf``, ``pid`` or ``model``.
    bins, estimator, equivalent_sample_size, n_init, random_state, n_steps, n_jobs, progress
        As :func:`evaluate_lopo`.

    Returns
    -------
    dict of name -> {target: MethodScores}
    """
    from ..model.discretize import DEFAULT_BINS
    from ..model.structure import as_structure

    names = [str(n) for n in structures]
    if not names:
        raise ConfigError("lopo_structures: no structures; pass at least one name -> Structure.")
    reserved = [n for n in names if n in ("cbn", "rf", "pid", "model") or n.startswith("t_")]
    if reserved:
        raise ConfigError(f"lopo_structures: reserved name(s) {reserved}; rename them.")
    _, features = _features_of(data, n_steps)
    first, *rest = names
    settings = _check_settings(
        structures[first], estimator, equivalent_sample_size, random_state, n_init, None
    )
    more = {n: as_structure(structures[n]) for n in rest}
    settings = _Settings(**{**settings.__dict__, "more_structures": MappingProxyType(more)})
    _check_participants(features, 2)
    full_bins = {**DEFAULT_BINS, **dict(bins or {})}
    evaluable = ~np.isnan(features.outcomes["competence"]) | ~np.isnan(
        features.outcomes["intention"]
    )
    fold_bins = {
        str(p): full_bins for p in np.unique(features.participant_ids[evaluable].astype(str))
    }
    scores, _, _, _ = _run_lopo(features, None, fold_bins, settings, _check_jobs(n_jobs), progress)
    renamed = {"cbn": first, **{n: n for n in rest}}
    return {renamed[m]: {t: scores[(t, m)] for t in TARGETS} for m in ["cbn", *rest]}


def _check_baseline(baseline, bundle):
    if baseline is None or baseline is False:
        return None
    if (
        check_choice(
            "baseline", baseline, (*BASELINES, "none"), hint="None or 'none' for no baseline"
        )
        == "none"
    ):
        return None
    if bundle is None:
        raise ConfigError(
            "the RF baseline needs the raw poses: pass a Bundle (not Features), or baseline=None"
        )
    return "rf"


def _evaluate_with_bins(
    bundle,
    features,
    protocol,
    bins,
    selection,
    baseline,
    structure,
    estimator,
    ess,
    n_init,
    random_state,
    rf_params,
    n_jobs,
    progress,
    keep_models,
    timing,
    t_start,
    fold_bins=None,
    zero_division="zero",
) -> EvaluationResult:
    from ..model.discretize import DEFAULT_BINS

    baseline = _check_baseline(baseline, bundle)
    settings = _check_settings(
        structure,
        estimator,
        ess,
        random_state,
        n_init,
        (rf_params or {}) if baseline else None,
        keep_models,
        zero_division,
    )
    n_jobs = _check_jobs(n_jobs)
    _check_participants(features, 2)
    full_bins = {**DEFAULT_BINS, **dict(bins or {})}
    evaluable = ~np.isnan(features.outcomes["competence"]) | ~np.isnan(
        features.outcomes["intention"]
    )
    fold_bins = {
        str(p): (fold_bins or {}).get(str(p), full_bins)
        for p in np.unique(features.participant_ids[evaluable].astype(str))
    }
    nav = None
    if baseline:
        t0 = time.perf_counter()
        nav = navigation_features(bundle, features).to_numpy(dtype=float)
        timing["rf_features"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    scores, models, cpu, order = _run_lopo(features, nav, fold_bins, settings, n_jobs, progress)
    timing["lopo"] = time.perf_counter() - t0
    timing.update(cpu)
    timing["total"] = time.perf_counter() - t_start
    config = {
        "structure": settings.structure.to_text(),
        "estimator": settings.estimator,
        "equivalent_sample_size": settings.equivalent_sample_size,
        "random_state": settings.random_state,
        "n_init": settings.n_init,
        "n_steps": features.n_steps,
        "baseline": baseline,
        "rf_params": dict(settings.rf_params) if settings.rf_params else None,
        "zero_division": settings.zero_division,
        "n_jobs": n_jobs,
        "joblib_backend": _active_backend(),
        "machine": machine_info(),
    }
    return EvaluationResult(
        protocol=protocol,
        bins=MappingProxyType(full_bins),
        scores=MappingProxyType(scores),
        participants=tuple(order),
        n_samples=int(_rated(features).sum()),
        timing=MappingProxyType(timing),
        config=MappingProxyType(config),
        selection=selection,
        fold_bins=MappingProxyType({p: MappingProxyType(dict(b)) for p, b in fold_bins.items()}),
        fold_models=tuple(models),
    )


def _active_backend() -> str:
    """Name of the joblib backend that ``n_jobs != 1`` runs on (e.g. ``dask``)."""
    from joblib.parallel import get_active_backend

    backend = type(get_active_backend()[0]).__name__
    return {"LokyBackend": "loky", "DaskDistributedBackend": "dask"}.get(backend, backend)


@contextlib.contextmanager
def dask_backend(scheduler: str = "local", n_workers: int = 2):
    """Run causalnav's parallel work (LOPO folds, Λ-search training sets) on Dask.

    Inside the ``with`` block joblib's ``dask`` backend is active, so every evaluation
    function called with ``n_jobs != 1`` (``-1``: every worker thread of the cluster) sends
    its tasks to the cluster's workers; results are the same as ``n_jobs=1``.

    Parameters
    ----------
    scheduler : str
        ``"local"``: start a ``dask.distributed.LocalCluster`` of ``n_workers`` worker
        processes (one thread each) on this machine, closed on exit. Otherwise the address
        of a running scheduler, e.g. ``"tcp://10.0.0.5:8786"`` (``dask scheduler`` on one
        machine, ``dask worker tcp://10.0.0.5:8786`` on each worker machine; the workers
        need causalnav and its requirements installed).
    n_workers : int
        Workers of the local cluster (ignored for an address).

    Yields
    ------
    dask.distributed.Client

    Raises
    ------
    ConfigError
        Dask is not installed (``pip install .[dask]``), the address is malformed, or no
        scheduler answers there.
    """
    try:
        import joblib
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError(
            "the dask backend needs dask and distributed, which are optional: "
            "pip install '.[dask]' (or pip install dask==2026.8.0 "
            "distributed==2026.8.0)"
        ) from None
    if not isinstance(scheduler, str) or not scheduler:
        raise invalid("scheduler", scheduler, "'local' or an address such as tcp://host:8786")
    n_workers = check_int("n_workers", n_workers, low=1)
    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(
            n_workers=int(n_workers), threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
    else:
        if "://" not in scheduler and ":" not in scheduler:
            raise invalid("scheduler", scheduler, "'local' or an address such as tcp://host:8786")
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as err:
            raise ConfigError(
                f"no Dask scheduler answered at {scheduler!r} ({err}); start "
                "one ('dask scheduler', then 'dask worker ADDRESS' per machine) "
                "or scheduler='local'",
                params=("scheduler",),
            ) from None
    try:
        with joblib.parallel_backend("dask"):
            yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def machine_info() -> dict:
    """The machine a timing was measured on."""
    import joblib

    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "joblib_cpu_count": joblib.cpu_count(),
    }
