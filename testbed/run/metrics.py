"""Separation, losses of separation, arrivals and timings -> the run's metrics record.

The record's types and its file format (the contract of `interfaces.md`, "Run metrics") are in
results.py; this module computes the values, rounded as documented.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from testbed.config import ResolverName, RunStatus
from testbed.geometry import closest_approach
from testbed.run.files import write_json_atomic, write_text_atomic
from testbed.run.results import (LoopStats, PairMetrics, PlannerStats, PredictorStats, RunMetrics, RunSettings,
                                 UavMetrics)
from testbed.scenario import Scenario, Uav

__all__ = ["PairSeparation", "STATUS_PRECEDENCE", "all_pairs", "build_metrics", "failed_record", "pair_separation",
           "status_of", "write_json_atomic", "write_text_atomic"]

STATUS_PRECEDENCE: tuple[RunStatus, ...] = ("failed", "infeasible", "los", "ok")


@dataclass(frozen=True)
class PairSeparation:
    """Separation of one pair over the times both were flying.

    Attributes:
        a, b: the UAV ids.
        t: (T,) common sample times (s).
        distance_m: (T,) true 3-D distance at those times (m).
        interval_min_m: (T-1,) closest approach within each sampling interval, assuming linear
            relative motion between samples (m).
        min_m: the smallest distance (m), inf if the two never flew together.
        at_s: when it happened (s), None if never together.
    """

    a: str
    b: str
    t: np.ndarray
    distance_m: np.ndarray
    interval_min_m: np.ndarray
    min_m: float
    at_s: float | None

    def los_events(self, threshold_m: float) -> int:
        """Number of separate intervals during which the distance is below threshold_m."""
        if self.t.size == 0:
            return 0
        below = self.interval_min_m < threshold_m if self.t.size > 1 else self.distance_m < threshold_m
        below = np.asarray(below, dtype=bool)
        if below.size == 0:
            return 0
        return int(below[0]) + int(np.count_nonzero(below[1:] & ~below[:-1]))


def _key(t: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(t, dtype=float) * 1e6).astype(np.int64)


def pair_separation(a: str, t_a: np.ndarray, pos_a: np.ndarray,
                    b: str, t_b: np.ndarray, pos_b: np.ndarray) -> PairSeparation:
    """Separation of two tracks sampled on a common clock.

    Args:
        t_a, t_b: (Ta,), (Tb,) sample times (s) on one clock (samples are matched to 1 us).
        pos_a, pos_b: (Ta, 3), (Tb, 3) ENU positions (m).
    """
    _, ia, ib = np.intersect1d(_key(t_a), _key(t_b), assume_unique=True, return_indices=True)
    t = np.asarray(t_a, dtype=float)[ia]
    if t.size == 0:
        empty = np.zeros(0)
        return PairSeparation(a, b, empty, empty, empty, float("inf"), None)
    rel = np.asarray(pos_a, dtype=float)[ia] - np.asarray(pos_b, dtype=float)[ib]
    dist = np.linalg.norm(rel, axis=1)
    if t.size > 1:
        interval, tau = closest_approach(rel)
        k = int(np.argmin(interval))
        min_m = float(interval[k])
        at = float(t[k] + tau[k] * (t[k + 1] - t[k]))
    else:
        interval = np.zeros(0)
        min_m, at = float(dist[0]), float(t[0])
    return PairSeparation(a, b, t, dist, interval, min_m, at)


def all_pairs(tracks: dict[str, dict[str, np.ndarray]]) -> list[PairSeparation]:
    """Separation of every pair (sorted ids) of tracks given as {id: {"t": (T,), "pos": (T, 3)}}."""
    ids = sorted(tracks)
    out = []
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            out.append(pair_separation(a, tracks[a]["t"], tracks[a]["pos"], b, tracks[b]["t"], tracks[b]["pos"]))
    return out


def status_of(failed: bool, infeasible: bool, los_events: int) -> RunStatus:
    """The run status by the documented precedence: failed, infeasible, los, ok."""
    if failed:
        return "failed"
    if infeasible:
        return "infeasible"
    if los_events > 0:
        return "los"
    return "ok"


def _ms_stats(samples_ms: Iterable[float], keys: tuple[str, ...]) -> dict[str, float | None]:
    x = np.asarray(list(samples_ms), dtype=float)
    if x.size == 0:
        return {k: None for k in keys}
    values = {"p50_ms": np.percentile(x, 50), "p95_ms": np.percentile(x, 95), "max_ms": x.max()}
    return {k: round(float(values[k]), 3) for k in keys}


def _pair_metrics(p: PairSeparation) -> PairMetrics:
    return PairMetrics(p.a, p.b, round(p.min_m, 3) if np.isfinite(p.min_m) else None,
                       round(p.at_s, 3) if p.at_s is not None else None)


def _uav_metrics(u: Uav, arrival_s: float | None) -> UavMetrics:
    nominal = u.start_s + u.nominal_duration_s
    return UavMetrics(u.id, round(arrival_s, 3) if arrival_s is not None else None, round(nominal, 3),
                      round(arrival_s - nominal, 3) if arrival_s is not None else None, round(u.path_length_m, 3))


def build_metrics(*, scenario: Scenario, seed: int, resolver: ResolverName, avoidance: bool,
                  tracks: dict[str, dict[str, np.ndarray]], arrival_s: dict[str, float | None],
                  sim_time_s: float, wall_time_s: float, error: str | None = None,
                  infeasible: bool = False, planner_calls: int = 0, planner_budget_reached: int = 0,
                  replans: int = 0,
                  planner_ms: Iterable[float] = (), predictor_ms: Iterable[float] = (),
                  rrd: str | None = None, particles: int | None = None, loop: LoopStats | None = None,
                  settings: RunSettings | None = None) -> RunMetrics:
    """The metrics record of one flown run (see interfaces.md).

    Args:
        tracks: truth per UAV id ({"t": (T,), "pos": (T, 3)}, s and ENU m).
        arrival_s: arrival time per UAV id (s), None if not arrived.
        sim_time_s, wall_time_s: simulated and wall-clock duration (s).
        error: why the run could not finish (status "failed"), None if it did.
        infeasible: the planner gave up on an imminent collision (status "infeasible").
        planner_ms, predictor_ms: wall time of each planner call / prediction (ms).
        planner_budget_reached: planner calls that reached their time budget (max_time_s).
        particles, loop, settings: the closed loop's extension keys (None: not written).
    """
    threshold = scenario.separation.minimum_m
    pairs = all_pairs(tracks)
    los = sum(p.los_events(threshold) for p in pairs)
    finite = [p.min_m for p in pairs if np.isfinite(p.min_m)]
    return RunMetrics(
        scenario=scenario.name, seed=int(seed), resolver=resolver, avoidance=bool(avoidance),
        status=status_of(error is not None, infeasible, los), error=error,
        sim_time_s=round(float(sim_time_s), 6), wall_time_s=round(float(wall_time_s), 3),
        minimum_separation_m=threshold, min_separation_m=round(min(finite), 3) if finite else None,
        los_events=int(los), pairs=tuple(_pair_metrics(p) for p in pairs),
        planner=PlannerStats(int(planner_calls), int(replans), **_ms_stats(planner_ms, ("p50_ms", "p95_ms", "max_ms")),
                             budget_reached=int(planner_budget_reached)),
        predictor=PredictorStats(**_ms_stats(predictor_ms, ("p50_ms", "p95_ms"))),
        uavs=tuple(_uav_metrics(u, arrival_s.get(u.id)) for u in scenario.uavs),
        rrd=rrd, particles=particles, loop=loop, settings=settings)


def failed_record(scenario: Scenario, seed: int, resolver: ResolverName, error: str,
                  wall_time_s: float | None, particles: int, settings: RunSettings | None) -> RunMetrics:
    """The record of a run that produced no metrics (it raised, died or timed out).

    Keeps every key of interfaces.md: unknown values are null, counts are 0; avoidance is on
    unless the resolver is "none".
    """
    return RunMetrics(
        scenario=scenario.name, seed=int(seed), resolver=resolver, avoidance=resolver != "none",
        status="failed", error=error, sim_time_s=None,
        wall_time_s=None if wall_time_s is None else round(float(wall_time_s), 3),
        minimum_separation_m=scenario.separation.minimum_m, min_separation_m=None, los_events=0, pairs=(),
        planner=PlannerStats(), predictor=PredictorStats(),
        uavs=tuple(_uav_metrics(u, None) for u in scenario.uavs), rrd=None, particles=int(particles),
        settings=settings)
