"""Tighten a plan being flown as its encounter nears: plan again in periods without a collision.

Why: a conflict is first resolved on the spreads of up to 30 s ahead, which ask for wide time
gaps; the spreads shrink as the encounter comes closer, but the loop planned only when a
collision was predicted, so the gaps chosen far out were flown to the end (crossing_two: the two
UAVs passed 100-105 m apart against a 20 m minimum, the time gap planned at t = 0 s).

What (PlannerConfig.improve, the `paper` resolver only): in a period whose prediction has
conflict zones but no collision, while some cooperative UAV of a zone flies a profile other than
its nominal speed (`worth_tightening`), the planner solves the zones again on the current
prediction, the orders being flown tried first, with a larger slack (TIGHTEN_SLACK_RATE: the
margin grows with the time to the encounter, since the windows of a far encounter move more from
one prediction to the next). The new plan replaces the flown one only when its cost J (the
squared deviation from the nominal stay times, on the same problem) is below TIGHTEN_GAIN_REL
of the flown plan's, and only once it is confirmed on its own prediction (run/confirm.py's
second call, `on_own_prediction`: "clear" or "ok"). Any other answer leaves the plan being
flown, which resolves every zone, as it is. A call has a quarter of the planner's budget
(TIGHTEN_BUDGET_SHARE). The planner calls this makes are counted in
metrics["tightening_calls"], the periods that flew a tighter plan in
metrics["tightened_periods"]; neither counts as a planning period answered (planner.calls,
plan_events), which are the periods with a predicted collision.

Measured on the calibration seeds (docs/planner.md, "Tightening"): without the larger slack,
ring_4 seed 4 ended "infeasible" (a plan tightened at t = 10 s, 20 s before the encounter, left
no room for the next predictions); with a fixed extra margin of 1 s instead, crossing_two kept
none of the gain.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from testbed.config import PlannerConfig
from testbed.plan.deadline import BudgetReached, Deadline
from testbed.plan.paper import solve_problem
from testbed.plan.problem import build_problem
from testbed.plan.qp import QPSolver
from testbed.plan.types import Detection, PlanResult, VehicleState
from testbed.plan.verify import exact_cost
from testbed.profile import SpeedProfile
from testbed.run.confirm import changed_profiles, on_own_prediction

TIGHTEN_GAIN_REL = 0.8
"""A tighter plan replaces the flown one when its cost J is below this share of the flown plan's
J on the same problem."""
TIGHTEN_SLACK_RATE = 0.05
"""The tighter plan keeps an extra margin of this much per second to the encounter (s/s; the
problem's slack_rate, 0.02 by default): room for the next predictions to move the windows,
which move more the farther the encounter is."""
NOMINAL_TOL_MPS = 1e-3
"""A profile whose speeds from the UAV's position on are all within this of its nominal v_ref
(m/s) leaves nothing to tighten. The QP's answers carry round-off of 1e-7 to 1e-5 m/s on the
segments it did not slow (OSQP's tolerance), so an exact comparison kept the tightening running
after the plan had returned to nominal (paper_three_uav seeds 0 and 1: the last 6 of 29 calls,
each a full search and QP against a flown plan whose J was 1e-11 to 1e-9 s^2, none of which
replaced it; on seed 2 one such call flew a "tightened" plan, J 9e-15 -> 2e-16 s^2, which was
round-off); 1 mm/s is far below what the autopilot resolves in any turbulence."""
TIGHTEN_BUDGET_SHARE = 0.25
"""A tightening call has this share of `max_time_s` (a call that reaches it flies nothing new).
The tightening is optional work repeated every period an encounter is in view: lanes_8 (6-16
zones) spent 0.4-1.6 s per call on 26 calls in its first 40 s, none of which beat the flown
plan, which doubled the run's wall time; crossing_two's and paper_three_uav's calls take
0.02-0.3 s."""


def off_nominal_ahead(profile: SpeedProfile, state: VehicleState) -> bool:
    """Whether the profile commands a speed other than the UAV's nominal v_ref anywhere from where
    it is now (state.s_m) on, by more than NOMINAL_TOL_MPS."""
    ahead = np.append(profile.v_mps[profile.s_m > state.s_m], profile.speed_at_scalar(state.s_m))
    return bool(np.any(np.abs(ahead - state.v_ref) > NOMINAL_TOL_MPS))


def worth_tightening(config: PlannerConfig, detection: Detection, states: dict[str, VehicleState],
                     current: dict[str, SpeedProfile]) -> bool:
    """Whether a period is one to tighten the plan in: `paper` with PlannerConfig.improve, conflict
    zones and no collision, and a cooperative UAV of some zone flying off its nominal speed on
    the rest of its path (`off_nominal_ahead`)."""
    if config.resolver != "paper" or not config.improve or detection.has_collision or not detection.zones:
        return False
    in_zones = {v.vehicle for z in detection.zones for v in z.visits}
    return any(uid in current and off_nominal_ahead(current[uid], states[uid]) for uid in in_zones)


def improved(detection: Detection, states: dict[str, VehicleState], t_now: float, config: PlannerConfig,
             current: dict[str, SpeedProfile], qp_solver: QPSolver | None,
             plan_on_own_prediction: Callable[[dict[str, SpeedProfile]], PlanResult]) -> PlanResult | None:
    """In a period `worth_tightening`, a confirmed plan that costs clearly less than the one being
    flown, or None (module docstring). current: the cooperative UAVs' profiles being flown, by id;
    plan_on_own_prediction: as for run/confirm.py's `confirmed`."""
    config = replace(config, keep=False, slack_rate=max(config.slack_rate, TIGHTEN_SLACK_RATE))
    deadline = Deadline.after(TIGHTEN_BUDGET_SHARE * config.max_time_s)
    try:
        problem = build_problem(detection, states, t_now, config, deadline.for_phase("problem"))
    except BudgetReached:
        return None
    if not problem.zones:
        return None
    flown_cost = exact_cost(problem, current)
    first = solve_problem(problem, detection, states, config, current, qp_solver, deadline)
    changed = changed_profiles(first, current)
    if first.status != "ok" or not changed or first.budget_phase is not None:
        return None
    if not first.cost < TIGHTEN_GAIN_REL * flown_cost:
        return None
    flown, _ = on_own_prediction(first, changed, current, plan_on_own_prediction)
    return None if flown is None else replace(flown, message=f"tightened: {flown.message}")
