"""The velocity planner: Detection + vehicle states -> a verified speed profile per cooperative UAV.

`plan` is the one entry point of the closed loop; the resolver (resolvers.py, named by
PlannerConfig.resolver) decides how the profiles are found: "paper" (the default: search tree of
section 4, then the QP of section 5; paper.py), "fcfs" or "none". Whatever the resolver, an
answer with status "ok" has passed `verify.verify`: every returned profile re-timed with the
exact kinematics (kinematics.profile_times) meets every ordering constraint of eq. 14 with the
requested margin, its speed limits, its acceleration limit, and starts at the vehicle's current
speed.

The rooms of the planner, in the direction of their imports (each imports only the ones after
it; import-linter checks it): planner -> resolvers -> paper -> fallback | qp | search -> verify |
schedule -> problem | kinematics -> types | tolerances.

Statuses (testbed.config.PlanStatus):
- "clear": the detection has no collision; the profiles are the ones given in `current` (the
  plan being flown), or the nominal constant v_ref for vehicles without one;
- "ok": the collisions are resolved and the profiles verified (or the plan being flown still
  resolves them and is kept unchanged, paper.py);
- "infeasible": no combination of arrival orders could be flown within the limits and the budget.
  The message names the zone and the vehicles of the (last) failure. The profiles are the
  fallback's (fallback.py: within speed and acceleration limits, checked), or, when only some
  zones cannot be ordered at all, profiles that resolve (verified) all the others (paper.py), or,
  when the time budget passed before the fallback was checked, the profiles being flown;
- "unresolved": only from the "none" resolver: a collision exists and it, by design, does nothing.

Time budget: config.max_time_s bounds every call (plan/deadline.py). The phases read one
deadline, passed down as a value; a call that reaches it returns the best answer found so far,
its message says so and names the phase (PlanResult.budget_phase); "ok" only for what passed
`verify`. Such a result depends on the machine's speed and load (docs/planner.md "Budget").

Decisions (docs/planner.md): the margin of eq. 14 is a time margin (PlannerConfig.margin_s)
between one vehicle's exit of a zone and the next one's entry; the QP is kept only when it is
solved, its cost is not above the tree's and it passes verification, otherwise the tree's
schedule (fastest profiles of the chosen orders) is returned if it passes, and "infeasible" if
nothing passes.
"""

from __future__ import annotations

import time

from testbed.config import PlannerConfig
from testbed.plan.deadline import Clock, Deadline
from testbed.plan.qp import QPSolver
from testbed.plan.resolvers import get_resolver
from testbed.plan.types import Detection, PlanResult, VehicleState
from testbed.profile import SpeedProfile


def plan(
    detection: Detection,
    states: dict[str, VehicleState],
    t_now: float,
    config: PlannerConfig,
    current: dict[str, SpeedProfile] | None = None,
    qp_solver: QPSolver | None = None,
    clock: Clock = time.monotonic,
) -> PlanResult:
    """Plan the speed profiles of the cooperative vehicles for one planning period.

    Args:
        detection: the detector's answer (zones, collisions, cell sequences).
        states: VehicleState per vehicle id (every vehicle of a zone must have one, except a
            mobile obstacle whose detection role is "noncooperative").
        t_now: current absolute time (s): the time of every state.
        config: the planner's settings (the scenario's [planner] table; resolver, margin_s,
            budget, QP stay model, keep, partial, segmentation).
        current: the profiles being flown (returned unchanged on "clear"); default: constant v_ref.
        qp_solver: a qp.QPSolver whose cache warm-starts the replans of one run (keep one per
            run; without it every call solves cold, which keeps runs independent).
        clock: the monotonic clock (s) the time budget config.max_time_s is read on; a test may
            pass a fake one (plan/deadline.py).

    Returns:
        PlanResult (statuses in the module docstring); budget_phase names the phase in which the
        call reached its time budget (None: it did not).

    Raises:
        InputError: unknown resolver (key "planner.resolver").
        InternalError: a vehicle of a zone without a state, or another broken precondition.
        KeyboardInterrupt: SIGINT arrived during a QP solve (OSQP traps it; qp.py re-raises).
    """
    resolver = get_resolver(config.resolver)
    return resolver(detection, states, t_now, config, current, qp_solver, Deadline.after(config.max_time_s, clock))
