"""The planner's time budget (PlannerConfig.max_time_s, plan/deadline.py) on a fake clock.

Every clock here is a `TickClock`: each reading advances it by a fixed tick, so a call's "time" is
the number of times it looked at the clock, and every test is deterministic. A call must return
within its budget plus a few readings (each phase reads the clock before work that grows with the
problem), and must never answer "ok" for profiles it did not verify. The tick is 10 s of fake time
so that OSQP, which times itself in wall time, is never the one that stops.
"""

from __future__ import annotations

import math

import pytest

from test_plan import CFG, cfg, exact_order_violations, straight_encounter, two_crossing
from testbed.plan.deadline import QP_SHARE, BudgetReached, Deadline
from testbed.plan.fallback import infeasible_result, nominal_profiles
from testbed.plan.kinematics import check_limits
from testbed.plan.paper import qp_and_verify
from testbed.plan.planner import plan
from testbed.plan.problem import build_problem
from testbed.plan.qp import solve_qp
from testbed.plan.search import search
from testbed.profile import SpeedProfile

TICK_S = 10.0
SLACK_READS = 3
"""A call may read the clock this many times after its budget has passed (the reading that finds
it passed, and the first reading of a later phase that has nothing left)."""


class TickClock:
    """A fake monotonic clock: every reading advances it by `tick` seconds and is counted."""

    def __init__(self, tick: float = TICK_S, start: float = 0.0):
        self.t = start
        self.tick = tick
        self.reads = 0

    def __call__(self) -> float:
        self.t += self.tick
        self.reads += 1
        return self.t


def lanes(n: int, gap_m: float = 200.0, v: float = 25.0, lead_m: float = 400.0, t_now: float = 8.0):
    """n eastbound and n northbound lanes gap_m apart, predicted at t_now over 60 s: the n diagonal
    crossings collide. Returns (detection, states, the constant profiles being flown, t_now)."""
    half = gap_m * (n - 1) / 2 + lead_m
    specs = []
    for i in range(n):
        c = -gap_m * (n - 1) / 2 + gap_m * i
        specs.append(dict(id=f"E{i:02d}", start=(-half, c), goal=(half, c), v=v, s=v * t_now))
        specs.append(dict(id=f"N{i:02d}", start=(c, -half), goal=(c, half), v=v, s=v * t_now))
    det, states = straight_encounter(specs, t_now=t_now, horizon_s=60.0, spread_m=5.0)
    current = {vid: SpeedProfile.constant(st.v_ref) for vid, st in states.items()}
    return det, states, current, t_now


def within_limits(res, states) -> bool:
    return all(not check_limits(p, states[v].s_m, states[v].path_m, states[v].v_min, states[v].v_max, states[v].a_max,
                                states[v].wind_along_mps)
               for v, p in res.profiles.items())


def same_answer(a, b) -> bool:
    return (a.status, a.orders, a.message, a.nodes, a.budget_phase) == (b.status, b.orders, b.message, b.nodes,
                                                                       b.budget_phase) and \
        (a.cost == b.cost or (math.isnan(a.cost) and math.isnan(b.cost))) and \
        sorted(a.profiles) == sorted(b.profiles) and \
        all(a.profiles[v].s_m.tobytes() == b.profiles[v].s_m.tobytes()
            and a.profiles[v].v_mps.tobytes() == b.profiles[v].v_mps.tobytes() for v in a.profiles)


@pytest.fixture(scope="module")
def small():
    return lanes(3)


def test_a_large_problem_with_a_tiny_budget_returns_within_it():
    det, states, current, t_now = lanes(8)  # 16 UAVs, 64 crossings in view
    budget_reads = 20
    clock = TickClock()
    res = plan(det, states, t_now, cfg(max_time_s=budget_reads * TICK_S), current=current, clock=clock)
    assert clock.reads <= budget_reads + SLACK_READS
    assert res.status == "infeasible" and res.budget_phase is not None
    assert f"time budget reached in {res.budget_phase}" in res.message
    assert sorted(res.profiles) == sorted(states) and within_limits(res, states)


def test_every_budget_returns_within_it_and_says_ok_only_when_verified(small):
    det, states, current, t_now = small
    clock = TickClock()
    unlimited = plan(det, states, t_now, cfg(max_time_s=1e9), current=current, clock=clock)
    assert unlimited.status == "ok" and unlimited.budget_phase is None
    phases = set()
    for k in range(0, 2 * clock.reads, 5):
        clock = TickClock()
        res = plan(det, states, t_now, cfg(max_time_s=(k + 0.5) * TICK_S), current=current, clock=clock)
        assert clock.reads <= k + 1 + SLACK_READS, k
        assert within_limits(res, states), k
        phases.add(res.budget_phase)
        if res.budget_phase is None:
            assert same_answer(res, unlimited), k
        else:
            assert f"time budget reached in {res.budget_phase}" in res.message, k
        if res.status == "ok":
            assert not exact_order_violations(det, states, res, CFG.margin_s, t_now), k
    assert {"problem", "keep", "search", None} <= phases


def test_a_budget_that_is_not_reached_changes_nothing(small):
    det, states, current, t_now = small
    never = plan(det, states, t_now, cfg(max_time_s=math.inf), current=current)
    ticking = plan(det, states, t_now, cfg(max_time_s=1e9), current=current, clock=TickClock())
    assert never.budget_phase is None and same_answer(never, ticking)


def _call_deadline(clock: TickClock, budget_reads: float) -> Deadline:
    return Deadline.after(budget_reads * clock.tick, clock)


def test_a_qp_out_of_time_leaves_the_tree_schedule_verified(small):
    det, states, current, t_now = small
    problem = build_problem(det, states, t_now, CFG)
    tree = search(problem, max_nodes=CFG.max_nodes, max_time_s=CFG.max_time_s, best_effort=False)
    assert tree.feasible
    clock = TickClock()
    deadline = _call_deadline(clock, 1000)
    clock.t = deadline.start_s + QP_SHARE * deadline.budget_s  # the QP's share is used up, not the rest
    found = qp_and_verify(problem, tree, states, current, None, CFG.stay_model, deadline)
    assert found.ok and found.budget_phase == "qp"
    assert "time budget reached in qp" in found.message and "resolved by the tree profile" in found.message


def test_a_verification_cut_short_is_not_ok(small):
    det, states, current, t_now = small
    problem = build_problem(det, states, t_now, CFG)
    tree = search(problem, max_nodes=CFG.max_nodes, max_time_s=CFG.max_time_s, best_effort=False)
    counting = TickClock()
    solve_qp(problem, tree.orders, tree.p, None, CFG.stay_model, _call_deadline(counting, 1e6))
    qp_reads = counting.reads - 1
    counting = TickClock()
    assert qp_and_verify(problem, tree, states, current, None, CFG.stay_model, _call_deadline(counting, 1e6)).ok
    # the QP's share holds its readings, the whole budget not the verification's
    budget = (qp_reads + 1.5) / QP_SHARE
    assert budget < counting.reads - 1
    clock = TickClock()
    found = qp_and_verify(problem, tree, states, current, None, CFG.stay_model, _call_deadline(clock, budget))
    assert not found.ok and found.budget_phase == "verify" and "before the qp profile was verified" in found.message
    assert clock.reads <= budget + 1 + SLACK_READS
    res = plan(det, states, t_now, cfg(max_time_s=budget * TICK_S), current=current, clock=TickClock())
    assert res.status != "ok" or not exact_order_violations(det, states, res, CFG.margin_s, t_now)


def test_a_fallback_out_of_time_flies_the_profiles_being_flown(small):
    det, states, current, t_now = small
    problem = build_problem(det, states, t_now, CFG)
    clock = TickClock()
    deadline = _call_deadline(clock, 3)
    res = infeasible_result(problem, det, states, current, "infeasible: test", 0, "paper", deadline, "search")
    assert res.status == "infeasible" and res.budget_phase == "search"
    assert "time budget reached in fallback" in res.message and "flying the profiles being flown" in res.message
    assert all(res.profiles[v] is p for v, p in nominal_profiles(states, current).items())
    assert clock.reads <= 3 + SLACK_READS


def test_the_search_stops_at_its_deadline_and_says_so(small):
    det, states, current, t_now = small
    problem = build_problem(det, states, t_now, CFG)
    clock = TickClock()
    tree = search(problem, max_nodes=CFG.max_nodes, max_time_s=CFG.max_time_s,
                  deadline=_call_deadline(clock, 4).for_phase("search"))
    assert not tree.feasible and tree.exhausted and tree.budget_reached and tree.p == {}
    assert "time budget reached in search" in tree.message and clock.reads <= 4 + SLACK_READS


@pytest.mark.parametrize("budget_reads", [0, 3, 12])
def test_fcfs_keeps_the_budget_too(budget_reads):
    det, states = two_crossing()
    clock = TickClock()
    res = plan(det, states, 0.0, cfg(resolver="fcfs", max_time_s=(budget_reads + 0.5) * TICK_S), clock=clock)
    assert clock.reads <= budget_reads + 1 + SLACK_READS
    assert res.resolver == "fcfs" and res.status in ("ok", "infeasible")
    if res.budget_phase is not None:
        assert res.status == "infeasible" and "time budget reached" in res.message


def test_a_deadline_is_a_value_read_on_its_own_clock():
    clock = TickClock(tick=1.0)
    d = Deadline.after(10.0, clock)
    assert (d.start_s, d.end_s, d.phase) == (1.0, 11.0, "problem")
    qp = d.for_phase("qp", QP_SHARE)
    assert (qp.end_s, qp.phase, qp.budget_s) == (9.0, "qp", 10.0)
    assert d.for_phase("verify").end_s == 11.0 and d.for_phase("verify", 2.0).end_s == 11.0
    clock.t = 20.0
    with pytest.raises(BudgetReached, match=r"time budget reached in qp \(max_time_s = 10 s\)") as info:
        qp.check()
    assert info.value.phase == "qp"
    never = Deadline.never()
    reads = clock.reads
    never.check()
    assert never.remaining_s() == math.inf and not never.passed() and clock.reads == reads
    assert Deadline.after(math.inf, clock).end_s == math.inf and clock.reads == reads
