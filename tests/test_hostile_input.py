"""Hostile scenario files: each one is one clear InputError naming the file and the key (exit 2
through `testbed check`, one line, no traceback, fast, small), never a crash, a hang or a run
that exhausts the machine.

Three parts: generated mutations of a valid scenario (hypothesis, in process), the named cases
of issue 14 (in process), and a representative subset of them through the command line.
"""

from __future__ import annotations

import copy
import json
import math
import os
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from testbed.errors import InputError
from testbed.scenario import estimate_run, load_scenario, parse_scenario
from testbed.scenario.limits import (MAX_ALTITUDE_ASL_M, MAX_MEMORY_BYTES, MAX_RUN_S, MAX_VERTICAL_WIND_MPS,
                                     MIN_HEIGHT_M, NAME_PATTERN, RANGES, WIND_FRACTION)

ROOT = Path(__file__).resolve().parents[1]
FILE = "hostile.toml"

VALID = {
    "name": "hostile",
    "description": "a valid scenario that the tests mutate",
    "duration_s": 60.0,
    "seed": 1,
    "origin": {"lat_deg": 37.41, "lon_deg": -6.0, "ground_m": 0.0},
    "environment": {"wind_mps": [1.0, 1.0, 0.0], "turbulence": "light"},
    "sensors": {"gps_position_sigma_m": 2.0, "gps_velocity_sigma_mps": 0.3, "rate_hz": 1.0},
    "predictor": {"particles": 200, "horizon_s": 30.0, "period_s": 1.0, "sample_s": 1.0},
    "separation": {"cell_m": 10.0, "safety_cells": 2.0, "minimum_m": 20.0, "spread": "encounter"},
    "planner": {"resolver": "paper", "margin_s": 1.0, "max_nodes": 2000, "max_time_s": 2.0},
    "uav": [
        {"id": "A", "aircraft": "rascal110", "cooperative": True, "min_speed_mps": 15.0, "max_speed_mps": 30.0,
         "initial_speed_mps": 20.0, "nominal_speed_mps": 20.0, "max_accel_mps2": 2.0, "altitude_m": 100.0,
         "start_s": 0.0, "waypoints": [[-500.0, 0.0], [500.0, 0.0]]},
        {"id": "B", "aircraft": "rascal110", "min_speed_mps": 15.0, "max_speed_mps": 30.0, "start_s": 5.0,
         "waypoints": [[0.0, -500.0, 120.0], [0.0, 0.0, 110.0], [0.0, 500.0, 120.0]]},
    ],
}
INTEGER_KEYS = {"seed", "predictor.particles", "planner.max_nodes"}
REQUIRED = {"duration_s", "uav", "uav.id", "uav.aircraft", "uav.min_speed_mps", "uav.max_speed_mps",
            "uav.waypoints"}


# --- a small TOML writer (the standard library only reads TOML) ----------------------------


def toml_value(v) -> str:
    """One TOML value: NaN and infinities as TOML's nan / inf, strings as basic strings."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(data: dict) -> str:
    """A document: scalars first, then [tables], then [[arrays of tables]]."""
    def is_table_array(v):
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)

    lines = [f"{k} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict) and not is_table_array(v)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f"{kk} = {toml_value(vv)}" for kk, vv in v.items()]
    for k, v in data.items():
        if is_table_array(v):
            for item in v:
                lines.append(f"[[{k}]]")
                lines += [f"{kk} = {toml_value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def test_the_writer_round_trips_the_valid_scenario():
    assert tomllib.loads(to_toml(VALID)) == VALID
    sc = parse_scenario(tomllib.loads(to_toml(VALID)), file=FILE)
    assert [u.id for u in sc.uavs] == ["A", "B"]


# --- mutations ------------------------------------------------------------------------------


def leaf_paths(node, path=()) -> list[tuple]:
    """Every path to a value (and to every table and list) of a parsed document."""
    out = [path] if path else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += leaf_paths(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += leaf_paths(v, path + (i,))
    return out


PATHS = leaf_paths(VALID)


def full_key(path: tuple) -> str:
    """The key an error names for a path: uav[1].waypoints[2] for a coordinate of that point,
    environment.wind_mps for a wind component, uav for a whole UAV table."""
    if path[0] == "uav" and len(path) == 2:
        return "uav"
    if path[:2] == ("environment", "wind_mps"):
        return "environment.wind_mps"
    key = ""
    for i, p in enumerate(path):
        if isinstance(p, int):
            if isinstance(path[i - 1], int):  # a coordinate: the error names its point
                break
            key += f"[{p}]"
        else:
            key += f".{p}" if key else p
    return key


def table_key(path: tuple) -> str:
    """The full key of the table at `path`: "origin", "uav[0]" ("" for the top)."""
    return "".join(f"[{p}]" if isinstance(p, int) else (f".{p}" if i else p) for i, p in enumerate(path))


def generic_key(path: tuple) -> str:
    """limits.RANGES's name of a path: uav.altitude_m for ("uav", 0, "altitude_m")."""
    return ".".join(p for p in path if isinstance(p, str))


def kind_of(v) -> str:
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, (int, float)):
        return "number"
    return type(v).__name__


def expected_key(path: tuple, old, new) -> str | None:
    """The key the error must name when a mutation is sure to be refused there: a value of
    another type, or a float where an integer is expected. None when the value may be valid or
    refused by a rule about another key."""
    if kind_of(old) != kind_of(new):
        return full_key(path)
    if generic_key(path) in INTEGER_KEYS and isinstance(new, float):
        return full_key(path)
    if isinstance(old, float) and isinstance(new, float) and not math.isfinite(new):
        return full_key(path)
    return None


BAD_NAMES = ["", ".", "..", "a/b", "../x", "x\x00y", "a" * 65, "-rf", ".hidden", "a b", "é", "a..b", "x\ny",
             "[red]x", "C:\\x"]
HOSTILE = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**64), max_value=2**64),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 0.0, -0.0, 1e-308, 1e308, -1e308, 0.001, 1e-4, 1e7, 1e12, 2**63 - 1, 10**9, 10**30,
                     -500.0, -100.0, 500.0]),
    st.text(max_size=20),
    st.sampled_from(BAD_NAMES),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.lists(st.integers(min_value=-(2**70), max_value=2**70), max_size=3),
    st.just([]),
    st.dictionaries(st.sampled_from(["a", "b"]), st.integers(), max_size=2),
)


@st.composite
def mutations(draw):
    """(data, path, old value, new value or None for a deletion, expected key or None)."""
    data = copy.deepcopy(VALID)
    path = draw(st.sampled_from(PATHS))
    parent = data
    for p in path[:-1]:
        parent = parent[p]
    old = parent[path[-1]]
    if draw(st.integers(0, 4)) == 0:  # delete the key (or the list element)
        del parent[path[-1]]
        required = generic_key(path) in REQUIRED and isinstance(path[-1], str)
        return data, path, old, None, full_key(path) if required else None
    new = draw(HOSTILE)
    parent[path[-1]] = new
    return data, path, old, new, expected_key(path, old, new)


def assert_one_clear_error(exc: InputError, file: str = FILE) -> None:
    message = str(exc)
    assert exc.key, message
    assert message.startswith(f"{file}: {exc.key}: "), message
    assert "\n" not in message and len(message) < 1000, message


def assert_rules_hold(sc) -> None:
    """What an accepted scenario must satisfy (the loader accepted it)."""
    ceiling = MAX_ALTITUDE_ASL_M - sc.origin.ground_m
    for u in sc.uavs:
        assert NAME_PATTERN.fullmatch(u.id) and ".." not in u.id
        assert MIN_HEIGHT_M <= u.altitude_m <= ceiling
        assert all(MIN_HEIGHT_M <= w[2] <= ceiling for w in u.waypoints)
        assert 0.0 <= u.start_s < sc.duration_s
    assert NAME_PATTERN.fullmatch(sc.name)
    east, north, up = sc.environment.wind_mps
    assert math.hypot(east, north) <= WIND_FRACTION * min(u.min_speed_mps for u in sc.uavs)
    assert abs(up) <= MAX_VERTICAL_WIND_MPS
    for key, rng in RANGES.items():
        if "." not in key:
            assert rng.contains(getattr(sc, key)), key
        elif not key.startswith("uav."):
            table, name = key.split(".")
            assert rng.contains(getattr(getattr(sc, table), name)), key
        else:
            assert all(rng.contains(getattr(u, key[4:])) for u in sc.uavs), key
    est = estimate_run(sc)
    assert est.memory_bytes <= MAX_MEMORY_BYTES and est.time_s <= MAX_RUN_S


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutations())
def test_mutated_scenarios_load_or_fail_with_one_clear_error(mutation):
    data, path, old, new, key = mutation
    parsed = tomllib.loads(to_toml(data))
    try:
        sc = parse_scenario(parsed, file=FILE)
    except InputError as exc:
        assert_one_clear_error(exc)
        if key is not None:
            assert exc.key == key, (path, old, new, str(exc))
        return
    assert key is None, (path, old, new)
    assert_rules_hold(sc)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from([p for p in PATHS if isinstance(p[-1], str) and not (p[0] == "uav" and len(p) == 1)]),
       st.sampled_from(["bogus", "speed", "Duration_s"]))
def test_an_unknown_key_anywhere_is_named(path, extra):
    data = copy.deepcopy(VALID)
    parent = data
    for p in path[:-1]:
        parent = parent[p]
    parent[extra] = 1.0
    with pytest.raises(InputError) as exc:
        parse_scenario(tomllib.loads(to_toml(data)), file=FILE)
    assert_one_clear_error(exc.value)
    prefix = table_key(path[:-1])
    assert exc.value.key == (f"{prefix}.{extra}" if prefix else extra)
    assert "unknown key" in str(exc.value)


# --- the named cases of issue 14 ------------------------------------------------------------


def _set(*path_and_value):
    *path, value = path_and_value

    def edit(data):
        node = data
        for p in path[:-1]:
            node = node[p]
        node[path[-1]] = value
        return data
    return edit


def _delete(*path):
    def edit(data):
        node = data
        for p in path[:-1]:
            node = node[p]
        del node[path[-1]]
        return data
    return edit


NAMED = {
    # case: (edit of VALID, key the error names, words it says)
    "altitude -500": (_set("uav", 0, "altitude_m", -500.0), "uav[0].altitude_m", "got -500"),
    "altitude 0": (_set("uav", 0, "altitude_m", 0), "uav[0].altitude_m", "got 0"),
    "3-D waypoint at -100 m": (_set("uav", 1, "waypoints", 1, 2, -100.0), "uav[1].waypoints[1]", "got -100"),
    "path above the ceiling": (_set("origin", "ground_m", 2950.0), "uav[0].altitude_m", "above sea level"),
    "particles 10**9": (_set("predictor", "particles", 10**9), "predictor.particles", "got 1000000000"),
    "particles 2**63-1": (_set("predictor", "particles", 2**63 - 1), "predictor.particles",
                          "got 9223372036854775807"),
    "particles 10**30": (_set("predictor", "particles", 10**30), "predictor.particles", "31 digits"),
    "particles beyond memory": (_set("predictor", "particles", 1_000_000), "predictor.particles",
                                "GiB of memory"),
    "cell_m 0.001": (_set("separation", "cell_m", 0.001), "separation.cell_m", "got 0.001"),
    "default threshold too small": (lambda d: _delete("separation", "minimum_m")(
        _set("separation", "safety_cells", 0.5)(_set("separation", "cell_m", 1.0)(d))),
        "separation.minimum_m", "safety_cells x cell_m = 0.5 x 1 = 0.5 m"),
    "horizon_s 1e7": (_set("predictor", "horizon_s", 1e7), "predictor.horizon_s", "got 1e+07"),
    "horizon not a multiple of sample_s": (_set("predictor", "horizon_s", 30.5), "predictor.horizon_s",
                                           "whole multiple of sample_s"),
    "gps sigma 1e12": (_set("sensors", "gps_position_sigma_m", 1e12), "sensors.gps_position_sigma_m", "got 1e+12"),
    "resolver bogus": (_set("planner", "resolver", "bogus"), "planner.resolver", "got 'bogus'"),
    "spread bogus": (_set("separation", "spread", "bogus"), "separation.spread", "got 'bogus'"),
    "wind 500 m/s": (_set("environment", "wind_mps", [500.0, 0.0, 0.0]), "environment.wind_mps", "got 500 m/s"),
    "vertical wind 5 m/s": (_set("environment", "wind_mps", [0.0, 0.0, 5.0]), "environment.wind_mps", "got 5 m/s"),
    "wind nan": (_set("environment", "wind_mps", [math.nan, 0.0, 0.0]), "environment.wind_mps", "got [nan, 0, 0]"),
    "start_s after duration_s": (_set("uav", 1, "start_s", 100.0), "uav[1].start_s", "got 100"),
    "rate_hz 1e-6": (_set("sensors", "rate_hz", 1e-6), "sensors.rate_hz", "got 1e-06"),
    "period_s 1e-4": (_set("predictor", "period_s", 1e-4), "predictor.period_s", "got 0.0001"),
    "period_s between guidance steps": (_set("predictor", "period_s", 0.3), "predictor.period_s", "guidance step"),
    "duration_s 1e7": (_set("duration_s", 1e7), "duration_s", "got 1e+07"),
    "duration_s nan": (_set("duration_s", math.nan), "duration_s", "got nan"),
    "duration_s -inf": (_set("duration_s", -math.inf), "duration_s", "got -inf"),
    "NUL in name": (_set("name", "ca\x00se"), "name", "got 'ca\\x00se'"),
    "300 characters in name": (_set("name", "x" * 300), "name", "(300 characters)"),
    "id with a slash": (_set("uav", 0, "id", "a/b"), "uav[0].id", "got 'a/b'"),
    "id ..": (_set("uav", 1, "id", ".."), "uav[1].id", "got '..'"),
    "aircraft path": (_set("uav", 0, "aircraft", "../../etc"), "uav[0].aircraft", "got '../../etc'"),
    "control characters in description": (_set("description", "red \x1b[31m"), "description", "control"),
    "no uav": (_delete("uav"), "uav", "missing required key"),
    "uav not tables": (_set("uav", 3), "uav", "[[uav]] tables"),
    "waypoint far away": (_set("uav", 0, "waypoints", 1, [5e5, 0.0]), "uav[0].waypoints[1]", "100000 m"),
    "a table for a number": (_set("duration_s", {"a": 1}), "duration_s", "got a table"),
}


def _write(tmp_path: Path, case: str, text: str) -> Path:
    path = tmp_path / f"{case.replace(' ', '_').replace('/', '_').replace('*', '')}.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("case", sorted(NAMED))
def test_named_cases_name_the_file_the_key_and_the_value(tmp_path, case):
    edit, key, words = NAMED[case]
    path = _write(tmp_path, case, to_toml(edit(copy.deepcopy(VALID))))
    with pytest.raises(InputError) as exc:
        load_scenario(path)
    assert_one_clear_error(exc.value, str(path))
    assert exc.value.key == key
    assert words in str(exc.value)


def _load_in_thread(path) -> tuple[bool, BaseException | None]:
    """(finished within 5 s, the exception raised) of load_scenario(path), without hanging the tests."""
    out: list[BaseException | None] = [None]

    def target():
        try:
            load_scenario(path)
        except BaseException as exc:  # noqa: BLE001 - reported to the test
            out[0] = exc

    t = threading.Thread(target=target, daemon=True)
    t.start()
    t.join(5.0)
    return not t.is_alive(), out[0]


def special_files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (1 << 20) + "\n" + to_toml(VALID))
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"name = \"\xff\xfe\"\n")
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 100_000)
    digits = tmp_path / "digits.toml"
    digits.write_text("duration_s = " + "9" * 5000 + "\n")
    return {"/dev/zero": (Path("/dev/zero"), "character device"), "fifo": (fifo, "a FIFO"),
            "directory": (tmp_path, "a directory"), "over 1 MiB": (big, "at most 1048576 bytes"),
            "not UTF-8": (binary, "UTF-8"), "nested too deeply": (deep, "nested too deeply"),
            "an integer of 5000 digits": (digits, "not valid TOML")}


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not Path("/dev/zero").exists(), reason="POSIX files")
def test_special_files_are_refused_at_once(tmp_path):
    for case, (path, words) in special_files(tmp_path).items():
        finished, exc = _load_in_thread(path)
        assert finished, f"{case}: load_scenario blocked"
        assert isinstance(exc, InputError), (case, exc)
        assert str(exc).startswith(f"{path}: ") and words in str(exc), (case, str(exc))


# --- through the command line ---------------------------------------------------------------

CLI_CASES = ["altitude -500", "3-D waypoint at -100 m", "particles 2**63-1", "particles beyond memory",
             "cell_m 0.001", "gps sigma 1e12", "resolver bogus", "wind 500 m/s", "start_s after duration_s",
             "period_s 1e-4", "duration_s nan", "NUL in name", "id with a slash"]


_MEASURED = ("import os, subprocess, sys\n"
             "p = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL)\n"
             "_, status, ru = os.wait4(p.pid, 0)\n"
             "print(os.waitstatus_to_exitcode(status), ru.ru_utime + ru.ru_stime, ru.ru_maxrss)\n")
"""Runs a command and prints its exit code, CPU time (s) and peak RSS (KiB). Linux keeps a
process's peak RSS across exec, and a child forked from this (large) test process starts with this
process's: the check is therefore started from this small interpreter, whose memory is its own."""


def _check(path: Path, *command: str) -> tuple[int, str, float, float, float]:
    """`python -m testbed.cli check PATH` (or `python -m testbed.cli COMMAND... PATH`) on this
    worktree: exit code, stderr, wall time (s), CPU time (s) and peak memory (MB) of that process
    alone (measured by `_MEASURED`)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    args = [*(command or ("check",)), str(path)]
    with open(path.parent / f"{path.name}.stderr", "w+b") as err:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", _MEASURED, sys.executable, "-m", "testbed.cli", *args],
                              stdout=subprocess.PIPE, stderr=err, env=env, cwd=ROOT, timeout=30.0)
        wall = time.perf_counter() - t0
        err.seek(0)
        stderr = err.read().decode("utf-8", "replace")
    code, cpu, peak_kib = proc.stdout.split()
    return int(code), stderr, wall, float(cpu), float(peak_kib) / 1024


class Baseline:
    """The cost of checking a valid file, measured now: the floor of any check on this machine.

    A hostile file must be refused in under 2 s of wall and CPU time. On a machine so loaded that
    starting the command line alone takes longer, the limit is twice what checking a valid file
    costs at that moment (measured again when a case exceeds it, since load comes and goes).
    A hang or a read of /dev/zero exceeds either by far (a check is killed after 30 s).
    """

    def __init__(self, folder: Path):
        self.good = folder / "good.toml"
        self.good.write_text(to_toml(VALID))
        self.measure()

    def measure(self) -> None:
        code, stderr, self.wall_s, self.cpu_s, _ = _check(self.good)
        assert code == 0, stderr

    def fast_enough(self, wall_s: float, cpu_s: float) -> bool:
        return wall_s < max(2.0, 2.0 * self.wall_s) and cpu_s < max(2.0, 2.0 * self.cpu_s)


@pytest.fixture(scope="module")
def baseline(tmp_path_factory) -> Baseline:
    return Baseline(tmp_path_factory.mktemp("good"))


def _assert_refused_like_a_tool(path: Path, key: str, baseline: Baseline, *command: str) -> str:
    code, stderr, wall, cpu, peak_mb = _check(path, *command)
    lines = stderr.splitlines()
    assert code == 2, stderr
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    assert str(path) in lines[0] and key in lines[0], lines[0]
    if not baseline.fast_enough(wall, cpu):
        baseline.measure()
    assert baseline.fast_enough(wall, cpu), (wall, cpu, baseline.wall_s, baseline.cpu_s)
    assert peak_mb < 500, peak_mb
    return lines[0]


@pytest.mark.parametrize("case", CLI_CASES)
def test_check_refuses_hostile_files_with_exit_2_and_one_line(tmp_path, baseline, case):
    edit, key, words = NAMED[case]
    path = _write(tmp_path, case, to_toml(edit(copy.deepcopy(VALID))))
    line = _assert_refused_like_a_tool(path, key, baseline)
    assert words in line  # the value shown survives the console


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not Path("/dev/zero").exists(), reason="POSIX files")
@pytest.mark.parametrize("case", ["/dev/zero", "fifo", "over 1 MiB", "nested too deeply"])
def test_check_refuses_special_files_at_once(tmp_path, baseline, case):
    path, words = special_files(tmp_path)[case]
    line = _assert_refused_like_a_tool(path, "", baseline)
    assert words in line


# --- --particles: the flag cannot pass what the scenario key could not ---------------------

PARTICLE_FLAGS = {
    "10**9": (10**9, "TiB of memory"),
    "2**63-1": (2**63 - 1, "TiB of memory"),
    "10**30": (10**30, "TiB of memory"),
    "10**400": (10**400, "expected an integer in [1, 1000000]"),  # too large for the estimate
    "one more than the key's range": (RANGES["predictor.particles"].hi + 1, "GiB of memory"),
    "the most the estimate allows, and one more": (None, "GiB of memory"),
}


@pytest.mark.parametrize("command", [("run", "--no-rrd"), ("batch", "--seeds", "0", "--no-rrd")])
@pytest.mark.parametrize("case", sorted(PARTICLE_FLAGS))
def test_particles_beyond_the_estimate_are_refused_before_anything_runs(tmp_path, baseline, command, case):
    value, words = PARTICLE_FLAGS[case]
    if value is None:  # the largest particle count the estimate accepts for VALID, plus one
        sc = parse_scenario(copy.deepcopy(VALID), file=FILE)
        lo, hi = 1, RANGES["predictor.particles"].hi
        while lo < hi:
            mid = (lo + hi + 1) // 2
            lo, hi = (mid, hi) if estimate_run(sc, particles=mid).memory_bytes <= MAX_MEMORY_BYTES else (lo, mid - 1)
        assert lo < RANGES["predictor.particles"].hi
        from testbed.cli.common import check_particles

        check_particles(sc, lo)  # the flag is as strict as the estimate, not stricter
        value = lo + 1
    path = tmp_path / "valid.toml"
    path.write_text(to_toml(VALID))
    out = tmp_path / "out"
    line = _assert_refused_like_a_tool(path, "--particles", baseline, *command, "--particles", str(value),
                                       "--out", str(out))
    assert line.startswith(f"error: {path}: --particles: ") and words in line, line
    assert str(value) in line
    assert not out.exists()  # nothing written, nothing flown
