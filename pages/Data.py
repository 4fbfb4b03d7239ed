"""Data: the active bundle (bundled default or an upload), its validation, a summary, and
training or loading a model for it."""

import streamlit as st

import ui
from causalnav import CausalModel, CausalNavError, figures, load_model
from causalnav.model.discretize import DEFAULT_BINS
from causalnav.model.structure import DEFAULT_STRUCTURE_TEXT, structure_for
from causalnav.vocabulary import ESTIMATORS

ui.page_start()  # through app.py's navigation (see ui.page_start)

st.title("Data")


def _use_default():
    ui.use_default("bundle_upload", "model_upload")
    # said in the run this callback precedes (the button, now disabled, returns False in it)
    st.session_state["data_default_restored"] = True


a = ui.active()

# --- choose the data ------------------------------------------------------------------------
with st.container(border=True):
    st.markdown(
        "**Dataset bundle** — a .zip of a bundle folder (`dataset.yaml`, "
        "`episodes.parquet|csv|csv.gz`, optional `maps/`); see docs/bundle-format.md."
    )
    c1, c2 = st.columns([3, 1])
    upload = c1.file_uploader(
        "Upload a bundle (.zip)", type=["zip"], key=ui.uploader_key("bundle_upload")
    )
    if st.session_state.pop("data_default_restored", False):
        st.success(
            "The bundled default dataset and its model are active again; the uploaders "
            "are emptied (upload a file again to use it).",
            icon=":material/check_circle:",
        )
    loaded = ui.upload_once(
        "bundle_upload",
        upload,
        lambda data: ui.load_uploaded_bundle(ui.digest(data), data, upload.name),
        f"The previous dataset ({a.bundle_label}) stays active.",
    )
    if loaded is not None:
        key, bundle = loaded
        a = ui.set_active(bundle=bundle, bundle_key=key, bundle_label=upload.name)
        st.success(
            f"Loaded {upload.name}. The current model ({a.model_label}) is applied to "
            "it; train a new one below if you like.",
            icon=":material/check_circle:",
        )
    # drawn after the upload is handled, so that it is enabled in the run that loads one
    c2.button(
        "Use the bundled default",
        icon=":material/restart_alt:",
        width="stretch",
        disabled=a.bundle_key == "default" and a.model_key == "default",
        on_click=_use_default,
    )

# --- bring your own recordings -------------------------------------------------------------
with st.expander(
    "Bring your own recordings: ROS bags and a ratings sheet (docs/recordings.md)",
    icon=":material/upload_file:",
):
    st.caption(
        "A ROS 1 .bag, a ROS 2 .db3 or .mcap file, or a .zip of a ROS 2 bag folder "
        "(metadata.yaml + storage), and a ratings sheet with one row per rated window. "
        "The topics are listed with a suggested mapping to check and edit; the import "
        "makes a validated bundle you can use here or download. Nothing replaces the "
        "active data until you say so."
    )
    recordings = st.file_uploader(
        "Recordings",
        type=["bag", "db3", "mcap", "zip"],
        accept_multiple_files=True,
        key="rec_upload",
    )
    if recordings:
        first = recordings[0]
        listing = None
        with ui.user_errors():
            listing = ui.recording_listing(
                ui.digest(first.getvalue()), first.getvalue(), first.name
            )
        if listing is not None:
            st.dataframe(ui.listing_table(listing), hide_index=True)
            for note in listing.notes:
                st.caption(f"note: {note}")
            mapping_key = f"rec_mapping_{ui.digest(first.getvalue())[:16]}"
            mapping = st.text_area(
                "Mapping (YAML; suggested for the topics recognised, check every line)",
                listing.suggested_mapping,
                height=260,
                key=mapping_key,
            )
            sheet = st.file_uploader("Ratings sheet (.csv)", type=["csv"], key="rec_ratings")
            if sheet is not None and st.button(
                "Import", type="primary", icon=":material/input:", key="rec_import"
            ):
                with ui.user_errors():
                    imported = ui.import_recordings(
                        tuple((r.getvalue(), r.name) for r in recordings), sheet.getvalue(), mapping
                    )
                    st.session_state["rec_bundle"] = imported
            imported = st.session_state.get("rec_bundle")
            if imported is not None:
                key, rec_bundle = imported
                st.success(
                    f"Imported {rec_bundle.meta.name}: {len(rec_bundle.sample_ids)} windows.",
                    icon=":material/check_circle:",
                )
                st.code(str(rec_bundle.summary()), language=None)
                preview = figures.trajectories_figure(rec_bundle, rec_bundle.sample_ids[:1])
                st.plotly_chart(preview, key="rec_preview")
                u1, u2 = st.columns(2)
                if u1.button("Use this data", icon=":material/done_all:", key="rec_use"):
                    ui.set_active(
                        bundle=rec_bundle,
                        bundle_key=key,
                        bundle_label=f"{rec_bundle.meta.name} (imported)",
                    )
                    st.session_state.pop("rec_bundle", None)
                    st.rerun()
                u2.download_button(
                    "Download the bundle (.zip)",
                    data=lambda: ui.bundle_zip(rec_bundle),
                    file_name=f"{rec_bundle.meta.name}.zip",
                    mime="application/zip",
                    on_click="ignore",
                    icon=":material/download:",
                    key="rec_download",
                )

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
    st.caption(
        "Every check of docs/bundle-format.md passed (a bundle with any problem is "
        "refused as a whole, with every problem listed)."
    )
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
        bins = {
            v: col.number_input(f"Λ {v}", 2, 30, int(current.get(v, d)), key=f"bins_{v}")
            for col, (v, d) in zip(cols, DEFAULT_BINS.items())
        }
        c1, c2, c3, c4 = st.columns(4)
        estimator = c1.selectbox("Estimator", ESTIMATORS)
        ess = c2.number_input("BDeu equivalent sample size", 0.1, 1000.0, 10.0)
        test_size = c3.number_input("Held-out samples", 0, 2000, 120)
        seed = c4.number_input("Seed", 0, 2**31 - 1, 0)
        structure = st.text_area(
            "Structure (one 'parents -> child' per line)", DEFAULT_STRUCTURE_TEXT, height=170
        )
        go = st.form_submit_button("Train", type="primary", icon=":material/model_training:")
    if go:
        with st.status("Training: features, discretization, CPDs…") as status:
            try:
                # the structure may name any rating the bundle declares (surprise, ...)
                structure = structure_for(structure, [r.name for r in bundle.declared_ratings])
                model = CausalModel(
                    bins=bins,
                    structure=structure,
                    estimator=estimator,
                    equivalent_sample_size=ess,
                    test_size=int(test_size),
                    random_state=int(seed),
                ).fit(bundle)
            except CausalNavError as err:
                status.update(label="Training refused", state="error")
                st.error(f"{err}\n\nThe previous model stays active.", icon=":material/error:")
            else:
                text = model.to_json()
                ui.set_active(
                    model=model,
                    model_key=ui.digest(text.encode()),
                    model_label=f"trained on {bundle.meta.name} in this session",
                )
                status.update(label="Trained", state="complete")
                st.rerun()


def _checked_model(data: bytes, name: str):
    model = load_model(data, name=name)
    model.encode(bundle)  # the model must be able to read the active data
    return model


with load:
    up = st.file_uploader(
        "Load a model artifact (.json)", type=["json"], key=ui.uploader_key("model_upload")
    )
    loaded = ui.upload_once(
        "model_upload",
        up,
        lambda data: _checked_model(data, up.name),
        "The previous model stays active.",
        context=a.bundle_key,
    )
    if loaded is not None:
        key, model = loaded
        ui.set_active(model=model, model_key=key, model_label=up.name)
        st.rerun()
    st.download_button(
        "Save the active model (JSON artifact)",
        data=lambda: a.model.to_json(),
        file_name="causalnav_model.json",
        mime="application/json",
        on_click="ignore",
        icon=":material/download:",
    )
