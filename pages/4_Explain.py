"""Explain: pick a sample predicted low, set ε and m, step through the BFS (paper Alg. 2)."""

import pandas as pd
import streamlit as st

import ui
from causalnav import figures
from causalnav.explain import compare_modes, describe_event, figure_space, trace_table
from causalnav.export import bundle_file_name, explanation_bundle

ui.setup()
st.title("Explain a low prediction")
st.caption("The breadth-first search of single-interval changes that finds the smallest "
           "change the model expects to be perceived as competent. **Realisable** (default) "
           "searches the position and rotation clusters the robot controls and judges the "
           "state its trajectory really lands in; **paper** is the paper's Alg. 2 over every "
           "parent (docs/counterfactuals.md).")

a = ui.active()
preds = ui.current_predictions()

# --- which samples -------------------------------------------------------------------------
c1, c2, c3, c4 = st.columns([1.1, 0.8, 1.5, 1.0])
target = c1.segmented_control("Target", ui.TARGETS,
                              key=ui.bind("target", *ui.SEARCH_STATE["target"]),
                              on_change=ui.commit, args=("target",))
target = target or "competence"
scope = c2.segmented_control("Samples", ["held-out", "all"],
                             key=ui.bind("scope", "held-out", valid=lambda v: v in ("held-out", "all")),
                             on_change=ui.commit, args=("scope",)) or "held-out"
kinds = {"all low": "predicted low", "H1": "H1: rated low too",
         "H2": "H2: rated high"}
kind = c3.segmented_control("Filter", list(kinds), format_func=kinds.get,
                            key=ui.bind("kind", "all low", valid=lambda v: v in kinds),
                            on_change=ui.commit, args=("kind",)) or "all low"
mode = c4.segmented_control("Search", ui.MODES, key=ui.bind("mode", *ui.SEARCH_STATE["mode"]),
                            on_change=ui.commit, args=("mode",),
                            help="realisable: the shown trajectory lands in the state judged; "
                                 "paper: Alg. 2 as published") or "realisable"

outcomes = ("competence", "intention") if target == "both" else (target,)
low = pd.concat([preds[f"{o}_pred"] == 0 for o in outcomes], axis=1).any(axis=1)
rows = preds[low]
if scope == "held-out":
    rows = rows[rows["split"] == "test"]
if kind != "all low":
    truth = pd.concat([rows[f"{o}_true"] for o in outcomes], axis=1)
    rows = rows[(truth == (0 if kind == "H1" else 1)).fillna(False).all(axis=1)]
table = rows[["sample_id", "participant_id"] + [f"p_{o}" for o in outcomes]
             + [f"{o}_true" for o in outcomes]].reset_index(drop=True)
# The search outcome of every listed sample at the current ε and m (slider values of this
# run), solvable ones first, so the first pick is one the search can improve.
eps_key = ui.bind("eps", *ui.SEARCH_STATE["eps"])
m_key = ui.bind("m", *ui.SEARCH_STATE["m"])
outcome = ui.search_table(tuple(table["sample_id"]), target, st.session_state[eps_key],
                          st.session_state[m_key], mode)
table = table.merge(outcome[["sample_id", "status", "changes"]], on="sample_id", how="left")
order = {"solved": 0, "already_high": 1, "no_solution": 2}
table = table.sort_values(["status", "sample_id"], key=lambda c: c.map(order) if c.name ==
                          "status" else c, kind="stable").reset_index(drop=True)

ids = table["sample_id"].tolist()
shared = ui.get("sample", st.query_params.get("sample"))  # the URL on first load
if shared and shared not in ids and shared in set(preds["sample_id"]):
    ids = [shared] + ids  # a shared link may point outside the current filter
if not ids:
    st.info(f"No {scope} sample is {kinds[kind]} for {target}. Widen the filter "
            "(all samples / all low) or pick another target.")
    st.stop()

left, right = st.columns([1, 2.2])
with left:
    # the search outcome first, short labels: the column is narrow (the rest scrolls)
    st.dataframe(table, height=300, hide_index=True,
                 column_order=["sample_id", "status", "changes"]
                 + [f"p_{o}" for o in outcomes] + [f"{o}_true" for o in outcomes]
                 + ["participant_id"],
                 column_config={"sample_id": st.column_config.TextColumn("sample"),
                     "participant_id": st.column_config.TextColumn("participant"),
                     **{f"p_{o}": st.column_config.ProgressColumn(
                         f"P({o[:4]}.)", min_value=0.0, max_value=1.0, format="%.2f",
                         width="small") for o in outcomes},
                     **{f"{o}_true": st.column_config.NumberColumn(
                         f"rated {o[:4]}.", format="%d", width="small",
                         help=f"{o} rated high (1) or low (0)") for o in outcomes},
                     "status": st.column_config.TextColumn("search", help="at the ε and m below"),
                     "changes": st.column_config.NumberColumn("changes", format="%d",
                                                              width="small")})
    n_solved = int((table["status"] == "solved").sum())
    sample = st.selectbox(f"Sample ({len(table)} {kinds[kind]}, {n_solved} solvable at ε, m)",
                          ids,
                          key=ui.bind("sample", ids[0], valid=lambda v: v in ids),
                          on_change=ui.commit, args=("sample",))
    epsilon = st.slider("ε: success threshold, P(target = 1) > ε", 0.50, 0.99, step=0.01,
                        key=eps_key,
                        on_change=ui.commit, args=("eps",))
    m = st.slider("m: minimum support (training count > m)", 0, 50,
                  key=m_key,
                  on_change=ui.commit, args=("m",))
ui.commit("target", "scope", "kind", "sample", "eps", "m", "mode")

with ui.user_errors():
    exp = ui.explanation(sample, target, epsilon, m, mode)
    result = exp.result
    with right:
        status = {"solved": ("success", "Solved"), "already_high": ("info", "Already high"),
                  "no_solution": ("warning", "No solution")}[result.status]
        getattr(st, status[0])(f"**{status[1]}.** " + ui.words_markdown(exp.words))
        k1, k2, k3, k4 = st.columns(4)
        k1.metric("P(start)", f"{result.start_probability:.2f}")
        k2.metric("P(trajectory)", "–" if result.realised_probability is None
                  else f"{result.realised_probability:.2f}",
                  help="P(target) of the state the synthesized trajectory really lands in")
        k3.metric("changes", len(result.path))
        k4.metric("behaviours expanded" if mode == "realisable" else "states expanded",
                  result.expanded)
        if exp.step_words:
            st.markdown("**Path** (one single-interval change per step)\n\n"
                        + "\n".join(exp.step_words))  # each already starts "k. "
        st.markdown("**Both searches** (searched state vs the state the trajectory lands in)")
        st.dataframe(compare_modes(exp), hide_index=True, column_config={
            "p_searched": st.column_config.NumberColumn("P searched", format="%.2f"),
            "p_realised": st.column_config.NumberColumn("P trajectory", format="%.2f"),
            "support_realised": st.column_config.NumberColumn("support", format="%d"),
            "valid": st.column_config.CheckboxColumn(
                "valid", help="the trajectory's state has P > ε and support > m")})
        if result.status == "solved":
            st.page_link("pages/5_Counterfactual.py", label="Watch the counterfactual behaviour",
                         icon=":material/play_circle:")

    # --- step through the search -----------------------------------------------------------
    st.subheader("Step through the search")
    n = len(result.trace)
    step_key = ui.bind("step", n, int, lambda v: 0 <= v <= n)
    if not 0 <= st.session_state[step_key] <= n:
        st.session_state[step_key] = n

    def _move(delta: int) -> None:
        st.session_state[step_key] = min(n, max(0, st.session_state[step_key] + delta))
        ui.commit("step")

    b1, b2, b3, b4, b5 = st.columns([0.5, 0.5, 0.5, 0.5, 4])
    b1.button("", icon=":material/first_page:", key="step_first", on_click=_move, args=(-n,),
              help="start", width="stretch")
    b2.button("", icon=":material/chevron_left:", key="step_back", on_click=_move, args=(-1,),
              help="back one event", width="stretch")
    b3.button("", icon=":material/chevron_right:", key="step_next", on_click=_move, args=(1,),
              help="forward one event", width="stretch")
    b4.button("", icon=":material/last_page:", key="step_last", on_click=_move, args=(n,),
              help="end", width="stretch")
    if n:
        step = b5.slider("Trace event", 0, n, key=step_key, on_change=ui.commit,
                         args=("step",), label_visibility="collapsed")
    else:
        step = 0
    ui.commit("step")
    fig = figures.search_figure(result, step, space=figure_space(a.model, exp))
    st.plotly_chart(fig, key="search_fig")
    ui.figure_downloads(fig, f"search_{sample}_{target}_{mode}_step{step}", "search")
    said = describe_event(result, step)
    if said:
        st.markdown(f"**Event {step}:** {said}")
    with st.expander(f"Trace so far ({step} of {n} events)"):
        st.dataframe(trace_table(result, step), hide_index=True, height=260)
    if result.certificate is not None:
        with st.expander("No-solution certificate", expanded=True):
            st.json(result.to_dict(sample_id=sample)["certificate"])
    d1, d2 = st.columns(2)
    d1.download_button("Explanation JSON (explain --json)", data=lambda: ui.json_bytes(
        result.to_dict(sample_id=sample)), file_name=f"explain_{sample}_{target}.json",
        mime="application/json", on_click="ignore", icon=":material/download:")
    d2.download_button(
        "Explanation bundle (.zip: JSON, model, figures, animation, report)",
        data=lambda: explanation_bundle(a.model, a.bundle, sample, target=target,
                                        epsilon=epsilon, min_support=m, mode=mode,
                                        gif_max_frames=21),
        file_name=bundle_file_name(sample, target), mime="application/zip",
        on_click="ignore", icon=":material/folder_zip:",
        help="Everything a colleague needs to reproduce this explanation; takes ~20 s.")
