"""Binary scores (F1, accuracy, precision, recall) and their summaries."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd

from .._validation import check_choice
from ..vocabulary import METRICS, OUTCOMES, ZERO_DIVISION

__all__ = [
    "TARGETS",
    "PAPER_STUDY",
    "PAPER_TBL2_F1",
    "MetricSummary",
    "ParticipantScore",
    "MethodScores",
    "binary_scores",
    "ZERO_DIVISION",
]


TARGETS = OUTCOMES


#: The paper's user study (80 Prolific participants rating videos): mean ± SE per condition.
PAPER_STUDY: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {
        "H1": {
            "original": (1.96, 0.06),
            "counterfactual": (3.59, 0.06),
            "improvement_pct": 83.0,
            "F": 338.36,
            "df": (1, 399),
            "p": "< 0.0001",
        },
        "H2": {
            "original": (2.69, 0.07),
            "counterfactual": (3.42, 0.07),
            "improvement_pct": 27.0,
            "F": 76.32,
            "df": (1, 399),
            "p": "< 0.0001",
        },
    }
)

#: The paper's Tbl. 2 F1 scores (SEAN TOGETHER, real raters; leave-one-participant-out):
#: (target, method) -> mean F1. Only F1 is quoted; shown beside ours for comparison, never
#: mixed into our results.
PAPER_TBL2_F1 = MappingProxyType(
    {
        ("competence", "cbn"): 0.777,
        ("intention", "cbn"): 0.751,
        ("competence", "rf"): 0.73,
        ("intention", "rf"): 0.707,
    }
)

_STD_DDOF = 0  # population std over participants (see module docstring)
_SCALAR_VARS = ("initial_robot_rotation", "total_robot_rotation")


# --------------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------------

#: How a metric with a zero denominator counts (``docs/evaluation.md``). ``"zero"``
#: (default): scikit-learn's ``zero_division=0`` -- the participant scores 0 and stays in
#: the mean; ``"exclude"``: ``zero_division=np.nan`` -- undefined, left out of the mean.
_SKLEARN_ZERO_DIVISION = {"zero": 0.0, "exclude": np.nan}


def _check_zero_division(zero_division) -> str:
    return check_choice(
        "zero_division",
        zero_division,
        ZERO_DIVISION,
        hint="'zero': scikit-learn's zero_division=0, the default; 'exclude': "
        "zero_division=np.nan, left out of the means",
    )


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
    dens = {
        "f1": 2 * tp + fp + fn,
        "accuracy": tp + fp + fn + tn,
        "precision": tp + fp,
        "recall": tp + fn,
    }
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

    Examples
    --------
    >>> s = binary_scores([1, 1, 0, 0, 1], [1, 0, 0, 1, 1])
    >>> round(s["f1"], 3), s["accuracy"], (s["tp"], s["fp"], s["fn"], s["tn"])
    (0.667, 0.6, (2, 1, 1, 1))
    >>> binary_scores([0, 0], [0, 0], "exclude")["f1"], binary_scores([0, 0], [0, 0])["f1"]
    (nan, 0.0)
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
            y_true, y_pred, labels=[0, 1], pos_label=1, average="binary", zero_division=zd
        )
        acc = accuracy_score(y_true, y_pred)
    return {
        "f1": float(f1),
        "accuracy": float(acc),
        "precision": float(prec),
        "recall": float(rec),
        "tp": tp,
        "fp": fp,
        "fn": fn,
        "tn": tn,
        "n": tp + fp + fn + tn,
        "undefined": _undefined(tp, fp, fn, tn),
    }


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
    def of(cls, values: Sequence[float], zero_division: str = "exclude") -> MetricSummary:
        """Summary of per-participant values in which NaN marks an undefined metric."""
        v = np.asarray(values, dtype=float)
        undefined = np.isnan(v)
        ok = np.where(undefined, 0.0, v) if zero_division == "zero" else v[~undefined]
        if len(ok) == 0:
            return cls(float("nan"), float("nan"), 0, int(undefined.sum()))
        return cls(
            float(ok.mean()), float(ok.std(ddof=_STD_DDOF)), int(len(ok)), int(undefined.sum())
        )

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

    @classmethod
    def from_dict(cls, d: Mapping) -> ParticipantScore:
        """The inverse of :meth:`to_dict` (a metric stored as null is NaN)."""
        values: dict[str, Any] = {k: int(d[k]) for k in ("n", "n_high", "tp", "fp", "fn", "tn")}
        values.update({m: _from_json_float(d[m]) for m in METRICS})
        return cls(
            participant_id=str(d["participant_id"]),
            **values,
            bins=None if d.get("bins") is None else MappingProxyType(dict(d["bins"])),
            undefined=tuple(d.get("undefined", ())),
        )

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("participant_id", "n", "n_high", "tp", "fp", "fn", "tn")}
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
        return MappingProxyType(
            {m: MetricSummary.of([r.raw(m) for r in self.per_participant], zd) for m in METRICS}
        )

    @classmethod
    def from_dict(
        cls, method: str, target: str, d: Mapping, zero_division: str = "zero"
    ) -> MethodScores:
        """The inverse of :meth:`to_dict`. A REPORT.json keeps no predictions, so
        ``sample_ids``, ``y_true``, ``y_pred`` and ``proba`` are empty."""
        summary = {
            m: MetricSummary(
                _from_json_float(d[m]["mean"]),
                _from_json_float(d[m]["std"]),
                int(d["n_participants"][m]),
                int(d["n_undefined"][m]),
            )
            for m in METRICS
        }
        pooled = {
            k: (_from_json_float(v) if k in METRICS else int(v)) for k, v in d["pooled"].items()
        }
        empty = np.array([])
        return cls(
            method,
            target,
            tuple(ParticipantScore.from_dict(r) for r in d["per_participant"]),
            MappingProxyType(summary),
            MappingProxyType(pooled),
            empty.astype(object),
            empty.astype(int),
            empty.astype(int),
            empty,
            zero_division,
        )

    def frame(self) -> pd.DataFrame:
        """The per-participant rows as a DataFrame."""
        return pd.DataFrame([r.to_dict() for r in self.per_participant])

    def to_dict(self) -> dict:
        d: dict[str, Any] = {
            m: {"mean": _json_float(self.summary[m].mean), "std": _json_float(self.summary[m].std)}
            for m in METRICS
        }
        d["n_participants"] = {m: self.summary[m].n for m in METRICS}
        d["n_undefined"] = {m: self.summary[m].n_undefined for m in METRICS}
        other = ZERO_DIVISION[1 - ZERO_DIVISION.index(self.zero_division)]
        d["other_zero_division"] = {
            "zero_division": other,
            **{
                m: {"mean": _json_float(v.mean), "std": _json_float(v.std), "n_participants": v.n}
                for m, v in self.summary_under(other).items()
            },
        }
        d["per_participant"] = [r.to_dict() for r in self.per_participant]
        d["pooled"] = {
            k: (_json_float(v) if k in METRICS else int(v)) for k, v in self.pooled.items()
        }
        return d


def _method_scores(
    method: str,
    target: str,
    pids: np.ndarray,
    sample_ids: np.ndarray,
    y_true: np.ndarray,
    y_pred: np.ndarray,
    proba: np.ndarray,
    fold_order: Sequence[str],
    fold_bins: Mapping[str, Mapping[str, int]] | None,
    zero_division: str = "zero",
) -> MethodScores:
    rows = []
    for pid in fold_order:
        sel = pids == pid
        if not sel.any():
            continue  # the participant has no rating of this target
        s = binary_scores(y_true[sel], y_pred[sel], zero_division)
        rows.append(
            ParticipantScore(
                participant_id=str(pid),
                n=s["n"],
                n_high=int(np.sum(y_true[sel])),
                tp=s["tp"],
                fp=s["fp"],
                fn=s["fn"],
                tn=s["tn"],
                f1=s["f1"],
                accuracy=s["accuracy"],
                precision=s["precision"],
                recall=s["recall"],
                bins=None if fold_bins is None else MappingProxyType(dict(fold_bins[pid])),
                undefined=s["undefined"],
            )
        )
    summary = {m: MetricSummary.of([r.raw(m) for r in rows], zero_division) for m in METRICS}
    pooled = binary_scores(y_true, y_pred, zero_division)
    pooled.pop("undefined")
    return MethodScores(
        method,
        target,
        tuple(rows),
        MappingProxyType(summary),
        MappingProxyType(pooled),
        sample_ids,
        y_true,
        y_pred,
        proba,
        zero_division,
    )


def _from_json_float(v) -> float:
    return float("nan") if v is None else float(v)


def _json_float(v) -> float | None:
    v = float(v)
    return None if math.isnan(v) else v
