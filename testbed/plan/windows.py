"""Along-track spread as time windows: each zone visit's range widened by the along-track spread.

Spread mode "time" (docs/detector.md section 2b). The detector's neighbourhood of two cells uses
only the spread across the path (cross-track and vertical) plus sigma_safe; the spread along the
path is not a distance between two paths but an error in *when* a vehicle is where its mean is.
So each vehicle's visit of a zone (or of a pair's part of it), the range [s_in, s_out] of its path
that holds its conflicting cells, is widened to [s_in - q(t_in), s_out + q(t_out)], q being the
vehicle's along-track quantile (Trajectory.along_m) at the times its mean enters and leaves the
range, and its times become those at which the mean reaches the widened ends.

What it guarantees: a vehicle whose true along-path distance lies within q of its mean (the
quantile's probability, two-sided) is inside its true range [s_in, s_out] only while its mean is
inside the widened one (q read at the mean's entry and exit times of the range). An ordering
constraint on the widened ranges (the first leaves before the second enters) therefore keeps the
two true vehicles out of neighbouring cells whenever the first is not further behind, and the
second not further ahead, than their quantiles. Only one tail of each vehicle matters: with a
two-sided quantile of probability p and symmetric errors each such tail holds (1 - p) / 2, so by a
union bound the pair's constraint holds with probability at least p (at least 2p - 1 without
symmetry). The spatial part (across the path) holds at the quantile of the cross-track and
vertical spreads, as in the other modes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from testbed.contracts import Trajectory


def time_at(traj: Trajectory, s: np.ndarray) -> np.ndarray:
    """(n,) the times (s) at which the trajectory's mean reaches along-path distances s (m).

    Inside the predicted range it interpolates the mean's (s, t); before its first sample it is
    the first time (the vehicle is already there); beyond its last sample it continues at the last
    positive ground speed (or stays at the last time when there is none: the path's end).
    """
    t = np.asarray(traj.t, dtype=float)
    st = np.asarray(traj.s, dtype=float)
    x = np.asarray(s, dtype=float)
    out = np.interp(x, st, t)
    if t.size >= 2:
        ds = np.diff(st)
        moving = np.flatnonzero(ds > 0)
        if moving.size:
            j = int(moving[-1])
            g = float(ds[j] / (t[j + 1] - t[j]))
            beyond = x > st[-1]
            out[beyond] = t[-1] + (x[beyond] - st[-1]) / g
    return out


def widen_ranges(trajs: Sequence[Trajectory], veh: np.ndarray, s_in: np.ndarray, s_out: np.ndarray,
                 t_in: np.ndarray, t_out: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ranges of M zone visits widened by each vehicle's along-track spread (module docstring).

    Args:
        trajs: the detector's trajectories, indexed by vehicle number; one without along_m is
            left as it is.
        veh: (M,) vehicle number of each visit.
        s_in, s_out: (M,) the visit's along-path range (m); t_in, t_out: (M,) its times (s).

    Returns:
        (s_in, s_out, t_in, t_out) widened, new (M,) float arrays; s_in is not moved behind the
        trajectory's first distance (the vehicle cannot be further back than where it is
        predicted to start; its entry time is then the first sample's).
    """
    s_in, s_out = np.array(s_in, dtype=float), np.array(s_out, dtype=float)
    t_in, t_out = np.array(t_in, dtype=float), np.array(t_out, dtype=float)
    for v in np.unique(veh).tolist():
        tr = trajs[v]
        if tr.along_m is None:
            continue
        rows = np.flatnonzero(veh == v)
        t, q = np.asarray(tr.t, dtype=float), np.asarray(tr.along_m, dtype=float)
        lo = np.maximum(s_in[rows] - np.interp(t_in[rows], t, q), float(tr.s[0]))
        hi = s_out[rows] + np.interp(t_out[rows], t, q)
        s_in[rows], s_out[rows] = lo, hi
        t_in[rows], t_out[rows] = time_at(tr, lo), time_at(tr, hi)
    return s_in, s_out, t_in, t_out
