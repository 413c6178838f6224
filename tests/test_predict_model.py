"""The simplified model: exact lag steps, limits, guidance equivalence, zero-noise behaviour."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from testbed.errors import InputError
from testbed.guidance import guide, path_geometry, wrap_pi
from testbed.predict.filter import ParticleFilter, along_cross_to_enu
from testbed.predict.speed_channel import SpeedLag, speed_step
from testbed.predict.model import (
    ModelParams,
    ParticleState,
    GustCalibration,
    ParticleVehicle,
    ProcessNoise,
    altitude_transition,
    heading_error_step,
    load_params,
)
from testbed.turbulence import horizontal_intensity_mps, horizontal_scale_m
from testbed.predict.stacked_guidance import StackedGuidance
from testbed.profile import SpeedProfile

P = ModelParams()
NORTH_LEG = np.array([[0.0, 0.0, 100.0], [0.0, 5000.0, 100.0]])


def quiet_filter(waypoints, m=1, profile=None, dt=0.5, v_min=15.0, v_max=40.0, wind=(0.0, 0.0),
                 noise=None, seed=0):
    return ParticleFilter(path_geometry(np.asarray(waypoints, float)), np.random.default_rng(seed),
                          n_particles=m, noise=noise or ProcessNoise.zero(), v_min=v_min,
                          v_max=v_max, wind_mean=wind, profile=profile or SpeedProfile.constant(20.0),
                          dt_model=dt)


def fly(f, n, dt):
    """States after each of n predict(dt) calls: dict of (n+1, M) arrays."""
    keys = ("east", "north", "up", "psi", "v", "climb")
    out = {k: [getattr(f.state, k).astype(float).copy()] for k in keys}
    for _ in range(n):
        f.predict(dt)
        for k in keys:
            out[k].append(getattr(f.state, k).astype(float).copy())
    return {k: np.array(v) for k, v in out.items()}


def test_speed_step_matches_first_order_response():
    f = quiet_filter(NORTH_LEG, profile=SpeedProfile.constant(30.0))
    f.set_particles(ParticleState.uniform(1, (0, 0, 100), psi=0.0, v=20.0), 0.0)
    tr = fly(f, 20, 0.5)
    t = 0.5 * np.arange(21)
    expect = 30.0 - 10.0 * np.exp(-P.a_v * t)
    np.testing.assert_allclose(tr["v"][:, 0], expect, atol=1e-4)
    # and the distance flown is its integral (trapezoid error only)
    dist = 30.0 * t - 10.0 / P.a_v * (1 - np.exp(-P.a_v * t))
    np.testing.assert_allclose(tr["north"][:, 0], dist, atol=0.2)


def test_speed_step_down_with_coarse_step():
    f = quiet_filter(NORTH_LEG, profile=SpeedProfile.constant(16.0), dt=1.0)
    f.set_particles(ParticleState.uniform(1, (0, 0, 100), psi=0.0, v=35.0), 0.0)
    tr = fly(f, 8, 1.0)
    t = np.arange(9.0)
    np.testing.assert_allclose(tr["v"][:, 0], 16.0 + 19.0 * np.exp(-P.a_v * t), atol=1e-4)


def _integrated_speed(v0, v_c, a_v, a_max, d_max, h):
    """(v(h), mean of v over [0, h]) of dv/dt = clip(a_v (v_c - v), -d_max, a_max), numerically."""
    from scipy.integrate import solve_ivp

    sol = solve_ivp(lambda t, y: [min(max(a_v * (v_c - y[0]), -d_max), a_max), y[0]], (0.0, h),
                    [v0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12, max_step=h / 20)
    return sol.y[0, -1], sol.y[1, -1] / h


def _speed_cases(rng, n):
    """n random (v0, v_c, a_v, a_max, d_max, h): speeds across a 12-42 m/s envelope, limits from
    0.3 to 8 m/s^2 or none, steps from 0.05 to 3 s."""
    lim = lambda: rng.choice([math.inf, rng.uniform(0.3, 8.0)], p=[0.2, 0.8])  # noqa: E731
    return [(rng.uniform(12, 42), rng.uniform(12, 42), rng.uniform(0.2, 4.0), lim(), lim(),
             float(rng.choice([0.05, 0.2, 0.5, 1.0, 3.0]))) for _ in range(n)]


def test_speed_step_is_the_exact_solution_of_the_rate_limited_lag():
    cases = _speed_cases(np.random.default_rng(11), 160)
    kinds = {"free": 0, "limit lets go": 0, "limited throughout": 0}
    for v0, v_c, a_v, a_max, d_max, h in cases:
        lag = SpeedLag.of([ModelParams(a_v=a_v, accel_max=a_max, decel_max=d_max)], [1], h)
        v_end, v_mean = speed_step(np.array([v0]), np.array([v_c]), lag)
        ref_end, ref_mean = _integrated_speed(v0, v_c, a_v, a_max, d_max, h)
        assert v_end[0] == pytest.approx(ref_end, abs=1e-7), (v0, v_c, a_v, a_max, d_max, h)
        assert v_mean[0] == pytest.approx(ref_mean, abs=1e-7), (v0, v_c, a_v, a_max, d_max, h)
        lim = a_max if v_c > v0 else d_max
        if a_v * abs(v_c - v0) <= lim:
            kinds["free"] += 1
        else:
            kinds["limit lets go" if a_v * abs(v_c - v0) - lim < a_v * lim * h
                  else "limited throughout"] += 1
            assert abs(v_end[0] - v0) <= lim * h * (1 + 1e-12)  # the rate limit holds
    assert min(kinds.values()) >= 25, kinds  # every branch is exercised


def test_speed_step_of_stacked_vehicles_in_float32():
    # per-particle constants (float32) of 3 airframes, float32 state: the float64 answer to 1e-4
    rng = np.random.default_rng(5)
    ps = [ModelParams(a_v=2.5, accel_max=3.3, decel_max=2.0), ModelParams(a_v=1.2, accel_max=1.5,
                                                                           decel_max=0.8),
          ModelParams()]
    counts, h = [200, 150, 100], 0.5
    lag = SpeedLag.of(ps, counts, h)
    assert isinstance(lag.a_v, np.ndarray) and lag.a_v.dtype == np.float32 and lag.limited
    v0 = rng.uniform(15, 40, sum(counts)).astype(np.float32)
    v_c = rng.uniform(15, 40, sum(counts)).astype(np.float32)
    v_end, v_mean = speed_step(v0, v_c, lag)
    assert v_end.dtype == v_mean.dtype == np.float32
    k = 0
    for p, m in zip(ps, counts):
        one = SpeedLag.of([p], [1], h)
        for i in range(k, k + m):
            ref = speed_step(np.array([v0[i]], float), np.array([v_c[i]], float), one)
            assert abs(v_end[i] - ref[0][0]) < 1e-4 and abs(v_mean[i] - ref[1][0]) < 1e-4
        k += m


def _unlimited_speed_ops(v, v_c, ps, counts, h):
    """The speed update of FleetPropagator._integrate before the limits, operation for
    operation: dec_v and kap_v per vehicle in float64 (Python floats when shared, else float32
    per particle), then v_c + dv * kap_v (the mean) and v_c + dv * dec_v."""
    def spread(vals):
        if all(x == vals[0] for x in vals):
            return float(vals[0])
        return np.repeat(np.asarray(vals, dtype=np.float32), counts)

    dec_v = spread([math.exp(-p.a_v * h) for p in ps])
    kap_v = spread([(1.0 - math.exp(-p.a_v * h)) / (p.a_v * h) for p in ps])
    dv = v - v_c
    return v_c + dv * dec_v, v_c + dv * kap_v


@pytest.mark.parametrize("ps, counts", [
    ([ModelParams()], [64]),
    ([ModelParams(a_v=0.385), ModelParams(a_v=0.263)], [40, 24]),
    ([ModelParams(a_v=0.385), ModelParams(a_v=0.385)], [40, 24]),
])
@pytest.mark.parametrize("h", [0.5, 0.1, 1.0])
def test_speed_step_without_limits_is_the_unlimited_lag_bit_for_bit(ps, counts, h):
    rng = np.random.default_rng(2)
    v = rng.uniform(15, 40, sum(counts)).astype(np.float32)
    v_c = rng.uniform(15, 40, sum(counts)).astype(np.float32)
    lag = SpeedLag.of(ps, counts, h)
    assert not lag.limited
    ref_end, ref_mean = _unlimited_speed_ops(v, v_c, ps, counts, h)
    v_end, v_mean = speed_step(v, v_c, lag)
    assert v_end.dtype == np.float32 and np.array_equal(v_end, ref_end)
    assert np.array_equal(v_mean, ref_mean)
    # finite limits that no particle reaches change no bit either
    far = [ModelParams(a_v=p.a_v, accel_max=p.a_v * 30.0, decel_max=p.a_v * 30.0) for p in ps]
    lag_far = SpeedLag.of(far, counts, h)
    assert lag_far.limited
    for a, b in zip(speed_step(v, v_c, lag_far), (ref_end, ref_mean)):
        assert np.array_equal(a, b)


def test_speed_limits_of_model_params_and_model_file(tmp_path):
    assert math.isinf(ModelParams().accel_max) and math.isinf(ModelParams().decel_max)
    assert ModelParams(accel_max=2.0, decel_max=math.inf).accel_max == 2.0
    for bad in ({"accel_max": 0.0}, {"decel_max": -1.0}, {"a_v": math.inf},
                {"decel_max": math.nan}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            ModelParams(**bad)
    (tmp_path / "model.toml").write_text("[model]\na_v = 2.5\naccel_max = inf\ndecel_max = 2.0\n")
    p = load_params(tmp_path)
    assert (p.a_v, p.accel_max, p.decel_max) == (2.5, math.inf, 2.0)
    for text in ("a_v = inf", "decel_max = nan", "accel_max = -inf", "accel_max = 0"):
        (tmp_path / "model.toml").write_text(f"[model]\n{text}\n")
        with pytest.raises(InputError, match=text.split()[0]):
            load_params(tmp_path)


@pytest.mark.parametrize("a_psi, c", [(1.32, 0.28), (0.5, 0.1), (3.0, 1.0)])
def test_heading_step_is_the_exact_solution_of_the_rate_limited_lag(a_psi, c):
    err0 = np.linspace(-3.1, 3.1, 41)
    h = 0.7
    # fine explicit integration of de/dt = -clip(a e, -c, c)
    e = err0.copy()
    n = 20000
    for _ in range(n):
        e = e - np.clip(a_psi * e, -c, c) * (h / n)
    np.testing.assert_allclose(heading_error_step(err0, a_psi, c, h), e, atol=2e-4)


def test_turn_rate_limit_holds_and_the_turn_is_made():
    wp = [[0, 0, 100], [0, 200, 100], [-400, 200, 100], [-400, -300, 100]]
    f = quiet_filter(wp, m=20, noise=ProcessNoise(), wind=(3.0, -2.0), seed=4)
    f.initialize((0, 0, 100), (3.0, 18.0, 0.0))
    tr = fly(f, 120, 0.5)
    rate = np.abs(wrap_pi(np.diff(tr["psi"], axis=0))) / 0.5
    assert rate.max() <= P.turn_rate_max * (1 + 1e-4)
    assert rate.max() >= 0.99 * P.turn_rate_max  # the turns do saturate: the limit was active
    # it ends up flying south on the last leg
    assert np.all(np.abs(wrap_pi(tr["psi"][-1] - np.pi)) < 0.3)


@pytest.mark.parametrize("cmd, expect", [(55.0, 30.0), (5.0, 17.0)])
def test_speed_stays_within_limits(cmd, expect):
    prof = SpeedProfile(np.array([0.0, 150.0, 300.0]), np.array([20.0, cmd, cmd]))
    f = quiet_filter(NORTH_LEG, m=50, profile=prof, v_min=17.0, v_max=30.0,
                     noise=ProcessNoise(), seed=1)
    f.initialize((0, 0, 100), (0, 20, 0))
    tr = fly(f, 60, 0.5)
    assert tr["v"].min() >= 17.0 - 1e-5 and tr["v"].max() <= 30.0 + 1e-5
    np.testing.assert_allclose(tr["v"][-1], expect, atol=1e-3)


def analytic_altitude(t, h0, hc):
    r = np.roots([1.0, P.a_hdot, P.a_h])  # overdamped with the draft's values: two real roots
    r1, r2 = np.real(r)
    x = (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r2 - r1)
    return hc + (h0 - hc) * x


@pytest.mark.parametrize("second_leg_up", [150.0, 400.0])
def test_altitude_step_matches_second_order_response(second_leg_up):
    # a level path (closed-form vertical channel) and one whose later leg climbs (stepped)
    wp = [[0, 0, 150], [0, 4000, 150], [0, 8000, second_leg_up]]
    f = quiet_filter(wp, profile=SpeedProfile.constant(20.0))
    f.set_particles(ParticleState.uniform(1, (0, 0, 100), psi=0.0, v=20.0), 0.0)
    pred = f.predict_horizon(30.0, 1.0)
    np.testing.assert_allclose(pred.mean[:, 2], analytic_altitude(pred.t, 100.0, 150.0), atol=2e-3)
    tr = fly(f, 40, 0.5)
    np.testing.assert_allclose(tr["up"][:, 0], analytic_altitude(0.5 * np.arange(41), 100.0, 150.0),
                               atol=2e-3)


def test_altitude_transition_is_the_matrix_exponential():
    phi = altitude_transition(P.a_h, P.a_hdot, 0.5)
    two = altitude_transition(P.a_h, P.a_hdot, 1.0)
    np.testing.assert_allclose(phi @ phi, two, atol=1e-12)
    assert abs(np.linalg.det(phi) - math.exp(-P.a_hdot * 0.5)) < 1e-12  # det e^A = e^tr A


@pytest.mark.parametrize("winds", [[(3.0, -2.0), (0.0, 4.0)], [(14.0, -5.0), (0.0, 0.0)]])
def test_stacked_guidance_gives_the_commands_of_guide(winds):
    rng = np.random.default_rng(3)
    paths = [path_geometry(np.array([[0, 0, 100], [0, 300, 120], [400, 300, 80], [400, -200, 80.]])),
             path_geometry(np.array([[-500, 0, 50], [500, 10, 50.]]))]
    vm = [ParticleVehicle(g, P, ProcessNoise(), 15, 40, w) for g, w in zip(paths, winds)]
    m = 400
    sg = StackedGuidance(vm, [m, m])
    assert sg.crab_clip == (winds[0][0] > 10)  # the strong wind takes the clipping branch
    pos = np.concatenate([
        np.c_[rng.uniform(-50, 450, m), rng.uniform(-250, 350, m), rng.uniform(50, 150, m)],
        np.c_[rng.uniform(-600, 600, m), rng.normal(0, 50, m), np.full(m, 50.0)]]).astype(np.float32)
    legs = [rng.integers(0, 3, m), np.zeros(m, int)]
    v = rng.uniform(15, 40, 2 * m).astype(np.float32)
    sg.attach(np.concatenate(legs))
    heading, alt, s = sg(pos[:, 0], pos[:, 1], v)
    for i, (g, w) in enumerate(zip(paths, winds)):
        sl = slice(i * m, (i + 1) * m)
        ref = guide(g, pos[sl].astype(float), legs[i], v[sl].astype(float), np.array(w))
        assert np.all(sg.local_leg()[sl] == ref.leg)
        assert np.abs(wrap_pi(heading[sl] - ref.heading)).max() < 2e-6
        assert np.abs(alt[sl] - ref.altitude).max() < 1e-4
        assert np.abs(s[sl] - ref.s).max() < 1e-3
    assert len(set(sg.local_leg()[:m])) >= 3  # leg switching and arrival were exercised


def reference_flight(waypoints, x0, profile, wind, t_end, dt=0.005):
    """Float64 fine-step integration of the continuous model with `guide` at every step."""
    geom = path_geometry(np.asarray(waypoints, float))
    e, n, u, climb, psi, v = x0
    leg = np.zeros(1, int)
    out = []
    for k in range(int(round(t_end / dt)) + 1):
        if k % int(round(1.0 / dt)) == 0:
            out.append((e, n, u))
        cmd = guide(geom, np.array([[e, n, u]]), leg, np.array([v]), np.array(wind))
        leg = cmd.leg
        v_c = float(np.clip(profile.speed_at(cmd.s[0]), 15.0, 40.0))
        dpsi = float(np.clip(P.a_psi * wrap_pi(cmd.heading[0] - psi), -P.turn_rate_max,
                             P.turn_rate_max))
        dv = P.a_v * (v_c - v)
        dclimb = -P.a_hdot * climb + P.a_h * (cmd.altitude[0] - u)
        e += dt * (v * math.sin(psi + 0.5 * dt * dpsi) + wind[0])
        n += dt * (v * math.cos(psi + 0.5 * dt * dpsi) + wind[1])
        u += dt * (climb + 0.5 * dt * dclimb)
        psi += dt * dpsi
        v += dt * dv
        climb += dt * dclimb
    return np.array(out)


def test_coarse_step_follows_the_continuous_model():
    # straight leg, 40 m off track, 30 deg off heading, a speed change and a climb, in wind
    wp = [[0, 0, 100], [0, 3000, 140]]
    prof = SpeedProfile(np.array([0.0, 200.0, 400.0]), np.array([18.0, 30.0, 22.0]))
    wind = (2.0, -1.0)
    x0 = (40.0, 0.0, 90.0, 0.0, math.radians(30.0), 18.0)
    ref = reference_flight(wp, x0, prof, wind, 30.0)
    f = quiet_filter(wp, profile=prof, wind=wind)
    f.set_particles(ParticleState(*(np.array([x], np.float32) for x in
                                    (x0[0], x0[1], x0[2], x0[3], x0[4], x0[5], wind[0], wind[1],
                                     0.0, 0.0)), np.zeros(1, np.int64)), 0.0)
    pred = f.predict_horizon(30.0, 1.0)
    err = np.linalg.norm(pred.mean - ref, axis=1)
    assert err.max() < 0.5, err.max()


@pytest.mark.parametrize("wp, prof", [
    ([[0, 0, 100], [0, 300, 100], [600, 300, 100]], SpeedProfile.constant(20.0)),
    ([[0, 0, 100], [0, 250, 100], [-400, -100, 150]],
     SpeedProfile(np.array([0.0, 200.0, 400.0]), np.array([20.0, 28.0, 16.0]))),
])
def test_coarse_step_follows_the_continuous_model_through_turns(wp, prof):
    # 90 and 135 deg turns at waypoints (rate-limited), in wind: the leg switch falls inside
    # a step and the step is split there
    wind = (2.0, -1.0)
    x0 = (0.0, 0.0, 100.0, 0.0, math.atan2(-2.0, 21.0), math.hypot(2.0, 21.0))
    ref = reference_flight(wp, x0, prof, wind, 30.0)
    f = quiet_filter(wp, profile=prof, wind=wind)
    f.set_particles(ParticleState(*(np.array([x], np.float32) for x in
                                    (*x0, wind[0], wind[1], 0.0, 0.0)), np.zeros(1, np.int64)), 0.0)
    pred = f.predict_horizon(30.0, 1.0)
    assert np.abs(pred.mean[-1, :2] - np.array(wp[-2][:2])).max() > 100  # it did turn
    err = np.linalg.norm(pred.mean - ref, axis=1)
    assert err.max() < 1.0, err.max()


def test_zero_noise_particles_coincide_and_equal_the_deterministic_model():
    wp = [[0, 0, 100], [0, 300, 100], [500, 300, 130]]
    prof = SpeedProfile(np.array([0.0, 300.0]), np.array([18.0, 26.0]))
    start = ParticleState.uniform(1, (10, -5, 95), psi=0.3, v=19.0, wind_en=(1.0, 1.0))
    many = quiet_filter(wp, m=300, profile=prof, wind=(1.0, 1.0))
    many.set_particles(start.take(np.zeros(300, int)), 2.0)
    one = quiet_filter(wp, m=1, profile=prof, wind=(1.0, 1.0))
    one.set_particles(start, 2.0)
    pm, p1 = many.predict_horizon(30.0, 1.0, n_keep=300), one.predict_horizon(30.0, 1.0)
    assert np.all(np.ptp(pm.particles, axis=1) == 0)
    assert pm.spread_max.max() < 1e-3
    np.testing.assert_allclose(pm.mean, p1.mean, atol=1e-3)
    np.testing.assert_allclose(pm.s_mean, p1.s_mean, atol=1e-3)
    assert p1.mean[-1, 0] > 100  # it did turn onto the second leg


def test_straight_path_in_calm_air_keeps_the_set_on_it():
    f = quiet_filter(NORTH_LEG, m=500, seed=2)
    f.initialize((0, 0, 100), (0, 20, 0))
    cross0 = np.abs(f.state.east).max()
    pred = f.predict_horizon(30.0, 1.0, n_keep=500)
    cross = np.abs(pred.particles[:, :, 0])
    assert cross0 > 3.0  # the GPS noise did spread the set at the start
    assert cross[-1].max() < 0.5
    assert np.all(np.abs(pred.mean[:, 0]) < 0.5)
    assert np.all(np.abs(pred.particles[:, :, 2] - 100.0) < 10.0)


def test_load_params_defaults_and_file(tmp_path):
    assert load_params(tmp_path) == ModelParams(1.48, 1.32, 0.33, 1.52, 0.28)
    (tmp_path / "model.toml").write_text("[model]\na_v = 0.9\nturn_rate_max = 0.4\n")
    p = load_params(tmp_path)
    assert (p.a_v, p.turn_rate_max, p.a_psi) == (0.9, 0.4, 1.32)
    (tmp_path / "model.toml").write_text("[model]\na_x = 0.9\n")
    with pytest.raises(InputError, match="a_x"):
        load_params(tmp_path)
    (tmp_path / "model.toml").write_text("[model]\na_v = -1\n")
    with pytest.raises(InputError, match="a_v"):
        load_params(tmp_path)


def test_noise_parameters_are_validated_and_scale_with_turbulence():
    with pytest.raises(ValueError):
        ProcessNoise(mode="other")
    with pytest.raises(ValueError):
        ProcessNoise(gust_tau=0.0)
    sig = [ProcessNoise.for_turbulence(lv).gust_sigma for lv in ("none", "light", "moderate", "severe")]
    assert sig[0] == 0.0 and sig[1] < sig[2] < sig[3]
    assert not ProcessNoise.paper().gust_on and ProcessNoise().gust_on


def test_gust_has_the_gauss_markov_statistics():
    sigma, tau, m, t_end = 1.5, 8.0, 4000, 30.0
    noise = ProcessNoise(wind_speed_sigma=0.0, wind_dir_sigma=0.0, gust_sigma=sigma, gust_tau=tau)
    f = quiet_filter([[0, 0, 100], [5000, 0, 100]], m=m, noise=noise, seed=8)
    st = ParticleState.uniform(m, (0, 0, 100), psi=np.pi / 2, v=20.0)
    rng = np.random.default_rng(1)
    st.gust_e = (sigma * rng.standard_normal(m)).astype(np.float32)  # stationary start
    st.gust_n = (sigma * rng.standard_normal(m)).astype(np.float32)
    f.set_particles(st, 0.0)
    pred = f.predict_horizon(t_end, 1.0, n_keep=m)
    x = t_end / tau
    var_along = 2 * sigma ** 2 * tau ** 2 * (x - 1 + math.exp(-x))  # var of the integrated OU
    assert np.var(pred.particles[-1, :, 0]) == pytest.approx(var_along, rel=0.1)
    x10 = 10.0 / tau
    assert np.var(pred.particles[10, :, 0]) == pytest.approx(
        2 * sigma ** 2 * tau ** 2 * (x10 - 1 + math.exp(-x10)), rel=0.1)
    # the gust itself stays stationary, and the guidance takes the cross-track part out
    f.predict(t_end)
    assert np.std(f.state.gust_e) == pytest.approx(sigma, rel=0.06)
    assert np.std(pred.particles[-1, :, 1]) < 0.5 * math.sqrt(var_along)


def test_anisotropic_gust_has_its_stds_along_and_across_the_path():
    """GustCalibration.cross_factor: on a straight leg the gust keeps std sigma along the path and
    c sigma across it, from the filter's first draw (oriented by the GPS track) through every
    OU transition; the along-track spread of the positions is that of the along gust alone."""
    sigma, tau, c, m, t_end = 1.5, 8.0, 0.4, 4000, 30.0
    noise = ProcessNoise(wind_speed_sigma=0.0, wind_dir_sigma=0.0, gust_sigma=sigma, gust_tau=tau,
                         gust_cross_factor=c)
    f = quiet_filter([[0, 0, 100], [0, 5000, 100]], m=m, noise=noise, seed=8)
    f.initialize([0.0, 0.0, 100.0], [0.0, 20.0, 0.0])  # flying north: along = north
    assert np.std(f.state.gust_n) == pytest.approx(sigma, rel=0.06)
    assert np.std(f.state.gust_e) == pytest.approx(c * sigma, rel=0.06)
    pred = f.predict_horizon(t_end, 1.0, n_keep=m)
    f.predict(t_end)
    assert np.std(f.state.gust_n) == pytest.approx(sigma, rel=0.06)
    assert np.std(f.state.gust_e) == pytest.approx(c * sigma, rel=0.08)
    x = t_end / tau
    var_along = 2 * sigma ** 2 * tau ** 2 * (x - 1 + math.exp(-x))
    # the GPS's 2 m and the initial airspeed spread add a little to the integrated gust
    assert np.var(pred.particles[-1, :, 1]) == pytest.approx(var_along, rel=0.15)
    isotropic = quiet_filter([[0, 0, 100], [0, 5000, 100]], m=m, seed=8,
                             noise=dataclasses.replace(noise, gust_cross_factor=1.0))
    isotropic.initialize([0.0, 0.0, 100.0], [0.0, 20.0, 0.0])
    wide = isotropic.predict_horizon(t_end, 1.0, n_keep=m)
    assert np.std(pred.particles[-1, :, 0]) < 0.6 * np.std(wide.particles[-1, :, 0])


def test_along_cross_to_enu_turns_the_draws_into_the_track_frame():
    draws = np.array([[1.0, 0.0], [0.0, 1.0]])  # one along, one across (to the right)
    east = along_cross_to_enu(draws, 0.5, np.array([10.0, 0.0]))
    assert east[:, 0] == pytest.approx([1.0, 0.0]) and east[:, 1] == pytest.approx([0.0, -0.5])
    north = along_cross_to_enu(draws, 0.5, np.array([0.0, 3.0]))
    assert north[:, 0] == pytest.approx([0.0, 1.0]) and north[:, 1] == pytest.approx([0.5, 0.0])


def test_gust_calibration_scales_the_milspec_gust():
    fitted = ProcessNoise.for_turbulence("moderate", 120.0, 22.0)
    milspec = ProcessNoise.for_turbulence("moderate", 120.0, 22.0, gust=GustCalibration(1.0, 1.0))
    assert fitted == ProcessNoise.for_turbulence("moderate", 120.0, 22.0, gust=GustCalibration())
    # the fitted factors (docs/predictor.md, Calibration)
    assert fitted.gust_sigma == pytest.approx(1.6 * milspec.gust_sigma, rel=1e-12)
    assert fitted.gust_tau == pytest.approx(max(0.28 * milspec.gust_tau, 1.0), rel=1e-12)
    doubled = ProcessNoise.for_turbulence("moderate", 120.0, 22.0, gust=GustCalibration(3.2, 1.0))
    assert doubled.gust_sigma == pytest.approx(2.0 * fitted.gust_sigma, rel=1e-12)
    for bad in ((-1.0, 0.5), (1.2, 0.0), (float("nan"), 0.5)):
        with pytest.raises(ValueError):
            GustCalibration(*bad)
    for bad in (-0.1, float("inf")):
        with pytest.raises(ValueError):
            GustCalibration(cross_factor=bad)
        with pytest.raises(ValueError):
            ProcessNoise(gust_cross_factor=bad)
    assert ProcessNoise.for_turbulence("moderate", gust=GustCalibration(cross_factor=0.5)).gust_cross_factor == 0.5


def test_altitude_hold_error_scales_with_the_vertical_intensity_and_is_read_from_model_toml(tmp_path):
    """alt_sigma_m = alt_hold_s sigma_w, sigma_w = 0.1 W20 (15/30/45 kt); 0 without turbulence or
    without a measured alt_hold_s (the draft). model.toml may say alt_hold_s = 0, not < 0."""
    sig = {lv: ProcessNoise.for_turbulence(lv, alt_hold_s=0.5).alt_sigma_m
           for lv in ("none", "light", "moderate", "severe")}
    assert sig["none"] == 0.0
    assert sig["moderate"] == pytest.approx(0.5 * 0.1 * 30.0 * 0.5144, rel=1e-12)
    assert sig["light"] == pytest.approx(sig["moderate"] / 2) and sig["severe"] == pytest.approx(1.5 * sig["moderate"])
    assert ProcessNoise.for_turbulence("severe").alt_sigma_m == 0.0
    (tmp_path / "model.toml").write_text("[model]\nalt_hold_s = 0\n")
    assert load_params(tmp_path).alt_hold_s == 0.0
    (tmp_path / "model.toml").write_text("[model]\nalt_hold_s = 0.7\n")
    assert load_params(tmp_path).alt_hold_s == 0.7
    (tmp_path / "model.toml").write_text("[model]\nalt_hold_s = -0.1\n")
    with pytest.raises(InputError, match="alt_hold_s.*>= 0"):
        load_params(tmp_path)
    with pytest.raises(ValueError):
        ProcessNoise(alt_sigma_m=-1.0)
    assert ModelParams(alt_hold_s=0.0).alt_hold_s == 0.0
    with pytest.raises(ValueError, match="alt_hold_s must be a finite number >= 0"):
        ModelParams(alt_hold_s=-0.1)


def test_predicted_vertical_spread_adds_the_altitude_hold_error_in_quadrature():
    """On a level path the particles' altitudes converge (the model's altitude channel is
    deterministic); the predicted vertical 95 % quantile is then the altitude-hold term
    1.96 alt_sigma_m, combined with the particles' own spread as independent Gaussians."""
    wp = np.array([[0.0, 0.0, 100.0], [0.0, 3000.0, 100.0]])
    quantiles = []
    for alt_sigma in (0.0, 0.8):
        f = ParticleFilter(path_geometry(wp), np.random.default_rng(4), n_particles=400,
                           noise=ProcessNoise(alt_sigma_m=alt_sigma), v_min=15.0, v_max=40.0,
                           profile=SpeedProfile.constant(20.0))
        f.initialize([0.0, 0.0, 100.0], [0.0, 20.0, 0.0])
        quantiles.append(f.predict_horizon(30.0, 1.0))
    bare, held = quantiles
    z95 = 1.959963984540054
    np.testing.assert_allclose(held.vert_q_m, np.hypot(bare.vert_q_m, z95 * 0.8), rtol=1e-12)
    assert held.vert_q_m[-1] == pytest.approx(z95 * 0.8, abs=0.05)
    np.testing.assert_array_equal(held.along_q_m, bare.along_q_m)


def test_cross_track_hold_scales_with_the_lateral_intensity_and_is_read_from_model_toml(tmp_path):
    """cross_sigma_m2ps = cross_hold_m sigma_v, sigma_v = 0.1 W20 / (0.177 + 0.000823 h)^0.4 at
    low altitude (h in feet): 2.13 m/s in moderate turbulence at 100 m; 0 without turbulence or
    without a measured cross_hold_m (the draft). model.toml may say 0, not < 0."""
    assert horizontal_intensity_mps("moderate", 100.0) == pytest.approx(
        0.1 * 30.0 * 0.5144 / (0.177 + 0.000823 * 100.0 / 0.3048) ** 0.4, rel=1e-3)
    assert horizontal_scale_m(100.0) == pytest.approx(263.0, rel=1e-3)  # L_u = L_v at 100 m
    assert horizontal_scale_m(1000.0) == horizontal_scale_m(400.0)  # the low-altitude ceiling
    sig = {lv: ProcessNoise.for_turbulence(lv, altitude_m=100.0, cross_hold_m=30.0).cross_sigma_m2ps
           for lv in ("none", "light", "moderate", "severe")}
    assert sig["none"] == 0.0
    assert sig["moderate"] == pytest.approx(30.0 * horizontal_intensity_mps("moderate", 100.0), rel=1e-12)
    assert sig["light"] == pytest.approx(sig["moderate"] / 2) and sig["severe"] == pytest.approx(1.5 * sig["moderate"])
    assert ProcessNoise.for_turbulence("severe").cross_sigma_m2ps == 0.0
    (tmp_path / "model.toml").write_text("[model]\ncross_hold_m = 0\n")
    assert load_params(tmp_path).cross_hold_m == 0.0
    (tmp_path / "model.toml").write_text("[model]\ncross_hold_m = 37.5\n")
    assert load_params(tmp_path).cross_hold_m == 37.5
    (tmp_path / "model.toml").write_text("[model]\ncross_hold_m = -1\n")
    with pytest.raises(InputError, match="cross_hold_m.*>= 0"):
        load_params(tmp_path)
    with pytest.raises(ValueError):
        ProcessNoise(cross_sigma_m2ps=-1.0)


def test_predicted_cross_track_spread_adds_the_cross_track_hold_at_the_profile_speed():
    """The predicted cross-track 95 % quantile is the particles' combined, as independent
    Gaussians, with 1.96 cross_sigma_m2ps / V, V the profile's speed at the predicted mean's
    along-path distance: halving the speed doubles the added std. Nothing else moves."""
    wp = np.array([[0.0, 0.0, 100.0], [0.0, 3000.0, 100.0]])
    profile = SpeedProfile(np.array([0.0, 300.0, 400.0]), np.array([20.0, 20.0, 30.0]))
    preds = []
    for c in (0.0, 60.0):
        f = ParticleFilter(path_geometry(wp), np.random.default_rng(4), n_particles=400,
                           noise=ProcessNoise(cross_sigma_m2ps=c), v_min=15.0, v_max=40.0, profile=profile)
        f.initialize([0.0, 0.0, 100.0], [0.0, 20.0, 0.0])
        preds.append(f.predict_horizon(30.0, 1.0))
    bare, held = preds
    z95 = 1.959963984540054
    v = profile.speed_at(bare.s_mean)
    assert v[0] == 20.0 and v[-1] == 30.0
    np.testing.assert_allclose(held.cross_q_m, np.hypot(bare.cross_q_m, z95 * 60.0 / v), rtol=1e-6)
    assert held.cross_q_m[0] > z95 * 3.0 - 1e-6 and held.cross_q_m[-1] < z95 * 2.0 + bare.cross_q_m[-1]
    np.testing.assert_array_equal(held.along_q_m, bare.along_q_m)
    np.testing.assert_array_equal(held.vert_q_m, bare.vert_q_m)
    np.testing.assert_array_equal(held.mean, bare.mean)
