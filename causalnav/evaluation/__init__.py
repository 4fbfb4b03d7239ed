"""Evaluation: metrics, cross-validation, the paper protocol, the RF baseline, the study.

metrics < result < baseline < cv (LOPO) < protocol (Λ search, nested) < study (simulated
user study); cv < structure (does the data agree with the DAG). Imports search, model,
data and the ground floor; nothing below imports it.
"""

from __future__ import annotations

from ..vocabulary import METHODS, METRICS, PROTOCOLS
from .baseline import navigation_features
from .cv import BACKENDS, dask_backend, evaluate_lopo
from .grid import GRIDS, BinGrid, BinSelection
from .metrics import (
    PAPER_STUDY,
    PAPER_TBL2_F1,
    TARGETS,
    ZERO_DIVISION,
    MethodScores,
    MetricSummary,
    ParticipantScore,
    binary_scores,
)
from .protocol import evaluate, evaluate_paper_protocol, search_bins
from .result import EvaluationResult
from .structure import StructureReport, check_structure
from .study import StudyPhase, StudyResult, fit_mixed_model, run_study

__all__ = [
    "check_structure",
    "StructureReport",
    "TARGETS",
    "METRICS",
    "METHODS",
    "PROTOCOLS",
    "PAPER_STUDY",
    "PAPER_TBL2_F1",
    "BinGrid",
    "GRIDS",
    "MetricSummary",
    "ParticipantScore",
    "MethodScores",
    "BinSelection",
    "EvaluationResult",
    "StudyPhase",
    "StudyResult",
    "binary_scores",
    "navigation_features",
    "evaluate",
    "evaluate_lopo",
    "evaluate_paper_protocol",
    "search_bins",
    "dask_backend",
    "BACKENDS",
    "ZERO_DIVISION",
    "run_study",
    "fit_mixed_model",
]
