"""k-means++ seeding, compiled, choosing scikit-learn's centres (certified, else numpy).

:func:`seed_indices` runs the k - 1 greedy steps of
``sklearn.cluster._kmeans._kmeans_plusplus`` (dense float64, unit weights) on random numbers
drawn beforehand, and returns the indices of the chosen points -- or a flag that one of its
decisions was too close to call, and then ``KMeansData._plusplus`` redoes the run with the
numpy steps on the same draws. About 4x faster than those steps on the Λ search's 3,000
9-d points (k = 7..12). The centres are rows of X, so they are scikit-learn's to
the last bit once the indices are. Why they are:

* **Each step decides two things**: the candidates ``searchsorted(cumsum(closest),
  rand * pot)`` (side left, clipped to n - 1; ``closest`` the squared distance of every
  point to its nearest chosen centre, ``pot`` its sum) and the best candidate, the argmin
  of the potentials ``sum(min(closest, d_cand))`` (the first on ties). scikit-learn's floats
  come from BLAS (``Y @ X.T``, in an order we cannot know); ours from the expansion
  ``(|x|^2 - 2 x.c) + |c|^2`` in loops along samples, summed in blocks.
* **Both are within a bound of the exact values.** Each squared distance, by either
  formula, is within ``(d + 2) u (|x| + |c|)^2`` of the exact one (u = 2^-53: a d-term dot
  product, a d-term norm, two additions; clamping at 0 only moves it closer). For the
  nearest centre c, |c| <= |x| + sqrt(D), so the error of ``closest_i`` (a minimum over
  centres, which keeps a common bound) is within ``(d + 2) u (8 |x_i|^2 + 2 closest_i)``,
  up to terms of relative size ~1e-7, and the two computations of it differ by at most
  twice that. Summed over the points: ``(d + 2) u (16 sum |x|^2 + 4 pot)``. Any n-term sum
  of nonnegative terms, in any order, rounds by at most ``n u`` times the total, in numpy
  (cumsum, BLAS dot) as here; ``rand * pot`` rounds once more. So every cumsum entry, every
  threshold and every potential of ours is within ``E(p) = u ((d + 2) (16 sum |x|^2 + 4 p)
  + (2 n + 4) p)`` of scikit-learn's (p: the sum concerned).
* **A decision is kept only when it is certain by a wide margin**: ``slack`` (100 by
  default) times ``E``. A candidate index i is certain when the threshold is more than
  ``2 slack E(pot)`` above our cumsum at i - 1 and below ours at i (for the last point only
  the first); the best candidate when its potential is more than ``slack (E(p_best) +
  E(p_other))`` below every other candidate's that is a different point (two candidates at
  the same coordinates give the same centre whichever wins). On the Λ search's data the
  margins are ~2e-10 of the potential, so a threshold lands that close to one of the n
  cumsum entries with probability ~1e-6 per decision (none in 3,696 runs on training sets
  of the default bundle); exact ties between different points (symmetric data) fall back.

``tests/test_search_shortcuts.py`` compares the compiled path with the numpy steps (and
with ``_kmeans_plusplus``): the default bundle's series, k = 2..20, seeds, restarts from one
generator, forced fallbacks, duplicated points and n = k.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import compiled

#: a decision is kept when it is certain by this many times the worst-case bound
SLACK = 100.0
_U = 2.0**-53
_BLOCK = 64
_SPAN = 4 * _BLOCK


@compiled(nogil=True, error_model="numpy")
def _potentials(X, Xt, norms, cand, m, closest, rows, bsums, pots):
    """For the candidates ``cand[:m]``: into ``rows[t]`` min(closest, squared distance to
    point ``cand[t]``) of every point, into ``bsums[t]`` its sums by blocks of _BLOCK
    points, into ``pots[t]`` its total (the candidate's potential). Along samples in
    blocks of _SPAN points, every candidate at once (the loops vectorise)."""
    d, n = Xt.shape
    for t in range(m):
        pots[t] = 0.0
    for start in range(0, n, _SPAN):
        stop = min(n, start + _SPAN)
        x0 = Xt[0, start:stop]
        for t in range(m):
            row = rows[t, start:stop]
            c = X[cand[t], 0]
            for i in range(stop - start):
                row[i] = x0[i] * c
        f = 1
        while f + 4 <= d:  # four features a pass: a quarter of the passes over rows
            xa = Xt[f, start:stop]
            xb = Xt[f + 1, start:stop]
            xc = Xt[f + 2, start:stop]
            xd = Xt[f + 3, start:stop]
            for t in range(m):
                row = rows[t, start:stop]
                p = X[cand[t]]
                ca, cb, cc, cd = p[f], p[f + 1], p[f + 2], p[f + 3]
                for i in range(stop - start):
                    row[i] += (xa[i] * ca + xb[i] * cb) + (xc[i] * cc + xd[i] * cd)
            f += 4
        while f < d:
            xa = Xt[f, start:stop]
            for t in range(m):
                row = rows[t, start:stop]
                ca = X[cand[t], f]
                for i in range(stop - start):
                    row[i] += xa[i] * ca
            f += 1
        xx = norms[start:stop]
        near = closest[start:stop]
        for t in range(m):
            row = rows[t, start:stop]
            cc = norms[cand[t]]
            for i in range(stop - start):
                v = (xx[i] - 2.0 * row[i]) + cc
                v = max(v, 0.0)
                row[i] = min(near[i], v)
            for b in range(start // _BLOCK, (stop + _BLOCK - 1) // _BLOCK):
                lo = b * _BLOCK
                hi = min(stop, lo + _BLOCK)
                s0 = 0.0
                s1 = 0.0
                s2 = 0.0
                s3 = 0.0
                s4 = 0.0
                s5 = 0.0
                s6 = 0.0
                s7 = 0.0
                r = rows[t]
                i = lo
                while i + 8 <= hi:
                    s0 += r[i]
                    s1 += r[i + 1]
                    s2 += r[i + 2]
                    s3 += r[i + 3]
                    s4 += r[i + 4]
                    s5 += r[i + 5]
                    s6 += r[i + 6]
                    s7 += r[i + 7]
                    i += 8
                while i < hi:
                    s0 += r[i]
                    i += 1
                s = ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7))
                bsums[t, b] = s
                pots[t] += s


@compiled(nogil=True, error_model="numpy")
def _bound(p, tss, n, d, slack):
    """slack * E(p) (module docstring): our sums of n distance-like terms with total p
    against scikit-learn's."""
    return slack * _U * ((d + 2) * (16.0 * tss + 4.0 * p) + (2.0 * n + 4.0) * p)


@compiled(nogil=True, error_model="numpy")
def seed_indices(X, Xt, norms, tss, first, rands, slack, chosen):
    """The k-means++ steps from point ``first`` with the draws ``rands`` (k - 1, trials):
    the chosen indices into ``chosen`` (k,). Returns True when every decision was
    certain (module docstring), False when numpy must redo the run."""
    n, d = X.shape
    k = chosen.shape[0]
    trials = rands.shape[1]
    nb = (n + _BLOCK - 1) // _BLOCK
    closest = np.full(n, np.inf)
    rows = np.empty((trials, n))
    bsums = np.empty((trials, nb))
    prefix = np.empty(nb)
    pots = np.empty(trials)
    cand = np.empty(trials, dtype=np.int64)
    chosen[0] = first
    cand[0] = first
    _potentials(X, Xt, norms, cand, 1, closest, rows, bsums, pots)
    pot = pots[0]
    best = 0
    for c in range(1, k):
        closest[:] = rows[best]
        s = 0.0
        for b in range(nb):
            s += bsums[best, b]
            prefix[b] = s
        tol = 2.0 * _bound(pot, tss, n, d, slack)
        for t in range(trials):
            v = rands[c - 1, t] * pot
            b = 0
            while b < nb - 1 and prefix[b] < v:
                b += 1
            s = prefix[b - 1] if b > 0 else 0.0
            prev = s
            found = -1
            for j in range(b * _BLOCK, min(n, (b + 1) * _BLOCK)):
                prev = s
                s += closest[j]
                if s >= v or j == n - 1:
                    found = j
                    break
            if found < 0:
                return False
            if found > 0 and not (prev + tol < v):
                return False
            if found < n - 1 and not (v + tol < s):
                return False
            cand[t] = found
        _potentials(X, Xt, norms, cand, trials, closest, rows, bsums, pots)
        best = 0
        for t in range(1, trials):
            if pots[t] < pots[best]:
                best = t
        eb = _bound(pots[best], tss, n, d, slack)
        for t in range(trials):
            if t == best:
                continue
            same = True  # the same coordinates, bit for bit (0.0 and -0.0 differ)
            for f in range(d):
                a, b = X[cand[t], f], X[cand[best], f]
                if a != b or math.copysign(1.0, a) != math.copysign(1.0, b):
                    same = False
                    break
            if not same and not (pots[best] + eb + _bound(pots[t], tss, n, d, slack) < pots[t]):
                return False
        chosen[c] = cand[best]
        pot = pots[best]
    return True
