"""Scenario files (TOML): loaded once, validated, returned as frozen dataclasses (schema.py).

Nothing else in the testbed reads TOML scenarios. The format is the contract of
`interfaces.md`; every error is an `InputError` naming the file, the key and what was expected.
Units are SI (m, m/s, s); angles in files are degrees.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from testbed.errors import InputError
from testbed.resources import scenario_path
from testbed.config import (Environment, Origin, PlannerConfig, PredictorConfig, ResolverName, SeparationConfig,
                            Sensors, choices, default_of)
from testbed.scenario.schema import SPREAD_MODES, Scenario, Uav
from testbed.turbulence import TURBULENCE_LEVELS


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
    origin = Origin(*(r.number(k, default_of(Origin, k)) for k in ("lat_deg", "lon_deg", "ground_m")))
    if not -89.0 <= origin.lat_deg <= 89.0:
        raise r.error("lat_deg", f"expected a latitude in [-89, 89] degrees, got {origin.lat_deg:g}")
    if not -180.0 <= origin.lon_deg <= 360.0:
        raise r.error("lon_deg", f"expected a longitude in [-180, 360] degrees, got {origin.lon_deg:g}")

    r = top.table_of("environment")
    r.check_known({"wind_mps", "turbulence"})
    environment = Environment(r.vector("wind_mps", 3, default_of(Environment, "wind_mps")),  # type: ignore[arg-type]
                              r.string("turbulence", default_of(Environment, "turbulence"),  # type: ignore[arg-type]
                                       choices=TURBULENCE_LEVELS))

    r = top.table_of("sensors")
    r.check_known({"gps_position_sigma_m", "gps_velocity_sigma_mps", "rate_hz"})
    sensors = Sensors(r.number("gps_position_sigma_m", default_of(Sensors, "gps_position_sigma_m"), nonneg=True),
                      r.number("gps_velocity_sigma_mps", default_of(Sensors, "gps_velocity_sigma_mps"), nonneg=True),
                      r.number("rate_hz", default_of(Sensors, "rate_hz"), positive=True))

    r = top.table_of("predictor")
    r.check_known({"particles", "horizon_s", "period_s", "sample_s"})
    predictor = PredictorConfig(r.integer("particles", default_of(PredictorConfig, "particles"), positive=True),
                                *(r.number(k, default_of(PredictorConfig, k), positive=True)
                                  for k in ("horizon_s", "period_s", "sample_s")))
    if predictor.sample_s > predictor.horizon_s:
        raise r.error("sample_s", f"expected at most horizon_s ({predictor.horizon_s:g}), got {predictor.sample_s:g}")

    r = top.table_of("separation")
    r.check_known({"cell_m", "safety_cells", "minimum_m", "spread"})
    cell = r.number("cell_m", default_of(SeparationConfig, "cell_m"), positive=True)
    safety = r.number("safety_cells", default_of(SeparationConfig, "safety_cells"), nonneg=True)
    separation = SeparationConfig(cell, safety, r.number("minimum_m", safety * cell, positive=True),
                                  r.string("spread", default_of(SeparationConfig, "spread"),  # type: ignore[arg-type]
                                           choices=SPREAD_MODES))

    r = top.table_of("planner")
    r.check_known({"resolver", "margin_s", "max_nodes", "max_time_s"})
    planner = PlannerConfig(
        resolver=r.string("resolver", default_of(PlannerConfig, "resolver"),  # type: ignore[arg-type]
                          choices=choices(ResolverName)),
        margin_s=r.number("margin_s", default_of(PlannerConfig, "margin_s"), nonneg=True),
        max_nodes=r.integer("max_nodes", default_of(PlannerConfig, "max_nodes"), positive=True),
        max_time_s=r.number("max_time_s", default_of(PlannerConfig, "max_time_s"), positive=True))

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
    from testbed.scenario.catalogue import airframe_exists, airframe_limits, available_aircraft, has_testbed_autopilot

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
