"""Scenario files: the library is valid, every kind of bad input is one clear error (exit 2)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from testbed.errors import InputError
from testbed.resources import scenarios_dir
from testbed.scenario import load_scenario

LIBRARY = sorted(p.stem for p in scenarios_dir().glob("*.toml"))

GOOD = textwrap.dedent("""\
    duration_s = 30.0
    [separation]
    cell_m = 10.0
    [[uav]]
    id = "A"
    aircraft = "rascal110"
    min_speed_mps = 15.0
    max_speed_mps = 30.0
    initial_speed_mps = 20.0
    waypoints = [[0.0, 0.0], [500.0, 0.0]]
    [[uav]]
    id = "B"
    aircraft = "rascal110"
    min_speed_mps = 15.0
    max_speed_mps = 30.0
    waypoints = [[0.0, 100.0, 120.0], [500.0, 100.0, 120.0]]
    """)


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_library_has_the_required_scenarios():
    for name in ("paper_three_uav", "crossing_two", "head_on", "overtake", "ring_4", "ring_8",
                 "noncoop_intruder"):
        assert name in LIBRARY


@pytest.mark.parametrize("name", LIBRARY)
def test_library_scenarios_load_and_describe_themselves(name):
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.description
    assert len(sc.uavs) >= 2


def test_paper_scenario_follows_table_one():
    sc = load_scenario("paper_three_uav")
    u1, u2, u3 = sc.uavs
    assert u1.waypoints[0][:2] == (-500.0, 0.0) and u1.waypoints[-1][:2] == (500.0, 0.0)
    assert u2.waypoints[0][:2] == (0.0, -500.0) and u2.waypoints[-1][:2] == (0.0, 500.0)
    assert u3.waypoints[0][:2] == (-500.0, 300.0) and u3.waypoints[-1][:2] == (500.0, 300.0)
    assert (u1.max_speed_mps, u2.max_speed_mps, u3.max_speed_mps) == (40.0, 20.0, 40.0)
    assert all(u.min_speed_mps == 15.0 and u.initial_speed_mps == 15.0 for u in sc.uavs)
    assert sc.environment.wind_mps[:2] == (1.0, 1.0)
    assert sc.predictor.horizon_s == 30.0


def test_defaults_and_two_or_three_component_waypoints(tmp_path):
    sc = load_scenario(write(tmp_path, GOOD))
    assert sc.name == "case"
    a, b = sc.uavs
    assert a.waypoints[0] == (0.0, 0.0, 100.0)  # altitude_m default
    assert b.waypoints[0] == (0.0, 100.0, 120.0)
    assert b.initial_speed_mps == 15.0 and b.nominal_speed_mps == 15.0
    assert sc.separation.minimum_m == sc.separation.safety_cells * sc.separation.cell_m
    assert a.path_length_m == pytest.approx(500.0)


BAD_CASES = {
    # case: (edit applied to GOOD, key expected in the message, words expected)
    "unknown key": (lambda s: s.replace("duration_s = 30.0", "duration_s = 30.0\ndurations = 3"),
                    "durations", "unknown key"),
    "unknown uav key": (lambda s: s.replace('id = "A"', 'id = "A"\nspeed = 3'), "uav[0].speed", "unknown key"),
    "missing key": (lambda s: s.replace("duration_s = 30.0", ""), "duration_s", "missing"),
    "missing uav key": (lambda s: s.replace('aircraft = "rascal110"\nmin_speed_mps = 15.0\nmax_speed_mps = 30.0\n'
                                            'initial_speed_mps', 'min_speed_mps = 15.0\nmax_speed_mps = 30.0\n'
                                            'initial_speed_mps', 1), "uav[0].aircraft", "missing"),
    "wrong type": (lambda s: s.replace("duration_s = 30.0", 'duration_s = "long"'), "duration_s", "expected a number"),
    "non-finite": (lambda s: s.replace("cell_m = 10.0", "cell_m = nan"), "separation.cell_m", "finite"),
    "min above max": (lambda s: s.replace("min_speed_mps = 15.0\nmax_speed_mps = 30.0\ninitial",
                                          "min_speed_mps = 31.0\nmax_speed_mps = 30.0\ninitial", 1),
                      "uav[0].min_speed_mps", "at most"),
    "initial outside": (lambda s: s.replace("initial_speed_mps = 20.0", "initial_speed_mps = 35.0"),
                        "uav[0].initial_speed_mps", "within"),
    "one waypoint": (lambda s: s.replace("waypoints = [[0.0, 0.0], [500.0, 0.0]]", "waypoints = [[0.0, 0.0]]"),
                     "uav[0].waypoints", "at least two"),
    "waypoint length": (lambda s: s.replace("[500.0, 0.0]]", "[500.0, 0.0, 1.0, 2.0]]"),
                        "uav[0].waypoints[1]", "[east, north]"),
    "zero cell": (lambda s: s.replace("cell_m = 10.0", "cell_m = 0.0"), "separation.cell_m", "> 0"),
    "negative particles": (lambda s: s.replace("[separation]", "[predictor]\nparticles = -5\n[separation]"),
                           "predictor.particles", "> 0"),
    "turbulence level": (lambda s: s.replace("[separation]", '[environment]\nturbulence = "stormy"\n[separation]'),
                         "environment.turbulence", "moderate"),
    "unknown airframe": (lambda s: s.replace('aircraft = "rascal110"', 'aircraft = "no_such_plane"', 1),
                         "uav[0].aircraft", "no airframe"),
    "speed the airframe cannot fly": (lambda s: s.replace("max_speed_mps = 30.0", "max_speed_mps = 90.0", 1),
                                      "uav[0].max_speed_mps", "cannot fly"),
    "stock model without autopilot": (lambda s: s.replace('aircraft = "rascal110"', 'aircraft = "c172x"', 1),
                                     "uav[0].aircraft", "no testbed autopilot"),
    "duplicate ids": (lambda s: s.replace('id = "B"', 'id = "A"'), "uav[1].id", "duplicate"),
    "bool for number": (lambda s: s.replace("duration_s = 30.0", "duration_s = true"), "duration_s", "number"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_scenarios_name_file_key_and_expectation(tmp_path, case):
    edit, key, words = BAD_CASES[case]
    text = edit(GOOD)
    assert text != GOOD, "the edit must change the file"
    path = write(tmp_path, text)
    with pytest.raises(InputError) as exc:
        load_scenario(path)
    message = str(exc.value)
    assert str(path) in message
    assert key in message
    assert words in message
    assert "\n" not in message


def test_not_toml_and_missing_file(tmp_path):
    path = write(tmp_path, "this is = = not toml [")
    with pytest.raises(InputError, match="not valid TOML"):
        load_scenario(path)
    with pytest.raises(InputError, match="no such scenario"):
        load_scenario(tmp_path / "absent.toml")


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "testbed.cli", *args], capture_output=True, text=True,
                          timeout=120)


def test_check_command_exit_codes(tmp_path):
    ok = _cli("check", *[str(scenarios_dir() / f"{n}.toml") for n in LIBRARY])
    assert ok.returncode == 0, ok.stderr
    bad = write(tmp_path, BAD_CASES["duplicate ids"][0](GOOD), "dup.toml")
    notoml = write(tmp_path, "[[[", "broken.toml")
    res = _cli("check", str(bad), str(notoml))
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 2, res.stderr  # one line per error, no traceback
    assert "Traceback" not in res.stderr
    assert "dup.toml" in lines[0] and "uav[1].id" in lines[0]
    assert "broken.toml" in lines[1]
