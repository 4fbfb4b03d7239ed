"""The ``>>>`` Examples in causalnav's docstrings run, as written, from the repository root
(where their ``assets/robot_following_sim`` paths point): ``python -m pytest`` runs them."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import causalnav

ROOT = Path(__file__).resolve().parents[1]

MODULES = sorted(
    ["causalnav"]
    + [
        m.name
        for m in pkgutil.walk_packages(causalnav.__path__, "causalnav.")
        if not m.name.endswith("__main__")
    ]
)  # __main__ runs the CLI

FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE

#: The public functions whose docstrings must show an example (issue "The house").
MUST_SHOW = (
    "causalnav.data.bundle.load_bundle",
    "causalnav.model.causal_model.CausalModel",
    "causalnav.model.causal_model.load_model",
    "causalnav.model.features.compute_features",
    "causalnav.model.discretize.Discretizer",
    "causalnav.model.structure.Structure",
    "causalnav.search.bfs.search",
    "causalnav.search.realisable.search_realisable",
    "causalnav.search.explain.explain_sample",
    "causalnav.search.synthesis.synthesize",
    "causalnav.data.simulate.simulator.simulate_bundle",
    "causalnav.evaluation.metrics.binary_scores",
)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    for test in finder.find(module, name, globs=vars(module).copy()):
        if test.examples:
            runner.run(test, out=lambda text: None)
    result = runner.summarize(verbose=False)
    if result.failed:  # run again, printing the failures
        report = []
        runner = doctest.DocTestRunner(optionflags=FLAGS)
        for test in finder.find(module, name, globs=vars(module).copy()):
            runner.run(test, out=report.append)
        pytest.fail("".join(report))


def test_the_main_public_functions_show_an_example():
    missing = []
    for path in MUST_SHOW:
        module, _, attr = path.rpartition(".")
        doc = getattr(importlib.import_module(module), attr).__doc__ or ""
        if ">>>" not in doc:
            missing.append(path)
    assert not missing, f"no >>> example in the docstring of {missing}"


def test_every_module_imports_without_streamlit():
    """The doctests import every module; none of them may pull in streamlit."""
    code = (
        "import importlib, sys\n"
        f"for name in {MODULES!r}:\n"
        "    importlib.import_module(name)\n"
        "print('streamlit' in sys.modules)"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == "False"
