"""Batch throughput: the same 8 runs on 1 and on 2 local jobs.

    python benchmarks/batch_speed.py [--scenario NAME] [--runs 8] [--particles 200] [--repeat 3]

Each configuration runs into a fresh temporary folder (so nothing is skipped as already done).
Worker start-up (spawn, imports) is inside the timed span: it is part of what a batch costs.
The two configurations are measured in turn, `--repeat` times, and the best wall time of each is
kept (background work on a shared machine only ever adds time); every repeat's speedup is
reported too.
The last line is a JSON object with the wall times and speedup_2_jobs (goal: >= 1.7 on 2 cores),
and the load average around the measurement: on a shared machine other work takes cores from the
2-job run, so read the speedup together with the load.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper_three_uav", help="scenario file or library name")
    ap.add_argument("--runs", type=int, default=8, help="runs per configuration (seeds 0..runs-1)")
    ap.add_argument("--particles", type=int, default=200, help="particles per UAV")
    ap.add_argument("--repeat", type=int, default=3, help="measurements of each configuration (best kept)")
    args = ap.parse_args()

    from testbed.batch import plan_batch, run_batch
    from testbed.scenario import load_scenario

    sc = load_scenario(args.scenario)
    load_before = os.getloadavg()[0]
    wall: dict[int, list[float]] = {1: [], 2: []}
    for rep in range(args.repeat):
        for jobs in (1, 2):  # interleaved, so that both see the same background load
            with tempfile.TemporaryDirectory(prefix="batch_speed_") as tmp:
                specs = plan_batch([sc], range(args.runs), ["paper"], out_dir=tmp, particles=args.particles,
                                   rrd=False)
                t0 = time.perf_counter()
                res = run_batch(specs, out_dir=tmp, backend="local", jobs=jobs)
                wall[jobs].append(time.perf_counter() - t0)
                statuses = sorted(m["status"] for _, m in res.executed)
                run_wall = sum(m["wall_time_s"] or 0.0 for _, m in res.executed)
                print(f"repeat {rep}, {jobs} job(s): {len(res.executed)} runs in {wall[jobs][-1]:.2f} s "
                      f"(sum of run wall times {run_wall:.2f} s; load {os.getloadavg()[0]:.2f}; "
                      f"statuses {statuses})", flush=True)
                if len(res.executed) != args.runs or "failed" in statuses:
                    raise SystemExit(f"a run failed: {[m.get('error') for _, m in res.failed]}")
    best = {j: min(w) for j, w in wall.items()}
    print(json.dumps({
        "scenario": sc.name, "runs": args.runs, "particles": args.particles,
        "repeat": args.repeat, "wall_1_job_s": round(best[1], 3), "wall_2_jobs_s": round(best[2], 3),
        "speedup_2_jobs": round(best[1] / best[2], 3), "goal_speedup_2_jobs": 1.7,
        "speedup_2_jobs_each_repeat": [round(a / b, 3) for a, b in zip(wall[1], wall[2])],
        # other work on the machine takes cores from the 2-job run: the load says how much
        "loadavg_1min_before": round(load_before, 2), "loadavg_1min_after": round(os.getloadavg()[0], 2),
        "cpus": os.cpu_count(),
    }))


if __name__ == "__main__":
    main()
