"""What the closed loop learns during a run (`LoopLog`): counts, timings, events, the planner's
answers, for the metrics (run/metrics.py) and the recording."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from testbed.plan.types import Detection

PHASES = ("truth", "filter", "prediction", "detection", "planning", "recording")
"""The parts of a run whose wall time is measured (metrics["phase_wall_s"])."""


@dataclass
class LoopLog:
    """What the loop learnt, for the metrics and the report."""

    predictor_ms: list[float] = field(default_factory=list)
    planner_ms: list[float] = field(default_factory=list)
    planner_calls: int = 0
    planner_budget_reached: int = 0
    replans: int = 0
    infeasible: bool = False
    infeasible_periods: int = 0
    best_effort_periods: int = 0
    confirm_replans: int = 0
    reserve_periods: int = 0
    tightening_calls: int = 0
    tightened_periods: int = 0
    first_collision_s: float | None = None
    events: list[tuple[float, str, str]] = field(default_factory=list)
    plan_statuses: list[tuple[float, str]] = field(default_factory=list)
    profile_changes: list[tuple[float, str]] = field(default_factory=list)
    """(t (s), UAV id) of every new profile sent to a UAV (its schedule restarts there)."""
    required_sep_m: dict[tuple[str, str], list[tuple[float, float]]] = field(default_factory=dict)
    phase_s: dict[str, float] = field(default_factory=lambda: dict.fromkeys(PHASES, 0.0))
    zone_snapshots: list[tuple[float, Detection]] = field(default_factory=list)

    def event(self, t: float, text: str, level: str = "INFO") -> None:
        self.events.append((t, text, level))

    def planning_clock(self) -> Callable[[], float]:
        """Start timing planning work: the function returned gives the wall seconds since, less
        the detection and prediction done meanwhile (what-if predictions count in their phases)."""
        c0, others = time.perf_counter(), self.phase_s["detection"] + self.phase_s["prediction"]
        return lambda: time.perf_counter() - c0 - (self.phase_s["detection"] + self.phase_s["prediction"] - others)
