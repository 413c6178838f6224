"""The exact stay model's QP (plan/qp_exact.py): knots closer than TIE_M share a variable only
where the tree's schedule holds its speed, so the tree's schedule stays a point of the QP."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from test_plan import CFG, ring

from testbed.plan.deadline import Deadline
from testbed.plan.problem import build_problem
from testbed.plan.qp import QPSolver
from testbed.plan.qp_exact import TIE_M, Layout, build
from testbed.plan.search import search


def test_close_knots_share_a_variable_only_where_the_tree_holds_its_speed():
    s = np.array([0.0, 0.2, 10.0, 10.001, 10.5, 30.0, 30.3, 30.6])
    p = np.full(s.size, 0.04)
    p[6] = 0.041  # the tree brakes over 30.0-30.3 m and accelerates over 30.3-30.6 m
    lay = Layout(SimpleNamespace(vehicles={"A": SimpleNamespace(s=s)}), {"A": p})
    # knot 1 keeps its own variable (knot 0 is the current speed, fixed); 3 and 4 join 2
    assert lay.col["A"].tolist() == [0, 1, 2, 2, 2, 3, 4, 5]
    assert lay.n == 6
    assert np.diff(s)[2:4].max() < TIE_M


def test_the_tied_qp_contains_the_trees_schedule_and_flies_a_constant_speed_where_tied():
    det, st = ring(5, spread_m=10.0)  # zone edges put knots 0.4-1 m apart here
    prob = build_problem(det, st, 0.0, CFG)
    tree = search(prob, max_nodes=CFG.max_nodes, max_time_s=CFG.max_time_s)
    qp = build(prob, tree.orders, tree.p, Deadline.never())
    assert qp.layout.n < sum(m.K + 1 for m in prob.vehicles.values())  # some knots are tied here
    ax = qp.A @ qp.x0
    assert np.all(ax >= qp.lo - 1e-9) and np.all(ax <= qp.hi + 1e-9)  # feasible: the QP cannot be infeasible
    res = QPSolver().solve(prob, tree.orders, tree.p, "exact")
    assert res.solved
    for vid, col in qp.layout.col.items():
        tied = np.flatnonzero(col[1:] == col[:-1])
        np.testing.assert_array_equal(res.p[vid][tied], res.p[vid][tied + 1])
