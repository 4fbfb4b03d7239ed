"""Crash safety: ``train --out``, ``evaluate --out`` and ``explain --bundle-out`` (and
``predict --out``, ``simulate --out --force``: a bundle folder) killed with SIGKILL leave their
target absent or complete — never half-written.

Two kinds of kill:

* at random moments of a real run (seeded delays spread over the run's measured length), with
  a different previous version in place: afterwards the target is byte-identical to the
  previous version or a complete new one (it parses as what it is);
* at the worst moment, deterministically, for each writer: the child replaces ``os.replace``
  (and ``write_bundle``'s folder exchange) by a wrapper that announces itself and waits, so
  the kill lands after the new file is fully written to its temporary file and before the
  rename. The target must then be the previous version (or
  absent, when there was none).

Every file writer goes through ``causalnav._io.write_bytes_atomic``; a bundle folder is built
in a temporary folder and exchanged with the previous one in one step (``write_bundle``).
"""

from __future__ import annotations

import json
import random
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
from conftest import ROOT

pytestmark = pytest.mark.slow

_WRAPPER = """
import os, sys, time
target = sys.argv[1]
real = os.replace
def held_replace(src, dst):
    if os.path.basename(os.fspath(dst)) == target:
        print("RENAMING", flush=True)
        time.sleep(120)
    return real(src, dst)
os.replace = held_replace
import causalnav.data.bundle as bundle
real_exchange = bundle._exchange
def held_exchange(a, b):
    if os.path.basename(os.fspath(b)) == target:
        print("RENAMING", flush=True)
        time.sleep(120)
    return real_exchange(a, b)
bundle._exchange = held_exchange
from causalnav.cli import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A small simulated bundle (4 participants x 15 samples) and a model trained on it."""
    from causalnav import CausalModel, write_bundle
    from causalnav.data.simulate import simulate_bundle

    d = tmp_path_factory.mktemp("small")
    bundle = simulate_bundle(4, 15, random_state=0)
    write_bundle(bundle, d / "bundle")
    model = CausalModel(test_size=10).fit(bundle)
    model.save(d / "model.json")
    preds = model.predict(bundle)
    return d / "bundle", d / "model.json", str(preds["sample_id"].iloc[0])


def _args(verb, small, target: Path, variant: int) -> list[str]:
    bundle, model, sample = small
    if verb == "train":
        return ["train", str(bundle), "--out", str(target), "--test-size", str(10 + variant)]
    if verb == "evaluate":
        return [
            "evaluate",
            str(bundle),
            "--out",
            str(target),
            "--baseline",
            "none",
            "--seed",
            str(variant),
        ]
    if verb == "predict":
        return ["predict", str(model), str(bundle), "--out", str(target)]
    if verb == "simulate":
        return [
            "simulate",
            "--out",
            str(target),
            "--participants",
            "3",
            "--samples-per-participant",
            "8",
            "--seed",
            str(variant),
            "--force",
        ]
    return [
        "explain",
        str(model),
        str(bundle),
        "--sample",
        sample,
        "--bundle-out",
        str(target),
        "--formats",
        "none",
        "--no-gif",
        "--epsilon",
        str(0.9 - 0.1 * variant),
    ]


def _complete(verb, path: Path) -> bool:
    """The file parses as what ``verb`` writes."""
    try:
        if verb == "train":
            from causalnav import load_model

            load_model(path)
        elif verb == "evaluate":
            json.loads(path.read_text())
        elif verb == "simulate":
            from causalnav import load_bundle

            load_bundle(path)
        elif verb == "predict":
            return path.read_text().startswith("sample_id,") and path.read_text().endswith("\n")
        else:
            with zipfile.ZipFile(path) as zf:
                return zf.testzip() is None and "explain.json" in zf.namelist()
        return True
    except Exception:
        return False


def _run(args, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "causalnav", *args],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        **kw,
    )


TARGETS = {"train": "model.json", "evaluate": "report.json", "explain": "explanation.zip"}
ALL_TARGETS = {**TARGETS, "predict": "predictions.csv", "simulate": "bundle"}


def _snapshot(path: Path):
    """A file's bytes, or a folder's {relative path: bytes}."""
    if path.is_dir():
        return {
            p.relative_to(path).as_posix(): p.read_bytes()
            for p in sorted(path.rglob("*"))
            if p.is_file()
        }
    return path.read_bytes()


@pytest.mark.parametrize("verb", list(TARGETS))
def test_sigkill_leaves_the_target_absent_or_complete(verb, small, tmp_path):
    target = tmp_path / TARGETS[verb]
    # the previous version: a complete run with other settings
    start = time.perf_counter()
    assert _run(_args(verb, small, target, 1)).wait(timeout=120) == 0
    seconds = time.perf_counter() - start
    previous = _snapshot(target)
    assert _complete(verb, target)

    rng = random.Random(f"crash-{verb}")
    delays = sorted(rng.uniform(0.4, 1.2) * seconds for _ in range(2))
    # both runs at once (same target), each killed at its own moment; the target is checked
    # after each kill
    procs = [_run(_args(verb, small, target, 0)) for _ in delays]
    start = time.perf_counter()
    for proc, delay in zip(procs, delays):
        time.sleep(max(0.0, delay - (time.perf_counter() - start)))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        data = _snapshot(target)
        assert data == previous or _complete(verb, target), (delay, len(data))
        # only hidden temporary files may be left next to it
        assert {p.name for p in tmp_path.iterdir() if not p.name.startswith(".")} == {target.name}


@pytest.mark.parametrize(
    "verb,before",
    [
        ("train", "previous"),
        ("evaluate", "previous"),
        ("explain", "previous"),
        ("predict", "previous"),
        ("simulate", "previous"),
        ("train", "absent"),
    ],
)
def test_sigkill_between_write_and_rename_keeps_the_previous_version(verb, before, small, tmp_path):
    target = tmp_path / ALL_TARGETS[verb]
    previous = b"previous version\n"
    if before == "previous" and verb == "simulate":
        from causalnav import load_bundle, write_bundle

        write_bundle(load_bundle(small[0]), target)
        previous = _snapshot(target)
    elif before == "previous":
        target.write_bytes(previous)
    proc = subprocess.Popen(
        [sys.executable, "-c", _WRAPPER, target.name, *_args(verb, small, target, 0)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        for line in proc.stdout:
            if line.strip() == "RENAMING" or time.monotonic() > deadline:
                break
        else:
            pytest.fail(f"{verb} exited ({proc.wait()}) without renaming its output")
        temps = [p for p in tmp_path.iterdir() if p.name.startswith(f".{target.name}.")]
        assert len(temps) == 1 and _complete(verb, temps[0])  # the new file, complete
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    if before == "previous":
        assert _snapshot(target) == previous
    else:
        assert not target.exists()


def test_every_writer_goes_through_the_atomic_writer():
    """No module writes a file except through causalnav/_io.py (write_bundle writes inside
    a temporary folder that it renames into place)."""
    import re

    pattern = re.compile(r"\.write_(text|bytes)\(|open\([^)]*['\"][wa]b?['\"]")
    offenders = []
    for path in sorted((ROOT / "causalnav").glob("*.py")):
        if path.name == "_io.py":
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if pattern.search(line) and "p.write_bytes(data)  # inside the temporary" not in line:
                offenders.append(f"{path.name}:{n}: {line.strip()}")
    for path in [ROOT / "ui.py", *sorted((ROOT / "pages").glob("*.py"))]:
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if pattern.search(line):
                offenders.append(f"{path.name}:{n}: {line.strip()}")
    assert not offenders, offenders
