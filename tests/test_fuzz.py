"""A hypothesis-driven fuzzer of the bundle boundary.

It mutates a small valid bundle (a zip with dataset.yaml, episodes.csv and one map) — its
bytes, table cells and header, YAML keys and values, zip members (dropped, renamed,
added, moved), the map yaml and image, the table format — and asserts that every outcome
is a :class:`BundleError` or a load that says what was written, never another exception,
within a per-example time bound (hypothesis' ``deadline``). "What was written" is read
here without causalnav (zipfile, PyYAML, pandas, Pillow): the metadata's values or their
documented defaults, every row and cell of the table in the documented internal form
(docs/bundle-format.md, "After loading"), each map's numbers and image size. A damaged
bundle may be refused; it may not be accepted as something else. Each load runs in a
forked child with a memory cap and a time limit (tests/capped.py), so an input that makes
the loader blow up fails the example instead of hanging the suite.

The default suite runs a fixed (derandomized) set of ``FUZZ_EXAMPLES`` examples; set
``CAUSALNAV_FUZZ_EXAMPLES=N`` for a longer, randomized run (``docs/bundle-format.md``,
"Fuzzing", records one). An input that fails is written to
``$TMPDIR/causalnav-fuzz-failure.zip`` (the last, shrunk one); copy it into
``tests/data/fuzz_corpus/`` with a name saying what it found, and
:func:`test_regression_corpus_replays_cleanly` keeps it fixed.
"""

from __future__ import annotations

import csv
import gzip
import io
import math
import os
import posixpath
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from capped import capped
from conftest import ROOT, TINY_META, make_episodes
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from causalnav import load_bundle
from causalnav.data.format import Bundle
from causalnav.data.maps import from_occupancy, map_files
from causalnav.exceptions import BundleError

FUZZ_EXAMPLES = int(os.environ.get("CAUSALNAV_FUZZ_EXAMPLES", "0") or 0)
LONG_RUN = FUZZ_EXAMPLES > 0
CORPUS = ROOT / "tests" / "data" / "fuzz_corpus"
FAILURE = Path(tempfile.gettempdir()) / "causalnav-fuzz-failure.zip"
DEADLINE_MS = 5000  # per example; a clean refusal takes ~10-50 ms


def _base_members() -> dict[str, bytes]:
    ep = make_episodes(2, 2, n_frames=21, rate_hz=2.5, scene_id="w")
    grid = np.zeros((12, 16), bool)
    grid[3:5, 2:10] = True
    m = {
        "dataset.yaml": yaml.safe_dump(TINY_META, sort_keys=False).encode(),
        "episodes.csv": ep.to_csv(index=False).encode(),
    }
    for fname, data in map_files(from_occupancy(grid, 0.5, (-2.0, -3.0)), "map").items():
        m[f"maps/w/{fname}"] = data
    return m


BASE = _base_members()


def _zip(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            if name.split("\x00")[0]:  # zipfile cuts a name at NUL and fails on ""
                zf.writestr(name, data)
    return buf.getvalue()


# --- values --------------------------------------------------------------------------------

NASTY_CELLS = [
    "",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e309",
    "-1e308",
    "NA",
    "null",
    "None",
    "0x10",
    "1,5",
    '"',
    '""',
    "\n",
    "\r",
    "\x00",
    "é",
    "1e-320",
    "9" * 400,
    "True",
    "-0",
    " 3 ",
    "3.0000000001",
    "ſ",
    "\ufeff",
    "1_000",
    "+5",
]
cells = st.one_of(
    st.sampled_from(NASTY_CELLS),
    st.text(max_size=12),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**20), 10**20).map(str),
)
yaml_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.floats(allow_nan=True),
    st.text(max_size=12),
    st.sampled_from(["2024-01-01", "0o17", "~", ".inf", "!!binary x", "&a x", "*a", "{", "[", ":"]),
)
yaml_values = st.recursive(
    yaml_scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)
META_KEYS = list(TINY_META) + ["frame", "units", "provenance", "window", "Name", ""]
MAP_KEYS = ["image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"]
member_names = st.one_of(
    st.sampled_from(
        [
            "dataset.yaml",
            "episodes.csv",
            "episodes.parquet",
            "episodes.csv.gz",
            "maps/w/map.yaml",
            "maps/w/map.png",
            "maps/x/map.yaml",
            "maps/map.yaml",
            "../evil.yaml",
            "/abs/dataset.yaml",
            "C:/x",
            "a\\b",
            "maps/w/../../x",
            "__MACOSX/._dataset.yaml",
            ".DS_Store",
            "top/dataset.yaml",
            "maps/",
            "maps/w/",
            "maps/w/sub/map.yaml",
        ]
    ),
    st.text(min_size=1, max_size=20),
)


# --- mutations -----------------------------------------------------------------------------


def _bytes_op(draw, data: bytes) -> bytes:
    kind = draw(st.sampled_from(["flip", "insert", "delete", "truncate", "replace", "empty"]))
    if kind == "empty" or not data:
        return b"" if kind == "empty" else draw(st.binary(max_size=64))
    i = draw(st.integers(0, len(data) - 1))
    if kind == "flip":
        return data[:i] + bytes([data[i] ^ (1 << draw(st.integers(0, 7)))]) + data[i + 1 :]
    if kind == "insert":
        return data[:i] + draw(st.binary(min_size=1, max_size=16)) + data[i:]
    if kind == "delete":
        return data[:i] + data[i + draw(st.integers(1, 64)) :]
    if kind == "truncate":
        return data[:i]
    return draw(st.binary(max_size=256))


def op_member_bytes(draw, m):
    name = draw(st.sampled_from(sorted(m))) if m else None
    if name is not None:
        m[name] = _bytes_op(draw, m[name])
    return m


def _csv_rows(m):
    text = m.get("episodes.csv", b"").decode("utf-8", "replace")
    try:
        return list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error:  # an earlier mutation made it unreadable as CSV: leave it
        return []


def _put_csv(m, rows):
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerows(rows)
    m["episodes.csv"] = out.getvalue().encode("utf-8", "surrogatepass")


def op_cell(draw, m):
    rows = _csv_rows(m)
    if len(rows) < 2:
        return m
    for _ in range(draw(st.integers(1, 4))):
        r = draw(st.integers(1, len(rows) - 1))
        if rows[r]:
            c = draw(st.integers(0, len(rows[r]) - 1))
            rows[r][c] = draw(cells)
    _put_csv(m, rows)
    return m


def op_column(draw, m):
    rows = _csv_rows(m)
    if not rows or not rows[0]:
        return m
    c = draw(st.integers(0, len(rows[0]) - 1))
    kind = draw(st.sampled_from(["rename", "drop", "duplicate", "fill", "ragged"]))
    if kind == "rename":
        rows[0][c] = draw(
            st.one_of(
                st.sampled_from(
                    ["Robot_X", "agent_1_x", "agent__x", "agent_0_theta", "scene_id", "t", ""]
                ),
                st.text(max_size=10),
            )
        )
    elif kind == "drop":
        rows = [r[:c] + r[c + 1 :] for r in rows]
    elif kind == "duplicate":
        rows = [r + [r[c]] if c < len(r) else r for r in rows]
    elif kind == "fill":
        v = draw(cells)
        rows = [rows[0]] + [r[:c] + [v] + r[c + 1 :] for r in rows[1:]]
    else:
        r = draw(st.integers(0, len(rows) - 1))
        rows[r] = rows[r][: draw(st.integers(0, len(rows[r])))] + draw(st.lists(cells, max_size=3))
    _put_csv(m, rows)
    return m


def op_rows(draw, m):
    rows = _csv_rows(m)
    if len(rows) < 2:
        return m
    kind = draw(st.sampled_from(["shuffle", "drop", "dup", "head"]))
    body = rows[1:]
    if kind == "shuffle":
        body = draw(st.permutations(body))
    elif kind == "drop":
        i = draw(st.integers(0, len(body) - 1))
        body = body[:i] + body[i + draw(st.integers(1, 30)) :]
    elif kind == "dup":
        i = draw(st.integers(0, len(body) - 1))
        body = body[:i] + [body[i]] * draw(st.integers(2, 5)) + body[i + 1 :]
    else:
        body = body[: draw(st.integers(0, 3))]
    _put_csv(m, [rows[0]] + body)
    return m


def _yaml_op(draw, m, name, keys):
    try:
        doc = yaml.safe_load(m.get(name, b"").decode("utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError):
        doc = None
    if not isinstance(doc, dict):
        doc = {}
    kind = draw(st.sampled_from(["set", "delete", "replace_doc", "raw"]))
    if kind == "set":
        doc[draw(st.one_of(st.sampled_from(keys), st.text(max_size=8)))] = draw(yaml_values)
    elif kind == "delete" and doc:
        doc.pop(draw(st.sampled_from(sorted(doc, key=str))))
    elif kind == "replace_doc":
        doc = draw(yaml_values)
    if kind == "raw":
        m[name] = _bytes_op(draw, m.get(name, b""))
    else:
        m[name] = yaml.safe_dump(doc, allow_unicode=True).encode("utf-8", "surrogatepass")
    return m


def op_meta(draw, m):
    return _yaml_op(draw, m, "dataset.yaml", META_KEYS)


big_ints = st.one_of(st.integers(-10, 10), st.integers(-(10**30), 10**30))
META_VALUES = {
    "window_s": st.one_of(st.floats(), st.integers(-(10**30), 10**30)),
    "rating_scale": st.lists(big_ints, min_size=0, max_size=3),
    "high_threshold": st.one_of(big_ints, st.floats()),
    "name": st.one_of(st.text(max_size=30), yaml_scalars),
    "provenance": yaml_values,
}


def op_meta_value(draw, m):
    """A plausible key with an implausible value (e.g. rating_scale [0, 10**30])."""
    try:
        doc = yaml.safe_load(m.get("dataset.yaml", b"").decode("utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError):
        doc = None
    doc = doc if isinstance(doc, dict) else dict(TINY_META)
    key = draw(st.sampled_from(sorted(META_VALUES)))
    doc[key] = draw(META_VALUES[key])
    m["dataset.yaml"] = yaml.safe_dump(doc, allow_unicode=True).encode("utf-8", "surrogatepass")
    return m


MAP_VALUES = {
    "resolution": st.one_of(st.floats(), st.integers(-(10**30), 10**30)),
    "origin": st.lists(st.one_of(st.floats(), big_ints), max_size=4),
    "negate": st.one_of(big_ints, st.booleans(), st.text(max_size=3)),
    "occupied_thresh": st.floats(),
    "free_thresh": st.floats(),
    "mode": st.sampled_from(["trinary", "scale", "raw", "Raw", ""]),
    "image": st.sampled_from(
        [
            "map.png",
            "../map.png",
            "/etc/passwd",
            "",
            "missing.png",
            "C:\\map.png",
            "sub/../map.png",
            "map.yaml",
        ]
    ),
}


def op_map_value(draw, m):
    try:
        doc = yaml.safe_load(m.get("maps/w/map.yaml", b"").decode("utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError):
        doc = None
    if not isinstance(doc, dict):
        return m
    key = draw(st.sampled_from(sorted(MAP_VALUES)))
    doc[key] = draw(MAP_VALUES[key])
    m["maps/w/map.yaml"] = yaml.safe_dump(doc).encode()
    return m


def op_map_yaml(draw, m):
    return _yaml_op(draw, m, "maps/w/map.yaml", MAP_KEYS)


def op_map_image(draw, m):
    from PIL import Image

    kind = draw(st.sampled_from(["bytes", "mode", "size"]))
    if kind == "bytes":
        m["maps/w/map.png"] = _bytes_op(draw, m.get("maps/w/map.png", b""))
        return m
    mode = draw(
        st.sampled_from(
            ["L", "LA", "RGB", "RGBA", "P", "1", "I", "I;16", "F", "CMYK", "YCbCr", "PA"]
        )
    )
    w, h = (draw(st.integers(1, 40)), draw(st.integers(1, 40))) if kind == "size" else (16, 12)
    fmt = draw(st.sampled_from(["PNG", "PPM", "TIFF", "GIF", "BMP", "JPEG"]))
    try:
        im = Image.new(mode, (w, h))
        buf = io.BytesIO()
        im.save(buf, format=fmt)
    except (OSError, ValueError, KeyError):
        return m  # that mode cannot be saved in that format: nothing to test
    m["maps/w/map.png"] = buf.getvalue()
    return m


def op_members(draw, m):
    kind = draw(st.sampled_from(["drop", "rename", "add", "prefix", "copy"]))
    names = sorted(m)
    if kind == "drop" and names:
        m.pop(draw(st.sampled_from(names)))
    elif kind == "rename" and names:
        old = draw(st.sampled_from(names))
        m[draw(member_names)] = m.pop(old)
    elif kind == "add":
        m[draw(member_names)] = draw(
            st.one_of(st.binary(max_size=64), st.sampled_from(list(BASE.values())))
        )
    elif kind == "prefix":
        top = draw(st.sampled_from(["b/", "b/c/", "__MACOSX/", "./", ""]))
        m = {top + k: v for k, v in m.items()}
    elif kind == "copy" and names:
        m[draw(member_names)] = m[draw(st.sampled_from(names))]
    return m


def op_table_format(draw, m):
    import pandas as pd

    if "episodes.csv" not in m:
        return m
    fmt = draw(st.sampled_from(["csv.gz", "parquet", "parquet-typed"]))
    data = m.pop("episodes.csv")
    if fmt == "csv.gz":
        m["episodes.csv.gz"] = gzip.compress(data, mtime=0)
        return m
    try:
        df = pd.read_csv(io.BytesIO(data), dtype=str if fmt == "parquet" else None)
        buf = io.BytesIO()
        df.to_parquet(buf, index=False)
        m["episodes.parquet"] = buf.getvalue()
    except Exception:  # the mutated CSV is not even readable by pandas: keep it as is
        m["episodes.csv"] = data
    return m


OPS = [
    op_member_bytes,
    op_cell,
    op_column,
    op_rows,
    op_meta,
    op_meta_value,
    op_map_yaml,
    op_map_value,
    op_map_image,
    op_members,
    op_table_format,
]


@st.composite
def mutated_bundles(draw) -> bytes:
    m = dict(BASE)
    for _ in range(draw(st.integers(1, 3))):
        m = draw(st.sampled_from(OPS))(draw, m)
    data = _zip(m)
    if draw(st.integers(0, 9)) == 0:  # now and then, damage the archive itself
        data = _bytes_op(draw, data)
    return data


# --- the oracle: what a loaded bundle must say, read without causalnav ----------------------

META_DEFAULTS = {
    "description": "",
    "window_s": 8.0,
    "rating_scale": (1, 5),
    "high_threshold": 4,
    "frame": "world",
    "units": "metres/radians",
}
TEXT = ("participant_id", "sample_id", "scene_id")
# "an empty cell, NA, NaN, null or None means missing" (docs/bundle-format.md), and the
# spellings of them the reader also takes
MISSING = {
    "",
    "NA",
    "N/A",
    "n/a",
    "NaN",
    "nan",
    "-nan",
    "-NaN",
    "NULL",
    "null",
    "None",
    "none",
    "#N/A",
    "<NA>",
}


def _load(data: bytes):
    """In the capped child: None when refused, else the loaded bundle's metadata, table and
    maps as plain data (a Bundle does not pickle); its summary must work."""
    try:
        bundle = load_bundle(data, name="fuzz.zip")
    except BundleError:
        return None
    str(bundle.summary())
    meta = {k: getattr(bundle.meta, k) for k in ("name", *META_DEFAULTS)}
    maps = {
        s: {
            "shape": m.image.shape[:2],
            "resolution": m.resolution,
            "origin": tuple(m.origin),
            "negate": m.negate,
            "mode": m.mode,
            "occupied_thresh": m.occupied_thresh,
            "free_thresh": m.free_thresh,
        }
        for s, m in bundle.maps.items()
    }
    return {"meta": meta, "episodes": bundle.episodes, "maps": maps}


def _written(data: bytes) -> dict:
    """The zip's files by the bundle's rules: names normalised, folders and macOS' extras
    left out, one top folder holding everything stripped; None where zipfile cannot read a
    member (fine unless the loader needed it)."""
    archive = zipfile.ZipFile(io.BytesIO(data))
    files = {}
    for info in archive.infolist():
        name = posixpath.normpath(info.filename.replace("\\", "/"))
        if (
            info.is_dir()
            or name in (".", "")
            or name.split("/")[0] == "__MACOSX"
            or name.rsplit("/", 1)[-1] == ".DS_Store"
        ):
            continue
        try:
            files[name] = archive.read(info)
        except Exception:
            files[name] = None
    heads = {n.partition("/")[0] for n in files}
    if "dataset.yaml" not in files and len(heads) == 1 and all("/" in n for n in files):
        files = {n.partition("/")[2]: b for n, b in files.items()}
    return files


def _number(v) -> float:
    """A table cell as the documented number: NaN when missing, else its value."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return math.nan
    if isinstance(v, str):
        if v.strip() in MISSING:
            return math.nan
        try:
            return float(v)
        except ValueError:
            raise AssertionError(f"loaded, though the cell {v!r} is not a number") from None
    return float(v)


def _text(v) -> str:
    """An id cell as the documented text ("3", not "3.0", from a typed column)."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return str(v)


def _raw_table(files: dict) -> pd.DataFrame:
    [name] = [f for f in ("episodes.parquet", "episodes.csv", "episodes.csv.gz") if f in files]
    raw = files[name]
    assert raw is not None, f"loaded, though zipfile cannot read {name}"
    if name.endswith(".parquet"):
        return pd.read_parquet(io.BytesIO(raw))
    if name.endswith(".gz"):
        raw = gzip.decompress(raw)
    return pd.read_csv(io.StringIO(raw.decode("utf-8-sig")), dtype=str, keep_default_na=False)


def _assert_table(raw: pd.DataFrame, got: pd.DataFrame) -> None:
    assert len(got) == len(raw), (len(got), len(raw))
    cols = [str(c) for c in raw.columns]
    added = set(got.columns) - set(cols)
    assert set(cols) <= set(got.columns) and added <= {"competence", "intention"}, (
        cols,
        list(got.columns),
    )
    for c in added:  # a rating column the file does not have: present, unrated
        assert got[c].isna().all(), c
    raw = raw.set_axis(cols, axis=1)
    sid = raw["sample_id"].map(_text)
    # rows by sample in order of first appearance, then t (in file order within a sample)
    first = {s: i for i, s in reversed(list(enumerate(sid)))}
    order = sorted(range(len(raw)), key=lambda i: (first[sid.iloc[i]], _number(raw["t"].iloc[i])))
    raw = raw.iloc[order].reset_index(drop=True)
    for c in cols:
        if c in TEXT:
            want = raw[c].map(_text)
            if c == "scene_id":
                want = want.where(want.str.strip() != "", "")
            assert got[c].tolist() == want.tolist(), c
        elif c in ("t", "competence", "intention", "surprise") or c.startswith(
            ("robot_", "goal_", "human_", "agent_")
        ):
            want = np.array([_number(v) for v in raw[c]], dtype=float)
            have = got[c].to_numpy(dtype=float)
            same = (have == want) | (np.isnan(have) & np.isnan(want))
            assert same.all(), (c, have[~same][:3], raw[c][~same].tolist()[:3])


def _assert_meta(files: dict, meta: dict) -> None:
    doc = yaml.safe_load(files["dataset.yaml"].decode("utf-8-sig"))
    assert meta["name"] == doc["name"], (meta["name"], doc["name"])
    for key, default in META_DEFAULTS.items():
        want = doc.get(key)
        # absent, or left empty (``description:``, YAML's null): the default
        want = default if want is None else tuple(want) if isinstance(default, tuple) else want
        assert meta[key] == want, (key, meta[key], want)


def _assert_maps(files: dict, maps: dict) -> None:
    from PIL import Image

    for scene, m in maps.items():
        doc = yaml.safe_load(files[f"maps/{scene}/map.yaml"].decode("utf-8-sig"))
        assert m["resolution"] == doc["resolution"], (scene, m, doc)
        assert m["origin"] == tuple(doc["origin"]), (scene, m, doc)
        for key, default in (
            ("negate", 0),
            ("mode", "trinary"),
            ("occupied_thresh", 0.65),
            ("free_thresh", 0.196),
        ):
            assert m[key] == doc.get(key, default), (scene, key, m, doc)
        image = posixpath.normpath(posixpath.join("maps", scene, doc["image"]))
        w, h = Image.open(io.BytesIO(files[image])).size
        assert m["shape"] == (h, w), (scene, m["shape"], (h, w))


def _assert_faithful(data: bytes, loaded: dict) -> None:
    """What loaded is what the zip says (see the module docstring)."""
    files = _written(data)
    _assert_meta(files, loaded["meta"])
    _assert_table(_raw_table(files), loaded["episodes"])
    _assert_maps(files, loaded["maps"])


def _check(data: bytes) -> None:
    """The property: a BundleError, or a load whose summary works and which says what the
    zip says; nothing else, in the child's memory and time."""
    try:
        loaded = capped(_load, data, seconds=30.0)
        if loaded is not None:
            _assert_faithful(data, loaded)
    except Exception:
        FAILURE.write_bytes(data)
        raise


def _edited(edit) -> bytes:
    """The base bundle with its table's rows (header first, lists of cells) edited."""
    m = dict(BASE)
    rows = _csv_rows(m)
    header, body = rows[0], rows[1:]
    edit(header, body)
    _put_csv(m, [header] + body)
    return _zip(m)


def _set(column: str, value: str, rows=(5,)):
    def edit(header, body):
        for r in rows:
            body[r][header.index(column)] = value

    return edit


def _interleave(header, body):
    """p2-s1's first three frames before p1-s2's: samples go in order of first appearance."""
    body[21:45] = body[42:45] + body[21:42]


def _meta_set(**changes) -> bytes:
    m = dict(BASE)
    m["dataset.yaml"] = yaml.safe_dump({**TINY_META, **changes}, sort_keys=False).encode()
    return _zip(m)


# Damage the fuzzer need not draw to be checked every run: each must be refused or read
# as written (a reader that took "abc" for a missing heading, stripped the space off an id
# or kept rows in file order would accept them as something else).
EXAMPLES = [
    _edited(_set("agent_0_theta", "abc")),  # not a number: refused
    _edited(_set("robot_x", " 0.5 ")),  # a number with spaces: 0.5
    _edited(_set("participant_id", " p1", rows=range(21, 42))),  # an id is verbatim
    _edited(_set("agent_0_theta", "NA", rows=range(21, 42))),  # missing headings
    _edited(_set("competence", "4.0", rows=range(0, 21))),  # a whole rating
    _edited(_set("scene_id", "", rows=range(63, 84))),  # a sample with no map
    _edited(_interleave),  # rows of two samples interleaved
    _meta_set(window_s=-3.0),  # refused, not read as the default 8 s
    _meta_set(rating_scale=[5, 1]),  # refused, not read as [1, 5]
]


@settings(
    max_examples=FUZZ_EXAMPLES or 60,
    deadline=DEADLINE_MS,
    database=None,
    derandomize=not LONG_RUN,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(mutated_bundles())
@example(EXAMPLES[0])
@example(EXAMPLES[1])
@example(EXAMPLES[2])
@example(EXAMPLES[3])
@example(EXAMPLES[4])
@example(EXAMPLES[5])
@example(EXAMPLES[6])
@example(EXAMPLES[7])
@example(EXAMPLES[8])
def test_mutated_bundles_load_or_raise_bundle_error(data):
    _check(data)


def test_the_unmutated_bundle_loads():
    b = load_bundle(_zip(BASE))
    assert isinstance(b, Bundle) and set(b.maps) == {"w"} and len(b.sample_ids) == 4


def test_regression_corpus_replays_cleanly():
    files = sorted(CORPUS.glob("*.zip"))
    assert files, f"no corpus in {CORPUS}"
    for path in files:
        _check(path.read_bytes())
