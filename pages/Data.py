"""Data: the active bundle (bundled default or an upload), its validation, a summary, and
training or loading a model for it."""

import streamlit as st

import ui
from causalnav import CausalModel, CausalNavError, figures, load_model
from causalnav.model.structure import DEFAULT_STRUCTURE_TEXT
from causalnav.model.discretize import DEFAULT_BINS
from causalnav.vocabulary import ESTIMATORS

ui.page_start()  # through app.py's navigation (see ui.page_start)

st.title("Data")
a = ui.active()

# --- choose the data ------------------------------------------------------------------------
with st.container(border=True):
    st.markdown("**Dataset bundle** — a .zip of a bundle folder (`dataset.yaml`, "
                "`episodes.parquet|csv|csv.gz`, optional `maps/`); see docs/bundle-format.md.")
    c1, c2 = st.columns([3, 1])
    upload = c1.file_uploader("Upload a bundle (.zip)", type=["zip"], key="bundle_upload")
    if c2.button("Use the bundled default", icon=":material/restart_alt:", width="stretch",
                 disabled=a.bundle_key == "default" and a.model_key == "default"):
        st.session_state.pop("active", None)
        st.session_state.pop("bundle_upload_done", None)
        st.rerun()
    failed = st.session_state.get("bundle_upload_failed", (None, ""))
    if upload is not None and failed[0] == upload.file_id:
        st.error(failed[1], icon=":material/error:")  # refused already: not validated again
    elif upload is not None and st.session_state.get("bundle_upload_done") != upload.file_id:
        data = upload.getvalue()
        try:
            bundle = ui.load_uploaded_bundle(ui.digest(data), data, upload.name)
        except CausalNavError as err:
            message = f"{err}\n\nThe previous dataset ({a.bundle_label}) stays active."
            st.session_state["bundle_upload_failed"] = (upload.file_id, message)
            st.error(message, icon=":material/error:")
        else:
            st.session_state["bundle_upload_done"] = upload.file_id
            a = ui.set_active(bundle=bundle, bundle_key=ui.digest(data), bundle_label=upload.name)
            st.success(f"Loaded {upload.name}. The current model ({a.model_label}) is applied to "
                       "it; train a new one below if you like.", icon=":material/check_circle:")

# --- summary --------------------------------------------------------------------------------
bundle = a.bundle
s = bundle.summary()
st.subheader(bundle.meta.name)
if bundle.meta.description:
    st.caption(bundle.meta.description)
k = st.columns(5)
k[0].metric("participants", s.participants)
k[1].metric("samples", s.samples)
k[2].metric("frames", f"{s.frames:,}")
k[3].metric("high competence", ui.percent(s.share_high_competence))
k[4].metric("high intention", ui.percent(s.share_high_intention))
with st.expander("Validation report"):
    st.code(str(s), language=None)
    st.caption("Every check of docs/bundle-format.md passed (a bundle with any problem is "
               "refused as a whole, with every problem listed).")
examples = bundle.sample_ids[: min(24, len(bundle.sample_ids))]
traj = figures.trajectories_figure(bundle, examples)
st.plotly_chart(traj, key="trajectories")
ui.figure_downloads(traj, "example_trajectories", "traj")

# --- the model ------------------------------------------------------------------------------
st.subheader("Model")
st.caption(f"Active: {a.model_label}.")
train, load = st.tabs(["Train on this data", "Load / save a model artifact"])
with train:
    with st.form("train"):
        cols = st.columns(len(DEFAULT_BINS))
        current = getattr(a.model, "bins", None) or {}
        bins = {v: col.number_input(f"Λ {v}", 2, 30, int(current.get(v, d)), key=f"bins_{v}")
                for col, (v, d) in zip(cols, DEFAULT_BINS.items())}
        c1, c2, c3, c4 = st.columns(4)
        estimator = c1.selectbox("Estimator", ESTIMATORS)
        ess = c2.number_input("BDeu equivalent sample size", 0.1, 1000.0, 10.0)
        test_size = c3.number_input("Held-out samples", 0, 2000, 120)
        seed = c4.number_input("Seed", 0, 2**31 - 1, 0)
        structure = st.text_area("Structure (one 'parents -> child' per line)",
                                 DEFAULT_STRUCTURE_TEXT, height=170)
        go = st.form_submit_button("Train", type="primary", icon=":material/model_training:")
    if go:
        with st.status("Training: features, discretization, CPDs…") as status:
            try:
                model = CausalModel(bins=bins, structure=structure, estimator=estimator,
                                    equivalent_sample_size=ess, test_size=int(test_size),
                                    random_state=int(seed)).fit(bundle)
            except CausalNavError as err:
                status.update(label="Training refused", state="error")
                st.error(f"{err}\n\nThe previous model stays active.", icon=":material/error:")
            else:
                text = model.to_json()
                ui.set_active(model=model, model_key=ui.digest(text.encode()),
                              model_label=f"trained on {bundle.meta.name} in this session")
                status.update(label="Trained", state="complete")
                st.rerun()
with load:
    up = st.file_uploader("Load a model artifact (.json)", type=["json"], key="model_upload")
    if up is not None and st.session_state.get("model_upload_done") != up.file_id:
        try:
            model = load_model(up.getvalue(), name=up.name)
            model.encode(bundle)  # the model must be able to read the active data
        except CausalNavError as err:
            st.error(f"{err}\n\nThe previous model stays active.", icon=":material/error:")
        else:
            st.session_state["model_upload_done"] = up.file_id
            ui.set_active(model=model, model_key=ui.digest(up.getvalue()), model_label=up.name)
            st.rerun()
    st.download_button("Save the active model (JSON artifact)", data=lambda: a.model.to_json(),
                       file_name="causalnav_model.json", mime="application/json",
                       on_click="ignore", icon=":material/download:")
