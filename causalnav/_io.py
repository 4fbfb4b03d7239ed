"""Atomic file writes: the one writer behind every file causalnav writes.

A file is written to a temporary file in its own directory (same file system), flushed to
disk, and renamed over the target with ``os.replace``; a process killed at any moment leaves
the target either absent or the complete previous version (plus, at worst, a hidden
``.<name>.*.tmp`` file next to it). Public as :func:`causalnav.export.write_bytes_atomic`.
"""

from __future__ import annotations

import io
import os
import tempfile
import zipfile
from collections.abc import Mapping
from html.parser import HTMLParser
from pathlib import Path

from .exceptions import ConfigError

__all__ = [
    "check_output_path",
    "write_bytes_atomic",
    "write_text_atomic",
    "zip_bytes",
    "make_zip",
    "external_resources",
]


def check_output_path(path: Path) -> None:
    if path.is_dir():
        raise ConfigError(
            f"cannot write {path}: it is a directory; expected a file path "
            "(e.g. add a file name such as figure.png)."
        )
    parent = path.parent
    if not parent.is_dir():
        raise ConfigError(
            f"cannot write {path}: directory {parent} does not exist; "
            "create it first or choose another output path."
        )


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
    check_output_path(path)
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
        raise ConfigError(
            f"cannot write {path}: {err.strerror or err}; expected a writable "
            "location. Check the directory's permissions and free space, or "
            "choose another output path."
        ) from err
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


# the earliest a zip can hold: fixed, so zips are reproducible
_ZIP_TIMESTAMP = (1980, 1, 1, 0, 0, 0)


def _check_member_name(name: str) -> None:
    parts = name.split("/")
    if (
        not isinstance(name, str)
        or not name
        or name.startswith("/")
        or "\\" in name
        or any(p in ("", ".", "..") for p in parts)
    ):
        raise ConfigError(
            f"zip member name {name!r} is not allowed; expected a relative path "
            "with '/' separators and no empty, '.' or '..' parts "
            "(e.g. 'figures/dag.png')."
        )


def zip_bytes(members: Mapping[str, bytes | str]) -> bytes:
    """A deterministic zip archive of ``members`` as bytes.

    Parameters
    ----------
    members : mapping of str to bytes or str
        Archive path -> content, written in the mapping's order; ``str`` content is encoded
        as UTF-8.

    Returns
    -------
    bytes
        The same members always give the same bytes: timestamps are fixed to 1980-01-01,
        permissions to 0644, compression to deflate level 9.
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, content in members.items():
            _check_member_name(name)
            if isinstance(content, str):
                content = content.encode("utf-8")
            info = zipfile.ZipInfo(name, date_time=_ZIP_TIMESTAMP)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # Unix, whatever the host, for identical bytes
            info.external_attr = (0o100644 & 0xFFFF) << 16
            zf.writestr(info, bytes(content), compresslevel=9)
    return buf.getvalue()


def make_zip(members: Mapping[str, bytes | str], path: str | os.PathLike) -> Path:
    """Write a deterministic zip of ``members`` to ``path`` atomically.

    See :func:`zip_bytes` for the archive and :func:`write_bytes_atomic` for the write.
    """
    return write_bytes_atomic(path, zip_bytes(members))


class _ResourceScanner(HTMLParser):
    # attributes through which a browser fetches something by itself
    _FETCHING = {"src", "href", "data", "poster", "srcset", "action", "background"}

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.found: list[str] = []

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name in self._FETCHING and value:
                v = value.strip().lower()
                if v.startswith(("http://", "https://", "//")):
                    self.found.append(f"<{tag} {name}={value!r}>")

    handle_startendtag = handle_starttag


def external_resources(html: str) -> list[str]:
    """Tags of ``html`` that would make the browser fetch something from the network.

    Only markup counts (``<script src>``, ``<link href>``, ``<img src>``, ...): URLs inside
    inline scripts (plotly.js's link to plotly.com, map attributions) are not requests.
    An empty list means the page works offline.
    """
    scanner = _ResourceScanner()
    scanner.feed(html)
    scanner.close()
    return scanner.found
