"""Tests of the velocity planner (kinematics, problem, schedule, search, QP, verify, resolvers) on hand-built and detected encounters."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from testbed.config import PlannerConfig, ResolverName, choices
from testbed.errors import InputError, InternalError
from testbed.plan.grid import boxes_near
from testbed.plan.detect import detect
from testbed.plan.kinematics import (
    accel_step,
    check_limits,
    decel_reach,
    model_arrival_times,
    model_to_profile,
    peak_acceleration,
    profile_times,
)
from testbed.plan.planner import plan
from testbed.plan.problem import build_problem
from testbed.plan.qp import QPSolver
from testbed.plan.resolvers import RESOLVERS, get_resolver
from testbed.plan.schedule import schedule_cost
from testbed.plan.search import search
from testbed.plan.types import Collision, ConflictZone, Detection, Trajectory, VehicleState, ZoneVisit
from testbed.profile import SpeedProfile

CFG = PlannerConfig(margin_s=1.0)
"""The planner's defaults (a scenario's [planner] table left empty) but for the eq. 14 margin: the
hand-built encounters of these tests were sized with the 1 s margin that was the default until the
time windows made it redundant (docs/planner.md, "Eq. 14 margin"), and which spreads fit a band
depends on it. The default margin of 0 is flown by the scenario tests."""


def cfg(**changes) -> PlannerConfig:
    """The default PlannerConfig with some fields changed."""
    return replace(CFG, **changes)


# --- builders shared with test_plan_property.py -------------------------------------------------


def hand_zone(zid, visits, collision=True):
    """A ConflictZone from (vehicle, s_in, s_out, t_in, t_out) tuples."""
    zv = tuple(ZoneVisit(v, 0, 0, float(ti), float(to), float(si), float(so)) for v, si, so, ti, to in sorted(visits))
    t = np.array([v.t_in for v in zv])
    return ConflictZone(zid, zv, np.zeros((0, 3), int), float(t.mean()), float(t.std()), 3.0, collision)


def hand_detection(zones):
    coll = []
    for z in zones:
        if z.collision:
            vs = z.visits
            for i in range(len(vs)):
                for j in range(i + 1, len(vs)):
                    a, b = vs[i], vs[j]
                    if a.t_in < b.t_out and b.t_in < a.t_out:
                        coll.append(Collision(z.zone_id, a.vehicle, b.vehicle, max(a.t_in, b.t_in), min(a.t_out, b.t_out)))
    return Detection({}, tuple(zones), tuple(coll))


def straight_encounter(specs, t_now=0.0, horizon_s=40.0, cell_m=10.0, safety_cells=2, spread_m=10.0,
                       wind=(0.0, 0.0), margin_s=1.0, altitude_m=100.0, boxes="path"):
    """Constant-speed predictions of straight paths through the real detector.

    specs: dicts with id, start (x, y), goal (x, y), and optional s (current along-path
    distance), v (current airspeed), v_min, v_max, v_ref, a_max, coop.
    Returns (detection, states).
    """
    trajs, states = [], {}
    for sp in specs:
        a = np.array(sp["start"], float)
        b = np.array(sp["goal"], float)
        L = float(np.linalg.norm(b - a))
        u = (b - a) / L
        w_along = float(np.dot(u, wind))
        v = sp.get("v", 15.0)
        s0 = sp.get("s", 0.0)
        g = v + w_along
        t = t_now + np.arange(0.0, horizon_s + 1e-9, 1.0)
        s = np.minimum(s0 + g * (t - t_now), L)
        xy = a[None, :] + s[:, None] * u[None, :]
        pos = np.column_stack((xy, np.full(t.size, altitude_m)))
        coop = sp.get("coop", True)
        trajs.append(Trajectory(sp["id"], t, pos, s, np.full(t.size, spread_m), sp.get("v_min", 15.0), sp.get("v_max", 40.0), coop))
        states[sp["id"]] = VehicleState(
            sp["id"], s0, v, sp.get("v_min", 15.0), sp.get("v_max", 40.0), sp.get("a_max", 2.0),
            sp.get("v_ref", v), L, coop, w_along,
        )
    return detect(trajs, cell_m, safety_cells, mode="paper", time_margin_s=margin_s, boxes=boxes), states


def exact_order_violations(detection, states, res, margin_s, t_now=0.0):
    """Independent check of a PlanResult with the exact kinematics: list of violated pairs/limits.

    What the detector's guarantee needs, cell by cell (whatever constraints the planner used,
    whole ranges or pieces): for every directly conflicting pair of every ordered zone (all pairs
    and whole visits for a zone without pairs), every cell of the earlier vehicle's range is left,
    plus the margin, before the later one enters any cell of its range that neighbours it (box gap
    below the zone's sigma_req, on the cells' boxes as the detector measures them). Cells
    already behind a vehicle are skipped.
    """
    bad = []
    zones = {z.zone_id: z for z in detection.zones}

    def times(vid, s_pts):
        st = states[vid]
        return profile_times(res.profiles[vid], st.s_m, np.maximum(s_pts, st.s_m), st.wind_along_mps) + t_now

    def cell_times(v, exit_):
        seq, st = detection.sequences[v.vehicle], states[v.vehicle]
        k = np.arange(v.k_first, v.k_last + 1)
        s_pts = seq.s_out[k] if exit_ else seq.s_in[k]
        if not st.cooperative:
            return k, (seq.t_out[k] if exit_ else seq.t_in[k]), np.ones(k.size, bool)
        return k, times(v.vehicle, s_pts), seq.s_out[k] > st.s_m

    for zid, order in res.orders.items():
        z = zones[zid]
        if z.pairs:
            pv = z.pair_visits or tuple((z.visit(a), z.visit(b)) for a, b in z.pairs)
        else:
            pv = tuple((z.visits[i], z.visits[j]) for i in range(len(z.visits)) for j in range(i + 1, len(z.visits)))
        pos = {v: i for i, v in enumerate(order)}
        for p, q in pv:
            if p.vehicle not in pos or q.vehicle not in pos:
                continue
            va, vb = (p, q) if pos[p.vehicle] < pos[q.vehicle] else (q, p)
            if va.vehicle not in detection.sequences or vb.vehicle not in detection.sequences:
                ta = times(va.vehicle, [va.s_out])[0] if states[va.vehicle].cooperative else va.t_out
                tb = times(vb.vehicle, [vb.s_in])[0] if states[vb.vehicle].cooperative else vb.t_in
                if ta + margin_s > tb + 1e-9:  # a zone built by hand: its whole visits
                    bad.append((zid, va.vehicle, vb.vehicle, ta, tb))
                continue
            ka, ta, live_a = cell_times(va, True)
            kb, tb, live_b = cell_times(vb, False)
            sa, sb = detection.sequences[va.vehicle], detection.sequences[vb.vehicle]
            near = boxes_near(sa, ka, sb, kb, z.sigma_req_cells)
            near &= live_a[:, None] & live_b[None, :]
            late = near & (ta[:, None] + margin_s > tb[None, :] + 1e-9)
            if late.any():
                i, j = np.argwhere(late)[0]
                bad.append((zid, va.vehicle, vb.vehicle, float(ta[i]), float(tb[j])))
    for vid, st in states.items():
        if not st.cooperative:
            continue
        prof = res.profiles[vid]
        end = float(max(prof.s_m[-1], st.s_m + 1.0))
        if not (np.all(prof.v_mps >= st.v_min - 1e-9) and np.all(prof.v_mps <= st.v_max + 1e-9)):
            bad.append((vid, "speed"))
        if peak_acceleration(prof, st.s_m, end, st.wind_along_mps) > st.a_max * (1 + 1e-9):
            bad.append((vid, "accel"))
    return bad


def table1(t_now=3.0, horizon_s=50.0, v_min=15.0):
    """The draft's Table I scenario, predicted at t_now at the initial speed 15 m/s, wind (1, 1)."""
    wind = (1.0, 1.0)
    specs = [
        dict(id="UAV1", start=(-500, 0), goal=(500, 0), v_max=40.0),
        dict(id="UAV2", start=(0, -500), goal=(0, 500), v_max=20.0),
        dict(id="UAV3", start=(-500, 300), goal=(500, 300), v_max=40.0),
    ]
    for sp in specs:
        sp["s"] = 16.0 * t_now  # 15 m/s airspeed + 1 m/s wind along each path
        sp["v"] = 15.0
        sp["v_ref"] = 15.0
        sp["v_min"] = v_min
    return straight_encounter(specs, t_now=t_now, horizon_s=horizon_s, spread_m=15.0, wind=wind)


def ring(n, radius_m=800.0, v=25.0, v_min=15.0, v_max=40.0, horizon_s=40.0, cell_m=10.0, spread_m=5.0, safety_cells=2):
    """n UAVs on a circle flying through its centre to the opposite side (the ring_N scenarios).

    Their start points cover half the circle (180/n degrees apart), so no two fly one line in
    opposite directions; all reach the centre together at radius / v.
    """
    specs = []
    for i in range(n):
        ang = -math.pi / 2 - math.pi * i / n
        a = (radius_m * math.cos(ang), radius_m * math.sin(ang))
        specs.append(dict(id=f"R{i}", start=a, goal=(-a[0], -a[1]), v=v, v_ref=v, v_min=v_min, v_max=v_max))
    return straight_encounter(specs, horizon_s=horizon_s, cell_m=cell_m, spread_m=spread_m, safety_cells=safety_cells)


def two_crossing(v=20.0, v_min=15.0, v_max=30.0):
    """Two UAVs whose straight paths cross at right angles at the same time (hand-built zone)."""
    z = hand_zone(0, [("A", 450, 550, 22.5, 27.5), ("B", 450, 550, 22.5, 27.5)])
    det = hand_detection([z])
    st = {vid: VehicleState(vid, 0.0, v, v_min, v_max, 2.0, v, 1000.0) for vid in "AB"}
    return det, st


# --- kinematics ------------------------------------------------------------------------------------


def test_profile_times_constant_speed_with_wind():
    prof = SpeedProfile.constant(20.0)
    t = profile_times(prof, 100.0, np.array([100.0, 200.0, 1100.0]), wind_along_mps=-2.0)
    np.testing.assert_allclose(t, [0.0, 100.0 / 18.0, 1000.0 / 18.0], rtol=1e-12)


def test_profile_times_ramp_matches_numerical_integration():
    prof = SpeedProfile(np.array([0.0, 300.0, 500.0]), np.array([15.0, 35.0, 20.0]))
    s = np.linspace(0.0, 700.0, 700001)
    g = prof.speed_at(s) + 1.5
    num = np.concatenate(([0.0], np.cumsum(np.diff(s) * 0.5 * (1 / g[:-1] + 1 / g[1:]))))
    q = np.array([150.0, 300.0, 420.0, 700.0])
    np.testing.assert_allclose(profile_times(prof, 0.0, q, 1.5), np.interp(q, s, num), rtol=1e-8)


def test_peak_acceleration_is_at_the_fast_end():
    prof = SpeedProfile(np.array([0.0, 100.0]), np.array([20.0, 30.0]))
    # a = g dv/ds: largest at 30 m/s (+1 wind): 31 * 10 / 100
    assert peak_acceleration(prof, 0.0, 100.0, 1.0) == pytest.approx(3.1)
    assert check_limits(prof, 0.0, 100.0, 15.0, 40.0, 3.2, 1.0) == []
    assert any("acceleration" in m for m in check_limits(prof, 0.0, 100.0, 15.0, 40.0, 3.0, 1.0))
    assert any("speed" in m for m in check_limits(prof, 0.0, 100.0, 15.0, 25.0, 5.0, 1.0))
    assert any("starts" in m for m in check_limits(prof, 0.0, 100.0, 15.0, 40.0, 5.0, 1.0, v_now=25.0))


def test_accel_step_and_decel_reach_meet_the_model_limit():
    for p in (1 / 40.0, 1 / 25.0, 1 / 15.0):
        for c in (0.5, 20.0, 400.0):
            x = accel_step(p, c)
            assert x <= p
            assert p - x == pytest.approx(c * x**3, rel=1e-10)
            y = decel_reach(p, c)
            assert y - p == pytest.approx(c * p**3, rel=1e-12)


def test_model_profile_is_never_slower_and_never_accelerates_more():
    s = np.array([0.0, 50.0, 120.0, 300.0])
    g = np.array([16.0, 21.0, 28.0, 17.0])
    p = 1.0 / g
    prof = model_to_profile(s, p, 1.0)
    t_model = model_arrival_times(s, p)
    t_exact = profile_times(prof, 0.0, s, 1.0)
    assert np.all(t_exact <= t_model + 1e-12)
    np.testing.assert_allclose(t_exact, t_model, rtol=2e-3)
    # model peak acceleration per segment |p'| / min(p)^3
    a_model = np.max(np.abs(np.diff(p)) / np.diff(s) / np.minimum(p[:-1], p[1:]) ** 3)
    assert peak_acceleration(prof, 0.0, 300.0, 1.0) <= a_model * (1 + 1e-12)


# --- planner on hand-built detections -----------------------------------------------------------


def test_two_uav_crossing_resolved_and_verified():
    det, st = two_crossing()
    res = plan(det, st, 0.0, CFG)
    assert res.status == "ok", res.message
    assert set(res.profiles) == {"A", "B"}
    assert res.orders[0] in (("A", "B"), ("B", "A"))
    assert exact_order_violations(det, st, res, 1.0) == []
    assert res.cost > 0.0
    # without the plan they would be in the zone together
    t_a = profile_times(SpeedProfile.constant(20.0), 0.0, np.array([450.0, 550.0]))
    assert t_a[0] < t_a[1]  # (sanity of the builder: the nominal occupancies overlap)


def test_no_collision_is_clear_and_keeps_current_profiles():
    z = hand_zone(0, [("A", 450, 550, 22.5, 27.5), ("B", 450, 550, 40.0, 45.0)], collision=False)
    det = hand_detection([z])
    st = {vid: VehicleState(vid, 0.0, 20.0, 15.0, 30.0, 2.0, 20.0, 1000.0) for vid in "AB"}
    cur = {"A": SpeedProfile(np.array([0.0, 10.0]), np.array([20.0, 21.0]))}
    for name in RESOLVERS:
        res = plan(det, st, 0.0, cfg(resolver=name), current=cur)
        assert res.status == "clear"
        assert res.profiles["A"] is cur["A"]
        assert res.profiles["B"].is_constant and res.profiles["B"].v_mps[0] == 20.0


def test_earliest_arrival_order_infeasible_tree_permutes():
    # A reaches zone 0 first, but B must clear zone 1 at full speed before the intruder N
    # arrives there; if B yields to A in zone 0 it is too late for zone 1, and waiting for N
    # to pass zone 1 is beyond B's slowest speed.
    z0 = hand_zone(0, [("A", 380, 480, 17.0, 22.0), ("B", 400, 500, 20.0, 25.0)])
    z1 = hand_zone(1, [("B", 600, 650, 30.0, 32.5), ("N", 400, 450, 25.5, 300.0)])
    det = hand_detection([z0, z1])
    st = {
        "A": VehicleState("A", 0.0, 20.0, 15.0, 30.0, 2.0, 20.0, 1000.0),
        "B": VehicleState("B", 0.0, 20.0, 15.0, 30.0, 2.0, 20.0, 1000.0),
        "N": VehicleState("N", 0.0, 20.0, 20.0, 20.0, 2.0, 20.0, 1000.0, cooperative=False),
    }
    prob = build_problem(det, st, 0.0, CFG)
    tr = search(prob, max_nodes=CFG.max_nodes, max_time_s=CFG.max_time_s)
    assert tr.feasible
    assert tr.nodes > 1
    assert tr.orders[0] == ("B", "A")
    assert tr.orders[1] == ("B", "N")
    res = plan(det, st, 0.0, CFG)
    assert res.status == "ok", res.message
    assert res.orders[0] == ("B", "A")
    assert set(res.profiles) == {"A", "B"}
    assert exact_order_violations(det, st, res, 1.0) == []


def test_noncooperative_intruder_only_cooperative_changes():
    z = hand_zone(0, [("A", 450, 550, 22.5, 27.5), ("N", 450, 550, 22.0, 27.0)])
    det = hand_detection([z])
    st = {
        "A": VehicleState("A", 0.0, 20.0, 15.0, 30.0, 2.0, 20.0, 1000.0),
        "N": VehicleState("N", 0.0, 20.0, 20.0, 20.0, 2.0, 20.0, 1000.0, cooperative=False),
    }
    res = plan(det, st, 0.0, CFG)
    assert res.status == "ok", res.message
    assert set(res.profiles) == {"A"}
    assert exact_order_violations(det, st, res, 1.0) == []
    # whichever order was chosen, N's predicted times were used unchanged
    t = profile_times(res.profiles["A"], 0.0, np.array([450.0, 550.0]))
    assert t[1] + 1.0 <= 22.0 or t[0] >= 27.0 + 1.0


def test_intruder_that_no_speed_avoids_is_infeasible():
    # N occupies the zone from 5 s to 120 s: A can neither clear it before nor wait for it
    z = hand_zone(0, [("A", 450, 550, 22.5, 27.5), ("N", 100, 900, 5.0, 120.0)])
    det = hand_detection([z])
    st = {
        "A": VehicleState("A", 0.0, 20.0, 15.0, 30.0, 2.0, 20.0, 1000.0),
        "N": VehicleState("N", 0.0, 20.0, 20.0, 20.0, 2.0, 20.0, 1000.0, cooperative=False),
    }
    res = plan(det, st, 0.0, CFG)
    assert res.status == "infeasible"
    assert "zone 0" in res.message and "A" in res.message and "N" in res.message
    # the fallback stays within the limits
    assert check_limits(res.profiles["A"], 0.0, 1000.0, 15.0, 30.0, 2.0) == []


def test_unknown_resolver_is_an_input_error_and_a_missing_state_an_internal_one():
    det, st = two_crossing()
    with pytest.raises(InputError) as err:
        get_resolver("nope")
    assert err.value.key == "planner.resolver" and "'nope'" in str(err.value)
    with pytest.raises(InputError):
        plan(det, st, 0.0, cfg(resolver="nope"))
    # the loop gives every vehicle of a zone its state: a missing one is the caller's bug
    with pytest.raises(InternalError):
        plan(det, {"A": st["A"]}, 0.0, CFG)


def test_the_registry_names_the_configurable_resolvers():
    assert tuple(RESOLVERS) == choices(ResolverName)
    for name in choices(ResolverName):
        assert get_resolver(name) is RESOLVERS[name]


def test_none_resolver_reports_unresolved():
    det, st = two_crossing()
    res = plan(det, st, 0.0, cfg(resolver="none"))
    assert res.status == "unresolved"
    assert all(p.is_constant and p.v_mps[0] == 20.0 for p in res.profiles.values())


def test_fcfs_later_vehicle_yields_and_paper_costs_no_more():
    det, st = two_crossing()
    f = plan(det, st, 0.0, cfg(resolver="fcfs"))
    assert f.status == "ok", f.message
    assert f.orders[0] == ("A", "B")  # tie on the predicted time: by id
    assert f.profiles["A"].is_constant  # the first comer keeps its speed
    assert exact_order_violations(det, st, f, 1.0) == []
    p = plan(det, st, 0.0, cfg(resolver="paper"))
    assert p.cost <= f.cost + 1e-9


def test_qp_cost_not_above_tree_and_warm_start_reuses_the_solver():
    det, st = two_crossing()
    solver = QPSolver()
    prob = build_problem(det, st, 0.0, CFG)
    tr = search(prob, max_nodes=CFG.max_nodes, max_time_s=CFG.max_time_s)
    r1 = solver.solve(prob, tr.orders, tr.p, "exact")
    r2 = solver.solve(prob, tr.orders, tr.p, "exact")
    assert r1.solved and r2.solved and not r1.warm and r2.warm
    assert r1.cost <= schedule_cost(prob, tr.p) + 1e-9
    assert r2.cost == pytest.approx(r1.cost, rel=1e-5)  # OSQP eps 1e-6
    # a replan one second later, same zones ahead: same shape, warm start
    st2 = {v: VehicleState(v, 20.0, 20.0, 15.0, 30.0, 2.0, 20.0, 1000.0) for v in "AB"}
    prob2 = build_problem(det, st2, 1.0, CFG)
    tr2 = search(prob2, max_nodes=CFG.max_nodes, max_time_s=CFG.max_time_s)
    r3 = solver.solve(prob2, tr2.orders, tr2.p, "exact")
    assert r3.solved and r3.warm


def test_budget_exhaustion_is_infeasible_with_message():
    det, st = two_crossing()
    res = plan(det, st, 0.0, cfg(max_nodes=0))
    assert res.status == "infeasible"
    assert "budget" in res.message


# --- planner through the real detector ------------------------------------------------------------


def test_table1_uav1_passes_first_and_paper_beats_fcfs():
    det, st = table1()
    coll = {(c.a, c.b) for c in det.collisions}
    assert ("UAV1", "UAV2") in coll
    res = plan(det, st, 3.0, CFG)
    assert res.status == "ok", res.message
    zid = next(c.zone_id for c in det.collisions if (c.a, c.b) == ("UAV1", "UAV2"))
    order = res.orders[zid]
    assert order.index("UAV1") < order.index("UAV2")
    assert exact_order_violations(det, st, res, 1.0, 3.0) == []
    # the UAV2-UAV3 zone (no collision): UAV3 passes first, as in the draft
    z23 = next(z for z in det.zones if set(z.vehicles) == {"UAV2", "UAV3"})
    assert not z23.collision
    assert res.orders[z23.zone_id] == ("UAV3", "UAV2")
    # UAV2 flies at v_min = nominal: fcfs (only slowing the later one) cannot resolve it
    f = plan(det, st, 3.0, cfg(resolver="fcfs"))
    assert f.status == "infeasible"
    # with v_min = 10 m/s fcfs can, and the paper's answer costs no more
    det2, st2 = table1(v_min=10.0)
    f2 = plan(det2, st2, 3.0, cfg(resolver="fcfs"))
    p2 = plan(det2, st2, 3.0, cfg(resolver="paper"))
    assert f2.status == "ok" and p2.status == "ok", (f2.message, p2.message)
    assert exact_order_violations(det2, st2, f2, 1.0, 3.0) == []
    assert exact_order_violations(det2, st2, p2, 1.0, 3.0) == []
    assert p2.cost <= f2.cost + 1e-9


def test_ring_4_resolved():
    det, st = ring(4)
    assert det.has_collision
    res = plan(det, st, 0.0, CFG)
    assert res.status == "ok", res.message
    assert exact_order_violations(det, st, res, 1.0) == []
    for z in det.zones:
        assert z.zone_id in res.orders


def test_head_on_is_infeasible():
    specs = [dict(id="A", start=(-500, 0), goal=(500, 0), v=20.0), dict(id="B", start=(500, 0), goal=(-500, 0), v=20.0)]
    det, st = straight_encounter(specs)
    assert det.has_collision
    res = plan(det, st, 0.0, CFG)
    assert res.status == "infeasible"
    assert "A" in res.message and "B" in res.message and "zone" in res.message
    for vid in "AB":
        assert check_limits(res.profiles[vid], 0.0, 1000.0, 15.0, 40.0, 2.0) == []


def test_detected_intruder_only_cooperative_changes():
    specs = [
        dict(id="A", start=(-500, 0), goal=(500, 0), v=20.0, v_ref=20.0, v_max=30.0),
        dict(id="N", start=(0, -500), goal=(0, 500), v=20.0, v_min=20.0, v_max=20.0, coop=False),
    ]
    det, st = straight_encounter(specs)
    assert det.has_collision
    res = plan(det, st, 0.0, CFG)
    assert res.status == "ok", res.message
    assert set(res.profiles) == {"A"}
    assert exact_order_violations(det, st, res, 1.0) == []


def test_intruder_needs_no_state_when_its_role_says_noncooperative():
    z = hand_zone(0, [("A", 450, 550, 22.5, 27.5), ("N", 450, 550, 22.0, 27.0)])
    det = hand_detection([z])
    det = Detection(det.sequences, det.zones, det.collisions, {"A": "direct", "N": "noncooperative"})
    st = {"A": VehicleState("A", 0.0, 20.0, 15.0, 30.0, 2.0, 20.0, 1000.0)}
    res = plan(det, st, 0.0, CFG)
    assert res.status == "ok", res.message
    assert set(res.profiles) == {"A"}


def predict_with_profiles(specs, profiles, states, t_now, horizon_s=40.0, spread_m=15.0, wind=(0.0, 0.0)):
    """Predictions that fly each cooperative vehicle's profile exactly (exact kinematics)."""
    trajs = []
    for sp in specs:
        vid = sp["id"]
        st = states[vid]
        a = np.array(sp["start"], float)
        b = np.array(sp["goal"], float)
        L = float(np.linalg.norm(b - a))
        u = (b - a) / L
        prof = profiles.get(vid, SpeedProfile.constant(st.v_mps))
        s_grid = np.linspace(st.s_m, L, 4001)
        t_grid = t_now + profile_times(prof, st.s_m, s_grid, st.wind_along_mps)
        t = t_now + np.arange(0.0, horizon_s + 1e-9, 1.0)
        s = np.interp(t, t_grid, s_grid)
        pos = np.column_stack((a[None, :] + s[:, None] * u[None, :], np.full(t.size, 100.0)))
        trajs.append(Trajectory(vid, t, pos, s, np.full(t.size, spread_m), st.v_min, st.v_max, st.cooperative))
    return trajs


def test_table1_flying_the_plan_then_replanning_finds_no_collision():
    det, st = table1()
    res = plan(det, st, 3.0, CFG)
    assert res.status == "ok", res.message
    # fly the plan for one second exactly, then predict with the new profiles and detect again
    t1 = 4.0
    st1 = fly(res.profiles, st, 3.0, t1)
    specs = [
        dict(id="UAV1", start=(-500, 0), goal=(500, 0)),
        dict(id="UAV2", start=(0, -500), goal=(0, 500)),
        dict(id="UAV3", start=(-500, 300), goal=(500, 300)),
    ]
    trajs = predict_with_profiles(specs, res.profiles, st1, t1, horizon_s=50.0)
    det1 = detect(trajs, 10.0, 2, mode="paper", time_margin_s=1.0)
    assert not det1.has_collision, det1.collisions
    res1 = plan(det1, st1, t1, CFG, current=res.profiles)
    assert res1.status == "clear"
    assert res1.profiles["UAV1"] is res.profiles["UAV1"]


def fly(profiles, states, t0, t1):
    """States after flying the profiles exactly from t0 to t1 (s)."""
    out = {}
    for vid, s in states.items():
        prof = profiles.get(vid, SpeedProfile.constant(s.v_mps))
        s_grid = np.linspace(s.s_m, s.path_m, 20001)
        t_grid = t0 + profile_times(prof, s.s_m, s_grid, s.wind_along_mps)
        s_new = float(np.interp(t1, t_grid, s_grid))
        out[vid] = VehicleState(vid, s_new, float(prof.speed_at(s_new)), s.v_min, s.v_max, s.a_max, s.v_ref,
                                s.path_m, s.cooperative, s.wind_along_mps)
    return out


def test_ring_4_closed_loop_replans_stay_resolved():
    radius, v = 800.0, 25.0
    specs = []
    for i in range(4):
        ang = -math.pi / 2 - math.pi * i / 4
        a = (radius * math.cos(ang), radius * math.sin(ang))
        specs.append(dict(id=f"R{i}", start=a, goal=(-a[0], -a[1])))
    det, st = ring(4)
    profiles = {vid: SpeedProfile.constant(v) for vid in st}
    t = 0.0
    statuses = []
    for _ in range(6):
        trajs = predict_with_profiles(specs, profiles, st, t, horizon_s=40.0, spread_m=5.0)
        det = detect(trajs, 10.0, 2, mode="paper", time_margin_s=1.0)
        res = plan(det, st, t, CFG, current=profiles)
        statuses.append(res.status)
        assert res.status in ("clear", "ok"), res.message
        if res.status == "ok":
            assert exact_order_violations(det, st, res, 1.0, t) == []
        profiles = res.profiles
        st = fly(profiles, st, t, t + 1.0)
        t += 1.0
    assert statuses[0] == "ok"
    # once resolved, flying the plan keeps the predictions free of collisions
    assert all(s == "clear" for s in statuses[1:]), statuses


@pytest.mark.parametrize("case", ["cross", "table1", "ring4"])
def test_draft_chord_tangent_qp_is_verified_and_rejected_when_it_fails(case):
    det, st, t = {"cross": lambda: two_crossing() + (0.0,), "table1": lambda: table1() + (3.0,),
                  "ring4": lambda: ring(4) + (0.0,)}[case]()
    res = plan(det, st, t, cfg(stay_model="chord_tangent"))
    assert res.status == "ok", res.message
    # the draft's linearisation lets its stay times drift from the flown speeds: the answer is
    # caught by the exact check and the tree's schedule is returned instead
    assert "failed verification" in res.message and "by the tree profile" in res.message
    assert exact_order_violations(det, st, res, 1.0, t) == []
    exact = plan(det, st, t, CFG)
    assert "by the qp profile" in exact.message
    assert exact.cost <= res.cost


def test_head_on_seen_through_a_short_horizon_stays_infeasible():
    # 35 s of prediction at 20 m/s show 700 m of each 1200 m path: the zone is cut by the horizon
    specs = [dict(id="A", start=(-600, 0), goal=(600, 0), v=20.0), dict(id="B", start=(600, 0), goal=(-600, 0), v=20.0)]
    det, st = straight_encounter(specs, horizon_s=35.0)
    assert det.has_collision
    res = plan(det, st, 0.0, CFG)
    assert res.status == "infeasible"
    assert "beyond its prediction horizon" in res.message or "relaxation" in res.message
    # read literally, the horizon's edge looks like an exit and the head-on looks resolvable
    lit = plan(det, st, 0.0, cfg(truncated="sequence_end"))
    prob = build_problem(det, st, 0.0, CFG)
    assert any(p.open_exit for z in prob.zones for p in z.passages)
    assert lit.status == "ok"  # which is why "strict" is the default


def test_a_head_on_pair_is_left_out_and_every_other_pair_ordered():
    # A and B head-on on one line, C crossing it where they meet: one zone that no order fits
    specs = [dict(id="A", start=(-600, 0), goal=(600, 0), v=20.0), dict(id="B", start=(600, 0), goal=(-600, 0), v=20.0),
             dict(id="C", start=(0, -600), goal=(0, 600), v=20.0)]
    det, st = straight_encounter(specs, horizon_s=40.0)
    assert len(det.zones) == 1
    res = plan(det, st, 0.0, CFG)
    assert res.status == "infeasible"
    assert res.left_out == (("A", "B"),) and res.orders_verified
    assert "head-on pair(s) A-B left out" in res.message
    assert set(res.orders[det.zones[0].zone_id]) == {"A", "B", "C"}
    bad = [b for b in exact_order_violations(det, st, res, 1.0) if {b[1], b[2]} != {"A", "B"}]
    assert bad == []  # C is kept apart from both
    # without the partial answer (config.partial False) nobody is ordered
    assert plan(det, st, 0.0, cfg(partial=False)).left_out == ()


def test_a_crossing_cut_by_the_horizon_is_ordered_now():
    # both reach the crossing at 30 s, where their predictions end: neither exit is known
    specs = [dict(id="A", start=(-450, 0), goal=(450, 0), v=15.0, v_max=25.0),
             dict(id="B", start=(0, -450), goal=(0, 450), v=15.0, v_max=25.0)]
    det, st = straight_encounter(specs, horizon_s=30.0)
    assert det.has_collision
    assert all(p.open_exit for z in build_problem(det, st, 0.0, cfg(truncated="strict")).zones for p in z.passages)
    # a crossing is not a head-on: the sequence's end is its exit, one passes first now, the
    # other yields over the whole predicted span (the next periods see the rest of the zone)
    res = plan(det, st, 0.0, CFG)
    assert res.status == "ok", res.message
    assert exact_order_violations(det, st, res, 1.0) == []
    assert not any(p.open_exit for z in build_problem(det, st, 0.0, CFG).zones for p in z.passages)
    # read strictly, both must pass last: no order
    assert plan(det, st, 0.0, cfg(truncated="strict")).status == "infeasible"


def intruder_across_parallel_lanes(v=25.0, spread_m=35.0):
    """scenarios/noncoop_intruder.toml: A and B on parallel paths 150 m apart, a non-cooperative
    intruder at 22 m/s crossing both. With 35 m spreads the intruder's two conflicts overlap, so
    the detector merges them into one zone of three vehicles; A and B never conflict. The cells
    are whole cubes (the geometry was laid out for them; with the path's boxes the intruder's
    zones with A and B are shorter and B passes it without a collision)."""
    specs = [
        dict(id="A", start=(-600, 0), goal=(600, 0), v=v, v_ref=v, v_max=35.0),
        dict(id="B", start=(-736, 150), goal=(600, 150), v=v, v_ref=v, v_max=35.0),
        dict(id="INTRUDER", start=(0, -660), goal=(0, 900), v=22.0, v_min=22.0, v_max=22.0, coop=False),
    ]
    det, st = straight_encounter(specs, horizon_s=70.0, spread_m=spread_m, boxes="cells")
    return specs, det, st


def test_only_directly_conflicting_pairs_are_ordered():
    specs, det, st = intruder_across_parallel_lanes()
    (z,) = det.zones
    assert z.vehicles == ("A", "B", "INTRUDER")
    assert z.pairs == (("A", "INTRUDER"), ("B", "INTRUDER"))
    assert {(c.a, c.b) for c in det.collisions} == {("A", "INTRUDER"), ("B", "INTRUDER")}
    res = plan(det, st, 0.0, CFG)
    assert res.status == "ok", res.message
    assert exact_order_violations(det, st, res, 1.0) == []
    # the draft's reading (every vehicle of a merged zone passes it alone, whole ranges) has no
    # answer here
    merged = Detection(det.sequences, tuple(replace(zz, pairs=(), pair_visits=()) for zz in det.zones),
                       det.collisions, det.roles)
    assert plan(merged, st, 0.0, cfg(pieces=False)).status == "infeasible"
    # flying the plan: no collision is predicted any more, and the predicted means keep every
    # pair apart by the spreads plus sigma_safe (the pairwise guarantee, in metres)
    trajs = predict_with_profiles(specs, res.profiles, st, 0.0, horizon_s=70.0, spread_m=35.0)
    det1 = detect(trajs, 10.0, 2, mode="paper", time_margin_s=1.0)
    assert not det1.has_collision, det1.collisions
    from test_detect import min_distance_check
    for pair, (d, _) in min_distance_check(trajs).items():
        assert d >= 35.0 + 35.0 + 20.0, (pair, d)


def test_a_plan_that_still_verifies_is_kept_unchanged():
    det, st = table1()
    res = plan(det, st, 3.0, CFG)
    assert res.status == "ok" and "kept" not in res.message
    # the same problem again, the plan being flown: it verifies, so it comes back unchanged
    again = plan(det, st, 3.0, CFG, current=res.profiles)
    assert again.status == "ok" and "kept unchanged" in again.message, again.message
    assert all(again.profiles[v] is res.profiles[v] for v in res.profiles)
    assert again.orders == res.orders
    assert exact_order_violations(det, st, again, 1.0) == []
    # flown from a speed 1 m/s off the plan, the join to the plan is what is checked
    st_off = {v: VehicleState(s.vehicle, s.s_m, s.v_mps + 0.5, s.v_min, s.v_max, s.a_max, s.v_ref, s.path_m,
                              s.cooperative, s.wind_along_mps) for v, s in st.items()}
    off = plan(det, st_off, 3.0, CFG, current=res.profiles)
    assert off.status == "ok" and "kept unchanged" in off.message, off.message
    from testbed.plan.verify import joined_profile, verify
    prob = build_problem(det, st_off, 3.0, CFG)
    joined = {v: joined_profile(res.profiles[v], st_off[v].s_m, st_off[v].v_mps, st_off[v].a_max,
                                st_off[v].wind_along_mps) for v in prob.vehicles}
    assert all(abs(float(joined[v].speed_at(st_off[v].s_m)) - st_off[v].v_mps) < 1e-9 for v in joined)
    assert verify(prob, joined, off.orders, st_off) == []
    assert verify(prob, res.profiles, off.orders, st_off) != []  # unjoined, it starts 0.5 m/s off
    # a plan that no longer resolves the collision (the nominal speeds) is replaced
    nominal = {v: SpeedProfile.constant(15.0) for v in res.profiles}
    new = plan(det, st, 3.0, CFG, current=nominal)
    assert new.status == "ok" and "kept" not in new.message
    assert plan(det, st, 3.0, cfg(keep=False), current=res.profiles).message == res.message


def test_fallback_yields_to_an_obstacle_it_cannot_beat():
    # A reaches the zone first even at 20 m/s, but cannot leave it before N enters (20 s), not
    # even at 30 m/s, nor wait until N has left (40 s): infeasible. Racing N would be the worst
    # best effort; the fallback puts A behind N and slows it down as much as it can.
    z = hand_zone(0, [("A", 450, 550, 22.5, 27.5), ("N", 100, 900, 20.0, 40.0)])
    det = hand_detection([z])
    st = {
        "A": VehicleState("A", 0.0, 20.0, 15.0, 30.0, 2.0, 20.0, 1000.0),
        "N": VehicleState("N", 0.0, 20.0, 20.0, 20.0, 2.0, 20.0, 1000.0, cooperative=False),
    }
    res = plan(det, st, 0.0, CFG)
    assert res.status == "infeasible"
    assert res.orders[0] == ("N", "A")
    assert float(res.profiles["A"].speed_at(450.0)) == pytest.approx(15.0, abs=1e-6)
    assert check_limits(res.profiles["A"], 0.0, 1000.0, 15.0, 30.0, 2.0, v_now=20.0) == []


def test_zones_without_any_order_leave_the_others_resolved():
    # zone 1 (A and an obstacle occupying it from 5 s to 120 s) has no order at all; zone 0 (A and
    # B crossing) does: the answer is "infeasible", with profiles that resolve zone 0
    za = hand_zone(0, [("A", 450, 550, 22.5, 27.5), ("B", 450, 550, 22.5, 27.5)])
    zn = hand_zone(1, [("A", 800, 900, 40.0, 45.0), ("N", 100, 900, 5.0, 120.0)])
    det = hand_detection([za, zn])
    st = {vid: VehicleState(vid, 0.0, 20.0, 15.0, 30.0, 2.0, 20.0, 1000.0) for vid in "AB"}
    st["N"] = VehicleState("N", 0.0, 20.0, 20.0, 20.0, 2.0, 20.0, 1000.0, cooperative=False)
    res = plan(det, st, 0.0, CFG)
    assert res.status == "infeasible"
    assert "zone(s) 1 cannot be ordered" in res.message, res.message
    assert set(res.orders) == {0}
    assert exact_order_violations(det, st, res, 1.0) == []
    # flying that answer, the next call keeps it unchanged (still infeasible: zone 1 stands)
    again = plan(det, st, 0.0, CFG, current=res.profiles)
    assert again.status == "infeasible" and "kept unchanged" in again.message, again.message
    assert all(again.profiles[v] is res.profiles[v] for v in res.profiles)
    # without it, the fallback: zone 0 is not resolved
    fb = plan(det, st, 0.0, cfg(partial=False))
    assert fb.status == "infeasible" and "cannot be ordered" not in fb.message
    assert exact_order_violations(det, st, replace(fb, orders={0: fb.orders[0]}), 1.0) != []


def test_extended_trajectory_follows_the_path_to_its_end():
    from testbed.guidance import path_geometry
    from testbed.plan.detect import extend_trajectory

    geom = path_geometry(np.array([[0.0, 0.0, 100.0], [600.0, 0.0, 100.0], [600.0, 400.0, 100.0]]))
    t = np.arange(0.0, 10.0 + 1e-9, 1.0)
    s = 20.0 * t
    tr = Trajectory("A", t, geom.point_at(s), s, 5.0 + t, 15.0, 30.0)
    ex = extend_trajectory(tr, geom.point_at, geom.length_m)
    assert np.array_equal(ex.t[: t.size], t) and np.array_equal(ex.pos[: t.size], tr.pos)
    assert ex.s[-1] == pytest.approx(1000.0) and ex.t[-1] == pytest.approx(10.0 + 800.0 / 20.0)
    assert np.allclose(np.diff(ex.s[t.size - 1:]), 20.0 * np.diff(ex.t[t.size - 1:]))
    assert np.allclose(ex.pos[t.size:], geom.point_at(ex.s[t.size:]))  # on the path, round the corner
    assert np.all(ex.spread_m[t.size:] == 15.0)
    short = extend_trajectory(tr, geom.point_at, geom.length_m, max_extra_s=5.0)
    assert short.t[-1] == pytest.approx(15.0) and short.s[-1] == pytest.approx(300.0)
    assert extend_trajectory(ex, geom.point_at, geom.length_m) is ex


def test_head_on_extended_along_the_paths_has_no_open_exit():
    # the short-horizon head-on again, continued along the known paths: the zone has a known exit
    # for both, and it is infeasible because no order fits, not because of the horizon
    from testbed.guidance import path_geometry
    from testbed.plan.detect import extend_trajectory

    specs = [dict(id="A", start=(-600, 0), goal=(600, 0), v=20.0), dict(id="B", start=(600, 0), goal=(-600, 0), v=20.0)]
    det, st = straight_encounter(specs, horizon_s=35.0)
    trajs = []
    for sp in specs:
        geom = path_geometry(np.array([[*sp["start"], 100.0], [*sp["goal"], 100.0]]))
        seq = det.sequences[sp["id"]]
        t = np.arange(0.0, 35.0 + 1e-9, 1.0)
        s = 20.0 * t
        tr = Trajectory(sp["id"], t, geom.point_at(s), s, np.full(t.size, 10.0), 15.0, 40.0)
        trajs.append(extend_trajectory(tr, geom.point_at, geom.length_m))
    det_x = detect(trajs, 10.0, 2, mode="paper", time_margin_s=1.0)
    prob = build_problem(det_x, st, 0.0, CFG)
    assert prob.zones and not any(p.open_exit for z in prob.zones for p in z.passages)
    res = plan(det_x, st, 0.0, CFG)
    assert res.status == "infeasible" and "relaxation" in res.message


def test_obstacles_colliding_with_each_other_are_reported_not_planned():
    # two obstacles collide (nothing can be done), two others pass one zone in turn: no
    # cooperative vehicle is involved at all; the answer names the colliding zone
    z0 = hand_zone(0, [("N1", 100, 300, 5.0, 15.0), ("N2", 100, 300, 6.0, 16.0)])
    z1 = hand_zone(1, [("N3", 400, 500, 20.0, 25.0), ("N4", 400, 500, 30.0, 35.0)], collision=False)
    det = hand_detection([z0, z1])
    det = Detection(det.sequences, det.zones, det.collisions, {v: "noncooperative" for v in ("N1", "N2", "N3", "N4")})
    st = {"A": VehicleState("A", 0.0, 20.0, 15.0, 30.0, 2.0, 20.0, 1000.0)}
    res = plan(det, st, 0.0, CFG)
    assert res.status == "infeasible" and "zone(s) 0 cannot be ordered" in res.message, res.message
    assert set(res.profiles) == {"A"}


def test_a_kept_plan_gives_way_to_a_much_cheaper_one():
    from testbed.plan.paper import KEEP_GAIN_ABS_S2, KEEP_GAIN_REL
    from testbed.plan.verify import exact_cost, keep_current

    det, st = table1()
    res = plan(det, st, 3.0, CFG)
    # a plan that also resolves the collision, within the limits, but costs far more: UAV1 ramps
    # up to its maximum speed over 600 m, UAV2 stays at its minimum
    s0 = st["UAV1"].s_m
    crude = {"UAV1": SpeedProfile(np.array([s0, s0 + 600.0]), np.array([15.0, 40.0])),
             "UAV2": SpeedProfile.constant(15.0), "UAV3": res.profiles["UAV3"]}
    prob = build_problem(det, st, 3.0, CFG)
    assert keep_current(prob, st, crude) is not None  # it verifies
    assert res.cost < KEEP_GAIN_REL * exact_cost(prob, crude) - KEEP_GAIN_ABS_S2
    new = plan(det, st, 3.0, CFG, current=crude)
    assert "kept" not in new.message and new.cost == pytest.approx(res.cost)
    # the plan itself is kept (a new one would cost the same), and its J is reported
    again = plan(det, st, 3.0, CFG, current=res.profiles)
    assert "kept unchanged" in again.message and again.cost == pytest.approx(res.cost, rel=1e-3)


def test_fallback_in_trail_keeps_the_follower_behind_and_slowing():
    # FAST 100 m behind SLOW on one path, both already inside their zone (arrival 0 for both):
    # in-trail following has no order (the zone model), and the fallback must not let the id
    # break the tie ("FAST" < "SLOW") and speed the follower up into the leader
    for gap, inside in ((30.0, True), (100.0, False)):
        specs = [dict(id="SLOW", start=(-700, 0), goal=(700, 0), s=gap, v=22.0, v_ref=22.0, v_min=22.0, v_max=26.0),
                 dict(id="FAST", start=(-700, 0), goal=(700, 0), s=0.0, v=30.0, v_ref=30.0, v_min=15.0, v_max=38.0)]
        det, st = straight_encounter(specs, horizon_s=30.0)
        res = plan(det, st, 0.0, CFG)
        assert res.status == "infeasible"
        prob = build_problem(det, st, 0.0, CFG)
        assert all(p.k_in == 0 for z in prob.zones for p in z.passages) == inside
        assert all(o.index("SLOW") < o.index("FAST") for o in res.orders.values())
        # it falls back and stays slow through the shared stretch; it does not close in again
        v = res.profiles["FAST"].speed_at(np.array([0.0, 100.0, 300.0, 500.0]))
        assert v[1] < 30.0 and v[2] < v[1] and v[3] <= v[2] + 1e-9, v
        assert check_limits(res.profiles["FAST"], 0.0, 1400.0, 15.0, 38.0, 2.0, v_now=30.0) == []
