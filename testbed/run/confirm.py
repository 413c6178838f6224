"""Plan on the spreads the plan will have: predict the UAVs under a new plan and plan again.

Why: each period's prediction is made for the profiles being flown, and the planner orders the
UAVs on its time windows. A new plan changes what the next prediction sees: a UAV sent to the
edge of its planning band, where the schedule law can correct one way only, or one delayed past
its old arrival, has a wider along-track spread at the zone than the prediction the plan was
made on (ring_4, seed 2: R0's along-track quantile at the exit of its range with R2 grew from
20 m to 31 m in the period after its new plan, and the plan being flown missed its 1 s margin
in the following periods; without this step 14 of 18 of that run's periods were answered
"infeasible").

What (PlannerConfig.confirm): after an "ok" answer that changes some UAV's profile, the loop
predicts every tracked UAV under the new profiles (each changed UAV's schedule issued now, as its
autopilot will get it; random numbers from the seed's "confirm" stream, so that the run's own
predictions keep theirs), detects on that prediction, and calls the planner once more with the
new profiles as the plan being flown (`confirmed`):
- "ok": flown; the new plan itself when it still verifies on its own prediction (kept
  unchanged), else the planner's answer on that prediction;
- "clear" (no conflict on its own prediction): the new plan is flown as found;
- "infeasible": the new plan is flown as found, its message saying that it was not confirmed: it
  resolves the prediction of the plan being flown, the loop's standard for every answer, and the
  next period plans again.
The second call has a `max_time_s` of its own, like the best effort's (docs/planner.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

from testbed.plan.types import PlanResult
from testbed.profile import SpeedProfile


def changed_profiles(result: PlanResult, current: dict[str, SpeedProfile]) -> dict[str, SpeedProfile]:
    """The profiles of `result` that differ from the ones being flown (`current`, by UAV id)."""
    return {uid: p for uid, p in result.profiles.items() if uid in current and not p.same_as(current[uid])}


def confirmed(first: PlanResult, current: dict[str, SpeedProfile],
              plan_on_own_prediction: Callable[[dict[str, SpeedProfile]], PlanResult]) -> PlanResult:
    """The answer to fly after `first` (module docstring).

    Args:
        first: the planner's answer on the prediction of the profiles being flown.
        current: the cooperative UAVs' profiles being flown, by id.
        plan_on_own_prediction: given every cooperative UAV's profile under the new plan, the
            planner's answer on the prediction made under them (that plan as the one being flown).

    Returns:
        `first` unless it is "ok" with new profiles and the second answer is "ok" (then the
        second answer, its profiles completed by the first's new ones for the UAVs it does not
        plan: they were predicted under those) or "infeasible" (then `first` with a message
        saying so).
    """
    changed = changed_profiles(first, current)
    if first.status != "ok" or not changed:
        return first
    flown, second = on_own_prediction(first, changed, current, plan_on_own_prediction)
    if flown is not None:
        return flown
    return replace(first, message=f"{first.message}; not confirmed on its own prediction "
                                  f"({second.status}: {second.message})")


def on_own_prediction(first: PlanResult, changed: dict[str, SpeedProfile], current: dict[str, SpeedProfile],
                      plan_on_own_prediction: Callable[[dict[str, SpeedProfile]], PlanResult]
                      ) -> tuple[PlanResult | None, PlanResult]:
    """The second call of the module docstring on `first`, whose new profiles are `changed`:
    (the answer to fly when the prediction under it confirms it, else None; the second answer).
    "clear" flies `first`, "ok" the second answer completed by `first`'s new profiles."""
    second = plan_on_own_prediction({**current, **changed})
    if second.status == "clear":
        return first, second
    if second.status == "ok":
        return replace(second, profiles={**changed, **second.profiles}), second
    return None, second
