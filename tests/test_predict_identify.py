"""Identification of the simplified model: recovery on synthetic data, the TOML file, JSBSim."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from testbed.predict.identify import (
    StepResponse,
    fit,
    format_fit,
    rms_by_channel,
    simulate,
    simulate_speeds,
    write_model_toml,
)
from testbed.predict.model import ModelParams, load_params

TRUE = ModelParams(a_v=0.6, a_psi=0.9, a_h=0.15, a_hdot=0.8, turn_rate_max=0.2)
LIMITED = dataclasses.replace(TRUE, a_v=2.0, accel_max=1.5, decel_max=0.8)


def synthetic(params: ModelParams, rng: np.random.Generator, noise: float) -> list[StepResponse]:
    t = np.arange(0.0, 40.0, 0.1)
    half = t >= 20.0
    out = []
    for v0 in (18.0, 28.0):
        cmd = np.where(half, v0 - 4.0, v0 + 5.0)
        r = StepResponse("speed", t, cmd, np.full_like(t, v0))
        out.append(r)
    for step in (1.2, -0.4):
        cmd = np.where(half, 0.0, step)
        out.append(StepResponse("heading", t, cmd, np.zeros_like(t)))
    for dz in (25.0, -15.0):
        cmd = np.where(half, 100.0, 100.0 + dz)
        out.append(StepResponse("altitude", t, cmd, np.full_like(t, 100.0), rate0=0.0))
    # replace the actual values by the true model's response plus measurement noise
    return [StepResponse(r.channel, r.t, r.cmd,
                         simulate(r, params) + noise * rng.standard_normal(r.t.size), r.rate0)
            for r in out]


def test_fit_recovers_known_parameters():
    data = synthetic(TRUE, np.random.default_rng(0), noise=0.02)
    res = fit(data)
    for name in ("a_v", "a_psi", "a_h", "a_hdot", "turn_rate_max"):
        assert getattr(res.params, name) == pytest.approx(getattr(TRUE, name), rel=0.05), name
    for ch in ("speed", "heading", "altitude"):
        assert res.rms[ch] < 0.03 < res.rms_start[ch]  # noise level, and the draft's is worse
    assert "a_psi" in format_fit(res)
    # the unlimited lag's data support no acceleration limit: both are left off
    assert res.unsupported == ("accel_max", "decel_max")
    assert math.isinf(res.params.accel_max) and math.isinf(res.params.decel_max)
    assert "not supported" in format_fit(res)


def test_fit_recovers_the_acceleration_limits():
    data = [r for r in synthetic(LIMITED, np.random.default_rng(3), noise=0.02)
            if r.channel == "speed"]
    res = fit(data)
    for name in ("a_v", "accel_max", "decel_max"):
        assert getattr(res.params, name) == pytest.approx(getattr(LIMITED, name), rel=0.05), name
    assert res.unsupported == () and res.rms["speed"] < 0.03
    lag_only = fit(data, limits=False)
    assert math.isinf(lag_only.params.accel_max) and math.isinf(lag_only.params.decel_max)
    assert lag_only.rms["speed"] > 5 * res.rms["speed"]


def test_fit_leaves_off_a_limit_the_data_never_reach():
    # decelerations limited, accelerations small enough never to reach the limit
    params = dataclasses.replace(LIMITED, accel_max=20.0)
    data = [r for r in synthetic(params, np.random.default_rng(4), noise=0.02)
            if r.channel == "speed"]
    res = fit(data)
    assert res.unsupported == ("accel_max",) and math.isinf(res.params.accel_max)
    assert res.params.decel_max == pytest.approx(0.8, rel=0.05)


def test_speeds_simulated_together_equal_one_by_one():
    t1, t2 = np.arange(0.0, 20.0, 0.1), np.arange(0.0, 12.0, 0.2)
    resps = [StepResponse("speed", t1, np.where(t1 < 8, 30.0, 18.0), np.full_like(t1, 20.0)),
             StepResponse("speed", t2, np.full_like(t2, 15.0), np.full_like(t2, 35.0)),
             StepResponse("speed", t1, np.full_like(t1, 25.0), np.full_like(t1, 24.0))]
    together = simulate_speeds(resps, LIMITED)
    for r, v in zip(resps, together):
        assert np.array_equal(v, simulate(r, LIMITED))
    # and the unlimited lag is the first-order response
    v = simulate(resps[1], TRUE)
    np.testing.assert_allclose(v, 15.0 + 20.0 * np.exp(-TRUE.a_v * t2), atol=1e-9)


def test_fit_keeps_defaults_for_channels_without_data():
    data = [r for r in synthetic(TRUE, np.random.default_rng(1), 0.0) if r.channel == "speed"]
    res = fit(data)
    assert res.params.a_v == pytest.approx(TRUE.a_v, rel=1e-3)
    assert res.params.a_psi == ModelParams().a_psi and set(res.rms) == {"speed"}


def test_simulated_heading_respects_the_rate_limit():
    t = np.arange(0.0, 10.0, 0.1)
    r = StepResponse("heading", t, np.full_like(t, 2.0), np.zeros_like(t))
    psi = simulate(r, TRUE)
    assert np.all(np.diff(psi) <= TRUE.turn_rate_max * 0.1 + 1e-12)
    assert psi[-1] == pytest.approx(2.0 - (2.0 - TRUE.turn_rate_max * 10.0), abs=0.3)


@pytest.mark.parametrize("params", [TRUE, LIMITED, dataclasses.replace(LIMITED, accel_max=20.0)])
def test_written_file_is_read_by_the_predictor(tmp_path, params):
    res = fit(synthetic(params, np.random.default_rng(2), 0.01))
    path = write_model_toml(tmp_path, res, source="synthetic")
    assert path == tmp_path / "model.toml"
    assert load_params(tmp_path) == res.params  # inf (no limit) included
    assert "rms_speed" in path.read_text()


def test_step_response_validation():
    with pytest.raises(ValueError):
        StepResponse("roll", np.arange(3.0), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError):
        StepResponse("speed", np.array([0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3))


@pytest.mark.slow
def test_fitted_model_beats_the_drafts_values_on_a_held_out_jsbsim_manoeuvre(tmp_path):
    flights = pytest.importorskip("testbed.run.identify")
    res, path = flights.identify_aircraft("rascal110", out=tmp_path / "model.toml")
    assert load_params(tmp_path) == res.params
    held = flights.held_out_flight("rascal110")
    fitted = rms_by_channel(held, res.params)
    draft = rms_by_channel(held, ModelParams())
    assert set(fitted) == {"speed", "heading", "altitude"}
    for ch in fitted:
        assert fitted[ch] < draft[ch], (ch, fitted[ch], draft[ch])
    # the Rascal's data support both limits, and with them the speed channel beats the
    # lag-only fit on the same flights on every held-out set (docs/predictor.md)
    assert res.unsupported == ()
    assert res.params.accel_max < 10.0 and res.params.decel_max < 10.0
    # the altitude hold in turbulence: 0.48-0.62 sigma_w at the test speeds (docs/autopilot.md)
    assert 0.45 < res.params.alt_hold_s < 0.75
    lag_only = fit(flights.training_flights("rascal110"), limits=False).params
    level = flights.held_out_speed_flights("rascal110")
    for resps in (held, level):
        with_limits = rms_by_channel(resps, res.params)["speed"]
        assert with_limits < rms_by_channel(resps, lag_only)["speed"]
        assert with_limits < rms_by_channel(resps, ModelParams())["speed"]
