"""The shipped default artifacts are exactly what their documented commands produce."""

from __future__ import annotations

import json
import math

from conftest import ROOT

from causalnav import load_bundle, load_model
from causalnav.model.causal_model import CausalModel

BUNDLE = ROOT / "assets" / "robot_following_sim"
MODEL = ROOT / "assets" / "robot_following_sim.model.json"


def test_default_model_retrains_identically():
    """`python -m causalnav train assets/robot_following_sim --out MODEL` with defaults."""
    shipped = json.loads(MODEL.read_text())
    retrained = CausalModel().fit(load_bundle(BUNDLE)).to_dict()
    stored = {k: v for k, v in shipped.items() if k != "sha256"}
    # Every count, code, name and structure is equal; floats (centroids, spreads, CPDs) are
    # equal to 1e-12 relative: BLAS kernels differ by CPU (seen: Intel Xeon vs AMD EPYC give
    # k-means centroids that differ in the last bit), and the artifact is written on one.
    assert _differences(retrained, stored) == []


def _differences(a, b, path="model", rel=1e-12):
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return [f"{path}: keys {sorted(a.keys() ^ b.keys())}"]
        return [d for k in a for d in _differences(a[k], b[k], f"{path}.{k}", rel)]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        return [
            d for i, (x, y) in enumerate(zip(a, b)) for d in _differences(x, y, f"{path}[{i}]", rel)
        ]
    if isinstance(a, float) and isinstance(b, float):
        same = math.isclose(a, b, rel_tol=rel, abs_tol=1e-15)
        return [] if same else [f"{path}: {a!r} != {b!r}"]
    return [] if (type(a) is type(b) and a == b) else [f"{path}: {a!r} != {b!r}"]


def test_default_model_loads_and_predicts_every_default_sample():
    model = load_model(MODEL)
    bundle = load_bundle(BUNDLE)
    table = model.predict(bundle)
    assert len(table) == len(bundle.sample_ids) == 3000
    assert set(model.split_of(table["sample_id"])) == {"train", "test"}
    assert len(model.test_ids_) == 120
    # the model is useful on its own held-out samples (simulated data; not the paper's number)
    held = table[model.split_of(table["sample_id"]) == "test"]
    accuracy = (held["competence_pred"] == held["competence_true"]).mean()
    assert accuracy > 0.6
