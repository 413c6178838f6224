"""Schedule tracking in the truth: how far each UAV drifts from its plan in time, planner off.

Flies a scenario in JSBSim (GPS fixes at the scenario's rate feed each UAV's own navigation, as in
the closed loop) under speed hold ("speed", the draft) and under the schedule-tracking law
("schedule"), on the same seeds and turbulence, and measures the change of the lag
e = s - s_plan over every 30 s window: the part of the along-track position that a prediction
made at the window's start cannot know. Optionally the UAVs' nominal speed is overridden (a
nominal speed at the UAV's minimum leaves the law no room to slow down).

Last line: JSON with drift95_30s_m_speed, drift95_30s_m_schedule (95th percentiles over UAVs,
windows and seeds, m) and their ratio.

    python benchmarks/tracking_drift.py [--scenario paper_three_uav] [--seeds 0:4]
        [--turbulence moderate] [--nominal 17.5] [--gain 0.15] [--correction 3.0]
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import testbed  # noqa: F401  (before numpy: it sets numpy's CPU features, testbed/numerics.py)
import numpy as np

from testbed.scenario import load_scenario
from testbed.sim.fleet import Fleet
from testbed.sim.sensors import Gps

WINDOW_S = 30.0


def variant(args: argparse.Namespace, tracking: str):
    """The scenario as flown by this benchmark (turbulence, tracking, optional nominal speed)."""
    sc = load_scenario(args.scenario)
    uavs = sc.uavs if args.nominal is None else tuple(
        dataclasses.replace(u, nominal_speed_mps=min(max(args.nominal, u.min_speed_mps), u.max_speed_mps))
        for u in sc.uavs)
    return dataclasses.replace(
        sc, uavs=uavs, environment=dataclasses.replace(sc.environment, turbulence=args.turbulence),
        planner=dataclasses.replace(sc.planner, tracking=tracking, tracking_gain_per_s=args.gain,
                                    tracking_max_correction_mps=args.correction))


def drifts(sc, seed: int) -> np.ndarray:
    """|e(t + 30 s) - e(t)| (m) of every UAV and window of one flight, e = s - s_plan."""
    fleet = Fleet(sc, seed)
    gps = Gps(sc.sensors.gps_position_sigma_m, sc.sensors.gps_velocity_sigma_mps, sc.sensors.rate_hz,
              np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1]))
    while fleet.t_s < sc.duration_s - 1e-9 and not fleet.finished:
        active = fleet.active
        if active and gps.due(fleet.t_s):
            fix = gps.measure(fleet.t_s, np.array([fleet.state[i].pos_enu_m for i in active]),
                              np.array([fleet.state[i].vel_enu_mps for i in active]))
            for k, uid in enumerate(active):
                fleet.navigation_fix(uid, fleet.t_s, fix.pos_m[k], fix.vel_mps[k])
        fleet.step()
    n = int(round(WINDOW_S / fleet.period_s))
    out = []
    for tr in fleet.tracks.values():
        a = tr.arrays()
        e = a["s"] - a["s_plan"]
        if e.size > n:
            out.append(np.abs(e[n:] - e[:-n]))
    return np.concatenate(out) if out else np.zeros(0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper_three_uav")
    p.add_argument("--seeds", default="0:4", help="A:B, seeds A..B-1")
    p.add_argument("--turbulence", default="moderate", choices=("none", "light", "moderate", "severe"))
    p.add_argument("--nominal", type=float, default=None, help="override every UAV's nominal speed (m/s)")
    p.add_argument("--gain", type=float, default=0.15, help="tracking_gain_per_s (1/s)")
    p.add_argument("--correction", type=float, default=3.0, help="tracking_max_correction_mps (m/s)")
    args = p.parse_args()
    a, b = (int(x) for x in args.seeds.split(":"))
    result = {"scenario": args.scenario, "seeds": args.seeds, "turbulence": args.turbulence,
              "nominal_mps": args.nominal, "gain_per_s": args.gain, "max_correction_mps": args.correction}
    for mode in ("speed", "schedule"):
        sc = variant(args, mode)
        d = np.concatenate([drifts(sc, s) for s in range(a, b)])
        result[f"drift95_30s_m_{mode}"] = round(float(np.percentile(d, 95)), 2)
        result[f"drift50_30s_m_{mode}"] = round(float(np.percentile(d, 50)), 2)
        print(f"{mode:8s} 30 s drift from the plan: median {result[f'drift50_30s_m_{mode}']} m, "
              f"95th percentile {result[f'drift95_30s_m_{mode}']} m", flush=True)
    result["ratio_speed_over_schedule"] = round(result["drift95_30s_m_speed"] / result["drift95_30s_m_schedule"], 2)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
