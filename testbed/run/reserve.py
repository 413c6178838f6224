"""When no plan fits the planning band and the collision is imminent: plan once more in the
UAVs' whole speed ranges.

Under schedule tracking the planner plans each UAV inside its speed limits less the law's
reserve (vehicle_states.planning_band, PlannerConfig.tracking_reserve_mps, 1.5 m/s at each
end), so that a plan leaves the law room to pull the UAV back onto its schedule. An encounter
that needs a little more than the band is then answered "infeasible" although the UAV could fly it: crossing_two seed
8 at t = 22 s, where B, already at the band's 16.5 m/s floor, had to reach its range 0.11 s later
than it could, and the run was marked "infeasible" for it two seconds later (seed 8 no longer
meets it since the QP's close knots were tied, plan/qp_exact.py; tests/test_reserve.py flies
seed 84). So after an
"infeasible" answer for a collision predicted to start within the next period plus
loop.IMMINENT_S (one that would mark the run "infeasible"), the loop plans once more with each
UAV's whole range (`in_whole_range`), and flies an "ok" answer there. Only then: tried after
every "infeasible" answer, it moved earlier plans to the speed limits and ring_4 seed 4 ended
"infeasible" where it had not (docs/planner.md). What it costs is said, not hidden: the message
names it, metrics["reserve_periods"] counts it, and the law has no room left beyond a limit the
plan flies at; the particles' law clips at the same limits, so the prediction under that plan
(its confirmation, run/confirm.py) carries the spread that costs. An answer that is not "ok" there changes nothing: the first one stands (and
its best effort follows, run/best_effort.py). Off for the draft (PlannerConfig.whole_range).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

from testbed.plan.types import PlanResult, VehicleState

States = dict[str, VehicleState]


def in_whole_range(result: PlanResult, band: States, whole: Callable[[], States],
                   replan: Callable[[States], PlanResult]) -> tuple[PlanResult, States]:
    """The answer to fly and the states it was planned on.

    Args:
        result: the planner's answer on `band`, the states inside the planning band.
        whole: the same states in the UAVs' whole speed ranges (called only when needed).
        replan: the planner's call on given states.

    Returns:
        (result, band) unless `result` is "infeasible", the whole ranges are wider than the band
        and the planner answers "ok" on them; then that answer, its message saying so, and the
        whole-range states.
    """
    if result.status != "infeasible":
        return result, band
    wide = whole()
    if all((wide[v].v_min, wide[v].v_max) == (band[v].v_min, band[v].v_max) for v in band):
        return result, band
    res = replan(wide)
    if res.status != "ok":
        return result, band
    return replace(res, message=f"{res.message}; in the UAVs' whole speed ranges (the schedule law's "
                                f"reserve used): within the planning band, {result.message}"), wide
