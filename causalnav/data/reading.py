"""Reading a bundle's content: dataset.yaml, the maps, the episode table."""

from __future__ import annotations

import csv
import difflib
import io
import math
import posixpath
import re
import zlib
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from ..exceptions import BundleError, ConfigError, Problem
from .files import _Files, _gunzip_bounded, _read_file, _TooBig
from .format import (
    _META_KEYS,
    _NA_TOKENS,
    _TEXT_COLUMNS,
    _UNITS,
    CLEARANCE_KEYS,
    LIMIT_KEYS,
    META_FILE,
    TABLE_FILES,
    BundleMeta,
)
from .limits import limit_problem, load_yaml, over
from .maps import OccupancyMap, read_map_from_bytes, yaml_error_text


def _to_yaml_data(value: Any, where: str = "provenance") -> Any:
    """Plain-Python copy of YAML-able data (numpy scalars/arrays and tuples converted)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return [_to_yaml_data(v, where) for v in value.tolist()]
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, (str, int, float, bool)):
                raise TypeError(f"{where} has a key of type {type(k).__name__}")
            out[k] = _to_yaml_data(v, f"{where}.{k}")
        return out
    if isinstance(value, (list, tuple)):
        return [_to_yaml_data(v, where) for v in value]
    raise TypeError(f"{where} holds a {type(value).__name__}")


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(
        v, (bool, np.bool_)
    )


def _did_you_mean(key: Any, known) -> str:
    """`` Did you mean 'x'?`` for the known key closest to ``key``, or ``""``."""
    close = difflib.get_close_matches(str(key), list(known), n=1)
    return f" Did you mean '{close[0]}'?" if close else ""


def _parse_meta(doc: Any, file: str, problems: list[Problem]) -> BundleMeta:
    """Validate dataset.yaml content; every problem is appended, defaults stand in for bad
    values so the table can still be checked."""

    def bad(msg: str) -> None:
        problems.append(Problem(msg, file=file))

    if not isinstance(doc, Mapping):
        bad(
            f"expected a YAML mapping with at least 'name'; got {type(doc).__name__}. "
            f"Example:\n      name: my-study\n      window_s: 8.0\n      rating_scale: [1, 5]"
        )
        return BundleMeta(name="unnamed")
    for key in doc:
        if key not in _META_KEYS:
            bad(
                f"unknown key '{key}'; known keys are {', '.join(_META_KEYS)}. Put free-form "
                f"metadata under 'provenance'.{_did_you_mean(key, _META_KEYS)}"
            )
    kw: dict[str, Any] = {}

    name = doc.get("name")
    if name is None:
        bad("missing key 'name' (a short name for the dataset, e.g. 'name: my-study').")
    elif not isinstance(name, str) or not name.strip():
        bad(
            f"'name' must be non-empty text; got {name!r} (quote it in YAML if it looks "
            f"like a number)."
        )
    kw["name"] = name if isinstance(name, str) and name.strip() else "unnamed"

    desc = doc.get("description", "")
    if desc is None:
        desc = ""
    if not isinstance(desc, str):
        bad(f"'description' must be text; got {desc!r}.")
        desc = ""
    kw["description"] = desc

    window = doc.get("window_s", 8.0)
    if not (_is_number(window) and math.isfinite(window) and window > 0):
        bad(f"'window_s' must be a positive number of seconds; got {window!r}.")
        window = 8.0
    kw["window_s"] = float(window)

    scale = doc.get("rating_scale", (1, 5))
    if not (
        isinstance(scale, (list, tuple))
        and len(scale) == 2
        and all(_is_int(v) for v in scale)
        and scale[0] < scale[1]
    ):
        bad(
            f"'rating_scale' must be [lowest, highest] integers with lowest < highest, e.g. "
            f"[1, 5]; got {scale!r}."
        )
        scale = (1, 5)
    scale = (int(scale[0]), int(scale[1]))
    kw["rating_scale"] = scale

    thr = doc.get("high_threshold", 4)
    if not _is_int(thr):
        bad(f"'high_threshold' must be an integer rating; got {thr!r}.")
        thr = 4
    elif not scale[0] < thr <= scale[1]:
        bad(
            f"'high_threshold' {thr} must lie inside rating_scale [{scale[0]}, {scale[1]}] "
            f"and above its lowest value (ratings >= high_threshold count as high)."
        )
    kw["high_threshold"] = int(thr)

    kw["ratings"] = _parse_ratings(doc.get("ratings"), scale, int(thr), bad)

    frame = doc.get("frame", "world")
    if frame != "world":
        bad(
            f"'frame' must be 'world' (poses in one fixed world frame); got {frame!r}. "
            f"Transform robot-centred data to world coordinates first."
        )
        frame = "world"
    kw["frame"] = frame

    units = doc.get("units", "metres/radians")
    if units not in _UNITS:
        bad(
            f"'units' must be 'metres/radians'; got {units!r}. Convert positions to metres "
            f"and angles to radians first."
        )
        units = "metres/radians"
    kw["units"] = units

    _parse_robot(doc, kw, bad)

    prov = doc.get("provenance", {})
    if prov is None:
        prov = {}
    if not isinstance(prov, Mapping):
        bad(f"'provenance' must be a mapping (key: value); got {type(prov).__name__}.")
        prov = {}
    try:
        prov = _to_yaml_data(prov)
    except TypeError as exc:
        bad(
            f"'provenance' must hold only YAML data (text, numbers, booleans, lists, "
            f"mappings): {exc}."
        )
        prov = {}
    kw["provenance"] = prov
    return BundleMeta(**kw)


def _parse_ratings(raw: Any, scale: tuple[int, int], threshold: int, bad) -> tuple:
    """The optional ``ratings:`` list: per entry a name, a scale (default ``rating_scale``),
    a high threshold (default ``high_threshold``) and a label; each bad entry is named."""
    from .format import RATING_KEYS, REQUIRED_COLUMNS, Rating

    if raw is None or raw == ():  # absent (a BundleMeta without ratings has ())
        return ()
    example = (
        "ratings:\n      - {name: competence, scale: [1, 5], high_threshold: 4, "
        "label: perceived competence}"
    )
    if not isinstance(raw, (list, tuple)) or not raw:
        bad(
            f"'ratings' must be a non-empty list of entries with name, scale, high_threshold "
            f"and label; got {raw!r}. Example:\n      {example}"
        )
        return ()
    out: list[Rating] = []
    for i, entry in enumerate(raw):
        if isinstance(entry, Rating):
            entry = {
                "name": entry.name,
                "scale": list(entry.scale),
                "high_threshold": entry.high_threshold,
                "label": entry.label,
            }
        if not isinstance(entry, Mapping):
            bad(
                f"'ratings' entry {i + 1} must be a mapping (name, scale, high_threshold, "
                f"label); got {entry!r}."
            )
            continue
        name = entry.get("name")
        if not (isinstance(name, str) and re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", name)):
            bad(
                f"'ratings' entry {i + 1} needs a 'name': the episodes column of the rating, "
                f"letters, digits and '_' (e.g. surprise); got {name!r}."
            )
            continue
        where = f"rating '{name}'"
        ok = True
        for key in entry:
            if key not in RATING_KEYS:
                bad(
                    f"{where}: unknown key '{key}'; known keys are "
                    f"{', '.join(RATING_KEYS)}.{_did_you_mean(key, RATING_KEYS)}"
                )
                ok = False
        if name in REQUIRED_COLUMNS or name in _NOT_RATINGS or name in {r.name for r in out}:
            bad(
                f"{where}: the name is "
                + (
                    "declared twice"
                    if name in {r.name for r in out}
                    else "taken by a pose column or a CBN variable"
                )
                + "; give each rating its own column name."
            )
            continue
        sc = entry.get("scale", list(scale))
        if not (
            isinstance(sc, (list, tuple))
            and len(sc) == 2
            and all(_is_int(v) for v in sc)
            and sc[0] < sc[1]
        ):
            bad(
                f"{where}: 'scale' must be [lowest, highest] integers with lowest < highest, "
                f"e.g. [1, 5]; got {sc!r}."
            )
            continue
        sc = (int(sc[0]), int(sc[1]))
        thr = entry.get("high_threshold", threshold if sc[0] < threshold <= sc[1] else None)
        if not _is_int(thr) or not sc[0] < thr <= sc[1]:
            bad(
                f"{where}: 'high_threshold' must be an integer inside its scale "
                f"[{sc[0]}, {sc[1]}] and above the lowest value (ratings >= it count as "
                f"high); "
                + (
                    f"got {thr!r}."
                    if "high_threshold" in entry
                    else f"none given, and the bundle's high_threshold {threshold} is outside it."
                )
            )
            continue
        label = entry.get("label", name)
        if not isinstance(label, str):
            bad(f"{where}: 'label' must be text; got {label!r}.")
            continue
        if ok:
            out.append(Rating(name, sc, int(thr), label.strip() or name))
    return tuple(out)


#: Names a rating cannot take: the CBN variables that are not ratings, and the other
#: columns the format gives a meaning.
_NOT_RATINGS = (
    "robot_rotation_change",
    "total_robot_rotation",
    "initial_robot_rotation",
    "robot_pos_change",
    "human_pos_change",
    "scene_id",
)


def _positive(v: Any) -> bool:
    return _is_number(v) and math.isfinite(v) and v > 0


def _parse_robot(doc: Mapping, kw: dict, bad) -> None:
    """The optional ``robot_radius``, ``clearance`` and ``limits`` keys (the counterfactual
    feasibility checks); each bad value is named."""
    radius = doc.get("robot_radius")
    if radius is not None:
        if _positive(radius):
            kw["robot_radius"] = float(radius)
        else:
            bad(
                f"'robot_radius' must be a positive number of metres (the robot's footprint "
                f"radius); got {radius!r}."
            )
    clearance = doc.get("clearance")
    if clearance is not None:
        if _positive(clearance):
            clearance = {k: clearance for k in CLEARANCE_KEYS}
        kw["clearance"] = _positive_mapping(clearance, "clearance", CLEARANCE_KEYS, "metres", bad)
    limits = doc.get("limits")
    if limits is not None:
        kw["limits"] = _positive_mapping(
            limits, "limits", LIMIT_KEYS, "m/s, rad/s and m/s² respectively", bad
        )


def _positive_mapping(
    raw: Any, name: str, keys: tuple[str, ...], units: str, bad
) -> dict[str, float]:
    example = ", ".join(f"{k}: 0.5" for k in keys)
    if not isinstance(raw, Mapping):
        bad(
            f"'{name}' must be a mapping of {', '.join(keys)} to positive numbers ({units}), "
            f"e.g. {{{example}}}; got {raw!r}."
        )
        return {}
    out = {}
    for k, v in raw.items():
        if k not in keys:
            bad(
                f"unknown key '{name}.{k}'; known keys are {', '.join(keys)}."
                f"{_did_you_mean(k, keys)}"
            )
        elif not _positive(v):
            bad(f"'{name}.{k}' must be a positive number ({units}); got {v!r}.")
        else:
            out[str(k)] = float(v)
    return out


def _read_meta(files: _Files, problems: list[Problem]) -> BundleMeta:
    import yaml

    data = _read_file(files, META_FILE, problems)
    if data is None:
        if not any(p.file == META_FILE for p in problems):
            problems.append(
                Problem(
                    "missing dataset.yaml at the top of the bundle; it needs "
                    "at least 'name: <dataset name>'.",
                    file=META_FILE,
                )
            )
        return BundleMeta(name="unnamed")
    try:
        doc = load_yaml(data.decode("utf-8-sig"), META_FILE)
    except BundleError as err:  # a resource limit
        problems.extend(err.problems)
        return BundleMeta(name="unnamed")
    except UnicodeDecodeError:
        problems.append(
            Problem("not UTF-8 text; dataset.yaml must be a YAML text file.", file=META_FILE)
        )
        return BundleMeta(name="unnamed")
    except yaml.YAMLError as exc:
        problems.append(Problem(f"not valid YAML: {yaml_error_text(exc)}", file=META_FILE))
        return BundleMeta(name="unnamed")
    return _parse_meta(doc, META_FILE, problems)


# =========================================================================================
# maps/
# =========================================================================================


def _valid_scene_name(k: Any) -> bool:
    return isinstance(k, str) and k not in ("", ".", "..") and "/" not in k and "\\" not in k


def _read_maps(files: _Files, problems: list[Problem]) -> tuple[dict[str, OccupancyMap], set[str]]:
    """(maps that loaded, scene folders whose map did not); problems appended."""
    maps: dict[str, OccupancyMap] = {}
    broken: set[str] = set()
    scenes, loose = files.listdir("maps")
    if over("maps", len(scenes)):
        problems.append(
            limit_problem("maps", len(scenes), "the number of scene folders", file="maps")
        )
        return maps, set(scenes)
    pixels = 0
    for f in loose:
        if f.endswith((".yaml", ".yml")):
            problems.append(
                Problem(
                    f"map files belong in maps/<scene_id>/map.yaml (one folder "
                    f"per scene_id); found maps/{f}.",
                    file=f"maps/{f}",
                )
            )
    for scene in scenes:
        yaml_rel = f"maps/{scene}/map.yaml"
        data = _read_file(files, yaml_rel, problems)
        if data is None:
            if not any(p.file == yaml_rel for p in problems):
                problems.append(
                    Problem(
                        f"maps/{scene}/ has no map.yaml; each scene folder "
                        f"needs a ROS map.yaml and its image.",
                        file=yaml_rel,
                    )
                )
            broken.add(scene)
            continue

        def lookup(image_name: str, scene: str = scene) -> bytes | None:
            n = image_name.replace("\\", "/")
            if n.startswith("/") or re.match(r"^[A-Za-z]:", n):
                raise OSError(
                    f"'{image_name}' is an absolute path; in a bundle the image "
                    f"must be given relative to map.yaml"
                )
            rel = posixpath.normpath(posixpath.join("maps", scene, n))
            if rel == ".." or rel.startswith("../"):
                raise OSError(
                    f"'{image_name}' points outside the bundle; keep the image next to map.yaml"
                )
            return files.read(rel)

        try:
            maps[scene] = read_map_from_bytes(data, lookup, name=yaml_rel)
        except BundleError as err:
            problems.extend(err.problems)
            broken.add(scene)
            continue
        pixels += int(np.prod(maps[scene].image.shape[:2]))
        if over("total_map_pixels", pixels):
            problems.append(
                limit_problem(
                    "total_map_pixels", pixels, "the pixels of the maps read so far", file=yaml_rel
                )
            )
            broken.update(s for s in scenes if s not in maps)
            break
    return maps, broken


# =========================================================================================
# The episodes table
# =========================================================================================


def _read_csv(data: bytes, fname: str, problems: list[Problem]) -> pd.DataFrame | None:
    def fail(msg: str) -> None:
        problems.append(Problem(msg, file=fname))

    if b"\x00" in data[:65536]:
        fail(
            "is not a text CSV file (it contains binary data); expected comma-separated "
            "text with a header row."
        )
        return None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        fail(f"is not UTF-8 text ({exc.reason} at byte {exc.start}); save the CSV as UTF-8.")
        return None
    try:
        fields = next(
            iter(
                pd.read_csv(
                    io.StringIO(text), header=None, nrows=1, dtype=str, keep_default_na=False
                ).itertuples(index=False)
            ),
            (),
        )
        header = [str(h) for h in fields]
        dups = sorted({h for h in header if header.count(h) > 1})
        for d in dups:
            problems.append(
                Problem(
                    f"column '{d}' appears more than once in the header; "
                    f"every column name must be unique.",
                    file=fname,
                    column=d,
                )
            )
        if dups:
            return None
        text_cols = [c for c in header if c in _TEXT_COLUMNS]
        df = pd.read_csv(
            io.StringIO(text),
            dtype={c: str for c in text_cols},
            keep_default_na=False,
            na_values={c: list(_NA_TOKENS) for c in header if c not in _TEXT_COLUMNS},
        )
    except pd.errors.EmptyDataError:
        fail("is empty; expected a header row and one row per frame.")
        return None
    except (pd.errors.ParserError, ValueError, csv.Error) as exc:
        fail(f"cannot be parsed as CSV: {' '.join(str(exc).split())}")
        return None
    if len(df.columns) == 1 and ";" in str(df.columns[0]):
        fail(
            "looks semicolon-separated; causalnav reads comma-separated CSV "
            "(in pandas: df.to_csv(path, index=False))."
        )
        return None
    return df


def _csv_shape_problem(data: bytes, fname: str) -> Problem | None:
    """Rows, columns and cells of a CSV from its line and header-field counts (upper
    bounds: quoted newlines and commas count too), before pandas parses anything."""
    lines = data.count(b"\n") + (0 if data.endswith(b"\n") else 1)
    rows = max(lines - 1, 0)
    end = data.find(b"\n")
    cols = (data if end < 0 else data[:end]).count(b",") + 1
    if over("rows", rows):
        return limit_problem("rows", rows, "the number of data lines", file=fname)
    if over("columns", cols):
        return limit_problem("columns", cols, "the number of header fields", file=fname)
    if over("cells", rows * cols):
        return limit_problem(
            "cells", rows * cols, f"the table ({rows:,} lines x {cols:,} fields)", file=fname
        )
    return None


def _parquet_file(data: bytes, fname: str, problems: list[Problem]):
    """The ``pyarrow.parquet.ParquetFile`` of ``data`` once its footer passed the checks
    (metadata size, row groups, rows, columns, cells, the uncompressed size its row groups
    declare), or None with the problem appended. Raises what pyarrow raises on a file it
    cannot read."""
    import pyarrow.parquet as pq

    if len(data) >= 12 and data[-4:] == b"PAR1":
        footer = int.from_bytes(data[-8:-4], "little")
        if over("parquet_metadata_bytes", footer):
            problems.append(
                limit_problem("parquet_metadata_bytes", footer, "the Parquet footer", file=fname)
            )
            return None
    pf = pq.ParquetFile(io.BytesIO(data))
    md = pf.metadata
    shape = [
        ("parquet_row_groups", md.num_row_groups, "the number of row groups"),
        ("rows", md.num_rows, "the number of rows"),
        ("columns", md.num_columns, "the number of columns"),
        ("cells", md.num_rows * md.num_columns, "rows x columns"),
    ]
    for key, got, subject in shape:
        if over(key, got):
            problems.append(limit_problem(key, got, subject, file=fname))
            return None
    declared = sum(md.row_group(i).total_byte_size for i in range(md.num_row_groups))
    if over("file_bytes", declared):
        problems.append(
            limit_problem("file_bytes", declared, "the uncompressed size of the table", file=fname)
        )
        return None
    return pf


_PARQUET_HINT = "write it with pandas: df.to_parquet(path, index=False)."


def _read_parquet(data: bytes, fname: str, problems: list[Problem]) -> pd.DataFrame | None:
    """Read a Parquet table after checking its footer (:func:`_parquet_file`) and the size
    of its text once decoded."""
    import pyarrow as pa

    try:
        pf = _parquet_file(data, fname, problems)
        if pf is None:
            return None
        # Dictionary encoding lets a few bytes stand for a long text repeated on every row,
        # beyond what the sizes above declare: count the text once decoded, still encoded.
        text_cols = [
            f.name
            for f in pf.schema_arrow
            if pa.types.is_string(f.type)
            or pa.types.is_large_string(f.type)
            or pa.types.is_binary(f.type)
            or pa.types.is_large_binary(f.type)
        ]
        if text_cols:
            expanded = _dictionary_text_bytes(data, text_cols)
            if over("file_bytes", expanded):
                problems.append(
                    limit_problem(
                        "file_bytes", expanded, "the text of the table once decoded", file=fname
                    )
                )
                return None
        return pf.read().to_pandas()
    except ConfigError:  # a limit set to nonsense: say so, not "unreadable Parquet"
        raise
    except (pa.ArrowException, OSError, ValueError, TypeError, IndexError) as exc:
        problems.append(
            Problem(f"is not a readable Parquet file ({exc}); {_PARQUET_HINT}", file=fname)
        )
        return None


def _parquet_rows_of(data: bytes, fname: str, samples) -> pd.DataFrame | None:
    """The rows of ``samples`` (sample ids) of a Parquet table, reading the ``sample_id``
    column and then only the row groups that hold those rows; None when the file fails a
    footer check, cannot be read this way, or holds none of them (the caller then reads the
    whole table, which reports why)."""
    import pyarrow as pa

    wanted = [str(s) for s in samples]
    try:
        pf = _parquet_file(data, fname, [])
        if pf is None or "sample_id" not in pf.schema_arrow.names:
            return None
        ids = pf.read(columns=["sample_id"]).column(0)
        if not (pa.types.is_string(ids.type) or pa.types.is_large_string(ids.type)):
            return None
        rows = np.flatnonzero(_is_in(ids, wanted))
        if len(rows) == 0:
            return None
        md = pf.metadata
        sizes = np.array([md.row_group(i).num_rows for i in range(md.num_row_groups)])
        starts = np.concatenate([[0], np.cumsum(sizes)])
        group_of = np.searchsorted(starts, rows, side="right") - 1
        groups = np.unique(group_of)
        # where each read group starts in the concatenation of the groups read
        read_start = dict(zip(groups.tolist(), np.concatenate([[0], np.cumsum(sizes[groups])])))
        local = rows - starts[group_of] + np.array([read_start[g] for g in group_of.tolist()])
        table = pf.read_row_groups(groups.tolist())
        return table.take(pa.array(local, type=pa.int64())).to_pandas()
    except ConfigError:
        raise
    except (pa.ArrowException, OSError, ValueError, TypeError, IndexError):
        return None


def _parquet_columns(data: bytes, names: list[str]) -> dict[str, np.ndarray]:
    """Columns ``names`` of every row of a Parquet table (read with :func:`_parquet_rows_of`
    before, so readable), unvalidated: ``sample_id`` as integer codes in order of first
    appearance, every other column as float64 (NaN where empty or not a number); rows
    sorted like ``Bundle.episodes``: by sample in order of first appearance, then ``t``
    (stable). Names the table does not have are left out."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    # ids as read, dictionary-encoded: no text is made per row
    pf = pq.ParquetFile(io.BytesIO(data), read_dictionary=["sample_id"])
    present = [c for c in dict.fromkeys(["sample_id", "t", *names]) if c in pf.schema_arrow.names]
    n = pf.metadata.num_rows
    out = {c: np.empty(n, dtype=np.int64 if c == "sample_id" else np.float64) for c in present}
    first_seen: dict[str, int] = {}  # sample id -> its code, in order of first appearance
    pos = 0
    # batch by batch into arrays made once: a fresh process pays for every page of memory
    # it touches, and a whole-table read would touch each column three times
    for batch in pf.iter_batches(batch_size=65_536, columns=present):
        m = batch.num_rows
        for c in present:
            col = batch.column(c)
            if c == "sample_id":
                if not pa.types.is_dictionary(col.type):
                    col = pc.dictionary_encode(col)
                indices = pc.fill_null(col.indices, -1).to_numpy(zero_copy_only=False)
                # the batch's ids in order of first appearance get the next codes
                order = pd.unique(indices)
                words = col.dictionary.to_pylist()
                local = np.empty(len(words) + 1, dtype=np.int64)  # [-1]: an empty id
                for i in order:
                    local[i] = first_seen.setdefault(
                        "" if i < 0 else str(words[i]), len(first_seen)
                    )
                out[c][pos : pos + m] = local[indices]
            elif pa.types.is_integer(col.type) or pa.types.is_floating(col.type):
                out[c][pos : pos + m] = col.cast(pa.float64()).to_numpy(zero_copy_only=False)
            else:
                out[c][pos : pos + m] = pd.to_numeric(col.to_pandas(), errors="coerce")
        pos += m
    codes, t = out["sample_id"], out["t"]
    dc = np.diff(codes)
    if not (np.all(dc >= 0) and np.all((np.diff(t) >= 0) | (dc != 0))):
        order = np.lexsort((t, codes))
        out = {c: v[order] for c, v in out.items()}
    return {c: out[c] for c in dict.fromkeys(names) if c in out}


def _is_in(ids, wanted: list[str]) -> np.ndarray:
    """A boolean mask: which of ``ids`` (an Arrow string array) are in ``wanted``."""
    import pyarrow as pa
    import pyarrow.compute as pc

    mask = pc.is_in(ids, value_set=pa.array(wanted, type=ids.type))
    return mask.to_numpy(zero_copy_only=False).astype(bool)


def _dictionary_text_bytes(data: bytes, columns: list[str]) -> int:
    """Bytes the text ``columns`` of a Parquet file take once decoded, computed from the
    dictionary-encoded columns (so nothing is expanded)."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    table = pq.ParquetFile(io.BytesIO(data), read_dictionary=columns).read(columns=columns)
    total = 0
    for name in columns:
        for chunk in table.column(name).chunks:
            lengths = pc.binary_length(chunk.dictionary)
            total += int(pc.sum(pc.take(lengths, chunk.indices)).as_py() or 0)
    return total


def _read_table(files: _Files, problems: list[Problem]) -> tuple[pd.DataFrame | None, str]:
    data, fname = _find_table(files, problems)
    if data is None:
        return None, fname
    return _parse_table(data, fname, problems), fname


def _find_table(files: _Files, problems: list[Problem]) -> tuple[bytes | None, str]:
    """The bytes and name of the bundle's one episodes table (None after a problem)."""
    _, top_files = files.listdir("")
    present = [f for f in TABLE_FILES if f in top_files]
    if not present:
        others = [f for f in top_files if f.startswith("episodes")]
        hint = f" Found {', '.join(others)}, which is not a supported format." if others else ""
        problems.append(
            Problem(
                f"no episodes table at the top of the bundle; expected exactly "
                f"one of {', '.join(TABLE_FILES)}.{hint}",
                file=TABLE_FILES[0],
            )
        )
        return None, TABLE_FILES[0]
    if len(present) > 1:
        problems.append(
            Problem(
                f"several episodes tables ({', '.join(present)}); keep exactly "
                f"one so it is clear which is the data.",
                file=present[0],
            )
        )
        return None, present[0]
    fname = present[0]
    data = _read_file(files, fname, problems)
    if data is None:
        return None, fname
    if len(data) == 0:
        problems.append(Problem("is empty (0 bytes); expected one row per frame.", file=fname))
        return None, fname
    return data, fname


def _parse_table(data: bytes, fname: str, problems: list[Problem]) -> pd.DataFrame | None:
    """The table ``fname`` (Parquet, CSV or gzipped CSV) after its size checks."""
    if fname.endswith(".parquet"):
        df = _read_parquet(data, fname, problems)
        if df is None:
            return None
    else:
        if fname.endswith(".gz"):
            try:
                data = _gunzip_bounded(data, fname)
            except _TooBig as exc:
                problems.append(exc.problem)
                return None
            except (OSError, EOFError, zlib.error) as exc:
                problems.append(Problem(f"is not a valid gzip file ({exc}).", file=fname))
                return None
            if not data:
                problems.append(
                    Problem(
                        "is empty once decompressed; expected a CSV with a "
                        "header and one row per frame.",
                        file=fname,
                    )
                )
                return None
        problem = _csv_shape_problem(data, fname)
        if problem is not None:
            problems.append(problem)
            return None
        df = _read_csv(data, fname, problems)
        if df is None:
            return None
    if len(df) == 0:
        problems.append(
            Problem("has no rows (only a header); expected one row per frame.", file=fname)
        )
        return None
    return df
