"""The "draft" resolver's run: the method as the paper's draft writes it, for the reproduction.

The planner's part of the draft is the paper resolver with the draft's choices (resolvers.py:
whole zone ranges, `PlannerConfig.pieces = False`, and the chord/tangent stay model of its QP);
the rest of it is how the loop flies and detects, so it is set here on the scenario flown:
- speed hold: every UAV holds its profile's speed (`[planner] tracking = "speed"`), nothing pulls
  it back to its schedule, and the planner uses the whole speed range (no reserve);
- the draft's spread: one 3-D spread per vehicle and iteration, the largest over the horizon
  (`[separation] spread = "paper"`), so sigma_req = sigma_i + sigma_j + sigma_safe as eq. 9;
- its 30 s horizon taken literally: no prediction carried past it (`carry_s = 0`);
- its cells measured as whole cubes (`[separation] boxes = "cells"`, the box-to-box gap of
  Fig. 4), not by the predicted path inside them;
- an "infeasible" period flies the fallback, with no best-effort plan on narrower spreads
  (`PlannerConfig.best_effort = False`, run/best_effort.py), and a plan is flown as found, not
  planned again on its own prediction (`PlannerConfig.confirm = False`, run/confirm.py).
The run's recorded settings keep the scenario as given (a batch resumes on them), with resolver
"draft".
"""

from __future__ import annotations

from dataclasses import replace

from testbed.scenario import Scenario


def as_draft(scenario: Scenario) -> Scenario:
    """The scenario flown by the "draft" resolver (module docstring)."""
    return replace(scenario,
                   planner=replace(scenario.planner, resolver="draft", tracking="speed", stay_model="chord_tangent",
                                   pieces=False, commit=False, best_effort=False, confirm=False,
                                   whole_range=False, improve=False),
                   separation=replace(scenario.separation, spread="paper", carry_s=0.0, boxes="cells"))
