"""Figures: result -> plotly Figure, pure (no fitting, no I/O, no st.*).

style (colours, template) < dag < structure (the structure report on the DAG); topdown,
feasibility, clusters, search, whatif, results, timeline. Imports model, data and the ground
floor; takes search/evaluation results by duck type, never imports those packages.
"""

from __future__ import annotations

from .clusters import cluster_figure, cpd_heatmap, edges_figure
from .dag import NODE_KINDS, dag_dot, dag_figure, dag_html, dag_layout
from .feasibility import clearance_figure
from .results import evaluation_figure, participant_spread_figure, study_figure
from .search import model_node_info, paths_figure, search_figure, trajectories_figure
from .structure import EDGE_AGREEMENT, structure_agreement_figure
from .style import COLORS, TEMPLATE, apply_style
from .timeline import timeline_figure, timeline_positions
from .topdown import TOPDOWN_LAYOUTS, TOPDOWN_VIEWS, realised_probability, topdown_animation
from .whatif import mutual_information_figure, tornado_figure

__all__ = [
    "COLORS",
    "clearance_figure",
    "tornado_figure",
    "paths_figure",
    "mutual_information_figure",
    "TEMPLATE",
    "apply_style",
    "NODE_KINDS",
    "dag_layout",
    "dag_figure",
    "dag_html",
    "dag_dot",
    "EDGE_AGREEMENT",
    "structure_agreement_figure",
    "TOPDOWN_VIEWS",
    "TOPDOWN_LAYOUTS",
    "topdown_animation",
    "realised_probability",
    "cluster_figure",
    "edges_figure",
    "cpd_heatmap",
    "search_figure",
    "model_node_info",
    "trajectories_figure",
    "evaluation_figure",
    "participant_spread_figure",
    "study_figure",
    "timeline_figure",
    "timeline_positions",
]
