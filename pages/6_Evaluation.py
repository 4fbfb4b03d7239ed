"""Evaluation: paper Tbl. 2 (CBN vs Random Forest, leave-one-participant-out) and the
simulated user study."""

import json

import pandas as pd
import streamlit as st

import ui
from causalnav import CausalNavError, figures

ui.setup()
st.title("Evaluation")
a = ui.active()


def _table(report: dict) -> pd.DataFrame:
    rows = []
    for target in ("competence", "intention"):
        for method, s in report.get(target, {}).items():
            rows.append({"target": target, "method": method.upper(),
                         **{m: f"{s[m]['mean']:.3f} ± {s[m]['std']:.3f}"
                            for m in ("f1", "accuracy", "precision", "recall")}})
    return pd.DataFrame(rows)


def _show(report: dict, key: str) -> None:
    st.dataframe(_table(report), hide_index=True)
    st.caption(f"Λ = {report.get('bins')}; mean ± std over held-out participants. "
               f"{report.get('data_note', '')}")
    bars = figures.evaluation_figure(report)
    st.plotly_chart(bars, key=f"{key}_bars")
    ui.figure_downloads(bars, f"evaluation_{key}", f"{key}_bars")
    spread = figures.participant_spread_figure(report)
    st.plotly_chart(spread, key=f"{key}_spread")
    ui.figure_downloads(spread, f"evaluation_{key}_per_participant", f"{key}_spread")


stored, fresh, study_tab = st.tabs(["Stored report", "Run on the current data", "User study"])
with stored:
    if a.bundle_key == "default" and ui.DEFAULT_REPORT.exists():
        _show(json.loads(ui.DEFAULT_REPORT.read_text()), "stored")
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
                st.session_state["lopo_report"] = (a.bundle_key, a.model_key, result.to_dict())
                status.update(label=f"Done in {result.timing.get('total', 0):.0f} s",
                              state="complete")
    saved = st.session_state.get("lopo_report")
    if saved and saved[:2] == (a.bundle_key, a.model_key):
        _show(saved[2], "fresh")
        st.download_button("REPORT.json", data=ui.json_bytes(saved[2]),
                           file_name="evaluation_report.json", mime="application/json",
                           on_click="ignore", icon=":material/download:")
with study_tab:
    if a.bundle_key == "default" and ui.DEFAULT_STUDY.exists():
        study = json.loads(ui.DEFAULT_STUDY.read_text())
        fig = figures.study_figure(study)
        st.plotly_chart(fig, key="study")
        ui.figure_downloads(fig, "simulated_study", "study")
        rows = [{"phase": p, "original": f"{v['mean']['original']:.2f} ± {v['se']['original']:.2f}",
                 "counterfactual": f"{v['mean']['counterfactual']:.2f} ± "
                                   f"{v['se']['counterfactual']:.2f}",
                 "improvement %": v["improvement_pct"],
                 "F": (v.get("mixed_model") or {}).get("F"),
                 "p": (v.get("mixed_model") or {}).get("p")}
                for p, v in study["phases"].items()]
        st.dataframe(pd.DataFrame(rows), hide_index=True)
        st.caption("Simulated raters (the bundle's hidden rater model), not humans; the "
                   "hollow markers are the paper's human figures.")
    else:
        st.info("The simulated user study exists only for simulated bundles; run "
                "`python -m causalnav study MODEL.json BUNDLE --out STUDY.json`.")
