"""Scenario files (TOML): loaded once, validated, returned as frozen dataclasses (schema.py).

Nothing else in the testbed reads TOML scenarios. The format is the contract of
`interfaces.md`; every error is an `InputError` naming the file, the full key, what was expected
and the value received. Units are SI (m, m/s, s); angles in files are degrees. The defaults come
from the dataclasses (`default_of`), the limits from limits.py, the rules relating several keys
from checks.py, the estimate of what a run needs from budget.py.
"""

from __future__ import annotations

import math
import os
import stat
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from testbed.config import (GUIDANCE_STEP_S, Environment, Origin, PlannerConfig, PredictorConfig, ResolverName,
                            SeparationConfig, Sensors, Tracking, choices, default_of)
from testbed.errors import InputError
from testbed.resources import scenario_path
from testbed.scenario.budget import check_budget
from testbed.scenario.checks import check_heights, check_start_times, check_wind
from testbed.scenario.limits import (MAX_DESCRIPTION_CHARS, MAX_FILE_BYTES, MAX_HORIZONTAL_M, MAX_UAVS,
                                     MAX_WAYPOINTS, MIN_WAYPOINT_SPACING_M, NAME_PATTERN, NAME_RULE)
from testbed.scenario.overrides import apply_overrides
from testbed.scenario.reader import TableReader, describe, is_finite_number, show
from testbed.scenario.schema import BOX_MODES, CROSS_TRACK_MODES, SPREAD_MODES, Scenario, Uav
from testbed.turbulence import TURBULENCE_LEVELS

_TOP_KEYS = {"name", "description", "duration_s", "seed", "origin", "environment", "sensors",
             "predictor", "separation", "planner", "uav"}
_UAV_KEYS = {"id", "aircraft", "cooperative", "min_speed_mps", "max_speed_mps",
             "initial_speed_mps", "nominal_speed_mps", "max_accel_mps2", "altitude_m", "start_s",
             "waypoints"}


# --- the file -------------------------------------------------------------------------------


def load_scenario(path: str | Path, *, check_aircraft: bool = True, overrides: Sequence[str] = ()) -> Scenario:
    """Load and validate a scenario file.

    Args:
        path: a TOML file, or the stem of a scenario of the library (e.g. "paper_three_uav").
        check_aircraft: check that each UAV's airframe exists and can fly its speeds.
        overrides: `TABLE.KEY=VALUE` settings merged into the file's tables before validation
            (a study's changed setting, overrides.py; the file is not touched).

    Raises:
        InputError: one line naming the file, the key and what was expected (a malformed
            override: the key "--set").
    """
    p = scenario_path(path)
    file = str(p)
    text = read_text(p)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}", file=file) from None
    except RecursionError:
        raise InputError("not valid TOML: nested too deeply", file=file) from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        raise InputError(f"not valid TOML: {exc}", file=file) from None
    if overrides:
        data = apply_overrides(data, overrides)
    return parse_scenario(data, file=file, default_name=p.stem, check_aircraft=check_aircraft)


def read_text(path: Path) -> str:
    """The text of a scenario file: a regular file of at most MAX_FILE_BYTES, UTF-8.

    The file is examined (os.stat) before it is opened, and opened without blocking, so that a
    device (/dev/zero) or a FIFO is refused at once instead of read for ever.
    """
    file = str(path)
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise InputError("no such scenario file (nor a library scenario of that name)", file=file) from None
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read the file: {_reason(exc)}", file=file) from None
    _check_regular(file, info)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
        with os.fdopen(fd, "rb") as f:
            _check_regular(file, os.fstat(f.fileno()))  # the file opened is the one examined
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise InputError(f"cannot read the file: {_reason(exc)}", file=file) from None
    if len(data) > MAX_FILE_BYTES:
        raise InputError(f"expected a file of at most {MAX_FILE_BYTES} bytes, got more", file=file)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"expected UTF-8 text, got byte 0x{data[exc.start]:02x} at offset {exc.start}",
                         file=file) from None


def _check_regular(file: str, info: os.stat_result) -> None:
    if not stat.S_ISREG(info.st_mode):
        kinds = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                 (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))
        kind = next((name for test, name in kinds if test(info.st_mode)), "not a regular file")
        raise InputError(f"expected a regular file, got {kind}", file=file)
    if info.st_size > MAX_FILE_BYTES:
        raise InputError(f"expected a file of at most {MAX_FILE_BYTES} bytes, got {info.st_size}", file=file)


def _reason(exc: Exception) -> str:
    return exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)


# --- the tables -----------------------------------------------------------------------------


def parse_scenario(data: dict[str, Any], *, file: str = "<memory>", default_name: str = "scenario",
                   check_aircraft: bool = True) -> Scenario:
    """Validate a scenario already parsed from TOML (see `load_scenario`)."""
    top = TableReader(file, data)
    top.check_known(_TOP_KEYS)
    name = _name(top, default_name)
    description = _description(top)
    duration = top.number("duration_s", required=True)
    seed = top.integer("seed", default_of(Scenario, "seed"))
    origin = _origin(top.table_of("origin"))
    environment = _environment(top.table_of("environment"))
    sensors = _sensors(top.table_of("sensors"))
    predictor = _predictor(top.table_of("predictor"))
    separation = _separation(top.table_of("separation"))
    planner = _planner(top.table_of("planner"))
    uavs = _uavs(top, check_aircraft)
    check_start_times(file, duration, uavs)
    check_heights(file, origin, uavs)
    check_wind(file, environment, uavs)
    scenario = Scenario(name=name, description=description, duration_s=duration, seed=seed, origin=origin,
                        environment=environment, sensors=sensors, predictor=predictor, separation=separation,
                        planner=planner, uavs=uavs, source=file)
    check_budget(scenario, file=file)
    return scenario


def check_name(r: TableReader, key: str, value: str, note: str = "") -> str:
    """`value` if it is a safe name (limits.NAME_PATTERN), else an InputError on `key`."""
    if NAME_PATTERN.fullmatch(value) is None or ".." in value:
        raise r.error(key, f"expected a name of {NAME_RULE}{note}, got {show(value)}")
    return value


def _name(top: TableReader, default_name: str) -> str:
    name = top.string("name", default_name)
    return check_name(top, "name", name, "" if "name" in top.table else "; the default is the file's stem")


def _description(top: TableReader) -> str:
    text = top.string("description", default_of(Scenario, "description"))
    if len(text) > MAX_DESCRIPTION_CHARS:
        raise top.error("description", f"expected at most {MAX_DESCRIPTION_CHARS} characters, got {len(text)}")
    bad = next((c for c in text if (ord(c) < 32 and c not in "\t\n") or 127 <= ord(c) < 160), None)
    if bad is not None:
        raise top.error("description", f"expected text without control characters, got {bad!r} in {show(text)}")
    return text


def _origin(r: TableReader) -> Origin:
    r.check_known({"lat_deg", "lon_deg", "ground_m"})
    return Origin(*(r.number(k, default_of(Origin, k)) for k in ("lat_deg", "lon_deg", "ground_m")))


def _environment(r: TableReader) -> Environment:
    r.check_known({"wind_mps", "turbulence"})
    wind = r.vector("wind_mps", 3, default_of(Environment, "wind_mps"))
    turbulence = r.string("turbulence", default_of(Environment, "turbulence"), choices=TURBULENCE_LEVELS)
    return Environment(wind, turbulence)  # type: ignore[arg-type]


def _sensors(r: TableReader) -> Sensors:
    keys = ("gps_position_sigma_m", "gps_velocity_sigma_mps", "rate_hz")
    r.check_known(set(keys))
    return Sensors(*(r.number(k, default_of(Sensors, k)) for k in keys))


def _predictor(r: TableReader) -> PredictorConfig:
    """Particles and times; the horizon a whole multiple of sample_s (the predictor samples it so)
    and at least one period; the period a whole multiple of the guidance step."""
    r.check_known({"particles", "horizon_s", "period_s", "sample_s", "cross_track"})
    particles = r.integer("particles", default_of(PredictorConfig, "particles"))
    horizon, period, sample = (r.number(k, default_of(PredictorConfig, k))
                               for k in ("horizon_s", "period_s", "sample_s"))
    if sample > horizon:
        raise r.error("sample_s", f"expected at most horizon_s ({horizon:g} s), got {show(sample)}")
    if not _is_multiple(horizon, sample):
        raise r.error("horizon_s", f"expected a whole multiple of sample_s ({sample:g} s), got {show(horizon)}")
    if period > horizon:
        raise r.error("period_s", f"expected at most horizon_s ({horizon:g} s): a plan must reach the next one, "
                                  f"got {show(period)}")
    if not _is_multiple(period, GUIDANCE_STEP_S):
        raise r.error("period_s", f"expected a whole multiple of the guidance step {GUIDANCE_STEP_S:g} s (plans "
                                  f"are made at guidance steps), got {show(period)}")
    cross = r.string("cross_track", default_of(PredictorConfig, "cross_track"), choices=CROSS_TRACK_MODES)
    return PredictorConfig(particles, horizon, period, sample, cross)  # type: ignore[arg-type]


def _is_multiple(x: float, step: float) -> bool:
    n = round(x / step)
    return n >= 1 and abs(n * step - x) <= 1e-6 * x


def _separation(r: TableReader) -> SeparationConfig:
    """Cells and thresholds; minimum_m defaults to safety_cells x cell_m (so a file that sets
    cell_m without minimum_m moves the threshold with it)."""
    r.check_known({"cell_m", "safety_cells", "minimum_m", "spread", "carry_s", "boxes"})
    cell = r.number("cell_m", default_of(SeparationConfig, "cell_m"))
    safety = r.number("safety_cells", default_of(SeparationConfig, "safety_cells"))
    if "minimum_m" in r.table:
        minimum = r.number("minimum_m")
    else:
        minimum = safety * cell
        rng = r.limit("minimum_m")
        if rng is not None and not rng.contains(minimum):
            raise r.error("minimum_m", f"expected a threshold in {rng.text()}, got the default safety_cells x "
                                       f"cell_m = {safety:g} x {cell:g} = {minimum:g} m: set minimum_m")
    spread = r.string("spread", default_of(SeparationConfig, "spread"), choices=SPREAD_MODES)
    carry = r.number("carry_s", default_of(SeparationConfig, "carry_s"))
    boxes = r.string("boxes", default_of(SeparationConfig, "boxes"), choices=BOX_MODES)
    return SeparationConfig(cell, safety, minimum, spread, carry, boxes)  # type: ignore[arg-type]


def _planner(r: TableReader) -> PlannerConfig:
    numbers = ("margin_s", "max_time_s", "tracking_gain_per_s", "tracking_max_correction_mps",
               "tracking_reserve_mps")
    switches = ("best_effort", "confirm", "whole_range", "improve")
    r.check_known({"resolver", "max_nodes", "tracking", *numbers, *switches})
    return PlannerConfig(
        resolver=r.string("resolver", default_of(PlannerConfig, "resolver"),  # type: ignore[arg-type]
                          choices=choices(ResolverName)),
        max_nodes=r.integer("max_nodes", default_of(PlannerConfig, "max_nodes")),
        tracking=r.string("tracking", default_of(PlannerConfig, "tracking"),  # type: ignore[arg-type]
                          choices=choices(Tracking)),
        **{k: r.number(k, default_of(PlannerConfig, k)) for k in numbers},
        **{k: r.boolean(k, default_of(PlannerConfig, k)) for k in switches})


# --- the UAVs -------------------------------------------------------------------------------


def _uavs(top: TableReader, check_aircraft: bool) -> tuple[Uav, ...]:
    raw = top.table.get("uav")
    if raw is None:
        raise top.error("uav", "missing required key: expected one or more [[uav]] tables")
    if not isinstance(raw, list) or not all(isinstance(u, dict) for u in raw):
        raise top.error("uav", f"expected one or more [[uav]] tables, got {describe(raw)}")
    if not 1 <= len(raw) <= MAX_UAVS:
        raise top.error("uav", f"expected 1 to {MAX_UAVS} UAVs, got {len(raw)}")
    uavs = tuple(_uav(TableReader(top.file, u, f"uav[{i}].", "uav."), check_aircraft) for i, u in enumerate(raw))
    seen: set[str] = set()
    for i, u in enumerate(uavs):
        if u.id in seen:
            raise InputError(f"duplicate id {u.id!r}; expected every UAV id to be unique", file=top.file,
                             key=f"uav[{i}].id")
        seen.add(u.id)
    return uavs


def _uav(r: TableReader, check_aircraft: bool) -> Uav:
    r.check_known(_UAV_KEYS)
    uav_id = check_name(r, "id", r.string("id", required=True))
    aircraft = check_name(r, "aircraft", r.string("aircraft", required=True))
    speeds = _speeds(r)
    altitude = r.number("altitude_m", default_of(Uav, "altitude_m"))
    if check_aircraft:
        _check_airframe(r, aircraft, speeds["min_speed_mps"], speeds["max_speed_mps"])
    return Uav(id=uav_id, aircraft=aircraft, **speeds,
               cooperative=r.boolean("cooperative", default_of(Uav, "cooperative")),
               max_accel_mps2=r.number("max_accel_mps2", default_of(Uav, "max_accel_mps2")),
               altitude_m=altitude, start_s=r.number("start_s", default_of(Uav, "start_s")),
               waypoints=_waypoints(r, altitude))


def _speeds(r: TableReader) -> dict[str, float]:
    """The four speeds of a UAV; initial and nominal inside [min, max], defaulted by the Uav rules."""
    v_min = r.number("min_speed_mps", required=True)
    v_max = r.number("max_speed_mps", required=True)
    if v_min > v_max:
        raise r.error("min_speed_mps", f"expected at most max_speed_mps ({v_max:g}), got {show(v_min)}")
    v0 = r.number("initial_speed_mps", Uav.initial_speed_default(v_min))
    if not v_min <= v0 <= v_max:
        raise r.error("initial_speed_mps", f"expected a speed within [{v_min:g}, {v_max:g}] m/s, "
                                           f"got {show(v0)}")
    v_nom = r.number("nominal_speed_mps", Uav.nominal_speed_default(v0))
    if not v_min <= v_nom <= v_max:
        raise r.error("nominal_speed_mps", f"expected a speed within [{v_min:g}, {v_max:g}] m/s, "
                                           f"got {show(v_nom)}")
    return {"min_speed_mps": v_min, "max_speed_mps": v_max, "initial_speed_mps": v0, "nominal_speed_mps": v_nom}


def _waypoints(r: TableReader, altitude: float) -> tuple[tuple[float, float, float], ...]:
    """2 to MAX_WAYPOINTS points (east, north) or (east, north, up) in metres, inside the local
    frame, consecutive ones at least MIN_WAYPOINT_SPACING_M apart horizontally. Heights are
    checked against the ground with the origin (checks.check_heights)."""
    raw = r.raw("waypoints", required=True)
    if not isinstance(raw, list):
        raise r.error("waypoints", f"expected a list of [east, north] or [east, north, up] points, got {describe(raw)}")
    if not 2 <= len(raw) <= MAX_WAYPOINTS:
        raise r.error("waypoints", f"expected 2 to {MAX_WAYPOINTS} waypoints, got {len(raw)}")
    points = []
    for j, w in enumerate(raw):
        key = f"waypoints[{j}]"
        if not isinstance(w, list) or len(w) not in (2, 3):
            raise r.error(key, f"expected [east, north] or [east, north, up] in metres, got {show(w)}")
        if not all(is_finite_number(x) for x in w):
            raise r.error(key, f"expected finite numbers, got {show(w)}")
        if max(abs(float(w[0])), abs(float(w[1]))) > MAX_HORIZONTAL_M:
            raise r.error(key, f"expected east and north within +-{MAX_HORIZONTAL_M:g} m of the origin (the flat "
                               f"local frame), got {show(w)}")
        points.append((float(w[0]), float(w[1]), float(w[2]) if len(w) == 3 else altitude))
    for j in range(1, len(points)):
        if math.dist(points[j][:2], points[j - 1][:2]) < MIN_WAYPOINT_SPACING_M:
            raise r.error(f"waypoints[{j}]", f"expected consecutive waypoints at least {MIN_WAYPOINT_SPACING_M:g} m "
                                             f"apart horizontally, got {show(list(points[j]))} after "
                                             f"{show(list(points[j - 1]))}")
    return tuple(points)


def _check_airframe(r: TableReader, aircraft: str, v_min: float, v_max: float) -> None:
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
