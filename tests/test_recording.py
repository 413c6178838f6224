"""A closed-loop run's Rerun recording: valid, complete, and of bounded size."""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess

from testbed.run.loop import run
from testbed.scenario import load_scenario

EXPECTED = [
    "/world/paths/A", "/world/uav/A/trail/000", "/world/uav/A/now", "/world/uav/A/particles",
    "/world/uav/A/predicted", "/world/zones", "/plots/airspeed/A/actual", "/plots/airspeed/A/command",
    "/plots/separation/A-B/distance", "/plots/separation/A-B/required", "/plots/separation/A-B/minimum",
    "/events",
]


def test_closed_loop_recording_is_valid_and_has_every_layer(tmp_path):
    sc = load_scenario("crossing_two")
    sc = dataclasses.replace(sc, duration_s=40.0,
                             environment=dataclasses.replace(sc.environment, turbulence="light"))
    m = run(sc, 0, particles=100, out_dir=tmp_path)
    rrd = tmp_path / "crossing_two-s0.rrd"
    assert m["rrd"] == str(rrd) and rrd.is_file()
    assert json.loads((tmp_path / "crossing_two-s0.json").read_text())["rrd"] == str(rrd)
    verify = subprocess.run(["rerun", "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr
    printed = subprocess.run(["rerun", "rrd", "print", str(rrd)], capture_output=True, text=True, timeout=120)
    assert printed.returncode == 0, printed.stderr
    paths = set(re.findall(r"/(?:world|plots|events)[A-Za-z0-9_/\-]*", printed.stdout))
    missing = [p for p in EXPECTED if p not in paths]
    assert not missing, missing
    # 40 s of two UAVs with 100 particles each: linear in time, a few MB at most
    assert rrd.stat().st_size < 8_000_000


def test_paper_scenario_recording_at_the_defaults_stays_small(tmp_path):
    m = run(load_scenario("paper_three_uav"), 0, out_dir=tmp_path)
    rrd = tmp_path / "paper_three_uav-s0.rrd"
    assert m["particles"] == 1000
    assert rrd.stat().st_size < 50_000_000
    verify = subprocess.run(["rerun", "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr


def test_a_recording_that_cannot_be_finished_fails_the_run_but_keeps_its_metrics(tmp_path, monkeypatch):
    from testbed.run.record import Recorder

    def full_disk(self):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Recorder, "close", full_disk)
    sc = dataclasses.replace(load_scenario("crossing_two"), duration_s=5.0)
    m = run(sc, 0, particles=50, out_dir=tmp_path)
    assert m["status"] == "failed" and m["error"].startswith("recording failed: OSError")
    assert m["rrd"] is None and m["sim_time_s"] == 5.0
    assert json.loads((tmp_path / "crossing_two-s0.json").read_text()) == m
