"""Write an example ROS 2 bag (MCAP) from the bundled simulated data, for the tutorial in
docs/recordings.md: the first N rated windows of scene warehouse_a, with the ratings sheet
and the mapping file that read it.

    python docs/scripts/example_bag.py --out tutorial [--samples 60] [--format mcap]

Writes tutorial/run1 (the bag), tutorial/ratings.csv and tutorial/mapping.yaml. Run it
from the repository root.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from causalnav.data.bundle import load_bundle  # noqa: E402
from causalnav.data.recordings.writer import FORMATS, write_samples_bag  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="folder to write into (created)")
    p.add_argument("--samples", type=int, default=60, help="rated windows (default 60)")
    p.add_argument("--format", choices=FORMATS, default="mcap")
    args = p.parse_args(argv)
    root = Path(__file__).resolve().parents[2]
    bundle = load_bundle(root / "assets" / "robot_following_sim")
    e = bundle.episodes
    ids = e.loc[e.scene_id == "warehouse_a", "sample_id"].unique()[: args.samples]
    sub = e[e.sample_id.isin(ids)].reset_index(drop=True)
    bag = write_samples_bag(
        sub, args.out, "run1", args.format, scene_map=bundle.maps["warehouse_a"], random_state=0
    )
    print(
        f"wrote {bag} ({len(ids)} windows), {Path(args.out) / 'ratings.csv'} and "
        f"{Path(args.out) / 'mapping.yaml'}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
