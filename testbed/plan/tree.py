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
- non-cooperative vehicles keep their predicted times: an order of two linked ones other than
  their predicted one fails the relaxation, and an order in which a cooperative vehicle must
  leave a zone before a non-cooperative one arrives fails when even its fastest profile does not;
- ordering constraints (eq. 14) apply only between the vehicles of a zone that conflict
  directly (ConflictZone.pairs, `Link`), each over its own ranges of that pair: for every i < j of
  an order with (order[i], order[j]) a link, order[i] leaves before order[j] enters
  (`ZoneProblem.constraints`). The detector's guarantee is pairwise, so nothing is lost
  (detect.py's docstring has the proof); two vehicles of a merged zone that never conflict are
  free to pass it together. Orders that differ only by swapping adjacent unlinked vehicles impose
  the same constraints: one order per class is enumerated (`_ZoneOrders`);
- each zone's orders are enumerated by a depth-first search over order prefixes pruned by a
  one-zone relaxation (a necessary condition: no feasible order is lost, and the first feasible
  combination is the same as without pruning); a zone with no order passing it proves the
  problem infeasible at once (TreeResult.unorderable lists every such zone);
- a budget of nodes (schedules evaluated) and wall time bounds the search; when it runs out the
  answer is infeasible, with a message naming the zone and vehicles of the last failure.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from testbed.errors import InputError
from testbed.plan.kinematics import accel_step, decel_reach, model_arrival_times, model_segment_times
from testbed.plan.types import Detection, VehicleState

SEGMENTS_PER_INTERVAL = 8
"""Model segments between two consecutive breakpoints of a vehicle (see module docstring)."""
MAX_SEGMENTS_PER_VEHICLE = 64
"""When a vehicle has many breakpoints (one entry and one exit per directly conflicting pair of
each zone), its intervals get fewer segments, so that it has about this many in all; the
schedule's cost grows with the segment count (step A evaluates profiles knot by knot)."""
MIN_SEGMENTS_PER_INTERVAL = 2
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
class Link:
    """A pair of a zone's vehicles whose cells conflict directly (ConflictZone.pairs, a < b), with
    each one's passage of its part of the zone for that pair (ConflictZone.pair_visits)."""

    a: str
    b: str
    pa: Passage
    pb: Passage


@dataclass(frozen=True)
class ZoneProblem:
    """One zone of the problem.

    Attributes:
        passages: one per vehicle still ahead of the zone (its whole visit, the hull of its pairs'
            ranges): used for estimated arrivals and the first order.
        priority: T = mu - sigma (eq. 10). collision: the detector's flag.
        links: the directly conflicting pairs among `passages`; only they are ordered (eq. 14
            holds between the two vehicles of a link, over the link's own ranges).
    """

    zone_id: int
    passages: tuple[Passage, ...]
    priority: float
    collision: bool
    links: tuple[Link, ...] = ()

    def passage(self, vehicle: str) -> Passage:
        for p in self.passages:
            if p.vehicle == vehicle:
                return p
        raise KeyError(vehicle)

    def linked(self, a: str, b: str) -> bool:
        """Whether vehicles a and b conflict directly in this zone."""
        key = (a, b) if a < b else (b, a)
        return key in self._link_map

    @property
    def _link_map(self) -> dict[tuple[str, str], Link]:
        m = self.__dict__.get("_lm")
        if m is None:
            m = {(lk.a, lk.b): lk for lk in self.links}
            object.__setattr__(self, "_lm", m)
        return m

    def constraints(self, order: tuple[str, ...]) -> list[tuple[str, str, Passage, Passage]]:
        """The ordering constraints of eq. 14 that an arrival order imposes in this zone.

        For every i < j with (order[i], order[j]) a link: (first, second, passage of the first,
        passage of the second) over the link's ranges; the first must leave before the second
        enters. Pairs that do not conflict directly are not constrained: the detector's guarantee
        is pairwise (docs/detector.md), so the order among them does not matter.
        """
        lm = self._link_map
        out = []
        for i in range(len(order)):
            for j in range(i + 1, len(order)):
                x, y = order[i], order[j]
                lk = lm.get((x, y)) or lm.get((y, x))
                if lk is None:
                    continue
                px, py = (lk.pa, lk.pb) if lk.a == x else (lk.pb, lk.pa)
                out.append((x, y, px, py))
        return out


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


def _knots(breaks: list[float], n_per: int, max_segments: int | None = None) -> np.ndarray:
    """Knots: the unique breakpoints, each interval cut into n_per equal segments (fewer, but at
    least MIN_SEGMENTS_PER_INTERVAL, when the intervals are many: at most max_segments in all)."""
    b = np.unique(np.asarray(breaks, dtype=float))
    keep = np.concatenate(([True], np.diff(b) > 1e-6))
    b = b[keep]
    if b.size == 1:
        return b
    if max_segments is not None:
        n_per = min(n_per, max(MIN_SEGMENTS_PER_INTERVAL, max_segments // (b.size - 1)))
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
    pair_visits: dict[str, list] = {}
    for z in detection.zones:
        for v in z.visits:
            visits.setdefault(v.vehicle, []).append(v)
        for pv in z.pair_visits:
            for v in pv:
                pair_visits.setdefault(v.vehicle, []).append(v)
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
        for v in pair_visits.get(vid, ()):
            for x in (v.s_in, v.s_out):
                if x > s0:
                    breaks.append(min(float(x), st.path_m))
        seq = detection.sequences.get(vid)
        if seq is not None and len(seq.s_out):
            breaks.append(min(float(seq.s_out[-1]), st.path_m))
        s = _knots(breaks, segments_per_interval, MAX_SEGMENTS_PER_VEHICLE)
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

    def passage_of(v) -> Passage | None:
        """The passage of a visit, None when it is behind the vehicle."""
        if is_coop[v.vehicle]:
            m = models.get(v.vehicle)
            if m is None or v.s_out <= m.s[0]:
                return None
            k_in = int(np.argmin(np.abs(m.s - max(v.s_in, m.s[0]))))
            k_out = int(np.argmin(np.abs(m.s - min(v.s_out, m.s[-1]))))
            return Passage(v.vehicle, True, k_in=k_in, k_out=max(k_out, k_in), open_exit=open_exit(v))
        if v.t_out <= t_now:
            return None
        return Passage(v.vehicle, False, t_in=float(v.t_in - t_now), t_out=float(v.t_out - t_now),
                       open_exit=open_exit(v))

    zones = []
    for z in detection.zones:
        ps = [p for p in (passage_of(v) for v in z.visits) if p is not None]
        ahead = {p.vehicle for p in ps}
        if z.pairs:
            pvis = z.pair_visits if z.pair_visits else tuple((z.visit(a), z.visit(b)) for a, b in z.pairs)
        else:  # a zone without pairs (built by hand): every pair conflicts, over the whole visits
            vs = sorted(z.visits, key=lambda v: v.vehicle)
            pvis = tuple((vs[i], vs[j]) for i in range(len(vs)) for j in range(i + 1, len(vs)))
        links = []
        for va, vb in pvis:
            if va.vehicle not in ahead or vb.vehicle not in ahead:
                continue
            pa, pb = passage_of(va), passage_of(vb)
            if pa is None or pb is None:  # one of them has left its part of this pair's zone
                continue
            links.append(Link(va.vehicle, vb.vehicle, pa, pb))
        if len(ps) >= 2 and links:
            zones.append(ZoneProblem(z.zone_id, tuple(ps), float(z.arrival_mean_s - z.arrival_std_s),
                                     bool(z.collision), tuple(links)))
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
    # accel_step(x, c) <= x, so where the floor (forwards) or the current value (backwards) is
    # already at least the neighbour's slowness the step cannot bind and is not computed
    fl = floor.tolist()
    cl = c.tolist()
    pl = [float(m.p0)] + [0.0] * K
    for j in range(1, K + 1):
        prev = pl[j - 1]
        pl[j] = fl[j] if fl[j] >= prev else max(fl[j], accel_step(prev, cl[j - 1]))
    for j in range(K - 1, 0, -1):
        nxt = pl[j + 1]
        if pl[j] < nxt:
            q = accel_step(nxt, cl[j])
            if q > pl[j]:
                pl[j] = q
    p[:] = pl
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

    def yield_to(self, J: int, t_req: float, best_effort: bool = False, hold_to: int | None = None) -> bool:
        """Slow down so as to reach knot J no earlier than t_req (s); False when impossible.

        The cap is a dip at knot J, deepened to the slowest speed, then widened backwards at the
        slowest speed (knots J-n+1..J at p_hi, knot J-n at a level x found by bisection), so the
        slowdown is the smallest and the latest that suffices. With best_effort, an impossible
        request leaves the vehicle at its slowest reachable profile up to knot J and, when
        hold_to (its exit knot of that range) is given, as slow as it can be through the range
        up to it (also when J is 0: it is already in the range it should have entered later):
        it falls back from the vehicle it should have let pass instead of speeding up again.
        """
        if self.T[J] >= t_req:
            return True
        if J == 0:
            if best_effort and hold_to is not None and hold_to > 0:
                f = self.floor.copy()
                f[1 : hold_to + 1] = np.maximum(f[1 : hold_to + 1], self.model.p_hi)
                self.floor = np.minimum(f, self.reach)
                self.refresh()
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
                f = floor_for(hi_n, hi)
                if hold_to is not None and hold_to > J:  # and as slow as it can be through the range
                    f[J : hold_to + 1] = np.maximum(f[J : hold_to + 1], hi)
                self.floor = np.minimum(f, self.reach)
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

    For every zone and every linked pair (m, l), m before l in its order, l must reach its entry knot at
    least plan_margin_s after m reaches its exit knot (eq. 14). Yielding only ever slows a
    vehicle down, so sweeping the constraints until none changes is a monotone fixed point; a
    cyclic combination ends with a vehicle that cannot slow down enough.

    Returns a Schedule whose failure is None when every constraint holds.
    """
    sch = {vid: _VehicleSchedule(m, reach(m), base_floor(m, base)) for vid, m in problem.vehicles.items()}
    margin = problem.plan_margin_s
    zones = {z.zone_id: z for z in problem.zones}
    cons = {zid: zones[zid].constraints(o) for zid, o in orders.items()}
    n_pairs = sum(len(c) for c in cons.values())
    sweeps = max_sweeps if max_sweeps is not None else 4 * (n_pairs + 2)
    first_fail: Failure | None = None
    for _ in range(sweeps):
        changed = False
        for zid in sorted(orders):
            for a, b, pa, pb in cons[zid]:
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
                    ok = vs.yield_to(pb.k_in, req, best_effort, hold_to=pb.k_out)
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
        unorderable: ids of the zones that no order of their own passes (the relaxation proves
        each of them infeasible by itself; then no combination is tried).
    """

    feasible: bool
    orders: dict[int, tuple[str, ...]]
    p: dict[str, np.ndarray]
    nodes: int
    failure: Failure | None
    exhausted: bool
    message: str
    unorderable: tuple[int, ...] = ()


@dataclass
class _ZoneRelax:
    """What the relaxation of one zone needs (zone_bounds).

    T, S: per cooperative vehicle, (K+1,) arrival times at its knots under the fastest profile of
    the base speed and under braking at once to v_min (the earliest and the latest possible
    arrival at every knot). vlinks: per vehicle, (link index, other vehicle, own passage, other's
    passage) for every link of the zone that it is part of.
    """

    coop: dict[str, bool]
    T: dict[str, np.ndarray]
    S: dict[str, np.ndarray]
    vlinks: dict[str, list[tuple[int, str, Passage, Passage]]]


def zone_bounds(problem: Problem, base: str = "max") -> dict[int, _ZoneRelax]:
    """Bounds used by the relaxation that prunes the tree (_ZoneOrders).

    Cooperative vehicles: the fastest profile of the base speed is pointwise fastest, so its
    arrival at a knot is the earliest possible and its time between two knots the least; braking
    at once to v_min gives the latest possible arrival. Non-cooperative vehicles: their fixed
    predicted times.
    """
    fast, slow = {}, {}
    for vid, m in problem.vehicles.items():
        r = reach(m)
        fast[vid] = _VehicleSchedule(m, r, base_floor(m, base)).T
        slow[vid] = _VehicleSchedule(m, r, np.full(m.K + 1, m.p_hi)).T
    out = {}
    for z in problem.zones:
        coop = {p.vehicle: p.cooperative for p in z.passages}
        vl: dict[str, list] = {v: [] for v in coop}
        for i, lk in enumerate(z.links):
            vl[lk.a].append((i, lk.b, lk.pa, lk.pb))
            vl[lk.b].append((i, lk.a, lk.pb, lk.pa))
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

    def __init__(self, z: ZoneProblem, first: tuple[str, ...], relax: _ZoneRelax, margin: float, prune: bool = True):
        self.items: list[tuple[str, ...]] = []
        self._prune = prune
        self.done = False
        self._r = relax
        self._m = margin
        self._z = z
        self._rank = {v: i for i, v in enumerate(first)}
        self._failed: dict[frozenset, list[tuple[float, ...]]] = {}
        self._gen = self._dfs(tuple(first), (), {})

    def _entry(self, v: str, pv: Passage, req: float) -> float | None:
        """v's earliest entry of range pv when it must be at least req; None when impossible."""
        if not self._r.coop[v]:
            return pv.t_in if pv.t_in >= req - 1e-9 else None
        e = max(float(self._r.T[v][pv.k_in]), req)
        return e if e <= float(self._r.S[v][pv.k_in]) + 1e-9 else None

    def _place(self, v: str, placed, X: dict) -> dict | None:
        """X extended with v's relaxed exits of its links to unplaced vehicles; None if v cannot enter."""
        r, m = self._r, self._m
        delays = []
        for li, u, pv, pu in r.vlinks[v]:
            if u in placed:
                e = self._entry(v, pv, X[(u, li)] + m)
                if e is None:
                    return None
                if r.coop[v]:
                    delays.append((pv.k_in, e - float(r.T[v][pv.k_in])))
        X2 = dict(X)
        for li, u, pv, pu in r.vlinks[v]:
            if u in placed:
                continue
            if pv.open_exit:
                X2[(v, li)] = math.inf
            elif not r.coop[v]:
                X2[(v, li)] = pv.t_out
            else:
                d = max((dl for k, dl in delays if k <= pv.k_out), default=0.0)
                X2[(v, li)] = float(r.T[v][pv.k_out]) + max(d, 0.0)
        return X2

    def _state(self, placed, X: dict) -> tuple[float, ...]:
        r = self._r
        return tuple(X[(u, li)] for u in sorted(placed) for li, w, _, _ in r.vlinks[u] if w not in placed)

    def _dfs(self, rest, prefix, X):
        """Yield the orders completing prefix; return True when the subtree is not a proven failure."""
        if not rest:
            yield prefix
            return True
        placed = frozenset(prefix)
        state = None
        if self._prune:
            state = self._state(placed, X)
            for old in self._failed.get(placed, ()):
                if all(a <= b for a, b in zip(old, state)):
                    return False
            for v in rest:
                for li, u, pv, pu in self._r.vlinks[v]:
                    if u in placed and self._entry(v, pv, X[(u, li)] + self._m) is None:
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


def search(problem: Problem, max_nodes: int = 2000, max_time_s: float = 1.0, base: str = "max", prune: bool = True,
           best_effort: bool = True) -> TreeResult:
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
        best_effort: on failure, TreeResult.p is the best-effort schedule of the first
            combination; False leaves it empty (the planner builds its own fallback).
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
    dead = [z for z, lst in zip(digits, lists) if lst.get(0) is None]
    if dead:
        z = dead[0]
        f = Failure(z.zone_id, tuple(p.vehicle for p in z.passages), "no order of this zone fits the speed limits (relaxation)")
        res = _infeasible(problem, first, base, 0, f, False, best_effort)
        return replace(res, unorderable=tuple(sorted(zz.zone_id for zz in dead)))
    index = [0] * len(digits)
    nodes = 0
    last_fail: Failure | None = None
    while True:
        if nodes >= max_nodes or time.perf_counter() - t0 > max_time_s:
            return _infeasible(problem, first, base, nodes, last_fail, True, best_effort)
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
            return _infeasible(problem, first, base, nodes, last_fail, False, best_effort)


def _infeasible(problem, first, base, nodes, last_fail, exhausted, best_effort=True) -> TreeResult:
    fb = schedule(problem, first, base, best_effort=True) if best_effort or last_fail is None else Schedule({}, None)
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
