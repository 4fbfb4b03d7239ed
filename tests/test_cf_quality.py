"""The counterfactual quality report (causalnav.evaluation.cf_quality;
docs/counterfactual-quality.md).

Hand-checkable metrics (proximity of a known displacement, the BFS level behind diversity,
the plausibility definition on a two-node network, the rater's expected rating against
draws), then the report on the small simulated world (its metrics recomputed from the
synthesized trajectories, its keys, its JSON round trip, DiCE with and without dice-ml),
the CLI's exit codes, and the Evaluation page's tab.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from cf_support import small_files, small_world

from causalnav.cli import main
from causalnav.evaluation import cf_quality
from causalnav.evaluation.cf_quality import (
    CFQualityReport,
    counterfactual_quality,
    expected_rating,
    parent_log_likelihood,
    report_markdown_path,
    trajectory_proximity,
)
from causalnav.exceptions import ConfigError
from causalnav.model.cbn import CBN
from causalnav.model.structure import Structure
from causalnav.search.explain import explain_sample
from causalnav.search.feasibility import FeasibilityLimits
from causalnav.search.realisable import BEHAVIOUR_VARIABLES
from causalnav.search.synthesis import synthesize

ROOT = Path(__file__).resolve().parents[1]
STORED = ROOT / "assets" / "robot_following_sim.counterfactuals.json"


def _frames(x, y, theta):
    n = len(x)
    return pd.DataFrame({"t": np.arange(n) / 5.0, "robot_x": x, "robot_y": y, "robot_theta": theta})


# --- metrics by hand ------------------------------------------------------------------------


def test_proximity_of_a_known_displacement():
    n = 4
    a = _frames(np.zeros(n), np.zeros(n), np.zeros(n))
    # displaced by (3, 4) m in the last two frames; heading 90 deg off in one frame
    b = _frames([0, 0, 3, 3], [0, 0, 4, 4], [0, math.pi / 2, 0, 0])
    p = trajectory_proximity(a, b)
    assert p["mean_displacement_m"] == pytest.approx(2.5)
    assert p["max_displacement_m"] == pytest.approx(5.0)
    assert p["mean_heading_deg"] == pytest.approx(22.5)
    assert p["max_heading_deg"] == pytest.approx(90.0)


def test_proximity_wraps_headings():
    a = _frames([0, 0], [0, 0], np.radians([179.0, -90.0]))
    b = _frames([0, 0], [0, 0], np.radians([-179.0, 90.0]))
    p = trajectory_proximity(a, b)
    assert p["max_heading_deg"] == pytest.approx(180.0)
    assert p["mean_heading_deg"] == pytest.approx((2.0 + 180.0) / 2)


def test_proximity_refuses_other_frame_times():
    a = _frames([0, 0, 0], [0, 0, 0], [0, 0, 0])
    with pytest.raises(ConfigError, match="same frame times"):
        trajectory_proximity(a, a.iloc[:2])


def _two_node_cbn():
    """a -> b, (a, b) -> competence, a -> intention; hand-countable codes."""
    s = Structure(
        [("a", "b"), ("a", "competence"), ("b", "competence"), ("a", "intention")],
        outcomes=("competence", "intention"),
        variables=("a", "b", "competence", "intention"),
    )
    # a: 6 x 0, 4 x 1; b | a=0: 3 x 0, 3 x 1; b | a=1: 4 x 1 (never 0)
    rows = [(0, 0)] * 3 + [(0, 1)] * 3 + [(1, 1)] * 4
    codes = pd.DataFrame(rows, columns=["a", "b"])
    codes["competence"] = [0, 1] * 5
    codes["intention"] = [1, 0] * 5
    return CBN(s).fit(codes, {"a": 2, "b": 2, "competence": 2, "intention": 2})


def test_parent_log_likelihood_is_the_joint_of_the_cpds():
    cbn = _two_node_cbn()
    ll = parent_log_likelihood(cbn, ("a", "b"))
    assert np.exp(ll[0, 0]) == pytest.approx(0.6 * 0.5)
    assert np.exp(ll[0, 1]) == pytest.approx(0.6 * 0.5)
    assert np.exp(ll[1, 1]) == pytest.approx(0.4 * 1.0)
    assert ll[1, 0] == -np.inf  # MLE: b = 0 never seen with a = 1
    # b alone sums its ancestor a out: P(b = 1) = 0.6 * 0.5 + 0.4 * 1
    assert np.exp(parent_log_likelihood(cbn, ("b",))) == pytest.approx([0.3, 0.7])
    with pytest.raises(ConfigError, match="not nodes"):
        parent_log_likelihood(cbn, ("zzz",))


def test_expected_rating_matches_the_raters_draws():
    """The exact expectation against 20,000 draws of the rater's own noise model."""
    from causalnav.data.simulate import HiddenRater

    bundle, _ = small_world()
    rater = HiddenRater.from_bundle(bundle)
    frames = bundle.sample(bundle.sample_ids[0])
    omap = bundle.maps.get(frames["scene_id"].iloc[0])
    for outcome, col in (("competence", 0), ("intention", 1)):
        mean, p_high = expected_rating(rater, frames, outcome, omap)
        lat = rater.latent(frames, None, omap)
        e = np.random.default_rng(0).standard_normal((20000, 4))
        draws = rater._ratings_from_latent(lat.competence, lat.intention, lat.surprise, e)[:, col]
        assert mean == pytest.approx(draws.mean(), abs=0.03)
        assert p_high == pytest.approx((draws >= 4).mean(), abs=0.02)
    with pytest.raises(ConfigError, match="outcome"):
        expected_rating(rater, frames, "surprise")


def test_expected_rating_of_a_noise_free_rater_by_hand():
    """With zero noise the rating is 1 + the number of cut points strictly below the latent
    value: of two samples on either side of the third cut point, the one above it is rated
    4 (P(high) = 1), the one below 3 (P(high) = 0); a latent value on a cut point is not
    above it. The rater's own draws at zero noise agree."""
    import dataclasses

    from causalnav.data.simulate import HiddenRater

    bundle, _ = small_world()
    base = HiddenRater.from_bundle(bundle)
    for outcome, col in (("competence", 0), ("intention", 1)):
        samples = []
        for sid in bundle.sample_ids[:12]:
            frames = bundle.sample(sid)
            omap = bundle.maps.get(frames["scene_id"].iloc[0])
            samples.append((getattr(base.latent(frames, None, omap), outcome), frames, omap))
        (z_lo, lo, lo_map), (z_hi, hi, hi_map) = (
            min(samples, key=lambda x: x[0]),
            max(samples, key=lambda x: x[0]),
        )
        assert z_hi > z_lo
        mid = (z_lo + z_hi) / 2
        rater = dataclasses.replace(
            base, noise_sd=0.0, thresholds=(mid - 20.0, mid - 10.0, mid, mid + 10.0)
        )
        assert expected_rating(rater, hi, outcome, hi_map) == (4.0, 1.0)
        assert expected_rating(rater, lo, outcome, lo_map) == (3.0, 0.0)
        # on a cut point is not above it: z_hi at the second cut point gives 2
        on_cut = dataclasses.replace(rater, thresholds=(z_hi - 1.0, z_hi, z_hi + 1.0, z_hi + 2.0))
        assert expected_rating(on_cut, hi, outcome, hi_map) == (2.0, 0.0)
        for r, frames, omap in ((rater, hi, hi_map), (rater, lo, lo_map), (on_cut, hi, hi_map)):
            lat = r.latent(frames, None, omap)
            e = np.random.default_rng(1).standard_normal((5, 4))
            draws = r._ratings_from_latent(lat.competence, lat.intention, lat.surprise, e)
            assert (draws[:, col] == expected_rating(r, frames, outcome, omap)[0]).all()


# --- the report on the small world ----------------------------------------------------------


@pytest.fixture(scope="module")
def report():
    bundle, model = small_world()
    return counterfactual_quality(model, bundle, anchors=("wit_nearest",))


def test_report_covers_every_held_out_sample_predicted_low(report):
    bundle, model = small_world()
    pred = model.predict(bundle)
    pred = pred[pred["sample_id"].isin(set(model.test_ids_))]
    assert list(report.sample_ids) == pred.loc[pred["competence_pred"] == 0, "sample_id"].tolist()
    assert report.methods == ("realisable", "paper", "wit_nearest")
    for m in report.methods:
        assert [o.sample_id for o in report.outcomes[m]] == list(report.sample_ids)
        s = report.summaries[m]
        assert s.n == len(report.sample_ids)
        assert s.solved == sum(o.status == "solved" for o in report.outcomes[m])


def test_modes_agree_with_explain_sample(report):
    """The report's searches are those of the library's entry point."""
    bundle, model = small_world()
    for i, sid in enumerate(report.sample_ids[:8]):
        ex = explain_sample(model, bundle, sid)
        for mode in ("realisable", "paper"):
            got, want = report.outcomes[mode][i], ex.by_mode[mode]
            assert got.status == want.status, (sid, mode)
            if want.status == "solved":
                assert got.behaviour == tuple(
                    want.solution.get(v, want.start.get(v)) for v in BEHAVIOUR_VARIABLES
                )


def test_metrics_recomputed_from_the_synthesized_trajectory(report):
    bundle, model = small_world()
    codes = model.encode(bundle)
    limits = FeasibilityLimits.from_dict(report.config["feasibility"])
    assert limits.checks == "all"  # the default: every method judged by the same checks
    checked = 0
    for m in report.methods:
        for o in report.outcomes[m]:
            if o.status != "solved":
                continue
            own = codes.loc[o.sample_id]
            cf = synthesize(
                model,
                bundle,
                o.sample_id,
                dict(zip(BEHAVIOUR_VARIABLES, o.behaviour)),
                feasibility=limits,
            )
            assert o.feasible == cf.feasibility.ok and o.repaired == cf.repaired
            assert dict(o.realised_state) == dict(cf.realised_state)
            assert o.realised_support == cf.realised_support
            assert o.realised_valid == (cf.realised_probability > 0.9 and cf.realised_support > 5)
            assert o.clusters_changed == sum(
                int(own[v]) != b for v, b in zip(BEHAVIOUR_VARIABLES, o.behaviour)
            )
            assert o.parents_changed == sum(int(own[v]) != x for v, x in o.realised_state.items())
            assert o.proximity == trajectory_proximity(cf.original, cf.frames)
            assert set(o.rating_counterfactual) == {"competence"}
            checked += 1
    assert checked > 0
    # the realisable search accepts on the realised state: every solution is valid
    real = report.outcomes["realisable"]
    assert all(o.realised_valid for o in real if o.status == "solved")
    assert report.summaries["realisable"].realised_valid == report.summaries["realisable"].solved
    # ... and, searched with the checks, every one is feasible
    assert all(o.feasible for o in real if o.status == "solved")
    assert report.summaries["realisable"].feasible == report.summaries["realisable"].solved


def test_report_keys_and_json_round_trip(report, tmp_path):
    d = report.to_dict()
    assert {
        "kind",
        "config",
        "sample_ids",
        "methods",
        "summaries",
        "comparisons",
        "outcomes",
        "seconds",
    } <= set(d)
    keys = {
        "solved",
        "solved_share",
        "realised_valid",
        "realised_valid_share",
        "rater_high",
        "rater_high_share",
        "rating_gain",
        "clusters_changed",
        "parents_changed",
        "mean_displacement_m",
        "max_displacement_m",
        "mean_heading_deg",
        "max_heading_deg",
        "support_median",
        "log_likelihood_mean",
        "diversity_mean",
        "diversity_realised_mean",
        "seconds_median",
    }
    for s in d["summaries"].values():
        assert keys <= set(s)
    assert d["config"]["simulated"] is True and "expected rating" in d["config"]["rater"]
    path = tmp_path / "cf.json"
    report.to_json(path)
    back = CFQualityReport.from_dict(json.loads(path.read_text()))
    assert back.to_markdown() == report.to_markdown()
    md = report.to_markdown()
    assert "SIMULATED" in md and "realisable (ours)" in md and "What-If nearest" in md
    with pytest.raises(ConfigError, match="not a counterfactual quality report"):
        CFQualityReport.from_dict({"config": {}})


#: Which way each comparison goes (docs/counterfactual-quality.md), written out here so
#: that the test does not take it from outcomes._CRITERIA: +1 higher is better, -1 lower.
BETTER = {
    "realised_valid": +1,
    "feasible": +1,
    "rater_high": +1,
    "rating_gain": +1,
    "clusters_changed": -1,
    "mean_displacement_m": -1,
    "mean_heading_deg": -1,
    "realised_support": +1,
    "log_likelihood": +1,
    "diversity": +1,
    "seconds": -1,
}


def _printed(text: str) -> tuple[str, str, int]:
    """(ours, theirs, direction) as a statement prints them: "...: 0.95 vs 0.88 (lower is
    better; ...)"."""
    import re

    m = re.search(r": (\S+) vs (\S+) \((higher|lower) is better;", text)
    assert m, text
    return m.group(1), m.group(2), +1 if m.group(3) == "higher" else -1


def test_statements_follow_the_numbers(report):
    """Each verdict agrees with the numbers its statement prints (equal as printed: a tie;
    else the better one by the documented direction), whatever rounding made them."""
    assert report.comparisons
    for c in report.comparisons:
        ours, theirs, direction = _printed(c["text"])
        assert direction == BETTER[c["criterion"]], c
        want = (
            "tie"
            if ours == theirs
            else "wins"
            if (float(ours) - float(theirs)) * direction > 0
            else "loses"
        )
        assert c["verdict"] == want, c
        head = {"wins": "Ours wins", "loses": "Ours loses", "tie": "Tie"}[want]
        assert c["text"].startswith(f"{head} against "), c
    # the counts are those of the summaries
    for c in report.comparisons:
        if c["criterion"] == "realised_valid":
            assert c["ours"] == report.summaries["realisable"].realised_valid
            assert c["theirs"] == report.summaries[c["against"]].realised_valid


def _outcome(
    method,
    sid,
    valid,
    feasible,
    high,
    before,
    after,
    clusters,
    metres,
    degrees,
    support,
    ll,
    diversity,
    seconds,
):
    from causalnav.evaluation.cf_quality.outcomes import MethodOutcome

    return MethodOutcome(
        sid,
        method,
        "solved",
        realised_valid=valid,
        feasible=feasible,
        rater_high=high,
        rating_original={"competence": before},
        rating_counterfactual={"competence": after},
        clusters_changed=clusters,
        proximity={"mean_displacement_m": metres, "mean_heading_deg": degrees},
        realised_support=support,
        log_likelihood=ll,
        diversity=diversity,
        seconds=seconds,
    )


def test_comparisons_by_hand():
    """Two samples both methods solve, every criterion worked by hand: a difference below
    the printed precision is a tie (0.202 vs 0.200 m), and each direction is the
    documented one (fewer clusters, metres, degrees and seconds are better; more support,
    likelihood and solutions are better)."""
    from causalnav.evaluation.cf_quality.outcomes import _compare

    ours = [
        _outcome("realisable", "a", True, True, True, 2.0, 3.5, 1, 0.300, 10.0, 12, -3.0, 3, 0.010),
        _outcome(
            "realisable", "b", True, False, False, 2.0, 2.5, 1, 0.104, 20.0, 8, -5.0, 1, 0.016
        ),
    ]
    paper = [
        _outcome("paper", "a", True, True, False, 2.0, 3.0, 1, 0.300, 12.0, 20, -2.0, 2, 0.015),
        _outcome("paper", "b", False, False, False, 2.0, 3.0, 2, 0.100, 20.0, 10, -3.0, 1, 0.015),
    ]
    got = {
        c["criterion"]: (c["verdict"], _printed(c["text"])[:2])
        for c in _compare(ours, paper, "paper", ("competence",), simulated=True)
    }
    assert got == {
        "realised_valid": ("wins", ("2", "1")),  # 2 valid vs 1
        "feasible": ("tie", ("1", "1")),  # valid and feasible: a, a
        "rater_high": ("wins", ("1", "0")),
        "rating_gain": ("tie", ("1.00", "1.00")),  # (1.5 + 0.5) / 2 vs (1 + 1) / 2
        "clusters_changed": ("wins", ("1.00", "1.50")),  # fewer is better
        "mean_displacement_m": ("tie", ("0.20", "0.20")),  # 0.202 vs 0.200
        "mean_heading_deg": ("wins", ("15.00", "16.00")),  # lower is better
        "realised_support": ("loses", ("10.00", "15.00")),
        "log_likelihood": ("loses", ("-4.00", "-2.50")),
        "diversity": ("wins", ("2.00", "1.50")),
        "seconds": ("wins", ("0.013", "0.015")),  # lower is better
    }
    # on a bundle without a hidden rater the rater's two criteria are not stated
    plain = _compare(ours, paper, "paper", ("competence",), simulated=False)
    assert {c["criterion"] for c in plain} == set(got) - {"rater_high", "rating_gain"}


def test_bad_settings_are_refused():
    bundle, model = small_world()
    with pytest.raises(ConfigError) as err:
        counterfactual_quality(model, bundle, target="speed", epsilon=1.5, anchors=("lime",))
    text = str(err.value)
    assert "target='speed'" in text and "epsilon=1.5" in text and "lime" in text
    with pytest.raises(ConfigError, match="not held-out samples predicted low"):
        counterfactual_quality(model, bundle, anchors=(), sample_ids=["nope"])


def test_markdown_path_next_to_the_json():
    assert report_markdown_path("out/CF.json") == "out/CF.md"
    assert report_markdown_path("CF") == "CF.md"


# --- DiCE -----------------------------------------------------------------------------------


def _some_low(report, n):
    real = report.outcomes["paper"]
    return [o.sample_id for o in real if o.status != "already_high"][:n]


def test_dice_random_over_the_behaviour_intervals(report):
    pytest.importorskip("dice_ml")
    bundle, model = small_world()
    ids = _some_low(report, 3)
    r = counterfactual_quality(model, bundle, anchors=("dice_random",), sample_ids=ids)
    assert r.summaries["dice_random"].available
    codes = model.encode(bundle)
    solved = [o for o in r.outcomes["dice_random"] if o.status == "solved"]
    assert solved, [o.note for o in r.outcomes["dice_random"]]
    from causalnav.search.trajectory import search_space

    space = search_space(model, "competence")
    for o in solved:
        own = codes.loc[o.sample_id]
        # only the behaviour variables vary; DiCE's state is above epsilon for the CBN
        for v, x in o.searched_state.items():
            if v not in BEHAVIOUR_VARIABLES:
                assert x == int(own[v]), (o.sample_id, v)
        state = tuple(o.searched_state[v] for v in space.variables)
        assert space.probability["competence"][state] > 0.9
        assert o.behaviour == tuple(o.searched_state[v] for v in BEHAVIOUR_VARIABLES)
    again = counterfactual_quality(model, bundle, anchors=("dice_random",), sample_ids=ids)
    assert [o.behaviour for o in again.outcomes["dice_random"]] == [
        o.behaviour for o in r.outcomes["dice_random"]
    ]  # seeded


@pytest.mark.slow
def test_dice_genetic_runs_and_leaves_the_global_rng_alone(report):
    pytest.importorskip("dice_ml")
    bundle, model = small_world()
    ids = _some_low(report, 1)
    np.random.seed(123)
    before = np.random.random()
    np.random.seed(123)
    r = counterfactual_quality(model, bundle, anchors=("dice_genetic",), sample_ids=ids)
    assert np.random.random() == before
    assert r.summaries["dice_genetic"].available
    assert len(r.outcomes["dice_genetic"]) == len(ids)


def test_report_without_dice_says_so(report, monkeypatch):
    bundle, model = small_world()
    monkeypatch.setitem(sys.modules, "dice_ml", None)  # import dice_ml -> ImportError
    assert not cf_quality.dice_available()
    ids = _some_low(report, 2)
    r = counterfactual_quality(
        model, bundle, anchors=("dice_random", "wit_nearest"), sample_ids=ids
    )
    s = r.summaries["dice_random"]
    assert not s.available and "not installed" in s.note
    assert "not installed" in r.to_markdown()
    assert all(c["against"] != "dice_random" for c in r.comparisons)
    assert r.summaries["wit_nearest"].available


# --- CLI ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """(model path, bundle path) of the small world, written once per module."""
    return small_files(str(tmp_path_factory.mktemp("cfq")))


def test_cli_writes_json_and_markdown(tmp_path, capsys, files):
    model_path, bundle_path = files
    out = tmp_path / "CF.json"
    code = main(
        [
            "evaluate",
            bundle_path,
            "--protocol",
            "counterfactuals",
            "--model",
            model_path,
            "--anchors",
            "wit_nearest",
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    report = CFQualityReport.from_dict(json.loads(out.read_text()))
    assert report.methods == ("realisable", "paper", "wit_nearest")
    assert (tmp_path / "CF.md").read_text().strip() == report.to_markdown()


@pytest.mark.parametrize(
    "extra, message",
    [
        ([], "add --model MODEL.json"),
        (["--model", "MODEL", "--protocol", "lopo"], "--protocol counterfactuals only"),
        (["--model", "missing.json"], "missing.json"),
        (["--model", "MODEL", "--bins", "robot_pos_change=3"], "not used by --protocol"),
        (["--model", "MODEL", "--epsilon", "1.5"], "epsilon=1.5"),
        (["--model", "MODEL", "--anchors", "lime"], "invalid choice"),
    ],
)
def test_cli_bad_input_exits_2(tmp_path, capsys, files, extra, message):
    model_path, bundle_path = files
    extra = [model_path if a == "MODEL" else a for a in extra]
    if "--protocol" not in extra:
        extra = ["--protocol", "counterfactuals", *extra]
    code = main(["evaluate", bundle_path, *extra, "--out", str(tmp_path / "CF.json")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "CF.json").exists()


# --- the stored report and the Evaluation page's tab ---------------------------------------


def test_stored_report_is_current():
    """The stored report reads back and covers what the default model predicts low."""
    if not STORED.exists():
        pytest.skip("no stored report")
    from causalnav import load_bundle, load_model

    report = CFQualityReport.from_dict(json.loads(STORED.read_text()))
    bundle = load_bundle(ROOT / "assets" / "robot_following_sim")
    model = load_model(ROOT / "assets" / "robot_following_sim.model.json")
    pred = model.predict(bundle)
    pred = pred[pred["sample_id"].isin(set(model.test_ids_))]
    assert list(report.sample_ids) == pred.loc[pred["competence_pred"] == 0, "sample_id"].tolist()
    assert report.config["simulated"] is True
    assert report.methods[:2] == ("realisable", "paper")
    assert report.methods == cf_quality.METHODS  # every anchor, DiCE genetic included
    assert all(report.summaries[m].available for m in report.methods)
    # spot-check: the first solved realisable sample re-synthesizes to the stored state
    o = next(o for o in report.outcomes["realisable"] if o.status == "solved")
    cf = synthesize(model, bundle, o.sample_id, dict(zip(BEHAVIOUR_VARIABLES, o.behaviour)))
    assert dict(cf.realised_state) == dict(o.realised_state)


def test_evaluation_page_tab_shows_the_stored_report():
    if not STORED.exists():
        pytest.skip("no stored report")
    from streamlit.testing.v1 import AppTest

    at = AppTest.from_file(str(ROOT / "app.py"), default_timeout=60)
    at.run()
    at.switch_page("pages/Evaluation.py").run()
    assert not at.exception, [e.value for e in at.exception]
    report = CFQualityReport.from_dict(json.loads(STORED.read_text()))
    tables = [df.value for df in at.dataframe]
    shown = [t for t in tables if "realised valid" in t.columns]
    assert len(shown) == 1
    assert shown[0]["method"].tolist() == [report.summaries[m].label for m in report.methods]
    assert (
        shown[0]["realised valid"].tolist()[0]
        == f"{report.summaries['realisable'].realised_valid}/{len(report.sample_ids)}"
    )
    text = " ".join(m.value for m in at.markdown)
    assert report.comparisons[0]["text"] in text


def test_dice_is_not_called_when_nothing_in_its_reach_qualifies(report, monkeypatch):
    """DiCE's genetic initialisation loops until a random draw qualifies; with none in
    reach it would never return, so the report answers first -- exactly, from the table."""
    pytest.importorskip("dice_ml")
    import itertools

    from causalnav.search.trajectory import search_space

    bundle, model = small_world()
    space = search_space(model, "competence")
    codes = model.encode(bundle)
    rated = codes.loc[np.asarray(model.split_of(list(codes.index))) == "train"]
    dice = cf_quality._Dice(space, ("competence",), rated.dropna(subset=["competence"]), 2, 0)
    sid = _some_low(report, 1)[0]
    start = tuple(int(codes.loc[sid][v]) for v in space.variables)
    # brute force over the behaviour grid, the other parents held
    axes = [
        range(c) if v in dice.vary else [start[k]]
        for k, (v, c) in enumerate(zip(space.variables, space.cardinality))
    ]
    best = max(space.probability["competence"][s] for s in itertools.product(*axes))
    assert dice.best_in_reach(start) == pytest.approx(best, abs=0)
    calls = []
    for meth in ("random", "genetic"):
        monkeypatch.setattr(
            dice.explainers[meth], "generate_counterfactuals", lambda *a, **k: calls.append(1)
        )
    # a threshold just above the best in reach (the table is lowered when it reaches 1)
    if best == 1.0:
        dice.model.table = dice.model.table * 0.5
        best = 0.5 * best
    found, note = dice.propose("genetic", start, float(np.nextafter(best, 2.0)))
    assert found == [] and "no state DiCE may reach" in note
    assert calls == []
    with pytest.raises(AttributeError):  # reachable: DiCE is asked (the stub returns None)
        dice.propose("genetic", start, float(best))
    assert calls == [1]


def test_parent_model_reads_dataframes_in_any_column_order():
    from causalnav.search.trajectory import search_space

    _, model = small_world()
    space = search_space(model, "competence")
    pm = cf_quality._ParentModel(space, ("competence",))
    rows = np.array([[0] * len(space.variables), [c - 1 for c in space.cardinality]])
    df = pd.DataFrame(rows, columns=list(space.variables))
    want = pm.predict_proba(rows)
    assert np.array_equal(pm.predict_proba(df), want)
    assert np.array_equal(pm.predict_proba(df[df.columns[::-1]]), want)
