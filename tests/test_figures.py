"""Figures for clusters, bins, CPDs, the BFS replay, data and evaluation (figures.py):
inspected as plotly objects, on the default model (no browser needed)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from causalnav import figures, load_bundle, load_model
from causalnav.search.bfs import SearchSpace, search
from causalnav.search.explain import search_overview


@pytest.fixture(scope="module")
def default():
    bundle = load_bundle(ROOT / "assets" / "robot_following_sim")
    model = load_model(ROOT / "assets" / "robot_following_sim.model.json")
    return bundle, model


def test_cluster_figure_one_panel_per_cluster_in_display_units(default):
    _, model = default
    disc = model.discretizer_
    fig = figures.cluster_figure(disc, "robot_rotation_change", highlight=[2])
    k = disc.cardinality_["robot_rotation_change"]
    centroids = [t for t in fig.data if t.name.startswith("cluster") and "10-90" not in t.name]
    assert len(centroids) == k
    # degrees, not radians: the centroid trace is the stored centroid times 180/pi
    np.testing.assert_allclose(
        centroids[3].y, np.degrees(disc.centroids_["robot_rotation_change"][3])
    )
    np.testing.assert_allclose(centroids[3].x, disc.times_)
    assert centroids[2].line.color == figures.COLORS["highlight"]
    assert all(t.mode == "lines" for t in fig.data if "10-90" in t.name)
    # panel titles give member counts in the search's numbering
    titles = [a.text for a in fig.layout.annotations]
    assert titles[0].startswith(f"0: n={int(disc.spread_['robot_rotation_change'].counts[0])}")


def test_edges_figure_has_one_bar_per_bin(default):
    _, model = default
    disc = model.discretizer_
    fig = figures.edges_figure(disc, "initial_robot_rotation")
    bars = fig.data[0]
    assert len(bars.x) == disc.cardinality_["initial_robot_rotation"]
    assert sum(bars.y) == disc.counts_["initial_robot_rotation"].sum()
    assert "°" in fig.layout.xaxis.title.text


def test_cpd_heatmap_slices_the_table_and_greys_low_support(default):
    _, model = default
    parents = model.parents("competence")
    table = model.probability_table("competence")
    support = model.support_table(parents)
    fixed = {"initial_robot_rotation": 1, "total_robot_rotation": 2}
    fig = figures.cpd_heatmap(parents, table, support, fixed=fixed, min_support=5, epsilon=0.9)
    p = np.asarray(fig.data[0].z, dtype=float)
    i, t = parents.index("initial_robot_rotation"), parents.index("total_robot_rotation")
    r, c = parents.index("robot_pos_change"), parents.index("robot_rotation_change")
    expected = np.moveaxis(table, (i, t, r, c), (0, 1, 2, 3))[1, 2]  # rows position, cols rotation
    np.testing.assert_allclose(p, expected)
    grey = np.asarray(fig.data[1].z, dtype=float)
    s = np.moveaxis(support, (i, t, r, c), (0, 1, 2, 3))[1, 2]
    assert np.array_equal(np.isfinite(grey), s <= 5)
    assert fig.layout.yaxis.title.text.startswith("robot_pos_change")


def test_search_figure_replays_the_trace(default):
    bundle, model = default
    space = SearchSpace.from_model(model, "competence")
    table = search_overview(model, bundle, bundle.sample_ids[:300], mode="paper")
    sid = table[table["status"] == "solved"]["sample_id"].iloc[0]
    codes = model.encode(bundle).loc[sid]
    result = search(space, {v: int(codes[v]) for v in space.variables}, target="competence")
    full = figures.search_figure(result, space=space)
    names = {t.name for t in full.data}
    assert {"solution", "path", "start", "visited"} <= names
    first = figures.search_figure(result, 0, space=space)
    assert "solution" not in {t.name for t in first.data}
    assert "BFS step 0/" in first.layout.title.text
    # the solution star sits at the solution's rotation / position cluster
    star = next(t for t in full.data if t.name == "solution" and len(t.x))
    assert (star.x[0], star.y[0]) == (
        result.solution["robot_rotation_change"],
        result.solution["robot_pos_change"],
    )


def test_trajectories_figure_goal_centred(default):
    bundle, _ = default
    ids = bundle.sample_ids[:5]
    fig = figures.trajectories_figure(bundle, ids)
    paths = [t for t in fig.data if t.mode == "lines"]
    assert len(paths) == 5
    for p in paths:
        assert p.y[0] == pytest.approx(0.0, abs=1e-9) and p.x[0] < 0  # start on the -x axis


def _report(f1_p2):
    """A two-participant LOPO report as ``evaluate`` writes it (hand-made numbers)."""

    def row(pid, f1):
        return {
            "participant_id": pid,
            "n": 4,
            "n_high": 2,
            "tp": 1,
            "fp": 1,
            "fn": 1,
            "tn": 1,
            "f1": f1,
            "accuracy": 0.5,
            "precision": 0.5,
            "recall": 0.5,
            "undefined": [] if f1 is not None else ["f1"],
        }

    scores = {k: {"mean": 0.7, "std": 0.1} for k in ("f1", "accuracy", "precision", "recall")}
    scores |= {
        "n_participants": {k: 2 for k in scores},
        "n_undefined": {k: 0 for k in scores},
        "per_participant": [row("P1", 0.6), row("P2", f1_p2)],
        "pooled": {
            "f1": 0.5,
            "accuracy": 0.5,
            "precision": 0.5,
            "recall": 0.5,
            "tp": 2,
            "fp": 2,
            "fn": 2,
            "tn": 2,
            "n": 8,
        },
    }
    return {
        "protocol": "lopo",
        "bins": {"robot_pos_change": 10},
        "participants": ["P1", "P2"],
        "n_samples": 8,
        "competence": {m: scores for m in ("cbn", "rf")},
    }


def test_evaluation_figures_from_a_result():
    from causalnav.evaluation.result import EvaluationResult

    result = EvaluationResult.from_dict(_report(None))
    fig = figures.evaluation_figure(result)
    assert [t.name for t in fig.data] == ["CBN", "Random Forest"]
    assert list(fig.data[0].y) == [0.7] * 4
    spread = figures.participant_spread_figure(result)
    assert list(spread.data[0].y) == [0.6]  # the undefined (null) score is left out
    both = figures.participant_spread_figure(EvaluationResult.from_dict(_report(0.8)))
    assert list(both.data[0].y) == [0.6, 0.8]


def test_study_figure_labels_simulated_and_paper(root):
    import json

    from causalnav.evaluation.study import StudyResult

    stored = json.loads((root / "assets" / "robot_following_sim.study.json").read_text())
    study = StudyResult.from_dict(stored)
    fig = figures.study_figure(study)
    names = [t.name for t in fig.data]
    assert "original (simulated raters)" in names and "counterfactual (paper's humans)" in names
    paper = next(t for t in fig.data if t.name == "counterfactual (paper's humans)")
    assert list(paper.y) == [
        stored["paper_humans"][p]["mean"]["counterfactual"] for p in ("H1", "H2")
    ]
    ours = next(t for t in fig.data if t.name == "counterfactual (simulated raters)")
    assert list(ours.y) == [stored["phases"][p]["mean"]["counterfactual"] for p in ("H1", "H2")]
    # the STUDY.json reads back whole: the same report again, and the page's table
    assert study.to_dict()["phases"] == stored["phases"]
    table = study.summary_frame()
    assert table["phase"].tolist() == list(stored["phases"])
    assert table["F"].tolist() == [
        stored["phases"][p]["mixed_model"]["F"] for p in stored["phases"]
    ]
