"""Best effort when no plan holds at the stated probability: plan again on narrower spreads.

When the planner answers "infeasible" (no speed profile keeps every pair apart at the 95 %
quantiles of the predictions), its fallback keeps as much room as the speed limits allow in the
failing zones, but orders nobody there. ring_8 showed what that costs: eight UAVs meeting at one
point, no order at 95 %, and the fallback's UAVs met within 2-11 m. Orders that fit narrower
spreads still exist there (flown exactly, ring_8's eight pass 0.8 s apart).

So the loop detects again with every predicted spread (across the path and along it) scaled by
each factor of BEST_EFFORT_SCALES in turn, and plans on that detection. The first answer that is
"ok" (or "clear": at that scale the profiles being flown already separate everyone; or one that
orders every pair but head-on pairs no speed separates, `PlanResult.left_out`) is flown, if it
keeps every zone that the 95 % answer resolved resolved at 95 % (the same order, verified with
the exact kinematics on the 95 % problem, head-on pairs left out): the best effort never gives up
a pair that the full spreads could still order. An answer that already orders at 95 % every pair
but such head-on ones is flown as it is. The period stays "infeasible" and its message says at
which scale the flown plan holds. Nothing is claimed at the stated probability that was not found
there.

Each of these planner calls has the whole `max_time_s` budget (a hard limit per call, as for the
first one), so a period can spend up to 1 + len(BEST_EFFORT_SCALES) budgets planning: ring_8's
95 % search uses most of its budget before it gives up, and with only what it left the best effort
found nothing there (seeds 0-2: still 0.9-8.8 m; with a budget of its own: 21-36 m, no loss).

Off for the draft resolver (`PlannerConfig.best_effort`, run/draft.py): the draft has no such step.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable

from testbed.config import PlannerConfig
from testbed.contracts import Trajectory
from testbed.plan.planner import plan
from testbed.plan.problem import build_problem
from testbed.plan.qp import QPSolver
from testbed.plan.types import Detection, PlanResult, VehicleState
from testbed.plan.verify import joined_profile, verify
from testbed.profile import SpeedProfile

BEST_EFFORT_SCALES = (0.5, 0.0)
"""The spread factors tried in turn. 0.5 of a 95 % quantile is about one standard deviation of a
Gaussian error (1.645 sigma at 95 % one-sided, 1.96 sigma two-sided) across the path, and 0.58
sigma along it (the along-track spread is each vehicle's share of a pair's quantile, 1.163 sigma,
plan/windows.py); 0 plans on the mean predictions with the safety distance and the time margin
only."""

BEST_EFFORT_MARGIN_S = 1.0
"""The eq. 14 margin (s) of the plans on narrowed spreads, when the scenario's is smaller. At 95 %
the along-track uncertainty is in the time windows and the draft's margin of 0 is enough; a
best effort gives that buffer up (half of it, then all of it), and a fixed second between two
UAVs' ranges stands in for it. Calibrated on ring_8 seeds 100-111 (docs/planner.md): with a
margin of 0 here as at 95 %, separation was lost in 3 of 12 runs; with 1 s here and 0 at 95 %, in
none (1 of 12 with 1 s in both)."""


def narrowed(traj: Trajectory, scale: float) -> Trajectory:
    """The trajectory with its spreads (across the path, spread_m, and along it, along_m; both
    (T,) m) scaled by `scale` >= 0; positions and times unchanged."""
    along = None if traj.along_m is None else traj.along_m * scale
    return replace(traj, spread_m=traj.spread_m * scale, along_m=along)


def keeps_resolved(full: PlanResult, detection: Detection, states: dict[str, VehicleState], t_now: float,
                   config: PlannerConfig, profiles: dict[str, SpeedProfile]) -> bool:
    """Whether `profiles`, flown from the current speeds, keep every zone that the 95 % answer
    `full` resolved (full.orders, when verified; the fallback's orders are not) in that order with
    the margin, on the 95 % detection."""
    if not full.orders or not full.orders_verified:
        return True
    problem = build_problem(detection, states, t_now, config)
    if full.left_out:  # the head-on pairs were left out of the orders: check the rest
        problem = replace(problem, zones=tuple(z.without_head_on() or z for z in problem.zones
                                               if set(z.links) - set(z.head_on_pairs)))
    zones = {z.zone_id for z in problem.zones}
    orders = {zid: o for zid, o in full.orders.items() if zid in zones}
    joined = {vid: joined_profile(profiles[vid], float(m.s[0]), m.v_now, states[vid].a_max, m.wind)
              for vid, m in problem.vehicles.items() if vid in profiles}
    if set(joined) != set(problem.vehicles):
        return False
    return not verify(problem, joined, orders, states)


def best_effort(full: PlanResult, detection: Detection, redetect: Callable[[float, float], Detection],
                states: dict[str, VehicleState], t_now: float, config: PlannerConfig,
                current: dict[str, SpeedProfile], qp_solver: QPSolver | None) -> PlanResult:
    """The answer to fly after the "infeasible" answer `full` (module docstring).

    Args:
        full: the planner's answer on the full spreads; detection: its detection.
        redetect: the detection of the same predictions with their spreads scaled by a factor
            and the given time margin (s).
        states, t_now, config, current, qp_solver: as the planner's call had them.

    Returns:
        `full` when no scale gives an acceptable plan; else that plan, with status "infeasible"
        and a message naming the scale.
    """
    if full.left_out:  # every pair speed can separate is ordered at 95 % already
        return full
    narrow_config = replace(config, margin_s=max(config.margin_s, BEST_EFFORT_MARGIN_S))
    for scale in BEST_EFFORT_SCALES:
        narrow = redetect(scale, narrow_config.margin_s)
        if not narrow.has_collision:
            answer, how = dict(current), "the profiles being flown separate every pair"
        else:
            res = plan(narrow, states, t_now, narrow_config, current=current, qp_solver=qp_solver)
            if not (res.status == "ok" or res.left_out):
                continue
            answer, how = res.profiles, res.message
        if keeps_resolved(full, detection, states, t_now, config, answer):
            return replace(full, profiles={**full.profiles, **answer},
                           message=f"{full.message}; best effort, flown: at {scale:g} x the spreads, {how}")
    return full
