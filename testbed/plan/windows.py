"""Along-track spread as time windows: each zone visit's range widened by the along-track spread.

Spread mode "time" (docs/detector.md section 2b). The detector's neighbourhood of two cells uses
only the spread across the path (cross-track and vertical) plus sigma_safe; the spread along the
path is not a distance between two paths but an error in *when* a vehicle is where its mean is.
So each vehicle's visit of a zone (or of a pair's part of it), the range [s_in, s_out] of its path
that holds its conflicting cells, is widened to [s_in - q(t_in), s_out + q(t_out)], q being the
vehicle's along-track quantile (Trajectory.along_m, kept per cell in CellSequence.along_in /
along_out by `with_along`) at the times its mean enters and leaves the range, and its times
become those at which the mean reaches the widened ends (`widened_bounds`).

What it guarantees. A vehicle whose true along-path distance lies within q of its mean is inside
its true range [s_in, s_out] only while its mean is inside the widened one (q read at the mean's
entry and exit times of the range). An ordering constraint (the first leaves before the second
enters) fails only when the first vehicle's lag plus the second one's lead, in time, exceeds the
buffer between their ranges' own ends: the first's exit width plus the second's entry width
(`time_widths`) plus what the pair adds, `joint_extra_s`. The spread is the joint spread of the
two, not the sum of two quantiles: q is each vehicle's share of the pair's quantile p
(prediction.pair_share_quantile, the |along| order statistic at 0.755 for p = 0.95: 1.163 sigma
of a Gaussian), and joint_extra_s(a, b) = sqrt(2 (a^2 + b^2)) - a - b >= 0 makes the buffer
1.645 sqrt(sigma_a^2 + sigma_b^2) in time, the one-sided 95 % quantile of the sum. So the pair's
order holds with probability p when the two vehicles' along-track errors are independent and
Gaussian (each flies its own turbulence and is tracked by its own filter). Errors that are
positively correlated (a shared gust) only narrow the sum, so independence is the worst case
among them; heavier tails than Gaussian would not be covered, which benchmarks/calibration.py
measures on the flown pairs (pair coverage). Without the independence, the union bound gives
only 1 - 2 (1 - Phi(1.163)) = 0.755 per pair. The spatial part (across the path) holds at the
quantile of the cross-track and vertical spreads, as in the other modes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numba import njit, vectorize

from testbed.contracts import Trajectory
from testbed.plan.grid import boxes_near
from testbed.plan.types import CellSequence


def with_along(seq: CellSequence, traj: Trajectory) -> CellSequence:
    """The sequence with the trajectory's along-track spread at each cell's entry and exit
    (CellSequence.along_in / along_out, m); `seq` itself when the trajectory has none."""
    if traj.along_m is None:
        return seq
    t, q = np.asarray(traj.t, dtype=float), np.asarray(traj.along_m, dtype=float)
    return replace(seq, along_in=np.interp(seq.t_in, t, q), along_out=np.interp(seq.t_out, t, q))


def time_at(seq: CellSequence, s: np.ndarray) -> np.ndarray:
    """(n,) the times (s) at which the sequence's mean reaches along-path distances s (m).

    Inside the sequence it interpolates its cells' (s, t) boundaries (the mean moves linearly
    inside each cell's piece); before its first cell it is the first time (the vehicle is already
    there); beyond its last cell it continues at the last positive ground speed (or stays at the
    last time when there is none: the path's end).
    """
    sb, tb, slope = seq.time_knots
    x = np.asarray(s, dtype=float)
    out = np.interp(x, sb, tb)
    if slope is not None:
        beyond = x > sb[-1]
        out[beyond] = tb[-1] + (x[beyond] - sb[-1]) * slope
    return out


def widened_bounds(seq: CellSequence, k0: np.ndarray, k1: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(s_in, s_out, t_in, t_out) of the ranges of cells k0..k1 (inclusive; (n,) int arrays) of a
    sequence, widened by its along-track spread (module docstring): s_in - along_in[k0] (never
    behind the sequence's first distance) and s_out + along_out[k1], the times those at which the
    mean reaches them. Without along spread: the cells' own entry and exit. Every range the
    detector and the planner read (zone visits, pairs' ranges, pieces) comes from here.
    """
    k0, k1 = np.asarray(k0, dtype=np.int64), np.asarray(k1, dtype=np.int64)
    s_in, s_out = seq.s_in[k0].astype(float), seq.s_out[k1].astype(float)
    if seq.along_in is None or seq.along_out is None:
        return s_in, s_out, seq.t_in[k0].astype(float), seq.t_out[k1].astype(float)
    lo = np.maximum(s_in - seq.along_in[k0], float(seq.s_in[0]))
    hi = s_out + seq.along_out[k1]
    return lo, hi, time_at(seq, lo), time_at(seq, hi)


def mean_ground_speed(seq: CellSequence) -> float:
    """The sequence's mean ground speed (m/s) from its first entry to its last exit; +inf when it
    does not move (no along spread is then read as time)."""
    ds = float(seq.s_out[-1] - seq.s_in[0])
    dt = float(seq.t_out[-1] - seq.t_in[0])
    return ds / dt if ds > 0.0 and dt > 0.0 else math.inf


def time_widths(seq: CellSequence, k0: np.ndarray, k1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(w_in, w_out) (n,) s >= 0: the along-track spread at the entry of cells k0..k1 and at their
    exit, in time at the sequence's mean ground speed (`mean_ground_speed`); zeros without along
    spread. The time buffer each vehicle brings to a pair's order (module docstring); only the
    pair's extra (`joint_extra_s`) reads it. The mean speed, not the local one: at the end of a
    prediction the local one can be that of a cell cut short, and the plan changes it anyway."""
    k0, k1 = np.asarray(k0, dtype=np.int64), np.asarray(k1, dtype=np.int64)
    if seq.along_in is None or seq.along_out is None or len(seq.t_in) == 0:
        return np.zeros(k0.shape), np.zeros(k1.shape)
    v = mean_ground_speed(seq)
    return (np.maximum(seq.along_in[k0].astype(float), 0.0) / v,
            np.maximum(seq.along_out[k1].astype(float), 0.0) / v)


EXTRA_BOUND = math.sqrt(2.0) - 1.0
"""joint_extra_s(a, b) <= EXTRA_BOUND * max(a, b): the bound the zone-level test uses."""


# joint_extra_s(a, b): what a pair adds to the margin (s, >= 0) so that the widths of its two
# vehicles, the first's exit width a and the second's entry width b (s, `time_widths`), make the
# joint buffer sqrt(2 (a^2 + b^2)) (module docstring): exactly zero for equal widths, at most
# EXTRA_BOUND * max(a, b). A numpy ufunc (arrays broadcast), which the compiled pair test calls
# too: one implementation (a ufunc has no docstring of its own, hence this comment).
@vectorize(["float64(float64, float64)"], cache=True)
def joint_extra_s(a, b):  # pragma: no cover (compiled)
    if a == b:
        return 0.0
    return max(np.sqrt(2.0 * (a * a + b * b)) - a - b, 0.0)


def widest_s(seq: CellSequence) -> float:
    """The largest entry or exit width (s) of any cell of the sequence (`time_widths`)."""
    if seq.along_in is None or seq.along_out is None or len(seq.t_in) == 0:
        return 0.0
    return max(float(np.max(seq.along_in)), float(np.max(seq.along_out)), 0.0) / mean_ground_speed(seq)


def widen_visits(seqs: Sequence[CellSequence], veh: np.ndarray, k0: np.ndarray, k1: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`widened_bounds` of M ranges of several vehicles: veh (M,) the vehicle number of each (an
    index into seqs), k0, k1 (M,) their cells. Returns (M,) s_in, s_out (m), t_in, t_out (s)."""
    out = [np.empty(veh.size) for _ in range(4)]
    for v in np.unique(veh).tolist():
        rows = np.flatnonzero(veh == v)
        for o, x in zip(out, widened_bounds(seqs[v], k0[rows], k1[rows])):
            o[rows] = x
    return out[0], out[1], out[2], out[3]


def cells_collide(seq_a: CellSequence, ka: tuple[int, int], seq_b: CellSequence, kb: tuple[int, int],
                  sigma_req_cells: float, margin_s: float) -> bool:
    """Whether two vehicles occupy neighbouring cells of their ranges at overlapping times.

    ka, kb: each one's inclusive cell range of the pair; two cells are neighbours when the gap of
    their boxes is below sigma_req_cells (grid.boxes_near); each cell's occupancy is its own range
    widened by the along-track spread (`widened_bounds`), and two occupancies collide as zone
    visits do (overlap, or closer than margin_s > 0; touching ones do not). This is the detector's
    collision test cell by cell: the whole ranges' occupancies may overlap while no two
    neighbouring cells are ever occupied together (a crossing or in-trail pair flown piece by
    piece, plan/pieces.py), and only the latter breaks the guarantee.
    """
    ia = np.arange(ka[0], ka[1] + 1)
    ib = np.arange(kb[0], kb[1] + 1)
    near = boxes_near(seq_a, ia, seq_b, ib, sigma_req_cells)
    _, _, a_in, a_out = widened_bounds(seq_a, ia, ia)
    _, _, b_in, b_out = widened_bounds(seq_b, ib, ib)
    wa_in, wa_out = time_widths(seq_a, ia, ia)
    wb_in, wb_out = time_widths(seq_b, ib, ib)
    e_ab = joint_extra_s(wa_out[:, None], wb_in[None, :])  # a first
    e_ba = joint_extra_s(wb_out[None, :], wa_in[:, None])  # b first
    gap = np.maximum(b_in[None, :] - a_out[:, None] - e_ab, a_in[:, None] - b_out[None, :] - e_ba)
    lo = np.maximum(a_in[:, None], b_in[None, :])
    hi = np.minimum(a_out[:, None], b_out[None, :])
    zero = (a_in == a_out)[:, None] | (b_in == b_out)[None, :]
    plain = (lo < hi) | (zero & (lo <= hi))
    # with a margin or a pair's extra: the first must leave margin + extra before the second enters
    hit = np.where((margin_s > 0) | (e_ab > 0) | (e_ba > 0), gap < margin_s, plain)
    return bool(np.any(near & hit))


Occupancy = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""`cell_occupancy`: (lo, hi, t_in, t_out, w_in, w_out, offsets)."""


def cell_occupancy(seqs: Sequence[CellSequence]) -> Occupancy:
    """Every cell of every sequence, stacked: (lo, hi (C, 3) float64 corners of its box (cells,
    CellSequence.boxes), t_in (C,), t_out (C,) float64 s,
    each cell's own range widened by the along-track spread as `cells_collide` reads it, w_in,
    w_out (C,) float64 s its `time_widths`, and offsets (V + 1,) int64 of each sequence's first
    row)."""
    ks = [np.arange(len(sq.t_in)) for sq in seqs]
    parts = [widened_bounds(sq, k, k) for sq, k in zip(seqs, ks)]
    widths = [time_widths(sq, k, k) for sq, k in zip(seqs, ks)]
    offsets = np.concatenate([[0], np.cumsum([len(sq.t_in) for sq in seqs])]).astype(np.int64)

    def stack(arrays):
        return np.ascontiguousarray(np.concatenate(arrays), dtype=np.float64)

    return (stack([sq.boxes[0] for sq in seqs]), stack([sq.boxes[1] for sq in seqs]),
            stack([p[2] for p in parts]), stack([p[3] for p in parts]),
            stack([w[0] for w in widths]), stack([w[1] for w in widths]), offsets)


def cells_collide_pairs(occupancy: Occupancy,
                        va: np.ndarray, ka: np.ndarray, vb: np.ndarray, kb: np.ndarray,
                        sigma_req_cells: np.ndarray, margin_s: float) -> np.ndarray:
    """(P,) bool: `cells_collide` for P pairs at once, in one compiled call.

    Args:
        occupancy: `cell_occupancy` of the sequences that the vehicle numbers index.
        va, vb: (P,) vehicle numbers; ka, kb: (P, 2) their inclusive cell ranges.
        sigma_req_cells: (P,) required separation of each pair (cells); margin_s: s.

    The same arithmetic as `cells_collide` (the readable reference, which
    detect_reference.py uses) on every cell pair of every range pair, stopping at the first
    collision: the same answers bit for bit (tests/test_detect_reference.py).
    """
    lo, hi, t_in, t_out, w_in, w_out, off = occupancy
    a0 = (off[va] + ka[:, 0]).astype(np.int64)
    a1 = (off[va] + ka[:, 1]).astype(np.int64)
    b0 = (off[vb] + kb[:, 0]).astype(np.int64)
    b1 = (off[vb] + kb[:, 1]).astype(np.int64)
    return _collide_pairs(lo, hi, t_in, t_out, w_in, w_out, a0, a1, b0, b1,
                          np.ascontiguousarray(sigma_req_cells, dtype=np.float64), float(margin_s))


@njit("boolean[:](float64[:, :], float64[:, :], float64[:], float64[:], float64[:], float64[:], int64[:], "
      "int64[:], int64[:], int64[:], float64[:], float64)", cache=True)
def _collide_pairs(box_lo, box_hi, t_in, t_out, w_in, w_out, a0, a1, b0, b1, sig, margin_s):  # pragma: no cover (compiled)
    """Compiled body of `cells_collide_pairs`: rows a0..a1 against rows b0..b1 (inclusive) of
    the stacked cells, per pair; the box gap as grid.box_gap2 sums it (axes in order)."""
    out = np.zeros(a0.shape[0], dtype=np.bool_)
    for p in range(a0.shape[0]):
        found = False
        for i in range(a0[p], a1[p] + 1):
            for k in range(b0[p], b1[p] + 1):
                g = 0.0
                for ax in range(3):
                    d = max(max(box_lo[k, ax] - box_hi[i, ax], box_lo[i, ax] - box_hi[k, ax]), 0.0)
                    g = g + d * d
                if not np.sqrt(g) < sig[p]:
                    continue
                e_ik = joint_extra_s(w_out[i], w_in[k])
                e_ki = joint_extra_s(w_out[k], w_in[i])
                lo = max(t_in[i], t_in[k])
                hi = min(t_out[i], t_out[k])
                if margin_s > 0 or e_ik > 0 or e_ki > 0:
                    hit = max(t_in[k] - t_out[i] - e_ik, t_in[i] - t_out[k] - e_ki) < margin_s
                else:
                    zero = t_in[i] == t_out[i] or t_in[k] == t_out[k]
                    hit = lo < hi or (zero and lo <= hi)
                if hit:
                    found = True
                    break
            if found:
                break
        out[p] = found
    return out
