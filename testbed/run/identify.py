"""Step-response flights of a JSBSim airframe under its autopilot, for `testbed identify`.

Each manoeuvre starts from trimmed level flight (100 m, heading north, calm air) and steps one
set-point of the autopilot (speed, heading or altitude) while the others are held, or ramps the
airspeed set-point the way the schedule-tracking law does (rate-limited at the guidance rate);
the response is recorded every `record_s` as a testbed.predict.identify.StepResponse. The fit
itself (least squares) is in testbed/predict/identify.py. The held-out manoeuvres
(`held_out_flight`, `held_out_speed_flights`) are never part of the fit.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from testbed.config import GUIDANCE_STEP_S, default_of
from testbed.guidance import guide, path_geometry, stack_paths
from testbed.predict.identify import FitResult, StepResponse, fit, write_model_toml
from testbed.resources import aircraft_dir
from testbed.scenario.catalogue import airframe_limits
from testbed.scenario.schema import Uav
from testbed.sim.fdm import UavFdm
from testbed.turbulence import horizontal_intensity_mps, vertical_intensity_mps

ORIGIN = (37.41, -6.00, 0.0)
ALT_M = 100.0
RAMP_RATE_MPS2 = float(default_of(Uav, "max_accel_mps2"))
"""Rate of the training ramps (m/s^2): the scenarios' default acceleration limit, the rate at
which the schedule-tracking law moves the airspeed set-point."""


def _speeds(aircraft: str) -> tuple[float, float, list[float]]:
    lim = airframe_limits(aircraft)
    if lim is None:
        raise ValueError(f"aircraft {aircraft!r} has no limits.toml: cannot choose test speeds")
    lo, hi = lim.min_speed_mps, lim.max_speed_mps
    return lo, hi, [lo + f * (hi - lo) for f in (0.2, 0.5, 0.8)]


def fly_steps(aircraft: str, v0: float, steps: list[tuple[float, float, float, float]],
              record_s: float = 0.1, dt_s: float = 0.01,
              label: str = "") -> dict[str, StepResponse]:
    """Fly a sequence of set-point changes and record all three channels.

    Args:
        aircraft: airframe name.
        v0: initial (trimmed) true airspeed (m/s).
        steps: (duration_s, heading_rad, altitude_m, airspeed_mps) held one after the other.
        record_s: recording period (s); dt_s: JSBSim step (s).
        label: the responses' label (default: the airframe and v0).

    Returns:
        {"speed", "heading", "altitude"}: StepResponse of each channel over the whole flight.
    """
    uav = UavFdm(aircraft, ORIGIN, dt_s=dt_s)
    uav.initialise((0.0, 0.0, ALT_M), 0.0, v0)
    per = max(1, int(round(record_s / dt_s)))
    t, cmds, vals = [], [], []
    s = uav.state()
    rate0 = float(s.vel_enu_mps[2])
    t_now = 0.0
    for dur, hdg, alt, spd in steps:
        uav.set_commands(hdg, alt, spd)
        for _ in range(int(round(dur / record_s))):
            s = uav.state()
            t.append(t_now)
            cmds.append((spd, hdg, alt))
            vals.append((s.airspeed_mps, s.heading_rad, s.altitude_m))
            uav.run(per)
            t_now += per * dt_s
    t = np.array(t)
    cmds = np.array(cmds)
    vals = np.array(vals)
    # headings as a continuous signal (JSBSim gives [0, 2 pi)), commands on the same branch
    vals[:, 1] = np.unwrap(vals[:, 1])
    cmds[:, 1] = vals[:, 1] + (cmds[:, 1] - vals[:, 1] + np.pi) % (2 * np.pi) - np.pi
    return {ch: StepResponse(ch, t, cmds[:, i], vals[:, i], rate0 if ch == "altitude" else 0.0,
                             label=label or f"{aircraft} v0={v0:g}")
            for i, ch in enumerate(("speed", "heading", "altitude"))}


def ramp(v_from: float, v_to: float, rate_mps2: float, hold_s: float = 15.0,
         period_s: float = GUIDANCE_STEP_S) -> list[tuple[float, float]]:
    """(duration_s, airspeed_mps) set-points moving from v_from to v_to at rate_mps2, updated
    every period_s (the truth's guidance period), then held for hold_s."""
    n = max(1, math.ceil(abs(v_to - v_from) / (rate_mps2 * period_s) - 1e-9))
    return [(period_s, v_from + (v_to - v_from) * min(1.0, (k + 1) / n)) for k in range(n)] \
        + [(hold_s, v_to)]


def fly_speeds(aircraft: str, v0: float, setpoints: list[tuple[float, float]], label: str,
               record_s: float = 0.1) -> StepResponse:
    """The speed response to (duration_s, airspeed_mps) set-points in level flight heading north."""
    steps = [(dur, 0.0, ALT_M, v) for dur, v in setpoints]
    return fly_steps(aircraft, v0, steps, record_s, label=label)["speed"]


def training_flights(aircraft: str, record_s: float = 0.1) -> list[StepResponse]:
    """Speed (+-6 m/s), heading (+60 then -90 deg) and altitude (+-15 m) steps at three speeds
    across the airframe's range (20, 50 and 80 % of it), and speed ramps at RAMP_RATE_MPS2 up
    and back down over 0-100, 20-60 and 50-90 % of it."""
    lo, hi, speeds = _speeds(aircraft)
    out = []
    for v0 in speeds:
        dv = min(6.0, 0.5 * (hi - lo))
        up = min(v0 + dv, hi)
        down = max(v0 - dv, lo)
        sp = fly_steps(aircraft, v0, [(20.0, 0.0, ALT_M, up), (20.0, 0.0, ALT_M, down)],
                       record_s)["speed"]
        hd = fly_steps(aircraft, v0, [(25.0, math.radians(60.0), ALT_M, v0),
                                      (25.0, math.radians(-30.0), ALT_M, v0)], record_s)["heading"]
        # +-15 m: larger steps saturate the autopilot's climb-rate (about 3 m/s) and descent
        # (about 2 m/s) limits, which the draft's linear second-order model cannot represent;
        # fitted on them it becomes too slow for the moderate climbs that paths command
        al = fly_steps(aircraft, v0, [(30.0, 0.0, ALT_M + 15.0, v0),
                                      (30.0, 0.0, ALT_M, v0)], record_s)["altitude"]
        out += [sp, hd, al]
    return out + [_ramp_flight(aircraft, a, b, RAMP_RATE_MPS2, record_s)
                  for a, b in ((0.0, 1.0), (0.2, 0.6), (0.5, 0.9))]


def _ramp_flight(aircraft: str, a: float, b: float, rate: float, record_s: float) -> StepResponse:
    """A ramp from the fraction a of the speed range to b and back, at rate (m/s^2)."""
    lo, hi, _ = _speeds(aircraft)
    va, vb = lo + a * (hi - lo), lo + b * (hi - lo)
    return fly_speeds(aircraft, va, ramp(va, vb, rate) + ramp(vb, va, rate),
                      f"{aircraft} ramp {rate:g} m/s^2 {va:g}-{vb:g} m/s", record_s)


def held_out_flight(aircraft: str, record_s: float = 0.1) -> list[StepResponse]:
    """A manoeuvre the fit never sees: combined steps at another speed, a 120 deg turn."""
    lo, hi, _ = _speeds(aircraft)
    v0 = lo + 0.65 * (hi - lo)
    steps = [(25.0, math.radians(-120.0), ALT_M + 15.0, min(v0 + 4.0, hi)),
             (25.0, math.radians(-40.0), ALT_M - 5.0, max(v0 - 3.0, lo))]
    return list(fly_steps(aircraft, v0, steps, record_s).values())


HELD_OUT_RAMPS = ((1.0, 0.1, 0.7), (1.0, 0.4, 0.95), (2.0, 0.1, 0.45), (2.0, 0.35, 0.85),
                  (3.0, 0.05, 0.55), (3.0, 0.3, 0.95))
"""(rate m/s^2, from, to as fractions of the speed range) of `held_out_speed_flights`' ramps."""
HELD_OUT_STEPS = ((0.35, 0.95, 0.05), (0.75, 0.55, 0.85))
"""(start, first, second set-point as fractions of the speed range) of its level speed steps."""


def held_out_speed_flights(aircraft: str, record_s: float = 0.1) -> list[StepResponse]:
    """Level speed manoeuvres the fit never sees (other rates, spans and speeds than the
    training's): the ramps HELD_OUT_RAMPS up and back down, labelled "... ramp R m/s^2 ...",
    and the steps HELD_OUT_STEPS (20 s then 25 s), labelled "... step ..."."""
    lo, hi, _ = _speeds(aircraft)
    at = lambda f: lo + f * (hi - lo)  # noqa: E731
    out = [_ramp_flight(aircraft, a, b, rate, record_s) for rate, a, b in HELD_OUT_RAMPS]
    for f0, f1, f2 in HELD_OUT_STEPS:
        out.append(fly_speeds(aircraft, at(f0), [(20.0, at(f1)), (25.0, at(f2))],
                              f"{aircraft} step {at(f0):g}-{at(f1):g}-{at(f2):g} m/s", record_s))
    return out


ALT_HOLD_LEVELS = ("moderate", "severe")
ALT_HOLD_SEEDS = (1, 2)
"""Turbulence levels and JSBSim seeds of the altitude-hold flights (`altitude_hold_ratio`)."""


def _largest_rms_ratio(aircraft: str, errors: Callable[[float, str, int], np.ndarray],
                       ratio: Callable[[float, str, float], float], seeds: tuple[int, ...]) -> float:
    """The largest over ALT_HOLD_LEVELS and the airframe's three test speeds v0 (m/s) of
    ratio(rms, level, v0), rms the RMS of errors(v0, level, seed) over `seeds`."""
    _, _, speeds = _speeds(aircraft)
    ratios = []
    for level in ALT_HOLD_LEVELS:
        for v0 in speeds:
            err = np.concatenate([errors(v0, level, seed) for seed in seeds])
            ratios.append(ratio(float(np.sqrt(np.mean(np.square(err)))), level, v0))
    return max(ratios)


def altitude_errors(aircraft: str, v0: float, level: str, seed: int, duration_s: float = 60.0,
                    settle_s: float = 10.0, record_s: float = 0.1, dt_s: float = 0.01) -> np.ndarray:
    """The altitude errors about the set-point (m, (K,) every record_s) of one level flight north
    at ALT_M, airspeed set-point v0 (m/s), in Milspec Dryden turbulence `level` with JSBSim seed
    `seed`; the first settle_s (s) are not recorded."""
    per = max(1, int(round(record_s / dt_s)))
    uav = UavFdm(aircraft, ORIGIN, dt_s=dt_s)
    uav.initialise((0.0, 0.0, ALT_M), 0.0, v0, turbulence=level, seed=seed)
    uav.set_commands(0.0, ALT_M, v0)
    uav.run(int(round(settle_s / dt_s)))
    err = []
    for _ in range(int(round(duration_s / record_s))):
        uav.run(per)
        err.append(uav.state().altitude_m - ALT_M)
    return np.asarray(err)


def altitude_hold_ratio(aircraft: str) -> float:
    """The airframe's `ModelParams.alt_hold_s` (s): the RMS of its altitude about the set-point
    in level flight in Milspec Dryden turbulence (`altitude_errors`) over the level's vertical
    intensity sigma_w (m/s), the largest over ALT_HOLD_LEVELS and the three test speeds (the
    ratio falls with the airspeed: rascal110 0.62 at 15 m/s to 0.48 at 40 m/s in moderate
    turbulence; at the very minimum speed in severe turbulence it jumps, 0.71, which this value
    does not cover), each the RMS over ALT_HOLD_SEEDS."""
    return _largest_rms_ratio(aircraft, lambda v0, level, seed: altitude_errors(aircraft, v0, level, seed),
                              lambda rms, level, v0: rms / vertical_intensity_mps(level), ALT_HOLD_SEEDS)


CROSS_HOLD_SEEDS = tuple(range(1, 21))
"""JSBSim seeds of the cross-track flights (`cross_track_hold`): each flight holds an offset of
its own for tens of seconds (the slow part of the lateral gust), so the RMS needs many flights."""
CROSS_LEG_M = 10_000.0
"""Length of the straight leg the cross-track flights follow (m): longer than any flight."""


def cross_track_errors(aircraft: str, v0: float, level: str, seed: int, duration_s: float = 75.0,
                       settle_s: float = 15.0, dt_s: float = 0.01) -> np.ndarray:
    """The signed cross-track errors (m, (K,) at the truth's GUIDANCE_STEP_S) of one flight of
    the airframe under the waypoint guidance (`testbed.guidance.guide`) on a straight leg north
    at ALT_M, airspeed set-point v0 (m/s), in Milspec Dryden turbulence `level` with JSBSim seed
    `seed`; the first settle_s (s) are not recorded."""
    geom, _ = stack_paths([path_geometry(np.array([[0.0, 0.0, ALT_M], [0.0, CROSS_LEG_M, ALT_M]]))])
    per = max(1, int(round(GUIDANCE_STEP_S / dt_s)))
    uav = UavFdm(aircraft, ORIGIN, dt_s=dt_s)
    uav.initialise((0.0, 0.0, ALT_M), 0.0, v0, turbulence=level, seed=seed)
    leg = np.zeros(1, dtype=np.int64)
    err = []
    for k in range(int(round((settle_s + duration_s) / GUIDANCE_STEP_S))):
        st = uav.state()
        cmd = guide(geom, st.pos_enu_m[None, :], leg, st.airspeed_mps)
        if k * GUIDANCE_STEP_S >= settle_s:
            err.append(float(cmd.cross_track[0]))
        uav.set_commands(float(cmd.heading[0]), float(cmd.altitude[0]), v0)
        uav.run(per)
    return np.asarray(err)


def cross_track_hold(aircraft: str) -> float:
    """The airframe's `ModelParams.cross_hold_m` (m): the RMS cross-track error of its
    `cross_track_errors` flights times the airspeed (m/s) over the lateral intensity sigma_v
    (m/s, `horizontal_intensity_mps` at ALT_M); the largest over ALT_HOLD_LEVELS and the three
    test speeds (rascal110: 34.2-37.1 m), each the RMS over the flights of CROSS_HOLD_SEEDS."""
    return _largest_rms_ratio(aircraft, lambda v0, level, seed: cross_track_errors(aircraft, v0, level, seed),
                              lambda rms, level, v0: rms * v0 / horizontal_intensity_mps(level, ALT_M),
                              CROSS_HOLD_SEEDS)


def identify_aircraft(aircraft: str, out: str | Path | None = None,
                      record_s: float = 0.1) -> tuple[FitResult, Path]:
    """Fly the training manoeuvres, fit the model, measure the altitude and cross-track holds in
    turbulence (`altitude_hold_ratio`, `cross_track_hold`) and write the TOML file.

    Args:
        aircraft: a folder of aircraft/.
        out: the file to write; default aircraft/<name>/model.toml, where the predictor's
            `load_params` finds it.

    Returns:
        The fit and the path written.
    """
    result = fit(training_flights(aircraft, record_s))
    params = dataclasses.replace(result.params, alt_hold_s=altitude_hold_ratio(aircraft),
                                 cross_hold_m=cross_track_hold(aircraft))
    result = dataclasses.replace(result, params=params)
    target = Path(out) if out is not None else aircraft_dir() / aircraft / "model.toml"
    path = write_model_toml(target, result, source=f"JSBSim {aircraft} step and ramp responses "
                            "under its autopilot, altitude and cross-track holds in turbulence (testbed/run/identify.py)")
    return result, path
