"""Calibration of the predicted spread against the JSBSim truth (planner off).

Each scenario is flown with its turbulence replaced by the level asked for, every UAV on its
constant nominal profile (no planner), the GPS of the scenario at its rate and one particle
filter per UAV, both from `testbed.run.tracking.FleetTracker`, the closed loop's own (its filters
come from `make_filter`, formerly `testbed.run.loop._make_filter`). At every planning
period the filters predict the horizon (`predict_horizon_batch`, the loop's call); for each
horizon H in HORIZONS_S the truth position at t + H is compared with the prediction made at t:

- error: distance (3-D, m) from the predicted mean to the truth;
- coverage: fraction of predictions whose truth lies within the predicted 95 % radius
  `spread_q` (the particles' 95 % distance from their mean, the radius the detector uses).

An honest 95 % radius covers about 95 % of the truths. Predictions whose UAV arrives (leaves the
simulation) before t + H are not scored. The first WARMUP_S of each UAV's flight are skipped
(the filter has not yet absorbed enough fixes to learn the wind and gust).

    python benchmarks/calibration.py [--scenarios paper_three_uav ring_4] [--turbulence moderate]
        [--seeds 0 1 ... 11] [--particles N] [--duration S] [--factors SIGMA TAU] [--quick]

Defaults: both scenarios, moderate then light, seeds 0-11, the scenarios' 1000 particles (about
1.5 min on one core). --quick: seeds 0-3 and 300 particles (about 20 s).

Prints a table per turbulence level; the LAST line is one JSON object: per level and horizon the
coverage, mean and 95th-percentile error and mean spread_q, plus coverage95_min (smallest
coverage over the horizons of the first level) and error30_mean_m.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from testbed.predict.filter import predict_horizon_batch  # noqa: E402
from testbed.predict.model import GustCalibration  # noqa: E402
from testbed.scenario import Scenario, load_scenario  # noqa: E402
from testbed.sim.fleet import Fleet  # noqa: E402
from testbed.run.tracking import FleetTracker  # noqa: E402  (the loop's GPS + filters, make_filter)

HORIZONS_S = (10.0, 20.0, 30.0)
WARMUP_S = 5.0
"""Seconds of a UAV's flight before its predictions are scored."""
TIME_TOL_S = 1e-9
"""Slack on comparisons of the simulation clock (s)."""
SAMPLE_TOL_S = 1e-6
"""A prediction sample or a truth record within this of t + H (s) is the one at t + H."""
MIN_STEP_M = 1e-9
"""Floor on the predicted mean's displacement over a sample (m) that gives its direction."""


@dataclasses.dataclass
class Samples:
    """Scored predictions: one row per (prediction, horizon)."""

    horizon: list[float] = dataclasses.field(default_factory=list)
    error: list[float] = dataclasses.field(default_factory=list)
    spread: list[float] = dataclasses.field(default_factory=list)
    group: list[str] = dataclasses.field(default_factory=list)
    age: list[float] = dataclasses.field(default_factory=list)
    """time since the UAV's first GPS fix when the prediction was made (s)"""
    along: list[float] = dataclasses.field(default_factory=list)
    """signed error along the predicted mean's horizontal direction of motion at t + H (m)"""
    cross: list[float] = dataclasses.field(default_factory=list)
    """signed horizontal error across it, positive to the right (m)"""
    up: list[float] = dataclasses.field(default_factory=list)

    def extend(self, other: "Samples") -> None:
        for f in dataclasses.fields(self):
            getattr(self, f.name).extend(getattr(other, f.name))

    def arrays(self):
        """(horizon, error, spread, group) as arrays (S,)."""
        return (np.asarray(self.horizon), np.asarray(self.error), np.asarray(self.spread),
                np.asarray(self.group))


def fly(scenario: Scenario, seed: int, particles: int | None = None,
        duration_s: float | None = None, gust: GustCalibration = GustCalibration()) -> Samples:
    """Fly one scenario open loop (nominal profiles) and score its predictions.

    Args:
        scenario: the scenario (its turbulence already set).
        seed: the run's seed; truth, GPS and particles derive from it as in the loop.
        particles: particles per UAV (default: the scenario's).
        duration_s: simulated time (default: the scenario's duration).
        gust: the gust factors of the filters' process noise (default: the fitted ones).

    Returns:
        Samples with one row per scored (prediction, horizon); group = "<scenario>/<uid>/s<seed>".
    """
    n_particles = scenario.predictor.particles if particles is None else int(particles)
    duration = scenario.duration_s if duration_s is None else float(duration_s)
    pr = scenario.predictor
    fleet = Fleet(scenario, seed)
    tracker = FleetTracker(scenario, fleet, seed, n_particles, gust)  # the loop's GPS and filters
    made = []  # (uid, t, age, t_rel (T,), mean (T, 3), spread_q (T,)) per scored prediction
    next_pred = 0.0
    while fleet.t_s < duration - TIME_TOL_S and not fleet.finished:
        t = fleet.t_s
        tracker.measure()
        if t >= next_pred - TIME_TOL_S:
            tracked = tracker.tracked()
            if tracked:
                tracker.catch_up(tracked)
                # only the scored horizons are predicted (ring_4's own horizon is 60 s): the same
                # law over 0-30 s, at half the cost
                preds = predict_horizon_batch([tracker.filters[i] for i in tracked], max(HORIZONS_S),
                                              pr.sample_s, [fleet.profiles[i] for i in tracked],
                                              n_keep=1, cache=tracker.propagators)
                for uid, p in zip(tracked, preds):
                    age = t - tracker.first_fix_s[uid]
                    if age >= WARMUP_S - TIME_TOL_S:
                        made.append((uid, t, age, p.t - t, p.mean, p.spread_q))
            next_pred += pr.period_s
        fleet.step()

    out = Samples()
    tracks = {uid: tr.arrays() for uid, tr in fleet.tracks.items()}
    for uid, t0, age, t_rel, mean, spread in made:
        tr = tracks[uid]
        for hz in HORIZONS_S:
            j = int(np.argmin(np.abs(t_rel - hz)))
            if abs(t_rel[j] - hz) > SAMPLE_TOL_S:
                continue
            k = int(np.searchsorted(tr["t"], t0 + hz - SAMPLE_TOL_S))
            if k >= tr["t"].shape[0] or abs(tr["t"][k] - (t0 + hz)) > SAMPLE_TOL_S:
                continue  # arrived (or the run ended) before t0 + H
            out.horizon.append(hz)
            d = tr["pos"][k] - mean[j]
            vel = mean[j] - mean[j - 1]
            u = vel[:2] / max(float(np.hypot(vel[0], vel[1])), MIN_STEP_M)
            out.error.append(float(np.linalg.norm(d)))
            out.along.append(float(d[0] * u[0] + d[1] * u[1]))
            out.cross.append(float(d[0] * u[1] - d[1] * u[0]))
            out.up.append(float(d[2]))
            out.spread.append(float(spread[j]))
            out.group.append(f"{scenario.name}/{uid}/s{seed}")
            out.age.append(age)
    return out


def summarise(samples: Samples, prefix: str = "") -> dict[str, dict[str, float]]:
    """Per horizon: n, coverage of spread_q, mean / p95 error and mean spread_q (m).

    prefix: score only the groups starting with it (e.g. a scenario name).
    """
    hz, err, spr, grp = samples.arrays()
    keep = np.char.startswith(grp.astype(str), prefix) if prefix else np.ones(hz.shape, bool)
    res = {}
    for h in HORIZONS_S:
        sel = (hz == h) & keep
        if not sel.any():
            continue
        e, s = err[sel], spr[sel]
        res[f"{h:g}"] = {"n": int(sel.sum()), "coverage": float(np.mean(e <= s)),
                         "error_mean_m": float(e.mean()), "error_p95_m": float(np.quantile(e, 0.95)),
                         "spread_q_mean_m": float(s.mean())}
    return res


def run_level(names: list[str], level: str, seeds: list[int], particles: int | None,
              duration_s: float | None, gust: GustCalibration) -> tuple[Samples, float]:
    all_s = Samples()
    t0 = time.perf_counter()
    for name in names:
        sc = load_scenario(name)
        sc = dataclasses.replace(sc, environment=dataclasses.replace(sc.environment, turbulence=level))
        for seed in seeds:
            all_s.extend(fly(sc, seed, particles, duration_s, gust))
    return all_s, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=["paper_three_uav", "ring_4"])
    ap.add_argument("--turbulence", nargs="+", default=["moderate", "light"])
    ap.add_argument("--seeds", nargs="+", type=int, default=list(range(12)))
    ap.add_argument("--particles", type=int, default=None, help="per UAV (default: the scenario's)")
    ap.add_argument("--duration", type=float, default=None, help="simulated s per run (default: the scenario's)")
    ap.add_argument("--quick", action="store_true",
                    help="reduced run (< 1 min): seeds 0-3, 300 particles")
    ap.add_argument("--factors", nargs=2, type=float, metavar=("SIGMA", "TAU"), default=None,
                    help="gust factors instead of the fitted GustCalibration() of "
                         "testbed.predict.model (e.g. 1 1: the uncalibrated Milspec values)")
    args = ap.parse_args(argv)
    gust = GustCalibration() if args.factors is None else GustCalibration(*args.factors)
    if args.quick:
        args.seeds = [0, 1, 2, 3]
        args.particles = args.particles or 300
    out: dict = {"scenarios": args.scenarios, "seeds": args.seeds, "particles": args.particles,
                 "gust_sigma_factor": gust.sigma_factor, "gust_tau_factor": gust.tau_factor,
                 "levels": {}}
    for level in args.turbulence:
        samples, wall = run_level(args.scenarios, level, args.seeds, args.particles, args.duration,
                                  gust)
        res = summarise(samples)
        print(f"\n{level} turbulence: {', '.join(args.scenarios)}; seeds {args.seeds}; "
              f"{len(set(samples.group))} UAV flights; {wall:.0f} s wall")
        print(f"{'horizon s':>9} {'n':>6} {'coverage':>9} {'err mean m':>11} {'err p95 m':>10} "
              f"{'spread_q m':>11}")
        for h, r in res.items():
            print(f"{h:>9} {r['n']:>6} {r['coverage']:>9.3f} {r['error_mean_m']:>11.1f} "
                  f"{r['error_p95_m']:>10.1f} {r['spread_q_mean_m']:>11.1f}")
        by_sc = {}
        for name in args.scenarios:
            r_sc = summarise(samples, name + "/")
            by_sc[name] = {h: {k: round(v, 4) for k, v in r.items()} for h, r in r_sc.items()}
            print(f"  {name}: " + "; ".join(
                f"{h} s cov {r['coverage']:.3f} err {r['error_mean_m']:.1f} m spread {r['spread_q_mean_m']:.1f} m"
                for h, r in r_sc.items()))
        cov = [r["coverage"] for r in res.values()]
        out["levels"][level] = {"horizons": res, "by_scenario": by_sc, "coverage95_min": min(cov),
                                "coverage95_max": max(cov), "wall_s": round(wall, 1)}
    first = out["levels"][args.turbulence[0]]
    out["turbulence"] = args.turbulence[0]
    out["coverage95_min"] = first["coverage95_min"]
    out["error30_mean_m"] = first["horizons"].get("30", {}).get("error_mean_m")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
