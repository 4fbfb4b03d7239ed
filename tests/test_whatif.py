"""Tests for causalnav.search.whatif and explain.alternatives: hand-set states, sensitivity and every
minimal-change solution, on hand-made tables, then on the default bundle."""

from __future__ import annotations

import numpy as np
import pytest

from causalnav.search.trajectory import search_space
from causalnav.search.bfs import SearchSpace, search
from causalnav.search.explain import alternatives, explain_sample
from causalnav.search.realisable import BehaviourSpace, search_realisable
from causalnav.search.whatif import evaluate_state, minimal_solutions, sensitivity

from cf_support import default_assets

POS, ROT = "robot_pos_change", "robot_rotation_change"
# a 3 x 3 grid: two states at distance 1 from (1, 1) qualify, (0, 1) and (1, 2)
P = np.array([[0.2, 0.95, 0.1],
              [0.1, 0.3, 0.97],
              [0.5, 0.6, 0.2]])


def space():
    return SearchSpace((POS, ROT), (3, 3), {"competence": P,
                                             "intention": np.full((3, 3), 0.8)},
                       np.full((3, 3), 10))


def test_evaluate_state_reads_every_target_and_the_support():
    e = evaluate_state(space(), {POS: 1, ROT: 2})
    assert dict(e.probabilities) == {"competence": 0.97, "intention": 0.8}
    assert e.probability == 0.8 and e.support == 10


def test_sensitivity_by_hand():
    s = sensitivity(space(), (1, 1), "competence")
    assert s.baseline == 0.3
    assert s.curves[POS].tolist() == [0.95, 0.3, 0.6]
    assert s.curves[ROT].tolist() == [0.1, 0.3, 0.97]
    assert (s.low(ROT), s.high(ROT)) == (0.1, 0.97) and s.ranked() == [ROT, POS]
    both = sensitivity(space(), (1, 1), "both")  # min over the targets
    assert both.curves[POS].tolist() == [0.8, 0.3, 0.6]


def test_minimal_solutions_paper_mode():
    r = search(space(), (1, 1), target="competence")
    assert r.solution_state == (0, 1)  # the first one BFS meets (position -1)
    assert minimal_solutions(r, space()) == ((0, 1), (1, 2))


def test_minimal_solutions_respect_frozen_variables():
    r = search(space(), (1, 1), target="competence", immutable=(POS,))
    assert r.solution_state == (1, 2)
    assert minimal_solutions(r, space()) == ((1, 2),)


def test_minimal_solutions_realisable_mode():
    pos, rot = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    b = BehaviourSpace("s", (POS, ROT), (3, 3), (1, 1), {POS: pos, ROT: rot})
    r = search_realisable(space(), b, (1, 1), target="competence")
    assert minimal_solutions(r, space(), b) == ((0, 1), (1, 2))
    with pytest.raises(Exception, match="BehaviourSpace"):
        minimal_solutions(r, space())


@pytest.mark.parametrize("mode", ["realisable", "paper"])
def test_alternatives_on_the_default_bundle(mode):
    bundle, model = default_assets()
    pred = model.predict(bundle).set_index("sample_id")
    ids = [s for s in model.test_ids_ if pred.loc[s, "competence_pred"] == 0]
    e = next(e for e in (explain_sample(model, bundle, s, mode=mode) for s in ids)
             if e.status == "solved")
    table = alternatives(model, bundle, e)
    assert len(table) >= 1 and table.loc[0, "changes"]
    assert (table["max_m"] >= table["mean_m"]).all() and (table["mean_m"] >= 0).all()
    if mode == "realisable":  # every listed trajectory qualifies on its own realised state
        assert (table["p_realised"] > 0.9).all() and (table["support_realised"] > 5).all()
    # a frozen variable never changes in any listed solution
    frozen = next(f for f in (explain_sample(model, bundle, s, mode=mode, immutable=(ROT,))
                              for s in ids) if f.status == "solved")
    k = frozen.result.variables.index(ROT)
    listed = minimal_solutions(frozen.result, search_space(model, "competence"),
                               frozen.behaviours)
    assert listed and all(s[k] == frozen.result.start_state[k] for s in listed)
