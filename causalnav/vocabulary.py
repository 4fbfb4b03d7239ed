"""The shared names: outcomes, targets, modes, protocols, formats, method labels.

One place for the words the library checks its arguments against, the CLI offers as
``choices`` and the dashboard shows in its widgets. Where a tuple has a default, it is the
first element.

>>> EXPLAIN_TARGETS
('competence', 'intention', 'both')
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .exceptions import ConfigError

__all__ = [
    "OUTCOMES",
    "EXPLAIN_TARGETS",
    "target_outcomes",
    "model_outcomes",
    "MODES",
    "ROTATION_RULES",
    "FEASIBILITY_CHECKS",
    "FOLLOWER_MODES",
    "VIEWS",
    "BUNDLE_VIEWS",
    "LAYOUTS",
    "ESTIMATORS",
    "METRICS",
    "METHODS",
    "METHOD_LABELS",
    "BASELINES",
    "PROTOCOLS",
    "COUNTERFACTUAL_PROTOCOL",
    "STRUCTURE_PROTOCOL",
    "GRID_NAMES",
    "BACKENDS",
    "TABLE_FORMATS",
    "RECORDING_SOURCES",
    "TIME_SOURCES",
    "RATINGS_TIMES",
    "ZERO_DIVISION",
    "RANDOM_EFFECTS",
    "ANCHORS",
    "MODEL_FORMATS",
    "FIGURE_FORMATS",
    "ANIMATION_FORMATS",
    "FRAME_RENDERERS",
]


# --- what is predicted, searched and synthesized ------------------------------------------

#: The rated outcomes, in the order of every table.
OUTCOMES = ("competence", "intention")

#: Targets a counterfactual search of the default outcomes accepts: one outcome, or both above
#: epsilon at once. A model with further outcomes (``CausalModel.outcomes_``) takes any of
#: them, or a comma-separated set that must all succeed (:func:`target_outcomes`).
EXPLAIN_TARGETS = (*OUTCOMES, "both")

#: Search modes (docs/counterfactuals.md).
MODES = ("realisable", "paper")

#: How a rotation profile that would overshoot 0 or 180 degrees is applied.
ROTATION_RULES = ("scale", "clip")

#: Realisable mode's feasibility checks: walls, people and kinematics; walls only; none.
FEASIBILITY_CHECKS = ("all", "map", "none")

#: How the follower behaves in the counterfactual: the recorded one, or re-simulated.
FOLLOWER_MODES = ("replay", "resimulate")

#: Frames of the top-down views: the world, or robot-centred facing up (the paper's videos).
VIEWS = ("world", "robot")
#: The ``view`` values of the explanation bundle (the same as the top-down views).
BUNDLE_VIEWS = VIEWS

#: Panels of the top-down animation: two with a shared scale, or both robots in one.
LAYOUTS = ("side_by_side", "overlay")


# --- the model and its evaluation ---------------------------------------------------------

#: CPD estimators: maximum likelihood, or Bayesian with a BDeu prior.
ESTIMATORS = ("mle", "bdeu")

METRICS = ("f1", "accuracy", "precision", "recall")
METHODS = ("cbn", "rf")
METHOD_LABELS = {"cbn": "Causal (CBN)", "rf": "RF"}

#: Baselines beside the CBN (``baseline=None``: none).
BASELINES = ("rf",)

#: Cross-validation protocols of ``evaluate`` (docs/evaluation.md).
PROTOCOLS = ("lopo", "paper", "nested")
#: The CLI's ``evaluate --protocol`` that judges counterfactuals instead of predictions.
COUNTERFACTUAL_PROTOCOL = "counterfactuals"
#: The CLI's ``evaluate --protocol`` that checks the DAG against the data (docs/structure.md).
STRUCTURE_PROTOCOL = "structure"

#: Named Λ grids of the paper's protocol (``causalnav.evaluation.grid.GRIDS``).
GRID_NAMES = ("paper", "paper-human4", "quick")

#: Where parallel work runs: local processes, or a Dask cluster.
BACKENDS = ("loky", "dask")

#: Formats of a bundle's episodes table (``write_bundle(table_format=...)``).
TABLE_FORMATS = ("parquet", "csv", "csv.gz")

#: What ``import`` reads (docs/recordings.md): ROS bags, or a tracker's long table.
RECORDING_SOURCES = ("bag", "table")

#: A recording's clock (mapping ``time.source``) and the ratings sheet's (``time.ratings``).
TIME_SOURCES = ("header", "receive")
RATINGS_TIMES = ("relative", "absolute")

#: How a metric with a zero denominator counts (docs/evaluation.md).
ZERO_DIVISION = ("zero", "exclude")

#: Random effects of the simulated user study's mixed model.
RANDOM_EFFECTS = ("crossed", "nested")

#: Counterfactual methods judged beside both search modes (docs/counterfactual-quality.md).
ANCHORS = ("dice_random", "dice_genetic", "wit_nearest")


# --- files out ----------------------------------------------------------------------------

#: A trained model as a file: BIF, XMLBIF, the JSON artifact, or the DAG as DOT.
MODEL_FORMATS = ("bif", "xmlbif", "json", "dot")

#: A figure as a file.
FIGURE_FORMATS = ("png", "svg", "pdf", "html")

#: An animation as a file.
ANIMATION_FORMATS = ("html", "gif", "mp4")

#: Who draws an animation's GIF/MP4 frames: Pillow where it can (auto), Pillow, or Chromium.
FRAME_RENDERERS = ("auto", "pillow", "kaleido")


def target_outcomes(
    target: Any, outcomes: Sequence[str] | None = None, *, name: str = "target"
) -> tuple[str, ...]:
    """The outcomes a search target asks for: one outcome, a comma-separated set that must
    all be satisfied, or ``"both"`` (competence and intention).

    With ``outcomes`` (a model's), each must be one of them.

    >>> target_outcomes("both"), target_outcomes("competence, surprise")
    (('competence', 'intention'), ('competence', 'surprise'))
    >>> target_outcomes("safety", ("competence", "intention"))
    Traceback (most recent call last):
    ...
    causalnav.exceptions.ConfigError: target='safety': expected one of competence, intention,
      both (an outcome of the model, or a comma-separated set of them that must all succeed);
      'safety' is not one.
    """
    if isinstance(target, (tuple, list)):
        names = tuple(str(t).strip() for t in target)
    elif isinstance(target, str):
        names = (
            OUTCOMES if target.strip() == "both" else tuple(t.strip() for t in target.split(","))
        )
    else:
        names = ()
    names = tuple(dict.fromkeys(names))
    known = tuple(outcomes) if outcomes is not None else None
    expected = (
        f"one of {', '.join(known)}, both (an outcome of the model, or a "
        f"comma-separated set of them that must all succeed)"
        if known is not None
        else "an outcome, a comma-separated set of outcomes, or both"
    )
    if not names or any(not n for n in names):
        raise ConfigError(f"{name}={target!r}: expected {expected}.", params=(name,))
    if known is not None:
        unknown = [n for n in names if n not in known]
        if unknown:
            raise ConfigError(
                f"{name}={target!r}: expected {expected}; "
                f"{', '.join(repr(u) for u in unknown)} "
                f"{'is' if len(unknown) == 1 else 'are'} not one.",
                params=(name,),
            )
    return names


def model_outcomes(model: Any) -> tuple[str, ...]:
    """The outcomes of a fitted model or CBN (``outcomes_``, else its structure's), else
    the default ones."""
    outcomes = getattr(model, "outcomes_", None)
    if outcomes is None:
        structure = getattr(model, "structure_", None)
        outcomes = getattr(structure, "outcomes", None)
    return tuple(outcomes) if outcomes else OUTCOMES
