"""Where the Λ search spends its time: cProfile of a few training sets, one process.

Run from the repository root::

    python benchmarks/search_profile.py [--grid paper|paper-human4|quick] [--pairs 4] [--refit]

Profiles ``causalnav.evaluation.protocol._pair_batch`` (the search's unit of work: every
configuration of the grid for one training set, scored on its two validation participants)
on the default bundle and prints, per training set, the CPU time of its parts: Lloyd
(the compiled ``causalnav.model._lloyd.lloyd``, or scikit-learn's ``_kmeans_single_lloyd``
with ``--refit``), k-means++ (``KMeansData._plusplus``, or scikit-learn's
``_kmeans_plusplus`` with ``--refit``), the codes (nearest centroids), quantile bins, ``KMeans.fit``
overhead (``--refit``: the plain path, one ``KMeans.fit`` per cluster count) and the kernel
(counting, CPDs, posterior, F1: the compiled ``_search_kernel.pair_f1`` and the glue around it, own
time), then the top functions by own time.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import itertools
import os
import pstats
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PARTS = {
    "lloyd": ("_kmeans_single_lloyd", "lloyd"),
    "kmeans++": ("_kmeans_plusplus", "_plusplus"),
    "codes": ("nearest_checked", "nearest_centre"),
    "quantile bins": ("quantile_edges", "quantile_edges_many", "bin_index"),
    "KMeans.fit (whole, --refit)": ("fit",),
    "kernel (counting to F1)": ("pair_f1", "_pair_f1", "_pair_scores"),
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", default="paper", help="Λ grid (default paper)")
    parser.add_argument("--pairs", type=int, default=4, help="training sets (default 4)")
    parser.add_argument(
        "--refit", action="store_true", help="the plain path: one KMeans.fit per cluster count"
    )
    args = parser.parse_args(argv)

    from causalnav import compute_features, load_bundle
    from causalnav import evaluation as ev
    from causalnav.evaluation import protocol as ev_protocol

    features = compute_features(load_bundle(ROOT / "assets" / "robot_following_sim"))
    data, pids = ev_protocol._search_data(features)
    seeds = ev_protocol._series_seeds(0)
    grid = ev.GRIDS[args.grid]
    pairs = list(itertools.combinations(range(len(pids)), 2))[::97][: args.pairs]
    ev_protocol._pair_batch(data, pairs[:1], grid, "mle", 10.0, 1, seeds, args.refit)  # warm-up
    prof = cProfile.Profile(time.process_time)  # CPU time: the machine may be shared
    t0, c0 = time.perf_counter(), time.process_time()
    prof.enable()
    ev_protocol._pair_batch(data, pairs, grid, "mle", 10.0, 1, seeds, args.refit)
    prof.disable()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    stats = pstats.Stats(prof)
    n = len(pairs)
    print(
        f"grid {args.grid} ({grid.size} configurations), {n} training sets, "
        f"{'plain refit' if args.refit else 'shortcuts'}; load average "
        f"{', '.join(f'{x:.1f}' for x in os.getloadavg())}"
    )
    print(
        f"per training set (under cProfile; parts below in CPU time): "
        f"wall {1e3 * wall / n:.0f} ms, CPU {1e3 * cpu / n:.0f} ms"
    )
    for part, names in PARTS.items():
        own = cum = 0.0
        for (file, _, func), (_, _, tt, ct, _) in stats.stats.items():
            if func in names and (func != "fit" or "_kmeans" in file):
                own += tt
                cum += ct
        value = own if part.startswith("kernel") else cum
        if value:
            print(f"  {part:28s} {1e3 * value / n:7.1f} ms")
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(12)
    print(out.getvalue().split("\n\n", 2)[-1])
    return 0


if __name__ == "__main__":
    sys.exit(main())
