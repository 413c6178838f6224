"""Reproduce the draft's Section V account on `paper_three_uav` and write the figures of
docs/paper_reproduction.md.

    python docs/reproduce_paper.py [--seed 0] [--out docs/figures] [--resolver draft|paper]
        [--tracking speed|schedule]

Flies the scenario closed loop and with the planner off, same seed and same turbulence, prints
the facts the draft reports (when the collision is detected, who yields, the separation required
and achieved) and writes three PNG figures. `--resolver draft` (the default) flies the draft as
written (testbed/run/draft.py: speed hold, its spread, whole zones, the chord/tangent QP);
`--resolver paper` flies the testbed's method, with `--tracking` choosing the UAVs' speed law
(default: the draft's speed hold; `schedule` is the testbed's default).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import testbed  # noqa: F401  (before numpy: it sets numpy's CPU features, testbed/numerics.py)
import numpy as np

from testbed.report import run_plots as plots
from testbed.run.loop import simulate
from testbed.scenario import load_scenario


def _speed_changes(outcome) -> dict[str, str]:
    out = {}
    for uid, tr in outcome.tracks.items():
        cmd = tr["airspeed_cmd"]
        lo, hi, nominal = float(cmd.min()), float(cmd.max()), float(cmd[0])
        out[uid] = f"commanded {lo:.1f}..{hi:.1f} m/s"
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "figures")
    ap.add_argument("--runs", type=Path, default=Path("runs"))
    ap.add_argument("--resolver", choices=("draft", "paper"), default="draft",
                    help="the draft as written (default) or the testbed's method")
    ap.add_argument("--tracking", choices=("speed", "schedule"), default="speed",
                    help="with --resolver paper: the UAVs' speed law (default: the draft's speed hold)")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    sc = load_scenario("paper_three_uav")
    sc = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, tracking=args.tracking))
    avoid = simulate(sc, args.seed, resolver=args.resolver, out_dir=args.runs, rrd=True,
                     stem=f"{sc.name}-s{args.seed}-{args.resolver}")
    none = simulate(sc, args.seed, avoidance=False, out_dir=args.runs, rrd=False, write=False,
                    stem=f"{sc.name}-s{args.seed}-none")
    plots.top_view(sc, avoid, args.out / "paper_top_avoidance.png",
                   title=f"paper_three_uav, seed {args.seed}, with avoidance")
    plots.top_view(sc, none, args.out / "paper_top_none.png",
                   title=f"paper_three_uav, seed {args.seed}, planner off")
    plots.separation_over_time(sc, {"avoidance": avoid, "planner off": none}, args.out / "paper_separation.png")
    plots.airspeeds(sc, avoid, args.out / "paper_airspeed.png")

    req = avoid.log.required_sep_m.get(("UAV1", "UAV2"), [])
    req_at_3 = next((r for t, r in req if abs(t - 3.0) < 1e-6), None)
    facts = {
        "seed": args.seed,
        "resolver": args.resolver,
        "first_collision_predicted_s": avoid.metrics["first_collision_predicted_s"],
        "events": [f"{t:.0f} s: {text}" for t, text, _ in avoid.log.events][:12],
        "sigma_req_paper_mode_UAV1_UAV2_at_3s_m": None if req_at_3 is None else round(req_at_3, 1),
        "min_separation_avoidance_m": avoid.metrics["pairs"],
        "min_separation_planner_off_m": none.metrics["pairs"],
        "status_avoidance": avoid.metrics["status"],
        "status_planner_off": none.metrics["status"],
        "arrivals_avoidance": {u["id"]: u["arrival_s"] for u in avoid.metrics["uavs"]},
        "speed_changes": _speed_changes(avoid),
        "infeasible_periods": avoid.metrics["infeasible_periods"],
        "planner_p95_ms": avoid.metrics["planner"]["p95_ms"],
        "predictor_p50_ms": avoid.metrics["predictor"]["p50_ms"],
    }
    # when did UAV1 leave the UAV1-UAV2 zone area (the origin) and UAV2 reach it (the draft: t = 28 s)
    for uid in ("UAV1", "UAV2"):
        tr = avoid.tracks[uid]
        d = np.linalg.norm(tr["pos"][:, :2], axis=1)
        facts[f"{uid}_closest_to_origin_s"] = round(float(tr["t"][int(np.argmin(d))]), 1)
    print(json.dumps(facts, indent=2))


if __name__ == "__main__":
    main()
