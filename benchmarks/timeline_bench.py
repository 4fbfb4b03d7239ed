"""Timeline of a 30-minute recording against ``model.predict`` on the default bundle.

Run from the repository root::

    python benchmarks/timeline_bench.py [--repeats 5] [--minutes 30] [--hz 50] [--step 1]

Prints one JSON object, medians of ``--repeats`` in one process, the model and bundle
already loaded:

* ``timeline_seconds``: ``predict_timeline(model, run, step=1)`` of a synthetic run of
  ``--minutes`` at ``--hz`` (the run of tests/test_timeline.py: driving, stops, spins,
  goal changes, headings through ±pi), with the number of windows and frames;
* ``predict_bundle_seconds``: ``model.predict(bundle)`` on the default bundle (3,000 samples
  of 8 s), the baseline; ``ratio`` = timeline / baseline;
* ``timeline_bundle_seconds``: ``predict_timeline(model, bundle)`` on that bundle (one window
  per sample, the same 3,000 predictions) and its ratio to the baseline;
* ``latest_seconds``: one ``predict_latest`` call on the last 8 s of the run at ``--hz``
  (what a live robot pays per window).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "tests"))  # the synthetic run of tests/test_timeline.py

from run import _median_time as _median  # noqa: E402  (benchmarks/run.py, same folder)


def _cpu() -> str:
    try:
        for line in open("/proc/cpuinfo", encoding="utf-8"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--hz", type=float, default=50.0)
    parser.add_argument("--step", type=float, default=1.0)
    args = parser.parse_args(argv)

    from test_timeline import synthetic_run

    from causalnav import load_bundle, load_model, predict_latest, predict_timeline

    model = load_model(ROOT / "assets" / "robot_following_sim.model.json")
    bundle = load_bundle(ROOT / "assets" / "robot_following_sim")
    run = synthetic_run(seconds=60.0 * args.minutes, hz=args.hz)
    tail = run[run["t"] >= run["t"].iloc[-1] - 8.0 - 1.0 / args.hz]
    tl = predict_timeline(model, run, step=args.step)  # warm up outside the timings
    load_before = os.getloadavg()[0]
    t_timeline = _median(lambda: predict_timeline(model, run, step=args.step), args.repeats)
    t_predict = _median(lambda: model.predict(bundle), args.repeats)
    t_tl_bundle = _median(lambda: predict_timeline(model, bundle), args.repeats)
    t_latest = _median(lambda: predict_latest(model, tail), max(args.repeats, 20))
    out = {
        "run": {
            "minutes": args.minutes,
            "hz": args.hz,
            "frames": len(run),
            "step_s": args.step,
            "windows": len(tl),
        },
        "timeline_seconds": round(t_timeline, 4),
        "predict_bundle_seconds": round(t_predict, 4),
        "ratio": round(t_timeline / t_predict, 2),
        "timeline_bundle_seconds": round(t_tl_bundle, 4),
        "timeline_bundle_ratio": round(t_tl_bundle / t_predict, 2),
        "latest_seconds": round(t_latest, 5),
        "repeats": args.repeats,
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


if __name__ == "__main__":
    raise SystemExit(main())
