"""The Λ search's shortcuts give what refitting gives (docs/evaluation.md "Cost model").

On the default bundle (60 participants, 3,000 samples) and a sample of its (test,
validation) splits: the shared k-means preparation, its k-means++ and the k-means++ prefix
trick give the centroids of ``KMeans.fit`` bit for bit (so does ``kmeans_ordered``, which the
Discretizer uses), the checked distance expansion gives the codes of
``Discretizer.transform``, and the validation F1 of sampled configurations of the full grid
equals a plain ``Discretizer`` + ``CBN`` refit (within 1e-12; in fact exactly).
"""

from __future__ import annotations

import numpy as np
import pytest
from oracles import pair_f1_numpy, split_val_f1_reference

from causalnav import evaluation as ev
from causalnav.evaluation import cv as ev_cv
from causalnav.evaluation import protocol as ev_protocol
from causalnav.model.discretize import (
    Discretizer,
    KMeansData,
    kmeans_fit_ordered,
    kmeans_ordered,
    nearest_centre,
    nearest_checked,
    single_thread,
)
from causalnav.model.features import SERIES_VARIABLES

#: (test, validation) participant indices sampled from the default bundle's 60.
SPLITS = [(0, 1), (17, 42), (59, 30)]


@pytest.fixture(scope="module")
def default_features(root):
    from causalnav import compute_features, load_bundle

    return compute_features(load_bundle(root / "assets" / "robot_following_sim"))


@pytest.fixture(scope="module")
def search_data(default_features):
    return ev_protocol._search_data(default_features)


def _train_mask(data, pair):
    return (data.groups != pair[0]) & (data.groups != pair[1])


@pytest.mark.slow
@pytest.mark.parametrize("pair", SPLITS[:2])
def test_shared_kmeans_equals_kmeans_fit(search_data, pair):
    data, _ = search_data
    seeds = ev_protocol._series_seeds(0)
    train = _train_mask(data, pair)
    for var in SERIES_VARIABLES:
        X = data.series[var][train]
        with single_thread():
            prepared = KMeansData(X)
            many = prepared.centroids_many(range(2, 13), seeds[var], 1)
            restarts = {k: prepared.centroids(k, seeds[var], 3) for k in (2, 7, 12)}
        for k in range(2, 13):  # kmeans_fit_ordered: KMeans(...).fit(X) itself
            np.testing.assert_array_equal(many[k], kmeans_fit_ordered(X, k, seeds[var], 1))
        for k, c in restarts.items():
            np.testing.assert_array_equal(c, kmeans_fit_ordered(X, k, seeds[var], 3))
        for k in (4, 11):  # the Discretizer's default: 10 restarts
            np.testing.assert_array_equal(
                kmeans_ordered(X, k, seeds[var], 10), kmeans_fit_ordered(X, k, seeds[var], 10)
            )


@pytest.mark.slow
def test_plusplus_equals_scikit_learn(search_data):
    """KMeansData's k-means++ is scikit-learn's _kmeans_plusplus, float for float, for one
    draw from a fresh seed and for restarts drawn one after another from one generator."""
    from sklearn.cluster._kmeans import _kmeans_plusplus

    data, _ = search_data
    train = _train_mask(data, SPLITS[1])
    for var in SERIES_VARIABLES:
        prepared = KMeansData(data.series[var][train])

        def reference(k, rs, prepared=prepared):
            return _kmeans_plusplus(
                prepared.Xc,
                k,
                random_state=rs,
                x_squared_norms=prepared.norms,
                sample_weight=prepared.weight,
            )[0]

        for k in (2, 3, 7, 8, 12, 20):
            for seed in (0, 7, 2**31 - 2):
                np.testing.assert_array_equal(
                    prepared._plusplus(k, np.random.RandomState(seed)),
                    reference(k, np.random.RandomState(seed)),
                )
        mine, theirs = np.random.RandomState(5), np.random.RandomState(5)
        for _ in range(4):
            np.testing.assert_array_equal(prepared._plusplus(6, mine), reference(6, theirs))


def _same_bits(a, b):
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


def _same_state(a, b):
    return all(np.array_equal(x, y) for x, y in zip(a.get_state(), b.get_state()))


class _CountFallbacks:
    """Counts KMeansData._plusplus_numpy calls made by the compiled path's fallback."""

    def __init__(self, monkeypatch):
        self.count = 0
        numpy_run = KMeansData._plusplus_numpy

        def counted(prepared, k, rs):
            if not isinstance(rs, np.random.RandomState):  # the replayed draws
                self.count += 1
            return numpy_run(prepared, k, rs)

        monkeypatch.setattr(KMeansData, "_plusplus_numpy", counted)


def _assert_plusplus_same(prepared, k, seed, restarts=1, slack=None):
    """The compiled k-means++ and the numpy steps: the same centres bit for bit and the
    same generator state after each of ``restarts`` runs drawn in turn."""
    mine, theirs = np.random.RandomState(seed), np.random.RandomState(seed)
    for _ in range(restarts):
        got = prepared._plusplus(k, mine, slack=slack)
        assert _same_bits(got, prepared._plusplus_numpy(k, theirs))
        assert _same_state(mine, theirs)


def test_plusplus_draws_at_once_are_the_draws_per_step():
    """One uniform(size=(k - 1) * trials) after the first choice: the same doubles as k - 1
    calls of uniform(size=trials), and the generator ends in the same state. Re-seeding a
    used generator gives a fresh one's state."""
    for k in range(2, 21):
        trials = 2 + int(np.log(k))
        for seed in (0, 7, 2**31 - 2):
            a, b = np.random.RandomState(seed), np.random.RandomState(seed)
            assert a.choice(50, p=np.full(50, 0.02)) == b.choice(50, p=np.full(50, 0.02))
            per_step = np.concatenate([a.uniform(size=trials) for _ in range(k - 1)])
            assert _same_bits(per_step, b.uniform(size=(k - 1) * trials))
            assert _same_state(a, b)
            a.seed(seed)  # centroids_many re-seeds one generator: a fresh one's state
            assert _same_state(a, np.random.RandomState(seed))


@pytest.mark.slow
def test_compiled_plusplus_equals_numpy_steps(search_data, monkeypatch):
    """KMeansData._plusplus (compiled, certified) gives the numpy steps' centres bit for bit
    and leaves the generator in the same state: the default bundle's three series (all
    samples and a training set), k = 2..20, seeds, restarts drawn in turn from one
    generator. The certified decisions are nearly always enough (few fallbacks)."""
    data, _ = search_data
    fallbacks = _CountFallbacks(monkeypatch)
    runs = 0
    for var in SERIES_VARIABLES:
        for X in (data.series[var], data.series[var][_train_mask(data, SPLITS[0])]):
            prepared = KMeansData(X)
            for k in range(2, 21):
                for seed in (0, 7, 2**31 - 2):
                    _assert_plusplus_same(prepared, k, seed)
                    runs += 1
            for k in (6, 12):
                _assert_plusplus_same(prepared, k, 5, restarts=4)
                runs += 8
    assert fallbacks.count <= runs // 100


def test_compiled_plusplus_fallback_is_exact(monkeypatch):
    """slack = inf: every run is handed to the numpy steps (on the replayed draws); the
    centres and the generator's final state are still the numpy run's."""
    fallbacks = _CountFallbacks(monkeypatch)
    rng = np.random.default_rng(3)
    prepared = KMeansData(rng.normal(size=(700, 9)) * [1, 2, 3, 1, 1, 5, 1, 1, 0.1])
    for k in (1, 2, 5, 12):
        _assert_plusplus_same(prepared, k, k, slack=np.inf)
        _assert_plusplus_same(prepared, k, 11, restarts=3, slack=np.inf)
    assert fallbacks.count == 4 * 4 - 4  # k = 1 has no decision to hand over
    _assert_plusplus_same(prepared, 7, 0, restarts=3)  # the default: certified
    assert fallbacks.count == 12


def test_compiled_plusplus_duplicates_and_tiny_data():
    """Duplicated points (candidates at the same coordinates, distances 0 to chosen
    centres), a grid of ties, n = k and n = k + 1: the numpy steps' centres and final state,
    and scikit-learn's _kmeans_plusplus's centres."""
    from sklearn.cluster._kmeans import _kmeans_plusplus

    rng = np.random.default_rng(11)
    base = rng.normal(size=(15, 9))
    grid = np.array([[x, y] for x in range(-3, 4) for y in range(-3, 4)], dtype=float)
    sets = [
        base[rng.integers(0, 15, size=300)],  # 15 distinct points, repeated
        np.vstack([base[:3]] * 40 + [rng.normal(size=(100, 9))]),
        grid,
        np.vstack([grid, grid]),
        np.zeros((40, 3)),
        np.vstack([np.zeros((30, 2)), [[1.0, 1.0]]]),
    ]
    for k in (2, 3, 5, 8, 12):
        sets += [
            rng.normal(size=(k, 4)),
            rng.normal(size=(k + 1, 4)),
            np.vstack([base[:1, :4]] * k),
            np.vstack([base[:2, :4]] * k)[: k + 1],
        ]
    for X in sets:
        prepared = KMeansData(X)
        for k in sorted({2, 3, 5, 8, 12, len(X)} & set(range(2, len(X) + 1))):
            for seed in (0, 1, 2):
                _assert_plusplus_same(prepared, k, seed, restarts=2)
                theirs = _kmeans_plusplus(
                    prepared.Xc,
                    k,
                    random_state=np.random.RandomState(seed),
                    x_squared_norms=prepared.norms,
                    sample_weight=prepared.weight,
                )[0]
                assert _same_bits(prepared._plusplus(k, np.random.RandomState(seed)), theirs)


@pytest.mark.slow
def test_discretizer_kmeans_equals_kmeans_fit(default_features):
    """Discretizer.fit (n_init=10, its seeds) has KMeans.fit's centroids, bit for bit."""
    from causalnav._random import check_random_state, derive_seed

    disc = Discretizer(n_init=10).fit(default_features)
    rng = check_random_state(0)
    for var in SERIES_VARIABLES:
        seed = derive_seed(rng)
        np.testing.assert_array_equal(
            disc.centroids_[var],
            kmeans_fit_ordered(default_features.series[var], disc.bins_[var], seed, 10),
        )


def _sklearn_lloyd(prepared, init):
    from sklearn.cluster._kmeans import _kmeans_single_lloyd

    labels, inertia, centres, _ = _kmeans_single_lloyd(
        prepared.Xc, prepared.weight, init.copy(), max_iter=300, tol=prepared.tol, n_threads=1
    )
    return labels, inertia, centres


def _assert_same_lloyd(mine, theirs):
    np.testing.assert_array_equal(mine[0], theirs[0])  # labels
    np.testing.assert_array_equal(mine[2], theirs[2])  # centres, bit for bit
    assert mine[1] == theirs[1]  # inertia


@pytest.mark.slow
def test_compiled_lloyd_equals_scikit_learn(search_data):
    """KMeansData._lloyd (compiled, certified) returns _kmeans_single_lloyd's labels, centres
    and inertia exactly: every series variable, every cluster count of the grids, seeds."""
    data, _ = search_data
    train = _train_mask(data, SPLITS[2])
    for var in SERIES_VARIABLES:
        prepared = KMeansData(data.series[var][train])
        for k in range(2, 13):
            for seed in (0, 11):
                init = prepared._plusplus(k, np.random.RandomState(seed))
                _assert_same_lloyd(prepared._lloyd(init), _sklearn_lloyd(prepared, init))


@pytest.mark.parametrize(
    "margins",
    [
        (np.inf, 1e-5, 1e-12),  # every E-step to scikit-learn
        (1e-10, np.inf, 1e-12),  # bounds never skip a point
        (1e-10, 1e-5, np.inf),  # numpy takes every tol decision
        (0.0, 0.0, 0.0),
    ],
)  # no safety margin at all
def test_compiled_lloyd_fallbacks_equal_scikit_learn(margins):
    """Each of the compiled Lloyd's hand-overs gives scikit-learn's result too."""
    from causalnav.model._lloyd import lloyd

    rng = np.random.default_rng(3)
    prepared = KMeansData(rng.normal(size=(700, 9)) * [1, 2, 3, 1, 1, 5, 1, 1, 0.1])
    for k in (2, 5, 12):
        init = prepared._plusplus(k, np.random.RandomState(k))
        mine = lloyd(
            prepared.Xc,
            np.ascontiguousarray(prepared.Xc.T),
            np.sqrt(prepared.norms),
            prepared.weight,
            init,
            prepared.tol,
            300,
            margins,
        )
        _assert_same_lloyd(mine, _sklearn_lloyd(prepared, init))


def test_compiled_lloyd_ties_and_empty_clusters_equal_scikit_learn():
    """Points exactly between two centres (scikit-learn's argmin picks the lower index) and a
    centre no point is near (scikit-learn relocates it to a far point): both go to
    scikit-learn's own iteration, and the result is its."""
    grid = np.array([[x, y] for x in range(-3, 4) for y in range(-3, 4)], dtype=float)
    prepared = KMeansData(grid)
    init = np.array([[-1.0, 0.0], [1.0, 0.0]]) - grid.mean(axis=0)
    mine = prepared._lloyd(init)
    _assert_same_lloyd(mine, _sklearn_lloyd(prepared, init))
    assert set(mine[0][grid[:, 0] == 0]) == {0}  # the ties went to the lower index

    X = np.random.default_rng(0).normal(size=(500, 3))
    prepared = KMeansData(X)
    init = np.vstack([prepared.Xc[:3], [[50.0, 50.0, 50.0]]])
    mine = prepared._lloyd(init)
    _assert_same_lloyd(mine, _sklearn_lloyd(prepared, init))
    assert len(np.unique(mine[0])) == 4  # the far centre was relocated, not left empty


def _expansion(X, C):
    """|x|^2 - 2 x.c + |c|^2 in the order the compiled E-step sums it (|x| squared back)."""
    xn = np.sqrt((X**2).sum(axis=1))[:, None]
    dot = X[:, :1] * C[:, 0]
    for f in range(1, X.shape[1]):
        dot = dot + X[:, f : f + 1] * C[:, f]
    return (xn * xn - 2.0 * dot) + (C**2).sum(axis=1)


def _sklearn_estep(X, C):
    from sklearn.cluster._k_means_lloyd import lloyd_iter_chunked_dense

    labels = np.full(len(X), -1, dtype=np.int32)
    lloyd_iter_chunked_dense(
        X,
        np.ones(len(X)),
        C.copy(),
        np.zeros_like(C),
        np.zeros(len(C)),
        labels,
        np.zeros(len(C)),
        1,
        update_centers=False,
    )
    return labels


def _near_ties():
    """Centres (-0.8, 0) and (1.3, 0) and 600 points within a few ulps of |x|^2 of the plane
    between them, far from the origin (|x| up to 1e6): nearly, but never exactly, tied in
    the expansion, and some of them ordered the other way by it than by scikit-learn (whose
    ``|c|^2 - 2 x.c`` leaves |x|^2 out)."""
    C = np.array([[-0.8, 0.0], [1.3, 0.0]])
    rng = np.random.default_rng(0)
    y = 10 ** rng.uniform(2, 6, 3000)
    X = np.column_stack([0.25 + rng.uniform(-3, 3, 3000) * y * y * 2**-52 / 2.1, y])
    e = _expansion(X, C)
    X = np.ascontiguousarray(X[e[:, 0] != e[:, 1]][:600])
    return X, C


def test_near_ties_are_left_to_scikit_learn():
    """Points nearly (not exactly) equidistant from two centres: the compiled E-step must
    hand them to scikit-learn's own iteration, whose labels and centres Lloyd then returns
    (after one iteration, where a point decided by the expansion would move a centre, and
    at convergence); ``nearest_checked`` recomputes them with ``nearest_centre``."""
    from sklearn.cluster._kmeans import _kmeans_single_lloyd

    from causalnav.model._lloyd import lloyd

    X, C = _near_ties()
    wrong = np.argmin(_expansion(X, C), axis=1) != _sklearn_estep(X, C)
    assert wrong.any() and not wrong.all()  # the expansion alone would mislabel a few
    Xt, xn, ones = np.ascontiguousarray(X.T), np.sqrt((X**2).sum(axis=1)), np.ones(len(X))
    for max_iter in (1, 2, 300):
        labels, inertia, centres, _ = _kmeans_single_lloyd(
            X, ones, C.copy(), max_iter=max_iter, tol=1e-4, n_threads=1
        )
        _assert_same_lloyd(lloyd(X, Xt, xn, ones, C, 1e-4, max_iter), (labels, inertia, centres))
    np.testing.assert_array_equal(nearest_checked(X, C), nearest_centre(X, C))


def test_quantile_edges_many_equal_one_k_at_a_time(search_data):
    """One np.quantile call for every Λ gives each Λ's edges (and merge message) exactly as
    quantile_edges does for that Λ alone: real scalars of a training set, and values with
    heavy ties (merged edges)."""
    from causalnav.model.intervals import quantile_edges, quantile_edges_many

    data, _ = search_data
    train = _train_mask(data, SPLITS[1])
    ties = np.repeat([0.0, 0.1, 0.1, 0.5, 2.0], 40)
    for var, x in [
        *((v, data.scalars[v][train]) for v in data.scalars),
        ("total_robot_rotation", ties),
    ]:
        many = quantile_edges_many(x, range(2, 13), var)
        for k in range(2, 13):
            edges, msg = quantile_edges(x, k, var)
            np.testing.assert_array_equal(many[k][0], edges)
            assert many[k][1] == msg
    assert quantile_edges_many(ties, [6], "total_robot_rotation")[6][1]  # merged, said so


def test_checked_nearest_equals_nearest_with_ties():
    rng = np.random.default_rng(7)
    for scale in (1e-3, 1.0, 50.0):
        X = rng.normal(size=(400, 9)) * scale
        C = X[rng.choice(400, 6, replace=False)].copy()
        X[:6] = C  # points on a centroid
        X[6] = (C[0] + C[1]) / 2  # exactly between two centroids
        X[7] = C[2] + 1e-17  # below float resolution of C[2]
        C[5] = C[4]  # two equal centroids: the lower index wins
        np.testing.assert_array_equal(nearest_checked(X, C), nearest_centre(X, C))
    for k in (2, 12, 40, 300):  # many centroids, ties among them too
        X = rng.normal(size=(500, 9))
        C = X[rng.choice(500, k, replace=False)].copy()
        C[-1] = C[0]
        X[1] = (C[0] + C[1]) / 2
        np.testing.assert_array_equal(nearest_checked(X, C), nearest_centre(X, C))


@pytest.mark.slow
@pytest.mark.parametrize("pair", SPLITS)
def test_search_codes_equal_discretizer_codes(default_features, search_data, pair):
    """Every cluster count of the full grid: the search's codes of every sample (training
    and validation) are Discretizer.fit(train).transform(all)'s codes."""
    data, pids = search_data
    seeds = ev_protocol._series_seeds(0)
    train = _train_mask(data, pair)
    grid = ev.GRIDS["paper"]
    got = {
        var: ev_protocol._search_codes(data, train, var, ks, seeds, 1)
        for var, ks in (
            ("robot_rotation_change", grid.rotation),
            ("robot_pos_change", grid.position),
            ("human_pos_change", grid.human),
        )
    }
    rated = ev_cv._rated(default_features)
    feats = default_features.subset(np.flatnonzero(rated))
    for k in grid.rotation:
        bins = {
            "robot_rotation_change": k,
            "robot_pos_change": k,
            "human_pos_change": min(k, max(grid.human)),
        }
        codes = (
            Discretizer(bins=bins, n_init=1)
            .fit(feats.subset(np.flatnonzero(train)))
            .transform(feats)
        )
        for var, k_var in bins.items():
            tr, va = got[var][k_var]
            np.testing.assert_array_equal(codes[var].to_numpy()[train], tr)
            np.testing.assert_array_equal(codes[var].to_numpy()[~train], va)


@pytest.mark.slow
def test_search_f1_equals_refit_on_sampled_splits(default_features, search_data):
    """Sampled configurations of the full 21,175-configuration grid, both directions of
    each sampled pair: F1 within 1e-12 of a plain refit (in fact equal), so the selection,
    which only sums these F1, is the refit's."""
    data, pids = search_data
    grid = ev.GRIDS["paper"]
    rng = np.random.default_rng(0)
    configs = sorted(
        set(rng.choice(grid.size, 5, replace=False).tolist())
        | {
            0,
            grid.size - 1,
            grid.index_of(
                {
                    "initial_robot_rotation": 4,
                    "total_robot_rotation": 4,
                    "robot_rotation_change": 11,
                    "robot_pos_change": 10,
                    "human_pos_change": 4,
                }
            ),
        }
    )
    for (a, b), f1 in ev_protocol._pair_batch(
        data, [tuple(sorted(p)) for p in SPLITS], grid, "mle", 10.0, 1, ev_protocol._series_seeds(0)
    ):
        for test, val, col in ((b, a, 0), (a, b, 1)):
            for c in configs:
                want = split_val_f1_reference(
                    default_features, pids[test], pids[val], grid.bins_of(c), n_init=1
                )
                np.testing.assert_allclose(f1[:, col, c], want, rtol=0, atol=1e-12)
                np.testing.assert_array_equal(f1[:, col, c], want)


@pytest.mark.slow
def test_search_equals_its_plain_refit_path(search_data):
    """The whole table of one training set, every configuration of the full grid: the
    shortcuts against one KMeans.fit per Λ and nearest_centre (refit=True), exactly."""
    data, _ = search_data
    seeds = ev_protocol._series_seeds(0)
    grid = ev.GRIDS["paper"]
    [(_, fast)] = ev_protocol._pair_batch(data, [(3, 44)], grid, "mle", 10.0, 1, seeds)
    [(_, plain)] = ev_protocol._pair_batch(data, [(3, 44)], grid, "mle", 10.0, 1, seeds, refit=True)
    np.testing.assert_array_equal(fast, plain)


# --- the compiled kernel (counting, CPDs, posterior, F1) -------------------------------------

#: Training sets ("all but the pair") where the kernel is compared with the numpy loop.
KERNEL_PAIRS = [(0, 31), (17, 42), (30, 59)]


@pytest.fixture(scope="module")
def pair_codes(search_data):
    """Codes of every Λ of the full grid (paper-human4's are a subset) per training set."""
    data, _ = search_data
    seeds = ev_protocol._series_seeds(0)
    with single_thread():
        return {
            pair: ev_protocol._pair_codes(data, pair, ev.GRIDS["paper"], 1, seeds)
            for pair in KERNEL_PAIRS
        }


@pytest.mark.slow
@pytest.mark.parametrize("grid", ["paper-human4", "paper"])
@pytest.mark.parametrize("estimator", ["mle", "bdeu"])
def test_kernel_equals_the_numpy_loop(pair_codes, grid, estimator):
    """The whole table of a training set (every configuration, both participants, both
    targets) from the compiled kernel is the former numpy loop's, exactly."""
    g = ev.GRIDS[grid]
    for codes in pair_codes.values():
        got = ev_protocol._pair_f1(codes, g, estimator, 10.0)
        want = pair_f1_numpy(codes, g, estimator, 10.0)
        assert got.shape == want.shape == (2, 2, g.size)
        assert np.array_equal(got, want, equal_nan=True)


def test_kernel_human_table_is_estimate_cpd():
    """P(h | c, n, P) in the kernel: estimate_cpd's floats (MLE with unseen columns, BDeu
    with several ess), for table sizes up to those of the grids and beyond."""
    from causalnav.evaluation._search_kernel import human_cpd
    from causalnav.model.cbn import estimate_cpd

    rng = np.random.default_rng(11)
    for _ in range(60):
        kH, kP = (int(v) for v in rng.integers(2, 14, 2))
        n = int(rng.integers(0, 500))
        h, c, i, p = (rng.integers(0, k, n) for k in (kH, 2, 2, kP))
        counts = np.zeros((kH, 2, 2, kP), dtype=np.int64)
        np.add.at(counts, (h, c, i, p), 1)
        for estimator, ess in (("mle", 10.0), ("bdeu", 10.0), ("bdeu", 0.37), ("bdeu", 1e3)):
            np.testing.assert_array_equal(
                human_cpd(h, c, i, p, kH, kP, estimator == "mle", ess),
                estimate_cpd(counts, estimator, ess),
            )


def test_elementary_intervals_rebuild_every_bin():
    """Every quantile bin of every Λ is the range [lo, hi) of elementary intervals the
    kernel derives from the codes alone: a training sample is in a validation sample's bin
    exactly when its elementary interval is in that range (ties and merged edges included,
    validation values beyond the training range too)."""
    from causalnav.evaluation._search_kernel import _elementary
    from causalnav.model.discretize import bin_index, quantile_edges

    rng = np.random.default_rng(5)
    for trial in range(12):
        if trial % 3 == 0:  # heavy ties: quantile edges merge, fewer bins than Λ
            x = rng.integers(0, 4, 400).astype(float)
        else:
            x = rng.normal(size=400) * 10 ** rng.uniform(-3, 3)
        tr, va = x[:300], x[300:] * 1.5
        edges = [quantile_edges(tr, k, "initial_robot_rotation")[0] for k in range(2, 7)]
        c_tr = np.stack([bin_index(tr, e) for e in edges])
        c_va = np.stack([bin_index(va, e) for e in edges])
        e_tr, m, lo, hi = _elementary(c_tr, c_va)
        assert 0 <= e_tr.min() and e_tr.max() < m
        inside = (lo[:, :, None] <= e_tr[None, None, :]) & (e_tr[None, None, :] < hi[:, :, None])
        np.testing.assert_array_equal(inside, c_tr[:, None, :] == c_va[:, :, None])
