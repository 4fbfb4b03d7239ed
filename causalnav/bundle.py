"""Dataset bundles: the one boundary through which episode data enters causalnav.

A bundle is a folder (or a .zip of one) with ``dataset.yaml``, ``episodes.parquet`` (or
``episodes.csv`` / ``episodes.csv.gz``) and optional ``maps/<scene_id>/map.yaml`` + image.
See ``docs/bundle-format.md``. Validation happens once, in :func:`load_bundle`, and reports
every problem; inner code trusts a :class:`Bundle`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import pandas as pd

from .maps import OccupancyMap

__all__ = ["REQUIRED_COLUMNS", "RATING_COLUMNS", "BundleMeta", "Bundle"]

REQUIRED_COLUMNS = (
    "participant_id", "sample_id", "t",
    "robot_x", "robot_y", "robot_theta",
    "goal_x", "goal_y",
    "human_x", "human_y", "human_theta",
)
RATING_COLUMNS = ("competence", "intention")


@dataclass(frozen=True)
class BundleMeta:
    """The contents of ``dataset.yaml``.

    ``provenance`` is free-form; a simulated bundle records there the simulator's config,
    seed and hidden-rater parameters (key ``"simulator"``), which is how the simulated user
    study finds its hidden rater.
    """

    name: str
    description: str = ""
    window_s: float = 8.0
    rating_scale: tuple[int, int] = (1, 5)
    high_threshold: int = 4
    frame: str = "world"
    units: str = "metres/radians"
    provenance: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Bundle:
    """A validated dataset bundle.

    Attributes
    ----------
    meta : BundleMeta
    episodes : DataFrame
        Long format, one row per frame, sorted by sample (in order of first appearance) and
        ``t``; ``participant_id``, ``sample_id``, ``scene_id`` are strings, poses float64,
        ratings float64 (NaN = unrated).
    maps : mapping of str to OccupancyMap
        Keyed by ``scene_id``.
    source : str
        Where it was loaded from (path or upload name), for messages.
    """

    meta: BundleMeta
    episodes: pd.DataFrame
    maps: Mapping[str, OccupancyMap] = field(default_factory=dict)
    source: str = ""
