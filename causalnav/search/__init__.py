"""Search: the counterfactual BFS (paper Alg. 2) and what is built on it.

trace (result objects) < bfs (generic BFS + search) < realisable (the behaviour-space mode) <
trajectory/synthesis (counterfactual trajectories) < words/explain (explanations in words
and units) < whatif. Imports model, data and the ground floor.
"""

from __future__ import annotations
