"""The draft's method, the "paper" resolver: search tree over arrival orders (step A, search.py),
then the stay-time QP (step B, qp.py), every answer checked with the exact kinematics (verify.py).

Decisions (docs/planner.md): the QP is kept only when it is solved, its cost is not above the
tree's and it passes verification; otherwise the tree's schedule (fastest profiles of the chosen
orders) is returned if it passes, and "infeasible" (with the fallback, fallback.py) if nothing
passes.

Before planning, a plan being flown (`current`) that still passes `verify` on the new problem,
joined to each vehicle's current speed (verify.keep_current), is returned unchanged with status
"ok" (PlannerConfig.keep): the loop sees no replan when nothing that matters changed. A new plan
replaces it only when it costs clearly less (KEEP_GAIN_REL, KEEP_GAIN_ABS_S2). When some zones
have no order of their own (proved by the relaxation) but the others can be resolved, the answer
is "infeasible" with profiles that resolve (verified) all the others (`_resolve_partial`,
PlannerConfig.partial), instead of the fallback; in an unorderable zone with head-on pairs, every
pair but those is ordered (PlanResult.left_out names them when nothing else is left unordered).

Commitment (PlannerConfig.commit): when the plan being flown no longer verifies (the new
prediction moved its windows), the tree first tries the orders that plan flies (each zone's
vehicles by their entry times predicted under it, `flown_arrivals`), not the draft's estimated
arrivals at maximum speed; only when those fail does it reorder. Without it, near-equal orders
alternated from period to period in ring_4 (R2 R3 R1 R0, then R2 R0 R1 R3, ...), nobody slowed
in time for any of them, and by t = 9 s no order fitted.

The call's time budget (PlannerConfig.max_time_s, a plan/deadline.py Deadline): building the
problem, checking the plan being flown, the tree (up to deadline.SEARCH_SHARE of the budget), the
QP (up to deadline.QP_SHARE), the verification and the fallback each read it; when it passes, the
best answer found so far is returned with `PlanResult.budget_phase` naming the phase: a verified
one ("ok": the kept plan, or the tree's schedule when the QP ran out), else "infeasible" with the
fallback, or with the profiles being flown when even the fallback could not be built and checked
in time (fallback.budget_result).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from testbed.config import PlannerConfig, StayModel
from testbed.plan.deadline import QP_SHARE, SEARCH_SHARE, BudgetPhase, BudgetReached, Deadline
from testbed.plan.fallback import budget_result, clear_result, infeasible_result, nominal_profiles, profiles_from_model
from testbed.plan.problem import Problem, build_problem
from testbed.plan.qp import QPSolver, solve_qp
from testbed.plan.schedule import flown_arrivals, schedule_cost
from testbed.plan.search import TreeResult, search
from testbed.plan.tolerances import COST_EPS_S2, RELATIVE_EPS
from testbed.plan.types import Detection, PlanResult, VehicleState
from testbed.plan.verify import exact_cost, keep_current, verify
from testbed.profile import SpeedProfile

KEEP_GAIN_REL = 0.9
KEEP_GAIN_ABS_S2 = 0.5
"""A plan being flown that still verifies is replaced only by a new plan whose cost J is below
KEEP_GAIN_REL * J_current - KEEP_GAIN_ABS_S2 (s^2): stable when little is gained, but a
fallback's deep slowdown that happens to verify is not flown for ever."""


@dataclass(frozen=True)
class Verified:
    """Step B on a feasible tree answer, after the exact check.

    Attributes:
        ok: a candidate (the QP's profiles, then the tree's schedule) passed `verify`.
        message: on ok, which candidate resolved it and why the others were not used; otherwise
            why every candidate failed.
        profiles: the verified candidate's flown profiles (empty when not ok).
        cost: its J (s^2; NaN when not ok).
        budget_phase: where the call's time budget was reached (the QP's or the verification's
            share), None when it was not.
    """

    ok: bool
    message: str
    profiles: dict[str, SpeedProfile] = field(default_factory=dict)
    cost: float = math.nan
    budget_phase: BudgetPhase | None = None


@dataclass(frozen=True)
class _Kept:
    """The plan being flown, when it still resolves the problem: its orders and its J (s^2)."""

    orders: dict[int, tuple[str, ...]]
    cost: float

    def beats(self, cost: float) -> bool:
        """Whether it stays against a new plan of J = cost (KEEP_GAIN_REL, KEEP_GAIN_ABS_S2)."""
        return not cost < KEEP_GAIN_REL * self.cost - KEEP_GAIN_ABS_S2


def resolve_paper(detection: Detection, states: dict[str, VehicleState], t_now: float, config: PlannerConfig,
                  current: dict[str, SpeedProfile] | None, qp_solver: QPSolver | None,
                  deadline: Deadline | None = None) -> PlanResult:
    """The draft's method: tree over arrival orders (step A), then the stay-time QP (step B).

    config: margin_s and the problem's segmentation (problem.build_problem); max_nodes (the tree's
    node budget); stay_model (the QP's stay-time model, "exact" or the draft's literal
    "chord_tangent", qp.py); keep (when the profiles in `current` still pass `verify` on the new
    problem, return them unchanged with status "ok", 0 nodes, instead of planning anew); partial
    (when some zones have no order of their own, answer "infeasible" with profiles that resolve,
    verified, all the other zones, rather than the fallback).
    qp_solver: the run's QPSolver (its cache warm-starts the replans of one run), or None (cold).
    deadline: the call's time budget (plan/deadline.py; None: config.max_time_s from now).
    """
    deadline = deadline or Deadline.after(config.max_time_s)
    if not detection.has_collision:
        return clear_result(states, current, "no collision", "paper")
    try:
        problem = build_problem(detection, states, t_now, config, deadline.for_phase("problem"))
    except BudgetReached as reached:
        return budget_result(states, current, f"infeasible: {reached}", 0, "paper", reached.phase)
    if not problem.zones:
        return clear_result(states, current, "every collision is behind the vehicles", "paper")
    return solve_problem(problem, detection, states, config, current, qp_solver, deadline)


def _budget_note(phase: BudgetPhase | None, deadline: Deadline) -> str:
    """"; time budget reached in <phase> (...)" for a message, or "" when phase is None."""
    return "" if phase is None else f"; {BudgetReached(phase, deadline.budget_s)}"


def solve_problem(problem: Problem, detection: Detection, states: dict[str, VehicleState], config: PlannerConfig,
                  current: dict[str, SpeedProfile] | None, qp_solver: QPSolver | None,
                  deadline: Deadline | None = None) -> PlanResult:
    """The paper resolver on a built problem with at least one zone (`resolve_paper`)."""
    deadline = deadline or Deadline.after(config.max_time_s)
    try:
        kept = _kept(problem, states, current, config, deadline.for_phase("keep"))
    except BudgetReached as reached:
        return budget_result(states, current, f"infeasible: {reached}", 0, "paper", reached.phase)

    def kept_result(note: str, phase: BudgetPhase | None) -> PlanResult:
        return PlanResult(status="ok", profiles=nominal_profiles(states, current), orders=kept.orders, cost=kept.cost,
                          message=f"the plan being flown still resolves every zone (verified); kept unchanged{note}"
                                  f"{_budget_note(phase, deadline)}",
                          nodes=0, resolver="paper", budget_phase=phase)

    tree = search(problem, max_nodes=config.max_nodes, max_time_s=config.max_time_s, base="max", best_effort=False,
                  deadline=deadline.for_phase("search", SEARCH_SHARE),
                  arrivals=flown_arrivals(problem, detection) if config.commit else None)
    tree_phase: BudgetPhase | None = "search" if tree.budget_reached else None
    if not tree.feasible:
        if kept is not None:
            return kept_result("", tree_phase)
        if config.partial and tree.unorderable:
            part, tree_phase = _resolve_partial(problem, tree, states, current, qp_solver, config, deadline)
            if part is not None:
                return part
        note = "" if tree.budget_reached else _budget_note(tree_phase, deadline)
        return infeasible_result(problem, detection, states, current, tree.message + note, tree.nodes, "paper",
                                 deadline, tree_phase, commit=config.commit)
    found = qp_and_verify(problem, tree, states, current, qp_solver, config.stay_model, deadline)
    if not found.ok:
        if kept is not None:
            return kept_result("", found.budget_phase)
        return infeasible_result(problem, detection, states, current, found.message, tree.nodes, "paper", deadline,
                                 found.budget_phase, commit=config.commit)
    if kept is not None and kept.beats(found.cost):
        return kept_result(f" (J = {kept.cost:.4g} s^2; a new plan would have J = {found.cost:.4g} s^2)",
                           found.budget_phase)
    return PlanResult(status="ok", profiles=found.profiles, orders=dict(tree.orders), cost=float(found.cost),
                      message=found.message, nodes=tree.nodes, resolver="paper", budget_phase=found.budget_phase)


def _kept(problem: Problem, states: dict[str, VehicleState], current: dict[str, SpeedProfile] | None,
          config: PlannerConfig, deadline: Deadline) -> _Kept | None:
    """The plan being flown, if config.keep and it still resolves the problem (verify.keep_current).

    Raises:
        BudgetReached: the deadline passed first.
    """
    orders = keep_current(problem, states, current, deadline) if config.keep else None
    if orders is None:
        return None
    return _Kept(orders=orders, cost=exact_cost(problem, current))


def qp_and_verify(problem: Problem, tree: TreeResult, states: dict[str, VehicleState],
                  current: dict[str, SpeedProfile] | None, qp_solver: QPSolver | None,
                  stay_model: StayModel, deadline: Deadline | None = None) -> Verified:
    """Step B on a feasible tree answer, then the exact check: the first candidate (QP, then the
    tree's schedule) that verifies, or why none did.

    deadline: the call's (None: no limit). The QP stops at its QP_SHARE, and the tree's schedule
    is then the only candidate; a candidate whose verification the deadline interrupts is not
    verified (not ok), and neither is any after it.

    Raises:
        KeyboardInterrupt: SIGINT arrived during the QP solve (qp.py).
    """
    deadline = deadline or Deadline.never()
    tree_cost = schedule_cost(problem, tree.p)
    bound = tree_cost * (1.0 + RELATIVE_EPS) + COST_EPS_S2
    candidates = []
    phase: BudgetPhase | None = None
    try:
        qres = solve_qp(problem, tree.orders, tree.p, qp_solver, stay_model, deadline.for_phase("qp", QP_SHARE))
        note = "" if qres.solved else f"QP not solved ({qres.status}); "
        if qres.solved and qres.cost <= bound:
            candidates.append(("qp", qres.p, qres.cost))
        elif qres.solved:
            note = f"QP cost {qres.cost:.4g} above the tree's {tree_cost:.4g}; "
    except BudgetReached as reached:
        phase, note = reached.phase, f"QP not solved ({reached}); "
    candidates.append(("tree", tree.p, tree_cost))
    failures = []
    check = deadline.for_phase("verify")
    for name, p, cost in candidates:
        try:
            profiles = profiles_from_model(problem, p, states, current, check)
            bad = verify(problem, profiles, tree.orders, states, deadline=check)
        except BudgetReached as reached:
            return Verified(ok=False, message=f"{note}{reached} before the {name} profile was verified",
                            budget_phase=phase or reached.phase)
        if not bad:
            why = "".join(f"{f} failed verification; " for f in failures)
            msg = f"{note}{why}resolved by the {name} profile after {tree.nodes} tree node(s), J = {cost:.4g} s^2"
            return Verified(ok=True, message=msg, profiles=profiles, cost=cost, budget_phase=phase)
        failures.append(f"{name} ({bad[0]})")
    return Verified(ok=False, message="verification failed: " + "; ".join(failures) + _budget_note(phase, deadline),
                    budget_phase=phase)


def _head_on_note(head_on: tuple[tuple[str, str], ...], cut_ids: set[int]) -> str:
    """The message's note on the unorderable zones (cut_ids) whose pairs other than the head-on
    ones are still ordered (ZoneProblem.without_head_on), naming those head-on pairs."""
    if not cut_ids:
        return ""
    pairs = ", ".join(f"{a}-{b}" for a, b in head_on)
    zones = ", ".join(str(i) for i in sorted(cut_ids))
    return f"; head-on pair(s) {pairs} left out (speed cannot separate them), every other pair of zone(s) {zones} ordered"


def _resolve_partial(problem: Problem, tree: TreeResult, states: dict[str, VehicleState],
                     current: dict[str, SpeedProfile] | None, qp_solver: QPSolver | None,
                     config: PlannerConfig, deadline: Deadline) -> tuple[PlanResult | None, BudgetPhase | None]:
    """When some zones have no order of their own (tree.unorderable), resolve all the others, and in
    an unorderable zone with head-on links every pair but the head-on ones (ZoneProblem.without_head_on:
    a head-on pair on a shared segment that no order fits is left out, named in the message).

    Returns an "infeasible" PlanResult whose profiles resolve (verified) every other zone, or None
    when those cannot be resolved either (in the time budget: with the phase that reached it).
    Typical unorderable zones lie at the edge of the
    horizon, where every vehicle's visit is cut by it (strict rule) or the spreads are the largest;
    the next periods see them again, closer. The answer stays "infeasible": nothing is claimed
    for the unorderable zones, whose vehicles keep the profiles that resolve the rest. With
    config.keep, a plan being flown that still resolves the other zones (`keep_current` on them)
    is returned unchanged.
    """
    dead = set(tree.unorderable)
    cut = tuple(r for r in (z.without_head_on() for z in problem.zones if z.zone_id in dead) if r is not None)
    rest = replace(problem, zones=tuple(z for z in problem.zones if z.zone_id not in dead) + cut)
    if not rest.zones:
        return None, None
    zs = ", ".join(str(z) for z in sorted(dead))
    cut_ids = {z.zone_id for z in cut}
    head_on = tuple(k for z in problem.zones if z.zone_id in cut_ids for k in z.head_on_pairs)
    hnote = _head_on_note(head_on, cut_ids)
    left_out = head_on if len(cut) == len(dead) else ()
    try:
        kept = _kept(rest, states, current, config, deadline.for_phase("keep"))
    except BudgetReached as reached:
        return budget_result(states, current, f"{tree.message}; {reached}", tree.nodes, "paper", reached.phase), None
    sub = search(rest, max_nodes=max(config.max_nodes - tree.nodes, 1), max_time_s=config.max_time_s, base="max",
                 best_effort=False, deadline=deadline.for_phase("search", SEARCH_SHARE))
    found = qp_and_verify(rest, sub, states, current, qp_solver, config.stay_model, deadline) if sub.feasible else None
    phase = "search" if sub.budget_reached else (found.budget_phase if found is not None else None)
    note = _budget_note(phase, deadline)
    if found is None or not found.ok or (kept is not None and kept.beats(found.cost)):
        if kept is None:
            return None, phase
        kept_msg = (f"infeasible: zone(s) {zs} cannot be ordered ({tree.message}){hnote}; the plan being flown "
                    f"still resolves the other {len(rest.zones)} zone(s) (verified); kept unchanged{note}")
        return PlanResult(status="infeasible", profiles=nominal_profiles(states, current), orders=kept.orders,
                          cost=kept.cost, message=kept_msg, nodes=tree.nodes, resolver="paper",
                          budget_phase=phase, left_out=left_out), phase
    message = (f"infeasible: zone(s) {zs} cannot be ordered ({tree.message}){hnote}; "
               f"the other {len(rest.zones)} zone(s) {found.message}")
    return PlanResult(status="infeasible", profiles=found.profiles, orders=dict(sub.orders), cost=float(found.cost),
                      message=message, nodes=tree.nodes + sub.nodes, resolver="paper", budget_phase=phase,
                      left_out=left_out), phase
