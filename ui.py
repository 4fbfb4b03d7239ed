"""Shared helpers of the dashboard (Streamlit-only; the library never imports this).

* navigation: ``PAGES`` (app.py builds ``st.navigation`` from it);
* what is loaded: the active bundle and model live in ``st.session_state``; the bundled
  default is loaded once per server (``st.cache_resource``) and never mutated;
* shareable state: values such as the sample, target, ε, m and step are kept in the URL
  (``st.query_params``) so a link reopens the same view;
* downloads: every figure offers PNG/SVG/PDF/HTML through ``causalnav.export``.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import inspect
import os
import runpy
import threading
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import plotly.graph_objects as go
import streamlit as st

from causalnav import CausalNavError, load_bundle, load_model
from causalnav.export import MIME_TYPES as MIME
from causalnav.vocabulary import EXPLAIN_TARGETS, FEASIBILITY_CHECKS, MODES, OUTCOMES

ROOT = Path(__file__).resolve().parent
# The bundle and model the dashboard opens on; CAUSALNAV_BUNDLE / CAUSALNAV_MODEL override them
# (e.g. to open a lab's own data by default).
DEFAULT_BUNDLE = Path(os.environ.get("CAUSALNAV_BUNDLE", ROOT / "assets" / "robot_following_sim"))
DEFAULT_MODEL = Path(
    os.environ.get("CAUSALNAV_MODEL", ROOT / "assets" / "robot_following_sim.model.json")
)
DEFAULT_REPORT = ROOT / "assets" / "robot_following_sim.evaluation.json"
DEFAULT_STUDY = ROOT / "assets" / "robot_following_sim.study.json"
DEFAULT_STRUCTURE_REPORT = ROOT / "assets" / "robot_following_sim.structure.json"
TARGETS = EXPLAIN_TARGETS  # causalnav.vocabulary; the first is the default
# (the choices for a model come from its outcomes: targets(model))
BEHAVIOUR = (
    "robot_pos_change",
    "robot_rotation_change",
    "total_robot_rotation",
    "initial_robot_rotation",
)
# URL state the Explain and Counterfactual pages share: name -> (default, parse, valid), the
# arguments of bind(), so a link to either page reopens the same search.
SEARCH_STATE = {
    "target": (TARGETS[0], str, lambda v: v in targets()),
    "eps": (0.9, float, lambda v: 0 < v < 1),
    "m": (5, int, lambda v: 0 <= v <= 50),
    "mode": (MODES[0], str, lambda v: v in MODES),
    # realisable mode's feasibility checks (all, map, none)
    "feas": (FEASIBILITY_CHECKS[0], str, lambda v: v in FEASIBILITY_CHECKS),
    # variables the user freezes (may not change), comma-separated in the URL
    "freeze": (
        [],
        lambda raw: [x for x in raw.split(",") if x],
        lambda v: isinstance(v, list) and all(x in BEHAVIOUR for x in v),
    ),
}


# --- caching --------------------------------------------------------------------------------


def cache_resource(**options):
    """``st.cache_resource(**options)``, its function always called with every argument by
    name. Streamlit builds an ``inspect.signature`` of the function for each positional
    argument of each call to name it in the cache key (~70 per /Explain run, a fifth of the
    page's own time in a profile of 8 sessions); a keyword argument is named already. The
    cache keys are those of the same call by position (name, then value, in order)."""

    def decorate(fn):
        cached = st.cache_resource(**options)(fn)
        params = inspect.signature(fn).parameters.values()
        if any(p.kind in (p.VAR_POSITIONAL, p.POSITIONAL_ONLY) for p in params):
            raise TypeError(f"{fn.__name__}: every argument of a cached function needs a name")
        names = tuple(p.name for p in params if p.kind is p.POSITIONAL_OR_KEYWORD)

        @functools.wraps(fn)
        def call(*args, **kwargs):
            return cached(**dict(zip(names, args)), **kwargs)

        call.clear = cached.clear  # type: ignore[attr-defined]
        return call

    return decorate


# --- what is loaded -------------------------------------------------------------------------


@dataclass(frozen=True)
class Active:
    """The bundle and model this session works on, with cache keys and labels."""

    bundle: Any
    model: Any
    bundle_key: str
    model_key: str
    bundle_label: str
    model_label: str


@cache_resource(show_spinner="Loading the bundled default dataset and model…")
def _default_pair():
    return load_bundle(DEFAULT_BUNDLE), load_model(DEFAULT_MODEL)


def active() -> Active:
    """The session's active bundle and model (the bundled default until the user loads more)."""
    ss = st.session_state
    if "active" not in ss:
        bundle, model = _default_pair()
        ss["active"] = Active(
            bundle, model, "default", "default", "bundled default (simulated)", "bundled default"
        )
    return ss["active"]


def set_active(**changes) -> Active:
    """Replace parts of the active state (only after the new part loaded successfully)."""
    from dataclasses import replace

    st.session_state["active"] = replace(active(), **changes)
    return st.session_state["active"]


def digest(data: bytes) -> str:
    """The cache key of uploaded or trained content: its full SHA-256. Every cached function
    below is shared by all sessions, so it is keyed by what the data *is*, never by who
    loaded it: two sessions see the same result only for byte-identical inputs."""
    return hashlib.sha256(data).hexdigest()


def upload_once(
    name: str, upload, load: Callable[[bytes], Any], kept: str, *, context: Any = None
) -> tuple[str, Any] | None:
    """Load an uploaded file once, whether it is accepted or refused.

    Streamlit reruns the page on every widget change with the file still in its uploader;
    ``load(data)`` runs only for an upload not seen before (by its file id; a refusal also by
    ``context``, what else the check depends on, e.g. the active bundle's key). What was
    refused is remembered with its message (``st.session_state[name + "_failed"]``) and shown
    again on each rerun without loading the file again; what was accepted is remembered by
    file id (``name + "_done"``).

    Parameters
    ----------
    name : str
        The uploader's name (``"bundle_upload"``, ``"model_upload"``); its widget key is
        :func:`uploader_key` of it.
    upload : UploadedFile or None
        What ``st.file_uploader`` returned.
    load : callable
        ``load(data) -> value``; raises :class:`CausalNavError` to refuse the file.
    kept : str
        What stays active after a refusal, said after the error's own message.

    Returns
    -------
    (str, value) or None
        The content digest (:func:`digest`) and ``load``'s value the one run the upload is
        accepted (the caller makes it active); None otherwise (no upload, one already
        accepted, or a refusal, which is shown with ``st.error``).
    """
    if upload is None:
        return None
    ss = st.session_state
    failed = ss.get(f"{name}_failed", (None, ""))
    if failed[0] == (upload.file_id, context):
        st.error(failed[1], icon=":material/error:")  # refused already: not loaded again
        return None
    if ss.get(f"{name}_done") == upload.file_id:
        return None
    data = upload.getvalue()
    try:
        value = load(data)
    except CausalNavError as err:
        message = f"{err}\n\n{kept}"
        ss[f"{name}_failed"] = ((upload.file_id, context), message)
        st.error(message, icon=":material/error:")
        return None
    ss[f"{name}_done"] = upload.file_id
    return digest(data), value


def uploader_key(name: str) -> str:
    """The widget key of uploader ``name``: ``name`` itself until :func:`clear_upload`
    empties it, then ``name`` with the number of times it was emptied."""
    cleared = st.session_state.get(f"{name}_cleared", 0)
    return f"{name}_{cleared}" if cleared else name


def clear_upload(name: str) -> None:
    """Empty uploader ``name``, so the file still in it is neither shown nor loaded again.

    Streamlit lets no code set an uploader's value; drawn under a new key
    (:func:`uploader_key`) it is a new, empty widget and the old one's file is dropped. Only a
    new upload loads then. What :func:`upload_once` remembered of the old file is forgotten.
    """
    ss = st.session_state
    ss[f"{name}_cleared"] = ss.get(f"{name}_cleared", 0) + 1
    ss.pop(f"{name}_done", None)
    ss.pop(f"{name}_failed", None)


def use_default(*uploaders: str) -> None:
    """Make the bundled default bundle and model active again and empty ``uploaders``
    (:func:`clear_upload`): a file still in one would otherwise be loaded again. A button's
    ``on_click``, so the page's run after it draws the emptied uploaders."""
    st.session_state.pop("active", None)
    for name in uploaders:
        clear_upload(name)


@cache_resource(max_entries=8, show_spinner="Validating the uploaded bundle…")
def load_uploaded_bundle(key: str, _data: bytes, name: str):
    """Load an uploaded .zip bundle (cached by content digest ``key``). A refused upload
    raises (nothing is cached); the resource limits of ``causalnav.data.limits`` keep a hostile
    file from tying up the server (docs/bundle-format.md, "Limits")."""
    return load_bundle(_data, name=name)


@cache_resource(max_entries=16, show_spinner="Predicting every sample…")
def predictions(bundle_key: str, model_key: str, _bundle, _model):
    """The model's predictions for every sample of the bundle, with a ``split`` column."""
    table = _model.predict(_bundle)
    table["split"] = _model.split_of(table["sample_id"])
    return table


@cache_resource(max_entries=16, show_spinner=False)
def _codes(bundle_key: str, model_key: str, _bundle, _model):
    return _model.encode(_bundle)


@cache_resource(max_entries=4, show_spinner=False)
def _structure_report(bundle_key: str, model_key: str, n_bootstrap: int, _bundle, _model):
    from causalnav.evaluation.structure import check_structure

    seed = _model.random_state if isinstance(_model.random_state, int) else 0
    # the model's own training split: its Λ, hold-out size and seed
    return check_structure(
        _bundle,
        structure=_model.structure_,
        bins=dict(_model.discretizer_.bins_),
        estimator=_model.estimator,
        test_size=int(_model.test_size),
        random_state=seed,
        n_bootstrap=n_bootstrap,
        n_jobs=1,
        progress=False,
    )


def stored_structure_report():
    """The stored structure report if it was made for the active bundle and DAG, else None."""
    from causalnav.evaluation.structure import StructureReport

    a = active()
    if a.bundle_key != "default" or not DEFAULT_STRUCTURE_REPORT.exists():
        return None
    stored = StructureReport.from_json(DEFAULT_STRUCTURE_REPORT)
    if stored.bundle == a.bundle.meta.name and tuple(stored.structure) == tuple(
        a.model.structure_.edges
    ):
        return stored
    return None


def structure_report(n_bootstrap: int):
    """Check the active model's DAG against the active bundle (cached by content keys)."""
    a = active()
    return _structure_report(a.bundle_key, a.model_key, int(n_bootstrap), a.bundle, a.model)


def targets(model=None) -> tuple[str, ...]:
    """The search targets of ``model`` (default: the active one): each of its outcomes,
    ``both`` (competence and intention) and, with a further outcome, all of them at once
    (comma-separated). The default model's are :data:`TARGETS`."""
    model = active().model if model is None else model
    outcomes = tuple(getattr(model, "outcomes_", OUTCOMES))
    every = (",".join(outcomes),) if len(outcomes) > len(OUTCOMES) else ()
    return (*outcomes, "both", *every)


def sample_codes(sample_id: str) -> dict:
    """The interval codes of one sample with the active bundle and model (cached encoding)."""
    a = active()
    row = _codes(a.bundle_key, a.model_key, a.bundle, a.model).loc[sample_id]
    return {v: int(row[v]) for v in row.index if v not in getattr(a.model, "outcomes_", OUTCOMES)}


@cache_resource(max_entries=16, show_spinner="Predicting sliding windows…")
def _timeline(bundle_key: str, model_key: str, step: float, _bundle, _model):
    from causalnav import predict_timeline

    return predict_timeline(_model, _bundle, step=step)


def timeline(step: float):
    """:func:`causalnav.predict_timeline` of every sample of the active bundle with the
    active model (each sample a run), cached per bundle, model and step."""
    a = active()
    return _timeline(a.bundle_key, a.model_key, float(step), a.bundle, a.model)


def bundle_zip(bundle) -> bytes:
    """A bundle as the bytes of a .zip the Data page loads back (dataset.yaml + episodes.csv)."""
    import tempfile

    from causalnav import write_bundle
    from causalnav.export import zip_bytes

    with tempfile.TemporaryDirectory() as tmp:
        folder = write_bundle(bundle, Path(tmp) / "bundle", "csv")
        return zip_bytes(
            {
                p.relative_to(folder).as_posix(): p.read_bytes()
                for p in sorted(folder.rglob("*"))
                if p.is_file()
            }
        )


@cache_resource(max_entries=8, show_spinner="Reading the recording's topics…")
def recording_listing(key: str, _data: bytes, name: str):
    """``list_topics`` of an uploaded recording (cached by content digest ``key``)."""
    from causalnav.data.recordings.uploads import list_upload

    return list_upload(_data, name)


def listing_table(listing):
    """The ``import bag --list`` table of a listing, as a DataFrame."""
    import pandas as pd

    return pd.DataFrame(
        [
            {
                "topic": t.topic,
                "type": t.msgtype,
                "count": t.count,
                "rate Hz": round(t.rate_hz, 2),
                "from s": round(t.start_s, 3),
                "to s": round(t.end_s, 3),
            }
            for t in listing.topics
        ]
    )


@cache_resource(max_entries=4, show_spinner="Importing the recordings…")
def _import(key: str, _recordings, _ratings: bytes, _mapping: str):
    from causalnav.data.recordings.uploads import import_upload

    return import_upload(_recordings, _ratings, _mapping)


def import_recordings(recordings: tuple, ratings: bytes, mapping: str):
    """(content key, Bundle) of uploaded recordings + ratings + mapping text, cached by the
    digest of all three (shared across sessions only for byte-identical inputs)."""
    h = hashlib.sha256()
    for data, name in recordings:
        h.update(hashlib.sha256(data).digest() + name.encode() + b"\0")
    h.update(hashlib.sha256(ratings).digest() + mapping.encode())
    key = h.hexdigest()
    return key, _import(key, recordings, ratings, mapping)


def current_predictions():
    a = active()
    return predictions(a.bundle_key, a.model_key, a.bundle, a.model)


@cache_resource(max_entries=512, show_spinner=False)
def _explanation(
    bundle_key,
    model_key,
    sample_id,
    target,
    epsilon,
    min_support,
    mode,
    frozen,
    feasibility,
    _bundle,
    _model,
):
    from causalnav.search.explain import explain_sample

    return explain_sample(
        _model,
        _bundle,
        sample_id,
        target=target,
        epsilon=epsilon,
        min_support=min_support,
        mode=mode,
        immutable=frozen,
        feasibility=feasibility,
    )


@cache_resource(max_entries=64, show_spinner=False)
def _search_table(
    bundle_key,
    model_key,
    sample_ids,
    target,
    epsilon,
    min_support,
    mode,
    frozen,
    feasibility,
    _bundle,
    _model,
):
    from causalnav.search.explain import search_overview

    return search_overview(
        _model,
        _bundle,
        sample_ids,
        target=target,
        epsilon=epsilon,
        min_support=min_support,
        mode=mode,
        immutable=frozen,
        feasibility=feasibility,
    )


def limits():
    """The active bundle's FeasibilityLimits with every check (its robots' statistics are
    computed once per model and bundle)."""
    from causalnav.search.synthesis import bundle_limits

    a = active()
    return bundle_limits(a.model, a.bundle)


def feasibility() -> str:
    """The realisable search's checks this session uses (URL state ``feas``)."""
    value = get("feas", FEASIBILITY_CHECKS[0])
    return value if value in FEASIBILITY_CHECKS else FEASIBILITY_CHECKS[0]


def search_table(
    sample_ids: tuple,
    target: str,
    epsilon: float,
    min_support: int,
    mode: str = "realisable",
    frozen: tuple = (),
):
    """Search status of many samples (cached) with the active bundle and model."""
    a = active()
    return _search_table(
        a.bundle_key,
        a.model_key,
        tuple(sample_ids),
        target,
        float(epsilon),
        int(min_support),
        mode,
        tuple(frozen),
        feasibility(),
        a.bundle,
        a.model,
    )


@cache_resource(max_entries=64, show_spinner=False)
def _ranked(
    bundle_key,
    model_key,
    target,
    held_out,
    cell,
    epsilon,
    min_support,
    mode,
    frozen,
    feasibility,
    _bundle,
    _model,
):
    from causalnav.search.explain import low_samples, rank_by_search

    preds = predictions(bundle_key, model_key, _bundle, _model)
    listed = low_samples(preds, target, held_out=held_out, cell=cell)
    outcomes = OUTCOMES if target == "both" else tuple(target.split(","))
    overview = _search_table(
        bundle_key,
        model_key,
        tuple(listed["sample_id"]),
        target,
        epsilon,
        min_support,
        mode,
        frozen,
        feasibility,
        _bundle,
        _model,
    )
    return rank_by_search(
        listed[
            ["sample_id", "participant_id"]
            + [f"p_{o}" for o in outcomes]
            + [f"{o}_true" for o in outcomes]
        ],
        overview,
    )


def ranked_samples(
    target: str,
    held_out: bool,
    cell: str,
    epsilon: float,
    min_support: int,
    mode: str = "realisable",
    frozen: tuple = (),
):
    """The Explain page's list: the samples predicted low (``low_samples``) with their
    search outcome at these settings, solvable ones first (``rank_by_search``), cached by
    the same inputs (it was rebuilt on every run)."""
    a = active()
    return _ranked(
        a.bundle_key,
        a.model_key,
        target,
        bool(held_out),
        cell,
        float(epsilon),
        int(min_support),
        mode,
        tuple(frozen),
        feasibility(),
        a.bundle,
        a.model,
    )


def first_solvable(
    target: str, epsilon: float, min_support: int, mode: str = "realisable", frozen: tuple = ()
) -> str | None:
    """The first held-out sample predicted low (for ``target``) that the search solves."""
    from causalnav.search.explain import low_samples

    low = low_samples(current_predictions(), target)
    table = search_table(tuple(low["sample_id"]), target, epsilon, min_support, mode, frozen)
    solved = table.loc[table["status"] == "solved", "sample_id"]
    return None if solved.empty else str(solved.iloc[0])


def explanation(
    sample_id: str,
    target: str,
    epsilon: float,
    min_support: int,
    mode: str = "realisable",
    frozen: tuple = (),
):
    """The (cached) search and explanation of one sample with the active bundle and model."""
    a = active()
    return _explanation(
        a.bundle_key,
        a.model_key,
        sample_id,
        target,
        float(epsilon),
        int(min_support),
        mode,
        tuple(frozen),
        feasibility(),
        a.bundle,
        a.model,
    )


@cache_resource(max_entries=256, show_spinner=False)
def _cached(kind, bundle_key, model_key, args, _bundle, _model, _explanation):
    """What the Explain page derives from an explanation, cached by the same inputs."""
    from causalnav import figures
    from causalnav.search.explain import alternatives, compare_modes, figure_space

    if kind == "alternatives":
        return alternatives(_model, _bundle, _explanation)
    if kind == "compare_modes":
        return compare_modes(_explanation)
    if kind == "search_figure":
        return figures.search_figure(
            _explanation.result, args[-1], space=figure_space(_model, _explanation)
        )
    raise ValueError(kind)  # pragma: no cover - a typo in a page


def derived(
    kind: str,
    sample_id: str,
    target: str,
    epsilon: float,
    min_support: int,
    mode: str,
    frozen: tuple = (),
    *extra,
):
    """``alternatives``, ``compare_modes`` or ``search_figure`` (``extra = (step,)``) of an
    explanation, cached; shared across sessions only through identical bundle and model
    keys."""
    a = active()
    exp = explanation(sample_id, target, epsilon, min_support, mode, frozen)
    args = (
        sample_id,
        target,
        float(epsilon),
        int(min_support),
        mode,
        tuple(frozen),
        feasibility(),
        *extra,
    )
    return _cached(kind, a.bundle_key, a.model_key, args, a.bundle, a.model, exp)


@cache_resource(max_entries=256, show_spinner=False)
def _try_state(bundle_key, model_key, sample_id, state_items, target, _bundle, _model):
    from causalnav.search.explain import try_state

    return try_state(_model, _bundle, sample_id, dict(state_items), target=target)


def try_state(sample_id: str, state: dict, target: str):
    """:func:`causalnav.search.explain.try_state` with the active bundle and model (cached)."""
    a = active()
    return _try_state(
        a.bundle_key,
        a.model_key,
        sample_id,
        tuple(sorted(state.items())),
        target,
        a.bundle,
        a.model,
    )


@cache_resource(max_entries=64, show_spinner="Synthesizing the counterfactual behaviour…")
def _counterfactual(
    bundle_key,
    model_key,
    sample_id,
    target,
    epsilon,
    min_support,
    mode,
    follower,
    frozen,
    feasibility,
    _explanation,
    _bundle,
    _model,
):
    from causalnav.search.synthesis import synthesize

    return synthesize(
        _model, _bundle, sample_id, _explanation.result, target=target, follower=follower
    )


def counterfactual(
    sample_id: str,
    target: str,
    epsilon: float,
    min_support: int,
    follower: str = "replay",
    mode: str = "realisable",
    frozen: tuple = (),
):
    a = active()
    exp = explanation(sample_id, target, epsilon, min_support, mode, frozen)
    return _counterfactual(
        a.bundle_key,
        a.model_key,
        sample_id,
        target,
        float(epsilon),
        int(min_support),
        mode,
        follower,
        tuple(frozen),
        feasibility(),
        exp,
        a.bundle,
        a.model,
    )


@cache_resource(max_entries=64, show_spinner=False)
def _counterfactual_figure(bundle_key, model_key, key, kind, options, _counterfactual):
    from causalnav import figures

    if kind == "topdown":
        return figures.topdown_animation(
            _counterfactual, occupancy_map=_counterfactual.occupancy_map, **dict(options)
        )
    if kind == "clearance":
        return figures.clearance_figure(_counterfactual)
    raise ValueError(kind)  # pragma: no cover - a typo in a page


class _ChartFigure(go.Figure):
    """A copy of a cached figure for ``st.plotly_chart`` alone, which calls ``to_dict()`` on
    every run: a deep copy (15.7 ms for the Counterfactual page's 41-frame animation, of a
    run's ~45 ms of server CPU). This one answers from the one copy made when it was built;
    that dict is shared by every session and nothing may change it, so downloads and
    exports get the figure itself (its ``to_dict()`` is theirs to change)."""

    def __init__(self, fig: go.Figure) -> None:
        super().__init__(fig)
        self._shown = super().to_dict()

    def to_dict(self) -> dict:
        return self._shown


@cache_resource(max_entries=64, show_spinner=False)
def _counterfactual_chart(bundle_key, model_key, key, kind, options, _figure):
    return _ChartFigure(_figure)


def counterfactual_chart(kind: str, cf, key: tuple, **options):
    """What ``st.plotly_chart`` is given for :func:`counterfactual_figure` (same arguments):
    the same figure, without its deep copy on every run."""
    a = active()
    fig = counterfactual_figure(kind, cf, key, **options)
    return _counterfactual_chart(
        a.bundle_key, a.model_key, key, kind, tuple(sorted(options.items())), fig
    )


def counterfactual_figure(kind: str, cf, key: tuple, **options):
    """The Counterfactual page's figures of ``cf`` (``topdown``: the animation, with
    ``view`` and ``layout``; ``clearance``), cached by the same inputs as ``cf``: building
    the animation took 0.24 s of every 0.4 s run of the page (benchmarks/README.md). Shared
    between sessions only through identical bundle and model keys; never mutate it."""
    a = active()
    return _counterfactual_figure(
        a.bundle_key, a.model_key, key, kind, tuple(sorted(options.items())), cf
    )


@cache_resource(max_entries=64, show_spinner=False)
def _plan_file(bundle_key, model_key, key, ext, _counterfactual):
    import tempfile

    from causalnav.export.plan import plan_of, write_plan

    with tempfile.TemporaryDirectory(prefix="causalnav-plan-") as tmp:
        return write_plan(plan_of(_counterfactual), Path(tmp) / f"plan{ext}").read_bytes()


def plan_file(cf, key: tuple, ext: str) -> bytes:
    """The plan of counterfactual ``cf`` as a file (``ext``: .mcap, .db3, .bag, .csv),
    cached by the same inputs as ``cf``."""
    a = active()
    return _plan_file(a.bundle_key, a.model_key, key, ext, cf)


@contextlib.contextmanager
def user_errors():
    """Show a user mistake as ``st.error`` (no traceback); everything loaded stays loaded."""
    try:
        yield
    except CausalNavError as err:
        st.error(str(err), icon=":material/error:")


#: The dashboard's pages for ``st.navigation`` (app.py): file, title, icon, URL path. Each file
#: in ``pages/`` is named after its URL path (the default page, URL path "", after its title):
#: Streamlit 1.68 shows "Page not found" on a direct link when they differ.
PAGES = (
    ("pages/Overview.py", "Overview", ":material/home:", ""),
    ("pages/Data.py", "Data", ":material/table:", "Data"),
    ("pages/Model.py", "Model", ":material/account_tree:", "Model"),
    ("pages/Clusters.py", "Clusters", ":material/scatter_plot:", "Clusters"),
    ("pages/Explain.py", "Explain", ":material/manage_search:", "Explain"),
    ("pages/Counterfactual.py", "Counterfactual", ":material/route:", "Counterfactual"),
    ("pages/Timeline.py", "Timeline", ":material/timeline:", "Timeline"),
    ("pages/Evaluation.py", "Evaluation", ":material/analytics:", "Evaluation"),
)


# Set while app.py's st.navigation runs a page, in the thread of that run (each script run
# has its own thread; nothing here is shared between sessions).
_entry = threading.local()


@contextlib.contextmanager
def through_app():
    """app.py runs the chosen page inside this block (see :func:`page_start`)."""
    _entry.active = True
    try:
        yield
    finally:
        _entry.active = False


def page_start() -> None:
    """The first call of every page file: make sure the page runs through app.py.

    With a ``pages/`` folder Streamlit 1.68 runs a page file by itself, without the entry
    point, in its older multipage mode: on the first run of a freshly started server (until
    any session has called ``st.navigation``) and on every ``AppTest`` run. The page would
    then lack app.py's page config, navigation and sidebar; so it runs app.py instead, which
    runs this page again through ``st.navigation``, and stops.
    """
    if not getattr(_entry, "active", False):
        runpy.run_path(str(ROOT / "app.py"), run_name="__main__")
        st.stop()


def page(name: str) -> str:
    """The file of the page titled ``name`` (for ``st.page_link`` / ``st.switch_page``)."""
    return next(path for path, title, _, _ in PAGES if title == name)


def sidebar() -> None:
    """Below the navigation: what the session has loaded."""
    a = active()
    with st.sidebar:
        st.caption(f"**Data:** {a.bundle_label}  \n**Model:** {a.model_label}")


# --- shareable state in the URL -------------------------------------------------------------


def bind(
    name: str,
    default: Any,
    parse: Callable[[str], Any] = str,
    valid: Callable[[Any], bool] = lambda v: True,
) -> str:
    """Prepare widget state ``name`` from the URL and return the widget key to use.

    The canonical value lives in ``st.session_state["_state_<name>"]`` (widget values are
    dropped by Streamlit when a page does not draw the widget); the URL wins the first time
    the session sees it, so a shared link restores the view.
    """
    ss = st.session_state
    canon, widget = f"_state_{name}", f"w_{name}"
    if canon not in ss:
        value = default
        raw = st.query_params.get(name)
        if raw is not None:
            try:
                parsed = parse(raw)
                if valid(parsed):
                    value = parsed
            except (TypeError, ValueError):
                pass
        ss[canon] = value
    if not valid(ss[canon]):  # e.g. a sample that a new filter no longer lists
        ss[canon] = default
    if widget not in ss or not valid(ss[widget]):
        ss[widget] = ss[canon]
    return widget


def commit(*names: str) -> None:
    """Copy widget values to their canonical slots and write them into the URL."""
    ss = st.session_state
    url = {}
    for name in names:
        widget = f"w_{name}"
        if widget in ss:
            ss[f"_state_{name}"] = ss[widget]
        value = ss.get(f"_state_{name}")
        if isinstance(value, (list, tuple)):  # a multiselect: comma-separated in the URL
            url[name] = ",".join(map(str, value))
        elif value is not None:
            url[name] = str(value)
    _write_url(url)


def _write_url(values: dict[str, str]) -> None:
    """``?name=text`` for each of ``values`` in the URL. Each write sends the browser a
    message and each read takes the session's lock, so the URL is read once and only what
    changed is written."""
    now = st.query_params.to_dict()
    for name, text in values.items():
        if now.get(name) != text:
            st.query_params[name] = text


def get(name: str, default: Any = None) -> Any:
    return st.session_state.get(f"_state_{name}", default)


def put(name: str, value: Any) -> None:
    """Set a shared value (and its widget, if drawn later in this run)."""
    st.session_state[f"_state_{name}"] = value
    st.session_state[f"w_{name}"] = value
    _write_url({name: str(value)})


# --- downloads ------------------------------------------------------------------------------


def figure_downloads(fig, stem: str, key: str, *, animation: bool = False) -> None:
    """A row of download buttons for one figure; files are made only when clicked."""
    from causalnav.export import animation_to_bytes, figure_to_bytes

    formats = ["png", "svg", "pdf", "html"] + (["gif"] if animation else [])
    # one horizontal container, not st.columns: one block to send per run instead of one per
    # button plus their row
    row = st.container(horizontal=True, gap="small")
    for fmt in formats:
        make = partial(
            animation_to_bytes if animation and fmt in ("html", "gif") else figure_to_bytes,
            fig,
            fmt,
        )
        row.download_button(
            fmt.upper(),
            data=make,
            file_name=f"{stem}.{fmt}",
            mime=MIME[fmt],
            key=f"dl_{key}_{fmt}",
            on_click="ignore",
            icon=":material/download:",
            width="stretch",
        )


def json_bytes(obj) -> bytes:
    import json

    return (json.dumps(obj, indent=2) + "\n").encode()


def percent(share: float) -> str:
    """``0.46 -> "46 %"``; NaN (nothing rated) -> "–"."""
    return "–" if share != share else f"{100 * share:.0f} %"


def words_markdown(words) -> str:
    """An explanation's sentences as Markdown: ``"- ..."`` entries become a list."""
    return "\n".join(w if w.lstrip().startswith("- ") else f"\n{w}\n" for w in words)
