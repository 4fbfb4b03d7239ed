"""Counterfactual quality report: both search modes beside DiCE and a What-If-style anchor.

Over every held-out sample the model predicts low (docs/counterfactual-quality.md), each
*method* proposes a robot behaviour -- a (``robot_pos_change``, ``robot_rotation_change``)
cluster pair -- which is synthesized from the sample's own start
(:func:`causalnav.search.synthesis.synthesize`, replayed follower) and re-encoded by the model.
Every method is judged on that synthesized trajectory, with the same code:

``realisable``
    :func:`causalnav.search.realisable.search_realisable` (this project's default).
``paper``
    The paper's Alg. 2 (:func:`causalnav.search.bfs.search`); the behaviour shown is its
    solution's position and rotation clusters.
``dice_random``, ``dice_genetic``
    DiCE (``dice-ml``, optional) over the target's parent intervals, model-agnostic, with
    ``P(target = 1 | parents)`` of the CBN as ``predict_proba``, ``features_to_vary`` the
    behaviour variables, the others fixed at the sample's values.
``wit_nearest``
    The What-If Tool's "nearest counterfactual": the closest training sample rated high,
    by the report's proximity measure, whose clusters are then followed.

Per method the report gives solved, realised validity, rater validity (simulated bundles),
sparsity, proximity, plausibility, diversity and time (definitions in
docs/counterfactual-quality.md and :class:`MethodOutcome`), and a list of computed
statements on where ``realisable`` beats each other method and where it does not.
"""

from .anchors import _Dice, _ParentModel, dice_available  # noqa: F401 (the tests use both)
from .measures import expected_rating, parent_log_likelihood, trajectory_proximity
from .outcomes import (
    ANCHORS,
    CF_TARGETS,
    METHODS,
    STATUSES,
    CFQualityReport,
    MethodOutcome,
    MethodSummary,
    report_markdown_path,
)
from .run import counterfactual_quality

__all__ = [
    "METHODS",
    "ANCHORS",
    "CF_TARGETS",
    "STATUSES",
    "MethodOutcome",
    "MethodSummary",
    "CFQualityReport",
    "counterfactual_quality",
    "dice_available",
    "parent_log_likelihood",
    "trajectory_proximity",
    "expected_rating",
    "report_markdown_path",
]
