"""Closed-loop behaviour of the airframes' JSBSim autopilots (aircraft/<name>/autopilot.xml).

Step responses on the rascal110 (the requirements of issue 2), the same loops on the aerosonde,
the environment (steady wind, Dryden turbulence) and the determinism of the truth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from testbed.errors import InputError
from testbed.sim.atmosphere import TURBULENCE_LEVELS
from testbed.sim.fdm import UavFdm, airframe_limits

ORIGIN = (37.41, -6.00, 0.0)
GUIDANCE_STEPS = 10  # 10 Hz set-point updates at dt = 0.01 s


def fly(name, v0, seconds, heading=0.0, altitude=100.0, airspeed=None, wind=(0.0, 0.0, 0.0),
        turbulence="none", seed=0):
    """Trim at (v0, 100 m, north), command the given set-points, record at 10 Hz.

    Returns (uav, dict of arrays t, v, h, psi, phi, pos).
    """
    uav = UavFdm(name, ORIGIN)
    uav.initialise([0.0, 0.0, 100.0], 0.0, v0, wind_enu_mps=wind, turbulence=turbulence, seed=seed)
    uav.set_commands(heading, altitude, v0 if airspeed is None else airspeed)
    rec = {k: [] for k in ("t", "v", "h", "psi", "phi", "pos", "vel")}
    for _ in range(int(round(seconds * 10))):
        uav.run(GUIDANCE_STEPS)
        s = uav.state()
        for k, x in zip(rec, (s.t_s, s.airspeed_mps, s.altitude_m, s.heading_rad, s.bank_rad,
                              s.pos_enu_m, s.vel_enu_mps)):
            rec[k].append(x)
    return uav, {k: np.array(x) for k, x in rec.items()}


def _heading_error_deg(psi, target):
    return np.degrees(np.angle(np.exp(1j * (psi - target))))


# --- the step responses required of the rascal110 -------------------------------------------

def test_airspeed_step_20_to_35():
    _, r = fly("rascal110", 20.0, 20.0, airspeed=35.0)
    after = r["t"] >= 10.0 - 1e-9
    assert np.all(np.abs(r["v"][after] - 35.0) <= 1.0), "not within 1 m/s of 35 m/s after 10 s"
    assert r["v"].max() - 35.0 <= 2.0, "overshoot above 2 m/s"
    assert np.abs(r["h"] - 100.0).max() < 1.0  # the altitude hold does not let go meanwhile


def test_airspeed_step_down_35_to_20():
    _, r = fly("rascal110", 35.0, 20.0, airspeed=20.0)
    assert np.all(np.abs(r["v"][r["t"] >= 10.0 - 1e-9] - 20.0) <= 1.0)
    assert 20.0 - r["v"].min() <= 2.0


def test_altitude_step_100_to_130():
    _, r = fly("rascal110", 25.0, 40.0, altitude=130.0)
    after = r["t"] >= 30.0 - 1e-9
    assert np.all(np.abs(r["h"][after] - 130.0) <= 2.0)
    assert r["h"].max() < 132.0
    assert np.abs(r["v"] - 25.0).max() < 2.0


@pytest.mark.parametrize("v0", [15.0, 25.0, 40.0])
def test_heading_change_90_deg_within_20_s_inside_bank_limit(v0):
    limit = airframe_limits("rascal110").bank_limit_deg
    _, r = fly("rascal110", v0, 25.0, heading=math.pi / 2)
    err = _heading_error_deg(r["psi"], math.pi / 2)
    assert np.all(np.abs(err[r["t"] >= 20.0 - 1e-9]) <= 2.0), "heading not reached within 20 s"
    assert np.degrees(np.abs(r["phi"]).max()) <= limit
    # the turn is taken the short way (clockwise, to the right)
    assert np.degrees(r["phi"].max()) > 20.0 and np.degrees(r["phi"].min()) > -5.0
    assert np.abs(r["h"] - 100.0).max() < 2.0


def test_heading_error_is_wrapped_to_the_short_turn():
    # from north to 350 deg: a 10 deg left turn, not a 350 deg right one
    _, r = fly("rascal110", 25.0, 10.0, heading=math.radians(350.0))
    assert np.degrees(r["phi"].max()) < 2.0
    assert np.all(np.abs(_heading_error_deg(r["psi"][-20:], math.radians(350.0))) < 1.0)
    # the same set-point written as -10 deg gives the same flight
    _, r2 = fly("rascal110", 25.0, 10.0, heading=math.radians(-10.0))
    np.testing.assert_allclose(r2["pos"], r["pos"], atol=1e-6)


# --- the second airframe ---------------------------------------------------------------------

def test_aerosonde_holds_its_loops():
    lim = airframe_limits("aerosonde")
    _, r = fly("aerosonde", 24.0, 25.0, heading=math.pi / 2, airspeed=28.0)
    assert np.all(np.abs(r["v"][r["t"] >= 10.0 - 1e-9] - 28.0) <= 1.0)
    assert np.all(np.abs(_heading_error_deg(r["psi"][r["t"] >= 20.0 - 1e-9], math.pi / 2)) <= 2.0)
    assert np.degrees(np.abs(r["phi"]).max()) <= lim.bank_limit_deg
    _, r = fly("aerosonde", 25.0, 40.0, altitude=130.0)
    assert np.all(np.abs(r["h"][r["t"] >= 30.0 - 1e-9] - 130.0) <= 2.0)


# --- environment -----------------------------------------------------------------------------

def test_steady_wind_is_east_north_up():
    # 5 m/s wind blowing to the east; the UAV holds heading north at 25 m/s airspeed
    _, r = fly("rascal110", 25.0, 20.0, wind=(5.0, 0.0, 0.0))
    np.testing.assert_allclose(r["vel"][-1, :2], [5.0, 25.0], atol=0.3)
    assert np.abs(r["v"] - 25.0).max() < 0.3
    assert r["pos"][-1, 0] > 90.0  # drifted ~100 m east in 20 s


def test_same_seed_gives_identical_truth_and_another_seed_differs():
    _, a = fly("rascal110", 25.0, 30.0, heading=1.0, turbulence="moderate", seed=7)
    _, b = fly("rascal110", 25.0, 30.0, heading=1.0, turbulence="moderate", seed=7)
    _, c = fly("rascal110", 25.0, 30.0, heading=1.0, turbulence="moderate", seed=8)
    assert np.array_equal(a["pos"], b["pos"]) and np.array_equal(a["v"], b["v"])
    assert np.abs(a["pos"] - c["pos"]).max() > 1.0


def test_reinitialising_one_fdm_reproduces_a_fresh_one():
    uav, a = fly("rascal110", 25.0, 20.0, turbulence="light", seed=3)
    uav.initialise([0.0, 0.0, 100.0], 0.0, 25.0, turbulence="light", seed=3)
    uav.set_commands(0.0, 100.0, 25.0)
    pos = []
    for _ in range(200):
        uav.run(GUIDANCE_STEPS)
        pos.append(uav.state().pos_enu_m)
    assert np.array_equal(np.array(pos), a["pos"])


def test_turbulence_raises_the_airspeed_variance():
    _, calm = fly("rascal110", 25.0, 40.0)
    sd = {}
    for level in ("light", "moderate", "severe"):
        _, r = fly("rascal110", 25.0, 40.0, turbulence=level, seed=1)
        sd[level] = r["v"].std()
        assert np.abs(r["pos"] - calm["pos"]).max() > 0.5  # turbulence on differs from off
    assert calm["v"].std() < 0.05
    assert calm["v"].std() * 5 < sd["light"] < sd["moderate"] < sd["severe"]


def test_turbulence_levels_and_seed_are_validated():
    assert TURBULENCE_LEVELS == ("none", "light", "moderate", "severe")
    uav = UavFdm("rascal110", ORIGIN)
    with pytest.raises(InputError, match="turbulence"):
        uav.initialise([0.0, 0.0, 100.0], 0.0, 25.0, turbulence="extreme")
    with pytest.raises(InputError, match="seed"):
        uav.initialise([0.0, 0.0, 100.0], 0.0, 25.0, turbulence="light", seed=-1)


def test_run_is_a_thin_loop_over_jsbsim():
    uav = UavFdm("rascal110", ORIGIN)
    uav.initialise([0.0, 0.0, 100.0], 0.0, 25.0)
    t0 = uav.state().t_s
    uav.run(250)
    assert uav.state().t_s == pytest.approx(t0 + 2.5, abs=1e-9)


@pytest.mark.parametrize("level,severity,w20_kt", [("light", 3, 15.0), ("moderate", 4, 30.0),
                                                   ("severe", 6, 45.0)])
def test_turbulence_level_sets_milspec_properties(level, severity, w20_kt):
    uav = UavFdm("rascal110", ORIGIN)
    uav.initialise([0.0, 0.0, 100.0], 0.0, 25.0, wind_enu_mps=(2.0, -1.0, 0.5), turbulence=level, seed=42)
    f = uav.fdm
    assert f["atmosphere/turb-type"] == 3
    assert f["atmosphere/turbulence/milspec/severity"] == severity
    w20_fps = f["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"]
    assert w20_fps == pytest.approx(w20_kt * 1.68781, rel=1e-4)
    assert f["atmosphere/randomseed"] == 42
    ft = 1.0 / 0.3048
    assert f["atmosphere/wind-east-fps"] == pytest.approx(2.0 * ft)
    assert f["atmosphere/wind-north-fps"] == pytest.approx(-1.0 * ft)
    assert f["atmosphere/wind-down-fps"] == pytest.approx(-0.5 * ft)
