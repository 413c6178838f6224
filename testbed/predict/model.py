"""The draft's simplified command-tracking model (method.md section 2, eqs. 3-9) and its noise.

Continuous model of one vehicle (ENU metres, heading psi in radians clockwise from north):

    d east/dt  = v sin(psi) + wind_e          d north/dt = v cos(psi) + wind_n
    d2h/dt2    = -a_hdot dh/dt + a_h (h_c - h)
    dpsi/dt    = clip(a_psi wrap(psi_c - psi), -c, c)      (eq. 8: |dpsi/dt| <= c)
    dv/dt      = clip(a_v (v_c - v), -d_max, a_max),  v_min <= v <= v_max   (eq. 9, limited)

(The draft writes x = v cos psi with psi from the x axis; with headings clockwise from north
the east rate is v sin psi.)

Discretisation, exact for commands held over a step of length h:
- speed: v(h) = v_c + (v0 - v_c) exp(-a_v h), with v_c clipped to the limits first, so v stays
  inside them whenever v0 is (a convex combination); with the acceleration limits a_max, d_max
  (ours; the draft's lag is unlimited, a_max = d_max = inf) the rate-limited phase is linear in
  time until a_v |v_c - v| reaches the limit, then the lag: `speed_step` solves both phases;
- heading: the rate-limited lag is solved piecewise: while |e| > c/a_psi the error closes at the
  constant rate c, then decays as exp(-a_psi t); `heading_error_step` gives the exact error
  after h for any start error;
- altitude: the second-order lag on (h - h_c, dh/dt) uses its 2x2 matrix exponential;
- position: trapezoidal rule on the ground velocity at both ends of the step (second order;
  the only non-exact part, its error is a few centimetres per step in the tightest turn).

Wind and process noise (`ProcessNoise`): each particle draws a wind modulus and a direction
from normals around the scenario's mean wind (the draft); on top of it each particle carries a
horizontal Gauss-Markov (Ornstein-Uhlenbeck) gust, so the spread grows with the horizon the way
turbulence makes it grow (our decision; the draft is open). `ProcessNoise.paper()` switches the
gust off so each particle keeps its wind sample over the whole horizon.
"""

from __future__ import annotations

import functools
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
from scipy.linalg import expm

from testbed.errors import InputError
from testbed.guidance import PathGeometry
from testbed.turbulence import horizontal_intensity_mps, horizontal_scale_m, vertical_intensity_mps

F32 = np.float32

MODEL_FILE = "model.toml"
"""Name of the file `testbed identify` writes into an aircraft folder."""

CALM_WIND_MPS = 1e-6
"""A mean wind below this modulus (m/s) has no direction: particle wind directions are uniform."""
_ERROR_FLOOR_RAD = 1e-30
"""Floor on |heading error| (rad) divided by in `heading_decay_factor` (a zero error gives 0)."""


@dataclass(frozen=True)
class ModelParams:
    """Parameters of the simplified model.

    Defaults are the draft's values, identified by its authors for their own UAV.

    Attributes:
        a_v: speed lag (1/s).
        a_psi: heading lag (1/s).
        a_h: altitude stiffness (1/s^2).
        a_hdot: climb-rate damping (1/s).
        turn_rate_max: heading-rate limit c of eq. 8 (rad/s).
        accel_max: limit a_max on the speed lag's acceleration dv/dt (m/s^2); inf: none (the
            draft). Ours: the airframes' thrust (or, for decel_max, their drag at idle
            throttle) bounds what the autopilot's speed loop achieves.
        decel_max: limit d_max on its deceleration -dv/dt (m/s^2); inf: none (the draft).
        alt_hold_s: std of the autopilot's altitude-hold error in Dryden turbulence over the
            Milspec vertical intensity sigma_w = 0.1 W20 (m per m/s, i.e. s), measured by
            `testbed identify` in level flight; 0: none (the draft's altitude channel is
            deterministic). The prediction adds it to the vertical spread
            (`ProcessNoise.alt_sigma_m`).
        cross_hold_m: the autopilot's cross-track error on a straight leg in Dryden turbulence:
            its RMS is cross_hold_m sigma_v / V (m) at airspeed V (m/s), sigma_v the Milspec
            lateral intensity (m/s); measured by `testbed identify` (the guidance pulls a
            lateral drift back with a heading correction proportional to the offset, so the
            offset a lateral gust holds is proportional to gust / V); 0: none. The prediction
            adds it to the cross-track spread (`ProcessNoise.cross_sigma_m2ps`).
    """

    a_v: float = 1.48
    a_psi: float = 1.32
    a_h: float = 0.33
    a_hdot: float = 1.52
    turn_rate_max: float = 0.28
    accel_max: float = math.inf
    decel_max: float = math.inf
    alt_hold_s: float = 0.0
    cross_hold_m: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            val = getattr(self, f.name)
            if not (isinstance(val, (int, float)) and not isinstance(val, bool)
                    and (val > 0 or (val == 0 and f.name in ZERO_FIELDS))
                    and (math.isfinite(val) or f.name in UNBOUNDED_FIELDS)):
                what = ("a number > 0 (inf: no limit)" if f.name in UNBOUNDED_FIELDS
                        else "a finite number >= 0" if f.name in ZERO_FIELDS else "a finite number > 0")
                raise ValueError(f"ModelParams.{f.name} must be {what}, got {val!r}")


UNBOUNDED_FIELDS = frozenset({"accel_max", "decel_max"})
"""The ModelParams fields that may be +inf (no limit)."""
ZERO_FIELDS = frozenset({"alt_hold_s", "cross_hold_m"})
"""The ModelParams fields that may be 0."""


def load_params(aircraft_folder: str | Path) -> ModelParams:
    """Model parameters of an airframe: `<aircraft_folder>/model.toml` or the draft's values.

    The file (written by `testbed identify`) holds a table `[model]` with any of the
    `ModelParams` fields; missing fields keep the draft's defaults. The limits accel_max and
    decel_max may be `inf` (no limit). A malformed file raises InputError naming it.
    """
    path = Path(aircraft_folder) / MODEL_FILE
    if not path.is_file():
        return ModelParams()
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML ({exc})", file=str(path)) from None
    table = data.get("model")
    if not isinstance(table, dict):
        raise InputError("expected a [model] table", file=str(path), key="model")
    known = {f.name for f in fields(ModelParams)}
    values = {}
    for key, val in table.items():
        if key not in known:
            raise InputError(f"unknown key; expected one of {sorted(known)}", file=str(path),
                             key=f"model.{key}")
        unbounded, zero_ok = key in UNBOUNDED_FIELDS, key in ZERO_FIELDS
        if isinstance(val, bool) or not isinstance(val, (int, float)) or math.isnan(val) \
                or val < 0 or (val == 0 and not zero_ok) or (math.isinf(val) and not unbounded):
            what = ("a number > 0 or inf (no limit)" if unbounded
                    else "a finite number >= 0" if zero_ok else "a finite number > 0")
            raise InputError(f"expected {what}, got {val!r}", file=str(path),
                             key=f"model.{key}")
        values[key] = float(val)
    return ModelParams(**values)


# --- turbulence levels -> gust intensity -----------------------------------------------------

@dataclass(frozen=True)
class GustCalibration:
    """The factors that turn the Milspec gust into the particles' (`ProcessNoise.for_turbulence`).

    Attributes:
        sigma_factor: particle gust std along the path over the Milspec sigma_u.
        tau_factor: particle gust correlation time over L_u / airspeed.
        cross_factor: the gust's std across the path over its std along it (1: isotropic).

    sigma_factor and tau_factor are the values fitted with benchmarks/calibration.py (see
    `for_turbulence`); `GustCalibration(1.0, 1.0)` is the uncalibrated Milspec gust.
    cross_factor is 1, the isotropic gust, which makes the cross-track quantile too wide (no one
    factor fitted both the fitting and the held-out scenarios, docs/predictor.md, Calibration).
    A scenario's `predictor.cross_track = "hold"` takes the airframe's measured cross-track hold
    instead (`ModelParams.cross_hold_m`, `ProcessNoise.cross_sigma_m2ps`) and sets cross_factor to
    0, so that the lateral gust is not counted twice (`testbed.run.tracking.make_filter`).
    """

    sigma_factor: float = 1.6
    tau_factor: float = 0.28
    cross_factor: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sigma_factor) and self.sigma_factor >= 0):
            raise ValueError(f"GustCalibration.sigma_factor must be finite and >= 0, "
                             f"got {self.sigma_factor!r}")
        if not (math.isfinite(self.tau_factor) and self.tau_factor > 0):
            raise ValueError(f"GustCalibration.tau_factor must be finite and > 0, got {self.tau_factor!r}")
        if not (math.isfinite(self.cross_factor) and self.cross_factor >= 0):
            raise ValueError(f"GustCalibration.cross_factor must be finite and >= 0, "
                             f"got {self.cross_factor!r}")


SPEED_HOLD_GUST = GustCalibration(sigma_factor=1.3, tau_factor=0.45)
"""The gust factors of a UAV that holds its profile's speed (`[planner] tracking = "speed"`, the
draft's law). The default factors (GustCalibration()) were fitted under both laws at once and
made the speed-hold quantile too wide at 10 s (held out: 0.995); these were fitted under speed
hold alone, on the same fitting set (docs/predictor.md, Calibration)."""


def fitted_gust(tracking: str) -> GustCalibration:
    """The fitted gust factors of a UAV flying speed law `tracking`: "schedule" (schedule
    tracking) GustCalibration(), "speed" (speed hold) SPEED_HOLD_GUST."""
    if tracking == "schedule":
        return GustCalibration()
    if tracking == "speed":
        return SPEED_HOLD_GUST
    raise ValueError(f"tracking must be 'schedule' or 'speed', got {tracking!r}")


@dataclass(frozen=True)
class ProcessNoise:
    """Wind uncertainty and gusts of the particles.

    Attributes:
        wind_speed_sigma: std of each particle's wind modulus about the mean wind's (m/s).
        wind_dir_sigma: std of each particle's wind direction about the mean wind's (rad).
            With a calm mean wind (modulus < CALM_WIND_MPS) the direction is drawn uniformly.
        gust_sigma: stationary std of the horizontal gust along the vehicle's heading (m/s);
            0 switches it off.
        gust_cross_factor: the gust's std across the heading over gust_sigma (1: isotropic,
            the same law on every horizontal axis).
        gust_tau: correlation time of the Gauss-Markov gust (s).
        gust_step_s: the gust is drawn exactly (OU transition) every gust_step_s and linearly
            interpolated in between: fewer random numbers, same statistics at the knots.
        roughen_wind_sigma: std of a jitter added to the wind of resampled particles (m/s), so
            that repeated resampling does not collapse the wind samples onto a few values.
        alt_sigma_m: stationary std of the truth's altitude-hold error in turbulence (m), which
            the simplified model's deterministic altitude channel leaves out: the prediction
            adds it, as an independent Gaussian, to the particles' vertical quantile
            (`predict_horizon_batch`); 0: none (the draft).
        cross_sigma_m2ps: the truth's stationary cross-track std on a straight leg times its
            airspeed (m^2/s): at airspeed V the std is cross_sigma_m2ps / V (m), which the
            prediction adds, as an independent Gaussian, to the particles' cross-track
            quantile (`predict_horizon_batch`, V the profile's speed); 0: none (the draft).
        mode: "gauss_markov" (wind sample + gust) or "paper" (wind sample fixed per particle).
    """

    wind_speed_sigma: float = 0.5
    wind_dir_sigma: float = math.radians(10.0)
    gust_sigma: float = 1.0
    gust_tau: float = 10.0
    gust_cross_factor: float = 1.0
    gust_step_s: float = 3.0
    roughen_wind_sigma: float = 0.05
    alt_sigma_m: float = 0.0
    cross_sigma_m2ps: float = 0.0
    mode: str = "gauss_markov"

    def __post_init__(self) -> None:
        if self.mode not in ("gauss_markov", "paper"):
            raise ValueError(f"ProcessNoise.mode must be 'gauss_markov' or 'paper', got {self.mode!r}")
        for name in ("wind_speed_sigma", "wind_dir_sigma", "gust_sigma", "roughen_wind_sigma",
                     "alt_sigma_m", "gust_cross_factor", "cross_sigma_m2ps"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ValueError(f"ProcessNoise.{name} must be finite and >= 0, got {val!r}")
        for name in ("gust_tau", "gust_step_s"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"ProcessNoise.{name} must be finite and > 0, got {val!r}")

    @property
    def gust_on(self) -> bool:
        return self.mode == "gauss_markov" and self.gust_sigma > 0

    @classmethod
    def paper(cls, wind_speed_sigma: float = 0.5,
              wind_dir_sigma: float = math.radians(10.0)) -> "ProcessNoise":
        """The draft's wind model: one wind sample per particle, fixed over the horizon."""
        return cls(wind_speed_sigma=wind_speed_sigma, wind_dir_sigma=wind_dir_sigma,
                   gust_sigma=0.0, roughen_wind_sigma=0.0, mode="paper")

    @classmethod
    def zero(cls) -> "ProcessNoise":
        """No noise at all: every particle follows the deterministic model."""
        return cls(wind_speed_sigma=0.0, wind_dir_sigma=0.0, gust_sigma=0.0,
                   roughen_wind_sigma=0.0)

    @classmethod
    def for_turbulence(cls, level: str, altitude_m: float = 100.0, airspeed_mps: float = 20.0,
                       gust: GustCalibration = GustCalibration(),
                       alt_hold_s: float = 0.0, cross_hold_m: float = 0.0) -> "ProcessNoise":
        """Gust intensity and time scale for a turbulence level, calibrated against the truth.

        Physics: the truth flies JSBSim's MIL-F-8785C Dryden turbulence, whose low-altitude
        longitudinal intensity and scale are sigma_u = 0.1 W20 / (0.177 + 0.000823 h)^0.4 and
        L_u = h / (0.177 + 0.000823 h)^1.2 (h in feet, capped at 1000 ft; W20 = 15/30/45 kt for
        light/moderate/severe), so the gust seen by the aircraft has std sigma_u and a
        correlation time L_u / airspeed. The particles' gust is
        gust_sigma = gust.sigma_factor sigma_u and gust_tau = gust.tau_factor L_u / airspeed
        (at least 1 s), both proportional to the Milspec values, so the spread scales with
        W20, altitude and speed the way the turbulence does.

        What was fitted (benchmarks/calibration.py --fit: paper_three_uav and ring_4, planner
        off, moderate, 1000 particles; docs/predictor.md): the two factors, so that the predicted
        along-track 95 % quantile covers the truth 10, 20 and 30 s ahead about 95 % of the time
        under both speed laws. What grows is the along-track error, driven by the ground-speed
        deviation (gust plus the autopilot's airspeed error), which decorrelates faster than
        L_u / airspeed (the autopilot's speed and path loops act on the gust). Under speed hold
        the error is the integral of that deviation, whose 30 s spread depends on sigma^2 tau
        only (sigma 1.2 x, tau 0.5 x were the first fit); under schedule tracking the law removes
        the slow part, and what is left is the fast part, which a shorter tau with the same
        sigma^2 tau (sigma 1.6 x, tau 0.28 x) represents; fitted under both laws at once, those
        made the speed-hold quantile too wide at 10 s, so a UAV under speed hold has its own
        (`fitted_gust`, SPEED_HOLD_GUST: sigma 1.3 x, tau 0.45 x). Across the heading the gust's std is
        gust.cross_factor times that (1 by default). With the airframe's cross-track hold
        (`predictor.cross_track = "hold"`: cross_factor 0) the cross-track error comes from the
        airframe instead, cross_sigma_m2ps = cross_hold_m sigma_v (sigma_v = sigma_u at low
        altitude; `ModelParams.cross_hold_m`), the prediction's std being cross_sigma_m2ps / V.
        The altitude channel of the model is deterministic, while the truth's altitude hold
        wanders with the vertical gust: alt_sigma_m = alt_hold_s sigma_w, sigma_w = 0.1 W20 the
        Milspec low-altitude vertical intensity, alt_hold_s the airframe's
        (`ModelParams.alt_hold_s`). The other fields keep their defaults (`dataclasses.replace`
        changes them).
        """
        sigma_u = horizontal_intensity_mps(level, altitude_m)
        tau = gust.tau_factor * horizontal_scale_m(altitude_m) / max(airspeed_mps, 1.0)
        sigma_w = vertical_intensity_mps(level)
        return cls(gust_sigma=gust.sigma_factor * sigma_u, gust_tau=max(tau, 1.0),
                   gust_cross_factor=gust.cross_factor, alt_sigma_m=alt_hold_s * sigma_w,
                   cross_sigma_m2ps=cross_hold_m * sigma_u)


@dataclass(frozen=True)
class ParticleVehicle:
    """One vehicle as its particles see it: what the propagation needs to know about it.

    Attributes:
        geom: the vehicle's single (unstacked) path.
        params: its model parameters.
        noise: its wind/gust noise.
        v_min, v_max: airspeed limits (m/s).
        wind_estimate: (2,) wind (east, north) that its autopilot uses for the crab angle (m/s).
        key: all of the above by value as one tuple (the geometry's arrays as dtype, shape and
            bytes), computed once at construction; `PropagatorCache` compares vehicles by it
            with ==. (A PathGeometry's arrays are never written after construction.)
    """

    geom: PathGeometry
    params: ModelParams
    noise: ProcessNoise
    v_min: float
    v_max: float
    wind_estimate: tuple[float, float] = (0.0, 0.0)
    key: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        g = self.geom
        arrays = tuple((a.dtype.str, a.shape, a.tobytes())
                       for a in (getattr(g, f.name) for f in fields(g)))
        object.__setattr__(self, "key", (arrays, self.params, self.noise, float(self.v_min),
                                         float(self.v_max), tuple(map(float, self.wind_estimate))))


# --- exact one-step solutions of the lags ----------------------------------------------------

def heading_error_step(err: np.ndarray, a_psi: np.ndarray | float, rate_max: np.ndarray | float,
                       h: float) -> np.ndarray:
    """Heading error psi_c - psi (rad) after a step h (s) of the rate-limited first-order lag.

    Exact for a command held over the step: the error closes at the rate limit c until
    |e| = c / a_psi (after t1 = (|e| - c/a_psi) / c), then decays as exp(-a_psi t). Shapes
    broadcast; err is already wrapped to [-pi, pi).
    """
    return err * heading_decay_factor(np.abs(err), a_psi, rate_max, h)


def heading_decay_factor(ab: np.ndarray, a_psi, rate_max, h) -> np.ndarray:
    """The factor r with e(h) = r e(0) of `heading_error_step`, from |e(0)| = ab (N,) (rad);
    h (s) is a scalar or one step length per particle (N,).

    Written with min/max only (no sign, no clip: both are slow on float32 arrays).
    """
    thr = rate_max / a_psi
    t1 = np.minimum(np.maximum((ab - thr) * (1.0 / rate_max), 0.0), h)
    # |e| left after the saturated phase: |e| itself if never saturated, else max(c/a, |e| - c h)
    left = np.minimum(ab, np.maximum(ab - rate_max * h, thr))
    return left / np.maximum(ab, _ERROR_FLOOR_RAD) * np.exp(-a_psi * (h - t1))


def altitude_transition(a_h: float, a_hdot: float, h: float) -> np.ndarray:
    """(2, 2) transition of (h - h_c, dh/dt) over a step h (s) with the command held."""
    return np.array(_altitude_transition(float(a_h), float(a_hdot), float(h)))


@functools.lru_cache(maxsize=256)
def _altitude_transition(a_h: float, a_hdot: float, h: float) -> tuple:
    m = expm(np.array([[0.0, 1.0], [-a_h, -a_hdot]]) * h)
    return tuple(map(tuple, m))


def wrap_pi32(x: np.ndarray) -> np.ndarray:
    """Wrap angles (rad) to [-pi, pi), keeping float32 (np.mod is slow on float32)."""
    two_pi = F32(2 * np.pi)
    return x - two_pi * np.floor((x + F32(np.pi)) * F32(1 / (2 * np.pi)))


# --- particle state ---------------------------------------------------------------------------

STATE_FIELDS = ("east", "north", "up", "climb", "psi", "v", "wind_e", "wind_n", "gust_e", "gust_n")
_ALL_FIELDS = STATE_FIELDS + ("leg", "v_cmd")


@dataclass
class ParticleState:
    """The particles of one or several vehicles, one entry per particle (structure of arrays).

    Float attributes are (N,) float32: east, north, up (m); climb = dh/dt (m/s); psi (rad,
    clockwise from north, not wrapped); v airspeed (m/s); wind_e, wind_n the particle's own
    steady wind (m/s); gust_e, gust_n its current gust (m/s). leg: (N,) int64 active leg index
    in the vehicle's own path (local, 0 = first leg). v_cmd: (N,) float32 the particle's last
    airspeed command (m/s), the reference of the schedule law's rate limit
    (testbed/schedule_tracking.py); None at construction means the airspeed v.
    """

    east: np.ndarray
    north: np.ndarray
    up: np.ndarray
    climb: np.ndarray
    psi: np.ndarray
    v: np.ndarray
    wind_e: np.ndarray
    wind_n: np.ndarray
    gust_e: np.ndarray
    gust_n: np.ndarray
    leg: np.ndarray
    v_cmd: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.v_cmd is None:
            self.v_cmd = np.array(self.v, dtype=F32)

    def __len__(self) -> int:
        return int(self.east.shape[0])

    def _map(self, fn) -> "ParticleState":
        return ParticleState(**{f: fn(getattr(self, f)) for f in _ALL_FIELDS})

    def copy(self) -> "ParticleState":
        return self._map(np.copy)

    def take(self, idx: np.ndarray) -> "ParticleState":
        """A new state made of the particles idx (M',) (resampling)."""
        return self._map(lambda a: a[idx])

    @classmethod
    def uniform(cls, m: int, pos, psi: float, v: float, climb: float = 0.0,
                wind_en=(0.0, 0.0), leg: int = 0) -> "ParticleState":
        """m identical particles at pos (3,) (m) with heading psi (rad), airspeed v (m/s)
        (and last command v)."""
        pos = np.asarray(pos, dtype=float).reshape(3)
        full = lambda x: np.full(m, x, dtype=F32)  # noqa: E731
        return cls(full(pos[0]), full(pos[1]), full(pos[2]), full(climb), full(psi), full(v),
                   full(wind_en[0]), full(wind_en[1]), full(0.0), full(0.0),
                   np.full(m, int(leg), dtype=np.int64))

    @classmethod
    def concat(cls, states: list["ParticleState"]) -> "ParticleState":
        return cls(**{f: np.concatenate([getattr(s, f) for s in states]) for f in _ALL_FIELDS})

    def split(self, counts: list[int]) -> list["ParticleState"]:
        """Inverse of concat: consecutive blocks of the given sizes (copies)."""
        out, k = [], 0
        for n in counts:
            out.append(self._map(lambda a: a[k:k + n].copy()))
            k += n
        return out

    @property
    def pos(self) -> np.ndarray:
        """(N, 3) float64 ENU positions (m)."""
        return np.stack([self.east, self.north, self.up], axis=1).astype(float)

    def ground_velocity(self) -> np.ndarray:
        """(N, 3) float64 ground velocity (m/s): air velocity plus wind plus gust."""
        v = self.v.astype(float)
        psi = self.psi.astype(float)
        ve = v * np.sin(psi) + self.wind_e + self.gust_e
        vn = v * np.cos(psi) + self.wind_n + self.gust_n
        return np.stack([ve, vn, self.climb.astype(float)], axis=1)


def draw_wind(mean_en: np.ndarray, noise: ProcessNoise, n: int,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Per-particle steady wind (east, north), each (n,) float32 (m/s).

    Modulus ~ N(|mean|, wind_speed_sigma), direction ~ N(direction of mean, wind_dir_sigma)
    (the direction the air moves to, clockwise from north); uniform direction for a calm mean.
    """
    mean_en = np.asarray(mean_en, dtype=float).reshape(2)
    rho0 = float(np.hypot(mean_en[0], mean_en[1]))
    if noise.wind_speed_sigma == 0 and noise.wind_dir_sigma == 0:
        return np.full(n, mean_en[0], F32), np.full(n, mean_en[1], F32)
    rho = rho0 + noise.wind_speed_sigma * rng.standard_normal(n)
    if rho0 < CALM_WIND_MPS:
        phi = rng.uniform(-np.pi, np.pi, n)
    else:
        phi = math.atan2(mean_en[0], mean_en[1]) + noise.wind_dir_sigma * rng.standard_normal(n)
    return (rho * np.sin(phi)).astype(F32), (rho * np.cos(phi)).astype(F32)
