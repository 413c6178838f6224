"""The exact stay model's QP (plan/qp.py's module docstring): slowness variables per knot.

Knots closer than TIE_M share one variable (`Layout`): the vehicle flies a constant speed over
such a segment. Zone entries and exits of different zones put knots millimetres apart (lanes_8:
segments from 2 mm to 270 m, a fifth of them under 1 m); a segment's cost weight grows with
its length squared and its acceleration row with the inverse of its length, so the untied QP
was conditioned very badly and OSQP needed 7 000-20 000 iterations (0.3-2.8 s) per solve there;
tied, most of those solves take 1 300-7 000 (a few still 10 000-20 000, where close knots
straddle a change of the tree's speed and stay untied). Tying is a restriction (a constant
speed on a segment meets any acceleration limit), so every tied answer is one of the untied
problem's, and J moved by at most 1e-4 s^2 on lanes_8's solves. Only segments over which the
tree's schedule keeps its speed are tied, so the tree's schedule stays a point of the QP
(`Layout`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from testbed.plan.deadline import Deadline
from testbed.plan.problem import Problem, SegmentModel
from testbed.plan.qp_rows import P_SCALE, Rows, ordering_rows

TIE_M = 1.0
"""Knots closer than this along the path (m) share one slowness variable (module docstring)."""


class Layout:
    """Each vehicle's (K+1,) variable index per knot (sorted ids) and their count n: knot j >= 2
    shares knot j-1's variable when they are closer than TIE_M and the tree's schedule has the
    same slowness at both (so the tree's schedule stays a point of the QP: tying a segment the
    tree brakes or accelerates over could make the QP infeasible); knot 0, the current speed,
    has its own."""

    def __init__(self, problem: Problem, p_tree: dict[str, np.ndarray]):
        self.ids = sorted(problem.vehicles)
        self.col: dict[str, np.ndarray] = {}
        n = 0
        for vid in self.ids:
            d = np.diff(problem.vehicles[vid].s)
            ph = p_tree[vid]
            new = np.ones(d.size + 1, dtype=bool)
            new[2:] = (d[1:] >= TIE_M) | (ph[2:] != ph[1:-1])
            self.col[vid] = n + np.cumsum(new) - 1
            n += int(new.sum())
        self.n = n


@dataclass(frozen=True)
class ExactQP:
    """The exact model's sparse QP in the scaled variables y = p / P_SCALE: minimise
    y' P y / 2 + q' y subject to lo <= A y <= hi; key: its shape; x0: the tree's schedule."""

    layout: Layout
    key: tuple
    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    lo: np.ndarray
    hi: np.ndarray
    x0: np.ndarray


def _exact_cost(problem: Problem, lay: Layout) -> tuple[sp.csc_matrix, np.ndarray]:
    """(P upper triangle, q) of J = sum w_k (t_k - t_ref_k)^2, t_k = b_k (y_a + y_b) with y_a, y_b
    the variables of the segment's knots (one variable when tied), b_k = d_k P_SCALE / 2."""
    pr, pc, pv = [], [], []
    q = np.zeros(lay.n)
    for vid in lay.ids:
        m = problem.vehicles[vid]
        col = lay.col[vid]
        b = 0.5 * np.diff(m.s) * P_SCALE
        h = 2.0 * m.weight * b * b
        a, c = col[:-1], col[1:]
        # the symmetric [[h, h], [h, h]] on (a, c): both triangles, the lower one dropped below
        pr += [a, a, c, c]
        pc += [a, c, a, c]
        pv += [h, h, h, h]
        g = -2.0 * m.weight * b * m.t_ref
        np.add.at(q, a, g)
        np.add.at(q, c, g)
    Pm = sp.csc_matrix((np.concatenate(pv), (np.concatenate(pr), np.concatenate(pc))), shape=(lay.n, lay.n))
    Pm.sum_duplicates()
    Pm = sp.triu(Pm, format="csc")
    Pm.sort_indices()
    return Pm, q


def _exact_vehicle_rows(rows: Rows, m: SegmentModel, col: np.ndarray, ph: np.ndarray) -> None:
    """One vehicle's slowness bounds and acceleration rows (plan/qp.py's docstring); col: its
    variable per knot, ph: (K+1,) the tree's slowness."""
    # slowness bounds (trust region: not faster than the tree; a tied variable meets the bounds
    # of each of its knots); knot 0 is the current speed
    lo = np.maximum(m.p_lo, ph) / P_SCALE
    lo[0] = m.p0 / P_SCALE
    hi = np.full(m.K + 1, m.p_hi / P_SCALE)
    hi[0] = m.p0 / P_SCALE
    first = np.flatnonzero(np.r_[True, col[1:] != col[:-1]])  # a variable's knots are contiguous
    for v, lo_v, hi_v in zip(col[first], np.maximum.reduceat(lo, first), np.minimum.reduceat(hi, first)):
        rows.add([int(v)], [1.0], float(lo_v), float(hi_v))
    # acceleration: sigma (p_a - p_b) - 3 c P^2 p_j <= -2 c P^3, j in {a, b}; none on a tied segment
    for k in range(m.K):
        if col[k] == col[k + 1]:
            continue
        P = min(float(ph[k]), float(ph[k + 1]))
        c = float(m.c[k])
        # row divided by c P^3 so that OSQP's absolute tolerance is relative to the limit
        sc = P_SCALE / (c * P**3)
        # p_a - p_b <= tangent at p_b, p_b - p_a <= tangent at p_a
        for sgn, j in ((1.0, k + 1), (-1.0, k)):
            ca = sgn - (3.0 * c * P * P if j == k else 0.0)
            cb = -sgn - (3.0 * c * P * P if j == k + 1 else 0.0)
            rows.add([int(col[k]), int(col[k + 1])], [ca * sc, cb * sc], -np.inf, -2.0)


def build(problem: Problem, orders: dict[int, tuple[str, ...]], p_tree: dict[str, np.ndarray],
          deadline: Deadline) -> ExactQP:
    """The exact model's QP in the scaled variables y = p / P_SCALE (all vehicles' variables,
    sorted ids), starting from the tree's schedule; BudgetReached once the deadline (read per
    vehicle) passes."""
    lay = Layout(problem, p_tree)
    rows = Rows()
    for vid in lay.ids:
        deadline.check()
        _exact_vehicle_rows(rows, problem.vehicles[vid], lay.col[vid], p_tree[vid])

    def stay_sum(vid: str, J: int, sgn: float, cols: list, vals: list) -> None:
        m = problem.vehicles[vid]
        col = lay.col[vid]
        bk = 0.5 * np.diff(m.s[: J + 1]) * P_SCALE * sgn
        cols += col[:J].tolist() + col[1 : J + 1].tolist()
        vals += bk.tolist() * 2

    shape_rows = ordering_rows(rows, problem, orders, stay_sum)
    deadline.check()
    A = rows.matrix(lay.n)
    A.sort_indices()
    Pm, q = _exact_cost(problem, lay)
    key = (tuple((vid, problem.vehicles[vid].K, int(lay.col[vid][-1])) for vid in lay.ids), tuple(shape_rows))
    x0 = np.zeros(lay.n)
    for vid in lay.ids:
        x0[lay.col[vid]] = p_tree[vid] / P_SCALE
    return ExactQP(layout=lay, key=key, P=Pm, q=q, A=A, lo=np.asarray(rows.lo), hi=np.asarray(rows.hi), x0=x0)


def exact_slowness(problem: Problem, lay: Layout, x: np.ndarray, p_tree: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The solution's slowness per vehicle, (K+1,) s/m."""
    p = {}
    for vid in lay.ids:
        m = problem.vehicles[vid]
        pv = x[lay.col[vid]] * P_SCALE
        # remove the solver's 1e-6 round-off on the bounds; acceleration and ordering keep
        # their own safety (ACCEL_SAFETY, TIME_PAD_S) and are verified exactly afterwards
        pv = np.clip(pv, np.maximum(m.p_lo, p_tree[vid]), m.p_hi)
        pv[0] = m.p0
        p[vid] = pv
    return p
