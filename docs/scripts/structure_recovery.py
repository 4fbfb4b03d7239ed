"""What 3,000 samples can and cannot recover for the default DAG's shape (docs/structure.md).

Samples data from the default model itself (its expert DAG, its real cardinalities, its
fitted CPDs; pgmpy's BayesianModelSampling), then runs the same checks as
``evaluate --protocol structure``: the implied independencies are true by construction, so
every rejection is a false alarm of the test on tables this sparse; the learned DAGs show
which expert edges 3,000 samples support.

    python docs/scripts/structure_recovery.py assets/robot_following_sim.model.json [SEEDS]
"""

import sys
import warnings
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from causalnav import load_model  # noqa: E402
from causalnav.evaluation.structure import compare_edges, test_independencies  # noqa: E402
from causalnav.model.learn import LEARNERS, implied_independencies, learn_edges, tiers_of  # noqa: E402

warnings.simplefilter("ignore")
from pgmpy.sampling import BayesianModelSampling  # noqa: E402

model = load_model(sys.argv[1])
seeds = int(sys.argv[2]) if len(sys.argv) > 2 else 20
structure = model.structure_
nodes = list(structure.nodes)
card = {v: int(model.cardinality_[v]) for v in nodes}
statements = implied_independencies(structure)
tiers = tiers_of(structure)
sampler = BayesianModelSampling(model.to_pgmpy())
rejected, shd, skeleton, missing = (
    Counter(),
    {m: [] for m in LEARNERS},
    {m: [] for m in LEARNERS},
    {m: Counter() for m in LEARNERS},
)
clean, p_values = 0, {}
for seed in range(seeds):
    data = sampler.forward_sample(size=3000, seed=seed, show_progress=False)[nodes]
    data = data.astype("int64")
    tests = test_independencies(data, statements, card)
    clean += not any(t.rejected for t in tests)
    rejected.update(t.statement for t in tests if t.rejected)
    for t in tests:
        p_values.setdefault(t.statement, []).append(t.p_value)
    for m in LEARNERS:
        c = compare_edges(structure.edges, learn_edges(data, m, tiers=tiers), m)
        shd[m].append(c.shd)
        skeleton[m].append(c.skeleton_shd)
        missing[m].update(f"{a} -> {b}" for a, b in c.missing)

print(
    f"{seeds} data sets of 3,000 samples from the default model (expert DAG, "
    f"{len(structure.edges)} edges)"
)
print(f"implied independencies: none rejected in {clean} of {seeds}")
for s, ps in p_values.items():
    print(
        f"  rejected in {rejected[s]:2d}/{seeds} (p median {sorted(ps)[seeds // 2]:.2g}, "
        f"smallest {min(ps):.2g}): {s}"
    )
for m in LEARNERS:
    print(
        f"{m}: SHD median {sorted(shd[m])[seeds // 2]} (min {min(shd[m])}, max "
        f"{max(shd[m])}); skeleton SHD median {sorted(skeleton[m])[seeds // 2]} (min "
        f"{min(skeleton[m])}, max {max(skeleton[m])})"
    )
    always = [e for e, k in missing[m].most_common() if k == seeds]
    print(f"  expert edges missed in every data set: {', '.join(always) or 'none'}")
    never = [f"{a} -> {b}" for a, b in structure.edges if missing[m][f"{a} -> {b}"] == 0]
    print(
        f"  expert edges found in every data set (either direction): {', '.join(never) or 'none'}"
    )
