"""The shipped default artifacts are exactly what their documented commands produce."""

from __future__ import annotations

import json

from causalnav import load_bundle, load_model
from causalnav.model.causal_model import CausalModel

from conftest import ROOT

BUNDLE = ROOT / "assets" / "robot_following_sim"
MODEL = ROOT / "assets" / "robot_following_sim.model.json"


def test_default_model_retrains_identically():
    """`python -m causalnav train assets/robot_following_sim --out MODEL` with defaults."""
    shipped = json.loads(MODEL.read_text())
    retrained = CausalModel().fit(load_bundle(BUNDLE)).to_dict()
    stored = {k: v for k, v in shipped.items() if k != "sha256"}
    assert retrained == stored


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
