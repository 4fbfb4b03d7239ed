"""The dashboard through Streamlit's AppTest: every page opens, the Explain page follows its
sliders and buttons, a bad upload is refused without losing the active data, and the URL
restores a view.

The app runs on its default bundle and model (``assets/``, or CAUSALNAV_BUNDLE /
CAUSALNAV_MODEL as ``ui.py`` reads them). Expected outcomes are never hard-coded: they come
from the library (:func:`causalnav.search.explain.explain_sample`) on that same pair.
"""

from __future__ import annotations

import io
import json
import re
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import TINY_META, make_episodes
from streamlit.testing.v1 import AppTest

ROOT = Path(__file__).resolve().parents[1]
APP = str(ROOT / "app.py")
TITLES = {
    "overview": "causalnav",
    "data": "Data",
    "model": "The causal model",
    "clusters": "Intervals and clusters",
    "explain": "Explain a low prediction",
    "counterfactual": "Counterfactual behaviour",
    "timeline": "Timeline",
    "evaluation": "Evaluation",
}
PAGES = list(TITLES)


def page_file(page: str) -> str | None:
    """``pages/<Page>.py`` relative to app.py (``ui.PAGES``); None: the default page."""
    if page == "overview":
        return None
    [path] = [
        p
        for p in (ROOT / "pages").glob("*.py")
        if re.fullmatch(rf"(\d+_)?{page}", p.stem, flags=re.IGNORECASE)
    ]
    return f"pages/{path.name}"


@pytest.fixture(scope="session")
def app_data():
    """``(bundle, model)`` the app opens on, loaded in this process too."""
    import causalnav

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    import ui

    return causalnav.load_bundle(ui.DEFAULT_BUNDLE), causalnav.load_model(ui.DEFAULT_MODEL)


def open_page(page: str, **query: str) -> AppTest:
    """Run the app on ``page`` (with URL query parameters), as a fresh browser tab would."""
    at = AppTest.from_file(APP, default_timeout=30)
    at.query_params.update(query)
    at.run()
    if page_file(page):
        at.switch_page(page_file(page)).run()
    assert not at.exception, [e.value for e in at.exception]
    return at


def explain(app_data, sample, eps, m, target="competence", mode="realisable"):
    from causalnav.search.explain import explain_sample

    bundle, model = app_data
    return explain_sample(
        model, bundle, sample, target=target, epsilon=eps, min_support=m, mode=mode
    )


def outcome(exp) -> tuple:
    return exp.status, len(exp.result.path)


def shown(at: AppTest) -> dict:
    """What the Explain page shows as its result: the alert text and the four metrics."""
    alerts = [
        a.value
        for kind in ("success", "info", "warning")
        for a in getattr(at, kind)
        if a.value.startswith("**")
    ]
    assert len(alerts) == 1, alerts
    return {"alert": alerts[0], **{k.label: k.value for k in at.metric}}


def assert_shows(at: AppTest, exp) -> None:
    view = shown(at)
    assert all(w.removeprefix("- ") in view["alert"] for w in exp.words), view["alert"]
    assert view["changes"] == str(len(exp.result.path))
    label = "behaviours expanded" if exp.mode == "realisable" else "states expanded"
    assert view[label] == str(exp.result.expanded)
    p = exp.result.realised_probability
    assert view["P(trajectory)"] == ("–" if p is None else f"{p:.2f}")


def find(app_data, samples, pairs):
    """The first ``(sample, a, b)`` over ``pairs`` of (eps, m) settings whose outcomes differ."""
    for sample in samples:
        for a, b in pairs:
            ea, eb = explain(app_data, sample, *a), explain(app_data, sample, *b)
            if outcome(ea) != outcome(eb):
                return sample, (a, ea), (b, eb)
    pytest.fail(f"no sample among {len(samples)} changes its outcome over {pairs}")


@pytest.fixture(scope="module")
def explain_options(app_data):
    """The samples the Explain page lists by default (held-out, predicted low)."""
    return list(open_page("explain").selectbox(key="w_sample").options)


@pytest.fixture(scope="module")
def solved(app_data, explain_options):
    """A listed sample with a multi-step solution at some ε, m: ``(sample, eps, m, exp)``."""
    for m in (5, 2, 0):
        for eps in (0.9, 0.7):
            for sample in explain_options:
                exp = explain(app_data, sample, eps, m)
                if exp.status == "solved" and len(exp.result.path) >= 2:
                    return sample, eps, m, exp
    pytest.fail("no listed sample has a multi-step solution")


# --- every page -----------------------------------------------------------------------------


@pytest.mark.parametrize("page", PAGES)
def test_page_opens_on_the_default(app_data, page):
    at = open_page(page)
    assert [t.value for t in at.title] == [TITLES[page]]
    assert not at.error, [e.value for e in at.error]
    # through app.py (ui.page_start): its sidebar note of what is loaded, once
    assert len([c for c in at.sidebar.caption if "**Model:**" in c.value]) == 1
    if page not in ("evaluation", "counterfactual"):  # those two may show a note instead
        assert at.get("plotly_chart"), "no figure"


def test_every_page_file_is_named_after_its_url_path():
    """Streamlit 1.68 shows "Page not found" on a direct link to a page whose ``pages/`` file
    is named otherwise than its URL path (tests/e2e checks the links themselves)."""
    import ui

    files = sorted(p.name for p in (ROOT / "pages").glob("*.py"))
    assert files == sorted(Path(path).name for path, *_ in ui.PAGES)
    for path, title, _, url in ui.PAGES:
        assert Path(path).parent.name == "pages"
        assert Path(path).stem == (url or title), (path, url)


# --- Explain follows its widgets ------------------------------------------------------------


def test_explain_follows_epsilon(app_data, explain_options):
    pairs = [((0.9, m), (low, m)) for m in (5, 2, 0) for low in (0.8, 0.7, 0.6, 0.5)]
    sample, (a, ea), (b, eb) = find(app_data, explain_options, pairs)
    at = open_page("explain")
    at.selectbox(key="w_sample").set_value(sample)
    at.slider(key="w_m").set_value(a[1])
    at.slider(key="w_eps").set_value(a[0]).run()
    assert_shows(at, ea)
    at.slider(key="w_eps").set_value(b[0]).run()
    assert not at.exception
    assert_shows(at, eb)
    assert at.query_params["eps"] == str(b[0]) and at.query_params["sample"] == sample


def test_explain_follows_min_support(app_data, explain_options):
    pairs = [((eps, 0), (eps, high)) for eps in (0.9, 0.7) for high in (5, 20, 50)]
    sample, (a, ea), (b, eb) = find(app_data, explain_options, pairs)
    at = open_page("explain", sample=sample, eps=str(a[0]), m=str(a[1]))
    assert_shows(at, ea)
    at.slider(key="w_m").set_value(b[1]).run()
    assert_shows(at, eb)
    assert at.query_params["m"] == str(b[1])


def test_step_buttons_move_through_the_trace(app_data, solved):
    sample, eps, m, exp = solved
    n = len(exp.result.trace)
    at = open_page("explain", sample=sample, eps=str(eps), m=str(m))
    assert at.slider(key="w_step").value == n  # opens on the finished search
    at.button(key="step_first").click().run()
    assert at.slider(key="w_step").value == 0
    at.button(key="step_next").click().run()
    at.button(key="step_next").click().run()
    assert at.slider(key="w_step").value == 2
    assert any(md.value.startswith("**Event 2:**") for md in at.markdown)
    at.button(key="step_back").click().run()
    assert at.slider(key="w_step").value == 1 and at.query_params["step"] == "1"
    at.button(key="step_last").click().run()
    assert at.slider(key="w_step").value == n


# --- URL state ------------------------------------------------------------------------------


def test_url_restores_the_explain_view(app_data, solved, explain_options):
    sample, eps, m, exp = solved
    step = len(exp.result.trace) // 2
    at = open_page(
        "explain", sample=sample, eps=str(eps), m=str(m), step=str(step), target="competence"
    )
    assert at.selectbox(key="w_sample").value == sample
    assert at.slider(key="w_eps").value == pytest.approx(eps)
    assert at.slider(key="w_m").value == m
    assert at.slider(key="w_step").value == step
    assert_shows(at, exp)
    assert any(md.value.startswith(f"**Event {step}:**") for md in at.markdown)


@pytest.mark.parametrize("target", ["intention", "both"])
def test_url_target_is_honoured_on_load(app_data, target):
    """``?target=`` selects the target before the first run: the control shows it, the URL
    keeps it, and the result is that target's search (not competence's, which words a
    sample predicted low on both differently)."""
    bundle, model = app_data
    pred = model.predict(bundle).set_index("sample_id")
    sample = next(
        s
        for s in model.test_ids_
        if pred.loc[s, ["competence_pred", "intention_pred"]].eq(0).all()
        and explain(app_data, s, 0.9, 5, target=target).words != explain(app_data, s, 0.9, 5).words
    )
    at = open_page("explain", sample=sample, target=target)
    assert at.segmented_control(key="w_target").value == target
    assert at.query_params["target"] == target
    assert at.selectbox(key="w_sample").value == sample
    assert_shows(at, explain(app_data, sample, 0.9, 5, target=target))


def test_url_sample_outside_the_filter_is_still_shown(app_data, explain_options):
    bundle, _ = app_data
    outside = next(s for s in bundle.sample_ids if s not in set(explain_options))
    at = open_page("explain", sample=outside)
    assert at.selectbox(key="w_sample").value == outside
    assert_shows(at, explain(app_data, outside, 0.9, 5))


def test_bad_url_values_fall_back_to_defaults(app_data):
    at = open_page("explain", sample="no-such-sample", eps="high", m="-3", step="x")
    assert at.slider(key="w_eps").value == pytest.approx(0.9)
    assert at.slider(key="w_m").value == 5
    assert at.selectbox(key="w_sample").value == at.selectbox(key="w_sample").options[0]


def test_counterfactual_url_carries_the_search_settings(app_data, solved):
    sample, eps, m, exp = solved
    at = open_page("counterfactual", sample=sample, eps=str(eps), m=str(m))
    assert at.query_params["eps"] == str(eps) and at.query_params["m"] == str(m)
    assert any(f"ε = {eps:g}, m = {m}, **realisable** search" in c.value for c in at.caption)
    spec = at.get("plotly_chart")[0].proto.spec
    assert len(json.loads(spec)["frames"]) > 1  # the animation


@pytest.mark.parametrize("mode", ["realisable", "paper"])
def test_counterfactual_shows_the_p_of_the_shown_trajectory(app_data, mode):
    """The P beside the animation is the one its trajectory re-encodes to, in both modes."""
    from causalnav.search.synthesis import synthesize

    bundle, model = app_data
    sample = next(
        s
        for s in model.test_ids_
        if explain(app_data, s, 0.9, 5, mode=mode).status == "solved"
        and (mode == "realisable" or not _valid(explain(app_data, s, 0.9, 5, mode=mode).result))
    )
    exp = explain(app_data, sample, 0.9, 5, mode=mode)
    cf = synthesize(model, bundle, sample, exp.result)
    at = open_page("counterfactual", sample=sample, mode=mode)
    metrics = {k.label: k.value for k in at.metric}
    assert metrics["P(competence) counterfactual"] == f"{cf.realised_probability:.2f}"
    assert metrics["support of that state"] == str(cf.realised_support)
    spec = json.loads(at.get("plotly_chart")[0].proto.spec)
    titles = " ".join(a["text"] for a in spec["layout"]["annotations"])
    assert f"realised P(competence high) = {cf.realised_probability:.2f}" in titles
    if mode == "paper":  # a paper solution whose trajectory misses: said, not hidden
        assert at.warning and "lands in a state with P" in at.warning[0].value
    else:
        assert cf.realised_probability > 0.9 and not at.warning


def _valid(r) -> bool:
    return r.realised_probability > r.epsilon and r.realised_support > r.min_support


def test_explain_shows_both_modes_and_follows_the_mode_in_the_url(app_data, solved):
    sample, eps, m, _ = solved
    at = open_page("explain", sample=sample, eps=str(eps), m=str(m), mode="paper")
    assert at.query_params["mode"] == "paper"
    assert_shows(at, explain(app_data, sample, eps, m, mode="paper"))
    table = at.table[0].value  # the two modes side by side
    assert list(table["mode"]) == ["realisable", "paper"]
    real = explain(app_data, sample, eps, m)
    assert table.iloc[0]["status"] == real.status
    if real.status == "solved":
        assert float(table.iloc[0]["P trajectory"]) == pytest.approx(
            real.result.realised_probability
        )
        assert bool(table.iloc[0]["valid (P > ε, support > m)"])


# --- uploads --------------------------------------------------------------------------------


def _zip(episodes) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("mine/dataset.yaml", yaml.safe_dump(TINY_META, sort_keys=False))
        z.writestr("mine/episodes.csv", episodes.to_csv(index=False))
    return buf.getvalue()


def test_bad_upload_lists_problems_and_keeps_the_active_data(app_data):
    default_name = app_data[0].meta.name
    bad = make_episodes().drop(columns=["robot_y"])
    bad["competence"] = bad["competence"].astype(object)
    bad.loc[3, "competence"] = "high"

    at = open_page("data")
    assert at.subheader[0].value == default_name
    at.file_uploader(key="bundle_upload").set_value(("broken.zip", _zip(bad), "application/zip"))
    at.run()
    assert not at.exception
    [err] = at.error
    assert "missing required column 'robot_y'" in err.value
    assert "rating 'high' is not a number" in err.value
    assert "stays active" in err.value
    assert at.subheader[0].value == default_name  # the summary still shows the old bundle

    # a good upload becomes active; a bad one after it keeps it
    at.file_uploader(key="bundle_upload").set_value(
        ("tiny.zip", _zip(make_episodes()), "application/zip")
    )
    at.run()
    assert not at.error and at.subheader[0].value == TINY_META["name"]
    at.file_uploader(key="bundle_upload").set_value(("broken.zip", _zip(bad), "application/zip"))
    at.run()
    assert len(at.error) == 1 and at.subheader[0].value == TINY_META["name"]
    assert "tiny.zip" in at.sidebar.caption[0].value


def _model_label(at: AppTest) -> str:
    return at.sidebar.caption[0].value.split("**Model:**")[1].strip()


def test_train_from_the_data_page_and_refuse_an_impossible_setting(app_data):
    at = open_page("data")
    before = _model_label(at)
    # a cyclic structure is refused with the reason; the previous model stays
    from causalnav.model.structure import DEFAULT_STRUCTURE_TEXT

    at.text_area[0].set_value(DEFAULT_STRUCTURE_TEXT + "\ncompetence -> initial_robot_rotation\n")
    [train] = [b for b in at.button if b.label == "Train"]
    train.click().run()
    assert not at.exception
    assert any("cycle" in e.value for e in at.error), [e.value for e in at.error]
    assert _model_label(at) == before
    # fewer position clusters train a new model, which becomes the active one
    at = open_page("data")
    at.number_input(key="bins_robot_pos_change").set_value(6)
    [train] = [b for b in at.button if b.label == "Train"]
    train.click().run()
    assert not at.exception and not at.error
    assert "trained on" in _model_label(at)
    at.switch_page(page_file("clusters")).run()
    assert not at.exception
    assert at.get("plotly_chart")  # the clusters page draws the new model's 6 clusters


def test_a_hand_edited_model_upload_is_refused_and_the_model_kept(app_data):
    text = (ROOT / "assets" / "robot_following_sim.model.json").read_text()
    edited = text.replace('"n_steps": 8', '"n_steps": 9', 1)
    assert edited != text
    at = open_page("data")
    before = _model_label(at)
    at.file_uploader(key="model_upload").set_value(
        ("edited.json", edited.encode(), "application/json")
    )
    at.run()
    assert not at.exception
    [err] = at.error
    assert "content-hash" in err.value and "stays active" in err.value
    assert _model_label(at) == before


def test_a_model_upload_is_loaded_once_not_on_every_rerun(app_data, monkeypatch):
    """A refused model file is not parsed again when the page reruns (its message still
    shows), nor is an accepted one."""
    import causalnav

    calls = []
    real = causalnav.load_model

    def counting(data, **kwargs):
        calls.append(kwargs.get("name"))
        return real(data, **kwargs)

    monkeypatch.setattr(causalnav, "load_model", counting)  # the Data page imports it per run
    text = (ROOT / "assets" / "robot_following_sim.model.json").read_text()
    edited = text.replace('"n_steps": 8', '"n_steps": 9', 1)
    at = open_page("data")
    before = _model_label(at)
    at.file_uploader(key="model_upload").set_value(
        ("edited.json", edited.encode(), "application/json")
    ).run()
    [err] = at.error
    assert "content-hash" in err.value and calls == ["edited.json"]
    at.run()  # a rerun, as any widget makes
    assert [e.value for e in at.error] == [err.value]
    assert calls == ["edited.json"] and _model_label(at) == before
    at.file_uploader(key="model_upload").set_value(
        ("good.json", text.encode(), "application/json")
    ).run()
    assert not at.exception and not at.error and _model_label(at) == "good.json"
    at.run()
    assert calls == ["edited.json", "good.json"] and _model_label(at) == "good.json"


@pytest.mark.parametrize("last", ["accepted", "refused"])
def test_use_the_bundled_default_with_an_upload_still_in_the_uploader(app_data, last):
    """The button makes the default bundle and model active while the uploaded files still
    sit in their uploaders; they are not loaded again (nor a refusal shown again) on the next
    reruns, and only a new upload loads."""
    default_name = app_data[0].meta.name
    tiny = ("tiny.zip", _zip(make_episodes()), "application/zip")
    model_text = (ROOT / "assets" / "robot_following_sim.model.json").read_bytes()
    at = open_page("data")
    at.file_uploader(key="bundle_upload").set_value(tiny).run()
    [reset] = [b for b in at.button if b.label == "Use the bundled default"]
    assert not reset.disabled  # in the run that loads the upload already
    at.file_uploader(key="model_upload").set_value(
        ("good.json", model_text, "application/json")
    ).run()
    assert not at.exception and not at.error
    assert at.subheader[0].value == TINY_META["name"] and _model_label(at) == "good.json"
    if last == "refused":
        bad = make_episodes().drop(columns=["robot_y"])
        at.file_uploader(key="bundle_upload").set_value(
            ("broken.zip", _zip(bad), "application/zip")
        ).run()
        assert len(at.error) == 1 and at.subheader[0].value == TINY_META["name"]

    [reset] = [b for b in at.button if b.label == "Use the bundled default"]
    reset.click().run()
    assert any("bundled default" in s.value for s in at.success), [s.value for s in at.success]
    for _ in range(2):  # the run the button makes, then one more rerun
        assert not at.exception and not at.error, [e.value for e in at.error]
        assert at.subheader[0].value == default_name
        assert "**Data:** bundled default" in at.sidebar.caption[0].value
        assert _model_label(at) == "bundled default"
        assert not any("tiny.zip" in s.value for s in at.success)
        assert [
            u.value for u in at.file_uploader if u.key in ("bundle_upload_1", "model_upload_1")
        ] == [None] * 2
        at.run()
    # the same file uploaded again is a new upload: it loads
    at.file_uploader(key="bundle_upload_1").set_value(tiny).run()
    assert not at.exception and not at.error
    assert at.subheader[0].value == TINY_META["name"]
    assert any("Loaded tiny.zip" in s.value for s in at.success)


# --- ui.bind / ui.commit --------------------------------------------------------------------


def _bind_script(root: str, parse_int: bool) -> None:
    import sys

    if root not in sys.path:
        sys.path.insert(0, root)
    import streamlit as st

    import ui

    parse = int if parse_int else str
    key = ui.bind("n", 3, parse, lambda v: v in (1, 2, 3, 4))
    if st.session_state.get("draw", True):
        st.selectbox("n", [1, 2, 3, 4], key=key, on_change=ui.commit, args=("n",))
    ui.commit("n")
    st.markdown(f"canonical={ui.get('n')!r}")


def _bind_app(**query) -> AppTest:
    at = AppTest.from_function(_bind_script, args=(str(ROOT), True), default_timeout=30)
    at.query_params.update(query)
    return at.run()


@pytest.mark.parametrize(
    "query,expected", [({}, 3), ({"n": "2"}, 2), ({"n": "9"}, 3), ({"n": "two"}, 3)]
)
def test_bind_takes_a_valid_url_value_once(app_data, query, expected):
    at = _bind_app(**query)
    assert not at.exception
    assert at.markdown[0].value == f"canonical={expected!r}"
    assert at.query_params["n"] == str(expected)  # commit writes it back


def test_commit_keeps_the_value_while_the_widget_is_not_drawn(app_data):
    at = _bind_app(n="2")
    at.selectbox(key="w_n").set_value(4).run()
    assert at.markdown[0].value == "canonical=4" and at.query_params["n"] == "4"
    at.session_state["draw"] = False  # another page: the widget (and its state) is gone
    at.run()
    assert at.markdown[0].value == "canonical=4" and at.query_params["n"] == "4"
    at.session_state["draw"] = True
    at.run()
    assert at.selectbox(key="w_n").value == 4


# --- what-if editor, frozen variables, alternatives (Explain) ------------------------------


def test_what_if_editor_updates_p_and_support(app_data, solved):
    from causalnav.search.trajectory import search_space
    from causalnav.search.whatif import evaluate_state

    bundle, model = app_data
    sample, eps, m, exp = solved
    at = open_page("explain", sample=sample, eps=str(eps), m=str(m), panel="whatif")
    both = search_space(model, "both")
    state = {v: exp.start[v] for v in both.variables}

    def shown_state():
        return {k.label: k.value for k in at.metric}

    first = evaluate_state(both, state)
    assert (
        shown_state()["P(competence) of this state"] == f"{first.probabilities['competence']:.2f}"
    )
    # set the position interval by hand: P and support follow the library's answer
    v = "robot_pos_change"
    new = (state[v] + 3) % model.cardinality_[v]
    at.select_slider(key=f"w_wi_{v}").set_value(new).run()
    state[v] = new
    e = evaluate_state(both, state)
    got = shown_state()
    assert got["P(competence) of this state"] == f"{e.probabilities['competence']:.2f}"
    assert got["P(intention) of this state"] == f"{e.probabilities['intention']:.2f}"
    assert got["support of this state"] == str(e.support)
    assert at.query_params[f"wi_{v}"] == str(new)
    # and the trajectory that follows it is judged by the state it lands in
    from causalnav.search.explain import try_state

    cf = try_state(model, bundle, sample, state)["trajectory"]
    assert any(
        f"P(competence) = {cf.realised_probability:.2f}, support {cf.realised_support}" in md.value
        for md in at.markdown
    )
    # reset brings the sample back
    at.button(key="wi_reset").click().run()
    assert at.select_slider(key=f"w_wi_{v}").value == exp.start[v]


def test_frozen_variable_never_changes_in_any_listed_solution(app_data, solved):
    from causalnav.search.explain import alternatives

    bundle, model = app_data
    sample, eps, m, _ = solved
    v = "robot_rotation_change"
    at = open_page("explain", sample=sample, eps=str(eps), m=str(m), freeze=v, panel="alternatives")
    assert at.multiselect(key="w_freeze").value == [v]
    assert at.query_params["freeze"] == v
    from causalnav.search.explain import explain_sample

    frozen = explain_sample(model, bundle, sample, epsilon=eps, min_support=m, immutable=(v,))
    assert_shows(at, frozen)
    assert all(s.variable != v for s in frozen.result.path)
    tables = [d.value for d in at.dataframe if "mean_m" in d.value.columns]
    if frozen.status == "solved":
        [shown_alts] = tables
        assert list(shown_alts["changes"]) == list(alternatives(model, bundle, frozen)["changes"])
        changed = [part.split(" ")[0] for c in shown_alts["changes"] for part in c.split(", ")]
        assert "rotation" not in changed  # the frozen rotation cluster never moves


def test_alternatives_list_matches_the_library(app_data, solved):
    from causalnav.search.explain import alternatives

    bundle, model = app_data
    sample, eps, m, exp = solved
    at = open_page("explain", sample=sample, eps=str(eps), m=str(m))
    assert not [d for d in at.dataframe if "mean_m" in d.value.columns]  # another panel
    at.segmented_control(key="w_panel").set_value("alternatives").run()
    assert at.query_params["panel"] == "alternatives"
    [table] = [d.value for d in at.dataframe if "mean_m" in d.value.columns]
    expected = alternatives(model, bundle, exp)
    assert len(table) == len(expected) >= 1
    assert list(table["changes"]) == list(expected["changes"])
    assert table["p_realised"].tolist() == pytest.approx(expected["p_realised"].tolist())


def test_sensitivity_panel_shows_the_tornado_of_the_sample(app_data, solved):
    from causalnav.search.trajectory import search_space
    from causalnav.search.whatif import sensitivity

    _, model = app_data
    sample, eps, m, exp = solved
    at = open_page("explain", sample=sample, eps=str(eps), m=str(m), panel="sensitivity")
    spec = json.loads(at.get("plotly_chart")[0].proto.spec)
    space = search_space(model, "competence")
    sens = sensitivity(space, {v: exp.start[v] for v in space.variables}, "competence")
    bar = next(t for t in spec["data"] if t["name"] == "range")
    assert bar["y"][-1] == sens.ranked()[0]
    assert bar["base"][-1] == pytest.approx(sens.low(sens.ranked()[0]))


def test_non_default_url_values_reach_both_pages(app_data):
    at = open_page("explain", eps="0.75", m="3")
    assert at.slider(key="w_eps").value == pytest.approx(0.75)
    assert at.slider(key="w_m").value == 3
    cf = open_page("counterfactual", eps="0.75", m="3", mode="paper")
    assert any("ε = 0.75, m = 3, **paper** search" in c.value for c in cf.caption)


# --- hostile uploads and bad model files (every case of tests/test_hostile.py) --------------


def _upload_each(cases) -> list:
    """Each case's zip through the Data page's upload, one session: per case, what the page
    shows (exceptions, errors, the data set's name, the sidebar's caption)."""
    import os

    at = open_page("data")
    shown = []
    for case_id, build, env, key in cases:
        saved = {name: os.environ.get(name) for name in env}
        os.environ.update(env)
        try:
            at.file_uploader(key="bundle_upload").set_value(
                (f"{case_id}.zip", build(), "application/zip")
            )
            at.run()
        finally:
            for name, value in saved.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value
        shown.append(
            (
                case_id,
                key,
                [e.value for e in at.exception],
                [e.value for e in at.error],
                at.subheader[0].value,
                at.sidebar.caption[0].value,
            )
        )
    return shown


def test_hostile_uploads_are_refused_with_the_limit_and_the_data_kept(app_data):
    """Each hostile kind and each limit through the Data page's upload: the error names the
    limit's environment variable, the previous (default) data stays active. The session
    runs in a forked child with a memory cap and a time limit (tests/capped.py): a lost
    limit fails here instead of inflating a bomb in the test process."""
    from capped import capped
    from test_hostile import CASES, LIMITS

    default_name = app_data[0].meta.name
    shown = capped(_upload_each, CASES, seconds=120.0)
    assert [c[0] for c in shown] == [c[0] for c in CASES]
    for case_id, key, exceptions, errors, subheader, caption in shown:
        assert not exceptions, (case_id, exceptions)
        [err] = errors
        assert LIMITS[key].env in err and "stays active" in err, (case_id, err)
        assert subheader == default_name, case_id
        assert "bundled default" in caption


@pytest.mark.parametrize(
    "variant", ["tampered", "truncated", "future-version", "nested", "not-utf8"]
)
def test_bad_model_files_are_refused_on_the_data_page(app_data, variant, tmp_path):
    from test_hostile import _model_variants

    path, expect = _model_variants(tmp_path)[variant]
    at = open_page("data")
    before = _model_label(at)
    at.file_uploader(key="model_upload").set_value(
        (path.name, path.read_bytes(), "application/json")
    )
    at.run()
    assert not at.exception
    [err] = at.error
    assert expect in err.value and "stays active" in err.value, err.value
    assert _model_label(at) == before


def test_an_oversized_model_upload_is_refused_with_the_limit(app_data, monkeypatch):
    data = (ROOT / "assets" / "robot_following_sim.model.json").read_bytes()
    at = open_page("data")
    before = _model_label(at)
    monkeypatch.setenv("CAUSALNAV_MAX_MODEL_BYTES", "1000")  # after the default model loaded
    at.file_uploader(key="model_upload").set_value(("big.json", data, "application/json"))
    at.run()
    assert not at.exception
    [err] = at.error
    assert "CAUSALNAV_MAX_MODEL_BYTES" in err.value and "stays active" in err.value
    assert _model_label(at) == before


# --- feasibility (docs/counterfactuals.md, "Feasibility") -----------------------------------


def test_explain_follows_the_feasibility_setting_in_the_url(app_data):
    """P26_S44: every approved behaviour passes too close to a pedestrian, so it is solved
    only without the checks; the page says which check binds."""
    checked = explain_sample_with(app_data, "P26_S44", "all")
    unchecked = explain_sample_with(app_data, "P26_S44", "none")
    assert checked.status == "no_solution" and unchecked.status == "solved"
    at = open_page("explain", sample="P26_S44", feas="all")
    assert_shows(at, checked)
    assert "No feasible behaviour" in shown(at)["alert"]
    assert at.segmented_control(key="w_feas").value == "all"
    at = open_page("explain", sample="P26_S44", feas="none")
    assert_shows(at, unchecked)
    assert at.query_params["feas"] == "none"


def explain_sample_with(app_data, sample, feasibility):
    from causalnav.search.explain import explain_sample

    bundle, model = app_data
    return explain_sample(model, bundle, sample, feasibility=feasibility)


def test_counterfactual_shows_the_checks_the_clearance_and_the_plans(app_data):
    from causalnav.search.synthesis import synthesize

    bundle, model = app_data
    exp = explain_sample_with(app_data, "P10_S43", "all")
    cf = synthesize(model, bundle, "P10_S43", exp)
    at = open_page("counterfactual", sample="P10_S43")
    assert any("passes every check" in s.value for s in at.success)
    charts = [json.loads(c.proto.spec) for c in at.get("plotly_chart")]
    clearance = next(c for c in charts if "Clearance" in c["layout"]["title"]["text"])
    ys = {(tr["name"], tr["xaxis"]): tr["y"] for tr in clearance["data"]}
    table = cf.clearance()
    got = ys[("counterfactual", "x2")]  # the pedestrians' panel
    if isinstance(got, dict):  # plotly's binary form of a float array
        import base64

        import numpy as np

        got = np.frombuffer(base64.b64decode(got["bdata"]), dtype=got["dtype"])
    want = table["counterfactual_pedestrians"].to_numpy()
    assert len(got) == len(want) and abs(float(got[20]) - float(want[20])) < 1e-9
    labels = [b.label for b in at.get("download_button")]
    assert {"ROS 2 (MCAP)", "ROS 2 (sqlite3)", "ROS 1 bag", "CSV"} <= set(labels)


# --- Timeline -------------------------------------------------------------------------------


def _timeline_of(app_data, participant):
    from causalnav import predict_timeline

    bundle, model = app_data
    tl = predict_timeline(model, bundle, step=1.0)
    return tl.subset(tl.participant_ids == participant)


def _values(array):
    """A plotly JSON array: a list, or plotly's typed form ``{"dtype", "bdata"}``."""
    import base64

    import numpy as np

    if isinstance(array, dict):
        return np.frombuffer(base64.b64decode(array["bdata"]), dtype=array["dtype"]).tolist()
    return list(array)


def test_timeline_charts_the_participant_of_the_url(app_data):
    bundle, _ = app_data
    who = bundle.participant_ids[3]
    at = open_page("timeline", participant=who)
    assert at.selectbox(key="w_participant").value == who
    expected = _timeline_of(app_data, who)
    spec = json.loads(at.get("plotly_chart")[0].proto.spec)
    assert [t["name"] for t in spec["data"][:2]] == ["P(competence)", "P(intention)"]
    assert _values(spec["data"][0]["y"]) == pytest.approx(list(expected.p_competence), abs=1e-12)
    assert _values(spec["data"][0]["x"]) == pytest.approx(8.0 * np.arange(len(expected)))
    assert spec["data"][1]["customdata"][0][0] == expected.window_ids[0]
    metrics = {m.label: m.value for m in at.metric}
    assert metrics["windows"] == str(len(expected))
    # the lowest windows come first, and the window picker offers them in that order
    lowest = sorted(
        range(len(expected)), key=lambda i: (expected.p_competence[i], expected.t_start[i])
    )
    assert at.selectbox(key="tl_window").value == lowest[0]
    shown_table = at.dataframe[0].value
    assert list(shown_table["window"]) == [expected.window_ids[i] for i in lowest[:10]]
    ratings = app_data[1].predict(bundle).set_index("sample_id")["competence_true"]
    assert list(shown_table["rated"]) == [ratings[w] for w in shown_table["window"]]


def test_timeline_opens_a_window_on_the_explain_page(app_data):
    bundle, _ = app_data
    who = bundle.participant_ids[1]
    expected = _timeline_of(app_data, who)
    at = open_page("timeline", participant=who)
    at.selectbox(key="tl_window").set_value(7).run()
    sample = expected.sample_ids[7]
    at.button[0].click().run()
    assert [t.value for t in at.title] == [TITLES["explain"]]
    assert at.selectbox(key="w_sample").value == sample
    assert not at.exception, [e.value for e in at.exception]


def test_timeline_windows_of_long_samples_download_as_a_bundle(app_data):
    """Samples longer than the window get sliding windows; those are not bundle samples,
    so the page says so and offers the window as a one-sample bundle instead."""
    import ui
    from causalnav import load_bundle, predict_timeline

    long_samples = make_episodes(n_frames=101)  # 20 s samples, window_s 8
    at = open_page("data")
    at.file_uploader(key="bundle_upload").set_value(
        ("long.zip", _zip(long_samples), "application/zip")
    )
    at.run()
    assert not at.error
    at.switch_page(page_file("timeline")).run()
    at.slider(key="w_tl_step").set_value(2.0).run()
    assert not at.exception and not at.error
    metrics = {m.label: m.value for m in at.metric}
    assert metrics["runs"] == "2" and metrics["windows"] == str(2 * 7)  # starts 0, 2, ..., 12
    model = app_data[1]
    bundle = load_bundle(_zip(long_samples))
    tl = predict_timeline(model, bundle, step=2.0)
    k = int(np.flatnonzero(tl.sample_ids == "")[0])  # a window inside a sample
    at.selectbox(key="tl_window").set_value(k).run()
    assert any("not a sample of the active bundle" in w.value for w in at.warning)
    assert not at.button  # nothing to open on the Explain page
    # what the download holds: the window, loadable and predicted as on the timeline
    back = load_bundle(ui.bundle_zip(tl.window_bundle(k)))
    assert back.sample_ids == [tl.window_ids[k]]
    assert model.predict(back)["p_competence"].iloc[0] == pytest.approx(
        tl.p_competence[k], abs=1e-12
    )


# --- recordings in on the Data page (docs/recordings.md) ------------------------------------


def _recorded_run(tmp_path, app_data, n: int = 6):
    """A ROS 1 bag of ``n`` default samples written by rosbags, its sheet and mapping."""
    from causalnav.data.recordings.writer import write_samples_bag

    bundle = app_data[0]
    e = bundle.episodes
    ids = e.loc[e.scene_id == "warehouse_a", "sample_id"].unique()[:n]
    sub = e[e.sample_id.isin(ids)].reset_index(drop=True)
    bag = write_samples_bag(sub, tmp_path, "run", "ros1", random_state=0)
    return (
        bag.read_bytes(),
        (tmp_path / "ratings.csv").read_bytes(),
        (tmp_path / "mapping.yaml").read_text(),
        list(ids),
    )


def test_data_page_imports_a_bag_and_uses_it(app_data, tmp_path):
    bag, sheet, mapping, ids = _recorded_run(tmp_path, app_data)
    at = open_page("data")
    default_name = at.subheader[0].value
    at.file_uploader(key="rec_upload").set_value([("run.bag", bag, "application/octet-stream")])
    at.run()
    assert not at.exception and not at.error
    listing = next(df.value for df in at.dataframe if "topic" in df.value.columns)
    assert {"/tf", "/people", "/move_base_simple/goal"} <= set(listing["topic"])
    area = next(t for t in at.text_area if t.label.startswith("Mapping"))
    assert "robot:" in area.value and "/people" in area.value  # the suggested mapping
    area.set_value(mapping)
    at.file_uploader(key="rec_ratings").set_value(("ratings.csv", sheet, "text/csv"))
    at.run()
    at.button(key="rec_import").click().run()
    assert not at.exception and not at.error
    assert any(f"{len(ids)} windows" in s.value for s in at.success)
    assert at.subheader[0].value == default_name  # nothing replaced yet
    at.button(key="rec_use").click().run()
    assert not at.exception
    assert at.subheader[0].value == "example_run"
    assert at.metric[1].value == str(len(ids))  # samples


def test_a_broken_bag_upload_is_refused_and_the_data_kept(app_data, tmp_path):
    bag, *_ = _recorded_run(tmp_path, app_data, n=2)
    at = open_page("data")
    default_name = at.subheader[0].value
    at.file_uploader(key="rec_upload").set_value(
        [("run.bag", bag[: len(bag) // 3], "application/octet-stream")]
    )
    at.run()
    assert not at.exception and at.error
    assert "run.bag" in at.error[0].value
    at.file_uploader(key="rec_upload").set_value(
        [("notes.zip", _zip(make_episodes()), "application/zip")]
    )
    at.run()
    assert not at.exception and "metadata.yaml" in at.error[0].value
    assert at.subheader[0].value == default_name


def test_an_unchecked_counterfactual_is_judged_against_the_bundles_limits(app_data):
    """P26_S44 without checks passes close to a pedestrian: the page says so, with the
    chart's limit lines drawn."""
    at = open_page("counterfactual", sample="P26_S44", feas="none")
    [info] = [i.value for i in at.info if "Not checked by the search" in i.value]
    assert "would fail: passes" in info and "from pedestrian" in info
    charts = [json.loads(c.proto.spec) for c in at.get("plotly_chart")]
    clearance = next(c for c in charts if "Clearance" in c["layout"]["title"]["text"])
    assert any("limit" in a.get("text", "") for a in clearance["layout"]["annotations"])


# --- Model: does the data agree with the DAG? (docs/structure.md) -----------------------------


def _agreement_chart(at: AppTest) -> dict:
    charts = [json.loads(c.proto.spec) for c in at.get("plotly_chart")]
    [chart] = [c for c in charts if "agreement" in c["layout"].get("meta", {})]
    return chart


def test_model_page_draws_the_stored_structure_report(app_data):
    import ui
    from causalnav.evaluation.structure import StructureReport
    from causalnav.figures.structure import structure_agreement_figure

    report = StructureReport.from_json(ui.DEFAULT_STRUCTURE_REPORT)
    at = open_page("model")
    assert not at.error, [e.value for e in at.error]
    expected = structure_agreement_figure(report).layout.meta["agreement"]
    assert _agreement_chart(at)["layout"]["meta"]["agreement"] == expected
    text = " ".join(m.value for m in at.markdown)
    assert f"{len(report.rejected)} of {len(report.tests)} implied independencies" in text
    tables = [d.value for d in at.dataframe]
    assert any(
        list(t.columns[:2]) == ["statement", "G"] and len(t) == len(report.tests) for t in tables
    )
    assert "structure_run" not in [b.key for b in at.button]


def test_model_page_computes_the_report_for_other_data_on_demand(app_data):
    import ui
    from causalnav.data.simulate import simulate_bundle
    from causalnav.model.causal_model import CausalModel

    bundle = simulate_bundle(6, 40, random_state=1)
    model = CausalModel(test_size=20).fit(bundle)
    at = AppTest.from_file(APP, default_timeout=60)
    at.session_state["active"] = ui.Active(bundle, model, "small", "small", "small", "small")
    at.run()
    at.switch_page(page_file("model")).run()
    assert not at.exception, [e.value for e in at.exception]
    assert any("No stored report" in i.value for i in at.info)
    assert not [
        c
        for c in at.get("plotly_chart")
        if "agreement" in json.loads(c.proto.spec)["layout"].get("meta", {})
    ]
    at.select_slider(key="structure_bootstrap").set_value(20).run()
    at.button(key="structure_run").click().run()
    assert not at.exception and not at.error, [e.value for e in at.error]
    from causalnav.evaluation.structure import check_structure
    from causalnav.figures.structure import structure_agreement_figure

    expected = check_structure(
        bundle,
        structure=model.structure_,
        bins=dict(model.discretizer_.bins_),
        n_bootstrap=20,
        test_size=20,
        progress=False,
    )
    meta = _agreement_chart(at)["layout"]["meta"]["agreement"]
    assert meta == structure_agreement_figure(expected).layout.meta["agreement"]
    text = " ".join(m.value for m in at.markdown)
    assert f"{len(expected.rejected)} of {len(expected.tests)} implied independencies" in text


# --- integers print as integers ------------------------------------------------------------

#: Float columns whose values may happen to be whole numbers (seconds on the Timeline).
_FLOAT_BY_MEANING = {"t_start", "t_end"}


def _tables(at: AppTest) -> list:
    return [el.value for kind in ("dataframe", "table") for el in at.get(kind)]


def _whole_float_columns(table) -> list:
    """Float columns whose every present value is a whole number: a count that would print
    as ``8.0000`` (a count with gaps belongs in the nullable ``Int64``)."""
    out = []
    for name in table.columns:
        col = table[name]
        if name in _FLOAT_BY_MEANING or col.dtype.kind != "f":
            continue
        values = col.dropna()
        if len(values) and (values == values.round()).all():
            out.append(name)
    return out


def test_whole_float_columns_detects_a_float_count():
    import pandas as pd

    assert _whole_float_columns(pd.DataFrame({"n": [8.0, float("nan")], "p": [0.5, 1.0]})) == ["n"]


@pytest.mark.parametrize(
    "page, query",
    [
        *[(p, {}) for p in PAGES],
        ("explain", {"panel": "alternatives"}),
        ("explain", {"panel": "steps"}),
    ],
)
def test_every_table_prints_counts_as_integers(app_data, solved, page, query):
    sample, eps, m, _ = solved
    if page == "explain":
        query = {"sample": sample, "eps": str(eps), "m": str(m), **query}
    at = open_page(page, **query)
    if page == "explain" and query.get("panel") == "steps":
        at.toggle(key="show_trace").set_value(True).run()
    tables = _tables(at)
    if page == "explain":
        assert len(tables) >= 2  # the list and "Both searches" at least
    for table in tables:
        assert not _whole_float_columns(table), (page, list(table.columns))


def test_both_searches_table_shows_the_number_of_changes(app_data, solved):
    sample, eps, m, exp = solved
    at = open_page("explain", sample=sample, eps=str(eps), m=str(m))
    [both] = [t.value for t in at.table if "P trajectory" in t.value.columns]
    real = both[both["mode"] == "realisable"].iloc[0]
    assert both["changes"].dtype.kind in "iu" or str(both["changes"].dtype) == "Int64"
    assert real["changes"] == len(exp.result.path)
    assert real["support"] == exp.result.realised_support


def test_evaluation_table_2_shows_the_papers_row_beside_ours(app_data):
    import ui
    from causalnav.evaluation.result import EvaluationResult

    at = open_page("evaluation")
    [tbl2] = [t for t in _tables(at) if "f1" in t.columns]
    ours = EvaluationResult.from_dict(json.loads(ui.DEFAULT_REPORT.read_text()))
    expected_ours = ours.summary_frame()
    paper = tbl2[tbl2["method"].str.endswith("paper (SEAN TOGETHER)")]
    assert len(tbl2) == len(expected_ours) + len(paper)
    mine = tbl2.drop(paper.index).reset_index(drop=True)
    assert mine.equals(expected_ours)
    got = {(r.target, r.method.split(",")[0]): r.f1 for r in paper.itertuples()}
    assert got == {
        ("competence", "Causal (CBN)"): "0.777",
        ("intention", "Causal (CBN)"): "0.751",
        ("competence", "RF"): "0.73",
        ("intention", "RF"): "0.707",
    }
    assert (paper[["accuracy", "precision", "recall"]] == "–").all().all()
    assert any("paper (SEAN TOGETHER)" in c.value for c in at.caption)


def test_cached_calls_name_their_arguments(monkeypatch):
    """ui.cache_resource calls st.cache_resource's function with every argument by name:
    the same cache entry as by position, and no inspect.signature per positional argument
    (Streamlit's _get_positional_arg_name), which a profile of 8 sessions found per run."""
    monkeypatch.syspath_prepend(str(ROOT))  # ui.py sits at the repository root
    import streamlit.runtime.caching.cache_utils as cache_utils

    import ui

    def by_position(*_):
        raise AssertionError("a cached call passed an argument by position")

    monkeypatch.setattr(cache_utils, "_get_positional_arg_name", by_position)
    calls = []

    @ui.cache_resource(max_entries=4, show_spinner=False)
    def add(a, b, _c=None):
        calls.append((a, b))
        return a + b

    assert add(1, 2) == add(a=1, b=2) == add(1, b=2) == 3 and calls == [(1, 2)]
    assert add(2, 2, object()) == 4 and calls == [(1, 2), (2, 2)]
    add.clear()
    assert add(1, 2) == 3 and len(calls) == 3
    with pytest.raises(TypeError, match="needs a name"):
        ui.cache_resource()(lambda *values: values)


def test_a_chart_figure_is_its_figure_without_the_copy_per_run(monkeypatch):
    """ui._ChartFigure answers st.plotly_chart's to_dict() from one copy: the same JSON as
    the figure, the same dict object on every call (no deep copy per run), and the figure
    itself still gives a fresh dict for exports to change."""
    import plotly.graph_objects as go
    import plotly.io as pio

    monkeypatch.syspath_prepend(str(ROOT))
    import ui

    fig = go.Figure(
        go.Scatter(x=[0, 1], y=[1, 0], mode="lines"),
        frames=[go.Frame(data=[go.Scatter(x=[1, 2])], name="1")],
    )
    chart = ui._ChartFigure(fig)
    assert pio.to_json(chart, validate=False) == pio.to_json(fig, validate=False)
    assert chart.to_dict() is chart.to_dict()
    exported = fig.to_dict()
    exported["layout"]["width"] = 99  # what an export may do to its own copy
    assert "width" not in chart.to_dict()["layout"] and fig.to_dict() is not exported
