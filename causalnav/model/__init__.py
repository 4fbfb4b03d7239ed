"""Model: the paper's Tbl. 1 variables, Alg. 1 and the CBN.

features (Tbl. 1) < intervals (spreads, quantile edges, display) < discretize (Alg. 1) <
structure (the DAG) < cbn (the estimator; pgmpy, inside functions, as its oracle) <
causal_model (bundle-level pipeline) < inference, timeline (sliding-window predictions
over whole recordings); structure < learn (pgmpy's structure learners and d-separation,
the second pgmpy importer, inside functions); artifact (format, canonical JSON, hash) is
the bottom of the saved model; protocol (FittedModel) names what the search and the figures
use of a fitted model. Imports data and the ground floor only.
"""

from __future__ import annotations
