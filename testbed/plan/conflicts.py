"""Conflicting cells of pairs of vehicles, as rectangles of consecutive cells (step 2 of detect).

Input: the cell sequences of every vehicle concatenated (N cells), with each cell's box (the whole
cube or the bounding box of the mean's path inside it, CellSequence.boxes) and the spread sigma of
each cell in cells (plan/spread.py). A conflict is a pair of cells (x, y) of two different vehicles
whose box-to-box gap (grid.box_gap2) is < sigma_req = sigma[x] + sigma[y] + sigma_safe, the
definition in detect.py's docstring; it is decided on the squared gap:
gap2 < sigma_req * sigma_req, both in float64 (integers for whole cubes).

Output (ConflictRects): the conflicts grouped into rectangles, a run of consecutive cells
a0..a1 of one vehicle against a run b0..b1 of another, such that every conflict lies in a
rectangle and every cell of a rectangle conflicts with a cell of its other run. That is all the
pair zones need (zones.py): which cells of a vehicle conflict with the other, and which runs of
them are linked, with the largest sigma_req of the links.

How (docs/detector.md section 8): with buckets of edge ceil(max sigma_req) cells every partner of
a cell lies in the same or one of the 26 adjacent buckets. Each vehicle's sequence is cut into
runs (at most RUN_CAP consecutive cells inside one bucket). Run pairs of different vehicles in
adjacent buckets are decided on their bounding boxes where the boxes suffice: apart by more than
the largest sigma_req (no conflict) or, at their farthest, closer than the smallest (every cell
pair conflicts: one rectangle). Only the others are expanded, as (R, RUN_CAP, RUN_CAP) blocks
(compiled, `_block_hits`); a block whose conflicting cells are consecutive on both sides is one
rectangle, any other block gives one rectangle per conflicting cell pair (`_block_rects`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

RUN_CAP = 6
"""Longest run of consecutive cells of one vehicle in one bucket handled as one block. Shorter
runs let more run pairs be decided on their boxes alone but make more pairs; 4, 6 and 8 cost
about the same (6 fewest instructions, docs/detector.md section 8)."""

DENSE_BUCKETS = 4
"""The runs of each bucket are looked up in a table over every bucket of the grid when the grid
has at most this many buckets per lookup (else by binary search)."""

_OFFSETS = np.stack(
    np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), axis=-1
).reshape(-1, 3)
"""(27, 3) the 26 neighbour offsets of the bucket grid plus (0, 0, 0)."""


class ConflictRects(NamedTuple):
    """Conflicts of pairs of vehicles as rectangles of consecutive cells (M rectangles).

    Attributes:
        a0, a1: (M,) int first and last index (inclusive, into the N cells) of consecutive cells
            of one vehicle; b0, b1: the same for another vehicle, veh[a0] < veh[b0].
        sreq: (M,) the largest sigma_req of the conflicting cell pairs inside the rectangle
            (cells).

    Every conflicting cell pair (x, y) with veh[x] < veh[y] has a0 <= x <= a1 and b0 <= y <= b1
    for at least one rectangle; every cell of a0..a1 conflicts with a cell of b0..b1 and every
    cell of b0..b1 with a cell of a0..a1.
    """

    a0: np.ndarray
    a1: np.ndarray
    b0: np.ndarray
    b1: np.ndarray
    sreq: np.ndarray

    @staticmethod
    def concat(parts: list[ConflictRects]) -> ConflictRects:
        """The rectangles of several parts, in order."""
        return ConflictRects(*(np.concatenate(x) for x in zip(*parts)))


class _Runs(NamedTuple):
    """Runs of consecutive cells of one vehicle inside one bucket (R runs, in cell order).

    Per-axis arrays are (3, R), the long axis last, so that numpy's inner loops run over runs.

    Attributes:
        start: (R,) index of the run's first cell into the N cells.
        length: (R,) number of cells of the run, 1..RUN_CAP.
        key: (R,) bucket key of the run.
        veh: (R,) vehicle number of the run.
        lo_min, hi_max: (3, R) the hull of the run's cell boxes (cells); lo_max, hi_min: the
            largest lower and smallest upper corner of its boxes, which bound how far apart two
            of its boxes and another run's can be.
        sig_min, sig_max: (R,) smallest and largest sigma of the run's cells (cells).
    """

    start: np.ndarray
    length: np.ndarray
    key: np.ndarray
    veh: np.ndarray
    lo_min: np.ndarray
    hi_max: np.ndarray
    lo_max: np.ndarray
    hi_min: np.ndarray
    sig_min: np.ndarray
    sig_max: np.ndarray


def expand_ranges(lo: np.ndarray, cnt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For ranges [lo, lo + cnt): (owner range number, value) of every element, concatenated."""
    total = int(cnt.sum())
    own = np.repeat(np.arange(cnt.size), cnt)
    val = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt - lo, cnt)
    return own, val


def _bucket_keys(cells: np.ndarray, edge: int) -> tuple[np.ndarray, np.ndarray]:
    """Bucket of each cell, buckets being cubes of `edge` cells.

    Args:
        cells: (N, 3) int cell indices.
        edge: bucket edge (cells), >= 1.

    Returns:
        (key, dims): (N,) int scalar key of each cell's bucket and (3,) the extent of the bucket
        grid, padded by one bucket on every side so that the keys of the 26 adjacent buckets of
        any occupied bucket are distinct and never wrap.
    """
    bk = np.floor_divide(cells, edge)
    bk -= bk.min(axis=0) - 1
    dims = bk.max(axis=0) + 2
    key = (bk[:, 0] * dims[1] + bk[:, 1]) * dims[2] + bk[:, 2]
    return key, dims


def _runs(lo_t: np.ndarray, hi_t: np.ndarray, veh: np.ndarray, sig: np.ndarray, key: np.ndarray) -> _Runs:
    """Cut the cells into runs: a new run starts at a new vehicle, a new bucket, or after RUN_CAP
    cells, so that run pairs can be expanded as fixed (RUN_CAP x RUN_CAP) blocks.

    Args:
        lo_t, hi_t: (3, N) float corners of the cells' boxes (cells), one row per axis; veh: (N,)
        vehicle numbers; sig: (N,) sigma (cells); key: (N,) bucket keys (_bucket_keys).
    """
    n = veh.size
    new = np.ones(n, dtype=bool)
    new[1:] = (key[1:] != key[:-1]) | (veh[1:] != veh[:-1])
    rs = np.flatnonzero(new)
    inrun = np.arange(n) - np.repeat(rs, np.diff(np.append(rs, n)))
    new |= inrun % RUN_CAP == 0
    rs = np.flatnonzero(new)
    return _Runs(start=rs, length=np.diff(np.append(rs, n)), key=key[rs], veh=veh[rs],
                 lo_min=np.minimum.reduceat(lo_t, rs, axis=1), hi_max=np.maximum.reduceat(hi_t, rs, axis=1),
                 lo_max=np.maximum.reduceat(lo_t, rs, axis=1), hi_min=np.minimum.reduceat(hi_t, rs, axis=1),
                 sig_min=np.minimum.reduceat(sig, rs), sig_max=np.maximum.reduceat(sig, rs))


def _neighbour_run_pairs(runs: _Runs, dims: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of runs of different vehicles (veh[ra] < veh[rb]) in the same or adjacent buckets.

    The runs of each bucket are found in a table over all buckets when the bucket grid is small
    (DENSE_BUCKETS), else by binary search in the sorted keys.

    Returns:
        (ra, rb): (R,) run numbers of each pair.
    """
    order = np.argsort(runs.key, kind="stable")
    skey = runs.key[order]
    off = (_OFFSETS[:, 0] * dims[1] + _OFFSETS[:, 1]) * dims[2] + _OFFSETS[:, 2]
    nkey = (runs.key[:, None] + off[None, :]).ravel()
    n_buckets = int(np.prod(dims))
    if n_buckets <= DENSE_BUCKETS * max(nkey.size, 1024):
        per_bucket = np.bincount(skey, minlength=n_buckets)
        cnt = per_bucket[nkey]
        lo = (np.cumsum(per_bucket) - per_bucket)[nkey]
    else:
        lo = np.searchsorted(skey, nkey, side="left")
        cnt = np.searchsorted(skey, nkey, side="right") - lo
    q, pos = expand_ranges(lo, cnt)
    ra = q // off.size
    rb = order[pos]
    keep = runs.veh[ra] < runs.veh[rb]
    return ra[keep], rb[keep]


def _axis_gaps(runs: _Runs, ra: np.ndarray, rb: np.ndarray, lo: str, hi: str) -> np.ndarray:
    """(3, R) max(0, lo_b - hi_a, lo_a - hi_b) per axis of the run pairs, with the runs' corner
    fields named lo and hi."""
    lo_r, hi_r = getattr(runs, lo), getattr(runs, hi)
    d = np.maximum(np.take(lo_r, rb, axis=1) - np.take(hi_r, ra, axis=1),
                   np.take(lo_r, ra, axis=1) - np.take(hi_r, rb, axis=1))
    return np.maximum(d, 0.0)


def _decided_by_boxes(runs: _Runs, ra: np.ndarray, rb: np.ndarray, safety_cells: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Which run pairs the bounding boxes decide.

    Returns:
        (maybe, full): (R,) bool maybe: the hulls' gap (a lower bound of every cell gap
        between the runs) is < the largest sigma_req of their cells, so they may conflict;
        (R,) bool full: the largest gap any two of their boxes can have (an upper bound of
        every cell gap) is < the smallest sigma_req, so every cell pair conflicts. Both
        sigma_req bounds are exact: float addition is monotone.
    """
    near = _axis_gaps(runs, ra, rb, "lo_min", "hi_max")
    far = _axis_gaps(runs, ra, rb, "lo_max", "hi_min")
    hi_req = runs.sig_max[ra] + runs.sig_max[rb] + safety_cells
    lo_req = runs.sig_min[ra] + runs.sig_min[rb] + safety_cells
    maybe = (near * near).sum(axis=0) < hi_req * hi_req
    full = (far * far).sum(axis=0) < lo_req * lo_req
    return maybe, full & maybe


@njit(cache=True)
def _block_hits(lo, hi, sig, safety_cells, start, length, ra, rb, cap):  # pragma: no cover (compiled)
    """Every cell of run a against every cell of run b: (R, cap, cap) bool conflict of each
    cell pair (cell of a, cell of b; False past a run's end) and float64 sigma_req (cells), from
    lo, hi (3, N) float64 box corners (cells), sig (N,) sigma (cells) and the run pairs ra, rb.

    The squared gap is summed over the axes in order (grid.box_gap2), sigma_req is
    sig[x] + sig[y] + safety_cells: the float operations of the definition, in its order."""
    n = ra.size
    hit = np.zeros((n, cap, cap), dtype=np.bool_)
    sr = np.zeros((n, cap, cap))
    for r in range(n):
        sa, sb = start[ra[r]], start[rb[r]]
        for x in range(length[ra[r]]):
            i = sa + x
            for y in range(length[rb[r]]):
                k = sb + y
                g = 0.0
                for ax in range(3):
                    d = max(max(lo[ax, k] - hi[ax, i], lo[ax, i] - hi[ax, k]), 0.0)
                    g = g + d * d
                q = sig[i] + sig[k]
                q = q + safety_cells
                sr[r, x, y] = q
                hit[r, x, y] = g < q * q
    return hit, sr


@njit(cache=True)
def _consecutive_span(flags):  # pragma: no cover (compiled)
    """(first, last) True of (cap,) bool flags when its True entries are consecutive (and there is
    one), else (-1, -1)."""
    first, last, runs = -1, -1, 0
    for j in range(flags.size):
        if flags[j]:
            if j == 0 or not flags[j - 1]:
                runs += 1
            if first < 0:
                first = j
            last = j
    return (first, last) if runs == 1 else (-1, -1)


@njit(cache=True)
def _block_rects(hit, sr, start, ra, rb):  # pragma: no cover (compiled)
    """The rectangles of the expanded blocks (`_partial_rects`): (a0, a1, b0, b1, sreq), first one
    per block whose conflicting cells are consecutive on both sides (blocks in order), then one
    per conflicting cell pair of every other block (cell of a, then cell of b, then block)."""
    n, cap = hit.shape[0], hit.shape[1]
    rect = np.empty((n, 4), dtype=np.int64)
    one = np.zeros(n, dtype=np.bool_)
    rows = np.empty(cap, dtype=np.bool_)
    cols = np.empty(cap, dtype=np.bool_)
    n_pairs = 0
    for r in range(n):
        for j in range(cap):
            rows[j] = False
            cols[j] = False
        for x in range(cap):
            for y in range(cap):
                if hit[r, x, y]:
                    rows[x] = True
                    cols[y] = True
        x0, x1 = _consecutive_span(rows)
        y0, y1 = _consecutive_span(cols)
        if x0 >= 0 and y0 >= 0:
            one[r] = True
            rect[r, 0], rect[r, 1], rect[r, 2], rect[r, 3] = x0, x1, y0, y1
        else:
            for x in range(cap):
                for y in range(cap):
                    n_pairs += hit[r, x, y]
    n_rect = int(one.sum())
    m = n_rect + n_pairs
    a0, a1 = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
    b0, b1 = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
    sreq = np.empty(m)
    c = 0
    for r in range(n):
        if one[r]:
            best = 0.0
            for x in range(cap):
                for y in range(cap):
                    if hit[r, x, y]:
                        best = max(best, sr[r, x, y])
            a0[c], a1[c] = start[ra[r]] + rect[r, 0], start[ra[r]] + rect[r, 1]
            b0[c], b1[c] = start[rb[r]] + rect[r, 2], start[rb[r]] + rect[r, 3]
            sreq[c] = best
            c += 1
    for x in range(cap):
        for y in range(cap):
            for r in range(n):
                if not one[r] and hit[r, x, y]:
                    a0[c], a1[c] = start[ra[r]] + x, start[ra[r]] + x
                    b0[c], b1[c] = start[rb[r]] + y, start[rb[r]] + y
                    sreq[c] = sr[r, x, y]
                    c += 1
    return a0, a1, b0, b1, sreq


def _partial_rects(boxes: tuple[np.ndarray, np.ndarray], sig: np.ndarray, safety_cells: float, runs: _Runs,
                   ra: np.ndarray, rb: np.ndarray) -> ConflictRects:
    """The rectangles of the run pairs the boxes do not decide: each pair expanded as a
    (RUN_CAP x RUN_CAP) block of cell pairs (`_block_hits`); a block whose conflicting cells are
    consecutive on both sides is one rectangle, their span on each side (every cell of either
    span conflicts with one of the other); any other block gives each conflicting cell pair
    alone (`_block_rects`).

    Args:
        boxes: (lo, hi) (3, N) float64 corners of the cells' boxes (cells); sig: (N,) sigma
            (cells); safety_cells: cells; runs, ra, rb: the run pairs (R,).
    """
    lo, hi = boxes
    start = np.ascontiguousarray(runs.start, dtype=np.int64)
    ra, rb = np.ascontiguousarray(ra, dtype=np.int64), np.ascontiguousarray(rb, dtype=np.int64)
    hit, sr = _block_hits(lo, hi, np.ascontiguousarray(sig, dtype=np.float64), float(safety_cells),
                          start, np.ascontiguousarray(runs.length, dtype=np.int64), ra, rb, RUN_CAP)
    return ConflictRects(*_block_rects(hit, sr, start, ra, rb))


def conflict_rects(cells: np.ndarray, veh: np.ndarray, sig: np.ndarray,
                   safety_cells: float, boxes: tuple[np.ndarray, np.ndarray]) -> ConflictRects:
    """Every conflict between cells of different vehicles, as rectangles (ConflictRects).

    Args:
        cells: (N, 3) cell indices of every vehicle's sequence, concatenated by vehicle, each in
            sequence order (N >= 1).
        boxes: (lo, hi) (N, 3) float corners of each cell's box (cells, inside its cube:
            CellSequence.boxes).
        veh: (N,) vehicle number of each cell (non-decreasing).
        sig: (N,) the vehicle's spread at that cell (cells), >= 0.
        safety_cells: sigma_safe (cells).

    Returns:
        The rectangles, in no particular order (none when nothing conflicts).
    """
    reach = float(2.0 * sig.max() + safety_cells)
    # gap < sigma_req needs |di| - 1 < sigma_req on every axis, i.e. |di| <= ceil(sigma_req):
    # with buckets of that edge, every partner is in the same or an adjacent bucket (a box
    # inside its cube only widens the gap).
    edge = max(int(np.ceil(reach)), 1)
    key, dims = _bucket_keys(cells, edge)
    lo_t, hi_t = (np.ascontiguousarray(np.asarray(x, dtype=float).T) for x in boxes)
    runs = _runs(lo_t, hi_t, veh, sig, key)
    ra, rb = _neighbour_run_pairs(runs, dims)
    maybe, full = _decided_by_boxes(runs, ra, rb, safety_cells)
    fa, fb = ra[full], rb[full]
    whole = ConflictRects(runs.start[fa], runs.start[fa] + runs.length[fa] - 1, runs.start[fb],
                          runs.start[fb] + runs.length[fb] - 1,
                          runs.sig_max[fa] + runs.sig_max[fb] + safety_cells)
    part = np.flatnonzero(maybe & ~full)
    return ConflictRects.concat([whole, _partial_rects((lo_t, hi_t), sig, safety_cells, runs, ra[part], rb[part])])
