"""Explain: pick a sample predicted low, set ε and m, step through the search, try what-ifs."""

import streamlit as st

import ui
from causalnav import figures
from causalnav.export import bundle_file_name, explanation_bundle
from causalnav.search.explain import CELLS
from causalnav.search.trajectory import search_space
from causalnav.search.whatif import sensitivity
from causalnav.search.words import describe_event, trace_table
from causalnav.vocabulary import OUTCOMES

ui.page_start()  # through app.py's navigation (see ui.page_start)

st.title("Explain a low prediction")
st.caption(
    "The breadth-first search of single-interval changes that finds the smallest "
    "change the model expects to be perceived as competent. **Realisable** (default) "
    "searches the position and rotation clusters the robot controls and judges the "
    "state its trajectory really lands in; **paper** is the paper's Alg. 2 over every "
    "parent (docs/counterfactuals.md)."
)

a = ui.active()
preds = ui.current_predictions()

# --- which samples -------------------------------------------------------------------------
c1, c2, c3, c4 = st.columns([1.1, 0.8, 1.5, 1.0])
target = (
    c1.segmented_control(
        "Target",
        ui.targets(a.model),
        key=ui.bind("target", *ui.SEARCH_STATE["target"]),
        on_change=ui.commit,
        args=("target",),
    )
    or "competence"
)
scope = (
    c2.segmented_control(
        "Samples",
        ["held-out", "all"],
        key=ui.bind("scope", "held-out", valid=lambda v: v in ("held-out", "all")),
        on_change=ui.commit,
        args=("scope",),
    )
    or "held-out"
)
kind = (
    c3.segmented_control(
        "Filter",
        list(CELLS),
        format_func=CELLS.get,
        key=ui.bind("kind", "all", valid=lambda v: v in CELLS),
        on_change=ui.commit,
        args=("kind",),
    )
    or "all"
)
mode = (
    c4.segmented_control(
        "Search",
        ui.MODES,
        key=ui.bind("mode", *ui.SEARCH_STATE["mode"]),
        on_change=ui.commit,
        args=("mode",),
        help="realisable: the shown trajectory lands in the state judged; "
        "paper: Alg. 2 as published",
    )
    or "realisable"
)
ui.commit("target", "scope", "kind", "mode")
outcomes = OUTCOMES if target == "both" else tuple(target.split(","))


@st.fragment
def search_view():
    """Everything ε, m, the frozen variables and the sample change: reruns on its own."""
    eps_key = ui.bind("eps", *ui.SEARCH_STATE["eps"])
    m_key = ui.bind("m", *ui.SEARCH_STATE["m"])
    freeze_key = ui.bind("freeze", *ui.SEARCH_STATE["freeze"])
    feas_key = ui.bind("feas", *ui.SEARCH_STATE["feas"])
    eps, m = st.session_state[eps_key], st.session_state[m_key]
    frozen = tuple(st.session_state[freeze_key])
    # the search outcome of every listed sample at these settings, solvable ones first
    table = ui.ranked_samples(target, scope == "held-out", kind, eps, m, mode, frozen)
    ids = table["sample_id"].tolist()
    shared = ui.get("sample", st.query_params.get("sample"))  # the URL on first load
    if shared and shared not in ids and shared in set(preds["sample_id"]):
        ids = [shared] + ids  # a shared link may point outside the current filter
    if not ids:
        st.info(
            f"No {scope} sample is {CELLS[kind]} for {target}. Widen the filter "
            "(all samples / predicted low) or pick another target."
        )
        return
    left, right = st.columns([1, 2.2])
    with left:
        st.dataframe(
            table,
            height=300,
            hide_index=True,
            column_order=["sample_id", "status", "changes"]
            + [f"p_{o}" for o in outcomes]
            + [f"{o}_true" for o in outcomes]
            + ["participant_id"],
            column_config={
                "sample_id": st.column_config.TextColumn("sample"),
                "participant_id": st.column_config.TextColumn("participant"),
                **{
                    f"p_{o}": st.column_config.ProgressColumn(
                        f"P({o[:4]}.)", min_value=0.0, max_value=1.0, format="%.2f", width="small"
                    )
                    for o in outcomes
                },
                **{
                    f"{o}_true": st.column_config.NumberColumn(
                        f"rated {o[:4]}.",
                        format="%d",
                        width="small",
                        help=f"{o} rated high (1) or low (0)",
                    )
                    for o in outcomes
                },
                "status": st.column_config.TextColumn("search", help="at the ε and m below"),
                "changes": st.column_config.NumberColumn("changes", format="%d", width="small"),
            },
        )
        n_solved = int((table["status"] == "solved").sum())
        sample = st.selectbox(
            f"Sample ({len(table)} {CELLS[kind]}, {n_solved} solvable at ε, m)",
            ids,
            key=ui.bind("sample", ids[0], valid=lambda v: v in ids),
            on_change=ui.commit,
            args=("sample",),
        )
        epsilon = st.slider(
            "ε: success threshold, P(target = 1) > ε",
            0.50,
            0.99,
            step=0.01,
            key=eps_key,
            on_change=ui.commit,
            args=("eps",),
        )
        m = st.slider(
            "m: minimum support (training count > m)",
            0,
            50,
            key=m_key,
            on_change=ui.commit,
            args=("m",),
        )
        st.multiselect(
            "Freeze (may not change)",
            ui.BEHAVIOUR,
            key=freeze_key,
            on_change=ui.commit,
            args=("freeze",),
            help="variables the search must keep at the sample's own interval",
        )
        if mode == "realisable":
            st.segmented_control(
                "Feasibility checks",
                ui.FEASIBILITY_CHECKS,
                key=feas_key,
                on_change=ui.commit,
                args=("feas",),
                format_func={
                    "all": "walls, people, kinematics",
                    "map": "walls only",
                    "none": "none",
                }.get,
                help="a candidate whose trajectory passes too close to a wall or a person, "
                "or beyond the robot's speed, turn rate or acceleration, is repaired "
                "(clearance) or rejected; docs/counterfactuals.md",
            )
    ui.commit("sample", "eps", "m", "freeze", "feas")

    with ui.user_errors():
        exp = ui.explanation(sample, target, epsilon, m, mode, frozen)
        result = exp.result
        with right:
            status = {
                "solved": ("success", "Solved"),
                "already_high": ("info", "Already high"),
                "no_solution": ("warning", "No solution"),
            }[result.status]
            getattr(st, status[0])(f"**{status[1]}.** " + ui.words_markdown(exp.words))
            k1, k2, k3, k4 = st.columns(4)
            k1.metric("P(start)", f"{result.start_probability:.2f}")
            k2.metric(
                "P(trajectory)",
                "–"
                if result.realised_probability is None
                else f"{result.realised_probability:.2f}",
                help="P(target) of the state the synthesized trajectory really lands in",
            )
            k3.metric("changes", len(result.path))
            k4.metric(
                "behaviours expanded" if mode == "realisable" else "states expanded",
                result.expanded,
            )
            if exp.step_words:
                st.markdown(
                    "**Path** (one single-interval change per step)\n\n" + "\n".join(exp.step_words)
                )  # each already starts "k. "
            st.markdown("**Both searches** (searched state vs the state the trajectory lands in)")
            # two rows: a static table (lighter in the browser than an interactive grid)
            st.table(
                ui.derived("compare_modes", sample, target, epsilon, m, mode, frozen).rename(
                    columns={
                        "p_searched": "P searched",
                        "p_realised": "P trajectory",
                        "support_realised": "support",
                        "valid": "valid (P > ε, support > m)",
                    }
                ),
                hide_index=True,
            )
            if result.status == "solved":
                st.page_link(
                    ui.page("Counterfactual"),
                    label="Watch the counterfactual behaviour",
                    icon=":material/play_circle:",
                )

        # one panel at a time: only the chosen one is computed and sent to the browser
        panels = {
            "steps": "Step through the search",
            "alternatives": "Alternatives",
            "whatif": "What-if editor",
            "sensitivity": "Sensitivity",
        }
        panel = (
            st.segmented_control(
                "Panel",
                list(panels),
                format_func=panels.get,
                label_visibility="collapsed",
                key=ui.bind("panel", "steps", valid=lambda v: v in panels),
                on_change=ui.commit,
                args=("panel",),
            )
            or "steps"
        )
        ui.commit("panel")
        if panel == "steps":
            step_through(sample, epsilon, m, frozen)
        elif panel == "alternatives":
            table = ui.derived("alternatives", sample, target, epsilon, m, mode, frozen)
            if table.empty:
                st.info("No solution at these settings, so no alternatives.")
            else:
                st.caption(
                    f"Every solution with {len(result.path)} single-interval changes "
                    "(the first is the search's); frozen variables never change. "
                    "Proximity: robot displacement from the original (m) and heading "
                    "change (°), frame by frame."
                )
                st.dataframe(
                    table,
                    hide_index=True,
                    column_config={
                        "p_realised": st.column_config.NumberColumn("P trajectory", format="%.2f"),
                        "support_realised": st.column_config.NumberColumn("support", format="%d"),
                        **{
                            c: st.column_config.NumberColumn(c, format="%.2f")
                            for c in ("mean_m", "max_m", "mean_deg", "max_deg")
                        },
                    },
                )
        elif panel == "whatif":
            what_if_editor(sample, exp)
        else:
            space = search_space(a.model, target)
            state = {v: exp.start[v] for v in space.variables}
            fig = figures.tornado_figure(sensitivity(space, state, target), epsilon=epsilon)
            st.plotly_chart(fig, key="tornado")
            ui.figure_downloads(fig, f"sensitivity_{sample}_{target}", "tornado")

        d1, d2 = st.columns(2)
        d1.download_button(
            "Explanation JSON (explain --json)",
            data=lambda: ui.json_bytes(result.to_dict(sample_id=sample)),
            file_name=f"explain_{sample}_{target}.json",
            mime="application/json",
            on_click="ignore",
            icon=":material/download:",
        )
        d2.download_button(
            "Explanation bundle (.zip: JSON, model, figures, animation, report)",
            data=lambda: explanation_bundle(
                a.model,
                a.bundle,
                sample,
                target=target,
                epsilon=epsilon,
                min_support=m,
                mode=mode,
                gif_max_frames=None,
                feasibility=ui.feasibility(),
            ),
            file_name=bundle_file_name(sample, target),
            mime="application/zip",
            on_click="ignore",
            icon=":material/folder_zip:",
            help="Everything a colleague needs to reproduce this explanation.",
        )


@st.fragment
def step_through(sample, epsilon, m, frozen):
    """The step slider and buttons rerun only this part."""
    result = ui.explanation(sample, target, epsilon, m, mode, frozen).result
    n = len(result.trace)
    step_key = ui.bind("step", n, int, lambda v: 0 <= v <= n)

    def _move(delta: int) -> None:
        st.session_state[step_key] = min(n, max(0, st.session_state[step_key] + delta))
        ui.commit("step")

    b1, b2, b3, b4, b5 = st.columns([0.5, 0.5, 0.5, 0.5, 4])
    b1.button(
        "",
        icon=":material/first_page:",
        key="step_first",
        on_click=_move,
        args=(-n,),
        help="start",
        width="stretch",
    )
    b2.button(
        "",
        icon=":material/chevron_left:",
        key="step_back",
        on_click=_move,
        args=(-1,),
        help="back one event",
        width="stretch",
    )
    b3.button(
        "",
        icon=":material/chevron_right:",
        key="step_next",
        on_click=_move,
        args=(1,),
        help="forward one event",
        width="stretch",
    )
    b4.button(
        "",
        icon=":material/last_page:",
        key="step_last",
        on_click=_move,
        args=(n,),
        help="end",
        width="stretch",
    )
    step = (
        b5.slider(
            "Trace event",
            0,
            n,
            key=step_key,
            on_change=ui.commit,
            args=("step",),
            label_visibility="collapsed",
        )
        if n
        else 0
    )
    ui.commit("step")
    fig = ui.derived("search_figure", sample, target, epsilon, m, mode, frozen, step)
    st.plotly_chart(fig, key="search_fig")
    ui.figure_downloads(fig, f"search_{sample}_{target}_{mode}_step{step}", "search")
    said = describe_event(result, step)
    if said:
        st.markdown(f"**Event {step}:** {said}")
    if st.toggle(f"Trace so far as a table ({step} of {n} events)", key="show_trace"):
        st.dataframe(trace_table(result, step), hide_index=True, height=260)
    if result.certificate is not None:
        with st.expander("No-solution certificate", expanded=True):
            st.json(result.to_dict(sample_id=sample)["certificate"])


@st.fragment
def what_if_editor(sample, exp):
    """Set any behaviour interval by hand; its sliders rerun only this part."""
    model = a.model
    variables = search_space(model, "both").variables
    solution = exp.result.realised_state or exp.result.solution

    def _set(values) -> None:
        for v in variables:
            ui.put(f"wi_{v}", int(values[v]))

    keys = {
        v: ui.bind(f"wi_{v}", int(exp.start[v]), int, lambda x, k=model.cardinality_[v]: 0 <= x < k)
        for v in variables
    }
    r1, r2 = st.columns(2)
    r1.button(
        "Reset to the sample",
        icon=":material/restart_alt:",
        on_click=_set,
        args=(dict(exp.start),),
        key="wi_reset",
    )
    r2.button(
        "Jump to the solution",
        icon=":material/flag:",
        on_click=_set,
        args=(solution or dict(exp.start),),
        key="wi_solution",
        disabled=solution is None,
        help="the state the solution's trajectory lands in (realisable) or the "
        "searched state (paper)",
    )
    cols = st.columns(len(variables))
    state = {}
    for col, v in zip(cols, variables):
        k = model.cardinality_[v]
        state[v] = col.select_slider(
            v,
            options=list(range(k)),
            key=keys[v],
            on_change=ui.commit,
            args=(f"wi_{v}",),
            format_func=lambda i, v=v: f"{i}: {model.discretizer_.describe_interval(v, i)}",
        )
    ui.commit(*(f"wi_{v}" for v in variables))
    with ui.user_errors():
        answer = ui.try_state(sample, state, target)
        e, cf = answer["set"], answer["trajectory"]
        m1, m2, m3 = st.columns(3)
        for col, o in zip((m1, m2), OUTCOMES):
            if o in e.probabilities:
                col.metric(f"P({o}) of this state", f"{e.probabilities[o]:.2f}")
        m3.metric("support of this state", e.support)
        real = ", ".join(f"{v} {cf.realised_state[v]}" for v in cf.realised_state)
        st.markdown(
            f"**The trajectory that follows these position and rotation clusters** "
            f"from the sample's start lands in {real}: P({target}) = "
            f"{cf.realised_probability:.2f}, support {cf.realised_support}"
            + (
                ""
                if cf.realised_state == {v: state[v] for v in cf.realised_state}
                else " — not the state set above: the robot cannot set the others."
            )
        )
        fig = figures.paths_figure(cf)
        st.plotly_chart(fig, key="whatif_paths")
        ui.figure_downloads(fig, f"whatif_{sample}", "whatif")


search_view()
