"""The compiled propagator (testbed/predict/kernel.py) against its numpy reference
(FleetPropagator._integrate), and the float32 trigonometry it uses (testbed/predict/trig32.py).

The two engines do the same float32 operations in the same order and differ by the rounding of
their transcendental functions. Most particles then differ by 1e-4 m after 30 s; a particle
whose along-path distance lands on the other side of a node of a tabulated speed profile
(PROFILE_DS_M) gets the neighbouring node's command for one step (slope x 0.5 m, 0.01 m/s on the
benchmark's profiles) and ends up to 4 mm and 6e-4 m/s away (benchmarks/predict_speed.py's
fleet). The bounds below are those stated in docs/predictor.md ("Speed"), a little over twice
those worst cases."""

from __future__ import annotations

import dataclasses

import numba as nb
import numpy as np
import pytest

from testbed.guidance import path_geometry
from testbed.predict import kernel as K
from testbed.predict.filter import ParticleFilter
from testbed.predict.model import ModelParams, ParticleState, ProcessNoise
from testbed.predict.propagate import FleetPropagator
from testbed.predict.trig32 import asin32, atan32, sincos32
from testbed.profile import SpeedProfile
from testbed.schedule_tracking import PlannedSchedule, TrackingGains, tracking_command

F32 = np.float32
POSITION_TOL_M = 1e-2
"""Largest difference of a position or along-path distance (m) between the engines, 30 s."""
SPEED_TOL_MPS = 1.5e-3
"""Largest difference of an airspeed or speed command (m/s) between the engines, 30 s."""
HEADING_TOL_RAD = 1e-4


@nb.njit(error_model="numpy")
def _trig(x, s, c, t, a):
    for i in range(x.size):
        s[i], c[i] = sincos32(x[i])
        t[i] = atan32(x[i])
        a[i] = asin32(min(max(x[i], F32(-1.0)), F32(1.0)))


def _ulps(got, ref):
    return np.max(np.abs(got - ref) / np.spacing(np.abs(ref).astype(F32)).astype(float))


def test_float32_trigonometry_is_accurate_to_a_few_ulps():
    x = np.concatenate([np.linspace(-8192.0, 8192.0, 400_001), np.linspace(-3.0, 3.0, 200_001),
                        np.geomspace(1e-8, 1e6, 20_001), -np.geomspace(1e-8, 1e6, 20_001)]).astype(F32)
    s, c, t, a = (np.empty_like(x) for _ in range(4))
    _trig(x, s, c, t, a)
    xd = x.astype(float)
    small = np.abs(xd) <= 8192.0
    assert np.max(np.abs(s - np.sin(xd))[small]) < 1e-7
    assert np.max(np.abs(c - np.cos(xd))[small]) < 1e-7
    assert _ulps(t, np.arctan(xd)) <= 3.0
    inside = np.abs(xd) <= 1.0
    assert _ulps(a[inside], np.arcsin(xd[inside])) <= 3.0
    assert np.all(a[xd >= 1.0] == F32(np.pi / 2)) and np.all(a[xd <= -1.0] == -F32(np.pi / 2))


def _fleet(tracking: bool, cross_factor: float = 1.0):
    """Four vehicles on dog-legs with climbs and sharp turns (leg switches inside steps,
    saturated heading rates), two airframes (per-particle constants), non-constant profiles,
    gusts, a strong wind (the crab clip) and, under tracking, the acceleration limits.
    cross_factor != 1: the even vehicles' gust is anisotropic (that std across the heading
    over the std along it), the odd ones' isotropic."""
    limited = dataclasses.replace(ModelParams(), a_v=2.4, accel_max=0.8, decel_max=0.6)
    paths = [[(-400, 0, 100), (0, 0, 100), (0, 300, 115), (-200, 500, 115)],
             [(0, -400, 100), (0, 0, 100), (350, 50, 100)],
             [(300, 300, 120), (0, 0, 100), (-100, 400, 100)],
             [(-300, -300, 100), (300, 300, 100)]]
    filters = []
    for i, wp in enumerate(paths):
        geom = path_geometry(np.asarray(wp, dtype=float))
        prof = (SpeedProfile(np.array([0.0, 200.0, 450.0]), np.array([24.0, 16.0, 30.0])) if i % 2
                else SpeedProfile.constant(21.0))
        law = {}
        if tracking:
            law = dict(tracking=TrackingGains(0.15, 3.0), max_accel_mps2=1.5,
                       schedule=PlannedSchedule.issue(prof, 0.0, 0.0, 0.0))
        # the even vehicles' gust has the given cross factor, the odd ones' is isotropic
        noise = dataclasses.replace(ProcessNoise.for_turbulence("moderate"),
                                    gust_cross_factor=cross_factor if i % 2 == 0 else 1.0)
        f = ParticleFilter(geom, np.random.default_rng([7, i]), n_particles=300,
                           params=limited if i % 2 else ModelParams(),
                           noise=noise, v_min=15.0, v_max=32.0,
                           wind_mean=(9.0, -6.0) if i == 3 else (2.0, 1.0), profile=prof, **law)
        d = geom.unit_h[0]
        f.initialize(geom.start[0], np.array([20.0 * d[0] + 2.0, 20.0 * d[1] + 1.0, 0.0]))
        filters.append(f)
    return filters


def _run(filters, engine: str, n_steps=60, every=2):
    fs = filters
    prop = FleetPropagator([f.particle_vehicle for f in fs], [f.m for f in fs], 0.5,
                           [f.profile for f in fs], fs[0].tracking, [f.max_accel_mps2 for f in fs],
                           engine=engine)
    st = ParticleState.concat([f.state.copy() for f in fs])
    rngs = [np.random.default_rng([3, i]) for i in range(len(fs))]
    rec = prop.run(st, n_steps, rngs, sample_every=every, schedules=[f.schedule for f in fs],
                   t0_s=[f.t for f in fs])
    return st, rec


@pytest.mark.parametrize("tracking,cross_factor", [(False, 1.0), (True, 1.0), (False, 0.6), (True, 0.0)],
                         ids=["speed-hold", "schedule-tracking", "anisotropic-gust", "no-cross-gust"])
def test_compiled_engine_equals_the_numpy_reference_to_rounding(tracking, cross_factor):
    fs = _fleet(tracking, cross_factor)
    (ref, rec_ref), (fast, rec_fast) = _run(fs, "numpy"), _run(fs, "compiled")
    diff = lambda a, b: float(np.max(np.abs(np.asarray(a, float) - b)))  # noqa: E731
    for name in ("east", "north", "up"):
        assert diff(getattr(ref, name), getattr(fast, name)) < POSITION_TOL_M, name
    for name in ("v", "v_cmd"):
        assert diff(getattr(ref, name), getattr(fast, name)) < SPEED_TOL_MPS, name
    assert diff(ref.climb, fast.climb) < SPEED_TOL_MPS
    assert diff(np.angle(np.exp(1j * (ref.psi.astype(float) - fast.psi))), 0.0) < HEADING_TOL_RAD
    if cross_factor == 1.0:  # east and north normals: the gust is independent of the heading
        assert np.array_equal(ref.gust_e, fast.gust_e) and np.array_equal(ref.gust_n, fast.gust_n)
    else:  # turned by the heading at each knot, which differs by rounding
        assert diff(ref.gust_e, fast.gust_e) < SPEED_TOL_MPS and diff(ref.gust_n, fast.gust_n) < SPEED_TOL_MPS
        assert diff(ref.gust_e, ref.gust_e * 0.0) > 0.1  # there is a gust to compare
    assert np.array_equal(ref.leg, fast.leg) and ref.leg.max() >= 1  # turns were flown
    for a, b in zip(rec_ref, rec_fast):
        assert diff(a, b) < POSITION_TOL_M
    assert np.all(np.diff(rec_fast[3], axis=0) >= 0)


def _law_inputs(rng, n):
    """Random states whose speed law saturates every clip: the correction both ways (lags of
    +-40 m), the speed limits both ways (profile speeds 10-36 m/s) and the rate limit both ways
    (previous commands +-3 m/s off)."""
    s = rng.uniform(0.0, 1000.0, n).astype(F32)
    lag = rng.uniform(-40.0, 40.0, n)
    v_prof = rng.uniform(10.0, 36.0, n).astype(F32)
    v_prev = (v_prof + rng.uniform(-3.0, 3.0, n)).astype(F32)
    return s, lag, v_prof, v_prev


def _kernel_law(cfg, C, s_plan_v, vid, s, v_prof, v_prev):
    """kernel.track on particles with the given rows: the command (N,) float32."""
    n = s.size
    S = np.zeros((K.N_STATE, n), dtype=F32)
    W = np.zeros((K.N_WORK, n), dtype=F32)
    S[K.VC], W[K.SLEAD], W[K.VCMD] = v_prev, s, v_prof
    K.track(0, n, 0, s_plan_v[None, :], vid, S, C, W, cfg)
    return W[K.VCMD]


def _assert_saturated(gains, lag, v_prof, v_lo, v_hi, v_prev, a_step):
    """Each clip of the law acts on some inputs, both ways (float64 estimate, margins)."""
    corr = np.clip(gains.gain_per_s * lag, -gains.max_correction_mps, gains.max_correction_mps)
    assert np.any(corr == gains.max_correction_mps) and np.any(corr == -gains.max_correction_mps)
    v = v_prof + corr
    assert np.any(v < v_lo - 0.1) and np.any(v > v_hi + 0.1)
    v = np.clip(v, v_lo, v_hi)
    assert np.any(v > v_prev + a_step + 0.1) and np.any(v < v_prev - a_step - 0.1)


@pytest.mark.parametrize("gains", [TrackingGains(0.3, 5.0), TrackingGains(0.15, 3.0)])
def test_kernel_speed_law_equals_tracking_command_bit_for_bit(gains):
    """kernel.track_law (through kernel.track) against schedule_tracking.tracking_command, the
    truth's law: identical float32 bits on random inputs that saturate every clip, (a) with a
    real propagator's packed constants (gains and limits Python floats, the gains not
    float32-representable; a_max per vehicle, one inf), (b) with per-particle float32 speed
    and acceleration limits (10 % inf) and a step of 0.37 s."""
    rng = np.random.default_rng(13)
    fs = _fleet(True)
    max_accel = [1.5, np.inf, 0.7, 2.0]
    prop = FleetPropagator([f.particle_vehicle for f in fs], [f.m for f in fs], 0.5,
                           [f.profile for f in fs], gains, max_accel)
    kc = prop.kernel_constants()
    assert kc.cfg.tracking
    n, vid = int(prop.counts.sum()), np.repeat(np.arange(len(fs)), prop.counts)
    _, lag, v_prof, v_prev = _law_inputs(rng, n)
    s_plan_v = rng.uniform(0.0, 1000.0, len(fs)).astype(F32)
    s = (s_plan_v[vid] - lag).astype(F32)  # lags of +-40 m about each vehicle's planned distance
    ref = tracking_command(v_prof, s_plan_v[vid], s, gains, prop.v_min, prop.v_max,
                           v_prev_mps=v_prev, a_max_mps2=prop.a_max, dt_s=prop.h)
    got = _kernel_law(kc.cfg, kc.C, s_plan_v, vid, s, v_prof, v_prev)
    assert ref.dtype == got.dtype == F32
    assert np.array_equal(got.view(np.int32), ref.view(np.int32))
    _assert_saturated(gains, s_plan_v[vid].astype(float) - s, v_prof, 15.0, 32.0, v_prev,
                      prop.a_max * prop.h)
    # (b) per-particle limits and acceleration limits, one vehicle per particle
    m = 50_000
    s, lag, v_prof, v_prev = _law_inputs(rng, m)
    s_plan_m = (s + lag).astype(F32)
    v_lo = rng.uniform(14.3, 16.1, m).astype(F32)
    v_hi = rng.uniform(30.7, 33.3, m).astype(F32)
    a_max = np.where(rng.random(m) < 0.1, np.inf, rng.uniform(0.9, 2.1, m)).astype(F32)
    h = 0.37
    C = np.zeros((K.N_CONST, m), dtype=F32)
    C[K.VMIN], C[K.VMAX], C[K.ASTEP] = v_lo, v_hi, a_max * F32(h)  # as tracking_command forms them
    ref = tracking_command(v_prof, s_plan_m, s, gains, v_lo, v_hi, v_prev_mps=v_prev,
                           a_max_mps2=a_max, dt_s=h)
    got = _kernel_law(kc.cfg, C, s_plan_m, np.arange(m), s, v_prof, v_prev)
    assert np.array_equal(got.view(np.int32), ref.view(np.int32))
    _assert_saturated(gains, s_plan_m.astype(float) - s, v_prof, v_lo, v_hi, v_prev,
                      a_max.astype(float) * h)


def test_compiled_engine_without_records_and_without_gust():
    """filter.predict's use: no records (no final leg switch), the paper's wind (no gust)."""
    fs = _fleet(False)
    for f in fs:
        f.noise = ProcessNoise.paper()
        f.particle_vehicle = dataclasses.replace(f.particle_vehicle, noise=f.noise)
    out = {}
    for engine in ("numpy", "compiled"):
        st, rec = _run(fs, engine, n_steps=7, every=None)
        assert rec is None
        out[engine] = st
    ref, fast = out["numpy"], out["compiled"]
    assert np.array_equal(ref.leg, fast.leg)
    for name in ("east", "north", "up", "v"):
        assert float(np.max(np.abs(getattr(ref, name) - getattr(fast, name)))) < POSITION_TOL_M


def test_unknown_engine_is_refused():
    f = _fleet(False)[0]
    with pytest.raises(ValueError, match="engine"):
        FleetPropagator([f.particle_vehicle], [f.m], 0.5, [f.profile], engine="fortran")


def test_the_compiled_engine_gives_the_same_bits_on_one_thread_and_on_all():
    fs = _fleet(True)
    threads = nb.get_num_threads()
    try:
        nb.set_num_threads(1)
        one, rec_one = _run(fs, "compiled")
    finally:
        nb.set_num_threads(threads)
    every, rec_every = _run(fs, "compiled")
    for name in ("east", "north", "up", "psi", "v", "v_cmd", "gust_e", "gust_n", "leg"):
        assert np.array_equal(getattr(one, name), getattr(every, name)), name
    for a, b in zip(rec_one, rec_every):
        assert np.array_equal(a, b)
