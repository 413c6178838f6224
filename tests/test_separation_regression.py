"""Separation regression: closed loop in moderate turbulence, in the JSBSim truth.

For every library scenario with a solvable conflict: among seeds 0..SCAN-1 the unavoided flight
(the same truth as `testbed run --no-avoidance`) must lose separation on some seeds, so these
tests can fail; on those seeds, with avoidance, no pair ever comes closer than the scenario's
minimum. `head_on` cannot be solved by speed changes: it must be reported infeasible, never ok.
`overtake` (in-trail on one path): the draft's conflict zone of two vehicles on one path is the
whole shared path, and "one vehicle at a time in a zone" cannot express in-trail spacing
(docs/detector.md); the planner orders such a pair piece by piece (testbed/plan/pieces.py), so
the run must be "ok" with no loss (tests/test_in_trail.py flies seed 0), and it must never claim
"ok" while separation is lost.
"""

from __future__ import annotations

import dataclasses

import pytest

from testbed.run.loop import run
from testbed.run.metrics import all_pairs
from testbed.run.tracking import GpsNavigation
from testbed.scenario import load_scenario
from testbed.sim.fleet import Fleet

SCAN = 10  # seeds scanned for an unavoided loss of separation
CHECKED = 3  # of those, how many are flown closed loop with avoidance
PARTICLES = 1000  # the scenarios' own count: with 200 the 95 % radius is biased narrow (docs/predictor.md)
SOLVABLE = ("paper_three_uav", "crossing_two", "noncoop_intruder", "ring_4")


def moderate(name: str):
    sc = load_scenario(name)
    return dataclasses.replace(sc, environment=dataclasses.replace(sc.environment, turbulence="moderate"))


def unavoided_min_separation(sc, seed: int) -> float:
    """The truth alone, with the GPS navigation its schedule-tracking law runs on (`testbed fly`)."""
    fleet = Fleet(sc, seed)
    navigation = GpsNavigation(sc, fleet, seed)
    while fleet.t_s < sc.duration_s - 1e-9 and not fleet.finished:
        navigation.measure()
        fleet.step()
    tracks = {uid: tr.arrays() for uid, tr in fleet.tracks.items()}
    return min(p.min_m for p in all_pairs(tracks))


@pytest.mark.parametrize("name", SOLVABLE)
def test_avoidance_keeps_the_separation_the_unavoided_flight_loses(name, tmp_path):
    sc = moderate(name)
    threshold = sc.separation.minimum_m
    lost = [s for s in range(SCAN) if unavoided_min_separation(sc, s) < threshold]
    assert len(lost) >= 2, f"{name}: the unavoided flight lost separation on only {lost} of {SCAN} seeds"
    for seed in lost[:CHECKED]:
        m = run(sc, seed, particles=PARTICLES, out_dir=tmp_path, rrd=False, write=False)
        assert m["error"] is None, m["error"]
        assert m["los_events"] == 0 and m["min_separation_m"] >= threshold, (
            f"{name} seed {seed}: min separation {m['min_separation_m']} m < {threshold} m with avoidance")
        assert m["status"] in ("ok", "infeasible")
        assert m["planner"]["calls"] >= 1
        assert all(u["arrival_s"] is not None for u in m["uavs"]), f"{name} seed {seed}: a UAV did not arrive"


def test_no_avoidance_flies_the_same_truth_and_loses_separation(tmp_path):
    sc = moderate("crossing_two")
    seed = next(s for s in range(SCAN) if unavoided_min_separation(sc, s) < sc.separation.minimum_m)
    m = run(sc, seed, avoidance=False, particles=PARTICLES, out_dir=tmp_path, rrd=False, write=False)
    assert m["avoidance"] is False and m["resolver"] == "none"
    assert m["status"] == "los" and m["los_events"] >= 1
    assert m["planner"]["calls"] == 0
    assert m["min_separation_m"] == pytest.approx(unavoided_min_separation(sc, seed), abs=1e-3)
    assert m["first_collision_predicted_s"] is not None  # prediction and detection still ran


@pytest.mark.parametrize("seed", [0, 1])
def test_head_on_is_reported_infeasible_never_ok(seed, tmp_path):
    sc = moderate("head_on")
    m = run(sc, seed, particles=PARTICLES, out_dir=tmp_path, rrd=False, write=False)
    assert m["status"] == "infeasible"
    assert m["infeasible_periods"] >= 1
    assert all(e["status"] != "ok" for e in m["plan_events"])


def test_in_trail_conflict_never_claims_ok_while_separation_is_lost(tmp_path):
    # The draft's zone of two vehicles on one path is the whole shared path; the pieces of an
    # in-trail pair (testbed/plan/pieces.py) make it solvable: status ok, no loss (stricter than
    # before, when "infeasible" was accepted as long as no "ok" came before a loss).
    sc = moderate("overtake")
    m = run(sc, 2, particles=PARTICLES, out_dir=tmp_path, rrd=False, write=False)
    assert m["status"] == "ok"
    assert m["los_events"] == 0 and m["min_separation_m"] >= sc.separation.minimum_m
    assert any(e["status"] == "ok" for e in m["plan_events"])


def test_same_seed_same_run(tmp_path):
    sc = moderate("crossing_two")
    a = run(sc, 4, particles=PARTICLES, out_dir=tmp_path, rrd=False, write=False)
    b = run(sc, 4, particles=PARTICLES, out_dir=tmp_path, rrd=False, write=False)
    for m in (a, b):
        for k in ("wall_time_s", "planner", "predictor", "phase_wall_s"):
            m.pop(k)
    assert a == b
