"""The pipeline's steps on the default bundle (3,000 samples, 123,000 frames), each against a
plain pandas / pyarrow / scikit-learn pass over the same data, in one process.

These were wall-clock bounds inside tests (``compute_features`` < 0.5 s, ``Discretizer.fit``
< 2 s, validating 123k rows < 1 s and loading them < 2 s of CPU time); on a shared 2-core
machine such bounds fail for reasons that are not the code's, so the tests keep only
correctness and the speed is measured here, as ratios.

Run from the repository root::

    python benchmarks/steps_bench.py [--repeats 5]

Prints one JSON object; every step has ``seconds`` (median of repeats), ``baseline_s`` and
``ratio`` (seconds / baseline_s):

* ``features``: ``compute_features(bundle)`` against one pandas ``groupby("sample_id")``
  pass taking the first, last and mean of the seven pose columns.
* ``discretize``: ``Discretizer().fit(features)`` against one plain
  ``sklearn.cluster.KMeans(n_clusters, n_init=10).fit`` per series variable at the default
  cluster counts, in one thread as the Discretizer runs (what Alg. 1 asks scikit-learn for,
  without the shared preparation and the compiled, certified steps).
* ``validate``: ``bundle_from_frames(meta, episodes, maps)`` (the checks and the sort into
  the internal form) and ``load``: ``load_bundle`` of the default bundle (the
  validated-episodes cache off, so it reads, validates and reads the maps), both against
  ``pandas.read_parquet`` of the bundle's table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

BUNDLE = ROOT / "assets" / "robot_following_sim"

from model_bench import _cpu  # noqa: E402
from run import _median_time as _median  # noqa: E402  (benchmarks/run.py, same folder)


def _step(seconds: float, baseline: float) -> dict:
    return {
        "seconds": round(seconds, 4),
        "baseline_s": round(baseline, 4),
        "ratio": round(seconds / baseline, 2),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore")
    os.environ["CAUSALNAV_CACHE_DIR"] = "off"  # time the validation, not a cache hit

    import pandas as pd
    from sklearn.cluster import KMeans
    from threadpoolctl import threadpool_limits

    from causalnav import compute_features, load_bundle
    from causalnav.data.bundle import bundle_from_frames
    from causalnav.model.discretize import DEFAULT_BINS, Discretizer
    from causalnav.model.features import SERIES_VARIABLES

    bundle = load_bundle(BUNDLE)
    features = compute_features(bundle)  # warm-up (imports, numba) outside the timings
    Discretizer().fit(features)
    load_before = os.getloadavg()[0]
    r = args.repeats
    out = {"samples": len(bundle.sample_ids), "frames": len(bundle.episodes)}

    poses = ["robot_x", "robot_y", "robot_theta", "goal_x", "goal_y", "human_x", "human_y"]
    ep = bundle.episodes
    out["features"] = _step(
        _median(lambda: compute_features(bundle), r),
        _median(
            lambda: ep.groupby("sample_id", sort=False)[poses].agg(["first", "last", "mean"]), r
        ),
    )

    def plain_kmeans():
        with threadpool_limits(limits=1):  # as the Discretizer runs (kmeans.single_thread)
            for var in SERIES_VARIABLES:
                KMeans(
                    n_clusters=DEFAULT_BINS[var], n_init=10, random_state=0, algorithm="lloyd"
                ).fit(features.series[var])

    out["discretize"] = _step(
        _median(lambda: Discretizer().fit(features), r), _median(plain_kmeans, r)
    )

    meta, episodes, maps = bundle.meta, bundle.episodes.copy(), dict(bundle.maps)
    read = _median(lambda: pd.read_parquet(BUNDLE / "episodes.parquet"), r)
    out["validate"] = _step(_median(lambda: bundle_from_frames(meta, episodes, maps), r), read)
    out["load"] = _step(_median(lambda: load_bundle(BUNDLE), r), read)

    out["machine"] = {
        "nproc": os.cpu_count(),
        "cpu": _cpu(),
        "python": platform.python_version(),
        "load_avg_1min_before": round(load_before, 2),
        "load_avg_1min_after": round(os.getloadavg()[0], 2),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
