"""What a UAV knows of its own progress along its path: the last GPS fix, dead-reckoned.

The schedule-tracking law (testbed/schedule_tracking.py) runs on this estimate, not on the
JSBSim truth: at each fix the along-path distance and ground speed are the fix's position and
velocity projected on the UAV's active leg; between fixes the distance grows at that ground
speed. Before a UAV's first fix there is no estimate and the caller falls back to the guidance's
own along-path distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from testbed.guidance import PathGeometry


@dataclass(frozen=True)
class AlongPathFix:
    """One fix projected on the path: time (s), along-path distance (m), ground speed along it (m/s)."""

    t_s: float
    s_m: float
    g_mps: float

    def s_at(self, t_s: float) -> float:
        """The dead-reckoned along-path distance (m) at time t_s (s)."""
        return self.s_m + self.g_mps * (t_s - self.t_s)


def project_fix(geom: PathGeometry, leg: int, t_s: float, pos_m: np.ndarray, vel_mps: np.ndarray) -> AlongPathFix:
    """A GPS fix (ENU position (3,) m and velocity (3,) m/s) on leg `leg` of a single path."""
    u = geom.unit_h[leg]
    along = float(np.dot(np.asarray(pos_m, dtype=float)[:2] - geom.start[leg, :2], u))
    s = float(geom.s0[leg]) + min(max(along, 0.0), float(geom.length_h[leg]))
    return AlongPathFix(float(t_s), s, float(np.dot(np.asarray(vel_mps, dtype=float)[:2], u)))
