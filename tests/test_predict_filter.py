"""The particle filter: weights, N_eff, resampling, determinism, horizon prediction outputs."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.monte_carlo import stratified_resample as fp_stratified
from filterpy.monte_carlo import systematic_resample as fp_systematic

from testbed.guidance import path_geometry
from testbed.predict.filter import ParticleFilter, Prediction, SensorModel, predict_horizon_batch
from testbed.predict.model import ParticleState, ProcessNoise
from testbed.predict.resample import (
    effective_size,
    residual_resample,
    stratified_resample,
    systematic_indices,
    systematic_resample,
)
from testbed.profile import SpeedProfile

LEG = np.array([[-500.0, 0.0, 100.0], [500.0, 0.0, 100.0]])
TURN = np.array([[-500.0, 0.0, 100.0], [0.0, 0.0, 100.0], [0.0, 600.0, 120.0]])


def make_filter(seed=0, m=500, path=LEG, noise=None, **kw):
    kw.setdefault("wind_mean", (1.0, 1.0))
    f = ParticleFilter(path_geometry(path), np.random.default_rng(seed), n_particles=m,
                       noise=noise or ProcessNoise(), v_min=15.0, v_max=40.0,
                       profile=SpeedProfile.constant(20.0), **kw)
    f.initialize(path[0], (21.0, 1.0, 0.0))
    return f


class _LegacyUniform:
    """Feeds the legacy global draws to our resamplers, as filterpy would consume them."""

    def random(self, size=None):
        return np.random.random(size)


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_resamplers_give_filterpy_indices_for_the_same_draws(seed):
    w = np.random.default_rng(seed).gamma(0.3, size=400)
    w /= w.sum()
    state = np.random.get_state()
    try:
        np.random.seed(seed)
        ref = fp_systematic(w)
        np.random.seed(seed)
        u = np.random.random()
        assert np.array_equal(systematic_indices(w, u), ref)
        np.random.seed(seed)
        ref_s = fp_stratified(w)
        np.random.seed(seed)
        assert np.array_equal(stratified_resample(w, _LegacyUniform()), ref_s)
    finally:
        np.random.set_state(state)


def test_resamplers_draw_from_the_generator_only():
    w = np.random.default_rng(3).random(300)
    w /= w.sum()
    for fn in (systematic_resample, stratified_resample, residual_resample):
        a = fn(w, np.random.default_rng(11))
        b = fn(w, np.random.default_rng(11))
        assert np.array_equal(a, b) and a.shape == (300,)
        assert a.min() >= 0 and a.max() < 300
    # residual keeps at least floor(M w) copies of every particle
    counts = np.bincount(residual_resample(w, np.random.default_rng(5)), minlength=300)
    assert np.all(counts >= np.floor(300 * w))
    # a degenerate weight vector resamples onto its one particle
    d = np.zeros(50)
    d[17] = 1.0
    assert np.all(systematic_resample(d, np.random.default_rng(0)) == 17)


def test_neff_is_inverse_sum_of_squared_normalised_weights():
    f = make_filter(resample_threshold=0.0)
    f.predict(1.0)
    f.update(f.mean() + np.array([3.0, -2.0, 1.0]), None)
    w = f.weights
    assert abs(w.sum() - 1.0) < 1e-12
    assert f.n_eff == pytest.approx(1.0 / np.sum(w ** 2), rel=1e-12)
    assert 1.0 <= f.n_eff <= f.m
    assert effective_size(np.full(10, 0.1)) == pytest.approx(10.0)


def test_resampling_happens_only_below_the_threshold():
    f = make_filter(resample_threshold=0.5, sensor=SensorModel(50.0, 30.0))
    f.predict(1.0)
    # a broad likelihood hardly changes the weights: no resampling
    assert f.update(f.mean(), None) is False
    assert f.n_resamples == 0 and f.n_eff >= 0.5 * f.m
    g = make_filter(resample_threshold=0.5, sensor=SensorModel(0.5, 0.05))
    g.predict(1.0)
    # a sharp likelihood collapses them: resampled, weights uniform again
    assert g.update(g.mean() + np.array([2.0, 0.0, 0.0]), None) is True
    assert g.n_resamples == 1
    np.testing.assert_allclose(g.weights, 1.0 / g.m)
    # with the threshold at zero it never resamples, however small N_eff gets
    h = make_filter(resample_threshold=0.0, sensor=SensorModel(0.5, 0.05))
    h.predict(1.0)
    assert h.update(h.mean() + np.array([2.0, 0.0, 0.0]), None) is False
    assert h.n_eff < 0.5 * h.m


def test_far_measurement_lowers_the_weight():
    f = make_filter(resample_threshold=0.0)
    f.predict(1.0)
    pos = f.state.pos
    z = pos[0] + np.array([0.5, 0.0, 0.0])
    f.update(z, None)
    d = np.linalg.norm(pos - z, axis=1)
    order = np.argsort(d)
    assert np.all(np.diff(f.weights[order]) <= 0)  # closer, heavier
    assert f.weights[order[-1]] < f.weights[order[0]] * 1e-3
    # a velocity measurement far from a particle's ground velocity lowers its weight too
    g = make_filter(resample_threshold=0.0)
    g.predict(1.0)
    gv = g.state.ground_velocity()
    g.update(g.state.pos.mean(axis=0), gv[3])
    dv = np.linalg.norm(gv - gv[3], axis=1)
    assert g.weights[3] > np.median(g.weights)
    assert g.weights[np.argmax(dv)] < g.weights[3]


def run_cycle(seed):
    f = make_filter(seed=seed, path=TURN)
    rng = np.random.default_rng(100)
    for k in range(5):
        f.predict(1.0)
        f.update(f.mean() + rng.normal(0, 2.0, 3), np.array([20.0, 1.0, 0.0]))
    return f.predict_horizon(30.0, 1.0)


def test_same_seed_same_prediction_bit_for_bit_and_different_seed_differs():
    a, b, c = run_cycle(3), run_cycle(3), run_cycle(4)
    for name in ("mean", "particles", "spread_max", "spread_q", "s_mean", "s_particles"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert not np.array_equal(a.mean, c.mean)
    assert not np.array_equal(a.particles, c.particles)


def test_prediction_shapes_and_does_not_touch_the_filter():
    f = make_filter(m=400, path=TURN)
    f.predict(1.0)
    before = f.state.copy()
    p = f.predict_horizon(30.0, 1.0, n_keep=50)
    assert isinstance(p, Prediction)
    assert p.t.shape == (31,) and p.t[0] == pytest.approx(1.0) and p.t[-1] == pytest.approx(31.0)
    assert p.mean.shape == (31, 3) and p.particles.shape == (31, 50, 3) and p.stride == 8
    assert p.spread_max.shape == p.spread_q.shape == p.s_mean.shape == (31,)
    assert p.s_particles.shape == (31, 400)
    assert np.all(p.spread_q <= p.spread_max) and p.sigma_max == p.spread_max.max()
    assert np.all(np.diff(p.s_particles, axis=0) >= 0)
    # with gusts the spread grows with the horizon
    assert p.spread_q[-1] > 3 * p.spread_q[1]
    for name in ("east", "north", "up", "psi", "v", "wind_e", "gust_e", "leg"):
        assert np.array_equal(getattr(f.state, name), getattr(before, name))
    # the quantile is the ceil(q M)-th smallest distance
    d = np.linalg.norm(p.particles[-1] - p.mean[-1], axis=1)
    assert p.spread_max[-1] >= d.max() - 1e-3


def test_paper_mode_keeps_each_wind_sample_and_spreads_less():
    paper = make_filter(noise=ProcessNoise.paper(), path=TURN, m=600)
    gm = make_filter(noise=ProcessNoise(), path=TURN, m=600)
    wind_before = paper.state.wind_e.copy()
    paper.predict(2.0)
    assert np.array_equal(paper.state.wind_e, wind_before)
    assert np.all(paper.state.gust_e == 0)
    p, g = paper.predict_horizon(30.0, 1.0), gm.predict_horizon(30.0, 1.0)
    assert p.spread_q[-1] < g.spread_q[-1]


def test_arrival_stats_on_a_straight_leg():
    f = ParticleFilter(path_geometry(LEG), np.random.default_rng(0), n_particles=50,
                       noise=ProcessNoise.zero(), wind_mean=(0.0, 0.0),
                       profile=SpeedProfile.constant(20.0))
    f.set_particles(ParticleState.uniform(50, (-500, 0, 100), psi=np.pi / 2, v=20.0), 10.0)
    p = f.predict_horizon(30.0, 1.0)
    mu, sd = p.arrival_stats(np.array([100.0, 300.0, 800.0]))
    np.testing.assert_allclose(mu, 10.0 + np.array([5.0, 15.0, 40.0]), atol=1e-3)
    np.testing.assert_allclose(sd, 0.0, atol=1e-3)
    mu0, _ = p.arrival_stats(0.0)
    assert mu0 == pytest.approx(10.0)
    assert np.isnan(p.arrival_stats(5000.0)[0])  # beyond the path's end
    assert p.arrived_fraction[-1] == 0.0  # 600 m of 1000 flown
    f.set_particles(ParticleState.uniform(50, (300, 0, 100), psi=np.pi / 2, v=20.0), 10.0)
    late = f.predict_horizon(30.0, 1.0)
    np.testing.assert_allclose(late.arrived_fraction, (late.t >= 20.0 - 1e-9).astype(float))
    # with noise the arrival times spread, more at farther positions
    g = make_filter(m=800)
    q = g.predict_horizon(30.0, 1.0)
    mu, sd = q.arrival_stats(np.array([200.0, 500.0]))
    assert 0 < sd[0] < sd[1] and mu[0] < mu[1]


def test_to_trajectory_modes():
    f = make_filter(path=TURN)
    p = f.predict_horizon(30.0, 1.0)
    enc = p.to_trajectory("UAV1", 15.0, 40.0, True, "encounter")
    pap = p.to_trajectory("UAV1", 15.0, 40.0, True, "paper")
    np.testing.assert_allclose(enc.spread_m, p.spread_q)
    np.testing.assert_allclose(pap.spread_m, np.full(31, p.sigma_max))
    assert enc.vehicle == "UAV1" and enc.v_max == 40.0 and enc.cooperative
    assert np.all(np.diff(enc.s) >= 0) and enc.pos.shape == (31, 3)
    with pytest.raises(ValueError):
        p.to_trajectory(mode="other")


def test_batch_prediction_matches_one_by_one():
    paths = [LEG, TURN, np.array([[0.0, -500.0, 80.0], [0.0, 500.0, 80.0]])]
    fa = [make_filter(seed=i, path=pth, m=300 + 100 * i) for i, pth in enumerate(paths)]
    fb = [make_filter(seed=i, path=pth, m=300 + 100 * i) for i, pth in enumerate(paths)]
    batch = predict_horizon_batch(fa, 30.0, 1.0)
    for f, pb in zip(fb, batch):
        ps = f.predict_horizon(30.0, 1.0)
        np.testing.assert_allclose(ps.mean, pb.mean, atol=1e-3)
        np.testing.assert_allclose(ps.spread_q, pb.spread_q, atol=1e-3)
        np.testing.assert_allclose(ps.s_particles, pb.s_particles, atol=1e-3)


def test_filter_tracks_a_vehicle_flying_its_leg():
    f = make_filter(m=1000, noise=ProcessNoise(gust_sigma=0.5), wind_mean=(1.0, 1.0))
    rng = np.random.default_rng(9)
    truth = np.array([-500.0, 0.0, 100.0])
    for k in range(15):
        truth = truth + np.array([21.0, 1.0, 0.0])  # 20 m/s east in a (1, 1) wind
        truth[1] = 0.0  # guidance keeps it on the leg; the wind is crabbed away
        f.predict(1.0)
        f.update(truth + rng.normal(0, 2.0, 3), np.array([21.0, 0.0, 0.0]) + rng.normal(0, 0.3, 3))
    assert np.linalg.norm(f.mean() - truth) < 3.0
    with pytest.raises(RuntimeError):
        ParticleFilter(path_geometry(LEG), np.random.default_rng(0)).predict(1.0)


def test_a_later_prediction_leaves_an_earlier_one_intact():
    f = make_filter(path=TURN, m=300)
    p1 = f.predict_horizon(30.0, 1.0, n_keep=300)
    kept = {k: getattr(p1, k).copy() for k in ("mean", "particles", "spread_q", "s_particles")}
    f.predict(1.0)
    p2 = f.predict_horizon(30.0, 1.0, n_keep=300)
    assert not np.array_equal(p2.mean, p1.mean)
    for k, v in kept.items():
        assert np.array_equal(getattr(p1, k), v), k


def test_batch_with_different_airframes_matches_one_by_one():
    from testbed.predict.model import ModelParams
    slow = ModelParams(a_v=0.4, a_psi=0.7, a_h=0.2, a_hdot=1.0, turn_rate_max=0.19)
    kinds = [(TURN, ModelParams()), (TURN, slow), (LEG, slow)]
    fa = [make_filter(seed=i, path=pth, m=300, params=pp) for i, (pth, pp) in enumerate(kinds)]
    fb = [make_filter(seed=i, path=pth, m=300, params=pp) for i, (pth, pp) in enumerate(kinds)]
    batch = predict_horizon_batch(fa, 30.0, 1.0)
    for f, pb in zip(fb, batch):
        ps = f.predict_horizon(30.0, 1.0)
        np.testing.assert_allclose(ps.mean, pb.mean, atol=1e-3)
        np.testing.assert_allclose(ps.s_particles, pb.s_particles, atol=1e-3)
    # the slower airframe turns later and wider
    assert not np.allclose(batch[0].mean, batch[1].mean, atol=1.0)


def _prediction_arrays(preds):
    return [getattr(p, k) for p in preds for k in ("mean", "particles", "spread_q", "s_particles")]


def test_propagator_cache_is_keyed_by_value_and_changes_no_result():
    from testbed.predict.propagate import PropagatorCache

    cache = PropagatorCache(size=2)
    ramp = SpeedProfile(np.array([0.0, 400.0]), np.array([25.0, 17.0]))
    same_ramp = SpeedProfile(np.array([0.0, 400.0]), np.array([25.0, 17.0]))
    cached = [make_filter(seed=i, path=TURN, m=300) for i in (0, 1)]
    fresh = [make_filter(seed=i, path=TURN, m=300) for i in (0, 1)]
    for profiles in ([ramp, ramp], [same_ramp, same_ramp], None):
        with_cache = predict_horizon_batch(cached, 30.0, 1.0, profiles, cache=cache)
        without = predict_horizon_batch(fresh, 30.0, 1.0, profiles)
        for a, b in zip(_prediction_arrays(with_cache), _prediction_arrays(without)):
            assert np.array_equal(a, b)
    # equal profiles (new objects) shared one entry; the filters' own constant profile another
    assert len(cache) == 2
    prop = cache.get([f.particle_vehicle for f in cached], [300, 300], 0.5, [ramp, ramp])
    assert cache.get([f.particle_vehicle for f in fresh], [300, 300], 0.5,
                     [same_ramp, same_ramp]) is prop
    assert cache.get([f.particle_vehicle for f in cached], [300, 300], 0.25, [ramp, ramp]) is not prop
    assert len(cache) == 2  # least recently used entry dropped
    slower = SpeedProfile(np.array([0.0, 400.0]), np.array([25.0, 16.0]))
    assert cache.get([f.particle_vehicle for f in cached], [300, 300], 0.5, [ramp, slower]) is not prop


def test_filter_state_is_declared_in_init():
    f = make_filter(path=TURN, m=200)
    names = set(vars(f))
    f.predict(1.0)
    f.predict(0.3)
    f.set_profile(SpeedProfile.constant(25.0))
    f.predict(1.0)
    f.predict_horizon(10.0, 1.0)
    assert set(vars(f)) == names
