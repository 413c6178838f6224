"""Step A of the resolution (method.md section 4): a search tree over the arrival orders of the zones.

The planning problem (`build_problem`) puts knots along each cooperative vehicle's path: its
current position, the entry and exit of every conflict zone ahead of it, and the end of its
predicted cell sequence; every interval between two such breakpoints is split into
`segments_per_interval` equal segments. A fixed count per interval (rather than one segment per
cell) keeps the problem's shape constant from one replan to the next while the same zones are
ahead, so the QP can be warm-started (qp.py). The speed between knots follows the planning model
of kinematics.py (slowness linear in s).

Search (as in the draft):
- every cooperative vehicle starts at its maximum speed (accelerating from its current speed at
  a_max) and can only slow down;
- the first combination orders every zone by estimated arrival (at maximum speed; the predicted
  entry time for non-cooperative vehicles), earliest first;
- when a combination fails, the zone with the highest T_i = mu_i - sigma_i (eq. 10) is permuted
  first; inside a zone the orders are visited lexicographically, so the later vehicles are
  reordered first;
- a vehicle that must yield slows as little as possible and as late as possible: its speed cap
  dips at the zone entry (decelerating at a_max just before it, accelerating back after it),
  deepened to v_min and then widened backwards at v_min until it arrives late enough
  (`_yield`); the slowdown shifts its later zones, and the constraints are iterated to a fixed
  point, so a new profile cannot create an unresolved conflict in any zone of the problem (all
  zones of the detection, with or without a collision, take part);
- non-cooperative vehicles keep their predicted times: orders that swap two of them are skipped,
  and an order in which a cooperative vehicle must leave a zone before a non-cooperative one
  arrives fails when even its fastest profile does not;
- each zone's orders are enumerated by a depth-first search over order prefixes pruned by a
  one-zone relaxation (a necessary condition: no feasible order is lost, and the first feasible
  combination is the same as without pruning); a zone with no order passing it proves the
  problem infeasible at once;
- a budget of nodes (schedules evaluated) and wall time bounds the search; when it runs out the
  answer is infeasible, with a message naming the zone and vehicles of the last failure.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from testbed.errors import InputError
from testbed.plan.kinematics import accel_step, decel_reach, model_arrival_times, model_segment_times
from testbed.plan.types import Detection, VehicleState

SEGMENTS_PER_INTERVAL = 8
"""Model segments between two consecutive breakpoints of a vehicle (see module docstring)."""
TIME_PAD_S = 0.02
"""Extra margin (s) the tree and the QP keep above the requested one, for the difference between
the planning model and the flown profile (kinematics.py); the verification uses the requested
margin alone."""
ACCEL_SAFETY = 0.999
"""The tree and the QP plan with a_max * ACCEL_SAFETY, so that the QP's 1e-6 tolerance cannot exceed a_max."""


@dataclass(frozen=True)
class VehicleModel:
    """One cooperative vehicle's variables in the planning problem.

    Attributes:
        vehicle: id. s: (K+1,) knots (m), s[0] = current position. wind: along-path wind (m/s).
        p_lo, p_hi: slowness bounds 1 / (v_max + w), 1 / (v_min + w) (s/m).
        p0: current slowness (current speed clipped to the limits).
        p_ref: slowness of the nominal speed v_ref (clipped to the limits).
        c: (K,) a_max * d per segment (m^2/s^2), already scaled by ACCEL_SAFETY.
        t_ref: (K,) nominal stay times d / (v_ref + w) (s). weight: (K,) cost weight per segment.
        v_now: current airspeed after clipping (m/s).
    """

    vehicle: str
    s: np.ndarray
    wind: float
    p_lo: float
    p_hi: float
    p0: float
    p_ref: float
    c: np.ndarray
    t_ref: np.ndarray
    weight: np.ndarray
    v_now: float

    @property
    def K(self) -> int:
        return int(self.s.size - 1)


@dataclass(frozen=True)
class Passage:
    """One vehicle's passage of a zone: knot indices for a cooperative vehicle, fixed times otherwise.

    Times are relative to the problem's t_now (s). For cooperative vehicles t_in/t_out are NaN.
    open_exit: the vehicle's predicted cell sequence ends inside the zone before its path ends,
    so the zone's true exit lies beyond the horizon (`build_problem`, truncated="strict"): such a
    vehicle can only pass the zone last.
    """

    vehicle: str
    cooperative: bool
    k_in: int = -1
    k_out: int = -1
    t_in: float = math.nan
    t_out: float = math.nan
    open_exit: bool = False


@dataclass(frozen=True)
class ZoneProblem:
    zone_id: int
    passages: tuple[Passage, ...]
    priority: float
    collision: bool

    def passage(self, vehicle: str) -> Passage:
        for p in self.passages:
            if p.vehicle == vehicle:
                return p
        raise KeyError(vehicle)


@dataclass(frozen=True)
class Problem:
    """The velocity-planning problem of one planning period.

    Attributes:
        t_now: absolute time (s) of knot 0 of every vehicle.
        margin_s: requested time margin of eq. 14 (s); plan_margin_s adds TIME_PAD_S.
        vehicles: model per planned cooperative vehicle id (sorted ids).
        zones: zones with at least two vehicles still ahead of (or inside) them.
    """

    t_now: float
    margin_s: float
    plan_margin_s: float
    vehicles: dict[str, VehicleModel]
    zones: tuple[ZoneProblem, ...]


def _knots(breaks: list[float], n_per: int) -> np.ndarray:
    b = np.unique(np.asarray(breaks, dtype=float))
    keep = np.concatenate(([True], np.diff(b) > 1e-6))
    b = b[keep]
    if b.size == 1:
        return b
    frac = np.arange(n_per) / n_per
    s = (b[:-1, None] + np.diff(b)[:, None] * frac[None, :]).ravel()
    return np.concatenate((s, b[-1:]))


def build_problem(
    detection: Detection,
    states: dict[str, VehicleState],
    t_now: float,
    margin_s: float,
    segments_per_interval: int = SEGMENTS_PER_INTERVAL,
    cost_unit_m: float = 10.0,
    truncated: str = "strict",
) -> Problem:
    """Turn a Detection and the vehicles' states into the planning problem.

    Every zone of the detection takes part (with or without a collision), so that a new profile
    is checked against every zone it could disturb. Zone visits already left behind (cooperative:
    s_out <= s now; non-cooperative: t_out <= t_now) are dropped; a zone keeps at least two visits
    or is dropped. A cooperative vehicle already inside a zone enters it at knot 0 (now).

    Args:
        detection: the detector's answer; states: VehicleState per vehicle id.
        t_now: absolute time (s) of the states. margin_s: time margin of eq. 14 (s).
        segments_per_interval: model segments between two breakpoints of a vehicle's path.
        truncated: how a zone visit cut by the prediction horizon is read (the vehicle's cell
            sequence ends inside the zone before its path does). "strict" (default): its exit is
            unknown, so the vehicle may only pass that zone last (a head-on seen through a
            horizon shorter than the encounter stays infeasible instead of being "resolved" by
            the horizon's edge). "sequence_end": the end of the sequence counts as the exit (the
            detector's numbers taken literally; the next periods' predictions see further).
        cost_unit_m: length (m) of the cost's unit segment: a segment of length d has weight
            cost_unit_m / d, which makes J independent of the segmentation (a cell of that
            length counts once, as in eq. 11).

    Raises:
        InputError: a vehicle of a zone has no VehicleState (a vehicle whose detection role is
            "noncooperative" needs none).
    """
    visits: dict[str, list] = {}
    for z in detection.zones:
        for v in z.visits:
            visits.setdefault(v.vehicle, []).append(v)
    coop_ids = []
    is_coop: dict[str, bool] = {}
    for vid in sorted(visits):
        st = states.get(vid)
        if st is None:
            # a mobile obstacle needs no state: its predicted zone times are all that is used
            if detection.roles.get(vid) == "noncooperative":
                is_coop[vid] = False
                continue
            raise InputError(f"no VehicleState for vehicle {vid!r} of a conflict zone", key="states")
        is_coop[vid] = bool(st.cooperative)
        if st.cooperative:
            coop_ids.append(vid)

    models: dict[str, VehicleModel] = {}
    for vid in coop_ids:
        st = states[vid]
        s0 = float(st.s_m)
        breaks = [s0]
        for v in visits[vid]:
            for x in (v.s_in, v.s_out):
                if x > s0:
                    breaks.append(min(float(x), st.path_m))
        seq = detection.sequences.get(vid)
        if seq is not None and len(seq.s_out):
            breaks.append(min(float(seq.s_out[-1]), st.path_m))
        s = _knots(breaks, segments_per_interval)
        if s.size < 2:
            continue
        w = float(st.wind_along_mps)
        g_lo, g_hi = st.v_min + w, st.v_max + w
        if g_lo <= 0.0:
            raise InputError(f"{vid}: v_min + along-path wind must be positive (got {g_lo} m/s)", key="states")
        v_now = float(np.clip(st.v_mps, st.v_min, st.v_max))
        v_ref = float(np.clip(st.v_ref, st.v_min, st.v_max))
        d = np.diff(s)
        models[vid] = VehicleModel(
            vehicle=vid,
            s=s,
            wind=w,
            p_lo=1.0 / g_hi,
            p_hi=1.0 / g_lo,
            p0=1.0 / (v_now + w),
            p_ref=1.0 / (v_ref + w),
            c=st.a_max * ACCEL_SAFETY * d,
            t_ref=d / (v_ref + w),
            weight=cost_unit_m / d,
            v_now=v_now,
        )

    if truncated not in ("strict", "sequence_end"):
        raise ValueError(f"truncated must be 'strict' or 'sequence_end', got {truncated!r}")

    def open_exit(v) -> bool:
        if truncated != "strict":
            return False
        seq = detection.sequences.get(v.vehicle)
        if seq is None or v.k_last < len(seq.cells) - 1:
            return False
        st = states.get(v.vehicle)
        path_end = st.path_m if st is not None else math.inf
        return float(seq.s_out[-1]) < path_end - 1e-6

    zones = []
    for z in detection.zones:
        ps = []
        for v in z.visits:
            if is_coop[v.vehicle]:
                m = models.get(v.vehicle)
                if m is None or v.s_out <= m.s[0]:
                    continue
                k_in = int(np.argmin(np.abs(m.s - max(v.s_in, m.s[0]))))
                k_out = int(np.argmin(np.abs(m.s - min(v.s_out, m.s[-1]))))
                ps.append(Passage(v.vehicle, True, k_in=k_in, k_out=max(k_out, k_in), open_exit=open_exit(v)))
            else:
                if v.t_out <= t_now:
                    continue
                ps.append(Passage(v.vehicle, False, t_in=float(v.t_in - t_now), t_out=float(v.t_out - t_now),
                                  open_exit=open_exit(v)))
        if len(ps) >= 2:
            zones.append(ZoneProblem(z.zone_id, tuple(ps), float(z.arrival_mean_s - z.arrival_std_s), bool(z.collision)))
    return Problem(float(t_now), float(margin_s), float(margin_s) + TIME_PAD_S, models, tuple(zones))


# --- schedules: the fastest profiles under speed caps ----------------------------------------------


def envelope(m: VehicleModel, floor: np.ndarray) -> np.ndarray:
    """The fastest model profile (slowness per knot) with p >= floor, starting at p0.

    `floor` must already be clipped to what braking from p0 can reach (`reach`); then the
    answer starts exactly at p0 and meets the acceleration limit on every segment.
    """
    K = m.K
    p = np.empty(K + 1)
    p[0] = m.p0
    c = m.c
    for j in range(1, K + 1):
        p[j] = max(floor[j], accel_step(p[j - 1], c[j - 1]))
    for j in range(K - 1, 0, -1):
        q = accel_step(p[j + 1], c[j])
        if q > p[j]:
            p[j] = q
    return p


def reach(m: VehicleModel) -> np.ndarray:
    """(K+1,) largest slowness reachable at each knot by braking at the limit from now."""
    r = np.empty(m.K + 1)
    r[0] = m.p0
    for j in range(m.K):
        r[j + 1] = min(m.p_hi, decel_reach(r[j], m.c[j]))
    return r


@dataclass
class _VehicleSchedule:
    model: VehicleModel
    reach: np.ndarray
    floor: np.ndarray
    p: np.ndarray = field(init=False)
    T: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.floor = np.minimum(self.floor, self.reach)
        self.refresh()

    def refresh(self) -> None:
        self.p = envelope(self.model, self.floor)
        self.T = model_arrival_times(self.model.s, self.p)

    def _arrival(self, floor: np.ndarray, J: int) -> float:
        p = envelope(self.model, np.minimum(floor, self.reach))
        return float(model_arrival_times(self.model.s[: J + 1], p[: J + 1])[-1])

    def yield_to(self, J: int, t_req: float, best_effort: bool = False) -> bool:
        """Slow down so as to reach knot J no earlier than t_req (s); False when impossible.

        The cap is a dip at knot J, deepened to the slowest speed, then widened backwards at the
        slowest speed (knots J-n+1..J at p_hi, knot J-n at a level x found by bisection), so the
        slowdown is the smallest and the latest that suffices. With best_effort, an impossible
        request leaves the vehicle at its slowest reachable profile up to knot J.
        """
        if self.T[J] >= t_req:
            return True
        if J == 0:
            return False
        hi = self.model.p_hi

        def floor_for(n: int, x: float) -> np.ndarray:
            f = self.floor.copy()
            f[J - n + 1 : J + 1] = np.maximum(f[J - n + 1 : J + 1], hi)
            f[J - n] = max(f[J - n], x)
            return f

        # smallest n (knots at p_hi before J) such that the dip at level hi at knot J-n suffices
        lo_n, hi_n = 0, J - 1
        if self._arrival(floor_for(hi_n, hi), J) < t_req:
            if best_effort:
                self.floor = np.minimum(floor_for(hi_n, hi), self.reach)
                self.refresh()
            return False
        while lo_n < hi_n:
            mid = (lo_n + hi_n) // 2
            if self._arrival(floor_for(mid, hi), J) >= t_req:
                hi_n = mid
            else:
                lo_n = mid + 1
        n = lo_n
        x_lo, x_hi = float(self.floor[J - n]), hi
        t_hi = self._arrival(floor_for(n, x_hi), J)
        # stop once the arrival is within 1 ms above the request: slowing "as little as possible"
        for _ in range(60):
            if t_hi - t_req <= 1e-3 or x_hi - x_lo <= 1e-12 * x_hi:
                break
            mid = 0.5 * (x_lo + x_hi)
            t_mid = self._arrival(floor_for(n, mid), J)
            if t_mid >= t_req:
                x_hi, t_hi = mid, t_mid
            else:
                x_lo = mid
        self.floor = np.minimum(floor_for(n, x_hi), self.reach)
        self.refresh()
        return self.T[J] >= t_req - 1e-9


@dataclass(frozen=True)
class Failure:
    zone_id: int
    vehicles: tuple[str, ...]
    reason: str


@dataclass(frozen=True)
class Schedule:
    """Result of one node: profiles per vehicle (slowness per knot) and the first failure, if any."""

    p: dict[str, np.ndarray]
    failure: Failure | None


def base_floor(m: VehicleModel, base) -> np.ndarray:
    """Initial speed caps (slowness floor per knot) before any yielding.

    base: 'max' flies at v_max (the draft's tree), 'nominal' at v_ref (fcfs), or a dict of
    floors per vehicle id ((K+1,) slowness arrays, see `floors_from_profiles`).
    """
    if isinstance(base, dict):
        return np.clip(np.asarray(base[m.vehicle], dtype=float), m.p_lo, m.p_hi)
    level = m.p_lo if base == "max" else m.p_ref
    return np.full(m.K + 1, level)


def floors_from_profiles(problem: Problem, profiles: dict, fast: set[str] = frozenset()) -> dict[str, np.ndarray]:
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
    base: str = "max",
    best_effort: bool = False,
    max_sweeps: int | None = None,
) -> Schedule:
    """Evaluate one combination of arrival orders: the fastest profiles that respect them.

    For every zone and every consecutive pair (m, l) of its order, l must reach its entry knot at
    least plan_margin_s after m reaches its exit knot (eq. 14). Yielding only ever slows a
    vehicle down, so sweeping the constraints until none changes is a monotone fixed point; a
    cyclic combination ends with a vehicle that cannot slow down enough.

    Returns a Schedule whose failure is None when every constraint holds.
    """
    sch = {vid: _VehicleSchedule(m, reach(m), base_floor(m, base)) for vid, m in problem.vehicles.items()}
    margin = problem.plan_margin_s
    zones = {z.zone_id: z for z in problem.zones}
    n_pairs = sum(len(o) - 1 for o in orders.values())
    sweeps = max_sweeps if max_sweeps is not None else 4 * (n_pairs + 2)
    first_fail: Failure | None = None
    for _ in range(sweeps):
        changed = False
        for zid in sorted(orders):
            order = orders[zid]
            z = zones[zid]
            for a, b in zip(order[:-1], order[1:]):
                pa, pb = z.passage(a), z.passage(b)
                if pa.open_exit:
                    first_fail = first_fail or Failure(zid, (a, b), f"{a} leaves the zone beyond its prediction horizon, so it cannot pass before {b}")
                    if not best_effort:
                        return Schedule({v: s.p for v, s in sch.items()}, first_fail)
                    # best effort: yield at least to the end of what was predicted
                out_a = float(sch[a].T[pa.k_out]) if pa.cooperative else pa.t_out
                req = out_a + margin
                if not pb.cooperative:
                    if pb.t_in < req - 1e-9:
                        first_fail = first_fail or Failure(zid, (a, b), f"{a} cannot leave before non-cooperative {b} arrives")
                        if not best_effort:
                            return Schedule({v: s.p for v, s in sch.items()}, first_fail)
                    continue
                vs = sch[b]
                if vs.T[pb.k_in] < req - 1e-9:
                    ok = vs.yield_to(pb.k_in, req, best_effort)
                    if not ok:
                        first_fail = first_fail or Failure(zid, (a, b), f"{b} cannot slow down enough to enter after {a}")
                        if not best_effort:
                            return Schedule({v: s.p for v, s in sch.items()}, first_fail)
                    else:
                        changed = True
        if not changed:
            return Schedule({v: s.p for v, s in sch.items()}, first_fail)
    return Schedule({v: s.p for v, s in sch.items()}, first_fail or Failure(-1, tuple(sorted(sch)), "no fixed point (cyclic orders)"))


# --- the search over combinations --------------------------------------------------------------------


def estimated_arrivals(problem: Problem, base: str = "max") -> dict[int, dict[str, float]]:
    """Arrival (entry) time per zone and vehicle, relative to t_now: cooperative vehicles with no
    yielding under the base speed, non-cooperative ones as predicted."""
    T = {vid: _VehicleSchedule(m, reach(m), base_floor(m, base)).T for vid, m in problem.vehicles.items()}
    out = {}
    for z in problem.zones:
        out[z.zone_id] = {p.vehicle: (float(T[p.vehicle][p.k_in]) if p.cooperative else p.t_in) for p in z.passages}
    return out


def first_orders(problem: Problem, arrivals: dict[int, dict[str, float]]) -> dict[int, tuple[str, ...]]:
    """Earliest estimated arrival first in every zone (ties by id)."""
    return {zid: tuple(sorted(arr, key=lambda v: (arr[v], v))) for zid, arr in arrivals.items()}


@dataclass(frozen=True)
class TreeResult:
    """Step A's answer.

    Attributes:
        feasible: a combination was found. orders: its arrival order per zone (or the first one
        tried, when infeasible). p: slowness per knot per vehicle of its schedule (on failure:
        the best-effort schedule of the first combination). nodes: schedules evaluated.
        failure: the last failure met (None when feasible). exhausted: the budget ran out.
    """

    feasible: bool
    orders: dict[int, tuple[str, ...]]
    p: dict[str, np.ndarray]
    nodes: int
    failure: Failure | None
    exhausted: bool
    message: str


@dataclass(frozen=True)
class _Bounds:
    """Per vehicle and zone: earliest entry, latest possible entry, earliest exit, least occupancy (s)."""

    e_min: float
    e_max: float
    x_min: float
    occ_min: float


def zone_bounds(problem: Problem, base: str = "max") -> dict[int, dict[str, _Bounds]]:
    """Bounds used by the relaxation that prunes the tree (_ZoneOrders).

    Cooperative vehicles: earliest entry and exit and the least occupancy come from the fastest
    profile of the base speed (pointwise fastest, so its occupancy is the least), the latest entry
    from braking at once to v_min. Non-cooperative vehicles: their fixed predicted times.
    """
    fast, slow = {}, {}
    for vid, m in problem.vehicles.items():
        r = reach(m)
        fast[vid] = _VehicleSchedule(m, r, base_floor(m, base)).T
        slow[vid] = _VehicleSchedule(m, r, np.full(m.K + 1, m.p_hi)).T
    out = {}
    for z in problem.zones:
        b = {}
        for p in z.passages:
            if p.cooperative:
                T, S = fast[p.vehicle], slow[p.vehicle]
                b[p.vehicle] = _Bounds(float(T[p.k_in]), float(S[p.k_in]), float(T[p.k_out]), float(T[p.k_out] - T[p.k_in]))
            else:
                b[p.vehicle] = _Bounds(p.t_in, p.t_in, p.t_out, p.t_out - p.t_in)
            if p.open_exit:  # its exit is beyond the horizon: nobody can follow it
                b[p.vehicle] = _Bounds(b[p.vehicle].e_min, b[p.vehicle].e_max, math.inf, math.inf)
        out[z.zone_id] = b
    return out


# The relaxation that prunes the tree (_ZoneOrders): in one zone, the k-th vehicle of an order
# cannot enter before the (k-1)-th has left plus the margin, nor leave before its entry plus its
# least occupancy (or its earliest exit); these lower bounds must stay below each vehicle's
# latest possible entry (the fixed entry of a non-cooperative one). Adding vehicles or zones only
# delays, so a prefix that fails here fails in every completion and every combination.


class _ZoneOrders:
    """The orders of one zone that pass the relaxation, in lexicographic order of the first order
    (so the later vehicles are reordered first), generated lazily by a depth-first search.

    The search carries the relaxed exit time of the prefix (the relaxation above) and prunes a prefix
    when a remaining vehicle can no longer enter in time, or when the same set of vehicles has
    already been placed with an earlier or equal exit and had no completion (the relaxation of a
    completion depends on the prefix only through its set and its exit time). Non-cooperative
    vehicles are placed in their predicted order.
    """

    def __init__(self, z: ZoneProblem, first: tuple[str, ...], bounds: dict[str, _Bounds], margin: float, prune: bool = True):
        self.items: list[tuple[str, ...]] = []
        self._prune = prune
        self.done = False
        self._b = bounds
        self._m = margin
        self._coop = {p.vehicle: p.cooperative for p in z.passages}
        self._failed: dict[frozenset, float] = {}
        self._gen = self._dfs(tuple(first), (), -np.inf)

    def _dfs(self, rest, prefix, exit_prev):
        if not rest:
            yield prefix
            return
        b, m, coop = self._b, self._m, self._coop
        key = frozenset(prefix)
        if self._prune:
            if exit_prev >= self._failed.get(key, np.inf):
                return
            for v in rest:
                if max(b[v].e_min, exit_prev + m) > b[v].e_max + 1e-9:
                    self._failed[key] = min(self._failed.get(key, np.inf), exit_prev)
                    return
        found = False
        nc_next = min((b[v].e_min for v in rest if not coop[v]), default=np.inf)
        for i, v in enumerate(rest):
            bv = b[v]
            if not coop[v] and bv.e_min > nc_next:
                continue
            entry = max(bv.e_min, exit_prev + m)
            ex = bv.x_min if not coop[v] else max(bv.x_min, entry + bv.occ_min)
            for order in self._dfs(rest[:i] + rest[i + 1 :], prefix + (v,), ex):
                found = True
                yield order
        if not found and self._prune:
            self._failed[key] = min(self._failed.get(key, np.inf), exit_prev)

    def get(self, i: int) -> tuple[str, ...] | None:
        while len(self.items) <= i and not self.done:
            try:
                self.items.append(next(self._gen))
            except StopIteration:
                self.done = True
        return self.items[i] if i < len(self.items) else None


def search(problem: Problem, max_nodes: int = 2000, max_time_s: float = 1.0, base: str = "max", prune: bool = True) -> TreeResult:
    """Explore combinations of arrival orders (see module docstring) until one is feasible.

    Each zone's orders are enumerated by a depth-first search over order prefixes, pruned by a
    one-zone relaxation (a necessary condition, so no feasible order is lost);
    combinations of zones are visited like an odometer whose fastest digit is the zone with the
    highest T = mu - sigma. Each combination that survives is one node: a full schedule.

    Args:
        problem: from build_problem.
        max_nodes: at most this many schedules are evaluated.
        max_time_s: wall-time budget (s).
        base: 'max' (the draft) or 'nominal'.
        prune: use the relaxation (False: every order is a node; for tests and comparisons).
    """
    t0 = time.perf_counter()
    arrivals = estimated_arrivals(problem, base)
    first = first_orders(problem, arrivals)
    if not problem.zones:
        sc = schedule(problem, {}, base)
        return TreeResult(True, {}, sc.p, 1, None, False, "no zones")
    bounds = zone_bounds(problem, base)
    # zones with the highest T = mu - sigma are permuted first: they are the fastest digits
    digits = sorted(problem.zones, key=lambda z: (-z.priority, z.zone_id))
    lists = [_ZoneOrders(z, first[z.zone_id], bounds[z.zone_id], problem.plan_margin_s, prune) for z in digits]
    for z, lst in zip(digits, lists):
        if lst.get(0) is None:
            f = Failure(z.zone_id, tuple(p.vehicle for p in z.passages), "no order of this zone fits the speed limits (relaxation)")
            return _infeasible(problem, first, base, 0, f, False)
    index = [0] * len(digits)
    nodes = 0
    last_fail: Failure | None = None
    while True:
        if nodes >= max_nodes or time.perf_counter() - t0 > max_time_s:
            return _infeasible(problem, first, base, nodes, last_fail, True)
        orders = {z.zone_id: lst.get(i) for z, lst, i in zip(digits, lists, index)}
        nodes += 1
        sc = schedule(problem, orders, base)
        if sc.failure is None:
            return TreeResult(True, orders, sc.p, nodes, None, False, f"feasible after {nodes} node(s)")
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
            return _infeasible(problem, first, base, nodes, last_fail, False)


def _infeasible(problem, first, base, nodes, last_fail, exhausted) -> TreeResult:
    fb = schedule(problem, first, base, best_effort=True)
    f = last_fail or fb.failure or Failure(-1, (), "no allowed order")
    why = "search budget exhausted" if exhausted else "every arrival order fails"
    msg = f"infeasible ({why}, {nodes} node(s)): zone {f.zone_id}, vehicles {', '.join(f.vehicles)}: {f.reason}"
    return TreeResult(False, first, fb.p, nodes, f, exhausted, msg)


def schedule_cost(problem: Problem, p: dict[str, np.ndarray]) -> float:
    """J = sum_i sum_k w_k (t_ik - t_ik_ref)^2 (s^2) of model profiles p (eq. 11, segment-weighted)."""
    J = 0.0
    for vid, m in problem.vehicles.items():
        t = model_segment_times(m.s, p[vid])
        J += float(np.sum(m.weight * (t - m.t_ref) ** 2))
    return J
