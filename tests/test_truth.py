"""The truth fleet: path following, arrivals, determinism, turbulence, and `testbed fly`."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from testbed.scenario import load_scenario
from testbed.sim.fleet import Fleet


def _with(sc, **env):
    return dataclasses.replace(sc, environment=dataclasses.replace(sc.environment, **env))


def _fly(sc, seed, seconds=None):
    """The truth under constant airspeed set-points (speed hold): these tests are about the
    autopilot and the turbulence. Schedule tracking has its own (tests/test_schedule_tracking.py):
    at the paper's 15 m/s minimum it can only speed a UAV up, and UAVs drift ahead of their
    nominal arrival (docs/autopilot.md)."""
    sc = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, tracking="speed"))
    fleet = Fleet(sc, seed)
    fleet.run_until(sc.duration_s if seconds is None else seconds)
    return fleet


def _cross_track_rms(fleet, settle_s=15.0):
    out = {}
    for uid, tr in fleet.tracks.items():
        a = tr.arrays()
        keep = a["t"] >= a["t"][0] + settle_s
        out[uid] = float(np.sqrt(np.mean(a["cross_track"][keep] ** 2)))
    return out


@pytest.fixture(scope="module")
def paper():
    return load_scenario("paper_three_uav")


@pytest.fixture(scope="module")
def paper_moderate(paper):
    return _fly(_with(paper, turbulence="moderate"), seed=1)


def test_cross_track_in_calm_air(paper):
    fleet = _fly(_with(paper, turbulence="none", wind_mps=(0.0, 0.0, 0.0)), seed=0, seconds=60.0)
    rms = _cross_track_rms(fleet)
    assert max(rms.values()) <= 3.0, rms


def test_cross_track_in_moderate_turbulence(paper_moderate):
    rms = _cross_track_rms(paper_moderate)
    assert max(rms.values()) <= 10.0, rms


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_paper_uavs_arrive_within_ten_percent_of_nominal(paper, seed):
    # the scenario as defined (light turbulence, its 1 m/s wind); in moderate turbulence slow
    # longitudinal gusts (scale length ~260 m at 100 m) move a 15 m/s UAV +-15 % along its path
    fleet = _fly(paper, seed)
    for u in paper.uavs:
        arrival = fleet.arrival_s[u.id]
        assert arrival is not None, f"{u.id} did not arrive"
        nominal = u.start_s + u.nominal_duration_s
        assert abs(arrival - nominal) <= 0.1 * nominal, (u.id, arrival, nominal)


def test_airspeed_follows_the_nominal_speed(paper_moderate):
    # at 15 m/s the Rascal flies near idle and sheds gusts only through drag: docs/autopilot.md
    for uid, tr in paper_moderate.tracks.items():
        a = tr.arrays()
        keep = a["t"] > 10.0
        assert abs(np.mean(a["airspeed"][keep]) - 15.0) < 1.0, uid
        assert np.all(np.abs(a["airspeed_cmd"] - 15.0) < 1e-12)


def test_same_seed_same_truth_other_seed_other_truth(paper):
    sc = _with(paper, turbulence="moderate")
    a = _fly(sc, 7, 20.0).tracks["UAV1"].arrays()
    b = _fly(sc, 7, 20.0).tracks["UAV1"].arrays()
    c = _fly(sc, 8, 20.0).tracks["UAV1"].arrays()
    assert np.array_equal(a["pos"], b["pos"]) and np.array_equal(a["airspeed"], b["airspeed"])
    assert not np.array_equal(a["pos"], c["pos"])


def test_turbulence_raises_airspeed_variance(paper):
    calm = _fly(_with(paper, turbulence="none"), 3, 40.0).tracks["UAV1"].arrays()
    rough = _fly(_with(paper, turbulence="moderate"), 3, 40.0).tracks["UAV1"].arrays()
    keep = calm["t"] > 10.0
    assert np.var(rough["airspeed"][keep]) > 4.0 * np.var(calm["airspeed"][keep])


def test_late_start_and_leaving_the_airspace():
    sc = load_scenario("overtake")
    fleet = _fly(sc, 0, 12.0)
    fast = fleet.tracks["FAST"].arrays()
    assert fast["t"][0] == pytest.approx(10.0)
    np.testing.assert_allclose(fast["pos"][0, :2], sc.uav("FAST").waypoints[0][:2], atol=1.0)


def test_fly_command_writes_metrics_and_a_valid_recording(tmp_path):
    # crossing_two in calm air: both reach the crossing at t = 30 s, a certain loss of separation
    from testbed.resources import scenarios_dir

    text = (scenarios_dir() / "crossing_two.toml").read_text().replace('turbulence = "moderate"',
                                                                       'turbulence = "none"')
    assert 'turbulence = "none"' in text
    (tmp_path / "crossing_two.toml").write_text(text)
    res = subprocess.run([sys.executable, "-m", "testbed.cli", "fly", str(tmp_path / "crossing_two.toml"),
                          "--seed", "2", "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert res.returncode in (0, 1), res.stderr
    metrics = json.loads((tmp_path / "crossing_two-s2.json").read_text())
    assert metrics["resolver"] == "none" and metrics["avoidance"] is False
    assert metrics["seed"] == 2 and metrics["scenario"] == "crossing_two"
    # the two UAVs reach the crossing together: without avoidance they lose separation
    assert metrics["los_events"] >= 1 and metrics["status"] == "los" and res.returncode == 1
    assert {u["id"] for u in metrics["uavs"]} == {"A", "B"}
    assert all(u["arrival_s"] is not None for u in metrics["uavs"])
    rrd = tmp_path / "crossing_two-s2.rrd"
    assert metrics["rrd"] == str(rrd) and rrd.stat().st_size > 10_000
    verify = subprocess.run(["rerun", "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr
