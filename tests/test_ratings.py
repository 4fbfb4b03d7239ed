"""Ratings are declared, not hard-coded (issue 22): dataset.yaml's ``ratings:``, models of any
declared rating (here ``surprise`` as a third outcome), ``--target`` sets, and bad input."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pyagrum as gum
import pytest
from conftest import ROOT

from causalnav import ConfigError, load_bundle, load_model
from causalnav.cli import main
from causalnav.data.bundle import bundle_from_frames, write_bundle
from causalnav.data.format import Rating
from causalnav.exceptions import BundleError
from causalnav.model.causal_model import PREDICTION_COLUMNS, CausalModel
from causalnav.model.features import compute_features
from causalnav.model.structure import DEFAULT_STRUCTURE, default_structure, structure_for
from causalnav.search.bfs import SearchSpace, search
from causalnav.search.explain import explain_sample

BUNDLE = ROOT / "assets" / "robot_following_sim"
MODEL = ROOT / "assets" / "robot_following_sim.model.json"
THREE = ("competence", "intention", "surprise")


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


@pytest.fixture(scope="module")
def bundle():
    return load_bundle(BUNDLE)


@pytest.fixture(scope="module")
def old():
    return load_model(MODEL)


@pytest.fixture(scope="module")
def three(bundle):
    """The default bundle's model with surprise as a third outcome."""
    return CausalModel(structure=default_structure(THREE)).fit(bundle)


# --- the bundle declares its ratings -----------------------------------------------------------


def test_default_bundle_declares_competence_intention_and_its_surprise_column(bundle):
    assert bundle.meta.ratings == ()  # its dataset.yaml has no ratings: list
    got = [(r.name, r.scale, r.high_threshold) for r in bundle.declared_ratings]
    assert got == [(n, (1, 5), 4) for n in THREE]
    no_surprise = bundle_from_frames(
        bundle.meta, bundle.episodes.drop(columns="surprise"), maps=bundle.maps
    )
    assert [r.name for r in no_surprise.declared_ratings] == ["competence", "intention"]


def _with_safety(bundle, threshold=3):
    """The default bundle plus a 'safety' rating (surprise's scores), declared with its own
    threshold."""
    episodes = bundle.episodes.assign(safety=bundle.episodes["surprise"])
    meta = dataclasses.replace(
        bundle.meta,
        ratings=(
            Rating("competence", (1, 5), 4, "perceived competence"),
            Rating("intention", (1, 5), 4, "perceived intention clarity"),
            Rating("safety", (1, 5), threshold, "perceived safety"),
        ),
    )
    return bundle_from_frames(meta, episodes, maps=bundle.maps)


def test_declared_rating_is_coded_with_its_own_threshold_and_round_trips(bundle, tmp_path):
    safe = _with_safety(bundle, threshold=3)
    f = compute_features(safe, outcomes=("competence", "intention", "safety"))
    scores = safe.ratings()["safety"].to_numpy(float)
    np.testing.assert_array_equal(f.outcomes["safety"], (scores >= 3).astype(float))
    assert f.outcomes["safety"].mean() != (scores >= 4).mean()  # not the bundle's threshold
    write_bundle(safe, tmp_path / "b")
    text = (tmp_path / "b" / "dataset.yaml").read_text()
    assert "ratings:" in text and "perceived safety" in text
    back = load_bundle(tmp_path / "b")
    assert back.meta.ratings == safe.meta.ratings
    assert "safety" in back.ratings().columns


def test_undeclared_outcome_is_named(bundle):
    with pytest.raises(ConfigError, match="'safety' not declared"):
        compute_features(bundle, outcomes=("competence", "intention", "safety"))


@pytest.mark.parametrize(
    "entry, needle",
    [
        ({"name": "surprise", "scale": [5, 1]}, "rating 'surprise': 'scale'"),
        ({"name": "surprise", "scale": [1, 5, 7]}, "rating 'surprise': 'scale'"),
        ({"name": "surprise", "high_threshold": 1}, "rating 'surprise': 'high_threshold'"),
        ({"name": "surprise", "high_threshold": 6}, "rating 'surprise': 'high_threshold'"),
        ({"name": "surprise", "scale": [0, 3]}, "bundle's high_threshold 4 is outside it"),
        ({"name": "surprise", "colour": "red"}, "unknown key 'colour'"),
        ({"name": "robot_x"}, "rating 'robot_x': the name is taken"),
        ({"label": "no name"}, "needs a 'name'"),
    ],
)
def test_bad_ratings_entry_is_named(bundle, entry, needle):
    meta = {"name": "x", "ratings": [{"name": "competence"}, {"name": "intention"}, entry]}
    with pytest.raises(BundleError) as info:
        bundle_from_frames(meta, bundle.episodes, maps=bundle.maps)
    assert needle in str(info.value)


def test_declared_scale_validates_the_column(bundle):
    meta = {"name": "x", "ratings": [{"name": "surprise", "scale": [1, 3], "high_threshold": 2}]}
    with pytest.raises(BundleError, match="outside the scale of rating 'surprise' \\[1, 3\\]"):
        bundle_from_frames(meta, bundle.episodes, maps=bundle.maps)


# --- a model with surprise as a third outcome --------------------------------------------------


def test_three_outcome_model_trains_and_predicts(three, old, bundle):
    assert three.outcomes_ == THREE and old.outcomes_ == ("competence", "intention")
    table = three.predict(bundle)
    assert list(table.columns) == [
        "sample_id",
        "participant_id",
        "p_competence",
        "p_intention",
        "p_surprise",
        "competence_pred",
        "intention_pred",
        "surprise_pred",
        "competence_true",
        "intention_true",
        "surprise_true",
    ]
    assert table["p_surprise"].between(0, 1).all()
    truth = (bundle.ratings()["surprise"] >= 4).astype(int).to_numpy()
    np.testing.assert_array_equal(table["surprise_true"].to_numpy(int), truth)
    # surprise predicted from its parents beats predicting its base rate for everyone
    assert table["p_surprise"].std() > 0.1
    # surprise is a leaf: competence and intention are predicted exactly as without it
    before = old.predict(bundle)
    assert list(before.columns) == list(PREDICTION_COLUMNS)
    for o in ("competence", "intention"):
        np.testing.assert_allclose(table[f"p_{o}"], before[f"p_{o}"], rtol=0, atol=1e-12)


def test_artifact_records_outcomes_and_old_files_load(three, old, bundle, tmp_path):
    path = three.save(tmp_path / "three.json")
    doc = json.loads(path.read_text())
    assert doc["outcomes"] == list(THREE)
    back = load_model(path)
    assert back.outcomes_ == THREE
    pd.testing.assert_frame_equal(back.predict(bundle), three.predict(bundle))
    # the shipped model predates the field: it has none and means competence + intention
    assert "outcomes" not in json.loads(MODEL.read_text())
    assert "outcomes" not in old.to_dict()


def test_outcomes_field_must_match_the_structure(three, tmp_path):
    from causalnav.model.artifact import _sha256

    doc = three.to_dict()
    doc["outcomes"] = ["competence", "intention"]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({**doc, "sha256": _sha256(doc)}))
    with pytest.raises(Exception, match="are not the structure's"):
        load_model(path)


@pytest.mark.parametrize("fmt, suffix", [("xmlbif", ".bifxml"), ("bif", ".bif")])
def test_three_outcome_model_exports_and_pyagrum_agrees(three, bundle, tmp_path, fmt, suffix):
    path = getattr(three, f"to_{fmt}")(tmp_path / f"three{suffix}")
    bn = gum.loadBN(str(path))
    assert set(bn.names()) == set(three.structure_.nodes) and "surprise" in bn.names()
    assert list(bn.variable("surprise").labels()) == ["low", "high"]
    names, _ = three.network_annotations()
    observed = [v for v in three.structure_.nodes if v not in THREE]
    codes = three.encode(bundle)[observed].iloc[:200]
    ie = gum.LazyPropagation(bn)
    got = {o: [] for o in THREE}
    for _, row in codes.iterrows():
        ie.setEvidence({v: names[v][int(row[v])] for v in observed})
        ie.makeInference()
        for o in THREE:
            got[o].append(ie.posterior(o).toarray()[bn.variable(o).index("high")])
    tol = 1e-12 if fmt == "xmlbif" else 1e-6
    for o in THREE:
        expected = three.predict_proba(bundle, o)[:200]
        np.testing.assert_allclose(got[o], expected, rtol=0, atol=tol)


# --- targets: one outcome, or a set that must all be satisfied ---------------------------------


def test_target_set_is_the_minimum_over_its_outcomes(three):
    space = SearchSpace.from_model(three, "competence,surprise")
    assert space.targets == ("competence", "surprise")
    np.testing.assert_array_equal(
        space.criterion(),
        np.minimum(space.probability["competence"], space.probability["surprise"]),
    )
    both = SearchSpace.from_model(three, "both")
    assert both.targets == ("competence", "intention")
    assert SearchSpace.from_model(three, "competence,intention").targets == both.targets


def test_target_competence_surprise_requires_both(three, bundle):
    """From every held-out sample: a solution for the set has both outcomes above epsilon,
    and somewhere competence alone is satisfied by a state the set must refuse."""
    eps = 0.3
    c_space = SearchSpace.from_model(three, "competence")
    cs_space = SearchSpace.from_model(three, "competence,surprise")
    assert c_space.variables == cs_space.variables
    codes = three.encode(bundle).loc[list(three.test_ids_), list(cs_space.variables)]
    refused = solved = 0
    for start in map(tuple, codes.to_numpy(dtype=int)):
        r = search(cs_space, start, target="competence,surprise", epsilon=eps)
        assert r.targets == ("competence", "surprise")
        if r.status == "solved":
            solved += 1
            assert all(p > eps for p in r.solution_probabilities.values())
            assert cs_space.support[r.solution_state] > 5
        alone = search(c_space, start, target="competence", epsilon=eps)
        if alone.status == "solved":
            state = dict(zip(c_space.variables, alone.solution_state))
            i = tuple(state[v] for v in cs_space.variables)
            if cs_space.probability["surprise"][i] <= eps:
                refused += 1
                assert r.status != "solved" or r.solution_state != alone.solution_state
    assert solved > 0 and refused > 0


def test_explain_sample_with_a_target_set(three, bundle):
    sid = three.test_ids_[0]
    exp = explain_sample(
        three, bundle, sid, target="competence,surprise", mode="paper", epsilon=0.3
    )
    assert exp.result.targets == ("competence", "surprise")
    assert set(exp.prediction) == set(THREE) and set(exp.observed) == set(THREE)
    assert "P(surprise high)" in " ".join(exp.words)
    with pytest.raises(ConfigError, match="'safety' is not one"):
        explain_sample(three, bundle, sid, target="competence,safety")


def test_old_model_refuses_surprise_as_target(old, bundle):
    with pytest.raises(ConfigError, match="one of competence, intention, both "):
        explain_sample(old, bundle, old.test_ids_[0], target="surprise")


# --- structures that name declared ratings -----------------------------------------------------


def test_structure_may_name_a_declared_rating():
    text = DEFAULT_STRUCTURE.to_text() + "robot_pos_change, total_robot_rotation -> surprise\n"
    s = structure_for(text, THREE)
    assert s.outcomes == THREE and s.parents("surprise") == (
        "robot_pos_change",
        "total_robot_rotation",
    )
    assert structure_for(None, THREE) is DEFAULT_STRUCTURE
    assert structure_for(None, THREE, THREE).parents("surprise") == DEFAULT_STRUCTURE.parents(
        "competence"
    )


@pytest.mark.parametrize(
    "text, ratings, outcomes, needle",
    [
        ("robot_pos_change -> competence, intention, safety\n", THREE, None, "'safety' is neither"),
        (
            "robot_pos_change -> competence, intention, surprise\n",
            ("competence", "intention"),
            None,
            "'surprise' is neither",
        ),
        (
            "robot_pos_change -> competence, intention, surprise\n",
            THREE,
            ("competence", "intention"),
            "names the rating(s) 'surprise', not among",
        ),
        (None, THREE, ("competence", "intention", "safety"), "'safety' not declared"),
        (None, THREE, ("competence", "surprise"), "lack intention"),
    ],
)
def test_structure_and_outcomes_errors_name_the_rating(text, ratings, outcomes, needle):
    with pytest.raises(ConfigError) as info:
        structure_for(text, ratings, outcomes)
    assert needle in str(info.value)


# --- the command line ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cli_model(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "three.json"
    code = main(["train", str(BUNDLE), "--out", str(out), "--outcomes", *THREE])
    assert code == 0
    return out


def test_cli_train_predict_explain_export_three_outcomes(
    cli_model, three, bundle, capsys, tmp_path
):
    model = load_model(cli_model)
    assert model.outcomes_ == THREE
    assert model.to_dict()["cpds"] == three.to_dict()["cpds"]
    code, out, _ = run(capsys, "predict", cli_model, BUNDLE)
    assert code == 0
    assert out.splitlines()[0] == ",".join(three.prediction_columns())
    code, out, _ = run(
        capsys,
        "explain",
        cli_model,
        BUNDLE,
        "--sample",
        model.test_ids_[0],
        "--target",
        "competence,surprise",
        "--epsilon",
        "0.3",
    )
    assert code == 0 and "target competence,surprise" in out
    for fmt, suffix in (("bif", ".bif"), ("xmlbif", ".bifxml")):
        code, _, _ = run(
            capsys, "export", cli_model, "--format", fmt, "--out", tmp_path / f"m{suffix}"
        )
        assert code == 0
        assert "surprise" in gum.loadBN(str(tmp_path / f"m{suffix}")).names()


def test_cli_structure_naming_surprise_models_it(capsys, tmp_path):
    structure = tmp_path / "s.txt"
    structure.write_text(DEFAULT_STRUCTURE.to_text() + "robot_pos_change -> surprise\n")
    code, out, _ = run(
        capsys, "train", BUNDLE, "--out", tmp_path / "m.json", "--structure", structure
    )
    assert code == 0 and "competence, intention, surprise" in out
    assert load_model(tmp_path / "m.json").parents("surprise") == ("robot_pos_change",)


def test_cli_bad_outcomes_structure_and_target_exit_2(capsys, tmp_path):
    code, _, err = run(
        capsys,
        "train",
        BUNDLE,
        "--out",
        tmp_path / "m.json",
        "--outcomes",
        "competence",
        "intention",
        "safety",
    )
    assert code == 2 and "'safety' not declared" in err
    structure = tmp_path / "s.txt"
    structure.write_text("robot_pos_change -> competence, intention, safety\n")
    code, _, err = run(
        capsys, "train", BUNDLE, "--out", tmp_path / "m.json", "--structure", structure
    )
    assert code == 2 and "'safety' is neither" in err
    code, _, err = run(
        capsys, "explain", MODEL, BUNDLE, "--sample", "P10_S43", "--target", "competence,surprise"
    )
    assert code == 2 and "'surprise' is not one" in err
    assert not (tmp_path / "m.json").exists()


def test_cli_bad_ratings_entry_exits_2(bundle, capsys, tmp_path):
    folder = write_bundle(bundle, tmp_path / "b")
    meta = folder / "dataset.yaml"
    meta.write_text(
        meta.read_text().replace(
            "frame: world", "ratings:\n- name: surprise\n  scale: [3, 1]\nframe: world"
        )
    )
    code, _, err = run(capsys, "train", folder, "--out", tmp_path / "m.json")
    assert code == 2 and "rating 'surprise': 'scale'" in err


def test_dashboard_targets_come_from_the_model(three, old):
    import ui
    from causalnav.vocabulary import EXPLAIN_TARGETS

    assert ui.targets(old) == EXPLAIN_TARGETS
    assert ui.targets(three) == (*THREE, "both", ",".join(THREE))
    for target in ui.targets(three):  # every choice is one the search takes
        assert SearchSpace.from_model(three, target).targets


def test_data_page_trains_surprise_and_explain_offers_its_targets():
    from test_app import open_page, page_file

    at = open_page("data")
    at.text_area[0].set_value(DEFAULT_STRUCTURE.to_text() + "robot_pos_change -> surprise\n")
    [train] = [b for b in at.button if b.label == "Train"]
    train.click().run()
    assert not at.exception and not at.error, [e.value for e in at.error]
    at.switch_page(page_file("explain")).run()
    assert not at.exception, [e.value for e in at.exception]
    [target] = [w for w in at.get("segmented_control") if w.label == "Target"]
    assert list(target.options) == [*THREE, "both", ",".join(THREE)]
    # a set of outcomes lists its samples with a P column per outcome
    target.set_value(",".join(THREE)).run()
    assert not at.exception, [e.value for e in at.exception]
    table = next(df.value for df in at.dataframe if "sample_id" in df.value.columns)
    assert {f"p_{o}" for o in THREE} <= set(table.columns)
