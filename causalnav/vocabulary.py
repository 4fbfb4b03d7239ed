"""The shared names: outcomes, targets, modes, protocols, method labels.

One place for the words the library, the CLI ``choices`` and the dashboard all use.
"""

from __future__ import annotations

__all__ = [
    "FOLLOWER_MODES",
    "ESTIMATORS",
    "METRICS",
    "METHODS",
    "PROTOCOLS",
    "METHOD_LABELS",
    "EXPLAIN_TARGETS",
    "BUNDLE_VIEWS",
    "OUTCOMES",
    "MODES",
]


#: How the follower behaves in the counterfactual.
FOLLOWER_MODES = ("replay", "resimulate")


ESTIMATORS = ("mle", "bdeu")


METRICS = ("f1", "accuracy", "precision", "recall")
METHODS = ("cbn", "rf")
PROTOCOLS = ("lopo", "paper", "nested")
METHOD_LABELS = {"cbn": "Causal (CBN)", "rf": "RF"}


#: Targets ``explain_sample`` accepts.
EXPLAIN_TARGETS = ("competence", "intention", "both")


#: The ``view`` values of :func:`explanation_bundle` (as :func:`causalnav.figures.topdown_animation`).
BUNDLE_VIEWS = ("world", "robot")


OUTCOMES = ("competence", "intention")


#: Search modes; the first is the default everywhere.
MODES = ("realisable", "paper")
