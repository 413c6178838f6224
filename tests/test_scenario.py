"""Scenario files: the library is valid, every kind of bad input is one clear error (exit 2)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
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


SCALE = ("lanes_32", "lanes_64")
"""The library's scale scenarios (issue 13): built to be large, checked against the budget apart."""


def test_library_has_the_required_scenarios():
    for name in ("paper_three_uav", "crossing_two", "head_on", "overtake", "ring_4", "ring_8",
                 "noncoop_intruder", "lanes_8", "ring_16", *SCALE):
        assert name in LIBRARY


@pytest.mark.parametrize("name,per_family", [("lanes_32", 16), ("lanes_64", 32)])
def test_lane_scenarios_cross_two_families_of_parallel_lanes(name, per_family):
    sc = load_scenario(name)
    east = [u for u in sc.uavs if u.id.startswith("E")]
    north = [u for u in sc.uavs if u.id.startswith("N")]
    assert len(east) == len(north) == per_family and len(sc.uavs) == 2 * per_family
    assert sc.predictor.particles == 1000 and sc.separation.minimum_m == 20.0
    ys = sorted(u.waypoints[0][1] for u in east)
    xs = sorted(u.waypoints[0][0] for u in north)
    assert ys == xs  # the two families share their lane positions: lane i meets lane i at the diagonal
    gaps = np.diff(ys)
    assert np.allclose(gaps, gaps[0]) and gaps[0] > 2 * 90.0 + sc.separation.minimum_m  # the file's reason
    for u in east:
        assert u.waypoints[0][1] == u.waypoints[-1][1] and u.waypoints[0][0] < u.waypoints[-1][0]
    for u in north:
        assert u.waypoints[0][0] == u.waypoints[-1][0] and u.waypoints[0][1] < u.waypoints[-1][1]
    # lane i of each family reaches the diagonal crossing at the same time: the collisions
    for e, n in zip(sorted(east, key=lambda u: u.waypoints[0][1]), sorted(north, key=lambda u: u.waypoints[0][0])):
        c = e.waypoints[0][1]
        assert (c - e.waypoints[0][0]) / e.nominal_speed_mps == pytest.approx((c - n.waypoints[0][1]) / n.nominal_speed_mps)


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
                     "uav[0].waypoints", "expected 2 to 1000 waypoints, got 1"),
    "waypoint length": (lambda s: s.replace("[500.0, 0.0]]", "[500.0, 0.0, 1.0, 2.0]]"),
                        "uav[0].waypoints[1]", "[east, north]"),
    "zero cell": (lambda s: s.replace("cell_m = 10.0", "cell_m = 0.0"), "separation.cell_m", "in [1, 500] m"),
    "negative particles": (lambda s: s.replace("[separation]", "[predictor]\nparticles = -5\n[separation]"),
                           "predictor.particles", "got -5"),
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


# --- one source of defaults, choices from the Literal types, limits documented ------------------

FULL = textwrap.dedent("""\
    name = "full"
    description = "every key of the format"
    duration_s = 60.0
    seed = 3
    [origin]
    lat_deg = 37.41
    lon_deg = -6.0
    ground_m = 20.0
    [environment]
    wind_mps = [1.0, 0.5, 0.0]
    turbulence = "light"
    [sensors]
    gps_position_sigma_m = 2.0
    gps_velocity_sigma_mps = 0.3
    rate_hz = 1.0
    [predictor]
    particles = 100
    horizon_s = 30.0
    period_s = 1.0
    sample_s = 1.0
    cross_track = "hold"
    [separation]
    cell_m = 10.0
    safety_cells = 2
    minimum_m = 20.0
    spread = "paper"
    carry_s = 15.0
    boxes = "cells"
    [planner]
    resolver = "fcfs"
    margin_s = 1.0
    max_nodes = 500
    max_time_s = 1.0
    [[uav]]
    id = "A"
    aircraft = "rascal110"
    cooperative = false
    min_speed_mps = 15.0
    max_speed_mps = 30.0
    initial_speed_mps = 20.0
    nominal_speed_mps = 25.0
    max_accel_mps2 = 1.5
    altitude_m = 120.0
    start_s = 2.0
    waypoints = [[0.0, 0.0], [500.0, 0.0, 150.0]]
    """)


def _numeric_keys(table: dict, prefix: str = "") -> list[str]:
    """Generic keys ("uav.altitude_m") of the numbers of a parsed file (not of lists)."""
    out = []
    for k, v in table.items():
        if isinstance(v, dict):
            out += _numeric_keys(v, f"{prefix}{k}.")
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            out += _numeric_keys(v[0], f"{prefix}{k}.")
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out.append(f"{prefix}{k}")
    return out


def test_every_key_of_the_format_loads_and_every_number_has_a_documented_limit(tmp_path):
    import tomllib

    from testbed.scenario.limits import RANGES

    sc = load_scenario(write(tmp_path, FULL))
    assert (sc.planner.resolver, sc.separation.spread, sc.predictor.particles) == ("fcfs", "paper", 100)
    assert sc.predictor.cross_track == "hold" and load_scenario(write(tmp_path, GOOD)).predictor.cross_track == "gust"
    assert sc.separation.boxes == "cells" and load_scenario(write(tmp_path, GOOD)).separation.boxes == "path"
    assert sc.uavs[0].waypoints == ((0.0, 0.0, 120.0), (500.0, 0.0, 150.0))
    numeric = _numeric_keys(tomllib.loads(FULL))
    assert len(numeric) == 26
    assert sorted(set(numeric) - set(RANGES)) == []
    doc = (Path(__file__).parents[1] / "docs" / "interfaces.md").read_text(encoding="utf-8")
    undocumented = [k for k in RANGES if f"`{k}`" not in doc and f"`{k.replace('uav.', 'uav[i].')}`" not in doc]
    assert undocumented == []


def test_uav_defaults_are_the_schema_defaults(tmp_path):
    from testbed.config import default_of
    from testbed.scenario import Uav

    a, b = load_scenario(write(tmp_path, GOOD)).uavs
    for u in (a, b):
        for key in ("cooperative", "max_accel_mps2", "altitude_m", "start_s"):
            assert getattr(u, key) == default_of(Uav, key)
    assert (default_of(Uav, "cooperative"), default_of(Uav, "max_accel_mps2"), default_of(Uav, "altitude_m"),
            default_of(Uav, "start_s")) == (True, 2.0, 100.0, 0.0)
    assert b.initial_speed_mps == b.min_speed_mps == 15.0  # initial defaults to the minimum
    assert a.nominal_speed_mps == a.initial_speed_mps == 20.0  # nominal defaults to the initial


def test_minimum_separation_defaults_to_safety_cells_times_cell(tmp_path):
    sc = load_scenario(write(tmp_path, GOOD.replace("cell_m = 10.0", "cell_m = 4.0\nsafety_cells = 3")))
    assert sc.separation.minimum_m == 12.0
    sc = load_scenario(write(tmp_path, GOOD.replace("cell_m = 10.0", "cell_m = 4.0\nminimum_m = 20.0")))
    assert sc.separation.minimum_m == 20.0


def test_the_choices_are_the_literal_types():
    from typing import get_args

    from testbed.config import ResolverName, SpreadMode, Turbulence
    from testbed.scenario import SPREAD_MODES
    from testbed.turbulence import TURBULENCE_LEVELS

    assert SPREAD_MODES == get_args(SpreadMode) and TURBULENCE_LEVELS == get_args(Turbulence)
    assert "bogus" not in get_args(ResolverName)


@pytest.mark.parametrize("table,key", [("planner", "resolver"), ("separation", "spread"),
                                       ("environment", "turbulence"), ("predictor", "cross_track"),
                                       ("separation", "boxes")])
def test_check_refuses_an_unknown_choice_naming_file_and_full_key(tmp_path, table, key):
    path = write(tmp_path, GOOD.replace("[separation]", f'[{table}]\n{key} = "bogus"\n[separation]')
                 if table != "separation" else GOOD.replace("[separation]", f'[separation]\n{key} = "bogus"'),
                 f"{key}.toml")
    res = _cli("check", str(path))
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert str(path) in lines[0] and f"{table}.{key}" in lines[0] and "'bogus'" in lines[0]


def test_guidance_step_is_the_fleets():
    from testbed.config import GUIDANCE_STEP_S
    from testbed.sim.fleet import DEFAULT_GUIDANCE_HZ

    assert GUIDANCE_STEP_S == pytest.approx(1.0 / DEFAULT_GUIDANCE_HZ, rel=1e-12)


# --- the estimate of what a run needs -------------------------------------------------------


def test_library_scenarios_are_far_inside_the_budget():
    from testbed.scenario import estimate_run
    from testbed.scenario.limits import MAX_MEMORY_BYTES, MAX_RUN_S

    for name in LIBRARY:
        est = estimate_run(load_scenario(name))
        if name in SCALE:  # 64 UAVs x 1000 particles: inside the budget, though not as far
            assert 0 < est.memory_bytes < MAX_MEMORY_BYTES / 3, name
            assert 0 < est.time_s < MAX_RUN_S / 25, name
            continue
        assert 0 < est.memory_bytes < MAX_MEMORY_BYTES / 20, name
        assert 0 < est.time_s < MAX_RUN_S / 100, name


def test_estimate_counts_particles_uavs_and_samples():
    from testbed.scenario import estimate_run
    from testbed.scenario.budget import BYTES_PER_PARTICLE, BYTES_PER_PARTICLE_SAMPLE

    sc = load_scenario("paper_three_uav")  # 3 UAVs flying together, horizon 30 s sampled every 1 s
    one, two = estimate_run(sc, particles=1000), estimate_run(sc, particles=2000)
    grow = two.memory[0].amount - one.memory[0].amount
    assert grow == 1000 * 3 * (31 * BYTES_PER_PARTICLE_SAMPLE + BYTES_PER_PARTICLE)
    assert two.time[1].amount == pytest.approx(2 * one.time[1].amount)


def test_budget_refusals_name_the_key_and_the_estimate():
    import dataclasses

    from testbed.scenario import check_budget

    sc = load_scenario("paper_three_uav")
    with pytest.raises(InputError) as exc:
        check_budget(sc, particles=1_000_000)
    assert exc.value.key == "predictor.particles"
    assert "GiB of memory" in str(exc.value) and "particles x UAVs x horizon samples" in str(exc.value)
    assert "expected at most 2 GiB" in str(exc.value)
    slow = dataclasses.replace(sc, duration_s=3600.0, predictor=dataclasses.replace(
        sc.predictor, horizon_s=600.0, period_s=0.2, sample_s=10.0))
    long_paths = tuple(dataclasses.replace(u, waypoints=((-50_000.0, u.waypoints[0][1], 100.0),
                                                         (50_000.0, u.waypoints[0][1], 100.0)))
                       for u in slow.uavs)
    with pytest.raises(InputError) as exc:
        check_budget(dataclasses.replace(slow, uavs=long_paths), particles=20_000)
    assert exc.value.key == "predictor.particles" and "of wall time" in str(exc.value)


def test_overrides_change_a_setting_as_the_file_would_and_meet_its_checks(tmp_path):
    """`load_scenario(path, overrides=[...])` (a study's `--set`): the value is merged into the
    file's table and validated there (the error names the file and the full key), malformed
    overrides name the flag, and the file itself is not touched."""
    path = write(tmp_path, GOOD)
    before = path.read_text()
    sc = load_scenario(path, overrides=["planner.margin_s=0.5", "planner.improve=false", 'separation.boxes="cells"'])
    assert (sc.planner.margin_s, sc.planner.improve, sc.separation.boxes) == (0.5, False, "cells")
    assert load_scenario(path).planner == load_scenario(path, overrides=[]).planner
    with pytest.raises(InputError) as exc:
        load_scenario(path, overrides=["planner.margin_s=-1"])
    assert exc.value.file == str(path) and exc.value.key == "planner.margin_s"
    for bad in ("planner.margin_s", "uav.altitude_m=5", "planner.margin_s=fast", "margin_s=1"):
        with pytest.raises(InputError) as exc:
            load_scenario(path, overrides=[bad])
        assert exc.value.key == "--set", bad
    assert path.read_text() == before
