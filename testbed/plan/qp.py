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
the tree's schedule, which is feasible. OSQP runs with eps_abs = eps_rel = 1e-6 and polishing. "solved", and the last iterate of "solved
inaccurate" and "maximum iterations reached" (USABLE_STATUSES: a candidate the exact check accepts
or rejects), are returned as solved; any other x is never used (garbage after "infeasible"), and
"interrupted" (OSQP traps SIGINT) raises KeyboardInterrupt, so Ctrl-C stops the run.

The two stay models share their ordering rows (`_ordering_rows`). `stay_model="chord_tangent"`
builds the draft's literal QP (speeds and stay times as variables, chord and tangent of t = d / v,
eq. 13 as |dv| <= a_max t), for comparison, verified like any other answer.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from testbed.config import StayModel
from testbed.plan.deadline import BudgetReached, Deadline
from testbed.plan.problem import Passage, Problem, SegmentModel
from testbed.plan.schedule import schedule_cost
from testbed.plan.tolerances import SPEED_EPS_MPS

EPS = 1e-6
P_SCALE = 1.0 / 25.0
"""The QP's slowness variables are p / P_SCALE (order 1, like the stay times in seconds)."""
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


class _Rows:
    """Constraint rows lo <= A x <= hi, collected as sparse triplets one row at a time."""

    def __init__(self) -> None:
        self.rr: list[int] = []
        self.cc: list[int] = []
        self.vv: list[float] = []
        self.lo: list[float] = []
        self.hi: list[float] = []
        self.n = 0

    def add(self, cols: list[int], vals: list[float], lo: float, hi: float) -> None:
        self.rr += [self.n] * len(cols)
        self.cc += cols
        self.vv += vals
        self.lo.append(lo)
        self.hi.append(hi)
        self.n += 1

    def matrix(self, n_cols: int) -> sp.csc_matrix:
        """A (rows x n_cols), duplicates summed."""
        A = sp.csc_matrix((self.vv, (self.rr, self.cc)), shape=(self.n, n_cols))
        A.sum_duplicates()
        return A


StaySum = Callable[[str, int, float, list, list], None]
"""stay_sum(vehicle, J, sign, cols, vals) appends sign * (the vehicle's time to knot J) in the QP's
variables to a row's (cols, vals)."""


def _order_rows(problem: Problem, orders: dict[int, tuple[str, ...]]) -> list[tuple[str, str, Passage, Passage, float]]:
    """(a, b, passage_a, passage_b, extra) of every ordering constraint (ZoneProblem.constraints)."""
    zones = {z.zone_id: z for z in problem.zones}
    rows = []
    for zid in sorted(orders):
        for a, b, pa, pb, extra in zones[zid].constraints(orders[zid]):
            if pa.cooperative or pb.cooperative:
                rows.append((a, b, pa, pb, extra))
    return rows


def _ordering_rows(rows: _Rows, problem: Problem, orders: dict[int, tuple[str, ...]],
                   stay_sum: StaySum) -> list[tuple[str, str, int, int]]:
    """Eq. 14 rows of both stay models: T_a(exit) (1 + slack_rate) + margin + extra <= T_b(entry)
    (the planning slack, problem.Problem; the pair's joint-spread extra), the times T in the model's
    variables (stay_sum); a non-cooperative vehicle's fixed times move to the right-hand side.
    Returns the rows' shape (a, b, exit knot of a, entry knot of b)."""
    shape = []
    for a, b, pa, pb, extra in _order_rows(problem, orders):
        bound = -problem.plan_margin_s - extra
        cols: list[int] = []
        vals: list[float] = []
        for pas, J, sgn in ((pa, pa.k_out, 1.0 + problem.slack_rate), (pb, pb.k_in, -1.0)):
            if not pas.cooperative:
                bound += -pas.t_out if sgn > 0 else pas.t_in
                continue
            stay_sum(pas.vehicle, J, sgn, cols, vals)
        # an explicit zero keeps the row in the pattern when both sums are empty
        cols.append(0)
        vals.append(0.0)
        rows.add(cols, vals, -np.inf, bound)
        shape.append((a, b, pa.k_out, pb.k_in))
    return shape


# --- the exact stay model: slowness variables -------------------------------------------------------


class _Layout:
    """Offsets of each vehicle's K+1 slowness variables (sorted ids) and their count n."""

    def __init__(self, problem: Problem):
        self.ids = sorted(problem.vehicles)
        self.p_off: dict[str, int] = {}
        n = 0
        for vid in self.ids:
            self.p_off[vid] = n
            n += problem.vehicles[vid].K + 1
        self.n = n


@dataclass(frozen=True)
class _ExactQP:
    """The exact model's sparse QP in the scaled variables y = p / P_SCALE: minimise
    y' P y / 2 + q' y subject to lo <= A y <= hi; key: its shape; x0: the tree's schedule."""

    layout: _Layout
    key: tuple
    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    lo: np.ndarray
    hi: np.ndarray
    x0: np.ndarray


def _exact_cost(problem: Problem, lay: _Layout) -> tuple[sp.csc_matrix, np.ndarray]:
    """(P upper triangle, q) of J = sum w_k (t_k - t_ref_k)^2, t_k = b_k (y_k + y_k+1), b_k = d_k P_SCALE / 2."""
    pr, pc, pv = [], [], []
    q = np.zeros(lay.n)
    for vid in lay.ids:
        m = problem.vehicles[vid]
        o = lay.p_off[vid]
        d = np.diff(m.s)
        for k in range(m.K):
            b = 0.5 * d[k] * P_SCALE
            h = 2.0 * m.weight[k] * b * b
            pr += [o + k, o + k, o + k + 1]
            pc += [o + k, o + k + 1, o + k + 1]
            pv += [h, h, h]
            g = -2.0 * m.weight[k] * b * m.t_ref[k]
            q[o + k] += g
            q[o + k + 1] += g
    Pm = sp.csc_matrix((pv, (pr, pc)), shape=(lay.n, lay.n))
    Pm.sum_duplicates()
    Pm.sort_indices()
    return Pm, q


def _exact_vehicle_rows(rows: _Rows, m: SegmentModel, o: int, ph: np.ndarray) -> None:
    """One vehicle's slowness bounds and acceleration rows (module docstring); o: its offset,
    ph: (K+1,) the tree's slowness."""
    # slowness bounds (trust region: not faster than the tree); knot 0 is the current speed
    for j in range(m.K + 1):
        if j == 0:
            rows.add([o + j], [1.0], m.p0 / P_SCALE, m.p0 / P_SCALE)
        else:
            rows.add([o + j], [1.0], max(m.p_lo, float(ph[j])) / P_SCALE, m.p_hi / P_SCALE)
    # acceleration: sigma (p_a - p_b) - 3 c P^2 p_j <= -2 c P^3, j in {a, b}
    for k in range(m.K):
        P = min(float(ph[k]), float(ph[k + 1]))
        c = float(m.c[k])
        # row divided by c P^3 so that OSQP's absolute tolerance is relative to the limit
        sc = P_SCALE / (c * P**3)
        # p_a - p_b <= tangent at p_b, p_b - p_a <= tangent at p_a (module docstring)
        for sgn, j in ((1.0, k + 1), (-1.0, k)):
            ca = sgn - (3.0 * c * P * P if j == k else 0.0)
            cb = -sgn - (3.0 * c * P * P if j == k + 1 else 0.0)
            rows.add([o + k, o + k + 1], [ca * sc, cb * sc], -np.inf, -2.0)


def _build(problem: Problem, orders: dict[int, tuple[str, ...]], p_tree: dict[str, np.ndarray],
           deadline: Deadline) -> _ExactQP:
    """The exact model's QP (module docstring) in the scaled variables y = p / P_SCALE (all
    vehicles' knots, sorted ids), starting from the tree's schedule; BudgetReached once the
    deadline (read per vehicle) passes."""
    lay = _Layout(problem)
    rows = _Rows()
    for vid in lay.ids:
        deadline.check()
        _exact_vehicle_rows(rows, problem.vehicles[vid], lay.p_off[vid], p_tree[vid])

    def stay_sum(vid: str, J: int, sgn: float, cols: list, vals: list) -> None:
        m = problem.vehicles[vid]
        d = np.diff(m.s)
        o = lay.p_off[vid]
        for k in range(J):
            bk = 0.5 * d[k] * P_SCALE * sgn
            cols += [o + k, o + k + 1]
            vals += [bk, bk]

    shape_rows = _ordering_rows(rows, problem, orders, stay_sum)
    deadline.check()
    A = rows.matrix(lay.n)
    A.sort_indices()
    Pm, q = _exact_cost(problem, lay)
    key = (tuple((vid, problem.vehicles[vid].K) for vid in lay.ids), tuple(shape_rows))
    x0 = np.concatenate([p_tree[vid] / P_SCALE for vid in lay.ids])
    return _ExactQP(layout=lay, key=key, P=Pm, q=q, A=A, lo=np.asarray(rows.lo), hi=np.asarray(rows.hi), x0=x0)


def _exact_slowness(problem: Problem, lay: _Layout, x: np.ndarray, p_tree: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The solution's slowness per vehicle, (K+1,) s/m."""
    p = {}
    for vid in lay.ids:
        m = problem.vehicles[vid]
        pv = x[lay.p_off[vid] : lay.p_off[vid] + m.K + 1] * P_SCALE
        # remove the solver's 1e-6 round-off on the bounds; acceleration and ordering keep
        # their own safety (ACCEL_SAFETY, TIME_PAD_S) and are verified exactly afterwards
        pv = np.clip(pv, np.maximum(m.p_lo, p_tree[vid]), m.p_hi)
        pv[0] = m.p0
        p[vid] = pv
    return p


# --- the draft's literal QP: speed and stay-time variables ------------------------------------------


def _chord_tangent_vehicle_rows(rows: _Rows, m: SegmentModel, go: int, to: int) -> None:
    """One vehicle's rows of the draft's QP: speed bounds, chord and tangent of each stay time,
    eq. 13 as |dv| <= a_max t; go, to: offsets of its speeds and stay times."""
    G = 1.0 / P_SCALE
    d = np.diff(m.s)
    g_lo, g_hi, g_ref = 1.0 / m.p_hi, 1.0 / m.p_lo, 1.0 / m.p_ref
    for j in range(m.K + 1):
        if j == 0:
            rows.add([go + j], [1.0], 1.0 / m.p0 / G, 1.0 / m.p0 / G)
        else:
            rows.add([go + j], [1.0], g_lo / G, g_hi / G)
    for k in range(m.K):
        a_chord = 0.5 * d[k] / (g_lo * g_hi) * G
        rows.add([to + k, go + k, go + k + 1], [1.0, a_chord, a_chord], -np.inf, d[k] / g_lo + d[k] / g_hi)
        a_tan = 0.5 * d[k] / g_ref**2 * G
        rows.add([to + k, go + k, go + k + 1], [-1.0, -a_tan, -a_tan], -np.inf, -2.0 * d[k] / g_ref)
        amax = float(m.c[k] / d[k])
        for sgn in (1.0, -1.0):
            rows.add([go + k + 1, go + k, to + k], [sgn * G, -sgn * G, -amax], -np.inf, 0.0)


def _build_chord_tangent(problem: Problem, orders: dict[int, tuple[str, ...]], p_tree: dict[str, np.ndarray]):
    """The draft's literal QP ("chord_tangent" stay model, for comparison).

    Variables per vehicle: ground speeds g_j at the knots (scaled by 1 / P_SCALE) and the stay
    times t_k of the segments. With u_k = (g_k + g_k+1) / 2 the segment's mean speed, eq. 12 is
    linearised over [g_lo, g_hi] = [v_min + w, v_max + w]: the chord
    t_k <= d/g_lo + d/g_hi - d u_k / (g_lo g_hi) and the tangent at the nominal speed g_ref,
    t_k >= 2 d/g_ref - d u_k / g_ref^2. Eq. 13 as the draft words it: |g_k+1 - g_k| <= a_max t_k.
    Ordering rows as in the exact model, on the t's. No trust region. Its answers are often
    slower on paper than in flight, which is why the planner verifies them (docs/planner.md).

    Returns (speed offsets per vehicle, P, q, A, lo, hi, x0).
    """
    ids = sorted(problem.vehicles)
    g_off, t_off = {}, {}
    n = 0
    for vid in ids:
        K = problem.vehicles[vid].K
        g_off[vid] = n
        n += K + 1
        t_off[vid] = n
        n += K
    G = 1.0 / P_SCALE
    rows = _Rows()
    pdiag = np.zeros(n)
    q = np.zeros(n)
    for vid in ids:
        m = problem.vehicles[vid]
        to = t_off[vid]
        pdiag[to : to + m.K] = 2.0 * m.weight
        q[to : to + m.K] = -2.0 * m.weight * m.t_ref
        _chord_tangent_vehicle_rows(rows, m, g_off[vid], to)

    def stay_sum(vid: str, J: int, sgn: float, cols: list, vals: list) -> None:
        for k in range(J):
            cols.append(t_off[vid] + k)
            vals.append(sgn)

    _ordering_rows(rows, problem, orders, stay_sum)
    A = rows.matrix(n)
    Pm = sp.csc_matrix((pdiag, (np.arange(n), np.arange(n))), shape=(n, n))
    x0 = np.zeros(n)
    for vid in ids:
        m = problem.vehicles[vid]
        x0[g_off[vid] : g_off[vid] + m.K + 1] = 1.0 / p_tree[vid] / G
        x0[t_off[vid] : t_off[vid] + m.K] = np.diff(m.s) * 0.5 * (p_tree[vid][:-1] + p_tree[vid][1:])
    return g_off, Pm, q, A, np.asarray(rows.lo), np.asarray(rows.hi), x0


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
        linearisation, `_build_chord_tangent`; solved cold, not cached). deadline: the planner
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
        qp = _build(problem, orders, p_tree, deadline)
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
        p = _exact_slowness(problem, qp.layout, np.asarray(res.x), p_tree)
        return QPResult(solved=True, status=status, p=p, cost=schedule_cost(problem, p), iters=int(res.info.iter),
                        solve_ms=ms, warm=warm)

    def _solver_for(self, qp: _ExactQP, time_limit_s: float) -> tuple[_CacheEntry, bool]:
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
        g_off, Pm, q, A, lo, hi, x0 = _build_chord_tangent(problem, orders, p_tree)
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
