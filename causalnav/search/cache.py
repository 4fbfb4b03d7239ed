"""What the search remembers between calls, in one object with a lock.

A fitted model's search spaces, a sample's behaviour space and feasibility checks, a
bundle's interval codes and its robots' statistics depend only on the model and the data,
never on the thresholds: computed once, they make moving ε or m in the dashboard cheap.
Streamlit serves every session from threads of one process, so the store is an explicit
:class:`SearchCache` whose every read and write holds its lock; entries go with their model
(weak keys), are rebuilt when the model is refitted (its ``cbn_`` changed), and are never
reused for another bundle object. :data:`DEFAULT_CACHE` is the one the library's functions
use (``causalnav.search.trajectory.search_space``, ``causalnav.search.synthesis.cached``).
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable
from typing import Any

__all__ = ["SearchCache", "DEFAULT_CACHE"]


class SearchCache:
    """Per fitted model: ``key -> value``, and per (model, bundle object): ``key -> value``.

    Parameters
    ----------
    max_entries : int
        Entries kept per model (the oldest go first); a behaviour space is ~5 kB.
    """

    def __init__(self, max_entries: int = 20_000):
        self.max_entries = int(max_entries)
        self._lock = threading.RLock()
        self._models: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    def _entries(self, model) -> dict | None:
        """The model's entries as it is fitted now (lock held); None when the model cannot
        be weakly referenced (then nothing is cached)."""
        cbn = getattr(model, "cbn_", None)
        entry = self._models.get(model)
        if entry is None or entry[0] is not cbn:
            entry = (cbn, {})
            try:
                self._models[model] = entry
            except TypeError:
                return None
        return entry[1]

    def model_value(self, model, key: tuple, make: Callable[[], Any]) -> Any:
        """``make()``, remembered per fitted model and ``key``."""
        with self._lock:
            entries = self._entries(model)
            if entries is not None and key in entries:
                return entries[key]
        value = make()  # outside the lock: another thread may make the same meanwhile
        with self._lock:
            entries = self._entries(model)
            if entries is None:
                return value
            return entries.setdefault(key, value)

    def bundle_value(self, model, bundle, key: tuple, make: Callable[[], Any]) -> Any:
        """``make()``, remembered per fitted model, bundle object and ``key``."""
        full = ("bundle", id(bundle), *key)
        with self._lock:
            entries = self._entries(model)
            hit = None if entries is None else entries.get(full)
            if hit is not None and hit[0]() is bundle:
                return hit[1]
        value = make()
        try:
            ref = weakref.ref(bundle)
        except TypeError:
            return value
        with self._lock:
            entries = self._entries(model)
            if entries is None:
                return value
            hit = entries.get(full)
            if hit is not None and hit[0]() is bundle:
                return hit[1]
            while len(entries) >= self.max_entries:
                entries.pop(next(iter(entries)))  # the oldest entry
            entries[full] = (ref, value)
            return value

    def clear(self) -> None:
        with self._lock:
            self._models.clear()


#: The cache the library's functions use unless given another.
DEFAULT_CACHE = SearchCache()
