"""Conflicting cell pairs: the cells of different vehicles that are neighbours (step 2 of detect).

Input: the cell sequences of every vehicle concatenated (N cells), with the spread sigma of each
cell in cells (plan/spread.py). Output: every pair of cells (a, b) of two different vehicles whose
box-to-box gap (grid.cell_gap) is < sigma_req = sigma[a] + sigma[b] + sigma_safe, the definition
of a conflict in detect.py's docstring.

How (docs/detector.md section 8): with buckets of edge ceil(max sigma_req) cells every partner of
a cell lies in the same or one of the 26 adjacent buckets. Each vehicle's sequence is cut into
runs (at most RUN_CAP consecutive cells inside one bucket); run pairs of different vehicles in
adjacent buckets are pruned by their bounding boxes, and only the survivors are expanded to cell
pairs, as (R, RUN_CAP, RUN_CAP) blocks compared in float32 and decided exactly in float64.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

RUN_CAP = 6
"""Longest run of consecutive cells of one vehicle in one bucket handled as one block."""

FLOAT32_SUPERSET_REL = 1e-5
"""Relative widening of the float32 threshold sigma_req^2 of the block test, so that float32
rounding of the spreads keeps a superset of the conflicting pairs; every pair kept is decided
again exactly in float64 (the squared gaps are integers, exact in float32 below 2**24)."""

_OFFSETS = np.stack(
    np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), axis=-1
).reshape(-1, 3)
"""(27, 3) the 26 neighbour offsets of the bucket grid plus (0, 0, 0)."""


class _Runs(NamedTuple):
    """Runs of consecutive cells of one vehicle inside one bucket (R runs, in cell order).

    Attributes:
        start: (R,) index of the run's first cell into the N cells.
        length: (R,) number of cells of the run, 1..RUN_CAP.
        key: (R,) bucket key of the run.
        veh: (R,) vehicle number of the run.
        lo, hi: (R, 3) inclusive bounding box of the run's cells (cell indices).
        sig: (R,) largest sigma of the run's cells (cells).
    """

    start: np.ndarray
    length: np.ndarray
    key: np.ndarray
    veh: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    sig: np.ndarray


def _expand(lo: np.ndarray, cnt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


def _runs(cells: np.ndarray, veh: np.ndarray, sig: np.ndarray, key: np.ndarray) -> _Runs:
    """Cut the cells into runs: a new run starts at a new vehicle, a new bucket, or after RUN_CAP
    cells, so that run pairs can be expanded as fixed (RUN_CAP x RUN_CAP) blocks.

    Args:
        cells: (N, 3) cell indices; veh: (N,) vehicle numbers; sig: (N,) sigma (cells);
        key: (N,) bucket keys (_bucket_keys).
    """
    n = cells.shape[0]
    new = np.ones(n, dtype=bool)
    new[1:] = (key[1:] != key[:-1]) | (veh[1:] != veh[:-1])
    rs = np.flatnonzero(new)
    inrun = np.arange(n) - np.repeat(rs, np.diff(np.append(rs, n)))
    new |= inrun % RUN_CAP == 0
    rs = np.flatnonzero(new)
    return _Runs(
        start=rs,
        length=np.diff(np.append(rs, n)),
        key=key[rs],
        veh=veh[rs],
        lo=np.minimum.reduceat(cells, rs, axis=0),
        hi=np.maximum.reduceat(cells, rs, axis=0),
        sig=np.maximum.reduceat(sig, rs),
    )


def _candidate_run_pairs(runs: _Runs, dims: np.ndarray,
                         safety_cells: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of runs that may hold conflicting cells.

    The runs of the same or an adjacent bucket, of different vehicles (veh[ra] < veh[rb]), whose
    bounding-box gap (a lower bound of every cell gap between them) is < the largest sigma_req
    of their cells.

    Returns:
        (ra, rb): (R,) run numbers of each candidate pair.
    """
    order = np.argsort(runs.key, kind="stable")
    skey = runs.key[order]
    off = (_OFFSETS[:, 0] * dims[1] + _OFFSETS[:, 1]) * dims[2] + _OFFSETS[:, 2]
    nkey = (runs.key[:, None] + off[None, :]).ravel()
    lo = np.searchsorted(skey, nkey, side="left")
    cnt = np.searchsorted(skey, nkey, side="right") - lo
    q, pos = _expand(lo, cnt)
    ra = q // off.size
    rb = order[pos]
    keep = runs.veh[ra] < runs.veh[rb]
    ra, rb = ra[keep], rb[keep]
    g = np.maximum(np.maximum(runs.lo[rb] - runs.hi[ra], runs.lo[ra] - runs.hi[rb]) - 1, 0)
    lim = runs.sig[ra] + runs.sig[rb] + safety_cells
    keep = np.einsum("ij,ij->i", g, g) < lim * lim
    return ra[keep], rb[keep]


def _block_cells(runs: _Runs, ra: np.ndarray, rb: np.ndarray,
                 n: int) -> tuple[np.ndarray, np.ndarray]:
    """The cells of each candidate run pair as (R, RUN_CAP) index blocks into the N cells.

    Slots past a run's end point at a sentinel cell far from everything (index n for a, n + 1
    for b, placed on opposite sides by _block_gap2), so they never conflict.
    """
    j = np.arange(RUN_CAP)
    ia = runs.start[ra][:, None] + j[None, :]
    ia[j[None, :] >= runs.length[ra][:, None]] = n
    ib = runs.start[rb][:, None] + j[None, :]
    ib[j[None, :] >= runs.length[rb][:, None]] = n + 1
    return ia, ib


def _block_gap2(cells: np.ndarray, ia: np.ndarray, ib: np.ndarray, spanned: np.ndarray,
                far: np.float32) -> np.ndarray:
    """Squared box-to-box gap of every cell of run a against every cell of run b (float32).

    Args:
        cells: (N, 3) cell indices.
        ia, ib: (R, RUN_CAP) cell indices of the blocks, n and n + 1 for the sentinels.
        spanned: (R, 3) largest |index difference| per axis between the two runs' boxes.
        far: sentinel coordinate (cells): +far for a's sentinel, -far for b's.

    Returns:
        (R, RUN_CAP, RUN_CAP) float32 sum over the axes of max(0, |di| - 1)^2 (integers).
    """
    gap2 = None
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
    return gap2


def _block_conflicts(sig: np.ndarray, safety_cells: float, ia: np.ndarray, ib: np.ndarray,
                     gap2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The conflicting cell pairs of the blocks: gap < sigma_req, found in float32 with a margin
    (FLOAT32_SUPERSET_REL) and decided exactly in float64.

    Args:
        sig: (N,) sigma of each cell (cells); safety_cells: sigma_safe (cells).
        ia, ib: (R, RUN_CAP) block cell indices (_block_cells); gap2: their squared gaps.

    Returns:
        (a, b, sigma_req): (P,) cell indices and (P,) required separation (cells).
    """
    sg = np.append(sig.astype(np.float32), np.zeros(2, dtype=np.float32))
    sreq = sg[ia][:, :, None] + sg[ib][:, None, :]
    sreq += np.float32(safety_cells)
    sreq *= sreq
    sreq *= np.float32(1.0 + FLOAT32_SUPERSET_REL)
    c = gap2 < sreq  # gap < sigma_req, both non-negative
    r, x, y = np.nonzero(c)
    a, b = ia[r, x], ib[r, y]
    sr = sig[a] + sig[b] + safety_cells
    # gap2 holds integers, exact in float32 below 2**24 (gaps under 4096 cells)
    exact = gap2[r, x, y] < sr * sr
    return a[exact], b[exact], sr[exact]


def conflict_pairs(cells: np.ndarray, veh: np.ndarray, sig: np.ndarray,
                   safety_cells: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All conflicting cell pairs between different vehicles.

    Args:
        cells: (N, 3) cell indices of every vehicle's sequence, concatenated by vehicle, each in
            sequence order (N >= 1).
        veh: (N,) vehicle number of each cell (non-decreasing).
        sig: (N,) the vehicle's spread at that cell (cells), >= 0.
        safety_cells: sigma_safe (cells).

    Returns:
        (a, b, sigma_req): (P,) indices into the N cells with veh[a] < veh[b], and (P,) the
        required separation of each conflicting pair (cells).
    """
    n = cells.shape[0]
    reach = float(2.0 * sig.max() + safety_cells)
    # gap < sigma_req needs |di| - 1 < sigma_req on every axis, i.e. |di| <= ceil(sigma_req):
    # with buckets of that edge, every partner is in the same or an adjacent bucket.
    edge = max(int(np.ceil(reach)), 1)
    key, dims = _bucket_keys(cells, edge)
    runs = _runs(cells, veh, sig, key)
    ra, rb = _candidate_run_pairs(runs, dims, safety_cells)
    if ra.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0)
    ia, ib = _block_cells(runs, ra, rb, n)
    far = np.float32(4.0 * (np.abs(cells).max() + reach + 1.0))
    spanned = np.maximum(runs.hi[rb] - runs.lo[ra], runs.hi[ra] - runs.lo[rb])
    gap2 = _block_gap2(cells, ia, ib, spanned, far)
    return _block_conflicts(sig, safety_cells, ia, ib, gap2)
