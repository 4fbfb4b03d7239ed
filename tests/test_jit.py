"""causalnav._jit: the compiled loops' decorator keeps numba's cache where it can, and
compiles in memory (with one warning) where numba has nowhere to keep it."""

from __future__ import annotations

import warnings

import numba
import pytest

from causalnav import _jit


def _add(a, b):
    return a + b


def test_compiled_caches_where_it_can():
    fn = _jit.compiled()(_add)
    assert fn(2, 3) == 5
    assert fn._cache.__class__.__name__ != "NullCache"  # numba keeps it on disk


def test_compiled_without_a_cache_location_compiles_in_memory(monkeypatch):
    """A read-only install with no writable home: numba raises at decoration time."""
    real = numba.njit

    def njit(*args, cache=False, **options):
        if cache:
            raise RuntimeError("cannot cache function '_add': no locator available for file")
        return real(*args, cache=cache, **options)

    monkeypatch.setattr(_jit.numba, "njit", njit)
    monkeypatch.setattr(_jit, "_warned", False)
    with pytest.warns(RuntimeWarning, match="NUMBA_CACHE_DIR"):
        fn = _jit.compiled(nogil=True)(_add)
    assert fn(2, 3) == 5
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once, not per function
        assert _jit.compiled()(_add)(1, 1) == 2
