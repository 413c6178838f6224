"""Step B of the resolution (method.md section 5): the stay-time QP on OSQP.

With the arrival orders fixed by the tree, minimise J = sum_i sum_k w_ik (t_ik - t_ik_ref)^2
(eq. 11; w = cost_unit / d makes a cell-length segment count once, see tree.build_problem).

Variables per cooperative vehicle: the ground slowness p_j = 1 / g_j at its K+1 knots (scaled
by P_SCALE). The stay time of segment k is

- t_k = d_k (p_k + p_{k+1}) / 2 (eq. 12). The draft linearises t = d / v between a chord and a
  tangent over [v_min, v_max]; in slowness the relation is linear, so the chord and the tangent
  coincide and the stay time has no linearisation error (the planning model of kinematics.py).
  Being an exact linear function of the p's, t is substituted into the cost and the ordering
  rows instead of being carried as a variable with an equality row (the same QP, with fewer
  rows; OSQP converges about 2.5 times faster). This is where the implementation departs from the
  draft, on purpose: with the draft's bounds the QP may claim a later arrival than the flown
  speeds give (up to ~25% of a segment's time over [15, 40] m/s), exactly the failure the draft
  warns about.

Constraints:

- speed limits: 1 / (v_max + w) <= p <= 1 / (v_min + w), p_0 = current slowness; and p >= the
  tree's schedule (the QP only slows down further than step A: step A is the fastest profile
  of the chosen orders, and this trust region is what makes the acceleration rows below exact
  bounds);
- acceleration (eq. 13): the model's exact limit |p_a - p_b| <= a_max d min(p_a, p_b)^3 is
  replaced by its tangent at P = min of the tree's slowness on the segment:
  |p_a - p_b| <= a_max d (P^3 + 3 P^2 (p_j - P)) for j = a and j = b. x^3 lies above its
  tangent and p >= P in the trust region, so these rows imply the exact limit, and the tree's
  schedule satisfies them;
- ordering (eq. 14): for every zone and linked pair (m, l), m before l in its order (tree.ZoneProblem.constraints),
  sum_{k < exit knot of m} t_mk + margin <= sum_{k < entry knot of l} t_lk, with fixed predicted
  times in place of a non-cooperative vehicle's sum.

The sparse problem is built once per problem shape (knot counts, order rows) and kept in a cache;
a later problem of the same shape only updates the vectors and the matrix values and is
warm-started from the previous solution of that shape (primal and dual); a new shape starts from
the tree's schedule, which is feasible.
OSQP runs with eps_abs = eps_rel = 1e-6 and polishing; any status other than "solved" is
reported as not solved and its x is never used.

`stay_model="chord_tangent"` builds the draft's literal QP instead (speeds and stay times as
variables, chord and tangent of t = d / v, eq. 13 as |dv| <= a_max t), for comparison; the
planner verifies its answers like any other and falls back to the tree's schedule when they fail.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from testbed.plan.tree import Problem, schedule_cost

EPS = 1e-6
P_SCALE = 1.0 / 25.0
"""The QP's slowness variables are p / P_SCALE (order 1, like the stay times in seconds)."""
MAX_ITER = 20000
_CACHE_SIZE = 16


@dataclass(frozen=True)
class QPResult:
    """Step B's answer: solved is True only on OSQP's 'solved' status.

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


class _Layout:
    def __init__(self, problem: Problem):
        self.ids = sorted(problem.vehicles)
        self.p_off: dict[str, int] = {}
        n = 0
        for vid in self.ids:
            self.p_off[vid] = n
            n += problem.vehicles[vid].K + 1
        self.n = n


def _order_rows(problem: Problem, orders: dict[int, tuple[str, ...]]):
    """(a, b, passage_a, passage_b) for every ordering constraint (ZoneProblem.constraints) of every ordered zone."""
    zones = {z.zone_id: z for z in problem.zones}
    rows = []
    for zid in sorted(orders):
        for a, b, pa, pb in zones[zid].constraints(orders[zid]):
            if pa.cooperative or pb.cooperative:
                rows.append((a, b, pa, pb))
    return rows


def _build(problem: Problem, orders, p_tree):
    """Sparse QP data in the scaled variables y = p / P_SCALE (all vehicles' knots, sorted ids).

    Returns (layout, shape key, P upper triangle, q, A, l, u, x0 = the tree's schedule).
    """
    lay = _Layout(problem)
    rr, cc, vv, lo, hi = [], [], [], [], []
    pr, pc, pv = [], [], []
    q = np.zeros(lay.n)
    r = 0
    for vid in lay.ids:
        m = problem.vehicles[vid]
        o = lay.p_off[vid]
        K = m.K
        d = np.diff(m.s)
        ph = p_tree[vid]
        # cost w_k (t_k - t_ref_k)^2 with t_k = b_k (y_k + y_k+1), b_k = d_k P_SCALE / 2
        for k in range(K):
            b = 0.5 * d[k] * P_SCALE
            h = 2.0 * m.weight[k] * b * b
            pr += [o + k, o + k, o + k + 1]
            pc += [o + k, o + k + 1, o + k + 1]
            pv += [h, h, h]
            g = -2.0 * m.weight[k] * b * m.t_ref[k]
            q[o + k] += g
            q[o + k + 1] += g
        # slowness bounds (trust region: not faster than the tree); knot 0 is the current speed
        for j in range(K + 1):
            rr.append(r)
            cc.append(o + j)
            vv.append(1.0)
            if j == 0:
                lo.append(m.p0 / P_SCALE)
                hi.append(m.p0 / P_SCALE)
            else:
                lo.append(max(m.p_lo, float(ph[j])) / P_SCALE)
                hi.append(m.p_hi / P_SCALE)
            r += 1
        # acceleration: sigma (p_a - p_b) - 3 c P^2 p_j <= -2 c P^3, j in {a, b}
        for k in range(K):
            P = min(float(ph[k]), float(ph[k + 1]))
            c = float(m.c[k])
            # row divided by c P^3 so that OSQP's absolute tolerance is relative to the limit
            sc = P_SCALE / (c * P**3)
            for sgn in (1.0, -1.0):
                for j in (k, k + 1):
                    ca = sgn - (3.0 * c * P * P if j == k else 0.0)
                    cb = -sgn - (3.0 * c * P * P if j == k + 1 else 0.0)
                    rr += [r, r]
                    cc += [o + k, o + k + 1]
                    vv += [ca * sc, cb * sc]
                    lo.append(-np.inf)
                    hi.append(-2.0)
                    r += 1
    shape_rows = []
    for a, b, pa, pb in _order_rows(problem, orders):
        # T_a(exit) + margin <= T_b(entry), T(J) = sum_{k<J} b_k (y_k + y_k+1); fixed times of a
        # non-cooperative vehicle move to the right-hand side
        bound = -problem.plan_margin_s
        for vid, J, sgn in ((a, pa.k_out, 1.0), (b, pb.k_in, -1.0)):
            pas = pa if vid == a else pb
            if not pas.cooperative:
                bound += -pas.t_out if sgn > 0 else pas.t_in
                continue
            m = problem.vehicles[vid]
            d = np.diff(m.s)
            o = lay.p_off[vid]
            for k in range(J):
                bk = 0.5 * d[k] * P_SCALE * sgn
                rr += [r, r]
                cc += [o + k, o + k + 1]
                vv += [bk, bk]
        # an explicit zero keeps the row in the pattern when both sums are empty
        rr.append(r)
        cc.append(0)
        vv.append(0.0)
        lo.append(-np.inf)
        hi.append(bound)
        shape_rows.append((a, b, pa.k_out, pb.k_in))
        r += 1
    A = sp.csc_matrix((vv, (rr, cc)), shape=(r, lay.n))
    A.sum_duplicates()
    A.sort_indices()
    Pm = sp.csc_matrix((pv, (pr, pc)), shape=(lay.n, lay.n))
    Pm.sum_duplicates()
    Pm.sort_indices()
    key = (tuple((vid, problem.vehicles[vid].K) for vid in lay.ids), tuple(shape_rows))
    x0 = np.concatenate([p_tree[vid] / P_SCALE for vid in lay.ids])
    return lay, key, Pm, q, A, np.asarray(lo), np.asarray(hi), x0


def _build_chord_tangent(problem: Problem, orders, p_tree):
    """The draft's literal QP ("chord_tangent" stay model, for comparison).

    Variables per vehicle: ground speeds g_j at the knots (scaled by 1 / P_SCALE) and the stay
    times t_k of the segments. With u_k = (g_k + g_k+1) / 2 the segment's mean speed, eq. 12 is
    linearised over [g_lo, g_hi] = [v_min + w, v_max + w]: the chord
    t_k <= d/g_lo + d/g_hi - d u_k / (g_lo g_hi) and the tangent at the nominal speed g_ref,
    t_k >= 2 d/g_ref - d u_k / g_ref^2. Eq. 13 as the draft words it: |g_k+1 - g_k| <= a_max t_k.
    Ordering rows as in the exact model, on the t's. No trust region. Its answers are often
    slower on paper than in flight, which is why the planner verifies them (docs/planner.md).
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
    rr, cc, vv, lo, hi = [], [], [], [], []
    pdiag = np.zeros(n)
    q = np.zeros(n)
    r = 0
    for vid in ids:
        m = problem.vehicles[vid]
        go, to = g_off[vid], t_off[vid]
        K = m.K
        d = np.diff(m.s)
        g_lo, g_hi, g_ref = 1.0 / m.p_hi, 1.0 / m.p_lo, 1.0 / m.p_ref
        pdiag[to : to + K] = 2.0 * m.weight
        q[to : to + K] = -2.0 * m.weight * m.t_ref
        for j in range(K + 1):
            rr.append(r)
            cc.append(go + j)
            vv.append(1.0)
            if j == 0:
                lo.append(1.0 / m.p0 / G)
                hi.append(1.0 / m.p0 / G)
            else:
                lo.append(g_lo / G)
                hi.append(g_hi / G)
            r += 1
        for k in range(K):
            a_chord = 0.5 * d[k] / (g_lo * g_hi) * G
            rr += [r, r, r]
            cc += [to + k, go + k, go + k + 1]
            vv += [1.0, a_chord, a_chord]
            lo.append(-np.inf)
            hi.append(d[k] / g_lo + d[k] / g_hi)
            r += 1
            a_tan = 0.5 * d[k] / g_ref**2 * G
            rr += [r, r, r]
            cc += [to + k, go + k, go + k + 1]
            vv += [-1.0, -a_tan, -a_tan]
            lo.append(-np.inf)
            hi.append(-2.0 * d[k] / g_ref)
            r += 1
            amax = float(m.c[k] / d[k])
            for sgn in (1.0, -1.0):
                rr += [r, r, r]
                cc += [go + k + 1, go + k, to + k]
                vv += [sgn * G, -sgn * G, -amax]
                lo.append(-np.inf)
                hi.append(0.0)
                r += 1
    for a, b, pa, pb in _order_rows(problem, orders):
        bound = -problem.plan_margin_s
        for vid, J, sgn in ((a, pa.k_out, 1.0), (b, pb.k_in, -1.0)):
            pas = pa if vid == a else pb
            if not pas.cooperative:
                bound += -pas.t_out if sgn > 0 else pas.t_in
                continue
            for k in range(J):
                rr.append(r)
                cc.append(t_off[vid] + k)
                vv.append(sgn)
        rr.append(r)
        cc.append(0)
        vv.append(0.0)
        lo.append(-np.inf)
        hi.append(bound)
        r += 1
    A = sp.csc_matrix((vv, (rr, cc)), shape=(r, n))
    A.sum_duplicates()
    Pm = sp.csc_matrix((pdiag, (np.arange(n), np.arange(n))), shape=(n, n))
    x0 = np.zeros(n)
    for vid in ids:
        m = problem.vehicles[vid]
        x0[g_off[vid] : g_off[vid] + m.K + 1] = 1.0 / p_tree[vid] / G
        x0[t_off[vid] : t_off[vid] + m.K] = np.diff(m.s) * 0.5 * (p_tree[vid][:-1] + p_tree[vid][1:])
    return g_off, Pm, q, A, np.asarray(lo), np.asarray(hi), x0


class QPSolver:
    """The stay-time QP with a cache of OSQP solvers keyed by problem shape (see module docstring)."""

    def __init__(self, cache_size: int = _CACHE_SIZE):
        self._cache: dict = {}
        self._cache_size = cache_size

    def solve(
        self,
        problem: Problem,
        orders: dict[int, tuple[str, ...]],
        p_tree: dict[str, np.ndarray],
        stay_model: str = "exact",
    ) -> QPResult:
        """Minimise J under the orders, starting from the tree's schedule p_tree (slowness per knot).

        stay_model: "exact" (the default, module docstring) or "chord_tangent" (the draft's
        literal linearisation, `_build_chord_tangent`; solved cold, not cached).
        """
        if stay_model == "chord_tangent":
            return self._solve_chord_tangent(problem, orders, p_tree)
        if stay_model != "exact":
            raise ValueError(f"stay_model must be 'exact' or 'chord_tangent', got {stay_model!r}")
        t0 = time.perf_counter()
        if not problem.vehicles:  # only non-cooperative vehicles: nothing to choose
            return QPResult(True, "no variables", {}, 0.0, 0, 0.0, False)
        lay, key, Pm, q, A, lo, hi, x0 = _build(problem, orders, p_tree)
        entry = self._cache.get(key)
        warm = False
        if entry is not None and np.array_equal(entry["indices"], A.indices) and np.array_equal(entry["indptr"], A.indptr):
            solver = entry["solver"]
            solver.update(q=q, l=lo, u=hi, Px=Pm.data, Ax=A.data)
            if entry["x"] is not None:
                solver.warm_start(x=entry["x"], y=entry["y"])
            else:
                solver.warm_start(x=x0)
            warm = True
        else:
            solver = osqp.OSQP()
            solver.setup(
                Pm, q, A, lo, hi,
                eps_abs=EPS, eps_rel=EPS, polishing=True, verbose=False, max_iter=MAX_ITER,
            )
            solver.warm_start(x=x0)
            if len(self._cache) >= self._cache_size:
                self._cache.pop(next(iter(self._cache)))
            entry = {"solver": solver, "indices": A.indices.copy(), "indptr": A.indptr.copy(), "x": None, "y": None}
            self._cache[key] = entry
        res = solver.solve(raise_error=False)
        self.last_info = res.info
        status = str(res.info.status)
        solved = int(res.info.status_val) == int(osqp.SolverStatus.OSQP_SOLVED)
        ms = (time.perf_counter() - t0) * 1e3
        if not solved:
            return QPResult(False, status, dict(p_tree), schedule_cost(problem, p_tree), int(res.info.iter), ms, warm)
        entry["x"] = np.array(res.x, copy=True)
        entry["y"] = np.array(res.y, copy=True)
        x = np.asarray(res.x)
        p = {}
        for vid in lay.ids:
            m = problem.vehicles[vid]
            pv = x[lay.p_off[vid] : lay.p_off[vid] + m.K + 1] * P_SCALE
            # remove the solver's 1e-6 round-off on the bounds; acceleration and ordering keep
            # their own safety (ACCEL_SAFETY, TIME_PAD_S) and are verified exactly afterwards
            pv = np.clip(pv, np.maximum(m.p_lo, p_tree[vid]), m.p_hi)
            pv[0] = m.p0
            p[vid] = pv
        return QPResult(True, status, p, schedule_cost(problem, p), int(res.info.iter), ms, warm)


    def _solve_chord_tangent(self, problem, orders, p_tree) -> QPResult:
        t0 = time.perf_counter()
        g_off, Pm, q, A, lo, hi, x0 = _build_chord_tangent(problem, orders, p_tree)
        solver = osqp.OSQP()
        solver.setup(Pm, q, A, lo, hi, eps_abs=EPS, eps_rel=EPS, polishing=True, verbose=False, max_iter=MAX_ITER)
        solver.warm_start(x=x0)
        res = solver.solve(raise_error=False)
        self.last_info = res.info
        status = str(res.info.status)
        solved = int(res.info.status_val) == int(osqp.SolverStatus.OSQP_SOLVED)
        ms = (time.perf_counter() - t0) * 1e3
        if not solved:
            return QPResult(False, status, dict(p_tree), schedule_cost(problem, p_tree), int(res.info.iter), ms, False)
        x = np.asarray(res.x)
        p = {}
        for vid, m in problem.vehicles.items():
            g = x[g_off[vid] : g_off[vid] + m.K + 1] / P_SCALE
            pv = np.clip(1.0 / np.maximum(g, 1e-9), m.p_lo, m.p_hi)
            pv[0] = m.p0
            p[vid] = pv
        return QPResult(True, status, p, schedule_cost(problem, p), int(res.info.iter), ms, False)


def solve_qp(
    problem: Problem,
    orders: dict[int, tuple[str, ...]],
    p_tree: dict[str, np.ndarray],
    solver: QPSolver | None = None,
    stay_model: str = "exact",
) -> QPResult:
    """Solve the stay-time QP with `solver` (its cache warm-starts replans of the same shape).

    Without a solver a fresh one is used (a cold solve). There is deliberately no module-level
    cache: a warm start changes the answer within the solver's tolerance, so sharing one between
    runs would make a run's results depend on what ran before it in the same process. The loop
    keeps one QPSolver per run.
    """
    return (solver or QPSolver()).solve(problem, orders, p_tree, stay_model)
