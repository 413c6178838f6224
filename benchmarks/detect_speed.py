"""Speed of the conflict detector: N UAVs converging on the centre of a ring (a "super conflict").

Each UAV starts on a ring of radius 500 m and flies straight through the centre to the opposite
side at 25-35 m/s; 30 s horizon sampled every second, 10 m cells, sigma_safe = 2 cells, spreads
growing linearly from 5 m to 15 m over the horizon. Prints a table per mode, the fast path
against the plain reference (testbed/plan/detect_reference.py) and against the detector of a
git revision (--baseline, default the one before the array rewrite), each timed in this run,
alternating call by call, with the ratio as the median of the per-call ratios; the last line
is a JSON object with detect_ms (median per detection, encounter mode, 16 UAVs).

    python benchmarks/detect_speed.py [--repeats 200] [--uavs 16] [--baseline REV|none]
"""

from __future__ import annotations

import argparse
import importlib
import io
import json
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import testbed  # noqa: F401  (before numpy: it sets numpy's CPU features, testbed/numerics.py)
import numpy as np

from testbed.config import SpreadMode, choices
from testbed.plan.detect import detect
from testbed.plan.detect_reference import reference_detect
from testbed.plan.types import Trajectory

BASELINE_REV = "5f9c087"
"""The last commit with the detector before conflicts became rectangles and zones arrays."""

GOAL_MS = 5.0
"""detect_ms goal (issue 13), 16 UAVs, encounter mode."""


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


def baseline_detector(rev: str) -> Callable | None:
    """`detect` of the package as it was at git revision `rev`, imported beside the current one
    (its modules are dropped from sys.modules again; its functions keep their own globals), or
    None when the revision cannot be read (no git, not a checkout)."""
    root = Path(__file__).resolve().parents[1]
    try:
        tar = subprocess.run(["git", "-C", str(root), "archive", rev, "testbed"], check=True,
                             capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    ours = {k: m for k, m in sys.modules.items() if k == "testbed" or k.startswith("testbed.")}
    with tempfile.TemporaryDirectory(prefix="detect_baseline_") as tmp:
        with tarfile.open(fileobj=io.BytesIO(tar)) as tf:
            if hasattr(tarfile, "data_filter"):
                tf.extractall(tmp, filter="data")
            else:  # Python < 3.10.12 / 3.11.4
                tf.extractall(tmp)
        for k in ours:
            del sys.modules[k]
        sys.path.insert(0, tmp)
        try:
            return importlib.import_module("testbed.plan.detect").detect
        finally:
            sys.path.remove(tmp)
            for k in [k for k in sys.modules if k == "testbed" or k.startswith("testbed.")]:
                del sys.modules[k]
            sys.modules.update(ours)


def time_alternating(fns: list[Callable], trajs, mode: SpreadMode, repeats: int
                     ) -> tuple[np.ndarray, list]:
    """(repeats, F) ms of each function per call, called in turn, and each one's last result."""
    out = [f(trajs, 10.0, 2.0, mode=mode) for f in fns]  # warm-up
    ms = np.zeros((repeats, len(fns)))
    for r in range(repeats):
        for i, f in enumerate(fns):
            t0 = time.perf_counter()
            out[i] = f(trajs, 10.0, 2.0, mode=mode)
            ms[r, i] = (time.perf_counter() - t0) * 1e3
    return ms, out


def compare(name: str, other: Callable, trajs, repeats: int) -> dict[str, float]:
    """Time the fast path and `other` alternating (encounter mode); print and return the figures."""
    ms, _ = time_alternating([detect, other], trajs, "encounter", repeats)
    p50 = np.median(ms, axis=0)
    ratio = float(np.median(ms[:, 1] / ms[:, 0]))
    print(f"{name:<22} {p50[1]:>8.2f} ms   fast {p50[0]:>6.2f} ms   {name} / fast {ratio:>6.2f}")
    return {f"{name}_ms": round(float(p50[1]), 3), f"{name}_over_fast": round(ratio, 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--uavs", type=int, default=16)
    ap.add_argument("--baseline", default=BASELINE_REV,
                    help="git revision whose detector is timed beside this one, or 'none'")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    trajs = ring_trajectories(args.uavs, rng)
    print(f"{'mode':<10} {'uavs':>4} {'cells':>6} {'zones':>5} {'coll':>5} {'p50 ms':>8} {'p95 ms':>8}")
    result = {}
    for mode in choices(SpreadMode):
        ms, (det,) = time_alternating([detect], trajs, mode, args.repeats)
        p50, p95 = float(np.median(ms)), float(np.percentile(ms, 95))
        cells = sum(sq.cells.shape[0] for sq in det.sequences.values())
        print(f"{mode:<10} {len(trajs):>4} {cells:>6} {len(det.zones):>5} "
              f"{len(det.collisions):>5} {p50:>8.2f} {p95:>8.2f}")
        result[mode] = (p50, p95, cells, len(det.zones), len(det.collisions))
    print()
    print(f"{'scaling (encounter)':<20} {'uavs':>4} {'cells':>6} {'p50 ms':>8}")
    for n in (4, 8, 32, 64):
        tr = ring_trajectories(n, np.random.default_rng(n))
        msn, (detn,) = time_alternating([detect], tr, "encounter", max(args.repeats // 4, 10))
        cn = sum(sq.cells.shape[0] for sq in detn.sequences.values())
        print(f"{'':<20} {n:>4} {cn:>6} {float(np.median(msn)):>8.2f}")
    print()
    extra = compare("reference", reference_detect, trajs, max(args.repeats // 10, 5))
    old = None if args.baseline == "none" else baseline_detector(args.baseline)
    if old is not None:
        extra |= compare("baseline", old, trajs, args.repeats)
        extra["baseline_rev"] = args.baseline
    elif args.baseline != "none":
        print(f"baseline {args.baseline}: not readable with git here, not timed")
    p50, p95, cells, nz, nc = result["encounter"]
    print(json.dumps({"detect_ms": round(p50, 3), "detect_p95_ms": round(p95, 3),
                      "paper_detect_ms": round(result["paper"][0], 3), "uavs": len(trajs),
                      "cells": cells, "zones": nz, "collisions": nc, "goal_ms": GOAL_MS,
                      "repeats": args.repeats, **extra}))


if __name__ == "__main__":
    main()
