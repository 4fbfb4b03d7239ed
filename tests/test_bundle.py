"""Dataset bundles: loading (folder / zip / bytes), every validation rule, the internal
form, conveniences, deterministic atomic writing, and the ``validate`` CLI verb."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from conftest import ROOT, TINY_META, make_episodes, write_bundle_dir

from causalnav import cli
from causalnav.data.bundle import bundle_from_frames, load_bundle, write_bundle
from causalnav.data.format import REQUIRED_COLUMNS, BundleMeta, BundleSummary
from causalnav.data.maps import from_occupancy
from causalnav.exceptions import BundleError, ConfigError

# The tiny fixture: samples p1-s1 (rows 0-40), p1-s2 (41-81), p2-s1 (82-122), p2-s2 (123-163),
# 41 frames each at 5 Hz, t = 0.0 ... 8.0 s.


def _problems(source, **kw):
    with pytest.raises(BundleError) as exc:
        load_bundle(source, **kw)
    return exc.value.problems


def _zip_bytes(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return buf.getvalue()


def _folder_members(path: Path, prefix: str = "") -> dict[str, bytes]:
    return {
        prefix + p.relative_to(path).as_posix(): p.read_bytes()
        for p in sorted(path.rglob("*"))
        if p.is_file()
    }


def _warehouse_map():
    grid = np.zeros((20, 30), bool)
    grid[5:8, 3:20] = True  # a shelf
    return from_occupancy(grid, 0.5, (-5.0, -5.0))


# =========================================================================================
# Loading valid bundles
# =========================================================================================


@pytest.mark.parametrize("table", ["csv", "csv.gz", "parquet"])
def test_folder_in_each_table_format_loads_to_the_same_bundle(tmp_path, table):
    df = make_episodes()
    b = load_bundle(write_bundle_dir(tmp_path / table, df, table=table))
    assert b.equals(bundle_from_frames(TINY_META, df))
    assert b.source == str(tmp_path / table)
    assert b.meta == BundleMeta(name="tiny", description="tests")


def test_internal_form(tmp_path):
    # interleave two samples row by row (t still increases within each) and use
    # numeric-looking ids: the result is sorted by first appearance then t, ids are str
    df = make_episodes(n_participants=1, samples_per_participant=2)
    a, b = df[df.sample_id == "p1-s1"], df[df.sample_id == "p1-s2"]
    mixed = pd.concat([b.iloc[[0]], a, b.iloc[1:]]).reset_index(drop=True)
    mixed["participant_id"] = "007"
    mixed = mixed.drop(columns=["competence"])
    path = write_bundle_dir(tmp_path / "b", mixed)
    ep = load_bundle(path).episodes
    assert list(ep.columns[: len(REQUIRED_COLUMNS)]) == list(REQUIRED_COLUMNS)
    assert list(ep.columns[len(REQUIRED_COLUMNS) :]) == [
        "competence",
        "intention",
        "agent_0_x",
        "agent_0_y",
        "agent_0_theta",
    ]
    assert isinstance(ep.index, pd.RangeIndex) and ep.index[0] == 0
    assert ep["sample_id"].tolist() == ["p1-s2"] * 41 + ["p1-s1"] * 41
    assert (ep.groupby("sample_id")["t"].diff().dropna() > 0).all()
    assert ep["participant_id"].unique().tolist() == ["007"]  # leading zeros kept
    assert pd.api.types.is_string_dtype(ep["participant_id"])
    assert pd.api.types.is_string_dtype(ep["sample_id"])
    for c in REQUIRED_COLUMNS[2:] + ("competence", "intention", "agent_0_x"):
        assert ep[c].dtype == np.float64, c
    assert ep["competence"].isna().all()  # absent column -> unrated


def test_numeric_ids_in_parquet_become_plain_strings(tmp_path):
    df = make_episodes()
    df["participant_id"] = df["participant_id"].str[1:].astype(int)
    df["sample_id"] = pd.factorize(df["sample_id"])[0].astype(float) + 10
    b = load_bundle(write_bundle_dir(tmp_path / "b", df, table="parquet"))
    assert b.participant_ids == ["1", "2"]
    assert b.sample_ids == ["10", "11", "12", "13"]


def test_text_ids_that_look_like_missing_values_are_kept(tmp_path):
    df = make_episodes()
    df["participant_id"] = np.where(df["participant_id"] == "p1", "NA", "None")
    assert load_bundle(write_bundle_dir(tmp_path / "b", df)).participant_ids == ["NA", "None"]


def test_dataset_yaml_defaults(tmp_path):
    path = write_bundle_dir(tmp_path / "b", meta={"name": "only a name"})
    assert load_bundle(path).meta == BundleMeta(name="only a name")
    m = BundleMeta(name="x")
    assert (m.window_s, m.rating_scale, m.high_threshold, m.frame, m.units) == (
        8.0,
        (1, 5),
        4,
        "world",
        "metres/radians",
    )


def test_maps_and_scene_ids(tmp_path):
    m = _warehouse_map()
    df = make_episodes(scene_id="warehouse")
    df.loc[df.sample_id == "p2-s2", "scene_id"] = ""  # no map for this sample: allowed
    b = load_bundle(write_bundle_dir(tmp_path / "b", df, maps={"warehouse": m}))
    assert set(b.maps) == {"warehouse"} and b.maps["warehouse"].equals(m)
    assert b.ratings()["scene_id"].tolist() == ["warehouse"] * 3 + [""]
    with pytest.raises(TypeError):
        b.maps["other"] = m  # read-only


def test_unrated_sample_is_allowed(tmp_path):
    df = make_episodes()
    df.loc[df.sample_id == "p2-s1", ["competence", "intention"]] = np.nan
    b = load_bundle(write_bundle_dir(tmp_path / "b", df))
    r = b.ratings()
    assert r.loc[r.sample_id == "p2-s1", ["competence", "intention"]].isna().all(axis=None)
    assert b.summary().rated_samples == 3


# --- zips and uploads ------------------------------------------------------------------


def test_zip_path_bytes_and_file_object(tmp_path):
    folder = write_bundle_dir(tmp_path / "b")
    expected = load_bundle(folder)
    data = _zip_bytes(_folder_members(folder))
    (tmp_path / "b.zip").write_bytes(data)
    assert load_bundle(tmp_path / "b.zip").equals(expected)
    assert load_bundle(data, name="upload.zip").source == "upload.zip"
    assert load_bundle(data).equals(expected)

    class Upload(io.BytesIO):  # like Streamlit's UploadedFile: BytesIO with a name
        name = "mine.zip"

    f = Upload(data)
    f.seek(3)
    b = load_bundle(f)
    assert b.equals(expected) and b.source == "mine.zip"
    assert f.tell() == 3  # the caller's position is untouched

    class Stream:  # a plain binary reader without getvalue()
        def __init__(self, data):
            self._f = io.BytesIO(data)

        def read(self, *a):
            return self._f.read(*a)

        def seek(self, *a):
            return self._f.seek(*a)

        def tell(self):
            return self._f.tell()

    s = Stream(data)
    assert load_bundle(s).equals(expected) and s.tell() == 0


def test_zip_with_one_top_level_folder_and_macos_litter(tmp_path):
    folder = write_bundle_dir(tmp_path / "b")
    members = _folder_members(folder, prefix="my_bundle/")
    members["__MACOSX/my_bundle/._episodes.csv"] = b"\x00\x05junk"
    members["my_bundle/.DS_Store"] = b"junk"
    assert load_bundle(_zip_bytes(members)).equals(load_bundle(folder))


def test_zip_with_maps(tmp_path):
    folder = write_bundle_dir(
        tmp_path / "b", make_episodes(scene_id="w"), maps={"w": _warehouse_map()}
    )
    b = load_bundle(_zip_bytes(_folder_members(folder)))
    assert b.maps["w"].equals(_warehouse_map())


# =========================================================================================
# Every kind of bad input: through load_bundle and through `validate` (exit 2)
# =========================================================================================


def _csv_case(mutate, meta=None, table="csv"):
    """A case that writes the tiny bundle after ``mutate(df) -> df``."""

    def build(tmp_path):
        return write_bundle_dir(tmp_path / "bad", mutate(make_episodes()), meta=meta, table=table)

    return build


def _set(row, col, value):
    def mutate(df):
        df[col] = df[col].astype(object)
        df.loc[row, col] = value
        return df

    return mutate


def _edit_file(rel, content, table="csv", episodes=None, maps=None):
    def build(tmp_path):
        path = write_bundle_dir(tmp_path / "bad", episodes, table=table, maps=maps)
        target = path / rel
        if content is None:
            target.unlink()
        else:
            target.write_bytes(content)
        return path

    return build


def _shift_t(sample, by):
    def mutate(df):
        df.loc[df.sample_id == sample, "t"] += by
        return df

    return mutate


def _single_frame(df):
    extra = df[df.sample_id == "p2-s2"].iloc[[0]].assign(sample_id="p2-s9")
    return pd.concat([df, extra], ignore_index=True)


def _zip_case(members):
    def build(tmp_path):
        base = _folder_members(write_bundle_dir(tmp_path / "src"))
        path = tmp_path / "bad.zip"
        path.write_bytes(_zip_bytes({**base, **members}))
        return path

    return build


def _not_a_bundle(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("hello")
    return path


def _with_map(yaml_text=None, image=None):
    def build(tmp_path):
        path = write_bundle_dir(
            tmp_path / "bad",
            make_episodes(scene_id="warehouse"),
            maps={"warehouse": _warehouse_map()},
        )
        if yaml_text is not None:
            (path / "maps/warehouse/map.yaml").write_text(yaml_text)
        if image is not None:
            (path / "maps/warehouse/map.png").write_bytes(image)
        return path

    return build


def _two_tables(tmp_path):
    path = write_bundle_dir(tmp_path / "bad")
    make_episodes().to_parquet(path / "episodes.parquet")
    return path


# (id, builder, expected file, sample, column, row, text in the message)
CASES = [
    (
        "missing-column",
        _csv_case(lambda df: df.drop(columns=["robot_x"])),
        "episodes.csv",
        None,
        "robot_x",
        None,
        "missing required column 'robot_x'",
    ),
    (
        "nan-required",
        _csv_case(_set(5, "robot_y", np.nan)),
        "episodes.csv",
        "p1-s1",
        "robot_y",
        5,
        "missing value",
    ),
    (
        "inf-required",
        _csv_case(_set(42, "human_x", np.inf)),
        "episodes.csv",
        "p1-s2",
        "human_x",
        42,
        "infinite value",
    ),
    (
        "non-numeric",
        _csv_case(_set(7, "goal_x", "abc")),
        "episodes.csv",
        "p1-s1",
        "goal_x",
        7,
        "non-numeric value 'abc'",
    ),
    (
        "non-numeric-parquet",  # a text column in parquet (e.g. exported from a spreadsheet)
        _csv_case(
            lambda df: df.assign(t=df.t.astype(str).where(df.index != 8, "soon")), table="parquet"
        ),
        "episodes.parquet",
        "p1-s1",
        "t",
        8,
        "non-numeric value 'soon'",
    ),
    (
        "empty-participant",
        _csv_case(_set(3, "participant_id", "")),
        "episodes.csv",
        "p1-s1",
        "participant_id",
        3,
        "empty participant_id",
    ),
    (
        "empty-sample-id",
        _csv_case(_set(90, "sample_id", "")),
        "episodes.csv",
        None,
        "sample_id",
        90,
        "empty sample_id",
    ),
    (
        "rating-outside-scale",
        _csv_case(
            lambda df: df.assign(competence=np.where(df.sample_id == "p2-s1", 7, df.competence))
        ),
        "episodes.csv",
        "p2-s1",
        "competence",
        82,
        "rating 7 is outside rating_scale [1, 5]",
    ),
    (
        "rating-non-integer",
        _csv_case(
            lambda df: df.assign(intention=np.where(df.sample_id == "p1-s2", 3.5, df.intention))
        ),
        "episodes.csv",
        "p1-s2",
        "intention",
        41,
        "rating 3.5 is not a whole number",
    ),
    (
        "rating-not-constant",
        _csv_case(
            lambda df: df.assign(
                competence=np.where(df.index == 10, df.competence % 5 + 1, df.competence)
            )
        ),
        "episodes.csv",
        "p1-s1",
        "competence",
        10,
        "rating changes within the sample",
    ),
    (
        "rating-mixed-nan",
        _csv_case(_set(130, "intention", np.nan)),
        "episodes.csv",
        "p2-s2",
        "intention",
        130,
        "rating given in 40 of 41 frames",
    ),
    (
        "duplicate-t",
        _csv_case(_set(4, "t", 0.6)),
        "episodes.csv",
        "p1-s1",
        "t",
        4,
        "duplicate t = 0.6",
    ),
    (
        "decreasing-t",
        _csv_case(_set(50, "t", 0.1)),
        "episodes.csv",
        "p1-s2",
        "t",
        50,
        "t decreases from 1.6 s to 0.1 s",
    ),
    (
        "t-not-starting-at-0",
        _csv_case(_shift_t("p1-s1", 0.5)),
        "episodes.csv",
        "p1-s1",
        "t",
        0,
        "t starts at 0.5 s",
    ),
    (
        "window-too-short",
        _csv_case(lambda df: df[~((df.sample_id == "p2-s2") & (df.t > 7.5))]),
        "episodes.csv",
        "p2-s2",
        "t",
        123,
        "window too short: t reaches 7.4 s",
    ),
    ("single-frame", _csv_case(_single_frame), "episodes.csv", "p2-s9", "t", 164, "single frame"),
    (
        "sample-two-participants",
        _csv_case(lambda df: df.assign(sample_id=df.sample_id.replace({"p2-s1": "p1-s1"}))),
        "episodes.csv",
        "p1-s1",
        "sample_id",
        82,
        "belongs to 2 participants (p1, p2)",
    ),
    (
        "agent-incomplete",
        _csv_case(lambda df: df.drop(columns=["agent_0_y"])),
        "episodes.csv",
        None,
        "agent_0_y",
        None,
        "agent_0_y missing",
    ),
    (
        "agent-half-position",
        _csv_case(_set(2, "agent_0_x", 1.0)),
        "episodes.csv",
        "p1-s1",
        "agent_0_x",
        2,
        "both given or both empty",
    ),
    (
        "scene-without-map",
        _csv_case(lambda df: df.assign(scene_id=np.where(df.sample_id == "p1-s2", "lab", ""))),
        "episodes.csv",
        "p1-s2",
        "scene_id",
        41,
        "scene_id 'lab' has no map",
    ),
    (
        "invalid-map",
        _with_map(yaml_text="image: map.png\nresolution: -1\n"),
        "maps/warehouse/map.yaml",
        None,
        None,
        None,
        "'resolution' must be a positive",
    ),
    (
        "unreadable-map-image",
        _with_map(image=b"not a png"),
        "maps/warehouse/map.png",
        None,
        None,
        None,
        "cannot read the map image",
    ),
    (
        "malformed-dataset-yaml",
        _edit_file("dataset.yaml", b"name: [unclosed\n"),
        "dataset.yaml",
        None,
        None,
        None,
        "not valid YAML: line 2",
    ),
    (
        "invalid-dataset-yaml",
        _edit_file(
            "dataset.yaml", yaml.safe_dump({"name": "x", "window_s": -1, "frame": "robot"}).encode()
        ),
        "dataset.yaml",
        None,
        None,
        None,
        "'window_s' must be a positive number",
    ),
    (
        "dataset-yaml-not-mapping",
        _edit_file("dataset.yaml", b"- a\n- b\n"),
        "dataset.yaml",
        None,
        None,
        None,
        "expected a YAML mapping",
    ),
    (
        "missing-dataset-yaml",
        _edit_file("dataset.yaml", None),
        "dataset.yaml",
        None,
        None,
        None,
        "missing dataset.yaml",
    ),
    ("empty-table", _edit_file("episodes.csv", b""), "episodes.csv", None, None, None, "is empty"),
    (
        "header-only-table",
        _edit_file("episodes.csv", b"participant_id,sample_id,t\n"),
        "episodes.csv",
        None,
        None,
        None,
        "has no rows",
    ),
    (
        "garbage-binary-csv",
        _edit_file("episodes.csv", bytes(range(256)) * 8),
        "episodes.csv",
        None,
        None,
        None,
        "is not a text CSV file",
    ),
    (
        "garbage-text-csv",
        _edit_file("episodes.csv", b"Dear diary,\ntoday the robot...\n"),
        "episodes.csv",
        None,
        None,
        None,
        "does not look like an episodes table",
    ),
    (
        "garbage-parquet",
        _edit_file("episodes.parquet", b"PAR1 not really", table="parquet"),
        "episodes.parquet",
        None,
        None,
        None,
        "is not a readable Parquet file",
    ),
    (
        "no-table",
        _edit_file("episodes.csv", None),
        "episodes.parquet",
        None,
        None,
        None,
        "no episodes table",
    ),
    ("two-tables", _two_tables, "episodes.parquet", None, None, None, "several episodes tables"),
    (
        "zip-traversal",
        _zip_case({"../evil.txt": b"x"}),
        None,
        None,
        None,
        None,
        "zip member '../evil.txt' points outside the bundle",
    ),
    (
        "zip-absolute",
        _zip_case({"/etc/evil.txt": b"x"}),
        None,
        None,
        None,
        None,
        "points outside the bundle",
    ),
    ("not-a-bundle", _not_a_bundle, None, None, None, None, "is neither a folder nor a .zip file"),
    (
        "does-not-exist",
        lambda tmp_path: tmp_path / "nowhere",
        None,
        None,
        None,
        None,
        "no such file or folder",
    ),
]


def _find(problems, file, sample, column, row, text):
    for p in problems:
        if (
            text in p.message
            and p.file == file
            and p.sample_id == sample
            and p.column == column
            and p.row == row
        ):
            return p
    pytest.fail(
        f"no problem ({file}, {sample}, {column}, {row}, {text!r}) in:\n"
        + "\n".join(map(str, problems))
    )


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_reported_by_load_bundle(tmp_path, case):
    _, build, file, sample, column, row, text = case
    _find(_problems(build(tmp_path)), file, sample, column, row, text)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_gives_validate_exit_2(tmp_path, case, capsys):
    _, build, file, sample, column, row, text = case
    path = build(tmp_path)
    assert cli.main(["validate", str(path)]) == 2
    out = capsys.readouterr()
    assert "Traceback" not in out.err and out.out == ""
    assert out.err.startswith(f"error: {path}: ")
    assert text in out.err
    for part in (
        f"file {file}" if file else None,
        f"sample {sample}" if sample else None,
        f"column {column}" if column else None,
        f"row {row}" if row is not None else None,
    ):
        if part:
            assert part in out.err


def test_every_problem_is_collected_not_just_the_first(tmp_path):
    df = make_episodes().drop(columns=["goal_y"])
    df["robot_x"] = df["robot_x"].astype(object)
    df.loc[3, "robot_x"] = "x"
    df.loc[df.sample_id == "p2-s2", "competence"] = 9
    df.loc[df.sample_id == "p1-s2", "t"] += 1.0
    path = write_bundle_dir(tmp_path / "b", df, meta={"name": "m", "window_s": "long"})
    probs = _problems(path)
    got = {(p.file, p.column) for p in probs}
    assert {
        ("dataset.yaml", None),
        ("episodes.csv", "goal_y"),
        ("episodes.csv", "robot_x"),
        ("episodes.csv", "competence"),
        ("episodes.csv", "t"),
    } <= got


def test_a_broken_column_is_listed_then_summarised(tmp_path):
    df = make_episodes()
    df["human_y"] = np.nan
    probs = _problems(write_bundle_dir(tmp_path / "b", df))
    assert len(probs) == 21  # 20 rows listed one by one, then one summary line
    assert [p.row for p in probs[:20]] == list(range(20))
    assert probs[20].message.startswith("... and 144 more rows with missing values")
    assert "4 samples" in probs[20].message


def test_dataset_yaml_checks(tmp_path):
    meta = {
        "name": "",
        "windw_s": 8,
        "rating_scale": [5, 1],
        "high_threshold": 1,
        "units": "feet",
        "provenance": [1, 2],
        "description": 3,
    }
    msgs = " | ".join(p.message for p in _problems(write_bundle_dir(tmp_path / "b", meta=meta)))
    for needle in (
        "unknown key 'windw_s'",
        "Did you mean 'window_s'",
        "'name' must be",
        "'rating_scale' must be",
        "'units' must be",
        "'provenance' must be",
        "'description' must be",
    ):
        assert needle in msgs
    probs = _problems(write_bundle_dir(tmp_path / "c", meta={"name": "n", "rating_scale": [1, 3]}))
    assert "'high_threshold' 4 must lie inside rating_scale [1, 3]" in probs[0].message


def test_rating_scale_from_dataset_yaml_is_used(tmp_path):
    df = make_episodes()
    df["competence"] = 9.0
    df["intention"] = 0.0
    meta = {"name": "wide", "rating_scale": [0, 10], "high_threshold": 7}
    b = load_bundle(write_bundle_dir(tmp_path / "b", df, meta=meta))
    assert b.summary().share_high_competence == 1.0
    assert b.summary().share_high_intention == 0.0


# =========================================================================================
# In memory: bundle_from_frames, and "a failed load changes nothing"
# =========================================================================================


def test_bundle_from_frames_validates_the_same_way():
    df = make_episodes()
    df.loc[5, "robot_y"] = np.nan
    with pytest.raises(BundleError) as exc:
        bundle_from_frames(TINY_META, df, source="sim")
    p = exc.value.problems[0]
    assert (p.file, p.sample_id, p.column, p.row) == ("episodes", "p1-s1", "robot_y", 5)
    assert str(exc.value).startswith("sim: 1 problem found")


def test_bundle_from_frames_accepts_meta_objects_and_maps():
    meta = BundleMeta(name="sim", provenance={"simulator": {"seed": np.int64(3), "sizes": (1, 2)}})
    b = bundle_from_frames(meta, make_episodes(scene_id="w"), maps={"w": _warehouse_map()})
    assert b.is_simulated
    assert b.meta.provenance == {"simulator": {"seed": 3, "sizes": [1, 2]}}
    assert type(b.meta.provenance["simulator"]["seed"]) is int
    with pytest.raises(BundleError, match="not usable as a folder name"):
        bundle_from_frames(meta, make_episodes(), maps={"../x": _warehouse_map()})
    with pytest.raises(BundleError, match="expected an OccupancyMap"):
        bundle_from_frames(meta, make_episodes(), maps={"w": "a map"})
    with pytest.raises(BundleError, match="pandas DataFrame"):
        bundle_from_frames(meta, {"t": [0.0]})


def test_a_failed_load_mutates_nothing():
    df = make_episodes()
    df.loc[3, "competence"] = 42
    before = df.copy()
    meta = {"name": "x", "provenance": {"a": [1]}}
    with pytest.raises(BundleError):
        bundle_from_frames(meta, df)
    assert df.equals(before) and meta == {"name": "x", "provenance": {"a": [1]}}
    good = make_episodes()
    kept = good.copy()
    b = bundle_from_frames(meta, good)
    assert good.equals(kept)
    meta["provenance"]["a"].append(2)  # the bundle holds its own copy
    assert b.meta.provenance == {"a": [1]}


def test_a_failed_upload_keeps_the_file_position(tmp_path):
    f = io.BytesIO(b"not a zip at all")
    f.seek(4)
    with pytest.raises(BundleError, match="not a readable .zip"):
        load_bundle(f)
    assert f.tell() == 4


# =========================================================================================
# Conveniences
# =========================================================================================


def test_conveniences(tiny_bundle):
    b = tiny_bundle
    assert b.sample_ids == ["p1-s1", "p1-s2", "p2-s1", "p2-s2"]
    assert b.participant_ids == ["p1", "p2"]
    assert b.agent_ids == ["0"]
    assert b.frame_rate == pytest.approx(5.0)
    assert not b.is_simulated
    s = b.sample("p2-s1")
    assert len(s) == 41 and s["sample_id"].unique().tolist() == ["p2-s1"]
    assert isinstance(s.index, pd.RangeIndex) and s.index[0] == 0
    r = b.ratings()
    assert list(r.columns) == ["sample_id", "participant_id", "competence", "intention"]
    assert r["sample_id"].tolist() == b.sample_ids
    assert r["participant_id"].tolist() == ["p1", "p1", "p2", "p2"]


def test_unknown_sample_names_it_and_some_valid_ones(tiny_bundle):
    with pytest.raises(ConfigError) as exc:
        tiny_bundle.sample("p9-s9")
    assert "'p9-s9'" in str(exc.value) and "'p1-s1'" in str(exc.value)


def test_summary(tiny_bundle):
    s = tiny_bundle.summary()
    assert isinstance(s, BundleSummary)
    r = tiny_bundle.ratings()
    assert (s.participants, s.samples, s.frames, s.agents) == (2, 4, 164, 1)
    assert s.rated_samples == 4
    assert s.share_high_competence == pytest.approx((r.competence >= 4).mean())
    assert s.share_high_intention == pytest.approx((r.intention >= 4).mean())
    text = str(s)
    assert "tiny" in text and "4 from 2 participants" in text and "5 Hz" in text
    with pytest.raises(AttributeError):
        s.samples = 5  # frozen


def test_agent_ids_in_natural_order():
    df = make_episodes(n_agents=11)
    assert bundle_from_frames(TINY_META, df).agent_ids == [str(k) for k in range(11)]


def test_surprise_and_extra_columns_are_kept():
    df = make_episodes()
    df["surprise"] = 2.0
    df["note"] = "x"
    b = bundle_from_frames(TINY_META, df)
    assert "surprise" in b.ratings().columns
    assert b.episodes.columns[-1] == "note"


# =========================================================================================
# Writing
# =========================================================================================


@pytest.mark.parametrize("fmt", ["parquet", "csv", "csv.gz"])
def test_write_bundle_round_trips(tmp_path, fmt):
    df = make_episodes(scene_id="w")
    df["surprise"] = 3.0
    df.loc[df.sample_id == "p1-s2", ["competence", "intention"]] = np.nan
    b = bundle_from_frames(
        {**TINY_META, "provenance": {"simulator": {"seed": 1}}}, df, maps={"w": _warehouse_map()}
    )
    out = write_bundle(b, tmp_path / "out", table_format=fmt)
    assert out == tmp_path / "out"
    assert sorted(_folder_members(out)) == sorted(
        ["dataset.yaml", f"episodes.{fmt}", "maps/w/map.yaml", "maps/w/map.png"]
    )
    assert load_bundle(out).equals(b)
    # deterministic: the same bundle gives identical bytes
    again = write_bundle(b, tmp_path / "again", table_format=fmt)
    assert _folder_members(out) == _folder_members(again)


def test_dataset_yaml_key_order(tmp_path, tiny_bundle):
    text = (write_bundle(tiny_bundle, tmp_path / "o") / "dataset.yaml").read_text()
    keys = [line.split(":")[0] for line in text.splitlines() if line[:1] not in (" ", "-")]
    assert keys == [
        "name",
        "description",
        "window_s",
        "rating_scale",
        "high_threshold",
        "frame",
        "units",
        "provenance",
    ]


def _read_with_fastparquet(path: Path) -> tuple[pd.DataFrame, dict]:
    """A Parquet table and its footer's key-value metadata through fastparquet, a second
    reader that shares no code with Arrow (its own Thrift footer parser and page decoder)."""
    import fastparquet

    pf = fastparquet.ParquetFile(str(path))
    return pf.to_pandas(), dict(pf.key_value_metadata)


def _statistics_entry_is_bound_to_the_bytes(path: Path, entry: str) -> bool:
    """The footer entry's SHA-256 is that of every byte before the footer, read here from the
    file's own layout (the footer's length sits in the 4 bytes before the closing PAR1)."""
    import hashlib
    import json
    import struct

    raw = path.read_bytes()
    footer = struct.unpack("<I", raw[-8:-4])[0]
    return json.loads(entry)["sha256"] == hashlib.sha256(raw[: len(raw) - 8 - footer]).hexdigest()


def test_a_written_parquet_table_reads_the_same_with_fastparquet(tmp_path):
    """What write_bundle writes, read by a second, independent Parquet reader: the same
    rows, columns and values (NaN ratings and an extra column included), and the robots'
    statistics in the footer, bound to the bytes they were computed from."""
    import json

    from causalnav.search.feasibility import robot_statistics

    df = make_episodes(scene_id="w")
    df["surprise"] = 3.0
    df.loc[df.sample_id == "p1-s2", ["competence", "intention"]] = np.nan
    b = bundle_from_frames(TINY_META, df, maps={"w": _warehouse_map()})
    table = write_bundle(b, tmp_path / "out") / "episodes.parquet"
    got, footer = _read_with_fastparquet(table)
    pd.testing.assert_frame_equal(
        got, b.episodes.reset_index(drop=True), check_dtype=False, check_exact=True
    )
    entry = footer["causalnav.robot_statistics"]
    assert _statistics_entry_is_bound_to_the_bytes(table, entry)
    stats = {k: v for k, v in json.loads(entry).items() if k not in ("version", "sha256")}
    assert stats == robot_statistics(b)


def test_the_shipped_table_reads_the_same_with_fastparquet():
    table = ROOT / "assets" / "robot_following_sim" / "episodes.parquet"
    got, footer = _read_with_fastparquet(table)
    shipped = load_bundle(ROOT / "assets" / "robot_following_sim")
    pd.testing.assert_frame_equal(
        got, shipped.episodes.reset_index(drop=True), check_dtype=False, check_exact=True
    )
    assert _statistics_entry_is_bound_to_the_bytes(table, footer["causalnav.robot_statistics"])


def test_write_bundle_refuses_to_clobber(tmp_path, tiny_bundle):
    out = write_bundle(tiny_bundle, tmp_path / "o")
    with pytest.raises(ConfigError, match="overwrite=True"):
        write_bundle(tiny_bundle, out)
    write_bundle(tiny_bundle, out, table_format="csv", overwrite=True)
    assert sorted(p.name for p in out.iterdir()) == ["dataset.yaml", "episodes.csv"]
    other = tmp_path / "home"
    other.mkdir()
    (other / "thesis.tex").write_text("precious")
    with pytest.raises(ConfigError, match="not a bundle folder"):
        write_bundle(tiny_bundle, other, overwrite=True)
    assert (other / "thesis.tex").read_text() == "precious"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert load_bundle(write_bundle(tiny_bundle, empty)).equals(tiny_bundle)
    with pytest.raises(ConfigError, match="table_format"):
        write_bundle(tiny_bundle, tmp_path / "x", table_format="xlsx")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp dirs


def test_write_bundle_is_atomic(tmp_path, tiny_bundle, monkeypatch):
    import causalnav.data.bundle as bundle_mod

    out = write_bundle(tiny_bundle, tmp_path / "o")
    before = _folder_members(out)
    real_write = Path.write_bytes

    def failing(self, data):
        if self.name.startswith("episodes"):
            raise OSError("disk full")
        return real_write(self, data)

    monkeypatch.setattr(Path, "write_bytes", failing)
    with pytest.raises(OSError, match="disk full"):
        bundle_mod.write_bundle(tiny_bundle, tmp_path / "new")
    with pytest.raises(OSError, match="disk full"):
        bundle_mod.write_bundle(tiny_bundle, out, overwrite=True)
    monkeypatch.undo()
    assert not (tmp_path / "new").exists()
    assert _folder_members(out) == before  # the old bundle survives a failed overwrite
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


# =========================================================================================
# Speed, and the CLI on good input
# =========================================================================================


def _big_episodes(n_samples=3000, n_frames=41):
    """3,000 samples x 41 frames, built vectorised (make_episodes loops per sample)."""
    rng = np.random.default_rng(0)
    t = np.tile(np.arange(n_frames) / 5.0, n_samples)
    sid = np.repeat(np.arange(n_samples), n_frames)
    n = len(t)
    d = {"participant_id": (sid // 50).astype(str), "sample_id": sid.astype(str), "t": t}
    for c in REQUIRED_COLUMNS[3:]:
        d[c] = rng.normal(size=n)
    d["competence"] = np.repeat(rng.integers(1, 6, n_samples), n_frames).astype(float)
    d["intention"] = np.repeat(rng.integers(1, 6, n_samples), n_frames).astype(float)
    for k in range(3):
        for p in ("x", "y", "theta"):
            d[f"agent_{k}_{p}"] = rng.normal(size=n)
    return pd.DataFrame(d)


def test_validating_123k_rows(tmp_path):
    """3,000 samples x 41 frames, the samples in shuffled order: each keeps its frames and
    values, and the table reads back from Parquet the same (the speed of both:
    benchmarks/steps_bench.py)."""
    df = _big_episodes()
    assert len(df) == 123_000
    blocks = np.random.default_rng(0).permutation(3000)
    shuffled = df.iloc[(blocks[:, None] * 41 + np.arange(41)).ravel()]
    b = bundle_from_frames(TINY_META, shuffled)
    assert sorted(b.sample_ids) == sorted(df["sample_id"].unique())
    for sid in ("0", "1234", "2999"):
        want, got = df[df["sample_id"] == sid], b.sample(sid)
        for c in ("t", "robot_x", "human_y", "competence"):
            np.testing.assert_array_equal(got[c].to_numpy(), want[c].to_numpy())
    shuffled.to_parquet(tmp_path / "episodes.parquet")
    (tmp_path / "dataset.yaml").write_text("name: big\n")
    assert load_bundle(tmp_path).episodes.equals(b.episodes)


def test_validate_prints_a_summary(tmp_path, capsys):
    path = write_bundle_dir(tmp_path / "b")
    assert cli.main(["validate", str(path)]) == 0
    out = capsys.readouterr()
    assert "4 from 2 participants" in out.out and "OK" in out.out and out.err == ""


def test_validate_as_a_real_process(tmp_path):
    good = write_bundle_dir(tmp_path / "good")
    bad = write_bundle_dir(tmp_path / "bad", make_episodes().drop(columns=["human_theta"]))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    ok = subprocess.run(
        [sys.executable, "-m", "causalnav", "validate", str(good)],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=60,
    )
    assert ok.returncode == 0, ok.stderr
    assert "4 from 2 participants" in ok.stdout
    res = subprocess.run(
        [sys.executable, "-m", "causalnav", "validate", str(bad)],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=60,
    )
    assert res.returncode == 2
    assert "column human_theta" in res.stderr and "Traceback" not in res.stderr


def test_bundle_errors_survive_pickling(tmp_path):
    """A BundleError crosses process boundaries (joblib, Dask, a forked child) with its
    problems, source and message intact; so do the other errors' settings."""
    import pickle

    ep = make_episodes()
    ep["robot_x"] = ep["robot_x"].astype(object)
    ep.loc[3, "robot_x"] = "abc"
    with pytest.raises(BundleError) as err:
        load_bundle(write_bundle_dir(tmp_path / "b", ep))
    back = pickle.loads(pickle.dumps(err.value))
    assert type(back) is BundleError and str(back) == str(err.value)
    assert back.source == err.value.source and back.problems == err.value.problems
    config = ConfigError("--epsilon 2: expected 0 < epsilon < 1.", params=("epsilon",))
    again = pickle.loads(pickle.dumps(config))
    assert str(again) == str(config) and again.params == ("epsilon",)
