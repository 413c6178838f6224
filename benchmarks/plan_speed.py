"""Planning time of the velocity planner (tree + QP) on the paper's scenario and on rings of 8 and 16.

Predictions are synthetic: every UAV flies its straight path at constant speed (airspeed plus the
wind along the path), sampled every second over the horizon, with a constant spread; they go
through the real detector once, and the planner is then timed alone (median of --repeats calls,
each with a fresh QP cache except where noted, so the number includes building the problem), with
the planner's default settings (testbed.config.PlannerConfig).

    python benchmarks/plan_speed.py [--repeats N]

Cases:
- paper: the draft's Table I (15 m/s, wind (1, 1) m/s, 30 s horizon, cell 10 m, sigma_safe 2
  cells, spread 15 m): UAV1 and UAV2 collide at the origin. Predicted at t = 6 s, the first
  period at which the zone is inside the horizon (at t = 3..5 s the horizon cuts it and the
  planner answers infeasible, docs/planner.md "Zones cut by the horizon").
- ring8 / ring16: N UAVs on a circle of radius 1000 m at 25 m/s (15..40 m/s) flying through the
  centre, start points 180/N degrees apart (scenarios/ring_8.toml), predicted at t = 10 s when
  the 30 s horizon first reaches the centre; spread 5 m. The detector merges the centre into one
  zone of N vehicles that no speed profile can pass one at a time: both are proved infeasible.
- lanes8 / lanes16 (extra, feasible at scale): 4+4 or 8+8 perpendicular lanes 200 m apart at
  25 m/s, predicted at t = 8 s over 60 s (every crossing in view); the diagonal ones collide.

Goals on this machine: 20, 200 and 2000 ms (paper, ring8, ring16; the lanes cases borrow the
ring goals).

The search's compiled kernels (schedule._envelope, _arrival, _dip, _yield_floor, _knot_times,
kinematics.accel_step; numba) are then timed against the same code run by Python (their py_func), on the lanes8 case,
alternating call by call in this run (--kernel-repeats calls each): `kernels_speedup` is the
median of the per-call ratios Python / compiled (same answers: the kernels give the same bits).

The last line is a JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import testbed  # noqa: F401  (before numpy: it sets numpy's CPU features, testbed/numerics.py)
import numpy as np

import testbed.plan.kinematics as kinematics
import testbed.plan.schedule as schedule
from testbed.config import PlannerConfig
from testbed.plan.detect import detect
from testbed.plan.planner import plan
from testbed.plan.qp import QPSolver
from testbed.plan.types import Trajectory, VehicleState


def straight(specs, t_now, horizon_s, spread_m, wind=(0.0, 0.0), cell_m=10.0, safety_cells=2, margin_s=1.0):
    trajs, states = [], {}
    for sp in specs:
        a = np.array(sp["start"], float)
        b = np.array(sp["goal"], float)
        L = float(np.linalg.norm(b - a))
        u = (b - a) / L
        w = float(np.dot(u, wind))
        v = sp["v"]
        s0 = (v + w) * t_now
        t = t_now + np.arange(0.0, horizon_s + 1e-9, 1.0)
        s = np.minimum(s0 + (v + w) * (t - t_now), L)
        pos = np.column_stack((a[None, :] + s[:, None] * u[None, :], np.full(t.size, 100.0)))
        trajs.append(Trajectory(sp["id"], t, pos, s, np.full(t.size, spread_m), sp["v_min"], sp["v_max"], True))
        states[sp["id"]] = VehicleState(sp["id"], s0, v, sp["v_min"], sp["v_max"], 2.0, v, L, True, w)
    t0 = time.perf_counter()
    det = detect(trajs, cell_m, safety_cells, mode="paper", time_margin_s=margin_s)
    return det, states, (time.perf_counter() - t0) * 1e3


def paper_case():
    specs = [
        dict(id="UAV1", start=(-500, 0), goal=(500, 0), v=15.0, v_min=15.0, v_max=40.0),
        dict(id="UAV2", start=(0, -500), goal=(0, 500), v=15.0, v_min=15.0, v_max=20.0),
        dict(id="UAV3", start=(-500, 300), goal=(500, 300), v=15.0, v_min=15.0, v_max=40.0),
    ]
    return straight(specs, 6.0, 30.0, 15.0, wind=(1.0, 1.0)) + (6.0,)


def ring_case(n, radius_m=1000.0, v=25.0):
    specs = []
    for i in range(n):
        ang = -math.pi / 2 - math.pi * i / n
        a = (radius_m * math.cos(ang), radius_m * math.sin(ang))
        specs.append(dict(id=f"R{i:02d}", start=a, goal=(-a[0], -a[1]), v=v, v_min=15.0, v_max=40.0))
    t_now = (radius_m - v * 30.0) / v
    return straight(specs, t_now, 30.0, 5.0) + (t_now,)


def lanes_case(n, gap_m=200.0, v=25.0, lead_m=400.0, t_now=8.0):
    """n eastbound and n northbound lanes gap_m apart: n^2 crossings, the n diagonal ones collide."""
    specs = []
    half = gap_m * (n - 1) / 2 + lead_m
    for i in range(n):
        c = -gap_m * (n - 1) / 2 + gap_m * i
        specs.append(dict(id=f"E{i:02d}", start=(-half, c), goal=(half, c), v=v, v_min=15.0, v_max=40.0))
        specs.append(dict(id=f"N{i:02d}", start=(c, -half), goal=(c, half), v=v, v_min=15.0, v_max=40.0))
    return straight(specs, t_now, 60.0, 5.0) + (t_now,)


def time_plan(det, states, t_now, repeats, warm=False):
    times, res = [], None
    shared = QPSolver()
    for _ in range(repeats):
        solver = shared if warm else QPSolver()
        t0 = time.perf_counter()
        res = plan(det, states, t_now, PlannerConfig(), qp_solver=solver)
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times), res


_KERNELS = {"_envelope": schedule._envelope, "_arrival": schedule._arrival, "accel_step": kinematics.accel_step,
            "_dip": schedule._dip, "_yield_floor": schedule._yield_floor, "_knot_times": schedule._knot_times}
"""The compiled kernels, by their names in testbed.plan.schedule (whose Python code calls them)."""


def _python_kernels(on: bool) -> None:
    """Run the search's kernels as Python (their py_func) when `on`, else compiled: each py_func
    calls the others through schedule's globals, so the whole search runs uncompiled."""
    for name, compiled in _KERNELS.items():
        setattr(schedule, name, compiled.py_func if on else compiled)


def kernels_ratio(case, repeats: int) -> tuple[float, float, float]:
    """(median ms with the kernels run by Python, median ms compiled, median per-call ratio) of
    planner calls on `case`, alternating the two."""
    det, states, _, t_now = case
    py, fast = [], []
    try:
        for _ in range(repeats):
            for on, out in ((True, py), (False, fast)):
                _python_kernels(on)
                out.append(time_plan(det, states, t_now, 1)[0])
    finally:
        _python_kernels(False)
    ratio = statistics.median(a / b for a, b in zip(py, fast))
    return round(statistics.median(py), 3), round(statistics.median(fast), 3), round(ratio, 3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--kernel-repeats", type=int, default=5)
    args = ap.parse_args()
    out = {}
    goals = {"paper": 20.0, "ring8": 200.0, "ring16": 2000.0, "lanes8": 200.0, "lanes16": 2000.0}
    cases = (
        ("paper", paper_case),
        ("ring8", lambda: ring_case(8)),
        ("ring16", lambda: ring_case(16)),
        ("lanes8", lambda: lanes_case(4)),
        ("lanes16", lambda: lanes_case(8)),
    )
    for name, case in cases:
        det, states, det_ms, t_now = case()
        ms, res = time_plan(det, states, t_now, args.repeats)
        warm_ms, _ = time_plan(det, states, t_now, args.repeats, warm=True)
        n_zones = len(det.zones)
        print(
            f"{name:7s} plan {ms:8.2f} ms (warm QP cache {warm_ms:8.2f} ms, goal {goals[name]:.0f} ms) "
            f"detect {det_ms:7.2f} ms  zones {n_zones} collisions {len(det.collisions)}  "
            f"status {res.status}: {res.message[:110]}"
        )
        out[f"{name}_ms"] = round(ms, 3)
        out[f"{name}_warm_ms"] = round(warm_ms, 3)
        out[f"{name}_status"] = res.status
    out["kernels_python_ms"], out["kernels_compiled_ms"], out["kernels_speedup"] = kernels_ratio(
        lanes_case(4), args.kernel_repeats)
    print(f"lanes8 with the search's kernels run by Python {out['kernels_python_ms']:.1f} ms, compiled "
          f"{out['kernels_compiled_ms']:.1f} ms: x{out['kernels_speedup']:.2f} (median of per-call ratios)")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
