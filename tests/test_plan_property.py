"""Property test of the planner over random encounters of 2 to 5 straight paths (real detector)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from test_plan import CFG, cfg, exact_order_violations, straight_encounter
from testbed.plan.kinematics import check_limits
from testbed.plan.planner import plan
from testbed.plan.problem import build_problem
from testbed.plan.schedule import schedule_cost
from testbed.plan.schedule import flown_arrivals
from testbed.plan.search import search


@st.composite
def encounters(draw):
    n = draw(st.integers(2, 5))
    wind = (draw(st.floats(-3, 3)), draw(st.floats(-3, 3)))
    specs = []
    base = draw(st.floats(0, 2 * math.pi))
    for i in range(n):
        # headings 180/n degrees apart (+-5): every pair crosses at 26..154 degrees; same-line and
        # near-parallel encounters (every order infeasible) are the head-on test's business
        heading = base + math.pi * i / n + math.radians(draw(st.floats(-5, 5)))
        cx, cy = draw(st.floats(-250, 250)), draw(st.floats(-250, 250))
        half = draw(st.floats(400, 600))
        u = np.array([math.sin(heading), math.cos(heading)])
        start = (cx - half * u[0], cy - half * u[1])
        goal = (cx + half * u[0], cy + half * u[1])
        v_min = draw(st.floats(12, 18))
        v_max = v_min + draw(st.floats(4, 25))
        coop = True if i == 0 else draw(st.booleans() | st.just(True))
        specs.append(dict(
            id=f"V{i}", start=start, goal=goal,
            s=draw(st.floats(0, 100)),
            v=draw(st.floats(v_min, v_max)), v_ref=draw(st.floats(v_min, v_max)),
            v_min=v_min, v_max=v_max, a_max=draw(st.floats(1.0, 3.0)), coop=coop,
        ))
    return specs, wind


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(encounters())
def test_returned_profiles_are_safe_or_infeasible(enc):
    specs, wind = enc
    det, states = straight_encounter(specs, horizon_s=40.0, wind=wind)
    res = plan(det, states, 0.0, cfg(margin_s=1.0, max_time_s=2.0))
    event(res.status)
    assert res.status in ("clear", "ok", "infeasible")
    assert set(res.profiles) == {v for v, s in states.items() if s.cooperative}
    if res.status == "clear":
        assert not det.has_collision
        return
    for vid, prof in res.profiles.items():
        s = states[vid]
        end = float(max(prof.s_m[-1], s.s_m + 1.0))
        assert check_limits(prof, s.s_m, end, s.v_min, s.v_max, s.a_max, s.wind_along_mps) == [], (vid, res.message)
    if res.status == "infeasible":
        assert "zone" in res.message
        return
    event("qp profile" if "by the qp profile" in res.message else "tree profile")
    # ok: every ordering constraint holds with the exact kinematics, in every zone still ahead
    assert exact_order_violations(det, states, res, 1.0) == [], res.message
    prob = build_problem(det, states, 0.0, CFG)
    assert {z.zone_id for z in prob.zones} == set(res.orders)
    # the QP never ends above the tree's profile
    # (the resolver's tree tries the orders flown under the current plan first: commit)
    tree = search(prob, max_nodes=CFG.max_nodes, max_time_s=2.0, arrivals=flown_arrivals(prob, det) if CFG.commit else None)
    assert tree.feasible and tree.orders == res.orders
    assert res.cost <= schedule_cost(prob, tree.p) * (1 + 1e-9) + 1e-12


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(encounters())
def test_relaxation_pruning_loses_no_feasible_order(enc):
    specs, wind = enc
    det, states = straight_encounter(specs, horizon_s=40.0, wind=wind)
    if not det.has_collision:
        return
    prob = build_problem(det, states, 0.0, CFG)
    full = search(prob, max_nodes=3000, max_time_s=3.0, prune=False)
    if full.exhausted:
        event("unpruned search out of budget")
        return
    pruned = search(prob, max_nodes=3000, max_time_s=3.0)
    event("feasible" if full.feasible else "infeasible")
    assert pruned.feasible == full.feasible
    assert pruned.nodes <= full.nodes
    if full.feasible:  # the pruned enumeration is the same order restricted: same first answer
        assert pruned.orders == full.orders
