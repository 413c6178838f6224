"""A vehicle's passage of a zone, a pair's range or a piece (`Passage`), and how the problem reads
the detector's visits as passages (`Passages`): the nearest knots of a planned vehicle, the fixed
times of the others, and an open exit where the horizon cut a visit and the pair is read strictly
(PlannerConfig.truncated; plan/problem.py's module docstring says when and why).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from testbed.config import Truncation
from testbed.plan.pieces import PairGeometry, range_bounds
from testbed.plan.tolerances import KNOT_EPS_M
from testbed.plan.types import Detection, VehicleState, ZoneVisit
from testbed.plan.windows import joint_extra_s, time_widths


@dataclass(frozen=True)
class Passage:
    """One vehicle's passage of a zone: knot indices for a cooperative vehicle, fixed times otherwise.

    Times are relative to the problem's t_now (s). For cooperative vehicles t_in/t_out are NaN.
    open_exit: the vehicle's predicted cell sequence ends inside the zone before its path ends,
    so the zone's true exit lies beyond the horizon, and the pair is read strictly
    (`Passages.strict`): such a vehicle can only pass the zone last.
    w_in_s, w_out_s: the along-track spread at the range's entry and exit in time, at the
    vehicle's mean predicted ground speed (s, windows.time_widths; 0 without along spread): what
    `order_extra_s` reads.
    """

    vehicle: str
    cooperative: bool
    k_in: int = -1
    k_out: int = -1
    t_in: float = math.nan
    t_out: float = math.nan
    open_exit: bool = False
    w_in_s: float = 0.0
    w_out_s: float = 0.0


def order_extra_s(first: Passage, second: Passage) -> float:
    """What a pair adds to the margin (s, >= 0) when `first` leaves before `second` enters: the
    joint spread's share beyond the two widths (windows.joint_extra_s of first's exit width and
    second's entry width)."""
    return float(joint_extra_s(first.w_out_s, second.w_in_s))


class Passages:
    """Reads zone visits as passages of the problem (knots of the planned vehicles, fixed times of
    the others), with the truncated rule of `problem.build_problem`.

    models: the problem's SegmentModel per planned vehicle (only its knots `s`, m, are read; the
    class lives in problem.py, above this module)."""

    def __init__(self, detection: Detection, states: dict[str, VehicleState], models: dict,
                 is_coop: dict[str, bool], t_now: float, truncated: Truncation):
        self.detection = detection
        self.states = states
        self.models = models
        self.is_coop = is_coop
        self.t_now = t_now
        self.truncated = truncated

    def strict(self, geom: PairGeometry | None) -> bool:
        """Whether a pair of this geometry (None: unknown) reads a cut visit as an open exit."""
        if self.truncated == "head_on":
            return geom is None or geom.direction == "opposite"
        return self.truncated == "strict"

    def open_exit(self, v: ZoneVisit) -> bool:
        """Whether the visit's exit lies beyond the horizon (its cell sequence ends inside it
        before the vehicle's path ends)."""
        seq = self.detection.sequences.get(v.vehicle)
        if seq is None or v.k_last < len(seq.cells) - 1:
            return False
        st = self.states.get(v.vehicle)
        path_end = st.path_m if st is not None else math.inf
        return float(seq.s_out[-1]) < path_end - KNOT_EPS_M

    def of(self, v: ZoneVisit, strict: bool) -> Passage | None:
        """The passage of a visit, None when it is behind the vehicle; strict: a cut visit's
        exit is open (`strict`)."""
        return self._passage(v.vehicle, v.s_in, v.s_out, v.t_in, v.t_out, lambda: strict and self.open_exit(v),
                             self._widths(v.vehicle, v.k_first, v.k_last))

    def piece(self, vehicle: str, k0: int, k1: int, strict: bool) -> Passage | None:
        """The passage of the cells k0..k1 of the vehicle's sequence (a piece of a pair,
        `pieces.range_bounds`), None when it is behind the vehicle. A piece cut by the horizon
        reads the sequence's end as its exit unless `strict` (problem.py's module docstring:
        pairs cut by the horizon)."""
        s_in, s_out, t_in, t_out = range_bounds(self.detection.sequences[vehicle], k0, k1)
        zv = ZoneVisit(vehicle, k0, k1, t_in, t_out, s_in, s_out)
        return self._passage(vehicle, s_in, s_out, t_in, t_out, lambda: strict and self.open_exit(zv),
                             self._widths(vehicle, k0, k1))

    def _widths(self, vehicle: str, k0: int, k1: int) -> tuple[float, float]:
        """(w_in, w_out) (s) of the vehicle's cells k0..k1 (windows.time_widths); zeros for a
        visit without a cell sequence (a zone built by hand)."""
        seq = self.detection.sequences.get(vehicle)
        if seq is None:
            return 0.0, 0.0
        w_in, w_out = time_widths(seq, np.array([k0]), np.array([k1]))
        return float(w_in[0]), float(w_out[0])

    def _passage(self, vehicle: str, s_in: float, s_out: float, t_in: float, t_out: float,
                 open_exit, widths: tuple[float, float]) -> Passage | None:
        """The passage of the range [s_in, s_out] (m) / [t_in, t_out] (s, absolute): its nearest
        knots for a planned vehicle (the range's bounds are breakpoints, so knots), the times
        relative to t_now for the others; None when it is behind the vehicle. open_exit: a
        callable giving the Passage's flag; widths: (w_in_s, w_out_s)."""
        if self.is_coop[vehicle]:
            m = self.models.get(vehicle)
            if m is None or s_out <= m.s[0]:
                return None
            k_in = int(np.argmin(np.abs(m.s - max(s_in, m.s[0]))))
            k_out = int(np.argmin(np.abs(m.s - min(s_out, m.s[-1]))))
            return Passage(vehicle, True, k_in=k_in, k_out=max(k_out, k_in), open_exit=open_exit(),
                           w_in_s=widths[0], w_out_s=widths[1])
        if t_out <= self.t_now:
            return None
        return Passage(vehicle, False, t_in=float(t_in - self.t_now), t_out=float(t_out - self.t_now),
                       open_exit=open_exit(), w_in_s=widths[0], w_out_s=widths[1])
