"""The project's JSBSim airframes: files, limits, and level trim across their speed ranges."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from testbed.errors import InputError
from testbed.resources import aircraft_dir
from testbed.sim.fdm import UavFdm, airframe_limits, available_aircraft

ORIGIN = (37.41, -6.00, 0.0)


def test_both_airframes_are_available():
    names = available_aircraft()
    assert "rascal110" in names and "aerosonde" in names


@pytest.mark.parametrize("name", ["rascal110", "aerosonde"])
def test_airframe_files_are_self_contained(name):
    folder = aircraft_dir() / name
    root = ET.parse(folder / f"{name}.xml").getroot()
    assert root.tag == "fdm_config"
    assert root.find("output") is None, "airframes must not write JSBSim output files"
    for axis in ("LIFT", "DRAG", "SIDE", "ROLL", "PITCH", "YAW"):
        assert root.find(f"aerodynamics/axis[@name='{axis}']") is not None, axis
    engine = root.find("propulsion/engine")
    assert (folder / "Engines" / f"{engine.get('file')}.xml").is_file()
    assert (folder / "Engines" / f"{engine.find('thruster').get('file')}.xml").is_file()
    system = root.find("system")
    assert (folder / f"{system.get('file')}.xml").is_file()
    assert root.find("ground_reactions/contact") is not None
    assert root.find("mass_balance/emptywt") is not None


def test_limits_files():
    r = airframe_limits("rascal110")
    a = airframe_limits("aerosonde")
    assert (r.min_speed_mps, r.max_speed_mps) == (15.0, 40.0)
    # the second airframe has its own, narrower range inside the rascal's
    assert r.min_speed_mps < a.min_speed_mps < a.max_speed_mps < r.max_speed_mps
    assert 30.0 <= r.bank_limit_deg <= 35.0 and 30.0 <= a.bank_limit_deg <= 35.0
    assert airframe_limits("c172x") is None


def _level_flight(name: str, v: float, seconds: float = 10.0):
    uav = UavFdm(name, ORIGIN)
    uav.initialise(np.array([0.0, 0.0, 100.0]), math.radians(45.0), v)
    f = uav.fdm
    # the trim itself: JSBSim's residual accelerations are small
    assert abs(f["accelerations/udot-ft_sec2"]) < 0.05
    assert abs(f["accelerations/wdot-ft_sec2"]) < 0.05
    assert abs(f["accelerations/qdot-rad_sec2"]) < 0.01
    s0 = uav.state()
    assert s0.t_s == 0.0
    np.testing.assert_allclose(s0.pos_enu_m, [0.0, 0.0, 100.0], atol=0.01)
    assert abs(s0.airspeed_mps - v) < 1e-6
    rows = []
    for _ in range(int(seconds * 10)):
        uav.run(10)
        s = uav.state()
        rows.append((s.airspeed_mps, s.altitude_m, s.heading_rad, s.bank_rad, s.throttle))
    return uav, np.array(rows)


@pytest.mark.parametrize("name,v", [("rascal110", 15.0), ("rascal110", 25.0), ("rascal110", 40.0),
                                    ("aerosonde", 22.0), ("aerosonde", 26.0), ("aerosonde", 30.0)])
def test_trims_and_flies_level_at_100_m(name, v):
    uav, a = _level_flight(name, v)
    assert np.abs(a[:, 0] - v).max() < 0.3
    assert np.abs(a[:, 1] - 100.0).max() < 0.5
    assert np.degrees(np.abs(a[:, 2] - math.radians(45.0)).max()) < 0.5
    assert np.degrees(np.abs(a[:, 3]).max()) < 2.0
    assert np.all((a[:, 4] > 0.0) & (a[:, 4] < 0.95)), "level flight needs part throttle"
    s = uav.state()
    # 10 s on a 45 deg heading at v: ~v*10 m north-east
    dist = np.hypot(s.pos_enu_m[0], s.pos_enu_m[1])
    assert abs(dist - 10.0 * v) < 0.05 * 10.0 * v
    assert abs(math.atan2(s.pos_enu_m[0], s.pos_enu_m[1]) - math.radians(45.0)) < math.radians(1.0)


@pytest.mark.parametrize("name,v", [("rascal110", 12.0), ("rascal110", 45.0),
                                    ("aerosonde", 20.0), ("aerosonde", 35.0)])
def test_speed_outside_limits_is_a_clear_input_error(name, v):
    uav = UavFdm(name, ORIGIN)
    with pytest.raises(InputError, match=rf"{name} cannot fly {v:g} m/s.*speed range"):
        uav.initialise([0.0, 0.0, 100.0], 0.0, v)


def test_a_speed_below_the_stall_cannot_trim():
    uav = UavFdm("rascal110", ORIGIN)
    with pytest.raises(InputError, match="rascal110 cannot trim at 7 m/s"):
        uav.trim([0.0, 0.0, 100.0], 0.0, 7.0)


def test_unknown_aircraft_is_named():
    with pytest.raises(InputError, match="no_such_plane"):
        UavFdm("no_such_plane", ORIGIN)


def test_stock_model_loads_without_limits_or_autopilot():
    uav = UavFdm("c172x", ORIGIN)
    assert uav.limits is None
    with pytest.raises(InputError, match="no testbed autopilot"):
        uav.set_commands(0.0, 100.0, 50.0)


def test_bad_time_step():
    with pytest.raises(InputError, match="dt_s"):
        UavFdm("rascal110", ORIGIN, dt_s=0.0)
