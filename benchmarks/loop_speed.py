"""Closed-loop speed: real-time factor, cost over the JSBSim truth alone, and where the wall time goes.

Flies `paper_three_uav` with 1000 particles per UAV and recording on, and `ring_8`, closed loop,
and prints the real-time factor (simulated seconds over wall seconds) and the share of wall time
in truth, filter updates, prediction, detection, planning and recording (the loop's own
`phase_wall_s`; "other" is the rest of the run's wall time: set-up, glue, the end of the run
outside the recording).

In the same process, right after each closed-loop run, the same UAVs are flown by JSBSim alone:
a fresh FDM per UAV, initialised as the run's (bar the turbulence seed), stepped with
`FGFDMExec.run()` as many JSBSim steps as the run stepped that UAV (raw stepping: no guidance,
prediction, planning or recording; FDM loading not timed). `<scenario>_loop_over_truth` is the closed loop's wall time
over that raw time (goals: <= 2.0 for paper, <= 2.5 for ring_8).

`paper_three_uav` is also flown with the recording off: `paper_recording_share` is
1 - wall(off) / wall(on), the recording's whole cost (Rerun's own threads included), beside the
recording phase timed inside the loop (`paper_shares["recording"]`).

With --repeats N every figure is the median over N repeats. Last line: a JSON object with
paper_realtime and ring8_realtime (goals: at least 40 and 10), paper_loop_over_truth,
ring8_loop_over_truth, paper_recording_share, the statuses and the shares.

    python benchmarks/loop_speed.py [--seed 0] [--repeats 1]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time

import testbed.run.record  # noqa: F401  (import Rerun once, outside the measured runs)
from testbed.run.loop import simulate
from testbed.run.loop_log import PHASES
from testbed.scenario import load_scenario
from testbed.guidance import path_geometry
from testbed.sim.fdm import UavFdm
from testbed.sim.fleet import DEFAULT_DT_S, DEFAULT_GUIDANCE_HZ

SPLIT = PHASES + ("other",)


def raw_truth_s(scenario, blocks: dict[str, int]) -> float:
    """Wall time (s) of JSBSim alone stepping each UAV of `scenario` `blocks[id]` guidance blocks
    (Fleet's steps per block): a fresh FDM per UAV at its first waypoint, heading and speed, in
    the scenario's wind and turbulence (a fixed turbulence seed: the cost does not depend on it)."""
    env, o = scenario.environment, scenario.origin
    total = 0.0
    for u in scenario.uavs:
        if not blocks.get(u.id):
            continue
        geom = path_geometry(u.waypoints_array)
        fdm = UavFdm(u.aircraft, (o.lat_deg, o.lon_deg, o.ground_m), dt_s=DEFAULT_DT_S)
        fdm.initialise(geom.start[0], float(geom.course[0]), u.initial_speed_mps,
                       wind_enu_mps=tuple(env.wind_mps), turbulence=env.turbulence, seed=1)
        run = fdm.fdm.run
        n = blocks[u.id] * round(1.0 / (DEFAULT_DT_S * DEFAULT_GUIDANCE_HZ))
        c0 = time.perf_counter()
        for _ in range(n):
            run()
        total += time.perf_counter() - c0
    return total


def stepped_blocks(metrics: dict, tracks: dict) -> dict[str, int]:
    """Guidance blocks of JSBSim steps the closed loop flew per UAV: one per recorded truth
    sample, less the sample at which the UAV arrived (it is not stepped after it)."""
    arrived = {u["id"]: u["arrival_s"] is not None for u in metrics["uavs"]}
    return {uid: int(tr["t"].size) - int(arrived.get(uid, False)) for uid, tr in tracks.items() if tr["t"].size}


def measure(name: str, seed: int, particles: int | None, rrd: bool) -> dict:
    """One closed-loop run of scenario `name`, then the same UAVs flown by JSBSim alone."""
    sc = load_scenario(name)
    with tempfile.TemporaryDirectory() as tmp:
        out = simulate(sc, seed, particles=particles, out_dir=tmp, rrd=rrd, write=False)
    m = out.metrics
    phases = dict(m["phase_wall_s"])
    total = m["wall_time_s"]
    phases["other"] = total - sum(phases[k] for k in PHASES)
    truth = raw_truth_s(sc, stepped_blocks(m, out.tracks))
    return {"scenario": name, "sim_s": m["sim_time_s"], "wall_s": total, "realtime": m["sim_time_s"] / total,
            "raw_truth_s": truth, "loop_over_truth": total / truth,
            "shares": {k: phases[k] / total for k in SPLIT}, "status": m["status"]}


def median_row(rows: list[dict]) -> dict:
    """The median of every figure of repeated measurements of one scenario."""
    med = {k: statistics.median(r[k] for r in rows) for k in ("sim_s", "wall_s", "realtime", "raw_truth_s",
                                                               "loop_over_truth")}
    med["shares"] = {k: statistics.median(r["shares"][k] for r in rows) for k in SPLIT}
    return {"scenario": rows[0]["scenario"], "status": rows[0]["status"], **med}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    paper, ring, paper_off = [], [], []
    for _ in range(args.repeats):
        paper.append(measure("paper_three_uav", args.seed, 1000, True))
        paper_off.append(measure("paper_three_uav", args.seed, 1000, False))
        ring.append(measure("ring_8", args.seed, None, True))
    rows = [median_row(paper), median_row(ring)]
    off_share = statistics.median(1.0 - b["wall_s"] / a["wall_s"] for a, b in zip(paper, paper_off))
    print(f"{'scenario':<18}{'sim s':>7}{'wall s':>8}{'x real':>8}{'truth s':>9}{'/truth':>8}  "
          + "".join(f"{p:>11}" for p in SPLIT))
    for r in rows:
        print(f"{r['scenario']:<18}{r['sim_s']:>7.0f}{r['wall_s']:>8.2f}{r['realtime']:>8.1f}"
              f"{r['raw_truth_s']:>9.2f}{r['loop_over_truth']:>8.2f}  "
              + "".join(f"{100 * r['shares'][p]:>10.1f}%" for p in SPLIT))
    print(f"paper_three_uav recording off: {statistics.median(r['wall_s'] for r in paper_off):.2f} s wall; "
          f"the recording's share of the run with it on: {100 * off_share:.1f}%  ({args.repeats} repeat(s), medians)")
    print(json.dumps({"paper_realtime": round(rows[0]["realtime"], 2), "ring8_realtime": round(rows[1]["realtime"], 2),
                      "paper_loop_over_truth": round(rows[0]["loop_over_truth"], 2),
                      "ring8_loop_over_truth": round(rows[1]["loop_over_truth"], 2),
                      "paper_recording_share": round(off_share, 3),
                      "paper_status": rows[0]["status"], "ring8_status": rows[1]["status"],
                      "paper_shares": {k: round(v, 3) for k, v in rows[0]["shares"].items()},
                      "ring8_shares": {k: round(v, 3) for k, v in rows[1]["shares"].items()},
                      "repeats": args.repeats}))


if __name__ == "__main__":
    main()
