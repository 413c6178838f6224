"""Separation, losses of separation, arrivals and timings -> the run's metrics dict.

The metrics file format is the contract of `interfaces.md` ("Run metrics").
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from testbed.geometry import closest_approach

STATUS_PRECEDENCE = ("failed", "infeasible", "los", "ok")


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


def status_of(failed: bool, infeasible: bool, los_events: int) -> str:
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


def build_metrics(*, scenario, seed: int, resolver: str, avoidance: bool,
                  tracks: dict[str, dict[str, np.ndarray]], arrival_s: dict[str, float | None],
                  sim_time_s: float, wall_time_s: float, error: str | None = None,
                  infeasible: bool = False, planner_calls: int = 0, replans: int = 0,
                  planner_ms: Iterable[float] = (), predictor_ms: Iterable[float] = (),
                  rrd: str | None = None, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Assemble the metrics dict of one run (see interfaces.md)."""
    threshold = scenario.separation.minimum_m
    pairs = all_pairs(tracks)
    los = sum(p.los_events(threshold) for p in pairs)
    finite = [p.min_m for p in pairs if np.isfinite(p.min_m)]
    metrics: dict[str, Any] = {
        "scenario": scenario.name,
        "seed": int(seed),
        "resolver": resolver,
        "avoidance": bool(avoidance),
        "status": status_of(error is not None, infeasible, los),
        "error": error,
        "sim_time_s": round(float(sim_time_s), 6),
        "wall_time_s": round(float(wall_time_s), 3),
        "minimum_separation_m": threshold,
        "min_separation_m": round(min(finite), 3) if finite else None,
        "los_events": int(los),
        "pairs": [{"a": p.a, "b": p.b,
                   "min_separation_m": round(p.min_m, 3) if np.isfinite(p.min_m) else None,
                   "at_s": round(p.at_s, 3) if p.at_s is not None else None} for p in pairs],
        "planner": {"calls": int(planner_calls), "replans": int(replans),
                    **_ms_stats(planner_ms, ("p50_ms", "p95_ms", "max_ms"))},
        "predictor": _ms_stats(predictor_ms, ("p50_ms", "p95_ms")),
        "uavs": [],
        "rrd": rrd,
    }
    for u in scenario.uavs:
        arr = arrival_s.get(u.id)
        nominal = u.start_s + u.nominal_duration_s
        metrics["uavs"].append({
            "id": u.id,
            "arrival_s": round(arr, 3) if arr is not None else None,
            "nominal_arrival_s": round(nominal, 3),
            "delay_s": round(arr - nominal, 3) if arr is not None else None,
            "path_m": round(u.path_length_m, 3),
        })
    if extra:
        metrics.update(extra)
    return metrics


def write_json_atomic(path: str | Path, data: dict[str, Any]) -> Path:
    """Write JSON to `path` atomically (a temporary file in the same folder, then a rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=2, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
