"""Step-response flights of a JSBSim airframe under its autopilot, for `testbed identify`.

Each manoeuvre starts from trimmed level flight (100 m, heading north, calm air) and steps one
set-point of the autopilot (speed, heading or altitude) while the others are held; the
response is recorded every `record_s` as a testbed.predict.identify.StepResponse. The fit
itself (least squares) is in testbed/predict/identify.py.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from testbed.predict.identify import FitResult, StepResponse, fit, write_model_toml
from testbed.resources import aircraft_dir
from testbed.scenario.catalogue import airframe_limits
from testbed.sim.fdm import UavFdm

ORIGIN = (37.41, -6.00, 0.0)
ALT_M = 100.0


def _speeds(aircraft: str) -> tuple[float, float, list[float]]:
    lim = airframe_limits(aircraft)
    if lim is None:
        raise ValueError(f"aircraft {aircraft!r} has no limits.toml: cannot choose test speeds")
    lo, hi = lim.min_speed_mps, lim.max_speed_mps
    return lo, hi, [lo + f * (hi - lo) for f in (0.2, 0.5, 0.8)]


def fly_steps(aircraft: str, v0: float, steps: list[tuple[float, float, float, float]],
              record_s: float = 0.1, dt_s: float = 0.01) -> dict[str, StepResponse]:
    """Fly a sequence of set-point changes and record all three channels.

    Args:
        aircraft: airframe name.
        v0: initial (trimmed) true airspeed (m/s).
        steps: (duration_s, heading_rad, altitude_m, airspeed_mps) held one after the other.
        record_s: recording period (s); dt_s: JSBSim step (s).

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
                             label=f"{aircraft} v0={v0:g}")
            for i, ch in enumerate(("speed", "heading", "altitude"))}


def training_flights(aircraft: str, record_s: float = 0.1) -> list[StepResponse]:
    """Speed (+-6 m/s), heading (+60 then -90 deg) and altitude (+-15 m) steps at three speeds
    across the airframe's range (20, 50 and 80 % of it)."""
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
    return out


def held_out_flight(aircraft: str, record_s: float = 0.1) -> list[StepResponse]:
    """A manoeuvre the fit never sees: combined steps at another speed, a 120 deg turn."""
    lo, hi, _ = _speeds(aircraft)
    v0 = lo + 0.65 * (hi - lo)
    steps = [(25.0, math.radians(-120.0), ALT_M + 15.0, min(v0 + 4.0, hi)),
             (25.0, math.radians(-40.0), ALT_M - 5.0, max(v0 - 3.0, lo))]
    return list(fly_steps(aircraft, v0, steps, record_s).values())


def identify_aircraft(aircraft: str, out: str | Path | None = None,
                      record_s: float = 0.1) -> tuple[FitResult, Path]:
    """Fly the training manoeuvres, fit the model and write its TOML file.

    Args:
        aircraft: a folder of aircraft/.
        out: the file to write; default aircraft/<name>/model.toml, where the predictor's
            `load_params` finds it.

    Returns:
        The fit and the path written.
    """
    result = fit(training_flights(aircraft, record_s))
    target = Path(out) if out is not None else aircraft_dir() / aircraft / "model.toml"
    path = write_model_toml(target, result, source=f"JSBSim {aircraft} step responses under "
                            "its autopilot (testbed/sim/identify_flights.py)")
    return result, path
