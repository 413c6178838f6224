"""A predicted trajectory ends where its vehicle arrives: it leaves the airspace at its path's end.

The truth removes a UAV from the sky when it reaches its last waypoint (testbed/sim/fleet.py,
`Fleet.arrival_s`), and the metrics stop counting its separation there. The particles, though,
stop on the path's end point and stay there until the horizon, so a predicted mean that
reaches the end sits in the last cell for the rest of the horizon. Two UAVs that share their
last waypoint (overtake's follower and leader) then seem to meet there for good: the follower
may only enter the shared end of the path after the leader has left it, which it never does, and
the planner answers "infeasible" seconds before the leader lands (overtake seed 17, t = 49 s).

`cut_at_arrival` ends the trajectory when its mean comes within ARRIVAL_TOL_M of the path's end.
The mean of particles that each stop at the end reaches it only when nearly all of them have
arrived, and the along-track spread at the cut (Trajectory.along_m) still widens the last
cells' occupancy into time windows, so the late particles stay covered. docs/detector.md 5d.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from testbed.contracts import Trajectory

ARRIVAL_TOL_M = 1.0
"""A predicted mean this close to its path's end (m) has arrived."""


def cut_at_arrival(traj: Trajectory, path_m: float, tol_m: float = ARRIVAL_TOL_M) -> Trajectory:
    """The trajectory up to the time its mean reaches path_m - tol_m (m), interpolated linearly
    between samples (position, spreads); `traj` itself when it never does or only at its last
    sample. A trajectory that starts there keeps its first sample only."""
    s = np.asarray(traj.s, dtype=float)
    end = path_m - tol_m
    reached = np.flatnonzero(s >= end)
    if reached.size == 0 or reached[0] == s.size - 1:
        return traj
    j = int(reached[0])
    if j == 0:
        return _keep(traj, 1, None)
    f = (end - s[j - 1]) / (s[j] - s[j - 1])
    return _keep(traj, j, f)


def _keep(traj: Trajectory, n: int, f: float | None) -> Trajectory:
    """The first n samples, plus (f not None) one at fraction f of the way from sample n - 1 to
    sample n."""
    def cut(x):
        if x is None:
            return None
        x = np.asarray(x, dtype=float)
        head = x[:n]
        if f is None:
            return head
        return np.concatenate([head, (x[n - 1] + f * (x[n] - x[n - 1]))[None, ...]])

    return replace(traj, t=cut(traj.t), pos=cut(traj.pos), s=cut(traj.s), spread_m=cut(traj.spread_m),
                   along_m=cut(traj.along_m))
