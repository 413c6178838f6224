"""The truth's cross-track error in turbulence: the law behind `ModelParams.cross_hold_m`.

Two measurements, both of the JSBSim truth alone (no predictor):

- straight legs (`testbed.run.identify.cross_track_errors`, the flights `testbed identify`
  measures `cross_hold_m` on) at the given airspeeds and JSBSim seeds;
- the scenarios' own flights (`Fleet`, the scenario's waypoints and speeds, its turbulence
  replaced by the level asked for), per UAV, the first 15 s of each flight not counted.

For each: the RMS cross-track error (m), the RMS times the airspeed over the Milspec lateral
intensity sigma_v (m: what `cross_hold_m` holds, the prediction's std being cross_hold_m
sigma_v / V), the 95th percentile of |error| over the RMS (1.96 for a Gaussian) and the std of
the flights' mean offsets (m).

    python benchmarks/cross_track.py [--aircraft rascal110] [--speeds 15 20 25 35]
        [--seeds 30] [--level moderate] [--scenarios crossing_two overtake ...]

The LAST line is JSON: {"straight": {speed: {...}}, "scenarios": {"<scenario>/<uid>": {...}},
"cross_hold_m": the airframe's value in model.toml}.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import testbed  # noqa: E402,F401  (before numpy: it sets numpy's CPU features, testbed/numerics.py)
import numpy as np  # noqa: E402

from testbed.predict.model import load_params  # noqa: E402
from testbed.resources import aircraft_dir  # noqa: E402
from testbed.run.identify import ALT_M, cross_track_errors  # noqa: E402
from testbed.scenario import load_scenario  # noqa: E402
from testbed.sim.fleet import Fleet  # noqa: E402
from testbed.turbulence import horizontal_intensity_mps  # noqa: E402

SETTLE_S = 15.0
"""Seconds of each scenario flight not counted (the spawn transient)."""
SCENARIO_SEEDS_FROM = 100
"""Scenario flights use seeds SCENARIO_SEEDS_FROM, SCENARIO_SEEDS_FROM + 1, ..."""


def stats(flights: list[np.ndarray], v_mps: float, level: str) -> dict[str, float]:
    """The figures of the module docstring over flights of (K,) signed errors (m) at v_mps (m/s)."""
    allx = np.concatenate(flights)
    rms = float(np.sqrt(np.mean(allx ** 2)))
    means = np.array([f.mean() for f in flights])
    return {"v_mps": round(v_mps, 2), "rms_m": round(rms, 3),
            "ratio_m": round(rms * v_mps / horizontal_intensity_mps(level, ALT_M), 2),
            "p95_over_rms": round(float(np.quantile(np.abs(allx), 0.95)) / rms, 3),
            "offset_sd_m": round(float(np.sqrt(np.mean(means ** 2))), 3), "flights": len(flights)}


def straight(aircraft: str, speeds: list[float], seeds: int, level: str) -> dict[str, dict]:
    out = {}
    for v in speeds:
        out[f"{v:g}"] = stats([cross_track_errors(aircraft, v, level, s) for s in range(1, seeds + 1)], v, level)
        print(f"straight {aircraft} {level} {v:5.1f} m/s: {out[f'{v:g}']}", flush=True)
    return out


def scenario_flights(names: list[str], seeds: int, level: str) -> dict[str, dict]:
    out = {}
    for name in names:
        sc = load_scenario(name)
        sc = dataclasses.replace(sc, environment=dataclasses.replace(sc.environment, turbulence=level))
        per: dict[str, tuple[list, list]] = {}
        for seed in range(SCENARIO_SEEDS_FROM, SCENARIO_SEEDS_FROM + seeds):
            fleet = Fleet(sc, seed)
            fleet.run_until(sc.duration_s)
            for uid, tr in fleet.tracks.items():
                a = tr.arrays()
                keep = a["t"] - a["t"][0] > SETTLE_S
                if keep.sum() > 10:
                    per.setdefault(uid, ([], []))[0].append(a["cross_track"][keep])
                    per[uid][1].append(float(a["airspeed"][keep].mean()))
        for uid, (flights, speeds) in per.items():
            out[f"{name}/{uid}"] = stats(flights, float(np.mean(speeds)), level)
            print(f"scenario {name}/{uid}: {out[f'{name}/{uid}']}", flush=True)
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--aircraft", default="rascal110")
    ap.add_argument("--speeds", type=float, nargs="+", default=[15.0, 20.0, 25.0, 35.0])
    ap.add_argument("--seeds", type=int, default=30, help="flights per speed and per scenario")
    ap.add_argument("--level", default="moderate", choices=("light", "moderate", "severe"))
    ap.add_argument("--scenarios", nargs="*", default=["crossing_two", "overtake", "noncoop_intruder",
                                                       "paper_three_uav", "ring_4_wide"])
    args = ap.parse_args(argv)
    res = {"straight": straight(args.aircraft, args.speeds, args.seeds, args.level),
           "scenarios": scenario_flights(args.scenarios, args.seeds, args.level),
           "cross_hold_m": load_params(aircraft_dir() / args.aircraft).cross_hold_m}
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
