"""Dataset bundles: the one boundary through which episode data enters causalnav.

A bundle is a folder (or a .zip of one) with ``dataset.yaml``, ``episodes.parquet`` (or
``episodes.csv`` / ``episodes.csv.gz``) and optional ``maps/<scene_id>/map.yaml`` + image.
See ``docs/bundle-format.md``. Validation happens once, in :func:`load_bundle` (or
:func:`bundle_from_frames` for data built in memory), and reports every problem; inner code
trusts a :class:`Bundle`.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import difflib
import gzip
import io
import math
import os
import posixpath
import re
import shutil
import struct
import tempfile
import zipfile
import zlib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import IO, Any, Mapping, Union

import numpy as np
import pandas as pd

from .exceptions import BundleError, ConfigError, Problem
from .limits import limit, limit_problem, load_yaml, over
from .maps import OccupancyMap, map_files, read_map_from_bytes, yaml_error_text

__all__ = [
    "REQUIRED_COLUMNS",
    "RATING_COLUMNS",
    "TABLE_FILES",
    "BundleMeta",
    "Bundle",
    "BundleSummary",
    "load_bundle",
    "bundle_from_frames",
    "write_bundle",
]

REQUIRED_COLUMNS = (
    "participant_id", "sample_id", "t",
    "robot_x", "robot_y", "robot_theta",
    "goal_x", "goal_y",
    "human_x", "human_y", "human_theta",
)
RATING_COLUMNS = ("competence", "intention")
#: Optional third rating: validated like the others, kept, not modelled.
EXTRA_RATING_COLUMNS = ("surprise",)
#: Accepted episode tables, in order of preference; a bundle must hold exactly one.
TABLE_FILES = ("episodes.parquet", "episodes.csv", "episodes.csv.gz")
META_FILE = "dataset.yaml"

_ID_COLUMNS = ("participant_id", "sample_id")
_TEXT_COLUMNS = _ID_COLUMNS + ("scene_id",)
_POSE_COLUMNS = REQUIRED_COLUMNS[2:]  # t and every required pose/goal coordinate
_AGENT_RE = re.compile(r"^agent_(.+)_(x|y|theta)$")
_AGENT_PARTS = ("x", "y", "theta")
# Cells read as "missing" in numeric CSV columns (pandas' usual list, spelled out so the
# id columns can be exempted: a participant may well be called "NA").
_NA_TOKENS = ("", "NA", "N/A", "n/a", "NaN", "nan", "-nan", "-NaN", "NULL", "null",
              "None", "none", "#N/A", "<NA>")
# Per (check, column) at most this many rows are listed one by one; the rest are
# counted in one summary problem so a wholly broken column stays readable.
_MAX_LISTED = 20
_META_KEYS = ("name", "description", "window_s", "rating_scale", "high_threshold",
              "frame", "units", "provenance")
_UNITS = ("metres/radians", "meters/radians")
_TABLE_FORMATS = ("parquet", "csv", "csv.gz")

Source = Union[str, os.PathLike, bytes, bytearray, memoryview, IO[bytes]]


@dataclass(frozen=True)
class BundleMeta:
    """The contents of ``dataset.yaml``.

    ``provenance`` is free-form; a simulated bundle records there the simulator's config,
    seed and hidden-rater parameters (key ``"simulator"``), which is how the simulated user
    study finds its hidden rater.

    Attributes
    ----------
    name : str
    description : str
    window_s : float
        Length of a rated window, seconds (> 0).
    rating_scale : (int, int)
        Lowest and highest Likert score, ``lo < hi``.
    high_threshold : int
        Ratings ``>= high_threshold`` are "high" (1); ``lo < high_threshold <= hi``.
    frame : str
        Always ``"world"``.
    units : str
        Always metres and radians.
    provenance : mapping
        Free-form YAML data (str, numbers, bools, lists, mappings).
    """

    name: str
    description: str = ""
    window_s: float = 8.0
    rating_scale: tuple[int, int] = (1, 5)
    high_threshold: int = 4
    frame: str = "world"
    units: str = "metres/radians"
    provenance: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class BundleSummary:
    """What a bundle holds, in numbers; ``str()`` gives the text ``validate`` prints.

    Attributes
    ----------
    name, source : str
    participants, samples, frames : int
        Distinct participants, rated windows, and rows (frames) in total.
    frame_rate : float
        Hz, from the median time step.
    window_s : float
        Seconds.
    rated_samples : int
        Samples with a competence or an intention rating.
    share_high_competence, share_high_intention : float
        Fraction of the samples rated for that target whose rating is
        ``>= high_threshold``; NaN when none is rated.
    high_threshold : int
    rating_scale : (int, int)
    agents : int
        Number of ``agent_<k>`` pedestrian tracks.
    scenes : tuple of str
        Distinct non-empty ``scene_id`` values.
    maps : tuple of str
        Scene ids that have a map.
    simulated : bool
        True when ``provenance`` records a simulator.
    """

    name: str
    source: str
    participants: int
    samples: int
    frames: int
    frame_rate: float
    window_s: float
    rated_samples: int
    share_high_competence: float
    share_high_intention: float
    high_threshold: int
    rating_scale: tuple[int, int]
    agents: int
    scenes: tuple[str, ...]
    maps: tuple[str, ...]
    simulated: bool

    def __str__(self) -> str:
        def pct(v: float) -> str:
            return "n/a" if math.isnan(v) else f"{100 * v:.1f} %"

        lo, hi = self.rating_scale
        kind = "simulated" if self.simulated else "recorded"
        scenes = ", ".join(self.scenes) if self.scenes else "none"
        lines = [
            f"dataset   {self.name} ({kind})",
            f"source    {self.source}",
            f"samples   {self.samples} from {self.participants} participants; "
            f"{self.frames} frames at {self.frame_rate:.3g} Hz; window {self.window_s:g} s",
            f"ratings   {self.rated_samples} of {self.samples} samples rated; high "
            f"(>= {self.high_threshold} on {lo}-{hi}): competence "
            f"{pct(self.share_high_competence)}, intention {pct(self.share_high_intention)}",
            f"agents    {self.agents} pedestrian track{'s' if self.agents != 1 else ''}",
            f"scenes    {scenes}; maps: {len(self.maps)}",
        ]
        return "\n".join(lines)


@dataclass(frozen=True, eq=False)
class Bundle:
    """A validated dataset bundle.

    Build one with :func:`load_bundle` or :func:`bundle_from_frames`; code downstream
    trusts it and must not mutate ``episodes``.

    Attributes
    ----------
    meta : BundleMeta
    episodes : DataFrame
        Long format, one row per frame, sorted by sample (in order of first appearance) and
        ``t``, with a fresh RangeIndex. Columns, in order: :data:`REQUIRED_COLUMNS`,
        ``competence``, ``intention`` (always present; float64, NaN = unrated), then when
        present ``surprise``, ``scene_id`` (str, ``""`` = no map), ``agent_<k>_x/_y/_theta``
        (float64, NaN = absent in that frame; k in natural order) and any other columns as
        read. ``participant_id`` and ``sample_id`` are str; ``t`` (s) and poses (m, rad,
        world frame) float64.
    maps : mapping of str to OccupancyMap
        Keyed by ``scene_id``; read-only.
    source : str
        Where it was loaded from (path or upload name), for messages.
    """

    meta: BundleMeta
    episodes: pd.DataFrame
    maps: Mapping[str, OccupancyMap] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.maps, MappingProxyType):
            object.__setattr__(self, "maps", MappingProxyType(dict(self.maps)))

    # -- cached structure (episodes never change after validation) -----------------------
    @cached_property
    def _sample_bounds(self) -> dict[str, tuple[int, int]]:
        sid = self.episodes["sample_id"].to_numpy(dtype=object)
        if len(sid) == 0:
            return {}
        starts = np.flatnonzero(np.r_[True, sid[1:] != sid[:-1]])
        stops = np.r_[starts[1:], len(sid)]
        return {str(sid[a]): (int(a), int(b)) for a, b in zip(starts, stops)}

    @property
    def sample_ids(self) -> list[str]:
        """Sample ids in bundle order (order of first appearance in the table)."""
        return list(self._sample_bounds)

    @cached_property
    def participant_ids(self) -> list[str]:
        """Distinct participant ids, sorted."""
        return sorted(self.episodes["participant_id"].unique().tolist())

    @cached_property
    def agent_ids(self) -> list[str]:
        """The ``k`` of every ``agent_<k>_x/_y/_theta`` column group, in natural order."""
        ks = {m.group(1) for c in self.episodes.columns if (m := _AGENT_RE.match(c))}
        return sorted(ks, key=_natural_key)

    @cached_property
    def frame_rate(self) -> float:
        """Frames per second (Hz): 1 / the median time step within samples."""
        t = self.episodes["t"].to_numpy(dtype=np.float64)
        if len(t) < 2:
            return float("nan")
        sid = self.episodes["sample_id"].to_numpy(dtype=object)
        dt = np.diff(t)[sid[1:] == sid[:-1]]
        return float(1.0 / np.median(dt)) if len(dt) else float("nan")

    @property
    def is_simulated(self) -> bool:
        """True when ``meta.provenance`` records a simulator (key ``"simulator"``)."""
        return "simulator" in self.meta.provenance

    # -- access --------------------------------------------------------------------------
    def sample(self, sample_id: str) -> pd.DataFrame:
        """The frames of one sample, as a DataFrame with a fresh RangeIndex.

        Raises
        ------
        ConfigError
            When the bundle has no such sample (the message shows some valid ids).
        """
        bounds = self._sample_bounds.get(str(sample_id))
        if bounds is None:
            some = ", ".join(repr(s) for s in self.sample_ids[:5])
            raise ConfigError(
                f"unknown sample_id {sample_id!r}: this bundle has {len(self._sample_bounds)} "
                f"samples, e.g. {some}. Use Bundle.sample_ids for the full list.")
        a, b = bounds
        return self.episodes.iloc[a:b].reset_index(drop=True)

    def ratings(self) -> pd.DataFrame:
        """One row per sample: ``sample_id, participant_id, competence, intention`` and,
        when the bundle has them, ``surprise`` and ``scene_id`` (ratings float64, NaN =
        unrated)."""
        cols = ["sample_id", "participant_id", *RATING_COLUMNS]
        cols += [c for c in (*EXTRA_RATING_COLUMNS, "scene_id") if c in self.episodes]
        starts = [a for a, _ in self._sample_bounds.values()]
        return self.episodes.iloc[starts][cols].reset_index(drop=True)

    def summary(self) -> BundleSummary:
        """Counts and shares describing the bundle (see :class:`BundleSummary`)."""
        r = self.ratings()
        thr = self.meta.high_threshold

        def share(col: str) -> float:
            v = r[col].to_numpy(dtype=np.float64)
            v = v[~np.isnan(v)]
            return float(np.mean(v >= thr)) if len(v) else float("nan")

        rated = int((r["competence"].notna() | r["intention"].notna()).sum())
        scenes: tuple[str, ...] = ()
        if "scene_id" in r:
            scenes = tuple(sorted(s for s in r["scene_id"].unique().tolist() if s))
        return BundleSummary(
            name=self.meta.name, source=self.source,
            participants=len(self.participant_ids), samples=len(r),
            frames=len(self.episodes), frame_rate=self.frame_rate,
            window_s=self.meta.window_s, rated_samples=rated,
            share_high_competence=share("competence"), share_high_intention=share("intention"),
            high_threshold=thr, rating_scale=tuple(self.meta.rating_scale),
            agents=len(self.agent_ids), scenes=scenes, maps=tuple(sorted(self.maps)),
            simulated=self.is_simulated)

    def equals(self, other: object) -> bool:
        """True when ``other`` holds the same metadata, episodes and maps (``source`` aside)."""
        return (isinstance(other, Bundle)
                and self.meta == other.meta
                and self.episodes.equals(other.episodes)
                and list(self.episodes.columns) == list(other.episodes.columns)
                and set(self.maps) == set(other.maps)
                and all(self.maps[k].equals(other.maps[k]) for k in self.maps))


def _natural_key(k: str):
    return (0, int(k), "") if k.isdigit() else (1, 0, k)


# =========================================================================================
# Reading the files of a bundle (folder or zip), never extracting anything to disk
# =========================================================================================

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
            raise _TooBig(limit_problem("bundle_bytes", self.read_total + size,
                                        "the files read from the bundle so far", file=rel))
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
        dirs, files = [], []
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
        except (RuntimeError, zipfile.BadZipFile, NotImplementedError, zlib.error,
                EOFError, ValueError, struct.error) as exc:
            # encrypted, corrupted (CRC, offsets: "negative seek value") or an unsupported
            # compression method
            raise OSError(f"cannot read zip member '{info.filename}': {exc}") from None

    def listdir(self, rel: str) -> tuple[list[str], list[str]]:
        prefix = rel + "/" if rel else ""
        dirs, files = set(), set()
        for name in self.members:
            if name.startswith(prefix):
                head, sep, _ = name[len(prefix):].partition("/")
                (dirs if sep else files).add(head)
        return sorted(dirs), sorted(files)


_RATIO_FLOOR = 2**20  # small files may compress arbitrarily well (e.g. a constant column)


def _check_ratio(size: int, compressed: int, rel: str, kind: str) -> None:
    ratio = size / max(compressed, 1)
    if size > _RATIO_FLOOR and over("zip_ratio", int(ratio)):
        raise _TooBig(limit_problem(
            "zip_ratio", f"{ratio:,.0f}", f"the compression ratio of this {kind} "
            f"({size:,} bytes from {compressed:,})", file=rel))


def _unsafe_member(name: str) -> bool:
    n = name.replace("\\", "/")
    return (n.startswith("/") or re.match(r"^[A-Za-z]:", n) is not None
            or ".." in n.split("/"))


def _zip_directory_problem(data: bytes) -> Problem | None:
    """Refuse a zip whose directory claims more members than allowed, before zipfile
    builds one object per directory entry."""
    max_members = limit("zip_members")
    try:
        # zipfile's own end-of-directory reader (private, unchanged since Python 2)
        end = zipfile._EndRecData(io.BytesIO(data))
    except (OSError, struct.error, ValueError, AttributeError):
        return None  # zipfile reports the damage itself
    if not end:
        return None
    entries, cd_size = end[zipfile._ECD_ENTRIES_TOTAL], end[zipfile._ECD_SIZE]
    # a directory entry takes 46 bytes plus its name: a directory far larger than the
    # allowed number of ordinary entries hides more entries than it declares
    if entries > max_members or cd_size > max_members * 1024:
        got = max(entries, cd_size // 1024)
        return limit_problem("zip_members", f"at least {got:,}",
                             "the number of members of the zip")
    return None


def _open_zip(data: bytes, label: str) -> _ZipFiles:
    if over("bundle_bytes", len(data)):
        raise BundleError([limit_problem("bundle_bytes", len(data), "the .zip file")],
                          source=label)
    problem = _zip_directory_problem(data)
    if problem is not None:
        raise BundleError([problem], source=label)
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
        infos = zf.infolist()
    except (zipfile.BadZipFile, zlib.error, OSError, ValueError, NotImplementedError,
            struct.error, EOFError) as exc:  # NotImplementedError: "zip file version 8.4"
        raise BundleError([Problem(f"not a readable .zip file ({exc}); expected a bundle "
                                   f"folder or a .zip of one.")],
                          source=label) from None
    if over("zip_members", len(infos)):
        raise BundleError([limit_problem("zip_members", len(infos),
                                         "the number of members of the zip")], source=label)
    problems = []
    members: dict[str, zipfile.ZipInfo] = {}
    for info in infos:
        if _unsafe_member(info.filename):
            problems.append(Problem(
                f"zip member '{info.filename}' points outside the bundle (absolute path or "
                f"'..'); refusing to read this zip. Re-create it from inside the bundle "
                f"folder, e.g. 'cd my_bundle && zip -r ../my_bundle.zip .'."))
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
            members = {n[len(prefix):]: i for n, i in members.items()}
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
            pos = source.tell() if hasattr(source, "seek") else None
            try:
                data = source.read()
            finally:
                if pos is not None:
                    source.seek(pos)
        if isinstance(data, str):
            raise BundleError([Problem("the upload was opened in text mode; expected the "
                                       "bytes of a .zip.")], source=label)
        return _open_zip(bytes(data), label), label
    if not isinstance(source, (str, os.PathLike)):
        raise BundleError([Problem(f"cannot load a bundle from a {type(source).__name__}; "
                                   f"expected a folder path, a .zip path, or the bytes of a "
                                   f".zip.")], source=name or "bundle")
    path = Path(source)
    label = name or str(source)
    if not path.exists():
        raise BundleError([Problem(f"no such file or folder: {path}. Expected a bundle "
                                   f"folder (with dataset.yaml) or a .zip of one.")],
                          source=label)
    if path.is_dir():
        return _FolderFiles(path), label
    if zipfile.is_zipfile(path):
        size = path.stat().st_size
        if over("bundle_bytes", size):
            raise BundleError([limit_problem("bundle_bytes", size, "the .zip file")],
                              source=label)
        return _open_zip(path.read_bytes(), label), label
    hint = ""
    if path.name == META_FILE or path.name in TABLE_FILES:
        hint = f" Point at the folder that contains it instead: {path.parent}"
    raise BundleError([Problem(f"{path} is neither a folder nor a .zip file; expected a "
                               f"bundle folder (with dataset.yaml) or a .zip of one.{hint}")],
                          source=label)


def _read_file(files: _Files, rel: str, problems: list[Problem]) -> bytes | None:
    try:
        return files.read(rel)
    except _TooBig as exc:
        problems.append(exc.problem)
        return None
    except OSError as exc:
        problems.append(Problem(f"cannot read the file: {exc}", file=rel))
        return None


# =========================================================================================
# dataset.yaml
# =========================================================================================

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
        v, (bool, np.bool_))


def _parse_meta(doc: Any, file: str, problems: list[Problem]) -> BundleMeta:
    """Validate dataset.yaml content; every problem is appended, defaults stand in for bad
    values so the table can still be checked."""
    def bad(msg: str) -> None:
        problems.append(Problem(msg, file=file))

    if not isinstance(doc, Mapping):
        bad(f"expected a YAML mapping with at least 'name'; got {type(doc).__name__}. "
            f"Example:\n      name: my-study\n      window_s: 8.0\n      rating_scale: [1, 5]")
        return BundleMeta(name="unnamed")
    for key in doc:
        if key not in _META_KEYS:
            close = difflib.get_close_matches(str(key), _META_KEYS, n=1)
            hint = f" Did you mean '{close[0]}'?" if close else ""
            bad(f"unknown key '{key}'; known keys are {', '.join(_META_KEYS)}. Put free-form "
                f"metadata under 'provenance'.{hint}")
    kw: dict[str, Any] = {}

    name = doc.get("name")
    if name is None:
        bad("missing key 'name' (a short name for the dataset, e.g. 'name: my-study').")
    elif not isinstance(name, str) or not name.strip():
        bad(f"'name' must be non-empty text; got {name!r} (quote it in YAML if it looks "
            f"like a number).")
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
    if not (isinstance(scale, (list, tuple)) and len(scale) == 2
            and all(_is_int(v) for v in scale) and scale[0] < scale[1]):
        bad(f"'rating_scale' must be [lowest, highest] integers with lowest < highest, e.g. "
            f"[1, 5]; got {scale!r}.")
        scale = (1, 5)
    scale = (int(scale[0]), int(scale[1]))
    kw["rating_scale"] = scale

    thr = doc.get("high_threshold", 4)
    if not _is_int(thr):
        bad(f"'high_threshold' must be an integer rating; got {thr!r}.")
        thr = 4
    elif not scale[0] < thr <= scale[1]:
        bad(f"'high_threshold' {thr} must lie inside rating_scale [{scale[0]}, {scale[1]}] "
            f"and above its lowest value (ratings >= high_threshold count as high).")
    kw["high_threshold"] = int(thr)

    frame = doc.get("frame", "world")
    if frame != "world":
        bad(f"'frame' must be 'world' (poses in one fixed world frame); got {frame!r}. "
            f"Transform robot-centred data to world coordinates first.")
        frame = "world"
    kw["frame"] = frame

    units = doc.get("units", "metres/radians")
    if units not in _UNITS:
        bad(f"'units' must be 'metres/radians'; got {units!r}. Convert positions to metres "
            f"and angles to radians first.")
        units = "metres/radians"
    kw["units"] = units

    prov = doc.get("provenance", {})
    if prov is None:
        prov = {}
    if not isinstance(prov, Mapping):
        bad(f"'provenance' must be a mapping (key: value); got {type(prov).__name__}.")
        prov = {}
    try:
        prov = _to_yaml_data(prov)
    except TypeError as exc:
        bad(f"'provenance' must hold only YAML data (text, numbers, booleans, lists, "
            f"mappings): {exc}.")
        prov = {}
    kw["provenance"] = prov
    return BundleMeta(**kw)


def _read_meta(files: _Files, problems: list[Problem]) -> BundleMeta:
    import yaml

    data = _read_file(files, META_FILE, problems)
    if data is None:
        if not any(p.file == META_FILE for p in problems):
            problems.append(Problem("missing dataset.yaml at the top of the bundle; it needs "
                                    "at least 'name: <dataset name>'.", file=META_FILE))
        return BundleMeta(name="unnamed")
    try:
        doc = load_yaml(data.decode("utf-8-sig"), META_FILE)
    except BundleError as err:  # a resource limit
        problems.extend(err.problems)
        return BundleMeta(name="unnamed")
    except UnicodeDecodeError:
        problems.append(Problem("not UTF-8 text; dataset.yaml must be a YAML text file.",
                                file=META_FILE))
        return BundleMeta(name="unnamed")
    except yaml.YAMLError as exc:
        problems.append(Problem(f"not valid YAML: {yaml_error_text(exc)}", file=META_FILE))
        return BundleMeta(name="unnamed")
    return _parse_meta(doc, META_FILE, problems)


# =========================================================================================
# maps/
# =========================================================================================

def _valid_scene_name(k: Any) -> bool:
    return (isinstance(k, str) and k not in ("", ".", "..") and "/" not in k
            and "\\" not in k)


def _read_maps(files: _Files, problems: list[Problem]
               ) -> tuple[dict[str, OccupancyMap], set[str]]:
    """(maps that loaded, scene folders whose map did not); problems appended."""
    maps: dict[str, OccupancyMap] = {}
    broken: set[str] = set()
    scenes, loose = files.listdir("maps")
    if over("maps", len(scenes)):
        problems.append(limit_problem("maps", len(scenes), "the number of scene folders",
                                      file="maps"))
        return maps, set(scenes)
    pixels = 0
    for f in loose:
        if f.endswith((".yaml", ".yml")):
            problems.append(Problem(f"map files belong in maps/<scene_id>/map.yaml (one folder "
                                    f"per scene_id); found maps/{f}.", file=f"maps/{f}"))
    for scene in scenes:
        yaml_rel = f"maps/{scene}/map.yaml"
        data = _read_file(files, yaml_rel, problems)
        if data is None:
            if not any(p.file == yaml_rel for p in problems):
                problems.append(Problem(f"maps/{scene}/ has no map.yaml; each scene folder "
                                        f"needs a ROS map.yaml and its image.", file=yaml_rel))
            broken.add(scene)
            continue

        def lookup(image_name: str, scene: str = scene) -> bytes | None:
            n = image_name.replace("\\", "/")
            if n.startswith("/") or re.match(r"^[A-Za-z]:", n):
                raise OSError(f"'{image_name}' is an absolute path; in a bundle the image "
                              f"must be given relative to map.yaml")
            rel = posixpath.normpath(posixpath.join("maps", scene, n))
            if rel == ".." or rel.startswith("../"):
                raise OSError(f"'{image_name}' points outside the bundle; keep the image "
                              f"next to map.yaml")
            return files.read(rel)

        try:
            maps[scene] = read_map_from_bytes(data, lookup, name=yaml_rel)
        except BundleError as err:
            problems.extend(err.problems)
            broken.add(scene)
            continue
        pixels += int(np.prod(maps[scene].image.shape[:2]))
        if over("total_map_pixels", pixels):
            problems.append(limit_problem("total_map_pixels", pixels,
                                          "the pixels of the maps read so far",
                                          file=yaml_rel))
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
        fail("is not a text CSV file (it contains binary data); expected comma-separated "
             "text with a header row.")
        return None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        fail(f"is not UTF-8 text ({exc.reason} at byte {exc.start}); save the CSV as UTF-8.")
        return None
    try:
        header = next(iter(pd.read_csv(io.StringIO(text), header=None, nrows=1,
                                       dtype=str, keep_default_na=False).itertuples(
                                           index=False)), ())
        header = [str(h) for h in header]
        dups = sorted({h for h in header if header.count(h) > 1})
        for d in dups:
            problems.append(Problem(f"column '{d}' appears more than once in the header; "
                                    f"every column name must be unique.", file=fname,
                                    column=d))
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
        fail("looks semicolon-separated; causalnav reads comma-separated CSV "
             "(in pandas: df.to_csv(path, index=False)).")
        return None
    return df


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
                raise _TooBig(limit_problem("file_bytes", f"more than {cap:,}",
                                            "the table once decompressed", file=fname))
            _check_ratio(total, consumed, fname, "gzip file")
            if not chunk and not pending:
                break
        if not d.eof:
            raise EOFError("compressed file ended before the end-of-stream marker was "
                           "reached")
        rest = d.unused_data
        if not rest.strip(b"\x00"):  # padding after the last member, as gzip allows
            break
    return b"".join(out)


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
        return limit_problem("cells", rows * cols, f"the table ({rows:,} lines x {cols:,} "
                             f"fields)", file=fname)
    return None


def _read_parquet(data: bytes, fname: str, problems: list[Problem]) -> pd.DataFrame | None:
    """Read a Parquet table after checking its footer: metadata size, row groups, rows,
    columns, cells and the uncompressed size its row groups declare."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    hint = "write it with pandas: df.to_parquet(path, index=False)."
    if len(data) >= 12 and data[-4:] == b"PAR1":
        footer = int.from_bytes(data[-8:-4], "little")
        if over("parquet_metadata_bytes", footer):
            problems.append(limit_problem("parquet_metadata_bytes", footer,
                                          "the Parquet footer", file=fname))
            return None
    try:
        pf = pq.ParquetFile(io.BytesIO(data))
        md = pf.metadata
        shape = [("parquet_row_groups", md.num_row_groups, "the number of row groups"),
                 ("rows", md.num_rows, "the number of rows"),
                 ("columns", md.num_columns, "the number of columns"),
                 ("cells", md.num_rows * md.num_columns, "rows x columns")]
        for key, got, subject in shape:
            if over(key, got):
                problems.append(limit_problem(key, got, subject, file=fname))
                return None
        declared = sum(md.row_group(i).total_byte_size for i in range(md.num_row_groups))
        if over("file_bytes", declared):
            problems.append(limit_problem("file_bytes", declared,
                                          "the uncompressed size of the table", file=fname))
            return None
        # Dictionary encoding lets a few bytes stand for a long text repeated on every row,
        # beyond what the sizes above declare: count the text once decoded, still encoded.
        text_cols = [f.name for f in pf.schema_arrow
                     if pa.types.is_string(f.type) or pa.types.is_large_string(f.type)
                     or pa.types.is_binary(f.type) or pa.types.is_large_binary(f.type)]
        if text_cols:
            expanded = _dictionary_text_bytes(data, text_cols)
            if over("file_bytes", expanded):
                problems.append(limit_problem("file_bytes", expanded,
                                              "the text of the table once decoded",
                                              file=fname))
                return None
        return pf.read().to_pandas()
    except ConfigError:  # a limit set to nonsense: say so, not "unreadable Parquet"
        raise
    except (pa.ArrowException, OSError, ValueError, TypeError, IndexError) as exc:
        problems.append(Problem(f"is not a readable Parquet file ({exc}); {hint}",
                                file=fname))
        return None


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
    _, top_files = files.listdir("")
    present = [f for f in TABLE_FILES if f in top_files]
    if not present:
        others = [f for f in top_files if f.startswith("episodes")]
        hint = f" Found {', '.join(others)}, which is not a supported format." if others else ""
        problems.append(Problem(f"no episodes table at the top of the bundle; expected exactly "
                                f"one of {', '.join(TABLE_FILES)}.{hint}", file=TABLE_FILES[0]))
        return None, TABLE_FILES[0]
    if len(present) > 1:
        problems.append(Problem(f"several episodes tables ({', '.join(present)}); keep exactly "
                                f"one so it is clear which is the data.", file=present[0]))
        return None, present[0]
    fname = present[0]
    data = _read_file(files, fname, problems)
    if data is None:
        return None, fname
    if len(data) == 0:
        problems.append(Problem("is empty (0 bytes); expected one row per frame.", file=fname))
        return None, fname
    if fname.endswith(".parquet"):
        df = _read_parquet(data, fname, problems)
        if df is None:
            return None, fname
    else:
        if fname.endswith(".gz"):
            try:
                data = _gunzip_bounded(data, fname)
            except _TooBig as exc:
                problems.append(exc.problem)
                return None, fname
            except (OSError, EOFError, zlib.error) as exc:
                problems.append(Problem(f"is not a valid gzip file ({exc}).", file=fname))
                return None, fname
            if not data:
                problems.append(Problem("is empty once decompressed; expected a CSV with a "
                                        "header and one row per frame.", file=fname))
                return None, fname
        problem = _csv_shape_problem(data, fname)
        if problem is not None:
            problems.append(problem)
            return None, fname
        df = _read_csv(data, fname, problems)
        if df is None:
            return None, fname
    if len(df) == 0:
        problems.append(Problem("has no rows (only a header); expected one row per frame.",
                                file=fname))
        return None, fname
    return df, fname


# -- column conversion -----------------------------------------------------------------

def _float_or_nan(v: Any) -> float:
    """A cell as float: too large -> +-inf (reported as infinite), not a number -> NaN."""
    if isinstance(v, str) and "_" in v:  # Python's float() accepts "1_000"; pandas does not
        return math.nan
    try:
        return float(v)
    except OverflowError:  # a Python int beyond float64
        negative = v < 0 if isinstance(v, int) else str(v).strip().startswith("-")
        return -math.inf if negative else math.inf
    except (TypeError, ValueError):
        return math.nan


def _as_float(s: pd.Series) -> tuple[np.ndarray, np.ndarray]:
    """(float64 values with NaN for missing, bool mask of cells that are not numbers)."""
    if pd.api.types.is_bool_dtype(s):
        return np.full(len(s), np.nan), s.notna().to_numpy()
    if pd.api.types.is_numeric_dtype(s):
        return s.to_numpy(dtype=np.float64, na_value=np.nan), np.zeros(len(s), bool)
    try:
        num = pd.to_numeric(s, errors="coerce")
    except OverflowError:  # an integer beyond float64 (e.g. 400 digits): cell by cell
        num = pd.Series([_float_or_nan(v) for v in s.to_numpy(dtype=object)], index=s.index,
                        dtype=np.float64)
    vals = num.to_numpy(dtype=np.float64, na_value=np.nan)
    missing = s.isna().to_numpy().copy()
    is_str = np.array([isinstance(v, str) for v in s.to_numpy(dtype=object)], dtype=bool)
    if is_str.any():
        stripped = s[is_str].astype(str).str.strip()
        missing[is_str] |= stripped.isin(_NA_TOKENS).to_numpy()
    return vals, np.isnan(vals) & ~missing


def _as_ids(s: pd.Series) -> tuple[np.ndarray, np.ndarray]:
    """(object array of str ids, bool mask of empty cells).

    Works on the distinct values only (ids repeat on every frame), which keeps 125k rows
    fast.
    """
    codes, uniq = pd.factorize(s, use_na_sentinel=True)
    texts = []
    for u in uniq.tolist():
        if isinstance(u, float) and u.is_integer():
            # an int column with a gap becomes float in pandas/parquet: "3", not "3.0"
            texts.append(str(int(u)))
        else:
            texts.append(str(u))
    texts.append("")  # code -1 (missing) indexes this
    table = np.array(texts, dtype=object)
    blank = np.array([t.strip() == "" for t in texts], dtype=bool)
    return table[codes], blank[codes]


# -- row-level problem reporting --------------------------------------------------------

class _Reporter:
    """Collects row problems with sample id, column and row; caps each (check, column)."""

    def __init__(self, problems: list[Problem], file: str, sids: np.ndarray | None):
        self.problems = problems
        self.file = file
        self.sids = sids

    def sid(self, row: int) -> str | None:
        if self.sids is None:
            return None
        s = self.sids[row]
        return None if s is None else str(s)

    def rows(self, rows: np.ndarray, column: str | None, message, what: str) -> None:
        """``message(row) -> str`` for each listed row; ``what`` names the problem in the
        summary line for rows beyond the cap."""
        rows = np.asarray(rows, dtype=np.int64)
        for r in rows[:_MAX_LISTED].tolist():
            self.problems.append(Problem(message(r), file=self.file, sample_id=self.sid(r),
                                         column=column, row=r))
        rest = rows[_MAX_LISTED:]
        if len(rest):
            samples = []
            if self.sids is not None:
                samples = list(dict.fromkeys(str(s) for s in self.sids[rest] if s is not None))
            eg = ", ".join(samples[:5]) + (", ..." if len(samples) > 5 else "")
            plural = "s" if len(samples) != 1 else ""
            in_samples = f", in {len(samples)} sample{plural}: {eg}" if samples else ""
            self.problems.append(Problem(
                f"... and {len(rest)} more rows with {what} (rows {rest[0]} to "
                f"{rest[-1]}{in_samples}).", file=self.file, column=column))


def _cell(v: Any) -> str:
    """A table cell as the user wrote it: numbers plainly, text quoted."""
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, float, np.integer, np.floating)):
        return f"{float(v):g}"
    return repr(v)


# -- validation --------------------------------------------------------------------------

def _validate_episodes(df: pd.DataFrame, meta: BundleMeta, maps: Mapping[str, OccupancyMap],
                       file: str, problems: list[Problem],
                       broken_maps: frozenset[str] | set[str] = frozenset()
                       ) -> pd.DataFrame | None:
    """Check every rule of docs/bundle-format.md; return the internal form, or None when a
    problem was found (all of them are appended to ``problems``)."""
    n_before = len(problems)
    n = len(df)
    columns = [str(c) for c in df.columns]
    if len(set(columns)) != len(columns):
        for d in sorted({c for c in columns if columns.count(c) > 1}):
            problems.append(Problem(f"column '{d}' appears more than once; every column name "
                                    f"must be unique.", file=file, column=d))
        return None
    df = df.set_axis(columns, axis=1)  # a new frame: the caller's is never touched
    if n == 0:
        problems.append(Problem("has no rows; expected one row per frame.", file=file))
        return None
    for key, got, subject in (("rows", n, "the number of rows"),
                              ("columns", len(columns), "the number of columns"),
                              ("cells", n * len(columns), "rows x columns")):
        if over(key, got):
            problems.append(limit_problem(key, got, subject, file=file))
            return None
    n_agents = len({m.group(1) for c in columns if (m := _AGENT_RE.match(c))})
    if over("agents", n_agents):
        problems.append(limit_problem("agents", n_agents, "the number of pedestrian tracks",
                                      file=file))
        return None

    known = set(REQUIRED_COLUMNS + RATING_COLUMNS + EXTRA_RATING_COLUMNS + ("scene_id",))
    unknown = [x for x in columns if x not in known and not _AGENT_RE.match(x)]
    missing_required = [c for c in REQUIRED_COLUMNS if c not in df]
    if len(missing_required) == len(REQUIRED_COLUMNS):
        shown = ", ".join(columns[:6]) + (", ..." if len(columns) > 6 else "")
        problems.append(Problem(
            f"does not look like an episodes table: none of the required columns "
            f"({', '.join(REQUIRED_COLUMNS)}) is there; its columns are: {shown}. See "
            f"docs/bundle-format.md.", file=file))
        return None
    for c in missing_required:
        # a hint only from columns causalnav does not know (a typo, another case)
        close = [x for x in unknown if x.lower() == c.lower()]
        close = close or difflib.get_close_matches(c, unknown, n=1, cutoff=0.8)
        hint = f" There is a column '{close[0]}'; names are case-sensitive and exact." \
            if close else ""
        problems.append(Problem(f"missing required column '{c}' (the required columns are "
                                f"listed in docs/bundle-format.md).{hint}", file=file,
                                column=c))

    # ids --------------------------------------------------------------------------------
    ids: dict[str, np.ndarray] = {}
    empties: dict[str, np.ndarray] = {}
    for c in _ID_COLUMNS:
        if c in df:
            ids[c], empties[c] = _as_ids(df[c])
    sids = None
    if "sample_id" in ids:
        sids = np.where(empties["sample_id"], None, ids["sample_id"])
    rep = _Reporter(problems, file, sids)
    for c in _ID_COLUMNS:
        if c in ids:
            rep.rows(np.flatnonzero(empties[c]), c,
                     lambda r, c=c: f"empty {c}; every row needs a {c} (text).",
                     f"an empty {c}")

    codes = None
    if sids is not None:
        codes, _ = pd.factorize(pd.Series(sids, dtype=object))
        if over("samples", int(codes.max()) + 1 if len(codes) else 0):
            problems.append(limit_problem("samples", int(codes.max()) + 1,
                                          "the number of samples", file=file))
            return None
    if "participant_id" in ids:
        n_part = len(pd.unique(ids["participant_id"]))
        if over("participants", n_part):
            problems.append(limit_problem("participants", n_part,
                                          "the number of participants", file=file))
            return None

    # required numbers --------------------------------------------------------------------
    floats: dict[str, np.ndarray] = {}
    raw = {}
    for c in _POSE_COLUMNS:
        if c not in df:
            continue
        vals, nonnum = _as_float(df[c])
        floats[c] = vals
        raw[c] = df[c]
        rep.rows(np.flatnonzero(nonnum), c,
                 lambda r, c=c: f"non-numeric value {_cell(df[c].iat[r])}; expected a "
                                f"number ({'seconds' if c == 't' else 'metres or radians'}).",
                 "non-numeric values")
        rep.rows(np.flatnonzero(np.isnan(vals) & ~nonnum), c,
                 lambda r, c=c: f"missing value (empty/NaN); {c} is required in every frame.",
                 "missing values")
        rep.rows(np.flatnonzero(np.isinf(vals)), c,
                 lambda r, c=c: f"infinite value {_inf_str(floats[c][r])}; expected a finite "
                                f"number.",
                 "infinite values")

    # ratings ----------------------------------------------------------------------------
    lo, hi = meta.rating_scale
    ratings: dict[str, np.ndarray] = {}
    for c in RATING_COLUMNS + EXTRA_RATING_COLUMNS:
        if c not in df:
            continue
        vals, nonnum = _as_float(df[c])
        ratings[c] = vals
        bad_val = nonnum | np.isinf(vals) | (np.isfinite(vals) & (
            (vals != np.round(vals)) | (vals < lo) | (vals > hi)))
        # A rating repeats on every frame of its sample: report a bad one once per sample.
        bad_rows = _first_per_sample(np.flatnonzero(bad_val), codes)

        def why(r: int, c: str = c, vals: np.ndarray = vals, nonnum: np.ndarray = nonnum) -> str:
            v = vals[r]
            what = ("is not a number" if nonnum[r] else
                    f"is outside rating_scale [{lo}, {hi}]" if (v < lo or v > hi) else
                    "is not a whole number")
            return (f"rating {_cell(df[c].iat[r])} {what}; use whole numbers {lo}..{hi}, or "
                    f"leave the cells of an unrated sample empty.")

        rep.rows(bad_rows, c, why, "invalid ratings")
        if codes is not None:
            _check_constant(vals, codes, c, rep)

    # pedestrians -------------------------------------------------------------------------
    agent_parts: dict[str, dict[str, str]] = {}
    for c in columns:
        m = _AGENT_RE.match(c)
        if m:
            agent_parts.setdefault(m.group(1), {})[m.group(2)] = c
    agents_ok: list[str] = []
    agent_floats: dict[str, np.ndarray] = {}
    for k in sorted(agent_parts, key=_natural_key):
        parts = agent_parts[k]
        missing = [p for p in _AGENT_PARTS if p not in parts]
        for p in missing:
            have = ", ".join(parts[q] for q in _AGENT_PARTS if q in parts)
            problems.append(Problem(
                f"pedestrian columns incomplete: {have} present but agent_{k}_{p} missing; "
                f"each pedestrian needs agent_{k}_x, agent_{k}_y and agent_{k}_theta (NaN in "
                f"frames where it is absent).", file=file, column=f"agent_{k}_{p}"))
        for p, c in parts.items():
            vals, nonnum = _as_float(df[c])
            agent_floats[c] = vals
            rep.rows(np.flatnonzero(nonnum), c,
                     lambda r, c=c: f"non-numeric value {_cell(df[c].iat[r])}; expected a "
                                    f"number or empty (pedestrian absent).", "non-numeric values")
            rep.rows(np.flatnonzero(np.isinf(vals)), c,
                     lambda r, c=c: "infinite value; expected a finite number or empty.",
                     "infinite values")
        if not missing:
            agents_ok.append(k)
            x, y = agent_floats[parts["x"]], agent_floats[parts["y"]]
            half = np.isnan(x) != np.isnan(y)
            rep.rows(np.flatnonzero(half), parts["x"],
                     lambda r, k=k: f"agent_{k}_x and agent_{k}_y must be both given or both "
                                    f"empty in a frame; here only one is.",
                     f"half-given agent_{k} positions")

    # scenes ------------------------------------------------------------------------------
    scene_vals = None
    if "scene_id" in df:
        scene_vals, scene_empty = _as_ids(df["scene_id"])
        scene_vals = np.where(scene_empty, "", scene_vals).astype(object)
        present = pd.unique(scene_vals[~scene_empty])
        for s in present:
            # a scene whose map failed to load is already reported against the map file
            if s not in maps and s not in broken_maps:
                r = int(np.flatnonzero(scene_vals == s)[0])
                known = ", ".join(sorted(maps)) or "none"
                problems.append(Problem(
                    f"scene_id {s!r} has no map: expected maps/{s}/map.yaml in the bundle "
                    f"(maps found: {known}). Add the map, or leave scene_id empty.",
                    file=file, sample_id=rep.sid(r), column="scene_id", row=r))
        if codes is not None:
            _check_constant_text(scene_vals, codes, "scene_id", rep)

    # per-sample structure ----------------------------------------------------------------
    if codes is not None and "participant_id" in ids:
        _check_one_participant(codes, ids["participant_id"], empties["participant_id"], rep)
    if codes is not None and "t" in floats:
        _check_time(floats["t"], codes, meta.window_s, rep)

    if len(problems) > n_before:
        return None

    # internal form -----------------------------------------------------------------------
    out: dict[str, Any] = {}
    for c in _ID_COLUMNS:
        out[c] = pd.Series(ids[c], dtype="str")
    for c in _POSE_COLUMNS:
        out[c] = floats[c]
    for c in RATING_COLUMNS:
        out[c] = ratings.get(c, np.full(n, np.nan))
    for c in EXTRA_RATING_COLUMNS:
        if c in ratings:
            out[c] = ratings[c]
    if scene_vals is not None:
        out["scene_id"] = pd.Series(scene_vals, dtype="str")
    for k in agents_ok:
        for p in _AGENT_PARTS:
            c = f"agent_{k}_{p}"
            out[c] = agent_floats[c]
    for c in columns:
        if c not in out:
            out[c] = df[c].reset_index(drop=True)
    table = pd.DataFrame(out)
    order = np.lexsort((floats["t"], codes))
    return table.take(order).reset_index(drop=True)


def _inf_str(v: float) -> str:
    return "inf" if v > 0 else "-inf"


def _first_per_sample(rows: np.ndarray, codes: np.ndarray | None) -> np.ndarray:
    if codes is None or len(rows) == 0:
        return rows
    c = codes[rows]
    keep = (c < 0) | ~pd.Series(c).duplicated().to_numpy()
    return rows[keep]


def _group(codes: np.ndarray, valid: np.ndarray):
    """Rows with code >= 0 and ``valid``, stable-sorted by sample code: (rows, codes, starts)."""
    rows = np.flatnonzero((codes >= 0) & valid)
    order = np.argsort(codes[rows], kind="stable")
    rows = rows[order]
    sc = codes[rows]
    starts = np.flatnonzero(np.r_[True, sc[1:] != sc[:-1]]) if len(sc) else np.array([], int)
    return rows, sc, starts


def _check_constant(vals: np.ndarray, codes: np.ndarray, col: str, rep: _Reporter) -> None:
    rows, sc, starts = _group(codes, np.ones(len(vals), bool))
    if len(rows) == 0:
        return
    v = vals[rows]
    sizes = np.diff(np.r_[starts, len(rows)])
    rated = np.add.reduceat(~np.isnan(v), starts)
    mixed = (rated > 0) & (rated < sizes)
    vmin = np.fmin.reduceat(v, starts)
    vmax = np.fmax.reduceat(v, starts)
    changes = vmin != vmax  # NaN-free where rated > 0 thanks to fmin/fmax
    g_mixed = np.flatnonzero(mixed)
    if len(g_mixed):
        first_nan = _first_row_where(np.isnan(v), starts, sizes, g_mixed)
        info = {int(rows[i]): (int(rated[g]), int(sizes[g])) for i, g in zip(first_nan, g_mixed)}
        rep.rows(rows[first_nan], col,
                 lambda r: f"rating given in {info[r][0]} of {info[r][1]} frames of the sample "
                           f"and empty in the others; give it on every frame, or on none for "
                           f"an unrated sample.", "partly missing ratings")
    g_change = np.flatnonzero(changes & (rated > 0))
    if len(g_change):
        first_val = np.where(np.isnan(v), np.nan, v)
        # the first row whose value differs from the sample's first rated value
        ref = np.repeat(vmin, sizes)
        differs = ~np.isnan(first_val) & (first_val != ref)
        first_diff = _first_row_where(differs, starts, sizes, g_change)
        info = {int(rows[i]): (vmin[g], vmax[g]) for i, g in zip(first_diff, g_change)}
        rep.rows(rows[first_diff], col,
                 lambda r: f"rating changes within the sample (values from {info[r][0]:g} "
                           f"to {info[r][1]:g}); a rating is for the whole window, so it must be "
                           f"the same on every frame.", "ratings that change within a sample")


def _first_row_where(mask: np.ndarray, starts: np.ndarray, sizes: np.ndarray,
                     groups: np.ndarray) -> np.ndarray:
    """For each group index in ``groups``, the position (into the grouped arrays) of its
    first row where ``mask`` holds (the mask must hold somewhere in each group)."""
    pos = np.flatnonzero(mask)
    gid = np.repeat(np.arange(len(starts)), sizes)[pos]
    first = pd.Series(pos).groupby(gid).min()
    return first.reindex(groups).to_numpy(dtype=np.int64)


def _check_constant_text(vals: np.ndarray, codes: np.ndarray, col: str,
                         rep: _Reporter) -> None:
    vcodes, _ = pd.factorize(pd.Series(vals, dtype=object))
    rows, sc, starts = _group(codes, np.ones(len(vals), bool))
    if len(rows) == 0:
        return
    v = vcodes[rows]
    sizes = np.diff(np.r_[starts, len(rows)])
    vmin = np.minimum.reduceat(v, starts)
    vmax = np.maximum.reduceat(v, starts)
    g = np.flatnonzero(vmin != vmax)
    if len(g):
        ref = np.repeat(v[starts], sizes)
        first = _first_row_where(v != ref, starts, sizes, g)
        rep.rows(rows[first], col,
                 lambda r: f"{col} changes within the sample (to {vals[r]!r}); a sample "
                           f"happens in one scene.", f"{col} changing within a sample")


def _check_one_participant(codes: np.ndarray, pids: np.ndarray, pempty: np.ndarray,
                           rep: _Reporter) -> None:
    pcodes, puniq = pd.factorize(pd.Series(np.where(pempty, None, pids), dtype=object))
    rows, sc, starts = _group(codes, pcodes >= 0)
    if len(rows) == 0:
        return
    p = pcodes[rows]
    pmin = np.minimum.reduceat(p, starts)
    pmax = np.maximum.reduceat(p, starts)
    for g in np.flatnonzero(pmin != pmax).tolist():
        a = starts[g]
        b = starts[g + 1] if g + 1 < len(starts) else len(rows)
        who = [str(puniq[i]) for i in pd.unique(p[a:b])]
        r = int(rows[a:b][p[a:b] != p[a]][0])
        rep.problems.append(Problem(
            f"sample_id belongs to {len(who)} participants ({', '.join(who[:5])}); a sample "
            f"id must be unique in the bundle, so give each participant's windows their own "
            f"ids (e.g. '<participant>-<n>').", file=rep.file, sample_id=rep.sid(r),
            column="sample_id", row=r))


def _check_time(t: np.ndarray, codes: np.ndarray, window_s: float, rep: _Reporter) -> None:
    rows, sc, starts = _group(codes, np.isfinite(t))
    if len(rows) == 0:
        return
    st = t[rows]
    sizes = np.diff(np.r_[starts, len(rows)])
    same = sc[1:] == sc[:-1]
    dt = np.diff(st)
    dup = np.flatnonzero(same & (dt == 0)) + 1
    rep.rows(rows[dup], "t",
             lambda r: f"duplicate t = {t[r]:g} s (the sample already has a frame at that "
                       f"time); t must increase strictly within a sample.",
             "duplicate t")
    dec = np.flatnonzero(same & (dt < 0)) + 1
    prev = {int(rows[i]): float(st[i - 1]) for i in dec[:_MAX_LISTED].tolist()}
    rep.rows(rows[dec], "t",
             lambda r: f"t decreases from {prev.get(r, float('nan')):g} s to {t[r]:g} s; the "
                       f"frames of a sample must be in time order.",
             "decreasing t")

    single = np.flatnonzero(sizes == 1)
    rep.rows(rows[starts[single]], "t",
             lambda r: f"the sample has a single frame; it needs frames covering "
                       f"[0, {window_s:g}] s (window_s).",
             "single-frame samples")

    # frame period = the sample's median positive time step
    pos = same & (dt > 0)
    period = np.full(len(starts), np.nan)
    if pos.any():
        med = pd.Series(dt[pos]).groupby(sc[1:][pos]).median()
        code_to_group = pd.Series(np.arange(len(starts)), index=sc[starts])
        period[code_to_group.loc[med.index].to_numpy()] = med.to_numpy()
    tmin = np.minimum.reduceat(st, starts)
    tmax = np.maximum.reduceat(st, starts)
    ok = (sizes > 1) & np.isfinite(period)
    tol = 1e-9 * max(1.0, window_s)
    early = np.flatnonzero(ok & (np.abs(tmin) > period + tol))
    info = {int(rows[starts[g]]): (tmin[g], period[g]) for g in early.tolist()}
    rep.rows(rows[starts[early]], "t",
             lambda r: f"t starts at {info[r][0]:g} s; a window must start at 0 (within one "
                       f"frame period, {info[r][1]:g} s). Subtract the window's start time.",
             "windows not starting at 0")
    short = np.flatnonzero(ok & (tmax < window_s - period - tol))
    info2 = {int(rows[starts[g]]): (tmax[g], period[g]) for g in short.tolist()}
    rep.rows(rows[starts[short]], "t",
             lambda r: f"window too short: t reaches {info2[r][0]:g} s but window_s is "
                       f"{window_s:g} s (allowed gap: one frame period, {info2[r][1]:g} s). "
                       f"Drop the sample or fix window_s in dataset.yaml.",
             "windows too short")


# =========================================================================================
# Public entry points
# =========================================================================================

def load_bundle(source: Source, *, name: str | None = None) -> Bundle:
    """Load and validate a dataset bundle.

    Parameters
    ----------
    source : path, bytes or binary file-like
        A bundle folder, a .zip of one (members read in memory, never extracted), or the
        bytes / a binary file object of such a .zip (e.g. a dashboard upload). A zip whose
        contents sit in one top-level folder is accepted.
    name : str, optional
        Label for messages and ``Bundle.source`` (default: the path, or the file object's
        ``name``, or ``"upload"``).

    Returns
    -------
    Bundle
        Validated, in the internal form described in :class:`Bundle`.

    Raises
    ------
    BundleError
        Listing every problem found (file, sample, column and row of each); nothing passed
        in is modified, including a file object's position.
    """
    files, label = _open_source(source, name)
    problems: list[Problem] = []
    meta = _read_meta(files, problems)
    table, table_file = _read_table(files, problems)
    maps, broken_maps = _read_maps(files, problems)
    episodes = None
    if table is not None:
        episodes = _validate_episodes(table, meta, maps, table_file, problems, broken_maps)
    if problems or episodes is None:
        raise BundleError(problems, source=label)
    return Bundle(meta=meta, episodes=episodes, maps=maps, source=label)


def bundle_from_frames(meta: BundleMeta | Mapping[str, Any], episodes: pd.DataFrame,
                       maps: Mapping[str, OccupancyMap] | None = None,
                       source: str = "in-memory") -> Bundle:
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
            problems.append(Problem(f"map key {k!r} is not usable as a folder name "
                                    f"maps/<scene_id>/; use plain text without '/'.",
                                    file="maps"))
        elif not isinstance(m, OccupancyMap):
            problems.append(Problem(f"maps[{k!r}] is a {type(m).__name__}; expected an "
                                    f"OccupancyMap.", file="maps"))
        else:
            maps_ok[k] = m
    out = None
    if not isinstance(episodes, pd.DataFrame):
        problems.append(Problem(f"episodes must be a pandas DataFrame; got "
                                f"{type(episodes).__name__}.", file="episodes"))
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
        "frame": meta.frame,
        "units": meta.units,
        "provenance": _to_yaml_data(meta.provenance),
    }
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True,
                          default_flow_style=False).encode("utf-8")


def _table_bytes(episodes: pd.DataFrame, table_format: str) -> bytes:
    if table_format == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        buf = io.BytesIO()
        # Parquet files written by pyarrow carry no timestamps: same table -> same bytes.
        pq.write_table(pa.Table.from_pandas(episodes, preserve_index=False), buf,
                       compression="zstd")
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


def write_bundle(bundle: Bundle, out_dir: str | os.PathLike,
                 table_format: str = "parquet", *, overwrite: bool = False) -> Path:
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
    if table_format not in _TABLE_FORMATS:
        raise ConfigError(f"table_format must be one of {', '.join(_TABLE_FORMATS)}; got "
                          f"{table_format!r}.")
    if not isinstance(bundle, Bundle):
        raise ConfigError(f"write_bundle needs a Bundle; got {type(bundle).__name__}. Build "
                          f"one with bundle_from_frames or load_bundle.")
    out = Path(out_dir)
    replace = False
    if out.exists():
        if not out.is_dir():
            raise ConfigError(f"{out} exists and is not a folder; choose another out_dir.")
        if any(out.iterdir()):
            if not (out / META_FILE).is_file():
                raise ConfigError(f"refusing to write into {out}: it is not empty and not a "
                                  f"bundle folder (no dataset.yaml). Choose an empty or new "
                                  f"folder.")
            if not overwrite:
                raise ConfigError(f"{out} already holds a bundle; pass overwrite=True to "
                                  f"replace it, or choose another folder.")
            replace = True

    files = {META_FILE: _meta_yaml(bundle.meta),
             f"episodes.{table_format}": _table_bytes(bundle.episodes, table_format)}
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
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old",
                                        dir=out.parent))
            os.replace(out, old / "bundle")
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)  # also replaces an existing empty folder
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
