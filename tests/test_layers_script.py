"""docs/scripts/layers.py draws the package graph from the source (docs/architecture.md)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "docs" / "scripts" / "layers.py"


def _run(*args: str) -> str:
    res = subprocess.run(
        [sys.executable, str(SCRIPT), *args], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 0, res.stderr
    return res.stdout


def test_prints_a_mermaid_graph_of_real_modules():
    out = _run("--full")
    assert out.startswith("```mermaid\nflowchart TD\n") and out.rstrip().endswith("```")
    labels = dict(re.findall(r'^\s+(\w+)\["([^"]+)"\]$', out, re.M))
    assert labels, out
    for label in labels.values():  # every node is a module or package of causalnav
        rel = ROOT / "causalnav" / Path(*label.split("."))
        assert rel.with_suffix(".py").exists() or (rel / "__init__.py").exists(), label
    edges = re.findall(r"^\s+(\w+) --> (\w+)$", out, re.M)
    # cli imports causalnav.exceptions at module level, in any layout
    assert ("cli", "exceptions") in edges
    assert all(a in labels and b in labels for a, b in edges)


def test_no_edge_from_a_module_to_itself():
    edges = re.findall(r"^\s+(\w+) --> (\w+)$", _run(), re.M)
    assert edges and all(a != b for a, b in edges)
