"""The planner's compiled kernels (numba) give the same bits as their own code run by Python.

`kinematics.accel_step`, `schedule._envelope`, `schedule._arrival` and `schedule._yield_floor`
are the only implementations; each one's `py_func` is the same source executed by the interpreter, the
readable reference. Bit equality matters: the search compares arrival times against requested
ones, so an ulp can change a decision, and the golden runs were recorded before compilation.
"""

from __future__ import annotations

import numpy as np

from testbed.plan.kinematics import accel_step, decel_reach, model_arrival_times
from testbed.plan.schedule import _FOUND, _KEPT, _SLOWEST, _arrival, _envelope, _knot_times, _yield_floor


def _cases(rng: np.random.Generator, n: int, k: int):
    """n random envelopes' inputs: p0 (s/m), c (k,) a_max d (m^2/s^2) with some zero segments,
    floors (k+1,) between 1/45 and 1/12 s/m clipped to what braking from p0 reaches (the
    envelope's precondition, schedule.reach), knots s (k+1,) m."""
    for _ in range(n):
        p0 = float(1.0 / rng.uniform(15.0, 40.0))
        c = rng.uniform(0.0, 2.0 * 25.0, k)
        c[rng.random(k) < 0.1] = 0.0
        reach = [p0]
        for cj in c:
            reach.append(min(1.0 / 12.0, decel_reach(reach[-1], cj)))
        floor = np.minimum(1.0 / rng.uniform(12.0, 45.0, k + 1), reach)
        s = np.concatenate(([0.0], np.cumsum(rng.uniform(1.0, 25.0, k))))
        yield p0, c, floor, s


def test_accel_step_compiled_equals_its_python_code_bit_for_bit():
    rng = np.random.default_rng(3)
    p = 1.0 / rng.uniform(10.0, 50.0, 20000)
    c = rng.uniform(0.0, 100.0, 20000)
    c[:100] = 0.0
    got = np.array([accel_step(a, b) for a, b in zip(p, c)])
    ref = np.array([accel_step.py_func(a, b) for a, b in zip(p, c)])
    assert np.array_equal(got, ref)
    assert np.all(got <= p) and np.array_equal(got[:100], p[:100])  # c = 0: no change


def test_envelope_compiled_equals_its_python_code_and_keeps_its_limits():
    rng = np.random.default_rng(4)
    for p0, c, floor, _ in _cases(rng, 300, 60):
        got = _envelope(p0, c, floor)
        assert np.array_equal(got, _envelope.py_func(p0, c, floor))
        assert got[0] == p0 and np.all(got[1:] >= floor[1:])
        # the model's acceleration limit |p_a - p_b| <= c min(p_a, p_b)^3, up to round-off
        lo = np.minimum(got[:-1], got[1:])
        assert np.all(np.abs(np.diff(got)) <= c * lo**3 * (1.0 + 1e-9) + 1e-15)


def test_arrival_compiled_equals_the_arrival_times_of_the_envelope():
    rng = np.random.default_rng(5)
    for p0, c, floor, s in _cases(rng, 200, 40):
        reach = 1.0 / rng.uniform(12.0, 20.0, c.size + 1)
        J = int(rng.integers(0, c.size + 1))
        got = _arrival(s, p0, c, floor, reach, J)
        assert got == _arrival.py_func(s, p0, c, floor, reach, J)
        p = _envelope(p0, c, np.minimum(floor, reach))
        assert got == float(model_arrival_times(s[: J + 1], p[: J + 1])[-1])
        assert np.array_equal(_knot_times(s, p), model_arrival_times(s, p))


def test_yield_floor_compiled_equals_its_python_code_and_arrives_late_enough():
    """Every answer of the yield's bisections, found, impossible with and without best effort,
    gives the same code and bits both ways; a found floor reaches knot J no earlier than asked
    and slows only knots up to J (the dip), an impossible one holds the slowest speed there."""
    rng = np.random.default_rng(6)
    codes = set()
    for p0, c, floor, s in _cases(rng, 300, 40):
        reach = [p0]
        for cj in c:
            reach.append(min(1.0 / 12.0, decel_reach(reach[-1], cj)))
        reach = np.array(reach)
        floor = np.minimum(floor, reach)
        J = int(rng.integers(1, c.size + 1))
        hold = int(rng.integers(J, c.size + 1)) if rng.random() < 0.5 else -1
        t_fast = _arrival(s, p0, c, floor, reach, J)
        t_req = t_fast + float(rng.uniform(0.0, 2.0)) * (s[J] / 12.0 - t_fast)
        best = bool(rng.random() < 0.5)
        code, f = _yield_floor(s, p0, c, floor, reach, 1.0 / 12.0, J, t_req, best, hold)
        ref_code, ref_f = _yield_floor.py_func(s, p0, c, floor, reach, 1.0 / 12.0, J, t_req, best, hold)
        assert code == ref_code and np.array_equal(f, ref_f)
        codes.add(code)
        if code == _FOUND:
            assert _arrival(s, p0, c, f, reach, J) >= t_req
            assert np.array_equal(f[J + 1:], floor[J + 1:]) and np.all(f >= floor)
        elif code == _KEPT:
            assert not best and np.array_equal(f, floor)
        else:
            assert best and np.all(f[2:J + 1] == 1.0 / 12.0)
    assert codes == {_FOUND, _KEPT, _SLOWEST}
