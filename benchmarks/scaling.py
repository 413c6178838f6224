"""Wall time per planning period against the number of UAVs, split by phase (issue 13's figure).

Flies one library scenario per fleet size, closed loop with the `paper` resolver, recording on
(to a temporary directory), `--particles` per UAV (1000 unless told), for the first `--seconds`
of simulated time (every UAV is still flying then in each of them):

    3 paper_three_uav, 8 lanes_8, 16 ring_16, 32 lanes_32, 64 lanes_64

and divides each phase's wall time (`metrics["phase_wall_s"]`: truth, filter, prediction,
detection, planning, recording; "other" is the rest of the run's wall time: start-up, set-up and
glue) by the run's planning periods (simulated time over the predictor's period). A period costs
real time when its wall time exceeds the period itself (1 s in these files).

Prints a table and writes the figure (`--figure`, docs/figures/scaling.png by default): stacked
bars per fleet size, and each phase per UAV and period on log axes. Last line: a JSON object with
per-scenario figures (`uavs`, `period_ms`, `phase_ms`, `realtime`, `planner_p95_ms`,
`budget_reached`, `status`), `lanes32_realtime` (issue 13's goal: >= 10 with 1000 particles)
and `lanes64_realtime`.

    python benchmarks/scaling.py [--seconds 40] [--seed 0] [--particles 1000] [--figure PATH]

The scenarios differ in geometry as well as in size (ring_16's 16 UAVs meet at one point, the
lanes cross in a grid), so planning time is not a function of the count alone; the other phases
scale with the UAVs and particles flown.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import testbed.run.record  # noqa: F401  (import Rerun once, outside the measured runs)
from testbed.run.loop import simulate
from testbed.run.loop_log import PHASES
from testbed.scenario import load_scenario

FLEETS = ("paper_three_uav", "lanes_8", "ring_16", "lanes_32", "lanes_64")
SPLIT = PHASES + ("other",)
COLOURS = {"truth": "#4c72b0", "filter": "#8172b3", "prediction": "#dd8452", "detection": "#55a868",
           "planning": "#c44e52", "recording": "#937860", "other": "#bbbbbb"}
DEFAULT_FIGURE = Path(__file__).resolve().parent.parent / "docs" / "figures" / "scaling.png"


def measure(name: str, seconds: float, seed: int, particles: int) -> dict:
    """One closed-loop run of the first `seconds` of scenario `name`: wall ms per period and phase."""
    sc = load_scenario(name)
    sc = replace(sc, duration_s=min(sc.duration_s, seconds))
    c0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        m = simulate(sc, seed, particles=particles, out_dir=tmp, rrd=True, write=False).metrics
    elapsed = time.perf_counter() - c0
    phases = dict(m["phase_wall_s"])
    wall = m["wall_time_s"]
    phases["other"] = wall - sum(phases[k] for k in PHASES)
    periods = max(1, round(m["sim_time_s"] / sc.predictor.period_s))
    pl = m["planner"]
    return {"scenario": name, "uavs": len(sc.uavs), "particles": particles, "sim_s": m["sim_time_s"],
            "wall_s": wall, "process_s": elapsed, "periods": periods, "period_s": sc.predictor.period_s,
            "period_ms": 1e3 * wall / periods, "phase_ms": {k: 1e3 * phases[k] / periods for k in SPLIT},
            "realtime": m["sim_time_s"] / wall, "planner_calls": pl["calls"], "planner_p95_ms": pl["p95_ms"],
            "budget_reached": pl["budget_reached"], "max_time_ms": 1e3 * sc.planner.max_time_s,
            "status": m["status"], "infeasible_periods": m["infeasible_periods"]}


def plot(rows: list[dict], path: Path) -> Path:
    """Stacked wall ms per period by phase (left) and ms per UAV and period by phase (right)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.8))
    x = range(len(rows))
    bottom = [0.0] * len(rows)
    for ph in SPLIT:
        h = [r["phase_ms"][ph] for r in rows]
        ax.bar(x, h, bottom=bottom, color=COLOURS[ph], label=ph, width=0.6)
        bottom = [b + v for b, v in zip(bottom, h)]
    ax.axhline(1e3 * rows[0]["period_s"], color="k", ls="--", lw=1, label="real time (the period)")
    ax.set_xticks(list(x), [f"{r['uavs']}\n{r['scenario']}" for r in rows])
    ax.set_ylabel("wall time per planning period (ms)")
    ax.set_title(f"Closed loop, {rows[0]['particles']} particles per UAV, recording on")
    ax.legend(fontsize=8, loc="upper left")
    n = [r["uavs"] for r in rows]
    for ph in SPLIT:
        per_uav = [max(r["phase_ms"][ph] / r["uavs"], 1e-3) for r in rows]
        bx.loglog(n, per_uav, "o-", color=COLOURS[ph], label=ph)
    bx.legend(fontsize=8, loc="upper right")
    bx.set_xticks(n, [str(v) for v in n])
    bx.xaxis.set_minor_formatter(NullFormatter())
    bx.set_xlabel("UAVs")
    bx.set_ylabel("wall ms per UAV per period")
    bx.set_title("Per UAV: flat = linear in the fleet")
    bx.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=40.0, help="simulated seconds flown per scenario")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--particles", type=int, default=1000, help="particles per UAV")
    ap.add_argument("--scenarios", nargs="+", default=list(FLEETS))
    ap.add_argument("--figure", type=Path, default=DEFAULT_FIGURE)
    args = ap.parse_args()
    rows = []
    for name in args.scenarios:
        rows.append(measure(name, args.seconds, args.seed, args.particles))
        r = rows[-1]
        print(f"{name:<16}{r['uavs']:>4} UAVs  {r['sim_s']:>5.0f} s flown in {r['wall_s']:>7.1f} s "
              f"({r['realtime']:.1f}x real time), {r['period_ms']:>7.0f} ms per period  "
              + "  ".join(f"{k} {r['phase_ms'][k]:.0f}" for k in SPLIT)
              + f"  planner p95 {r['planner_p95_ms']:.0f} ms ({r['budget_reached']} at budget)  {r['status']}",
              flush=True)
    print(f"figure: {plot(rows, args.figure)}")
    by_name = {r["scenario"]: r for r in rows}
    out = {"seconds": args.seconds, "seed": args.seed, "particles": args.particles,
           "scenarios": {r["scenario"]: {k: (round(v, 2) if isinstance(v, float) else v) for k, v in r.items()
                                         if k not in ("scenario", "phase_ms")}
                         | {"phase_ms": {k: round(v, 1) for k, v in r["phase_ms"].items()}} for r in rows}}
    for key, name in (("lanes32_realtime", "lanes_32"), ("lanes64_realtime", "lanes_64")):
        if name in by_name:
            out[key] = round(by_name[name]["realtime"], 2)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
