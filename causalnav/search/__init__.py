"""Search: the counterfactual BFS (paper Alg. 2) and what is built on it.

trace (result objects) < bfs (generic BFS + search) < realisable (the behaviour-space mode) <
whatif (hand-set states, sensitivity, minimal solutions), trajectory/synthesis (counterfactual
trajectories) < words/explain (explanations in words and units, try_state). Imports model,
data and the ground floor.
"""

from __future__ import annotations
