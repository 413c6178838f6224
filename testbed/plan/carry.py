"""Predictions carried past the horizon along the plan, so that a zone just beyond it is ordered now.

The paths are known in full and so are the speed profiles being flown; only the spread beyond the
last predicted second is not. `carry_along_plan` continues a predicted trajectory for `extra_s`
seconds: its along-path distance follows the profile (ground speed = the profile's airspeed at
each distance + the along-path wind), its positions lie on the path, its spread across the path
stays at its last value and its along-track spread (Trajectory.along_m) keeps growing at its rate
over the last RATE_WINDOW_S of the prediction (never shrinking). Under schedule tracking that rate
is small (the law bounds the lag); under speed hold, or for a non-cooperative vehicle, it is the
open-loop growth (docs/predictor.md, calibration). The continuation counts as predicted
(predicted_until_s = its end), so the detector orders its zones; the next periods replace it by
the particles' own prediction as the horizon moves on. docs/detector.md section 5c.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from testbed.contracts import Trajectory

RATE_WINDOW_S = 10.0
"""The along-track spread beyond the horizon grows at its mean rate over this last part of it (s)."""
GRID_M = 1.0
"""The carried distance is integrated on a grid of about this step (m)."""
PATH_END_TOL_M = 1e-6
"""A prediction that ends this close to the path's end (m) is not carried."""


def along_rate(t: np.ndarray, along_m: np.ndarray) -> float:
    """The along-track spread's growth rate (m/s, >= 0) over the last RATE_WINDOW_S of (T,) t, along_m."""
    if t.size < 2:
        return 0.0
    j = int(np.searchsorted(t, t[-1] - RATE_WINDOW_S))
    j = min(j, t.size - 2)
    return max(0.0, float(along_m[-1] - along_m[j]) / float(t[-1] - t[j]))


def _times_along(s0: float, s1: float, speed_at: Callable[[np.ndarray], np.ndarray], wind_mps: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """((n,) distances from s0 to s1 (m), (n,) times (s) to reach them from s0) under the profile."""
    n = max(2, int(np.ceil((s1 - s0) / GRID_M)) + 1)
    s = np.linspace(s0, s1, n)
    g = np.maximum(np.asarray(speed_at(s), dtype=float) + wind_mps, 1e-3)
    dt = 0.5 * (1.0 / g[1:] + 1.0 / g[:-1]) * np.diff(s)
    return s, np.concatenate(([0.0], np.cumsum(dt)))


def carry_along_plan(traj: Trajectory, path_points: Callable[[np.ndarray], np.ndarray], path_m: float,
                     speed_at: Callable[[np.ndarray], np.ndarray], wind_along_mps: float, extra_s: float,
                     sample_s: float) -> Trajectory:
    """The trajectory continued `extra_s` seconds past its last sample along its plan (module docstring).

    Args:
        traj: the predicted trajectory (T >= 1 samples; s non-decreasing, m).
        path_points: maps (n,) along-path distances (m) to (n, 3) ENU points on the path (m).
        path_m: the path's length (m).
        speed_at: the profile being flown: (n,) distances (m) -> (n,) airspeeds (m/s).
        wind_along_mps: the mean wind along the path (m/s).
        extra_s: how long to continue (s), >= 0.
        sample_s: the interval of the added samples (s), > 0; the last one falls at the path's end
            when the path ends first.

    Returns:
        A new Trajectory (same vehicle, limits, cooperative flag), predicted_until_s = its last
        time; `traj` itself when there is nothing to add (extra_s 0, at the path's end).
    """
    if not sample_s > 0:
        raise ValueError(f"sample_s must be > 0, got {sample_s}")
    t, s = np.asarray(traj.t, dtype=float), np.asarray(traj.s, dtype=float)
    s_last = float(s[-1])
    if not extra_s > 0 or s_last >= path_m - PATH_END_TOL_M:
        return traj
    g_max = float(np.max(np.asarray(speed_at(np.linspace(s_last, path_m, 65)), dtype=float))) + wind_along_mps
    s_grid, t_grid = _times_along(s_last, min(path_m, s_last + max(g_max, 1.0) * extra_s), speed_at,
                                  wind_along_mps)
    span = min(float(extra_s), float(t_grid[-1]))
    dts = np.arange(1, int(np.floor(span / sample_s + 1e-9)) + 1) * sample_s
    if s_grid[-1] >= path_m - PATH_END_TOL_M and (dts.size == 0 or dts[-1] < span - 1e-9):
        dts = np.append(dts, span)  # the path's end
    if dts.size == 0:
        return traj
    s_new = np.interp(dts, t_grid, s_grid)
    pos_new = np.asarray(path_points(s_new), dtype=float).reshape(s_new.size, 3)
    spread = np.asarray(traj.spread_m, dtype=float)
    along = None
    if traj.along_m is not None:
        q = np.asarray(traj.along_m, dtype=float)
        along = np.concatenate((q, q[-1] + along_rate(t, q) * dts))
    t_all = np.concatenate((t, t[-1] + dts))
    return replace(traj, t=t_all, pos=np.concatenate((np.asarray(traj.pos, dtype=float), pos_new)),
                   s=np.concatenate((s, s_new)), spread_m=np.concatenate((spread, np.full(dts.size, spread[-1]))),
                   along_m=along, predicted_until_s=float(t_all[-1]))
