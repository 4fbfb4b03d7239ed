"""What each method gave on each sample, the per-method summaries, the computed comparisons
and the report object with its JSON and Markdown forms."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from ... import vocabulary
from ...exceptions import ConfigError
from ...search.realisable import BEHAVIOUR_VARIABLES

if TYPE_CHECKING:  # pragma: no cover
    pass


#: Every method of the report, in table order: ours first, then the paper, then anchors.
METHODS = ("realisable", "paper", "dice_random", "dice_genetic", "wit_nearest")
#: The methods that are anchors (``anchors=`` of :func:`counterfactual_quality`).
ANCHORS = vocabulary.ANCHORS
#: Targets the report accepts.
CF_TARGETS = vocabulary.EXPLAIN_TARGETS
#: Statuses of one method on one sample.
STATUSES = ("solved", "already_high", "no_solution")

_POS, _ROT = BEHAVIOUR_VARIABLES
_LABELS = {
    "realisable": "realisable (ours)",
    "paper": "paper Alg. 2",
    "dice_random": "DiCE random",
    "dice_genetic": "DiCE genetic",
    "wit_nearest": "What-If nearest",
}


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MethodOutcome:
    """One method on one sample.

    Attributes
    ----------
    sample_id, method : str
    status : {"solved", "already_high", "no_solution"}
        ``already_high``: the sample's own parent state is above epsilon already (as Alg. 2
        judges it); every method gets this status for that sample.
    behaviour : (int, int) or None
        The position and rotation clusters followed.
    searched_state : dict or None
        The parent state the method aimed at (paper and DiCE: the searched/proposed
        state; realisable: the realised state it accepted; WIT: None).
    realised_state : dict or None
        The state the synthesized trajectory lands in (re-encoded by the model).
    realised_probability : float or None
        ``P(target = 1 | realised_state)`` (min over the targets for ``"both"``).
    realised_support : int or None
    realised_valid : bool
        Solved and ``realised_probability > epsilon`` and ``realised_support > m``.
    clusters_changed : int or None
        Behaviour clusters that differ from the sample's own (0-2).
    parents_changed : int or None
        Parent intervals in which the realised state differs from the sample's own state.
    steps : int or None
        L1 distance of the behaviour from the sample's own on the cluster indices.
    proximity : dict or None
        :func:`trajectory_proximity` of the original and the counterfactual.
    log_likelihood : float or None
        :func:`parent_log_likelihood` of the realised state (None for ``-inf``).
    sample_log_likelihood : float or None
        The same for the sample's own state.
    rating_original, rating_counterfactual : dict
        Per target outcome, :func:`expected_rating` (simulated bundles only; else empty).
    rater_high : bool or None
        The average hidden rater rates the counterfactual high (P(rating >= 4) > 0.5) in
        every target outcome; None on a bundle without a hidden rater.
    diversity : int or None
        Distinct minimal-change solutions the method offers that pass its own acceptance
        test (see docs/counterfactual-quality.md).
    diversity_realised : int or None
        Of those, the distinct behaviours whose synthesized trajectory is realised-valid.
    seconds : float
        Time to find the behaviour (search, DiCE or lookup), synthesis and judging excluded.
    note : str
        Why a method has no solution when it is not the search (e.g. DiCE found none).
    feasible : bool or None
        The method's trajectory passes every feasibility check (walls, people, kinematics;
        :mod:`causalnav.search.feasibility`), after a repair where one was possible; None
        when not checked.
    repaired : bool
        Its path was moved around walls or people to pass them.
    feasibility : str
        The checks in words.
    """

    sample_id: str
    method: str
    status: str
    behaviour: tuple[int, int] | None = None
    searched_state: Mapping[str, int] | None = None
    realised_state: Mapping[str, int] | None = None
    realised_probability: float | None = None
    realised_support: int | None = None
    realised_valid: bool = False
    clusters_changed: int | None = None
    parents_changed: int | None = None
    steps: int | None = None
    proximity: Mapping[str, float] | None = None
    log_likelihood: float | None = None
    sample_log_likelihood: float | None = None
    rating_original: Mapping[str, float] = field(default_factory=dict)
    rating_counterfactual: Mapping[str, float] = field(default_factory=dict)
    rater_high: bool | None = None
    diversity: int | None = None
    diversity_realised: int | None = None
    seconds: float = 0.0
    note: str = ""
    feasible: bool | None = None
    repaired: bool = False
    feasibility: str = ""

    def to_dict(self) -> dict:
        d = asdict(self)
        d["behaviour"] = None if self.behaviour is None else list(self.behaviour)
        for k in ("searched_state", "realised_state", "proximity"):
            d[k] = None if d[k] is None else dict(d[k])
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> MethodOutcome:
        d = dict(d)
        if d.get("behaviour") is not None:
            d["behaviour"] = tuple(int(x) for x in d["behaviour"])
        return cls(**d)


def _mean(values: Iterable[float | None]) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return float(np.mean(v)) if v else None


def _median(values: Iterable[float | None]) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return float(np.median(v)) if v else None


@dataclass(frozen=True)
class MethodSummary:
    """The report's row for one method (over the samples predicted low).

    Means are over the method's solved samples unless the name says otherwise; counts and
    shares are over all ``n`` samples.
    """

    method: str
    available: bool
    n: int
    solved: int
    already_high: int
    realised_valid: int
    rater_high: int | None
    rating_gain: Mapping[str, float | None]
    clusters_changed: float | None
    parents_changed: float | None
    steps: float | None
    mean_displacement_m: float | None
    max_displacement_m: float | None
    mean_heading_deg: float | None
    max_heading_deg: float | None
    support_median: float | None
    log_likelihood_mean: float | None
    log_likelihood_zero: int
    diversity_mean: float | None
    diversity_realised_mean: float | None
    seconds_median: float | None
    seconds_total: float
    note: str = ""
    feasible: int | None = None
    repaired: int | None = None

    @property
    def label(self) -> str:
        return _LABELS.get(self.method, self.method)

    def share(self, count: int | None) -> float | None:
        return None if count is None or not self.n else count / self.n

    def to_dict(self) -> dict:
        d = asdict(self)
        d["rating_gain"] = dict(self.rating_gain)
        d["label"] = self.label
        for k in ("solved", "realised_valid", "rater_high", "feasible"):
            d[f"{k}_share"] = self.share(getattr(self, k))
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> MethodSummary:
        names = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in d.items() if k in names})


def _summarise(
    method: str,
    outcomes: Sequence[MethodOutcome],
    targets: tuple[str, ...],
    simulated: bool,
    available: bool = True,
    note: str = "",
) -> MethodSummary:
    solved = [o for o in outcomes if o.status == "solved"]
    prox = [o.proximity for o in solved if o.proximity]
    gain = {}
    for t in targets:
        gain[t] = _mean(
            o.rating_counterfactual[t] - o.rating_original[t]
            for o in solved
            if t in o.rating_counterfactual and t in o.rating_original
        )
    return MethodSummary(
        method=method,
        available=available,
        n=len(outcomes),
        solved=len(solved),
        already_high=sum(o.status == "already_high" for o in outcomes),
        realised_valid=sum(o.realised_valid for o in outcomes),
        rater_high=sum(bool(o.rater_high) for o in solved) if simulated else None,
        rating_gain=gain if simulated else {},
        clusters_changed=_mean(o.clusters_changed for o in solved),
        parents_changed=_mean(o.parents_changed for o in solved),
        steps=_mean(o.steps for o in solved),
        mean_displacement_m=_mean(p["mean_displacement_m"] for p in prox),
        max_displacement_m=_mean(p["max_displacement_m"] for p in prox),
        mean_heading_deg=_mean(p["mean_heading_deg"] for p in prox),
        max_heading_deg=_mean(p["max_heading_deg"] for p in prox),
        support_median=_median(o.realised_support for o in solved),
        log_likelihood_mean=_mean(o.log_likelihood for o in solved),
        log_likelihood_zero=sum(o.log_likelihood is None for o in solved),
        diversity_mean=_mean(o.diversity for o in solved),
        diversity_realised_mean=_mean(o.diversity_realised for o in solved),
        seconds_median=_median(o.seconds for o in outcomes if o.status != "already_high"),
        seconds_total=float(sum(o.seconds for o in outcomes)),
        note=note,
        feasible=(
            None
            if not any(o.feasible is not None for o in solved)
            else sum(bool(o.feasible) for o in solved)
        ),
        repaired=(
            None
            if not any(o.feasible is not None for o in solved)
            else sum(bool(o.feasible and o.repaired) for o in solved)
        ),
    )


# The comparisons the report states: (key, words, direction: +1 higher is better, -1 lower).
# ``paired`` ones are compared on the samples both methods solve.
_CRITERIA = (
    ("realised_valid", "realised-valid counterfactuals", +1, False),
    (
        "feasible",
        "realised-valid counterfactuals a robot can execute (every feasibility check passed)",
        +1,
        False,
    ),
    ("rater_high", "counterfactuals the hidden rater rates high", +1, False),
    ("rating_gain", "mean rating gain", +1, True),
    ("clusters_changed", "behaviour clusters changed (sparsity)", -1, True),
    ("mean_displacement_m", "mean robot displacement (proximity)", -1, True),
    ("mean_heading_deg", "mean heading change (proximity)", -1, True),
    ("realised_support", "support of the realised state (plausibility)", +1, True),
    ("log_likelihood", "log-likelihood of the realised state (plausibility)", +1, True),
    ("diversity", "minimal-change solutions (diversity)", +1, True),
    ("seconds", "time per sample", -1, True),
)


def _paired_value(o: MethodOutcome, key: str, targets: tuple[str, ...]) -> float | None:
    if key == "rating_gain":
        g = [
            o.rating_counterfactual[t] - o.rating_original[t]
            for t in targets
            if t in o.rating_counterfactual
        ]
        return float(np.mean(g)) if g else None
    if key in ("mean_displacement_m", "mean_heading_deg"):
        return None if o.proximity is None else float(o.proximity[key])
    v = getattr(o, key)
    return None if v is None else float(v)


def _fmt(v: float | None, digits: int = 2) -> str:
    return "–" if v is None else f"{v:.{digits}f}"


def _compare(
    ours: Sequence[MethodOutcome],
    other: Sequence[MethodOutcome],
    other_name: str,
    targets: tuple[str, ...],
    simulated: bool,
) -> tuple[dict, ...]:
    """Computed statements: realisable vs ``other_name`` on every criterion."""
    out = []
    label = _LABELS.get(other_name, other_name)
    both = [(a, b) for a, b in zip(ours, other) if a.status == b.status == "solved"]
    for key, words, sign, paired in _CRITERIA:
        if key in ("rater_high", "rating_gain") and not simulated:
            continue
        if paired:
            values = [
                (_paired_value(a, key, targets), _paired_value(b, key, targets)) for a, b in both
            ]
            pairs = [(x, y) for x, y in values if x is not None and y is not None]
            if not pairs:
                continue
            x = float(np.mean([p[0] for p in pairs]))
            y = float(np.mean([p[1] for p in pairs]))
            basis = f"mean over the {len(pairs)} samples both solve"
        else:
            if key == "rater_high":
                x = float(sum(bool(o.rater_high) for o in ours if o.status == "solved"))
                y = float(sum(bool(o.rater_high) for o in other if o.status == "solved"))
            elif key == "feasible":
                if all(o.feasible is None for o in (*ours, *other)):
                    continue
                x = float(sum(bool(o.feasible) and o.realised_valid for o in ours))
                y = float(sum(bool(o.feasible) and o.realised_valid for o in other))
            else:
                x = float(sum(o.realised_valid for o in ours))
                y = float(sum(o.realised_valid for o in other))
            basis = f"of {len(ours)} samples"
        digits = 0 if not paired else 3 if key == "seconds" else 2
        # equal at the precision shown is a tie: a statement never contradicts its numbers
        verdict = (
            "tie"
            if round(x, digits) == round(y, digits)
            else "wins"
            if (x - y) * sign > 0
            else "loses"
        )
        head = {"wins": "Ours wins", "loses": "Ours loses", "tie": "Tie"}[verdict]
        text = (
            f"{head} against {label} on {words}: {_fmt(x, digits)} vs {_fmt(y, digits)} "
            f"({'higher' if sign > 0 else 'lower'} is better; {basis})."
        )
        out.append(
            {
                "against": other_name,
                "criterion": key,
                "verdict": verdict,
                "ours": x,
                "theirs": y,
                "n": len(pairs) if paired else len(ours),
                "text": text,
            }
        )
    return tuple(out)


@dataclass(frozen=True)
class CFQualityReport:
    """The counterfactual quality report (docs/counterfactual-quality.md).

    Attributes
    ----------
    config : mapping
        Target, epsilon, min_support, rotation rule, seeds, the model and bundle names,
        how the rater was used, whether DiCE was available.
    sample_ids : tuple of str
        The held-out samples predicted low, in bundle order.
    methods : tuple of str
        The methods run, in :data:`METHODS` order.
    outcomes : mapping of str to tuple of MethodOutcome
        Per method, one outcome per sample (``sample_ids`` order).
    summaries : mapping of str to MethodSummary
        Per method; unavailable methods (DiCE not installed) have ``available=False``.
    comparisons : tuple of dict
        Computed statements, realisable against every other available method.
    seconds : float
        Wall time of the whole report.
    """

    config: Mapping[str, Any]
    sample_ids: tuple[str, ...]
    methods: tuple[str, ...]
    outcomes: Mapping[str, tuple[MethodOutcome, ...]]
    summaries: Mapping[str, MethodSummary]
    comparisons: tuple[dict, ...]
    seconds: float

    def to_dict(self) -> dict:
        """JSON-safe dict; :meth:`from_dict` inverts it."""
        return {
            "kind": "counterfactual quality report",
            "config": dict(self.config),
            "sample_ids": list(self.sample_ids),
            "methods": list(self.methods),
            "summaries": {m: s.to_dict() for m, s in self.summaries.items()},
            "comparisons": [dict(c) for c in self.comparisons],
            "outcomes": {m: [o.to_dict() for o in v] for m, v in self.outcomes.items()},
            "seconds": self.seconds,
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> CFQualityReport:
        """Rebuild a report from :meth:`to_dict` output (e.g. a stored JSON file)."""
        try:
            return cls(
                config=MappingProxyType(dict(d["config"])),
                sample_ids=tuple(d["sample_ids"]),
                methods=tuple(d["methods"]),
                outcomes=MappingProxyType(
                    {
                        m: tuple(MethodOutcome.from_dict(o) for o in v)
                        for m, v in d["outcomes"].items()
                    }
                ),
                summaries=MappingProxyType(
                    {m: MethodSummary.from_dict(s) for m, s in d["summaries"].items()}
                ),
                comparisons=tuple(d["comparisons"]),
                seconds=float(d["seconds"]),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise ConfigError(
                f"not a counterfactual quality report ({type(err).__name__}: "
                f"{err}); expected the JSON written by `python -m causalnav "
                "evaluate BUNDLE --protocol counterfactuals`."
            ) from None

    def to_json(self, path: str | os.PathLike) -> None:
        """Write :meth:`to_dict` as JSON (atomically)."""
        from ..._io import write_text_atomic

        write_text_atomic(path, json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n")

    def summary_frame(self) -> pd.DataFrame:
        """One row per method with the headline numbers (for tables)."""
        rows = []
        sim = self.config.get("simulated", False)
        for m in self.methods:
            s = self.summaries[m]
            row = {"method": s.label}
            if not s.available:
                rows.append({**row, "solved": s.note})
                continue
            row.update(
                {
                    "solved": f"{s.solved}/{s.n}",
                    "realised valid": f"{s.realised_valid}/{s.n}",
                }
            )
            if s.feasible is not None:
                row["feasible (repaired)"] = f"{s.feasible}/{s.solved} ({s.repaired})"
            if sim:
                row["rater high"] = f"{s.rater_high}/{s.n}"
                row["rating gain"] = " / ".join(_fmt(v) for v in s.rating_gain.values())
            row.update(
                {
                    "clusters changed": _fmt(s.clusters_changed),
                    "parents changed": _fmt(s.parents_changed),
                    "mean / max displacement (m)": f"{_fmt(s.mean_displacement_m)} / "
                    f"{_fmt(s.max_displacement_m)}",
                    "mean / max heading (°)": f"{_fmt(s.mean_heading_deg, 1)} / "
                    f"{_fmt(s.max_heading_deg, 1)}",
                    "support (median)": _fmt(s.support_median, 0),
                    "log P (mean)": _fmt(s.log_likelihood_mean),
                    "diversity (realised)": f"{_fmt(s.diversity_mean)} "
                    f"({_fmt(s.diversity_realised_mean)})",
                    "ms / sample (median)": _fmt(
                        None if s.seconds_median is None else 1000 * s.seconds_median, 1
                    ),
                }
            )
            rows.append(row)
        return pd.DataFrame(rows)

    def to_markdown(self) -> str:
        """The report as Markdown: settings, the table, the computed statements."""
        c = self.config
        kind = (
            "SIMULATED data, hidden-rater ratings"
            if c.get("simulated")
            else "not simulated: no rater validity"
        )
        lines = [
            f"# Counterfactual quality: {c.get('bundle')} ({kind})",
            "",
            f"{len(self.sample_ids)} held-out samples predicted low on {c['target']}; "
            f"ε = {c['epsilon']:g}, m = {c['min_support']}, rotation rule "
            f"{c['rotation']!r}, follower replayed. Every method's behaviour is "
            "synthesized from the sample's own start and re-encoded by the model; see "
            "docs/counterfactual-quality.md for the definitions.",
            "",
        ]
        frame = self.summary_frame()
        cols = list(frame.columns)
        lines.append("| " + " | ".join(cols) + " |")
        lines.append("|" + "|".join("---" for _ in cols) + "|")
        for _, row in frame.iterrows():
            lines.append(
                "| " + " | ".join("" if pd.isna(row[k]) else str(row[k]) for k in cols) + " |"
            )
        lines.append("")
        notes = [
            f"- {self.summaries[m].label}: {self.summaries[m].note}"
            for m in self.methods
            if self.summaries[m].note
        ]
        if notes:
            lines += ["Notes:", *notes, ""]
        if c.get("simulated"):
            lines.append(f"Rater: {c.get('rater')}")
            lines.append("")
        lines.append("## Where ours (realisable) wins and where it does not")
        lines.append("")
        lines += [f"- {s['text']}" for s in self.comparisons] or ["- (no other method ran)"]
        lines.append("")
        lines.append(f"Computed in {self.seconds:.1f} s.")
        return "\n".join(lines)


def report_markdown_path(json_path: str | os.PathLike) -> str:
    """The Markdown file written next to a report's JSON: ``CF.json`` -> ``CF.md``."""
    root, ext = os.path.splitext(os.fspath(json_path))
    return (root if ext.lower() == ".json" else os.fspath(json_path)) + ".md"
