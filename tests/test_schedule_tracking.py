"""The plan as a 4-D trajectory (s_plan(t)) and the schedule-tracking speed law."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from testbed.plan.kinematics import profile_times
from testbed.profile import SpeedProfile
from testbed.schedule_tracking import PlannedSchedule, TrackingGains, tracking_command, tracking_command_scalar


def test_constant_profile_is_a_straight_line_in_time():
    sch = PlannedSchedule.issue(SpeedProfile.constant(20.0), t0_s=5.0, s0_m=100.0, wind_along_mps=-2.0)
    np.testing.assert_allclose(sch.s_at([5.0, 6.0, 15.0]), [100.0, 118.0, 280.0])
    assert float(sch.s_at(0.0)) == 100.0  # before it was issued: where it was issued


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(15.0, 40.0), min_size=2, max_size=6), st.floats(0.0, 400.0), st.floats(-5.0, 5.0))
def test_s_plan_inverts_the_planners_exact_times(speeds, s0, wind):
    knots = np.linspace(0.0, 1000.0, len(speeds))
    prof = SpeedProfile(knots, np.array(speeds))
    s_query = np.linspace(s0, 1500.0, 40)
    t = 3.0 + profile_times(prof, s0, s_query, wind)
    sch = PlannedSchedule.issue(prof, 3.0, s0, wind)
    np.testing.assert_allclose(sch.s_at(t), s_query, rtol=0, atol=1e-6)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(15.0, 40.0), min_size=1, max_size=6), st.floats(0.0, 400.0), st.floats(-5.0, 5.0),
       st.lists(st.floats(-10.0, 200.0), min_size=1, max_size=20))
def test_the_truths_scalar_schedule_is_the_array_one_bit_for_bit(speeds, s0, wind, times):
    """The truth loop's `s_at_scalar` (one time) returns exactly `s_at`'s value: before the issue
    time, on curved and constant segments, and past the last knot."""
    prof = SpeedProfile(np.linspace(0.0, 1000.0, len(speeds)), np.array(speeds))
    sch = PlannedSchedule.issue(prof, 3.0, s0, wind)
    assert [sch.s_at_scalar(t) for t in times] == sch.s_at(np.array(times)).tolist()


@settings(max_examples=200, deadline=None)
@given(st.floats(10.0, 45.0), st.floats(-300.0, 300.0), st.floats(0.0, 1.0), st.floats(0.0, 8.0),
       st.one_of(st.none(), st.floats(10.0, 45.0)), st.sampled_from([2.0, 0.5, float("inf")]))
def test_the_truths_scalar_law_is_the_array_law_bit_for_bit(v_prof, lag, gain, dv_max, v_prev, a_max):
    """The truth's autopilot's `tracking_command_scalar` equals `tracking_command` (the function the
    particles' law is tested against) to the last bit, limits and rate limit included."""
    g = TrackingGains(gain_per_s=gain, max_correction_mps=dv_max)
    args = (v_prof, 500.0 + lag, 500.0, g, 15.0, 40.0)
    kw = dict(v_prev_mps=v_prev, a_max_mps2=a_max, dt_s=0.1)
    assert tracking_command_scalar(*args, **kw) == float(tracking_command(*args, **kw))


def test_law_corrects_the_lag_within_its_limits():
    g = TrackingGains(gain_per_s=0.2, max_correction_mps=3.0)
    # 10 m behind: +2 m/s; 100 m behind: the correction limit; 100 m ahead: -3 m/s
    v = tracking_command(np.array([20.0, 20.0, 20.0]), np.array([110.0, 200.0, 0.0]), np.array([100.0, 100.0, 100.0]),
                         g, 15.0, 40.0)
    np.testing.assert_allclose(v, [22.0, 23.0, 17.0])
    # clipped to the speed limits, and rate-limited from the previous command
    assert float(tracking_command(39.0, 200.0, 100.0, g, 15.0, 40.0)) == 40.0
    assert float(tracking_command(20.0, 200.0, 100.0, g, 15.0, 40.0, v_prev_mps=20.0, a_max_mps2=2.0,
                                  dt_s=0.2)) == 20.4


def test_zero_gain_is_the_drafts_speed_hold():
    v = tracking_command(np.array([18.0, 25.0]), np.array([0.0, 900.0]), np.array([500.0, 100.0]),
                         TrackingGains(), 15.0, 40.0)
    np.testing.assert_array_equal(v, [18.0, 25.0])


def test_float32_in_float32_out():
    v = tracking_command(np.float32(20.0), np.float32(110.0), np.array([100.0], np.float32),
                         TrackingGains(0.2, 3.0), 15.0, 40.0)
    assert v.dtype == np.float32 and float(v[0]) == 22.0


def _pushed_off_schedule(tracking: str, push_m: float = 15.0):
    """crossing_two in calm air; at 10 s UAV A's schedule is moved push_m ahead of it (as a gust
    that held it back would leave it). Returns (time since the push (s), lag (m), track, uav,
    planner config)."""
    import dataclasses

    from testbed.scenario import load_scenario
    from testbed.sim.fleet import Fleet

    sc = load_scenario("crossing_two")
    sc = dataclasses.replace(sc, environment=dataclasses.replace(sc.environment, turbulence="none"),
                             planner=dataclasses.replace(sc.planner, tracking=tracking))
    fleet = Fleet(sc, 0)
    fleet.run_until(10.0)
    uav = sc.uavs[0]
    t0 = fleet.t_s
    fleet.set_profile(uav.id, fleet.profiles[uav.id], t0, fleet.tracks[uav.id].s[-1] + push_m)
    fleet.run_until(t0 + 30.0)
    tr = fleet.tracks[uav.id].arrays()
    k = tr["t"] >= t0
    return tr["t"][k] - t0, tr["s_plan"][k] - tr["s"][k], {n: a[k] for n, a in tr.items()}, uav, sc.planner


def test_a_uav_pushed_off_its_schedule_returns_within_the_time_constant_and_its_limits():
    t, lag, tr, uav, config = _pushed_off_schedule("schedule")
    tau = 1.0 / config.tracking_gain_per_s
    lag0 = lag[0]
    assert lag0 > 8.0
    at = lambda s: lag[np.searchsorted(t, s)]  # noqa: E731
    assert abs(at(tau)) < 0.45 * lag0, (lag0, at(tau))  # about 1/e after one time constant
    assert abs(at(3 * tau)) < 0.1 * lag0, (lag0, at(3 * tau))
    rate = np.abs(np.diff(tr["airspeed_cmd"])) / np.diff(t)
    assert rate.max() <= uav.max_accel_mps2 * (1 + 1e-9)
    assert uav.min_speed_mps - 0.5 <= tr["airspeed"].min() and tr["airspeed"].max() <= uav.max_speed_mps + 0.5


def test_speed_hold_does_not_return_to_the_schedule():
    t, lag, _, _, _ = _pushed_off_schedule("speed")
    assert lag[-1] > 0.8 * lag[0]
