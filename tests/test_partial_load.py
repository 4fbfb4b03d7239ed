"""load_bundle(samples=...): a command about one sample reads and validates that sample's
rows only (the ``sample_id`` column, then the row groups that hold them), and falls back to
the whole bundle whenever that cannot answer exactly."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from conftest import ROOT, make_episodes, write_bundle_dir

from causalnav import BundleError, load_bundle
from causalnav.cli import main
from causalnav.data import bundle as bundle_module
from causalnav.data import cache, statistics
from causalnav.search.feasibility import robot_statistics

DEFAULT = ROOT / "assets" / "robot_following_sim"
MODEL = ROOT / "assets" / "robot_following_sim.model.json"


@pytest.fixture(autouse=True)
def _own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))


def _rows_of(bundle, sample_id):
    ep = bundle.episodes
    return ep[ep["sample_id"] == sample_id].reset_index(drop=True)


def test_the_rows_of_one_sample_equal_the_whole_bundles(monkeypatch):
    validated = []
    real = bundle_module._validate_episodes
    monkeypatch.setattr(
        bundle_module,
        "_validate_episodes",
        lambda df, *a, **k: validated.append(len(df)) or real(df, *a, **k),
    )
    part = load_bundle(DEFAULT, samples=["P01_S48"])
    assert validated == [41]  # only that sample's 41 frames were validated
    whole = load_bundle(DEFAULT)
    assert part.partial and not whole.partial
    assert part.sample_ids == ["P01_S48"]
    pd.testing.assert_frame_equal(part.episodes, _rows_of(whole, "P01_S48"))
    assert part.content_key is None  # nothing derived from these rows is cached as the whole's
    assert part.whole_table.key == whole.content_key
    assert robot_statistics(part) == robot_statistics(whole)


def test_only_the_row_groups_holding_the_sample_are_read(tmp_path, monkeypatch):
    monkeypatch.setattr(bundle_module, "ROW_GROUP_ROWS", 41)  # one sample per row group
    whole = load_bundle(DEFAULT)
    out = bundle_module.write_bundle(whole, tmp_path / "b")
    assert pq.ParquetFile(out / "episodes.parquet").metadata.num_row_groups == 3000
    read = []
    real = pq.ParquetFile.read_row_groups
    monkeypatch.setattr(
        pq.ParquetFile,
        "read_row_groups",
        lambda self, groups, *a, **k: read.append(list(groups)) or real(self, groups, *a, **k),
    )
    part = load_bundle(out, samples=["P01_S48", "P03_S02"])
    i, j = whole.sample_ids.index("P01_S48"), whole.sample_ids.index("P03_S02")
    assert read == [sorted([i, j])]
    for sid in ("P01_S48", "P03_S02"):
        pd.testing.assert_frame_equal(
            _rows_of(part, sid).reset_index(drop=True), _rows_of(whole, sid)
        )


def test_statistics_of_a_shuffled_table_match_the_validated_bundle(tmp_path):
    """Samples interleaved (each in time order): the whole-table columns are sorted like
    Bundle.episodes, so frame-to-frame speeds are those of one sample."""
    ep = make_episodes(n_participants=3, samples_per_participant=3, n_agents=2)
    shuffled = ep.sort_values("t", kind="stable").reset_index(drop=True)
    path = write_bundle_dir(tmp_path / "b", shuffled, table="parquet")
    part = load_bundle(path, samples=["p2-s3"])
    whole = load_bundle(path)
    assert part.partial
    pd.testing.assert_frame_equal(part.episodes, _rows_of(whole, "p2-s3"))
    stats = robot_statistics(part)
    assert stats == robot_statistics(whole)
    assert all(v is not None and np.isfinite(v) for v in stats.values())


@pytest.mark.parametrize("case", ["csv", "unknown id", "bad rows"])
def test_falls_back_to_the_whole_bundle(tmp_path, case):
    ep = make_episodes()
    if case == "bad rows":
        ep.loc[ep["sample_id"] == "p1-s2", "robot_x"] = np.nan
    path = write_bundle_dir(tmp_path / "b", ep, table="csv" if case == "csv" else "parquet")
    wanted = {"csv": "p1-s2", "unknown id": "p9-s9", "bad rows": "p1-s2"}[case]
    if case == "bad rows":
        with pytest.raises(BundleError) as err:
            load_bundle(path, samples=[wanted])
        # the whole bundle's report: the row numbers are those of the file
        first = int(np.flatnonzero(ep["sample_id"].to_numpy() == "p1-s2")[0])
        assert f"row {first}" in str(err.value) or f"row {first + 2}" in str(err.value)
        assert str(err.value) == str(pytest.raises(BundleError, load_bundle, path).value)
        return
    b = load_bundle(path, samples=[wanted])
    assert not b.partial and b.sample_ids == load_bundle(path).sample_ids


def test_explain_reads_one_sample_and_answers_as_with_the_whole_bundle(capsys, monkeypatch):
    from causalnav import load_model
    from causalnav.export.report import explanation_json
    from causalnav.search.explain import explain_sample

    loads = []
    real = bundle_module.load_bundle
    monkeypatch.setattr(
        bundle_module,
        "load_bundle",
        lambda *a, **k: loads.append(k.get("samples")) or real(*a, **k),
    )
    assert main(["explain", str(MODEL), str(DEFAULT), "--sample", "P01_S48", "--json"]) == 0
    assert loads == [["P01_S48"]]
    cli = json.loads(capsys.readouterr().out)
    whole = explain_sample(load_model(MODEL), real(DEFAULT), "P01_S48")
    assert cli == json.loads(explanation_json(whole))


def test_an_unknown_sample_is_named_as_before(capsys):
    assert main(["explain", str(MODEL), str(DEFAULT), "--sample", "P01_S480"]) == 2
    err = capsys.readouterr().err
    assert "P01_S480" in err and "Traceback" not in err


# -- the robots' statistics stored in the footer (causalnav/data/statistics.py) -------------


def _stats_in_footer(path):
    return statistics.stored_statistics((path / "episodes.parquet").read_bytes())


def test_a_written_table_carries_its_robots_statistics(tmp_path, monkeypatch):
    whole = load_bundle(DEFAULT)
    out = bundle_module.write_bundle(whole, tmp_path / "b")
    stored = _stats_in_footer(out)
    assert stored == robot_statistics(whole)  # to the bit: JSON keeps every float's digits
    part = load_bundle(out, samples=["P01_S48"])
    columns = []
    real = type(part.whole_table).columns
    monkeypatch.setattr(
        type(part.whole_table),
        "columns",
        lambda self, names: columns.append(names) or real(self, names),
    )
    assert robot_statistics(part) == stored and columns == []  # no column of the table read


def test_the_shipped_bundles_footer_is_this_versions_statistics():
    """A change of table_statistics without a VERSION bump fails here: the shipped table's
    footer (written by `simulate`) no longer equals what the code computes."""
    stored = _stats_in_footer(DEFAULT)
    assert stored is not None, "regenerate assets/robot_following_sim (assets/README.md)"
    fresh = robot_statistics(load_bundle(DEFAULT))
    assert stored.keys() == fresh.keys()
    assert all(np.isclose(stored[k], fresh[k], rtol=1e-12, atol=0) for k in stored), (
        "table_statistics changed: bump causalnav.data.statistics.VERSION and regenerate "
        "assets/robot_following_sim"
    )


def _rewrite(path, edit=None, **write):
    """Rewrite episodes.parquet with pyarrow after ``edit(table) -> table``, copying the old
    footer's statistics entry over (the worst case: a tool that keeps file metadata)."""
    file = path / "episodes.parquet"
    entry = pq.read_metadata(file).metadata[statistics.FOOTER_KEY]
    table = pq.read_table(file)
    if edit is not None:
        table = edit(table)
    table = table.replace_schema_metadata({**table.schema.metadata, statistics.FOOTER_KEY: entry})
    pq.write_table(table, file, **write)
    assert pq.read_metadata(file).metadata[statistics.FOOTER_KEY] == entry


def test_statistics_of_changed_data_pages_are_computed_again(tmp_path):
    whole = load_bundle(DEFAULT)
    out = bundle_module.write_bundle(whole, tmp_path / "b")
    before = _stats_in_footer(out)

    def faster(table):  # one robot jumps 5 m in one frame: its speed percentile moves
        import pyarrow as pa

        x = table.column("robot_x").to_numpy().copy()
        x[100:20000:41] += 5.0
        i = table.schema.get_field_index("robot_x")
        return table.set_column(i, "robot_x", pa.array(x))

    _rewrite(out, faster, compression="zstd", row_group_size=50_000)
    assert _stats_in_footer(out) is None  # the footer is the old one, the pages are not
    part = load_bundle(out, samples=["P01_S48"])
    changed = robot_statistics(part)
    assert changed == robot_statistics(load_bundle(out)) and changed["speed"] > before["speed"]


def test_the_same_data_rewritten_by_another_writer_is_measured_again(tmp_path):
    out = bundle_module.write_bundle(load_bundle(DEFAULT), tmp_path / "b")
    _rewrite(out, compression="snappy")  # same rows, other pages; the old footer kept
    assert _stats_in_footer(out) is None
    assert robot_statistics(load_bundle(out, samples=["P01_S48"])) == robot_statistics(
        load_bundle(DEFAULT)
    )


@pytest.mark.parametrize(
    "entry",
    [
        b"not json",
        b"[]",
        b'{"version": 0}',
        b'{"version": 1, "sha256": "00"}',
        None,  # this version, the right hash, no values
        b"[" * 100_000,  # deeper than json's recursion
        b'{"version": 1, "pad": "' + b"x" * 10_000 + b'"}',  # far longer than ours
        "nan",  # the right hash, a speed of NaN (json reads it; our writer never writes it)
        "inf",
    ],
)
def test_a_foreign_or_damaged_footer_entry_is_ignored(entry):
    import hashlib
    import io

    import pyarrow as pa

    table = pa.Table.from_pandas(load_bundle(DEFAULT).episodes, preserve_index=False)
    raw = io.BytesIO()
    with pq.ParquetWriter(raw, table.schema) as writer:
        writer.write_table(table)
        pages = hashlib.sha256(raw.getvalue()).hexdigest()
        doc = {"version": statistics.VERSION, "sha256": pages}
        if entry in ("nan", "inf"):
            values = dict.fromkeys(
                ("clearance_pedestrians", "clearance_follower", "turn_rate", "acceleration"), 1.0
            )
            doc |= values | {"speed": float(entry)}
            entry = json.dumps(doc).encode()  # allow_nan: as a hand-made footer could
        writer.add_key_value_metadata({statistics.FOOTER_KEY: entry or json.dumps(doc).encode()})
    assert statistics.stored_statistics(raw.getvalue()) is None
