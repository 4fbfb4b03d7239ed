"""The Λ search's counting, CPDs, posterior and F1 for one training set, compiled (numba).

``protocol._pair_scores`` computes the interval codes of the training set "all but a pair"
under every Λ and hands them to :func:`pair_f1`. The table it returns is the numpy
formulation's bit for bit (``tests/oracles.py::pair_f1_numpy``, what ``_pair_scores`` ran
before; the tests compare the two with ``np.array_equal``): every float comes from the same
IEEE operations on the same operands in the same order --

* P(c | u), P(n | u), u = (I, T, R, P): the integer counts as float64, MLE 1.0 / 1.0 where
  both are 0, BDeu + alpha with alpha = ess / (2 q) (q parent configurations; the integer
  converted to float, as Python's true division does), then ``c0 / total``, ``c1 / total``
  with total = c0 + c1;
* P(h | c, n, P) as ``cbn.estimate_cpd`` (:func:`human_cpd`): MLE counts over their exact
  integer sum over h (a column never seen: 1 / kH); BDeu (count + ess / size) over the sum of
  those accumulated h = 0, 1, ... (numpy's order for a sum over axis 0);
* the posterior: o_cn = P(c) P(n), w_cn = o_cn P(h | c, n, p),
  half = 0.5 * (((w00 + w01) + w10) + w11), label 1 when (w10 + w11) >= half (competence)
  or (w01 + w11) >= half (intention); where half <= 0 (evidence impossible under MLE) the
  same tests on the o_cn with their own half (P(y | parents));
* F1 = 2 tp / (2 tp + fp + fn) from integer counts, NaN where the denominator is 0.

No fastmath (no reassociation, no contraction into FMA); ``error_model="numpy"`` only drops
the ZeroDivisionError checks (the divisors are > 0; a 0 would give NaN, as in numpy), which
lets the loops vectorise without changing a result.

The counts. Per training set the scalars' quantile bins under all their Λ are cut into
elementary intervals (:func:`_elementary`), so each (Λ_I, Λ_T) bin pair is a rectangle of
them. For each (Λ_P, Λ_R), each (r, p) cell that holds a validation sample gets a table of
the training counts per (elementary I, elementary T, c, n) and its 2-d prefix sum
(:func:`_tables`); then for every (Λ_I, Λ_T) a validation sample's N(u, c, n) is 4 corner
reads (:func:`_corners`). Nothing is ever looked up but the validation samples' own parent
configurations, and no joint table per configuration is built.

numba is imported by this module only, and protocol imports this module only when a search
runs.
"""

from __future__ import annotations

import numpy as np

from .._jit import compiled

__all__ = ["human_cpd", "pair_f1"]


@compiled(error_model="numpy")
def human_cpd(h_tr, c_tr, n_tr, p_tr, kH, kP, mle, ess):
    """``estimate_cpd`` of human_pos_change | (competence, intention, robot_pos_change):
    shape (kH, 2, 2, kP), the same floats."""
    counts = np.zeros((kH, 2, 2, kP), dtype=np.int64)
    for s in range(h_tr.shape[0]):
        counts[h_tr[s], c_tr[s], n_tr[s], p_tr[s]] += 1
    th = np.empty((kH, 2, 2, kP), dtype=np.float64)
    alpha = ess / np.float64(kH * 4 * kP)
    for c in range(2):
        for n in range(2):
            for p in range(kP):
                if mle:
                    total = 0
                    for h in range(kH):
                        total += counts[h, c, n, p]
                    if total == 0:
                        for h in range(kH):
                            th[h, c, n, p] = 1.0 / np.float64(kH)
                    else:
                        for h in range(kH):
                            th[h, c, n, p] = np.float64(counts[h, c, n, p]) / np.float64(total)
                else:
                    tot = np.float64(counts[0, c, n, p]) + alpha
                    for h in range(1, kH):
                        tot += np.float64(counts[h, c, n, p]) + alpha
                    for h in range(kH):
                        th[h, c, n, p] = (np.float64(counts[h, c, n, p]) + alpha) / tot
    return th


@compiled(error_model="numpy", inline="always")
def _normalised_product(o, s, c0, c1, i0, i1):
    """o[(c, n), s] = P(c) P(n) from the (pseudo) counts of competence (c0, c1) and
    intention (i0, i1): each normalised by its total, then the four products."""
    c_total = c0 + c1
    i_total = i0 + i1
    C0 = c0 / c_total
    C1 = c1 / c_total
    N0 = i0 / i_total
    N1 = i1 / i_total
    o[0, s] = C0 * N0
    o[1, s] = C0 * N1
    o[2, s] = C1 * N0
    o[3, s] = C1 * N1


@compiled(error_model="numpy")
def _parent_cpds(cnt, mle, alpha, o):
    """o[(c, n), s] = P(c | u_s) P(n | u_s) from the counts cnt[(c, n), s] = N(u_s, c, n)
    (integers held as float64, so their sums are exact): competence sums out n, intention
    sums out c; MLE (unseen: 1 / 1) or BDeu (+ alpha). One loop per estimator, the MLE
    rule a select: both vectorise."""
    n = cnt.shape[1]
    if mle:
        for s in range(n):
            c0 = cnt[0, s] + cnt[1, s]
            c1 = cnt[2, s] + cnt[3, s]
            i0 = cnt[0, s] + cnt[2, s]
            i1 = cnt[1, s] + cnt[3, s]
            c_unseen = (c0 + c1) == 0.0
            i_unseen = (i0 + i1) == 0.0
            _normalised_product(
                o,
                s,
                1.0 if c_unseen else c0,
                1.0 if c_unseen else c1,
                1.0 if i_unseen else i0,
                1.0 if i_unseen else i1,
            )
    else:
        for s in range(n):
            _normalised_product(
                o,
                s,
                (cnt[0, s] + cnt[1, s]) + alpha,
                (cnt[2, s] + cnt[3, s]) + alpha,
                (cnt[0, s] + cnt[2, s]) + alpha,
                (cnt[1, s] + cnt[3, s]) + alpha,
            )


@compiled(error_model="numpy")
def _f1(out, ti, m, col, tp, fp, n_pos):
    """out[ti, m, col] = F1 = 2 tp / (2 tp + fp + fn), left NaN where that is 0 / 0."""
    den = 2 * tp + fp + (n_pos - tp)
    if den > 0:
        out[ti, m, col] = 2.0 * np.float64(tp) / np.float64(den)


@compiled(error_model="numpy")
def _posterior_f1(o, g, mask, n_pos, out, col):
    """Labels of every validation sample from P(c) P(n) (``o``, (4, n_val)) and
    P(h | c, n, p) (``g``, (4, n_val)), and their F1 into ``out[:, :, col]``. Branch-free
    (the impossible-evidence fallback is a select), so the loop vectorises."""
    tp0a = tp0b = fp0a = fp0b = tp1a = tp1b = fp1a = fp1b = 0
    for s in range(o.shape[1]):
        o00 = o[0, s]
        o01 = o[1, s]
        o10 = o[2, s]
        o11 = o[3, s]
        w00 = o00 * g[0, s]
        w01 = o01 * g[1, s]
        w10 = o10 * g[2, s]
        w11 = o11 * g[3, s]
        half = 0.5 * (((w00 + w01) + w10) + w11)
        half_own = 0.5 * (((o00 + o01) + o10) + o11)
        # evidence impossible under MLE (half <= 0): P(y | parents)
        own = half <= 0.0
        pc = np.int64(((o10 + o11) >= half_own) if own else ((w10 + w11) >= half))
        pn = np.int64(((o01 + o11) >= half_own) if own else ((w01 + w11) >= half))
        tp0a += pc & mask[0, s]
        fp0a += pc & mask[1, s]
        tp0b += pc & mask[2, s]
        fp0b += pc & mask[3, s]
        tp1a += pn & mask[4, s]
        fp1a += pn & mask[5, s]
        tp1b += pn & mask[6, s]
        fp1b += pn & mask[7, s]
    _f1(out, 0, 0, col, tp0a, fp0a, n_pos[0, 0])
    _f1(out, 0, 1, col, tp0b, fp0b, n_pos[0, 1])
    _f1(out, 1, 0, col, tp1a, fp1a, n_pos[1, 0])
    _f1(out, 1, 1, col, tp1b, fp1b, n_pos[1, 1])


@compiled(error_model="numpy")
def _elementary(tr, val):
    """Elementary intervals of a scalar's quantile bins under all its Λ at once.

    ``tr`` / ``val`` (n_Λ, n): the bin codes under each Λ. Every bin index is a
    non-decreasing function of the value, so the sum of a sample's codes over all Λ is one
    too, and different code tuples have different sums: the sum's rank among the values
    seen is the sample's elementary interval, and every bin of every Λ is a contiguous
    range [lo, hi] of elementary intervals (a training sample between two samples of bin b
    has code b). Returns (the elementary interval of each training sample, the number of
    elementary intervals, lo and hi + 1 of each validation sample's bin under each Λ)."""
    n_l, n_tr = tr.shape
    n_val = val.shape[1]
    s_tr = np.zeros(n_tr, dtype=np.int64)
    s_val = np.zeros(n_val, dtype=np.int64)
    top = 0
    for j in range(n_l):
        mx = 0
        for s in range(n_tr):
            s_tr[s] += tr[j, s]
            mx = max(mx, tr[j, s])
        for s in range(n_val):
            s_val[s] += val[j, s]
            mx = max(mx, val[j, s])
        top += mx
    rank = np.full(top + 1, -1, dtype=np.int64)
    for s in range(n_tr):
        rank[s_tr[s]] = 0
    for s in range(n_val):
        rank[s_val[s]] = 0
    m = 0
    for v in range(top + 1):
        if rank[v] == 0:
            rank[v] = m
            m += 1
    e_tr = np.empty(n_tr, dtype=np.int64)
    for s in range(n_tr):
        e_tr[s] = rank[s_tr[s]]
    lo = np.empty((n_l, n_val), dtype=np.int64)
    hi = np.empty((n_l, n_val), dtype=np.int64)
    for j in range(n_l):
        mx = 0
        for s in range(n_tr):
            mx = max(mx, tr[j, s])
        for s in range(n_val):
            mx = max(mx, val[j, s])
        b_lo = np.full(mx + 1, m, dtype=np.int64)
        b_hi = np.full(mx + 1, -1, dtype=np.int64)
        for s in range(n_tr):
            b = tr[j, s]
            b_lo[b] = min(b_lo[b], e_tr[s])
            b_hi[b] = max(b_hi[b], e_tr[s])
        for s in range(n_val):
            b = val[j, s]
            b_lo[b] = min(b_lo[b], rank[s_val[s]])
            b_hi[b] = max(b_hi[b], rank[s_val[s]])
        for s in range(n_val):
            lo[j, s] = b_lo[val[j, s]]
            hi[j, s] = b_hi[val[j, s]] + 1
    return e_tr, m, lo, hi


@compiled(error_model="numpy")
def _tables(
    r_tr, p_tr, r_val, p_val, kP, off_tr, slot, rp_val, base_val, hist, prefix, s_slot, sx, mI, mT
):
    """The prefix tables of one (Λ_R, Λ_P): a slot per (r, p) cell of a validation sample
    (``base_val``: its table's offset), the training counts scattered into ``hist``, and
    ``prefix`` its 2-d cumulative sum (row by row; ``hist`` reset to 0 on the way).
    ``slot`` (all -1) and ``hist`` (all 0) are left as found."""
    n_slots = 0
    for s in range(r_val.shape[0]):
        k = r_val[s] * kP + p_val[s]
        rp_val[s] = k
        if slot[k] < 0:
            slot[k] = n_slots
            n_slots += 1
        base_val[s] = slot[k] * s_slot
    for s in range(r_tr.shape[0]):
        sl = slot[r_tr[s] * kP + p_tr[s]]
        if sl >= 0:
            hist[sl * s_slot + off_tr[s]] += 1
    for s in range(r_val.shape[0]):
        slot[rp_val[s]] = -1
    for sl in range(n_slots):
        for x in range(1, mI + 1):
            row = sl * s_slot + x * sx
            a0 = a1 = a2 = a3 = np.int32(0)
            for y in range(1, mT + 1):
                c = row + y * 4
                a0 += hist[c]
                a1 += hist[c + 1]
                a2 += hist[c + 2]
                a3 += hist[c + 3]
                hist[c] = 0
                hist[c + 1] = 0
                hist[c + 2] = 0
                hist[c + 3] = 0
                prefix[c] = a0 + prefix[c - sx]
                prefix[c + 1] = a1 + prefix[c + 1 - sx]
                prefix[c + 2] = a2 + prefix[c + 2 - sx]
                prefix[c + 3] = a3 + prefix[c + 3 - sx]


@compiled(error_model="numpy")
def _corners(prefix, base_val, x0, x1, y0, y1, cnt):
    """cnt[(c, n), s] = training count of validation sample s's parent configuration: the
    rectangle [x0, x1) x [y0, y1) of its table, by 4 corner reads (exact integers)."""
    for s in range(base_val.shape[0]):
        b = base_val[s]
        c00 = b + x0[s] + y0[s]
        c01 = b + x0[s] + y1[s]
        c10 = b + x1[s] + y0[s]
        c11 = b + x1[s] + y1[s]
        for q in range(4):
            cnt[q, s] = np.float64(
                prefix[c11 + q] - prefix[c01 + q] - prefix[c10 + q] + prefix[c00 + q]
            )


@compiled(error_model="numpy")
def pair_f1(
    i_tr,
    i_val,
    i_bins,
    t_tr,
    t_val,
    t_bins,
    r_tr,
    r_val,
    r_k,
    p_tr,
    p_val,
    p_k,
    h_tr,
    h_val,
    h_k,
    c_tr,
    n_tr,
    y_val,
    member,
    mle,
    ess,
):
    """Validation F1 of every configuration of one training set.

    ``x_tr`` / ``x_val`` (n_Λ, n_train) / (n_Λ, n_val) int64: the codes of a variable under
    each of its Λ (I, T: initial and total rotation; R, P, H: rotation, position and human
    change); ``i_bins``, ``t_bins``: the number of quantile bins under each Λ, ``r_k``,
    ``p_k``, ``h_k``: the cluster counts. ``c_tr``, ``n_tr``: training competence and
    intention; ``y_val`` (n_val, 2) the validation ones; ``member`` (n_val,): 0 or 1, the
    validation participant (pair order); ``mle``: MLE, else BDeu with ``ess``.

    Returns (2 targets, 2 participants, n_configurations) in
    ``itertools.product(I, T, R, P, H)`` order, NaN where F1 is undefined.
    """
    n_i, n_t, n_r, n_p, n_h = (
        i_tr.shape[0],
        t_tr.shape[0],
        r_tr.shape[0],
        p_tr.shape[0],
        h_tr.shape[0],
    )
    n_train = c_tr.shape[0]
    n_val = y_val.shape[0]
    out = np.full((2, 2, n_i * n_t * n_r * n_p * n_h), np.nan)

    # P(h | c, n, p) of each validation sample, per (Λ_P, Λ_H), states (c, n) = 00 01 10 11
    g = np.empty((n_p, n_h, 4, n_val))
    for jp in range(n_p):
        for jh in range(n_h):
            th = human_cpd(h_tr[jh], c_tr, n_tr, p_tr[jp], h_k[jh], p_k[jp], mle, ess)
            for s in range(n_val):
                for c in range(2):
                    for n in range(2):
                        g[jp, jh, 2 * c + n, s] = th[h_val[jh, s], c, n, p_val[jp, s]]

    # F1 from exact integer counts: positives per (target, participant), and the 0 / 1 masks
    # of high and low ratings of (competence, a), (competence, b), (intention, a), ...
    n_pos = np.zeros((2, 2), dtype=np.int64)
    mask = np.zeros((8, n_val), dtype=np.int64)
    for s in range(n_val):
        for ti in range(2):
            col = 4 * ti + 2 * member[s]
            if y_val[s, ti] == 1:
                n_pos[ti, member[s]] += 1
                mask[col, s] = 1
            elif y_val[s, ti] == 0:
                mask[col + 1, s] = 1

    # (Λ_I, Λ_T) bins are rectangles of elementary intervals, so the count of a parent
    # configuration is 4 corner reads of a 2-d prefix sum over (elementary I, elementary T),
    # one table per (r, p) cell that a validation sample has. Flat layout
    # [slot, x, y, (c, n)], x, y = 1 + elementary index (row and column 0 stay zero).
    eI_tr, mI, loI, hiI = _elementary(i_tr, i_val)
    eT_tr, mT, loT, hiT = _elementary(t_tr, t_val)
    sy = 4
    sx = (mT + 1) * sy
    s_slot = (mI + 1) * sx
    off_tr = np.empty(n_train, dtype=np.int64)
    for s in range(n_train):
        off_tr[s] = (eI_tr[s] + 1) * sx + (eT_tr[s] + 1) * sy + 2 * c_tr[s] + n_tr[s]
    x0 = np.empty((n_i, n_val), dtype=np.int64)  # corner offsets of validation bins
    x1 = np.empty((n_i, n_val), dtype=np.int64)
    y0 = np.empty((n_t, n_val), dtype=np.int64)
    y1 = np.empty((n_t, n_val), dtype=np.int64)
    for j in range(n_i):
        for s in range(n_val):
            x0[j, s] = loI[j, s] * sx
            x1[j, s] = hiI[j, s] * sx
    for j in range(n_t):
        for s in range(n_val):
            y0[j, s] = loT[j, s] * sy
            y1[j, s] = hiT[j, s] * sy
    max_rp = 0
    for jr in range(n_r):
        for jp in range(n_p):
            max_rp = max(max_rp, r_k[jr] * p_k[jp])
    slot = np.full(max_rp, -1, dtype=np.int64)
    n_tables = min(n_val, max_rp)  # at most one per validation sample and per (r, p)
    hist = np.zeros(n_tables * s_slot, dtype=np.int32)  # counts; all zero between uses
    prefix = np.zeros(n_tables * s_slot, dtype=np.int32)  # counts with x' <= x, y' <= y
    rp_val = np.empty(n_val, dtype=np.int64)
    base_val = np.empty(n_val, dtype=np.int64)
    cnt = np.empty((4, n_val))  # N(u, c, n) at each validation sample (exact)
    o = np.empty((4, n_val))  # P(c) P(n), (c, n) = 00 01 10 11

    for jp in range(n_p):
        kP = p_k[jp]
        for jr in range(n_r):
            kR = r_k[jr]
            _tables(
                r_tr[jr],
                p_tr[jp],
                r_val[jr],
                p_val[jp],
                kP,
                off_tr,
                slot,
                rp_val,
                base_val,
                hist,
                prefix,
                s_slot,
                sx,
                mI,
                mT,
            )
            for ji in range(n_i):
                nI = i_bins[ji]
                for jt in range(n_t):
                    nT = t_bins[jt]
                    alpha = ess / np.float64(2 * (nI * nT * kR * kP))
                    _corners(prefix, base_val, x0[ji], x1[ji], y0[jt], y1[jt], cnt)
                    _parent_cpds(cnt, mle, alpha, o)
                    col = (((ji * n_t + jt) * n_r + jr) * n_p + jp) * n_h
                    for jh in range(n_h):
                        _posterior_f1(o, g[jp, jh], mask, n_pos, out, col + jh)
    return out
