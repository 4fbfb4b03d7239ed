"""Model: the CBN's DAG (interactive and static) and its CPDs with support."""

import streamlit as st

import ui
from causalnav import figures
from causalnav.model.inference import mutual_information, posterior_marginals
from causalnav.vocabulary import OUTCOMES

ui.page_start()  # through app.py's navigation (see ui.page_start)

st.title("The causal model")
a = ui.active()
model = a.model
edges = list(model.structure_.edges)
info = figures.model_node_info(model)

st.caption(f"{len(model.cardinality_)} variables, {len(edges)} edges; CPDs estimated by "
           f"{model.estimator.upper()} on {model.data_['n_train_rated']} rated training samples. "
           "Hover a node for its intervals in metres and degrees.")
interactive, static, posterior = st.tabs(["Interactive DAG", "Static DAG (for papers)",
                                          "Posteriors for a sample"])
with interactive:
    st.iframe(figures.dag_html(edges, node_info=info, height="560px"), height=580)
with static:
    dag = figures.dag_figure(edges, node_info=info)
    st.plotly_chart(dag, key="dag")
    ui.figure_downloads(dag, "cbn_dag", "dag")
with posterior:
    ids = ui.current_predictions()["sample_id"].tolist()
    sample = st.selectbox("Sample", ids, key=ui.bind("sample", ids[0], valid=lambda v: v in ids),
                          on_change=ui.commit, args=("sample",))
    ui.commit("sample")
    behaviour = [v for v in model.cardinality_ if v not in model.structure_.outcomes
                 and v != "human_pos_change"]
    codes = ui.sample_codes(sample)
    evidence = {v: codes[v] for v in behaviour}
    st.caption("Every node's distribution given the sample's robot behaviour (the observed "
               "intervals are marked); the outcomes and the follower's response are "
               "inferred exactly from the CPDs.")
    post = figures.dag_figure(edges, node_info=info,
                              marginals=posterior_marginals(model, evidence),
                              evidence=evidence,
                              title=f"Posterior marginals given sample {sample}'s behaviour")
    st.plotly_chart(post, key="dag_posterior")
    ui.figure_downloads(post, f"cbn_posterior_{sample}", "dag_posterior")

st.subheader("Mutual information with the outcomes")
st.caption("I(variable; outcome) in bits under the fitted network (not the raw counts): how "
           "much knowing the variable's interval tells about the rating.")
outs = [o for o in model.structure_.outcomes]
mi_fig = figures.mutual_information_figure([mutual_information(model, o) for o in outs])
st.plotly_chart(mi_fig, key="mi")
ui.figure_downloads(mi_fig, "mutual_information", "mi")

st.subheader("CPD explorer: P(target = 1 | parents)")
outcomes = [o for o in OUTCOMES if o in model.cardinality_]
c1, c2, c3, c4 = st.columns(4)
target = c1.selectbox("Target", outcomes,
                      key=ui.bind("cpd_target", outcomes[0], valid=lambda v: v in outcomes),
                      on_change=ui.commit, args=("cpd_target",))
parents = model.parents(target)
fixed_vars = [v for v in parents if v not in ("robot_pos_change", "robot_rotation_change")]
fixed = {}
for col, v in zip((c2, c3), fixed_vars[:2]):
    k = model.cardinality_[v]
    fixed[v] = col.slider(f"{v} bin", 0, k - 1, key=ui.bind(f"cpd_{v}", 0, int,
                                                            lambda x, k=k: 0 <= x < k),
                          on_change=ui.commit, args=(f"cpd_{v}",),
                          help=info.get(v))
m = c4.slider("m (support cut-off)", 0, 50, key=ui.bind("m", 5, int, lambda v: 0 <= v <= 50),
              on_change=ui.commit, args=("m",))
ui.commit("cpd_target", "m", *(f"cpd_{v}" for v in fixed))
with ui.user_errors():
    heat = figures.cpd_heatmap(parents, model.probability_table(target),
                               model.support_table(parents), fixed=fixed, min_support=m,
                               target=target, epsilon=ui.get("eps", 0.9))
    st.plotly_chart(heat, key="cpd")
    ui.figure_downloads(heat, f"cpd_{target}", "cpd")
