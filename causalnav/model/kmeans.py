"""k-means for Alg. 1's series variables: ordered centroids, exactly as ``KMeans.fit``.

``kmeans_ordered`` (through :class:`KMeansData`) gives the centroids of scikit-learn's
``KMeans(n_clusters=k, n_init=n_init, random_state=seed).fit`` bit for bit, renumbered by
the centroid's last value; ``kmeans_fit_ordered`` calls ``KMeans.fit`` itself (the reference).
k-means++ and Lloyd run compiled (``_plusplus``, ``_lloyd``), each decision certified
against scikit-learn's floats or handed back to scikit-learn / numpy. ``nearest_checked``
assigns codes by a compiled distance expansion with a safety margin, falling back to the
exact distance where the margin is thin. ``tests/test_search_shortcuts.py`` holds the
proofs; docs/evaluation.md ("Cost model") the reasons. :mod:`causalnav.model.discretize`
re-exports every name.
"""

from __future__ import annotations

import warnings

import numpy as np

from .intervals import ClusterSpread


def kmeans_ordered(X: np.ndarray, k: int, seed: int, n_init: int) -> np.ndarray:
    """k-means centroids, renumbered by ascending last value (ties: earlier values, then label).

    ``KMeans(n_clusters=k, n_init=n_init, random_state=seed, algorithm="lloyd").fit(X)``'s
    centroids, bit for bit: float64 data runs its steps through :class:`KMeansData` (the
    same steps without ``fit``'s per-call validation and thread-pool set-up, k-means++ and
    Lloyd compiled and certified); anything else goes to ``KMeans.fit`` itself. Tests
    compare both with ``KMeans.fit``.
    """
    X = np.asarray(X)
    if not (
        X.dtype == np.float64
        and X.ndim == 2
        and len(X) >= k
        and isinstance(seed, (int, np.integer))
        and not isinstance(seed, bool)
    ):
        return kmeans_fit_ordered(X, k, seed, n_init)
    # One thread: a few thousand 9-d points gain nothing from OpenMP, and on a shared machine
    # (or under cross-validation jobs) oversubscribed threads made a 0.15 s fit take seconds.
    with single_thread():
        return KMeansData(X).centroids(int(k), int(seed), int(n_init))


def kmeans_fit_ordered(X: np.ndarray, k: int, seed, n_init: int) -> np.ndarray:
    """:func:`kmeans_ordered` by ``KMeans.fit`` itself: the reference the tests compare
    with, and the Λ search's plain baseline (``refit=True``)."""
    from sklearn.cluster import KMeans  # lazy: keeps `import causalnav` light
    from threadpoolctl import threadpool_limits

    with warnings.catch_warnings(), threadpool_limits(limits=1):
        # Distinct points were checked; a rare duplicate-centroid warning is harmless.
        warnings.simplefilter("ignore", category=UserWarning)
        km = KMeans(n_clusters=k, n_init=n_init, random_state=seed, algorithm="lloyd").fit(X)
    return _order_centroids(np.asarray(km.cluster_centers_, dtype=float))


def _order_centroids(c: np.ndarray) -> np.ndarray:
    k = len(c)
    # np.lexsort: last key is primary -> (label, c[:, 0], ..., c[:, K]) makes c[:, K] primary.
    order = np.lexsort((np.arange(k),) + tuple(c[:, j] for j in range(c.shape[1])))
    return np.ascontiguousarray(c[order])


_CONTROLLER = None


def single_thread():
    """``threadpool_limits(limits=1)`` through one cached controller.

    Creating a ``threadpoolctl`` controller scans the loaded libraries (~3 ms, as long as a
    small k-means fit); the Λ search enters this once per batch of training sets.
    """
    global _CONTROLLER
    from sklearn.cluster import KMeans  # noqa: F401  (load scikit-learn's OpenMP first)
    from threadpoolctl import ThreadpoolController

    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=1)


class _Replay:
    """Stands for a RandomState that has drawn ``first`` (``choice``) and then ``rands``
    (one ``uniform(size=trials)`` per row): gives them back in that order."""

    def __init__(self, first, rands):
        self._first, self._rows = first, iter(rands)

    def choice(self, n, p):
        return self._first

    def uniform(self, size):
        row = next(self._rows)
        assert row.shape == (size,)
        return row


class KMeansData:
    """One training matrix prepared once for many :func:`kmeans_ordered` fits.

    ``KMeans(n_clusters=k, n_init=n_init, random_state=seed, algorithm="lloyd").fit(X)``
    spends most of a fit on a few thousand 9-d points in input validation, centring, norms
    and thread-pool bookkeeping, which are the same for every k. :meth:`centroids` runs the
    steps of ``KMeans.fit`` (the same centring, tolerance, seeds and restarts) with that
    preparation shared; its k-means++ and Lloyd are compiled (``_plusplus``, ``_lloyd``) and
    certified to give ``_kmeans_plusplus``'s and ``_kmeans_single_lloyd``'s results, so it
    returns the same centroids bit for bit (tests check it). Used by
    the Λ search (``causalnav.evaluation``), which fits ~20-30 cluster counts per training
    set; callers run it inside one ``threadpool_limits(limits=1)``.
    """

    def __init__(self, X: np.ndarray):
        from sklearn.utils.extmath import row_norms

        from ._sklearn import private

        _tolerance = private("_tolerance")

        X = np.array(X, dtype=np.float64, order="C", copy=True)
        self.tol = _tolerance(X, 1e-4)  # KMeans' default tol, on the uncentred data as fit
        self.mean = X.mean(axis=0)
        X -= self.mean
        self.Xc = X
        self.norms = row_norms(X, squared=True)
        self.weight = np.ones(len(X), dtype=np.float64)
        # X.T and |x|, for the compiled code, made on first use
        self._Xt: np.ndarray | None = None
        self._xnorm: np.ndarray | None = None
        self._tss: float | None = None  # sum of |x|^2, for the compiled k-means++

    def _lloyd(self, init: np.ndarray, want_inertia: bool = True):
        """``_kmeans_single_lloyd(self.Xc, ones, init, max_iter=300, tol=self.tol,
        n_threads=1)``'s (labels, inertia, centres), bit for bit, compiled
        (:func:`causalnav.model._lloyd.lloyd` says why it is the same)."""
        from ._lloyd import lloyd

        if self._xnorm is None:
            if self._Xt is None:
                self._Xt = np.ascontiguousarray(self.Xc.T)
            self._xnorm = np.sqrt(self.norms)
        assert self._Xt is not None  # made before (or with) _xnorm
        return lloyd(
            self.Xc,
            self._Xt,
            self._xnorm,
            self.weight,
            init,
            self.tol,
            300,
            want_inertia=want_inertia,
        )

    def _plusplus(self, k: int, rs, slack: float | None = None) -> np.ndarray:
        """``sklearn.cluster._kmeans._kmeans_plusplus(self.Xc, k, ...)``'s centres, bit for
        bit, drawing from ``rs`` exactly as it does: the same first draw, then the ``k - 1``
        steps' uniforms at once (the same doubles and the same final state as one call per
        step; tests check). The steps run compiled with every decision certified
        (:mod:`causalnav.model._plusplus` says why); if one is too close to call,
        :meth:`_plusplus_numpy` redoes the run on the very same draws (replayed, which
        leaves ``rs`` as it is: in the state the numpy run would leave it in; saving and
        restoring the generator's state instead costs ~45 µs, more than a small run).
        ``slack``: the certification margin (tests pass inf to force the fallback)."""
        from ._plusplus import SLACK, seed_indices

        X, w = self.Xc, self.weight  # the kernel takes the weights to be ones, as here
        trials = 2 + int(np.log(k))
        first = rs.choice(len(X), p=w / w.sum())
        rands = (
            rs.uniform(size=(k - 1) * trials).reshape(k - 1, trials)
            if k > 1
            else np.empty((0, trials))
        )
        if self._Xt is None:
            self._Xt = np.ascontiguousarray(X.T)
        if self._tss is None:
            self._tss = float(self.norms.sum())
        chosen = np.empty(k, dtype=np.int64)
        if seed_indices(
            X,
            self._Xt,
            self.norms,
            self._tss,
            first,
            rands,
            SLACK if slack is None else float(slack),
            chosen,
        ):
            return X[chosen]
        return self._plusplus_numpy(k, _Replay(first, rands))

    def _plusplus_numpy(self, k: int, rs) -> np.ndarray:
        """``sklearn.cluster._kmeans._kmeans_plusplus(self.Xc, k, ...)``'s centres: its
        steps on dense float64 data with unit weights, the same numpy calls in the same
        order (so the same draws and the same floats; tests compare), without its
        per-call array-API dispatch, which costs more than the arithmetic here. The
        reference of :meth:`_plusplus` and its fallback."""
        X, norms, w = self.Xc, self.norms, self.weight
        trials = 2 + int(np.log(k))
        centres = np.empty((k, X.shape[1]), dtype=X.dtype)
        centres[0] = X[rs.choice(len(X), p=w / w.sum())]

        def sq_dist(Y):  # metrics.pairwise._euclidean_distances(Y, X, ..., squared=True)
            dist = -2 * (Y @ X.T)
            dist += np.einsum("ij,ij->i", Y, Y)[:, None]
            dist += norms.reshape(1, -1)
            np.maximum(dist, np.asarray(0, dtype=dist.dtype), out=dist)
            return dist

        closest = sq_dist(centres[0, np.newaxis])
        pot = closest @ w
        for c in range(1, k):
            cand = np.searchsorted(np.cumsum(w * closest), rs.uniform(size=trials) * pot)
            np.clip(cand, None, closest.size - 1, out=cand)
            dist = sq_dist(X[cand])
            np.minimum(closest, dist, out=dist)
            pots = dist @ w.reshape(-1, 1)
            best = np.argmin(pots)
            pot = pots[best]
            closest = dist[best]
            centres[c] = X[cand[best]]
        return centres

    def centroids(self, k: int, seed: int, n_init: int) -> np.ndarray:
        """Ordered centroids, equal to ``kmeans_fit_ordered(X, k, seed, n_init)``."""
        from ._sklearn import private

        _is_same_clustering = private("_is_same_clustering")

        rs = np.random.RandomState(seed)  # = sklearn.utils.check_random_state(seed)
        best_inertia = best_labels = best_centers = None
        for _ in range(n_init):
            labels, inertia, centers = self._lloyd(self._plusplus(k, rs), n_init > 1)
            if best_inertia is None or (
                inertia < best_inertia and not _is_same_clustering(labels, best_labels, k)
            ):
                best_labels, best_centers, best_inertia = labels, centers, inertia
        assert best_centers is not None  # n_init >= 1 runs
        return self._finish(best_centers)

    def _finish(self, centers: np.ndarray) -> np.ndarray:
        return _order_centroids(np.asarray(centers + self.mean, dtype=float))

    def centroids_many(self, ks, seed: int, n_init: int) -> dict[int, np.ndarray]:
        """``{k: self.centroids(k, seed, n_init)}`` for every k of ``ks``, the same arrays.

        With one restart, k-means++ for k clusters picks its centres one after another
        from a fresh ``RandomState(seed)``, drawing ``2 + int(log k)`` candidates per step;
        so for every k with the same candidate count its initial centres are the first k of
        the run for the largest such k. One k-means++ run per candidate count (3 for
        k = 2..12, not 11) then serves every k; Lloyd still runs per k.
        """
        ks = sorted(set(int(k) for k in ks))
        if n_init != 1:
            return {k: self.centroids(k, seed, n_init) for k in ks}
        groups: dict[int, list[int]] = {}
        for k in ks:
            groups.setdefault(2 + int(np.log(k)), []).append(k)
        out = {}
        rs = np.random.RandomState(seed)
        for g, members in enumerate(groups.values()):
            if g:  # = a fresh RandomState(seed) (~2 µs, not ~130: no entropy for a seed
                rs.seed(seed)  # sequence it would discard)
            init = self._plusplus(max(members), rs)
            for k in members:
                # a copy: Lloyd updates its initial centres in place
                out[k] = self._finish(self._lloyd(init[:k].copy(), False)[2])
        return out


def nearest_centre(X: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """Index of the nearest centroid (Euclidean; ties -> lowest index), shape (n,) int64."""
    if len(X) == 0:
        return np.zeros(0, dtype=np.int64)
    d2 = ((X[:, None, :] - centroids[None, :, :]) ** 2).sum(axis=2)
    return np.argmin(d2, axis=1).astype(np.int64)


def nearest_checked(
    X: np.ndarray,
    centroids: np.ndarray,
    x_norms: np.ndarray | None = None,
    Xt: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`nearest_centre`, the same codes, faster for many centroid sets.

    Squared distances by the expansion |x|^2 - 2 x.c + |c|^2, compiled
    (:func:`causalnav.model._lloyd.nearest`), instead of an (n, Λ, K + 1) array. Both this
    and :func:`nearest_centre`'s direct sum are within ~(K + 5) * 2^-53 * (|x| + max |c|)^2
    of the exact distance, so where the best centroid beats the second by more than
    1e-10 * (|x| + max |c|)^2 both name the same one; the rows where it does not
    (near-ties) are recomputed with :func:`nearest_centre` itself.

    Parameters
    ----------
    X : ndarray of shape (n, K + 1)
    centroids : ndarray of shape (Λ, K + 1), Λ >= 2
    x_norms : ndarray of shape (n,), optional
        ``(X ** 2).sum(axis=1)``, when the caller has it.
    Xt : ndarray of shape (K + 1, n), optional
        ``X.T`` in C order, when the caller has it (it is the same for every Λ).
    """
    from ._lloyd import nearest

    if len(X) == 0:
        return np.zeros(0, dtype=np.int64)
    X = np.asarray(X, dtype=np.float64)
    xx = (X**2).sum(axis=1) if x_norms is None else x_norms
    Xt = np.ascontiguousarray(X.T) if Xt is None else Xt
    labels, unsure = nearest(Xt, np.sqrt(xx), centroids, 1e-10)
    labels = labels.astype(np.int64)
    if len(unsure):
        labels[unsure] = nearest_centre(X[unsure], centroids)
    return labels


def _spread(X: np.ndarray, labels: np.ndarray, centroids: np.ndarray) -> ClusterSpread:
    k = len(centroids)
    counts = np.bincount(labels, minlength=k).astype(np.int64)
    std = np.zeros_like(centroids)
    p10 = centroids.copy()
    p90 = centroids.copy()
    for j in np.flatnonzero(counts):
        m = X[labels == j]
        std[j] = m.std(axis=0)
        p10[j], p90[j] = np.percentile(m, [10, 90], axis=0)
    return ClusterSpread(counts, std, p10, p90)
