"""The search's cache (causalnav.search.cache): one object with a lock, shared by the
threads Streamlit serves sessions from; nothing is shared wrongly between bundles."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
from cf_support import default_assets

from causalnav import explain_sample
from causalnav.search.cache import SearchCache
from causalnav.search.synthesis import behaviour_space


def test_values_are_kept_per_model_and_bundle_object():
    class Model:  # weakly referenceable, refittable
        cbn_ = object()

    class Bundle:
        pass

    cache, model, a, b = SearchCache(), Model(), Bundle(), Bundle()
    calls = []

    def make(tag):
        calls.append(tag)
        return tag

    assert cache.bundle_value(model, a, ("k",), lambda: make("a")) == "a"
    assert cache.bundle_value(model, a, ("k",), lambda: make("again")) == "a"
    assert cache.bundle_value(model, b, ("k",), lambda: make("b")) == "b"  # another bundle
    model.cbn_ = object()  # refitted: everything is made again
    assert cache.bundle_value(model, a, ("k",), lambda: make("refit")) == "refit"
    assert cache.model_value(model, ("s",), lambda: make("space")) == "space"
    assert cache.model_value(model, ("s",), lambda: make("x")) == "space"
    assert calls == ["a", "b", "refit", "space"]


def test_the_oldest_entries_go_first():
    class Model:
        cbn_ = None

    class Bundle:
        pass

    cache, model, bundle = SearchCache(max_entries=3), Model(), Bundle()
    for i in range(5):
        cache.bundle_value(model, bundle, (i,), lambda i=i: i)
    made = []
    cache.bundle_value(model, bundle, (0,), lambda: made.append(0) or 0)
    cache.bundle_value(model, bundle, (4,), lambda: made.append(4) or 4)
    assert made == [0]


def test_threads_searching_different_bundles_never_share_results():
    """Four threads explain the same sample ids on two bundles that differ (the second's
    robots drive elsewhere) at once; each result equals the one computed alone."""
    bundle, model = default_assets()
    ep = bundle.episodes.copy()
    ep["robot_x"] = ep["robot_x"] + 0.35 * np.sin(ep["t"])  # a different recording
    other = dataclasses.replace(bundle, episodes=ep)
    ids = list(model.test_ids_[:12])
    expected = {}
    for name, b in (("default", bundle), ("other", other)):
        for sid in ids:
            expected[name, sid] = explain_sample(model, b, sid, feasibility="none").to_dict()
    # a fresh model object: the threads fill its (empty) cache concurrently
    from causalnav import load_model

    fresh = load_model("assets/robot_following_sim.model.json")
    errors, got = [], {}

    def work(name, b, order):
        try:
            for sid in order:
                got[name, sid, threading.get_ident()] = explain_sample(
                    fresh, b, sid, feasibility="none"
                ).to_dict()
                behaviour_space(fresh, b, sid)
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [
        threading.Thread(target=work, args=(name, b, order))
        for name, b in (("default", bundle), ("other", other))
        for order in (ids, ids[::-1])
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors, errors
    assert len(got) == 4 * len(ids)
    differ = 0
    for (name, sid, _), d in got.items():
        assert d == expected[name, sid], (name, sid)
        differ += d != expected["other" if name == "default" else "default", sid]
    assert differ > 0  # the two bundles do give different answers
