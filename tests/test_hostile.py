"""Hostile inputs: every resource limit of causalnav/data/limits.py, and every hostile kind,
refused with a BundleError naming the limit and its environment variable, quickly and with
bounded memory, through load_bundle and the CLI (the dashboard upload: tests/test_app.py).

The two crashes that opened this work are reproduced first, in a subprocess with a memory
cap: a zip whose table expands to 3 GiB, and a dataset.yaml whose aliases expand
exponentially. The hostile files are built in memory at small cost (tests/hostile.py).
Every hostile load here runs in a forked child with a memory cap and a time limit
(tests/capped.py), so that a lost limit fails the test in seconds instead of hanging the
suite; how fast the refusals are is measured by benchmarks/limits_bench.py.
"""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
import tracemalloc

import numpy as np
import pandas as pd
import pytest
import yaml
from capped import capped
from conftest import ROOT, make_episodes
from hostile import (
    CLI_CHILD,
    billion_laughs,
    deep_yaml,
    gzip_bomb_bytes,
    valid_members,
    with_meta,
    zip_bomb,
    zip_of,
)

from causalnav import cli, load_bundle, load_model
from causalnav.data.limits import LIMITS, limit
from causalnav.data.maps import from_occupancy, map_files
from causalnav.exceptions import BundleError, ConfigError, ModelError

# Python-tracked allocations while refusing (tracemalloc): a refused file is never inflated
# past CAUSALNAV_MAX_FILE_BYTES (256 MiB; the gzip-size case reaches it on purpose)
PEAK_BYTES = 400 * 2**20


# --- the hostile kinds ------------------------------------------------------------------


def _parquet(df: pd.DataFrame, **kw) -> bytes:
    buf = io.BytesIO()
    df.to_parquet(buf, index=False, **kw)
    return buf.getvalue()


def _with_table(name: str, data: bytes) -> bytes:
    m = valid_members()
    del m["episodes.csv"]
    m[name] = data
    return zip_of(m)


def _many_members() -> bytes:
    m = valid_members()
    m.update({f"junk/{i}.txt": b"" for i in range(limit("zip_members") + 1)})
    return zip_of(m)


def _wide_csv() -> bytes:
    ep = make_episodes(1, 1)
    extra = pd.DataFrame(0, index=ep.index, columns=[f"x{i}" for i in range(1001)])
    m = valid_members()
    m["episodes.csv"] = pd.concat([ep, extra], axis=1).to_csv(index=False).encode()
    return zip_of(m)


def _agents(n: int) -> bytes:
    m = valid_members()
    m["episodes.csv"] = make_episodes(1, 1, n_agents=n).to_csv(index=False).encode()
    return zip_of(m)


def _with_maps(scenes: dict[str, object]) -> bytes:
    m = valid_members()
    for scene, grid in scenes.items():
        for fname, data in map_files(grid, "map").items():
            m[f"maps/{scene}/{fname}"] = data
    return zip_of(m)


def _small_map():
    return from_occupancy(np.zeros((20, 30), bool), 0.5, (-5.0, -5.0))


def _huge_png_map() -> bytes:
    """A map whose PNG is ~30 kB but 6000 x 5000 = 30 M pixels (one colour)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.new("L", (6000, 5000), 254).save(buf, format="PNG")
    m = valid_members()
    m["maps/big/map.yaml"] = yaml.safe_dump(
        {
            "image": "map.png",
            "resolution": 0.05,
            "origin": [0.0, 0.0, 0.0],
            "negate": 0,
            "occupied_thresh": 0.65,
            "free_thresh": 0.196,
        }
    ).encode()
    m["maps/big/map.png"] = buf.getvalue()
    return zip_of(m)


def _deep_map_yaml() -> bytes:
    m = valid_members()
    m["maps/w/map.yaml"] = b"image: map.png\nextra: " + b"{a: " * 200 + b"1" + b"}" * 200
    return zip_of(m)


def _long_text_parquet(rows: int) -> bytes:
    """A Parquet table (~100 kB) whose text column holds one 1,000-character string on
    every row: dictionary encoding stores it once, decoding expands it ``rows`` times."""
    ep = make_episodes(1, 1)
    big = ep.iloc[np.zeros(rows, int)].reset_index(drop=True)
    big["note"] = "x" * 1000
    return _with_table("episodes.parquet", _parquet(big, compression="zstd"))


# (case id, builder of the zip bytes, environment overrides, the limit expected)
CASES = [
    # the two crashes of the issue, at the default limits
    ("zip-bomb-3GiB", zip_bomb, {}, "zip_ratio"),
    ("billion-laughs", lambda: with_meta(billion_laughs()), {}, "yaml_nodes"),
    # the zip
    ("zip-member-size", zip_bomb, {"CAUSALNAV_MAX_ZIP_RATIO": "100000"}, "file_bytes"),
    (
        "zip-total-size",
        lambda: zip_of(valid_members()),
        {"CAUSALNAV_MAX_BUNDLE_BYTES": "4000"},
        "bundle_bytes",
    ),
    ("zip-members", _many_members, {}, "zip_members"),
    ("gzip-bomb", lambda: _with_table("episodes.csv.gz", gzip_bomb_bytes()), {}, "zip_ratio"),
    (
        "gzip-size",
        lambda: _with_table("episodes.csv.gz", gzip_bomb_bytes()),
        {"CAUSALNAV_MAX_ZIP_RATIO": "100000"},
        "file_bytes",
    ),
    # YAML
    (
        "yaml-size",
        lambda: with_meta(
            b"name: big\n# " + np.random.default_rng(0).bytes(2**19).hex().encode() + b"\n"
        ),
        {},
        "yaml_bytes",
    ),
    ("yaml-nesting", lambda: with_meta(deep_yaml()), {}, "nesting"),
    ("map-yaml-nesting", _deep_map_yaml, {}, "nesting"),
    # the table
    ("csv-rows", lambda: zip_of(valid_members()), {"CAUSALNAV_MAX_ROWS": "100"}, "rows"),
    (
        "parquet-rows",
        lambda: _with_table("episodes.parquet", _parquet(make_episodes())),
        {"CAUSALNAV_MAX_ROWS": "100"},
        "rows",
    ),
    ("csv-columns", _wide_csv, {}, "columns"),
    ("csv-cells", lambda: zip_of(valid_members()), {"CAUSALNAV_MAX_CELLS": "1000"}, "cells"),
    (
        "parquet-row-groups",
        lambda: _with_table("episodes.parquet", _parquet(make_episodes(), row_group_size=1)),
        {},
        "parquet_row_groups",
    ),
    (
        "parquet-footer",
        lambda: _with_table("episodes.parquet", _parquet(make_episodes())),
        {"CAUSALNAV_MAX_PARQUET_METADATA_BYTES": "100"},
        "parquet_metadata_bytes",
    ),
    ("parquet-text-expands", lambda: _long_text_parquet(300_000), {}, "file_bytes"),
    ("samples", lambda: zip_of(valid_members()), {"CAUSALNAV_MAX_SAMPLES": "3"}, "samples"),
    (
        "participants",
        lambda: zip_of(valid_members()),
        {"CAUSALNAV_MAX_PARTICIPANTS": "1"},
        "participants",
    ),
    ("agents", lambda: _agents(101), {}, "agents"),
    # maps
    (
        "maps",
        lambda: _with_maps({"a": _small_map(), "b": _small_map()}),
        {"CAUSALNAV_MAX_MAPS": "1"},
        "maps",
    ),
    ("map-pixels", _huge_png_map, {}, "map_pixels"),
    (
        "total-map-pixels",
        lambda: _with_maps({"a": _small_map(), "b": _small_map()}),
        {"CAUSALNAV_MAX_TOTAL_MAP_PIXELS": "1000"},
        "total_map_pixels",
    ),
]
# row groups need more than the default 10,000 only when the table is that long: lower it
CASES = [
    (i, b, {**e, "CAUSALNAV_MAX_PARQUET_ROW_GROUPS": "10"} if k == "parquet_row_groups" else e, k)
    for i, b, e, k in CASES
]


@pytest.fixture(scope="module")
def built():
    """Each case's zip bytes, built once."""
    return {}


def _case_bytes(built, case_id, build) -> bytes:
    if case_id not in built:
        built[case_id] = build()
    return built[case_id]


def test_every_limit_has_a_case():
    # model: below; recording_poses: tests/test_recordings_errors.py (bags, not bundles)
    assert {k for *_, k in CASES} >= set(LIMITS) - {"model_bytes", "recording_poses"}


def _refusal(data: bytes, name: str) -> tuple[str | None, int]:
    """``load_bundle(data)`` under tracemalloc: (the BundleError's message, or None if it
    loaded; peak Python-tracked bytes). Other exceptions propagate."""
    tracemalloc.start()
    try:
        load_bundle(data, name=name)
        return None, tracemalloc.get_traced_memory()[1]
    except BundleError as exc:
        return str(exc), tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _validate(path: str) -> tuple[int, str]:
    """``causalnav validate PATH``: (exit code, what it wrote on stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = cli.main(["validate", path])
    return code, err.getvalue()


@pytest.mark.parametrize("case_id,build,env,key", CASES, ids=[c[0] for c in CASES])
def test_load_bundle_refuses(case_id, build, env, key, built, monkeypatch):
    data = _case_bytes(built, case_id, build)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    msg, peak = capped(_refusal, data, f"{case_id}.zip")
    assert msg is not None, f"{case_id} loaded"
    assert LIMITS[key].env in msg, msg  # names the limit and how to raise it
    assert "docs/bundle-format.md" in msg
    assert peak < PEAK_BYTES, peak


@pytest.mark.parametrize("case_id,build,env,key", CASES, ids=[c[0] for c in CASES])
def test_cli_validate_refuses_with_exit_2(case_id, build, env, key, built, monkeypatch, tmp_path):
    path = tmp_path / f"{case_id}.zip"
    path.write_bytes(_case_bytes(built, case_id, build))
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    code, err = capped(_validate, str(path))
    assert code == 2, err
    assert err.startswith("error: ") and LIMITS[key].env in err, err
    assert "Traceback" not in err


def test_raising_the_limit_lets_a_genuine_file_through(monkeypatch):
    data = zip_of(valid_members())
    monkeypatch.setenv("CAUSALNAV_MAX_SAMPLES", "3")
    with pytest.raises(BundleError):
        load_bundle(data)
    monkeypatch.setenv("CAUSALNAV_MAX_SAMPLES", "4")
    assert len(load_bundle(data).sample_ids) == 4


def test_limits_apply_to_folders_too(tmp_path, monkeypatch):
    from conftest import write_bundle_dir

    write_bundle_dir(tmp_path / "b")
    monkeypatch.setenv("CAUSALNAV_MAX_FILE_BYTES", "1000")
    with pytest.raises(BundleError, match="CAUSALNAV_MAX_FILE_BYTES") as exc:
        load_bundle(tmp_path / "b")
    assert exc.value.problems[0].file == "episodes.csv"


def test_a_bad_limit_setting_is_a_config_error(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("CAUSALNAV_MAX_ROWS", "lots")
    with pytest.raises(ConfigError, match="CAUSALNAV_MAX_ROWS='lots' is not a positive"):
        load_bundle(zip_of(valid_members()))
    path = tmp_path / "ok.zip"
    path.write_bytes(zip_of(valid_members()))
    assert cli.main(["validate", str(path)]) == 2
    assert "CAUSALNAV_MAX_ROWS" in capsys.readouterr().err
    # read inside the Parquet and image readers too: still a ConfigError, not "unreadable"
    with pytest.raises(ConfigError, match="CAUSALNAV_MAX_ROWS"):
        load_bundle(_with_table("episodes.parquet", _parquet(make_episodes())))
    monkeypatch.delenv("CAUSALNAV_MAX_ROWS")
    monkeypatch.setenv("CAUSALNAV_MAX_MAP_PIXELS", "0")
    with pytest.raises(ConfigError, match="CAUSALNAV_MAX_MAP_PIXELS"):
        load_bundle(_with_maps({"a": _small_map()}))


def test_yaml_anchors_within_the_limit_still_load():
    doc = (
        b"name: anchors\nprovenance:\n  base: &b {speed: 1.0, n: [1, 2]}\n"
        b"  copy: *b\n  merged: {<<: *b, n: [3]}\n"
    )
    b = load_bundle(with_meta(doc))
    assert b.meta.provenance["copy"] == {"speed": 1.0, "n": [1, 2]}
    assert b.meta.provenance["merged"] == {"speed": 1.0, "n": [3]}


def test_the_defaults_leave_room_for_the_bundled_dataset():
    b = load_bundle(ROOT / "assets" / "robot_following_sim")
    s = b.summary()
    assert len(b.episodes) * 4 < limit("rows") and s.samples * 10 < limit("samples")
    assert len(b.episodes) * len(b.episodes.columns) * 4 < limit("cells")


def test_the_defaults_admit_a_study_ten_times_the_bundled_dataset():
    from causalnav.data.validation import size_problems

    b = load_bundle(ROOT / "assets" / "robot_following_sim")
    s = b.summary()
    columns = [str(c) for c in b.episodes.columns]
    assert (
        size_problems(
            10 * len(b.episodes),
            columns,
            "episodes",
            n_samples=10 * s.samples,
            n_participants=10 * s.participants,
        )
        == []
    )
    # ...and stay finite: 100x is refused, by the rows
    [problem] = size_problems(100 * len(b.episodes), columns, "episodes")
    assert "CAUSALNAV_MAX_ROWS" in problem.message


# --- the two crashes of the issue, in a subprocess with a memory cap ---------------------


def _run_capped(args, cap_bytes: int, timeout: float):
    """Run the CLI with ARGS in a fresh Python whose address space is capped at
    ``cap_bytes``, killed after ``timeout`` s; (exit code, stderr, peak resident memory in
    bytes)."""
    import resource

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (cap_bytes, cap_bytes))

    proc = subprocess.run(
        [sys.executable, "-c", CLI_CHILD, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        preexec_fn=cap,
        timeout=timeout,
    )
    lines = proc.stderr.strip().splitlines()
    rss = int(lines[-1].split()[1]) * 1024 if lines and lines[-1].startswith("maxrss") else -1
    return proc.returncode, proc.stderr, rss


@pytest.fixture(scope="module")
def baseline_rss(tmp_path_factory):
    """Peak memory of ``validate`` on a small valid bundle (Python, pandas, pyarrow)."""
    path = tmp_path_factory.mktemp("ok") / "ok.zip"
    path.write_bytes(zip_of(valid_members()))
    code, err, rss = _run_capped(["validate", str(path)], 2 * 2**30, timeout=60)
    assert code == 0, err
    return rss


@pytest.mark.parametrize("kind", ["zip-bomb", "billion-laughs", "deep-yaml"])
def test_the_reported_crashes_exit_2_quickly_with_bounded_memory(kind, tmp_path, baseline_rss):
    data = {
        "zip-bomb": zip_bomb,
        "billion-laughs": lambda: with_meta(billion_laughs()),
        "deep-yaml": lambda: with_meta(deep_yaml()),
    }[kind]()
    path = tmp_path / f"{kind}.zip"
    path.write_bytes(data)
    # 2 GiB of address space: room for Python, pandas and pyarrow, far too little to
    # inflate the bomb (before the limits: MemoryError, exit 1, after 8-66 s); the timeout
    # is a hang guard, the time itself benchmarks/limits_bench.py's
    code, err, rss = _run_capped(["validate", str(path)], 2 * 2**30, timeout=60)
    assert code == 2, err
    assert "internal error" not in err and "Traceback" not in err
    assert "CAUSALNAV_MAX_" in err
    assert rss - baseline_rss < 128 * 2**20, (rss, baseline_rss)


# --- model files -------------------------------------------------------------------------

MODEL = ROOT / "assets" / "robot_following_sim.model.json"


def _model_variants(tmp_path):
    import json

    text = MODEL.read_text()
    doc = json.loads(text)
    future = dict(doc, format_version="99.0")
    variants = {
        "tampered": (text.replace('"n_steps": 8', '"n_steps": 9', 1), "content-hash"),
        "truncated": (text[: len(text) // 2], "not valid JSON"),
        "future-version": (json.dumps(future), "format version 99.0"),
        "nested": ("[" * 100_000 + "]" * 100_000, "nests deeper"),
        "not-utf8": ("\udcff", "not valid JSON"),
    }
    out = {}
    for name, (content, expect) in variants.items():
        p = tmp_path / f"{name}.json"
        p.write_bytes(content.encode("utf-8", "surrogateescape"))
        out[name] = (p, expect)
    return out


@pytest.mark.parametrize(
    "variant", ["tampered", "truncated", "future-version", "nested", "not-utf8"]
)
def test_bad_model_files_are_refused_with_exit_2(variant, tmp_path, capsys):
    path, expect = _model_variants(tmp_path)[variant]
    with pytest.raises(ModelError, match=expect):
        load_model(path)
    with pytest.raises(ModelError, match=expect):
        load_model(path.read_bytes(), name=path.name)  # an upload
    code = cli.main(["predict", str(path), str(ROOT / "assets" / "robot_following_sim")])
    err = capsys.readouterr().err
    assert code == 2 and expect in err and "Traceback" not in err, err


def test_an_oversized_model_file_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CAUSALNAV_MAX_MODEL_BYTES", "1000")
    with pytest.raises(ModelError, match="CAUSALNAV_MAX_MODEL_BYTES"):
        load_model(MODEL)
    with pytest.raises(ModelError, match="CAUSALNAV_MAX_MODEL_BYTES"):
        load_model(MODEL.read_bytes())
    assert cli.main(["predict", str(MODEL), str(ROOT / "assets" / "robot_following_sim")]) == 2
    assert "CAUSALNAV_MAX_MODEL_BYTES" in capsys.readouterr().err


def test_docs_list_every_limit_with_its_default():
    text = (ROOT / "docs" / "bundle-format.md").read_text()
    rows = {
        line.split("|")[3].strip(" `"): line.split("|")[2]
        for line in text.splitlines()
        if line.startswith("| ") and "`CAUSALNAV_MAX_" in line
    }
    assert set(rows) == {lim.env for lim in LIMITS.values()}
    for spec in LIMITS.values():
        assert f"{spec.default:,} " in rows[spec.env], (spec.env, rows[spec.env])


def test_the_upload_cap_matches_the_file_limit():
    import tomllib

    config = tomllib.loads((ROOT / ".streamlit" / "config.toml").read_text())
    assert config["server"]["maxUploadSize"] * 2**20 == LIMITS["file_bytes"].default
