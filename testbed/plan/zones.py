"""Conflict zones from the conflicts (conflicts.ConflictRects): pair zones, then their merging
(step 3 of detect).

A pair zone belongs to two vehicles: the cells of each in conflict with the other form maximal
runs of consecutive indices, runs linked by a conflict are joined (connected components), and a
vehicle's part of the zone is the index range from its first to its last conflicting cell. Pair
zones whose ranges overlap for a shared vehicle then merge into zones of three or more vehicles,
repeatedly, until no ranges overlap (detect.py's docstring has the definitions and the proof).
Vehicles are numbered 0..V-1 in the order of their sorted ids; cells by their index k into the
vehicle's CellSequence.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from testbed.plan.conflicts import ConflictRects, expand_ranges

class PairZones(NamedTuple):
    """Zones of pairs of vehicles, one row each (Z rows).

    Attributes:
        va, vb: (Z,) int vehicle numbers of the pair, va < vb.
        ka0, ka1: (Z,) inclusive range of va's cell indices in the zone.
        kb0, kb1: (Z,) inclusive range of vb's cell indices in the zone.
        sig: (Z,) the largest sigma_req of the zone's conflicts (cells).
    """

    va: np.ndarray
    ka0: np.ndarray
    ka1: np.ndarray
    vb: np.ndarray
    kb0: np.ndarray
    kb1: np.ndarray
    sig: np.ndarray

    def select(self, keep: np.ndarray) -> PairZones:
        """The rows where the (Z,) bool mask `keep` is True."""
        return PairZones(*(x[keep] for x in self))


def _components(n_nodes: int, ea: np.ndarray, eb: np.ndarray) -> np.ndarray:
    """Connected-component label (smallest node id) of each node of an undirected graph.

    Args:
        n_nodes: number of nodes; ea, eb: (E,) the two ends of each edge.

    Returns:
        (n_nodes,) int label of each node.
    """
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


def pair_zones(rects: ConflictRects, veh: np.ndarray, kidx: np.ndarray, n_veh: int,
               kmax: int) -> PairZones:
    """Group conflicts into zones of vehicle pairs.

    Args:
        rects: the conflicts as rectangles of consecutive cells (conflicts.ConflictRects; a
            single conflicting cell pair is a rectangle with a0 == a1 and b0 == b1).
        veh: (N,) vehicle number of each cell; kidx: (N,) its index in its vehicle's sequence.
        n_veh: number of vehicles V; kmax: the longest sequence (cells).

    Returns:
        The pair zones, ordered by (pair, first run of va).
    """
    pairs, pc = _dense_unique(veh[rects.a0] * n_veh + veh[rects.b0], n_veh * n_veh)
    stride = kmax + 2  # a run never continues from one pair's last index into the next pair
    size = pairs.size * stride
    # every cell of every rectangle conflicts: mark them all, by (pair, index in the sequence)
    len_a, len_b = rects.a1 - rects.a0 + 1, rects.b1 - rects.b0 + 1
    own_a, k_a = expand_ranges(kidx[rects.a0], len_a)
    own_b, k_b = expand_ranges(kidx[rects.b0], len_b)
    ua, inv_a = _dense_unique(pc[own_a] * stride + k_a, size)
    ub, inv_b = _dense_unique(pc[own_b] * stride + k_b, size)
    # a rectangle's cells are consecutive and all conflict, so they lie in one run on each
    # side: its first cell names the runs it links
    inv_a = inv_a[np.cumsum(len_a) - len_a]
    inv_b = inv_b[np.cumsum(len_b) - len_b]
    sreq = rects.sreq

    def runs(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(run of each key, first index, last index, pair) of the runs of consecutive keys."""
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
    return PairZones(pz // n_veh, ka0, ka1, pz % n_veh, kb0, kb1, sig)


def merge_pair_zones(pz: PairZones, n_veh: int) -> np.ndarray:
    """Merge pair zones whose ranges overlap for a shared vehicle, repeated to a fixed point.

    Each pass takes the hull of every (group, vehicle) range, sorts them by vehicle and start,
    and unites the groups of ranges that reach into one another (a range starting at or before
    the farthest end of the ranges before it, of the same vehicle). The fixed point does not
    depend on the order of the unions: groups whose hulls overlap must end in one zone.

    Args:
        pz: the pair zones (Z rows); n_veh: number of vehicles V.

    Returns:
        (Z,) the merged zone of each pair zone, labelled by its smallest row.
    """
    z = pz.va.size
    row = np.concatenate([np.arange(z), np.arange(z)])
    veh = np.concatenate([pz.va, pz.vb])
    k0 = np.concatenate([pz.ka0, pz.kb0])
    k1 = np.concatenate([pz.ka1, pz.kb1])
    stride = int(k1.max()) + 2
    lab = np.arange(z)
    while True:
        # the hull of each (group, vehicle), ordered by vehicle, then start
        hk, inv = np.unique(veh * z + lab[row], return_inverse=True)
        h0 = np.full(hk.size, stride); np.minimum.at(h0, inv, k0)
        h1 = np.full(hk.size, -1); np.maximum.at(h1, inv, k1)
        hv, hg = hk // z, hk % z
        order = np.lexsort((h0, hv))
        hv, h0, h1, hg = hv[order], h0[order], h1[order], hg[order]
        reach = np.maximum.accumulate(hv * stride + h1)  # farthest end so far, per vehicle
        joins = hv[1:] * stride + h0[1:] <= reach[:-1]
        ga, gb = hg[:-1][joins], hg[1:][joins]
        if np.all(ga == gb):
            return lab
        lab = _components(z, ga, gb)[lab]
