"""The README's "From Python" example runs unchanged (the public API it shows stays)."""

from __future__ import annotations

import re
import subprocess
import sys

from conftest import ROOT


def test_readme_python_example_runs(tmp_path):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## From Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    # run from the repository root (the example's relative paths), writing into tmp_path
    code = code.replace('"P10_S43.html"', repr(str(tmp_path / "P10_S43.html")))
    proc = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "the robot should" in proc.stdout
    html = (tmp_path / "P10_S43.html").read_text(encoding="utf-8")
    assert "plotly" in html.lower() and len(html) > 100_000
