"""causalnav: Causal Bayesian Networks that predict, explain and improve how people
perceive a social-navigation robot's competence and intention.

The public API is listed in ``__all__``; everything else is internal.
"""

from __future__ import annotations

__version__ = "0.1.0"

from .exceptions import (  # noqa: E402
    BundleError,
    CausalNavError,
    ConfigError,
    ModelError,
    NotFittedError,
    Problem,
)
from .maps import OccupancyMap, read_map, write_map  # noqa: E402
from .bundle import Bundle, BundleMeta, bundle_from_frames, load_bundle, write_bundle  # noqa: E402
from .counterfactual import SearchResult, SearchSpace, search  # noqa: E402
from .features import Features, compute_features  # noqa: E402
from .discretize import Discretizer  # noqa: E402
from .export import animation_to_bytes, figure_to_bytes, write_animation, write_figure  # noqa: E402
from .cbn import CBN, DEFAULT_STRUCTURE, CausalModel, Structure, load_model  # noqa: E402
from .simulate import HiddenRater, SimulatorConfig, simulate_bundle  # noqa: E402
from .behavior import Counterfactual, round_trip, synthesize  # noqa: E402
from .explain import Explanation, explain_sample  # noqa: E402
from .evaluation import (  # noqa: E402
    BinGrid,
    EvaluationResult,
    StudyResult,
    evaluate,
    evaluate_lopo,
    evaluate_paper_protocol,
    run_study,
    search_bins,
)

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
