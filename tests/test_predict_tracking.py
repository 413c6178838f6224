"""The schedule-tracking law in the particles, and the prediction's spreads split by direction."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from testbed.guidance import path_geometry
from testbed.predict.filter import ParticleFilter, predict_horizon_batch
from testbed.predict.model import ModelParams, ParticleState, ProcessNoise
from testbed.predict.prediction import direction_quantiles, leg_normals, order_index, pair_share_quantile
from testbed.predict.propagate import PROFILE_DS_M, FleetPropagator
from testbed.profile import SpeedProfile
from testbed.schedule_tracking import PlannedSchedule, TrackingGains, tracking_command

NORTH = np.array([[0.0, 0.0, 100.0], [0.0, 5000.0, 100.0]])
TURN = np.array([[-500.0, 0.0, 100.0], [0.0, 0.0, 100.0], [0.0, 600.0, 120.0]])
GAINS = TrackingGains(gain_per_s=0.15, max_correction_mps=3.0)
CONSTANT = SpeedProfile.constant(20.0)
RAMP = SpeedProfile(np.array([0.0, 300.0, 700.0]), np.array([18.0, 26.0, 21.0]))


def tracking_filter(path=NORTH, profile=CONSTANT, schedule=None, m=1, gains=GAINS, a_max=math.inf,
                    v_min=15.0, v_max=40.0, noise=None, seed=0, dt=0.5, wind=(0.0, 0.0)):
    """A filter under the schedule law; its schedule by default issued at t = 0 at s = 0."""
    if schedule is None and gains is not None:
        schedule = PlannedSchedule.issue(profile, 0.0, 0.0, 0.0)
    return ParticleFilter(path_geometry(path), np.random.default_rng(seed), n_particles=m,
                          noise=noise or ProcessNoise.zero(), v_min=v_min, v_max=v_max,
                          wind_mean=wind, profile=profile, dt_model=dt, tracking=gains,
                          max_accel_mps2=a_max, schedule=schedule)


class _Recorder:
    """Wraps a propagator's speed_command and keeps its inputs and outputs per step."""

    def __init__(self, prop: FleetPropagator):
        self.inner, self.calls = prop.speed_command, []

    def __call__(self, s, s_plan, v_prev):
        out = self.inner(s, s_plan, v_prev)
        self.calls.append((s.copy(), None if s_plan is None else s_plan.copy(), np.copy(v_prev), out.copy()))
        return out


@pytest.mark.parametrize("profile, a_max, v_max, v_tol", [
    (CONSTANT, 0.8, 40.0, 1e-5),    # the acceleration limit acts
    (RAMP, 2.0, 22.0, 0.5 * PROFILE_DS_M * 8.0 / 300.0 + 1e-5),  # the speed limit acts; the
])                                  # profile is looked up on a grid (slope x half a node)
def test_particle_command_is_the_truths_law_on_the_particles_state(profile, a_max, v_max, v_tol):
    """One particle without noise, 40 m behind its schedule: at every model step its command
    is what the truth's autopilot computes (Fleet._speed_command's call of tracking_command,
    in float64) from the same state: the particle's along-path distance at the step's lead
    point, the schedule at that instant, its previous command. The steps are recorded in the
    numpy engine (the compiled one computes the law in its kernel, tested bit for bit equal
    to tracking_command in tests/test_predict_kernel.py); the compiled engine ends with the
    same command."""
    t0, h, n = 3.0, 0.5, 40
    sch = PlannedSchedule.issue(profile, 1.0, 40.0, 0.0)
    f = tracking_filter(profile=profile, schedule=sch, a_max=a_max, v_max=v_max)
    f.set_particles(ParticleState.uniform(1, (0.0, 20.0, 100.0), psi=0.0, v=19.0), t0)
    prop = FleetPropagator([f.particle_vehicle], [1], h, [profile], GAINS, [a_max], engine="numpy")
    rec = prop.speed_command = _Recorder(prop)
    st = f.state.copy()
    s_rec = prop.run(st, n, [f.rng], sample_every=1, schedules=[sch], t0_s=[t0])[3][:, 0]
    assert len(rec.calls) == n
    lead = prop.lead_s[0]
    v_prev = 19.0  # the state's last command (ParticleState.uniform: its airspeed)
    commands, v_profile = [], []
    for k, (s, s_plan, v_in, out) in enumerate(rec.calls):
        assert float(v_in[0]) == pytest.approx(v_prev, abs=1e-6)
        t = t0 + k * h + lead
        assert float(s_plan[0]) == pytest.approx(float(sch.s_at(t)), abs=1e-4)
        assert s_rec[k] < s[0] < s_rec[k + 1]  # inside the step, at the lead point
        truth = float(tracking_command(profile.speed_at_scalar(float(s[0])), float(sch.s_at(t)),
                                       float(s[0]), GAINS, 15.0, v_max, v_prev_mps=v_prev,
                                       a_max_mps2=a_max, dt_s=h))
        assert float(out[0]) == pytest.approx(truth, abs=v_tol)
        v_prev = float(out[0])
        commands.append(v_prev)
        v_profile.append(profile.speed_at_scalar(float(s[0])))
    assert st.v_cmd.dtype == np.float32 and float(st.v_cmd[0]) == v_prev
    fast = f.state.copy()
    FleetPropagator([f.particle_vehicle], [1], h, [profile], GAINS, [a_max]).run(
        fast, n, [f.rng], schedules=[sch], t0_s=[t0])
    assert float(fast.v_cmd[0]) == pytest.approx(v_prev, abs=v_tol)
    commands = np.array(commands)
    assert commands.max() <= v_max + 1e-5
    assert np.abs(np.diff(np.concatenate(([19.0], commands)))).max() <= a_max * h + 1e-5
    assert np.all(commands[4:] > np.minimum(v_profile[4:], v_max - 1e-3))  # behind: faster, once the rate limit allows


def test_a_particle_behind_its_schedule_returns_within_the_gains_time_constant():
    """15 m behind with the correction unsaturated and no acceleration limit: the lag follows
    e'' + a_v e' + a_v K e = 0 (the speed lag closing the schedule loop), whose slow root is
    faster than K, so the lag stays below 1.15 lag0 exp(-K t)."""
    lag0, k_gain, a_v = 15.0, GAINS.gain_per_s, ModelParams().a_v
    sch = PlannedSchedule.issue(CONSTANT, 0.0, 100.0 + lag0, 0.0)
    f = tracking_filter(schedule=sch)
    f.set_particles(ParticleState.uniform(1, (0.0, 100.0, 100.0), psi=0.0, v=20.0), 0.0)
    p = f.predict_horizon(40.0, 0.5)
    lag = sch.s_at(p.t) - p.s_particles[:, 0]
    r_slow, r_fast = sorted(np.roots([1.0, a_v, a_v * k_gain]).real, reverse=True)
    exact = lag0 * (r_fast * np.exp(r_slow * p.t) - r_slow * np.exp(r_fast * p.t)) / (r_fast - r_slow)
    np.testing.assert_allclose(lag, exact, atol=0.05)
    assert -r_slow > k_gain
    assert np.all(lag <= 1.15 * lag0 * np.exp(-k_gain * p.t) + 0.05)
    assert lag[np.searchsorted(p.t, 3.0 / k_gain)] < 0.05 * lag0  # three time constants


@pytest.mark.parametrize("lag0, v_min, v_max", [(60.0, 15.0, 22.0), (-60.0, 18.5, 40.0)])
def test_a_particle_off_its_schedule_converges_inside_its_limits(lag0, v_min, v_max):
    """60 m behind (ahead): the command saturates at the speed limit (the correction would ask
    for 3 m/s, the limit allows 2 or 1.5), rises at most a_max per second; the airspeed stays
    inside the limits and the lag shrinks steadily to a few per cent."""
    a_max, h = 1.0, 0.5
    sch = PlannedSchedule.issue(CONSTANT, 0.0, 200.0 + lag0, 0.0)
    f = tracking_filter(schedule=sch, a_max=a_max, v_min=v_min, v_max=v_max)
    f.set_particles(ParticleState.uniform(1, (0.0, 200.0, 100.0), psi=0.0, v=20.0), 0.0)
    v, v_cmd, lag = [20.0], [20.0], [lag0]
    for _ in range(140):  # 70 s
        f.predict(h)
        st = f.state
        v.append(float(st.v[0]))
        v_cmd.append(float(st.v_cmd[0]))
        lag.append(float(sch.s_at(f.t)) - float(st.north[0]))
    v, v_cmd, lag = np.array(v), np.array(v_cmd), np.abs(np.array(lag))
    assert v.min() >= v_min - 1e-4 and v.max() <= v_max + 1e-4
    assert v_cmd.min() >= v_min and v_cmd.max() <= v_max
    assert np.abs(np.diff(v_cmd)).max() <= a_max * h + 1e-5
    assert np.any(v_cmd == (v_max if lag0 > 0 else v_min))  # the limit was reached
    assert np.all(np.diff(lag) <= 1e-3)
    assert lag[-1] < 0.05 * abs(lag0)


def test_zero_gain_without_acceleration_limit_is_the_speed_hold_bit_for_bit():
    """K = 0, no rate limit: the schedule law gives the profile's speed clipped to the limits,
    so a gusty batch on ramp profiles (one beyond v_max) predicts exactly as the speed hold."""
    over = SpeedProfile(np.array([0.0, 400.0]), np.array([25.0, 45.0]))
    kw = dict(path=TURN, m=200, noise=ProcessNoise.for_turbulence("moderate"), wind=(1.0, 1.0))
    zero = TrackingGains(0.0, 3.0)
    preds = []
    for gains in (None, zero):
        fs = [tracking_filter(profile=p, gains=gains, seed=i, **kw) for i, p in enumerate((RAMP, over))]
        for f in fs:
            f.initialize(TURN[0], (21.0, 1.0, 0.0), t=2.0)
            f.predict(1.0)
        preds.append(predict_horizon_batch(fs, 20.0, 1.0))
    for a, b in zip(*preds):
        for k in ("mean", "spread_q", "s_particles", "along_q_m", "cross_q_m", "particles"):
            assert np.array_equal(getattr(a, k), getattr(b, k)), k


def test_the_schedule_law_narrows_the_along_track_spread():
    """The same gusty particles under speed hold and under the law: along-track spread at
    30 s shrinks (the law pulls each particle back to the schedule), cross-track barely moves."""
    kw = dict(path=NORTH, m=500, noise=ProcessNoise.for_turbulence("moderate"), a_max=2.0)
    out = {}
    for gains in (None, GAINS):
        f = tracking_filter(gains=gains, **kw)
        f.initialize(NORTH[0], (0.0, 20.0, 0.0))
        out[gains] = f.predict_horizon(30.0, 1.0)
    speed, sched = out[None], out[GAINS]
    assert sched.along_q_m[-1] < 0.5 * speed.along_q_m[-1]
    assert sched.cross_q_m[-1] == pytest.approx(speed.cross_q_m[-1], rel=0.5)


def test_the_law_needs_a_schedule_and_one_law_per_batch():
    with pytest.raises(ValueError, match="PlannedSchedule"):
        ParticleFilter(path_geometry(NORTH), np.random.default_rng(0), tracking=GAINS)
    f = tracking_filter()
    with pytest.raises(ValueError, match="PlannedSchedule"):
        f.set_profile(RAMP)
    f.set_profile(RAMP, PlannedSchedule.issue(RAMP, 0.0, 0.0))
    hold = tracking_filter(gains=None)
    assert hold.schedule is None
    for g in (f, hold):
        g.initialize(NORTH[0], (0.0, 20.0, 0.0))
    with pytest.raises(ValueError, match="speed law"):
        predict_horizon_batch([f, hold], 10.0, 1.0)


def test_initial_command_is_the_profiles_speed_and_is_resampled_with_the_particles():
    f = tracking_filter(profile=RAMP, m=300, noise=ProcessNoise(), a_max=2.0)
    f.initialize((0.0, 150.0, 100.0), (0.0, 22.0, 0.0))
    st = f.state
    np.testing.assert_allclose(st.v_cmd, np.clip(RAMP.speed_at(np.clip(st.north, 0, None)), 15, 40), atol=1e-5)
    st.v_cmd[:] = np.arange(300, dtype=np.float32)
    f.log_w = np.full(300, -np.inf)
    f.log_w[7] = 0.0
    f.resample()
    assert np.all(f.state.v_cmd == 7.0)


def test_make_filter_hands_the_truths_law_and_schedule_to_the_filter():
    from testbed.run.tracking import FleetTracker
    from testbed.scenario import load_scenario
    from testbed.sim.fleet import Fleet

    sc = load_scenario("crossing_two")
    sc = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, tracking="schedule"))
    fleet = Fleet(sc, 0)
    tracker = FleetTracker(sc, fleet, 0, 50)
    assert tracker.measure()
    for uid, f in tracker.filters.items():
        assert f.tracking == fleet.gains and f.tracking.gain_per_s == sc.planner.tracking_gain_per_s
        assert f.max_accel_mps2 == sc.uav(uid).max_accel_mps2
        assert f.schedule is fleet.schedules[uid]
    uid = next(iter(tracker.filters))
    slower = SpeedProfile.constant(sc.uav(uid).min_speed_mps)
    fleet.set_profile(uid, slower)
    tracker.filters[uid].set_profile(slower, fleet.schedules[uid])
    preds = predict_horizon_batch([tracker.filters[i] for i in tracker.tracked()], 10.0, 1.0,
                                  cache=tracker.propagators)
    assert all(np.all(np.isfinite(p.along_q_m)) for p in preds)
    speed = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, tracking="speed"))
    hold = FleetTracker(speed, Fleet(speed, 0), 0, 50)
    assert hold.measure()
    assert all(f.tracking is None and f.schedule is None for f in hold.filters.values())


# --- spreads split by direction -----------------------------------------------------------

DOG_LEG = np.array([[0.0, 0.0, 100.0], [300.0, 400.0, 100.0], [300.0, 1000.0, 100.0]])
"""First leg 500 m along (0.6, 0.8), its normal (0.8, -0.6); then 600 m north."""


def test_direction_spreads_of_a_hand_made_set():
    """Four particles on the first leg of DOG_LEG at s = 240, 250, 255, 275 m, offset across it
    by 1, -2, 4, -3 m and vertically by 0, 2, -6, 4 m: mean s 255, mean offsets 0. At the 0.75
    quantile (the third of four deviations): along |s - 255| = 15, 5, 0, 20 -> 15; cross
    1, 2, 4, 3 -> 3; vertical 0, 2, 6, 4 -> 4; 3-D d^2 = 226, 33, 52, 425 -> sqrt(226)."""
    s = np.array([240.0, 250.0, 255.0, 275.0])
    cross = np.array([1.0, -2.0, 4.0, -3.0])
    dz = np.array([0.0, 2.0, -6.0, 4.0])
    pos = s[:, None] * np.array([0.6, 0.8, 0.0]) + cross[:, None] * np.array([0.8, -0.6, 0.0])
    pos[:, 2] = 100.0 + dz
    st = ParticleState(*(np.asarray(x, np.float32) for x in (pos[:, 0], pos[:, 1], pos[:, 2], np.zeros(4),
                                                             np.full(4, math.atan2(0.6, 0.8)), np.full(4, 20.0),
                                                             np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4))),
                       np.zeros(4, np.int64))
    for gains in (None, GAINS):
        f = tracking_filter(path=DOG_LEG, m=4, gains=gains)
        f.set_particles(st, 5.0)
        p = f.predict_horizon(10.0, 1.0, n_keep=4, quantile=0.75)
        assert p.along_q_m.shape == p.cross_q_m.shape == p.vert_q_m.shape == (11,)
        np.testing.assert_allclose([p.along_q_m[0], p.cross_q_m[0], p.vert_q_m[0]], [15.0, 3.0, 4.0], atol=1e-4)
        assert p.spread_q[0] == pytest.approx(math.sqrt(226.0), abs=1e-4)
        assert p.spread_max[0] == pytest.approx(math.sqrt(425.0), abs=1e-4)


def test_leg_normals_follow_the_leg_at_the_mean():
    g = path_geometry(DOG_LEG)
    ue, un = leg_normals([g, path_geometry(NORTH)], np.array([[0.0, 0.0], [499.0, 10.0], [501.0, 4000.0],
                                                              [2000.0, 6000.0]]))
    np.testing.assert_allclose(ue[:, 0], [0.6, 0.6, 0.0, 0.0], atol=1e-7)
    np.testing.assert_allclose(un[:, 0], [0.8, 0.8, 1.0, 1.0], atol=1e-7)
    np.testing.assert_allclose(ue[:, 1], 0.0, atol=1e-7)
    np.testing.assert_allclose(un[:, 1], 1.0, atol=1e-7)
    east = np.array([[[13.0, 9.0, 10.5]]], np.float32)  # (T=1, V=1, M=3), mean 10.5: east only
    same = np.full_like(east, 7.0)
    mean = np.float32([[[10.5, 7.0, 7.0]]])
    q = direction_quantiles(east, same, same, same, mean, np.float32([[7.0]]), np.float32([[0.0]]),
                            np.float32([[1.0]]), 1.0)
    # a north leg: east is across (along, cross, vertical, along's pair share)
    np.testing.assert_allclose(q[:, 0, 0], [0.0, 2.5, 0.0, 0.0])


@pytest.mark.parametrize("gains", [None, GAINS])
def test_direction_spreads_equal_a_direct_computation_at_every_sample(gains):
    """A gusty set through the corner of TURN (two filters of different sizes: the per-set
    path), recomputed from the returned particles (all kept) one sample at a time; the along-track
    pair share too (prediction.pair_share_quantile)."""
    fs = [tracking_filter(path=TURN, m=m, gains=gains, seed=i, noise=ProcessNoise.for_turbulence("moderate"),
                          a_max=2.0) for i, m in enumerate((200, 300))]
    for f in fs:
        f.initialize(TURN[0] + [200.0, 0.0, 0.0], (20.0, 0.0, 0.0))
    g = path_geometry(TURN)
    for p in predict_horizon_batch(fs, 30.0, 1.0, n_keep=300):
        m = p.s_particles.shape[1]
        assert p.stride == 1 and p.particles.shape[1] == m
        kq, kp = order_index(0.95, m), order_index(pair_share_quantile(0.95), m)
        for j in range(p.t.size):
            x = p.particles[j].astype(np.float32)
            d = x - x.mean(axis=0)
            s = p.s_particles[j]
            leg = min(int(np.searchsorted(g.s0, s.mean(), side="right")) - 1, 1)
            ue, un = g.unit_h[leg].astype(np.float32)
            expect = [np.sort(np.abs(v))[kq] for v in (s - s.mean(), d[:, 0] * un - d[:, 1] * ue, d[:, 2])]
            np.testing.assert_allclose([p.along_q_m[j], p.cross_q_m[j], p.vert_q_m[j]], expect, rtol=1e-5, atol=1e-4)
            share = np.sort(np.abs(s - s.mean()))[kp]
            np.testing.assert_allclose(p.along_pair_m[j], share, rtol=1e-5, atol=1e-4)
        assert p.s_mean[0] < 500.0 < p.s_mean[-1]  # the mean passed the corner
