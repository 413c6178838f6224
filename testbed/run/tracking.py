"""The estimation side of a run: GPS fixes of the truth feeding one particle filter per UAV.

Shared by the closed loop (`testbed.run.loop`) and the predictor's calibration
(`benchmarks/calibration.py`), so that what is calibrated is what the loop flies.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from testbed.predict.filter import ParticleFilter, SensorModel
from testbed.predict.model import GustCalibration, ProcessNoise, fitted_gust, load_params
from testbed.predict.propagate import PropagatorCache
from testbed.resources import aircraft_dir
from testbed.scenario import Scenario
from testbed.schedule_tracking import TrackingGains
from testbed.seeding import seed_streams
from testbed.sim.fleet import Fleet
from testbed.sim.sensors import Gps

SENSOR_SIGMA_FLOOR = 1e-3
"""Floor on the GPS sigmas (m, m/s) the filters weight with: a scenario may declare a noiseless
GPS (sigma 0), and the likelihood needs sigmas > 0."""
CATCH_UP_TOL_S = 1e-9
"""A filter less than this behind the fleet's time (s) is not propagated."""


def make_filter(scenario: Scenario, fleet: Fleet, uid: str, rng: np.random.Generator,
                particles: int, gust: GustCalibration | None = None) -> ParticleFilter:
    """The particle filter of UAV `uid`: its airframe's identified model (aircraft/<name>/model.toml,
    else the draft's values), process noise for the scenario's turbulence (its gust scaled by
    `gust`, by default the fitted factors; across the path the airframe's measured cross-track
    hold instead of the gust when `scenario.predictor.cross_track` is "hold"), the scenario's
    GPS, and the truth's speed law
    (`scenario.planner.tracking`): under "schedule" its particles run the schedule-tracking law
    with the planner's gains and the UAV's max_accel_mps2 against the schedule the UAV flies
    (`fleet.schedules[uid]`; after each `Fleet.set_profile` hand the filter the new one with
    `ParticleFilter.set_profile(profile, fleet.schedules[uid])`)."""
    u = scenario.uav(uid)
    folder = aircraft_dir() / u.aircraft
    params = load_params(folder)  # the draft's values without a model.toml
    hold = scenario.predictor.cross_track == "hold"
    gust = fitted_gust(scenario.planner.tracking) if gust is None else gust
    noise = ProcessNoise.for_turbulence(scenario.environment.turbulence, altitude_m=u.altitude_m,
                                        airspeed_mps=u.nominal_speed_mps,
                                        gust=dataclasses.replace(gust, cross_factor=0.0) if hold else gust,
                                        alt_hold_s=params.alt_hold_s,
                                        cross_hold_m=params.cross_hold_m if hold else 0.0)
    sensor = SensorModel(max(scenario.sensors.gps_position_sigma_m, SENSOR_SIGMA_FLOOR),
                         max(scenario.sensors.gps_velocity_sigma_mps, SENSOR_SIGMA_FLOOR))
    pl = scenario.planner
    gains = (TrackingGains(pl.tracking_gain_per_s, pl.tracking_max_correction_mps)
             if pl.tracking == "schedule" else None)
    return ParticleFilter(fleet.geoms[uid], rng, n_particles=particles, params=params, noise=noise,
                          sensor=sensor, v_min=u.min_speed_mps, v_max=u.max_speed_mps,
                          wind_mean=scenario.environment.wind_mps[:2], profile=fleet.profiles[uid],
                          vehicle=uid, tracking=gains, max_accel_mps2=u.max_accel_mps2,
                          schedule=fleet.schedules.get(uid))


class GpsNavigation:
    """The scenario's GPS at its rate, each fix fed to the UAV's own navigation
    (`Fleet.navigation_fix`), which the truth's schedule-tracking law runs on. The GPS draws from
    the seed's "sensors" stream, so `testbed fly` (the truth alone) and the closed loop with the
    planner off fly the same truth."""

    def __init__(self, scenario: Scenario, fleet: Fleet, seed: int):
        self.fleet = fleet
        self.gps = Gps(scenario.sensors.gps_position_sigma_m, scenario.sensors.gps_velocity_sigma_mps,
                       scenario.sensors.rate_hz, np.random.default_rng(seed_streams(seed)["sensors"]))

    def measure(self):
        """At the fleet's current time: a GPS fix of every active UAV if one is due, fed to its
        navigation. Returns (active ids, the fix) or None when no fix was due."""
        fleet, t = self.fleet, self.fleet.t_s
        active = fleet.active
        if not active or not self.gps.due(t):
            return None
        fix = self.gps.measure(t, np.array([fleet.state[i].pos_enu_m for i in active]),
                               np.array([fleet.state[i].vel_enu_mps for i in active]))
        for k, uid in enumerate(active):
            fleet.navigation_fix(uid, t, fix.pos_m[k], fix.vel_mps[k])  # the UAV's own navigation
        return active, fix


class FleetTracker:
    """GPS at the scenario's rate and one particle filter per UAV, created at its first fix.

    Args:
        scenario: the scenario (sensors, turbulence, airframes).
        fleet: the truth being measured.
        seed: the run's seed; the GPS and the filters draw from its "sensors" and "predictor"
            streams (`testbed.seeding.seed_streams`), one Generator per UAV for the filters.
        particles: particles per UAV.
        gust: the gust factors of the filters' process noise (None: those fitted for the
            scenario's speed law, `fitted_gust`).

    Attributes:
        filters: the filter of each UAV that has had its first fix.
        first_fix_s: the time of each UAV's first fix (s).
        propagators: the run's propagator cache, for `predict_horizon_batch(..., cache=)`.
        what_if_rngs: one Generator per UAV for predictions under profiles it does not fly yet
            (run/confirm.py), from the seed's "confirm" stream.
    """

    def __init__(self, scenario: Scenario, fleet: Fleet, seed: int, particles: int,
                 gust: GustCalibration | None = None):
        streams = seed_streams(seed)
        self.scenario = scenario
        self.fleet = fleet
        self.particles = int(particles)
        self.gust = gust
        self.navigation = GpsNavigation(scenario, fleet, seed)
        self._rngs = {uid: np.random.default_rng(ss)
                      for uid, ss in zip(fleet.ids, streams["predictor"].spawn(len(fleet.ids)))}
        self.what_if_rngs = {uid: np.random.default_rng(ss)
                             for uid, ss in zip(fleet.ids, streams["confirm"].spawn(len(fleet.ids)))}
        self.filters: dict[str, ParticleFilter] = {}
        self.first_fix_s: dict[str, float] = {}
        self.propagators = PropagatorCache()

    def measure(self) -> bool:
        """At the fleet's current time: take a GPS fix if one is due and feed it to the filters
        (propagated to now first; a UAV's first fix initialises its filter). True if a fix was taken."""
        fleet, t = self.fleet, self.fleet.t_s
        measured = self.navigation.measure()
        if measured is None:
            return False
        active, fix = measured
        for k, uid in enumerate(active):
            f = self.filters.get(uid)
            if f is None:
                f = self.filters[uid] = make_filter(self.scenario, fleet, uid, self._rngs[uid],
                                                    self.particles, self.gust)
                f.initialize(fix.pos_m[k], fix.vel_mps[k], t=t, leg=fleet.leg_of(uid))
                self.first_fix_s[uid] = t
            else:
                if t > f.t + CATCH_UP_TOL_S:
                    f.predict(t - f.t)
                f.update(fix.pos_m[k], fix.vel_mps[k])
        return True

    def tracked(self) -> list[str]:
        """Ids of the flying UAVs that have a filter, in scenario order."""
        return [i for i in self.fleet.active if i in self.filters]

    def catch_up(self, uids: list[str]) -> None:
        """Propagate the filters of `uids` to the fleet's current time (no measurement)."""
        t = self.fleet.t_s
        for uid in uids:
            f = self.filters[uid]
            if t > f.t + CATCH_UP_TOL_S:
                f.predict(t - f.t)
