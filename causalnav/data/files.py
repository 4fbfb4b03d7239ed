"""A bundle's files: a folder or a .zip (bounded, never extracted to disk)."""

from __future__ import annotations

import io
import os
import posixpath
import re
import struct
import zipfile
import zlib
from pathlib import Path
from typing import IO, cast

from ..exceptions import BundleError, Problem
from .format import META_FILE, TABLE_FILES, Source
from .limits import limit, limit_problem, over


class _TooBig(OSError):
    """A file is refused for a resource limit before it is read (``problem`` says which)."""

    def __init__(self, problem: Problem):
        super().__init__(problem.message)
        self.problem = problem


class _Files:
    """Read-only view of a bundle's files by POSIX path relative to the bundle root.

    Every read is checked against the size limits first (``CAUSALNAV_MAX_FILE_BYTES`` per
    file, ``CAUSALNAV_MAX_BUNDLE_BYTES`` for all files read from the bundle together)."""

    read_total = 0

    def read(self, rel: str) -> bytes | None:  # pragma: no cover - interface
        """Bytes of a file, ``None`` when it is not there; ``OSError`` when unreadable
        (:class:`_TooBig` when a limit refuses it)."""
        raise NotImplementedError

    def listdir(self, rel: str) -> tuple[list[str], list[str]]:  # pragma: no cover
        """(sub-folder names, file names) directly inside ``rel`` ("" = the root)."""
        raise NotImplementedError

    def _admit(self, rel: str, size: int) -> None:
        if over("file_bytes", size):
            raise _TooBig(limit_problem("file_bytes", size, "the file", file=rel))
        if over("bundle_bytes", self.read_total + size):
            raise _TooBig(
                limit_problem(
                    "bundle_bytes",
                    self.read_total + size,
                    "the files read from the bundle so far",
                    file=rel,
                )
            )
        self.read_total += size


class _FolderFiles(_Files):
    def __init__(self, root: Path):
        self.root = root

    def read(self, rel: str) -> bytes | None:
        path = self.root / rel
        if not path.is_file():
            return None
        self._admit(rel, path.stat().st_size)
        return path.read_bytes()

    def listdir(self, rel: str) -> tuple[list[str], list[str]]:
        path = self.root / rel if rel else self.root
        if not path.is_dir():
            return [], []
        dirs: list[str] = []
        files: list[str] = []
        for p in sorted(path.iterdir()):
            (dirs if p.is_dir() else files).append(p.name)
        return dirs, files


class _ZipFiles(_Files):
    def __init__(self, zf: zipfile.ZipFile, members: dict[str, zipfile.ZipInfo]):
        self.zf = zf
        self.members = members

    def read(self, rel: str) -> bytes | None:
        info = self.members.get(rel)
        if info is None:
            return None
        # Sizes from the zip directory, checked before inflating anything; zipfile stops at
        # the declared size (and fails the CRC) when the data holds more than declared.
        _check_ratio(info.file_size, info.compress_size, rel, "zip member")
        self._admit(rel, info.file_size)
        try:
            return self.zf.read(info)
        except (
            RuntimeError,
            zipfile.BadZipFile,
            NotImplementedError,
            zlib.error,
            EOFError,
            ValueError,
            struct.error,
        ) as exc:
            # encrypted, corrupted (CRC, offsets: "negative seek value") or an unsupported
            # compression method
            raise OSError(f"cannot read zip member '{info.filename}': {exc}") from None

    def listdir(self, rel: str) -> tuple[list[str], list[str]]:
        prefix = rel + "/" if rel else ""
        dirs: set[str] = set()
        files: set[str] = set()
        for name in self.members:
            if name.startswith(prefix):
                head, sep, _ = name[len(prefix) :].partition("/")
                (dirs if sep else files).add(head)
        return sorted(dirs), sorted(files)


_RATIO_FLOOR = 2**20  # small files may compress arbitrarily well (e.g. a constant column)


def _check_ratio(size: int, compressed: int, rel: str, kind: str) -> None:
    ratio = size / max(compressed, 1)
    if size > _RATIO_FLOOR and over("zip_ratio", int(ratio)):
        raise _TooBig(
            limit_problem(
                "zip_ratio",
                f"{ratio:,.0f}",
                f"the compression ratio of this {kind} ({size:,} bytes from {compressed:,})",
                file=rel,
            )
        )


def _unsafe_member(name: str) -> bool:
    n = name.replace("\\", "/")
    return n.startswith("/") or re.match(r"^[A-Za-z]:", n) is not None or ".." in n.split("/")


def _zip_directory_problem(data: bytes) -> Problem | None:
    """Refuse a zip whose directory claims more members than allowed, before zipfile
    builds one object per directory entry."""
    max_members = limit("zip_members")
    try:
        # zipfile's own end-of-directory reader (private, unchanged since Python 2; its
        # stubs in typeshed leave the private names out)
        end = zipfile._EndRecData(io.BytesIO(data))  # type: ignore[attr-defined]  # typeshed
    except (OSError, struct.error, ValueError, AttributeError):
        return None  # zipfile reports the damage itself
    if not end:
        return None
    entries = end[zipfile._ECD_ENTRIES_TOTAL]  # type: ignore[attr-defined]  # typeshed
    cd_size = end[zipfile._ECD_SIZE]  # type: ignore[attr-defined]  # typeshed
    # a directory entry takes 46 bytes plus its name: a directory far larger than the
    # allowed number of ordinary entries hides more entries than it declares
    if entries > max_members or cd_size > max_members * 1024:
        got = max(entries, cd_size // 1024)
        return limit_problem("zip_members", f"at least {got:,}", "the number of members of the zip")
    return None


def _open_zip(data: bytes, label: str) -> _ZipFiles:
    if over("bundle_bytes", len(data)):
        raise BundleError([limit_problem("bundle_bytes", len(data), "the .zip file")], source=label)
    problem = _zip_directory_problem(data)
    if problem is not None:
        raise BundleError([problem], source=label)
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
        infos = zf.infolist()
    except (
        zipfile.BadZipFile,
        zlib.error,
        OSError,
        ValueError,
        NotImplementedError,
        struct.error,
        EOFError,
    ) as exc:  # NotImplementedError: "zip file version 8.4"
        raise BundleError(
            [
                Problem(
                    f"not a readable .zip file ({exc}); expected a bundle folder or a .zip of one."
                )
            ],
            source=label,
        ) from None
    if over("zip_members", len(infos)):
        raise BundleError(
            [limit_problem("zip_members", len(infos), "the number of members of the zip")],
            source=label,
        )
    problems = []
    members: dict[str, zipfile.ZipInfo] = {}
    for info in infos:
        if _unsafe_member(info.filename):
            problems.append(
                Problem(
                    f"zip member '{info.filename}' points outside the bundle (absolute path or "
                    f"'..'); refusing to read this zip. Re-create it from inside the bundle "
                    f"folder, e.g. 'cd my_bundle && zip -r ../my_bundle.zip .'."
                )
            )
            continue
        name = posixpath.normpath(info.filename.replace("\\", "/"))
        if info.is_dir() or name in (".", ""):
            continue
        # macOS Finder adds these; they are not part of the bundle.
        if name.startswith("__MACOSX/") or posixpath.basename(name) == ".DS_Store":
            continue
        members[name] = info
    if problems:
        raise BundleError(problems, source=label)
    if META_FILE not in members and members:
        tops = {n.split("/", 1)[0] for n in members}
        if len(tops) == 1 and all("/" in n for n in members):
            # The usual "zip -r bundle.zip bundle/": everything inside one top folder.
            prefix = tops.pop() + "/"
            members = {n[len(prefix) :]: i for n, i in members.items()}
    return _ZipFiles(zf, members)


def _open_source(source: Source, name: str | None) -> tuple[_Files, str]:
    if isinstance(source, (bytes, bytearray, memoryview)):
        label = name or "upload"
        return _open_zip(bytes(source), label), label
    if hasattr(source, "read"):
        label = name or str(getattr(source, "name", None) or "upload")
        # Read without moving the caller's file position ("a failed load mutates nothing").
        if hasattr(source, "getvalue"):
            data = source.getvalue()
        else:
            stream = cast(IO[bytes], source)  # a file object: it has read()
            pos = stream.tell() if hasattr(stream, "seek") else None
            try:
                data = stream.read()
            finally:
                if pos is not None:
                    stream.seek(pos)
        if isinstance(data, str):
            raise BundleError(
                [Problem("the upload was opened in text mode; expected the bytes of a .zip.")],
                source=label,
            )
        return _open_zip(bytes(data), label), label
    if not isinstance(source, (str, os.PathLike)):
        raise BundleError(
            [
                Problem(
                    f"cannot load a bundle from a {type(source).__name__}; "
                    f"expected a folder path, a .zip path, or the bytes of a "
                    f".zip."
                )
            ],
            source=name or "bundle",
        )
    path = Path(source)
    label = name or str(source)
    if not path.exists():
        raise BundleError(
            [
                Problem(
                    f"no such file or folder: {path}. Expected a bundle "
                    f"folder (with dataset.yaml) or a .zip of one."
                )
            ],
            source=label,
        )
    if path.is_dir():
        return _FolderFiles(path), label
    if zipfile.is_zipfile(path):
        size = path.stat().st_size
        if over("bundle_bytes", size):
            raise BundleError([limit_problem("bundle_bytes", size, "the .zip file")], source=label)
        return _open_zip(path.read_bytes(), label), label
    hint = ""
    if path.name == META_FILE or path.name in TABLE_FILES:
        hint = f" Point at the folder that contains it instead: {path.parent}"
    raise BundleError(
        [
            Problem(
                f"{path} is neither a folder nor a .zip file; expected a "
                f"bundle folder (with dataset.yaml) or a .zip of one.{hint}"
            )
        ],
        source=label,
    )


def _read_file(files: _Files, rel: str, problems: list[Problem]) -> bytes | None:
    try:
        return files.read(rel)
    except _TooBig as exc:
        problems.append(exc.problem)
        return None
    except OSError as exc:
        problems.append(Problem(f"cannot read the file: {exc}", file=rel))
        return None


def _gunzip_bounded(data: bytes, fname: str) -> bytes:
    """``gzip.decompress`` in steps that stop as soon as the output passes the file-size
    limit or its ratio to the input read so far passes the ratio limit, so a gzip bomb
    never expands in memory."""
    cap = limit("file_bytes")
    step = 16 * 2**20
    out: list[bytes] = []
    total = consumed = 0
    rest = data
    while rest:
        d = zlib.decompressobj(16 + zlib.MAX_WBITS)
        pending = rest
        while pending and not d.eof:
            chunk = d.decompress(pending, step)
            consumed += len(pending) - len(d.unconsumed_tail)
            pending = d.unconsumed_tail
            total += len(chunk)
            out.append(chunk)
            if total > cap:
                raise _TooBig(
                    limit_problem(
                        "file_bytes",
                        f"more than {cap:,}",
                        "the table once decompressed",
                        file=fname,
                    )
                )
            _check_ratio(total, consumed, fname, "gzip file")
            if not chunk and not pending:
                break
        if not d.eof:
            raise EOFError("compressed file ended before the end-of-stream marker was reached")
        rest = d.unused_data
        if not rest.strip(b"\x00"):  # padding after the last member, as gzip allows
            break
    return b"".join(out)
