"""causalnav dashboard: ``streamlit run app.py``.

The entry point only: page config, the navigation (``st.navigation``; URL paths /, /Data,
/Model, /Clusters, /Explain, /Counterfactual, /Timeline, /Evaluation) and the sidebar's note of what
is loaded. The pages in ``pages/`` (each file named after its URL path) are thin views over the
``causalnav`` library; ``ui.py`` holds the dashboard's shared helpers (cached loading, URL
state, downloads).
"""

import streamlit as st

import ui

st.set_page_config(page_title="causalnav", page_icon=":material/explore:", layout="wide")
navigation = st.navigation(
    [
        st.Page(path, title=title, icon=icon, url_path=url, default=url == "")
        for path, title, icon, url in ui.PAGES
    ]
)
ui.sidebar()
with ui.through_app():  # pages check it (ui.page_start)
    navigation.run()
