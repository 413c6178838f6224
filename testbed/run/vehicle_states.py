"""What the planner knows of each UAV at a planning period (`VehicleState`), and the speed band
it may plan in.

The state comes from the UAV's particle filter (its mean airspeed, clipped to the band) and the
prediction (its along-path distance now); the band is the UAV's speed limits less the schedule
law's reserve (`planning_band`), or the whole limits (run/reserve.py).
"""

from __future__ import annotations

import numpy as np

from testbed.plan.types import VehicleState
from testbed.predict.filter import ParticleFilter
from testbed.predict.model import ModelParams
from testbed.scenario import Scenario
from testbed.sim.fleet import Fleet


def planning_band(scenario: Scenario, uid: str, whole: bool = False) -> tuple[float, float]:
    """The airspeed range (m/s) the planner may use for UAV `uid`: its limits, less the schedule
    law's reserve at each end under schedule tracking (`PlannerConfig.tracking_reserve_mps`, at
    most a quarter of the range), so that a plan leaves the law room to absorb gusts; whole: the
    limits themselves (run/reserve.py)."""
    u, pl = scenario.uav(uid), scenario.planner
    if pl.tracking != "schedule" or whole:
        return u.min_speed_mps, u.max_speed_mps
    r = min(pl.tracking_reserve_mps, 0.25 * (u.max_speed_mps - u.min_speed_mps))
    return u.min_speed_mps + r, u.max_speed_mps - r


def planning_accel_mps2(max_accel_mps2: float, params: ModelParams) -> float:
    """The acceleration limit (m/s^2) the planner may plan a UAV with: the scenario's
    `max_accel_mps2`, no more than the airframe's identified acceleration and deceleration limits
    (`ModelParams.accel_max`, `decel_max`; inf: none). The planner's limit is one number for both
    signs, so the smaller of the three: a plan that brakes harder than the airframe's drag allows
    is flown late, and its follower meets a leader that is behind its schedule (the aerosonde
    decelerates at about 0.8 m/s^2 at idle, against the 2 m/s^2 default)."""
    return float(min(max_accel_mps2, params.accel_max, params.decel_max))


def vehicle_states(scenario: Scenario, fleet: Fleet, filters: dict[str, ParticleFilter],
                   predictions: dict, ids: list[str], whole: bool = False) -> dict[str, VehicleState]:
    """The planner's VehicleState of each UAV in ids: along-path distance from its prediction
    (`predictions[uid].s_mean[0]`, m), airspeed the filter's weighted mean clipped to the band,
    the band (`planning_band`; whole: the limits), the acceleration limit
    (`planning_accel_mps2` of the filter's model), nominal speed clipped to it, and the steady
    wind's component along the UAV's current leg (m/s)."""
    wind = np.asarray(scenario.environment.wind_mps[:2], dtype=float)
    out = {}
    for uid in ids:
        u = scenario.uav(uid)
        lo, hi = planning_band(scenario, uid, whole)
        f = filters[uid]
        w = f.weights
        v_now = float(np.clip(w @ f.state.v.astype(float), lo, hi))
        geom = fleet.geoms[uid]
        leg = min(fleet.leg_of(uid), geom.n_legs - 1)
        along = float(wind @ geom.unit_h[leg])
        a_max = planning_accel_mps2(u.max_accel_mps2, f.params)
        out[uid] = VehicleState(uid, float(predictions[uid].s_mean[0]), v_now, lo, hi, a_max,
                                float(np.clip(u.nominal_speed_mps, lo, hi)), geom.length_m, u.cooperative, along)
    return out
