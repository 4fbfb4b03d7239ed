"""causalnav dashboard: ``streamlit run app.py``.

Entry point only: page config, navigation and the shared sidebar. No computation here; the
pages in ``pages/`` are thin views over the ``causalnav`` library, and ``ui.py`` holds the
dashboard's shared helpers (cached loading, URL state, downloads).
"""

import streamlit as st

import ui

st.set_page_config(page_title="causalnav", page_icon=":material/explore:", layout="wide")

PAGES = [
    st.Page("pages/overview.py", title="Overview", icon=":material/home:", url_path="overview",
            default=True),
    st.Page("pages/data.py", title="Data", icon=":material/table:", url_path="data"),
    st.Page("pages/model.py", title="Model", icon=":material/account_tree:", url_path="model"),
    st.Page("pages/clusters.py", title="Clusters", icon=":material/scatter_plot:",
            url_path="clusters"),
    st.Page("pages/explain.py", title="Explain", icon=":material/manage_search:",
            url_path="explain"),
    st.Page("pages/counterfactual.py", title="Counterfactual", icon=":material/route:",
            url_path="counterfactual"),
    st.Page("pages/evaluation.py", title="Evaluation", icon=":material/analytics:",
            url_path="evaluation"),
]

page = st.navigation(PAGES)
ui.sidebar_status()
page.run()
