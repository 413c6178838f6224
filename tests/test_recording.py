"""A closed-loop run's Rerun recording: valid, complete, and of bounded size."""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess

from testbed.run.loop import run
from testbed.scenario import load_scenario

EXPECTED = [
    "/world/paths/A", "/world/uav/A/trail", "/world/uav/A/now", "/world/uav/A/plan", "/world/uav/A/particles",
    "/world/uav/A/particles/info", "/world/uav/A/predicted", "/world/zones", "/plots/airspeed/A/actual",
    "/plots/airspeed/A/command", "/plots/altitude/A", "/plots/lag/A", "/plots/lag/A/band_low",
    "/plots/lag/A/band_high",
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


class _Spy:
    """A RecordingStream stand-in that notes every call (method, entity path, static) and passes it on."""

    def __init__(self, rec):
        self.rec, self.calls = rec, []

    def __getattr__(self, name):
        method = getattr(self.rec, name)

        def call(*args, **kwargs):
            self.calls.append((name, args[0] if args else None, bool(kwargs.get("static"))))
            return method(*args, **kwargs)

        return call


def test_planning_periods_are_sent_as_columns_and_trails_once(tmp_path, monkeypatch):
    import math

    from testbed.run import record

    spies = []
    original = record.Recorder.__init__

    def spied(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self.rec = _Spy(self.rec)
        spies.append(self.rec)

    monkeypatch.setattr(record.Recorder, "__init__", spied)
    sc = dataclasses.replace(load_scenario("crossing_two"), duration_s=25.0)
    m = run(sc, 0, particles=50, out_dir=tmp_path)
    calls = spies[0].calls
    assert m["status"] != "failed", m["error"]
    flushes = math.ceil(sc.duration_s / record.FLUSH_S)
    for entity in ("world/uav/A/particles", "world/uav/A/predicted", "world/zones"):
        sent = [c for c in calls if c[1] == entity and not c[2]]
        assert {c[0] for c in sent} == {"send_columns"}, sent  # never one log call per period
        assert 1 <= len(sent) <= flushes + 1, (entity, len(sent), flushes)
    trail = [c for c in calls if c[1] == "world/uav/A/trail" and not c[2]]
    assert [c[0] for c in trail] == ["send_columns"]  # the whole trail in one call
    assert {c[1] for c in calls if c[0] == "log" and not c[2]} == {"events"}


def test_trail_segments_join_and_cover_every_sample_once():
    from testbed.run.record import trail_segments

    for n, step in ((1, 5), (2, 5), (5, 5), (6, 5), (7, 5), (101, 10), (100, 1)):
        starts, ends = trail_segments(n, step)
        assert starts[0] == 0 and ends[-1] == n - 1
        assert starts[1:] == ends[:-1]  # each segment starts where the one before ended
        assert n == 1 or all(0 < e - s <= step for s, e in zip(starts, ends))
        assert sum(e - s + 1 for s, e in zip(starts, ends)) == n + len(ends) - 1  # no sample logged twice but joints
