"""Counterfactual: the original robot motion next to the one the model expects to be
perceived as competent (animated top-down view)."""

import streamlit as st

import ui
from causalnav import figures

ui.page_start()  # through app.py's navigation (see ui.page_start)

st.title("Counterfactual behaviour")

a = ui.active()
preds = ui.current_predictions()
ids = preds["sample_id"].tolist()
known = set(ids)
for name, spec in ui.SEARCH_STATE.items():  # set on Explain; a shared link carries them
    ui.bind(name, *spec)
target, epsilon, m, mode = ui.get("target"), ui.get("eps"), ui.get("m"), ui.get("mode")
frozen = tuple(ui.get("freeze") or ())
c1, c2, c3, c4 = st.columns([1.4, 1, 1, 1])
# Opened directly: start on a held-out sample the search improves at these settings.
first = ui.first_solvable(target, epsilon, m, mode, frozen) or ids[0]
sample = c1.selectbox(
    "Sample",
    ids,
    key=ui.bind("sample", first, valid=lambda v: v in known),
    on_change=ui.commit,
    args=("sample",),
)
view = (
    c2.segmented_control(
        "View",
        figures.TOPDOWN_VIEWS,
        format_func={"world": "world", "robot": "robot-centred"}.get,
        key=ui.bind("view", "world", valid=lambda v: v in figures.TOPDOWN_VIEWS),
        on_change=ui.commit,
        args=("view",),
    )
    or "world"
)
layout = (
    c3.segmented_control(
        "Layout",
        figures.TOPDOWN_LAYOUTS,
        format_func={"side_by_side": "side by side", "overlay": "overlay"}.get,
        key=ui.bind("layout", "side_by_side", valid=lambda v: v in figures.TOPDOWN_LAYOUTS),
        on_change=ui.commit,
        args=("layout",),
    )
    or "side_by_side"
)
modes = ["replay", "resimulate"] if a.bundle.is_simulated else ["replay"]
follower = (
    c4.segmented_control(
        "Follower",
        modes,
        help="replay the recorded follower (as the paper), or "
        "re-simulate it for the new robot motion (simulated data "
        "only)",
        key=ui.bind("follower", "replay", valid=lambda v: v in modes),
        on_change=ui.commit,
        args=("follower",),
    )
    or "replay"
)
ui.commit("sample", "view", "layout", "follower", *ui.SEARCH_STATE)
checks = ui.feasibility()
st.caption(
    f"Search settings from the Explain page: target **{target}**, ε = {epsilon:g}, "
    f"m = {m}, **{mode}** search"
    + (f", feasibility checks: **{checks}**" if mode == "realisable" else "")
    + (f", frozen: {', '.join(frozen)}." if frozen else ".")
)

with ui.user_errors():
    exp = ui.explanation(sample, target, epsilon, m, mode, frozen)
    if exp.result.status != "solved":
        st.info(
            ui.words_markdown(exp.words) + "\n\nThere is no counterfactual behaviour "
            "to show; change ε or m on the Explain page."
        )
        st.page_link(ui.page("Explain"), label="Open Explain", icon=":material/manage_search:")
        st.stop()
    cf = ui.counterfactual(sample, target, epsilon, m, follower, mode, frozen)
    key = (sample, target, float(epsilon), int(m), mode, follower, frozen, checks)
    fig = ui.counterfactual_figure("topdown", cf, key, view=view, layout=layout)
    if cf.collisions.any:
        st.error(f"Collision flag: {cf.collisions.describe()}", icon=":material/warning:")
    for note in cf.notes:
        st.caption(note)
    st.plotly_chart(
        ui.counterfactual_chart("topdown", cf, key, view=view, layout=layout), key="topdown"
    )
    # Every P shown is the P of a trajectory on screen: the original's own state and the
    # state the counterfactual trajectory re-encodes to (never the searched state's).
    k1, k2, k3 = st.columns(3)
    k1.metric(
        f"P({target}) original",
        f"{exp.result.start_probability:.2f}",
        help="P(target) of the original trajectory's state (its behaviour variables)",
    )
    k2.metric(
        f"P({target}) counterfactual",
        f"{cf.realised_probability:.2f}",
        delta=f"{cf.realised_probability - exp.result.start_probability:+.2f}",
        help="P(target) of the state the shown counterfactual trajectory re-encodes to",
    )
    k3.metric("support of that state", cf.realised_support)
    if cf.realised_probability <= epsilon or cf.realised_support <= m:
        st.warning(
            f"This trajectory lands in a state with P = {cf.realised_probability:.2f} "
            f"and support {cf.realised_support}, short of ε = {epsilon:g} / m = {m}: "
            "the paper's search set parents the robot cannot set from this start. "
            "The realisable search avoids this.",
            icon=":material/warning:",
        )
    st.markdown("**What changes:** " + ui.words_markdown(exp.words))
    ui.figure_downloads(fig, f"counterfactual_{sample}_{view}", "topdown", animation=True)

    st.subheader("Can a robot execute it?")
    f = cf.feasibility
    reference = None
    if f is None:
        reference = ui.limits()
        would = cf.check(reference)
        verdict = "would pass every check" if would.ok else f"would fail: {would.describe()}"
        st.info(
            "Not checked by the search: the paper's search (or feasibility 'none' on the "
            "Explain page) does not look at walls, people or kinematics. Against the "
            f"bundle's limits ({reference.describe()}) this counterfactual {verdict}.",
            icon=":material/info:",
        )
    elif f.ok:
        st.success(
            f"The counterfactual {f.describe()}. Limits: {cf.limits.describe()} "
            '(docs/counterfactuals.md, "Feasibility").',
            icon=":material/verified:",
        )
    else:
        st.warning(f"The counterfactual {f.describe()}.", icon=":material/warning:")
    # a counterfactual the search did not check is drawn against the bundle's limits
    clearance = (
        figures.clearance_figure(cf, limits=reference)
        if reference is not None
        else ui.counterfactual_figure("clearance", cf, key)
    )
    st.plotly_chart(clearance, key="clearance")
    ui.figure_downloads(clearance, f"clearance_{sample}", "clearance")
    st.markdown(
        "**The plan a robot loads** — timed poses, `nav_msgs/Path` and velocity "
        "commands (`geometry_msgs/Twist`: v, lateral v, ω) in the bundle's world "
        "frame `world`, with the original robot for comparison (docs/export.md, "
        '"Plans").'
    )
    labels = {
        ".mcap": "ROS 2 (MCAP)",
        ".db3": "ROS 2 (sqlite3)",
        ".bag": "ROS 1 bag",
        ".csv": "CSV",
    }
    mimes = {".csv": "text/csv"}
    for col, (ext, label) in zip(st.columns(len(labels)), labels.items()):
        col.download_button(
            label,
            data=lambda ext=ext: ui.plan_file(cf, key, ext),
            file_name=f"plan_{sample}{ext}",
            mime=mimes.get(ext, "application/octet-stream"),
            on_click="ignore",
            icon=":material/download:",
            key=f"plan{ext}",
        )
