"""FittedModel: what the search and the figures use of a fitted model.

:func:`causalnav.search.explain.explain_sample`, :func:`causalnav.search.synthesis.synthesize`
(and the helpers they hand the model to: the search spaces, the behaviour spaces, the
feasibility checks, the words) and :func:`causalnav.figures.search.model_node_info` take a
model by these members only. :class:`~causalnav.model.causal_model.CausalModel` is one once
fitted or loaded; anything else that offers them can be searched and drawn the same way.

The search's cache (:mod:`causalnav.search.cache`) also keeps its entries per model in a
weak-key mapping, so a model must be hashable and weakly referenceable (ordinary classes
are), and it rebuilds them when ``cbn_`` (read with ``getattr``, optional) changes.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd

    from .discretize import Discretizer
    from .features import Features

__all__ = ["FittedModel"]


@runtime_checkable
class FittedModel(Protocol):
    """A fitted model as the search and the figures use it.

    ``isinstance(model, FittedModel)`` checks that every member is there (it is False for an
    unfitted :class:`~causalnav.model.causal_model.CausalModel`, whose learned attributes do
    not exist yet), not their signatures: mypy checks those.
    """

    @property
    def n_steps(self) -> int:
        """K of the feature grid the model was trained on."""

    @property
    def discretizer_(self) -> Discretizer:
        """The fitted discretizer: centroids and their grid times, interval descriptions."""

    @property
    def cardinality_(self) -> Mapping[str, int]:
        """Intervals of every node."""

    @property
    def outcomes_(self) -> tuple[str, ...]:
        """The rated outcomes the model predicts."""

    def parents(self, target: str) -> tuple[str, ...]:
        """Parents of ``target``, in the axis order of its tables."""

    def probability_table(self, target: str) -> np.ndarray:
        """P(target = 1 | parents), one axis per parent."""

    def support_table(self, variables: Sequence[str]) -> np.ndarray:
        """Training counts of every configuration of ``variables``, one axis per variable."""

    def encode(self, data: Features) -> pd.DataFrame:
        """Interval codes of the samples, one column per variable."""

    def predict_proba(self, data: Features, target: str) -> np.ndarray:
        """P(target = 1 | observed variables) per sample."""

    def split_of(self, sample_ids: Iterable[str]) -> np.ndarray:
        """``"train"``, ``"test"`` or ``"unseen"`` per sample id."""
