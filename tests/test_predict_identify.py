"""Identification of the simplified model: recovery on synthetic data, the TOML file, JSBSim."""

from __future__ import annotations

import numpy as np
import pytest

from testbed.predict.identify import (
    StepResponse,
    fit,
    format_fit,
    rms_by_channel,
    simulate,
    write_model_toml,
)
from testbed.predict.model import ModelParams, load_params

TRUE = ModelParams(a_v=0.6, a_psi=0.9, a_h=0.15, a_hdot=0.8, turn_rate_max=0.2)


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


def test_written_file_is_read_by_the_predictor(tmp_path):
    res = fit(synthetic(TRUE, np.random.default_rng(2), 0.01))
    path = write_model_toml(tmp_path, res, source="synthetic")
    assert path == tmp_path / "model.toml"
    loaded = load_params(tmp_path)
    for name in ("a_v", "a_psi", "a_h", "a_hdot", "turn_rate_max"):
        assert getattr(loaded, name) == pytest.approx(getattr(res.params, name), rel=1e-5)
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
