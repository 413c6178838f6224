"""The 3-D grid of cubic cells and the exact traversal of a trajectory through it.

The grid is anchored at the ENU origin: the cell of a point p (m) is floor(p / cell_m), an int
triple (i_east, j_north, k_up); cell (i, j, k) is the closed cube
[i, i+1] x [j, j+1] x [k, k+1] * cell_m. A predicted trajectory is piecewise linear between its
samples, so its cell sequence is found exactly by a segment-cell traversal (the 3-D DDA of
Amanatides & Woo, written here in a vectorised form): every crossing of a grid plane by every
segment is computed, the crossings split the segments into pieces that each lie inside one cell,
and consecutive pieces in the same cell are merged. No cell the path passes through is skipped,
whatever the sample spacing or speed.

Distances between cells are measured between the closed cubes (the box-to-box gap, `cell_gap`),
which makes the neighbourhood test conservative in metres; see docs/detector.md for the proof.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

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


def traverse(
    trajectories: Sequence[Trajectory], cell_m: float
) -> list[tuple[CellSequence, np.ndarray]]:
    """Cell sequences of several trajectories in one vectorised pass.

    Args:
        trajectories: the trajectories (any order; each is traversed on its own).
        cell_m: cell edge (m), > 0.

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
    for tr in trajectories:
        _check_trajectory(tr)

    # Segments of every trajectory, concatenated; a single-sample trajectory is one segment of
    # zero length and zero duration.
    p0s, p1s, t0s, t1s, s0s, s1s, w0s, w1s, owner = [], [], [], [], [], [], [], [], []
    for n, tr in enumerate(trajectories):
        t = np.asarray(tr.t, dtype=float)
        p = np.asarray(tr.pos, dtype=float)
        s = np.asarray(tr.s, dtype=float)
        w = np.asarray(tr.spread_m, dtype=float)
        if t.size == 1:
            a = b = slice(0, 1)
        else:
            a, b = slice(0, -1), slice(1, None)
        p0s.append(p[a]); p1s.append(p[b])
        t0s.append(t[a]); t1s.append(t[b])
        s0s.append(s[a]); s1s.append(s[b])
        w0s.append(w[a]); w1s.append(w[b])
        owner.append(np.full(max(t.size - 1, 1), n, dtype=np.int64))
    P0 = np.concatenate(p0s); P1 = np.concatenate(p1s)
    T0 = np.concatenate(t0s); T1 = np.concatenate(t1s)
    S0 = np.concatenate(s0s); S1 = np.concatenate(s1s)
    W0 = np.concatenate(w0s); W1 = np.concatenate(w1s)
    seg_owner = np.concatenate(owner)
    n_seg = P0.shape[0]
    D = P1 - P0

    # Plane crossings: segment n crosses |i1 - i0| planes along each axis.
    i0 = np.floor(P0 / cell_m).astype(np.int64)
    i1 = np.floor(P1 / cell_m).astype(np.int64)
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
    u_c = (plane * cell_m - P0[seg_c, ax_c]) / D[seg_c, ax_c]
    np.clip(u_c, 0.0, 1.0, out=u_c)

    seg_all = np.concatenate([np.arange(n_seg), np.arange(n_seg), seg_c])
    u_all = np.concatenate([np.zeros(n_seg), np.ones(n_seg), u_c])
    order = np.lexsort((u_all, seg_all))
    seg_b = seg_all[order]
    u_b = u_all[order]

    # Drop breakpoints closer than PIECE_EPS to the previous one (edge and corner crossings),
    # keeping u = 0 first in every segment and moving the last kept one to u = 1, so that the
    # pieces still cover each segment exactly and no time is lost.
    first_b = np.ones(seg_b.size, dtype=bool)
    first_b[1:] = seg_b[1:] != seg_b[:-1]
    kb = first_b.copy()
    kb[1:] |= (u_b[1:] - u_b[:-1]) > PIECE_EPS
    seg_b = seg_b[kb]
    u_b = u_b[kb]
    last_b = np.ones(seg_b.size, dtype=bool)
    last_b[:-1] = seg_b[1:] != seg_b[:-1]
    u_b[last_b] = 1.0
    # Pieces between consecutive breakpoints of the same segment. A zero-length segment keeps its
    # one piece [0, 1], so its duration is kept too.
    keep = seg_b[1:] == seg_b[:-1]
    seg_p = seg_b[:-1][keep]
    ua = u_b[:-1][keep]
    ub = u_b[1:][keep]
    um = 0.5 * (ua + ub)
    mid = P0[seg_p] + um[:, None] * D[seg_p]
    cell_p = np.floor(mid / cell_m).astype(np.int64)
    dt = (T1 - T0)[seg_p]
    ds = (S1 - S0)[seg_p]
    dw = (W1 - W0)[seg_p]
    ta = T0[seg_p] + ua * dt
    tb = T0[seg_p] + ub * dt
    sa = S0[seg_p] + ua * ds
    sb = S0[seg_p] + ub * ds
    wmax = np.maximum(W0[seg_p] + ua * dw, W0[seg_p] + ub * dw)
    length = (ub - ua) * np.linalg.norm(D[seg_p], axis=1)
    own_p = seg_owner[seg_p]

    # Merge consecutive pieces in the same cell of the same trajectory.
    new = np.ones(seg_p.size, dtype=bool)
    new[1:] = np.any(cell_p[1:] != cell_p[:-1], axis=1) | (own_p[1:] != own_p[:-1])
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:] - 1, seg_p.size - 1)
    cells = cell_p[starts]
    c_t_in, c_t_out = ta[starts], tb[ends]
    c_s_in, c_s_out = sa[starts], sb[ends]
    c_len = np.add.reduceat(length, starts)
    c_w = np.maximum.reduceat(wmax, starts)
    c_own = own_p[starts]
    bounds = np.searchsorted(c_own, np.arange(len(trajectories) + 1))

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
        )
        out.append((seq, c_w[sl]))
    return out


def cell_sequence(traj: Trajectory, cell_m: float) -> CellSequence:
    """The exact sequence of grid cells a piecewise-linear trajectory crosses.

    Between samples the predicted mean is taken to move on a straight line at constant speed, so
    entry and exit times and along-path distances are interpolated linearly along each segment.
    The first cell is entered at t[0] and the last left at t[-1] (the horizon's ends). A cell
    left and entered again later appears twice.

    Args:
        traj: the trajectory ((T,) t, (T, 3) pos, (T,) s; T >= 1).
        cell_m: cell edge (m), > 0.

    Returns:
        The CellSequence (K cells). length_m is the 3-D length of the mean trajectory inside
        each cell (m); stay_min = length_m / v_max and stay_max = length_m / v_min (s). The
        along-path length inside a cell, as the speed profile counts it, is s_out - s_in.
    """
    return traverse([traj], cell_m)[0][0]


def cell_sequences(trajectories: Sequence[Trajectory], cell_m: float) -> dict[str, CellSequence]:
    """`cell_sequence` of several trajectories (one vectorised pass), keyed by vehicle id."""
    return {seq.vehicle: seq for seq, _ in traverse(trajectories, cell_m)}
