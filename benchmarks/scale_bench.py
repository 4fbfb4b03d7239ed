"""A study 10x the default beside the default: a whole-process ``explain`` on each, side by
side in one run.

Run from the repository root::

    python benchmarks/scale_bench.py [--repeats 3] [--big DIR]

Simulates the 10x study (``simulate --participants 600 --samples-per-participant 50``:
30,000 samples, 1.23 M frames) into a temporary folder unless ``--big`` names one already
made, and copies it with its table rewritten by pyarrow alone (``10x_foreign``: the same
rows and row groups, as another tool writes them). Then runs ``python -m causalnav explain
assets/robot_following_sim.model.json BUNDLE --sample P01_S48`` (``P001_S48`` in the 10x
study) as a fresh process on each bundle, alternating, ``--repeats`` times each, with a
cache of its own (causalnav/data/cache.py, in a temporary folder). ``explain`` reads only
the sample's rows (``load_bundle(samples=...)``: the ``sample_id`` column, then the row
groups holding the sample). The feasibility limits need the robots' statistics over every
row: a table written by causalnav carries them in its footer, bound to its data pages
(causalnav/data/statistics.py); a foreign one has its robot columns read and the result
kept in the cache by content hash.

Prints ONE JSON object: per bundle ``cold_s`` (median of processes with an empty cache
each), the wall times of the later processes (median and all: the same cache), the peak
resident memory of each process (``ru_maxrss`` of the child), the frames, row groups and the
Parquet file's size; ``ratio_median`` (10x / default, later processes), ``ratio_cold``,
``ratio_cold_foreign`` (what a table written elsewhere costs first), ``simulate_s`` and the
machine. The target is ``ratio_median`` and ``ratio_cold`` <= 1.5.
Everything is bounded (a timeout per process) and stays on this machine.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _server import machine  # benchmarks/_server.py, beside this file

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "assets" / "robot_following_sim"
MODEL = ROOT / "assets" / "robot_following_sim.model.json"
SAMPLES = {
    "default": "P01_S48",
    "10x": "P001_S48",
    "10x_foreign": "P001_S48",
}  # ids are zero-padded to 600 people
TARGET_RATIO = 1.5


def _child(cmd: list[str], timeout: float, env: dict) -> tuple[float, float, str]:
    """Wall seconds, peak RSS (MiB) and stdout of one fresh process."""
    import threading

    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    timer = threading.Timer(timeout, proc.kill)
    timer.start()
    try:
        _, _, rusage = os.wait4(proc.pid, 0)
    finally:
        timer.cancel()
    wall = time.perf_counter() - t0
    out, err = proc.stdout.read().decode(), proc.stderr.read().decode()
    if "status" not in out:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{err[-2000:]}")
    return wall, rusage.ru_maxrss / 1024, out


def _frames(bundle: Path) -> int:
    import pyarrow.parquet as pq

    return pq.ParquetFile(bundle / "episodes.parquet").metadata.num_rows


def _row_groups(bundle: Path) -> int:
    import pyarrow.parquet as pq

    return pq.ParquetFile(bundle / "episodes.parquet").metadata.num_row_groups


_REWRITE = """
import sys
import pyarrow.parquet as pq
file = sys.argv[1]
pq.write_table(pq.read_table(file), file, compression="zstd", row_group_size=50_000)
assert b"causalnav.robot_statistics" not in (pq.read_metadata(file).metadata or {})
"""


def _rewrite_without_footer(file: Path) -> None:
    """``file`` rewritten by pyarrow as another tool would: the same rows and row groups,
    none of the key-value metadata causalnav's writer adds. In a child process: a child
    started later inherits this process's peak memory as its own ``ru_maxrss``."""
    subprocess.run([sys.executable, "-c", _REWRITE, str(file)], check=True, timeout=300)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--big", type=Path, help="an already simulated 10x bundle folder")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds per process")
    args = parser.parse_args(argv)
    if not 1 <= args.repeats <= 20:
        parser.error("--repeats must be between 1 and 20")
    load_before = os.getloadavg()[0]
    out: dict = {
        "command": f"python -m causalnav explain {MODEL.relative_to(ROOT)} BUNDLE --sample ID",
        "samples": SAMPLES,
    }
    with tempfile.TemporaryDirectory(prefix="scale-bench-") as tmp:
        big = args.big
        if big is None:
            big = Path(tmp) / "study10x"
            t0 = time.perf_counter()
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "causalnav",
                    "simulate",
                    "--out",
                    str(big),
                    "--participants",
                    "600",
                    "--samples-per-participant",
                    "50",
                ],
                cwd=ROOT,
                check=True,
                timeout=args.timeout,
                capture_output=True,
            )
            out["simulate_s"] = round(time.perf_counter() - t0, 1)
        # the same table written by another tool (pyarrow alone: no statistics in its
        # footer), so a cold process computes the robots' statistics from every row
        foreign = Path(tmp) / "study10x-foreign"
        shutil.copytree(big, foreign)
        _rewrite_without_footer(foreign / "episodes.parquet")
        bundles = {"default": DEFAULT, "10x": big, "10x_foreign": foreign}
        runs: dict = {
            k: {"wall_s": [], "peak_rss_mib": [], "cold_wall_s": [], "cold_peak_rss_mib": []}
            for k in bundles
        }
        texts = {}

        def explain(label: str, path: Path, cache: Path) -> tuple[float, float]:
            env = {**os.environ, "CAUSALNAV_CACHE_DIR": str(cache)}
            wall, rss, text = _child(
                [
                    sys.executable,
                    "-m",
                    "causalnav",
                    "explain",
                    str(MODEL),
                    str(path),
                    "--sample",
                    SAMPLES[label],
                ],
                args.timeout,
                env,
            )
            texts[label] = text.splitlines()[0]
            return round(wall, 3), round(rss)

        for i in range(args.repeats):
            for label, path in bundles.items():  # alternating: both see the same load
                cache = Path(tmp) / f"cache-{label}-{i}"  # empty: computes and stores
                wall, rss = explain(label, path, cache)
                runs[label]["cold_wall_s"].append(wall)
                runs[label]["cold_peak_rss_mib"].append(rss)
                wall, rss = explain(label, path, cache)  # the same cache: reads back
                runs[label]["wall_s"].append(wall)
                runs[label]["peak_rss_mib"].append(rss)
        for label, path in bundles.items():
            r = runs[label]
            r["median_s"] = round(statistics.median(r["wall_s"]), 3)
            r["cold_s"] = round(statistics.median(r["cold_wall_s"]), 3)
            r["peak_rss_mib_max"] = max(r["peak_rss_mib"])
            r["cold_peak_rss_mib_max"] = max(r["cold_peak_rss_mib"])
            r["frames"] = _frames(path)
            r["row_groups"] = _row_groups(path)
            r["parquet_mb"] = round((path / "episodes.parquet").stat().st_size / 1e6, 1)
            r["first_line"] = texts[label]
        out["bundles"] = runs
    out["ratio_median"] = round(runs["10x"]["median_s"] / runs["default"]["median_s"], 2)
    out["ratio_cold"] = round(runs["10x"]["cold_s"] / runs["default"]["cold_s"], 2)
    out["ratio_cold_foreign"] = round(runs["10x_foreign"]["cold_s"] / runs["default"]["cold_s"], 2)
    out["meets_target"] = max(out["ratio_median"], out["ratio_cold"]) <= TARGET_RATIO
    out["machine"] = machine(load_before)
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
