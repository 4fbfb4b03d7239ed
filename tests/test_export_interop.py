"""BIF / XMLBIF files read by other Bayesian-network tools: pyAgrum and pgmpy.

The default model is exported, loaded by each client, and its posteriors compared with
``CausalModel.predict_proba`` on every sample of the default bundle: XMLBIF exactly (1e-12),
BIF to 1e-6 (pyAgrum's BIF reader keeps ~7 significant digits; docs/export.md).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pyagrum as gum
import pytest

from causalnav import load_bundle, load_model
from causalnav.vocabulary import OUTCOMES

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "assets" / "robot_following_sim.model.json"
BUNDLE = ROOT / "assets" / "robot_following_sim"


@pytest.fixture(scope="module")
def assets():
    return load_model(MODEL), load_bundle(BUNDLE)


@pytest.fixture(scope="module")
def files(assets, tmp_path_factory):
    model, _ = assets
    folder = tmp_path_factory.mktemp("network")
    return {
        "bif": model.to_bif(folder / "model.bif"),
        "xmlbif": model.to_xmlbif(folder / "model.bifxml"),
    }


def _evidence_rows(model, bundle):
    """Distinct observed-code rows and, per sample, which row it is."""
    names, _ = model.network_annotations()
    observed = [v for v in model.structure_.nodes if v not in OUTCOMES]
    codes = model.encode(bundle)[observed].to_numpy(dtype=int)
    unique, inverse = np.unique(codes, axis=0, return_inverse=True)
    rows = [{v: names[v][k] for v, k in zip(observed, row)} for row in unique]
    return rows, np.asarray(inverse).ravel()


@pytest.mark.parametrize("fmt, tol", [("xmlbif", 1e-12), ("bif", 1e-6)])
def test_pyagrum_lazy_propagation_matches_predict_on_every_sample(assets, files, fmt, tol):
    model, bundle = assets
    bn = gum.loadBN(str(files[fmt]))
    assert set(bn.names()) == set(model.structure_.nodes)
    assert {(bn.variable(a).name(), bn.variable(b).name()) for a, b in bn.arcs()} == set(
        model.structure_.edges
    )
    rows, inverse = _evidence_rows(model, bundle)
    assert len(inverse) == len(bundle.sample_ids) > 0
    ie = gum.LazyPropagation(bn)
    for target in OUTCOMES:
        high = bn.variable(target).index("high")
        answers = np.empty(len(rows))
        for i, evidence in enumerate(rows):
            ie.setEvidence(evidence)
            ie.makeInference()
            answers[i] = ie.posterior(target).toarray()[high]
        got = answers[inverse]
        expected = model.predict_proba(bundle, target)
        np.testing.assert_allclose(got, expected, rtol=0, atol=tol)
        if fmt == "xmlbif":
            assert float(np.max(np.abs(got - expected))) <= 1e-12


def test_pyagrum_sees_state_names_that_start_with_a_letter(assets, files):
    model, _ = assets
    bn = gum.loadBN(str(files["xmlbif"]))
    for v in model.structure_.nodes:
        labels = list(bn.variable(v).labels())
        assert len(labels) == model.cardinality_[v]
        assert all(re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", s) for s in labels), labels
    assert list(bn.variable("robot_pos_change").labels())[:2] == ["c0", "c1"]
    assert list(bn.variable("total_robot_rotation").labels())[:2] == ["q0", "q1"]
    assert list(bn.variable("competence").labels()) == ["low", "high"]


def test_pyagrum_does_not_open_xmlbif_under_the_xmlbif_extension(assets, files, tmp_path):
    """Why XMLBIF is written as .bifxml (docs/export.md): pyAgrum picks its reader by
    extension and has none for .xmlbif."""
    other = tmp_path / "model.xmlbif"
    other.write_bytes(files["xmlbif"].read_bytes())
    with pytest.raises(gum.InvalidArgument):  # "unknown file extension"
        gum.loadBN(str(other))


@pytest.mark.parametrize("fmt", ["bif", "xmlbif"])
def test_pgmpy_reads_them_back_exactly(assets, files, fmt):
    from pgmpy.readwrite import BIFReader, XMLBIFReader

    model, _ = assets
    names, props = model.network_annotations()
    reader = (
        BIFReader(str(files[fmt]), include_properties=True)
        if fmt == "bif"
        else XMLBIFReader(str(files[fmt]))
    )
    read = reader.get_model()
    assert set(read.edges()) == set(model.structure_.edges)
    for v in model.structure_.nodes:
        cpd = read.get_cpds(v)
        assert [list(cpd.state_names[x]) for x in cpd.variables] == [
            names[x] for x in cpd.variables
        ]
        parents = model.parents(v)
        values = np.transpose(
            np.asarray(cpd.values, dtype=float),
            [0] + [1 + cpd.variables[1:].index(p) for p in parents],
        )
        np.testing.assert_allclose(values, model.cbn_.cpds_[v], rtol=0, atol=1e-15)
    got = reader.variable_properties if fmt == "bif" else reader.get_property()
    assert any(p.startswith("unit") and "deg" in p for p in got["total_robot_rotation"])
    assert any(p.startswith("unit") and p.endswith("m") for p in got["robot_pos_change"])


def test_interval_bounds_in_degrees_are_exact_in_the_properties(assets, files):
    """Each quantile bin's bounds, in degrees, as the file's properties say."""
    model, _ = assets
    root = ET.parse(files["xmlbif"]).getroot()
    var = next(v for v in root.iter("VARIABLE") if v.findtext("NAME") == "total_robot_rotation")
    props = dict(p.text.split(" = ", 1) for p in var.iter("PROPERTY"))
    edges = np.degrees(model.discretizer_.edges_["total_robot_rotation"])
    for i in range(model.cardinality_["total_robot_rotation"]):
        lo, hi = (float(x) for x in re.findall(r"[-+0-9.e]+", props[f"q{i}"].split("]")[0]))
        assert (lo, hi) == (float(edges[i]), float(edges[i + 1]))
    assert props["unit"] == "deg"
    pos = next(v for v in root.iter("VARIABLE") if v.findtext("NAME") == "robot_pos_change")
    assert any("net change" in p.text and p.text.endswith("s)") for p in pos.iter("PROPERTY"))


@pytest.mark.parametrize("ext", ["xdsl", "net"])
def test_pyagrum_converts_to_genie_and_hugin_files(assets, files, tmp_path, ext):
    """GeNIe (.xdsl) and Hugin (.net) files from the XMLBIF through pyAgrum keep the state
    names and the numbers (docs/export.md: how GeNIe/Hugin users open the model)."""
    model, bundle = assets
    out = tmp_path / f"model.{ext}"
    gum.saveBN(gum.loadBN(str(files["xmlbif"])), str(out))
    bn = gum.loadBN(str(out))
    names, _ = model.network_annotations()
    assert {v: list(bn.variable(v).labels()) for v in model.structure_.nodes} == names
    ie = gum.LazyPropagation(bn)
    rows, inverse = _evidence_rows(model, bundle)
    evidence = rows[int(inverse[0])]
    ie.setEvidence(evidence)
    ie.makeInference()
    got = ie.posterior("competence").toarray()[bn.variable("competence").index("high")]
    assert got == pytest.approx(model.predict_proba(bundle, "competence")[0], abs=1e-6)
