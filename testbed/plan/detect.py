"""Conflict detection on the grid: conflicts, conflict zones, collisions and vehicle roles.

`detect` is the entry point. The data flow, one module per step: trajectories -> cell sequences
with the spread in each cell (grid.py) -> sigma of each cell in cells, by spread mode (spread.py)
-> conflicting cell pairs (conflicts.py) -> pair zones, merged into zones (zones.py) -> the zones'
visits, collisions and the vehicles' roles (here). extend_trajectory (here) continues a
prediction along the known path before it is detected.

Definitions (method.md section 3; the decisions the draft leaves open are marked *):

- required separation of a pair (cells): sigma_req = sigma_i + sigma_j + sigma_safe, sigma being
  a spread (m) divided by cell_m. *Two modes:
  "paper": sigma_i is the largest spread of vehicle i over the whole horizon (one value per
  vehicle and iteration, as the draft); "encounter": sigma_i is the largest spread of vehicle i
  over the time its mean is inside the cell concerned, so each pair of cells gets its own
  sigma_req (tighter when the spread grows along the horizon, and never less safe: the spread
  at any instant the vehicle is in that cell is covered).
- neighbours: two cells whose box-to-box gap (grid.cell_gap) is < sigma_req. *The gap is the
  shortest distance between the closed cubes, so non-neighbours are at least sigma_req * cell_m
  apart point to point (the centre distance is not conservative: the draft's Fig. 4a).
- conflict: a cell of one vehicle and a neighbouring cell of another vehicle (space only: the
  times do not matter, a conflict zone without collision is still reported).
- conflict zone: for a pair, the cells of each vehicle in conflict with the other form maximal
  runs of consecutive indices; runs linked by a conflict are joined (connected components) and a
  vehicle's part of the zone is the index range from its first to its last conflicting cell
  (*gaps inside a component are included, so the range covers every conflicting cell). Zones of
  different pairs whose ranges overlap for a shared vehicle merge into one zone of three or more
  vehicles; merging repeats until no ranges overlap.
- pairs (ConflictZone.pairs, pair_visits): *the pairs of vehicles of a zone whose cells conflict
  directly, each with its own ranges: the hull, per vehicle, of the pair zones of that pair that
  went into the zone (a sub-range of the vehicle's visit). Two vehicles that reach a merged zone
  only through a third one (parallel paths both crossed by an intruder) are not a pair.
- collision: the two vehicles of a pair whose occupancy intervals [t_in, t_out] of the pair's
  ranges overlap; *with time_margin_s = m, intervals closer than m also collide. *Only pairs are
  checked (the draft reads "a vehicle may not enter a conflict zone while another vehicle is in
  it" for every vehicle of a zone; the guarantee is pairwise, so that reading only adds
  constraints between vehicles that can never be neighbours, see the proof below).
- roles: "noncooperative" for cooperative=False; else "direct" when in a collision; else
  "indirect" when it shares a zone with a direct vehicle (its path is cut by a direct one, so a
  new profile of the direct one can create a collision with it); else "free".

Guarantee (docs/detector.md): if no collision is reported between vehicles A and B, then at
every time of their common horizon they occupy non-neighbouring cells, so the distance between
their predicted means is >= sigma_req * cell_m, and the distance between any two points within
the spreads is >= sigma_safe * cell_m.

Proof that checking pairs (over their own ranges) suffices. Take a time t, not a cell-boundary
instant, at which A is inside cell ca (index i of its sequence) and B inside cell cb (index j),
and suppose ca and cb are neighbours. Then (i, j) is a conflicting cell pair of (A, B), so it lies
in one pair zone of (A, B): in A's run component and B's, whose ranges contain i and j. That pair
zone went into exactly one zone Z (merging only unites groups), so (A, B) is in Z.pairs and the
pair's ranges in Z, hulls over its pair zones in Z, contain i and j. Hence t lies in both
occupancy intervals of the pair's ranges, which overlap: a collision of (A, B) in Z is reported.
So when none is reported, ca and cb are not neighbours at any such t, and the box-gap lemma
(docs/detector.md section 3) gives the distance; the boundary instants follow by continuity.
Vehicles of a zone that are not a pair never come into neighbouring cells inside it, and any
conflict they have elsewhere is a pair of another zone, checked there. Nothing of the guarantee is
lost by not checking them. Its premise for the planner: for every pair of every zone, the vehicle
that passes first leaves its range of the pair (s_out) before the other enters its own (s_in).
Tests: tests/test_detect.py (zone coverage by pairs against a brute force, the separation
guarantee on random turning fleets, which holds merged zones with unlinked pairs),
tests/test_plan.py::test_only_directly_conflicting_pairs_are_ordered; tests/test_detect_reference.py
holds this fast path to the plain one of detect_reference.py, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from testbed.config import BoxMode, SeparationConfig, SpreadMode, choices, default_of
from testbed.plan.conflicts import conflict_rects, expand_ranges
from testbed.plan.grid import traverse
from testbed.plan.spread import cell_sigma, check_spread_mode
from testbed.plan.types import (
    CellSequence,
    Collision,
    ConflictZone,
    Detection,
    Trajectory,
    ZoneVisit,
)
from testbed.plan.windows import EXTRA_BOUND, cell_occupancy, cells_collide_pairs, widen_visits, widest_s, with_along
from testbed.plan.zones import PairZones, merge_pair_zones, pair_zones

PATH_END_TOL_M = 1e-6
"""extend_trajectory: a prediction that ends this close to the path's end (m) is not continued."""

STEP_COUNT_TOL = 1e-9
"""extend_trajectory: a continuation within this fraction of a sample interval of a whole number
of intervals gets no extra sample (float rounding of t_end / sample_s)."""

MIN_LAST_STEP_S = 1e-9
"""extend_trajectory: a last added sample this close (s) to the one before replaces it."""


class _FleetCells(NamedTuple):
    """Every vehicle's cell sequence concatenated in vehicle order (N cells, V vehicles).

    Attributes:
        cells: (N, 3) int cell indices.
        veh: (N,) vehicle number (0..V-1, non-decreasing).
        sig: (N,) the vehicle's spread at that cell (cells), >= 0.
        kidx: (N,) index of the cell in its vehicle's sequence.
        counts: (V,) number of cells of each vehicle; first: (V,) index of its first cell.
        t_in, t_out, s_in, s_out: (N,) the sequences' times (s) and distances (m).
        lo, hi: (N, 3) float corners of the cells' boxes (cells, CellSequence.boxes).
    """

    cells: np.ndarray
    veh: np.ndarray
    sig: np.ndarray
    kidx: np.ndarray
    counts: np.ndarray
    first: np.ndarray
    t_in: np.ndarray
    t_out: np.ndarray
    s_in: np.ndarray
    s_out: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


class _Visits(NamedTuple):
    """Visits of vehicles to merged zones (M visits), ordered by zone, then vehicle number.

    Attributes:
        zone: (M,) merged zone number (0..G-1); veh: (M,) vehicle number.
        k0, k1: (M,) first and last cell index (inclusive) in the vehicle's sequence.
    """

    zone: np.ndarray
    veh: np.ndarray
    k0: np.ndarray
    k1: np.ndarray


def _check_arguments(trajectories: Sequence[Trajectory], cell_m: float, safety_cells: float,
                     mode: str, time_margin_s: float, boxes: str) -> None:
    """Raise ValueError for an unknown mode or box, a bad number or duplicate vehicle ids."""
    check_spread_mode(mode)
    if boxes not in choices(BoxMode):
        raise ValueError(f"unknown boxes {boxes!r}: expected one of {', '.join(map(repr, choices(BoxMode)))}")
    if not cell_m > 0:
        raise ValueError(f"cell_m must be > 0, got {cell_m}")
    if not safety_cells >= 0:
        raise ValueError(f"safety_cells must be >= 0, got {safety_cells}")
    if not time_margin_s >= 0:
        raise ValueError(f"time_margin_s must be >= 0, got {time_margin_s}")
    ids = [tr.vehicle for tr in trajectories]
    if len(set(ids)) != len(ids):
        raise ValueError(f"vehicle ids must be unique, got {ids}")


def _fleet_cells(seqs: list[CellSequence], sig_v: list[np.ndarray]) -> _FleetCells:
    """Concatenate the V sequences and their (K_v,) sigmas (cells) into one fleet array."""
    counts = np.array([sq.cells.shape[0] for sq in seqs])
    first = np.cumsum(counts) - counts
    cells = np.concatenate([sq.cells for sq in seqs])
    sig = np.maximum(np.concatenate(sig_v), 0.0)
    veh = np.repeat(np.arange(len(seqs)), counts)
    kidx = np.arange(cells.shape[0]) - np.repeat(first, counts)
    return _FleetCells(cells, veh, sig, kidx, counts, first,
                       *(np.concatenate([getattr(sq, f) for sq in seqs])
                         for f in ("t_in", "t_out", "s_in", "s_out")),
                       np.concatenate([sq.boxes[0] for sq in seqs]),
                       np.concatenate([sq.boxes[1] for sq in seqs]))


def _drop_unpredicted(pz: PairZones, fleet: _FleetCells, trajs: list[Trajectory]) -> PairZones:
    """The pair zones that both vehicles enter before their prediction proper ends.

    Continued trajectories (extend_trajectory): a pair zone that one of the two vehicles enters
    only after its predicted_until_s is beyond what was predicted and is dropped; the others keep
    their cells beyond it, which gives them a known exit. Every conflict at a time both vehicles
    are predicted lies in a kept pair zone (its ranges start at or before it).
    """
    until = np.array([tr.predicted_until_s for tr in trajs], dtype=float)
    if not np.isfinite(until).any():
        return pz
    t_a = fleet.t_in[fleet.first[pz.va] + pz.ka0]
    t_b = fleet.t_in[fleet.first[pz.vb] + pz.kb0]
    return pz.select((t_a < until[pz.va]) & (t_b < until[pz.vb]))


def _hulls(key: np.ndarray, k0: np.ndarray, k1: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(unique keys, smallest k0, largest k1 of each): the hull of the ranges [k0, k1] that share
    a key, keys in increasing order."""
    u, inv = np.unique(key, return_inverse=True)
    h0 = np.full(u.size, np.iinfo(np.int64).max); np.minimum.at(h0, inv, k0)
    h1 = np.full(u.size, -1); np.maximum.at(h1, inv, k1)
    return u, h0, h1


def _zone_visits(pz: PairZones, zone: np.ndarray, n_veh: int) -> tuple[_Visits, _Visits,
                                                                        _Visits]:
    """The visits of every merged zone, and the visits of its directly conflicting pairs.

    Args:
        pz: the pair zones (Z rows); zone: (Z,) the merged zone number of each; n_veh: V.

    Returns:
        (visits, pair_a, pair_b): each vehicle's hull over the zone's pair zones; and per pair
        of the zone (P pairs, ordered by zone, then (va, vb)), the hull of each of its two
        vehicles over that pair's pair zones.
    """
    key, h0, h1 = _hulls(np.concatenate([zone * n_veh + pz.va, zone * n_veh + pz.vb]),
                         np.concatenate([pz.ka0, pz.kb0]), np.concatenate([pz.ka1, pz.kb1]))
    visits = _Visits(key // n_veh, key % n_veh, h0, h1)
    pkey = (zone * n_veh + pz.va) * n_veh + pz.vb
    pk, a0, a1 = _hulls(pkey, pz.ka0, pz.ka1)
    _, b0, b1 = _hulls(pkey, pz.kb0, pz.kb1)
    pzone = pk // (n_veh * n_veh)
    return visits, _Visits(pzone, pk // n_veh % n_veh, a0, a1), _Visits(pzone, pk % n_veh, b0, b1)


def _zone_visit_objects(vis: _Visits, seqs: list[CellSequence]) -> tuple[list[ZoneVisit], np.ndarray, np.ndarray]:
    """The visits as ZoneVisit objects, with their (M,) entry and exit times (s); ranges widened
    by the along-track spread of the sequences that have one (windows.widen_visits)."""
    s_in, s_out, t_in, t_out = widen_visits(seqs, vis.veh, vis.k0, vis.k1)
    objs = [ZoneVisit(seqs[v].vehicle, k0, k1, a, b, c, d) for v, k0, k1, a, b, c, d in zip(
        vis.veh.tolist(), vis.k0.tolist(), vis.k1.tolist(), t_in.tolist(), t_out.tolist(),
        s_in.tolist(), s_out.tolist())]
    return objs, t_in, t_out


def _zone_cells(vis: _Visits, fleet: _FleetCells, n_zones: int) -> list[np.ndarray]:
    """(C, 3) the unique cells of each zone's visits, in lexicographic order."""
    own, k = expand_ranges(vis.k0, vis.k1 - vis.k0 + 1)
    c = fleet.cells[fleet.first[vis.veh[own]] + k]
    zone = vis.zone[own]
    lo = c.min(axis=0)
    span = c.max(axis=0) - lo + 1
    size = float(n_zones) * float(np.prod(span.astype(float)))
    if size >= 2.0 ** 62:
        return [np.unique(c[zone == g], axis=0) for g in range(n_zones)]
    key = ((zone * span[0] + (c[:, 0] - lo[0])) * span[1] + (c[:, 1] - lo[1])) * span[2] \
        + (c[:, 2] - lo[2])
    if size <= 8 * key.size + (1 << 16):  # small key space: mark instead of sorting
        mark = np.zeros(int(size), dtype=bool)
        mark[key] = True
        u = np.flatnonzero(mark)
    else:
        u = np.unique(key)
    z = u % span[2] + lo[2]
    y = (u // span[2]) % span[1] + lo[1]
    x = (u // (span[2] * span[1])) % span[0] + lo[0]
    rows = np.stack([x, y, z], axis=1)
    bounds = np.searchsorted(u // (span[0] * span[1] * span[2]), np.arange(n_zones + 1))
    return [rows[bounds[g]:bounds[g + 1]].copy() for g in range(n_zones)]


def _collides(a_in: np.ndarray, a_out: np.ndarray, b_in: np.ndarray, b_out: np.ndarray,
              margin: float, extra: np.ndarray) -> np.ndarray:
    """(P,) whether occupancy intervals [a_in, a_out] and [b_in, b_out] (s) collide.

    They collide when they overlap or, with margin + extra > 0 (s; extra (P,) >= 0 a bound on
    what each pair adds to the margin, windows.joint_extra_s), come closer than that. Intervals
    that only touch (one leaves at the instant the other enters) do not collide: at that instant
    both are on the boundary of cells outside each other's conflicts. A visit of zero duration
    (a one-sample trajectory) collides with any interval that contains it.
    """
    lo = np.maximum(a_in, b_in)
    hi = np.minimum(a_out, b_out)
    plain = (lo < hi) | (((a_in == a_out) | (b_in == b_out)) & (lo <= hi))
    return np.where((margin > 0) | (extra > 0), lo - hi < margin + extra, plain)


def _zones_and_collisions(pz: PairZones, zone: np.ndarray, fleet: _FleetCells, seqs: list[CellSequence],
                          time_margin_s: float) -> tuple[list[ConflictZone], list[Collision]]:
    """The merged zones as ConflictZones sorted by earliest entry time, then vehicle ids (zone_id
    = position), and the collisions of their pairs (docstring of the module).

    Args:
        pz: the pair zones; zone: (Z,) the merged zone number of each (0..G-1).
        fleet: the fleet's cells; seqs: the cell sequences by vehicle number; time_margin_s: s.
    """
    n_zones = int(zone.max()) + 1
    vis, pa, pb = _zone_visits(pz, zone, len(seqs))
    visits, v_in, _ = _zone_visit_objects(vis, seqs)
    a_vis, a_in, a_out = _zone_visit_objects(pa, seqs)
    b_vis, b_in, b_out = _zone_visit_objects(pb, seqs)
    sig = np.full(n_zones, -np.inf); np.maximum.at(sig, zone, pz.sig)
    widest = np.array([widest_s(sq) for sq in seqs])
    extra = EXTRA_BOUND * np.maximum(widest[pa.veh], widest[pb.veh])
    hit = _collides(a_in, a_out, b_in, b_out, time_margin_s, extra)
    cand = np.flatnonzero(hit)  # the whole ranges overlap: is a pair of cells occupied together?
    if cand.size:
        hit[cand] = cells_collide_pairs(
            cell_occupancy(seqs), pa.veh[cand], np.stack([pa.k0[cand], pa.k1[cand]], axis=1),
            pb.veh[cand], np.stack([pb.k0[cand], pb.k1[cand]], axis=1), sig[pa.zone[cand]], time_margin_s)
    hit = hit.tolist()
    cells = _zone_cells(vis, fleet, n_zones)
    vb = np.searchsorted(vis.zone, np.arange(n_zones + 1)).tolist()
    pbnd = np.searchsorted(pa.zone, np.arange(n_zones + 1)).tolist()
    firsts = [float(v_in[vb[g]:vb[g + 1]].min()) for g in range(n_zones)]
    names = [tuple(v.vehicle for v in visits[vb[g]:vb[g + 1]]) for g in range(n_zones)]
    zones, collisions = [], []
    for zid, g in enumerate(sorted(range(n_zones), key=lambda g: (firsts[g], names[g]))):
        t_in = v_in[vb[g]:vb[g + 1]]
        pairs = range(pbnd[g], pbnd[g + 1])
        for p in pairs:
            if hit[p]:
                p_, q_ = a_vis[p], b_vis[p]
                lo, hi = max(p_.t_in, q_.t_in), min(p_.t_out, q_.t_out)
                collisions.append(Collision(zid, p_.vehicle, q_.vehicle, min(lo, hi), max(lo, hi)))
        zones.append(ConflictZone(
            zid, tuple(visits[vb[g]:vb[g + 1]]), cells[g], float(t_in.mean()), float(t_in.std()),
            float(sig[g]), any(hit[p] for p in pairs),
            tuple((a_vis[p].vehicle, b_vis[p].vehicle) for p in pairs),
            tuple((a_vis[p], b_vis[p]) for p in pairs)))
    return zones, collisions


def _assign_roles(roles: dict[str, str], trajs: list[Trajectory], zones: list[ConflictZone],
                  collisions: list[Collision]) -> None:
    """Mark the cooperative vehicles of a collision "direct" and the free vehicles sharing a zone
    with a direct one "indirect", in `roles` (module docstring)."""
    coop = {tr.vehicle: tr.cooperative for tr in trajs}
    direct = {c.a for c in collisions if coop[c.a]} | {c.b for c in collisions if coop[c.b]}
    for v in direct:
        roles[v] = "direct"
    for z in zones:
        if direct & set(z.vehicles):
            for v in z.vehicles:
                if roles[v] == "free":
                    roles[v] = "indirect"


def detect(
    trajectories: Sequence[Trajectory],
    cell_m: float,
    safety_cells: float,
    mode: SpreadMode = default_of(SeparationConfig, "spread"),
    time_margin_s: float = 0.0,
    boxes: BoxMode = default_of(SeparationConfig, "boxes"),
) -> Detection:
    """Conflicts, conflict zones, collisions and roles of a set of predicted trajectories.

    The steps: the cell sequences (grid.traverse), the spread of each cell (spread.py), the
    conflicting cell pairs (conflicts.py), the pair zones and their merging (zones.py), then the
    zones, their collisions and the roles (here).

    Args:
        trajectories: one per vehicle (unique ids; order does not matter).
        cell_m: grid cell edge (m), > 0.
        safety_cells: sigma_safe, the fixed safety distance (cells), >= 0.
        mode: a spread mode of `testbed.config.SpreadMode`: "paper" (one spread per vehicle: its
            max over the horizon) or "encounter" (the spread while the vehicle is in the cell
            concerned). Default: SeparationConfig's. An unknown mode raises ValueError.
        time_margin_s: occupancy intervals closer than this also collide (s), >= 0.
        boxes: what a cell is measured by (`testbed.config.BoxMode`): "path", the bounding box
            of the mean's path inside it, or "cells", the whole cube (the draft's). Default:
            SeparationConfig's.

    Returns:
        Detection: sequences keyed by vehicle id; zones sorted by earliest entry time, then
        vehicle ids (zone_id = position); visits sorted by vehicle id; collisions sorted by
        (zone_id, a, b) with a < b; roles for every vehicle.
    """
    _check_arguments(trajectories, cell_m, safety_cells, mode, time_margin_s, boxes)
    trajs = sorted(trajectories, key=lambda tr: tr.vehicle)
    trav = traverse(trajs, cell_m, boxes)
    seqs: list[CellSequence] = [with_along(sq, tr) for (sq, _), tr in zip(trav, trajs)]
    sequences = {sq.vehicle: sq for sq in seqs}
    roles = {tr.vehicle: ("free" if tr.cooperative else "noncooperative") for tr in trajs}
    if len(trajs) < 2:
        return Detection(sequences, (), (), roles)

    fleet = _fleet_cells(seqs, [cell_sigma(mode, tr, w, cell_m) for tr, (_, w) in zip(trajs, trav)])
    rects = conflict_rects(fleet.cells, fleet.veh, fleet.sig, float(safety_cells), (fleet.lo, fleet.hi))
    if rects.a0.size == 0:
        return Detection(sequences, (), (), roles)
    pz = pair_zones(rects, fleet.veh, fleet.kidx, len(trajs), int(fleet.counts.max()))
    pz = _drop_unpredicted(pz, fleet, trajs)
    if pz.va.size == 0:
        return Detection(sequences, (), (), roles)
    label = merge_pair_zones(pz, len(trajs))
    zone = np.unique(label, return_inverse=True)[1]  # numbered by their smallest row
    zones, collisions = _zones_and_collisions(pz, zone, fleet, seqs, time_margin_s)
    _assign_roles(roles, trajs, zones, collisions)
    return Detection(sequences, tuple(zones), tuple(collisions), roles)


def extend_trajectory(
    traj: Trajectory,
    path_points: Callable[[np.ndarray], np.ndarray],
    path_m: float,
    sample_s: float | None = None,
    max_extra_s: float | None = None,
) -> Trajectory:
    """The trajectory continued beyond its horizon along the vehicle's known path, to the path's end.

    Paths are fixed and known in full, so only the times beyond the horizon are unknown. The
    continuation flies the rest of the path at the last predicted along-path ground speed
    (s[-1] - s[-2]) / (t[-1] - t[-2]) with the last spread, sampled every `sample_s` (default:
    the last sample interval), the last sample exactly at the path's end. The first added segment
    goes from the last predicted mean to the path itself. With it, a zone that the horizon would
    cut has a known exit, so the planner's strict rule (a vehicle whose exit lies beyond the
    horizon may only pass last, tree.build_problem) is left for trajectories that are truly
    unknown beyond their horizon.

    The result's `predicted_until_s` is the end of the prediction proper; `detect` drops the pair
    zones that one of the two vehicles enters only after it (nothing was predicted there), and
    keeps the others with their cells beyond it (docs/detector.md 5b).

    What this assumes: beyond the horizon, the vehicle keeps its last predicted speed and stays
    within its last predicted spread. The detector's guarantee (docs/detector.md) holds beyond
    the horizon only under that assumption; the next periods' predictions replace the
    continuation as the horizon moves on.

    Args:
        traj: the predicted trajectory (T >= 2 samples, s non-decreasing, m).
        path_points: maps along-path distances (n,) m to ENU points (n, 3) m on the path
            (e.g. `testbed.guidance.PathGeometry.point_at`).
        path_m: the path's total length (m).
        sample_s: time between added samples (s), > 0.
        max_extra_s: continue at most this long beyond the horizon (s); None: to the path's end.

    Returns:
        A new Trajectory (same vehicle, limits and cooperative flag); `traj` itself when it
        already reaches the path's end, has fewer than two samples or no forward speed.
    """
    t, s = np.asarray(traj.t, dtype=float), np.asarray(traj.s, dtype=float)
    if t.size < 2 or s[-1] >= path_m - PATH_END_TOL_M:
        return traj
    dt_last = float(t[-1] - t[-2])
    g = float(s[-1] - s[-2]) / dt_last if dt_last > 0 else 0.0
    if not g > 0.0:
        return traj
    step = float(sample_s) if sample_s is not None else dt_last
    if not step > 0.0:
        raise ValueError(f"sample_s must be > 0, got {sample_s}")
    t_end = (path_m - float(s[-1])) / g
    if max_extra_s is not None:
        t_end = min(t_end, float(max_extra_s))
    if not t_end > 0.0:
        return traj
    dts = np.arange(1, int(np.ceil(t_end / step - STEP_COUNT_TOL)) + 1) * step
    dts[-1] = min(dts[-1], t_end)
    if dts.size > 1 and dts[-1] - dts[-2] <= MIN_LAST_STEP_S:
        dts = dts[:-1]
        dts[-1] = t_end
    s_new = np.minimum(float(s[-1]) + g * dts, path_m)
    pos_new = np.asarray(path_points(s_new), dtype=float).reshape(s_new.size, 3)
    spread = np.asarray(traj.spread_m, dtype=float)
    return Trajectory(
        traj.vehicle,
        np.concatenate((t, t[-1] + dts)),
        np.concatenate((np.asarray(traj.pos, dtype=float), pos_new)),
        np.concatenate((s, s_new)),
        np.concatenate((spread, np.full(s_new.size, float(spread[-1])))),
        traj.v_min,
        traj.v_max,
        traj.cooperative,
        min(float(traj.predicted_until_s), float(t[-1])),
    )
