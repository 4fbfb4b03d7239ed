"""Time and peak memory of ``validate`` on hostile files and on valid bundles at the limits.

Run from the repository root::

    python benchmarks/limits_bench.py

Each case runs ``python -m causalnav validate FILE`` in a fresh Python (so its peak resident
memory is its own: ``VmHWM`` of /proc/self/status), under a 3 GiB address-space cap. The
baseline is the same on a small valid bundle (Python, pandas and pyarrow loaded: ~120 MB); every
case reports its exit status, seconds, peak memory, and its ratios to the baseline. Prints one JSON
object.

Cases: the issue's two crashes (a 9.5 MB zip whose CSV inflates to 3 GiB; a 6 kB zip whose
dataset.yaml stands for 10^30 values through aliases), a YAML nested 100,000 deep, a gzip
bomb, and two valid bundles exactly at the table limits: 999,990 rows x 13 columns (Parquet,
24,390 samples) and 19,967 rows x 1,000 columns (CSV, 20 M cells).
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import yaml  # noqa: E402
from hostile import CLI_CHILD  # noqa: E402  (tests/hostile.py: the CLI, peak memory on stderr)

CAP = 3 * 2**30


def run(path: Path) -> dict:
    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (CAP, CAP))

    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", CLI_CHILD, "validate", str(path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        preexec_fn=cap,
        timeout=600,
    )
    seconds = time.perf_counter() - start
    last = proc.stderr.strip().splitlines()[-1:] or [""]
    rss = int(last[0].split()[1]) * 1024 if last[0].startswith("maxrss") else None
    limit = next(
        (
            w.strip(";,.()")
            for w in proc.stderr.split()
            if w.startswith("CAUSALNAV_MAX_") and "=" not in w
        ),
        None,
    )
    return {
        "exit": proc.returncode,
        "seconds": round(seconds, 2),
        "peak_mb": round(rss / 1e6, 1) if rss else None,
        "limit": limit,
    }


def build(d: Path) -> dict[str, Path]:
    import hostile
    from conftest import TINY_META, make_episodes

    files = {}

    def put(name, data):
        files[name] = d / name
        files[name].write_bytes(data)

    put("baseline_small_valid.zip", hostile.zip_of(hostile.valid_members()))
    put("zip_bomb_3GiB.zip", hostile.zip_bomb())
    put("billion_laughs.zip", hostile.with_meta(hostile.billion_laughs()))
    put("yaml_100000_deep.zip", hostile.with_meta(hostile.deep_yaml()))
    m = hostile.valid_members()
    del m["episodes.csv"]
    m["episodes.csv.gz"] = hostile.gzip_bomb_bytes()
    put("gzip_bomb_3GiB.zip", hostile.zip_of(m))

    ep = make_episodes(1, 1, n_agents=0)
    n = 1_000_000 // len(ep)
    long = pd.concat([ep] * n, ignore_index=True)
    long["sample_id"] = np.repeat([f"s{i}" for i in range(n)], len(ep))
    long["participant_id"] = np.repeat([f"p{i % 100}" for i in range(n)], len(ep))
    folder = d / "valid_1M_rows_parquet"
    folder.mkdir()
    long.to_parquet(folder / "episodes.parquet", index=False)
    (folder / "dataset.yaml").write_text(yaml.safe_dump(TINY_META))
    files[folder.name] = folder

    k = 20_000 // len(ep)
    wide = pd.concat([ep] * k, ignore_index=True)
    wide["sample_id"] = np.repeat([f"s{i}" for i in range(k)], len(ep))
    extra = pd.DataFrame(
        np.random.default_rng(0).integers(0, 10, (len(wide), 1000 - 13)),
        columns=[f"x{i}" for i in range(1000 - 13)],
    )
    folder = d / "valid_20M_cells_csv"
    folder.mkdir()
    pd.concat([wide, extra], axis=1).to_csv(folder / "episodes.csv", index=False)
    (folder / "dataset.yaml").write_text(yaml.safe_dump(TINY_META))
    files[folder.name] = folder
    return files


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="causalnav-limits-") as tmp:
        files = build(Path(tmp))
        base = run(files.pop("baseline_small_valid.zip"))
        out = {"baseline_small_valid": base}
        for name, path in files.items():
            r = run(path)
            r["seconds_vs_baseline"] = round(r["seconds"] / base["seconds"], 2)
            if r["peak_mb"] and base["peak_mb"]:
                r["peak_vs_baseline"] = round(r["peak_mb"] / base["peak_mb"], 2)
                r["extra_mb"] = round(r["peak_mb"] - base["peak_mb"], 1)
            size = (
                path.stat().st_size
                if path.is_file()
                else sum(p.stat().st_size for p in path.iterdir())
            )
            r["input_mb"] = round(size / 1e6, 2)
            out[name] = r
    out["machine"] = {
        "nproc": os.cpu_count(),
        "python": platform.python_version(),
        "load_avg_1min": round(os.getloadavg()[0], 1),
        "address_space_cap_gib": CAP / 2**30,
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
