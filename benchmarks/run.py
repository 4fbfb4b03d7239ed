"""Model, search and evaluation timings: the fast paths against pgmpy, in one process.

Run from the repository root::

    python benchmarks/run.py [--quick] --json [--jobs 2] [--bundle DIR] [--model MODEL.json]

Prints ONE JSON object (``--json``; otherwise also a readable summary on stderr):

* ``cpd_fit_speedup_vs_pgmpy``: fitting every CPD of the default CBN on the default bundle's
  codes, ``CBN.fit`` (numpy bincount) against ``tests/oracles.py:fit_pgmpy`` (pgmpy's estimator),
  same data, median of repeats.
* ``predict_speedup_vs_pgmpy_ve``: P(y = 1 | every observed variable) for every default
  sample and both outcomes, ``CBN.predict_proba`` against pgmpy's VariableElimination
  (``tests/oracles.py:predict_proba_pgmpy``, one query per distinct evidence row).
* ``bfs_ms_median``: one counterfactual search (paper Alg. 2, competence, epsilon 0.9,
  m 5) on the default model, median over the samples it predicts low; also
  ``explain_ms_median`` (encoding + both searches + words, :func:`causalnav.explain_sample`).
* ``bfs_realisable_ms_median``: one realisable search on the same samples, including the
  synthesis and re-encoding of every behaviour (:func:`causalnav.search.synthesis.behaviour_space`);
  ``bfs_realisable_vs_paper_ratio`` against ``bfs_ms_median`` in the same run.
* ``bfs_feasible_ms_median``: the realisable search with every feasibility check (walls,
  people, kinematics; repairs where they apply) on the same samples, from a cold cache (a
  second copy of the model): synthesis, re-encoding and checks of every behaviour, the
  repairs, the BFS; ``bfs_feasible_vs_realisable_ratio`` against ``bfs_realisable_ms_median``.
* ``lopo_seconds``: LOPO over every participant, CBN + RF baseline, ``--jobs`` workers.
* ``paper_protocol_seconds``: the paper's Λ protocol (every (test, validation) split, then
  LOPO) on the 3,025-configuration grid with ``human_pos_change`` fixed at 4 (grid
  ``paper-human4``), and ``paper_protocol_full_grid_seconds`` on the full 21,175-configuration
  grid (``paper``, Λ of every variable). Measured; with ``--quick`` projected from
  ``--pairs`` training sets (default 16 per worker, so they run in tasks of 8 as the full
  search's) plus the search's fixed part once and the measured LOPO (``*_measured`` says
  which).
* ``*_search_speedup_vs_refit_kmeans``: the search against its plain path (one
  ``KMeans.fit`` per cluster count and training set, as before the shortcuts), the same 4
  training sets, serial, in this process; ``*_search_equals_refit_kmeans`` checks the
  tables are identical.
* ``*_speedup_vs_naive_pgmpy`` / ``*_speedup_vs_naive_fast_cbn``: the same (split,
  configuration) work done the naive way -- Discretizer + pgmpy (or numpy) CBN fit and
  prediction per split and configuration -- measured on a few and extrapolated.
* ``machine``: CPU, cores, load average before and after (the machine may be shared).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "tests"))  # the pgmpy reference paths (tests/oracles.py)

import numpy as np  # noqa: E402
from oracles import fit_pgmpy, predict_proba_pgmpy, split_val_f1_reference  # noqa: E402

DEFAULT_BUNDLE = ROOT / "assets" / "robot_following_sim"
DEFAULT_MODEL = ROOT / "assets" / "robot_following_sim.model.json"


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _naive_fast_cbn(features, test_pid: str, val_pid: str, bins) -> None:
    """One (split, configuration) the naive way with causalnav's own CBN: a Discretizer and
    a CBN fitted on the training participants, then P(y = 1) of the validation samples
    (``split_val_f1_reference`` of tests/oracles.py counts its CBN by hand instead, as an
    oracle; that is not the fast path this baseline stands for)."""
    from causalnav.model.cbn import CBN
    from causalnav.model.discretize import Discretizer

    pids = features.participant_ids.astype(str)
    rated = ~np.isnan(features.outcomes["competence"]) & ~np.isnan(features.outcomes["intention"])
    train = features.subset(np.flatnonzero(rated & (pids != test_pid) & (pids != val_pid)))
    disc = Discretizer(bins=dict(bins), random_state=0, n_init=1).fit(train)
    cbn = CBN().fit(disc.transform(train), disc.cardinality_)
    codes = disc.transform(features.subset(np.flatnonzero(rated & (pids == val_pid))))
    for target in ("competence", "intention"):
        cbn.predict_proba(codes, target)


def _machine() -> dict:
    import joblib
    import numpy
    import pgmpy
    import sklearn

    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": model,
        "cpu_count": os.cpu_count(),
        "joblib_cpu_count": joblib.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scikit-learn": sklearn.__version__,
        "pgmpy": pgmpy.__version__,
    }


def _load(bundle_path: str | None, model_path: str | None):
    from causalnav.data.bundle import load_bundle
    from causalnav.data.simulate import simulate_bundle
    from causalnav.model.causal_model import CausalModel, load_model

    if bundle_path or DEFAULT_BUNDLE.exists():
        bundle = load_bundle(bundle_path or DEFAULT_BUNDLE)
        source = str(bundle_path or DEFAULT_BUNDLE.relative_to(ROOT))
    else:
        bundle = simulate_bundle(60, 50, random_state=0)
        source = "simulate_bundle(60, 50, random_state=0)"
    if model_path:
        model = load_model(model_path)
    elif not bundle_path and DEFAULT_MODEL.exists():
        model = load_model(DEFAULT_MODEL)
    else:
        model = CausalModel().fit(bundle)
    return bundle, source, model


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick",
        action="store_true",
        help="project the paper protocol from a subset (< 60 s in total)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--jobs", type=int, default=2, help="joblib workers (default 2)")
    parser.add_argument("--bundle", help="bundle folder (default assets/robot_following_sim)")
    parser.add_argument(
        "--model",
        help="model JSON (default: assets/robot_following_sim."
        "model.json, or trained here on --bundle)",
    )
    parser.add_argument(
        "--pairs",
        type=int,
        default=None,
        help="training sets timed for the projection (default with --quick: 16 per worker)",
    )
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", category=FutureWarning)

    from causalnav import evaluation as ev
    from causalnav.evaluation import cv as ev_cv
    from causalnav.evaluation import protocol as ev_protocol
    from causalnav.model.cbn import CBN
    from causalnav.model.features import compute_features
    from causalnav.search.bfs import search
    from causalnav.search.explain import explain_sample
    from causalnav.search.trajectory import search_space

    t_all = time.perf_counter()
    out: dict = {
        "quick": bool(args.quick),
        "jobs": args.jobs,
        "load_average_before": list(os.getloadavg()),
    }
    bundle, source, model = _load(args.bundle, args.model)
    features = compute_features(bundle)
    out["bundle"] = {
        "source": source,
        "samples": len(features),
        "participants": int(len(set(features.participant_ids))),
    }

    # 1. CPD fit: numpy vs pgmpy, same codes (every rated sample, the model's discretizer)
    codes = model.encode(features)
    card = dict(model.discretizer_.cardinality_)
    cbn = CBN(model.cbn_.structure_, model.cbn_.estimator, model.cbn_.equivalent_sample_size)
    fit_pgmpy(cbn, codes, card)  # warm-up: pgmpy's imports
    t_fast = _median_time(lambda: cbn.fit(codes, card), 30)
    t_pgmpy = _median_time(lambda: fit_pgmpy(cbn, codes, card), 3 if args.quick else 7)
    fast = CBN(cbn.structure, cbn.estimator, cbn.equivalent_sample_size).fit(codes, card)
    slow = fit_pgmpy(CBN(cbn.structure, cbn.estimator, cbn.equivalent_sample_size), codes, card)
    same_cpds = all(
        np.allclose(fast.cpds_[v], slow.cpds_[v], rtol=0, atol=1e-12) for v in fast.cpds_
    )
    out.update(
        cpd_fit_fast_ms=1e3 * t_fast,
        cpd_fit_pgmpy_ms=1e3 * t_pgmpy,
        cpd_fit_speedup_vs_pgmpy=t_pgmpy / t_fast,
        cpd_fit_identical=bool(same_cpds),
    )

    # 2. prediction of every sample, both outcomes: table lookup vs VariableElimination
    targets = ("competence", "intention")
    t_fast = _median_time(lambda: [fast.predict_proba(codes, t) for t in targets], 20)
    t0 = time.perf_counter()
    ve = {t: predict_proba_pgmpy(fast, codes, t) for t in targets}
    t_ve = time.perf_counter() - t0
    p_fast = {t: fast.predict_proba(codes, t) for t in targets}
    ok = np.isfinite(ve["competence"]) & np.isfinite(ve["intention"])
    max_diff = max(float(np.max(np.abs(p_fast[t][ok] - ve[t][ok]))) for t in targets)
    out.update(
        predict_samples=len(codes),
        predict_fast_ms=1e3 * t_fast,
        predict_pgmpy_ve_ms=1e3 * t_ve,
        predict_speedup_vs_pgmpy_ve=t_ve / t_fast,
        predict_max_abs_diff_vs_ve=max_diff,
        predict_ve_undefined_rows=int((~ok).sum()),
        predict_ve_distinct_evidence=int(
            len(np.unique(codes[[c for c in codes.columns if c not in targets]].to_numpy(), axis=0))
        ),
    )

    # 3. one counterfactual search / explanation on the default model
    pred = model.predict(bundle)
    low = pred.loc[pred["competence_pred"] == 0, "sample_id"].tolist()
    low = low[:: max(1, len(low) // (40 if args.quick else 120))]
    space = search_space(model, "competence")
    starts = codes.loc[low, list(space.variables)]
    bfs, statuses = [], {}
    for _sid, row in starts.iterrows():
        state = {v: int(row[v]) for v in space.variables}
        t0 = time.perf_counter()
        res = search(space, state, target="competence", epsilon=0.9, min_support=5)
        bfs.append(time.perf_counter() - t0)
        statuses[res.status] = statuses.get(res.status, 0) + 1
    expl = []
    for sid in low[:20]:
        t0 = time.perf_counter()
        explain_sample(model, bundle, sid, target="competence")
        expl.append(time.perf_counter() - t0)
    out.update(
        bfs_ms_median=1e3 * statistics.median(bfs),
        bfs_ms_max=1e3 * max(bfs),
        bfs_samples=len(bfs),
        bfs_statuses=statuses,
        explain_ms_median=1e3 * statistics.median(expl),
    )

    # 3b. the realisable search: every behaviour synthesized + re-encoded, then its BFS
    from causalnav.search.realisable import search_realisable
    from causalnav.search.synthesis import behaviour_space

    real, real_status = [], {}
    for sid, row in starts.iterrows():
        state = tuple(int(row[v]) for v in space.variables)
        t0 = time.perf_counter()
        res = search_realisable(
            space,
            behaviour_space(model, bundle, sid),
            state,
            target="competence",
            epsilon=0.9,
            min_support=5,
        )
        real.append(time.perf_counter() - t0)
        real_status[res.status] = real_status.get(res.status, 0) + 1
    out.update(
        bfs_realisable_ms_median=1e3 * statistics.median(real),
        bfs_realisable_ms_max=1e3 * max(real),
        bfs_realisable_statuses=real_status,
        bfs_realisable_vs_paper_ratio=statistics.median(real) / statistics.median(bfs),
    )

    # 3c. the same with every feasibility check, from a cold cache (a second model object)
    import copy

    from causalnav.search.synthesis import behaviour_checks, bundle_limits

    cold = copy.deepcopy(model)
    limits = bundle_limits(cold, bundle)  # the bundle's statistics: once per bundle
    feas, feas_status, repaired = [], {}, 0
    for sid, row in starts.iterrows():
        state = tuple(int(row[v]) for v in space.variables)
        t0 = time.perf_counter()
        res = search_realisable(
            space,
            behaviour_space(cold, bundle, sid),
            state,
            target="competence",
            epsilon=0.9,
            min_support=5,
            checks=behaviour_checks(cold, bundle, sid, limits),
        )
        feas.append(time.perf_counter() - t0)
        feas_status[res.status] = feas_status.get(res.status, 0) + 1
        repaired += bool(res.repaired)
    out.update(
        bfs_feasible_ms_median=1e3 * statistics.median(feas),
        bfs_feasible_ms_max=1e3 * max(feas),
        bfs_feasible_statuses=feas_status,
        bfs_feasible_repaired=repaired,
        bfs_feasible_vs_realisable_ratio=statistics.median(feas) / statistics.median(real),
    )

    # 4. LOPO, CBN + RF
    lopo = ev.evaluate_lopo(bundle, n_jobs=args.jobs, progress=False)
    out.update(
        lopo_seconds=lopo.timing["lopo"] + lopo.timing.get("rf_features", 0.0),
        lopo_cbn_cpu_seconds=lopo.timing["lopo_cbn_cpu"],
        lopo_rf_cpu_seconds=lopo.timing["lopo_rf_cpu"],
        lopo_f1_competence={m: lopo.summary("competence", m)["f1"].mean for m in lopo.methods},
    )

    cores = max(1, min(args.jobs if args.jobs > 0 else os.cpu_count(), os.cpu_count() or 1))
    # 5. the paper's Λ protocol on the 3,025-configuration grid (human_pos_change fixed at 4,
    #    the grid before it was searched) and on the full 21,175-configuration grid; measured,
    #    or with --quick projected from a subset of training sets (plus the measured LOPO)
    import itertools

    pids = sorted(set(features.participant_ids[ev_cv._rated(features)]))
    all_pairs = list(itertools.combinations(pids, 2))
    # --quick: 16 training sets per worker, so that the subset runs in tasks of 8 training
    # sets as the full search does (search_bins: up to 8 per task, at least one per worker),
    # two per worker (how long training sets take varies)
    n_pairs = args.pairs or (16 * cores if args.quick else None)
    rng = np.random.default_rng(0)
    subset = [all_pairs[i] for i in sorted(rng.choice(len(all_pairs), n_pairs or 4, replace=False))]
    sdata, spids = ev_protocol._search_data(features)
    index = {p: i for i, p in enumerate(spids)}
    seeds = ev_protocol._series_seeds(0)
    rng = np.random.default_rng(1)
    naive_pairs = [
        all_pairs[i] for i in rng.choice(len(all_pairs), 2 if args.quick else 4, replace=False)
    ]
    for key, grid_name in (
        ("paper_protocol", "paper-human4"),
        ("paper_protocol_full_grid", "paper"),
    ):
        grid = ev.GRIDS[grid_name]
        ev.search_bins(features, grid, pairs=subset[:1], n_jobs=1, progress=False)  # warm-up
        if n_pairs:
            # warm up every worker, then the search's fixed part (preparing its arrays and
            # the selection; the full search pays it once) and the subset
            ev.search_bins(features, grid, pairs=subset[:cores], n_jobs=args.jobs, progress=False)
            fixed = ev.search_bins(
                features, grid, pairs=[], n_jobs=args.jobs, progress=False
            ).seconds
            sel = ev.search_bins(features, grid, pairs=subset, n_jobs=args.jobs, progress=False)
            per_pair = max(sel.seconds - fixed, 0.0) / len(subset)
            search_s = fixed + per_pair * len(all_pairs)
            out[f"{key}_seconds"] = search_s + out["lopo_seconds"]
            out[f"{key}_subset_seconds"] = sel.seconds
            out[f"{key}_fixed_seconds"] = fixed
            out[f"{key}_measured"] = (
                f"projected: {len(subset)} of {len(all_pairs)} training "
                f"sets measured with --jobs {args.jobs} (tasks of "
                f"{max(1, min(8, len(subset) // cores))} as "
                "the full search), the rest scaled, plus the fixed part "
                "once and the measured LOPO"
            )
        else:
            res = ev.evaluate_paper_protocol(bundle, grid=grid, n_jobs=args.jobs, progress=None)
            search_s = res.timing["search"]
            per_pair = search_s / len(all_pairs)
            out[f"{key}_seconds"] = res.timing["total"]
            out[f"{key}_measured"] = f"measured: every training set, --jobs {args.jobs}"
            out[f"{key}_selected_bins"] = dict(res.bins)
            out[f"{key}_f1"] = {
                t: {m: res.summary(t, m)["f1"].mean for m in res.methods} for t in targets
            }
        n_splits, n_configs = 2 * len(all_pairs), grid.size
        out.update(
            {
                f"{key}_search_seconds": search_s,
                f"{key}_splits": n_splits,
                f"{key}_configurations": n_configs,
                f"{key}_seconds_per_training_set": per_pair,
            }
        )

        # the same training sets, serial, the search against its plain refit path (one
        # KMeans.fit per cluster count, as before the shortcuts): same process, same load
        few = [tuple(sorted((index[a], index[b]))) for a, b in subset[:4]]
        t0 = time.perf_counter()
        fast = ev_protocol._pair_batch(sdata, few, grid, "mle", 10.0, 1, seeds)
        t_fast = time.perf_counter() - t0
        t0 = time.perf_counter()
        plain = ev_protocol._pair_batch(sdata, few, grid, "mle", 10.0, 1, seeds, refit=True)
        t_plain = time.perf_counter() - t0
        same = all(np.array_equal(f, p, equal_nan=True) for (_, f), (_, p) in zip(fast, plain))
        out.update(
            {
                f"{key}_search_speedup_vs_refit_kmeans": t_plain / t_fast,
                f"{key}_search_equals_refit_kmeans": bool(same),
            }
        )

        # the naive way: a Discretizer + CBN refit per (split, configuration), on a few units,
        # extrapolated (it parallelises over the same cores as the search)
        naive_pgmpy, naive_fast = [], []
        for t, v in naive_pairs:
            bins = grid.bins_of(int(rng.integers(n_configs)))
            t0 = time.perf_counter()
            split_val_f1_reference(features, t, v, bins, n_init=1, pgmpy=True)
            naive_pgmpy.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            _naive_fast_cbn(features, t, v, bins)
            naive_fast.append(time.perf_counter() - t0)
        naive_s = statistics.mean(naive_pgmpy) * n_splits * n_configs / cores
        naive_fast_s = statistics.mean(naive_fast) * n_splits * n_configs / cores
        out.update(
            {
                f"{key}_naive_unit_pgmpy_ms": 1e3 * statistics.mean(naive_pgmpy),
                f"{key}_naive_unit_fast_cbn_ms": 1e3 * statistics.mean(naive_fast),
                f"{key}_naive_pgmpy_seconds_projected": naive_s,
                f"{key}_speedup_vs_naive_pgmpy": naive_s / search_s,
                f"{key}_speedup_vs_naive_fast_cbn": naive_fast_s / search_s,
            }
        )

    out["total_seconds"] = time.perf_counter() - t_all
    out["load_average_after"] = list(os.getloadavg())
    out["machine"] = _machine()
    if not args.json:
        for k, v in out.items():
            print(f"{k:45s} {v}", file=sys.stderr)
    print(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
