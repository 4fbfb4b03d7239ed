"""Validate once: the validated episodes of a bundle, kept on disk by content hash.

Validating a large table costs more than everything a command then does with it (a study
10x the default: 1.23 M rows parsed and checked in ~1.2 s, to explain one sample). When a
table passed every check of docs/bundle-format.md once, its internal form is written to
``CAUSALNAV_CACHE_DIR`` (default ``$XDG_CACHE_HOME/causalnav``, else
``~/.cache/causalnav``; ``off`` disables it) as an Arrow IPC file named by a SHA-256 of
everything the validation's outcome depends on: the table's bytes and file name, the
bundle's metadata, the names of its readable and broken maps, the current resource limits
and the library version. A later load of byte-identical input under the same limits reads
that file instead of parsing and validating again (only for a bundle named by a path: the
bytes or file object of an upload are never written to disk); anything else (other bytes, a lowered
limit, a new version) has another key and is validated from scratch. A cache file that
cannot be read, or whose stored key differs from its name, counts as absent.

At most :data:`MAX_ENTRIES` files are kept (the least recently used go first). Writes go
through :func:`causalnav._io.write_bytes_atomic`, so a killed process leaves no half file.
"""

from __future__ import annotations

import hashlib
import io
import os
from collections.abc import Mapping
from pathlib import Path

import pandas as pd

from .._io import write_bytes_atomic
from .._version import __version__
from .limits import LIMITS, limit

__all__ = [
    "CACHE_ENV",
    "MAX_ENTRIES",
    "cache_dir",
    "episodes_key",
    "load_episodes",
    "store_episodes",
    "derived",
]

CACHE_ENV = "CAUSALNAV_CACHE_DIR"
MAX_ENTRIES = 8
_FORMAT = b"causalnav-validated-episodes-v1"
_KEY_FIELD = b"causalnav_key"


def cache_dir() -> Path | None:
    """The cache folder (``CAUSALNAV_CACHE_DIR``), or None when set to ``off``."""
    raw = os.environ.get(CACHE_ENV, "").strip()
    if raw.lower() == "off":
        return None
    if raw:
        return Path(raw).expanduser()
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or Path.home() / ".cache"
    return Path(base) / "causalnav"


def episodes_key(table: bytes, table_file: str, meta, maps: Mapping, broken_maps) -> str:
    """The SHA-256 naming the validated form of ``table`` with these metadata and maps."""
    h = hashlib.sha256()
    for part in (
        _FORMAT,
        __version__.encode(),
        table_file.encode(),
        repr(meta).encode(),
        repr(sorted(maps)).encode(),
        repr(sorted(broken_maps)).encode(),
        repr([(k, limit(k)) for k in sorted(LIMITS)]).encode(),
    ):
        h.update(len(part).to_bytes(8, "little"))
        h.update(part)
    h.update(table)
    return h.hexdigest()


def _path(key: str) -> Path | None:
    folder = cache_dir()
    return None if folder is None else folder / f"episodes-{key}.arrow"


def load_episodes(key: str) -> pd.DataFrame | None:
    """The validated episodes stored under ``key``, or None (absent, unreadable, or not
    what its name says)."""
    import pyarrow as pa
    import pyarrow.ipc as ipc

    path = _path(key)
    if path is None or not path.is_file():
        return None
    try:
        with pa.OSFile(str(path), "rb") as f:
            table = ipc.open_file(f).read_all()
        if (table.schema.metadata or {}).get(_KEY_FIELD) != key.encode():
            return None
        table = table.replace_schema_metadata(None)
        # one pandas block per column, built from the Arrow buffers as they are freed:
        # no consolidating copy (0.03 s instead of 0.3 s for a 1.23 M-row study)
        episodes = table.to_pandas(split_blocks=True, self_destruct=True)
        del table
        os.utime(path)  # recently used
    except (pa.ArrowException, OSError, ValueError):
        return None
    return episodes


def store_episodes(key: str, episodes: pd.DataFrame) -> None:
    """Keep ``episodes`` (validated) under ``key``; a cache that cannot be written is
    skipped silently (it only saves time)."""
    import pyarrow as pa
    import pyarrow.ipc as ipc

    path = _path(key)
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pandas(episodes, preserve_index=False)
        table = table.replace_schema_metadata(
            {**(table.schema.metadata or {}), _KEY_FIELD: key.encode()}
        )
        buf = io.BytesIO()
        options = ipc.IpcWriteOptions(compression="lz4")  # ~3x smaller, read as fast
        with ipc.new_file(buf, table.schema, options=options) as writer:
            writer.write_table(table)
        write_bytes_atomic(path, buf.getvalue())
        _evict(path.parent)
    except (pa.ArrowException, OSError, ValueError):
        return


def derived(key: str | None, name: str, make):
    """``make()`` (JSON-able: numbers, None, lists, dicts), a function of a loaded bundle's
    data alone, kept beside its validated episodes under its content ``key``
    (``Bundle.content_key``; a bundle built in memory has none: computed every time).
    ``name`` says what it is, e.g. ``"robot_statistics"``."""
    import json

    folder = cache_dir()
    if folder is None or not key:
        return make()
    path = folder / f"derived-{key}-{name}.json"
    try:
        stored = json.loads(path.read_text())
        if stored.get("key") == key:
            return stored["value"]
    except (OSError, ValueError, AttributeError, KeyError):
        pass
    value = make()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, json.dumps({"key": key, "value": value}).encode())
    except (OSError, TypeError, ValueError):
        pass
    return value


def _evict(folder: Path) -> None:
    entries = sorted(folder.glob("episodes-*.arrow"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in entries[MAX_ENTRIES:]:
        stem = old.stem.removeprefix("episodes-")
        for path in (old, *folder.glob(f"derived-{stem}-*.json")):
            try:
                path.unlink()
            except OSError:
                pass
