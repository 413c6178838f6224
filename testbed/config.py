"""The typed, frozen settings of each component, with their defaults: the one source of defaults.

A scenario file's tables fill these (scenario/loader.py reads each key's default from here), and
the components receive them whole: `PlannerConfig` goes to `plan.planner.plan`, `PredictorConfig`
to the predictor, `SeparationConfig` to the detector. The choices a file may name are `Literal`
types; their values (`choices(...)`) are what the loader accepts. Units are SI (m, m/s, s).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Literal, get_args

Turbulence = Literal["none", "light", "moderate", "severe"]
SpreadMode = Literal["paper", "encounter", "time"]
BoxMode = Literal["path", "cells"]
"""What box the detector measures a cell by (SeparationConfig.boxes)."""
ResolverName = Literal["paper", "draft", "fcfs", "none"]
StayModel = Literal["exact", "chord_tangent"]
Truncation = Literal["head_on", "strict", "sequence_end"]
"""How the planner reads a zone visit cut by the prediction horizon (plan/problem.py)."""
Tracking = Literal["schedule", "speed"]
"""How a UAV flies its profile: "schedule" tracks the plan in time (testbed/schedule_tracking.py),
"speed" holds the profile's speed (the draft)."""
CrossTrack = Literal["gust", "hold"]
"""Where the predictor's cross-track spread comes from (PredictorConfig.cross_track)."""
PlanStatus = Literal["clear", "ok", "infeasible", "unresolved"]
"""A planner answer: "clear" (no collision), "ok" (resolved, verified), "infeasible" (no profile
within the limits and the budget; the fallback is flown), "unresolved" (the "none" resolver saw a
collision and, by design, did nothing)."""
RunStatus = Literal["ok", "los", "infeasible", "failed"]
"""A run's outcome, in precedence order failed > infeasible > los > ok (interfaces.md)."""

GUIDANCE_STEP_S = 0.2
"""The truth's guidance period (s): the loop's clock. GPS fixes and plans are taken at these steps,
so the scenario loader refuses a planning period that is not a whole multiple of it and a GPS
rate above its inverse. sim/fleet.py's DEFAULT_GUIDANCE_HZ is 1 / GUIDANCE_STEP_S (a test
checks that they agree)."""


def choices(literal: Any) -> tuple[str, ...]:
    """The values of a Literal type, in their written order."""
    return tuple(get_args(literal))


def default_of(cls: type, name: str) -> Any:
    """The declared default of field `name` of dataclass `cls`."""
    for f in fields(cls):
        if f.name == name:
            return f.default
    raise KeyError(name)


@dataclass(frozen=True)
class Origin:
    """Geodetic origin of the local east-north-up frame (degrees; ground height above sea, m)."""

    lat_deg: float = 37.41
    lon_deg: float = -6.00
    ground_m: float = 0.0


@dataclass(frozen=True)
class Environment:
    """Steady wind (east, north, up; m/s) and the Dryden turbulence level."""

    wind_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence: Turbulence = "none"


@dataclass(frozen=True)
class Sensors:
    """GPS-like measurement noise (one standard deviation) and rate."""

    gps_position_sigma_m: float = 2.0
    gps_velocity_sigma_mps: float = 0.3
    rate_hz: float = 1.0


@dataclass(frozen=True)
class PredictorConfig:
    """Particle predictor settings: particles per UAV, horizon (s), planning period (s), sample
    interval of the predicted trajectory (s), and where the cross-track spread comes from:
    "gust" (the default: the particles' isotropic gust, wide across the path) or "hold" (the
    airframe's measured cross-track hold in turbulence, `ModelParams.cross_hold_m`, with no gust
    across the heading: calibrated, docs/predictor.md; not the default because the planner's
    plans leaned on the wide spread, docs/monte_carlo.md)."""

    particles: int = 1000
    horizon_s: float = 30.0
    period_s: float = 1.0
    sample_s: float = 1.0
    cross_track: CrossTrack = "gust"


@dataclass(frozen=True)
class SeparationConfig:
    """Grid and separation settings.

    Attributes:
        cell_m: grid cell edge (m).
        safety_cells: sigma_safe (cells).
        minimum_m: true 3-D distance that must never be violated (m); a file that omits it gets
            safety_cells * cell_m (the loader computes it), this default is that product for the
            default cell and safety.
        spread: "paper" (one 3-D spread per vehicle and iteration, the draft), "encounter" (the
            3-D spread at the time of the encounter) or "time" (the default: the spread across
            the path at the encounter in space, the along-track spread as time windows,
            plan/windows.py; docs/detector.md).
        carry_s: each predicted trajectory is carried this far past the horizon along its plan
            (s), its along-track spread growing at its last rate (plan/carry.py), so that a zone
            just beyond the horizon is ordered now; 0 turns it off (the draft).
        boxes: what the neighbour test measures a cell by: "path" (the default: the bounding box
            of the predicted mean's path inside the cell, grid.traverse) or "cells" (the whole
            cube, the draft's). Both keep the detector's guarantee (docs/detector.md section 3);
            whole cubes add up to two cell diagonals to every pair's neighbourhood.
    """

    cell_m: float = 10.0
    safety_cells: float = 2.0
    minimum_m: float = 20.0
    spread: SpreadMode = "time"
    carry_s: float = 15.0
    boxes: BoxMode = "path"


@dataclass(frozen=True)
class PlannerConfig:
    """Planner settings, built once from the scenario and passed down whole.

    Attributes:
        resolver: "paper" (search tree + QP), "draft" (the same with the draft's choices), "fcfs" or
            "none" (plan/resolvers.py).
        margin_s: time margin of eq. 14 (s) between one vehicle's exit of a zone and the next
            one's entry; 0, as the draft's eq. 14 (the along-track uncertainty is in the time
            windows, docs/planner.md "Eq. 14 margin").
        max_nodes, max_time_s: the search budget (tree nodes, wall seconds).
        stay_model: the QP's stay-time model, "exact" or the draft's "chord_tangent" (plan/qp.py).
        keep: a plan being flown that still verifies is kept unchanged.
        partial: with zones that cannot be ordered, the others are still resolved.
        segments_per_interval: model segments between two breakpoints of a vehicle's path.
        cost_unit_m: the length of path whose stay time has unit weight in J (m).
        slack_rate: the tree and the QP keep an extra margin of this much per second to the
            encounter (s/s) above margin_s, which verification does not ask for (plan/problem.py).
        commit: the tree first tries the orders the plan being flown flies (paper.py); False: the
            draft's first orders, by estimated arrival at maximum speed.
        pieces: order pairs with long ranges (in-trail, merges, crossings) piece by piece
            (plan/pieces.py); False: one constraint over each pair's whole ranges (the draft).
        truncated: a zone visit cut by the prediction horizon: "strict" (its exit is unknown, the
            vehicle may only pass that zone last), "sequence_end" (the end of the predicted
            sequence counts as the exit) or "head_on" (strict for a pair flying a shared segment
            head-on, or of unknown geometry; the sequence's end for crossing and same-direction
            pairs), plan/problem.py.
        best_effort: after an "infeasible" answer the loop plans again on narrower spreads and
            flies what holds there (testbed/run/best_effort.py); False: the fallback (the draft).
        confirm: the loop predicts the UAVs under a new "ok" plan and plans again on that
            prediction, so that the plan flown is planned on the spreads it will have
            (testbed/run/confirm.py); False: the plan is flown as found (the draft).
        whole_range: after an "infeasible" answer for an imminent collision under schedule
            tracking, the loop plans once more in each UAV's whole speed range, the law's
            reserve used, and flies an "ok" answer there (testbed/run/reserve.py); False: never
            (the draft).
        improve: in a period with conflict zones but no collision, while a UAV of a zone flies
            off its nominal speed, the `paper` resolver plans again on the current (narrower)
            spreads and the loop flies a clearly cheaper plan, once confirmed on its own
            prediction (testbed/run/improve.py); False: the plan chosen at the first detection
            is flown to the end (the draft).
        tracking: "schedule" or "speed" (Tracking).
        tracking_gain_per_s: the schedule law's gain K (1/s): lag corrected with time constant 1/K.
        tracking_max_correction_mps: the limit of the law's correction |K (s_plan - s)| (m/s).
        tracking_reserve_mps: under schedule tracking the planner keeps this much of each speed
            limit (at most a quarter of the range) free for the law's corrections (m/s).
    """

    resolver: ResolverName = "paper"
    margin_s: float = 0.0
    max_nodes: int = 2000
    max_time_s: float = 2.0
    stay_model: StayModel = "exact"
    keep: bool = True
    partial: bool = True
    segments_per_interval: int = 8
    cost_unit_m: float = 10.0
    truncated: Truncation = "head_on"
    pieces: bool = True
    commit: bool = True
    slack_rate: float = 0.02
    best_effort: bool = True
    confirm: bool = True
    whole_range: bool = True
    improve: bool = True
    tracking: Tracking = "schedule"
    tracking_gain_per_s: float = 0.3
    tracking_max_correction_mps: float = 5.0
    tracking_reserve_mps: float = 1.5
