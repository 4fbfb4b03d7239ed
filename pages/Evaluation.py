"""Evaluation: paper Tbl. 2 (CBN vs Random Forest, leave-one-participant-out), the
simulated user study and the counterfactual quality report."""

import json

import streamlit as st

import ui
from causalnav import CausalNavError, figures
from causalnav.evaluation.cf_quality import CFQualityReport, counterfactual_quality
from causalnav.evaluation.result import EvaluationResult
from causalnav.evaluation.study import StudyResult

ui.page_start()  # through app.py's navigation (see ui.page_start)

st.title("Evaluation")
a = ui.active()


def _show(result: EvaluationResult, key: str) -> None:
    st.dataframe(result.summary_frame(paper=True), hide_index=True)
    st.caption(f"Λ = {dict(result.bins)}; mean ± std over held-out participants. Measured on "
               "the given bundle; on the simulated default bundle these are not the paper's "
               "numbers. Rows marked *paper (SEAN TOGETHER)* are the paper's Tbl. 2 F1 on "
               "its real data and raters, for comparison only (the paper quotes F1 alone).")
    bars = figures.evaluation_figure(result)
    st.plotly_chart(bars, key=f"{key}_bars")
    ui.figure_downloads(bars, f"evaluation_{key}", f"{key}_bars")
    spread = figures.participant_spread_figure(result)
    st.plotly_chart(spread, key=f"{key}_spread")
    ui.figure_downloads(spread, f"evaluation_{key}_per_participant", f"{key}_spread")


stored, fresh, study_tab, cf_tab = st.tabs(["Stored report", "Run on the current data",
                                            "User study", "Counterfactual quality"])
with stored:
    if a.bundle_key == "default" and ui.DEFAULT_REPORT.exists():
        try:
            stored_result = EvaluationResult.from_dict(json.loads(ui.DEFAULT_REPORT.read_text()))
        except (CausalNavError, ValueError) as err:
            st.error(str(err))
        else:
            _show(stored_result, "stored")
        st.caption(f"From `{ui.DEFAULT_REPORT.relative_to(ui.ROOT)}` (see docs/results.md for "
                   "the command that made it).")
    else:
        st.info("No stored report for this dataset; run one in the next tab.")
with fresh:
    st.markdown("Leave-one-participant-out cross-validation of the CBN (with the active "
                "model's Λ and structure) and the Random-Forest baseline on the active data.")
    if st.button("Run LOPO", type="primary", icon=":material/play_arrow:"):
        from causalnav.evaluation import evaluate_lopo

        with st.status("Cross-validating, one fold per participant…") as status:
            try:
                result = evaluate_lopo(a.bundle, bins=a.model.discretizer_.bins_,
                                       structure=a.model.structure_, estimator=a.model.estimator,
                                       baseline="rf", n_jobs=2, progress=False)
            except CausalNavError as err:
                status.update(label="Evaluation refused", state="error")
                st.error(str(err))
            else:
                st.session_state["lopo_report"] = (a.bundle_key, a.model_key, result)
                status.update(label=f"Done in {result.timing.get('total', 0):.0f} s",
                              state="complete")
    saved = st.session_state.get("lopo_report")
    if saved and saved[:2] == (a.bundle_key, a.model_key):
        _show(saved[2], "fresh")
        st.download_button("REPORT.json", data=ui.json_bytes(saved[2].to_dict()),
                           file_name="evaluation_report.json", mime="application/json",
                           on_click="ignore", icon=":material/download:")
with study_tab:
    if a.bundle_key == "default" and ui.DEFAULT_STUDY.exists():
        try:
            study = StudyResult.from_dict(json.loads(ui.DEFAULT_STUDY.read_text()))
        except (CausalNavError, ValueError) as err:
            st.error(str(err))
        else:
            fig = figures.study_figure(study)
            st.plotly_chart(fig, key="study")
            ui.figure_downloads(fig, "simulated_study", "study")
            st.dataframe(study.summary_frame(), hide_index=True)
        st.caption("Simulated raters (the bundle's hidden rater model), not humans; the "
                   "white diamonds are the paper's human figures.")
    else:
        st.info("The simulated user study exists only for simulated bundles; run "
                "`python -m causalnav study MODEL.json BUNDLE --out STUDY.json`.")


# --- counterfactual quality (causalnav.evaluation.cf_quality; docs/counterfactual-quality.md) ---------
CF_REPORT = ui.ROOT / "assets" / "robot_following_sim.counterfactuals.json"
CF_COMMAND = ("python -m causalnav evaluate assets/robot_following_sim --protocol "
              "counterfactuals --model assets/robot_following_sim.model.json "
              "--out assets/robot_following_sim.counterfactuals.json")


def _show_cf(report, key: str) -> None:
    st.dataframe(report.summary_frame(), hide_index=True, key=f"{key}_cf_table")
    notes = [f"{report.summaries[m].label}: {report.summaries[m].note}"
             for m in report.methods if report.summaries[m].note]
    for note in notes:
        st.caption(note)
    st.markdown("**Where ours (realisable) wins and where it does not** (computed from the "
                "numbers)")
    st.markdown("\n".join(f"- {c['text']}" for c in report.comparisons)
                or "No other method ran.")


with cf_tab:
    st.markdown("Every held-out sample the model predicts low: both search modes, DiCE and "
                "the What-If Tool's nearest counterfactual, each behaviour synthesized from "
                "the sample's start and judged by the state it really lands in. Definitions "
                "in docs/counterfactual-quality.md.")
    if a.bundle_key == "default" and CF_REPORT.exists():
        try:
            cf_report = CFQualityReport.from_dict(json.loads(CF_REPORT.read_text()))
        except (CausalNavError, ValueError) as err:
            st.error(str(err))
        else:
            _show_cf(cf_report, "stored")
            st.caption(f"From `{CF_REPORT.relative_to(ui.ROOT)}`, made by `{CF_COMMAND}`. "
                       + ("Simulated data; the rater is the simulator's hidden rater, not "
                          "people." if cf_report.config.get("simulated") else ""))
    else:
        st.info(f"No stored report for this dataset; run `{CF_COMMAND}` with your bundle and "
                "model, or compute one below (both modes and the What-If anchor; DiCE only "
                "from the command line).")
    if st.button("Compute for the current data", icon=":material/play_arrow:", key="cf_run"):
        with st.status("Judging every held-out sample predicted low…") as status:
            try:
                result = counterfactual_quality(a.model, a.bundle, anchors=("wit_nearest",))
            except CausalNavError as err:
                status.update(label="Report refused", state="error")
                st.error(str(err))
            else:
                st.session_state["cf_report"] = (a.bundle_key, a.model_key, result.to_dict())
                status.update(label=f"Done in {result.seconds:.0f} s", state="complete")
    saved_cf = st.session_state.get("cf_report")
    if saved_cf and saved_cf[:2] == (a.bundle_key, a.model_key):
        _show_cf(CFQualityReport.from_dict(saved_cf[2]), "fresh")
        st.download_button("CF.json", data=ui.json_bytes(saved_cf[2]),
                           file_name="counterfactual_quality.json", mime="application/json",
                           on_click="ignore", icon=":material/download:", key="cf_download")
