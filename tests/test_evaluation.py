"""Tests of causalnav.evaluation: LOPO without leakage, the vectorised Λ search against plain
refits (and pgmpy), metrics and their zero-division policy, the report, the simulated study
and the ``evaluate`` / ``study`` CLI verbs. Small seeded simulated bundles keep it fast."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from oracles import f1_rows, pair_f1_numpy, split_val_f1_reference

from causalnav import evaluation as ev
from causalnav.evaluation import cv as ev_cv
from causalnav.evaluation import protocol as ev_protocol
from causalnav.evaluation import result as ev_result
from causalnav.evaluation import study as ev_study
from causalnav.exceptions import ConfigError
from causalnav.model.features import compute_features


@pytest.fixture(scope="module")
def sim_bundle():
    from causalnav.data.simulate import simulate_bundle

    return simulate_bundle(6, 10, random_state=0)


@pytest.fixture(scope="module")
def sim_features(sim_bundle):
    return compute_features(sim_bundle)


@pytest.fixture(scope="module")
def lopo(sim_bundle):
    return ev.evaluate_lopo(sim_bundle, keep_models=True, n_init=2, progress=False)


def _with_extreme_participant(bundle, pid):
    """The bundle with one participant's robot driven 20x as far (extreme series)."""
    ep = bundle.episodes.copy()
    rows = ep["participant_id"] == pid
    for c in ("robot_x", "robot_y"):
        first = ep.loc[rows].groupby("sample_id")[c].transform("first")
        ep.loc[rows, c] = first + 20.0 * (ep.loc[rows, c] - first)
    ep.loc[rows, "robot_theta"] = 7.0 * ep.loc[rows, "robot_theta"]
    return replace(bundle, episodes=ep)


def _same_fold_model(a, b):
    da, db = a.discretizer, b.discretizer
    for v in da.centroids_:
        np.testing.assert_array_equal(da.centroids_[v], db.centroids_[v])
    for v in da.edges_:
        np.testing.assert_array_equal(da.edges_[v], db.edges_[v])
    for v in a.cbn.cpds_:
        np.testing.assert_array_equal(a.cbn.cpds_[v], b.cbn.cpds_[v])
    assert list(a.train_sample_ids) == list(b.train_sample_ids)
    if a.rf is not None:
        for t in ev.TARGETS:
            for ta, tb in zip(a.rf[t].estimators_, b.rf[t].estimators_):
                np.testing.assert_array_equal(ta.tree_.threshold, tb.tree_.threshold)
                np.testing.assert_array_equal(ta.tree_.feature, tb.tree_.feature)


# --- LOPO --------------------------------------------------------------------------------


def test_lopo_rows_one_per_participant(lopo, sim_bundle):
    pids = sorted(set(sim_bundle.episodes["participant_id"]))
    assert sorted(lopo.participants) == pids
    for target in ev.TARGETS:
        for method in ("cbn", "rf"):
            s = lopo.scores[(target, method)]
            assert [r.participant_id for r in s.per_participant] == list(lopo.participants)
            assert sum(r.n for r in s.per_participant) == s.pooled["n"] == 60
            f1 = [r.f1 for r in s.per_participant]
            assert s.summary["f1"].mean == pytest.approx(np.nanmean(f1))
            assert s.summary["f1"].std == pytest.approx(np.nanstd(f1, ddof=0))  # population
    assert len(lopo.fold_models) == len(pids)


def test_lopo_rf_labels_are_the_forests_own_predict(lopo, sim_bundle):
    """The labels LOPO keeps for the forest (read off its predict_proba) are what each
    fold's kept forest predicts."""
    from causalnav.evaluation.baseline import navigation_features

    features = compute_features(sim_bundle)
    nav = navigation_features(sim_bundle, features)
    pid_of = dict(zip(features.sample_ids, features.participant_ids))
    for target in ev.TARGETS:
        s = lopo.scores[(target, "rf")]
        for fold in lopo.fold_models:
            held = np.flatnonzero([pid_of[i] == fold.participant_id for i in s.sample_ids])
            assert len(held)
            rows = nav.loc[s.sample_ids[held]].to_numpy()
            np.testing.assert_array_equal(s.y_pred[held], fold.rf[target].predict(rows))
            np.testing.assert_array_equal(
                s.proba[held],
                fold.rf[target].predict_proba(rows)[:, list(fold.rf[target].classes_).index(1)],
            )


def test_lopo_never_fits_on_the_held_out_participant(sim_bundle, lopo):
    """Fold X's discretizer, CPDs and forests are identical whatever X's data is, and equal
    to models fitted on everyone else directly; other folds do see X's extreme data."""
    pid = lopo.participants[2]
    extreme = _with_extreme_participant(sim_bundle, pid)
    other = ev.evaluate_lopo(extreme, keep_models=True, n_init=2, progress=False)
    by_pid = {m.participant_id: m for m in lopo.fold_models}
    by_pid_x = {m.participant_id: m for m in other.fold_models}
    _same_fold_model(by_pid[pid], by_pid_x[pid])
    # ... and the fold equals a model fitted on the other participants only
    feats = compute_features(sim_bundle)
    keep = np.flatnonzero(feats.participant_ids != pid)
    settings = ev_cv._check_settings(None, "mle", 10.0, 0, 2, None)
    disc, cbn = ev_cv._fit_fold(feats, keep, None, settings)
    direct = ev_result.FoldModel(pid, disc.bins_, disc, cbn, None, feats.sample_ids[keep])
    _same_fold_model(replace(by_pid[pid], rf=None), direct)
    # sanity: the extreme participant changes the folds it is trained in
    q = lopo.participants[0]
    assert not np.array_equal(
        by_pid[q].discretizer.centroids_["robot_pos_change"],
        by_pid_x[q].discretizer.centroids_["robot_pos_change"],
    )


def test_lopo_parallel_equals_serial_same_seed(sim_features, lopo):
    """Same seed, same numbers -- in another process too (joblib workers)."""
    par = ev.evaluate_lopo(sim_features, baseline=None, n_init=2, n_jobs=2, progress=False)
    for target in ev.TARGETS:
        np.testing.assert_array_equal(
            par.scores[(target, "cbn")].proba, lopo.scores[(target, "cbn")].proba
        )


def test_rf_needs_the_bundle(sim_features):
    with pytest.raises(ConfigError, match="raw poses"):
        ev.evaluate_lopo(sim_features, baseline="rf")


# --- metrics ------------------------------------------------------------------------------


@pytest.mark.parametrize("policy, sk_zero_division", [("zero", 0.0), ("exclude", np.nan)])
def test_binary_scores_match_sklearn_zero_division(policy, sk_zero_division):
    from sklearn.metrics import accuracy_score, f1_score, precision_score, recall_score

    rng = np.random.default_rng(3)
    cases = [
        (rng.integers(0, 2, 30), rng.integers(0, 2, 30)),
        (np.zeros(5, int), np.zeros(5, int)),  # nothing positive: P, R, F1 undefined
        (np.zeros(5, int), np.array([0, 1, 0, 0, 0])),  # recall undefined
        (np.array([1, 1, 0]), np.zeros(3, int)),
    ]  # precision undefined
    for y, p in cases:
        s = ev.binary_scores(y, p, zero_division=policy)
        for name, fn in (
            ("f1", f1_score),
            ("precision", precision_score),
            ("recall", recall_score),
        ):
            want = fn(y, p, zero_division=sk_zero_division)
            assert (math.isnan(s[name]) and math.isnan(want)) or s[name] == pytest.approx(want)
        assert s["accuracy"] == pytest.approx(accuracy_score(y, p))


def test_summary_under_both_policies():
    s = ev.MetricSummary.of([0.5, float("nan"), 1.0], "exclude")
    assert (s.mean, s.n, s.n_undefined) == (0.75, 2, 1)
    assert s.std == pytest.approx(0.25)
    z = ev.MetricSummary.of([0.5, float("nan"), 1.0], "zero")
    assert (z.mean, z.n, z.n_undefined) == (0.5, 3, 1)
    assert z.std == pytest.approx(np.std([0.5, 0.0, 1.0]))


def test_binary_scores_rejects_an_unknown_policy():
    with pytest.raises(ConfigError, match="zero_division"):
        ev.binary_scores([0, 1], [0, 1], zero_division="drop")


@pytest.fixture(scope="module")
def one_class(sim_bundle):
    """The bundle with one participant whose every competence rating is low."""
    ep = sim_bundle.episodes.copy()
    pid = sorted(set(ep["participant_id"]))[2]
    ep.loc[ep["participant_id"] == pid, "competence"] = 1.0
    return replace(sim_bundle, episodes=ep), pid


def test_one_class_participant_under_both_policies(one_class):
    """scikit-learn's zero_division=0 by default: the one-class participant scores 0 where
    a denominator is zero and stays in the mean; 'exclude' leaves it out; the report and
    the Markdown give both."""
    from sklearn.metrics import f1_score, precision_score, recall_score

    bundle, pid = one_class
    res = {
        zd: ev.evaluate_lopo(bundle, baseline=None, n_init=1, zero_division=zd, progress=False)
        for zd in ev.ZERO_DIVISION
    }
    s_zero, s_excl = (res[zd].scores[("competence", "cbn")] for zd in ev.ZERO_DIVISION)
    row = {r.participant_id: r for r in s_zero.per_participant}[pid]
    assert row.n_high == 0 and "recall" in row.undefined
    rows_e = {r.participant_id: r for r in s_excl.per_participant}
    assert row.recall == 0.0 and math.isnan(rows_e[pid].recall)
    # the row's counts (no high rating: tp = fn = 0) scored by scikit-learn directly
    for name, fn in (("f1", f1_score), ("precision", precision_score), ("recall", recall_score)):
        yt = np.zeros(row.n, int)
        yp = np.r_[np.ones(row.fp, int), np.zeros(row.tn, int)]
        assert getattr(row, name) == pytest.approx(fn(yt, yp, zero_division=0))
    P = len(s_zero.per_participant)
    assert s_zero.summary["recall"].n == P and s_zero.summary["recall"].n_undefined == 1
    assert s_excl.summary["recall"].n == P - 1
    others = [r.recall for r in s_zero.per_participant if r.participant_id != pid]
    assert s_excl.summary["recall"].mean == pytest.approx(np.mean(others))
    assert s_zero.summary["recall"].mean == pytest.approx(np.mean(others + [0.0]))
    # the same folds: both policies predict identically, and each reports the other's view
    np.testing.assert_array_equal(s_zero.proba, s_excl.proba)
    assert s_zero.summary_under("exclude")["recall"] == s_excl.summary["recall"]
    d = res["zero"].to_dict()
    assert d["policy"]["zero_division"] == "zero"
    alt = d["competence"]["cbn"]["other_zero_division"]
    assert alt["zero_division"] == "exclude" and alt["recall"]["n_participants"] == P - 1
    assert "other zero-division policy (exclude)" in res["zero"].to_markdown()


# --- the Λ search --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def selection(sim_features):
    return ev.search_bins(sim_features, "quick", n_init=1, progress=False)


@pytest.mark.parametrize("estimator", ["mle", "bdeu"])
def test_search_equals_plain_refit(sim_features, selection, estimator):
    pids = selection.participants
    splits = [(0, 1, 0), (1, 0, 5), (3, 5, 15), (5, 2, 9)]
    sel = (
        selection
        if estimator == "mle"
        else ev.search_bins(
            sim_features,
            "quick",
            estimator="bdeu",
            n_init=1,
            progress=False,
            pairs=[(pids[t], pids[v]) for t, v, _ in splits],
        )
    )
    assert selection.n_splits == len(pids) * (len(pids) - 1)
    # every configuration of two splits (MLE: some hit evidence the model finds impossible)
    splits = splits + [(t, v, c) for t, v, _ in splits[:2] for c in range(sel.grid.size)]
    for t, v, c in splits:
        want = split_val_f1_reference(
            sim_features, pids[t], pids[v], sel.grid.bins_of(c), estimator=estimator, n_init=1
        )
        got = sel.val_f1[:, t, v, c]
        np.testing.assert_array_equal(got, np.asarray(want))


def test_search_equals_pgmpy_refit(sim_features):
    """pgmpy's fit + VariableElimination (BDeu: pgmpy answers NaN for evidence that MLE makes
    impossible, where the CBN falls back to P(y | parents); see cbn.CBN.predict_proba)."""
    pids = sorted(set(sim_features.participant_ids))
    sel = ev.search_bins(
        sim_features,
        "quick",
        estimator="bdeu",
        n_init=1,
        progress=False,
        pairs=[(pids[4], pids[1])],
    )
    want = split_val_f1_reference(
        sim_features, pids[4], pids[1], sel.grid.bins_of(10), estimator="bdeu", n_init=1, pgmpy=True
    )
    np.testing.assert_array_equal(sel.val_f1[:, 4, 1, 10], np.asarray(want))


@pytest.mark.parametrize("estimator, ess", [("mle", 10.0), ("bdeu", 10.0), ("bdeu", 0.5)])
def test_search_kernel_equals_the_numpy_loop(sim_features, estimator, ess):
    """Every training set of the small bundle, every configuration of the 'quick' grid:
    the compiled kernel's table is the former numpy loop's exactly -- with MLE also where the
    evidence is impossible and the fallback P(y | parents) decides (and changes labels).
    Again with competence rarely high in training and never in validation, so that F1 is
    often undefined: NaN in the same places."""
    import itertools

    data, pids = ev_protocol._search_data(sim_features)
    grid, seeds = ev.GRIDS["quick"], ev_protocol._series_seeds(0)
    rng = np.random.default_rng(0)
    fallbacks, nan = [], 0
    for pair in itertools.combinations(range(len(pids)), 2):
        codes = ev_protocol._pair_codes(data, pair, grid, 1, seeds)
        y_tr, y_val = codes.y_tr.copy(), codes.y_val.copy()
        y_tr[:, 0] = rng.random(len(y_tr)) < 0.1
        y_val[:, 0] = 0
        for c in (codes, replace(codes, y_tr=y_tr, y_val=y_val)):
            want = pair_f1_numpy(c, grid, estimator, ess, fallbacks)
            got = ev_protocol._pair_f1(c, grid, estimator, ess)
            assert np.array_equal(got, want, equal_nan=True)
            nan += int(np.isnan(want).sum())
    assert nan > 0
    if estimator == "mle":
        assert sum(n for n, _ in fallbacks) > 0 and sum(c for _, c in fallbacks) > 0
    else:
        assert not fallbacks


def test_importing_the_search_does_not_load_numba():
    """numba (seconds to import, more to compile) loads when a search runs, not before."""
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import sys, causalnav, causalnav.evaluation; "
        "from causalnav.evaluation import protocol; print('numba' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).resolve().parents[1],
    )
    assert out.stdout.strip() == "False"


def test_search_pairs_subset_and_parallel(sim_features, selection):
    pids = selection.participants
    part = ev.search_bins(
        sim_features, "quick", n_init=1, pairs=[(pids[0], pids[3])], n_jobs=2, progress=False
    )
    assert part.n_splits == 2
    np.testing.assert_array_equal(part.val_f1[:, 0, 3], selection.val_f1[:, 0, 3])
    np.testing.assert_array_equal(part.val_f1[:, 3, 0], selection.val_f1[:, 3, 0])
    assert np.isnan(part.val_f1[:, 1, 2]).all()


def test_nested_selection_ignores_the_test_participant(sim_bundle, selection):
    """Splits (X, v) never see X: changing X's data leaves them, and Λ_X, unchanged."""
    pid = selection.participants[1]
    other = ev.search_bins(
        _with_extreme_participant(sim_bundle, pid), "quick", n_init=1, progress=False
    )
    np.testing.assert_array_equal(other.val_f1[:, 1], selection.val_f1[:, 1])
    assert other.best_for_test(pid) == selection.best_for_test(pid)
    assert not np.array_equal(other.val_f1[:, 0], selection.val_f1[:, 0], equal_nan=True)


def test_selection_aggregates_and_zero_division(selection):
    """The per-test sums are those of the kept splits; 'zero' counts an undefined F1 as 0
    over every computed split, 'exclude' averages the defined ones only."""
    v = selection.val_f1
    np.testing.assert_allclose(selection.f1_sum, np.nansum(v, axis=2), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(selection.n_defined, (~np.isnan(v)).sum(axis=2))
    P = len(selection.participants)
    assert (selection.n_computed == P - 1).all()
    flat = v.reshape(2, -1, selection.grid.size)
    with np.errstate(invalid="ignore"):
        zero = np.nansum(flat, axis=1) / (P * (P - 1))
        excl = np.nanmean(flat, axis=1)
    np.testing.assert_allclose(selection._per_target(None, "zero"), zero, atol=1e-12)
    np.testing.assert_allclose(selection._per_target(None, "exclude"), excl, atol=1e-12)
    assert selection.best() == int(np.argmax((zero[0] + zero[1]) / 2))
    t = 2
    with np.errstate(invalid="ignore"):
        want_t = np.nanmean(v[:, t], axis=1)
    np.testing.assert_allclose(selection._per_target(t, "exclude"), want_t, atol=1e-12)
    prof = selection.profiles()
    assert set(prof) == {
        "initial_robot_rotation",
        "total_robot_rotation",
        "robot_rotation_change",
        "robot_pos_change",
        "human_pos_change",
    }
    best = selection.grid.bins_of(selection.best())
    crit = selection.mean_val_f1()
    for var, rows in prof.items():
        at = [r for r in rows if r["bins"] == best[var]][0]
        assert at["at_best"] == pytest.approx(crit[selection.best()])
        assert all(r["best_over_others"] <= crit.max() + 1e-12 for r in rows)


def test_grid_configs_and_validation():
    g = ev.GRIDS["paper"]
    assert g.size == 3025 * 7 and g.human == tuple(range(2, 9))
    assert ev.GRIDS["paper-human4"].size == 3025
    assert g.bins_of(g.size - 1) == {
        "initial_robot_rotation": 6,
        "total_robot_rotation": 6,
        "robot_rotation_change": 12,
        "robot_pos_change": 12,
        "human_pos_change": 8,
    }
    assert (
        g.bins_of(
            g.index_of(
                {
                    "initial_robot_rotation": 4,
                    "total_robot_rotation": 4,
                    "robot_rotation_change": 11,
                    "robot_pos_change": 10,
                    "human_pos_change": 4,
                }
            )
        )["robot_rotation_change"]
        == 11
    )
    quick = ev.GRIDS["quick"]
    assert quick.configs()[quick.index_of(quick.bins_of(7))] == quick.bins_of(7)
    with pytest.raises(ConfigError, match="Λ grid"):
        ev.BinGrid(initial=(1, 2), total=(2,), rotation=(2,), position=(2,))


def test_paper_and_nested_protocols(sim_bundle, selection):
    paper = ev.evaluate_paper_protocol(
        sim_bundle, grid="quick", baseline=None, n_init=1, progress=False
    )
    assert paper.protocol == "paper"
    best = selection.grid.bins_of(selection.best())
    assert dict(paper.bins) == best
    nested = ev.evaluate_paper_protocol(
        sim_bundle, grid="quick", nested=True, baseline=None, n_init=1, progress=False
    )
    for pid, bins in nested.fold_bins.items():
        assert dict(bins) == selection.grid.bins_of(selection.best_for_test(pid))
    rows = nested.scores[("competence", "cbn")].per_participant
    assert all(dict(r.bins) == dict(nested.fold_bins[r.participant_id]) for r in rows)
    # one search serves both protocols: the same result as searching again
    reused = ev.evaluate_paper_protocol(
        sim_bundle, nested=True, baseline=None, n_init=1, selection=selection, progress=False
    )
    assert {p: dict(b) for p, b in reused.fold_bins.items()} == {
        p: dict(b) for p, b in nested.fold_bins.items()
    }
    np.testing.assert_array_equal(
        reused.scores[("competence", "cbn")].proba, nested.scores[("competence", "cbn")].proba
    )


# --- the report ----------------------------------------------------------------------------


def test_report_layout(lopo, tmp_path):
    d = json.loads(lopo.to_json(tmp_path / "r.json"))
    assert d["protocol"] == "lopo"
    assert set(d["bins"]) >= {"robot_pos_change", "robot_rotation_change"}
    for target in ("competence", "intention"):
        for method in ("cbn", "rf"):
            m = d[target][method]
            for metric in ("f1", "accuracy", "precision", "recall"):
                assert set(m[metric]) == {"mean", "std"}
            assert len(m["per_participant"]) == 6
            assert set(m["pooled"]) >= {"f1", "accuracy", "precision", "recall"}
    md = lopo.to_markdown()
    assert md.splitlines()[0] == "| Method | F1 | Accuracy | Precision | Recall |"
    assert "**Competence**" in md and "**Intention**" in md and "RF" in md
    lopo.to_csv(tmp_path / "t.csv")
    csv = pd.read_csv(tmp_path / "t.csv")
    assert list(csv["method"]) == ["cbn", "rf", "cbn", "rf"]


def test_navigation_features(sim_bundle, sim_features):
    nav = ev.navigation_features(sim_bundle, sim_features, n_pedestrians=2)
    assert list(nav.index) == list(sim_features.sample_ids)
    assert "goal_x_0" in nav and "ped2_theta_8" in nav and "robot_pos_change_8" in nav
    # the goal in the robot frame at t=0 is at distance d_0, angle = misalignment
    ep = sim_bundle.episodes.groupby("sample_id", sort=False).first()
    d0 = np.hypot(ep["goal_x"] - ep["robot_x"], ep["goal_y"] - ep["robot_y"]).to_numpy()
    np.testing.assert_allclose(np.hypot(nav["goal_x_0"], nav["goal_y_0"]), d0, atol=1e-9)
    np.testing.assert_allclose(
        np.abs(np.arctan2(nav["goal_y_0"], nav["goal_x_0"])),
        sim_features.scalars["initial_robot_rotation"],
        atol=1e-9,
    )
    d = np.hypot(nav["ped1_x_3"], nav["ped1_y_3"])
    assert (d[d.notna()] <= 7.2).all()
    both = nav[["ped1_x_3", "ped2_x_3"]].dropna()
    assert (
        np.hypot(nav.loc[both.index, "ped1_x_3"], nav.loc[both.index, "ped1_y_3"])
        <= np.hypot(nav.loc[both.index, "ped2_x_3"], nav.loc[both.index, "ped2_y_3"])
    ).all()


# --- the simulated study ---------------------------------------------------------------------


def test_study_refuses_a_bundle_without_hidden_rater(tiny_bundle):
    with pytest.raises(ConfigError):
        ev.run_study(object(), tiny_bundle)


def test_study_runs_and_reports(sim_bundle, tmp_path):
    from causalnav.model.causal_model import CausalModel

    model = CausalModel(test_size=30).fit(sim_bundle)
    res = ev.run_study(
        model,
        sim_bundle,
        n_scenarios=2,
        n_raters=4,
        epsilon=0.6,
        min_support=1,
        random_effects="nested",
        progress=False,
    )
    d = json.loads(res.to_json(tmp_path / "s.json"))
    assert set(d["phases"]) == {"H1", "H2"}
    assert d["paper_humans"]["H1"]["mean"] == {"original": 1.96, "counterfactual": 3.59}
    for ph in res.phases.values():
        assert set(ph.scenarios) <= set(model.test_ids_)
        assert len(ph.ratings) == 2 * 4 * len(ph.scenarios)
        assert ph.ratings["rating"].between(1, 5).all()
    assert "paper's humans" in res.to_markdown() and "simulated raters" in res.to_markdown()


def test_mixed_model_recovers_a_known_effect():
    rng = np.random.default_rng(0)
    rows = []
    scen, rat = rng.normal(0, 0.4, 6), rng.normal(0, 0.4, 12)
    for r in range(12):
        for s in range(6):
            for cond, shift in (("original", 0.0), ("counterfactual", 1.0)):
                rows.append(
                    {
                        "rater": f"r{r}",
                        "scenario": f"s{s}",
                        "condition": cond,
                        "rating": 2.0 + shift + scen[s] + rat[r] + rng.normal(0, 0.5),
                    }
                )
    df = pd.DataFrame(rows)
    for re_ in ev_study.RANDOM_EFFECTS:
        fit = ev.fit_mixed_model(df, re_)
        assert fit.effect == pytest.approx(1.0, abs=0.2)
        assert fit.F == pytest.approx((fit.effect / fit.se) ** 2)
        assert fit.p < 1e-6 and fit.n_obs == len(df)


# --- CLI -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sim_dir(sim_bundle, tmp_path_factory):
    from causalnav.data.bundle import write_bundle

    return write_bundle(sim_bundle, tmp_path_factory.mktemp("b") / "sim")


def test_cli_evaluate(sim_dir, tmp_path, capsys):
    from causalnav.cli import main

    out = tmp_path / "report.json"
    code = main(
        [
            "evaluate",
            str(sim_dir),
            "--baseline",
            "none",
            "--bins",
            "robot_pos_change=6",
            "--out",
            str(out),
            "--csv",
            str(tmp_path / "t.csv"),
        ]
    )
    assert code == 0
    report = json.loads(out.read_text())
    assert report["protocol"] == "lopo" and report["bins"]["robot_pos_change"] == 6
    assert "rf" not in report["competence"]
    assert len(report["intention"]["cbn"]["per_participant"]) == 6
    assert "| Method | F1 |" in capsys.readouterr().out
    assert (tmp_path / "t.csv").exists()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--jobs", "0"], "jobs"),
        (["--protocol", "paper", "--bins", "robot_pos_change=6"], "--bins"),
        (["--bins", "robot_pos_change=1"], "at least 2"),
        (["--scheduler", "local"], "--backend dask"),
        (["--surface", "s.csv"], "--protocol paper or nested"),
    ],
)
def test_cli_evaluate_bad_input_exit_2(sim_dir, tmp_path, capsys, argv, message):
    from causalnav.cli import main

    code = main(
        ["evaluate", str(sim_dir), "--baseline", "none", "--out", str(tmp_path / "r.json"), *argv]
    )
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
    assert not (tmp_path / "r.json").exists()


def test_cli_evaluate_missing_bundle_exit_2(tmp_path, capsys):
    from causalnav.cli import main

    assert main(["evaluate", str(tmp_path / "nope"), "--out", str(tmp_path / "r.json")]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_cli_study_refuses_a_bundle_without_hidden_rater(sim_bundle, tmp_path, capsys):
    from conftest import write_bundle_dir

    from causalnav.cli import main
    from causalnav.model.causal_model import CausalModel

    model = tmp_path / "m.json"
    CausalModel(test_size=10).fit(sim_bundle).save(model)
    plain = write_bundle_dir(tmp_path / "plain")
    code = main(["study", str(model), str(plain), "--out", str(tmp_path / "s.json")])
    err = capsys.readouterr().err
    assert code == 2 and "simulat" in err and "Traceback" not in err
    assert not (tmp_path / "s.json").exists()


def _comparable(report: dict) -> dict:
    """A report without what legitimately differs between runs (timing, workers, machine)."""
    report = json.loads(json.dumps(report))
    report.pop("timing")
    for key in ("n_jobs", "joblib_backend", "machine"):
        report["config"].pop(key)
    if "selection" in report:
        report["selection"].pop("seconds")
    return report


@pytest.mark.slow
def test_cli_evaluate_on_a_dask_cluster_equals_jobs_1(sim_dir, tmp_path, monkeypatch):
    """A real dask.distributed LocalCluster (2 worker processes): the nested protocol's
    search and LOPO run there, and the report equals the serial one exactly."""
    import sys
    import types

    distributed = pytest.importorskip("dask.distributed")
    from causalnav.cli import main

    # Worker processes are spawned, and spawn re-runs the parent's __main__ script; in a
    # pytest session that can be a temporary script another test left there (Streamlit's
    # AppTest), so give the workers a plain __main__ (the CLI's is causalnav.__main__,
    # which spawn skips).
    monkeypatch.setitem(sys.modules, "__main__", types.ModuleType("__main__"))

    common = [
        "evaluate",
        str(sim_dir),
        "--protocol",
        "nested",
        "--grid",
        "quick",
        "--baseline",
        "rf",
    ]
    assert main([*common, "--jobs", "1", "--out", str(tmp_path / "serial.json")]) == 0
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        before = cluster.scheduler.transition_counter
        code = main(
            [
                *common,
                "--backend",
                "dask",
                "--scheduler",
                cluster.scheduler_address,
                "--out",
                str(tmp_path / "dask.json"),
            ]
        )
        ran = cluster.scheduler.transition_counter - before
    assert code == 0
    assert ran > 0  # tasks went through the cluster's scheduler
    serial = json.loads((tmp_path / "serial.json").read_text())
    on_dask = json.loads((tmp_path / "dask.json").read_text())
    assert on_dask["config"]["joblib_backend"] == "dask"
    assert serial["config"]["joblib_backend"] == "loky"
    assert _comparable(on_dask) == _comparable(serial)


@pytest.mark.slow
def test_cli_evaluate_dask_unreachable_scheduler_exit_2(sim_dir, tmp_path, capsys):
    pytest.importorskip("dask.distributed")
    from causalnav.cli import main

    code = main(
        [
            "evaluate",
            str(sim_dir),
            "--baseline",
            "none",
            "--backend",
            "dask",
            "--scheduler",
            "tcp://127.0.0.1:9",
            "--out",
            str(tmp_path / "r.json"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "no Dask scheduler answered" in err and "Traceback" not in err


def test_batched_f1_is_scikit_learns_f1():
    """The numpy reference of the Λ search's F1 (one matrix product for every configuration
    and participant; the compiled kernel must equal it) gives scikit-learn's f1_score to the
    last bit, NaN where it is undefined."""
    from sklearn.metrics import f1_score

    rng = np.random.default_rng(7)
    n, groups, configs = 60, 4, 25
    group = rng.integers(0, groups, n)
    y = rng.integers(0, 2, n)
    y[group == 3] = 0  # a participant with no high rating: F1 undefined or 0
    pred = rng.random((configs, n)) < rng.random((configs, 1))
    pred[0] = False
    pos = np.stack([(group == g) & (y == 1) for g in range(groups)], axis=1).astype(float)
    neg = np.stack([(group == g) & (y == 0) for g in range(groups)], axis=1).astype(float)
    fast = f1_rows(pred, pos, neg)
    for j in range(configs):
        for g in range(groups):
            sel = group == g
            want = f1_score(y[sel], pred[j, sel].astype(int), zero_division=np.nan)
            assert (math.isnan(fast[j, g]) and math.isnan(want)) or fast[j, g] == want, (j, g)
    assert np.isnan(fast[0, 3])  # nothing predicted high, nothing rated high


def test_a_stored_report_reads_back_into_an_evaluation_result(root):
    """EvaluationResult.from_dict(REPORT.json) writes the same report again, and its table
    is the one the Evaluation page shows."""
    import json

    from causalnav.evaluation.result import EvaluationResult
    from causalnav.exceptions import ConfigError

    stored = json.loads((root / "assets" / "robot_following_sim.evaluation.json").read_text())
    result = EvaluationResult.from_dict(stored)
    again = result.to_dict()
    for key in (
        "protocol",
        "bins",
        "competence",
        "intention",
        "participants",
        "n_samples",
        "policy",
        "timing",
    ):
        assert again[key] == stored[key], key
    table = result.summary_frame()
    cbn = table[(table["target"] == "competence") & (table["method"] == "Causal (CBN)")]
    f1 = stored["competence"]["cbn"]["f1"]
    assert cbn["f1"].item() == f"{f1['mean']:.3f} ± {f1['std']:.3f}"
    with pytest.raises(ConfigError, match="not an evaluate REPORT.json"):
        EvaluationResult.from_dict({"protocol": "lopo"})
