"""Evaluation of the CBN (paper Tbl. 2 and user study; ``docs/evaluation.md``).

* :func:`evaluate_lopo` -- leave-one-participant-out cross-validation (scikit-learn's
  ``LeaveOneGroupOut`` on ``participant_id``). Each fold fits the :class:`Discretizer` and
  the :class:`CBN` on the training participants' rated samples only and predicts the
  held-out participant with P(y = 1 | every observed variable) (label 1 when >= 0.5). The
  Random-Forest baseline (:func:`navigation_features`) runs on the same folds.
* :func:`evaluate_paper_protocol` -- the paper's hyper-parameter protocol for Λ: for every
  ordered (test, validation) pair of participants, train on the others, score validation F1
  for every Λ of a grid, select the Λ with the best mean, rerun LOPO with it. With
  ``nested=True`` the selection is made per outer fold (strict nested CV). The grid scores
  come from :func:`search_bins`, a vectorised path that gives bit-identical predictions to
  a plain ``Discretizer`` + ``CBN`` refit (see ``docs/evaluation.md`` for its cost model).
* :func:`run_study` -- the simulated user study (bundles with the hidden rater only).

Policies (``docs/evaluation.md``):

* metrics per held-out participant; summaries are the mean and the **population** standard
  deviation (``ddof=0``, NumPy's default) over participants -- macro averages, as the paper;
  pooled figures use every held-out prediction at once;
* **zero division -> 0 by default** (scikit-learn's ``zero_division=0``; the arithmetic is
  scikit-learn's): a participant whose precision, recall or F1 has a zero denominator (e.g.
  no high ratings and no high predictions) scores 0 for that metric and stays in the mean,
  std and the Λ selection. ``zero_division="exclude"`` (scikit-learn's ``np.nan``) leaves it
  out instead; every report also gives the summaries under the other policy.
"""

from __future__ import annotations

import contextlib
import functools
import itertools
import json
import math
import os
import platform
import sys
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from ._io import write_text_atomic
from .exceptions import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    from .bundle import Bundle
    from .features import Features

__all__ = [
    "TARGETS",
    "METRICS",
    "METHODS",
    "PROTOCOLS",
    "PAPER_TABLE2",
    "PAPER_STUDY",
    "BinGrid",
    "GRIDS",
    "MetricSummary",
    "ParticipantScore",
    "MethodScores",
    "BinSelection",
    "EvaluationResult",
    "StudyPhase",
    "StudyResult",
    "binary_scores",
    "navigation_features",
    "evaluate",
    "evaluate_lopo",
    "evaluate_paper_protocol",
    "search_bins",
    "dask_backend",
    "BACKENDS",
    "ZERO_DIVISION",
    "run_study",
    "fit_mixed_model",
]

TARGETS = ("competence", "intention")
METRICS = ("f1", "accuracy", "precision", "recall")
METHODS = ("cbn", "rf")
PROTOCOLS = ("lopo", "paper", "nested")
METHOD_LABELS = {"cbn": "Causal (CBN)", "rf": "RF"}

#: The paper's Tbl. 2 (real SEAN TOGETHER data, humans) -- for labelled comparison only.
PAPER_TABLE2 = MappingProxyType({
    "competence": {"cbn": {"f1": (0.777, 0.09), "accuracy": (0.835, 0.08),
                           "precision": (0.811, 0.12), "recall": (0.768, 0.14)},
                   "rf": {"f1": (0.73, 0.12), "accuracy": (0.814, 0.09),
                          "precision": (0.816, 0.13), "recall": (0.686, 0.16)}},
    "intention": {"cbn": {"f1": (0.751, 0.10), "accuracy": (0.788, 0.10),
                          "precision": (0.823, 0.11), "recall": (0.713, 0.15)},
                  "rf": {"f1": (0.707, 0.12), "accuracy": (0.759, 0.12),
                         "precision": (0.817, 0.11), "recall": (0.654, 0.18)}},
})
#: The paper's user study (80 Prolific participants rating videos): mean ± SE per condition.
PAPER_STUDY = MappingProxyType({
    "H1": {"original": (1.96, 0.06), "counterfactual": (3.59, 0.06), "improvement_pct": 83.0,
           "F": 338.36, "df": (1, 399), "p": "< 0.0001"},
    "H2": {"original": (2.69, 0.07), "counterfactual": (3.42, 0.07), "improvement_pct": 27.0,
           "F": 76.32, "df": (1, 399), "p": "< 0.0001"},
})

_STD_DDOF = 0  # population std over participants (see module docstring)
_SCALAR_VARS = ("initial_robot_rotation", "total_robot_rotation")


# --------------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------------

#: How a metric with a zero denominator counts (``docs/evaluation.md``). ``"zero"``
#: (default): scikit-learn's ``zero_division=0`` -- the participant scores 0 and stays in
#: the mean; ``"exclude"``: ``zero_division=np.nan`` -- undefined, left out of the mean.
ZERO_DIVISION = ("zero", "exclude")
_SKLEARN_ZERO_DIVISION = {"zero": 0.0, "exclude": np.nan}


def _check_zero_division(zero_division) -> str:
    if zero_division not in ZERO_DIVISION:
        raise ConfigError(f"zero_division={zero_division!r} is not known; expected 'zero' "
                          "(scikit-learn's zero_division=0, the default) or 'exclude' "
                          "(zero_division=np.nan: left out of the means)")
    return str(zero_division)


def _confusion(y_true: np.ndarray, y_pred: np.ndarray) -> tuple[int, int, int, int]:
    y_true = np.asarray(y_true).astype(bool)
    y_pred = np.asarray(y_pred).astype(bool)
    tp = int(np.sum(y_true & y_pred))
    fp = int(np.sum(~y_true & y_pred))
    fn = int(np.sum(y_true & ~y_pred))
    tn = int(np.sum(~y_true & ~y_pred))
    return tp, fp, fn, tn


def _undefined(tp: int, fp: int, fn: int, tn: int) -> tuple[str, ...]:
    """The metrics whose denominator is zero for these counts."""
    dens = {"f1": 2 * tp + fp + fn, "accuracy": tp + fp + fn + tn, "precision": tp + fp,
            "recall": tp + fn}
    return tuple(m for m in METRICS if dens[m] == 0)


def binary_scores(y_true, y_pred, zero_division: str = "zero") -> dict[str, Any]:
    """F1, accuracy, precision and recall of binary labels (1 = high is the positive class).

    The arithmetic is scikit-learn's (``precision_recall_fscore_support``,
    ``accuracy_score``).

    Parameters
    ----------
    y_true, y_pred : array_like of 0/1, shape (n,)
    zero_division : {"zero", "exclude"}
        A zero denominator (e.g. F1 of a participant with no high rating and no high
        prediction) gives 0 (scikit-learn's ``zero_division=0``) or NaN
        (``zero_division=np.nan``).

    Returns
    -------
    dict
        ``f1``, ``accuracy``, ``precision``, ``recall``, the counts ``tp, fp, fn, tn, n`` and
        ``undefined`` (the metrics whose denominator was zero).
    """
    from sklearn.metrics import accuracy_score, precision_recall_fscore_support

    zd = _SKLEARN_ZERO_DIVISION[_check_zero_division(zero_division)]
    y_true = np.asarray(y_true).astype(np.int64)
    y_pred = np.asarray(y_pred).astype(np.int64)
    tp, fp, fn, tn = _confusion(y_true, y_pred)
    if len(y_true) == 0:
        prec = rec = f1 = acc = zd
    else:
        prec, rec, f1, _ = precision_recall_fscore_support(
            y_true, y_pred, labels=[0, 1], pos_label=1, average="binary", zero_division=zd)
        acc = accuracy_score(y_true, y_pred)
    return {"f1": float(f1), "accuracy": float(acc), "precision": float(prec),
            "recall": float(rec), "tp": tp, "fp": fp, "fn": fn, "tn": tn,
            "n": tp + fp + fn + tn, "undefined": _undefined(tp, fp, fn, tn)}


@dataclass(frozen=True)
class MetricSummary:
    """Mean and population std (ddof=0) of one metric over participants.

    ``n`` participants are in the summary; ``n_undefined`` had a zero denominator (scored 0
    and included under ``zero_division="zero"``, left out under ``"exclude"``).
    """

    mean: float
    std: float
    n: int
    n_undefined: int

    @classmethod
    def of(cls, values: Sequence[float], zero_division: str = "exclude") -> "MetricSummary":
        """Summary of per-participant values in which NaN marks an undefined metric."""
        v = np.asarray(values, dtype=float)
        undefined = np.isnan(v)
        ok = np.where(undefined, 0.0, v) if zero_division == "zero" else v[~undefined]
        if len(ok) == 0:
            return cls(float("nan"), float("nan"), 0, int(undefined.sum()))
        return cls(float(ok.mean()), float(ok.std(ddof=_STD_DDOF)), int(len(ok)),
                   int(undefined.sum()))

    def __format__(self, spec: str) -> str:
        spec = spec or ".3f"
        if math.isnan(self.mean):
            return "n/a"
        return f"{self.mean:{spec}} ± {self.std:{spec}}"


@dataclass(frozen=True)
class ParticipantScore:
    """Scores of one method on one held-out participant (one LOPO fold).

    ``bins`` is the Λ the fold used (differs per fold only in the nested protocol).
    """

    participant_id: str
    n: int
    n_high: int
    tp: int
    fp: int
    fn: int
    tn: int
    f1: float
    accuracy: float
    precision: float
    recall: float
    bins: Mapping[str, int] | None = None
    undefined: tuple[str, ...] = ()

    def raw(self, metric: str) -> float:
        """The metric with NaN where its denominator is zero (whatever the policy)."""
        return float("nan") if metric in self.undefined else float(getattr(self, metric))

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("participant_id", "n", "n_high", "tp", "fp", "fn",
                                           "tn")}
        d.update({m: _json_float(getattr(self, m)) for m in METRICS})
        d["undefined"] = list(self.undefined)
        if self.bins is not None:
            d["bins"] = dict(self.bins)
        return d


@dataclass(frozen=True)
class MethodScores:
    """One method on one target: per-participant rows, their summary, and pooled figures.

    Attributes
    ----------
    method : {"cbn", "rf"}
    target : {"competence", "intention"}
    per_participant : tuple of ParticipantScore
        One row per held-out participant, in fold order.
    summary : mapping of metric -> MetricSummary
        Macro (over participants) under ``zero_division``.
    pooled : mapping
        Every held-out prediction at once: the four metrics and ``tp, fp, fn, tn, n``.
    sample_ids, y_true, y_pred, proba : ndarray
        Every held-out prediction (P(y = 1) for the CBN, the forest's vote share for RF).
    zero_division : {"zero", "exclude"}
        The policy of ``summary`` and ``pooled``.
    """

    method: str
    target: str
    per_participant: tuple[ParticipantScore, ...]
    summary: Mapping[str, MetricSummary]
    pooled: Mapping[str, float]
    sample_ids: np.ndarray = field(repr=False)
    y_true: np.ndarray = field(repr=False)
    y_pred: np.ndarray = field(repr=False)
    proba: np.ndarray = field(repr=False)
    zero_division: str = "zero"

    def summary_under(self, zero_division: str) -> Mapping[str, MetricSummary]:
        """The macro summary under either zero-division policy (the report shows both)."""
        zd = _check_zero_division(zero_division)
        return MappingProxyType({m: MetricSummary.of([r.raw(m) for r in self.per_participant],
                                                     zd) for m in METRICS})

    def frame(self) -> pd.DataFrame:
        """The per-participant rows as a DataFrame."""
        return pd.DataFrame([r.to_dict() for r in self.per_participant])

    def to_dict(self) -> dict:
        d: dict[str, Any] = {m: {"mean": _json_float(self.summary[m].mean),
                                 "std": _json_float(self.summary[m].std)} for m in METRICS}
        d["n_participants"] = {m: self.summary[m].n for m in METRICS}
        d["n_undefined"] = {m: self.summary[m].n_undefined for m in METRICS}
        other = ZERO_DIVISION[1 - ZERO_DIVISION.index(self.zero_division)]
        d["other_zero_division"] = {"zero_division": other, **{
            m: {"mean": _json_float(v.mean), "std": _json_float(v.std), "n_participants": v.n}
            for m, v in self.summary_under(other).items()}}
        d["per_participant"] = [r.to_dict() for r in self.per_participant]
        d["pooled"] = {k: (_json_float(v) if k in METRICS else int(v))
                       for k, v in self.pooled.items()}
        return d


def _method_scores(method: str, target: str, pids: np.ndarray, sample_ids: np.ndarray,
                   y_true: np.ndarray, y_pred: np.ndarray, proba: np.ndarray,
                   fold_order: Sequence[str],
                   fold_bins: Mapping[str, Mapping[str, int]] | None,
                   zero_division: str = "zero") -> MethodScores:
    rows = []
    for pid in fold_order:
        sel = pids == pid
        if not sel.any():
            continue  # the participant has no rating of this target
        s = binary_scores(y_true[sel], y_pred[sel], zero_division)
        rows.append(ParticipantScore(
            participant_id=str(pid), n=s["n"], n_high=int(np.sum(y_true[sel])),
            tp=s["tp"], fp=s["fp"], fn=s["fn"], tn=s["tn"],
            f1=s["f1"], accuracy=s["accuracy"], precision=s["precision"],
            recall=s["recall"],
            bins=None if fold_bins is None else MappingProxyType(dict(fold_bins[pid])),
            undefined=s["undefined"]))
    summary = {m: MetricSummary.of([r.raw(m) for r in rows], zero_division) for m in METRICS}
    pooled = binary_scores(y_true, y_pred, zero_division)
    pooled.pop("undefined")
    return MethodScores(method, target, tuple(rows), MappingProxyType(summary),
                        MappingProxyType(pooled), sample_ids, y_true, y_pred, proba,
                        zero_division)


def _json_float(v) -> float | None:
    v = float(v)
    return None if math.isnan(v) else v


# --------------------------------------------------------------------------------------------
# The Λ grid
# --------------------------------------------------------------------------------------------

#: Candidate Λ of each variable, in configuration-index order (see :class:`BinGrid`).
GRID_AXES = (("initial", "initial_robot_rotation"), ("total", "total_robot_rotation"),
             ("rotation", "robot_rotation_change"), ("position", "robot_pos_change"),
             ("human", "human_pos_change"))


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
            return int(np.ravel_multi_index(
                tuple(getattr(self, name).index(bins[var]) for name, var in GRID_AXES),
                self.shape))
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
GRIDS: Mapping[str, BinGrid] = MappingProxyType({
    "paper": BinGrid(initial=tuple(range(2, 7)), total=tuple(range(2, 7)),
                     rotation=tuple(range(2, 13)), position=tuple(range(2, 13)),
                     human=tuple(range(2, 9))),
    "paper-human4": BinGrid(initial=tuple(range(2, 7)), total=tuple(range(2, 7)),
                            rotation=tuple(range(2, 13)), position=tuple(range(2, 13)),
                            human=(4,)),
    "quick": BinGrid(initial=(2, 4), total=(2, 4), rotation=(4, 11), position=(4, 10),
                     human=(2, 4)),
})


def _as_grid(grid: BinGrid | str) -> BinGrid:
    if isinstance(grid, BinGrid):
        return grid
    if isinstance(grid, str) and grid in GRIDS:
        return GRIDS[grid]
    raise ConfigError(f"grid {grid!r} is not known; expected one of {', '.join(GRIDS)} or a "
                      "BinGrid")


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

    def _per_target(self, t: int | None = None,
                    zero_division: str | None = None) -> np.ndarray:
        """Mean validation F1 per target, shape (2, C), over all splits or test ``t``'s."""
        zd = zero_division or self.zero_division
        f1 = self.f1_sum.sum(axis=1) if t is None else self.f1_sum[:, t]
        if zd == "zero":
            n = float(self.n_computed.sum() if t is None else self.n_computed[t])
            with np.errstate(invalid="ignore", divide="ignore"):
                return f1 / n if n > 0 else np.full_like(f1, np.nan)
        n = (self.n_defined.sum(axis=1) if t is None else self.n_defined[:, t]).astype(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(n > 0, f1 / n, np.nan)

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
            idx = list(best)
            rows = []
            for i, k in enumerate(getattr(self.grid, name)):
                idx[axis] = i
                others = np.moveaxis(crit, axis, 0)[i]
                rows.append({"bins": int(k), "at_best": _json_float(crit[tuple(idx)]),
                             "best_over_others": _json_float(np.nanmax(others))
                             if not np.all(np.isnan(others)) else None})
            out[var] = rows
        return out

    def to_dict(self, top: int = 10) -> dict:
        df = self.table().sort_values("criterion", ascending=False, kind="stable").head(top)
        other = ZERO_DIVISION[1 - ZERO_DIVISION.index(self.zero_division)]
        return {"grid": self.grid.to_dict(), "select_on": self.select_on,
                "zero_division": self.zero_division,
                "n_splits": self.n_splits, "seconds": self.seconds,
                "best": self.grid.bins_of(self.best()),
                "best_criterion": _json_float(self.mean_val_f1()[self.best()]),
                "best_with_other_zero_division": {
                    "zero_division": other, "bins": self.grid.bins_of(self.best(other))},
                "profiles": self.profiles(),
                "top": [{k: (_json_float(v) if isinstance(v, float) else int(v))
                         for k, v in row.items()} for row in df.to_dict("records")]}


def _nanargmax(v: np.ndarray) -> int:
    v = np.asarray(v, dtype=float)
    if np.all(np.isnan(v)):
        raise ConfigError("no configuration has a defined validation F1 (every validation "
                          "participant lacks high ratings?); use a bundle with more ratings")
    return int(np.nanargmax(v))


@dataclass(frozen=True, eq=False)
class FoldModel:
    """The models one LOPO fold fitted (kept with ``keep_models=True``)."""

    participant_id: str
    bins: Mapping[str, int]
    discretizer: Any
    cbn: Any
    rf: Mapping[str, Any] | None
    train_sample_ids: np.ndarray = field(repr=False)


@dataclass(frozen=True, eq=False)
class EvaluationResult:
    """Everything one evaluation run measured (``EvaluationResult.to_dict`` is the
    ``evaluate`` REPORT.json).

    Attributes
    ----------
    protocol : {"lopo", "paper", "nested"}
    bins : mapping of str to int
        Λ of the final LOPO (for ``nested`` the most frequent per-fold choice; every fold's
        own is in its rows).
    scores : mapping of (target, method) -> MethodScores
    participants : tuple of str
        Held-out participants, in fold order.
    n_samples : int
        Samples with both ratings (the ones models train on).
    timing : mapping of str to float
        Seconds per stage (``features``, ``search``, ``lopo_cbn``, ``lopo_rf``, ``total``).
    config : mapping
        Every setting needed to rerun (estimator, seed, n_init, RF parameters, grid, ...).
    selection : BinSelection or None
        The Λ search (``paper``, ``nested``).
    fold_bins : mapping of str to mapping
        Λ each fold used.
    fold_models : tuple of FoldModel
        Only with ``keep_models=True``.
    """

    protocol: str
    bins: Mapping[str, int]
    scores: Mapping[tuple[str, str], MethodScores]
    participants: tuple[str, ...]
    n_samples: int
    timing: Mapping[str, float]
    config: Mapping[str, Any]
    selection: BinSelection | None = None
    fold_bins: Mapping[str, Mapping[str, int]] = field(default_factory=dict, repr=False)
    fold_models: tuple[FoldModel, ...] = field(default=(), repr=False)

    @property
    def methods(self) -> tuple[str, ...]:
        return tuple(m for m in METHODS if any(k[1] == m for k in self.scores))

    def summary(self, target: str, method: str = "cbn") -> Mapping[str, MetricSummary]:
        return self.scores[(target, method)].summary

    def table(self) -> pd.DataFrame:
        """Tbl. 2 as a DataFrame: one row per (target, method), mean and std per metric
        (macro, population std) plus pooled values and the participant counts."""
        rows = []
        for target in TARGETS:
            for method in self.methods:
                s = self.scores[(target, method)]
                row: dict[str, Any] = {"target": target, "method": method}
                for m in METRICS:
                    row[f"{m}_mean"] = s.summary[m].mean
                    row[f"{m}_std"] = s.summary[m].std
                for m in METRICS:
                    row[f"{m}_pooled"] = s.pooled[m]
                row["n_participants"] = len(s.per_participant)
                row["n_samples"] = int(s.pooled["n"])
                rows.append(row)
        return pd.DataFrame(rows)

    def to_csv(self, path: str | os.PathLike | None = None) -> str:
        """The :meth:`table` as CSV (written to ``path`` when given); returns the text."""
        text = self.table().to_csv(index=False, float_format="%.4f")
        if path is not None:
            write_text_atomic(path, text)
        return text

    def to_markdown(self, digits: int = 3, pooled: bool = True) -> str:
        """Tbl. 2 of the paper (mean ± std over participants) as a Markdown table."""
        head = "| Method | F1 | Accuracy | Precision | Recall |"
        lines = [head, "|---|---|---|---|---|"]
        for target in TARGETS:
            lines.append(f"| **{target.capitalize()}** | | | | |")
            for method in self.methods:
                s = self.scores[(target, method)]
                cells = [format(s.summary[m], f".{digits}f") for m in METRICS]
                lines.append(f"| {METHOD_LABELS[method]} | " + " | ".join(cells) + " |")
                if pooled:
                    cells = [_fmt_num(s.pooled[m], digits) for m in METRICS]
                    lines.append(f"| {METHOD_LABELS[method]}, pooled | "
                                 + " | ".join(cells) + " |")
        n = len(self.participants)
        zd = self.config.get("zero_division", "zero")
        other = ZERO_DIVISION[1 - ZERO_DIVISION.index(zd)]
        n_undef = {(t, m): max(s.n_undefined for s in self.scores[(t, m)].summary.values())
                   for t in TARGETS for m in self.methods}
        lines.append("")
        lines.append(f"Protocol `{self.protocol}`, {n} held-out participants, "
                     f"{self.n_samples} rated samples; mean ± population std over "
                     "participants; pooled = all held-out predictions at once. Zero "
                     f"division: {_ZERO_DIVISION_TEXT[zd]}.")
        if any(n_undef.values()):
            lines.append("")
            lines.append(f"With the other zero-division policy ({other}):")
            lines.append("")
            lines.append(head)
            lines.append("|---|---|---|---|---|")
            for target in TARGETS:
                for method in self.methods:
                    alt = self.scores[(target, method)].summary_under(other)
                    cells = [f"{format(alt[m], f'.{digits}f')} (n={alt[m].n})" for m in METRICS]
                    lines.append(f"| {target.capitalize()}, {METHOD_LABELS[method]} | "
                                 + " | ".join(cells) + " |")
            undef = ", ".join(f"{t} {METHOD_LABELS[m]} {k}" for (t, m), k in n_undef.items()
                              if k)
            lines.append("")
            lines.append(f"Participants with a zero denominator in some metric: {undef}.")
        else:
            lines.append("No participant had a zero denominator, so both zero-division "
                         "policies give these numbers.")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The ``evaluate`` REPORT.json: ``protocol``, ``bins``, per target and method the four
        metrics as ``{mean, std}`` plus ``per_participant`` rows (and extras)."""
        from . import __version__

        out: dict[str, Any] = {"protocol": self.protocol, "bins": dict(self.bins)}
        for target in TARGETS:
            out[target] = {m: self.scores[(target, m)].to_dict() for m in self.methods}
        out["participants"] = list(self.participants)
        out["n_samples"] = self.n_samples
        zd = self.config.get("zero_division", "zero")
        out["policy"] = {
            "summary": "macro: mean and population std (ddof=0) over held-out participants",
            "zero_division": zd,
            "zero_division_text": _ZERO_DIVISION_TEXT[zd],
            "other_zero_division": "per target and method, 'other_zero_division' gives the "
                                   "summaries under the other policy "
                                   f"({_ZERO_DIVISION_TEXT[ZERO_DIVISION[1 - ZERO_DIVISION.index(zd)]]})",
            "threshold": "label 1 when P(y=1 | evidence) >= 0.5",
        }
        out["timing"] = {k: float(v) for k, v in self.timing.items()}
        out["config"] = _jsonable(self.config)
        if self.selection is not None:
            out["selection"] = self.selection.to_dict()
        if self.protocol == "nested":
            out["fold_bins"] = {p: dict(b) for p, b in self.fold_bins.items()}
        out["causalnav_version"] = __version__
        out["data_note"] = ("measured on the given bundle; on the simulated default bundle "
                            "these are not the paper's numbers")
        return out

    def to_json(self, path: str | os.PathLike | None = None, indent: int = 1) -> str:
        text = json.dumps(self.to_dict(), indent=indent, allow_nan=False)
        if path is not None:
            write_text_atomic(path, text + "\n")
        return text


_ZERO_DIVISION_TEXT = {
    "zero": "a metric with a zero denominator scores 0 and stays in mean/std and the Λ "
            "selection (scikit-learn zero_division=0)",
    "exclude": "a metric with a zero denominator is undefined (null), left out of mean/std "
               "and the Λ selection (scikit-learn zero_division=np.nan)",
}


def _fmt_num(v, digits) -> str:
    v = float(v)
    return "n/a" if math.isnan(v) else f"{v:.{digits}f}"


def _jsonable(obj):
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _json_float(obj)
    if obj is None or isinstance(obj, (str, int, bool)):
        return obj
    return str(obj)


# --------------------------------------------------------------------------------------------
# Random-Forest baseline features
# --------------------------------------------------------------------------------------------

def _agent_ids(columns: Iterable[str]) -> list[str]:
    ids = []
    for c in columns:
        if c.startswith("agent_") and c.endswith("_x"):
            k = c[len("agent_"):-len("_x")]
            if f"agent_{k}_y" in columns:
                ids.append(k)
    return ids


def navigation_features(bundle: "Bundle", features: "Features | None" = None, *,
                        n_steps: int = 8, n_pedestrians: int = 3,
                        radius: float = 7.2) -> pd.DataFrame:
    """Navigation features of the Random-Forest baseline, one row per sample.

    The flattened Tbl. 1 variables (``Features.to_frame``: 3 series x (K + 1) steps and the
    2 scalars), plus raw poses relative to the robot (robot frame: +x ahead, +y left,
    metres; headings relative to the robot's, radians in [-pi, pi)) at each of the K + 1
    grid steps: goal (x, y), follower (x, y, theta) and the ``n_pedestrians`` nearest
    pedestrians within ``radius`` metres (the paper's 7.2 m public space), nearest first
    (x, y, theta, NaN when fewer are present; scikit-learn's forests handle NaN).

    Parameters
    ----------
    bundle : Bundle
    features : Features, optional
        ``compute_features(bundle, n_steps)`` if not given.
    n_steps : int
        K (used when ``features`` is not given).
    n_pedestrians : int
    radius : float, metres

    Returns
    -------
    DataFrame
        Indexed by ``sample_id`` in the bundle's sample order; float columns only.
    """
    from .features import _resample_segments, _unwrap_segments, compute_features, wrap_angle

    if features is None:
        features = compute_features(bundle, n_steps=n_steps)
    base = features.to_frame().drop(columns=["participant_id", *TARGETS], errors="ignore")
    ep = bundle.episodes
    codes, _ = pd.factorize(ep["sample_id"], sort=False)
    if len(codes) and np.any(np.diff(codes) < 0):
        order = np.argsort(codes, kind="stable")
        ep, codes = ep.iloc[order], codes[order]
    starts = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
    agents = _agent_ids(ep.columns)
    cols = ["robot_x", "robot_y", "robot_theta", "goal_x", "goal_y", "human_x", "human_y",
            "human_theta"]
    for k in agents:
        cols += [f"agent_{k}_x", f"agent_{k}_y"]
        cols.append(f"agent_{k}_theta" if f"agent_{k}_theta" in ep.columns else None)
    values = np.column_stack([ep[c].to_numpy(dtype=float) if c is not None
                              else np.full(len(ep), np.nan) for c in cols])
    angular = [i for i, c in enumerate(cols) if c is not None and c.endswith("theta")]
    for i in angular:
        values[:, i] = _unwrap_segments(values[:, i], starts)
    grid = np.asarray(features.times, dtype=float)
    g = _resample_segments(ep["t"].to_numpy(dtype=float), values, starts, grid)  # (n, G, C)
    rx, ry, rth = g[..., 0], g[..., 1], g[..., 2]
    cos, sin = np.cos(rth), np.sin(rth)

    def to_robot(x, y):
        dx, dy = x - rx, y - ry
        return cos * dx + sin * dy, -sin * dx + cos * dy

    out: dict[str, np.ndarray] = {}
    G = len(grid)

    def put(name, arr):
        for k in range(G):
            out[f"{name}_{k}"] = arr[:, k]

    gx, gy = to_robot(g[..., 3], g[..., 4])
    put("goal_x", gx)
    put("goal_y", gy)
    hx, hy = to_robot(g[..., 5], g[..., 6])
    put("follower_x", hx)
    put("follower_y", hy)
    put("follower_theta", wrap_angle(g[..., 7] - rth))
    n = len(starts)
    if agents:
        ax = g[..., 8::3]
        ay = g[..., 9::3]
        ath = g[..., 10::3]
        dx, dy = ax - rx[..., None], ay - ry[..., None]
        px = cos[..., None] * dx + sin[..., None] * dy
        py = -sin[..., None] * dx + cos[..., None] * dy
        pth = wrap_angle(ath - rth[..., None])
        dist = np.hypot(px, py)
        dist = np.where(np.isfinite(dist) & (dist <= radius), dist, np.inf)
        order = np.argsort(dist, axis=-1, kind="stable")
    for j in range(n_pedestrians):
        if agents and j < len(agents):
            sel = order[..., j:j + 1]
            present = np.isfinite(np.take_along_axis(dist, sel, -1))[..., 0]
            vals = [np.where(present, np.take_along_axis(a, sel, -1)[..., 0], np.nan)
                    for a in (px, py, pth)]
        else:
            vals = [np.full((n, G), np.nan)] * 3
        put(f"ped{j + 1}_x", vals[0])
        put(f"ped{j + 1}_y", vals[1])
        put(f"ped{j + 1}_theta", vals[2])
    poses = pd.DataFrame(out, index=pd.Index(ep["sample_id"].iloc[starts].astype(str).to_numpy(),
                                             name="sample_id"))
    poses = poses.reindex(base.index)
    return pd.concat([base, poses], axis=1).astype(float)


# --------------------------------------------------------------------------------------------
# Shared preparation
# --------------------------------------------------------------------------------------------

#: Random-Forest settings (docs/evaluation.md "Random-Forest baseline" says why).
RF_PARAMS: Mapping[str, Any] = MappingProxyType({
    "n_estimators": 50, "max_features": "sqrt", "min_samples_leaf": 3, "max_samples": 0.3,
    "random_state": 0, "n_jobs": 1,
})


@dataclass(frozen=True)
class _Settings:
    structure: Any
    estimator: str
    equivalent_sample_size: float
    random_state: int
    n_init: int
    rf_params: Mapping[str, Any] | None
    keep_models: bool = False
    zero_division: str = "zero"


def _check_settings(structure, estimator, equivalent_sample_size, random_state, n_init,
                    rf_params, keep_models=False, zero_division="zero") -> _Settings:
    from .cbn import DEFAULT_STRUCTURE, CBN, as_structure

    structure = DEFAULT_STRUCTURE if structure is None else as_structure(structure)
    CBN(structure, estimator, equivalent_sample_size)._check_params()  # raises ConfigError
    if isinstance(random_state, bool) or not isinstance(random_state, (int, np.integer)):
        raise ConfigError(f"random_state must be an int for evaluation (every fold must use "
                          f"the same k-means seeds), got {random_state!r}; e.g. 0")
    if isinstance(n_init, bool) or not isinstance(n_init, (int, np.integer)) or n_init < 1:
        raise ConfigError(f"n_init must be a positive integer, got {n_init!r}; e.g. 10")
    if rf_params is not None:
        rf_params = MappingProxyType({**RF_PARAMS, **dict(rf_params)})
    return _Settings(structure, str(estimator).lower(), float(equivalent_sample_size),
                     int(random_state), int(n_init), rf_params, bool(keep_models),
                     _check_zero_division(zero_division))


def _check_jobs(n_jobs) -> int:
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, (int, np.integer)) or n_jobs == 0 \
            or n_jobs < -1:
        raise ConfigError(f"jobs must be a positive integer (or -1 for every core), got "
                          f"{n_jobs!r}; e.g. --jobs 2")
    return int(n_jobs)


def _features_of(data, n_steps: int = 8):
    """(bundle or None, Features) from a Bundle or a Features object."""
    from .features import Features, compute_features

    if isinstance(data, Features):
        return None, data
    if hasattr(data, "episodes") and hasattr(data, "meta"):
        return data, compute_features(data, n_steps=n_steps)
    raise ConfigError(f"expected a Bundle (causalnav.load_bundle) or Features, got "
                      f"{type(data).__name__}")


def _rated(features) -> np.ndarray:
    """Samples with both ratings: the only ones any model is fitted on."""
    return ~np.isnan(features.outcomes["competence"]) & ~np.isnan(features.outcomes["intention"])


def _check_participants(features, minimum: int) -> np.ndarray:
    rated = _rated(features)
    pids = np.unique(features.participant_ids[rated]).astype(str)
    if len(pids) < minimum:
        raise ConfigError(f"the data has {len(pids)} participant(s) with rated samples; this "
                          f"protocol needs at least {minimum} (it holds participants out). "
                          "Use a bundle with more participants")
    return pids


def _progress(total: int, desc: str, progress: bool | None):
    from tqdm.auto import tqdm

    # disable=None: on only when stderr is a terminal; True/False force it.
    return tqdm(total=total, desc=desc, file=sys.stderr, leave=False, dynamic_ncols=True,
                disable=None if progress is None else not progress)


def _parallel(tasks: list, n_jobs: int, bar) -> list:
    """Run joblib ``delayed`` tasks, updating ``bar`` as they finish; results in order."""
    from joblib import Parallel

    if n_jobs == 1 or len(tasks) <= 1:
        results = []
        for t in tasks:
            fn, args, kwargs = t
            results.append(fn(*args, **kwargs))
            bar.update(1)
        return results
    results = []
    for r in Parallel(n_jobs=n_jobs, return_as="generator")(tasks):
        results.append(r)
        bar.update(1)
    return results


# --------------------------------------------------------------------------------------------
# LOPO
# --------------------------------------------------------------------------------------------

def _fit_fold(features, train_idx: np.ndarray, bins: Mapping[str, int] | None,
              settings: _Settings):
    """Discretizer and CBN fitted on ``features[train_idx]`` only (rated rows)."""
    from .cbn import CBN
    from .discretize import Discretizer

    train = features.subset(train_idx)
    disc = Discretizer(bins=dict(bins) if bins else None, random_state=settings.random_state,
                       n_init=settings.n_init).fit(train)
    cbn = CBN(settings.structure, settings.estimator,
              settings.equivalent_sample_size).fit(disc.transform(train), disc.cardinality_)
    return disc, cbn


def _lopo_fold(features, nav: np.ndarray | None, pid: str, train_idx: np.ndarray,
               test_idx: np.ndarray, bins, settings: _Settings) -> dict:
    t0 = time.perf_counter()
    disc, cbn = _fit_fold(features, train_idx, bins, settings)
    codes = disc.transform(features.subset(test_idx))
    out: dict[str, Any] = {"pid": pid, "cbn": {t: cbn.predict_proba(codes, t) for t in TARGETS}}
    out["t_cbn"] = time.perf_counter() - t0
    forests = {}
    if nav is not None:
        from sklearn.ensemble import RandomForestClassifier

        t0 = time.perf_counter()
        out["rf"] = {}
        for target in TARGETS:
            y = features.outcomes[target][train_idx].astype(np.int64)
            rf = RandomForestClassifier(**settings.rf_params).fit(nav[train_idx], y)
            proba = rf.predict_proba(nav[test_idx])
            p1 = proba[:, list(rf.classes_).index(1)] if 1 in rf.classes_ else \
                np.zeros(len(test_idx))
            out["rf"][target] = (p1, rf.predict(nav[test_idx]).astype(np.int64))
            forests[target] = rf
        out["t_rf"] = time.perf_counter() - t0
    if settings.keep_models:
        out["model"] = FoldModel(pid, MappingProxyType(dict(disc.bins_)), disc, cbn,
                                 MappingProxyType(forests) if nav is not None else None,
                                 features.sample_ids[train_idx])
    return out


def _run_lopo(features, nav: np.ndarray | None, fold_bins: Mapping[str, Mapping[str, int]],
              settings: _Settings, n_jobs: int, progress) -> tuple[dict, list, dict, list]:
    """LeaveOneGroupOut over participants; per-target MethodScores."""
    from joblib import delayed
    from sklearn.model_selection import LeaveOneGroupOut

    evaluable = ~np.isnan(features.outcomes["competence"]) | \
        ~np.isnan(features.outcomes["intention"])
    idx = np.flatnonzero(evaluable)
    groups = features.participant_ids[idx].astype(str)
    rated = _rated(features)
    tasks, order = [], []
    for tr, te in LeaveOneGroupOut().split(idx, groups=groups):
        pid = str(groups[te[0]])
        train_idx = idx[tr][rated[idx[tr]]]
        test_idx = idx[te]
        order.append(pid)
        tasks.append(delayed(_lopo_fold)(features, nav, pid, train_idx, test_idx,
                                         fold_bins[pid], settings))
    bar = _progress(len(tasks), "LOPO folds", progress)
    try:
        results = _parallel(tasks, n_jobs, bar)
    finally:
        bar.close()
    timing = {"lopo_cbn_cpu": float(sum(r["t_cbn"] for r in results)),
              "lopo_rf_cpu": float(sum(r.get("t_rf", 0.0) for r in results))}
    scores: dict[tuple[str, str], MethodScores] = {}
    test_sets = {pid: idx[groups == pid] for pid in order}
    methods = ["cbn"] + (["rf"] if nav is not None else [])
    for target in TARGETS:
        y_all = features.outcomes[target]
        for method in methods:
            ids, pids, yt, yp, pr = [], [], [], [], []
            for r in results:
                te = test_sets[r["pid"]]
                if method == "cbn":
                    p = r["cbn"][target]
                    label = (p >= 0.5).astype(np.int64)
                else:
                    p, label = r["rf"][target]
                keep = ~np.isnan(y_all[te])
                ids.append(features.sample_ids[te][keep])
                pids.append(np.full(int(keep.sum()), r["pid"], dtype=object))
                yt.append(y_all[te][keep].astype(np.int64))
                yp.append(label[keep])
                pr.append(np.asarray(p, dtype=float)[keep])
            cat = (lambda a: np.concatenate(a) if a else np.zeros(0))
            scores[(target, method)] = _method_scores(
                method, target, cat(pids).astype(str), cat(ids), cat(yt).astype(np.int64),
                cat(yp).astype(np.int64), cat(pr), order, fold_bins, settings.zero_division)
    models = [r["model"] for r in results if "model" in r]
    return scores, models, timing, order


def evaluate_lopo(data, *, bins: Mapping[str, int] | None = None, baseline: str | None = "rf",
                  structure=None, estimator: str = "mle", equivalent_sample_size: float = 10.0,
                  n_init: int = 10, random_state: int = 0, n_steps: int = 8,
                  rf_params: Mapping[str, Any] | None = None, n_jobs: int = 1,
                  progress: bool | None = None, keep_models: bool = False,
                  zero_division: str = "zero") -> EvaluationResult:
    """Leave-one-participant-out CV of the CBN (and the RF baseline), paper Tbl. 2.

    Parameters
    ----------
    data : Bundle or Features
        The RF baseline needs a Bundle (raw poses); with Features use ``baseline=None``.
    bins : mapping of str to int, optional
        Λ per variable (Discretizer defaults: the paper's 4 / 4 / 11 / 10, and 4).
    baseline : {"rf", None}
    structure, estimator, equivalent_sample_size
        The CBN (default structure, MLE).
    n_init : int
        k-means restarts per series variable (the Discretizer's default, 10).
    random_state : int
        Seeds k-means (the same seeds in every fold) and the forest.
    n_steps : int
        K of the feature grid.
    rf_params : mapping, optional
        Overrides of :data:`RF_PARAMS`.
    n_jobs : int
        Folds in parallel (joblib); -1 = every core.
    progress : bool or None
        Progress bar on stderr; None = only when stderr is a terminal.
    keep_models : bool
        Keep every fold's fitted discretizer, CBN and forests in ``fold_models``.
    zero_division : {"zero", "exclude"}
        A metric with a zero denominator scores 0 (scikit-learn's ``zero_division=0``,
        default) or is left out of the summaries (``"exclude"``). The report gives the
        summaries under the other policy too.

    Returns
    -------
    EvaluationResult
        ``protocol="lopo"``.
    """
    t_start = time.perf_counter()
    bundle, features = _features_of(data, n_steps)
    return _evaluate_with_bins(bundle, features, "lopo", bins, None, baseline, structure,
                               estimator, equivalent_sample_size, n_init, random_state,
                               rf_params, n_jobs, progress, keep_models,
                               {"features": time.perf_counter() - t_start}, t_start,
                               zero_division=zero_division)


def _check_baseline(baseline, bundle):
    if baseline in (None, "none", False):
        return None
    if baseline != "rf":
        raise ConfigError(f"baseline {baseline!r} is not known; expected 'rf' or 'none'")
    if bundle is None:
        raise ConfigError("the RF baseline needs the raw poses: pass a Bundle (not Features), "
                          "or baseline=None")
    return "rf"


def _evaluate_with_bins(bundle, features, protocol, bins, selection, baseline, structure,
                        estimator, ess, n_init, random_state, rf_params, n_jobs, progress,
                        keep_models, timing, t_start, fold_bins=None,
                        zero_division="zero") -> EvaluationResult:
    from .discretize import DEFAULT_BINS

    baseline = _check_baseline(baseline, bundle)
    settings = _check_settings(structure, estimator, ess, random_state, n_init,
                               (rf_params or {}) if baseline else None, keep_models,
                               zero_division)
    n_jobs = _check_jobs(n_jobs)
    _check_participants(features, 2)
    full_bins = {**DEFAULT_BINS, **dict(bins or {})}
    evaluable = ~np.isnan(features.outcomes["competence"]) | \
        ~np.isnan(features.outcomes["intention"])
    fold_bins = {str(p): (fold_bins or {}).get(str(p), full_bins)
                 for p in np.unique(features.participant_ids[evaluable].astype(str))}
    nav = None
    if baseline:
        t0 = time.perf_counter()
        nav = navigation_features(bundle, features).to_numpy(dtype=float)
        timing["rf_features"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    scores, models, cpu, order = _run_lopo(features, nav, fold_bins, settings, n_jobs,
                                           progress)
    timing["lopo"] = time.perf_counter() - t0
    timing.update(cpu)
    timing["total"] = time.perf_counter() - t_start
    config = {"structure": settings.structure.to_text(), "estimator": settings.estimator,
              "equivalent_sample_size": settings.equivalent_sample_size,
              "random_state": settings.random_state, "n_init": settings.n_init,
              "n_steps": features.n_steps, "baseline": baseline,
              "rf_params": dict(settings.rf_params) if settings.rf_params else None,
              "zero_division": settings.zero_division,
              "n_jobs": n_jobs, "joblib_backend": _active_backend(), "machine": machine_info()}
    return EvaluationResult(
        protocol=protocol, bins=MappingProxyType(full_bins),
        scores=MappingProxyType(scores),
        participants=tuple(order),
        n_samples=int(_rated(features).sum()), timing=MappingProxyType(timing),
        config=MappingProxyType(config), selection=selection,
        fold_bins=MappingProxyType({p: MappingProxyType(dict(b))
                                    for p, b in fold_bins.items()}),
        fold_models=tuple(models))


def _active_backend() -> str:
    """Name of the joblib backend that ``n_jobs != 1`` runs on (e.g. ``dask``)."""
    from joblib.parallel import get_active_backend

    backend = type(get_active_backend()[0]).__name__
    return {"LokyBackend": "loky", "DaskDistributedBackend": "dask"}.get(backend, backend)


#: Where ``evaluate --backend`` runs the folds and training sets (:func:`dask_backend`).
BACKENDS = ("loky", "dask")


@contextlib.contextmanager
def dask_backend(scheduler: str = "local", n_workers: int = 2):
    """Run causalnav's parallel work (LOPO folds, Λ-search training sets) on Dask.

    Inside the ``with`` block joblib's ``dask`` backend is active, so every evaluation
    function called with ``n_jobs != 1`` (``-1``: every worker thread of the cluster) sends
    its tasks to the cluster's workers; results are the same as ``n_jobs=1``.

    Parameters
    ----------
    scheduler : str
        ``"local"``: start a ``dask.distributed.LocalCluster`` of ``n_workers`` worker
        processes (one thread each) on this machine, closed on exit. Otherwise the address
        of a running scheduler, e.g. ``"tcp://10.0.0.5:8786"`` (``dask scheduler`` on one
        machine, ``dask worker tcp://10.0.0.5:8786`` on each worker machine; the workers
        need causalnav and its requirements installed).
    n_workers : int
        Workers of the local cluster (ignored for an address).

    Yields
    ------
    dask.distributed.Client

    Raises
    ------
    ConfigError
        Dask is not installed (``pip install .[dask]``), the address is malformed, or no
        scheduler answers there.
    """
    try:
        import joblib
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("the dask backend needs dask and distributed, which are optional: "
                          "pip install '.[dask]' (or pip install dask==2026.8.0 "
                          "distributed==2026.8.0)") from None
    if not isinstance(scheduler, str) or not scheduler:
        raise ConfigError(f"scheduler={scheduler!r}: expected 'local' or an address such as "
                          "tcp://host:8786")
    if isinstance(n_workers, bool) or not isinstance(n_workers, (int, np.integer)) \
            or n_workers < 1:
        raise ConfigError(f"n_workers={n_workers!r}: expected a positive integer")
    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=int(n_workers), threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        if "://" not in scheduler and ":" not in scheduler:
            raise ConfigError(f"scheduler {scheduler!r} is not an address; expected 'local' "
                              "or e.g. tcp://host:8786")
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as err:
            raise ConfigError(f"no Dask scheduler answered at {scheduler!r} ({err}); start "
                              "one ('dask scheduler', then 'dask worker ADDRESS' per machine) "
                              "or use --scheduler local") from None
    try:
        with joblib.parallel_backend("dask"):
            yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def machine_info() -> dict:
    """The machine a timing was measured on."""
    import joblib

    return {"python": platform.python_version(), "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(), "joblib_cpu_count": joblib.cpu_count()}


# --------------------------------------------------------------------------------------------
# The Λ search: every (test, validation) split x every configuration, vectorised
# --------------------------------------------------------------------------------------------
#
# Cost model (docs/evaluation.md). Ordered splits (t, v) and (v, t) train on the same 58
# participants, so each unordered pair {a, b} is one training set scored on a and on b
# (1,770 training sets for 60 participants). Per training set:
#   * k-means once per Λ of each series variable (11 + 11 + 1 fits) and quantile edges per
#     Λ of each scalar (5 + 5) -- exactly the Discretizer's own functions and seeds;
#   * with every sample observed, P(c | evidence) only involves the CPDs of competence,
#     intention (parents I, T, R, P) and human_pos_change (parents c, n, P); the other CPDs
#     cancel. So per configuration only the joint counts N(u, c, n) over the parent
#     configuration u = (I, T, R, P) are needed, and the human table depends on Λ_P alone;
#   * for each (Λ_R, Λ_P) pair, ONE bincount counts N(u, c, n) for all 25 (Λ_I, Λ_T)
#     combinations at once (each combination gets its own offset in one flat array); the
#     competence and intention counts are its marginals (additivity over n resp. c).
# Counts are NOT additive across splits: every split refits the discretizer, so a sample's
# interval can differ between splits (subtracting held-out counts from full-data counts
# would leak the held-out participants into the intervals).
# The arithmetic below repeats CBN.fit / CBN.predict_proba operation by operation, so the
# probabilities are bit-identical to a plain Discretizer + CBN refit (tests check this).


@dataclass(frozen=True, eq=False)
class _SearchData:
    """The arrays the search kernel needs (rated samples only), cheap to send to workers."""

    series: Mapping[str, np.ndarray]
    scalars: Mapping[str, np.ndarray]
    y: np.ndarray          # (n, 2) int, competence / intention
    groups: np.ndarray     # (n,) int participant index
    distinct: Mapping[str, int]  # distinct series per series variable, all samples


def _search_data(features) -> tuple[_SearchData, tuple[str, ...]]:
    from .features import SERIES_VARIABLES

    rated = _rated(features)
    pids, groups = np.unique(features.participant_ids[rated].astype(str), return_inverse=True)
    series = {v: np.ascontiguousarray(features.series[v][rated]) for v in SERIES_VARIABLES}
    data = _SearchData(
        series=series,
        scalars={v: np.ascontiguousarray(features.scalars[v][rated]) for v in _SCALAR_VARS},
        y=np.column_stack([features.outcomes[t][rated] for t in TARGETS]).astype(np.int64),
        groups=groups.astype(np.int64),
        distinct={v: int(len(np.unique(x, axis=0))) for v, x in series.items()})
    return data, tuple(str(p) for p in pids)


def _series_seeds(random_state: int) -> dict[str, int]:
    """The k-means seed of each series variable, drawn exactly as ``Discretizer.fit`` does."""
    from ._random import check_random_state, derive_seed
    from .features import SERIES_VARIABLES

    rng = check_random_state(random_state)
    return {var: derive_seed(rng) for var in SERIES_VARIABLES}


def _f1_rows(pred: np.ndarray, pos: np.ndarray, neg: np.ndarray) -> np.ndarray:
    """F1 per (configuration, participant): pred (J, n) bool; pos, neg (n, G) 0/1 masks of
    the high / low rated samples of each participant. NaN where 2 tp + fp + fn = 0."""
    p = pred.astype(np.float64)
    tp = p @ pos
    fp = p @ neg
    fn = pos.sum(axis=0) - tp
    den = 2 * tp + fp + fn
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, 2 * tp / den, np.nan)


def _search_codes(data: _SearchData, train: np.ndarray, var: str, ks: Sequence[int],
                  seeds: Mapping[str, int], n_init: int,
                  refit: bool = False) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Codes of series variable ``var`` for every Λ in ``ks`` when k-means is fitted on the
    ``train`` rows: ``{k: (codes of train rows, codes of the other rows)}``.

    The centroids equal ``Discretizer.fit``'s k-means bit for bit (``_KMeansData``) and the
    codes equal ``Discretizer.transform``'s (``_nearest_checked``); tests check both.
    ``refit=True`` does it the plain way instead -- one ``KMeans.fit`` per Λ and
    ``_nearest`` (the Discretizer's own functions), the baseline benchmarks compare with.
    """
    from .discretize import _KMeansData, _kmeans_ordered, _nearest, _nearest_checked

    X = data.series[var]
    Xtr = X[train]
    n_val = int(len(X) - len(Xtr))
    # distinct(train) >= distinct(all) - n_val: count exactly only when that bound fails
    if data.distinct[var] - n_val < max(ks):
        distinct = len(np.unique(Xtr, axis=0))
        if max(ks) > distinct:
            raise ConfigError(f"Λ={max(ks)} clusters for {var!r} but a training split has "
                              f"only {distinct} distinct series; shrink the grid")
    out = {}
    if refit:
        for k in ks:
            codes = _nearest(X, _kmeans_ordered(Xtr, k, seeds[var], n_init))
            out[int(k)] = (codes[train], codes[~train])
        return out
    centroids = _KMeansData(Xtr).centroids_many(ks, seeds[var], n_init)
    x_norms = (X ** 2).sum(axis=1)
    for k in ks:
        codes = _nearest_checked(X, centroids[k], x_norms)
        out[int(k)] = (codes[train], codes[~train])
    return out


def _pair_scores(data: _SearchData, pair: tuple[int, int], grid: BinGrid, estimator: str,
                 ess: float, n_init: int, seeds: Mapping[str, int],
                 refit: bool = False) -> np.ndarray:
    """Validation F1 of every configuration for the training set "all but ``pair``".

    Returns
    -------
    ndarray of shape (2 targets, 2 validation participants (pair order), n_configurations)
        NaN where F1 is undefined (no high rating and no high prediction).
    """
    from .cbn import _estimate
    from .discretize import _bin, _quantile_edges

    a, b = pair
    train = (data.groups != a) & (data.groups != b)
    val = ~train
    member = np.column_stack([data.groups[val] == a, data.groups[val] == b]).astype(float)
    y_tr, y_val = data.y[train], data.y[val]
    c_tr, n_tr = y_tr[:, 0], y_tr[:, 1]
    n_train, n_val = int(train.sum()), int(val.sum())
    pos_neg = [(member * (y_val[:, ti] == 1)[:, None], member * (y_val[:, ti] == 0)[:, None])
               for ti in range(2)]

    def scalar_codes(var, ks):
        x = data.scalars[var]
        out = {}
        for k in ks:
            if k > n_train:
                raise ConfigError(f"Λ={k} quantile bins for {var!r} but a training split has "
                                  f"only {n_train} samples; shrink the grid")
            e, _ = _quantile_edges(x[train], k, var)
            out[k] = (_bin(x[train], e), _bin(x[val], e), len(e) - 1)
        return out

    rot = _search_codes(data, train, "robot_rotation_change", grid.rotation, seeds, n_init,
                        refit)
    pos = _search_codes(data, train, "robot_pos_change", grid.position, seeds, n_init, refit)
    hum = _search_codes(data, train, "human_pos_change", grid.human, seeds, n_init, refit)
    ini = scalar_codes("initial_robot_rotation", grid.initial)
    tot = scalar_codes("total_robot_rotation", grid.total)

    # The 25 (or |initial| x |total|) (Λ_I, Λ_T) combinations, stacked: combination j's
    # parent index (i * |T| + t) lives at offset start_it[j] of a flat (I, T) axis.
    combos = list(itertools.product(grid.initial, grid.total))
    q_it = np.array([ini[i][2] * tot[t][2] for i, t in combos], dtype=np.int64)   # (J,)
    start_it = np.concatenate([[0], np.cumsum(q_it)[:-1]])
    base_tr = 4 * np.stack([s + ini[i][0] * tot[t][2] + tot[t][0]                # (J, n_tr)
                            for s, (i, t) in zip(start_it, combos)])
    base_val = 4 * np.stack([s + ini[i][1] * tot[t][2] + tot[t][1]               # (J, n_val)
                             for s, (i, t) in zip(start_it, combos)])
    cn_tr = c_tr * 2 + n_tr
    Q = int(q_it.sum())
    n_h, n_r, n_j = len(grid.human), len(grid.rotation), len(combos)
    kR = np.array(grid.rotation, dtype=np.int64)
    r_tr = np.stack([rot[k][0] for k in grid.rotation])                          # (R, n_tr)
    r_val = np.stack([rot[k][1] for k in grid.rotation])                         # (R, n_val)
    out = np.full((2, 2, n_j, n_r, len(grid.position), n_h), np.nan)
    if estimator != "mle":
        # CBN: counts + ess / counts.size, counts.size = 2 * q (q = I*T*R*P parent configs).
        q_cells = q_it[None, :] * kR[:, None]                                     # (R, J) / kP

    for jp, kP in enumerate(grid.position):
        p_tr, p_val = pos[kP]
        # human_pos_change | competence, intention, robot_pos_change (parents in edge order),
        # one table per Λ_H: g[c][n] has shape (H, 1, 1, n_val)
        gs = []
        for kH in grid.human:
            h_tr, h_val = hum[kH]
            dims = (kH, 2, 2, kP)
            hc = np.bincount(np.ravel_multi_index((h_tr, c_tr, n_tr, p_tr), dims),
                             minlength=math.prod(dims)).reshape(dims)
            th = _estimate(hc, estimator, ess)
            gs.append([[th[h_val, c, n, p_val] for n in (0, 1)] for c in (0, 1)])
        g = [[np.stack([gh[c][n] for gh in gs])[:, None, None, :] for n in (0, 1)]
             for c in (0, 1)]
        # Counts N(u, c, n) of every (Λ_I, Λ_T) at once, one flat array per Λ_R: u = (r, p, it)
        # sits at ((r * kP + p) * Q + it) * 4 + (c, n), so a key is one sum of two
        # precomputed parts. One bincount per Λ_R keeps its keys in cache (twice as fast as
        # one bincount for every Λ_R at once).
        rp_tr = 4 * Q * (r_tr * kP + p_tr[None, :]) + cn_tr[None, :]              # (R, n_tr)
        rp_val = 4 * Q * (r_val * kP + p_val[None, :])                             # (R, n_val)
        quad = np.arange(4)
        jv = np.empty((4, n_r, n_j, n_val), dtype=np.int64)  # (c, n) = 00 01 10 11 first
        for jr in range(n_r):
            joint = np.bincount((base_tr + rp_tr[jr]).ravel(), minlength=4 * Q * int(kR[jr]) * kP)
            # only the parent configurations of validation samples are ever looked up
            jv[:, jr] = np.moveaxis(joint[(base_val + rp_val[jr])[..., None] + quad], -1, 0)
        theta = {}
        # marginal counts (exact integers): competence sums out n, intention sums out c
        for name, (c0, c1) in (("c", (jv[0] + jv[1], jv[2] + jv[3])),
                               ("n", (jv[0] + jv[2], jv[1] + jv[3]))):
            c0, c1 = c0.astype(np.float64), c1.astype(np.float64)
            if estimator == "mle":
                unseen = (c0 + c1) == 0
                c0 = np.where(unseen, 1.0, c0)
                c1 = np.where(unseen, 1.0, c1)
            else:
                alpha = np.array([[ess / int(2 * q * kP) for q in row]
                                  for row in q_cells])[:, :, None]
                c0, c1 = c0 + alpha, c1 + alpha
            total = c0 + c1
            theta[name] = (c0 / total, c1 / total)
        C0, C1 = theta["c"]
        N0, N1 = theta["n"]
        # CBN._posterior: states (c, n) in product order; weight = ((1*P(c))*P(n))*P(h|..),
        # den = ((w00 + w01) + w10) + w11; label 1 when num / den >= 0.5, compared here as
        # num >= 0.5 * den (the same for positive floats: rounding the quotient cannot cross
        # 0.5, and halving is exact).
        o00, o01, o10, o11 = C0 * N0, C0 * N1, C1 * N0, C1 * N1                      # (R, J, n_val)
        preds = np.empty((2, n_h, n_r, n_j, n_val), dtype=bool)
        half_own = None
        for jh in range(n_h):  # one Λ_H at a time: (R, J, n_val) arrays stay in cache
            w00, w01 = o00 * g[0][0][jh], o01 * g[0][1][jh]
            w10, w11 = o10 * g[1][0][jh], o11 * g[1][1][jh]
            half = 0.5 * (((w00 + w01) + w10) + w11)
            np.greater_equal(w10 + w11, half, out=preds[0, jh])
            np.greater_equal(w01 + w11, half, out=preds[1, jh])
            if half.min() <= 0:  # evidence impossible under MLE: P(y | parents) there
                if half_own is None:
                    half_own = 0.5 * (((o00 + o01) + o10) + o11)
                impossible = half <= 0
                for ti, own in enumerate(((o10 + o11), (o01 + o11))):
                    preds[ti, jh][impossible] = (own >= half_own)[impossible]
        for ti, pred in enumerate(preds):
            f1 = _f1_rows(pred.reshape(-1, n_val), *pos_neg[ti])                      # (H*R*J, 2)
            out[ti, :, :, :, jp, :] = f1.reshape(n_h, n_r, n_j, 2).transpose(3, 2, 1, 0)
    # (target, participant, I*T combos, R, P, H) -> configuration order (I, T, R, P, H)
    return out.reshape(2, 2, -1)


def _pair_batch(data, pairs, grid, estimator, ess, n_init, seeds, refit=False) -> list:
    from .discretize import _single_thread

    # One thread, as Discretizer.fit runs k-means; entered once per batch (cheap).
    with _single_thread():
        return [(pair, _pair_scores(data, pair, grid, estimator, ess, n_init, seeds, refit))
                for pair in pairs]


def _split_val_f1_reference(features, test_pid: str, val_pid: str, bins: Mapping[str, int],
                            structure=None, estimator="mle", equivalent_sample_size=10.0,
                            n_init: int = 1, random_state: int = 0,
                            pgmpy: bool = False) -> tuple[float, float]:
    """Validation F1 of one (test, validation) split and one Λ the straightforward way:
    Discretizer + CBN fitted on every other participant (pgmpy's fit and
    VariableElimination with ``pgmpy=True``). The reference the search is tested against."""
    settings = _check_settings(structure, estimator, equivalent_sample_size, random_state,
                               n_init, None)
    pids = features.participant_ids.astype(str)
    rated = _rated(features)
    train_idx = np.flatnonzero(rated & (pids != test_pid) & (pids != val_pid))
    val_idx = np.flatnonzero(rated & (pids == val_pid))
    disc, cbn = _fit_fold(features, train_idx, bins, settings)
    if pgmpy:
        from .cbn import CBN

        train = features.subset(train_idx)
        cbn = CBN(settings.structure, settings.estimator,
                  settings.equivalent_sample_size).fit_pgmpy(disc.transform(train),
                                                              disc.cardinality_)
    codes = disc.transform(features.subset(val_idx))
    f1 = []
    for target in TARGETS:
        p = cbn.predict_proba_pgmpy(codes, target) if pgmpy else cbn.predict_proba(codes, target)
        y = features.outcomes[target][val_idx].astype(np.int64)
        f1.append(binary_scores(y, (p >= 0.5).astype(np.int64), "exclude")["f1"])
    return f1[0], f1[1]


def search_bins(data, grid: BinGrid | str = "paper", *, select_on: str = "mean",
                estimator: str = "mle", equivalent_sample_size: float = 10.0,
                structure=None, n_init: int = 1, random_state: int = 0, n_steps: int = 8,
                n_jobs: int = 1, pairs: Sequence[tuple[str, str]] | None = None,
                progress: bool | None = None, zero_division: str = "zero",
                keep_splits: bool | None = None) -> BinSelection:
    """Validation F1 of every Λ configuration on every (test, validation) split.

    For P participants there are P (P - 1) ordered splits; the training set of (t, v) is
    every other participant's rated samples, on which the Discretizer (k-means with
    ``n_init`` restarts and the Discretizer's own seeds; quantile edges) and the CBN are
    fitted for each configuration; F1 is measured on v. The result supports the paper's
    selection (best mean over all splits) and the strict nested one (per test participant).

    Parameters
    ----------
    data : Bundle or Features
    grid : BinGrid or {"paper", "paper-human4", "quick"}
    select_on : {"mean", "competence", "intention"}
        Criterion: the average of both targets' mean validation F1 (one Λ serves both
        outcomes of the network), or one target's.
    estimator, equivalent_sample_size, structure
        The CBN. The vectorised path needs the default structure.
    n_init : int
        k-means restarts during the search (default 1: the cost is dominated by k-means).
    random_state : int
    n_jobs : int
        Training sets in parallel (joblib; any joblib backend -- e.g. inside
        :func:`dask_backend` -- distributes them). Results do not depend on it.
    pairs : sequence of (participant, participant), optional
        Only these unordered pairs (each gives two ordered splits); default every pair.
        Benchmarks time a subset and extrapolate.
    progress : bool or None
        Progress bar on stderr; None = only when stderr is a terminal.
    zero_division : {"zero", "exclude"}
        An undefined validation F1 counts as 0 in the criterion (default) or is left out.
    keep_splits : bool or None
        Keep every split's F1 in ``BinSelection.val_f1``; None = when it takes at most
        64 MB.

    Returns
    -------
    BinSelection
        Per test participant and configuration, the sum and count of the validation F1.
    """
    from joblib import delayed

    from .cbn import DEFAULT_STRUCTURE, as_structure

    t0 = time.perf_counter()
    grid = _as_grid(grid)
    if select_on not in ("mean", *TARGETS):
        raise ConfigError(f"select_on={select_on!r}: expected 'mean', 'competence' or "
                          "'intention'")
    settings = _check_settings(structure, estimator, equivalent_sample_size, random_state,
                               n_init, None, zero_division=zero_division)
    if as_structure(settings.structure).edges != DEFAULT_STRUCTURE.edges:
        raise ConfigError("the Λ search's vectorised path supports the default structure only; "
                          "evaluate a custom structure with protocol 'lopo' and explicit bins")
    n_jobs = _check_jobs(n_jobs)
    _, features = _features_of(data, n_steps)
    _check_participants(features, 3)
    sdata, pids = _search_data(features)
    index = {p: i for i, p in enumerate(pids)}
    if pairs is None:
        todo = list(itertools.combinations(range(len(pids)), 2))
    else:
        try:
            todo = sorted({tuple(sorted((index[str(a)], index[str(b)]))) for a, b in pairs})
        except KeyError as err:
            raise ConfigError(f"pairs name participant {err.args[0]!r}, which has no rated "
                              f"samples; expected ids such as {pids[0]!r}") from None
        if any(a == b for a, b in todo):
            raise ConfigError("a pair must name two different participants")
    seeds = _series_seeds(settings.random_state)
    per_task = max(1, min(8, len(todo) // max(1, 8 * abs(n_jobs))))
    chunks = [todo[i:i + per_task] for i in range(0, len(todo), per_task)]
    tasks = [delayed(_pair_batch)(sdata, chunk, grid, settings.estimator,
                                  settings.equivalent_sample_size, settings.n_init, seeds)
             for chunk in chunks]
    P = len(pids)
    if keep_splits is None:
        keep_splits = 2 * P * P * grid.size * 8 <= 64 * 2**20
    val_f1 = np.full((2, P, P, grid.size), np.nan) if keep_splits else None
    f1_sum = np.zeros((2, P, grid.size))
    n_defined = np.zeros((2, P, grid.size), dtype=np.int32)
    n_computed = np.zeros(P, dtype=np.int64)
    bar = _progress(len(todo), f"Λ search ({grid.size} configurations)", progress)
    try:
        from joblib import Parallel

        # In pair order whatever n_jobs is, so the float sums (and the selection) are the same.
        runner = (map(lambda t: t[0](*t[1], **t[2]), tasks) if n_jobs == 1 or len(tasks) <= 1
                  else Parallel(n_jobs=n_jobs, return_as="generator")(tasks))
        for batch in runner:
            for (a, b), f1 in batch:
                for t, v, col in ((b, a, 0), (a, b, 1)):  # (test, validation, column)
                    f = f1[:, col]
                    ok = ~np.isnan(f)
                    f1_sum[:, t] += np.where(ok, f, 0.0)
                    n_defined[:, t] += ok
                    n_computed[t] += 1
                    if val_f1 is not None:
                        val_f1[:, t, v] = f
            bar.update(len(batch))
    finally:
        bar.close()
    return BinSelection(grid=grid, participants=pids, f1_sum=f1_sum, n_defined=n_defined,
                        n_computed=n_computed, select_on=select_on, n_splits=2 * len(todo),
                        seconds=time.perf_counter() - t0,
                        zero_division=settings.zero_division, val_f1=val_f1)


def evaluate_paper_protocol(data, *, grid: BinGrid | str = "paper", nested: bool = False,
                            select_on: str = "mean", baseline: str | None = "rf",
                            structure=None, estimator: str = "mle",
                            equivalent_sample_size: float = 10.0, search_n_init: int = 1,
                            n_init: int = 10, random_state: int = 0, n_steps: int = 8,
                            rf_params: Mapping[str, Any] | None = None, n_jobs: int = 1,
                            progress: bool | None = None, keep_models: bool = False,
                            zero_division: str = "zero",
                            selection: "BinSelection | None" = None) -> EvaluationResult:
    """The paper's protocol: select Λ on (test, validation) splits, then LOPO with it.

    ``nested=False`` (protocol ``"paper"``): Λ with the best mean validation F1 over all
    P (P - 1) splits, then one LOPO with that Λ (as the paper; the selection has seen every
    participant as a validation participant, so its LOPO is slightly optimistic).
    ``nested=True`` (protocol ``"nested"``): for each outer test participant t, Λ_t is the
    best mean over the splits (t, v) only -- t's data never enters its own selection -- and
    fold t of the LOPO uses Λ_t. Both come from one :func:`search_bins` table.

    Parameters are those of :func:`search_bins` and :func:`evaluate_lopo`;
    ``search_n_init`` is the k-means restarts during the search, ``n_init`` in the final
    LOPO (where it matches ``train``). ``selection``: a :func:`search_bins` result on the
    same data to select from instead of searching again (so one search serves both
    protocols); its grid, criterion and zero-division policy are used, ``grid``,
    ``select_on`` and ``search_n_init`` are then ignored.
    """
    t_start = time.perf_counter()
    bundle, features = _features_of(data, n_steps)
    _check_baseline(baseline, bundle)
    timing = {"features": time.perf_counter() - t_start}
    if selection is None:
        selection = search_bins(features, grid, select_on=select_on, estimator=estimator,
                                equivalent_sample_size=equivalent_sample_size,
                                structure=structure, n_init=search_n_init,
                                random_state=random_state, n_jobs=n_jobs, progress=progress,
                                zero_division=zero_division)
    elif not isinstance(selection, BinSelection):
        raise ConfigError(f"selection must be a search_bins result, got "
                          f"{type(selection).__name__}")
    else:
        pids = tuple(str(p) for p in np.unique(features.participant_ids[_rated(features)]))
        if tuple(selection.participants) != pids:
            raise ConfigError("selection was searched on other participants than this data's; "
                              "run search_bins on the same bundle")
        select_on, zero_division = selection.select_on, selection.zero_division
    timing["search"] = selection.seconds
    best = selection.grid.bins_of(selection.best())
    fold_bins = None
    bins = best
    if nested:
        fold_bins = {p: selection.grid.bins_of(selection.best_for_test(p))
                     for p in selection.participants}
        # the headline Λ of a nested run: the most frequent per-fold choice
        keys = [tuple(sorted(b.items())) for b in fold_bins.values()]
        bins = dict(max(set(keys), key=lambda k: (keys.count(k), -keys.index(k))))
    result = _evaluate_with_bins(bundle, features, "nested" if nested else "paper", bins,
                                 selection, baseline, structure, estimator,
                                 equivalent_sample_size, n_init, random_state, rf_params,
                                 n_jobs, progress, keep_models, timing, t_start, fold_bins,
                                 zero_division=zero_division)
    config = dict(result.config)
    config.update({"grid": selection.grid.to_dict(), "select_on": select_on,
                   "search_n_init": search_n_init})
    return replace(result, config=MappingProxyType(config))


def evaluate(data, protocol: str = "lopo", **kwargs) -> EvaluationResult:
    """Dispatch to :func:`evaluate_lopo` (``"lopo"``) or :func:`evaluate_paper_protocol`
    (``"paper"``, ``"nested"``). ``grid`` is ignored by ``"lopo"``."""
    if protocol == "lopo":
        kwargs.pop("grid", None)
        kwargs.pop("select_on", None)
        kwargs.pop("search_n_init", None)
        return evaluate_lopo(data, **kwargs)
    if protocol in ("paper", "nested"):
        return evaluate_paper_protocol(data, nested=protocol == "nested", **kwargs)
    raise ConfigError(f"protocol {protocol!r} is not known; expected one of "
                      f"{', '.join(PROTOCOLS)}")


# --------------------------------------------------------------------------------------------
# Simulated user study (paper §VI; bundles with the hidden rater only)
# --------------------------------------------------------------------------------------------

#: The two study phases: which held-out scenarios each draws from (competence, predicted low).
STUDY_PHASES = MappingProxyType({
    "H1": "the model correctly predicts low competence (rated low, predicted low)",
    "H2": "the model erroneously predicts low competence (rated high, predicted low)",
})
RANDOM_EFFECTS = ("crossed", "nested")
CONDITIONS = ("original", "counterfactual")


@dataclass(frozen=True)
class MixedModelFit:
    """Linear mixed-effects model ``rating ~ condition`` (statsmodels ``MixedLM``, REML).

    Attributes
    ----------
    random_effects : {"crossed", "nested"}
        ``crossed``: random intercepts for scenario, rater and rater x scenario, fitted as
        variance components of one all-encompassing group (statsmodels' encoding of crossed
        effects). ``nested``: the paper's wording -- scenario groups with a random intercept
        and raters nested in scenarios (a rater x scenario intercept).
    effect, se : float
        Fixed effect of the counterfactual condition (rating points) and its standard error.
    F : float
        Wald statistic ``(effect / se)^2`` -- with one fixed-effect contrast this is
        ``F(1, .)`` (= t^2); ``p`` is its asymptotic p-value (as statsmodels reports).
    variance : mapping of str to float
        Variance components and the residual variance.
    converged : bool
    n_obs : int
    """

    random_effects: str
    effect: float
    se: float
    F: float
    p: float
    intercept: float
    variance: Mapping[str, float]
    converged: bool
    n_obs: int
    warnings: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        return {"random_effects": self.random_effects, "effect": _json_float(self.effect),
                "se": _json_float(self.se), "F": _json_float(self.F), "df": [1, None],
                "p": _json_float(self.p), "intercept": _json_float(self.intercept),
                "variance": {k: _json_float(v) for k, v in self.variance.items()},
                "converged": self.converged, "n_obs": self.n_obs,
                "warnings": list(self.warnings)}


def fit_mixed_model(ratings: pd.DataFrame, random_effects: str = "crossed") -> MixedModelFit:
    """Fit ``rating ~ condition`` with scenario and rater random effects.

    Parameters
    ----------
    ratings : DataFrame
        Columns ``rating`` (1..5), ``condition`` ("original" / "counterfactual"),
        ``scenario``, ``rater``; every rater rates every scenario in both conditions.
    random_effects : {"crossed", "nested"}
        See :class:`MixedModelFit`.

    Returns
    -------
    MixedModelFit
    """
    import statsmodels.formula.api as smf

    if random_effects not in RANDOM_EFFECTS:
        raise ConfigError(f"random_effects={random_effects!r}: expected one of "
                          f"{', '.join(RANDOM_EFFECTS)}")
    df = pd.DataFrame({
        "rating": ratings["rating"].astype(float).to_numpy(),
        "cf": (ratings["condition"] == "counterfactual").astype(float).to_numpy(),
        "scenario": ratings["scenario"].astype(str).to_numpy(),
        "rater": ratings["rater"].astype(str).to_numpy(),
    })
    df["pair"] = df["rater"] + "|" + df["scenario"]
    df["all"] = 1
    caught: list[str] = []
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        if random_effects == "crossed":
            model = smf.mixedlm("rating ~ cf", df, groups="all", re_formula="0",
                                vc_formula={"scenario": "0 + C(scenario)",
                                            "rater": "0 + C(rater)",
                                            "rater_x_scenario": "0 + C(pair)"})
        else:
            model = smf.mixedlm("rating ~ cf", df, groups="scenario", re_formula="1",
                                vc_formula={"rater_in_scenario": "0 + C(rater)"})
        # Powell first: statsmodels' default (BFGS) often stops short on these variance
        # components (boundary at 0); lbfgs is the fallback statsmodels tries next.
        fit = model.fit(reml=True, method=["powell", "lbfgs"])
        caught = sorted({str(x.message).splitlines()[0] for x in w})
    effect, se = float(fit.fe_params["cf"]), float(fit.bse_fe["cf"])
    variance = {"residual": float(fit.scale)}
    for name, v in zip(model.exog_vc.names, np.atleast_1d(fit.vcomp)):
        variance[name] = float(v)
    if random_effects == "nested":
        variance["scenario"] = float(np.asarray(fit.cov_re)[0, 0])
    z = effect / se if se > 0 else float("nan")
    return MixedModelFit(random_effects, effect, se, float(z * z), float(fit.pvalues["cf"]),
                         float(fit.fe_params["Intercept"]), MappingProxyType(variance),
                         bool(fit.converged), int(len(df)), tuple(caught))


@dataclass(frozen=True, eq=False)
class StudyPhase:
    """One phase (H1 or H2) of the simulated study.

    Attributes
    ----------
    name : {"H1", "H2"}
    description : str
    scenarios : tuple of str
        The held-out sample ids shown (each solved by the counterfactual search).
    counterfactuals : tuple of dict
        Per scenario: the search solution, the model's P(competence = 1) before and after,
        collisions and notes (``Counterfactual.to_dict``).
    candidates, skipped : int
        Held-out samples in the phase's cell, and those drawn but without a solution.
    ratings : DataFrame
        ``rater, scenario, condition, rating`` (one row per rating).
    mean, se : mapping condition -> float
        Mean rating and its standard error (sample std / sqrt(n)) per condition.
    improvement_pct : float
        ``100 * (mean_cf - mean_orig) / mean_orig``.
    fit : MixedModelFit or None
        None when the phase has fewer than 2 scenarios.
    """

    name: str
    description: str
    scenarios: tuple[str, ...]
    counterfactuals: tuple[Mapping[str, Any], ...]
    candidates: int
    skipped: int
    ratings: pd.DataFrame = field(repr=False)
    mean: Mapping[str, float]
    se: Mapping[str, float]
    improvement_pct: float
    fit: MixedModelFit | None

    def to_dict(self) -> dict:
        return {
            "description": self.description, "scenarios": list(self.scenarios),
            "n_scenarios": len(self.scenarios), "candidates": self.candidates,
            "skipped_no_solution": self.skipped,
            "n_raters": int(self.ratings["rater"].nunique()) if len(self.ratings) else 0,
            "mean": {c: _json_float(self.mean[c]) for c in CONDITIONS},
            "se": {c: _json_float(self.se[c]) for c in CONDITIONS},
            "improvement_pct": _json_float(self.improvement_pct),
            "mixed_model": None if self.fit is None else self.fit.to_dict(),
            "counterfactuals": [_jsonable(c) for c in self.counterfactuals],
            "ratings": [{"rater": r.rater, "scenario": r.scenario, "condition": r.condition,
                         "rating": int(r.rating)} for r in self.ratings.itertuples()],
        }


@dataclass(frozen=True, eq=False)
class StudyResult:
    """The simulated user study: H1 and H2 phases, our simulated raters beside the paper's
    humans (``PAPER_STUDY``)."""

    phases: Mapping[str, StudyPhase]
    config: Mapping[str, Any]
    seconds: float

    def to_dict(self) -> dict:
        from . import __version__

        return {
            "kind": "simulated user study (hidden-rater model, not humans)",
            "phases": {k: p.to_dict() for k, p in self.phases.items()},
            "paper_humans": {k: {"mean": {"original": v["original"][0],
                                          "counterfactual": v["counterfactual"][0]},
                                 "se": {"original": v["original"][1],
                                        "counterfactual": v["counterfactual"][1]},
                                 "improvement_pct": v["improvement_pct"], "F": v["F"],
                                 "df": list(v["df"]), "p": v["p"]}
                             for k, v in PAPER_STUDY.items()},
            "config": _jsonable(self.config), "seconds": self.seconds,
            "causalnav_version": __version__,
        }

    def to_json(self, path: str | os.PathLike | None = None, indent: int = 1) -> str:
        text = json.dumps(self.to_dict(), indent=indent, allow_nan=False)
        if path is not None:
            write_text_atomic(path, text + "\n")
        return text

    def to_markdown(self) -> str:
        """Our simulated raters and the paper's humans, side by side (clearly labelled)."""
        lines = ["| Phase | Who | Original | Counterfactual | Improvement | F | p |",
                 "|---|---|---|---|---|---|---|"]
        for name in STUDY_PHASES:
            ph = self.phases.get(name)
            if ph is not None:
                f = ph.fit
                lines.append(
                    f"| {name} | simulated raters (ours, {ph.ratings['rater'].nunique()} raters,"
                    f" {len(ph.scenarios)} scenarios) | {_pm(ph.mean['original'], ph.se['original'])}"
                    f" | {_pm(ph.mean['counterfactual'], ph.se['counterfactual'])} | "
                    f"{_pct(ph.improvement_pct)} | "
                    f"{'n/a' if f is None else f'{f.F:.2f}'} | "
                    f"{'n/a' if f is None else _p_text(f.p)} |")
            h = PAPER_STUDY[name]
            lines.append(f"| {name} | paper's humans (40 Prolific participants, 10 scenarios) | "
                         f"{h['original'][0]:.2f} ± {h['original'][1]:.2f} | "
                         f"{h['counterfactual'][0]:.2f} ± {h['counterfactual'][1]:.2f} | "
                         f"+{h['improvement_pct']:.0f} % | {h['F']:.2f} (df 1, 399) | "
                         f"{h['p']} |")
        lines.append("")
        lines.append("Mean ± SE of the 1–5 competence ratings. Ours: simulated raters (the "
                     "hidden-rater model of the simulated bundle), linear mixed model with "
                     f"{self.config.get('random_effects')} random effects, F = Wald z² "
                     f"(1 df); counterfactuals from the {self.config.get('mode', 'paper')} "
                     "search. Paper: real people on real SEAN TOGETHER videos.")
        return "\n".join(lines)


def _pm(m, se) -> str:
    return "n/a" if math.isnan(m) else f"{m:.2f} ± {se:.2f}"


def _pct(v) -> str:
    return "n/a" if math.isnan(v) else f"{v:+.0f} %"


def _p_text(p) -> str:
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}"


def _mean_se(values: np.ndarray) -> tuple[float, float]:
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return float("nan"), float("nan")
    se = float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else float("nan")
    return float(v.mean()), se


def _default_counterfactual(model, bundle, sample_id, *, epsilon, min_support, follower,
                            random_state, mode="realisable"):
    """Search a competence counterfactual (``mode``) and synthesize its behaviour.

    Returns a :class:`causalnav.behavior.Counterfactual`, or None when there is no solution.
    """
    from .behavior import synthesize
    from .explain import explain_sample

    ex = explain_sample(model, bundle, sample_id, target="competence", epsilon=epsilon,
                        min_support=min_support, mode=mode)
    if ex.status != "solved":
        return None
    return synthesize(model, bundle, sample_id, ex.result, target="competence",
                      follower=follower, random_state=random_state)


def run_study(model, bundle: "Bundle", *, n_scenarios: int = 10, n_raters: int = 40,
              epsilon: float = 0.9, min_support: int = 5, follower: str = "replay",
              random_effects: str = "crossed", random_state: int = 0,
              counterfactual: Callable | None = None, mode: str = "realisable",
              progress: bool | None = None) -> StudyResult:
    """The paper's user study with simulated raters (bundles made by the simulator only).

    From the model's held-out samples predicted low on competence, draw ``n_scenarios``
    rated low (H1: correct) and ``n_scenarios`` rated high (H2: wrong) for which the
    counterfactual search finds a solution; synthesize the counterfactual behaviour
    (:mod:`causalnav.behavior`); ``n_raters`` new simulated raters per phase (the bundle's
    hidden rater, fresh random effects) rate every scenario's original and counterfactual
    on 1-5; fit :func:`fit_mixed_model` per phase.

    Parameters
    ----------
    model : CausalModel
        Fitted with a held-out set (``test_size > 0``).
    bundle : Bundle
        The bundle the model was trained on; must carry the simulator's hidden rater.
    n_scenarios, n_raters : int
        Per phase (the paper: 10 and 40).
    epsilon, min_support : float, int
        The search thresholds (paper 0.9, 5).
    follower : {"replay", "resimulate"}
        Follower in the counterfactual: replayed unchanged (paper) or re-simulated.
    random_effects : {"crossed", "nested"}
    random_state : int
        Seeds scenario draws, raters and rating noise.
    counterfactual : callable, optional
        ``f(model, bundle, sample_id, epsilon=, min_support=, follower=, random_state=)``
        returning an object with ``sample_id``, ``original`` and ``frames`` (DataFrames in
        the bundle format), ``to_dict()`` and ``occupancy_map``, or None when unsolved.
        Default: search (``mode``) + behaviour synthesis.
    mode : {"realisable", "paper"}
        The search of the default ``counterfactual``: realisable (default; the shown
        behaviour lands in a state the model approves) or the paper's Alg. 2.

    Raises
    ------
    ConfigError
        The bundle has no hidden rater (not simulated), the model has no held-out set, or
        the settings are impossible.
    """
    from ._random import check_random_state
    from .simulate import HiddenRater

    t0 = time.perf_counter()
    rater = HiddenRater.from_bundle(bundle)  # ConfigError for a bundle without it
    problems = []
    for name, v in (("n_scenarios", n_scenarios), ("n_raters", n_raters)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            problems.append(f"{name}={v!r}: expected a positive integer")
    if random_effects not in RANDOM_EFFECTS:
        problems.append(f"random_effects={random_effects!r}: expected one of "
                        f"{', '.join(RANDOM_EFFECTS)}")
    if isinstance(random_state, bool) or not isinstance(random_state, (int, np.integer)):
        problems.append(f"random_state={random_state!r}: expected an int")
    if problems:
        raise ConfigError("cannot run the study:\n  - " + "\n  - ".join(problems))
    test_ids = tuple(getattr(model, "test_ids_", ()))
    if not test_ids:
        raise ConfigError("the model has no held-out samples (trained with test_size=0); the "
                          "study draws its scenarios from the held-out set -- train with a "
                          "held-out set (the default test_size=120)")
    from .realisable import MODES

    if mode not in MODES:
        raise ConfigError(f"mode={mode!r}: expected one of {', '.join(MODES)}")
    make = counterfactual or functools.partial(_default_counterfactual, mode=mode)
    rng = check_random_state(int(random_state))
    pred = model.predict(bundle)
    pred = pred[pred["sample_id"].isin(set(test_ids))]
    if len(pred) == 0:
        raise ConfigError(f"none of the model's {len(test_ids)} held-out samples (e.g. "
                          f"{test_ids[0]!r}) is in this bundle; pass the bundle the model was "
                          "trained on")
    low = pred["competence_pred"] == 0
    truth = pred["competence_true"]
    cells = {"H1": pred[low & (truth == 0)]["sample_id"].tolist(),
             "H2": pred[low & (truth == 1)]["sample_id"].tolist()}
    bar = _progress(2 * n_scenarios, "study scenarios", progress)
    phases = {}
    try:
        for name, pool in cells.items():
            order = rng.permutation(len(pool))
            chosen, cfs, skipped = [], [], 0
            for i in order:
                if len(chosen) == n_scenarios:
                    break
                cf = make(model, bundle, pool[i], epsilon=epsilon, min_support=min_support,
                          follower=follower, random_state=int(rng.integers(2**31 - 1)))
                if cf is None:
                    skipped += 1
                    continue
                chosen.append(cf)
                cfs.append(cf.to_dict())
                bar.update(1)
            raters = rater.draw_participants(n_raters, rng, prefix=f"{name}-R")
            rows = []
            for person in raters:
                for cf in chosen:
                    sid = str(cf.sample_id)
                    for cond, frames in (("original", cf.original),
                                         ("counterfactual", cf.frames)):
                        r = rater.rate(frames, person, rng,
                                       occupancy_map=getattr(cf, "occupancy_map", None))
                        rows.append((person.participant_id, sid, cond, int(r.competence)))
            ratings = pd.DataFrame(rows, columns=["rater", "scenario", "condition", "rating"])
            mean, se = {}, {}
            for cond in CONDITIONS:
                mean[cond], se[cond] = _mean_se(ratings.loc[ratings["condition"] == cond,
                                                            "rating"])
            improvement = (100.0 * (mean["counterfactual"] - mean["original"]) / mean["original"]
                           if len(ratings) else float("nan"))
            fit = fit_mixed_model(ratings, random_effects) if len(chosen) >= 2 else None
            phases[name] = StudyPhase(
                name=name, description=STUDY_PHASES[name],
                scenarios=tuple(str(cf.sample_id) for cf in chosen),
                counterfactuals=tuple(cfs), candidates=len(pool), skipped=skipped,
                ratings=ratings, mean=MappingProxyType(mean), se=MappingProxyType(se),
                improvement_pct=float(improvement), fit=fit)
    finally:
        bar.close()
    config = {"n_scenarios": n_scenarios, "n_raters": n_raters, "epsilon": epsilon,
              "min_support": min_support, "follower": follower,
              "random_effects": random_effects, "random_state": int(random_state),
              "target": "competence", "held_out": len(test_ids),
              "mode": mode if counterfactual is None else "custom"}
    return StudyResult(MappingProxyType(phases), MappingProxyType(config),
                       time.perf_counter() - t0)
