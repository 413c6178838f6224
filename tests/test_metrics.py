"""Separation metrics: closest approach between samples, LoS events, status precedence; the typed
metrics record and its file; a run that fails inside is a failed run whose metrics are written."""

from __future__ import annotations

import dataclasses
import json
import os
import stat

import numpy as np
import pytest

from testbed.errors import InputError, InternalError
from testbed.run.metrics import build_metrics, failed_record, pair_separation, status_of, write_json_atomic
from testbed.run.results import REQUIRED_KEYS, RunSettings, metrics_problem, scenario_sha256
from testbed.scenario import load_scenario


def test_closest_approach_between_samples_is_found():
    # two vehicles crossing at the origin exactly half-way between two 1 s samples
    t = np.array([0.0, 1.0, 2.0])
    a = np.array([[-30.0, 0, 100], [-10.0, 0, 100], [10.0, 0, 100]])
    b = np.array([[0.0, -30, 100], [0.0, -10, 100], [0.0, 10, 100]])
    p = pair_separation("a", t, a, "b", t, b)
    assert min(p.distance_m) == pytest.approx(np.hypot(10, 10))
    assert p.min_m == pytest.approx(0.0, abs=1e-9)
    assert p.at_s == pytest.approx(1.5)


def test_only_common_times_count():
    a_t = np.arange(0.0, 10.0, 1.0)
    b_t = np.arange(5.0, 20.0, 1.0)
    a = np.zeros((a_t.size, 3))
    b = np.zeros((b_t.size, 3)) + [100.0, 0, 0]
    b[:, 0] -= (b_t - 5.0) * 10.0  # closes in by 10 m/s from 100 m at t=5
    p = pair_separation("a", a_t, a, "b", b_t, b)
    assert p.t[0] == 5.0 and p.t[-1] == 9.0
    assert p.min_m == pytest.approx(60.0)
    never = pair_separation("a", a_t, a, "b", b_t + 100.0, b)
    assert never.min_m == float("inf") and never.at_s is None and never.los_events(20.0) == 0


def test_los_events_count_separate_intervals():
    t = np.arange(0.0, 10.0, 1.0)
    d = np.array([50, 15, 15, 50, 50, 10, 50, 50, 50, 5], dtype=float)
    a = np.zeros((t.size, 3))
    b = np.c_[d, np.zeros(t.size), np.zeros(t.size)]
    p = pair_separation("a", t, a, "b", t, b)
    assert p.los_events(20.0) == 3
    assert p.los_events(4.0) == 0


def test_status_precedence():
    assert status_of(True, True, 3) == "failed"
    assert status_of(False, True, 3) == "infeasible"
    assert status_of(False, False, 3) == "los"
    assert status_of(False, False, 0) == "ok"


def test_json_written_atomically(tmp_path):
    path = write_json_atomic(tmp_path / "sub" / "m.json", {"x": 1})
    assert json.loads(path.read_text()) == {"x": 1}
    assert [p.name for p in path.parent.iterdir()] == ["m.json"]
    with pytest.raises(ValueError):
        write_json_atomic(path, {"x": float("nan")})
    assert json.loads(path.read_text()) == {"x": 1}  # the old file survives a failed write
    assert [p.name for p in path.parent.iterdir()] == ["m.json"]


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_result_files_get_the_mode_of_a_plain_open(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        path = write_json_atomic(tmp_path / "m.json", {"x": 1})
        path = write_json_atomic(path, {"x": 2})  # replacing keeps the rule
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == mode
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]


DOCUMENTED_ORDER = ["scenario", "seed", "resolver", "avoidance", "status", "error", "sim_time_s", "wall_time_s",
                    "minimum_separation_m", "min_separation_m", "los_events", "pairs", "planner", "predictor",
                    "uavs", "rrd"]


def test_the_record_writes_the_documented_keys_in_order():
    sc = load_scenario("crossing_two")
    t = np.arange(0.0, 3.0)
    tracks = {"A": {"t": t, "pos": np.c_[t * 10.0, np.zeros(3), np.full(3, 100.0)]},
              "B": {"t": t, "pos": np.c_[np.zeros(3), 50.0 - t * 10.0, np.full(3, 100.0)]}}
    settings = RunSettings.of(sc, 4, "paper", 300, False)
    m = build_metrics(scenario=sc, seed=4, resolver="paper", avoidance=True, tracks=tracks,
                      arrival_s={"A": 61.23456, "B": None}, sim_time_s=2.0, wall_time_s=0.12345,
                      planner_ms=[1.0, 2.0, 4.0], predictor_ms=[3.0], particles=300, settings=settings,
                      planner_budget_reached=2).to_dict()
    assert list(m) == DOCUMENTED_ORDER + ["particles", "settings"] and tuple(DOCUMENTED_ORDER) == REQUIRED_KEYS
    assert m["status"] == "ok" and m["wall_time_s"] == 0.123 and m["los_events"] == 0
    assert list(m["pairs"][0]) == ["a", "b", "min_separation_m", "at_s"]
    assert m["pairs"][0]["min_separation_m"] == pytest.approx(np.hypot(20.0, 30.0), abs=1e-3)
    assert m["planner"] == {"calls": 0, "replans": 0, "p50_ms": 2.0, "p95_ms": 3.8, "max_ms": 4.0,
                            "budget_reached": 2}
    assert m["predictor"] == {"p50_ms": 3.0, "p95_ms": 3.0}
    assert m["uavs"][0] == {"id": "A", "arrival_s": 61.235, "nominal_arrival_s": 60.0, "delay_s": 1.235,
                            "path_m": 1200.0}
    assert m["uavs"][1]["arrival_s"] is None and m["uavs"][1]["delay_s"] is None
    assert m["settings"] == {"scenario_sha256": scenario_sha256(sc), "seed": 4, "resolver": "paper",
                             "particles": 300, "rrd": False, "testbed_version": settings.testbed_version}
    assert metrics_problem(json.loads(json.dumps(m))) is None

    failed = failed_record(sc, 4, "none", "boom", None, 300, settings).to_dict()
    assert list(failed) == DOCUMENTED_ORDER + ["particles", "settings"]
    assert (failed["status"], failed["error"], failed["avoidance"], failed["pairs"]) == ("failed", "boom", False, [])
    assert failed["uavs"][0]["nominal_arrival_s"] == 60.0 and failed["uavs"][0]["arrival_s"] is None
    assert metrics_problem(failed) is None


def test_metrics_problem_names_what_is_wrong():
    assert "not a JSON object" in metrics_problem([1, 2])
    assert metrics_problem({"scenario": "x"}).startswith("no seed, resolver")
    good = {k: None for k in REQUIRED_KEYS} | {"status": "ok"}
    assert metrics_problem(good) is None
    assert "status 'done'" in metrics_problem(good | {"status": "done"})


def test_scenario_hash_follows_the_content_not_the_file(tmp_path):
    a = load_scenario("crossing_two")
    body = open(a.source, encoding="utf-8").read()
    assert 'name = "crossing_two"' in body
    (tmp_path / "moved.toml").write_text("# a comment and another path\n" + body, encoding="utf-8")
    moved = load_scenario(tmp_path / "moved.toml")
    assert moved.source != a.source and scenario_sha256(moved) == scenario_sha256(a)
    assert len(scenario_sha256(a)) == 64
    assert scenario_sha256(dataclasses.replace(a, duration_s=a.duration_s + 1.0)) != scenario_sha256(a)
    changed = dataclasses.replace(a, predictor=dataclasses.replace(a.predictor, particles=a.predictor.particles + 1))
    assert scenario_sha256(changed) != scenario_sha256(a)


def _short(name="crossing_two", duration_s=6.0):
    sc = load_scenario(name)
    return dataclasses.replace(sc, duration_s=duration_s)


def test_the_core_names_parameters_not_flags(tmp_path):
    from testbed.run.loop import simulate

    with pytest.raises(InputError) as e:
        simulate(_short(), 0, particles=0, out_dir=tmp_path)
    assert e.value.key == "particles" and "--" not in str(e.value)
    with pytest.raises(InputError) as e:
        simulate(_short(), 0, resolver="magic", out_dir=tmp_path)
    assert e.value.key == "resolver" and "magic" in str(e.value)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("where", ["start", "planner"])
def test_an_internal_failure_is_a_failed_run_with_its_metrics_written(tmp_path, monkeypatch, where):
    import testbed.run.loop as loop

    real_plan, periods = loop.plan, []

    def broken(*args, **kwargs):
        # the first planning period works (its calls include the confirmation's, run/confirm.py)
        t = args[2]  # plan(detection, states, t, config, ...)
        if t not in periods:
            periods.append(t)
        if where == "planner" and len(periods) == 1:
            return real_plan(*args, **kwargs)
        raise InternalError(f"broken invariant in the {where}")

    monkeypatch.setattr(loop, "FleetTracker" if where == "start" else "plan", broken)
    out = loop.simulate(_short(duration_s=30.0), 0, particles=50, out_dir=tmp_path, rrd=False)
    m = out.metrics
    assert m["status"] == "failed" and m["error"] == f"InternalError: broken invariant in the {where}"
    assert json.loads((tmp_path / "crossing_two-s0.json").read_text()) == m
    assert metrics_problem(m) is None and m["settings"]["particles"] == 50
    if where == "planner":  # what was flown until the second planner call is kept
        assert m["planner"]["calls"] == 1 and m["sim_time_s"] > 0 and out.tracks["A"]["t"].size > 0
    else:
        assert out.tracks == {} and m["sim_time_s"] == 0.0 and m["pairs"] == []
    assert any(level == "ERROR" and text.startswith("run failed") for _, text, level in out.log.events)


def test_an_internal_failure_exits_3_from_the_command_line(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    import testbed.run.loop as loop
    from testbed.cli import app

    def broken(*args, **kwargs):
        raise InternalError("broken invariant")

    monkeypatch.setattr(loop, "plan", broken)
    res = CliRunner().invoke(app, ["run", "crossing_two", "--no-rrd", "--particles", "50", "--out", str(tmp_path)])
    assert res.exit_code == 3, res.output
    assert json.loads((tmp_path / "crossing_two-s0.json").read_text())["status"] == "failed"
