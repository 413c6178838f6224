"""Speed of the conflict detector: N UAVs converging on the centre of a ring (a "super conflict").

Each UAV starts on a ring of radius 500 m and flies straight through the centre to the opposite
side at 25-35 m/s; 30 s horizon sampled every second, 10 m cells, sigma_safe = 2 cells, spreads
growing linearly from 5 m to 15 m over the horizon. Prints a table per mode and, as the last
line, a JSON object with detect_ms (median per detection, encounter mode, 16 UAVs).

    python benchmarks/detect_speed.py [--repeats 200] [--uavs 16]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from testbed.config import SpreadMode, choices
from testbed.plan.detect import detect
from testbed.plan.types import Trajectory


def ring_trajectories(n: int, rng: np.random.Generator, radius_m: float = 500.0,
                      horizon_s: float = 30.0, dt_s: float = 1.0) -> list[Trajectory]:
    """n straight trajectories from a ring through its centre (ENU, 100 m altitude)."""
    t = np.arange(0.0, horizon_s + 1e-9, dt_s)
    out = []
    for i in range(n):
        ang = 2 * np.pi * i / n + rng.uniform(-0.05, 0.05)
        start = np.array([radius_m * np.cos(ang), radius_m * np.sin(ang), 100.0])
        u = -start / np.linalg.norm(start)
        u[2] = 0.0
        v = rng.uniform(25.0, 35.0)
        s = v * t
        pos = start + s[:, None] * u
        spread = np.linspace(5.0, 15.0, t.size)
        out.append(Trajectory(f"UAV{i:02d}", t, pos, s, spread, 15.0, 40.0))
    return out


def time_detect(trajs, mode: SpreadMode, repeats: int) -> tuple[float, float, object]:
    det = detect(trajs, 10.0, 2.0, mode=mode)  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        det = detect(trajs, 10.0, 2.0, mode=mode)
        times.append(time.perf_counter() - t0)
    ms = np.array(times) * 1e3
    return float(np.median(ms)), float(np.percentile(ms, 95)), det


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--uavs", type=int, default=16)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    trajs = ring_trajectories(args.uavs, rng)
    print(f"{'mode':<10} {'uavs':>4} {'cells':>6} {'zones':>5} {'coll':>5} {'p50 ms':>8} {'p95 ms':>8}")
    result = {}
    for mode in choices(SpreadMode):
        p50, p95, det = time_detect(trajs, mode, args.repeats)
        cells = sum(sq.cells.shape[0] for sq in det.sequences.values())
        print(f"{mode:<10} {len(trajs):>4} {cells:>6} {len(det.zones):>5} "
              f"{len(det.collisions):>5} {p50:>8.2f} {p95:>8.2f}")
        result[mode] = (p50, p95, cells, len(det.zones), len(det.collisions))
    print()
    print(f"{'scaling (encounter)':<20} {'uavs':>4} {'cells':>6} {'p50 ms':>8}")
    for n in (4, 8, 32):
        tr = ring_trajectories(n, np.random.default_rng(n))
        p50n, _, detn = time_detect(tr, "encounter", max(args.repeats // 4, 10))
        cn = sum(sq.cells.shape[0] for sq in detn.sequences.values())
        print(f"{'':<20} {n:>4} {cn:>6} {p50n:>8.2f}")
    p50, p95, cells, nz, nc = result["encounter"]
    print(json.dumps({"detect_ms": round(p50, 3), "detect_p95_ms": round(p95, 3),
                      "paper_detect_ms": round(result["paper"][0], 3), "uavs": len(trajs),
                      "cells": cells, "zones": nz, "collisions": nc, "goal_ms": 10.0,
                      "repeats": args.repeats}))


if __name__ == "__main__":
    main()
