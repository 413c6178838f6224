"""The typed metrics record of one run and the settings that made it.

`RunMetrics.to_dict()` is the one place where the metrics file format of interfaces.md ("Run
metrics") is written: its keys, their order and their nesting. The values are stored already
rounded (metrics.py builds them); `to_dict` only arranges them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from typing import Any

from testbed import __version__
from testbed.config import PlanStatus, ResolverName, RunStatus, choices

RUN_STATUSES = choices(RunStatus)

REQUIRED_KEYS = ("scenario", "seed", "resolver", "avoidance", "status", "error", "sim_time_s", "wall_time_s",
                 "minimum_separation_m", "min_separation_m", "los_events", "pairs", "planner", "predictor",
                 "uavs", "rrd")
"""The keys every run's metrics file has (interfaces.md), failed runs included."""


@dataclass(frozen=True)
class PairMetrics:
    """Closest approach of one pair of UAVs (m, s; None if the two never flew together)."""

    a: str
    b: str
    min_separation_m: float | None
    at_s: float | None

    def to_dict(self) -> dict[str, Any]:
        return {"a": self.a, "b": self.b, "min_separation_m": self.min_separation_m, "at_s": self.at_s}


@dataclass(frozen=True)
class UavMetrics:
    """Arrival of one UAV: actual and nominal arrival times and the delay (s), path length (m)."""

    id: str
    arrival_s: float | None
    nominal_arrival_s: float
    delay_s: float | None
    path_m: float

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "arrival_s": self.arrival_s, "nominal_arrival_s": self.nominal_arrival_s,
                "delay_s": self.delay_s, "path_m": self.path_m}


@dataclass(frozen=True)
class PlannerStats:
    """Planner calls, the replans among them, the wall time per call (ms; None: no call), and the
    calls that reached their time budget ([planner] max_time_s; PlanResult.budget_phase)."""

    calls: int = 0
    replans: int = 0
    p50_ms: float | None = None
    p95_ms: float | None = None
    max_ms: float | None = None
    budget_reached: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"calls": self.calls, "replans": self.replans, "p50_ms": self.p50_ms, "p95_ms": self.p95_ms,
                "max_ms": self.max_ms, "budget_reached": self.budget_reached}


@dataclass(frozen=True)
class PredictorStats:
    """Wall time of one prediction of all UAVs to the horizon (ms; None: no prediction)."""

    p50_ms: float | None = None
    p95_ms: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"p50_ms": self.p50_ms, "p95_ms": self.p95_ms}


@dataclass(frozen=True)
class PlanEvent:
    """One planner call: when (s) and its answer."""

    t_s: float
    status: PlanStatus

    def to_dict(self) -> dict[str, Any]:
        return {"t_s": self.t_s, "status": self.status}


@dataclass(frozen=True)
class LoopStats:
    """The closed loop's extension keys (interfaces.md, "(extension) `testbed run` also writes").

    Attributes:
        infeasible_periods: planning periods whose answer was infeasible.
        first_collision_predicted_s: when a collision was first predicted (s), None if never.
        plan_events: every planner call, in time order.
        phase_wall_s: wall time per part of the loop (s), as (phase, seconds) in the loop's order.
        best_effort_periods: infeasible periods that flew a plan found on narrower spreads
            (testbed/run/best_effort.py) instead of the planner's fallback.
        confirm_replans: periods that flew the planner's second answer, made on the prediction
            under its first one (testbed/run/confirm.py).
        reserve_periods: periods that flew a plan found in the UAVs' whole speed ranges after
            an "infeasible" answer in the planning band for an imminent collision
            (testbed/run/reserve.py).
        tightened_periods: periods without a predicted collision that flew a tighter plan made
            on the current spreads (testbed/run/improve.py); tightening_calls: the planner
            calls made for that (not counted in plan_events or planner.calls, which are the
            periods with a predicted collision).
    """

    infeasible_periods: int
    first_collision_predicted_s: float | None
    plan_events: tuple[PlanEvent, ...]
    phase_wall_s: tuple[tuple[str, float], ...]
    best_effort_periods: int = 0
    confirm_replans: int = 0
    reserve_periods: int = 0
    tightened_periods: int = 0
    tightening_calls: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"infeasible_periods": self.infeasible_periods,
                "best_effort_periods": self.best_effort_periods,
                "confirm_replans": self.confirm_replans,
                "reserve_periods": self.reserve_periods,
                "tightened_periods": self.tightened_periods,
                "tightening_calls": self.tightening_calls,
                "first_collision_predicted_s": self.first_collision_predicted_s,
                "plan_events": [e.to_dict() for e in self.plan_events],
                "phase_wall_s": dict(self.phase_wall_s)}


def scenario_sha256(scenario: Any) -> str:
    """SHA-256 (hex) of a validated scenario's content, every default filled in, its path left out.

    Two scenarios that fly alike hash alike wherever their files are (a comment or the key order
    does not count); any changed value, or a changed default of the testbed, changes the hash.
    """
    content = dataclasses.asdict(scenario)
    content.pop("source", None)
    text = json.dumps(content, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class RunSettings:
    """What made a run: a resumed batch re-runs a run whose recorded settings differ from these.

    Attributes:
        scenario_sha256: `scenario_sha256` of the scenario flown.
        seed: the run's seed.
        resolver: the resolver flown ("none" when avoidance was off).
        particles: particles per UAV.
        rrd: whether a Rerun recording was written.
        testbed_version: `testbed.__version__` of the code that flew it.
    """

    scenario_sha256: str
    seed: int
    resolver: ResolverName
    particles: int
    rrd: bool
    testbed_version: str

    @classmethod
    def of(cls, scenario: Any, seed: int, resolver: ResolverName, particles: int, rrd: bool,
           digest: str | None = None) -> "RunSettings":
        """The settings of a run of `scenario` (`digest`: its `scenario_sha256` if known)."""
        return cls(digest or scenario_sha256(scenario), int(seed), resolver, int(particles), bool(rrd),
                   __version__)

    def to_dict(self) -> dict[str, Any]:
        return {"scenario_sha256": self.scenario_sha256, "seed": self.seed, "resolver": self.resolver,
                "particles": self.particles, "rrd": self.rrd, "testbed_version": self.testbed_version}


@dataclass(frozen=True)
class RunMetrics:
    """The metrics of one run (interfaces.md, "Run metrics"); `to_dict()` is the file's content.

    `particles`, `loop` and `settings` are written only when set: `testbed fly` has none of them,
    a batch's record of a run that produced nothing has `particles` and `settings`.
    """

    scenario: str
    seed: int
    resolver: ResolverName
    avoidance: bool
    status: RunStatus
    error: str | None
    sim_time_s: float | None
    wall_time_s: float | None
    minimum_separation_m: float
    min_separation_m: float | None
    los_events: int
    pairs: tuple[PairMetrics, ...]
    planner: PlannerStats
    predictor: PredictorStats
    uavs: tuple[UavMetrics, ...]
    rrd: str | None
    particles: int | None = None
    loop: LoopStats | None = None
    settings: RunSettings | None = None

    def to_dict(self) -> dict[str, Any]:
        """The metrics dict, keys in the documented order (what the JSON file holds)."""
        out: dict[str, Any] = {
            "scenario": self.scenario, "seed": self.seed, "resolver": self.resolver,
            "avoidance": self.avoidance, "status": self.status, "error": self.error,
            "sim_time_s": self.sim_time_s, "wall_time_s": self.wall_time_s,
            "minimum_separation_m": self.minimum_separation_m, "min_separation_m": self.min_separation_m,
            "los_events": self.los_events,
            "pairs": [p.to_dict() for p in self.pairs],
            "planner": self.planner.to_dict(),
            "predictor": self.predictor.to_dict(),
            "uavs": [u.to_dict() for u in self.uavs],
            "rrd": self.rrd,
        }
        if self.particles is not None:
            out["particles"] = self.particles
        if self.loop is not None:
            out.update(self.loop.to_dict())
        if self.settings is not None:
            out["settings"] = self.settings.to_dict()
        return out


def metrics_problem(data: Any) -> str | None:
    """What makes `data` (a parsed metrics file) not a complete run record, or None if it is one.

    Checks the shape only: a JSON object with every key of REQUIRED_KEYS and a known status.
    """
    if not isinstance(data, dict):
        return f"not a JSON object but {type(data).__name__}"
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        return f"no {', '.join(missing)}"
    if data["status"] not in RUN_STATUSES:
        return f"status {data['status']!r} is not one of {', '.join(RUN_STATUSES)}"
    return None
