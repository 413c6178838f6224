"""Scenarios: the schema (frozen dataclasses, the one source of defaults), the TOML loader and the
airframe catalogue it checks against (without importing JSBSim)."""

from testbed.scenario.loader import load_scenario, parse_scenario
from testbed.scenario.schema import (SPREAD_MODES, Environment, Origin, Planner, Predictor, Scenario, Sensors,
                                     Separation, Uav)

__all__ = ["load_scenario", "parse_scenario", "Scenario", "Uav", "Origin", "Environment", "Sensors",
           "Predictor", "Separation", "Planner", "SPREAD_MODES"]
