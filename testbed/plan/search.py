"""Step A of the resolution (method.md section 4): a search tree over the arrival orders of the zones.

Search (as in the draft):
- every cooperative vehicle starts at its maximum speed (accelerating from its current speed at
  a_max) and can only slow down; a node is one combination of arrival orders, evaluated as the
  fastest profiles that respect it (schedule.py: the yield rule, the fixed point);
- the first combination orders every zone by estimated arrival (at maximum speed; the predicted
  entry time for non-cooperative vehicles), earliest first;
- when a combination fails, the zone with the highest T_i = mu_i - sigma_i (eq. 10) is permuted
  first; inside a zone the orders are visited lexicographically, so the later vehicles are
  reordered first;
- non-cooperative vehicles keep their predicted times: an order of two linked ones other than
  their predicted one fails the relaxation, and an order in which a cooperative vehicle must
  leave a zone before a non-cooperative one arrives fails when even its fastest profile does not;
- ordering constraints (eq. 14) apply only between the vehicles of a zone that conflict
  directly (problem.Link, `ZoneProblem.constraints`). Orders that differ only by swapping
  adjacent unlinked vehicles impose the same constraints: one order per class is enumerated
  (`_ZoneOrders`);
- each zone's orders are enumerated by a depth-first search over order prefixes pruned by a
  one-zone relaxation (a necessary condition: no feasible order is lost, and the first feasible
  combination is the same as without pruning); a zone with no order passing it proves the
  problem infeasible at once (TreeResult.unorderable lists every such zone);
- a budget of nodes (schedules evaluated) and wall time bounds the search (PlannerConfig
  max_nodes; the planner call's deadline, plan/deadline.py, which the search reads per zone
  bound, per order prefix, per node and inside each node's fixed point); when it runs out the
  answer is infeasible, with a message naming the zone and vehicles of the last failure.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field, replace

import numpy as np

from testbed.plan.deadline import BudgetReached, Deadline
from testbed.plan.problem import Passage, Problem, ZoneProblem
from testbed.plan.schedule import (Base, Failure, Schedule, VehicleSchedule, estimated_arrivals, fastest_times,
                                   first_orders, problem_reach, schedule)
from testbed.plan.tolerances import TIME_EPS_S

HEAD_ON = "head-on on a shared segment: no speed profile can separate them"
"""The reason given first when a failing zone holds a head-on pair (problem.Link.head_on): the two
fly a shared segment in opposite directions, so one must leave all of it before the other enters."""


@dataclass(frozen=True)
class TreeResult:
    """Step A's answer.

    Attributes:
        feasible: a combination was found. orders: its arrival order per zone (or the first one
        tried, when infeasible). p: slowness per knot per vehicle of its schedule (on failure:
        the best-effort schedule of the first combination). nodes: schedules evaluated.
        failure: the last failure met (None when feasible). exhausted: the budget ran out.
        message: one line. unorderable: ids of the zones that no order of their own passes (the
        relaxation proves each of them infeasible by itself; then no combination is tried).
        budget_reached: the deadline passed (then exhausted is True too, and p is empty).
    """

    feasible: bool
    orders: dict[int, tuple[str, ...]]
    p: dict[str, np.ndarray]
    nodes: int
    failure: Failure | None
    exhausted: bool
    message: str
    unorderable: tuple[int, ...] = ()
    budget_reached: bool = False


@dataclass
class _ZoneRelax:
    """What the relaxation of one zone needs (zone_bounds).

    T, S: per cooperative vehicle, (K+1,) arrival times at its knots under the fastest profile of
    the base speed and under braking at once to v_min (the earliest and the latest possible
    arrival at every knot). vlinks: per vehicle, (constraint index, other vehicle, own passage,
    other's passage) for every link of the zone that it is part of, one per piece of a link with
    pieces (problem.Link.parts); the index numbers the zone's (link, piece) constraints.
    """

    coop: dict[str, bool]
    T: dict[str, np.ndarray]
    S: dict[str, np.ndarray]
    vlinks: dict[str, list[tuple[int, str, Passage, Passage]]]


def zone_bounds(problem: Problem, base: Base = "max", deadline: Deadline | None = None) -> dict[int, _ZoneRelax]:
    """Bounds used by the relaxation that prunes the tree (_ZoneOrders).

    Cooperative vehicles: the fastest profile of the base speed is pointwise fastest, so its
    arrival at a knot is the earliest possible and its time between two knots the least; braking
    at once to v_min gives the latest possible arrival. Non-cooperative vehicles: their fixed
    predicted times. deadline: read per vehicle (BudgetReached once passed; None: no limit).
    """
    deadline = deadline or Deadline.never()
    fast, slow = {}, {}
    for vid, m in problem.vehicles.items():
        deadline.check()
        fast[vid] = fastest_times(m, base)
        slow[vid] = VehicleSchedule(m, problem_reach(problem, vid), np.full(m.K + 1, m.p_hi)).T
    out = {}
    for z in problem.zones:
        coop = {p.vehicle: p.cooperative for p in z.passages}
        vl: dict[str, list] = {v: [] for v in coop}
        i = 0
        for lk in z.links.values():
            for pa, pb in lk.parts:
                vl[lk.a].append((i, lk.b, pa, pb))
                vl[lk.b].append((i, lk.a, pb, pa))
                i += 1
        out[z.zone_id] = _ZoneRelax(coop, {v: fast[v] for v in coop if coop[v]}, {v: slow[v] for v in coop if coop[v]}, vl)
    return out


# The relaxation that prunes the tree (_ZoneOrders), in one zone: a vehicle v placed after a
# vehicle u it is linked to cannot enter the link's range before u has left it plus the margin
# (u's exit bounded below as follows); that entry must not be later than v's latest possible
# entry (the fixed entry of a non-cooperative one). A cooperative v that enters range L no earlier
# than r_L is, at any later knot k, no earlier than r_L + T(k) - T(k_in of L) (T the fastest
# profile: no profile covers the stretch faster), so its exit of each of its other ranges is
# bounded below by its fastest exit plus the largest such delay. Adding vehicles or zones only
# delays, so a prefix that fails here fails in every completion and every combination.
_MEMO_CAP = 8
"""Failed interface states remembered per set of placed vehicles (_ZoneOrders)."""


def _link_row(relax: _ZoneRelax, v: str, li: int, u: str, pv: Passage) -> tuple:
    """One of vehicle v's links as the relaxation reads it, its floats taken out of the arrays once
    (_ZoneOrders), as the plain tuple (li, other, k_in, fast_in, slow_in, fast_out, k_out, t_in,
    t_out, open_exit): the constraint index, the other vehicle, v's passage's knots, v's fastest and
    latest arrival at k_in and fastest at k_out (s; 0 for a non-cooperative v, which keeps its
    predicted times t_in, t_out), and whether its exit is cut by the horizon. A plain tuple because
    CPython specialises the unpacking of exact tuples only (a NamedTuple lost the gain)."""
    coop = relax.coop[v]
    fast_in = float(relax.T[v][pv.k_in]) if coop else 0.0
    slow_in = float(relax.S[v][pv.k_in]) if coop else 0.0
    fast_out = float(relax.T[v][pv.k_out]) if coop and not pv.open_exit else 0.0
    return (li, u, pv.k_in, fast_in, slow_in, fast_out, pv.k_out, pv.t_in, pv.t_out, pv.open_exit)


def _entry(coop: bool, fast_in: float, slow_in: float, t_in: float, req: float) -> float | None:
    """A vehicle's earliest entry (s) of a link's range when it must be at least req (s): between
    its fastest and latest arrival at the range (a cooperative vehicle), at its predicted t_in (a
    non-cooperative one); None when impossible (`_link_row`'s fields)."""
    if not coop:
        return t_in if t_in >= req - TIME_EPS_S else None
    e = max(fast_in, req)
    return e if e <= slow_in + TIME_EPS_S else None


def _prefix_max(delays: list[tuple[int, float]]):
    """k -> the largest delay of `delays` ((knot, delay) pairs) whose knot is at most k, 0.0 when
    none is."""
    if not delays:
        return lambda k: 0.0
    delays = sorted(delays, key=lambda kd: kd[0])
    knots = [k for k, _ in delays]
    best, run = [], 0.0
    for _, d in delays:
        run = max(run, d)
        best.append(run)
    return lambda k: best[i - 1] if (i := bisect.bisect_right(knots, k)) else 0.0


class _ZoneOrders:
    """The orders of one zone that pass the relaxation, in lexicographic order of the first order
    (so the later vehicles are reordered first), generated lazily by a depth-first search.

    Only the relative order of linked vehicles (pairs that conflict directly) constrains anything,
    so two orders that differ by swapping adjacent unlinked vehicles are the same answer. Only one
    order of each such class is generated: the lexicographically least in the rank of `first`
    (a vehicle is not placed right after a run of vehicles it is not linked to if one of them
    ranks after it; that word is not the least of its class: the Anisimov-Knuth normal form of a
    trace). For a zone where every pair is linked nothing is skipped.

    With pruning, the search carries the relaxed exit times of the placed vehicles' ranges that
    link to unplaced ones (the relaxation above) and prunes a prefix when a remaining vehicle can no
    longer enter in time, or when the same set of vehicles has already been placed with earlier or
    equal such exits and had no completion passing the relaxation (a completion's relaxation
    depends on the prefix only through that set and those exits; a subtree in which a class
    representative was skipped is never remembered as failed).
    """

    def __init__(self, z: ZoneProblem, first: tuple[str, ...], relax: _ZoneRelax, margin: float, prune: bool = True,
                 deadline: Deadline | None = None):
        self._deadline = deadline or Deadline.never()
        self.items: list[tuple[str, ...]] = []
        self._prune = prune
        self.done = False
        self._m = margin
        self._z = z
        self._rank = {v: i for i, v in enumerate(first)}
        self._failed: dict[frozenset, list[tuple[float, ...]]] = {}
        self._coop = relax.coop
        self._links = {v: [_link_row(relax, v, li, u, pv) for li, u, pv, _ in lst]
                       for v, lst in relax.vlinks.items()}
        n = 1 + max((row[0] for lst in self._links.values() for row in lst), default=-1)
        self._gen = self._dfs(tuple(first), (), [None] * n)

    def _place(self, v: str, placed, X: list) -> list | None:
        """X extended with v's relaxed exits of its links to unplaced vehicles; None if v cannot enter.

        X holds, per constraint index, the relaxed exit (s) of the placed vehicle of that link.
        """
        m, coop = self._m, self._coop[v]
        delays = []
        rows = self._links[v]
        for li, other, k_in, fast_in, slow_in, _, _, t_in, _, _ in rows:  # unpacked: the hot loop
            if other in placed:
                e = _entry(coop, fast_in, slow_in, t_in, X[li] + m)
                if e is None:
                    return None
                if coop:
                    delays.append((k_in, e - fast_in))
        later = _prefix_max(delays)
        X2 = list(X)
        for li, other, _, _, _, fast_out, k_out, _, t_out, open_exit in rows:
            if other in placed:
                continue
            if open_exit:
                X2[li] = math.inf
            elif not coop:
                X2[li] = t_out
            else:
                X2[li] = fast_out + later(k_out)
        return X2

    def _state(self, placed, X: list) -> tuple[float, ...]:
        links = self._links
        return tuple(X[li] for u in sorted(placed) for li, other, *_ in links[u] if other not in placed)

    def _dfs(self, rest, prefix, X):
        """Yield the orders completing prefix; return True when the subtree is not a proven failure."""
        if not rest:
            yield prefix
            return True
        self._deadline.check()
        placed = frozenset(prefix)
        state = None
        if self._prune:
            state = self._state(placed, X)
            for old in self._failed.get(placed, ()):
                if all(a <= b for a, b in zip(old, state)):
                    return False
            for v in rest:
                coop = self._coop[v]
                for li, other, _, fast_in, slow_in, _, _, t_in, _, _ in self._links[v]:
                    if other in placed and _entry(coop, fast_in, slow_in, t_in, X[li] + self._m) is None:
                        self._remember(placed, state)
                        return False
        alive = False
        rank, z = self._rank, self._z
        for i, v in enumerate(rest):
            skip = False
            for w in reversed(prefix):
                if z.linked(v, w):
                    break
                if rank[w] > rank[v]:
                    skip = True
                    break
            if skip:  # not the representative of its class; the subtree is not a proven failure
                alive = True
                continue
            X2 = self._place(v, placed, X) if self._prune else X
            if X2 is None:
                continue
            sub = yield from self._dfs(rest[:i] + rest[i + 1 :], prefix + (v,), X2)
            alive = alive or sub
        if not alive and self._prune:
            self._remember(placed, state)
        return alive

    def _remember(self, placed, state) -> None:
        lst = self._failed.setdefault(placed, [])
        if len(lst) < _MEMO_CAP:
            lst.append(state)

    def get(self, i: int) -> tuple[str, ...] | None:
        while len(self.items) <= i and not self.done:
            try:
                self.items.append(next(self._gen))
            except StopIteration:
                self.done = True
        return self.items[i] if i < len(self.items) else None


def search(problem: Problem, *, max_nodes: int, max_time_s: float, base: Base = "max", prune: bool = True,
           best_effort: bool = True, deadline: Deadline | None = None,
           arrivals: dict[int, dict[str, float]] | None = None) -> TreeResult:
    """Explore combinations of arrival orders (see module docstring) until one is feasible.

    Each zone's orders are enumerated by a depth-first search over order prefixes, pruned by a
    one-zone relaxation (a necessary condition, so no feasible order is lost);
    combinations of zones are visited like an odometer whose fastest digit is the zone with the
    highest T = mu - sigma. Each combination that survives is one node: a full schedule.

    Args:
        problem: from problem.build_problem.
        max_nodes: at most this many schedules are evaluated (PlannerConfig.max_nodes).
        max_time_s: wall-time budget (s) from the start of the search, when no deadline is given.
        base: 'max' (the draft) or 'nominal'.
        prune: use the relaxation (False: every order is a node; for tests and comparisons).
        best_effort: on failure, TreeResult.p is the best-effort schedule of the first
            combination; False leaves it empty (the planner builds its own fallback).
        deadline: the planner call's deadline for the search (plan/deadline.py); when it passes
            the answer is infeasible with budget_reached (and no best-effort schedule).
        arrivals: the arrival time (s from now) per zone id and vehicle that orders the first
            combination; None: the draft's, each vehicle's estimated arrival under `base`
            (schedule.estimated_arrivals). The paper resolver passes the arrivals predicted under
            the plan being flown, so the order it flies is tried first (commitment, paper.py).
    """
    deadline = deadline or Deadline.after(max_time_s).for_phase("search")
    progress = _Progress()
    try:
        return _search(problem, max_nodes, base, prune, best_effort, deadline, progress, arrivals)
    except BudgetReached as reached:
        msg = f"infeasible ({reached}, {progress.nodes} node(s))"
        return TreeResult(feasible=False, orders=progress.first, p={}, nodes=progress.nodes, failure=None,
                          exhausted=True, message=msg, budget_reached=True)


@dataclass
class _Progress:
    """How far `_search` got: schedules evaluated, the first combination (once known)."""

    nodes: int = 0
    first: dict[int, tuple[str, ...]] = field(default_factory=dict)


def _search(problem: Problem, max_nodes: int, base: Base, prune: bool, best_effort: bool, deadline: Deadline,
            progress: _Progress, arrivals: dict[int, dict[str, float]] | None = None) -> TreeResult:
    """`search` under its deadline, counting its progress.

    Raises:
        BudgetReached: the deadline passed.
    """
    deadline.check()
    first = first_orders(problem, arrivals if arrivals is not None else estimated_arrivals(problem, base))
    progress.first = first
    if not problem.zones:
        sc = schedule(problem, {}, base)
        return TreeResult(feasible=True, orders={}, p=sc.p, nodes=1, failure=None, exhausted=False, message="no zones")
    bounds = zone_bounds(problem, base, deadline)
    # zones with the highest T = mu - sigma are permuted first: they are the fastest digits
    digits = sorted(problem.zones, key=lambda z: (-z.priority, z.zone_id))
    lists = [_ZoneOrders(z, first[z.zone_id], bounds[z.zone_id], problem.plan_margin_s, prune, deadline)
             for z in digits]
    dead = [z for z, lst in zip(digits, lists) if lst.get(0) is None]
    if dead:
        z = dead[0]
        f = Failure(z.zone_id, tuple(p.vehicle for p in z.passages),
                    _head_on_prefix(z) + "no order of this zone fits the speed limits (relaxation)")
        res = _infeasible(problem, first, base, 0, f, False, best_effort, deadline)
        return replace(res, unorderable=tuple(sorted(zz.zone_id for zz in dead)))
    index = [0] * len(digits)
    last_fail: Failure | None = None
    while True:
        if progress.nodes >= max_nodes:
            return _infeasible(problem, first, base, progress.nodes, last_fail, True, best_effort, deadline)
        deadline.check()
        orders = {z.zone_id: lst.get(i) for z, lst, i in zip(digits, lists, index)}
        progress.nodes += 1
        sc = schedule(problem, orders, base, deadline=deadline)
        if sc.failure is None:
            return TreeResult(feasible=True, orders=orders, p=sc.p, nodes=progress.nodes, failure=None,
                              exhausted=False, message=f"feasible after {progress.nodes} node(s)")
        last_fail = sc.failure
        # odometer increment
        k = 0
        while k < len(digits):
            index[k] += 1
            if lists[k].get(index[k]) is not None:
                break
            index[k] = 0
            k += 1
        if k == len(digits):
            return _infeasible(problem, first, base, progress.nodes, last_fail, False, best_effort, deadline)


def _infeasible(problem: Problem, first: dict[int, tuple[str, ...]], base: Base, nodes: int,
                last_fail: Failure | None, exhausted: bool, best_effort: bool = True,
                deadline: Deadline | None = None) -> TreeResult:
    """The infeasible TreeResult: the first combination, its best-effort schedule (when asked
    for, under the deadline), and the message naming the last failure."""
    fb = (schedule(problem, first, base, best_effort=True, deadline=deadline) if best_effort or last_fail is None
          else Schedule({}, None))
    f = last_fail or fb.failure or Failure(-1, (), "no allowed order")
    zones = {z.zone_id: z for z in problem.zones}
    if f.zone_id in zones and len(f.vehicles) == 2:
        f = replace(f, reason=_head_on_prefix(zones[f.zone_id], f.vehicles) + f.reason)
    why = "search budget exhausted" if exhausted else "every arrival order fails"
    msg = f"infeasible ({why}, {nodes} node(s)): zone {f.zone_id}, vehicles {', '.join(f.vehicles)}: {f.reason}"
    return TreeResult(feasible=False, orders=first, p=fb.p, nodes=nodes, failure=f, exhausted=exhausted, message=msg)


def _head_on_prefix(z: ZoneProblem, vehicles: tuple[str, ...] | None = None) -> str:
    """"<HEAD_ON> (a, b); " for the zone's head-on pairs (only the pair `vehicles`, when given),
    else ""."""
    pairs = [k for k, lk in z.links.items() if lk.head_on and (vehicles is None or set(k) == set(vehicles))]
    return "".join(f"{HEAD_ON} ({a}, {b}); " for a, b in pairs)
