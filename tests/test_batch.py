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

from testbed.batch import execute, parse_seeds, plan_batch, plan_resume, run_batch, run_stem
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


def _scenario(tmp_path: Path, name: str, duration_s: float, half_m: float, tables: str = "") -> Path:
    """Two UAVs crossing at the origin, legs of 2 * half_m metres (`tables`: more TOML tables)."""
    text = (f'name = "{name}"\nduration_s = {duration_s}\n[environment]\nturbulence = "light"\n'
            f'[predictor]\nparticles = 50\nhorizon_s = 15.0\n' + tables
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


def _rows(out: Path) -> dict[str, dict]:
    with open(out / "summary.csv", newline="") as fh:
        return {Path(r["file"]).stem: r for r in csv.DictReader(fh)}


def _mode(path: Path) -> int:
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    return path.stat().st_mode & 0o777


def test_resume_reruns_unreadable_results_and_a_stopped_batch_lists_them_as_failed(tiny, tmp_path, monkeypatch):
    import testbed.batch.runner as runner

    out = tmp_path / "b"
    specs = plan_batch([tiny], [0, 1, 2], ["fcfs"], out_dir=out, rrd=False)
    run_batch(specs, out_dir=out, backend="inline")
    _mode(out / "runs" / "tiny-s0-fcfs.json")
    _mode(out / "summary.csv")
    kept = (out / "runs" / "tiny-s0-fcfs.json").read_bytes()
    s1, s2 = out / "runs" / "tiny-s1-fcfs.json", out / "runs" / "tiny-s2-fcfs.json"
    s1.write_bytes(s1.read_bytes()[:300])  # truncated
    incomplete = json.loads(s2.read_text())
    del incomplete["los_events"]
    s2.write_text(json.dumps(incomplete))
    plan = plan_resume(specs)
    assert [(spec.seed, why) for spec, why in plan.todo] == [(1, "unreadable"), (2, "unreadable")]
    assert plan.describe() == "3 runs: 2 to run (2 unreadable), 1 already done"

    # Ctrl-C before the reruns finish: the summary still has one row per run, the unreadable ones failed
    def interrupted(spec):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "execute", interrupted)
    stopped = run_batch(specs, out_dir=out, backend="inline")
    assert stopped.interrupted and stopped.executed == []
    rows = _rows(out)
    assert sorted(rows) == ["tiny-s0-fcfs", "tiny-s1-fcfs", "tiny-s2-fcfs"]
    assert rows["tiny-s0-fcfs"]["status"] != "failed"
    assert rows["tiny-s1-fcfs"]["status"] == "failed" and "unreadable result file" in rows["tiny-s1-fcfs"]["error"]
    assert rows["tiny-s2-fcfs"]["status"] == "failed" and "no los_events" in rows["tiny-s2-fcfs"]["error"]

    monkeypatch.setattr(runner, "execute", execute)
    again = run_batch(specs, out_dir=out, backend="inline")
    assert [s.seed for s, _ in again.executed] == [1, 2] and [s.seed for s in again.skipped] == [0]
    assert (out / "runs" / "tiny-s0-fcfs.json").read_bytes() == kept
    assert all(r["status"] != "failed" for r in _rows(out).values())
    assert plan_resume(specs).todo == ()


def test_resume_reruns_runs_whose_settings_changed(tiny, tmp_path):
    import dataclasses

    out = tmp_path / "b"
    specs = plan_batch([tiny], [0, 1], ["fcfs"], out_dir=out, rrd=False)
    run_batch(specs, out_dir=out, backend="inline")
    recorded = json.loads((out / "runs" / "tiny-s0-fcfs.json").read_text())["settings"]
    assert recorded == specs[0].settings.to_dict()
    assert (recorded["seed"], recorded["resolver"], recorded["particles"], recorded["rrd"]) == (0, "fcfs", 50, False)

    def todo(**changes):
        scenario = changes.pop("scenario", tiny)
        plan = plan_resume(plan_batch([scenario], [0, 1, 2], ["fcfs"], out_dir=out, **{"rrd": False, **changes}))
        return [(spec.seed, why) for spec, why in plan.todo], plan.describe()

    assert todo() == ([(2, "new")], "3 runs: 1 to run, 2 already done")
    changed = [(0, "settings changed"), (1, "settings changed"), (2, "new")]
    message = "3 runs: 3 to run (1 new, 2 settings changed), 0 already done"
    assert todo(particles=60) == (changed, message)
    assert todo(rrd=True) == (changed, message)
    assert todo(scenario=dataclasses.replace(tiny, duration_s=14.0)) == (changed, message)
    assert todo(particles=50) == ([(2, "new")], "3 runs: 1 to run, 2 already done")  # = the scenario's
    # a file of an older testbed, which recorded no settings, is not trusted either
    old = json.loads((out / "runs" / "tiny-s1-fcfs.json").read_text())
    del old["settings"]
    (out / "runs" / "tiny-s1-fcfs.json").write_text(json.dumps(old))
    assert todo()[0] == [(1, "settings changed"), (2, "new")]

    rerun = run_batch(plan_batch([tiny], [0], ["fcfs"], out_dir=out, particles=60, rrd=False),
                      out_dir=out, backend="inline")
    assert [s.seed for s, _ in rerun.executed] == [0] and rerun.resume.todo[0][1] == "settings changed"
    now = json.loads((out / "runs" / "tiny-s0-fcfs.json").read_text())
    assert now["particles"] == 60 and now["settings"]["particles"] == 60


def test_each_scenario_flies_its_own_resolver_unless_one_is_given(tmp_path):
    fcfs = load_scenario(_scenario(tmp_path, "own", 15.0, 120.0, '[planner]\nresolver = "fcfs"\n'))
    paper = load_scenario(_scenario(tmp_path, "tiny", 15.0, 120.0))
    specs = plan_batch([fcfs, paper], [0], out_dir=tmp_path / "b", rrd=False)
    assert [s.stem for s in specs] == ["own-s0-fcfs", "tiny-s0-paper"]
    assert [s.stem for s in plan_batch([fcfs], [0], ["none"], out_dir=tmp_path / "b")] == ["own-s0-none"]
    res = run_batch(specs[:1], out_dir=tmp_path / "b", backend="inline")
    m = res.executed[0][1]
    assert m["resolver"] == "fcfs" and m["settings"]["resolver"] == "fcfs" and m["status"] != "failed"
    # the command line without --resolver plans the same run: it finds it done
    again = _cli(["batch", str(fcfs.source), "--seeds", "0", "--backend", "inline", "--no-rrd",
                  "--out", str(tmp_path / "b")])
    assert "1 run: 0 to run, 1 already done" in again.output, again.output


def test_errors_name_the_parameters_of_the_api(tiny, tmp_path):
    specs = plan_batch([tiny], [0], ["paper"], out_dir=tmp_path, rrd=False)
    cases = [(lambda: parse_seeds("x"), "seeds"), (lambda: plan_batch([tiny], [0], ["bogus"], out_dir=tmp_path), "resolvers"),
             (lambda: plan_batch([tiny], [0], out_dir=tmp_path, particles=0), "particles"),
             (lambda: plan_batch([tiny], [-1], out_dir=tmp_path), "seeds"),
             (lambda: plan_batch([tiny, tiny], [0], out_dir=tmp_path), "scenarios"),
             (lambda: run_batch(specs, out_dir=tmp_path, backend="spark"), "backend"),
             (lambda: run_batch(specs, out_dir=tmp_path, jobs=0), "jobs"),
             (lambda: run_batch(specs, out_dir=tmp_path, timeout_s=-1.0), "timeout_s"),
             (lambda: run_batch(specs, out_dir=tmp_path, address="auto"), "address")]
    for call, key in cases:
        with pytest.raises(InputError) as e:
            call()
        assert e.value.key == key and "--" not in str(e.value), str(e.value)


def _start_batch(tmp_path: Path, *extra: str):
    path = _scenario(tmp_path, "tiny", 15.0, 120.0)
    out = tmp_path / "b"
    cmd = [sys.executable, "-m", "testbed.cli", "batch", str(path), "--seeds", "0:60", "--jobs", "2",
           "--no-rrd", "--out", str(out), *extra]
    # a session of its own, so that the Ctrl-C can go to the whole process group as a terminal's does
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    return proc, out


def _ctrl_c_to_group(proc, out: Path, after: int, wait_s: float) -> tuple[str, float]:
    """Once `after` runs of the batch `proc` have their JSON (waiting at most wait_s), a Ctrl-C to
    its whole process group; (its stderr, seconds from the signal to its exit)."""
    try:
        deadline = time.monotonic() + wait_s
        while len(list((out / "runs").glob("*.json"))) < after and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGINT)
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=60)
        return err, time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.parametrize("when", ["while the workers start", "while runs fly"])
def test_ctrl_c_stops_within_a_second_and_keeps_what_finished(tmp_path, when):
    proc, out = _start_batch(tmp_path)
    first = proc.stderr.readline()  # printed just before the workers start
    assert first.startswith("60 runs: 60 to run"), first
    err, took = _ctrl_c_to_group(proc, out, 2 if when == "while runs fly" else 0, 60.0)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err, err
    assert took < 1.5, took  # the driver's own exit included
    done = sorted((out / "runs").glob("*.json"))
    assert (2 if when == "while runs fly" else 0) <= len(done) < 60
    for p in done:
        assert json.loads(p.read_text())["status"] != "failed"
    assert not [p for p in (out / "runs").iterdir() if p.name.startswith(".")]
    with open(out / "summary.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == len(done)


def test_ctrl_c_stops_a_ray_batch_quietly_and_keeps_what_finished(tmp_path):
    """`testbed batch --backend ray`, Ctrl-C to the whole process group (as a terminal sends it):
    exit code 130, no traceback and no crash report from Ray's signal handlers, the runs that
    finished kept and summarised, no Ray process left. The driver child shuts down the Ray
    instance it started before the command exits (about 2 s here, ray_backend.LOCAL_STOP_S at
    most), hence the looser bound than the local pool's."""
    pytest.importorskip("ray")
    proc, out = _start_batch(tmp_path, "--backend", "ray")
    err, took = _ctrl_c_to_group(proc, out, 2, 120.0)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err and "SIGTERM" not in err, err
    assert took < 5.0, took
    done = sorted((out / "runs").glob("*.json"))
    assert 2 <= len(done) < 60
    with open(out / "summary.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == len(done)
    # Ray's own processes (GCS, raylet, workers) follow their driver out within seconds
    deadline, left = time.monotonic() + 30.0, ["?"]
    while left and time.monotonic() < deadline:
        time.sleep(0.5)
        left = subprocess.run(["pgrep", "-a", "-s", str(proc.pid)], capture_output=True, text=True).stdout.splitlines()
    assert not left, f"processes of the batch's session still running 30 s after it stopped: {left}"


def test_ray_and_local_give_the_same_metrics(tiny, tmp_path):
    ray = pytest.importorskip("ray")
    specs_l = plan_batch([tiny], [0, 1], ["paper"], out_dir=tmp_path / "l", rrd=False)
    run_batch(specs_l, out_dir=tmp_path / "l", backend="local", jobs=2)
    slow = load_scenario(_scenario(tmp_path, "slow", 3000.0, 25000.0))
    # each batch starts a local Ray instance of its own, from a driver child process
    specs_r = plan_batch([tiny], [0, 1], ["paper"], out_dir=tmp_path / "r", rrd=False)
    res = run_batch(specs_r, out_dir=tmp_path / "r", backend="ray", jobs=2)
    specs_t = plan_batch([slow], [0], ["paper"], out_dir=tmp_path / "t", rrd=False)
    t0 = time.monotonic()
    res_t = run_batch(specs_t, out_dir=tmp_path / "t", backend="ray", jobs=2, timeout_s=3.0)
    took = time.monotonic() - t0
    assert "ray" not in sys.modules or not ray.is_initialized()  # nothing of Ray stays here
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


_CONNECTED_CALLER = """
import sys
from pathlib import Path
import testbed
import ray
from testbed.batch import plan_batch, run_batch
from testbed.scenario import load_scenario

scenario, out, tmp = load_scenario(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, _temp_dir=str(tmp))
res = run_batch(plan_batch([scenario], [0], ["paper"], out_dir=out, rrd=False), out_dir=out, backend="ray")
# a worker of another job than this one (ffffffff: started before any job) ran on this cluster
logs = Path(ray._private.worker._global_node.get_session_dir_path()) / "logs"
mine = ray.get_runtime_context().get_job_id()
others = {p.name.split("-")[2] for p in logs.glob("worker-*.out")} - {"ffffffff", mine}
print(len(res.executed), len(res.failed), ray.is_initialized(), len(others))
ray.shutdown()
"""


def test_a_caller_connected_to_ray_has_its_batch_flown_on_its_cluster(tmp_path):
    """A process already connected to Ray (a notebook, a script) gets its batch flown on that
    cluster, not on a new instance, and stays connected. In a child interpreter: this one never
    becomes a Ray driver (ray_backend.py's module docstring says why)."""
    pytest.importorskip("ray")
    path = _scenario(tmp_path, "tiny", 15.0, 120.0)
    tmp = Path("/tmp") / f"tb-ray-{os.getpid()}"  # short: Ray's socket paths are limited in length
    try:
        proc = subprocess.run([sys.executable, "-c", _CONNECTED_CALLER, str(path), str(tmp_path / "c"), str(tmp)],
                              capture_output=True, text=True, timeout=300)
    finally:
        subprocess.run(["rm", "-rf", str(tmp)], check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    # one run recorded, none failed, the caller still connected, the batch's job flown on its cluster
    assert proc.stdout.split()[-4:] == ["1", "0", "True", "1"], proc.stdout
    assert json.loads((tmp_path / "c" / "runs" / "tiny-s0-paper.json").read_text())["status"] != "failed"


def _interrupted(call, runs_dir: Path, after: int):
    """call() with a Ctrl-C (SIGINT to this process) sent once `after` result files exist in
    runs_dir; returns (what call returned, seconds from the signal to its return)."""
    import threading

    armed, sent = threading.Event(), {}
    armed.set()

    def handler(signum, frame):
        if armed.is_set():  # never outside call()
            raise KeyboardInterrupt

    def watch():
        deadline = time.monotonic() + 120.0
        while armed.is_set() and time.monotonic() < deadline:
            if len(list(runs_dir.glob("*.json"))) >= after:
                sent["t"] = time.monotonic()
                os.kill(os.getpid(), signal.SIGINT)
                return
            time.sleep(0.02)

    previous = signal.signal(signal.SIGINT, handler)
    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        result = call()
        took = time.monotonic() - sent["t"]
    finally:
        armed.clear()
        watcher.join()
        signal.signal(signal.SIGINT, previous)
    return result, took


def test_a_two_node_ray_cluster_gives_the_local_metrics_and_stops_on_ctrl_c(tiny, tmp_path):
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    assert not ray.is_initialized()
    # the reference in this process (the local backend gives the same: see the resume test)
    specs_l = plan_batch([tiny], [0, 1], ["paper"], out_dir=tmp_path / "l", rrd=False)
    run_batch(specs_l, out_dir=tmp_path / "l", backend="inline")
    # two machines of 1 CPU each, on this one: the two runs in flight must go to different nodes
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        assert len(cluster.list_all_nodes()) == 2
        specs_r = plan_batch([tiny], [0, 1], ["paper"], out_dir=tmp_path / "r", rrd=False)
        res = run_batch(specs_r, out_dir=tmp_path / "r", backend="ray", address=cluster.address)
        assert not ray.is_initialized()  # the batch connected and disconnected
        many = plan_batch([tiny], range(2, 60), ["paper"], out_dir=tmp_path / "c", rrd=False)
        stopped, took = _interrupted(lambda: run_batch(many, out_dir=tmp_path / "c", backend="ray",
                                                       address=cluster.address), tmp_path / "c" / "runs", 1)
    finally:
        ray.shutdown()
        cluster.shutdown()
    assert len(res.executed) == 2 and not res.failed
    local, remote = _jsons(tmp_path / "l"), _jsons(tmp_path / "r")
    assert set(local) == set(remote) == {"tiny-s0-paper", "tiny-s1-paper"}
    for stem in local:
        assert _strip_timings(remote[stem]) == _strip_timings(local[stem])
    assert _strip_timings(local["tiny-s0-paper"]) != _strip_timings(local["tiny-s1-paper"])
    # Ctrl-C: the tasks in flight are cancelled, what finished is kept and summarised
    assert stopped.interrupted and took < 1.5, took
    done = _jsons(tmp_path / "c")
    assert 1 <= len(done) < 58 and all(m["status"] != "failed" for m in done.values())
    assert len(_rows(tmp_path / "c")) == len(done)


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
    assert "ran 0, skipped 4" in again.output and "4 runs: 0 to run, 4 already done" in again.output
    changed = _cli(["batch", str(tiny.source), "--seeds", "1", "--resolver", "none", "--particles", "40",
                    "--backend", "inline", "--no-rrd", "--out", str(out)])
    assert "1 run: 1 to run (1 settings changed), 0 already done" in changed.output, changed.output
    assert json.loads((out / "runs" / "tiny-s1-none.json").read_text())["particles"] == 40
    rep = _cli(["report", str(out)])
    assert rep.exit_code == 0, rep.output
    for name in ("min_separation.png", "margins.png", "delay.png", "planner_time.png", "index.md"):
        assert (out / "report" / name).stat().st_size > 0
    assert _cli(["report", str(tmp_path / "empty")]).exit_code == 2
