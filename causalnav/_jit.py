"""The one numba decorator of causalnav's compiled loops (``model._lloyd``,
``model._plusplus``, ``evaluation._search_kernel``).

``compiled(**options)`` is ``numba.njit(cache=True, **options)``: the machine code is kept
in the package's ``__pycache__`` (or numba's user-wide cache directory) so that only a
machine's first use pays the compiler. Where neither is writable -- a read-only install and
no writable home, as in some containers -- numba refuses ``cache=True`` with a
RuntimeError at import; the loops are then compiled in memory for the process instead, with
a warning that says why. No fastmath anywhere: the loops repeat scikit-learn's and numpy's
arithmetic operation by operation (docs/evaluation.md, "Cost model").

Only the compiled modules import this one, and they are imported lazily, so
``import causalnav`` does not load numba.
"""

from __future__ import annotations

import warnings

import numba

__all__ = ["compiled"]


_warned = False


def compiled(**options):
    """``numba.njit(cache=True, **options)``; without the cache where it cannot be kept."""

    def decorate(fn):
        global _warned
        try:
            return numba.njit(cache=True, **options)(fn)
        except RuntimeError as err:  # numba: "cannot cache function ...: no locator"
            if not _warned:
                _warned = True
                warnings.warn(
                    f"causalnav's compiled loops are kept for this process only "
                    f"({err}); set NUMBA_CACHE_DIR to a writable folder to keep "
                    "them between runs",
                    RuntimeWarning,
                    stacklevel=2,
                )
            return numba.njit(cache=False, **options)(fn)

    return decorate
