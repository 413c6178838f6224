"""The data that flows from the predictor to the detector and from the detector to the planner.

These dataclasses are the contract between the detector, the planner and `run/loop.py` (the
predictor's output, Trajectory, lives below both in testbed/contracts.py): extend them with
new fields (with defaults), do not rename or remove fields. Times are absolute simulation
seconds, positions ENU metres, along-path distances metres from the path's first waypoint.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from testbed.config import PlanStatus, ResolverName
from testbed.contracts import Trajectory
from testbed.plan.deadline import BudgetPhase
from testbed.profile import SpeedProfile

__all__ = ["Trajectory", "CellSequence", "ZoneVisit", "ConflictZone", "Collision", "Detection", "VehicleState",
           "PlanResult"]


@dataclass(frozen=True)
class CellSequence:
    """A trajectory as the sequence of grid cells it crosses (K cells, in order).

    Attributes:
        vehicle: the UAV id.
        cells: (K, 3) int grid indices (i_east, j_north, k_up).
        t_in, t_out: (K,) predicted entry and exit times (s).
        s_in, s_out: (K,) along-path distance at entry and exit (m).
        length_m: (K,) path length inside the cell (m).
        stay_min, stay_max: (K,) stay times at v_max and at v_min (s).
        along_in, along_out: (K,) the vehicle's along-track spread (m) at each cell's entry and
            exit time (spread mode "time", Trajectory.along_m), or None: ranges of cells are
            then read without widening (plan/windows.py).
        box_lo, box_hi: (K, 3) float64 corners (in cells: m / cell_m) of the box the neighbour
            test measures each cell by: the bounding box of the mean's path inside the cell
            (`[separation] boxes = "path"`, grid.traverse), or None: the whole cube
            [cells, cells + 1] (the draft's, "cells"). Read them through `boxes`.
    """

    vehicle: str
    cells: np.ndarray
    t_in: np.ndarray
    t_out: np.ndarray
    s_in: np.ndarray
    s_out: np.ndarray
    length_m: np.ndarray
    stay_min: np.ndarray
    stay_max: np.ndarray
    along_in: np.ndarray | None = None
    along_out: np.ndarray | None = None
    box_lo: np.ndarray | None = None
    box_hi: np.ndarray | None = None

    @cached_property
    def boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi): (K, 3) float64 corners (cells) of each cell's box for the neighbour test
        (grid.box_gap2): box_lo and box_hi, or the whole cubes when they are None."""
        if self.box_lo is not None and self.box_hi is not None:
            return self.box_lo, self.box_hi
        lo = np.asarray(self.cells, dtype=float)
        return lo, lo + 1.0

    @cached_property
    def time_knots(self) -> tuple[np.ndarray, np.ndarray, float | None]:
        """(sb, tb, slope): the cells' boundaries as (K+1,) along-path distances (m) and times
        (s) of the mean, and the last positive ground slowness dt / ds (s/m) between two of them,
        None when the mean never moves; what `windows.time_at` reads, computed once per sequence
        (the planner reads thousands of ranges of the same sequences per call)."""
        sb = np.append(self.s_in, self.s_out[-1:]).astype(float)
        tb = np.append(self.t_in, self.t_out[-1:]).astype(float)
        ds, dt = np.diff(sb), np.diff(tb)
        moving = np.flatnonzero((ds > 0) & (dt > 0))
        slope = None
        if moving.size:
            j = int(moving[-1])
            slope = float(dt[j] / ds[j])
        return sb, tb, slope


@dataclass(frozen=True)
class ZoneVisit:
    """One vehicle's passage through a conflict zone.

    Attributes:
        vehicle: the UAV id.
        k_first, k_last: first and last index (inclusive) into that vehicle's CellSequence.
        t_in, t_out: predicted entry and exit times of the zone (s).
        s_in, s_out: along-path distance at zone entry and exit (m).
    """

    vehicle: str
    k_first: int
    k_last: int
    t_in: float
    t_out: float
    s_in: float
    s_out: float


@dataclass(frozen=True)
class ConflictZone:
    """A set of consecutive cells of two or more vehicles that are in conflict.

    Attributes:
        zone_id: index of the zone in its Detection.
        visits: one ZoneVisit per vehicle, sorted by vehicle id.
        cells: (C, 3) int grid indices of every cell of the zone (all vehicles).
        arrival_mean_s, arrival_std_s: mean and standard deviation of the vehicles' predicted
            arrival (entry) times: mu_i and sigma_i of the draft's eq. 10.
        sigma_req_cells: the required separation used for this zone (cells).
        collision: True when two vehicles' occupancy times of the zone overlap (with `pairs`:
            two vehicles of a pair, over their `pair_visits`).
        pairs: the pairs of vehicle ids (a < b, sorted) whose cells conflict directly inside this
            zone. Empty (the default, for zones built by hand): every pair of the zone counts as
            conflicting, each with its whole visit.
        pair_visits: aligned with `pairs`: (visit of a, visit of b), each vehicle's part of the
            zone that holds its conflicts with the other (a sub-range of its entry in `visits`).
            Empty: the entries of `visits` are used.
    """

    zone_id: int
    visits: tuple[ZoneVisit, ...]
    cells: np.ndarray
    arrival_mean_s: float
    arrival_std_s: float
    sigma_req_cells: float
    collision: bool
    pairs: tuple[tuple[str, str], ...] = ()
    pair_visits: tuple[tuple[ZoneVisit, ZoneVisit], ...] = ()

    @property
    def vehicles(self) -> tuple[str, ...]:
        return tuple(v.vehicle for v in self.visits)

    def visit(self, vehicle: str) -> ZoneVisit:
        for v in self.visits:
            if v.vehicle == vehicle:
                return v
        raise KeyError(vehicle)


@dataclass(frozen=True)
class Collision:
    """Two vehicles predicted inside the same conflict zone at the same time."""

    zone_id: int
    a: str
    b: str
    t_start: float
    t_end: float


@dataclass(frozen=True)
class Detection:
    """The detector's answer for one planning period.

    Attributes:
        sequences: cell sequence per vehicle id.
        zones: every conflict zone (with or without collision).
        collisions: the pairs that collide, per zone.
        roles: per vehicle id one of "direct", "indirect", "noncooperative", "free".
    """

    sequences: dict[str, CellSequence]
    zones: tuple[ConflictZone, ...]
    collisions: tuple[Collision, ...]
    roles: dict[str, str] = field(default_factory=dict)

    @property
    def has_collision(self) -> bool:
        return len(self.collisions) > 0


@dataclass(frozen=True)
class VehicleState:
    """What the planner knows of one vehicle now.

    Attributes:
        vehicle: the UAV id.
        s_m: current along-path distance (m).
        v_mps: current airspeed (m/s).
        v_min, v_max: airspeed limits (m/s); a_max: acceleration limit (m/s^2).
        v_ref: nominal (planned) airspeed (m/s): the QP's reference profile.
        path_m: total path length (m).
        cooperative: False for a mobile obstacle.
        wind_along_mps: the mean wind's component along the path (m/s), so that the
            ground speed is airspeed + wind_along_mps.
    """

    vehicle: str
    s_m: float
    v_mps: float
    v_min: float
    v_max: float
    a_max: float
    v_ref: float
    path_m: float
    cooperative: bool = True
    wind_along_mps: float = 0.0


@dataclass(frozen=True)
class PlanResult:
    """The planner's answer (built with keyword arguments).

    Attributes:
        status: "clear" (no collision to resolve), "ok" (resolved and verified),
            "infeasible" (no speed profile found within the limits and the budget),
            "unresolved" (resolver "none" only: a collision stands and nothing was done);
            testbed.config.PlanStatus.
        profiles: speed profile per cooperative vehicle id (on "infeasible": the fallback).
        orders: arrival order per zone id (vehicle ids, first to last).
        cost: the QP's cost J = sum (t - t_ref)^2 (s^2), NaN when not solved.
        message: one human line; on "infeasible" it names the zone and the vehicles.
        nodes: search-tree nodes explored.
        resolver: the resolver's name.
        budget_phase: None when the call finished within its time budget (PlannerConfig.max_time_s);
            else the phase in which it reached it (plan/deadline.py BudgetPhase), and the answer
            is the best one found until then (the message says so; "ok" only when verified).
        orders_verified: whether the profiles fly `orders` with the margin, checked (an "ok"
            answer; an "infeasible" one that resolved the zones other than the unorderable
            ones); False for the fallback's orders, which are only the arrival orders it aimed at.
        left_out: on "infeasible", when the only pairs left unordered are head-on pairs on a shared
            segment that no order fits (paper._resolve_partial): those pairs (a, b); every other
            pair of every zone is ordered and verified. Empty otherwise.
    """

    status: PlanStatus
    profiles: dict[str, SpeedProfile]
    orders: dict[int, tuple[str, ...]] = field(default_factory=dict)
    cost: float = float("nan")
    message: str = ""
    nodes: int = 0
    resolver: ResolverName = "paper"
    budget_phase: BudgetPhase | None = None
    orders_verified: bool = True
    left_out: tuple[tuple[str, str], ...] = ()
