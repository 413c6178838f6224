"""Scenarios: the schema (frozen dataclasses, the one source of defaults), the TOML loader, the
limits and rules it applies (limits.py, checks.py), the estimate of what a run needs (budget.py)
and the airframe catalogue it checks against (without importing JSBSim)."""

from testbed.scenario.budget import RunEstimate, check_budget, estimate_run
from testbed.scenario.loader import load_scenario, parse_scenario
from testbed.scenario.schema import (SPREAD_MODES, Environment, Origin, Planner, Predictor, Scenario, Sensors,
                                     Separation, Uav)

__all__ = ["load_scenario", "parse_scenario", "Scenario", "Uav", "Origin", "Environment", "Sensors",
           "Predictor", "Separation", "Planner", "SPREAD_MODES", "estimate_run", "check_budget", "RunEstimate"]
