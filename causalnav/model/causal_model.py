"""CausalModel: features + discretizer + CBN fitted on a bundle; save and load_model."""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._params import ParamsMixin
from .._random import check_random_state, derive_seed
from .._validation import check_int
from ..exceptions import CausalNavError, ConfigError, ModelError, NotFittedError
from ..vocabulary import OUTCOMES
from .artifact import FORMAT_NAME, FORMAT_VERSION, _sha256, _write_text
from .cbn import CBN
from .discretize import Discretizer
from .features import Features, compute_features
from .structure import DEFAULT_STRUCTURE, Structure, as_structure

__all__ = [
    "PREDICTION_COLUMNS",
    "CausalModel",
    "load_model",
]


PREDICTION_COLUMNS = (
    "sample_id",
    "participant_id",
    "p_competence",
    "p_intention",
    "competence_pred",
    "intention_pred",
    "competence_true",
    "intention_true",
)


def _stratified_holdout(
    participants: np.ndarray, eligible: np.ndarray, n_test: int, rng: np.random.Generator
) -> np.ndarray:
    """Rows (sorted) of ``n_test`` eligible samples, spread over participants in proportion.

    Participant p with n_p eligible samples gets floor(n_test * n_p / N) test samples, and
    the remaining ones go to the largest remainders (ties in a seeded random order); within
    a participant the samples are drawn uniformly without replacement.
    """
    rows = np.flatnonzero(eligible)
    if n_test == 0:
        return np.zeros(0, dtype=np.int64)
    people, inverse = np.unique(participants[rows].astype(str), return_inverse=True)
    sizes = np.bincount(inverse, minlength=len(people))
    total = int(sizes.sum())
    exact = n_test * sizes
    quota = exact // total
    remainder = exact % total
    order = np.lexsort((rng.permutation(len(people)), -remainder))
    quota[order[: n_test - int(quota.sum())]] += 1
    chosen = [
        rng.choice(rows[inverse == i], size=int(q), replace=False) for i, q in enumerate(quota) if q
    ]
    return np.sort(np.concatenate(chosen)).astype(np.int64)


class CausalModel(ParamsMixin):
    """The fitted bundle-level model: Tbl. 1 features -> Alg. 1 intervals -> CBN.

    ``fit(bundle)`` computes the features of every sample, holds out ``test_size`` rated
    samples (spread over participants in proportion to their rated samples, seeded), fits
    the :class:`~causalnav.model.discretize.Discretizer` on the remaining (training) samples and
    the :class:`CBN` on the rated ones among them.

    Parameters
    ----------
    bins : mapping of str to int, optional
        Λ per variable (defaults: the discretizer's, i.e. the paper's selection).
    structure : Structure, str or list of (parent, child)
    estimator : {"mle", "bdeu"}
    equivalent_sample_size : float
        BDeu only.
    n_steps : int
        K of the feature grid (8 = 1 Hz over 8 s).
    test_size : int
        Rated samples held out (0 = train on everything).
    random_state : int, Generator or None
        Seeds the hold-out draw and the discretizer's k-means (two derived seeds).

    Attributes
    ----------
    discretizer_ : Discretizer
    cbn_ : CBN
    cardinality_ : dict of str to int
        Intervals of every CBN node (the CBN's ``cardinality_``).
    train_ids_ : tuple of str
        Samples the discretizer was fitted on (the CBN used the rated ones among them).
    test_ids_ : tuple of str
        Held-out rated samples.
    data_ : dict
        Name and sample counts of the training bundle (provenance).

    Examples
    --------
    >>> from causalnav import load_bundle
    >>> bundle = load_bundle("assets/robot_following_sim")
    >>> model = CausalModel().fit(bundle)           # the paper's Λ, MLE, 120 held out
    >>> len(model.test_ids_), model.cardinality_["robot_pos_change"]
    (120, 10)
    >>> table = model.predict(bundle)
    >>> list(table.columns[:4])
    ['sample_id', 'participant_id', 'p_competence', 'p_intention']
    >>> bool(table["p_competence"].between(0, 1).all()), len(table)
    (True, 3000)
    """

    _param_names = (
        "bins",
        "structure",
        "estimator",
        "equivalent_sample_size",
        "n_steps",
        "test_size",
        "random_state",
    )

    def __init__(
        self,
        bins: Mapping[str, int] | None = None,
        structure: Structure | str | Iterable = DEFAULT_STRUCTURE,
        estimator: str = "mle",
        equivalent_sample_size: float = 10.0,
        n_steps: int = 8,
        test_size: int = 120,
        random_state=0,
    ):
        self.bins = bins
        self.structure = structure
        self.estimator = estimator
        self.equivalent_sample_size = equivalent_sample_size
        self.n_steps = n_steps
        self.test_size = test_size
        self.random_state = random_state

    def __repr__(self) -> str:
        shown = {
            k: v
            for k, v in self.get_params().items()
            if not (k == "structure" and v is DEFAULT_STRUCTURE)
        }
        return "CausalModel(" + ", ".join(f"{k}={v!r}" for k, v in shown.items()) + ")"

    # fitting
    def check_params(self) -> Structure:
        """Check the settings without fitting (as :meth:`fit` does first): the structure,
        ``n_steps``, ``test_size``, the CBN's and the discretizer's (Λ names and values).

        Returns
        -------
        Structure

        Raises
        ------
        ConfigError
            A setting that cannot be used; Λ against the training data is checked by
            :meth:`fit`.
        """
        structure = as_structure(self.structure)
        if tuple(structure.outcomes[: len(OUTCOMES)]) != OUTCOMES:
            raise ConfigError(
                f"structure outcomes are {list(structure.outcomes)}; a "
                f"CausalModel predicts {', '.join(OUTCOMES)} first, then any "
                "further declared rating."
            )
        check_int("n_steps", self.n_steps, low=1)
        check_int("test_size", self.test_size, low=0)
        CBN(structure, self.estimator, self.equivalent_sample_size).check_params()
        # Λ names and values now; Λ against the training data is checked by Discretizer.fit
        Discretizer(bins=self.bins)._resolve_bins()
        return structure

    def fit(self, bundle) -> CausalModel:
        """Compute features, hold out the test samples, fit discretizer and CBN.

        Raises
        ------
        ConfigError
            Bad settings (structure, Λ, estimator, test_size) or a bundle without ratings.
        """
        structure = self.check_params()
        outcomes = tuple(structure.outcomes)
        features = compute_features(bundle, n_steps=int(self.n_steps), outcomes=outcomes)
        rated = np.ones(len(features), dtype=bool)
        for o in outcomes:
            rated &= np.isfinite(features.outcomes[o])
        name = getattr(getattr(bundle, "meta", None), "name", "bundle")
        if not rated.any():
            what = (
                "both competence and intention ratings"
                if outcomes == OUTCOMES
                else f"every one of the ratings {', '.join(outcomes)}"
            )
            raise ConfigError(
                f"bundle {name!r} has no rated samples ({len(features)} samples, none with "
                f"{what}); training needs ratings. Fit on a bundle with the "
                f"{', '.join(outcomes)} columns filled in."
            )
        n_rated = int(rated.sum())
        if self.test_size >= n_rated:
            raise ConfigError(
                f"test_size {self.test_size} would hold out all {n_rated} rated samples of "
                f"bundle {name!r}; expected 0 <= test_size < {n_rated}.",
                params=("test_size",),
            )
        rng = check_random_state(self.random_state)
        split_seed, kmeans_seed = derive_seed(rng), derive_seed(rng)
        test_rows = _stratified_holdout(
            features.participant_ids, rated, int(self.test_size), np.random.default_rng(split_seed)
        )
        train = np.ones(len(features), dtype=bool)
        train[test_rows] = False
        train_features = features.subset(train)
        discretizer = Discretizer(bins=self.bins, random_state=kmeans_seed).fit(
            train_features, outcomes=outcomes
        )
        codes = discretizer.transform(train_features)
        cbn = CBN(structure, self.estimator, self.equivalent_sample_size).fit(
            codes, discretizer.cardinality_
        )
        self.discretizer_ = discretizer
        self.cbn_ = cbn
        self.cardinality_ = cbn.cardinality_
        self.train_ids_ = tuple(str(s) for s in train_features.sample_ids)
        self.test_ids_ = tuple(str(s) for s in features.sample_ids[test_rows])
        self.data_ = {
            "name": str(name),
            "n_samples": int(len(features)),
            "n_rated": n_rated,
            "n_train_rated": int(cbn.n_train_),
        }
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "cbn_"):
            raise NotFittedError(
                "this CausalModel is not fitted yet; call fit(bundle) first "
                "(or load a saved model with load_model(path))."
            )

    # the CBN's interface, for counterfactual search and the dashboard
    @property
    def outcomes_(self) -> tuple[str, ...]:
        """The rated outcomes the model predicts: competence and intention, then any further
        rating it was trained on (the structure's outcomes)."""
        self._check_fitted()
        return tuple(self.cbn_.structure_.outcomes)

    @property
    def structure_(self) -> Structure:
        self._check_fitted()
        return self.cbn_.structure_

    def parents(self, target: str) -> tuple[str, ...]:
        self._check_fitted()
        return self.cbn_.parents(target)

    def probability_table(self, target: str) -> np.ndarray:
        self._check_fitted()
        return self.cbn_.probability_table(target)

    def support_table(self, variables: Sequence[str] | str) -> np.ndarray:
        self._check_fitted()
        return self.cbn_.support_table(variables)

    # using it
    def encode(self, data) -> pd.DataFrame:
        """Interval codes of a bundle or :class:`~causalnav.model.features.Features`.

        Returns
        -------
        DataFrame indexed by ``sample_id``, one column per variable (outcomes nullable).

        Raises
        ------
        ModelError
            The features cannot be encoded (another grid, non-finite values).
        """
        self._check_fitted()
        features = data if isinstance(data, Features) else self._features(data)
        for group in (features.series, features.scalars):
            for v, values in group.items():
                bad = ~np.isfinite(values).reshape(len(features), -1).all(axis=1)
                if bad.any():
                    raise ModelError(
                        f"cannot encode: {int(bad.sum())} sample(s) have non-finite "
                        f"'{v}' values (first: {features.sample_ids[np.flatnonzero(bad)[0]]}); "
                        "check their poses in the bundle."
                    )
        try:
            return self.discretizer_.transform(features)
        except ModelError:
            raise
        except (CausalNavError, ValueError, KeyError) as err:
            raise ModelError(
                f"cannot encode these features with the model's discretizer: "
                f"{err}; compute them as the training data were "
                f"(n_steps={self.n_steps})."
            ) from None

    def predict_proba(self, data, target: str) -> np.ndarray:
        """P(target = 1 | observed variables) for every sample of a bundle / Features."""
        return self.cbn_.predict_proba(self.encode(data), target)

    def predict(self, data) -> pd.DataFrame:
        """The predictions table (the ``predict`` CSV columns, README "Command line").

        Returns
        -------
        DataFrame with columns :meth:`prediction_columns` (:data:`PREDICTION_COLUMNS` for
        competence and intention), one row per sample in bundle order: ``p_<outcome>``
        probabilities (float), ``<outcome>_pred`` labels (int, 1 when p >= 0.5) and
        ``<outcome>_true`` the true labels (nullable Int64, <NA> for unrated samples).
        """
        self._check_fitted()
        features = data if isinstance(data, Features) else self._features(data)
        codes = self.encode(features)
        outcomes = self.outcomes_
        out: dict[str, Any] = {
            "sample_id": [str(s) for s in features.sample_ids],
            "participant_id": [str(p) for p in features.participant_ids],
        }
        probabilities = {o: self.cbn_.predict_proba(codes, o) for o in outcomes}
        for o in outcomes:
            out[f"p_{o}"] = probabilities[o]
        for o in outcomes:
            out[f"{o}_pred"] = (probabilities[o] >= 0.5).astype(np.int64)
        for o in outcomes:
            truth = features.outcomes.get(o, np.full(len(features), np.nan))
            out[f"{o}_true"] = pd.array(truth, dtype="Int64")
        return pd.DataFrame(out, columns=list(self.prediction_columns()))

    def prediction_columns(self) -> tuple[str, ...]:
        """The columns of :meth:`predict`: ids, then ``p_<o>``, ``<o>_pred`` and ``<o>_true``
        per outcome (:data:`PREDICTION_COLUMNS` for the default outcomes)."""
        outcomes = self.outcomes_
        return (
            "sample_id",
            "participant_id",
            *(f"p_{o}" for o in outcomes),
            *(f"{o}_pred" for o in outcomes),
            *(f"{o}_true" for o in outcomes),
        )

    def _features(self, bundle) -> Features:
        """The bundle's features with this model's outcomes (a bundle that does not declare
        a further outcome of the model gets it unrated)."""
        outcomes = self.outcomes_
        declared = {r.name for r in getattr(bundle, "declared_ratings", ())}
        return compute_features(
            bundle,
            n_steps=int(self.n_steps),
            outcomes=[o for o in outcomes if o in OUTCOMES or o in declared],
        )

    def split_of(self, sample_ids: Iterable[str]) -> np.ndarray:
        """``"train"``, ``"test"`` or ``"unseen"`` for each sample id (not in the CSV)."""
        self._check_fitted()
        train, test = set(self.train_ids_), set(self.test_ids_)
        return np.array(
            [
                "test" if s in test else "train" if s in train else "unseen"
                for s in map(str, sample_ids)
            ],
            dtype=object,
        )

    # the artifact
    def _config(self) -> dict:
        rs = self.random_state
        return {
            "bins": None
            if self.bins is None
            else {str(k): int(v) for k, v in dict(self.bins).items()},
            "estimator": str(self.estimator).lower(),
            "equivalent_sample_size": float(self.equivalent_sample_size),
            "n_steps": int(self.n_steps),
            "test_size": int(self.test_size),
            # A Generator cannot be saved; the stored ids and tables still reproduce the model.
            "random_state": int(rs) if isinstance(rs, (int, np.integer)) else None,
        }

    def to_dict(self) -> dict:
        """The artifact's content (everything but the hash); JSON-ready."""
        from .._version import __version__

        self._check_fitted()
        cbn = self.cbn_.to_dict()
        return {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "causalnav_version": __version__,
            "config": self._config(),
            **({} if self.outcomes_ == OUTCOMES else {"outcomes": list(self.outcomes_)}),
            "structure": cbn["structure"],
            "discretizer": self.discretizer_.to_dict(),
            "cardinality": cbn["cardinality"],
            "cpds": cbn["cpds"],
            "supports": cbn["supports"],
            "training": cbn["training"],
            "train_ids": list(self.train_ids_),
            "test_ids": list(self.test_ids_),
            "data": dict(self.data_),
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the versioned JSON artifact atomically; returns the path.

        The file holds :meth:`to_dict` plus ``sha256``, the SHA-256 of the canonical JSON
        (sorted keys, no whitespace) of everything else; :func:`load_model` checks it.
        """
        return _write_text(path, self.to_json())

    def to_json(self) -> str:
        """The artifact as text, exactly what :meth:`save` writes."""
        content = self.to_dict()
        document = {**content, "sha256": _sha256(content)}
        return json.dumps(document, indent=1, allow_nan=False) + "\n"

    def network_annotations(self) -> tuple[dict[str, list[str]], dict[str, list[tuple[str, str]]]]:
        """State names and properties for the BIF / XMLBIF files of this model.

        Returns
        -------
        state_names : dict of str to list of str
            Clusters of a time series ``c0``, ``c1``, ... (k-means, ordered by net change);
            quantile bins ``q0``, ``q1``, ...; the outcomes ``low``, ``high``.
        properties : dict of str to list of (str, str)
            Per variable its ``kind``, ``unit`` (m or deg) and quantity, and per state what
            it means in metres / degrees: a bin's bounds (exact, in degrees), a cluster's
            centroid at the start and end of the window and its net change.
        """
        self._check_fitted()
        from .features import UNITS

        d = self.discretizer_
        names, props = {}, {}
        for v, k in self.cardinality_.items():
            kind = d.kinds_[v]
            u = UNITS[v]
            unit = {"°": "deg", "m": "m"}.get(u.display_unit, "")
            items = [
                (
                    "kind",
                    {
                        "series": "k-means clusters of a time series",
                        "continuous": "quantile bins",
                        "categorical": "rated outcome",
                    }[kind],
                )
            ]
            if unit:
                items += [("unit", unit), ("quantity", u.quantity)]
            if kind == "series":
                names[v] = [f"c{i}" for i in range(k)]
                for i in range(k):
                    c = np.asarray(u.to_display(d.centroids_[v][i]), dtype=float)
                    items.append(
                        (
                            names[v][i],
                            f"centroid from {c[0]:.6g} to {c[-1]:.6g} {unit}"
                            f" (net change {c[-1] - c[0]:+.6g} {unit} over "
                            f"{d.window_s_:g} s)",
                        )
                    )
            elif kind == "continuous":
                names[v] = [f"q{i}" for i in range(k)]
                edges = [float(e) for e in np.asarray(u.to_display(d.edges_[v]), dtype=float)]
                for i in range(k):
                    lo = "[" if i == 0 else "("
                    items.append((names[v][i], f"{lo}{edges[i]!r}, {edges[i + 1]!r}] {unit}"))
            else:
                names[v] = [str(n) for n in d.state_names_[v]]
                items += [(n, f"rating state {i}") for i, n in enumerate(names[v])]
            props[v] = items
        return names, props

    def _network_options(self) -> dict:
        names, props = self.network_annotations()
        return {"state_names": names, "properties": props}

    def network_text(self, fmt: str) -> str:
        """BIF or XMLBIF text of the network, states named and described
        (:meth:`network_annotations`); see :meth:`CBN.network_text`."""
        self._check_fitted()
        return self.cbn_.network_text(fmt, **self._network_options())

    def to_bif(self, path: str | os.PathLike) -> Path:
        """Write the network as BIF (:meth:`network_text`); returns ``path``."""
        self._check_fitted()
        return self.cbn_.to_bif(path, **self._network_options())

    def to_xmlbif(self, path: str | os.PathLike) -> Path:
        """Write the network as XMLBIF (:meth:`network_text`). Name the file ``.bifxml``:
        pyAgrum opens XMLBIF only under that extension. Returns ``path``."""
        self._check_fitted()
        return self.cbn_.to_xmlbif(path, **self._network_options())

    def to_pgmpy(self):
        self._check_fitted()
        return self.cbn_.to_pgmpy()

    @classmethod
    def from_dict(cls, content: Mapping) -> CausalModel:
        """Rebuild from :meth:`to_dict` (no hash or version checks; see :func:`load_model`)."""
        config = content["config"]
        structure = Structure.from_dict(content["structure"])
        # the outcomes (absent in files of the default ones: competence, intention)
        outcomes = tuple(content.get("outcomes", OUTCOMES))
        if outcomes != tuple(structure.outcomes):
            raise ModelError(
                f"the outcomes {list(outcomes)} are not the structure's {list(structure.outcomes)}."
            )
        model = cls(
            bins=config["bins"],
            structure=structure,
            estimator=config["estimator"],
            equivalent_sample_size=config["equivalent_sample_size"],
            n_steps=config["n_steps"],
            test_size=config["test_size"],
            random_state=config["random_state"],
        )
        model.check_params()
        cbn = CBN.from_dict(
            {
                "estimator": config["estimator"],
                "equivalent_sample_size": config["equivalent_sample_size"],
                **{
                    k: content[k]
                    for k in ("structure", "cardinality", "cpds", "supports", "training")
                },
            }
        )
        discretizer = Discretizer.from_dict(content["discretizer"])
        mismatch = [
            v for v in structure.nodes if discretizer.cardinality_.get(v) != cbn.cardinality_[v]
        ]
        if mismatch:
            raise ModelError(
                f"the discretizer and the CPDs disagree on the intervals of {mismatch}."
            )
        model.discretizer_ = discretizer
        model.cbn_ = cbn
        model.cardinality_ = cbn.cardinality_
        model.train_ids_ = tuple(str(s) for s in content["train_ids"])
        model.test_ids_ = tuple(str(s) for s in content["test_ids"])
        model.data_ = dict(content.get("data", {}))
        return model


def load_model(path: str | os.PathLike | bytes, *, name: str | None = None) -> CausalModel:
    """Read a model saved by :meth:`CausalModel.save`, refusing anything doubtful.

    Checks, in order: the file is JSON of format :data:`FORMAT_NAME`; its major format
    version is this library's (else refused: retrain); its SHA-256 content hash matches
    (else refused: edited by hand or corrupted); a different causalnav version only warns.

    >>> model = load_model("assets/robot_following_sim.model.json")
    >>> model.estimator, len(model.test_ids_), model.data_["name"]
    ('mle', 120, 'robot_following_sim')

    Raises
    ------
    ModelError
        With the reason and what to do.
    """
    from .._version import __version__
    from ..data.limits import limit_message, over

    retrain = "retrain it (CausalModel().fit(bundle).save(path), or the train command)"
    raw: bytes | None = None
    if isinstance(path, (bytes, bytearray)):  # an upload: the artifact's bytes
        raw, path = bytes(path), Path(name or "uploaded model")
        size = len(raw)
    else:
        path = Path(path)
        try:
            size = path.stat().st_size if path.is_file() else 0
        except OSError:
            size = 0  # read_bytes below reports it
    if over("model_bytes", size):
        raise ModelError(f"{str(path)!r}: " + limit_message("model_bytes", size, "the model file"))
    if raw is None:
        try:
            raw = path.read_bytes()
        except OSError as err:
            raise ModelError(
                f"cannot read model {str(path)!r}: {err.strerror or err}; "
                f"expected the JSON file written by CausalModel.save (or the train "
                "command)."
            ) from None
    try:
        document = json.loads(raw.decode("utf-8"))
    except RecursionError:  # brackets nested thousands deep
        raise ModelError(
            f"{str(path)!r} is not a causalnav model: its JSON nests deeper "
            f"than Python can read; the file is corrupted or hostile; "
            f"{retrain}."
        ) from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ModelError(
            f"{str(path)!r} is not a causalnav model: not valid JSON ({err}); "
            f"the file is corrupted or of another kind; {retrain}."
        ) from None
    if not isinstance(document, dict) or document.get("format") != FORMAT_NAME:
        found = document.get("format") if isinstance(document, dict) else type(document).__name__
        raise ModelError(
            f"{str(path)!r} is not a causalnav model (format {found!r}, expected "
            f"{FORMAT_NAME!r}); pass a file written by CausalModel.save (or the train "
            "command)."
        )
    version = str(document.get("format_version"))
    if version.split(".")[0] != FORMAT_VERSION.split(".")[0]:
        raise ModelError(
            f"{str(path)!r} has model format version {version}, this causalnav "
            f"{__version__} reads {FORMAT_VERSION.split('.')[0]}.x; {retrain} "
            "(or use the causalnav version that wrote it)."
        )
    stored = document.pop("sha256", None)
    try:
        actual = _sha256(document)
    except ValueError:  # NaN or infinity smuggled in
        actual = None
    if stored != actual:
        reason = "has no content hash" if stored is None else "fails its content-hash check"
        raise ModelError(
            f"{str(path)!r} {reason}: it was edited by hand or corrupted after "
            f"it was saved; restore the original file or {retrain}."
        )
    if document.get("causalnav_version") != __version__:
        warnings.warn(
            f"{str(path)} was saved by causalnav {document.get('causalnav_version')}"
            f"; this is {__version__}. It loads, but retrain if predictions matter.",
            UserWarning,
            stacklevel=2,
        )
    try:
        return CausalModel.from_dict(document)
    except ModelError as err:
        raise ModelError(f"{str(path)!r} is inconsistent: {err} {retrain}.") from None
    except (CausalNavError, KeyError, TypeError, ValueError, IndexError) as err:
        raise ModelError(
            f"{str(path)!r} is incomplete or malformed ({type(err).__name__}: {err}); {retrain}."
        ) from None
