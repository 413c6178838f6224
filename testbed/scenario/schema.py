"""The scenario schema: the frozen dataclasses a scenario file is validated into.

The loader (loader.py) fills them from a TOML file; units are SI (m, m/s, s). The defaults of a
file's optional keys are the defaults of these fields (and of the configs of testbed/config.py);
the loader reads them with `default_of`, so they are written here only. Both classes take
keyword arguments only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from testbed.config import (BoxMode, CrossTrack, Environment, Origin, PlannerConfig, PredictorConfig, SeparationConfig,
                            Sensors, SpreadMode, choices)

if TYPE_CHECKING:
    import numpy as np

SPREAD_MODES = choices(SpreadMode)
CROSS_TRACK_MODES = choices(CrossTrack)
BOX_MODES = choices(BoxMode)

# The names the scenario tables had before the configs moved to testbed/config.py.
Predictor = PredictorConfig
Separation = SeparationConfig
Planner = PlannerConfig


@dataclass(frozen=True, kw_only=True)
class Uav:
    """One aircraft of the scenario (a `[[uav]]` table).

    The fields with a default are the optional keys of the table. Two defaults depend on other
    keys: initial_speed_mps defaults to min_speed_mps, nominal_speed_mps to initial_speed_mps
    (`initial_speed_default`, `nominal_speed_default`).

    Attributes:
        id: unique within the scenario; a file name and Rerun entity path component.
        aircraft: a folder of aircraft/ (or a stock JSBSim model).
        cooperative: False for a mobile obstacle whose speed is never changed.
        min_speed_mps, max_speed_mps: the airspeed range (m/s).
        initial_speed_mps: airspeed at appearance (m/s).
        nominal_speed_mps: the planned profile's reference airspeed (m/s).
        max_accel_mps2: largest along-path acceleration the planner may command (m/s^2); it plans
            with no more than the airframe's identified limits (run/vehicle_states.py).
        altitude_m: height above the origin's ground for waypoints given as [east, north] (m).
        start_s: when the UAV appears at its first waypoint (s).
        waypoints: (W, 3) ENU metres, W >= 2 (as a tuple of 3-tuples, frozen).
    """

    id: str
    aircraft: str
    min_speed_mps: float
    max_speed_mps: float
    initial_speed_mps: float
    nominal_speed_mps: float
    waypoints: tuple[tuple[float, float, float], ...]
    cooperative: bool = True
    max_accel_mps2: float = 2.0
    altitude_m: float = 100.0
    start_s: float = 0.0

    @staticmethod
    def initial_speed_default(min_speed_mps: float) -> float:
        """initial_speed_mps when a file omits it: the minimum speed (m/s)."""
        return min_speed_mps

    @staticmethod
    def nominal_speed_default(initial_speed_mps: float) -> float:
        """nominal_speed_mps when a file omits it: the initial speed (m/s)."""
        return initial_speed_mps

    @property
    def waypoints_array(self) -> np.ndarray:
        """(W, 3) ENU waypoints (m)."""
        import numpy as np  # here, so that checking a scenario does not load numpy

        return np.array(self.waypoints, dtype=float)

    @property
    def path_length_m(self) -> float:
        """Horizontal length of the waypoint path (m): the guidance's along-path measure."""
        import numpy as np

        d = np.diff(self.waypoints_array, axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())

    @property
    def nominal_duration_s(self) -> float:
        """Path length over nominal speed (s)."""
        return self.path_length_m / self.nominal_speed_mps


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A validated scenario.

    Attributes:
        name: defaults to the file's stem; a file name and Rerun recording id.
        description: one line for humans.
        duration_s: simulated time (s).
        seed: the default seed of a run; --seed overrides it.
        uavs: at least one.
        source: the file it was read from.
    """

    name: str
    duration_s: float
    uavs: tuple[Uav, ...]
    description: str = ""
    seed: int = 0
    origin: Origin = Origin()
    environment: Environment = Environment()
    sensors: Sensors = Sensors()
    predictor: PredictorConfig = PredictorConfig()
    separation: SeparationConfig = SeparationConfig()
    planner: PlannerConfig = PlannerConfig()
    source: str = "<memory>"

    def uav(self, uav_id: str) -> Uav:
        for u in self.uavs:
            if u.id == uav_id:
                return u
        raise KeyError(uav_id)
