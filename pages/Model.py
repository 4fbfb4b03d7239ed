"""Model: the CBN's DAG (interactive and static) and its CPDs with support."""

import streamlit as st

import ui
from causalnav import figures
from causalnav.model.inference import mutual_information, posterior_marginals

ui.page_start()  # through app.py's navigation (see ui.page_start)

st.title("The causal model")
a = ui.active()
model = a.model
edges = list(model.structure_.edges)
info = figures.model_node_info(model)

st.caption(
    f"{len(model.cardinality_)} variables, {len(edges)} edges; CPDs estimated by "
    f"{model.estimator.upper()} on {model.data_['n_train_rated']} rated training samples. "
    "Hover a node for its intervals in metres and degrees."
)
interactive, static, posterior, agree = st.tabs(
    [
        "Interactive DAG",
        "Static DAG (for papers)",
        "Posteriors for a sample",
        "Does the data agree?",
    ]
)
with interactive:
    st.iframe(figures.dag_html(edges, node_info=info, height="560px"), height=580)
with static:
    dag = figures.dag_figure(edges, node_info=info)
    st.plotly_chart(dag, key="dag")
    ui.figure_downloads(dag, "cbn_dag", "dag")
with posterior:
    ids = ui.current_predictions()["sample_id"].tolist()
    sample = st.selectbox(
        "Sample",
        ids,
        key=ui.bind("sample", ids[0], valid=lambda v: v in ids),
        on_change=ui.commit,
        args=("sample",),
    )
    ui.commit("sample")
    behaviour = [
        v
        for v in model.cardinality_
        if v not in model.structure_.outcomes and v != "human_pos_change"
    ]
    codes = ui.sample_codes(sample)
    evidence = {v: codes[v] for v in behaviour}
    st.caption(
        "Every node's distribution given the sample's robot behaviour (the observed "
        "intervals are marked); the outcomes and the follower's response are "
        "inferred exactly from the CPDs."
    )
    post = figures.dag_figure(
        edges,
        node_info=info,
        marginals=posterior_marginals(model, evidence),
        evidence=evidence,
        title=f"Posterior marginals given sample {sample}'s behaviour",
    )
    st.plotly_chart(post, key="dag_posterior")
    ui.figure_downloads(post, f"cbn_posterior_{sample}", "dag_posterior")

STRUCTURE_COMMAND = (
    "python -m causalnav evaluate assets/robot_following_sim --protocol "
    "structure --jobs 2 --out assets/robot_following_sim.structure.json"
)


def _show_structure(report, key: str) -> None:
    tables = report.frames()
    warned = sum(t.warning is not None for t in report.tests)
    st.markdown(
        f"**{len(report.rejected)} of {len(report.tests)} implied independencies "
        f"rejected** (G-test, Benjamini–Hochberg FDR {report.alpha:g}, "
        f"{report.n_train} rated training samples); {warned} of the tests have too "
        "few samples for their table (see the warnings)."
    )
    if report.strength:
        fig = figures.structure_agreement_figure(report)
        st.plotly_chart(fig, key=f"{key}_agreement")
        ui.figure_downloads(fig, "structure_agreement", f"{key}_agreement")
    st.markdown("**Implied independencies** (each node given its parents)")
    st.dataframe(
        tables["tests"],
        hide_index=True,
        key=f"{key}_tests",
        column_config={
            c: st.column_config.NumberColumn(c, format="%.2e")
            for c in tables["tests"].columns
            if c == "p" or c.startswith("p ") or c.startswith("p_")
        },
    )
    st.markdown("**Learned structures** (tier-constrained) against the expert DAG")
    st.dataframe(tables["learned"], hide_index=True, key=f"{key}_learned")
    if len(tables["f1"]):
        st.markdown(
            "**Prediction**: LOPO F1 per structure, same folds (the learned DAGs "
            "saw every participant, so theirs is optimistic)"
        )
        st.dataframe(tables["f1"], hide_index=True, key=f"{key}_f1")


with agree:
    st.caption(
        "The DAG's implied independencies tested on the training data, structures "
        "learned by hill climbing (BIC, BDeu) and PC, bootstrap edge strength and "
        "LOPO F1 (docs/structure.md)."
    )
    stored_report = ui.stored_structure_report()
    if stored_report is not None:
        _show_structure(stored_report, "stored")
        st.caption(
            f"From `{ui.DEFAULT_STRUCTURE_REPORT.relative_to(ui.ROOT)}`, made by "
            f"`{STRUCTURE_COMMAND}`."
        )
    else:
        st.info(
            "No stored report for this data and structure; compute one (about 10-30 s "
            "on 3,000 samples)."
        )
        n_boot = st.select_slider(
            "Bootstrap resamples", [20, 50, 100, 200], value=50, key="structure_bootstrap"
        )
        if st.button(
            "Check the DAG against the data", icon=":material/play_arrow:", key="structure_run"
        ):
            st.session_state["structure_request"] = (a.bundle_key, a.model_key, n_boot)
        run = st.session_state.get("structure_request")
        if run and run[:2] == (a.bundle_key, a.model_key):
            with ui.user_errors(), st.spinner("Testing, learning and cross-validating…"):
                _show_structure(ui.structure_report(run[2]), "fresh")

st.subheader("Mutual information with the outcomes")
st.caption(
    "I(variable; outcome) in bits under the fitted network (not the raw counts): how "
    "much knowing the variable's interval tells about the rating."
)
outs = [o for o in model.structure_.outcomes]
mi_fig = figures.mutual_information_figure([mutual_information(model, o) for o in outs])
st.plotly_chart(mi_fig, key="mi")
ui.figure_downloads(mi_fig, "mutual_information", "mi")

st.subheader("CPD explorer: P(target = 1 | parents)")
outcomes = list(model.structure_.outcomes)
c1, c2, c3, c4 = st.columns(4)
target = c1.selectbox(
    "Target",
    outcomes,
    key=ui.bind("cpd_target", outcomes[0], valid=lambda v: v in outcomes),
    on_change=ui.commit,
    args=("cpd_target",),
)
parents = model.parents(target)
fixed_vars = [v for v in parents if v not in ("robot_pos_change", "robot_rotation_change")]
fixed = {}
for col, v in zip((c2, c3), fixed_vars[:2]):
    k = model.cardinality_[v]
    fixed[v] = col.slider(
        f"{v} bin",
        0,
        k - 1,
        key=ui.bind(f"cpd_{v}", 0, int, lambda x, k=k: 0 <= x < k),
        on_change=ui.commit,
        args=(f"cpd_{v}",),
        help=info.get(v),
    )
m = c4.slider(
    "m (support cut-off)",
    0,
    50,
    key=ui.bind("m", 5, int, lambda v: 0 <= v <= 50),
    on_change=ui.commit,
    args=("m",),
)
ui.commit("cpd_target", "m", *(f"cpd_{v}" for v in fixed))
with ui.user_errors():
    heat = figures.cpd_heatmap(
        parents,
        model.probability_table(target),
        model.support_table(parents),
        fixed=fixed,
        min_support=m,
        target=target,
        epsilon=ui.get("eps", 0.9),
    )
    st.plotly_chart(heat, key="cpd")
    ui.figure_downloads(heat, f"cpd_{target}", "cpd")
