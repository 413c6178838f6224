"""Schedules: the fastest model profiles that respect a combination of arrival orders (one tree node).

A vehicle's schedule is the fastest profile under a speed cap, written as a floor on the slowness
per knot (`VehicleSchedule`, `envelope`): it starts at the current speed, accelerates at a_max
towards the cap and brakes at a_max ahead of every dip of it. The initial caps are the base speed
(`base_floor`): v_max in the draft's tree (every cooperative vehicle starts at its maximum speed
and can only slow down), v_ref for fcfs, or the profiles being flown for the fallback
(`floors_from_profiles`).

A vehicle that must yield slows as little as possible and as late as possible: its speed cap dips
at the zone entry (decelerating at a_max just before it, accelerating back after it), deepened to
v_min and then widened backwards at v_min until it arrives late enough (`VehicleSchedule.yield_to`);
the slowdown shifts its later zones, and the constraints are iterated to a fixed point
(`schedule`), so a new profile cannot create an unresolved conflict in any zone of the problem.
Non-cooperative vehicles keep their predicted times: an order in which a cooperative vehicle must
leave a zone before a non-cooperative one arrives fails when even its fastest profile does not.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Union

import numpy as np
from numba import njit

from testbed.plan.deadline import Deadline
from testbed.plan.kinematics import accel_step, decel_reach, model_segment_times
from testbed.plan.problem import Problem, SegmentModel
from testbed.plan.tolerances import TIME_EPS_S
from testbed.plan.types import Detection
from testbed.profile import SpeedProfile

Base = Union[Literal["max", "nominal"], dict]
"""The initial speed caps: "max" (v_max, the draft's tree), "nominal" (v_ref, fcfs), or a dict of
(K+1,) slowness floors per vehicle id (`floors_from_profiles`)."""

YIELD_TOL_S = 1e-3
"""A yielding vehicle's arrival may exceed the requested time by at most this much (s): the
bisection of `VehicleSchedule.yield_to` stops there ("as little as possible")."""
BISECT_REL = 1e-12
"""The bisection of `VehicleSchedule.yield_to` also stops when its interval is this small
(relative to the slowness)."""


def envelope(m: SegmentModel, floor: np.ndarray) -> np.ndarray:
    """The fastest model profile (slowness per knot, (K+1,) s/m) with p >= floor, starting at p0.

    `floor` must already be clipped to what braking from p0 can reach (`reach`); then the
    answer starts exactly at p0 and meets the acceleration limit on every segment.
    """
    return _envelope(float(m.p0), m.c, np.asarray(floor, dtype=float))


@njit("float64[:](float64, float64[:], float64[:])", cache=True)
def _envelope(p0: float, c: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """`envelope` on arrays: p0 (s/m), c (K,) a_max d per segment, floor (K+1,) (s/m).

    Compiled by numba: the search evaluates thousands of envelopes per planner call (each
    bisection step of `VehicleSchedule.yield_to` is one), and this scalar loop run by Python was
    two thirds of ring_4's planner time. `_envelope.py_func` is the same code run by Python and
    gives the same bits (tested).
    """
    K = c.size
    p = np.empty(K + 1)
    p[0] = p0
    # accel_step(x, c) <= x, so where the floor (forwards) or the current value (backwards) is
    # already at least the neighbour's slowness the step cannot bind and is not computed
    for j in range(1, K + 1):
        prev = p[j - 1]
        p[j] = floor[j] if floor[j] >= prev else max(floor[j], accel_step(prev, c[j - 1]))
    for j in range(K - 1, 0, -1):
        nxt = p[j + 1]
        if p[j] < nxt:
            q = accel_step(nxt, c[j])
            if q > p[j]:
                p[j] = q
    return p


@njit("float64(float64[:], float64, float64[:], float64[:], float64[:], int64)", cache=True)
def _arrival(s: np.ndarray, p0: float, c: np.ndarray, floor: np.ndarray, reach: np.ndarray, J: int) -> float:
    """Model arrival time (s from now) at knot J of the envelope above min(floor, reach): s (K+1,)
    knots (m), the rest as `_envelope`. The sum runs in model_arrival_times' order (same bits)."""
    p = _envelope(p0, c, np.minimum(floor, reach))
    t = 0.0
    for k in range(J):
        t += (s[k + 1] - s[k]) * 0.5 * (p[k] + p[k + 1])
    return t


@njit("float64[:](float64[:], float64[:])", cache=True)
def _knot_times(s: np.ndarray, p: np.ndarray) -> np.ndarray:
    """kinematics.model_arrival_times, compiled (the same sums in the same order: the same bits,
    tested): (K+1,) model times (s) from knot 0 to every knot of knots s (m), slowness p (s/m)."""
    t = np.empty(s.size)
    t[0] = 0.0
    for k in range(s.size - 1):
        t[k + 1] = t[k] + (s[k + 1] - s[k]) * 0.5 * (p[k] + p[k + 1])
    return t


def reach(m: SegmentModel) -> np.ndarray:
    """(K+1,) largest slowness (s/m) reachable at each knot by braking at the limit from now."""
    r = np.empty(m.K + 1)
    r[0] = m.p0
    for j in range(m.K):
        r[j + 1] = min(m.p_hi, decel_reach(r[j], m.c[j]))
    return r


def problem_reach(problem: Problem, vid: str) -> np.ndarray:
    """`reach` of vehicle vid's model, computed once per problem (Problem.reach_memo; shared by
    the schedules of every node: not to be written to)."""
    r = problem.reach_memo.get(vid)
    if r is None:
        r = problem.reach_memo[vid] = reach(problem.vehicles[vid])
    return r


class VehicleSchedule:
    """One vehicle's fastest profile under a speed cap, and the yield rule that lowers the cap.

    Attributes:
        model: the vehicle's SegmentModel.
        reach: (K+1,) largest reachable slowness per knot (`reach`).
        floor: (K+1,) the cap as a slowness floor per knot, always clipped to `reach` (s/m).
        p: (K+1,) slowness of the fastest profile above the floor (`envelope`, s/m).
        T: (K+1,) its model arrival times at the knots, relative to now (s).
    """

    def __init__(self, model: SegmentModel, reach: np.ndarray, floor: np.ndarray):
        self.model = model
        self.reach = reach
        self._set_floor(floor)

    def _set_floor(self, floor: np.ndarray) -> None:
        self.floor = np.minimum(floor, self.reach)
        self.p = envelope(self.model, self.floor)
        self.T = _knot_times(self.model.s, self.p)

    def yield_to(self, J: int, t_req: float, best_effort: bool = False, hold_to: int | None = None) -> bool:
        """Slow down so as to reach knot J no earlier than t_req (s); False when impossible.

        The cap is a dip at knot J, deepened to the slowest speed, then widened backwards at the
        slowest speed (knots J-n+1..J at p_hi, knot J-n at a level x found by bisection), so the
        slowdown is the smallest and the latest that suffices (`_yield_floor`). With best_effort,
        an impossible request leaves the vehicle at its slowest reachable profile up to knot J
        and, when hold_to (its exit knot of that range) is given, as slow as it can be through
        the range up to it (also when J is 0: it is already in the range it should have entered
        later): it falls back from the vehicle it should have let pass instead of speeding up
        again.
        """
        if self.T[J] >= t_req:
            return True
        if J == 0:
            if best_effort and hold_to is not None and hold_to > 0:
                f = self.floor.copy()
                f[1 : hold_to + 1] = np.maximum(f[1 : hold_to + 1], self.model.p_hi)
                self._set_floor(f)
            return False
        m = self.model
        code, f = _yield_floor(m.s, float(m.p0), m.c, self.floor, self.reach, float(m.p_hi), J, float(t_req),
                               best_effort, -1 if hold_to is None else hold_to)
        if code == _KEPT:
            return False
        self._set_floor(f)
        return code == _FOUND and bool(self.T[J] >= t_req - TIME_EPS_S)


_KEPT, _SLOWEST, _FOUND = 0, 1, 2
"""`_yield_floor`'s answers: impossible, floor unchanged; impossible, the best effort's floor;
the floor found."""


@njit(cache=True)
def _dip(floor: np.ndarray, out: np.ndarray, J: int, n: int, x: float, hi: float) -> np.ndarray:
    """out = floor with the yield's dip: knots J-n+1..J raised to hi, knot J-n to x (s/m)."""
    out[:] = floor
    for k in range(J - n + 1, J + 1):
        out[k] = max(out[k], hi)
    out[J - n] = max(out[J - n], x)
    return out


@njit("Tuple((int64, float64[:]))(float64[:], float64, float64[:], float64[:], float64[:], float64, int64, "
      "float64, boolean, int64)", cache=True)
def _yield_floor(s, p0, c, floor, reach, hi, J, t_req, best_effort, hold_to):
    """The floor (K+1,) s/m with which a vehicle reaches knot J >= 1 no earlier than t_req (s),
    slowing as little and as late as possible (`VehicleSchedule.yield_to`; floor is its current
    one, clipped to reach; hold_to: the range's exit knot, -1 for none).

    Returns (_FOUND, floor), (_SLOWEST, the best effort's floor) or (_KEPT, floor) when the
    request is impossible without best_effort. Compiled by numba: each bisection step is one
    envelope (`_arrival`), and the Python loop around them was half of ring_8's planner time;
    `py_func` is the same code run by Python and gives the same bits (tested).
    """
    f = np.empty_like(floor)
    # smallest n (knots at hi before J) such that the dip at level hi at knot J-n suffices
    lo_n, hi_n = 0, J - 1
    if _arrival(s, p0, c, _dip(floor, f, J, hi_n, hi, hi), reach, J) < t_req:
        if not best_effort:
            return _KEPT, floor
        if hold_to > J:  # and as slow as it can be through the range
            for k in range(J, hold_to + 1):
                f[k] = max(f[k], hi)
        return _SLOWEST, f
    while lo_n < hi_n:
        mid = (lo_n + hi_n) // 2
        if _arrival(s, p0, c, _dip(floor, f, J, mid, hi, hi), reach, J) >= t_req:
            hi_n = mid
        else:
            lo_n = mid + 1
    n = lo_n
    x_lo, x_hi = floor[J - n], hi
    t_hi = _arrival(s, p0, c, _dip(floor, f, J, n, x_hi, hi), reach, J)
    for _ in range(60):
        if t_hi - t_req <= YIELD_TOL_S or x_hi - x_lo <= BISECT_REL * x_hi:
            break
        mid_x = 0.5 * (x_lo + x_hi)
        t_mid = _arrival(s, p0, c, _dip(floor, f, J, n, mid_x, hi), reach, J)
        if t_mid >= t_req:
            x_hi, t_hi = mid_x, t_mid
        else:
            x_lo = mid_x
    return _FOUND, _dip(floor, f, J, n, x_hi, hi)


def fastest_times(m: SegmentModel, base: Base = "max") -> np.ndarray:
    """(K+1,) model arrival times (s) at the knots of the fastest profile under the base speed, no
    yielding."""
    return VehicleSchedule(m, reach(m), base_floor(m, base)).T


@dataclass(frozen=True)
class Failure:
    """Why a combination failed: the zone, the vehicles of the failing constraint, one line."""

    zone_id: int
    vehicles: tuple[str, ...]
    reason: str


@dataclass(frozen=True)
class Schedule:
    """Result of one node: profiles per vehicle ((K+1,) slowness per knot) and the first failure,
    if any."""

    p: dict[str, np.ndarray]
    failure: Failure | None


def base_floor(m: SegmentModel, base: Base) -> np.ndarray:
    """Initial speed caps (slowness floor per knot, (K+1,)) before any yielding (`Base`)."""
    if isinstance(base, dict):
        return np.clip(np.asarray(base[m.vehicle], dtype=float), m.p_lo, m.p_hi)
    level = m.p_lo if base == "max" else m.p_ref
    return np.full(m.K + 1, level)


def floors_from_profiles(problem: Problem, profiles: dict[str, SpeedProfile],
                         fast: frozenset[str] | set[str] = frozenset()) -> dict[str, np.ndarray]:
    """Floors per vehicle: v_max for the ids in `fast`, else the given SpeedProfile at the knots
    (the nominal v_ref for a vehicle without one)."""
    out = {}
    for vid, m in problem.vehicles.items():
        if vid in fast:
            out[vid] = np.full(m.K + 1, m.p_lo)
        elif vid in profiles:
            out[vid] = np.clip(1.0 / (profiles[vid].speed_at(m.s) + m.wind), m.p_lo, m.p_hi)
        else:
            out[vid] = np.full(m.K + 1, m.p_ref)
    return out


def schedule(
    problem: Problem,
    orders: dict[int, tuple[str, ...]],
    base: Base = "max",
    best_effort: bool = False,
    max_sweeps: int | None = None,
    deadline: Deadline | None = None,
) -> Schedule:
    """Evaluate one combination of arrival orders: the fastest profiles that respect them.

    For every zone and every linked pair (m, l), m before l in its order, l must reach its entry
    knot at least plan_margin_s after m reaches its exit knot (eq. 14), in every piece of a pair
    with pieces (problem.ZoneProblem.constraints). Yielding only ever slows a
    vehicle down, so sweeping the constraints until none changes is a monotone fixed point; a
    cyclic combination ends with a vehicle that cannot slow down enough. With best_effort every
    constraint is still applied after a failure (each yield as deep as the limits allow).

    Returns a Schedule whose failure is None when every constraint holds (else the first one met).

    Raises:
        BudgetReached: the deadline (the planner call's, read per vehicle, per sweep and before
            each yield; None: no limit) passed.
    """
    deadline = deadline or Deadline.never()
    sch = {}
    for vid, m in problem.vehicles.items():
        deadline.check()
        sch[vid] = VehicleSchedule(m, problem_reach(problem, vid), base_floor(m, base))
    margin = problem.plan_margin_s
    zones = {z.zone_id: z for z in problem.zones}
    cons = {zid: zones[zid].constraints(o) for zid, o in orders.items()}
    n_pairs = sum(len(c) for c in cons.values())
    sweeps = max_sweeps if max_sweeps is not None else 4 * (n_pairs + 2)

    def result(failure: Failure | None) -> Schedule:
        return Schedule(p={v: s.p for v, s in sch.items()}, failure=failure)

    first_fail: Failure | None = None
    for _ in range(sweeps):
        deadline.check()
        changed = False
        for zid in sorted(orders):
            for a, b, pa, pb, extra in cons[zid]:
                if pa.open_exit:
                    first_fail = first_fail or Failure(zid, (a, b), f"{a} leaves the zone beyond its prediction horizon, so it cannot pass before {b}")
                    if not best_effort:
                        return result(first_fail)
                    # best effort: yield at least to the end of what was predicted
                out_a = float(sch[a].T[pa.k_out]) if pa.cooperative else pa.t_out
                req = out_a * (1.0 + problem.slack_rate) + margin + extra
                if not pb.cooperative:
                    if pb.t_in < req - TIME_EPS_S:
                        first_fail = first_fail or Failure(zid, (a, b), f"{a} cannot leave before non-cooperative {b} arrives")
                        if not best_effort:
                            return result(first_fail)
                    continue
                vs = sch[b]
                if vs.T[pb.k_in] < req - TIME_EPS_S:
                    deadline.check()
                    ok = vs.yield_to(pb.k_in, req, best_effort, hold_to=pb.k_out)
                    if not ok:
                        first_fail = first_fail or Failure(zid, (a, b), f"{b} cannot slow down enough to enter after {a}")
                        if not best_effort:
                            return result(first_fail)
                    else:
                        changed = True
        if not changed:
            return result(first_fail)
    return result(first_fail or Failure(-1, tuple(sorted(sch)), "no fixed point (cyclic orders)"))


def estimated_arrivals(problem: Problem, base: Base = "max") -> dict[int, dict[str, float]]:
    """Arrival (entry) time (s) per zone and vehicle, relative to t_now: cooperative vehicles with
    no yielding under the base speed, non-cooperative ones as predicted."""
    T = {vid: fastest_times(m, base) for vid, m in problem.vehicles.items()}
    out = {}
    for z in problem.zones:
        out[z.zone_id] = {p.vehicle: (float(T[p.vehicle][p.k_in]) if p.cooperative else p.t_in) for p in z.passages}
    return out


def first_orders(problem: Problem, arrivals: dict[int, dict[str, float]]) -> dict[int, tuple[str, ...]]:
    """Earliest estimated arrival first in every zone (ties by id)."""
    return {zid: tuple(sorted(arr, key=lambda v: (arr[v], v))) for zid, arr in arrivals.items()}


def schedule_cost(problem: Problem, p: dict[str, np.ndarray]) -> float:
    """J = sum_i sum_k w_k (t_ik - t_ik_ref)^2 (s^2) of model profiles p (eq. 11, segment-weighted)."""
    J = 0.0
    for vid, m in problem.vehicles.items():
        t = model_segment_times(m.s, p[vid])
        J += float(np.sum(m.weight * (t - m.t_ref) ** 2))
    return J


def flown_arrivals(problem: Problem, detection: Detection) -> dict[int, dict[str, float]]:
    """Each zone's vehicles' entry times (s from now) as the detection predicts them under the
    plan being flown: the order the tree tries first (PlannerConfig.commit)."""
    zones = {z.zone_id: z for z in detection.zones}
    return {zp.zone_id: {p.vehicle: zones[zp.zone_id].visit(p.vehicle).t_in - problem.t_now for p in zp.passages}
            for zp in problem.zones}
