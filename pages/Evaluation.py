"""Evaluation: paper Tbl. 2 (CBN vs Random Forest, leave-one-participant-out), the
simulated user study and the counterfactual quality report."""

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import streamlit as st

import ui
from causalnav import CausalNavError, figures
from causalnav.evaluation.cf_quality import CFQualityReport, counterfactual_quality
from causalnav.evaluation.result import EvaluationResult
from causalnav.evaluation.study import StudyResult

ui.page_start()  # through app.py's navigation (see ui.page_start)

st.title("Evaluation")
a = ui.active()


def _stored_report(
    path: Path,
    from_dict: Callable[[dict], Any],
    show: Callable[[Any], None],
    missing: str,
    note: str = "",
) -> None:
    """Show the report stored at ``path`` (``show(from_dict(its JSON))``) and ``note`` below
    it. Stored reports are of the bundled default data: for other data, or without the
    file, ``missing`` (st.info); a damaged file shows its reason (st.error)."""
    if a.bundle_key != "default" or not path.exists():
        st.info(missing)
        return
    try:
        report = from_dict(json.loads(path.read_text()))
    except (CausalNavError, ValueError) as err:
        st.error(str(err))
    else:
        show(report)
    if note:
        st.caption(note)


def _computed_report(
    run: bool,
    name: str,
    compute: Callable[[], Any],
    working: str,
    refused: str,
    done: Callable[[Any], str],
) -> Any:
    """``compute()`` when ``run`` (a button was pressed), kept in ``st.session_state[name]``
    for the active bundle and model; what is kept for them (None: nothing yet). A refusal
    shows its message (st.error) and keeps what was there."""
    if run:
        with st.status(working) as status:
            try:
                result = compute()
            except CausalNavError as err:
                status.update(label=refused, state="error")
                st.error(str(err))
            else:
                st.session_state[name] = (a.bundle_key, a.model_key, result)
                status.update(label=done(result), state="complete")
    saved = st.session_state.get(name)
    return saved[2] if saved and saved[:2] == (a.bundle_key, a.model_key) else None


def _show(result: EvaluationResult, key: str) -> None:
    st.dataframe(result.summary_frame(paper=True), hide_index=True)
    st.caption(
        f"Λ = {dict(result.bins)}; mean ± std over held-out participants. Measured on "
        "the given bundle; on the simulated default bundle these are not the paper's "
        "numbers. Rows marked *paper (SEAN TOGETHER)* are the paper's Tbl. 2 F1 on "
        "its real data and raters, for comparison only (the paper quotes F1 alone)."
    )
    bars = figures.evaluation_figure(result)
    st.plotly_chart(bars, key=f"{key}_bars")
    ui.figure_downloads(bars, f"evaluation_{key}", f"{key}_bars")
    spread = figures.participant_spread_figure(result)
    st.plotly_chart(spread, key=f"{key}_spread")
    ui.figure_downloads(spread, f"evaluation_{key}_per_participant", f"{key}_spread")


def _lopo() -> EvaluationResult:
    from causalnav.evaluation import evaluate_lopo

    return evaluate_lopo(
        a.bundle,
        bins=a.model.discretizer_.bins_,
        structure=a.model.structure_,
        estimator=a.model.estimator,
        baseline="rf",
        n_jobs=2,
        progress=False,
    )


def _show_study(study: StudyResult) -> None:
    fig = figures.study_figure(study)
    st.plotly_chart(fig, key="study")
    ui.figure_downloads(fig, "simulated_study", "study")
    st.dataframe(study.summary_frame(), hide_index=True)


stored, fresh, study_tab, cf_tab = st.tabs(
    ["Stored report", "Run on the current data", "User study", "Counterfactual quality"]
)
with stored:
    _stored_report(
        ui.DEFAULT_REPORT,
        EvaluationResult.from_dict,
        lambda result: _show(result, "stored"),
        "No stored report for this dataset; run one in the next tab.",
        f"From `{ui.DEFAULT_REPORT.relative_to(ui.ROOT)}` (see docs/results.md for "
        "the command that made it).",
    )
with fresh:
    st.markdown(
        "Leave-one-participant-out cross-validation of the CBN (with the active "
        "model's Λ and structure) and the Random-Forest baseline on the active data."
    )
    lopo = _computed_report(
        st.button("Run LOPO", type="primary", icon=":material/play_arrow:"),
        "lopo_report",
        _lopo,
        "Cross-validating, one fold per participant…",
        "Evaluation refused",
        lambda result: f"Done in {result.timing.get('total', 0):.0f} s",
    )
    if lopo is not None:
        _show(lopo, "fresh")
        st.download_button(
            "REPORT.json",
            data=ui.json_bytes(lopo.to_dict()),
            file_name="evaluation_report.json",
            mime="application/json",
            on_click="ignore",
            icon=":material/download:",
        )
with study_tab:
    _stored_report(
        ui.DEFAULT_STUDY,
        StudyResult.from_dict,
        _show_study,
        "The simulated user study exists only for simulated bundles; run "
        "`python -m causalnav study MODEL.json BUNDLE --out STUDY.json`.",
        "Simulated raters (the bundle's hidden rater model), not humans; the "
        "white diamonds are the paper's human figures.",
    )


# --- counterfactual quality (causalnav.evaluation.cf_quality; docs/counterfactual-quality.md) ---
CF_REPORT = ui.ROOT / "assets" / "robot_following_sim.counterfactuals.json"
CF_COMMAND = (
    "python -m causalnav evaluate assets/robot_following_sim --protocol "
    "counterfactuals --model assets/robot_following_sim.model.json "
    "--out assets/robot_following_sim.counterfactuals.json"
)


def _show_cf(report, key: str) -> None:
    st.dataframe(report.summary_frame(), hide_index=True, key=f"{key}_cf_table")
    notes = [
        f"{report.summaries[m].label}: {report.summaries[m].note}"
        for m in report.methods
        if report.summaries[m].note
    ]
    for note in notes:
        st.caption(note)
    st.markdown(
        "**Where ours (realisable) wins and where it does not** (computed from the numbers)"
    )
    st.markdown("\n".join(f"- {c['text']}" for c in report.comparisons) or "No other method ran.")


def _show_stored_cf(report: CFQualityReport) -> None:
    _show_cf(report, "stored")
    st.caption(
        f"From `{CF_REPORT.relative_to(ui.ROOT)}`, made by `{CF_COMMAND}`. "
        + (
            "Simulated data; the rater is the simulator's hidden rater, not people."
            if report.config.get("simulated")
            else ""
        )
    )


with cf_tab:
    st.markdown(
        "Every held-out sample the model predicts low: both search modes, DiCE and "
        "the What-If Tool's nearest counterfactual, each behaviour synthesized from "
        "the sample's start and judged by the state it really lands in. Definitions "
        "in docs/counterfactual-quality.md."
    )
    _stored_report(
        CF_REPORT,
        CFQualityReport.from_dict,
        _show_stored_cf,
        f"No stored report for this dataset; run `{CF_COMMAND}` with your bundle "
        "and model, or compute one below (both modes and the What-If anchor; DiCE "
        "only from the command line).",
    )
    cf_saved = _computed_report(
        st.button("Compute for the current data", icon=":material/play_arrow:", key="cf_run"),
        "cf_report",
        lambda: counterfactual_quality(a.model, a.bundle, anchors=("wit_nearest",)).to_dict(),
        "Judging every held-out sample predicted low…",
        "Report refused",
        lambda saved: f"Done in {saved['seconds']:.0f} s",
    )
    if cf_saved is not None:
        _show_cf(CFQualityReport.from_dict(cf_saved), "fresh")
        st.download_button(
            "CF.json",
            data=ui.json_bytes(cf_saved),
            file_name="counterfactual_quality.json",
            mime="application/json",
            on_click="ignore",
            icon=":material/download:",
            key="cf_download",
        )
