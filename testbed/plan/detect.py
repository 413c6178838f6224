"""Conflict detection on the grid: conflicts, conflict zones, collisions and vehicle roles.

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
tests/test_plan.py::test_only_directly_conflicting_pairs_are_ordered.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from testbed.geometry import closest_approach
from testbed.plan.grid import traverse
from testbed.plan.types import (
    CellSequence,
    Collision,
    ConflictZone,
    Detection,
    Trajectory,
    ZoneVisit,
)

MODES = ("paper", "encounter")
RUN_CAP = 6
"""Longest run of consecutive cells of one vehicle in one bucket handled as one block."""

# 26 neighbour offsets plus (0, 0, 0) of the bucket grid.
_OFFSETS = np.stack(
    np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), axis=-1
).reshape(-1, 3)


def _expand(lo: np.ndarray, cnt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For ranges [lo, lo + cnt): (owner range number, value) of every element, concatenated."""
    total = int(cnt.sum())
    own = np.repeat(np.arange(cnt.size), cnt)
    val = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt - lo, cnt)
    return own, val


def _conflict_pairs(cells: np.ndarray, veh: np.ndarray, sig: np.ndarray, safety_cells: float):
    """All conflicting cell pairs between different vehicles.

    The cells are cut into runs (consecutive cells of one vehicle inside one bucket of edge
    ceil(max sigma_req) cells); candidate run pairs come from the same or adjacent buckets, are
    pruned by their bounding boxes, and only then expanded to cell pairs.

    Args:
        cells: (N, 3) cell indices of every vehicle's sequence, concatenated by vehicle, each in
            sequence order.
        veh: (N,) vehicle number of each cell (non-decreasing).
        sig: (N,) the vehicle's spread at that cell (cells).
        safety_cells: sigma_safe (cells).

    Returns:
        (a, b, sigma_req): (P,) indices into the N cells with veh[a] < veh[b], and (P,) the
        required separation of each conflicting pair.
    """
    n = cells.shape[0]
    empty = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0))
    reach = float(2.0 * sig.max() + safety_cells)
    # gap < sigma_req needs |di| - 1 < sigma_req on every axis, i.e. |di| <= ceil(sigma_req):
    # with buckets of that edge, every partner is in the same or an adjacent bucket.
    edge = max(int(np.ceil(reach)), 1)
    bk = np.floor_divide(cells, edge)
    bk -= bk.min(axis=0) - 1
    dims = bk.max(axis=0) + 2
    key = (bk[:, 0] * dims[1] + bk[:, 1]) * dims[2] + bk[:, 2]
    new = np.ones(n, dtype=bool)
    new[1:] = (key[1:] != key[:-1]) | (veh[1:] != veh[:-1])
    # cap the run length so that run pairs can be expanded as fixed (RUN_CAP x RUN_CAP) blocks
    rs = np.flatnonzero(new)
    inrun = np.arange(n) - np.repeat(rs, np.diff(np.append(rs, n)))
    new |= inrun % RUN_CAP == 0
    rs = np.flatnonzero(new)
    rlen = np.diff(np.append(rs, n))
    rkey = key[rs]
    rveh = veh[rs]
    rlo = np.minimum.reduceat(cells, rs, axis=0)
    rhi = np.maximum.reduceat(cells, rs, axis=0)
    rsig = np.maximum.reduceat(sig, rs)

    order = np.argsort(rkey, kind="stable")
    skey = rkey[order]
    off = (_OFFSETS[:, 0] * dims[1] + _OFFSETS[:, 1]) * dims[2] + _OFFSETS[:, 2]
    nkey = (rkey[:, None] + off[None, :]).ravel()
    lo = np.searchsorted(skey, nkey, side="left")
    cnt = np.searchsorted(skey, nkey, side="right") - lo
    q, pos = _expand(lo, cnt)
    ra = q // off.size
    rb = order[pos]
    keep = rveh[ra] < rveh[rb]
    ra, rb = ra[keep], rb[keep]
    # bounding-box gap of the two runs: a lower bound of every cell gap between them
    g = np.maximum(np.maximum(rlo[rb] - rhi[ra], rlo[ra] - rhi[rb]) - 1, 0)
    lim = rsig[ra] + rsig[rb] + safety_cells
    keep = np.einsum("ij,ij->i", g, g) < lim * lim
    ra, rb = ra[keep], rb[keep]
    if ra.size == 0:
        return empty
    # Every cell of run ra against every cell of run rb, as (R, CAP, CAP) blocks. Slots past a
    # run's end point at a sentinel cell far from everything (index n for a, n + 1 for b, on
    # opposite sides), so they never conflict.
    j = np.arange(RUN_CAP)
    ia = rs[ra][:, None] + j[None, :]
    ia[j[None, :] >= rlen[ra][:, None]] = n
    ib = rs[rb][:, None] + j[None, :]
    ib[j[None, :] >= rlen[rb][:, None]] = n + 1
    far = np.float32(4.0 * (np.abs(cells).max() + reach + 1.0))
    gap2 = None
    spanned = np.maximum(rhi[rb] - rlo[ra], rhi[ra] - rlo[rb])  # (R, 3) largest |di| per axis
    for k in range(3):
        # where every |di| <= 1 on this axis there is no gap along it (axis 0 is always done,
        # so that the sentinel is seen)
        if k > 0 and np.all(spanned[:, k] <= 1):
            continue
        ck = np.append(cells[:, k].astype(np.float32), [far, -far])
        d = np.abs(ck[ia][:, :, None] - ck[ib][:, None, :])
        d -= 1
        np.maximum(d, 0, out=d)
        d *= d
        if gap2 is None:
            gap2 = d
        else:
            gap2 += d
    sg = np.append(sig.astype(np.float32), np.zeros(2, dtype=np.float32))
    sreq = sg[ia][:, :, None] + sg[ib][:, None, :]
    sreq += np.float32(safety_cells)
    sreq *= sreq
    sreq *= np.float32(1.0 + 1e-5)  # float32 rounding: keep a superset, decided exactly below
    c = gap2 < sreq  # gap < sigma_req, both non-negative
    r, x, y = np.nonzero(c)
    a, b = ia[r, x], ib[r, y]
    sr = sig[a] + sig[b] + safety_cells
    # gap2 holds integers, exact in float32 below 2**24 (gaps under 4096 cells)
    exact = gap2[r, x, y] < sr * sr
    return a[exact], b[exact], sr[exact]


def _components(n_nodes: int, ea: np.ndarray, eb: np.ndarray) -> np.ndarray:
    """Connected-component label (smallest node id) of each node of an undirected graph."""
    lab = np.arange(n_nodes)
    while True:
        m = np.minimum(lab[ea], lab[eb])
        new = lab.copy()
        np.minimum.at(new, ea, m)
        np.minimum.at(new, eb, m)
        new = new[new]
        if np.array_equal(new, lab):
            return lab
        lab = new


def _dense_unique(keys: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Sorted unique values of non-negative int keys < size, and the index of each key in them.

    A dense mark-and-rank replaces np.unique's sort when the key space is small.
    """
    if size > 8 * keys.size + (1 << 16):
        return np.unique(keys, return_inverse=True)
    mark = np.zeros(size, dtype=bool)
    mark[keys] = True
    u = np.flatnonzero(mark)
    rank = np.empty(size, dtype=np.int64)
    rank[u] = np.arange(u.size)
    return u, rank[keys]


def _pair_zones(a, b, sreq, veh, kidx, n_veh, kmax):
    """Group conflicting cell pairs into zones of vehicle pairs.

    Returns:
        (va, ka0, ka1, vb, kb0, kb1, sig): one row per pair zone; va < vb vehicle numbers, their
        inclusive cell-index ranges, and the largest sigma_req of the zone's conflicts.
    """
    pairs, pc = _dense_unique(veh[a] * n_veh + veh[b], n_veh * n_veh)
    stride = kmax + 2  # a run never continues from one pair's last index into the next pair
    size = pairs.size * stride
    ua, inv_a = _dense_unique(pc * stride + kidx[a], size)
    ub, inv_b = _dense_unique(pc * stride + kidx[b], size)

    def runs(u):
        new = np.ones(u.size, dtype=bool)
        new[1:] = np.diff(u) != 1
        rid = np.cumsum(new) - 1
        starts = np.flatnonzero(new)
        ends = np.append(starts[1:] - 1, u.size - 1)
        return rid, u[starts] % stride, u[ends] % stride, pairs[u[starts] // stride]

    rid_a, a0, a1, pa = runs(ua)
    rid_b, b0, b1, pb = runs(ub)
    na, nb = a0.size, b0.size
    # one edge per linked (run of a, run of b), with the largest sigma_req of its conflicts
    edges, inv_e = _dense_unique(rid_a[inv_a] * nb + rid_b[inv_b], na * nb)
    esig = np.zeros(edges.size)
    np.maximum.at(esig, inv_e, sreq)
    ea = edges // nb
    eb = edges % nb + na
    lab = _components(na + nb, ea, eb)
    comp_ids, comp = np.unique(lab, return_inverse=True)
    nc = comp_ids.size
    ca = comp[:na]
    cb = comp[na:]
    big = np.iinfo(np.int64).max
    ka0 = np.full(nc, big); ka1 = np.full(nc, -1)
    kb0 = np.full(nc, big); kb1 = np.full(nc, -1)
    np.minimum.at(ka0, ca, a0); np.maximum.at(ka1, ca, a1)
    np.minimum.at(kb0, cb, b0); np.maximum.at(kb1, cb, b1)
    pz = np.zeros(nc, dtype=np.int64)
    pz[ca] = pa
    sig = np.zeros(nc)
    np.maximum.at(sig, comp[ea], esig)
    return pz // n_veh, ka0, ka1, pz % n_veh, kb0, kb1, sig


def _merge(pz_veh: list[tuple[int, int]], pz_rng: list[tuple[tuple[int, int], tuple[int, int]]]):
    """Merge pair zones whose ranges overlap for a shared vehicle (repeated to a fixed point).

    Returns:
        A list of groups; each is (members: list of pair-zone rows, hull: dict vehicle -> [k0, k1]).
    """
    groups = [([i], {pz_veh[i][0]: list(pz_rng[i][0]), pz_veh[i][1]: list(pz_rng[i][1])})
              for i in range(len(pz_veh))]
    while True:
        intervals = sorted(
            (v, r[0], r[1], g) for g, (_, hull) in enumerate(groups) for v, r in hull.items()
        )
        parent = list(range(len(groups)))

        def find(x):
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
        if not merged:
            return groups
        new: dict[int, tuple[list[int], dict[int, list[int]]]] = {}
        for g, (members, hull) in enumerate(groups):
            r = find(g)
            tgt = new.setdefault(r, ([], {}))
            tgt[0].extend(members)
            for v, (k0, k1) in hull.items():
                if v in tgt[1]:
                    h = tgt[1][v]
                    h[0] = min(h[0], k0)
                    h[1] = max(h[1], k1)
                else:
                    tgt[1][v] = [k0, k1]
        groups = [new[r] for r in sorted(new)]


def _unique_rows(c: np.ndarray) -> np.ndarray:
    """Unique rows of an (M, 3) int array, in lexicographic order (np.unique(axis=0), faster)."""
    lo = c.min(axis=0)
    span = c.max(axis=0) - lo + 1
    key = ((c[:, 0] - lo[0]) * span[1] + (c[:, 1] - lo[1])) * span[2] + (c[:, 2] - lo[2])
    u = np.unique(key)
    z = u % span[2]
    y = (u // span[2]) % span[1]
    x = u // (span[2] * span[1])
    return np.stack([x + lo[0], y + lo[1], z + lo[2]], axis=1)


def _overlap(t_in_a, t_out_a, t_in_b, t_out_b, margin):
    """Whether two occupancy intervals overlap (or come closer than margin), and the interval.

    Intervals that only touch (one leaves at the instant the other enters) do not collide: at
    that instant both are on the boundary of cells outside each other's conflicts. A visit of
    zero duration (a one-sample trajectory) collides with any interval that contains it.
    """
    lo = max(t_in_a, t_in_b)
    hi = min(t_out_a, t_out_b)
    degenerate = t_in_a == t_out_a or t_in_b == t_out_b
    hit = (lo - hi < margin) if margin > 0 else (lo < hi or (degenerate and lo <= hi))
    return hit, min(lo, hi), max(lo, hi)


def detect(
    trajectories: Sequence[Trajectory],
    cell_m: float,
    safety_cells: float,
    mode: str = "encounter",
    time_margin_s: float = 0.0,
) -> Detection:
    """Conflicts, conflict zones, collisions and roles of a set of predicted trajectories.

    Args:
        trajectories: one per vehicle (unique ids; order does not matter).
        cell_m: grid cell edge (m), > 0.
        safety_cells: sigma_safe, the fixed safety distance (cells), >= 0.
        mode: "paper" (one spread per vehicle: its max over the horizon) or "encounter" (the
            spread while the vehicle is in the cell concerned).
        time_margin_s: occupancy intervals closer than this also collide (s), >= 0.

    Returns:
        Detection: sequences keyed by vehicle id; zones sorted by earliest entry time, then
        vehicle ids (zone_id = position); visits sorted by vehicle id; collisions sorted by
        (zone_id, a, b) with a < b; roles for every vehicle.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if not cell_m > 0:
        raise ValueError(f"cell_m must be > 0, got {cell_m}")
    if not safety_cells >= 0:
        raise ValueError(f"safety_cells must be >= 0, got {safety_cells}")
    if not time_margin_s >= 0:
        raise ValueError(f"time_margin_s must be >= 0, got {time_margin_s}")
    ids = [tr.vehicle for tr in trajectories]
    if len(set(ids)) != len(ids):
        raise ValueError(f"vehicle ids must be unique, got {ids}")
    trajs = sorted(trajectories, key=lambda tr: tr.vehicle)
    ids = [tr.vehicle for tr in trajs]
    nv = len(trajs)
    trav = traverse(trajs, cell_m)
    seqs: list[CellSequence] = [sq for sq, _ in trav]
    sequences = {sq.vehicle: sq for sq in seqs}
    roles = {tr.vehicle: ("free" if tr.cooperative else "noncooperative") for tr in trajs}
    if nv < 2:
        return Detection(sequences, (), (), roles)

    if mode == "paper":
        sig_v = [np.full(sq.cells.shape[0], float(np.max(tr.spread_m)) / cell_m)
                 for sq, tr in zip(seqs, trajs)]
    else:
        sig_v = [w / cell_m for _, w in trav]
    counts = np.array([sq.cells.shape[0] for sq in seqs])
    cells = np.concatenate([sq.cells for sq in seqs])
    sig = np.maximum(np.concatenate(sig_v), 0.0)
    veh = np.repeat(np.arange(nv), counts)
    kidx = np.arange(cells.shape[0]) - np.repeat(np.cumsum(counts) - counts, counts)

    a, b, sreq = _conflict_pairs(cells, veh, sig, float(safety_cells))
    if a.size == 0:
        return Detection(sequences, (), (), roles)
    va, ka0, ka1, vb, kb0, kb1, psig = _pair_zones(a, b, sreq, veh, kidx, nv, int(counts.max()))
    # Continued trajectories (extend_trajectory): a pair zone that one of the two vehicles enters
    # only after its prediction proper ends is beyond what was predicted and is dropped; the
    # others keep their cells beyond it, which gives them a known exit. Every conflict at a time
    # both vehicles are predicted lies in a kept pair zone (its ranges start at or before it).
    until = np.array([tr.predicted_until_s for tr in trajs], dtype=float)
    if np.isfinite(until).any():
        t_a = np.array([seqs[v].t_in[k] for v, k in zip(va.tolist(), ka0.tolist())])
        t_b = np.array([seqs[v].t_in[k] for v, k in zip(vb.tolist(), kb0.tolist())])
        keep = (t_a < until[va]) & (t_b < until[vb])
        if not keep.any():
            return Detection(sequences, (), (), roles)
        va, ka0, ka1, vb, kb0, kb1, psig = (x[keep] for x in (va, ka0, ka1, vb, kb0, kb1, psig))
    pz_veh = list(zip(va.tolist(), vb.tolist()))
    pz_rng = list(zip(zip(ka0.tolist(), ka1.tolist()), zip(kb0.tolist(), kb1.tolist())))
    groups = _merge(pz_veh, pz_rng)

    def visit_of(v: int, k0: int, k1: int) -> ZoneVisit:
        sq = seqs[v]
        return ZoneVisit(ids[v], int(k0), int(k1), float(sq.t_in[k0]), float(sq.t_out[k1]),
                         float(sq.s_in[k0]), float(sq.s_out[k1]))

    drafts = []
    for members, hull in groups:
        visits = [visit_of(v, *hull[v]) for v in sorted(hull)]
        # each directly conflicting pair's own ranges: the hull of its pair zones in the group
        prange: dict[tuple[int, int], list[int]] = {}
        for i in members:
            (va_, vb_), ((a0, a1), (b0, b1)) = pz_veh[i], pz_rng[i]
            r = prange.setdefault((va_, vb_), [a0, a1, b0, b1])
            r[0], r[1], r[2], r[3] = min(r[0], a0), max(r[1], a1), min(r[2], b0), max(r[3], b1)
        pkeys = sorted(prange)  # vehicle numbers follow the sorted ids, so this sorts by ids
        pairs = tuple((ids[va_], ids[vb_]) for va_, vb_ in pkeys)
        pvis = tuple((visit_of(va_, prange[(va_, vb_)][0], prange[(va_, vb_)][1]),
                      visit_of(vb_, prange[(va_, vb_)][2], prange[(va_, vb_)][3])) for va_, vb_ in pkeys)
        zcells = _unique_rows(np.concatenate([seqs[v].cells[hull[v][0]:hull[v][1] + 1]
                                              for v in sorted(hull)]))
        t_in = np.array([vi.t_in for vi in visits])
        drafts.append((float(t_in.min()), tuple(vi.vehicle for vi in visits), visits, zcells,
                       float(t_in.mean()), float(t_in.std()), float(psig[members].max()), pairs, pvis))
    drafts.sort(key=lambda d: (d[0], d[1]))

    zones, collisions = [], []
    for zid, (_, _, visits, zcells, mu, sd, zsig, pairs, pvis) in enumerate(drafts):
        hit_any = False
        # only the pairs whose cells conflict directly can collide (module docstring)
        for p, q in pvis:
            hit, t0, t1 = _overlap(p.t_in, p.t_out, q.t_in, q.t_out, time_margin_s)
            if hit:
                hit_any = True
                collisions.append(Collision(zid, p.vehicle, q.vehicle, t0, t1))
        zones.append(ConflictZone(zid, tuple(visits), zcells, mu, sd, zsig, hit_any, pairs, pvis))

    coop = {tr.vehicle: tr.cooperative for tr in trajs}
    direct = {c.a for c in collisions if coop[c.a]} | {c.b for c in collisions if coop[c.b]}
    for v in direct:
        roles[v] = "direct"
    for z in zones:
        if direct & set(z.vehicles):
            for v in z.vehicles:
                if roles[v] == "free":
                    roles[v] = "indirect"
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
    if t.size < 2 or s[-1] >= path_m - 1e-6:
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
    dts = np.arange(1, int(np.ceil(t_end / step - 1e-9)) + 1) * step
    dts[-1] = min(dts[-1], t_end)
    if dts.size > 1 and dts[-1] - dts[-2] <= 1e-9:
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


def min_distance(a: Trajectory, b: Trajectory) -> tuple[float, float]:
    """Exact minimum distance between two piecewise-linear mean trajectories over common times.

    Both are interpolated on the union of their sample times inside the common interval; on
    each sub-interval the relative position is linear in time, so the minimum is found in
    closed form.

    Returns:
        (d_min_m, t_at_s); (inf, nan) when the time spans do not overlap.
    """
    t0 = max(a.t[0], b.t[0])
    t1 = min(a.t[-1], b.t[-1])
    if t0 > t1:
        return float("inf"), float("nan")
    tt = np.union1d(a.t[(a.t >= t0) & (a.t <= t1)], b.t[(b.t >= t0) & (b.t <= t1)])
    tt = np.union1d(tt, [t0, t1])

    def at(tr: Trajectory) -> np.ndarray:
        return np.stack([np.interp(tt, tr.t, tr.pos[:, k]) for k in range(3)], axis=1)

    r = at(a) - at(b)
    if tt.size == 1:
        return float(np.linalg.norm(r[0])), float(tt[0])
    d, u = closest_approach(r)
    k = int(np.argmin(d))
    return float(d[k]), float(tt[k] + u[k] * (tt[k + 1] - tt[k]))


def min_distance_check(trajectories: Sequence[Trajectory]) -> dict[tuple[str, str], tuple[float, float]]:
    """`min_distance` of every pair (a < b by id): {(a, b): (d_min_m, t_at_s)}."""
    trs = sorted(trajectories, key=lambda tr: tr.vehicle)
    out = {}
    for i in range(len(trs)):
        for j in range(i + 1, len(trs)):
            out[(trs[i].vehicle, trs[j].vehicle)] = min_distance(trs[i], trs[j])
    return out
