"""Separation metrics: closest approach between samples, LoS events, status precedence."""

from __future__ import annotations

import json

import numpy as np
import pytest

from testbed.run.metrics import pair_separation, status_of, write_json_atomic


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
