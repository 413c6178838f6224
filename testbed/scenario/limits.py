"""Every limit a scenario file must respect, in one table, with the reason for each.

The loader applies `RANGES` to every number it reads (by the key's generic name: `uav.altitude_m`
for `uav[3].altitude_m`) and the constants below to the rules that relate several keys
(checks.py) and to the estimate of what a run needs (budget.py). docs/interfaces.md lists the
same rules for users; tests/test_scenario.py checks that every key here is documented there.

The limits keep a scenario inside what the testbed can fly and compute: JSBSim's trim, the
airframes' envelopes, the loop's clock (GUIDANCE_STEP_S), and a machine's memory.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from testbed.config import GUIDANCE_STEP_S


@dataclass(frozen=True)
class Range:
    """An interval of accepted numbers, with its unit and the reason for it.

    Attributes:
        lo, hi: the bounds; `lo_open` / `hi_open` exclude them.
        unit: printed after the interval ("" for a count).
        why: one sentence for docs/interfaces.md.
    """

    lo: float
    hi: float
    unit: str
    why: str
    lo_open: bool = False
    hi_open: bool = False

    def contains(self, value: float) -> bool:
        above = value > self.lo if self.lo_open else value >= self.lo
        below = value < self.hi if self.hi_open else value <= self.hi
        return above and below

    def text(self) -> str:
        """The interval as written in messages, e.g. "(0, 3600] s"."""
        left = "(" if self.lo_open else "["
        right = ")" if self.hi_open else "]"
        unit = f" {self.unit}" if self.unit else ""
        return f"{left}{_num(self.lo)}, {_num(self.hi)}{right}{unit}"


def _num(x: float) -> str:
    if isinstance(x, int) or (float(x).is_integer() and abs(x) < 1e15):
        return str(int(x))
    return f"{x:g}"


# --- physics and the loop's clock -----------------------------------------------------------

MIN_HEIGHT_M = 10.0
"""Lowest height above the origin's ground (`origin.ground_m`) of every UAV altitude and waypoint
(m). The ground is flat at ground_m; JSBSim's trim at or below it fails or crashes natively
(segmentation fault). rascal110 and aerosonde were checked to trim and hold 10 m."""

MAX_ALTITUDE_ASL_M = 3000.0
"""Highest point of a path above sea level, ground_m + height (m). The airframes' limits.toml
speeds are measured at 100 m; the true airspeed of the stall grows with altitude, and at
6000 m aerosonde no longer trims at its 22 m/s minimum. Both airframes trim at 3000 m."""

MAX_HORIZONTAL_M = 100_000.0
"""Largest |east| and |north| of a waypoint (m): the flat local frame around the origin (at
100 km the Earth's curvature already separates ENU up from height by 785 m)."""

WIND_FRACTION = 0.8
"""The steady horizontal wind speed must be at most this fraction of the slowest UAV's
min_speed_mps. At or above 1 a UAV cannot hold its course in a cross wind nor make headway
upwind; the margin keeps the crab angle under 53 deg (the guidance clips at asin(0.95)) and the
upwind ground speed at 20 % of the airspeed or more, with room for gusts."""

MAX_VERTICAL_WIND_MPS = 2.0
"""Largest |up| component of the steady wind (m/s). Measured: in 2 m/s the autopilots hold their
altitude within 2 m and their speed within 2 m/s; at 5 m/s rascal110 loses 34 m in the
downdraft or overspeeds by 8 m/s in the updraft."""

MIN_WAYPOINT_SPACING_M = 1.0
"""Consecutive waypoints at least this far apart horizontally (m): a leg needs a course."""

# --- names and files ------------------------------------------------------------------------

NAME_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")
"""`name`, UAV ids and airframe names: they become file names (runs/<name>-s<seed>.json), Rerun
entity paths (world/uav/<id>) and folder names (aircraft/<name>/). Letters, digits, `_`, `.`,
`-`; 1-64 characters; not starting with `.` or `-`; no `..`."""

NAME_RULE = ("1-64 characters among letters, digits, _ . - (not starting with . or -, no ..)")

MAX_DESCRIPTION_CHARS = 2000
"""Longest `description` (characters); control characters other than tab and newline are
refused (they would reach the terminal and the recording)."""

MAX_FILE_BYTES = 1 << 20
"""Largest scenario file (bytes); only regular files are read (never a device or a FIFO)."""

MAX_UAVS = 1000
"""Most UAVs in one scenario (the memory and time estimates bound the rest)."""

MAX_WAYPOINTS = 1000
"""Most waypoints of one UAV."""

# --- what a run may need (budget.py) --------------------------------------------------------

MAX_MEMORY_BYTES = 2 << 30
"""Largest estimated memory of one run (bytes): runs go in parallel, one per core."""

MAX_RUN_S = 12 * 3600.0
"""Largest estimated wall time of one run (s) on one core."""

# --- the ranges of single keys --------------------------------------------------------------

_S = "s"
RANGES: dict[str, Range] = {
    "duration_s": Range(0.0, 3600.0, _S, "a run keeps its whole truth and log in memory; split longer "
                        "flights into several scenarios", lo_open=True),
    "seed": Range(0, 2**63 - 1, "", "TOML integers are 64-bit; the seed names the run's random streams"),
    "origin.lat_deg": Range(-89.0, 89.0, "deg", "the local east-north-up frame is undefined at the poles"),
    "origin.lon_deg": Range(-180.0, 360.0, "deg", "a longitude"),
    "origin.ground_m": Range(-500.0, MAX_ALTITUDE_ASL_M - MIN_HEIGHT_M, "m",
                             "from below the Dead Sea shore to the airframes' ceiling"),
    "sensors.gps_position_sigma_m": Range(0.0, 100.0, "m", "one sigma above 100 m is no GPS fix: the "
                                          "particle cloud (+-4 sigma) would cover the scenario"),
    "sensors.gps_velocity_sigma_mps": Range(0.0, 10.0, "m/s", "one sigma above 10 m/s is of the order "
                                            "of the airspeeds themselves"),
    "sensors.rate_hz": Range(0.1, 1.0 / GUIDANCE_STEP_S, "Hz", "fixes are taken at guidance steps "
                             f"({GUIDANCE_STEP_S:g} s), so no faster; below 0.1 Hz the filter flies "
                             "blind for more than 10 s"),
    "predictor.particles": Range(1, 1_000_000, "", "per UAV; the memory estimate bounds the product "
                                 "with UAVs and horizon samples"),
    "predictor.horizon_s": Range(1.0, 600.0, _S, "a prediction beyond 10 minutes is noise; memory "
                                 "and time grow with it"),
    "predictor.period_s": Range(GUIDANCE_STEP_S, 60.0, _S, "plans are made at guidance steps; a "
                                "shorter period would silently become one step"),
    "predictor.sample_s": Range(0.1, 10.0, _S, "finer samples only cost memory; coarser ones cut "
                                "the predicted path into long chords"),
    "separation.cell_m": Range(1.0, 500.0, "m", "finer cells multiply the cells a path crosses "
                               "(memory, time); coarser ones make one cell of the scenario"),
    "separation.safety_cells": Range(0.0, 100.0, "cells", "sigma_safe; more than 100 cells is a "
                                     "neighbourhood of the whole scenario"),
    "separation.minimum_m": Range(1.0, 10_000.0, "m", "the loss-of-separation threshold; defaults to "
                                  "safety_cells x cell_m, so changing cell_m changes it"),
    "separation.carry_s": Range(0.0, 600.0, _S, "how far past the horizon a prediction is carried "
                                "along its plan; more than 10 minutes is a guess, not a prediction"),
    "planner.margin_s": Range(0.0, 60.0, _S, "a time margin longer than a minute between zone exits "
                              "and entries empties the airspace"),
    "planner.max_nodes": Range(1, 1_000_000, "", "the search budget in tree nodes"),
    "planner.max_time_s": Range(0.0, 60.0, _S, "the search budget per planning call (wall time)",
                                lo_open=True),
    "planner.tracking_gain_per_s": Range(0.0, 2.0, "1/s", "the schedule law's gain; above 2 /s it fights the "
                                         "airframe's own speed lag (a_v 1.2-2.5 /s) and oscillates"),
    "planner.tracking_max_correction_mps": Range(0.0, 10.0, "m/s", "the law's correction limit; more than "
                                                 "10 m/s is most of a small UAV's speed range"),
    "planner.tracking_reserve_mps": Range(0.0, 10.0, "m/s", "the speed kept free for the law at each limit "
                                          "(at most a quarter of the UAV's range is used)"),
    "uav.min_speed_mps": Range(0.0, 100.0, "m/s", "the class of small UAVs; the airframe's envelope "
                               "(limits.toml) is checked too", lo_open=True),
    "uav.max_speed_mps": Range(0.0, 100.0, "m/s", "as min_speed_mps", lo_open=True),
    "uav.initial_speed_mps": Range(0.0, 100.0, "m/s", "and between min_speed_mps and max_speed_mps",
                                   lo_open=True),
    "uav.nominal_speed_mps": Range(0.0, 100.0, "m/s", "and between min_speed_mps and max_speed_mps",
                                   lo_open=True),
    "uav.max_accel_mps2": Range(0.0, 20.0, "m/s2", "up to 2 g along the path", lo_open=True),
    "uav.altitude_m": Range(MIN_HEIGHT_M, MAX_ALTITUDE_ASL_M, "m",
                            "height above origin.ground_m: JSBSim cannot trim at or below the "
                            f"ground; and ground_m + altitude_m at most {MAX_ALTITUDE_ASL_M:g} m above sea level"),
    "uav.start_s": Range(0.0, math.inf, _S, "and before duration_s, or the UAV never appears",
                         hi_open=True),
}
"""The accepted interval of every number a scenario file may hold, by generic key."""
