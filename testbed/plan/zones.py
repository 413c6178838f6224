"""Conflict zones from conflicting cell pairs: pair zones, then their merging (step 3 of detect).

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

Group = tuple[list[int], dict[int, list[int]]]
"""A merged zone: (the pair-zone rows it holds, {vehicle number: [k_first, k_last]} hull)."""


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


def pair_zones(a: np.ndarray, b: np.ndarray, sreq: np.ndarray, veh: np.ndarray,
               kidx: np.ndarray, n_veh: int, kmax: int) -> PairZones:
    """Group conflicting cell pairs into zones of vehicle pairs.

    Args:
        a, b: (P,) conflicting cells (indices into the N cells, veh[a] < veh[b]).
        sreq: (P,) sigma_req of each conflict (cells).
        veh: (N,) vehicle number of each cell; kidx: (N,) its index in its vehicle's sequence.
        n_veh: number of vehicles V; kmax: the longest sequence (cells).

    Returns:
        The pair zones, ordered by (pair, first run of va).
    """
    pairs, pc = _dense_unique(veh[a] * n_veh + veh[b], n_veh * n_veh)
    stride = kmax + 2  # a run never continues from one pair's last index into the next pair
    size = pairs.size * stride
    ua, inv_a = _dense_unique(pc * stride + kidx[a], size)
    ub, inv_b = _dense_unique(pc * stride + kidx[b], size)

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


def merge_pair_zones(pz_veh: list[tuple[int, int]],
                     pz_rng: list[tuple[tuple[int, int], tuple[int, int]]]) -> list[Group]:
    """Merge pair zones whose ranges overlap for a shared vehicle (repeated to a fixed point).

    Args:
        pz_veh: per pair zone, its (va, vb) vehicle numbers.
        pz_rng: per pair zone, ((ka0, ka1), (kb0, kb1)) its inclusive cell-index ranges.

    Returns:
        The merged zones (Group), each with the rows of its pair zones and its hull per vehicle.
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
