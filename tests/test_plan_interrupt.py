"""Ctrl-C while OSQP solves stops the planner (issue 14 item 2).

OSQP 1.x traps SIGINT during a solve and returns early with the status "interrupted"; before, the
planner then fell back to the tree's answer and the run went on. The test sends SIGINT to its own
process while plan() runs, with a Python handler that only records a signal landing outside a
solve (so no KeyboardInterrupt can come from Python's own handling): a KeyboardInterrupt out of
plan() can then only be the QP's. Timing is not assumed: the attempt is repeated, at several
fractions of the call's duration, until one signal lands inside a solve (bounded).
"""

from __future__ import annotations

import os
import signal
import threading
import time

from test_plan import CFG, straight_encounter
from testbed.plan.planner import plan
from testbed.plan.problem import build_problem
from testbed.plan.search import search

ATTEMPTS = 24
FRACTIONS = (0.6, 0.8, 0.7, 0.9, 0.5, 0.75)
"""When to send SIGINT, as fractions of a measured plan() call; the QP is its later part."""


def lanes(n=4, gap_m=200.0, v=25.0, lead_m=400.0, horizon_s=60.0):
    """n eastbound and n northbound lanes gap_m apart (benchmarks/plan_speed.py lanes8 for n = 4),
    200 m along their paths: feasible, with a QP of a few hundred knots."""
    half = gap_m * (n - 1) / 2 + lead_m
    specs = []
    for i in range(n):
        c = -gap_m * (n - 1) / 2 + gap_m * i
        for vid, start, goal in ((f"E{i}", (-half, c), (half, c)), (f"N{i}", (c, -half), (c, half))):
            specs.append(dict(id=vid, start=start, goal=goal, s=8.0 * v, v=v, v_ref=v, v_min=15.0, v_max=40.0))
    return straight_encounter(specs, horizon_s=horizon_s, spread_m=5.0)


def test_sigint_during_the_qp_solve_raises_keyboard_interrupt_out_of_plan():
    det, st = lanes()
    tree = search(build_problem(det, st, 0.0, CFG), max_nodes=CFG.max_nodes, max_time_s=CFG.max_time_s)
    assert tree.feasible and tree.nodes == 1  # the QP runs on every call
    t0 = time.perf_counter()
    res = plan(det, st, 0.0, CFG)
    call_s = time.perf_counter() - t0
    assert res.status == "ok" and "by the qp profile" in res.message, res.message

    outside: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: outside.append(signum))
    interrupted = None
    try:
        for attempt in range(ATTEMPTS):
            sender = threading.Timer(call_s * FRACTIONS[attempt % len(FRACTIONS)], os.kill,
                                     (os.getpid(), signal.SIGINT))
            sender.start()
            try:
                plan(det, st, 0.0, CFG)  # no QPSolver: every call sets up and solves cold
            except KeyboardInterrupt as exc:
                interrupted = exc
            finally:
                sender.join()
            if interrupted is not None:
                break
    finally:
        signal.signal(signal.SIGINT, previous)
    assert interrupted is not None, f"no SIGINT landed inside a solve in {ATTEMPTS} attempts ({len(outside)} outside)"
    assert "OSQP" in str(interrupted)
    # the earlier attempts' signals landed outside a solve and were only recorded (or, rarely, just
    # after OSQP's last check, which it absorbs)
    assert len(outside) <= attempt


def test_a_signal_outside_a_solve_leaves_the_answer_unchanged():
    # the same handler, a signal before the call: the planner's answer is the uninterrupted one
    det, st = lanes()
    expected = plan(det, st, 0.0, CFG)
    outside: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: outside.append(signum))
    try:
        os.kill(os.getpid(), signal.SIGINT)
        res = plan(det, st, 0.0, CFG)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert outside == [signal.SIGINT]
    assert res.message == expected.message and res.cost == expected.cost
