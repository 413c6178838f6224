"""GPS-like sensors: position and velocity with Gaussian noise, drawn from the run's Generator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GpsFix:
    """One measurement of N vehicles.

    Attributes:
        t_s: measurement time (s).
        pos_m: (N, 3) measured ENU position (m).
        vel_mps: (N, 3) measured ENU velocity (m/s).
        pos_sigma_m, vel_sigma_mps: the noise standard deviations the fix was drawn with.
    """

    t_s: float
    pos_m: np.ndarray
    vel_mps: np.ndarray
    pos_sigma_m: float
    vel_sigma_mps: float


class Gps:
    """GPS with independent Gaussian noise on each axis, sampled at `rate_hz`.

    Args:
        pos_sigma_m: position noise, one standard deviation per axis (m).
        vel_sigma_mps: velocity noise per axis (m/s).
        rate_hz: measurement rate (Hz).
        rng: the Generator all noise is drawn from.
    """

    def __init__(self, pos_sigma_m: float, vel_sigma_mps: float, rate_hz: float, rng: np.random.Generator):
        if pos_sigma_m < 0 or vel_sigma_mps < 0 or rate_hz <= 0:
            raise ValueError("sigmas must be >= 0 and the rate > 0")
        self.pos_sigma_m = float(pos_sigma_m)
        self.vel_sigma_mps = float(vel_sigma_mps)
        self.period_s = 1.0 / float(rate_hz)
        self._rng = rng
        self._next_s = 0.0

    def due(self, t_s: float) -> bool:
        """True when a measurement is due at time t_s (s) (tolerant to float steps)."""
        return t_s >= self._next_s - 1e-9

    def measure(self, t_s: float, pos_m: np.ndarray, vel_mps: np.ndarray) -> GpsFix:
        """Draw a fix of the true (N, 3) positions and velocities, and schedule the next one."""
        pos = np.asarray(pos_m, dtype=float)
        vel = np.asarray(vel_mps, dtype=float)
        noise = self._rng.standard_normal((2,) + pos.shape)
        self._next_s = max(self._next_s + self.period_s, t_s + 0.5 * self.period_s)
        return GpsFix(t_s, pos + self.pos_sigma_m * noise[0], vel + self.vel_sigma_mps * noise[1],
                      self.pos_sigma_m, self.vel_sigma_mps)
