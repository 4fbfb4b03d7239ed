"""The simulated user study: phases, mixed model, run_study()."""

from __future__ import annotations

import functools
import json
import math
import os
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from .._io import write_text_atomic
from .._validation import Problems, check_choice, check_epsilon, check_int, check_min_support
from ..exceptions import ConfigError
from ..vocabulary import FOLLOWER_MODES, MODES, RANDOM_EFFECTS
from .cv import _progress
from .metrics import PAPER_STUDY, _from_json_float, _json_float
from .result import _jsonable

if TYPE_CHECKING:  # pragma: no cover
    from ..data.format import Bundle


__all__ = [
    "StudyPhase",
    "StudyResult",
    "run_study",
    "fit_mixed_model",
]


#: The two study phases: which held-out scenarios each draws from (competence, predicted low).
STUDY_PHASES = MappingProxyType(
    {
        "H1": "the model correctly predicts low competence (rated low, predicted low)",
        "H2": "the model erroneously predicts low competence (rated high, predicted low)",
    }
)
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

    @classmethod
    def from_dict(cls, d: Mapping) -> MixedModelFit:
        """The inverse of :meth:`to_dict` (null numbers are NaN)."""
        return cls(
            random_effects=str(d["random_effects"]),
            **{k: _from_json_float(d[k]) for k in ("effect", "se", "F", "p", "intercept")},
            variance=MappingProxyType({k: _from_json_float(v) for k, v in d["variance"].items()}),
            converged=bool(d["converged"]),
            n_obs=int(d["n_obs"]),
            warnings=tuple(d.get("warnings", ())),
        )

    def to_dict(self) -> dict:
        return {
            "random_effects": self.random_effects,
            "effect": _json_float(self.effect),
            "se": _json_float(self.se),
            "F": _json_float(self.F),
            "df": [1, None],
            "p": _json_float(self.p),
            "intercept": _json_float(self.intercept),
            "variance": {k: _json_float(v) for k, v in self.variance.items()},
            "converged": self.converged,
            "n_obs": self.n_obs,
            "warnings": list(self.warnings),
        }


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

    check_choice("random_effects", random_effects, RANDOM_EFFECTS)
    df = pd.DataFrame(
        {
            "rating": ratings["rating"].astype(float).to_numpy(),
            "cf": (ratings["condition"] == "counterfactual").astype(float).to_numpy(),
            "scenario": ratings["scenario"].astype(str).to_numpy(),
            "rater": ratings["rater"].astype(str).to_numpy(),
        }
    )
    df["pair"] = df["rater"] + "|" + df["scenario"]
    df["all"] = 1
    caught: list[str] = []
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        if random_effects == "crossed":
            model = smf.mixedlm(
                "rating ~ cf",
                df,
                groups="all",
                re_formula="0",
                vc_formula={
                    "scenario": "0 + C(scenario)",
                    "rater": "0 + C(rater)",
                    "rater_x_scenario": "0 + C(pair)",
                },
            )
        else:
            model = smf.mixedlm(
                "rating ~ cf",
                df,
                groups="scenario",
                re_formula="1",
                vc_formula={"rater_in_scenario": "0 + C(rater)"},
            )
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
    return MixedModelFit(
        random_effects,
        effect,
        se,
        float(z * z),
        float(fit.pvalues["cf"]),
        float(fit.fe_params["Intercept"]),
        MappingProxyType(variance),
        bool(fit.converged),
        int(len(df)),
        tuple(caught),
    )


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

    @classmethod
    def from_dict(cls, name: str, d: Mapping) -> StudyPhase:
        """The inverse of :meth:`to_dict`."""
        ratings = pd.DataFrame(
            list(d.get("ratings", ())), columns=["rater", "scenario", "condition", "rating"]
        )
        return cls(
            name=name,
            description=str(d.get("description", "")),
            scenarios=tuple(d["scenarios"]),
            counterfactuals=tuple(d.get("counterfactuals", ())),
            candidates=int(d["candidates"]),
            skipped=int(d["skipped_no_solution"]),
            ratings=ratings,
            mean=MappingProxyType({c: _from_json_float(d["mean"][c]) for c in CONDITIONS}),
            se=MappingProxyType({c: _from_json_float(d["se"][c]) for c in CONDITIONS}),
            improvement_pct=_from_json_float(d["improvement_pct"]),
            fit=None if d.get("mixed_model") is None else MixedModelFit.from_dict(d["mixed_model"]),
        )

    def to_dict(self) -> dict:
        return {
            "description": self.description,
            "scenarios": list(self.scenarios),
            "n_scenarios": len(self.scenarios),
            "candidates": self.candidates,
            "skipped_no_solution": self.skipped,
            "n_raters": int(self.ratings["rater"].nunique()) if len(self.ratings) else 0,
            "mean": {c: _json_float(self.mean[c]) for c in CONDITIONS},
            "se": {c: _json_float(self.se[c]) for c in CONDITIONS},
            "improvement_pct": _json_float(self.improvement_pct),
            "mixed_model": None if self.fit is None else self.fit.to_dict(),
            "counterfactuals": [_jsonable(c) for c in self.counterfactuals],
            # pandas-stubs types an itertuples() field as any scalar (None, str, ...)
            "ratings": [
                {
                    "rater": r.rater,
                    "scenario": r.scenario,
                    "condition": r.condition,
                    "rating": int(r.rating),  # type: ignore[arg-type]  # see above
                }
                for r in self.ratings.itertuples()
            ],
        }


@dataclass(frozen=True, eq=False)
class StudyResult:
    """The simulated user study: H1 and H2 phases, our simulated raters beside the paper's
    humans (``PAPER_STUDY``)."""

    phases: Mapping[str, StudyPhase]
    config: Mapping[str, Any]
    seconds: float

    @property
    def paper_humans(self) -> dict:
        """The paper's human study per phase: mean and SE per condition, improvement, F, p."""
        return {
            k: {
                "mean": {"original": v["original"][0], "counterfactual": v["counterfactual"][0]},
                "se": {"original": v["original"][1], "counterfactual": v["counterfactual"][1]},
                "improvement_pct": v["improvement_pct"],
                "F": v["F"],
                "df": list(v["df"]),
                "p": v["p"],
            }
            for k, v in PAPER_STUDY.items()
        }

    def to_dict(self) -> dict:
        from .._version import __version__

        return {
            "kind": "simulated user study (hidden-rater model, not humans)",
            "phases": {k: p.to_dict() for k, p in self.phases.items()},
            "paper_humans": self.paper_humans,
            "config": _jsonable(self.config),
            "seconds": self.seconds,
            "causalnav_version": __version__,
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> StudyResult:
        """Read back :meth:`to_dict` (a ``study`` STUDY.json)."""
        try:
            return cls(
                phases=MappingProxyType(
                    {k: StudyPhase.from_dict(k, v) for k, v in d["phases"].items()}
                ),
                config=MappingProxyType(dict(d.get("config", {}))),
                seconds=float(d.get("seconds", 0.0)),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise ConfigError(
                f"not a study STUDY.json ({type(err).__name__}: {err}); "
                "write one with StudyResult.to_json."
            ) from None

    def summary_frame(self) -> pd.DataFrame:
        """One row per phase of our simulated raters: mean ± SE per condition, improvement,
        the mixed model's F and p (what the Evaluation page shows)."""
        rows = []
        for name, ph in self.phases.items():
            rows.append(
                {
                    "phase": name,
                    "original": _pm(ph.mean["original"], ph.se["original"]),
                    "counterfactual": _pm(ph.mean["counterfactual"], ph.se["counterfactual"]),
                    "improvement %": ph.improvement_pct,
                    "F": None if ph.fit is None else ph.fit.F,
                    "p": "n/a" if ph.fit is None else _p_text(ph.fit.p),
                }
            )
        return pd.DataFrame(
            rows, columns=["phase", "original", "counterfactual", "improvement %", "F", "p"]
        )

    def to_json(self, path: str | os.PathLike | None = None, indent: int = 1) -> str:
        text = json.dumps(self.to_dict(), indent=indent, allow_nan=False)
        if path is not None:
            write_text_atomic(path, text + "\n")
        return text

    def to_markdown(self) -> str:
        """Our simulated raters and the paper's humans, side by side (clearly labelled)."""
        lines = [
            "| Phase | Who | Original | Counterfactual | Improvement | F | p |",
            "|---|---|---|---|---|---|---|",
        ]
        for name in STUDY_PHASES:
            ph = self.phases.get(name)
            if ph is not None:
                f = ph.fit
                lines.append(
                    f"| {name} | simulated raters (ours, {ph.ratings['rater'].nunique()} raters,"
                    f" {len(ph.scenarios)} scenarios) | "
                    f"{_pm(ph.mean['original'], ph.se['original'])}"
                    f" | {_pm(ph.mean['counterfactual'], ph.se['counterfactual'])} | "
                    f"{_pct(ph.improvement_pct)} | "
                    f"{'n/a' if f is None else f'{f.F:.2f}'} | "
                    f"{'n/a' if f is None else _p_text(f.p)} |"
                )
            h = PAPER_STUDY[name]
            lines.append(
                f"| {name} | paper's humans (40 Prolific participants, 10 scenarios) | "
                f"{h['original'][0]:.2f} ± {h['original'][1]:.2f} | "
                f"{h['counterfactual'][0]:.2f} ± {h['counterfactual'][1]:.2f} | "
                f"+{h['improvement_pct']:.0f} % | {h['F']:.2f} (df 1, 399) | "
                f"{h['p']} |"
            )
        lines.append("")
        lines.append(
            "Mean ± SE of the 1–5 competence ratings. Ours: simulated raters (the "
            "hidden-rater model of the simulated bundle), linear mixed model with "
            f"{self.config.get('random_effects')} random effects, F = Wald z² "
            f"(1 df); counterfactuals from the {self.config.get('mode', 'paper')} "
            "search. Paper: real people on real SEAN TOGETHER videos."
        )
        return "\n".join(lines)


def _pm(m, se) -> str:
    return "n/a" if math.isnan(m) else f"{m:.2f} ± {se:.2f}"


def _pct(v) -> str:
    return "n/a" if math.isnan(v) else f"{v:+.0f} %"


def _p_text(p) -> str:
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}"


def _mean_se(values: np.ndarray | pd.Series) -> tuple[float, float]:
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return float("nan"), float("nan")
    se = float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else float("nan")
    return float(v.mean()), se


def _default_counterfactual(
    model,
    bundle,
    sample_id,
    *,
    epsilon,
    min_support,
    follower,
    random_state,
    mode="realisable",
    feasibility="all",
):
    """Search a competence counterfactual (``mode``) and synthesize its behaviour.

    Returns a :class:`causalnav.search.trajectory.Counterfactual`, or None when there is no
    solution.
    """
    from ..search.explain import explain_sample
    from ..search.synthesis import synthesize

    ex = explain_sample(
        model,
        bundle,
        sample_id,
        target="competence",
        epsilon=epsilon,
        min_support=min_support,
        mode=mode,
        feasibility=feasibility,
    )
    if ex.status != "solved":
        return None
    return synthesize(
        model,
        bundle,
        sample_id,
        ex.result,
        target="competence",
        follower=follower,
        random_state=random_state,
    )


def run_study(
    model,
    bundle: Bundle,
    *,
    n_scenarios: int = 10,
    n_raters: int = 40,
    epsilon: float = 0.9,
    min_support: int = 5,
    follower: str = "replay",
    random_effects: str = "crossed",
    random_state: int = 0,
    counterfactual: Callable | None = None,
    mode: str = "realisable",
    progress: bool | None = None,
    feasibility="all",
) -> StudyResult:
    """The paper's user study with simulated raters (bundles made by the simulator only).

    From the model's held-out samples predicted low on competence, draw ``n_scenarios``
    rated low (H1: correct) and ``n_scenarios`` rated high (H2: wrong) for which the
    counterfactual search finds a solution; synthesize the counterfactual behaviour
    (:mod:`causalnav.search.synthesis`); ``n_raters`` new simulated raters per phase (the bundle's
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
    feasibility : {"all", "map", "none"} or FeasibilityLimits, default "all"
        The realisable search's feasibility checks (walls, people, kinematics;
        :func:`causalnav.search.explain.explain_sample`): by default the study shows
        raters counterfactuals a robot could execute.

    Raises
    ------
    ConfigError
        The bundle has no hidden rater (not simulated), the model has no held-out set, or
        the settings are impossible.
    """
    from .._random import check_random_state
    from ..data.simulate.rater import HiddenRater

    t0 = time.perf_counter()
    rater = HiddenRater.from_bundle(bundle)  # ConfigError for a bundle without it
    problems = Problems("cannot run the study")
    problems.check(check_int, "n_scenarios", n_scenarios, low=1)
    problems.check(check_int, "n_raters", n_raters, low=1)
    problems.check(check_epsilon, epsilon)
    problems.check(check_min_support, min_support)
    problems.check(check_choice, "follower", follower, FOLLOWER_MODES)
    problems.check(check_choice, "random_effects", random_effects, RANDOM_EFFECTS)
    problems.check(check_int, "random_state", random_state)
    problems.check(check_choice, "mode", mode, MODES)
    problems.raise_if_any()
    test_ids = tuple(getattr(model, "test_ids_", ()))
    if not test_ids:
        raise ConfigError(
            "the model has no held-out samples (trained with test_size=0); the "
            "study draws its scenarios from the held-out set -- train with a "
            "held-out set (the default test_size=120)"
        )
    make = counterfactual or functools.partial(
        _default_counterfactual, mode=mode, feasibility=feasibility
    )
    rng = check_random_state(int(random_state))
    pred = model.predict(bundle)
    pred = pred[pred["sample_id"].isin(set(test_ids))]
    if len(pred) == 0:
        raise ConfigError(
            f"none of the model's {len(test_ids)} held-out samples (e.g. "
            f"{test_ids[0]!r}) is in this bundle; pass the bundle the model was "
            "trained on"
        )
    low = pred["competence_pred"] == 0
    truth = pred["competence_true"]
    cells = {
        "H1": pred[low & (truth == 0)]["sample_id"].tolist(),
        "H2": pred[low & (truth == 1)]["sample_id"].tolist(),
    }
    bar = _progress(2 * n_scenarios, "study scenarios", progress)
    phases = {}
    try:
        for name, pool in cells.items():
            order = rng.permutation(len(pool))
            chosen: list[Any] = []  # what `make` returns (a Counterfactual by default)
            cfs, skipped = [], 0
            for i in order:
                if len(chosen) == n_scenarios:
                    break
                cf = make(
                    model,
                    bundle,
                    pool[i],
                    epsilon=epsilon,
                    min_support=min_support,
                    follower=follower,
                    random_state=int(rng.integers(2**31 - 1)),
                )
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
                    for cond, frames in (("original", cf.original), ("counterfactual", cf.frames)):
                        r = rater.rate(
                            frames, person, rng, occupancy_map=getattr(cf, "occupancy_map", None)
                        )
                        rows.append((person.participant_id, sid, cond, int(r.competence)))
            ratings = pd.DataFrame(rows, columns=["rater", "scenario", "condition", "rating"])
            mean, se = {}, {}
            for cond in CONDITIONS:
                mean[cond], se[cond] = _mean_se(ratings.loc[ratings["condition"] == cond, "rating"])
            improvement = (
                100.0 * (mean["counterfactual"] - mean["original"]) / mean["original"]
                if len(ratings)
                else float("nan")
            )
            fit = fit_mixed_model(ratings, random_effects) if len(chosen) >= 2 else None
            phases[name] = StudyPhase(
                name=name,
                description=STUDY_PHASES[name],
                scenarios=tuple(str(cf.sample_id) for cf in chosen),
                counterfactuals=tuple(cfs),
                candidates=len(pool),
                skipped=skipped,
                ratings=ratings,
                mean=MappingProxyType(mean),
                se=MappingProxyType(se),
                improvement_pct=float(improvement),
                fit=fit,
            )
    finally:
        bar.close()
    config = {
        "n_scenarios": n_scenarios,
        "n_raters": n_raters,
        "epsilon": epsilon,
        "min_support": min_support,
        "follower": follower,
        "random_effects": random_effects,
        "random_state": int(random_state),
        "target": "competence",
        "held_out": len(test_ids),
        "mode": mode if counterfactual is None else "custom",
        "feasibility": (
            None
            if counterfactual is not None or mode != "realisable"
            else feasibility
            if isinstance(feasibility, str)
            else feasibility.to_dict()
        ),
    }
    return StudyResult(MappingProxyType(phases), MappingProxyType(config), time.perf_counter() - t0)
