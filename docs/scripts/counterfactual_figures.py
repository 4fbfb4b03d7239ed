"""Counterfactual figures of a bundle + model, both search modes (docs/counterfactuals.md).

    python docs/scripts/counterfactual_figures.py assets/robot_following_sim \
        assets/robot_following_sim.model.json
"""

import collections
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from causalnav import load_bundle, load_model  # noqa: E402
from causalnav.search.explain import explain_sample  # noqa: E402
from causalnav.search.synthesis import synthesize  # noqa: E402

bundle, model = load_bundle(sys.argv[1]), load_model(sys.argv[2])
pred = model.predict(bundle).set_index("sample_id")
low = [s for s in model.test_ids_ if pred.loc[s, "competence_pred"] == 0]
truth = {s: int(pred.loc[s, "competence_true"]) for s in low}
print(
    f"held-out samples: {len(model.test_ids_)}; predicted low: {len(low)} "
    f"({sum(v == 0 for v in truth.values())} rated low = H1, "
    f"{sum(v == 1 for v in truth.values())} rated high = H2)"
)
t0 = time.perf_counter()
exps = [explain_sample(model, bundle, s) for s in low]  # both modes, eps 0.9, m 5
per_ms = (time.perf_counter() - t0) / len(low) * 1000
print(
    f"time: {per_ms:.1f} ms per explanation (both searches, every behaviour synthesized "
    "and re-encoded, words, prediction)"
)
for mode in ("realisable", "paper"):
    rs = [(e, e.by_mode[mode]) for e in exps]
    solved = [(e, r) for e, r in rs if r.status == "solved"]
    valid = [(e, r) for e, r in solved if r.realised_probability > 0.9 and r.realised_support > 5]
    print(f"\n[{mode}] status: {dict(collections.Counter(r.status for _, r in rs))}")
    print(
        f"  solved {len(solved)}/{len(low)}; H1 {sum(truth[e.sample_id] == 0 for e, _ in solved)}"
        f", H2 {sum(truth[e.sample_id] == 1 for e, _ in solved)}"
    )
    print(
        f"  realised state P > 0.9 and support > 5 (what the shown trajectory gets): "
        f"{len(valid)}/{len(solved)}"
    )
    shown = [synthesize(model, bundle, e.sample_id, r) for e, r in solved]
    same = sum(dict(cf.realised_state) == r.realised_state for cf, (_, r) in zip(shown, solved))
    print(
        f"  round trip: the synthesized trajectory re-encodes to the reported realised "
        f"state: {same}/{len(solved)}"
    )
    if solved:
        lens = [len(r.path) for _, r in solved]
        print(f"  path length: median {statistics.median(lens)}, range {min(lens)}-{max(lens)}")
        reached = sum(
            r.realised_state == r.solution
            for _, r in solved
            if set(r.solution) == set(r.realised_state)
        )
        if mode == "paper":
            print(
                f"  whole searched state reached by the trajectory: {reached}/{len(solved)}; "
                f"tiers {[sum(r.tier == t for _, r in solved) for t in (1, 2)]}"
            )
        ps = sorted(r.realised_probability for _, r in solved)
        print(
            f"  realised P: median {statistics.median(ps):.2f}; "
            f"down-scaled rotations {sum(cf.rotation_scale < 1 for cf in shown)}; "
            f"goal clip {sum(bool(cf.goal_clipped) for cf in shown)}; "
            f"collisions {sum(cf.collisions.any for cf in shown)}"
        )
    nos = [r for _, r in rs if r.status == "no_solution"]
    if nos:
        binding = dict(collections.Counter(r.certificate.binding for r in nos))
        print(
            f"  no solution: binding {binding}"
            + (
                f"; needs a better-aligned start "
                f"{sum(r.certificate.needs_better_start for r in nos)}"
                if mode == "realisable"
                else ""
            )
        )
print("\nsolved (realisable / paper) at other settings, same samples:")
for eps, m in ((0.9, 10), (0.9, 2), (0.8, 5), (0.7, 5)):
    es = [explain_sample(model, bundle, s, epsilon=eps, min_support=m) for s in low]
    print(
        f"  epsilon {eps}, m {m}: "
        f"{sum(e.by_mode['realisable'].status == 'solved' for e in es)} / "
        f"{sum(e.by_mode['paper'].status == 'solved' for e in es)}"
    )

# --- feasibility (docs/counterfactuals.md, "Feasibility") ----------------------------------
import numpy as np  # noqa: E402

from causalnav.search.synthesis import bundle_limits  # noqa: E402

limits = bundle_limits(model, bundle)
print(f"\n[feasibility] limits: {limits.describe()}")
print("  sources: " + ", ".join(f"{k} {v}" for k, v in limits.sources.items()))


def nearest_pedestrian(frames, original) -> float:
    d = [
        np.hypot(
            original[f"agent_{k}_x"] - frames["robot_x"],
            original[f"agent_{k}_y"] - frames["robot_y"],
        ).min()
        for k in bundle.agent_ids
        if original[f"agent_{k}_x"].notna().any()
    ]
    return float(min(d)) if d else float("inf")


unchecked = [explain_sample(model, bundle, s, feasibility="none") for s in low]
for name, runs in (
    ("without checks (--feasibility none)", unchecked),
    ("with every check (the default)", exps),
):
    solved = [e for e in runs if e.status == "solved"]
    shown = [synthesize(model, bundle, e.sample_id, e) for e in solved]
    near = [nearest_pedestrian(cf.frames, cf.original) for cf in shown]
    orig = [nearest_pedestrian(cf.original, cf.original) for cf in shown]
    judged = [
        synthesize(
            model, bundle, e.sample_id, dict(e.result.solution), feasibility=limits
        ).feasibility
        for e in solved
    ]
    valid = sum(cf.realised_probability > 0.9 and cf.realised_support > 5 for cf in shown)
    print(
        f"  {name}: solved {len(solved)}/{len(low)}, realised-valid {valid}; "
        f"feasible as shown {sum(cf.feasibility is None or cf.feasibility.ok for cf in shown)}"
        f" (checked: {sum(cf.feasibility is not None for cf in shown)})"
    )
    print(
        f"    within 0.3 m of a pedestrian: {sum(d < 0.3 for d in near)} (their originals "
        f"{sum(d < 0.3 for d in orig)}); within 0.5 m: {sum(d < 0.5 for d in near)} "
        f"(originals {sum(d < 0.5 for d in orig)})"
    )
    print(
        f"    fail a check even where repaired: "
        f"{sum(not f.ok for f in judged)}; repaired: "
        f"{sum(e.result.repaired for e in solved)}; rejected candidates: "
        f"{sum(e.result.n_infeasible for e in runs)} in "
        f"{sum(e.result.n_infeasible > 0 for e in runs)} samples"
    )
    peak_v = max(
        float(
            np.max(
                np.hypot(np.diff(cf.frames.robot_x), np.diff(cf.frames.robot_y))
                / np.diff(cf.frames.t)
            )
        )
        for cf in shown
    )
    print(f"    peak speed of the shown trajectories {peak_v:.2f} m/s (limit {limits.speed:.2f})")
checked = [e for e in exps if e.status != "solved"]
first_failed = sum(
    (collections.Counter(e.result.certificate.infeasible_checks or {}) for e in checked),
    collections.Counter(),
)
print(
    f"  no solution with checks: binding "
    f"{dict(collections.Counter(e.result.certificate.binding for e in checked))}; first "
    f"failed check of the rejected: "
    f"{dict(first_failed)}"
)
times = []
for s in low:
    t0 = time.perf_counter()
    explain_sample(model, bundle, s)
    times.append(time.perf_counter() - t0)
print(
    f"  time per explanation with every check (cached behaviours): median "
    f"{1000 * statistics.median(times):.1f} ms"
)
