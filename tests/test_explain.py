"""Tests for causalnav.search.explain (explain_sample, words and units) and the CLI verbs
``explain`` and ``render`` (README "Command line")."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from cf_support import small_files, small_world

from causalnav import ConfigError
from causalnav.cli import main
from causalnav.search.explain import Explanation, explain_sample
from causalnav.search.words import describe_change

POS, ROT = "robot_pos_change", "robot_rotation_change"
TOT, INIT = "total_robot_rotation", "initial_robot_rotation"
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


@pytest.fixture(scope="module")
def world():
    return small_world()


@pytest.fixture(scope="module")
def by_status(world):
    """One sample id per search status at ε = 0.9, m = 5."""
    bundle, model = world
    out = {}
    for s in bundle.sample_ids:
        st = explain_sample(model, bundle, s).status
        out.setdefault(st, s)
        if len(out) == 3:
            break
    assert set(out) == {"solved", "no_solution", "already_high"}
    out["paper_solved"] = next(
        s
        for s in bundle.sample_ids
        if explain_sample(model, bundle, s, mode="paper").status == "solved"
    )
    return out


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return small_files(str(tmp_path_factory.mktemp("cf")))


# --- words and units, hand-checked on hand-made centroids ----------------------------------


def fake_model():
    """A model-like object with chosen centroids (metres / radians) over 8 s."""
    pos = np.zeros((8, 9))
    pos[3, -1], pos[6, -1], pos[7, -1], pos[5, -1] = -3.9, -0.2, 0.5, 0.01
    rot = np.zeros((9, 9))
    rot[4] = np.linspace(0, -math.radians(40), 9)
    rot[8, -1] = math.radians(15)
    rot[2, -1] = -math.radians(25)
    rot[5, -1] = math.radians(1)

    class Disc:
        centroids_ = {POS: pos, ROT: rot}
        window_s_ = 8.0

        @staticmethod
        def describe_interval(var, i):
            return {TOT: ["0°–200°", "200°–500°"], INIT: ["0°–10°", "10°–45°"]}[var][i]

    return SimpleNamespace(discretizer_=Disc())


def test_position_words():
    m = fake_model()
    assert describe_change(m, POS, 6, 3) == (
        "reduce the distance to the goal by about 3.9 m over 8 s instead of 0.20 m "
        "(position cluster 6 → 3)"
    )
    assert describe_change(m, POS, 7, 3) == (
        "reduce the distance to the goal by about 3.9 m over 8 s instead of increasing it "
        "by 0.50 m (position cluster 7 → 3)"
    )
    assert describe_change(m, POS, 3, 5) == (
        "keep its distance to the goal over 8 s instead of reducing it by 3.9 m "
        "(position cluster 3 → 5)"
    )


def test_rotation_words():
    m = fake_model()
    assert describe_change(m, ROT, 8, 4) == (
        "rotate toward the goal by 40° over 8 s instead of away by 15° (rotation cluster 8 → 4)"
    )
    assert describe_change(m, ROT, 2, 4) == (
        "rotate toward the goal by 40° over 8 s instead of 25° (rotation cluster 2 → 4)"
    )
    assert describe_change(m, ROT, 4, 5) == (
        "keep its orientation to the goal over 8 s instead of toward by 40° "
        "(rotation cluster 4 → 5)"
    )
    # a turn larger than the misalignment it can remove says so
    assert describe_change(m, ROT, 8, 4, theta0=math.radians(15)).endswith(
        "the robot starts only 15° off the goal, so it can turn at most that far toward it"
    )


def test_interval_words():
    m = fake_model()
    assert describe_change(m, TOT, 1, 0) == (
        "be less misaligned to the goal in total over the window: summed misalignment "
        "0°–200° instead of 200°–500° (total-rotation interval 1 → 0)"
    )
    assert describe_change(m, INIT, 0, 1).startswith(
        "be more misaligned to the goal at the start: initial misalignment 10°–45° instead "
        "of 0°–10° (initial-rotation interval 0 → 1); this changes the situation"
    )


# --- explain_sample --------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["realisable", "paper"])
def test_solved_explanation(world, by_status, mode):
    bundle, model = world
    e = explain_sample(
        model, bundle, by_status["solved" if mode == "realisable" else "paper_solved"], mode=mode
    )
    assert isinstance(e, Explanation) and e.status == "solved"
    assert e.to_dict().keys() == SPEC_KEYS
    assert e.to_dict()["sample_id"] == e.sample_id
    assert set(e.start) == {POS, ROT, TOT, INIT, "human_pos_change"}
    assert set(e.prediction) == {"competence", "intention"}
    assert 0 <= e.prediction["competence"] <= 1
    text = e.text
    changed = [v for v in e.result.variables if e.result.solution[v] != e.result.start[v]]
    for v in changed:
        label = {
            POS: "position cluster",
            ROT: "rotation cluster",
            TOT: "total-rotation interval",
            INIT: "initial-rotation interval",
        }[v]
        assert f"{label} {e.result.start[v]} → {e.result.solution[v]}" in text
    if POS in changed:
        assert "distance to the goal" in text and " m over 8 s" in text
    assert len(e.step_words) == len(e.result.path)
    assert e.step_words[0].startswith("1. ") and "support" in e.step_words[0]
    assert "P > 0.9" in text
    if mode == "paper":
        assert "tier" in text
    else:
        r = e.result
        assert "lands in" in text and f"support {r.realised_support}" in text
        assert r.realised_probability > 0.9 and r.realised_support > 5
        assert all(s.realised is not None for s in r.path)


def test_realisable_is_default_and_both_modes_are_kept(world, by_status):
    bundle, model = world
    e = explain_sample(model, bundle, by_status["solved"])
    assert e.mode == "realisable" and e.result is e.by_mode["realisable"]
    assert e.by_mode["paper"].mode == "paper"
    assert e.to_dict()["mode"] == "realisable"
    paper = explain_sample(model, bundle, by_status["solved"], mode="paper")
    assert paper.to_dict()["mode"] == "paper" and paper.result is paper.by_mode["paper"]


def test_unknown_mode_names_the_choices(world, by_status):
    bundle, model = world
    with pytest.raises(ConfigError, match="realisable, paper"):
        explain_sample(model, bundle, by_status["solved"], mode="fast")


@pytest.mark.parametrize("mode", ["realisable", "paper"])
def test_no_solution_certificate_in_words(world, mode):
    """A no-solution answer in words, in both modes, once bound by the support and once by
    ε (a space that tops out below ε by the model's own tables: only a lower ε helps)."""
    from causalnav.search.trajectory import search_space

    bundle, model = world
    found = (explain_sample(model, bundle, s, mode=mode) for s in bundle.sample_ids)
    e = next(
        e
        for e in found
        if e.status == "no_solution"
        and e.result.certificate.binding == "min_support"
        and e.result.certificate.best_candidates
    )
    c, text = e.result.certificate, e.text
    assert (
        f"No supported behaviour reaches P > ε = 0.9: {c.n_above_epsilon} of the "
        f"{c.n_states} " in text
    )
    assert "A lower m (or more data) can give a solution." in text
    assert "Only a lower ε" not in text
    if mode == "paper":  # every tier searched, in order
        for s in c.tiers:
            assert f"Tier {s.tier} (varying " in text
            assert (
                f"{s.expanded} states expanded, {s.reachable} supported states "
                f"reached, {s.low_support} rejected for support ≤ 5." in text
            )
    else:
        assert "behaviours the robot controls" in text and "Tier " not in text
    lines = text.splitlines()
    at = lines.index("Best candidates that failed:")
    for line, k in zip(lines[at + 1 :], c.best_candidates):
        assert line.startswith("- ") and line.endswith(
            f": P = {k.probability:.2f}, support {k.support} (support ≤ 5)"
        ), line
    assert len(lines) == at + 1 + len(c.best_candidates)

    # ε binds: freeze all but one variable, on the first sample whose frozen space has no
    # state above 0.9 by the model's tables (P over the target's parents, each behaviour's
    # realised state in realisable mode)
    space = search_space(model, "competence")
    p = np.asarray(space.probability["competence"])
    free = ROT if mode == "realisable" else POS
    for sid in bundle.sample_ids:
        own = explain_sample(model, bundle, sid, mode=mode)
        if mode == "realisable":
            b = own.behaviours
            crit = p[tuple(np.moveaxis(b.realised(space.variables), -1, 0))]
            k = b.variables.index(POS)  # the frozen behaviour axis stays at the start
            reach = np.take(crit, b.start[k], axis=k)
        else:
            index = [own.result.start[v] for v in space.variables]
            index[space.variables.index(POS)] = slice(None)
            reach = p[tuple(index)]
        if reach.max() <= 0.9:
            break
    else:
        pytest.fail("no sample whose one-variable space stays below ε = 0.9")
    frozen = tuple(v for v in own.result.variables if v != free)
    e2 = explain_sample(model, bundle, sid, mode=mode, immutable=frozen)
    assert e2.status == "no_solution" and e2.result.certificate.binding == "epsilon"
    assert "Only a lower ε can give a solution." in e2.text
    assert "A lower m" not in e2.text
    n = e2.result.certificate.n_states
    what = (
        "behaviours the robot controls"
        if mode == "realisable"
        else "states the search may vary has a probability above ε"
    )
    assert f"No behaviour reaches P > ε = 0.9: none of the {n} {what}" in e2.text


def test_already_high_in_words(world, by_status):
    bundle, model = world
    e = explain_sample(model, bundle, by_status["already_high"])
    assert "nothing needs to change" in e.text and e.result.path == ()


def test_both_targets(world, by_status):
    bundle, model = world
    e = explain_sample(model, bundle, by_status["solved"], target="both")
    assert e.result.targets == ("competence", "intention")
    assert "P(competence high)" in e.text and "P(intention high)" in e.text


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(epsilon=0), "strictly between 0 and 1"),
        (dict(epsilon=1), "strictly between 0 and 1"),
        (dict(epsilon=1.5), "strictly between 0 and 1"),
        (dict(epsilon=float("nan")), "strictly between 0 and 1"),
        (dict(epsilon=True), "strictly between 0 and 1"),
        (dict(min_support=-1), "an int >= 0"),
        (dict(min_support=2.5), "an int >= 0"),
        (dict(target="surprise"), "competence, intention, both"),
        (dict(target="human_pos_change"), "competence, intention, both"),
    ],
)
def test_bad_settings(world, kwargs, message):
    bundle, model = world
    with pytest.raises(ConfigError, match=message):
        explain_sample(model, bundle, bundle.sample_ids[0], **kwargs)


def test_unknown_sample_is_named_with_suggestions(world):
    bundle, model = world
    with pytest.raises(ConfigError) as err:
        explain_sample(model, bundle, "P01_S1")
    msg = str(err.value)
    assert "'P01_S1'" in msg and "did you mean" in msg and "P01_S1" in msg.split("mean")[1]
    with pytest.raises(ConfigError, match="e.g."):
        explain_sample(model, bundle, "zzzzzzzz")


def test_all_problems_reported_together(world):
    bundle, model = world
    with pytest.raises(ConfigError) as err:
        explain_sample(model, bundle, "nope", epsilon=2, min_support=-3)
    msg = str(err.value)
    assert "epsilon=2" in msg and "min_support=-3" in msg and "'nope'" in msg


# --- CLI: explain ----------------------------------------------------------------------------


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def test_cli_explain_text(files, by_status, capsys):
    model, bundle = files
    code, out, _ = run(capsys, "explain", model, bundle, "--sample", by_status["solved"])
    assert code == 0
    assert out.startswith("status    solved")
    assert "the robot should:" in out and "Path (one single-interval change per step):" in out


def test_cli_explain_json_is_the_spec_object(files, by_status, capsys, world):
    model, bundle = files
    sid = by_status["no_solution"]
    code, out, _ = run(
        capsys,
        "explain",
        model,
        bundle,
        "--sample",
        sid,
        "--json",
        "--epsilon",
        "0.8",
        "--min-support",
        "3",
        "--target",
        "intention",
    )
    assert code == 0
    obj = json.loads(out)
    assert obj.keys() == SPEC_KEYS
    assert obj["sample_id"] == sid and obj["epsilon"] == 0.8 and obj["min_support"] == 3
    assert obj["target"] == "intention"
    b, m = world
    assert obj == json.loads(
        json.dumps(
            explain_sample(m, b, sid, target="intention", epsilon=0.8, min_support=3).to_dict()
        )
    )
    if obj["status"] == "no_solution":
        assert obj["certificate"] is not None


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--sample", "nope"], "'nope'"),
        (["--sample", "P01_S01", "--epsilon", "1.2"], "epsilon=1.2"),
        (["--sample", "P01_S01", "--min-support", "-1"], "min_support=-1"),
        (
            ["--sample", "P01_S01", "--epsilon", "1.2", "--min-support", "-1"],
            "hint: epsilon is --epsilon, min_support is --min-support on the command line",
        ),
        (["--sample", "nope"], "hint: sample_id is --sample on the command line"),
        (["--sample", "P01_S01", "--target", "surprise"], "'surprise' is not one"),
        (["--sample", "P01_S01", "--target", "surprise"], "hint: target is --target"),
        (["--sample", "P01_S01", "--epsilon", "high"], "invalid float"),
        ([], "--sample"),
    ],
)
def test_cli_explain_bad_input_exits_2(files, capsys, extra, needle):
    model, bundle = files
    code, _, err = run(capsys, "explain", model, bundle, *extra)
    assert code == 2 and needle in err


def test_cli_explain_bad_files_exit_2(files, capsys, tmp_path):
    model, bundle = files
    code, _, err = run(capsys, "explain", tmp_path / "missing.json", bundle, "--sample", "x")
    assert code == 2 and "missing.json" in err
    code, _, err = run(capsys, "explain", model, tmp_path / "nobundle", "--sample", "x")
    assert code == 2 and "error" in err
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    code, _, err = run(capsys, "explain", bad, bundle, "--sample", "x")
    assert code == 2 and "not valid JSON" in err


# --- CLI: render -------------------------------------------------------------------------------


def test_cli_render_html(files, by_status, capsys, tmp_path):
    model, bundle = files
    out = tmp_path / "cf.html"
    code, _, err = run(
        capsys,
        "render",
        model,
        bundle,
        "--sample",
        by_status["solved"],
        "--out",
        out,
        "--view",
        "robot",
    )
    assert code == 0 and out.exists() and out.stat().st_size > 100_000
    html = out.read_text(encoding="utf-8")
    assert "Plotly" in html and "Counterfactual" in html
    assert "wrote" in err and "note:" in err


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--out", "{tmp}/cf.txt"], "unknown extension .txt"),
        (["--out", "{tmp}/no/such/dir/cf.html"], "cannot be written"),
        (["--out", "{tmp}/cf.png", "--frame", "99"], "--frame 99"),
        (["--out", "{tmp}/cf.html", "--view", "sky"], "invalid choice"),
        (["--out", "{tmp}/cf.html", "--follower", "ghost"], "invalid choice"),
    ],
)
def test_cli_render_bad_input_exits_2(files, by_status, capsys, tmp_path, extra, needle):
    model, bundle = files
    extra = [a.replace("{tmp}", str(tmp_path)) for a in extra]
    code, _, err = run(capsys, "render", model, bundle, "--sample", by_status["solved"], *extra)
    assert code == 2 and needle in err
    assert not (tmp_path / "cf.png").exists() and not (tmp_path / "cf.txt").exists()


def test_cli_render_without_a_solution_exits_2(files, by_status, capsys, tmp_path):
    model, bundle = files
    for status in ("no_solution", "already_high"):
        code, _, err = run(
            capsys,
            "render",
            model,
            bundle,
            "--sample",
            by_status[status],
            "--out",
            tmp_path / "cf.html",
        )
        assert code == 2 and f"status {status}" in err and "no counterfactual" in err
    assert not (tmp_path / "cf.html").exists()


def test_cli_render_resimulate_refused_on_a_recorded_bundle(
    world, files, by_status, capsys, tmp_path
):
    import dataclasses

    from causalnav.data.bundle import write_bundle
    from causalnav.data.format import Bundle

    bundle, _ = world
    recorded = Bundle(
        meta=dataclasses.replace(bundle.meta, provenance={}),
        episodes=bundle.episodes,
        maps=bundle.maps,
        source="recorded",
    )
    path = write_bundle(recorded, tmp_path / "recorded")
    code, _, err = run(
        capsys,
        "render",
        files[0],
        path,
        "--sample",
        by_status["solved"],
        "--out",
        tmp_path / "cf.html",
        "--follower",
        "resimulate",
    )
    assert code == 2 and "simulated bundle" in err
    code, _, err = run(
        capsys,
        "render",
        files[0],
        files[1],
        "--sample",
        by_status["solved"],
        "--out",
        tmp_path / "cf.html",
        "--follower",
        "resimulate",
    )
    assert code == 0 and "re-simulated" in err


@pytest.mark.parametrize("target", ["competence", "both"])
def test_search_overview_agrees_with_explain_sample(world, target):
    from causalnav.search.explain import search_overview

    bundle, model = world
    ids = bundle.sample_ids[:40]
    table = search_overview(model, bundle, ids, target=target, epsilon=0.8, min_support=2)
    assert list(table["sample_id"]) == ids
    for row in table.itertuples():
        r = explain_sample(
            model, bundle, row.sample_id, target=target, epsilon=0.8, min_support=2
        ).result
        assert row.status == r.status
        assert row.p_start == pytest.approx(r.start_probability, abs=1e-12)
        if r.status == "solved":
            assert row.changes == len(r.path)
            assert row.p_solution == pytest.approx(r.solution_probability, abs=1e-12)
        else:
            assert row.changes is pd.NA


def test_search_overview_names_unknown_ids(world):
    from causalnav.search.explain import search_overview

    with pytest.raises(ConfigError, match="not in the bundle"):
        search_overview(world[1], world[0], ["nope"])
