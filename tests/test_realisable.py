"""Tests for causalnav.search.realisable: the realisable counterfactual search
(docs/counterfactuals.md).

The search's core on a hand-made 3 x 3 behaviour grid (expected verdicts worked out by hand),
its invariants on random tables (hypothesis), and on the default bundle: the share of
held-out low samples it improves, the round trip (what is shown is what was judged, 100 %),
and paper mode's results unchanged from before the realisable mode existed.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from cf_support import ROOT, default_assets
from hypothesis import given, settings
from hypothesis import strategies as st

from causalnav import ConfigError
from causalnav.cli import main
from causalnav.geometry import wrap_angle
from causalnav.model.features import features_from_arrays, features_of_trajectories
from causalnav.search.bfs import SearchSpace
from causalnav.search.explain import compare_modes, explain_sample
from causalnav.search.realisable import BehaviourSpace, search_realisable
from causalnav.search.synthesis import behaviour_space, synthesize
from causalnav.search.trajectory import frames_features

POS, ROT = "robot_pos_change", "robot_rotation_change"
DATA = Path(__file__).resolve().parent / "data"
BUNDLE = str(ROOT / "assets" / "robot_following_sim")
MODEL = str(ROOT / "assets" / "robot_following_sim.model.json")

P = np.array([[0.2, 0.3, 0.1], [0.1, 0.2, 0.4], [0.5, 0.6, 0.95]])


def grid_case(support_22: int = 10):
    """States = (position, rotation); behaviour (0, 1) realises state (2, 2), the others
    realise themselves."""
    support = np.full((3, 3), 10)
    support[2, 2] = support_22
    space = SearchSpace((POS, ROT), (3, 3), {"competence": P}, support)
    pos, rot = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    pos, rot = pos.copy(), rot.copy()
    pos[0, 1], rot[0, 1] = 2, 2
    return space, BehaviourSpace("s", (POS, ROT), (3, 3), (1, 1), {POS: pos, ROT: rot})


def test_accepts_the_first_behaviour_by_the_state_it_realises():
    space, b = grid_case()
    r = search_realisable(space, b, (1, 1), target="competence")
    assert r.mode == "realisable" and r.status == "solved"
    # the first neighbour (position -1) is the behaviour (0, 1), whose trajectory lands in
    # state (2, 2): P = 0.95 > 0.9, support 10 > 5; its own cell has P = 0.3
    assert r.solution == {POS: 0, ROT: 1}
    assert r.realised_state == {POS: 2, ROT: 2}
    assert (r.realised_probability, r.realised_support) == (0.95, 10)
    assert [(s.variable, s.from_, s.to, s.realised) for s in r.path] == [(POS, 1, 0, (2, 2))]
    kinds = [(e.kind, e.state, e.verdict) for e in r.trace]
    assert kinds == [("expand", (1, 1), None), ("neighbour", (0, 1), "accepted")]
    assert r.trace[0].realised == (1, 1) and r.trace[0].probability == 0.2


def test_low_support_behaviours_are_expanded_not_accepted():
    space, b = grid_case(support_22=3)
    r = search_realisable(space, b, (1, 1), target="competence", min_support=5)
    assert r.status == "no_solution"
    verdicts = {
        e.state: e.verdict for e in r.trace if e.kind == "neighbour" and e.verdict != "already_seen"
    }
    assert verdicts[(0, 1)] == "support_le_m" and verdicts[(2, 2)] == "support_le_m"
    assert verdicts[(2, 1)] == "below_epsilon"
    expanded = [e.state for e in r.trace if e.kind == "expand"]
    assert (0, 1) in expanded  # expanded although its state has support 3
    assert sorted(expanded) == sorted(np.ndindex(3, 3))  # every behaviour
    # BFS order: distance 0, then 1, then 2 (L1 on the cluster indices)
    dist = [abs(s[0] - 1) + abs(s[1] - 1) for s in expanded]
    assert dist == sorted(dist)
    c = r.certificate
    assert c.binding == "min_support" and c.n_states == 9 and c.n_above_epsilon == 2
    # replay: a low-support behaviour joins the frontier (it is expanded later)
    i = next(k for k, e in enumerate(r.trace) if e.state == (0, 1) and e.kind == "neighbour")
    assert (0, 1) in r.states_at(i + 1).frontier


def test_epsilon_binds_when_no_realised_state_is_high_enough():
    space, b = grid_case()
    r = search_realisable(space, b, (1, 1), target="competence", epsilon=0.99)
    assert r.status == "no_solution" and r.certificate.binding == "epsilon"
    assert r.certificate.n_above_epsilon == 0
    assert r.certificate.best_candidates[0].state == (0, 1)  # P 0.95, the best that failed


def test_already_high_is_judged_by_the_sample_state():
    space, b = grid_case()
    r = search_realisable(space, b, (2, 2), target="competence")
    assert r.status == "already_high" and r.start_probability == 0.95


def test_immutable_behaviour_variable_is_never_changed():
    space, b = grid_case()
    r = search_realisable(space, b, (1, 1), target="competence", immutable=(POS,))
    assert all(e.variable != POS for e in r.trace if e.kind == "neighbour")
    assert r.status == "no_solution" and r.certificate.n_states == 3


def test_json_has_the_realised_keys():
    space, b = grid_case()
    d = search_realisable(space, b, (1, 1), target="competence").to_dict(sample_id="s")
    assert d["mode"] == "realisable" and d["realised_state"] == {POS: 2, ROT: 2}
    assert d["realised_probability"] == 0.95 and d["realised_support"] == 10
    assert d["sample_state"] == {POS: 1, ROT: 1}
    assert d["trace"][1]["realised"] == {POS: 2, ROT: 2}
    assert json.loads(json.dumps(d, allow_nan=False)) == d


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), eps=st.floats(0.5, 0.95), m=st.integers(0, 8))
def test_invariants_on_random_tables(seed, eps, m):
    """Every path step changes one behaviour variable by one interval; the solution's
    realised state passes both thresholds; a no-solution certificate is right."""
    rng = np.random.default_rng(seed)
    kp, kr = int(rng.integers(2, 6)), int(rng.integers(2, 6))
    space = SearchSpace(
        (POS, ROT, "t"),
        (kp, kr, 3),
        {"competence": rng.random((kp, kr, 3))},
        rng.integers(0, 12, (kp, kr, 3)),
    )
    codes = {
        POS: rng.integers(0, kp, (kp, kr)),
        ROT: rng.integers(0, kr, (kp, kr)),
        "t": rng.integers(0, 3, (kp, kr)),
    }
    start = (int(rng.integers(kp)), int(rng.integers(kr)))
    b = BehaviourSpace("s", (POS, ROT), (kp, kr), start, codes)
    r = search_realisable(space, b, start + (1,), target="competence", epsilon=eps, min_support=m)
    prev = start
    for s in r.path:
        diff = [abs(a - c) for a, c in zip(prev, s.state)]
        assert sorted(diff) == [0, 1]
        prev = s.state
    real = b.realised(space.variables)
    p, sup = space.probability["competence"], space.support
    ok = [
        bb
        for bb in np.ndindex(kp, kr)
        if bb != start and p[tuple(real[bb])] > eps and sup[tuple(real[bb])] > m
    ]
    if r.status == "solved":
        assert r.realised_probability > eps and r.realised_support > m
        assert tuple(r.solution.values()) in ok
        # minimal: no qualifying behaviour is nearer (L1) than the solution
        d = lambda bb: abs(bb[0] - start[0]) + abs(bb[1] - start[1])  # noqa: E731
        assert d(tuple(r.solution.values())) == min(d(bb) for bb in ok)
    elif r.status == "no_solution":
        assert not ok


def test_batched_features_equal_the_single_trajectory_ones():
    rng = np.random.default_rng(3)
    t = np.arange(41) / 5.0
    poses = rng.normal(size=(6, 41, 7)).cumsum(axis=1)
    poses[..., 2] = wrap_angle(3.0 * poses[..., 2])  # headings that jump across ±pi
    assert np.any(np.abs(np.diff(poses[..., 2], axis=1)) > np.pi)
    batch = features_of_trajectories(t, poses)
    for i in range(6):
        one = features_from_arrays(t, *poses[i].T)
        for k, v in one.series.items():
            assert np.array_equal(v[0], batch.series[k][i]), k
        for k, v in one.scalars.items():
            assert v[0] == batch.scalars[k][i], k


def test_bad_mode_is_refused():
    bundle, model = default_assets()
    with pytest.raises(ConfigError, match="realisable, paper"):
        explain_sample(model, bundle, model.test_ids_[0], mode="both")


def test_cli_bad_mode_exits_2_with_the_choices(capsys):
    code = main(["explain", MODEL, BUNDLE, "--sample", "P10_S43", "--mode", "fast"])
    err = capsys.readouterr().err
    assert code == 2 and "realisable" in err and "paper" in err and "Traceback" not in err


def test_cli_json_carries_the_mode_and_the_realised_state(capsys):
    code = main(["explain", MODEL, BUNDLE, "--sample", "P10_S43", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert code == 0 and d["mode"] == "realisable" and d["status"] == "solved"
    assert d["realised_probability"] > 0.9 and d["realised_support"] > 5
    assert set(d["realised_state"]) == set(d["sample_state"])


# --- the default bundle ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def low_held_out():
    bundle, model = default_assets()
    pred = model.predict(bundle).set_index("sample_id")
    ids = [s for s in model.test_ids_ if pred.loc[s, "competence_pred"] == 0]
    return bundle, model, ids, [explain_sample(model, bundle, s) for s in ids]


def test_default_bundle_most_low_samples_get_a_realisable_counterfactual(low_held_out):
    _, _, ids, exps = low_held_out
    solved = [e for e in exps if e.status == "solved"]
    print(
        f"\nrealisable counterfactuals: {len(solved)} of {len(ids)} held-out samples "
        "predicted low (eps 0.9, m 5)"
    )
    assert len(ids) == 71 and len(solved) >= 50
    for e in solved:
        r = e.result
        assert r.realised_probability > 0.9 and r.realised_support > 5


def test_round_trip_every_shown_trajectory_lands_in_the_reported_state(low_held_out):
    """Realisable mode: 100 %, no exceptions list."""
    bundle, model, _, exps = low_held_out
    solved = [e for e in exps if e.status == "solved"]
    assert solved
    for e in solved:
        r = e.result
        cf = synthesize(model, bundle, e.sample_id, e)
        # recomputed from the frames the figures draw, through the data code path
        feats = frames_features(
            cf.frames, window_s=bundle.meta.window_s, n_steps=int(model.n_steps)
        )
        codes = model.encode(feats).iloc[0]
        assert {v: int(codes[v]) for v in r.state_variables} == r.realised_state, e.sample_id
        assert dict(cf.realised_state) == r.realised_state
        assert cf.realised_probability == r.realised_probability
        assert cf.realised_support == r.realised_support


def test_behaviour_space_codes_are_those_of_each_synthesized_trajectory(low_held_out):
    bundle, model, ids, _ = low_held_out
    for sid in ids[:3]:
        b = behaviour_space(model, bundle, sid)
        for pos, rot in [(0, 0), (3, 7), (b.cardinality[0] - 1, b.cardinality[1] - 1)]:
            cf = synthesize(model, bundle, sid, {POS: pos, ROT: rot})
            assert {v: int(b.codes[v][pos, rot]) for v in b.codes} == dict(cf.codes)


def test_compare_modes_says_which_trajectory_is_valid(low_held_out):
    _, _, _, exps = low_held_out
    e = next(e for e in exps if e.status == "solved" and e.by_mode["paper"].status == "solved")
    table = compare_modes(e)
    assert list(table["mode"]) == ["realisable", "paper"]
    real = table.iloc[0]
    assert real["valid"] and real["p_realised"] == e.result.realised_probability
    paper = e.by_mode["paper"]
    assert table.iloc[1]["p_searched"] == paper.solution_probability
    assert table.iloc[1]["p_realised"] == paper.realised_probability


def test_paper_mode_is_unchanged_on_the_default_bundle():
    """Alg. 2's results for every held-out sample and target equal those recorded before
    the realisable mode existed (tests/data/paper_mode_default_digests.json)."""
    bundle, model = default_assets()
    recorded = json.loads((DATA / "paper_mode_default_digests.json").read_text())
    fields = recorded["fields"]
    changed = []
    for key, digest in recorded["digests"].items():
        target, sid = key.split("/")
        d = explain_sample(model, bundle, sid, target=target, mode="paper").to_dict()
        keep = {k: d[k] for k in fields if k in d}
        keep["n_trace"], keep["trace_tail"] = len(d["trace"]), d["trace"][-3:]
        if keep["certificate"] is not None:  # keys added with the realisable mode
            assert keep["certificate"].pop("needs_better_start") is False
            assert keep["certificate"].pop("paper_solution") is None
            # keys added with the feasibility checks (never set in paper mode)
            assert keep["certificate"].pop("n_infeasible") == 0
            assert keep["certificate"].pop("infeasible_checks") == {}
        got = hashlib.sha256(json.dumps(keep, sort_keys=True).encode()).hexdigest()[:16]
        if got != digest:
            changed.append(key)
    assert len(recorded["digests"]) == 360 and not changed, changed[:5]


def test_a_paper_solution_that_needs_another_start_is_named(low_held_out):
    _, _, _, exps = low_held_out
    for e in exps:
        c = e.result.certificate
        if c is not None and c.needs_better_start:
            assert e.by_mode["paper"].tier == 2
            assert "better-aligned start" in e.text
            return
    pytest.skip("no held-out low sample whose only paper solution changes the start")


def test_a_frozen_derived_variable_must_come_out_unchanged():
    """Freezing a parent the robot does not set (here the second axis, as if it were the
    total rotation) rejects behaviours whose trajectory changes it."""
    space, b = grid_case()
    r = search_realisable(space, b, (1, 1), target="competence", immutable=(ROT,))
    # ROT is a behaviour variable here, so it is simply never moved
    assert all(s.state[1] == 1 for s in r.path)
    tot = "total_robot_rotation"
    space3 = SearchSpace(
        (POS, ROT, tot),
        (3, 3, 2),
        {"competence": np.stack([P, P], axis=-1)},
        np.full((3, 3, 2), 10),
    )
    codes = dict(b.codes)
    codes[tot] = np.zeros((3, 3), int)
    codes[tot][0, 1] = 1  # the behaviour that reaches P 0.95 also changes the total rotation
    b3 = BehaviourSpace("s", (POS, ROT), (3, 3), (1, 1), codes)
    free = search_realisable(space3, b3, (1, 1, 0), target="competence")
    held = search_realisable(space3, b3, (1, 1, 0), target="competence", immutable=(tot,))
    assert free.solution == {POS: 0, ROT: 1}
    assert held.status == "solved" and held.realised_state[tot] == 0
    assert held.solution != free.solution
