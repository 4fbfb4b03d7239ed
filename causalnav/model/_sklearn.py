"""scikit-learn's private functions the exact k-means relies on, in one place.

:mod:`causalnav.model.kmeans` and :mod:`causalnav.model._lloyd` reproduce ``KMeans.fit``
bit for bit, so they call four private functions of scikit-learn. Nothing in scikit-learn
promises their shape, so they are imported here only, under the signatures they were written
for (scikit-learn :data:`WRITTEN_FOR`, the version ``requirements.txt`` pins), and
:func:`check` compares what is installed with those signatures: ``tests/test_sklearn_private.py``
fails with a message naming the function and both signatures when an upgrade changes one.
"""

from __future__ import annotations

import importlib
import inspect

__all__ = ["WRITTEN_FOR", "SIGNATURES", "check", "private"]

#: The scikit-learn version these wrappers were written and tested against.
WRITTEN_FOR = "1.9.1"

#: module:function -> the parameters it had in :data:`WRITTEN_FOR`.
SIGNATURES = {
    "sklearn.cluster._kmeans:_tolerance": "(X, tol)",
    "sklearn.cluster._kmeans:_is_same_clustering": "(labels1, labels2, n_clusters)",
    "sklearn.cluster._k_means_common:_inertia_dense": (
        "(X, sample_weight, centers, labels, n_threads, single_label=-1)"
    ),
    "sklearn.cluster._k_means_lloyd:lloyd_iter_chunked_dense": (
        "(X, sample_weight, centers_old, centers_new, weight_in_clusters, labels, "
        "center_shift, n_threads, update_centers=True)"
    ),
}


def private(name: str):
    """The private function ``name`` (a key of :data:`SIGNATURES`, or its last part)."""
    key = next((k for k in SIGNATURES if k == name or k.endswith(":" + name)), None)
    if key is None:  # pragma: no cover - a typo in this package
        raise KeyError(name)
    module, attr = key.split(":")
    return getattr(importlib.import_module(module), attr)


def check() -> list[str]:
    """Problems with the installed scikit-learn's private functions (empty when they all
    have the signatures of :data:`WRITTEN_FOR`)."""
    import sklearn

    problems = []
    for key, want in SIGNATURES.items():
        module, attr = key.split(":")
        try:
            got = str(inspect.signature(getattr(importlib.import_module(module), attr)))
        except (ImportError, AttributeError, TypeError, ValueError) as exc:
            problems.append(
                f"{module}.{attr} is not usable in scikit-learn "
                f"{sklearn.__version__} ({exc}); causalnav's exact k-means was "
                f"written for {WRITTEN_FOR} (pinned in requirements.txt)."
            )
            continue
        if got != want:
            problems.append(
                f"{module}.{attr} is {got} in scikit-learn {sklearn.__version__}, "
                f"not {want} as in {WRITTEN_FOR}: causalnav/model/kmeans.py and "
                "_lloyd.py must be checked against it before upgrading."
            )
    return problems
