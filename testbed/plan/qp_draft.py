"""The draft's literal stay-time QP ("chord_tangent" stay model), kept for comparison.

Variables per vehicle: ground speeds and stay times; the chord and the tangent of t = d / v
bound each stay time, eq. 13 is |dv| <= a_max t (`build_chord_tangent`). plan/qp.py solves it
cold and verifies its answers like any other (docs/planner.md).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from testbed.plan.problem import Problem, SegmentModel
from testbed.plan.qp_rows import P_SCALE, Rows, ordering_rows


def _chord_tangent_vehicle_rows(rows: Rows, m: SegmentModel, go: int, to: int) -> None:
    """One vehicle's rows of the draft's QP: speed bounds, chord and tangent of each stay time,
    eq. 13 as |dv| <= a_max t; go, to: offsets of its speeds and stay times."""
    G = 1.0 / P_SCALE
    d = np.diff(m.s)
    g_lo, g_hi, g_ref = 1.0 / m.p_hi, 1.0 / m.p_lo, 1.0 / m.p_ref
    for j in range(m.K + 1):
        if j == 0:
            rows.add([go + j], [1.0], 1.0 / m.p0 / G, 1.0 / m.p0 / G)
        else:
            rows.add([go + j], [1.0], g_lo / G, g_hi / G)
    for k in range(m.K):
        a_chord = 0.5 * d[k] / (g_lo * g_hi) * G
        rows.add([to + k, go + k, go + k + 1], [1.0, a_chord, a_chord], -np.inf, d[k] / g_lo + d[k] / g_hi)
        a_tan = 0.5 * d[k] / g_ref**2 * G
        rows.add([to + k, go + k, go + k + 1], [-1.0, -a_tan, -a_tan], -np.inf, -2.0 * d[k] / g_ref)
        amax = float(m.c[k] / d[k])
        for sgn in (1.0, -1.0):
            rows.add([go + k + 1, go + k, to + k], [sgn * G, -sgn * G, -amax], -np.inf, 0.0)


def build_chord_tangent(problem: Problem, orders: dict[int, tuple[str, ...]], p_tree: dict[str, np.ndarray]):
    """The draft's literal QP ("chord_tangent" stay model, for comparison).

    Variables per vehicle: ground speeds g_j at the knots (scaled by 1 / P_SCALE) and the stay
    times t_k of the segments. With u_k = (g_k + g_k+1) / 2 the segment's mean speed, eq. 12 is
    linearised over [g_lo, g_hi] = [v_min + w, v_max + w]: the chord
    t_k <= d/g_lo + d/g_hi - d u_k / (g_lo g_hi) and the tangent at the nominal speed g_ref,
    t_k >= 2 d/g_ref - d u_k / g_ref^2. Eq. 13 as the draft words it: |g_k+1 - g_k| <= a_max t_k.
    Ordering rows as in the exact model, on the t's. No trust region. Its answers are often
    slower on paper than in flight, which is why the planner verifies them (docs/planner.md).

    Returns (speed offsets per vehicle, P, q, A, lo, hi, x0).
    """
    ids = sorted(problem.vehicles)
    g_off, t_off = {}, {}
    n = 0
    for vid in ids:
        K = problem.vehicles[vid].K
        g_off[vid] = n
        n += K + 1
        t_off[vid] = n
        n += K
    G = 1.0 / P_SCALE
    rows = Rows()
    pdiag = np.zeros(n)
    q = np.zeros(n)
    for vid in ids:
        m = problem.vehicles[vid]
        to = t_off[vid]
        pdiag[to : to + m.K] = 2.0 * m.weight
        q[to : to + m.K] = -2.0 * m.weight * m.t_ref
        _chord_tangent_vehicle_rows(rows, m, g_off[vid], to)

    def stay_sum(vid: str, J: int, sgn: float, cols: list, vals: list) -> None:
        for k in range(J):
            cols.append(t_off[vid] + k)
            vals.append(sgn)

    ordering_rows(rows, problem, orders, stay_sum)
    A = rows.matrix(n)
    Pm = sp.csc_matrix((pdiag, (np.arange(n), np.arange(n))), shape=(n, n))
    x0 = np.zeros(n)
    for vid in ids:
        m = problem.vehicles[vid]
        x0[g_off[vid] : g_off[vid] + m.K + 1] = 1.0 / p_tree[vid] / G
        x0[t_off[vid] : t_off[vid] + m.K] = np.diff(m.s) * 0.5 * (p_tree[vid][:-1] + p_tree[vid][1:])
    return g_off, Pm, q, A, np.asarray(rows.lo), np.asarray(rows.hi), x0
