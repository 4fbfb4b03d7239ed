"""Atomic file writes: the one writer behind every file causalnav writes.

A file is written to a temporary file in its own directory (same file system), flushed to
disk, and renamed over the target with ``os.replace``; a process killed at any moment leaves
the target either absent or the complete previous version (plus, at worst, a hidden
``.<name>.*.tmp`` file next to it). Public as :func:`causalnav.export.write_bytes_atomic`.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .exceptions import ConfigError

__all__ = ["write_bytes_atomic", "write_text_atomic"]


def _check_target(path: Path) -> None:
    if path.is_dir():
        raise ConfigError(f"cannot write {path}: it is a directory; expected a file path "
                          "(e.g. add a file name such as figure.png).")
    parent = path.parent
    if not parent.is_dir():
        raise ConfigError(f"cannot write {path}: directory {parent} does not exist; "
                          "create it first or choose another output path.")


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically: the file is either complete or untouched.

    The bytes go to a temporary file in the target directory (same file system), are
    flushed to disk, and the temp file is renamed over ``path`` with ``os.replace``. An
    existing file keeps its permissions; a new one gets 0644.

    Parameters
    ----------
    path : str or path-like
        The file to create or replace. Its directory must exist.
    data : bytes
        The complete content.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ConfigError
        The path is a directory, its directory does not exist, or it cannot be written
        (permissions, disk full, ...). Nothing is left behind.
    """
    path = Path(path)
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"data must be bytes, got {type(data).__name__}")
    _check_target(path)
    mode = (path.stat().st_mode & 0o7777) if path.exists() else 0o644
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
        tmp = None
    except OSError as err:
        raise ConfigError(f"cannot write {path}: {err.strerror or err}; expected a writable "
                          "location. Check the directory's permissions and free space, or "
                          "choose another output path.") from err
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
    return path


def write_text_atomic(path: str | os.PathLike, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`write_bytes_atomic`).

    Newlines are written as given (no platform translation), so output is byte-identical
    everywhere.
    """
    if not isinstance(text, str):
        raise TypeError(f"text must be str, got {type(text).__name__}")
    return write_bytes_atomic(path, text.encode(encoding))
