"""Truth-loop overhead: `ring_8` for 60 s through the testbed's Fleet vs the same eight FDMs raw.

Both run in this process: the testbed loop (guidance at 10 Hz, set-points, blocks of JSBSim
steps, truth recording) and a plain loop of FGFDMExec.run() over the same, identically
initialised FDMs. Last line: a JSON object with testbed_steps_per_s, raw_steps_per_s and
overhead_ratio (testbed time over raw time; goal <= 1.25).

    python benchmarks/truth_speed.py [--seconds 60] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import time

from testbed.scenario import load_scenario
from testbed.sim.fleet import Fleet


def run_testbed(scenario, seconds: float) -> tuple[float, int]:
    fleet = Fleet(scenario, seed=0)
    t0 = time.perf_counter()
    fleet.run_until(seconds)
    wall = time.perf_counter() - t0
    steps = sum(len(tr.t) for tr in fleet.tracks.values()) * fleet.block_steps
    return wall, steps


def run_raw(scenario, seconds: float) -> tuple[float, int]:
    fleet = Fleet(scenario, seed=0)  # same FDMs, same initialisation; only the stepping differs
    fdms = [f.fdm for f in fleet.fdms.values()]
    n = int(round(seconds / fleet.dt_s))
    t0 = time.perf_counter()
    for _ in range(n):
        for f in fdms:
            f.run()
    return time.perf_counter() - t0, n * len(fdms)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    sc = load_scenario("ring_8")
    tb, raw = [], []
    for _ in range(args.repeats):
        tb.append(run_testbed(sc, args.seconds))
        raw.append(run_raw(sc, args.seconds))
    tb_wall, tb_steps = min(tb)
    raw_wall, raw_steps = min(raw)
    out = {
        "scenario": "ring_8", "sim_seconds": args.seconds, "uavs": len(sc.uavs),
        "testbed_wall_s": round(tb_wall, 4), "raw_wall_s": round(raw_wall, 4),
        "testbed_steps_per_s": round(tb_steps / tb_wall), "raw_steps_per_s": round(raw_steps / raw_wall),
        "overhead_ratio": round((tb_wall / tb_steps) / (raw_wall / raw_steps), 3),
    }
    print(f"{'loop':<10}{'wall (s)':>10}{'steps/s':>12}")
    print(f"{'testbed':<10}{tb_wall:>10.3f}{out['testbed_steps_per_s']:>12,}")
    print(f"{'raw':<10}{raw_wall:>10.3f}{out['raw_steps_per_s']:>12,}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
