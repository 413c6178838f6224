"""Resolvers behind one interface, so that the paper's method can be compared on identical runs.

Every resolver is called as fn(detection, states, t_now, config, current, qp_solver, deadline)
(`Resolver`; deadline: the call's time budget, plan/deadline.py, or None: config.max_time_s from
the call) and returns a PlanResult (statuses in planner.py); the registry's names are the choices
of testbed.config.ResolverName:

- "paper" (default): paper.resolve_paper, search tree + QP.
- "draft": the paper resolver with the draft's choices as written: one constraint over each pair's
  whole zone ranges (PlannerConfig.pieces = False), the chord/tangent stay model of the QP and the
  tree's first orders by estimated arrival at maximum speed (commit = False), and a zone cut by
  the horizon read strictly (truncated = "strict": the vehicle whose exit is not predicted passes
  last). The closed loop also flies it as the draft does (speed hold, the draft's spread, no prediction
  past the horizon: testbed/run/draft.py); called directly, only the planner's choices apply.
- "fcfs": first come, first served. Each zone's order is the predicted order of arrival (the
  detection's entry times, i.e. under the plan being flown); every vehicle keeps its nominal
  speed v_ref and the one arriving later slows down (as late and as little as possible, the
  tree's yield rule) to enter after the earlier one has left with the margin. No reordering and
  no QP. "ok" after verification; "infeasible" (with the planner's fallback) when a yield is not
  possible within the limits. Its schedule stops at deadline.SEARCH_SHARE of the time budget.
- "none": never changes a speed: returns the profiles being flown (or nominal), with status
  "clear" when there is no collision and "unresolved" when there is one, so the loop knows a
  collision stands and nothing was done about it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Optional

from testbed.config import PlannerConfig, ResolverName, choices
from testbed.errors import InputError
from testbed.plan.deadline import SEARCH_SHARE, BudgetReached, Deadline
from testbed.plan.fallback import budget_result, clear_result, infeasible_result, nominal_profiles, profiles_from_model
from testbed.plan.paper import resolve_paper
from testbed.plan.problem import build_problem
from testbed.plan.qp import QPSolver
from testbed.plan.schedule import first_orders, schedule, schedule_cost
from testbed.plan.types import Detection, PlanResult, VehicleState
from testbed.plan.verify import verify
from testbed.profile import SpeedProfile

Resolver = Callable[
    [Detection, dict[str, VehicleState], float, PlannerConfig, Optional[dict[str, SpeedProfile]], Optional[QPSolver],
     Optional[Deadline]],
    PlanResult,
]
"""fn(detection, states, t_now, config, current, qp_solver, deadline) -> PlanResult: a resolver
uses the fields of config that concern it (the paper resolver all of them, fcfs margin_s,
max_time_s and the problem's segmentation, none nothing), ignores qp_solver unless it solves a QP
and keeps within the deadline (plan/deadline.py)."""


def resolve_none(detection: Detection, states: dict[str, VehicleState], t_now: float, config: PlannerConfig,
                 current: dict[str, SpeedProfile] | None, qp_solver: QPSolver | None,
                 deadline: Deadline | None = None) -> PlanResult:
    """Change nothing; report whether a collision stands ("clear" / "unresolved")."""
    if not detection.has_collision:
        return clear_result(states, current, "no collision", "none")
    c = detection.collisions[0]
    msg = f"{len(detection.collisions)} collision(s) left unresolved, first in zone {c.zone_id}: {c.a}, {c.b}"
    return PlanResult(status="unresolved", profiles=nominal_profiles(states, current), message=msg, resolver="none")


def resolve_fcfs(detection: Detection, states: dict[str, VehicleState], t_now: float, config: PlannerConfig,
                 current: dict[str, SpeedProfile] | None, qp_solver: QPSolver | None,
                 deadline: Deadline | None = None) -> PlanResult:
    """First come, first served at the nominal speed (module docstring); one schedule, no QP,
    within the time budget (a call that reaches it answers as fallback.infeasible_result or
    fallback.budget_result do)."""
    deadline = deadline or Deadline.after(config.max_time_s)
    if not detection.has_collision:
        return clear_result(states, current, "no collision", "fcfs")
    try:
        problem = build_problem(detection, states, t_now, config, deadline.for_phase("problem"))
    except BudgetReached as reached:
        return budget_result(states, current, f"infeasible (fcfs): {reached}", 0, "fcfs", reached.phase)
    if not problem.zones:
        return clear_result(states, current, "every collision is behind the vehicles", "fcfs")
    zones = {z.zone_id: z for z in detection.zones}
    arrivals = {
        zp.zone_id: {p.vehicle: zones[zp.zone_id].visit(p.vehicle).t_in - t_now for p in zp.passages}
        for zp in problem.zones
    }
    orders = first_orders(problem, arrivals)
    try:
        sc = schedule(problem, orders, base="nominal", deadline=deadline.for_phase("search", SEARCH_SHARE))
    except BudgetReached as reached:
        return infeasible_result(problem, detection, states, current, f"infeasible (fcfs): {reached}", 1, "fcfs",
                                 deadline, reached.phase)
    if sc.failure is not None:
        f = sc.failure
        msg = f"infeasible (fcfs): zone {f.zone_id}, vehicles {', '.join(f.vehicles)}: {f.reason}"
        return infeasible_result(problem, detection, states, current, msg, 1, "fcfs", deadline)
    check = deadline.for_phase("verify")
    try:
        profiles = profiles_from_model(problem, sc.p, states, current, check)
        bad = verify(problem, profiles, orders, states, deadline=check)
    except BudgetReached as reached:
        return budget_result(states, current, f"infeasible (fcfs): {reached} before the schedule was verified", 1,
                             "fcfs", reached.phase)
    if bad:
        return infeasible_result(problem, detection, states, current, f"verification failed: {bad[0]}", 1, "fcfs",
                                 deadline)
    cost = schedule_cost(problem, sc.p)
    return PlanResult(status="ok", profiles=profiles, orders=dict(orders), cost=cost,
                      message=f"first come, first served, J = {cost:.4g} s^2", nodes=1, resolver="fcfs")


def resolve_draft(detection: Detection, states: dict[str, VehicleState], t_now: float, config: PlannerConfig,
                  current: dict[str, SpeedProfile] | None, qp_solver: QPSolver | None,
                  deadline: Deadline | None = None) -> PlanResult:
    """The paper resolver with whole zone ranges and the chord/tangent QP (module docstring)."""
    draft = replace(config, pieces=False, stay_model="chord_tangent", commit=False, truncated="strict")
    return replace(resolve_paper(detection, states, t_now, draft, current, qp_solver, deadline), resolver="draft")


RESOLVERS: dict[ResolverName, Resolver] = {
    "paper": resolve_paper,
    "draft": resolve_draft,
    "fcfs": resolve_fcfs,
    "none": resolve_none,
}


def get_resolver(name: str) -> Resolver:
    """The resolver called `name`.

    Raises:
        InputError: an unknown name (key "planner.resolver"), naming the known ones.
    """
    try:
        return RESOLVERS[name]  # type: ignore[index]
    except KeyError:
        known = ", ".join(repr(c) for c in choices(ResolverName))
        raise InputError(f"expected one of {known}, got {name!r}", key="planner.resolver") from None
