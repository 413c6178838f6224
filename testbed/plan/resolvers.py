"""Resolvers behind one interface, so that the paper's method can be compared on identical runs.

Every resolver is called as fn(detection, states, t_now, config, current, qp_solver) (`Resolver`)
and returns a PlanResult (statuses in planner.py); the registry's names are the choices of
testbed.config.ResolverName:

- "paper" (default): paper.resolve_paper, search tree + QP.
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
from typing import Optional

from testbed.config import PlannerConfig, ResolverName, choices
from testbed.errors import InputError
from testbed.plan.fallback import clear_result, infeasible_result, nominal_profiles, profiles_from_model
from testbed.plan.paper import resolve_paper
from testbed.plan.problem import build_problem
from testbed.plan.qp import QPSolver
from testbed.plan.schedule import first_orders, schedule, schedule_cost
from testbed.plan.types import Detection, PlanResult, VehicleState
from testbed.plan.verify import verify
from testbed.profile import SpeedProfile

Resolver = Callable[
    [Detection, dict[str, VehicleState], float, PlannerConfig, Optional[dict[str, SpeedProfile]], Optional[QPSolver]],
    PlanResult,
]
"""fn(detection, states, t_now, config, current, qp_solver) -> PlanResult: a resolver uses the
fields of config that concern it (the paper resolver all of them, fcfs margin_s and the
problem's segmentation, none nothing) and ignores qp_solver unless it solves a QP."""


def resolve_none(detection: Detection, states: dict[str, VehicleState], t_now: float, config: PlannerConfig,
                 current: dict[str, SpeedProfile] | None, qp_solver: QPSolver | None) -> PlanResult:
    """Change nothing; report whether a collision stands ("clear" / "unresolved")."""
    if not detection.has_collision:
        return clear_result(states, current, "no collision", "none")
    c = detection.collisions[0]
    msg = f"{len(detection.collisions)} collision(s) left unresolved, first in zone {c.zone_id}: {c.a}, {c.b}"
    return PlanResult(status="unresolved", profiles=nominal_profiles(states, current), message=msg, resolver="none")


def resolve_fcfs(detection: Detection, states: dict[str, VehicleState], t_now: float, config: PlannerConfig,
                 current: dict[str, SpeedProfile] | None, qp_solver: QPSolver | None) -> PlanResult:
    """First come, first served at the nominal speed (module docstring); one schedule, no search
    budget, no QP."""
    if not detection.has_collision:
        return clear_result(states, current, "no collision", "fcfs")
    problem = build_problem(detection, states, t_now, config)
    if not problem.zones:
        return clear_result(states, current, "every collision is behind the vehicles", "fcfs")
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
    return PlanResult(status="ok", profiles=profiles, orders=dict(orders), cost=cost,
                      message=f"first come, first served, J = {cost:.4g} s^2", nodes=1, resolver="fcfs")


RESOLVERS: dict[ResolverName, Resolver] = {
    "paper": resolve_paper,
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
