"""Train + predict on the default bundle: causalnav's fast path against the same work with
pgmpy (its estimator for the CPDs, VariableElimination for every prediction), one process.

Run from the repository root::

    python benchmarks/model_bench.py [--repeats 5]

Prints one JSON object: ``train_predict_seconds`` (``CausalModel().fit(bundle)`` then
``model.predict(bundle)`` for all 3,000 samples, both outcomes; median of repeats, the
bundle already loaded), its parts, the pgmpy baseline (the same discretizer and data:
``fit_pgmpy`` + ``predict_proba_pgmpy`` of ``tests/oracles.py`` for both outcomes) and the ratio.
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
sys.path.insert(1, str(ROOT / "tests"))  # the pgmpy reference paths (tests/oracles.py)

BUNDLE = ROOT / "assets" / "robot_following_sim"

from run import _median_time as _median  # noqa: E402  (benchmarks/run.py, same folder)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore")

    from oracles import fit_pgmpy, predict_proba_pgmpy

    from causalnav import CBN, CausalModel, load_bundle
    from causalnav.vocabulary import OUTCOMES

    bundle = load_bundle(BUNDLE)
    CausalModel().fit(bundle)  # warm imports (scikit-learn) outside the timings
    load_before = os.getloadavg()[0]

    def train_predict():
        model = CausalModel().fit(bundle)
        model.predict(bundle)

    t_total = _median(train_predict, args.repeats)
    model = CausalModel().fit(bundle)
    t_fit = _median(lambda: CausalModel().fit(bundle), args.repeats)
    t_predict = _median(lambda: model.predict(bundle), args.repeats)

    codes = model.encode(bundle)
    train = codes.loc[list(model.train_ids_)]
    card = model.cardinality_

    def pgmpy_path():
        cbn = fit_pgmpy(CBN(structure=model.structure_), train, card)
        for o in OUTCOMES:
            predict_proba_pgmpy(cbn, codes, o)

    def fast_path():
        cbn = CBN(structure=model.structure_).fit(train, card)
        for o in OUTCOMES:
            cbn.predict_proba(codes, o)

    t_pgmpy = _median(pgmpy_path, max(1, args.repeats // 2))
    t_fast = _median(fast_path, args.repeats)
    out = {
        "train_predict_seconds": round(t_total, 3),
        "train_seconds": round(t_fit, 3),
        "predict_all_seconds": round(t_predict, 3),
        "samples": len(bundle.sample_ids),
        "cbn_fit_predict_fast_seconds": round(t_fast, 4),
        "cbn_fit_predict_pgmpy_seconds": round(t_pgmpy, 3),
        "cbn_speedup_vs_pgmpy": round(t_pgmpy / t_fast, 1),
        "machine": {
            "nproc": os.cpu_count(),
            "cpu": _cpu(),
            "python": platform.python_version(),
            "load_avg_1min_before": round(load_before, 2),
            "load_avg_1min_after": round(os.getloadavg()[0], 2),
        },
    }
    print(json.dumps(out, indent=1))
    return 0


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


if __name__ == "__main__":
    sys.exit(main())
