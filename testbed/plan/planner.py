"""The velocity planner: Detection + vehicle states -> a verified speed profile per cooperative UAV.

`plan` is the one entry point of the closed loop; the resolver (resolvers.py) decides how the
profiles are found: "paper" (the default: search tree of section 4, then the QP of section 5),
"fcfs" or "none". Whatever the resolver, an answer with status "ok" has passed `verify`: every
returned profile re-timed with the exact kinematics (kinematics.profile_times) meets every
ordering constraint of eq. 14 with the requested margin, its speed limits, its acceleration limit,
and starts at the vehicle's current speed.

Statuses:
- "clear": the detection has no collision; the profiles are the ones given in `current` (the
  plan being flown), or the nominal constant v_ref for vehicles without one;
- "ok": the collisions are resolved and the profiles verified;
- "infeasible": no combination of arrival orders could be flown within the limits and the budget.
  The message names the zone and the vehicles of the (last) failure. Fallback profiles (within
  speed and acceleration limits, checked): the direct vehicles (of a collision) start from their
  maximum speed as in the tree, the others keep the profile they fly (`current`, else v_ref);
  zones are ordered by arrival under those speeds, and each vehicle that must yield slows down as
  much as its limits allow where it cannot yield enough. This keeps the most room the limits
  allow in the failing zone without disturbing the vehicles that are not in a collision, and does
  not throw away the plan being flown (an infeasible period between two feasible ones, which the
  prediction noise produces in the closed loop, would otherwise undo a resolved plan);
- "unresolved": only from the "none" resolver: a collision exists and it, by design, does nothing.

Before planning, a plan being flown (`current`) that still passes `verify` on the new problem,
joined to each vehicle's current speed (`keep_current`), is returned unchanged with status "ok":
the loop sees no replan when nothing that matters changed. When some zones have no order of
their own (proved by the relaxation) but the others can be resolved, the answer is "infeasible"
with profiles that resolve (verified) all the others (`_resolve_partial`), instead of the
fallback. The fallback puts a vehicle that cannot clear a non-cooperative one even at its fastest
behind it (yield as much as possible rather than race it), breaks ties of vehicles already inside
a zone by who is ahead on a shared path (`_ahead_first`), and a vehicle that cannot yield enough
stays as slow as it can through its range of the pair instead of speeding up again after it
(tree._VehicleSchedule.yield_to, hold_to).

Decisions (docs/planner.md): the margin of eq. 14 is a time margin (default 1 s) between one
vehicle's exit of a zone and the next one's entry; the QP is kept only when it is solved, its cost
is not above the tree's and it passes verification, otherwise the tree's schedule (fastest
profiles of the chosen orders) is returned if it passes, and "infeasible" if nothing passes.
"""

from __future__ import annotations

import math

import numpy as np

from testbed.plan.kinematics import check_limits, model_to_profile, profile_times
from testbed.plan.qp import QPSolver, solve_qp
from testbed.plan.tree import (
    Problem,
    _VehicleSchedule,
    base_floor,
    reach,
    build_problem,
    estimated_arrivals,
    first_orders,
    floors_from_profiles,
    schedule,
    schedule_cost,
    search,
)
from testbed.plan.types import Detection, PlanResult, VehicleState
from testbed.profile import SpeedProfile

DEFAULT_MARGIN_S = 1.0
DEFAULT_MAX_NODES = 2000
DEFAULT_MAX_TIME_S = 1.0


def nominal_profiles(states: dict[str, VehicleState], current: dict[str, SpeedProfile] | None = None) -> dict[str, SpeedProfile]:
    """The profile being flown per cooperative vehicle: current[vid] if given, else constant v_ref."""
    current = current or {}
    return {
        vid: current.get(vid, SpeedProfile.constant(st.v_ref))
        for vid, st in sorted(states.items())
        if st.cooperative
    }


def profiles_from_model(problem: Problem, p: dict[str, np.ndarray], states, current=None) -> dict[str, SpeedProfile]:
    """Flown profiles of model slowness p; vehicles outside the problem keep their nominal profile."""
    out = nominal_profiles(states, current)
    for vid, m in problem.vehicles.items():
        out[vid] = model_to_profile(m.s, p[vid], m.wind)
    return out


def verify(
    problem: Problem,
    profiles: dict[str, SpeedProfile],
    orders: dict[int, tuple[str, ...]],
    states: dict[str, VehicleState],
    check_orders: bool = True,
) -> list[str]:
    """Check profiles with the exact kinematics; one line per violation, empty when all hold.

    Checks, for every planned vehicle, its speed and acceleration limits over its planned span and
    its start at the current speed; with check_orders, for every zone and linked pair (m, l) with m
    before l in its order (ZoneProblem.constraints), exit time of m over the pair's range +
    problem.margin_s <= entry time of l (exact times; predicted fixed times for non-cooperative
    vehicles).
    """
    out: list[str] = []
    exact: dict[str, np.ndarray] = {}
    for vid, m in problem.vehicles.items():
        st = states[vid]
        prof = profiles[vid]
        for msg in check_limits(prof, float(m.s[0]), float(m.s[-1]), st.v_min, st.v_max, st.a_max, m.wind, v_now=m.v_now):
            out.append(f"{vid}: {msg}")
        exact[vid] = profile_times(prof, float(m.s[0]), m.s, m.wind)
    if not check_orders:
        return out
    zones = {z.zone_id: z for z in problem.zones}
    for zid in sorted(orders):
        for a, b, pa, pb in zones[zid].constraints(orders[zid]):
            if pa.open_exit:
                out.append(f"zone {zid}: {a} leaves it beyond its prediction horizon and cannot pass before {b}")
                continue
            t_out = float(exact[a][pa.k_out]) if pa.cooperative else pa.t_out
            t_in = float(exact[b][pb.k_in]) if pb.cooperative else pb.t_in
            if t_out + problem.margin_s > t_in + 1e-9:
                out.append(
                    f"zone {zid}: {a} leaves at t+{t_out:.3f} s, {b} enters at t+{t_in:.3f} s "
                    f"(margin {problem.margin_s} s)"
                )
    return out


def joined_profile(profile: SpeedProfile, s0: float, v_now: float, a_max: float, wind_along_mps: float = 0.0) -> SpeedProfile:
    """The profile as flown from the current speed: a linear ramp (speed linear in s) from v_now at
    s0 to the profile's speed at s0 + d, then the profile itself.

    d is the shortest join with a peak acceleration g |dv/ds| <= 0.999 a_max (a few fixed-point
    steps; whatever they give is checked by `verify` like any answer). When v_now already equals
    the profile's speed at s0, the profile is returned unchanged.
    """
    v0 = float(profile.speed_at(s0))
    if abs(v0 - v_now) <= 1e-9:
        return profile
    d = 0.0
    for _ in range(30):
        vt = float(profile.speed_at(s0 + d))
        need = (max(v_now, vt) + wind_along_mps) * abs(vt - v_now) / (0.999 * a_max)
        if need <= d * (1.0 + 1e-9):
            break
        d = need
    d = max(d, 1e-3)
    vt = float(profile.speed_at(s0 + d))
    later = profile.s_m > s0 + d
    return SpeedProfile(np.concatenate(([s0, s0 + d], profile.s_m[later])),
                        np.concatenate(([v_now, vt], profile.v_mps[later])))


def orders_from_profiles(problem: Problem, profiles: dict[str, SpeedProfile]) -> dict[int, tuple[str, ...]] | None:
    """The arrival order per zone that the given profiles fly, or None when they fly none.

    For every link (directly conflicting pair) of every zone, the vehicle whose exact exit time
    plus margin is not after the other's entry passes first; a link that neither way round keeps
    the margin, or a cycle of such precedences, means the profiles fly no order. Each zone's order
    is a topological order of the precedences (ties by entry time, then id).
    """
    exact = {vid: profile_times(profiles[vid], float(m.s[0]), m.s, m.wind) for vid, m in problem.vehicles.items()}

    def t_in(p):
        return float(exact[p.vehicle][p.k_in]) if p.cooperative else p.t_in

    def t_out(p):
        return math.inf if p.open_exit else (float(exact[p.vehicle][p.k_out]) if p.cooperative else p.t_out)

    out = {}
    for z in problem.zones:
        before: dict[str, set[str]] = {p.vehicle: set() for p in z.passages}
        for lk in z.links:
            if t_out(lk.pa) + problem.margin_s <= t_in(lk.pb) + 1e-9:
                before[lk.b].add(lk.a)
            elif t_out(lk.pb) + problem.margin_s <= t_in(lk.pa) + 1e-9:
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


KEEP_GAIN_REL = 0.9
KEEP_GAIN_ABS_S2 = 0.5
"""A plan being flown that still verifies is replaced only by a new plan whose cost J is below
KEEP_GAIN_REL * J_current - KEEP_GAIN_ABS_S2 (s^2): stable when little is gained, but a
fallback's deep slowdown that happens to verify is not flown for ever."""


def exact_cost(problem: Problem, profiles: dict[str, SpeedProfile]) -> float:
    """J = sum_i sum_k w_k (t_ik - t_ik_ref)^2 (s^2) of flown profiles on the problem's segments,
    with the exact stay times (kinematics.profile_times at the knots); the tree's and the QP's J
    on the same segments."""
    J = 0.0
    for vid, m in problem.vehicles.items():
        t = np.diff(profile_times(profiles[vid], float(m.s[0]), m.s, m.wind))
        J += float(np.sum(m.weight * (t - m.t_ref) ** 2))
    return J


def keep_current(problem: Problem, states: dict[str, VehicleState], current: dict[str, SpeedProfile] | None):
    """The plan being flown, if it still resolves the new problem: (orders, message) or None.

    Every planned vehicle must have a current profile; each is joined to its current speed
    (`joined_profile`) and the joined profiles must pass `verify` (limits, start at the current
    speed, every ordering constraint with the margin) under the order they fly. The profiles
    returned are then the current ones, unchanged: the join is what the autopilot's speed loop
    does anyway, and it is the join that was checked.
    """
    if not current or any(vid not in current for vid in problem.vehicles):
        return None
    joined = {vid: joined_profile(current[vid], float(m.s[0]), m.v_now, states[vid].a_max, m.wind)
              for vid, m in problem.vehicles.items()}
    orders = orders_from_profiles(problem, joined)
    if orders is None:
        return None
    if verify(problem, joined, orders, states):
        return None
    return orders


def fallback(problem: Problem, detection: Detection, states, current=None) -> tuple[dict[str, SpeedProfile], dict[int, tuple[str, ...]]]:
    """The documented fallback of an infeasible answer (module docstring).

    The direct vehicles (those of a collision) start from their maximum speed, as in the tree,
    every other planned vehicle from the profile it flies (`current`, else v_ref); zones are
    ordered by the arrival under those speeds, and each vehicle that must yield slows down as
    much as its limits allow where it cannot yield enough (best effort, within all limits).
    """
    direct = {c.a for c in detection.collisions} | {c.b for c in detection.collisions}
    floors = floors_from_profiles(problem, current or {}, fast=direct)
    arrivals = estimated_arrivals(problem, floors)
    orders = _yield_to_obstacles(problem, _ahead_first(detection, arrivals, first_orders(problem, arrivals)))
    sc = schedule(problem, orders, base=floors, best_effort=True)
    return profiles_from_model(problem, sc.p, states, current), orders


def _ahead_first(detection: Detection, arrivals, orders: dict[int, tuple[str, ...]]) -> dict[int, tuple[str, ...]]:
    """The fallback's orders, with ties of vehicles already inside a zone (arrival 0) broken by
    who is ahead: a is ahead of b when a's current cell lies (to within one cell) further along
    b's predicted cell sequence and b's current cell does not lie along a's (one follows the
    other on a shared path). Without
    this, ids break the tie, and a follower listed first is sped up into the vehicle ahead."""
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
                if arr[x] <= 1e-9 and arr[y] <= 1e-9 and ahead(y, x):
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
    fast = {vid: _VehicleSchedule(m, reach(m), base_floor(m, "max")).T for vid, m in problem.vehicles.items()}
    out = dict(orders)
    for z in problem.zones:
        o = list(out[z.zone_id])
        for _ in range(len(o) * len(o)):
            moved = False
            for a, b, pa, pb in z.constraints(tuple(o)):
                if pa.cooperative and not pb.cooperative:
                    ex = math.inf if pa.open_exit else float(fast[a][pa.k_out])
                    if ex + problem.plan_margin_s > pb.t_in + 1e-9:
                        o.remove(a)
                        o.insert(o.index(b) + 1, a)
                        moved = True
                        break
            if not moved:
                break
        out[z.zone_id] = tuple(o)
    return out


def infeasible_result(problem, detection, states, current, message, nodes, resolver) -> PlanResult:
    profiles, orders = fallback(problem, detection, states, current)
    bad = verify(problem, profiles, orders, states, check_orders=False)
    if bad:  # the fallback is built within the limits; this would be a bug
        raise AssertionError(f"fallback profile violates its limits: {bad[0]}")
    return PlanResult("infeasible", profiles, orders, float("nan"), message, nodes, resolver)


def resolve_paper(
    detection: Detection,
    states: dict[str, VehicleState],
    t_now: float,
    margin_s: float = DEFAULT_MARGIN_S,
    max_nodes: int = DEFAULT_MAX_NODES,
    max_time_s: float = DEFAULT_MAX_TIME_S,
    current: dict[str, SpeedProfile] | None = None,
    qp_solver: QPSolver | None = None,
    stay_model: str = "exact",
    keep: bool = True,
    partial: bool = True,
    **problem_kw,
) -> PlanResult:
    """The draft's method: tree over arrival orders (step A), then the stay-time QP (step B).

    stay_model: the QP's stay-time model, "exact" (default) or "chord_tangent" (the draft's
    literal linearisation; see qp.py).
    keep: when the profiles in `current` still pass `verify` on the new problem (`keep_current`),
    return them unchanged with status "ok" (cost NaN, 0 nodes) instead of planning anew.
    partial: when some zones have no order of their own, answer "infeasible" with profiles that
    resolve (verified) all the other zones (`_resolve_partial`), rather than the fallback.
    """
    if not detection.has_collision:
        return PlanResult("clear", nominal_profiles(states, current), {}, float("nan"), "no collision", 0, "paper")
    problem = build_problem(detection, states, t_now, margin_s, **problem_kw)
    if not problem.zones:
        return PlanResult("clear", nominal_profiles(states, current), {}, float("nan"), "every collision is behind the vehicles", 0, "paper")
    kept = keep_current(problem, states, current) if keep else None
    kept_cost = exact_cost(problem, current) if kept is not None else math.nan

    def kept_result(note: str) -> PlanResult:
        return PlanResult("ok", nominal_profiles(states, current), kept, kept_cost,
                          f"the plan being flown still resolves every zone (verified); kept unchanged{note}", 0, "paper")

    tree = search(problem, max_nodes=max_nodes, max_time_s=max_time_s, base="max", best_effort=False)
    if kept is not None and not tree.feasible:
        return kept_result("")
    if not tree.feasible:
        if partial and tree.unorderable and len(tree.unorderable) < len(problem.zones):
            part = _resolve_partial(problem, tree, states, current, qp_solver, stay_model, max_nodes, max_time_s, keep)
            if part is not None:
                return part
        return infeasible_result(problem, detection, states, current, tree.message, tree.nodes, "paper")
    found = _qp_and_verify(problem, tree, states, current, qp_solver, stay_model)
    if isinstance(found, str):
        if kept is not None:
            return kept_result("")
        return infeasible_result(problem, detection, states, current, found, tree.nodes, "paper")
    profiles, cost, msg = found
    if kept is not None and not cost < KEEP_GAIN_REL * kept_cost - KEEP_GAIN_ABS_S2:
        return kept_result(f" (J = {kept_cost:.4g} s^2; a new plan would have J = {cost:.4g} s^2)")
    return PlanResult("ok", profiles, dict(tree.orders), float(cost), msg, tree.nodes, "paper")


def _qp_and_verify(problem, tree, states, current, qp_solver, stay_model):
    """Step B on a feasible tree answer, then the exact check: (profiles, cost, message) of the
    first candidate (QP, then the tree's schedule) that verifies, or the failure message."""
    tree_cost = schedule_cost(problem, tree.p)
    qres = solve_qp(problem, tree.orders, tree.p, qp_solver, stay_model)
    candidates = []
    if qres.solved and qres.cost <= tree_cost * (1.0 + 1e-9) + 1e-12:
        candidates.append(("qp", qres.p, qres.cost))
    note = "" if qres.solved else f"QP not solved ({qres.status}); "
    if qres.solved and qres.cost > tree_cost * (1.0 + 1e-9) + 1e-12:
        note = f"QP cost {qres.cost:.4g} above the tree's {tree_cost:.4g}; "
    candidates.append(("tree", tree.p, tree_cost))
    failures = []
    for name, p, cost in candidates:
        profiles = profiles_from_model(problem, p, states, current)
        bad = verify(problem, profiles, tree.orders, states)
        if not bad:
            why = "".join(f"{f} failed verification; " for f in failures)
            msg = f"{note}{why}resolved by the {name} profile after {tree.nodes} tree node(s), J = {cost:.4g} s^2"
            return profiles, cost, msg
        failures.append(f"{name} ({bad[0]})")
    return "verification failed: " + "; ".join(failures)


def _resolve_partial(problem, tree, states, current, qp_solver, stay_model, max_nodes, max_time_s, keep=True):
    """When some zones have no order of their own (tree.unorderable), resolve all the others.

    Returns an "infeasible" PlanResult whose profiles resolve (verified) every other zone, or None
    when those cannot be resolved either. Typical unorderable zones lie at the edge of the
    horizon, where every vehicle's visit is cut by it (strict rule) or the spreads are the largest;
    the next periods see them again, closer. The answer stays "infeasible": nothing is claimed
    for the unorderable zones, whose vehicles keep the profiles that resolve the rest. With keep,
    a plan being flown that still resolves the other zones (`keep_current` on them) is returned
    unchanged.
    """
    dead = set(tree.unorderable)
    rest = Problem(problem.t_now, problem.margin_s, problem.plan_margin_s, problem.vehicles,
                   tuple(z for z in problem.zones if z.zone_id not in dead))
    zs = ", ".join(str(z) for z in sorted(dead))
    kept = keep_current(rest, states, current) if keep else None
    if kept is not None:
        kept_cost = exact_cost(rest, current)
        kept_msg = (f"infeasible: zone(s) {zs} cannot be ordered ({tree.message}); the plan being flown "
                    f"still resolves the other {len(rest.zones)} zone(s) (verified); kept unchanged")
        kept_res = PlanResult("infeasible", nominal_profiles(states, current), kept, kept_cost, kept_msg, tree.nodes, "paper")
    sub = search(rest, max_nodes=max(max_nodes - tree.nodes, 1), max_time_s=max_time_s, base="max", best_effort=False)
    if not sub.feasible:
        return kept_res if kept is not None else None
    found = _qp_and_verify(rest, sub, states, current, qp_solver, stay_model)
    if isinstance(found, str):
        return kept_res if kept is not None else None
    profiles, cost, msg = found
    if kept is not None and not cost < KEEP_GAIN_REL * kept_cost - KEEP_GAIN_ABS_S2:
        return kept_res
    message = (f"infeasible: zone(s) {zs} cannot be ordered ({tree.message}); "
               f"the other {len(rest.zones)} zone(s) {msg}")
    return PlanResult("infeasible", profiles, dict(sub.orders), float(cost), message, tree.nodes + sub.nodes, "paper")


def plan(
    detection: Detection,
    states: dict[str, VehicleState],
    t_now: float,
    margin_s: float = DEFAULT_MARGIN_S,
    resolver: str = "paper",
    max_nodes: int = DEFAULT_MAX_NODES,
    max_time_s: float = DEFAULT_MAX_TIME_S,
    current: dict[str, SpeedProfile] | None = None,
    **kw,
) -> PlanResult:
    """Plan the speed profiles of the cooperative vehicles for one planning period.

    Args:
        detection: the detector's answer (zones, collisions, cell sequences).
        states: VehicleState per vehicle id (every vehicle of a zone must have one).
        t_now: current absolute time (s): the time of every state.
        margin_s: time margin of eq. 14 (s): the next vehicle enters a zone at least this long
            after the previous one has left it.
        resolver: "paper" (default), "fcfs" or "none" (resolvers.RESOLVERS).
        max_nodes, max_time_s: search budget (tree nodes, wall seconds).
        current: the profiles being flown (returned unchanged on "clear"); default: constant v_ref.
        kw: passed to tree.build_problem (segments_per_interval, cost_unit_m) and, for "paper",
            qp_solver: a qp.QPSolver whose cache warm-starts the replans of one run (keep one per
            run; without it every call solves cold, which keeps runs independent), and
            stay_model ("exact" or the draft's "chord_tangent").

    Returns:
        PlanResult (statuses in the module docstring).

    Raises:
        InputError: unknown resolver, or a vehicle of a zone without a state.
    """
    from testbed.plan.resolvers import get_resolver

    fn = get_resolver(resolver)
    return fn(detection, states, t_now, margin_s=margin_s, max_nodes=max_nodes, max_time_s=max_time_s, current=current, **kw)
