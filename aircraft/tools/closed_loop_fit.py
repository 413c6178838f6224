"""Measure an airframe's closed-loop step responses and fit the predictor's simple model.

Usage (from the repository root):

    python aircraft/tools/closed_loop_fit.py rascal110 [--speeds 15 25 40]

For each trim speed it flies JSBSim (calm air, autopilot engaged) through small steps, so that
no limit is reached, and fits the command-tracking model of method.md section 2 by least
squares:

    dv/dt   = a_v (v_c - v)                              airspeed step +2 m/s
    dpsi/dt = a_psi (psi_c - psi)                        heading step 10 deg
    d2h/dt2 = -a_hdot dh/dt + a_h (h_c - h)              altitude step 5 m

and reports the limits met by large steps: the largest acceleration and deceleration (speed
steps across the range), the steady turn rate at the bank limit, and the climb and descent
rates. The fit starts when the command changes; the time axis is sampled at 10 Hz. Prints a
Markdown table (docs/autopilot.md quotes it).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from testbed.sim.fdm import UavFdm, airframe_limits  # noqa: E402

ORIGIN = (37.41, -6.0, 0.0)
HZ = 10


def record(name: str, v0: float, seconds: float, heading=0.0, altitude=100.0, airspeed=None):
    """Trim at v0, 100 m, north; command the set-points; return t, v, psi, h, hdot at 10 Hz."""
    uav = UavFdm(name, ORIGIN)
    uav.initialise([0.0, 0.0, 100.0], 0.0, v0)
    uav.set_commands(heading, altitude, v0 if airspeed is None else airspeed)
    steps = int(round(1.0 / (HZ * uav.dt_s)))
    rows = []
    for _ in range(int(seconds * HZ)):
        uav.run(steps)
        s = uav.state()
        rows.append((s.t_s, s.airspeed_mps, s.heading_rad, s.altitude_m, s.vel_enu_mps[2]))
    a = np.array(rows)
    psi = np.unwrap(np.angle(np.exp(1j * a[:, 2])))  # from the initial north, continuous
    return a[:, 0], a[:, 1], psi, a[:, 3], a[:, 4]


def first_order(a: float, x0: float, xc: float, t: np.ndarray) -> np.ndarray:
    return xc + (x0 - xc) * np.exp(-a * t)


def second_order(a_h: float, a_hd: float, dh: float, t: np.ndarray) -> np.ndarray:
    """h(t) - h0 of d2h = -a_hd dh/dt + a_h (dh - h), from rest, sampled at t."""
    dt = 1e-3
    n = int(math.ceil(t[-1] / dt)) + 1
    h = hd = 0.0
    out = np.empty(n)
    for k in range(n):
        out[k] = h
        hdd = -a_hd * hd + a_h * (dh - h)
        hd += hdd * dt
        h += hd * dt
    return np.interp(t, np.arange(n) * dt, out)


def fit_speed(name, v0):
    t, v, *_ = record(name, v0, 20.0, airspeed=v0 + 2.0)
    res = least_squares(lambda p: first_order(p[0], v0, v0 + 2.0, t) - v, [1.0], bounds=([0.01], [20.0]))
    return float(res.x[0]), float(np.sqrt(np.mean(res.fun ** 2)))


def fit_heading(name, v0):
    target = math.radians(10.0)
    t, _, psi, *_ = record(name, v0, 20.0, heading=target)
    res = least_squares(lambda p: first_order(p[0], 0.0, target, t) - psi, [1.0], bounds=([0.01], [20.0]))
    return float(res.x[0]), float(np.degrees(np.sqrt(np.mean(res.fun ** 2))))


def fit_altitude(name, v0):
    t, _, _, h, _ = record(name, v0, 30.0, altitude=105.0)
    res = least_squares(lambda p: second_order(p[0], p[1], 5.0, t) - (h - 100.0), [0.3, 1.5],
                        bounds=([0.001, 0.01], [10.0, 20.0]))
    return float(res.x[0]), float(res.x[1]), float(np.sqrt(np.mean(res.fun ** 2)))


def turn_and_climb(name, v0):
    """Steady turn rate at the bank limit (rad/s) and the largest climb and descent rates (m/s)."""
    t, _, psi, *_ = record(name, v0, 20.0, heading=math.pi - 1e-3)
    rate = np.abs(np.diff(psi)) * HZ
    steady = float(np.median(rate[(t[1:] > 3.0) & (np.abs(np.abs(psi[1:]) - math.pi) > math.radians(30.0))]))
    _, _, _, _, hd = record(name, v0, 25.0, altitude=160.0)
    climb = float(np.max(hd))
    _, _, _, _, hd = record(name, v0, 25.0, altitude=40.0)
    return steady, climb, float(-np.min(hd))


def accelerations(name, vmin, vmax):
    """Largest acceleration (vmin -> vmax) and deceleration (vmax -> vmin), m/s^2."""
    _, v, *_ = record(name, vmin, 15.0, airspeed=vmax)
    acc = float(np.max(np.diff(v)) * HZ)
    _, v, *_ = record(name, vmax, 15.0, airspeed=vmin)
    return acc, float(-np.min(np.diff(v)) * HZ)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("aircraft")
    ap.add_argument("--speeds", type=float, nargs="*")
    args = ap.parse_args(argv)
    lim = airframe_limits(args.aircraft)
    speeds = args.speeds or [lim.min_speed_mps, 0.5 * (lim.min_speed_mps + lim.max_speed_mps), lim.max_speed_mps]
    print(f"{args.aircraft}: closed-loop fits (calm air, 100 m)\n")
    print("| V (m/s) | a_v (1/s) | rms (m/s) | a_psi (1/s) | rms (deg) | a_h (1/s^2) | a_hdot (1/s) | rms (m) "
          "| turn rate at bank limit (rad/s) | max climb / descent (m/s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for v0 in speeds:
        a_v, rv = fit_speed(args.aircraft, v0)
        a_psi, rp = fit_heading(args.aircraft, v0)
        a_h, a_hd, rh = fit_altitude(args.aircraft, v0)
        rate, climb, descent = turn_and_climb(args.aircraft, v0)
        print(f"| {v0:g} | {a_v:.2f} | {rv:.3f} | {a_psi:.2f} | {rp:.2f} | {a_h:.3f} | {a_hd:.2f} | {rh:.3f} "
              f"| {rate:.3f} | {climb:.2f} / {descent:.2f} |")
    acc, dec = accelerations(args.aircraft, lim.min_speed_mps, lim.max_speed_mps)
    print(f"\nlargest acceleration {lim.min_speed_mps:g} -> {lim.max_speed_mps:g} m/s: {acc:.2f} m/s^2; "
          f"largest deceleration back: {dec:.2f} m/s^2")


if __name__ == "__main__":
    main()
