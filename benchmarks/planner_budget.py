"""The planner's time per call against its budget ([planner] max_time_s) at 32 and 64 UAVs.

Flies `lanes_32` and `lanes_64` (1000 particles per UAV, no recording) closed loop for the first
--seconds of simulated time and prints, per scenario, the planner's calls, the p50 / p95 / max
wall time per call (the run's own metrics), how many calls reached the budget
(metrics["planner"]["budget_reached"]) and the real-time factor. Last line: a JSON object with
planner_p95_ms_lanes32, planner_p95_ms_lanes64 and max_time_ms (the scenarios' budget), the
goal being both p95 below max_time_ms (issue 13).

Then one planner call on a synthetic worst case, at budgets of 2, 0.5 and 0.1 s: plan_speed.py's
lanes with 16 + 16 lanes 100 m apart (196 zones; the relaxation proves one unorderable, so the
partial resolution and the fallback run, which without the budget take several seconds), with
the plan being flown as `current`: the call's wall time against its budget and the phase that
reached it (JSON: synthetic_call_ms, per budget in seconds).

    python benchmarks/planner_budget.py [--seconds 30] [--seed 0]

Wall times depend on the machine and its load; run it on an idle machine for the issue's figures.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

from plan_speed import lanes_case

from testbed.config import PlannerConfig
from testbed.plan.planner import plan
from testbed.plan.qp import QPSolver
from testbed.profile import SpeedProfile
from testbed.run.loop import simulate
from testbed.scenario import load_scenario

SYNTHETIC_BUDGETS_S = (2.0, 0.5, 0.1)


def measure(name: str, seconds: float, seed: int) -> dict:
    """One short closed-loop run of a library scenario: the planner's figures and the loop's."""
    sc = load_scenario(name)
    sc = replace(sc, duration_s=min(sc.duration_s, seconds))
    m = simulate(sc, seed, rrd=False, write=False).metrics
    pl = m["planner"]
    return {"scenario": name, "uavs": len(sc.uavs), "sim_s": m["sim_time_s"], "wall_s": m["wall_time_s"],
            "realtime": m["sim_time_s"] / m["wall_time_s"], "calls": pl["calls"], "p50_ms": pl["p50_ms"],
            "p95_ms": pl["p95_ms"], "max_ms": pl["max_ms"], "budget_reached": pl["budget_reached"],
            "max_time_ms": 1e3 * sc.planner.max_time_s, "status": m["status"],
            "infeasible_periods": m["infeasible_periods"], "planning_s": m["phase_wall_s"]["planning"]}


def synthetic() -> dict[str, dict]:
    """One call per budget on the synthetic worst case (module docstring): wall ms and phase."""
    det, states, _, t_now = lanes_case(16, gap_m=100.0)
    current = {vid: SpeedProfile.constant(st.v_ref) for vid, st in states.items()}
    out = {}
    for budget in SYNTHETIC_BUDGETS_S:
        t0 = time.perf_counter()
        res = plan(det, states, t_now, PlannerConfig(max_time_s=budget), current=current, qp_solver=QPSolver())
        out[f"{budget:g}"] = {"ms": round((time.perf_counter() - t0) * 1e3, 1), "status": res.status,
                              "budget_phase": res.budget_phase}
    return out


def _ms(x: float | None) -> str:
    return "-" if x is None else f"{x:.0f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds flown per scenario")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rows = [measure(name, args.seconds, args.seed) for name in ("lanes_32", "lanes_64")]
    print(f"{'scenario':<10}{'UAVs':>5}{'sim s':>7}{'wall s':>8}{'x real':>7}{'calls':>6}{'p50 ms':>8}{'p95 ms':>8}"
          f"{'max ms':>8}{'budget ms':>10}{'reached':>8}  status")
    for r in rows:
        print(f"{r['scenario']:<10}{r['uavs']:>5}{r['sim_s']:>7.0f}{r['wall_s']:>8.1f}{r['realtime']:>7.2f}"
              f"{r['calls']:>6}{_ms(r['p50_ms']):>8}{_ms(r['p95_ms']):>8}{_ms(r['max_ms']):>8}"
              f"{r['max_time_ms']:>10.0f}{r['budget_reached']:>8}  {r['status']} "
              f"({r['infeasible_periods']} infeasible period(s))")
    syn = synthetic()
    for budget, r in syn.items():
        print(f"synthetic worst case, max_time_s {budget} s: {r['ms']:.0f} ms, {r['status']}, "
              f"budget reached in {r['budget_phase']}")
    a, b = rows
    print(json.dumps({"planner_p95_ms_lanes32": a["p95_ms"], "planner_p95_ms_lanes64": b["p95_ms"],
                      "max_time_ms": a["max_time_ms"], "planner_p50_ms_lanes32": a["p50_ms"],
                      "planner_p50_ms_lanes64": b["p50_ms"], "budget_reached_lanes32": a["budget_reached"],
                      "budget_reached_lanes64": b["budget_reached"], "calls_lanes32": a["calls"],
                      "calls_lanes64": b["calls"], "lanes32_realtime": round(a["realtime"], 3),
                      "lanes64_realtime": round(b["realtime"], 3), "sim_seconds": args.seconds,
                      "synthetic_call_ms": {k: v["ms"] for k, v in syn.items()}}))


if __name__ == "__main__":
    main()
