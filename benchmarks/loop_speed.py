"""Closed-loop speed: real-time factor and where the wall time goes.

Flies `paper_three_uav` with 1000 particles per UAV and recording on, and `ring_8`, closed loop,
and prints the real-time factor (simulated seconds over wall seconds) and the share of wall time
in truth, filter updates, prediction, detection, planning and recording. Last line: a JSON object
with paper_realtime and ring8_realtime (goals: at least 40 and 10).

    python benchmarks/loop_speed.py [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import tempfile

import testbed.run.record  # noqa: F401  (import Rerun once, outside the measured runs)
from testbed.run.loop import PHASES, run
from testbed.scenario import load_scenario


def measure(name: str, seed: int, particles: int | None, rrd: bool) -> dict:
    sc = load_scenario(name)
    with tempfile.TemporaryDirectory() as tmp:
        m = run(sc, seed, particles=particles, out_dir=tmp, rrd=rrd, write=False)
    phases = m["phase_wall_s"]
    total = m["wall_time_s"]
    return {"scenario": name, "sim_s": m["sim_time_s"], "wall_s": total,
            "realtime": m["sim_time_s"] / total,
            "shares": {k: phases[k] / total for k in PHASES}, "status": m["status"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rows = [measure("paper_three_uav", args.seed, 1000, True), measure("ring_8", args.seed, None, True)]
    print(f"{'scenario':<18}{'sim s':>7}{'wall s':>8}{'x real':>8}  " + "".join(f"{p:>11}" for p in PHASES))
    for r in rows:
        print(f"{r['scenario']:<18}{r['sim_s']:>7.0f}{r['wall_s']:>8.2f}{r['realtime']:>8.1f}  "
              + "".join(f"{100 * r['shares'][p]:>10.1f}%" for p in PHASES))
    print(json.dumps({"paper_realtime": round(rows[0]["realtime"], 2), "ring8_realtime": round(rows[1]["realtime"], 2),
                      "paper_status": rows[0]["status"], "ring8_status": rows[1]["status"],
                      "paper_shares": {k: round(v, 3) for k, v in rows[0]["shares"].items()},
                      "ring8_shares": {k: round(v, 3) for k, v in rows[1]["shares"].items()}}))


if __name__ == "__main__":
    main()
