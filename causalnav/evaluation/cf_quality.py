"""Counterfactual quality report: both search modes beside DiCE and a What-If-style anchor.

Over every held-out sample the model predicts low (docs/counterfactual-quality.md), each
*method* proposes a robot behaviour -- a (``robot_pos_change``, ``robot_rotation_change``)
cluster pair -- which is synthesized from the sample's own start
(:func:`causalnav.search.synthesis.synthesize`, replayed follower) and re-encoded by the model. Every
method is judged on that synthesized trajectory, with the same code:

``realisable``
    :func:`causalnav.search.realisable.search_realisable` (this project's default).
``paper``
    The paper's Alg. 2 (:func:`causalnav.search.bfs.search`); the behaviour shown is its
    solution's position and rotation clusters.
``dice_random``, ``dice_genetic``
    DiCE (``dice-ml``, optional) over the target's parent intervals, model-agnostic, with
    ``P(target = 1 | parents)`` of the CBN as ``predict_proba``, ``features_to_vary`` the
    behaviour variables, the others fixed at the sample's values.
``wit_nearest``
    The What-If Tool's "nearest counterfactual": the closest training sample rated high,
    by the report's proximity measure, whose clusters are then followed.

Per method the report gives solved, realised validity, rater validity (simulated bundles),
sparsity, proximity, plausibility, diversity and time (definitions in
docs/counterfactual-quality.md and :class:`MethodOutcome`), and a list of computed
statements on where ``realisable`` beats each other method and where it does not.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import random
import sys
import time
import warnings
from dataclasses import asdict, dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from ..exceptions import ConfigError
from ..geometry import wrap_angle
from ..search.bfs import search
from ..search.realisable import BEHAVIOUR_VARIABLES, search_realisable
from ..search.synthesis import behaviour_space, check_rotation, synthesize
from ..search.trajectory import search_space
from ..search.whatif import minimal_solutions
from ..vocabulary import OUTCOMES

if TYPE_CHECKING:  # pragma: no cover
    from ..data.format import Bundle
    from ..search.bfs import SearchSpace


__all__ = [
    "METHODS",
    "ANCHORS",
    "CF_TARGETS",
    "MethodOutcome",
    "MethodSummary",
    "CFQualityReport",
    "counterfactual_quality",
    "dice_available",
    "parent_log_likelihood",
    "trajectory_proximity",
    "expected_rating",
    "report_markdown_path",
]


#: Every method of the report, in table order: ours first, then the paper, then anchors.
METHODS = ("realisable", "paper", "dice_random", "dice_genetic", "wit_nearest")
#: The methods that are anchors (``anchors=`` of :func:`counterfactual_quality`).
ANCHORS = ("dice_random", "dice_genetic", "wit_nearest")
#: Targets the report accepts.
CF_TARGETS = ("competence", "intention", "both")
#: Statuses of one method on one sample.
STATUSES = ("solved", "already_high", "no_solution")

_POS, _ROT = BEHAVIOUR_VARIABLES
_LABELS = {"realisable": "realisable (ours)", "paper": "paper Alg. 2",
           "dice_random": "DiCE random", "dice_genetic": "DiCE genetic",
           "wit_nearest": "What-If nearest"}


# --------------------------------------------------------------------------------------------
# Metrics (small, public, hand-checkable)
# --------------------------------------------------------------------------------------------

def trajectory_proximity(original: pd.DataFrame, counterfactual: pd.DataFrame) -> dict:
    """Frame-wise distance between two robot trajectories of the same sample.

    Parameters
    ----------
    original, counterfactual : DataFrame
        Bundle frame format with the same frame times (``t``, ``robot_x``, ``robot_y``,
        ``robot_theta``), as :class:`causalnav.search.trajectory.Counterfactual` holds them.

    Returns
    -------
    dict
        ``mean_displacement_m``, ``max_displacement_m`` (Euclidean robot position
        difference per frame, metres), ``mean_heading_deg``, ``max_heading_deg`` (absolute
        wrapped heading difference per frame, degrees).

    Examples
    --------
    >>> import pandas as pd
    >>> a = pd.DataFrame({"t": [0, 1], "robot_x": [0.0, 0.0], "robot_y": [0.0, 0.0],
    ...                   "robot_theta": [0.0, 0.0]})
    >>> b = a.assign(robot_x=[3.0, 0.0], robot_y=[4.0, 0.0], robot_theta=[0.0, 3.0])
    >>> trajectory_proximity(a, b)["mean_displacement_m"]
    2.5
    """
    if len(original) != len(counterfactual) or not np.allclose(
            original["t"].to_numpy(float), counterfactual["t"].to_numpy(float)):
        raise ConfigError(f"trajectory_proximity: the trajectories have {len(original)} and "
                          f"{len(counterfactual)} frames or different times; expected the "
                          "same frame times (a sample and its counterfactual).")
    dx = counterfactual["robot_x"].to_numpy(float) - original["robot_x"].to_numpy(float)
    dy = counterfactual["robot_y"].to_numpy(float) - original["robot_y"].to_numpy(float)
    disp = np.hypot(dx, dy)
    dth = np.degrees(np.abs(wrap_angle(counterfactual["robot_theta"].to_numpy(float)
                                       - original["robot_theta"].to_numpy(float))))
    return {"mean_displacement_m": float(disp.mean()), "max_displacement_m": float(disp.max()),
            "mean_heading_deg": float(dth.mean()), "max_heading_deg": float(dth.max())}


def parent_log_likelihood(model, variables: Sequence[str]) -> np.ndarray:
    """``log P(variables = x)`` under the fitted network, for every configuration ``x``.

    The marginal of the network's joint distribution over ``variables``: the product of the
    CPDs of the ancestral closure of ``variables`` (every ancestor), summed over the
    ancestors that are not in ``variables``. Descendants sum to one and drop out, so this
    is exact. For the default structure the target's parents are their own ancestral set
    and ``P(x) = P(init) P(rot | init) P(total | init, rot) P(pos | rot, total)``.

    Parameters
    ----------
    model : CausalModel or CBN
        Fitted.
    variables : sequence of str
        Nodes of the network (e.g. ``SearchSpace.variables``).

    Returns
    -------
    ndarray of float, shape ``(card(v) for v in variables)``
        Natural log; ``-inf`` where the model gives probability 0 (an MLE model on a
        configuration whose family counts are zero).
    """
    cbn = getattr(model, "cbn_", model)
    s = cbn.structure_
    variables = tuple(variables)
    unknown = [v for v in variables if v not in s.nodes]
    if unknown:
        raise ConfigError(f"parent_log_likelihood: {unknown} are not nodes of the network "
                          f"({', '.join(s.nodes)}).")
    closure, stack = set(), list(variables)
    while stack:
        v = stack.pop()
        if v not in closure:
            closure.add(v)
            stack.extend(s.parents(v))
    order = [v for v in s.nodes if v in closure]
    letters = {v: chr(ord("a") + i) for i, v in enumerate(order)}
    operands, subs = [], []
    for v in order:
        operands.append(np.asarray(cbn.cpds_[v], dtype=float))
        subs.append("".join(letters[x] for x in (v, *s.parents(v))))
    out = "".join(letters[v] for v in variables)
    joint = np.einsum(",".join(subs) + "->" + out, *operands)
    with np.errstate(divide="ignore"):
        return np.log(joint)


def _normal_sf(z: float) -> float:
    return 0.5 * math.erfc(z / math.sqrt(2.0))


def expected_rating(rater, frames: pd.DataFrame, outcome: str,
                    occupancy_map=None) -> tuple[float, float]:
    """The hidden rater's expected 1-5 rating of a trajectory and its P(rated high).

    For the population-average rater (bias 0, sensitivity 1) the latent perception of
    ``outcome`` is ``z + sigma * e`` with ``e`` standard normal (the shared and own noise
    parts together have variance 1), and ``rating = 1 + #{k : latent > thresholds[k]}``.
    So, exactly and without random draws, ``E[rating] = 1 + sum_k Phi((z - t_k) / sigma)``
    and ``P(rating >= 4) = Phi((z - t_3) / sigma)`` (``t_3`` the third cut point).

    Parameters
    ----------
    rater : HiddenRater
    frames : DataFrame
        One trajectory in the bundle frame format.
    outcome : {"competence", "intention"}
    occupancy_map : OccupancyMap, optional
        For the wall cue (the simulator always uses the sample's map).

    Returns
    -------
    (float, float)
        Expected rating in [1, 5] and the probability of a rating >= 4.
    """
    if outcome not in OUTCOMES:
        raise ConfigError(f"outcome={outcome!r}: expected one of {', '.join(OUTCOMES)}.")
    z = getattr(rater.latent(frames, None, occupancy_map), outcome)
    sd = float(rater.noise_sd)
    th = rater.thresholds
    if sd == 0:
        above = [float(z > t) for t in th]
    else:
        above = [_normal_sf((t - z) / sd) for t in th]
    return 1.0 + sum(above), above[2]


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

    def to_dict(self) -> dict:
        d = asdict(self)
        d["behaviour"] = None if self.behaviour is None else list(self.behaviour)
        for k in ("searched_state", "realised_state", "proximity"):
            d[k] = None if d[k] is None else dict(d[k])
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> "MethodOutcome":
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

    @property
    def label(self) -> str:
        return _LABELS.get(self.method, self.method)

    def share(self, count: int | None) -> float | None:
        return None if count is None or not self.n else count / self.n

    def to_dict(self) -> dict:
        d = asdict(self)
        d["rating_gain"] = dict(self.rating_gain)
        d["label"] = self.label
        for k in ("solved", "realised_valid", "rater_high"):
            d[f"{k}_share"] = self.share(getattr(self, k))
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> "MethodSummary":
        names = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in d.items() if k in names})


def _summarise(method: str, outcomes: Sequence[MethodOutcome], targets: tuple[str, ...],
               simulated: bool, available: bool = True, note: str = "") -> MethodSummary:
    solved = [o for o in outcomes if o.status == "solved"]
    prox = [o.proximity for o in solved if o.proximity]
    gain = {}
    for t in targets:
        gain[t] = _mean(o.rating_counterfactual[t] - o.rating_original[t] for o in solved
                        if t in o.rating_counterfactual and t in o.rating_original)
    return MethodSummary(
        method=method, available=available, n=len(outcomes), solved=len(solved),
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
        seconds_total=float(sum(o.seconds for o in outcomes)), note=note)


# The comparisons the report states: (key, words, direction: +1 higher is better, -1 lower).
# ``paired`` ones are compared on the samples both methods solve.
_CRITERIA = (
    ("realised_valid", "realised-valid counterfactuals", +1, False),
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
        g = [o.rating_counterfactual[t] - o.rating_original[t] for t in targets
             if t in o.rating_counterfactual]
        return float(np.mean(g)) if g else None
    if key in ("mean_displacement_m", "mean_heading_deg"):
        return None if o.proximity is None else float(o.proximity[key])
    v = getattr(o, key)
    return None if v is None else float(v)


def _fmt(v: float | None, digits: int = 2) -> str:
    return "–" if v is None else f"{v:.{digits}f}"


def _compare(ours: Sequence[MethodOutcome], other: Sequence[MethodOutcome], other_name: str,
             targets: tuple[str, ...], simulated: bool) -> tuple[dict, ...]:
    """Computed statements: realisable vs ``other_name`` on every criterion."""
    out = []
    label = _LABELS.get(other_name, other_name)
    both = [(a, b) for a, b in zip(ours, other) if a.status == b.status == "solved"]
    for key, words, sign, paired in _CRITERIA:
        if key in ("rater_high", "rating_gain") and not simulated:
            continue
        if paired:
            pairs = [(_paired_value(a, key, targets), _paired_value(b, key, targets))
                     for a, b in both]
            pairs = [(x, y) for x, y in pairs if x is not None and y is not None]
            if not pairs:
                continue
            x = float(np.mean([p[0] for p in pairs]))
            y = float(np.mean([p[1] for p in pairs]))
            basis = f"mean over the {len(pairs)} samples both solve"
        else:
            if key == "rater_high":
                x = float(sum(bool(o.rater_high) for o in ours if o.status == "solved"))
                y = float(sum(bool(o.rater_high) for o in other if o.status == "solved"))
            else:
                x = float(sum(o.realised_valid for o in ours))
                y = float(sum(o.realised_valid for o in other))
            basis = f"of {len(ours)} samples"
        digits = 0 if not paired else 3 if key == "seconds" else 2
        # equal at the precision shown is a tie: a statement never contradicts its numbers
        verdict = ("tie" if round(x, digits) == round(y, digits) else
                   "wins" if (x - y) * sign > 0 else "loses")
        head = {"wins": "Ours wins", "loses": "Ours loses", "tie": "Tie"}[verdict]
        text = (f"{head} against {label} on {words}: {_fmt(x, digits)} vs {_fmt(y, digits)} "
                f"({'higher' if sign > 0 else 'lower'} is better; {basis}).")
        out.append({"against": other_name, "criterion": key, "verdict": verdict,
                    "ours": x, "theirs": y, "n": len(pairs) if paired else len(ours),
                    "text": text})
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
        return {"kind": "counterfactual quality report", "config": dict(self.config),
                "sample_ids": list(self.sample_ids), "methods": list(self.methods),
                "summaries": {m: s.to_dict() for m, s in self.summaries.items()},
                "comparisons": [dict(c) for c in self.comparisons],
                "outcomes": {m: [o.to_dict() for o in v] for m, v in self.outcomes.items()},
                "seconds": self.seconds}

    @classmethod
    def from_dict(cls, d: Mapping) -> "CFQualityReport":
        """Rebuild a report from :meth:`to_dict` output (e.g. a stored JSON file)."""
        try:
            return cls(config=MappingProxyType(dict(d["config"])),
                       sample_ids=tuple(d["sample_ids"]), methods=tuple(d["methods"]),
                       outcomes=MappingProxyType({m: tuple(MethodOutcome.from_dict(o)
                                                           for o in v)
                                                  for m, v in d["outcomes"].items()}),
                       summaries=MappingProxyType({m: MethodSummary.from_dict(s)
                                                   for m, s in d["summaries"].items()}),
                       comparisons=tuple(d["comparisons"]), seconds=float(d["seconds"]))
        except (KeyError, TypeError, ValueError) as err:
            raise ConfigError(f"not a counterfactual quality report ({type(err).__name__}: "
                              f"{err}); expected the JSON written by `python -m causalnav "
                              "evaluate BUNDLE --protocol counterfactuals`.") from None

    def to_json(self, path: str | os.PathLike) -> None:
        """Write :meth:`to_dict` as JSON (atomically)."""
        from .._io import write_text_atomic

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
            row.update({
                "solved": f"{s.solved}/{s.n}",
                "realised valid": f"{s.realised_valid}/{s.n}",
            })
            if sim:
                row["rater high"] = f"{s.rater_high}/{s.n}"
                row["rating gain"] = " / ".join(_fmt(v) for v in s.rating_gain.values())
            row.update({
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
                "ms / sample (median)": _fmt(None if s.seconds_median is None
                                             else 1000 * s.seconds_median, 1),
            })
            rows.append(row)
        return pd.DataFrame(rows)

    def to_markdown(self) -> str:
        """The report as Markdown: settings, the table, the computed statements."""
        c = self.config
        kind = ("SIMULATED data, hidden-rater ratings" if c.get("simulated")
                else "not simulated: no rater validity")
        lines = [f"# Counterfactual quality: {c.get('bundle')} ({kind})",
                 "",
                 f"{len(self.sample_ids)} held-out samples predicted low on {c['target']}; "
                 f"ε = {c['epsilon']:g}, m = {c['min_support']}, rotation rule "
                 f"{c['rotation']!r}, follower replayed. Every method's behaviour is "
                 "synthesized from the sample's own start and re-encoded by the model; see "
                 "docs/counterfactual-quality.md for the definitions.", ""]
        frame = self.summary_frame()
        cols = list(frame.columns)
        lines.append("| " + " | ".join(cols) + " |")
        lines.append("|" + "|".join("---" for _ in cols) + "|")
        for _, row in frame.iterrows():
            lines.append("| " + " | ".join("" if pd.isna(row[k]) else str(row[k])
                                           for k in cols) + " |")
        lines.append("")
        notes = [f"- {self.summaries[m].label}: {self.summaries[m].note}" for m in self.methods
                 if self.summaries[m].note]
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


# --------------------------------------------------------------------------------------------
# DiCE (optional)
# --------------------------------------------------------------------------------------------

def dice_available() -> bool:
    """True when ``dice-ml`` can be imported (a development dependency)."""
    try:
        import dice_ml  # noqa: F401
    except ImportError:
        return False
    return True


class _ParentModel:
    """``predict_proba`` over parent-interval rows: ``P(target = 1 | parents)`` of the CBN."""

    def __init__(self, space: "SearchSpace", targets: tuple[str, ...]):
        self.variables = list(space.variables)
        self.card = np.asarray(space.cardinality)
        self.table = np.min([space.probability[t] for t in targets], axis=0)

    def predict_proba(self, X) -> np.ndarray:
        if hasattr(X, "columns"):  # DiCE calls this ~10^3 times per sample with one row:
            # positional access when the columns are already in order (pandas' label
            # indexing costs ~4 ms a call)
            X = X.to_numpy() if list(X.columns) == self.variables else X[self.variables]
        a = np.asarray(X, dtype=float)
        idx = np.clip(np.rint(a).astype(int), 0, self.card - 1)
        p = self.table[tuple(idx.T)]
        return np.stack([1.0 - p, p], axis=1)

    def predict(self, X) -> np.ndarray:
        return (self.predict_proba(X)[:, 1] >= 0.5).astype(int)


@contextlib.contextmanager
def _seeded_globals(seed: int):
    """DiCE's genetic method draws from the global ``random``/``numpy`` RNGs: seed them for
    the call and put their states back afterwards (the caller's RNG is left as it was)."""
    np_state, py_state = np.random.get_state(), random.getstate()
    np.random.seed(seed)
    random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(np_state)
        random.setstate(py_state)


class _Dice:
    def __init__(self, space, targets, train_codes: pd.DataFrame, total_cfs: int,
                 random_state: int):
        import dice_ml

        self.space, self.total_cfs, self.seed = space, int(total_cfs), int(random_state)
        self.model = _ParentModel(space, targets)
        self.vary = [v for v in BEHAVIOUR_VARIABLES if v in space.variables]
        df = train_codes[list(space.variables)].astype(int).copy()
        df["_high"] = (train_codes[list(targets)] == 1).all(axis=1).astype(int).to_numpy()
        with _quiet():
            data = dice_ml.Data(dataframe=df, continuous_features=list(space.variables),
                                outcome_name="_high")
            m = dice_ml.Model(model=self.model, backend="sklearn")
            self.explainers = {meth: dice_ml.Dice(data, m, method=meth)
                               for meth in ("random", "genetic")}

    def best_in_reach(self, state: tuple[int, ...]) -> float:
        """The highest P(target) over the states DiCE may reach from ``state``."""
        idx = tuple(slice(None) if v in self.vary else int(x)
                    for v, x in zip(self.space.variables, state))
        return float(np.max(self.model.table[idx]))

    def propose(self, method: str, state: tuple[int, ...], epsilon: float
                ) -> tuple[list[tuple[int, ...]], str]:
        """DiCE's proposed parent states (DiCE order), only those with P > epsilon."""
        # DiCE's genetic initialisation draws random points of the varied subspace until it
        # has a population that reaches the threshold, and never stops when none does: check
        # the (small) subspace first, exactly, and answer for DiCE.
        if self.best_in_reach(state) < epsilon:
            return [], (f"no state DiCE may reach (behaviour variables varied, the rest held) "
                        f"has P >= {epsilon:g}")
        query = pd.DataFrame([dict(zip(self.space.variables, map(int, state)))])
        kwargs = dict(total_CFs=self.total_cfs, desired_class=1, features_to_vary=self.vary,
                      stopping_threshold=float(epsilon), verbose=False)
        if method == "random":
            kwargs["random_seed"] = self.seed
        try:
            with _quiet(), _seeded_globals(self.seed):
                r = self.explainers[method].generate_counterfactuals(query, **kwargs)
        except Exception as err:  # DiCE raises its own exception class when it finds none
            if "No counterfactuals found" in str(err):
                return [], "DiCE found no counterfactual"
            raise
        cfs = r.cf_examples_list[0].final_cfs_df
        if cfs is None or not len(cfs):
            return [], "DiCE found no counterfactual"
        a = np.rint(cfs[list(self.space.variables)].to_numpy(float)).astype(int)
        a = np.clip(a, 0, np.asarray(self.space.cardinality) - 1)
        p = self.model.predict_proba(a)[:, 1]
        keep = [tuple(int(x) for x in row) for row, q in zip(a, p) if q > epsilon]
        return keep, "" if keep else f"no DiCE proposal has P > {epsilon:g}"


@contextlib.contextmanager
def _quiet():
    """Silence DiCE's progress bar (stderr) and warnings for one call."""
    with warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()), \
            contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        yield


# --------------------------------------------------------------------------------------------
# What-If Tool's nearest counterfactual
# --------------------------------------------------------------------------------------------

def _canonical(frames: pd.DataFrame, grid: np.ndarray) -> np.ndarray:
    """Robot (x, y, heading) on ``grid`` (s from the first frame) in the start's goal frame.

    Origin at the robot's start, x toward the goal at t = 0, mirrored so the start
    misalignment lies on the positive side: trajectories from different scenes become
    comparable, and a mirror image (same Tbl. 1 features) is no different.
    """
    t = frames["t"].to_numpy(float)
    t = t - t[0]
    x, y = frames["robot_x"].to_numpy(float), frames["robot_y"].to_numpy(float)
    th = np.unwrap(frames["robot_theta"].to_numpy(float))
    gx, gy = float(frames["goal_x"].iloc[0]), float(frames["goal_y"].iloc[0])
    b0 = math.atan2(gy - y[0], gx - x[0])
    side = 1.0 if wrap_angle(np.array([b0 - th[0]]))[0] >= 0 else -1.0
    c, s = math.cos(b0), math.sin(b0)
    dx, dy = x - x[0], y - y[0]
    u, v = c * dx + s * dy, -s * dx + c * dy
    h = side * (th - b0)
    return np.stack([np.interp(grid, t, u), np.interp(grid, t, -side * v),
                     np.interp(grid, t, h)], axis=-1)


class _Nearest:
    """The What-If Tool's nearest counterfactual over the model's training samples."""

    def __init__(self, model, bundle, codes: pd.DataFrame, targets: tuple[str, ...]):
        train = codes.index[np.asarray(model.split_of(list(codes.index))) == "train"]
        rated = codes.loc[train]
        high = rated[(rated[list(targets)] == 1).all(axis=1)]
        rate = bundle.frame_rate
        step = 1.0 / rate if math.isfinite(rate) and rate > 0 else 0.2
        self.grid = np.arange(0.0, bundle.meta.window_s + 1e-9, step)
        self.ids = list(high.index)
        self.behaviours = [(int(high.at[s, _POS]), int(high.at[s, _ROT])) for s in self.ids]
        self.poses = (np.stack([_canonical(bundle.sample(s), self.grid) for s in self.ids])
                      if self.ids else np.zeros((0, len(self.grid), 3)))

    def nearest(self, frames: pd.DataFrame) -> tuple[tuple[int, int] | None, int, str]:
        """(behaviour, number of distinct behaviours tied at the minimum, training id)."""
        if not self.ids:
            return None, 0, ""
        q = _canonical(frames, self.grid)
        disp = np.hypot(*(self.poses[..., :2] - q[None, :, :2]).transpose(2, 0, 1)).mean(1)
        head = np.abs(wrap_angle(self.poses[..., 2] - q[None, :, 2])).mean(1)
        order = np.lexsort((np.arange(len(disp)), head, disp))
        best = order[0]
        tied = np.flatnonzero(np.isclose(disp, disp[best], rtol=0, atol=1e-9))
        return (self.behaviours[best], len({self.behaviours[i] for i in tied}),
                self.ids[best])


# --------------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------------

def _check(target, epsilon, min_support, rotation, anchors, dice_total_cfs) -> tuple:
    problems = []
    if not (isinstance(target, str) and target in CF_TARGETS):
        problems.append(f"target={target!r}: expected one of {', '.join(CF_TARGETS)}")
    if isinstance(epsilon, bool) or not isinstance(epsilon, (int, float)) \
            or not math.isfinite(epsilon) or not 0 < epsilon < 1:
        problems.append(f"epsilon={epsilon!r}: expected a number strictly between 0 and 1 "
                        "(the paper uses 0.9)")
    if isinstance(min_support, bool) or not isinstance(min_support, (int, np.integer)) \
            or min_support < 0:
        problems.append(f"min_support={min_support!r}: expected an integer >= 0 (the paper "
                        "uses 5)")
    try:
        check_rotation(rotation)
    except ConfigError as err:
        problems.append(str(err))
    anchors = tuple(anchors)
    bad = [a for a in anchors if a not in ANCHORS]
    if bad:
        problems.append(f"anchors {bad}: expected some of {', '.join(ANCHORS)}")
    if isinstance(dice_total_cfs, bool) or not isinstance(dice_total_cfs, (int, np.integer)) \
            or dice_total_cfs < 1:
        problems.append(f"dice_total_cfs={dice_total_cfs!r}: expected a positive integer")
    if problems:
        raise ConfigError("cannot build the counterfactual quality report:\n  - "
                          + "\n  - ".join(problems))
    return anchors


def counterfactual_quality(model, bundle: "Bundle", *, target: str = "competence",
                           epsilon: float = 0.9, min_support: int = 5,
                           rotation: str = "scale", anchors: Iterable[str] = ANCHORS,
                           dice_total_cfs: int = 4, random_state: int = 0,
                           sample_ids: Iterable[str] | None = None,
                           progress: bool | None = None) -> CFQualityReport:
    """Judge both search modes and the anchors on every held-out sample predicted low.

    Parameters
    ----------
    model : CausalModel
        Fitted with a held-out set (``test_size > 0``).
    bundle : Bundle
        The bundle the model was trained on.
    target : {"competence", "intention", "both"}
        Samples predicted low on it (for ``"both"``: low on either outcome) are judged;
        success is ``P > epsilon`` for every target outcome.
    epsilon, min_support
        The search thresholds (paper: 0.9, 5).
    rotation : {"scale", "clip"}
        The synthesis' rotation rule, for every method.
    anchors : iterable of str
        Which of :data:`ANCHORS` to run. DiCE methods are reported as unavailable (not an
        error) when ``dice-ml`` is not installed.
    dice_total_cfs : int
        Counterfactuals DiCE is asked for per sample.
    random_state : int
        DiCE's seed (the only randomness; the rater is used through exact expectations).
    sample_ids : iterable of str, optional
        Restrict to these held-out predicted-low samples (default: all of them).
    progress : bool, optional
        A progress bar on stderr; None: only when stderr is a terminal.

    Returns
    -------
    CFQualityReport

    Raises
    ------
    ConfigError
        Bad settings, a model without a held-out set, or held-out samples missing from
        the bundle.
    """
    t_start = time.perf_counter()
    anchors = _check(target, epsilon, min_support, rotation, anchors, dice_total_cfs)
    epsilon, min_support = float(epsilon), int(min_support)
    targets = OUTCOMES if target == "both" else (target,)
    test_ids = tuple(getattr(model, "test_ids_", ()))
    if not test_ids:
        raise ConfigError("the model has no held-out samples (trained with test_size=0); the "
                          "report judges held-out samples predicted low -- train with a "
                          "held-out set (the default test_size=120).")
    pred = model.predict(bundle)
    pred = pred[pred["sample_id"].isin(set(test_ids))]
    if not len(pred):
        raise ConfigError(f"none of the model's {len(test_ids)} held-out samples (e.g. "
                          f"{test_ids[0]!r}) is in this bundle; pass the bundle the model was "
                          "trained on.")
    low = (pred[[f"{t}_pred" for t in targets]] == 0).any(axis=1)
    ids = pred.loc[low, "sample_id"].astype(str).tolist()
    if sample_ids is not None:
        wanted = [str(s) for s in sample_ids]
        unknown = [s for s in wanted if s not in set(ids)]
        if unknown:
            raise ConfigError(f"{len(unknown)} sample id(s) are not held-out samples predicted "
                              f"low on {target} (first: {unknown[0]!r}); {len(ids)} are, e.g. "
                              f"{ids[:3]}.")
        ids = [s for s in ids if s in set(wanted)]

    space = search_space(model, target)
    V = space.variables
    index = space._index
    crit = np.asarray(index.criterion_for(targets)).reshape(space.cardinality)
    sup = space.support
    loglik = parent_log_likelihood(model, V)
    codes = model.encode(bundle)
    simulated = bool(bundle.is_simulated)
    rater = None
    if simulated:
        from ..data.simulate.rater import HiddenRater

        rater = HiddenRater.from_bundle(bundle)

    methods = ["realisable", "paper", *[m for m in METHODS if m in anchors]]
    want_dice = any(m.startswith("dice_") for m in methods)
    dice, dice_note = None, ""
    if want_dice:
        if dice_available():
            rated = codes.loc[np.asarray(model.split_of(list(codes.index))) == "train"]
            rated = rated.dropna(subset=list(targets))
            dice = _Dice(space, targets, rated, dice_total_cfs, random_state)
            if not dice.vary:
                dice, dice_note = None, ("the target's parents include no behaviour "
                                         "variable; DiCE has nothing to vary")
        else:
            dice_note = ("dice-ml is not installed (a development dependency: pip install "
                         "-r requirements-dev.txt); not run")
    t0 = time.perf_counter()
    nearest = _Nearest(model, bundle, codes, targets) if "wit_nearest" in methods else None
    wit_index_s = time.perf_counter() - t0

    def valid(state: tuple) -> bool:
        return bool(crit[state] > epsilon and sup[state] > min_support)

    def ll(state: tuple) -> float | None:
        v = float(loglik[state])
        return v if math.isfinite(v) else None

    outcomes: dict[str, list[MethodOutcome]] = {m: [] for m in methods}
    from tqdm.auto import tqdm

    bar = tqdm(ids, desc="counterfactual quality", file=sys.stderr, leave=False,
               dynamic_ncols=True, disable=None if progress is None else not progress)
    for sid in bar:
        row = codes.loc[sid]
        start = tuple(int(row[v]) for v in V)
        own_b = (int(row[_POS]), int(row[_ROT]))
        t = time.perf_counter()
        paper = search(space, start, target=target, epsilon=epsilon, min_support=min_support)
        t_paper = time.perf_counter() - t
        if paper.status == "already_high":
            for m in methods:
                outcomes[m].append(MethodOutcome(sid, m, "already_high",
                                                 sample_log_likelihood=ll(start)))
            continue
        t = time.perf_counter()
        bs = behaviour_space(model, bundle, sid, rotation=rotation)
        real = search_realisable(space, bs, start, target=target, epsilon=epsilon,
                                 min_support=min_support, paper=paper)
        t_real = time.perf_counter() - t
        realised_of = bs.realised(V)  # behaviour -> realised parent state

        cache: dict = {}

        def judge(method, behaviour, searched, seconds, diversity, div_real, note=""):
            if behaviour is None:
                return MethodOutcome(sid, method, "no_solution", seconds=seconds, note=note,
                                     sample_log_likelihood=ll(start))
            if behaviour not in cache:
                cache[behaviour] = synthesize(model, bundle, sid, dict(zip(
                    BEHAVIOUR_VARIABLES, behaviour)), target=target, rotation=rotation)
            cf = cache[behaviour]
            rs = tuple(int(cf.realised_state[v]) for v in V)
            rating_o, rating_c, high = {}, {}, None
            if rater is not None:
                high = True
                for o in targets:
                    rating_o[o] = orig_ratings[o]
                    rating_c[o], p_high = expected_rating(rater, cf.frames, o,
                                                          cf.occupancy_map)
                    high = high and p_high > 0.5
            return MethodOutcome(
                sid, method, "solved", behaviour=tuple(behaviour),
                searched_state=None if searched is None else dict(zip(V, map(int, searched))),
                realised_state=dict(zip(V, rs)),
                realised_probability=float(cf.realised_probability),
                realised_support=int(cf.realised_support), realised_valid=valid(rs),
                clusters_changed=sum(a != b for a, b in zip(behaviour, own_b)),
                parents_changed=sum(a != b for a, b in zip(rs, start)),
                steps=sum(abs(a - b) for a, b in zip(behaviour, own_b)),
                proximity=trajectory_proximity(cf.original, cf.frames),
                log_likelihood=ll(rs), sample_log_likelihood=ll(start),
                rating_original=rating_o, rating_counterfactual=rating_c, rater_high=high,
                diversity=diversity, diversity_realised=div_real, seconds=seconds, note=note)

        orig_ratings = {}
        if rater is not None:
            original = bundle.sample(sid)
            scene = original["scene_id"].iloc[0] if "scene_id" in original else ""
            omap = bundle.maps.get(scene) if isinstance(scene, str) and scene else None
            for o in targets:
                orig_ratings[o] = expected_rating(rater, original, o, omap)[0]

        def realised_valid_b(b) -> bool:
            return valid(tuple(int(x) for x in realised_of[b]))

        # realisable: behaviours at the solution's depth (L1 on the grid) that qualify
        if real.status == "solved":
            b = tuple(real.solution[v] for v in BEHAVIOUR_VARIABLES)
            lvl = minimal_solutions(real, space, bs)
            outcomes["realisable"].append(judge("realisable", b, tuple(
                real.realised_state[v] for v in V), t_real, len(lvl), len(lvl)))
        else:
            outcomes["realisable"].append(judge("realisable", None, None, t_real, None, None))
        # paper: states at the solution's depth in its tier that pass Alg. 2's test
        if paper.status == "solved":
            sol = tuple(paper.solution[v] for v in V)
            lvl = minimal_solutions(paper, space)
            beh = {(n[V.index(_POS)], n[V.index(_ROT)]) for n in lvl}
            b = (sol[V.index(_POS)], sol[V.index(_ROT)])
            outcomes["paper"].append(judge("paper", b, sol, t_paper, len(lvl),
                                           sum(realised_valid_b(x) for x in beh)))
        else:
            outcomes["paper"].append(judge("paper", None, None, t_paper, None, None))
        # DiCE
        for m in ("dice_random", "dice_genetic"):
            if m not in methods:
                continue
            if dice is None:
                outcomes[m].append(MethodOutcome(sid, m, "no_solution", note=dice_note))
                continue
            t = time.perf_counter()
            proposals, note = dice.propose(m.split("_")[1], start, epsilon)
            secs = time.perf_counter() - t
            if not proposals:
                outcomes[m].append(judge(m, None, None, secs, None, None, note))
                continue
            behs = [(p[V.index(_POS)], p[V.index(_ROT)]) for p in proposals]
            dist = [abs(b[0] - own_b[0]) + abs(b[1] - own_b[1]) for b in behs]
            k = int(np.argmin(dist))  # fewest steps, DiCE's order among ties
            at_min = {b for b, d in zip(behs, dist) if d == dist[k]}
            outcomes[m].append(judge(m, behs[k], proposals[k], secs, len(at_min),
                                     sum(realised_valid_b(x) for x in at_min)))
        # What-If Tool's nearest counterfactual
        if nearest is not None:
            t = time.perf_counter()
            b, n_tied, tid = nearest.nearest(bundle.sample(sid))
            secs = time.perf_counter() - t
            if b is None:
                outcomes["wit_nearest"].append(judge("wit_nearest", None, None, secs, None,
                                                     None, "no training sample is rated high"))
            else:
                outcomes["wit_nearest"].append(judge(
                    "wit_nearest", b, None, secs, n_tied, int(realised_valid_b(b)),
                    f"nearest training sample {tid}"))

    bar.close()
    summaries = {}
    for m in methods:
        available = not (m.startswith("dice_") and dice is None)
        summaries[m] = _summarise(m, outcomes[m], targets, simulated, available,
                                  "" if available else dice_note)
    comparisons: list = []
    for m in methods[1:]:
        if summaries[m].available:
            comparisons.extend(_compare(outcomes["realisable"], outcomes[m], m, targets,
                                        simulated))
    config = {
        "target": target, "targets": list(targets), "epsilon": epsilon,
        "min_support": min_support, "rotation": rotation, "follower": "replay",
        "anchors": list(anchors), "dice_available": dice_available(),
        "dice_total_cfs": int(dice_total_cfs), "random_state": int(random_state),
        "model": getattr(model, "data_", {}).get("name") if isinstance(
            getattr(model, "data_", None), Mapping) else None,
        "bundle": bundle.meta.name, "simulated": simulated, "held_out": len(test_ids),
        "predicted_low": len(ids), "wit_index_seconds": wit_index_s,
        "rater": ("the population-average hidden rater (bias 0, sensitivity 1); expected "
                  "rating and P(rating >= 4) computed exactly over the rating noise, no "
                  "random draws; 'rated high' = P(rating >= 4) > 0.5 in every target "
                  "outcome") if simulated else None,
    }
    return CFQualityReport(
        config=MappingProxyType(config), sample_ids=tuple(ids), methods=tuple(methods),
        outcomes=MappingProxyType({m: tuple(v) for m, v in outcomes.items()}),
        summaries=MappingProxyType(summaries), comparisons=tuple(comparisons),
        seconds=time.perf_counter() - t_start)


def report_markdown_path(json_path: str | os.PathLike) -> str:
    """The Markdown file written next to a report's JSON: ``CF.json`` -> ``CF.md``."""
    root, ext = os.path.splitext(os.fspath(json_path))
    return (root if ext.lower() == ".json" else os.fspath(json_path)) + ".md"
