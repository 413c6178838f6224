"""A predicted trajectory ends where its UAV arrives (testbed/plan/arrival.py)."""

from __future__ import annotations

import numpy as np
import pytest

from testbed.contracts import Trajectory
from testbed.plan.arrival import ARRIVAL_TOL_M, cut_at_arrival
from testbed.plan.detect import detect

PATH_M = 500.0


def along_path(vid: str, s0: float, v: float = 20.0, horizon_s: float = 40.0) -> Trajectory:
    """A prediction on the east-west path x = 0..PATH_M that stops at its end, as the particles
    do: (T,) samples 1 s apart, 5 m across the path, along-track spread growing 1 m/s."""
    t = np.arange(0.0, horizon_s + 1e-9, 1.0)
    s = np.minimum(s0 + v * t, PATH_M)
    pos = np.column_stack([s, np.zeros_like(s), np.full_like(s, 100.0)])
    return Trajectory(vid, t, pos, s, np.full(t.size, 5.0), 15.0, 30.0, along_m=5.0 + t)


def test_the_cut_ends_the_trajectory_where_its_mean_reaches_the_end():
    tr = along_path("A", 0.0)  # reaches 499 m at 24.95 s, then sits at 500 m
    cut = cut_at_arrival(tr, PATH_M)
    assert cut.t[-1] == pytest.approx((PATH_M - ARRIVAL_TOL_M) / 20.0)
    assert cut.s[-1] == pytest.approx(PATH_M - ARRIVAL_TOL_M) and cut.pos[-1, 0] == pytest.approx(499.0)
    np.testing.assert_array_equal(cut.t[:-1], tr.t[:25])
    assert cut.along_m[-1] == pytest.approx(5.0 + cut.t[-1]) and cut.spread_m.shape == cut.t.shape
    # never there, or only at the last sample: unchanged; already there: its first sample
    assert cut_at_arrival(along_path("B", 0.0, horizon_s=20.0), PATH_M).t.size == 21
    last = along_path("C", 0.0, v=12.5)  # 500 m exactly at 40 s, the last sample
    assert cut_at_arrival(last, PATH_M) is last
    assert cut_at_arrival(along_path("D", PATH_M), PATH_M).t.size == 1


def test_a_leader_that_has_arrived_no_longer_blocks_the_end_of_the_path():
    """A follower 150 m behind its leader on the same path, both at 20 m/s: they never come
    closer than 150 m. Parked at the end point, the leader seems to meet the follower there (a
    collision no speed can solve: the leader never leaves); cut at its arrival, it does not."""
    lead, follow = along_path("LEAD", 150.0), along_path("FOLLOW", 0.0)
    parked = detect([lead, follow], 10.0, 2.0)
    assert parked.has_collision
    gone = detect([cut_at_arrival(lead, PATH_M), cut_at_arrival(follow, PATH_M)], 10.0, 2.0)
    assert not gone.has_collision
