"""Timeline: where over whole runs the robot is predicted to look incompetent, and a way to
open any window on the Explain page."""

import streamlit as st

import ui
from causalnav import figures

ui.page_start()  # through app.py's navigation (see ui.page_start)

st.title("Timeline")
st.caption(
    "P(competence) and P(intention) of sliding windows over whole runs, each window "
    "resampled to the bundle's frame grid and predicted exactly as a rated sample "
    "(docs/timeline.md). Each sample of the bundle is a run; a sample longer than "
    "the model's window gets a window every *step* seconds."
)

a = ui.active()
participants = a.bundle.participant_ids
c1, c2 = st.columns([1, 2])
who = c1.selectbox(
    "Participant (their samples are the runs)",
    participants,
    key=ui.bind("participant", participants[0], valid=lambda v: v in participants),
    on_change=ui.commit,
    args=("participant",),
)
step = c2.slider(
    "Step between window starts (s)",
    0.5,
    8.0,
    step=0.5,
    key=ui.bind("tl_step", 1.0, float, valid=lambda v: 0.5 <= v <= 8.0),
    on_change=ui.commit,
    args=("tl_step",),
)
eps = st.session_state[ui.bind("eps", *ui.SEARCH_STATE["eps"])]
ui.commit("participant", "tl_step")

with ui.user_errors():
    whole = ui.timeline(step)
    tl = whole.subset(whole.participant_ids == who)
    whole_samples = bool((tl.sample_ids != "").all())
    if whole_samples:
        st.info(
            f"Every sample of {who} is one {tl.window_s:g}-s window, so the chart lays "
            "their rated windows end to end in bundle order (they are separate "
            "recordings; the step does not matter). Samples longer than the window, "
            "e.g. whole recordings, get sliding windows.",
            icon=":material/info:",
        )
    k = st.columns(4)
    k[0].metric("runs", len(set(tl.run_ids)))
    k[1].metric("windows", len(tl))
    k[2].metric("competence predicted low", ui.percent(float((tl.competence_pred == 0).mean())))
    k[3].metric("intention predicted low", ui.percent(float((tl.intention_pred == 0).mean())))
    fig = figures.timeline_figure(
        tl, epsilon=eps, title=f"{who}: predicted perception over {len(tl)} windows"
    )
    st.plotly_chart(fig, key="timeline")
    ui.figure_downloads(fig, f"timeline_{who}", "tl")

    st.subheader("Lowest windows")
    table = tl.to_frame().sort_values(["p_competence", "t_start"], kind="stable")
    rated = ui.current_predictions().set_index("sample_id")["competence_true"]
    table["rated"] = table["window"].map(rated)  # windows that are rated samples
    st.dataframe(
        table.head(10),
        hide_index=True,
        column_order=["window", "run", "t_start", "t_end", "p_competence", "p_intention", "rated"],
        column_config={
            "rated": st.column_config.NumberColumn(
                "rated comp.",
                format="%d",
                help="the sample's competence rating: 1 high, "
                "0 low; empty where the window is not a rated sample",
            ),
            "t_start": st.column_config.NumberColumn("start (s)", format="%.1f"),
            "t_end": st.column_config.NumberColumn("end (s)", format="%.1f"),
            **{
                f"p_{o}": st.column_config.ProgressColumn(
                    f"P({o})", min_value=0.0, max_value=1.0, format="%.2f"
                )
                for o in ("competence", "intention")
            },
        },
    )
    order = [int(i) for i in table.index]
    pick = st.selectbox(
        "Window",
        order,
        format_func=lambda i: (
            f"{tl.window_ids[i]} · {tl.t_start[i]:.1f}–{tl.t_end[i]:.1f} s · "
            f"P(competence) {tl.p_competence[i]:.2f}"
        ),
        key="tl_window",
    )
    sample = str(tl.sample_ids[pick])
    if sample:
        if st.button(
            f"Open {sample} on the Explain page", icon=":material/manage_search:", type="primary"
        ):
            ui.put("sample", sample)
            st.switch_page(ui.page("Explain"), query_params={"sample": sample})
        st.caption(f"Shareable link: `/Explain?sample={sample}`")
    else:
        st.warning(
            "This window is part of a longer sample, not a sample of the active "
            "bundle, so the Explain page cannot open it directly. Download it as a "
            "one-sample bundle, load that on the Data page (it replaces the active "
            "data for this session) and explain it there.",
            icon=":material/info:",
        )
        st.download_button(
            "Download this window as a bundle (.zip)",
            data=lambda: ui.bundle_zip(tl.window_bundle(pick)),
            file_name=f"{tl.window_ids[pick]}.zip",
            mime="application/zip",
            on_click="ignore",
            icon=":material/download:",
            key="tl_zip",
        )
