"""Batches: resume, failures and timeouts, Ctrl-C, determinism across backends, the CLI."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from testbed.batch import execute, parse_seeds, plan_batch, run_batch, run_stem
from testbed.errors import InputError
from testbed.scenario import load_scenario

UAV = """
[[uav]]
id = "{id}"
aircraft = "rascal110"
min_speed_mps = 15.0
max_speed_mps = 30.0
initial_speed_mps = 20.0
altitude_m = 100.0
waypoints = [{wp}]
"""


def _scenario(tmp_path: Path, name: str, duration_s: float, half_m: float) -> Path:
    """Two UAVs crossing at the origin, legs of 2 * half_m metres."""
    text = (f'name = "{name}"\nduration_s = {duration_s}\n[environment]\nturbulence = "light"\n'
            f'[predictor]\nparticles = 50\nhorizon_s = 15.0\n'
            + UAV.format(id="A", wp=f"[{-half_m}, 0.0], [{half_m}, 0.0]")
            + UAV.format(id="B", wp=f"[0.0, {-half_m}], [0.0, {half_m}]"))
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture()
def tiny(tmp_path):
    return load_scenario(_scenario(tmp_path, "tiny", 15.0, 120.0))


def _is_timing(key: str) -> bool:
    """Wall-clock measures: wall_time_s, phase_wall_s, p50_ms, ..."""
    return "wall" in key or key.endswith("_ms")


def _strip_timings(x):
    """The metrics without what depends on the machine (wall-clock times, timings in ms)."""
    if isinstance(x, dict):
        return {k: _strip_timings(v) for k, v in x.items() if not _is_timing(k)}
    if isinstance(x, list):
        return [_strip_timings(v) for v in x]
    return x


def _jsons(d: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in sorted((d / "runs").glob("*.json"))}


def test_parse_seeds():
    assert parse_seeds("0:3") == [0, 1, 2]
    assert parse_seeds("7") == [7]
    assert parse_seeds(" 2:4 ") == [2, 3]
    for bad in ("3:1", "2:2", "a", "-1:3", "1:x", "-4"):
        with pytest.raises(InputError):
            parse_seeds(bad)


def test_plan_batch_order_and_names(tiny, tmp_path):
    specs = plan_batch([tiny], [0, 1], ["paper", "none"], out_dir=tmp_path / "b", rrd=False)
    assert [s.stem for s in specs] == ["tiny-s0-paper", "tiny-s0-none", "tiny-s1-paper", "tiny-s1-none"]
    assert specs[0].json_path == tmp_path / "b" / "runs" / "tiny-s0-paper.json"
    assert run_stem("x", 3, "fcfs") == "x-s3-fcfs"
    with pytest.raises(InputError):
        plan_batch([tiny, tiny], [0], ["paper"], out_dir=tmp_path)
    with pytest.raises(InputError):
        plan_batch([tiny], [0], ["bogus"], out_dir=tmp_path)
    with pytest.raises(InputError):
        plan_batch([tiny], [0], ["paper", "paper"], out_dir=tmp_path)


def test_resume_runs_only_the_missing_and_matches_inline(tiny, tmp_path):
    out = tmp_path / "b"
    first = run_batch(plan_batch([tiny], [0], ["paper", "none"], out_dir=out, rrd=False),
                      out_dir=out, backend="local", jobs=2)
    assert sorted(s.stem for s, _ in first.executed) == ["tiny-s0-none", "tiny-s0-paper"]
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in (out / "runs").glob("*.json")}
    # the debris of a write interrupted before its rename must not count as a finished run
    (out / "runs" / ".tiny-s1-paper.json.abc123").write_text("{")

    specs = plan_batch([tiny], [0, 1], ["paper", "none"], out_dir=out, rrd=False)
    second = run_batch(specs, out_dir=out, backend="local", jobs=2)
    assert sorted(s.stem for s, _ in second.executed) == ["tiny-s1-none", "tiny-s1-paper"]
    assert sorted(s.stem for s in second.skipped) == ["tiny-s0-none", "tiny-s0-paper"]
    for name, (mtime, data) in before.items():
        p = out / "runs" / name
        assert p.stat().st_mtime_ns == mtime and p.read_bytes() == data
    got = _jsons(out)
    assert set(got) == {s.stem for s in specs}
    for stem, m in got.items():
        assert m["status"] != "failed", m["error"]
        assert m["resolver"] == stem.rsplit("-", 1)[1]
        assert m["avoidance"] == (m["resolver"] != "none")
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted((r["seed"], r["resolver"]) for r in rows) == [("0", "none"), ("0", "paper"),
                                                                  ("1", "none"), ("1", "paper")]
    # nothing left to do: a third call runs nothing
    assert run_batch(specs, out_dir=out, backend="local", jobs=2).executed == []

    # the same run in this process gives the same metrics as in a spawned worker
    inline = run_batch(plan_batch([tiny], [1], ["paper"], out_dir=tmp_path / "c", rrd=False),
                       out_dir=tmp_path / "c", backend="inline")
    assert _strip_timings(inline.executed[0][1]) == _strip_timings(got["tiny-s1-paper"])


def test_a_raising_run_is_recorded_and_the_batch_goes_on(tiny, tmp_path, monkeypatch):
    import testbed.run.loop as loop

    real = loop.run

    def flaky(scenario, seed, **kw):
        if seed == 1:
            raise RuntimeError("boom in the loop")
        return real(scenario, seed, **kw)

    monkeypatch.setattr(loop, "run", flaky)
    out = tmp_path / "b"
    res = run_batch(plan_batch([tiny], [0, 1, 2], ["fcfs"], out_dir=out, rrd=False), out_dir=out,
                    backend="inline")
    assert [s.seed for s, _ in res.executed] == [0, 1, 2]
    got = _jsons(out)
    bad = got["tiny-s1-fcfs"]
    assert bad["status"] == "failed" and bad["error"] == "RuntimeError: boom in the loop"
    assert bad["scenario"] == "tiny" and bad["seed"] == 1 and bad["resolver"] == "fcfs"
    assert bad["minimum_separation_m"] == tiny.separation.minimum_m and bad["los_events"] == 0
    assert [u["id"] for u in bad["uavs"]] == ["A", "B"]
    assert got["tiny-s0-fcfs"]["status"] != "failed" and got["tiny-s2-fcfs"]["status"] != "failed"
    assert [s.seed for s, _ in res.failed] == [1]
    # a resume leaves the recorded failure alone; --retry-failed runs it again (now it works)
    monkeypatch.setattr(loop, "run", real)
    specs = plan_batch([tiny], [0, 1, 2], ["fcfs"], out_dir=out, rrd=False)
    assert run_batch(specs, out_dir=out, backend="inline").executed == []
    again = run_batch(specs, out_dir=out, backend="inline", retry_failed=True)
    assert [s.seed for s, _ in again.executed] == [1]
    assert _jsons(out)["tiny-s1-fcfs"]["status"] != "failed"


def test_a_run_past_the_timeout_is_killed_and_the_next_runs(tmp_path):
    slow = load_scenario(_scenario(tmp_path, "slow", 3000.0, 25000.0))  # minutes of wall time
    tiny = load_scenario(_scenario(tmp_path, "tiny", 15.0, 120.0))
    out = tmp_path / "b"
    specs = plan_batch([slow, tiny], [0], ["paper"], out_dir=out, rrd=False)
    t0 = time.monotonic()
    res = run_batch(specs, out_dir=out, backend="local", jobs=1, timeout_s=4.0)
    assert time.monotonic() - t0 < 30.0
    got = _jsons(out)
    assert got["slow-s0-paper"]["status"] == "failed"
    assert got["slow-s0-paper"]["error"].startswith("timeout")
    assert got["slow-s0-paper"]["wall_time_s"] >= 4.0
    assert got["tiny-s0-paper"]["status"] != "failed", got["tiny-s0-paper"]["error"]
    assert [s.stem for s, _ in res.failed] == ["slow-s0-paper"]


def test_rrd_lands_next_to_the_json(tiny, tmp_path):
    out = tmp_path / "b"
    spec = plan_batch([tiny], [0], ["paper"], out_dir=out, rrd=True)[0]
    m = execute(spec)
    assert m["rrd"] is not None and Path(m["rrd"]) == out / "runs" / "tiny-s0-paper.rrd"
    assert Path(m["rrd"]).is_file()


def test_ctrl_c_stops_cleanly_and_keeps_what_finished(tmp_path):
    path = _scenario(tmp_path, "tiny", 15.0, 120.0)
    out = tmp_path / "b"
    cmd = [sys.executable, "-m", "testbed.cli", "batch", str(path), "--seeds", "0:60", "--jobs", "1",
           "--no-rrd", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 40.0
        while len(list((out / "runs").glob("*.json"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err
    done = sorted((out / "runs").glob("*.json"))
    assert 2 <= len(done) < 60
    for p in done:
        assert json.loads(p.read_text())["status"] != "failed"
    assert not [p for p in (out / "runs").iterdir() if p.name.startswith(".")]
    with open(out / "summary.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == len(done)


def test_ray_and_local_give_the_same_metrics(tiny, tmp_path):
    ray = pytest.importorskip("ray")
    specs_l = plan_batch([tiny], [0, 1], ["paper"], out_dir=tmp_path / "l", rrd=False)
    run_batch(specs_l, out_dir=tmp_path / "l", backend="local", jobs=2)
    slow = load_scenario(_scenario(tmp_path, "slow", 3000.0, 25000.0))
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        specs_r = plan_batch([tiny], [0, 1], ["paper"], out_dir=tmp_path / "r", rrd=False)
        res = run_batch(specs_r, out_dir=tmp_path / "r", backend="ray", jobs=2)
        specs_t = plan_batch([slow], [0], ["paper"], out_dir=tmp_path / "t", rrd=False)
        t0 = time.monotonic()
        res_t = run_batch(specs_t, out_dir=tmp_path / "t", backend="ray", jobs=2, timeout_s=3.0)
        took = time.monotonic() - t0
    finally:
        ray.shutdown()
    # the Ray task past the timeout is stopped and recorded as failed
    assert [s.stem for s, _ in res_t.failed] == ["slow-s0-paper"] and took < 25.0
    assert res_t.executed[0][1]["error"].startswith("timeout")
    assert len(res.executed) == 2
    local, remote = _jsons(tmp_path / "l"), _jsons(tmp_path / "r")
    assert set(local) == set(remote) == {"tiny-s0-paper", "tiny-s1-paper"}
    for stem in local:
        assert remote[stem]["status"] != "failed", remote[stem]["error"]
        assert _strip_timings(remote[stem]) == _strip_timings(local[stem])
    # different seeds are different runs (the comparison above is not vacuous)
    assert _strip_timings(local["tiny-s0-paper"]) != _strip_timings(local["tiny-s1-paper"])


# ----------------------------------------------------------------------------------------------
# command line

def _cli(args):
    from testbed.cli import app

    return CliRunner().invoke(app, args)


@pytest.mark.parametrize("flags", [
    ["--seeds", "3:1"], ["--seeds", "x"], ["--jobs", "0"], ["--jobs", "two"], ["--backend", "spark"],
    ["--resolver", "bogus"], ["--timeout", "-1"], ["--timeout", "soon"], ["--particles", "0"],
    ["--address", "auto"],
])
def test_bad_flags_exit_2_with_one_line(tiny, tmp_path, flags):
    path = tiny.source
    r = _cli(["batch", str(path), "--out", str(tmp_path / "b"), "--no-rrd", *flags])
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), r.output
    assert not (tmp_path / "b" / "runs").exists() or not list((tmp_path / "b" / "runs").iterdir())


def test_bad_scenario_exits_2(tmp_path):
    r = _cli(["batch", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "b")])
    assert r.exit_code == 2
    assert len([ln for ln in r.output.splitlines() if ln.strip()]) == 1


def test_cli_batch_then_report(tiny, tmp_path):
    out = tmp_path / "b"
    r = _cli(["batch", str(tiny.source), "--seeds", "0:2", "--resolver", "paper", "--resolver", "none",
              "--jobs", "2", "--no-rrd", "--out", str(out)])
    got = _jsons(out)
    assert set(got) == {"tiny-s0-paper", "tiny-s0-none", "tiny-s1-paper", "tiny-s1-none"}
    any_los = any(m["los_events"] > 0 for m in got.values())
    assert r.exit_code == (1 if any_los else 0), r.output
    assert "tiny" in r.output and "P(LoS)" in r.output and "ran 4, skipped 0" in r.output
    with open(out / "summary.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 4
    again = _cli(["batch", str(tiny.source), "--seeds", "0:2", "--resolver", "paper", "--resolver", "none",
                  "--jobs", "2", "--no-rrd", "--out", str(out)])
    assert "ran 0, skipped 4" in again.output
    rep = _cli(["report", str(out)])
    assert rep.exit_code == 0, rep.output
    for name in ("min_separation.png", "margins.png", "delay.png", "planner_time.png", "index.md"):
        assert (out / "report" / name).stat().st_size > 0
    assert _cli(["report", str(tmp_path / "empty")]).exit_code == 2
