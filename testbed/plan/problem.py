"""The velocity-planning problem of one planning period (`build_problem`).

The problem puts knots along each cooperative vehicle's path: its current position, the entry and
exit of every conflict zone ahead of it (and of every directly conflicting pair's range in it),
and the end of its predicted cell sequence; every interval between two such breakpoints is split
into `PlannerConfig.segments_per_interval` equal segments. A fixed count per interval (rather than
one segment per cell) keeps the problem's shape constant from one replan to the next while the
same zones are ahead, so the QP can be warm-started (qp.py). The speed between knots follows the
planning model of kinematics.py (slowness linear in s).

Every zone of the detection takes part (with or without a collision), so that a new profile is
checked against every zone it could disturb. Ordering constraints (eq. 14) apply only between the
vehicles of a zone that conflict directly (ConflictZone.pairs, `Link`), each over its own ranges
of that pair (`ZoneProblem.constraints`). The detector's guarantee is pairwise, so nothing is lost
(detect.py's docstring has the proof); two vehicles of a merged zone that never conflict are free
to pass it together.

Pairs on a shared path (in-trail, merges), and crossings. A pair whose two vehicles fly a shared
segment in the same direction, or cross with ranges long enough (pieces.py), is ordered piece by
piece: its link holds, per piece, a's passage of
a run of consecutive cells of its range and b's passage of the hull of b's cells that neighbour
that run (`Link.pieces`), and the constraint "the first leaves before the second enters" holds in
every piece instead of over the whole ranges. On one path that is a spacing the follower keeps
behind the leader (about sigma_req + PIECE_CELLS + 1 cells, plus the margin), where the whole
ranges would ask the leader to leave the whole shared path before the follower enters it:
infeasible once both are on it. Every piece's bounds are breakpoints (knots) of both vehicles.

Why the pieces keep the detector's guarantee. Take a time t, not a cell-boundary instant, at which
a is in cell i and b in cell j of their sequences, ca and cb neighbours (gap < sigma_req of the
pair of cells). By detect.py's proof, (i, j) is a conflict of the pair in one zone Z and i, j lie
in the pair's ranges there. The pieces partition a's range, so i lies in one piece P (a piece is
dropped only when no cell of b's range neighbours it, and i has the neighbour j); the conflict's
sigma_req is at most Z.sigma_req_cells, so j is a cell of b's range within that gap of a cell of
P: j lies in b's part of P. Then t lies in a's occupancy of P and in b's occupancy of its part, so
P's constraint (one occupancy ends, plus the margin, before the other begins) is broken. So when
every piece's constraint holds, the two are never in neighbouring cells, and the box-gap lemma
gives the distance (docs/detector.md). A piece that one vehicle has already left cannot hold such
a t any more and is dropped (tests/test_in_trail.py checks the property by brute force).

Pairs cut by the horizon. A range that ends at the vehicle's last predicted cell, before its path
ends, has no known exit. Read as the sequence's end (no open_exit), the other vehicle stays out of
its part until the last predicted time, which is what the guarantee over the horizon needs. That
is how a same-direction piece is read whatever `truncated` says (the next period can keep the
spacing whenever the follower can fly the leader's speed), and, by default (truncated="head_on"),
every crossing pair too: a crossing that enters view at the far end of the prediction is ordered
at once, one vehicle yielding over all that is predicted, and the next periods, which see the rest
of the zone, extend the yield (before, both exits were open and such a zone had no order until one
of them came into view: lanes_8 answered "infeasible" in a quarter of its periods for that alone).
The "strict" reading (an open exit, the vehicle may only pass last) stays for a pair on a shared
segment in opposite directions and for pairs of unknown geometry: a head-on seen through a short
horizon must not look resolved by the horizon's edge. Such a pair keeps its one constraint over the
whole ranges (`Link.head_on`): one must leave all of the shared segment before the other enters
it, and the search names the geometry when that fails (search.HEAD_ON).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from testbed.config import PlannerConfig, Truncation, choices
from testbed.errors import InternalError
from testbed.plan.deadline import Deadline
from testbed.plan.passages import Passage, Passages, order_extra_s
from testbed.plan.pieces import PairGeometry, link_geometries, pair_ranges, piece_ranges
from testbed.plan.tolerances import KNOT_EPS_M
from testbed.plan.types import ConflictZone, Detection, VehicleState, ZoneVisit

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
"""The tree and the QP plan with a_max * ACCEL_SAFETY, so that the QP's 1e-6 tolerance cannot
exceed a_max; the join of a kept plan to the current speed uses it too (verify.joined_profile)."""


@dataclass(frozen=True)
class SegmentModel:
    """One cooperative vehicle's variables in the planning problem: its path cut into segments.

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
        """The number of segments."""
        return int(self.s.size - 1)


@dataclass(frozen=True)
class Link:
    """A pair of a zone's vehicles whose cells conflict directly (ConflictZone.pairs, a < b), with
    each one's passage of its part of the zone for that pair (ConflictZone.pair_visits).

    Attributes:
        pieces: a pair on a shared path in the same direction (in-trail, merges; pieces.py):
            (passage of a, passage of b) per piece of the pair's ranges, a's pieces consecutive
            (module docstring); the order holds piece by piece. Empty: one constraint over
            (pa, pb), as the draft.
        head_on: the pair shares a segment of path in opposite directions (pieces.py).
    """

    a: str
    b: str
    pa: Passage
    pb: Passage
    pieces: tuple[tuple[Passage, Passage], ...] = ()
    head_on: bool = False

    @property
    def parts(self) -> tuple[tuple[Passage, Passage], ...]:
        """(passage of a, passage of b) per ordering constraint: the pieces, else the whole ranges."""
        return self.pieces or ((self.pa, self.pb),)


@dataclass(frozen=True)
class ZoneProblem:
    """One zone of the problem.

    Attributes:
        passages: one per vehicle still ahead of the zone (its whole visit, the hull of its pairs'
            ranges): used for estimated arrivals and the first order.
        priority: T = mu - sigma (eq. 10). collision: the detector's flag.
        links: the directly conflicting pairs among `passages`, keyed by (a, b), a < b, in the
            detector's order; only they are ordered (eq. 14 holds between the two vehicles of a
            link, over the link's own ranges).
    """

    zone_id: int
    passages: tuple[Passage, ...]
    priority: float
    collision: bool
    links: dict[tuple[str, str], Link] = field(default_factory=dict)
    _memo: dict[tuple[str, ...], list] = field(default_factory=dict, init=False, compare=False, repr=False)
    _pair_memo: dict[tuple[str, str], list] = field(default_factory=dict, init=False, compare=False, repr=False)

    def passage(self, vehicle: str) -> Passage:
        for p in self.passages:
            if p.vehicle == vehicle:
                return p
        raise KeyError(vehicle)

    def without_head_on(self) -> ZoneProblem | None:
        """The zone without its head-on links (and the vehicles left with no link), for the
        partial answer when it has no order (paper._resolve_partial); None when it has no head-on
        link or keeps no other."""
        links = {k: lk for k, lk in self.links.items() if not lk.head_on}
        if len(links) == len(self.links) or not links:
            return None
        linked = {v for k in links for v in k}
        return replace(self, passages=tuple(p for p in self.passages if p.vehicle in linked), links=links)

    @property
    def head_on_pairs(self) -> tuple[tuple[str, str], ...]:
        """The (a, b) keys of the zone's head-on links."""
        return tuple(k for k, lk in self.links.items() if lk.head_on)

    def linked(self, a: str, b: str) -> bool:
        """Whether vehicles a and b conflict directly in this zone."""
        key = (a, b) if a < b else (b, a)
        return key in self.links

    def constraints(self, order: tuple[str, ...]) -> list[tuple[str, str, Passage, Passage, float]]:
        """The ordering constraints of eq. 14 that an arrival order imposes in this zone.

        For every i < j with (order[i], order[j]) a link: (first, second, passage of the first,
        passage of the second, extra) over the link's ranges, one per piece of a link with pieces
        (Link.parts) that no other piece of the link implies (`_strongest`); the first must leave
        the margin plus extra (s, passages.order_extra_s: the pair's joint spread) before the
        second enters. Pairs that do not conflict directly are not constrained: the
        detector's guarantee is pairwise (docs/detector.md), so the order among them does not
        matter. Memoised per order (the tree and the QP ask for the same orders many times) and
        per ordered pair (the tree's orders share most of their pairs).
        """
        hit = self._memo.get(order)
        if hit is not None:
            return hit
        out = []
        for i in range(len(order)):
            for j in range(i + 1, len(order)):
                out.extend(self._ordered_pair(order[i], order[j]))
        self._memo[order] = out
        return out

    def _ordered_pair(self, x: str, y: str) -> list[tuple[str, str, Passage, Passage, float]]:
        """`constraints`' rows of x before y (empty when they are not linked), memoised."""
        hit = self._pair_memo.get((x, y))
        if hit is not None:
            return hit
        lm = self.links
        lk = lm.get((x, y)) or lm.get((y, x))
        rows = []
        if lk is not None:
            parts = [(pa, pb) if lk.a == x else (pb, pa) for pa, pb in lk.parts]
            rows = [(x, y, px, py, order_extra_s(px, py)) for px, py in _strongest(parts)]
        self._pair_memo[(x, y)] = rows
        return rows


def _strongest(parts: list[tuple[Passage, Passage]]) -> list[tuple[Passage, Passage]]:
    """The (first's passage, second's passage) pieces of one ordered pair that no other implies.

    A piece asks the first vehicle to leave its range (exit knot, or fixed exit time; an open exit
    is the latest) the margin plus its extra (passages.order_extra_s) before the second enters its
    own (entry knot or time). Times grow with the knot index along a path, so a piece whose exit
    is no later, whose entry is no earlier and whose extra is no larger than another's holds
    whenever that one does, and is dropped (of equal ones, the first is kept). Kept in the parts'
    order.
    """
    if len(parts) < 2:
        return parts
    extras = [order_extra_s(px, py) for px, py in parts]
    if any(e > 0.0 for e in extras):
        return _strongest_with_extras(parts, extras)

    def exit_key(p: Passage) -> float:
        return math.inf if p.open_exit else float(p.k_out if p.cooperative else p.t_out)

    def entry_key(p: Passage) -> float:
        return float(p.k_in if p.cooperative else p.t_in)

    ranked = sorted(range(len(parts)), key=lambda i: (-exit_key(parts[i][0]), entry_key(parts[i][1]), i))
    keep, lowest = set(), math.inf
    for i in ranked:
        e = entry_key(parts[i][1])
        if e < lowest:
            keep.add(i)
            lowest = e
    return [parts[i] for i in sorted(keep)]


def _strongest_with_extras(parts: list[tuple[Passage, Passage]], extras: list[float]
                           ) -> list[tuple[Passage, Passage]]:
    """`_strongest` when the pieces' extras differ: a piece is dropped when another one, kept,
    has an exit no earlier, an entry no later and an extra no smaller (the stronger ones are
    examined first, so of equal ones the first is kept)."""
    def key(i: int) -> tuple[float, float, float]:
        pa, pb = parts[i]
        ex = math.inf if pa.open_exit else float(pa.k_out if pa.cooperative else pa.t_out)
        return ex, float(pb.k_in if pb.cooperative else pb.t_in), extras[i]

    keys = [key(i) for i in range(len(parts))]
    ranked = sorted(range(len(parts)), key=lambda i: (-keys[i][0], keys[i][1], -keys[i][2], i))
    keep: list[int] = []
    for i in ranked:
        ex, en, e = keys[i]
        if not any(keys[j][0] >= ex and keys[j][1] <= en and keys[j][2] >= e for j in keep):
            keep.append(i)
    return [parts[i] for i in sorted(keep)]


@dataclass(frozen=True)
class Problem:
    """The velocity-planning problem of one planning period.

    Attributes:
        t_now: absolute time (s) of knot 0 of every vehicle.
        margin_s: requested time margin of eq. 14 (s); plan_margin_s adds TIME_PAD_S.
        slack_rate: the tree and the QP plan every constraint with an extra margin of this much
            per second from now to the first vehicle's exit (PlannerConfig.slack_rate, s/s), so
            that a plan still verifies (with margin_s alone) after the next periods' predictions
            have moved its windows a little; the extra shrinks as the encounter nears.
        vehicles: model per planned cooperative vehicle id (sorted ids).
        zones: zones with at least two vehicles still ahead of (or inside) them.
        reach_memo: each vehicle's reachable slowness per knot once computed (schedule.reach):
            every tree node's schedule starts from it.
    """

    t_now: float
    margin_s: float
    plan_margin_s: float
    vehicles: dict[str, SegmentModel]
    zones: tuple[ZoneProblem, ...]
    slack_rate: float = 0.0
    reach_memo: dict[str, np.ndarray] = field(default_factory=dict, init=False, compare=False, repr=False)


def build_problem(detection: Detection, states: dict[str, VehicleState], t_now: float,
                  config: PlannerConfig, deadline: Deadline | None = None) -> Problem:
    """Turn a Detection and the vehicles' states into the planning problem.

    Every zone of the detection takes part (with or without a collision). Zone visits already left
    behind (cooperative: s_out <= s now; non-cooperative: t_out <= t_now) are dropped; a zone keeps
    at least two visits or is dropped. A cooperative vehicle already inside a zone enters it at
    knot 0 (now).

    Args:
        detection: the detector's answer; states: VehicleState per vehicle id.
        t_now: absolute time (s) of the states.
        config: margin_s (eq. 14, s); segments_per_interval (model segments between two
            breakpoints of a vehicle's path); cost_unit_m (length, m, of the cost's unit segment:
            a segment of length d has weight cost_unit_m / d, which makes J independent of the
            segmentation: a cell of that length counts once, as in eq. 11); truncated (how a zone
            visit cut by the prediction horizon is read, the vehicle's cell sequence ending inside
            the zone before its path does: "strict" means its exit is unknown, so the vehicle may
            only pass that zone last, and a head-on seen through a horizon shorter than the
            encounter stays infeasible instead of being "resolved" by the horizon's edge;
            "sequence_end" counts the end of the sequence as the exit, the detector's numbers
            taken literally, the next periods' predictions seeing further; "head_on", the
            default, is "strict" for a pair on a shared segment in opposite directions (or of
            unknown geometry) and "sequence_end" for every other pair: module docstring).
        deadline: the planner call's deadline (plan/deadline.py), read per vehicle and per zone;
            None: no limit.

    Raises:
        BudgetReached: the deadline passed.
        InternalError: a vehicle of a zone has no VehicleState (a vehicle whose detection role is
            "noncooperative" needs none), or v_min + along-path wind is not positive (the scenario
            loader refuses such a wind): the caller broke the planner's preconditions.
        ValueError: config.truncated is not one of its choices.
    """
    if config.truncated not in choices(Truncation):
        raise ValueError(f"truncated must be one of {choices(Truncation)}, got {config.truncated!r}")
    deadline = deadline or Deadline.never()
    visits, pair_visits = _visits_by_vehicle(detection)
    is_coop = _cooperative(visits, detection, states)
    geoms = link_geometries(detection, deadline, config.pieces)
    ranges_of_pieces = piece_ranges(detection, geoms)
    models: dict[str, SegmentModel] = {}
    for vid in (v for v in sorted(visits) if is_coop[v]):
        deadline.check()
        seq = detection.sequences.get(vid)
        seq_end = float(seq.s_out[-1]) if seq is not None and len(seq.s_out) else None
        ranges = [(v.s_in, v.s_out) for v in visits[vid] + pair_visits.get(vid, [])] + ranges_of_pieces.get(vid, [])
        breaks = _breakpoints(states[vid], ranges, seq_end)
        m = _segment_model(vid, states[vid], breaks, config)
        if m is not None:
            models[vid] = m
    passages = Passages(detection, states, models, is_coop, float(t_now), config.truncated)
    zones = []
    for z in detection.zones:
        deadline.check()
        zp = _zone_problem(z, passages, geoms)
        if zp is not None:
            zones.append(zp)
    margin = float(config.margin_s)
    return Problem(t_now=float(t_now), margin_s=margin, plan_margin_s=margin + TIME_PAD_S,
                   slack_rate=float(config.slack_rate), vehicles=models,
                   zones=tuple(zones))


def _visits_by_vehicle(detection: Detection) -> tuple[dict[str, list[ZoneVisit]], dict[str, list[ZoneVisit]]]:
    """Every zone visit per vehicle, and every pair-range visit per vehicle (detection order)."""
    visits: dict[str, list[ZoneVisit]] = {}
    pair_visits: dict[str, list[ZoneVisit]] = {}
    for z in detection.zones:
        for v in z.visits:
            visits.setdefault(v.vehicle, []).append(v)
        for pv in z.pair_visits:
            for v in pv:
                pair_visits.setdefault(v.vehicle, []).append(v)
    return visits, pair_visits


def _cooperative(visits: dict, detection: Detection, states: dict[str, VehicleState]) -> dict[str, bool]:
    """Whether each vehicle of a zone is planned; a mobile obstacle (detection role
    "noncooperative") needs no state: its predicted zone times are all that is used."""
    is_coop: dict[str, bool] = {}
    for vid in sorted(visits):
        st = states.get(vid)
        if st is None:
            if detection.roles.get(vid) == "noncooperative":
                is_coop[vid] = False
                continue
            raise InternalError(f"no VehicleState for vehicle {vid!r} of a conflict zone")
        is_coop[vid] = bool(st.cooperative)
    return is_coop


def _breakpoints(st: VehicleState, ranges: list[tuple[float, float]], seq_end: float | None) -> list[float]:
    """The vehicle's position, every (entry, exit) of `ranges` (zone visits, pair ranges and
    pieces, m) ahead of it, and the end of its predicted sequence (seq_end, None without one),
    each capped at the path's end (m)."""
    s0 = float(st.s_m)
    breaks = [s0]
    for rng in ranges:
        for x in rng:
            if x > s0:
                breaks.append(min(float(x), st.path_m))
    if seq_end is not None:
        breaks.append(min(seq_end, st.path_m))
    return breaks


def _knots(breaks: list[float], n_per: int, max_segments: int | None = None) -> np.ndarray:
    """Knots: the unique breakpoints, each interval cut into n_per equal segments (fewer, but at
    least MIN_SEGMENTS_PER_INTERVAL, when the intervals are many: at most max_segments in all)."""
    b = np.unique(np.asarray(breaks, dtype=float))
    keep = np.concatenate(([True], np.diff(b) > KNOT_EPS_M))
    b = b[keep]
    if b.size == 1:
        return b
    if max_segments is not None:
        n_per = min(n_per, max(MIN_SEGMENTS_PER_INTERVAL, max_segments // (b.size - 1)))
    frac = np.arange(n_per) / n_per
    s = (b[:-1, None] + np.diff(b)[:, None] * frac[None, :]).ravel()
    return np.concatenate((s, b[-1:]))


def _segment_model(vid: str, st: VehicleState, breaks: list[float], config: PlannerConfig) -> SegmentModel | None:
    """The vehicle's model on the knots of its breakpoints; None when nothing lies ahead of it."""
    s = _knots(breaks, config.segments_per_interval, MAX_SEGMENTS_PER_VEHICLE)
    if s.size < 2:
        return None
    w = float(st.wind_along_mps)
    g_lo, g_hi = st.v_min + w, st.v_max + w
    if g_lo <= 0.0:
        raise InternalError(f"{vid}: v_min + along-path wind must be positive (got {g_lo} m/s)")
    v_now = float(np.clip(st.v_mps, st.v_min, st.v_max))
    v_ref = float(np.clip(st.v_ref, st.v_min, st.v_max))
    d = np.diff(s)
    return SegmentModel(
        vehicle=vid,
        s=s,
        wind=w,
        p_lo=1.0 / g_hi,
        p_hi=1.0 / g_lo,
        p0=1.0 / (v_now + w),
        p_ref=1.0 / (v_ref + w),
        c=st.a_max * ACCEL_SAFETY * d,
        t_ref=d / (v_ref + w),
        weight=config.cost_unit_m / d,
        v_now=v_now,
    )


def _zone_problem(z: ConflictZone, passages: Passages,
                  geoms: dict[tuple[int, str, str], PairGeometry]) -> ZoneProblem | None:
    """The zone as the problem sees it; None when fewer than two vehicles or no link are ahead.
    A same-direction pair (geoms) gets its pieces ahead of both vehicles (none left: no conflict
    lies ahead, the pair is not a link); an opposite-direction one is marked head-on."""
    strict_of: dict[str, bool] = {}
    for va, vb in pair_ranges(z):
        strict = passages.strict(geoms.get((z.zone_id, va.vehicle, vb.vehicle)))
        for v in (va.vehicle, vb.vehicle):
            strict_of[v] = strict_of.get(v, False) or strict
    ps = [p for p in (passages.of(v, strict_of.get(v.vehicle, True)) for v in z.visits) if p is not None]
    ahead = {p.vehicle for p in ps}
    links: dict[tuple[str, str], Link] = {}
    for va, vb in pair_ranges(z):
        if va.vehicle not in ahead or vb.vehicle not in ahead:
            continue
        geom = geoms.get((z.zone_id, va.vehicle, vb.vehicle))
        strict = passages.strict(geom)
        pa, pb = passages.of(va, strict), passages.of(vb, strict)
        if pa is None or pb is None:  # one of them has left its part of this pair's zone
            continue
        key = (va.vehicle, vb.vehicle)
        if key in links or not va.vehicle < vb.vehicle:
            raise InternalError(f"zone {z.zone_id}: pair {key} listed twice or not as (a, b) with a < b")
        if geom is not None and geom.pieces:
            strict = strict and geom.direction != "same"
            pieces = tuple((qa, qb) for qa, qb in ((passages.piece(va.vehicle, *ra, strict),
                                                    passages.piece(vb.vehicle, *rb, strict))
                                                   for ra, rb in geom.pieces) if qa is not None and qb is not None)
            if pieces:
                links[key] = Link(va.vehicle, vb.vehicle, pa, pb, pieces=pieces)
            continue
        links[key] = Link(va.vehicle, vb.vehicle, pa, pb,
                          head_on=geom is not None and geom.direction == "opposite")
    if len(ps) < 2 or not links:
        return None
    return ZoneProblem(zone_id=z.zone_id, passages=tuple(ps), priority=float(z.arrival_mean_s - z.arrival_std_s),
                       collision=bool(z.collision), links=links)
