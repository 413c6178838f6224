"""Golden closed-loop results: a change of behaviour must update tests/golden/closed_loop.json on
purpose, with the reason in the commit.

Each case flies one library scenario at its own particle count (no recording) and compares, to
the last digit, the smallest true separation of every pair, the run's status, every UAV's arrival
time, the planner's call and replan counts and the status of every planner call. The planner's
time budget is lifted to its largest value (60 s, and no call may reach it): a call that reaches
`max_time_s` returns what it found so far, which depends on the machine's speed and load
(docs/planner.md, Budget), and the golden file records the algorithm's results. Regenerate with
`python tests/test_golden.py --update` (only when a behaviour change is intended).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

GOLDEN = Path(__file__).with_name("golden") / "closed_loop.json"
CASES = (("paper_three_uav", 0), ("paper_three_uav", 1), ("paper_three_uav", 2), ("crossing_two", 0),
         ("ring_4", 0), ("noncoop_intruder", 0), ("overtake", 0))
GOLDEN_BUDGET_S = 60.0
"""max_time_s of the golden runs (s): the loader's upper limit."""


def fly(name: str, seed: int) -> dict:
    """The compared figures of one closed-loop run (floats unrounded)."""
    import dataclasses

    from testbed import load_scenario, simulate
    from testbed.run.metrics import all_pairs

    sc = load_scenario(name)
    sc = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, max_time_s=GOLDEN_BUDGET_S))
    out = simulate(sc, seed, rrd=False, write=False)
    m = out.metrics
    pairs = {f"{p.a}-{p.b}": p.min_m for p in all_pairs(out.tracks)}
    return {
        "status": m["status"],
        "min_separation_m": min(pairs.values()),
        "pairs_min_m": pairs,
        "arrival_s": {u["id"]: u["arrival_s"] for u in m["uavs"]},
        "planner_calls": m["planner"]["calls"],
        "replans": m["planner"]["replans"],
        "plan_statuses": [e["status"] for e in m["plan_events"]],
        "budget_reached": m["planner"]["budget_reached"],
    }


@pytest.mark.parametrize("name,seed", CASES, ids=[f"{n}-s{s}" for n, s in CASES])
def test_closed_loop_matches_the_golden_file(name, seed):
    expected = json.loads(GOLDEN.read_text())[f"{name}-s{seed}"]
    assert fly(name, seed) == expected


if __name__ == "__main__":
    if sys.argv[1:] != ["--update"]:
        sys.exit("usage: python tests/test_golden.py --update")
    GOLDEN.write_text(json.dumps({f"{n}-s{s}": fly(n, s) for n, s in CASES}, indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN}")
