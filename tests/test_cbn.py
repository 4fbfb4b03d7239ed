"""Tests of causalnav.model.cbn: structure, CBN estimator (fast path == pgmpy), CausalModel,
artifact, exports and the train / predict / export CLI verbs."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import PAPER_EDGES
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import fit_pgmpy, predict_proba_pgmpy

from causalnav.data.format import Bundle, BundleMeta
from causalnav.exceptions import ConfigError, ModelError, NotFittedError
from causalnav.model.artifact import FORMAT_VERSION, _sha256
from causalnav.model.causal_model import PREDICTION_COLUMNS, CausalModel, load_model
from causalnav.model.cbn import CBN
from causalnav.model.structure import DEFAULT_STRUCTURE, DEFAULT_STRUCTURE_TEXT, Structure

REALISTIC_CARD = {
    "initial_robot_rotation": 4,
    "total_robot_rotation": 4,
    "robot_rotation_change": 11,
    "robot_pos_change": 10,
    "human_pos_change": 5,
    "competence": 2,
    "intention": 2,
}
SMALL_BINS = {
    "robot_rotation_change": 3,
    "robot_pos_change": 3,
    "human_pos_change": 2,
    "total_robot_rotation": 2,
    "initial_robot_rotation": 2,
}
TINY = dict(outcomes=("y",), variables=("a", "b", "c", "y"))


def random_codes(card, n, seed):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({v: rng.integers(0, k, n) for v, k in card.items()})


def make_bundle(n_participants=6, per=12, seed=0, rated=True, name="tiny"):
    """A small bundle: robots that drive and turn at random speeds, rated by progress."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 8.0, 41)
    dt = np.r_[0.0, np.diff(t)]
    frames = []
    for p in range(n_participants):
        for s in range(per):
            speed, turn = rng.uniform(-0.1, 0.5), rng.uniform(-0.6, 0.6)
            theta = rng.uniform(-np.pi, np.pi) + turn * t
            x, y = np.cumsum(dt * speed * np.cos(theta)), np.cumsum(dt * speed * np.sin(theta))
            score = 3 + 2 * speed - abs(turn)
            ratings = (
                np.clip(np.round(score + rng.normal(0, 0.7, 2)), 1, 5)
                if rated
                else [np.nan, np.nan]
            )
            frames.append(
                pd.DataFrame(
                    {
                        "participant_id": f"P{p:02d}",
                        "sample_id": f"P{p:02d}_S{s:03d}",
                        "t": t,
                        "robot_x": x,
                        "robot_y": y,
                        "robot_theta": theta,
                        "goal_x": 6.0,
                        "goal_y": 0.0,
                        "human_x": x - 1.0 - rng.uniform(0, 0.5) * t / 8,
                        "human_y": y,
                        "human_theta": 0.0,
                        "competence": ratings[0],
                        "intention": ratings[1],
                    }
                )
            )
    return Bundle(meta=BundleMeta(name=name), episodes=pd.concat(frames, ignore_index=True))


@pytest.fixture(scope="module")
def bundle():
    return make_bundle()


@pytest.fixture(scope="module")
def model(bundle):
    return CausalModel(bins=SMALL_BINS, test_size=12, random_state=3).fit(bundle)


# --- structure ------------------------------------------------------------------------------


def test_default_structure_is_the_papers_dag():
    assert set(DEFAULT_STRUCTURE.edges) == set(PAPER_EDGES) and len(DEFAULT_STRUCTURE.edges) == 16
    pa = (
        "initial_robot_rotation",
        "total_robot_rotation",
        "robot_rotation_change",
        "robot_pos_change",
    )
    assert DEFAULT_STRUCTURE.parents("competence") == pa
    assert DEFAULT_STRUCTURE.parents("intention") == pa
    assert DEFAULT_STRUCTURE.parents("human_pos_change") == (
        "competence",
        "intention",
        "robot_pos_change",
    )
    order = DEFAULT_STRUCTURE.topological_order
    assert all(order.index(p) < order.index(c) for p, c in DEFAULT_STRUCTURE.edges)


def _ordered_by_hand(nodes, parents):
    """The oracle: repeatedly take the first node in ``nodes`` order whose parents are done."""
    done = []
    while len(done) < len(nodes):
        done.append(next(v for v in nodes if v not in done and all(p in done for p in parents(v))))
    return tuple(done)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5), st.integers(0, 5)), min_size=1, max_size=15))
def test_structure_graph_checks_agree_with_their_definition(pairs):
    """networkx finds a real cycle exactly when there is one; the topological order is the
    one with ties broken by ``nodes`` order."""
    names = tuple(f"v{i}" for i in range(6))
    edges = [(names[a], names[b]) for a, b in pairs]
    tiny = dict(variables=names + ("y",), outcomes=("y",))
    forward = [(p, c) for p, c in edges if p < c] + [("v0", "y")]
    s = Structure(forward, **tiny)
    assert s.topological_order == _ordered_by_hand(s.nodes, s.parents)
    everything = forward + [(p, c) for p, c in edges if p >= c]
    parents = {n: {p for p, c in everything if c == n} for n in names + ("y",)}
    left = set(parents)
    while any(not (parents[n] & left) for n in left):  # peel off nodes without parents
        left -= {n for n in left if not (parents[n] & left)}
    if not left:  # acyclic: accepted
        Structure(everything, **tiny)
        return
    with pytest.raises(ConfigError, match="cycle: ") as err:
        Structure(everything, **tiny)
    cycle = str(err.value).split("cycle: ")[1].split(";")[0].split(" -> ")
    assert cycle[0] == cycle[-1] and set(cycle) <= left
    assert all(e in everything for e in zip(cycle, cycle[1:]))


def test_structure_text_round_trip_and_comments():
    again = Structure.from_text(DEFAULT_STRUCTURE.to_text())
    assert again == DEFAULT_STRUCTURE
    s = Structure.from_text("# two parents\na, b -> y  # comment\n\nb -> y\n", **TINY)
    assert s.edges == (("a", "y"), ("b", "y")) and s.parents("y") == ("a", "b")


def test_cycle_is_rejected_and_named():
    with pytest.raises(ConfigError, match=r"cycle: a -> b -> c -> a") as err:
        Structure((("a", "b"), ("b", "c"), ("c", "a"), ("a", "y")), **TINY)
    assert "Remove or reverse" in str(err.value)
    with pytest.raises(
        ConfigError,
        match=r"cycle: competence -> human_pos_change -> "
        r"competence",
    ):
        Structure.from_text(DEFAULT_STRUCTURE_TEXT + "human_pos_change -> competence\n")
    with pytest.raises(ConfigError, match=r"cycle: a -> a"):
        Structure((("a", "a"), ("b", "y")), **TINY)


@pytest.mark.parametrize(
    "text, message",
    [
        ("a -> y\nrobot -> y", r"line 2: unknown variable\(s\) 'robot'"),
        ("a -> b", r"outcome 'y' has no parents"),
        ("a -> -> y", r"line 1: .*exactly one '->'"),
        ("a, -> y", r"line 1: .*empty or malformed name"),
        ("# nothing\n", r"no edges"),
    ],
)
def test_bad_structure_text(text, message):
    with pytest.raises(ConfigError, match=message):
        Structure.from_text(text, **TINY)


def test_structure_constructor_checks_names():
    with pytest.raises(ConfigError, match=r"unknown variable\(s\) 'z'"):
        Structure((("z", "y"),), **TINY)
    with pytest.raises(ConfigError, match="not a \\(parent, child\\) pair"):
        Structure(("a->y",), **TINY)


# --- hand-computed CPDs and supports ----------------------------------------------------------

# (a, b, y): y | a=0,b=0 -> 1 x 0, 2 x 1; a=0,b=1 -> 1 x 1; a=1,b=0 -> 3 x 0, 1 x 1;
# a=1,b=1 never seen. Two unrated rows must be ignored.
HAND = pd.DataFrame(
    {
        "a": [0, 0, 0, 0, 1, 1, 1, 1, 1, 0],
        "b": [0, 0, 0, 1, 0, 0, 0, 0, 1, 1],
        "y": pd.array([0, 1, 1, 1, 0, 0, 0, 1, None, None], dtype="Int64"),
    }
)
HAND_CARD = {"a": 2, "b": 2, "y": 2}
HAND_STRUCTURE = Structure((("a", "y"), ("b", "y")), outcomes=("y",), variables=("a", "b", "y"))


def test_mle_cpd_by_hand():
    cbn = CBN(HAND_STRUCTURE).fit(HAND, HAND_CARD)
    expected = np.array(
        [[[1 / 3, 0.0], [3 / 4, 1 / 2]], [[2 / 3, 1.0], [1 / 4, 1 / 2]]]
    )  # unseen (1, 1): uniform, as pgmpy
    np.testing.assert_allclose(cbn.cpds_["y"], expected, atol=1e-12)
    np.testing.assert_allclose(cbn.cpds_["b"], [7 / 8, 1 / 8])  # b: 7 x 0, 1 x 1
    np.testing.assert_allclose(cbn.probability_table("y"), expected[1])
    assert cbn.n_train_ == 8 and cbn.parents("y") == ("a", "b")


def test_bdeu_cpd_by_hand():
    # ess 4: alpha = 4 / (2 states * 4 parent configurations) = 0.5 per cell
    cbn = CBN(HAND_STRUCTURE, estimator="bdeu", equivalent_sample_size=4).fit(HAND, HAND_CARD)
    expected = np.array(
        [[[1.5 / 4, 0.5 / 2], [3.5 / 5, 0.5]], [[2.5 / 4, 1.5 / 2], [1.5 / 5, 0.5]]]
    )
    np.testing.assert_allclose(cbn.cpds_["y"], expected, atol=1e-12)
    # root b: alpha = 4 / 2 = 2 -> (7 + 2, 1 + 2) / 12
    np.testing.assert_allclose(cbn.cpds_["b"], [9 / 12, 3 / 12])


def test_support_counts_by_hand():
    cbn = CBN(HAND_STRUCTURE).fit(HAND, HAND_CARD)
    np.testing.assert_array_equal(cbn.supports_["y"], [[3, 1], [4, 0]])
    np.testing.assert_array_equal(cbn.support_table(["b"]), [7, 1])
    np.testing.assert_array_equal(cbn.support_table(["b", "a"]), [[3, 4], [1, 0]])
    np.testing.assert_array_equal(cbn.support_table(["y", "a"]), [[1, 3], [3, 1]])
    assert cbn.support_table(["a", "b"]).dtype.kind == "i"
    with pytest.raises(ConfigError, match="distinct nodes"):
        cbn.support_table(["a", "nope"])


def test_posterior_by_hand_with_a_child():
    # a -> y -> c: P(y=1 | a, c) = P(y=1|a) P(c|y=1) / sum_y P(y|a) P(c|y)
    structure = Structure((("a", "y"), ("y", "c")), **TINY)
    codes = pd.DataFrame(
        {"a": [0, 0, 0, 1, 1, 1], "y": [0, 1, 1, 1, 0, 0], "c": [0, 1, 0, 1, 0, 0]}
    )
    cbn = CBN(structure).fit(codes, {"a": 2, "y": 2, "c": 2})
    # P(y=1|a=0) = 2/3, P(y=1|a=1) = 1/3; P(c=1|y=0) = 0, P(c=1|y=1) = 2/3
    p = cbn.predict_proba(pd.DataFrame({"a": [0, 0, 1], "c": [0, 1, 0]}), "y")
    p00 = (2 / 3 * 1 / 3) / (2 / 3 * 1 / 3 + 1 / 3 * 1)
    np.testing.assert_allclose(p, [p00, 1.0, (1 / 3 * 1 / 3) / (1 / 3 * 1 / 3 + 2 / 3)])
    np.testing.assert_array_equal(
        cbn.predict(pd.DataFrame({"a": [0, 0], "c": [0, 1]}), "y"), [0, 1]
    )


def test_impossible_evidence_falls_back_to_the_parents_only():
    # y is always 1 when a = 0, and c always equals y: evidence (a=0, c=0) is impossible.
    structure = Structure((("a", "y"), ("y", "c")), **TINY)
    codes = pd.DataFrame({"a": [0, 0, 1, 1], "y": [1, 1, 0, 1], "c": [1, 1, 0, 1]})
    cbn = CBN(structure).fit(codes, {"a": 2, "y": 2, "c": 2})
    p = cbn.predict_proba(pd.DataFrame({"a": [0], "c": [0]}), "y")
    assert p[0] == pytest.approx(1.0)  # = P(y=1 | a=0); pgmpy would answer NaN


def test_fit_validates_its_input():
    with pytest.raises(ConfigError, match="estimator='ml'"):
        CBN(HAND_STRUCTURE, estimator="ml").fit(HAND, HAND_CARD)
    with pytest.raises(ConfigError, match="equivalent_sample_size"):
        CBN(HAND_STRUCTURE, estimator="bdeu", equivalent_sample_size=0).fit(HAND, HAND_CARD)
    with pytest.raises(ConfigError, match="missing column"):
        CBN(HAND_STRUCTURE).fit(HAND.drop(columns="b"), HAND_CARD)
    with pytest.raises(ConfigError, match="column 'a'.*0..1"):
        CBN(HAND_STRUCTURE).fit(HAND.assign(a=HAND["a"] + 1), HAND_CARD)
    with pytest.raises(ConfigError, match="none of the 10 rows"):
        CBN(HAND_STRUCTURE).fit(HAND.assign(y=pd.array([None] * 10, dtype="Int64")), HAND_CARD)
    with pytest.raises(NotFittedError):
        CBN().predict_proba(HAND, "competence")
    cbn = CBN(HAND_STRUCTURE).fit(HAND, HAND_CARD)
    with pytest.raises(ModelError, match="column 'b'"):
        cbn.predict_proba(pd.DataFrame({"a": [0], "b": [5]}), "y")
    with pytest.raises(ConfigError, match="target='a': expected one of y"):
        cbn.probability_table("a")


@settings(max_examples=40, deadline=None)
@given(
    cards=st.lists(st.integers(1, 4), min_size=3, max_size=3),
    n=st.integers(1, 40),
    seed=st.integers(0, 2**31),
    estimator=st.sampled_from(["mle", "bdeu"]),
    ess=st.floats(0.1, 50),
)
def test_every_cpd_column_sums_to_one(cards, n, seed, estimator, ess):
    structure = Structure((("a", "b"), ("a", "y"), ("b", "y"), ("y", "c"), ("b", "c")), **TINY)
    card = {"a": cards[0], "b": cards[1], "c": cards[2], "y": 2}
    codes = random_codes(card, n, seed)
    cbn = CBN(structure, estimator=estimator, equivalent_sample_size=ess).fit(codes, card)
    for v, cpd in cbn.cpds_.items():
        assert cpd.shape == (card[v], *(card[p] for p in structure.parents(v)))
        assert (cpd >= 0).all()
        np.testing.assert_allclose(cpd.sum(axis=0), 1.0, atol=1e-12)
    assert cbn.supports_["y"].sum() == n
    p = cbn.predict_proba(codes, "y")
    assert ((p >= 0) & (p <= 1)).all()


# --- the fast path equals pgmpy -----------------------------------------------------------------


@pytest.mark.parametrize("estimator", ["mle", "bdeu"])
def test_fast_path_equals_pgmpy(estimator):
    """CPDs (numpy bincount vs pgmpy's estimators) and posteriors (enumeration vs
    VariableElimination), realistic cardinalities and size, to 1e-9."""
    codes = random_codes(REALISTIC_CARD, 3000, seed=7)
    fast = CBN(estimator=estimator, equivalent_sample_size=7.5).fit(codes, REALISTIC_CARD)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        slow = fit_pgmpy(
            CBN(estimator=estimator, equivalent_sample_size=7.5), codes, REALISTIC_CARD
        )
    for v in REALISTIC_CARD:
        assert fast.cpds_[v].shape == slow.cpds_[v].shape
        np.testing.assert_allclose(fast.cpds_[v], slow.cpds_[v], rtol=0, atol=1e-9)
    for o in ("competence", "intention"):
        np.testing.assert_array_equal(fast.supports_[o], slow.supports_[o])
    # other outcome unobserved, evidence = every other variable
    query = codes.iloc[:400]
    for target in ("competence", "intention"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            reference = predict_proba_pgmpy(fast, query, target)
        np.testing.assert_allclose(fast.predict_proba(query, target), reference, rtol=0, atol=1e-9)


# --- exports ----------------------------------------------------------------------------------


def _cpd_in_our_order(cpd, var, parents, state_names):
    values = np.asarray(cpd.values, dtype=float)
    assert [list(cpd.state_names[x]) for x in cpd.variables] == [
        state_names[x] for x in cpd.variables
    ]
    return np.transpose(values, [0] + [1 + cpd.variables[1:].index(p) for p in parents])


@pytest.mark.parametrize("fmt", ["bif", "xmlbif"])
def test_bif_and_xmlbif_read_back_equal(model, tmp_path, fmt):
    from pgmpy.readwrite import BIFReader, XMLBIFReader

    path = tmp_path / f"model.{fmt}"
    getattr(model, f"to_{fmt}")(path)
    reader = BIFReader(str(path)) if fmt == "bif" else XMLBIFReader(str(path))
    read = reader.get_model()
    names, _ = model.network_annotations()
    assert set(read.edges()) == set(model.structure_.edges)
    for v in model.structure_.nodes:
        got = _cpd_in_our_order(read.get_cpds(v), v, model.parents(v), names)
        np.testing.assert_allclose(got, model.cbn_.cpds_[v], rtol=0, atol=1e-9)


# --- the bundle-level model ---------------------------------------------------------------------


def test_causal_model_fit_split_and_attributes(model, bundle):
    assert len(model.test_ids_) == 12 and len(model.train_ids_) == 60
    assert not set(model.test_ids_) & set(model.train_ids_)
    per_participant = pd.Series([s[:3] for s in model.test_ids_]).value_counts()
    assert (per_participant == 2).all() and len(per_participant) == 6  # stratified
    assert model.cardinality_ == model.cbn_.cardinality_
    assert model.cbn_.n_train_ == 60 and model.discretizer_.n_train_ == 60
    assert list(model.split_of(["P00_S000", model.test_ids_[0], "zzz"]))[1:] == ["test", "unseen"]
    # the interface counterfactual search relies on
    for target in ("competence", "intention"):
        parents = model.parents(target)
        dims = tuple(model.cardinality_[p] for p in parents)
        table = model.probability_table(target)
        assert table.shape == dims and ((table >= 0) & (table <= 1)).all()
        support = model.support_table(parents)
        assert support.shape == dims and support.sum() == 60
        np.testing.assert_array_equal(support, model.cbn_.supports_[target])


def _distances(support: np.ndarray, start: tuple, m: int, mutable: list[int]) -> dict:
    """Single-interval steps from ``start`` along the axes ``mutable``, through states
    with support > m only: {state: fewest steps} (the search's rule, by plain BFS)."""
    dist, level = {start: 0}, [start]
    while level:
        nxt = []
        for state in level:
            for k in mutable:
                for step in (-1, 1):
                    x = state[k] + step
                    child = state[:k] + (x,) + state[k + 1 :]
                    if 0 <= x < support.shape[k] and child not in dist and support[child] > m:
                        dist[child] = dist[state] + 1
                        nxt.append(child)
        level = nxt
    return dist


def test_counterfactual_search_runs_on_a_causal_model(model, bundle):
    """The search over a CausalModel's own tables, for the first sample at ε = 0.6.

    Worked from the tables (not the search): the sample starts at P = 0 for every target,
    so it is never already high. 60 training samples spread over 36 parent states, and
    every state above ε that the start reaches through states seen more than once was
    seen at most once: with m = 1 there is no solution, and the certificate says the
    support binds (states above ε exist). With m = 0 the nearest state above ε seen at
    least once is 2 steps away, keeping the initial rotation (tier 1)."""
    from causalnav.search.bfs import SearchSpace, search

    codes = model.encode(bundle)
    for target in ("competence", "intention", "both"):
        space = SearchSpace.from_model(model, target)
        names = list(space.variables)
        start = tuple(int(codes.iloc[0][v]) for v in names)
        tables = [
            model.probability_table(t)
            for t in (("competence", "intention") if target == "both" else (target,))
        ]
        p = np.minimum.reduce(tables)
        support = model.support_table(names)
        assert p[start] == 0.0
        every = list(range(len(names)))
        keep_init = [k for k, v in enumerate(names) if v != "initial_robot_rotation"]
        above = [s for s in _distances(support, start, 1, every) if p[s] > 0.6]
        assert not above and (p > 0.6).any()
        result = search(space, dict(zip(names, start)), target=target, epsilon=0.6, min_support=1)
        assert result.status == "no_solution"
        assert result.certificate.binding == "min_support"
        d = _distances(support, start, 0, keep_init)
        nearest = min(d[s] for s in d if p[s] > 0.6)
        assert nearest == 2
        result = search(space, dict(zip(names, start)), target=target, epsilon=0.6, min_support=0)
        assert result.status == "solved" and result.tier == 1
        assert len(result.path) == nearest
        assert p[result.solution_state] > 0.6 and support[result.solution_state] > 0


def test_causal_model_is_seeded(bundle, model):
    same = CausalModel(bins=SMALL_BINS, test_size=12, random_state=3).fit(bundle)
    assert same.test_ids_ == model.test_ids_ and same.to_dict() == model.to_dict()
    other = CausalModel(bins=SMALL_BINS, test_size=12, random_state=4).fit(bundle)
    assert other.test_ids_ != model.test_ids_


def test_predict_table(model, bundle):
    table = model.predict(bundle)
    assert tuple(table.columns) == PREDICTION_COLUMNS and len(table) == 72
    assert table["sample_id"].is_unique
    for o in ("competence", "intention"):
        p = table[f"p_{o}"].to_numpy()
        assert ((p >= 0) & (p <= 1)).all()
        np.testing.assert_array_equal(table[f"{o}_pred"], (p >= 0.5).astype(int))
        assert set(table[f"{o}_true"].dropna()) <= {0, 1}
    codes = model.encode(bundle)
    np.testing.assert_allclose(table["p_competence"], model.cbn_.predict_proba(codes, "competence"))


def test_unrated_samples_predict_with_missing_truth(model):
    unrated = make_bundle(n_participants=1, per=3, seed=9, rated=False)
    table = model.predict(unrated)
    assert table["competence_true"].isna().all() and len(table) == 3


def test_training_needs_ratings_and_a_sane_test_size(bundle):
    with pytest.raises(ConfigError, match="no rated samples"):
        CausalModel(bins=SMALL_BINS).fit(make_bundle(2, 3, rated=False))
    with pytest.raises(ConfigError, match="test_size 72 would hold out all 72"):
        CausalModel(bins=SMALL_BINS, test_size=72).fit(bundle)
    zero = CausalModel(bins=SMALL_BINS, test_size=0).fit(bundle)
    assert zero.test_ids_ == () and zero.cbn_.n_train_ == 72


def test_encoding_other_features_is_a_model_error(model, bundle):
    from causalnav.model.features import compute_features

    with pytest.raises(ModelError, match="K=4"):
        model.encode(compute_features(bundle, n_steps=4))


# --- the artifact -------------------------------------------------------------------------------


def test_save_load_round_trip(model, bundle, tmp_path):
    path = model.save(tmp_path / "model.json")
    assert [p.name for p in tmp_path.iterdir()] == ["model.json"]  # no temp file left
    document = json.loads(path.read_text())
    assert document["format"] == "causalnav-model" and document["format_version"] == FORMAT_VERSION
    assert {
        "config",
        "structure",
        "discretizer",
        "cardinality",
        "cpds",
        "supports",
        "train_ids",
        "test_ids",
        "causalnav_version",
        "sha256",
    } <= set(document)
    loaded = load_model(path)
    pd.testing.assert_frame_equal(loaded.predict(bundle), model.predict(bundle))
    assert loaded.test_ids_ == model.test_ids_ and loaded.train_ids_ == model.train_ids_
    for v, cpd in model.cbn_.cpds_.items():
        np.testing.assert_array_equal(loaded.cbn_.cpds_[v], cpd)
    np.testing.assert_array_equal(
        loaded.support_table(["robot_pos_change"]), model.support_table(["robot_pos_change"])
    )
    assert loaded.to_dict() == model.to_dict()


def _rewrite(path, edit, sha="recompute"):
    """Edit a saved model's JSON; keep, recompute or drop its hash."""
    document = json.loads(path.read_text())
    old = document.pop("sha256")
    edit(document)
    if sha != "drop":
        document["sha256"] = _sha256(document) if sha == "recompute" else old
    path.write_text(json.dumps(document))


def _set_first_cpd_value(document):
    document["cpds"]["competence"]["values"][0][0][0][0] = 0.5


@pytest.mark.parametrize(
    "case, message",
    [
        ("edited", "content-hash check.*edited by hand"),
        ("no_hash", "has no content hash"),
        ("major", "format version 2.0"),
        ("foreign", "not a causalnav model \\(format 'something-else'"),
        ("garbage", "not valid JSON"),
        ("truncated", "not valid JSON"),
        ("missing", "cannot read model"),
        ("inconsistent", "inconsistent|incomplete or malformed"),
    ],
)
def test_load_refuses_doubtful_files(model, tmp_path, case, message):
    path = model.save(tmp_path / "model.json")
    if case == "edited":
        _rewrite(path, _set_first_cpd_value, sha="keep")
    elif case == "no_hash":
        _rewrite(path, lambda d: None, sha="drop")
    elif case == "major":
        _rewrite(path, lambda d: d.__setitem__("format_version", "2.0"))
    elif case == "foreign":
        path.write_text(json.dumps({"format": "something-else"}))
    elif case == "garbage":
        path.write_bytes(b"\x00\xffnot json")
    elif case == "truncated":
        path.write_text(path.read_text()[:100])
    elif case == "missing":
        path.unlink()
    elif case == "inconsistent":  # a valid hash over content that does not add up
        _rewrite(path, lambda d: d["cardinality"].__setitem__("competence", 3))
    with pytest.raises(ModelError, match=message) as err:
        load_model(path)
    assert (
        "retrain" in str(err.value)
        or "CausalModel.save" in str(err.value)
        or "restore" in str(err.value)
    )


def test_hand_edit_keeping_the_old_hash_is_refused(model, tmp_path):
    path = model.save(tmp_path / "model.json")
    text = path.read_text().replace('"test_size": 12', '"test_size": 13')
    assert text != path.read_text()
    path.write_text(text)
    with pytest.raises(ModelError, match="edited by hand or corrupted"):
        load_model(path)


def test_other_library_version_warns(model, bundle, tmp_path):
    path = model.save(tmp_path / "model.json")
    _rewrite(path, lambda d: d.__setitem__("causalnav_version", "0.0.1"))
    with pytest.warns(UserWarning, match="saved by causalnav 0.0.1"):
        loaded = load_model(path)
    assert loaded.test_ids_ == model.test_ids_


def test_save_to_an_unwritable_place_is_a_config_error(model, tmp_path):
    with pytest.raises(ConfigError, match="cannot write"):
        model.save(tmp_path / "no" / "such" / "dir" / "model.json")
    with pytest.raises(ConfigError, match="cannot write"):
        model.save(tmp_path)  # a folder


# --- import cost ------------------------------------------------------------------------------


def test_import_causalnav_does_not_import_pgmpy():
    code = (
        "import sys, causalnav; assert causalnav.CBN and causalnav.CausalModel "
        "and causalnav.load_model and causalnav.DEFAULT_STRUCTURE; "
        "print('pgmpy' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).resolve().parents[1],
    )
    assert out.stdout.strip() == "False"


# --- the command line: train / predict / export ----------------------------------------------

SMALL_BINS_ARGS = ["--bins", *(f"{k}={v}" for k, v in SMALL_BINS.items())]


@pytest.fixture(scope="module")
def bundle_dir(bundle, tmp_path_factory):
    from causalnav.data.bundle import write_bundle

    return str(write_bundle(bundle, tmp_path_factory.mktemp("b") / "tiny", "csv"))


@pytest.fixture(scope="module")
def model_file(bundle_dir, tmp_path_factory):
    from causalnav.cli import main

    out = str(tmp_path_factory.mktemp("m") / "model.json")
    assert (
        main(
            [
                "train",
                bundle_dir,
                "--out",
                out,
                *SMALL_BINS_ARGS,
                "--test-size",
                "12",
                "--estimator",
                "bdeu",
                "--ess",
                "5",
                "--seed",
                "1",
            ]
        )
        == 0
    )
    return out


def test_cli_train_predict_export(model_file, bundle_dir, tmp_path, capsys):
    from causalnav.cli import main

    model = load_model(model_file)
    assert model.estimator == "bdeu" and model.equivalent_sample_size == 5.0
    assert len(model.test_ids_) == 12
    capsys.readouterr()
    assert main(["predict", model_file, bundle_dir]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0] == ",".join(PREDICTION_COLUMNS) and len(lines) == 73
    csv_path = tmp_path / "pred.csv"
    assert main(["predict", model_file, bundle_dir, "--out", str(csv_path)]) == 0
    table = pd.read_csv(csv_path)
    assert list(table.columns) == list(PREDICTION_COLUMNS)
    assert csv_path.read_text() == out
    for fmt in ("bif", "xmlbif", "json"):
        target = tmp_path / f"model.{fmt}"
        assert main(["export", model_file, "--format", fmt, "--out", str(target)]) == 0
        assert target.stat().st_size > 0
    assert load_model(tmp_path / "model.json").to_dict() == model.to_dict()


def _edit_model(model_file, tmp_path, case):
    path = tmp_path / "model.json"
    path.write_text(open(model_file).read())
    if case == "edited":
        _rewrite(path, _set_first_cpd_value, sha="keep")
    elif case == "major":
        _rewrite(path, lambda d: d.__setitem__("format_version", "9.0"))
    return str(path)


@pytest.mark.parametrize(
    "kind, extra, reason",
    [
        ("unknown_var", ["--bins", "robot_speed=3"], "unknown variable 'robot_speed'"),
        ("malformed", ["--bins", "robot_pos_change:3"], "malformed; expected VAR=K"),
        ("lambda_lt_2", ["--bins", "robot_pos_change=1"], "expected at least 2 intervals"),
        ("lambda_gt_n", ["--bins", "total_robot_rotation=100"], "only 60 training samples"),
        ("cyclic", ["--structure", "CYCLE"], "cycle: competence -> human_pos_change -> competence"),
        ("no_ratings", [], "no rated samples"),
        ("unwritable", ["--out", "/nonexistent-dir/model.json"], "cannot be written"),
        ("test_size", ["--test-size", "72"], "would hold out all 72"),
    ],
)
def test_cli_train_rejects_bad_input(kind, extra, reason, bundle_dir, tmp_path, capsys):
    from causalnav.cli import main
    from causalnav.data.bundle import write_bundle

    source = bundle_dir
    if kind == "no_ratings":
        source = str(write_bundle(make_bundle(2, 3, rated=False), tmp_path / "unrated", "csv"))
    if kind == "cyclic":
        cycle = tmp_path / "dag.txt"
        cycle.write_text(DEFAULT_STRUCTURE_TEXT + "human_pos_change -> competence\n")
        extra = ["--structure", str(cycle)]
    args = ["train", source, "--out", str(tmp_path / "m.json"), "--test-size", "12"]
    rc = main(args + extra)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert reason in err and "Traceback" not in err
    assert not (tmp_path / "m.json").exists()
    if kind == "test_size":  # the library names the parameter, the CLI adds its option
        assert "(use --test-size)" not in err
        assert "hint: test_size is --test-size on the command line" in err


@pytest.mark.parametrize(
    "case, verb, reason",
    [
        ("edited", "predict", "edited by hand or corrupted"),
        ("major", "predict", "model format version 9.0"),
        ("edited", "export", "edited by hand or corrupted"),
        ("unwritable", "export", "cannot be written"),
        ("unwritable", "predict", "cannot be written"),
    ],
)
def test_cli_predict_export_reject_bad_models(
    case, verb, reason, model_file, bundle_dir, tmp_path, capsys
):
    from causalnav.cli import main

    path = _edit_model(model_file, tmp_path, case)
    out = "/nonexistent-dir/x.out" if case == "unwritable" else str(tmp_path / "x.out")
    args = (
        ["predict", path, bundle_dir, "--out", out]
        if verb == "predict"
        else ["export", path, "--format", "bif", "--out", out]
    )
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert reason in err and "Traceback" not in err


def test_cli_warns_on_another_library_version(model_file, bundle_dir, tmp_path, capsys):
    from causalnav.cli import main

    path = tmp_path / "model.json"
    path.write_text(open(model_file).read())
    _rewrite(path, lambda d: d.__setitem__("causalnav_version", "0.0.1"))
    assert main(["predict", str(path), bundle_dir]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "saved by causalnav 0.0.1" in err and "Traceback" not in err
