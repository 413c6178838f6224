"""The planner call's time budget (PlannerConfig.max_time_s) as a plain value passed down.

`planner.plan` starts one `Deadline` per call on a monotonic clock (time.monotonic unless a test
passes another, e.g. a fake clock that advances per reading, which makes a budget test
deterministic); every phase of the call reads it where its work can grow with the problem
(per vehicle, per zone, per tree node, per yield, per sweep of the fixed point) and raises
`BudgetReached`, naming itself, once it has passed. The resolver then returns the best answer it
has found so far (plan/paper.py, plan/resolvers.py; docs/planner.md "Budget").

The phases share the budget: the search stops at SEARCH_SHARE of it and the QP at QP_SHARE, so
that the verification and the fallback of an infeasible answer still have time before the end.
Nothing here is global: the clock is a value of the Deadline, and a Deadline that never expires
(`Deadline.never()`) reads no clock at all.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

Clock = Callable[[], float]
"""A monotonic clock: seconds, any origin."""

BudgetPhase = Literal["problem", "keep", "search", "qp", "verify", "fallback"]
"""Where a planner call reached its time budget: building the problem, checking the plan being
flown, the search tree, the QP (its build or OSQP's own time limit), the exact verification of a
candidate, the fallback of an infeasible answer (PlanResult.budget_phase)."""

SEARCH_SHARE = 0.5
"""The search tree stops at this fraction of the budget."""
QP_SHARE = 0.8
"""The QP (build and OSQP solve) stops at this fraction of the budget; verification and the
fallback may use the rest."""


class BudgetReached(Exception):
    """The call's time budget has passed during `phase` (a BudgetPhase)."""

    def __init__(self, phase: BudgetPhase, budget_s: float):
        super().__init__(f"time budget reached in {phase} (max_time_s = {budget_s:g} s)")
        self.phase: BudgetPhase = phase
        self.budget_s = budget_s


def _never() -> float:
    return 0.0


@dataclass(frozen=True)
class Deadline:
    """When a planner call's budget (or one phase's share of it) ends, on which clock.

    Attributes:
        clock: the monotonic clock it is read on (s).
        start_s: the clock's reading when the call started (s).
        budget_s: the whole call's budget (s; inf: never expires).
        end_s: when this deadline passes (s): start_s + budget_s, or earlier for a phase's share.
        phase: the phase that reads it, named by BudgetReached.
    """

    clock: Clock
    start_s: float
    budget_s: float
    end_s: float
    phase: BudgetPhase = "problem"

    @classmethod
    def after(cls, budget_s: float, clock: Clock = time.monotonic) -> "Deadline":
        """A deadline budget_s (s) from now on `clock` (phase "problem", the first)."""
        if math.isinf(budget_s):
            return cls.never()
        t = clock()
        return cls(clock, t, float(budget_s), t + float(budget_s))

    @classmethod
    def never(cls) -> "Deadline":
        """A deadline that never passes (and reads no clock)."""
        return cls(_never, 0.0, math.inf, math.inf)

    def for_phase(self, phase: BudgetPhase, share: float = 1.0) -> "Deadline":
        """The deadline of `phase`: at `share` of the call's budget, never later than this one."""
        end = self.end_s if math.isinf(self.end_s) else min(self.end_s, self.start_s + share * self.budget_s)
        return Deadline(self.clock, self.start_s, self.budget_s, end, phase)

    def remaining_s(self) -> float:
        """Seconds left (0 once passed; inf for `never`)."""
        if math.isinf(self.end_s):
            return math.inf
        return max(self.end_s - self.clock(), 0.0)

    def left_s(self) -> float:
        """Seconds left (inf for `never`).

        Raises:
            BudgetReached: none are left.
        """
        left = self.remaining_s()
        if left <= 0.0:
            raise BudgetReached(self.phase, self.budget_s)
        return left

    def passed(self) -> bool:
        """Whether the deadline has passed."""
        return not math.isinf(self.end_s) and self.clock() >= self.end_s

    def check(self) -> None:
        """Raise BudgetReached(self.phase) when the deadline has passed.

        Raises:
            BudgetReached: the deadline has passed.
        """
        if self.passed():
            raise BudgetReached(self.phase, self.budget_s)
