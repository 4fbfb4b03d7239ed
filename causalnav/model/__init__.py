"""Model: the paper's Tbl. 1 variables, Alg. 1 and the CBN.

features (Tbl. 1) < intervals (spreads, quantile edges, display) < discretize (Alg. 1) <
structure (the DAG) < cbn (the estimator; the only pgmpy importer, inside functions) <
causal_model (bundle-level pipeline) < inference, timeline (sliding-window predictions
over whole recordings); artifact (format, canonical JSON, hash) is
the bottom of the saved model. Imports data and the ground
floor only.
"""

from __future__ import annotations
