"""The speed channel of the simplified model over one step: the draft's lag dv/dt = a_v (v_c - v),
with the acceleration and deceleration limits the identification may add (ModelParams.accel_max,
decel_max; inf: none), solved exactly for a command held over the step."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from testbed.predict.model import F32, ModelParams


@dataclass(frozen=True)
class SpeedLag:
    """Constants of the speed channel over one step h (s), for stacked particles (`of`).

    Each of a_v (1/s), accel_max, decel_max (m/s^2, inf: none), dec = exp(-a_v h) and
    kap = (1 - exp(-a_v h)) / (a_v h) is a Python float when every vehicle has the same value,
    else (N,) float32 per particle; dec and kap are evaluated in float64 per vehicle (the
    expressions FleetPropagator used before the limits). limited: some limit is finite.
    """

    h: float
    a_v: float | np.ndarray
    accel_max: float | np.ndarray
    decel_max: float | np.ndarray
    dec: float | np.ndarray
    kap: float | np.ndarray
    limited: bool

    @classmethod
    def of(cls, params: list[ModelParams], counts, h: float) -> "SpeedLag":
        """The constants of vehicles with `params` (V), counts[i] particles each, step h (s)."""
        cnt = np.asarray(counts, dtype=np.int64)
        per = lambda vals: per_particle(list(vals), cnt)  # noqa: E731
        return cls(float(h), per(p.a_v for p in params), per(p.accel_max for p in params),
                   per(p.decel_max for p in params), per(math.exp(-p.a_v * h) for p in params),
                   per((1.0 - math.exp(-p.a_v * h)) / (p.a_v * h) for p in params),
                   any(math.isfinite(p.accel_max) or math.isfinite(p.decel_max) for p in params))


def per_particle(values: list[float], counts: np.ndarray) -> float | np.ndarray:
    """A Python float when all vehicles share the value, else a (N,) float32 array."""
    if all(v == values[0] for v in values):
        return float(values[0])
    return np.repeat(np.asarray(values, dtype=F32), counts)


def speed_step(v0: np.ndarray, v_c: np.ndarray, lag: SpeedLag) -> tuple[np.ndarray, np.ndarray]:
    """Exact speed channel over a step lag.h with the command held: (v_end, v_mean).

    Solves dv/dt = clip(a_v (v_c - v), -decel_max, accel_max) from v0: while a_v |v_c - v|
    exceeds the limit of its sign, v changes linearly at that limit (until
    t1 = (|v_c - v0| - limit / a_v) / limit), then the lag decays exponentially.

    Args:
        v0: (N,) airspeed at the start (m/s), float32 or float64.
        v_c: (N,) commanded airspeed, already clipped to the vehicle's limits (m/s).
        lag: the step's constants (`SpeedLag.of`).

    Returns:
        v_end (N,): the airspeed after lag.h; v_mean (N,): its exact mean over the step (the
        distance flown is v_mean h). Same dtype as the inputs. Without limits (or for
        particles whose rate is within them) these are v_c + (v0 - v_c) dec and
        v_c + (v0 - v_c) kap, the unlimited lag's operations exactly.
    """
    dv = v0 - v_c
    v_mean = v_c + dv * lag.kap
    v_end = v_c + dv * lag.dec
    if not lag.limited:
        return v_end, v_mean
    lim = np.where(dv < 0, lag.accel_max, lag.decel_max)
    sat = lag.a_v * np.abs(dv) > lim
    if sat.any():
        idx = np.nonzero(sat)[0]
        a_v = lag.a_v[idx] if isinstance(lag.a_v, np.ndarray) else lag.a_v
        v_end[idx], v_mean[idx] = _rate_limited_speed(v0[idx], v_c[idx], a_v, lim[idx], lag.h)
    return v_end, v_mean


def _rate_limited_speed(v0, v_c, a_v, lim, h: float) -> tuple[np.ndarray, np.ndarray]:
    """`speed_step` for particles that start rate-limited (a_v |v_c - v0| > lim), in float64."""
    v0, v_c, lim = (np.asarray(x, dtype=float) for x in (v0, v_c, lim))
    a_v = np.asarray(a_v, dtype=float)
    gap = v_c - v0
    sgn, e = np.sign(gap), np.abs(gap)
    t1 = np.minimum((e - lim / a_v) / lim, h)
    left = e - lim * t1  # |v_c - v| when the limit lets go (lim / a_v), or at h
    rest = h - t1
    w_end = left * np.exp(-a_v * rest)
    # the integral of |v_c - v| over the step: the linear phase, then the exponential one
    w_sum = e * t1 - 0.5 * lim * t1 * t1 - left * np.expm1(-a_v * rest) / a_v
    return v_c - sgn * w_end, v_c - sgn * (w_sum / h)
