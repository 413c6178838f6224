"""What a run of a scenario will need, estimated before it starts: memory and wall time.

The loader refuses a scenario whose estimate is above limits.MAX_MEMORY_BYTES or
limits.MAX_RUN_S, naming the key that governs the largest part and the estimate, so that
`testbed check` catches what would otherwise exhaust the machine hours into a batch.

The estimate is an upper bound of the main terms, from sizes measured on the development machine
(numpy float32 particle records, one JSBSim FDM per UAV):

- particles: particles x UAVs flying at once x horizon samples x BYTES_PER_PARTICLE_SAMPLE,
  plus BYTES_PER_PARTICLE of state per particle;
- grid: the cells the predicted paths cross per period x BYTES_PER_CELL (the detector's arrays);
- truth: BYTES_PER_TRUTH_RECORD per UAV per guidance step, BYTES_PER_FDM per UAV;
- separation log: BYTES_PER_PAIR_PERIOD per pair of UAVs flying together per planning period;
- time: S_PER_UAV_SECOND of JSBSim per UAV and simulated second, and S_PER_PARTICLE_STEP per
  particle and model step of the predictor (the horizon every period, the filter in between).

A UAV is counted as flying from its start_s until the end of its path at the slowest ground
speed it can have (min_speed_mps less the wind), or duration_s. Spreads are not known before a
run: the detector's pairs grow with them, and the planner's time is bounded by max_time_s per
call, outside this estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from testbed.config import GUIDANCE_STEP_S
from testbed.errors import InputError
from testbed.scenario.limits import MAX_MEMORY_BYTES, MAX_RUN_S
from testbed.scenario.schema import Scenario

BYTES_PER_PARTICLE_SAMPLE = 132
"""Per particle and horizon sample: measured 30-36 B for one prediction (the position and
along-path records, the statistics' temporaries), plus 12 B for each of the 8 propagators the
predictor caches with their records."""
BYTES_PER_PARTICLE = 160
"""Per particle: its state (measured 140-150 B) in the filter and the prediction's copy."""
BYTES_PER_CELL = 4096
"""Per cell a predicted path crosses: the detector measured 0.5-6 kB per cell (more with wide
spreads: the neighbourhoods grow)."""
BYTES_PER_TRUTH_RECORD = 512
"""Per UAV and guidance step of the truth track (two small arrays and seven floats in lists)."""
BYTES_PER_FDM = 1 << 20
"""Per UAV: one JSBSim FDM (measured 0.35 MB)."""
BYTES_PER_PAIR_PERIOD = 112
"""Per pair of UAVs and planning period: the required-separation log (a tuple of two floats)."""
S_PER_UAV_SECOND = 0.01
"""Wall time per UAV and simulated second: JSBSim at 100 Hz and the guidance (measured 6.3 ms)."""
S_PER_PARTICLE_STEP = 2e-7
"""Wall time per particle and model step of the predictor (measured 130-360 ns)."""
MODEL_STEP_S = 0.5
"""The predictor's largest model step (s), the default dt_model of predict.filter.ParticleFilter."""


@dataclass(frozen=True)
class Need:
    """One part of a run's needs.

    Attributes:
        what: what it is for ("particles x UAVs x horizon samples").
        key: the scenario key that governs it (named in the refusal).
        amount: bytes (memory) or seconds (time).
        detail: how it was computed, for the message.
    """

    what: str
    key: str
    amount: float
    detail: str


@dataclass(frozen=True)
class RunEstimate:
    """The estimated memory (bytes) and wall time (s) of one run, by part."""

    memory: tuple[Need, ...]
    time: tuple[Need, ...]

    @property
    def memory_bytes(self) -> float:
        return sum(n.amount for n in self.memory)

    @property
    def time_s(self) -> float:
        return sum(n.amount for n in self.time)


def flying_windows(scenario: Scenario) -> list[tuple[float, float]]:
    """(start, end) (s) of the time each UAV can be flying: from start_s to the end of its path at
    its slowest ground speed (at least 20 % of min_speed_mps, which the wind limit leaves),
    capped at duration_s."""
    wind = math.hypot(*scenario.environment.wind_mps[:2])
    out = []
    for u in scenario.uavs:
        slow = max(u.min_speed_mps - wind, 0.2 * u.min_speed_mps)
        end = min(scenario.duration_s, u.start_s + _path_m(u.waypoints) / slow)
        out.append((u.start_s, max(end, u.start_s)))
    return out


def _path_m(waypoints: tuple[tuple[float, float, float], ...]) -> float:
    """Horizontal path length (m) (Uav.path_length_m without numpy, which `check` need not load)."""
    return sum(math.dist(a[:2], b[:2]) for a, b in zip(waypoints, waypoints[1:]))


def _flying_together(windows: list[tuple[float, float]]) -> tuple[int, float]:
    """Most UAVs flying at one time, and the time pairs of UAVs fly together (s, summed over the
    pairs): one sweep over the windows' ends, integrating n (n - 1) / 2 for n flying."""
    events = sorted([(t0, 1) for t0, _ in windows] + [(t1, -1) for _, t1 in windows], key=lambda e: (e[0], -e[1]))
    most, n, pair_s, last = 0, 0, 0.0, 0.0
    for t, step in events:
        pair_s += n * (n - 1) / 2 * (t - last)
        n, last = n + step, t
        most = max(most, n)
    return most, pair_s


def estimate_run(scenario: Scenario, particles: int | None = None) -> RunEstimate:
    """The memory and time one run of `scenario` needs (particles per UAV: the scenario's unless
    given, as `testbed run --particles` does)."""
    pr, sep = scenario.predictor, scenario.separation
    m = scenario.predictor.particles if particles is None else int(particles)
    windows = flying_windows(scenario)
    at_once, pair_s = _flying_together(windows)
    samples = int(round(pr.horizon_s / pr.sample_s)) + 1
    flying_s = sum(t1 - t0 for t0, t1 in windows)
    cells = max(math.sqrt(3.0) * min(_path_m(u.waypoints), u.max_speed_mps * pr.horizon_s) / sep.cell_m
                for u in scenario.uavs) + samples
    n_uav = len(scenario.uavs)
    memory = (
        Need("particles x UAVs x horizon samples", "predictor.particles",
             m * at_once * (samples * BYTES_PER_PARTICLE_SAMPLE + BYTES_PER_PARTICLE),
             f"{m} x {at_once} x {samples} x {BYTES_PER_PARTICLE_SAMPLE} B"),
        Need("grid cells crossed by the predicted paths", "separation.cell_m",
             at_once * cells * BYTES_PER_CELL,
             f"{at_once} UAVs x {cells:.0f} cells of {sep.cell_m:g} m x {BYTES_PER_CELL} B"),
        Need("the truth tracks", "duration_s",
             flying_s / GUIDANCE_STEP_S * BYTES_PER_TRUTH_RECORD + n_uav * BYTES_PER_FDM,
             f"{flying_s:.0f} UAV-seconds at {1 / GUIDANCE_STEP_S:g} Hz and {n_uav} FDMs"),
        Need("the separation log of UAV pairs", "uav",
             pair_s / pr.period_s * BYTES_PER_PAIR_PERIOD,
             f"{n_uav * (n_uav - 1) // 2} pairs x planning periods of {pr.period_s:g} s"),
    )
    steps = (scenario.duration_s / pr.period_s) * pr.horizon_s / MODEL_STEP_S + scenario.duration_s / MODEL_STEP_S
    time = (
        Need("JSBSim", "duration_s", flying_s * S_PER_UAV_SECOND, f"{flying_s:.0f} UAV-seconds"),
        Need("the predictor", "predictor.particles", m * at_once * steps * S_PER_PARTICLE_STEP,
             f"{m} particles x {at_once} UAVs x {steps:.3g} model steps"),
    )
    return RunEstimate(memory, time)


def check_budget(scenario: Scenario, particles: int | None = None, file: str | None = None) -> RunEstimate:
    """The estimate; an InputError when it exceeds the memory or time limit.

    The error names the key of the largest part, the estimate and the limit, e.g. "a run needs
    ~7.5 GiB of memory, 7.5 GiB of it for particles x UAVs x horizon samples (...); expected at
    most 2 GiB".
    """
    est = estimate_run(scenario, particles)
    file = scenario.source if file is None else file
    if est.memory_bytes > MAX_MEMORY_BYTES:
        raise _refusal(file, "of memory", est.memory, est.memory_bytes, MAX_MEMORY_BYTES, format_bytes)
    if est.time_s > MAX_RUN_S:
        raise _refusal(file, "of wall time", est.time, est.time_s, MAX_RUN_S, format_seconds)
    return est


def _refusal(file: str, kind: str, parts: tuple[Need, ...], total: float, limit: float, fmt) -> InputError:
    big = max(parts, key=lambda n: n.amount)
    return InputError(f"a run needs ~{fmt(total)} {kind}, {fmt(big.amount)} of it for {big.what} ({big.detail}); "
                      f"expected at most {fmt(limit)}", file=file, key=big.key)


def format_bytes(n: float) -> str:
    """1.5 GiB, 300 MiB, 12 KiB."""
    for unit, size in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


def format_seconds(s: float) -> str:
    """13.2 h, 25 min, 40 s."""
    if s >= 3600:
        return f"{s / 3600:.3g} h"
    if s >= 60:
        return f"{s / 60:.3g} min"
    return f"{s:.3g} s"
