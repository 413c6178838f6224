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
from testbed.predict.filter import ParticleFilter
from testbed.predict.model import ModelParams, ParticleState, ProcessNoise
from testbed.predict.propagate import FleetPropagator
from testbed.predict.trig32 import asin32, atan32, sincos32
from testbed.profile import SpeedProfile
from testbed.schedule_tracking import PlannedSchedule, TrackingGains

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


def _fleet(tracking: bool):
    """Four vehicles on dog-legs with climbs and sharp turns (leg switches inside steps,
    saturated heading rates), two airframes (per-particle constants), non-constant profiles,
    gusts, a strong wind (the crab clip) and, under tracking, the acceleration limits."""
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
        f = ParticleFilter(geom, np.random.default_rng([7, i]), n_particles=300,
                           params=limited if i % 2 else ModelParams(),
                           noise=ProcessNoise.for_turbulence("moderate"), v_min=15.0, v_max=32.0,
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


@pytest.mark.parametrize("tracking", [False, True], ids=["speed-hold", "schedule-tracking"])
def test_compiled_engine_equals_the_numpy_reference_to_rounding(tracking):
    fs = _fleet(tracking)
    (ref, rec_ref), (fast, rec_fast) = _run(fs, "numpy"), _run(fs, "compiled")
    diff = lambda a, b: float(np.max(np.abs(np.asarray(a, float) - b)))  # noqa: E731
    for name in ("east", "north", "up"):
        assert diff(getattr(ref, name), getattr(fast, name)) < POSITION_TOL_M, name
    for name in ("v", "v_cmd"):
        assert diff(getattr(ref, name), getattr(fast, name)) < SPEED_TOL_MPS, name
    assert diff(ref.climb, fast.climb) < SPEED_TOL_MPS
    assert diff(np.angle(np.exp(1j * (ref.psi.astype(float) - fast.psi))), 0.0) < HEADING_TOL_RAD
    assert np.array_equal(ref.gust_e, fast.gust_e) and np.array_equal(ref.gust_n, fast.gust_n)
    assert np.array_equal(ref.leg, fast.leg) and ref.leg.max() >= 1  # turns were flown
    for a, b in zip(rec_ref, rec_fast):
        assert diff(a, b) < POSITION_TOL_M
    assert np.all(np.diff(rec_fast[3], axis=0) >= 0)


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
