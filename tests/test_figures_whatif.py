"""Figures of the what-if tools: tornado, mutual information, marginals on the DAG, paths."""

from __future__ import annotations

import numpy as np
import pytest
from cf_support import default_assets

from causalnav import figures
from causalnav.model.inference import mutual_information, posterior_marginals
from causalnav.search.bfs import SearchSpace
from causalnav.search.synthesis import synthesize
from causalnav.search.trajectory import search_space
from causalnav.search.whatif import sensitivity


def test_tornado_orders_by_range_and_marks_every_interval():
    s = SearchSpace(
        ("a", "b"),
        (3, 2),
        {"competence": np.array([[0.1, 0.2], [0.4, 0.3], [0.9, 0.5]])},
        np.arange(6).reshape(3, 2),
    )
    fig = figures.tornado_figure(sensitivity(s, (1, 0), "competence"), epsilon=0.8)
    rng = next(t for t in fig.data if t.name == "range")
    assert list(rng.y) == ["b", "a"]  # widest ("a", 0.1-0.9) on top = last category
    assert list(rng.base) == [0.3, 0.1] and np.allclose(rng.x, [0.1, 0.8])
    dots = next(t for t in fig.data if t.name == "intervals")
    assert len(dots.x) == 5 and "support 4" in " ".join(dots.hovertext)
    assert fig.layout.xaxis.title.text == "P(competence = 1)"


def test_mutual_information_and_posterior_figures_carry_the_numbers():
    bundle, model = default_assets()
    infos = [mutual_information(model, o) for o in ("competence", "intention")]
    fig = figures.mutual_information_figure(infos)
    comp = next(t for t in fig.data if t.name == "competence")
    assert dict(zip(comp.x, comp.y))["robot_pos_change"] == infos[0].bits["robot_pos_change"]
    codes = model.encode(bundle).iloc[0]
    ev = {v: int(codes[v]) for v in search_space(model, "competence").variables}
    post = posterior_marginals(model, ev)
    dag = figures.dag_figure(model.structure_, marginals=post, evidence=ev)
    shown = dag.layout.meta["marginals"]
    # observed nodes are labelled, the three inferred ones get their distribution
    assert set(shown) == {"competence", "intention", "human_pos_change"}
    assert shown["human_pos_change"] == pytest.approx(post["human_pos_change"].tolist())
    texts = [a.text for a in dag.layout.annotations]
    assert any(t.endswith(f"P(1) = {post['competence'][1]:.2f}") for t in texts)
    assert sum("(observed)" in t for t in texts) == 4


def test_paths_figure_draws_both_robots():
    bundle, model = default_assets()
    sid = model.test_ids_[0]
    cf = synthesize(model, bundle, sid, {"robot_pos_change": 0})
    fig = figures.paths_figure(cf)
    names = [t.name for t in fig.data]
    assert {"original robot", "counterfactual robot", "goal", "follower"} <= set(names)
    cf_trace = next(t for t in fig.data if t.name == "counterfactual robot")
    assert np.allclose(cf_trace.x, cf.frames["robot_x"])
    assert f"{cf.realised_probability:.2f}" in fig.layout.title.text
