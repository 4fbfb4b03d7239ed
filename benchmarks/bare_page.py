"""The baseline of benchmarks/server_bench.py: the barest Streamlit page (a title, a slider
and a line of text), served and measured exactly like the dashboard."""

import streamlit as st

st.title("baseline")
value = st.slider("value", 0, 100, 50)
st.markdown(f"value is {value}")
