"""Speed profiles: commanded airspeed as a function of along-path distance.

The planner produces one per cooperative UAV; the truth autopilot and the particle predictor
both read the commanded speed from it, so that a plan is flown and predicted the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SpeedProfile:
    """Piecewise-linear airspeed command over along-path distance.

    Attributes:
        s_m: (K,) strictly increasing along-path distances of the knots (m), K >= 1.
        v_mps: (K,) commanded airspeed at the knots (m/s). Before the first knot the first
            value holds, after the last knot the last value.
    """

    s_m: np.ndarray
    v_mps: np.ndarray

    def __post_init__(self) -> None:
        s = np.atleast_1d(np.asarray(self.s_m, dtype=float))
        v = np.atleast_1d(np.asarray(self.v_mps, dtype=float))
        if s.shape != v.shape or s.ndim != 1 or s.size == 0:
            raise ValueError(f"s_m and v_mps must be equal-length 1-D arrays, got {s.shape}, {v.shape}")
        if s.size > 1 and np.any(np.diff(s) <= 0):
            raise ValueError("s_m must be strictly increasing")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(v)) and np.all(v > 0)):
            raise ValueError("speed profile values must be finite and speeds positive")
        s.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "s_m", s)
        object.__setattr__(self, "v_mps", v)

    @classmethod
    def constant(cls, v_mps: float) -> "SpeedProfile":
        """The same speed everywhere."""
        return cls(np.array([0.0]), np.array([float(v_mps)]))

    def speed_at(self, s: np.ndarray | float) -> np.ndarray:
        """Commanded airspeed (m/s) at along-path distances s (any shape, m)."""
        return np.interp(s, self.s_m, self.v_mps)

    def speed_at_scalar(self, s: float) -> float:
        """Commanded airspeed (m/s) at one along-path distance s (m): the truth loop's fast path."""
        if self.v_mps.shape[0] == 1:
            return float(self.v_mps[0])
        return float(np.interp(s, self.s_m, self.v_mps))

    @property
    def is_constant(self) -> bool:
        return bool(np.all(self.v_mps == self.v_mps[0]))

    def same_as(self, other: "SpeedProfile") -> bool:
        """The same knots and speeds, bit for bit (a profile re-sent unchanged is no new plan)."""
        return (self.s_m.shape == other.s_m.shape and np.array_equal(self.s_m, other.s_m)
                and np.array_equal(self.v_mps, other.v_mps))
