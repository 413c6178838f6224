"""Along-track spread as time windows (plan/windows.py, spread mode "time") and predictions carried
past the horizon (plan/carry.py)."""

from __future__ import annotations

import numpy as np
import pytest

from testbed.contracts import Trajectory
from testbed.plan.carry import along_rate, carry_along_plan
from testbed.plan.detect import detect
from testbed.plan.grid import cell_sequence
from testbed.plan.windows import time_at, widened_bounds, with_along

CELL_M = 10.0
SAFETY = 2.0


def _line(vid: str, start: tuple[float, float], heading: tuple[float, float], speed: float, t0: float,
          lateral_m: float, along_m: np.ndarray | None, n: int = 61) -> Trajectory:
    """A straight trajectory at constant speed: (n,) samples 1 s apart from t0 = 0, starting at
    `start` + speed * t0 along `heading` (so t0 > 0 means it is ahead of schedule)."""
    t = np.arange(n, dtype=float)
    u = np.array([*heading, 0.0]) / np.hypot(*heading)
    s = speed * (t + t0)
    pos = np.array([*start, 100.0])[None, :] + s[:, None] * u[None, :]
    return Trajectory(vid, t, pos, s, np.full(n, lateral_m), 15.0, 30.0, True, along_m=along_m)


def _seq(tr: Trajectory, boxes: str = "cells"):
    return with_along(cell_sequence(tr, CELL_M, boxes), tr)


def _cell_at(seq, s_m: float) -> int:
    return int(np.searchsorted(seq.s_in, s_m, side="right") - 1)


def test_widen_moves_each_end_by_the_along_spread_and_retimes_it():
    seq = _seq(_line("A", (0.0, 5.0), (1.0, 0.0), 20.0, 0.0, 3.0, np.full(61, 10.0)))
    k0, k1 = _cell_at(seq, 405.0), _cell_at(seq, 495.0)
    s_in, s_out, t_in, t_out = widened_bounds(seq, np.array([k0]), np.array([k1]))
    assert (s_in[0], s_out[0]) == pytest.approx((390.0, 510.0))
    assert (t_in[0], t_out[0]) == pytest.approx((19.5, 25.5))


def test_widen_never_moves_an_entry_behind_the_vehicle_and_extrapolates_past_the_end():
    seq = _seq(_line("A", (0.0, 5.0), (1.0, 0.0), 20.0, 0.0, 3.0, np.linspace(10.0, 40.0, 61)))
    s_in, s_out, t_in, t_out = widened_bounds(seq, np.array([0]), np.array([len(seq.cells) - 1]))
    assert s_in[0] == 0.0 and t_in[0] == 0.0
    assert s_out[0] == pytest.approx(1240.0)
    assert t_out[0] == pytest.approx(62.0)
    assert time_at(seq, np.array([610.0]))[0] == pytest.approx(30.5)


def test_a_trajectory_without_along_spread_is_left_as_it_is():
    seq = _seq(_line("A", (0.0, 5.0), (1.0, 0.0), 20.0, 0.0, 3.0, None))
    assert seq.along_in is None
    out = widened_bounds(seq, np.array([40]), np.array([49]))
    assert [float(x[0]) for x in out] == [400.0, 500.0, 20.0, 25.0]


def _crossing(offset_s: float, along: float | None) -> tuple[Trajectory, Trajectory]:
    """A east-bound and B north-bound, both at 20 m/s through (0, 0); A there at 30 s, B at 30 +
    offset_s. Lateral spread 4 m each; along-track spread growing from 2 m to 2 + along m."""
    q = None if along is None else 2.0 + np.linspace(0.0, along, 61)
    a = _line("A", (-600.0, 0.0), (1.0, 0.0), 20.0, 0.0, 4.0, q)
    b = _line("B", (0.0, -600.0), (0.0, 1.0), 20.0, -offset_s, 4.0, q)
    return a, b


def _smallest_clear_offset(along: float | None) -> float:
    """The smallest time offset (s, 0.1 s steps) at which the detector reports no collision."""
    for off in np.arange(0.0, 30.0, 0.1):
        if not detect(list(_crossing(float(off), along)), CELL_M, SAFETY, "time").has_collision:
            return float(off)
    raise AssertionError("no clear offset below 30 s")


def _min_distance(a: Trajectory, b: Trajectory, e_a: np.ndarray, e_b: np.ndarray) -> float:
    """Closest approach (m) of the two when each is displaced along its path by (T,) e (m)."""
    ua = (a.pos[-1] - a.pos[0]) / np.linalg.norm(a.pos[-1] - a.pos[0])
    ub = (b.pos[-1] - b.pos[0]) / np.linalg.norm(b.pos[-1] - b.pos[0])
    fine = np.linspace(0.0, 60.0, 6001)
    pa = np.stack([np.interp(fine, a.t, a.pos[:, i]) for i in range(3)], 1) + np.interp(fine, a.t, e_a)[:, None] * ua
    pb = np.stack([np.interp(fine, b.t, b.pos[:, i]) for i in range(3)], 1) + np.interp(fine, b.t, e_b)[:, None] * ub
    return float(np.min(np.linalg.norm(pa - pb, axis=1)))


ALONG_GROWTH_M = 40.0


def test_clear_time_windows_keep_every_along_error_within_its_quantile_apart():
    along = ALONG_GROWTH_M
    off = _smallest_clear_offset(along)
    a, b = _crossing(off, along)
    bound = SAFETY * CELL_M  # sigma_safe: the neighbourhood also holds both lateral spreads
    rng = np.random.default_rng(7)
    q = np.asarray(a.along_m)
    worst = _min_distance(a, b, -q, +q)  # A late, B early: the errors that close the gap
    assert worst >= bound + 8.0 - 1e-6  # + the two lateral spreads, 4 m each
    for _ in range(200):
        e_a = q * rng.uniform(-1.0, 1.0, q.size)
        e_b = q * rng.uniform(-1.0, 1.0, q.size)
        assert _min_distance(a, b, e_a, e_b) >= bound + 8.0 - 1e-6


def test_without_the_windows_the_same_errors_break_the_separation():
    off = _smallest_clear_offset(None)  # along-track spread ignored: windows not widened
    a, b = _crossing(off, None)
    q = 2.0 + np.linspace(0.0, ALONG_GROWTH_M, 61)
    assert off < _smallest_clear_offset(ALONG_GROWTH_M)
    assert _min_distance(a, b, -q, +q) < SAFETY * CELL_M + 8.0


def _profile_speed(v: float):
    return lambda s: np.full(np.shape(s), v)


def test_carry_follows_the_profile_on_the_path_and_grows_the_along_spread():
    q = np.linspace(2.0, 12.0, 31)  # 1/3 m/s
    tr = _line("A", (0.0, 0.0), (1.0, 0.0), 20.0, 0.0, 3.0, q, n=31)
    path = lambda s: np.stack([np.asarray(s), np.zeros_like(s), np.full_like(s, 100.0)], axis=-1)  # noqa: E731
    out = carry_along_plan(tr, path, 2000.0, _profile_speed(25.0), -5.0, 15.0, 1.0)
    assert out.t.size == 46 and out.t[-1] == 45.0
    assert out.s[-1] == pytest.approx(600.0 + 15 * 20.0, abs=0.05)
    assert out.pos[-1] == pytest.approx([900.0, 0.0, 100.0], abs=0.05)
    assert out.along_m[-1] == pytest.approx(12.0 + 15.0 / 3.0)
    assert np.all(out.spread_m[31:] == 3.0)
    assert out.predicted_until_s == 45.0
    assert along_rate(tr.t, q) == pytest.approx(1.0 / 3.0)


def test_carry_stops_at_the_path_end_with_a_sample_there():
    tr = _line("A", (0.0, 0.0), (1.0, 0.0), 20.0, 0.0, 3.0, np.full(31, 5.0), n=31)
    path = lambda s: np.stack([np.asarray(s), np.zeros_like(s), np.full_like(s, 100.0)], axis=-1)  # noqa: E731
    out = carry_along_plan(tr, path, 700.0, _profile_speed(20.0), 0.0, 15.0, 1.0)
    assert out.s[-1] == pytest.approx(700.0, abs=1e-6)
    assert out.t[-1] == pytest.approx(35.0, abs=1e-3)
    assert np.all(out.along_m[31:] == 5.0)  # a flat spread does not grow
    assert carry_along_plan(out, path, 700.0, _profile_speed(20.0), 0.0, 15.0, 1.0) is out


@pytest.mark.parametrize("margin_s, boxes", [(0.0, "cells"), (1.0, "cells"), (0.0, "path"), (1.0, "path")])
def test_the_compiled_pair_test_answers_as_cells_collide(margin_s, boxes):
    """windows.cells_collide_pairs (the detector's, compiled) against cells_collide (the readable
    reference) on 400 random range pairs of crossing and in-trail lines with along-track spreads,
    both time-margin branches; both answers occur, and they agree on every pair."""
    from testbed.plan.windows import cell_occupancy, cells_collide, cells_collide_pairs

    rng = np.random.default_rng(5)
    grow = np.linspace(2.0, 30.0, 61)
    seqs = [_seq(_line("A", (-300.0, 3.0), (1.0, 0.0), 20.0, 0.0, 5.0, grow), boxes),
            _seq(_line("B", (4.0, -300.0), (0.0, 1.0), 20.0, 0.5, 8.0, grow), boxes),
            _seq(_line("C", (-420.0, 3.0), (1.0, 0.0), 20.0, 0.0, 5.0, 0.5 * grow), boxes)]
    va, vb = rng.integers(0, 3, 400), rng.integers(0, 3, 400)
    keep = va != vb
    va, vb = va[keep], vb[keep]
    n = np.array([len(sq.t_in) for sq in seqs])

    def ranges(v):
        a = rng.integers(0, n[v])
        b = rng.integers(0, n[v])
        return np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)

    ka, kb = ranges(va), ranges(vb)
    sig = rng.uniform(1.0, 6.0, va.size)
    fast = cells_collide_pairs(cell_occupancy(seqs), va, ka, vb, kb, sig, margin_s)
    slow = [cells_collide(seqs[a], tuple(x), seqs[b], tuple(y), s, margin_s)
            for a, x, b, y, s in zip(va, ka, vb, kb, sig)]
    assert fast.tolist() == slow
    assert 0 < sum(slow) < len(slow)


# --- the pair's joint spread (windows.joint_extra_s, prediction.pair_share_quantile) ---------------


def test_the_joint_extra_makes_two_widths_the_joint_buffer():
    """a + b + extra is sqrt(2 (a^2 + b^2)) for any widths; the extra is zero for equal widths and
    within its bound EXTRA_BOUND * max(a, b), which the zone-level test uses."""
    from testbed.plan.windows import EXTRA_BOUND, joint_extra_s

    rng = np.random.default_rng(11)
    a, b = rng.uniform(0.0, 5.0, 1000), rng.uniform(0.0, 5.0, 1000)
    b[:100] = 0.0
    e = joint_extra_s(a, b)
    np.testing.assert_allclose(a + b + e, np.sqrt(2.0 * (a * a + b * b)), rtol=1e-12)
    assert np.all(e >= 0.0) and np.all(e <= EXTRA_BOUND * np.maximum(a, b) + 1e-12)
    assert np.all(joint_extra_s(a, a) == 0.0)


@pytest.mark.parametrize("ratio", [1.0, 0.5, 0.1, 0.0])
def test_shares_and_extra_hold_a_pair_of_independent_gaussian_errors_at_95_percent(ratio):
    """Two independent Gaussian along-track errors (std 1 and `ratio`): each vehicle's share, the
    order statistic of |error| at pair_share_quantile(0.95) of 4000 particles as the predictor reads
    it, plus the pair's extra, is a buffer that the leader's lag plus the follower's lead exceeds
    in 5 % of 400 000 draws (+- 0.5 %); the two shares alone (no extra) hold less once the spreads
    differ, and two-sided 95 % quantiles (the draft's windows) hold far more."""
    from testbed.plan.windows import joint_extra_s
    from testbed.predict.prediction import order_index, pair_share_quantile

    rng = np.random.default_rng(3)
    k = order_index(pair_share_quantile(0.95), 4000)
    share = [np.sort(np.abs(rng.normal(0.0, sd, 4000)))[k] for sd in (1.0, ratio)]
    buffer = share[0] + share[1] + float(joint_extra_s(share[0], share[1]))
    lag, lead = rng.normal(0.0, 1.0, 400_000), rng.normal(0.0, ratio, 400_000)
    fail = float(np.mean(lag + lead > buffer))
    assert abs(fail - 0.05) < 0.005
    if ratio < 0.5:
        assert np.mean(lag + lead > share[0] + share[1]) > 0.07
    assert np.mean(lag + lead > 1.96 * (1.0 + ratio)) < 0.03


def test_the_planner_keeps_the_joint_extra_between_two_unequally_spread_vehicles():
    """A crossing of two vehicles whose along-track spreads differ (B's a twentieth of A's): the
    problem's ordering constraints carry an extra of about 1.2 s, and the plan returned "ok"
    keeps, in both vehicles' exact profile times, the margin plus that extra between the first's
    exit and the second's entry (a QP and a verification without the extra leave 1.6-1.7 s)."""
    import dataclasses

    from testbed.config import PlannerConfig
    from testbed.plan.kinematics import profile_times
    from testbed.plan.planner import plan
    from testbed.plan.problem import build_problem
    from testbed.plan.types import VehicleState

    q = 2.0 + np.linspace(0.0, 3.0 * ALONG_GROWTH_M, 61)
    a = _line("A", (-600.0, 0.0), (1.0, 0.0), 20.0, 0.0, 4.0, q)
    b = _line("B", (0.0, -600.0), (0.0, 1.0), 20.0, 0.0, 4.0, 0.05 * q)
    det = detect([a, b], CELL_M, SAFETY, "time", time_margin_s=1.0)
    assert det.has_collision
    states = {v: VehicleState(v, 0.0, 20.0, 15.0, 30.0, 2.0, 20.0, 1200.0) for v in "AB"}
    config = dataclasses.replace(PlannerConfig(), margin_s=1.0, max_time_s=60.0)
    res = plan(det, states, 0.0, config)
    assert res.status == "ok"
    problem = build_problem(det, states, 0.0, config)
    (z,) = problem.zones
    order = tuple(res.orders[z.zone_id]) if res.orders else None
    assert order is not None
    cons = z.constraints(order)
    assert cons and max(c[4] for c in cons) > 1.0
    times = {v: profile_times(res.profiles[v], 0.0, problem.vehicles[v].s, problem.vehicles[v].wind) for v in "AB"}
    for first, second, pa, pb, extra in cons:
        gap = times[second][pb.k_in] - times[first][pa.k_out]
        assert gap >= config.margin_s + extra - 1e-6
