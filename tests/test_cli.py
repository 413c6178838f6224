"""The command line: defaults, outputs and exit codes (0 ok, 1 loss of separation, 2 bad input),
flags, printing, the batch table at 80 columns, --out checks and `testbed show`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest


def cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "testbed.cli", *args], capture_output=True, text=True,
                          timeout=600, cwd=cwd)


TIMINGS = ("wall_time_s", "phase_wall_s", "planner", "predictor")
"""The metrics keys that hold wall-clock measurements (they differ between any two runs)."""


def test_run_defaults_to_the_paper_scenario_and_flies_as_in_process(tmp_path):
    import testbed

    res = cli("run", "--no-rrd", "--particles", "200", cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    metrics = json.loads((tmp_path / "runs" / "paper_three_uav-s0.json").read_text())
    assert metrics["scenario"] == "paper_three_uav" and metrics["resolver"] == "paper"
    assert metrics["avoidance"] is True and metrics["status"] == "ok" and metrics["rrd"] is None
    assert "UAV1-UAV2" in res.stdout
    assert not (tmp_path / "runs" / "paper_three_uav-s0.rrd").exists()
    # the command flies in a child process: the same run as testbed.simulate in this one
    here = testbed.simulate(testbed.load_scenario("paper_three_uav"), 0, particles=200, rrd=False,
                            out_dir=tmp_path / "here").metrics
    assert metrics["min_separation_m"] == here["min_separation_m"] and metrics["status"] == here["status"]
    assert [u["arrival_s"] for u in metrics["uavs"]] == [u["arrival_s"] for u in here["uavs"]]
    assert {k: v for k, v in metrics.items() if k not in TIMINGS} == {k: v for k, v in here.items()
                                                                     if k not in TIMINGS}
    assert metrics["planner"]["calls"] == here["planner"]["calls"] > 0


def test_head_on_exits_one_and_says_infeasible(tmp_path):
    res = cli("run", "head_on", "--seed", "1", "--no-rrd", "--particles", "100", "--out", str(tmp_path))
    assert res.returncode == 1, res.stdout + res.stderr
    metrics = json.loads((tmp_path / "head_on-s1.json").read_text())
    assert metrics["status"] == "infeasible" and metrics["los_events"] >= 1
    assert "infeasible" in res.stdout


@pytest.mark.parametrize("args, words", [
    (("run", "no_such_scenario"), "no such scenario"),
    (("run", "--particles", "0"), "--particles"),
    (("run", "--resolver", "magic"), "magic"),
    (("run", "--seed", "-3"), "--seed"),
    (("fly", "no_such_scenario"), "no such scenario"),
    (("show", "absent.rrd"), "absent.rrd"),
])
def test_bad_input_exits_two_with_one_line(args, words, tmp_path):
    res = cli(*args, cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and words in lines[0], res.stderr
    assert "Traceback" not in res.stderr


def test_identify_writes_a_model_file_the_predictor_reads(tmp_path):
    from testbed.predict.model import ModelParams, load_params

    out = tmp_path / "rascal110" / "model.toml"
    res = cli("identify", "rascal110", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert "a_psi" in res.stdout and "RMS" in res.stdout
    params = load_params(out.parent)
    assert params != ModelParams()  # fitted, not the draft's defaults
    bad = cli("identify", "no_such_plane")
    assert bad.returncode == 2 and "no_such_plane" in bad.stderr


# ----------------------------------------------------------------------------------------------
# flags: typed the same way in every command, --debug before or after the command

def _runner(args):
    from typer.testing import CliRunner

    from testbed.cli import app

    return CliRunner().invoke(app, args)


@pytest.mark.parametrize("args, flag", [
    (("run", "--particles", "x"), "--particles"),
    (("batch", "crossing_two", "--particles", "x"), "--particles"),
    (("run", "--particles", "1.5"), "--particles"),
    (("batch", "crossing_two", "--jobs", "1.5"), "--jobs"),
    (("batch", "crossing_two", "--timeout", "nan"), "--timeout"),
    (("batch", "crossing_two", "--timeout", "inf"), "--timeout"),
    (("show", "--web", "--port", "70000", "x.rrd"), "--port"),
    (("run", "--no-such-flag"), "--no-such-flag"),
])
def test_bad_flag_values_are_one_line_naming_the_flag(args, flag, tmp_path):
    res = cli(*args, cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and flag in lines[0], res.stderr
    assert args[-1] in lines[0] or flag == "--no-such-flag" or args[-1] == "x.rrd"
    assert not list(tmp_path.iterdir())  # nothing written


def test_flags_show_their_types_in_help():
    for command in ("run", "batch"):
        text = " ".join(_runner([command, "--help"]).output.split())
        assert "--particles INTEGER" in text, text
    text = " ".join(_runner(["batch", "--help"]).output.split())
    assert "--jobs INTEGER" in text and "--timeout SECONDS" in text


def test_debug_before_or_after_the_command(tmp_path, monkeypatch):
    import testbed.report

    def broken(out_dir):
        raise RuntimeError("boom [on purpose]")

    monkeypatch.setattr(testbed.report, "write_report", broken)
    runs = tmp_path / "b" / "runs"
    runs.mkdir(parents=True)
    (runs / "x-s0-paper.json").write_text(json.dumps({"scenario": "x", "seed": 0, "resolver": "paper",
                                                      "status": "ok"}))
    for args in (["report", str(tmp_path / "b"), "--debug"], ["--debug", "report", str(tmp_path / "b")]):
        res = _runner(args)
        assert res.exit_code == 3, res.output
        assert "Traceback" in res.output and "internal failure: RuntimeError: boom [on purpose]" in res.output
    quiet = _runner(["report", str(tmp_path / "b")])
    assert quiet.exit_code == 3 and "Traceback" not in quiet.output
    assert [ln for ln in quiet.output.splitlines() if ln.strip()] == [
        "internal failure: RuntimeError: boom [on purpose]"]


# ----------------------------------------------------------------------------------------------
# printing: bracketed text survives, paths stay whole, piped output is not widened

def test_bracketed_text_in_messages_survives(tmp_path):
    text = (Path(__file__).parents[1] / "scenarios" / "crossing_two.toml").read_text()
    cases = {
        "no_uav.toml": (text[:text.index("[[uav]]")], "[[uav]]"),
        "short_waypoint.toml": (text.replace("[[-600.0, 0.0], [600.0, 0.0]]", "[[-600.0], [600.0, 0.0]]"),
                                "[east, north] or [east, north, up]"),
        "nan_wind.toml": (text.replace("wind_mps = [0.0, 0.0, 0.0]", "wind_mps = [nan, 0.0, 0.0]"),
                          "got [nan, 0, 0]"),
        "markup_name.toml": (text.replace('name = "crossing_two"', 'name = "[red]x[/red]"'), "got '[red]x[/red]'"),
    }
    for name, (body, _) in cases.items():
        (tmp_path / name).write_text(body)
    res = cli("check", *cases, cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == len(cases)
    for (name, (_, words)), line in zip(cases.items(), lines):
        assert name in line and words in line, line


def _run_metrics(scenario, seed, resolver, sep, los):
    return {"scenario": scenario, "seed": seed, "resolver": resolver, "avoidance": resolver != "none",
            "status": "los" if los else "ok", "error": None, "minimum_separation_m": 20.0,
            "min_separation_m": sep, "los_events": los,
            "pairs": [{"a": "UAV1", "b": "UAV2", "min_separation_m": sep, "at_s": 30.0}],
            "planner": {"calls": 10, "replans": 2, "p50_ms": 12.34, "p95_ms": 123.45},
            "uavs": [{"id": "UAV1", "arrival_s": 55.0, "delay_s": -12.3}]}


def test_piped_report_is_not_widened_and_keeps_paths_whole(tmp_path):
    out = tmp_path / ("a-folder-with-a-long-name-" * 4) / "study"
    (out / "runs").mkdir(parents=True)
    for seed in range(3):
        for resolver, sep, los in (("paper", 35.0 + seed, 0), ("none", 12.5 + seed, 1)):
            (out / "runs" / f"paper_three_uav-s{seed}-{resolver}.json").write_text(
                json.dumps(_run_metrics("paper_three_uav", seed, resolver, sep, los)))
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    res = subprocess.run([sys.executable, "-m", "testbed.cli", "report", str(out)], capture_output=True,
                         text=True, timeout=300, env=env)
    assert res.returncode == 0, res.stdout + res.stderr
    table = [ln for ln in res.stdout.splitlines() if not ln.startswith("report:")]
    assert max(len(ln) for ln in table) <= 80, res.stdout
    assert f"report: {out / 'report' / 'index.md'}" in res.stdout.splitlines()
    assert "…" not in res.stdout and "P(LoS) [95% CI]" in res.stdout


# ----------------------------------------------------------------------------------------------
# the batch table at 80 columns

def _stats():
    rows = [("paper_three_uav", "paper", 100, 99, 12, 35.2, 41.0, 4.5, 12.34, 123.45, 3, 1),
            ("paper_three_uav", "fcfs", 100, 100, 100, 999.9, 1234.5, -12.3, 1.5, 2.25, 0, 0),
            ("paper_three_uav", "none", 20, 20, 20, 3.1, 8.4, 0.0, None, None, 0, 0),
            ("noncoop_intruder", "paper", 10, 0, 0, None, None, None, None, None, 0, 10),
            ("ring_4", "paper", 7, 7, 1, 18.0, 26.5, 1.25, 3.0, 9.75, 1, 0)]
    stats = []
    for sc, res, runs, fin, los, smin, smed, delay, p50, p95, infeas, failed in rows:
        from testbed.report import wilson_interval

        lo, hi = wilson_interval(los, fin)
        stats.append({"scenario": sc, "resolver": res, "runs": runs, "finished": fin, "los_runs": los,
                      "p_los": los / fin if fin else None, "p_los_low": lo if fin else None,
                      "p_los_high": hi if fin else None, "min_sep_min_m": smin, "min_sep_median_m": smed,
                      "mean_delay_s": delay, "planner_p50_ms": p50, "planner_p95_ms": p95,
                      "infeasible": infeas, "failed": failed})
    return stats


def _drawn(width, stats):
    from rich.console import Console

    from testbed.cli.tables import print_stats

    con = Console(width=width, record=True, file=open(os.devnull, "w"))
    print_stats(con, stats, title="batch study")
    return con.export_text()


def test_the_batch_table_fits_80_columns_with_every_value_whole():
    import re

    from testbed.report import STACKED_PARTS, TABLE_HEADERS, stacked_groups, table_cells

    stats = _stats()
    text = _drawn(80, stats)
    lines = text.splitlines()
    assert max(len(ln) for ln in lines) <= 80, text
    assert "…" not in text and "..." not in text
    # every header whole, on one line
    for _, headers in STACKED_PARTS:
        for h in headers:
            assert any(h in ln for ln in lines), (h, text)
    assert any("scenario" in ln for ln in lines) and any("resolver" in ln for ln in lines)
    # every scenario whole on a line of its own, every resolver's row whole and in order
    cells = table_cells(stats)
    for _, headers in STACKED_PARTS:
        for scenario, rows in stacked_groups(cells, headers):
            assert any(re.fullmatch(rf"\W*{re.escape(scenario)}\W*", ln) for ln in lines), (scenario, text)
            for row in rows:
                pattern = r"[ │┃|]+".join(re.escape(v) for v in row)
                assert any(re.search(pattern, ln) for ln in lines), (row, text)
    # every column of the wide table appears in exactly one of the two stacked tables
    numeric = [h for _, hs in STACKED_PARTS for h in hs]
    assert sorted(numeric) == sorted(TABLE_HEADERS[2:])


def test_a_wide_console_shows_one_table_of_every_column():
    from testbed.report import TABLE_HEADERS, table_cells

    text = _drawn(200, _stats())
    header_line = next(ln for ln in text.splitlines() if "scenario" in ln)
    positions = [header_line.index(h) for h in TABLE_HEADERS]
    assert positions == sorted(positions)  # one row of headers, in order
    for row in table_cells(_stats()):
        assert any(all(v in ln for v in row) for ln in text.splitlines()), row


# ----------------------------------------------------------------------------------------------
# --out: a file or an unwritable folder is bad input, before any work

def _unwritable_folder(tmp_path) -> Path:
    """An existing folder this process cannot create a file in (root ignores modes: then /sys)."""
    import tempfile

    ro = tmp_path / "read-only"
    ro.mkdir()
    ro.chmod(0o500)
    for candidate in (ro, Path("/sys")):
        try:
            with tempfile.TemporaryFile(dir=candidate):
                pass
        except OSError:
            return candidate
    pytest.skip("no folder here that this user cannot write into")


@pytest.mark.parametrize("command", [("run", "crossing_two", "--no-rrd"), ("fly", "crossing_two", "--no-rrd"),
                                     ("batch", "crossing_two", "--seeds", "0", "--no-rrd")])
@pytest.mark.parametrize("kind", ["file", "under_a_file", "unwritable"])
def test_out_that_cannot_be_written_exits_2_naming_out(command, kind, tmp_path):
    import time

    a_file = tmp_path / "a_file.txt"
    a_file.write_text("not a folder")
    out = {"file": a_file, "under_a_file": a_file / "sub",
           "unwritable": _unwritable_folder(tmp_path) if kind == "unwritable" else None}[kind]
    t0 = time.monotonic()
    res = cli(*command, "--out", str(out), cwd=tmp_path)
    took = time.monotonic() - t0
    assert res.returncode == 2, res.stdout + res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--out" in lines[0] and str(out) in lines[0], res.stderr
    assert "Traceback" not in res.stderr and took < 30.0
    assert a_file.read_text() == "not a folder"
    assert not list(tmp_path.glob("**/*.json"))


# ----------------------------------------------------------------------------------------------
# testbed show: only recordings; headless without --web says so; --web serves the web viewer

def _headless_env():
    return {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}


@pytest.fixture()
def recording(tmp_path):
    path = tmp_path / "tiny.rrd"
    code = ("import rerun as rr, sys\n"
            "rec = rr.RecordingStream('testbed_test')\n"
            "rec.save(sys.argv[1])\n"
            "rec.log('uav', rr.Points3D([[0.0, 0.0, 100.0]]))\n"
            "rec.flush()\n")
    subprocess.run([sys.executable, "-c", code, str(path)], check=True, timeout=120)
    assert path.stat().st_size > 0
    return path


def test_show_refuses_what_is_not_a_recording(tmp_path):
    (tmp_path / "x.json").write_text("{}")
    (tmp_path / "fake.rrd").write_text("{}")
    for name, words in (("x.json", "expected a Rerun recording (.rrd)"), ("fake.rrd", "not a Rerun recording")):
        res = subprocess.run([sys.executable, "-m", "testbed.cli", "show", str(tmp_path / name)],
                             capture_output=True, text=True, timeout=120, env=_headless_env())
        assert res.returncode == 2, res.stdout + res.stderr
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and name in lines[0] and words in lines[0], res.stderr


def test_show_without_a_display_says_so_and_suggests_web(recording):
    res = subprocess.run([sys.executable, "-m", "testbed.cli", "show", str(recording)], capture_output=True,
                         text=True, timeout=120, env=_headless_env())
    assert res.returncode == 2, res.stdout + res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "no display" in lines[0] and f"testbed show --web {recording}" in lines[0]
    assert res.stdout == ""


def test_show_web_serves_the_recording_on_the_loopback(recording):
    import queue
    import signal
    import threading
    import time
    import urllib.error
    import urllib.request
    from urllib.parse import urlsplit

    proc = subprocess.Popen([sys.executable, "-m", "testbed.cli", "show", "--web", "--port", "0",
                             "--grpc-port", "0", str(recording)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_headless_env())
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(ln) for ln in proc.stdout], daemon=True).start()
    try:
        url, deadline = None, time.monotonic() + 20.0
        while url is None and time.monotonic() < deadline and proc.poll() is None:
            try:
                line = lines.get(timeout=0.2)
            except queue.Empty:
                continue
            if line.startswith("web viewer: "):
                url = line.split(": ", 1)[1].strip()
        assert url is not None, proc.poll()
        assert urlsplit(url).hostname in ("127.0.0.1", "localhost"), url
        page = None
        while page is None and time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(url, timeout=2.0) as resp:
                    page = (resp.status, resp.read(2000))
            except (urllib.error.URLError, ConnectionError):
                time.sleep(0.2)
        assert page is not None and page[0] == 200 and b"<html" in page[1].lower(), page
        proc.send_signal(signal.SIGINT)  # Ctrl-C: the viewer stops with the command
        _, err = proc.communicate(timeout=15)
        assert proc.returncode == 130, err
        with pytest.raises((urllib.error.URLError, ConnectionError)):
            urllib.request.urlopen(url, timeout=2.0)
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=15)


# ----------------------------------------------------------------------------------------------
# run and fly fly in a child process: a native crash is a failed run, Ctrl-C still stops at once

def _lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip()]


@pytest.mark.parametrize("command", [("run", "--particles", "100"), ("fly",)])
def test_a_run_that_dies_by_a_signal_is_a_failed_run_with_one_line(command, tmp_path):
    from testbed.run.results import metrics_problem

    env = dict(os.environ, TESTBED_TEST_SIGSEGV_AFTER="3")  # the child's test hook (testbed/cli/child.py)
    res = subprocess.run([sys.executable, "-m", "testbed.cli", command[0], "crossing_two", *command[1:], "--no-rrd",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=300, env=env)
    assert res.returncode == 3, res.stdout + res.stderr
    path = tmp_path / "crossing_two-s0.json"
    lines = _lines(res.stderr)
    assert len(lines) == 1 and lines[0].startswith("run failed: the simulation died with SIGSEGV ("), res.stderr
    assert lines[0].endswith(f"metrics: {path}") and res.stdout == "" and "Traceback" not in res.stderr
    metrics = json.loads(path.read_text())
    assert metrics_problem(metrics) is None and metrics["status"] == "failed"
    assert "SIGSEGV" in metrics["error"] and metrics["error"] in lines[0]
    assert metrics["scenario"] == "crossing_two" and metrics["seed"] == 0 and metrics["rrd"] is None
    if command[0] == "run":
        assert metrics["resolver"] == "paper" and metrics["avoidance"] is True and metrics["particles"] == 100
        assert metrics["settings"]["particles"] == 100 and metrics["settings"]["rrd"] is False
    else:
        assert metrics["resolver"] == "none" and metrics["avoidance"] is False
        assert "particles" not in metrics and "settings" not in metrics


def _processes_naming(text: str) -> list[int]:
    """Pids of the processes whose command line contains `text` (a forked child has its parent's)."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and text.encode() in (proc / "cmdline").read_bytes():
                pids.append(int(proc.name))
        except OSError:
            continue
    return pids


@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="lists processes through /proc")
@pytest.mark.parametrize("how", ["Ctrl-C", "SIGTERM"])
def test_ctrl_c_during_a_run_stops_it_within_a_second_and_keeps_the_recording(how, tmp_path):
    import signal
    import time

    out = tmp_path / "interrupted"
    rrd = out / "crossing_two-s0.rrd"
    proc = subprocess.Popen([sys.executable, "-m", "testbed.cli", "run", "crossing_two", "--particles", "100",
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120.0
        while not (rrd.exists() and rrd.stat().st_size > 100_000) and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.02)
        size_then = rrd.stat().st_size
        if how == "Ctrl-C":
            os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C goes to the whole group
        else:
            proc.send_signal(signal.SIGTERM)  # to the command alone: its child is stopped with it
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=30)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert _lines(err) == ["interrupted"], err
    assert took < 1.5, took  # the command's own exit included
    assert not (out / "crossing_two-s0.json").exists()  # as in process: an interrupted run has no metrics
    assert rrd.stat().st_size >= size_then  # what was recorded is kept, flushed
    assert not list(out.glob(".*"))
    assert _processes_naming(str(out)) == []  # the child is gone too


def test_errors_inside_the_run_keep_their_exit_codes(tmp_path, monkeypatch):
    import testbed.run.loop
    from testbed.errors import InputError

    def bad_input(*args, **kwargs):
        raise InputError("expected something else, got [this]", file="x.toml", key="uav[0].speed")

    def broken(*args, **kwargs):
        raise RuntimeError("boom [in the child]")

    monkeypatch.setattr(testbed.run.loop, "simulate", bad_input)  # the forked child inherits the patch
    res = _runner(["run", "crossing_two", "--no-rrd", "--out", str(tmp_path)])
    assert res.exit_code == 2, res.output
    assert _lines(res.output) == ["error: x.toml: uav[0].speed: expected something else, got [this]"]
    monkeypatch.setattr(testbed.run.loop, "simulate", broken)
    for args in (["run", "crossing_two", "--no-rrd", "--out", str(tmp_path), "--debug"],
                 ["--debug", "run", "crossing_two", "--no-rrd", "--out", str(tmp_path)]):
        res = _runner(args)
        assert res.exit_code == 3, res.output
        assert "Traceback" in res.output and "in broken" in res.output, res.output
        assert _lines(res.output)[-1] == "internal failure: RuntimeError: boom [in the child]"
    quiet = _runner(["run", "crossing_two", "--no-rrd", "--out", str(tmp_path)])
    assert quiet.exit_code == 3 and _lines(quiet.output) == ["internal failure: RuntimeError: boom [in the child]"]
    assert not list(tmp_path.iterdir())


def test_the_console_script_and_python_m_behave_the_same(tmp_path):
    import shutil

    script = shutil.which("testbed", path=os.pathsep.join([str(Path(sys.executable).parent),
                                                           os.environ.get("PATH", "")]))
    if script is None:
        pytest.skip("no testbed console script installed")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).resolve().parents[1]),
                                                        os.environ.get("PYTHONPATH", "")]))
    cases = [("run", "--particles", "1000000000"), ("run", "--no-such-flag"), ("batch", "crossing_two", "--jobs", "0"),
             ("check", "crossing_two"), ("fly", "crossing_two", "--seed", "-1"), ("show", str(tmp_path / "x.json")),
             ("--help",)]
    for args in cases:
        by_m = subprocess.run([sys.executable, "-m", "testbed.cli", *args], capture_output=True, text=True,
                              timeout=120, env=env, cwd=tmp_path)
        by_script = subprocess.run([script, *args], capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
        assert by_script.returncode == by_m.returncode, args

        def same(text: str) -> str:  # Click names the program as it was started
            return " ".join(text.replace("python -m testbed.cli", "testbed").split())
        assert same(by_script.stdout) == same(by_m.stdout), args
        assert same(by_script.stderr) == same(by_m.stderr), args
