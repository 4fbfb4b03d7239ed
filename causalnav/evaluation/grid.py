"""The Λ grids (BinGrid) and the selection a grid search returns (BinSelection)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd

from .._validation import invalid
from ..exceptions import ConfigError
from ..vocabulary import ZERO_DIVISION
from .metrics import TARGETS, _json_float

__all__ = [
    "BinGrid",
    "GRIDS",
    "BinSelection",
]


#: Candidate Λ of each variable, in configuration-index order (see :class:`BinGrid`).
GRID_AXES = (
    ("initial", "initial_robot_rotation"),
    ("total", "total_robot_rotation"),
    ("rotation", "robot_rotation_change"),
    ("position", "robot_pos_change"),
    ("human", "human_pos_change"),
)


@dataclass(frozen=True)
class BinGrid:
    """Candidate Λ per variable for the hyper-parameter search.

    The configurations are every combination, enumerated as
    ``itertools.product(initial, total, rotation, position, human)`` (so the index of a
    configuration is fixed and ties go to the fewest intervals, the earliest variables
    first).

    Attributes
    ----------
    initial, total : tuple of int
        Quantile bins of ``initial_robot_rotation`` and ``total_robot_rotation``.
    rotation, position, human : tuple of int
        k-means clusters of ``robot_rotation_change``, ``robot_pos_change`` and
        ``human_pos_change``. ``human`` also accepts one integer (that Λ only).
    """

    initial: tuple[int, ...]
    total: tuple[int, ...]
    rotation: tuple[int, ...]
    position: tuple[int, ...]
    human: tuple[int, ...] = (4,)

    def __post_init__(self):
        problems = []
        for name, _ in GRID_AXES:
            values = getattr(self, name)
            if isinstance(values, (int, np.integer)) and not isinstance(values, bool):
                values = (values,)
            try:
                vals = tuple(int(v) for v in values)
                ok = all(int(v) == v and not isinstance(v, bool) for v in values)
            except (TypeError, ValueError):
                problems.append(f"{name}={values!r} is not a list of integers")
                continue
            if not vals or not ok or any(v < 2 for v in vals) or len(set(vals)) != len(vals):
                problems.append(f"{name}={values!r}: expected distinct integers >= 2")
            object.__setattr__(self, name, tuple(sorted(set(vals))))
        if problems:
            raise ConfigError("invalid Λ grid:\n  - " + "\n  - ".join(problems))

    @property
    def shape(self) -> tuple[int, ...]:
        """Candidates per variable, in :data:`GRID_AXES` order."""
        return tuple(len(getattr(self, name)) for name, _ in GRID_AXES)

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    def configs(self) -> list[dict[str, int]]:
        """Every configuration as Discretizer ``bins``, in index order."""
        return [self.bins_of(i) for i in range(self.size)]

    def bins_of(self, index: int) -> dict[str, int]:
        """Configuration ``index`` as Discretizer ``bins``."""
        pos = np.unravel_index(int(index), self.shape)
        return {var: getattr(self, name)[int(i)] for (name, var), i in zip(GRID_AXES, pos)}

    def index_of(self, bins: Mapping[str, int]) -> int:
        try:
            return int(
                np.ravel_multi_index(
                    tuple(getattr(self, name).index(bins[var]) for name, var in GRID_AXES),
                    self.shape,
                )
            )
        except (KeyError, ValueError):
            raise ConfigError(f"bins {dict(bins)} are not a configuration of this grid") from None

    def to_dict(self) -> dict:
        out: dict[str, Any] = {var: list(getattr(self, name)) for name, var in GRID_AXES}
        out["n_configurations"] = self.size
        return out


#: ``paper`` (default): Λ for every variable -- initial, total in 2..6; rotation and position
#: clusters in 2..12 (the paper's ranges); human_pos_change clusters in 2..8 (the paper gives
#: no range; ours, ``docs/evaluation.md``): 21,175 configurations. ``paper-human4``: the same
#: with human_pos_change fixed at 4 (3,025; the grid before human_pos_change was searched).
#: ``quick``: 32 configurations around the paper's selection (4, 4, 11, 10) and human 2, 4.
GRIDS: Mapping[str, BinGrid] = MappingProxyType(
    {
        "paper": BinGrid(
            initial=tuple(range(2, 7)),
            total=tuple(range(2, 7)),
            rotation=tuple(range(2, 13)),
            position=tuple(range(2, 13)),
            human=tuple(range(2, 9)),
        ),
        "paper-human4": BinGrid(
            initial=tuple(range(2, 7)),
            total=tuple(range(2, 7)),
            rotation=tuple(range(2, 13)),
            position=tuple(range(2, 13)),
            human=(4,),
        ),
        "quick": BinGrid(
            initial=(2, 4), total=(2, 4), rotation=(4, 11), position=(4, 10), human=(2, 4)
        ),
    }
)


def _as_grid(grid: BinGrid | str) -> BinGrid:
    if isinstance(grid, BinGrid):
        return grid
    if isinstance(grid, str) and grid in GRIDS:
        return GRIDS[grid]
    raise invalid("grid", grid, f"one of {', '.join(GRIDS)} or a BinGrid")


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class BinSelection:
    """Validation scores of every Λ configuration over the (test, validation) splits.

    Attributes
    ----------
    grid : BinGrid
    participants : tuple of str
        Axis order of the per-participant arrays.
    f1_sum : ndarray of float64, shape (2, P, n_configurations)
        ``f1_sum[target, t, c]``: sum over the computed validation participants v of the F1
        on v of the model with configuration ``c`` trained on every participant but ``t``
        and ``v`` (targets in :data:`TARGETS` order; an undefined F1 adds 0).
    n_defined : ndarray of int32, shape (2, P, n_configurations)
        How many of those F1 were defined (non-zero denominator).
    n_computed : ndarray of int, shape (P,)
        Validation participants scored for each test participant t (P - 1 for a full search).
    select_on : {"mean", "competence", "intention"}
        The criterion: mean validation F1 of that target, or the average of both targets'.
    zero_division : {"zero", "exclude"}
        An undefined validation F1 counts as 0 (default) or is left out of the means.
    n_splits : int
        Ordered (test, validation) splits scored.
    seconds : float
        Wall time of the search.
    val_f1 : ndarray of float64, shape (2, P, P, n_configurations), or None
        Every split's F1 (NaN where undefined, on the diagonal and for splits not computed);
        kept when ``keep_splits`` (by default when it takes at most 64 MB: not for the
        paper grids on 60 participants, 2 x 60 x 60 x 21,175 x 8 B = 1.2 GB).
    """

    grid: BinGrid
    participants: tuple[str, ...]
    f1_sum: np.ndarray = field(repr=False)
    n_defined: np.ndarray = field(repr=False)
    n_computed: np.ndarray = field(repr=False)
    select_on: str
    n_splits: int
    seconds: float
    zero_division: str = "zero"
    val_f1: np.ndarray | None = field(default=None, repr=False)

    def _per_target(self, t: int | None = None, zero_division: str | None = None) -> np.ndarray:
        """Mean validation F1 per target, shape (2, C), over all splits or test ``t``'s."""
        zd = zero_division or self.zero_division
        f1 = self.f1_sum.sum(axis=1) if t is None else self.f1_sum[:, t]
        if zd == "zero":
            n = float(self.n_computed.sum() if t is None else self.n_computed[t])
            with np.errstate(invalid="ignore", divide="ignore"):
                return f1 / n if n > 0 else np.full_like(f1, np.nan)
        defined = (self.n_defined.sum(axis=1) if t is None else self.n_defined[:, t]).astype(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(defined > 0, f1 / defined, np.nan)

    def _criterion(self, per_target: np.ndarray) -> np.ndarray:
        if self.select_on == "mean":
            return (per_target[0] + per_target[1]) / 2.0
        return per_target[TARGETS.index(self.select_on)]

    def mean_val_f1(self, zero_division: str | None = None) -> np.ndarray:
        """Selection criterion of every configuration over all splits, shape (C,)."""
        return self._criterion(self._per_target(None, zero_division))

    def best(self, zero_division: str | None = None) -> int:
        """Index of the selected configuration (ties -> the earliest in grid order)."""
        return _nanargmax(self.mean_val_f1(zero_division))

    def best_for_test(self, participant_id: str, zero_division: str | None = None) -> int:
        """Strict nested CV: the configuration selected using only splits whose test
        participant is ``participant_id`` (its data never enters selection)."""
        t = self.participants.index(participant_id)
        return _nanargmax(self._criterion(self._per_target(t, zero_division)))

    def table(self) -> pd.DataFrame:
        """One row per configuration: its Λ and the mean validation F1 per target."""
        per_target = self._per_target()
        df = pd.DataFrame(self.grid.configs())
        df["val_f1_competence"] = per_target[0]
        df["val_f1_intention"] = per_target[1]
        df["criterion"] = self.mean_val_f1()
        return df

    def profiles(self) -> dict[str, list[dict]]:
        """The validation surface along each variable: for every candidate Λ of it, the
        criterion with the other variables at the selected Λ (``at_best``) and the best
        criterion over every setting of the others (``best_over_others``)."""
        crit = self.mean_val_f1().reshape(self.grid.shape)
        best = np.unravel_index(self.best(), self.grid.shape)
        out = {}
        for axis, (name, var) in enumerate(GRID_AXES):
            idx: list[int | np.integer] = list(best)
            rows = []
            for i, k in enumerate(getattr(self.grid, name)):
                idx[axis] = i
                others = np.moveaxis(crit, axis, 0)[i]
                rows.append(
                    {
                        "bins": int(k),
                        "at_best": _json_float(crit[tuple(idx)]),
                        "best_over_others": _json_float(np.nanmax(others))
                        if not np.all(np.isnan(others))
                        else None,
                    }
                )
            out[var] = rows
        return out

    def to_dict(self, top: int = 10) -> dict:
        df = self.table().sort_values("criterion", ascending=False, kind="stable").head(top)
        other = ZERO_DIVISION[1 - ZERO_DIVISION.index(self.zero_division)]
        return {
            "grid": self.grid.to_dict(),
            "select_on": self.select_on,
            "zero_division": self.zero_division,
            "n_splits": self.n_splits,
            "seconds": self.seconds,
            "best": self.grid.bins_of(self.best()),
            "best_criterion": _json_float(self.mean_val_f1()[self.best()]),
            "best_with_other_zero_division": {
                "zero_division": other,
                "bins": self.grid.bins_of(self.best(other)),
            },
            "profiles": self.profiles(),
            "top": [
                {k: (_json_float(v) if isinstance(v, float) else int(v)) for k, v in row.items()}
                for row in df.to_dict("records")
            ],
        }


def _nanargmax(v: np.ndarray) -> int:
    v = np.asarray(v, dtype=float)
    if np.all(np.isnan(v)):
        raise ConfigError(
            "no configuration has a defined validation F1 (every validation "
            "participant lacks high ratings?); use a bundle with more ratings"
        )
    return int(np.nanargmax(v))
