"""The stay-time QP's sparse rows, shared by both stay models (plan/qp_exact.py, plan/qp_draft.py).

`Rows` collects constraint rows lo <= A x <= hi one at a time; `ordering_rows` writes eq. 14's
rows of every zone's chosen order in whatever variables a stay model has, through its
`StaySum`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp

from testbed.plan.problem import Passage, Problem

P_SCALE = 1.0 / 25.0
"""The QP's slowness variables are p / P_SCALE (order 1, like the stay times in seconds)."""


class Rows:
    """Constraint rows lo <= A x <= hi, collected as sparse triplets one row at a time."""

    def __init__(self) -> None:
        self.rr: list[int] = []
        self.cc: list[int] = []
        self.vv: list[float] = []
        self.lo: list[float] = []
        self.hi: list[float] = []
        self.n = 0

    def add(self, cols: list[int], vals: list[float], lo: float, hi: float) -> None:
        self.rr += [self.n] * len(cols)
        self.cc += cols
        self.vv += vals
        self.lo.append(lo)
        self.hi.append(hi)
        self.n += 1

    def matrix(self, n_cols: int) -> sp.csc_matrix:
        """A (rows x n_cols), duplicates summed."""
        A = sp.csc_matrix((self.vv, (self.rr, self.cc)), shape=(self.n, n_cols))
        A.sum_duplicates()
        return A


StaySum = Callable[[str, int, float, list, list], None]
"""stay_sum(vehicle, J, sign, cols, vals) appends sign * (the vehicle's time to knot J) in the QP's
variables to a row's (cols, vals)."""


def _order_rows(problem: Problem, orders: dict[int, tuple[str, ...]]) -> list[tuple[str, str, Passage, Passage, float]]:
    """(a, b, passage_a, passage_b, extra) of every ordering constraint (ZoneProblem.constraints)."""
    zones = {z.zone_id: z for z in problem.zones}
    rows = []
    for zid in sorted(orders):
        for a, b, pa, pb, extra in zones[zid].constraints(orders[zid]):
            if pa.cooperative or pb.cooperative:
                rows.append((a, b, pa, pb, extra))
    return rows


def ordering_rows(rows: Rows, problem: Problem, orders: dict[int, tuple[str, ...]],
                  stay_sum: StaySum) -> list[tuple[str, str, int, int]]:
    """Eq. 14 rows of both stay models: T_a(exit) (1 + slack_rate) + margin + extra <= T_b(entry)
    (the planning slack, problem.Problem; the pair's joint-spread extra), the times T in the model's
    variables (stay_sum); a non-cooperative vehicle's fixed times move to the right-hand side.
    Returns the rows' shape (a, b, exit knot of a, entry knot of b)."""
    shape = []
    for a, b, pa, pb, extra in _order_rows(problem, orders):
        bound = -problem.plan_margin_s - extra
        cols: list[int] = []
        vals: list[float] = []
        for pas, J, sgn in ((pa, pa.k_out, 1.0 + problem.slack_rate), (pb, pb.k_in, -1.0)):
            if not pas.cooperative:
                bound += -pas.t_out if sgn > 0 else pas.t_in
                continue
            stay_sum(pas.vehicle, J, sgn, cols, vals)
        # an explicit zero keeps the row in the pattern when both sums are empty
        cols.append(0)
        vals.append(0.0)
        rows.add(cols, vals, -np.inf, bound)
        shape.append((a, b, pa.k_out, pb.k_in))
    return shape
