"""The rules that relate several keys of a scenario: heights against the ground and the ceiling,
start times against the duration, the wind against the slowest UAV (limits.py gives each limit
and its reason)."""

from __future__ import annotations

import math

from testbed.config import Environment, Origin
from testbed.errors import InputError
from testbed.scenario.limits import (MAX_ALTITUDE_ASL_M, MAX_VERTICAL_WIND_MPS, MIN_HEIGHT_M, WIND_FRACTION)
from testbed.scenario.reader import show
from testbed.scenario.schema import Uav


def check_heights(file: str, origin: Origin, uavs: tuple[Uav, ...]) -> None:
    """Every UAV's altitude_m and every waypoint's up coordinate (height above origin.ground_m)
    at least MIN_HEIGHT_M, and ground_m plus it at most MAX_ALTITUDE_ASL_M."""
    ceiling = MAX_ALTITUDE_ASL_M - origin.ground_m
    for i, u in enumerate(uavs):
        if u.altitude_m > ceiling:
            raise InputError(f"expected at most {ceiling:g} m (origin.ground_m {origin.ground_m:g} m + altitude_m "
                             f"at most {MAX_ALTITUDE_ASL_M:g} m above sea level, the airframes' ceiling), "
                             f"got {show(u.altitude_m)}", file=file, key=f"uav[{i}].altitude_m")
        for j, (_, _, up) in enumerate(u.waypoints):
            if up < MIN_HEIGHT_M or up > ceiling:
                raise InputError(f"expected an up coordinate (height above origin.ground_m) in "
                                 f"[{MIN_HEIGHT_M:g}, {ceiling:g}] m: JSBSim cannot fly at or below the ground, "
                                 f"and ground_m + up must stay under the {MAX_ALTITUDE_ASL_M:g} m ceiling; "
                                 f"got {show(up)}", file=file, key=f"uav[{i}].waypoints[{j}]")


def check_start_times(file: str, duration_s: float, uavs: tuple[Uav, ...]) -> None:
    """Every UAV appears before the end of the run."""
    for i, u in enumerate(uavs):
        if not u.start_s < duration_s:
            raise InputError(f"expected a start before duration_s ({duration_s:g} s), or the UAV never "
                             f"appears; got {show(u.start_s)}", file=file, key=f"uav[{i}].start_s")


def check_wind(file: str, environment: Environment, uavs: tuple[Uav, ...]) -> None:
    """The steady horizontal wind at most WIND_FRACTION of the slowest UAV's minimum airspeed, and
    its vertical part at most MAX_VERTICAL_WIND_MPS."""
    east, north, up = environment.wind_mps
    slowest = min(uavs, key=lambda u: u.min_speed_mps)
    limit = WIND_FRACTION * slowest.min_speed_mps
    horizontal = math.hypot(east, north)
    if horizontal > limit:
        raise InputError(f"expected a horizontal wind speed of at most {limit:g} m/s ({WIND_FRACTION:g} x the "
                         f"slowest min_speed_mps, {slowest.min_speed_mps:g} m/s of UAV {slowest.id!r}: faster "
                         f"wind stops it upwind), got {horizontal:g} m/s from {show(list(environment.wind_mps))}",
                         file=file, key="environment.wind_mps")
    if abs(up) > MAX_VERTICAL_WIND_MPS:
        raise InputError(f"expected a vertical wind of at most {MAX_VERTICAL_WIND_MPS:g} m/s either way (the "
                         f"autopilots hold altitude and speed up to there), got {show(up)} m/s",
                         file=file, key="environment.wind_mps")
