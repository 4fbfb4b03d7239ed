"""Does the data agree with the DAG? (docs/structure.md)

Four checks of a CBN structure against the discretized training data of a bundle:

* **implied independencies** -- every local Markov statement of the DAG
  (:func:`~causalnav.model.learn.implied_independencies`), tested with a G-test
  (:func:`g_test`) and the Benjamini-Hochberg false-discovery-rate correction; a test with
  fewer than 5 samples per cell of its table carries a warning;
* **learned structures** -- hill climbing (BIC, BDeu) and PC from pgmpy, constrained by the
  tiers of :func:`~causalnav.model.learn.tiers_of`, compared with the expert DAG edge by edge
  (:func:`compare_edges`);
* **edge strength** -- the fraction of bootstrap resamples in which hill climbing (BIC)
  learns each edge in either direction (:func:`bootstrap_strength`, as bnlearn's
  ``boot.strength``);
* **prediction** -- LOPO F1 of the expert DAG and of every learned DAG on the same folds
  (:func:`~causalnav.evaluation.cv.lopo_structures`).

:func:`check_structure` runs them all and returns a :class:`StructureReport`.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd

from .._validation import check_int, check_interval
from ..exceptions import ConfigError

__all__ = [
    "MIN_PER_CELL",
    "IndependenceTest",
    "EdgeComparison",
    "EdgeStrength",
    "StructureReport",
    "g_test",
    "test_independencies",
    "compare_edges",
    "bootstrap_strength",
    "check_structure",
]

#: Fewer samples than this per cell of a test's table gets a warning (the chi-square rule of
#: thumb: expected counts of at least 5).
MIN_PER_CELL = 5

Edge = tuple[str, str]


# --- implied independencies ------------------------------------------------------------------


def g_test(
    x: np.ndarray, y: np.ndarray, z: np.ndarray, cards: Sequence[int]
) -> tuple[float, int, float]:
    """G-test (log-likelihood ratio) of X ⊥ Y | Z on integer codes.

    The statistic is summed over the strata of Z that occur; each contributes
    (rows - 1) x (columns - 1) degrees of freedom over the rows and columns it has (the
    "adjusted" degrees of freedom of pgmpy and bnlearn). No continuity correction.

    Parameters
    ----------
    x, y : ndarray of shape (n,), int
    z : ndarray of shape (n, k), int
        The conditioning variables (k may be 0).
    cards : sequence of int
        Cardinalities of x, y, then each column of z.

    Returns
    -------
    (statistic, dof, p_value)
        ``p_value`` is NaN when ``dof`` is 0 (no stratum has two rows and two columns).

    Examples
    --------
    >>> x = np.array([0, 0, 1, 1] * 25); y = np.array([0, 1, 0, 1] * 25)
    >>> g_test(x, y, np.zeros((100, 0), dtype=int), (2, 2))
    (0.0, 1, 1.0)
    """
    from scipy import special, stats

    kx, ky = int(cards[0]), int(cards[1])
    if z.shape[1]:
        strata = np.ravel_multi_index(tuple(z.T), tuple(int(c) for c in cards[2:]))
        strata = np.unique(strata, return_inverse=True)[1].ravel()
    else:
        strata = np.zeros(len(x), dtype=np.int64)
    n_strata = int(strata.max()) + 1 if len(x) else 0
    observed = np.bincount((strata * kx + x) * ky + y, minlength=n_strata * kx * ky)
    observed = observed.reshape(n_strata, kx, ky).astype(float)
    rows = observed.sum(axis=2, keepdims=True)
    cols = observed.sum(axis=1, keepdims=True)
    n = observed.sum(axis=(1, 2), keepdims=True)  # every stratum here occurs: n > 0
    expected = rows * cols / n
    statistic = float(
        2.0 * (special.xlogy(observed, observed) - special.xlogy(observed, expected)).sum()
    )
    statistic = max(statistic, 0.0)  # rounding can give -1e-13
    dof = int(
        ((rows[:, :, 0] > 0).sum(axis=1) - 1).clip(min=0)
        @ ((cols[:, 0, :] > 0).sum(axis=1) - 1).clip(min=0)
    )
    p = float(stats.chi2.sf(statistic, dof)) if dof > 0 else float("nan")
    return statistic, dof, p


@dataclass(frozen=True)
class IndependenceTest:
    """One implied independence ``x ⊥ y | given`` tested on the data.

    ``table`` is the shape of its contingency table (x, y, then each of ``given``);
    ``p_adjusted`` the Benjamini-Hochberg adjusted p-value; ``rejected`` = the data
    contradicts the statement at the report's FDR; ``warning`` says why the p-value is not
    to be trusted (too few samples per cell, no degrees of freedom), or is None.
    """

    x: str
    y: str
    given: tuple[str, ...]
    statistic: float
    dof: int
    p_value: float
    p_adjusted: float
    rejected: bool
    n: int
    table: tuple[int, ...]
    warning: str | None = None

    @property
    def statement(self) -> str:
        given = f" | {', '.join(self.given)}" if self.given else ""
        return f"{self.x} ⊥ {self.y}{given}"

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["given"], d["table"] = list(self.given), list(self.table)
        for k in ("statistic", "p_value", "p_adjusted"):
            d[k] = None if math.isnan(d[k]) else float(d[k])
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> IndependenceTest:
        def nan(v) -> float:
            return float("nan") if v is None else float(v)

        return cls(
            str(d["x"]),
            str(d["y"]),
            tuple(d["given"]),
            nan(d["statistic"]),
            int(d["dof"]),
            nan(d["p_value"]),
            nan(d["p_adjusted"]),
            bool(d["rejected"]),
            int(d["n"]),
            tuple(int(t) for t in d["table"]),
            d.get("warning"),
        )


def _table_warning(n: int, table: Sequence[int], dof: int) -> str | None:
    cells = math.prod(table)
    shape = " × ".join(str(t) for t in table)
    if dof == 0:
        return (
            f"n = {n} for a {shape} table: no stratum has two rows and two columns, so "
            "there is no test (p-value undefined)"
        )
    if n < MIN_PER_CELL * cells:
        return (
            f"n = {n} for a {shape} table ({cells:,} cells, fewer than {MIN_PER_CELL} "
            "samples per cell): the chi-square approximation is unreliable"
        )
    return None


def test_independencies(
    codes: pd.DataFrame,
    statements: Sequence[tuple[str, str, Sequence[str]]],
    cardinality: Mapping[str, int],
    *,
    alpha: float = 0.05,
) -> tuple[IndependenceTest, ...]:
    """G-test every statement on ``codes``; Benjamini-Hochberg FDR over them all.

    Parameters
    ----------
    codes : DataFrame of integer codes, one column per variable (no missing values)
    statements : sequence of (x, y, given)
        E.g. :func:`~causalnav.model.learn.implied_independencies`.
    cardinality : mapping of variable -> number of intervals
    alpha : float
        The false discovery rate; a statement is rejected when its adjusted p-value is below.
        Statements without a p-value (no degrees of freedom) take no part in the correction.

    Returns
    -------
    tuple of IndependenceTest, in the order of ``statements``.
    """
    from scipy.stats import false_discovery_control

    raw = []
    for x, y, given in statements:
        given = tuple(given)
        cols = [x, y, *given]
        values = codes[cols].to_numpy(dtype=np.int64)
        table = tuple(int(cardinality[c]) for c in cols)
        g, dof, p = g_test(values[:, 0], values[:, 1], values[:, 2:], table)
        raw.append((x, y, given, g, dof, p, len(values), table))
    ps = np.array([r[5] for r in raw], dtype=float)
    adjusted = np.full(len(ps), np.nan)
    ok = np.isfinite(ps)
    if ok.any():
        adjusted[ok] = false_discovery_control(ps[ok], method="bh")
    return tuple(
        IndependenceTest(
            x,
            y,
            given,
            g,
            dof,
            p,
            float(adj),
            bool(np.isfinite(adj) and adj < alpha),
            n,
            table,
            _table_warning(n, table, dof),
        )
        for (x, y, given, g, dof, p, n, table), adj in zip(raw, adjusted)
    )


# --- learned structures ----------------------------------------------------------------------


@dataclass(frozen=True)
class EdgeComparison:
    """A learned DAG next to the expert one, edge by edge.

    ``agreed``: in both, same direction; ``reversed``: in both, opposite directions (listed as
    learned); ``missing``: expert only; ``extra``: learned only. ``shd`` (structural Hamming
    distance) = missing + extra + reversed; ``skeleton_shd`` ignores direction (missing +
    extra). ``usable`` says whether the learned DAG is a valid CBN structure (every outcome
    has a parent); ``note`` why not.
    """

    method: str
    edges: tuple[Edge, ...]
    agreed: tuple[Edge, ...]
    missing: tuple[Edge, ...]
    extra: tuple[Edge, ...]
    reversed: tuple[Edge, ...]
    usable: bool = True
    note: str | None = None

    @property
    def shd(self) -> int:
        return len(self.missing) + len(self.extra) + len(self.reversed)

    @property
    def skeleton_shd(self) -> int:
        return len(self.missing) + len(self.extra)

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        for k in ("edges", "agreed", "missing", "extra", "reversed"):
            d[k] = [list(e) for e in d[k]]
        d["shd"], d["skeleton_shd"] = self.shd, self.skeleton_shd
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> EdgeComparison:
        edges = {
            k: tuple(tuple(e) for e in d[k])
            for k in ("edges", "agreed", "missing", "extra", "reversed")
        }
        return cls(
            str(d["method"]), **edges, usable=bool(d.get("usable", True)), note=d.get("note")
        )


def compare_edges(
    expert: Sequence[Edge], learned: Sequence[Edge], method: str = "learned"
) -> EdgeComparison:
    """Compare two edge lists (see :class:`EdgeComparison`).

    Examples
    --------
    >>> c = compare_edges([("a", "b"), ("b", "c")], [("b", "a"), ("a", "c")])
    >>> c.reversed, c.missing, c.extra, c.shd, c.skeleton_shd
    ((('b', 'a'),), (('b', 'c'),), (('a', 'c'),), 3, 2)
    """
    exp = {(*e,) for e in expert}
    got = [(*e,) for e in learned]
    agreed = tuple(sorted(e for e in got if e in exp))
    reversed_ = tuple(sorted(e for e in got if e not in exp and (e[1], e[0]) in exp))
    extra = tuple(sorted(e for e in got if e not in exp and (e[1], e[0]) not in exp))
    got_pairs = {frozenset(e) for e in got}
    missing = tuple(sorted(e for e in exp if frozenset(e) not in got_pairs))
    return EdgeComparison(method, tuple(sorted(got)), agreed, missing, extra, reversed_)


@dataclass(frozen=True)
class EdgeStrength:
    """How often an edge between ``a`` and ``b`` is learned over the bootstrap resamples.

    ``strength``: fraction of resamples with the edge in either direction; ``forward``:
    among those, the fraction with ``a -> b`` (bnlearn's ``direction``); ``expert``: the
    expert DAG has an edge between them.
    """

    a: str
    b: str
    strength: float
    forward: float
    expert: bool

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, d: Mapping) -> EdgeStrength:
        return cls(
            str(d["a"]), str(d["b"]), float(d["strength"]), float(d["forward"]), bool(d["expert"])
        )


def bootstrap_strength(
    codes: pd.DataFrame,
    *,
    expert: Sequence[Edge] = (),
    tiers: Sequence[Sequence[str]] | None = None,
    method: str = "hc_bic",
    n_bootstrap: int = 200,
    n_jobs: int = 1,
    random_state=0,
    progress: bool | None = None,
) -> tuple[EdgeStrength, ...]:
    """Edge strength over ``n_bootstrap`` resamples of the rows (with replacement).

    Every resample learns a DAG with ``method`` (:func:`~causalnav.model.learn.learn_edges`,
    with ``tiers``); an edge's strength is the fraction of resamples that have it in either
    direction. The resamples are drawn in this process from ``random_state``, so the result
    does not depend on ``n_jobs`` (joblib processes, each learning batches of ~10;
    ``progress``: a bar on stderr, None = only when it is a terminal).

    Returns
    -------
    tuple of EdgeStrength
        Every pair learned at least once and every expert edge (strength 0 if never
        learned), strongest first, then by name. ``a -> b`` is the expert direction when
        the expert DAG has the edge, else the direction learned more often.
    """
    from joblib import delayed

    from .._random import check_random_state
    from ..model.learn import learn_many
    from .cv import _check_jobs, _parallel, _progress

    n_bootstrap = check_int("n_bootstrap", n_bootstrap, low=1, hint="e.g. 200")
    n_jobs = _check_jobs(n_jobs)
    rng = check_random_state(random_state)
    rows = rng.integers(0, len(codes), size=(n_bootstrap, len(codes)))
    # batches of ~10 resamples: few enough tasks to amortise the transfer to the workers
    # (each imports pgmpy once), enough for the progress bar to move
    batches = np.array_split(np.arange(n_bootstrap), max(1, n_bootstrap // 10))
    tasks = [delayed(learn_many)(codes, list(rows[b]), method, tiers=tiers) for b in batches]
    bar = _progress(len(tasks), "bootstrap batches", progress)
    try:
        parts = _parallel(tasks, n_jobs, bar)
    finally:
        bar.close()
    learned = [edges for part in parts for edges in part]
    counts: dict[Edge, int] = {}
    for edges in learned:
        for e in edges:
            counts[e] = counts.get(e, 0) + 1
    exp = {tuple(e) for e in expert}
    pairs = {frozenset(e) for e in counts} | {frozenset(e) for e in exp}
    out = []
    for pair in pairs:
        u, v = sorted(pair)
        uv, vu = counts.get((u, v), 0), counts.get((v, u), 0)
        if (v, u) in exp or ((u, v) not in exp and vu > uv):
            u, v, uv, vu = v, u, vu, uv
        total = uv + vu
        out.append(
            EdgeStrength(
                u,
                v,
                total / n_bootstrap,
                uv / total if total else 0.0,
                (u, v) in exp or (v, u) in exp,
            )
        )
    out.sort(key=lambda s: (-s.strength, s.a, s.b))
    return tuple(out)


# --- the report ------------------------------------------------------------------------------


@dataclass(frozen=True)
class StructureReport:
    """Everything :func:`check_structure` found, enough to draw it again.

    Attributes
    ----------
    bundle : str
        The bundle's name.
    structure : tuple of (parent, child)
        The expert DAG that was checked.
    outcomes : tuple of str
    tiers : tuple of tuple of str
        The learners' constraint (:func:`~causalnav.model.learn.tiers_of`).
    cardinality : mapping of variable -> intervals
    n_train : int
        Rated training samples the tests and learners saw.
    alpha : float
        The false discovery rate of the tests.
    tests : tuple of IndependenceTest
    learned : tuple of EdgeComparison
    n_bootstrap : int
    strength : tuple of EdgeStrength
    f1 : mapping of structure name -> {target: {"mean", "std"}}
        LOPO F1 over participants; ``"expert"`` first, then each usable learned DAG.
    timing : mapping of step -> seconds
    config : mapping
    """

    bundle: str
    structure: tuple[Edge, ...]
    outcomes: tuple[str, ...]
    tiers: tuple[tuple[str, ...], ...]
    cardinality: Mapping[str, int]
    n_train: int
    alpha: float
    tests: tuple[IndependenceTest, ...]
    learned: tuple[EdgeComparison, ...]
    n_bootstrap: int
    strength: tuple[EdgeStrength, ...]
    f1: Mapping[str, Mapping[str, Mapping[str, float]]] = field(
        default_factory=lambda: MappingProxyType({})
    )
    timing: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    config: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    @property
    def rejected(self) -> tuple[IndependenceTest, ...]:
        """The implied independencies the data contradicts."""
        return tuple(t for t in self.tests if t.rejected)

    def comparison(self, method: str) -> EdgeComparison:
        for c in self.learned:
            if c.method == method:
                return c
        raise ConfigError(
            f"no learned structure {method!r}; the report has "
            f"{', '.join(c.method for c in self.learned) or 'none'}."
        )

    def frames(self) -> dict[str, pd.DataFrame]:
        """The report's tables: ``tests``, ``learned``, ``strength`` and ``f1`` (one row per
        structure; empty when LOPO was skipped)."""
        tests = pd.DataFrame(
            [
                {
                    "statement": t.statement,
                    "G": t.statistic,
                    "dof": t.dof,
                    "p": t.p_value,
                    "p (BH)": t.p_adjusted,
                    "rejected": t.rejected,
                    "n": t.n,
                    "warning": t.warning or "",
                }
                for t in self.tests
            ]
        )
        learned = pd.DataFrame(
            [
                {
                    "learner": c.method,
                    "edges": len(c.edges),
                    "agreed": len(c.agreed),
                    "reversed": len(c.reversed),
                    "missing": len(c.missing),
                    "extra": len(c.extra),
                    "SHD": c.shd,
                    "skeleton SHD": c.skeleton_shd,
                    "usable": c.usable,
                }
                for c in self.learned
            ]
        )
        strength = pd.DataFrame(
            [
                {
                    "edge": f"{s.a} → {s.b}",
                    "strength": s.strength,
                    "direction": s.forward,
                    "in expert DAG": s.expert,
                }
                for s in self.strength
            ]
        )
        f1 = pd.DataFrame(
            [
                {
                    "structure": name,
                    **{f"{t} F1": v["mean"] for t, v in d.items()},
                    **{f"{t} std": v["std"] for t, v in d.items()},
                }
                for name, d in self.f1.items()
            ]
        )
        return {"tests": tests, "learned": learned, "strength": strength, "f1": f1}

    def to_dict(self) -> dict:
        return {
            "kind": "structure_report",
            "bundle": self.bundle,
            "structure": [list(e) for e in self.structure],
            "outcomes": list(self.outcomes),
            "tiers": [list(t) for t in self.tiers],
            "cardinality": dict(self.cardinality),
            "n_train": self.n_train,
            "alpha": self.alpha,
            "tests": [t.to_dict() for t in self.tests],
            "learned": [c.to_dict() for c in self.learned],
            "n_bootstrap": self.n_bootstrap,
            "strength": [s.to_dict() for s in self.strength],
            "f1": {n: {t: dict(v) for t, v in d.items()} for n, d in self.f1.items()},
            "timing": dict(self.timing),
            "config": dict(self.config),
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> StructureReport:
        if d.get("kind") != "structure_report":
            raise ConfigError(
                f"not a structure report (kind {d.get('kind')!r}); expected "
                "the JSON written by `evaluate --protocol structure`."
            )
        return cls(
            str(d["bundle"]),
            tuple(tuple(e) for e in d["structure"]),
            tuple(d["outcomes"]),
            tuple(tuple(t) for t in d["tiers"]),
            MappingProxyType({k: int(v) for k, v in d["cardinality"].items()}),
            int(d["n_train"]),
            float(d["alpha"]),
            tuple(IndependenceTest.from_dict(t) for t in d["tests"]),
            tuple(EdgeComparison.from_dict(c) for c in d["learned"]),
            int(d["n_bootstrap"]),
            tuple(EdgeStrength.from_dict(s) for s in d["strength"]),
            MappingProxyType(
                {
                    n: MappingProxyType({t: MappingProxyType(dict(v)) for t, v in x.items()})
                    for n, x in d.get("f1", {}).items()
                }
            ),
            MappingProxyType(dict(d.get("timing", {}))),
            MappingProxyType(dict(d.get("config", {}))),
        )

    def to_json(self, path: str | os.PathLike | None = None, indent: int = 1) -> str:
        text = json.dumps(self.to_dict(), indent=indent, ensure_ascii=False)
        if path is not None:
            from .._io import write_text_atomic

            write_text_atomic(path, text + "\n")
        return text

    @classmethod
    def from_json(cls, path: str | os.PathLike) -> StructureReport:
        return cls.from_dict(json.loads(Path(path).read_text(encoding="utf-8")))

    def to_markdown(self, digits: int = 3) -> str:
        """The report as Markdown: rejected independencies, learned DAGs, strength, F1."""

        def f(v) -> str:
            return (
                "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}g}"
            )

        def arrows(es) -> str:
            return ", ".join(f"{a} → {b}" for a, b in es) or "none"

        lines = [
            f"# Does the data agree with the DAG? ({self.bundle})",
            "",
            f"{self.n_train} rated training samples; tiers "
            + " < ".join("{" + ", ".join(t) + "}" for t in self.tiers)
            + ".",
            "",
            "## Implied independencies",
            "",
            f"{len(self.tests)} local Markov statements, G-test, Benjamini-Hochberg FDR "
            f"{self.alpha}: **{len(self.rejected)} rejected**; "
            f"{sum(t.warning is not None for t in self.tests)} with a warning.",
            "",
            "| statement | G | dof | p | p (BH) | rejected | warning |",
            "|---|---|---|---|---|---|---|",
        ]
        for t in self.tests:
            lines.append(
                f"| {t.statement.replace('|', chr(92) + '|')} | {f(t.statistic)} | "
                f"{t.dof} | {f(t.p_value)} | {f(t.p_adjusted)} | "
                f"{'**yes**' if t.rejected else 'no'} | {t.warning or ''} |"
            )
        lines += [
            "",
            "## Learned structures (tier-constrained)",
            "",
            "| learner | edges | agreed | reversed | missing | extra | SHD | skeleton SHD |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for c in self.learned:
            lines.append(
                f"| {c.method} | {len(c.edges)} | {len(c.agreed)} | "
                f"{len(c.reversed)} | {len(c.missing)} | {len(c.extra)} | {c.shd} | "
                f"{c.skeleton_shd} |"
            )
        for c in self.learned:
            lines += [
                "",
                f"**{c.method}**: missing {arrows(c.missing)}; extra "
                f"{arrows(c.extra)}; reversed {arrows(c.reversed)}."
                + (f" Not usable as a CBN: {c.note}" if not c.usable else ""),
            ]
        lines += [
            "",
            f"## Edge strength (hill climbing, BIC; {self.n_bootstrap} bootstrap resamples)",
            "",
            "| edge | strength | direction a → b | in expert DAG |",
            "|---|---|---|---|",
        ]
        for s in self.strength:
            lines.append(
                f"| {s.a} → {s.b} | {s.strength:.2f} | {s.forward:.2f} | "
                f"{'yes' if s.expert else 'no'} |"
            )
        if self.f1:
            targets = list(next(iter(self.f1.values())))
            lines += [
                "",
                "## Prediction (LOPO F1, mean ± std over participants)",
                "",
                "| structure | " + " | ".join(targets) + " |",
                "|---|" + "---|" * len(targets),
            ]
            for name, d in self.f1.items():
                lines.append(
                    f"| {name} | "
                    + " | ".join(f"{d[t]['mean']:.3f} ± {d[t]['std']:.3f}" for t in targets)
                    + " |"
                )
        return "\n".join(lines)


def _training_codes(bundle, structure, bins, estimator, test_size, random_state):
    """The fitted model and the rated training rows' codes over the structure's nodes."""
    from ..model.causal_model import CausalModel

    model = CausalModel(
        bins=bins,
        structure=structure,
        estimator=estimator,
        test_size=test_size,
        random_state=random_state,
    ).fit(bundle)
    codes = model.encode(bundle).loc[list(model.train_ids_)]
    codes = codes[list(model.structure_.nodes)].dropna().astype(np.int64)
    return model, codes.reset_index(drop=True)


def _as_cbn_structure(edges, expert) -> tuple[Any, str | None]:
    """The learned edges as a :class:`Structure` with the expert's outcomes, or a reason."""
    from ..model.structure import Structure

    try:
        return Structure(tuple(edges), outcomes=expert.outcomes, variables=expert.variables), None
    except ConfigError as err:
        return None, str(err)


def _learned_comparisons(codes, expert, learners, tiers, alpha) -> list[EdgeComparison]:
    """Each learner's DAG compared with ``expert``, marked usable if it is a valid CBN."""
    from ..model.learn import learn_edges

    out = []
    for method in learners:
        edges = learn_edges(codes, method, tiers=tiers, significance_level=alpha)
        comparison = compare_edges(expert.edges, edges, method)
        usable, note = _as_cbn_structure(comparison.edges, expert)
        out.append(
            EdgeComparison(**{**comparison.__dict__, "usable": usable is not None, "note": note})
        )
    return out


def _lopo_f1(bundle, expert, learned, **lopo) -> dict:
    """LOPO F1 (mean, std) of the expert DAG and every usable learned one, same folds."""
    from .cv import lopo_structures

    structures = {"expert": expert}
    for c in learned:
        if c.usable:
            structures[c.method] = _as_cbn_structure(c.edges, expert)[0]
    scores = lopo_structures(bundle, structures, **lopo)
    return {
        name: {
            t: {"mean": float(s.summary["f1"].mean), "std": float(s.summary["f1"].std)}
            for t, s in by_target.items()
        }
        for name, by_target in scores.items()
    }


def check_structure(
    bundle,
    *,
    structure=None,
    bins: Mapping[str, int] | None = None,
    estimator: str = "mle",
    alpha: float = 0.05,
    learners: Sequence[str] | None = None,
    n_bootstrap: int = 200,
    lopo: bool = True,
    n_init: int = 10,
    test_size: int = 120,
    n_jobs: int = 1,
    random_state: int = 0,
    progress: bool | None = None,
) -> StructureReport:
    """Check a CBN structure against a bundle's data (see the module docstring).

    The data are the rated training samples of ``CausalModel(bins, structure, estimator,
    test_size=test_size, random_state=random_state).fit(bundle)`` (the held-out samples are
    left out), encoded with its discretizer -- the data ``train`` fits its CPDs on.

    Parameters
    ----------
    bundle : Bundle
    structure : Structure or edge-list text, optional
        The expert DAG (default: the paper's).
    bins : mapping of variable -> Λ, optional
    estimator : {"mle", "bdeu"}
        CPDs of the LOPO comparison.
    alpha : float in (0, 1)
        False discovery rate of the independence tests; PC's significance level.
    learners : sequence of {"hc_bic", "hc_bdeu", "pc"}, optional
        Default all three.
    n_bootstrap : int
        Resamples for the edge strength (0 = skip).
    lopo : bool
        Compute the LOPO F1 table (the slow part: a discretizer per fold).
    n_init, test_size, n_jobs, random_state, progress
        k-means restarts of LOPO; rated samples held out of the training split; joblib workers
        (bootstrap and LOPO); the seed of the model's split, the discretizer and the resamples;
        LOPO's progress bar.

    Returns
    -------
    StructureReport
    """
    from ..model.learn import LEARNERS, implied_independencies, tiers_of
    from ..model.structure import DEFAULT_STRUCTURE, as_structure
    from .cv import _check_jobs, machine_info

    t_start = time.perf_counter()
    expert = DEFAULT_STRUCTURE if structure is None else as_structure(structure)
    check_interval("alpha", alpha, 0.0, 1.0, closed="neither", hint="e.g. 0.05")
    learners = tuple(LEARNERS if learners is None else learners)
    bad = [m for m in learners if m not in LEARNERS]
    if bad:
        raise ConfigError(f"learners {bad}: expected any of {', '.join(LEARNERS)}.")
    if n_bootstrap != 0:
        check_int("n_bootstrap", n_bootstrap, low=1, hint="e.g. 200, or 0 to skip")
    _check_jobs(n_jobs)
    timing: dict[str, float] = {}

    t0 = time.perf_counter()
    model, codes = _training_codes(bundle, expert, bins, estimator, test_size, random_state)
    card = {v: int(model.cardinality_[v]) for v in codes.columns}
    timing["encode"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    tests = test_independencies(codes, implied_independencies(expert), card, alpha=alpha)
    timing["tests"] = time.perf_counter() - t0

    tiers = tiers_of(expert)
    t0 = time.perf_counter()
    learned = _learned_comparisons(codes, expert, learners, tiers, alpha)
    timing["learn"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    strength = (
        ()
        if n_bootstrap == 0
        else bootstrap_strength(
            codes,
            expert=expert.edges,
            tiers=tiers,
            n_bootstrap=n_bootstrap,
            n_jobs=n_jobs,
            random_state=random_state,
            progress=progress,
        )
    )
    timing["bootstrap"] = time.perf_counter() - t0

    f1: dict = {}
    if lopo:
        t0 = time.perf_counter()
        f1 = _lopo_f1(
            bundle,
            expert,
            learned,
            bins=model.discretizer_.bins_,
            estimator=estimator,
            n_init=n_init,
            random_state=random_state,
            n_jobs=n_jobs,
            progress=progress,
        )
        timing["lopo"] = time.perf_counter() - t0
    timing["total"] = time.perf_counter() - t_start
    config = {
        "bins": dict(model.discretizer_.bins_),
        "estimator": estimator,
        "test_size": test_size,
        "learners": list(learners),
        "random_state": random_state,
        "n_init": n_init,
        "n_jobs": n_jobs,
        "bootstrap_learner": "hc_bic",
        "min_per_cell": MIN_PER_CELL,
        "machine": machine_info(),
    }
    return StructureReport(
        bundle=str(getattr(getattr(bundle, "meta", None), "name", "bundle")),
        structure=expert.edges,
        outcomes=tuple(expert.outcomes),
        tiers=tiers,
        cardinality=MappingProxyType(card),
        n_train=len(codes),
        alpha=float(alpha),
        tests=tests,
        learned=tuple(learned),
        n_bootstrap=int(n_bootstrap),
        strength=strength,
        f1=MappingProxyType(f1),
        timing=MappingProxyType(timing),
        config=MappingProxyType(config),
    )
