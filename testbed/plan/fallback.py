"""Answers without a resolved plan: the profiles being flown, and the fallback of an infeasible answer.

Fallback profiles (within speed and acceleration limits, checked): the direct vehicles (of a
collision) start from their maximum speed as in the tree, the others keep the profile they fly
(`current`, else v_ref); zones are ordered by arrival under those speeds, and each vehicle that
must yield slows down as much as its limits allow where it cannot yield enough. This keeps the
most room the limits allow in the failing zone without disturbing the vehicles that are not in a
collision, and does not throw away the plan being flown (an infeasible period between two
feasible ones, which the prediction noise produces in the closed loop, would otherwise undo a
resolved plan).

The fallback puts a vehicle that cannot clear a non-cooperative one even at its fastest behind it
(yield as much as possible rather than race it, `_yield_to_obstacles`), breaks ties of vehicles
already inside a zone by who is ahead on a shared path (`_ahead_first`), and a vehicle that
cannot yield enough stays as slow as it can through its range of the pair instead of speeding up
again after it (schedule.VehicleSchedule.yield_to, hold_to).

When the planner call's time budget passes before the fallback is built and checked
(plan/deadline.py), the answer is `budget_result`: "infeasible" with the profiles being flown,
unchanged (nothing new is claimed, and nothing unchecked is flown).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from testbed.config import ResolverName
from testbed.errors import InternalError
from testbed.plan.deadline import BudgetPhase, BudgetReached, Deadline
from testbed.plan.kinematics import model_to_profile
from testbed.plan.problem import Problem
from testbed.plan.schedule import (estimated_arrivals, fastest_times, first_orders, floors_from_profiles, flown_arrivals,
                                   schedule)
from testbed.plan.tolerances import TIME_EPS_S
from testbed.plan.types import Detection, PlanResult, VehicleState
from testbed.plan.verify import verify
from testbed.profile import SpeedProfile


def nominal_profiles(states: dict[str, VehicleState], current: dict[str, SpeedProfile] | None = None) -> dict[str, SpeedProfile]:
    """The profile being flown per cooperative vehicle: current[vid] if given, else constant v_ref."""
    current = current or {}
    return {
        vid: current.get(vid, SpeedProfile.constant(st.v_ref))
        for vid, st in sorted(states.items())
        if st.cooperative
    }


def profiles_from_model(problem: Problem, p: dict[str, np.ndarray], states: dict[str, VehicleState],
                        current: dict[str, SpeedProfile] | None = None,
                        deadline: Deadline | None = None) -> dict[str, SpeedProfile]:
    """Flown profiles of model slowness p ((K+1,) per vehicle); vehicles outside the problem keep
    their nominal profile. deadline: read per vehicle (BudgetReached once passed; None: no limit)."""
    deadline = deadline or Deadline.never()
    out = nominal_profiles(states, current)
    for vid, m in problem.vehicles.items():
        deadline.check()
        out[vid] = model_to_profile(m.s, p[vid], m.wind)
    return out


def clear_result(states: dict[str, VehicleState], current: dict[str, SpeedProfile] | None, message: str,
                 resolver: ResolverName) -> PlanResult:
    """The "clear" answer: nothing to resolve, the profiles being flown (`nominal_profiles`)."""
    return PlanResult(status="clear", profiles=nominal_profiles(states, current), message=message, resolver=resolver)


def fallback(problem: Problem, detection: Detection, states: dict[str, VehicleState],
             current: dict[str, SpeedProfile] | None = None,
             deadline: Deadline | None = None, commit: bool = False
             ) -> tuple[dict[str, SpeedProfile], dict[int, tuple[str, ...]]]:
    """The documented fallback of an infeasible answer (module docstring): (profiles, orders).

    The direct vehicles (those of a collision) start from their maximum speed, as in the tree,
    every other planned vehicle from the profile it flies (`current`, else v_ref); zones are
    ordered by the arrival under those speeds, and each vehicle that must yield slows down as
    much as its limits allow where it cannot yield enough (best effort, within all limits).
    With commit (PlannerConfig.commit) and a plan being flown, every vehicle starts from the
    profile it flies and the zones keep the order that plan flies (schedule.flown_arrivals): an
    infeasible period does not throw the committed order away for a race at maximum speed.

    Raises:
        BudgetReached: the deadline (None: no limit) passed first.
    """
    deadline = deadline or Deadline.never()
    problem = _whole_ranges(problem)
    direct = {c.a for c in detection.collisions} | {c.b for c in detection.collisions}
    committed = commit and bool(current)
    floors = floors_from_profiles(problem, current or {}, fast=set() if committed else direct)
    deadline.check()
    arrivals = flown_arrivals(problem, detection) if committed else estimated_arrivals(problem, floors)
    deadline.check()
    orders = _yield_to_obstacles(problem, _ahead_first(detection, arrivals, first_orders(problem, arrivals)))
    sc = schedule(problem, orders, base=floors, best_effort=True, deadline=deadline)
    return profiles_from_model(problem, sc.p, states, current, deadline), orders


def _whole_ranges(problem: Problem) -> Problem:
    """The problem with every in-trail pair's pieces folded back into its whole ranges: a yielding
    follower then stays as slow as it can through the whole shared stretch (hold_to) instead of
    speeding up again after the piece it could not clear, closing in on the leader."""
    zones = tuple(replace(z, links={k: replace(lk, pieces=()) for k, lk in z.links.items()}) for z in problem.zones)
    return replace(problem, zones=zones)


def _ahead_first(detection: Detection, arrivals: dict[int, dict[str, float]],
                 orders: dict[int, tuple[str, ...]]) -> dict[int, tuple[str, ...]]:
    """The fallback's orders, with ties of vehicles already inside a zone (arrival 0) broken by
    who is ahead: a is ahead of b when a's current cell lies (to within one cell) further along
    b's predicted cell sequence and b's current cell does not lie along a's (one follows the
    other on a shared path). Without this, ids break the tie, and a follower listed first is
    sped up into the vehicle ahead."""
    seqs = detection.sequences

    def ahead(a: str, b: str) -> bool:
        sa, sb = seqs.get(a), seqs.get(b)
        if sa is None or sb is None or not len(sa.cells) or not len(sb.cells):
            return False
        # "in" up to one cell, for the cross-track wander of the predicted means
        a_in_b = np.any(np.all(np.abs(sb.cells[1:] - sa.cells[0]) <= 1, axis=1))
        b_in_a = np.any(np.all(np.abs(sa.cells[1:] - sb.cells[0]) <= 1, axis=1))
        return bool(a_in_b and not b_in_a)

    out = {}
    for zid, o in orders.items():
        o = list(o)
        arr = arrivals[zid]
        for _ in range(len(o)):
            swapped = False
            for i in range(len(o) - 1):
                x, y = o[i], o[i + 1]
                if arr[x] <= TIME_EPS_S and arr[y] <= TIME_EPS_S and ahead(y, x):
                    o[i], o[i + 1] = y, x
                    swapped = True
            if not swapped:
                break
        out[zid] = tuple(o)
    return out


def _yield_to_obstacles(problem: Problem, orders: dict[int, tuple[str, ...]]) -> dict[int, tuple[str, ...]]:
    """The fallback's orders, with every cooperative vehicle that cannot clear a linked
    non-cooperative one even at its fastest (exit + margin after the obstacle's entry) moved to
    just behind it: racing an obstacle it cannot beat is the worst best effort, yielding to it
    (slowing down as much as the limits allow) leaves the most room."""
    fast = {vid: fastest_times(m, "max") for vid, m in problem.vehicles.items()}
    out = dict(orders)
    for z in problem.zones:
        o = list(out[z.zone_id])
        for _ in range(len(o) * len(o)):
            moved = False
            for a, b, pa, pb, extra in z.constraints(tuple(o)):
                if pa.cooperative and not pb.cooperative:
                    ex = math.inf if pa.open_exit else float(fast[a][pa.k_out])
                    if ex + problem.plan_margin_s + extra > pb.t_in + TIME_EPS_S:
                        o.remove(a)
                        o.insert(o.index(b) + 1, a)
                        moved = True
                        break
            if not moved:
                break
        out[z.zone_id] = tuple(o)
    return out


def infeasible_result(problem: Problem, detection: Detection, states: dict[str, VehicleState],
                      current: dict[str, SpeedProfile] | None, message: str, nodes: int,
                      resolver: ResolverName, deadline: Deadline | None = None,
                      budget_phase: BudgetPhase | None = None, commit: bool = False) -> PlanResult:
    """The "infeasible" answer with the fallback's profiles and orders (checked within limits).

    deadline: the planner call's deadline (None: no limit); when it passes first, the answer is
    `budget_result`. budget_phase: the phase that already reached the budget, if any (kept in
    the answer). commit: `fallback`'s.

    Raises:
        InternalError: a fallback profile breaks its limits (it is built within them: a bug).
    """
    deadline = (deadline or Deadline.never()).for_phase("fallback")
    try:
        profiles, orders = fallback(problem, detection, states, current, deadline, commit)
        bad = verify(problem, profiles, orders, states, check_orders=False, deadline=deadline)
    except BudgetReached as reached:
        return budget_result(states, current, f"{message}; {reached} before the fallback was checked", nodes,
                             resolver, budget_phase or reached.phase)
    if bad:
        raise InternalError(f"fallback profile violates its limits: {bad[0]}")
    return PlanResult(status="infeasible", profiles=profiles, orders=orders, cost=math.nan, message=message,
                      nodes=nodes, resolver=resolver, budget_phase=budget_phase, orders_verified=False)


def budget_result(states: dict[str, VehicleState], current: dict[str, SpeedProfile] | None, message: str,
                  nodes: int, resolver: ResolverName, budget_phase: BudgetPhase) -> PlanResult:
    """The answer of a call whose time budget passed before anything new was verified:
    "infeasible", the profiles being flown unchanged (`nominal_profiles`); message: why (it names
    the budget and the phase), then what is flown."""
    return PlanResult(status="infeasible", profiles=nominal_profiles(states, current), cost=math.nan,
                      message=f"{message}; flying the profiles being flown unchanged", nodes=nodes, resolver=resolver,
                      budget_phase=budget_phase)
