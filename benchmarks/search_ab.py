"""The Λ search of two causalnav checkouts on the same training sets: CPU per training set.

Run from the repository root, with an older checkout unpacked somewhere, e.g. the commit
before the search's shortcuts::

    mkdir -p /tmp/old && git archive 38dc298 causalnav | tar -x -C /tmp/old
    python benchmarks/search_ab.py --old /tmp/old [--rounds 2]

Each measurement is a fresh subprocess (the two versions cannot share one interpreter)
timing 4 fixed training sets of the default bundle, serial, after a warm-up; rounds
alternate between the versions so both see the same machine load. CPU time
(``process_time``) is reported beside wall time because the machine may be shared. The old
checkout's grid ``paper`` (3,025 configurations, ``human_pos_change`` fixed at 4) is timed
against this checkout's ``paper-human4`` (the same grid) and ``paper`` (21,175).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CODE = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
from causalnav import compute_features, load_bundle
from causalnav import evaluation as ev
try:                       # the search's kernel lives in evaluation/protocol.py now
    from causalnav.evaluation import protocol as P
except ImportError:        # older checkouts: one evaluation module
    P = ev
f = compute_features(load_bundle(sys.argv[3]))
data, _ = P._search_data(f)
seeds = P._series_seeds(0)
grid = ev.GRIDS[sys.argv[2]]
pairs = [(0, 31), (5, 40), (17, 42), (30, 59)]
P._pair_batch(data, pairs[:1], grid, "mle", 10.0, 1, seeds)
c, w = time.process_time(), time.perf_counter()
P._pair_batch(data, pairs, grid, "mle", 10.0, 1, seeds)
print(json.dumps({"cpu": (time.process_time() - c) / 4, "wall": (time.perf_counter() - w) / 4}))
"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", required=True, help="folder holding an older causalnav/")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args(argv)
    bundle = str(ROOT / "assets" / "robot_following_sim")
    runs = (
        ("old, grid paper (3,025)", args.old, "paper"),
        ("this, grid paper-human4 (3,025)", str(ROOT), "paper-human4"),
        ("this, grid paper (21,175)", str(ROOT), "paper"),
    )
    out: dict[str, list] = {}
    for _ in range(args.rounds):
        for name, path, grid in runs:
            res = subprocess.run(
                [sys.executable, "-c", _CODE, path, grid, bundle],
                capture_output=True,
                text=True,
                check=True,
            )
            out.setdefault(name, []).append(json.loads(res.stdout))
    print(f"load average {', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    old_cpu = min(r["cpu"] for r in out[runs[0][0]])
    for name, rows in out.items():
        cpu = [round(1e3 * r["cpu"]) for r in rows]
        wall = [round(1e3 * r["wall"]) for r in rows]
        best = min(r["cpu"] for r in rows)
        print(
            f"{name:34s} CPU ms per training set {cpu}, wall {wall}; "
            f"best CPU vs old: {old_cpu / best:.2f}x"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
