"""Shared, small, seeded fixtures. Paths to real files live here too."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import pytest

# The validated-episodes cache (causalnav/data/cache.py) of the tests, subprocesses included,
# never the user's own ~/.cache; made by the process that runs the tests, removed when it ends.
if "CAUSALNAV_CACHE_DIR" not in os.environ:
    _CACHE = tempfile.mkdtemp(prefix="causalnav-test-cache-")
    os.environ["CAUSALNAV_CACHE_DIR"] = _CACHE
    _OWNER = os.getpid()  # a forked child that exits normally must not remove it
    atexit.register(lambda: os.getpid() == _OWNER and shutil.rmtree(_CACHE, ignore_errors=True))

ROOT = Path(__file__).resolve().parents[1]
# A copy of ../shared/real/sean_warehouse_map (BSD-3, Yale Interactive Machines Group),
# so the tests do not depend on what sits beside the checkout.
REAL_MAP_DIR = ROOT / "tests" / "data" / "sean_warehouse_map"


def pytest_sessionstart(session):
    """Compile numba's kernels (k-means++, Lloyd, codes, the Λ search's counting) once
    before any test runs (~30 s on a fresh checkout, then read from numba's cache in a
    few tenths of a second), so that no test's own time budget pays the compiler."""
    from causalnav.evaluation.protocol import warm_up

    warm_up()


# The paper's DAG (docs/method.md "CBN"), written out so the tests do not take it from cbn.py
PAPER_EDGES = [
    ("initial_robot_rotation", "robot_rotation_change"),
    ("initial_robot_rotation", "total_robot_rotation"),
    ("robot_rotation_change", "total_robot_rotation"),
    ("robot_rotation_change", "robot_pos_change"),
    ("total_robot_rotation", "robot_pos_change"),
    *[
        (p, o)
        for p in (
            "initial_robot_rotation",
            "total_robot_rotation",
            "robot_rotation_change",
            "robot_pos_change",
        )
        for o in ("competence", "intention")
    ],
    ("competence", "human_pos_change"),
    ("intention", "human_pos_change"),
    ("robot_pos_change", "human_pos_change"),
]


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def real_map_dir() -> Path:
    return REAL_MAP_DIR


# --- dataset bundles (tests/test_bundle.py and anyone needing a tiny valid bundle) ---------


def make_episodes(
    n_participants: int = 2,
    samples_per_participant: int = 2,
    n_frames: int = 41,
    rate_hz: float = 5.0,
    n_agents: int = 1,
    scene_id: str | None = None,
    seed: int = 0,
):
    """A small valid long-format episodes table (DataFrame), deterministic for a seed.

    Each sample: robot drives from (0, 0) towards a goal 4 m ahead with some heading noise,
    the human follows 1 m behind, ``n_agents`` pedestrians cross (agent 0 is absent, NaN, in
    the first 5 frames). Ratings are integers 1..5, constant within a sample.
    """
    import numpy as np
    import pandas as pd

    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / rate_hz
    frames = []
    for p in range(n_participants):
        for s in range(samples_per_participant):
            speed = rng.uniform(0.2, 0.5)
            x = speed * t
            y = 0.1 * np.sin(t + s)
            d = {
                "participant_id": f"p{p + 1}",
                "sample_id": f"p{p + 1}-s{s + 1}",
                "t": t,
                "robot_x": x,
                "robot_y": y,
                "robot_theta": 0.1 * np.cos(t + s),
                "goal_x": np.full(n_frames, 4.0),
                "goal_y": np.zeros(n_frames),
                "human_x": x - 1.0,
                "human_y": y,
                "human_theta": np.zeros(n_frames),
                "competence": float(rng.integers(1, 6)),
                "intention": float(rng.integers(1, 6)),
            }
            for k in range(n_agents):
                ax = 3.0 - 1.3 * t
                ay = np.full(n_frames, 1.0 + k)
                if k == 0:
                    ax = ax.copy()
                    ax[:5] = np.nan
                    ay = ay.copy()
                    ay[:5] = np.nan
                d[f"agent_{k}_x"], d[f"agent_{k}_y"] = ax, ay
                d[f"agent_{k}_theta"] = np.where(np.isnan(ax), np.nan, np.pi)
            if scene_id is not None:
                d["scene_id"] = scene_id
            frames.append(pd.DataFrame(d))
    return pd.concat(frames, ignore_index=True)


TINY_META = {
    "name": "tiny",
    "description": "tests",
    "window_s": 8.0,
    "rating_scale": [1, 5],
    "high_threshold": 4,
}


def write_bundle_dir(path, episodes=None, meta=None, table: str = "csv", maps=None):
    """Write a bundle folder by hand (not through write_bundle, so tests of the reader do
    not depend on the writer). ``maps``: {scene_id: OccupancyMap}."""
    import gzip
    from pathlib import Path

    import yaml

    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    episodes = make_episodes() if episodes is None else episodes
    (path / "dataset.yaml").write_text(
        yaml.safe_dump(TINY_META if meta is None else meta, sort_keys=False)
    )
    if table == "csv":
        episodes.to_csv(path / "episodes.csv", index=False)
    elif table == "csv.gz":
        (path / "episodes.csv.gz").write_bytes(
            gzip.compress(episodes.to_csv(index=False).encode(), mtime=0)
        )
    else:
        episodes.to_parquet(path / "episodes.parquet", index=False)
    if maps:
        from causalnav.data.maps import write_map

        for scene, m in maps.items():
            write_map(m, path / "maps" / scene)
    return path


@pytest.fixture
def tiny_episodes():
    """2 participants x 2 samples x 41 frames at 5 Hz, one pedestrian (a fresh copy)."""
    return make_episodes()


@pytest.fixture
def tiny_bundle():
    """A validated Bundle of :func:`make_episodes` (in memory)."""
    from causalnav.data.bundle import bundle_from_frames

    return bundle_from_frames(TINY_META, make_episodes(), source="tiny")
