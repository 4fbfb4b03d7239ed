"""Tests for causalnav.search.bfs (paper Alg. 2).

The hand-checked tests use a 2 x 3 x 3 grid over (initial_robot_rotation,
robot_rotation_change, robot_pos_change); states are written (i, r, p). From (i, r, p) the
neighbours come in the order p-1, p+1, r-1, r+1 (and i-1, i+1 in tier 2).
"""

from __future__ import annotations

import json
import math
from itertools import product

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from causalnav import ConfigError
from causalnav.search.bfs import VERDICTS, SearchSpace, _trace_event, generic_bfs, search
from causalnav.search.trace import SearchResult, TraceEvent

# I: the paper's initial rotation
I, R, P = "initial_robot_rotation", "robot_rotation_change", "robot_pos_change"  # noqa: E741
GRID_VARS = (I, R, P)
GRID_CARD = (2, 3, 3)
START = (0, 1, 1)
SPEC_KEYS = {
    "sample_id",
    "target",
    "epsilon",
    "min_support",
    "status",
    "start",
    "start_probability",
    "solution",
    "solution_probability",
    "tier",
    "path",
    "expanded",
    "trace",
    "certificate",
    "mode",
    "sample_state",
    "realised_state",
    "realised_probability",
    "realised_support",
    "feasibility",
    "solution_feasibility",
    "n_infeasible",
    "n_repaired",
}


def grid(prob=None, support=None, intention=None, low=0.1, count=10) -> SearchSpace:
    """The 2x3x3 grid; every state has P = ``low`` and support ``count`` unless listed."""
    tables = {}
    for name, overrides in (("competence", prob), ("intention", intention)):
        if name == "intention" and intention is None:
            continue
        arr = np.full(GRID_CARD, low)
        for state, value in (overrides or {}).items():
            arr[state] = value
        tables[name] = arr
    sup = np.full(GRID_CARD, count)
    for state, value in (support or {}).items():
        sup[state] = value
    return SearchSpace(GRID_VARS, GRID_CARD, tables, sup)


def events(result: SearchResult) -> list[tuple]:
    """The trace as compact tuples: ('E', state) or (state, variable, delta, verdict)."""
    out = []
    for e in result.trace:
        if e.kind == "expand":
            out.append(("E", e.state))
        else:
            out.append((e.state, e.variable, e.delta, e.verdict))
    return out


def steps(result: SearchResult) -> list[tuple]:
    return [(s.variable, s.from_, s.to) for s in result.path]


# ------------------------------------------------------------------------------------------
# Hand-checked searches
# ------------------------------------------------------------------------------------------


def test_bfs_order_and_path_hand_checked():
    r = search(grid({(0, 2, 2): 0.95}), START, target="competence")
    assert r.status == "solved" and r.tier == 1
    assert events(r) == [
        ("E", (0, 1, 1)),
        ((0, 1, 0), P, -1, "below_epsilon"),
        ((0, 1, 2), P, +1, "below_epsilon"),
        ((0, 0, 1), R, -1, "below_epsilon"),
        ((0, 2, 1), R, +1, "below_epsilon"),
        ("E", (0, 1, 0)),  # p-1 is out of range: skipped
        ((0, 1, 1), P, +1, "already_seen"),
        ((0, 0, 0), R, -1, "below_epsilon"),
        ((0, 2, 0), R, +1, "below_epsilon"),
        ("E", (0, 1, 2)),
        ((0, 1, 1), P, -1, "already_seen"),
        ((0, 0, 2), R, -1, "below_epsilon"),
        ((0, 2, 2), R, +1, "accepted"),
    ]
    assert [e.frontier_size for e in r.trace if e.kind == "expand"] == [0, 3, 4]
    assert r.expanded == 3
    assert steps(r) == [(P, 1, 2), (R, 1, 2)]
    assert [s.state for s in r.path] == [(0, 1, 2), (0, 2, 2)]
    assert r.solution == {I: 0, R: 2, P: 2}
    assert r.solution_probability == pytest.approx(0.95)
    assert r.path[-1].probability == pytest.approx(0.95) and r.path[-1].support == 10
    assert r.certificate is None


def test_minimal_change_first_found_at_least_depth_wins():
    # Two goals at distance 2; BFS returns the one generated first, not the most probable.
    r = search(grid({(0, 0, 0): 0.92, (0, 2, 2): 0.99}), START, target="competence")
    assert r.solution == {I: 0, R: 0, P: 0}
    assert steps(r) == [(P, 1, 0), (R, 1, 0)]
    assert r.expanded == 2
    # A goal at distance 1 beats both.
    r = search(grid({(0, 0, 0): 0.92, (0, 2, 1): 0.91}), START, target="competence")
    assert steps(r) == [(R, 1, 2)] and r.expanded == 1


def test_low_support_state_blocks_the_path_through_it():
    r = search(grid({(0, 2, 2): 0.95}, support={(0, 1, 2): 3}), START, target="competence")
    assert ((0, 1, 2), P, +1, "support_le_m") in events(r)
    blocked = next(e for e in r.trace if e.state == (0, 1, 2))
    assert blocked.probability is None and blocked.support == 3
    assert [e.state for e in r.trace if e.kind == "expand"] == [
        (0, 1, 1),
        (0, 1, 0),
        (0, 0, 1),
        (0, 2, 1),
    ]
    assert steps(r) == [(R, 1, 2), (P, 1, 2)]  # around the blocked state
    assert all(s.support > 5 for s in r.path)


def test_support_threshold_is_strict():
    space = grid({(0, 1, 2): 0.95}, support={(0, 1, 2): 5})
    assert search(space, START, target="competence", min_support=5).status == "no_solution"
    r = search(space, START, target="competence", min_support=4)
    assert r.status == "solved" and steps(r) == [(P, 1, 2)]


def test_blocked_goal_as_low_support_state_is_never_accepted():
    # (0,1,2) is above epsilon but has support 1: rejected every time it is reached.
    r = search(
        grid({(0, 1, 2): 0.99, (0, 0, 0): 0.93}, support={(0, 1, 2): 1}), START, target="competence"
    )
    assert r.solution == {I: 0, R: 0, P: 0}
    assert not any(e.state == (0, 1, 2) and e.verdict == "accepted" for e in r.trace)


TIER2_SPACE = dict(prob={(0, 2, 2): 0.95, (1, 1, 1): 0.95}, support={(0, 1, 2): 0, (0, 2, 1): 0})


def test_tier_two_only_when_tier_one_fails():
    r = search(grid(**TIER2_SPACE), START, target="competence")
    assert r.status == "solved" and r.tier == 2
    tier1 = [e.state for e in r.trace if e.kind == "expand" and e.tier == 1]
    assert tier1 == [(0, 1, 1), (0, 1, 0), (0, 0, 1), (0, 0, 0), (0, 2, 0), (0, 0, 2)]
    tier2 = [ev for ev, e in zip(events(r), r.trace) if e.tier == 2]
    assert tier2 == [
        ("E", (0, 1, 1)),
        ((0, 1, 0), P, -1, "below_epsilon"),
        ((0, 1, 2), P, +1, "support_le_m"),
        ((0, 0, 1), R, -1, "below_epsilon"),
        ((0, 2, 1), R, +1, "support_le_m"),
        ((1, 1, 1), I, +1, "accepted"),  # i-1 out of range
    ]
    assert r.expanded == 7
    assert steps(r) == [(I, 0, 1)]
    assert all(e.variable != I for e in r.trace if e.tier == 1)


def test_tier_one_solution_is_kept_even_if_tier_two_is_closer():
    # (1,1,1) is one change away but only in tier 2; tier 1 finds (0,2,2) in two.
    r = search(grid({(0, 2, 2): 0.95, (1, 1, 1): 0.99}), START, target="competence")
    assert r.tier == 1 and steps(r) == [(P, 1, 2), (R, 1, 2)]
    assert {e.tier for e in r.trace} == {1}


def test_last_resort_and_immutable_are_configurable():
    space = grid(**TIER2_SPACE)
    r = search(space, START, target="competence", last_resort=())
    assert r.tier == 1 and steps(r) == [(I, 0, 1)]
    r = search(space, START, target="competence", immutable=(I,))
    assert r.status == "no_solution"
    assert [t.tier for t in r.certificate.tiers] == [1]
    r = search(space, START, target="competence", immutable=(P,), last_resort=())
    assert all(e.variable != P for e in r.trace if e.kind == "neighbour")
    # Names the space does not have are ignored: they cannot change anyway.
    assert search(space, START, target="competence", immutable=("human_pos_change",)).tier == 2


def test_already_high_and_strict_epsilon():
    r = search(grid({START: 0.95}), START, target="competence")
    assert r.status == "already_high"
    assert r.trace == () and r.path == () and r.expanded == 0 and r.solution is None
    assert r.start_probability == pytest.approx(0.95)
    # P == epsilon is not above it.
    assert search(grid({START: 0.9}), START, target="competence").status != "already_high"


def test_no_solution_certificate_epsilon_binds():
    space = grid({(0, 0, 0): 0.8, (1, 2, 2): 0.7, (0, 2, 2): 0.5})
    r = search(space, START, target="competence")
    assert r.status == "no_solution" and r.solution is None and r.tier is None
    c = r.certificate
    assert c.binding == "epsilon"
    assert [(t.tier, t.mutable, t.expanded, t.reachable, t.low_support) for t in c.tiers] == [
        (1, (P, R), 9, 8, 0),
        (2, (P, R, I), 18, 17, 0),
    ]
    assert r.expanded == 27
    assert (c.n_states, c.n_above_epsilon, c.n_above_epsilon_supported) == (18, 0, 0)
    assert [(k.state, k.probability, k.verdict) for k in c.best_candidates] == [
        ((0, 0, 0), 0.8, "below_epsilon"),
        ((1, 2, 2), 0.7, "below_epsilon"),
        ((0, 2, 2), 0.5, "below_epsilon"),
        ((0, 0, 1), 0.1, "below_epsilon"),
        ((0, 0, 2), 0.1, "below_epsilon"),
    ]


def test_no_solution_certificate_min_support_binds_low_support():
    r = search(grid({(1, 2, 2): 0.95}, support={(1, 2, 2): 2}), START, target="competence")
    c = r.certificate
    assert c.binding == "min_support"
    assert (c.n_above_epsilon, c.n_above_epsilon_supported) == (1, 0)
    assert [(t.reachable, t.low_support) for t in c.tiers] == [(8, 0), (16, 1)]
    best = c.best_candidates[0]
    assert (best.state, best.probability, best.support, best.verdict) == (
        (1, 2, 2),
        0.95,
        2,
        "support_le_m",
    )


def test_no_solution_certificate_min_support_binds_unreachable():
    # (1,2,2) is above epsilon and supported, but walled off by support-0 states.
    walls = {(1, 1, 2): 0, (1, 2, 1): 0, (0, 2, 2): 0}
    r = search(grid({(1, 2, 2): 0.95}, support=walls), START, target="competence")
    c = r.certificate
    assert c.binding == "min_support"
    assert (c.n_above_epsilon, c.n_above_epsilon_supported) == (1, 1)
    assert (1, 2, 2) not in [k.state for k in c.best_candidates]
    assert c.tiers[-1].reachable == 18 - 1 - 3 - 1 and c.tiers[-1].low_support == 3


def test_certificate_space_respects_immutable():
    r = search(grid({(1, 2, 2): 0.95}), START, target="competence", immutable=(I,))
    c = r.certificate
    assert c.n_states == 9 and c.n_above_epsilon == 0 and c.binding == "epsilon"


def test_both_targets_need_every_target_above_epsilon():
    space = grid({(0, 1, 2): 0.95, (0, 2, 1): 0.95}, intention={(0, 1, 2): 0.5, (0, 2, 1): 0.93})
    r = search(space, START, target="both")
    assert r.targets == ("competence", "intention")
    assert ((0, 1, 2), P, +1, "below_epsilon") in events(r)
    assert steps(r) == [(R, 1, 2)]
    assert r.solution_probabilities == {"competence": 0.95, "intention": 0.93}
    assert r.solution_probability == pytest.approx(0.93)
    assert r.path[0].probabilities == {"competence": 0.95, "intention": 0.93}
    queued = next(e for e in r.trace if e.state == (0, 1, 2))
    assert queued.probability == pytest.approx(0.5)  # the min over targets
    d = r.to_dict()
    assert d["solution_probability"] == {"competence": 0.95, "intention": 0.93, "min": 0.93}
    assert d["start_probability"] == {"competence": 0.1, "intention": 0.1, "min": 0.1}
    assert d["path"][0]["probability"]["min"] == 0.93
    # Competence alone accepts the first neighbour above epsilon.
    assert steps(search(space, START, target="competence")) == [(P, 1, 2)]
    # Already high needs both too.
    high_c = grid({START: 0.95}, intention={START: 0.5})
    assert search(high_c, START, target="competence").status == "already_high"
    assert search(high_c, START, target="both").status != "already_high"


# ------------------------------------------------------------------------------------------
# SearchSpace.from_model with a fake model
# ------------------------------------------------------------------------------------------


class FakeModel:
    """Duck-typed model: competence <- (a, b), intention <- (c, b)."""

    def __init__(self):
        self.cardinality_ = {"a": 2, "b": 3, "c": 2}
        self.comp = np.arange(6, dtype=float).reshape(2, 3) / 10  # [a, b]
        self.intent = np.arange(6, dtype=float).reshape(2, 3) / 20  # [c, b]
        self.support_calls = []

    def parents(self, target):
        return {"competence": ("a", "b"), "intention": ("c", "b")}[target]

    def probability_table(self, target):
        return {"competence": self.comp, "intention": self.intent}[target]

    def support_table(self, variables):
        self.support_calls.append(tuple(variables))
        shape = tuple(self.cardinality_[v] for v in variables)
        return np.arange(int(np.prod(shape))).reshape(shape)


def test_from_model_single_target():
    model = FakeModel()
    space = SearchSpace.from_model(model, "competence")
    assert space.variables == ("a", "b") and space.cardinality == (2, 3)
    assert space.targets == ("competence",)
    np.testing.assert_array_equal(space.probability["competence"], model.comp)
    assert model.support_calls == [("a", "b")]
    assert space.support.dtype.kind == "i"


def test_from_model_both_broadcasts_onto_union():
    model = FakeModel()
    space = SearchSpace.from_model(model, "both")
    assert space.variables == ("a", "b", "c") and space.cardinality == (2, 3, 2)
    assert model.support_calls == [("a", "b", "c")]
    for a, b, c in product(range(2), range(3), range(2)):
        assert space.probability["competence"][a, b, c] == model.comp[a, b]
        assert space.probability["intention"][a, b, c] == model.intent[c, b]
    r = search(space, (0, 0, 0), target="both", epsilon=0.2, min_support=0)
    assert r.status == "solved"
    assert r.solution_probability == min(r.solution_probabilities.values()) > 0.2
    with pytest.raises(ConfigError, match="target='nope'"):
        SearchSpace.from_model(model, "nope")


# ------------------------------------------------------------------------------------------
# Validation
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("epsilon", [0, 1, 1.5, -0.1, math.nan, True, "0.9", None])
def test_bad_epsilon(epsilon):
    with pytest.raises(ConfigError, match="epsilon=.*expected a number strictly between"):
        search(grid(), START, target="competence", epsilon=epsilon)


@pytest.mark.parametrize("m", [-1, 2.5, True, "5", None])
def test_bad_min_support(m):
    with pytest.raises(ConfigError, match="min_support=.*expected an int >= 0"):
        search(grid(), START, target="competence", min_support=m)


@pytest.mark.parametrize(
    "start, match",
    [
        ({I: 0, R: 1}, "missing \\['robot_pos_change'\\]"),
        ({I: 0, R: 1, P: 1, "x": 0}, "unexpected \\['x'\\]"),
        ((0, 1), "sequence of 3 interval indices"),
        ((0, 3, 1), "robot_rotation_change=3 \\(expected an int in 0..2\\)"),
        ((0, 1, -1), "robot_pos_change=-1"),
        ((0, 1.0, 1), "robot_rotation_change=1.0"),
        (5, "expected a mapping or a sequence"),
    ],
)
def test_bad_start(start, match):
    with pytest.raises(ConfigError, match=match):
        search(grid(), start, target="competence")


def test_bad_target_and_names():
    with pytest.raises(ConfigError, match="target='both'.*\\['competence'\\]"):
        search(grid(), START, target="both")
    with pytest.raises(ConfigError, match="target='intention'"):
        search(grid(), START, target="intention")
    with pytest.raises(ConfigError, match="immutable="):
        search(grid(), START, target="competence", immutable=(1,))
    with pytest.raises(ValueError):  # ConfigError is also a ValueError
        search(grid(), START, target="competence", epsilon=2)


def test_start_forms_are_equivalent_and_numpy_ints_accepted():
    space = grid({(0, 2, 2): 0.95})
    a = search(space, START, target="competence")
    b = search(space, {P: np.int64(1), I: 0, R: np.int32(1)}, target="competence")
    c = search(space, np.array(START), target="competence")
    assert a == b == c
    assert all(type(v) is int for v in b.start.values())


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(cardinality=(2, 3)), "cardinality="),
        (dict(probability={"competence": np.zeros((3, 3, 3))}), "shape \\(3, 3, 3\\)"),
        (dict(probability={"competence": np.full(GRID_CARD, 1.5)}), "outside \\[0, 1\\]"),
        (dict(probability={}), "non-empty mapping"),
        (dict(support=np.full(GRID_CARD, -1)), "negative or non-integer"),
        (dict(support=np.zeros((2, 3))), "support has shape"),
        (dict(variables=(I, I, P)), "duplicates"),
    ],
)
def test_bad_search_space(kwargs, match):
    args = dict(
        variables=GRID_VARS,
        cardinality=GRID_CARD,
        probability={"competence": np.zeros(GRID_CARD)},
        support=np.zeros(GRID_CARD),
    )
    args.update(kwargs)
    with pytest.raises(ConfigError, match=match):
        SearchSpace(**args)


def test_search_space_copies_and_freezes_its_tables():
    table = np.zeros(GRID_CARD)
    space = SearchSpace(GRID_VARS, GRID_CARD, {"competence": table}, np.zeros(GRID_CARD))
    table[0, 0, 0] = 1.0
    assert space.probability["competence"][0, 0, 0] == 0.0
    with pytest.raises(ValueError):
        space.probability["competence"][0, 0, 0] = 1.0


# ------------------------------------------------------------------------------------------
# Output: JSON, replay, generic BFS
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", ["solved", "already_high", "no_solution"])
def test_to_dict_has_spec_keys_and_is_json_safe(case):
    space = {
        "solved": grid({(0, 2, 2): 0.95}),
        "already_high": grid({START: 0.95}),
        "no_solution": grid({(1, 2, 2): 0.95}, support={(1, 2, 2): 2}),
    }[case]
    r = search(space, START, target="competence")
    d = r.to_dict(sample_id="s-1")
    assert set(d) == SPEC_KEYS and d["status"] == case and d["sample_id"] == "s-1"
    assert search(space, START, target="competence").to_dict()["sample_id"] is None
    text = json.dumps(d, allow_nan=False)
    assert json.loads(text) == d
    assert d["start"] == {I: 0, R: 1, P: 1}
    for p in d["path"]:
        assert set(p) == {"variable", "from", "to", "probability", "support"}
    for e in d["trace"]:
        assert e["kind"] in ("expand", "neighbour")
        if e["kind"] == "neighbour":
            assert e["verdict"] in VERDICTS and set(e["parent"]) == set(GRID_VARS)
    assert (d["certificate"] is None) == (case != "no_solution")
    if case == "no_solution":
        assert d["certificate"]["binding"] == "min_support"
        assert d["certificate"]["best_candidates"][0]["state"] == {I: 1, R: 2, P: 2}
    if case == "solved":
        assert d["path"][0] == {
            "variable": P,
            "from": 1,
            "to": 2,
            "probability": 0.1,
            "support": 10,
        }
        assert d["solution"] == {I: 0, R: 2, P: 2} and d["tier"] == 1


def test_trace_replay_hand_checked():
    r = search(grid(**TIER2_SPACE), START, target="competence")
    s0 = r.states_at(0)
    assert s0.current is None and s0.frontier == (START,) and s0.visited == () and s0.tier is None
    s5 = r.states_at(5)  # start expanded, 4 neighbours seen
    assert s5.current == START and s5.visited == (START,)
    assert s5.frontier == ((0, 1, 0), (0, 0, 1)) and s5.low_support == {(0, 1, 2), (0, 2, 1)}
    first_tier2 = next(k for k, e in enumerate(r.trace) if e.tier == 2)
    end1 = r.states_at(first_tier2)
    assert end1.frontier == () and len(end1.visited) == 6 and end1.tier == 1
    after = r.states_at(first_tier2 + 1)
    assert after.tier == 2 and after.visited == (START,) and after.frontier == ()
    final = r.states_at(len(r.trace))
    assert final.solution == (1, 1, 1) == r.solution_state
    assert final.event is r.trace[-1]
    with pytest.raises(ConfigError, match="step="):
        r.states_at(len(r.trace) + 1)


def test_fast_trace_event_equals_constructor():
    values = ("neighbour", 1, (0, 1), (0, 0), "x", 1, 0.5, 3, "below_epsilon", None)
    fast, slow = _trace_event(*values), TraceEvent(*values)
    assert fast == slow and repr(fast) == repr(slow)
    with pytest.raises(AttributeError):
        fast.tier = 2


def test_generic_bfs_on_a_plain_graph():
    graph = {"a": ["b", "c"], "b": ["a", "d"], "c": ["d", "x"], "d": ["e"], "e": []}

    def nbrs(n):
        return ((f"{n}->{m}", m) for m in graph.get(n, []))

    evs = list(generic_bfs("a", nbrs, admit=lambda n: n != "x", is_goal=lambda n: n == "e"))
    assert evs == [
        ("expand", "a", 0),
        ("neighbour", "a", "b", "a->b", "queued"),
        ("neighbour", "a", "c", "a->c", "queued"),
        ("expand", "b", 1),
        ("neighbour", "b", "a", "b->a", "seen"),
        ("neighbour", "b", "d", "b->d", "queued"),
        ("expand", "c", 1),
        ("neighbour", "c", "d", "c->d", "seen"),
        ("neighbour", "c", "x", "c->x", "rejected"),
        ("expand", "d", 0),
        ("neighbour", "d", "e", "d->e", "goal"),
    ]
    assert [e[1] for e in generic_bfs("a", nbrs) if e[0] == "expand"] == list("abcdxe")


# ------------------------------------------------------------------------------------------
# Properties on random tables
# ------------------------------------------------------------------------------------------

NAMES = (I, "total_robot_rotation", R, P, "other_variable")
PROBS = (0.0, 0.3, 0.6, 0.85, 0.9, 0.92, 0.97)


@st.composite
def problems(draw):
    n = draw(st.integers(1, 4))
    names = tuple(draw(st.permutations(NAMES))[:n])
    card = tuple(draw(st.integers(1, 4)) for _ in names)
    size = int(np.prod(card))
    tables = {
        t: np.array(draw(st.lists(st.sampled_from(PROBS), min_size=size, max_size=size))).reshape(
            card
        )
        for t in ("competence", "intention")
    }
    sup = np.array(draw(st.lists(st.integers(0, 12), min_size=size, max_size=size)))
    space = SearchSpace(names, card, tables, sup.reshape(card))
    start = tuple(draw(st.integers(0, c - 1)) for c in card)
    target = draw(st.sampled_from(["competence", "both"]))
    return space, start, target


def criterion(space, target):
    tables = [
        space.probability[t]
        for t in (("competence", "intention") if target == "both" else (target,))
    ]
    return np.min(tables, axis=0)


def brute_distance(space, start, target, epsilon, m, mutable):
    """Shortest number of changes to a supported state above epsilon, by relaxation.

    Nodes are the start and the states with support > m that agree with the start outside
    ``mutable``; edges change one mutable variable by one interval. Returns inf if none.
    """
    crit = criterion(space, target)
    fixed = [k for k, v in enumerate(space.variables) if v not in mutable]
    nodes = [
        s
        for s in product(*(range(c) for c in space.cardinality))
        if all(s[k] == start[k] for k in fixed) and (s == start or space.support[s] > m)
    ]
    dist = {s: math.inf for s in nodes}
    dist[start] = 0
    changed = True
    while changed:  # Bellman-Ford on unit weights: independent of the BFS under test
        changed = False
        for s in nodes:
            for t in nodes:
                if sum(abs(a - b) for a, b in zip(s, t)) == 1 and dist[t] + 1 < dist[s]:
                    dist[s] = dist[t] + 1
                    changed = True
    goals = [dist[s] for s in nodes if s != start and crit[s] > epsilon]
    return min(goals, default=math.inf)


def check_path(space, start, target, epsilon, m, r):
    names = space.variables
    state = list(start)
    for step in r.path:
        k = names.index(step.variable)
        assert state[k] == step.from_ and abs(step.to - step.from_) == 1
        state[k] = step.to
        assert tuple(state) == step.state
        assert step.support == space.support[step.state] > m
        assert step.probability == criterion(space, target)[step.state]
        if r.tier == 1:
            assert step.variable not in r.last_resort
    assert tuple(state) == r.solution_state
    assert r.solution_probability > epsilon
    assert space.support[r.solution_state] > m


@settings(max_examples=150, deadline=None)
@given(problems(), st.sampled_from([0.5, 0.88, 0.9, 0.95]), st.integers(0, 6))
def test_property_path_is_shortest_supported_path(problem, epsilon, m):
    space, start, target = problem
    r = search(space, start, target=target, epsilon=epsilon, min_support=m)
    json.dumps(r.to_dict(), allow_nan=False)
    if criterion(space, target)[start] > epsilon:
        assert r.status == "already_high"
        return
    tier1 = [v for v in space.variables if v != I]
    d1 = brute_distance(space, start, target, epsilon, m, tier1)
    d2 = brute_distance(space, start, target, epsilon, m, space.variables)
    if d1 < math.inf:
        assert (r.status, r.tier, len(r.path)) == ("solved", 1, d1)
    elif I in space.variables and d2 < math.inf:
        assert (r.status, r.tier, len(r.path)) == ("solved", 2, d2)
    else:
        assert r.status == "no_solution"
        assert len(r.certificate.tiers) == (2 if I in space.variables else 1)
    if r.status == "solved":
        check_path(space, start, target, epsilon, m, r)


@settings(max_examples=150, deadline=None)
@given(problems(), st.integers(0, 6))
def test_property_trace_is_consistent(problem, m):
    space, start, target = problem
    r = search(space, start, target=target, min_support=m)
    names = space.variables
    n_expand = 0
    for k, e in enumerate(r.trace):
        if e.kind == "expand":
            n_expand += 1
            if k and r.trace[k - 1].tier == e.tier:
                assert r.states_at(k).frontier[0] == e.state  # expanded = head of the queue
            else:
                assert e.state == r.start_state  # each tier starts afresh
            assert len(r.states_at(k + 1).frontier) == e.frontier_size
            continue
        j = names.index(e.variable)
        assert e.delta in (-1, 1) and e.state[j] - e.parent[j] == e.delta
        assert sum(a != b for a, b in zip(e.state, e.parent)) == 1
        assert (e.probability is None) == (e.verdict in ("already_seen", "support_le_m"))
        assert (e.verdict == "support_le_m") == (
            space.support[e.state] <= m and e.verdict != "already_seen"
        )
    assert n_expand == r.expanded
    accepted = [e for e in r.trace if e.kind == "neighbour" and e.verdict == "accepted"]
    assert len(accepted) == (r.status == "solved")
    if accepted:
        assert r.trace[-1] is accepted[0]


@settings(max_examples=150, deadline=None)
@given(
    problems(),
    st.sampled_from([0.5, 0.7, 0.85, 0.88]),
    st.sampled_from([0.89, 0.9, 0.91, 0.95]),
    st.integers(0, 6),
)
def test_property_lowering_epsilon_never_lengthens_the_path(problem, eps_lo, eps_hi, m):
    # Below the accepting event the BFS does not depend on epsilon, so the lower-epsilon run
    # stops at or before the higher one's solution: it is solved in the same or an earlier
    # tier, and within the same tier its path is no longer.
    space, start, target = problem
    lo = search(space, start, target=target, epsilon=eps_lo, min_support=m)
    hi = search(space, start, target=target, epsilon=eps_hi, min_support=m)
    if hi.status == "already_high":
        assert lo.status == "already_high"
    if hi.status == "solved":
        assert lo.status == "already_high" or lo.tier <= hi.tier
        if lo.tier == hi.tier:
            assert len(lo.path) <= len(hi.path)
    if lo.status == "no_solution":
        assert hi.status == "no_solution"


@settings(max_examples=150, deadline=None)
@given(problems(), st.integers(0, 5), st.integers(1, 5))
def test_property_raising_min_support_never_shortens_the_path(problem, m_lo, gap):
    # Supported states at the higher m are a subset of those at the lower m, so the shortest
    # supported path can only get longer (or vanish), tier by tier.
    space, start, target = problem
    lo = search(space, start, target=target, min_support=m_lo)
    hi = search(space, start, target=target, min_support=m_lo + gap)
    assert (lo.status == "already_high") == (hi.status == "already_high")
    if hi.status == "solved":
        assert lo.status == "solved" and lo.tier <= hi.tier
        if lo.tier == hi.tier:
            assert len(lo.path) <= len(hi.path)
    if lo.status == "no_solution":
        assert hi.status == "no_solution"
