"""Resolvers behind one interface, so that the paper's method can be compared on identical runs.

Every resolver is called as fn(detection, states, t_now, margin_s=..., max_nodes=...,
max_time_s=..., current=..., **kw) and returns a PlanResult (statuses in planner.py):

- "paper" (default): planner.resolve_paper, search tree + QP.
- "fcfs": first come, first served. Each zone's order is the predicted order of arrival (the
  detection's entry times, i.e. under the plan being flown); every vehicle keeps its nominal
  speed v_ref and the one arriving later slows down (as late and as little as possible, the
  tree's yield rule) to enter after the earlier one has left with the margin. No reordering and
  no QP. "ok" after verification; "infeasible" (with the planner's fallback) when a yield is not
  possible within the limits.
- "none": never changes a speed: returns the profiles being flown (or nominal), with status
  "clear" when there is no collision and "unresolved" when there is one, so the loop knows a
  collision stands and nothing was done about it.
"""

from __future__ import annotations

from collections.abc import Callable

from testbed.errors import InputError
from testbed.plan.planner import (
    DEFAULT_MARGIN_S,
    infeasible_result,
    nominal_profiles,
    profiles_from_model,
    resolve_paper,
    verify,
)
from testbed.plan.tree import build_problem, first_orders, schedule, schedule_cost
from testbed.plan.types import Detection, PlanResult, VehicleState
from testbed.profile import SpeedProfile


def resolve_none(detection: Detection, states: dict[str, VehicleState], t_now: float, margin_s: float = DEFAULT_MARGIN_S,
                 current: dict[str, SpeedProfile] | None = None, **_ignored) -> PlanResult:
    """Change nothing; report whether a collision stands ("clear" / "unresolved")."""
    profiles = nominal_profiles(states, current)
    if not detection.has_collision:
        return PlanResult("clear", profiles, {}, float("nan"), "no collision", 0, "none")
    c = detection.collisions[0]
    msg = f"{len(detection.collisions)} collision(s) left unresolved, first in zone {c.zone_id}: {c.a}, {c.b}"
    return PlanResult("unresolved", profiles, {}, float("nan"), msg, 0, "none")


def resolve_fcfs(detection: Detection, states: dict[str, VehicleState], t_now: float, margin_s: float = DEFAULT_MARGIN_S,
                 current: dict[str, SpeedProfile] | None = None, max_nodes: int = 0, max_time_s: float = 0.0,
                 **problem_kw) -> PlanResult:
    """First come, first served at the nominal speed (module docstring)."""
    del max_nodes, max_time_s
    for k in ("qp_solver", "stay_model", "keep", "partial"):  # options of the paper resolver
        problem_kw.pop(k, None)
    if not detection.has_collision:
        return PlanResult("clear", nominal_profiles(states, current), {}, float("nan"), "no collision", 0, "fcfs")
    problem = build_problem(detection, states, t_now, margin_s, **problem_kw)
    if not problem.zones:
        return PlanResult("clear", nominal_profiles(states, current), {}, float("nan"), "every collision is behind the vehicles", 0, "fcfs")
    zones = {z.zone_id: z for z in detection.zones}
    arrivals = {
        zp.zone_id: {p.vehicle: zones[zp.zone_id].visit(p.vehicle).t_in - t_now for p in zp.passages}
        for zp in problem.zones
    }
    orders = first_orders(problem, arrivals)
    sc = schedule(problem, orders, base="nominal")
    if sc.failure is not None:
        f = sc.failure
        msg = f"infeasible (fcfs): zone {f.zone_id}, vehicles {', '.join(f.vehicles)}: {f.reason}"
        return infeasible_result(problem, detection, states, current, msg, 1, "fcfs")
    profiles = profiles_from_model(problem, sc.p, states, current)
    bad = verify(problem, profiles, orders, states)
    if bad:
        return infeasible_result(problem, detection, states, current, f"verification failed: {bad[0]}", 1, "fcfs")
    cost = schedule_cost(problem, sc.p)
    return PlanResult("ok", profiles, dict(orders), cost, f"first come, first served, J = {cost:.4g} s^2", 1, "fcfs")


RESOLVERS: dict[str, Callable[..., PlanResult]] = {
    "paper": resolve_paper,
    "fcfs": resolve_fcfs,
    "none": resolve_none,
}


def get_resolver(name: str) -> Callable[..., PlanResult]:
    """The resolver called `name`; InputError naming the known ones otherwise."""
    try:
        return RESOLVERS[name]
    except KeyError:
        raise InputError(f"unknown resolver {name!r}; expected one of {', '.join(sorted(RESOLVERS))}", key="resolver") from None
