"""The particle filter of method.md section 2 and the prediction to the horizon.

One `ParticleFilter` per vehicle: initialise from a GPS measurement, `predict(dt)` with the
simplified model, `update(z_pos, z_vel)` with the GPS likelihood, resampling when
N_eff = 1 / sum(w^2) drops below `resample_threshold * M`. `predict_horizon` (or
`predict_horizon_batch` for all vehicles in one array, which is what makes it fast) propagates a
copy of the particles without measurements and summarises it as a `Prediction`
(testbed/predict/prediction.py).

Speed law: a filter built without tracking gains flies its profile's speed (the draft's speed
hold); with `tracking` gains every particle runs the truth's schedule-tracking law
(testbed/schedule_tracking.py) against the schedule given with the profile (`set_profile`), on
its own state, at the filter's absolute time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from testbed.guidance import PathGeometry
from testbed.predict.model import (
    F32,
    ModelParams,
    ParticleState,
    ParticleVehicle,
    ProcessNoise,
    draw_wind,
)
from testbed.predict.prediction import Prediction, SetStatistics, set_statistics
from testbed.predict.propagate import FleetPropagator, PropagatorCache
from testbed.predict.resample import RESAMPLERS, effective_size, systematic_resample
from testbed.predict.wind import heading_to_enu
from testbed.profile import SpeedProfile
from testbed.schedule_tracking import PlannedSchedule, TrackingGains

__all__ = ["ParticleFilter", "Prediction", "SensorModel", "predict_horizon_batch"]

STEP_COUNT_TOL = 1e-9
"""Slack on an interval over the model step before rounding up to a step count, so that a ratio
a rounding error above an integer (1.0000000001) does not add a step."""
HORIZON_MULTIPLE_RTOL = 1e-6
"""Relative tolerance on the horizon being a whole number of sample intervals."""
UNIFORM_LOG_WEIGHT_TOL = 1e-9
"""Log-weights spanning less than this are uniform: the prediction copies the set unresampled."""
FILTER_PROPAGATORS = 4
"""Propagators a filter keeps for reuse (its model steps and profiles, its own predictions)."""


@dataclass(frozen=True)
class SensorModel:
    """GPS noise: isotropic Gaussian on position and on ground velocity.

    Attributes:
        pos_sigma_m: std of each position axis (m).
        vel_sigma_mps: std of each ground-velocity axis (m/s).
    """

    pos_sigma_m: float = 2.0
    vel_sigma_mps: float = 0.3

    def __post_init__(self) -> None:
        if not (self.pos_sigma_m > 0 and self.vel_sigma_mps > 0):
            raise ValueError("sensor sigmas must be > 0")


def along_cross_to_enu(gust: np.ndarray, cross_factor: float, track: np.ndarray) -> np.ndarray:
    """(2, M) east and north gust (m/s) from (2, M) draws along and across a track direction.

    gust[0] is the component along `track` ((2,) east, north; any length), gust[1] across it,
    to the right, scaled by cross_factor. A track shorter than 1e-6 m/s has no direction: the
    draws are then taken as east (along) and north (across).
    """
    norm = float(np.hypot(track[0], track[1]))
    if norm < 1e-6:
        return np.stack([gust[0], cross_factor * gust[1]])
    return np.stack(heading_to_enu(gust[0], cross_factor * gust[1], track[0] / norm, track[1] / norm))


class ParticleFilter:
    """Sequential Monte-Carlo filter of one vehicle.

    Args:
        geom: the vehicle's (single) path.
        rng: the vehicle's Generator; every random draw of this filter comes from it.
        n_particles: M.
        params: model parameters (default: the draft's).
        noise: wind and gust noise (default `ProcessNoise()`).
        sensor: GPS noise, used to initialise and to weight.
        v_min, v_max: airspeed limits (m/s).
        wind_mean: (2,) scenario mean wind (east, north) (m/s), the centre of the wind draws.
        wind_estimate: (2,) the wind the autopilot corrects for; default wind_mean.
        profile: commanded speed profile (default: constant v_max); change it with `set_profile`.
        dt_model: largest model step (s).
        resample_threshold: resample when N_eff < threshold * M.
        resampler: "systematic", "stratified" or "residual".
        vehicle: id, copied into predictions.
        tracking: None: the particles hold the profile's speed (speed hold); gains: they run the
            schedule-tracking law with them (then `schedule` is required).
        max_accel_mps2: the law's acceleration limit (m/s^2), the UAV's max_accel_mps2.
        schedule: the PlannedSchedule of `profile` (the truth's `Fleet.schedules[uid]`).
    """

    def __init__(self, geom: PathGeometry, rng: np.random.Generator, *, n_particles: int = 1000,
                 params: ModelParams | None = None, noise: ProcessNoise | None = None,
                 sensor: SensorModel | None = None, v_min: float = 15.0, v_max: float = 40.0,
                 wind_mean=(0.0, 0.0), wind_estimate=None, profile: SpeedProfile | None = None,
                 dt_model: float = 0.5, resample_threshold: float = 0.5,
                 resampler: str = "systematic", vehicle: str = "",
                 tracking: TrackingGains | None = None, max_accel_mps2: float = math.inf,
                 schedule: PlannedSchedule | None = None):
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator")
        if n_particles < 1:
            raise ValueError("n_particles must be >= 1")
        if not (0 < v_min <= v_max):
            raise ValueError(f"need 0 < v_min <= v_max, got {v_min}, {v_max}")
        if not (0.0 <= resample_threshold <= 1.0):
            raise ValueError("resample_threshold must lie in [0, 1]")
        if resampler not in RESAMPLERS:
            raise ValueError(f"resampler must be one of {sorted(RESAMPLERS)}")
        if not dt_model > 0:
            raise ValueError("dt_model must be > 0")
        if not max_accel_mps2 > 0:
            raise ValueError(f"max_accel_mps2 must be > 0, got {max_accel_mps2!r}")
        self.geom = geom
        self.rng = rng
        self.m = int(n_particles)
        self.params = params or ModelParams()
        self.noise = noise or ProcessNoise()
        self.sensor = sensor or SensorModel()
        self.v_min, self.v_max = float(v_min), float(v_max)
        self.wind_mean = np.asarray(wind_mean, dtype=float).reshape(2)
        we = self.wind_mean if wind_estimate is None else np.asarray(wind_estimate, float)
        self.particle_vehicle = ParticleVehicle(geom, self.params, self.noise, self.v_min,
                                                self.v_max, (float(we[0]), float(we[1])))
        self.tracking = tracking
        self.max_accel_mps2 = float(max_accel_mps2)
        self.set_profile(profile or SpeedProfile.constant(self.v_max), schedule)
        self.dt_model = float(dt_model)
        self.resample_threshold = float(resample_threshold)
        self.resampler = RESAMPLERS[resampler]
        self.vehicle = vehicle
        self.state: ParticleState | None = None
        self.log_w = np.full(self.m, -math.log(self.m))
        self.t = 0.0
        self.n_resamples = 0
        self._propagators = PropagatorCache(FILTER_PROPAGATORS)

    # -- filter steps ------------------------------------------------------------------------

    def set_profile(self, profile: SpeedProfile, schedule: PlannedSchedule | None = None) -> None:
        """The commanded speed profile the vehicle flies from now on, and under schedule
        tracking its schedule (required then: the truth's `Fleet.schedules[uid]` after its
        `Fleet.set_profile`; ignored under speed hold)."""
        if self.tracking is not None and schedule is None:
            raise ValueError("a schedule-tracking filter needs the profile's PlannedSchedule")
        self.profile = profile
        self.schedule = schedule if self.tracking is not None else None

    def initialize(self, z_pos, z_vel, t: float = 0.0, leg: int = 0) -> None:
        """Draw the particles around a GPS measurement.

        Args:
            z_pos: (3,) measured ENU position (m).
            z_vel: (3,) measured ENU ground velocity (m/s).
            t: time of the measurement (s).
            leg: the vehicle's active leg (0 at the start of its path).
        """
        z_pos = np.asarray(z_pos, dtype=float).reshape(3)
        z_vel = np.asarray(z_vel, dtype=float).reshape(3)
        m, rng, sp, sv = self.m, self.rng, self.sensor.pos_sigma_m, self.sensor.vel_sigma_mps
        pos = z_pos + sp * rng.standard_normal((m, 3))
        vel = z_vel + sv * rng.standard_normal((m, 3))
        wind_e, wind_n = draw_wind(self.wind_mean, self.noise, m, rng)
        if self.noise.gust_on:
            gust = self.noise.gust_sigma * rng.standard_normal((2, m))
            if self.noise.gust_cross_factor != 1.0:
                gust = along_cross_to_enu(gust, self.noise.gust_cross_factor, z_vel[:2])
        else:
            gust = np.zeros((2, m))
        air_e = vel[:, 0] - wind_e - gust[0]
        air_n = vel[:, 1] - wind_n - gust[1]
        v = np.clip(np.hypot(air_e, air_n), self.v_min, self.v_max)
        psi = np.arctan2(air_e, air_n)
        legs = np.full(m, int(leg), dtype=np.int64)
        v_cmd = np.clip(self.profile.speed_at(self._along_path(pos, legs)), self.v_min, self.v_max)
        self.state = ParticleState(
            pos[:, 0].astype(F32), pos[:, 1].astype(F32), pos[:, 2].astype(F32),
            vel[:, 2].astype(F32), psi.astype(F32), v.astype(F32), wind_e, wind_n,
            gust[0].astype(F32), gust[1].astype(F32), legs, v_cmd.astype(F32))
        self.log_w = np.full(m, -math.log(m))
        self.t = float(t)

    def _along_path(self, pos: np.ndarray, leg: np.ndarray) -> np.ndarray:
        """(M,) along-path distance (m) of positions pos (M, 3) on their legs leg (M,)."""
        g = self.geom
        along = np.einsum("ij,ij->i", pos[:, :2] - g.start[leg, :2], g.unit_h[leg])
        return g.s0[leg] + np.clip(along, 0.0, g.length_h[leg])

    def set_particles(self, state: ParticleState, t: float) -> None:
        """Replace the particle set (M particles, uniform weights) at time t (s)."""
        if len(state) != self.m:
            raise ValueError(f"expected {self.m} particles, got {len(state)}")
        self.state = state.copy()
        self.log_w = np.full(self.m, -math.log(self.m))
        self.t = float(t)

    def _require(self) -> ParticleState:
        if self.state is None:
            raise RuntimeError("the filter has not been initialised (call initialize first)")
        return self.state

    def predict(self, dt: float) -> None:
        """Propagate the particles by dt (s) with the model, in steps of at most dt_model."""
        st = self._require()
        if dt <= 0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        n = max(1, math.ceil(dt / self.dt_model - STEP_COUNT_TOL))
        prop = self._propagators.get([self.particle_vehicle], [self.m], dt / n, [self.profile],
                                     self.tracking, [self.max_accel_mps2])
        prop.run(st, n, [self.rng], schedules=[self.schedule], t0_s=[self.t])
        self.t += dt

    @property
    def weights(self) -> np.ndarray:
        """(M,) normalised weights."""
        return np.exp(self.log_w)

    @property
    def n_eff(self) -> float:
        """Effective number of particles 1 / sum(w^2), in [1, M]."""
        return effective_size(self.weights)

    def update(self, z_pos, z_vel=None) -> bool:
        """Weight the particles by the GPS likelihood; resample when N_eff < threshold * M.

        Args:
            z_pos: (3,) measured ENU position (m).
            z_vel: (3,) measured ENU ground velocity (m/s), or None to use the position only.

        Returns:
            True when the particles were resampled.
        """
        st = self._require()
        z_pos = np.asarray(z_pos, dtype=float).reshape(3)
        d2 = ((st.east - z_pos[0]).astype(float) ** 2 + (st.north - z_pos[1]).astype(float) ** 2
              + (st.up - z_pos[2]).astype(float) ** 2)
        log_l = -0.5 * d2 / self.sensor.pos_sigma_m ** 2
        if z_vel is not None:
            z_vel = np.asarray(z_vel, dtype=float).reshape(3)
            gv = st.ground_velocity()
            log_l = log_l - 0.5 * np.sum((gv - z_vel) ** 2, axis=1) / self.sensor.vel_sigma_mps ** 2
        lw = self.log_w + log_l
        lw -= lw.max()
        lw -= math.log(np.exp(lw).sum())
        self.log_w = lw
        if self.n_eff < self.resample_threshold * self.m:
            self.resample()
            return True
        return False

    def resample(self) -> None:
        """Resample with the configured scheme, reset the weights, roughen the winds."""
        st = self._require()
        idx = self.resampler(self.weights, self.rng)
        new = st.take(idx)
        r = self.noise.roughen_wind_sigma
        if r > 0:
            new.wind_e = (new.wind_e + r * self.rng.standard_normal(self.m)).astype(F32)
            new.wind_n = (new.wind_n + r * self.rng.standard_normal(self.m)).astype(F32)
        self.state = new
        self.log_w = np.full(self.m, -math.log(self.m))
        self.n_resamples += 1

    def mean(self) -> np.ndarray:
        """(3,) weighted mean position (m)."""
        st = self._require()
        return self.weights @ st.pos

    def predict_horizon(self, horizon_s: float = 30.0, sample_s: float = 1.0,
                        profile: SpeedProfile | None = None, n_keep: int = 100,
                        quantile: float = 0.95, schedule: PlannedSchedule | None = None) -> Prediction:
        """Propagate a copy of the particles to the horizon; see `predict_horizon_batch` (the
        filter's own propagator cache serves)."""
        return predict_horizon_batch([self], horizon_s, sample_s,
                                     None if profile is None else [profile], n_keep, quantile,
                                     cache=self._propagators,
                                     schedules=None if schedule is None else [schedule])[0]


def _horizon_steps(horizon_s: float, sample_s: float, dt_model: float) -> tuple[int, int, float]:
    if not (horizon_s > 0 and sample_s > 0):
        raise ValueError("horizon_s and sample_s must be > 0")
    n_samples = int(round(horizon_s / sample_s))
    if n_samples < 1 or abs(n_samples * sample_s - horizon_s) > HORIZON_MULTIPLE_RTOL * horizon_s:
        raise ValueError(f"horizon_s ({horizon_s}) must be a multiple of sample_s ({sample_s})")
    per = max(1, math.ceil(sample_s / dt_model - STEP_COUNT_TOL))
    return n_samples, per, sample_s / per


def predict_horizon_batch(filters: list[ParticleFilter], horizon_s: float = 30.0,
                          sample_s: float = 1.0, profiles: list[SpeedProfile] | None = None,
                          n_keep: int = 100, quantile: float = 0.95,
                          cache: PropagatorCache | None = None,
                          schedules: list[PlannedSchedule] | None = None,
                          rngs: list[np.random.Generator] | None = None) -> list[Prediction]:
    """Predict several vehicles at once (one stacked array), without measurements.

    The filters' own particles are not changed: a copy is propagated (resampled first with the
    filter's generator if the weights are not uniform, so every statistic is unweighted). Each
    vehicle's prediction starts at its filter's time `t`; under schedule tracking its particles
    track its schedule at their absolute time.

    Args:
        filters: initialised filters, all under speed hold or all under schedule tracking with
            the same gains; the model step is the smallest of their dt_model.
        horizon_s: prediction horizon (s), a multiple of sample_s.
        sample_s: sampling period of the prediction (s).
        profiles: one speed profile per filter to predict with (default: each filter's own).
        n_keep: about how many particles to keep in Prediction.particles.
        quantile: order of the spread_q quantile and of the directional spreads.
        cache: propagators to reuse (the caller's, e.g. the run's `FleetTracker.propagators`:
            repeated predictions of the same vehicles and profiles then skip building the
            propagator and its buffers); None builds a new one. The result is the same. The
            cache's engine is the prediction's: "numpy" (`PropagatorCache(engine="numpy")`)
            runs the readable reference of the propagation and of the order statistics.
        schedules: under schedule tracking, one schedule per filter to track (default: each
            filter's own, the schedule of its own profile).
        rngs: one Generator per filter for the resampling and the gust noise (default: each
            filter's own; a prediction of what-ifs passes its own so the filters' streams, and
            so the run's other predictions, stay as they are).

    Horizon and sample interval are plain numbers rather than a `PredictorConfig`: the function
    needs only these two of its fields, and callers predict other horizons than the scenario's
    (the calibration scores 30 s on scenarios planned over 60 s).

    Returns:
        One Prediction per filter, in order; T = horizon_s / sample_s + 1 samples.
    """
    if not filters:
        return []
    if not 0 < quantile <= 1:
        raise ValueError("quantile must lie in (0, 1]")
    tracking = filters[0].tracking
    if any(f.tracking != tracking for f in filters):
        raise ValueError("the filters of one batch must share their speed law (tracking gains)")
    profiles = [f.profile for f in filters] if profiles is None else list(profiles)
    schedules = [f.schedule for f in filters] if schedules is None else list(schedules)
    rngs = [f.rng for f in filters] if rngs is None else list(rngs)
    n_samples, per, h = _horizon_steps(horizon_s, sample_s, min(f.dt_model for f in filters))
    copies = []
    for f, rng in zip(filters, rngs):
        st = f._require()
        if np.ptp(f.log_w) > UNIFORM_LOG_WEIGHT_TOL:
            copies.append(st.take(systematic_resample(f.weights, rng)))
        else:
            copies.append(st.copy())
    counts = [f.m for f in filters]
    args = ([f.particle_vehicle for f in filters], counts, h, profiles, tracking,
            [f.max_accel_mps2 for f in filters])
    prop = FleetPropagator(*args) if cache is None else cache.get(*args)
    # the position records are reused by the propagator's next run: everything kept from them
    # below is a copy (means, spreads, the particle subsample); s_particles views the fresh s record
    recs = prop.run(ParticleState.concat(copies), n_samples * per, rngs,
                    sample_every=per, reuse_positions=True, schedules=schedules,
                    t0_s=[f.t for f in filters])
    t_rel = sample_s * np.arange(n_samples + 1)
    z = _two_sided_z(quantile)
    return [Prediction(vehicle=f.vehicle, t=f.t + t_rel, mean=st.mean, particles=st.particles,
                       stride=st.stride, spread_max=st.spread_max, spread_q=st.spread_q,
                       along_q_m=st.along_q, cross_q_m=_with_cross_hold(st, f, profile, z),
                       vert_q_m=np.hypot(st.vert_q, z * f.noise.alt_sigma_m),
                       quantile=float(quantile), s_mean=st.s_mean, s_particles=st.s,
                       path_m=f.geom.length_m, along_pair_m=st.along_pair)
            for f, st, profile in zip(filters, _statistics(filters, recs, quantile, n_keep,
                                                           prop.engine == "compiled"), profiles)]


def _with_cross_hold(st: SetStatistics, f: ParticleFilter, profile: SpeedProfile, z: float) -> np.ndarray:
    """The cross-track quantile (T,) m: the particles' with the truth's stationary cross-track
    error added as an independent Gaussian of std cross_sigma_m2ps / V, V the profile's speed
    (m/s) at the predicted mean's along-path distance, within the UAV's limits."""
    if f.noise.cross_sigma_m2ps == 0.0:
        return st.cross_q
    v = np.clip(profile.speed_at(st.s_mean), f.v_min, f.v_max)
    return np.hypot(st.cross_q, z * f.noise.cross_sigma_m2ps / v).astype(st.cross_q.dtype)


def _two_sided_z(quantile: float) -> float:
    """z with P(|Z| <= z) = quantile for a standard normal Z (1.96 for 0.95)."""
    return NormalDist().inv_cdf(0.5 + 0.5 * min(quantile, 1.0 - 1e-12))


def _statistics(filters: list[ParticleFilter], recs: tuple[np.ndarray, ...], quantile: float,
                n_keep: int, compiled: bool) -> list[SetStatistics]:
    """Each filter's `SetStatistics` from the (T, N) east, north, up and s records of the
    stacked propagation: in one call over (T, V, M) when the sets are equally large. compiled:
    the order statistics compiled (the propagator's engine is; else numpy's, the same values)."""
    counts = [f.m for f in filters]
    geoms = [f.geom for f in filters]
    if len(set(counts)) == 1:
        shape = (recs[0].shape[0], len(filters), counts[0])
        stats = set_statistics(*(r.reshape(shape) for r in recs), geoms, quantile, n_keep, compiled)
        return [stats.vehicle(i) for i in range(len(filters))]
    out, k0 = [], 0
    for m, g in zip(counts, geoms):
        sl = slice(k0, k0 + m)
        k0 += m
        out.append(set_statistics(*(r[:, None, sl] for r in recs), [g], quantile, n_keep, compiled).vehicle(0))
    return out
