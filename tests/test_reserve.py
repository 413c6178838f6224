"""After an "infeasible" answer in the planning band, a plan in the UAVs' whole speed ranges
(testbed/run/reserve.py)."""

from __future__ import annotations

from testbed.plan.types import PlanResult, VehicleState
from testbed.profile import SpeedProfile
from testbed.run.reserve import in_whole_range

BAND = {"A": VehicleState("A", 0.0, 20.0, 16.5, 38.5, 2.0, 20.0, 1000.0)}
WHOLE = {"A": VehicleState("A", 0.0, 20.0, 15.0, 40.0, 2.0, 20.0, 1000.0)}
FLAT = {"A": SpeedProfile.constant(20.0)}


def _answer(status: str, message: str) -> PlanResult:
    return PlanResult(status, FLAT, message=message)  # type: ignore[arg-type]


def test_only_an_infeasible_answer_is_planned_again_and_only_an_ok_one_replaces_it():
    calls = []

    def replan(states):
        calls.append(states)
        return _answer("ok", "resolved")

    ok = _answer("ok", "first")
    assert in_whole_range(ok, BAND, lambda: WHOLE, replan) == (ok, BAND) and not calls
    bad = _answer("infeasible", "B cannot slow down enough")
    res, states = in_whole_range(bad, BAND, lambda: WHOLE, replan)
    assert calls == [WHOLE] and states is WHOLE and res.status == "ok"
    assert "reserve used" in res.message and "B cannot slow down enough" in res.message
    # nothing wider to try (speed hold: the band is the whole range), or no better answer there
    assert in_whole_range(bad, BAND, lambda: BAND, replan) == (bad, BAND)
    assert in_whole_range(bad, BAND, lambda: WHOLE, lambda st: _answer("infeasible", "no")) == (bad, BAND)


def test_crossing_two_seed_84_is_resolved_in_the_whole_range_where_the_band_says_infeasible(flown_with_and_without):
    """crossing_two, seed 84 (planner budget lifted): from t = 18 s no order of the crossing fits
    the planning band (A at its 16.5 m/s floor), and at t = 24 s, the collision then imminent,
    the run would be marked "infeasible"; planned again in the whole range (15-40 m/s) that
    imminent period is "ok" and the run keeps its separation (the earlier periods, not imminent,
    stay counted as infeasible). Without it the same run ends "infeasible". (Seed 8 was this
    case until the QP's close knots were tied, plan/qp_exact.py; it now has no infeasible
    period. Seed 84 is crossing_two's first seed that uses the whole range.) The detector runs on
    whole cubes (`boxes = "cells"`), under which the seed was found: with the path's boxes its
    band holds to the end (seeds 80-87 then need no whole range; no other seed was searched), and
    with the 1 s margin of eq. 14 that was the default then (with the default 0 the band holds)."""
    on, off, sc = flown_with_and_without("crossing_two", 84, "whole_range", boxes="cells", margin_s=1.0)
    assert on["status"] == "ok" and on["reserve_periods"] >= 1
    assert on["min_separation_m"] >= sc.separation.minimum_m
    assert off["status"] == "infeasible" and off["reserve_periods"] == 0
