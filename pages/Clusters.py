"""Clusters: what each interval index means (paper Alg. 1), in metres and degrees."""

import streamlit as st

import ui
from causalnav import figures

ui.page_start()  # through app.py's navigation (see ui.page_start)

st.title("Intervals and clusters")
st.caption(
    "Each time series is clustered with k-means; clusters are numbered by their "
    "centroid's net change over the window (0 = approaches the goal most / rotates "
    "toward it most), exactly as the search moves through them. Bands: 10-90 % of "
    "the training members."
)
a = ui.active()
disc = a.model.discretizer_
series = ["robot_pos_change", "robot_rotation_change", "human_pos_change"]
scalars = ["initial_robot_rotation", "total_robot_rotation"]
tabs = st.tabs(series + ["quantile bins"])
for tab, variable in zip(tabs, series):
    with tab:
        fig = figures.cluster_figure(disc, variable)
        st.plotly_chart(fig, key=f"clusters_{variable}")
        ui.figure_downloads(fig, f"clusters_{variable}", f"cl_{variable}")
with tabs[-1]:
    for variable in scalars:
        fig = figures.edges_figure(disc, variable)
        st.plotly_chart(fig, key=f"edges_{variable}")
        ui.figure_downloads(fig, f"bins_{variable}", f"ed_{variable}")
