"""Shared, cached data for the counterfactual tests (test_behavior, test_explain,
test_figures_topdown): a small simulated bundle with a model trained on it, hand-made
samples with chosen start geometry, and the default bundle + model of ``assets/`` when they
exist. Built once per test process (``functools.lru_cache``), seeded."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
SEAN_MAP = ROOT / "tests" / "data" / "sean_warehouse_map" / "map.yaml"
META = {
    "name": "geometry",
    "description": "hand-made start poses",
    "window_s": 8.0,
    "rating_scale": [1, 5],
    "high_threshold": 4,
}


@functools.cache
def small_world():
    """(bundle, model): 12 participants x 25 samples, simulated with seed 1, 60 held out."""
    from causalnav.data.simulate import simulate_bundle
    from causalnav.model.causal_model import CausalModel

    bundle = simulate_bundle(12, 25, random_state=1)
    model = CausalModel(test_size=60, random_state=0).fit(bundle)
    return bundle, model


@functools.cache
def small_files(tmp_dir: str):
    """The small world written to ``tmp_dir``: (model path, bundle path)."""
    from causalnav.data.bundle import write_bundle

    bundle, model = small_world()
    out = Path(tmp_dir)
    model_path = model.save(out / "model.json")
    bundle_path = write_bundle(bundle, out / "bundle")
    return str(model_path), str(bundle_path)


def static_sample(
    sample_id: str,
    *,
    start=(0.0, 0.0),
    goal=(20.0, 0.0),
    theta0_deg=90.0,
    side=1,
    n_frames=41,
    rate_hz=5.0,
    scene_id=None,
) -> pd.DataFrame:
    """One sample whose robot stands still at ``start``, misaligned by ``theta0_deg`` on
    ``side`` (+1: the goal is to the robot's left, i.e. wrap(bearing - heading) > 0).

    The follower walks slowly toward the robot, a pedestrian crosses (absent at first)."""
    t = np.arange(n_frames) / rate_hz
    bearing = math.atan2(goal[1] - start[1], goal[0] - start[0])
    heading = bearing - side * math.radians(theta0_deg)
    d = {
        "participant_id": "g1",
        "sample_id": sample_id,
        "t": t,
        "robot_x": np.full(n_frames, start[0]),
        "robot_y": np.full(n_frames, start[1]),
        "robot_theta": np.full(n_frames, (heading + math.pi) % (2 * math.pi) - math.pi),
        "goal_x": np.full(n_frames, goal[0]),
        "goal_y": np.full(n_frames, goal[1]),
        "human_x": start[0] - 2.0 + 0.05 * t,
        "human_y": np.full(n_frames, start[1] - 0.5),
        "human_theta": np.zeros(n_frames),
        "competence": 2.0,
        "intention": 2.0,
        "agent_0_x": np.where(t < 1, np.nan, start[0] + 3 - 1.2 * t),
        "agent_0_y": np.where(t < 1, np.nan, start[1] + 2.0),
        "agent_0_theta": np.where(t < 1, np.nan, math.pi),
    }
    if scene_id is not None:
        d["scene_id"] = scene_id
    return pd.DataFrame(d)


def geometry_bundle(samples: dict, maps=None):
    """A validated bundle of :func:`static_sample` samples, ``{sample_id: kwargs}``."""
    from causalnav.data.bundle import bundle_from_frames

    frames = pd.concat([static_sample(s, **kw) for s, kw in samples.items()], ignore_index=True)
    return bundle_from_frames(META, frames, maps=maps or {}, source="geometry")


def default_assets():
    """(bundle, model): the default bundle and model shipped in ``assets/``."""
    assets = ROOT / "assets"
    return _load_default(
        str(assets / "robot_following_sim"), str(assets / "robot_following_sim.model.json")
    )


@functools.cache
def _load_default(bundle_path: str, model_path: str):
    from causalnav.data.bundle import load_bundle
    from causalnav.model.causal_model import load_model

    return load_bundle(bundle_path), load_model(model_path)


@functools.cache
def default_counterfactual(sample_id: str = "P01_S48", epsilon: float = 0.8, min_support: int = 2):
    """The synthesized counterfactual of a solved default sample (the export tests' frames)."""
    from causalnav.search.explain import explain_sample
    from causalnav.search.synthesis import synthesize

    bundle, model = default_assets()
    exp = explain_sample(model, bundle, sample_id, epsilon=epsilon, min_support=min_support)
    assert exp.status == "solved"
    return synthesize(model, bundle, sample_id, exp)


def solved_samples(model, bundle, sample_ids, **kwargs):
    """Explanations with status 'solved' among ``sample_ids``."""
    from causalnav.search.explain import explain_sample

    out = []
    for s in sample_ids:
        e = explain_sample(model, bundle, s, **kwargs)
        if e.status == "solved":
            out.append(e)
    return out
