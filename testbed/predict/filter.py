"""The particle filter of method.md section 2 and the prediction to the horizon.

One `ParticleFilter` per vehicle: initialise from a GPS measurement, `predict(dt)` with the
simplified model, `update(z_pos, z_vel)` with the GPS likelihood, resampling when
N_eff = 1 / sum(w^2) drops below `resample_threshold * M`. `predict_horizon` (or
`predict_horizon_batch` for all vehicles in one array, which is what makes it fast) propagates a
copy of the particles without measurements and summarises it as a `Prediction`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from testbed.guidance import PathGeometry
from testbed.contracts import Trajectory
from testbed.predict.model import (
    F32,
    ModelParams,
    ParticleState,
    ParticleVehicle,
    ProcessNoise,
    draw_wind,
)
from testbed.predict.propagate import FleetPropagator, PropagatorCache
from testbed.predict.resample import RESAMPLERS, effective_size, systematic_resample
from testbed.profile import SpeedProfile

STEP_COUNT_TOL = 1e-9
"""Slack on an interval over the model step before rounding up to a step count, so that a ratio
a rounding error above an integer (1.0000000001) does not add a step."""
HORIZON_MULTIPLE_RTOL = 1e-6
"""Relative tolerance on the horizon being a whole number of sample intervals."""
UNIFORM_LOG_WEIGHT_TOL = 1e-9
"""Log-weights spanning less than this are uniform: the prediction copies the set unresampled."""
PATH_END_TOL_M = 1e-6
"""An along-path query further than this beyond the path's end has no arrival time (m)."""
ARRIVED_TOL_M = 0.01
"""A particle within this of its path's end (m) has arrived."""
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


@dataclass(frozen=True)
class Prediction:
    """One vehicle's particle set propagated to the horizon without measurements.

    Attributes:
        vehicle: the UAV id.
        t: (T,) absolute sample times (s), t[0] = the time of the prediction.
        mean: (T, 3) mean ENU position (m).
        particles: (T, m, 3) float32 subsample of the particles (every `stride`-th one).
        stride: the subsampling stride.
        spread_max: (T,) greatest distance of a particle from the mean (m).
        spread_q: (T,) the `quantile` order statistic of that distance (m).
        quantile: the quantile used for spread_q (e.g. 0.95).
        s_mean: (T,) mean along-path distance (m).
        s_particles: (T, M) float32 along-path distance of every particle (m), non-decreasing.
        path_m: total length of the vehicle's path (m).
    """

    vehicle: str
    t: np.ndarray
    mean: np.ndarray
    particles: np.ndarray
    stride: int
    spread_max: np.ndarray
    spread_q: np.ndarray
    quantile: float
    s_mean: np.ndarray
    s_particles: np.ndarray
    path_m: float

    @property
    def sigma_max(self) -> float:
        """The draft's sigma_max,i: greatest particle distance from the mean over the horizon (m)."""
        return float(self.spread_max.max())

    @property
    def arrived_fraction(self) -> np.ndarray:
        """(T,) fraction of the particles that have reached the path's end (within ARRIVED_TOL_M)."""
        return np.mean(self.s_particles >= self.path_m - ARRIVED_TOL_M, axis=1)

    def arrival_times(self, s_query: float) -> np.ndarray:
        """(M,) each particle's time of reaching along-path distance s_query (s).

        Linear between samples; t[0] for a particle already past s_query; beyond the horizon
        extrapolated with the particle's last along-path speed (inf if it has stopped); NaN for
        every particle when s_query lies beyond the path's end.
        """
        s = self.s_particles
        m = s.shape[1]
        if s_query > self.path_m + PATH_END_TOL_M:
            return np.full(m, np.nan)
        k = np.sum(s < s_query, axis=0)
        out = np.empty(m)
        t = self.t
        out[k == 0] = t[0]
        inside = (k > 0) & (k < s.shape[0])
        if inside.any():
            cols = np.nonzero(inside)[0]
            kk = k[cols]
            s0 = s[kk - 1, cols].astype(float)
            s1 = s[kk, cols].astype(float)
            out[cols] = t[kk - 1] + (s_query - s0) / (s1 - s0) * (t[kk] - t[kk - 1])
        late = k == s.shape[0]
        if late.any():
            if s.shape[0] < 2:
                out[late] = np.inf
            else:
                rate = (s[-1, late].astype(float) - s[-2, late]) / (t[-1] - t[-2])
                with np.errstate(divide="ignore"):
                    out[late] = np.where(rate > 0, t[-1] + (s_query - s[-1, late]) / rate, np.inf)
        return out

    def arrival_stats(self, s_query) -> tuple[np.ndarray, np.ndarray]:
        """Mean and std (s) of the particles' arrival times at along-path positions s_query.

        These are mu and sigma of the planner's eq. 10. s_query: scalar or (Q,); returns two
        arrays of its shape. Particles that never arrive (stopped) are left out; NaN when none
        arrives.
        """
        q = np.atleast_1d(np.asarray(s_query, dtype=float))
        mu = np.full(q.shape, np.nan)
        sd = np.full(q.shape, np.nan)
        for i, sq in enumerate(q):
            at = self.arrival_times(float(sq))
            at = at[np.isfinite(at)]
            if at.size:
                mu[i] = at.mean()
                sd[i] = at.std()
        if np.ndim(s_query) == 0:
            return mu[0], sd[0]
        return mu, sd

    def to_trajectory(self, vehicle: str | None = None, v_min: float = 15.0,
                      v_max: float = 40.0, cooperative: bool = True,
                      mode: str = "encounter") -> Trajectory:
        """The detector's input.

        mode "encounter": spread_m is the per-time quantile spread; "paper": the draft's single
        value per iteration, sigma_max over the horizon, repeated.
        """
        if mode == "encounter":
            spread = self.spread_q.astype(float)
        elif mode == "paper":
            spread = np.full(self.t.shape, self.sigma_max)
        else:
            raise ValueError(f"mode must be 'encounter' or 'paper', got {mode!r}")
        return Trajectory(vehicle=vehicle if vehicle is not None else self.vehicle,
                          t=self.t.copy(), pos=self.mean.copy(),
                          s=np.maximum.accumulate(self.s_mean), spread_m=spread,
                          v_min=float(v_min), v_max=float(v_max), cooperative=cooperative)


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
    """

    def __init__(self, geom: PathGeometry, rng: np.random.Generator, *, n_particles: int = 1000,
                 params: ModelParams | None = None, noise: ProcessNoise | None = None,
                 sensor: SensorModel | None = None, v_min: float = 15.0, v_max: float = 40.0,
                 wind_mean=(0.0, 0.0), wind_estimate=None, profile: SpeedProfile | None = None,
                 dt_model: float = 0.5, resample_threshold: float = 0.5,
                 resampler: str = "systematic", vehicle: str = ""):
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
        self.profile = profile or SpeedProfile.constant(self.v_max)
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

    def set_profile(self, profile: SpeedProfile) -> None:
        """The commanded speed profile the vehicle flies from now on."""
        self.profile = profile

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
        else:
            gust = np.zeros((2, m))
        air_e = vel[:, 0] - wind_e - gust[0]
        air_n = vel[:, 1] - wind_n - gust[1]
        v = np.clip(np.hypot(air_e, air_n), self.v_min, self.v_max)
        psi = np.arctan2(air_e, air_n)
        self.state = ParticleState(
            pos[:, 0].astype(F32), pos[:, 1].astype(F32), pos[:, 2].astype(F32),
            vel[:, 2].astype(F32), psi.astype(F32), v.astype(F32), wind_e, wind_n,
            gust[0].astype(F32), gust[1].astype(F32), np.full(m, int(leg), dtype=np.int64))
        self.log_w = np.full(m, -math.log(m))
        self.t = float(t)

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
        prop = self._propagators.get([self.particle_vehicle], [self.m], dt / n, [self.profile])
        prop.run(st, n, [self.rng])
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
                        quantile: float = 0.95) -> Prediction:
        """Propagate a copy of the particles to the horizon; see `predict_horizon_batch` (the
        filter's own propagator cache serves)."""
        return predict_horizon_batch([self], horizon_s, sample_s,
                                     None if profile is None else [profile], n_keep, quantile,
                                     cache=self._propagators)[0]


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
                          cache: PropagatorCache | None = None) -> list[Prediction]:
    """Predict several vehicles at once (one stacked array), without measurements.

    The filters' own particles are not changed: a copy is propagated (resampled first with the
    filter's generator if the weights are not uniform, so every statistic is unweighted).

    Args:
        filters: initialised filters; the model step is the smallest of their dt_model.
        horizon_s: prediction horizon (s), a multiple of sample_s.
        sample_s: sampling period of the prediction (s).
        profiles: one speed profile per filter to predict with (default: each filter's own).
        n_keep: about how many particles to keep in Prediction.particles.
        quantile: order of the spread_q quantile.
        cache: propagators to reuse (the caller's, e.g. the run's `FleetTracker.propagators`:
            repeated predictions of the same vehicles and profiles then skip building the
            propagator and its buffers); None builds a new one. The result is the same.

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
    if profiles is None:
        profiles = [f.profile for f in filters]
    n_samples, per, h = _horizon_steps(horizon_s, sample_s, min(f.dt_model for f in filters))
    copies = []
    for f in filters:
        st = f._require()
        w = f.weights
        if np.ptp(f.log_w) > UNIFORM_LOG_WEIGHT_TOL:
            copies.append(st.take(systematic_resample(w, f.rng)))
        else:
            copies.append(st.copy())
    counts = [f.m for f in filters]
    stacked = ParticleState.concat(copies)
    vehicles = [f.particle_vehicle for f in filters]
    if cache is None:
        prop = FleetPropagator(vehicles, counts, h, list(profiles))
    else:
        prop = cache.get(vehicles, counts, h, list(profiles))
    # the position records are reused by the propagator's next run: everything kept from them
    # below is a copy (means, spreads, the particle subsample); s_particles views the fresh s record
    east, north, up, s = prop.run(stacked, n_samples * per, [f.rng for f in filters],
                                  sample_every=per, reuse_positions=True)
    t_rel = sample_s * np.arange(n_samples + 1)
    if len(set(counts)) == 1:
        # equal set sizes: every statistic in one call over (T, V, M)
        shape = (east.shape[0], len(filters), counts[0])
        stats = _set_statistics(east.reshape(shape), north.reshape(shape), up.reshape(shape),
                                s.reshape(shape), quantile, n_keep)
        per_vehicle = [tuple(x[:, i] for x in stats[:-1]) + (stats[-1],)
                       for i in range(len(filters))]
    else:
        per_vehicle, k0 = [], 0
        for m in counts:
            sl = slice(k0, k0 + m)
            k0 += m
            stats = _set_statistics(east[:, None, sl], north[:, None, sl], up[:, None, sl],
                                    s[:, None, sl], quantile, n_keep)
            per_vehicle.append(tuple(x[:, 0] for x in stats[:-1]) + (stats[-1],))
    out = []
    for f, (mean, spread_max, spread_q, s_mean, parts, s_p, stride) in zip(filters, per_vehicle):
        out.append(Prediction(
            vehicle=f.vehicle, t=f.t + t_rel, mean=mean, particles=parts, stride=stride,
            spread_max=spread_max, spread_q=spread_q, quantile=float(quantile), s_mean=s_mean,
            s_particles=s_p, path_m=f.geom.length_m))
    return out


def _set_statistics(e, n, u, s, quantile: float, n_keep: int):
    """Statistics of particle sets given as (T, V, M) float32 arrays (V sets of M particles).

    Returns mean (T, V, 3), spread_max (T, V), spread_q (T, V), s_mean (T, V),
    particles (T, V, m, 3), s (T, V, M) and the subsampling stride.
    """
    m = e.shape[2]
    mf = np.stack([e.mean(axis=2), n.mean(axis=2), u.mean(axis=2)], axis=2)  # float32, pairwise
    d2 = (e - mf[..., 0:1]) ** 2 + (n - mf[..., 1:2]) ** 2 + (u - mf[..., 2:3]) ** 2
    kq = max(0, math.ceil(quantile * m) - 1)  # smallest distance with >= quantile*M at or below
    spread_q = np.sqrt(np.partition(d2, kq, axis=2)[..., kq].astype(float))
    spread_max = np.sqrt(d2.max(axis=2).astype(float))
    mean = mf.astype(float)
    stride = max(1, m // max(1, n_keep))
    parts = np.stack([e[..., ::stride], n[..., ::stride], u[..., ::stride]], axis=3)
    return mean, spread_max, spread_q, s.mean(axis=2).astype(float), parts, s, stride
