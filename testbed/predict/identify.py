"""Identification of the simplified model's parameters from recorded step responses.

Each channel of the model is fitted on its own by least squares (scipy.optimize.least_squares):
speed -> a_v and the acceleration limits accel_max, decel_max; heading -> a_psi and the
turn-rate limit c; altitude -> a_h and a_hdot. The model is simulated between samples with the
command held (its exact solution, the same step functions as the predictor), from the recorded
initial state; residuals are model minus recorded actual (headings wrapped). A speed limit whose
lifting changes the fit by less than LIMIT_MIN_GAIN is not supported by the data: it is set to
inf (no limit) and the rest refitted (`FitResult.unsupported`). Plain numpy arrays in,
`ModelParams` and RMS errors out; the flights that record the responses are in
testbed/run/identify.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from testbed.guidance import wrap_pi
from testbed.predict.speed_channel import SpeedLag, speed_step
from testbed.predict.model import (
    MODEL_FILE,
    UNBOUNDED_FIELDS,
    ModelParams,
    altitude_transition,
    heading_error_step,
)

CHANNELS = ("speed", "heading", "altitude")
UNITS = {"speed": "m/s", "heading": "rad", "altitude": "m"}


@dataclass(frozen=True)
class StepResponse:
    """One recorded response of one channel.

    Attributes:
        channel: "speed" (m/s), "heading" (rad, clockwise from north) or "altitude" (m).
        t: (K,) sample times (s), increasing.
        cmd: (K,) commanded value, held from each sample to the next.
        actual: (K,) recorded value.
        rate0: initial rate of the actual value (the climb rate for altitude, m/s); only the
            altitude channel, a second-order lag, needs it.
        label: free text (which manoeuvre).
    """

    channel: str
    t: np.ndarray
    cmd: np.ndarray
    actual: np.ndarray
    rate0: float = 0.0
    label: str = ""

    def __post_init__(self) -> None:
        if self.channel not in CHANNELS:
            raise ValueError(f"channel must be one of {CHANNELS}, got {self.channel!r}")
        t, c, a = (np.asarray(x, dtype=float) for x in (self.t, self.cmd, self.actual))
        if not (t.ndim == 1 and t.shape == c.shape == a.shape and t.size >= 2):
            raise ValueError("t, cmd and actual must be 1-D arrays of one length >= 2")
        if np.any(np.diff(t) <= 0) or not np.all(np.isfinite(np.concatenate([t, c, a]))):
            raise ValueError("t must increase and all values must be finite")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "cmd", c)
        object.__setattr__(self, "actual", a)


def simulate(resp: StepResponse, params: ModelParams) -> np.ndarray:
    """(K,) the model's response to resp.cmd from resp's initial state, at resp.t."""
    if resp.channel == "speed":
        return simulate_speeds([resp], params)[0]
    t, cmd = resp.t, resp.cmd
    dts = np.round(np.diff(t), 9)  # equal steps hit altitude_transition's cache
    out = np.empty_like(t)
    x = resp.actual[0]
    out[0] = x
    if resp.channel == "heading":
        for k in range(1, t.size):
            err = wrap_pi(cmd[k - 1] - x)
            x = x + err - float(heading_error_step(np.array(err), params.a_psi,
                                                   params.turn_rate_max, dts[k - 1]))
            out[k] = x
    else:
        rate = resp.rate0
        for k in range(1, t.size):
            phi = altitude_transition(params.a_h, params.a_hdot, dts[k - 1])
            dz = x - cmd[k - 1]
            x = cmd[k - 1] + phi[0, 0] * dz + phi[0, 1] * rate
            rate = phi[1, 0] * dz + phi[1, 1] * rate
            out[k] = x
    return out


def simulate_speeds(resps: list[StepResponse], params: ModelParams) -> list[np.ndarray]:
    """The model's airspeed (m/s) for each speed response, by `speed_step` (the predictor's).

    Responses sampled at the same times are stepped together, as one array of vehicles.
    """
    out: list[np.ndarray | None] = [None] * len(resps)
    groups: dict[bytes, list[int]] = {}
    for i, r in enumerate(resps):
        groups.setdefault(np.round(r.t - r.t[0], 9).tobytes(), []).append(i)
    lags: dict[float, SpeedLag] = {}
    for idx in groups.values():
        t = resps[idx[0]].t
        dts = np.round(np.diff(t), 9)
        cmd = np.stack([resps[i].cmd for i in idx], axis=1)  # (K, R)
        v = np.empty_like(cmd)
        v[0] = [resps[i].actual[0] for i in idx]
        for k in range(1, t.size):
            dt = float(dts[k - 1])
            lag = lags.get(dt)
            if lag is None:
                lag = lags[dt] = SpeedLag.of([params], [1], dt)
            v[k] = speed_step(v[k - 1], cmd[k - 1], lag)[0]
        for j, i in enumerate(idx):
            out[i] = v[:, j]
    return out


def residuals(resps: list[StepResponse], params: ModelParams) -> np.ndarray:
    """Model minus actual, concatenated over the responses (headings wrapped)."""
    speeds = iter(simulate_speeds([r for r in resps if r.channel == "speed"], params))
    res = []
    for r in resps:
        d = (next(speeds) if r.channel == "speed" else simulate(r, params)) - r.actual
        res.append(wrap_pi(d) if r.channel == "heading" else d)
    return np.concatenate(res) if res else np.zeros(0)


def rms_by_channel(resps: list[StepResponse], params: ModelParams) -> dict[str, float]:
    """RMS of model minus actual per channel present in resps (units of UNITS)."""
    out = {}
    for ch in CHANNELS:
        sub = [r for r in resps if r.channel == ch]
        if sub:
            out[ch] = float(np.sqrt(np.mean(residuals(sub, params) ** 2)))
    return out


_FREE = {"speed": ("a_v", "accel_max", "decel_max"), "heading": ("a_psi", "turn_rate_max"),
         "altitude": ("a_h", "a_hdot")}
_SPEED_LIMITS = ("accel_max", "decel_max")
_LOG_BOUNDS = (-6.0, 4.0)
"""Bounds of the fitted log-parameters (e^-6 to e^4 = 55 in their units)."""


@dataclass(frozen=True)
class FitResult:
    """The identified parameters and how well they (and the draft's) reproduce the data.

    Attributes:
        params: the fitted ModelParams (channels without data keep `start`'s values).
        rms: RMS of model minus data per channel with the fitted params.
        rms_start: the same with the starting (by default the draft's) params.
        n_samples: samples per channel.
        unsupported: speed limits that the data do not support (lifting them changed the
            speed RMS by less than LIMIT_MIN_GAIN), hence left at inf.
    """

    params: ModelParams
    rms: dict[str, float]
    rms_start: dict[str, float]
    n_samples: dict[str, int] = field(default_factory=dict)
    unsupported: tuple[str, ...] = ()


def fit(resps: list[StepResponse], start: ModelParams | None = None,
        limits: bool = True) -> FitResult:
    """Least-squares fit of each channel's parameters to the responses.

    Args:
        resps: recorded step responses (any mix of channels).
        start: initial guess, also the values kept for channels without data (default: the
            draft's values). An infinite speed limit starts from the largest rate recorded.
        limits: fit the speed channel's acceleration limits; False fits a_v alone and keeps
            start's limits (the draft's unlimited lag by default).
    """
    start = start or ModelParams()
    values = {f.name: getattr(start, f.name) for f in fields(ModelParams)}
    unsupported: tuple[str, ...] = ()
    for ch, names in _FREE.items():
        sub = [r for r in resps if r.channel == ch]
        if not sub:
            continue
        if ch != "speed":
            values.update(_fit_names(sub, values, names))
        elif not limits:
            values.update(_fit_names(sub, values, ("a_v",)))
        else:
            unsupported = _fit_speed(sub, values)
    params = ModelParams(**values)
    counts = {ch: int(sum(r.t.size for r in resps if r.channel == ch))
              for ch in CHANNELS if any(r.channel == ch for r in resps)}
    return FitResult(params, rms_by_channel(resps, params), rms_by_channel(resps, start), counts,
                     unsupported)


def _fit_names(sub: list[StepResponse], values: dict[str, float],
               names: tuple[str, ...]) -> dict[str, float]:
    """Least-squares values of `names` on the responses `sub`, the others held at `values`."""
    x0 = np.log([values[n] for n in names])  # log-parameters keep them positive

    def fun(logx):
        trial = dict(values)
        trial.update(zip(names, np.exp(logx)))
        return residuals(sub, ModelParams(**trial))

    sol = least_squares(fun, np.clip(x0, *_LOG_BOUNDS), method="trf", x_scale=1.0,
                        bounds=_LOG_BOUNDS)
    return {n: float(v) for n, v in zip(names, np.exp(sol.x))}


def _fit_speed(sub: list[StepResponse], values: dict[str, float]) -> tuple[str, ...]:
    """Fit a_v and the acceleration limits into `values`; returns the unsupported limits.

    A limit is unsupported when lifting it (inf, the rest as fitted) raises the RMS error by
    less than LIMIT_MIN_GAIN: the fitted model never reaches it, or too briefly to matter (a
    limit fitted to noise at the largest rate flown). It is then set to inf and the rest refitted.
    """
    names = ["a_v"] + list(_SPEED_LIMITS)
    for name, sign in zip(_SPEED_LIMITS, (1.0, -1.0)):
        if not math.isfinite(values[name]):
            values[name] = _largest_rate(sub, sign)
    dropped: list[str] = []
    while True:
        values.update(_fit_names(sub, values, tuple(names)))
        rms = _rms(sub, values)
        idle = [n for n in names if n in UNBOUNDED_FIELDS
                and _rms(sub, {**values, n: math.inf}) < (1.0 + LIMIT_MIN_GAIN) * rms]
        if not idle:
            return tuple(dropped)
        for n in idle:
            values[n] = math.inf
            names.remove(n)
            dropped.append(n)


LIMIT_MIN_GAIN = 0.01
"""Least relative reduction of the speed RMS error for which a fitted limit is kept."""


def _rms(sub: list[StepResponse], values: dict[str, float]) -> float:
    return float(np.sqrt(np.mean(residuals(sub, ModelParams(**values)) ** 2)))


def _largest_rate(sub: list[StepResponse], sign: float) -> float:
    """The largest recorded sign * dv/dt (m/s^2) over the speed responses (at least 0.1)."""
    rates = [np.max(sign * np.diff(r.actual) / np.diff(r.t)) for r in sub]
    return max(0.1, float(max(rates)))


def write_model_toml(path: str | Path, result: FitResult, source: str = "") -> Path:
    """Write the fitted parameters where `load_params` finds them.

    `path` is a file, or an aircraft folder (then `<folder>/model.toml`). The `[model]` table
    holds the parameters; `[fit]` records the RMS errors (the loader ignores it).
    """
    p = Path(path)
    if p.is_dir():
        p = p / MODEL_FILE
    lines = ["# Simplified-model parameters identified by `testbed identify`",
             f"# {source}" if source else "# (source not recorded)", "", "[model]"]
    for f in fields(ModelParams):
        lines.append(f"{f.name} = {getattr(result.params, f.name)!r}")
    lines += ["", "[fit]"]
    for ch, v in result.rms.items():
        lines.append(f"rms_{ch} = {v:.6g}  # {UNITS[ch]}")
    for ch, v in result.rms_start.items():
        lines.append(f"rms_{ch}_paper = {v:.6g}  # {UNITS[ch]}, with the starting values")
    p.write_text("\n".join(lines) + "\n")
    return p


def format_fit(result: FitResult) -> str:
    """A small human table of the fit."""
    rows = ["parameter        fitted    draft", "-" * 33]
    paper = ModelParams()
    for f in fields(ModelParams):
        rows.append(f"{f.name:14s} {getattr(result.params, f.name):8.3f} {getattr(paper, f.name):8.3f}")
    if result.unsupported:
        rows.append("not supported by the data, left at inf: "
                    + ", ".join(result.unsupported))
    rows += ["", "channel    RMS fitted   RMS draft", "-" * 33]
    for ch in result.rms:
        rows.append(f"{ch:9s} {result.rms[ch]:9.4f}   {result.rms_start[ch]:9.4f}  {UNITS[ch]}")
    return "\n".join(rows)
