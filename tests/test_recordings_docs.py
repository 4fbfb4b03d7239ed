"""docs/recordings.md: the tutorial's commands and its Python example run as written, and
print what the page shows."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys

from conftest import ROOT

DOC = ROOT / "docs" / "recordings.md"


def _section(text: str, title: str) -> str:
    return text.split(title, 1)[1].split("\n## ", 1)[0]


def test_tutorial_commands_run(tmp_path):
    text = DOC.read_text(encoding="utf-8")
    tutorial = _section(text, "## Tutorial: from a ROS 2 bag to an explanation")
    commands = re.search(r"```sh\n(.*?)```", tutorial, re.S).group(1).strip().splitlines()
    assert len(commands) == 5
    outputs = []
    for line in commands:
        line = line.replace("tutorial", str(tmp_path / "tutorial"))
        argv = shlex.split(line)
        assert argv[0] == "python"
        proc = subprocess.run(
            [sys.executable, *argv[1:]], cwd=ROOT, capture_output=True, text=True, timeout=300
        )
        assert proc.returncode == 0, (line, proc.stderr[-2000:])
        outputs.append(proc.stdout)
    blocks = re.findall(r"^```(\w*)\n(.*?)^```$", tutorial, re.S | re.M)
    shown = [body for lang, body in blocks if not lang]
    listing, summary, explanation = shown[0], shown[1], shown[2]
    for expected in listing.split("\n# suggested")[0].strip().splitlines():
        assert expected in outputs[1], expected
    for expected in summary.strip().splitlines()[:-1]:
        assert expected in outputs[2], expected
    for expected in explanation.strip().splitlines():
        if expected != "...":
            assert expected in outputs[4], expected
    code = re.search(r"```python\n(.*?)```", tutorial, re.S).group(1)
    code = code.replace('"tutorial/', '"' + str(tmp_path / "tutorial") + "/")
    code += "\nassert len(bundle.sample_ids) == 60 and 'robot_x' in run.columns\n"
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
