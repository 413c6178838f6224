"""The exact check of every answer, and what it takes to keep the plan being flown.

Whatever the resolver, an answer with status "ok" has passed `verify`: every returned profile
re-timed with the exact kinematics (kinematics.profile_times) meets every ordering constraint of
eq. 14 with the requested margin, its speed limits, its acceleration limit, and starts at the
vehicle's current speed.

A plan being flown (`current`) that still passes `verify` on the new problem, joined to each
vehicle's current speed (`joined_profile`), under the order its profiles fly
(`orders_from_profiles`), can be returned unchanged (`keep_current`): the loop then sees no replan
when nothing that matters changed. Its cost on the problem's segments is `exact_cost`.
"""

from __future__ import annotations

import math

import numpy as np

from testbed.plan.deadline import Deadline
from testbed.plan.kinematics import check_limits, profile_times
from testbed.plan.passages import order_extra_s
from testbed.plan.problem import ACCEL_SAFETY, Passage, Problem
from testbed.plan.tolerances import RELATIVE_EPS, SPEED_EPS_MPS, TIME_EPS_S
from testbed.plan.types import VehicleState
from testbed.profile import SpeedProfile

MIN_JOIN_M = 1e-3
"""The shortest ramp (m) that `joined_profile` puts between the current speed and a profile."""


def verify(
    problem: Problem,
    profiles: dict[str, SpeedProfile],
    orders: dict[int, tuple[str, ...]],
    states: dict[str, VehicleState],
    check_orders: bool = True,
    deadline: Deadline | None = None,
) -> list[str]:
    """Check profiles with the exact kinematics; one line per violation, empty when all hold.

    Checks, for every planned vehicle, its speed and acceleration limits over its planned span and
    its start at the current speed; with check_orders, for every zone and linked pair (m, l) with m
    before l in its order (ZoneProblem.constraints, one per piece of a link with pieces), exit
    time of m over the pair's range (or piece) + problem.margin_s <= entry time of l over its own
    (exact times; predicted fixed times for non-cooperative vehicles). deadline: the planner
    call's deadline, read per vehicle and per zone (None: no limit).

    Raises:
        BudgetReached: the deadline passed before every check was done.
    """
    deadline = deadline or Deadline.never()
    out: list[str] = []
    exact: dict[str, np.ndarray] = {}
    for vid, m in problem.vehicles.items():
        deadline.check()
        st = states[vid]
        prof = profiles[vid]
        for msg in check_limits(prof, float(m.s[0]), float(m.s[-1]), st.v_min, st.v_max, st.a_max, m.wind, v_now=m.v_now):
            out.append(f"{vid}: {msg}")
        exact[vid] = profile_times(prof, float(m.s[0]), m.s, m.wind)
    if not check_orders:
        return out
    zones = {z.zone_id: z for z in problem.zones}
    for zid in sorted(orders):
        deadline.check()
        for a, b, pa, pb, extra in zones[zid].constraints(orders[zid]):
            if pa.open_exit:
                out.append(f"zone {zid}: {a} leaves it beyond its prediction horizon and cannot pass before {b}")
                continue
            t_out = float(exact[a][pa.k_out]) if pa.cooperative else pa.t_out
            t_in = float(exact[b][pb.k_in]) if pb.cooperative else pb.t_in
            if t_out + problem.margin_s + extra > t_in + TIME_EPS_S:
                out.append(
                    f"zone {zid}: {a} leaves at t+{t_out:.3f} s, {b} enters at t+{t_in:.3f} s "
                    f"(margin {problem.margin_s} s + {extra:.3f} s of joint spread)"
                )
    return out


def joined_profile(profile: SpeedProfile, s0: float, v_now: float, a_max: float, wind_along_mps: float = 0.0) -> SpeedProfile:
    """The profile as flown from the current speed: a linear ramp (speed linear in s) from v_now at
    s0 to the profile's speed at s0 + d, then the profile itself.

    d is the shortest join with a peak acceleration g |dv/ds| <= ACCEL_SAFETY a_max (a few
    fixed-point steps, at least MIN_JOIN_M; whatever they give is checked by `verify` like any
    answer). When v_now already equals the profile's speed at s0, the profile is returned
    unchanged.
    """
    v0 = float(profile.speed_at(s0))
    if abs(v0 - v_now) <= SPEED_EPS_MPS:
        return profile
    d = 0.0
    for _ in range(30):
        vt = float(profile.speed_at(s0 + d))
        need = (max(v_now, vt) + wind_along_mps) * abs(vt - v_now) / (ACCEL_SAFETY * a_max)
        if need <= d * (1.0 + RELATIVE_EPS):
            break
        d = need
    d = max(d, MIN_JOIN_M)
    vt = float(profile.speed_at(s0 + d))
    later = profile.s_m > s0 + d
    return SpeedProfile(np.concatenate(([s0, s0 + d], profile.s_m[later])),
                        np.concatenate(([v_now, vt], profile.v_mps[later])))


def orders_from_profiles(problem: Problem, profiles: dict[str, SpeedProfile],
                         deadline: Deadline | None = None) -> dict[int, tuple[str, ...]] | None:
    """The arrival order per zone that the given profiles fly, or None when they fly none.

    For every link (directly conflicting pair) of every zone, the vehicle whose exact exit time
    plus margin is not after the other's entry passes first (in every piece of a link with
    pieces, problem.Link.parts); a link that neither way round keeps the margin, or a cycle of
    such precedences, means the profiles fly no order. Each zone's order
    is a topological order of the precedences (ties by entry time, then id). deadline: read per
    vehicle and per zone (BudgetReached once passed; None: no limit).
    """
    deadline = deadline or Deadline.never()
    exact = {}
    for vid, m in problem.vehicles.items():
        deadline.check()
        exact[vid] = profile_times(profiles[vid], float(m.s[0]), m.s, m.wind)

    def t_in(p: Passage) -> float:
        return float(exact[p.vehicle][p.k_in]) if p.cooperative else p.t_in

    def t_out(p: Passage) -> float:
        return math.inf if p.open_exit else (float(exact[p.vehicle][p.k_out]) if p.cooperative else p.t_out)

    out = {}
    for z in problem.zones:
        deadline.check()
        before: dict[str, set[str]] = {p.vehicle: set() for p in z.passages}
        for lk in z.links.values():
            if all(t_out(pa) + problem.margin_s + order_extra_s(pa, pb) <= t_in(pb) + TIME_EPS_S
                   for pa, pb in lk.parts):
                before[lk.b].add(lk.a)
            elif all(t_out(pb) + problem.margin_s + order_extra_s(pb, pa) <= t_in(pa) + TIME_EPS_S
                     for pa, pb in lk.parts):
                before[lk.a].add(lk.b)
            else:
                return None
        entry = {p.vehicle: t_in(p) for p in z.passages}
        order: list[str] = []
        left = set(before)
        while left:
            ready = sorted((v for v in left if not (before[v] & left)), key=lambda v: (entry[v], v))
            if not ready:
                return None
            order.append(ready[0])
            left.remove(ready[0])
        out[z.zone_id] = tuple(order)
    return out


def exact_cost(problem: Problem, profiles: dict[str, SpeedProfile]) -> float:
    """J = sum_i sum_k w_k (t_ik - t_ik_ref)^2 (s^2) of flown profiles on the problem's segments,
    with the exact stay times (kinematics.profile_times at the knots); the tree's and the QP's J
    on the same segments."""
    J = 0.0
    for vid, m in problem.vehicles.items():
        t = np.diff(profile_times(profiles[vid], float(m.s[0]), m.s, m.wind))
        J += float(np.sum(m.weight * (t - m.t_ref) ** 2))
    return J


def keep_current(problem: Problem, states: dict[str, VehicleState], current: dict[str, SpeedProfile] | None,
                 deadline: Deadline | None = None) -> dict[int, tuple[str, ...]] | None:
    """The orders the plan being flown flies, if it still resolves the new problem; else None.

    Every planned vehicle must have a current profile; each is joined to its current speed
    (`joined_profile`) and the joined profiles must pass `verify` (limits, start at the current
    speed, every ordering constraint with the margin) under the order they fly. The profiles
    returned by the resolver are then the current ones, unchanged: the join is what the
    autopilot's speed loop does anyway, and it is the join that was checked.

    Raises:
        BudgetReached: the deadline (the planner call's, None: no limit) passed first.
    """
    if not current or any(vid not in current for vid in problem.vehicles):
        return None
    joined = {vid: joined_profile(current[vid], float(m.s[0]), m.v_now, states[vid].a_max, m.wind)
              for vid, m in problem.vehicles.items()}
    orders = orders_from_profiles(problem, joined, deadline)
    if orders is None:
        return None
    if verify(problem, joined, orders, states, deadline=deadline):
        return None
    return orders
