"""causalnav.figures.structure: the structure report drawn on the DAG (inspected, not looked at)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from causalnav.evaluation.structure import EdgeStrength, StructureReport
from causalnav.exceptions import ConfigError
from causalnav.figures.structure import EDGE_AGREEMENT, structure_agreement_figure


@pytest.fixture(scope="module")
def stored(root):
    return StructureReport.from_json(root / "assets" / "robot_following_sim.structure.json")


def _arrows(fig):
    return [a for a in fig.layout.annotations if a.showarrow]


def test_every_expert_edge_and_every_strong_learned_pair_is_one_arrow(stored):
    fig = structure_agreement_figure(stored)
    agreement = fig.layout.meta["agreement"]
    arrows = _arrows(fig)
    assert len(arrows) == len(agreement)
    expert = {tuple(e) for e in stored.structure}
    assert {(d["a"], d["b"]) for d in agreement if d["kind"] != "learned_only"} == expert
    learned = [s for s in stored.strength if not s.expert and s.strength >= 0.5]
    assert {(d["a"], d["b"]) for d in agreement if d["kind"] == "learned_only"} == {
        (s.a, s.b) for s in learned
    }
    for d, arrow in zip(agreement, arrows):
        assert arrow.arrowcolor == EDGE_AGREEMENT[d["kind"]][1]
        assert f"{d['strength']:.2f}" in arrow.hovertext
    widths = {(d["a"], d["b"]): a.arrowwidth for d, a in zip(agreement, arrows)}
    strengths = {(d["a"], d["b"]): d["strength"] for d in agreement}
    ordered = sorted(widths, key=strengths.get)
    assert [widths[e] for e in ordered] == sorted(widths.values())  # wider = stronger
    assert widths[ordered[0]] < widths[ordered[-1]]


def test_kinds_follow_the_threshold_and_the_legend_lists_them(stored):
    fig = structure_agreement_figure(stored, threshold=0.5)
    kinds = {d["kind"] for d in fig.layout.meta["agreement"]}
    assert kinds == {"both", "expert_only", "learned_only"}  # the default bundle has all three
    legend = {t.name for t in fig.data if t.mode == "lines"}
    assert legend == {EDGE_AGREEMENT[k][0] for k in kinds}
    # at threshold 1.0 an edge learned in 21 % of resamples is expert-only
    strict = structure_agreement_figure(stored, threshold=1.0).layout.meta["agreement"]
    weak = next(d for d in strict if (d["a"], d["b"]) == ("robot_pos_change", "intention"))
    assert weak["kind"] == "expert_only"


def test_an_expert_edge_never_learned_is_thin_and_expert_only(stored):
    zero = replace(
        stored,
        strength=tuple(
            EdgeStrength(s.a, s.b, 0.0, 0.0, s.expert) for s in stored.strength if s.expert
        ),
    )
    agreement = structure_agreement_figure(zero).layout.meta["agreement"]
    assert all(d["kind"] == "expert_only" and d["strength"] == 0.0 for d in agreement)


def test_no_bootstrap_or_bad_threshold_is_refused(stored):
    with pytest.raises(ConfigError, match="n_bootstrap=0"):
        structure_agreement_figure(replace(stored, strength=(), n_bootstrap=0))
    with pytest.raises(ConfigError, match="threshold"):
        structure_agreement_figure(stored, threshold=0)
