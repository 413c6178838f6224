"""Flying the plan in time: the plan as a 4-D trajectory s_plan(t) and the speed law that tracks it.

A speed profile (airspeed over along-path distance, `testbed.profile.SpeedProfile`) issued at
time t0 to a UAV at along-path distance s0 is a schedule: under the planner's kinematics (ground
speed g(s) = v(s) + w, w the steady wind along the path, plan/kinematics.py) the UAV is planned at
s_plan(t) for t >= t0. `PlannedSchedule` gives s_plan(t) exactly: on a segment where g is linear
in s, g(s) = g_a + k (s - s_a), the time is ln(g / g_a) / k, so s(t) = s_a + g_a (e^{k tau} - 1) / k
(s_a + g_a tau when k = 0).

The tracking law (`tracking_command`) commands the profile's speed at the UAV's own position plus
a correction proportional to the along-path lag, limited, then clipped to the speed limits and
rate-limited by the acceleration limit:

    v_c = clip(v(s) + clip(K (s_plan(t) - s), -dv_max, dv_max), v_min, v_max)
    |v_c - v_c,prev| <= a_max dt

The truth's autopilot (sim/fleet.py) and every particle (predict/) compute this one law, the
truth on its navigation estimate at the guidance rate, the particles on their own states, so a
tracking UAV is predicted as it flies: `tracking_command` over arrays, the truth's one UAV at a
time through `tracking_command_scalar` (Python floats, about 10x faster per call) and the compiled
particles through kernel.track_law, both tested equal to it bit for bit. With K = 0 it is the
draft's speed hold. Units: m, s, m/s, m/s^2; arrays of any (matching) shape, float32 or float64
(the result has the dtype of `s_m`).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from testbed.profile import SpeedProfile

_K_EPS = 1e-12
"""|dg/ds| (1/s) below which a segment is flown at constant ground speed (no division by k)."""


@dataclass(frozen=True)
class PlannedSchedule:
    """s_plan(t) of one UAV: where its plan says it is along its path.

    Attributes:
        s_knots: (K,) along-path distances (m) from s0 on: s0 and the profile's knots beyond it.
        t_knots: (K,) absolute planned times (s) at those distances, t_knots[0] = t0.
        g_knots: (K,) planned ground speed (m/s) there; beyond the last knot it holds.
    """

    s_knots: np.ndarray
    t_knots: np.ndarray
    g_knots: np.ndarray

    @classmethod
    def issue(cls, profile: SpeedProfile, t0_s: float, s0_m: float, wind_along_mps: float = 0.0) -> "PlannedSchedule":
        """The schedule of `profile` issued at time t0_s (s) to a UAV at s0_m (m).

        Raises:
            ValueError: when the ground speed is not positive somewhere on the profile.
        """
        s = np.concatenate(([float(s0_m)], profile.s_m[profile.s_m > s0_m]))
        g = profile.speed_at(s) + float(wind_along_mps)
        if np.any(g <= 0.0):
            raise ValueError(f"ground speed must stay positive along the profile, got {float(np.min(g)):g} m/s")
        d = np.diff(s)
        k = np.diff(g) / d
        small = np.abs(k) < _K_EPS
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = np.where(small, d / g[:-1], np.log(g[1:] / g[:-1]) / np.where(small, 1.0, k))
        t = float(t0_s) + np.concatenate(([0.0], np.cumsum(dt)))
        for a in (s, t, g):
            a.setflags(write=False)
        return cls(s, t, g)

    @property
    def t0_s(self) -> float:
        return float(self.t_knots[0])

    @cached_property
    def _slopes(self) -> np.ndarray:
        """(K,) dg/ds (1/s) of the segment that starts at each knot; 0 beyond the last knot."""
        k = np.diff(self.g_knots, append=self.g_knots[-1]) / np.diff(self.s_knots, append=self.s_knots[-1] + 1.0)
        k[-1] = 0.0
        return k

    def s_at(self, t_s: np.ndarray | float) -> np.ndarray:
        """Planned along-path distance (m) at absolute times t_s (s), any shape; s0 before t0."""
        t = np.maximum(np.asarray(t_s, dtype=float), self.t_knots[0])
        i = np.clip(np.searchsorted(self.t_knots, t, side="right") - 1, 0, self.t_knots.size - 1)
        s_a, g_a, tau = self.s_knots[i], self.g_knots[i], t - self.t_knots[i]
        k = self._slopes[i]
        small = np.abs(k) < _K_EPS
        with np.errstate(over="ignore", invalid="ignore"):
            curved = g_a * np.expm1(k * tau) / np.where(small, 1.0, k)
        return s_a + np.where(small, g_a * tau, curved)

    @cached_property
    def _scalar_table(self) -> tuple[list[float], list[float], list[float], list[float]]:
        """The knots' times, distances, ground speeds and slopes as Python floats (`s_at_scalar`)."""
        return (self.t_knots.tolist(), self.s_knots.tolist(), self.g_knots.tolist(), self._slopes.tolist())

    def s_at_scalar(self, t_s: float) -> float:
        """`s_at` of one time (s), the same float64 operations without array overhead: the truth
        loop calls it for every UAV at every guidance step (tests/test_schedule_tracking.py checks
        it equal to `s_at` bit for bit)."""
        ts, ss, gs, ks = self._scalar_table
        t = max(float(t_s), ts[0])
        i = min(max(bisect.bisect_right(ts, t) - 1, 0), len(ts) - 1)
        s_a, g_a, tau, k = ss[i], gs[i], t - ts[i], ks[i]
        if abs(k) < _K_EPS:
            return s_a + g_a * tau
        return s_a + g_a * math.expm1(k * tau) / k


@dataclass(frozen=True)
class TrackingGains:
    """The schedule-tracking law's settings.

    Attributes:
        gain_per_s: K (1/s): the lag s_plan - s is corrected with time constant 1 / K; 0 holds
            the profile's speed (the draft).
        max_correction_mps: |K (s_plan - s)| is limited to this (m/s).
    """

    gain_per_s: float = 0.0
    max_correction_mps: float = 0.0


def tracking_command(v_profile_mps: np.ndarray, s_plan_m: np.ndarray, s_m: np.ndarray, gains: TrackingGains,
                     v_min_mps: np.ndarray | float, v_max_mps: np.ndarray | float,
                     v_prev_mps: np.ndarray | None = None, a_max_mps2: np.ndarray | float = np.inf,
                     dt_s: float = 0.0) -> np.ndarray:
    """The commanded airspeed (m/s) of the schedule-tracking law (module docstring).

    Args:
        v_profile_mps: the profile's speed at the UAV's own along-path distance (m/s).
        s_plan_m, s_m: planned and estimated along-path distance (m).
        gains: K and the correction limit.
        v_min_mps, v_max_mps: speed limits (m/s), scalars or broadcastable arrays.
        v_prev_mps: the previous command (m/s); None: no rate limit (the first command).
        a_max_mps2, dt_s: the rate limit |v_c - v_prev| <= a_max dt (m/s^2, s).

    Returns:
        The command, shaped like the broadcast inputs, in the dtype of s_m.
    """
    # clip(x, lo, hi) written as minimum(maximum(x, lo), hi): the same values (numpy's clip is
    # defined so), without np.clip's Python-level overhead (this runs at every model step)
    dtype = np.asarray(s_m).dtype if np.asarray(s_m).dtype.kind == "f" else np.float64
    corr = np.asarray(gains.gain_per_s, dtype) * (np.asarray(s_plan_m, dtype) - np.asarray(s_m, dtype))
    corr = np.minimum(np.maximum(corr, -gains.max_correction_mps), gains.max_correction_mps).astype(dtype, copy=False)
    v = np.minimum(np.maximum(np.asarray(v_profile_mps, dtype) + corr, v_min_mps), v_max_mps).astype(dtype, copy=False)
    if v_prev_mps is not None:
        step = np.asarray(a_max_mps2, dtype) * dtype.type(dt_s)
        prev = np.asarray(v_prev_mps, dtype)
        v = np.minimum(np.maximum(v, prev - step), prev + step).astype(dtype, copy=False)
    return v


def tracking_command_scalar(v_profile_mps: float, s_plan_m: float, s_m: float, gains: TrackingGains,
                            v_min_mps: float, v_max_mps: float, v_prev_mps: float | None = None,
                            a_max_mps2: float = math.inf, dt_s: float = 0.0) -> float:
    """`tracking_command` of one UAV in float64 (Python floats; the truth's autopilot at every
    guidance step): the same operations in the same order, so the same value bit for bit
    (tests/test_schedule_tracking.py)."""
    corr = gains.gain_per_s * (s_plan_m - s_m)
    corr = min(max(corr, -gains.max_correction_mps), gains.max_correction_mps)
    v = min(max(v_profile_mps + corr, v_min_mps), v_max_mps)
    if v_prev_mps is not None:
        step = a_max_mps2 * dt_s
        v = min(max(v, v_prev_mps - step), v_prev_mps + step)
    return float(v)
