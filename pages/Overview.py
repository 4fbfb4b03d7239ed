"""Overview: what the model says of the bundled (or loaded) data, and where to go next."""

import streamlit as st

import ui
from causalnav import figures

ui.page_start()  # through app.py's navigation (see ui.page_start)

a = ui.active()
preds = ui.current_predictions()
s = a.bundle.summary()

st.title("causalnav")
st.markdown(
    "A Causal Bayesian Network predicts how a person following a robot perceives its "
    "**competence** and the clarity of its **intention**, explains why, and searches "
    "the smallest change of the robot's behaviour it expects to be perceived as "
    "competent (Diehl et al., *A Causal Approach to Predicting and Improving Human "
    "Perceptions of Social Navigation Robots*)."
)
if s.simulated:
    st.info(
        "The bundled dataset is **simulated** (SEAN TOGETHER is not redistributable); "
        "its ratings come from a documented hidden rater model. Upload your own bundle "
        "on the Data page.",
        icon=":material/science:",
    )

held = preds[preds["split"] == "test"]
low = held[held["competence_pred"] == 0]
k = st.columns(5)
k[0].metric("participants", s.participants)
k[1].metric("samples", s.samples)
k[2].metric("high competence", ui.percent(s.share_high_competence))
k[3].metric("held-out samples", len(held))
k[4].metric("held-out predicted low", len(low))

left, right = st.columns([1.3, 1])
with left:
    edges = list(a.model.structure_.edges)
    dag = figures.dag_figure(
        edges, node_info=figures.model_node_info(a.model), title="The CBN (paper Fig. 2)"
    )
    st.plotly_chart(dag, key="overview_dag")
with right:
    st.markdown("**Held-out behaviours predicted to be perceived as incompetent**")
    st.dataframe(
        low[["sample_id", "p_competence", "competence_true"]],
        hide_index=True,
        height=360,
        column_config={
            "sample_id": st.column_config.TextColumn("sample"),
            "p_competence": st.column_config.ProgressColumn(
                "P(competence)", min_value=0.0, max_value=1.0, format="%.2f"
            ),
            "competence_true": st.column_config.NumberColumn(
                "rated", help="1 = rated high (4-5), 0 = low (1-3)"
            ),
        },
    )
    st.page_link(ui.page("Explain"), label="Explain one of them", icon=":material/manage_search:")
    st.page_link(
        ui.page("Clusters"), label="See the trajectory clusters", icon=":material/scatter_plot:"
    )
