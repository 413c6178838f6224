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
PlannerConfig.partial), instead of the fallback.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from testbed.config import PlannerConfig, StayModel
from testbed.plan.fallback import clear_result, infeasible_result, nominal_profiles, profiles_from_model
from testbed.plan.problem import Problem, build_problem
from testbed.plan.qp import QPSolver, solve_qp
from testbed.plan.schedule import schedule_cost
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
    """

    ok: bool
    message: str
    profiles: dict[str, SpeedProfile] = field(default_factory=dict)
    cost: float = math.nan


@dataclass(frozen=True)
class _Kept:
    """The plan being flown, when it still resolves the problem: its orders and its J (s^2)."""

    orders: dict[int, tuple[str, ...]]
    cost: float

    def beats(self, cost: float) -> bool:
        """Whether it stays against a new plan of J = cost (KEEP_GAIN_REL, KEEP_GAIN_ABS_S2)."""
        return not cost < KEEP_GAIN_REL * self.cost - KEEP_GAIN_ABS_S2


def resolve_paper(detection: Detection, states: dict[str, VehicleState], t_now: float, config: PlannerConfig,
                  current: dict[str, SpeedProfile] | None, qp_solver: QPSolver | None) -> PlanResult:
    """The draft's method: tree over arrival orders (step A), then the stay-time QP (step B).

    config: margin_s and the problem's segmentation (problem.build_problem); max_nodes and
    max_time_s (the tree's budget); stay_model (the QP's stay-time model, "exact" or the draft's
    literal "chord_tangent", qp.py); keep (when the profiles in `current` still pass `verify` on
    the new problem, return them unchanged with status "ok", 0 nodes, instead of planning anew);
    partial (when some zones have no order of their own, answer "infeasible" with profiles that
    resolve, verified, all the other zones, rather than the fallback).
    qp_solver: the run's QPSolver (its cache warm-starts the replans of one run), or None (cold).
    """
    if not detection.has_collision:
        return clear_result(states, current, "no collision", "paper")
    problem = build_problem(detection, states, t_now, config)
    if not problem.zones:
        return clear_result(states, current, "every collision is behind the vehicles", "paper")
    return solve_problem(problem, detection, states, config, current, qp_solver)


def solve_problem(problem: Problem, detection: Detection, states: dict[str, VehicleState], config: PlannerConfig,
                  current: dict[str, SpeedProfile] | None, qp_solver: QPSolver | None) -> PlanResult:
    """The paper resolver on a built problem with at least one zone (`resolve_paper`)."""
    kept = _kept(problem, states, current, config)

    def kept_result(note: str) -> PlanResult:
        return PlanResult(status="ok", profiles=nominal_profiles(states, current), orders=kept.orders, cost=kept.cost,
                          message=f"the plan being flown still resolves every zone (verified); kept unchanged{note}",
                          nodes=0, resolver="paper")

    tree = search(problem, max_nodes=config.max_nodes, max_time_s=config.max_time_s, base="max", best_effort=False)
    if not tree.feasible:
        if kept is not None:
            return kept_result("")
        if config.partial and tree.unorderable and len(tree.unorderable) < len(problem.zones):
            part = _resolve_partial(problem, tree, states, current, qp_solver, config)
            if part is not None:
                return part
        return infeasible_result(problem, detection, states, current, tree.message, tree.nodes, "paper")
    found = qp_and_verify(problem, tree, states, current, qp_solver, config.stay_model)
    if not found.ok:
        if kept is not None:
            return kept_result("")
        return infeasible_result(problem, detection, states, current, found.message, tree.nodes, "paper")
    if kept is not None and kept.beats(found.cost):
        return kept_result(f" (J = {kept.cost:.4g} s^2; a new plan would have J = {found.cost:.4g} s^2)")
    return PlanResult(status="ok", profiles=found.profiles, orders=dict(tree.orders), cost=float(found.cost),
                      message=found.message, nodes=tree.nodes, resolver="paper")


def _kept(problem: Problem, states: dict[str, VehicleState], current: dict[str, SpeedProfile] | None,
          config: PlannerConfig) -> _Kept | None:
    """The plan being flown, if config.keep and it still resolves the problem (verify.keep_current)."""
    orders = keep_current(problem, states, current) if config.keep else None
    if orders is None:
        return None
    return _Kept(orders=orders, cost=exact_cost(problem, current))


def qp_and_verify(problem: Problem, tree: TreeResult, states: dict[str, VehicleState],
                  current: dict[str, SpeedProfile] | None, qp_solver: QPSolver | None,
                  stay_model: StayModel) -> Verified:
    """Step B on a feasible tree answer, then the exact check: the first candidate (QP, then the
    tree's schedule) that verifies, or why none did.

    Raises:
        KeyboardInterrupt: SIGINT arrived during the QP solve (qp.py).
    """
    tree_cost = schedule_cost(problem, tree.p)
    qres = solve_qp(problem, tree.orders, tree.p, qp_solver, stay_model)
    bound = tree_cost * (1.0 + RELATIVE_EPS) + COST_EPS_S2
    candidates = []
    if qres.solved and qres.cost <= bound:
        candidates.append(("qp", qres.p, qres.cost))
    note = "" if qres.solved else f"QP not solved ({qres.status}); "
    if qres.solved and qres.cost > bound:
        note = f"QP cost {qres.cost:.4g} above the tree's {tree_cost:.4g}; "
    candidates.append(("tree", tree.p, tree_cost))
    failures = []
    for name, p, cost in candidates:
        profiles = profiles_from_model(problem, p, states, current)
        bad = verify(problem, profiles, tree.orders, states)
        if not bad:
            why = "".join(f"{f} failed verification; " for f in failures)
            msg = f"{note}{why}resolved by the {name} profile after {tree.nodes} tree node(s), J = {cost:.4g} s^2"
            return Verified(ok=True, message=msg, profiles=profiles, cost=cost)
        failures.append(f"{name} ({bad[0]})")
    return Verified(ok=False, message="verification failed: " + "; ".join(failures))


def _resolve_partial(problem: Problem, tree: TreeResult, states: dict[str, VehicleState],
                     current: dict[str, SpeedProfile] | None, qp_solver: QPSolver | None,
                     config: PlannerConfig) -> PlanResult | None:
    """When some zones have no order of their own (tree.unorderable), resolve all the others.

    Returns an "infeasible" PlanResult whose profiles resolve (verified) every other zone, or None
    when those cannot be resolved either. Typical unorderable zones lie at the edge of the
    horizon, where every vehicle's visit is cut by it (strict rule) or the spreads are the largest;
    the next periods see them again, closer. The answer stays "infeasible": nothing is claimed
    for the unorderable zones, whose vehicles keep the profiles that resolve the rest. With
    config.keep, a plan being flown that still resolves the other zones (`keep_current` on them)
    is returned unchanged.
    """
    dead = set(tree.unorderable)
    rest = replace(problem, zones=tuple(z for z in problem.zones if z.zone_id not in dead))
    zs = ", ".join(str(z) for z in sorted(dead))
    kept = _kept(rest, states, current, config)
    kept_res = None
    if kept is not None:
        kept_msg = (f"infeasible: zone(s) {zs} cannot be ordered ({tree.message}); the plan being flown "
                    f"still resolves the other {len(rest.zones)} zone(s) (verified); kept unchanged")
        kept_res = PlanResult(status="infeasible", profiles=nominal_profiles(states, current), orders=kept.orders,
                              cost=kept.cost, message=kept_msg, nodes=tree.nodes, resolver="paper")
    sub = search(rest, max_nodes=max(config.max_nodes - tree.nodes, 1), max_time_s=config.max_time_s, base="max",
                 best_effort=False)
    if not sub.feasible:
        return kept_res
    found = qp_and_verify(rest, sub, states, current, qp_solver, config.stay_model)
    if not found.ok:
        return kept_res
    if kept is not None and kept.beats(found.cost):
        return kept_res
    message = (f"infeasible: zone(s) {zs} cannot be ordered ({tree.message}); "
               f"the other {len(rest.zones)} zone(s) {found.message}")
    return PlanResult(status="infeasible", profiles=found.profiles, orders=dict(sub.orders), cost=float(found.cost),
                      message=message, nodes=tree.nodes + sub.nodes, resolver="paper")
