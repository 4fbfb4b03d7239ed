"""EvaluationResult and the per-fold records it holds."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd

from .._io import write_text_atomic
from ..exceptions import ConfigError
from ..vocabulary import METHOD_LABELS, METHODS, METRICS
from .grid import BinSelection
from .metrics import PAPER_TBL2_F1, TARGETS, ZERO_DIVISION, MethodScores, MetricSummary, _json_float

__all__ = [
    "EvaluationResult",
]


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

    def summary_frame(self, digits: int = 3, *, paper: bool = False) -> pd.DataFrame:
        """Tbl. 2 for display: one row per (target, method), each metric as "mean ± std".

        ``paper=True`` adds, after each of our rows, the paper's F1 for the same target and
        method (``PAPER_TBL2_F1``: SEAN TOGETHER, real raters; the paper quotes F1 only, the
        other metrics are "–"), its method labelled "…, paper (SEAN TOGETHER)".

        >>> from causalnav.evaluation.result import EvaluationResult
        >>> import json
        >>> r = EvaluationResult.from_dict(json.load(open(
        ...     "assets/robot_following_sim.evaluation.json")))
        >>> list(r.summary_frame().columns)
        ['target', 'method', 'f1', 'accuracy', 'precision', 'recall']
        """
        rows = []
        for target in TARGETS:
            for method in self.methods:
                s = self.scores.get((target, method))
                if s is None:
                    continue
                rows.append(
                    {
                        "target": target,
                        "method": METHOD_LABELS[method],
                        **{
                            m: f"{s.summary[m].mean:.{digits}f} ± {s.summary[m].std:.{digits}f}"
                            for m in METRICS
                        },
                    }
                )
                theirs = PAPER_TBL2_F1.get((target, method))
                if paper and theirs is not None:
                    rows.append(
                        {
                            "target": target,
                            "method": f"{METHOD_LABELS[method]}, paper (SEAN TOGETHER)",
                            **{m: "–" for m in METRICS},
                            "f1": f"{theirs:g}",
                        }
                    )
        return pd.DataFrame(rows, columns=["target", "method", *METRICS])

    @classmethod
    def from_dict(cls, d: Mapping) -> EvaluationResult:
        """Read back :meth:`to_dict` (an ``evaluate`` REPORT.json).

        Everything the figures and tables use comes back; what the JSON does not keep stays
        empty: the held-out predictions of each :class:`MethodScores`, the fitted fold
        models, and the Λ search (``selection``: the JSON keeps only its best rows).
        """
        try:
            zd = d.get("policy", {}).get("zero_division", "zero")
            scores = {
                (t, m): MethodScores.from_dict(m, t, v, zd)
                for t in TARGETS
                if t in d
                for m, v in d[t].items()
            }
            return cls(
                protocol=str(d["protocol"]),
                bins=MappingProxyType(dict(d["bins"])),
                scores=MappingProxyType(scores),
                participants=tuple(str(p) for p in d.get("participants", ())),
                n_samples=int(d.get("n_samples", 0)),
                timing=MappingProxyType({k: float(v) for k, v in d.get("timing", {}).items()}),
                config=MappingProxyType(dict(d.get("config", {}))),
                fold_bins={p: MappingProxyType(dict(b)) for p, b in d.get("fold_bins", {}).items()},
            )
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise ConfigError(
                f"not an evaluate REPORT.json ({type(err).__name__}: {err}); "
                "write one with EvaluationResult.to_json."
            ) from None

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
                    lines.append(f"| {METHOD_LABELS[method]}, pooled | " + " | ".join(cells) + " |")
        n = len(self.participants)
        zd = self.config.get("zero_division", "zero")
        other = ZERO_DIVISION[1 - ZERO_DIVISION.index(zd)]
        n_undef = {
            (t, m): max(s.n_undefined for s in self.scores[(t, m)].summary.values())
            for t in TARGETS
            for m in self.methods
        }
        lines.append("")
        lines.append(
            f"Protocol `{self.protocol}`, {n} held-out participants, "
            f"{self.n_samples} rated samples; mean ± population std over "
            "participants; pooled = all held-out predictions at once. Zero "
            f"division: {_ZERO_DIVISION_TEXT[zd]}."
        )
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
                    lines.append(
                        f"| {target.capitalize()}, {METHOD_LABELS[method]} | "
                        + " | ".join(cells)
                        + " |"
                    )
            undef = ", ".join(f"{t} {METHOD_LABELS[m]} {k}" for (t, m), k in n_undef.items() if k)
            lines.append("")
            lines.append(f"Participants with a zero denominator in some metric: {undef}.")
        else:
            lines.append(
                "No participant had a zero denominator, so both zero-division "
                "policies give these numbers."
            )
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The ``evaluate`` REPORT.json: ``protocol``, ``bins``, per target and method the four
        metrics as ``{mean, std}`` plus ``per_participant`` rows (and extras)."""
        from .._version import __version__

        out: dict[str, Any] = {"protocol": self.protocol, "bins": dict(self.bins)}
        for target in TARGETS:
            out[target] = {m: self.scores[(target, m)].to_dict() for m in self.methods}
        out["participants"] = list(self.participants)
        out["n_samples"] = self.n_samples
        zd = self.config.get("zero_division", "zero")
        other = ZERO_DIVISION[1 - ZERO_DIVISION.index(zd)]
        out["policy"] = {
            "summary": "macro: mean and population std (ddof=0) over held-out participants",
            "zero_division": zd,
            "zero_division_text": _ZERO_DIVISION_TEXT[zd],
            "other_zero_division": "per target and method, 'other_zero_division' gives the "
            "summaries under the other policy "
            f"({_ZERO_DIVISION_TEXT[other]})",
            "threshold": "label 1 when P(y=1 | evidence) >= 0.5",
        }
        out["timing"] = {k: float(v) for k, v in self.timing.items()}
        out["config"] = _jsonable(self.config)
        if self.selection is not None:
            out["selection"] = self.selection.to_dict()
        if self.protocol == "nested":
            out["fold_bins"] = {p: dict(b) for p, b in self.fold_bins.items()}
        out["causalnav_version"] = __version__
        out["data_note"] = (
            "measured on the given bundle; on the simulated default bundle "
            "these are not the paper's numbers"
        )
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
