"""Scenario files (TOML): loaded once, validated, returned as frozen dataclasses.

Nothing else in the testbed reads TOML scenarios. The format is the contract of
`interfaces.md`; every error is an `InputError` naming the file, the key and what was expected.
Units are SI (m, m/s, s); angles in files are degrees.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from testbed.errors import InputError
from testbed.resources import scenario_path
from testbed.turbulence import TURBULENCE_LEVELS

SPREAD_MODES = ("paper", "encounter")


@dataclass(frozen=True)
class Origin:
    """Geodetic origin of the local east-north-up frame."""

    lat_deg: float = 37.41
    lon_deg: float = -6.00
    ground_m: float = 0.0


@dataclass(frozen=True)
class Environment:
    """Steady wind (east, north, up; m/s) and the Dryden turbulence level."""

    wind_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence: str = "none"


@dataclass(frozen=True)
class Sensors:
    """GPS-like measurement noise (one standard deviation) and rate."""

    gps_position_sigma_m: float = 2.0
    gps_velocity_sigma_mps: float = 0.3
    rate_hz: float = 1.0


@dataclass(frozen=True)
class Predictor:
    """Particle predictor settings."""

    particles: int = 1000
    horizon_s: float = 30.0
    period_s: float = 1.0
    sample_s: float = 1.0


@dataclass(frozen=True)
class Separation:
    """Grid and separation settings.

    Attributes:
        cell_m: grid cell edge (m).
        safety_cells: sigma_safe (cells).
        minimum_m: true 3-D distance that must never be violated (m).
        spread: "paper" (one spread per vehicle and iteration) or "encounter" (the spread at the
            time of the encounter).
    """

    cell_m: float = 10.0
    safety_cells: float = 2.0
    minimum_m: float = 20.0
    spread: str = "encounter"


@dataclass(frozen=True)
class Planner:
    """Planner settings: resolver name, ordering time margin (s), search budget."""

    resolver: str = "paper"
    margin_s: float = 1.0
    max_nodes: int = 2000
    max_time_s: float = 2.0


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
    predictor: Predictor
    separation: Separation
    planner: Planner
    uavs: tuple[Uav, ...]
    source: str = "<memory>"

    def uav(self, uav_id: str) -> Uav:
        for u in self.uavs:
            if u.id == uav_id:
                return u
        raise KeyError(uav_id)


# --- validation helpers -------------------------------------------------------------------


class _Reader:
    """Reads one TOML table, tracking which keys were used so unknown keys can be reported."""

    def __init__(self, file: str, table: dict[str, Any], prefix: str):
        self.file = file
        self.table = table
        self.prefix = prefix

    def key(self, name: str) -> str:
        return f"{self.prefix}{name}"

    def error(self, name: str, message: str) -> InputError:
        return InputError(message, file=self.file, key=self.key(name))

    def check_known(self, known: set[str]) -> None:
        unknown = sorted(set(self.table) - known)
        if unknown:
            raise self.error(unknown[0], f"unknown key; expected one of {', '.join(sorted(known))}")

    def _get(self, name: str, default: Any, required: bool) -> Any:
        if name not in self.table:
            if required:
                raise self.error(name, "missing required key")
            return default
        return self.table[name]

    def number(self, name: str, default: float | None = None, *, required: bool = False,
               positive: bool = False, nonneg: bool = False) -> float:
        value = self._get(name, default, required)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"expected a number, got {_describe(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, f"expected a finite number, got {value}")
        if positive and value <= 0:
            raise self.error(name, f"expected a number > 0, got {value:g}")
        if nonneg and value < 0:
            raise self.error(name, f"expected a number >= 0, got {value:g}")
        return value

    def integer(self, name: str, default: int | None = None, *, required: bool = False,
                positive: bool = False, nonneg: bool = False) -> int:
        value = self._get(name, default, required)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected an integer, got {_describe(value)}")
        if positive and value <= 0:
            raise self.error(name, f"expected an integer > 0, got {value}")
        if nonneg and value < 0:
            raise self.error(name, f"expected an integer >= 0, got {value}")
        return value

    def string(self, name: str, default: str | None = None, *, required: bool = False,
               choices: tuple[str, ...] | None = None) -> str:
        value = self._get(name, default, required)
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {_describe(value)}")
        if choices is not None and value not in choices:
            raise self.error(name, f"expected one of {', '.join(repr(c) for c in choices)}, got {value!r}")
        return value

    def boolean(self, name: str, default: bool | None = None, *, required: bool = False) -> bool:
        value = self._get(name, default, required)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {_describe(value)}")
        return value

    def vector(self, name: str, length: int, default: tuple[float, ...] | None = None) -> tuple[float, ...]:
        value = self._get(name, default, False)
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise self.error(name, f"expected a list of {length} numbers, got {_describe(value)}")
        out = []
        for x in value:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
                raise self.error(name, f"expected a list of {length} finite numbers, got {value!r}")
            out.append(float(x))
        return tuple(out)

    def table_of(self, name: str) -> "_Reader":
        value = self.table.get(name, {})
        if not isinstance(value, dict):
            raise self.error(name, f"expected a table [{name}], got {_describe(value)}")
        return _Reader(self.file, value, f"{self.key(name)}.")


def _describe(value: Any) -> str:
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"number {value!r}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, list):
        return f"a list of {len(value)} items"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__


# --- loading ------------------------------------------------------------------------------

_TOP_KEYS = {"name", "description", "duration_s", "seed", "origin", "environment", "sensors",
             "predictor", "separation", "planner", "uav"}
_UAV_KEYS = {"id", "aircraft", "cooperative", "min_speed_mps", "max_speed_mps",
             "initial_speed_mps", "nominal_speed_mps", "max_accel_mps2", "altitude_m", "start_s",
             "waypoints"}


def load_scenario(path: str | Path, *, check_aircraft: bool = True) -> Scenario:
    """Load and validate a scenario file.

    Args:
        path: a TOML file, or the stem of a scenario of the library (e.g. "paper_three_uav").
        check_aircraft: check that each UAV's airframe exists and can fly its speeds.

    Raises:
        InputError: one line naming the file, the key and what was expected.
    """
    p = scenario_path(path)
    file = str(p)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("no such scenario file (nor a library scenario of that name)", file=file) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the file: {exc}", file=file) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}", file=file) from None
    return parse_scenario(data, file=file, default_name=p.stem, check_aircraft=check_aircraft)


def parse_scenario(data: dict[str, Any], *, file: str = "<memory>", default_name: str = "scenario",
                   check_aircraft: bool = True) -> Scenario:
    """Validate a scenario already parsed from TOML (see `load_scenario`)."""
    top = _Reader(file, data, "")
    top.check_known(_TOP_KEYS)

    name = top.string("name", default_name)
    if not name or any(c in name for c in "/\\ "):
        raise top.error("name", f"expected a non-empty name without spaces or slashes, got {name!r}")
    description = top.string("description", "")
    duration = top.number("duration_s", required=True, positive=True)
    seed = top.integer("seed", 0, nonneg=True)

    r = top.table_of("origin")
    r.check_known({"lat_deg", "lon_deg", "ground_m"})
    origin = Origin(r.number("lat_deg", 37.41), r.number("lon_deg", -6.0), r.number("ground_m", 0.0))
    if not -89.0 <= origin.lat_deg <= 89.0:
        raise r.error("lat_deg", f"expected a latitude in [-89, 89] degrees, got {origin.lat_deg:g}")
    if not -180.0 <= origin.lon_deg <= 360.0:
        raise r.error("lon_deg", f"expected a longitude in [-180, 360] degrees, got {origin.lon_deg:g}")

    r = top.table_of("environment")
    r.check_known({"wind_mps", "turbulence"})
    environment = Environment(r.vector("wind_mps", 3, (0.0, 0.0, 0.0)),  # type: ignore[arg-type]
                              r.string("turbulence", "none", choices=TURBULENCE_LEVELS))

    r = top.table_of("sensors")
    r.check_known({"gps_position_sigma_m", "gps_velocity_sigma_mps", "rate_hz"})
    sensors = Sensors(r.number("gps_position_sigma_m", 2.0, nonneg=True),
                      r.number("gps_velocity_sigma_mps", 0.3, nonneg=True),
                      r.number("rate_hz", 1.0, positive=True))

    r = top.table_of("predictor")
    r.check_known({"particles", "horizon_s", "period_s", "sample_s"})
    predictor = Predictor(r.integer("particles", 1000, positive=True),
                          r.number("horizon_s", 30.0, positive=True),
                          r.number("period_s", 1.0, positive=True),
                          r.number("sample_s", 1.0, positive=True))
    if predictor.sample_s > predictor.horizon_s:
        raise r.error("sample_s", f"expected at most horizon_s ({predictor.horizon_s:g}), got {predictor.sample_s:g}")

    r = top.table_of("separation")
    r.check_known({"cell_m", "safety_cells", "minimum_m", "spread"})
    cell = r.number("cell_m", 10.0, positive=True)
    safety = r.number("safety_cells", 2.0, nonneg=True)
    separation = Separation(cell, safety, r.number("minimum_m", safety * cell, positive=True),
                            r.string("spread", "encounter", choices=SPREAD_MODES))

    r = top.table_of("planner")
    r.check_known({"resolver", "margin_s", "max_nodes", "max_time_s"})
    planner = Planner(r.string("resolver", "paper"), r.number("margin_s", 1.0, nonneg=True),
                      r.integer("max_nodes", 2000, positive=True), r.number("max_time_s", 2.0, positive=True))

    raw_uavs = data.get("uav")
    if raw_uavs is None:
        raise top.error("uav", "missing required key: expected one or more [[uav]] tables")
    if not isinstance(raw_uavs, list) or not all(isinstance(u, dict) for u in raw_uavs):
        raise top.error("uav", "expected an array of tables [[uav]]")
    if not raw_uavs:
        raise top.error("uav", "expected at least one [[uav]] table")
    uavs = tuple(_parse_uav(file, i, u, check_aircraft) for i, u in enumerate(raw_uavs))
    seen: set[str] = set()
    for i, u in enumerate(uavs):
        if u.id in seen:
            raise InputError(f"duplicate id {u.id!r}; expected every UAV id to be unique",
                             file=file, key=f"uav[{i}].id")
        seen.add(u.id)

    return Scenario(name, description, duration, seed, origin, environment, sensors, predictor,
                    separation, planner, uavs, file)


def _parse_uav(file: str, index: int, table: dict[str, Any], check_aircraft: bool) -> Uav:
    r = _Reader(file, table, f"uav[{index}].")
    r.check_known(_UAV_KEYS)
    uav_id = r.string("id", required=True)
    if not uav_id.strip():
        raise r.error("id", "expected a non-empty string")
    aircraft = r.string("aircraft", required=True)
    cooperative = r.boolean("cooperative", True)
    v_min = r.number("min_speed_mps", required=True, positive=True)
    v_max = r.number("max_speed_mps", required=True, positive=True)
    if v_min > v_max:
        raise r.error("min_speed_mps", f"expected at most max_speed_mps ({v_max:g}), got {v_min:g}")
    v0 = r.number("initial_speed_mps", v_min)
    if not v_min <= v0 <= v_max:
        raise r.error("initial_speed_mps", f"expected a speed within [{v_min:g}, {v_max:g}] m/s, got {v0:g}")
    v_nom = r.number("nominal_speed_mps", v0)
    if not v_min <= v_nom <= v_max:
        raise r.error("nominal_speed_mps", f"expected a speed within [{v_min:g}, {v_max:g}] m/s, got {v_nom:g}")
    a_max = r.number("max_accel_mps2", 2.0, positive=True)
    altitude = r.number("altitude_m", 100.0)
    start = r.number("start_s", 0.0, nonneg=True)

    raw_wp = r._get("waypoints", None, True)
    if not isinstance(raw_wp, list):
        raise r.error("waypoints", f"expected a list of [east, north] or [east, north, up] points, got {_describe(raw_wp)}")
    if len(raw_wp) < 2:
        raise r.error("waypoints", f"expected at least two waypoints, got {len(raw_wp)}")
    points = []
    for j, w in enumerate(raw_wp):
        if not isinstance(w, list) or len(w) not in (2, 3):
            raise InputError(f"expected [east, north] or [east, north, up] in metres, got {w!r}",
                             file=file, key=f"uav[{index}].waypoints[{j}]")
        if any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)) for x in w):
            raise InputError(f"expected finite numbers, got {w!r}", file=file, key=f"uav[{index}].waypoints[{j}]")
        points.append((float(w[0]), float(w[1]), float(w[2]) if len(w) == 3 else altitude))
    for j in range(1, len(points)):
        if math.hypot(points[j][0] - points[j - 1][0], points[j][1] - points[j - 1][1]) < 1.0:
            raise InputError("expected consecutive waypoints at least 1 m apart horizontally",
                             file=file, key=f"uav[{index}].waypoints[{j}]")

    if check_aircraft:
        _check_airframe(r, aircraft, v_min, v_max)
    return Uav(uav_id, aircraft, cooperative, v_min, v_max, v0, v_nom, a_max, altitude, start, tuple(points))


def _check_airframe(r: _Reader, aircraft: str, v_min: float, v_max: float) -> None:
    """The airframe must exist, and the UAV's speed range must lie in its flight envelope."""
    from testbed.sim.airframes import airframe_exists, airframe_limits, available_aircraft, has_testbed_autopilot

    if not airframe_exists(aircraft):
        raise r.error("aircraft", f"no airframe {aircraft!r}; expected one of {', '.join(available_aircraft())} "
                                  "or a stock JSBSim model")
    if not has_testbed_autopilot(aircraft):
        raise r.error("aircraft", f"airframe {aircraft!r} has no testbed autopilot (ap/* set-points) and cannot "
                                  f"follow waypoints; expected one of {', '.join(available_aircraft())}")
    limits = airframe_limits(aircraft)
    if limits is None:
        return
    if v_min < limits.min_speed_mps:
        raise r.error("min_speed_mps", f"airframe {aircraft!r} cannot fly {v_min:g} m/s; expected at least "
                                       f"{limits.min_speed_mps:g}")
    if v_max > limits.max_speed_mps:
        raise r.error("max_speed_mps", f"airframe {aircraft!r} cannot fly {v_max:g} m/s; expected at most "
                                       f"{limits.max_speed_mps:g}")
