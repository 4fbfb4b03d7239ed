"""What a bundle is: Bundle, BundleMeta, BundleSummary and the format's columns and files.

docs/bundle-format.md is the specification; validation and reading build on these.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import IO, Any

import numpy as np
import pandas as pd

from ..exceptions import ConfigError
from ..vocabulary import TABLE_FORMATS
from .maps import OccupancyMap

__all__ = [
    "REQUIRED_COLUMNS",
    "RATING_COLUMNS",
    "TABLE_FILES",
    "Rating",
    "BundleMeta",
    "Bundle",
    "BundleSummary",
]


REQUIRED_COLUMNS = (
    "participant_id",
    "sample_id",
    "t",
    "robot_x",
    "robot_y",
    "robot_theta",
    "goal_x",
    "goal_y",
    "human_x",
    "human_y",
    "human_theta",
)
RATING_COLUMNS = ("competence", "intention")
#: Optional third rating: validated like the others; modelled when asked (train --outcomes).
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
_NA_TOKENS = (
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
)
# Per (check, column) at most this many rows are listed one by one; the rest are
# counted in one summary problem so a wholly broken column stays readable.
_MAX_LISTED = 20
_META_KEYS = (
    "name",
    "description",
    "window_s",
    "rating_scale",
    "high_threshold",
    "ratings",
    "frame",
    "units",
    "robot_radius",
    "clearance",
    "limits",
    "provenance",
)
#: The keys of one entry of dataset.yaml's ``ratings`` list.
RATING_KEYS = ("name", "scale", "high_threshold", "label")
#: What the default ratings measure (their labels when ``ratings:`` is not given).
_DEFAULT_LABELS = {
    "competence": "perceived competence",
    "intention": "perceived intention clarity",
    "surprise": "surprise",
}
#: The keys of dataset.yaml's ``clearance`` (a number sets both) and ``limits`` mappings.
CLEARANCE_KEYS = ("pedestrians", "follower")
LIMIT_KEYS = ("speed", "turn_rate", "acceleration")
_UNITS = ("metres/radians", "meters/radians")
_TABLE_FORMATS = TABLE_FORMATS

Source = str | os.PathLike | bytes | bytearray | memoryview | IO[bytes]


@dataclass(frozen=True)
class Rating:
    """One rated perception a bundle declares (an entry of dataset.yaml's ``ratings``).

    Attributes
    ----------
    name : str
        The episodes column holding it (and the CBN node when it is modelled).
    scale : (int, int)
        Lowest and highest score, ``lo < hi``.
    high_threshold : int
        Ratings ``>= high_threshold`` are "high" (1); ``lo < high_threshold <= hi``.
    label : str
        What it measures, in words.
    """

    name: str
    scale: tuple[int, int] = (1, 5)
    high_threshold: int = 4
    label: str = ""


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
    ratings : tuple of Rating
        The ratings dataset.yaml declares (its ``ratings:`` list); empty when it declares
        none, and then :meth:`declared_ratings` gives the defaults.
    frame : str
        Always ``"world"``.
    units : str
        Always metres and radians.
    robot_radius : float or None
        The robot's footprint radius, metres (optional; the counterfactual feasibility
        checks, docs/counterfactuals.md).
    clearance : mapping of str to float
        Least distance the robot keeps to ``pedestrians`` and to the ``follower``, metres
        (optional; a number in dataset.yaml sets both).
    limits : mapping of str to float
        The robot's peak ``speed`` (m/s), ``turn_rate`` (rad/s) and ``acceleration``
        (m/s²) (optional).
    provenance : mapping
        Free-form YAML data (str, numbers, bools, lists, mappings).
    """

    name: str
    description: str = ""
    window_s: float = 8.0
    rating_scale: tuple[int, int] = (1, 5)
    high_threshold: int = 4
    ratings: tuple[Rating, ...] = ()
    frame: str = "world"
    units: str = "metres/radians"
    robot_radius: float | None = None
    clearance: Mapping[str, float] = field(default_factory=dict)
    limits: Mapping[str, float] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def declared_ratings(self, columns=()) -> tuple[Rating, ...]:
        """The ratings this bundle declares: dataset.yaml's ``ratings:`` list, or, without
        one, ``competence`` and ``intention`` on ``rating_scale`` / ``high_threshold``, and
        ``surprise`` too when ``columns`` (the episodes table's) has it.

        >>> [r.name for r in BundleMeta(name="x").declared_ratings(["t", "surprise"])]
        ['competence', 'intention', 'surprise']
        """
        if self.ratings:
            return tuple(self.ratings)
        names = (*RATING_COLUMNS, *(c for c in EXTRA_RATING_COLUMNS if c in columns))
        return tuple(
            Rating(n, (*self.rating_scale,), int(self.high_threshold), _DEFAULT_LABELS[n])
            for n in names
        )

    def rating(self, name: str, columns=()) -> Rating | None:
        """The declared rating called ``name``, or None."""
        return next((r for r in self.declared_ratings(columns) if r.name == name), None)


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


def agent_ids_of(columns) -> list[str]:
    """The ``k`` of every ``agent_<k>_x/_y/_theta`` column group, in natural order."""
    ks = {m.group(1) for c in columns if (m := _AGENT_RE.match(str(c)))}
    return sorted(ks, key=_natural_key)


class WholeTable:
    """The whole episodes table behind a bundle loaded for some samples only.

    ``columns(names)`` reads those columns of every row as arrays, sorted like
    ``Bundle.episodes`` (by sample in order of first appearance, then ``t``): ``sample_id``
    as integer codes, the others as float64 (NaN where empty or not a number: the rows of
    other samples are not validated). ``key`` is the
    content key the whole bundle would have (:func:`causalnav.data.cache.episodes_key`),
    computed on first use; None for a bundle not read from a path. ``stored_statistics``
    is the robots' statistics the table's footer carries for its own data pages
    (:func:`causalnav.data.statistics.stored_statistics`), or None.
    """

    def __init__(self, read_columns, make_key, read_statistics=lambda: None) -> None:
        self._read_columns = read_columns
        self._make_key = make_key
        self._read_statistics = read_statistics

    def columns(self, names: list[str]) -> dict[str, np.ndarray]:
        return self._read_columns(list(names))

    @cached_property
    def key(self) -> str | None:
        return self._make_key()

    @cached_property
    def stored_statistics(self) -> dict[str, float | None] | None:
        return self._read_statistics()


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
    #: SHA-256 of what the validation read (causalnav.data.cache.episodes_key), set by
    #: load_bundle; what is derived from the data alone may be cached under it. None for a
    #: bundle built in memory.
    content_key: str | None = field(default=None, compare=False, repr=False)
    #: Set when ``load_bundle(..., samples=...)`` read the rows of some samples only:
    #: reads columns of every row of the whole table. None for a whole bundle.
    whole_table: WholeTable | None = field(default=None, compare=False, repr=False)

    @property
    def partial(self) -> bool:
        """True when ``episodes`` hold only the samples ``load_bundle`` was asked for."""
        return self.whole_table is not None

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
        return agent_ids_of(self.episodes.columns)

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
                f"samples, e.g. {some}. Use Bundle.sample_ids for the full list."
            )
        a, b = bounds
        return self.episodes.iloc[a:b].reset_index(drop=True)

    def ratings(self) -> pd.DataFrame:
        """One row per sample: ``sample_id, participant_id, competence, intention`` and,
        when the bundle has them, ``surprise`` and ``scene_id`` (ratings float64, NaN =
        unrated)."""
        cols = ["sample_id", "participant_id", *RATING_COLUMNS]
        cols += [c for c in (*EXTRA_RATING_COLUMNS, "scene_id") if c in self.episodes]
        cols += [
            r.name for r in self.meta.ratings if r.name in self.episodes and r.name not in cols
        ]
        starts = [a for a, _ in self._sample_bounds.values()]
        return self.episodes.iloc[starts][cols].reset_index(drop=True)

    @property
    def declared_ratings(self) -> tuple[Rating, ...]:
        """The ratings this bundle declares (:meth:`BundleMeta.declared_ratings` of its
        table's columns)."""
        return self.meta.declared_ratings(tuple(self.episodes.columns))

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
            name=self.meta.name,
            source=self.source,
            participants=len(self.participant_ids),
            samples=len(r),
            frames=len(self.episodes),
            frame_rate=self.frame_rate,
            window_s=self.meta.window_s,
            rated_samples=rated,
            share_high_competence=share("competence"),
            share_high_intention=share("intention"),
            high_threshold=thr,
            rating_scale=(*self.meta.rating_scale,),
            agents=len(self.agent_ids),
            scenes=scenes,
            maps=tuple(sorted(self.maps)),
            simulated=self.is_simulated,
        )

    def equals(self, other: object) -> bool:
        """True when ``other`` holds the same metadata, episodes and maps (``source`` aside)."""
        return (
            isinstance(other, Bundle)
            and self.meta == other.meta
            and self.episodes.equals(other.episodes)
            and list(self.episodes.columns) == list(other.episodes.columns)
            and set(self.maps) == set(other.maps)
            and all(self.maps[k].equals(other.maps[k]) for k in self.maps)
        )


def _natural_key(k: str):
    return (0, int(k), "") if k.isdigit() else (1, 0, k)
