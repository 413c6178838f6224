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
pair conflicts: one rectangle). Only the others are expanded, as (RUN_CAP, RUN_CAP, R) blocks;
a block whose conflicting cells are consecutive on both sides is one rectangle, any other block
gives one rectangle per conflicting cell pair.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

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
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which run pairs the bounding boxes decide.

    Returns:
        (maybe, full, far): (R,) bool maybe: the hulls' gap (a lower bound of every cell gap
        between the runs) is < the largest sigma_req of their cells, so they may conflict;
        (R,) bool full: the largest gap any two of their boxes can have (an upper bound of
        every cell gap) is < the smallest sigma_req, so every cell pair conflicts; (3, R) far:
        that upper bound per axis (cells). Both sigma_req bounds are exact: float addition is
        monotone.
    """
    near = _axis_gaps(runs, ra, rb, "lo_min", "hi_max")
    far = _axis_gaps(runs, ra, rb, "lo_max", "hi_min")
    hi_req = runs.sig_max[ra] + runs.sig_max[rb] + safety_cells
    lo_req = runs.sig_min[ra] + runs.sig_min[rb] + safety_cells
    maybe = (near * near).sum(axis=0) < hi_req * hi_req
    full = (far * far).sum(axis=0) < lo_req * lo_req
    return maybe, full & maybe, far


def _block_mask(boxes: tuple[np.ndarray, np.ndarray], sig: np.ndarray, safety_cells: float, runs: _Runs,
                ra: np.ndarray, rb: np.ndarray, far: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every cell of run a against every cell of run b, as (RUN_CAP, RUN_CAP, R) blocks (cell of
    a, cell of b, run pair; the long axis last).

    Args:
        boxes: (lo, hi) (3, N) float64 corners of the cells' boxes (cells); sig: (N,) sigma
            (cells); safety_cells: cells.
        runs, ra, rb: the run pairs; far: (3, R) the largest gap per axis their boxes can have.

    Returns:
        (hit, sr): (RUN_CAP, RUN_CAP, R) bool conflict of each cell pair (False in the slots
        past a run's end) and float64 sigma_req of each cell pair (cells).
    """
    j = np.arange(RUN_CAP)[:, None]
    la, lb = runs.length[ra], runs.length[rb]
    ia = runs.start[ra] + np.minimum(j, la - 1)  # (RUN_CAP, R); past the end: the last cell
    ib = runs.start[rb] + np.minimum(j, lb - 1)
    shape = (RUN_CAP, RUN_CAP, ra.size)
    gap2, d, e = np.zeros(shape), np.empty(shape), np.empty(shape)  # scratch: fewer fresh pages
    lo, hi = boxes
    for k in range(3):
        if np.all(far[k] <= 0.0):  # no gap along this axis for any cell pair
            continue
        np.subtract(np.take(lo[k], ib)[None, :, :], np.take(hi[k], ia)[:, None, :], out=d)
        np.subtract(np.take(lo[k], ia)[:, None, :], np.take(hi[k], ib)[None, :, :], out=e)
        np.maximum(d, e, out=d)
        np.maximum(d, 0.0, out=d)
        d *= d
        gap2 += d
    sr = np.add(np.take(sig, ia)[:, None, :], np.take(sig, ib)[None, :, :])
    sr += safety_cells
    hit = gap2 < np.multiply(sr, sr, out=d)
    hit &= (j < la)[:, None, :] & (j < lb)[None, :, :]
    return hit, sr


def _one_run(flags: np.ndarray) -> np.ndarray:
    """(R,) whether the True entries of each column of (C, R) bool flags are consecutive (and
    there is at least one)."""
    starts = flags[0] + np.count_nonzero(flags[1:] & ~flags[:-1], axis=0)
    return starts == 1


def _span(flags: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first, last) position of the True entries of each column of (C, R) bool flags (each
    column has one)."""
    return np.argmax(flags, axis=0), flags.shape[0] - 1 - np.argmax(flags[::-1], axis=0)


def _partial_rects(boxes: tuple[np.ndarray, np.ndarray], sig: np.ndarray, safety_cells: float, runs: _Runs,
                   ra: np.ndarray, rb: np.ndarray, far: np.ndarray) -> ConflictRects:
    """The rectangles of the run pairs the boxes do not decide: a block whose conflicting cells
    are consecutive on both sides is one rectangle, their span on each side (every cell of either
    span conflicts with one of the other); any other block gives each conflicting cell pair
    alone."""
    hit, sr = _block_mask(boxes, sig, safety_cells, runs, ra, rb, far)
    rows = hit.any(axis=1)
    cols = hit.any(axis=0)
    one = _one_run(rows) & _one_run(cols)
    rect = np.flatnonzero(one)
    x0, x1 = _span(rows[:, rect])
    y0, y1 = _span(cols[:, rect])
    sreq = np.where(hit[:, :, rect], sr[:, :, rect], 0.0).max(axis=(0, 1), initial=0.0)
    base_a, base_b = runs.start[ra[rect]], runs.start[rb[rect]]
    spans = ConflictRects(base_a + x0, base_a + x1, base_b + y0, base_b + y1, sreq)
    rest = np.flatnonzero(~one)
    x, y, blk = np.nonzero(hit[:, :, rest])
    a = runs.start[ra[rest[blk]]] + x
    b = runs.start[rb[rest[blk]]] + y
    pairs = ConflictRects(a, a, b, b, sr[:, :, rest][x, y, blk])
    return ConflictRects.concat([spans, pairs])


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
    maybe, full, far = _decided_by_boxes(runs, ra, rb, safety_cells)
    fa, fb = ra[full], rb[full]
    whole = ConflictRects(runs.start[fa], runs.start[fa] + runs.length[fa] - 1, runs.start[fb],
                          runs.start[fb] + runs.length[fb] - 1,
                          runs.sig_max[fa] + runs.sig_max[fb] + safety_cells)
    part = np.flatnonzero(maybe & ~full)
    return ConflictRects.concat([whole, _partial_rects((lo_t, hi_t), sig, safety_cells,
                                                       runs, ra[part], rb[part], far[:, part])])
