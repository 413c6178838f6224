"""Tests of the loop's confirmation of a new plan on its own prediction (testbed/run/confirm.py)."""

from __future__ import annotations

import numpy as np

from testbed.plan.types import PlanResult
from testbed.predict.filter import predict_horizon_batch
from testbed.predict.model import ProcessNoise
from testbed.profile import SpeedProfile
from testbed.run.confirm import changed_profiles, confirmed
from tests.test_predict_model import quiet_filter

FLOWN = {"A": SpeedProfile.constant(20.0), "B": SpeedProfile.constant(20.0)}
NEW_A = SpeedProfile(np.array([0.0, 500.0]), np.array([24.0, 24.0]))


def first_ok(**kw) -> PlanResult:
    return PlanResult(status="ok", profiles={"A": NEW_A, "B": FLOWN["B"]}, message="first", **kw)


class Second:
    """A stand-in for the planner's second call: records what it was given, answers `answer`."""

    def __init__(self, answer: PlanResult | None):
        self.answer, self.given = answer, []

    def __call__(self, flown):
        self.given.append(flown)
        return self.answer


def test_only_new_ok_plans_are_planned_again():
    second = Second(None)
    same = PlanResult(status="ok", profiles=dict(FLOWN))
    infeasible = PlanResult(status="infeasible", profiles={"A": NEW_A})
    assert confirmed(same, FLOWN, second) is same
    assert confirmed(infeasible, FLOWN, second) is infeasible
    assert second.given == []
    assert changed_profiles(first_ok(), FLOWN) == {"A": NEW_A}


def test_the_second_answer_is_planned_on_the_new_profiles_and_flown_when_ok():
    b_slower = SpeedProfile.constant(18.0)
    second = Second(PlanResult(status="ok", profiles={"B": b_slower}, message="second"))
    out = confirmed(first_ok(), FLOWN, second)
    assert second.given == [{"A": NEW_A, "B": FLOWN["B"]}]
    # B re-planned; A keeps the first plan's profile it was predicted under
    assert out.message == "second" and out.profiles == {"A": NEW_A, "B": b_slower}


def test_a_plan_that_fails_on_its_own_prediction_is_flown_and_says_so():
    first = first_ok()
    out = confirmed(first, FLOWN, Second(PlanResult(status="infeasible", profiles={}, message="no order")))
    assert out.status == "ok" and out.profiles == first.profiles
    assert "not confirmed on its own prediction (infeasible: no order)" in out.message
    clear = confirmed(first, FLOWN, Second(PlanResult(status="clear", profiles={})))
    assert clear is first


def test_a_what_if_prediction_leaves_the_filters_streams_alone():
    """`predict_horizon_batch(..., rngs=)`: the what-if draws from its own Generators, so the
    filter's next prediction is the one it would have made without it."""
    noise = ProcessNoise(gust_sigma=1.5, gust_tau=5.0)

    def filt():
        f = quiet_filter([[0, 0, 100], [0, 3000, 100]], m=200, noise=noise, seed=3)
        f.initialize([0.0, 0.0, 100.0], [0.0, 20.0, 0.0])
        return f

    plain, probed = filt(), filt()
    predict_horizon_batch([probed], 10.0, 1.0, [NEW_A], rngs=[np.random.default_rng(9)])
    a = predict_horizon_batch([plain], 10.0, 1.0)[0]
    b = predict_horizon_batch([probed], 10.0, 1.0)[0]
    assert np.array_equal(a.mean, b.mean) and np.array_equal(a.along_q_m, b.along_q_m)
    c = predict_horizon_batch([filt()], 10.0, 1.0, rngs=[np.random.default_rng(9)])[0]
    assert not np.array_equal(c.mean, a.mean)  # the Generator passed is the one drawn from


def test_the_draft_flies_its_plans_as_found():
    from testbed.run.draft import as_draft
    from testbed.scenario import load_scenario

    sc = load_scenario("crossing_two")
    assert sc.planner.confirm and not as_draft(sc).planner.confirm


def test_a_plan_made_on_its_own_prediction_holds_where_the_first_one_is_replanned(flown_with_and_without):
    """crossing_two, seed 0 (planner budget lifted, so the machine's speed does not matter), the
    detector on whole cubes (`boxes = "cells"`: the seed was found under them; with the path's
    boxes the first plan of this seed already holds either way) and the 1 s margin of eq. 14 that
    was the default then: without the confirmation the
    loop plans again and again, each new plan failing on the next prediction, the one made under
    it (7 periods since the pair's joint spread, 3 before); with it, the second answer of the
    first period (planned on the prediction under the first answer) holds far longer (2 periods;
    1 before)."""
    on, off, sc = flown_with_and_without("crossing_two", 0, "confirm", boxes="cells", margin_s=1.0)
    assert on["status"] == off["status"] == "ok"
    assert on["confirm_replans"] >= 1 and off["confirm_replans"] == 0
    assert 2 * on["planner"]["calls"] < off["planner"]["calls"]
    assert on["min_separation_m"] >= sc.separation.minimum_m
