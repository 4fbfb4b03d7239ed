"""Tests for causalnav.search.whatif and explain.alternatives: hand-set states, sensitivity
and every minimal-change solution, on hand-made tables, then on the default bundle."""

from __future__ import annotations

import numpy as np
import pytest
from cf_support import default_assets

from causalnav.search.bfs import SearchSpace, search
from causalnav.search.explain import alternatives, explain_sample
from causalnav.search.realisable import BehaviourSpace, search_realisable
from causalnav.search.trajectory import search_space
from causalnav.search.whatif import evaluate_state, minimal_solutions, sensitivity

POS, ROT = "robot_pos_change", "robot_rotation_change"
# a 3 x 3 grid: two states at distance 1 from (1, 1) qualify, (0, 1) and (1, 2)
P = np.array([[0.2, 0.95, 0.1], [0.1, 0.3, 0.97], [0.5, 0.6, 0.2]])


def space():
    return SearchSpace(
        (POS, ROT),
        (3, 3),
        {"competence": P, "intention": np.full((3, 3), 0.8)},
        np.full((3, 3), 10),
    )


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


def test_minimal_solutions_never_move_a_frozen_behaviour():
    """Realisable mode, (0, 1) and (1, 2) both one change from (1, 1): frozen position
    leaves only (1, 2), though (0, 1) is just as short and qualifies."""
    pos, rot = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    b = BehaviourSpace("s", (POS, ROT), (3, 3), (1, 1), {POS: pos, ROT: rot})
    r = search_realisable(space(), b, (1, 1), target="competence", immutable=(POS,))
    assert r.solution_state == (1, 2)
    assert minimal_solutions(r, space(), b) == ((1, 2),)


def test_minimal_solutions_keep_a_frozen_realised_variable():
    """A frozen parent the robot does not control (total rotation) must come out of the
    trajectory at the sample's own interval: behaviour (0, 1) lands in total rotation 1,
    so only (1, 2) is listed, though both qualify one change from (1, 1)."""
    tot = "total_robot_rotation"
    p = np.zeros((3, 3, 2))
    p[0, 1, 1], p[1, 2, 0] = 0.95, 0.97
    s = SearchSpace(
        (POS, ROT, tot),
        (3, 3, 2),
        {"competence": p, "intention": np.full((3, 3, 2), 0.8)},
        np.full((3, 3, 2), 10),
    )
    pos, rot = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    lands = np.zeros((3, 3), int)
    lands[0, 1] = 1
    b = BehaviourSpace("s", (POS, ROT), (3, 3), (1, 1), {POS: pos, ROT: rot, tot: lands})
    free = search_realisable(s, b, (1, 1, 0), target="competence")
    assert minimal_solutions(free, s, b) == ((0, 1), (1, 2))
    r = search_realisable(s, b, (1, 1, 0), target="competence", immutable=(tot,))
    assert minimal_solutions(r, s, b) == ((1, 2),)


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
    e = next(
        e
        for e in (explain_sample(model, bundle, s, mode=mode) for s in ids)
        if e.status == "solved"
    )
    table = alternatives(model, bundle, e)
    assert len(table) >= 1 and table.loc[0, "changes"]
    assert (table["max_m"] >= table["mean_m"]).all() and (table["mean_m"] >= 0).all()
    if mode == "realisable":  # every listed trajectory qualifies on its own realised state
        assert (table["p_realised"] > 0.9).all() and (table["support_realised"] > 5).all()
    # a frozen variable never changes in any listed solution
    frozen = next(
        f
        for f in (explain_sample(model, bundle, s, mode=mode, immutable=(ROT,)) for s in ids)
        if f.status == "solved"
    )
    k = frozen.result.variables.index(ROT)
    listed = minimal_solutions(frozen.result, search_space(model, "competence"), frozen.behaviours)
    assert listed and all(s[k] == frozen.result.start_state[k] for s in listed)


def test_alternatives_never_list_a_move_of_a_frozen_variable():
    """Paper mode, rotation frozen, on the first held-out low sample where an equally short
    solution that moves rotation qualifies (found by ignoring the freeze at the solution's
    depth): the alternatives table lists none that moves it."""
    import dataclasses

    bundle, model = default_assets()
    pred = model.predict(bundle).set_index("sample_id")
    space_ = search_space(model, "competence")
    for s in (s for s in model.test_ids_ if pred.loc[s, "competence_pred"] == 0):
        e = explain_sample(model, bundle, s, mode="paper", immutable=(ROT,))
        if e.status != "solved":
            continue
        k = e.result.variables.index(ROT)
        unfrozen = minimal_solutions(dataclasses.replace(e.result, immutable=()), space_)
        if any(st[k] != e.result.start_state[k] for st in unfrozen):
            break
    else:
        pytest.fail("no held-out low sample where freezing rotation removes a solution")
    listed = minimal_solutions(e.result, space_)
    assert all(st[k] == e.result.start_state[k] for st in listed)
    table = alternatives(model, bundle, e)
    assert len(table) == len(listed)
    # "position 1 → 2, total rotation 3 → 4": the name before each "a → b"
    moved = [part.rsplit(" ", 3)[0] for c in table["changes"] for part in c.split(", ")]
    assert moved and "rotation" not in moved, list(table["changes"])
