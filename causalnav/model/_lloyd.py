"""Lloyd's k-means iterations, compiled, with scikit-learn's result bit for bit.

:func:`lloyd` returns what ``sklearn.cluster._kmeans._kmeans_single_lloyd(X, ones, init,
max_iter, tol=tol, n_threads=1)`` returns -- the same labels, the same centres to the last
bit, the same inertia -- about 2-2.5x faster on the Λ search's few thousand 9-d points,
where scikit-learn's loop pays ~100 µs of Python and BLAS set-up per iteration. Numba compiles the
loops on first use (cached in ``__pycache__``). Why the result is scikit-learn's:

* **The M-step is the same arithmetic.** Each centre is the sum of its points in sample
  order, times ``1.0 / count`` (scikit-learn multiplies by the reciprocal, it does not
  divide); the same IEEE operations in the same order give the same floats. An empty
  cluster (scikit-learn relocates it by a farthest-point rule) hands the iteration to
  scikit-learn's own ``lloyd_iter_chunked_dense``.
* **The E-step is certified.** scikit-learn takes the argmin of ``|c|^2 - 2 x.c`` computed
  by BLAS; we compute the same expression in another order. Both are within
  ``~(d + 2) * 2^-53 * (|x| + max |c|)^2`` of the exact value, so when the nearest centre
  beats the second by more than ``1e-10 * (|x| + max |c|)^2`` both name the same centre.
  When any point is closer to a tie than that, the iteration is done by
  ``lloyd_iter_chunked_dense`` itself.
* **The stopping rule is certified.** scikit-learn stops when the labels repeat, or when
  ``(center_shift ** 2).sum() <= tol``; our sum of the same squares differs from numpy's by a
  few ulps at most, so within a relative ``1e-12`` of ``tol`` numpy decides.

* **Hamerly's bounds skip work, not decisions.** An upper bound on the distance to the own
  centre and a lower bound on the distance to every other, loosened by how far the centres
  move, keep a label without any distance computed only when they differ by more than
  ``1e-5 (|x| + max |c|)`` -- then the squared distances differ by more than the tie
  margin above, so the label is the one scikit-learn computes.

``tests/test_search_shortcuts.py`` compares :func:`lloyd` with ``_kmeans_single_lloyd`` on
the default bundle's series (every cluster count of the grids, two seeds), with each
hand-over forced on its own (the ``margins`` argument), on points exactly between two
centres, and on a centre no point is near (an empty cluster).
"""

from __future__ import annotations

import numpy as np

from .._jit import compiled

# status codes of _run
_STRICT, _TOL, _MAX_ITER, _NEED_ITER, _NEED_TOL = range(5)
#: points this close to a tie (relative to (|x| + max |c|)^2) are left to scikit-learn
_TIE_MARGIN = 1e-10
#: a shift total this close to tol (relative) is left to numpy
_TOL_MARGIN = 1e-12
#: Hamerly's bounds keep a label only when they differ by more than this times
#: (|x| + max |c|); then the squared distances differ by more than _TIE_MARGIN times its
#: square, and the bounds' own rounding (~1e-8 of it) is far inside
_BOUND_MARGIN = 1e-5
#: (tie, bound, tol) margins: arguments of the kernels, so that tests can force every
#: fallback (numba would freeze module globals at compile time)
_MARGINS = (_TIE_MARGIN, _BOUND_MARGIN, _TOL_MARGIN)
_BLOCK = 256


@compiled(nogil=True)
def norms(C):
    k, d = C.shape
    cc = np.empty(k)
    for j in range(k):
        s = 0.0
        for f in range(d):
            s += C[j, f] * C[j, f]
        cc[j] = s
    return cc


@compiled(nogil=True)
def settle(i, lab, best, second, S, labels, upper, lower, tie):
    """Store point ``i``'s label and bounds; 1 if its two nearest squared distances (from
    the expansion) are within ``tie * S**2`` of each other (see the module docstring)."""
    best = max(best, 0.0)
    second = max(second, 0.0)
    labels[i] = lab
    upper[i] = np.sqrt(best)
    lower[i] = np.sqrt(second)
    return 0 if second - best > tie * S * S else 1


@compiled(nogil=True)
def nearest_two(dist, m, b1, b2, lb):
    """Per column i < m of ``dist`` (k, >= m): the smallest value, the second smallest
    and the row of the smallest (ties: the lower row, as scikit-learn's argmin), into
    ``b1``, ``b2``, ``lb``. Branch-free along the columns, so the loops vectorise."""
    for i in range(m):
        b1[i] = dist[0, i]
        b2[i] = np.inf
        lb[i] = 0
    for j in range(1, dist.shape[0]):
        row = dist[j]
        for i in range(m):
            v = row[i]
            lt = v < b1[i]
            b2[i] = b1[i] if lt else min(b2[i], v)
            lb[i] = j if lt else lb[i]
            b1[i] = v if lt else b1[i]


@compiled(nogil=True)
def estep_all(Xt, xnorm, C, labels, upper, lower, unsure_rows, dist, margins):
    """Every point's nearest centre, along samples in blocks (the loops vectorise);
    sets the Hamerly bounds. Returns how many points were too close to a tie; their
    indices are ``unsure_rows[:count]``."""
    d, n = Xt.shape
    k = C.shape[0]
    cc = norms(C)
    maxc = np.sqrt(cc.max())
    unsure = 0
    B = dist.shape[1]
    b1, b2, lb = np.empty(B), np.empty(B), np.empty(B, dtype=np.int32)
    for start in range(0, n, B):
        m = min(B, n - start)
        xn = xnorm[start : start + m]
        for j in range(k):
            row = dist[j, :m]
            x0 = Xt[0, start : start + m]
            c = C[j, 0]
            for i in range(m):
                row[i] = x0[i] * c
            for f in range(1, d):
                xf = Xt[f, start : start + m]
                c = C[j, f]
                for i in range(m):
                    row[i] += xf[i] * c
            cj = cc[j]
            for i in range(m):
                row[i] = (xn[i] * xn[i] - 2.0 * row[i]) + cj
        nearest_two(dist, m, b1, b2, lb)
        for i in range(m):
            unsure_rows[unsure] = start + i
            unsure += settle(
                start + i, lb[i], b1[i], b2[i], xn[i] + maxc, labels, upper, lower, margins[0]
            )
    return unsure


@compiled(nogil=True)
def geometry(C, half):
    """|c|^2 of every centre, max |c|, and into ``half`` half the distance from each centre
    to its nearest other centre (Hamerly's second test)."""
    k, d = C.shape
    cc = norms(C)
    half[:] = np.inf
    for j in range(k):
        for m in range(j + 1, k):
            s = 0.0
            for f in range(d):
                t = C[j, f] - C[m, f]
                s += t * t
            h = 0.5 * np.sqrt(s)
            half[j] = min(half[j], h)
            half[m] = min(half[m], h)
    return cc, np.sqrt(cc.max())


@compiled(nogil=True)
def estep_listed(
    X, xnorm, C, labels, upper, lower, todo, cnt, bound, G, dist, margins, moved_pts, moved_from
):
    """:func:`estep_all`'s labels for the points ``todo[:cnt]`` whose Hamerly bounds
    (``upper[i]`` above the distance to the own centre, ``lower[i]`` below the distance
    to every other, ``bound[i]`` = max(lower, half the own centre's distance to the
    nearest other) less the margin) were too close to keep the label (:func:`run` lists
    them); every
    other point keeps its label with no distance computed. First the exact distance to
    the own centre; the points still unsure get every distance, in blocks along samples
    as :func:`estep_all`. Returns (how many points were too close to a tie, how many
    changed label); the points that changed and their old labels are
    ``moved_pts[:changed]`` and ``moved_from[:changed]``."""
    d = X.shape[1]
    k = C.shape[0]
    cc = norms(C)
    maxc = np.sqrt(cc.max())
    changed = 0
    full = 0
    for q in range(cnt):
        i = todo[q]
        a = labels[i]
        s = 0.0
        for f in range(d):
            t = X[i, f] - C[a, f]
            s += t * t
        u = np.sqrt(s)
        upper[i] = u
        todo[full] = i
        full += not (u < bound[i])
    unsure = 0
    B = G.shape[1]
    b1, b2, lb = np.empty(B), np.empty(B), np.empty(B, dtype=np.int32)
    for start in range(0, full, B):
        m = min(B, full - start)
        for q in range(m):
            i = todo[start + q]
            for f in range(d):
                G[f, q] = X[i, f]
        for j in range(k):
            row = dist[j, :m]
            g = G[0, :m]
            c = C[j, 0]
            for q in range(m):
                row[q] = g[q] * c
            for f in range(1, d):
                g = G[f, :m]
                c = C[j, f]
                for q in range(m):
                    row[q] += g[q] * c
        for q in range(m):
            G[0, q] = xnorm[todo[start + q]]
        xn = G[0, :m]
        for j in range(k):
            row = dist[j, :m]
            cj = cc[j]
            for q in range(m):
                row[q] = (xn[q] * xn[q] - 2.0 * row[q]) + cj
        nearest_two(dist, m, b1, b2, lb)
        for q in range(m):
            i = todo[start + q]
            old = labels[i]
            unsure += settle(i, lb[q], b1[q], b2[q], xn[q] + maxc, labels, upper, lower, margins[0])
            moved_pts[changed] = i
            moved_from[changed] = old
            changed += old != labels[i]
    return unsure, changed


@compiled(nogil=True)
def undo(labels, moved_pts, moved_from, changed):
    """Back to the labels an iteration started with (before handing it to scikit-learn)."""
    for q in range(changed):
        labels[moved_pts[q]] = moved_from[q]


@compiled(nogil=True)
def run(
    X,
    Xt,
    xnorm,
    cur,
    labels,
    labels_old,
    weight,
    shift,
    upper,
    lower,
    todo,
    cnt,
    bound,
    G,
    dist,
    tol,
    it,
    max_iter,
    fresh,
    margins,
):
    """Lloyd iterations ``it .. max_iter - 1`` from centres ``cur`` (updated in place).

    Returns (status, it): _STRICT / _TOL (converged at iteration ``it``), _MAX_ITER, or
    _NEED_ITER (iteration ``it`` must be done by scikit-learn; nothing of it is kept)
    / _NEED_TOL (iteration ``it`` is done and the labels changed; numpy must decide
    whether the shift total is within tol). ``fresh``: no valid bounds yet. After any
    iteration done here, the bounds hold for ``cur`` and ``todo[:cnt[0]]`` lists the
    points whose label they cannot keep.
    """
    n, d = X.shape
    k = cur.shape[0]
    sums = np.empty((k, d))
    dirty = np.empty(k, dtype=np.bool_)
    half = np.empty(k)
    drop = np.empty(k)
    moved_pts = np.empty(n, dtype=np.int64)
    moved_from = np.empty(n, dtype=np.int32)
    while it < max_iter:
        if fresh:
            labels_old[:] = labels
            unsure = estep_all(Xt, xnorm, cur, labels, upper, lower, todo, dist, margins)
            if unsure > 0:
                labels[:] = labels_old
                return _NEED_ITER, it
            changed = 0
            for i in range(n):
                moved_pts[changed] = i
                moved_from[changed] = labels_old[i]
                changed += labels[i] != labels_old[i]
        else:
            unsure, changed = estep_listed(
                X,
                xnorm,
                cur,
                labels,
                upper,
                lower,
                todo,
                cnt[0],
                bound,
                G,
                dist,
                margins,
                moved_pts,
                moved_from,
            )
            if unsure > 0:
                undo(labels, moved_pts, moved_from, changed)
                return _NEED_ITER, it
        fresh = False
        # The M-step as scikit-learn's: each centre the sum of its points in sample
        # order, times 1 / count. A cluster with the same members as in the last
        # iteration would get the very same sum: it keeps its centre (shift 0).
        same = changed == 0
        dirty[:] = it == 0
        for q in range(changed):
            dirty[labels[moved_pts[q]]] = True
            if moved_from[q] >= 0:
                dirty[moved_from[q]] = True
        for j in range(k):
            if dirty[j]:
                weight[j] = 0.0
                sums[j] = 0.0
            else:
                sums[j] = cur[j]
        for i in range(n):
            lab = labels[i]
            if dirty[lab]:
                weight[lab] += 1.0
                for f in range(d):
                    sums[lab, f] += X[i, f]
        for j in range(k):
            if weight[j] == 0.0:
                undo(labels, moved_pts, moved_from, changed)
                return _NEED_ITER, it
        moved, moved2, most = 0.0, 0.0, -1
        for j in range(k):
            shift[j] = 0.0
            if not dirty[j]:
                continue
            alpha = 1.0 / weight[j]
            s = 0.0
            for f in range(d):
                sums[j, f] *= alpha
                t = sums[j, f] - cur[j, f]
                s += t * t
            shift[j] = np.sqrt(s)
        for j in range(k):
            if shift[j] > moved:
                moved2 = moved
                moved = shift[j]
                most = j
            elif shift[j] > moved2:
                moved2 = shift[j]
        cur[:] = sums
        # Hamerly: the own centre moved by shift[a], every other by at most the largest
        # shift among the others (drop[a]); bound[i] is the limit the distance to the own
        # centre must stay under for the label to be kept. Then list the points whose
        # upper bound is not under it (a second pass: the first one has no branch).
        _, maxc = geometry(cur, half)
        drop[:] = moved
        if most >= 0:
            drop[most] = moved2
        eta = margins[1]
        for i in range(n):
            a = labels[i]
            upper[i] += shift[a]
            lo = lower[i] - drop[a]
            lower[i] = lo
            bound[i] = max(lo, half[a]) - eta * (xnorm[i] + maxc)
        c = 0
        for i in range(n):
            todo[c] = i
            c += not (upper[i] < bound[i])
        cnt[0] = c
        if same:
            return _STRICT, it
        tot = 0.0
        for j in range(k):
            tot += shift[j] * shift[j]
        if abs(tot - tol) <= margins[2] * max(tot, tol):
            return _NEED_TOL, it
        if tot <= tol:
            return _TOL, it
        it += 1
    return _MAX_ITER, it


def lloyd(
    X: np.ndarray,
    Xt: np.ndarray,
    xnorm: np.ndarray,
    weight_one: np.ndarray,
    init: np.ndarray,
    tol: float,
    max_iter: int = 300,
    margins=None,
    want_inertia: bool = True,
):
    """``_kmeans_single_lloyd(X, weight_one, init, max_iter=max_iter, tol=tol,
    n_threads=1)``'s (labels, inertia, centres), bit for bit.

    Parameters
    ----------
    X : ndarray of shape (n, d), float64, C order
        The (centred) points, as ``KMeans.fit`` passes them.
    Xt : ndarray of shape (d, n)
        ``X.T``, C order (the first E-step runs along samples).
    xnorm : ndarray of shape (n,)
        ``|x|`` of every point.
    weight_one : ndarray of shape (n,)
        Unit sample weights (scikit-learn's fallbacks take them).
    init : ndarray of shape (k, d)
        Initial centres (not modified).
    margins : (tie, bound, tol), optional
        The certification margins (default :data:`_MARGINS`); tests pass huge ones to
        send every iteration and every stopping decision to scikit-learn and numpy.
    want_inertia : bool
        False: return None for the inertia (only restarts compare it).
    """
    from ._sklearn import private

    _inertia_dense = private("_inertia_dense")
    lloyd_iter_chunked_dense = private("lloyd_iter_chunked_dense")

    margins = np.array(_MARGINS if margins is None else margins, dtype=np.float64)
    n = len(X)
    k = len(init)
    cur = np.array(init, dtype=np.float64, order="C", copy=True)
    other = np.zeros_like(cur)
    labels = np.full(n, -1, dtype=np.int32)
    labels_old = labels.copy()
    weight = np.zeros(k, dtype=np.float64)
    shift = np.zeros(k, dtype=np.float64)
    dist = np.empty((k, min(_BLOCK, n)), dtype=np.float64)
    upper = np.empty(n, dtype=np.float64)
    lower = np.empty(n, dtype=np.float64)
    bound = np.empty(n, dtype=np.float64)
    todo = np.empty(n, dtype=np.int64)
    cnt = np.zeros(1, dtype=np.int64)
    G = np.empty((X.shape[1], min(_BLOCK, n)), dtype=np.float64)
    it = 0
    strict = False
    fresh = True
    while True:
        status, it = run(
            X,
            Xt,
            xnorm,
            cur,
            labels,
            labels_old,
            weight,
            shift,
            upper,
            lower,
            todo,
            cnt,
            bound,
            G,
            dist,
            float(tol),
            it,
            int(max_iter),
            fresh,
            margins,
        )
        fresh = False
        if status == _NEED_ITER:
            # scikit-learn's own iteration from the labels it started with, then the rest
            # of its loop body; the bounds start again
            labels_old[:] = labels
            lloyd_iter_chunked_dense(X, weight_one, cur, other, weight, labels, shift, 1)
            cur, other = other, cur
            fresh = True
            if np.array_equal(labels, labels_old):
                strict = True
                break
            if (shift**2).sum() <= tol:
                break
        elif status == _NEED_TOL:
            if (shift**2).sum() <= tol:
                break
        else:
            strict = status == _STRICT
            break
        it += 1
        if it >= max_iter:
            break
    if not strict:
        # as scikit-learn: one more E-step so that the labels match the final centres
        # (the bounds hold unless scikit-learn did the last iteration)
        unsure = (
            estep_all(Xt, xnorm, cur, labels, upper, lower, todo, dist, margins)
            if fresh
            else estep_listed(
                X,
                xnorm,
                cur,
                labels,
                upper,
                lower,
                todo,
                cnt[0],
                bound,
                G,
                dist,
                margins,
                np.empty(n, dtype=np.int64),
                np.empty(n, dtype=np.int32),
            )[0]
        )
        if unsure > 0:
            lloyd_iter_chunked_dense(
                X, weight_one, cur, cur, weight, labels, shift, 1, update_centers=False
            )
    inertia = _inertia_dense(X, weight_one, cur, labels, 1) if want_inertia else None
    return labels, inertia, cur


def nearest(Xt: np.ndarray, xnorm: np.ndarray, C: np.ndarray, tie: float):
    """Nearest centre of every point by the expansion |x|^2 - 2 x.c + |c|^2, compiled.

    Returns (labels, unsure): ``unsure`` indexes the points whose two nearest squared
    distances are within ``tie * (|x| + max |c|)^2``; their labels are not to be trusted
    (``kmeans.nearest_checked`` recomputes them exactly).
    """
    n = Xt.shape[1]
    labels = np.empty(n, dtype=np.int32)
    scratch = np.empty(n, dtype=np.float64)
    rows = np.empty(n, dtype=np.int64)
    dist = np.empty((len(C), min(_BLOCK, max(n, 1))), dtype=np.float64)
    count = estep_all(
        Xt,
        xnorm,
        np.ascontiguousarray(C, dtype=np.float64),
        labels,
        scratch,
        scratch,
        rows,
        dist,
        np.array([tie, 0.0, 0.0]),
    )
    return labels, rows[:count]
