"""What the planner is told a UAV can do: its acceleration limit comes from the airframe."""

from __future__ import annotations

import math

from testbed.predict.model import ModelParams, load_params
from testbed.resources import aircraft_dir
from testbed.run.vehicle_states import planning_accel_mps2


def test_the_plan_never_brakes_harder_than_the_airframe_can():
    aerosonde = load_params(aircraft_dir() / "aerosonde")
    assert aerosonde.decel_max < 2.0  # its drag at idle: the case this rule is for
    assert planning_accel_mps2(2.0, aerosonde) == aerosonde.decel_max


def test_the_scenario_limit_holds_when_the_airframe_can_do_more():
    rascal = load_params(aircraft_dir() / "rascal110")
    assert min(rascal.accel_max, rascal.decel_max) > 2.0
    assert planning_accel_mps2(2.0, rascal) == 2.0
    assert planning_accel_mps2(1.0, ModelParams()) == 1.0  # the draft's model: no limits
    assert planning_accel_mps2(2.0, ModelParams(accel_max=0.5, decel_max=math.inf)) == 0.5
