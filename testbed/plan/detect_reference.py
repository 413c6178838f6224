"""The detector written out plainly: the reference that `detect` must match bit for bit.

`reference_detect` takes the same arguments and returns the same Detection as
`detect.detect`, computed step by step with loops over vehicle pairs, groups and zones where the
fast path works on whole arrays: the conflicting cell pairs by comparing every cell of each pair
of vehicles (no buckets), the merging of pair zones by repeated sweeps over Python groups, and
the zones, their pairs and their collisions one zone at a time. The cell sequences, the sigmas
and the pair zones come from the same functions as in `detect` (grid.traverse, spread.cell_sigma,
zones.pair_zones, fed here with single conflicting cell pairs instead of rectangles).

Used by tests/test_detect_reference.py (the fast path against this one on random and library
fleets) and benchmarks/detect_speed.py (its time beside the fast path's). Not for production
runs: its cost grows with the square of the number of cells of each pair of vehicles.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from testbed.config import BoxMode, SeparationConfig, SpreadMode, default_of
from testbed.plan.conflicts import ConflictRects
from testbed.plan.detect import _assign_roles, _check_arguments, _fleet_cells, _FleetCells
from testbed.plan.grid import box_gap2, traverse
from testbed.plan.spread import cell_sigma
from testbed.plan.types import (
    CellSequence,
    Collision,
    ConflictZone,
    Detection,
    Trajectory,
    ZoneVisit,
)
from testbed.plan.windows import EXTRA_BOUND, cells_collide, widened_bounds, widest_s, with_along
from testbed.plan.zones import PairZones, pair_zones

Group = tuple[list[int], dict[int, list[int]]]
"""A merged zone: (the pair-zone rows it holds, {vehicle number: [k_first, k_last]} hull)."""


def conflicting_cell_pairs(fleet: _FleetCells, safety_cells: float) -> ConflictRects:
    """Every conflicting cell pair of every pair of vehicles, each as a one-cell rectangle.

    Cells x (vehicle i) and y (vehicle j > i) conflict when the squared gap of their boxes
    (grid.box_gap2) is < sigma_req^2, sigma_req = sig[x] + sig[y] + safety_cells (float64).
    """
    first = np.cumsum(fleet.counts) - fleet.counts
    a_all, b_all, s_all = [], [], []
    for i in range(fleet.counts.size):
        for j in range(i + 1, fleet.counts.size):
            xa = np.arange(first[i], first[i] + fleet.counts[i])
            xb = np.arange(first[j], first[j] + fleet.counts[j])
            gap2 = box_gap2(fleet.lo[xa][:, None, :], fleet.hi[xa][:, None, :],
                            fleet.lo[xb][None, :, :], fleet.hi[xb][None, :, :])
            sr = fleet.sig[xa][:, None] + fleet.sig[xb][None, :] + safety_cells
            x, y = np.nonzero(gap2 < sr * sr)
            a_all.append(xa[x]); b_all.append(xb[y]); s_all.append(sr[x, y])
    a, b = np.concatenate(a_all), np.concatenate(b_all)
    return ConflictRects(a, a, b, b, np.concatenate(s_all))


def drop_unpredicted(pz: PairZones, seqs: list[CellSequence],
                     trajs: list[Trajectory]) -> PairZones:
    """The pair zones that both vehicles enter before their prediction proper ends (see
    detect._drop_unpredicted)."""
    until = np.array([tr.predicted_until_s for tr in trajs], dtype=float)
    if not np.isfinite(until).any():
        return pz
    t_a = np.array([seqs[v].t_in[k] for v, k in zip(pz.va.tolist(), pz.ka0.tolist())])
    t_b = np.array([seqs[v].t_in[k] for v, k in zip(pz.vb.tolist(), pz.kb0.tolist())])
    return pz.select((t_a < until[pz.va]) & (t_b < until[pz.vb]))


def _unite_overlapping(groups: list[Group]) -> tuple[list[int], bool]:
    """One pass of merging: groups whose hulls overlap for a shared vehicle are united.

    Returns:
        (root, merged): (G,) the smallest group number each group is united with, and whether
        any two groups were united.
    """
    intervals = sorted(
        (v, r[0], r[1], g) for g, (_, hull) in enumerate(groups) for v, r in hull.items()
    )
    parent = list(range(len(groups)))

    def find(x: int) -> int:
        """The root of group x (with path halving)."""
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    merged = False
    cur_v, cur_end, cur_g = None, None, None
    for v, k0, k1, g in intervals:
        if v == cur_v and k0 <= cur_end:
            ra, rb = find(cur_g), find(g)
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
                merged = True
            cur_end = max(cur_end, k1)
        else:
            cur_v, cur_end, cur_g = v, k1, g
    return [find(g) for g in range(len(groups))], merged


def _join(groups: list[Group], root: list[int]) -> list[Group]:
    """The groups with the same root joined into one (members concatenated in group order, hulls
    united per vehicle), ordered by root."""
    new: dict[int, Group] = {}
    for g, (members, hull) in enumerate(groups):
        tgt = new.setdefault(root[g], ([], {}))
        tgt[0].extend(members)
        for v, (k0, k1) in hull.items():
            if v in tgt[1]:
                h = tgt[1][v]
                h[0] = min(h[0], k0)
                h[1] = max(h[1], k1)
            else:
                tgt[1][v] = [k0, k1]
    return [new[r] for r in sorted(new)]


def merge_groups(pz_veh: list[tuple[int, int]],
                 pz_rng: list[tuple[tuple[int, int], tuple[int, int]]]) -> list[Group]:
    """Merge pair zones whose ranges overlap for a shared vehicle (repeated to a fixed point).

    Args:
        pz_veh: per pair zone, its (va, vb) vehicle numbers.
        pz_rng: per pair zone, ((ka0, ka1), (kb0, kb1)) its inclusive cell-index ranges.

    Returns:
        The merged zones (Group), each with the rows of its pair zones and its hull per vehicle,
        ordered by their smallest row.
    """
    groups: list[Group] = [
        ([i], {pz_veh[i][0]: list(pz_rng[i][0]), pz_veh[i][1]: list(pz_rng[i][1])})
        for i in range(len(pz_veh))
    ]
    while True:
        root, merged = _unite_overlapping(groups)
        if not merged:
            return groups
        groups = _join(groups, root)


def _visit(seqs: list[CellSequence], v: int, k0: int, k1: int) -> ZoneVisit:
    """Vehicle number v's visit of its cells k0..k1 (inclusive): times (s) and distances (m),
    widened by its along-track spread when it has one (windows.widened_bounds)."""
    s_in, s_out, t_in, t_out = (float(x[0]) for x in widened_bounds(seqs[v], np.array([k0]), np.array([k1])))
    return ZoneVisit(seqs[v].vehicle, int(k0), int(k1), t_in, t_out, s_in, s_out)


def _pair_ranges(members: list[int], pz_veh: list[tuple[int, int]],
                 pz_rng: list[tuple[tuple[int, int], tuple[int, int]]]
                 ) -> dict[tuple[int, int], list[int]]:
    """Each directly conflicting pair's own ranges in a merged zone: {(va, vb): [a0, a1, b0, b1]},
    the hull per vehicle of that pair's pair zones among `members` (inclusive cell indices)."""
    prange: dict[tuple[int, int], list[int]] = {}
    for i in members:
        (va_, vb_), ((a0, a1), (b0, b1)) = pz_veh[i], pz_rng[i]
        r = prange.setdefault((va_, vb_), [a0, a1, b0, b1])
        r[0], r[1], r[2], r[3] = min(r[0], a0), max(r[1], a1), min(r[2], b0), max(r[3], b1)
    return prange


def overlap(t_in_a: float, t_out_a: float, t_in_b: float, t_out_b: float,
            margin: float, extra: float = 0.0) -> tuple[bool, float, float]:
    """Whether two occupancy intervals overlap (or come closer than margin + extra), and the
    interval.

    Intervals that only touch (one leaves at the instant the other enters) do not collide; a
    visit of zero duration collides with any interval that contains it. Times, margin and extra
    (a bound on what the pair adds to the margin, windows.joint_extra_s) in s.
    """
    lo = max(t_in_a, t_in_b)
    hi = min(t_out_a, t_out_b)
    degenerate = t_in_a == t_out_a or t_in_b == t_out_b
    hit = (lo - hi < margin + extra) if (margin > 0 or extra > 0) else (lo < hi or (degenerate and lo <= hi))
    return hit, min(lo, hi), max(lo, hi)


def _zone(members: list[int], hull: dict[int, list[int]], pz_veh: list[tuple[int, int]],
          pz_rng: list[tuple[tuple[int, int], tuple[int, int]]], psig: np.ndarray,
          seqs: list[CellSequence]) -> ConflictZone:
    """One merged zone as a ConflictZone, numbered -1 and without collision (set later)."""
    ids = [sq.vehicle for sq in seqs]
    visits = [_visit(seqs, v, *hull[v]) for v in sorted(hull)]
    prange = _pair_ranges(members, pz_veh, pz_rng)
    pkeys = sorted(prange)  # vehicle numbers follow the sorted ids, so this sorts by ids
    pvis = tuple((_visit(seqs, va, prange[(va, vb)][0], prange[(va, vb)][1]),
                  _visit(seqs, vb, prange[(va, vb)][2], prange[(va, vb)][3]))
                 for va, vb in pkeys)
    cells = np.concatenate([seqs[v].cells[hull[v][0]:hull[v][1] + 1] for v in sorted(hull)])
    t_in = np.array([vi.t_in for vi in visits])
    return ConflictZone(-1, tuple(visits), np.unique(cells, axis=0), float(t_in.mean()),
                        float(t_in.std()), float(psig[members].max()), False,
                        tuple((ids[va], ids[vb]) for va, vb in pkeys), pvis)


def _number(zones: list[ConflictZone], time_margin_s: float, seqs: dict[str, CellSequence]
            ) -> tuple[list[ConflictZone], list[Collision]]:
    """The zones sorted by earliest entry time, then vehicle ids, numbered by position, with the
    collisions of their pairs (whole ranges overlapping, and a pair of neighbouring cells occupied
    together: windows.cells_collide)."""
    zones = sorted(zones, key=lambda z: (min(v.t_in for v in z.visits), z.vehicles))
    out, collisions = [], []
    for zid, z in enumerate(zones):
        hit_any = False
        for p, q in z.pair_visits:
            extra = EXTRA_BOUND * max(widest_s(seqs[p.vehicle]), widest_s(seqs[q.vehicle]))
            hit, t0, t1 = overlap(p.t_in, p.t_out, q.t_in, q.t_out, time_margin_s, extra)
            if hit and cells_collide(seqs[p.vehicle], (p.k_first, p.k_last), seqs[q.vehicle], (q.k_first, q.k_last),
                                     z.sigma_req_cells, time_margin_s):
                hit_any = True
                collisions.append(Collision(zid, p.vehicle, q.vehicle, t0, t1))
        out.append(ConflictZone(zid, z.visits, z.cells, z.arrival_mean_s, z.arrival_std_s,
                                z.sigma_req_cells, hit_any, z.pairs, z.pair_visits))
    return out, collisions


def reference_detect(
    trajectories: Sequence[Trajectory],
    cell_m: float,
    safety_cells: float,
    mode: SpreadMode = default_of(SeparationConfig, "spread"),
    time_margin_s: float = 0.0,
    boxes: BoxMode = default_of(SeparationConfig, "boxes"),
) -> Detection:
    """detect.detect computed plainly (module docstring); same arguments, same result."""
    _check_arguments(trajectories, cell_m, safety_cells, mode, time_margin_s, boxes)
    trajs = sorted(trajectories, key=lambda tr: tr.vehicle)
    trav = traverse(trajs, cell_m, boxes)
    seqs = [with_along(sq, tr) for (sq, _), tr in zip(trav, trajs)]
    sequences = {sq.vehicle: sq for sq in seqs}
    roles = {tr.vehicle: ("free" if tr.cooperative else "noncooperative") for tr in trajs}
    if len(trajs) < 2:
        return Detection(sequences, (), (), roles)
    fleet = _fleet_cells(seqs, [cell_sigma(mode, tr, w, cell_m) for tr, (_, w) in zip(trajs, trav)])
    rects = conflicting_cell_pairs(fleet, float(safety_cells))
    if rects.a0.size == 0:
        return Detection(sequences, (), (), roles)
    pz = pair_zones(rects, fleet.veh, fleet.kidx, len(trajs), int(fleet.counts.max()))
    pz = drop_unpredicted(pz, seqs, trajs)
    if pz.va.size == 0:
        return Detection(sequences, (), (), roles)
    pz_veh = list(zip(pz.va.tolist(), pz.vb.tolist()))
    pz_rng = list(zip(zip(pz.ka0.tolist(), pz.ka1.tolist()), zip(pz.kb0.tolist(), pz.kb1.tolist())))
    zones = [_zone(members, hull, pz_veh, pz_rng, pz.sig, seqs)
             for members, hull in merge_groups(pz_veh, pz_rng)]
    zones, collisions = _number(zones, time_margin_s, sequences)
    _assign_roles(roles, trajs, zones, collisions)
    return Detection(sequences, tuple(zones), tuple(collisions), roles)
