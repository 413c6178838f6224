"""The 3-D grid of cubic cells and the exact traversal of a trajectory through it.

The grid is anchored at the ENU origin: the cell of a point p (m) is floor(p / cell_m), an int
triple (i_east, j_north, k_up); cell (i, j, k) is the closed cube
[i, i+1] x [j, j+1] x [k, k+1] * cell_m. A predicted trajectory is piecewise linear between its
samples, so its cell sequence is found exactly by a segment-cell traversal (the 3-D DDA of
Amanatides & Woo, written here in a vectorised form): every crossing of a grid plane by every
segment is computed, the crossings split the segments into pieces that each lie inside one cell,
and consecutive pieces in the same cell are merged. No cell the path passes through is skipped,
whatever the sample spacing or speed.

Distances between cells are measured between boxes (the box-to-box gap, `box_gap2`): the closed
cubes (`cell_gap`, the draft's) or, with boxes="path", the bounding box of the mean's path inside
each cell, which holds the mean whenever it is in that cell; either makes the neighbourhood test
conservative in metres; see docs/detector.md for the proof.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from testbed.config import BoxMode
from testbed.plan.types import CellSequence, Trajectory

PIECE_EPS = 1e-9
"""Plane crossings closer than this fraction of the segment to the previous one are merged.

They appear when a segment crosses two grid planes at (numerically) the same point, i.e. passes
through an edge or a corner of a cell; the dropped cell is touched over at most PIECE_EPS times
the segment length (nanometres), and the cells kept on either side contain that point too.
A segment whose samples coincide keeps its single piece [0, 1]: a zero-length segment has
no crossings.
"""


def cell_of(pos: np.ndarray, cell_m: float) -> np.ndarray:
    """Grid index of ENU points.

    Args:
        pos: (..., 3) ENU positions (m).
        cell_m: cell edge (m), > 0.

    Returns:
        (..., 3) int64 cell indices floor(pos / cell_m).
    """
    return np.floor(np.asarray(pos, dtype=float) / cell_m).astype(np.int64)


def cell_gap(di: np.ndarray) -> np.ndarray:
    """Minimum Euclidean distance between two closed grid cubes, in cells.

    Args:
        di: (..., 3) integer index differences between the two cells.

    Returns:
        (...,) sqrt(sum(max(0, |di| - 1)^2)): 0 for the same or touching cells (sharing a face,
        an edge or a corner), and otherwise the shortest distance between points of the cubes
        divided by the cell edge.
    """
    g = np.maximum(np.abs(np.asarray(di)) - 1, 0).astype(float)
    return np.sqrt(np.sum(g * g, axis=-1))


def box_gap2(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    """Squared minimum Euclidean distance between axis-aligned boxes, in cells^2.

    Args:
        lo_a, hi_a, lo_b, hi_b: (..., 3) float corners of the boxes (cells), broadcastable.

    Returns:
        (...,) sum over the axes of max(0, lo_b - hi_a, lo_a - hi_b)^2. For whole cubes (hi = lo +
        1 at integer lo) it is exactly cell_gap(lo_a - lo_b)^2.
    """
    g = np.maximum(np.maximum(lo_b - hi_a, lo_a - hi_b), 0.0)
    return np.sum(g * g, axis=-1)


def boxes_near(seq_a: CellSequence, ia: np.ndarray, seq_b: CellSequence, ib: np.ndarray,
               sigma_req: np.ndarray | float) -> np.ndarray:
    """(A, B) bool neighbourhood test of cells ia of seq_a against cells ib of seq_b on their
    boxes (CellSequence.boxes): gap < sigma_req (cells), as `are_neighbours` on whole cubes."""
    lo_a, hi_a = (x[ia][:, None, :] for x in seq_a.boxes)
    lo_b, hi_b = (x[ib][None, :, :] for x in seq_b.boxes)
    return np.sqrt(box_gap2(lo_a, hi_a, lo_b, hi_b)) < np.asarray(sigma_req, dtype=float)


def centre_distance(di: np.ndarray) -> np.ndarray:
    """Distance between two cells' centres, in cells (the naive measure, NOT conservative).

    Kept for comparison only: two cells whose centres are d cells apart can hold points that are
    only d - sqrt(3) cells apart (the draft's Fig. 4a).
    """
    d = np.asarray(di).astype(float)
    return np.sqrt(np.sum(d * d, axis=-1))


def are_neighbours(di: np.ndarray, sigma_req: np.ndarray | float) -> np.ndarray:
    """Neighbourhood test between cells: box-to-box gap < sigma_req (both in cells).

    Guarantee: where this is False, every point of one cube is at least sigma_req * cell_m from
    every point of the other.

    Args:
        di: (..., 3) integer index differences.
        sigma_req: required separation (cells), scalar or broadcastable to (...,).

    Returns:
        (...,) bool.
    """
    return cell_gap(di) < np.asarray(sigma_req, dtype=float)


def _check_trajectory(traj: Trajectory) -> None:
    """Raise ValueError unless `traj` has consistent shapes ((T,) t, s, spread_m; (T, 3) pos),
    strictly increasing times, finite values, non-negative spreads and 0 < v_min <= v_max."""
    t = np.asarray(traj.t)
    pos = np.asarray(traj.pos)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"{traj.vehicle}: t must be a non-empty 1-D array, got shape {t.shape}")
    n = t.size
    if pos.shape != (n, 3):
        raise ValueError(f"{traj.vehicle}: pos must have shape ({n}, 3), got {pos.shape}")
    if np.asarray(traj.s).shape != (n,) or np.asarray(traj.spread_m).shape != (n,):
        raise ValueError(f"{traj.vehicle}: s and spread_m must have shape ({n},)")
    if n > 1 and np.any(np.diff(t) <= 0):
        raise ValueError(f"{traj.vehicle}: t must be strictly increasing")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(pos)) and np.all(np.isfinite(traj.s))):
        raise ValueError(f"{traj.vehicle}: t, pos and s must be finite")
    w = np.asarray(traj.spread_m)
    if not (np.all(np.isfinite(w)) and np.all(w >= 0)):
        raise ValueError(f"{traj.vehicle}: spread_m must be finite and >= 0")
    if not (0 < traj.v_min <= traj.v_max):
        raise ValueError(f"{traj.vehicle}: need 0 < v_min <= v_max, got {traj.v_min}, {traj.v_max}")


class _Segments(NamedTuple):
    """The straight segments between consecutive samples of every trajectory, concatenated in
    trajectory order (G segments in all); a single-sample trajectory is one segment of zero
    length and zero duration.

    Attributes:
        p0, p1: (G, 3) ENU start and end points (m).
        t0, t1: (G,) start and end times (s).
        s0, s1: (G,) along-path distances at the ends (m).
        w0, w1: (G,) spreads at the ends (m).
        owner: (G,) int64 number of the trajectory (its position in the input).
    """

    p0: np.ndarray
    p1: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    s0: np.ndarray
    s1: np.ndarray
    w0: np.ndarray
    w1: np.ndarray
    owner: np.ndarray


class _Pieces(NamedTuple):
    """Parts of segments that each lie inside one cell, in time order per trajectory (Q pieces).

    Attributes:
        cell: (Q, 3) int64 cell index of each piece.
        t_a, t_b: (Q,) entry and exit times (s).
        s_a, s_b: (Q,) along-path distances at entry and exit (m).
        w_max: (Q,) the larger spread at the piece's two ends (m).
        length: (Q,) 3-D length of the piece (m).
        owner: (Q,) int64 number of the trajectory.
        lo, hi: (Q, 3) the bounding box of the piece, its two ends (m); None unless asked for.
    """

    cell: np.ndarray
    t_a: np.ndarray
    t_b: np.ndarray
    s_a: np.ndarray
    s_b: np.ndarray
    w_max: np.ndarray
    length: np.ndarray
    owner: np.ndarray
    lo: np.ndarray | None
    hi: np.ndarray | None


class _Samples(NamedTuple):
    """Every trajectory's samples concatenated in trajectory order (S samples, n trajectories).

    Attributes:
        t: (S,) times (s); pos: (S, 3) ENU positions (m); s: (S,) along-path distances (m);
        w: (S,) spreads (m), all float64.
        counts: (n,) number of samples of each trajectory (>= 1).
    """

    t: np.ndarray
    pos: np.ndarray
    s: np.ndarray
    w: np.ndarray
    counts: np.ndarray


def _samples(trajectories: Sequence[Trajectory]) -> _Samples:
    """The samples of every trajectory, concatenated and checked.

    The shapes are checked per trajectory, the values once over the concatenation; only when
    that finds a fault are the trajectories checked one by one (_check_trajectory), so that the
    error names the trajectory and the fault.

    Raises:
        ValueError: as _check_trajectory.
    """
    ts, ps, ss, ws = [], [], [], []
    for k, tr in enumerate(trajectories):
        t = np.asarray(tr.t, dtype=float)
        n = t.size
        p, sd, w = np.asarray(tr.pos, dtype=float), np.asarray(tr.s, dtype=float), np.asarray(
            tr.spread_m, dtype=float)
        if t.ndim != 1 or n == 0 or p.shape != (n, 3) or sd.shape != (n,) or w.shape != (n,) \
                or not 0 < tr.v_min <= tr.v_max:
            for earlier in trajectories[:k + 1]:  # the first fault in input order is reported
                _check_trajectory(earlier)
        ts.append(t); ps.append(p); ss.append(sd); ws.append(w)
    smp = _Samples(np.concatenate(ts), np.concatenate(ps), np.concatenate(ss),
                   np.concatenate(ws), np.array([t.size for t in ts]))
    dt = np.diff(smp.t)
    dt[np.cumsum(smp.counts)[:-1] - 1] = 1.0  # no step between two trajectories
    if not (np.all(dt > 0) and np.isfinite(smp.t).all() and np.isfinite(smp.pos).all()
            and np.isfinite(smp.s).all() and np.isfinite(smp.w).all() and np.all(smp.w >= 0)):
        for tr in trajectories:
            _check_trajectory(tr)
    return smp


def _segments(smp: _Samples) -> _Segments:
    """The segments of every trajectory, concatenated (see _Segments)."""
    n_tr = smp.counts.size
    last = np.cumsum(smp.counts) - 1
    keep = np.ones(smp.t.size, dtype=bool)
    keep[last[smp.counts > 1]] = False  # a single sample is its own (zero-length) segment
    i0 = np.flatnonzero(keep)
    i1 = i0 + (smp.counts > 1)[np.repeat(np.arange(n_tr), np.maximum(smp.counts - 1, 1))]
    owner = np.repeat(np.arange(n_tr, dtype=np.int64), np.maximum(smp.counts - 1, 1))
    return _Segments(smp.pos[i0], smp.pos[i1], smp.t[i0], smp.t[i1], smp.s[i0], smp.s[i1],
                     smp.w[i0], smp.w[i1], owner)


def _plane_crossings(p0: np.ndarray, p1: np.ndarray, d: np.ndarray,
                     cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Every crossing of a grid plane by every segment.

    Args:
        p0, p1: (G, 3) segment ends (m); d: (G, 3) p1 - p0 (m).
        cell_m: cell edge (m).

    Returns:
        (seg, u): (X,) segment number and (X,) position of the crossing along it, in [0, 1]
        (fraction of the segment), grouped by segment and axis. Segment g crosses
        |i1 - i0| planes along each axis.
    """
    n_seg = p0.shape[0]
    i0 = np.floor(p0 / cell_m).astype(np.int64)
    i1 = np.floor(p1 / cell_m).astype(np.int64)
    step = np.sign(i1 - i0)
    count = np.abs(i1 - i0).ravel()  # (n_seg * 3,), row-major: segment, axis
    total = int(count.sum())
    flat = np.repeat(np.arange(n_seg * 3), count)
    first = np.cumsum(count) - count
    j = np.arange(total) - np.repeat(first, count) + 1  # 1..count within each (segment, axis)
    seg_c = flat // 3
    ax_c = flat % 3
    st = step.ravel()[flat]
    # Going up the j-th plane is i0 + j; going down it is i0 - j + 1.
    plane = i0.ravel()[flat] + np.where(st > 0, j, 1 - j)
    u_c = (plane * cell_m - p0[seg_c, ax_c]) / d[seg_c, ax_c]
    np.clip(u_c, 0.0, 1.0, out=u_c)
    return seg_c, u_c


def _breakpoints(n_seg: int, seg_c: np.ndarray, u_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sorted breakpoints of every segment: its ends (u = 0, 1) and its plane crossings.

    Breakpoints closer than PIECE_EPS to the previous one (edge and corner crossings) are
    dropped, keeping u = 0 first in every segment and moving the last kept one to u = 1, so that
    the pieces still cover each segment exactly and no time is lost.

    Args:
        n_seg: number of segments G.
        seg_c, u_c: (X,) the crossings (_plane_crossings).

    Returns:
        (seg, u): (B,) segment number (non-decreasing) and (B,) fraction of the segment, sorted
        by u within each segment; every segment has at least two, 0 first and 1 last.
    """
    seg_all = np.concatenate([np.arange(n_seg), np.arange(n_seg), seg_c])
    u_all = np.concatenate([np.zeros(n_seg), np.ones(n_seg), u_c])
    order = np.lexsort((u_all, seg_all))
    seg_b = seg_all[order]
    u_b = u_all[order]
    first_b = np.ones(seg_b.size, dtype=bool)
    first_b[1:] = seg_b[1:] != seg_b[:-1]
    kb = first_b.copy()
    kb[1:] |= (u_b[1:] - u_b[:-1]) > PIECE_EPS
    seg_b = seg_b[kb]
    u_b = u_b[kb]
    last_b = np.ones(seg_b.size, dtype=bool)
    last_b[:-1] = seg_b[1:] != seg_b[:-1]
    u_b[last_b] = 1.0
    return seg_b, u_b


def _pieces(sg: _Segments, d: np.ndarray, seg_b: np.ndarray, u_b: np.ndarray,
            cell_m: float, boxes: bool) -> _Pieces:
    """The pieces between consecutive breakpoints of the same segment, each in one cell (found
    from its midpoint), with times, distances and spreads interpolated linearly along the
    segment. A zero-length segment keeps its one piece [0, 1], so its duration is kept too.

    Args:
        sg: the segments; d: (G, 3) their vectors p1 - p0 (m).
        seg_b, u_b: (B,) the breakpoints (_breakpoints).
        cell_m: cell edge (m).
        boxes: also give each piece its bounding box (_Pieces.lo, hi).
    """
    keep = seg_b[1:] == seg_b[:-1]
    seg_p = seg_b[:-1][keep]
    ua = u_b[:-1][keep]
    ub = u_b[1:][keep]
    um = 0.5 * (ua + ub)
    mid = sg.p0[seg_p] + um[:, None] * d[seg_p]
    cell_p = np.floor(mid / cell_m).astype(np.int64)
    dt = (sg.t1 - sg.t0)[seg_p]
    ds = (sg.s1 - sg.s0)[seg_p]
    dw = (sg.w1 - sg.w0)[seg_p]
    ta = sg.t0[seg_p] + ua * dt
    tb = sg.t0[seg_p] + ub * dt
    sa = sg.s0[seg_p] + ua * ds
    sb = sg.s0[seg_p] + ub * ds
    wmax = np.maximum(sg.w0[seg_p] + ua * dw, sg.w0[seg_p] + ub * dw)
    length = (ub - ua) * np.linalg.norm(d[seg_p], axis=1)
    lo = hi = None
    if boxes:
        pa = sg.p0[seg_p] + ua[:, None] * d[seg_p]
        pb = sg.p0[seg_p] + ub[:, None] * d[seg_p]
        lo, hi = np.minimum(pa, pb), np.maximum(pa, pb)
    return _Pieces(cell_p, ta, tb, sa, sb, wmax, length, sg.owner[seg_p], lo, hi)


def _path_boxes(pc: _Pieces, starts: np.ndarray, cells: np.ndarray, cell_m: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) lo and hi (cells) of the bounding box of each cell's pieces, clipped to the cube
    (the pieces' ends lie on its faces up to rounding)."""
    cube = cells.astype(float)
    lo = np.clip(np.minimum.reduceat(pc.lo, starts, axis=0) / cell_m, cube, cube + 1.0)
    hi = np.clip(np.maximum.reduceat(pc.hi, starts, axis=0) / cell_m, lo, cube + 1.0)
    return lo, hi


def _cells_of_pieces(pc: _Pieces, trajectories: Sequence[Trajectory], cell_m: float,
                     boxes: BoxMode) -> list[tuple[CellSequence, np.ndarray]]:
    """Merge consecutive pieces in the same cell of the same trajectory into one cell entry and
    cut the result per trajectory: (CellSequence, (K,) largest spread in each cell, m) for each
    trajectory, in the given order; boxes="path" gives each cell the box of its pieces."""
    new = np.ones(pc.owner.size, dtype=bool)
    new[1:] = np.any(pc.cell[1:] != pc.cell[:-1], axis=1) | (pc.owner[1:] != pc.owner[:-1])
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:] - 1, pc.owner.size - 1)
    cells = pc.cell[starts]
    c_t_in, c_t_out = pc.t_a[starts], pc.t_b[ends]
    c_s_in, c_s_out = pc.s_a[starts], pc.s_b[ends]
    c_len = np.add.reduceat(pc.length, starts)
    c_w = np.maximum.reduceat(pc.w_max, starts)
    c_own = pc.owner[starts]
    bounds = np.searchsorted(c_own, np.arange(len(trajectories) + 1))
    box_lo = box_hi = None
    if boxes == "path":
        box_lo, box_hi = _path_boxes(pc, starts, cells, cell_m)

    out = []
    for n, tr in enumerate(trajectories):
        sl = slice(bounds[n], bounds[n + 1])
        ln = c_len[sl]
        seq = CellSequence(
            vehicle=tr.vehicle,
            cells=cells[sl],
            t_in=c_t_in[sl],
            t_out=c_t_out[sl],
            s_in=c_s_in[sl],
            s_out=c_s_out[sl],
            length_m=ln,
            stay_min=ln / tr.v_max,
            stay_max=ln / tr.v_min,
            box_lo=None if box_lo is None else box_lo[sl],
            box_hi=None if box_hi is None else box_hi[sl],
        )
        out.append((seq, c_w[sl]))
    return out


def traverse(
    trajectories: Sequence[Trajectory], cell_m: float, boxes: BoxMode = "cells"
) -> list[tuple[CellSequence, np.ndarray]]:
    """Cell sequences of several trajectories in one vectorised pass.

    The segments between samples are cut at every grid-plane crossing into pieces that each lie
    in one cell, and consecutive pieces in the same cell are merged (module docstring).

    Args:
        trajectories: the trajectories (any order; each is traversed on its own).
        cell_m: cell edge (m), > 0.
        boxes: "cells" (each cell is measured as its whole cube: CellSequence.box_lo None) or
            "path" (by the bounding box of the mean's path inside it, exact for the
            piecewise-linear model).

    Returns:
        For each trajectory, in the given order, its CellSequence and a (K,) array with the
        largest spread_m (m) over the time the mean is inside each cell. The spread is
        interpolated linearly between samples, so its maximum over a cell's [t_in, t_out] is
        attained at an end of a piece and is exact for the piecewise-linear model.
    """
    if not cell_m > 0:
        raise ValueError(f"cell_m must be > 0, got {cell_m}")
    if len(trajectories) == 0:
        return []
    sg = _segments(_samples(trajectories))
    d = sg.p1 - sg.p0
    seg_c, u_c = _plane_crossings(sg.p0, sg.p1, d, cell_m)
    seg_b, u_b = _breakpoints(sg.p0.shape[0], seg_c, u_c)
    return _cells_of_pieces(_pieces(sg, d, seg_b, u_b, cell_m, boxes == "path"), trajectories, cell_m, boxes)


def cell_sequence(traj: Trajectory, cell_m: float, boxes: BoxMode = "cells") -> CellSequence:
    """The exact sequence of grid cells a piecewise-linear trajectory crosses.

    Between samples the predicted mean is taken to move on a straight line at constant speed, so
    entry and exit times and along-path distances are interpolated linearly along each segment.
    The first cell is entered at t[0] and the last left at t[-1] (the horizon's ends). A cell
    left and entered again later appears twice.

    Args:
        traj: the trajectory ((T,) t, (T, 3) pos, (T,) s; T >= 1).
        cell_m: cell edge (m), > 0.
        boxes: as `traverse`.

    Returns:
        The CellSequence (K cells). length_m is the 3-D length of the mean trajectory inside
        each cell (m); stay_min = length_m / v_max and stay_max = length_m / v_min (s). The
        along-path length inside a cell, as the speed profile counts it, is s_out - s_in.
    """
    return traverse([traj], cell_m, boxes)[0][0]


def cell_sequences(trajectories: Sequence[Trajectory], cell_m: float) -> dict[str, CellSequence]:
    """`cell_sequence` of several trajectories (one vectorised pass), keyed by vehicle id."""
    return {seq.vehicle: seq for seq, _ in traverse(trajectories, cell_m)}
