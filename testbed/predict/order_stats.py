"""The order statistics of a prediction's particle sets, compiled (numba): one pass per set and
sample time instead of one numpy operation per deviation over all of them.

`prediction.set_statistics` needs, for each of V sets of M particles at each of T sample times,
the `quantile` order statistic of the squared 3-D distance to the set's mean (and its maximum)
and of the |along|, |cross| and |vertical| deviations, and that of |along| at the pair's share
(`prediction.pair_share_quantile`). `prediction.direction_quantiles` and the lines of
`set_statistics` before it are the readable numpy reference; `deviation_order_statistics`
computes the same float32 deviations with the same operations in the same order, and an order
statistic is a value of the set, whatever the selection algorithm, so the two agree bit for bit
(tests/test_order_stats.py). The (T, V) sets are independent and are shared between threads.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from testbed.predict import threads  # noqa: F401  (the threading layer, before any parallel loop)

F32 = np.float32
D2, D2_MAX, ALONG, CROSS, VERT, ALONG_PAIR = range(6)
"""Rows of `deviation_order_statistics`' result."""
N_ROWS = 6


@nb.njit(nogil=True, cache=True, error_model="numpy")
def select(buf, k):
    """The k-th smallest value (0-based) of buf (float32, no NaN), which is reordered in place
    (quickselect, median-of-three pivot)."""
    lo, hi = 0, buf.size - 1
    while hi > lo:
        mid = (lo + hi) // 2
        a, b, c = buf[lo], buf[mid], buf[hi]
        pivot = max(min(a, b), min(max(a, b), c))
        i, j = lo, hi
        while i <= j:
            while buf[i] < pivot:
                i += 1
            while buf[j] > pivot:
                j -= 1
            if i <= j:
                buf[i], buf[j] = buf[j], buf[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return buf[k]
    return buf[k]


SAMPLE = 64
"""Values of the set (evenly spaced) whose ranks `order_statistic` brackets the k-th with."""
BRACKET_SIGMAS = 2.5
"""Half-width of the bracket in standard deviations of the k-th value's rank in the sample
(sqrt(SAMPLE p (1 - p)), p = k / m), plus two ranks; an end past the sample's extremes is open.
On 20 000 sets of 1000 |normal| values the bracket missed the k-th in 0.05 % of the sets at
k = 949 and 0.26 % at k = 754 (with a fixed 4 ranks and closed ends: 4.3 % and 22.7 %); a miss
costs a quickselect of the whole set."""


@nb.njit(nogil=True, cache=True, error_model="numpy")
def order_statistic(buf, k, cand):
    """The k-th smallest value (0-based) of buf (float32, no NaN; reordered in place).

    Quickselect mispredicts a branch at about every other comparison, which costs more than
    the comparisons. Here two ranks of a sample of the set bracket the k-th value; one pass without
    branches counts the values below the bracket and gathers those inside it into cand (a
    float32 scratch array as long as buf), and the k-th is selected among those few. When the
    bracket misses it (or the set is small) quickselect runs on the whole set.
    """
    m = buf.size
    if m < 4 * SAMPLE:
        return select(buf, k)
    step = m // SAMPLE
    for j in range(SAMPLE):
        cand[j] = buf[j * step]
    r = (k * SAMPLE) // m
    p = k / m
    half = int(BRACKET_SIGMAS * math.sqrt(SAMPLE * p * (1.0 - p))) + 2
    sample = cand[:SAMPLE]
    # a bracket end past the sample's extremes is open: the k-th may lie beyond them
    lo = select(sample, r - half) if r - half > 0 else F32(-np.inf)
    hi = select(sample, r + half) if r + half < SAMPLE - 1 else F32(np.inf)
    below, c = 0, 0
    for j in range(m):
        x = buf[j]
        below += x < lo
        cand[c] = x
        c += (x >= lo) & (x <= hi)
    if below <= k < below + c:
        return select(cand[:c], k - below)
    return select(buf, k)


@nb.njit(parallel=True, nogil=True, cache=True, error_model="numpy")
def deviation_order_statistics(e, n, u, s, mean, s_mean, ue, un, kq, kp):
    """(6, T, V) float32 order statistics of V sets of M particles at T times.

    Args:
        e, n, u, s: (T, V, M) float32 east, north, up and along-path distance (m).
        mean: (T, V, 3) float32 mean position (m); s_mean: (T, V) float32 mean along-path
            distance (m); ue, un: (T, V) float32 unit direction of the leg at s_mean.
        kq, kp: the indices of the quantile's and of the pair share's order statistics.

    Rows (`D2` ...): the kq-th squared distance to the mean (m^2) and the largest, the kq-th
    |along| = |s - s_mean|, |cross| = |(e - mean e) un - (n - mean n) ue| and |vertical| =
    |u - mean up| (m), and the kp-th |along| (m).
    """
    T, V, M = e.shape
    out = np.empty((N_ROWS, T, V), dtype=F32)
    for tv in nb.prange(T * V):
        t, v = tv // V, tv % V
        me, mn, mu, ms = mean[t, v, 0], mean[t, v, 1], mean[t, v, 2], s_mean[t, v]
        ux, uy = ue[t, v], un[t, v]
        buf = np.empty(M, dtype=F32)
        cand = np.empty(M, dtype=F32)
        big = F32(-np.inf)
        for j in range(M):
            x, y, z = e[t, v, j] - me, n[t, v, j] - mn, u[t, v, j] - mu
            d2 = x * x + y * y + z * z
            buf[j] = d2
            big = max(big, d2)
        out[D2_MAX, t, v] = big
        out[D2, t, v] = order_statistic(buf, kq, cand)
        for j in range(M):
            buf[j] = abs(s[t, v, j] - ms)
        out[ALONG_PAIR, t, v] = order_statistic(buf, kp, cand)
        out[ALONG, t, v] = order_statistic(buf, kq, cand)
        for j in range(M):
            buf[j] = abs((e[t, v, j] - me) * uy - (n[t, v, j] - mn) * ux)
        out[CROSS, t, v] = order_statistic(buf, kq, cand)
        for j in range(M):
            buf[j] = abs(u[t, v, j] - mu)
        out[VERT, t, v] = order_statistic(buf, kq, cand)
    return out
