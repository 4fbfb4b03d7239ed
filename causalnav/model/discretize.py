"""Generalized discretization of the Tbl. 1 variables (paper Alg. 1; docs/method.md
"Discretization").

Per variable, Λ intervals fitted on training data only:

* time series -> k-means (scikit-learn, Euclidean, fixed seed) on the (K + 1)-vectors; a
  series maps to its nearest centroid. Clusters are renumbered ``0..Λ-1`` in ascending order
  of the centroid's last value (net change over the window), so neighbouring indices are
  neighbouring behaviours: position cluster 0 approaches the goal most, rotation cluster 0
  rotates toward the goal most (a decision, docs/method.md "Discretization").
* continuous -> quantile bins with equal counts, edges ``np.quantile(x, i / Λ)``; bins are
  right-closed ``(e_i, e_{i+1}]`` with the first one closed (R ``cut(include.lowest=TRUE)``,
  as bnlearn's quantile discretization the paper cites). Duplicate edges merge bins, and
  :attr:`Discretizer.merged_` says so. Values outside the training range go to the end bins.
* categorical (the outcomes) -> the sorted states ``0 = low``, ``1 = high``; both always
  exist, even if training data shows only one.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from .._params import ParamsMixin
from .._random import check_random_state, derive_seed
from .._validation import check_int
from ..exceptions import ConfigError, ModelError, NotFittedError
from ..vocabulary import OUTCOMES
from .features import CONTINUOUS_VARIABLES, SERIES_VARIABLES, UNITS, VARIABLES, Features
from .intervals import ClusterSpread, _fmt, _num, bin_index, quantile_edges
from .kmeans import (  # noqa: F401
    KMeansData,
    _spread,
    kmeans_fit_ordered,
    kmeans_ordered,
    nearest_centre,
    nearest_checked,
    single_thread,
)

__all__ = [
    "Discretizer",
    "ClusterSpread",
    "DEFAULT_BINS",
    "DISCRETIZER_FORMAT",
]


#: Λ per variable. The first four are the paper's selection (§ results); human_pos_change is
#: not reported there, 4 is our default (docs/method.md "Discretization").
DEFAULT_BINS: Mapping[str, int] = {
    "robot_rotation_change": 11,
    "total_robot_rotation": 4,
    "initial_robot_rotation": 4,
    "robot_pos_change": 10,
    "human_pos_change": 4,
}
DISCRETIZER_FORMAT = "causalnav.discretizer"
_FORMAT_VERSION = 1
_OUTCOME_STATES = (0, 1)
_OUTCOME_NAMES = ("low", "high")


def _kind(variable: str) -> str:
    if variable in SERIES_VARIABLES:
        return "series"
    if variable in CONTINUOUS_VARIABLES:
        return "continuous"
    return "categorical"


class Discretizer(ParamsMixin):
    """Paper Alg. 1: fit intervals for every Tbl. 1 variable, map samples to interval indices.

    Follows scikit-learn's estimator contract (``get_params``/``set_params`` so
    ``sklearn.base.clone`` works; learned attributes end in ``_``).

    Parameters
    ----------
    bins : mapping of str to int, optional
        Λ per non-categorical variable; missing ones take :data:`DEFAULT_BINS`
        (the paper's 4 / 4 / 10 / 11, and 4 for ``human_pos_change``).
    random_state : int, Generator or None
        Seeds k-means (one derived seed per series variable, in a fixed order).
    n_init : int
        k-means restarts per series variable (best inertia wins).

    Attributes
    ----------
    bins_ : dict of str to int
        Requested Λ per variable (after defaults).
    cardinality_ : dict of str to int
        Effective number of intervals per variable (outcomes: 2). Less than ``bins_`` only
        when quantile edges merged.
    kinds_ : dict of str to str
        ``"series"``, ``"continuous"`` or ``"categorical"``.
    centroids_ : dict of str to ndarray of shape (Λ, K + 1)
        Series variables; row ``j`` is cluster ``j``, ascending by last value.
    spread_ : dict of str to ClusterSpread
        Series variables.
    edges_ : dict of str to ndarray of shape (cardinality + 1,)
        Continuous variables; strictly increasing (a constant variable has edges [v, v]).
    merged_ : dict of str to str
        Continuous variables whose duplicate quantile edges merged bins, with a message.
    states_ : dict of str to list of int
        Categorical variables, and state_names_ their names ("low", "high").
    counts_ : dict of str to ndarray of int
        Training samples per interval, every variable (outcomes: rated samples only).
    times_ : ndarray of shape (K + 1,), seconds
    window_s_ : float
    n_train_ : int

    Examples
    --------
    >>> from causalnav import compute_features, load_bundle
    >>> features = compute_features(load_bundle("assets/robot_following_sim"))
    >>> disc = Discretizer(bins={"human_pos_change": 3}, random_state=0).fit(features)
    >>> disc.cardinality_["robot_pos_change"], disc.cardinality_["human_pos_change"]
    (10, 3)
    >>> codes = disc.transform(features)
    >>> codes.shape, int(codes["robot_pos_change"].max())
    ((3000, 7), 9)
    """

    _param_names = ("bins", "random_state", "n_init")

    def __init__(self, bins: Mapping[str, int] | None = None, random_state=0, n_init: int = 10):
        self.bins = bins
        self.random_state = random_state
        self.n_init = n_init

    # -- scikit-learn plumbing (get_params / set_params come from ParamsMixin) ----------

    def __repr__(self) -> str:
        return (
            f"Discretizer(bins={self.bins!r}, random_state={self.random_state!r}, "
            f"n_init={self.n_init!r})"
        )

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "cardinality_")

    def _check_fitted(self) -> None:
        if not hasattr(self, "cardinality_"):
            raise NotFittedError(
                "this Discretizer is not fitted yet; call fit(features) "
                "(or Discretizer.from_dict(...)) before using it"
            )

    # -- settings ---------------------------------------------------------------------------

    def _resolve_bins(self) -> dict[str, int]:
        given = {} if self.bins is None else self.bins
        if not isinstance(given, Mapping):
            raise ConfigError(
                f"bins must be a mapping variable -> Λ, got {type(given).__name__}; "
                "e.g. {'human_pos_change': 4}"
            )
        problems = []
        out = dict(DEFAULT_BINS)
        for var, k in given.items():
            if var in OUTCOMES or var in getattr(self, "_outcomes", ()):
                problems.append(
                    f"{var!r} is categorical (states 0/1); its intervals are not "
                    "configurable - remove it from bins"
                )
            elif var not in DEFAULT_BINS:
                problems.append(
                    f"unknown variable {var!r} in bins; expected one of {', '.join(DEFAULT_BINS)}"
                )
            elif isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)):
                problems.append(f"Λ for {var!r} must be an integer, got {k!r}; e.g. {var}=4")
            elif k < 2:
                problems.append(f"Λ for {var!r} is {k}, expected at least 2 intervals")
            else:
                out[var] = int(k)
        try:
            check_int("n_init", self.n_init, low=1, hint="e.g. 10")
        except ConfigError as err:
            problems.append(str(err))
        if problems:
            raise ConfigError("invalid discretization settings:\n  - " + "\n  - ".join(problems))
        return out

    # -- fitting ---------------------------------------------------------------------------

    def fit(self, features: Features, y=None, *, outcomes=None) -> Discretizer:
        """Learn the intervals of every variable from ``features`` (training data only).

        Parameters
        ----------
        features : Features
        y : ignored
            Present for scikit-learn compatibility.
        outcomes : sequence of str, optional
            The rated outcomes, each categorical 0/1 (default
            :data:`~causalnav.vocabulary.OUTCOMES`); ones beyond the default follow the
            Tbl. 1 variables in :attr:`variables_`. A missing one counts as unrated.

        Returns
        -------
        self

        Raises
        ------
        ConfigError
            Unknown variable, non-integer Λ, Λ < 2, or Λ larger than the number of
            training samples (continuous) or of distinct training series (k-means).
        """
        outcomes = OUTCOMES if outcomes is None else tuple(outcomes)
        self._outcomes = outcomes
        bins = self._resolve_bins()
        n = len(features)
        extra = tuple(o for o in outcomes if o not in VARIABLES)
        missing = [v for v in VARIABLES if v not in features.variables]
        if missing:
            raise ConfigError(
                f"features lack {', '.join(missing)}; compute them with causalnav.compute_features"
            )
        problems = []
        distinct = {}
        for var in SERIES_VARIABLES:
            distinct[var] = len(np.unique(features.series[var], axis=0)) if n else 0
            if bins[var] > distinct[var]:
                problems.append(
                    f"Λ={bins[var]} clusters for {var!r} but the training data has "
                    f"only {distinct[var]} distinct series ({n} samples); use "
                    f"fewer clusters or more training data"
                )
        for var in CONTINUOUS_VARIABLES:
            if bins[var] > n:
                problems.append(
                    f"Λ={bins[var]} quantile bins for {var!r} but only {n} "
                    "training samples; use fewer bins or more training data"
                )
        if problems:
            raise ConfigError("cannot discretize:\n  - " + "\n  - ".join(problems))

        rng = check_random_state(self.random_state)
        seeds = {var: derive_seed(rng) for var in SERIES_VARIABLES}
        centroids, spread, edges, merged, counts, card = {}, {}, {}, {}, {}, {}
        for var in SERIES_VARIABLES:
            X = features.series[var]
            c = kmeans_ordered(X, bins[var], seeds[var], int(self.n_init))
            labels = nearest_centre(X, c)
            centroids[var] = c
            spread[var] = _spread(X, labels, c)
            counts[var] = spread[var].counts
            card[var] = len(c)
        for var in CONTINUOUS_VARIABLES:
            x = features.scalars[var]
            e, msg = quantile_edges(x, bins[var], var)
            edges[var] = e
            if msg:
                merged[var] = msg
            card[var] = len(e) - 1
            counts[var] = np.bincount(bin_index(x, e), minlength=card[var])
        for var in (*OUTCOMES, *extra):
            y_ = features.outcomes.get(var, np.full(n, np.nan))
            rated = y_[~np.isnan(y_)].astype(np.int64)
            counts[var] = np.bincount(rated, minlength=2)[:2]
            card[var] = len(_OUTCOME_STATES)

        self.bins_ = bins
        variables = (*VARIABLES, *extra)
        self.variables_ = variables
        self.kinds_ = {v: _kind(v) for v in variables}
        self.centroids_ = centroids
        self.spread_ = spread
        self.edges_ = edges
        self.merged_ = merged
        self.states_ = {v: list(_OUTCOME_STATES) for v in (*OUTCOMES, *extra)}
        self.state_names_ = {v: list(_OUTCOME_NAMES) for v in (*OUTCOMES, *extra)}
        self.counts_ = counts
        self.times_ = np.asarray(features.times, dtype=float).copy()
        self.window_s_ = float(features.window_s)
        self.n_train_ = n
        self.cardinality_ = {v: int(card[v]) for v in variables}
        return self

    # -- transforming ------------------------------------------------------------------------

    def transform(self, features: Features) -> pd.DataFrame:
        """Interval index of every variable for every sample.

        Parameters
        ----------
        features : Features
            On the same grid (same K) as the training features.

        Returns
        -------
        DataFrame
            Index ``sample_id``, one column per variable in Tbl. 1 order. Series and
            continuous columns are ``int64`` codes ``0..cardinality-1``; outcome columns are
            pandas nullable ``Int64`` (0 / 1, ``<NA>`` where unrated) - fit a CBN on
            ``df.dropna()`` rows, never on a sentinel value.
        """
        self._check_fitted()
        if len(features.times) != len(self.times_):
            raise ModelError(
                f"features have K={len(features.times) - 1} grid steps but the "
                f"discretizer was fitted with K={len(self.times_) - 1}; compute "
                f"features with n_steps={len(self.times_) - 1}"
            )
        cols: dict[str, Any] = {}
        for var in self.variables_:
            kind = self.kinds_[var]
            if kind == "series":
                cols[var] = nearest_centre(features.series[var], self.centroids_[var])
            elif kind == "continuous":
                cols[var] = bin_index(features.scalars[var], self.edges_[var])
            else:
                y_ = features.outcomes.get(var)  # missing: unrated
                if y_ is None:
                    y_ = np.full(len(features), np.nan)
                cols[var] = pd.array(y_, dtype="Int64")  # NaN -> <NA>
        return pd.DataFrame(cols, index=pd.Index(features.sample_ids, name="sample_id"))

    def fit_transform(self, features: Features, y=None) -> pd.DataFrame:
        """``fit(features).transform(features)``."""
        return self.fit(features).transform(features)

    # -- description ------------------------------------------------------------------------

    def _check_interval(self, variable: str, index: int) -> int:
        self._check_fitted()
        if variable not in self.cardinality_:
            raise ConfigError(
                f"unknown variable {variable!r}; expected one of {', '.join(self.cardinality_)}"
            )
        k = self.cardinality_[variable]
        if (
            isinstance(index, (bool, np.bool_))
            or not isinstance(index, (int, np.integer))
            or not 0 <= index < k
        ):
            raise ConfigError(
                f"interval {index!r} of {variable!r} does not exist; expected an integer 0..{k - 1}"
            )
        return int(index)

    def interval_value(self, variable: str, index: int):
        """A representative value of interval ``index``.

        Returns
        -------
        ndarray of shape (K + 1,) for series (the centroid), float otherwise (bin midpoint
        for continuous variables, the state 0/1 for outcomes); stored units.
        """
        i = self._check_interval(variable, index)
        kind = self.kinds_[variable]
        if kind == "series":
            return self.centroids_[variable][i].copy()
        if kind == "continuous":
            e = self.edges_[variable]
            return float((e[i] + e[i + 1]) / 2.0)
        return float(self.states_[variable][i])

    def describe_interval(self, variable: str, index: int) -> str:
        """Interval ``index`` of ``variable`` in researcher units.

        Series: the centroid's net change, e.g. ``"distance to goal −3.9 m over 8 s"``;
        continuous: the bin's training range, e.g. ``"45°–90°"``; outcomes: ``"low"`` /
        ``"high"``.
        """
        i = self._check_interval(variable, index)
        kind = self.kinds_[variable]
        u = UNITS[variable]
        if kind == "series":
            net = float(u.to_display(self.centroids_[variable][i][-1]))
            return (
                f"{u.quantity} {_fmt(net, u.display_unit, signed=True)} over "
                f"{_num(self.window_s_)} s"
            )
        if kind == "continuous":
            lo, hi = u.to_display(self.edges_[variable][i : i + 2])
            return (
                f"{_fmt(lo, u.display_unit, signed=False)}–{_fmt(hi, u.display_unit, signed=False)}"
            )
        return self.state_names_[variable][i]

    # -- persistence ------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """JSON-safe description (lists of Python floats; ``json`` round-trips them exactly)."""
        self._check_fitted()
        rs = self.random_state
        variables = {}
        for var in self.variables_:
            kind = self.kinds_[var]
            d: dict[str, Any] = {
                "kind": kind,
                "cardinality": self.cardinality_[var],
                "counts": np.asarray(self.counts_[var]).tolist(),
            }
            if kind == "series":
                d["bins"] = self.bins_[var]
                d["centroids"] = self.centroids_[var].tolist()
                d["spread"] = self.spread_[var].to_dict()
            elif kind == "continuous":
                d["bins"] = self.bins_[var]
                d["edges"] = self.edges_[var].tolist()
                if var in self.merged_:
                    d["merged"] = self.merged_[var]
            else:
                d["states"] = list(self.states_[var])
                d["state_names"] = list(self.state_names_[var])
            variables[var] = d
        return {
            "format": DISCRETIZER_FORMAT,
            "version": _FORMAT_VERSION,
            "params": {
                "bins": (None if self.bins is None else {k: int(v) for k, v in self.bins.items()}),
                "random_state": int(rs) if isinstance(rs, (int, np.integer)) else None,
                "n_init": int(self.n_init),
            },
            "times": self.times_.tolist(),
            "window_s": self.window_s_,
            "n_train": self.n_train_,
            "variables": variables,
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> Discretizer:
        """Rebuild a fitted discretizer from :meth:`to_dict` output.

        Raises
        ------
        ModelError
            If ``d`` is not a discretizer of this format version or is incomplete.
        """
        if not isinstance(d, Mapping) or d.get("format") != DISCRETIZER_FORMAT:
            found = d.get("format") if isinstance(d, Mapping) else type(d).__name__
            raise ModelError(
                f"not a causalnav discretizer (format {found!r}); "
                "expected the output of Discretizer.to_dict()"
            )
        if d.get("version") != _FORMAT_VERSION:
            raise ModelError(
                f"discretizer format version {d.get('version')!r} is not supported "
                f"(this causalnav reads version {_FORMAT_VERSION}); retrain the model"
            )
        try:
            p = d["params"]
            self = cls(bins=p["bins"], random_state=p["random_state"], n_init=p["n_init"])
            vs = d["variables"]
            # Tbl. 1 first, then any further outcome (a rating the bundle declared)
            extra = tuple(v for v in vs if v not in VARIABLES)
            if any(vs[v]["kind"] != "categorical" for v in extra):
                raise ValueError(f"only outcomes may follow the Tbl. 1 variables: {extra}")
            variables = (*VARIABLES, *extra)
            outcomes = (*OUTCOMES, *extra)
            self.variables_ = variables
            self._outcomes = outcomes
            self.kinds_ = {v: vs[v]["kind"] for v in variables}
            self.bins_ = {v: int(vs[v]["bins"]) for v in VARIABLES if "bins" in vs[v]}
            self.centroids_ = {
                v: np.asarray(vs[v]["centroids"], dtype=float) for v in SERIES_VARIABLES
            }
            self.spread_ = {v: ClusterSpread.from_dict(vs[v]["spread"]) for v in SERIES_VARIABLES}
            self.edges_ = {v: np.asarray(vs[v]["edges"], dtype=float) for v in CONTINUOUS_VARIABLES}
            self.merged_ = {v: vs[v]["merged"] for v in CONTINUOUS_VARIABLES if "merged" in vs[v]}
            self.states_ = {v: [int(s) for s in vs[v]["states"]] for v in outcomes}
            self.state_names_ = {v: list(vs[v]["state_names"]) for v in outcomes}
            self.counts_ = {v: np.asarray(vs[v]["counts"], dtype=np.int64) for v in variables}
            self.times_ = np.asarray(d["times"], dtype=float)
            self.window_s_ = float(d["window_s"])
            self.n_train_ = int(d["n_train"])
            self.cardinality_ = {v: int(vs[v]["cardinality"]) for v in variables}
        except (KeyError, TypeError, ValueError) as err:
            raise ModelError(
                f"discretizer description is incomplete or corrupted ({err!r}); "
                "re-export it with Discretizer.to_dict()"
            ) from None
        for v in SERIES_VARIABLES:
            if self.centroids_[v].shape != (self.cardinality_[v], len(self.times_)):
                raise ModelError(
                    f"centroids of {v!r} have shape {self.centroids_[v].shape}, "
                    f"expected ({self.cardinality_[v]}, {len(self.times_)})"
                )
        return self
