"""Kinematics of speed profiles along a fixed path: exact timing and limit checks.

Two descriptions of a speed profile along a path are used by the planner:

* The flown profile, `testbed.profile.SpeedProfile`: airspeed piecewise linear in the along-path
  distance s. With a steady wind component w along the path the ground speed g(s) = v(s) + w is
  piecewise linear as well, and the time to fly a segment of length d from ground speed g_a to
  g_b is exactly d / L(g_a, g_b), L being the logarithmic mean (t = integral ds / g(s)). This is
  the "exact kinematics" every answer of the planner is checked against (`profile_times`,
  `peak_acceleration`, `check_limits`).

* The planning model: the ground *slowness* p = 1 / g piecewise linear in s between knots. Its
  segment time is exactly d (p_a + p_b) / 2, linear in the unknowns, so the QP's stay times are
  not an approximation of its speeds (see docs/planner.md). Its acceleration a = g dg/ds =
  -p' / p^3 is largest at the fast end of a segment, so |p_b - p_a| <= a_max d min(p_a, p_b)^3
  bounds it exactly (`accel_step`, `decel_reach`). `model_to_profile` turns a model profile into
  a SpeedProfile with `SUBKNOTS` knots per segment: linear interpolation of the speed between
  sub-knots lies above 1 / p (1 / p is convex in s), so the flown profile is never slower than
  the model, and by the mean value theorem its peak acceleration is never above the model's.

Units: metres, seconds, m/s, m/s^2; slowness in s/m.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from testbed.plan.tolerances import ACCEL_EPS_MPS2, RELATIVE_EPS, SPEED_EPS_MPS, START_SPEED_TOL_MPS
from testbed.profile import SpeedProfile

SUBKNOTS = 16
"""Knots of the flown profile per model segment (`model_to_profile`)."""
LOG_MEAN_SERIES_BELOW = 1e-4
"""`log_mean` uses its series where |b / a - 1| is below this (the closed form cancels there)."""


def log_mean(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Logarithmic mean (a - b) / ln(a / b) of positive arrays (same shape), a where a == b."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    x = b / a - 1.0
    small = np.abs(x) < LOG_MEAN_SERIES_BELOW
    with np.errstate(divide="ignore", invalid="ignore"):
        exact = a * x / np.log1p(x)
    # series of x / log1p(x) = 1 + x/2 - x^2/12 + x^3/24 near 0
    series = a * (1.0 + x / 2.0 - x * x / 12.0 + x**3 / 24.0)
    return np.where(small, series, exact)


def segment_times(d: np.ndarray, g_a: np.ndarray, g_b: np.ndarray) -> np.ndarray:
    """Exact time (s) to fly segments of length d (m) with ground speed linear in s from g_a to g_b (m/s)."""
    return np.asarray(d, dtype=float) / log_mean(g_a, g_b)


def _profile_knots(profile: SpeedProfile, s0: float, s1: float) -> np.ndarray:
    """Sorted knots covering [s0, s1]: s0, the profile's knots inside, s1."""
    inner = profile.s_m[(profile.s_m > s0) & (profile.s_m < s1)]
    return np.concatenate(([s0], inner, [s1])) if s1 > s0 else np.array([s0])


def profile_times(profile: SpeedProfile, s0: float, s_query: np.ndarray, wind_along_mps: float = 0.0) -> np.ndarray:
    """Exact time (s) from s0 to reach each along-path distance of s_query under `profile`.

    Args:
        profile: the airspeed profile (holds its end values outside its knots).
        s0: current along-path distance (m).
        s_query: (Q,) along-path distances (m); values below s0 give 0.
        wind_along_mps: steady wind component along the path (m/s).

    Returns:
        (Q,) times (s) relative to now.
    """
    s_query = np.atleast_1d(np.asarray(s_query, dtype=float))
    s_hi = float(max(np.max(s_query), s0))
    s = _profile_knots(profile, s0, s_hi)
    s = np.unique(np.concatenate((s, np.clip(s_query, s0, s_hi))))
    g = profile.speed_at(s) + wind_along_mps
    if np.any(g <= 0.0):
        raise ValueError("ground speed must stay positive along the profile")
    cum = np.concatenate(([0.0], np.cumsum(segment_times(np.diff(s), g[:-1], g[1:]))))
    return np.interp(np.clip(s_query, s0, s_hi), s, cum)


def peak_acceleration(profile: SpeedProfile, s0: float, s1: float, wind_along_mps: float = 0.0) -> float:
    """Largest |dv/dt| = g |dv/ds| (m/s^2) of `profile` flown over [s0, s1] (m).

    On a segment where v is linear in s, g dv/ds is largest at the faster end, so the peak over
    the segment is max(g_a, g_b) |v_b - v_a| / d: exact, not sampled.
    """
    s = _profile_knots(profile, s0, max(s1, s0))
    if s.size < 2:
        return 0.0
    v = profile.speed_at(s)
    g = v + wind_along_mps
    return float(np.max(np.maximum(g[:-1], g[1:]) * np.abs(np.diff(v)) / np.diff(s)))


def check_limits(
    profile: SpeedProfile,
    s0: float,
    s1: float,
    v_min: float,
    v_max: float,
    a_max: float,
    wind_along_mps: float = 0.0,
    v_now: float | None = None,
) -> list[str]:
    """Limit violations of `profile` over [s0, s1] (m), one line each; empty when it is within limits.

    Checks v_min <= v <= v_max (exact: v is linear between knots), the peak acceleration against
    a_max, and, when v_now is given, that the profile starts at the current speed (within
    START_SPEED_TOL_MPS), so that no step change of speed is commanded.
    """
    out: list[str] = []
    s = _profile_knots(profile, s0, max(s1, s0))
    v = profile.speed_at(s)
    if np.min(v) < v_min - SPEED_EPS_MPS or np.max(v) > v_max + SPEED_EPS_MPS:
        out.append(f"speed {np.min(v):.3f}..{np.max(v):.3f} m/s outside [{v_min}, {v_max}]")
    a = peak_acceleration(profile, s0, s1, wind_along_mps)
    if a > a_max * (1.0 + RELATIVE_EPS) + ACCEL_EPS_MPS2:
        out.append(f"peak acceleration {a:.4f} m/s^2 above {a_max}")
    if v_now is not None and abs(float(profile.speed_at(s0)) - v_now) > START_SPEED_TOL_MPS:
        out.append(f"profile starts at {float(profile.speed_at(s0)):.3f} m/s, the vehicle flies {v_now:.3f}")
    return out


# --- the planning model: slowness linear in s between knots -------------------------------------


def model_segment_times(s: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Stay times (s) of the model's segments: (K,) from knots s (K+1,) m and slowness p (K+1,) s/m."""
    return np.diff(s) * 0.5 * (p[:-1] + p[1:])


def model_arrival_times(s: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Model time (s) from knot 0 to every knot: (K+1,)."""
    return np.concatenate(([0.0], np.cumsum(model_segment_times(s, p))))


@njit("float64(float64, float64)", cache=True)
def accel_step(p_slow: float, c: float) -> float:
    """Smallest slowness reachable one segment away from slowness p_slow under the acceleration limit.

    Solves x + c x^3 = p_slow (the model's limit |p_a - p_b| <= c min(p_a, p_b)^3 with equality,
    c = a_max * d) in closed form; used both for speeding up forwards and, read backwards, for
    the fastest speed from which a later slower speed can still be reached.

    Compiled by numba (the search's envelopes call it in loops, `schedule.envelope`); its
    `py_func` is the same code run by Python, and gives the same bits (tested): the powers are
    written x ** 3.0, which both evaluate with the C library's pow (numba would expand x ** 3
    into two products, one ulp away).
    """
    if c <= 0.0:
        return p_slow
    # depressed cubic x^3 + P x - Q = 0 with P, Q > 0: one real root (Cardano)
    P = 1.0 / c
    Q = p_slow / c
    r = math.sqrt(Q * Q / 4.0 + P**3.0 / 27.0)
    x = math.copysign(abs(Q / 2.0 + r) ** (1.0 / 3.0), Q / 2.0 + r) + math.copysign(abs(Q / 2.0 - r) ** (1.0 / 3.0), Q / 2.0 - r)
    # one Newton step removes the cancellation error of the second cube root
    x -= (x + c * x**3.0 - p_slow) / (1.0 + 3.0 * c * x * x)
    return min(x, p_slow)


def decel_reach(p_fast: float, c: float) -> float:
    """Largest slowness reachable one segment after slowness p_fast when braking at the limit."""
    return p_fast + c * p_fast**3


def model_to_profile(s: np.ndarray, p: np.ndarray, wind_along_mps: float, subknots: int = SUBKNOTS) -> SpeedProfile:
    """The flown SpeedProfile of a model profile: airspeed 1 / p - w at `subknots` points per segment.

    Args:
        s: (K+1,) strictly increasing knots (m); p: (K+1,) ground slowness at the knots (s/m).
        wind_along_mps: wind component along the path (m/s).
    """
    s = np.asarray(s, dtype=float)
    p = np.asarray(p, dtype=float)
    if s.size == 1:
        return SpeedProfile(s.copy(), 1.0 / p - wind_along_mps)
    frac = np.arange(subknots) / subknots
    d = np.diff(s)
    ss = (s[:-1, None] + d[:, None] * frac[None, :]).ravel()
    pp = (p[:-1, None] + np.diff(p)[:, None] * frac[None, :]).ravel()
    ss = np.concatenate((ss, s[-1:]))
    pp = np.concatenate((pp, p[-1:]))
    keep = np.concatenate(([True], np.diff(ss) > 0.0))
    return SpeedProfile(ss[keep], 1.0 / pp[keep] - wind_along_mps)
