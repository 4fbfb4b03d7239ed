"""causalnav: Causal Bayesian Networks that predict, explain and improve how people
perceive a social-navigation robot's competence and intention.

The public API is listed in ``__all__``; everything else is internal.
"""

from __future__ import annotations

from ._version import __version__
from .data.bundle import bundle_from_frames, load_bundle, write_bundle  # noqa: E402
from .data.format import Bundle, BundleMeta  # noqa: E402
from .data.maps import OccupancyMap, read_map, write_map  # noqa: E402
from .data.simulate.config import SimulatorConfig  # noqa: E402
from .data.simulate.rater import HiddenRater  # noqa: E402
from .data.simulate.simulator import simulate_bundle  # noqa: E402
from .evaluation.cv import evaluate_lopo
from .evaluation.grid import BinGrid
from .evaluation.protocol import evaluate, evaluate_paper_protocol, search_bins
from .evaluation.result import EvaluationResult
from .evaluation.study import StudyResult, run_study
from .exceptions import (
    BundleError,
    CausalNavError,
    ConfigError,
    ModelError,
    NotFittedError,
    Problem,
)
from .export.animation import animation_to_bytes, write_animation  # noqa: E402
from .export.render import figure_to_bytes, write_figure  # noqa: E402
from .model.causal_model import CausalModel, load_model  # noqa: E402
from .model.cbn import CBN  # noqa: E402
from .model.discretize import Discretizer  # noqa: E402
from .model.features import Features, compute_features  # noqa: E402
from .model.structure import DEFAULT_STRUCTURE, Structure  # noqa: E402
from .model.timeline import Timeline, predict_latest, predict_timeline  # noqa: E402
from .search.bfs import SearchSpace, search  # noqa: E402
from .search.explain import Explanation, explain_sample  # noqa: E402
from .search.synthesis import synthesize  # noqa: E402
from .search.trace import SearchResult  # noqa: E402
from .search.trajectory import Counterfactual, round_trip  # noqa: E402

__all__ = [
    "__version__",
    "CausalNavError",
    "BundleError",
    "ConfigError",
    "ModelError",
    "NotFittedError",
    "Problem",
    "load_bundle",
    "write_bundle",
    "bundle_from_frames",
    "Bundle",
    "BundleMeta",
    "read_map",
    "write_map",
    "OccupancyMap",
    "search",
    "SearchSpace",
    "SearchResult",
    "Features",
    "compute_features",
    "Discretizer",
    "figure_to_bytes",
    "write_figure",
    "animation_to_bytes",
    "write_animation",
    "CBN",
    "CausalModel",
    "Structure",
    "DEFAULT_STRUCTURE",
    "load_model",
    "Timeline",
    "predict_timeline",
    "predict_latest",
    "explain_sample",
    "Explanation",
    "synthesize",
    "Counterfactual",
    "round_trip",
    "simulate_bundle",
    "SimulatorConfig",
    "HiddenRater",
    "evaluate",
    "evaluate_lopo",
    "evaluate_paper_protocol",
    "search_bins",
    "BinGrid",
    "EvaluationResult",
    "run_study",
    "StudyResult",
]
