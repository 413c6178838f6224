"""Tests of the loop's best effort after an "infeasible" answer (testbed/run/best_effort.py):
plan again on narrower spreads, never giving up what the full spreads resolved."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from testbed.contracts import Trajectory
from testbed.plan.planner import plan
from testbed.profile import SpeedProfile
from testbed.run.best_effort import (BEST_EFFORT_MARGIN_S, BEST_EFFORT_SCALES, best_effort, keeps_resolved,
                                     narrowed)
from tests.test_plan import CFG, exact_order_violations, straight_encounter

# Two UAVs crossing at right angles, both at the crossing at 20 s, in a 16-24 m/s band: with
# 30 m spreads no order fits the band (measured: up to 20 m one does), with half of them one does.
CROSS = [dict(id="A", start=(-400, 0), goal=(400, 0), v=20.0, v_min=16.0, v_max=24.0, a_max=2.0),
         dict(id="B", start=(0, -400), goal=(0, 400), v=20.0, v_min=16.0, v_max=24.0, a_max=2.0)]
WIDE_M = 30.0


def crossing(spread_m):
    return straight_encounter(CROSS, horizon_s=40.0, spread_m=spread_m)


def nominal(states):
    return {v: SpeedProfile.constant(st.v_mps) for v, st in states.items()}


def test_narrowed_scales_both_spreads_and_nothing_else():
    t = np.arange(3.0)
    tr = Trajectory("A", t, np.zeros((3, 3)), t * 10.0, np.full(3, 8.0), 15.0, 30.0, along_m=np.full(3, 20.0))
    n = narrowed(tr, 0.5)
    assert np.array_equal(n.spread_m, np.full(3, 4.0)) and np.array_equal(n.along_m, np.full(3, 10.0))
    assert n.pos is tr.pos and n.s is tr.s and n.t is tr.t
    assert narrowed(replace(tr, along_m=None), 0.0).along_m is None


def test_an_infeasible_crossing_is_flown_at_the_scale_that_orders_it():
    det, st = crossing(WIDE_M)
    current = nominal(st)
    full = plan(det, st, 0.0, CFG, current=current)
    assert full.status == "infeasible"
    calls = []

    def redetect(scale, margin_s):
        calls.append((scale, margin_s))
        return crossing(WIDE_M * scale)[0]

    out = best_effort(full, det, redetect, st, 0.0, CFG, current, None)
    assert out.status == "infeasible"  # nothing is claimed at the stated probability
    assert "best effort, flown: at 0.5 x the spreads" in out.message
    margin = max(CFG.margin_s, BEST_EFFORT_MARGIN_S)
    assert calls == [(BEST_EFFORT_SCALES[0], margin)]
    # the flown profiles order the pair on the narrower detection, with the best effort's margin
    narrow_ok = plan(crossing(WIDE_M * 0.5)[0], st, 0.0, replace(CFG, margin_s=margin), current=current)
    assert narrow_ok.status == "ok"
    res = replace(narrow_ok, profiles=out.profiles)
    assert exact_order_violations(crossing(WIDE_M * 0.5)[0], st, res, margin) == []


def test_no_scale_that_orders_it_leaves_the_fallback():
    # head-on on a shared line: no speed profile separates them at any spread
    specs = [dict(id="A", start=(-400, 0), goal=(400, 0), v=20.0), dict(id="B", start=(400, 0), goal=(-400, 0), v=20.0)]
    det, st = straight_encounter(specs, horizon_s=40.0, spread_m=20.0)
    full = plan(det, st, 0.0, CFG, current=nominal(st))
    assert full.status == "infeasible"
    out = best_effort(full, det, lambda s, m: straight_encounter(specs, horizon_s=40.0, spread_m=20.0 * s)[0],
                      st, 0.0, CFG, nominal(st), None)
    assert out is full


def test_the_scales_are_tried_in_turn_down_to_the_means():
    det, st = crossing(2 * WIDE_M)  # half of it is still too wide: only the means order it
    full = plan(det, st, 0.0, CFG, current=nominal(st))
    calls = []

    def redetect(scale, margin_s):
        calls.append(scale)
        return crossing(2 * WIDE_M * scale)[0]

    out = best_effort(full, det, redetect, st, 0.0, CFG, nominal(st), None)
    assert calls == list(BEST_EFFORT_SCALES) == [0.5, 0.0]
    assert "best effort, flown: at 0 x the spreads" in out.message and out.status == "infeasible"


def test_a_zone_resolved_at_95_percent_is_never_given_up():
    det, st = crossing(10.0)
    ok = plan(det, st, 0.0, CFG, current=nominal(st))
    assert ok.status == "ok" and ok.orders_verified
    assert keeps_resolved(ok, det, st, 0.0, CFG, ok.profiles)
    # the nominal speeds fly both into the crossing together: they break the resolved zone
    assert not keeps_resolved(ok, det, st, 0.0, CFG, nominal(st))
    # the fallback's orders are only aims: nothing to keep
    assert keeps_resolved(replace(ok, orders_verified=False), det, st, 0.0, CFG, nominal(st))


def test_an_answer_that_leaves_out_only_head_on_pairs_is_flown_as_it_is():
    specs = [dict(id="A", start=(-600, 0), goal=(600, 0), v=20.0), dict(id="B", start=(600, 0), goal=(-600, 0), v=20.0),
             dict(id="C", start=(0, -600), goal=(0, 600), v=20.0)]
    det, st = straight_encounter(specs, horizon_s=40.0)
    full = plan(det, st, 0.0, CFG, current=nominal(st))
    assert full.left_out == (("A", "B"),)
    called = []
    assert best_effort(full, det, lambda s, m: called.append(s), st, 0.0, CFG, nominal(st), None) is full
    assert called == []
    # its own profiles keep what it resolved (the head-on pair left out of the check)
    assert keeps_resolved(full, det, st, 0.0, CFG, full.profiles)
    assert not keeps_resolved(full, det, st, 0.0, CFG, nominal(st))


def test_the_plans_on_narrowed_spreads_keep_a_margin_when_the_scenario_has_none():
    # at 95 % the joint along-track buffer is the margin; a best effort gives it up, so its
    # detections and plans keep BEST_EFFORT_MARGIN_S between two UAVs' ranges
    cfg = replace(CFG, margin_s=0.0)
    det, st = crossing(2 * WIDE_M)
    full = plan(det, st, 0.0, cfg, current=nominal(st))
    assert full.status == "infeasible"
    margins = []

    def redetect(scale, margin_s):
        margins.append(margin_s)
        return crossing(2 * WIDE_M * scale)[0]

    out = best_effort(full, det, redetect, st, 0.0, cfg, nominal(st), None)
    assert margins and set(margins) == {BEST_EFFORT_MARGIN_S} and BEST_EFFORT_MARGIN_S > 0
    scale = BEST_EFFORT_SCALES[len(margins) - 1]
    assert f"best effort, flown: at {scale:g} x the spreads" in out.message
    narrow = crossing(2 * WIDE_M * scale)[0]
    ordered = plan(narrow, st, 0.0, replace(cfg, margin_s=BEST_EFFORT_MARGIN_S), current=nominal(st))
    assert ordered.status == "ok" and ordered.orders
    res = replace(ordered, profiles=out.profiles)
    assert exact_order_violations(narrow, st, res, BEST_EFFORT_MARGIN_S) == []
