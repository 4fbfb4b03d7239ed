"""Dataset bundles: the one boundary through which episode data enters causalnav.

A bundle is a folder (or a .zip of one) with ``dataset.yaml``, ``episodes.parquet`` (or
``episodes.csv`` / ``episodes.csv.gz``) and optional ``maps/<scene_id>/map.yaml`` + image.
See ``docs/bundle-format.md``. Validation happens once, in :func:`load_bundle` (or
:func:`bundle_from_frames` for data built in memory), and reports every problem; inner code
trusts a :class:`Bundle`.
"""

from __future__ import annotations

import copy
import dataclasses
import gzip
import io
import os
import shutil
import tempfile
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from .._validation import check_choice
from ..exceptions import BundleError, ConfigError, Problem
from .files import _open_source
from .format import (
    _TABLE_FORMATS,
    META_FILE,
    Bundle,
    BundleMeta,
    Source,
    WholeTable,
    agent_ids_of,
)
from .maps import OccupancyMap, map_files
from .reading import (
    _find_table,
    _parquet_columns,
    _parquet_rows_of,
    _parse_meta,
    _parse_table,
    _read_maps,
    _read_meta,
    _to_yaml_data,
    _valid_scene_name,
)
from .statistics import footer_metadata, stored_statistics, table_statistics
from .validation import _validate_episodes

__all__ = [
    "load_bundle",
    "bundle_from_frames",
    "write_bundle",
]


# =========================================================================================
# Public entry points
# =========================================================================================


def load_bundle(
    source: Source, *, name: str | None = None, samples: Collection[str] | None = None
) -> Bundle:
    """Load and validate a dataset bundle (or the rows of some of its samples).

    Parameters
    ----------
    source : path, bytes or binary file-like
        A bundle folder, a .zip of one (members read in memory, never extracted), or the
        bytes / a binary file object of such a .zip (e.g. a dashboard upload). A zip whose
        contents sit in one top-level folder is accepted.
    name : str, optional
        Label for messages and ``Bundle.source`` (default: the path, or the file object's
        ``name``, or ``"upload"``).
    samples : collection of str, optional
        Read and validate only these samples' rows, for a command about a few samples
        (``explain``, ``render``): from a Parquet table only the ``sample_id`` column and
        the row groups that hold them are read. The result is :attr:`Bundle.partial`; its
        :attr:`Bundle.whole_table` reads other columns of every row (the robots'
        statistics behind the feasibility limits). Whenever that fails — a CSV table, an id
        not in the table, a problem in those rows — the whole bundle is loaded and
        validated as without ``samples``, so every problem is reported as usual (and the
        result is a whole bundle). See docs/bundle-format.md, "Reading a few samples".

    Returns
    -------
    Bundle
        Validated, in the internal form described in :class:`Bundle`.

    Raises
    ------
    BundleError
        Listing every problem found (file, sample, column and row of each); nothing passed
        in is modified, including a file object's position.

    Examples
    --------
    >>> bundle = load_bundle("assets/robot_following_sim")
    >>> bundle.meta.name, len(bundle.sample_ids), sorted(bundle.maps)
    ('robot_following_sim', 3000, ['warehouse_a', 'warehouse_b', 'warehouse_c'])
    >>> load_bundle("no/such/folder")
    Traceback (most recent call last):
    ...
    causalnav.exceptions.BundleError: no/such/folder: 1 problem found
      - no such file or folder: no/such/folder. Expected a bundle folder (with dataset.yaml) or
        a .zip of one.
    """
    from . import cache

    files, label = _open_source(source, name)
    problems: list[Problem] = []
    meta = _read_meta(files, problems)
    data, table_file = _find_table(files, problems)
    map_problems: list[Problem] = []  # reported after the table's, as they always were
    maps, broken_maps = _read_maps(files, map_problems)
    from_path = isinstance(source, (str, os.PathLike))
    if samples is not None and data is not None and not problems and not map_problems:
        part = _load_samples(data, table_file, samples, meta, maps, broken_maps, label, from_path)
        if part is not None:
            return part
    key = None
    # validate once: byte-identical input under the same limits was validated before. Only
    # for files named by a path; bytes and file objects (a dashboard's uploads) never reach
    # the disk.
    if from_path and data is not None and not problems and not map_problems:
        key = cache.episodes_key(data, table_file, meta, maps, broken_maps)
        episodes = cache.load_episodes(key)
        if episodes is not None:
            return Bundle(meta=meta, episodes=episodes, maps=maps, source=label, content_key=key)
    table = None if data is None else _parse_table(data, table_file, problems)
    del data  # the parsed table replaces the raw bytes
    problems.extend(map_problems)
    episodes = None
    if table is not None:
        episodes = _validate_episodes(table, meta, maps, table_file, problems, broken_maps)
    if problems or episodes is None:
        raise BundleError(problems, source=label)
    if key is not None:
        cache.store_episodes(key, episodes)
    return Bundle(meta=meta, episodes=episodes, maps=maps, source=label, content_key=key)


def _load_samples(
    data: bytes,
    table_file: str,
    samples: Collection[str],
    meta: BundleMeta,
    maps,
    broken_maps,
    label: str,
    from_path: bool,
) -> Bundle | None:
    """The bundle of ``samples`` only (see :func:`load_bundle`), or None to load it whole."""
    from . import cache

    if not table_file.endswith(".parquet") or isinstance(samples, str):
        return None
    rows = _parquet_rows_of(data, table_file, samples)
    if rows is None:
        return None
    found: list[Problem] = []
    episodes = _validate_episodes(rows, meta, maps, table_file, found, broken_maps)
    if found or episodes is None or set(map(str, samples)) - set(episodes["sample_id"]):
        return None
    whole = WholeTable(
        lambda names: _parquet_columns(data, names),
        lambda: (
            cache.episodes_key(data, table_file, meta, maps, broken_maps) if from_path else None
        ),
        lambda: stored_statistics(data),
    )
    return Bundle(meta=meta, episodes=episodes, maps=maps, source=label, whole_table=whole)


def bundle_from_frames(
    meta: BundleMeta | Mapping[str, Any],
    episodes: pd.DataFrame,
    maps: Mapping[str, OccupancyMap] | None = None,
    source: str = "in-memory",
) -> Bundle:
    """Validate episodes built in memory (e.g. by the simulator) exactly as a loaded file.

    Parameters
    ----------
    meta : BundleMeta or mapping
        The dataset.yaml content (a mapping is parsed like the file).
    episodes : DataFrame
        One row per frame, columns as in ``docs/bundle-format.md``; not modified.
    maps : mapping of str to OccupancyMap, optional
        Keyed by ``scene_id`` (each key a plain folder name).
    source : str
        Label for messages and ``Bundle.source``.

    Returns
    -------
    Bundle

    Raises
    ------
    BundleError
        Listing every problem, as :func:`load_bundle` does.
    """
    problems: list[Problem] = []
    if isinstance(meta, BundleMeta):
        meta_doc: Any = {f.name: getattr(meta, f.name) for f in dataclasses.fields(meta)}
    else:
        meta_doc = meta
    meta_obj = _parse_meta(copy.deepcopy(meta_doc), "meta", problems)
    maps_ok: dict[str, OccupancyMap] = {}
    for k, m in dict(maps or {}).items():
        if not _valid_scene_name(k):
            problems.append(
                Problem(
                    f"map key {k!r} is not usable as a folder name "
                    f"maps/<scene_id>/; use plain text without '/'.",
                    file="maps",
                )
            )
        elif not isinstance(m, OccupancyMap):
            problems.append(
                Problem(
                    f"maps[{k!r}] is a {type(m).__name__}; expected an OccupancyMap.", file="maps"
                )
            )
        else:
            maps_ok[k] = m
    out = None
    if not isinstance(episodes, pd.DataFrame):
        problems.append(
            Problem(
                f"episodes must be a pandas DataFrame; got {type(episodes).__name__}.",
                file="episodes",
            )
        )
    else:
        out = _validate_episodes(episodes, meta_obj, maps_ok, "episodes", problems)
    if problems or out is None:
        raise BundleError(problems, source=source)
    return Bundle(meta=meta_obj, episodes=out, maps=maps_ok, source=source)


def _meta_yaml(meta: BundleMeta) -> bytes:
    import yaml

    doc = {
        "name": meta.name,
        "description": meta.description,
        "window_s": float(meta.window_s),
        "rating_scale": [int(meta.rating_scale[0]), int(meta.rating_scale[1])],
        "high_threshold": int(meta.high_threshold),
    }
    if meta.ratings:
        doc["ratings"] = [
            {
                "name": r.name,
                "scale": [int(r.scale[0]), int(r.scale[1])],
                "high_threshold": int(r.high_threshold),
                "label": r.label,
            }
            for r in meta.ratings
        ]
    doc |= {
        "frame": meta.frame,
        "units": meta.units,
    }
    if meta.robot_radius is not None:
        doc["robot_radius"] = float(meta.robot_radius)
    if meta.clearance:
        doc["clearance"] = {k: float(v) for k, v in meta.clearance.items()}
    if meta.limits:
        doc["limits"] = {k: float(v) for k, v in meta.limits.items()}
    doc["provenance"] = _to_yaml_data(meta.provenance)
    return yaml.safe_dump(
        doc, sort_keys=False, allow_unicode=True, default_flow_style=False
    ).encode("utf-8")


#: Rows per Parquet row group in the tables :func:`write_bundle` writes.
ROW_GROUP_ROWS = 50_000


def _table_bytes(episodes: pd.DataFrame, table_format: str) -> bytes:
    if table_format == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(episodes, preserve_index=False)
        buf = io.BytesIO()
        # Parquet files written by pyarrow carry no timestamps: same table -> same bytes.
        # Row groups of ROW_GROUP_ROWS rows: a command about one sample reads ~1 of them
        # (load_bundle(samples=...)), not a million-row group.
        with pq.ParquetWriter(buf, table.schema, compression="zstd") as writer:
            writer.write_table(table, row_group_size=ROW_GROUP_ROWS)
            # the robots' statistics, bound to the data pages written so far (statistics.py)
            stats = table_statistics(episodes, agent_ids_of(episodes.columns))
            with buf.getbuffer() as pages:
                writer.add_key_value_metadata(footer_metadata(stats, pages))
        return buf.getvalue()
    text = episodes.to_csv(index=False, lineterminator="\n", na_rep="")
    data = text.encode("utf-8")
    if table_format == "csv.gz":
        data = gzip.compress(data, compresslevel=9, mtime=0)  # mtime=0: reproducible
    return data


def _exchange(a: Path, b: Path) -> bool:
    """Swap two folders atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False where the
    system or file system cannot, so the caller falls back to two renames."""
    import ctypes
    import errno

    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EXDEV):
        return False
    raise OSError(code, os.strerror(code), str(b))


def write_bundle(
    bundle: Bundle,
    out_dir: str | os.PathLike,
    table_format: str = "parquet",
    *,
    overwrite: bool = False,
) -> Path:
    """Write a bundle folder that :func:`load_bundle` reads back equal.

    Parameters
    ----------
    bundle : Bundle
    out_dir : path
        The bundle folder to create. An existing empty folder is fine; an existing bundle
        folder (one with dataset.yaml) is replaced only with ``overwrite=True``; anything
        else is refused.
    table_format : {"parquet", "csv", "csv.gz"}
        Format of the episodes table.
    overwrite : bool

    Returns
    -------
    Path
        ``out_dir``, holding dataset.yaml (keys in a fixed order), ``episodes.<format>`` and
        ``maps/<scene_id>/map.yaml`` + ``map.png``.

    Notes
    -----
    Deterministic (the same bundle gives identical bytes) and atomic: everything is
    written to a temporary sibling folder that is renamed into place (exchanged with the
    previous bundle in one step on Linux), so a failure or a kill leaves ``out_dir`` either
    the complete previous bundle or the complete new one, never half-written.
    """
    check_choice("table_format", table_format, _TABLE_FORMATS)
    if not isinstance(bundle, Bundle):
        raise ConfigError(
            f"write_bundle needs a Bundle; got {type(bundle).__name__}. Build "
            f"one with bundle_from_frames or load_bundle."
        )
    out = Path(out_dir)
    replace = False
    if out.exists():
        if not out.is_dir():
            raise ConfigError(f"{out} exists and is not a folder; choose another out_dir.")
        if any(out.iterdir()):
            if not (out / META_FILE).is_file():
                raise ConfigError(
                    f"refusing to write into {out}: it is not empty and not a "
                    f"bundle folder (no dataset.yaml). Choose an empty or new "
                    f"folder."
                )
            if not overwrite:
                raise ConfigError(
                    f"{out} already holds a bundle; pass overwrite=True to "
                    f"replace it, or choose another folder."
                )
            replace = True

    files = {
        META_FILE: _meta_yaml(bundle.meta),
        f"episodes.{table_format}": _table_bytes(bundle.episodes, table_format),
    }
    for scene in sorted(bundle.maps):
        for fname, data in map_files(bundle.maps[scene], "map").items():
            files[f"maps/{scene}/{fname}"] = data

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        for rel, data in files.items():
            p = tmp / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(data)  # inside the temporary folder, renamed into place below
        os.chmod(tmp, 0o755)  # mkdtemp makes it 0700
        if replace and _exchange(tmp, out):
            shutil.rmtree(tmp, ignore_errors=True)  # tmp now holds the previous bundle
        elif replace:
            # no atomic exchange here: for a moment the previous bundle sits in a hidden
            # sibling folder and out is absent, never half-written
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
            os.replace(out, old / "bundle")
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)  # also replaces an existing empty folder
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
