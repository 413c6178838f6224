"""Step B of the resolution (method.md section 5): the stay-time QP on OSQP.

With the arrival orders fixed by the tree, minimise J = sum_i sum_k w_ik (t_ik - t_ik_ref)^2
(eq. 11; w = cost_unit / d makes a cell-length segment count once, see problem.build_problem).

Variables per cooperative vehicle: the ground slowness p_j = 1 / g_j at its K+1 knots (scaled
by P_SCALE). The stay time of segment k is

- t_k = d_k (p_k + p_{k+1}) / 2 (eq. 12). The draft linearises t = d / v between a chord and a
  tangent over [v_min, v_max]; in slowness the relation is linear, so the chord and the tangent
  coincide and the stay time has no linearisation error (the planning model of kinematics.py).
  Being an exact linear function of the p's, t is substituted into the cost and the ordering
  rows instead of being carried as a variable with an equality row (the same QP, with fewer
  rows; OSQP converges about 2.5 times faster). This departs from the draft on purpose: with its
  bounds the QP may claim a later arrival than the flown speeds give (up to ~25 % of a segment's
  time over [15, 40] m/s), the failure the draft warns about.

Constraints:

- speed limits: 1 / (v_max + w) <= p <= 1 / (v_min + w), p_0 = current slowness; and p >= the
  tree's schedule (the QP only slows down further than step A: step A is the fastest profile
  of the chosen orders, and this trust region is what makes the acceleration rows below exact
  bounds);
- acceleration (eq. 13): the model's exact limit |p_a - p_b| <= a_max d min(p_a, p_b)^3 is
  replaced by its tangent at P = min of the tree's slowness on the segment, at the slower knot:
  p_a - p_b <= a_max d (P^3 + 3 P^2 (p_b - P)), p_b - p_a <= the same at p_a (the tangents at
  the other knot are implied, docs/planner.md). x^3 lies above its tangent and p >= P in the
  trust region, so these rows imply the exact limit, and the tree's schedule satisfies them;
- ordering (eq. 14): for every zone and linked pair (m, l), m before l in its order, one row per
  piece (problem.ZoneProblem.constraints): (1 + slack_rate) sum_{k < exit knot of m} t_mk +
  margin <= sum_{k < entry knot of l} t_lk, fixed predicted times for a non-cooperative vehicle.

The sparse problem is built once per problem shape (knot counts, order rows) and kept in a cache;
a later problem of the same shape only updates the vectors and the matrix values and is
warm-started from the previous solution of that shape (primal and dual); a new shape starts from
the tree's schedule. OSQP runs with eps_abs = eps_rel = 1e-6 and polishing. "solved", and the
last iterate of "solved inaccurate" and "maximum iterations reached" (USABLE_STATUSES: a
candidate the exact check accepts or rejects), are returned as solved; any other x is never
used (garbage after "infeasible"), and "interrupted" (OSQP traps SIGINT) raises
KeyboardInterrupt, so Ctrl-C stops the run.

The exact model's QP is built in plan/qp_exact.py, where knots closer than 1 m share one
variable (its docstring says why). The two stay models share their ordering rows
(plan/qp_rows.py). `stay_model="chord_tangent"` builds the draft's literal QP (plan/qp_draft.py:
speeds and stay times as variables, chord and tangent of t = d / v, eq. 13 as |dv| <= a_max t),
for comparison, verified like any other answer.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from testbed.config import StayModel
from testbed.plan.deadline import BudgetReached, Deadline
from testbed.plan.problem import Problem
from testbed.plan.qp_draft import build_chord_tangent
from testbed.plan.qp_exact import ExactQP, build, exact_slowness
from testbed.plan.qp_rows import P_SCALE
from testbed.plan.schedule import schedule_cost
from testbed.plan.tolerances import SPEED_EPS_MPS

EPS = 1e-6
MAX_ITER = 20000
USABLE_STATUSES = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
                   osqp.SolverStatus.OSQP_MAX_ITER_REACHED)  # module docstring; docs/planner.md
_CACHE_SIZE = 16
OSQP_NO_TIME_LIMIT_S = 1e10  # OSQP's own default time_limit (s): no limit


@dataclass(frozen=True)
class QPResult:
    """Step B's answer: solved on the USABLE_STATUSES (status says which; every answer is verified).

    Attributes:
        p: slowness per knot per vehicle (the tree's when not solved). cost: J of p (s^2).
        status: OSQP's status text. iters: ADMM iterations. solve_ms: wall time of setup+solve.
        warm: True when a cached solver of the same shape was reused.
    """

    solved: bool
    status: str
    p: dict[str, np.ndarray]
    cost: float
    iters: int
    solve_ms: float
    warm: bool



# --- solving -----------------------------------------------------------------------------------------


def _osqp(Pm, q, A, lo, hi, time_limit_s: float) -> osqp.OSQP:
    """A new OSQP solver with the settings of the module docstring and OSQP's own time limit (s)."""
    solver = osqp.OSQP()
    solver.setup(Pm, q, A, lo, hi, eps_abs=EPS, eps_rel=EPS, polishing=True, verbose=False, max_iter=MAX_ITER,
                 time_limit=time_limit_s)
    return solver


def _run(solver: osqp.OSQP, deadline: Deadline):
    """solver.solve(); KeyboardInterrupt when OSQP reports that SIGINT interrupted it (OSQP traps
    Ctrl-C during a solve and returns early with that status), BudgetReached when it stopped at its
    time limit (the deadline's; OSQP times itself in wall time)."""
    res = solver.solve(raise_error=False)
    if int(res.info.status_val) == int(osqp.SolverStatus.OSQP_SIGINT):
        raise KeyboardInterrupt("interrupted during the QP solve (OSQP reported SIGINT)")
    if int(res.info.status_val) == int(osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED):
        raise BudgetReached(deadline.phase, deadline.budget_s)
    return res


class _CacheEntry:
    """A cached solver of one problem shape: its sparsity pattern and last solution (x, y)."""

    def __init__(self, solver: osqp.OSQP, A: sp.csc_matrix):
        self.solver = solver
        self.indices = A.indices.copy()
        self.indptr = A.indptr.copy()
        self.x: np.ndarray | None = None
        self.y: np.ndarray | None = None

    def fits(self, A: sp.csc_matrix) -> bool:
        return np.array_equal(self.indices, A.indices) and np.array_equal(self.indptr, A.indptr)


class QPSolver:
    """The stay-time QP with a cache of OSQP solvers keyed by problem shape (see module docstring)."""

    def __init__(self, cache_size: int = _CACHE_SIZE):
        self._cache: dict[tuple, _CacheEntry] = {}
        self._cache_size = cache_size

    def solve(
        self,
        problem: Problem,
        orders: dict[int, tuple[str, ...]],
        p_tree: dict[str, np.ndarray],
        stay_model: StayModel,
        deadline: Deadline | None = None,
    ) -> QPResult:
        """Minimise J under the orders, starting from the tree's schedule p_tree (slowness per knot).

        stay_model: "exact" (module docstring) or "chord_tangent" (the draft's literal
        linearisation, plan/qp_draft.py; solved cold, not cached). deadline: the planner
        call's deadline for the QP, read while building it and given to OSQP as its time limit
        (None: no limit).

        Raises:
            KeyboardInterrupt: SIGINT arrived during the solve.
            BudgetReached: the deadline passed (the solver's cache then keeps its last solution).
        """
        deadline = deadline or Deadline.never()
        if stay_model == "chord_tangent":
            return self._solve_chord_tangent(problem, orders, p_tree, deadline)
        if stay_model != "exact":
            raise ValueError(f"stay_model must be 'exact' or 'chord_tangent', got {stay_model!r}")
        t0 = time.perf_counter()
        if not problem.vehicles:  # only non-cooperative vehicles: nothing to choose
            return QPResult(solved=True, status="no variables", p={}, cost=0.0, iters=0, solve_ms=0.0, warm=False)
        qp = build(problem, orders, p_tree, deadline)
        entry, warm = self._solver_for(qp, min(deadline.left_s(), OSQP_NO_TIME_LIMIT_S))
        res = _run(entry.solver, deadline)
        status = str(res.info.status)
        solved = int(res.info.status_val) in [int(u) for u in USABLE_STATUSES]
        ms = (time.perf_counter() - t0) * 1e3
        if not solved:
            return QPResult(solved=False, status=status, p=dict(p_tree), cost=schedule_cost(problem, p_tree),
                            iters=int(res.info.iter), solve_ms=ms, warm=warm)
        entry.x = np.array(res.x, copy=True)
        entry.y = np.array(res.y, copy=True)
        p = exact_slowness(problem, qp.layout, np.asarray(res.x), p_tree)
        return QPResult(solved=True, status=status, p=p, cost=schedule_cost(problem, p), iters=int(res.info.iter),
                        solve_ms=ms, warm=warm)

    def _solver_for(self, qp: ExactQP, time_limit_s: float) -> tuple[_CacheEntry, bool]:
        """The cached solver of the QP's shape, updated and warm-started (True), or a new one
        started from the tree's schedule (False); either with OSQP's time limit (s)."""
        entry = self._cache.get(qp.key)
        if entry is not None and entry.fits(qp.A):
            entry.solver.update_settings(time_limit=time_limit_s)
            entry.solver.update(q=qp.q, l=qp.lo, u=qp.hi, Px=qp.P.data, Ax=qp.A.data)
            if entry.x is not None:
                entry.solver.warm_start(x=entry.x, y=entry.y)
            else:
                entry.solver.warm_start(x=qp.x0)
            return entry, True
        solver = _osqp(qp.P, qp.q, qp.A, qp.lo, qp.hi, time_limit_s)
        solver.warm_start(x=qp.x0)
        if len(self._cache) >= self._cache_size:
            self._cache.pop(next(iter(self._cache)))
        entry = _CacheEntry(solver, qp.A)
        self._cache[qp.key] = entry
        return entry, False

    def _solve_chord_tangent(self, problem: Problem, orders: dict[int, tuple[str, ...]],
                             p_tree: dict[str, np.ndarray], deadline: Deadline) -> QPResult:
        t0 = time.perf_counter()
        g_off, Pm, q, A, lo, hi, x0 = build_chord_tangent(problem, orders, p_tree)
        solver = _osqp(Pm, q, A, lo, hi, min(deadline.left_s(), OSQP_NO_TIME_LIMIT_S))
        solver.warm_start(x=x0)
        res = _run(solver, deadline)
        status = str(res.info.status)
        solved = int(res.info.status_val) == int(osqp.SolverStatus.OSQP_SOLVED)
        ms = (time.perf_counter() - t0) * 1e3
        if not solved:
            return QPResult(solved=False, status=status, p=dict(p_tree), cost=schedule_cost(problem, p_tree),
                            iters=int(res.info.iter), solve_ms=ms, warm=False)
        x = np.asarray(res.x)
        p = {}
        for vid, m in problem.vehicles.items():
            g = x[g_off[vid] : g_off[vid] + m.K + 1] / P_SCALE
            pv = np.clip(1.0 / np.maximum(g, SPEED_EPS_MPS), m.p_lo, m.p_hi)
            pv[0] = m.p0
            p[vid] = pv
        return QPResult(solved=True, status=status, p=p, cost=schedule_cost(problem, p), iters=int(res.info.iter),
                        solve_ms=ms, warm=False)


def solve_qp(
    problem: Problem,
    orders: dict[int, tuple[str, ...]],
    p_tree: dict[str, np.ndarray],
    solver: QPSolver | None,
    stay_model: StayModel,
    deadline: Deadline | None = None,
) -> QPResult:
    """Solve the stay-time QP with `solver` (its cache warm-starts replans of the same shape),
    within the deadline (QPSolver.solve).

    Without a solver a fresh one is used (a cold solve). There is deliberately no module-level
    cache: a warm start changes the answer within the solver's tolerance, so sharing one between
    runs would make a run's results depend on what ran before it in the same process. The loop
    keeps one QPSolver per run.

    Raises:
        KeyboardInterrupt: SIGINT arrived during the solve.
        BudgetReached: the deadline passed.
    """
    return (solver or QPSolver()).solve(problem, orders, p_tree, stay_model, deadline)
