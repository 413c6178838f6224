"""Separation regression: closed loop in moderate turbulence, in the JSBSim truth.

For every library scenario that speed can solve (SOLVABLE), seeds 0-4 at its own particle count:
the run's status must be "ok" (a run whose planner had no answer for an imminent collision is
"infeasible" and fails), and no pair may ever come closer than the scenario's minimum. Seed 0 of
each runs in CI (but NOT_YET's, see there); seeds 1-4 are marked `all_seeds` (`python -m pytest -q
--all-seeds`). These tests can fail: the unavoided flight (the same truth as `testbed run
--no-avoidance`) loses separation on some of seeds 0-9 of every one of them. `head_on` cannot be
solved by speed changes: it must be reported infeasible, never ok. A scenario of NOT_YET is a
strict xfail (the goal is not met yet, said in its reason). The planner's time budget is lifted to
BUDGET_S (a result must not depend on the machine's load), except for NOT_YET's scenarios (see
there).

The same runs check the planner's claim in the particle model (the property of issue 12): in every
planning period whose profiles come from an "ok" answer of the period before, the prediction
under those profiles (the particles the loop itself propagates) keeps every pair of particles of
two UAVs at least `minimum_m` apart over the whole horizon, in at least 95 % of the pairs.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from testbed.predict.prediction import ARRIVED_TOL_M
from testbed.run.loop import run, simulate
from testbed.run.metrics import all_pairs
from testbed.run.tracking import GpsNavigation
from testbed.scenario import load_scenario
from testbed.sim.fleet import Fleet

SCAN = 10  # seeds scanned for an unavoided loss of separation
SEEDS = range(5)
SOLVABLE = ("paper_three_uav", "crossing_two", "noncoop_intruder", "ring_4", "ring_8", "overtake", "lanes_8")
STATED_P = 0.95
"""The probability at which the planner's answer claims separation (docs/detector.md 2b)."""
PERIOD_TOL = 0.15
"""One period's fraction of particle pairs closer than the minimum may reach this before the test
fails (with 100 pairs a true 5 % exceeds it with probability below 1e-3: binomial tail)."""


BUDGET_S = 60.0
"""The planner's time budget in these runs (the scenarios' own is 2 s): a result that depends on
the machine's speed and load cannot be a regression test (tests/test_golden.py does the same)."""


def moderate(name: str, lifted: bool = True):
    """The library scenario in moderate turbulence, its planner budget lifted to BUDGET_S (False:
    the scenario's own)."""
    sc = load_scenario(name)
    planner = dataclasses.replace(sc.planner, max_time_s=BUDGET_S) if lifted else sc.planner
    return dataclasses.replace(sc, environment=dataclasses.replace(sc.environment, turbulence="moderate"),
                               planner=planner)


def unavoided_min_separation(sc, seed: int) -> float:
    """The truth alone, with the GPS navigation its schedule-tracking law runs on (`testbed fly`)."""
    fleet = Fleet(sc, seed)
    navigation = GpsNavigation(sc, fleet, seed)
    while fleet.t_s < sc.duration_s - 1e-9 and not fleet.finished:
        navigation.measure()
        fleet.step()
    tracks = {uid: tr.arrays() for uid, tr in fleet.tracks.items()}
    return min(p.min_m for p in all_pairs(tracks))


def _close_fraction(pa, pb, minimum_m: float) -> float:
    """Of the particle pairs (i-th of a with i-th of b), the fraction that come closer than
    minimum_m at some common sample time while both are flying (the two filters are independent;
    a particle at its path's end has arrived and left the airspace, as its UAV does)."""
    t = np.intersect1d(pa.t, pb.t)
    if t.size == 0:
        return 0.0
    ia, ib = np.searchsorted(pa.t, t), np.searchsorted(pb.t, t)
    n = min(pa.particles.shape[1], pb.particles.shape[1])
    xa, xb = pa.particles[ia, :n].astype(float), pb.particles[ib, :n].astype(float)
    flying = ((pa.s_particles[ia][:, ::pa.stride][:, :n] < pa.path_m - ARRIVED_TOL_M)
              & (pb.s_particles[ib][:, ::pb.stride][:, :n] < pb.path_m - ARRIVED_TOL_M))
    d = np.where(flying, np.linalg.norm(xa - xb, axis=2), np.inf)
    return float(np.mean(d.min(axis=0) < minimum_m))


def _fly_checked(name: str, seed: int, tmp_path) -> tuple[dict, list[float]]:
    """One closed-loop run; (its metrics, the close fraction of every UAV pair in every period
    flown under an "ok" answer of the period before)."""
    sc = moderate(name, lifted=name not in NOT_YET)
    periods: list[tuple[float, dict]] = []
    m = run(sc, seed, out_dir=tmp_path, rrd=False, write=False,
            observe=lambda t, preds: periods.append((t, preds)))
    answers = sorted((e["t_s"], e["status"]) for e in m["plan_events"])
    fractions = []
    for t, preds in periods:
        before = [st for ts, st in answers if ts < t - 1e-9]
        if not before or before[-1] != "ok":
            continue
        ids = sorted(preds)
        fractions += [_close_fraction(preds[a], preds[b], sc.separation.minimum_m)
                      for i, a in enumerate(ids) for b in ids[i + 1:]]
    return m, fractions


@pytest.mark.parametrize("name", SOLVABLE)
def test_the_unavoided_flight_loses_separation(name):
    sc = moderate(name)
    lost = []
    for s in range(SCAN):  # stops at the second loss: the claim is "at least two of SCAN seeds"
        if unavoided_min_separation(sc, s) < sc.separation.minimum_m:
            lost.append(s)
            if len(lost) == 2:
                break
    assert len(lost) >= 2, f"{name}: the unavoided flight lost separation on only {lost} of {SCAN} seeds"


NOT_YET = {"ring_8": "issue 12 goal not met: ring_8 answers 'infeasible' in nearly every period (no order of its "
                     "8-vehicle zone fits at 95 %) and its best-effort plans keep separation only when the "
                     "machine leaves them their budget (docs/monte_carlo.md)"}
"""Solvable scenarios the planner does not solve yet: strict xfail, so a fix shows up as a failure.
They fly with the scenario's own planner budget: with BUDGET_S a ring_8 period spends 10-60 s in
searches that end "infeasible" (the status the xfail expects whatever the budget), 50 periods.
Every seed of them is `all_seeds`, seed 0 too: ring_8's run takes about 2 min with the best effort
(docs/planner.md), an eighth of the CI budget, to confirm a known failure; CI still flies ring_8
unavoided (test_the_unavoided_flight_loses_separation) and benchmarks/separation.py measures it."""


def _case(name: str, seed: int):
    marks = [] if seed == 0 and name not in NOT_YET else [pytest.mark.all_seeds]
    if name in NOT_YET:
        marks.append(pytest.mark.xfail(strict=True, reason=NOT_YET[name]))
    return pytest.param(name, seed, marks=marks, id=f"{name}-s{seed}")


@pytest.mark.slow
@pytest.mark.parametrize("name,seed", [_case(n, s) for n in SOLVABLE for s in SEEDS])
def test_avoidance_keeps_separation_and_answers_ok(name, seed, tmp_path):
    m, fractions = _fly_checked(name, seed, tmp_path)
    threshold = moderate(name).separation.minimum_m
    assert m["error"] is None, m["error"]
    assert m["status"] == "ok", f"{name} seed {seed}: status {m['status']}; events {m['plan_events'][:5]}"
    assert m["los_events"] == 0 and m["min_separation_m"] >= threshold, (
        f"{name} seed {seed}: min separation {m['min_separation_m']} m < {threshold} m")
    assert all(u["arrival_s"] is not None for u in m["uavs"]), f"{name} seed {seed}: a UAV did not arrive"
    if fractions:
        assert max(fractions) <= PERIOD_TOL, f"{name} seed {seed}: a period's close fraction {max(fractions):.2f}"
        assert float(np.mean(fractions)) <= 1.0 - STATED_P


CIRCLE_HEAD_ON = (("R0", "R4"), ("R1", "R5"), ("R2", "R6"), ("R3", "R7"))
"""circle_8's head-on pairs: opposite UAVs on one line (scenarios/circle_8.toml)."""


@pytest.mark.slow
@pytest.mark.all_seeds
@pytest.mark.parametrize("seed", SEEDS)
def test_a_circle_with_head_on_pairs_loses_only_those(seed, tmp_path):
    """Degrading gracefully (issue 12): in circle_8 speed cannot separate the four head-on pairs,
    so the run is "infeasible" and the planner says which pairs it left out, but every other pair
    (crossing at 45, 90 or 135 degrees) keeps the minimum. Budget lifted as above: about 4 min a
    seed, hence `all_seeds` for every seed (seeds 0-9 at the scenario's own 2 s budget,
    docs/monte_carlo.md)."""
    sc = moderate("circle_8")
    out = simulate(sc, seed, out_dir=tmp_path, rrd=False, write=False)
    assert out.metrics["status"] == "infeasible"
    named = " ".join(text for _, text, _ in out.log.events)
    assert all(f"{a}-{b}" in named for a, b in CIRCLE_HEAD_ON), "the head-on pairs are not named"
    crossing = {(p.a, p.b): p.min_m for p in all_pairs(out.tracks) if (p.a, p.b) not in CIRCLE_HEAD_ON}
    assert len(crossing) == 24
    lost = {k: round(v, 1) for k, v in crossing.items() if v < sc.separation.minimum_m}
    assert not lost, f"circle_8 seed {seed}: crossing pairs below {sc.separation.minimum_m} m: {lost}"


def test_no_avoidance_flies_the_same_truth_and_loses_separation(tmp_path):
    sc = moderate("crossing_two")
    seed = next(s for s in range(SCAN) if unavoided_min_separation(sc, s) < sc.separation.minimum_m)
    m = run(sc, seed, avoidance=False, out_dir=tmp_path, rrd=False, write=False)
    assert m["avoidance"] is False and m["resolver"] == "none"
    assert m["status"] == "los" and m["los_events"] >= 1
    assert m["planner"]["calls"] == 0
    assert m["min_separation_m"] == pytest.approx(unavoided_min_separation(sc, seed), abs=1e-3)
    assert m["first_collision_predicted_s"] is not None  # prediction and detection still ran


@pytest.mark.parametrize("seed", [0, 1])
def test_head_on_is_reported_infeasible_never_ok(seed, tmp_path):
    sc = moderate("head_on")
    m = run(sc, seed, out_dir=tmp_path, rrd=False, write=False)
    assert m["status"] == "infeasible"
    assert m["infeasible_periods"] >= 1
    assert all(e["status"] != "ok" for e in m["plan_events"])


def test_same_seed_same_run(tmp_path):
    sc = moderate("crossing_two")
    a = run(sc, 4, out_dir=tmp_path, rrd=False, write=False)
    b = run(sc, 4, out_dir=tmp_path, rrd=False, write=False)
    for m in (a, b):
        for k in ("wall_time_s", "planner", "predictor", "phase_wall_s"):
            m.pop(k)
    assert a == b
