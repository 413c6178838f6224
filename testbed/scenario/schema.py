"""The scenario schema: the frozen dataclasses a scenario file is validated into.

The loader (loader.py) fills them from a TOML file; units are SI (m, m/s, s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from testbed.config import (Environment, Origin, PlannerConfig, PredictorConfig, SeparationConfig, Sensors,
                            SpreadMode, choices)

SPREAD_MODES = choices(SpreadMode)

# The names the scenario tables had before the configs moved to testbed/config.py.
Predictor = PredictorConfig
Separation = SeparationConfig
Planner = PlannerConfig


@dataclass(frozen=True)
class Uav:
    """One aircraft of the scenario.

    Attributes:
        waypoints: (W, 3) ENU metres, W >= 2 (as a tuple of 3-tuples, frozen).
    """

    id: str
    aircraft: str
    cooperative: bool
    min_speed_mps: float
    max_speed_mps: float
    initial_speed_mps: float
    nominal_speed_mps: float
    max_accel_mps2: float
    altitude_m: float
    start_s: float
    waypoints: tuple[tuple[float, float, float], ...]

    @property
    def waypoints_array(self) -> np.ndarray:
        """(W, 3) ENU waypoints (m)."""
        return np.array(self.waypoints, dtype=float)

    @property
    def path_length_m(self) -> float:
        """Horizontal length of the waypoint path (m): the guidance's along-path measure."""
        d = np.diff(self.waypoints_array, axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())

    @property
    def nominal_duration_s(self) -> float:
        """Path length over nominal speed (s)."""
        return self.path_length_m / self.nominal_speed_mps


@dataclass(frozen=True)
class Scenario:
    """A validated scenario."""

    name: str
    description: str
    duration_s: float
    seed: int
    origin: Origin
    environment: Environment
    sensors: Sensors
    predictor: PredictorConfig
    separation: SeparationConfig
    planner: PlannerConfig
    uavs: tuple[Uav, ...]
    source: str = "<memory>"

    def uav(self, uav_id: str) -> Uav:
        for u in self.uavs:
            if u.id == uav_id:
                return u
        raise KeyError(uav_id)
