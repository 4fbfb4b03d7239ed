"""docs/recordings_tutorial.ipynb runs from top to bottom (nbclient, a real Jupyter kernel),
so the Python tutorial cannot rot; its cells' outputs are checked for what each step makes."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "docs" / "recordings_tutorial.ipynb"


@pytest.mark.slow
def test_the_recordings_notebook_runs():
    nbformat = pytest.importorskip("nbformat")
    from nbclient import NotebookClient

    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert not any(c.get("outputs") for c in nb.cells if c.cell_type == "code"), (
        "commit the notebook without outputs"
    )
    NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}
    ).execute()
    text = "\n".join(
        o.get("text", "")
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if o.get("output_type") == "stream"
    )
    assert "with 60 rated windows" in text
    assert "/people" in text and "suggested mapping" in text
    assert "samples   60" in text  # the bundle's summary
    assert "To be perceived as high" in text or "no counterfactual" in text
    assert "p_competence" in text
